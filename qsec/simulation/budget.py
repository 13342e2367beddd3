"""Memory a simulation needs, checked before any work (runs x steps x bytes).

Every run keeps six float64 series per step (held twice while the chunks are merged); each
chunk in flight holds its drawn realization; kept trajectories add X, X-hat, U, U_p, Y, Y_p
(8 (12 + n + 20) bytes a step and run). Without series only the chunks in flight (one per
thread) hold series and every run keeps :data:`SUM_BYTES_PER_RUN`.
:func:`check_simulation_size` refuses a simulation whose estimate exceeds the memory
available, before the first run is drawn. This module allocates nothing.
"""

from __future__ import annotations

import os

__all__ = ["SERIES_BYTES_PER_STEP", "DRAW_BYTES_PER_STEP", "CHUNK_SERIES_BYTES_PER_STEP",
           "SUM_BYTES_PER_RUN", "simulation_bytes", "available_memory", "check_simulation_size"]

SERIES_BYTES_PER_STEP = 6 * 8 * 2
"""Six float64 series per run and step (five errors and the reference energy), held twice
while the chunks are merged."""
DRAW_BYTES_PER_STEP = 10 * 8 + 2 * 1 + 2 * 8
"""The realization of one run and step (legacy draws: 10 normals, 2 flags, 2 delays)."""
CHUNK_SERIES_BYTES_PER_STEP = 6 * 8
"""Six float64 series per run and step of a chunk in flight when no series are kept."""
SUM_BYTES_PER_RUN = 2 * (9 * 8 + 8 + 1)
"""Nine per-run sums, the divergence step and flag, held twice while the chunks are merged."""


def _count(value, name: str, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, int) and not (
            hasattr(value, "__index__") and not isinstance(value, float)):
        raise ValueError(f"{name}: must be an integer >= {minimum}, got {value!r}")
    value = int(value)
    if value < minimum:
        raise ValueError(f"{name}: must be an integer >= {minimum}, got {value}")
    return value


def simulation_bytes(runs: int, steps: int, n_states: int = 32, trajectories: bool = False,
                     chunk: int = 100, series: bool = True, threads: int = 1) -> int:
    """Estimated peak bytes of ``simulate(runs=runs, steps=steps)`` (see the module text).

    Parameters
    ----------
    runs, steps : int
        Monte Carlo runs and steps per run (>= 1).
    n_states : int
        States of the observer (32 for the paper's augmented model at d = 3).
    trajectories : bool
        Whether every run's trajectories are kept.
    chunk : int
        Runs drawn at the same time.
    series : bool
        Whether the per-step series are kept (``simulate(..., series=...)``).
    threads : int
        Threads of ``simulate``; without series one chunk is in flight per thread.

    Returns
    -------
    int

    Raises
    ------
    ValueError
        For ``series=False`` with ``trajectories=True`` (the engine refuses it), or a count
        that is not an integer >= 1.

    Examples
    --------
    >>> simulation_bytes(100, 6000)          # the paper's Monte Carlo: about 0.1 GB
    116409600
    >>> simulation_bytes(100_000, 6000, series=False, threads=2)   # about 0.2 GB
    191409600
    """
    runs, steps = _count(runs, "runs"), _count(steps, "steps")
    n_states, chunk = _count(n_states, "n_states"), _count(chunk, "chunk")
    threads = _count(threads, "threads")
    if not series:
        if trajectories:
            raise ValueError("series: series=False keeps no trajectories (trajectories=True "
                             "needs series=True)")
        if threads > 1:
            chunk = min(chunk, -(-runs // threads))
        in_flight = min(runs, chunk * threads)
        return (runs * SUM_BYTES_PER_RUN
                + in_flight * (CHUNK_SERIES_BYTES_PER_STEP * (steps + 1)
                               + DRAW_BYTES_PER_STEP * steps))
    per_run = SERIES_BYTES_PER_STEP * (steps + 1)
    if trajectories:
        per_run += 8 * (12 + n_states) * (steps + 1) + 8 * 20 * steps
    drawn = DRAW_BYTES_PER_STEP * steps * (runs if trajectories else min(runs, chunk))
    return runs * per_run + drawn


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation (Linux ``MemAvailable``), or None.

    Examples
    --------
    >>> m = available_memory()
    >>> m is None or m > 0
    True
    """
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def check_simulation_size(runs: int, steps: int, n_states: int = 32, trajectories: bool = False,
                          chunk: int = 100, available: int | None = None,
                          what: str = "runs x steps", series: bool = True,
                          threads: int = 1) -> int:
    """Refuse a simulation that would not fit in memory; return its estimated bytes.

    Parameters
    ----------
    runs, steps, n_states, trajectories, chunk, series, threads
        As in :func:`simulation_bytes`.
    available : int, optional
        Bytes available; default :func:`available_memory` (no check when unknown).
    what : str
        How the caller names runs and steps in the message (e.g. ``'--runs x --steps'``).

    Returns
    -------
    int
        The estimate of :func:`simulation_bytes`.

    Raises
    ------
    ValueError
        Naming runs, steps, the estimate and the memory available.

    Examples
    --------
    >>> check_simulation_size(10, 100_000_000, available=8 * 2**30)
    Traceback (most recent call last):
    ...
    ValueError: runs x steps = 10 x 100000000: needs about 180.7 GiB of memory, 8.0 GiB available
    >>> check_simulation_size(10**6, 6000, series=False, available=8 * 2**30)  # about 0.2 GiB
    249604800
    """
    need = simulation_bytes(runs, steps, n_states, trajectories, chunk, series, threads)
    available = available_memory() if available is None else available
    if available is not None and need > available:
        raise ValueError(f"{what} = {int(runs)} x {int(steps)}: needs about "
                         f"{need / 2**30:.1f} GiB of memory, {available / 2**30:.1f} GiB available")
    return need
