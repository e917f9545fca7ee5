"""The "continuous" CULane IoU of LaneATT's ``utils/culane_metric.py`` (``official=False``, its CLI default).

``continuous_cross_iou`` turns every interpolated lane into ``LineString(lane).buffer(distance=width / 2,
cap_style=1, join_style=2)`` (round caps, mitre joins, shapely's defaults ``quad_segs=16`` and ``mitre_limit=5``),
intersects it with the image polygon ``[(0, 0), (0, h - 1), (w - 1, h - 1), (w - 1, 0)]`` and takes
``x.intersection(y).area / x.union(y).area`` for every (prediction, annotation) pair.  Reading, interpolation,
matching and totals are those of :mod:`.culane_laneatt` (``impl="continuous"`` there).

Here the geometry is built with shapely 2's array functions over all the lanes of many images at once (the same
GEOS calls as the original's per-object methods, so the same doubles): one ``linestrings``, one ``buffer``, one
``intersection`` with the image, one ``intersection`` over every pair of every image, and one ``union`` over the
pairs that overlap (a pair that does not overlap has IoU ``0.0 / union = 0.0`` whatever the union's area, so its
union is not built).  A pair whose clipped buffers both have no area makes the original divide 0 by 0
(``ZeroDivisionError``); it is flagged so that the caller raises.

Entry points: :func:`evaluate`, :func:`evaluate_files`, :func:`evaluate_splits` (those of :mod:`.culane_laneatt`
with ``impl="continuous"``) and the IoU functions :func:`continuous_ious`, :func:`continuous_ious_many`.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence

import numpy as np
import shapely

from lanebench.evaluators import culane_laneatt as _laneatt

__all__ = ["continuous_ious", "continuous_ious_many", "evaluate", "evaluate_files", "evaluate_splits",
           "image_polygon", "lane_shapes"]

IMPL = "continuous"
DEFAULT_WIDTH = _laneatt.DEFAULT_WIDTH
DEFAULT_SIZE = _laneatt.DEFAULT_SIZE


def image_polygon(image_size: Sequence[int] = DEFAULT_SIZE) -> shapely.Polygon:
    """``Polygon([(0, 0), (0, h - 1), (w - 1, h - 1), (w - 1, 0)])``, the vertices in the original's order.

    >>> image_polygon((590, 1640)).bounds
    (0.0, 0.0, 1639.0, 589.0)
    """
    h, w = int(image_size[0]), int(image_size[1])
    return shapely.Polygon([(0, 0), (0, h - 1), (w - 1, h - 1), (w - 1, 0)])


def lane_shapes(lanes: Sequence[np.ndarray], *, width: int = DEFAULT_WIDTH,
                image_size: Sequence[int] = DEFAULT_SIZE) -> np.ndarray:
    """The clipped buffer of every lane (object array of shapely geometries), in one call per step.

    >>> s = lane_shapes([np.array([[100.0, 100.0], [100.0, 200.0]])])
    >>> round(float(shapely.area(s[0])), 1)  # a 30 x 100 box and two half discs of radius 15 (16 segments each)
    3705.7
    """
    if len(lanes) == 0:
        return np.empty(0, dtype=object)
    coords = np.concatenate([np.asarray(lane, dtype=np.float64).reshape(-1, 2) for lane in lanes])
    if not np.isfinite(coords).all():  # GEOS's buffer crashes the process on NaN / inf (shapely 2): never pass them
        raise ValueError("a lane has a NaN or infinite coordinate: it cannot be buffered")
    index = np.repeat(np.arange(len(lanes)), [len(lane) for lane in lanes])
    lines = shapely.linestrings(coords, indices=index)
    # LineString(lane).buffer(distance=width / 2., cap_style=1, join_style=2): round caps, mitre joins
    buffered = shapely.buffer(lines, width / 2.0, quad_segs=16, cap_style="round", join_style="mitre",
                              mitre_limit=5.0)
    return shapely.intersection(buffered, image_polygon(image_size))


def _pair_ious(shapes: np.ndarray, areas: np.ndarray, rows: np.ndarray, cols: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """IoU of the shape pairs ``(rows[k], cols[k])``, and whether the original divides 0 by 0 there."""
    a, b = shapes[rows], shapes[cols]
    inter = shapely.area(shapely.intersection(a, b))
    ious = np.zeros(len(rows))
    overlap = np.flatnonzero(inter > 0)
    if overlap.size:
        union = shapely.area(shapely.union(a[overlap], b[overlap]))
        ious[overlap] = inter[overlap] / union
    zero = (areas[rows] == 0) & (areas[cols] == 0)  # x.union(y).area == 0: ZeroDivisionError in the original
    return ious, zero


def continuous_ious_many(images: Sequence[tuple[Sequence[np.ndarray], Sequence[np.ndarray]]], *,
                         width: int = DEFAULT_WIDTH, image_size: Sequence[int] = DEFAULT_SIZE
                         ) -> list[tuple[np.ndarray, np.ndarray]]:
    """``continuous_cross_iou(pred, anno)`` for many images at once.

    Parameters
    ----------
    images:
        ``(pred, anno)`` per image: interpolated lanes, float arrays of shape (N, 2) with N >= 2.

    Returns
    -------
    Per image ``(ious, zero_union)``: the (predictions x annotations) IoU matrix, and a boolean matrix of the
    pairs where the original's union has no area (its IoU raises ``ZeroDivisionError``; 0 in ``ious``).
    ``shapely.errors.GEOSException`` propagates (the original fails there too).
    """
    lanes: list[np.ndarray] = []
    spans = []
    rows, cols = [], []
    for pred, anno in images:
        p0 = len(lanes)
        lanes.extend(pred)
        g0 = len(lanes)
        lanes.extend(anno)
        spans.append((len(pred), len(anno)))
        pi, gi = np.meshgrid(np.arange(len(pred)), np.arange(len(anno)), indexing="ij")
        rows.append(p0 + pi.ravel())
        cols.append(g0 + gi.ravel())
    if not lanes:
        return [(np.zeros((n, m)), np.zeros((n, m), dtype=bool)) for n, m in spans]
    shapes = lane_shapes(lanes, width=width, image_size=image_size)
    areas = shapely.area(shapes)
    ious, zero = _pair_ious(shapes, areas, np.concatenate(rows), np.concatenate(cols))
    out = []
    start = 0
    for n, m in spans:
        stop = start + n * m
        out.append((ious[start:stop].reshape(n, m), zero[start:stop].reshape(n, m)))
        start = stop
    return out


def continuous_ious(pred: Sequence[np.ndarray], anno: Sequence[np.ndarray], *, width: int = DEFAULT_WIDTH,
                    image_size: Sequence[int] = DEFAULT_SIZE) -> tuple[np.ndarray, np.ndarray]:
    """``continuous_cross_iou`` for one image: ``(ious, zero_union)`` (see :func:`continuous_ious_many`).

    >>> lane = np.array([[600.0 + 3 * k, 590.0 - 10 * k] for k in range(20)])
    >>> ious, zero = continuous_ious([lane, lane + [15.0, 0.0]], [lane])
    >>> float(ious[0, 0]), bool(0.3 < ious[1, 0] < 0.4), zero.any()
    (1.0, True, np.False_)
    """
    return continuous_ious_many([(pred, anno)], width=width, image_size=image_size)[0]


def evaluate(gt_frames: Iterable, pred_frames: Iterable, **options) -> _laneatt.Result:
    """:func:`lanebench.evaluators.culane_laneatt.evaluate` with ``impl="continuous"``."""
    return _laneatt.evaluate(gt_frames, pred_frames, impl=IMPL, **options)


def evaluate_files(anno_dir: str | os.PathLike, detect_dir: str | os.PathLike, list_file: str | os.PathLike,
                   **options) -> _laneatt.Result:
    """:func:`lanebench.evaluators.culane_laneatt.evaluate_files` with ``impl="continuous"``."""
    return _laneatt.evaluate_files(anno_dir, detect_dir, list_file, impl=IMPL, **options)


def evaluate_splits(anno_dir: str | os.PathLike, detect_dir: str | os.PathLike, split_dir: str | os.PathLike,
                    **options) -> _laneatt.Result:
    """:func:`lanebench.evaluators.culane_laneatt.evaluate_splits` with ``impl="continuous"``."""
    return _laneatt.evaluate_splits(anno_dir, detect_dir, split_dir, impl=IMPL, **options)
