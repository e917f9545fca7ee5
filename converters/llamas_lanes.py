"""The official LLAMAS per-row lane derivation, as pure functions over marker arrays.

Every LLAMAS metric starts from the same cleaned label (karstenBehrendt/unsupervised_llamas
``label_scripts/label_file_scripts.py: read_json``) and the lane F1 and lane regression metrics from the same
per-row x values (``label_scripts/spline_creator.py: get_horizontal_values_for_four_lanes``).  This module
reimplements those steps, number for number:

1. :func:`drop_reason` -- ``read_json`` drops lanes whose ``pixel_start.y`` span (max - min over the markers) is
   under 20 px, then lanes with fewer than 2 markers.  A lane with no marker at all makes the original fail
   (``min()`` of an empty list); here that raises :class:`OfficialToolError`.
2. :func:`fix_lane_names` -- ``_fix_lane_names`` sorts the remaining ids as strings and renumbers ``l*`` and
   ``r*`` from 0 (``l0, l2, r1, r3`` becomes ``l0, l1, r0, r1``; ``l10`` sorts before ``l2``).
3. :func:`extend_lane` -- ``_extend_lane`` takes the marker nearest to the camera (smallest ``world_start.z``
   among the markers that are neither horizontal nor vertical in pixels), extends its pixel line to the bottom
   row 716 (or to the image side it leaves through) and puts a fake marker from there to that marker's start.
4. :func:`sample_points` -- ``_sample_points`` collects ``pixel_start.x`` at row ``pixel_start.y`` for every
   marker, plus the rounded points along each marker taller than 2 rows (Python 3 ``round``: half to even),
   averages the values of each row and fills the rows between the first and the last set row with the original's
   step-by-step linear recurrence (not a closed-form interpolation: the float results differ in the last bit).
   Rows outside stay -1.

The result of one lane is an array of 717 x values, -1 where the lane has no value (:func:`lane_row_values`).

Where the original crashes, :class:`OfficialToolError` says so and names the exception the original raises
(``original``).  One deliberate difference: a marker row outside 0..716 always raises here, while the original
raises (and stops in ``pdb``) for rows >= 717 but silently indexes from the end of the row list for negative rows.

Examples
--------
>>> ps = np.array([[100, 600], [200, 500]]); pe = np.array([[150, 550], [250, 450]])
>>> values = sample_points(ps, pe)
>>> values[598:603].tolist(), values[450].tolist(), int((values != -1).sum())
([102.0, 101.0, 100.0, -1.0, -1.0], 250.0, 151)
>>> fix_lane_names(["l3", "l2", "l0", "r0", "r2"])
['l2', 'l1', 'l0', 'r0', 'r1']
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from lanebench.jit import kernels

__all__ = [
    "IMAGE_HEIGHT", "IMAGE_WIDTH", "FOUR_LANES", "MIN_LANE_HEIGHT", "MIN_MARKERS", "REASON_FEW_MARKERS",
    "REASON_SHORT", "DerivationError", "LaneMarkers", "drop_reason", "extend_lane",
    "fix_lane_names", "four_lane_values", "lane_row_values", "lanes_row_values", "points_to_row_values",
    "row_values_to_points", "sample_points",
]

IMAGE_HEIGHT = 717  # unsupervised_llamas common/constants.py
IMAGE_WIDTH = 1276
MIN_LANE_HEIGHT = 20  # read_json(min_lane_height=20)
MIN_MARKERS = 2  # _filter_few_markers(min_markers=2)
FOUR_LANES = ("l1", "l0", "r0", "r1")  # the order get_horizontal_values_for_four_lanes returns

REASON_SHORT = "lane under 20 px tall (official read_json)"
REASON_FEW_MARKERS = "lane with fewer than 2 markers (official read_json)"


class DerivationError(ValueError):
    """The official scripts cannot derive a lane from these markers.

    ``original`` names the exception the original raises there (``"ValueError"``, ``"ZeroDivisionError"``,
    ...), or is ``None`` where the original goes on with a meaningless result that lanebench refuses (a
    negative marker row); ``marker`` is the index of the marker concerned and ``lane`` the index of the lane
    among those derived together, when known.
    """

    def __init__(self, reason: str, *, original: str | None, marker: int | None = None,
                 lane: int | None = None) -> None:
        self.reason = reason
        self.original = original
        self.marker = marker
        self.lane = lane
        super().__init__(reason)


_MARKER_ARRAYS = (("pixel_start", 2, np.dtype(np.int64)), ("pixel_end", 2, np.dtype(np.int64)),
                  ("world_start", 3, np.dtype(np.float64)), ("world_end", 3, np.dtype(np.float64)))


@dataclass(frozen=True, eq=False)
class LaneMarkers:
    """The markers of one lane as arrays (values already parsed as the original parses them).

    Parameters
    ----------
    pixel_start, pixel_end:
        int64 arrays of shape ``(M, 2)``: ``(x, y)`` of each marker's pixel start and end (``int()`` of the
        label's strings).
    world_start, world_end:
        float64 arrays of shape ``(M, 3)``: ``(x, y, z)`` in metres, camera coordinates (``float()``).
    """

    pixel_start: np.ndarray
    pixel_end: np.ndarray
    world_start: np.ndarray
    world_end: np.ndarray

    def __post_init__(self) -> None:
        for name, cols, dtype in _MARKER_ARRAYS:
            arr = getattr(self, name)
            # (arrays already of the dtype and shape, as the label parser makes them, are kept as they are: the
            # conversion was ~40 % of making a lane's markers)
            if not (type(arr) is np.ndarray and arr.dtype == dtype and arr.ndim == 2 and arr.shape[1] == cols):
                object.__setattr__(self, name, np.asarray(arr, dtype=dtype).reshape(-1, cols))
        if not (len(self.pixel_start) == len(self.pixel_end) == len(self.world_start) == len(self.world_end)):
            raise ValueError("LaneMarkers: all four arrays need one row per marker")

    def __len__(self) -> int:
        return len(self.pixel_start)


def drop_reason(pixel_start_y: np.ndarray) -> str | None:
    """Why ``read_json`` drops a lane with these ``pixel_start.y`` values, or ``None`` when it keeps it.

    The height rule comes first (``_filter_lanes_by_size`` runs before ``_filter_few_markers``), so a single
    marker is always dropped as too short.  An empty lane raises :class:`DerivationError` (the original fails
    with ``ValueError: min() arg is an empty sequence``).

    >>> drop_reason(np.array([400, 430])), drop_reason(np.array([400, 410])), drop_reason(np.array([500]))
    (None, 'lane under 20 px tall (official read_json)', 'lane under 20 px tall (official read_json)')
    """
    ys = np.asarray(pixel_start_y).tolist()  # (a lane has a few markers: Python's max and min are faster)
    if not ys:
        raise DerivationError("the lane has an empty marker list", original="ValueError")
    if int(max(ys)) - int(min(ys)) < MIN_LANE_HEIGHT:
        return REASON_SHORT
    if len(ys) < MIN_MARKERS:  # unreachable after the height rule, kept to mirror the original's two filters
        return REASON_FEW_MARKERS
    return None


def fix_lane_names(lane_ids: Sequence[str]) -> list[str]:
    """The ids ``_fix_lane_names`` gives the kept lanes, in the same order as ``lane_ids``.

    Ids are sorted as strings and each ``l*`` / ``r*`` gets the next ``l<n>`` / ``r<n>``.  A repeated id maps to
    the name given to its last copy (the original builds the mapping with a dict).  An id that starts with
    neither ``l`` nor ``r`` raises :class:`DerivationError` (the original fails with ``KeyError``).

    >>> fix_lane_names(["l2", "l0", "r1", "r3"])
    ['l1', 'l0', 'r0', 'r1']
    >>> fix_lane_names(["l10", "l2", "l0", "l1"])
    ['l2', 'l3', 'l0', 'l1']
    >>> fix_lane_names(["l0", "l0"])
    ['l1', 'l1']
    """
    counters = {"l": 0, "r": 0}
    mapping: dict[str, str] = {}
    for key in sorted(lane_ids):
        side = key[:1]
        if side in counters:
            mapping[key] = f"{side}{counters[side]}"
            counters[side] += 1
    missing = [key for key in lane_ids if key not in mapping]
    if missing:
        raise DerivationError(f"lane id {missing[0]!r} starts with neither 'l' nor 'r'",
                              original="IndexError" if missing[0] == "" else "KeyError")
    return [mapping[key] for key in lane_ids]


def extend_lane(markers: LaneMarkers) -> tuple[np.ndarray, np.ndarray]:
    """``_extend_lane``: the lane's pixel starts and ends with the fake extension marker put first.

    Returns ``(pixel_start, pixel_end)``, int64 arrays of shape ``(M + 1, 2)`` (or the lane's own arrays when
    the nearest marker has ``world_start.z < 0``, where the original returns the lane unchanged).  Raises
    :class:`DerivationError` where the original crashes: no marker with both a pixel x and a pixel y change
    (``ValueError`` from ``min()``), or a nearest marker whose world start and end have the same z
    (``ZeroDivisionError``).

    >>> m = LaneMarkers([[400, 600], [450, 550]], [[420, 580], [470, 530]], [[0, 0, 5], [0, 0, 9]],
    ...                 [[0, 0, 7], [0, 0, 11]])
    >>> ps, pe = extend_lane(m)
    >>> ps[0].tolist(), pe[0].tolist()
    ([284, 716], [400, 600])
    """
    ps, pe, _ = _extend_lanes([markers])
    return ps, pe


def _extend_lanes(lanes: Sequence[LaneMarkers]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`extend_lane` for several lanes at once: all markers stacked, fakes first, and each marker's lane."""
    counts = np.array([len(m) for m in lanes], dtype=np.int64)
    lane_of = np.repeat(np.arange(len(lanes)), counts)
    ps = np.concatenate([m.pixel_start for m in lanes]) if lanes else np.empty((0, 2), np.int64)
    pe = np.concatenate([m.pixel_end for m in lanes]) if lanes else np.empty((0, 2), np.int64)
    wsz = np.concatenate([m.world_start[:, 2] for m in lanes]) if lanes else np.empty(0)
    wez = np.concatenate([m.world_end[:, 2] for m in lanes]) if lanes else np.empty(0)
    usable = np.flatnonzero((ps[:, 1] != pe[:, 1]) & (ps[:, 0] != pe[:, 0]))
    # per lane, the first usable marker with the smallest world_start.z (min(..., key=z) keeps the first of ties)
    order = usable[np.lexsort((usable, wsz[usable], lane_of[usable]))]
    first = np.ones(order.size, dtype=bool)
    first[1:] = lane_of[order[1:]] != lane_of[order[:-1]]
    nearest = np.full(len(lanes), -1, dtype=np.int64)
    nearest[lane_of[order[first]]] = order[first]
    for k in np.flatnonzero(nearest < 0).tolist():
        raise DerivationError("no marker of the lane has both a pixel x and a pixel y change, so the official "
                              "_extend_lane finds no marker to extend", original="ValueError", lane=k)
    flat = np.zeros(len(lanes), dtype=np.int64)  # marker index within its lane
    flat[:] = nearest - (np.cumsum(counts) - counts)
    extend = wsz[nearest] >= 0  # "if closest_marker['world_start']['z'] < 0: return lane"
    zero_div = extend & (wez[nearest] == wsz[nearest])
    for k in np.flatnonzero(zero_div).tolist():
        raise DerivationError(f"marker {int(flat[k])} nearest to the camera has world_start.z == world_end.z, so "
                              "the official _extend_lane divides by zero", original="ZeroDivisionError",
                              marker=int(flat[k]), lane=k)
    near = nearest[extend]
    sx, sy = ps[near, 0], ps[near, 1]
    ex, ey = pe[near, 0], pe[near, 1]
    x_gradient = (ex - sx) / (ey - sy)  # Python int / int and numpy int64 / int64 round alike (|v| < 2**53)
    y_gradient = (ey - sy) / (ex - sx)
    zero_x = sx + (716 - sy) * x_gradient
    left = zero_x < 0
    right = ~left & (zero_x > 1276)
    fake_x = np.where(left, 0.0, np.where(right, 1276.0, zero_x))
    fake_y = np.where(left, sy - sx * y_gradient, np.where(right, sy + (1276 - sx) * y_gradient, 716.0))
    fake_start = np.stack([np.rint(fake_x), np.rint(fake_y)], axis=1).astype(np.int64)  # ir(): half to even
    fake_end = ps[near]
    all_ps = np.concatenate([fake_start, ps])
    all_pe = np.concatenate([fake_end, pe])
    all_lane = np.concatenate([np.flatnonzero(extend), lane_of])
    return all_ps, all_pe, all_lane


def _fill_gaps(values: np.ndarray, is_set: np.ndarray, *, jit: bool | None = None) -> None:
    """The original's gap filling between the first and the last set row of each lane, in place.

    ``values`` and ``is_set`` have shape ``(K, 717)``.  Row ``r`` of a gap that ends at the set row ``n`` gets
    ``v[r-1] + (v[n] - v[r-1]) / (n - r + 1)``, one row after the other, exactly as ``_sample_points`` computes
    it (each row depends on the previous, rounded one; a closed-form interpolation differs in the last bit).
    ``jit``: the numba loop of :mod:`.llamas_lanes_jit` when numba can be imported (``None``; ``LANEBENCH_JIT=0``
    turns it off), never (``False``, the Python loop below), always (``True``); the same bits.
    """
    mod = kernels("lanebench.converters.llamas_lanes_jit", jit)
    if mod is not None:
        mod.fill_gaps(values, is_set)
        return
    idx = np.flatnonzero(is_set.ravel())
    gaps = np.flatnonzero((np.diff(idx) > 1) & (idx[1:] // IMAGE_HEIGHT == idx[:-1] // IMAGE_HEIGHT))
    if gaps.size == 0:
        return
    flat = values.reshape(-1)
    vals = flat.tolist()
    for start, stop in zip(idx[gaps].tolist(), idx[gaps + 1].tolist(), strict=True):
        prev = vals[start]
        target = vals[stop]
        out = []
        for d in range(stop - start, 1, -1):  # row r = stop + 1 - d: v[r] = v[r-1] + (v[stop] - v[r-1]) / d
            prev = prev + (target - prev) / d
            out.append(prev)
        vals[start + 1:stop] = out
    flat[:] = vals


def _out_of_rows(row: int, lane: int) -> DerivationError:
    # rows >= 717: IndexError (the original then stops in pdb); negative rows: the original silently indexes
    # from the end of its row list, which lanebench refuses (original=None: not a crash of the original)
    return DerivationError(f"a marker reaches pixel row {row}, outside the image rows 0..716",
                           original="IndexError" if row >= IMAGE_HEIGHT else None, lane=lane)


def _sample(ps: np.ndarray, pe: np.ndarray, lane_of: np.ndarray, n_lanes: int) -> np.ndarray:
    height = ps[:, 1] - pe[:, 1]
    tall = np.flatnonzero(height > 2)
    # the range check comes before any row is built (a marker at row 1e8 would otherwise allocate 1e8 samples):
    # the first row out of range in the original's order is a start row, else the -1 that the first marker
    # reaching above the image walks into (its rows go down from an in-range start)
    bad = np.flatnonzero((ps[:, 1] < 0) | (ps[:, 1] >= IMAGE_HEIGHT))
    if bad.size:
        raise _out_of_rows(int(ps[bad[0], 1]), int(lane_of[bad[0]]))
    up = tall[pe[tall, 1] < 0]
    if up.size:
        raise _out_of_rows(-1, int(lane_of[up[0]]))
    rows = [ps[:, 1]]
    xs = [ps[:, 0].astype(np.float64)]
    lanes = [lane_of]
    if tall.size:
        h = height[tall]
        owner = np.repeat(tall, h + 1)
        step = np.arange(owner.size) - np.repeat(np.cumsum(h + 1) - (h + 1), h + 1)
        slope = ((pe[tall, 0] - ps[tall, 0]) / h)[np.repeat(np.arange(tall.size), h + 1)]
        # x = start.x + slope * step_size * i with step_size == 1.0, and y = start.y - i exactly
        rows.append(ps[owner, 1] - step)
        xs.append(np.rint(ps[owner, 0] + slope * step))  # ir(): round half to even
        lanes.append(lane_of[owner])
    all_rows = np.concatenate(rows)
    all_lanes = np.concatenate(lanes)
    cells = all_lanes * IMAGE_HEIGHT + all_rows
    size = n_lanes * IMAGE_HEIGHT
    counts = np.bincount(cells, minlength=size)
    sums = np.bincount(cells, weights=np.concatenate(xs), minlength=size)  # integer sums: exact
    values = np.full(size, -1.0)
    has = counts > 0
    values[has] = sums[has] / counts[has]
    values = values.reshape(n_lanes, IMAGE_HEIGHT)
    is_set = values != -1  # an average of exactly -1 reads as "unset" in the original too
    for k in np.flatnonzero(~is_set.any(axis=1)).tolist():
        raise DerivationError("every row of the lane averages to -1, the original's 'no value' mark",
                              original="IndexError", lane=k)
    _fill_gaps(values, is_set)
    return values


def sample_points(pixel_start: np.ndarray, pixel_end: np.ndarray) -> np.ndarray:
    """``_sample_points(lane, ypp=1)``: one x per image row, -1 where there is none.

    Parameters
    ----------
    pixel_start, pixel_end:
        int arrays of shape ``(M, 2)``, the ``(x, y)`` of each marker (the fake extension marker included).

    Returns
    -------
    ndarray of shape (717,)
        float64 x value per row; -1 outside the rows between the first and the last set row.

    Raises :class:`DerivationError` when a row the original indexes lies outside 0..716.
    """
    ps = np.asarray(pixel_start, dtype=np.int64).reshape(-1, 2)
    pe = np.asarray(pixel_end, dtype=np.int64).reshape(-1, 2)
    return _sample(ps, pe, np.zeros(len(ps), dtype=np.int64), 1)[0]


def lane_row_values(markers: LaneMarkers) -> np.ndarray:
    """The 717 per-row x values of one kept lane (``_lane_points_fit``: extend, then sample); -1 = no value."""
    return lanes_row_values([markers])[0]


def lanes_row_values(lanes: Sequence[LaneMarkers]) -> np.ndarray:
    """:func:`lane_row_values` of several lanes at once, shape ``(K, 717)``.

    A :class:`DerivationError` carries the index of the failing lane in ``lane``.
    """
    if not lanes:
        return np.empty((0, IMAGE_HEIGHT))
    ps, pe, lane_of = _extend_lanes(lanes)
    return _sample(ps, pe, lane_of, len(lanes))


def four_lane_values(lane_ids: Sequence[str], values: Sequence[np.ndarray]) -> np.ndarray:
    """``get_horizontal_values_for_four_lanes``: rows of ``[l1, l0, r0, r1]``, all -1 for a lane not present.

    ``lane_ids`` are the renamed ids; when two lanes share one, the last wins (the original keys a dict by id).

    >>> four_lane_values(["l0", "r0"], [np.zeros(717), np.ones(717)])[:, 0].tolist()
    [-1.0, 0.0, 1.0, -1.0]
    """
    out = np.full((len(FOUR_LANES), IMAGE_HEIGHT), -1.0)
    for lane_id, vals in zip(lane_ids, values, strict=True):
        if lane_id in FOUR_LANES:
            out[FOUR_LANES.index(lane_id)] = vals
    return out


def row_values_to_points(values: np.ndarray) -> np.ndarray:
    """The ``(x, y)`` points of a 717-row value array: one point per row whose value is not -1, top to bottom.

    >>> row_values_to_points(np.array([-1.0, 5.0, 5.5, -1.0])).tolist()
    [[5.0, 1.0], [5.5, 2.0]]
    """
    values = np.asarray(values, dtype=np.float64)
    rows = np.flatnonzero(values != -1)
    return np.stack([values[rows], rows.astype(np.float64)], axis=1)


def points_to_row_values(points: np.ndarray) -> np.ndarray:
    """The inverse of :func:`row_values_to_points`: a 717-row array, -1 where the lane has no point.

    Every ``y`` must be an integer row in 0..716, each at most once (``ValueError`` otherwise).

    >>> points_to_row_values(np.array([[5.0, 1.0], [5.5, 2.0]]))[:4].tolist()
    [-1.0, 5.0, 5.5, -1.0]
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    ys = pts[:, 1]
    rows = ys.astype(np.int64)
    if (rows != ys).any() or (rows < 0).any() or (rows >= IMAGE_HEIGHT).any():
        raise ValueError("a LLAMAS lane needs integer y values in 0..716 (one x per image row)")
    if rows.size > 1 and not (np.diff(rows) > 0).all() and np.unique(rows).size != rows.size:
        raise ValueError("a LLAMAS lane has at most one point per image row")
    out = np.full(IMAGE_HEIGHT, -1.0)
    out[rows] = pts[:, 0]
    return out
