"""The two designs of Section V and their flight on one seeded realization.

:data:`FIGURE_DESIGNS` names, in one place, the stored pair that flies Figs. 3-13.
:func:`load_designs` loads that security and conventional design (or, loudly, the stand-ins of
:mod:`qsec.design.standin`, or recomputes them); :func:`fly_section5` flies both on the *same*
seeded realization of the paper's scenario. The constants and argument checks shared by the
Section V reports live here too; every public name is re-exported by :mod:`qsec.report.section5`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

import qsec.design
from qsec.design import standin
from qsec.gains import ObserverBasedDesign, load_design, read_manifest
from qsec.model.network import ChannelRealization
from qsec.model.params import Setup, paper_setup
from qsec.report._plotting import MAX_LEGEND_CHARS
from qsec.simulation import Realization, SimulationResult, draw_realization, simulate

__all__ = ["load_designs", "fly_section5", "Section5Flight", "DESIGN_FILES", "SETTLING_TIME_S",
           "PAPER_MISE_RATIO", "FIGURE_DESIGNS", "LEGEND_LABELS", "DESIGN_STEPS", "legend_label",
           "MAX_LEGEND_CHARS"]

FIGURE_DESIGNS = ("ours_lmi", "conventional_pdc")
"""The stored designs (security, conventional) of Figs. 3-13, ``data/reproduction/``, the
Section V notebooks, the sweeps and the robustness maps: the one place to change (then
regenerate the sweep and robustness tables and run ``qsec reproduce --ledger --notebooks``)."""

DESIGN_FILES = dict(zip(("security", "conventional"), FIGURE_DESIGNS))
"""Role -> stem of the stored design in ``<data_dir>/gains/`` (from :data:`FIGURE_DESIGNS`)."""

DESIGN_STEPS = {"ours_security": "security_design", "conventional": "conventional_design",
                "ours_lmi": "lmi_security_design", "conventional_pdc": "pdc_conventional_design"}
"""Stored design -> the :mod:`qsec.design` function that makes it (``recompute_designs``)."""

LEGEND_LABELS = {
    "ours_security": "security observer-based (ours, Kalman/LQR)",
    "conventional": "conventional [43] (ours, Kalman/LQR)",
    "ours_lmi": "security observer-based (ours, LMI)",
    "conventional_pdc": "conventional [43] (ours, LMI)",
    "ours_yaw": "security observer-based (ours, yaw-scheduled LMI)",
    "standin_security": "security observer-based (stand-in)",
    "standin_conventional": "conventional [43] (stand-in)",
}
"""Stored design name -> its one-line legend entry in Figs. 3-13 (none is the paper's own gains)."""

SETTLING_TIME_S = 10.0
"""Start of the 'after the transient' window of the error statistics: the paper says the
MISE of its design 'almost converges to a constant at 10 s' (Sec. V, Fig. 11)."""

PAPER_MISE_RATIO = 10.0
"""Sec. V, Fig. 11(a): the conventional final MISE_T is 'about the ten times' the proposed one."""

_CURVE_STRIDE = 10          # metric curves stored every 10 samples (0.1 s at h = 0.01)


def _check_int(value, field: str, minimum: int):
    """``value`` as an int, refused unless it is an integer >= ``minimum``."""
    if isinstance(value, bool) or int(value) != value or value < minimum:
        raise ValueError(f"{field}: must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _quiet(progress):
    """``progress``, or a callable that says nothing for None."""
    if progress is not None and not callable(progress):
        raise ValueError("progress: must be callable (e.g. print) or None")
    return progress if progress is not None else (lambda _msg: None)


def load_designs(setup: Setup | None = None, data_dir="data", recompute_designs: bool = False,
                 progress=None) -> dict:
    """The security and the conventional design of Section V, stored or recomputed.

    Parameters
    ----------
    setup : Setup, optional
        Default :func:`qsec.paper_setup`; a stored design must have been made for it.
    data_dir : str or Path
        Holds ``gains/<stem>.npz/.json`` for the stems of :data:`DESIGN_FILES`.
    recompute_designs : bool
        Run the design steps of :data:`DESIGN_STEPS` (minutes) instead of loading; nothing is
        stored, a failed design raises ``RuntimeError``.
    progress : callable or None
        Receives one line per design.

    Returns
    -------
    dict
        Role (``security``, ``conventional``) -> (design, provenance dict with ``source``
        'stored', 'stand-in' or 'recomputed', ``path``, ``npz_sha256``).
    """
    setup = paper_setup() if setup is None else setup
    say = _quiet(progress)
    if recompute_designs:
        return _recompute_designs(setup, say)
    fallbacks = {"security": standin.standin_security_design,
                 "conventional": standin.standin_conventional_design}
    out = {}
    for role, stem in DESIGN_FILES.items():
        path = Path(data_dir) / "gains" / stem
        if path.with_suffix(".json").exists() or path.with_suffix(".npz").exists():
            design = load_design(path, setup)
            manifest = read_manifest(path.with_suffix(".json"))   # load_design checked it
            prov = {"source": "stored", "path": path.as_posix(),
                    "npz_sha256": manifest["npz_sha256"]}
            say(f"[reproduce] {role}: stored design {path} ({design.name}, {design.status})")
        else:
            design = fallbacks[role](setup)
            prov = {"source": "stand-in", "path": "", "npz_sha256": ""}
            say(f"[reproduce] STAND-IN USED for the {role} design: {path}.npz/.json not found; "
                f"using qsec.design.standin.{fallbacks[role].__name__} ({design.label})")
        if role == "security" and not design.attack_states:
            raise ValueError(f"{path}: the security design must have attack states")
        out[role] = (design, prov)
    return out


def _recompute_designs(setup: Setup, say) -> dict:
    out = {}
    for role, stem in DESIGN_FILES.items():
        func_name = DESIGN_STEPS.get(stem)
        if func_name is None:
            raise ValueError(f"recompute_designs: no design step is known for '{stem}' "
                             f"(known: {sorted(DESIGN_STEPS)})")
        # looked up at call time through the package, so a test can stand a fake design step in
        func = getattr(qsec.design, func_name, None)
        if func is None:
            raise NotImplementedError(f"recompute_designs: qsec.design.{func_name} does not exist "
                                      "yet; store the designs in data/gains and load them")
        say(f"[reproduce] recomputing the {role} design (qsec.design.{func_name}); minutes")
        result = func(setup)
        if not getattr(result, "ok", False):
            raise RuntimeError(f"recompute_designs: the {role} design failed at stage "
                               f"{getattr(result, 'stage', '?')}: {getattr(result, 'reason', '?')}")
        out[role] = (result.design, {"source": "recomputed", "path": "", "npz_sha256": ""})
    return out


def _realization(setup: Setup, runs: int, seed: int, steps: int | None) -> Realization:
    """The draws of the paper's horizon cut to ``steps`` (a short flight starts the long one)."""
    full = draw_realization(setup, runs=runs, seed=seed)
    if steps is None or steps == full.steps:
        return full
    if steps > full.steps:
        return draw_realization(setup, runs=runs, seed=seed, steps=steps)
    cut = slice(0, steps)
    return Realization(seed=full.seed, runs=full.runs, steps=steps,
                       measurement_noise=full.measurement_noise[:, cut],
                       wiener=full.wiener[:, cut],
                       torque_attack_noise=full.torque_attack_noise[:, cut],
                       downlink=ChannelRealization(full.downlink.delayed[:, cut],
                                                   full.downlink.delay[:, cut]),
                       uplink=ChannelRealization(full.uplink.delayed[:, cut],
                                                 full.uplink.delay[:, cut]))


def legend_label(role: str, design: ObserverBasedDesign) -> str:
    """The one-line legend entry of a design in Figs. 3-13 (at most :data:`MAX_LEGEND_CHARS`).

    Parameters
    ----------
    role : {'security', 'conventional'}
        Its role in Section V; names a design that :data:`LEGEND_LABELS` does not know.
    design : ObserverBasedDesign

    Returns
    -------
    str
        :data:`LEGEND_LABELS` of the design's name, else ``'<role> (<name>)'`` cut to fit.

    Examples
    --------
    >>> import qsec
    >>> from qsec.design.standin import standin_security_design
    >>> legend_label("security", standin_security_design(qsec.paper_setup()))
    'security observer-based (stand-in)'
    """
    if role not in ("security", "conventional"):
        raise ValueError(f"role: must be 'security' or 'conventional', got {role!r}")
    text = LEGEND_LABELS.get(design.name, f"{role} ({design.name})")
    return text if len(text) <= MAX_LEGEND_CHARS else text[:MAX_LEGEND_CHARS - 3] + "..."


def _window(t: np.ndarray, start: float) -> np.ndarray:
    return t >= start - 1e-12


@dataclass(eq=False)
class Section5Flight:
    """Both designs flown on one seeded realization of the paper's scenario (run 0).

    Attributes
    ----------
    setup : Setup
    designs : dict
        Role -> (design, provenance), as :func:`load_designs`.
    results : dict
        Role -> :class:`qsec.simulation.SimulationResult` with trajectories and realization.
    seed : int
        Seed of the realization.
    """

    setup: Setup
    designs: dict
    results: dict
    seed: int
    _frames: dict = field(default_factory=dict, repr=False)

    @property
    def security(self) -> SimulationResult:
        """Result of the security design (the paper's proposed architecture, our gains)."""
        return self.results["security"]

    @property
    def conventional(self) -> SimulationResult:
        """Result of the conventional design (after [43])."""
        return self.results["conventional"]

    @property
    def labels(self) -> tuple:
        """Legend labels (security, conventional) naming whose gains flew."""
        return tuple(legend_label(role, self.designs[role][0])
                     for role in ("security", "conventional"))

    def frame(self, role: str) -> pd.DataFrame:
        """Run 0 of one design as :meth:`SimulationResult.to_pandas` (cached)."""
        if role not in self.results:
            raise ValueError(f"role: must be one of {sorted(self.results)}, got {role!r}")
        if role not in self._frames:
            self._frames[role] = self.results[role].to_pandas(0)
        return self._frames[role]


def fly_section5(data_dir="data", seed: int = 0, steps: int | None = None,
                 recompute_designs: bool = False, progress=None,
                 setup: Setup | None = None) -> Section5Flight:
    """Fly the security and the conventional design on the same realization of Section V.

    Parameters
    ----------
    data_dir : str or Path
        Where ``gains/`` holds the stored designs (see :func:`load_designs`).
    seed : int
        Seed of the realization (run 0 of ``SeedSequence(seed)``).
    steps : int, optional
        Horizon in samples; default the paper's 6000 (T = 60 s). A shorter flight is the
        start of the 60 s flight.
    recompute_designs : bool
        Recompute the designs (minutes) instead of loading them.
    progress : callable or None
    setup : Setup, optional
        Default :func:`qsec.paper_setup`.

    Returns
    -------
    Section5Flight

    Raises
    ------
    ValueError
        If a run diverged (no figure or table is made from a diverged run).
    """
    seed = _check_int(seed, "seed", 0)
    if steps is not None:
        steps = _check_int(steps, "steps", 2)
    say = _quiet(progress)
    setup = paper_setup() if setup is None else setup
    designs = load_designs(setup, data_dir, recompute_designs, say)
    rz = _realization(setup, 1, seed, steps)
    say(f"[reproduce] simulating both designs on realization seed={seed}, {rz.steps} steps")
    results = {role: simulate(setup, d, realization=rz, trajectories=True)
               for role, (d, _) in designs.items()}
    for role, res in results.items():
        if res.diverged[0]:
            raise ValueError(f"{role}: design '{res.design_name}' diverged at step "
                             f"{int(res.divergence_step[0])} on realization seed={seed}; "
                             "refusing to draw figures of a diverged run")
    return Section5Flight(setup=setup, designs=designs, results=results, seed=seed)
