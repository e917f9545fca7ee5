"""Many lane text files parsed at once by :mod:`lanebench.decimal_lines_jit` (numba, imported on first use): the
batch bookkeeping the CULane and LLAMAS readers share.  The readers keep their own rules for the files the kernel
leaves (see the kernel's module for which files it takes)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lanebench.jit import kernels

__all__ = ["decimal_kernel", "parse_decimal_files"]


def decimal_kernel(jit: bool | None = None):
    """:func:`lanebench.decimal_lines_jit.parse_files`, or ``None`` for the readers' own parsers: ``jit=None`` uses
    it when numba can be imported and ``LANEBENCH_JIT`` is not ``0``, ``True`` always (numba must import),
    ``False`` never."""
    mod = kernels("lanebench.decimal_lines_jit", jit)
    return None if mod is None else mod.parse_files


def parse_decimal_files(kernel, data: Sequence[bytes | None], *, strict: bool) -> list[list[np.ndarray] | None]:
    """The lanes of each file's bytes as ``kernel`` (:func:`decimal_kernel`) reads them, one float64 (N, 2) array
    per line; ``None`` for a file that was ``None`` or that the kernel left to the caller's reader.  ``strict``:
    the kernel's rules, ``False`` for the CULane C++ reader, ``True`` for Python ``float`` readers."""
    present = [d for d in data if d is not None]
    fstart = np.zeros(len(present) + 1, dtype=np.int64)
    np.cumsum(np.fromiter((len(d) for d in present), dtype=np.int64, count=len(present)), out=fstart[1:])
    values, lane_start, file_lanes, ok = kernel(np.frombuffer(b"".join(present), dtype=np.uint8), fstart, strict)
    pts = values.reshape(-1, 2)
    bounds = lane_start.tolist()
    out: list[list[np.ndarray] | None] = []
    lane = 0
    k = 0
    for d in data:
        if d is None:
            out.append(None)
            continue
        if ok[k]:
            n = int(file_lanes[k])
            out.append([pts[bounds[j] : bounds[j + 1]] for j in range(lane, lane + n)])
            lane += n
        else:
            out.append(None)
        k += 1
    return out
