"""Membership mismatch: the plant flies on h(X), the observer on h(X-hat).

The lifted matrices of :mod:`qsec.certify.lifted` are affine in the plant's local model and,
separately, in the observer's (one step never multiplies the two). :class:`BlendedLoops`
assembles the lifted loop at any pair of memberships from the 32 + 32 + 1 loops of pure rule
pairs, with bounds on the rounding of the blend; :func:`mismatch_grade_vertices` gives the
grade vertices that enclose every pair whose grades differ by at most delta_q (on the
premises of :func:`relevant_premises`), and :func:`verify_blends` proves a P on them in
chunks. The search of one P for them is :func:`qsec.certify.search.active_set_common_P`.
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np

from qsec.certify.lifted import lifted_loop
from qsec.gains import ObserverBasedDesign
from qsec.model.augmented import AugmentedModels, augmented_models
from qsec.model.fuzzy import FuzzyBases, rule_table
from qsec.model.params import Setup
from qsec.ts._rounding import _LD, _gamma, _gamma_ld
from qsec.ts.parallel import run_chunks
from qsec.ts.proof import VerifiedCheck, verify_certificate

__all__ = ["relevant_premises", "mismatch_grade_vertices", "BlendedLoops", "verify_blends"]


def relevant_premises(models: AugmentedModels) -> list:
    """Premises q whose two operating points give different local models somewhere.

    A premise on which no (A-bar_i, B-bar_i) depends (z2 here: it enters only through the
    linear drag) needs no mismatch vertices: any grade gives the same matrices.
    """
    rt = rule_table()
    out = []
    for q in range(rt.shape[1]):
        flip = rt.copy()
        flip[:, q] ^= 1
        j = [int(np.flatnonzero((rt == r).all(axis=1))[0]) for r in flip]
        if any(not (np.array_equal(models.A[i], models.A[j[i]]) and
                    np.array_equal(models.B[i], models.B[j[i]])) for i in range(len(rt))):
            out.append(q)
    return out


def mismatch_grade_vertices(delta, relevant) -> tuple:
    """Vertices of the premise grades (plant g, observer g-hat) with |g_q - g-hat_q| <= delta_q.

    Per premise q the pair (g_q, g-hat_q) ranges over the hexagon {(a, b) in [0, 1]^2 :
    |a - b| <= delta_q} with vertices (0, 0), (delta, 0), (1, 1 - delta), (1, 1),
    (1 - delta, 1), (0, delta) (a square for delta >= 1, two points for delta = 0). With the
    other grades fixed the lifted matrices are affine in (a, b) jointly (a enters only the
    plant, b only the observer), so every flown matrix is a convex combination of those at
    the product of the hexagons' vertices.

    Parameters
    ----------
    delta : sequence of float (5,)
        Bound per premise (order of :data:`qsec.model.fuzzy.PREMISE_NAMES`).
    relevant : sequence of int
        Premises with vertices (:func:`relevant_premises`); the others are set to 0.

    Returns
    -------
    (plant_grades, observer_grades) : ndarrays (V, 5)
    """
    delta = np.asarray(delta, dtype=float)
    if delta.shape != (5,) or not np.all(np.isfinite(delta)) or np.any(delta < 0):
        raise ValueError(f"delta: must be 5 finite values >= 0, got {delta}")
    per = []
    for q in range(5):
        if q not in relevant:
            per.append([(0.0, 0.0)])
            continue
        dq = float(delta[q])
        if dq == 0:
            per.append([(0.0, 0.0), (1.0, 1.0)])
        elif dq >= 1:
            per.append([(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)])
        else:
            per.append([(0.0, 0.0), (dq, 0.0), (1.0, 1.0 - dq), (1.0, 1.0), (1.0 - dq, 1.0),
                        (0.0, dq)])
    combos = list(itertools.product(*per))
    g = np.array([[c[q][0] for q in range(5)] for c in combos])
    gh = np.array([[c[q][1] for q in range(5)] for c in combos])
    return g, gh


class BlendedLoops:
    """Lifted loops at blended memberships: plant h(X), observer h-hat(X-hat), any mix.

    With M(i, j) = F + G_i + H_j, for memberships h, h-hat (each summing to 1)
    M(h, h-hat) = sum_i h_i M(i, j0) + sum_j h-hat_j M(i0, j) - M(i0, j0) (i0 = j0 = 0);
    :meth:`loop` also returns entrywise bounds on the rounding of the blend.
    """

    def __init__(self, setup: Setup, design: ObserverBasedDesign,
                 models: AugmentedModels | None = None):
        if design.K1.shape[0] != 1 or design.L.shape[0] != 1:
            # with PDC gains the observer side is quadratic in h(X-hat) (B_j K_k): the affine
            # blend below would be wrong
            raise ValueError("design: BlendedLoops is written for common gains (M = 1), got "
                             f"{design.K1.shape[0]} controller and {design.L.shape[0]} "
                             "observer rules")
        if models is None:
            models = augmented_models(setup, attack_states=design.attack_states, rules="fuzzy")
        self.models = models
        n = models.n_rules
        self.plant = lifted_loop(setup, design, models, vertices=np.arange(n),
                                 observer_rules=np.zeros(n, dtype=int))
        self.observer = lifted_loop(setup, design, models, vertices=np.zeros(n, dtype=int),
                                    observer_rules=np.arange(n))
        self.relevant = relevant_premises(models)
        self.bases = FuzzyBases(setup)
        self._abs = tuple(np.abs(x) for x in (self.plant.A, self.observer.A,
                                               self.plant.B, self.observer.B))

    def loop(self, plant_grades, observer_grades, precision: str = "double") -> tuple:
        """LiftedLoop at the given grade vertices and the entrywise bounds (dA, dB) of blending.

        ``vertices`` of the returned loop is -1 (blends, not rules). With ``precision``
        'extended' the blend is computed (and returned) in numpy's longdouble, for
        :func:`verify_certificate` with the same precision.
        """
        if precision not in ("double", "extended"):
            raise ValueError(f"precision: 'double' or 'extended', got {precision!r}")
        dt = _LD if precision == "extended" else float
        h = self.bases.from_grades(np.asarray(plant_grades, dtype=dt))
        hh = self.bases.from_grades(np.asarray(observer_grades, dtype=dt))
        P, O = self.plant, self.observer
        PA, PB, OA, OB = (x.astype(dt) for x in (P.A, P.B, O.A, O.B))

        def mix(w, X):          # sum_i w[v, i] X[i] as one matrix product (BLAS for double)
            return np.tensordot(w, X, axes=(1, 0))

        A = mix(h, PA) + mix(hh, OA) - PA[0][None]
        B = mix(h, PB) + mix(hh, OB) - PB[0][None]
        h, hh = h.astype(float), hh.astype(float)
        k = 2 * h.shape[1] + 8
        g = _gamma(k) if precision == "double" else _gamma_ld(k)
        aPA, aOA, aPB, aOB = self._abs
        dA = g * (mix(h, aPA) + mix(hh, aOA) + aPA[0][None])
        dB = g * (mix(h, aPB) + mix(hh, aOB) + aPB[0][None])
        out = dataclasses.replace(P, A=A, B=B, vertices=-np.ones(A.shape[0], dtype=int))
        return out, dA, dB


def verify_blends(blend: "BlendedLoops", plant_grades, observer_grades, P, rho: float,
                  relative_margin: float = 1e-10, chunk: int = 64,
                  precision: str = "extended") -> VerifiedCheck:
    """:func:`verify_certificate` at blended vertices (coordinates P^{-1/2}), in chunks.

    'extended' ``precision`` computes the blends, their bounds and the vertex matrices in
    longdouble; the chunks run side by side on :func:`qsec.ts.parallel.threads` threads,
    each chunk's numbers independent of the others.
    """
    g = np.asarray(plant_grades, dtype=float)
    gh = np.asarray(observer_grades, dtype=float)
    starts = list(range(0, g.shape[0], chunk))
    parts = [None] * len(starts)

    def run(lo, hi):
        for j in range(lo, hi):
            a = starts[j]
            loop, dA, dB = blend.loop(g[a:a + chunk], gh[a:a + chunk], precision=precision)
            parts[j] = verify_certificate(loop, P, rho, relative_margin, dA, dB,
                                          congruence="P", precision=precision)
            del loop, dA, dB                # one chunk's blends in memory per thread

    run_chunks(run, len(starts))

    def cat(name):
        return np.concatenate([getattr(c, name) for c in parts])

    ok = cat("verified")
    return VerifiedCheck(passed=bool(parts[0].P_verified and ok.all()), verified=ok,
                         equilibrated_max_eigenvalue=cat("equilibrated_max_eigenvalue"),
                         equilibrated_relative=cat("equilibrated_relative"),
                         error_bound_relative=cat("error_bound_relative"),
                         P_verified=parts[0].P_verified, relative_margin=float(relative_margin),
                         rho=float(rho))
