"""Parameter sweeps on the simulated loop (beyond the paper's single scenario)."""

from __future__ import annotations

import numpy as np

from .gains import ObserverBasedDesign
from .params import Setup
from .simulate import simulate

__all__ = ["noise_sweep"]


def noise_sweep(setup: Setup, designs, levels=(0.001, 0.01, 0.03, 0.1, 0.3, 1.0), runs: int = 20,
                seed: int = 0, steps: int | None = None):
    """Monte Carlo over the measurement-noise std (the paper prints 1.0; our preset is 0.01).

    The gains stay fixed (as designed for the preset); only n(kh) changes.

    Parameters
    ----------
    setup : Setup
    designs : ObserverBasedDesign or sequence of them
    levels : sequence of float
        Values of ``noise.measurement_noise_std``.
    runs, seed, steps
        Monte Carlo runs per level; the same seed at every level.

    Returns
    -------
    pandas.DataFrame
        One row per (design, level): diverged runs, median and 90th percentile of the final
        MISE_T and MISE_O over the runs that did not diverge.
    """
    import pandas as pd
    if isinstance(designs, ObserverBasedDesign):
        designs = [designs]
    rows = []
    for design in designs:
        for level in levels:
            s = setup.with_changes(noise__measurement_noise_std=float(level))
            res = simulate(s, design, runs=runs, seed=seed, steps=steps, trajectories=False)
            table = res.summary()
            ok = table[~table.diverged]
            rows.append({"design": design.name, "noise_std": float(level), "runs": runs,
                         "diverged": int(table.diverged.sum()),
                         "MISE_T_median": float(np.median(ok.MISE_T)) if len(ok) else np.nan,
                         "MISE_T_p90": float(np.percentile(ok.MISE_T, 90)) if len(ok) else np.nan,
                         "MISE_O_median": float(np.median(ok.MISE_O)) if len(ok) else np.nan})
    return pd.DataFrame(rows)
