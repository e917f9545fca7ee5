"""LLAMAS lane regression: the mean absolute error of ``lane_regression/evaluate.py`` (unsupervised_llamas), exactly.

The submission is one JSON object ``{"<sequence>/<timestamp>.json": {"l1": [...], "l0": [...], "r0": [...],
"r1": [...]}}`` with, per lane, 717 x values (every image row) or 417 (rows 300..716).  Rules of the original:

* the reference is the official per-row lane (-1 where there is none, which becomes NaN) on rows 300..716;
* a lane of fewer than 417 values fails an assert (``AssertionError: Need at least 417 pixels per lane``), a
  length other than 417 or 717 raises ``NotImplementedError``; a NaN where the reference has a value fails an
  assert (``AssertionError: NaNs not allowe within lower part of image``, sic); a missing image or lane raises
  ``KeyError``.  Here each of these raises :class:`OfficialToolError` naming the original's exception;
* a prediction of -1 is compared as a number, not read as "no value";
* per image and lane: ``nanmean(|reference - prediction|)``; NaN when the reference has no value on rows
  300..716 (the original warns ``Mean of empty slice``; here the count is ``RegressionResult.empty_lanes``);
* per lane: ``nanmean`` over the images; overall: ``nanmean`` over all (image, lane) values, listed lane by
  lane (l1 of every image, then l0, r0, r1), as the original concatenates them.

NaN means are computed as numpy's ``nanmean`` does (NaN replaced by 0, numpy's pairwise sum, divided by the
count), so the numbers agree to the last bit.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lanebench.converters.llamas import (
    frame_key,
    kept_lanes,
    label_key,
    load_label,
    parse_label,
    read_regression_json,
    walk_labels,
)
from lanebench.converters.llamas_lanes import (
    FOUR_LANES,
    IMAGE_HEIGHT,
    DerivationError,
    four_lane_values,
    lanes_row_values,
    points_to_row_values,
)
from lanebench.errors import LaneFormatError, OfficialToolError
from lanebench.evaluation import summary_frame
from lanebench.frame import Frame

__all__ = ["CUTOFF", "ImageRegression", "RegressionResult", "compare_lane", "evaluate_regression",
           "evaluate_regression_files", "label_lane_values", "nanmean"]

CUTOFF = 300  # compare_lane(vertical_cutoff=300)
ROWS = IMAGE_HEIGHT - CUTOFF  # 417


def nanmean(values: Sequence[float] | np.ndarray) -> float:
    """``numpy.nanmean`` of a 1-D array without its warning: NaN for no finite value.

    >>> nanmean([1.0, float("nan"), 2.0]), math.isnan(nanmean([float("nan")]))
    (1.5, True)
    """
    arr = np.array(values, dtype=np.float64)
    mask = np.isnan(arr)
    cnt = int((~mask).sum())
    if cnt == 0:
        return float("nan")
    arr[mask] = 0.0
    return float(np.sum(arr) / cnt)


def compare_lane(reference: np.ndarray, detected: Sequence[Any], *, path: str = "<submission>",
                 where: str = "") -> float:
    """``compare_lane``: mean absolute deviation on rows 300..716 (NaN when the reference has no value there).

    ``reference`` holds 717 row values (-1 = none); ``detected`` 717 or 417 values.

    >>> ref = np.full(717, -1.0); ref[300:] = 100.0
    >>> compare_lane(ref, [97.0] * 417), compare_lane(ref, [-1] * 717)
    (3.0, 101.0)
    """
    if not isinstance(detected, (list, tuple, np.ndarray)):
        raise OfficialToolError(path, None, f"{where}expected a list of x values", original="TypeError")
    n = len(detected)
    if n < ROWS:
        raise OfficialToolError(path, None, f"{where}{n} values: Need at least 417 pixels per lane",
                                original="AssertionError")
    if n == IMAGE_HEIGHT:
        detected = detected[CUTOFF:]
    elif n != ROWS:
        raise OfficialToolError(path, None, f"{where}Evaluations not implemented for length of detected lane: {n}",
                                original="NotImplementedError")
    if not set(map(type, detected)) <= {int, float, bool, np.float64}:  # math.isnan() in the original
        bad = [v for v in detected if not isinstance(v, (int, float, np.floating, np.integer))]
        if bad:
            raise OfficialToolError(path, None, f"{where}not a number: {bad[0]!r}", original="TypeError")
    det = np.asarray(detected, dtype=np.float64)
    ref = np.asarray(reference, dtype=np.float64)[CUTOFF:].copy()
    ref[ref == -1] = np.nan
    if (np.isnan(det) & ~np.isnan(ref)).any():
        raise OfficialToolError(path, None, f"{where}NaNs not allowe within lower part of image",
                                original="AssertionError")
    return nanmean(np.abs(np.subtract(ref, det)))


@dataclass(frozen=True)
class ImageRegression:
    """Per image: the mean absolute error of each lane ``l1, l0, r0, r1`` (NaN: no reference on rows 300..716)."""

    key: str
    errors: tuple[float, float, float, float]


@dataclass(frozen=True)
class RegressionResult:
    """Lane regression over a set of images; merge partial results with :meth:`merge`."""

    images: tuple[ImageRegression, ...] = ()
    params: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "images", tuple(self.images))
        object.__setattr__(self, "params", dict(self.params))

    def merge(self, other: RegressionResult) -> RegressionResult:
        """The result over the images of both."""
        return RegressionResult(self.images + other.images, self.params)

    @property
    def per_lane(self) -> dict[str, float]:
        """``{lane: nanmean over images}`` for l1, l0, r0, r1."""
        return {name: nanmean([im.errors[k] for im in self.images]) for k, name in enumerate(FOUR_LANES)}

    @property
    def overall(self) -> float:
        """``nanmean`` of every (image, lane) value, lane by lane as the original concatenates them."""
        return nanmean([im.errors[k] for k in range(len(FOUR_LANES)) for im in self.images])

    @property
    def empty_lanes(self) -> int:
        """(image, lane) pairs without a reference value on rows 300..716 (one RuntimeWarning each originally)."""
        return sum(math.isnan(v) for im in self.images for v in im.errors)

    def official_text(self) -> str:
        """The two lines the original prints (numpy 2 ``repr`` of the per-lane dict)."""
        lanes = ", ".join(f"'{k}': np.float64({v!r})" for k, v in self.per_lane.items())
        return f"Overall mean absolute error {self.overall!r}\nInvidiaul lanes {{{lanes}}}"

    def format(self) -> str:
        """A readable table."""
        lines = [f"LLAMAS lane regression (mean absolute error in px, rows 300..716; {len(self.images)} images)",
                 f"{'lane':>8} {'MAE':>12}"]
        for k, v in self.per_lane.items():
            lines.append(f"{k:>8} {v:>12.6f}")
        lines.append(f"{'overall':>8} {self.overall:>12.6f}")
        if self.empty_lanes:
            lines.append(f"(image, lane) pairs without reference on rows 300..716 (skipped): {self.empty_lanes}")
        return "\n".join(lines)

    def metrics(self) -> dict[str, Any]:
        """All metrics, JSON-serialisable (NaN stays a float NaN; the CLI writes it as null)."""
        return {"benchmark": "llamas", "metric": "regression", "params": dict(self.params),
                "images": len(self.images), "overall_mean_abs_error": self.overall, "per_lane": self.per_lane,
                "empty_lanes": self.empty_lanes}

    def summary_rows(self) -> list[dict[str, Any]]:
        """One row per lane and the overall row."""
        return [{"lane": k, "mae": v} for k, v in self.per_lane.items()] + [{"lane": "overall", "mae": self.overall}]

    def to_frame(self):
        """A pandas DataFrame of :meth:`summary_rows`."""
        return summary_frame(self)

    def per_frame_rows(self) -> list[dict[str, Any]]:
        """Per image: the error of each lane."""
        return [{"image_path": im.key, **dict(zip(FOUR_LANES, im.errors, strict=True))} for im in self.images]


def _frame_values(frame: Frame) -> np.ndarray:
    values = []
    ids = []
    for lane, attrs in zip(frame.lanes, frame.lane_attrs, strict=True):
        if attrs.get("lane_id") in FOUR_LANES:
            ids.append(attrs["lane_id"])
            values.append(points_to_row_values(lane))
    return four_lane_values(ids, values)


def _score(key: str, reference: np.ndarray, submission: Mapping[str, Any], path: str) -> ImageRegression:
    entry_key = key + ".json"  # helper_scripts.get_label_base keeps the suffix
    if entry_key not in submission:
        raise OfficialToolError(path, None, f"no entry {entry_key!r} in the submission", original="KeyError")
    lanes = submission[entry_key]
    if not isinstance(lanes, Mapping):
        raise OfficialToolError(path, None, f"entry {entry_key!r} is not an object", original="TypeError")
    errors = []
    for k, name in enumerate(FOUR_LANES):
        if name not in lanes:
            raise OfficialToolError(path, None, f"entry {entry_key!r} has no lane {name!r}", original="KeyError")
        errors.append(compare_lane(reference[k], lanes[name], path=path, where=f"{entry_key} {name}: "))
    return ImageRegression(key, tuple(errors))


def evaluate_regression(gt_frames: Iterable[Frame], submission: Mapping[str, Any], *,
                        path: str = "<submission>") -> RegressionResult:
    """The official lane regression of ``submission`` (the parsed JSON) against frames read from LLAMAS labels."""
    images = [_score(frame_key(f), _frame_values(f), submission, path) for f in gt_frames]
    return RegressionResult(images, {"cutoff": CUTOFF})


def label_lane_values(path: str | os.PathLike[str]) -> np.ndarray:
    """The official per-row x of a label file's lanes ``[l1, l0, r0, r1]``, shape ``(4, 717)``, -1 = no value.

    The derivation both scripts read their ground truth with (``read_json``'s lane cleaning, then
    ``get_horizontal_values_for_four_lanes``): the regression's reference, and the lane F1's GT polylines
    (:func:`lanebench.evaluators.llamas_f1.gt_polylines_from_values`).  No :class:`~lanebench.frame.Frame` is
    built.  Where the original crashes, :class:`OfficialToolError`; malformed input, :class:`LaneFormatError`.
    """
    values, err = labels_lane_values([path])
    if err is not None:
        raise err[1]
    return values[0]


def _label_lanes(path: str | os.PathLike[str]) -> tuple[Any, list[int], list[str]]:
    """A label file parsed (no raw values kept), the indices of the lanes ``read_json`` keeps and their ids."""
    record, text = load_label(path)
    name = os.fspath(path)
    label = parse_label(record, path=name, text=text, raw=False)
    kept, ids, _ = kept_lanes(label, path=name, text=text)
    return label, kept, ids


def _derivation_error(path: Path, label: Any, kept: list[int], exc: DerivationError) -> LaneFormatError:
    reason = f"lane {label.lanes[kept[exc.lane or 0]].lane_id!r}: {exc.reason}"
    if exc.original is None:
        return LaneFormatError(str(path), None, reason)
    return OfficialToolError(str(path), None, reason, original=exc.original)


LABEL_BATCH = 256  # label files the runners derive together (their lanes in one vectorised call)


def labels_lane_values(paths: Sequence[str | os.PathLike[str]]
                       ) -> tuple[list[np.ndarray], tuple[int, Exception] | None]:
    """:func:`label_lane_values` of several label files, in order, until the first one that fails: the values of
    the files before it and ``(its index, its error)`` (``None`` when all succeed).

    The lanes of all the files are derived in one vectorised call (the runners pass :data:`LABEL_BATCH` files at a
    time); when that call fails, the files are derived one by one, so the error is the first file's in order, as
    the original, which derives each label as it reads it, reports it.  The error is whatever reading the file
    raised (a missing file's ``FileNotFoundError``, an ``OSError``...), returned, not raised, so that the caller
    meets it after the files before it.
    """
    parsed = []
    err: tuple[int, Exception] | None = None
    for i, path in enumerate(paths):
        try:
            parsed.append(_label_lanes(path))
        except Exception as exc:  # (any error: the files before it are derived first, as in the original)
            err = (i, exc)
            break
    try:
        values = lanes_row_values([label.lanes[k].parsed for label, kept, _ in parsed for k in kept])
    except DerivationError:
        out = []
        for i, (label, kept, ids) in enumerate(parsed):
            try:
                out.append(four_lane_values(ids, lanes_row_values([label.lanes[k].parsed for k in kept])))
            except DerivationError as exc:
                return out, (i, _derivation_error(Path(paths[i]), label, kept, exc))
        raise AssertionError("the files failed together, but none alone") from None  # pragma: no cover
    out = []
    k = 0
    for _, kept, ids in parsed:
        out.append(four_lane_values(ids, values[k : k + len(kept)]))
        k += len(kept)
    return out, err


def batched_lane_values(paths: Sequence[str | os.PathLike[str]]
                        ) -> Iterator[tuple[int, list[np.ndarray], tuple[int, Exception] | None]]:
    """:func:`labels_lane_values` of ``paths``, :data:`LABEL_BATCH` files at a time (only one batch's 717-row
    values are held): ``(offset of the batch, its values, its error)``, the error's index within the batch; the
    batch that fails is the last one."""
    for a in range(0, len(paths), LABEL_BATCH):
        values, err = labels_lane_values(paths[a : a + LABEL_BATCH])
        yield a, values, err
        if err is not None:
            return


def evaluate_regression_files(label_dir: str | os.PathLike[str],
                              submission: str | os.PathLike[str]) -> RegressionResult:
    """The official lane regression of a submission JSON over every label below ``label_dir``.

    The original reads the labels of ``dataset_constants.LABELS/<split>`` (a placeholder path there); give that
    folder, e.g. ``ROOT/labels/valid`` (the original's default split).
    """
    data = read_regression_json(submission)
    images = []
    paths = walk_labels(label_dir, sort=False)
    for a, values, err in batched_lane_values(paths):
        # derived together, scored in order: the first failing label (derivation or scoring) is the original's
        for path, v in zip(paths[a : a + len(values)], values, strict=True):
            images.append(_score(label_key(path), v, data, str(submission)))
        if err is not None:
            raise err[1]
    return RegressionResult(images, {"cutoff": CUTOFF})
