"""numba kernel behind :func:`lanebench.converters.llamas_lanes._fill_gaps`: the official ``_sample_points`` gap
filling, row after row, with the same IEEE double operations in the same order (``fastmath`` off), so the same
bits.  numba is imported only here; the kernel is cached on disk (``cache=True``)."""

from __future__ import annotations

import numba

__all__ = ["fill_gaps"]


@numba.njit(cache=True, nogil=True)
def fill_gaps(values, is_set):  # pragma: no cover - compiled
    """In place, for each row of ``values`` (K, H): every unset cell between two set cells ``s < n`` gets
    ``v[r] = v[r - 1] + (v[n] - v[r - 1]) / (n - r + 1)``, ``r = s + 1 .. n - 1`` in order."""
    n_rows, width = values.shape
    for k in range(n_rows):
        last = -1
        for c in range(width):
            if not is_set[k, c]:
                continue
            if last >= 0 and c - last > 1:
                prev = values[k, last]
                target = values[k, c]
                for r in range(last + 1, c):
                    prev = prev + (target - prev) / (c - r + 1)
                    values[k, r] = prev
            last = c
