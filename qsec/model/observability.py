"""Observability of the augmented local models: Theorem 2 (26)-(30) and the PBH test (52).

Theorem 2 gives sufficient conditions for the observability of (A-bar_i, C-bar_i); the direct
test is the PBH rank of [zI - A-bar_i; C-bar_i] at every eigenvalue z (52), whose smallest
singular value measures how close the pair is to losing observability. The rank tests at
"z in Z_1" matter only at eigenvalues: those in the closed unit disk (``z_set='disk'``, as
Theorem 2 reads) or all of them (``z_set='all'``, plain observability).
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from qsec.model import attacks
from qsec.model import quadrotor
from qsec.model.augmented import AugmentedModels, augmented_models
from qsec.model.fuzzy import local_linearizations
from qsec.model.params import Setup

__all__ = ["pbh_test", "PBHResult", "theorem2_conditions", "ObservabilityReport",
           "observability_report"]


@dataclass(frozen=True)
class PBHResult:
    """PBH test of one pair (A, C): rank deficiency at the worst eigenvalue."""

    full_rank: bool
    min_singular_value: float
    worst_eigenvalue: complex
    n: int


def pbh_test(A, C, tol: float = 1e-10, z_set: str = "all") -> PBHResult:
    """PBH test (52): rank [zI - A; C] = n at every eigenvalue z of A.

    Parameters
    ----------
    A : ndarray (n, n)
    C : ndarray (p, n)
    tol : float
        Rank tolerance on the smallest singular value (relative to max(1, ||[A; C]||)).
    z_set : {'all', 'disk'}
        All eigenvalues, or only those with |z| <= 1 (Theorem 2's Z_1).

    Returns
    -------
    PBHResult

    Examples
    --------
    >>> r = pbh_test(np.eye(2), np.array([[1.0, 0.0]]))
    >>> r.full_rank
    False
    """
    A = np.asarray(A, dtype=float)
    C = np.asarray(C, dtype=float)
    n = A.shape[0]
    eig = np.linalg.eigvals(A)
    if z_set == "disk":
        eig = eig[np.abs(eig) <= 1 + 1e-12]
    elif z_set != "all":
        raise ValueError(f"z_set: must be 'all' or 'disk', got {z_set!r}")
    scale = max(1.0, np.linalg.norm(np.vstack([A, C]), 2))
    best, worst = np.inf, 0j
    for z in eig:
        s = float(np.linalg.svd(np.vstack([z * np.eye(n) - A, C]), compute_uv=False)[-1])
        if s < best:
            best, worst = s, complex(z)
    return PBHResult(full_rank=bool(best > tol * scale), min_singular_value=float(best),
                     worst_eigenvalue=worst, n=n)


def _spectra_disjoint(a, b, tol):
    ea, eb = np.linalg.eigvals(a), np.linalg.eigvals(b)
    dist = float(np.min(np.abs(ea[:, None] - eb[None, :])))
    return dist > tol, dist


def _subspaces_intersect_trivially(X, Y, tol):
    rx = np.linalg.matrix_rank(X, tol)
    ry = np.linalg.matrix_rank(Y, tol)
    rxy = np.linalg.matrix_rank(np.hstack([X, Y]), tol)
    return rxy == rx + ry


def theorem2_conditions(Ad, Bd, setup: Setup, tol: float = 1e-9) -> dict:
    """Conditions (26)-(30) of Theorem 2 for one local model.

    Parameters
    ----------
    Ad : ndarray (12, 12)
        A_i^F = I + h A_i.
    Bd : ndarray (12, 4)
        h B_i.
    setup : Setup
    tol : float

    Returns
    -------
    dict
        ``c26`` .. ``c30`` (bool), ``eig_distance_*`` (smallest distance between the
        spectra in (27)), ``c26_min_sv`` etc., and ``holds`` (all five).
    """
    C = quadrotor.output_matrix()
    fa = attacks.actuator_attack_model(setup.attacks)
    fs = attacks.sensor_attack_model(setup.attacks)
    D = quadrotor.sensor_attack_matrix(setup.attacks)
    out = {}
    r26 = pbh_test(Ad, C, z_set="disk")
    out["c26"], out["c26_min_sv"] = r26.full_rank, r26.min_singular_value
    c27 = True
    for name, a, b in (("plant_fa", Ad, fa.A), ("plant_fs", Ad, fs.A), ("fa_fs", fa.A, fs.A)):
        ok, out[f"eig_distance_{name}"] = _spectra_disjoint(a, b, tol)
        c27 = c27 and ok
    out["c27"] = c27
    left = np.vstack([-Bd @ fa.C, np.zeros((6, fa.n_states))])
    ok28 = True
    for z in np.linalg.eigvals(fa.A):
        right = np.vstack([z * np.eye(12) - Ad, C])
        ok28 &= _subspaces_intersect_trivially(left.astype(complex), right, tol)
    out["c28"] = bool(ok28)
    r29 = pbh_test(fa.A, -Bd @ fa.C, z_set="disk")
    out["c29"], out["c29_min_sv"] = r29.full_rank, r29.min_singular_value
    r30 = pbh_test(fs.A, D @ fs.C, z_set="disk")
    out["c30"], out["c30_min_sv"] = r30.full_rank, r30.min_singular_value
    out["holds"] = bool(all(out[f"c{i}"] for i in range(26, 31)))
    return out


@dataclass(frozen=True, eq=False)
class ObservabilityReport:
    """Per-rule Theorem 2 conditions and direct PBH results (see :func:`observability_report`)."""

    table: object          # pandas DataFrame
    models: AugmentedModels

    def summary(self) -> dict:
        """Counts over the rules: Theorem 2 holds, failures per condition, PBH, ranks."""
        t = self.table
        return {"rules": int(len(t)),
                "theorem2_holds_for": int(t["theorem2"].sum()),
                "condition_failures": {f"c{i}": int((~t[f"c{i}"]).sum()) for i in range(26, 31)},
                "pbh_full_rank_for": int(t["pbh_full_rank"].sum()),
                "pbh_min_singular_value": float(t["pbh_min_sv"].min()),
                "obsv_rank_min": int(t["obsv_rank"].min()), "n": int(self.models.n_states)}


def observability_report(setup: Setup, tol: float = 1e-10) -> ObservabilityReport:
    """Theorem 2 (26)-(30) and the direct PBH test (52) for every rule of the augmented model.

    Also reports the rank of python-control's observability matrix ``control.obsv``
    (numerically fragile at h = 0.01: the powers of A-bar differ by O(h)).

    Returns
    -------
    ObservabilityReport
        ``table`` has one row per rule: c26..c30, theorem2, pbh_full_rank, pbh_min_sv,
        pbh_worst_eigenvalue, obsv_rank.
    """
    import pandas as pd
    models = augmented_models(setup, attack_states=True)
    A, B = local_linearizations(setup)
    h = setup.h
    rows = []
    for i in range(models.n_rules):
        c = theorem2_conditions(np.eye(12) + h * A[i], h * B[i], setup)
        pbh = pbh_test(models.A[i], models.C[i], tol=tol)
        O = control.obsv(models.A[i], models.C[i])
        rows.append({"rule": i, **{f"c{j}": c[f"c{j}"] for j in range(26, 31)},
                     "theorem2": c["holds"], "eig_distance_plant_fa": c["eig_distance_plant_fa"],
                     "pbh_full_rank": pbh.full_rank, "pbh_min_sv": pbh.min_singular_value,
                     "pbh_worst_eigenvalue": pbh.worst_eigenvalue,
                     "obsv_rank": int(np.linalg.matrix_rank(O))})
    return ObservabilityReport(table=pd.DataFrame(rows), models=models)
