"""Figures 3-13 of Section V: one function per figure, data in, matplotlib figure out.

Every function takes a :class:`qsec.simulation.SimulationResult` (with trajectories) or its
:meth:`~SimulationResult.to_pandas` DataFrame (:func:`metric_curves` for Figs. 11-13) and
returns a :class:`matplotlib.figure.Figure`, built without pyplot (headless). Comparison
figures (4-8, 11, 12) take the security design first and the conventional design (the paper's
reference [43]) second, on the *same* realization (checked for results). Legend labels should
say whose gains flew: none of these curves comes from the paper's own gains, never printed.
A diverged run or non-finite data is refused with ``ValueError``.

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

:func:`metric_curves`, :func:`metric_bands`, Figs. 11-13 and :func:`sweep_maps_figure` live in
:mod:`qsec.report.metric_figures` and are re-exported here. Every paper figure has the one size
:data:`PAPER_FIGSIZE` (inches) and every text the one font size :data:`PAPER_FONTSIZE` (points).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from qsec.model.quadrotor import INPUT_NAMES, STATE_NAMES
from qsec.report._plotting import (PAPER_FIGSIZE, PAPER_FONTSIZE, _STYLE, _check_same_grid,
                                   _check_same_realization, _columns, _finish, _frame, _grid,
                                   _labels, _paper_figure, _refuse_diverged, _run_index,
                                   _single_label, _time)
from qsec.report.metric_figures import (BAND_PERCENTILES, METRIC_COLUMNS, attack_mise_figure,
                                        estimation_mise_figure, metric_bands, metric_curves,
                                        sweep_maps_figure, tracking_mise_figure)
from qsec.simulation import SimulationResult

__all__ = [
    "attack_estimates_figure", "path_3d_figure", "position_velocity_figure",
    "attitude_rate_figure", "position_velocity_estimation_figure",
    "attitude_rate_estimation_figure", "control_input_figure", "network_figure",
    "tracking_mise_figure", "estimation_mise_figure", "attack_mise_figure",
    "metric_curves", "metric_bands", "paper_figures", "FIGURE_FILE_NAMES", "METRIC_COLUMNS",
    "BAND_PERCENTILES", "sweep_maps_figure", "PAPER_FIGSIZE", "PAPER_FONTSIZE",
]

FIGURE_FILE_NAMES = {
    3: "fig03_attacks", 4: "fig04_path_3d", 5: "fig05_position_velocity",
    6: "fig06_attitude_rates", 7: "fig07_estimation_error_position_velocity",
    8: "fig08_estimation_error_attitude_rates", 9: "fig09_control_inputs",
    10: "fig10_network_delays", 11: "fig11_tracking_mise_mitse",
    12: "fig12_estimation_mise_mitse", 13: "fig13_attack_mise_mitse",
}
"""Paper figure number -> file stem used by :func:`qsec.report.reproduce.reproduce`."""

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


def _trajectory_frame(data, run: int, field: str) -> tuple[pd.DataFrame, str]:
    """DataFrame of one run (as :meth:`SimulationResult.to_pandas`) and a default label."""
    def one_run(result):
        i = _run_index(result, run, field)
        _refuse_diverged(result, i, field)
        if result.x is None:
            raise ValueError(f"{field}: the result of '{result.design_name}' kept no "
                             "trajectories; simulate with trajectories=True")
        return result.to_pandas(i)
    return _frame(data, field, one_run, "SimulationResult.to_pandas")


def _pair(security, conventional, run: int, labels):
    """Run ``run`` of both designs as frames (same realization and grid) and their labels."""
    fs, ls = _trajectory_frame(security, run, "security")
    fc, lc = _trajectory_frame(conventional, run, "conventional")
    _check_same_realization(security, conventional, run)
    _check_same_grid(_time(fs, "security"), _time(fc, "security"))
    labels = _labels(labels, (ls, lc))
    return fs, fc, labels


# --------------------------------------------------------------------------- Fig. 3

def attack_estimates_figure(result, run: int = 0, label: str | None = None) -> Figure:
    """Fig. 3: attack signals f_s, f_a,1 .. f_a,4 and their observer estimates.

    Parameters
    ----------
    result : SimulationResult or pandas.DataFrame
        Security design (observer with attack states, eq. (32)).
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
    fig, axes = _grid(5, 1)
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
    fs, fc, labels = _pair(security, conventional, run, labels)
    ref = _columns(fs, ["x_ref", "y_ref", "z_ref"], "security")
    ps = _columns(fs, ["x", "y", "z"], "security")
    pc = _columns(fc, ["x", "y", "z"], "conventional")
    fig = _paper_figure()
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
    fs, fc, labels = _pair(security, conventional, run, labels)
    t = _time(fs, "security")
    fig, axes = _grid(3, 2)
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

    Without actuator limits the commanded thrust can go below zero: those samples are marked.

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

    Examples
    --------
    >>> import numpy as np, pandas as pd
    >>> t = np.arange(5) * 0.01
    >>> frame = pd.DataFrame({"t": t, "F": [9.0, -2.0, -1.0, 5.0, 5.0], "tau_phi": 0.0,
    ...                       "tau_theta": 0.0, "tau_psi": 0.0})
    >>> fig = control_input_figure(frame, label="demo")
    >>> [text.get_text() for text in fig.legends[0].get_texts()]
    ['F < 0 (no rotor gives it; no limit modelled): 2 samples']
    """
    frame, default = _trajectory_frame(result, run, "result")
    label = _single_label(label, default)
    t = _time(frame, "result", signal=True)
    u = _columns(frame, INPUT_NAMES, "result", signal=True)
    fig, axes = _grid(4, 1)
    for i, name in enumerate(INPUT_NAMES):
        ax = axes[i, 0]
        ax.plot(t, u[:, i], **_STYLE["security"])
        ax.set_ylabel(_TEX_INPUT[name])
        ax.grid(True, alpha=0.3)
    negative = u[:, 0] < 0
    handles, legend = [], []
    if negative.any():
        axes[0, 0].axhline(0.0, color="0.3", linewidth=0.6)
        handles = [axes[0, 0].scatter(t[negative], u[negative, 0], s=4, color="tab:red",
                                      zorder=5)]
        legend = [f"F < 0 (no rotor gives it; no limit modelled): {int(negative.sum())} samples"]
    axes[-1, 0].set_xlabel("time (s)")
    return _finish(fig, f"Fig. 9: control inputs U(kh) ({label})", handles, legend)


# -------------------------------------------------------------------------- Fig. 10

def network_figure(result, run: int = 0) -> Figure:
    """Fig. 10: Bernoulli sequences delta(kh), beta(kh) and the delays tau_1(k), tau_2(k).

    The delays are drawn as applied, eqs. (4)-(5): tau(k) where the Bernoulli variable is 1,
    else 0; a sample counts as delayed only when that delay is positive.

    Parameters
    ----------
    result : SimulationResult or pandas.DataFrame
        Any design's result that kept its realization (columns delta, tau1, beta, tau2).
    run : int

    Returns
    -------
    matplotlib.figure.Figure
        Four axes: delta, tau_1, beta, tau_2 (titles count the delayed samples).

    Examples
    --------
    >>> import numpy as np, pandas as pd
    >>> frame = pd.DataFrame({"t": np.arange(6) * 0.01, "delta": [1, 1, 0, 1, 0, 0],
    ...                       "tau1": [2, 0, 3, 1, 0, 0], "beta": 0, "tau2": 0})
    >>> network_figure(frame).axes[1].get_title()
    'downlink (5): 2 of 5 samples delayed (tau_1 > 0); delta = 1 at 3'
    """
    frame, _ = _trajectory_frame(result, run, "result")
    t = _time(frame, "result", signal=True)
    delta, tau1, beta, tau2 = _columns(frame, ["delta", "tau1", "beta", "tau2"], "result",
                                       signal=True).T
    panels = [(delta, r"$\delta(kh)$", None), (delta * tau1, r"$\tau_1(k)$ (samples)",
                                                 ("downlink (5)", "tau_1", "delta", delta)),
              (beta, r"$\beta(kh)$", None), (beta * tau2, r"$\tau_2(k)$ (samples)",
                                               ("uplink (4)", "tau_2", "beta", beta))]
    fig, axes = _grid(4, 1)
    for ax, (values, ylabel, count) in zip(axes[:, 0], panels):
        on = values > 0
        ax.vlines(t[on], 0.0, values[on], color="tab:blue", linewidth=0.6)
        ax.plot(t, values, ".", markersize=1.0, color="tab:blue")
        ax.set_ylabel(ylabel)
        ax.set_ylim(-0.1, max(1.0, float(values.max())) + 0.3)
        ax.grid(True, alpha=0.3)
        if count:
            name, tau, flag, flags = count
            ax.set_title(f"{name}: {int(on.sum())} of {on.size} samples delayed ({tau} > 0); "
                         f"{flag} = 1 at {int((flags > 0.5).sum())}")
    axes[-1, 0].set_xlabel("time (s)")
    return _finish(fig, "Fig. 10: network-induced delays", [], [])


# ------------------------------------------------------------------------------ all

def paper_figures(security, conventional, run: int = 0, labels=None, bands=None) -> dict:
    """All of Figs. 3-13 from the two designs' results on the same realization.

    Parameters
    ----------
    security : SimulationResult
        Security design (attack states), with trajectories and realization.
    conventional : SimulationResult
        Conventional design [43] on the same realization.
    run : int
    labels : (str, str), optional
        Legend labels (one line of at most 60 characters each); default the design names.
    bands : dict, optional
        Role -> :func:`metric_bands` of a Monte Carlo whose run ``run`` is this realization
        (Figs. 11-13 shade its 5-95 % band).

    Returns
    -------
    dict
        :data:`FIGURE_FILE_NAMES` stem -> Figure, in figure order.

    Examples
    --------
    Anything but two results is refused before a figure is drawn:

    >>> try:
    ...     paper_figures(None, None)
    ... except ValueError as err:
    ...     print(err)
    security: must be a SimulationResult, got NoneType
    """
    for field, res in (("security", security), ("conventional", conventional)):
        if not isinstance(res, SimulationResult):
            raise ValueError(f"{field}: must be a SimulationResult, got {type(res).__name__}")
    if bands is not None and (not isinstance(bands, dict)
                              or not set(bands) <= {"security", "conventional"}):
        raise ValueError("bands: must be a dict role ('security', 'conventional') -> "
                         "metric_bands frame")
    bands = {} if bands is None else bands
    pair_bands = (bands.get("security"), bands.get("conventional"))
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
        11: tracking_mise_figure(security, conventional, bands=pair_bands, **both),
        12: estimation_mise_figure(security, conventional, bands=pair_bands, **both),
        13: attack_mise_figure(security, run, labels[0], band=bands.get("security")),
    }
    return {FIGURE_FILE_NAMES[n]: fig for n, fig in figs.items()}
