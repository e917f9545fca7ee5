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

__all__ = ["FINGERPRINT_FIELDS", "Protocol", "evaluation_protocol", "mixed_protocols"]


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



#: ``Evaluation.parameters`` keys that name a :class:`Protocol` field, and the keys that never shape a number
#: (how many processes ran it) or name a machine's path.
_PARAMETER_FIELDS = {"impl": "scorer", "width": "lane_width", "image_size": "image_size",
                     "iou_thresholds": "iou_thresholds", "f1_formula": "f1_formula"}
_NOT_PROTOCOL = frozenset({"workers", "labels", "backend", "scheduler"})
#: The ``Evaluation.inputs`` roles whose file or folder *name* is the split scored, most specific first.
_SPLIT_ROLES = ("split_dir", "list", "split", "gt")


def evaluation_protocol(benchmark: str, evaluator_version: str | None, evaluation: Any) -> Protocol:
    """The protocol of an :class:`~lanebench.evaluation.Evaluation`: its result's own ``protocol`` when the
    evaluator fills one, else the record read from what every evaluator's ``run_cli`` returns (benchmark-neutral):
    ``parameters`` ``impl`` / ``width`` / ``image_size`` / ``iou_thresholds`` / ``f1_formula`` as the fields of the
    same meaning, the other scalar parameters as ``options`` (process counts and absolute paths left out), and the
    name of the list, split folder or ground-truth file scored as ``split``.

    ``lanebench evaluate --json`` and ``lanebench reproduce`` both record this, so their fingerprints agree.

    >>> from types import SimpleNamespace
    >>> ev = SimpleNamespace(result=None, parameters={"impl": "official", "width": 30, "iou_thresholds": [0.5],
    ...                      "image_size": [590, 1640], "workers": 4}, inputs={"gt": "/d/", "list": "/d/list/test.txt"})
    >>> evaluation_protocol("culane", "1", ev).describe()
    'culane: scorer official v1, lane width 30, image 1640x590, IoU > 0.5, list test.txt'
    """
    import os

    own = getattr(getattr(evaluation, "result", None), "protocol", None)
    if isinstance(own, Protocol):  # the evaluator's own record; the split scored comes from the inputs
        return own if own.split is not None else own.replace(split=_split_of(getattr(evaluation, "inputs", None)))
    params = dict(getattr(evaluation, "parameters", None) or {})
    fields_: dict[str, Any] = {}
    options: dict[str, Any] = {}
    for key, value in params.items():
        if key in _PARAMETER_FIELDS:
            fields_[_PARAMETER_FIELDS[key]] = value
        elif key in _NOT_PROTOCOL or isinstance(value, (list, tuple, dict)):
            continue
        elif isinstance(value, str) and os.path.isabs(value):
            continue
        else:
            options[key] = value
    if fields_.get("iou_thresholds") is not None and not isinstance(fields_["iou_thresholds"], (list, tuple)):
        fields_["iou_thresholds"] = (fields_["iou_thresholds"],)
    split = _split_of(getattr(evaluation, "inputs", None))
    return Protocol(benchmark, scorer=str(fields_.pop("scorer", None) or "official"),
                    scorer_version=evaluator_version, split=split, options=options,
                    **{k: v for k, v in fields_.items() if v is not None})


def _split_of(inputs: Any) -> str | None:
    """The name of the list, split folder or ground-truth file an evaluation's ``inputs`` name (never a path)."""
    import os

    inputs = dict(inputs or {})
    for role in _SPLIT_ROLES:
        value = inputs.get(role)
        if isinstance(value, (str, os.PathLike)):
            return os.path.basename(os.path.normpath(os.fspath(value))) or None
    return None
