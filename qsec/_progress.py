"""A tiny progress line for long work: count, rate and an estimate of the time left.

It writes to stderr only when a person watches (a terminal, ``CI`` unset, no notebook kernel);
everywhere else (tests, CI, notebooks, pipes, logs) :class:`Progress` does nothing, so stored
outputs and notebook cells never change because of it. Used by the engine's chunk loop, the
common-P search and the sweeps: ``Progress(total, label)``, ``update(n)``, ``close()``.
"""

from __future__ import annotations

import os
import sys
import time

__all__ = ["Progress", "progress_wanted"]


def progress_wanted(stream=None) -> bool:
    """Whether a progress line on ``stream`` (default ``sys.stderr``) would be seen by a person.

    Parameters
    ----------
    stream : file-like, optional
        Default ``sys.stderr``.

    Returns
    -------
    bool
        True when ``stream`` is a terminal, ``CI`` is unset and no IPython kernel runs.

    Examples
    --------
    >>> import io
    >>> progress_wanted(io.StringIO())
    False
    """
    stream = sys.stderr if stream is None else stream
    isatty = getattr(stream, "isatty", None)
    if isatty is None or not isatty() or os.environ.get("CI"):
        return False
    # a notebook kernel (its streams are no terminal either, unless a user forces them)
    ipython = sys.modules.get("IPython")
    shell = getattr(ipython, "get_ipython", lambda: None)() if ipython is not None else None
    return not hasattr(shell, "kernel")


class Progress:
    """A progress line ``label: done/total (pct) rate/s, about T left`` on stderr.

    A no-op unless :func:`progress_wanted`; redrawn at most every ``interval`` seconds, ended
    with a newline by :meth:`close`.

    Parameters
    ----------
    total : int or None
        The count at which the work is done (None: unknown, no estimate).
    label : str
        What is counted, e.g. ``'simulate runs'``.
    unit : str
        Name of one counted item for the rate.
    stream : file-like, optional
        Default ``sys.stderr``.
    interval : float
        Seconds between redraws.
    enabled : bool or None
        Force on or off; None asks :func:`progress_wanted`.
    clock : callable() -> float
        Seconds (default ``time.monotonic``).
    delay : float
        Seconds of work before the first line: shorter work stays silent.

    Examples
    --------
    >>> import io
    >>> out = io.StringIO()
    >>> p = Progress(10, "runs", stream=out)     # not a terminal: silent
    >>> for n in (4, 6):
    ...     p.update(n)
    >>> p.close()
    >>> out.getvalue(), p.done
    ('', 10)
    >>> p = Progress(10, "runs", stream=out, enabled=True, interval=0.0, clock=lambda: 2.0)
    >>> p.start = 0.0
    >>> p.update(5)
    >>> out.getvalue()
    '\\rruns: 5/10 (50 %), 2.5 it/s, about 2 s left'
    """

    def __init__(self, total: int | None, label: str, unit: str = "it", stream=None,
                 interval: float = 0.5, enabled: bool | None = None, clock=time.monotonic,
                 delay: float = 0.0):
        if total is not None and (isinstance(total, bool) or not isinstance(total, int)
                                  or total < 0):
            raise ValueError(f"total: must be an integer >= 0 or None, got {total!r}")
        if not interval >= 0:
            raise ValueError(f"interval: must be >= 0 seconds, got {interval!r}")
        if not delay >= 0:
            raise ValueError(f"delay: must be >= 0 seconds, got {delay!r}")
        self.total, self.label, self.unit = total, str(label), str(unit)
        self.stream = sys.stderr if stream is None else stream
        self.enabled = progress_wanted(self.stream) if enabled is None else bool(enabled)
        self.interval, self.delay, self.clock = float(interval), float(delay), clock
        self.start = clock()
        self.done = 0
        self._drawn = -float("inf")
        self._shown = False
        self._width = 0

    def update(self, n: int = 1) -> None:
        """Count ``n`` more items done; redraw the line if ``interval`` has passed."""
        self.done += int(n)
        if not self.enabled:
            return
        now = self.clock()
        if now - self.start >= self.delay and (
                now - self._drawn >= self.interval
                or (self.total is not None and self.done >= self.total)):
            self._drawn = now
            self._draw(now)

    def line(self, now: float | None = None) -> str:
        """The progress text at time ``now`` (default: the clock's now)."""
        elapsed = (self.clock() if now is None else now) - self.start
        rate = self.done / elapsed if elapsed > 0 else float("nan")
        text = f"{self.label}: {self.done}"
        if self.total is not None:
            pct = 100.0 * self.done / self.total if self.total else 100.0
            text += f"/{self.total} ({pct:.0f} %)"
        if rate == rate:                       # not nan
            text += f", {rate:.3g} {self.unit}/s"
            if self.total is not None and rate > 0:
                text += f", about {_duration((self.total - self.done) / rate)} left"
        return text

    def _draw(self, now):
        # \r redraws in place; spaces wipe what a longer previous line left
        text = self.line(now)
        self.stream.write("\r" + text.ljust(self._width))
        self._width = len(text)
        self.stream.flush()
        self._shown = True

    def close(self) -> None:
        """End the line (a final redraw and a newline), if anything was shown."""
        if self.enabled and self._shown:
            self._draw(self.clock())
            self.stream.write("\n")
            self.stream.flush()
            self._shown = False

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _duration(seconds: float) -> str:
    """``75`` -> ``'1 min 15 s'``: a short human duration."""
    seconds = max(0.0, float(seconds))
    if seconds < 60:
        return f"{seconds:.0f} s"
    minutes, sec = divmod(int(round(seconds)), 60)
    if minutes < 60:
        return f"{minutes} min {sec:02d} s"
    hours, minutes = divmod(minutes, 60)
    return f"{hours} h {minutes:02d} min"
