"""The ``qsec`` command."""

from qsec.cli.main import main

__all__ = ["main"]
