"""Timing helpers shared by the benchmark scripts.

The scripts import it as ``_timing`` (run as ``.venv/bin/python benchmarks/bench_X.py``, their folder is the first
entry of ``sys.path``).
"""

from __future__ import annotations

import os
import resource
import time
from collections.abc import Callable

__all__ = ["best_of", "best_wall", "cpu_seconds", "load_average"]


def cpu_seconds() -> float:
    """CPU seconds used so far by this process and its finished children."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def load_average() -> str:
    """The 1, 5 and 15 minute load averages, e.g. ``"0.9 1.0 1.0"`` (``"unknown"`` where the system has none):
    every benchmark prints it, since CPU times on a shared machine depend on it."""
    try:
        return " ".join(f"{v:.1f}" for v in os.getloadavg())
    except OSError:
        return "unknown"


def best_of(fn: Callable[[], object], repeat: int) -> tuple[float, float]:
    """Best wall-clock seconds of ``repeat`` runs of ``fn()``, and the CPU seconds of that run (robust on a busy
    machine)."""
    best = (float("inf"), float("inf"))
    for _ in range(repeat):
        c0, t0 = cpu_seconds(), time.perf_counter()
        fn()
        best = min(best, (time.perf_counter() - t0, cpu_seconds() - c0))
    return best


def best_wall(fn: Callable[[], object], repeat: int) -> float:
    """Best wall-clock seconds of ``repeat`` runs of ``fn()``."""
    return best_of(fn, repeat)[0]
