"""The CULane scorers papers use, side by side: how much the choice of scorer moves the number.

Published CULane figures come from the official C++ (:mod:`.culane`, ``impl="official"``), from LaneATT's Python
``utils/culane_metric.py`` with its raster IoU (:mod:`.culane_laneatt`, ``impl="laneatt"``) or from the same script's
shapely IoU (:mod:`.culane_continuous`, ``impl="continuous"``).  :func:`compare_files`, :func:`compare_splits` and
:func:`compare` score the same inputs with each and return a :class:`Comparison`: one row per implementation with
its TP/FP/FN, precision, recall and F1 and the differences from the official C++ (``lanebench evaluate culane
--impl all``).  Each implementation reads the files with its own rules, so an input one of them cannot score (the
LaneATT script crashes on a missing prediction file, where the C++ counts no lanes) gives that row an error instead
of numbers, and the other rows are still there.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from lanebench.errors import LaneFormatError
from lanebench.evaluation import summary_frame
from lanebench.evaluators import culane as _official
from lanebench.evaluators import culane_laneatt as _laneatt

__all__ = ["IMPLS", "Comparison", "compare", "compare_files", "compare_splits"]

#: Every CULane implementation, the official C++ first (the reference of the differences).
IMPLS: tuple[str, ...] = ("official", *_laneatt.IMPLS)
_WHAT = {
    "official": "SCNN lane_evaluation (C++)",
    "laneatt": "LaneATT culane_metric.py, raster",
    "continuous": "LaneATT culane_metric.py, shapely",
}


def _is_score(v: float) -> bool:
    """An F that is a real F1 (the C++ prints -1 or -nan where there is nothing to score)."""
    return math.isfinite(v) and v >= 0


def _num(v: float, width: int) -> str:
    """A ratio in a fixed-width cell: 6 decimals (4 when narrow); NaN as the C++ prints it (``-nan``)."""
    if math.isnan(v):
        return f"{'-nan':>{width}}"
    return f"{float(v):>{width}.{6 if width >= 10 else 4}f}"


@dataclass(frozen=True)
class Comparison:
    """The results of several CULane implementations on the same inputs.

    ``results[impl]`` is the implementation's result (:class:`lanebench.evaluators.culane.Result` or
    :class:`lanebench.evaluators.culane_laneatt.Result`) or the :class:`~lanebench.errors.LaneFormatError` it
    raised on these inputs.  Differences are taken against ``"official"`` when it is there.
    """

    results: Mapping[str, Any]
    params: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "results", dict(self.results))
        object.__setattr__(self, "params", {"impl": "all", "impls": list(self.results), **dict(self.params)})

    @property
    def scored(self) -> dict[str, Any]:
        """The implementations that produced a result."""
        return {k: v for k, v in self.results.items() if not isinstance(v, Exception)}

    @property
    def errors(self) -> dict[str, LaneFormatError]:
        """The implementations that cannot score these inputs, with their error."""
        return {k: v for k, v in self.results.items() if isinstance(v, Exception)}

    def _any(self) -> Any:
        if not self.scored:
            raise ValueError("no implementation could score these inputs: " + "; ".join(
                f"{k}: {v}" for k, v in self.errors.items()))
        return next(iter(self.scored.values()))

    @property
    def thresholds(self) -> tuple[float, ...]:
        return tuple(self._any().thresholds)

    @property
    def primary_threshold(self) -> float:
        return self._any().primary_threshold

    @property
    def groups(self) -> tuple[str, ...]:
        first = self._any()
        return tuple(first.counts) if isinstance(first, _official.Result) else first.groups

    def get(self, impl: str, group: str = "total", threshold: float | None = None):
        """Counts of one implementation (``tp``, ``fp``, ``fn``, ``precision``, ``recall``, ``f1``)."""
        r = self.results[impl]
        if isinstance(r, Exception):
            raise r
        t = self.primary_threshold if threshold is None else threshold
        return r.get(group, t)

    def rows(self, group: str = "total", threshold: float | None = None) -> list[dict[str, Any]]:
        """One row per implementation: counts, ratios and the differences from the official C++ (``dTP`` ...;
        ``dF1`` is None where either F is not a real F1, e.g. the C++'s -1 / -nan)."""
        t = self.primary_threshold if threshold is None else threshold
        ref = self.get("official", group, t) if "official" in self.scored else None
        out = []
        for impl, r in self.results.items():
            row: dict[str, Any] = {"impl": impl, "category": group, "iou": t}
            if isinstance(r, Exception):
                row["error"] = str(r)
                out.append(row)
                continue
            c = r.get(group, t)
            row.update(TP=c.tp, FP=c.fp, FN=c.fn, precision=c.precision, recall=c.recall, F1=c.f1)
            if ref is not None:
                row.update(dTP=c.tp - ref.tp, dFP=c.fp - ref.fp, dFN=c.fn - ref.fn,
                           dF1=c.f1 - ref.f1 if _is_score(c.f1) and _is_score(ref.f1) else None)
            out.append(row)
        return out

    # -- the hook's outputs -----------------------------------------------------------------------------------
    def summary_rows(self) -> list[dict[str, Any]]:
        """:meth:`rows` for every group and threshold."""
        return [row for g in self.groups for t in self.thresholds for row in self.rows(g, t)]

    def metrics(self) -> dict[str, Any]:
        """Every implementation's metrics (or error) by name, and the comparison rows."""
        impls: dict[str, Any] = {}
        for impl, r in self.results.items():
            if isinstance(r, Exception):
                impls[impl] = {"impl": impl, "error": str(r), "original": getattr(r, "original", None)}
            else:
                impls[impl] = {"impl": impl, **r.metrics()}
        return {"params": dict(self.params), "impls": impls, "comparison": self.summary_rows()}

    def per_frame_rows(self) -> list[dict[str, Any]]:
        """Every implementation's per-image rows, each with its ``impl``."""
        out = []
        for impl, r in self.scored.items():
            out += [{"impl": impl, **row} for row in r.per_frame_rows()]
        return out

    def to_frame(self):
        """The summary rows (one per implementation, group and threshold) as a pandas DataFrame."""
        return summary_frame(self)

    def merge(self, other: Comparison) -> Comparison:
        """The comparison over the images of both (each implementation's results merged; an implementation that
        failed on either part keeps the first error)."""
        if list(self.results) != list(other.results):
            raise ValueError("cannot merge comparisons of different implementations")
        merged = {}
        for impl, r in self.results.items():
            o = other.results[impl]
            merged[impl] = r if isinstance(r, Exception) else o if isinstance(o, Exception) else r.merge(o)
        return Comparison(merged, {k: v for k, v in self.params.items() if k not in ("impl", "impls")})

    def official_text(self) -> str:
        """What the official C++ prints for the total (its result's :meth:`official_text`)."""
        r = self.results.get("official")
        if r is None or isinstance(r, Exception):
            raise ValueError("the official scorer has no result here")
        return r.official_text()

    def format(self) -> str:
        """One table, a row per implementation (total at the main threshold), then F1 per category if any."""
        t = self.primary_threshold
        first = self._any()
        p = first.params
        size = p.get("image_size", _official.DEFAULT_SIZE)
        n_images = len(first.frames) if isinstance(first, _official.Result) else len(first.images)
        lines = [f"CULane, one row per scorer: IoU > {t:g}, lane width {p.get('width', 30)}, {size[1]}x{size[0]}, "
                 f"{n_images} images; d = difference from the official C++",
                 f"{'impl':<11} {'TP':>7} {'FP':>7} {'FN':>7} {'precision':>10} {'recall':>10} {'F1':>10} "
                 f"{'dTP':>6} {'dFP':>6} {'dFN':>6} {'dF1':>10}  scorer"]
        for row in self.rows("total", t):
            impl = row["impl"]
            if "error" in row:
                lines.append(f"{impl:<11} cannot score these inputs: {row['error']}")
                continue
            d = ("" if "dTP" not in row else
                 f" {row['dTP']:>+6d} {row['dFP']:>+6d} {row['dFN']:>+6d} "
                 + (f"{row['dF1']:>+10.6f}" if row["dF1"] is not None else f"{'n/a':>10}"))
            lines.append(f"{impl:<11} {row['TP']:>7} {row['FP']:>7} {row['FN']:>7} {_num(row['precision'], 10)} "
                         f"{_num(row['recall'], 10)} {_num(row['F1'], 10)}{d or ' ' * 32}  {_WHAT.get(impl, '')}")
        if len(self.thresholds) > 1:
            ref = self.results.get("official")
            ref_m = None if ref is None or isinstance(ref, Exception) else ref.mf1("total")
            lines += ["", f"mF1 = mean F1 over the {len(self.thresholds)} IoU thresholds (the C++'s -nan counted as 0)"]
            for impl, r in self.scored.items():
                m = r.mf1("total")
                d = "" if ref_m is None else f"  d {m - ref_m:+.6f}"
                lines.append(f"{impl:<11} {m:>10.6f}{d}")
        cats = [g for g in self.groups if g != "total"]
        if cats:
            lines += ["", f"F1 per category (IoU > {t:g})",
                      f"{'impl':<11} " + " ".join(f"{c:>8}" for c in cats)]
            for impl in self.scored:
                vals = [self.get(impl, c, t).f1 for c in cats]
                lines.append(f"{impl:<11} " + " ".join(_num(float(v), 8) for v in vals))
        return "\n".join(lines)


def _run_all(impls: Sequence[str], run: Callable[[str], Any]) -> Comparison:
    """``run(impl)`` for each implementation; an input error becomes that row's error.  The parameters shared by
    all (thresholds, width, image size) are taken from the first result."""
    results: dict[str, Any] = {}
    for impl in impls:
        if impl not in IMPLS:
            raise ValueError(f"impl must be among {', '.join(IMPLS)}, not {impl!r}")
        try:
            results[impl] = run(impl)
        except LaneFormatError as exc:
            results[impl] = exc
    first = next((r for r in results.values() if not isinstance(r, Exception)), None)
    return Comparison(results, {k: v for k, v in (first.params if first else {}).items() if k != "impl"})


def compare_files(anno_dir, detect_dir, list_file, *, impls: Sequence[str] = IMPLS, **options: Any) -> Comparison:
    """Every implementation's ``evaluate_files`` on one list (``options``: ``iou_thresholds``, ``width``,
    ``image_size``, ``workers``, ``category``)."""
    def run(impl: str):  # culane.IMPL_MODULES hands each impl to its module
        return _official.evaluate_files(anno_dir, detect_dir, list_file, impl=impl, **options)

    return _run_all(impls, run)


def compare_splits(anno_dir, detect_dir, split_dir, *, impls: Sequence[str] = IMPLS, **options: Any) -> Comparison:
    """Every implementation's ``evaluate_splits`` on the nine category lists."""
    def run(impl: str):
        return _official.evaluate_splits(anno_dir, detect_dir, split_dir, impl=impl, **options)

    return _run_all(impls, run)


def compare(gt_frames: Iterable, pred_frames: Iterable, *, impls: Sequence[str] = IMPLS,
            **options: Any) -> Comparison:
    """Every implementation's ``evaluate`` on frames.

    >>> from lanebench.frame import Frame
    >>> lane = [(600.0 + 2 * k, 590.0 - 10 * k) for k in range(20)]
    >>> gt = [Frame("a.jpg", (590, 1640), [lane])]
    >>> c = compare(gt, [Frame("a.jpg", (590, 1640), [[(x + 10.1, y) for x, y in lane]])])  # IoU near 0.5
    >>> [(row["impl"], row["TP"], row["dTP"]) for row in c.rows()]
    [('official', 1, 0), ('laneatt', 1, 0), ('continuous', 0, -1)]
    """
    gts, preds = list(gt_frames), list(pred_frames)

    def run(impl: str):
        return _official.evaluate(gts, preds, impl=impl, **options)

    return _run_all(impls, run)
