"""LLAMAS marker segmentation: ``evaluation/evaluate_segmentation.py`` and ``segmentation_metrics.py``, exactly.

Submission: one 8-bit PNG per label and class, ``SEG/<sequence>/<timestamp>.json_<k>.png`` (0..255, read in
grayscale and divided by 255).  Binary evaluation uses ``k = 1`` (lane markers); multi-class uses ``k = 0..4``
(background, l1, l0, r0, r1).

Target (``label_scripts/segmentation_labels.py`` + ``visualize_labels.create_segmentation_image``): the lanes
``read_json`` keeps (lanes under 20 px tall dropped, ids renumbered), each marker's **world** start and end
projected with the label's ``projection_matrix`` (``P @ p``, divided by the third coordinate), widened by
0.1 m (``P[0, 0] * 0.1 / z / 2`` pixels each side), the four corners stored as float32, rounded half to even
and drawn with ``cv2.fillConvexPoly(..., LINE_AA)`` **twice** -- unless the rounded start and end rows are
equal.  Binary: colour 1 on a grey image.  Multi-class: each lane in its ``DICT_COLORS`` colour on a BGR image;
a class is the pixels of exactly that colour (anti-aliased edges and other lanes belong to no lane class), and
background is every pixel of none of the four classes.

Metric (``binary_approx_auc``, per image and class): for ``t = (100 - i) / 100``, ``i = 0..100``, predict
``p >= t``; ``P = tp / (tp + fp)`` (0 when nothing is predicted), ``R = tp / (tp + fn)`` (0 when the target is
empty); ``auc += (R_i - R_{i-1}) * P_{i-1}`` starting from ``P = 1, R = 0``; the "corner" is the first threshold
with the largest ``P * R``.  The results are averaged **per image** (mean of the per-image auc, precision, recall
and threshold).  Quirks kept: an all-255 prediction gets AUC 1 (recall jumps to 1 at ``t = 1.0`` with the initial
``P = 1``); a perfect mask stored at 128 gets AUC 0; an image without a given lane scores 0 for it.

Counting is done on the 256 grey levels (a histogram per target class), which gives the same integers as the
original's 101 full-image comparisons.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from lanebench.converters.llamas import (
    ParsedLabel,
    frame_key,
    kept_lanes,
    label_key,
    label_markers,
    load_label,
    parse_label,
    walk_labels,
)
from lanebench.converters.llamas_lanes import IMAGE_HEIGHT, IMAGE_WIDTH
from lanebench.errors import OfficialToolError
from lanebench.evaluation import summary_frame
from lanebench.frame import Frame
from lanebench.parallel import run_chunked

__all__ = [
    "CLASSES", "DICT_COLORS", "METRICS", "ImageSegmentation", "SegmentationResult", "auc_from_counts",
    "binary_approx_auc", "binary_target", "evaluate_segmentation", "evaluate_segmentation_files",
    "marker_polygons", "multi_class_target", "uint8_approx_auc",
]

MARKER_WIDTH = 0.1  # create_segmentation_image: project_lane_marker(..., width=.1, ...)
NUM_STEPS = 100  # binary_approx_auc: 101 thresholds 1.00 .. 0.00
METRICS = ("recall", "precision", "threshold", "auc")  # the original's key order
CLASSES = {0: "background", 1: "l1", 2: "l0", 3: "r0", 4: "r1"}

# label_scripts/dataset_constants.py: DICT_COLORS = dict(zip(LANE_NAMES, DCOLORS)) (BGR)
_LANE_NAMES = ("l6", "l5", "l4", "l3", "l2", "l1", "l0", "r0", "r1", "r2", "r3", "r4", "r5", "r6", "r7", "r8")
_DCOLORS = ((75, 25, 230), (75, 180, 60), (200, 130, 0), (48, 130, 245), (180, 30, 145), (0, 0, 255),
            (24, 140, 34), (255, 0, 0), (0, 255, 255), (40, 110, 170), (200, 250, 255), (255, 190, 230),
            (0, 0, 128), (195, 255, 170), (0, 128, 128), (195, 255, 170))
DICT_COLORS: Mapping[str, tuple[int, int, int]] = dict(zip(_LANE_NAMES, _DCOLORS, strict=True))


# ---------------------------------------------------------------------------------------------------------------
# targets


def marker_polygons(label: ParsedLabel, lanes: Sequence[int]) -> list[tuple[int, np.ndarray]]:
    """``project_lane_marker`` geometry: ``(lane index, int32 corners (4, 2))`` of every marker that is drawn.

    Markers whose rounded start and end rows are equal are not drawn (the original skips them).
    """
    matrix = np.asarray(label.raw_projection_matrix)
    out = []
    for lane_index in lanes:
        m = label.lanes[lane_index].parsed
        for ws, we in zip(m.world_start, m.world_end, strict=True):
            p1 = np.asarray(ws.tolist())
            p2 = np.asarray(we.tolist())
            # project_point: projection_matrix.dot(point), then divided by its third coordinate (numpy, as there)
            q1 = matrix.dot(p1)
            q1 /= q1[2]
            q2 = matrix.dot(p2)
            q2 /= q2[2]
            points = np.zeros((4, 2), dtype=np.float32)
            half1 = matrix[0, 0] * MARKER_WIDTH / p1[2] / 2.0
            points[0, 0] = q1[0] - half1
            points[0, 1] = q1[1]
            points[1, 0] = q1[0] + half1
            points[1, 1] = q1[1]
            half2 = matrix[0, 0] * MARKER_WIDTH / p2[2] / 2.0
            points[2, 0] = q2[0] + half2
            points[2, 1] = q2[1]
            points[3, 0] = q2[0] - half2
            points[3, 1] = q2[1]
            if not np.isfinite(points).all():
                raise OfficialToolError("<label>", None, "a marker projects to infinity (world z = 0)",
                                        original="RuntimeWarning: invalid value encountered in cast")
            corners = np.round(points).astype(np.int32)  # float32 round half to even, then int32
            if corners[0, 1] != corners[3, 1]:
                out.append((lane_index, corners))
    return out


def _draw(image: np.ndarray, polygons: list[tuple[int, np.ndarray]], colour_of: Callable[[int], Any]) -> None:
    for lane_index, corners in polygons:
        colour = colour_of(lane_index)
        cv2.fillConvexPoly(image, corners, colour, cv2.LINE_AA, 0)
        cv2.fillConvexPoly(image, corners, colour, cv2.LINE_AA, 0)  # drawn twice, as the original


def binary_target(label: ParsedLabel, *, path: str = "<label>") -> np.ndarray:
    """``create_binary_segmentation_label``: ``uint8`` ``(717, 1276)``, 1 on the markers of the kept lanes."""
    kept, _, _ = kept_lanes(label, path=path)
    image = np.zeros((IMAGE_HEIGHT, IMAGE_WIDTH), dtype=np.uint8)
    _draw(image, _polygons(label, kept, path), lambda _: 1)
    return image


def multi_class_target(label: ParsedLabel, *, path: str = "<label>") -> np.ndarray:
    """``create_multi_class_segmentation_label``: ``uint8`` ``(717, 1276, 5)`` = background, l1, l0, r0, r1."""
    kept, ids, _ = kept_lanes(label, path=path)
    colours = {}
    for i, lane_id in zip(kept, ids, strict=True):
        if lane_id not in DICT_COLORS:
            raise OfficialToolError(path, None, f"lane id {lane_id!r} (after renumbering) has no colour in "
                                    "dataset_constants.DICT_COLORS", original="KeyError")
        colours[i] = DICT_COLORS[lane_id]
    image = np.zeros((IMAGE_HEIGHT, IMAGE_WIDTH, 3), dtype=np.uint8)  # cvtColor(GRAY2BGR) of a zero image
    _draw(image, _polygons(label, kept, path), lambda i: colours[i])
    packed = (image[:, :, 0].astype(np.int32) << 16) | (image[:, :, 1].astype(np.int32) << 8) | image[:, :, 2]
    classes = [(packed == (b << 16 | g << 8 | r)).astype(np.uint8)  # (image == colour).all(axis=2)
               for b, g, r in (DICT_COLORS[name] for name in ("l1", "l0", "r0", "r1"))]
    no_marker = (classes[0] + classes[1] + classes[2] + classes[3]) == 0
    return np.stack([no_marker, *classes], axis=2).astype(np.uint8)


def _polygons(label: ParsedLabel, kept: Sequence[int], path: str) -> list[tuple[int, np.ndarray]]:
    try:
        return marker_polygons(label, kept)
    except OfficialToolError as exc:
        raise OfficialToolError(path, None, exc.reason, original=exc.original) from None


# ---------------------------------------------------------------------------------------------------------------
# the metric


def auc_from_counts(tp: Sequence[int], fp: Sequence[int], fn: Sequence[int]) -> dict[str, float]:
    """``binary_approx_auc``'s loop over the 101 thresholds, from the counts at each threshold (1.00 first)."""
    auc_value = 0
    corner_precision = corner_recall = corner_auc = corner_threshold = 0
    precisions, recalls = [1], [0]
    for i in range(NUM_STEPS + 1):
        threshold = (NUM_STEPS - i) / NUM_STEPS
        t_p, f_p, f_n = int(tp[i]), int(fp[i]), int(fn[i])
        precision = 0 if (t_p + f_p) == 0 else t_p / (t_p + f_p)
        recall = 0 if (t_p + f_n) == 0 else t_p / (t_p + f_n)
        if precision * recall > corner_auc:
            corner_auc = precision * recall
            corner_precision, corner_recall, corner_threshold = precision, recall, threshold
        precisions.append(precision)
        recalls.append(recall)
        auc_value += (recalls[-1] - recalls[-2]) * precisions[-2]
    return {"recall": corner_recall, "precision": corner_precision, "threshold": corner_threshold, "auc": auc_value}


def _thresholds() -> np.ndarray:
    return np.array([(NUM_STEPS - i) / NUM_STEPS for i in range(NUM_STEPS + 1)])


def uint8_approx_auc(prediction: np.ndarray, label: np.ndarray) -> dict[str, float]:
    """:func:`binary_approx_auc` of a ``uint8`` prediction image (divided by 255 as the original does), fast.

    >>> label = np.zeros((4, 4), np.uint8); label[1, 1:3] = 1
    >>> uint8_approx_auc(np.full((4, 4), 255, np.uint8), label)["auc"]
    1.0
    >>> uint8_approx_auc(label * 128, label)["auc"]
    0.0
    """
    pred = np.asarray(prediction)
    lab = np.asarray(label)
    if pred.shape != lab.shape:
        raise ValueError(f"operands could not be broadcast together with shapes {pred.shape} {lab.shape}")
    if pred.dtype != np.uint8:
        raise TypeError("uint8_approx_auc needs a uint8 image; use binary_approx_auc for float predictions")
    if lab.dtype == np.uint8 and int(lab.max(initial=0)) <= 1:  # the usual 0/1 target: one histogram pass
        hist = np.bincount((lab.astype(np.intp) << 8 | pred).ravel(), minlength=512)
        hist_bg, hist_one = hist[:256], hist[256:512]
        hist_fg = hist_one
    else:
        fg = lab != 0
        hist_one = np.bincount(pred[lab == 1], minlength=256)
        hist_fg = np.bincount(pred[fg], minlength=256)
        hist_bg = np.bincount(pred[~fg], minlength=256)
    levels = np.arange(256, dtype=np.float64) / 255  # astype(float) / 255
    on = (levels[None, :] >= _thresholds()[:, None]).astype(np.int64)  # (101, 256): p >= t
    tp = on @ hist_one  # label != 0 and prediction == label: only label-1 pixels can match a 0/1 prediction
    fp = on @ hist_bg
    fn = (1 - on) @ hist_fg
    return auc_from_counts(tp, fp, fn)


def binary_approx_auc(prediction: np.ndarray, label: np.ndarray) -> dict[str, float]:
    """``binary_approx_auc`` of a float prediction in [0, 1] against a 0/1 target, exactly.

    Returns ``{"recall", "precision", "threshold", "auc"}`` (the corner point and the approximate AUC).
    """
    pred = np.asarray(prediction, dtype=np.float64)
    lab = np.asarray(label)
    if pred.shape != lab.shape:
        raise ValueError(f"operands could not be broadcast together with shapes {pred.shape} {lab.shape}")
    t = _thresholds()
    fg = lab != 0
    pos = np.sort(pred[lab == 1])
    neg = np.sort(pred[~fg])
    all_fg = np.sort(pred[fg])
    tp = pos.size - np.searchsorted(pos, t, side="left")  # count of p >= t (NaN sorts last and is never >= t)
    tp -= np.isnan(pos).sum()
    fp = neg.size - np.searchsorted(neg, t, side="left") - np.isnan(neg).sum()
    fn = np.searchsorted(all_fg, t, side="left")  # p < t, i.e. thresholded to 0
    fn += np.isnan(all_fg).sum()
    return auc_from_counts(tp, fp, fn)


# ---------------------------------------------------------------------------------------------------------------
# results


@dataclass(frozen=True)
class ImageSegmentation:
    """Per image: ``{class: {recall, precision, threshold, auc}}``."""

    key: str
    classes: Mapping[int, Mapping[str, float]]


@dataclass(frozen=True)
class SegmentationResult:
    """Segmentation metrics over a set of images; merge partial results with :meth:`merge`."""

    images: tuple[ImageSegmentation, ...] = ()
    params: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "images", tuple(self.images))
        object.__setattr__(self, "params", dict(self.params))

    def merge(self, other: SegmentationResult) -> SegmentationResult:
        """The result over the images of both."""
        return SegmentationResult(self.images + other.images, self.params)

    @property
    def mean_results(self) -> dict[int, dict[str, float]]:
        """The original's reduce step: per class and metric, the sum over images in order, divided by their count."""
        if not self.images:
            return {}
        out: dict[int, dict[str, float]] = {}
        for k in self.images[0].classes:
            out[k] = {}
            for metric in METRICS:
                mean = 0
                for im in self.images:
                    mean += im.classes[k][metric]
                out[k][metric] = mean / len(self.images)
        return out

    def format(self) -> str:
        """A readable table: one row per class."""
        kind = "multi-class" if self.params.get("multi_class") else "binary"
        lines = [f"LLAMAS segmentation ({kind}; {len(self.images)} images; per-image means)",
                 f"{'class':>12} {'AUC':>10} {'precision':>10} {'recall':>10} {'threshold':>10}"]
        for k, m in self.mean_results.items():
            name = f"{k} {CLASSES.get(k, '')}" if self.params.get("multi_class") else f"{k} markers"
            lines.append(f"{name:>12} {m['auc']:>10.4f} {m['precision']:>10.4f} {m['recall']:>10.4f} "
                         f"{m['threshold']:>10.2f}")
        return "\n".join(lines)

    def metrics(self) -> dict[str, Any]:
        """All metrics, JSON-serialisable (class keys as strings, as the fixtures store them)."""
        return {"benchmark": "llamas", "metric": "segmentation", "params": dict(self.params),
                "images": len(self.images),
                "mean_results": {str(k): dict(v) for k, v in self.mean_results.items()}}

    def official_text(self) -> str:
        """The original prints nothing but a progress bar; it returns the mean results per class, as here."""
        return repr({k: dict(v) for k, v in self.mean_results.items()})

    def summary_rows(self) -> list[dict[str, Any]]:
        """One row per class."""
        return [{"class": k, "name": CLASSES.get(k, ""), **v} for k, v in self.mean_results.items()]

    def to_frame(self):
        """A pandas DataFrame of :meth:`summary_rows`."""
        return summary_frame(self)

    def per_frame_rows(self) -> list[dict[str, Any]]:
        """Per image and class: the four numbers."""
        return [{"image_path": im.key, **{f"{k}_{m}": v for k, d in im.classes.items() for m, v in d.items()}}
                for im in self.images]


# ---------------------------------------------------------------------------------------------------------------
# evaluation


def _score(key: str, target: np.ndarray, classes: Sequence[int], read: Callable[[int], np.ndarray | None],
           path_of: Callable[[int], str]) -> ImageSegmentation:
    out = {}
    for k in classes:
        image = read(k)
        if image is None:
            raise OfficialToolError(path_of(k), None, "the prediction image is missing or unreadable (cv2.imread "
                                    "returns None)", original="AttributeError")
        lab = target[:, :, k] if target.ndim == 3 else target
        try:
            out[k] = (uint8_approx_auc(image, lab) if image.dtype == np.uint8
                      else binary_approx_auc(image, lab))
        except ValueError as exc:
            raise OfficialToolError(path_of(k), None, f"prediction of shape {image.shape} against a "
                                    f"{lab.shape} target: {exc}", original="ValueError") from None
    return ImageSegmentation(key, out)


def _classes(multi_class: bool) -> tuple[int, ...]:
    return tuple(range(5)) if multi_class else (1,)


def evaluate_segmentation(
    gt_frames: Iterable[Frame],
    predictions: Mapping[str, Mapping[int, np.ndarray]] | Callable[[str, int], np.ndarray | None],
    *,
    multi_class: bool = False,
) -> SegmentationResult:
    """The official segmentation metrics (pure).

    Parameters
    ----------
    gt_frames:
        Frames read from LLAMAS labels (their markers and projection matrix give the targets).
    predictions:
        ``{"<sequence>/<timestamp>": {class: image}}`` or a function ``(key, class) -> image``; an image is a
        ``uint8`` array (0..255, as read from the PNG) or a float array in [0, 1], shape ``(717, 1276)``.
    multi_class:
        Classes 0..4 (background, l1, l0, r0, r1) instead of class 1 (all markers).
    """
    if callable(predictions):
        read = predictions
    else:
        def read(key: str, k: int) -> np.ndarray | None:
            return predictions.get(key, {}).get(k)
    images = []
    for frame in gt_frames:
        key = frame_key(frame)
        label = label_markers(frame)
        target = (multi_class_target if multi_class else binary_target)(label, path=frame.image_path)
        images.append(_score(key, target, _classes(multi_class), lambda k, key=key: read(key, k),
                             lambda k, key=key: f"{key}.json_{k}.png"))
    return SegmentationResult(images, {"multi_class": multi_class})


def _file_chunk(labels: list[str], seg_dir: str, multi_class: bool) -> list[ImageSegmentation]:
    out = []
    for path in labels:
        record, text = load_label(path)
        label = parse_label(record, path=path, text=text, raw=False)
        target = (multi_class_target if multi_class else binary_target)(label, path=path)
        base = "/".join(path.replace("\\", "/").split("/")[-2:])  # helper_scripts.get_label_base

        def path_of(k: int, base: str = base) -> str:
            return os.path.join(seg_dir, base) + f"_{k}.png"

        out.append(_score(label_key(path), target, _classes(multi_class),
                          lambda k, path_of=path_of: cv2.imread(path_of(k), cv2.IMREAD_GRAYSCALE), path_of))
    return out


def evaluate_segmentation_files(label_dir: str | os.PathLike[str], seg_dir: str | os.PathLike[str], *,
                                multi_class: bool = False, workers: int = 1) -> SegmentationResult:
    """The official segmentation metrics of a folder of PNGs over every label below ``label_dir``.

    The original takes the labels of ``dataset_constants.LABELS/<split>`` (a placeholder path; split ``test``
    by default); give that folder.
    """
    if not Path(seg_dir).is_dir():
        raise FileNotFoundError(f"Could not find segmentation folder at {seg_dir}")
    labels = [str(p) for p in walk_labels(label_dir, sort=False)]
    images = run_chunked(_file_chunk, labels, max(workers, 1), str(seg_dir), multi_class)  # workers < 1: in-process
    return SegmentationResult(images, {"multi_class": multi_class})
