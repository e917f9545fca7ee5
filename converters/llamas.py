"""LLAMAS: label JSON <-> :class:`~lanebench.frame.Frame`, plus the prediction formats of its evaluators.

The native layout (``ROOT`` is the dataset root; karstenBehrendt/unsupervised_llamas)::

    ROOT/labels/{train,valid,test}/<sequence>/<timestamp>.json          one label per image
    ROOT/color_images/{train,valid,test}/<sequence>/<timestamp>_color_rect.png
    ROOT/list/test.txt (ENet-SAD lists)   /color_images/test/<sequence>/<timestamp>_color_rect.png

A label holds ``image_name``, ``projection_matrix`` (3 x 3) and ``lanes``: ``[{"lane_id": "l0", "markers":
[{"lane_marker_id", "world_start": {x, y, z}, "pixel_start": {x, y}, "world_end": {...}, "pixel_end": {...}}]}]``,
every coordinate stored as a **string** (``"542"``, ``"-9.764296827634098008"``).

A frame's lanes are the **official per-row lanes** (:mod:`lanebench.converters.llamas_lanes`): one point per image
row from the lane's lowest to its highest sampled row, exactly the x values that ``spline_creator`` gives the
evaluators (rows the original leaves at -1 have no point).  What the official ``read_json`` drops (lanes under
20 px tall, lanes with fewer than 2 markers) is not a lane of the frame; it is counted in ``attrs["dropped"]``
(reason -> count, shown by ``lanebench info``) and kept, with its markers, in ``attrs["dropped_lanes"]`` so that
:func:`frame_to_record` writes the label back whole.

Frame contents:

* ``image_path``: ``color_images/<split>/<sequence>/<timestamp>_color_rect.png``, from the last three components
  of the label path, as ``label_file_scripts.read_image`` finds the image; ``image_size`` ``(717, 1276)``;
* ``lane_attrs``: ``lane_id`` (the id after the official ``_fix_lane_names`` renumbering: what the evaluators
  call ``l1, l0, r0, r1``), ``source_lane_id`` (the id in the file), ``index`` (position in the file) and
  ``markers``: one list per marker, ``[lane_marker_id, [px, py], [px, py], [wx, wy, wz], [wx, wy, wz]]`` for
  pixel_start, pixel_end, world_start, world_end, holding the file's values untouched (strings stay strings);
* ``attrs``: ``split`` (when the path shows it), ``image_name``, ``projection_matrix`` (as in the file),
  ``dropped`` and ``dropped_lanes`` (only when something was dropped), ``llamas_extra`` (unknown top-level keys).

Reading rules: values are parsed as the original parses them (``int()`` for pixels, so ``"12.5"`` is an error,
``float()`` for world coordinates, which must be finite); a missing key, a non-numeric value, truncated JSON, a
lane without markers, a kept lane whose markers reach a row outside 0..716, or a lane the official
``_extend_lane`` cannot extend raise :class:`~lanebench.errors.LaneFormatError` with the file, the line (where
it can be found) and the reason; :class:`~lanebench.converters.llamas_lanes.OfficialToolError` (a subclass) marks
input on which the official scripts crash.

Prediction formats written here: the lane-F1 layout ``PRED/<sequence>/<timestamp>.lines.txt`` (CULane-style
``x y x y ...`` lines, :func:`write_predictions`) and the lane-regression JSON ``{"<sequence>/<timestamp>.json":
{"l1": [...], "l0": [...], "r0": [...], "r1": [...]}}`` (:func:`write_regression_json`).

A frame read from labels keeps every lane ``read_json`` keeps (``l2``, ``r2``, ... too), but the official lane F1
and lane regression take only ``l1, l0, r0, r1`` as ground truth (``get_horizontal_values_for_four_lanes``): as a
prediction, another lane could only be a false positive.  So the lane-F1 writer writes :func:`prediction_lanes`,
which leaves out the lanes whose ``lane_id`` the official ground truth cannot have (a detector's lanes, which carry
no ``lane_id``, are all written), and ground truth written as predictions scores F1 = 1.

Examples
--------
>>> rec = {"image_name": "seq/1", "projection_matrix": [[1000, 0, 638], [0, 1000, 300], [0, 0, 1]],
...        "lanes": [{"lane_id": "l0", "markers": [
...            {"lane_marker_id": "a", "world_start": {"x": "-1.7", "y": "1.5", "z": "6"},
...             "pixel_start": {"x": "355", "y": "550"}, "world_end": {"x": "-1.7", "y": "1.5", "z": "9"},
...             "pixel_end": {"x": "449", "y": "467"}},
...            {"lane_marker_id": "b", "world_start": {"x": "-1.7", "y": "1.5", "z": "12"},
...             "pixel_start": {"x": "496", "y": "425"}, "world_end": {"x": "-1.7", "y": "1.5", "z": "15"},
...             "pixel_end": {"x": "524", "y": "400"}}]}]}
>>> frame = record_to_frame(rec, label_path="labels/valid/seq/1.json")
>>> frame.image_path, frame.lane_attrs[0]["lane_id"], frame.lanes[0][-1].tolist()
('color_images/valid/seq/1_color_rect.png', 'l0', [167.0, 716.0])
>>> frame_to_record(frame) == rec
True
"""

from __future__ import annotations

import json
import math
import os
import posixpath
from collections import Counter
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from lanebench.converters.llamas_lanes import (
    FOUR_LANES,
    IMAGE_HEIGHT,
    IMAGE_WIDTH,
    DerivationError,
    LaneMarkers,
    drop_reason,
    fix_lane_names,
    lanes_row_values,
    row_values_to_points,
)
from lanebench.errors import LaneFormatError, OfficialToolError, OnError, SkipLog, handle
from lanebench.frame import Frame

__all__ = [
    "DATASET", "IMAGE_SIZE", "SPLITS", "SPLIT_FOLDERS", "VERSION", "LabelLane", "ParsedLabel", "format_lines_txt",
    "frame_key",
    "frame_to_record", "image_path_for_label", "label_key", "label_markers", "label_path_for_image",
    "parse_label", "parse_lines_txt", "prediction_lanes", "read_dataset", "read_label", "read_lines_txt",
    "read_predictions",
    "read_regression_json", "record_to_frame", "regression_record", "write_dataset", "write_predictions",
    "write_regression_json",
]

DATASET = "llamas"
VERSION = "1"
IMAGE_SIZE = (IMAGE_HEIGHT, IMAGE_WIDTH)  # (H, W)
#: The split folders of the LLAMAS layout (``labels/<split>``, ``color_images/<split>``).
SPLIT_FOLDERS: tuple[str, ...] = ("train", "valid", "test")
#: Every split name ``read_dataset(split=...)`` accepts: the split folders, and ``val`` for ``valid`` (the name
#: ``lanebench synth llamas --splits`` also takes).  Another name is read when ``ROOT/labels/<name>`` exists.
SPLITS: tuple[str, ...] = ("train", "valid", "val", "test")

_PIXEL_KEYS = ("x", "y")
_WORLD_KEYS = ("x", "y", "z")
_MARKER_KEYS = ("lane_marker_id", "world_start", "pixel_start", "world_end", "pixel_end")  # the dataset's order
_LANE_KEYS = ("lane_id", "markers")
_TOP_KEYS = ("image_name", "projection_matrix", "lanes")
_PIXEL_LIMIT = 2**31


# ---------------------------------------------------------------------------------------------------------------
# paths


def image_path_for_label(label_path: str | os.PathLike[str]) -> str:
    """The image of a label, as ``label_file_scripts.read_image`` finds it (last three path components).

    >>> image_path_for_label("/data/llamas/labels/valid/images-2014-12-22-13-22-00/1419283521_0744236000.json")
    'color_images/valid/images-2014-12-22-13-22-00/1419283521_0744236000_color_rect.png'
    """
    parts = [p for p in str(label_path).replace("\\", "/").split("/") if p]
    base = "/".join(parts[-3:])
    if base.endswith(".json"):
        base = base[: -len(".json")]
    return f"color_images/{base}_color_rect.png"


def label_path_for_image(image_path: str) -> str:
    """The label path (relative to the dataset root) of a frame's image path.

    >>> label_path_for_image("color_images/valid/seq/1419283521_0744236000_color_rect.png")
    'labels/valid/seq/1419283521_0744236000.json'
    """
    path = image_path[len("color_images/"):] if image_path.startswith("color_images/") else image_path
    stem = path[: -len("_color_rect.png")] if path.endswith("_color_rect.png") else posixpath.splitext(path)[0]
    return f"labels/{stem}.json"


def label_key(path: str | os.PathLike[str]) -> str:
    """``<sequence>/<timestamp>``: how the official evaluators pair a label with its prediction.

    ``helper_scripts.get_label_base`` keeps the last two path components; this also strips the suffix, so the
    key of a label, of its image and of its ``.lines.txt`` prediction is the same.

    >>> label_key("labels/valid/seq/17.json"), label_key("color_images/valid/seq/17_color_rect.png")
    ('seq/17', 'seq/17')
    >>> label_key("pred/seq/17.lines.txt")
    'seq/17'
    """
    parts = [p for p in str(path).replace("\\", "/").split("/") if p]
    name = parts[-1]
    for suffix in ("_color_rect.png", "_gray_rect.png", ".lines.txt", ".json"):
        if name.endswith(suffix):
            name = name[: -len(suffix)]
            break
    else:
        name = posixpath.splitext(name)[0]
    return "/".join([*parts[-2:-1], name])


def frame_key(frame: Frame) -> str:
    """:func:`label_key` of a frame's image path."""
    return label_key(frame.image_path)


def _split_of(label_path: str | os.PathLike[str]) -> str | None:
    parts = [p for p in str(label_path).replace("\\", "/").split("/") if p]
    return parts[-3] if len(parts) >= 3 and parts[-3] in SPLIT_FOLDERS else None


# ---------------------------------------------------------------------------------------------------------------
# parsing a label (pure)


class LabelLane:
    """One lane of a label: its id, its markers as stored (compact, raw values) and parsed."""

    __slots__ = ("extra", "lane_id", "markers", "parsed")

    def __init__(self, lane_id: str, markers: list[list], parsed: LaneMarkers, extra: dict[str, Any]) -> None:
        self.lane_id = lane_id
        self.markers = markers
        self.parsed = parsed
        self.extra = extra


class ParsedLabel:
    """A label JSON, checked and parsed (``lanes`` in file order, nothing dropped yet)."""

    __slots__ = ("extra", "image_name", "lanes", "projection_matrix", "raw_projection_matrix")

    def __init__(self, image_name: Any, raw_projection_matrix: Any, lanes: list[LabelLane],
                 extra: dict[str, Any]) -> None:
        self.image_name = image_name
        self.raw_projection_matrix = raw_projection_matrix
        self.projection_matrix = np.asarray(raw_projection_matrix, dtype=np.float64)
        self.lanes = lanes
        self.extra = extra


class _Where:
    """Finds the line of a value in the label text, for error messages (``None`` when there is no text)."""

    def __init__(self, path: str, text: str | None) -> None:
        self.path = path
        self.text = text

    def line_of(self, needle: Any) -> int | None:
        if self.text is None or needle is None:
            return None
        pos = self.text.find(json.dumps(needle) if not isinstance(needle, str) or not needle.startswith('"')
                             else needle)
        return None if pos < 0 else self.text.count("\n", 0, pos) + 1

    def error(self, reason: str, needle: Any = None) -> LaneFormatError:
        return LaneFormatError(self.path, self.line_of(needle), reason)


def _as_int(value: Any) -> int:
    # the original: int(marker['pixel_start'][key]) -- int("12.5") fails, int(12.7) truncates
    if isinstance(value, bool) or not isinstance(value, (str, int, float)):
        raise ValueError(f"expected an integer (as a string), got {json.dumps(value)}")
    try:
        out = int(value)
    except (ValueError, OverflowError):
        raise ValueError(f"not an integer: {json.dumps(value)}") from None
    if abs(out) >= _PIXEL_LIMIT:
        raise ValueError(f"pixel coordinate {out} is out of range")
    return out


def _as_float(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (str, int, float)):
        raise ValueError(f"expected a number (as a string), got {json.dumps(value)}")
    try:
        out = float(value)
    except (ValueError, OverflowError):
        raise ValueError(f"not a number: {json.dumps(value)}") from None
    if not math.isfinite(out):
        raise ValueError(f"not a finite number: {json.dumps(value)}")
    return out


def _point(marker: Mapping[str, Any], key: str, keys: tuple[str, ...], where: _Where, mid: Any) -> list:
    point = marker.get(key)
    if not isinstance(point, dict):
        raise where.error(f"marker {mid!r}: missing or malformed {key!r} (expected an object with keys "
                          f"{', '.join(keys)})", mid)
    unknown = [k for k in point if k not in keys]
    if unknown:
        raise where.error(f"marker {mid!r}: unexpected key {unknown[0]!r} in {key!r}", mid)
    missing = [k for k in keys if k not in point]
    if missing:
        raise where.error(f"marker {mid!r}: {key!r} lacks {missing[0]!r}", mid)
    return [point[k] for k in keys]


_MARKER_KEYSET = frozenset(_MARKER_KEYS)


def _fast_lanes(lanes: list, raw: bool) -> list[LabelLane] | None:
    """Parse a label's lanes quickly when all are well formed; ``None`` sends the label to the checking parser
    (:func:`_parse_lane`), which names the first bad value.

    Accepts a subset of what the checking parser accepts: lanes of exactly ``lane_id`` (a string) and
    ``markers`` (a list), markers of exactly the five keys, points of two or three keys, pixel values ``str`` or
    ``int``, world values ``str``, ``int`` or ``float``; and gives the same numbers.  The values of all the lanes
    are converted in one pass (per lane, numpy's fixed cost was ~40 % of parsing a LLAMAS label)."""
    pix: list = []
    world: list = []
    sizes: list[int] = []
    compacts: list[list[list]] = []
    try:
        for lane in lanes:
            if type(lane) is not dict or len(lane) != 2:
                return None
            lane_id, markers = lane["lane_id"], lane["markers"]
            if type(lane_id) is not str or type(markers) is not list:
                return None
            compact: list[list] = []
            for m in markers:
                if type(m) is not dict or m.keys() != _MARKER_KEYSET:
                    return None
                a, b, c, d = m["pixel_start"], m["pixel_end"], m["world_start"], m["world_end"]
                if len(a) != 2 or len(b) != 2 or len(c) != 3 or len(d) != 3:
                    return None
                pix += (a["x"], a["y"], b["x"], b["y"])
                world += (c["x"], c["y"], c["z"], d["x"], d["y"], d["z"])
                if raw:
                    compact.append([m["lane_marker_id"], [a["x"], a["y"]], [b["x"], b["y"]],
                                    [c["x"], c["y"], c["z"]], [d["x"], d["y"], d["z"]]])
            sizes.append(len(markers))
            compacts.append(compact)
        if not set(map(type, pix)) <= {str, int} or not set(map(type, world)) <= {str, int, float}:
            return None
        ints = np.array(list(map(int, pix)), dtype=np.int64).reshape(-1, 2)  # int("12.5") fails, as the original's
        floats = np.array(list(map(float, world)), dtype=np.float64).reshape(-1, 3)
    except (KeyError, TypeError, ValueError, OverflowError):
        return None
    if (np.abs(ints) >= _PIXEL_LIMIT).any() or not np.isfinite(floats).all():
        return None
    out = []
    o = 0
    for lane, n, compact in zip(lanes, sizes, compacts, strict=True):
        # rows 2k / 2k+1 of ints (floats) are marker k's pixel (world) start / end
        parsed = LaneMarkers(ints[2 * o : 2 * (o + n) : 2], ints[2 * o + 1 : 2 * (o + n) : 2],
                             floats[2 * o : 2 * (o + n) : 2], floats[2 * o + 1 : 2 * (o + n) : 2])
        out.append(LabelLane(lane["lane_id"], compact, parsed, {}))
        o += n
    return out


def _parse_lane(lane: Any, index: int, where: _Where, raw: bool) -> LabelLane:
    if not isinstance(lane, dict):
        raise where.error(f"lane {index}: expected an object, got {type(lane).__name__}")
    for key in _LANE_KEYS:
        if key not in lane:
            raise where.error(f"lane {index}: missing key {key!r}", lane.get("lane_id"))
    lane_id, markers = lane["lane_id"], lane["markers"]
    if not isinstance(lane_id, str):
        raise where.error(f"lane {index}: lane_id must be a string, got {json.dumps(lane_id)}")
    if not isinstance(markers, list):
        raise where.error(f"lane {lane_id!r}: 'markers' must be a list", lane_id)
    compact, nums = _checked_markers(markers, lane_id, where, raw)
    parsed = LaneMarkers(nums[:, 0:2].astype(np.int64), nums[:, 2:4].astype(np.int64), nums[:, 4:7], nums[:, 7:10])
    return LabelLane(lane_id, compact, parsed, {k: v for k, v in lane.items() if k not in _LANE_KEYS})


def _checked_markers(markers: list, lane_id: str, where: _Where, raw: bool) -> tuple[list[list], np.ndarray]:
    """The slow, checking marker parser: raises :class:`LaneFormatError` naming the bad marker and value; the
    markers' original values only where ``raw`` (as :func:`_fast_lanes`)."""
    compact: list[list] = []
    nums = np.empty((len(markers), 10))
    for m, marker in enumerate(markers):
        if not isinstance(marker, dict):
            raise where.error(f"lane {lane_id!r} marker {m}: expected an object", lane_id)
        if "lane_marker_id" not in marker:
            raise where.error(f"lane {lane_id!r} marker {m}: missing key 'lane_marker_id'", lane_id)
        mid = marker["lane_marker_id"]
        ps = _point(marker, "pixel_start", _PIXEL_KEYS, where, mid)
        pe = _point(marker, "pixel_end", _PIXEL_KEYS, where, mid)
        ws = _point(marker, "world_start", _WORLD_KEYS, where, mid)
        we = _point(marker, "world_end", _WORLD_KEYS, where, mid)
        try:
            nums[m, 0:2] = [_as_int(v) for v in ps]
            nums[m, 2:4] = [_as_int(v) for v in pe]
            nums[m, 4:7] = [_as_float(v) for v in ws]
            nums[m, 7:10] = [_as_float(v) for v in we]
        except ValueError as exc:
            raise where.error(f"lane {lane_id!r} marker {mid!r}: {exc}", mid) from None
        if raw:
            item: list = [mid, ps, pe, ws, we]
            extra = {k: v for k, v in marker.items() if k not in _MARKER_KEYS}
            if extra:
                item.append(extra)
            compact.append(item)
    return compact, nums


def _projection(value: Any, where: _Where) -> Any:
    ok = (isinstance(value, list) and len(value) == 3
          and all(isinstance(row, list) and len(row) == 3 for row in value)
          and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                  for row in value for v in row))
    if not ok:
        raise where.error("projection_matrix must be a 3 x 3 array of finite numbers", "projection_matrix")
    return value


def parse_label(record: Any, *, path: str = "<label>", text: str | None = None, raw: bool = True) -> ParsedLabel:
    """Check and parse one label JSON object (no lane is dropped here; see :func:`record_to_frame`).

    ``text`` (the file's text) only serves to find the line of a bad value for the error message; ``raw=False``
    skips keeping the markers' original values (``LabelLane.markers`` is then empty), for the evaluators.
    """
    where = _Where(path, text)
    if not isinstance(record, dict):
        raise where.error(f"expected a JSON object, got {type(record).__name__}")
    for key in ("projection_matrix", "lanes"):  # read_json reads both; image_name is never used by the original
        if key not in record:
            raise where.error(f"missing key {key!r}")
    if not isinstance(record["lanes"], list):
        raise where.error("'lanes' must be a list", "lanes")
    matrix = _projection(record["projection_matrix"], where)
    lanes = _fast_lanes(record["lanes"], raw)
    if lanes is None:
        lanes = [_parse_lane(lane, i, where, raw) for i, lane in enumerate(record["lanes"])]
    extra = {k: v for k, v in record.items() if k not in _TOP_KEYS}
    return ParsedLabel(record.get("image_name"), matrix, lanes, extra)


def _official_error(where: _Where, exc: DerivationError, lane: LabelLane) -> LaneFormatError:
    needle = lane.markers[exc.marker][0] if exc.marker is not None and lane.markers else lane.lane_id
    reason = f"lane {lane.lane_id!r}: {exc.reason}"
    if exc.original is None:
        return where.error(reason, needle)
    return OfficialToolError(where.path, where.line_of(needle), reason, original=exc.original)


def kept_lanes(label: ParsedLabel, *, path: str = "<label>", text: str | None = None
               ) -> tuple[list[int], list[str], dict[int, str]]:
    """``read_json``'s cleaning: indices of the kept lanes, their renamed ids, and ``{index: reason}`` dropped.

    Raises :class:`OfficialToolError` where ``read_json`` crashes (a lane without markers, a lane id that starts
    with neither ``l`` nor ``r``).
    """
    where = _Where(path, text)
    kept: list[int] = []
    dropped: dict[int, str] = {}
    for i, lane in enumerate(label.lanes):
        try:
            reason = drop_reason(lane.parsed.pixel_start[:, 1])
        except DerivationError as exc:
            raise _official_error(where, exc, lane) from None
        if reason is None:
            kept.append(i)
        else:
            dropped[i] = reason
    try:
        ids = fix_lane_names([label.lanes[i].lane_id for i in kept])
    except DerivationError as exc:
        bad = next(label.lanes[i] for i in kept if label.lanes[i].lane_id[:1] not in ("l", "r"))
        raise _official_error(where, exc, bad) from None
    return kept, ids, dropped


def label_to_frame(label: ParsedLabel, *, label_path: str, split: str | None = None, path: str | None = None,
                   text: str | None = None) -> Frame:
    """Build the frame of a parsed label: the official per-row lanes of the kept lanes, markers in attributes."""
    path = label_path if path is None else path
    where = _Where(path, text)
    kept, ids, dropped = kept_lanes(label, path=path, text=text)
    try:
        all_values = lanes_row_values([label.lanes[i].parsed for i in kept])
    except DerivationError as exc:
        raise _official_error(where, exc, label.lanes[kept[exc.lane or 0]]) from None
    lanes = []
    lane_attrs = []
    for i, lane_id, values in zip(kept, ids, all_values, strict=True):
        lane = label.lanes[i]
        lanes.append(row_values_to_points(values))
        attrs: dict[str, Any] = {"lane_id": lane_id, "source_lane_id": lane.lane_id, "index": i,
                                 "markers": lane.markers}
        if lane.extra:
            attrs["extra"] = lane.extra
        lane_attrs.append(attrs)
    frame_attrs: dict[str, Any] = {}
    split = _split_of(label_path) or split
    if split is not None:
        frame_attrs["split"] = split
    if label.image_name is not None:
        frame_attrs["image_name"] = label.image_name
    frame_attrs["projection_matrix"] = label.raw_projection_matrix
    if dropped:
        frame_attrs["dropped"] = dict(Counter(dropped.values()))
        frame_attrs["dropped_lanes"] = [
            {"index": i, "lane_id": label.lanes[i].lane_id, "reason": reason, "markers": label.lanes[i].markers,
             **({"extra": label.lanes[i].extra} if label.lanes[i].extra else {})}
            for i, reason in dropped.items()
        ]
    if label.extra:
        frame_attrs["llamas_extra"] = label.extra
    return Frame(image_path_for_label(label_path), IMAGE_SIZE, lanes, lane_attrs, frame_attrs)


def record_to_frame(record: Any, *, label_path: str, split: str | None = None, path: str | None = None,
                    text: str | None = None) -> Frame:
    """One label JSON object -> :class:`Frame` (pure).

    Parameters
    ----------
    record:
        The parsed JSON of a label file.
    label_path:
        Where the label lies (its last three components give the image path and, when it is one of
        ``train/valid/test``, the split).
    split:
        Split to record when the path does not show it.
    path, text:
        File name and text used in error messages (default: ``label_path``, no line numbers).
    """
    path = label_path if path is None else path
    return label_to_frame(parse_label(record, path=path, text=text), label_path=label_path, split=split,
                          path=path, text=text)


def _marker_record(item: Sequence[Any]) -> dict[str, Any]:
    mid, ps, pe, ws, we = item[:5]
    rec = {"lane_marker_id": mid, "world_start": dict(zip(_WORLD_KEYS, ws, strict=True)),
           "pixel_start": dict(zip(_PIXEL_KEYS, ps, strict=True)),
           "world_end": dict(zip(_WORLD_KEYS, we, strict=True)), "pixel_end": dict(zip(_PIXEL_KEYS, pe, strict=True))}
    if len(item) > 5:
        rec.update(item[5])
    return rec


def frame_to_record(frame: Frame) -> dict[str, Any]:
    """The label JSON object of a frame read from a LLAMAS label (markers, ids and values as in the file).

    Raises ``ValueError`` for a frame without LLAMAS markers (e.g. a prediction: see :func:`write_predictions`).
    """
    if "projection_matrix" not in frame.attrs or any("markers" not in a for a in frame.lane_attrs):
        raise ValueError(f"frame {frame.image_path!r} carries no LLAMAS markers (it was not read from a LLAMAS "
                         "label), so no label JSON can be written for it")
    entries: list[tuple[int, dict[str, Any]]] = []
    for attrs in frame.lane_attrs:
        entries.append((attrs["index"], {"lane_id": attrs["source_lane_id"],
                                         "markers": [_marker_record(m) for m in attrs["markers"]],
                                         **dict(attrs.get("extra", {}))}))
    for lane in frame.attrs.get("dropped_lanes", ()):
        entries.append((lane["index"], {"lane_id": lane["lane_id"],
                                        "markers": [_marker_record(m) for m in lane["markers"]],
                                        **dict(lane.get("extra", {}))}))
    entries.sort(key=lambda e: e[0])
    rec: dict[str, Any] = {}
    if "image_name" in frame.attrs:
        rec["image_name"] = frame.attrs["image_name"]
    rec["projection_matrix"] = frame.attrs["projection_matrix"]
    rec["lanes"] = [lane for _, lane in entries]
    rec.update(frame.attrs.get("llamas_extra", {}))
    return rec


def label_markers(frame: Frame) -> ParsedLabel:
    """The label of a frame read from LLAMAS, parsed again from its attributes (for the segmentation metric)."""
    return parse_label(frame_to_record(frame), path=frame.image_path)


# ---------------------------------------------------------------------------------------------------------------
# files


def _decode_error(path: str, exc: json.JSONDecodeError) -> LaneFormatError:
    return LaneFormatError(path, exc.lineno, f"invalid or truncated JSON: {exc.msg} at column {exc.colno}")


def read_text(path: str | os.PathLike[str]) -> str:
    """A file's text (UTF-8); a byte that is not UTF-8 raises :class:`LaneFormatError` naming the file and line."""
    from lanebench.textio import read_text as _read_utf8

    return _read_utf8(path)


def load_label(path: str | os.PathLike[str]) -> tuple[Any, str]:
    """The parsed JSON and the text of a label file; bad JSON raises :class:`LaneFormatError` at its line."""
    text = read_text(path)
    try:
        return json.loads(text), text
    except json.JSONDecodeError as exc:
        raise _decode_error(str(path), exc) from None
    except RecursionError:  # e.g. 200,000 nested '[': the parser's recursion limit
        raise LaneFormatError(str(path), None, "JSON nested too deeply", kind="JSON nested too deeply") from None


def read_label(path: str | os.PathLike[str], *, split: str | None = None) -> Frame:
    """Read one label file into a frame (see :func:`record_to_frame`)."""
    record, text = load_label(path)
    return record_to_frame(record, label_path=str(path), split=split, path=str(path), text=text)


def walk_labels(folder: str | os.PathLike[str], *, sort: bool = True) -> list[Path]:
    """Every ``*.json`` below ``folder``, as the official ``helper_scripts.get_files_from_folder`` finds them.

    ``sort=False`` keeps the original's ``os.walk`` order (the file system's directory order), which the
    evaluators use: the images are then summed in the original's order, so float means agree to the last bit
    and the first failing file is the one the original reports.  ``sort=True`` (the converter's default) sorts
    by path, so that an index does not depend on the file system.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"no such label folder: {folder}")
    out = []
    for root, _, files in os.walk(folder):
        out.extend(Path(os.path.abspath(os.path.join(root, f))) for f in files)
    out = [p for p in out if str(p).endswith(".json")]
    return sorted(out) if sort else out


def _list_entries(list_file: Path) -> list[tuple[int, str]]:
    entries = []
    for lineno, line in enumerate(read_text(list_file).splitlines(), start=1):
        tokens = line.split()
        if tokens:
            entries.append((lineno, tokens[0].lstrip("/")))
    return entries


def read_dataset(
    root: str | os.PathLike[str],
    *,
    list_path: str | os.PathLike[str] | None = None,
    split: str | None = None,
    on_error: OnError = "raise",
    log: SkipLog | None = None,
) -> Iterator[Frame]:
    """Stream the frames of a LLAMAS dataset (or of a bare folder of label files).

    Parameters
    ----------
    root:
        Dataset root (with ``labels/<split>/...``), or a folder of label files such as ``labels/valid``.
    list_path:
        A list of images (``/color_images/<split>/<sequence>/<timestamp>_color_rect.png`` per line, further
        columns ignored; relative paths are taken from ``root``).  Each entry's label is
        ``labels/<split>/<sequence>/<timestamp>.json``.  The test labels are not public: when the list's split
        is ``test`` and ``root/labels/test`` does not exist, the frames have no lanes and
        ``attrs["labelled"] = False``.  Any other missing label is an error at the list line.
    split:
        ``train``, ``valid`` (or ``val``) or ``test``: every label below ``root/labels/<split>``.  With neither
        option, every split under ``root/labels`` (train, valid, test, then any other folder), or every ``*.json``
        below ``root`` when it has no ``labels`` folder.
    on_error, log:
        ``"raise"`` (default) raises :class:`LaneFormatError`; ``"skip"`` records it in ``log`` and goes on.
    """
    if list_path is not None and split is not None:
        raise ValueError("give either list_path or split, not both")
    root = Path(root)
    if list_path is not None:
        list_file = Path(list_path) if Path(list_path).is_absolute() else root / list_path
        yield from _read_list(root, list_file, on_error=on_error, log=log)
        return
    if split is not None:
        if split == "val" and not (root / "labels" / "val").is_dir():
            split = "valid"  # LLAMAS names its validation split "valid"
        if split not in SPLITS and not (root / "labels" / split).is_dir():
            raise ValueError(f"unknown LLAMAS split {split!r}; choose one of: {', '.join(SPLITS)} (or a folder "
                             f"of {root / 'labels'})")
        folders = [(root / "labels" / split, split)]
    elif (root / "labels").is_dir():
        names = sorted(p.name for p in (root / "labels").iterdir() if p.is_dir())
        ordered = [s for s in SPLIT_FOLDERS if s in names] + [n for n in names if n not in SPLIT_FOLDERS]
        folders = [(root / "labels" / name, name) for name in ordered]
    else:
        folders = [(root, None)]
    for folder, name in folders:
        for path in walk_labels(folder):
            try:
                yield read_label(path, split=name)
            except LaneFormatError as exc:
                handle(exc, on_error, log)


def _read_list(root: Path, list_file: Path, *, on_error: OnError, log: SkipLog | None) -> Iterator[Frame]:
    for lineno, image in _list_entries(list_file):
        label = label_path_for_image(image)
        path = root / label
        split = _split_of(label)
        try:
            if not path.is_file():
                if split == "test" and not (root / "labels" / "test").is_dir():
                    yield Frame.empty(image_path_for_label(label), IMAGE_SIZE, split="test", labelled=False)
                    continue
                raise LaneFormatError(str(list_file), lineno, f"no label file {label} for this list entry")
            yield read_label(path, split=split)
        except LaneFormatError as exc:
            handle(exc, on_error, log)


def write_dataset(frames: Iterable[Frame], out_root: str | os.PathLike[str]) -> int:
    """Write each frame's label JSON to ``OUT/labels/<split>/<sequence>/<timestamp>.json``; return the count.

    The values are those of the source file (strings stay strings); key order and whitespace may differ.
    """
    out_root = Path(out_root)
    count = 0
    for frame in frames:
        rec = frame_to_record(frame)
        _write_text(out_root, _output_path(out_root, frame, label_path_for_image(frame.image_path)),
                    json.dumps(rec) + "\n")
        count += 1
    return count


def _output_path(out_root: Path, frame: Frame, relative: str) -> Path:
    """``out_root / relative`` for a file named after ``frame``; an image path with an absolute or ``..``
    component is refused (as the CULane writer does), so nothing is written outside ``out_root``."""
    from lanebench.outputs import safe_join

    safe_join(out_root, frame.image_path, source=frame.image_path)  # the image path itself must stay inside
    return safe_join(out_root, relative, source=frame.image_path)


def _write_text(root: Path, path: Path, text: str) -> None:
    # Every output through lanebench.outputs: atomic, never through a link planted below root.
    from lanebench.outputs import make_dirs, write_text

    make_dirs(root, path.parent)
    write_text(path, text)


# ---------------------------------------------------------------------------------------------------------------
# lane-F1 predictions: PRED/<sequence>/<timestamp>.lines.txt


def parse_lines_txt(text: str, *, path: str = "<lines>") -> list[np.ndarray]:
    """The lanes of a ``.lines.txt`` prediction, one per line, as the official ``load_prediction`` reads them.

    Lines are split on whitespace and read with ``float()``; every line is a lane, an empty one included (the
    evaluator later ignores lanes with fewer than 2 points).  An odd number of values (the original fails with
    ``IndexError``), a non-numeric token (``ValueError``) or NaN / infinity raise :class:`LaneFormatError`.

    >>> [lane.tolist() for lane in parse_lines_txt("1 2 3.5 4\\n\\n")]
    [[[1.0, 2.0], [3.5, 4.0]], []]
    """
    lanes = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        tokens = line.split()
        if len(tokens) % 2:
            raise OfficialToolError(path, lineno, f"odd number of values ({len(tokens)}): expected x y pairs",
                                    original="IndexError")
        try:
            values = np.array(list(map(float, tokens)), dtype=np.float64)  # float(), as the original
        except ValueError:
            bad = next(t for t in tokens if not _is_float(t))
            raise OfficialToolError(path, lineno, f"not a number: {bad!r}", original="ValueError") from None
        if not np.isfinite(values).all():
            raise LaneFormatError(path, lineno, "NaN or infinite coordinate")
        lanes.append(values.reshape(-1, 2))
    return lanes


def _is_float(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def read_lines_txt(path: str | os.PathLike[str]) -> list[np.ndarray]:
    """Read a ``.lines.txt`` file with Python's universal newlines (as ``readlines()`` in the original)."""
    return parse_lines_txt(read_text(path), path=str(path))


def read_lines_txts(paths: Sequence[str | os.PathLike[str]], *, jit: bool | None = None
                    ) -> list[list[np.ndarray] | None]:
    """:func:`read_lines_txt` of many files at once where that is sure to give the same lanes, else ``None``.

    The plain files (decimal numbers, spaces or tabs, ``\\n`` line ends, an even count on every line: what
    detectors write) are parsed together by the numba kernel :func:`lanebench.decimal_lines_jit.parse_files`
    (``strict``: ``float()`` on each token of ``splitlines()``); a file it leaves (another character, a number
    ``float`` and its exact fast path might disagree on, an odd count), one that cannot be read, and every file
    when numba is absent or ``jit`` is ``False`` (or ``LANEBENCH_JIT=0``) is ``None``: read it with
    :func:`read_lines_txt`, which also raises its errors.
    """
    from lanebench.decimal_lines import decimal_kernel, parse_decimal_files

    kernel = decimal_kernel(jit)
    if kernel is None:
        return [None] * len(paths)
    data: list[bytes | None] = []
    for path in paths:
        try:
            with open(path, "rb") as fh:
                data.append(fh.read())
        except OSError:
            data.append(None)
    return parse_decimal_files(kernel, data, strict=True)


def _format_number(value: float) -> str:
    text = repr(float(value))
    return text[:-2] if text.endswith(".0") else text


def format_lines_txt(lanes: Iterable[np.ndarray]) -> str:
    """The text of a ``.lines.txt`` file: ``x y x y ...`` per lane, shortest round-trip numbers.

    >>> format_lines_txt([np.array([[1.5, 300.0], [2.0, 301.0]]), np.empty((0, 2))])
    '1.5 300 2 301\\n\\n'
    """
    return "".join(" ".join(_format_number(v) for v in np.asarray(lane).reshape(-1)) + "\n" for lane in lanes)


def prediction_lanes(frame: Frame) -> list[np.ndarray]:
    """The lanes of ``frame`` that can be predictions for the official lane F1, in order.

    A lane whose ``lane_attrs["lane_id"]`` is not one of ``l1, l0, r0, r1`` is left out, and so is a lane followed
    by another one with the same id: the official ground truth holds only these four ids
    (``get_horizontal_values_for_four_lanes``), one lane each (the last one of an id, as
    :func:`lanebench.evaluators.llamas_f1.gt_polylines`), so such a lane of a label could only be a false positive.
    Lanes without a ``lane_id`` (a detector's output) are all kept.

    >>> f = Frame("color_images/valid/s/1_color_rect.png", (717, 1276), [[(1, 700), (2, 716)]] * 4,
    ...           lane_attrs=[{"lane_id": "l0"}, {"lane_id": "l2"}, {}, {"lane_id": "r0"}])
    >>> len(prediction_lanes(f)), len(prediction_lanes(Frame(f.image_path, f.image_size, f.lanes)))
    (3, 4)
    """
    ids = [attrs.get("lane_id") for attrs in frame.lane_attrs]
    last = {lane_id: k for k, lane_id in enumerate(ids) if lane_id is not None}
    return [lane for k, (lane, lane_id) in enumerate(zip(frame.lanes, ids, strict=True))
            if lane_id is None or (lane_id in FOUR_LANES and last[lane_id] == k)]


def write_predictions(frames: Iterable[Frame], pred_dir: str | os.PathLike[str], *, all_lanes: bool = False) -> int:
    """Write ``PRED/<sequence>/<timestamp>.lines.txt`` per frame, the layout the official lane F1 reads.

    The lanes written are :func:`prediction_lanes` (a label's lanes other than ``l1, l0, r0, r1`` are left out, so
    that ground truth written as predictions scores F1 = 1), in order; ``all_lanes=True`` writes every lane of the
    frame as it is.  Returns the number of files written.
    """
    pred_dir = Path(pred_dir)
    count = 0
    for frame in frames:
        lanes = frame.lanes if all_lanes else prediction_lanes(frame)
        _write_text(pred_dir, _output_path(pred_dir, frame, frame_key(frame) + ".lines.txt"),
                    format_lines_txt(lanes))
        count += 1
    return count


def read_predictions(pred_dir: str | os.PathLike[str], *, split: str = "valid", on_error: OnError = "raise",
                     log: SkipLog | None = None) -> Iterator[Frame]:
    """Stream the frames of a lane-F1 prediction folder (every ``<sequence>/<timestamp>.lines.txt``).

    ``split`` only serves to build ``image_path`` (the evaluators pair frames by :func:`label_key`).
    """
    pred_dir = Path(pred_dir)
    if not pred_dir.is_dir():
        raise FileNotFoundError(f"no such prediction folder: {pred_dir}")
    files = sorted(p for p in pred_dir.rglob("*.lines.txt") if p.is_file())
    for path in files:
        try:
            lanes = read_lines_txt(path)
        except LaneFormatError as exc:
            handle(exc, on_error, log)
            continue
        image = f"color_images/{split}/{label_key(path)}_color_rect.png"
        yield Frame(image, IMAGE_SIZE, lanes, attrs={"split": split})


# ---------------------------------------------------------------------------------------------------------------
# lane-regression predictions: {"<sequence>/<timestamp>.json": {"l1": [...], ...}}


def regression_record(frame: Frame, *, rows: int = 417, fill: float = -1.0) -> dict[str, list[float]]:
    """The ``{l1, l0, r0, r1}`` row values of a frame's lanes, as the lane-regression submission holds them.

    ``rows`` is 417 (rows 300..716) or 717 (all rows).  A lane is found by ``lane_attrs["lane_id"]``; its x at
    each row is interpolated linearly between its points (sorted by y) and ``fill`` outside them.  A lane that
    is absent gets ``fill`` everywhere.  Note that the official script compares -1 as a number, and accepts NaN
    only where the label has no value.

    >>> f = Frame("color_images/valid/s/1_color_rect.png", (717, 1276), [[(10, 700), (20, 716)]],
    ...           lane_attrs=[{"lane_id": "l0"}])
    >>> rec = regression_record(f)
    >>> rec["l0"][-3:], rec["l1"][0], len(rec["r1"])
    ([18.75, 19.375, 20.0], -1.0, 417)
    """
    if rows not in (417, 717):
        raise ValueError("rows must be 417 (rows 300..716) or 717 (all rows)")
    ys = np.arange(IMAGE_HEIGHT - rows, IMAGE_HEIGHT, dtype=np.float64)
    out = {name: [fill] * rows for name in FOUR_LANES}
    for lane, attrs in zip(frame.lanes, frame.lane_attrs, strict=True):
        name = attrs.get("lane_id")
        if name not in out or len(lane) == 0:
            continue
        order = np.argsort(lane[:, 1], kind="stable")
        y, x = lane[order, 1], lane[order, 0]
        vals = np.interp(ys, y, x)
        vals[(ys < y[0]) | (ys > y[-1])] = fill
        out[name] = vals.tolist()
    return out


def write_regression_json(frames: Iterable[Frame], path: str | os.PathLike[str], *, rows: int = 417,
                          fill: float = -1.0) -> int:
    """Write the lane-regression submission JSON for ``frames`` (see :func:`regression_record`); return the count."""
    sub = {frame_key(f) + ".json": regression_record(f, rows=rows, fill=fill) for f in frames}
    path = Path(path)
    _write_text(path.parent, path, json.dumps(sub) + "\n")
    return len(sub)


def read_regression_json(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The submission of ``lane_regression/evaluate.py``, checked to be a JSON object of objects.

    Values are returned as parsed (lists of numbers, ``NaN`` included); the evaluator applies the official
    length and NaN rules.
    """
    path = str(path)
    if not path.endswith(".json"):
        raise OfficialToolError(path, None, "the submission must be a .json file", original="AssertionError")
    try:
        data = json.loads(read_text(path))
    except json.JSONDecodeError as exc:
        raise _decode_error(path, exc) from None
    except RecursionError:
        raise LaneFormatError(path, None, "JSON nested too deeply", kind="JSON nested too deeply") from None
    if not isinstance(data, dict) or not all(isinstance(v, dict) for v in data.values()):
        raise LaneFormatError(path, None, "expected {\"<sequence>/<timestamp>.json\": {\"l1\": [...], ...}, ...}")
    return data


#: The ``lanebench export`` options the LLAMAS export takes.
EXPORT_OPTIONS: tuple[str, ...] = ("row_step", "min_points")


def export_dataset(frames: Iterable[Frame], out_root: str | os.PathLike[str], **options: Any) -> Any:
    """``lanebench export --to llamas``: see :mod:`lanebench.converters.llamas_export` (imported on use)."""
    from lanebench.converters.llamas_export import export_dataset as export

    return export(frames, out_root, **options)


# ---------------------------------------------------------------------------------------------------------------
# benchmark hooks (docs/architecture.md, "Adding a benchmark, step by step")


def write_prediction_files(frames: Iterable[Frame], out: str | os.PathLike[str], *,
                           gt_frames: Iterable[Frame] | None = None) -> Path:
    """Prediction frames as ``OUT/<sequence>/<timestamp>.lines.txt`` (what ``lanebench evaluate llamas --pred``
    reads; the lanes of :func:`prediction_lanes`, so frames read from labels score F1 = 1); returns the folder.
    ``gt_frames`` is not needed."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_predictions(frames, out)
    return out


def read_image_list(path: str | os.PathLike[str]) -> list[Frame]:
    """The images of a list file (one image path per line, relative to the root) as frames without lanes."""
    rows = [r.strip().lstrip("/") for r in read_text(path).splitlines()]  # bad bytes: LaneFormatError at the line
    return [Frame.empty(r, IMAGE_SIZE) for r in rows if r]


#: How :mod:`lanebench.masks` draws a LLAMAS frame's lanes: one x per image row, row to row
#: (``create_interp_segmentation_label``).
LANEAF_DRAWING = "rows"


def laneaf_lane_ids(frame: Frame) -> list[int]:
    """LaneAF instance ids of a LLAMAS frame (the ``"llamas"`` label style): 1..4 for ``lane_id`` l1, l0, r0, r1,
    0 (background) for the others."""
    from lanebench.masks import LLAMAS_LANE_IDS

    return [LLAMAS_LANE_IDS.get(str(a.get("lane_id")), 0) for a in frame.lane_attrs]
