"""Exact rasterisation of CULane lanes as the official C++ draws them (OpenCV 4.6 ``cv::line``, LINE_8).

The SCNN ``lane_evaluation`` tool draws every interpolated lane segment by segment with
``cv::line(im, p_n, p_n+1, Scalar(1), lane_width)`` on a zero ``CV_8UC1`` image of the evaluation size.  For a
thickness above 1 OpenCV's ``ThickLine`` draws, per segment, a filled convex quadrilateral (``FillConvexPoly`` in
16.16 fixed point, whose outline is also drawn with the fixed-point ``Line2``, clipped to the image) and a filled
circle (``Circle``, radius ``(thickness + 1) // 2``) at both end points.  The lane mask is the union of those
primitives, clipped to the image.

Two implementations live here:

* a *reference* one (:func:`draw_polyline_reference`) that follows OpenCV 4.6's integer arithmetic step by step on
  the full image.  It is slow: tests use it, and the evaluator only for lanes with points far outside the image
  (NaN splines included), where OpenCV's own overflow behaviour matters;
* the *fast* one (:class:`Rasteriser`, :meth:`Rasteriser.draw_batch` for many lanes at once).  Every primitive
  except a clipped outline is translation-equivariant (all arithmetic is on differences and floor shifts of
  multiples of 2**16), so a segment ``p -> p + d`` is a cached template for ``d`` shifted to ``p`` and intersected
  with the image; outline edges that OpenCV clips at the border are computed exactly.  For a lane whose points are
  monotone in y (every interpolated lane in practice) the union is one ``[lo, hi]`` interval per row: the ends are
  a min-plus pass of the vertices' x ranges with the disc's half-widths plus the few template pixels outside the
  discs (see :meth:`Rasteriser._monotone_batch` for why that is exact).  A two-point lane is its one capsule's
  per-row hull (checked to be one interval per row); a lane that goes up and down (short steps) is the union of
  its monotone pieces, drawn in the same batch; any other lane is painted into one cropped bitmap, its segments in
  chunks (memory bounded whatever the number of points).

With numba importable, :meth:`Rasteriser.draw_batch` draws monotone lanes of small steps and two-point lanes with
the scalar kernels of :mod:`.culane_raster_jit` (the same rasters; a lane they cannot finish as one interval per row
goes through the numpy path above, which stays the reference: ``Rasteriser(..., jit=False)``).

Notes on what is reproduced (SCNN lane_evaluation + OpenCV 4.6.0 as shipped by Debian 12, checked against that
library with a test program on random lanes, including segments far outside the image):

* ``Point2f -> Point`` is ``cvRound`` on the float: round half to even; NaN and values outside the int range
  become ``INT_MIN`` (SSE2 ``cvtss2si``);
* a lane whose spline is NaN (consecutive duplicate points) therefore has all points at ``(INT_MIN, INT_MIN)``
  except the last one; OpenCV 4.6 then draws only the outline of the last segment's quadrilateral (two 1 px
  lines towards the top-left corner, the fill returns early because ``(int)xmin`` wraps) and the circle at the
  last point;
* newer OpenCV (the ``cv2`` 5.x installed with lanebench) draws thick lines that cross the image border differently
  from 4.6 (off by a pixel along whole edges) and the INT_MIN case very differently, which is why lanebench does
  not use ``cv2`` for the drawing.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from lanebench.jit import kernels
from lanebench.ranges import concat_ranges

__all__ = [
    "INT_MIN",
    "far_vertices",
    "lane_flags",
    "lane_vertices",
    "RasterTable",
    "block_ious",
    "block_iou_values",
    "iou_tuples",
    "LaneRaster",
    "Rasteriser",
    "cv_round",
    "draw_polyline_reference",
    "intersection_matrices",
    "iou_matrices",
    "iou_matrix",
    "raster_iou",
]

XY_SHIFT = 16
XY_ONE = 1 << XY_SHIFT
HALF = XY_ONE >> 1
INT_MIN = -(2**31)
_DBL_EPSILON = 2.220446049250313e-16
# the general (painting) path takes segments in chunks: bounded memory for a lane of any length
_CHUNK_SEGMENTS = 16384
_CHUNK_SPANS = 1 << 20
# cached templates of steps longer than 7 px kept at most (per cache) before they are dropped
_LONG_CACHE = 512


def _i32(v: int) -> int:
    """C ``(int)`` cast of an int64 value: wrap to 32 bits."""
    return ((v + 2**31) & 0xFFFFFFFF) - 2**31


def _cdiv(a: int, b: int) -> int:
    """C integer division (truncation toward zero)."""
    q = abs(a) // abs(b)
    return q if (a >= 0) == (b > 0) else -q


def cv_round(values: np.ndarray) -> np.ndarray:
    """OpenCV ``cvRound`` of float32 values (``Point2f -> Point``), as int64.

    Round half to even; NaN, infinities and values outside the int32 range give ``INT_MIN``
    (SCNN lane_evaluation: the implicit ``Point2f -> Point`` conversion is ``saturate_cast<int>`` = ``cvRound``,
    which is ``cvtss2si`` on x86-64).

    >>> cv_round(np.array([0.5, 1.5, 2.5, -0.5, np.nan], np.float32)).tolist()
    [0, 2, 2, 0, -2147483648]
    """
    v = np.asarray(values, dtype=np.float64)
    out = np.full(v.shape, INT_MIN, dtype=np.int64)
    ok = np.isfinite(v)
    r = np.rint(np.where(ok, v, 0.0))
    ok &= (r >= -(2.0**31)) & (r < 2.0**31)
    out[ok] = r[ok].astype(np.int64)
    return out


def lane_vertices(points: np.ndarray, offsets: np.ndarray, *, jit: bool | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """``cvRound`` of float32 polylines and removal of consecutive duplicate pixels, lane by lane.

    A repeated point only draws the circle already drawn at its neighbour, so dropping it changes no pixel.

    Parameters
    ----------
    points:
        float32 (M, 2), lane ``i`` being ``points[offsets[i]:offsets[i + 1]]`` (each lane at least one point).
    offsets:
        int (L + 1,).
    jit:
        As :class:`Rasteriser`'s: the numba loop of :func:`.culane_raster_jit.vertices` when numba can be
        imported (``None``), never (``False``, the numpy reference), always (``True``).

    Returns
    -------
    ``(vertices, offsets)``: int64 (K, 2) and the new offsets.

    >>> v, o = lane_vertices(np.array([[0.4, 0], [0.6, 0], [1.4, 0], [5, 5], [5, 5]], np.float32), np.array([0, 3, 5]))
    >>> v.tolist(), o.tolist()
    ([[0, 0], [1, 0], [5, 5]], [0, 2, 3])
    """
    pts = np.asarray(points, dtype=np.float32)
    offsets = np.asarray(offsets, dtype=np.int64)
    n = len(pts)
    mod = kernels("lanebench.evaluators.culane_raster_jit", jit)
    if mod is not None:
        xs, ys, counts, ok = mod.vertices(np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1]), offsets)
        if ok:
            verts = np.empty((len(xs), 2), dtype=np.int64, order="F")
            verts[:, 0] = xs
            verts[:, 1] = ys
            return verts, np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    start = np.zeros(n, dtype=bool)
    start[offsets[:-1][offsets[:-1] < n]] = True
    rx, ry = np.rint(pts[:, 0]), np.rint(pts[:, 1])
    keep = start.copy()
    keep[1:] |= (rx[1:] != rx[:-1]) | (ry[1:] != ry[:-1])  # NaN is never equal: NaN points are all kept
    kx, ky = rx[keep], ry[keep]
    if np.isfinite(kx).all() and np.isfinite(ky).all() and \
            max(float(np.abs(kx).max(initial=0.0)), float(np.abs(ky).max(initial=0.0))) < 2.0**31 - 256:
        verts = np.empty((len(kx), 2), dtype=np.int64, order="F")
        verts[:, 0] = kx
        verts[:, 1] = ky
    else:
        ir = cv_round(pts)
        keep = start.copy()
        keep[1:] |= np.any(ir[1:] != ir[:-1], axis=1)
        verts = ir[keep]
    lane = np.repeat(np.arange(len(offsets) - 1), np.diff(offsets))
    counts = np.bincount(lane[keep], minlength=len(offsets) - 1)
    return verts, np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)


def far_vertices(points: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Per integer vertex: beyond ``8 W + 64`` / ``8 H + 64``, where OpenCV's own overflow behaviour matters (INT_MIN
    points of a NaN spline, absurd coordinates): a lane with one is drawn by the reference path."""
    h, w = int(size[0]), int(size[1])
    pts = np.asarray(points, dtype=np.int64)
    return (np.abs(pts[:, 0]) > 8 * w + 64) | (np.abs(pts[:, 1]) > 8 * h + 64)


def lane_flags(points: np.ndarray, offsets: np.ndarray, size: tuple[int, int]
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per lane of integer vertices: ``far`` (a vertex of :func:`far_vertices`), ``up`` / ``down`` (a step towards
    larger / smaller y).

    >>> [f.tolist() for f in lane_flags(np.array([[0, 0], [1, 2], [9999, 1]]), np.array([0, 2, 3]), (10, 10))]
    [[False, True], [True, False], [False, False]]
    """
    pts = np.asarray(points, dtype=np.int64)
    offsets = np.asarray(offsets, dtype=np.int64)
    n_l = len(offsets) - 1
    lane_of = np.repeat(np.arange(n_l), np.diff(offsets))
    far = far_vertices(pts, size)
    seg_ok = lane_of[1:] == lane_of[:-1]
    dy = np.diff(pts[:, 1])
    seg_lane = lane_of[1:]
    up = np.bincount(seg_lane, weights=seg_ok & (dy > 0), minlength=n_l) > 0
    down = np.bincount(seg_lane, weights=seg_ok & (dy < 0), minlength=n_l) > 0
    return np.bincount(lane_of, weights=far, minlength=n_l) > 0, up, down


# ---------------------------------------------------------------------------------------------------------------
# Reference primitives: OpenCV 4.6 drawing.cpp semantics, written for Python integers
# ---------------------------------------------------------------------------------------------------------------


def _clip_line(right: int, bottom: int, x1: int, y1: int, x2: int, y2: int) -> tuple[int, int, int, int] | None:
    """``clipLine(Size2l, Point2l&, Point2l&)``: Cohen-Sutherland clip to ``[0, right] x [0, bottom]``.

    The intersections are computed in double and truncated, as in OpenCV 4.6.  Returns ``None`` when the segment
    misses the rectangle.
    """
    c1 = (x1 < 0) + (x1 > right) * 2 + (y1 < 0) * 4 + (y1 > bottom) * 8
    c2 = (x2 < 0) + (x2 > right) * 2 + (y2 < 0) * 4 + (y2 > bottom) * 8
    if (c1 & c2) == 0 and (c1 | c2) != 0:
        if c1 & 12:
            a = 0 if c1 < 8 else bottom
            x1 += int(float(a - y1) * float(x2 - x1) / float(y2 - y1))
            y1 = a
            c1 = (x1 < 0) + (x1 > right) * 2
        if c2 & 12:
            a = 0 if c2 < 8 else bottom
            x2 += int(float(a - y2) * float(x2 - x1) / float(y2 - y1))
            y2 = a
            c2 = (x2 < 0) + (x2 > right) * 2
        if (c1 & c2) == 0 and (c1 | c2) != 0:
            if c1:
                a = 0 if c1 == 1 else right
                y1 += int(float(a - x1) * float(y2 - y1) / float(x2 - x1))
                x1 = a
                c1 = 0
            if c2:
                a = 0 if c2 == 1 else right
                y2 += int(float(a - x2) * float(y2 - y1) / float(x2 - x1))
                x2 = a
                c2 = 0
    if c1 | c2:
        return None
    return x1, y1, x2, y2


def _line2(x1: int, y1: int, x2: int, y2: int, size: tuple[int, int] | None) -> tuple[np.ndarray, np.ndarray]:
    """Pixels of OpenCV's fixed-point ``Line2`` (16.16 end points) as ``(xs, ys)`` int64 arrays.

    ``size=(H, W)`` clips as OpenCV does (``clipLine`` to the scaled image, then only in-image pixels);
    ``size=None`` draws without clipping (for translation-invariant templates).
    """
    if size is not None:
        h, w = size
        clipped = _clip_line((w << XY_SHIFT) - 1, (h << XY_SHIFT) - 1, x1, y1, x2, y2)
        if clipped is None:
            return np.empty(0, np.int64), np.empty(0, np.int64)
        x1, y1, x2, y2 = clipped
    dx = x2 - x1
    dy = y2 - y1
    ax = abs(dx)
    ay = abs(dy)
    if ax > ay:
        if dx < 0:
            dy = -dy
            x1, x2, y1, y2 = x2, x1, y2, y1
        y_step = _cdiv(dy * XY_ONE, ax | 1)
        ecount = (x2 - x1) >> XY_SHIFT
        i = np.arange(ecount + 1, dtype=np.int64)
        xs = ((x1 + HALF) >> XY_SHIFT) + i
        ys = (y1 + HALF + i * y_step) >> XY_SHIFT
    else:
        if dy < 0:
            dx = -dx
            x1, x2, y1, y2 = x2, x1, y2, y1
        x_step = _cdiv(dx * XY_ONE, ay | 1)
        ecount = (y2 - y1) >> XY_SHIFT
        i = np.arange(max(ecount + 1, 0), dtype=np.int64)
        xs = (x1 + HALF + i * x_step) >> XY_SHIFT
        ys = ((y1 + HALF) >> XY_SHIFT) + i
    xs = np.append(xs, (x2 + HALF) >> XY_SHIFT)
    ys = np.append(ys, (y2 + HALF) >> XY_SHIFT)
    if size is not None:
        keep = (xs >= 0) & (xs < size[1]) & (ys >= 0) & (ys < size[0])
        xs, ys = xs[keep], ys[keep]
    return xs, ys


def _line2_batch(x1: np.ndarray, y1: np.ndarray, x2: np.ndarray, y2: np.ndarray, size: tuple[int, int],
                 with_index: bool = False, ends_only: np.ndarray | None = None, keep_ends: int = 4):
    """:func:`_line2` with clipping for many 16.16 segments at once (int64 arrays); in-image pixels only.

    Returns ``(xs, ys)``, or ``(xs, ys, segment_index)`` with ``with_index``.  With ``ends_only`` (bool per
    segment), those segments give only the first and last ``keep_ends`` pixels of their (clipped) walk.
    """
    h, w = size
    right, bottom = (w << XY_SHIFT) - 1, (h << XY_SHIFT) - 1
    x1, y1, x2, y2 = (np.asarray(v, dtype=np.int64).copy() for v in (x1, y1, x2, y2))

    def code(x, y):
        return (x < 0) * 1 + (x > right) * 2 + (y < 0) * 4 + (y > bottom) * 8

    c1, c2 = code(x1, y1), code(x2, y2)
    todo = ((c1 & c2) == 0) & ((c1 | c2) != 0)
    f = np.float64
    with np.errstate(all="ignore"):
        m = todo & ((c1 & 12) != 0)
        a = np.where(c1 < 8, 0, bottom)
        step = np.trunc((a - y1).astype(f) * (x2 - x1).astype(f) / (y2 - y1).astype(f))
        x1 = np.where(m, x1 + np.where(m, step, 0).astype(np.int64), x1)
        y1 = np.where(m, a, y1)
        c1 = np.where(m, (x1 < 0) * 1 + (x1 > right) * 2, c1)
        m = todo & ((c2 & 12) != 0)
        a = np.where(c2 < 8, 0, bottom)
        step = np.trunc((a - y2).astype(f) * (x2 - x1).astype(f) / (y2 - y1).astype(f))
        x2 = np.where(m, x2 + np.where(m, step, 0).astype(np.int64), x2)
        y2 = np.where(m, a, y2)
        c2 = np.where(m, (x2 < 0) * 1 + (x2 > right) * 2, c2)
        todo2 = todo & ((c1 & c2) == 0) & ((c1 | c2) != 0)
        m = todo2 & (c1 != 0)
        a = np.where(c1 == 1, 0, right)
        step = np.trunc((a - x1).astype(f) * (y2 - y1).astype(f) / (x2 - x1).astype(f))
        y1 = np.where(m, y1 + np.where(m, step, 0).astype(np.int64), y1)
        x1 = np.where(m, a, x1)
        c1 = np.where(m, 0, c1)
        m = todo2 & (c2 != 0)
        a = np.where(c2 == 1, 0, right)
        step = np.trunc((a - x2).astype(f) * (y2 - y1).astype(f) / (x2 - x1).astype(f))
        y2 = np.where(m, y2 + np.where(m, step, 0).astype(np.int64), y2)
        x2 = np.where(m, a, x2)
        c2 = np.where(m, 0, c2)
    ok = (c1 | c2) == 0
    seg_id = np.flatnonzero(ok)
    trim = None if ends_only is None else np.asarray(ends_only, dtype=bool)[ok]
    x1, y1, x2, y2 = x1[ok], y1[ok], x2[ok], y2[ok]
    dx, dy = x2 - x1, y2 - y1
    xmajor = np.abs(dx) > np.abs(dy)
    swap = np.where(xmajor, dx < 0, dy < 0)
    x1, x2 = np.where(swap, x2, x1), np.where(swap, x1, x2)
    y1, y2 = np.where(swap, y2, y1), np.where(swap, y1, y2)
    dx, dy = x2 - x1, y2 - y1
    amaj = np.where(xmajor, dx, dy)  # >= 0 after the swap
    dmin = np.where(xmajor, dy, dx)
    num = dmin * XY_ONE
    den = amaj | 1
    step = np.sign(num) * (np.abs(num) // den)  # C division: truncation toward zero
    ecount = np.where(xmajor, (x2 - x1) >> XY_SHIFT, (y2 - y1) >> XY_SHIFT)
    counts = np.maximum(ecount + 1, 0)
    if trim is not None:
        trim = trim & (counts > 2 * keep_ends)
        counts = np.where(trim, 2 * keep_ends, counts)
    total = int(counts.sum())
    seg = np.repeat(np.arange(len(x1)), counts)
    starts = np.cumsum(counts) - counts
    i = np.arange(total, dtype=np.int64) - starts[seg]
    if trim is not None:
        tail = trim[seg] & (i >= keep_ends)
        i = np.where(tail, ecount[seg] - (2 * keep_ends - 1 - i), i)
    maj0 = np.where(xmajor, (x1 + HALF) >> XY_SHIFT, (y1 + HALF) >> XY_SHIFT)[seg] + i
    minv = np.where(xmajor, y1 + HALF, x1 + HALF)[seg] + i * step[seg]
    minv >>= XY_SHIFT
    xm = xmajor[seg]
    xs = np.concatenate([np.where(xm, maj0, minv), (x2 + HALF) >> XY_SHIFT])
    ys = np.concatenate([np.where(xm, minv, maj0), (y2 + HALF) >> XY_SHIFT])
    keep = (xs >= 0) & (xs < w) & (ys >= 0) & (ys < h)
    if with_index:
        idx = np.concatenate([seg_id[seg], seg_id])
        return xs[keep], ys[keep], idx[keep]
    return xs[keep], ys[keep]


def _fill_convex_spans(v: list[tuple[int, int]], size: tuple[int, int] | None) -> tuple[np.ndarray, ...]:
    """Row spans ``(ys, x_lo, x_hi)`` filled by OpenCV's ``FillConvexPoly`` (16.16 vertices, LINE_8).

    Reproduces the edge walk (x starts at the vertex x of each edge, integer step per row), the ``edges``
    counter that ends the walk, the early return on the rounded bounding box and the clipping of rows and
    columns.  The outline (drawn by ``Line2``) is not included.  ``size=None``: no clipping at all.
    """
    npts = len(v)
    empty = (np.empty(0, np.int64),) * 3
    if npts < 3:
        return empty
    xmin = xmax = v[0][0]
    ymin = ymax = v[0][1]
    imin = 0
    for i, (x, y) in enumerate(v):
        if y < ymin:
            ymin = y
            imin = i
        ymax = max(ymax, y)
        xmax = max(xmax, x)
        xmin = min(xmin, x)
    xmin = (xmin + HALF) >> XY_SHIFT
    xmax = (xmax + HALF) >> XY_SHIFT
    ymin = (ymin + HALF) >> XY_SHIFT
    ymax = (ymax + HALF) >> XY_SHIFT
    if size is not None:
        h, w = size
        if _i32(xmax) < 0 or _i32(ymax) < 0 or _i32(xmin) >= w or _i32(ymin) >= h:
            return empty
        ymax = min(ymax, h - 1)
        y = _i32(ymin)
        ylast = _i32(ymax)
    else:
        y = ymin
        ylast = ymax
    # edge state: [idx, di, x, dx, ye]
    edge = [[imin, 1, -XY_ONE, 0, y], [imin, npts - 1, -XY_ONE, 0, y]]
    edges = npts
    ys_out, lo_out, hi_out = [], [], []
    while True:
        for e in edge:
            if y >= e[4]:
                idx0, di = e[0], e[1]
                idx = idx0 + di
                if idx >= npts:
                    idx -= npts
                while True:
                    more = edges > 0
                    edges -= 1
                    if not more:
                        break
                    ty = (v[idx][1] + HALF) >> XY_SHIFT
                    if size is not None:
                        ty = _i32(ty)
                    if ty > y:
                        xs, xe = v[idx0][0], v[idx][0]
                        e[4] = ty
                        e[3] = _cdiv((xe - xs) * 2 + (ty - y), 2 * (ty - y))
                        e[2] = xs
                        e[0] = idx
                        break
                    idx0 = idx
                    idx += di
                    if idx >= npts:
                        idx -= npts
        if edges < 0:
            break
        y_next = min(edge[0][4], edge[1][4], ylast + 1)
        n = y_next - y
        # rows above the image are walked but not drawn: skip them without materialising them
        k = np.arange(max(0, -y) if size is not None else 0, max(n, 0), dtype=np.int64)
        xa = edge[0][2] + k * edge[0][3]
        xb = edge[1][2] + k * edge[1][3]
        rows = y + k
        lo = (np.minimum(xa, xb) + HALF) >> XY_SHIFT
        hi = (np.maximum(xa, xb) + HALF) >> XY_SHIFT
        if size is not None:
            keep = (hi >= 0) & (lo < size[1])
            rows, lo, hi = rows[keep], np.maximum(lo[keep], 0), np.minimum(hi[keep], size[1] - 1)
        ys_out.append(rows)
        lo_out.append(lo)
        hi_out.append(hi)
        edge[0][2] += n * edge[0][3]
        edge[1][2] += n * edge[1][3]
        y = y_next
        if y > ylast:
            break
    if not ys_out:
        return empty
    return np.concatenate(ys_out), np.concatenate(lo_out), np.concatenate(hi_out)


def disc_half_widths(radius: int) -> np.ndarray:
    """Half-widths of OpenCV's filled ``Circle`` (midpoint algorithm) for row offsets ``-radius..radius``.

    >>> disc_half_widths(2).tolist()
    [0, 1, 2, 1, 0]
    """
    hw = np.full(2 * radius + 1, -1, dtype=np.int64)
    err, dx, dy, plus, minus = 0, radius, 0, 1, (radius << 1) - 1
    while dx >= dy:
        for off, half in ((dy, dx), (-dy, dx), (dx, dy), (-dx, dy)):
            hw[off + radius] = max(hw[off + radius], half)
        dy += 1
        err += plus
        plus += 2
        mask = 0 if err <= 0 else -1
        err -= minus & mask
        dx += mask
        minus -= mask & 2
    return hw


def _quad(p0: tuple[int, int], p1: tuple[int, int], thickness: int) -> list[tuple[int, int]] | None:
    """The four 16.16 vertices ThickLine fills for integer end points, or ``None`` for a zero-length segment."""
    x0, y0 = p0[0] << XY_SHIFT, p0[1] << XY_SHIFT
    x1, y1 = p1[0] << XY_SHIFT, p1[1] << XY_SHIFT
    dx = float(x0 - x1) / XY_ONE
    dy = float(y1 - y0) / XY_ONE
    r = dx * dx + dy * dy
    if not abs(r) > _DBL_EPSILON:
        return None
    odd = thickness & 1
    r = ((thickness << (XY_SHIFT - 1)) + odd * XY_ONE * 0.5) / math.sqrt(r)
    dpx = _round_half_even(dy * r)
    dpy = _round_half_even(dx * r)
    return [(x0 + dpx, y0 + dpy), (x0 - dpx, y0 - dpy), (x1 - dpx, y1 - dpy), (x1 + dpx, y1 + dpy)]


def _round_half_even(v: float) -> int:
    """``cvRound(double)`` (``cvtsd2si``): round half to even, INT_MIN outside the int range."""
    if not math.isfinite(v):
        return INT_MIN
    r = round(v)
    return r if -(2**31) <= r < 2**31 else INT_MIN


def draw_polyline_reference(points: np.ndarray, size: tuple[int, int], thickness: int) -> np.ndarray:
    """Full-image mask of ``cv::line`` drawn between consecutive integer points, as OpenCV 4.6 does (slow).

    Parameters
    ----------
    points:
        int array of shape (N, 2) of ``(x, y)`` pixel points (already ``cvRound``-ed), N >= 1.
    size:
        ``(H, W)`` of the image.
    thickness:
        Line thickness (> 1).

    Returns
    -------
    ndarray of shape (H, W), bool.

    >>> m = draw_polyline_reference(np.array([[5, 5], [5, 5]]), (11, 11), 4)
    >>> int(m.sum()), bool(m[5, 5]), bool(m[5, 7]), bool(m[5, 8])
    (13, True, True, False)
    """
    h, w = size
    mask = np.zeros((h, w), dtype=bool)
    radius = (thickness + 1) // 2
    hw = disc_half_widths(radius)
    pts = [(int(x), int(y)) for x, y in np.asarray(points, dtype=np.int64)]
    if len(pts) == 1:
        pts = pts * 2

    def paint_spans(rows: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> None:
        for yy, a, b in zip(rows.tolist(), lo.tolist(), hi.tolist(), strict=True):
            if a <= b:
                mask[yy, a : b + 1] = True

    def circle(c: tuple[int, int]) -> None:
        cx, cy = c
        rows = cy + np.arange(-radius, radius + 1, dtype=np.int64)
        keep = (rows >= 0) & (rows < h)
        lo = np.maximum(cx - hw, 0)[keep]
        hi = np.minimum(cx + hw, w - 1)[keep]
        paint_spans(rows[keep], lo, hi)

    for p0, p1 in zip(pts[:-1], pts[1:], strict=True):
        quad = _quad(p0, p1, thickness)
        if quad is not None:
            prev = quad[-1]
            for q in quad:
                xs, ys = _line2(prev[0], prev[1], q[0], q[1], size)
                mask[ys, xs] = True
                prev = q
            paint_spans(*_fill_convex_spans(quad, size))
        circle(p0)
        circle(p1)
    return mask


# ---------------------------------------------------------------------------------------------------------------
# Fast path
# ---------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Template:
    """Pixels of one segment ``(0, 0) -> d`` relative to its start (translation-invariant, unclipped).

    ``span_*``: the two end discs and the filled quadrilateral as row spans; ``out_*``: the quadrilateral's outline
    pixels; ``edges``: the same per edge (edge i joins ``quad[i - 1]`` to ``quad[i]``); ``fill``: the fill spans.
    """

    quad: tuple[tuple[int, int], ...] | None
    span_rows: np.ndarray
    span_lo: np.ndarray
    span_hi: np.ndarray
    out_x: np.ndarray
    out_y: np.ndarray
    edges: tuple[tuple[np.ndarray, np.ndarray], ...]
    fill: tuple[np.ndarray, np.ndarray, np.ndarray]


def _rows_to_intervals(
    dy0: int, n: int, rows: np.ndarray, lo: np.ndarray, hi: np.ndarray, extra: tuple[np.ndarray, np.ndarray]
) -> tuple[np.ndarray, np.ndarray, bool]:
    """Union of spans (and extra pixels) per row; returns (lo, hi, is_interval_per_row)."""
    grid_w_lo = int(min(lo.min(initial=0), extra[0].min(initial=0)))
    grid_w_hi = int(max(hi.max(initial=0), extra[0].max(initial=0)))
    width = grid_w_hi - grid_w_lo + 1
    grid = np.zeros((n, width + 1), dtype=np.int32)
    r = rows - dy0
    np.add.at(grid, (r, lo - grid_w_lo), 1)
    np.add.at(grid, (r, hi - grid_w_lo + 1), -1)
    filled = np.cumsum(grid, axis=1)[:, :width] > 0
    if extra[0].size:
        filled[extra[1] - dy0, extra[0] - grid_w_lo] = True
    any_row = filled.any(axis=1)
    first = np.argmax(filled, axis=1)
    last = width - 1 - np.argmax(filled[:, ::-1], axis=1)
    count = filled.sum(axis=1)
    convex = bool(np.all(~any_row | (count == last - first + 1)))
    out_lo = np.where(any_row, first + grid_w_lo, 1).astype(np.int64)
    out_hi = np.where(any_row, last + grid_w_lo, 0).astype(np.int64)
    return out_lo, out_hi, convex


def _make_template(d: tuple[int, int], thickness: int, hw: np.ndarray) -> _Template:
    radius = (len(hw) - 1) // 2
    dx, dy = d
    quad = _quad((0, 0), (dx, dy), thickness)
    rows = [np.arange(-radius, radius + 1, dtype=np.int64), dy + np.arange(-radius, radius + 1, dtype=np.int64)]
    los = [-hw, dx - hw]
    his = [hw.copy(), dx + hw]
    ox = [np.empty(0, np.int64)]
    oy = [np.empty(0, np.int64)]
    edges = []
    fill = (np.empty(0, np.int64),) * 3
    if quad is not None:
        fill = _fill_convex_spans(quad, None)
        rows.append(fill[0])
        los.append(fill[1])
        his.append(fill[2])
        prev = quad[-1]
        for q in quad:
            xs, ys = _line2(prev[0], prev[1], q[0], q[1], None)
            ox.append(xs)
            oy.append(ys)
            edges.append((xs, ys))
            prev = q
    outline = (np.concatenate(ox), np.concatenate(oy))
    return _Template(None if quad is None else tuple(quad), np.concatenate(rows), np.concatenate(los),
                     np.concatenate(his), outline[0], outline[1], tuple(edges), fill)


def _cdiv_array(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """C integer division (truncation toward zero), element-wise."""
    q = np.abs(a) // np.abs(b)
    return np.where((a >= 0) == (b > 0), q, -q)


def _fill_quads_unclipped(v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_fill_convex_spans` with ``size=None`` for many 4-vertex polygons at once (the same spans).

    ``v``: int64 (Q, 4, 2) 16.16 vertices.  The edge walk runs for all polygons in lockstep (each one's state
    masked in once its walk is over); it ends after at most a few rounds since the ``edges`` counter starts at 4.
    Returns ``(polygon, rows, lo, hi)``.
    """
    nq = len(v)
    vx, vy = v[:, :, 0], v[:, :, 1]
    imin = np.argmin(vy, axis=1)  # the first vertex of smallest y, as the scan's strict "<"
    y = (vy.min(axis=1) + HALF) >> XY_SHIFT
    ylast = (vy.max(axis=1) + HALF) >> XY_SHIFT
    ar = np.arange(nq)
    e_idx = np.stack([imin, imin])
    e_di = (1, 3)
    e_x = np.full((2, nq), -XY_ONE, dtype=np.int64)
    e_dx = np.zeros((2, nq), dtype=np.int64)
    e_ye = np.stack([y, y])
    edges = np.full(nq, 4, dtype=np.int64)
    active = np.ones(nq, dtype=bool)
    out_q, out_r, out_lo, out_hi = [], [], [], []
    while active.any():
        for side in (0, 1):
            di = e_di[side]
            search = active & (y >= e_ye[side])
            idx0 = e_idx[side].copy()
            idx = (idx0 + di) % 4
            while search.any():
                more = edges > 0
                edges = np.where(search, edges - 1, edges)
                search &= more
                ty = (vy[ar, idx] + HALF) >> XY_SHIFT
                found = search & (ty > y)
                if found.any():
                    f = np.flatnonzero(found)
                    xs, xe = vx[f, idx0[f]], vx[f, idx[f]]
                    span = ty[f] - y[f]
                    e_ye[side, f] = ty[f]
                    e_dx[side, f] = _cdiv_array((xe - xs) * 2 + span, 2 * span)
                    e_x[side, f] = xs
                    e_idx[side, f] = idx[f]
                search &= ~found
                idx0 = np.where(search, idx, idx0)
                idx = np.where(search, (idx + di) % 4, idx)
        active &= edges >= 0
        if not active.any():
            break
        a = np.flatnonzero(active)
        y_next = np.minimum(np.minimum(e_ye[0, a], e_ye[1, a]), ylast[a] + 1)
        n = y_next - y[a]
        cnt = np.maximum(n, 0)
        if cnt.sum():
            qq = np.repeat(a, cnt)
            k = np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)
            xa = e_x[0, qq] + k * e_dx[0, qq]
            xb = e_x[1, qq] + k * e_dx[1, qq]
            out_q.append(qq)
            out_r.append(y[qq] + k)
            out_lo.append((np.minimum(xa, xb) + HALF) >> XY_SHIFT)
            out_hi.append((np.maximum(xa, xb) + HALF) >> XY_SHIFT)
        e_x[:, a] += n * e_dx[:, a]
        y[a] = y_next
        active[a] &= ~(y_next > ylast[a])
    if not out_q:
        e = np.empty(0, np.int64)
        return e, e, e, e
    return np.concatenate(out_q), np.concatenate(out_r), np.concatenate(out_lo), np.concatenate(out_hi)


def _make_templates(keys: list[tuple[int, int]], thickness: int, hw: np.ndarray) -> list[_Template]:
    """:func:`_make_template` for many steps at once (vectorised quadrilaterals, fills and outlines)."""
    radius = (len(hw) - 1) // 2
    d = np.asarray(keys, dtype=np.int64).reshape(-1, 2)
    # _quad with p0 = (0, 0): the same IEEE operations element-wise; np.rint is round half to even
    fdx = (-(d[:, 0] << XY_SHIFT)).astype(np.float64) / XY_ONE
    fdy = (d[:, 1] << XY_SHIFT).astype(np.float64) / XY_ONE
    rr = fdx * fdx + fdy * fdy
    has = np.abs(rr) > _DBL_EPSILON
    odd = thickness & 1
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = ((thickness << (XY_SHIFT - 1)) + odd * XY_ONE * 0.5) / np.sqrt(np.where(has, rr, 1.0))
    dpx = np.rint(fdy * scale).astype(np.int64)
    dpy = np.rint(fdx * scale).astype(np.int64)
    x1, y1 = d[:, 0] << XY_SHIFT, d[:, 1] << XY_SHIFT
    quad = np.stack([np.stack([dpx, dpy], 1), np.stack([-dpx, -dpy], 1), np.stack([x1 - dpx, y1 - dpy], 1),
                     np.stack([x1 + dpx, y1 + dpy], 1)], axis=1)  # (K, 4, 2)
    qi = np.flatnonzero(has)
    fq, fr, flo, fhi = _fill_quads_unclipped(quad[qi])
    # outlines: edge i joins vertex i - 1 to vertex i; drawn far inside a huge virtual image, where Line2 is
    # never clipped, and shifted back (Line2 commutes with whole-pixel shifts)
    off = 1 << 24
    q = quad[qi] + (off << XY_SHIFT)
    prev = np.roll(q, 1, axis=1)
    big = (1 << 26, 1 << 26)
    ex, ey, eidx = _line2_batch(prev[..., 0].ravel(), prev[..., 1].ravel(), q[..., 0].ravel(), q[..., 1].ravel(),
                                big, with_index=True)
    ex, ey = ex - off, ey - off
    e_order = np.argsort(eidx, kind="stable")
    ex, ey, eidx = ex[e_order], ey[e_order], eidx[e_order]
    e_cut = np.searchsorted(eidx, np.arange(len(qi) * 4 + 1))
    f_order = np.argsort(fq, kind="stable")
    fq, fr, flo, fhi = fq[f_order], fr[f_order], flo[f_order], fhi[f_order]
    f_cut = np.searchsorted(fq, np.arange(len(qi) + 1))
    disc_rows = np.arange(-radius, radius + 1, dtype=np.int64)
    out = []
    pos = np.full(len(keys), -1, dtype=np.int64)
    pos[qi] = np.arange(len(qi))
    e0 = np.empty(0, np.int64)
    for k, (dx, dy) in enumerate(keys):
        rows = [disc_rows, dy + disc_rows]
        los = [-hw, dx - hw]
        his = [hw.copy(), dx + hw]
        j = int(pos[k])
        if j < 0:
            out.append(_Template(None, np.concatenate(rows), np.concatenate(los), np.concatenate(his), e0, e0, (),
                                 (e0, e0, e0)))
            continue
        fill = (fr[f_cut[j] : f_cut[j + 1]], flo[f_cut[j] : f_cut[j + 1]], fhi[f_cut[j] : f_cut[j + 1]])
        rows.append(fill[0])
        los.append(fill[1])
        his.append(fill[2])
        edges = tuple((ex[e_cut[4 * j + i] : e_cut[4 * j + i + 1]], ey[e_cut[4 * j + i] : e_cut[4 * j + i + 1]])
                      for i in range(4))
        a, b = e_cut[4 * j], e_cut[4 * j + 4]
        out.append(_Template(tuple(map(tuple, quad[k].tolist())), np.concatenate(rows), np.concatenate(los),
                             np.concatenate(his), ex[a:b], ey[a:b], edges, fill))
    return out


def _span_pixels(rows: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every pixel ``(x, y)`` of row spans ``[lo, hi]``."""
    n = np.maximum(hi - lo + 1, 0)
    total = int(n.sum())
    seg = np.repeat(np.arange(len(n)), n)
    start = np.cumsum(n) - n
    xs = lo[seg] + (np.arange(total) - start[seg])
    return xs.astype(np.int64), rows[seg].astype(np.int64)


def _outside_discs(d, hw, rows, los, his, pixels) -> tuple[np.ndarray, np.ndarray]:
    """Pixels of the given spans and pixels that are not in the discs at (0, 0) and at ``d`` (unique)."""
    radius = (len(hw) - 1) // 2
    xs_l, ys_l = [pixels[0]], [pixels[1]]
    for r, a, b in zip(rows, los, his, strict=True):
        px, py = _span_pixels(np.asarray(r), np.asarray(a), np.asarray(b))
        xs_l.append(px)
        ys_l.append(py)
    xs = np.concatenate(xs_l).astype(np.int64)
    ys = np.concatenate(ys_l).astype(np.int64)
    inside = np.zeros(xs.shape, dtype=bool)
    for cx, cy in ((0, 0), d):
        off = ys - cy
        near = np.abs(off) <= radius
        half = np.where(near, hw[np.clip(off + radius, 0, 2 * radius)], -1)
        inside |= near & (np.abs(xs - cx) <= half)
    if not xs.size:
        return xs, ys
    key = np.unique((ys[~inside] << 32) + (xs[~inside] + 2**31))
    return (key & 0xFFFFFFFF) - 2**31, key >> 32


def _attach_pixels(rows: np.ndarray, lo: np.ndarray, hi: np.ndarray, ex: np.ndarray,
                   ey: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Add exact pixels to per-row intervals; ``None`` when one would leave a gap (not an interval any more).

    Vectorised: per row, the distinct pixels left of ``lo`` must fill ``[lo - n, lo - 1]`` exactly (their
    minimum is ``lo - n``), those right of ``hi`` fill ``[hi + 1, hi + n]``; a pixel on an empty row is a gap.
    """
    if rows.size == 0:
        return None
    r = ey - int(rows[0])
    if (r < 0).any() or (r >= len(rows)).any():
        return None
    outside = (ex < lo[r]) | (ex > hi[r])
    if not outside.any():
        return lo, hi
    rr, xx = r[outside], ex[outside]
    key = np.unique(rr * (1 << 32) + (xx + (1 << 31)))
    rr = key >> 32
    xx = (key & 0xFFFFFFFF) - (1 << 31)
    a, b = lo[rr], hi[rr]
    if (a > b).any():
        return None
    n = len(lo)
    left = xx < a
    cnt_l = np.bincount(rr[left], minlength=n)
    cnt_r = np.bincount(rr[~left], minlength=n)
    lo = lo.copy()
    hi = hi.copy()
    if left.any():
        new_lo = np.full(n, 1 << 62, dtype=np.int64)
        np.minimum.at(new_lo, rr[left], xx[left])
        m = cnt_l > 0
        if not np.array_equal(new_lo[m], lo[m] - cnt_l[m]):
            return None
        lo[m] = new_lo[m]
    if (~left).any():
        new_hi = np.full(n, -(1 << 62), dtype=np.int64)
        np.maximum.at(new_hi, rr[~left], xx[~left])
        m = cnt_r > 0
        if not np.array_equal(new_hi[m], hi[m] + cnt_r[m]):
            return None
        hi[m] = new_hi[m]
    return lo, hi


def _row_hull(xs: np.ndarray, ys: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per distinct row of a pixel set: (row, min x, max x)."""
    if not xs.size:
        e = np.empty(0, np.int64)
        return e, e, e
    order = np.lexsort((xs, ys))
    ys_s, xs_s = ys[order], xs[order]
    start = np.concatenate([[0], np.flatnonzero(np.diff(ys_s)) + 1])
    end = np.concatenate([start[1:], [len(ys_s)]]) - 1
    return ys_s[start], xs_s[start], xs_s[end]


def _monotone_pieces(pts: np.ndarray, offs: np.ndarray, lanes: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split polylines into runs of segments monotone in y (a horizontal step joins either side).

    Consecutive pieces share their end vertex.  Returns ``(points, offsets, owner)``: the pieces one after the
    other, lane ``lanes[j]``'s pieces in order, ``owner[k]`` the lane of piece ``k``.
    """
    a = offs[lanes]
    n = offs[lanes + 1] - a
    vidx = concat_ranges(a, n)
    lane_v = np.repeat(lanes, n)
    y = pts[vidx, 1]
    s = np.sign(y[1:] - y[:-1])
    seg_ok = lane_v[1:] == lane_v[:-1]
    s = np.where(seg_ok, s, 0)
    first_seg = np.r_[True, ~seg_ok[:-1]]  # the first segment of each lane (or a lane boundary)
    pos = np.arange(len(s))
    last_nz = np.maximum.accumulate(np.where((s != 0) | first_seg, pos, -1))
    prev = np.zeros(len(s), dtype=s.dtype)
    prev[1:] = s[last_nz[:-1]]
    prev[first_seg] = 0
    cut_v = np.flatnonzero(seg_ok & (s != 0) & (prev != 0) & (s != prev))  # piece starts at vertex (position)
    lane_first = np.cumsum(n) - n
    lane_last = np.cumsum(n) - 1
    starts = np.sort(np.concatenate([lane_first, cut_v]))
    ends = np.sort(np.concatenate([cut_v, lane_last]))
    length = ends - starts + 1
    sel = concat_ranges(starts, length)
    return pts[vidx[sel]], np.concatenate([[0], np.cumsum(length)]), lane_v[starts]


@dataclass(frozen=True)
class LaneRaster:
    """A lane mask clipped to the image: rows ``y0 .. y0 + len(lo) - 1``.

    Either one interval per row (``lo``/``hi``, empty rows have ``lo > hi``) with ``bitmap=None``, or a bitmap
    (``bitmap[r, c]`` is pixel ``(x0 + c, y0 + r)``).  ``area`` is the number of pixels.  A bitmap raster may
    also carry its ``runs`` ``(row_start, lo, hi)``: row ``r``'s pixel runs are columns ``lo[i] .. hi[i]`` for
    ``i`` in ``row_start[r] .. row_start[r + 1] - 1`` (sorted, disjoint), which :func:`iou_matrices` reads
    instead of scanning the bitmap.
    """

    y0: int
    lo: np.ndarray | None
    hi: np.ndarray | None
    x0: int
    bitmap: np.ndarray | None
    area: int
    runs: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    @property
    def rows(self) -> int:
        return len(self.lo) if self.bitmap is None else self.bitmap.shape[0]

    def to_bitmap(self, size: tuple[int, int]) -> np.ndarray:
        """The full-image bool mask (for tests)."""
        out = np.zeros(size, dtype=bool)
        if self.bitmap is not None:
            h, w = self.bitmap.shape
            out[self.y0 : self.y0 + h, self.x0 : self.x0 + w] = self.bitmap
            return out
        for r, (a, b) in enumerate(zip(self.lo.tolist(), self.hi.tolist(), strict=True)):
            if a <= b:
                out[self.y0 + r, a : b + 1] = True
        return out

    def _bitmap_in(self, y0: int, x0: int, h: int, w: int) -> np.ndarray:
        """This mask cropped/padded to the window ``[y0, y0+h) x [x0, x0+w)``."""
        out = np.zeros((h, w), dtype=bool)
        if self.bitmap is not None:
            bh, bw = self.bitmap.shape
            ya, yb = max(y0, self.y0), min(y0 + h, self.y0 + bh)
            xa, xb = max(x0, self.x0), min(x0 + w, self.x0 + bw)
            if ya < yb and xa < xb:
                out[ya - y0 : yb - y0, xa - x0 : xb - x0] = self.bitmap[ya - self.y0 : yb - self.y0,
                                                                        xa - self.x0 : xb - self.x0]
            return out
        cols = np.arange(x0, x0 + w)
        ya, yb = max(y0, self.y0), min(y0 + h, self.y0 + len(self.lo))
        if ya < yb:
            lo = self.lo[ya - self.y0 : yb - self.y0, None]
            hi = self.hi[ya - self.y0 : yb - self.y0, None]
            out[ya - y0 : yb - y0] = (cols >= lo) & (cols <= hi)
        return out

    def _bbox(self) -> tuple[int, int, int, int]:
        if self.bitmap is not None:
            return self.y0, self.y0 + self.bitmap.shape[0], self.x0, self.x0 + self.bitmap.shape[1]
        ok = self.lo <= self.hi
        if not ok.any():
            return self.y0, self.y0, 0, 0
        return self.y0, self.y0 + len(self.lo), int(self.lo[ok].min()), int(self.hi[ok].max()) + 1


_EMPTY = LaneRaster(0, np.empty(0, np.int64), np.empty(0, np.int64), 0, None, 0)


def intersection_area(a: LaneRaster, b: LaneRaster) -> int:
    """Number of pixels in both masks."""
    if a.area == 0 or b.area == 0:
        return 0
    if a.bitmap is None and b.bitmap is None:
        ya, yb = max(a.y0, b.y0), min(a.y0 + len(a.lo), b.y0 + len(b.lo))
        if ya >= yb:
            return 0
        lo = np.maximum(a.lo[ya - a.y0 : yb - a.y0], b.lo[ya - b.y0 : yb - b.y0])
        hi = np.minimum(a.hi[ya - a.y0 : yb - a.y0], b.hi[ya - b.y0 : yb - b.y0])
        return int(np.maximum(hi - lo + 1, 0).sum())
    a0, a1, ax0, ax1 = a._bbox()
    b0, b1, bx0, bx1 = b._bbox()
    y0, y1, x0, x1 = max(a0, b0), min(a1, b1), max(ax0, bx0), min(ax1, bx1)
    if y0 >= y1 or x0 >= x1:
        return 0
    h, w = y1 - y0, x1 - x0
    return int(np.count_nonzero(a._bitmap_in(y0, x0, h, w) & b._bitmap_in(y0, x0, h, w)))


def raster_iou(a: LaneRaster, b: LaneRaster) -> float:
    """IoU as the C++ computes it: ``inter / (sum1 + sum2 - inter)`` in double (NaN when both are empty)."""
    inter = intersection_area(a, b)
    union = a.area + b.area - inter
    if union == 0:
        return math.nan
    return inter / union


def iou_matrix(gts: list[LaneRaster | None], preds: list[LaneRaster | None]) -> list[list[float]]:
    """IoU of every (annotation, detection) pair as :func:`raster_iou` computes it; ``None`` (a lane of fewer
    than 2 points) gives 0.  Interval rasters are compared all at once."""
    out = [[0.0] * len(preds) for _ in gts]
    gi = [i for i, a in enumerate(gts) if a is not None and a.bitmap is None and a.area]
    pi = [j for j, b in enumerate(preds) if b is not None and b.bitmap is None and b.area]
    if gi and pi:
        y0 = min(min(gts[i].y0 for i in gi), min(preds[j].y0 for j in pi))
        y1 = max(max(gts[i].y0 + len(gts[i].lo) for i in gi), max(preds[j].y0 + len(preds[j].lo) for j in pi))

        def stack(rs):
            lo = np.ones((len(rs), y1 - y0), dtype=np.int64)
            hi = np.zeros((len(rs), y1 - y0), dtype=np.int64)
            for k, r in enumerate(rs):
                lo[k, r.y0 - y0 : r.y0 - y0 + len(r.lo)] = r.lo
                hi[k, r.y0 - y0 : r.y0 - y0 + len(r.hi)] = r.hi
            return lo, hi

        glo, ghi = stack([gts[i] for i in gi])
        plo, phi = stack([preds[j] for j in pi])
        inter = np.maximum(np.minimum(ghi[:, None], phi[None]) - np.maximum(glo[:, None], plo[None]) + 1, 0)
        inter = inter.sum(axis=2)
        for a, i in enumerate(gi):
            for b, j in enumerate(pi):
                n = int(inter[a, b])
                out[i][j] = n / (gts[i].area + preds[j].area - n)
    for i, a in enumerate(gts):
        for j, b in enumerate(preds):
            if a is None or b is None:
                continue
            if a.bitmap is not None or b.bitmap is not None or a.area == 0 or b.area == 0:
                out[i][j] = raster_iou(a, b)
    return out


@dataclass(frozen=True)
class _Runs:
    """A lane of several spans on some rows, as its runs only (``_Runs.raster`` adds the bitmap): rows ``y0 ..
    y0 + rows - 1``, row ``r``'s runs ``lo[i] .. hi[i]`` for ``i`` in ``row_start[r] .. row_start[r + 1] - 1``."""

    y0: int
    rows: int
    area: int
    row_start: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    run_row: np.ndarray  # the row (from y0) of each run

    @staticmethod
    def of(y0: int, lo: np.ndarray, hi: np.ndarray, extra: np.ndarray, area: int) -> _Runs:
        """From one interval per row (rows ``y0 ..``, empty when ``lo > hi``) and the rows' further disjoint spans
        ``extra`` (``(row, lo, hi)``, absolute rows)."""
        ok = lo <= hi
        rows = np.concatenate([np.flatnonzero(ok), extra[:, 0] - y0])
        r_lo = np.concatenate([lo[ok], extra[:, 1]])
        r_hi = np.concatenate([hi[ok], extra[:, 2]])
        order = np.lexsort((r_lo, rows))
        rows, r_lo, r_hi = rows[order], r_lo[order], r_hi[order]
        n = len(lo)
        row_start = np.zeros(n + 1, np.int64)
        np.cumsum(np.bincount(rows, minlength=n), out=row_start[1:])
        return _Runs(y0, n, area, row_start, r_lo, r_hi, rows)

    @staticmethod
    def many(top: np.ndarray, first: np.ndarray, last: np.ndarray, lo: np.ndarray, hi: np.ndarray,
             spans: np.ndarray, span_first: np.ndarray, span_last: np.ndarray, area: np.ndarray) -> list[_Runs]:
        """:meth:`of` of several lanes at once (per lane, numpy's fixed cost was most of it: ~40 us a lane):
        lane ``k`` has rows ``top[k] ..``, one interval per row ``lo/hi[first[k]:last[k]]`` and further spans
        ``spans[span_first[k]:span_last[k]]`` (``(row, lo, hi)``, absolute rows).  The same runs as :meth:`of`
        (the lanes' runs sorted in one pass; each lane's arrays are views of the batch's)."""
        m = len(top)
        if not m:
            return []
        n = (last - first).astype(np.int64)
        ne = (span_last - span_first).astype(np.int64)

        p_idx = concat_ranges(first, n)
        p_lane = np.repeat(np.arange(m), n)
        keep = lo[p_idx] <= hi[p_idx]
        p_idx, p_lane = p_idx[keep], p_lane[keep]
        e_idx = concat_ranges(span_first, ne)
        e_lane = np.repeat(np.arange(m), ne)
        lane = np.concatenate([p_lane, e_lane])  # a lane's intervals before its spans, as in of()
        rows = np.concatenate([p_idx - first[p_lane], spans[e_idx, 0] - top[e_lane]]).astype(np.int64)
        r_lo = np.concatenate([lo[p_idx], spans[e_idx, 1]]).astype(np.int64)
        r_hi = np.concatenate([hi[p_idx], spans[e_idx, 2]]).astype(np.int64)
        order = np.lexsort((r_lo, rows, lane))
        lane, rows, r_lo, r_hi = lane[order], rows[order], r_lo[order], r_hi[order]
        row_off = np.zeros(m + 1, np.int64)
        np.cumsum(n, out=row_off[1:])
        counts = np.zeros(int(row_off[-1]) + 1, np.int64)
        np.cumsum(np.bincount(row_off[lane] + rows, minlength=int(row_off[-1])), out=counts[1:])
        out = []
        for t, a, b, ar in zip(top.tolist(), row_off[:-1].tolist(), row_off[1:].tolist(), area.tolist(),
                               strict=True):
            c = counts[a : b + 1]
            r0, r1 = int(c[0]), int(c[-1])
            out.append(_Runs(t, b - a, ar, c - r0, r_lo[r0:r1], r_hi[r0:r1], rows[r0:r1]))
        return out

    def raster(self) -> LaneRaster:
        """The bitmap raster (carrying these runs)."""
        x0 = int(self.lo.min())
        crop = np.zeros((self.rows, int(self.hi.max()) + 1 - x0), dtype=bool)
        from lanebench.evaluators import culane_raster_jit  # only reached from the kernels' path

        culane_raster_jit.fill_runs(crop, self.run_row, self.lo, self.hi, x0)
        return LaneRaster(self.y0, None, None, x0, crop, self.area, (self.row_start, self.lo, self.hi))


def _spans_kernel(jit: bool | None):
    mod = kernels("lanebench.evaluators.culane_raster_jit", jit)
    return None if mod is None else mod.span_intersections


def iou_matrices(blocks: Sequence[tuple[Sequence[LaneRaster | None], Sequence[LaneRaster | None]]], *,
                 jit: bool | None = None) -> list[list[list[float]]]:
    """:func:`iou_matrix` of many ``(annotations, detections)`` blocks (images) at once, the same values.

    ``jit``: count the intersections with the numba kernel :func:`.culane_raster_jit.span_intersections` (every
    pair of every block in one call; bitmap rasters as their runs) when numba can be imported (``None``;
    ``LANEBENCH_JIT=0`` turns it off), never (``False``: :func:`iou_matrix` per block), always (``True``).
    """
    if _spans_kernel(jit) is None:
        return [iou_matrix(list(g), list(p)) for g, p in blocks]
    out = []
    for (g, p), inter in zip(blocks, intersection_matrices(blocks, jit=jit), strict=True):
        m = [[0.0] * len(p) for _ in g]
        for i, a in enumerate(g):
            if a is None:
                continue
            for j, b in enumerate(p):
                if b is None:
                    continue
                n = int(inter[i, j])
                union = a.area + b.area - n
                # inter / (sum1 + sum2 - inter), NaN when both masks are empty (as raster_iou)
                m[i][j] = n / union if union else math.nan
        out.append(m)
    return out


def intersection_matrices(blocks: Sequence[tuple[Sequence[LaneRaster | None], Sequence[LaneRaster | None]]], *,
                          jit: bool | None = None) -> list[np.ndarray]:
    """Pixels in both masks for every (row lane, column lane) pair of each block: int64 (len(a), len(b)) per
    block (0 where a mask is ``None`` or empty), counted by :func:`.culane_raster_jit.span_intersections` in one
    call for all blocks (``jit`` as :func:`iou_matrices`; without numba, :func:`intersection_area` per pair)."""
    kernel = _spans_kernel(jit)
    if kernel is None:
        return [np.array([[intersection_area(a, b) if a is not None and b is not None else 0 for b in p] for a in g],
                         dtype=np.int64).reshape(len(g), len(p)) for g, p in blocks]
    index: dict[int, int] = {}
    rasters: list[LaneRaster] = []
    for g, p in blocks:
        for r in (*g, *p):
            if r is not None and r.area and id(r) not in index:
                index[id(r)] = len(rasters)
                rasters.append(r)
    pa: list[int] = []
    pb: list[int] = []
    where: list[tuple[int, list[int]]] = []  # per block: its first pair and its non-empty (i, j) cells
    for g, p in blocks:
        gi = [(i, index[id(a)]) for i, a in enumerate(g) if a is not None and a.area]
        pj = [(j, index[id(b)]) for j, b in enumerate(p) if b is not None and b.area]
        cells = []
        first = len(pa)
        for i, ra in gi:
            for j, rb in pj:
                pa.append(ra)
                pb.append(rb)
                cells.append(i * len(p) + j)
        where.append((first, cells))
    inter = np.zeros(0, np.int64)
    if pa:
        inter = RasterTable.from_rasters(rasters).intersections(np.array(pa, np.int64), np.array(pb, np.int64),
                                                                 kernel)
    out = []
    for (g, p), (first, cells) in zip(blocks, where, strict=True):
        m = np.zeros(len(g) * len(p), np.int64)
        m[cells] = inter[first : first + len(cells)]
        out.append(m.reshape(len(g), len(p)))
    return out


def _raster_spans(r: LaneRaster | _Runs) -> tuple[int, np.ndarray, np.ndarray, np.ndarray | None]:
    """A raster as ``(kind, lo, hi, row_start)``: kind 0, one span per row; kind 1, its runs (``row_start`` per
    row into ``lo``/``hi``)."""
    if isinstance(r, _Runs):
        return 1, r.lo, r.hi, r.row_start
    if r.bitmap is None:
        return 0, r.lo, r.hi, None
    if r.runs is not None:
        row_start, r_lo, r_hi = r.runs
        return 1, r_lo, r_hi, row_start
    # a bitmap as its runs, row by row (np.nonzero is row-major: runs sorted by row, then column)
    rows_n, cols_n = r.bitmap.shape
    pad = np.zeros((rows_n, cols_n + 2), np.int8)
    pad[:, 1:-1] = r.bitmap
    d = np.diff(pad, axis=1)
    rs, cs = np.nonzero(d == 1)
    _, ce = np.nonzero(d == -1)
    row_start = np.concatenate([[0], np.cumsum(np.bincount(rs, minlength=rows_n))]).astype(np.int64)
    return 1, cs.astype(np.int64) + r.x0, ce.astype(np.int64) + r.x0 - 1, row_start


@dataclass(frozen=True)
class RasterTable:
    """Many lane rasters in the flat arrays :func:`.culane_raster_jit.span_intersections` reads.

    Raster ``q`` covers rows ``y0[q] .. y0[q] + nrows[q] - 1`` and has ``area[q]`` pixels (0: empty, -1: no raster,
    a lane of fewer than 2 points, whose IoU with anything is 0).  ``kind[q] == 0``: row ``k``'s one span is
    ``lo[off[q] + k] .. hi[off[q] + k]`` (empty when ``lo > hi``); ``kind[q] == 1``: row ``k``'s spans are ``lo[i] ..
    hi[i]`` for ``i`` in ``row_start[off[q] + k] .. row_start[off[q] + k + 1] - 1``, sorted and disjoint.
    """

    kind: np.ndarray
    y0: np.ndarray
    nrows: np.ndarray
    off: np.ndarray
    area: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    row_start: np.ndarray

    def __len__(self) -> int:
        return len(self.kind)

    @staticmethod
    def from_rasters(rasters: Sequence[LaneRaster | _Runs | None]) -> RasterTable:
        """The table of ``rasters`` (``None``: no raster)."""
        n = len(rasters)
        kind = np.zeros(n, np.int64)
        y0 = np.zeros(n, np.int64)
        nrows = np.zeros(n, np.int64)
        off = np.zeros(n, np.int64)
        area = np.full(n, -1, np.int64)
        los: list[np.ndarray] = [np.zeros(0, np.int64)]
        his: list[np.ndarray] = [np.zeros(0, np.int64)]
        starts: list[np.ndarray] = [np.zeros(0, np.int64)]
        n_span = 0
        n_start = 0
        for q, r in enumerate(rasters):
            if r is None:
                continue
            area[q] = r.area
            if not r.area:
                continue
            y0[q] = r.y0
            nrows[q] = r.rows
            k, lo, hi, row_start = _raster_spans(r)
            kind[q] = k
            if k == 0:
                off[q] = n_span
            else:
                off[q] = n_start
                starts.append(n_span + row_start)
                n_start += len(row_start)
            los.append(lo)
            his.append(hi)
            n_span += len(lo)
        return RasterTable(kind, y0, nrows, off, area, np.concatenate(los).astype(np.int64, copy=False),
                           np.concatenate(his).astype(np.int64, copy=False), np.concatenate(starts))

    @staticmethod
    def concat(tables: Sequence[RasterTable]) -> RasterTable:
        """One table of the rasters of ``tables``, one after the other."""
        if len(tables) == 1:
            return tables[0]
        span_base = np.cumsum([0] + [len(t.lo) for t in tables])
        start_base = np.cumsum([0] + [len(t.row_start) for t in tables])
        off = [np.where(t.kind == 0, t.off + span_base[i], t.off + start_base[i]) for i, t in enumerate(tables)]
        return RasterTable(*(np.concatenate([getattr(t, f) for t in tables]) for f in ("kind", "y0", "nrows")),
                           np.concatenate(off), np.concatenate([t.area for t in tables]),
                           np.concatenate([t.lo for t in tables]), np.concatenate([t.hi for t in tables]),
                           np.concatenate([t.row_start + span_base[i] for i, t in enumerate(tables)]))

    def intersections(self, pa: np.ndarray, pb: np.ndarray, kernel=None) -> np.ndarray:
        """Pixels in both rasters of each pair ``(pa[p], pb[p])`` (rasters of positive area), by ``kernel``
        (:func:`.culane_raster_jit.span_intersections`, the default)."""
        if kernel is None:
            kernel = _spans_kernel(True)
        return kernel(self.kind, self.y0, self.nrows, self.off, self.lo, self.hi, self.row_start,
                      np.ascontiguousarray(pa, np.int64), np.ascontiguousarray(pb, np.int64))


def block_ious(table: RasterTable, blocks: Sequence[tuple[np.ndarray, np.ndarray]]
               ) -> list[tuple[tuple[float, ...], ...]]:
    """:func:`iou_matrices` of rasters in a :class:`RasterTable`: per block ``(rows, cols)`` (indices into the
    table of its annotations and its detections; -1: no raster), the IoU of every pair, the same values
    (``inter / (sum1 + sum2 - inter)``, NaN when both are empty, 0 when either has no raster), counted in one
    kernel call for all blocks."""
    values, shapes = block_iou_values(table, blocks)
    return iou_tuples(values, shapes)


def iou_tuples(values: np.ndarray, shapes: Sequence[tuple[int, int]]) -> list[tuple[tuple[float, ...], ...]]:
    """Row-major matrices one after the other (as :func:`block_iou_values` returns them) as tuples of rows."""
    flat = values.tolist()
    out = []
    pos = 0
    for a, b in shapes:
        out.append(tuple(tuple(flat[pos + i * b : pos + (i + 1) * b]) for i in range(a)))
        pos += a * b
    return out


def block_iou_values(table: RasterTable, blocks: Sequence[tuple[np.ndarray, np.ndarray]]
                     ) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """:func:`block_ious` as one float64 array (each block's matrix row-major, one after the other) and the
    blocks' shapes.  (Counted by the numba kernel: without numba an ``ImportError``; score
    :class:`LaneRaster` objects with :func:`iou_matrices` there, as the evaluators do.)"""
    gi = [np.asarray(g, np.int64) for g, _ in blocks]
    pj = [np.asarray(p, np.int64) for _, p in blocks]
    ng = np.fromiter((len(g) for g in gi), np.int64, len(gi))
    npd = np.fromiter((len(p) for p in pj), np.int64, len(pj))
    shapes = list(zip(ng.tolist(), npd.tolist(), strict=True))
    cells = ng * npd
    total = int(cells.sum())
    if not total:
        return np.zeros(0, np.float64), shapes
    cell_start = np.cumsum(cells) - cells
    blk = np.repeat(np.arange(len(blocks)), cells)
    local = np.arange(total) - cell_start[blk]
    npb = npd[blk]
    g_all = np.concatenate(gi)
    p_all = np.concatenate(pj)
    pa = g_all[(np.cumsum(ng) - ng)[blk] + local // npb]
    pb = p_all[(np.cumsum(npd) - npd)[blk] + local % npb]
    # a row of -1: no raster (as an area of -1)
    area = np.concatenate([table.area, [-1]])
    area_a = area[pa]
    area_b = area[pb]
    inter = np.zeros(total, np.int64)
    both = (area_a > 0) & (area_b > 0)
    if both.any():
        inter[both] = table.intersections(pa[both], pb[both])
    union = area_a + area_b - inter
    with np.errstate(invalid="ignore", divide="ignore"):
        iou = np.where(union != 0, inter / np.where(union != 0, union, 1), np.nan)
    iou[(area_a < 0) | (area_b < 0)] = 0.0
    return iou, shapes


class _Drawn:
    """:meth:`Rasteriser.draw_batch`'s results per lane before any :class:`LaneRaster` is made: rows of the
    kernels' output arrays (kept as they are), or raster objects (the other paths)."""

    def __init__(self, n: int) -> None:
        self.done = np.zeros(n, bool)
        self.chunk = np.full(n, -1, np.int64)  # -1: an object in `objects`; -2: empty; else index into `chunks`
        self.top = np.zeros(n, np.int64)
        self.first = np.zeros(n, np.int64)
        self.last = np.zeros(n, np.int64)
        self.area = np.zeros(n, np.int64)
        self.chunks: list[tuple[np.ndarray, np.ndarray]] = []
        self.objects: dict[int, LaneRaster | _Runs] = {}  # (_Runs: a bitmap made only if rasters() asks)

    def put_spans(self, lanes: np.ndarray, lo: np.ndarray, hi: np.ndarray, status: np.ndarray, top: np.ndarray,
                  first: np.ndarray, last: np.ndarray, area: np.ndarray) -> None:
        """A kernel's results for ``lanes``: status 0, rows ``top ..`` are ``lo[first:last]`` / ``hi[...]``; 2,
        empty; 1, not drawn (the lane stays undone)."""
        keep = status != 1
        sel = lanes[keep]
        empty = status[keep] == 2
        self.chunk[sel] = np.where(empty, -2, len(self.chunks))
        self.top[sel] = np.where(empty, 0, top[keep])
        self.first[sel] = np.where(empty, 0, first[keep])
        self.last[sel] = np.where(empty, 0, last[keep])
        self.area[sel] = np.where(empty, 0, area[keep])
        self.done[sel] = True
        self.chunks.append((lo, hi))

    def put(self, lane: int, raster: LaneRaster | _Runs) -> None:
        self.objects[lane] = raster
        self.chunk[lane] = -1
        self.done[lane] = True

    def rasters(self) -> list[LaneRaster]:
        out = []
        for i, (c, t, a, b, ar) in enumerate(zip(self.chunk.tolist(), self.top.tolist(), self.first.tolist(),
                                                 self.last.tolist(), self.area.tolist(), strict=True)):
            if c == -1:
                r = self.objects[i]
                out.append(r.raster() if isinstance(r, _Runs) else r)
            elif c == -2:
                out.append(_EMPTY)
            else:
                lo, hi = self.chunks[c]
                out.append(LaneRaster(t, lo[a:b], hi[a:b], 0, None, ar))
        return out

    def table(self) -> RasterTable:
        n = len(self.chunk)
        if self.objects:
            objs = RasterTable.from_rasters([self.objects.get(i) for i in range(n)])
        kind = np.zeros(n, np.int64)
        y0 = self.top.copy()
        nrows = self.last - self.first
        span_base = np.cumsum([0] + [len(c[0]) for c in self.chunks])
        ck = np.maximum(self.chunk, 0)
        off = np.where(self.chunk >= 0, span_base[ck] + self.first, 0) if self.chunks else np.zeros(n, np.int64)
        area = self.area.copy()
        los = [c[0] for c in self.chunks]
        his = [c[1] for c in self.chunks]
        row_start = np.zeros(0, np.int64)
        if self.objects:
            o = self.chunk == -1
            base = int(span_base[-1])
            kind[o] = objs.kind[o]
            y0[o] = objs.y0[o]
            nrows[o] = objs.nrows[o]
            area[o] = objs.area[o]
            off[o] = np.where(objs.kind[o] == 0, objs.off[o] + base, objs.off[o])
            los.append(objs.lo)
            his.append(objs.hi)
            row_start = objs.row_start + base
        e = np.zeros(0, np.int64)
        return RasterTable(kind, y0, nrows, off, area, np.concatenate([e, *los]).astype(np.int64, copy=False),
                           np.concatenate([e, *his]).astype(np.int64, copy=False), row_start)


class Rasteriser:
    """Draws integer-point polylines exactly as OpenCV 4.6 ``cv::line`` does, fast.

    One instance caches the per-direction templates; it is cheap to create and holds no state besides that
    cache (create one per evaluation or per worker).

    Parameters
    ----------
    size:
        ``(H, W)`` of the evaluation image.
    thickness:
        Lane width in pixels (the C++ ``-w``), > 1.
    jit:
        Draw monotone lanes with the numba kernels of :mod:`.culane_raster_jit` (the same rasters, several times
        faster): ``None`` (default) when numba can be imported, ``False`` never (the numpy path, the reference the
        kernels are tested against; also the default when the environment sets ``LANEBENCH_JIT=0``), ``True``
        always (ImportError without numba).
    """

    def __init__(self, size: tuple[int, int], thickness: int, *, jit: bool | None = None) -> None:
        if thickness < 2:
            raise ValueError(f"lane width must be at least 2 (thick-line drawing), got {thickness}")
        self.size = (int(size[0]), int(size[1]))
        self.thickness = int(thickness)
        self.radius = (thickness + 1) // 2
        self._hw = disc_half_widths(self.radius)
        self._templates: dict[tuple[int, int], _Template] = {}
        self._variants: dict[tuple[tuple[int, int], int], tuple] = {}
        self._capsules: dict[tuple[tuple[int, int], int], tuple] = {}
        self._outline_extra: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
        self._long: dict[str, list] = {}  # keys of long steps in each cache, dropped in bulk past _LONG_CACHE
        self._jit = jit
        self._jit_tables = None  # culane_raster_jit.shared_tables(thickness), on the first draw_batch with kernels

    @property
    def compiled(self) -> bool:
        """Whether :meth:`draw_batch` draws with the numba kernels (numba importable and not turned off)."""
        return self._kernels() is not None

    def _kernels(self):
        """The :mod:`.culane_raster_jit` module and this rasteriser's tables, or ``None`` for the numpy path (numba
        imported here, on first use, so importing the evaluators stays light)."""
        mod = kernels("lanebench.evaluators.culane_raster_jit", self._jit)
        if mod is None:
            return None
        if self._jit_tables is None:
            self._jit_tables = mod.shared_tables(self.thickness)
        return mod, self._jit_tables

    def _put(self, cache: dict, name: str, key, d: tuple[int, int], value) -> None:
        """Cache ``value``.  Steps of at most 7 px (a few hundred, reused all the time) stay; longer ones (one per
        two-point lane, mostly unique) are dropped in bulk past :data:`_LONG_CACHE`, so memory stays bounded
        however many lanes one rasteriser draws."""
        if max(abs(d[0]), abs(d[1])) > 7:
            keys = self._long.setdefault(name, [])
            if len(keys) >= _LONG_CACHE:
                for k in keys:
                    cache.pop(k, None)
                keys.clear()
            keys.append(key)
        cache[key] = value

    def templates(self, keys: list[tuple[int, int]]) -> list[_Template]:
        """:meth:`template` of many steps; the missing ones are made in one vectorised pass."""
        missing = [k for k in dict.fromkeys(keys) if k not in self._templates]
        made: dict[tuple[int, int], _Template] = {}
        if len(missing) > 4:
            for k, t in zip(missing, _make_templates(missing, self.thickness, self._hw), strict=True):
                made[k] = t
                self._put(self._templates, "templates", k, k, t)
        return [made[k] if k in made else self.template(k) for k in keys]

    def template(self, d: tuple[int, int]) -> _Template:
        t = self._templates.get(d)
        if t is None:
            t = _make_template(d, self.thickness, self._hw)
            self._put(self._templates, "templates", d, d, t)
        return t

    def variant(self, d: tuple[int, int], mask: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        """Segment ``(0, 0) -> d`` with only the outline edges in ``mask`` (bit i: edge i): its pixels outside
        the two end discs as per-row ``(row, lo, hi)``, and whether :meth:`_monotone_batch` may use it (one
        interval per row, extra rows on the discs' rows)."""
        key = (d, mask)
        v = self._variants.get(key)
        if v is not None:
            return v
        t = self.template(d)
        r = self.radius
        hw = self._hw
        ex = [t.edges[i][0] for i in range(len(t.edges)) if mask >> i & 1]
        ey = [t.edges[i][1] for i in range(len(t.edges)) if mask >> i & 1]
        px = np.concatenate(ex) if ex else np.empty(0, np.int64)
        py = np.concatenate(ey) if ey else np.empty(0, np.int64)
        fr, flo, fhi = t.fill
        rows = np.concatenate([np.arange(-r, r + 1), d[1] + np.arange(-r, r + 1), fr])
        los = np.concatenate([-hw, d[0] - hw, flo])
        his = np.concatenate([hw, d[0] + hw, fhi])
        y0 = int(min(rows.min(), py.min(initial=rows.min())))
        y1 = int(max(rows.max(), py.max(initial=rows.max())))
        _, _, convex = _rows_to_intervals(y0, y1 - y0 + 1, rows, los, his, (px, py))
        ox, oy = _outside_discs(d, hw, [fr], [flo], [fhi], (px, py))
        ok = convex and bool(np.all((np.abs(oy) <= r) | (np.abs(oy - d[1]) <= r)))
        v = (*_row_hull(ox, oy), ok)
        self._put(self._variants, "variants", key, d, v)
        return v

    def capsule(self, d: tuple[int, int], mask: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        """The whole segment ``(0, 0) -> d`` (both discs, the fill and the outline edges in ``mask``) as per-row
        ``(row, lo, hi)`` hulls, and whether it is one interval on every row (computed from the spans, without
        listing the pixels)."""
        key = (d, mask)
        v = self._capsules.get(key)
        if v is not None:
            return v
        t = self.template(d)
        r = self.radius
        hw = self._hw
        fr, flo, fhi = t.fill
        ex = [t.edges[i][0] for i in range(len(t.edges)) if mask >> i & 1]
        ey = [t.edges[i][1] for i in range(len(t.edges)) if mask >> i & 1]
        px = np.concatenate(ex) if ex else np.empty(0, np.int64)
        py = np.concatenate(ey) if ey else np.empty(0, np.int64)
        rows = np.concatenate([np.arange(-r, r + 1), d[1] + np.arange(-r, r + 1), fr, py])
        los = np.concatenate([-hw, d[0] - hw, flo, px])
        his = np.concatenate([hw, d[0] + hw, fhi, px])
        keep = los <= his
        rows, los, his = rows[keep], los[keep], his[keep]
        # one interval per row: sorted by (row, lo), no span starts beyond the reach of the ones before it
        order = np.lexsort((los, rows))
        rows, los, his = rows[order], los[order], his[order]
        first = np.r_[True, rows[1:] != rows[:-1]]
        big = np.int64(1) << 40
        reach = np.maximum.accumulate(his + (rows - rows[0]) * big) - (rows - rows[0]) * big
        convex = bool(np.all(first[1:] | (los[1:] <= reach[:-1] + 1)))
        starts = np.flatnonzero(first)
        ends = np.r_[starts[1:], len(rows)] - 1
        v = (rows[starts], los[starts], reach[ends], convex)
        self._put(self._capsules, "capsules", key, d, v)
        return v

    def draw(self, points: np.ndarray) -> LaneRaster:
        """The mask of the polyline through ``points`` (int array (N, 2), N >= 1, already ``cvRound``-ed)."""
        pts = np.asarray(points, dtype=np.int64)
        if len(pts) > 1:
            keep = np.ones(len(pts), dtype=bool)
            keep[1:] = np.any(pts[1:] != pts[:-1], axis=1)
            pts = pts[keep]
        if far_vertices(pts, self.size).any():
            # INT_MIN points (NaN spline) or absurd coordinates: OpenCV's own overflow behaviour, done slowly
            return self._from_bitmap(draw_polyline_reference(pts, self.size, self.thickness))
        if len(pts) == 1:
            pts = np.concatenate([pts, pts])
            d_all = np.zeros((0, 2), np.int64)
        else:
            d_all = pts[1:] - pts[:-1]
        if len(pts) == 2 and len(d_all) == 1:
            raster = self._single_segment(pts[0], pts[1])
            if raster is not None:
                return raster
        return self._draw_segments(pts, d_all)

    def _single_segment(self, p0: np.ndarray, p1: np.ndarray) -> LaneRaster | None:
        """One segment (a two-point lane): its discs, fill and clipped outline computed directly (no template),
        as one interval per row; ``None`` if the union is not one interval on some row."""
        h, w = self.size
        r = self.radius
        hw = self._hw
        a = (int(p0[0]), int(p0[1]))
        b = (int(p1[0]), int(p1[1]))
        quad = _quad(a, b, self.thickness)
        if quad is None:
            return None
        y_lo = min(a[1], b[1]) - r - 1
        y_hi = max(a[1], b[1]) + r + 1
        top, bot = max(y_lo, 0), min(y_hi, h - 1)
        if bot < top:
            return _EMPTY
        n = bot - top + 1
        big = 2**40
        lo3 = np.full((n, 3), big, dtype=np.int64)
        hi3 = np.full((n, 3), -big, dtype=np.int64)
        for col, (cx, cy) in enumerate((a, b)):
            rows = cy + np.arange(-r, r + 1)
            keep = (rows >= top) & (rows <= bot)
            lo3[rows[keep] - top, col] = np.maximum(cx - hw[keep], 0)
            hi3[rows[keep] - top, col] = np.minimum(cx + hw[keep], w - 1)
        fr, flo, fhi = _fill_convex_spans(quad, self.size)
        if fr.size:
            if fr.min() < top or fr.max() > bot or len(np.unique(fr)) != len(fr):
                return None
            lo3[fr - top, 2] = flo
            hi3[fr - top, 2] = fhi
        bad = lo3 > hi3
        lo3[bad] = big
        hi3[bad] = -big
        order = np.argsort(lo3, axis=1)
        los = np.take_along_axis(lo3, order, axis=1)
        his = np.take_along_axis(hi3, order, axis=1)
        reach = np.maximum.accumulate(his, axis=1)
        gap = (los[:, 1:] < big) & (los[:, 1:] > reach[:, :-1] + 1)
        if gap.any():
            return None
        out_lo = los[:, 0]
        out_hi = reach[:, -1]
        empty = out_lo >= big
        out_lo = np.where(empty, 1, out_lo)
        out_hi = np.where(empty, 0, out_hi)
        rows = np.arange(top, bot + 1)
        prev = quad[-1]
        xs_l, ys_l = [], []
        for q in quad:
            xs, ys = _line2(prev[0], prev[1], q[0], q[1], self.size)
            xs_l.append(xs)
            ys_l.append(ys)
            prev = q
        ex, ey = np.concatenate(xs_l), np.concatenate(ys_l)
        if ex.size:
            if ey.min() < top or ey.max() > bot:
                return None
            att = _attach_pixels(rows, out_lo, out_hi, ex, ey)
            if att is None:
                return None
            out_lo, out_hi = att
        ok = out_lo <= out_hi
        if not ok.any():
            return _EMPTY
        first, last = np.flatnonzero(ok)[[0, -1]]
        rows, out_lo, out_hi = rows[first : last + 1], out_lo[first : last + 1], out_hi[first : last + 1]
        return self._from_intervals(rows, out_lo, out_hi)

    def _quads(self, keys: list[tuple[int, int]]) -> tuple[np.ndarray, np.ndarray]:
        """Quadrilateral vertex offsets (16.16) of the step vectors ``keys`` and whether each has one."""
        quad = np.zeros((len(keys), 4, 2), dtype=np.int64)
        has_quad = np.zeros(len(keys), dtype=bool)
        for i, t in enumerate(self.templates(keys)):
            if t.quad is not None:
                quad[i] = np.asarray(t.quad, dtype=np.int64)
                has_quad[i] = True
        return quad, has_quad

    def draw_batch(self, points: np.ndarray, offsets: np.ndarray, *, deduplicated: bool = False,
                   flags: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> list[LaneRaster]:
        """:meth:`draw` for many polylines at once: lane ``i`` is ``points[offsets[i]:offsets[i + 1]]``.

        Lanes whose points are monotone in y (every interpolated CULane lane in practice) are drawn together,
        vectorised; the others one by one.  The rasters are the same as :meth:`draw`'s.  ``deduplicated``: the
        points have no consecutive repeats within a lane already (as :func:`lane_vertices` returns them);
        ``flags``: their :func:`lane_flags`, when known (as :func:`.culane_spline.spline_vertices` returns them).
        """
        return self._draw_all(points, offsets, deduplicated, flags).rasters()

    def draw_table(self, points: np.ndarray, offsets: np.ndarray,
                   flags: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> RasterTable:
        """:meth:`draw_batch`'s rasters (of deduplicated points) as one :class:`RasterTable`, without making a
        :class:`LaneRaster` per lane: what :func:`block_ious` scores."""
        return self._draw_all(points, offsets, True, flags).table()

    def _draw_all(self, points: np.ndarray, offsets: np.ndarray, deduplicated: bool,
                  flags: tuple[np.ndarray, np.ndarray, np.ndarray] | None) -> _Drawn:
        pts = np.asarray(points, dtype=np.int64)
        offsets = np.asarray(offsets, dtype=np.int64)
        n_l = len(offsets) - 1
        drawn = _Drawn(n_l)
        if n_l == 0:
            return drawn
        counts = np.diff(offsets)
        if (counts < 1).any():
            raise ValueError("every polyline needs at least one point")
        offs = offsets
        if not deduplicated:
            lane_of = np.repeat(np.arange(n_l), counts)
            key = (pts[:, 0] << 32) + (pts[:, 1] & 0xFFFFFFFF)
            keep = np.ones(len(pts), dtype=bool)
            keep[1:] = (key[1:] != key[:-1]) | (lane_of[1:] != lane_of[:-1])
            pts = pts[keep]
            counts = np.bincount(lane_of[keep], minlength=n_l)
            offs = np.concatenate([[0], np.cumsum(counts)])
            flags = None
        lane_far, lane_up, lane_down = lane_flags(pts, offs, self.size) if flags is None else flags
        fast = (counts >= 2) & ~lane_far & ~(lane_up & lane_down)
        kern = self._kernels() if (~lane_far).any() else None
        if kern is not None:
            # lanes of 3 or more points (two-point lanes are capsules) by the kernels; a lane they leave is drawn by
            # the capsule kernel below
            jl = np.flatnonzero(fast & (counts >= 3))
            tl = np.flatnonzero(fast & (counts == 2))
            if jl.size:
                self._jit_batch(kern, pts, offs, jl, drawn)
            if tl.size:
                h, w = self.size
                a, b = pts[offs[tl]], pts[offs[tl] + 1]
                drawn.put_spans(tl, *kern[0].single_segments(
                    *(np.ascontiguousarray(v, np.int64) for v in (a[:, 0], a[:, 1], b[:, 0], b[:, 1])),
                    self.thickness, self._hw, self.radius, w, h))
            # every lane the monotone kernels did not finish (zig-zags, long steps, several intervals on a row) as
            # the union of its segments' capsules, in one numba pass; far lanes keep the reference path
            rest = np.flatnonzero(~drawn.done & ~lane_far)
            if rest.size:
                self._capsule_batch(kern[0], pts, offs, rest, drawn)
        else:
            out: list[LaneRaster | None] = [None] * n_l
            lane_of = np.repeat(np.arange(n_l), counts)
            self._numpy_batch(pts, lane_of, offs, fast, lane_far, lane_up, lane_down, lane_of[1:] == lane_of[:-1],
                              out)
            for i, r in enumerate(out):
                if r is not None:
                    drawn.put(i, r)
        for i in np.flatnonzero(~drawn.done).tolist():
            drawn.put(i, self.draw(pts[offs[i] : offs[i + 1]]))
        return drawn

    def _jit_batch(self, kern, pts: np.ndarray, offs: np.ndarray, lanes: np.ndarray, drawn: _Drawn) -> None:
        """Monotone lanes ``lanes`` drawn by the numba kernels into ``drawn``; a lane they leave (long or zero
        step, union not one interval, ...) stays undone."""
        mod, tables = kern
        got, status, top, lo, hi, first, last, area = mod.monotone_lanes(
            self, tables, np.ascontiguousarray(pts[:, 0], np.int64), np.ascontiguousarray(pts[:, 1], np.int64),
            np.ascontiguousarray(offs[lanes], np.int64), np.ascontiguousarray(offs[lanes + 1], np.int64))
        drawn.put_spans(lanes[got], lo, hi, status, top, first, last, area)

    def _numpy_batch(self, pts, lane_of, offs, fast, lane_far, lane_up, lane_down, seg_ok, out: list) -> None:
        """:meth:`draw_batch` without the kernels: monotone lanes by :meth:`_monotone_batch`, zig-zag lanes of
        short steps as the union of their monotone pieces; the rest stays ``None`` for :meth:`draw`."""
        n_l = len(offs) - 1
        if fast.any():
            for i, r in self._monotone_batch(pts, lane_of, offs, fast).items():
                out[i] = r
        # (only lanes of short steps, like every interpolated lane: long steps are mostly unique, and their
        # disc-relative templates cost more than painting the lane; draw() does that)
        x, y = pts[:, 0], pts[:, 1]
        step = np.maximum(np.abs(np.diff(x)), np.abs(np.diff(y))) * seg_ok
        lane_step = np.zeros(n_l, dtype=np.int64)
        np.maximum.at(lane_step, lane_of[1:], step)
        zig = ~lane_far & lane_up & lane_down & (lane_step <= 7)
        if zig.any():
            # a lane that goes up and down: the union of its monotone pieces (consecutive runs of segments that
            # share their end vertices), drawn in one batch; cv::line draws segment by segment, so the lane's
            # mask is exactly the union of the pieces' masks
            zl = np.flatnonzero(zig)
            z_pts, z_off, owner = _monotone_pieces(pts, offs, zl)
            pieces = self.draw_batch(z_pts, z_off, deduplicated=True)
            cut = np.flatnonzero(np.diff(owner)) + 1
            for grp in np.split(np.arange(len(owner)), cut):
                out[int(owner[grp[0]])] = self._union([pieces[k] for k in grp.tolist()])

    def _capsule_batch(self, mod, pts: np.ndarray, offs: np.ndarray, lanes: np.ndarray, drawn: _Drawn) -> None:
        """Lanes ``lanes`` drawn by :func:`.culane_raster_jit.capsule_lanes` into ``drawn`` (a lane it leaves,
        status 1, stays undone, for :meth:`draw`)."""
        h, w = self.size
        n = offs[lanes + 1] - offs[lanes]
        idx = concat_ranges(offs[lanes], n)
        lo, hi, status, top, first, last, area, spans, span_start = mod.capsule_lanes(
            np.ascontiguousarray(pts[idx, 0], np.int64), np.ascontiguousarray(pts[idx, 1], np.int64),
            np.concatenate([[0], np.cumsum(n)]).astype(np.int64), self.thickness, self._hw, self.radius, w, h)
        multi = status == 3
        drawn.put_spans(lanes[~multi], lo, hi, status[~multi], top[~multi], first[~multi], last[~multi],
                        area[~multi])
        ks = np.flatnonzero(multi)
        for k, runs in zip(ks.tolist(), _Runs.many(top[ks], first[ks], last[ks], lo, hi, spans, span_start[ks],
                                                   span_start[ks + 1], area[ks]), strict=True):
            drawn.put(int(lanes[k]), runs)

    def _union(self, rasters: list[LaneRaster]) -> LaneRaster:
        """The union of lane rasters: one interval per row where the pieces' intervals touch, else a bitmap."""
        rs = [r for r in rasters if r.area]
        if not rs:
            return _EMPTY
        if len(rs) == 1:
            return rs[0]
        y0 = min(r.y0 for r in rs)
        y1 = max(r.y0 + r.rows for r in rs)
        if all(r.bitmap is None for r in rs):
            big = np.int64(1) << 40
            n = y1 - y0
            lo = np.full((len(rs), n), big, dtype=np.int64)
            hi = np.full((len(rs), n), -big, dtype=np.int64)
            for k, r in enumerate(rs):
                a = r.y0 - y0
                ok = r.lo <= r.hi
                lo[k, a : a + len(r.lo)] = np.where(ok, r.lo, big)
                hi[k, a : a + len(r.hi)] = np.where(ok, r.hi, -big)
            order = np.argsort(lo, axis=0, kind="stable")
            lo = np.take_along_axis(lo, order, axis=0)
            hi = np.take_along_axis(hi, order, axis=0)
            reach = np.maximum.accumulate(hi, axis=0)
            gap = (lo[1:] < big) & (lo[1:] > reach[:-1] + 1)
            if not gap.any():
                u_lo, u_hi = lo[0], reach[-1]
                empty = u_lo >= big
                u_lo = np.where(empty, 1, u_lo)
                u_hi = np.where(empty, 0, u_hi)
                return LaneRaster(y0, u_lo, u_hi, 0, None, int(np.maximum(u_hi - u_lo + 1, 0).sum()))
        boxes = [r._bbox() for r in rs]
        x0 = min(b[2] for b in boxes)
        x1 = max(b[3] for b in boxes)
        crop = np.zeros((y1 - y0, x1 - x0), dtype=bool)
        for r in rs:
            crop |= r._bitmap_in(y0, x0, y1 - y0, x1 - x0)
        return self._bitmap_raster(y0, x0, crop)

    def _monotone_batch(self, pts, lane_of, offs, fast) -> dict[int, LaneRaster]:
        """Rasters of monotone-in-y lanes, all at once; a lane it cannot finish is left out (drawn by draw()).

        Why one interval per row is exact here: every segment's pixels (its "capsule": the end discs, the
        filled quadrilateral and its outline) form one interval per row (checked per template) on the rows of its
        end discs only; along a monotone path the capsules that reach a row are consecutive and two consecutive
        ones share a disc on that row, so the union is one interval per row.  Its ends are the extremes of the
        discs (a min-plus pass of each vertex row's x range with the disc's half-widths) and of the few pixels of
        each capsule outside its discs (from the cached template of the step).  Outlines that OpenCV clips at the
        image border are computed exactly and attached when they touch the interval.
        """
        h, w = self.size
        r = self.radius
        hw = self._hw
        lanes = np.flatnonzero(fast)
        if len(lanes) == len(fast):
            v, vp = pts, lane_of
        else:
            sel_v = fast[lane_of]
            v = pts[sel_v]
            pos = np.zeros(len(fast), dtype=np.int64)
            pos[lanes] = np.arange(len(lanes))
            vp = pos[lane_of[sel_v]]
        x, y = np.ascontiguousarray(v[:, 0]), np.ascontiguousarray(v[:, 1])  # free for Fortran-ordered input
        # segments and their step vectors, coded as small integers
        same = vp[1:] == vp[:-1]
        seg = np.flatnonzero(same)
        sx, sy = x[:-1][same], y[:-1][same]
        sdx, sdy = x[1:][same] - sx, y[1:][same] - sy
        sl = vp[seg]
        # steps of at most 7 px (nearly all) are coded on a 17 x 17 grid; the few longer ones (two-point lanes)
        # are numbered after them
        small = (np.abs(sdx) <= 7) & (np.abs(sdy) <= 7)
        code = np.where(small, (sdx + 8) * 17 + (sdy + 8), 0)
        present = np.flatnonzero(np.bincount(code[small], minlength=289))
        remap = np.zeros(289, dtype=np.int64)
        remap[present] = np.arange(len(present))
        dk = remap[code]
        keys = [(int(c // 17) - 8, int(c % 17) - 8) for c in present]
        if not small.all():
            large = np.flatnonzero(~small)
            dkey = (sdx[large] << 32) + (sdy[large] & 0xFFFFFFFF)
            ukey, inv_l = np.unique(dkey, return_inverse=True)
            udx = ukey >> 32
            udy = ((ukey & 0xFFFFFFFF) ^ 0x80000000) - 0x80000000
            dk[large] = len(keys) + inv_l
            keys += list(zip(udx.tolist(), udy.tolist(), strict=True))
        quad_off, has_quad = self._quads(keys)
        block = np.concatenate([[0], np.cumsum(offs[lanes + 1] - offs[lanes])])
        # a one-segment lane (two points) is its capsule alone: its per-row hull is used directly (its step is
        # usually long and unique, so the disc-relative template of the monotone argument is not built for it)
        single = (np.diff(block) == 2)[sl]
        multi_key = np.zeros(len(keys), dtype=bool)
        multi_key[dk[~single]] = True
        full_ok = np.ones(len(keys), dtype=bool)
        full_ext = np.zeros(len(keys), dtype=bool)
        for i_k in np.flatnonzero(multi_key).tolist():
            f_ = self.variant(keys[i_k], 15)
            full_ok[i_k] = f_[3]
            full_ext[i_k] = f_[0].size > 0
        full_ok = full_ok[dk]
        y_first = y[block[:-1]]
        y_last = y[block[1:] - 1]
        ymin = np.minimum(y_first, y_last)
        ymax = np.maximum(y_first, y_last)
        nrows = ymax - ymin + 1 + 2 * r
        out_off = np.concatenate([[0], np.cumsum(nrows)])
        total = int(out_off[-1])
        # vertex rows: runs of equal y inside a lane (monotone, so a row's vertices are consecutive)
        brk = np.ones(len(v), dtype=bool)
        brk[1:] = (y[1:] != y[:-1]) | (vp[1:] != vp[:-1])
        g = np.flatnonzero(brk)
        gx0 = np.minimum.reduceat(x, g)
        gx1 = np.maximum.reduceat(x, g)
        gl = vp[g]
        # int32 is plenty here (|x| <= 8 * w + 64) and halves the memory traffic of the pass
        big = 2**30
        g_lo = np.full(total + 2 * r, big, dtype=np.int32)
        g_hi = np.full(total + 2 * r, -big, dtype=np.int32)
        at = 2 * r + out_off[gl] + (y[g] - ymin[gl])
        g_lo[at] = gx0
        g_hi[at] = gx1
        # the disc is symmetric: offsets o and -o share their half-width
        lo = g_lo[r : r + total] - np.int32(hw[r])
        hi = g_hi[r : r + total] + np.int32(hw[r])
        tmp = np.empty(total, dtype=np.int32)
        for o in range(1, r + 1):
            c = np.int32(hw[o + r])
            np.minimum(g_lo[r - o : r - o + total], g_lo[r + o : r + o + total], out=tmp)
            tmp -= c
            np.minimum(lo, tmp, out=lo)
            np.maximum(g_hi[r - o : r - o + total], g_hi[r + o : r + o + total], out=tmp)
            tmp += c
            np.maximum(hi, tmp, out=hi)
        lo = lo.astype(np.int64)
        hi = hi.astype(np.int64)
        # segments whose quadrilateral may leave the image: OpenCV clips the outline edges that cross the border
        m = r + 2 + 8  # steps are at most 7 px here, or the quad test below decides anyway
        near = np.flatnonzero((sx < m) | (sx > w - 1 - m) | (sy < m) | (sy > h - 1 - m)
                              | (np.abs(sdx) > 7) | (np.abs(sdy) > 7))
        near = near[has_quad[dk[near]]]
        sp_near = np.stack([sx[near], sy[near]], axis=1)
        q = quad_off[dk[near]] + (sp_near << XY_SHIFT)[:, None, :]
        qx, qy = q[..., 0], q[..., 1]
        code = ((qx < 0) * 1 + (qx > (w << XY_SHIFT) - 1) * 2 + (qy < 0) * 4 + (qy > (h << XY_SHIFT) - 1) * 8)
        c_prev = np.roll(code, 1, axis=1)  # edge i joins vertex i - 1 and vertex i
        e_inside = (code == 0) & (c_prev == 0)
        e_cross = ~e_inside & ((code & c_prev) == 0)  # else the edge is outside: clipLine rejects it
        mask = np.full(len(dk), 15, dtype=np.int64)
        mask[near] = (e_inside * (1 << np.arange(4))[None, :]).sum(axis=1)
        lane_row0 = ymin - r
        # extra pixels of each step's capsule (the edges drawn from the template), as per-row extremes; only
        # segments with a partial outline or a step whose full capsule has pixels outside its discs matter
        lane_ok = np.ones(len(lanes), dtype=bool)
        bad_full = ~full_ok & (mask == 15)
        if bad_full.any():
            lane_ok[np.unique(sl[bad_full])] = False
        cand = np.flatnonzero(((mask != 15) | full_ext[dk]) & ~single)
        group = dk[cand] * 16 + mask[cand]
        order = cand[np.argsort(group, kind="stable")]
        gs = dk[order] * 16 + mask[order]
        cut = np.flatnonzero(np.diff(gs)) + 1
        slow: list[int] = []  # border segments whose partial template is not one interval per row
        for part in np.split(order, cut):
            if not part.size:
                continue
            kk = int(dk[part[0]])
            rows_rel, e_lo, e_hi, ok = self.variant(keys[kk], int(mask[part[0]]))
            if not ok:
                if mask[part[0]] == 15:
                    lane_ok[np.unique(sl[part])] = False
                else:
                    slow.extend(part.tolist())
                continue
            if not rows_rel.size:
                continue
            pl = sl[part]
            ridx = (out_off[pl] - lane_row0[pl] + sy[part])[:, None] + rows_rel[None, :]
            np.minimum.at(lo, ridx.ravel(), (sx[part][:, None] + e_lo[None, :]).ravel())
            np.maximum.at(hi, ridx.ravel(), (sx[part][:, None] + e_hi[None, :]).ravel())
        one = np.flatnonzero(single)
        if one.size:
            caps = [self.capsule(keys[k], m_) for k, m_ in zip(dk[one].tolist(), mask[one].tolist(), strict=True)]
            convex = np.array([c_[3] for c_ in caps], dtype=bool)
            for s_ in one[~convex].tolist():
                if mask[s_] == 15:
                    lane_ok[sl[s_]] = False
                else:
                    slow.append(s_)
            good = [c_ for c_, ok_ in zip(caps, convex.tolist(), strict=True) if ok_]
            if good:
                s1 = one[convex]
                n_rows = np.array([len(c_[0]) for c_ in good], dtype=np.int64)
                c1 = sl[s1]
                base = np.repeat(out_off[c1] - lane_row0[c1] + sy[s1], n_rows)
                xb = np.repeat(sx[s1], n_rows)
                ridx = base + np.concatenate([c_[0] for c_ in good])
                np.minimum.at(lo, ridx, xb + np.concatenate([c_[1] for c_ in good]))
                np.maximum.at(hi, ridx, xb + np.concatenate([c_[2] for c_ in good]))
        extra_by_lane: dict[int, list[int]] = {}
        ex = ey = px_seg = np.empty(0, np.int64)
        si, ei_ = np.nonzero(e_cross)
        if si.size:
            a_pts = q[si, (ei_ - 1) % 4]
            b_pts = q[si, ei_]
            # edges 1 and 3 cross the segment at an end point: their pixels more than 3 steps from both ends are
            # within 12.8 px of that point, inside its disc, so only the ends are computed
            ex, ey, idx = _line2_batch(a_pts[:, 0], a_pts[:, 1], b_pts[:, 0], b_pts[:, 1], self.size,
                                       with_index=True, ends_only=(ei_ % 2 == 1), keep_ends=4)
            px_seg = near[si[idx]]
        for s_ in slow:
            # the whole clipped capsule of this segment, exactly: discs, fill, template edges, crossing edges
            t = self.template(keys[int(dk[s_])])
            x0, y0, c = int(sx[s_]), int(sy[s_]), int(sl[s_])
            rows = t.span_rows + y0
            a_ = np.maximum(t.span_lo + x0, 0)
            b_ = np.minimum(t.span_hi + x0, w - 1)
            keep = (rows >= 0) & (rows < h) & (a_ <= b_)
            cx_, cy_ = _span_pixels(rows[keep], a_[keep], b_[keep])
            parts_x, parts_y = [cx_], [cy_]
            for i_e in range(4):
                if mask[s_] >> i_e & 1:
                    parts_x.append(t.edges[i_e][0] + x0)
                    parts_y.append(t.edges[i_e][1] + y0)
            own = px_seg == s_
            parts_x.append(ex[own])
            parts_y.append(ey[own])
            px_all, py_all = np.concatenate(parts_x), np.concatenate(parts_y)
            in_img = (px_all >= 0) & (px_all < w) & (py_all >= 0) & (py_all < h)
            key = np.unique((py_all[in_img] << 32) + px_all[in_img])
            if not key.size:
                continue
            ry, rx = key >> 32, key & 0xFFFFFFFF
            r_rows, r_lo, r_hi = _row_hull(rx, ry)
            n_px = np.bincount(ry - r_rows[0])[r_rows - r_rows[0]]
            e_y = y0 + int(sdy[s_])
            rows_ok = bool(single[s_]) or bool(np.all((np.abs(r_rows - y0) <= r) | (np.abs(r_rows - e_y) <= r)))
            if not (rows_ok and np.all(n_px == r_hi - r_lo + 1)):
                lane_ok[c] = False  # not one interval per row: the one-lane path
                continue
            ridx_s = out_off[c] + (r_rows - lane_row0[c])
            np.minimum.at(lo, ridx_s, r_lo)
            np.maximum.at(hi, ridx_s, r_hi)
        if ex.size:
            el = sl[px_seg]
            ridx = out_off[el] + (ey - lane_row0[el])
            outside = (ex < np.maximum(lo[ridx], 0)) | (ex > np.minimum(hi[ridx], w - 1))
            for i in np.flatnonzero(outside).tolist():
                extra_by_lane.setdefault(int(el[i]), []).append(i)
        res: dict[int, LaneRaster] = {}
        np.maximum(lo, 0, out=lo)
        np.minimum(hi, w - 1, out=hi)
        # first output row of each lane inside the image (a lane wholly above the image: none)
        ra = np.minimum(out_off[:-1] + np.maximum(0, -lane_row0), out_off[1:])
        rb = np.minimum(out_off[1:], out_off[:-1] + (h - lane_row0))
        width = np.maximum(hi - lo + 1, 0)
        csum = np.concatenate([[0], np.cumsum(width)])
        area = csum[np.maximum(rb, ra)] - csum[ra]
        top_row = lane_row0 + (ra - out_off[:-1])
        for c, (a_, b_, t_, ar) in enumerate(zip(ra.tolist(), rb.tolist(), top_row.tolist(), area.tolist(),
                                                  strict=True)):
            if not lane_ok[c]:
                continue
            extra = extra_by_lane.get(c)
            if b_ <= a_ or (ar == 0 and not extra):
                res[int(lanes[c])] = _EMPTY
                continue
            if extra:
                e = np.asarray(extra)
                att = _attach_pixels(np.arange(t_, t_ + b_ - a_), lo[a_:b_], hi[a_:b_], ex[e], ey[e])
                if att is None:
                    continue  # not one interval per row: drawn by the one-lane path
                res[int(lanes[c])] = self._from_intervals(np.arange(t_, t_ + b_ - a_), *att)
                continue
            res[int(lanes[c])] = LaneRaster(t_, lo[a_:b_], hi[a_:b_], 0, None, ar)
        return res

    def _draw_segments(self, pts: np.ndarray, d_all: np.ndarray) -> LaneRaster:
        h, w = self.size
        n_seg = len(d_all)
        if n_seg == 0:
            # one point: the circle only
            return self._single_disc(int(pts[0, 0]), int(pts[0, 1]))
        dys = d_all[:, 1]
        if (dys >= 0).all() or (dys <= 0).all():
            got = self._monotone_batch(pts, np.zeros(len(pts), dtype=np.int64), np.array([0, len(pts)]),
                                       np.array([True]))
            if 0 in got:
                return got[0]
        # the distinct steps (a long lane of random points has one segment per sample, but far fewer steps)
        code = (d_all[:, 0] << 32) + (d_all[:, 1] & 0xFFFFFFFF)
        ukey, inv = np.unique(code, return_inverse=True)
        ukeys = list(zip((ukey >> 32).tolist(), (((ukey & 0xFFFFFFFF) ^ 0x80000000) - 0x80000000).tolist(),
                         strict=True))
        temps = self.templates(ukeys)
        starts = pts[:-1]
        # which segments have a quadrilateral vertex outside the (16.16) image box: their outline is clipped
        margin = self.radius + 1
        near = (
            (np.minimum(starts[:, 0], pts[1:, 0]) < margin)
            | (np.maximum(starts[:, 0], pts[1:, 0]) > w - 1 - margin)
            | (np.minimum(starts[:, 1], pts[1:, 1]) < margin)
            | (np.maximum(starts[:, 1], pts[1:, 1]) > h - 1 - margin)
        )
        clipped_outline = np.zeros(n_seg, dtype=bool)
        border_idx = np.flatnonzero(near)
        edge_px: list[tuple[np.ndarray, np.ndarray]] = []
        if border_idx.size:
            quad_u = np.array([t.quad or ((0, 0),) * 4 for t in temps], dtype=np.int64)
            has_u = np.array([t.quad is not None for t in temps], dtype=bool)
            for a in range(0, len(border_idx), _CHUNK_SEGMENTS):
                bi = border_idx[a : a + _CHUNK_SEGMENTS]
                quads = quad_u[inv[bi]] + (starts[bi] << XY_SHIFT)[:, None, :]
                qx, qy = quads[..., 0], quads[..., 1]
                inside = ((qx >= 0) & (qx <= (w << XY_SHIFT) - 1) & (qy >= 0)
                          & (qy <= (h << XY_SHIFT) - 1)).all(axis=1)
                sel = has_u[inv[bi]] & ~inside
                if sel.any():
                    clipped_outline[bi[sel]] = True
                    q = quads[sel]
                    # edges v3->v0, v0->v1, v1->v2, v2->v3 of every affected quadrilateral
                    prev = np.roll(q, 1, axis=1)
                    edge_px.append(_line2_batch(prev[..., 0].ravel(), prev[..., 1].ravel(), q[..., 0].ravel(),
                                                q[..., 1].ravel(), self.size))
        return self._paint_segments(pts, starts, inv, ukeys, temps, clipped_outline, edge_px)

    def _paint_segments(self, pts, starts, inv, keys, temps, clipped_outline, edge_px) -> LaneRaster:
        """Any path: paint every primitive's spans into a cropped bitmap (difference array per row).

        Segments are taken step by step and in chunks of at most :data:`_CHUNK_SEGMENTS`, so the memory is the
        crop (at most the image) plus a bounded buffer, whatever the number of points."""
        h, w = self.size
        r = self.radius
        y0 = max(int(pts[:, 1].min()) - r - 1, 0)
        y1 = min(int(pts[:, 1].max()) + r + 1, h - 1)
        x0 = max(int(pts[:, 0].min()) - r - 1, 0)
        x1 = min(int(pts[:, 0].max()) + r + 1, w - 1)
        if y1 < y0 or x1 < x0:
            return _EMPTY
        hh, ww = y1 - y0 + 1, x1 - x0 + 1
        size = hh * (ww + 1)
        diff = np.zeros(size, dtype=np.int64)
        crop_px = np.zeros((hh, ww), dtype=bool)

        def put_spans(rows, lo, hi):
            lo = np.maximum(lo, x0)
            hi = np.minimum(hi, x1)
            ok = (rows >= y0) & (rows <= y1) & (lo <= hi)
            base = (rows[ok] - y0) * (ww + 1)
            diff[:] += np.bincount(base + (lo[ok] - x0), minlength=size)
            diff[:] -= np.bincount(base + (hi[ok] - x0 + 1), minlength=size)

        def put_pixels(px, py):
            ok = (px >= x0) & (px <= x1) & (py >= y0) & (py <= y1)
            crop_px[py[ok] - y0, px[ok] - x0] = True

        for ex, ey in edge_px:
            put_pixels(ex, ey)
        # the circles: one per vertex (each segment draws both of its ends; the union is one per vertex)
        disc_r = np.arange(-r, r + 1)
        hw = self._hw
        per_v = max(1, _CHUNK_SPANS // len(disc_r))
        for a in range(0, len(pts), per_v):
            v = pts[a : a + per_v]
            put_spans((v[:, 1:2] + disc_r[None, :]).ravel(), (v[:, 0:1] - hw[None, :]).ravel(),
                      (v[:, 0:1] + hw[None, :]).ravel())
        order = np.argsort(inv, kind="stable")
        cut = np.flatnonzero(np.diff(inv[order])) + 1
        buf_r, buf_lo, buf_hi, n_buf = [], [], [], 0
        for grp in np.split(order, cut):
            t = temps[int(inv[grp[0]])]
            f_rows, f_lo, f_hi = t.fill
            per = len(f_rows)
            step = max(1, _CHUNK_SPANS // max(per, 1))
            for a in range(0, len(grp), step):
                sel = grp[a : a + step]
                sx = starts[sel, 0][:, None]
                sy = starts[sel, 1][:, None]
                buf_r.append((sy + f_rows[None, :]).ravel())
                buf_lo.append((sx + f_lo[None, :]).ravel())
                buf_hi.append((sx + f_hi[None, :]).ravel())
                n_buf += len(sel) * per
                own = sel[~clipped_outline[sel]]
                if own.size and t.out_x.size:
                    ox, oy = self._outline_outside(keys[int(inv[grp[0]])], t)
                    if ox.size:
                        put_pixels((starts[own, 0][:, None] + ox[None, :]).ravel(),
                                   (starts[own, 1][:, None] + oy[None, :]).ravel())
                if n_buf >= _CHUNK_SPANS:
                    put_spans(np.concatenate(buf_r), np.concatenate(buf_lo), np.concatenate(buf_hi))
                    buf_r, buf_lo, buf_hi, n_buf = [], [], [], 0
        if n_buf:
            put_spans(np.concatenate(buf_r), np.concatenate(buf_lo), np.concatenate(buf_hi))
        crop = np.cumsum(diff.reshape(hh, ww + 1), axis=1)[:, :ww] > 0
        crop |= crop_px
        ys = np.flatnonzero(crop.any(axis=1))
        if ys.size == 0:
            return _EMPTY
        xs = np.flatnonzero(crop.any(axis=0))
        crop = crop[ys[0] : ys[-1] + 1, xs[0] : xs[-1] + 1]
        return self._bitmap_raster(y0 + int(ys[0]), x0 + int(xs[0]), crop)

    def _outline_outside(self, d: tuple[int, int], t: _Template) -> tuple[np.ndarray, np.ndarray]:
        """The outline pixels of the template of step ``d`` not already inside its discs or its fill (only those
        need painting: the spans are painted anyway)."""
        got = self._outline_extra.get(d)
        if got is not None:
            return got
        r = self.radius
        hw = self._hw
        px, py = t.out_x, t.out_y
        dx, dy = d
        inside = np.zeros(px.shape, dtype=bool)
        for cx, cy in ((0, 0), (dx, dy)):
            o = py - cy
            near = np.abs(o) <= r
            inside |= near & (np.abs(px - cx) <= hw[np.clip(o + r, 0, 2 * r)])
        fr, flo, fhi = t.fill
        if fr.size:
            order = np.argsort(fr, kind="stable")
            k = np.clip(np.searchsorted(fr[order], py), 0, len(fr) - 1)
            j = order[k]
            inside |= (fr[j] == py) & (flo[j] <= px) & (px <= fhi[j])
        res = (px[~inside], py[~inside])
        self._put(self._outline_extra, "outline", d, d, res)
        return res

    def _single_disc(self, cx: int, cy: int) -> LaneRaster:
        h, w = self.size
        r = self.radius
        rows = cy + np.arange(-r, r + 1)
        lo = np.maximum(cx - self._hw, 0)
        hi = np.minimum(cx + self._hw, w - 1)
        keep = (rows >= 0) & (rows < h)
        return self._from_intervals(rows[keep], lo[keep], hi[keep])

    def _from_intervals(self, rows: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> LaneRaster:
        """Rows must be consecutive and increasing."""
        if rows.size == 0:
            return _EMPTY
        area = int(np.maximum(hi - lo + 1, 0).sum())
        if area == 0:
            return _EMPTY
        return LaneRaster(int(rows[0]), lo, hi, 0, None, area)

    def _from_bitmap(self, full: np.ndarray) -> LaneRaster:
        ys = np.flatnonzero(full.any(axis=1))
        if ys.size == 0:
            return _EMPTY
        xs = np.flatnonzero(full.any(axis=0))
        crop = full[ys[0] : ys[-1] + 1, xs[0] : xs[-1] + 1]
        return self._bitmap_raster(int(ys[0]), int(xs[0]), crop)

    def _bitmap_raster(self, y0: int, x0: int, crop: np.ndarray) -> LaneRaster:
        area = int(np.count_nonzero(crop))
        if area == 0:
            return _EMPTY
        # try to express it as one interval per row
        any_row = crop.any(axis=1)
        width = crop.shape[1]
        first = np.argmax(crop, axis=1)
        last = width - 1 - np.argmax(crop[:, ::-1], axis=1)
        count = crop.sum(axis=1)
        if np.all(~any_row | (count == last - first + 1)):
            lo = np.where(any_row, first + x0, 1).astype(np.int64)
            hi = np.where(any_row, last + x0, 0).astype(np.int64)
            return LaneRaster(y0, lo, hi, 0, None, area)
        return LaneRaster(y0, None, None, x0, crop, area)
