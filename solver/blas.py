"""BLAS on one thread while a simulation steps: the small dense solves of a step gain nothing
from BLAS threads, and on 2 shared cores OpenBLAS's threads fighting made a 192×192 solve 70×
slower (docs/performance.md). ``Simulation.step`` runs inside :func:`one_blas_thread`."""
from __future__ import annotations

import threading
from contextlib import contextmanager
from functools import lru_cache
from typing import Any

import threadpoolctl
from threadpoolctl import ThreadpoolController


@lru_cache(maxsize=1)
def blas_controller() -> ThreadpoolController:
    """The process's thread-pool controller, built once: building one scans the loaded
    libraries (~1 ms, which ``threadpool_limits`` paid on every step)."""
    return ThreadpoolController()


_BLAS_LOCK = threading.Lock()
_BLAS_USERS = 0
_BLAS_LIMITER: Any = None


@contextmanager
def one_blas_thread():
    """BLAS on one thread while any simulation steps (docs/performance.md). The limit is
    process-wide, so it is reference-counted: with several explorer workers stepping at once, the
    first to enter sets it and the last to leave restores it (nested per-step limits would restore
    the old count while another worker is still solving)."""
    global _BLAS_USERS, _BLAS_LIMITER
    with _BLAS_LOCK:
        if _BLAS_USERS == 0:
            _release_blas_control()
            _BLAS_LIMITER = blas_controller().limit(limits=1, user_api="blas")
        _BLAS_USERS += 1
    try:
        yield
    finally:
        with _BLAS_LOCK:
            _BLAS_USERS -= 1
            if _BLAS_USERS == 0:
                _release_blas_control()
                _BLAS_LIMITER.restore_original_limits()
                _release_blas_control()
                _BLAS_LIMITER = None


def _release_blas_control() -> None:
    """threadpoolctl ≥ 3.6 lets only the first thread that set an OpenBLAS (pthreads) limit set
    one again; others silently do nothing. The explorer steps in worker threads after the main
    thread warmed up: without this their limit was a no-op and 2 BLAS threads fighting on 2 shared
    cores made the explorer ~30× slower. Under ``_BLAS_LOCK`` only one thread sets limits."""
    clear = getattr(getattr(threadpoolctl, "OpenBLASController", None),
                    "clear_controlling_thread", None)
    if clear is not None:
        clear(force=True)
