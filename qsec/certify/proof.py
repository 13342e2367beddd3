"""The judge, a floating-point proof of (MS-BRL): :mod:`qsec.ts.proof` (generic), re-exported."""

from qsec.ts.proof import (VerifiedCheck, assembly_error_bound, equilibrator,  # noqa: F401
                           inverse_sqrt, verified_positive_definite, verify_certificate)

__all__ = ["equilibrator", "verified_positive_definite", "assembly_error_bound", "VerifiedCheck",
           "inverse_sqrt", "verify_certificate"]
