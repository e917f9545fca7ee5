"""OpenLane 2D lane evaluation exactly as the official tool (OpenDriveLab/OpenLane ``eval/LANE_evaluation/lane2d``)
computes it.

The official tool is the SCNN CULane C++ evaluator with a JSON reader and a category check, so the scoring is
lanebench's CULane pieces, called through their public functions: the C++ natural cubic spline
(:func:`~lanebench.evaluators.culane_spline.interpolate_lanes`), OpenCV 4.6 ``cv::line`` drawing
(:class:`~lanebench.evaluators.culane_raster.Rasteriser`, :func:`~lanebench.evaluators.culane_raster.iou_matrix`)
and the C++'s own Kuhn-Munkres (:func:`~lanebench.evaluators.culane_km.km_match`).  What OpenLane adds, reproduced
here and in :mod:`.openlane2d_io`:

* lanes are read from per-frame JSON with the bundled cJSON's rules; a missing or invalid file, or no
  ``lane_lines``, is an image without lanes (silently in the C++; counted and reported here), lanes whose
  ``uv[0]`` has fewer than 2 points are skipped, not counted (``read_lane_file``'s ``continue``);
* the points of each lane are sorted by v (``std::sort`` with ``lessmark``) before the spline;
* **the category gate**: unless ``-k`` is given, a GT/prediction pair whose categories differ (as ``uint8``) has
  similarity 0 (``Counter::count_im_pair``; the variable is named ``category_flag`` and is *true* when the check
  is off); ``category=False`` here, ``--ignore-category`` on the command line, is ``-k``;
* defaults: lane width 30, IoU threshold 0.3, canvas 1920 x 1280; no coordinate scaling.

A matched pair is a TP when its IoU is strictly above the threshold; ``fp = #pred - tp``, ``fn = #gt - tp`` per
image, summed over the list (the tool's OpenMP loop sums in any order: the same integers).  Precision and recall
are -1 when undefined and F = ``2PR / (P + R)`` without a guard, printed with 6 significant digits
(:class:`~lanebench.evaluators.culane.Counts`).  The IoU matrices and matches do not depend on the threshold, so
many thresholds cost one pass.  The tool's images are only used by its always-on visualisation (which aborts when an
image is missing); no image is read here.

Scenarios: OpenLane's six test cases (``lane3d_1000/test/1000_<scenario>.txt`` lists) are groups of the result
like CULane's categories (:func:`evaluate_scenarios`); ``total`` is the main list when one is given, else every
entry of the scenario lists (an image in two lists counts twice, as two runs of the tool would count it).
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lanebench.converters.openlane2d import SCENARIO_TITLES, SCENARIOS, scenario_list_names
from lanebench.errors import LaneFormatError
from lanebench.evaluation import summary_frame
from lanebench.evaluators.culane import (  # the C++ is CULane's: its keys, floats and doubled-slash rule too
    Counts,
    _json_float,
    _norm_key,
    _tkey,
    format_cpp,
    parse_iou_thresholds,
    raster_table,
)
from lanebench.evaluators.culane_km import km_matches
from lanebench.evaluators.culane_raster import (
    LaneRaster,
    Rasteriser,
    block_iou_values,
    far_vertices,
    iou_matrices,
    iou_tuples,
    lane_vertices,
)
from lanebench.evaluators.culane_spline import interpolate_lanes
from lanebench.evaluators.openlane2d_io import (
    INVALID,
    MISSING,
    NO_LANE_LINES,
    OK,
    UNKNOWN_CATEGORY,
    LaneFile,
    cpp_category,
    json_name,
    lanes_from_points,
    list_entries,
    read_lane_file,
)
from lanebench.frame import frames_by_path
from lanebench.parallel import run_chunked

__all__ = [
    "DEFAULT_SIZE", "DEFAULT_THRESHOLDS", "DEFAULT_WIDTH", "SCENARIOS", "TOTAL", "VERSION", "FrameScore", "Result",
    "add_arguments", "evaluate", "evaluate_files", "evaluate_scenarios", "run_cli", "score_images", "show_matches",
    "table_metrics", "validation_metrics", "result_metrics",
]

VERSION = "1"
DATASET = "openlane2d"
TOTAL = "total"
#: ``-t`` default of ``evaluate.cpp`` (its help text says 0.4; the code and the README use 0.3).
DEFAULT_THRESHOLDS: tuple[float, ...] = (0.3,)
#: ``-r`` x ``-c`` default: ``(H, W)`` = (1280, 1920).
DEFAULT_SIZE: tuple[int, int] = (1280, 1920)
#: ``-w`` default (its help text says 10; the code and the README use 30).
DEFAULT_WIDTH = 30

_STATUS_WORDS = {MISSING: "could not be opened", INVALID: "are not valid JSON (cJSON)",
                 NO_LANE_LINES: "have no 'lane_lines' array"}


# ---------------------------------------------------------------------------------------------------------------
# per-image results
# ---------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FrameScore:
    """One list entry: the similarity matrix (GT x predictions, after the category gate), the KM match, the
    groups it counts in, and what the reader met.

    ``match[i]`` is the prediction matched to GT lane ``i`` or -1 (threshold independent).  ``gt_status`` /
    ``pred_status``: :data:`~.openlane2d_io.OK`, ``MISSING``, ``INVALID`` or ``NO_LANE_LINES``;
    ``gt_skipped`` / ``pred_skipped``: lanes of fewer than 2 points the C++ passes over.
    """

    image_path: str
    groups: tuple[str, ...]
    num_gt: int
    num_pred: int
    iou: tuple[tuple[float, ...], ...]
    match: tuple[int, ...]
    gt_status: str = OK
    pred_status: str = OK
    gt_skipped: int = 0
    pred_skipped: int = 0

    def tp_at(self, threshold: float) -> int:
        """True positives at one IoU threshold (``similarity > sim_threshold``)."""
        return sum(1 for i, j in enumerate(self.match) if j >= 0 and self.iou[i][j] > threshold)

    def counts(self, threshold: float) -> Counts:
        """TP / FP / FN of this image at one threshold."""
        tp = self.tp_at(threshold)
        return Counts(tp, self.num_pred - tp, self.num_gt - tp)

    def record(self, thresholds: Sequence[float]) -> dict[str, Any]:
        """A JSON-serialisable row (``image_path`` first): counts per threshold, file status, matches, IoUs."""
        scen = [g for g in self.groups if g != TOTAL]
        row: dict[str, Any] = {"image_path": self.image_path, "gt_lanes": self.num_gt, "pred_lanes": self.num_pred,
                               "scenario": ",".join(scen) or None}
        for t in thresholds:
            c = self.counts(t)
            k = _tkey(t)
            row[f"tp@{k}"], row[f"fp@{k}"], row[f"fn@{k}"] = c.tp, c.fp, c.fn
        row["gt_file"], row["pred_file"] = self.gt_status, self.pred_status
        row["gt_lanes_skipped"], row["pred_lanes_skipped"] = self.gt_skipped, self.pred_skipped
        row["matches"] = [[i, j, _json_float(self.iou[i][j])] for i, j in enumerate(self.match) if j >= 0]
        row["iou"] = [[_json_float(v) for v in r] for r in self.iou]
        return row


# ---------------------------------------------------------------------------------------------------------------
# the aggregated result
# ---------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Result:
    """OpenLane 2D counts per group (``total`` and each scenario present) and per IoU threshold.

    ``counts[group][threshold]`` is a :class:`~lanebench.evaluators.culane.Counts`; ``frames`` the per-entry
    results; :meth:`merge` adds results over other entries.  :meth:`warnings` says what the official tool would
    have passed over silently.
    """

    thresholds: tuple[float, ...]
    counts: Mapping[str, Mapping[float, Counts]]
    frames: tuple[FrameScore, ...] = ()
    params: Mapping[str, Any] = field(default_factory=dict)

    @classmethod
    def from_frames(cls, frames: Iterable[FrameScore], thresholds: Sequence[float],
                    params: Mapping[str, Any] | None = None) -> Result:
        """Sum per-entry results (groups: ``total``, then the scenarios in :data:`SCENARIOS` order, then others)."""
        frames = tuple(frames)
        thresholds = tuple(thresholds)
        names = {g for f in frames for g in f.groups}
        order = [TOTAL] + [s for s in SCENARIOS if s in names] + sorted(names - set(SCENARIOS) - {TOTAL})
        vals, owner = [], []
        for k, f in enumerate(frames):
            for i, j in enumerate(f.match):
                if j >= 0:
                    vals.append(f.iou[i][j])
                    owner.append(k)
        n = len(frames)
        v = np.asarray(vals, dtype=np.float64)
        o = np.asarray(owner, dtype=np.int64)
        tp = (np.stack([np.bincount(o, weights=v > t, minlength=n) for t in thresholds]) if n
              else np.zeros((len(thresholds), 0)))
        n_gt = np.array([f.num_gt for f in frames], dtype=np.int64)
        n_pred = np.array([f.num_pred for f in frames], dtype=np.int64)
        counts: dict[str, dict[float, Counts]] = {}
        for g in order:
            sel = np.array([g in f.groups for f in frames], dtype=bool)
            if g != TOTAL and not sel.any():
                continue
            t_sum = tp[:, sel].sum(axis=1).round().astype(np.int64) if n else np.zeros(len(thresholds), np.int64)
            gs, ps = int(n_gt[sel].sum()) if n else 0, int(n_pred[sel].sum()) if n else 0
            counts[g] = {t: Counts(int(x), ps - int(x), gs - int(x)) for t, x in zip(thresholds, t_sum,
                                                                                       strict=True)}
        return cls(thresholds, counts, frames, dict(params or {}))

    def merge(self, other: Result) -> Result:
        """The result over both results' entries (same thresholds and parameters needed)."""
        if self.thresholds != other.thresholds:
            raise ValueError(f"cannot merge results over different IoU thresholds: {self.thresholds} and "
                             f"{other.thresholds}")
        if dict(self.params) != dict(other.params):
            raise ValueError(f"cannot merge results with different parameters: {dict(self.params)} and "
                             f"{dict(other.params)}")
        return Result.from_frames(self.frames + other.frames, self.thresholds, self.params)

    # -- lookups ----------------------------------------------------------------------------------------------
    @property
    def primary_threshold(self) -> float:
        """The threshold the table shows first: 0.3 (the tool's default) when present, else the first."""
        return 0.3 if 0.3 in self.thresholds else self.thresholds[0]

    def get(self, group: str = TOTAL, threshold: float | None = None) -> Counts:
        """Counts of one group at one threshold (default: :attr:`primary_threshold`)."""
        t = self.primary_threshold if threshold is None else threshold
        if group not in self.counts:
            raise KeyError(f"no group {group!r}; have: {', '.join(self.counts)}")
        if t not in self.counts[group]:
            raise KeyError(f"no IoU threshold {t}; have: {', '.join(map(_tkey, self.thresholds))}")
        return self.counts[group][t]

    def file_problems(self) -> dict[str, int]:
        """How many entries had each reading problem, e.g. ``{"pred missing": 3, "gt lanes skipped": 2}``."""
        out: dict[str, int] = {}
        for f in self.frames:
            for side, status, skipped in (("gt", f.gt_status, f.gt_skipped), ("pred", f.pred_status,
                                                                                f.pred_skipped)):
                if status != OK:
                    out[f"{side} {status}"] = out.get(f"{side} {status}", 0) + 1
                if skipped:
                    out[f"{side} lanes skipped"] = out.get(f"{side} lanes skipped", 0) + skipped
        return out

    def warnings(self) -> list[str]:
        """One line per kind of input the official tool passes over silently (empty when there is none)."""
        n = len(self.frames)
        out = [f"warning: {self.params['category_note']}"] if self.params.get("category_note") else []
        for side, what in (("gt", "annotation"), ("pred", "prediction")):
            for status in (MISSING, INVALID, NO_LANE_LINES):
                k = sum(1 for f in self.frames if getattr(f, f"{side}_status") == status)
                if k:
                    out.append(f"warning: {k} of {n} {what} files {_STATUS_WORDS[status]}; the official tool "
                               f"silently counts them as images without lanes, and so do these numbers")
            lanes = sum(getattr(f, f"{side}_skipped") for f in self.frames)
            if lanes:
                files = sum(1 for f in self.frames if getattr(f, f"{side}_skipped"))
                out.append(f"warning: {lanes} {what} lanes in {files} files have fewer than 2 points; the official "
                           f"tool silently skips them (they count neither as lanes nor as errors), and so do these "
                           f"numbers")
        return out

    # -- outputs ----------------------------------------------------------------------------------------------
    def summary_rows(self) -> list[dict[str, Any]]:
        """One row per group and threshold: TP, FP, FN, precision, recall, F1 and the C++'s printed strings."""
        rows = []
        for g, by_t in self.counts.items():
            for t in self.thresholds:
                c = by_t[t]
                rows.append({"scenario": g, "iou": t, "TP": c.tp, "FP": c.fp, "FN": c.fn,
                             "precision": c.precision, "recall": c.recall, "F1": c.f1,
                             "precision_printed": format_cpp(c.precision), "recall_printed": format_cpp(c.recall),
                             "F1_printed": format_cpp(c.f1)})
        return rows

    def metrics(self) -> dict[str, Any]:
        """Every metric (``groups[group][threshold]``), the parameters and the reading problems."""
        groups = {g: {_tkey(t): by_t[t].as_dict() for t in self.thresholds} for g, by_t in self.counts.items()}
        out: dict[str, Any] = {"params": dict(self.params), "thresholds": list(self.thresholds), "groups": groups,
                               "images": len(self.frames), "file_problems": self.file_problems()}
        for t in self.thresholds:
            out[f"F1@{_tkey(t)}"] = {g: self.counts[g][t].f1 for g in self.counts}
        return out

    to_dict = metrics

    def per_frame_rows(self) -> list[dict[str, Any]]:
        """One row per list entry (see :meth:`FrameScore.record`)."""
        return [f.record(self.thresholds) for f in self.frames]

    def to_frame(self):
        """The summary rows as a pandas DataFrame."""
        return summary_frame(self)

    def official_text(self, threshold: float | None = None, group: str = TOTAL, *,
                      output_file: str = "./outputoutput.txt") -> str:
        """What the tool prints on stdout, then what it writes to ``output.txt`` (named ``output_file``, its
        default being ``-o ./output`` + ``output.txt``), for one group at one threshold."""
        c = self.get(group, threshold)
        return (f"{c.cpp_text()}\n----------------------------------\n"
                f"{c.out_file_text(output_file)}").rstrip("\n")

    def format(self) -> str:
        """A readable table: counts and the C++'s numbers at the main threshold, F1 per threshold if several."""
        t0 = self.primary_threshold
        p = self.params
        size = p.get("image_size", DEFAULT_SIZE)
        cat = "category check on" if p.get("category", True) else "category check off (-k)"
        head = (f"OpenLane 2D (official lane2d semantics): IoU > {_tkey(t0)}, lane width "
                f"{p.get('width', DEFAULT_WIDTH)}, {size[1]}x{size[0]}, {cat}, {len(self.frames)} images")
        w = max([10] + [len(g) for g in self.counts])
        lines = [head, f"{'scenario':<{w}} {'TP':>8} {'FP':>8} {'FN':>8} {'precision':>10} {'recall':>10} "
                       f"{'F1':>10}"]
        for g, by_t in self.counts.items():
            c = by_t[t0]
            lines.append(f"{g:<{w}} {c.tp:>8} {c.fp:>8} {c.fn:>8} {format_cpp(c.precision):>10} "
                         f"{format_cpp(c.recall):>10} {format_cpp(c.f1):>10}")
        if len(self.thresholds) > 1:
            lines += ["", "F1 per IoU threshold", f"{'scenario':<{w}} " + " ".join(f"{_tkey(t):>8}"
                                                                                 for t in self.thresholds)]
            for g, by_t in self.counts.items():
                lines.append(f"{g:<{w}} " + " ".join(f"{format_cpp(by_t[t].f1):>8}" for t in self.thresholds))
        return "\n".join(lines)


# ---------------------------------------------------------------------------------------------------------------
# scoring
# ---------------------------------------------------------------------------------------------------------------

Image = tuple[Sequence[np.ndarray], Sequence[int], Sequence[np.ndarray], Sequence[int]]
_GROUP = 32  # images whose lanes are drawn together


def _crop_raster(y0: int, x0: int, crop: np.ndarray) -> LaneRaster:
    """A :class:`~lanebench.evaluators.culane_raster.LaneRaster` of a drawn 0/1 uint8 crop (pixel
    ``(x0 + c, y0 + r)`` is ``crop[r, c]``): one interval per row when every row is one, else the bitmap."""
    import cv2

    count = cv2.reduce(crop, 1, cv2.REDUCE_SUM, dtype=cv2.CV_32S).ravel().astype(np.int64)
    area = int(count.sum())
    any_row = count > 0
    first = np.argmax(crop, axis=1)
    last = crop.shape[1] - 1 - np.argmax(cv2.flip(crop, 1), axis=1)
    if np.all(~any_row | (count == last - first + 1)):
        lo = np.where(any_row, first + x0, 1).astype(np.int64)
        hi = np.where(any_row, last + x0, 0).astype(np.int64)
        return LaneRaster(y0, lo, hi, 0, None, area)
    return LaneRaster(y0, None, None, x0, crop.astype(bool), area)


def _cv2_raster(verts: np.ndarray, size: tuple[int, int], width: int) -> LaneRaster:
    """The C++'s ``cv::line`` loop for a polyline whose vertices all lie inside the canvas, drawn by ``cv2`` in
    one ``polylines`` call on a crop around the lane.

    Why it is the same mask: ``PolyLine`` draws, per segment, the same ``ThickLine`` quadrilateral as ``cv::line``
    and the round caps at the vertices (each once instead of twice); away from the canvas edges every primitive
    only depends on differences of coordinates, so a crop whose edges are either the canvas's own or farther than
    the lane's radius from every vertex draws the same pixels; and OpenCV 5.x's thick lines differ from 4.6's
    only for segments that cross the canvas edge (never the case here).  Checked against OpenCV 4.6 itself on
    2139 such lanes of the fixtures (and against lanebench's 4.6 emulation at the start of every scoring run,
    :func:`_cv2_agrees`)."""
    import cv2

    h, w = size
    r = (width + 1) // 2 + 3
    xmin, ymin = (int(v) for v in verts.min(axis=0))
    xmax, ymax = (int(v) for v in verts.max(axis=0))
    x0, y0 = max(0, xmin - r), max(0, ymin - r)
    x1, y1 = min(w, xmax + r + 1), min(h, ymax + r + 1)
    canvas = np.zeros((y1 - y0, x1 - x0), dtype=np.uint8)
    pts = (verts - np.array([x0, y0])).astype(np.int32).reshape(-1, 1, 2)
    cv2.polylines(canvas, [pts], False, 1, int(width))
    return _crop_raster(y0, x0, canvas)


def _runs(flags: np.ndarray) -> list[tuple[int, int]]:
    """``(start, stop)`` of the runs of True in a bool array."""
    d = np.diff(np.concatenate([[0], flags.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True))


def _window(rasters: Sequence[LaneRaster], size: tuple[int, int]) -> LaneRaster:
    """The union of rasters (the pixels of any of them), as one raster."""
    parts = [r for r in rasters if r.area]
    if not parts:
        return LaneRaster(0, np.empty(0, np.int64), np.empty(0, np.int64), 0, None, 0)
    y0 = min(r.y0 for r in parts)
    y1 = max(r.y0 + r.rows for r in parts)
    x0 = min(int(r.lo[r.lo <= r.hi].min()) if r.bitmap is None else r.x0 for r in parts)
    x1 = max(int(r.hi[r.lo <= r.hi].max()) + 1 if r.bitmap is None else r.x0 + r.bitmap.shape[1] for r in parts)
    win = np.zeros((y1 - y0, x1 - x0), dtype=np.uint8)
    cols = np.arange(x1 - x0)
    for r in parts:
        if r.bitmap is None:
            m = (cols[None, :] >= (r.lo - x0)[:, None]) & (cols[None, :] <= (r.hi - x0)[:, None])
            win[r.y0 - y0 : r.y0 - y0 + r.rows] |= m.view(np.uint8)
        else:
            h, w = r.bitmap.shape
            win[r.y0 - y0 : r.y0 - y0 + h, r.x0 - x0 : r.x0 - x0 + w] |= r.bitmap.view(np.uint8)
    return _crop_raster(y0, x0, win)


def _split_at_border(verts: np.ndarray, size: tuple[int, int]) -> tuple[list[np.ndarray], list[np.ndarray]] | None:
    """A polyline with vertices outside the canvas as sub-polylines: the runs of segments with both ends inside
    (drawn by ``cv2``) and the runs of segments with an end outside (drawn by the 4.6 emulation).  The C++ draws
    segment by segment, so the union of the pieces (which share their joining vertices) is the lane's mask.  None
    for a lane with a vertex far outside (a NaN spline's INT_MIN points): drawn whole by the emulation."""
    h, w = size
    x, y = verts[:, 0], verts[:, 1]
    if far_vertices(verts, size).any():
        return None
    ins = (x >= 0) & (x < w) & (y >= 0) & (y < h)
    seg_in = ins[:-1] & ins[1:]
    inner = [verts[a : b + 1] for a, b in _runs(seg_in)]
    border = [verts[a : b + 1] for a, b in _runs(~seg_in)]
    return inner, border


def _inside(verts: np.ndarray, size: tuple[int, int]) -> bool:
    return bool(verts[:, 0].min() >= 0 and verts[:, 1].min() >= 0 and verts[:, 0].max() < size[1]
                and verts[:, 1].max() < size[0])


def _cv2_agrees(ras: Rasteriser) -> bool:
    """Whether the installed ``cv2`` draws like OpenCV 4.6 here: two polylines (steep and flat steps; one in a
    corner, touching two canvas edges) drawn both ways.  When it does not, every lane is drawn by the 4.6
    emulation alone."""
    try:
        import cv2  # noqa: F401
    except ImportError:  # pragma: no cover - cv2 is a dependency
        return False
    h, w = ras.size
    probes = [np.array([[w // 2, h - 1], [w // 2 + 3, h // 2], [w // 2 + 7, h // 2 - 2], [w // 2 + 12, h // 2 - 3],
                        [w // 2 + 20, h // 2 - 5], [w // 2 + 21, h // 3]]),
              np.array([[w - 1, h - 1], [w - 9, h - 3], [w - 40, h - 10], [w - 60, h - 30]])]
    for p in probes:
        p = np.clip(p, 0, [w - 1, h - 1]).astype(np.int64)
        keep = np.ones(len(p), dtype=bool)
        keep[1:] = np.any(p[1:] != p[:-1], axis=1)
        p = p[keep]
        a = _cv2_raster(p, ras.size, ras.thickness).to_bitmap(ras.size)
        b = ras.draw(p).to_bitmap(ras.size)
        if not np.array_equal(a, b):
            return False
    return True


def _rasters(lanes: Sequence[np.ndarray], ras: Rasteriser, batch: int = 64, max_samples: int = 400_000,
             use_cv2: bool = False) -> list:
    """Rasters of lanes (each float32, at least 2 points) drawn as the C++ draws them, in bounded batches: lanes
    whose vertices lie inside the canvas by ``cv2`` (:func:`_cv2_raster`) when ``use_cv2``, the others (and all
    of them otherwise) by :class:`~lanebench.evaluators.culane_raster.Rasteriser`."""
    # the same lane (a prediction that copies its ground truth, a lane listed twice) is drawn once
    first: dict[bytes, int] = {}
    alias = [first.setdefault(lane.tobytes(), i) for i, lane in enumerate(lanes)]
    if len(first) < len(lanes):
        uniq = sorted(first.values())
        drawn = dict(zip(uniq, _rasters([lanes[i] for i in uniq], ras, batch, max_samples, use_cv2), strict=True))
        return [drawn[a] for a in alias]
    out: list = [None] * len(lanes)
    groups: list[list[int]] = []
    size = 0
    for i, lane in enumerate(lanes):
        n = 50 * len(lane)
        if not groups or len(groups[-1]) >= batch or size + n > max_samples:
            groups.append([])
            size = 0
        groups[-1].append(i)
        size += n
    for idx in groups:
        pts, offsets = interpolate_lanes([lanes[i] for i in idx])
        verts, voff = lane_vertices(pts, offsets)
        rest: list[np.ndarray] = []  # polylines for the emulation
        owner: list[int] = []  # lane of each
        split: dict[int, list[LaneRaster]] = {}  # lanes drawn in pieces: their cv2 pieces so far
        for k, i in enumerate(idx):
            v = verts[voff[k] : voff[k + 1]]
            if use_cv2 and _inside(v, ras.size):
                out[i] = _cv2_raster(v, ras.size, ras.thickness)
                continue
            pieces = _split_at_border(v, ras.size) if use_cv2 and len(v) > 2 else None
            if pieces is None:
                rest.append(v)
                owner.append(i)
                continue
            inner, border = pieces
            split[i] = [_cv2_raster(p, ras.size, ras.thickness) for p in inner]
            rest.extend(border)
            owner.extend([i] * len(border))
        if rest:
            sub = np.concatenate(rest)
            soff = np.concatenate([[0], np.cumsum([len(p) for p in rest])])
            for i, r in zip(owner, ras.draw_batch(sub, soff, deduplicated=True), strict=True):
                if i in split:
                    split[i].append(r)
                else:
                    out[i] = r
        for i, parts in split.items():
            out[i] = _window(parts, ras.size)
    return out


def _gate(iou: list[list[float]], gc: Sequence[int], pc: Sequence[int], where: str) -> list[list[float]]:
    """``Counter::count_im_pair`` with the category check: similarity 0 when the uint8 categories differ."""
    if UNKNOWN_CATEGORY in gc or UNKNOWN_CATEGORY in pc:
        raise LaneFormatError(where, None, "a lane has no numeric 'category'; the official tool compares "
                              "uninitialised memory there (score with the category check off: --ignore-category)",
                              kind="lane without category")
    return [[v if a == b else 0.0 for v, b in zip(row, pc, strict=True)] for row, a in zip(iou, gc, strict=True)]


def score_images(images: Sequence[Image], *, width: int = DEFAULT_WIDTH, image_size: Sequence[int] = DEFAULT_SIZE,
                 category: bool = True, names: Sequence[str] | None = None,
                 ) -> list[tuple[tuple[tuple[float, ...], ...], tuple[int, ...]]]:
    """The C++ ``Counter::count_im_pair`` up to the threshold, for many images.

    Parameters
    ----------
    images:
        ``(gt_lanes, gt_categories, pred_lanes, pred_categories)`` per image, lanes as the reader returns them
        (float32 ``(n, 2)`` sorted by v, n >= 2).
    width, image_size:
        Lane width and ``(H, W)`` canvas.
    category:
        The category gate (the C++ default; ``-k`` turns it off).
    names:
        A name per image for error messages.

    Returns
    -------
    ``(similarity, match)`` per image.
    """
    ras = Rasteriser((int(image_size[0]), int(image_size[1])), int(width))
    # cv2 draws a lane inside the canvas faster than the numpy emulation, but slower than the numba kernels
    # (about 1 ms against 0.1 ms for a 30 px lane of 1,000 vertices)
    use_cv2 = not ras.compiled and _cv2_agrees(ras)
    out = []
    for a in range(0, len(images), _GROUP):
        chunk = images[a : a + _GROUP]
        lanes: list[np.ndarray] = []
        spans = []
        for g, _, p, _ in chunk:
            if not len(g) or not len(p):
                spans.append(None)  # G empty: FP += |D|; D empty: FN += |G|; nothing drawn
                continue
            s0 = len(lanes)
            lanes.extend(g)
            s1 = len(lanes)
            lanes.extend(p)
            spans.append((s0, s1, len(lanes)))
        present = [sp for sp in spans if sp]
        if ras.compiled:
            # the kernels' spans scored where they lie (no LaneRaster per lane), as the CULane scorer does
            table, row = raster_table(lanes, ras, dedupe=True)
            ious = iter(iou_tuples(*block_iou_values(table, [(row[s0:s1], row[s1:s2]) for s0, s1, s2 in present])))
        else:
            rasters = _rasters(lanes, ras, use_cv2=use_cv2)
            ious = iter(iou_matrices([(rasters[s0:s1], rasters[s1:s2]) for s0, s1, s2 in present]))
        gated = []
        for k, ((g, gc, p, pc), sp) in enumerate(zip(chunk, spans, strict=True)):
            if sp is None:
                gated.append(tuple(tuple(0.0 for _ in p) for _ in g))
                continue
            iou = next(ious)
            if category:
                iou = _gate(iou, gc, pc, names[a + k] if names is not None else "<image>")
            gated.append(tuple(tuple(r) for r in iou))
        # the C++ matches every image with lanes on both sides (an empty side: all annotations unmatched)
        shapes = [(len(g), len(p)) if sp else (len(g), 0) for (g, _, p, _), sp in zip(chunk, spans, strict=True)]
        values = np.array([v for m, sp in zip(gated, spans, strict=True) if sp for r in m for v in r], np.float64)
        out += [(m, tuple(match)) for m, match in zip(gated, km_matches(values, shapes), strict=True)]
    return out


def _score_chunk(images: Sequence[Image], width: int, size: tuple[int, int], category: bool, names):
    return score_images(images, width=width, image_size=size, category=category, names=names)


def _check_params(width: int, image_size: Sequence[int]) -> tuple[int, tuple[int, int]]:
    if int(width) < 1:
        raise ValueError("width_lane must be positive")  # evaluate.cpp's message (exit 1)
    if int(width) < 2:
        raise ValueError("lane width 1 (thin-line drawing) is not supported; OpenLane's protocol uses 30")
    size = (int(image_size[0]), int(image_size[1]))
    if min(size) < 1:
        raise ValueError(f"image_size must be (H, W) with positive values, got {image_size!r}")
    return int(width), size


def _params(thresholds, width, size, category) -> dict[str, Any]:
    return {"iou_thresholds": list(thresholds), "width": width, "image_size": list(size), "category": category}


def _frame_lanes(frame: Any) -> tuple[list[np.ndarray], list[int], int]:
    lanes, kept = lanes_from_points(frame.lanes)
    cats = [cpp_category(frame.lane_attrs[i].get("category")) for i in kept]
    return lanes, cats, len(frame.lanes) - len(kept)


def evaluate(gt_frames: Iterable, pred_frames: Iterable, *,
             iou_thresholds: str | float | Sequence[float] = DEFAULT_THRESHOLDS, width: int = DEFAULT_WIDTH,
             image_size: Sequence[int] = DEFAULT_SIZE, category: bool | None = None, workers: int = 1) -> Result:
    """Score predicted frames against ground-truth frames as the OpenLane 2D tool does.

    Parameters
    ----------
    gt_frames:
        One :class:`~lanebench.frame.Frame` per evaluated image (a repeated image counts twice, as a repeated list
        entry does); ``attrs["scenario"]`` puts it in a scenario group too.  Lanes in any point order, categories
        in ``lane_attrs[i]["category"]`` (as :mod:`lanebench.converters.openlane2d` reads them).
    pred_frames:
        Matched by ``image_path``; an image without one has no predictions (the tool's missing file).
    iou_thresholds:
        One or more thresholds (``0.3``, ``"0.3,0.5"``, ``"0.5:0.95:0.05"``); TP when IoU > threshold.
    width, image_size:
        ``-w`` and ``(-r, -c)``.
    category:
        The category gate (on, as the tool's default; ``False`` is ``-k``).  ``None`` (default): on, unless the
        ground truth or the predictions have no ``category`` on any lane (plain point lists, a detector that
        predicts none), where the tool would compare uninitialised memory: then off, and
        :meth:`Result.warnings` says so.
    workers:
        Processes (joblib); the result does not depend on it.

    Examples
    --------
    >>> from lanebench.frame import Frame
    >>> lane = [(900.0 + 3 * k, 1270.0 - 20 * k) for k in range(20)]
    >>> gt = [Frame("a.jpg", (1280, 1920), [lane], [{"category": 1}])]
    >>> pred = [Frame("a.jpg", (1280, 1920), [lane[::-1]], [{"category": 1}])]
    >>> c = evaluate(gt, pred).get()
    >>> (c.tp, c.fp, c.fn)
    (1, 0, 0)
    >>> c = evaluate(gt, [Frame("a.jpg", (1280, 1920), [lane], [{"category": 2}])]).get()
    >>> (c.tp, c.fp, c.fn)
    (0, 1, 1)
    """
    thresholds = parse_iou_thresholds(iou_thresholds)
    width, size = _check_params(width, image_size)
    gts = list(gt_frames)
    preds = frames_by_path(pred_frames)
    note = None
    if category is None:
        missing = [what for what, frames in (("ground-truth", gts), ("predicted", preds.values()))
                   if not any("category" in a for f in frames for a in f.lane_attrs)
                   and any(f.num_lanes for f in frames)]
        category = not missing
        if missing:
            note = (f"no {' and no '.join(missing)} lane has a category: scored with the category check off (the "
                    f"official tool's -k; with the check on it would compare uninitialised memory)")
    images, meta = [], []
    for g in gts:
        gl, gc, gs = _frame_lanes(g)
        p = preds.get(g.image_path)
        pl, pc, ps = _frame_lanes(p) if p is not None else ([], [], 0)
        images.append((gl, gc, pl, pc))
        scen = g.attrs.get("scenario")
        meta.append(((TOTAL,) + ((str(scen),) if scen is not None else ()), gs, ps, OK if p is not None else MISSING))
    names = [g.image_path for g in gts]
    scored = run_chunked(_score_chunk, images, workers, width, size, bool(category), names) if workers != 1 else \
        score_images(images, width=width, image_size=size, category=category, names=names)
    frames = [FrameScore(g.image_path, groups, len(im[0]), len(im[2]), iou, match, OK, pstat, gs, ps)
              for g, im, (groups, gs, ps, pstat), (iou, match) in zip(gts, images, meta, scored, strict=True)]
    params = _params(thresholds, width, size, bool(category))
    if note:
        params["category_note"] = note
    return Result.from_frames(frames, thresholds, params)


# ---------------------------------------------------------------------------------------------------------------
# native files
# ---------------------------------------------------------------------------------------------------------------


def _read_list_checked(list_file: str) -> list[str]:
    try:
        entries = list_entries(list_file)
    except OSError:
        # evaluate.cpp: "Error: file <list> not exist!" and exit code 1
        raise LaneFormatError(list_file, None, f"Error: file {list_file} not exist!") from None
    for k, e in enumerate(entries, start=1):
        if e.strip() == "":
            # the tool reads IMG_DIR itself as this entry's image: imread fails, imwrite throws, the run aborts
            raise LaneFormatError(list_file, k, "blank line: the official tool aborts on it (its always-on "
                                  "visualisation cannot read the image folder as an image)", kind="blank list line")
    return entries


def _walk_entries(anno_dir: str) -> list[str]:
    out = []
    for dirpath, dirnames, filenames in os.walk(anno_dir):
        dirnames.sort()
        for name in sorted(filenames):
            if name.endswith(".json"):
                rel = os.path.relpath(os.path.join(dirpath, name), anno_dir).replace(os.sep, "/")
                out.append(rel[: -len(".json")] + ".jpg")
    return out


def _read_pair(pairs: Sequence[tuple[str, str]]) -> list[tuple[LaneFile, LaneFile]]:
    return [(read_lane_file(a), read_lane_file(d)) for a, d in pairs]


def _score_entries(groups: Sequence[tuple[tuple[str, ...], list[str]]], anno_dir: str, detect_dir: str,
                   thresholds: tuple[float, ...], width: int, size: tuple[int, int], category: bool,
                   workers: int) -> Result:
    """Score list entries (each with the groups it counts in) once per distinct file pair."""
    jobs: dict[tuple[str, str], int] = {}
    pairs: list[tuple[str, str]] = []
    plan = []
    for grp, entries in groups:
        for e in entries:
            a, d = anno_dir + json_name(e), detect_dir + json_name(e)  # plain concatenation, as the C++
            key = (_norm_key(a), _norm_key(d))
            if key not in jobs:
                jobs[key] = len(pairs)
                pairs.append((a, d))
            plan.append((e, grp, jobs[key]))
    read = run_chunked(_read_pair, pairs, workers) if workers != 1 else _read_pair(pairs)
    images = [(g.lanes, g.categories, p.lanes, p.categories) for g, p in read]
    names = [a for a, _ in pairs]
    scored = (run_chunked(_score_chunk, images, workers, width, size, category, names) if workers != 1
              else score_images(images, width=width, image_size=size, category=category, names=names))
    frames = []
    for entry, grp, k in plan:
        g, p = read[k]
        iou, match = scored[k]
        frames.append(FrameScore(entry.rstrip("\r"), grp, len(g.lanes), len(p.lanes), iou, match, g.status,
                                  p.status, g.skipped, p.skipped))
    return Result.from_frames(frames, thresholds, _params(thresholds, width, size, category))


def evaluate_files(gt: str | os.PathLike, pred: str | os.PathLike, list_file: str | os.PathLike | None = None, *,
                   iou_thresholds: str | float | Sequence[float] = DEFAULT_THRESHOLDS, width: int = DEFAULT_WIDTH,
                   image_size: Sequence[int] = DEFAULT_SIZE, category: bool = True, workers: int = 1,
                   scenario: str | None = None) -> Result:
    """The tool's ``evaluate -a GT -d PRED -l LIST`` over the native files, for many thresholds at once.

    File names are ``gt + entry`` and ``pred + entry`` (suffix replaced by ``.json``) by plain string
    concatenation, as the C++ builds them: pass the folders with their trailing ``/``.  Without ``list_file``,
    every ``.json`` under ``gt`` is an entry (sorted) and both folders get their ``/``.  ``scenario`` puts every
    entry in that group too.  Files that cannot be read are images without lanes, as in the C++, and are counted
    (:meth:`Result.warnings`).
    """
    thresholds = parse_iou_thresholds(iou_thresholds)
    width, size = _check_params(width, image_size)
    gt, pred = os.fspath(gt), os.fspath(pred)
    entries = _read_list_checked(os.fspath(list_file)) if list_file is not None else _walk_entries(gt)
    grp = (TOTAL,) + ((scenario,) if scenario else ())
    if list_file is None:  # lanebench's own walk mode (no list, so no C++ string join to reproduce): both folders
        gt, pred = _slash(gt), _slash(pred)
    return _score_entries([(grp, entries)], gt, pred, thresholds, width, size, bool(category), workers)


def scenario_lists(folder: str | os.PathLike) -> dict[str, str]:
    """The scenario list files in ``folder`` (``1000_<scenario>.txt``, else ``<scenario>.txt``) by scenario."""
    out = {}
    for s in SCENARIOS:
        for name in scenario_list_names(s):
            p = os.path.join(os.fspath(folder), name)
            if os.path.isfile(p):
                out[s] = p
                break
    return out


def evaluate_scenarios(gt: str | os.PathLike, pred: str | os.PathLike, scenario_dir: str | os.PathLike, *,
                       list_file: str | os.PathLike | None = None,
                       iou_thresholds: str | float | Sequence[float] = DEFAULT_THRESHOLDS, width: int = DEFAULT_WIDTH,
                       image_size: Sequence[int] = DEFAULT_SIZE, category: bool = True, workers: int = 1) -> Result:
    """Per-scenario results: each list of ``scenario_dir`` (:func:`scenario_lists`) is a group, as running the
    tool once per list would give; ``total`` is ``list_file`` when given (e.g. the whole validation set), else
    every scenario entry.  Each file pair is read and scored once."""
    thresholds = parse_iou_thresholds(iou_thresholds)
    width, size = _check_params(width, image_size)
    lists = scenario_lists(scenario_dir)
    if not lists:
        names = ", ".join(scenario_list_names(s)[0] for s in SCENARIOS)
        raise LaneFormatError(os.fspath(scenario_dir), None, f"no scenario list found (looked for {names})")
    groups: list[tuple[tuple[str, ...], list[str]]] = []
    if list_file is not None:
        groups.append(((TOTAL,), _read_list_checked(os.fspath(list_file))))
    for s, path in lists.items():
        groups.append((((s,) if list_file is not None else (TOTAL, s)), _read_list_checked(path)))
    return _score_entries(groups, os.fspath(gt), os.fspath(pred), thresholds, width, size, bool(category), workers)


def _slash(path: str) -> str:
    return path if path.endswith(("/", os.sep)) else path + "/"


# ---------------------------------------------------------------------------------------------------------------
# command line hook (lanebench evaluate openlane2d)
# ---------------------------------------------------------------------------------------------------------------


def add_arguments(parser) -> None:
    """Options of ``lanebench evaluate openlane2d`` (the tool's ``-a -d -l -w -t -c -r -k``)."""
    parser.add_argument("--gt", required=True, help="annotation folder (the tool's -a). As in the tool, a file is "
                        "GT + list entry (suffix -> .json) by plain string concatenation, so GT needs its trailing "
                        "'/'; a file not found counts as an image without lanes and is reported")
    parser.add_argument("--pred", required=True, help="prediction folder (-d), laid out like --gt")
    parser.add_argument("--list", dest="list_file", help="image list (-l), one '<segment>/<frame>.jpg' per line "
                        "(default: every .json under --gt; with --scenario-dir: the total group)")
    parser.add_argument("--scenario-dir", help="folder with OpenLane's scenario lists (lane3d_1000/test/: "
                        "1000_up_down.txt ... 1000_merge_split.txt): one row per scenario and the total")
    parser.add_argument("--iou", default="0.3", help="IoU threshold(s) (-t): 0.3, 0.3,0.5 or 0.5:0.95:0.05 "
                        "(TP when IoU > threshold; default 0.3, the tool's)")
    parser.add_argument("--width", type=int, default=DEFAULT_WIDTH, help="lane width in pixels (-w, default 30)")
    parser.add_argument("--size", default="1920x1280", help="canvas WxH (-c, -r; default 1920x1280)")
    parser.add_argument("--ignore-category", action="store_true", help="compare lanes whatever their category "
                        "(the tool's -k; by default a pair of different categories never matches)")
    parser.add_argument("--workers", type=int, default=1, help="processes (default 1)")


def _parse_size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ValueError(f"--size must be WxH, e.g. 1920x1280, got {text!r}") from None
    return h, w


def _check_dir(path: str, option: str) -> None:
    if not os.path.isdir(path):
        reason = "does not exist" if not os.path.exists(path) else "is not a directory"
        raise LaneFormatError(path, None, f"{option} {reason}; the official tool would silently read no files "
                              "and count every lane as missed or false")


def _slash_hint(result: Result, folder: str, option: str, side: str) -> str | None:
    lost = [f.image_path for f in result.frames if getattr(f, f"{side}_status") == MISSING]
    if not lost or folder.endswith("/"):
        return None
    fixed = sum(1 for e in lost if not e.startswith("/") and os.path.isfile(folder + "/" + json_name(e)))
    if fixed:
        return (f"warning: {option} {folder} has no trailing '/' and the tool joins it to the list entries as a "
                f"string; {fixed} of the missing files exist with one: did you mean {option} {folder}/ ?")
    return None


def run_cli(args):
    """Evaluate the files ``args`` names (see :func:`add_arguments`); warnings for what the tool skips."""
    from lanebench.evaluation import Evaluation

    thresholds = parse_iou_thresholds(args.iou)
    size = _parse_size(args.size)
    _check_dir(args.gt, "--gt")
    _check_dir(args.pred, "--pred")
    common = {"iou_thresholds": thresholds, "width": args.width, "image_size": size,
              "category": not args.ignore_category, "workers": args.workers}
    inputs: dict[str, Any] = {"gt": args.gt, "pred": args.pred}
    if args.scenario_dir:
        result = evaluate_scenarios(args.gt, args.pred, args.scenario_dir, list_file=args.list_file, **common)
        inputs["scenario_dir"] = args.scenario_dir
    else:
        result = evaluate_files(args.gt, args.pred, args.list_file, **common)
    if args.list_file:
        inputs["list"] = args.list_file
    warnings = list(result.warnings())
    for folder, option, side in ((args.gt, "--gt", "gt"), (args.pred, "--pred", "pred")):
        hint = _slash_hint(result, folder, option, side)
        if hint:
            warnings.append(hint)
    return Evaluation(result=result, parameters=dict(result.params), inputs=inputs, warnings=tuple(warnings))


# ---------------------------------------------------------------------------------------------------------------
# other hooks: table, validation, show
# ---------------------------------------------------------------------------------------------------------------

#: ``lanebench table`` column keys per group.
TABLE_GROUPS: Mapping[str, str] = {TOTAL: "total_f1", **{s: s for s in SCENARIOS}}


def table_metrics(metrics: Mapping[str, Any], *, iou: float = 0.5, **options: Any) -> dict[str, float | None] | None:
    """F1 in % per group (``total_f1`` and the scenarios) of :meth:`Result.metrics` at ``iou`` (the file's only
    threshold when it has one), or None when ``metrics`` is not an OpenLane 2D result.

    >>> m = {"params": {"category": True}, "groups": {"total": {"0.3": {"tp": 3, "fp": 1, "fn": 1, "f1": 0.75}}}}
    >>> table_metrics(m)
    {'total_f1': 75.0}
    """
    groups = metrics.get("groups")
    if not isinstance(groups, Mapping) or "category" not in metrics.get("params", {}):
        return None
    out: dict[str, float | None] = {}
    for group, by_t in groups.items():
        key = _tkey(iou) if _tkey(iou) in by_t or len(by_t) != 1 else next(iter(by_t))
        if key not in by_t:
            raise ValueError(f"no OpenLane results at IoU {_tkey(iou)}; the file has {', '.join(by_t)} (use --iou)")
        if group in TABLE_GROUPS:
            out[TABLE_GROUPS[group]] = _table_f1(by_t[key])
    return out


def _table_f1(counts: Mapping[str, Any]) -> float | None:
    """F1 in %: the tool's -nan (no TP, something to count) is 0; -1 (nothing at all) is not reported."""
    f1 = counts.get("f1")
    if f1 is None or (isinstance(f1, float) and math.isnan(f1)):
        return 0.0 if counts.get("tp") == 0 and (counts.get("fp", 0) or counts.get("fn", 0)) else None
    return None if f1 < 0 else 100.0 * float(f1)


def _plain(v: float) -> float:
    v = float(v)
    return v if v == v and v >= 0 and v != float("inf") else 0.0


def validation_metrics(gt_frames: Iterable, pred_frames: Iterable, *,
                       iou_thresholds: str | float | Sequence[float] = DEFAULT_THRESHOLDS,
                       category: bool | None = None) -> dict[str, float]:
    """Plain floats for a training loop's log at the first threshold: ``f1``, ``precision``, ``recall``, ``tp``,
    ``fp``, ``fn`` (the tool's NaN and -1 ratios as 0).  ``category=None``: as :func:`evaluate` (a LaneAF model
    predicts no category: the check is then off, as ``--ignore-category``)."""
    thresholds = parse_iou_thresholds(iou_thresholds)
    return result_metrics(evaluate(gt_frames, pred_frames, iou_thresholds=thresholds[:1], category=category),
                          iou_thresholds=thresholds)


def result_metrics(result: Result, *, iou_thresholds: str | float | Sequence[float] = DEFAULT_THRESHOLDS
                   ) -> dict[str, float]:
    """:func:`validation_metrics` of a result already computed (e.g. merged across ranks by
    :class:`lanebench.torch_metric.LaneMetric`), at the first threshold."""
    c = result.get(TOTAL, parse_iou_thresholds(iou_thresholds)[0])
    return {"f1": _plain(c.f1), "precision": _plain(c.precision), "recall": _plain(c.recall), "tp": float(c.tp),
            "fp": float(c.fp), "fn": float(c.fn)}


def show_matches(args) -> tuple[list[tuple[Any, str]], str]:
    """``lanebench show lanes``: each listed image's lanes (as the tool reads them: sorted by v, lanes of fewer
    than 2 points left out) and its true-positive pairs; ``args``: ``gt``, ``pred``, ``list_file``, ``iou``,
    ``workers``, ``root`` (the image folder, default ``gt``)."""
    from lanebench.matches import from_pairs

    gt, pred = _slash(args.gt), _slash(args.pred)
    threshold = float(parse_iou_thresholds(args.iou)[0]) if isinstance(args.iou, str) else float(args.iou)
    result = evaluate_files(gt, pred, getattr(args, "list_file", None), iou_thresholds=(threshold,),
                            workers=getattr(args, "workers", 1),
                            category=not getattr(args, "ignore_category", False))
    root = getattr(args, "root", None) or args.gt
    out = []
    for row in result.per_frame_rows():
        name = json_name(row["image_path"])
        g, p = read_lane_file(gt + name), read_lane_file(pred + name)
        pairs = [(i, j, v) for i, j, v in row["matches"] if v is not None and v > threshold]
        m = from_pairs(row["image_path"], g.lanes, p.lanes, pairs, note=f"IoU > {_tkey(threshold)}")
        out.append((m, os.path.join(root, row["image_path"])))
    return out, f"the OpenLane 2D evaluator (official lane2d rules, IoU > {threshold:g})"


#: The scenario titles papers print, re-exported for the table layout.
SCENARIO_HEADERS = SCENARIO_TITLES
