"""Pieces shared by the synthetic dataset formats: frame plans, samples, split sizes, image encoding."""

from __future__ import annotations

import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from lanebench.frame import Frame
from lanebench.synth.scene import Scene

__all__ = ["FrameSpec", "Sample", "allocate", "contiguous_run", "encode_image", "frame_rng", "plan_rng", "split_counts"]


@dataclass(frozen=True)
class FrameSpec:
    """What a frame will be before it is drawn: split, style, where its files go.

    ``index`` counts frames within the split; ``info`` holds format-specific placement (label file, driver, ...).
    """

    split: str
    index: int
    category: str
    image_path: str
    info: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class Sample:
    """One generated frame: its plan, scene, image (BGR uint8), labels as a :class:`Frame`, and native labels.

    ``frame`` is what the dataset's converter reads back from the native files; ``native`` is the format's own
    record (the ``.lines.txt`` text and list row, the TuSimple JSON record, the LLAMAS label dict).
    """

    spec: FrameSpec
    scene: Scene
    image: np.ndarray
    frame: Frame
    native: Mapping[str, Any]


def _key(*parts: str) -> int:
    return zlib.crc32("/".join(parts).encode("utf-8"))


def frame_rng(seed: int, dataset: str, split: str, index: int) -> np.random.Generator:
    """The random generator of one frame: a function of (seed, dataset, split, index) only, so a frame does not
    change when other splits grow or shrink.

    >>> a = frame_rng(0, "culane", "train", 3).random()
    >>> a == frame_rng(0, "culane", "train", 3).random() != frame_rng(0, "culane", "train", 4).random()
    True
    """
    return np.random.default_rng([int(seed), _key(dataset, split), int(index)])


def plan_rng(seed: int, dataset: str, split: str) -> np.random.Generator:
    """The random generator that names a split's files and assigns its styles."""
    return np.random.default_rng([int(seed), _key(dataset, split, "plan")])


def allocate(total: int, weights: Mapping[str, float], *, at_least_one: bool = False) -> dict[str, int]:
    """Split ``total`` into integer parts proportional to ``weights`` (largest remainder, ties in key order).

    With ``at_least_one`` every key gets at least one when ``total`` allows it.

    >>> allocate(10, {"a": 3, "b": 1, "c": 1})
    {'a': 6, 'b': 2, 'c': 2}
    >>> allocate(9, {"x": 100, "y": 1, "z": 1}, at_least_one=True)
    {'x': 7, 'y': 1, 'z': 1}
    >>> allocate(30, {"train": 0.6, "val": 0.2, "test": 0.2}, at_least_one=True)
    {'train': 18, 'val': 6, 'test': 6}
    >>> allocate(0, {"a": 1})
    {'a': 0}
    """
    keys = list(weights)
    w = np.asarray([float(weights[k]) for k in keys])
    if total < 0 or not len(keys) or (w < 0).any() or w.sum() <= 0:
        raise ValueError(f"cannot allocate {total} over weights {dict(weights)}")
    share = w / w.sum() * total
    counts = np.floor(share).astype(np.int64)
    order = sorted(range(len(keys)), key=lambda i: (-(share[i] - counts[i]), i))
    for i in order[: total - int(counts.sum())]:
        counts[i] += 1
    if at_least_one and total >= len(keys):
        for i in np.flatnonzero(counts == 0):  # take one from the largest part (first on ties)
            counts[int(np.argmax(counts))] -= 1
            counts[i] = 1
    return {k: int(n) for k, n in zip(keys, counts, strict=True)}


def split_counts(frames: int | None, splits: Sequence[str] | Mapping[str, int] | None,
                 default_weights: Mapping[str, float], aliases: Mapping[str, str] | None = None) -> dict[str, int]:
    """Frames per split from ``--frames`` and ``--splits``.

    ``splits`` is ``None`` (every split of the format, sized by ``default_weights``), a sequence of split names
    (``frames`` shared among them in the same proportions) or a mapping ``split -> count`` (then ``frames``, when
    given, must equal the sum).  ``aliases`` maps other spellings to the format's split names.

    >>> split_counts(10, None, {"train": 3, "val": 1, "test": 1})
    {'train': 6, 'val': 2, 'test': 2}
    >>> split_counts(4, ["test"], {"train": 3, "test": 1})
    {'test': 4}
    >>> split_counts(None, {"valid": 2}, {"train": 3, "valid": 1}, {"val": "valid"})
    {'valid': 2}
    >>> split_counts(5, ["dev"], {"train": 1})
    Traceback (most recent call last):
    ...
    ValueError: unknown split 'dev'; choose from: train
    """
    aliases = dict(aliases or {})

    def canon(name: str) -> str:
        name = aliases.get(name, name)
        if name not in default_weights:
            raise ValueError(f"unknown split {name!r}; choose from: {', '.join(default_weights)}")
        return name

    if isinstance(splits, Mapping):
        counts = {}
        for name, n in splits.items():
            if int(n) < 0:
                raise ValueError(f"split {name!r}: frame count must be >= 0, got {n}")
            counts[canon(name)] = counts.get(canon(name), 0) + int(n)
        if frames is not None and frames != sum(counts.values()):
            raise ValueError(f"--frames {frames} differs from the sum of the split sizes ({sum(counts.values())})")
        return counts
    if frames is None or frames < 0:
        raise ValueError(f"frames must be a non-negative integer, got {frames!r}")
    names = list(default_weights) if splits is None else list(dict.fromkeys(canon(s) for s in splits))
    if not names:
        raise ValueError("no split given")
    return allocate(frames, {n: default_weights[n] for n in names}, at_least_one=True)


def encode_image(image: np.ndarray, suffix: str, *, jpeg_quality: int = 90) -> bytes:
    """Encode a BGR (or single-channel) image as the dataset stores it: ``.jpg`` baseline JPEG, ``.png`` PNG."""
    if suffix == ".jpg":
        params = [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)]
    elif suffix == ".png":  # "up" filter + fastest deflate: ~2x faster than OpenCV's default, same size
        params = [cv2.IMWRITE_PNG_COMPRESSION, 1, cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_UP]
    else:
        raise ValueError(f"unsupported image suffix {suffix!r}")
    ok, buf = cv2.imencode(suffix, image, params)
    if not ok:  # pragma: no cover - OpenCV fails only on invalid input
        raise RuntimeError(f"OpenCV could not encode a {image.shape} image as {suffix}")
    return buf.tobytes()


def contiguous_run(valid: np.ndarray) -> np.ndarray:
    """Mask of the longest run of ``True`` in ``valid`` (the first one on ties); all ``False`` if there is none.

    Lane labels are one unbroken run of points: TuSimple has no -2 inside a lane, CULane no gaps.

    >>> contiguous_run(np.array([1, 1, 0, 1, 1, 1, 0], bool)).astype(int).tolist()
    [0, 0, 0, 1, 1, 1, 0]
    """
    valid = np.asarray(valid, dtype=bool)
    out = np.zeros_like(valid)
    if not valid.any():
        return out
    edges = np.diff(np.concatenate([[0], valid.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    k = int(np.argmax(ends - starts))
    out[starts[k]:ends[k]] = True
    return out
