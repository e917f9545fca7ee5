"""Synthetic CurveLanes: the native layout, the dataset's three image sizes and many curved lanes.

Layout under the output root (as the CurveLanes download unpacks)::

    train/train.txt, valid/valid.txt, test/test.txt        images/<name>.jpg  (one per line)
    <split>/images/<name>.jpg                               2560x1440 (most), 1570x660 or 1280x720 JPEG
    <split>/labels/<name>.lines.json                        {"Lines":[[{"x":"2079.4121","y":"1439.0"}, ...], ...]}

What real CurveLanes does and this copies: names are 32 hex digits; about 80 % of the images are 2560 x 1440, the
rest 1570 x 660 or 1280 x 720; most roads bend; every visible lane line is labelled (not only the four around the
ego lane), from the bottom of the image upward, by key points at irregular rows; values are strings; points are
kept only inside the image.  Unlike the real test split, the synthetic test split has labels too.

Every frame is drawn by the shared scene renderer at 2560 x 1440; a 1280 x 720 frame is that image halved and a
1570 x 660 one its bottom 1076 rows scaled by 1570 / 2560 (:func:`crop_box`), with the labels mapped the same way
(pixel centres kept: ``x' = (x + 0.5) s - 0.5``).
"""

from __future__ import annotations

import hashlib
import os
from collections import defaultdict
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from lanebench.converters import curvelanes as conv
from lanebench.frame import Frame
from lanebench.synth.base import FrameSpec, Sample, contiguous_run, encode_image, plan_rng
from lanebench.synth.scene import Profile, Scene, lane_rows

__all__ = ["CONVERT_SPLITS", "DATASET", "EVAL_SPLIT", "PROFILE", "SIZES", "SPLIT_ALIASES", "SPLIT_WEIGHTS", "Writer",
           "crop_box", "evaluation_inputs", "label", "plan"]

DATASET = "curvelanes"
#: The render size (2560 x 1440) and camera/road statistics: strongly curved roads most of the time, up to six
#: lane lines.
PROFILE = Profile(
    width=2560, height=1440, focal=(1800.0, 2300.0), aspect=(0.99, 1.01), cx_jitter=80.0, cy=(450.0, 530.0),
    cam_height=(1.5, 1.8), lane_width=(3.3, 3.8), top_gap=(16.0, 60.0),
    lines_left=(0.2, 0.4, 0.4), lines_right=(0.2, 0.4, 0.4), max_lines=6,
    gentle_curvature=0.002, strong_curvature=(0.003, 0.009), yellow_left=0.3,
    category_weights={"curve": 0.55, "normal": 0.15, "crowd": 0.1, "night": 0.1, "shadow": 0.05, "hlight": 0.05},
)
#: Image sizes ``(W, H)`` and their shares.
SIZES: Mapping[tuple[int, int], float] = {(2560, 1440): 0.8, (1570, 660): 0.1, (1280, 720): 0.1}
SPLIT_WEIGHTS: Mapping[str, float] = {"train": 0.6, "valid": 0.2, "test": 0.2}
SPLIT_ALIASES: Mapping[str, str] = {"val": "valid"}
#: Synthetic split -> the ``read_dataset(split=...)`` name that reads it back.
CONVERT_SPLITS: Mapping[str, str] = {"train": "train", "valid": "valid", "test": "test"}
#: The synthetic split the CLI tests evaluate, and the ``lanebench evaluate`` / ``lanebench show lanes`` inputs of
#: that split under ``root`` with the predictions ``pred`` (what ``write_prediction_files`` returned).
EVAL_SPLIT = "valid"


def evaluation_inputs(root: str | os.PathLike[str], pred: str | os.PathLike[str]) -> list[str]:
    """``--gt ROOT --pred PRED --split valid`` (the list is ``ROOT/valid/valid.txt``)."""
    return ["--gt", os.fspath(root), "--pred", os.fspath(pred), "--split", EVAL_SPLIT]


#: Key points: a row every 25 to 90 px of the 2560 x 1440 render, from the bottom row up to the lane's end.
ROW_STEP = (25.0, 90.0)


def crop_box(width: int, height: int) -> tuple[int, int]:
    """Rows ``(y0, rows)`` of the 2560 x 1440 render that become a ``width`` x ``height`` image (bottom-aligned,
    the full width, the target's aspect ratio).

    >>> crop_box(2560, 1440), crop_box(1280, 720), crop_box(1570, 660)
    ((0, 1440), (0, 1440), (364, 1076))
    """
    rows = int(round(PROFILE.width * height / width))
    return PROFILE.height - rows, rows


def plan(counts: Mapping[str, int], seed: int) -> list[FrameSpec]:
    """Frames of every split: name, image size and scene style."""
    specs: list[FrameSpec] = []
    sizes = list(SIZES)
    p_size = np.asarray(list(SIZES.values()))
    weights = PROFILE.category_weights
    p_cat = np.asarray(list(weights.values()), dtype=np.float64)
    for split, n in counts.items():
        rng = plan_rng(seed, DATASET, split)
        size_idx = rng.choice(len(sizes), size=n, p=p_size / p_size.sum())
        cats = rng.choice(len(p_cat), size=n, p=p_cat / p_cat.sum())
        for index in range(n):
            name = hashlib.md5(f"{seed}-{split}-{index}".encode()).hexdigest()
            w, h = sizes[int(size_idx[index])]
            specs.append(FrameSpec(split, index, list(weights)[int(cats[index])], f"{split}/images/{name}.jpg",
                                   {"size": (w, h)}))
    return specs


def _key_rows(scene: Scene, rng: np.random.Generator) -> np.ndarray:
    """Irregularly spaced label rows (render pixels) from the bottom row up to the lines' end."""
    top = max(scene.top_row, scene.camera.cy + 1.0)
    rows = [float(scene.camera.height - 1)]
    while True:
        nxt = rows[-1] - float(rng.uniform(*ROW_STEP))
        if nxt < top:
            break
        rows.append(nxt)
    if rows[-1] - top > 5.0:
        rows.append(top)
    return np.asarray(rows)


def label(scene: Scene, spec: FrameSpec, rng: np.random.Generator) -> tuple[Frame, dict[str, Any]]:
    """The labels of a generated frame: the frame as the CurveLanes converter reads it back, and the label JSON."""
    w, h = spec.info["size"]
    y0, rows_kept = crop_box(w, h)
    sx, sy = w / PROFILE.width, h / rows_kept
    lines = []
    if scene.label_lanes:
        rows = _key_rows(scene, rng)
        for line in scene.lines:
            x = lane_rows(scene, line, rows)
            xs = (x + 0.5) * sx - 0.5
            ys = (rows - y0 + 0.5) * sy - 0.5
            keep = contiguous_run(np.isfinite(xs) & (xs >= 0) & (xs < w) & (ys >= 0) & (ys < h))
            if keep.sum() >= 2:
                lines.append([{"x": repr(round(float(a), 4)), "y": repr(round(float(b), 4))}
                              for a, b in zip(xs[keep], ys[keep], strict=True)])
    doc = {"Lines": lines}
    frame = conv.record_to_frame(doc, image_path=spec.image_path, image_size=(h, w), split=spec.split)
    return frame, {"doc": doc, "size": (w, h)}


def _write(path: Path, data: bytes | str) -> None:
    from lanebench.outputs import write_bytes  # atomic, never through a link, 'disk full' named

    path.parent.mkdir(parents=True, exist_ok=True)
    write_bytes(path, data.encode("utf-8") if isinstance(data, str) else data)


class Writer:
    """Writes samples into the CurveLanes layout under ``root``; :meth:`close` writes the list files."""

    def __init__(self, root: str | os.PathLike[str], *, jpeg_quality: int = 90, splits: tuple[str, ...] = ()) -> None:
        self.root = Path(root)
        self.jpeg_quality = jpeg_quality
        self.lists: dict[str, list[str]] = defaultdict(list)
        for split in splits:  # every split's list is written, an empty one too
            self.lists[split] = []
        self.files = 0

    def add(self, sample: Sample) -> None:
        """Write one frame's image (cropped and resized to its size) and label; remember its list row."""
        spec = sample.spec
        w, h = sample.native["size"]
        y0, rows = crop_box(w, h)
        image = sample.image[y0 : y0 + rows]
        if (w, h) != (PROFILE.width, PROFILE.height):
            image = cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA)
        _write(self.root / spec.image_path, encode_image(image, ".jpg", jpeg_quality=self.jpeg_quality))
        _write(self.root / conv.label_path_for(spec.image_path), conv.format_lines_json(sample.native["doc"]))
        self.files += 2
        self.lists[spec.split].append(spec.image_path.split("/", 1)[1])

    def close(self) -> int:
        """Write ``<split>/<split>.txt`` for every split; return the number of files written."""
        for split, rows in sorted(self.lists.items()):
            _write(self.root / split / f"{split}.txt", "".join(r + "\n" for r in rows))
            self.files += 1
        return self.files
