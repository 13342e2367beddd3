"""The arrays of a batched closed-loop simulation and their views: MISE/MITSE, pandas tables.

:class:`SimulationResult` keeps, per Monte Carlo run of the loop (6), (32), (34), the squared
tracking, estimation and attack-estimation errors, the weighted error and disturbance
energies of the H-infinity ratio, the divergence flags and, when requested, the trajectories
(X, X-hat, U, U_p of the downlink (5), Y and Y_p of the uplink (4), f_a).
:meth:`~SimulationResult.summary` is the per-run table of the Section V metrics (MISE, MITSE),
:meth:`~SimulationResult.to_pandas` one run with named columns.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from qsec.model import quadrotor
from qsec.model.params import Setup
from qsec.simulation import metrics
from qsec.simulation.realization import Realization

__all__ = ["SimulationResult", "run_sums", "SERIES", "SUM_COLUMNS"]

SERIES = ("tracking_sq", "estimation_sq", "attack_sq", "weighted_error", "disturbance_energy",
          "reference_energy")
"""The per-step series (runs, steps + 1) of a result that keeps them."""

SUM_COLUMNS = ("MISE_T", "MITSE_T", "MISE_O", "MITSE_O", "MISE_a", "MITSE_a",
               "weighted_error_energy", "disturbance_energy", "reference_energy")
"""The per-run sums of :func:`run_sums`, the numeric columns of ``summary()``."""


def run_sums(series: dict, t: np.ndarray) -> dict:
    """Per-run sums of the series: the numeric columns of :meth:`SimulationResult.summary`.

    Every row is reduced on its own, so a chunk's sums are those of the same runs among any
    others, bit for bit (``simulate(..., series=False)`` keeps only these).

    Parameters
    ----------
    series : dict
        :data:`SERIES` -> array (runs, steps + 1) (a :class:`SimulationResult`'s series).
    t : numpy.ndarray (steps + 1,)
        The sample times (the MITSE weight).

    Returns
    -------
    dict
        :data:`SUM_COLUMNS` -> array (runs,): MISE = sum_k |e(k)|^2, MITSE =
        sum_k t_k |e(k)|^2, NaN where a run diverged.

    Examples
    --------
    >>> import numpy as np
    >>> ones = np.ones((2, 3))
    >>> sums = run_sums({k: ones for k in SERIES}, np.array([0.0, 0.5, 1.0]))
    >>> sums["MISE_T"].tolist(), sums["MITSE_T"].tolist()
    ([3.0, 3.0], [1.5, 1.5])
    """
    sums = {}
    with np.errstate(invalid="ignore"):
        for kind, key in (("T", "tracking_sq"), ("O", "estimation_sq"), ("a", "attack_sq")):
            sums[f"MISE_{kind}"] = series[key].sum(axis=1)
            sums[f"MITSE_{kind}"] = (series[key] * t).sum(axis=1)
        sums["weighted_error_energy"] = series["weighted_error"].sum(axis=1)
        for key in ("disturbance_energy", "reference_energy"):
            sums[key] = series[key].sum(axis=1)
    return sums


@dataclass(eq=False)
class SimulationResult:
    """Arrays of a batched closed-loop simulation.

    Trajectories (when requested) have shape (runs, steps + 1, ...) for states and (runs,
    steps, ...) for signals. The per-step series :data:`SERIES` (runs, steps + 1) are None
    after ``simulate(..., series=False)``: ``run_sums`` then holds their per-run sums.
    """

    setup: Setup
    design_name: str
    t: np.ndarray
    xr: np.ndarray
    fs: np.ndarray
    diverged: np.ndarray
    divergence_step: np.ndarray
    tracking_sq: np.ndarray | None
    estimation_sq: np.ndarray | None
    attack_sq: np.ndarray | None
    weighted_error: np.ndarray | None
    disturbance_energy: np.ndarray | None
    reference_energy: np.ndarray | None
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
    run_sums: dict | None = None
    """:data:`SUM_COLUMNS` -> (runs,) when the result kept no series (``series=False``)."""

    @property
    def has_series(self) -> bool:
        """Whether the per-step series are kept (False after ``simulate(..., series=False)``)."""
        return self.tracking_sq is not None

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
        if kind in ("tracking", "estimation", "attack") and not self.has_series:
            raise ValueError("result: kept no series (simulate(..., series=False) keeps per-run "
                             f"sums only): the running {kind} MISE/MITSE needs "
                             "simulate(..., series=True), the default; summary() has the "
                             "final values")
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
        if self.has_series:
            sums = run_sums({k: getattr(self, k) for k in SERIES}, self.t)
        elif self.run_sums is not None:
            sums = self.run_sums
        else:
            raise ValueError("result: keeps neither series nor run_sums")
        table = pd.DataFrame({"run": np.arange(self.runs), "diverged": self.diverged,
                              "divergence_step": self.divergence_step,
                              **{k: sums[k] for k in SUM_COLUMNS}})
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

        st, inp, out = quadrotor.STATE_NAMES, quadrotor.INPUT_NAMES, quadrotor.OUTPUT_NAMES
        fa = [f"f_a{i + 1}" for i in range(4)]
        for names, fmt, values in ((st, "{}", self.x[run]), (st, "{}_hat", self.xhat[run]),
                                   (st, "{}_ref", self.xr), (inp, "{}", pad(self.u[run])),
                                   (inp, "{}_p", pad(self.up[run])),
                                   (out, "y_{}", pad(self.y[run])),
                                   (out, "yp_{}", pad(self.yp[run])),
                                   (fa, "{}", pad(self.fa[run]))):
            for i, nm in enumerate(names):
                cols[fmt.format(nm)] = values[:, i]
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
