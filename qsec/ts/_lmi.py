"""LMI plumbing shared by :mod:`qsec.ts`: solve with Clarabel, re-check, record.

Every LMI goes through :func:`solve_lmi`: Clarabel solves the cvxpy problem, the caller's
``recheck()`` assembles the LMI matrices at the returned point with numpy, and the point is
accepted only if the smallest eigenvalue of each, relative to its 2-norm, is at least ``-tol``.
The solver status is recorded but does not decide alone: the same valid point can end
'optimal' in one set of coordinates and 'optimal_inaccurate' in another (issue 23). A failed
solve raises :class:`LmiError`, never a half-valid point.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import asdict, dataclass

import numpy as np

from ._validate import as_matrix, as_square_psd  # noqa: F401 (re-exported)

__all__ = ["LmiError", "LmiInfo", "solve_lmi", "sym_block", "as_square_psd", "as_matrix",
           "CLARABEL_OPTIONS", "TIGHT_OPTIONS"]

CLARABEL_OPTIONS = {"direct_solve_method": "faer", "static_regularization_constant": 1e-6,
                    "tol_gap_abs": 1e-9, "tol_gap_rel": 1e-9, "tol_feas": 1e-9}
"""Clarabel settings: the 'faer' factorization, static regularization 1e-6 (the default 1e-8
ended multi-rule LMIs 'optimal_inaccurate'), gap and feasibility tolerances 10x tighter than
the defaults (measurements: ``docs/notes/ts.md``)."""

TIGHT_OPTIONS = {"tol_gap_abs": 1e-12, "tol_gap_rel": 1e-12, "tol_feas": 1e-12}
"""Tolerances for LMIs whose gains are flat at the optimum (gain errors are the square root of
the cost's); accepted through the re-check, often as 'optimal_inaccurate'."""


@dataclass(frozen=True)
class LmiInfo:
    """Record of one LMI solve and of its re-check.

    Attributes
    ----------
    problem : str
        Name of the LMI.
    solver, status : str
        Solver and its status as cvxpy reports it.
    seconds : float
    iterations : int
        Interior-point iterations (-1 if unknown).
    cone_sides : tuple of int
        Side of every PSD cone.
    variables : int
        Scalar decision variables.
    objective : float
        Optimal value (nan when not accepted).
    margin : float
        Smallest eigenvalue over the re-checked matrices, each relative to its 2-norm.
    ok : bool
        The point was accepted.

    Examples
    --------
    >>> info = LmiInfo('demo', 'CLARABEL', 'optimal', 0.1, 5, (2,), 3, 1.0, 0.0, True)
    >>> info.as_dict()['cone_sides']
    [2]
    """

    problem: str
    solver: str
    status: str
    seconds: float
    iterations: int
    cone_sides: tuple
    variables: int
    objective: float
    margin: float
    ok: bool

    def as_dict(self) -> dict:
        """JSON-able record.

        Examples
        --------
        >>> LmiInfo('x', 'CLARABEL', 'optimal', 0.0, 1, (), 0, 0.0, 0.0, True).as_dict()['ok']
        True
        """
        d = asdict(self)
        d["cone_sides"] = [int(c) for c in self.cone_sides]
        return d


class LmiError(ValueError):
    """An infeasible or inaccurate LMI; the message names it, ``.info`` is its :class:`LmiInfo`.

    Examples
    --------
    >>> err = LmiError('demo LMI: infeasible', None)
    >>> str(err)
    'demo LMI: infeasible'
    """

    def __init__(self, message: str, info: LmiInfo | None):
        super().__init__(message)
        self.info = info


def _relative_margin(mats) -> float:
    worst = np.inf
    for F in mats:
        F, scale = F if isinstance(F, tuple) else (F, 0.0)
        F = np.asarray(F, dtype=float)
        if F.size == 0:
            continue
        if not np.all(np.isfinite(F)):
            return -np.inf
        F = 0.5 * (F + F.T)
        ref = max(np.linalg.norm(F, 2), float(scale), 1e-300)
        worst = min(worst, np.linalg.eigvalsh(F)[0] / ref)
    return float(worst)


def solve_lmi(problem, name: str, recheck, *, cone_sides=(), variables: int = 0,
              tol: float = 1e-7, accept_inaccurate: bool = True, options=None) -> LmiInfo:
    """Solve a cvxpy LMI problem with Clarabel, re-check the point, record the solve.

    Parameters
    ----------
    problem : cvxpy.Problem
    name : str
        Name of the LMI, for the record and the error messages.
    recheck : callable
        ``recheck() -> list``: the matrices that must be PSD, assembled with numpy from the
        variables' values (strict LMIs already shifted). An item ``(F, scale)`` is judged relative
        to ``max(||F||, scale)``, for a small difference of large terms.
    cone_sides : sequence of int
        Side of every PSD cone (recorded).
    variables : int
        Number of scalar decision variables (recorded).
    tol : float
        Smallest relative eigenvalue accepted (``margin >= -tol``).
    accept_inaccurate : bool
        Also re-check points of status 'optimal_inaccurate'.
    options : dict, optional
        Clarabel settings overriding :data:`CLARABEL_OPTIONS` (e.g. :data:`TIGHT_OPTIONS`).

    Returns
    -------
    LmiInfo
        With ``ok=True``.

    Raises
    ------
    ValueError
        A negative ``tol``.
    LmiError
        If the status is not accepted or the re-check margin is below ``-tol``.

    Examples
    --------
    >>> import cvxpy as cp, numpy as np
    >>> X = cp.Variable((2, 2), symmetric=True)
    >>> prob = cp.Problem(cp.Minimize(cp.trace(X)), [X - np.eye(2) >> 0])
    >>> info = solve_lmi(prob, 'demo LMI', lambda: [X.value - np.eye(2)], cone_sides=(2,))
    >>> info.status, round(info.objective, 6), info.ok
    ('optimal', 2.0, True)
    """
    import cvxpy as cp
    if not tol >= 0:
        raise ValueError(f"tol: must be >= 0, got {tol}")
    accepted = ("optimal", "optimal_inaccurate") if accept_inaccurate else ("optimal",)
    opts = {**CLARABEL_OPTIONS, **(options or {})}
    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings():       # cvxpy warns on 'optimal_inaccurate': recorded
            warnings.simplefilter("ignore", UserWarning)
            problem.solve(solver=cp.CLARABEL, **opts)
        status = str(problem.status)
    except cp.SolverError as exc:          # a numerical breakdown is a failed solve
        status = f"solver error: {exc}"
    seconds = time.perf_counter() - t0
    stats = problem.solver_stats
    iters = int(stats.num_iters) if stats is not None and stats.num_iters is not None else -1
    margin = float("nan")
    if status in accepted:
        try:
            margin = _relative_margin(recheck())
        except (TypeError, ValueError, np.linalg.LinAlgError):   # values missing / singular
            margin = -np.inf
    ok = status in accepted and margin >= -tol
    info = LmiInfo(problem=name, solver="CLARABEL", status=status, seconds=seconds,
                   iterations=iters, cone_sides=tuple(int(c) for c in cone_sides),
                   variables=int(variables),
                   objective=float(problem.value) if ok else float("nan"),
                   margin=margin, ok=bool(ok))
    if not ok:
        raise LmiError(f"{name}: Clarabel status {status!r}, re-check margin {margin:.2e} "
                       f"(need status in {accepted} and margin >= {-tol:g})", info)
    return info


def sym_block(upper: dict, sizes):
    """Symmetric block matrix from its upper blocks (numpy or cvxpy).

    Parameters
    ----------
    upper : dict
        ``{(r, c): block}`` with ``r <= c``; missing blocks are zero, diagonal blocks symmetrized.
    sizes : sequence of int
        Side of each block row/column.

    Returns
    -------
    ndarray or cvxpy Expression

    Raises
    ------
    ValueError
        A key with ``r > c`` or out of range, or a block of the wrong shape.

    Examples
    --------
    >>> import numpy as np
    >>> sym_block({(0, 0): np.eye(1), (0, 1): np.array([[2.0]])}, [1, 1])
    array([[1., 2.],
           [2., 0.]])
    """
    sizes = [int(s) for s in sizes]
    nb = len(sizes)
    blocks, use_cvx = {}, False
    for (r, c), b in upper.items():
        if not (0 <= r <= c < nb):
            raise ValueError(f"upper[{(r, c)}]: keys must satisfy 0 <= r <= c < {nb}")
        if tuple(b.shape) != (sizes[r], sizes[c]):
            raise ValueError(f"upper[{(r, c)}]: shape {tuple(b.shape)}, expected "
                             f"{(sizes[r], sizes[c])}")
        use_cvx = use_cvx or type(b).__module__.startswith("cvxpy")
        blocks[(r, c)] = (b + b.T) / 2 if r == c else b
    rows = [[blocks[(r, c)] if (r, c) in blocks else
             blocks[(c, r)].T if (c, r) in blocks else np.zeros((sizes[r], sizes[c]))
             for c in range(nb)] for r in range(nb)]
    if use_cvx:
        import cvxpy as cp
        return cp.bmat(rows)
    return np.block(rows)
