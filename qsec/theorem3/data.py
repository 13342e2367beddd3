"""Theorem 3's data: the matrices of (16), (18), (25), the given scalars, our readings.

:class:`Theorem3Data` holds the augmented local models (25) (A-bar_i, B-bar_i, C-bar_i, G-bar,
D-bar, E-bar), the reference model (16) (A-bar_r, B-bar_r) and the weights Q1, Q2 of (14)
that make Q-tilde of (18), for any M and d (:func:`theorem3_data`: the paper's example,
:func:`synthetic_data`: a small system of the same structure). :class:`Theorem3Constants`
holds the given scalars (Theta_1..Theta_8, Theta_P, epsilon_1..epsilon_6 of Assumption 5,
rho), the delay probabilities and bounds of (4)-(5) and delta*, beta* (after (39));
:func:`paper_constants` gives Section V's. :data:`INTERPRETATIONS` lists every reading we
made to build (35)-(39) as printed.

Notation: n-bar = dim X-bar, n = 3 n-bar = dim X-tilde = [X-bar; e; X-bar_r], m outputs,
n_u inputs, n_w = dim v-bar (23), n_r = dim r (12), n_v = n_w + n_r = dim v-tilde_1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from qsec.model.augmented import AugmentedModels, augmented_models
from qsec.model.fuzzy import PAPER_EPSILON
from qsec.model.params import Setup

__all__ = ["INTERPRETATIONS", "Theorem3Data", "theorem3_data", "synthetic_data",
           "Theorem3Constants", "paper_constants"]

INTERPRETATIONS = (
    "Dimensions: X-tilde = [X-bar; e; X-bar_r] with X-bar_r = [X_r; 0] of size n-bar (eq. (16)), "
    "so A-bar_r = diag(A_r, 0), B-bar_r = [I - A_r; 0]; v-tilde_1 = [v-bar (23); r (12)], "
    "n_v = 35.",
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
        States that B-bar reaches (the plant X); B-bar vanishes on the rest (attack models)
        and A-bar below the controlled block (checked).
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
            if arr.ndim != len(want) or any(w is not None and s != w
                                            for s, w in zip(arr.shape, want)):
                raise ValueError(f"Theorem3Data.{name}: shape {arr.shape} does not fit {want} "
                                 f"(M={M}, nb={nb})")
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "A", A)
        if self.D.shape != (self.C.shape[1], self.G.shape[1]):
            raise ValueError("Theorem3Data.D: must be (m, nw) = "
                             f"{(self.C.shape[1], self.G.shape[1])}")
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
    """A two-state plant (x+ = plant_pole x + u), optionally with one attack-like mode: the
    smallest system on which (36)-(39) can be built.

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
    def epsilon_terms(self) -> tuple:
        """(c1, c3a, c3b): the epsilon-Theta multiples of I in Lambda*_1 and (c3a + c3b) Lambda*_3.

        c1 = 16(Theta_P eps1^2 + Theta_5 eps5^2 + Theta_P eps3^2 + Theta_7 eps4^2)
        + 12(Theta_1 eps5^2 + Theta_3 eps4^2) + 2h eps6^2 Theta_P,
        c3a = 16(Theta_6 eps5^2 + Theta_8 eps4^2), c3b = 12(Theta_2 eps5^2 + Theta_4 eps4^2).
        """
        th, tp, e = self.theta, self.theta_p, self.epsilon
        c1 = (16 * (tp * e[0] ** 2 + th[4] * e[4] ** 2 + tp * e[2] ** 2 + th[6] * e[3] ** 2)
              + 12 * (th[0] * e[4] ** 2 + th[2] * e[3] ** 2) + 2 * self.h * e[5] ** 2 * tp)
        return (c1, 16 * (th[5] * e[4] ** 2 + th[7] * e[3] ** 2),
                12 * (th[1] * e[4] ** 2 + th[3] * e[3] ** 2))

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
        Default the printed (0.05, 0.08, 0.05, 0, 0, 0); or the measured values of
        :func:`qsec.model.fuzzy.approximation_errors`.

    Returns
    -------
    Theorem3Constants
    """
    net = setup.network
    return Theorem3Constants(theta=(1.0,) * 8, theta_p=10.0,
                             epsilon=PAPER_EPSILON if epsilon is None else tuple(epsilon),
                             rho=setup.weights.prescribed_attenuation,
                             delta_bar=net.downlink_delay_probability,
                             beta_bar=net.uplink_delay_probability,
                             downlink_bounds=net.downlink_delay_bounds,
                             uplink_bounds=net.uplink_delay_bounds, h=setup.h)
