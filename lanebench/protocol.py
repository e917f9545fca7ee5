"""How a number was computed: the protocol record every evaluation result carries, and its short fingerprint.

Published lane-detection numbers are often "not reproducible" only because they came from another scorer (the
CULane C++ tool or LaneATT's Python copy), another lane width, image size, IoU threshold, list, or TuSimple F1
formula.  Every evaluator fills one :class:`Protocol` (``Result.protocol``); ``lanebench evaluate --json`` writes
it with its :attr:`~Protocol.fingerprint`, and ``lanebench table`` refuses to put numbers of different
fingerprints in one column.

Standard library only; evaluator-neutral (CurveLanes, OpenLane-2D and any new benchmark fill the same fields).

>>> p = Protocol("culane", scorer="official", scorer_version="3", lane_width=30, image_size=(590, 1640),
...              iou_thresholds=(0.5,), split="test.txt")
>>> p.fingerprint == Protocol.from_dict(p.to_dict()).fingerprint, len(p.fingerprint)
(True, 12)
>>> p.describe()
'culane: scorer official v3, lane width 30, image 1640x590, IoU > 0.5, list test.txt'
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, fields
from typing import Any

__all__ = ["FINGERPRINT_FIELDS", "Protocol", "mixed_protocols"]


def _lanebench_version() -> str:
    from lanebench import __version__

    return __version__


@dataclass(frozen=True)
class Protocol:
    """Everything that shaped an evaluation's numbers.

    Parameters
    ----------
    benchmark:
        Registry name (``culane``, ``tusimple``, ...).
    scorer:
        Which scorer implementation (``official``, ``laneatt``, ``continuous``, ...; the ``--impl`` choice).
    scorer_version:
        The evaluator module's ``VERSION`` (bumped whenever a number could change).
    lane_width:
        Lane width in pixels for raster / buffered IoU (None where the benchmark has none, e.g. TuSimple).
    image_size:
        ``(H, W)`` of the canvas the lanes are drawn on (None where not used).
    iou_thresholds:
        IoU thresholds (TP when IoU > t), in order; empty where the metric has none.
    split:
        The split or list scored (a file or folder *name*, never a machine's absolute path), or None when unknown
        (frames given in memory).
    f1_formula:
        Which F1 is the headline (TuSimple: ``rates`` = 2(1-FP)(1-FN)/(2-FP-FN) or ``clrnet`` from lane counts).
    options:
        Any other parameter that shaped the numbers (TuSimple's ``pixel_thresh`` / ``pt_thresh`` /
        ``max_run_time``, a metric name, ...): JSON scalars.
    lanebench_version:
        The lanebench that computed it (recorded, but not part of the fingerprint: a change of numbers bumps
        ``scorer_version``).
    """

    benchmark: str
    scorer: str = "official"
    scorer_version: str | None = None
    lane_width: int | None = None
    image_size: tuple[int, int] | None = None
    iou_thresholds: tuple[float, ...] = ()
    split: str | None = None
    f1_formula: str | None = None
    options: Mapping[str, Any] = field(default_factory=dict)
    lanebench_version: str = field(default_factory=_lanebench_version)

    def __post_init__(self) -> None:
        object.__setattr__(self, "iou_thresholds", tuple(float(t) for t in self.iou_thresholds))
        if self.image_size is not None:
            h, w = (int(v) for v in self.image_size)
            object.__setattr__(self, "image_size", (h, w))
        if self.lane_width is not None:
            object.__setattr__(self, "lane_width", int(self.lane_width))
        if self.scorer_version is not None:
            object.__setattr__(self, "scorer_version", str(self.scorer_version))
        object.__setattr__(self, "options", dict(sorted(dict(self.options).items())))

    def replace(self, **changes: Any) -> Protocol:
        """A copy with some fields changed (e.g. ``split=`` once the file-level runner knows the list)."""
        return Protocol(**{**{f.name: getattr(self, f.name) for f in fields(self)}, **changes})

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable fields, plus ``fingerprint``."""
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["image_size"] = list(self.image_size) if self.image_size is not None else None
        d["iou_thresholds"] = list(self.iou_thresholds)
        d["options"] = dict(self.options)
        d["fingerprint"] = self.fingerprint
        return d

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Protocol:
        """Inverse of :meth:`to_dict` (``fingerprint`` and unknown keys are ignored)."""
        known = {f.name for f in fields(cls)}
        kwargs = {k: v for k, v in data.items() if k in known}
        if kwargs.get("image_size") is not None:
            kwargs["image_size"] = tuple(kwargs["image_size"])
        kwargs["iou_thresholds"] = tuple(kwargs.get("iou_thresholds") or ())
        return cls(**kwargs)

    @property
    def fingerprint(self) -> str:
        """12 hex digits of the sha256 of the fields in :data:`FINGERPRINT_FIELDS` (canonical JSON)."""
        d = {name: getattr(self, name) for name in FINGERPRINT_FIELDS}
        d["image_size"] = list(self.image_size) if self.image_size is not None else None
        d["iou_thresholds"] = [repr(t) for t in self.iou_thresholds]  # 0.5 and 0.50 alike, no float drift
        d["options"] = dict(self.options)
        text = json.dumps(d, sort_keys=True, separators=(",", ":"), default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:12]

    def describe(self) -> str:
        """One line for a table's foot."""
        parts = [f"scorer {self.scorer}" + (f" v{self.scorer_version}" if self.scorer_version else "")]
        if self.lane_width is not None:
            parts.append(f"lane width {self.lane_width}")
        if self.image_size is not None:
            parts.append(f"image {self.image_size[1]}x{self.image_size[0]}")
        if self.iou_thresholds:
            parts.append("IoU > " + ",".join(f"{t:g}" for t in self.iou_thresholds))
        if self.f1_formula:
            parts.append(f"F1 {self.f1_formula}")
        if self.split:
            parts.append(f"list {self.split}")
        parts += [f"{k} {v}" for k, v in self.options.items()]
        return f"{self.benchmark}: " + ", ".join(parts)


#: The fields that make two protocols the same (everything but the lanebench version).
FINGERPRINT_FIELDS: tuple[str, ...] = ("benchmark", "scorer", "scorer_version", "lane_width", "image_size",
                                       "iou_thresholds", "split", "f1_formula", "options")


def mixed_protocols(protocols: Iterable[tuple[str, Protocol | None]]) -> dict[str, list[str]]:
    """Group named results by protocol fingerprint (``"unknown"`` for a result without one): more than one key
    means the results were computed in different ways.

    >>> a = Protocol("culane", lane_width=30)
    >>> sorted(mixed_protocols([("A", a), ("B", a.replace(lane_width=15)), ("C", None)]).values())
    [['A'], ['B'], ['C']]
    """
    groups: dict[str, list[str]] = {}
    for name, p in protocols:
        groups.setdefault(p.fingerprint if p is not None else "unknown", []).append(name)
    return groups

