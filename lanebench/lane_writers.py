"""Decoded LaneAF instance maps -> each benchmark's native prediction format, as the original infer scripts.

Every writer does what the original does (sel118/LaneAF ``datasets/*.py``, ``infer_*.py``):

1. per lane id, the mean column of each non-empty row (``np.mean(np.where(seg[y] == id)[0])``);
2. those points mapped to the original image with the truncating ``coord_op_to_ip``
   (:meth:`lanebench.geometry.Geometry.output_to_original_laneaf`);
3. lanes with too few rows dropped, the others fitted with ``scipy.interpolate.CubicSpline(ys, xs,
   extrapolate=False)`` (not-a-knot) and sampled at the benchmark's rows; samples outside the knots are NaN.

Per benchmark:

* **CULane** (:func:`culane_lanes`, :func:`culane_lines`; ``get_lanes_culane``): every id, >= 20 rows, samples at
  y = 589, 579, ..., 249 with the NaN samples dropped; one ``x y x y ...`` line per fitted lane (a lane whose
  knots lie above y = 249 gives an empty line).
* **TuSimple** (:func:`tusimple_lanes`, :func:`tusimple_record`; ``get_lanes_tusimple``, ``infer_tusimple.py``):
  the 4 largest ids by pixel count, >= 10 rows, samples at the ground truth's ``h_samples`` with NaN -> -2,
  lanes in ascending id order; ``run_time`` clamped to 200 ms.
* **LLAMAS** (:func:`llamas_match`, :func:`llamas_lanes`, :func:`llamas_lines`; ``infer_llamas.py``): the 4
  largest ids relabelled 1..4 by the median of their columns (``match_multi_class``), then the CULane format at
  y = 300..716 with >= 10 rows, and the JSON ``{l1, l0, r0, r1: [x or -1 per y]}`` whose names are given by
  the *enumeration index* of the ids (so with fewer than 4 lanes the names are a guess, as in the original).

The messages the original prints ("Detected more than 4 lanes", ...) are appended to ``notes`` when a list is
given; nothing is printed.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline

from lanebench.frame import Frame
from lanebench.geometry import Geometry, get_geometry

__all__ = ["CULANE_SAMPLE_YS", "LLAMAS_LANE_NAMES", "LLAMAS_SAMPLE_YS", "culane_lanes", "culane_lines",
           "culane_prediction", "llamas_lanes", "llamas_lines", "llamas_match", "llamas_prediction",
           "tusimple_lanes", "tusimple_prediction", "tusimple_record"]

#: ``get_lanes_culane`` sample rows: ``range(589, 240, -10)``.
CULANE_SAMPLE_YS: tuple[int, ...] = tuple(range(589, 240, -10))
#: LLAMAS sample rows: ``range(300, 717, 1)``.
LLAMAS_SAMPLE_YS: tuple[int, ...] = tuple(range(300, 717))
#: LLAMAS lane names by enumeration index (``get_lanes_llamas``).
LLAMAS_LANE_NAMES: tuple[str, ...] = ("l1", "l0", "r0", "r1")
_TUSIMPLE_MAX_RUN_TIME = 200  # infer_tusimple.py: LaneEval rejects run_time > 200


def _check_seg(seg: object, g: Geometry, name: str = "seg") -> np.ndarray:
    if not isinstance(seg, np.ndarray):
        raise ValueError(f"{name}: expected a numpy array, got {type(seg).__name__}")
    if seg.dtype == np.bool_ or not np.issubdtype(seg.dtype, np.integer):
        raise ValueError(f"{name}: expected an integer instance map, got dtype {seg.dtype}")
    if seg.shape != g.output_size:
        raise ValueError(f"{name}: expected shape {g.output_size} (output of geometry {g.name!r}), got {seg.shape}")
    if np.issubdtype(seg.dtype, np.signedinteger) and seg.min() < 0:
        raise ValueError(f"{name}: lane ids must be >= 0, found {int(seg.min())}")
    return seg


def _splines(seg: np.ndarray, ids: np.ndarray, g: Geometry, min_rows: int) -> list[CubicSpline | None]:
    """One spline per id (``None`` below ``min_rows`` rows), through the per-row mean columns."""
    h, w = seg.shape
    flat = seg.ravel()
    nz = np.flatnonzero(flat)
    rank = np.searchsorted(ids, flat[nz])
    keep = (rank < len(ids)) & (ids[np.minimum(rank, len(ids) - 1)] == flat[nz])
    nz, rank = nz[keep], rank[keep]
    rows = nz // w
    key = rank * h + rows
    count = np.bincount(key, minlength=len(ids) * h).reshape(len(ids), h)
    total = np.bincount(key, weights=nz - rows * w, minlength=len(ids) * h).reshape(len(ids), h)
    out: list[CubicSpline | None] = []
    for k in range(len(ids)):
        r = np.flatnonzero(count[k])
        if len(r) < min_rows:
            out.append(None)
            continue
        mean = total[k, r] / count[k, r]  # = np.mean of the integer columns, bit for bit
        xs, ys = g.output_to_original_laneaf(mean, r)
        out.append(CubicSpline(ys, xs, extrapolate=False))
    return out


def _present_ids(seg: np.ndarray) -> np.ndarray:
    counts = np.bincount(seg.ravel())
    ids = np.flatnonzero(counts)
    return ids[ids > 0]


def culane_lanes(seg: np.ndarray, *, geometry: str | Geometry = "laneaf-culane", min_rows: int = 20,
                 sample_ys: Sequence[int] = CULANE_SAMPLE_YS) -> list[np.ndarray]:
    """CULane-format lanes of a decoded map (``get_lanes_culane``).

    Parameters
    ----------
    seg:
        ndarray of shape ``geometry.output_size``, integer: the decoded instance map (0 = background).
    geometry:
        Gives the map back to original pixels; ``laneaf-llamas`` with ``min_rows=10`` and
        ``sample_ys=LLAMAS_SAMPLE_YS`` is LLAMAS's CULane-format writer.
    min_rows:
        Lanes with fewer non-empty rows are dropped.
    sample_ys:
        Rows the splines are sampled at.

    Returns
    -------
    list of ndarray of shape (N, 2), float64
        ``(x, y)`` in original pixels per fitted lane, ids ascending; ``N`` may be 0.

    Examples
    --------
    >>> seg = np.zeros((72, 208), np.uint8)
    >>> seg[30:72, 100] = 1
    >>> lanes = culane_lanes(seg)
    >>> len(lanes), lanes[0][:2].tolist()
    (1, [[788.4615384615385, 579.0], [788.4615384615385, 569.0]])
    """
    g = get_geometry(geometry)
    seg = _check_seg(seg, g)
    ids = _present_ids(seg)
    y_out = np.array(sample_ys)
    lanes = []
    for cs in _splines(seg, ids, g, min_rows):
        if cs is None:
            continue
        x_out = cs(y_out)
        ok = ~np.isnan(x_out)
        lanes.append(np.stack([x_out[ok], y_out[ok].astype(np.float64)], axis=1))
    return lanes


def culane_lines(lanes: Sequence[np.ndarray]) -> str:
    """The ``.lines.txt`` text the original writes: ``'\\n'.join(' '.join(map(str, lane)))``, no final newline.

    x values are written as NumPy float64 ``str`` (shortest round trip), y values as integers.

    >>> culane_lines([np.array([[788.4615384615385, 569.0], [790.0, 559.0]]), np.zeros((0, 2))])
    '788.4615384615385 569 790.0 559\\n'
    """
    out = []
    for lane in lanes:
        arr = np.asarray(lane, dtype=np.float64).reshape(-1, 2)
        out.append(" ".join(f"{x} {int(y)}" for x, y in zip(map(str, arr[:, 0]), arr[:, 1].tolist(), strict=True)))
    return "\n".join(out)


def tusimple_lanes(seg: np.ndarray, h_samples: Sequence[int], *, geometry: str | Geometry = "laneaf-tusimple",
                   max_lanes: int = 4, min_rows: int = 10, notes: list[str] | None = None) -> list[list[float]]:
    """TuSimple ``lanes`` of a decoded map (``get_lanes_tusimple``).

    Parameters
    ----------
    seg:
        ndarray of shape ``geometry.output_size``, integer: the decoded instance map (not modified).
    h_samples:
        The ground truth's rows.
    max_lanes:
        Only the ``max_lanes`` largest ids by pixel count are kept (ties as the original's reversed
        ``np.argsort``).
    min_rows:
        Lanes with fewer non-empty rows are discarded.
    notes:
        If a list, receives the messages the original prints.

    Returns
    -------
    list of list of float
        One x per ``h_samples`` row for each kept lane (ascending id), -2.0 outside the lane.

    Examples
    --------
    >>> seg = np.zeros((88, 160), np.uint8); seg[40:88, 80] = 1
    >>> tusimple_lanes(seg, [300, 700, 710])
    [[-2.0, 640.0, 640.0]]
    """
    g = get_geometry(geometry)
    seg = _check_seg(seg, g).copy()
    pred_ids = _present_ids(seg)
    counts = np.bincount(seg.ravel())[pred_ids]
    ranked = pred_ids[np.argsort(counts)[::-1]]  # np.argsort's default kind, as the original
    if ranked.size > max_lanes:
        if notes is not None:
            notes.append("Detected more than 4 lanes")
        drop = np.zeros(int(seg.max()) + 1, dtype=bool)
        drop[ranked[max_lanes:]] = True
        seg[drop[seg]] = 0
    ids = _present_ids(seg)
    y_out = np.array(h_samples)
    lanes = []
    for cs in _splines(seg, ids, g, min_rows):
        if cs is None:
            if notes is not None:
                notes.append("Lane too small, discarding...")
            continue
        x_out = cs(y_out)
        x_out[np.isnan(x_out)] = -2
        lanes.append(x_out.tolist())
    return lanes


def tusimple_record(seg: np.ndarray, gt_record: Mapping[str, Any], run_time: float, *,
                    geometry: str | Geometry = "laneaf-tusimple", notes: list[str] | None = None) -> dict[str, Any]:
    """One line of the TuSimple ``outputs.json`` as ``infer_tusimple.py`` writes it.

    The ground-truth record (``raw_file``, ``h_samples``, ...) is copied, ``run_time`` is set (clamped to
    200 ms, which the official evaluator accepts) and ``lanes`` is replaced by :func:`tusimple_lanes`.

    >>> seg = np.zeros((88, 160), np.uint8)
    >>> tusimple_record(seg, {"lanes": [], "h_samples": [710], "raw_file": "clips/a/20.jpg"}, 350.0)
    {'lanes': [], 'h_samples': [710], 'raw_file': 'clips/a/20.jpg', 'run_time': 200}
    """
    if "h_samples" not in gt_record:
        raise ValueError("tusimple_record: the ground-truth record has no 'h_samples'")
    rec = dict(gt_record)
    rec["run_time"] = _TUSIMPLE_MAX_RUN_TIME if run_time > _TUSIMPLE_MAX_RUN_TIME else run_time
    rec["lanes"] = tusimple_lanes(seg, rec["h_samples"], geometry=geometry, notes=notes)
    return rec


def llamas_match(seg: np.ndarray, *, geometry: str | Geometry = "laneaf-llamas", max_lanes: int = 4,
                 notes: list[str] | None = None) -> np.ndarray:
    """``match_multi_class`` of ``datasets/llamas.py``: keep the largest ids and relabel them left to right.

    The ``max_lanes`` largest ids by pixel count are ordered by the median of the columns they occupy and
    relabelled 1..n; other ids become 0.  Returns int64 (the original works on ``seg.astype(np.int64)``).

    >>> seg = np.zeros((88, 160), np.uint8); seg[:, 100] = 7; seg[:, 20] = 9
    >>> sorted(set(llamas_match(seg)[0].tolist()))
    [0, 1, 2]
    """
    g = get_geometry(geometry)
    pred = _check_seg(seg, g).astype(np.int64)
    pred_ids = _present_ids(pred)
    if pred_ids.size == 0:
        return pred
    counts = np.bincount(pred.ravel())[pred_ids]
    ranked = pred_ids[np.argsort(counts)[::-1]]
    if ranked.size > max_lanes:
        if notes is not None:
            notes.append("Detected more than 4 lanes")
        ranked = ranked[:max_lanes]
    elif ranked.size < max_lanes and notes is not None:
        notes.append("Detected fewer than 4 lanes")
    occupied = np.zeros((int(pred.max()) + 1, pred.shape[1]), dtype=bool)
    rr, cc = np.nonzero(pred)
    occupied[pred[rr, cc], cc] = True
    medians = np.array([np.median(np.flatnonzero(occupied[i])) for i in ranked.tolist()])
    ranked = ranked[np.argsort(medians)]
    lut = np.zeros(int(pred.max()) + 1, dtype=np.int64)
    lut[ranked] = np.arange(1, len(ranked) + 1)
    return lut[pred]


def llamas_lanes(matched: np.ndarray, *, geometry: str | Geometry = "laneaf-llamas", min_rows: int = 10,
                 sample_ys: Sequence[int] = LLAMAS_SAMPLE_YS) -> dict[str, list[float]]:
    """The LLAMAS JSON lanes of a matched map (``get_lanes_llamas``): ``{name: [x or -1 per sample row]}``.

    The name is ``LLAMAS_LANE_NAMES[k]`` for the k-th present id (ascending), so a lane dropped for having fewer
    than ``min_rows`` rows still uses up its name.

    >>> m = np.zeros((88, 160), np.int64); m[40:88, 80] = 2
    >>> out = llamas_lanes(m)
    >>> list(out), out["l1"][0], out["l1"][100], out["l1"][-1]
    (['l1'], -1, 638.0, -1)
    """
    g = get_geometry(geometry)
    matched = _check_seg(matched, g, "matched")
    ids = _present_ids(matched)
    if len(ids) > len(LLAMAS_LANE_NAMES):
        raise ValueError(f"llamas_lanes: {len(ids)} lane ids, at most {len(LLAMAS_LANE_NAMES)} "
                         "(apply llamas_match first)")
    y_out = np.array(sample_ys)
    out: dict[str, list[float]] = {}
    for name, cs in zip(LLAMAS_LANE_NAMES, _splines(matched, ids, g, min_rows), strict=False):
        if cs is None:
            continue
        x_out = cs(y_out)
        out[name] = [-1 if x != x else x for x in x_out.tolist()]
    return out


def llamas_lines(matched: np.ndarray, *, geometry: str | Geometry = "laneaf-llamas") -> str:
    """The LLAMAS CULane-format ``.lines.txt`` text of ``infer_llamas.py`` (>= 10 rows, y = 300..716).

    >>> m = np.zeros((88, 160), np.int64); m[85:88, 80] = 1
    >>> llamas_lines(m)
    ''
    """
    return culane_lines(culane_lanes(matched, geometry=geometry, min_rows=10, sample_ys=LLAMAS_SAMPLE_YS))


# ---------------------------------------------------------------------------------------------------------------
# the benchmarks' lane writers (BenchmarkSpec.lane_writer): a decoded instance map -> a prediction Frame


def culane_prediction(instance: np.ndarray, frame: Frame, geometry: Geometry, *, min_rows: int | None = None,
                      run_time: float | None = None) -> Frame:
    """``infer_culane.py``: :func:`culane_lanes` (>= 20 rows unless ``min_rows``) as a prediction frame of
    ``frame``'s image (``run_time`` is not used)."""
    lanes = culane_lanes(instance, geometry=geometry, min_rows=20 if min_rows is None else min_rows)
    return Frame(frame.image_path, frame.image_size, lanes)


def llamas_prediction(instance: np.ndarray, frame: Frame, geometry: Geometry, *, min_rows: int | None = None,
                      run_time: float | None = None) -> Frame:
    """``infer_llamas.py``: :func:`llamas_match`, then the CULane format at y = 300..716 (>= 10 rows unless
    ``min_rows``), as a prediction frame (``run_time`` is not used)."""
    matched = llamas_match(instance, geometry=geometry)
    lanes = culane_lanes(matched, geometry=geometry, min_rows=10 if min_rows is None else min_rows,
                         sample_ys=LLAMAS_SAMPLE_YS)
    return Frame(frame.image_path, frame.image_size, lanes)


def tusimple_prediction(instance: np.ndarray, frame: Frame, geometry: Geometry, *, min_rows: int | None = None,
                        run_time: float | None = None) -> Frame:
    """``infer_tusimple.py``: :func:`tusimple_lanes` at ``frame``'s ``h_samples`` (>= 10 rows unless ``min_rows``)
    as a prediction frame with ``h_samples`` and ``run_time`` (ms, clamped to 200) when given."""
    rows = frame.attrs.get("h_samples")
    if rows is None:
        raise ValueError(f"Frame {frame.image_path!r}: TuSimple predictions need the ground truth's h_samples")
    xs = tusimple_lanes(instance, rows, geometry=geometry, min_rows=10 if min_rows is None else min_rows)
    ys = np.asarray(rows, dtype=np.float64)
    lanes = []
    for x in xs:
        x = np.asarray(x, dtype=np.float64)
        keep = x != -2
        lanes.append(np.column_stack([x[keep], ys[keep]]))
    attrs: dict[str, Any] = {"h_samples": list(rows)}
    if run_time is not None:
        # infer_tusimple.py: LaneEval rejects > 200
        attrs["run_time"] = _TUSIMPLE_MAX_RUN_TIME if run_time > _TUSIMPLE_MAX_RUN_TIME else run_time
    return Frame(frame.image_path, frame.image_size, lanes, None, attrs)
