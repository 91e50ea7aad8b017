"""Threads of the BLAS libraries numpy and scipy bundle (OpenBLAS), held to one for small-matrix work.

The optimisers this toolkit runs (scipy's L-BFGS-B on a handful of parameters, thousands of times in an
EM fit) call BLAS on vectors of a few entries; a multi-threaded OpenBLAS wakes its worker threads for
each call and, on a busy 2-core machine, spends most of the fit's CPU time there (``scripts/bench_humans.py
--human-ll`` measures it).  :func:`one_blas_thread` limits every loaded BLAS to one thread for the duration
of a ``with`` block and restores it after, whatever the process started with (``import narrow_road``
sets ``OPENBLAS_NUM_THREADS=1`` by default, but only a process that had not loaded numpy yet sees it:
a script or notebook that imports numpy first runs multi-threaded BLAS).  It needs ``threadpoolctl``
(a dependency) and is a no-op without it.
"""
from __future__ import annotations

from contextlib import contextmanager


@contextmanager
def one_blas_thread():
    """``with one_blas_thread(): ...`` - BLAS held to one thread inside the block."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:   # pragma: no cover - a dependency; without it the work is only slower
        yield
        return
    with threadpool_limits(limits=1, user_api="blas"):
        yield


__all__ = ["one_blas_thread"]
