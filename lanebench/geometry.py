"""LaneAF label geometry: how an original image becomes the network input and the 1/8 output grid.

The original LaneAF pipeline (sel118/LaneAF ``datasets/{culane,tusimple,llamas}.py``) does, for every dataset:

1. crop ``crop_top`` rows at the top of the original image;
2. optionally resize the cropped image to ``resize_to`` (CULane 1640 -> 1664 wide, LLAMAS 1276 -> 1280);
3. scale by ``input_scale`` = 0.5: this is the **network input**;
4. the network has output stride 4, so its outputs (and the training targets) are at 1/8 of step 2.

Labels take the same path with ``INTER_NEAREST`` and are then resized by 1/4 (``INTER_NEAREST``) to the output
grid.  Nearest-neighbour resizing only *selects* pixels, so the whole label path is an index selection: output
pixel ``(i, j)`` holds original pixel ``(rows[i], cols[j])`` (:meth:`Geometry.label_index`).

**Frames of several sizes** (CurveLanes: 2560x1440, 1570x660 and 1280x720, three aspect ratios): a geometry
with ``crop_fraction`` set takes any image size.  Its network input is fixed (``resize_to`` scaled by
``input_scale``); each frame is cropped by ``round(crop_fraction * H)`` rows of *its own* height and the rest is
resized to ``resize_to`` from *its own* size, so x and y get their own scales per frame.
:meth:`Geometry.at_size` gives the concrete, fixed-size geometry of one frame size (name ``<name>@HxW``; its
crop, scales and coordinate maps are those of that frame, so predictions map back to the frame's own pixels);
callers resolve it once where a frame meets the geometry (:mod:`lanebench.masks`, :mod:`lanebench.targets`, the
cache, the datasets, the predictor).  A fixed-size geometry (``crop_fraction=None``, every LaneAF original)
returns itself, and its own checks still refuse frames of another size.

The CurveLanes preset ``laneaf-curvelanes`` (no LaneAF original) takes CondLaneNet's CurveLanes setting, the
whole image resized to 800 x 320, in LaneAF's chain: ``crop_fraction = 0``, ``resize_to = (640, 1600)``, x0.5 ->
800 x 320 input, 200 x 80 output.  No sky crop, because one fraction need not fit the three aspect ratios: in
the synthetic set (:mod:`lanebench.synth.curvelanes`, whose 1570 x 660 frames are bottom crops) the horizon lies
at 8-15 % of the height of a 1570 x 660 frame and at 31-37 % of a 2560 x 1440 one, so a LaneAF-style crop of the
top quarter would cut the wide frames' lanes; the papers' numbers come from CondLaneNet's uncropped input.  The
crop is one option away (``derive_geometry("laneaf-curvelanes", {"crop_fraction": 0.25})``).

>>> c = get_geometry("laneaf-curvelanes").at_size((660, 1570))
>>> c.crop_top, c.input_size, c.map_points([[100.0, 40.0]], "output", "original").round(2).tolist()
(0, (320, 800), [[785.0, 330.0]])

Coordinate convention of the maps below: the one of the original code and of ``cv2.INTER_NEAREST`` (an output
pixel index times the scale factor gives the original pixel it came from; no half-pixel shift).  Spaces:
``"original"`` (image pixels, the :class:`~lanebench.frame.Frame` convention), ``"input"`` (network input pixels)
and ``"output"`` (network output / target pixels).

>>> g = get_geometry("laneaf-culane")
>>> g.input_size, g.output_size, g.samp_factor
((288, 832), (72, 208), 8.0)
>>> g.map_points([[820.0, 302.0]], "original", "output").round(4).tolist()
[[104.0, 36.0]]
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Literal

import cv2
import numpy as np

__all__ = ["GEOMETRIES", "ORDER", "Geometry", "LabelStyle", "Space", "derive_geometry", "get_geometry", "label_styles"]

Space = Literal["original", "input", "output"]
#: ``"order"`` (lanes in frame order get ids 1, 2, ...) or the name of a registered benchmark whose converter says
#: how its lanes become instances (:mod:`lanebench.masks`).
LabelStyle = str
ORDER = "order"
_SPACES = ("original", "input", "output")
_X_TRUNCATION = ("before_scale", "after_scale")


def label_styles() -> tuple[str, ...]:
    """The label styles a geometry may name: ``"order"`` and the registered benchmarks whose geometry preset is
    drawn in their own style (:attr:`lanebench.benchmarks.BenchmarkSpec.geometry_fields`)."""
    from lanebench.benchmarks import specs

    own = [s.name for s in specs("geometry") if s.geometry_fields.get("label_style") == s.name]
    return (ORDER, *own)


def _cv_round(v: float) -> int:
    # cv2.resize with fx/fy computes dsize with saturate_cast<int>, i.e. round half to even (cvRound).
    return int(np.rint(v))


@dataclass(frozen=True)
class Geometry:
    """A declared LaneAF label geometry (see the module docstring for the pipeline).

    Parameters
    ----------
    name:
        Registry name (``laneaf-culane``, ...) or any name for a custom geometry.
    image_size:
        ``(H, W)`` of the original images.
    crop_top:
        Rows removed at the top of the original image.
    resize_to:
        ``(H, W)`` the cropped image is resized to before ``input_scale``; ``None`` for no resize.
    input_scale:
        Scale from the (resized) crop to the network input (0.5 in every LaneAF script).
    output_stride:
        Network output stride (4): targets are at ``input_scale / output_stride`` of the resized crop.
    line_width:
        Label line thickness in original pixels (CULane 16 from ``laneseg_label_w16``, TuSimple 15 =
        ``SEG_WIDTH // 2``, LLAMAS 16).
    label_style:
        How lanes get their instance ids in :func:`lanebench.masks.instance_mask`: ``"order"`` (lanes in frame
        order get ids 1, 2, ...) or a registered benchmark's name, whose converter's ``laneaf_lane_ids`` gives the
        ids and ``LANEAF_DRAWING`` the way they are drawn: ``"tusimple"`` (slots by slope), ``"culane"`` (slots
        from exist flags), ``"llamas"`` (``l1, l0, r0, r1``).
    x_truncation:
        Where the original's output-to-image map (``coord_op_to_ip``) truncates x to an integer:
        ``"before_scale"`` (CULane: ``int(8 x) * 1640 / 1664``) or ``"after_scale"`` (LLAMAS:
        ``int(8 x * 1276 / 1280)``).  TuSimple has no resize, where both give the same numbers.
    crop_fraction:
        ``None`` (default): the geometry is for ``image_size`` images only.  A fraction in ``[0, 1)``: frames of
        any size are taken (see the module docstring): ``crop_top`` is derived, ``round(crop_fraction * H)``
        (half to even) of the frame's height (for ``image_size`` itself too: a given ``crop_top`` is replaced),
        ``resize_to`` is required (it fixes the network input), ``image_size`` is the reference size and
        ``line_width`` is in its pixels (a frame of width ``W`` draws ``round(line_width * W / image_size[1])``,
        at least 1).  :meth:`at_size` makes a frame's geometry.

    Examples
    --------
    >>> custom = Geometry("culane-w32", (590, 1640), 14, (576, 1664), line_width=32, label_style="culane")
    >>> custom.output_size, custom.line_width
    ((72, 208), 32)
    >>> Geometry("bad", (590, 1640), 600, None)
    Traceback (most recent call last):
    ...
    ValueError: Geometry 'bad': crop_top must be in [0, 590), got 600
    >>> mixed = Geometry("mixed", (1440, 2560), 0, (640, 1600), crop_fraction=0.25)
    >>> mixed.crop_top, mixed.input_size, mixed.at_size((660, 1570)).name, mixed.at_size((660, 1570)).crop_top
    (360, (320, 800), 'mixed@660x1570', 165)
    """

    name: str
    image_size: tuple[int, int]
    crop_top: int
    resize_to: tuple[int, int] | None
    input_scale: float = 0.5
    output_stride: int = 4
    line_width: int = 16
    label_style: LabelStyle = "order"
    x_truncation: Literal["before_scale", "after_scale"] = "before_scale"
    crop_fraction: float | None = None

    def __post_init__(self) -> None:
        who = f"Geometry {self.name!r}"
        if not isinstance(self.name, str) or not self.name:
            raise ValueError("Geometry: name must be a non-empty string")
        object.__setattr__(self, "image_size", _size(self.image_size, f"{who}: image_size"))
        h, _ = self.image_size
        if self.crop_fraction is not None:
            f = self.crop_fraction
            if isinstance(f, bool) or not isinstance(f, (int, float)) or not 0 <= f < 1:
                raise ValueError(f"{who}: crop_fraction must be None or in [0, 1), got {f!r}")
            if self.resize_to is None:
                raise ValueError(f"{who}: crop_fraction (frames of any size) needs resize_to, the size every "
                                 "cropped frame is resized to")
            object.__setattr__(self, "crop_fraction", float(f))
            object.__setattr__(self, "crop_top", _crop_rows(float(f), h))
        if not isinstance(self.crop_top, (int, np.integer)) or not 0 <= self.crop_top < h:
            raise ValueError(f"{who}: crop_top must be in [0, {h}), got {self.crop_top!r}")
        object.__setattr__(self, "crop_top", int(self.crop_top))
        if self.resize_to is not None:
            object.__setattr__(self, "resize_to", _size(self.resize_to, f"{who}: resize_to"))
        if not (isinstance(self.input_scale, (int, float)) and 0 < self.input_scale <= 1):
            raise ValueError(f"{who}: input_scale must be in (0, 1], got {self.input_scale!r}")
        object.__setattr__(self, "input_scale", float(self.input_scale))
        if not isinstance(self.output_stride, (int, np.integer)) or self.output_stride < 1:
            raise ValueError(f"{who}: output_stride must be a positive integer, got {self.output_stride!r}")
        if not isinstance(self.line_width, (int, np.integer)) or not 1 <= self.line_width <= 255:
            raise ValueError(f"{who}: line_width must be an integer in [1, 255], got {self.line_width!r}")
        styles = label_styles()
        if self.label_style not in styles:
            raise ValueError(f"{who}: label_style must be one of {styles}, got {self.label_style!r}")
        if self.x_truncation not in _X_TRUNCATION:
            raise ValueError(f"{who}: x_truncation must be one of {_X_TRUNCATION}, got {self.x_truncation!r}")
        if min(self.output_size) < 1:
            raise ValueError(f"{who}: the output grid is empty ({self.output_size})")

    # ----------------------------------------------------------------------------------------- frame sizes
    @property
    def per_frame(self) -> bool:
        """Whether frames of any size are taken (``crop_fraction`` is set); see :meth:`at_size`."""
        return self.crop_fraction is not None

    def at_size(self, image_size: tuple[int, int]) -> Geometry:
        """The geometry of a frame of ``image_size`` ``(H, W)``.

        A per-frame geometry (:attr:`per_frame`) gives a fixed-size one for that size, named ``<name>@HxW``: the
        crop ``round(crop_fraction * H)``, the same ``resize_to`` (so the same network input and output grid),
        ``line_width`` scaled by ``W / image_size[1]`` (``image_size`` itself too: the result is always fixed-size,
        ``crop_fraction=None``).  A fixed-size geometry returns ``self`` whatever the size (its own size checks
        then refuse another one).

        >>> g = get_geometry("laneaf-culane")
        >>> g.at_size((720, 1280)) is g
        True
        >>> m = Geometry("m", (1440, 2560), 0, (640, 1600), line_width=26, crop_fraction=0.0)
        >>> f = m.at_size((720, 1280))
        >>> f.image_size, f.line_width, f.input_size, f.per_frame
        ((720, 1280), 13, (320, 800), False)
        """
        if self.crop_fraction is None:
            return self
        return self._at_size_cached(_size(image_size, f"Geometry {self.name!r}: image_size"))

    @functools.cached_property
    def _per_size(self) -> dict[tuple[int, int], Geometry]:
        return {}

    def _at_size_cached(self, size: tuple[int, int]) -> Geometry:
        # memoised on the instance: a geometry is immutable, and each size's cv2 index maps are made once
        got = self._per_size.get(size)
        if got is None:
            got = self._per_size[size] = self._make_at_size(size)
        return got

    def _make_at_size(self, size: tuple[int, int]) -> Geometry:
        assert self.crop_fraction is not None
        width = max(1, _cv_round(self.line_width * size[1] / self.image_size[1]))
        return dataclasses.replace(self, name=f"{self.name}@{size[0]}x{size[1]}", image_size=size,
                                   crop_top=_crop_rows(self.crop_fraction, size[0]), line_width=min(width, 255),
                                   crop_fraction=None)

    # ----------------------------------------------------------------------------------------- sizes
    @property
    def cropped_size(self) -> tuple[int, int]:
        """``(H, W)`` after the crop."""
        return (self.image_size[0] - self.crop_top, self.image_size[1])

    @property
    def scaled_size(self) -> tuple[int, int]:
        """``(H, W)`` after the optional resize (before ``input_scale``)."""
        return self.resize_to if self.resize_to is not None else self.cropped_size

    @property
    def input_size(self) -> tuple[int, int]:
        """``(H, W)`` of the network input (``cv2.resize(fx=fy=input_scale)`` rounding)."""
        h, w = self.scaled_size
        return (_cv_round(h * self.input_scale), _cv_round(w * self.input_scale))

    @property
    def output_size(self) -> tuple[int, int]:
        """``(H, W)`` of the network output and of the targets."""
        h, w = self.input_size
        return (_cv_round(h / self.output_stride), _cv_round(w / self.output_stride))

    @property
    def samp_factor(self) -> float:
        """Output pixel size in (resized) crop pixels: ``output_stride / input_scale`` (8.0 for LaneAF)."""
        return self.output_stride / self.input_scale

    # ------------------------------------------------------------------------------- coordinate maps
    def _factors(self) -> tuple[float, float]:
        """Original pixels per output pixel along x and y (continuous maps)."""
        (hc, wc), (hs, ws) = self.cropped_size, self.scaled_size
        return self.samp_factor * wc / ws, self.samp_factor * hc / hs

    def map_points(self, points: Any, src: Space, dst: Space) -> np.ndarray:
        """Map ``(x, y)`` points between the ``"original"``, ``"input"`` and ``"output"`` spaces.

        Parameters
        ----------
        points:
            Array-like of shape ``(N, 2)`` holding ``(x, y)``.
        src, dst:
            The spaces to map from and to.

        Returns
        -------
        ndarray of shape (N, 2), float64

        Examples
        --------
        >>> g = get_geometry("laneaf-tusimple")
        >>> g.map_points([[640, 360]], "original", "input").tolist()
        [[320.0, 172.0]]
        >>> g.map_points([[80, 43]], "output", "original").tolist()
        [[640.0, 360.0]]
        """
        for s in (src, dst):
            if s not in _SPACES:
                raise ValueError(f"unknown coordinate space {s!r}; use one of {_SPACES}")
        pts = np.array(points, dtype=np.float64)
        if pts.size == 0:
            pts = pts.reshape(0, 2)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise ValueError(f"points must have shape (N, 2), got {pts.shape}")
        fx, fy = self._factors()
        per_space = {"original": 1.0, "input": 1.0 / self.output_stride, "output": 1.0}
        # to original: output (x*fx, y*fy + crop); input is output * stride
        x, y = pts[:, 0].copy(), pts[:, 1].copy()
        if src != "original":
            k = per_space[src]
            x, y = x * k * fx, y * k * fy + self.crop_top
        if dst != "original":
            k = per_space[dst]
            x, y = x / (k * fx), (y - self.crop_top) / (k * fy)
        return np.stack([x, y], axis=1)

    def output_to_original_laneaf(self, x: Any, y: Any) -> tuple[np.ndarray, np.ndarray]:
        """The original's ``coord_op_to_ip``: output coordinates to original pixels, with its truncations.

        CULane ``x = int(8 x) * 1640 / 1664``, LLAMAS ``x = int(8 x * 1276 / 1280)``, TuSimple ``x = int(8 x)``;
        ``y = int(8 y + crop_top)`` (``int`` truncates toward zero).  The benchmark writers use this map.

        >>> g = get_geometry("laneaf-culane")
        >>> xs, ys = g.output_to_original_laneaf([10.5], [3])
        >>> float(xs[0]), float(ys[0])
        (82.78846153846153, 38.0)
        """
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        (hc, wc), (hs, ws) = self.cropped_size, self.scaled_size
        s = self.samp_factor
        if wc == ws:
            # TuSimple (`datasets/tusimple.py` coord_op_to_ip): x = int(scale * x)
            xo = np.trunc(s * x)
        elif self.x_truncation == "before_scale":
            # CULane (`datasets/culane.py` coord_op_to_ip): x = int(scale * x); x = x * 1640. / 1664.
            xo = np.trunc(s * x) * float(wc) / float(ws)
        else:
            # LLAMAS (`datasets/llamas.py` coord_op_to_ip): x = scale * x; x = int(x * 1276. / 1280.)
            xo = np.trunc((s * x) * float(wc) / float(ws))
        # every preset: y = int(scale * y + crop); a custom vertical resize is applied to the scaled value
        ys = s * y if hc == hs else s * y * hc / hs
        yo = np.trunc(ys + self.crop_top)
        return xo, yo

    # ------------------------------------------------------------------------------- label sampling
    @functools.cached_property
    def _index_maps(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        return _nearest_index_maps(self)

    def label_index(self, stage: Literal["input", "output"] = "output") -> tuple[np.ndarray, np.ndarray]:
        """Original-image ``(rows, cols)`` that the nearest-neighbour label path samples.

        ``label[np.ix_(rows, cols)]`` equals cropping, resizing (``INTER_NEAREST``) and scaling a label image
        exactly as the original ``__getitem__`` does, up to the network input (``stage="input"``) or the
        output grid (``"output"``).  The arrays are read-only.

        >>> rows, cols = get_geometry("laneaf-tusimple").label_index()
        >>> rows[:3].tolist(), cols[:3].tolist()
        ([16, 24, 32], [0, 8, 16])
        """
        if stage not in ("input", "output"):
            raise ValueError(f"stage must be 'input' or 'output', got {stage!r}")
        return self._index_maps[stage]

    # ------------------------------------------------------------------------------- serialisation
    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable description (for cache manifests).

        >>> Geometry.from_dict(get_geometry("laneaf-llamas").to_dict()) == get_geometry("laneaf-llamas")
        True
        """
        d = dataclasses.asdict(self)
        d["image_size"] = list(self.image_size)
        d["resize_to"] = None if self.resize_to is None else list(self.resize_to)
        if d["crop_fraction"] is None:  # fixed-size geometries keep the dict (and the caches' configs) they had
            del d["crop_fraction"]
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Geometry:
        """Inverse of :meth:`to_dict`."""
        fields = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - fields
        if unknown:
            raise ValueError(f"Geometry.from_dict: unknown keys {sorted(unknown)}")
        kw = dict(d)
        kw["image_size"] = tuple(kw["image_size"])
        if kw.get("resize_to") is not None:
            kw["resize_to"] = tuple(kw["resize_to"])
        return cls(**kw)


def _crop_rows(fraction: float, height: int) -> int:
    """Rows a per-frame geometry crops from a frame ``height`` rows tall: ``round(fraction * height)``, half to
    even, kept below ``height``."""
    return min(_cv_round(fraction * height), height - 1)


def _size(v: Any, what: str) -> tuple[int, int]:
    t = tuple(v) if isinstance(v, (tuple, list)) else ()
    if len(t) != 2 or not all(isinstance(x, (int, np.integer)) and not isinstance(x, bool) and x > 0 for x in t):
        raise ValueError(f"{what} must be two positive integers (H, W), got {v!r}")
    return (int(t[0]), int(t[1]))


def _nearest_index_maps(g: Geometry) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Row and column indices selected by the original's chain of INTER_NEAREST resizes.

    The chain is run by cv2 itself on index images, so the selection is cv2's (not a re-derived formula):
    ``datasets/*.py`` ``__getitem__``: crop, ``cv2.resize(dsize, INTER_NEAREST)``, ``GroupRandomScale(0.5)``
    (``cv2.resize(fx=fy=0.5, INTER_NEAREST)``), then ``cv2.resize(fx=fy=0.25, INTER_NEAREST)``.
    """
    (h, w), (hs, ws) = g.cropped_size, g.scaled_size
    strip = 64  # the other axis of the index images; only its own axis matters for nearest sampling

    def run(img: np.ndarray, axis: int) -> dict[str, np.ndarray]:
        if g.resize_to is not None:
            dsize = (ws, img.shape[0]) if axis == 1 else (img.shape[1], hs)
            img = cv2.resize(img, dsize, interpolation=cv2.INTER_NEAREST)
        s = g.input_scale
        inp = cv2.resize(img, None, fx=s, fy=s, interpolation=cv2.INTER_NEAREST)
        q = 1.0 / g.output_stride
        out = cv2.resize(inp, None, fx=q, fy=q, interpolation=cv2.INTER_NEAREST)
        take = (lambda a: a[0, :]) if axis == 1 else (lambda a: a[:, 0])
        return {"input": take(inp), "output": take(out)}

    cols = run(np.tile(np.arange(w, dtype=np.float32), (strip, 1)), axis=1)
    rows = run(np.tile(np.arange(h, dtype=np.float32)[:, None], (1, strip)), axis=0)
    maps = {}
    for stage in ("input", "output"):
        r = rows[stage].astype(np.intp) + g.crop_top
        c = cols[stage].astype(np.intp)
        r.flags.writeable = False
        c.flags.writeable = False
        maps[stage] = (r, c)
    want = {"input": g.input_size, "output": g.output_size}
    for stage, (r, c) in maps.items():
        if (len(r), len(c)) != want[stage]:  # cannot happen with cv2's rounding; guards a custom geometry
            raise ValueError(f"Geometry {g.name!r}: cv2 gives a {stage} grid of {(len(r), len(c))}, "
                             f"expected {want[stage]}")
    return maps


def _registry_presets() -> dict[str, Geometry]:
    """The presets the benchmark registry defines (a spec's ``geometry`` with its ``geometry_fields``)."""
    from lanebench.benchmarks import specs

    return {s.geometry: Geometry(s.geometry, **s.geometry_fields) for s in specs("geometry")
            if s.geometry and s.geometry_fields}


#: The registered presets by name: every benchmark's from :mod:`lanebench.benchmarks`, then those below.
GEOMETRIES: Mapping[str, Geometry] = MappingProxyType({
    **_registry_presets(),
    # OpenLane 2D (no LaneAF original): the horizon of the 1920x1280 front camera lies near row 640, so the top
    # quarter is cut: img[320:] -> x0.5 -> 960x480 (both multiples of 32) -> /4 -> 240x120; 20 px lines (CULane's
    # 16 at 1640 wide, scaled to 1920); instance ids in label order
    "laneaf-openlane2d": Geometry("laneaf-openlane2d", (1280, 1920), 320, None, line_width=20,
                                  label_style="order", x_truncation="before_scale"),
})


def get_geometry(geometry: str | Geometry) -> Geometry:
    """A registered geometry by name, or ``geometry`` itself when it already is a :class:`Geometry`.

    >>> get_geometry("laneaf-llamas").input_size
    (352, 640)
    >>> get_geometry("culane")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: unknown geometry 'culane'; known: laneaf-tusimple, laneaf-culane, laneaf-llamas...
    """
    if isinstance(geometry, Geometry):
        return geometry
    try:
        return GEOMETRIES[geometry]
    except (KeyError, TypeError):
        raise ValueError(f"unknown geometry {geometry!r}; known: {', '.join(GEOMETRIES)}") from None


def derive_geometry(base: str | Geometry, options: Mapping[str, Any] | None = None) -> Geometry:
    """The one way to make a custom geometry: ``base`` (a preset name or a geometry) with some fields replaced.

    ``options`` are :class:`Geometry` fields (lists become tuples, as TOML and JSON give them); the result is named
    ``options["name"]``, or ``<base>+key=value,...`` when no name is given.  No options: ``base`` itself.  The
    training config's ``[data] geometry`` + ``geometry_options`` and the demo go through it.

    >>> g = derive_geometry("laneaf-culane", {"input_scale": 0.25})
    >>> g.name, g.input_size, g.output_size
    ('laneaf-culane+input_scale=0.25', (144, 416), (36, 104))
    >>> derive_geometry("laneaf-culane", {"colour": 1})
    Traceback (most recent call last):
    ...
    ValueError: unknown geometry field(s) 'colour'
    """
    g = get_geometry(base)
    if not options:
        return g
    opts = dict(options)
    name = opts.pop("name", None) or g.name + "+" + ",".join(f"{k}={v}" for k, v in sorted(opts.items()))
    known = {f.name for f in dataclasses.fields(Geometry)}
    unknown = sorted(set(opts) - known)
    if unknown:
        raise ValueError(f"unknown geometry field(s) {', '.join(map(repr, unknown))}")
    opts = {k: tuple(v) if isinstance(v, list) else v for k, v in opts.items()}
    return dataclasses.replace(g, name=name, **opts)
