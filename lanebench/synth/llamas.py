"""Synthetic LLAMAS: colour images and marker label JSON files.

Layout under the output root (as the LLAMAS download unpacks)::

    color_images/<split>/<sequence>/<ts>_color_rect.png    1276 x 717 PNG
    labels/<split>/<sequence>/<ts>.json                     one JSON object, no trailing newline

with ``<split>`` one of ``train``, ``valid``, ``test`` and ``<ts>`` a ``<seconds>_<10 digits>`` time stamp.  The
real test labels are not public; the synthetic test split has them, so that it can be scored.

What real LLAMAS does and this copies: keys ``image_name`` (the time stamp, no folder, no suffix),
``projection_matrix`` (3x3 numbers, float32 values), ``lanes``: ``[{"lane_id", "markers": [{"lane_marker_id",
"world_start", "pixel_start", "world_end", "pixel_end"}]}]`` in that key order, lanes from left to right
(``l<k>`` is the k-th line left of the car, ``r<k>`` the k-th to the right), every coordinate stored as a
**string** (pixels as integers, world coordinates with 19 significant digits), ``lane_marker_id`` a 39-digit
number.  A marker is one painted dash (solid lines are cut into 2-3 m pieces), cut to the part inside the image;
``pixel_start`` is its end nearer to the car.  World coordinates are camera coordinates (x right, y down, z
forward, metres) of ground points, and ``projection_matrix @ world`` gives the pixel (to the rounding of pixels).
"""

from __future__ import annotations

import calendar
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from lanebench.converters import llamas as conv
from lanebench.converters import llamas_lanes
from lanebench.frame import Frame
from lanebench.outputs import write_bytes
from lanebench.synth.base import FrameSpec, Sample, encode_image, plan_rng
from lanebench.synth.scene import LaneLine, Profile, Scene, dash_intervals, lateral

__all__ = ["DATASET", "PROFILE", "SPLIT_WEIGHTS", "Writer", "label", "label_json", "lane_id", "markers", "plan"]

DATASET = "llamas"
#: Camera and road statistics (daytime highway footage).
PROFILE = Profile(
    width=1276, height=717, focal=(1370.0, 1395.0), aspect=(1.0, 1.015), cx_jitter=12.0, cy=(355.0, 380.0),
    cam_height=(1.1, 1.2), lane_width=(3.5, 3.8), top_gap=(8.0, 20.0),
    lines_left=(0.25, 0.45, 0.30), lines_right=(0.25, 0.45, 0.30), max_lines=6,
    gentle_curvature=0.0008, strong_curvature=(0.0015, 0.0035), yellow_left=0.1,
    category_weights={"normal": 0.6, "crowd": 0.2, "shadow": 0.1, "hlight": 0.05, "curve": 0.05},
)
IMAGE_SUFFIX = ".png"
SPLIT_WEIGHTS: Mapping[str, float] = {"train": 0.6, "valid": 0.2, "test": 0.2}
SPLIT_ALIASES: Mapping[str, str] = {"val": "valid"}
#: Synthetic split -> the ``read_dataset(split=...)`` name that reads it back (the round-trip test uses it).
CONVERT_SPLITS: Mapping[str, str] = {"train": "train", "valid": "valid", "test": "test"}
#: The synthetic split the CLI tests evaluate (the test split has no labels), and the ``lanebench evaluate`` /
#: ``lanebench show lanes`` inputs of that split under ``root`` with the predictions ``pred``.
EVAL_SPLIT = "valid"


def evaluation_inputs(root: str | os.PathLike[str], pred: str | os.PathLike[str]) -> list[str]:
    """``--gt ROOT --split valid --pred PRED``."""
    return ["--gt", os.fspath(root), "--split", EVAL_SPLIT, "--pred", os.fspath(pred)]
_ROUTES = ("280S_ramps", "280S_2nd_lane", "280S_4th_lane", "280N_3rd_lane", "101S_2nd_lane")
_SAMPLES = 33  # points along a marker used to cut it to the image


def plan(counts: Mapping[str, int], seed: int) -> list[FrameSpec]:
    """Frames of every split: sequence folder, time stamp and style."""
    specs: list[FrameSpec] = []
    cats, weights = list(PROFILE.category_weights), np.asarray(list(PROFILE.category_weights.values()))
    used: set[str] = set()
    for split, n in counts.items():
        rng = plan_rng(seed, DATASET, split)
        styles = [cats[i] for i in rng.choice(len(cats), size=n, p=weights / weights.sum())]
        index = 0
        while index < n:
            while True:
                day, hh, mm, ss = (int(rng.integers(15, 23)), int(rng.integers(8, 18)), int(rng.integers(0, 60)),
                                   int(rng.integers(0, 60)))
                seq = f"images-2014-12-{day:02d}-{hh:02d}-{mm:02d}-{ss:02d}_mapping_" \
                      f"{_ROUTES[int(rng.integers(len(_ROUTES)))]}"
                if seq not in used:
                    used.add(seq)
                    break
            # the sequence is named after its local (UTC-8) start time; frames follow within half an hour
            start = calendar.timegm((2014, 12, day, hh + 8, mm, ss, 0, 0, 0))
            t_ns = (start + int(rng.integers(0, 1800))) * 10**9 + int(rng.integers(0, 10**9))
            for _ in range(min(int(rng.integers(4, 16)), n - index)):
                t_ns += int(rng.integers(40, 60)) * 10**6 * 20  # frames ~1 s apart
                stamp = f"{t_ns // 10**9}_{t_ns % 10**9:010d}"
                image = f"color_images/{split}/{seq}/{stamp}_color_rect.png"
                specs.append(FrameSpec(split, index, styles[index], image,
                                       {"label": f"labels/{split}/{seq}/{stamp}.json", "name": stamp}))
                index += 1
    return specs


def lane_id(index: int) -> str:
    """LLAMAS name of the line with signed index ``index`` (-1 is ``l0``, +1 is ``r0``).

    >>> [lane_id(i) for i in (-2, -1, 1, 2)]
    ['l1', 'l0', 'r0', 'r1']
    """
    return f"l{-index - 1}" if index < 0 else f"r{index - 1}"


def _pieces(rng: np.random.Generator, line: LaneLine, z0: float, z1: float) -> np.ndarray:
    """Marker intervals of a line: its dashes, or a solid line cut into 2-3 m pieces."""
    if line.dashed:
        return dash_intervals(line, z0, z1)
    lengths = rng.uniform(2.0, 3.0, size=int(np.ceil((z1 - z0) / 2.0)) + 1)
    edges = np.concatenate([[z0], z0 + np.cumsum(lengths)])
    edges = edges[edges < z1]
    edges = np.append(edges, z1)
    return np.stack([edges[:-1], edges[1:]], axis=1)


def _marker_id(rng: np.random.Generator) -> str:
    value = int.from_bytes(rng.bytes(16), "big")
    return str(10**38 + value % (2**128 - 10**38))  # 39 digits, like the real ids


def _num(value: float) -> str:
    return format(float(value), ".19g")


def markers(scene: Scene, line: LaneLine, rng: np.random.Generator) -> list[dict[str, Any]]:
    """The markers of one line, cut to the image (pixels inside 0..W-1 x 0..H-1), near end first."""
    cam = scene.camera
    out = []
    z_lo = float(cam.row_to_z(cam.height - 1))
    t = np.linspace(0.0, 1.0, _SAMPLES)
    for a, b in _pieces(rng, line, z_lo, scene.z_far):
        z = a + (b - a) * t
        x = lateral(scene, line.offset, z)
        u, v = cam.project(x, z)
        inside = (u >= 0) & (u <= cam.width - 1) & (v <= cam.height - 1) & (v >= 0)
        idx = np.flatnonzero(inside)
        if len(idx) < 2 or idx[-1] - idx[0] + 1 != len(idx):  # not in view, or leaves and comes back: skip
            continue
        i, j = idx[0], idx[-1]
        marker_id = _marker_id(rng)
        out.append({
            "lane_marker_id": marker_id,
            "world_start": {"x": _num(x[i]), "y": _num(cam.cam_height), "z": _num(z[i])},
            "pixel_start": {"x": str(int(np.rint(u[i]))), "y": str(int(np.rint(v[i])))},
            "world_end": {"x": _num(x[j]), "y": _num(cam.cam_height), "z": _num(z[j])},
            "pixel_end": {"x": str(int(np.rint(u[j]))), "y": str(int(np.rint(v[j])))},
        })
    return out


def _usable(ms: list[dict[str, Any]]) -> bool:
    """Whether the official scripts can take the lane: it is dropped by ``read_json`` (too short), or it has a
    marker that is neither horizontal nor vertical in pixels for ``_extend_lane`` to extend."""
    ps_y = np.array([int(m["pixel_start"]["y"]) for m in ms])
    if llamas_lanes.drop_reason(ps_y) is not None:
        return True
    return any(m["pixel_start"]["x"] != m["pixel_end"]["x"] and m["pixel_start"]["y"] != m["pixel_end"]["y"]
               for m in ms)


def label_dict(scene: Scene, image_name: str, rng: np.random.Generator) -> dict[str, Any]:
    """The label of a scene as the LLAMAS JSON object.

    Lanes with no marker in view are left out (the official scripts fail on an empty marker list), and so is
    the rare lane the official ``_extend_lane`` could not extend (all its markers horizontal or vertical).
    """
    lanes = []
    for line in scene.lines:
        ms = markers(scene, line, rng)
        if ms and _usable(ms):
            lanes.append({"lane_id": lane_id(line.index), "markers": ms})
    return {"image_name": image_name, "projection_matrix": scene.camera.matrix, "lanes": lanes}


def label_json(label: Mapping[str, Any]) -> str:
    """The text of a label file: ``json.dumps`` with the default separators, no trailing newline."""
    return json.dumps(label)


def label(scene: Scene, spec: FrameSpec, rng: np.random.Generator) -> tuple[Frame, dict[str, Any]]:
    """The labels of a generated frame: the frame as the LLAMAS converter reads it back, and the label dict."""
    lab = label_dict(scene, spec.info["name"], rng)
    frame = conv.record_to_frame(lab, label_path=spec.info["label"], split=spec.split)
    return frame, {"label": lab, "text": label_json(lab), "label_path": spec.info["label"]}


class Writer:
    """Writes samples into the LLAMAS layout under ``root`` (each frame's files at once)."""

    def __init__(self, root: str | os.PathLike[str], *, jpeg_quality: int = 90, splits: tuple[str, ...] = ()) -> None:
        self.root = Path(root)
        self.files = 0
        for split in splits:  # every split has its folders, empty ones too
            for top in ("labels", "color_images"):
                (self.root / top / split).mkdir(parents=True, exist_ok=True)

    def add(self, sample: Sample) -> None:
        """Write one frame's PNG image and label JSON."""
        for rel, data in ((sample.spec.image_path, encode_image(sample.image, IMAGE_SUFFIX)),
                          (sample.native["label_path"], sample.native["text"].encode("utf-8"))):
            path = self.root / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            write_bytes(path, data)  # lanebench.outputs: atomic, never through a link
            self.files += 1

    def close(self) -> int:
        """Nothing is left to write; return the number of files written."""
        return self.files
