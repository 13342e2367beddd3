"""Threads for the independent pieces of the certificate's loops, with no number changes.

The expensive loops of the certificate (the second-moment operator of :mod:`qsec.ts.lyapunov`,
the vertices of :func:`qsec.ts.proof.verify_certificate`, and any caller's per-vertex work)
are independent BLAS/LAPACK calls on small matrices.
:func:`run_chunks` computes them on a few threads (numpy releases the GIL) and the caller
combines them in the serial order, so every number is bitwise the serial one
(``tests/test_parallel.py``). The thread count is :func:`set_threads`, else ``QSEC_THREADS``,
else 1.
"""

from __future__ import annotations

import contextlib
import os
import threading
from concurrent.futures import ThreadPoolExecutor

__all__ = ["threads", "set_threads", "using_threads", "run_chunks"]

_threads: int | None = None
_pool: ThreadPoolExecutor | None = None
_pool_size = 0
_lock = threading.Lock()
_local = threading.local()


def _checked(n) -> int:
    """``n`` if it is an integer >= 1 (not a bool or a string); else ValueError."""
    try:
        ok = not isinstance(n, (bool, str)) and float(n).is_integer() and int(n) >= 1
    except (TypeError, ValueError, OverflowError):
        ok = False
    if not ok:
        raise ValueError(f"threads: must be an integer >= 1, got {n!r}")
    return int(n)


def threads() -> int:
    """The number of threads of :func:`run_chunks` (:func:`set_threads`, ``QSEC_THREADS``, 1).

    Examples
    --------
    >>> with using_threads(2):
    ...     threads()
    2
    """
    if _threads is not None:
        return _threads
    env = os.environ.get("QSEC_THREADS", "").strip()
    if not env:
        return 1
    try:
        return _checked(int(env))
    except ValueError:
        raise ValueError(f"QSEC_THREADS: must be an integer >= 1, got {env!r}") from None


def set_threads(n: int | None) -> None:
    """Set the thread count of :func:`run_chunks`; None returns to ``QSEC_THREADS`` / 1.

    Examples
    --------
    >>> set_threads(3); threads()
    3
    >>> set_threads(None)
    """
    global _threads
    _threads = None if n is None else _checked(n)


@contextlib.contextmanager
def using_threads(n: int | None):
    """Context manager: :func:`set_threads` (n) inside, the previous setting after.

    Examples
    --------
    >>> with using_threads(1):
    ...     threads()
    1
    """
    global _threads
    old = _threads
    set_threads(n)
    try:
        yield
    finally:
        _threads = old


def _executor(k: int) -> ThreadPoolExecutor:
    """The shared pool, with at least ``k`` workers."""
    global _pool, _pool_size
    with _lock:
        if _pool is None or _pool_size < k:
            # a larger pool replaces the old one, which is not shut down: another thread may
            # still submit to it (its idle workers end with the interpreter)
            _pool = ThreadPoolExecutor(max_workers=k, thread_name_prefix="qsec-certify",
                                       initializer=_mark_worker)
            _pool_size = k
        return _pool


def _mark_worker():
    """Pool initializer: the workers run nested run_chunks serially."""
    _local.worker = True


def run_chunks(func, n: int, min_chunk: int = 1) -> None:
    """Call ``func(lo, hi)`` on contiguous chunks covering range(n), on :func:`threads` threads.

    ``func`` writes its results into places of its own, combined by the caller in serial order.
    With one thread, fewer than ``2 * min_chunk`` items, or inside a chunk (nested loops run
    serially, so the pool cannot deadlock) it is ``func(0, n)``. The first exception of a chunk
    is raised after all chunks have finished.

    Examples
    --------
    >>> out = [0] * 5
    >>> def square(lo, hi):
    ...     for i in range(lo, hi):
    ...         out[i] = i * i
    >>> with using_threads(2):
    ...     run_chunks(square, 5)
    >>> out
    [0, 1, 4, 9, 16]
    """
    k = min(threads(), n // max(1, int(min_chunk)))
    if k < 2 or getattr(_local, "worker", False):
        if n > 0:
            func(0, n)
        return
    bounds = [(n * j) // k for j in range(k + 1)]
    pool = _executor(k)
    futures = [pool.submit(func, bounds[j], bounds[j + 1]) for j in range(1, k)]
    error = None
    _local.worker = True                    # loops nested in this chunk run serially too
    try:
        func(bounds[0], bounds[1])          # the calling thread takes the first chunk
    except BaseException as exc:            # noqa: BLE001 - re-raised below, after the others
        error = exc
    finally:
        _local.worker = False
    for f in futures:
        try:
            f.result()
        except BaseException as exc:        # noqa: BLE001
            error = error or exc
    if error is not None:
        raise error
