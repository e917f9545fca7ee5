"""LLAMAS: the three official metrics of karstenBehrendt/unsupervised_llamas, number for number.

* **lane F1** (``culane_metric/evaluate.py``, the leaderboard's CULane-style metric): :func:`evaluate` on frames,
  :func:`evaluate_files` on a label folder and a ``.lines.txt`` prediction folder
  (:mod:`lanebench.evaluators.llamas_f1`);
* **lane regression** (``lane_regression/evaluate.py``, mean absolute error in px): :func:`evaluate_regression`,
  :func:`evaluate_regression_files` (:mod:`lanebench.evaluators.llamas_regression`);
* **segmentation** (``evaluation/evaluate_segmentation.py``, AUC and corner precision / recall per class):
  :func:`evaluate_segmentation`, :func:`evaluate_segmentation_files`
  (:mod:`lanebench.evaluators.llamas_segmentation`).

Input on which an original script crashes raises :class:`OfficialToolError` (a
:class:`~lanebench.errors.LaneFormatError` naming the file, the reason and, in ``original``, the exception the
original raises), so that no number is reported where the official tool gives none.

Command line (``lanebench evaluate llamas``)::

    lanebench evaluate llamas --gt ROOT/labels/valid --pred PRED_DIR [--iou 0.5:0.95:0.05] [--impl official]
    lanebench evaluate llamas --metric regression --gt ROOT --split valid --pred submission.json
    lanebench evaluate llamas --metric segmentation --multi-class --gt ROOT/labels/valid --pred SEG_DIR
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from lanebench.errors import OfficialToolError
from lanebench.evaluation import Evaluation, UsageError
from lanebench.evaluators.llamas_f1 import (
    DEFAULT_WIDTH,
    IMPLS,
    F1Counts,
    F1Result,
    FrameScore,
    evaluate,
    evaluate_files,
    parse_thresholds,
    score_image,
)
from lanebench.evaluators.llamas_regression import (
    RegressionResult,
    evaluate_regression,
    evaluate_regression_files,
)
from lanebench.evaluators.llamas_segmentation import (
    SegmentationResult,
    evaluate_segmentation,
    evaluate_segmentation_files,
)

__all__ = [
    "IMPLS", "METRICS", "VERSION", "F1Counts", "F1Result", "FrameScore", "OfficialToolError", "RegressionResult",
    "SegmentationResult", "add_arguments", "check_metric_options", "evaluate", "evaluate_files",
    "evaluate_regression", "evaluate_regression_files", "evaluate_segmentation", "evaluate_segmentation_files",
    "frame_matches", "label_folder", "run_cli", "score_image", "show_matches", "table_metrics", "validation_metrics",
    "result_metrics",
]

VERSION = "1"
METRICS = ("f1", "regression", "segmentation")

# The options of one metric only (dest -> (option, the metrics it applies to)).  Their defaults are None / False so
# that an option given with a metric it does not apply to is refused instead of silently ignored.
_METRIC_OPTIONS: dict[str, tuple[str, tuple[str, ...]]] = {
    "iou": ("--iou", ("f1",)),
    "width": ("--width", ("f1",)),
    "impl": ("--impl", ("f1",)),
    "workers": ("--workers", ("f1", "segmentation")),
    "multi_class": ("--multi-class", ("segmentation",)),
    "official_output": ("--official-output", ("f1", "regression")),
}
_DEFAULT_IOU = "0.5"
_DEFAULT_IMPL = "official"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``lanebench evaluate llamas`` (the shared output options are added by the command)."""
    parser.add_argument("--gt", required=True, help="label folder (every *.json below it, as the official scripts "
                        "walk it), or the dataset root with --split")
    parser.add_argument("--pred", required=True, help="f1: folder of <sequence>/<timestamp>.lines.txt; "
                        "regression: the submission .json; segmentation: folder of <sequence>/<timestamp>.json_<k>.png")
    parser.add_argument("--split", help="take the labels from GT/labels/SPLIT (train, valid, test)")
    parser.add_argument("--metric", choices=METRICS, default="f1", help="lane F1 (culane_metric/evaluate.py, "
                        "default), lane regression (lane_regression/evaluate.py) or segmentation "
                        "(evaluation/evaluate_segmentation.py)")
    parser.add_argument("--iou", default=None, help="f1: IoU threshold(s): 0.5, a list 0.5,0.75 or a range "
                         "0.5:0.95:0.05 (all in one pass; default 0.5)")
    parser.add_argument("--width", type=int, default=None, help="f1: lane width in pixels (default 30, as the "
                        "original)")
    parser.add_argument("--impl", choices=IMPLS, default=None, help="f1: official (raster IoU, default), "
                        "laneatt (LaneATT's copy: no duplicate-point removal) or continuous (the original's "
                        "--unofficial shapely IoU)")
    parser.add_argument("--multi-class", action="store_true", help="segmentation: classes 0..4 (background, l1, l0, "
                        "r0, r1) instead of class 1")
    parser.add_argument("--workers", type=int, default=None, help="f1 and segmentation: processes (default 1)")
    parser.add_argument("--official-output", action="store_true", help="f1 and regression: print what the original "
                        "script prints instead of the table")


def _given(args: argparse.Namespace, dest: str) -> bool:
    value = getattr(args, dest, None)
    return value is not None and value is not False


def check_metric_options(args: argparse.Namespace) -> str | None:
    """The usage error of ``args`` if it sets an option that ``--metric`` does not use, else None.

    >>> check_metric_options(argparse.Namespace(metric="regression", iou="0.5", workers=None))
    '--iou applies to --metric f1 only, not to --metric regression'
    >>> check_metric_options(argparse.Namespace(metric="f1", iou="0.5", workers=2)) is None
    True
    """
    metric = getattr(args, "metric", "f1")
    given = [(option, metrics) for dest, (option, metrics) in _METRIC_OPTIONS.items()
             if metric not in metrics and _given(args, dest)]
    if not given:
        return None
    return "; ".join(f"{option} applies to --metric {' and '.join(metrics)} only, not to --metric {metric}"
                     for option, metrics in given)


def label_folder(gt: str, split: str | None) -> Path:
    """The label folder of ``--gt`` and ``--split``."""
    folder = Path(gt) / "labels" / split if split else Path(gt)
    if not folder.is_dir():
        raise FileNotFoundError(f"no such label folder: {folder}")
    return folder


def run_cli(args: argparse.Namespace) -> Evaluation:
    """Evaluate as ``args`` say (see :func:`add_arguments`).

    An option of another ``--metric`` raises :class:`lanebench.evaluation.UsageError` (the command reports it as
    a usage error, exit status 2).
    """
    problem = check_metric_options(args)
    if problem is not None:
        raise UsageError(problem)
    labels = label_folder(args.gt, getattr(args, "split", None))
    metric = getattr(args, "metric", "f1")
    workers = max(1, int(getattr(args, "workers", None) or 1))
    params: dict[str, Any] = {"metric": metric, "labels": str(labels)}
    stdout = None
    if metric == "f1":
        thresholds = parse_thresholds(getattr(args, "iou", None) or _DEFAULT_IOU)
        width = DEFAULT_WIDTH if getattr(args, "width", None) is None else args.width
        impl = getattr(args, "impl", None) or _DEFAULT_IMPL
        result: Any = evaluate_files(labels, args.pred, iou_thresholds=thresholds, width=width, impl=impl,
                                     workers=workers)
        params.update(iou_thresholds=list(thresholds), width=width, impl=impl)
        if getattr(args, "official_output", False):
            stdout = result.official_text()
    elif metric == "regression":
        result = evaluate_regression_files(labels, args.pred)
        if getattr(args, "official_output", False):
            stdout = result.official_text()
    else:
        multi_class = bool(getattr(args, "multi_class", False))
        result = evaluate_segmentation_files(labels, args.pred, multi_class=multi_class, workers=workers)
        params.update(multi_class=multi_class)
    return Evaluation(result, params, {"gt": str(labels), "pred": str(args.pred)}, stdout)


# ---------------------------------------------------------------------------------------------------------------
# the other benchmark hooks (lanebench table, lanebench show, the trainer's validation)


def table_metrics(metrics: Mapping[str, Any], *, iou: float = 0.5, **options: Any) -> dict[str, float | None] | None:
    """The ``lanebench table`` numbers (F1, precision, recall in %) of a lane-F1 :meth:`F1Result.metrics` at IoU
    threshold ``iou``; None when ``metrics`` is not in that shape.  A regression or segmentation result has no
    lane F1: ValueError.

    >>> table_metrics({"metric": "f1", "thresholds": [{"iou": 0.5, "F1": 0.5, "Precision": 0.5, "Recall": 0.5}]})
    {'f1': 50.0, 'precision': 50.0, 'recall': 50.0}
    """
    rows = metrics.get("thresholds")
    if metrics.get("metric") not in (None, "f1"):
        raise ValueError(f"a LLAMAS {metrics['metric']} result has no lane F1: the LLAMAS table needs "
                         "'lanebench evaluate llamas --metric f1'")
    if not isinstance(rows, list) or not all(isinstance(r, Mapping) and "iou" in r for r in rows):
        return None

    def percent(v: Any) -> float | None:
        return None if v is None else 100.0 * float(v)

    for r in rows:
        if math.isclose(float(r["iou"]), iou, rel_tol=0, abs_tol=1e-9):
            return {"f1": percent(r.get("F1")), "precision": percent(r.get("Precision")),
                    "recall": percent(r.get("Recall"))}
    have = ", ".join(f"{float(r['iou']):g}" for r in rows)
    raise ValueError(f"no LLAMAS results at IoU {iou:g}; the file has {have} (use --iou)")


def validation_metrics(gt_frames: Iterable[Any], pred_frames: Iterable[Any], *,
                       iou_thresholds: Any = (0.5,)) -> dict[str, float]:
    """Plain floats for a training loop's log, at the first threshold: lane F1 ``f1``, ``precision``, ``recall``,
    ``tp``, ``fp``, ``fn``."""
    t = parse_thresholds(iou_thresholds)[0]
    return result_metrics(evaluate(gt_frames, pred_frames, iou_thresholds=t), iou_thresholds=t)


def result_metrics(result: Any, *, iou_thresholds: Any = (0.5,)) -> dict[str, float]:
    """:func:`validation_metrics` of a lane-F1 result already computed (e.g. merged across ranks by
    :class:`lanebench.torch_metric.LaneMetric`), at the first threshold."""
    t = parse_thresholds(iou_thresholds)[0]
    c = result.counts(t)
    return {"f1": float(c.f1), "precision": float(c.precision), "recall": float(c.recall), "tp": float(c.tp),
            "fp": float(c.fp), "fn": float(c.fn)}


def frame_matches(row: Mapping[str, Any], gt_lanes: Sequence[Any], pred_lanes: Sequence[Any], *,
                  threshold: float = 0.5) -> Any:
    """The :class:`lanebench.matches.FrameMatches` of one lane-F1 per-frame row (:meth:`F1Result.per_frame_rows`).

    ``gt_lanes`` are the scored ground-truth polylines (:func:`lanebench.evaluators.llamas_f1.gt_polylines`, in
    the order l1, l0, r0, r1 of the lanes present), ``pred_lanes`` the predictions with at least 2 points in file
    order.  A pair of the assignment is a true positive when its IoU is above ``threshold``.
    """
    from lanebench.matches import from_pairs

    pairs = [(m["gt"], m["pred"], m["iou"]) for m in row.get("matches", ())
             if m.get("iou") is not None and m["iou"] > threshold]
    # pictures are named by the <sequence>/<timestamp> key, as the official scripts name an image
    return from_pairs(row.get("key", row["image_path"]), gt_lanes, pred_lanes, pairs, note=f"IoU > {threshold:g}")


def show_matches(args: argparse.Namespace) -> tuple[list[tuple[Any, str]], str]:
    """``lanebench show lanes``: lane-F1 matches of every label under ``args.gt`` (with ``args.split``) and where
    its image is (``args.root``, default: the dataset root above the label folder)."""
    import os

    from lanebench.converters.llamas import image_path_for_label, label_key, read_label, read_lines_txt, walk_labels
    from lanebench.evaluators.llamas_f1 import gt_polylines, prediction_path

    labels = label_folder(args.gt, getattr(args, "split", None))
    result = evaluate_files(labels, args.pred, iou_thresholds=args.iou, workers=args.workers)
    by_key = {label_key(p): p for p in walk_labels(labels)}
    root = args.root or (args.gt if getattr(args, "split", None) else str(labels.parent.parent))
    out = []
    for row in result.per_frame_rows():
        path = by_key[row["key"]]
        gt, _ = gt_polylines(read_label(path))
        pred = [lane for lane in read_lines_txt(prediction_path(args.pred, path)) if len(lane) >= 2]
        out.append((frame_matches(row, gt, pred, threshold=args.iou), os.path.join(root, image_path_for_label(path))))
    return out, f"the LLAMAS lane F1 evaluator (official culane_metric rules, IoU > {args.iou:g})"
