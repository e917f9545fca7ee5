"""Synthetic TuSimple: clips, label JSON lines, the test-task template.

Layout under the output root (``train_set`` and ``test_set`` merged into one folder, as LaneAF, LaneATT and the
lanebench converter read it)::

    clips/0313-1/6040/20.jpg, clips/0531/<ns>/20.jpg, clips/0601/<ns>/20.jpg     1280 x 720 JPEG (train, val)
    clips/0530/<ns>_0/20.jpg, clips/0531/<ns>/20.jpg, clips/0601/<ns>/20.jpg     (test)
    label_data_0313.json, label_data_0601.json     train: one JSON object per line
    label_data_0531.json                           val (the split most papers use)
    test_label.json                                test ground truth
    test_tasks_0627.json                           test template: compact JSON, "\\/" escapes, run_time 1000

What real TuSimple does and this copies: a label line is ``{"lanes": [...], "h_samples": [...], "raw_file": ...}``
in that key order with ``json.dumps``' default separators; ``lanes[i][j]`` is the integer x of lane ``i`` at row
``h_samples[j]`` and -2 where the lane is not in view (no -2 inside a lane); ``h_samples`` is 160..710 every 10
rows, except in ``label_data_0313.json``, which has 240..710 and always exactly 4 lanes (lanes that are not in view
are all -2); other files have 2 to 5 lanes, the lines nearest to the car; test clips of 0530 end in ``_0``.
"""

from __future__ import annotations

import json
import os
from collections import defaultdict
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from lanebench.converters import tusimple as conv
from lanebench.frame import Frame
from lanebench.outputs import write_bytes, write_text
from lanebench.synth.base import FrameSpec, Sample, contiguous_run, encode_image, plan_rng
from lanebench.synth.scene import Profile, Scene, lane_rows

__all__ = ["DATASET", "PROFILE", "SPLIT_WEIGHTS", "Writer", "label", "label_line", "plan", "task_line"]

DATASET = "tusimple"
#: Camera and road statistics (daytime highway footage).
PROFILE = Profile(
    width=1280, height=720, focal=(900.0, 1150.0), aspect=(0.99, 1.01), cx_jitter=40.0, cy=(225.0, 265.0),
    cam_height=(1.5, 1.8), lane_width=(3.5, 3.9), top_gap=(8.0, 30.0),
    lines_left=(0.40, 0.50, 0.10), lines_right=(0.40, 0.50, 0.10), max_lines=5,
    gentle_curvature=0.0010, strong_curvature=(0.0015, 0.004), yellow_left=0.3,
    category_weights={"normal": 0.6, "crowd": 0.2, "shadow": 0.1, "hlight": 0.05, "curve": 0.05},
)
IMAGE_SUFFIX = ".jpg"
SPLIT_WEIGHTS: Mapping[str, float] = {"train": 0.6, "val": 0.2, "test": 0.2}
SPLIT_ALIASES: Mapping[str, str] = {"valid": "val"}
#: Synthetic split -> the ``read_dataset(split=...)`` name that reads it back (the round-trip test uses it).
CONVERT_SPLITS: Mapping[str, str] = {"train": "train_0313_0601", "val": "val_0531", "test": "test"}
#: The synthetic split the CLI tests evaluate, and the ``lanebench evaluate`` / ``lanebench show lanes`` inputs of
#: that split under ``root`` with the predictions ``pred`` (what ``write_prediction_files`` returned).
EVAL_SPLIT = "test"


def evaluation_inputs(root: str | os.PathLike[str], pred: str | os.PathLike[str]) -> list[str]:
    """``--gt ROOT/test_label.json --pred PRED`` (the images are relative to the label file's folder)."""
    return ["--gt", os.path.join(os.fspath(root), SPLIT_FILES["test"][0]), "--pred", os.fspath(pred)]
H_SAMPLES = list(range(160, 711, 10))
H_SAMPLES_0313 = list(range(240, 711, 10))
TASKS_FILE = "test_tasks_0627.json"
#: Label files of each split.
SPLIT_FILES: Mapping[str, tuple[str, ...]] = {
    "train": ("label_data_0313.json", "label_data_0601.json"),
    "val": ("label_data_0531.json",),
    "test": ("test_label.json", TASKS_FILE),
}
NO_POINT = -2
_TRAIN_FILES = SPLIT_FILES["train"]
# test clip folders and their sizes in the real test set
_TEST_DIRS = (("0530", 1248), ("0531", 715), ("0601", 819))
_NS_BASE = {"0531": 1492626047222176976, "0601": 1494452381594365247, "0530": 1492626760788443246}


def _clip_ids(rng: np.random.Generator, n: int, base: int, step: float) -> list[int]:
    steps = rng.integers(max(1, int(step * 0.5)), int(step * 1.5) + 1, size=n)
    return (base + np.cumsum(steps)).tolist()


def plan(counts: Mapping[str, int], seed: int) -> list[FrameSpec]:
    """Frames of every split: label file, raw_file and style.

    Train frames alternate between ``label_data_0313.json`` (two of three) and ``label_data_0601.json``, val
    frames go to ``label_data_0531.json``, test frames to ``test_label.json`` (clips 0530, 0531 and 0601 in the
    proportions of the real test set).
    """
    specs: list[FrameSpec] = []
    cats, weights = list(PROFILE.category_weights), np.asarray(list(PROFILE.category_weights.values()))
    for split, n in counts.items():
        rng = plan_rng(seed, DATASET, split)
        styles = [cats[i] for i in rng.choice(len(cats), size=n, p=weights / weights.sum())]
        if split == "train":
            files = [_TRAIN_FILES[1] if i % 3 == 1 else _TRAIN_FILES[0] for i in range(n)]
            dirs = ["0313" if f == _TRAIN_FILES[0] else "0601" for f in files]
        elif split == "val":
            files, dirs = ["label_data_0531.json"] * n, ["0531"] * n
        else:
            p = np.asarray([w for _, w in _TEST_DIRS], dtype=np.float64)
            dirs = [_TEST_DIRS[i][0] for i in rng.choice(len(p), size=n, p=p / p.sum())]
            files = ["test_label.json"] * n
        ids: dict[str, list[int]] = {}
        for d in sorted(set(dirs)):
            k = dirs.count(d)
            if d == "0313":
                ids[d] = [v * 20 for v in _clip_ids(rng, k, 0, 40)]
            else:
                # test clips start later, so they never repeat a train or val clip id
                base = _NS_BASE[d] + (500_000_000_000_000 if split == "test" else 0)
                ids[d] = _clip_ids(rng, k, base, 6e9)
        taken: dict[str, int] = defaultdict(int)
        for i in range(n):
            d = dirs[i]
            clip = ids[d][taken[d]]
            taken[d] += 1
            if d == "0313":
                folder = f"0313-{1 if taken[d] % 2 else 2}/{clip}"
            elif d == "0530":
                folder = f"0530/{clip}_0"
            else:
                folder = f"{d}/{clip}"
            info = {"label_file": files[i], "h_samples": H_SAMPLES_0313 if d == "0313" else H_SAMPLES,
                    "lanes_exactly": 4 if d == "0313" else None, "max_lines": 4 if d == "0313" else None}
            specs.append(FrameSpec(split, i, styles[i], f"clips/{folder}/20.jpg", info))
    return specs


def lanes_at_samples(scene: Scene, h_samples: list[int], *, max_lanes: int, exactly: int | None) -> list[list[int]]:
    """Integer x of the labelled lanes at ``h_samples`` (-2 where not in view), left to right.

    The ``max_lanes`` lines nearest to the car are labelled; lanes with no point in view are dropped, or, when
    ``exactly`` is given, kept all -2 and padded to that many lanes.
    """
    rows = np.asarray(h_samples, dtype=np.float64)
    width = scene.camera.width
    nearest = sorted(scene.lines, key=lambda ln: (abs(ln.index), ln.index))[:max_lanes]
    lanes = []
    for line in sorted(nearest, key=lambda ln: ln.index):
        x = lane_rows(scene, line, rows)
        xi = np.where(np.isfinite(x), np.rint(np.nan_to_num(x, nan=-1e9)), -1e9)  # rint: half to even
        keep = contiguous_run((xi >= 0) & (xi < width))
        if keep.any() or exactly is not None:
            lanes.append(np.where(keep, xi, NO_POINT).astype(np.int64).tolist())
    if exactly is not None:
        lanes = lanes[:exactly] + [[NO_POINT] * len(rows) for _ in range(exactly - len(lanes))]
    return lanes


def label_line(lanes: list[list[int]], h_samples: list[int], raw_file: str) -> str:
    """One label line as the TuSimple files write it (no newline).

    >>> label_line([[-2, 630]], [700, 710], "clips/0531/1/20.jpg")
    '{"lanes": [[-2, 630]], "h_samples": [700, 710], "raw_file": "clips/0531/1/20.jpg"}'
    """
    return json.dumps({"lanes": lanes, "h_samples": h_samples, "raw_file": raw_file})


def task_line(h_samples: list[int], raw_file: str) -> str:
    """One line of the test-task template, as ``test_tasks_0627.json`` writes it (compact, ``\\/`` escapes).

    >>> task_line([700, 710], "clips/0530/1_0/20.jpg")
    '{"h_samples":[700,710],"lanes":[],"run_time":1000,"raw_file":"clips\\\\/0530\\\\/1_0\\\\/20.jpg"}'
    """
    text = json.dumps({"h_samples": h_samples, "lanes": [], "run_time": 1000, "raw_file": raw_file},
                      separators=(",", ":"))
    return text.replace("/", "\\/")


def label(scene: Scene, spec: FrameSpec, rng: np.random.Generator) -> tuple[Frame, dict[str, Any]]:
    """The labels of a generated frame: the frame as the TuSimple converter reads it back, and the native record."""
    h = list(spec.info["h_samples"])
    exactly = spec.info.get("lanes_exactly")
    lanes = lanes_at_samples(scene, h, max_lanes=exactly or 5, exactly=exactly)
    record = {"lanes": lanes, "h_samples": h, "raw_file": spec.image_path}
    frame = conv.record_to_frame(record, attrs={"label_file": spec.info["label_file"], "split": spec.split})
    return frame, {"record": record, "line": label_line(lanes, h, spec.image_path),
                   "label_file": spec.info["label_file"]}


class Writer:
    """Writes samples into the TuSimple layout under ``root``; :meth:`close` writes the label files."""

    def __init__(self, root: str | os.PathLike[str], *, jpeg_quality: int = 90, splits: tuple[str, ...] = ()) -> None:
        self.root = Path(root)
        self.jpeg_quality = jpeg_quality
        self.lines: dict[str, list[str]] = defaultdict(list)
        for split in splits:  # every label file of a split is written, empty ones too, so the split can be read
            for name in SPLIT_FILES[split]:
                self.lines[name] = []
        self.files = 0

    def add(self, sample: Sample) -> None:
        """Write one frame's image; remember its label line (and its test-task line)."""
        path = self.root / sample.spec.image_path
        path.parent.mkdir(parents=True, exist_ok=True)
        # lanebench.outputs: atomic, never through a link
        write_bytes(path, encode_image(sample.image, IMAGE_SUFFIX, jpeg_quality=self.jpeg_quality))
        self.files += 1
        self.lines[sample.native["label_file"]].append(sample.native["line"])
        if sample.spec.split == "test":
            self.lines[TASKS_FILE].append(task_line(sample.native["record"]["h_samples"], sample.spec.image_path))

    def close(self) -> int:
        """Write the label files; return the number of files written."""
        for name, rows in sorted(self.lines.items()):
            write_text(self.root / name, "".join(r + "\n" for r in rows), newline=None)
            self.files += 1
        return self.files
