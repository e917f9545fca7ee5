"""Huawei's LaneMetricCore (CondLaneNet ``tools/condlanenet/lane_metric.py``, noah-vega
``vega/metrics/pytorch/lane_metric.py``) up to the threshold, vectorised and bit for bit.

Per image with at least one ground-truth and one predicted lane, every lane is

1. divided by the ratios ``W / 224`` and ``H / 224`` (float64 true division, not a product: ``resize_lane``);
2. densified by ``spline_interp(step_t=1)``: a natural cubic spline of x and y against the chord length of each
   segment (``calc_params``: the tridiagonal system solved by forward elimination and back substitution in the
   original's order of operations), sampled at ``t = 0, 1, 2, ...`` while ``t < h`` on every segment (restarting
   at 0), ``a + b t + c t t + d t t t`` evaluated left to right; a two-point lane is one segment with ``c = d =
   0``; the last input point is appended; a lane of one point is left as it is;
3. truncated toward zero (``int()``) and drawn with ``cv2.line(..., 255, 5)`` between consecutive points on a
   224 x 224 image, so a lane of one drawn point paints nothing.  The drawing is OpenCV's thick line (a filled
   quadrilateral and two discs per segment), which :class:`lanebench.evaluators.culane_raster.Rasteriser`
   reproduces for integer points;

then ``IoU = inter / union`` of the two masks (0 when the union is empty), and
``scipy.optimize.linear_sum_assignment(1 - IoU)`` pairs the lanes; a pair is a hit when its IoU is strictly above
the threshold (so every threshold uses the same assignment).

Where the original fails: a lane of three or more points with two consecutive identical points (a zero chord)
makes the whole spline NaN and ``int(nan)`` raises ``ValueError: cannot convert float NaN to integer`` (a
two-point lane of identical points has no samples and is left with its last point: nothing drawn).
:func:`drawn_points` reports such lanes instead of raising, so the caller can name the file.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lanebench.evaluators.culane_raster import LaneRaster, Rasteriser
from lanebench.evaluators.culane_raster import iou_matrices as _iou_matrices
from lanebench.evaluators.culane_raster import iou_matrix as _iou_matrix

__all__ = ["EVAL_SIZE", "LANE_WIDTH", "assign", "drawn_points", "iou_matrices", "iou_matrix", "rasterise", "resize"]

#: ``eval_width``, ``eval_height`` (test_curvelanes.py's argparse defaults, also CLRerNet's).
EVAL_SIZE = 224
#: ``lane_width``.
LANE_WIDTH = 5


def resize(lane: np.ndarray, width: int, height: int, eval_size: int = EVAL_SIZE) -> np.ndarray:
    """``resize_lane``: ``x / (W / 224)``, ``y / (H / 224)`` in float64 (a divisor, as the original says)."""
    lane = np.asarray(lane, dtype=np.float64)
    x_ratio = np.true_divide(width, eval_size)
    y_ratio = np.true_divide(height, eval_size)
    out = np.empty_like(lane)
    out[:, 0] = lane[:, 0] / x_ratio
    out[:, 1] = lane[:, 1] / y_ratio
    return out


def _params(p: np.ndarray) -> tuple[np.ndarray, ...]:
    """``calc_params`` for a stack of lanes of the same point count n >= 2: (L, n, 2) -> per-segment
    ``(ax, bx, cx, dx, ay, by, cy, dy, h)`` of shape (L, n - 1), in the original's order of operations."""
    n = p.shape[1]
    x, y = p[:, :, 0], p[:, :, 1]
    if n == 2:
        # the two-point branch: h0 from the differences (first minus second), b = (p1 - a) / h0, c = d = 0
        dx0, dy0 = x[:, 0] - x[:, 1], y[:, 0] - y[:, 1]
        h0 = np.sqrt(dx0 * dx0 + dy0 * dy0)[:, None]
        zero = np.zeros_like(h0)
        return (x[:, :1], (x[:, 1:] - x[:, :1]) / h0, zero, zero,
                y[:, :1], (y[:, 1:] - y[:, :1]) / h0, zero, zero, h0)
    dx = x[:, :-1] - x[:, 1:]
    dy = y[:, :-1] - y[:, 1:]
    h = np.sqrt(dx * dx + dy * dy)  # (L, n - 1)
    L = len(p)
    c_ = np.empty((L, n - 2))
    dxs = np.empty((L, n - 2))
    dys = np.empty((L, n - 2))
    for i in range(n - 2):
        a_i = h[:, i]
        b_i = 2 * (h[:, i] + h[:, i + 1])
        c_i = h[:, i + 1]
        dx1 = (x[:, i + 1] - x[:, i]) / h[:, i]
        dx2 = (x[:, i + 2] - x[:, i + 1]) / h[:, i + 1]
        tmpx = 6 * (dx2 - dx1)
        dy1 = (y[:, i + 1] - y[:, i]) / h[:, i]
        dy2 = (y[:, i + 2] - y[:, i + 1]) / h[:, i + 1]
        tmpy = 6 * (dy2 - dy1)
        if i == 0:
            c_[:, i] = c_i / b_i
            dxs[:, i] = tmpx / b_i
            dys[:, i] = tmpy / b_i
        else:
            base = b_i - a_i * c_[:, i - 1]
            c_[:, i] = c_i / base
            dxs[:, i] = (tmpx - a_i * dxs[:, i - 1]) / base
            dys[:, i] = (tmpy - a_i * dys[:, i - 1]) / base
    mx = np.zeros((L, n))
    my = np.zeros((L, n))
    mx[:, n - 2] = dxs[:, n - 3]
    my[:, n - 2] = dys[:, n - 3]
    for i in range(n - 4, -1, -1):
        mx[:, i + 1] = dxs[:, i] - c_[:, i] * mx[:, i + 2]
        my[:, i + 1] = dys[:, i] - c_[:, i] * my[:, i + 2]
    mx[:, 0] = mx[:, -1] = 0
    my[:, 0] = my[:, -1] = 0
    bx = (x[:, 1:] - x[:, :-1]) / h - (2 * h * mx[:, :-1] + h * mx[:, 1:]) / 6
    by = (y[:, 1:] - y[:, :-1]) / h - (2 * h * my[:, :-1] + h * my[:, 1:]) / 6
    return (x[:, :-1], bx, mx[:, :-1] / 2, (mx[:, 1:] - mx[:, :-1]) / (6 * h),
            y[:, :-1], by, my[:, :-1] / 2, (my[:, 1:] - my[:, :-1]) / (6 * h), h)


def drawn_points(lanes: Sequence[np.ndarray], ratios: Sequence[tuple[float, float]] | None = None
                 ) -> tuple[list[np.ndarray | None], list[bool]]:
    """The integer points ``calc_iou`` hands to ``cv2.line`` for each lane.

    ``ratios[i]`` is lane ``i``'s ``(x_ratio, y_ratio)`` = ``(W / 224, H / 224)``: its points are divided by them
    first (``resize_lane``); without ``ratios`` the lanes are taken as already resized.

    Returns ``(points, failed)``: ``points[i]`` is an int64 array (K, 2) of the truncated samples (``None`` when
    fewer than 2 points would be drawn: an empty mask), ``failed[i]`` is True when the original's ``int()``
    raises on the lane (a NaN or infinite sample: a zero chord in a lane of three or more points).
    """
    out: list[np.ndarray | None] = [None] * len(lanes)
    failed = [False] * len(lanes)
    by_n: dict[int, list[int]] = {}
    for i, lane in enumerate(lanes):
        if len(lane) >= 2:
            by_n.setdefault(len(lane), []).append(i)
    with np.errstate(all="ignore"):
        for idx in by_n.values():
            p = np.stack([np.asarray(lanes[i], dtype=np.float64) for i in idx])
            if ratios is not None:  # resize_lane: a division by the ratio, in float64
                r = np.asarray([ratios[i] for i in idx], dtype=np.float64)
                p = p / r[:, None, :]
            coef = _params(p)
            h = coef[8]
            # samples t = 0, 1, ... while t < h: ceil(h) of them for a finite positive h, none for 0 or NaN
            k = np.ceil(np.where(np.isfinite(h) & (h > 0), h, 0.0)).astype(np.int64)  # (L, n - 1)
            # `while t < inf` never ends in the original: refuse such a lane rather than hang
            endless = np.isinf(h).any(axis=1)
            k[endless] = 0
            kf = k.ravel()
            seg = np.repeat(np.arange(kf.size), kf)
            t = (np.arange(seg.size) - np.repeat(np.cumsum(kf) - kf, kf)).astype(np.float64)
            m = k.sum(axis=1) + 1  # samples + the appended last point, per lane
            ends = np.cumsum(m) - 1
            is_sample = np.ones(int(m.sum()), dtype=bool)
            is_sample[ends] = False
            cols = []
            for axis in (0, 1):
                a, b, c, d = (v.ravel()[seg] for v in coef[4 * axis : 4 * axis + 4])
                col = np.empty(len(is_sample))
                # calc_x / calc_y: a + b*t + c*t*t + d*t*t*t, left to right
                col[is_sample] = a + b * t + c * t * t + d * t * t * t
                col[ends] = p[:, -1, axis]
                cols.append(col)
            finite = np.isfinite(cols[0]) & np.isfinite(cols[1])
            starts = ends - m + 1
            bad = np.add.reduceat(~finite, starts) > 0 if len(starts) else np.zeros(0, bool)
            pts = np.empty((len(is_sample), 2), dtype=np.int64)
            ok = finite
            pts[ok, 0] = np.trunc(cols[0][ok])  # int(): toward zero
            pts[ok, 1] = np.trunc(cols[1][ok])
            for r, i in enumerate(idx):
                if endless[r]:
                    failed[i] = True
                elif m[r] >= 2:  # one point: the drawing loop does not run
                    if bad[r]:
                        failed[i] = True
                    else:
                        out[i] = pts[starts[r] : ends[r] + 1]
    return out, failed


def rasterise(points: Sequence[np.ndarray | None], ras: Rasteriser) -> list[LaneRaster | None]:
    """Masks of the drawn polylines (``None`` stays ``None``: nothing drawn), many at once."""
    idx = [i for i, p in enumerate(points) if p is not None]
    out: list[LaneRaster | None] = [None] * len(points)
    if not idx:
        return out
    pts = np.concatenate([points[i] for i in idx])
    offsets = np.concatenate([[0], np.cumsum([len(points[i]) for i in idx])])
    for i, r in zip(idx, ras.draw_batch(pts, offsets), strict=True):
        out[i] = r
    return out


def iou_matrix(gts: Sequence[LaneRaster | None], preds: Sequence[LaneRaster | None]) -> np.ndarray:
    """``calc_iou`` for every pair: ``(sum1 + sum2 - union) / union`` of the pixel counts, 0 for an empty union.

    The C++ pieces' :func:`~lanebench.evaluators.culane_raster.iou_matrix` computes ``inter / (sum1 + sum2 -
    inter)``, the same double; its NaN for two empty masks is LaneMetricCore's 0, and a lane with nothing drawn
    (``None``) has IoU 0 there too.
    """
    if not gts or not preds:
        return np.zeros((len(gts), len(preds)))
    return np.nan_to_num(np.asarray(_iou_matrix(list(gts), list(preds)), dtype=np.float64), nan=0.0)


def iou_matrices(blocks: Sequence[tuple[Sequence[LaneRaster | None], Sequence[LaneRaster | None]]],
                 size: int = EVAL_SIZE) -> list[np.ndarray]:
    """:func:`iou_matrix` of many images at once (:func:`~lanebench.evaluators.culane_raster.iou_matrices`: every
    pair of every block intersected in one pass).  ``size`` is kept for callers; the masks carry their rows."""
    return [np.nan_to_num(np.asarray(m, dtype=np.float64).reshape(len(g), len(p)), nan=0.0)
            for (g, p), m in zip(blocks, _iou_matrices(blocks), strict=True)]


def assign(iou: np.ndarray) -> tuple[tuple[int, int], ...]:
    """``linear_sum_assignment(1 - iou)``: the (gt, pred) pairs, ``min(G, P)`` of them, before any threshold."""
    from lanebench.scipy_compiled import linear_sum_assignment

    rows, cols = linear_sum_assignment(1 - np.asarray(iou))
    return tuple((int(r), int(c)) for r, c in zip(rows, cols, strict=True))
