"""Shared helpers of the Section V figures: data checks, labels, styles, the figure frame.

Used by :mod:`qsec.report.figures` (the trajectory figures 3-10) and
:mod:`qsec.report.metric_figures` (the MISE/MITSE figures 11-13 and the sweep maps). Every
check refuses with ``ValueError`` what must not be drawn: a diverged run, non-finite samples,
two results on different time grids or realizations. Figures are built with
``matplotlib.figure.Figure`` directly (no pyplot state).
"""

from __future__ import annotations

import textwrap

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.text import Text

from qsec.simulation import SimulationResult

MAX_LEGEND_CHARS = 60       # one short line; the design detail goes to the captions

PAPER_STYLE = {"figsize": (8.0, 7.5), "fontsize": 9}
"""The one size (inches) and font size (points) of every paper figure (Figs. 3-13); the
notebook-only figures keep their own size but use the same font size."""
PAPER_FIGSIZE = PAPER_STYLE["figsize"]
PAPER_FONTSIZE = PAPER_STYLE["fontsize"]

_STYLE = {  # reference on top, then the security design over the conventional one
    "reference": dict(color="black", linestyle="--", linewidth=1.2, zorder=4),
    "security": dict(color="tab:blue", linewidth=1.0, zorder=3),
    "conventional": dict(color="tab:red", linewidth=1.0, alpha=0.85, zorder=2),
    "true": dict(color="black", linewidth=1.0),
    "estimate": dict(color="tab:blue", linewidth=0.9, alpha=0.9),
}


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


def _frame(data, field: str, to_frame, source: str) -> tuple[pd.DataFrame, str]:
    """(frame, default label) of a result (``to_frame(result)``) or of a DataFrame of ``source``."""
    if isinstance(data, SimulationResult):
        return to_frame(data), data.design_name
    if isinstance(data, pd.DataFrame):
        if "t" not in data.columns:
            raise ValueError(f"{field}: a DataFrame must have the columns of {source} "
                             "(no 't' column found)")
        return data, "design"
    raise ValueError(f"{field}: must be a SimulationResult or a DataFrame from {source}, "
                     f"got {type(data).__name__}")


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


def _one_line(text, field: str) -> str:
    text = str(text)
    if "\n" in text or len(text) > MAX_LEGEND_CHARS:
        raise ValueError(f"{field}: a legend entry is one line of at most {MAX_LEGEND_CHARS} "
                         f"characters (put the design detail in the caption), got {text!r}")
    return text


def _labels(labels, default):
    if labels is None:
        return tuple(_one_line(s, "labels") for s in default)
    if isinstance(labels, str) or len(labels) != len(default):
        raise ValueError(f"labels: must be a sequence of {len(default)} strings "
                         "(security design, conventional design)")
    return tuple(_one_line(s, "labels") for s in labels)


def _single_label(label, default):
    return _one_line(default if label is None else label, "label")


def _set_font(fig: Figure) -> Figure:
    """Set every text of ``fig`` (titles, labels, ticks, offsets, legends) to PAPER_FONTSIZE."""
    for ax in fig.axes:
        ax.tick_params(which="both", labelsize=PAPER_FONTSIZE)
        axis_list = [ax.xaxis, ax.yaxis] + ([ax.zaxis] if hasattr(ax, "zaxis") else [])
        for axis in axis_list:
            axis.label.set_fontsize(PAPER_FONTSIZE)
            axis.get_offset_text().set_fontsize(PAPER_FONTSIZE)
    for text in fig.findobj(Text):
        text.set_fontsize(PAPER_FONTSIZE)
    return fig


def _finish(fig: Figure, title: str, handles, legend_labels):
    fig.suptitle(textwrap.fill(title, width=int(11 * fig.get_figwidth())))
    if handles:
        # at most two entries a row: a design's curve and its band side by side
        fig.legend(handles, [_one_line(s, "labels") for s in legend_labels],
                   loc="outside lower center", ncols=min(2, len(handles)), frameon=False)
    return _set_font(fig)   # one font size for every text of the figure


def _paper_figure() -> Figure:
    """An empty paper figure of the one size :data:`PAPER_FIGSIZE` (constrained layout)."""
    return Figure(figsize=PAPER_FIGSIZE, layout="constrained")


def _grid(nrows, ncols):
    """A paper figure of :data:`PAPER_FIGSIZE` with an ``nrows`` x ``ncols`` grid of axes."""
    fig = _paper_figure()
    return fig, fig.subplots(nrows, ncols, sharex=True, squeeze=False)
