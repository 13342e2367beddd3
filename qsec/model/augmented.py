"""Augmented fuzzy models of eq. (25): plant plus smoothed attack models.

X-bar = [X (12); F_a (4(d+1)); F_s (d+1)], v-bar = [v (12); n (6); delta_a (4); delta_s (1)].

    A-bar_i = [[I + h A_i, h B_i C_fa, 0], [0, A_fa, 0], [0, 0, A_fs]]
    B-bar_i = [h B_i; 0; 0]
    C-bar_i = [C_i, 0, D_i C_fs]
    G-bar   = [[h I_12, 0, 0, 0], [0, 0, M_fa, 0], [0, 0, 0, M_fs]]
    D-bar   = [0, I_6, 0, 0]
    E-bar_i = diag(E_i, 0, 0)

With ``attack_states=False`` (the conventional observer of [43]) X-bar = X; G-bar keeps its 23
columns (zero for delta_a, delta_s), so v-bar means the same for both designs. The attack rows
come from the generic :func:`qsec.ts.augment.augment_with_attacks`.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from qsec.model import attacks
from qsec.model import fuzzy
from qsec.model import quadrotor
from qsec.model.params import Setup
from qsec.ts.augment import augment_with_attacks
from qsec.ts.model import TSModel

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
        Index ranges of X, F_a, F_s in X-bar (empty attack slices without attack states).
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


def _attack_system(model, h):
    """A smoothed attack model (A_f, M_f, C_f) as ``control.StateSpace`` on dt = h."""
    return control.ss(model.A, model.M, model.C, np.zeros((model.C.shape[0], model.M.shape[1])),
                      dt=h)


def _assemble(plant: TSModel, setup: Setup, attack_states: bool):
    """Augmented arrays (A, B, C, G, D, E) of (25) from the discrete plant T-S model."""
    h = setup.h
    E = quadrotor.diffusion_matrix(setup.quadrotor)
    D = np.zeros((6, N_DISTURBANCES))
    D[:, 12:18] = np.eye(6)
    if not attack_states:
        G = np.zeros((12, N_DISTURBANCES))
        G[:12, :12] = h * np.eye(12)
        return plant.A, plant.B, plant.C, G, D, E
    fa = attacks.actuator_attack_model(setup.attacks)
    fs = attacks.sensor_attack_model(setup.attacks)
    aug = augment_with_attacks(plant, _attack_system(fa, h), _attack_system(fs, h),
                               quadrotor.sensor_attack_matrix(setup.attacks))
    na, n = fa.n_states, aug.n_states
    G = np.zeros((n, N_DISTURBANCES))
    G[:12, :12] = h * np.eye(12)
    G[12:12 + na, 18:22] = fa.M
    G[12 + na:, 22:23] = fs.M
    Ebar = np.zeros((n, n))
    Ebar[:12, :12] = E
    return aug.A, np.ascontiguousarray(aug.B[:, :, :4]), aug.C, G, D, Ebar


def augmented_models(setup: Setup, attack_states: bool = True, rules: str = "fuzzy",
                     plant: TSModel | None = None) -> AugmentedModels:
    """Augmented local models A-bar_i, B-bar_i, C-bar_i, G-bar, D-bar of (25).

    Parameters
    ----------
    setup : Setup
    attack_states : bool
        Include the smoothed attack models (the paper's security observer) or not (the
        conventional observer of [43]).
    rules : {'fuzzy', 'hover'}
        'fuzzy': the 32 local models; 'hover': one model at hover (premises zero).
    plant : TSModel, optional
        ``fuzzy.ts_model(setup, rules=rules)`` if already built (default: built here).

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
    if rules not in ("fuzzy", "hover"):
        raise ValueError(f"rules: must be 'fuzzy' or 'hover', got {rules!r}")
    plant = fuzzy.ts_model(setup, rules=rules) if plant is None else plant
    Ab, Bb, Cb, G, D, E = _assemble(plant, setup, attack_states)
    return AugmentedModels(A=Ab, B=Bb, C=Cb, G=G, D=D, E=E, attack_states=attack_states,
                           lag=setup.lag, h=setup.h)
