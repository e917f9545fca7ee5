"""numba kernels behind :func:`lanebench.evaluators.llamas_raster.mask_table`: the lanes' vertices and flags in
one pass, and whether a raster of a :class:`~lanebench.evaluators.culane_raster.RasterTable` lies inside a bitmap
``cv2`` drew, pixel by pixel (with equal pixel counts, the two masks are then the same).  numba is imported only
here; the kernels are cached on disk."""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["prepare_lanes", "raster_in_bitmap"]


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


@numba.njit(cache=True, nogil=True)
def prepare_lanes(px, py, start, w, h):  # pragma: no cover - compiled
    """One pass over int32 polylines (lane ``c`` is points ``start[c] .. start[c + 1] - 1``): consecutive duplicate
    points dropped, and per lane the flags :func:`~lanebench.evaluators.culane_raster.lane_flags` gives for the
    result (``far``: a vertex beyond ``8 w + 64`` / ``8 h + 64``; ``up`` / ``down``: a step to larger / smaller y)
    and ``outside``: a vertex outside the ``w`` x ``h`` image.

    Returns ``(verts, offsets, far, up, down, outside)``: ``verts`` a ``(2, K)`` int64 array of x and y rows (its
    transpose is the ``(K, 2)`` vertex array), lane ``c`` its columns ``offsets[c] .. offsets[c + 1] - 1``."""
    n_l = len(start) - 1
    verts = np.empty((2, len(px)), np.int64)
    offsets = np.zeros(n_l + 1, np.int64)
    far = np.zeros(n_l, np.bool_)
    up = np.zeros(n_l, np.bool_)
    down = np.zeros(n_l, np.bool_)
    outside = np.zeros(n_l, np.bool_)
    fx = 8 * w + 64
    fy = 8 * h + 64
    k = 0
    for c in range(n_l):
        for i in range(start[c], start[c + 1]):
            x = np.int64(px[i])
            y = np.int64(py[i])
            if k > offsets[c]:
                if x == verts[0, k - 1] and y == verts[1, k - 1]:
                    continue
                if y > verts[1, k - 1]:
                    up[c] = True
                elif y < verts[1, k - 1]:
                    down[c] = True
            verts[0, k] = x
            verts[1, k] = y
            k += 1
            if abs(x) > fx or abs(y) > fy:
                far[c] = True
            if x < 0 or x >= w or y < 0 or y >= h:
                outside[c] = True
        offsets[c + 1] = k
    return verts[:, :k], offsets, far, up, down, outside
