"""Figures 3-13 of Section V: one function per figure, data in, matplotlib figure out.

Every function takes simulation data -- a :class:`qsec.simulate.SimulationResult`
(with trajectories) or the DataFrame of :meth:`SimulationResult.to_pandas` for the
time-series figures, or the DataFrame of :func:`metric_curves` for the MISE/MITSE
figures -- and returns a :class:`matplotlib.figure.Figure`. Nothing here runs a
design or a simulation, and nothing touches pyplot's global state: figures are built
with ``matplotlib.figure.Figure`` directly, so they render headless (Agg) and can be
saved with ``fig.savefig(path)``.

Comparison figures (4-8, 11, 12) take two results: the security design first and the
conventional design (the paper's reference [43]) second, simulated on the *same*
realization (checked when both are results that kept their realization; for DataFrames
that is the caller's duty). The legend labels come from the caller (``labels``), by
default from the results' design names; they should say whose gains were used (ours,
stand-in, ...), because none of these curves comes from the paper's own gains, which
were never printed.

A run that diverged, or data with non-finite samples, is refused with ``ValueError``:
no figure is drawn from NaNs.

==========================================  ======  ===============================
function                                     figure  content
==========================================  ======  ===============================
:func:`attack_estimates_figure`              3       f_s, f_a,1..f_a,4 and estimates
:func:`path_3d_figure`                       4       3-D path, desired vs both designs
:func:`position_velocity_figure`             5       x, y, z and velocities
:func:`attitude_rate_figure`                 6       phi, theta, psi and rates
:func:`position_velocity_estimation_figure`  7       estimation errors, positions
:func:`attitude_rate_estimation_figure`      8       estimation errors, attitudes
:func:`control_input_figure`                 9       F, tau_phi, tau_theta, tau_psi
:func:`network_figure`                       10      delta, tau_1, beta, tau_2
:func:`tracking_mise_figure`                 11      MISE_T (a), MITSE_T (b)
:func:`estimation_mise_figure`               12      MISE_O (a), MITSE_O (b)
:func:`attack_mise_figure`                   13      MISE_a (a), MITSE_a (b)
==========================================  ======  ===============================
"""

from __future__ import annotations

import textwrap

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from qsec.model.quadrotor import INPUT_NAMES, STATE_NAMES
from qsec.simulation.engine import SimulationResult

__all__ = [
    "attack_estimates_figure", "path_3d_figure", "position_velocity_figure",
    "attitude_rate_figure", "position_velocity_estimation_figure",
    "attitude_rate_estimation_figure", "control_input_figure", "network_figure",
    "tracking_mise_figure", "estimation_mise_figure", "attack_mise_figure",
    "metric_curves", "metric_bands", "paper_figures", "FIGURE_FILE_NAMES", "METRIC_COLUMNS",
    "BAND_PERCENTILES",
]

FIGURE_FILE_NAMES = {
    3: "fig03_attacks", 4: "fig04_path_3d", 5: "fig05_position_velocity",
    6: "fig06_attitude_rates", 7: "fig07_estimation_error_position_velocity",
    8: "fig08_estimation_error_attitude_rates", 9: "fig09_control_inputs",
    10: "fig10_network_delays", 11: "fig11_tracking_mise_mitse",
    12: "fig12_estimation_mise_mitse", 13: "fig13_attack_mise_mitse",
}
"""Paper figure number -> file stem used by :func:`qsec.reproduce.reproduce`."""

METRIC_COLUMNS = ("MISE_T", "MITSE_T", "MISE_O", "MITSE_O", "MISE_a", "MITSE_a")
"""Columns of :func:`metric_curves` (T: tracking, O: state estimation, a: attack)."""

_KIND_SUFFIX = {"tracking": "T", "estimation": "O", "attack": "a"}

BAND_PERCENTILES = (5, 50, 95)
"""Percentiles of :func:`metric_bands`: the 5-95 % band of a Monte Carlo and its median."""

_TEX_STATE = {
    "x": "$x$ (m)", "x_dot": r"$\dot x$ (m/s)", "y": "$y$ (m)", "y_dot": r"$\dot y$ (m/s)",
    "z": "$z$ (m)", "z_dot": r"$\dot z$ (m/s)", "phi": r"$\phi$ (rad)",
    "phi_dot": r"$\dot\phi$ (rad/s)", "theta": r"$\theta$ (rad)",
    "theta_dot": r"$\dot\theta$ (rad/s)", "psi": r"$\psi$ (rad)",
    "psi_dot": r"$\dot\psi$ (rad/s)",
}
_TEX_INPUT = {"F": "$F$ (N)", "tau_phi": r"$\tau_\phi$ (N m)", "tau_theta": r"$\tau_\theta$ (N m)",
              "tau_psi": r"$\tau_\psi$ (N m)"}
_TEX_ATTACK = {"f_s": "$f_s$", "f_a1": "$f_{a,1}$ (N)", "f_a2": "$f_{a,2}$ (N m)",
               "f_a3": "$f_{a,3}$ (N m)", "f_a4": "$f_{a,4}$ (N m)"}

_STYLE = {  # reference on top, then the security design over the conventional one
    "reference": dict(color="black", linestyle="--", linewidth=1.2, zorder=4),
    "security": dict(color="tab:blue", linewidth=1.0, zorder=3),
    "conventional": dict(color="tab:red", linewidth=1.0, alpha=0.85, zorder=2),
    "true": dict(color="black", linewidth=1.0),
    "estimate": dict(color="tab:blue", linewidth=0.9, alpha=0.9),
}
_BAND_ALPHA = 0.2


# ----------------------------------------------------------------------------- data checks

def _run_index(result: SimulationResult, run: int, field: str) -> int:
    if int(run) != run or not 0 <= run < result.runs:
        raise ValueError(f"{field}: run must be an integer in [0, {result.runs}), got {run}")
    return int(run)


def _refuse_diverged(result: SimulationResult, run: int, field: str):
    if result.diverged[run]:
        step = int(result.divergence_step[run])
        raise ValueError(
            f"{field}: run {run} of design '{result.design_name}' diverged at step {step} "
            f"(t = {step * result.setup.h:g} s); refusing to plot a diverged run")


def _trajectory_frame(data, run: int, field: str) -> tuple[pd.DataFrame, str]:
    """DataFrame of one run (as :meth:`SimulationResult.to_pandas`) and a default label."""
    if isinstance(data, SimulationResult):
        run = _run_index(data, run, field)
        _refuse_diverged(data, run, field)
        if data.x is None:
            raise ValueError(f"{field}: the result of '{data.design_name}' kept no trajectories; "
                             "simulate with trajectories=True")
        return data.to_pandas(run), data.design_name
    if isinstance(data, pd.DataFrame):
        if "t" not in data.columns:
            raise ValueError(f"{field}: a DataFrame must have the columns of "
                             "SimulationResult.to_pandas (no 't' column found)")
        return data, "design"
    raise ValueError(f"{field}: must be a SimulationResult or a DataFrame from "
                     f"SimulationResult.to_pandas, got {type(data).__name__}")


def _columns(frame: pd.DataFrame, columns, field: str, signal: bool = False) -> np.ndarray:
    """Finite values of ``columns``; signals (defined for k < steps) drop the last sample."""
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        raise ValueError(f"{field}: missing columns {missing} (need a result with "
                         "trajectories; attack estimates need a design with attack states; "
                         "delays need the realization)")
    values = frame[list(columns)].to_numpy(dtype=float)
    if signal:
        values = values[:-1]
    if values.shape[0] < 2:
        raise ValueError(f"{field}: need at least 2 samples to draw a curve")
    bad = ~np.all(np.isfinite(values), axis=0)
    if bad.any():
        names = [c for c, b in zip(columns, bad) if b]
        raise ValueError(f"{field}: non-finite samples in {names}; refusing to draw NaN curves "
                         "(did the run diverge?)")
    return values


def _time(frame: pd.DataFrame, field: str, signal: bool = False) -> np.ndarray:
    return _columns(frame, ["t"], field, signal)[:, 0]


def _check_same_grid(t_sec: np.ndarray, t_conv: np.ndarray):
    if t_sec.shape != t_conv.shape or not np.allclose(t_sec, t_conv):
        raise ValueError("conventional: its time grid differs from the security design's; "
                         "simulate both on the same realization and horizon")


def _check_same_realization(security, conventional, run: int):
    """Both results must come from the same draws (when both kept their realization)."""
    if not (isinstance(security, SimulationResult) and isinstance(conventional, SimulationResult)):
        return
    rs, rc = security.realization, conventional.realization
    if rs is None or rc is None:
        return
    same = (rs.steps == rc.steps
            and np.array_equal(rs.measurement_noise[run], rc.measurement_noise[run])
            and np.array_equal(rs.wiener[run], rc.wiener[run])
            and np.array_equal(rs.downlink.delayed[run], rc.downlink.delayed[run])
            and np.array_equal(rs.uplink.delayed[run], rc.uplink.delayed[run]))
    if not same:
        raise ValueError("conventional: simulated on a different realization than the security "
                         "design; a comparison needs the same noise, attacks and delays "
                         "(simulate(setup, design, realization=rz) for both)")


def _pair(security, conventional, run: int, labels, field: str):
    fs, ls = _trajectory_frame(security, run, "security")
    fc, lc = _trajectory_frame(conventional, run, "conventional")
    _check_same_realization(security, conventional, run)
    _check_same_grid(_time(fs, field), _time(fc, field))
    labels = _labels(labels, (ls, lc))
    return fs, fc, labels


def _labels(labels, default):
    if labels is None:
        return tuple(default)
    if isinstance(labels, str) or len(labels) != len(default):
        raise ValueError(f"labels: must be a sequence of {len(default)} strings "
                         "(security design, conventional design)")
    return tuple(str(s) for s in labels)


def _single_label(label, default):
    return default if label is None else str(label)


def _finish(fig: Figure, title: str, handles, legend_labels):
    fig.suptitle(textwrap.fill(title, width=int(11 * fig.get_figwidth())), fontsize=10)
    if handles:
        width = int(13 * fig.get_figwidth())
        fig.legend(handles, [textwrap.fill(str(s), width=width) for s in legend_labels],
                   loc="outside lower center", ncols=1, fontsize=8, frameon=False)
    return fig


def _grid(nrows, ncols, figsize, sharex=True):
    fig = Figure(figsize=figsize, layout="constrained")
    axes = fig.subplots(nrows, ncols, sharex=sharex, squeeze=False)
    return fig, axes


# --------------------------------------------------------------------------- Fig. 3

def attack_estimates_figure(result, run: int = 0, label: str | None = None) -> Figure:
    """Fig. 3: attack signals f_s, f_a,1 .. f_a,4 and their observer estimates.

    Parameters
    ----------
    result : SimulationResult or pandas.DataFrame
        Security design (observer with attack states, eq. (32)); a DataFrame must have the
        columns of :meth:`SimulationResult.to_pandas` including ``f_s_hat``, ``f_a1_hat`` ...
    run : int
        Monte Carlo run to draw.
    label : str, optional
        Name of the design in the title; default the result's design name.

    Returns
    -------
    matplotlib.figure.Figure
        Five axes (f_s, f_a,1, f_a,2, f_a,3, f_a,4), true signal and estimate.

    Raises
    ------
    ValueError
        If the run diverged, the design has no attack states, or samples are non-finite.
    """
    frame, default = _trajectory_frame(result, run, "result")
    label = _single_label(label, default)
    names = ("f_s", "f_a1", "f_a2", "f_a3", "f_a4")
    t = _time(frame, "result", signal=True)
    true = _columns(frame, names, "result", signal=True)
    est = _columns(frame, [f"{n}_hat" for n in names], "result", signal=True)
    fig, axes = _grid(5, 1, (7.5, 9.0))
    for i, name in enumerate(names):
        ax = axes[i, 0]
        h_true, = ax.plot(t, true[:, i], **_STYLE["true"])
        h_est, = ax.plot(t, est[:, i], **_STYLE["estimate"])
        ax.set_ylabel(_TEX_ATTACK[name])
        ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("time (s)")
    return _finish(fig, f"Fig. 3: attack signals and their estimates ({label})",
                   [h_true, h_est], ["attack signal", "estimate (observer (32))"])


# --------------------------------------------------------------------------- Fig. 4

def path_3d_figure(security, conventional, run: int = 0, labels=None) -> Figure:
    """Fig. 4: 3-D flight path, desired (reference X_r) vs security and conventional designs.

    Parameters
    ----------
    security, conventional : SimulationResult or pandas.DataFrame
        The two designs on the same realization.
    run : int
    labels : (str, str), optional
        Legend labels of the security and the conventional design.

    Returns
    -------
    matplotlib.figure.Figure
        One 3-D axes.
    """
    fs, fc, labels = _pair(security, conventional, run, labels, "security")
    ref = _columns(fs, ["x_ref", "y_ref", "z_ref"], "security")
    ps = _columns(fs, ["x", "y", "z"], "security")
    pc = _columns(fc, ["x", "y", "z"], "conventional")
    fig = Figure(figsize=(7.0, 6.5), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    h0, = ax.plot(*ref.T, **_STYLE["reference"])
    h1, = ax.plot(*ps.T, **_STYLE["security"])
    h2, = ax.plot(*pc.T, **_STYLE["conventional"])
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    return _finish(fig, "Fig. 4: 3-D trajectory, desired vs the two designs", [h0, h1, h2],
                   ["desired (reference model X_r)", *labels])


# ----------------------------------------------------------------------- Figs. 5-8

def _state_comparison(security, conventional, run, labels, states, title, error: bool):
    fs, fc, labels = _pair(security, conventional, run, labels, "security")
    t = _time(fs, "security")
    fig, axes = _grid(3, 2, (9.0, 7.5))
    handles = []
    for idx, name in enumerate(states):
        ax = axes[idx // 2, idx % 2]
        if error:
            es = np.diff(_columns(fs, [f"{name}_hat", name], "security"), axis=1)[:, 0]
            ec = np.diff(_columns(fc, [f"{name}_hat", name], "conventional"), axis=1)[:, 0]
            h1, = ax.plot(t, es, **_STYLE["security"])
            h2, = ax.plot(t, ec, **_STYLE["conventional"])
            ax.axhline(0.0, color="0.5", linewidth=0.6)
            handles = [h1, h2]
            ax.set_ylabel("error " + _TEX_STATE[name])
        else:
            ref = _columns(fs, [f"{name}_ref"], "security")[:, 0]
            h1, = ax.plot(t, _columns(fs, [name], "security")[:, 0], **_STYLE["security"])
            h2, = ax.plot(t, _columns(fc, [name], "conventional")[:, 0], **_STYLE["conventional"])
            h0, = ax.plot(t, ref, **_STYLE["reference"])
            handles = [h0, h1, h2]
            ax.set_ylabel(_TEX_STATE[name])
        ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    legend = list(labels) if error else ["reference X_r", *labels]
    return _finish(fig, title, handles, legend)


def position_velocity_figure(security, conventional, run: int = 0, labels=None) -> Figure:
    """Fig. 5: positions x, y, z (left) and velocities (right) vs the reference, both designs.

    Parameters
    ----------
    security, conventional : SimulationResult or pandas.DataFrame
        The two designs on the same realization.
    run : int
    labels : (str, str), optional

    Returns
    -------
    matplotlib.figure.Figure
        Six axes in a 3 x 2 grid.
    """
    return _state_comparison(security, conventional, run, labels, STATE_NAMES[:6],
                             "Fig. 5: position / velocity tracking", error=False)


def attitude_rate_figure(security, conventional, run: int = 0, labels=None) -> Figure:
    """Fig. 6: attitudes phi, theta, psi (left) and angular velocities (right), both designs.

    Returns
    -------
    matplotlib.figure.Figure
        Six axes in a 3 x 2 grid.
    """
    return _state_comparison(security, conventional, run, labels, STATE_NAMES[6:],
                             "Fig. 6: attitude / angular velocity tracking", error=False)


def position_velocity_estimation_figure(security, conventional, run: int = 0,
                                        labels=None) -> Figure:
    """Fig. 7: estimation errors x - x-hat of positions and velocities, both designs.

    Returns
    -------
    matplotlib.figure.Figure
        Six axes in a 3 x 2 grid.
    """
    return _state_comparison(security, conventional, run, labels, STATE_NAMES[:6],
                             "Fig. 7: estimation errors of position / velocity (X - X-hat)",
                             error=True)


def attitude_rate_estimation_figure(security, conventional, run: int = 0,
                                    labels=None) -> Figure:
    """Fig. 8: estimation errors of attitudes and angular velocities, both designs.

    Returns
    -------
    matplotlib.figure.Figure
        Six axes in a 3 x 2 grid.
    """
    return _state_comparison(security, conventional, run, labels, STATE_NAMES[6:],
                             "Fig. 8: estimation errors of attitude / angular velocity "
                             "(X - X-hat)", error=True)


# --------------------------------------------------------------------------- Fig. 9

def control_input_figure(result, run: int = 0, label: str | None = None) -> Figure:
    """Fig. 9: control inputs U = [F, tau_phi, tau_theta, tau_psi] of eq. (34).

    Parameters
    ----------
    result : SimulationResult or pandas.DataFrame
        The security design.
    run : int
    label : str, optional

    Returns
    -------
    matplotlib.figure.Figure
        Four axes (controller output U(kh), before the downlink channel).
    """
    frame, default = _trajectory_frame(result, run, "result")
    label = _single_label(label, default)
    t = _time(frame, "result", signal=True)
    u = _columns(frame, INPUT_NAMES, "result", signal=True)
    fig, axes = _grid(4, 1, (7.5, 7.5))
    for i, name in enumerate(INPUT_NAMES):
        ax = axes[i, 0]
        ax.plot(t, u[:, i], **_STYLE["security"])
        ax.set_ylabel(_TEX_INPUT[name])
        ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("time (s)")
    return _finish(fig, f"Fig. 9: control inputs U(kh) ({label})", [], [])


# -------------------------------------------------------------------------- Fig. 10

def network_figure(result, run: int = 0) -> Figure:
    """Fig. 10: Bernoulli sequences delta(kh), beta(kh) and the delays tau_1(k), tau_2(k).

    The delays are drawn as applied: tau(k) where the Bernoulli variable is 1, else 0
    (eqs. (4)-(5)).

    Parameters
    ----------
    result : SimulationResult or pandas.DataFrame
        Any design's result that kept its realization (columns delta, tau1, beta, tau2).
    run : int

    Returns
    -------
    matplotlib.figure.Figure
        Four axes: delta, tau_1, beta, tau_2.
    """
    frame, _ = _trajectory_frame(result, run, "result")
    t = _time(frame, "result", signal=True)
    delta, tau1, beta, tau2 = _columns(frame, ["delta", "tau1", "beta", "tau2"], "result",
                                       signal=True).T
    panels = [(delta, r"$\delta(kh)$", "downlink (5)"),
              (delta * tau1, r"$\tau_1(k)$ (samples)", None),
              (beta, r"$\beta(kh)$", "uplink (4)"),
              (beta * tau2, r"$\tau_2(k)$ (samples)", None)]
    fig, axes = _grid(4, 1, (7.5, 6.5))
    for ax, (values, ylabel, name) in zip(axes[:, 0], panels):
        on = values > 0
        ax.vlines(t[on], 0.0, values[on], color="tab:blue", linewidth=0.6)
        ax.plot(t, values, ".", markersize=1.0, color="tab:blue")
        ax.set_ylabel(ylabel)
        ax.set_ylim(-0.1, max(1.0, float(values.max())) + 0.3)
        ax.grid(True, alpha=0.3)
        if name:
            ax.set_title(f"{name}: {int(on.sum())} of {on.size} samples delayed", fontsize=8)
    axes[-1, 0].set_xlabel("time (s)")
    return _finish(fig, "Fig. 10: network-induced delays", [], [])


# ----------------------------------------------------------------------- Figs. 11-13

def metric_curves(result: SimulationResult, run: int = 0) -> pd.DataFrame:
    """Running MISE/MITSE curves of one run (the data behind Figs. 11-13).

    Parameters
    ----------
    result : SimulationResult
    run : int

    Returns
    -------
    pandas.DataFrame
        Columns ``t`` and :data:`METRIC_COLUMNS`; the attack columns are NaN for a design
        without attack states.

    Raises
    ------
    ValueError
        If the run diverged (its curves would end in NaN).
    """
    if not isinstance(result, SimulationResult):
        raise ValueError(f"result: must be a SimulationResult, got {type(result).__name__}")
    run = _run_index(result, run, "result")
    _refuse_diverged(result, run, "result")
    cols = {"t": result.t}
    for kind, suffix in _KIND_SUFFIX.items():
        if kind == "attack" and not result.attack_states:
            cols[f"MISE_{suffix}"] = np.full(result.t.shape, np.nan)
            cols[f"MITSE_{suffix}"] = np.full(result.t.shape, np.nan)
        else:
            cols[f"MISE_{suffix}"] = result.mise(kind)[run]
            cols[f"MITSE_{suffix}"] = result.mitse(kind)[run]
    return pd.DataFrame(cols)


def metric_bands(result: SimulationResult, percentiles=BAND_PERCENTILES) -> pd.DataFrame:
    """Percentile curves of the running MISE/MITSE over the converged Monte Carlo runs.

    Beyond the paper, which shows one run: Figs. 11-13 draw the 5-95 % band of the runs
    beside the single-run curve.

    Parameters
    ----------
    result : SimulationResult
        A Monte Carlo (trajectories are not needed: the per-step squared errors are kept).
    percentiles : sequence of float
        Percentiles to compute, in [0, 100].

    Returns
    -------
    pandas.DataFrame
        Column ``t`` and, for each metric of :data:`METRIC_COLUMNS` and percentile p,
        ``<metric>_p<p>`` (e.g. ``MISE_T_p05``); attack columns are NaN without attack
        states. The number of converged runs used is in ``frame.attrs["runs"]``.

    Raises
    ------
    ValueError
        If no run converged or a percentile lies outside [0, 100].
    """
    if not isinstance(result, SimulationResult):
        raise ValueError(f"result: must be a SimulationResult, got {type(result).__name__}")
    pct = [float(p) for p in percentiles]
    if not pct or not all(0.0 <= p <= 100.0 for p in pct):
        raise ValueError(f"percentiles: must lie in [0, 100], got {percentiles}")
    ok = ~np.asarray(result.diverged, dtype=bool)
    if not ok.any():
        raise ValueError(f"result: all {result.runs} runs of '{result.design_name}' diverged; "
                         "no band to draw")
    cols = {"t": result.t}
    for kind, suffix in _KIND_SUFFIX.items():
        for metric, running in ((f"MISE_{suffix}", result.mise), (f"MITSE_{suffix}", result.mitse)):
            if kind == "attack" and not result.attack_states:
                values = np.full((len(pct), result.t.size), np.nan)
            else:
                values = np.percentile(running(kind)[ok], pct, axis=0)
            for p, row in zip(pct, values):
                cols[f"{metric}_p{p:02.0f}"] = row
    frame = pd.DataFrame(cols)
    frame.attrs["runs"] = int(ok.sum())
    return frame


def _draw_band(ax, band, metric, style):
    """Shade the 5-95 % band of ``band`` (a :func:`metric_bands` frame) under a curve."""
    lo, hi = f"{metric}_p05", f"{metric}_p95"
    if band is None:
        return None
    if not isinstance(band, pd.DataFrame) or lo not in band.columns or hi not in band.columns:
        raise ValueError(f"bands: need a DataFrame from metric_bands with {lo} and {hi}")
    values = _columns(band, ["t", lo, hi], "bands")
    return ax.fill_between(values[:, 0], values[:, 1], values[:, 2], color=style["color"],
                           alpha=_BAND_ALPHA, linewidth=0)


def _curves(data, run: int, field: str) -> tuple[pd.DataFrame, str]:
    if isinstance(data, SimulationResult):
        return metric_curves(data, run), data.design_name
    if isinstance(data, pd.DataFrame):
        if "t" not in data.columns:
            raise ValueError(f"{field}: a DataFrame must have the columns of metric_curves "
                             "(no 't' column found)")
        return data, "design"
    raise ValueError(f"{field}: must be a SimulationResult or a DataFrame from metric_curves, "
                     f"got {type(data).__name__}")


def _mise_axes(frames, labels, styles, suffix, title, yscale, bands=None):
    if yscale not in ("linear", "log"):
        raise ValueError(f"yscale: must be 'linear' or 'log', got {yscale!r}")
    bands = [None] * len(frames) if bands is None else list(bands)
    if len(bands) != len(frames):
        raise ValueError(f"bands: need {len(frames)} entries (one per design, None to skip)")
    fig, axes = _grid(2, 1, (7.5, 6.5))
    handles, legend = [], list(labels)
    for j, (metric, panel) in enumerate(((f"MISE_{suffix}", "(a) MISE"),
                                         (f"MITSE_{suffix}", "(b) MITSE"))):
        ax = axes[j, 0]
        for (frame, field), style, band, label in zip(frames, styles, bands, labels):
            t = _time(frame, field)
            h, = ax.plot(t, _columns(frame, [metric], field)[:, 0], **style)
            shade = _draw_band(ax, band, metric, style)
            if j == 0:
                handles.append(h)
                if shade is not None:
                    handles.append(shade)
                    runs = band.attrs.get("runs", "the")
                    legend.insert(legend.index(label) + 1,
                                  f"5-95 % band of {runs} Monte Carlo runs")
        ax.set_ylabel(f"{panel}$_{{{suffix}}}$")
        ax.set_yscale(yscale)
        ax.grid(True, alpha=0.3, which="both")
    axes[-1, 0].set_xlabel("time (s)")
    return _finish(fig, title, handles, legend)


def _mise_pair(security, conventional, run, labels, suffix, title, yscale, bands=None):
    cs, ls = _curves(security, run, "security")
    cc, lc = _curves(conventional, run, "conventional")
    _check_same_realization(security, conventional, run)
    _check_same_grid(_time(cs, "security"), _time(cc, "conventional"))
    labels = _labels(labels, (ls, lc))
    return _mise_axes([(cs, "security"), (cc, "conventional")], labels,
                      [_STYLE["security"], _STYLE["conventional"]], suffix, title, yscale, bands)


def tracking_mise_figure(security, conventional, run: int = 0, labels=None,
                         yscale: str = "linear", bands=None) -> Figure:
    """Fig. 11: running MISE_T (a) and MITSE_T (b) of the tracking error X - X_r, both designs.

    Parameters
    ----------
    security, conventional : SimulationResult or pandas.DataFrame
        Results on the same realization, or DataFrames from :func:`metric_curves`.
    run : int
    labels : (str, str), optional
    yscale : {'linear', 'log'}
    bands : (DataFrame or None, DataFrame or None), optional
        :func:`metric_bands` of a Monte Carlo of each design, drawn as a shaded 5-95 % band
        (beyond the paper, which shows one run).

    Returns
    -------
    matplotlib.figure.Figure
        Two axes: (a) MISE, (b) MITSE.
    """
    return _mise_pair(security, conventional, run, labels, "T",
                      "Fig. 11: tracking performance, e = X - X_r", yscale, bands)


def estimation_mise_figure(security, conventional, run: int = 0, labels=None,
                           yscale: str = "linear", bands=None) -> Figure:
    """Fig. 12: running MISE_O (a) and MITSE_O (b) of the state-estimation error, both designs.

    The error is X - X-hat over the 12 plant states only, so both designs compare alike.
    Parameters as :func:`tracking_mise_figure` (``bands``: the 5-95 % Monte Carlo bands).

    Returns
    -------
    matplotlib.figure.Figure
        Two axes: (a) MISE, (b) MITSE.
    """
    return _mise_pair(security, conventional, run, labels, "O",
                      "Fig. 12: state-estimation performance, e = X - X-hat", yscale, bands)


def attack_mise_figure(result, run: int = 0, label: str | None = None,
                       yscale: str = "linear", band=None) -> Figure:
    """Fig. 13: running MISE_a (a) and MITSE_a (b) of the attack-estimation error F_att - F-hat_att.

    Parameters
    ----------
    result : SimulationResult or pandas.DataFrame
        The security design (with attack states), or a DataFrame from :func:`metric_curves`.
    run : int
    label : str, optional
    yscale : {'linear', 'log'}
    band : pandas.DataFrame, optional
        :func:`metric_bands` of a Monte Carlo of the design: its 5-95 % band is shaded.

    Returns
    -------
    matplotlib.figure.Figure
        Two axes: (a) MISE, (b) MITSE.

    Raises
    ------
    ValueError
        If the design has no attack states (its attack columns are NaN) or the run diverged.
    """
    if isinstance(result, SimulationResult) and not result.attack_states:
        raise ValueError(f"result: design '{result.design_name}' has no attack states, so it "
                         "estimates no attacks (Fig. 13 is for the security design)")
    frame, default = _curves(result, run, "result")
    label = _single_label(label, default)
    return _mise_axes([(frame, "result")], [label], [_STYLE["security"]], "a",
                      "Fig. 13: attack-estimation performance, e = F_att - F-hat_att", yscale,
                      [band])


# ------------------------------------------------------------------------------ all

def paper_figures(security, conventional, run: int = 0, labels=None) -> dict:
    """All of Figs. 3-13 from the two designs' results on the same realization.

    Parameters
    ----------
    security : SimulationResult
        Security design (attack states), with trajectories and realization.
    conventional : SimulationResult
        Conventional design [43] on the same realization.
    run : int
    labels : (str, str), optional
        Legend labels (security, conventional); default the design names.

    Returns
    -------
    dict
        :data:`FIGURE_FILE_NAMES` stem -> Figure, in figure order.
    """
    for field, res in (("security", security), ("conventional", conventional)):
        if not isinstance(res, SimulationResult):
            raise ValueError(f"{field}: must be a SimulationResult, got {type(res).__name__}")
    labels = _labels(labels, (security.design_name, conventional.design_name))
    both = dict(run=run, labels=labels)
    figs = {
        3: attack_estimates_figure(security, run, labels[0]),
        4: path_3d_figure(security, conventional, **both),
        5: position_velocity_figure(security, conventional, **both),
        6: attitude_rate_figure(security, conventional, **both),
        7: position_velocity_estimation_figure(security, conventional, **both),
        8: attitude_rate_estimation_figure(security, conventional, **both),
        9: control_input_figure(security, run, labels[0]),
        10: network_figure(security, run),
        11: tracking_mise_figure(security, conventional, **both),
        12: estimation_mise_figure(security, conventional, **both),
        13: attack_mise_figure(security, run, labels[0]),
    }
    return {FIGURE_FILE_NAMES[n]: fig for n, fig in figs.items()}


# ------------------------------------------------------------------------------ sweeps

def sweep_maps_figure(maps: dict) -> Figure:
    """Heat maps of a noise x delay sweep: divergence rate and median final MISE_T per design.

    Parameters
    ----------
    maps : dict
        ``{design: {"divergence_rate": DataFrame, "median_MISE_T": DataFrame}}`` as returned
        by :func:`qsec.sweeps.noise_delay_maps` (rows: noise std, columns: delay probability).

    Returns
    -------
    Figure
        One row per design; left the fraction of diverged runs (0..1), right log10 of the
        median final MISE_T over the runs that did not diverge (blank where all diverged).
    """
    if not maps:
        raise ValueError("maps: need at least one design")
    fig = Figure(figsize=(10, 3.6 * len(maps)), layout="constrained")
    axes = fig.subplots(len(maps), 2, squeeze=False)
    with np.errstate(divide="ignore", invalid="ignore"):     # one MISE scale for all designs
        logs = np.concatenate([np.log10(p["median_MISE_T"].to_numpy(float)).ravel()
                               for p in maps.values()])
    logs = logs[np.isfinite(logs)]
    mise_range = (logs.min(), logs.max()) if logs.size else (0.0, 1.0)
    for row, (name, panels) in enumerate(maps.items()):
        for col, (key, title, cmap) in enumerate((
                ("divergence_rate", "diverged runs (fraction)", "Reds"),
                ("median_MISE_T", "log10 median final MISE_T", "viridis"))):
            frame = panels[key]
            data = frame.to_numpy(dtype=float)
            if key == "median_MISE_T":
                with np.errstate(divide="ignore", invalid="ignore"):
                    data = np.log10(data)
            ax = axes[row, col]
            lo, hi = (0.0, 1.0) if key == "divergence_rate" else mise_range
            image = ax.imshow(data, origin="lower", aspect="auto", cmap=cmap, vmin=lo, vmax=hi)
            fig.colorbar(image, ax=ax)
            ax.set_xticks(range(frame.shape[1]), [f"{v:g}" for v in frame.columns])
            ax.set_yticks(range(frame.shape[0]), [f"{v:g}" for v in frame.index])
            ax.set_xlabel(str(frame.columns.name).replace("network__", ""))
            ax.set_ylabel(str(frame.index.name).replace("noise__", ""))
            ax.set_title(f"{name}: {title}")
            for i in range(data.shape[0]):
                for j in range(data.shape[1]):
                    if np.isfinite(data[i, j]):
                        level = (data[i, j] - lo) / (hi - lo) if hi > lo else 0.0
                        dark = level > 0.6 if key == "divergence_rate" else level < 0.6
                        ax.text(j, i, f"{frame.iat[i, j]:.2g}", ha="center", va="center",
                                fontsize=7, color="white" if dark else "black")
    return fig


__all__ += ["sweep_maps_figure"]
