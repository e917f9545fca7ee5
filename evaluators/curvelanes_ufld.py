"""UFLDv2's CurveLanes scorer: its converter to 2560 x 1440 text labels and the patched CULane C++ evaluator
(``evaluation/culane/src``, run by ``eval_wrapper.py::call_curvelane_eval`` with ``-w 5 -c 224 -r 224
-x 0.0875 -y 0.15555555555555556``), up to the threshold.

* ``scripts/make_curvelane_as_culane_test.py::read_label``: every value is ``float(v) * (2560 / W)`` (x) or
  ``float(v) * (1440 / H)`` (y) in float64, the points are sorted by y, ties by x (``sorted(zip(ys, xs))``), and
  each lane is written with ``str()`` (the shortest repr, read back by the C++ to the same double); an empty lane
  is an empty line, which the C++ still counts as a lane;
* ``read_lane_file``: ``Point2f(x * x_factor, y * y_factor)`` where the factors are ``float`` parameters (the
  ``atof`` doubles rounded to float32), the product in double, stored as float32 (:func:`to_eval_points`);
* ``count_im_pair``: lanes of fewer than two points have similarity 0; the others are interpolated by the CULane
  C++ spline (50 samples per segment) and drawn 5 px wide with ``cvRound`` on a 224 x 224 image; IoU of the
  masks (NaN when both are empty), matched by the C++'s Kuhn-Munkres, a TP when the match's IoU is above the
  threshold.  These are lanebench's CULane pieces (:mod:`.culane_spline`, :mod:`.culane_raster`,
  :mod:`.culane_km`), called through their public functions with this size and width.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lanebench.evaluators.culane_km import km_match
from lanebench.evaluators.culane_raster import LaneRaster, Rasteriser, iou_matrix, lane_vertices
from lanebench.evaluators.culane_spline import interpolate_lanes

__all__ = ["EVAL_SIZE", "LANE_WIDTH", "REFERENCE_SIZE", "X_FACTOR", "Y_FACTOR", "match_image", "rasterise",
           "to_eval_points", "to_reference_frame"]

#: The frame UFLDv2 writes labels and predictions in: ``(W, H) = (2560, 1440)``.
REFERENCE_SIZE: tuple[int, int] = (2560, 1440)
#: ``-c 224 -r 224``, ``-w 5``.
EVAL_SIZE: tuple[int, int] = (224, 224)
LANE_WIDTH = 5
#: ``x_factor = 224 / 2560``, ``y_factor = 224 / 1440`` as ``eval_wrapper.py`` passes them (``%s`` of the doubles),
#: then ``atof`` and the ``float`` parameter of ``read_lane_file``.
X_FACTOR = float(np.float32(float(str(224 / 2560))))
Y_FACTOR = float(np.float32(float(str(224 / 1440))))


def to_reference_frame(lane: np.ndarray, width: int, height: int) -> np.ndarray:
    """``read_label``: scale to 2560 x 1440 (``v * (2560 / W)``) and sort the points by y, ties by x.

    >>> to_reference_frame(np.array([[10.0, 5.0], [3.0, 7.0], [1.0, 5.0]]), 1280, 720).tolist()
    [[2.0, 10.0], [20.0, 10.0], [6.0, 14.0]]
    """
    lane = np.asarray(lane, dtype=np.float64)
    xs = lane[:, 0] * (REFERENCE_SIZE[0] / width)
    ys = lane[:, 1] * (REFERENCE_SIZE[1] / height)
    order = np.lexsort((xs, ys))  # sorted(zip(ys, xs)): by y, then x
    return np.stack([xs[order], ys[order]], axis=1) if len(lane) else np.empty((0, 2))


def to_eval_points(lane: np.ndarray) -> np.ndarray:
    """``Point2f(x * x_factor, y * y_factor)``: float32 points on the 224 x 224 canvas."""
    lane = np.asarray(lane, dtype=np.float64)
    out = np.empty(lane.shape, dtype=np.float32)
    out[:, 0] = lane[:, 0] * X_FACTOR
    out[:, 1] = lane[:, 1] * Y_FACTOR
    return out


def rasterise(lanes: Sequence[np.ndarray], ras: Rasteriser) -> list[LaneRaster | None]:
    """The C++ masks of float32 lanes (``None`` for fewer than 2 points: similarity 0), all at once."""
    out: list[LaneRaster | None] = [None] * len(lanes)
    idx = [i for i, lane in enumerate(lanes) if len(lane) >= 2]
    if not idx:
        return out
    pts, offsets = interpolate_lanes([lanes[i] for i in idx])
    verts, voff = lane_vertices(pts, offsets)
    for i, r in zip(idx, ras.draw_batch(verts, voff, deduplicated=True), strict=True):
        out[i] = r
    return out


def match_image(gts: Sequence[LaneRaster | None], preds: Sequence[LaneRaster | None]
                ) -> tuple[np.ndarray, tuple[tuple[int, int], ...]]:
    """IoU matrix and KM pairs ``(gt, pred)`` of one image (empty when either side has no lanes)."""
    if not gts or not preds:
        return np.zeros((len(gts), len(preds))), ()
    iou = iou_matrix(list(gts), list(preds))
    match = km_match(iou)
    return np.asarray(iou, dtype=np.float64), tuple((i, j) for i, j in enumerate(match) if j >= 0)
