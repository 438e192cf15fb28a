"""Wall and CPU time of the stages of ``lipcal fit``."""

from __future__ import annotations

import contextlib
import time

__all__ = ["stopwatch"]


@contextlib.contextmanager
def stopwatch(wall, cpu, stage):
    """Time the block: its wall and CPU seconds go to ``wall[stage]`` and ``cpu[stage]``.

    Examples
    --------
    >>> wall, cpu = {}, {}
    >>> with stopwatch(wall, cpu, "rate"):
    ...     pass
    >>> sorted(wall), wall["rate"] >= 0.0
    (['rate'], True)
    """
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        yield
    finally:
        wall[stage], cpu[stage] = time.perf_counter() - t0, time.process_time() - c0
