"""The unified lane representation: one :class:`Frame` per image.

Conventions (they hold everywhere in lanebench):

* coordinates are in **original image pixels**: x to the right, y down, pixel centres at integer coordinates;
* ``image_size`` is ``(H, W)``;
* a lane is a float64 array of shape ``(N, 2)`` holding ``(x, y)`` points in the order the source gives them;
  ``N`` may be 0 (a TuSimple lane that is all -2, a CULane blank line) because nothing is dropped on reading;
* ``image_path`` is relative to the dataset root, with forward slashes and no leading slash.

Per-lane attributes (``lane_attrs``, one mapping per lane) hold what a format attaches to a lane: the CULane slot,
the LLAMAS lane id (``l1``, ``l0``, ``r0``, ``r1``, ...), the TuSimple class.  Frame attributes (``attrs``) hold what
belongs to the image: ``split``, ``category``, TuSimple ``h_samples`` and ``run_time``, CULane ``exist`` flags.
Attribute values must be JSON-serialisable (they are written to the annotation index as they are).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

__all__ = ["Frame", "as_lane", "frames_by_path"]


def as_lane(points: Any, *, what: str = "lane") -> np.ndarray:
    """Return ``points`` as a read-only float64 array of shape ``(N, 2)``.

    Raises ``ValueError`` naming ``what`` when the shape is wrong or a value is NaN or infinite.

    >>> as_lane([[1, 2], [3, 4]]).tolist()
    [[1.0, 2.0], [3.0, 4.0]]
    >>> as_lane([]).shape
    (0, 2)
    >>> as_lane([[1, 2, 3]])
    Traceback (most recent call last):
    ...
    ValueError: lane: expected an array of shape (N, 2), got shape (1, 3)
    """
    arr = np.array(points, dtype=np.float64)
    if arr.size == 0:
        arr = arr.reshape(0, 2)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{what}: expected an array of shape (N, 2), got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{what}: coordinates must be finite (found NaN or inf)")
    arr.flags.writeable = False
    return arr


def _freeze_mapping(value: Mapping[str, Any] | None, *, what: str) -> Mapping[str, Any]:
    if value is None:
        return MappingProxyType({})
    if not isinstance(value, Mapping):
        raise ValueError(f"{what}: expected a mapping, got {type(value).__name__}")
    return MappingProxyType(dict(value))


@dataclass(frozen=True, eq=False)
class Frame:
    """One image and its lanes, validated when built.

    Parameters
    ----------
    image_path:
        Path of the image relative to the dataset root (forward slashes, no leading slash).
    image_size:
        ``(H, W)`` in pixels, both positive.
    lanes:
        Sequence of lanes, each convertible to a float64 array of shape ``(N, 2)`` of ``(x, y)`` points.
    lane_attrs:
        One mapping per lane, or ``None`` for no per-lane attributes.
    attrs:
        Frame-level attributes (split, category, h_samples, ...).

    Examples
    --------
    >>> f = Frame("clips/0313-1/6040/20.jpg", (720, 1280), [[(10, 240), (12, 250)]], lane_attrs=[{"slot": 0}])
    >>> f.num_lanes, f.lanes[0].shape, f.lane_attrs[0]["slot"]
    (1, (2, 2), 0)
    >>> Frame("a.jpg", (0, 10), [])
    Traceback (most recent call last):
    ...
    ValueError: Frame 'a.jpg': image_size must be two positive integers (H, W), got (0, 10)
    """

    image_path: str
    image_size: tuple[int, int]
    lanes: tuple[np.ndarray, ...] = ()
    lane_attrs: tuple[Mapping[str, Any], ...] | None = None
    attrs: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        name = f"Frame {self.image_path!r}"
        if not isinstance(self.image_path, str) or not self.image_path:
            raise ValueError(f"{name}: image_path must be a non-empty string")
        if self.image_path.startswith("/") or "\\" in self.image_path:
            raise ValueError(f"{name}: image_path must be relative with forward slashes")
        size = tuple(self.image_size) if isinstance(self.image_size, Sequence) else ()
        if (
            len(size) != 2
            or not all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in size)
            or min(size) <= 0
        ):
            raise ValueError(f"{name}: image_size must be two positive integers (H, W), got {self.image_size!r}")
        object.__setattr__(self, "image_size", (int(size[0]), int(size[1])))
        lanes = tuple(as_lane(lane, what=f"{name} lane {i}") for i, lane in enumerate(self.lanes))
        object.__setattr__(self, "lanes", lanes)
        if self.lane_attrs is None:
            lane_attrs = tuple(MappingProxyType({}) for _ in lanes)
        else:
            lane_attrs = tuple(
                _freeze_mapping(a, what=f"{name} lane_attrs[{i}]") for i, a in enumerate(self.lane_attrs)
            )
            if len(lane_attrs) != len(lanes):
                raise ValueError(
                    f"{name}: lane_attrs has {len(lane_attrs)} entries but there are {len(lanes)} lanes"
                )
        object.__setattr__(self, "lane_attrs", lane_attrs)
        object.__setattr__(self, "attrs", _freeze_mapping(self.attrs, what=f"{name} attrs"))

    @property
    def num_lanes(self) -> int:
        """Number of lanes, empty ones included."""
        return len(self.lanes)

    @classmethod
    def empty(cls, image_path: str, image_size: tuple[int, int], **attrs: Any) -> Frame:
        """A frame with no lanes.

        >>> Frame.empty("a.jpg", (590, 1640), split="test").attrs["split"]
        'test'
        """
        return cls(image_path, image_size, (), None, attrs)

    def replace(self, **changes: Any) -> Frame:
        """A copy with some fields changed (validated again)."""
        fields = {
            "image_path": self.image_path,
            "image_size": self.image_size,
            "lanes": self.lanes,
            "lane_attrs": self.lane_attrs,
            "attrs": self.attrs,
        }
        fields.update(changes)
        if "lanes" in changes and "lane_attrs" not in changes and len(changes["lanes"]) != len(self.lanes):
            fields["lane_attrs"] = None
        return Frame(**fields)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Frame):
            return NotImplemented
        return (
            self.image_path == other.image_path
            and self.image_size == other.image_size
            and len(self.lanes) == len(other.lanes)
            and all(np.array_equal(a, b) for a, b in zip(self.lanes, other.lanes, strict=True))
            and [dict(a) for a in self.lane_attrs] == [dict(a) for a in other.lane_attrs]
            and dict(self.attrs) == dict(other.attrs)
        )

    __hash__ = None  # type: ignore[assignment]

    def __reduce__(self):
        # The attribute mappings are read-only proxies, which pickle cannot copy: rebuild from plain dicts so that
        # frames cross process boundaries (joblib workers, DDP gathers).
        return (
            Frame,
            (self.image_path, self.image_size, self.lanes, [dict(a) for a in self.lane_attrs], dict(self.attrs)),
        )

    def __repr__(self) -> str:
        pts = [len(lane) for lane in self.lanes]
        return f"Frame({self.image_path!r}, size={self.image_size}, lanes={len(self.lanes)}, points={pts})"


def frames_by_path(frames: Iterable[Frame], *, what: str = "predicted") -> dict[str, Frame]:
    """Frames keyed by ``image_path``, as evaluators match predictions to the ground truth.

    An image given twice is ambiguous and raises ``ValueError`` naming it.

    >>> sorted(frames_by_path([Frame.empty("b.jpg", (2, 2)), Frame.empty("a.jpg", (2, 2))]))
    ['a.jpg', 'b.jpg']
    >>> frames_by_path([Frame.empty("a.jpg", (2, 2))] * 2)
    Traceback (most recent call last):
    ...
    ValueError: two predicted frames for 'a.jpg'
    """
    out: dict[str, Frame] = {}
    for f in frames:
        if f.image_path in out:
            raise ValueError(f"two {what} frames for {f.image_path!r}")
        out[f.image_path] = f
    return out


def finite_float(text: str) -> float:
    """Parse a float and refuse NaN and infinity (raises ``ValueError``).

    >>> finite_float("-14.426")
    -14.426
    >>> finite_float("nan")
    Traceback (most recent call last):
    ...
    ValueError: not a finite number: 'nan'
    """
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"not a finite number: {text!r}")
    return value
