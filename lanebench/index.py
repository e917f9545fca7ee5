"""The annotation index: a versioned JSON Lines file of :class:`~lanebench.frame.Frame` records.

Line 1 is a header record, every further line one frame (see ``docs/index-format.md``)::

    {"lanebench_index": 1, "dataset": "culane", "split": "test", "converter_version": "1", "source_root": "..."}
    {"image": "driver_37_30frame/05181432_0203.MP4/00000.jpg", "size": [590, 1640],
     "lanes": [{"points": [[x, y], ...], "attrs": {"slot": 0}}], "attrs": {"category": "normal"}}

Floats are written with Python's shortest round-trip repr, so a write followed by a read gives back the same
numbers exactly.  Reading streams: a million-frame index is never held in memory by :func:`iter_index`.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from lanebench.errors import LaneFormatError, SkipLog, handle
from lanebench.frame import Frame
from lanebench.textio import iter_lines, loads_json

__all__ = ["SCHEMA_VERSION", "IndexHeader", "frame_from_record", "frame_to_record", "iter_index", "read_header",
           "read_index", "unique_frames", "write_index"]

SCHEMA_VERSION = 1


@dataclass(frozen=True)
class IndexHeader:
    """The first record of an index file.

    >>> IndexHeader("culane", "test", "1", "/data/CULane").to_record()["lanebench_index"]
    1
    """

    dataset: str
    split: str | None
    converter_version: str
    source_root: str | None
    schema_version: int = SCHEMA_VERSION

    def to_record(self) -> dict[str, Any]:
        """The header as the JSON object written on line 1."""
        rec = asdict(self)
        return {"lanebench_index": rec.pop("schema_version"), **rec}


def frame_to_record(frame: Frame) -> dict[str, Any]:
    """A frame as the JSON-serialisable record of one index line."""
    lanes = []
    for pts, attrs in zip(frame.lanes, frame.lane_attrs, strict=True):
        lane: dict[str, Any] = {"points": pts.tolist()}
        if attrs:
            lane["attrs"] = dict(attrs)
        lanes.append(lane)
    rec: dict[str, Any] = {"image": frame.image_path, "size": list(frame.image_size), "lanes": lanes}
    if frame.attrs:
        rec["attrs"] = dict(frame.attrs)
    return rec


def frame_from_record(rec: Any, *, path: str = "<record>", line: int | None = None) -> Frame:
    """Build a frame from an index record; a bad record raises :class:`LaneFormatError` at ``path:line``."""
    if not isinstance(rec, dict):
        raise LaneFormatError(path, line, f"expected a JSON object, got {type(rec).__name__}")
    for key in ("image", "size", "lanes"):
        if key not in rec:
            raise LaneFormatError(path, line, f"missing key {key!r}")
    try:
        lanes = [lane["points"] for lane in rec["lanes"]]
        lane_attrs = [lane.get("attrs", {}) for lane in rec["lanes"]]
        return Frame(rec["image"], tuple(rec["size"]), lanes, lane_attrs, rec.get("attrs", {}))
    except (TypeError, KeyError, ValueError, AttributeError) as exc:
        raise LaneFormatError(path, line, f"bad frame record: {exc}") from exc


def write_index(path: str | os.PathLike[str], header: IndexHeader, frames: Iterable[Frame]) -> int:
    """Write an index file atomically and return the number of frames written.

    Through :func:`lanebench.outputs.open_output`: a failed conversion (bad input, disk full) leaves neither a
    partial index nor a temporary file, and a link at ``path`` is replaced, not written through.
    """
    from lanebench.outputs import open_output

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    count = 0
    with open_output(path, "w", encoding="utf-8") as fh:
        fh.write(json.dumps(header.to_record(), separators=(",", ":")) + "\n")
        for frame in frames:
            fh.write(json.dumps(frame_to_record(frame), separators=(",", ":"), allow_nan=False) + "\n")
            count += 1
    return count


def _parse_header(text: str, path: str) -> IndexHeader:
    try:
        rec = json.loads(text)
    except json.JSONDecodeError as exc:
        raise LaneFormatError(path, 1, f"header is not valid JSON: {exc.msg}") from exc
    except RecursionError:
        raise LaneFormatError(path, 1, "header is JSON nested too deeply") from None
    if not isinstance(rec, dict) or "lanebench_index" not in rec:
        raise LaneFormatError(path, 1, "not a lanebench index (line 1 lacks the 'lanebench_index' header)")
    version = rec["lanebench_index"]
    if version != SCHEMA_VERSION:
        raise LaneFormatError(path, 1, f"index schema version {version!r} is not supported "
                                       f"(this lanebench reads version {SCHEMA_VERSION})")
    try:
        return IndexHeader(rec["dataset"], rec.get("split"), str(rec["converter_version"]),
                           rec.get("source_root"), version)
    except KeyError as exc:
        raise LaneFormatError(path, 1, f"header lacks key {exc.args[0]!r}") from exc


def read_header(path: str | os.PathLike[str]) -> IndexHeader:
    """Read only the header of an index file."""
    first = next((text for _, text in iter_lines(path)), "")
    if not first.strip():
        raise LaneFormatError(str(path), 1, "empty file: an index starts with a header line")
    return _parse_header(first, str(path))


def iter_index(path: str | os.PathLike[str]) -> Iterator[Frame]:
    """Stream the frames of an index file (the header is checked, then skipped)."""
    spath = str(path)
    lines = iter_lines(path)  # a byte that is not UTF-8: an error at its line
    first = next(lines, (1, ""))[1]
    if not first.strip():
        raise LaneFormatError(spath, 1, "empty file: an index starts with a header line")
    _parse_header(first, spath)
    for lineno, text in lines:
        if not text.strip():
            continue
        yield frame_from_record(loads_json(text, path=spath, line=lineno), path=spath, line=lineno)


def read_index(path: str | os.PathLike[str]) -> tuple[IndexHeader, list[Frame]]:
    """Read a whole index file: its header and all frames."""
    return read_header(path), list(iter_index(path))


def unique_frames(frames: Iterable[Frame], root: str | os.PathLike[str], *,
                  list_path: str | os.PathLike[str] | None = None, on_error: str = "raise",
                  log: SkipLog | None = None) -> Iterator[Frame]:
    """``frames`` with a second frame of an image already seen refused (``on_error="raise"``) or skipped and
    recorded in ``log`` (``"skip"``): an index holds each image once (the evaluators pair frames by image).
    ``lanebench convert`` and :func:`lanebench.read` both apply it to what a converter read from ``root`` (and
    ``list_path``, relative to it); the error names the frame's ``label_file`` below ``root``, else the list or
    the root.

    >>> frames = [Frame("a.jpg", (2, 2)), Frame("a.jpg", (2, 2))]
    >>> list(unique_frames(frames, "data", list_path="list.txt"))  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    lanebench.errors.LaneFormatError: data/list.txt: image 'a.jpg' appears a second time (the first frame is kept ...
    """
    source = str(Path(root, list_path)) if list_path else str(root)
    seen: set[str] = set()
    for frame in frames:
        if frame.image_path in seen:
            label_file = frame.attrs.get("label_file")
            where = str(Path(root, label_file)) if label_file else source
            handle(LaneFormatError(where, None, f"image {frame.image_path!r} appears a second time (the first frame "
                                   "is kept with --on-error skip)", kind="image listed twice"),
                   on_error, log)  # type: ignore[arg-type]
            continue
        seen.add(frame.image_path)
        yield frame
