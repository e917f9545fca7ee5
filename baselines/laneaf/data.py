"""PyTorch datasets for LaneAF training and validation, over a training cache or over raw frames.

Two sources, one sample format:

* :class:`CacheDataset` reads a cache built by ``lanebench cache build`` (:class:`lanebench.cache.CacheReader`):
  network-input images, instance masks, HAF and VAF, all memory-mapped;
* :class:`FrameDataset` reads an annotation index and the images under the dataset root, and makes the same arrays
  on the fly (:func:`lanebench.targets.laneaf_sample`).

A sample is a dict of tensors, the ``targets`` that :func:`lanebench.baselines.laneaf.losses.laneaf_loss` expects::

    image     float32 (3, H, W)  RGB, ImageNet-normalised (mean 0.485 0.456 0.406, std 0.229 0.224 0.225)
    mask      float32 (1, h, w)  1 = lane, 0 = background, 255 = ignore
    vaf       float32 (2, h, w)  vertical affinity field (dx, dy)
    haf       float32 (1, h, w)  horizontal affinity field
    instance  uint8   (h, w)     lane ids, 255 = ignore
    index     int64   ()         position of the frame in the dataset

**Augmentation** (the original's ``--random-transforms``, ``datasets/{culane,tusimple,llamas}.py`` with the
``GroupRandomScale`` / ``GroupRandomCropRatio`` / ``GroupRandomHorizontalFlip`` / ``GroupRandomRotation``
transforms, ``../shared/specs/laneaf.md`` section 0): the cropped, resized image is scaled by ``s ~ U(0.5, 0.6)``
(linear for the image, nearest for the labels), cropped at a random offset to the input size, flipped with
p = 0.5 (instance ids are not swapped, as in the original: affinity fields are per id) and rotated by
U(-1, 1) degrees about the centre with p = 0.5; the rotation border is the mean colour for the image (0 after
normalisation) and 255 = ignore for the labels.  The affinity fields are then **recomputed** from the augmented
instance mask (:func:`lanebench.affinity.affinity_fields`), as the original does.

Differences from the original, on purpose:

* The four steps are composed into one affine map and applied with a single ``cv2.warpAffine`` per array, so the
  image is interpolated once (the original interpolates twice when it rotates), and image and labels stay aligned
  on the output grid exactly (an output pixel ``j`` is input pixel ``stride * j``, the original's nearest
  ``x0.25``).  :class:`FrameDataset` warps straight from the original image and the full-resolution label image;
  :class:`CacheDataset` warps from the cached network input and output-resolution mask (so its labels, upscaled
  by ``s / 0.5`` in 1..1.2 with nearest, are coarser by up to one output pixel than the original's).
* Randomness comes from a generator seeded by ``(seed, epoch, index)`` (:meth:`LaneAFDataset.set_epoch`), not from
  the global ``random`` module, so a sample does not depend on the number of DataLoader workers or processes, and
  a resumed run draws exactly the augmentation an uninterrupted one draws.

Without augmentation (validation, test) the samples are the original's val/test path, unchanged.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from lanebench.affinity import affinity_fields
from lanebench.frame import Frame
from lanebench.geometry import Geometry, get_geometry
from lanebench.heap import keep_freed_memory
from lanebench.masks import IGNORE, label_image

__all__ = ["IMAGENET_MEAN", "IMAGENET_STD", "AugmentParams", "Augmentation", "CacheDataset", "FrameDataset",
           "LaneAFDataset", "augment_arrays", "foreground_ratio", "normalize_image", "sample_rng", "to_sample",
           "worker_init"]

#: ImageNet mean / std of every LaneAF dataset class (``GroupNormalize``), RGB, images in [0, 1].
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def worker_init(worker_id: int) -> None:
    """The ``worker_init_fn`` of the DataLoaders the trainer and the predictor make: the worker keeps the memory it
    frees for reuse (:func:`lanebench.heap.keep_freed_memory`).  A worker started by a Python script otherwise
    refaults its frames' pages under glibc's default thresholds: 865 against 257 page faults, 9.6-14.2 against
    8.1-8.6 ms of worker CPU per :class:`FrameDataset`-like CULane frame here.  The script's own process is left
    alone; under ``lanebench train`` / ``predict`` the workers have the setting already (then nothing changes)."""
    keep_freed_memory()


# ------------------------------------------------------------------------------------------------ augmentation
@dataclass(frozen=True)
class Augmentation:
    """The original train augmentation's settings (defaults: ``--random-transforms`` of the LaneAF scripts).

    ``scale_range`` is relative to the cropped, resized original image (``geometry.scaled_size``), like the
    original's ``GroupRandomScale((0.5, 0.6))``; its lower bound may not be below ``geometry.input_scale``, because
    the crop to the input size needs an image at least that large.
    """

    scale_range: tuple[float, float] = (0.5, 0.6)
    flip_p: float = 0.5
    rotation_deg: float = 1.0
    rotation_p: float = 0.5

    def __post_init__(self) -> None:
        lo, hi = self.scale_range
        if not 0 < lo <= hi:
            raise ValueError(f"scale_range must be 0 < low <= high, got {self.scale_range!r}")
        for name in ("flip_p", "rotation_p"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"{name} must be a probability in [0, 1], got {getattr(self, name)!r}")
        if not 0 <= self.rotation_deg <= 45:
            raise ValueError(f"rotation_deg must be in [0, 45], got {self.rotation_deg!r}")

    def check(self, geometry: Geometry) -> None:
        """Raise ``ValueError`` when the smallest scale would give an image smaller than the network input."""
        if self.scale_range[0] < geometry.input_scale - 1e-12:
            raise ValueError(f"scale_range {self.scale_range} starts below the input scale {geometry.input_scale} "
                             f"of geometry {geometry.name!r}: the random crop needs an image at least as large as "
                             "the network input")


@dataclass(frozen=True)
class AugmentParams:
    """One draw of the augmentation: the scaled size, the crop offset, the flip and the rotation angle."""

    scaled_hw: tuple[int, int]  # size after the random scale (cv2.resize rounding)
    crop_xy: tuple[int, int]  # top-left corner of the crop in the scaled image
    flip: bool
    angle: float  # degrees, counter-clockwise (cv2.getRotationMatrix2D); 0 = no rotation

    @classmethod
    def draw(cls, rng: np.random.Generator, geometry: Geometry, aug: Augmentation) -> AugmentParams:
        """Draw the parameters in the original's order: scale, crop, flip, rotation."""
        hs, ws = geometry.scaled_size
        h_in, w_in = geometry.input_size
        s = float(rng.uniform(*aug.scale_range))
        # GroupRandomScale: cv2.resize(fx=fy=s) -> dsize = round(size * s)
        sh, sw = max(int(np.rint(hs * s)), h_in), max(int(np.rint(ws * s)), w_in)
        # GroupRandomCropRatio: random.randint(0, max(0, h - th)) (both ends included)
        y0 = int(rng.integers(0, sh - h_in + 1))
        x0 = int(rng.integers(0, sw - w_in + 1))
        flip = bool(rng.random() < aug.flip_p)
        angle = float(rng.uniform(-aug.rotation_deg, aug.rotation_deg)) if rng.random() < aug.rotation_p else 0.0
        return cls((sh, sw), (x0, y0), flip, angle)

    @classmethod
    def identity(cls, geometry: Geometry) -> AugmentParams:
        """The parameters of no augmentation (the geometry's own scale, no crop, flip or rotation)."""
        return cls(tuple(geometry.input_size), (0, 0), False, 0.0)  # type: ignore[arg-type]

    def forward_matrix(self, geometry: Geometry) -> np.ndarray:
        """3x3 map from continuous scaled-image coordinates to continuous augmented-input coordinates.

        Continuous coordinates put pixel ``i`` on ``[i, i + 1)`` (so index ``i`` has its centre at ``i + 0.5``).
        """
        hs, ws = geometry.scaled_size
        h_in, w_in = geometry.input_size
        sh, sw = self.scaled_hw
        x0, y0 = self.crop_xy
        m = np.array([[sw / ws, 0.0, -x0], [0.0, sh / hs, -y0], [0.0, 0.0, 1.0]])
        if self.flip:
            m = np.array([[-1.0, 0.0, w_in], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]) @ m
        if self.angle:
            r = np.eye(3)
            r[:2] = cv2.getRotationMatrix2D((w_in / 2.0, h_in / 2.0), self.angle, 1.0)
            m = r @ m
        return m


def _source_from_scaled(geometry: Geometry, kind: str) -> np.ndarray:
    """3x3 map from continuous scaled-image coordinates to *indices* of a source array.

    ``kind``: ``"original"`` (the original image or its full-resolution label image), ``"input"`` (a network-input
    array), ``"output"`` (an output-grid array, whose pixel ``k`` stands for input pixels ``stride * k`` to
    ``stride * k + stride - 1``).
    """
    hs, ws = geometry.scaled_size
    if kind == "original":
        hc, wc = geometry.cropped_size
        return np.array([[wc / ws, 0.0, -0.5], [0.0, hc / hs, geometry.crop_top - 0.5], [0.0, 0.0, 1.0]])
    h_in, w_in = geometry.input_size
    to_input = np.array([[w_in / ws, 0.0, -0.5], [0.0, h_in / hs, -0.5], [0.0, 0.0, 1.0]])
    if kind == "input":
        return to_input
    if kind == "output":
        # output pixel k holds the label of input pixel stride * k (the nearest chain of lanebench.masks, and the
        # destination convention of _inverse_map), whose centre is the continuous input coordinate
        # stride * k + 0.5: index = (u - 0.5) / stride.  (Treating k as the block [stride * k, stride * (k + 1)),
        # centre stride * k + stride / 2, agrees at the identity but moves every zoomed or cropped label by
        # (stride / 2 - 0.5) / stride of an output pixel against its image: 0.375 px at stride 4, up and left.)
        st = float(geometry.output_stride)
        return np.array([[w_in / ws / st, 0.0, -0.5 / st], [0.0, h_in / hs / st, -0.5 / st], [0.0, 0.0, 1.0]])
    raise ValueError(f"unknown source kind {kind!r}")


def _inverse_map(params: AugmentParams, geometry: Geometry, source: str, target: str) -> np.ndarray:
    """2x3 ``cv2.warpAffine`` matrix (``WARP_INVERSE_MAP``): destination index -> source index."""
    if target == "input":
        dst = np.array([[1.0, 0.0, 0.5], [0.0, 1.0, 0.5], [0.0, 0.0, 1.0]])
    else:  # output grid: pixel j is the input pixel stride * j (nearest x1/stride of the original)
        st = float(geometry.output_stride)
        dst = np.array([[st, 0.0, 0.5], [0.0, st, 0.5], [0.0, 0.0, 1.0]])
    m = _source_from_scaled(geometry, source) @ np.linalg.inv(params.forward_matrix(geometry)) @ dst
    return m[:2]


def augment_arrays(image: np.ndarray, label: np.ndarray, params: AugmentParams, geometry: Geometry, *,
                   source: str) -> tuple[np.ndarray, np.ndarray]:
    """Apply one augmentation draw to an image and its instance labels.

    Parameters
    ----------
    image : ndarray of shape (Hs, Ws, 3), uint8 or float32
        RGB image: the original image (``source="original"``) or a network input (``source="cache"``).
    label : ndarray of shape (Hl, Wl), uint8
        Instance ids (255 = ignore): the full-resolution label image (``"original"``) or an output-grid mask
        (``"cache"``).
    params : AugmentParams
    geometry : Geometry
    source : {"original", "cache"}

    Returns
    -------
    image : ndarray of shape ``geometry.input_size + (3,)``, float32 in [0, 1]
        Border pixels (outside the source after the rotation) hold the ImageNet mean.
    label : ndarray of shape ``geometry.output_size``, uint8
        Border pixels hold 255 (ignore).
    """
    if source not in ("original", "cache"):
        raise ValueError(f"source must be 'original' or 'cache', got {source!r}")
    img_src, lbl_src = ("original", "original") if source == "original" else ("input", "output")
    img = image.astype(np.float32) * np.float32(1.0 / 255.0) if image.dtype == np.uint8 else image
    h_in, w_in = geometry.input_size
    h_out, w_out = geometry.output_size
    out_img = cv2.warpAffine(img, _inverse_map(params, geometry, img_src, "input"), (w_in, h_in),
                             flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_CONSTANT,
                             borderValue=IMAGENET_MEAN)
    out_lbl = cv2.warpAffine(np.ascontiguousarray(label, dtype=np.uint8),
                             _inverse_map(params, geometry, lbl_src, "output"), (w_out, h_out),
                             flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_CONSTANT,
                             borderValue=IGNORE)
    return out_img, out_lbl


# ------------------------------------------------------------------------------------------------ sample format
def normalize_image(image: np.ndarray) -> np.ndarray:
    """``(H, W, 3)`` RGB (uint8, or float in [0, 1]) -> ``(3, H, W)`` float32, ImageNet-normalised."""
    img = image.astype(np.float32) * np.float32(1.0 / 255.0) if image.dtype == np.uint8 else image.astype(np.float32)
    mean = np.asarray(IMAGENET_MEAN, dtype=np.float32)
    std = np.asarray(IMAGENET_STD, dtype=np.float32)
    return np.ascontiguousarray(((img - mean) / std).transpose(2, 0, 1))


def to_sample(image: np.ndarray, instance: np.ndarray, haf: np.ndarray | None, vaf: np.ndarray | None,
              index: int) -> dict[str, torch.Tensor]:
    """Arrays of one frame -> the tensors of a sample (see the module docstring).

    ``haf`` / ``vaf`` of ``None`` are computed from ``instance`` (255 = ignore is background for them).
    """
    inst = np.array(instance, dtype=np.uint8)  # a copy: cache arrays are read-only memory maps
    if haf is None or vaf is None:
        haf, vaf = affinity_fields(inst, ignore=IGNORE)
    mask = np.where(inst == IGNORE, np.float32(IGNORE), (inst > 0).astype(np.float32)).astype(np.float32)
    return {
        "image": torch.from_numpy(normalize_image(image)),
        "mask": torch.from_numpy(mask[None]),
        "vaf": torch.from_numpy(np.array(np.asarray(vaf, dtype=np.float32).transpose(2, 0, 1), order="C")),
        "haf": torch.from_numpy(np.array(haf, dtype=np.float32)[None]),
        "instance": torch.from_numpy(inst),
        "index": torch.tensor(index, dtype=torch.int64),
    }


def foreground_ratio(instances: Iterable[np.ndarray]) -> float:
    """Background pixels per lane pixel over instance maps (0 = background, 255 = ignored and not counted).

    The paper's ``wbce`` weight is this ratio for "most public datasets" (9.6, ``optim.pos_weight``); a geometry
    whose output draws lanes thinner relative to its size has a larger one.

    >>> foreground_ratio([np.array([[0, 0, 1], [0, 255, 2]], np.uint8)])
    1.5
    """
    fg = bg = 0
    for inst in instances:
        a = np.asarray(inst)
        lane = int(np.count_nonzero((a > 0) & (a != IGNORE)))
        fg += lane
        bg += int(np.count_nonzero(a == 0))
    if fg == 0:
        raise ValueError("no lane pixels in the instance maps")
    return bg / fg


def sample_rng(seed: int, epoch: int, index: int) -> np.random.Generator:
    """The generator of one sample's augmentation: a pure function of ``(seed, epoch, index)``."""
    return np.random.default_rng(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, int(epoch), int(index)]))


# ------------------------------------------------------------------------------------------------ datasets
class LaneAFDataset(Dataset):
    """Base of the two datasets: augmentation, epoch-seeded randomness and the sample format.

    Parameters
    ----------
    geometry : str or Geometry
        The label geometry (a preset name or a custom :class:`~lanebench.geometry.Geometry`).
    augment : Augmentation or None
        ``None`` (default) gives the original val/test samples.
    seed : int
        Seed of the augmentation draws (with the epoch and the frame index).
    """

    def __init__(self, geometry: str | Geometry, *, augment: Augmentation | None = None, seed: int = 0) -> None:
        self.geometry = get_geometry(geometry)
        if augment is not None:
            augment.check(self.geometry)
        self.augment = augment
        self.seed = int(seed)
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        """Select the augmentation draws of ``epoch`` (call before iterating a DataLoader for that epoch)."""
        self.epoch = int(epoch)

    def __len__(self) -> int:  # pragma: no cover - abstract
        raise NotImplementedError

    def image_path(self, i: int) -> str:  # pragma: no cover - abstract
        """``image_path`` of frame ``i``."""
        raise NotImplementedError

    def _check_index(self, i: int) -> int:
        n = len(self)
        if not isinstance(i, (int, np.integer)) or isinstance(i, bool):
            raise TypeError(f"dataset index must be an integer, not {type(i).__name__}")
        j = int(i) + n if i < 0 else int(i)
        if not 0 <= j < n:
            raise IndexError(f"frame {i} out of range for a dataset of {n} frames")
        return j

    def params(self, i: int) -> AugmentParams:
        """The augmentation draw of frame ``i`` in the current epoch (identity without augmentation)."""
        if self.augment is None:
            return AugmentParams.identity(self.geometry)
        return AugmentParams.draw(sample_rng(self.seed, self.epoch, self._check_index(i)), self.geometry,
                                  self.augment)


class CacheDataset(LaneAFDataset):
    """Samples from a LaneAF training cache (arrays ``image``, ``instance``, ``haf``, ``vaf``).

    Parameters
    ----------
    cache_dir : path-like
        A complete cache built with the geometry ``geometry`` (checked against its manifest when it records one).
    geometry, augment, seed
        See :class:`LaneAFDataset`.
    """

    def __init__(self, cache_dir: str | os.PathLike[str], geometry: str | Geometry, *,
                 augment: Augmentation | None = None, seed: int = 0) -> None:
        from lanebench.cache import CacheReader

        super().__init__(geometry, augment=augment, seed=seed)
        self.cache_dir = str(cache_dir)
        self.reader = CacheReader(cache_dir)
        self._check_cache()

    def _check_cache(self) -> None:
        arrays = self.reader.arrays
        missing = sorted({"image", "instance"} - set(arrays))
        if missing:
            raise ValueError(f"cache {self.cache_dir} has no array(s) {missing}; it holds {sorted(arrays)} "
                             "(build it with the LaneAF sample function)")
        g = self.geometry
        sample = self.reader.config.get("sample")
        recorded = sample.get("geometry") if isinstance(sample, Mapping) else None
        if isinstance(recorded, Mapping):
            mine = {k: v for k, v in g.to_dict().items() if k != "name"}
            theirs = {k: v for k, v in recorded.items() if k != "name"}
            if mine != theirs:
                diff = sorted(k for k in set(mine) | set(theirs) if mine.get(k) != theirs.get(k))
                raise ValueError(f"cache {self.cache_dir} was built with geometry {recorded.get('name')!r}, which "
                                 f"differs from {g.name!r} in {diff}")
        want = {"image": (*g.input_size, 3), "instance": g.output_size}
        for name, shape in want.items():
            got = tuple(arrays[name].shape)
            if got != tuple(shape):
                raise ValueError(f"cache {self.cache_dir}: array {name!r} has per-frame shape {got}, but geometry "
                                 f"{g.name!r} needs {tuple(shape)}")

    def __len__(self) -> int:
        return len(self.reader)

    def image_path(self, i: int) -> str:
        return self.reader.image_path(self._check_index(i))

    def image_size(self, i: int) -> tuple[int, int] | None:
        """``(H, W)`` of the image frame ``i`` was made from, as a cache of a per-frame geometry records it
        (:data:`lanebench.cache.laneaf.IMAGE_SIZE_KEY`); None for a cache that records none (a fixed size)."""
        from lanebench.cache.laneaf import IMAGE_SIZE_KEY

        if IMAGE_SIZE_KEY not in self.reader.arrays:
            return None
        h, w = (int(v) for v in self.reader[self._check_index(i)][IMAGE_SIZE_KEY])
        return (h, w)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        j = self._check_index(i)
        arr = self.reader[j]
        if self.augment is None:
            haf = arr.get("haf")
            vaf = arr.get("vaf")
            return to_sample(arr["image"], arr["instance"], haf, vaf, j)
        image, inst = augment_arrays(np.asarray(arr["image"]), np.asarray(arr["instance"]), self.params(j),
                                     self.geometry, source="cache")
        return to_sample(image, inst, None, None, j)

    def __repr__(self) -> str:
        return f"CacheDataset({self.cache_dir!r}, frames={len(self)}, augment={self.augment is not None})"


class FrameDataset(LaneAFDataset):
    """Samples made on the fly from frames and their images (no cache).

    Parameters
    ----------
    frames : sequence of Frame
        Frames whose ``image_size`` is the geometry's (e.g. from :func:`lanebench.index.read_index`), or of any
        size for a geometry with ``crop_fraction`` (each frame cropped and resized from its own size).
    root : path-like
        Dataset root; ``root / frame.image_path`` is read with ``cv2.imread``.
    geometry, augment, seed
        See :class:`LaneAFDataset`.
    """

    def __init__(self, frames: Sequence[Frame], root: str | os.PathLike[str], geometry: str | Geometry, *,
                 augment: Augmentation | None = None, seed: int = 0) -> None:
        super().__init__(geometry, augment=augment, seed=seed)
        self.frames = list(frames)
        self.root = str(root)
        for f in self.frames if not self.geometry.per_frame else ():  # a per-frame geometry takes every size
            if tuple(f.image_size) != self.geometry.image_size:
                raise ValueError(f"Frame {f.image_path!r} has image_size {f.image_size}, but geometry "
                                 f"{self.geometry.name!r} is for {self.geometry.image_size}")

    @classmethod
    def from_index(cls, index_path: str | os.PathLike[str], root: str | os.PathLike[str],
                   geometry: str | Geometry, **kwargs: Any) -> FrameDataset:
        """A dataset over every frame of an annotation index file."""
        from lanebench.index import iter_index

        return cls(list(iter_index(index_path)), root, geometry, **kwargs)

    def __len__(self) -> int:
        return len(self.frames)

    def image_path(self, i: int) -> str:
        return self.frames[self._check_index(i)].image_path

    def _load(self, frame: Frame) -> np.ndarray:
        from lanebench.cache import load_image

        return load_image(self.root, frame)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        j = self._check_index(i)
        frame = self.frames[j]
        bgr = self._load(frame)
        if self.augment is None:
            from lanebench.targets import laneaf_sample

            arr = laneaf_sample(frame, bgr, self.geometry)
            return to_sample(arr["image"], arr["instance"], arr.get("haf"), arr.get("vaf"), j)
        rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        # the frame's own crop and scales (a per-frame geometry); the draw depends only on the fixed sizes
        g = self.geometry.at_size(frame.image_size)
        image, inst = augment_arrays(rgb, label_image(frame, g), self.params(j), g, source="original")
        return to_sample(image, inst, None, None, j)

    def __repr__(self) -> str:
        return f"FrameDataset({self.root!r}, frames={len(self)}, augment={self.augment is not None})"
