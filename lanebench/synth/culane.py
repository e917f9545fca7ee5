"""Synthetic CULane: the native folder layout, lists, ``.lines.txt`` labels and 16-px instance masks.

Layout under the output root (as the CULane download unpacks, and as LaneAF's ``datasets/culane.py`` reads it)::

    driver_23_30frame/05161008_0500.MP4/00020.jpg           1640 x 590 JPEG
    driver_23_30frame/05161008_0500.MP4/00020.lines.txt     "x y x y ... " per lane, y = 590, 580, ... (trailing space)
    laneseg_label_w16/driver_23_30frame/05161008_0500.MP4/00020.png   train/val only: uint8, 0 = background,
                                                            1..4 = slot (lane left-left, left, right, right-right),
                                                            16 px wide lines
    list/train.txt, list/val.txt, list/test.txt             "/driver_.../00020.jpg"
    list/train_gt.txt, list/val_gt.txt                      "/img /laneseg_label_w16/....png e1 e2 e3 e4"
    list/test_split/test0_normal.txt ... test8_night.txt    "driver_.../00020.jpg" (no leading slash)

What real CULane does and this copies: train frames come from drivers 23, 161 and 182, val from driver 23, test
from drivers 37, 100 and 193; frames are 30 apart in a video; a lane is labelled only in the 4 slots around the
ego lane (a 5th or 6th painted line is not), its points run from row 590 (one below the image) upward every 10
rows, x has 6 significant digits (C++ stream output) and may be a little below 0 or at/after 1640 where the lane
leaves the image; a lane line is "x y " pairs ending in a space; a ``test_split`` row of driver_37_30frame ends in
a space (every such row of the real lists does); crossroad frames (``cross``) have an empty ``.lines.txt`` and
exist flags 0 0 0 0; ``noline`` frames are labelled though their paint is worn (faint, partly missing).
"""

from __future__ import annotations

import os
from collections import defaultdict
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from lanebench.converters import culane as conv
from lanebench.frame import Frame
from lanebench.masks import label_image
from lanebench.synth.base import FrameSpec, Sample, allocate, contiguous_run, encode_image, plan_rng
from lanebench.synth.scene import Profile, Scene, lane_rows

__all__ = ["DATASET", "DRIVERS", "PROFILE", "SPLIT_WEIGHTS", "Writer", "label", "lines_text", "plan", "seg_mask"]

DATASET = "culane"
#: Camera and road statistics.  Category weights follow the CULane test-set sizes (normal 9621, crowd 8113,
#: hlight 486, shadow 930, noline 4067, arrow 890, curve 422, cross 3122, night 7029).
PROFILE = Profile(
    width=1640, height=590, focal=(1000.0, 1300.0), aspect=(0.99, 1.01), cx_jitter=30.0, cy=(255.0, 285.0),
    cam_height=(1.4, 1.6), lane_width=(3.3, 3.9), top_gap=(10.0, 35.0),
    lines_left=(0.35, 0.55, 0.10), lines_right=(0.35, 0.55, 0.10), max_lines=6,
    gentle_curvature=0.0012, strong_curvature=(0.003, 0.008), yellow_left=0.2,
    category_weights={"normal": 9621, "crowd": 8113, "hlight": 486, "shadow": 930, "noline": 4067,
                      "arrow": 890, "curve": 422, "cross": 3122, "night": 7029},
)
IMAGE_SUFFIX = ".jpg"
#: Default splits and their share of ``--frames``.
SPLIT_WEIGHTS: Mapping[str, float] = {"train": 0.6, "val": 0.2, "test": 0.2}
SPLIT_ALIASES: Mapping[str, str] = {"valid": "val"}
#: Synthetic split -> the ``read_dataset(split=...)`` name that reads it back (the round-trip test uses it).
CONVERT_SPLITS: Mapping[str, str] = {"train": "train", "val": "val", "test": "test"}
#: The synthetic split the CLI tests evaluate, and the ``lanebench evaluate`` / ``lanebench show lanes`` inputs of
#: that split under ``root`` with the predictions ``pred`` (what ``write_prediction_files`` returned).
EVAL_SPLIT = "test"


def evaluation_inputs(root: str | os.PathLike[str], pred: str | os.PathLike[str]) -> list[str]:
    """``--gt ROOT/ --pred PRED/ --list ROOT/list/test.txt`` (folders with their ``/``: the C++ joins strings)."""
    return ["--gt", f"{os.fspath(root)}/", "--pred", f"{os.fspath(pred)}/", "--list",
            os.path.join(os.fspath(root), "list", "test.txt")]
#: The split whose frames carry a test category (``list/test_split/``).
CATEGORY_SPLIT = "test"
#: Driver folders of each split in the real dataset.
DRIVERS: Mapping[str, tuple[str, ...]] = {
    "train": ("driver_23_30frame", "driver_161_90frame", "driver_182_30frame"),
    "val": ("driver_23_30frame",),
    "test": ("driver_37_30frame", "driver_100_30frame", "driver_193_90frame"),
}
#: Every row of this driver in the real ``list/test_split/*.txt`` ends in a space.
TRAILING_SPACE_DRIVER = "driver_37_30frame"
#: Label rows: 590 (one row below the image, as in the real labels) up to the lane's end, every 10 rows.
BOTTOM_ROW = 590
ROW_STEP = 10
#: How far outside the image a labelled point may lie (real labels reach x = -38 and x = 1664).
X_MARGIN = 45.0
#: A slot's line is labelled only with at least this many points in view.
MIN_POINTS = 6
_SLOT_OF_INDEX = {-2: 0, -1: 1, 1: 2, 2: 3}
_STEMS = {name: stem for stem, name in conv.CATEGORIES.items()}


def plan(counts: Mapping[str, int], seed: int) -> list[FrameSpec]:
    """Frames of every split: category, driver, video and frame number.

    The test split gets every one of the 9 categories once it has 9 frames or more, the rest in proportion to the
    real test set; train and val draw categories with the same weights.
    """
    specs: list[FrameSpec] = []
    used_videos: set[str] = set()
    for split, n in counts.items():
        rng = plan_rng(seed, DATASET, split)
        weights = PROFILE.category_weights
        if split == "test":
            alloc = allocate(n, weights, at_least_one=True)
            cats = [c for c, k in alloc.items() for _ in range(k)]
            cats = [cats[i] for i in rng.permutation(len(cats))]
        else:
            p = np.asarray(list(weights.values()), dtype=np.float64)
            cats = [list(weights)[i] for i in rng.choice(len(p), size=n, p=p / p.sum())]
        index = 0
        while index < n:
            driver = DRIVERS[split][int(rng.integers(len(DRIVERS[split])))]
            while True:
                video = (f"{int(rng.integers(5, 7)):02d}{int(rng.integers(10, 29)):02d}{int(rng.integers(0, 24)):02d}"
                         f"{int(rng.integers(0, 60)):02d}_{int(rng.integers(0, 10000)):04d}.MP4")
                if video not in used_videos:
                    used_videos.add(video)
                    break
            first = 30 * int(rng.integers(0, 100)) + int(rng.choice([0, 5, 10, 15, 20, 25]))
            for k in range(min(int(rng.integers(3, 13)), n - index)):
                image = f"{driver}/{video}/{first + 30 * k:05d}.jpg"
                specs.append(FrameSpec(split, index, cats[index], image, {"driver": driver}))
                index += 1
    return specs


def _number(x: float) -> str:
    return f"{x:g}"  # C++ ostream default: 6 significant digits, as in the real labels


def slot_lanes(scene: Scene) -> dict[int, np.ndarray]:
    """The labelled lanes of a scene by slot (0..3): ``(x, y)`` points at rows 590, 580, ... in view."""
    if not scene.label_lanes:
        return {}
    top = scene.top_row
    rows = np.arange(BOTTOM_ROW, top - 1e-9, -ROW_STEP, dtype=np.float64)
    rows = rows[rows > scene.camera.cy]
    out: dict[int, np.ndarray] = {}
    width = scene.camera.width
    for line in scene.lines:
        slot = _SLOT_OF_INDEX.get(line.index)
        if slot is None:
            continue
        x = lane_rows(scene, line, rows)
        keep = contiguous_run(np.isfinite(x) & (x > -X_MARGIN) & (x < width + X_MARGIN))
        if keep.sum() >= MIN_POINTS:
            out[slot] = np.column_stack([x[keep], rows[keep]])
    return dict(sorted(out.items()))


def lines_text(lanes: Mapping[int, np.ndarray]) -> str:
    """The ``.lines.txt`` text of lanes in slot order: ``"x y x y ... \\n"`` per lane, x to 6 significant digits.

    >>> lines_text({1: np.array([[-14.42601, 560.0], [15.14834, 550.0]])})
    '-14.426 560 15.1483 550 \\n'
    >>> lines_text({})
    ''
    """
    out = []
    for slot in sorted(lanes):
        out.append("".join(f"{_number(float(x))} {int(y)} " for x, y in lanes[slot]) + "\n")
    return "".join(out)


def seg_mask(frame: Frame) -> np.ndarray:
    """The ``laneseg_label_w16`` instance mask of a train/val frame: ``ndarray of shape (590, 1640)``, uint8,
    0 = background, slot + 1 on a 16-px polyline through the lane's points (:func:`lanebench.masks.label_image`
    with the CULane geometry, so a cache built from the frames and one built from these PNGs agree).

    >>> f = Frame("d/v.MP4/00000.jpg", (590, 1640), [[(100.0, 589.0), (110.0, 500.0)]], [{"slot": 2}])
    >>> m = seg_mask(f)
    >>> m.dtype, sorted(np.unique(m).tolist()), int(m[550, 105])
    (dtype('uint8'), [0, 3], 3)
    """
    return label_image(frame, "laneaf-culane")


def label(scene: Scene, spec: FrameSpec, rng: np.random.Generator) -> tuple[Frame, dict[str, Any]]:
    """The labels of a generated frame: the frame as the CULane converter reads it back, and the native record."""
    lanes = slot_lanes(scene)
    text = lines_text(lanes)
    parsed = {s: lane for s, lane in zip(lanes, conv.parse_lines_txt(text), strict=True)}
    exist = tuple(int(s in lanes) for s in range(4))
    if spec.split == "test":
        entry = conv.ListEntry(spec.image_path)
        category = spec.category
    else:
        seg = "laneseg_label_w16/" + spec.image_path[: -len(IMAGE_SUFFIX)] + ".png"
        entry = conv.ListEntry(spec.image_path, seg, exist)
        category = None
    frame = conv.record_to_frame(entry, text, split=spec.split, category=category)
    native = {"lines_text": text, "entry": entry, "lanes": parsed, "exist": exist, "category": category}
    return frame, native


def _write(path: Path, data: bytes | str) -> None:
    from lanebench.outputs import write_bytes  # atomic, never through a link, 'disk full' named

    path.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(data, str):
        data = data.encode("utf-8")
    write_bytes(path, data)


class Writer:
    """Writes samples into the CULane layout under ``root``; :meth:`close` writes the list files."""

    def __init__(self, root: str | os.PathLike[str], *, jpeg_quality: int = 90, splits: tuple[str, ...] = ()) -> None:
        self.root = Path(root)
        self.jpeg_quality = jpeg_quality
        self.lists: dict[str, list[str]] = defaultdict(list)
        for split in splits:  # the lists of every split are written, empty ones too
            self.lists[f"list/{split}.txt"] = []
            if split != "test":
                self.lists[f"list/{split}_gt.txt"] = []
        self.files = 0

    def add(self, sample: Sample) -> None:
        """Write one frame's image, ``.lines.txt`` and (train/val) instance mask; remember its list rows."""
        spec, native = sample.spec, sample.native
        entry: conv.ListEntry = native["entry"]
        _write(self.root / spec.image_path, encode_image(sample.image, IMAGE_SUFFIX, jpeg_quality=self.jpeg_quality))
        _write(self.root / conv.label_path_for(spec.image_path), native["lines_text"])
        self.files += 2
        self.lists[f"list/{spec.split}.txt"].append(conv.format_list_line(conv.ListEntry(entry.image_path)))
        if entry.seg_path is not None:
            mask = seg_mask(sample.frame)
            _write(self.root / entry.seg_path, encode_image(mask, ".png"))
            self.files += 1
            self.lists[f"list/{spec.split}_gt.txt"].append(conv.format_list_line(entry))
        if spec.split == "test":
            row = conv.format_list_line(entry, leading_slash=False)
            if spec.info.get("driver") == TRAILING_SPACE_DRIVER:
                row += " "
            self.lists[f"list/test_split/{_STEMS[spec.category]}.txt"].append(row)

    def close(self) -> int:
        """Write the list files (all 9 ``test_split`` lists when there is a test split); return files written."""
        if "list/test.txt" in self.lists:
            for stem in conv.CATEGORIES:
                self.lists.setdefault(f"list/test_split/{stem}.txt", [])
        for rel, rows in sorted(self.lists.items()):
            _write(self.root / rel, "".join(r + "\n" for r in rows))
            self.files += 1
        return self.files
