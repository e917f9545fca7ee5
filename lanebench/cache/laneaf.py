"""The LaneAF training cache: :func:`lanebench.targets.laneaf_sample` over an index, one geometry preset.

Each cached frame holds ``image`` (uint8 RGB network input), ``instance`` (uint8 ids at output resolution,
255 = ignore), ``haf`` (float32, or float16 with ``float16=True``, H x W) and ``vaf`` (H x W x 2), exactly what
:func:`~lanebench.targets.laneaf_sample` returns for the frame and its ``cv2.imread`` image; with a geometry for
frames of any size, also ``image_size`` (each frame's ``(H, W)``, :class:`LaneAFSample`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from lanebench.cache.build import BuildReport, build_cache
from lanebench.errors import LaneFormatError
from lanebench.frame import Frame
from lanebench.geometry import Geometry, get_geometry
from lanebench.targets import SAMPLE_KEYS, laneaf_sample

__all__ = ["IMAGE_SIZE_KEY", "LaneAFSample", "build_laneaf_cache", "laneaf_sample_config"]

#: The per-frame array of a cache built with a geometry for frames of any size: the frame's ``(H, W)``.
IMAGE_SIZE_KEY = "image_size"


@dataclass(frozen=True)
class LaneAFSample:
    """Picklable sample function ``(frame, image) -> laneaf_sample(frame, image, geometry)``.

    A frame whose ``image_size`` is not the geometry's raises :class:`LaneFormatError` naming the image.  A
    geometry for frames of any size (``crop_fraction``) takes every size: each frame is cropped and resized from
    its own size (:meth:`~lanebench.geometry.Geometry.at_size`), and its ``(H, W)`` is stored as the array
    :data:`IMAGE_SIZE_KEY` (int32, 2), so the cache records the sizes that map its arrays back to the images.
    """

    geometry: Geometry

    def __call__(self, frame: Frame, image: np.ndarray) -> dict[str, np.ndarray]:
        g = self.geometry
        if g.per_frame:
            sample = laneaf_sample(frame, image, g.at_size(frame.image_size))
            sample[IMAGE_SIZE_KEY] = np.asarray(frame.image_size, dtype=np.int32)
            return sample
        if tuple(frame.image_size) != tuple(g.image_size):
            raise LaneFormatError(frame.image_path, None, f"frame is {frame.image_size[0]}x{frame.image_size[1]} "
                                  f"(HxW) but geometry {g.name!r} is for {g.image_size[0]}x{g.image_size[1]} images")
        return laneaf_sample(frame, image, g)


def laneaf_sample_config(geometry: str | Geometry) -> dict[str, Any]:
    """The ``sample`` part of a LaneAF cache's config: function, array names and the full geometry.

    >>> laneaf_sample_config("laneaf-tusimple")["geometry"]["crop_top"]
    16
    """
    g = get_geometry(geometry)
    keys = [*SAMPLE_KEYS, IMAGE_SIZE_KEY] if g.per_frame else list(SAMPLE_KEYS)
    return {"function": "lanebench.targets.laneaf_sample", "keys": keys, "geometry": g.to_dict()}


def build_laneaf_cache(index_path: str | os.PathLike[str], out_dir: str | os.PathLike[str], *,
                       geometry: str | Geometry = "laneaf-culane", **options: Any) -> BuildReport:
    """Build (or resume) a LaneAF cache; ``options`` are those of :func:`lanebench.cache.build_cache`.

    ``geometry`` is a preset name (``laneaf-culane``, ``laneaf-tusimple``, ``laneaf-llamas``) or a custom
    :class:`~lanebench.geometry.Geometry`; every frame of the index must have the geometry's image size, unless
    the geometry takes frames of any size (``crop_fraction``).
    """
    g = get_geometry(geometry)
    return build_cache(index_path, out_dir, LaneAFSample(g), sample_config=laneaf_sample_config(g), **options)
