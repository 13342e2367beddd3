"""The arrays of a batched closed-loop simulation and their views: MISE/MITSE, pandas tables.

:class:`SimulationResult` keeps, per Monte Carlo run of the loop (6), (32), (34), the squared
tracking error |X - X_r|^2, estimation error |X - X-hat|^2 and attack-estimation error, the
weighted error and disturbance energies of the H-infinity ratio, the divergence flags and,
when requested, the trajectories (X, X-hat, U, U_p of the downlink (5), Y and Y_p of the
uplink (4), f_a). :meth:`~SimulationResult.summary` is the per-run table of the Section V
metrics (MISE, MITSE of :mod:`qsec.simulation.metrics`), :meth:`~SimulationResult.to_pandas`
one run with named columns.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from qsec.model import quadrotor
from qsec.model.params import Setup
from qsec.simulation import metrics
from qsec.simulation.realization import Realization

__all__ = ["SimulationResult"]


@dataclass(eq=False)
class SimulationResult:
    """Arrays of a batched closed-loop simulation.

    Trajectory arrays (present when ``trajectories`` was requested) have shape
    (runs, steps + 1, ...) for states and (runs, steps, ...) for signals; ``t`` has
    steps + 1 samples. Per-step squared errors (runs, steps + 1) are always kept, so
    MISE/MITSE are available for every run.
    """

    setup: Setup
    design_name: str
    t: np.ndarray
    xr: np.ndarray
    fs: np.ndarray
    diverged: np.ndarray
    divergence_step: np.ndarray
    tracking_sq: np.ndarray
    estimation_sq: np.ndarray
    attack_sq: np.ndarray
    weighted_error: np.ndarray
    disturbance_energy: np.ndarray
    reference_energy: np.ndarray
    attack_states: bool
    x: np.ndarray | None = None
    xhat: np.ndarray | None = None
    u: np.ndarray | None = None
    up: np.ndarray | None = None
    y: np.ndarray | None = None
    yp: np.ndarray | None = None
    fa: np.ndarray | None = None
    realization: Realization | None = None
    info: dict = field(default_factory=dict)
    model_setup: Setup | None = None
    """The setup the observer/controller models were built from (None: ``setup``)."""

    @property
    def runs(self) -> int:
        """Number of Monte Carlo runs."""
        return self.diverged.shape[0]

    def mise(self, kind: str = "tracking") -> np.ndarray:
        """Running MISE per run, shape (runs, steps + 1); kind in tracking/estimation/attack."""
        return metrics.mise(self._sq(kind))

    def mitse(self, kind: str = "tracking") -> np.ndarray:
        """Running MITSE per run, shape (runs, steps + 1)."""
        return metrics.mitse(self._sq(kind), self.setup.h)

    def _sq(self, kind):
        try:
            return {"tracking": self.tracking_sq, "estimation": self.estimation_sq,
                    "attack": self.attack_sq}[kind]
        except KeyError:
            raise ValueError(f"kind: must be 'tracking', 'estimation' or 'attack', got {kind!r}")

    def require_converged(self):
        """Raise ``RuntimeError`` naming the diverged runs, if any."""
        if self.diverged.any():
            bad = np.flatnonzero(self.diverged)
            raise RuntimeError(f"{self.design_name}: {bad.size} of {self.runs} runs diverged "
                               f"(runs {bad[:10].tolist()}..., first at step "
                               f"{int(self.divergence_step[bad].min())})")

    def summary(self):
        """Per-run table: diverged, divergence step, final MISE/MITSE, energies.

        For a diverged run every sum is NaN (a partial sum up to the divergence would look
        like a result); filter on ``diverged``.
        """
        import pandas as pd
        with np.errstate(invalid="ignore"):
            table = pd.DataFrame({
                "run": np.arange(self.runs), "diverged": self.diverged,
                "divergence_step": self.divergence_step,
                "MISE_T": self.tracking_sq.sum(axis=1),
                "MITSE_T": (self.tracking_sq * self.t).sum(axis=1),
                "MISE_O": self.estimation_sq.sum(axis=1),
                "MITSE_O": (self.estimation_sq * self.t).sum(axis=1),
                "MISE_a": self.attack_sq.sum(axis=1),
                "MITSE_a": (self.attack_sq * self.t).sum(axis=1),
                "weighted_error_energy": self.weighted_error.sum(axis=1),
                "disturbance_energy": self.disturbance_energy.sum(axis=1),
                "reference_energy": self.reference_energy.sum(axis=1),
            })
        table.loc[self.diverged, table.columns[3:]] = np.nan
        return table

    def to_pandas(self, run: int = 0):
        """One run as a DataFrame with named columns (needs trajectories).

        Columns: t; the 12 states; ``<state>_hat``; ``<state>_ref``; U (F, tau_*); U_p
        (``<input>_p``); measured outputs ``y_*`` and received ``yp_*``; attacks f_a1..f_a4,
        f_s and their estimates (with attack states); delta, tau1, beta, tau2.
        Signal columns are NaN at the last sample (they exist for k < steps).
        """
        import pandas as pd
        if self.x is None:
            raise ValueError("to_pandas: this result kept no trajectories (simulate(..., "
                             "trajectories=True))")
        if not 0 <= run < self.runs:
            raise ValueError(f"run: must be in [0, {self.runs}), got {run}")
        n1 = self.t.size
        cols = {"t": self.t}

        def pad(a):
            out = np.full((n1,) + a.shape[1:], np.nan)
            out[:a.shape[0]] = a
            return out

        for i, nm in enumerate(quadrotor.STATE_NAMES):
            cols[nm] = self.x[run, :, i]
        for i, nm in enumerate(quadrotor.STATE_NAMES):
            cols[f"{nm}_hat"] = self.xhat[run, :, i]
        for i, nm in enumerate(quadrotor.STATE_NAMES):
            cols[f"{nm}_ref"] = self.xr[:, i]
        for i, nm in enumerate(quadrotor.INPUT_NAMES):
            cols[nm] = pad(self.u[run, :, i])
        for i, nm in enumerate(quadrotor.INPUT_NAMES):
            cols[f"{nm}_p"] = pad(self.up[run, :, i])
        for i, nm in enumerate(quadrotor.OUTPUT_NAMES):
            cols[f"y_{nm}"] = pad(self.y[run, :, i])
        for i, nm in enumerate(quadrotor.OUTPUT_NAMES):
            cols[f"yp_{nm}"] = pad(self.yp[run, :, i])
        for i in range(4):
            cols[f"f_a{i + 1}"] = pad(self.fa[run, :, i])
        cols["f_s"] = pad(self.fs[:, 0])
        if self.attack_states:
            na = 4 * (self.setup.lag + 1)
            for i in range(4):
                cols[f"f_a{i + 1}_hat"] = self.xhat[run, :, 12 + i]
            cols["f_s_hat"] = self.xhat[run, :, 12 + na]
        if self.realization is not None:
            rz = self.realization
            cols["delta"] = pad(rz.downlink.delayed[run].astype(float))
            cols["tau1"] = pad(rz.downlink.delay[run].astype(float))
            cols["beta"] = pad(rz.uplink.delayed[run].astype(float))
            cols["tau2"] = pad(rz.uplink.delay[run].astype(float))
        return pd.DataFrame(cols)
