"""numba kernel behind :func:`lanebench.evaluators.llamas_raster.mask_table`: whether a raster of a
:class:`~lanebench.evaluators.culane_raster.RasterTable` lies inside a bitmap ``cv2`` drew, pixel by pixel
(with equal pixel counts, the two masks are then the same).  numba is imported only here; cached on disk."""

from __future__ import annotations

import numba

__all__ = ["raster_in_bitmap"]


@numba.njit(cache=True, nogil=True)
def raster_in_bitmap(kind, y0, nrows, off, lo, hi, row_start, q, bits, by0, bx0):  # pragma: no cover - compiled
    """True when every pixel ``(x, y)`` of table raster ``q`` has ``bits[y - by0, x - bx0] != 0`` (a pixel off the
    bitmap counts as unset).  Reads only the raster's own pixels: O(area), not O(bitmap)."""
    bh, bw = bits.shape
    for k in range(nrows[q]):
        y = y0[q] + k - by0
        if kind[q] == 0:
            a, b = off[q] + k, off[q] + k + 1
        else:
            a, b = row_start[off[q] + k], row_start[off[q] + k + 1]
        for s in range(a, b):
            if lo[s] > hi[s]:
                continue
            if y < 0 or y >= bh or lo[s] - bx0 < 0 or hi[s] - bx0 >= bw:
                return False
            for x in range(lo[s] - bx0, hi[s] - bx0 + 1):
                if bits[y, x] == 0:
                    return False
    return True
