"""Lane masks of the LLAMAS lane F1, exactly as the official ``draw_lane`` draws them.

The official ``culane_metric/evaluate.py`` draws every lane with ``cv2.line(img, p_i, p_i+1, 1, thickness=30)``
segment by segment on a 717 x 1276 ``uint8`` image (after ``astype(np.int32)``) and counts pixels.  Here a lane is
drawn once with ``cv2.polylines``: the same OpenCV ``ThickLine`` calls (a quadrilateral and round caps per segment;
every vertex gets its cap), so the union of pixels is the same.  The canvas is cropped to the lane's bounding box
plus the line's reach: that only removes rows and columns nothing is drawn in, and every edge a primitive is
clipped at is an edge of the image too, so the pixels are those of the full image (lanes with coordinates beyond
2**24 are drawn on the full image).  ``tests/test_evaluator_llamas.py`` compares the IoU with the original's
full-image drawing on random lanes, far outside the image and beyond the int32 range included.

Two alternatives were measured and dropped: drawing each segment's stadium from cached templates and taking per-row
interval unions (exact, but slower than OpenCV in numpy), and full-image boolean masks (the original's way).

:func:`mask_table` draws many lanes at once for the batched scorer, with the numba emulation of ``cv::line`` that
scores CULane (:class:`~lanebench.evaluators.culane_raster.Rasteriser`, written after OpenCV 4.6; ~6 times faster
than ``cv2.polylines`` for 417-point ground-truth lanes: 45-56 vs 280-290 us a lane, 1,000 at once, measured here).
OpenCV's versions part for segments with an end point outside the image: there OpenCV 5.1's clipping of the
outline sets single border pixels that 4.6's does not (seen here: 19 of 820 random such segments), while segments
inside the image draw the same pixels in both.  The original draws with whatever ``cv2`` is installed, so a lane
that leaves the image is also drawn by the installed ``cv2``, its border runs only, and keeps the emulated mask
only where the two agree (else ``cv2``'s whole lane); lanes far outside are ``cv2``'s alone.
``tests/test_evaluator_llamas.py`` compares the table's masks with the installed ``cv2`` on random lanes inside,
across and far outside the image.
"""

from __future__ import annotations

import cv2
import numpy as np

from lanebench.evaluators.culane_raster import LaneRaster, Rasteriser, RasterTable, lane_flags
from lanebench.jit import kernels
from lanebench.ranges import concat_ranges

__all__ = ["BitmapMask", "intersection_area", "mask_table"]

IMAGE_HEIGHT, IMAGE_WIDTH = 717, 1276
_FAR = 1 << 24


class BitmapMask:
    """A lane drawn with thickness ``thickness`` on a canvas cropped to its bounding box (origin ``y0, x0``).

    ``pts`` are int32 ``(x, y)`` points (already truncated), ``size`` the image ``(H, W)`` (LLAMAS: 717 x 1276;
    the LaneATT CULane scorer passes its own); ``area`` is the number of pixels drawn.
    """

    __slots__ = ("area", "bits", "x0", "x1", "y0", "y1")

    def __init__(self, pts: np.ndarray, thickness: int, size: tuple[int, int] = (IMAGE_HEIGHT, IMAGE_WIDTH)) -> None:
        h, w = size
        margin = thickness // 2 + 3
        p64 = pts.astype(np.int64)
        if len(pts) and np.abs(p64).max() > _FAR:  # huge coordinates: the whole image, exactly as the original
            x0, y0, x1, y1 = 0, 0, w, h
        elif len(pts):
            x0 = int(max(p64[:, 0].min() - margin, 0))
            y0 = int(max(p64[:, 1].min() - margin, 0))
            x1 = int(min(p64[:, 0].max() + margin + 1, w))
            y1 = int(min(p64[:, 1].max() + margin + 1, h))
        else:
            x0 = y0 = x1 = y1 = 0
        self.x0, self.y0, self.x1, self.y1 = x0, y0, x1, y1
        if x1 <= x0 or y1 <= y0 or len(pts) < 2:  # a single point: draw_lane draws no segment
            self.bits = np.zeros((0, 0), dtype=np.uint8)
            self.area = 0
            return
        canvas = np.zeros((y1 - y0, x1 - x0), dtype=np.uint8)
        local = pts if (x0 == 0 and y0 == 0) else np.ascontiguousarray((p64 - (x0, y0)).astype(np.int32))
        cv2.polylines(canvas, [local.reshape(-1, 1, 2)], False, 1, thickness=thickness)
        self.bits = canvas
        self.area = int(cv2.countNonZero(canvas))

    def intersection(self, other: BitmapMask) -> int:
        """Pixels set in both masks (counted where their boxes overlap)."""
        if not self.area or not other.area:
            return 0
        y0, y1 = max(self.y0, other.y0), min(self.y1, other.y1)
        x0, x1 = max(self.x0, other.x0), min(self.x1, other.x1)
        if y1 <= y0 or x1 <= x0:
            return 0
        sa = self.bits[y0 - self.y0:y1 - self.y0, x0 - self.x0:x1 - self.x0]
        sb = other.bits[y0 - other.y0:y1 - other.y0, x0 - other.x0:x1 - other.x0]
        return int(cv2.countNonZero(cv2.bitwise_and(sa, sb)))


def intersection_area(a: BitmapMask, b: BitmapMask) -> int:
    """Pixels in both masks (counted where their boxes overlap): ``a.intersection(b)``."""
    return a.intersection(b)


def _cv2_raster(pts: np.ndarray, thickness: int, size: tuple[int, int]) -> LaneRaster:
    """The :class:`BitmapMask` of int32 ``pts`` as a bitmap :class:`LaneRaster` (for a :class:`RasterTable`)."""
    m = BitmapMask(np.ascontiguousarray(pts, np.int32), thickness, size)
    return LaneRaster(m.y0, None, None, m.x0, m.bits if m.area else None, m.area)


def _same(mod, table: RasterTable, q: int, r: LaneRaster) -> bool:
    """Whether table row ``q`` and the cv2 raster ``r`` are the same mask (equal pixel counts, and every pixel of
    the row set in ``r``'s bitmap)."""
    return bool(r.area == table.area[q] and (not r.area or mod.raster_in_bitmap(
        table.kind, table.y0, table.nrows, table.off, table.lo, table.hi, table.row_start, q, r.bitmap, r.y0, r.x0)))


def _border_pieces(v: np.ndarray, offsets: np.ndarray, lanes: np.ndarray, w: int, h: int
                   ) -> tuple[list[np.ndarray], np.ndarray]:
    """The maximal runs of segments with an end point outside the ``w`` x ``h`` image of the polylines
    ``lanes`` (polyline ``i`` is ``v[offsets[i] : offsets[i + 1]]``, >= 2 vertices each): their vertices, and the
    polyline each run belongs to."""
    n = offsets[lanes + 1] - offsets[lanes]
    idx = concat_ranges(offsets[lanes], n)
    owner = np.repeat(lanes, n)
    p = v[idx]
    ins = (p[:, 0] >= 0) & (p[:, 0] < w) & (p[:, 1] >= 0) & (p[:, 1] < h)
    seg = ~(ins[:-1] & ins[1:]) & (owner[1:] == owner[:-1])  # segment k joins vertices k and k + 1
    edges = np.flatnonzero(np.diff(np.concatenate([[False], seg, [False]]).astype(np.int8)))
    starts, stops = edges[0::2], edges[1::2] + 1  # vertex ranges [a, b) of the runs
    return [p[a:b] for a, b in zip(starts.tolist(), stops.tolist(), strict=True)], owner[starts]


def mask_table(pts: np.ndarray, counts: np.ndarray, ras: Rasteriser) -> tuple[RasterTable, np.ndarray]:
    """The masks ``draw_lane`` draws for int32 lanes with ``ras``'s thickness on its image size, as one
    :class:`RasterTable`, and each lane's row in it.  ``pts``: every lane's ``(x, y)`` points (already
    truncated), lane after lane, as one ``(K, 2)`` array; ``counts``: each lane's number of points.

    A lane of fewer than 2 points draws nothing (area 0).  Every other lane is drawn by ``ras.draw_table`` (the
    numba emulation; consecutive duplicate vertices removed first: a zero-length segment draws only the disc its
    neighbours' caps already draw, and a lane of one repeated point keeps one vertex, that disc), except lanes with
    a vertex far outside (beyond ``8 W + 64``: the emulation's slow reference path), which ``cv2`` draws.

    A lane with a vertex outside the image is checked against ``cv2`` (see the module docstring for why): the
    segments with an end point outside, run by run, are drawn by both (the emulation in the same batch) and
    compared (same pixel count, every emulated pixel set in ``cv2``'s).  A lane's mask is the union of its
    segments' masks and the segments inside the image draw the same pixels in both, so when every run agrees the
    lane keeps its emulated row; otherwise (or for a lane of one repeated point outside) ``cv2`` draws the whole
    lane.  Needs the numba kernels (``ras.compiled``): the table is what
    :func:`~lanebench.evaluators.culane_raster.block_iou_values` scores.
    """
    mod = kernels("lanebench.evaluators.llamas_raster_jit", True)
    h, w = ras.size
    n = len(counts)
    counts = np.asarray(counts, np.int64)
    start = np.zeros(n + 1, np.int64)
    np.cumsum(counts, out=start[1:])
    # consecutive duplicates dropped and the per-lane flags draw_table needs, in one kernel pass (a lane's far
    # flag, the same before and after, also picks the lanes cv2 draws)
    xy, d_off, far, up, down, outside = mod.prepare_lanes(np.ascontiguousarray(pts[:, 0]),
                                                          np.ascontiguousarray(pts[:, 1]), start, w, h)
    p = xy.T
    emulate = (counts >= 2) & ~far
    emulated = np.flatnonzero(emulate)
    if len(emulated) < n:
        p = p[np.repeat(emulate, np.diff(d_off))]
    offsets = np.zeros(len(emulated) + 1, np.int64)
    np.cumsum(np.diff(d_off)[emulated], out=offsets[1:])
    flags = (far[emulated], up[emulated], down[emulated])
    # the border runs of the lanes to check, drawn as extra polylines after the lanes
    where = np.full(n, -1, np.int64)
    where[emulated] = np.arange(len(emulated))
    check = np.flatnonzero(emulate & outside)
    one = np.diff(offsets)[where[check]] < 2
    whole = check[one].tolist()  # one repeated point: cv2 draws it whole, without a check by pieces
    pieces, piece_row = _border_pieces(p, offsets, where[check[~one]], w, h)
    piece_lane = emulated[piece_row].tolist()
    if pieces:
        extra = np.cumsum([len(v) for v in pieces]) + offsets[-1]
        pf = lane_flags(np.concatenate(pieces), np.concatenate([[0], extra - offsets[-1]]), (h, w))
        table = ras.draw_table(np.concatenate([p, *pieces]), np.concatenate([offsets, extra]),
                               tuple(np.concatenate([f, g]) for f, g in zip(flags, pf, strict=True)))
    else:
        table = ras.draw_table(p, offsets, flags)
    row = np.full(n, -1, np.int64)
    row[emulated] = np.arange(len(emulated))
    size = (h, w)
    differ = set(whole)
    for k, (v, i) in enumerate(zip(pieces, piece_lane, strict=True)):
        if i not in differ and not _same(mod, table, len(emulated) + k, _cv2_raster(v, ras.thickness, size)):
            differ.add(i)
    cv2_lanes = sorted(differ.union(np.flatnonzero(~emulate).tolist()))
    row[cv2_lanes] = len(table) + np.arange(len(cv2_lanes))
    if cv2_lanes:
        table = RasterTable.concat([table, RasterTable.from_rasters(
            [_cv2_raster(pts[start[i] : start[i + 1]], ras.thickness, size) for i in cv2_lanes])])
    return table, row
