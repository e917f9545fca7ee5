"""How many CPU threads torch should use: the cores that other work on the machine leaves free.

One place for the rule that ``lanebench demo``, ``train`` and ``predict`` follow.  Torch starts one thread per core;
on a loaded machine that is many times slower, not a little (on 2 cores at load 9 a LaneAF step took 20-48 s with 2
threads, an epoch under 60 s with 1).  Standard library only: no torch import here.
"""

from __future__ import annotations

import os

__all__ = ["auto_threads", "choose_threads"]


def auto_threads(*, cores: int | None = None, load: float | None = None, share: int = 1) -> int:
    """Threads for one of ``share`` processes: the cores the 1-minute load average leaves free, at least 1.

    Parameters
    ----------
    cores:
        CPU cores (default ``os.cpu_count()``).
    load:
        Runnable processes already on the machine (default the 1-minute ``os.getloadavg()``; 0 where the platform
        has none).
    share:
        Processes that will split the free cores (``--nproc``, ``LOCAL_WORLD_SIZE``).

    >>> auto_threads(cores=2, load=9.0)
    1
    >>> auto_threads(cores=16, load=3.4)
    13
    >>> auto_threads(cores=16, load=0.0, share=4)
    4
    """
    if cores is None:
        cores = os.cpu_count() or 1
    if load is None:
        try:
            load = os.getloadavg()[0]
        except (OSError, AttributeError):  # pragma: no cover - platforms without a load average
            load = 0.0
    free = max(1, min(cores, int(cores - load + 0.5)))
    return max(1, free // max(1, share))


def choose_threads(requested: int | None, *, share: int = 1) -> tuple[int, str]:
    """The thread count to use and why: ``requested`` when given (``--threads``), else :func:`auto_threads`.

    >>> choose_threads(3)
    (3, 'chosen with --threads')
    >>> n, why = choose_threads(None)
    >>> n >= 1 and why.startswith("the cores the load leaves free")
    True
    """
    if requested is not None:
        if requested < 1:
            raise ValueError(f"--threads must be >= 1, got {requested}")
        return int(requested), "chosen with --threads"
    cores = os.cpu_count() or 1
    try:
        load = os.getloadavg()[0]
    except (OSError, AttributeError):  # pragma: no cover - platforms without a load average
        load = 0.0
    per = f", {share} processes" if share > 1 else ""
    return (auto_threads(cores=cores, load=load, share=share),
            f"the cores the load leaves free (load {load:.1f} on {cores} cores{per}); --threads N to choose")
