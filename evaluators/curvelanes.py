"""CurveLanes lane F1 exactly as the scorers behind the published numbers compute it.

CurveLanes ships no evaluator.  Three de-facto scorers exist and give different counts (``impl``):

``condlanenet`` (default)
    Huawei's LaneMetricCore as CondLaneNet's ``tools/condlanenet/curvelanes/test_curvelanes.py`` runs it: lanes
    rescaled to 224 x 224, splined with 1 px steps, truncated, drawn 5 px wide, matched by
    ``linear_sum_assignment``; prediction lanes of fewer than 2 points are dropped first (``adjust_result``).
    What CondLaneNet's tables report (:mod:`.curvelanes_metric`).
``clrernet``
    The same metric as CLRerNet's CurveLanes branch calls it (noah-vega's copy): no < 2-point filter.
``ufldv2``
    UFLDv2's converter to 2560 x 1440 text labels and its patched CULane C++ evaluator (``-x 0.0875
    -y 0.1556 -c 224 -r 224 -w 5``): y-sorted points, float32 scaling, 50 spline samples per segment, rounding,
    Kuhn-Munkres (:mod:`.curvelanes_ufld`, built on lanebench's CULane pieces).  Its counts differ (shift_30 on
    the public cases: 238 vs 256 TP).

Counts: per image ``tp`` = matched pairs with IoU strictly above the threshold, ``fp = #pred - tp``, ``fn = #gt -
tp``, summed over the list.  LaneMetricCore reports ``precision = tp / (#pred + eps)``, ``recall = tp / (#gt +
eps)``, ``F1 = 2PR / (P + R + eps)`` with ``eps = sys.float_info.epsilon``; the C++ ``tp / (tp + fp)`` (-1 without
detections), ``tp / (tp + fn)`` (-1 without ground truth) and ``2PR / (P + R)`` (``-nan`` when both are 0).
The assignment does not depend on the threshold, so many thresholds cost one pass (mF1).

Where an original crashes, lanebench raises :class:`~lanebench.evaluators.curvelanes_io.OriginalCrash` (a
:class:`~lanebench.errors.LaneFormatError`) naming the file and what the original does: CondLaneNet on an empty
lane that is not the last one, on a value ``float()`` refuses, on a lane of 3+ points with two consecutive
identical points (NaN spline) when that image is drawn; UFLDv2's converter on a value ``float()`` refuses.  The
first failing image in list order is the one reported, as the originals stop there.

Image sizes: both originals scale by each image's own size.  Any size is scored, as the metric itself does
(CondLaneNet's dataset loader would refuse images other than 2560 x 1440, 1570 x 660 and 1280 x 720 before the
metric sees them; the probe ``size_1920x1080`` is scored as LaneMetricCore scores it).

Entry points: :func:`evaluate` (pure, over frames), :func:`evaluate_files` (``ROOT/<split>/labels`` and a folder
of ``<name>.lines.json`` predictions), and the ``lanebench evaluate curvelanes`` hooks.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lanebench.converters.curvelanes_sizes import SizeLookup, read_image_sizes
from lanebench.errors import LaneFormatError
from lanebench.evaluators import curvelanes_metric as lmc
from lanebench.evaluators import curvelanes_ufld as ufld
from lanebench.evaluators.culane import _tkey, format_cpp, parse_iou_thresholds
from lanebench.evaluators.culane_raster import Rasteriser
from lanebench.evaluators.curvelanes_io import OriginalCrash, condlanenet_lanes, load_json, ufld_lanes
from lanebench.frame import Frame, frames_by_path
from lanebench.textio import read_text

__all__ = ["DEFAULT_IMPL", "IMPLS", "VERSION", "Counts", "FrameScore", "Result", "add_arguments", "evaluate",
           "evaluate_files", "read_lanes", "run_cli", "score_images", "show_matches", "table_metrics",
           "validation_metrics", "result_metrics"]

#: Bumped whenever a reported number could change.
VERSION = "1"
DATASET = "curvelanes"
#: The scorers ``impl`` selects (see the module docstring).
IMPLS: tuple[str, ...] = ("condlanenet", "clrernet", "ufldv2")
DEFAULT_IMPL = "condlanenet"
DEFAULT_THRESHOLDS: tuple[float, ...] = (0.5,)
_EPS = sys.float_info.epsilon
_TITLES = {"condlanenet": "LaneMetricCore as CondLaneNet's test_curvelanes.py runs it (224x224, width 5, "
                          "1-point predictions dropped)",
           "clrernet": "LaneMetricCore as CLRerNet calls it (224x224, width 5, no filter)",
           "ufldv2": "UFLDv2's patched CULane C++ (-x 0.0875 -y 0.1556 -c 224 -r 224 -w 5)"}
_CHUNK = 256  # images scored together (one batch of drawing)


def _check_impl(impl: str) -> str:
    if impl not in IMPLS:
        raise ValueError(f"unknown CurveLanes scorer {impl!r}; choose one of: {', '.join(IMPLS)}")
    return impl


# ---------------------------------------------------------------------------------------------------------------
# counts and per-image results


@dataclass(frozen=True)
class Counts:
    """TP / FP / FN over a set of images and the ratios of one scorer (``impl``).

    >>> c = Counts(238, 333, 334, "condlanenet")
    >>> round(c.f1, 12), Counts(256, 316, 317, "ufldv2").f1_printed
    (0.416447944007, '0.447162')
    >>> Counts(0, 0, 5, "condlanenet").precision, Counts(0, 0, 5, "ufldv2").precision
    (0.0, -1.0)
    """

    tp: int
    fp: int
    fn: int
    impl: str = DEFAULT_IMPL

    @property
    def gt_lanes(self) -> int:
        return self.tp + self.fn

    @property
    def pred_lanes(self) -> int:
        return self.tp + self.fp

    @property
    def precision(self) -> float:
        if self.impl == "ufldv2":  # Counter::get_precision
            return -1.0 if self.tp + self.fp == 0 else self.tp / float(self.tp + self.fp)
        return self.tp / (self.pred_lanes + _EPS)  # LaneMetricCore.summary

    @property
    def recall(self) -> float:
        if self.impl == "ufldv2":
            return -1.0 if self.tp + self.fn == 0 else self.tp / float(self.tp + self.fn)
        return self.tp / (self.gt_lanes + _EPS)

    @property
    def f1(self) -> float:
        p, r = self.precision, self.recall
        if self.impl == "ufldv2":  # evaluate.cpp: no guard, 0/0 is NaN
            num, den = 2 * p * r, p + r
            if den == 0:
                return math.nan if num == 0 else math.copysign(math.inf, num)
            return num / den
        return 2 * p * r / (p + r + _EPS)

    @property
    def f1_printed(self) -> str:
        """F as the original prints it (``cout`` for the C++, ``repr`` in LaneMetricCore's summary dict)."""
        return format_cpp(self.f1) if self.impl == "ufldv2" else repr(self.f1)

    def as_dict(self) -> dict[str, Any]:
        return {"tp": self.tp, "fp": self.fp, "fn": self.fn, "gt_lanes": self.gt_lanes,
                "pred_lanes": self.pred_lanes, "precision": self.precision, "recall": self.recall, "f1": self.f1}


@dataclass(frozen=True)
class FrameScore:
    """One image: lane counts (after the scorer's reading rules), the IoU matrix and the assignment.

    ``pairs`` are the (gt, pred) pairs of the assignment (LaneMetricCore: all ``min(G, P)`` of them; the C++: the
    KM matches); a pair is a TP at threshold ``t`` when its IoU is above ``t``.  ``pred_missing``: no prediction
    file (scored as no lanes, as the originals do).
    """

    image_path: str
    num_gt: int
    num_pred: int
    iou: tuple[tuple[float, ...], ...] = ()
    pairs: tuple[tuple[int, int], ...] = ()
    pred_missing: bool = False

    def tp_at(self, threshold: float) -> int:
        return sum(1 for i, j in self.pairs if self.iou[i][j] > threshold)

    def row(self, thresholds: Sequence[float]) -> dict[str, Any]:
        out: dict[str, Any] = {"image_path": self.image_path, "gt_lanes": self.num_gt, "pred_lanes": self.num_pred}
        for t in thresholds:
            tp = self.tp_at(t)
            k = _tkey(t)
            out[f"tp@{k}"], out[f"fp@{k}"], out[f"fn@{k}"] = tp, self.num_pred - tp, self.num_gt - tp
        out["pred_file_missing"] = self.pred_missing
        out["matches"] = [[i, j, _json_float(self.iou[i][j])] for i, j in self.pairs]
        return out


def _json_float(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


# ---------------------------------------------------------------------------------------------------------------
# the result


@dataclass(frozen=True)
class Result:
    """Counts per IoU threshold of one scorer over a list of images.

    ``frames`` holds the per-image scores in list order; :meth:`merge` adds two results over disjoint images.
    """

    impl: str
    thresholds: tuple[float, ...]
    frames: tuple[FrameScore, ...] = ()
    params: Mapping[str, Any] = field(default_factory=dict)

    def get(self, threshold: float = 0.5) -> Counts:
        """The counts at one threshold (``KeyError`` naming the thresholds there are)."""
        if threshold not in self.thresholds:
            raise KeyError(f"no IoU threshold {threshold}; have: {', '.join(map(_tkey, self.thresholds))}")
        tp = sum(f.tp_at(threshold) for f in self.frames)
        g = sum(f.num_gt for f in self.frames)
        p = sum(f.num_pred for f in self.frames)
        return Counts(tp, p - tp, g - tp, self.impl)

    def f1(self, threshold: float = 0.5) -> float:
        return self.get(threshold).f1

    def mf1(self) -> float:
        """Mean F1 over the thresholds (a NaN or -1 F counts as 0)."""
        vals = [self.get(t).f1 for t in self.thresholds]
        return sum(v if math.isfinite(v) and v >= 0 else 0.0 for v in vals) / len(vals)

    @property
    def primary_threshold(self) -> float:
        return 0.5 if 0.5 in self.thresholds else self.thresholds[0]

    @property
    def missing_predictions(self) -> int:
        return sum(1 for f in self.frames if f.pred_missing)

    def merge(self, other: Result) -> Result:
        """Both results' images together (same scorer and thresholds)."""
        if (self.impl, self.thresholds) != (other.impl, other.thresholds):
            raise ValueError(f"cannot merge results of {self.impl} at {self.thresholds} and {other.impl} at "
                             f"{other.thresholds}")
        return Result(self.impl, self.thresholds, self.frames + other.frames, self.params)

    def metrics(self) -> dict[str, Any]:
        """Every metric: per threshold the counts and ratios, ``mF1`` with several thresholds, ``F1@50``."""
        by_t = {_tkey(t): self.get(t).as_dict() for t in self.thresholds}
        out: dict[str, Any] = {"impl": self.impl, "params": dict(self.params), "thresholds": list(self.thresholds),
                               "iou": by_t, "images": len(self.frames),
                               "missing_predictions": self.missing_predictions}
        if len(self.thresholds) > 1:
            out["mF1"] = self.mf1()
        for t in (0.5, 0.75):
            if t in self.thresholds:
                out[f"F1@{int(round(t * 100))}"] = by_t[_tkey(t)]["f1"]
        return out

    def summary_rows(self) -> list[dict[str, Any]]:
        """One row per threshold: scorer, IoU, TP, FP, FN, precision, recall, F1."""
        rows = []
        for t in self.thresholds:
            c = self.get(t)
            rows.append({"impl": self.impl, "iou": t, "TP": c.tp, "FP": c.fp, "FN": c.fn,
                         "precision": c.precision, "recall": c.recall, "F1": c.f1})
        return rows

    def per_frame_rows(self) -> list[dict[str, Any]]:
        """One row per image: lane counts, TP/FP/FN per threshold, the assignment's pairs with their IoU."""
        return [f.row(self.thresholds) for f in self.frames]

    def to_frame(self):
        """The summary rows as a pandas DataFrame."""
        from lanebench.evaluation import summary_frame

        return summary_frame(self)

    def official_text(self) -> str:
        """What the original prints at each threshold: LaneMetricCore's ``summary()`` dict (CondLaneNet prints
        it), or the C++'s three stdout lines."""
        parts = []
        for t in self.thresholds:
            c = self.get(t)
            if self.impl == "ufldv2":
                text = (f"precision: {format_cpp(c.precision)}\nrecall: {format_cpp(c.recall)}\n"
                        f"Fmeasure: {format_cpp(c.f1)}\n----------------------------------")
            else:
                text = str({"f1_measure": c.f1, "precision": c.precision, "recall": c.recall,
                            "pr_num": c.pred_lanes, "gt_num": c.gt_lanes})
            parts.append(text if len(self.thresholds) == 1 else f"# IoU > {_tkey(t)}\n{text}")
        return "\n".join(parts)

    def format(self) -> str:
        """A readable table: one row per threshold, mF1 with several."""
        fmt = format_cpp if self.impl == "ufldv2" else (lambda v: f"{v:.6f}")
        lines = [f"CurveLanes ({_TITLES[self.impl]}): {len(self.frames)} images",
                 f"{'IoU >':<6} {'TP':>8} {'FP':>8} {'FN':>8} {'precision':>10} {'recall':>10} {'F1':>10}"]
        for t in self.thresholds:
            c = self.get(t)
            lines.append(f"{_tkey(t):<6} {c.tp:>8} {c.fp:>8} {c.fn:>8} {fmt(c.precision):>10} {fmt(c.recall):>10} "
                         f"{fmt(c.f1):>10}")
        if len(self.thresholds) > 1:
            lines.append(f"mF1 over {len(self.thresholds)} thresholds: {self.mf1():.6f}")
        if self.missing_predictions:
            lines.append(f"note: {self.missing_predictions} of {len(self.frames)} images have no prediction file; "
                         "counted as images without predicted lanes, as the originals do")
        return "\n".join(lines)


# ---------------------------------------------------------------------------------------------------------------
# scoring


@dataclass(frozen=True)
class _Image:
    """One image as a scorer read it: lanes in original pixels (after that scorer's reading rules)."""

    image_path: str
    width: int
    height: int
    gt: tuple[np.ndarray, ...]
    pred: tuple[np.ndarray, ...]
    gt_file: str
    pred_file: str
    pred_missing: bool = False


def _lmc_filter(lanes: Iterable[np.ndarray], min_points: int) -> tuple[np.ndarray, ...]:
    # LaneMetricCore.__call__ keeps lanes of >= 1 point; test_curvelanes.py's adjust_result drops predictions of < 2
    return tuple(lane for lane in lanes if len(lane) >= min_points)


def _score_lmc(images: Sequence[_Image]) -> list[FrameScore]:
    ras = Rasteriser((lmc.EVAL_SIZE, lmc.EVAL_SIZE), lmc.LANE_WIDTH)
    lanes: list[np.ndarray] = []
    ratios: list[tuple[float, float]] = []
    spans = []
    for im in images:
        if not im.gt or not im.pred:
            spans.append(None)  # evaluate_core draws nothing for an image without GT or predictions
            continue
        a = len(lanes)
        lanes += im.gt
        b = len(lanes)
        lanes += im.pred
        # resize_lane's divisors: np.true_divide(W, 224), np.true_divide(H, 224)
        ratios += [(im.width / lmc.EVAL_SIZE, im.height / lmc.EVAL_SIZE)] * (len(lanes) - a)
        spans.append((a, b, len(lanes)))
    points, failed = lmc.drawn_points(lanes, ratios)
    for im, sp in zip(images, spans, strict=True):
        if sp is None:
            continue
        bad = [k for k in range(sp[0], sp[2]) if failed[k]]
        if bad:
            k = bad[0]
            gt_side = k < sp[1]
            index = k - sp[0] if gt_side else k - sp[1]
            lane = (im.gt if gt_side else im.pred)[index]
            which = f"{'ground-truth' if gt_side else 'predicted'} lane {index}"
            original = "ValueError"
            if np.isfinite(lane).all():
                why = (f"{which} has two consecutive identical points, which make LaneMetricCore's spline NaN: "
                       "calc_iou raises ValueError: cannot convert float NaN to integer")
            elif np.isinf(lane).any():
                why = (f"{which} has an infinite coordinate: LaneMetricCore's spline_interp loops forever or its "
                       "int() raises OverflowError")
                original = "OverflowError"
            else:
                why = f"{which} has a NaN coordinate: calc_iou raises ValueError: cannot convert float NaN to integer"
            raise OriginalCrash(im.gt_file if gt_side else im.pred_file, None, why, original=original,
                                kind="LaneMetricCore crashes on a NaN spline")
    rasters = lmc.rasterise(points, ras)
    ious = iter(lmc.iou_matrices([(rasters[sp[0] : sp[1]], rasters[sp[1] : sp[2]]) for sp in spans if sp]))
    out = []
    for im, sp in zip(images, spans, strict=True):
        if sp is None:
            out.append(FrameScore(im.image_path, len(im.gt), len(im.pred), pred_missing=im.pred_missing))
            continue
        iou = next(ious)
        pairs = lmc.assign(iou)
        out.append(FrameScore(im.image_path, len(im.gt), len(im.pred), tuple(map(tuple, iou.tolist())), pairs,
                              im.pred_missing))
    return out


def _score_ufld(images: Sequence[_Image]) -> list[FrameScore]:
    ras = Rasteriser(ufld.EVAL_SIZE[::-1], ufld.LANE_WIDTH)
    lanes: list[np.ndarray] = []
    spans = []
    for im in images:
        if not im.gt or not im.pred:
            spans.append(None)  # count_im_pair: no GT -> all FP, no detections -> all FN, nothing drawn
            continue
        a = len(lanes)
        for lane in (*im.gt, *im.pred):
            lanes.append(ufld.to_eval_points(ufld.to_reference_frame(lane, im.width, im.height)))
        spans.append((a, a + len(im.gt), len(lanes)))
    rasters = ufld.rasterise(lanes, ras)
    out = []
    for im, sp in zip(images, spans, strict=True):
        if sp is None:
            out.append(FrameScore(im.image_path, len(im.gt), len(im.pred), pred_missing=im.pred_missing))
            continue
        a, b, c = sp
        iou, pairs = ufld.match_image(rasters[a:b], rasters[b:c])
        out.append(FrameScore(im.image_path, len(im.gt), len(im.pred), tuple(map(tuple, iou.tolist())), pairs,
                              im.pred_missing))
    return out


def _score_chunk(images: Sequence[_Image], impl: str) -> list[FrameScore] | LaneFormatError:
    """Per-image scores of a chunk, :data:`_CHUNK` images drawn at a time; the chunk's first crash instead (returned,
    not raised, so that the caller reports the earliest failing image whatever the worker order)."""
    fn = _score_ufld if impl == "ufldv2" else _score_lmc
    out: list[FrameScore] = []
    try:
        for a in range(0, len(images), _CHUNK):
            out += fn(images[a : a + _CHUNK])
    except LaneFormatError as exc:
        return exc
    return out


def score_images(images: Sequence[_Image], impl: str, workers: int = 1) -> list[FrameScore]:
    """Per-image scores of already-read images, on ``workers`` processes (the chunking changes no number); the
    crash of the earliest failing image is raised."""
    from lanebench.parallel import map_chunks

    out: list[FrameScore] = []
    for part in map_chunks(_score_chunk, images, workers, impl):
        if isinstance(part, LaneFormatError):
            raise part
        out += part
    return out


def _run(read: Iterable[_Image | LaneFormatError], impl: str, thresholds: tuple[float, ...],
         params: Mapping[str, Any], workers: int = 1) -> Result:
    """Score images until the first one that failed to read; the originals stop at the first failing image, so a
    scoring crash before it wins over the reading error."""
    images: list[_Image] = []
    error: LaneFormatError | None = None
    for item in read:
        if isinstance(item, LaneFormatError):
            error = item
            break
        images.append(item)
    frames = score_images(images, impl, workers)
    if error is not None:
        raise error
    return Result(impl, thresholds, tuple(frames), dict(params))


def _frame_lanes(frame: Frame | None, impl: str, path: str, *, prediction: bool) -> tuple[np.ndarray, ...]:
    if frame is None:
        return ()
    lanes = list(frame.lanes)
    if impl == "ufldv2":
        return tuple(lanes)  # every lane is a line of the C++'s file, empty ones included
    # the .lines.txt round trip of CondLaneNet: a last empty lane vanishes, any other raises in parse_anno
    if lanes and len(lanes[-1]) == 0:
        lanes.pop()
    for k, lane in enumerate(lanes):
        if len(lane) == 0:
            raise OriginalCrash(path, None, f"lane {k} is empty and not the last lane: CondLaneNet's parse_anno "
                                "raises ValueError: could not convert string to float: ''", original="ValueError",
                                kind="CondLaneNet's parse_anno crashes")
    return _lmc_filter(lanes, 2 if prediction and impl == "condlanenet" else 1)


def _params(impl: str, thresholds: Sequence[float]) -> dict[str, Any]:
    if impl == "ufldv2":
        return {"impl": impl, "iou_thresholds": list(thresholds), "eval_size": list(ufld.EVAL_SIZE),
                "lane_width": ufld.LANE_WIDTH, "x_factor": 224 / 2560, "y_factor": 224 / 1440}
    return {"impl": impl, "iou_thresholds": list(thresholds), "eval_width": lmc.EVAL_SIZE,
            "eval_height": lmc.EVAL_SIZE, "lane_width": lmc.LANE_WIDTH,
            "min_pred_points": 2 if impl == "condlanenet" else 1}


def evaluate(gt_frames: Iterable[Frame], pred_frames: Iterable[Frame], *, impl: str = DEFAULT_IMPL,
             iou_thresholds: float | str | Sequence[float] = DEFAULT_THRESHOLDS, workers: int = 1) -> Result:
    """Score prediction frames against ground-truth frames (matched by ``image_path``; a missing prediction is
    an image without predicted lanes).  Pure.

    Each image's size is the ground-truth frame's ``image_size`` (both originals scale predictions by the
    image's size too).  The frames' lanes are read with the scorer's rules: for LaneMetricCore the ``.lines.txt``
    round trip (a last empty lane is dropped, another empty lane raises as ``parse_anno`` does, lanes of < 1
    point are dropped and, for ``condlanenet``, predicted lanes of < 2 points); for ``ufldv2`` every lane counts.

    >>> gt = [Frame("valid/images/a.jpg", (720, 1280), [[(100, 719), (300, 400), (420, 300)]])]
    >>> r = evaluate(gt, gt, iou_thresholds=(0.5, 0.9))
    >>> r.get(0.5).tp, r.get(0.9).f1 > 0.99
    (1, True)
    """
    impl = _check_impl(impl)
    thresholds = parse_iou_thresholds(iou_thresholds)
    preds = frames_by_path(pred_frames)

    def read() -> Iterator[_Image | LaneFormatError]:
        for g in gt_frames:
            p = preds.get(g.image_path)
            try:
                gl = _frame_lanes(g, impl, g.image_path, prediction=False)
                pl = _frame_lanes(p, impl, g.image_path, prediction=True)
            except LaneFormatError as exc:
                yield exc
                return
            h, w = g.image_size
            yield _Image(g.image_path, w, h, gl, pl, g.image_path, g.image_path, p is None)

    return _run(read(), impl, thresholds, _params(impl, thresholds), workers)


def read_lanes(gt_file: str, pred_file: str | None, impl: str = DEFAULT_IMPL
               ) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
    """The ground-truth and predicted lanes of one image as scorer ``impl`` reads them from their files (in
    original pixels, in the order its per-image IoU matrix uses); ``pred_file=None``: no predictions."""
    gdoc = load_json(gt_file)
    pdoc = None if pred_file is None else load_json(pred_file)
    if impl == "ufldv2":
        return tuple(ufld_lanes(gdoc, path=gt_file)), (() if pdoc is None else tuple(ufld_lanes(pdoc, path=pred_file)))
    gl = _lmc_filter(condlanenet_lanes(gdoc, path=gt_file), 1)
    pl = () if pdoc is None else _lmc_filter(condlanenet_lanes(pdoc, path=pred_file), 2 if impl == "condlanenet" else 1)
    return gl, pl


def _list_file(root: Path, split: str, list_path: str | os.PathLike[str] | None) -> Path:
    if list_path is not None:
        p = Path(list_path)
        return p if p.is_absolute() else root / p
    return root / split / f"{split}.txt"


def evaluate_files(gt: str | os.PathLike[str], pred: str | os.PathLike[str], *, split: str = "valid",
                   list_path: str | os.PathLike[str] | None = None, impl: str = DEFAULT_IMPL,
                   iou_thresholds: float | str | Sequence[float] = DEFAULT_THRESHOLDS,
                   image_sizes: str | os.PathLike[str] | Mapping[str, tuple[int, int]] | None = None,
                   workers: int = 1) -> Result:
    """Score a folder of ``<name>.lines.json`` predictions against ``GT/<split>/labels``, over the list
    ``GT/<split>/<split>.txt`` (or ``list_path``; its rows ``images/<name>.jpg`` are relative to its folder).

    Labels and predictions are read as the chosen scorer reads them (:mod:`.curvelanes_io`); a missing
    prediction file is an image without predictions (counted in ``Result.missing_predictions``), a missing label
    is an error.  Image sizes come from the JPEG headers of ``<list folder>/images/<name>.jpg``, or from
    ``image_sizes`` (a ``{name: [w, h]}`` file or mapping); where an image is absent, ``GT/image_sizes.json`` is
    used when it exists.
    """
    from lanebench.converters.curvelanes import IMAGE_SIZES_FILE, label_path_for, parse_list

    impl = _check_impl(impl)
    thresholds = parse_iou_thresholds(iou_thresholds)
    root, pred_dir = Path(gt), Path(pred)
    for folder, option in ((root, "--gt"), (pred_dir, "--pred")):
        if not folder.is_dir():
            raise LaneFormatError(str(folder), None, f"{option} is not a folder")
    lst = _list_file(root, split, list_path)
    try:
        rows = parse_list(read_text(lst), path=str(lst))
    except FileNotFoundError:
        raise LaneFormatError(str(lst), None, f"list file not found (split {split!r})") from None
    sizes = read_image_sizes(image_sizes) if isinstance(image_sizes, (str, os.PathLike)) else image_sizes
    size_of = SizeLookup(sizes, root / IMAGE_SIZES_FILE)
    folder = lst.parent

    def read() -> Iterator[_Image | LaneFormatError]:
        for row, lineno in rows:
            try:
                name = Path(row).stem
                image_file = folder / row
                where = f" (listed at {lst}:{lineno})"
                w, h = size_of(name, image_file, listed_at=where)
                gt_file = str(folder / label_path_for(row))
                pred_file = str(pred_dir / f"{name}.lines.json")
                if not os.path.isfile(gt_file):
                    raise LaneFormatError(gt_file, None, f"label file not found{where}", kind="label file not found")
                missing = not os.path.isfile(pred_file)
                gl, pl = read_lanes(gt_file, None if missing else pred_file, impl)
            except LaneFormatError as exc:
                yield exc
                return
            yield _Image(f"{folder.name}/{row}" if folder != root else row, w, h, gl, pl, gt_file, pred_file,
                         missing)

    params = _params(impl, thresholds)
    params["split"] = split
    return _run(read(), impl, thresholds, params, workers)


# ---------------------------------------------------------------------------------------------------------------
# the lanebench hooks


def add_arguments(parser) -> None:
    """Options of ``lanebench evaluate curvelanes``."""
    parser.add_argument("--gt", required=True, help="CurveLanes root (holding valid/labels and valid/valid.txt)")
    parser.add_argument("--pred", required=True, help="folder with one <name>.lines.json per image (the label "
                        "format); a missing file counts as no predicted lanes and is reported")
    parser.add_argument("--split", default="valid", help="split folder under --gt (default valid)")
    parser.add_argument("--list", dest="list_file", help="image list instead of GT/<split>/<split>.txt")
    parser.add_argument("--image-sizes", help="JSON {name: [width, height]} instead of reading the image headers "
                        "(default: the JPEG headers of <split>/images/<name>.jpg, else GT/image_sizes.json)")
    parser.add_argument("--impl", choices=IMPLS, default=DEFAULT_IMPL, help="scorer: condlanenet (LaneMetricCore "
                        "as CondLaneNet runs it; the papers' numbers, default), clrernet (the same metric without the "
                        "1-point filter), ufldv2 (UFLDv2's patched CULane C++)")
    parser.add_argument("--workers", type=int, default=1, help="processes for the scoring (default 1)")
    parser.add_argument("--iou", nargs="+", default=["0.5"], metavar="T", help="IoU threshold(s): 0.5, several "
                        "values, 0.5,0.75 or 0.5:0.95:0.05 (TP when IoU > T; default 0.5)")


def _thresholds_of(values: Sequence[str] | str) -> tuple[float, ...]:
    if isinstance(values, str):
        values = [values]
    out: list[float] = []
    for v in values:
        out += parse_iou_thresholds(v)
    return tuple(dict.fromkeys(out))


def run_cli(args):
    """Evaluate the files ``args`` names (see :func:`add_arguments`)."""
    from lanebench.evaluation import Evaluation

    thresholds = _thresholds_of(args.iou)
    result = evaluate_files(args.gt, args.pred, split=args.split, list_path=args.list_file, impl=args.impl,
                            iou_thresholds=thresholds, image_sizes=args.image_sizes, workers=args.workers)
    inputs: dict[str, Any] = {"gt": os.path.join(args.gt, args.split, "labels"), "pred": args.pred}
    if args.image_sizes:
        inputs["image_sizes"] = args.image_sizes
    warnings = ()
    if result.missing_predictions:
        warnings = (f"warning: {result.missing_predictions} of {len(result.frames)} prediction files were not found "
                    f"under {args.pred} (counted as images without predicted lanes, as the originals do)",)
    return Evaluation(result=result, parameters=dict(result.params), inputs=inputs, warnings=warnings)


#: ``lanebench table`` column keys.
TABLE_KEYS = ("f1", "precision", "recall")


def table_metrics(metrics: Mapping[str, Any], *, iou: float = 0.5, **options: Any) -> dict[str, float | None] | None:
    """F1, precision and recall in % at ``iou`` of a CurveLanes ``metrics()`` mapping (None for another shape).

    >>> table_metrics({"impl": "condlanenet", "iou": {"0.5": {"f1": 0.8, "precision": 0.9, "recall": 0.72}}})
    {'f1': 80.0, 'precision': 90.0, 'recall': 72.0}
    """
    by_t = metrics.get("iou")
    if metrics.get("impl") not in IMPLS or not isinstance(by_t, Mapping):
        return None
    key = _tkey(iou)
    if key not in by_t:
        raise ValueError(f"no CurveLanes results at IoU {key}; the file has {', '.join(by_t)} (use --iou)")
    row = by_t[key]

    def pct(v: Any) -> float | None:
        return None if v is None or not math.isfinite(v) or v < 0 else 100.0 * float(v)

    return {k: pct(row.get(k)) for k in TABLE_KEYS}


def validation_metrics(gt_frames: Iterable[Frame], pred_frames: Iterable[Frame], *,
                       iou_thresholds: float | Sequence[float] = (0.5,)) -> dict[str, float]:
    """Plain floats at the first threshold under the default scorer: ``f1``, ``precision``, ``recall``, ``tp``,
    ``fp``, ``fn``."""
    t = parse_iou_thresholds(iou_thresholds)[:1]
    return result_metrics(evaluate(gt_frames, pred_frames, iou_thresholds=t), iou_thresholds=t)


def result_metrics(result: Result, *, iou_thresholds: float | Sequence[float] = (0.5,)) -> dict[str, float]:
    """:func:`validation_metrics` of a result already computed (e.g. merged across ranks by
    :class:`lanebench.torch_metric.LaneMetric`), at the first threshold."""
    c = result.get(parse_iou_thresholds(iou_thresholds)[0])
    return {"f1": c.f1, "precision": c.precision, "recall": c.recall, "tp": float(c.tp), "fp": float(c.fp),
            "fn": float(c.fn)}


def show_matches(args) -> tuple[list[tuple[Any, str]], str]:
    """``lanebench show lanes``: each listed image's lanes as the scorer read them and its pairs above
    ``args.iou`` (``args``: ``gt``, ``pred``, ``iou``; optional ``split``, ``impl``, ``image_sizes``, ``root``)."""
    from lanebench.converters.curvelanes import label_path_for
    from lanebench.matches import from_pairs

    split = getattr(args, "split", None) or "valid"
    impl = getattr(args, "impl", None) or DEFAULT_IMPL
    result = evaluate_files(args.gt, args.pred, split=split, impl=impl, iou_thresholds=(args.iou,),
                            image_sizes=getattr(args, "image_sizes", None))
    root = getattr(args, "root", None) or args.gt
    out = []
    for fs in result.frames:
        gt_file = os.path.join(args.gt, label_path_for(fs.image_path))
        pred_file = os.path.join(args.pred, f"{Path(fs.image_path).stem}.lines.json")
        gl, pl = read_lanes(gt_file, None if fs.pred_missing else pred_file, impl)
        pairs = [(i, j, fs.iou[i][j]) for i, j in fs.pairs if fs.iou[i][j] > args.iou]
        out.append((from_pairs(fs.image_path, list(gl), list(pl), pairs, note=f"IoU > {args.iou:g}"),
                    os.path.join(root, fs.image_path)))
    return out, f"the CurveLanes evaluator ({_TITLES[impl]}, IoU > {args.iou:g})"
