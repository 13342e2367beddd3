"""Symmetric block-LMI helpers, size and memory estimates, certificate re-checks (for
:mod:`qsec.theorem3`; imports only :mod:`qsec.ts` from ``qsec``).

* :func:`symmetric_block_matrix` (:func:`qsec.ts.sym_block`): a symmetric block matrix from its
  upper triangle, symmetric by construction for numpy and cvxpy blocks alike;
* :func:`psd_cone_entries`, :func:`machine_memory`, :func:`default_memory_budget`,
  :func:`require_within_budget`: size before building;
* :func:`unvec_scs_psd`, :func:`recheck_infeasibility_certificate`: re-check what a solver
  claims, by our own arithmetic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from qsec.ts import sym_block as symmetric_block_matrix

__all__ = ["symmetric_block_matrix", "is_expression", "psd_cone_entries",
           "SCS_BYTES_PER_CONE_ENTRY", "machine_memory", "default_memory_budget",
           "require_within_budget", "unvec_scs_psd", "CertificateCheck",
           "recheck_infeasibility_certificate", "format_bytes"]

SCS_BYTES_PER_CONE_ENTRY = 1700.0
"""Peak resident memory of cvxpy + SCS per entry of the vectorized PSD cones, in bytes
(calibrated: Theorem 3 at M = 1, d = 3, one cone of side 1510, peaked at 1.8 GiB; notes)."""


def is_expression(x) -> bool:
    """True if ``x`` is a cvxpy expression (without importing cvxpy when absent)."""
    return type(x).__module__.startswith("cvxpy")


def psd_cone_entries(side: int) -> int:
    """Number of scalars in the vectorized symmetric cone of side ``side``: s(s+1)/2."""
    side = int(side)
    return side * (side + 1) // 2


def machine_memory(path: str = "/proc/meminfo") -> dict:
    """Total and available memory of this machine in bytes, from /proc/meminfo.

    Returns
    -------
    dict
        ``{'total': bytes, 'available': bytes}`` (available falls back to MemFree).
    """
    vals = {}
    with open(path) as fh:
        for line in fh:
            key, _, rest = line.partition(":")
            parts = rest.split()
            if parts:
                vals[key.strip()] = int(parts[0]) * 1024
    total = vals.get("MemTotal")
    if total is None:
        raise ValueError(f"{path}: no MemTotal line")
    avail = vals.get("MemAvailable", vals.get("MemFree", total))
    return {"total": float(total), "available": float(avail)}


def default_memory_budget(fraction: float = 0.5) -> float:
    """``fraction`` of this machine's *available* memory (the machine is shared).

    Raises
    ------
    ValueError
        If ``fraction`` is not in (0, 1].
    """
    if not 0 < fraction <= 1:
        raise ValueError(f"fraction: must lie in (0, 1], got {fraction}")
    return fraction * machine_memory()["available"]


def format_bytes(b: float) -> str:
    """Human-readable size, e.g. '1.8 GiB'."""
    b = float(b)
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"):
        if abs(b) < 1024 or unit == "EiB":
            return f"{b:.3g} {unit}"
        b /= 1024
    return f"{b:.3g} EiB"


def require_within_budget(estimate: float, budget: float, what: str) -> None:
    """Raise ValueError (naming the size) if ``estimate`` exceeds ``budget``.

    Parameters
    ----------
    estimate, budget : float
        Bytes.
    what : str
        Description of the problem size for the message (e.g. 'Theorem 3, M=32, d=3:
        1048576 LMIs of side 1510').
    """
    if not (budget > 0):
        raise ValueError(f"memory_budget: must be > 0 bytes, got {budget}")
    if estimate > budget:
        raise ValueError(f"{what}: estimated solver memory {format_bytes(estimate)} exceeds the "
                         f"memory budget {format_bytes(budget)}; refusing to build")


def unvec_scs_psd(v, side: int) -> np.ndarray:
    """Symmetric matrix from SCS's vectorization of a PSD cone.

    SCS stores the lower triangle column by column, off-diagonal entries scaled by
    sqrt(2) (SCS 3.x documentation, 'Semidefinite cone').
    """
    v = np.asarray(v, dtype=float).ravel()
    side = int(side)
    if v.size != psd_cone_entries(side):
        raise ValueError(f"v: has {v.size} entries, a cone of side {side} needs "
                         f"{psd_cone_entries(side)}")
    S = np.zeros((side, side))
    rows, cols = np.tril_indices(side)
    # column-major order of the lower triangle = row-major order of the upper triangle
    order = np.lexsort((rows, cols))
    r, c = rows[order], cols[order]
    S[r, c] = v
    off = r != c
    S[r[off], c[off]] /= math.sqrt(2.0)
    S[c[off], r[off]] = S[r[off], c[off]]
    return S


@dataclass(frozen=True)
class CertificateCheck:
    """Our re-check of an SCS primal-infeasibility certificate y, from the problem data.

    SCS solves min c^T x s.t. A x + s = b, s in K; a certificate of primal infeasibility is
    y in K* (K is self-dual here) with A^T y = 0 and b^T y < 0.
    """

    b_dot_y: float
    """b^T y (SCS normalizes it to -1)."""
    residual_inf: float
    """||A^T y||_inf."""
    relative_residual: float
    """||A^T y||_inf / |b^T y|: how far y is from an exact certificate."""
    min_eig_psd: float
    """Smallest eigenvalue over all PSD blocks of y (y must lie in the cone)."""
    min_eig_psd_relative: float
    """min_eig_psd / max |eigenvalue| of those blocks."""
    min_linear: float
    """Smallest entry of y on the nonnegative-orthant part (0 if there is none)."""
    valid: bool
    """b^T y < 0 and both relative residual and relative cone violation below tol."""
    tol: float


def recheck_infeasibility_certificate(A, b, dims: dict, y, tol: float = 1e-4) -> CertificateCheck:
    """Re-check an SCS infeasibility certificate y against the conic data (A, b, cones).

    Parameters
    ----------
    A : scipy.sparse matrix, shape (m, n)
    b : ndarray (m,)
    dims : dict
        SCS cone dimensions: 'z' (zero cone), 'l' (nonnegative), 's' (list of PSD
        sides), in SCS's order; other cone types are not supported here.
    y : ndarray (m,)
        The dual ray returned by SCS.
    tol : float
        Threshold on the relative residual and relative cone violation.

    Returns
    -------
    CertificateCheck
    """
    y = np.asarray(y, dtype=float).ravel()
    b = np.asarray(b, dtype=float).ravel()
    for key in dims:
        if key not in ("z", "f", "l", "s") and dims[key]:
            raise ValueError(f"dims: cone type {key!r} is not supported by this re-check")
    by = float(b @ y)
    aty = A.T @ y
    res = float(np.max(np.abs(aty))) if aty.size else 0.0
    z = int(dims.get("z", dims.get("f", 0)) or 0)
    nl = int(dims.get("l", 0) or 0)
    pos = z
    lin = y[pos:pos + nl]
    pos += nl
    min_eig, max_abs = math.inf, 0.0
    for side in dims.get("s", []) or []:
        e = psd_cone_entries(side)
        w = np.linalg.eigvalsh(unvec_scs_psd(y[pos:pos + e], side))
        min_eig = min(min_eig, float(w[0]))
        max_abs = max(max_abs, float(np.max(np.abs(w))))
        pos += e
    if pos != y.size:
        raise ValueError(f"dims: cones cover {pos} entries but y has {y.size}")
    if min_eig is math.inf:
        min_eig, max_abs = 0.0, 1.0
    rel = res / abs(by) if by != 0 else math.inf
    rel_eig = min_eig / max_abs if max_abs > 0 else 0.0
    min_lin = float(lin.min()) if lin.size else 0.0
    valid = (by < 0 and rel < tol and rel_eig > -tol
             and min_lin >= -tol * max(1.0, float(np.max(np.abs(y)))))
    return CertificateCheck(b_dot_y=by, residual_inf=res, relative_residual=rel,
                            min_eig_psd=min_eig, min_eig_psd_relative=rel_eig,
                            min_linear=min_lin, valid=bool(valid), tol=tol)

