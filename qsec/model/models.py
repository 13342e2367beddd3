"""The models a design needs, built once from a :class:`~qsec.model.params.Setup`.

:func:`design_models` linearizes the plant at the operating points (23) once (the expensive
part) and assembles the augmented models (25) of both observers, the hover models and the
delay modes of (4)-(5); designs and certificates take this value instead of the setup.
"""

from __future__ import annotations

from dataclasses import dataclass

from qsec.model import fuzzy
from qsec.model.augmented import AugmentedModels, augmented_models
from qsec.model.network import delay_modes
from qsec.model.params import Setup
from qsec.ts.model import TSModel

__all__ = ["DesignModels", "design_models"]


@dataclass(frozen=True, eq=False)
class DesignModels:
    """The models of one setup: local linearizations, augmented models, delay modes.

    Attributes
    ----------
    setup : Setup
        The setup the models were built from (the design's model, not necessarily the plant).
    linearizations : tuple of ndarray
        (A_i, B_i) of (23), shapes (M, 12, 12) and (M, 12, 4), continuous time.
    ts_model : TSModel
        The discrete T-S model (23)-(24) of :func:`qsec.model.fuzzy.ts_model`.
    security, conventional : AugmentedModels
        The augmented models (25) with and without the smoothed attack states.
    hover_security, hover_conventional : AugmentedModels
        One model at hover (premises zero), with and without attack states.
    delay_modes : tuple of (int, int, float)
        The delay modes (tau_1, tau_2, probability) of (4)-(5).
    """

    setup: Setup
    linearizations: tuple
    ts_model: TSModel
    security: AugmentedModels
    conventional: AugmentedModels
    hover_security: AugmentedModels
    hover_conventional: AugmentedModels
    delay_modes: tuple

    def augmented(self, attack_states: bool, rules: str = "fuzzy") -> AugmentedModels:
        """The augmented models of (25) for one observer.

        Parameters
        ----------
        attack_states : bool
            With the smoothed attack states (security observer) or without (conventional).
        rules : {'fuzzy', 'hover'}

        Returns
        -------
        AugmentedModels
        """
        if rules == "fuzzy":
            return self.security if attack_states else self.conventional
        if rules == "hover":
            return self.hover_security if attack_states else self.hover_conventional
        raise ValueError(f"rules: must be 'fuzzy' or 'hover', got {rules!r}")

    def check_setup(self, setup: Setup) -> "DesignModels":
        """The models, checked: ``ValueError`` unless they were built from ``setup``."""
        if setup is not self.setup and setup.hash() != self.setup.hash():
            raise ValueError("models: built from another setup (setup hash "
                             f"{self.setup.hash()[:12]}, given {setup.hash()[:12]})")
        return self


def design_models(setup: Setup) -> DesignModels:
    """Build every model a design of ``setup`` needs, linearizing the plant once.

    Parameters
    ----------
    setup : Setup

    Returns
    -------
    DesignModels

    Examples
    --------
    >>> from qsec.model.params import paper_setup
    >>> m = design_models(paper_setup())
    >>> m.security.A.shape, m.conventional.A.shape, len(m.delay_modes), len(m.ts_model)
    ((32, 32, 32), (32, 12, 12), 9, 32)
    """
    lin = fuzzy.local_linearizations(setup)
    plant = fuzzy.ts_model(setup, linearizations=lin)
    hover = fuzzy.ts_model(setup, rules="hover")
    return DesignModels(setup=setup, linearizations=lin, ts_model=plant,
                        security=augmented_models(setup, True, "fuzzy", plant),
                        conventional=augmented_models(setup, False, "fuzzy", plant),
                        hover_security=augmented_models(setup, True, "hover", hover),
                        hover_conventional=augmented_models(setup, False, "hover", hover),
                        delay_modes=tuple(delay_modes(setup)))
