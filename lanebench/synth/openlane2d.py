"""Synthetic OpenLane (2D lanes): per-frame JSON labels with categories, segment folders and scenario lists.

Layout under the output root (the label folder ``lane3d_1000/`` of the real download, with each image beside its
label, so that the root is both the official tool's ``-a`` and ``-i``)::

    training/segment-<20 digits>_<a>_000_<b>_000_with_camera_labels/<18-digit timestamp>.jpg   1920 x 1280 JPEG
    training/segment-.../<timestamp>.json        {"file_path", "lane_lines": [{"uv", "category", "attribute",
                                                   "track_id", "visibility"}], "intrinsic", "extrinsic"}
    validation/segment-.../<timestamp>.{jpg,json}
    test/1000_<scenario>.txt                     the validation frames of each test scenario (one entry per line,
                                                 ``validation/segment-.../<timestamp>.jpg``)

What real OpenLane does and this copies: 1920 x 1280 Waymo front-camera frames grouped in segments of consecutive
timestamps (about 0.1 s apart); every visible lane line is labelled by ``uv`` points ordered from the top of the
road down (v increasing), with a category from the README's table (white / yellow, dashed / solid, and the road's
outermost solid lines as curbsides 20 / 21), the left-right attribute of the four lines around the car (1..4, else
0), a track id, a visibility per point and the camera matrices.  Scenarios are tags of validation frames: a curve,
night or crossroad style gives ``curve``, ``night`` or ``intersection``, glare ``extreme_weather``; the others are
spread over ``up_down`` and ``merge_split``.  The real test scenario lists are subsets of validation too.
"""

from __future__ import annotations

import os
from collections import defaultdict
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from lanebench.converters import openlane2d as conv
from lanebench.frame import Frame
from lanebench.synth.base import FrameSpec, Sample, contiguous_run, encode_image, plan_rng
from lanebench.synth.scene import Profile, Scene, lane_rows

__all__ = ["CONVERT_SPLITS", "DATASET", "EVAL_SPLIT", "PROFILE", "SPLIT_ALIASES", "SPLIT_WEIGHTS", "Writer",
           "category_of", "evaluation_inputs", "label", "plan"]

DATASET = "openlane2d"
#: The Waymo front camera (focal about 2060 px, principal point near the centre) on urban and highway roads.
PROFILE = Profile(
    width=1920, height=1280, focal=(1950.0, 2150.0), aspect=(0.99, 1.01), cx_jitter=50.0, cy=(610.0, 660.0),
    cam_height=(1.9, 2.2), lane_width=(3.3, 3.8), top_gap=(10.0, 40.0),
    lines_left=(0.3, 0.4, 0.3), lines_right=(0.3, 0.4, 0.3), max_lines=6,
    gentle_curvature=0.0015, strong_curvature=(0.003, 0.008), yellow_left=0.4,
    category_weights={"normal": 0.45, "curve": 0.15, "night": 0.12, "cross": 0.08, "hlight": 0.08, "shadow": 0.07,
                      "crowd": 0.05},
)
IMAGE_SUFFIX = ".jpg"
SPLIT_WEIGHTS: Mapping[str, float] = {"training": 0.7, "validation": 0.3}
SPLIT_ALIASES: Mapping[str, str] = {"train": "training", "val": "validation", "valid": "validation"}
#: Synthetic split -> the ``read_dataset(split=...)`` name that reads it back.
CONVERT_SPLITS: Mapping[str, str] = {"training": "training", "validation": "validation"}
#: The synthetic split the CLI tests evaluate, and the ``lanebench evaluate`` / ``lanebench show lanes`` inputs of
#: that split under ``root`` with the predictions ``pred`` (what ``write_prediction_files`` returned).
EVAL_SPLIT = "validation"


def evaluation_inputs(root: str | os.PathLike[str], pred: str | os.PathLike[str]) -> list[str]:
    """``--gt ROOT/validation/ --pred PRED/validation/`` (folders with their ``/``: the tool joins strings; with no
    ``--list`` every label under ``--gt`` is scored, so the whole validation split)."""
    return ["--gt", os.path.join(os.fspath(root), EVAL_SPLIT, ""),
            "--pred", os.path.join(os.fspath(pred), EVAL_SPLIT, "")]


#: Frames per segment.
SEGMENT_FRAMES = 20
_STYLE_SCENARIO = {"curve": "curve", "night": "night", "cross": "intersection", "hlight": "extreme_weather"}
#: A label point every 15 to 60 rows, as the real labels' irregular spacing.
ROW_STEP = (15.0, 60.0)
_INTRINSIC = [[2059.0471439559833, 0.0, 935.1248081874216], [0.0, 2059.0471439559833, 635.0524694505473],
              [0.0, 0.0, 1.0]]  # the official example's (a typical front camera)


def plan(counts: Mapping[str, int], seed: int) -> list[FrameSpec]:
    """Frames of every split: segment, timestamp, style and (validation) scenario."""
    specs: list[FrameSpec] = []
    weights = PROFILE.category_weights
    p = np.asarray(list(weights.values()), dtype=np.float64)
    for split, n in counts.items():
        rng = plan_rng(seed, DATASET, split)
        styles = rng.choice(len(p), size=n, p=p / p.sum())
        base = 10**19 + int(rng.integers(0, 8 * 10**18))
        t0 = 150_000_000_000_000_000 + int(rng.integers(0, 10**16))
        for i in range(n):
            k = i // SEGMENT_FRAMES
            start = 1000 + 20 * k
            seg = f"segment-{base + 7919 * k:020d}_{start}_000_{start + 20}_000_with_camera_labels"
            ts = t0 + k * 10**9 + (i % SEGMENT_FRAMES) * 99_993
            style = list(weights)[int(styles[i])]
            scenario = None
            if split == "validation":
                scenario = _STYLE_SCENARIO.get(style, ("up_down", "merge_split")[i % 2])
            specs.append(FrameSpec(split, i, style, f"{split}/{seg}/{ts:018d}{IMAGE_SUFFIX}", {"scenario": scenario}))
    return specs


def category_of(scene: Scene, index: int) -> int:
    """The OpenLane category of the line at ``index`` (:data:`lanebench.converters.openlane2d.CATEGORY_NAMES`):
    yellow or white, dashed or solid; the road's outermost solid white lines are its curbsides (20, 21)."""
    line = next(ln for ln in scene.lines if ln.index == index)
    yellow = line.colour[0] < 0.5  # BGR: little blue
    if yellow:
        return 7 if line.dashed else 8
    if not line.dashed:
        if index == min(ln.index for ln in scene.lines):
            return 20
        if index == max(ln.index for ln in scene.lines):
            return 21
    return 1 if line.dashed else 2


def _attribute(index: int) -> int:
    return {-2: 1, -1: 2, 1: 3, 2: 4}.get(index, 0)


def _rows(scene: Scene, rng: np.random.Generator) -> np.ndarray:
    top = max(scene.top_row, scene.camera.cy + 1.0)
    rows = [float(scene.camera.height - 1)]
    while True:
        nxt = rows[-1] - float(rng.uniform(*ROW_STEP))
        if nxt < top:
            break
        rows.append(nxt)
    return np.asarray(rows[::-1])  # v increasing, as OpenLane's labels


def label(scene: Scene, spec: FrameSpec, rng: np.random.Generator) -> tuple[Frame, dict[str, Any]]:
    """The labels of a generated frame: the frame as the OpenLane converter reads it back, and the label JSON."""
    lanes = []
    if scene.label_lanes:
        rows = _rows(scene, rng)
        for track, line in enumerate(scene.lines, start=1):
            x = lane_rows(scene, line, rows)
            keep = contiguous_run(np.isfinite(x) & (x >= 0) & (x <= PROFILE.width - 1))
            if keep.sum() < 2:
                continue
            u = [round(float(v), 4) for v in x[keep]]
            v = [round(float(r), 4) for r in rows[keep]]
            lanes.append({"uv": [u, v], "category": category_of(scene, line.index),
                          "attribute": _attribute(line.index), "track_id": track,
                          "visibility": [1.0] * len(u)})
    extrinsic = [[1.0, 0.0, 0.0, 1.5], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, round(scene.camera.cam_height, 4)],
                 [0.0, 0.0, 0.0, 1.0]]
    doc = {"intrinsic": _INTRINSIC, "extrinsic": extrinsic, "file_path": spec.image_path, "lane_lines": lanes}
    frame = conv.record_to_frame(doc, image_path=spec.image_path, split=spec.split)
    return frame, {"doc": doc, "scenario": spec.info.get("scenario")}


def _write(path: Path, data: bytes | str) -> None:
    from lanebench.outputs import write_bytes  # atomic, never through a link, 'disk full' named

    path.parent.mkdir(parents=True, exist_ok=True)
    write_bytes(path, data.encode("utf-8") if isinstance(data, str) else data)


class Writer:
    """Writes samples into the OpenLane layout under ``root``; :meth:`close` writes the scenario lists."""

    def __init__(self, root: str | os.PathLike[str], *, jpeg_quality: int = 90, splits: tuple[str, ...] = ()) -> None:
        import json

        self._dumps = lambda d: json.dumps(d, separators=(",", ":"))
        self.root = Path(root)
        self.jpeg_quality = jpeg_quality
        self.lists: dict[str, list[str]] = defaultdict(list)
        if "validation" in splits:  # every scenario list is written, empty ones too
            for s in conv.SCENARIOS:
                self.lists[s] = []
        self.files = 0

    def add(self, sample: Sample) -> None:
        """Write one frame's image and label; remember its scenario."""
        spec = sample.spec
        _write(self.root / spec.image_path, encode_image(sample.image, IMAGE_SUFFIX, jpeg_quality=self.jpeg_quality))
        _write(self.root / conv.label_path_for(spec.image_path), self._dumps(sample.native["doc"]))
        self.files += 2
        if sample.native.get("scenario"):
            self.lists[sample.native["scenario"]].append(spec.image_path)

    def close(self) -> int:
        """Write ``test/1000_<scenario>.txt``; return the number of files written."""
        for s, rows in sorted(self.lists.items()):
            _write(self.root / "test" / conv.scenario_list_names(s)[0], "".join(r + "\n" for r in rows))
            self.files += 1
        return self.files
