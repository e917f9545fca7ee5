"""One LaneAF training sample from a frame and its image: the function the cache and the dataset call.

:func:`laneaf_sample` gives the network input image and the targets at output resolution, made as the original
test-time path does them (``datasets/*.py`` ``__getitem__`` with ``random_transforms=False``):

* ``image``: ``cv2.imread(...).astype(float32) / 255``, crop, ``cv2.resize`` (INTER_LINEAR) where the geometry
  resizes, BGR -> RGB, ``GroupRandomScale(0.5)`` (INTER_LINEAR); stored as uint8 (``rint(255 x)``, so the
  original's float input is recovered to within 0.5/255; the ImageNet normalisation is left to the dataset);
* ``instance``: :func:`lanebench.masks.instance_mask` (uint8, 255 = ignore, which only augmentation produces);
* ``haf``, ``vaf``: :func:`lanebench.affinity.affinity_fields` of the instance mask.

Pure numpy/cv2; no torch.
"""

from __future__ import annotations

import cv2
import numpy as np

from lanebench.affinity import affinity_fields
from lanebench.frame import Frame
from lanebench.geometry import Geometry, get_geometry
from lanebench.masks import instance_mask

__all__ = ["SAMPLE_KEYS", "laneaf_sample", "network_input"]

#: Names of the arrays :func:`laneaf_sample` returns.
SAMPLE_KEYS = ("image", "instance", "haf", "vaf")


def network_input(image: np.ndarray, geometry: str | Geometry, *, bgr: bool = True) -> np.ndarray:
    """The network input image (uint8 RGB, ``geometry.input_size``) of an original image.

    Parameters
    ----------
    image:
        ndarray of shape ``geometry.image_size + (3,)``, uint8, as ``cv2.imread`` returns it (BGR); any size for
        a geometry with ``crop_fraction`` (:meth:`~lanebench.geometry.Geometry.at_size`).
    geometry:
        A :class:`~lanebench.geometry.Geometry` or a registered name.
    bgr:
        ``True`` when ``image`` is BGR (converted to RGB like the original), ``False`` when it is RGB already.

    Returns
    -------
    ndarray of shape ``geometry.input_size + (3,)``, uint8, RGB

    Examples
    --------
    >>> img = np.zeros((720, 1280, 3), np.uint8); img[..., 0] = 200  # blue in BGR
    >>> out = network_input(img, "laneaf-tusimple")
    >>> out.shape, out[0, 0].tolist()
    ((352, 640, 3), [0, 0, 200])
    """
    g = get_geometry(geometry)
    if g.per_frame and isinstance(image, np.ndarray) and image.ndim == 3:
        g = g.at_size(image.shape[:2])  # a geometry for frames of any size: this image's own crop and scales
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8:
        raise ValueError(f"image: expected a uint8 numpy array, got {getattr(image, 'dtype', type(image).__name__)}")
    if image.shape != g.image_size + (3,):
        raise ValueError(f"image: expected shape {g.image_size + (3,)} (geometry {g.name!r}), got {image.shape}")
    # The original scales to [0, 1] before resizing; resizing first and scaling after is the same linear map
    # (differences ~1e-7, far below the uint8 step), and the BGR -> RGB swap commutes with per-channel resizing,
    # so both are done on the small image.
    crop = image[g.crop_top:]
    if not _rows_are_independent(g):
        return _rgb(_resized(crop, g), bgr)
    return _resized_strips(crop, g, bgr)


#: Rows of the crop resized at a time where the rows are independent (:func:`_rows_are_independent`).
_STRIP = 64


def _resized_strips(crop: np.ndarray, g: Geometry, bgr: bool) -> np.ndarray:
    """:func:`_resized` and :func:`_rgb` of ``crop``, :data:`_STRIP` rows at a time (a geometry whose rows are
    independent: the same bits as the whole crop at once), into the network input image.

    All float temporaries of all strips are views of one buffer (~2.6 MB for CULane), allocated once.  The whole
    crop's temporaries (11 MB each) came from fresh pages at every frame; so did strips with temporaries of their
    own, in a fresh process (a DataLoader worker, a cache worker): glibc's dynamic trim threshold (twice the
    largest block freed so far) gave their pages back between strips, 4,800 page faults and ~15 ms per CULane
    frame instead of 0 and ~2 ms.  One block is at least half of what a strip frees, so its pages stay.
    """
    height, width = crop.shape[:2]
    wide = width if g.resize_to is None else g.resize_to[1]
    # x0.5 is asked as fx / fy, not as a size (cv2 derives its scale from how it is asked); its output has cv2's
    # size, width * 0.5 rounded half to even (1003 -> 502), which the last buffer holds
    half_w = round(wide * 0.5)
    rows = min(_STRIP, height)
    n_float, n_wide = rows * width * 3, (0 if g.resize_to is None else rows * wide * 3)
    scratch = np.empty(n_float + n_wide + (rows // 2 + 1) * half_w * 3, np.float32)
    out = np.empty(g.input_size + (3,), np.uint8)
    for start in range(0, height, _STRIP):
        n = min(_STRIP, height - start)
        img = scratch[:n * width * 3].reshape(n, width, 3)
        np.copyto(img, crop[start:start + n])  # uint8 -> float32: exact
        if g.resize_to is not None:
            img = cv2.resize(img, (wide, n), dst=scratch[n_float:n_float + n * wide * 3].reshape(n, wide, 3),
                             interpolation=cv2.INTER_LINEAR)
        # (where the buffer is not cv2's size after all, cv2 allocates its own: the same result)
        half_h = round(n * 0.5)
        half = scratch[n_float + n_wide:n_float + n_wide + half_h * half_w * 3].reshape(half_h, half_w, 3)
        img = cv2.resize(img, None, dst=half, fx=0.5, fy=0.5, interpolation=cv2.INTER_LINEAR)
        # np.clip(np.rint(img), 0, 255).astype(np.uint8) in one OpenCV pass, as in _resized
        _rgb(cv2.convertScaleAbs(img), bgr, out[start // 2:(start + n) // 2])
    return out


def _rows_are_independent(g: Geometry) -> bool:
    """True where each pair of crop rows makes one input row on its own: the resize keeps the crop's height (its
    vertical weights are 1 and 0) and the x0.5 scale averages rows 2i and 2i+1 (``cv2.resize`` takes its
    INTER_AREA path for exactly 2x2 down), so resizing even-aligned strips gives the whole crop's result bit for
    bit (tested on the fixed presets and on a frame of a geometry for any size); the fixed presets (TuSimple,
    CULane, LLAMAS, OpenLane-2D) are such, and so is a frame of CurveLanes' any-size geometry whose crop keeps its
    height; other geometries take the crop at once."""
    height = g.cropped_size[0]
    return g.input_scale == 0.5 and height % 2 == 0 and (g.resize_to is None or g.resize_to[0] == height)


def _resized(crop: np.ndarray, g: Geometry) -> np.ndarray:
    """``crop`` (the whole crop) as float, resized to ``resize_to`` (where the geometry resizes), then
    x``input_scale``, rounded to uint8; channels as given."""
    img = crop.astype(np.float32)
    if g.resize_to is not None:
        img = cv2.resize(img, (g.resize_to[1], g.resize_to[0]), interpolation=cv2.INTER_LINEAR)
    s = g.input_scale
    img = cv2.resize(img, None, fx=s, fy=s, interpolation=cv2.INTER_LINEAR)
    # np.clip(np.rint(img), 0, 255).astype(np.uint8) in one OpenCV pass: saturate_cast rounds half to even as
    # np.rint does, and the abs is the identity on the bilinear resize of uint8 data (weights >= 0).
    return cv2.convertScaleAbs(img)


def _rgb(img: np.ndarray, bgr: bool, out: np.ndarray | None = None) -> np.ndarray:
    """RGB of a BGR ``img`` as cvtColor (equal to a copy of ``img[..., ::-1]``, 50x faster: 0.05 ms against
    2.6 ms per CULane frame); ``img`` itself where it is RGB already.  ``out``: a C-contiguous array of
    ``img``'s shape and type to write the result into (and return)."""
    if out is None:
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB) if bgr else img
    if not bgr:
        np.copyto(out, img)
    elif cv2.cvtColor(img, cv2.COLOR_BGR2RGB, dst=out) is not out:  # pragma: no cover - a cv2 that reallocates
        out[...] = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    return out


def laneaf_sample(frame: Frame, image: np.ndarray, geometry: str | Geometry) -> dict[str, np.ndarray]:
    """Network input and LaneAF targets of one frame.

    Parameters
    ----------
    frame:
        The frame's lanes in original pixels; ``frame.image_size`` must equal ``geometry.image_size`` (any size
        for a geometry with ``crop_fraction``: the frame's own geometry is used, :meth:`Geometry.at_size`).
    image:
        ndarray of shape ``frame.image_size + (3,)``, uint8 BGR (``cv2.imread``).
    geometry:
        A :class:`~lanebench.geometry.Geometry` or a registered name (``laneaf-culane``, ...).

    Returns
    -------
    dict
        ``image``: uint8 (Hi, Wi, 3) RGB network input; ``instance``: uint8 (Ho, Wo) ids, 0 = background,
        255 = ignore; ``haf``: float32 (Ho, Wo); ``vaf``: float32 (Ho, Wo, 2).

    Examples
    --------
    >>> f = Frame("a.jpg", (720, 1280), [[(400, 710), (500, 600), (600, 500), (640, 400)]])
    >>> s = laneaf_sample(f, np.zeros((720, 1280, 3), np.uint8), "laneaf-tusimple")
    >>> {k: (v.shape, v.dtype.name) for k, v in s.items()}["vaf"], int(s["instance"].max())
    (((88, 160, 2), 'float32'), 2)
    """
    g = get_geometry(geometry)
    g = g.at_size(frame.image_size) if g.per_frame else g  # resolved once: the frame's own crop and scales
    inst = instance_mask(frame, g)
    inp = network_input(image, g)
    haf, vaf = affinity_fields(inst)
    return {"image": inp, "instance": inst, "haf": haf, "vaf": vaf}
