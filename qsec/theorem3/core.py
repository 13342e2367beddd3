"""Theorem 3 as printed: the closed loop (35), the LMIs (36)-(39), their size, and why
they cannot hold for the paper's example.

Floor 5. What is here
---------------------
* :class:`Theorem3Data`, :func:`theorem3_data`: the augmented local models (25), the
  reference model (16) and the weights of (18) that Theorem 3 needs, for any M and any d
  (or a small synthetic system).
* :func:`rule_matrices`: every matrix listed after (35) (and after (39)) for one rule
  (i, j, l, v) from given gains (numpy) or gain variables (cvxpy);
  :func:`uncertainty_structures`: the Delta-tilde structures of (35);
  :func:`closed_loop_step`: the right-hand side of (35).
* :func:`theorem3_size`: side and number of every LMI, scalar variables and the memory a
  solver needs, for any (M, d), *before* building.
* :func:`build_theorem3_lmis`: (36)-(39) in cvxpy, exactly as printed (see
  :data:`INTERPRETATIONS`); refuses (ValueError naming the size) above a memory budget.
* :func:`infeasibility_test`: a solver-free proof of infeasibility from the structure of
  (76) (:class:`ObstructionResult`), which says so when it does *not* apply.
* :func:`solve_with_scs`: the numerical confirmation with our own re-check of SCS's
  certificate; ``qsec theorem3`` (:mod:`qsec.cli.theorem3`) runs it and writes JSON.

Notation: n-bar = dim X-bar, n = 3 n-bar = dim X-tilde = [X-bar; e; X-bar_r], m outputs,
n_u inputs, n_w = dim v-bar (23), n_r = dim r (12), n_v = n_w + n_r = dim v-tilde_1.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import resource
import sys
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from qsec import lmi
from qsec.model.augmented import AugmentedModels, augmented_models
from qsec.model.fuzzy import PAPER_EPSILON
from qsec.gains import ObserverBasedDesign
from qsec.model.params import Setup, paper_setup

__all__ = ["INTERPRETATIONS", "Theorem3Data", "theorem3_data", "synthetic_data",
           "Theorem3Constants", "paper_constants", "RuleMatrices", "rule_matrices",
           "uncertainty_structures", "closed_loop_step", "mean_delay_free_matrix",
           "Theorem3Size", "theorem3_size", "paper_size", "data_size", "Theorem3Program",
           "build_theorem3_lmis", "ObstructionResult", "infeasibility_test",
           "solve_with_scs"]

INTERPRETATIONS = (
    "Dimensions: X-tilde = [X-bar; e; X-bar_r] with X-bar_r = [X_r; 0] of size n-bar (eq. (16)), so "
    "A-bar_r = diag(A_r, 0), B-bar_r = [I - A_r; 0]; v-tilde_1 = [v-bar (23); r (12)], n_v = 35.",
    "Q-tilde of (18) = [[Q2, 0, -Q2], [0, Q1, 0], [-Q2, 0, Q2]] with Q1, Q2 extended to n-bar "
    "(WeightParams: attack_estimation_weight, tracking_attack_weight).",
    "The 'deterministic' matrices A-tilde^{d2}_D, D-tilde^{d2}_D, D-tilde^{d2}_{x,D}, "
    "C-tilde^d_{j,D} print beta-tilde (a random variable); read as beta-bar.",
    "Index typos (matter only for M > 1): D-tilde^{d2}_{ijlv,D/R} print L_i, the error "
    "equation (15) gives L_j; A-tilde^{d1}_E and G-tilde_{2,E} print K_j (their D/R "
    "counterparts use K_l); A-tilde^{d2}_E prints C_i (D/R use C_v). indices='printed' "
    "(default in the LMIs) keeps the print, indices='derived' follows (15).",
    "Block shapes: diag{0, L_j, 0} (D-tilde_x, C-tilde) is n x (2 n-bar + m): zero blocks "
    "n-bar x n-bar, so Delta-D-tilde is (2 n-bar + m) x n and Delta-C-tilde has 2 n-bar + m "
    "entries; Delta-g-tilde_1 = diag{Dg, Dg, 0} with a n-bar x n_u zero block, so "
    "G-tilde_{1,2} have 3 n_u rows (zero rows change no feasibility).",
    "Slack sizes follow: M1, M3, M4, M5, M7, M8 are (2 n-bar + m)-square, M2 and M6 are "
    "n_v-square (they pair with the disturbance matrices D-tilde^{d2} as printed in (37)-(38); "
    "the proof (62) pairs M2 with D-tilde^{d2}_x, a typo in one of the two).",
    "(37) uses C-tilde_{j,E}, (38) uses C-tilde_{i,D} (L_i) as printed; (37)-(38) depend on "
    "one rule index only, so each is imposed once per rule (the duplicates over the other "
    "indices are identical constraints).",
    "N, O, Y, S, M, W are symmetric positive definite ('positive definite matrices' in "
    "Theorem 3); N^T = N in Lambda_8..Lambda_11.",
    "Strict inequalities (> 0, W > 0) are relaxed to >= 0 for the solver: infeasibility of "
    "the relaxation implies infeasibility of the strict LMIs.",
    "(76) prints P-tilde_1 and P-tilde_2 swapped against (75); the LMI (79) = (36) is the "
    "Schur complement of (75) with W-tilde_2^{-1} = diag{2P, P, P} for Xi-tilde and "
    "W-tilde_1^{-1} = diag{P x 7} for Pi-tilde; the infeasibility argument uses (36) itself.",
    "Delay bounds enter as (d_1M - d_1m + 1) S3 and (d_2M - d_2m + 1) S4 with d in samples "
    "(NetworkParams: 0.02 s read as 2 samples).",
    "epsilon_1..6, Theta_1..8, Theta_P, rho: Section V (0.05, 0.08, 0.05, 0, 0, 0; 1; 10; 10).",
)
"""Every reading we had to make to build (35)-(39) as printed."""


# ---------------------------------------------------------------------------------------
# data


@dataclass(frozen=True, eq=False)
class Theorem3Data:
    """The matrices Theorem 3 needs, for M rules.

    Attributes
    ----------
    A, B, C : ndarray (M, nb, nb), (M, nb, nu), (M, m, nb)
        A-bar_i, B-bar_i, C-bar_i of (25).
    G, D, E : ndarray (nb, nw), (m, nw), (nb, nb)
        G-bar, D-bar, E-bar of (25).
    Ar, Br : ndarray (nb, nb), (nb, nr)
        A-bar_r, B-bar_r of (16).
    Q1, Q2 : ndarray (nb, nb)
        Weights of (14) on the estimation error and the tracking error.
    controlled : slice
        States that B-bar reaches directly (the plant X); the rest (attack models) must have
        zero rows in B-bar and zero entries of A-bar below the controlled block (checked).
    label : str
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    G: np.ndarray
    D: np.ndarray
    E: np.ndarray
    Ar: np.ndarray
    Br: np.ndarray
    Q1: np.ndarray
    Q2: np.ndarray
    controlled: slice
    label: str = ""

    def __post_init__(self):
        A = np.asarray(self.A, float)
        if A.ndim != 3 or A.shape[1] != A.shape[2]:
            raise ValueError(f"Theorem3Data.A: must be (M, nb, nb), got {A.shape}")
        M, nb = A.shape[0], A.shape[1]
        checks = {"B": (M, nb, None), "C": (M, None, nb), "G": (nb, None), "D": (None, None),
                  "E": (nb, nb), "Ar": (nb, nb), "Br": (nb, None), "Q1": (nb, nb), "Q2": (nb, nb)}
        for name, want in checks.items():
            arr = np.asarray(getattr(self, name), float)
            if arr.ndim != len(want) or any(w is not None and s != w for s, w in zip(arr.shape, want)):
                raise ValueError(f"Theorem3Data.{name}: shape {arr.shape} does not fit {want} "
                                 f"(M={M}, nb={nb})")
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "A", A)
        if self.D.shape != (self.C.shape[1], self.G.shape[1]):
            raise ValueError(f"Theorem3Data.D: must be (m, nw) = {(self.C.shape[1], self.G.shape[1])}")
        for name in ("Q1", "Q2"):
            q = getattr(self, name)
            if not np.allclose(q, q.T) or np.linalg.eigvalsh((q + q.T) / 2)[0] < -1e-12:
                raise ValueError(f"Theorem3Data.{name}: must be symmetric positive semidefinite")
        c = self.controlled
        rest = np.ones(nb, bool)
        rest[c] = False
        if np.any(self.B[:, rest] != 0) or np.any(self.A[:, rest][:, :, ~rest] != 0):
            raise ValueError("Theorem3Data.controlled: B-bar must vanish outside the controlled "
                             "states and A-bar below the controlled block (block-triangular)")

    @property
    def n_rules(self) -> int:
        return self.A.shape[0]

    @property
    def nb(self) -> int:
        return self.A.shape[1]

    @property
    def nu(self) -> int:
        return self.B.shape[2]

    @property
    def m(self) -> int:
        return self.C.shape[1]

    @property
    def nw(self) -> int:
        return self.G.shape[1]

    @property
    def nr(self) -> int:
        return self.Br.shape[1]

    @property
    def n(self) -> int:
        """dim X-tilde = 3 n-bar."""
        return 3 * self.nb

    @property
    def nv(self) -> int:
        """dim v-tilde_1 = n_w + n_r."""
        return self.nw + self.nr

    @property
    def Q_tilde(self) -> np.ndarray:
        """Q-tilde of (18): [[Q2, 0, -Q2], [0, Q1, 0], [-Q2, 0, Q2]]."""
        Z = np.zeros_like(self.Q1)
        return np.block([[self.Q2, Z, -self.Q2], [Z, self.Q1, Z], [-self.Q2, Z, self.Q2]])


def theorem3_data(setup: Setup, models: AugmentedModels | None = None,
                  attack_states: bool = True, rules: str = "hover") -> Theorem3Data:
    """Theorem 3's matrices for the paper's example, eqs. (16), (18), (25).

    Parameters
    ----------
    setup : Setup
    models : AugmentedModels, optional
        Default ``augmented_models(setup, attack_states, rules)``.
    attack_states : bool
    rules : {'hover', 'fuzzy'}
        'hover': M = 1 (smallest faithful instance); 'fuzzy': the 32 rules.

    Returns
    -------
    Theorem3Data
    """
    if models is None:
        models = augmented_models(setup, attack_states=attack_states, rules=rules)
    nb = models.n_states
    Ar = np.zeros((nb, nb))
    A_r = np.asarray(setup.reference.reference_model_matrix)
    Ar[:12, :12] = A_r
    Br = np.zeros((nb, 12))
    Br[:12] = np.eye(12) - A_r
    q1 = setup.weights.estimation_diagonal(nb)
    q2 = setup.weights.tracking_diagonal(nb)
    label = (f"paper example, M={models.n_rules}, d={models.lag}, "
             f"{'with' if models.attack_states else 'without'} attack states")
    return Theorem3Data(A=models.A, B=models.B, C=models.C, G=models.G, D=models.D, E=models.E,
                        Ar=Ar, Br=Br, Q1=np.diag(q1), Q2=np.diag(q2), controlled=models.plant,
                        label=label)


def synthetic_data(plant_pole: float = 0.2, attack_mode: float | None = None,
                   reference_pole: float = 0.1, label: str = "") -> Theorem3Data:
    """A two-state plant (x+ = plant_pole x + u), optionally with one attack-like mode.

    The smallest system on which (36)-(39) can be built; used in tests and CI.

    Parameters
    ----------
    plant_pole : float
        Both plant states have this eigenvalue; the input reaches both.
    attack_mode : float, optional
        If given, a third state with this eigenvalue that feeds the plant (like A_fa) but
        that the input cannot reach (like the attack models of (25)).
    reference_pole : float
        A-bar_r = reference_pole on the plant states.

    Returns
    -------
    Theorem3Data
    """
    nb = 2 if attack_mode is None else 3
    A = np.zeros((1, nb, nb))
    A[0, :2, :2] = plant_pole * np.eye(2)
    B = np.zeros((1, nb, 1))
    B[0, :2, 0] = [1.0, 0.5]
    C = np.zeros((1, 1, nb))
    C[0, 0, 0] = 1.0
    if attack_mode is not None:
        A[0, 0, 2] = 0.5
        A[0, 2, 2] = attack_mode
        C[0, 0, 2] = 1.0
    nw = nb + 1
    G = np.zeros((nb, nw))
    G[:, :nb] = 0.1 * np.eye(nb)
    D = np.zeros((1, nw))
    D[0, nb] = 1.0
    E = np.zeros((nb, nb))
    E[:2, :2] = 0.01 * np.eye(2)
    Ar = np.zeros((nb, nb))
    Ar[:2, :2] = reference_pole * np.eye(2)
    Br = np.zeros((nb, 2))
    Br[:2] = (1 - reference_pole) * np.eye(2)
    Q = 1e-2 * np.eye(nb)
    return Theorem3Data(A=A, B=B, C=C, G=G, D=D, E=E, Ar=Ar, Br=Br, Q1=Q, Q2=Q,
                        controlled=slice(0, 2), label=label or
                        f"synthetic: plant pole {plant_pole}, attack mode {attack_mode}")


@dataclass(frozen=True)
class Theorem3Constants:
    """The given scalars of Theorem 3 and of the network.

    Attributes
    ----------
    theta : tuple of 8 floats
        Theta_1..Theta_8 > 0.
    theta_p : float
        Theta_P > 0.
    epsilon : tuple of 6 floats
        epsilon_1..epsilon_6 >= 0 of Assumption 5.
    rho : float
        Attenuation level > 0.
    delta_bar, beta_bar : float
        Delay probabilities in [0, 1].
    downlink_bounds, uplink_bounds : (int, int)
        (d_1m, d_1M), (d_2m, d_2M) in samples.
    h : float
        Sampling period.
    """

    theta: tuple = (1.0,) * 8
    theta_p: float = 10.0
    epsilon: tuple = PAPER_EPSILON
    rho: float = 10.0
    delta_bar: float = 0.05
    beta_bar: float = 0.05
    downlink_bounds: tuple = (0, 2)
    uplink_bounds: tuple = (0, 2)
    h: float = 0.01

    def __post_init__(self):
        o = "Theorem3Constants"
        th = tuple(float(t) for t in self.theta)
        if len(th) != 8 or min(th) <= 0:
            raise ValueError(f"{o}.theta: need 8 values > 0 (Theta_1..Theta_8), got {th}")
        object.__setattr__(self, "theta", th)
        ep = tuple(float(e) for e in self.epsilon)
        if len(ep) != 6 or min(ep) < 0:
            raise ValueError(f"{o}.epsilon: need 6 values >= 0 (Assumption 5), got {ep}")
        object.__setattr__(self, "epsilon", ep)
        for name in ("theta_p", "rho", "h"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{o}.{name}: must be > 0, got {getattr(self, name)}")
        for name in ("delta_bar", "beta_bar"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"{o}.{name}: must lie in [0, 1], got {getattr(self, name)}")
        for name in ("downlink_bounds", "uplink_bounds"):
            lo, hi = getattr(self, name)
            if int(lo) != lo or int(hi) != hi or not 0 <= lo <= hi:
                raise ValueError(f"{o}.{name}: need integers 0 <= d_m <= d_M, got {(lo, hi)}")

    @property
    def delta_star(self) -> float:
        """delta* = sqrt(delta-bar (1 - delta-bar)), after (39)."""
        return math.sqrt(self.delta_bar * (1 - self.delta_bar))

    @property
    def beta_star(self) -> float:
        """beta* = sqrt(beta-bar (1 - beta-bar)), after (39)."""
        return math.sqrt(self.beta_bar * (1 - self.beta_bar))


def paper_constants(setup: Setup, epsilon=None) -> Theorem3Constants:
    """Section V's constants: Theta_i = 1, Theta_P = 10, epsilon as printed, rho = 10.

    Parameters
    ----------
    setup : Setup
        Supplies rho, delta-bar, beta-bar, the delay bounds and h.
    epsilon : sequence of 6 floats, optional
        Default the printed (0.05, 0.08, 0.05, 0, 0, 0); pass the measured values of
        :func:`qsec.fuzzy.approximation_errors` to use those.
    """
    net = setup.network
    return Theorem3Constants(theta=(1.0,) * 8, theta_p=10.0,
                             epsilon=PAPER_EPSILON if epsilon is None else tuple(epsilon),
                             rho=setup.weights.prescribed_attenuation,
                             delta_bar=net.downlink_delay_probability,
                             beta_bar=net.uplink_delay_probability,
                             downlink_bounds=net.downlink_delay_bounds,
                             uplink_bounds=net.uplink_delay_bounds, h=setup.h)


# ---------------------------------------------------------------------------------------
# the matrices after (35)


def _any_expr(items) -> bool:
    return any(lmi.is_expression(x) for x in items)


def _bmat(rows):
    """np.block or cvxpy.bmat, whichever the blocks need."""
    flat = [b for row in rows for b in row]
    if _any_expr(flat):
        import cvxpy as cp
        return cp.bmat(rows)
    return np.block(rows)


@dataclass(frozen=True, eq=False)
class RuleMatrices:
    """The matrices of (35) for one rule (i, j, l, v), plus the 'E' matrices of (36)-(39).

    Time-varying matrices are stored as their coefficient: A_R(kh) = delta-tilde(kh) *
    ``A_R_delta`` + beta-tilde(kh) * ``A_R_beta``; every other ``*_R`` is the coefficient
    of delta-tilde (``A_d1_R``, ``G1_R``, ``G2_R``) or beta-tilde (the rest).
    Shapes (n = 3 n-bar, n_v = n_w + n_r, n_x = 2 n-bar + m): A_*: n x n; D_*: n x n_v;
    G1_*, G2_*: 3 n_u x n; Dx_*, C_*: n x n_x; E_tilde: n x n.
    """

    A_D: object
    A_R_delta: object
    A_R_beta: object
    A_d1_D: object
    A_d1_R: object
    A_d2_D: object
    A_d2_R: object
    D_D: object
    D_R: object
    D_d2_D: object
    D_d2_R: object
    E_tilde: object
    G1_D: object
    G1_R: object
    G2_D: object
    G2_R: object
    Dx_D: object
    Dx_R: object
    Dx_d2_D: object
    Dx_d2_R: object
    C_D: object
    C_R: object
    Cd_D: object
    Cd_R: object
    A_E: object
    A_d1_E: object
    A_d2_E: object
    D_E: object
    D_d2_E: object
    G1_E: object
    G2_E: object
    Dx_E: object
    Dx_d2_E: object
    C_E: object
    Cd_E: object
    C_iD: object
    Cd_iD: object
    indices: tuple
    convention: str


def _gain_lists(gains, data: Theorem3Data):
    """(K1, K2, L) as per-rule lists from an ObserverBasedDesign or a (K1, K2, L) tuple."""
    if isinstance(gains, ObserverBasedDesign):
        K1, K2, L = gains.K1, gains.K2, gains.L
    else:
        K1, K2, L = gains
    out = []
    for name, g, shape in (("K1", K1, (data.nu, data.nb)), ("K2", K2, (data.nu, data.nb)),
                           ("L", L, (data.nb, data.m))):
        if isinstance(g, (list, tuple)):
            lst = list(g)
        elif lmi.is_expression(g):
            lst = [g]
        else:
            arr = np.asarray(g, float)
            lst = [arr] if arr.ndim == 2 else [arr[k] for k in range(arr.shape[0])]
        for x in lst:
            if tuple(x.shape) != shape:
                raise ValueError(f"gains.{name}: each rule's gain must be {shape}, got {tuple(x.shape)}")
        if len(lst) not in (1, data.n_rules):
            raise ValueError(f"gains.{name}: need 1 or M={data.n_rules} rules, got {len(lst)}")
        out.append(lst)
    return out


def rule_matrices(data: Theorem3Data, gains, i: int, j: int, l: int, v: int,
                  constants: Theorem3Constants, indices: str = "printed") -> RuleMatrices:
    """Every matrix listed after (35) and after (39) for rule (i, j, l, v).

    Parameters
    ----------
    data : Theorem3Data
    gains : ObserverBasedDesign or (K1, K2, L)
        Per-rule numpy gains or cvxpy variables (lists of length M, or single/common).
    i, j, l, v : int
        Rule indices (0-based): plant i, controller/observer j, delayed controller l,
        delayed output v, as in (35).
    constants : Theorem3Constants
        delta-bar, beta-bar (delta*, beta*).
    indices : {'printed', 'derived'}
        'printed': the index letters as printed after (35)/(39); 'derived': as the error
        equation (15) gives them (see :data:`INTERPRETATIONS`). Identical when M = 1.

    Returns
    -------
    RuleMatrices
    """
    if indices not in ("printed", "derived"):
        raise ValueError(f"indices: must be 'printed' or 'derived', got {indices!r}")
    M = data.n_rules
    for name, k in (("i", i), ("j", j), ("l", l), ("v", v)):
        if not 0 <= int(k) < M:
            raise ValueError(f"{name}: rule index must lie in 0..{M - 1}, got {k}")
    K1s, K2s, Ls = _gain_lists(gains, data)
    pick = lambda lst, k: lst[k if len(lst) > 1 else 0]  # noqa: E731
    Kb = lambda k: pick(K1s, k) + pick(K2s, k)  # noqa: E731
    K2 = lambda k: pick(K2s, k)  # noqa: E731
    L = lambda k: pick(Ls, k)  # noqa: E731
    Ai, Aj, Bi, Bj = data.A[i], data.A[j], data.B[i], data.B[j]
    Ci, Cj, Cv = data.C[i], data.C[j], data.C[v]
    nb, nu, m, nw, nr = data.nb, data.nu, data.m, data.nw, data.nr
    db, bb = constants.delta_bar, constants.beta_bar
    ds, bs = constants.delta_star, constants.beta_star
    Z = np.zeros((nb, nb))
    Zr = lambda rows, cols: np.zeros((rows, cols))  # noqa: E731
    Dbar, Gbar = data.D, data.G
    derived = indices == "derived"
    j_d1E = l if derived else j      # A^{d1}_E, G_{2,E}: printed K_j
    v_d2E = v if derived else i      # A^{d2}_E: printed C_i
    j_Dd2 = j if derived else i      # D^{d2}_{D,R}: printed L_i

    def T1(Bm, k):
        """[[B Kb_k, -B Kb_k, -B K2_k], same, [0, 0, 0]] (A^{d1} pattern)."""
        a, b = Bm @ Kb(k), Bm @ K2(k)
        return _bmat([[a, -a, -b], [a, -a, -b], [Z, Z, Z]])

    def T2(k):
        """[[Kb_k, -Kb_k, -K2_k], same, [0, 0, 0]] (G-tilde pattern, 3 n_u rows)."""
        a, b = Kb(k), K2(k)
        z = Zr(nu, nb)
        return _bmat([[a, -a, -b], [a, -a, -b], [z, z, z]])

    def lower_left(X):
        """[[0, 0, 0], [X, 0, 0], [0, 0, 0]] with X n-bar x n-bar."""
        return _bmat([[Z, Z, Z], [X, Z, Z], [Z, Z, Z]])

    def dist_mid(X):
        """[[0, 0], [X, 0], [0, 0]] with X n-bar x n_w: n x n_v."""
        return _bmat([[Zr(nb, nw), Zr(nb, nr)], [X, Zr(nb, nr)], [Zr(nb, nw), Zr(nb, nr)]])

    def diag_mid(X):
        """diag{0_{nb x nb}, X (n-bar x m), 0_{nb x nb}}: n x (2 n-bar + m)."""
        return _bmat([[Z, Zr(nb, m), Z], [Zr(nb, nb), X, Zr(nb, nb)], [Z, Zr(nb, m), Z]])

    BKj, BK2j = Bi @ Kb(j), Bi @ K2(j)
    Bdiff = (1 - db) * Bi - Bj
    A_D = _bmat([
        [Ai + (1 - db) * BKj, -(1 - db) * BKj, -(1 - db) * BK2j],
        [Bdiff @ Kb(j) - L(j) @ ((1 - bb) * Ci - Cj) + Ai - Aj,
         Aj - L(j) @ Cj - Bdiff @ Kb(j), -(Bdiff @ K2(j))],
        [Z, Z, data.Ar]])
    A_R_delta = _bmat([[-BKj, BKj, BK2j], [-BKj, BKj, BK2j], [Z, Z, Z]])
    A_R_beta = lower_left(L(j) @ Ci)
    A_E = _bmat([[-ds * BKj, ds * BKj, ds * BK2j],
                 [-ds * BKj + bs * (L(j) @ Ci), ds * BKj, ds * BK2j], [Z, Z, Z]])
    E_tilde = np.block([[data.E, Z, Z], [data.E, Z, Z], [Z, Z, Z]])
    LjD = L(j) @ Dbar
    D_D = _bmat([[Gbar, Zr(nb, nr)], [Gbar - (1 - bb) * LjD, Zr(nb, nr)],
                 [Zr(nb, nw), data.Br]])
    LdD = L(j_Dd2) @ Dbar
    return RuleMatrices(
        A_D=A_D, A_R_delta=A_R_delta, A_R_beta=A_R_beta,
        A_d1_D=db * T1(Bi, l), A_d1_R=T1(Bi, l),
        A_d2_D=lower_left(-bb * (L(j) @ Cv)), A_d2_R=lower_left(-(L(j) @ Cv)),
        D_D=D_D, D_R=dist_mid(LjD),
        D_d2_D=dist_mid(-bb * LdD), D_d2_R=dist_mid(-LdD),
        E_tilde=E_tilde,
        G1_D=(1 - db) * T2(j), G1_R=-T2(j), G2_D=db * T2(l), G2_R=T2(l),
        Dx_D=diag_mid(-(1 - bb) * L(j)), Dx_R=diag_mid(L(j)),
        Dx_d2_D=diag_mid(-bb * L(j)), Dx_d2_R=diag_mid(-L(j)),
        C_D=diag_mid(-(1 - bb) * L(j)), C_R=diag_mid(L(j)),
        Cd_D=diag_mid(-bb * L(j)), Cd_R=diag_mid(-L(j)),
        A_E=A_E, A_d1_E=ds * T1(Bi, j_d1E), A_d2_E=lower_left(-bs * (L(j) @ data.C[v_d2E])),
        D_E=dist_mid(bs * LjD), D_d2_E=dist_mid(-bs * LjD),
        G1_E=-ds * T2(j), G2_E=ds * T2(j_d1E),
        Dx_E=diag_mid(bs * L(j)), Dx_d2_E=diag_mid(-bs * L(j)),
        C_E=diag_mid(bs * L(j)), Cd_E=diag_mid(-bs * L(j)),
        C_iD=diag_mid(-(1 - bb) * L(i)), Cd_iD=diag_mid(-bb * L(i)),
        indices=(i, j, l, v), convention=indices)


def uncertainty_structures(data: Theorem3Data, delta_f=None, delta_g=None, delta_C=None,
                           delta_D=None, delta_j=None) -> dict:
    """The Delta-tilde structures after (35) from the Delta-bar terms of (25).

    Parameters
    ----------
    data : Theorem3Data
    delta_f : ndarray (nb,), optional
        Delta-f-bar(X-bar).
    delta_g : ndarray (nb, nu), optional
        Delta-g-bar_1(X).
    delta_C : ndarray (m,), optional
        Delta-C-bar(X-bar).
    delta_D : ndarray (m, nb), optional
        Delta-D-bar(X-bar).
    delta_j : ndarray (nb,), optional
        Delta-j-bar(X-bar). Missing terms are zero. Delta-g-bar_2 (nb x nb) is lifted by
        the returned function 'g2'.

    Returns
    -------
    dict
        'f': [Df; Df; 0] (n,), 'g1': diag{Dg, Dg, 0_{nb x nu}} (n x 3 nu),
        'C': [0; DC; 0] (2 nb + m,), 'D': [[0,0,0],[DD,0,0],[0,0,0]] ((2 nb + m) x n),
        'j': [Dj; Dj; 0] (n,), and the function 'g2' mapping Delta-g-bar_2 (nb x nb) to
        [[Dg2, 0, 0], [Dg2, 0, 0], [0, 0, 0]] (n x n).
    """
    nb, nu, m = data.nb, data.nu, data.m
    z = np.zeros(nb)
    df = np.zeros(nb) if delta_f is None else np.asarray(delta_f, float)
    dg = np.zeros((nb, nu)) if delta_g is None else np.asarray(delta_g, float)
    dc = np.zeros(m) if delta_C is None else np.asarray(delta_C, float)
    dd = np.zeros((m, nb)) if delta_D is None else np.asarray(delta_D, float)
    dj = np.zeros(nb) if delta_j is None else np.asarray(delta_j, float)
    Zg = np.zeros((nb, nu))
    g1 = np.block([[dg, Zg, Zg], [Zg, dg, Zg], [Zg, Zg, Zg]])
    D = np.zeros((2 * nb + m, 3 * nb))
    D[nb:nb + m, :nb] = dd

    def g2(dg2):
        dg2 = np.asarray(dg2, float)
        Z = np.zeros((nb, nb))
        return np.block([[dg2, Z, Z], [dg2, Z, Z], [Z, Z, Z]])

    return {"f": np.concatenate([df, df, z]), "g1": g1,
            "C": np.concatenate([z, dc, z]), "D": D, "j": np.concatenate([dj, dj, z]), "g2": g2}


def closed_loop_step(rm: RuleMatrices, X, X_d1, X_d2, v1, v1_d2, delta: float, beta: float,
                     constants: Theorem3Constants, dW: float = 0.0, unc: dict | None = None,
                     dg2=None, X_d2_unc: dict | None = None):
    """Right-hand side of (35) for one rule: X-tilde((k+1)h).

    Parameters
    ----------
    rm : RuleMatrices (numeric)
    X, X_d1, X_d2 : ndarray (n,)
        X-tilde(kh), X-tilde(kh - tau_1), X-tilde(kh - tau_2).
    v1, v1_d2 : ndarray (n_v,)
        v-tilde_1(kh), v-tilde_1(kh - tau_2).
    delta, beta : float
        Realized delta(kh), beta(k) (0 or 1).
    constants : Theorem3Constants
    dW : float
        Wiener increment.
    unc, X_d2_unc : dict, optional
        :func:`uncertainty_structures` at kh and at kh - tau_2 (default none).
    dg2 : ndarray (nb, nb), optional
        Delta-g-bar_2.

    Returns
    -------
    ndarray (n,)
    """
    dt = delta - constants.delta_bar
    bt = beta - constants.beta_bar
    A = rm.A_D + dt * rm.A_R_delta + bt * rm.A_R_beta
    Ad1 = rm.A_d1_D + dt * rm.A_d1_R
    Ad2 = rm.A_d2_D + bt * rm.A_d2_R
    out = (A @ X + Ad1 @ X_d1 + Ad2 @ X_d2 + (rm.D_D + bt * rm.D_R) @ v1
           + (rm.D_d2_D + bt * rm.D_d2_R) @ v1_d2 + rm.E_tilde @ X * dW)
    if unc is not None:
        Dg1 = unc["g1"]
        out = out + Dg1 @ ((rm.G1_D + dt * rm.G1_R) @ X + (rm.G2_D + dt * rm.G2_R) @ X_d1)
        out = out + (rm.Dx_D + bt * rm.Dx_R) @ unc["D"] @ X + unc["f"]
        out = out + (rm.C_D + bt * rm.C_R) @ unc["C"] + unc["j"] * dW
        if dg2 is not None:
            out = out + unc["g2"](dg2) @ X
    if X_d2_unc is not None:
        out = out + (rm.Dx_d2_D + bt * rm.Dx_d2_R) @ X_d2_unc["D"] @ X_d2
        out = out + (rm.Cd_D + bt * rm.Cd_R) @ X_d2_unc["C"]
    return out


def mean_delay_free_matrix(rm: RuleMatrices):
    """A_s = A-tilde_D + A-tilde^{d1}_D + A-tilde^{d2}_D: the matrix of the test vector
    [x, x, x, 0, 0, 0, 0] in (36)/(76) (the mean closed loop with the delays set to zero)."""
    return rm.A_D + rm.A_d1_D + rm.A_d2_D


# ---------------------------------------------------------------------------------------
# size


def _tri(s: int) -> int:
    return s * (s + 1) // 2


@dataclass(frozen=True)
class Theorem3Size:
    """Size of (36)-(39) for one (M, n-bar, ...), computed without building anything.

    ``lmis`` maps a name to (side, count); ``scalar_variables`` counts W, S1..S4, M1..M8,
    the per-rule N1, N2, O1, O2, Y1, Y2, Y3 (symmetric) and the gains K1, K2, L.
    """

    n_rules: int
    nb: int
    n: int
    nv: int
    lmi36_side: int
    n_lmi36: int
    lmis: dict
    scalar_variables: int
    cone_entries: int
    memory_scs: float
    memory_clarabel: float

    def as_row(self) -> dict:
        """A flat dict for tables."""
        return {"M": self.n_rules, "n_bar": self.nb, "side (36)": self.lmi36_side,
                "LMIs (36)": self.n_lmi36,
                "all LMIs": int(sum(c for _, c in self.lmis.values())),
                "scalar variables": self.scalar_variables,
                "SCS memory (GiB)": self.memory_scs / 2**30}


def theorem3_size(n_rules: int, nb: int, nu: int = 4, m: int = 6, nw: int = 23,
                  nr: int = 12) -> Theorem3Size:
    """Side and number of every LMI of (36)-(39), scalar variables, solver memory.

    Parameters
    ----------
    n_rules : int
        M.
    nb : int
        n-bar = dim X-bar (12 + 5(d+1) with attack states, 12 without).
    nu, m, nw, nr : int
        Inputs, outputs, dim v-bar, dim r.

    Returns
    -------
    Theorem3Size
        (36) has side 5n + 2 n_v (Lambda-tilde*) + 7n (W-tilde_1) + 3n (W-tilde_2)
        = 15 n + 2 n_v with n = 3 n-bar.
    """
    for name, val in (("n_rules", n_rules), ("nb", nb), ("nu", nu), ("m", m), ("nw", nw),
                      ("nr", nr)):
        if int(val) != val or val < 1:
            raise ValueError(f"{name}: must be a positive integer, got {val}")
    M = int(n_rules)
    n, nv, nx = 3 * nb, nw + nr, 2 * nb + m
    ng = 3 * nu
    side36 = 15 * n + 2 * nv
    M4 = M ** 4
    lmis = {
        "(36)": (side36, M4),
        "(37) M1, M3, M4 Schur": (nx + n, 3 * M),
        "(37) M2 Schur": (nv + n, M),
        "(37) Theta_P": (2 * n, 1),
        "(37) M_k <= Theta_k I, k=1..4": (None, 4),
        "(38) M5, M7, M8 Schur": (nx + n, 3 * M),
        "(38) M6 Schur": (nv + n, M),
        "(38) M_k <= Theta_k I, k=5..8": (None, 4),
        "(39) Y1, Y2": (n + 2 * ng, 2 * M4),
        "(39) Y3": (2 * n, M4),
        "W, S1..S4 > 0": (n, 5),
        "M1..M8 > 0": (None, 8),
        "N1, N2, O1, O2 > 0": (n, 4 * M4),
    }
    msides = [nx, nv, nx, nx, nx, nv, nx, nx]
    entries = 0
    for name, (side, count) in lmis.items():
        if side is None:
            if "k=1..4" in name:
                entries += sum(_tri(s) for s in msides[:4])
            elif "k=5..8" in name:
                entries += sum(_tri(s) for s in msides[4:])
            else:
                entries += sum(_tri(s) for s in msides)
        else:
            entries += count * _tri(side)
    variables = (5 * _tri(n) + sum(_tri(s) for s in msides) + 7 * M4 * _tri(n)
                 + M * (2 * nu * nb + nb * m))
    lmis_out = {k: (v[0] if v[0] is not None else "M_k side", v[1]) for k, v in lmis.items()}
    return Theorem3Size(n_rules=M, nb=nb, n=n, nv=nv, lmi36_side=side36, n_lmi36=M4,
                        lmis=lmis_out, scalar_variables=int(variables), cone_entries=int(entries),
                        memory_scs=entries * lmi.SCS_BYTES_PER_CONE_ENTRY,
                        memory_clarabel=float(sum(
                            c * 8.0 * _tri(s) ** 2 for s, c in lmis.values() if s is not None)))


def paper_size(n_rules: int, lag: int, attack_states: bool = True) -> Theorem3Size:
    """:func:`theorem3_size` for the paper's example: n-bar = 12 + 5(d+1) (or 12), m = 6,
    n_u = 4, n_w = 23, n_r = 12.

    Examples
    --------
    >>> paper_size(1, 3).lmi36_side
    1510
    """
    if int(lag) != lag or lag < 0:
        raise ValueError(f"lag: must be an integer >= 0, got {lag}")
    nb = 12 + 5 * (lag + 1) if attack_states else 12
    return theorem3_size(n_rules, nb)


def data_size(data: Theorem3Data) -> Theorem3Size:
    """:func:`theorem3_size` for a :class:`Theorem3Data`."""
    return theorem3_size(data.n_rules, data.nb, data.nu, data.m, data.nw, data.nr)


# ---------------------------------------------------------------------------------------
# the LMIs


@dataclass(eq=False)
class Theorem3Program:
    """The cvxpy feasibility problem (36)-(39) and its parts.

    Attributes
    ----------
    problem : cvxpy.Problem
    variables : dict
        'W', 'S' (4), 'M' (8), 'K1', 'K2', 'L' (lists per rule), and per rule (i, j, l, v)
        'N1', 'N2', 'O1', 'O2', 'Y1', 'Y2', 'Y3' (dicts keyed by the tuple).
    lmis : dict
        name -> list of (symmetric cvxpy expression F, sense) with sense '<=0' or '>=0'.
    size : Theorem3Size
    """

    problem: object
    variables: dict
    lmis: dict
    size: Theorem3Size
    data: Theorem3Data
    constants: Theorem3Constants

    def max_violation(self) -> dict:
        """After a solve: worst eigenvalue violation of every LMI group at the returned point
        (max eigenvalue for '<= 0', -min eigenvalue for '>= 0'), from the assembled
        numeric matrices (our re-check; SCS's own residuals are not used)."""
        out = {}
        for name, items in self.lmis.items():
            worst = -math.inf
            for F, sense in items:
                val = np.asarray(F.value, float)
                w = np.linalg.eigvalsh((val + val.T) / 2)
                worst = max(worst, w[-1] if sense == "<=0" else -w[0])
            out[name] = float(worst)
        return out


def build_theorem3_lmis(data: Theorem3Data, constants: Theorem3Constants,
                        memory_budget: float | None = None, indices: str = "printed",
                        budget_fraction: float = 0.5) -> Theorem3Program:
    """Build the LMIs (36)-(39) of Theorem 3, exactly as printed, as a cvxpy problem.

    The block matrix of (36) has the Gamma_2 block order [X, X_tau1, X_tau2, v1, v1_tau2,
    sum eta_1, sum eta_2] (Lambda-tilde*), then the seven W's of W-tilde_1 and the three
    blocks of W-tilde_2 = diag{W/2, W, W}; it is assembled from its upper triangle by
    :func:`qsec.lmi.symmetric_block_matrix`. Every reading is listed in
    :data:`INTERPRETATIONS`.

    Parameters
    ----------
    data : Theorem3Data
    constants : Theorem3Constants
    memory_budget : float, optional
        Bytes; default ``budget_fraction`` of this machine's available memory.
    indices : {'printed', 'derived'}
        Index letters of the rule matrices (:func:`rule_matrices`).
    budget_fraction : float

    Returns
    -------
    Theorem3Program

    Raises
    ------
    ValueError
        If the SCS memory estimate of :func:`theorem3_size` exceeds the budget (the message
        names the number and side of the LMIs), before anything is built.
    """
    import cvxpy as cp

    size = data_size(data)
    budget = lmi.default_memory_budget(budget_fraction) if memory_budget is None else memory_budget
    lmi.require_within_budget(
        size.memory_scs, budget,
        f"Theorem 3 with M={size.n_rules}, n-bar={size.nb}: {size.n_lmi36} LMIs (36) of side "
        f"{size.lmi36_side}, {size.scalar_variables:,} scalar variables")
    M, nb, nu, m = data.n_rules, data.nb, data.nu, data.m
    n, nv, nx, ng = data.n, data.nv, 2 * nb + m, 3 * nu
    c = constants
    th, tp, e = c.theta, c.theta_p, c.epsilon
    I = np.eye(n)
    W = cp.Variable((n, n), symmetric=True, name="W")
    S = [cp.Variable((n, n), symmetric=True, name=f"S{k + 1}") for k in range(4)]
    msides = [nx, nv, nx, nx, nx, nv, nx, nx]
    Mv = [cp.Variable((s, s), symmetric=True, name=f"M{k + 1}") for k, s in enumerate(msides)]
    K1 = [cp.Variable((nu, nb), name=f"K1_{j}") for j in range(M)]
    K2 = [cp.Variable((nu, nb), name=f"K2_{j}") for j in range(M)]
    L = [cp.Variable((nb, m), name=f"L_{j}") for j in range(M)]
    gains = (K1, K2, L)
    per_rule = {k: {} for k in ("N1", "N2", "O1", "O2", "Y1", "Y2", "Y3")}
    lmis = {"(36)": [], "(37)": [], "(38)": [], "(39)": [], "positivity": []}

    d1 = c.downlink_bounds[1] - c.downlink_bounds[0] + 1
    d2 = c.uplink_bounds[1] - c.uplink_bounds[0] + 1
    const1 = (16 * (tp * e[0] ** 2 + th[4] * e[4] ** 2 + tp * e[2] ** 2 + th[6] * e[3] ** 2)
              + 12 * (th[0] * e[4] ** 2 + th[2] * e[3] ** 2) + 2 * c.h * e[5] ** 2 * tp)
    const3 = 16 * (th[5] * e[4] ** 2 + th[7] * e[3] ** 2) + 12 * (th[1] * e[4] ** 2 + th[3] * e[3] ** 2)
    Qt = data.Q_tilde
    s10 = math.sqrt(10.0)
    # Y1/Y2 bottom-right blocks: 1/(16 Theta_P eps2^2) I and 1/(12 Theta_P eps2^2) I
    eps2 = e[1]

    for i in range(M):
        for j in range(M):
            for l in range(M):
                for v in range(M):
                    key = (i, j, l, v)
                    rm = rule_matrices(data, gains, i, j, l, v, c, indices=indices)
                    N1, N2, O1, O2 = (cp.Variable((n, n), symmetric=True, name=f"{s}_{i}{j}{l}{v}")
                                      for s in ("N1", "N2", "O1", "O2"))
                    Y1, Y2, Y3 = (cp.Variable((n, n), symmetric=True, name=f"{s}_{i}{j}{l}{v}")
                                  for s in ("Y1", "Y2", "Y3"))
                    for name, var in zip(("N1", "N2", "O1", "O2", "Y1", "Y2", "Y3"),
                                         (N1, N2, O1, O2, Y1, Y2, Y3)):
                        per_rule[name][key] = var
                    Lam1 = (const1 * I + Y1 + Y3 + Qt + S[1] + S[0] - 2 * I + W - 2 * N1 - 2 * N2
                            + d1 * S[2] + d2 * S[3])
                    Lam2 = Y2 - S[0]
                    Lam3 = const3 * I - S[1]
                    Lam6 = 2 * (-2 * I + W) - 2 * O1
                    Lam7 = 2 * (-2 * I + W) - 2 * O2
                    # Gamma_2 blocks 0..6, W-tilde_1 blocks 7..13, W-tilde_2 blocks 14..16
                    sizes = [n, n, n, nv, nv, n, n] + [n] * 7 + [n] * 3
                    up = {(0, 0): Lam1, (0, 1): N1.T, (0, 2): N2.T, (0, 5): O1 + N1.T,
                          (0, 6): O2 + N2.T, (1, 1): Lam2, (1, 5): -O1, (2, 2): Lam3,
                          (2, 6): -O2, (3, 3): -(c.rho / 2) * np.eye(nv),
                          (4, 4): -(c.rho / 2) * np.eye(nv), (5, 5): Lam6, (6, 6): Lam7}
                    Pi = [rm.A_E, rm.A_d1_E, rm.A_d2_E, rm.D_E, rm.D_d2_E]
                    for k in range(5):
                        up[(k, 7 + k)] = s10 * Pi[k].T           # Pi-tilde^T
                    up[(5, 12)] = I
                    up[(6, 13)] = I
                    Xi = [rm.A_D, rm.A_d1_D, rm.A_d2_D, rm.D_D, rm.D_d2_D]
                    for k in range(5):
                        up[(k, 14)] = Xi[k].T                    # Xi-tilde^T
                    up[(5, 15)] = I
                    up[(6, 16)] = I
                    for k in range(7):
                        up[(7 + k, 7 + k)] = -W
                    up[(14, 14)] = -W / 2
                    up[(15, 15)] = -W
                    up[(16, 16)] = -W
                    lmis["(36)"].append((lmi.symmetric_block_matrix(up, sizes), "<=0"))
                    # (39)
                    if eps2 > 0:
                        a16 = 1.0 / (16 * tp * eps2 ** 2)
                        a12 = 1.0 / (12 * tp * eps2 ** 2)
                        for Y, GD, GE in ((Y1, rm.G1_D, rm.G1_E), (Y2, rm.G2_D, rm.G2_E)):
                            F = lmi.symmetric_block_matrix(
                                {(0, 0): Y, (0, 1): GD.T, (0, 2): GE.T,
                                 (1, 1): a16 * np.eye(ng), (2, 2): a12 * np.eye(ng)},
                                [n, ng, ng])
                            lmis["(39)"].append((F, ">=0"))
                    else:   # eps2 = 0: the terms vanish, (39) reduces to Y1, Y2 > 0
                        lmis["(39)"].append((Y1, ">=0"))
                        lmis["(39)"].append((Y2, ">=0"))
                    F = lmi.symmetric_block_matrix({(0, 0): Y3, (0, 1): rm.E_tilde.T,
                                                    (1, 1): W / (2 * c.h)}, [n, n])
                    lmis["(39)"].append((F, ">=0"))
                    for var in (N1, N2, O1, O2):
                        lmis["positivity"].append((var, ">=0"))
    # (37)-(38): one rule index each (j for (37), i for (38) as printed)
    for j in range(M):
        rm = rule_matrices(data, gains, 0, j, 0, 0, c, indices=indices)
        pairs37 = ((Mv[0], rm.Dx_E), (Mv[1], rm.D_d2_E), (Mv[2], rm.C_E), (Mv[3], rm.Cd_E))
        for Mk, T in pairs37:
            s = Mk.shape[0]
            lmis["(37)"].append((lmi.symmetric_block_matrix({(0, 0): Mk, (0, 1): T.T, (1, 1): W},
                                                            [s, n]), ">=0"))
    for i in range(M):
        # (38): D-tilde_{x,D} and D-tilde^{d2}_D carry ijlv (printed: L_j resp. L_i);
        # take j = v = l = i's own index for the rule-free parts
        rm = rule_matrices(data, gains, i, i, i, i, c, indices=indices)
        pairs38 = ((Mv[4], rm.Dx_D), (Mv[5], rm.D_d2_D), (Mv[6], rm.C_iD), (Mv[7], rm.Cd_iD))
        for Mk, T in pairs38:
            s = Mk.shape[0]
            lmis["(38)"].append((lmi.symmetric_block_matrix({(0, 0): Mk, (0, 1): T.T, (1, 1): W},
                                                            [s, n]), ">=0"))
    lmis["(37)"].append((lmi.symmetric_block_matrix({(0, 0): tp * I, (0, 1): I, (1, 1): W},
                                                    [n, n]), ">=0"))
    for k in range(8):
        s = msides[k]
        lmis["(37)" if k < 4 else "(38)"].append((th[k] * np.eye(s) - Mv[k], ">=0"))
    for var in [W] + S + Mv:
        lmis["positivity"].append((var, ">=0"))
    constraints = []
    for items in lmis.values():
        for F, sense in items:
            constraints.append((-F if sense == "<=0" else F) >> 0)
    problem = cp.Problem(cp.Minimize(0), constraints)
    variables = {"W": W, "S": S, "M": Mv, "K1": K1, "K2": K2, "L": L, **per_rule}
    return Theorem3Program(problem=problem, variables=variables, lmis=lmis, size=size,
                           data=data, constants=constants)


# ---------------------------------------------------------------------------------------
# the analytic obstruction


@dataclass(frozen=True)
class ObstructionResult:
    """Outcome of :func:`infeasibility_test`.

    Attributes
    ----------
    infeasible : bool
        True only if one of the arguments below *proves* that (36)-(39) have no solution
        for any gains, any W, any slack variables and any rho.
    arguments : tuple of str
        Which arguments apply: 'constant' (c >= 2), 'theta_p' (1/Theta_P > 2 - c),
        'eigenvalue' (a gain-invariant eigenvalue of A_s has modulus > the bound),
        'gain_cap_K', 'gain_cap_L' (the gains needed to bring A_s inside the bound exceed
        the caps of (37)-(39)). Empty: the test is inconclusive (it proves nothing either way).
    eigenvalue_bound : float
        r = (2 - c) / (2 sqrt 2): every eigenvalue of A_s must satisfy |lambda| <= r.
    constant_term : float
        c: the scalar multiple of I on the test vector (16 Theta_P (eps1^2 + eps3^2) + ...).
    fixed_eigenvalues : tuple of complex
        Eigenvalues of A_s(i,i,i,i) that no K, L moves (uncontrollable modes of (A_i, B_i),
        unobservable modes of (A_i, C_i), eigenvalues of A-bar_r), worst rule.
    fixed_spectral_radius : float
    invariance_check : float
        max over random and given gains of the distance from each fixed eigenvalue to the
        spectrum of A_s (numerical confirmation that they are gain-invariant; ~1e-12).
    K_cap, K_required : float
        Bound ||K-bar||_2 < K_cap from (39) with (36); ||K-bar||_2 >= K_required for all
        eigenvalues of the controlled block of A-bar_i + B-bar_i K-bar to lie in |z| <= r.
    L_cap, L_required : float
        Same for ||L||_2 from (37)-(38) with W <= (2 - c) I.
    details : dict
    """

    infeasible: bool
    arguments: tuple
    eigenvalue_bound: float
    constant_term: float
    fixed_eigenvalues: tuple
    fixed_spectral_radius: float
    invariance_check: float
    K_cap: float
    K_required: float
    L_cap: float
    L_required: float
    details: dict = field(default_factory=dict)

    def summary(self) -> str:
        """A few lines for people (rounded numbers)."""
        lines = [f"eigenvalue bound r = (2 - c)/(2 sqrt 2) = {self.eigenvalue_bound:.4f} "
                 f"(c = {self.constant_term:.4f})",
                 f"gain-invariant spectral radius of A_s = {self.fixed_spectral_radius:.4f}",
                 f"||K-bar|| cap {self.K_cap:.4g} vs needed {self.K_required:.4g}; "
                 f"||L|| cap {self.L_cap:.4g} vs needed {self.L_required:.4g}"]
        if self.infeasible:
            lines.append("INFEASIBLE for every gain, W and rho; arguments: " + ", ".join(self.arguments))
        else:
            lines.append("inconclusive: no argument applies (this does not prove feasibility)")
        return "\n".join(lines)


def _pbh_fixed(A, Bc, tol):
    """Eigenvalues lam of A with sigma_min([lam I - A, Bc]) <= tol * scale (PBH)."""
    out = []
    scale = max(1.0, np.linalg.norm(A, 2), np.linalg.norm(Bc, 2))
    for lam in np.linalg.eigvals(A):
        Mt = np.hstack([lam * np.eye(A.shape[0]) - A, Bc])
        s = np.linalg.svd(Mt, compute_uv=False)[-1]
        if s <= tol * scale:
            out.append((complex(lam), float(s)))
    return out


def infeasibility_test(data: Theorem3Data, constants: Theorem3Constants,
                       gains=None, trials: int = 3, seed: int = 0,
                       pbh_tol: float = 1e-9) -> ObstructionResult:
    """Solver-free test whether (36)-(39) can have a solution, from the test vector of (76).

    Derivation (our own, from (36) directly). Let F be the matrix of (36) and P = W^{-1}.
    By the Schur complement (W > 0), F <= 0 gives
    Lambda* + Pi~^T W~_1^{-1} Pi~ + Xi~^T W~_2^{-1} Xi~ <= 0 with W~_2^{-1} = diag{2P, P, P}.
    Test it on z = [x, x, x, 0, 0, 0, 0] (x on X, X_tau1, X_tau2). Then Xi~ z = [A_s x; 0; 0]
    with A_s = A_D + A^{d1}_D + A^{d2}_D; the N terms cancel (-2N1 in Lambda*_1 against
    2 Lambda*_8 = 2 N1, same for N2), S1 and S2 cancel between Lambda*_1 and Lambda*_2,
    Lambda*_3, and Y1, Y2, Y3, S3, S4, Q~ and the Pi~ term are >= 0. What is left:

        2 x*A_s^T P A_s x + x*(W - 2I)x + c |x|^2 <= 0,
        c = 16(Theta_P eps1^2 + Theta_5 eps5^2 + Theta_P eps3^2 + Theta_7 eps4^2)
            + 12(Theta_1 eps5^2 + Theta_3 eps4^2) + 2h eps6^2 Theta_P
            + 16(Theta_6 eps5^2 + Theta_8 eps4^2) + 12(Theta_2 eps5^2 + Theta_4 eps4^2).

    (i) For an eigenpair A_s x = lam x, with a = x*Px/|x|^2 and x*Wx >= |x|^2/a
    (Cauchy-Schwarz), 2|lam|^2 a + 1/a <= 2 - c, whose left side is >= 2 sqrt(2)|lam|:
    every eigenvalue of A_s needs |lam| <= r = (2 - c)/(2 sqrt 2). (With x*Wx >= -x*Px +
    2|x|^2 ... i.e. W - 2I >= -P from (77) one gets FINDINGS.md's weaker
    (2|lam|^2 - 1) x*Px + c|x|^2 <= 0, hence |lam| < 1/sqrt 2.)
    (ii) For every x: W <= (2 - c) I, so P >= I/(2 - c); with W >= I/Theta_P ((37)) this needs
    1/Theta_P <= 2 - c.
    (iii) With Y1 > Theta_P eps2^2 (16 G1D^T G1D + 12 G1E^T G1E) and the same for Y2 ((39)),
    on x = [xi, 0, 0]: Theta_P eps2^2 (32((1-db)^2 + db^2) + 48 db(1-db)) |K-bar xi|^2 <=
    (2 - c - 1/Theta_P)|xi|^2 (diagonal rule): a cap on ||K-bar||.
    (iv) (38): (1-bb)^2 L^T P_ee L <= M5 <= Theta_5 I and P >= I/(2 - c) cap ||L|| (also M7;
    M1, M3 with beta*^2, M6 with bb^2).
    Required gains: all eigenvalues of the controlled block F_c + B_c K-bar_c of A-bar_i +
    B-bar_i K-bar (an eigenvalue block of A_s(i,i,i,i), which is block triangular with
    blocks A-bar_i + B-bar_i K-bar, A-bar_i - L C-bar_i, A-bar_r) lie in |z| <= r only if
    |tr F_c + tr(B_c K_c)| <= n_c r, and |tr(B_c K_c)| <= rank(B_c) ||B_c|| ||K-bar||; same for
    A-bar_i - L C-bar_i.
    Gain-invariant eigenvalues: for rule (i,i,i,i), a left eigenvector w of A-bar_i with
    w B-bar_i = 0 gives [w, 0, 0] A_s = lam [w, 0, 0] for all gains (likewise unobservable
    modes, and A-bar_r); they are found by PBH and confirmed on random gains.

    Parameters
    ----------
    data : Theorem3Data
    constants : Theorem3Constants
    gains : ObserverBasedDesign or (K1, K2, L), optional
        Extra gains on which gain invariance is confirmed.
    trials : int
        Random gain sets (seeded) for the invariance check.
    seed : int
    pbh_tol : float
        Relative tolerance on the PBH smallest singular value.

    Returns
    -------
    ObstructionResult
    """
    c = constants
    th, tp, e = c.theta, c.theta_p, c.epsilon
    cterm = (16 * (tp * e[0] ** 2 + th[4] * e[4] ** 2 + tp * e[2] ** 2 + th[6] * e[3] ** 2)
             + 12 * (th[0] * e[4] ** 2 + th[2] * e[3] ** 2) + 2 * c.h * e[5] ** 2 * tp
             + 16 * (th[5] * e[4] ** 2 + th[7] * e[3] ** 2) + 12 * (th[1] * e[4] ** 2 + th[3] * e[3] ** 2))
    r = (2 - cterm) / (2 * math.sqrt(2))
    args = []
    if cterm >= 2:
        args.append("constant")
    if 1 / tp > 2 - cterm:
        args.append("theta_p")
    # gain-invariant eigenvalues, worst rule
    fixed_all, worst_rule, worst_rad = [], 0, -1.0
    pbh = {}
    for i in range(data.n_rules):
        unc = _pbh_fixed(data.A[i], data.B[i], pbh_tol)
        uno = _pbh_fixed(data.A[i].T, data.C[i].T, pbh_tol)
        fx = [lam for lam, _ in unc] + [lam for lam, _ in uno]
        fx += [complex(z) for z in np.linalg.eigvals(data.Ar)]
        rad = max(abs(z) for z in fx) if fx else 0.0
        if rad > worst_rad:
            worst_rad, worst_rule, fixed_all = rad, i, fx
            pbh = {"uncontrollable": [(lam, s) for lam, s in unc if abs(lam) > r],
                   "unobservable": [(lam, s) for lam, s in uno if abs(lam) > r]}
    fixed = tuple(sorted(set(np.round(np.array(fixed_all), 12)), key=lambda z: -abs(z)))
    # invariance check on random gains (and given gains), rule (i,i,i,i)
    rng = np.random.default_rng(seed)
    gain_sets = [(rng.standard_normal((data.nu, data.nb)), rng.standard_normal((data.nu, data.nb)),
                  rng.standard_normal((data.nb, data.m))) for _ in range(trials)]
    if gains is not None:
        K1s, K2s, Ls = _gain_lists(gains, data)
        gain_sets.append((K1s, K2s, Ls))
    inv = 0.0
    big = [z for z in fixed if abs(z) > r]
    check_list = big if big else list(fixed[:3])
    for gs in gain_sets:
        rm = rule_matrices(data, gs, worst_rule, worst_rule, worst_rule, worst_rule, c)
        spec = np.linalg.eigvals(mean_delay_free_matrix(rm))
        for z in check_list:
            inv = max(inv, float(np.min(np.abs(spec - z))))
    if worst_rad > r:
        args.append("eigenvalue")
    # gain caps and requirements
    db, bb = c.delta_bar, c.beta_bar
    coefK = tp * e[1] ** 2 * (32 * ((1 - db) ** 2 + db ** 2) + 48 * db * (1 - db))
    room = 2 - cterm - 1 / tp
    K_cap = math.inf if coefK == 0 else (math.sqrt(room / coefK) if room > 0 else 0.0)
    caps = []
    two_c = max(2 - cterm, 0.0)
    bs2 = bb * (1 - bb)
    for theta_k, coef in ((th[4], (1 - bb) ** 2), (th[6], (1 - bb) ** 2), (th[0], bs2),
                          (th[2], bs2), (th[5], bb ** 2), (th[3], bs2)):
        if coef > 0:
            caps.append(math.sqrt(theta_k * two_c / coef))
    L_cap = min(caps) if caps else math.inf
    sl = data.controlled
    K_req, L_req = 0.0, 0.0
    nc = sl.stop - sl.start
    for i in range(data.n_rules):
        Fc, Bc = data.A[i][sl, sl], data.B[i][sl]
        rk = np.linalg.matrix_rank(Bc)
        nB = np.linalg.norm(Bc, 2)
        need = (abs(np.trace(Fc)) - nc * r)
        if need > 0:
            K_req = max(K_req, math.inf if rk == 0 or nB == 0 else need / (rk * nB))
        Ci = data.C[i]
        rkc, nC = np.linalg.matrix_rank(Ci), np.linalg.norm(Ci, 2)
        needL = abs(np.trace(data.A[i])) - data.nb * r
        if needL > 0:
            L_req = max(L_req, math.inf if rkc == 0 or nC == 0 else needL / (rkc * nC))
    if K_req > K_cap:
        args.append("gain_cap_K")
    if L_req > L_cap:
        args.append("gain_cap_L")
    details = {"worst_rule": worst_rule, "pbh_sigma_min_above_bound": pbh, "findings_bound_1_over_sqrt2": 1 / math.sqrt(2),
               "K_cap_coefficient": coefK, "room_2_minus_c_minus_1_over_thetaP": room,
               "L_caps_M5_M7_M1_M3_M6_M4": caps, "controlled_states": [sl.start, sl.stop],
               "W_upper_bound": 2 - cterm, "W_lower_bound": 1 / tp}
    return ObstructionResult(infeasible=bool(args), arguments=tuple(args), eigenvalue_bound=r,
                             constant_term=cterm, fixed_eigenvalues=fixed,
                             fixed_spectral_radius=float(max(worst_rad, 0.0)),
                             invariance_check=inv, K_cap=K_cap, K_required=K_req, L_cap=L_cap,
                             L_required=L_req, details=details)


# ---------------------------------------------------------------------------------------
# numerical confirmation


def _versions() -> dict:
    import cvxpy
    import scipy
    import scs
    return {"python": platform.python_version(), "numpy": np.__version__,
            "scipy": scipy.__version__, "cvxpy": cvxpy.__version__, "scs": scs.__version__}


def _peak_rss_bytes() -> float:
    return float(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * 1024.0


def solve_with_scs(program: Theorem3Program, settings: dict | None = None) -> dict:
    """Solve the feasibility problem with SCS directly on cvxpy's conic data and re-check.

    The certificate y of an 'infeasible' status is re-checked by
    :func:`qsec.lmi.recheck_infeasibility_certificate` (b^T y, ||A^T y||, eigenvalues of y's
    PSD blocks). A 'solved' status is re-checked by the eigenvalues of every assembled LMI
    at the returned point (:meth:`Theorem3Program.max_violation`).

    Parameters
    ----------
    program : Theorem3Program
    settings : dict, optional
        SCS settings (default SCS's own defaults, verbose off).

    Returns
    -------
    dict
        JSON-able: status, iterations, times, peak memory, the re-check, versions.
    """
    import cvxpy as cp
    import scs

    t0 = time.perf_counter()
    data, chain, inv = program.problem.get_problem_data(cp.SCS)
    t_canon = time.perf_counter() - t0
    dims = data["dims"]
    cone = {"z": int(dims.zero), "l": int(dims.nonneg), "s": [int(s) for s in dims.psd]}
    if dims.soc or dims.exp or getattr(dims, "p3d", []):
        raise ValueError("program: unexpected cone types for Theorem 3 (only PSD expected)")
    opts = {"verbose": False}
    opts.update(settings or {})
    t1 = time.perf_counter()
    solver = scs.SCS({"A": data["A"], "b": data["b"], "c": data["c"]}, cone, **opts)
    sol = solver.solve()
    t_solve = time.perf_counter() - t1
    info = sol["info"]
    out = {
        "status": info["status"], "status_val": int(info["status_val"]),
        "iterations": int(info["iter"]), "solve_time_s": round(t_solve, 1),
        "canonicalization_time_s": round(t_canon, 1),
        "scs_reported": {k: float(info[k]) for k in ("pobj", "dobj", "res_pri", "res_dual",
                                                    "res_infeas", "res_unbdd_a", "res_unbdd_p")
                         if k in info},
        "conic_problem": {"rows": int(data["A"].shape[0]), "columns": int(data["A"].shape[1]),
                          "nonzeros": int(data["A"].nnz), "psd_cone_sides": sorted(cone["s"],
                                                                                   reverse=True)[:5],
                          "n_psd_cones": len(cone["s"])},
        "settings": opts, "versions": _versions(),
    }
    if info["status_val"] in (-2, -7):     # infeasible / infeasible_inaccurate
        chk = lmi.recheck_infeasibility_certificate(data["A"], data["b"], cone, sol["y"])
        out["certificate_recheck"] = asdict(chk)
        names = [name for name, items in program.lmis.items() for _ in items]
        out["certificate_summary"] = _certificate_summary(sol["y"], cone, names)
    elif info["status_val"] in (1, 2):     # solved / solved_inaccurate
        program.problem.unpack_results({"x": sol["x"], "y": sol["y"], "s": sol["s"],
                                        "info": info}, chain, inv)
        out["lmi_recheck_max_violation"] = program.max_violation()
    out["peak_rss_bytes"] = _peak_rss_bytes()
    return out


def _certificate_summary(y, cone, names=None, top: int = 6) -> dict:
    """Where the dual ray y lives: per PSD cone its side, trace, rank (eigenvalues above
    1e-6 of the largest) and share of ||y||^2, the largest cones first."""
    pos = cone["z"] + cone["l"]
    rows = []
    total = float(y @ y)
    for k, side in enumerate(cone["s"]):
        e = lmi.psd_cone_entries(side)
        Z = lmi.unvec_scs_psd(y[pos:pos + e], side)
        w = np.linalg.eigvalsh(Z)
        pos += e
        share = float(np.sum(Z * Z)) / total if total > 0 else 0.0
        rows.append({"cone": k, "lmi": names[k] if names and len(names) == len(cone["s"]) else None,
                     "side": int(side), "trace": float(np.trace(Z)),
                     "numerical_rank": int(np.sum(w > 1e-6 * max(w[-1], 1e-300))),
                     "share_of_norm2": share})
    rows.sort(key=lambda r: -r["share_of_norm2"])
    return {"n_cones": len(rows), "largest_shares": rows[:top],
            "linear_part_norm2_share": float(y[:cone["z"] + cone["l"]] @ y[:cone["z"] + cone["l"]])
            / total if total > 0 else 0.0}


def _jsonable(obj):
    """Strict JSON: non-finite floats become None, numpy scalars plain Python."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, complex):
        return [obj.real, obj.imag]
    return obj
