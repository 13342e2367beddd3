"""The package version, in one place (read by the design manifests and the ledger)."""

__version__ = "0.1.0"
