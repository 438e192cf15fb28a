"""How many threads BLAS may use, for reproducible and fast small least-squares problems.

The gesture fits, the identification and the posterior's MAP start solve many small
linear systems: on several BLAS threads they run far slower (thread start-up per call)
and their last bits change from call to call, which can move a gesture fit to another
local optimum (docs/design/gesture-fit.md#worker-processes-and-blas-threads).
"""

from __future__ import annotations

import contextlib
import os

__all__ = ["one_blas_thread", "single_threaded_blas_env"]

_BLAS_ENV = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def one_blas_thread():
    """A context in which the loaded BLAS runs on one thread (threadpoolctl)."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl is a dependency
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


@contextlib.contextmanager
def single_threaded_blas_env():
    """A context in which child processes started inside load BLAS single-threaded.

    A limit set after BLAS is loaded (:func:`one_blas_thread`) does not make its results
    repeatable; the environment read when it loads does.
    """
    old = {k: os.environ.get(k) for k in _BLAS_ENV}
    os.environ.update({k: "1" for k in _BLAS_ENV})
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
