"""Augmented fuzzy models of eq. (25): plant plus smoothed attack models.

X-bar = [X (12); F_a (4(d+1)); F_s (d+1)], v-bar = [v (12); n (6); delta_a (4); delta_s (1)].

    A-bar_i = [[I + h A_i, h B_i C_fa, 0], [0, A_fa, 0], [0, 0, A_fs]]
    B-bar_i = [h B_i; 0; 0]
    C-bar_i = [C_i, 0, D_i C_fs]
    G-bar   = [[h I_12, 0, 0, 0], [0, 0, M_fa, 0], [0, 0, 0, M_fs]]
    D-bar   = [0, I_6, 0, 0]
    E-bar_i = diag(E_i, 0, 0)

With ``attack_states=False`` (the conventional observer of [43]) X-bar = X and
A-bar_i = I + h A_i, B-bar_i = h B_i, C-bar_i = C; G-bar keeps 23 columns, with zero
columns for delta_a, delta_s, so that v-bar has the same meaning for both designs.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from qsec.model import attacks
from qsec.model import fuzzy
from qsec.model import quadrotor
from qsec.model.params import Setup

__all__ = ["AugmentedModels", "augmented_models", "DISTURBANCE_NAMES", "N_DISTURBANCES"]

N_DISTURBANCES = 12 + 6 + 4 + 1
DISTURBANCE_NAMES = tuple([f"v_{n}" for n in quadrotor.STATE_NAMES]
                          + [f"n_{n}" for n in quadrotor.OUTPUT_NAMES]
                          + [f"delta_a{i + 1}" for i in range(4)] + ["delta_s"])


@dataclass(frozen=True, eq=False)
class AugmentedModels:
    """The augmented local models of (25) as arrays and as ``control.StateSpace`` objects.

    Attributes
    ----------
    A : ndarray (M, n, n)
    B : ndarray (M, n, 4)
    C : ndarray (M, 6, n)
    G : ndarray (n, 23)
    D : ndarray (6, 23)
    E : ndarray (n, n)
        Wiener term E-bar (same for every rule).
    attack_states : bool
    lag : int
    plant, actuator_attack, sensor_attack : slice
        Index ranges of X, F_a, F_s in X-bar (the attack slices are empty without attack states).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    G: np.ndarray
    D: np.ndarray
    E: np.ndarray
    attack_states: bool
    lag: int
    h: float

    @property
    def n_rules(self) -> int:
        return self.A.shape[0]

    @property
    def n_states(self) -> int:
        return self.A.shape[1]

    @property
    def plant(self) -> slice:
        return slice(0, 12)

    @property
    def actuator_attack(self) -> slice:
        n = 4 * (self.lag + 1) if self.attack_states else 0
        return slice(12, 12 + n)

    @property
    def sensor_attack(self) -> slice:
        a = self.actuator_attack.stop
        n = (self.lag + 1) if self.attack_states else 0
        return slice(a, a + n)

    def state_names(self) -> list:
        names = list(quadrotor.STATE_NAMES)
        if self.attack_states:
            names += [f"fa{i + 1}_lag{j}" for j in range(self.lag + 1) for i in range(4)]
            names += [f"fs_lag{j}" for j in range(self.lag + 1)]
        return names

    def systems(self) -> list:
        """Rule i as ``control.StateSpace(A_i, [B_i, G], C_i, [0, D], dt=h)``."""
        names = self.state_names()
        inputs = list(quadrotor.INPUT_NAMES) + list(DISTURBANCE_NAMES)
        return [control.ss(self.A[i], np.hstack([self.B[i], self.G]), self.C[i],
                           np.hstack([np.zeros((6, 4)), self.D]), dt=self.h, states=names,
                           inputs=inputs, outputs=list(quadrotor.OUTPUT_NAMES), name=f"aug{i}")
                for i in range(self.n_rules)]


def _assemble(Ad, Bd, setup: Setup, attack_states: bool):
    """Stack discrete plant matrices (M, 12, 12), (M, 12, 4) into augmented ones."""
    h = setup.h
    M = Ad.shape[0]
    C = quadrotor.output_matrix()
    E = quadrotor.diffusion_matrix(setup.quadrotor)
    if not attack_states:
        G = np.zeros((12, N_DISTURBANCES))
        G[:, :12] = h * np.eye(12)
        D = np.zeros((6, N_DISTURBANCES))
        D[:, 12:18] = np.eye(6)
        return Ad, Bd, np.repeat(C[None], M, axis=0), G, D, E
    fa = attacks.actuator_attack_model(setup.attacks)
    fs = attacks.sensor_attack_model(setup.attacks)
    na, ns = fa.n_states, fs.n_states
    n = 12 + na + ns
    A = np.zeros((M, n, n))
    A[:, :12, :12] = Ad
    A[:, :12, 12:12 + na] = Bd @ fa.C
    A[:, 12:12 + na, 12:12 + na] = fa.A
    A[:, 12 + na:, 12 + na:] = fs.A
    B = np.zeros((M, n, 4))
    B[:, :12] = Bd
    Dmat = quadrotor.sensor_attack_matrix(setup.attacks)
    Cbar = np.zeros((6, n))
    Cbar[:, :12] = C
    Cbar[:, 12 + na:] = Dmat @ fs.C
    G = np.zeros((n, N_DISTURBANCES))
    G[:12, :12] = h * np.eye(12)
    G[12:12 + na, 18:22] = fa.M
    G[12 + na:, 22:23] = fs.M
    D = np.zeros((6, N_DISTURBANCES))
    D[:, 12:18] = np.eye(6)
    Ebar = np.zeros((n, n))
    Ebar[:12, :12] = E
    return A, B, np.repeat(Cbar[None], M, axis=0), G, D, Ebar


def augmented_models(setup: Setup, attack_states: bool = True, rules: str = "fuzzy",
                     linearizations=None) -> AugmentedModels:
    """Augmented local models A-bar_i, B-bar_i, C-bar_i, G-bar, D-bar of (25).

    Parameters
    ----------
    setup : Setup
    attack_states : bool
        Include the smoothed attack models (the paper's security observer) or not (the
        conventional observer of [43]).
    rules : {'fuzzy', 'hover'}
        'fuzzy': the 32 local models; 'hover': one model at hover (premises zero).
    linearizations : tuple of ndarray, optional
        (A_i, B_i) of :func:`qsec.model.fuzzy.local_linearizations` (or of
        :func:`~qsec.model.fuzzy.hover_linearization` with a leading axis of 1 for 'hover'),
        already computed for this setup; default computed here. Lets
        :func:`qsec.model.models.design_models` linearize once for every model it builds.

    Returns
    -------
    AugmentedModels

    Examples
    --------
    >>> from qsec.model.params import paper_setup
    >>> m = augmented_models(paper_setup())
    >>> m.A.shape, m.G.shape
    ((32, 32, 32), (32, 23))
    """
    h = setup.h
    if rules not in ("fuzzy", "hover"):
        raise ValueError(f"rules: must be 'fuzzy' or 'hover', got {rules!r}")
    if linearizations is not None:
        A, B = linearizations
    elif rules == "fuzzy":
        A, B = fuzzy.local_linearizations(setup)
    else:
        A0, B0 = fuzzy.hover_linearization(setup)
        A, B = A0[None], B0[None]
    Ad = np.eye(12)[None] + h * A
    Bd = h * B
    Ab, Bb, Cb, G, D, E = _assemble(Ad, Bd, setup, attack_states)
    return AugmentedModels(A=Ab, B=Bb, C=Cb, G=G, D=D, E=E, attack_states=attack_states,
                           lag=setup.lag, h=h)
