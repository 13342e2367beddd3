"""Threads for the certificate's independent pieces: now :mod:`qsec.ts.parallel`, re-exported."""

from qsec.ts.parallel import run_chunks, set_threads, threads, using_threads  # noqa: F401

__all__ = ["threads", "set_threads", "using_threads", "run_chunks"]
