"""LaneAF instance masks from frames, as the original label path makes them.

An instance mask is a uint8 array at the output resolution of a :class:`~lanebench.geometry.Geometry`:
0 = background, 1.. = lane instance ids, 255 = ignore (:data:`IGNORE`; the original only produces it as the
rotation border of the training augmentation, so masks made here never contain it).

The path is the original one: draw the label image at the original resolution with the dataset's line width,
then sample it with the geometry's nearest-neighbour chain (crop, resize, x0.5, x0.25).  How lanes get their ids
depends on ``geometry.label_style``: ``"order"``, or a registered benchmark's name, whose converter module gives
the ids (its ``laneaf_lane_ids(frame)`` hook) and says how they are drawn (its ``LANEAF_DRAWING``: one of
:data:`DRAWINGS`).  The registered styles:

* ``"tusimple"`` -- ``datasets/tusimple.py`` ``_gen_label_for_json``: points with x < 0 dropped, lanes with <= 1
  point dropped, lanes sorted by the slope ``atan2(y_last - y_first, x_first - x_last)``; the last lane with
  slope <= 90 deg is slot 2, the one before it slot 1, the first lane with slope > 90 deg slot 3, the next one
  slot 4.  At most 4 lanes are drawn (the others are background); a slot lane with < 4 points is not drawn
  (exist flag 0).  Segments between consecutive points are drawn with ``cv2.line`` (thickness 15).
* ``"culane"`` -- ids are CULane slots + 1, from ``lane_attrs[i]["slot"]`` (set by the CULane converter from
  the exist flags) or else from ``attrs["exist"]`` (the i-th lane takes the i-th set flag); without either the
  lanes take ids 1, 2, ... in file order.  The original reads the official ``laneseg_label_w16`` PNGs; here the
  lanes are drawn as polylines of consecutive points (``cv2.line``, thickness 16), the closest reproduction
  available without those files.
* ``"llamas"`` -- ``datasets/llamas.py`` ``create_interp_segmentation_label``: ids 1..4 for ``lane_id`` l1, l0,
  r0, r1 (other lanes are background); one x per image row (linear interpolation between the lane's points,
  rows without a value or with x < 0 are skipped), drawn row to row with ``cv2.line`` (thickness 16), rows in
  the outer loop and lanes in the inner loop as the original.
* ``"order"`` -- lanes in frame order get ids 1, 2, ... (drawn like ``"culane"``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import cv2
import numpy as np

from lanebench.frame import Frame
from lanebench.geometry import ORDER, Geometry, get_geometry

__all__ = ["DRAWINGS", "IGNORE", "LLAMAS_LANE_IDS", "downsample_label", "draw_lanes", "instance_mask", "label_image",
           "lane_ids", "order_ids", "tusimple_slots"]

#: Ignore value of instance masks (``ignore_label = 255`` in the original datasets).
IGNORE = 255
#: LLAMAS lane names and their instance ids (``create_interp_segmentation_label``: [l1, l0, r0, r1] -> 1..4).
LLAMAS_LANE_IDS = {"l1": 1, "l0": 2, "r0": 3, "r1": 4}


def tusimple_slots(lanes: Sequence[np.ndarray]) -> tuple[list[int | None], list[int]]:
    """The TuSimple slot assignment of ``_gen_label_for_json``.

    Parameters
    ----------
    lanes:
        The frame's lanes (``(N, 2)`` arrays of ``(x, y)``) in label order.

    Returns
    -------
    slots:
        For each of the 4 slots, the index in ``lanes`` of the lane it holds, or ``None``.
    exist:
        The 4 exist flags written to ``list/*_gt.txt``: 1 where the slot lane has >= 4 points (it is drawn).

    Examples
    --------
    >>> left = np.array([[500, 300], [400, 400], [300, 500], [200, 600]])
    >>> right = np.array([[700, 300], [800, 400], [900, 500]])
    >>> tusimple_slots([right, left])
    ([None, 1, 0, None], [0, 1, 0, 0])
    """
    kept: list[int] = []
    slope: list[float] = []
    for i, lane in enumerate(lanes):
        pts = np.asarray(lane, dtype=np.float64).reshape(-1, 2)
        pts = pts[pts[:, 0] >= 0]  # `if x >= 0`
        if len(pts) > 1:
            kept.append(i)
            slope.append(float(np.arctan2(pts[-1, 1] - pts[0, 1], pts[0, 0] - pts[-1, 0]) / np.pi * 180))
    # np.argsort(slope) in the original: quicksort, stable for the < 16 lanes a frame has
    order = np.argsort(np.array(slope, dtype=np.float64), kind="stable")
    s_sorted = [slope[k] for k in order]
    idx = [None, None, None, None]
    for i, s in enumerate(s_sorted):
        if s <= 90:
            idx[1] = i
            idx[0] = i - 1 if i > 0 else None
        else:
            idx[2] = i
            idx[3] = i + 1 if i + 1 < len(s_sorted) else None
            break
    slots = [None if k is None else kept[int(order[k])] for k in idx]
    exist = []
    for k in slots:
        n = 0 if k is None else int((np.asarray(lanes[k]).reshape(-1, 2)[:, 0] >= 0).sum())
        exist.append(1 if n >= 4 else 0)
    return slots, exist


#: How a label style draws its lanes: ``"polyline"`` (``cv2.line`` between consecutive points), ``"nonneg"`` (the
#: same without the points with x < 0), ``"rows"`` (one x per image row, drawn row to row).
DRAWINGS: tuple[str, ...] = ("polyline", "nonneg", "rows")


def order_ids(frame: Frame) -> list[int]:
    """Ids 1, 2, ... in frame order (the ``"order"`` style, and the fallback of styles that find no slots)."""
    n = frame.num_lanes
    if n >= IGNORE:
        raise ValueError(f"Frame {frame.image_path!r}: {n} lanes do not fit uint8 ids below the ignore value 255")
    return list(range(1, n + 1))


def _style(g: Geometry) -> tuple[str, Any]:
    """``(drawing, converter module)`` of ``g.label_style``: ``("polyline", None)`` for ``"order"``."""
    if g.label_style == ORDER:
        return "polyline", None
    from lanebench.benchmarks import module_of

    module = module_of(g.label_style, "converter")
    drawing = getattr(module, "LANEAF_DRAWING", "polyline")
    if drawing not in DRAWINGS:
        raise ValueError(f"{module.__name__}.LANEAF_DRAWING must be one of {DRAWINGS}, got {drawing!r}")
    return drawing, module


def lane_ids(frame: Frame, geometry: str | Geometry) -> list[int]:
    """The instance id of every lane of ``frame`` under ``geometry.label_style`` (0 = not drawn).

    >>> f = Frame("a.jpg", (590, 1640), [[(10, 500), (50, 400)], [(900, 500), (800, 400)]],
    ...           lane_attrs=[{"slot": 1}, {"slot": 2}])
    >>> lane_ids(f, "laneaf-culane")
    [2, 3]
    """
    return _lane_ids(frame, get_geometry(geometry))


def _lane_ids(frame: Frame, g: Geometry) -> list[int]:
    module = _style(g)[1]
    return order_ids(frame) if module is None else list(module.laneaf_lane_ids(frame))


def _draw_polyline(img: np.ndarray, pts: np.ndarray, value: int, thickness: int) -> None:
    """``cv2.line`` between consecutive points (as the originals draw their labels), in one ``cv2.polylines`` call:
    it draws each segment with the same ``ThickLine`` and leaves out only the start disc of each segment after
    the first, which is the previous segment's end disc, so the pixels are the same (checked against per-segment
    ``cv2.line`` in tests/test_masks.py); ~0.2 ms less per CULane frame."""
    # cv2 wants integer pixels; TuSimple/CULane label points are integral, other values round half to even
    r = np.rint(pts).astype(np.int64)
    if len(r) < 2:
        return  # no segment
    if np.abs(r).max() >= 2**31:  # beyond int32 polylines would wrap; cv2.line decides, as it always did
        p = [tuple(q) for q in r.tolist()]
        for a, b in zip(p[:-1], p[1:], strict=True):
            cv2.line(img, a, b, int(value), int(thickness))
        return
    cv2.polylines(img, [r.astype(np.int32).reshape(-1, 1, 2)], False, int(value), int(thickness))


def draw_lanes(image_size: tuple[int, int], lanes: Sequence[np.ndarray], values: Sequence[int], *,
               thickness: int = 16) -> np.ndarray:
    """An instance mask of any size: each lane a polyline of ``thickness`` px with its value, in ascending value
    order (a later value wins where lanes overlap), lanes of fewer than 2 points not drawn.

    The drawing of :func:`label_image` for the ``"culane"`` style (``cv2.line`` between consecutive points rounded
    half to even), without its geometry: ``lanebench export --to culane`` writes ``laneseg_label_w16`` with it.

    Returns
    -------
    ndarray of shape ``image_size``, uint8

    >>> m = draw_lanes((8, 8), [np.array([[1.0, 7.0], [1.0, 0.0]])], [3], thickness=1)
    >>> m[:, 1].tolist(), int(m.sum())
    ([3, 3, 3, 3, 3, 3, 3, 3], 24)
    """
    img = np.zeros(tuple(int(v) for v in image_size), dtype=np.uint8)
    for value, k in sorted((int(v), k) for k, v in enumerate(values)):
        pts = np.asarray(lanes[k], dtype=np.float64).reshape(-1, 2)
        if value and len(pts) >= 2:
            _draw_polyline(img, pts, value, thickness)
    return img


def _per_row_x(pts: np.ndarray, height: int) -> np.ndarray:
    """One x per image row (-1 where the lane has none): linear interpolation between the lane's points."""
    out = np.full(height, -1.0)
    if len(pts) < 2:
        return out
    ys, inv = np.unique(pts[:, 1], return_inverse=True)
    xs = np.bincount(inv, weights=pts[:, 0]) / np.bincount(inv)  # average per row, as _sample_points does
    lo, hi = max(int(np.ceil(ys[0])), 0), min(int(np.floor(ys[-1])), height - 1)
    if hi >= lo:
        rows = np.arange(lo, hi + 1)
        out[lo:hi + 1] = np.interp(rows, ys, xs)
    return out


def label_image(frame: Frame, geometry: str | Geometry) -> np.ndarray:
    """The full-resolution label image (uint8, ``frame.image_size``) the original label path starts from.

    Parameters
    ----------
    frame:
        Lanes in original image pixels.  ``frame.image_size`` must equal ``geometry.image_size``, unless the
        geometry takes frames of any size (``crop_fraction``), which is then resolved for the frame's size.
    geometry:
        A :class:`~lanebench.geometry.Geometry` or a registered name; gives the line width and label style.

    Returns
    -------
    ndarray of shape (H, W), uint8
        0 = background, lane ids as :func:`lane_ids` gives them.
    """
    return _label_image(frame, _for_frame(frame, geometry))


def _label_image(frame: Frame, g: Geometry) -> np.ndarray:
    """:func:`label_image` for a resolved geometry."""
    if not isinstance(frame, Frame):
        raise ValueError(f"expected a lanebench Frame, got {type(frame).__name__}")
    if tuple(frame.image_size) != g.image_size:
        raise ValueError(f"Frame {frame.image_path!r} has image_size {frame.image_size}, but geometry "
                         f"{g.name!r} is for {g.image_size}")
    h, w = g.image_size
    img = np.zeros((h, w), dtype=np.uint8)
    ids = _lane_ids(frame, g)
    drawing = _style(g)[0]
    if drawing == "rows":
        # create_interp_segmentation_label: for r in range(716): for i, lane in enumerate([l1, l0, r0, r1])
        per_id: dict[int, np.ndarray] = {}
        for lane, i in zip(frame.lanes, ids, strict=True):
            if i:
                per_id[i] = _per_row_x(lane, h)
        lanes = [per_id[i] for i in sorted(per_id)]
        values = sorted(per_id)
        if lanes:
            xr = np.stack(lanes)
            ok = (xr[:, :-1] >= 0) & (xr[:, 1:] >= 0)
            xi = np.rint(xr).astype(np.int64)  # round(): half to even
            rows_any = np.flatnonzero(ok.any(axis=0))
            for r in rows_any.tolist():
                for k in np.flatnonzero(ok[:, r]).tolist():
                    cv2.line(img, (int(xi[k, r]), r), (int(xi[k, r + 1]), r + 1), values[k], g.line_width)
        return img
    if drawing == "nonneg":
        # _gen_label_for_json draws slot 1..4 in order; points with x < 0 are not part of a lane
        order = sorted((i, k) for k, i in enumerate(ids) if i)
        for i, k in order:
            pts = np.asarray(frame.lanes[k])
            _draw_polyline(img, pts[pts[:, 0] >= 0], i, g.line_width)
        return img
    order = sorted((i, k) for k, i in enumerate(ids) if i)
    for i, k in order:
        pts = np.asarray(frame.lanes[k])
        if len(pts) >= 2:
            _draw_polyline(img, pts, i, g.line_width)
    return img


def downsample_label(label: np.ndarray, geometry: str | Geometry, *, stage: str = "output") -> np.ndarray:
    """Sample a full-resolution label image with the geometry's nearest-neighbour chain.

    Equal to the original ``__getitem__`` path (crop, ``cv2.resize`` INTER_NEAREST, ``GroupRandomScale(0.5)``,
    ``x0.25``), taken to the network input (``stage="input"``) or to the output grid (``"output"``).

    >>> g = get_geometry("laneaf-tusimple")
    >>> lab = np.zeros((720, 1280), np.uint8); lab[16:24, 8:16] = 3
    >>> downsample_label(lab, g)[:2, :3].tolist()
    [[0, 3, 0], [0, 0, 0]]
    """
    g = get_geometry(geometry)
    shape = np.shape(label)
    return _downsample(label, g.at_size(shape) if g.per_frame and len(shape) == 2 else g, stage)


def _downsample(label: np.ndarray, g: Geometry, stage: str) -> np.ndarray:
    lab = np.asarray(label)
    if lab.ndim != 2 or lab.shape != g.image_size:
        raise ValueError(f"label must have shape {g.image_size} (geometry {g.name!r}), got {lab.shape}")
    rows, cols = g.label_index(stage)  # type: ignore[arg-type]
    return lab[np.ix_(rows, cols)]


def instance_mask(frame: Frame, geometry: str | Geometry) -> np.ndarray:
    """The LaneAF instance mask of ``frame`` at the output resolution of ``geometry``.

    Returns
    -------
    ndarray of shape ``geometry.output_size``, uint8
        0 = background, 1.. = lane ids (see the module docstring), never :data:`IGNORE` here.

    Examples
    --------
    >>> f = Frame("a.jpg", (590, 1640), [[(300, 589), (800, 250)]], lane_attrs=[{"slot": 0}])
    >>> m = instance_mask(f, "laneaf-culane")
    >>> m.shape, m.dtype.name, sorted(set(m.ravel().tolist()))
    ((72, 208), 'uint8', [0, 1])
    """
    g = _for_frame(frame, geometry)  # resolved once here; the steps below take the Geometry
    return _downsample(_label_image(frame, g), g, "output")


def _for_frame(frame: Frame, geometry: str | Geometry) -> Geometry:
    """The geometry of ``frame``'s size (:meth:`~lanebench.geometry.Geometry.at_size`: a per-frame geometry's
    geometry for that size, a fixed-size one itself)."""
    g = get_geometry(geometry)
    return g.at_size(frame.image_size) if g.per_frame and isinstance(frame, Frame) else g
