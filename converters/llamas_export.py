"""``lanebench export --to llamas``: frames from any source as LLAMAS label JSON files.

A LLAMAS label describes a lane by its **markers** (painted dashes) with pixel and world (camera, metres) end
points; the evaluators derive one x per image row from the pixel markers (:mod:`lanebench.converters.llamas_lanes`).
A frame that was read from LLAMAS carries its markers and is written back as it was read.  Any other frame gets
markers made from its lanes:

* each lane is sampled every ``row_step`` rows (default 10) inside its own y range and inside the image
  (:func:`lanebench.export.sample_rows`, never extrapolated), x rounded to a pixel (LLAMAS pixels are integers);
  rows where the lane is outside the image (x < 0 or x > 1275) are left out;
* consecutive samples become one marker each, near end (larger y) first, as LLAMAS lists them;
* world coordinates are **placeholders**: ``x = y = 0`` and ``z = 717 - pixel y`` (metres grow with distance, which
  is all the official ``_extend_lane`` reads: it extends the nearest marker to the bottom row), and the
  ``projection_matrix`` is the identity.  The lane F1 and the regression metric use pixels only; the segmentation
  metric draws the pixel markers too.  Do not use these files for 3-D work;
* lane ids by ego position (:func:`lanebench.export.ego_positions`): ``l0, l1, ...`` the first, second lane left
  of the image centre, ``r0, r1, ...`` right of it, as LLAMAS names them;
* the label lies at ``labels/<split>/<sequence>/<name>.json`` with ``split`` the frame's (``val`` written as
  LLAMAS's ``valid``; none: ``train``), ``sequence`` the image's folder with ``/`` replaced by ``_`` (``images``
  for an image in the root) and ``name`` its file stem, so the image LLAMAS looks for is
  ``color_images/<split>/<sequence>/<name>_color_rect.png`` (``lanebench export --images`` copies it there).

What LLAMAS's own reading then does, and the export cannot change: lanes under 20 px tall are dropped, each lane
is extended from its nearest marker to the bottom row (716), and a lane whose markers are all horizontal or
vertical cannot be extended (the official scripts crash: such a lane is left out and reported).  Only frames of
LLAMAS's size, 717 x 1276, can be exported (a ``ValueError`` names the first other one).
"""

from __future__ import annotations

import os
import posixpath
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from lanebench.converters import llamas as conv
from lanebench.converters.llamas_lanes import (
    IMAGE_HEIGHT,
    IMAGE_WIDTH,
    DerivationError,
    LaneMarkers,
    drop_reason,
    lanes_row_values,
)
from lanebench.frame import Frame

__all__ = ["EXPORT_OPTIONS", "export_dataset", "label_location", "lane_record"]

EXPORT_OPTIONS = conv.EXPORT_OPTIONS
REASON_EXTEND = "lane the official LLAMAS scripts cannot extend (all markers horizontal or vertical)"
REASON_LLAMAS_SHORT = "lane under 20 px tall (dropped by the official read_json)"
_SPLIT_NAMES = {"val": "valid"}
_IDENTITY = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]


def label_location(frame: Frame) -> tuple[str, str]:
    """``(label path, image path)`` of a frame in the LLAMAS layout (see the module docstring).

    >>> label_location(Frame.empty("cam0/a/0001.jpg", (717, 1276), split="val"))
    ('labels/valid/cam0_a/0001.json', 'color_images/valid/cam0_a/0001_color_rect.png')
    """
    if frame.image_path.startswith("color_images/") and len(frame.image_path.split("/")) == 4:
        return conv.label_path_for_image(frame.image_path), frame.image_path
    split = frame.attrs.get("split") or "train"
    split = _SPLIT_NAMES.get(split, split)
    folder, name = posixpath.split(frame.image_path)
    seq = folder.replace("/", "_") or "images"
    stem = posixpath.splitext(name)[0]
    label = f"labels/{split}/{seq}/{stem}.json"
    return label, conv.image_path_for_label(label)


def _num(v: float) -> str:
    return repr(float(v)) if not float(v).is_integer() else str(int(v))


def lane_record(points: np.ndarray, lane_id: str) -> dict[str, Any]:
    """A LLAMAS lane (``lane_id`` and markers) from integer points ordered near end first.

    >>> rec = lane_record(np.array([[100, 700], [110, 690]]), "l0")
    >>> rec["markers"][0]["pixel_start"], rec["markers"][0]["world_end"]
    ({'x': '100', 'y': '700'}, {'x': '0', 'y': '0', 'z': '27'})
    """
    markers = []
    for k in range(len(points) - 1):
        (x0, y0), (x1, y1) = points[k], points[k + 1]
        markers.append({
            "lane_marker_id": f"{lane_id}_{k}",
            "world_start": {"x": "0", "y": "0", "z": _num(IMAGE_HEIGHT - y0)},
            "pixel_start": {"x": str(int(x0)), "y": str(int(y0))},
            "world_end": {"x": "0", "y": "0", "z": _num(IMAGE_HEIGHT - y1)},
            "pixel_end": {"x": str(int(x1)), "y": str(int(y1))},
        })
    return {"lane_id": lane_id, "markers": markers}


def _markers(points: np.ndarray) -> LaneMarkers:
    ps, pe = points[:-1], points[1:]
    ws = np.column_stack((np.zeros(len(ps)), np.zeros(len(ps)), IMAGE_HEIGHT - ps[:, 1].astype(np.float64)))
    we = np.column_stack((np.zeros(len(pe)), np.zeros(len(pe)), IMAGE_HEIGHT - pe[:, 1].astype(np.float64)))
    return LaneMarkers(ps, pe, ws, we)


def export_frame(frame: Frame, *, row_step: int | None = 10, min_points: int = 2, report: Any = None
                 ) -> tuple[dict[str, Any], str, str]:
    """The label record of a frame, with its label and image paths (see the module docstring)."""
    from lanebench.export import REASON_SHORT, ego_positions, lane_on_rows, step_rows

    label_path, image_path = label_location(frame)
    if "projection_matrix" in frame.attrs and all("markers" in a for a in frame.lane_attrs):
        return conv.frame_to_record(frame), label_path, image_path  # read from LLAMAS: written back as read
    if tuple(frame.image_size) != (IMAGE_HEIGHT, IMAGE_WIDTH):
        raise ValueError(f"Frame {frame.image_path!r} is {frame.image_size[0]}x{frame.image_size[1]} (HxW): LLAMAS "
                         f"labels are for {IMAGE_HEIGHT}x{IMAGE_WIDTH} images")
    rows = step_rows(IMAGE_HEIGHT, int(row_step or 10))
    kept, pts_of = [], []
    for i, lane in enumerate(frame.lanes):
        pts = np.rint(lane_on_rows(lane, rows, bottom_up=True))
        pts = pts[(pts[:, 0] >= 0) & (pts[:, 0] <= IMAGE_WIDTH - 1)].astype(np.int64)
        if len(pts) < max(min_points, 2):
            if report is not None:
                report.drop(frame.image_path, i, REASON_SHORT)
            continue
        if drop_reason(pts[:-1, 1]) is not None:
            if report is not None:
                report.drop(frame.image_path, i, REASON_LLAMAS_SHORT)
            continue
        try:
            lanes_row_values([_markers(pts)])
        except DerivationError:
            if report is not None:
                report.drop(frame.image_path, i, REASON_EXTEND)
            continue
        kept.append(i)
        pts_of.append(pts)
    positions = ego_positions([p.astype(np.float64) for p in pts_of], frame.image_size)
    lanes = []
    for pts, pos in zip(pts_of, positions, strict=True):
        lane_id = f"l{-pos - 1}" if pos < 0 else f"r{pos - 1}"
        lanes.append(lane_record(pts, lane_id))
    rec = {"image_name": label_path[len("labels/"):-len(".json")], "projection_matrix": _IDENTITY, "lanes": lanes}
    return rec, label_path, image_path


def export_dataset(frames: Iterable[Frame], out_root: str | os.PathLike[str], *, row_step: int | None = 10,
                   min_points: int = 2) -> Any:
    """Write one LLAMAS label per frame under ``out_root/labels/``; returns an :class:`~lanebench.export.ExportReport`
    whose ``image_names`` maps each image path to the LLAMAS image path (for ``--images``)."""
    from lanebench.export import ExportReport

    out_root = Path(out_root)
    report = ExportReport(conv.DATASET, str(out_root))

    def prepared() -> Iterator[Frame]:
        for frame in frames:
            rec, label_path, image_path = export_frame(frame, row_step=row_step, min_points=min_points,
                                                       report=report)
            # the frame as the LLAMAS converter reads this record back; its writer writes it at label_path
            out = conv.record_to_frame(rec, label_path=label_path)
            report.frames += 1
            report.lanes += out.num_lanes
            report.image_names[frame.image_path] = image_path
            yield out

    conv.write_dataset(prepared(), out_root)
    report.files = ["labels/<split>/<sequence>/<name>.json"]
    return report
