"""T-S fuzzy model of the quadrotor, eqs. (23)-(24).

Premises (Section V): z = [z2, phi1, phi2, theta1, theta2] (states 5-9), two operating points
each, M = 2^5 = 32 rules; rule i is the binary number (q_z2 .. q_thetadot), z2 most
significant, q = 1 the upper point. Memberships (not printed) are linear between the points,
saturating outside. Linearizations (``FuzzyParams.linearization``): ``'trim'`` (default)
A_i = d(f + g U0)/dX about the hover thrust U0 = [m g, 0, 0, 0], model input u = U - U0;
``'paper'`` A_i = df/dX as (24) reads, tilt reaching x'', y'' only through B_i = g(X_i).
z2 enters f only through the drag, so 16 of the 32 local models are distinct.

Yaw is frozen at ``local_model_yaw`` (its Jacobian column dropped). With
``FuzzyParams.yaw_points`` (ours) psi = x[10] is a sixth premise, last in the numbering: 64
rules, each built at its yaw point. The grades and bases have one implementation, the
compiled kernels :func:`premise_grade`, :func:`kron_pair`, :func:`bases_at`, run by
:class:`FuzzyBases` and by the simulator's step loop (:mod:`qsec.simulation.kernel`).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import control
import numpy as np
from numba import njit

from qsec.model import quadrotor
from qsec.model.params import Setup
from qsec.ts.model import TSModel

__all__ = ["PREMISE_NAMES", "PREMISE_INDICES", "N_RULES", "YAW_PREMISE", "premise_names",
           "premise_indices", "n_rules", "rule_table", "premise_variables",
           "memberships", "FuzzyBases", "operating_points", "linearize", "local_linearizations",
           "hover_linearization", "local_models", "ts_model", "ApproximationErrors",
           "approximation_errors", "approximation_errors_along", "PAPER_EPSILON",
           "premise_grade", "kron_pair", "bases_at"]

PREMISE_NAMES = ("z_dot", "phi", "phi_dot", "theta", "theta_dot")
PREMISE_INDICES = (5, 6, 7, 8, 9)
N_RULES = 2 ** len(PREMISE_INDICES)
"""Rules of the paper's model (five premises); :func:`n_rules` gives a setup's count."""
YAW_PREMISE = ("psi", 10)
"""Name and state index of the optional yaw premise (``FuzzyParams.yaw_points``, ours)."""
PAPER_EPSILON = (0.05, 0.08, 0.05, 0.0, 0.0, 0.0)
"""epsilon_1..epsilon_6 assumed in Section V."""


def _has_yaw(setup) -> bool:
    return setup is not None and setup.fuzzy.yaw_points is not None


def premise_names(setup: Setup | None = None) -> tuple:
    """Names of the premise variables of ``setup`` (default the paper's five)."""
    return PREMISE_NAMES + (YAW_PREMISE[0],) if _has_yaw(setup) else PREMISE_NAMES


def premise_indices(setup: Setup | None = None) -> tuple:
    """State indices of the premises: (5, 6, 7, 8, 9), then 10 (psi) with the yaw premise."""
    return PREMISE_INDICES + (YAW_PREMISE[1],) if _has_yaw(setup) else PREMISE_INDICES


def n_rules(setup: Setup | None = None) -> int:
    """M = 2^(premises): 32 for the paper's model, 64 with the yaw premise."""
    return 2 ** len(premise_indices(setup))


def rule_table(setup: Setup | None = None) -> np.ndarray:
    """(M, P) array of 0/1: which operating point each premise takes in rule i (binary, first
    premise most significant); (32, 5) for the paper's model."""
    return np.array(list(itertools.product((0, 1), repeat=len(premise_indices(setup)))),
                    dtype=int)


def premise_variables(x, setup: Setup | None = None) -> np.ndarray:
    """z(kh) = [z2, phi1, phi2, theta1, theta2] (then psi with the yaw premise of ``setup``)
    from a (batch of) state(s), shape (..., P)."""
    return np.asarray(x, dtype=float)[..., list(premise_indices(setup))]


class FuzzyBases:
    """The fuzzy bases h_i(z) of (24) for one setup, grade constants precomputed.

    h_i(z) = prod_q G_q^{(i)}(z_q), G^2_q(z) = clip((z - z^1_op) / (z^2_op - z^1_op), 0, 1),
    G^1_q = 1 - G^2_q; rule i picks G^1 or G^2 per premise as in :func:`rule_table`. In double
    precision the methods run the compiled kernels the simulator runs; :meth:`from_grades` in
    another dtype (longdouble, for the extended-precision certificate) takes
    :meth:`vectorized_from_grades`, the same products in the same order in numpy.
    """

    def __init__(self, setup: Setup):
        pts = np.asarray(setup.fuzzy.premise_points)        # (P, 2)
        self.lower = np.ascontiguousarray(pts[:, 0], dtype=float)
        self.inverse_span = np.ascontiguousarray(1.0 / (pts[:, 1] - pts[:, 0]), dtype=float)
        n = pts.shape[0]
        self.premises = np.array(premise_indices(setup), dtype=np.int64)
        self.n_rules = 2 ** n
        # column of [G^1_1..G^1_P, G^2_1..G^2_P] that premise q contributes to rule i
        self.pick = rule_table(setup) * n + np.arange(n)[None, :]   # (M, P)
        if not np.array_equal(rule_table(setup), _binary_rule_table(n)):  # kron_pair relies on it
            raise ValueError("fuzzy.rule_table: rules must be numbered in binary, first premise "
                             "most significant")

    def _rows(self, z):
        """(z broadcast to (..., P), its rows as a contiguous (N, P) array)."""
        z = np.asarray(z, dtype=float)
        z = np.broadcast_to(z, np.broadcast_shapes(z.shape, self.lower.shape))
        return z, np.ascontiguousarray(z.reshape(-1, self.lower.size))

    def grades(self, z) -> np.ndarray:
        """G^2_q(z_q), shape (..., P): the grade of each premise's second operating point."""
        z, rows = self._rows(z)
        out = np.empty(rows.shape)
        _grade_rows(rows, self.lower, self.inverse_span, out)
        return out.reshape(z.shape)

    def from_grades(self, g2) -> np.ndarray:
        """h_i from the grades G^2_q (any float dtype; used for blended memberships too)."""
        g2 = np.asarray(g2)
        if g2.dtype != np.float64 or g2.ndim == 0 or g2.shape[-1] != self.lower.size:
            return self.vectorized_from_grades(g2)
        rows = np.ascontiguousarray(g2.reshape(-1, g2.shape[-1]))
        out = np.empty((rows.shape[0], 2 ** rows.shape[1]))
        _product_rows(rows, out)
        return out.reshape(g2.shape[:-1] + (out.shape[1],))

    def vectorized_from_grades(self, g2) -> np.ndarray:
        """:meth:`from_grades` in numpy, in the dtype of ``g2``: G_1 G_2 ... G_P left to right."""
        g2 = np.asarray(g2)
        return np.concatenate([1.0 - g2, g2], axis=-1)[..., self.pick].prod(axis=-1)

    def __call__(self, z) -> np.ndarray:
        z, rows = self._rows(z)
        out = np.empty((rows.shape[0], self.n_rules))
        _basis_rows(rows, self.lower, self.inverse_span, out)
        return out.reshape(z.shape[:-1] + (self.n_rules,))


def _binary_rule_table(n: int) -> np.ndarray:
    """Rule i as the binary digits of i, first premise most significant, shape (2^n, n)."""
    return (np.arange(2 ** n)[:, None] >> np.arange(n - 1, -1, -1)[None, :]) & 1


@njit(cache=True)
def premise_grade(value, lower, inverse_span):
    """G^2_q = clip((value - z^1_op) / (z^2_op - z^1_op), 0, 1), as ``np.clip`` rounds it.

    Written out (not min/max) so that NaN stays NaN and -0.0 stays -0.0, as in ``np.clip``.
    """
    g2 = (value - lower) * inverse_span
    if g2 < 0.0:
        g2 = 0.0
    elif g2 > 1.0:
        g2 = 1.0
    return g2


@njit(cache=True)
def kron_pair(w, size, g2):
    """w[:2 size] = kron(w[:size], [1 - g2, g2]) in place; returns 2 size.

    Premise by premise, w_i is the left-to-right product G_1 ... G_P of rule i's grades (the
    products of :meth:`FuzzyBases.vectorized_from_grades`); size 1 writes the pair as is.
    """
    g1 = 1.0 - g2
    if size == 1:
        w[0], w[1] = g1, g2
        return 2
    for i in range(size - 1, -1, -1):
        wi = w[i]
        w[2 * i], w[2 * i + 1] = wi * g1, wi * g2
    return 2 * size


@njit(cache=True)
def bases_at(x, premises, lower, inverse_span, w):
    """w_i = h_i(z) of (24) at z = x[premises], into ``w`` (2^P): the simulator's step form."""
    size = 1
    for q in range(premises.size):
        size = kron_pair(w, size, premise_grade(x[premises[q]], lower[q], inverse_span[q]))


@njit(cache=True)
def _grade_rows(z, lower, inverse_span, out):
    for r in range(z.shape[0]):
        for q in range(z.shape[1]):
            out[r, q] = premise_grade(z[r, q], lower[q], inverse_span[q])


@njit(cache=True)
def _product_rows(g2, out):
    for r in range(g2.shape[0]):
        size = 1
        for q in range(g2.shape[1]):
            size = kron_pair(out[r], size, g2[r, q])


@njit(cache=True)
def _basis_rows(z, lower, inverse_span, out):
    premises = np.arange(z.shape[1])
    for r in range(z.shape[0]):
        bases_at(z[r], premises, lower, inverse_span, out[r])


def memberships(z, setup: Setup) -> np.ndarray:
    """Normalized fuzzy bases h_i(z) of (24): products of the premise grades.

    Parameters
    ----------
    z : array_like, shape (..., P)
        Premise variables (see :func:`premise_variables`).
    setup : Setup

    Returns
    -------
    ndarray, shape (..., M)
        h_i >= 0 with sum_i h_i = 1.

    Examples
    --------
    >>> from qsec.model.params import paper_setup
    >>> s = paper_setup()
    >>> w = memberships(np.zeros(5), s)
    >>> round(float(w.sum()), 12), w.shape
    (1.0, (32,))
    """
    return FuzzyBases(setup)(z)


def operating_points(setup: Setup) -> np.ndarray:
    """The M operating states X_i (premises at their points; psi = local_model_yaw, or the
    rule's yaw point with the yaw premise).

    Returns
    -------
    ndarray, shape (M, 12)
    """
    pts = setup.fuzzy.premise_points
    X = np.zeros((n_rules(setup), 12))
    X[:, 10] = setup.fuzzy.local_model_yaw
    for i, row in enumerate(rule_table(setup)):
        for q, idx in enumerate(premise_indices(setup)):
            X[i, idx] = pts[q][row[q]]
    return X


def _drift_jacobian(x, quad):
    m = quad.mass
    jp, jt, js = quad.inertia
    dx, dy, dz = quad.translational_damping
    dp, dt, ds = quad.rotational_damping
    A = np.zeros((12, 12))
    A[0, 1] = A[2, 3] = A[4, 5] = A[6, 7] = A[8, 9] = A[10, 11] = 1.0
    A[1, 1], A[3, 3], A[5, 5] = -dx / m, -dy / m, -dz / m
    A[7, 7] = -dp / jp
    A[7, 9] = (jt - js) / jp * x[11]
    A[7, 11] = (jt - js) / jp * x[9]
    A[9, 9] = -dt / jt
    A[9, 11] = (js - jp) / jt * x[7]
    A[9, 7] = (js - jp) / jt * x[11]
    A[11, 11] = -ds / js
    A[11, 7] = (jp - jt) / js * x[9]
    A[11, 9] = (jp - jt) / js * x[7]
    return A


def _thrust_jacobian(x, thrust, quad):
    """d(g(X) [thrust, 0, 0, 0])/d(phi, theta); the yaw column is frozen (not returned)."""
    phi, th, psi = x[6], x[8], x[10]
    cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th)
    cp, sp = np.cos(psi), np.sin(psi)
    k = thrust / quad.mass
    J = np.zeros((12, 12))
    J[1, 6] = k * (-sf * st * cp + cf * sp)
    J[1, 8] = k * cf * ct * cp
    J[3, 6] = k * (-sf * st * sp - cf * cp)
    J[3, 8] = k * cf * ct * sp
    J[5, 6] = -k * sf * ct
    J[5, 8] = -k * cf * st
    return J


def linearize(x_op, setup: Setup):
    """Continuous-time local model (A, B) at one operating state.

    Parameters
    ----------
    x_op : array_like, shape (12,)
    setup : Setup

    Returns
    -------
    A : ndarray (12, 12)
        d(f + g U0)/dX ('trim') or df/dX ('paper'), yaw column frozen at zero.
    B : ndarray (12, 4)
        g(X_op).
    """
    x_op = np.asarray(x_op, dtype=float)
    quad = setup.quadrotor
    A = _drift_jacobian(x_op, quad)
    if setup.fuzzy.linearization == "trim":
        A = A + _thrust_jacobian(x_op, quadrotor.hover_input(quad)[0], quad)
    B = quadrotor.input_matrix(x_op, quad)
    return A, B


def local_linearizations(setup: Setup):
    """(A_i, B_i) of (23) for all M rules, continuous time: arrays (M, 12, 12), (M, 12, 4)."""
    A, B = zip(*(linearize(x, setup) for x in operating_points(setup)))
    return np.array(A), np.array(B)


def hover_linearization(setup: Setup):
    """(A_0, B_0) at hover: all premises zero, psi = local_model_yaw (not one of the 32 rules)."""
    x = np.zeros(12)
    x[10] = setup.fuzzy.local_model_yaw
    return linearize(x, setup)


def local_models(setup: Setup) -> list:
    """The M discrete local models X(k+1) = (I + h A_i) X + h B_i u, Y = C X of (23).

    Returns
    -------
    list of control.StateSpace, length M
    """
    return list(ts_model(setup))


def ts_model(setup: Setup, discrete: bool = True, rules: str = "fuzzy",
             linearizations=None) -> TSModel:
    """The paper's T-S model (23)-(24) as a :class:`qsec.ts.TSModel`.

    The exact Jacobians of :func:`local_linearizations`, the grades of :class:`FuzzyBases`
    and :func:`rule_table`, so ``weights(z)`` is :func:`memberships` at z.

    Parameters
    ----------
    setup : Setup
    discrete : bool
        Rules (I + h A_i, h B_i, C, 0) on dt = h (as :func:`local_models`), else (A_i, B_i, C, 0)
        in continuous time.
    rules : {'fuzzy', 'hover'}
        The 32 (64 with the yaw premise) rules, or one polytopic rule at hover
        (:func:`hover_linearization`).
    linearizations : tuple of ndarray, optional
        (A_i, B_i) already computed for ``rules`` (a leading axis of 1 for 'hover').

    Returns
    -------
    TSModel

    Examples
    --------
    >>> from qsec.model.params import paper_setup
    >>> m = ts_model(paper_setup())
    >>> len(m), m.premises[:2], m.dt
    (32, ('z_dot', 'phi'), 0.01)
    """
    if rules not in ("fuzzy", "hover"):
        raise ValueError(f"rules: must be 'fuzzy' or 'hover', got {rules!r}")
    if linearizations is None:
        linearizations = (local_linearizations(setup) if rules == "fuzzy"
                          else tuple(M[None] for M in hover_linearization(setup)))
    A, B = linearizations
    h = setup.h if discrete else 0.0
    if discrete:    # stacked, as the augmented models have always been built
        A, B = np.eye(12)[None] + h * A, h * B
    C, D = quadrotor.output_matrix(), np.zeros((6, 4))
    local = [control.ss(A[i], B[i], C, D, dt=h, states=list(quadrotor.STATE_NAMES),
                        inputs=list(quadrotor.INPUT_NAMES),
                        outputs=list(quadrotor.OUTPUT_NAMES), name=f"rule{i}")
             for i in range(A.shape[0])]
    if rules == "hover":
        return TSModel(local, names=["hover"])
    bases = FuzzyBases(setup)

    def grades(z):
        g2 = bases.grades(z)
        return np.column_stack([1.0 - g2, g2])

    return TSModel(local, premise_names(setup), grades, rule_table(setup),
                   names=[f"rule{i}" for i in range(A.shape[0])])


@dataclass(frozen=True)
class ApproximationErrors:
    """Measured epsilon_1..6 of Assumption 5 (``measured[q]`` = eps_{q+1}) beside the paper's."""

    measured: tuple
    paper: tuple
    samples: int
    region: dict

    def table(self):
        """A pandas DataFrame: epsilon, measured, paper."""
        import pandas as pd
        return pd.DataFrame({"epsilon": [f"eps{q + 1}" for q in range(6)],
                             "measured": self.measured, "paper": self.paper})


def _approximation_ratios(X, setup: Setup):
    """Per-sample |Delta f| / |X| and ||Delta g||_2 of Assumption 5 at states X (samples, 12)."""
    quad, h = setup.quadrotor, setup.h
    A, B = local_linearizations(setup)
    w = memberships(premise_variables(X, setup), setup)
    f_true = quadrotor.drift(X, quad)
    if setup.fuzzy.linearization == "trim":
        f_true = f_true + quadrotor.input_effect(X, quadrotor.hover_input(quad), quad)
    f_model = np.einsum("si,ijk,sk->sj", w, A, X)
    df = np.linalg.norm((f_true - f_model) * h, axis=1) / np.linalg.norm(X, axis=1)
    g_true = quadrotor.input_matrix(X, quad)
    g_model = np.einsum("si,ijk->sjk", w, B)
    dg = np.linalg.norm((g_true - g_model) * h, ord=2, axis=(1, 2))
    return df, dg


def approximation_errors(setup: Setup, samples: int = 20000, seed: int = 0) -> ApproximationErrors:
    """Measure epsilon_1..epsilon_6 of Assumption 5 over the operating region.

    Definitions (24)-(25): Delta f = (f~(X) - sum h_i A_i X) h with f~ = f + g U0 ('trim') or
    f ('paper'); Delta g = (g(X) - sum h_i B_i) h, and Delta g2 = Delta g C_fa has its norm;
    Delta C = Delta D = Delta j = 0 (C, D constant, sigma linear in X). Region: premises
    uniform between their points, x2, y2 in +-error_region_velocity, psi within
    +-error_region_yaw_halfwidth of local_model_yaw (between the yaw points with the yaw
    premise), psi2 in +-0.05 error_region_velocity, positions zero (they only lower the ratios).

    Returns
    -------
    ApproximationErrors
    """
    rng = np.random.default_rng(seed)
    fz = setup.fuzzy
    X = np.zeros((samples, 12))
    for q, idx in enumerate(PREMISE_INDICES):
        lo, hi = fz.premise_points[q]
        X[:, idx] = rng.uniform(lo, hi, samples)
    vmax = fz.error_region_velocity
    X[:, 1] = rng.uniform(-vmax, vmax, samples)
    X[:, 3] = rng.uniform(-vmax, vmax, samples)
    X[:, 10] = fz.local_model_yaw + rng.uniform(-1, 1, samples) * fz.error_region_yaw_halfwidth
    if fz.yaw_points is not None:       # drawn after the others: the paper's draws unchanged
        X[:, 10] = rng.uniform(fz.yaw_points[0], fz.yaw_points[1], samples)
    X[:, 11] = rng.uniform(-1, 1, samples) * 0.05 * vmax
    df, dg = _approximation_ratios(X, setup)
    eps = (float(df.max()), float(dg.max()), float(dg.max()), 0.0, 0.0, 0.0)
    region = {"velocity": vmax, "yaw_halfwidth": fz.error_region_yaw_halfwidth,
              "premise_points": [list(p) for p in fz.premise_points]}
    return ApproximationErrors(measured=eps, paper=PAPER_EPSILON, samples=samples, region=region)


def approximation_errors_along(states, setup: Setup, quantile: float = 1.0,
                               max_samples: int = 200000) -> ApproximationErrors:
    """epsilon_1..epsilon_6 of Assumption 5, the ratios of :func:`approximation_errors` at the
    visited states (positions included: |X| in the ratio depends on them).

    Parameters
    ----------
    states : array_like (..., 12)
        Plant states of a simulation (NaN rows of diverged runs are dropped).
    setup : Setup
    quantile : float
        1.0 (default) takes the largest ratio; below 1 a quantile (e.g. 0.99).
    max_samples : int
        Evenly thinned to at most this many states (deterministic).

    Returns
    -------
    ApproximationErrors
        ``region`` records 'flown', the number of states and the quantile.
    """
    if not 0.0 < quantile <= 1.0:
        raise ValueError(f"quantile: must lie in (0, 1], got {quantile}")
    X = np.asarray(states, dtype=float).reshape(-1, 12)
    X = X[np.all(np.isfinite(X), axis=1)]
    if X.shape[0] == 0:
        raise ValueError("states: no finite state to measure")
    if X.shape[0] > max_samples:
        X = X[np.linspace(0, X.shape[0] - 1, max_samples).astype(int)]
    df, dg = _approximation_ratios(X, setup)
    q = (lambda a: float(a.max())) if quantile == 1.0 else (
        lambda a: float(np.quantile(a, quantile)))
    eps = (q(df), q(dg), q(dg), 0.0, 0.0, 0.0)
    region = {"flown": True, "states": int(X.shape[0]), "quantile": float(quantile),
              "premise_points": [list(p) for p in setup.fuzzy.premise_points]}
    return ApproximationErrors(measured=eps, paper=PAPER_EPSILON, samples=int(X.shape[0]),
                               region=region)
