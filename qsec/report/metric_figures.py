"""Figures 11-13 of Section V (running MISE/MITSE, with Monte Carlo bands) and the sweep maps.

:func:`metric_curves` (one run) and :func:`metric_bands` (percentiles over the converged runs)
are the data; :func:`tracking_mise_figure` (Fig. 11), :func:`estimation_mise_figure` (Fig. 12)
and :func:`attack_mise_figure` (Fig. 13) draw them, the bands shaded beside the paper's single
run. :func:`sweep_maps_figure` draws :func:`qsec.report.sweeps.noise_delay_maps`. Every name is
re-exported by :mod:`qsec.report.figures`.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from qsec.report._plotting import (_STYLE, _check_same_grid, _check_same_realization, _columns,
                                   _finish, _frame, _grid, _labels, _refuse_diverged, _run_index,
                                   _set_font, _single_label, _time)
from qsec.simulation import SimulationResult

__all__ = ["tracking_mise_figure", "estimation_mise_figure", "attack_mise_figure",
           "metric_curves", "metric_bands", "sweep_maps_figure", "METRIC_COLUMNS",
           "BAND_PERCENTILES"]

METRIC_COLUMNS = ("MISE_T", "MITSE_T", "MISE_O", "MITSE_O", "MISE_a", "MITSE_a")
"""Columns of :func:`metric_curves` (T: tracking, O: state estimation, a: attack)."""

_KIND_SUFFIX = {"tracking": "T", "estimation": "O", "attack": "a"}

BAND_PERCENTILES = (5, 50, 95)
"""Percentiles of :func:`metric_bands`: the 5-95 % band of a Monte Carlo and its median."""

_BAND_ALPHA = 0.2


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

    Parameters
    ----------
    result : SimulationResult
        A Monte Carlo (trajectories are not needed).
    percentiles : sequence of float
        Percentiles to compute, in [0, 100].

    Returns
    -------
    pandas.DataFrame
        Column ``t`` and ``<metric>_p<p>`` (e.g. ``MISE_T_p05``) per metric of
        :data:`METRIC_COLUMNS` and percentile (attack columns NaN without attack states);
        the number of converged runs in ``frame.attrs["runs"]``.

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
    return _frame(data, field, lambda result: metric_curves(result, run), "metric_curves")


def _mise_axes(frames, labels, styles, suffix, title, yscale, bands=None):
    if yscale not in ("linear", "log"):
        raise ValueError(f"yscale: must be 'linear' or 'log', got {yscale!r}")
    bands = [None] * len(frames) if bands is None else list(bands)
    if len(bands) != len(frames):
        raise ValueError(f"bands: need {len(frames)} entries (one per design, None to skip)")
    fig, axes = _grid(2, 1)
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
                    runs = band.attrs.get("runs", band["runs"].iloc[0] if "runs" in band
                                          else "the")
                    legend.insert(legend.index(label) + 1,
                                  f"5-95 % band of {runs} Monte Carlo runs")
        ax.set_ylabel(f"{panel}$_{{{suffix}}}$" + (" (log)" if yscale == "log" else ""))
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
                         yscale: str = "log", bands=None) -> Figure:
    """Fig. 11: running MISE_T (a) and MITSE_T (b) of the tracking error X - X_r, both designs.

    Parameters
    ----------
    security, conventional : SimulationResult or pandas.DataFrame
        Results on the same realization, or DataFrames from :func:`metric_curves`.
    run : int
    labels : (str, str), optional
    yscale : {'log', 'linear'}
        'linear' is the paper's axis, on which a curve 1/1,000 of the other is flat at zero.
    bands : (DataFrame or None, DataFrame or None), optional
        :func:`metric_bands` of each design, shaded as a 5-95 % band under the run's curve.

    Returns
    -------
    matplotlib.figure.Figure
        Two axes: (a) MISE, (b) MITSE.

    Examples
    --------
    >>> import numpy as np, pandas as pd
    >>> t = np.arange(4) * 0.01
    >>> ours = pd.DataFrame({"t": t, "MISE_T": [1e-3, 2e-3, 3e-3, 4e-3], "MITSE_T": 1e-3})
    >>> theirs = ours.assign(MISE_T=ours.MISE_T * 1000)
    >>> fig = tracking_mise_figure(ours, theirs, labels=("ours", "conventional"))
    >>> fig.axes[0].get_yscale()
    'log'
    """
    return _mise_pair(security, conventional, run, labels, "T",
                      "Fig. 11: tracking performance, e = X - X_r", yscale, bands)


def estimation_mise_figure(security, conventional, run: int = 0, labels=None,
                           yscale: str = "log", bands=None) -> Figure:
    """Fig. 12: running MISE_O (a) and MITSE_O (b) of the state-estimation error, both designs.

    The error is X - X-hat over the 12 plant states only, so both designs compare alike;
    parameters as :func:`tracking_mise_figure`.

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
        One row per design: the fraction of diverged runs, and log10 of the median final
        MISE_T over the runs not diverged (blank where all diverged).
    """
    if not maps:
        raise ValueError("maps: need at least one design")
    fig = Figure(figsize=(12, 3.6 * len(maps)), layout="constrained")   # room for 9 pt cells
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
                                color="white" if dark else "black")
    return _set_font(fig)   # its own size, the paper figures' font size
