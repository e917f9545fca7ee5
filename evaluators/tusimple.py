"""TuSimple lane accuracy, FP and FN exactly as the official ``evaluate/lane.py`` computes them, and the two F1s.

The official tool (TuSimple/tusimple-benchmark ``evaluate/lane.py``) scores each frame with ``LaneEval.bench``
(reproduced, vectorised across frames, in :mod:`lanebench.evaluators.tusimple_kernel`) and checks the submission
with the five messages of :mod:`lanebench.evaluators.tusimple_rules`.  The quirks are kept on purpose, because the
published numbers come from them:

* accuracy divides by **all** ``h_samples`` rows, and a row missing in both pred and GT counts as correct;
* a prediction may serve several GT lanes, so **FP can be negative** (``fp = len(pred) - matched``);
* with more than 4 GT lanes one FN and the lowest line accuracy are forgiven, but the divisor stays 4: **accuracy
  and FN can exceed 1** (1.25 with 6 lanes);
* a frame with ``run_time > 200`` ms or more than ``len(gt) + 2`` predicted lanes scores (0, 0, 1);
* dataset rates divide by the number of **unique** GT ``raw_file`` values, in prediction-file order.

lane.py computes no F1.  Papers use two formulas on the dataset-level FP and FN rates, both given here, named:
``f1_rates`` = 2(1-FP)(1-FN) / ((1-FP)+(1-FN)) (LaneATT's README numbers) and ``f1_clrnet`` (CLRNet's
``tusimple_metric.py``: tp = 1-FP, P = tp/(tp+FP), R = tp/(tp+FN)).  An undefined F1 (0/0) is reported as 0.

Entry points: :func:`evaluate` (pure, on frames), :func:`evaluate_files` (the official file reading rules, fast)
and the ``lanebench evaluate tusimple`` hook (:func:`add_arguments`, :func:`run_cli`).  Partial results over
disjoint parts of the GT merge (:meth:`Result.merge`) into the result of the whole.

Known difference: the official tool parses JSON with ujson, which also accepts numbers with leading zeros
(``012``); Python's parser rejects them, so such a file gets "Fail to load json file of the prediction." here.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from lanebench.converters.tusimple import lanes_at_rows
from lanebench.errors import LaneFormatError
from lanebench.evaluation import Evaluation, summary_frame
from lanebench.evaluators import tusimple_kernel as kernel
from lanebench.evaluators.tusimple_files import CHUNK, iter_submission
from lanebench.evaluators.tusimple_rules import (
    MSG_COUNT,
    MSG_FORMAT,
    MSG_KEYS,
    MSG_UNKNOWN,
    OfficialCheckError,
    run_time_value,
)
from lanebench.frame import Frame

if TYPE_CHECKING:
    import argparse

    import pandas

__all__ = [
    "BENCHMARK",
    "LANEATT",
    "OFFICIAL",
    "VERSION",
    "FrameScore",
    "OfficialCheckError",
    "Params",
    "Result",
    "add_arguments",
    "evaluate",
    "evaluate_files",
    "f1_clrnet",
    "f1_rates",
    "run_cli",
    "show_matches",
    "table_metrics",
    "result_metrics",
    "validation_metrics",
]

BENCHMARK = "tusimple"
#: Bumped whenever a number this evaluator reports could change.
VERSION = "1"
_RULES = {kernel.RULE_NONE: "", kernel.RULE_RUN_TIME: "run_time", kernel.RULE_TOO_MANY: "too_many_lanes"}


@dataclass(frozen=True)
class Params:
    """The constants of ``LaneEval``: ``pixel_thresh`` (px), ``pt_thresh`` (line accuracy needed for a match)
    and ``max_run_time`` (ms; slower frames score (0, 0, 1)).

    >>> Params().to_dict()
    {'pixel_thresh': 20.0, 'pt_thresh': 0.85, 'max_run_time': 200.0}
    """

    pixel_thresh: float = 20.0
    pt_thresh: float = 0.85
    max_run_time: float = 200.0

    def to_dict(self) -> dict[str, float]:
        """The parameters as a JSON-ready mapping."""
        return asdict(self)


#: The official lane.py.
OFFICIAL = Params()
#: LaneATT's copy (``utils/tusimple_metric.py``): the same but with a 20 s run-time limit.
LANEATT = Params(max_run_time=20000.0)


def f1_rates(fp: float, fn: float) -> float:
    """F1 with precision 1-FP and recall 1-FN (reproduces LaneATT's README R18/R34 rows).

    >>> round(f1_rates(0.0356, 0.0301) * 100, 2)
    96.71
    """
    p, r = 1.0 - fp, 1.0 - fn
    return 2 * p * r / (p + r) if p + r != 0 else 0.0


def f1_clrnet(fp: float, fn: float) -> float:
    """CLRNet's F1 (``clrnet/utils/tusimple_metric.py``): tp = 1-FP, P = tp/(tp+FP), R = tp/(tp+FN).

    An empty submission (FP 0, FN ~1) still gets about 2/3, because P = 1:

    >>> round(f1_clrnet(0.0, 1.0), 6)
    0.666667
    """
    tp = 1.0 - fp
    if tp + fp == 0 or tp + fn == 0:
        return 0.0
    precision, recall = tp / (tp + fp), tp / (tp + fn)
    return 2 * precision * recall / (precision + recall) if precision + recall != 0 else 0.0


@dataclass(frozen=True)
class FrameScore:
    """One predicted frame as ``LaneEval.bench`` scores it.

    ``acc``, ``fp``, ``fn`` are lane.py's three per-frame numbers.  ``matched`` counts the GT lanes whose best line
    accuracy reached ``pt_thresh``; ``fp_count`` (= ``n_pred - matched``, may be negative) and ``fn_count`` (after
    the > 4 lanes rule) are the counts behind the rates.  ``rule`` is ``""``, or ``"run_time"`` /
    ``"too_many_lanes"`` when the frame got (0, 0, 1) without being compared (its counts are then 0 and the
    per-lane tuples empty).  Per GT lane: ``line_accs`` (best accuracy over all predictions), ``best_pred`` (index of
    the prediction giving it, -1 when there are none) and ``thresholds`` (the angle-adjusted pixel threshold, from
    the closed-form fit: within a few units in the last place of lane.py's, and equal to it wherever that could
    change a count).
    """

    image_path: str
    acc: float
    fp: float
    fn: float
    n_gt: int
    n_pred: int
    matched: int = 0
    fp_count: int = 0
    fn_count: int = 0
    rule: str = ""
    line_accs: tuple[float, ...] = ()
    best_pred: tuple[int, ...] = ()
    thresholds: tuple[float, ...] = ()

    def to_row(self, pt_thresh: float = OFFICIAL.pt_thresh) -> dict[str, Any]:
        """A JSON-ready row (what ``--per-frame`` writes), with one ``matches`` entry per GT lane."""
        fields = {k: v for k, v in asdict(self).items() if k not in ("line_accs", "best_pred", "thresholds")}
        # the keys every benchmark's per-frame rows share (lanebench.evaluation.PER_FRAME_KEYS) come first
        row = {"image_path": fields.pop("image_path"), "gt_lanes": fields.pop("n_gt"),
               "pred_lanes": fields.pop("n_pred"), **fields}
        row["matches"] = [
            {"gt": i, "pred": p, "acc": a, "matched": a >= pt_thresh, "thresh": t}
            for i, (a, p, t) in enumerate(zip(self.line_accs, self.best_pred, self.thresholds, strict=True))
        ]
        return row


def _sequential_sum(values: Iterable[float]) -> float:
    total = 0.0
    for v in values:  # lane.py: `accuracy += a` per prediction line, in file order
        total += v
    return total


def _ujson_float(value: float) -> str:
    """A float as ujson 6 writes it: Python's shortest repr, without the zero padding of negative exponents."""
    text = json.dumps(value)
    return re.sub(r"e-0+(\d)", r"e-\1", text)


@dataclass(frozen=True)
class Result:
    """The score of a set of predicted frames against ``num_gt`` ground-truth frames.

    ``accuracy``, ``fp`` and ``fn`` are lane.py's dataset numbers: the per-frame values summed in frame order and
    divided by ``num_gt`` (unique GT images).  Results of disjoint parts of the GT merge with :meth:`merge` (or
    ``+``), which concatenates the frames in order, so merging the parts of a split file gives the whole's numbers.
    """

    frames: tuple[FrameScore, ...]
    num_gt: int
    params: Params = OFFICIAL
    accuracy: float = field(init=False)
    fp: float = field(init=False)
    fn: float = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "frames", tuple(self.frames))
        if self.num_gt < 0:
            raise ValueError(f"num_gt must be >= 0, got {self.num_gt}")
        n = self.num_gt
        sums = [_sequential_sum(getattr(f, k) for f in self.frames) for k in ("acc", "fp", "fn")]
        for key, total in zip(("accuracy", "fp", "fn"), sums, strict=True):
            object.__setattr__(self, key, total / n if n else 0.0)

    @property
    def protocol(self) -> Any:
        """How these numbers were computed (:class:`lanebench.protocol.Protocol`): lane.py's thresholds and
        run-time limit; the headline F1 is ``rates`` (``F1_rates``; ``F1_clrnet`` is reported beside it)."""
        from lanebench.protocol import Protocol

        return Protocol("tusimple", scorer="official", scorer_version=VERSION, f1_formula="rates",
                        options={"pixel_thresh": self.params.pixel_thresh, "pt_thresh": self.params.pt_thresh,
                                 "max_run_time": self.params.max_run_time})

    @property
    def f1_rates(self) -> float:
        """:func:`f1_rates` of the dataset FP and FN."""
        return f1_rates(self.fp, self.fn)

    @property
    def f1_clrnet(self) -> float:
        """:func:`f1_clrnet` of the dataset FP and FN."""
        return f1_clrnet(self.fp, self.fn)

    def merge(self, *others: Result) -> Result:
        """This result followed by ``others`` (disjoint GT parts; same parameters)."""
        for o in others:
            if o.params != self.params:
                raise ValueError(f"cannot merge results with different parameters: {self.params} vs {o.params}")
        frames = self.frames + tuple(f for o in others for f in o.frames)
        return Result(frames, self.num_gt + sum(o.num_gt for o in others), self.params)

    def __add__(self, other: Result) -> Result:
        if not isinstance(other, Result):
            return NotImplemented
        return self.merge(other)

    def count(self, rule: str) -> int:
        """Frames scored (0, 0, 1) by ``rule`` (``"run_time"`` or ``"too_many_lanes"``)."""
        return sum(f.rule == rule for f in self.frames)

    def metrics(self) -> dict[str, Any]:
        """All dataset numbers by name.

        ``Accuracy``, ``FP``, ``FN`` as lane.py prints them, ``F1_rates``, ``F1_clrnet``, and the counts
        ``frames`` (predicted), ``gt_frames`` (unique GT images), ``run_time_rule`` and ``too_many_lanes_rule``.
        """
        return {"Accuracy": self.accuracy, "FP": self.fp, "FN": self.fn, "F1_rates": self.f1_rates,
                "F1_clrnet": self.f1_clrnet, "frames": len(self.frames), "gt_frames": self.num_gt,
                "run_time_rule": self.count("run_time"), "too_many_lanes_rule": self.count("too_many_lanes")}

    def summary_rows(self) -> list[dict[str, Any]]:
        """The summary table as rows (one row: every metric)."""
        return [self.metrics()]

    def per_frame_rows(self) -> Iterator[dict[str, Any]]:
        """One JSON-ready row per predicted frame (:meth:`FrameScore.to_row`)."""
        return (f.to_row(self.params.pt_thresh) for f in self.frames)

    def to_frame(self) -> pandas.DataFrame:
        """The summary rows as a pandas DataFrame (one row; per-frame scores are :meth:`per_frame_rows`)."""
        return summary_frame(self)

    def official_text(self) -> str:
        """The line lane.py prints (``json.dumps`` of its three metrics, with ujson's float formatting)."""
        items = [("Accuracy", self.accuracy, "desc"), ("FP", self.fp, "asc"), ("FN", self.fn, "asc")]
        return "[" + ",".join(f'{{"name":"{n}","value":{_ujson_float(v)},"order":"{o}"}}' for n, v, o in items) + "]"

    def format(self) -> str:
        """A readable table of the dataset numbers."""
        lines = [f"TuSimple, official lane.py rules: {len(self.frames)} predicted frames, "
                 f"{self.num_gt} ground-truth frames",
                 f"{'metric':<10} {'%':>8}  exact value"]
        names = {"Accuracy": self.accuracy, "FP": self.fp, "FN": self.fn, "F1_rates": self.f1_rates,
                 "F1_clrnet": self.f1_clrnet}
        lines += [f"{k:<10} {100 * v:>8.2f}  {v!r}" for k, v in names.items()]
        for rule, why in (("run_time", f"run_time > {self.params.max_run_time:g} ms"),
                          ("too_many_lanes", "more than len(gt) + 2 predicted lanes")):
            if n := self.count(rule):
                lines.append(f"{n} frame(s) scored (0, 0, 1) because {why}")
        return "\n".join(lines)


def _result(images: Sequence[str], batch: kernel.Batch, num_gt: int, params: Params) -> Result:
    s = kernel.score(batch, pixel_thresh=params.pixel_thresh, pt_thresh=params.pt_thresh,
                     max_run_time=params.max_run_time)
    la, best, th = s.line_acc.tolist(), s.best.tolist(), s.thresh.tolist()
    n_gt, n_pred = batch.n_gt.tolist(), batch.n_pred.tolist()
    frames = []
    o = 0
    for i, (acc, fp, fn, matched, fpc, fnc, rule) in enumerate(zip(
            s.acc.tolist(), s.fp.tolist(), s.fn.tolist(), s.matched.tolist(), s.fp_count.tolist(),
            s.fn_count.tolist(), s.rule.tolist(), strict=True)):
        g = n_gt[i]
        if rule != kernel.RULE_NONE:
            frames.append(FrameScore(images[i], acc, fp, fn, g, n_pred[i], rule=_RULES[rule]))
        else:
            frames.append(FrameScore(images[i], acc, fp, fn, g, n_pred[i], matched, fpc, fnc, "",
                                     tuple(la[o:o + g]), tuple(best[o:o + g]), tuple(th[o:o + g])))
        o += g
    return Result(tuple(frames), num_gt, params)


def evaluate(gt_frames: Iterable[Frame], pred_frames: Iterable[Frame], *, params: Params = OFFICIAL,
             interpolate: bool = False) -> Result:
    """Score predicted frames against GT frames as lane.py scores the files they come from.

    Parameters
    ----------
    gt_frames:
        GT frames with ``attrs["h_samples"]`` (as :mod:`lanebench.converters.tusimple` reads them).  A repeated
        ``image_path`` keeps the last frame, as lane.py's dict does.
    pred_frames:
        Predicted frames, matched by ``image_path``, each with ``attrs["run_time"]`` (ms).  Their points must lie
        on the GT rows (as in prediction files) unless ``interpolate=True`` (see
        :func:`lanebench.converters.tusimple.lanes_at_rows`).
    params:
        :data:`OFFICIAL` (default) or e.g. :data:`LANEATT`.

    Raises
    ------
    OfficialCheckError
        With lane.py's message where lane.py rejects the equivalent files: a different number of predicted and
        GT frames, a prediction without ``run_time``, an unknown image, a ``run_time`` that is not a number.  Its
        ``path`` is ``"<predictions>"`` and its ``line`` the 1-based position in ``pred_frames``.

    Examples
    --------
    >>> rows = [240, 250, 260]
    >>> gt = [Frame("a.jpg", (720, 1280), [[(10, 240), (11, 250), (12, 260)]], attrs={"h_samples": rows})]
    >>> pred = [Frame("a.jpg", (720, 1280), [[(13, 240), (14, 250), (15, 260)]], attrs={"run_time": 5.0})]
    >>> r = evaluate(gt, pred)
    >>> r.accuracy, r.fp, r.fn, r.f1_rates
    (1.0, 0.0, 0.0, 1.0)
    """
    gt_list = list(gt_frames)
    gts = {g.image_path: g for g in gt_list}
    preds = list(pred_frames)
    where = "<predictions>"
    if len(gt_list) != len(preds):
        raise OfficialCheckError(where, None, MSG_COUNT, f"{len(preds)} predicted frames, {len(gt_list)} GT frames")
    cache: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    images, gx, px, rows, rts = [], [], [], [], []
    for i, p in enumerate(preds, start=1):
        if "run_time" not in p.attrs:
            raise OfficialCheckError(where, i, MSG_KEYS, f"{p.image_path}: no run_time")
        g = gts.get(p.image_path)
        if g is None:
            raise OfficialCheckError(where, i, MSG_UNKNOWN, p.image_path)
        if g.image_path not in cache:
            if "h_samples" not in g.attrs:
                raise LaneFormatError(g.image_path, None, "ground-truth frame has no h_samples attribute")
            h = np.asarray(g.attrs["h_samples"], dtype=np.float64)
            try:
                cache[g.image_path] = (lanes_at_rows(g, h), h)
            except ValueError as exc:
                raise LaneFormatError(g.image_path, None, f"ground truth: {exc}") from exc
        x_gt, h = cache[g.image_path]
        rt = run_time_value(p.attrs["run_time"])
        if rt is None:
            raise OfficialCheckError(where, i, MSG_FORMAT, f"{p.image_path}: run_time {p.attrs['run_time']!r}")
        try:
            x_pred = lanes_at_rows(p, h, interpolate=interpolate)
        except ValueError as exc:
            raise LaneFormatError(where, i, str(exc)) from exc
        images.append(p.image_path)
        gx.append(x_gt)
        px.append(x_pred)
        rows.append(h)
        rts.append(rt)
    return _result(images, kernel.pack(gx, px, rows, rts), len(gts), params)


def evaluate_files(gt_file: str | os.PathLike[str], pred_file: str | os.PathLike[str], *,
                   params: Params = OFFICIAL) -> Result:
    """Score a prediction file against a GT label file with lane.py's reading rules and messages.

    Parameters
    ----------
    gt_file:
        JSON lines with ``raw_file``, ``lanes`` and ``h_samples`` (``test_label.json``).
    pred_file:
        JSON lines with ``raw_file``, ``lanes`` (x at the GT's ``h_samples``, -2 where none) and ``run_time``.
    params:
        :data:`OFFICIAL` (default) or e.g. :data:`LANEATT`.

    Raises
    ------
    OfficialCheckError
        Where lane.py rejects the submission, with its message (``.message``), the prediction file and the line
        (see :mod:`lanebench.evaluators.tusimple_rules` for the order of the checks).
    LaneFormatError
        For a malformed GT file (naming the GT file and line).
    """
    # chunk by chunk (bounded memory; lane.py scores each line on its own, so the numbers are the whole file's)
    frames: list[FrameScore] = []
    num_gt = 0
    for sub in iter_submission(str(pred_file), str(gt_file), max_run_time=params.max_run_time, chunk=CHUNK):
        frames.extend(_result(sub.images, sub.batch, sub.num_gt, params).frames)
        num_gt = sub.num_gt
    return Result(tuple(frames), num_gt, params)


# ------------------------------------------------------------------------------------ lanebench evaluate tusimple
def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``lanebench evaluate tusimple`` options (the shared output options come from the command)."""
    parser.add_argument("--gt", required=True, metavar="FILE",
                        help="ground truth: a TuSimple label file with raw_file, lanes and h_samples "
                        "(test_label.json)")
    parser.add_argument("--pred", required=True, metavar="FILE",
                        help="predictions: one JSON line per GT line with raw_file, lanes (x at the GT's "
                        "h_samples, -2 where there is no point) and run_time (ms)")
    parser.add_argument("--max-run-time", type=float, default=OFFICIAL.max_run_time, metavar="MS",
                        help="frames slower than this score (0, 0, 1) (default %(default)g as in lane.py; "
                        "LaneATT's copy uses 20000)")
    parser.add_argument("--official-output", action="store_true",
                        help="print exactly the line lane.py prints instead of the table")


def run_cli(args: argparse.Namespace) -> Evaluation:
    """Evaluate ``args.pred`` against ``args.gt`` (see :func:`add_arguments`)."""
    params = Params(max_run_time=float(args.max_run_time))
    inputs = {"gt": args.gt, "pred": args.pred}
    try:
        result = evaluate_files(args.gt, args.pred, params=params)
    except OfficialCheckError as exc:
        if not args.official_output:
            raise
        # lane.py's __main__: print the message, then sys.exit(message) (stderr, exit status 1).
        return Evaluation(result=None, parameters=params.to_dict(), inputs=inputs, stdout=exc.message,
                          exit_message=exc.message)
    from lanebench.evaluators.tusimple_files import submission_warnings

    warnings = submission_warnings(args.gt, args.pred, [f.image_path for f in result.frames], result.num_gt)
    return Evaluation(result=result, parameters=params.to_dict(), inputs=inputs,
                      stdout=result.official_text() if args.official_output else None, warnings=warnings)


# ------------------------------------------------------------------------------------ the other benchmark hooks
def table_metrics(metrics: Mapping[str, Any], *, iou: float = 0.5, tusimple_f1: str = "rates",
                  **options: Any) -> dict[str, float | None] | None:
    """The ``lanebench table`` numbers of a :meth:`Result.metrics` mapping (None when it is not one).

    ``tusimple_f1`` picks the F1: ``rates`` (``2(1-FP)(1-FN)/(2-FP-FN)``, the F1 of LaneATT's and the LaneAF
    paper's tables) or ``clrnet`` (CLRNet's).  ``iou`` is not used (TuSimple has no IoU threshold).

    >>> m = {"Accuracy": 0.75, "FP": 0.028, "FN": 0.0418, "F1_rates": 0.5, "F1_clrnet": 0.25}
    >>> table_metrics(m)
    {'f1': 50.0, 'accuracy': 75.0, 'fp': 0.028, 'fn': 0.0418}
    """
    if "Accuracy" not in metrics:
        return None
    if tusimple_f1 not in ("rates", "clrnet"):
        raise ValueError(f"tusimple_f1 must be 'rates' or 'clrnet', not {tusimple_f1!r}")

    def percent(v: Any) -> float | None:
        return None if v is None else 100.0 * float(v)

    return {"f1": percent(metrics.get(f"F1_{tusimple_f1}")), "accuracy": percent(metrics["Accuracy"]),
            "fp": metrics.get("FP"), "fn": metrics.get("FN")}


def validation_metrics(gt_frames: Iterable[Frame], pred_frames: Iterable[Frame], *,
                       iou_thresholds: Any = None) -> dict[str, float]:
    """Plain floats for a training loop's log: ``f1`` (:func:`f1_rates`), ``accuracy``, ``fp``, ``fn``
    (``iou_thresholds`` is accepted and ignored: TuSimple has none)."""
    return result_metrics(evaluate(gt_frames, pred_frames))


def result_metrics(result: Result, *, iou_thresholds: Any = None) -> dict[str, float]:
    """:func:`validation_metrics` of a result already computed (e.g. merged across ranks by
    :class:`lanebench.torch_metric.LaneMetric`)."""
    f1 = float(result.f1_rates)
    return {"f1": f1 if math.isfinite(f1) and f1 >= 0 else 0.0, "accuracy": float(result.accuracy),
            "fp": float(result.fp), "fn": float(result.fn)}


def frame_matches(row: Mapping[str, Any], gt_lanes: Sequence[Any], pred_lanes: Sequence[Any]) -> Any:
    """The :class:`lanebench.matches.FrameMatches` of one per-frame row (:meth:`FrameScore.to_row`).

    A GT lane is matched when its best line accuracy reached ``pt_thresh`` (lane.py's 0.85); a prediction is a
    true positive when it is the best prediction of a matched GT lane.  The counts are lane.py's (``matched``,
    ``fp_count``, ``fn_count``); a frame scored (0, 0, 1) by the run-time or too-many-lanes rule says so in the
    note and has no matches.
    """
    from lanebench.matches import from_pairs

    pairs = [(int(m["gt"]), int(m["pred"]), float(m["acc"])) for m in row.get("matches", ())
             if m.get("matched") and m.get("pred", -1) >= 0]
    rule = row.get("rule") or ""
    note = f"acc {float(row.get('acc', 0.0)):.3f}" + (f", scored (0, 0, 1) by the {rule} rule" if rule else "")
    return from_pairs(row["image_path"], gt_lanes, pred_lanes, pairs, note=note,
                      tp=int(row.get("matched", len(pairs))), fp=int(row.get("fp_count", 0)),
                      fn=int(row.get("fn_count", len(gt_lanes) - len(pairs))))


def show_matches(args: argparse.Namespace) -> tuple[list[tuple[Any, str]], str]:
    """``lanebench show lanes``: each predicted image's lanes at the GT rows and which matched (lane.py's rules).

    ``args.gt`` is the label file, ``args.pred`` the prediction file, ``args.root`` the folder the ``raw_file``
    paths are relative to (default: the label file's folder).
    """
    result = evaluate_files(args.gt, args.pred)  # checks both files as lane.py does

    def records(path: str) -> dict:
        with open(path, encoding="utf-8") as fh:
            recs = [json.loads(line) for line in fh if line.strip()]
        return {r["raw_file"]: r for r in recs}

    gts, preds = records(args.gt), records(args.pred)

    def points(xs: Sequence[Sequence[float]], rows: Sequence[float]) -> list[list[tuple[float, float]]]:
        return [[(x, y) for x, y in zip(lane, rows, strict=True) if x >= 0] for lane in xs]

    root = args.root or os.path.dirname(os.path.abspath(args.gt))
    out = []
    for row in result.per_frame_rows():
        g = gts[row["image_path"]]
        rows = g["h_samples"]
        m = frame_matches(row, points(g["lanes"], rows), points(preds[row["image_path"]]["lanes"], rows))
        out.append((m, os.path.join(root, row["image_path"])))
    return out, "the TuSimple evaluator (official lane.py rules)"
