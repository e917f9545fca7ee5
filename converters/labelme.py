"""labelme annotations (one JSON file per image) -> :class:`~lanebench.frame.Frame`.

labelme (wkentaro/labelme) saves, next to or below the images, one JSON file per image::

    {"version": "5.4.1", "flags": {}, "imagePath": "../images/0001.jpg", "imageData": null,
     "imageHeight": 720, "imageWidth": 1280,
     "shapes": [{"label": "lane", "points": [[x, y], ...], "group_id": null, "description": "",
                 "shape_type": "linestrip", "flags": {}}, ...]}

Reading rules:

* every ``*.json`` below ``--root`` (sorted by path) is one frame; ``imagePath`` is relative to the JSON file's
  folder (labelme writes it so; Windows back slashes are read as slashes) and becomes ``image_path`` relative to
  ``--root``.  An ``imagePath`` that leaves ``--root`` is an error (the index stores paths relative to the root).
  ``imageData`` (the embedded image) is not read;
* ``imageHeight`` / ``imageWidth`` give ``image_size``: images of any size;
* a shape of type ``linestrip`` or ``line`` is a lane, and so is a ``polygon`` (and a shape with no
  ``shape_type``, which old labelme versions wrote for polygons), read as the polyline of its points in order,
  not closed; points are kept in the order drawn (bottom-up or top-down), a 1-point polyline included (exports
  leave such lanes out and say so).  Other shapes (``rectangle``, ``circle``, ``point``, ``points``, ``mask``)
  are not lanes: they are counted in ``attrs["dropped"]`` (which ``lanebench info`` prints), never silently lost;
* lanes keep the file's order; each lane's attributes are ``label``, ``shape_type``, ``index`` (its position in
  ``shapes``) and, when present and not empty, ``group_id``, ``description`` and ``flags``; the image-level
  ``flags`` go to ``attrs["flags"]``;
* a file below ``ROOT/train``, ``ROOT/val`` or ``ROOT/test`` gets that ``split``; ``split=NAME`` reads only
  ``ROOT/NAME`` (any folder name);
* malformed input raises :class:`~lanebench.errors.LaneFormatError`: invalid JSON at ``file:line``, a bad shape
  at the line of its ``"points"`` key (or the file when it cannot be found), a missing key naming the file.

Examples
--------
>>> rec = {"imagePath": "0001.jpg", "imageHeight": 480, "imageWidth": 640, "shapes": [
...     {"label": "lane", "points": [[100, 470], [200, 300]], "shape_type": "linestrip", "group_id": None},
...     {"label": "car", "points": [[1, 1], [5, 5]], "shape_type": "rectangle"}]}
>>> f = record_to_frame(rec, json_path="cam0/0001.json")
>>> f.image_path, f.image_size, f.lanes[0].tolist(), f.lane_attrs[0]["label"], dict(f.attrs["dropped"])
('cam0/0001.jpg', (480, 640), [[100.0, 470.0], [200.0, 300.0]], 'lane', {"labelme shape 'rectangle'": 1})
"""

from __future__ import annotations

import json
import math
import os
import posixpath
from collections import Counter
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from lanebench.errors import LaneFormatError, OnError, SkipLog, handle
from lanebench.frame import Frame
from lanebench.textio import iter_lines, loads_json, read_text

__all__ = ["DATASET", "EXPORT_OPTIONS", "LANE_SHAPES", "SPLITS", "VERSION", "export_dataset", "frame_to_record",
           "read_dataset", "read_file", "record_to_frame", "write_dataset"]

DATASET = "labelme"
#: Bumped whenever the frames this converter produces change.
VERSION = "1"
#: Folder names below the root that give their files a split; ``split=`` also takes any other folder name.
SPLITS: tuple[str, ...] = ("train", "val", "test")
#: ``lanebench convert`` without ``--split`` or ``--list`` reads everything.
SPLIT_OPTIONAL = True
#: Shape types read as lanes (``None``: old labelme's polygon).
LANE_SHAPES: tuple[str | None, ...] = ("linestrip", "line", "polygon", None)


def _line_of(text: str | None, needle: str, occurrence: int) -> int | None:
    """1-based line of the ``occurrence``-th (0-based) ``needle`` in ``text``, or None."""
    if text is None:
        return None
    pos = -1
    for _ in range(occurrence + 1):
        pos = text.find(needle, pos + 1)
        if pos < 0:
            return None
    return text.count("\n", 0, pos) + 1


def _size(rec: dict, key: str, path: str) -> int:
    value = rec.get(key)
    if value is None:
        raise LaneFormatError(path, None, f"missing key {key!r} (labelme writes imageHeight and imageWidth)",
                              kind=f"missing {key}")
    if (isinstance(value, bool) or not isinstance(value, (int, float))
            or (isinstance(value, float) and not math.isfinite(value)) or value != int(value) or value <= 0):
        raise LaneFormatError(path, None, f"{key} must be a positive integer, got {value!r}")
    return int(value)


def _points(shape: dict, k: int, path: str, text: str | None) -> list[list[float]]:
    pts = shape.get("points")
    line = _line_of(text, '"points"', k)
    if not isinstance(pts, list) or not pts:
        raise LaneFormatError(path, line, f"shape {k} ({shape.get('label')!r}): points must be a non-empty list "
                                          "of [x, y]")
    out = []
    for j, p in enumerate(pts):
        if (not isinstance(p, list) or len(p) != 2
                or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in p)):
            raise LaneFormatError(path, line, f"shape {k} ({shape.get('label')!r}) point {j}: expected [x, y] "
                                              f"numbers, got {p!r}")
        if not all(math.isfinite(v) for v in p):
            raise LaneFormatError(path, line, f"shape {k} ({shape.get('label')!r}) point {j}: not finite: {p!r}")
        out.append([float(p[0]), float(p[1])])
    return out


def _image_path(image: Any, json_path: str, path: str) -> str:
    if not isinstance(image, str) or not image.strip():
        raise LaneFormatError(path, None, f"imagePath must be a non-empty string, got {image!r}",
                              kind="bad imagePath")
    rel = posixpath.normpath(posixpath.join(posixpath.dirname(json_path), image.replace("\\", "/")))
    if rel.startswith("../") or rel == ".." or rel.startswith("/"):
        raise LaneFormatError(path, None, f"imagePath {image!r} lies outside the root folder (image paths are "
                                          "stored relative to --root: choose a root that holds the images)",
                              kind="imagePath outside the root")
    return rel


def record_to_frame(record: Any, *, json_path: str, path: str | None = None, text: str | None = None,
                    split: str | None = None) -> Frame:
    """One labelme JSON object -> :class:`Frame` (pure).

    Parameters
    ----------
    record:
        The parsed JSON.
    json_path:
        The JSON file's path relative to the dataset root (``imagePath`` is relative to its folder).
    path, text:
        File name and text for error messages (``text`` lets errors name the line of the bad shape).
    split:
        ``attrs["split"]`` when given.
    """
    path = json_path if path is None else path
    if not isinstance(record, dict):
        raise LaneFormatError(path, None, f"expected a labelme JSON object, got {type(record).__name__}")
    shapes = record.get("shapes")
    if not isinstance(shapes, list):
        raise LaneFormatError(path, None, "missing or malformed 'shapes' (a list of labelme shapes)",
                              kind="no shapes list")
    image = _image_path(record.get("imagePath"), json_path, path)
    size = (_size(record, "imageHeight", path), _size(record, "imageWidth", path))
    lanes: list[list[list[float]]] = []
    lane_attrs: list[dict[str, Any]] = []
    dropped: Counter = Counter()
    for k, shape in enumerate(shapes):
        if not isinstance(shape, dict):
            raise LaneFormatError(path, None, f"shape {k} is not a JSON object")
        kind = shape.get("shape_type")
        if kind not in LANE_SHAPES:
            dropped[f"labelme shape {kind!r}"] += 1
            continue
        pts = _points(shape, k, path, text)
        attrs: dict[str, Any] = {"label": shape.get("label"), "shape_type": kind or "polygon", "index": k}
        for key in ("group_id", "description", "flags"):
            if shape.get(key) not in (None, "", {}):
                attrs[key] = shape[key]
        lanes.append(pts)
        lane_attrs.append(attrs)
    fattrs: dict[str, Any] = {"label_file": json_path}
    if split is not None:
        fattrs["split"] = split
    if record.get("flags"):
        fattrs["flags"] = record["flags"]
    if dropped:
        fattrs["dropped"] = dict(dropped)
    try:
        return Frame(image, size, lanes, lane_attrs, fattrs)
    except ValueError as exc:
        raise LaneFormatError(path, None, str(exc)) from exc


def read_file(path: str | os.PathLike[str], *, root: str | os.PathLike[str], split: str | None = None) -> Frame:
    """Read one labelme JSON file below ``root``."""
    spath = str(path)
    text = read_text(path)  # a byte that is not UTF-8: LaneFormatError naming file and line
    rec = loads_json(text, path=spath, line=None)  # malformed or nested too deeply: file and line
    rel = Path(os.path.relpath(Path(path).resolve(), Path(root).resolve())).as_posix()
    return record_to_frame(rec, json_path=rel, path=spath, text=text, split=split)


def _files(folder: Path) -> list[Path]:
    if not folder.is_dir():
        raise FileNotFoundError(f"no such folder: {folder}")
    return sorted(p for p in folder.rglob("*.json") if p.is_file())


def read_dataset(
    root: str | os.PathLike[str],
    *,
    list_path: str | os.PathLike[str] | None = None,
    split: str | None = None,
    on_error: OnError = "raise",
    log: SkipLog | None = None,
) -> Iterator[Frame]:
    """Stream the frames of the labelme files below ``root`` (sorted by path).

    Parameters
    ----------
    root:
        The dataset root: image paths are stored relative to it.
    list_path:
        A text file naming one labelme JSON per line (relative paths from ``root``), instead of every file.
    split:
        Read only ``ROOT/<split>`` and give its frames that split.  Without it, files below ``ROOT/train``,
        ``ROOT/val`` and ``ROOT/test`` get that split, others none.
    on_error, log:
        ``"raise"`` (default) or ``"skip"`` bad files, recording them in ``log``.
    """
    root = Path(root)
    if list_path is not None and split is not None:
        raise ValueError("give list_path or split, not both")
    if list_path is not None:
        lp = Path(list_path) if Path(list_path).is_absolute() else root / list_path
        names = [(i, line.strip()) for i, line in iter_lines(lp) if line.strip()]
        items: list[tuple[Path, str | None, tuple[str, int] | None]] = [
            (root / name, None, (str(lp), i)) for i, name in names]
    elif split is not None:
        items = [(p, split, None) for p in _files(root / split)]
    else:
        items = []
        for p in _files(root):
            first = p.relative_to(root).parts[0]
            items.append((p, first if first in SPLITS and len(p.relative_to(root).parts) > 1 else None, None))
    for file, file_split, listed in items:
        try:
            if not file.is_file():
                where = listed or (str(file), None)
                raise LaneFormatError(where[0], where[1], f"labelme file {file} not found",
                                      kind="labelme file not found")
            yield read_file(file, root=root, split=file_split)
        except LaneFormatError as exc:
            handle(exc, on_error, log)


def frame_to_record(frame: Frame, *, json_path: str | None = None) -> dict[str, Any]:
    """A labelme JSON object for a frame: every lane a ``linestrip`` (its ``label`` attribute, else ``lane``).

    ``json_path`` (default: the image path with ``.json``) is where the file will lie relative to the root, so
    that ``imagePath`` can be written relative to its folder as labelme does.

    >>> rec = frame_to_record(Frame("a/1.jpg", (4, 6), [[(1, 3), (2, 0)]]))
    >>> rec["imagePath"], rec["shapes"][0]["shape_type"], rec["shapes"][0]["points"]
    ('1.jpg', 'linestrip', [[1.0, 3.0], [2.0, 0.0]])
    """
    json_path = json_path or posixpath.splitext(frame.image_path)[0] + ".json"
    shapes = []
    for lane, attrs in zip(frame.lanes, frame.lane_attrs, strict=True):
        shape: dict[str, Any] = {"label": attrs.get("label", "lane"), "points": lane.tolist(),
                                 "group_id": attrs.get("group_id"), "description": attrs.get("description", ""),
                                 "shape_type": "linestrip", "flags": dict(attrs.get("flags", {}))}
        shapes.append(shape)
    return {"version": "5.4.1", "flags": dict(frame.attrs.get("flags", {})), "shapes": shapes,
            "imagePath": posixpath.relpath(frame.image_path, posixpath.dirname(json_path) or "."),
            "imageData": None, "imageHeight": frame.image_size[0], "imageWidth": frame.image_size[1]}


def write_dataset(frames: Iterable[Frame], out_root: str | os.PathLike[str]) -> int:
    """Write one labelme JSON per frame beside its image path (``a/1.jpg`` -> ``OUT/a/1.json``); returns the count.

    Every lane becomes a ``linestrip``; ``read_dataset(OUT)`` gives the same lanes back (other shapes a frame
    was read with are not kept).
    """
    from lanebench.outputs import make_dirs, safe_join, write_text

    out_root = Path(out_root)
    count = 0
    for frame in frames:
        rel = posixpath.splitext(frame.image_path)[0] + ".json"
        dst = safe_join(out_root, rel)
        make_dirs(out_root, dst.parent)
        write_text(dst, json.dumps(frame_to_record(frame, json_path=rel), indent=2) + "\n")
        count += 1
    return count


#: The ``lanebench export`` options this export takes (none: labelme keeps every point as it is).
EXPORT_OPTIONS: tuple[str, ...] = ()


def export_dataset(frames: Iterable[Frame], out_root: str | os.PathLike[str]) -> Any:
    """``lanebench export --to labelme``: one labelme JSON per frame (:func:`write_dataset`), lanes unchanged, so
    a converted benchmark can be corrected in labelme.  Returns an :class:`lanebench.export.ExportReport`."""
    from lanebench.export import ExportReport

    report = ExportReport(DATASET, str(out_root))

    def counted() -> Iterator[Frame]:
        for frame in frames:
            report.frames += 1
            report.lanes += frame.num_lanes
            yield frame

    write_dataset(counted(), out_root)
    report.files = ["<image stem>.json"]
    return report
