"""How a ``lanebench`` command's C library keeps the memory it frees: for reuse, instead of handing it back to the
kernel at every free.

glibc's default is a dynamic threshold: blocks above it are mmap-ed, and the heap's free top is given back
(``trim``) once it exceeds twice that threshold.  Where a unit of work frees more than twice its largest block (a
frame: its decoded image, float buffers and sample; a batch's raster tables) the heap is trimmed and refilled at
every unit in a fresh process, and every refill is fresh pages: ~1,700 page faults per CULane frame read and
turned into a LaneAF sample (10.8 ms instead of 6.1 ms, one cv2 thread); 17,000 of the 40,000 page faults of a
``lanebench evaluate culane`` run; 30,000 of a LLAMAS run's 80,000; 50,000 of a two-worker ``lanebench cache
build``'s 123,000 (measured here, glibc 2.36).
Fixed thresholds remove that: blocks up to :data:`MMAP_THRESHOLD` come from the heap, and its free top is kept up
to :data:`TRIM_THRESHOLD`.  Peak memory is unchanged (the same blocks are live); what a command frees stays in
the process instead of going back to the system, up to :data:`TRIM_THRESHOLD`.

:func:`keep_freed_memory` is what :func:`lanebench.cli.main` calls, and the LaneAF trainer's and predictor's
DataLoader workers (``lanebench.baselines.laneaf.data.worker_init``); a library caller's own process is left alone
(a script may call it itself).  Standard library only.
"""

from __future__ import annotations

import os

__all__ = ["MMAP_THRESHOLD", "TRIM_THRESHOLD", "keep_freed_memory"]

#: Blocks at most this big come from the heap (glibc's own ceiling for its dynamic threshold on 64-bit systems).
MMAP_THRESHOLD = 32 << 20
#: The heap's free top is given back to the system only beyond this.
TRIM_THRESHOLD = 128 << 20

# glibc's mallopt parameters (malloc.h) and the environment variables that set them at a process's start.
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_ENV = {"MALLOC_MMAP_THRESHOLD_": MMAP_THRESHOLD, "MALLOC_TRIM_THRESHOLD_": TRIM_THRESHOLD}
_USER_SET = ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_", "MALLOC_TOP_PAD_", "MALLOC_MMAP_MAX_",
             "MALLOC_ARENA_MAX")


def keep_freed_memory() -> bool:
    """Fix glibc's mmap and trim thresholds at :data:`MMAP_THRESHOLD` / :data:`TRIM_THRESHOLD` in this process
    and, through the environment, in the processes it starts (loky workers, torchrun's ranks).

    Nothing is changed where the user (or an earlier call) set any of glibc's malloc variables (``MALLOC_*_``, or
    ``glibc.malloc`` tunables in ``GLIBC_TUNABLES``), or where the C library is not glibc (musl, macOS, Windows).

    Returns
    -------
    bool
        Whether the thresholds were set in this process.
    """
    if any(name in os.environ for name in _USER_SET) or "glibc.malloc" in os.environ.get("GLIBC_TUNABLES", ""):
        return False
    try:
        import ctypes

        libc = ctypes.CDLL(None)
        libc.gnu_get_libc_version  # noqa: B018 - raises AttributeError where the C library is not glibc
        mallopt = libc.mallopt
    except (OSError, AttributeError, TypeError):  # TypeError: Windows has no CDLL(None)
        return False
    if not (mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD) and mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD)):
        return False
    for name, value in _ENV.items():
        os.environ[name] = str(value)
    return True
