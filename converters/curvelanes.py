"""CurveLanes: list files and ``.lines.json`` labels <-> :class:`~lanebench.frame.Frame`.

The native layout (``ROOT`` is the dataset root, SoulmateB/CurveLanes)::

    ROOT/train/train.txt, ROOT/valid/valid.txt, ROOT/test/test.txt     images/<name>.jpg   (one per line)
    ROOT/<split>/images/<name>.jpg                                      2560x1440, 1570x660 or 1280x720
    ROOT/<split>/labels/<name>.lines.json                               {"Lines": [[{"x": "2079.41", "y": "1439.0"},
                                                                                     ...], ...]}

A label holds any number of lanes (CurveLanes has up to about ten per image), each a list of points whose ``x``
and ``y`` are strings (as in the dataset) or JSON numbers, in original image pixels.

Frame contents:

* ``image_path``: ``<split>/images/<name>.jpg`` (the list row below its split folder); ``image_size`` ``(H, W)``
  from the JPEG header (the SOF segment, nothing decoded: :mod:`.curvelanes_sizes`), or from an image-size file
  ``{name: [w, h]}`` (``image_sizes=``; ``ROOT/image_sizes.json`` is used when it exists and the image does not);
* lanes in the file's order and point order, empty lanes included (``N = 0``);
* ``attrs``: ``split``; ``values: "number"`` when the file stores numbers rather than strings; ``extra`` for
  top-level keys besides ``Lines``; ``json_style`` when the file was not written compactly (see below);
  ``labelled: False`` for test frames without labels (the public test split has none);
* ``lane_attrs[i]["raw"]``: only for a lane whose points the writer would not give back byte for byte (a string
  such as ``"700"`` that Python writes as ``700.0``, an integer JSON number, a point with other keys or another
  key order): the points exactly as in the file.

Reading rules: a value must be a decimal number (``"700,0"``, ``"nan"``, ``""``, ``true`` are errors), a point
an object with ``x`` and ``y``; a label that is not JSON, a missing ``Lines`` key, a missing label or image, or
an image listed twice raise :class:`~lanebench.errors.LaneFormatError` with the file and (for JSON errors and
list rows) the line.  The evaluators read labels with their originals' own, looser rules
(:mod:`lanebench.evaluators.curvelanes_io`).

``write_dataset`` writes labels compactly (``json.dumps(..., separators=(",", ":"))``, the layout of the
dataset's generator and of the fixtures) unless a frame says otherwise, so reading and writing gives back every
label byte for byte.

Examples
--------
>>> frame = record_to_frame({"Lines": [[{"x": "10.5", "y": "1439.0"}, {"x": "12.25", "y": "1300.0"}], []]},
...                         image_path="valid/images/a.jpg", image_size=(1440, 2560))
>>> frame.lanes[0].tolist(), frame.lanes[1].shape
([[10.5, 1439.0], [12.25, 1300.0]], (0, 2))
>>> format_lines_json(frame_to_record(frame))
'{"Lines":[[{"x":"10.5","y":"1439.0"},{"x":"12.25","y":"1300.0"}],[]]}'
"""

from __future__ import annotations

import json
import math
import os
import posixpath
import re
from collections import defaultdict
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from lanebench.converters.curvelanes_sizes import SizeLookup, read_image_sizes, write_image_sizes
from lanebench.converters.curvelanes_sizes import image_size as _image_size
from lanebench.errors import LaneFormatError, OnError, SkipLog, handle
from lanebench.frame import Frame
from lanebench.textio import read_text

__all__ = [
    "DATASET", "IMAGE_SIZES", "IMAGE_SIZES_FILE", "SPLITS", "SPLIT_LISTS", "VERSION", "format_lines_json",
    "frame_to_record", "image_name", "label_path_for", "laneaf_lanes", "laneaf_prediction", "parse_lines_json",
    "parse_list", "read_dataset", "read_image_list", "record_to_frame", "write_dataset", "write_prediction_files",
    "write_predictions",
]

DATASET = "curvelanes"
VERSION = "1"

#: The three CurveLanes image sizes ``(H, W)`` (CondLaneNet's dataset accepts only these).
IMAGE_SIZES: tuple[tuple[int, int], ...] = ((1440, 2560), (660, 1570), (720, 1280))
#: Split -> its list file relative to the root; the list rows are relative to the split folder.
SPLIT_LISTS: Mapping[str, str] = {"train": "train/train.txt", "valid": "valid/valid.txt", "test": "test/test.txt"}
#: Every split name ``read_dataset(split=...)`` accepts (``val`` is taken for ``valid``).
SPLITS: tuple[str, ...] = tuple(SPLIT_LISTS)
_ALIASES = {"val": "valid"}
#: ``read_dataset`` keywords ``lanebench convert`` may pass (argparse dests).
READ_OPTIONS: tuple[str, ...] = ("image_sizes",)
#: The image-size file ``write_dataset`` writes beside the splits (images are not copied).
IMAGE_SIZES_FILE = "image_sizes.json"

_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?", re.ASCII)
_COMPACT = (",", ":")


# ---------------------------------------------------------------------------------------------------------------
# values and lanes


def _value(v: Any, *, path: str, line: int | None, where: str) -> float:
    if isinstance(v, str):
        if not _NUMBER.fullmatch(v):
            raise LaneFormatError(path, line, f"{where} is not a decimal number: {v!r}", kind="not a number")
        out = float(v)
    elif isinstance(v, (int, float)) and not isinstance(v, bool):
        try:
            out = float(v)
        except OverflowError:  # an integer too large for a float: refused below as not finite
            out = math.inf
    else:
        raise LaneFormatError(path, line, f"{where} must be a number or a string holding one, got {v!r}",
                              kind="not a number")
    if not math.isfinite(out):
        raise LaneFormatError(path, line, f"{where} is {v!r}: not a finite number", kind="not a finite number")
    return out


def _canonical(v: Any, as_string: bool) -> bool:
    """Whether the writer gives ``v`` back exactly (strings as ``repr(float)``, numbers as JSON floats)."""
    if as_string:
        return isinstance(v, str) and repr(float(v)) == v
    return isinstance(v, float)


def parse_lines_json(doc: Any, *, path: str = "<label>", line: int | None = None
                     ) -> tuple[list[np.ndarray], list[dict[str, Any]], dict[str, Any]]:
    """Lanes of a parsed label document.

    Returns ``(lanes, lane_attrs, attrs)``: float64 ``(N, 2)`` arrays in file order; per lane ``{"raw": points}``
    when the writer would not reproduce its points exactly, else ``{}``; frame attributes (``values``,
    ``extra``).

    >>> lanes, la, attrs = parse_lines_json({"Lines": [[{"x": 700, "y": 1439.5}]]})
    >>> lanes[0].tolist(), la[0]["raw"], attrs["values"]
    ([[700.0, 1439.5]], [{'x': 700, 'y': 1439.5}], 'number')
    """
    if not isinstance(doc, dict) or "Lines" not in doc:
        raise LaneFormatError(path, line, 'expected an object with a "Lines" key', kind="no Lines key")
    lines = doc["Lines"]
    if not isinstance(lines, list):
        raise LaneFormatError(path, line, f'"Lines" must be a list of lanes, got {type(lines).__name__}',
                              kind="Lines is not a list")
    first = next((p["x"] for lane in lines if isinstance(lane, list) for p in lane
                  if isinstance(p, dict) and "x" in p), "")
    as_string = isinstance(first, str)
    lanes: list[np.ndarray] = []
    lane_attrs: list[dict[str, Any]] = []
    for i, lane in enumerate(lines):
        if not isinstance(lane, list):
            raise LaneFormatError(path, line, f"lane {i} must be a list of points, got {type(lane).__name__}",
                                  kind="lane is not a list")
        pts = np.empty((len(lane), 2), dtype=np.float64)
        exact = True
        for j, p in enumerate(lane):
            if not isinstance(p, dict) or "x" not in p or "y" not in p:
                raise LaneFormatError(path, line, f'lane {i} point {j} must be an object with "x" and "y", '
                                      f"got {p!r}", kind="bad point")
            pts[j, 0] = _value(p["x"], path=path, line=line, where=f"lane {i} point {j} x")
            pts[j, 1] = _value(p["y"], path=path, line=line, where=f"lane {i} point {j} y")
            exact = exact and list(p) == ["x", "y"] and _canonical(p["x"], as_string) and \
                _canonical(p["y"], as_string)
        lanes.append(pts)
        lane_attrs.append({} if exact else {"raw": lane})
    attrs: dict[str, Any] = {}
    if not as_string:
        attrs["values"] = "number"
    extra = {k: v for k, v in doc.items() if k != "Lines"}
    if extra:
        attrs["extra"] = extra
    return lanes, lane_attrs, attrs


def _json_style(text: str, doc: Any) -> str | None:
    """``None`` when ``text`` is the compact dump of ``doc``; else the style that reproduces it, if one does."""
    body = text[:-1] if text.endswith("\n") else text
    nl = "\n" if body is not text else ""
    for name, seps in (("compact", _COMPACT), ("spaced", (", ", ": "))):
        if json.dumps(doc, separators=seps) == body:
            style = name + ("+newline" if nl else "")
            return None if style == "compact" else style
    return "other"


def record_to_frame(
    doc: Any,
    *,
    image_path: str,
    image_size: tuple[int, int],
    split: str | None = None,
    label_path: str = "<label>",
    text: str | None = None,
) -> Frame:
    """The frame of one image from its parsed label (pure).

    ``image_size`` is ``(H, W)``; ``text`` (the file's text, when known) records a non-compact layout in
    ``attrs["json_style"]`` so that :func:`frame_to_record` / :func:`format_lines_json` write it back the same.
    """
    line = 1 if text is not None and "\n" not in text.rstrip("\n") else None
    lanes, lane_attrs, attrs = parse_lines_json(doc, path=label_path, line=line)
    if split is not None:
        attrs["split"] = split
    if text is not None:
        style = _json_style(text, doc)
        if style is not None:
            attrs["json_style"] = style
    return Frame(image_path, image_size, lanes, lane_attrs, attrs)


def _format_value(v: float, as_string: bool) -> Any:
    return repr(float(v)) if as_string else float(v)


def _raw_matches(raw: Any, lane: np.ndarray) -> bool:
    if not isinstance(raw, list) or len(raw) != len(lane):
        return False
    try:
        got = [(float(p["x"]), float(p["y"])) for p in raw]
    except (TypeError, KeyError, ValueError):
        return False
    return all(a == b and c == d for (a, c), (b, d) in zip(got, lane.tolist(), strict=True))


def frame_to_record(frame: Frame) -> dict[str, Any]:
    """The label document of a frame (pure): ``{"Lines": [...]}`` plus the file's other keys.

    Values are strings (``repr`` of the float, as CurveLanes stores them) unless ``attrs["values"] ==
    "number"``; a lane's ``raw`` points are written as they are when they still hold the lane's values.
    """
    as_string = frame.attrs.get("values") != "number"
    lines = []
    for lane, la in zip(frame.lanes, frame.lane_attrs, strict=True):
        raw = la.get("raw")
        if raw is not None and _raw_matches(raw, lane):
            lines.append(raw)
        else:
            lines.append([{"x": _format_value(x, as_string), "y": _format_value(y, as_string)}
                          for x, y in lane.tolist()])
    doc: dict[str, Any] = {"Lines": lines}
    doc.update(frame.attrs.get("extra") or {})
    return doc


def format_lines_json(doc: Mapping[str, Any], *, style: str | None = None) -> str:
    """The text of a ``.lines.json``: compact unless ``style`` (a frame's ``attrs["json_style"]``) says
    ``spaced`` (``json.dumps`` defaults); ``+newline`` adds a final newline."""
    seps = (", ", ": ") if style and style.startswith("spaced") else _COMPACT
    text = json.dumps(doc, separators=seps)
    return text + "\n" if style and style.endswith("+newline") else text


# ---------------------------------------------------------------------------------------------------------------
# paths and lists


def image_name(image_path: str) -> str:
    """The image's name (its file stem), the key of image-size files and prediction files.

    >>> image_name("valid/images/0a1b.jpg")
    '0a1b'
    """
    return posixpath.splitext(posixpath.basename(image_path))[0]


def label_path_for(image_path: str) -> str:
    """The label of an image: ``images`` folder -> ``labels``, suffix -> ``.lines.json``.

    >>> label_path_for("valid/images/0a1b.jpg")
    'valid/labels/0a1b.lines.json'
    """
    folder, base = posixpath.split(image_path)
    head, last = posixpath.split(folder)
    if last == "images":
        folder = posixpath.join(head, "labels")
    return posixpath.join(folder, posixpath.splitext(base)[0] + ".lines.json")


def parse_list(text: str, *, path: str = "<list>", prefix: str = "") -> list[tuple[str, int]]:
    """``(image_path, line)`` for every non-blank row of a list file, ``prefix`` (the split folder) joined in
    front.  A row with spaces inside, an absolute path or one without a file extension raises
    ``LaneFormatError``.

    >>> parse_list("images/a.jpg\\n\\nimages/b.jpg\\n", prefix="valid")
    [('valid/images/a.jpg', 1), ('valid/images/b.jpg', 3)]
    """
    out = []
    for lineno, row in enumerate(text.split("\n"), start=1):
        row = row.strip()
        if not row:
            continue
        if len(row.split()) != 1:
            raise LaneFormatError(path, lineno, f"expected one image path per row, got {row!r}", kind="bad list row")
        if row.startswith("/") or "\\" in row or ".." in row.split("/"):
            raise LaneFormatError(path, lineno, f"image path {row!r} must be relative to the split folder",
                                  kind="bad list row")
        if not posixpath.splitext(row)[1]:
            raise LaneFormatError(path, lineno, f"image path {row!r} has no file extension", kind="bad list row")
        out.append((posixpath.join(prefix, row) if prefix else row, lineno))
    return out


def _resolve(root: Path, list_path: str | os.PathLike[str] | None, split: str | None) -> tuple[Path, str | None]:
    if list_path is not None:
        path = Path(list_path)
        return (path if path.is_absolute() else root / path), (_ALIASES.get(split, split) if split else None)
    if split is None:
        raise ValueError("give list_path or split (one of: " + ", ".join(SPLITS) + ")")
    split = _ALIASES.get(split, split)
    if split not in SPLIT_LISTS:
        raise ValueError(f"unknown CurveLanes split {split!r}; choose one of: {', '.join(SPLITS)}")
    return root / SPLIT_LISTS[split], split


def _read_text(path: Path) -> str:
    return read_text(path)  # a byte that is not UTF-8: LaneFormatError naming file and line


def read_dataset(
    root: str | os.PathLike[str],
    *,
    list_path: str | os.PathLike[str] | None = None,
    split: str | None = None,
    on_error: OnError = "raise",
    log: SkipLog | None = None,
    image_sizes: str | os.PathLike[str] | Mapping[str, tuple[int, int]] | None = None,
) -> Iterator[Frame]:
    """Stream the frames of a CurveLanes list, in list order.

    Parameters
    ----------
    root:
        The dataset root (holding ``train/``, ``valid/``, ``test/``).
    list_path:
        A list file (relative paths from ``root``); its rows are taken relative to the list's folder.  Its split
        is ``split`` if given, else the folder's name when that is a split.
    split:
        ``train``, ``valid`` (or ``val``) or ``test`` when ``list_path`` is not given.
    on_error, log:
        ``"raise"`` (default) raises :class:`LaneFormatError`; ``"skip"`` records it in ``log`` and goes on.
    image_sizes:
        A ``{name: [w, h]}`` file or mapping giving every image's size instead of the image headers.  Without
        it, each image's JPEG header is read; where an image is absent, ``ROOT/image_sizes.json`` is used when it
        exists.

    Yields
    ------
    Frame
        See the module docstring.  Test frames whose split has no ``labels`` folder have no lanes and
        ``attrs["labelled"] = False``.
    """
    root = Path(root)
    path, split = _resolve(root, list_path, split)
    spath = str(path)
    folder = path.parent
    try:
        prefix = folder.resolve().relative_to(root.resolve()).as_posix()
    except ValueError:
        raise ValueError(f"list file {spath} is not inside the dataset root {root}") from None
    prefix = "" if prefix == "." else prefix
    if split is None and posixpath.basename(prefix) in SPLITS:
        split = posixpath.basename(prefix)
    sizes: Mapping[str, tuple[int, int]] | None
    if isinstance(image_sizes, (str, os.PathLike)):
        sizes = read_image_sizes(image_sizes)
    else:
        sizes = image_sizes
    size_of = SizeLookup(sizes, root / IMAGE_SIZES_FILE)
    unlabelled = split == "test" and not (folder / "labels").is_dir()
    try:
        rows = parse_list(_read_text(path), path=spath, prefix=prefix)
    except LaneFormatError as exc:
        handle(exc, on_error, log)
        return
    seen: dict[str, int] = {}
    for image_path, lineno in rows:
        try:
            if image_path in seen:
                raise LaneFormatError(spath, lineno, f"{image_path} is listed twice (first at line "
                                      f"{seen[image_path]})", kind="image listed twice")
            seen[image_path] = lineno
            name = image_name(image_path)
            image_file = root / image_path
            where = f" (listed at {spath}:{lineno})"
            w, h = size_of(name, image_file, listed_at=where)
            if unlabelled:
                yield Frame(image_path, (h, w), [], None, {"split": split, "labelled": False})
                continue
            label_file = root / label_path_for(image_path)
            try:
                text = _read_text(label_file)
            except FileNotFoundError:
                raise LaneFormatError(str(label_file), None, f"label file not found{where}",
                                      kind="label file not found") from None
            try:
                doc = json.loads(text)
            except json.JSONDecodeError as exc:
                raise LaneFormatError(str(label_file), exc.lineno, f"not valid JSON: {exc.msg}",
                                      kind="not valid JSON") from None
            except RecursionError:
                raise LaneFormatError(str(label_file), None, "JSON nested too deeply",
                                      kind="JSON nested too deep") from None
            yield record_to_frame(doc, image_path=image_path, image_size=(h, w), split=split,
                                  label_path=str(label_file), text=text)
        except LaneFormatError as exc:
            handle(exc, on_error, log)


# ---------------------------------------------------------------------------------------------------------------
# writers


def _write_text(root: Path, path: Path, text: str) -> None:
    # atomic, 'disk full' named, and never through a folder link planted below root
    from lanebench.outputs import make_dirs, write_text

    make_dirs(root, path.parent)
    write_text(path, text)


def _check_writable(frame: Frame) -> None:
    parts = frame.image_path.split("/")
    if ".." in parts or "" in parts:
        raise ValueError(f"Frame {frame.image_path!r}: image_path must not contain '..' or empty parts")
    if not posixpath.splitext(parts[-1])[1]:
        raise ValueError(f"Frame {frame.image_path!r}: image_path has no file extension")


def write_dataset(frames: Iterable[Frame], out_root: str | os.PathLike[str]) -> int:
    """Write frames in the CurveLanes layout under ``out_root``; return the number of frames written.

    * ``OUT/<label_path_for(image_path)>`` per labelled frame (:func:`frame_to_record`, :func:`format_lines_json`);
    * per split folder (the first component of the image path, ``valid`` ...): ``OUT/<folder>/<folder>.txt``
      with the rows below that folder, in frame order;
    * ``OUT/image_sizes.json``: every frame's ``[width, height]`` (images are not copied), which
      :func:`read_dataset` falls back on where an image is absent.
    """
    out_root = Path(out_root)
    rows: dict[str, list[str]] = defaultdict(list)
    sizes: dict[str, tuple[int, int]] = {}
    count = 0
    for frame in frames:
        _check_writable(frame)
        folder, _, rest = frame.image_path.partition("/")
        if not rest:
            raise ValueError(f"Frame {frame.image_path!r}: image_path must start with its split folder "
                             "(valid/images/<name>.jpg)")
        name = image_name(frame.image_path)
        if name in sizes:
            raise ValueError(f"Frame {frame.image_path!r}: a second image named {name!r}")
        sizes[name] = (frame.image_size[1], frame.image_size[0])
        rows[folder].append(rest)
        if frame.attrs.get("labelled", True):
            _write_text(out_root, out_root / label_path_for(frame.image_path),
                        format_lines_json(frame_to_record(frame), style=frame.attrs.get("json_style")))
        count += 1
    for folder, items in rows.items():
        _write_text(out_root, out_root / folder / f"{folder}.txt", "".join(r + "\n" for r in items))
    if sizes:
        write_image_sizes(sizes, out_root / IMAGE_SIZES_FILE)
    return count


def write_predictions(frames: Iterable[Frame], out_dir: str | os.PathLike[str]) -> int:
    """Write one ``OUT/<name>.lines.json`` per frame (string values, compact), the layout
    ``lanebench evaluate curvelanes --pred OUT`` reads.  Returns the number of files written."""
    out_dir = Path(out_dir)
    count = 0
    for frame in frames:
        _check_writable(frame)
        doc = {"Lines": [[{"x": repr(float(x)), "y": repr(float(y))} for x, y in lane.tolist()]
                         for lane in frame.lanes]}
        _write_text(out_dir, out_dir / f"{image_name(frame.image_path)}.lines.json", format_lines_json(doc))
        count += 1
    return count


def write_prediction_files(frames: Iterable[Frame], out: str | os.PathLike[str], *,
                           gt_frames: Iterable[Frame] | None = None) -> Path:
    """Prediction frames as ``lanebench evaluate curvelanes --pred OUT`` reads them (:func:`write_predictions`);
    returns the folder.  ``gt_frames`` is not needed: every frame is written under its image's name."""
    write_predictions(frames, out)
    return Path(out)


# ---------------------------------------------------------------------------------------------------------------
# LaneAF: the list of images to predict, and the lane writer
# ---------------------------------------------------------------------------------------------------------------
def read_image_list(path: str | os.PathLike[str]) -> list[Frame]:
    """The images of a CurveLanes list file (``ROOT/<split>/<split>.txt``) as frames without lanes, for
    ``lanebench predict --list``: ``image_path`` ``<split>/images/<name>.jpg``, ``image_size`` from the JPEG
    header (or ``ROOT/image_sizes.json`` where the image is absent); no label is read."""
    path = Path(path)
    folder = path.parent
    root, split = folder.parent, folder.name
    rows = parse_list(_read_text(path), path=str(path), prefix=split)
    fallback_file = root / IMAGE_SIZES_FILE
    fallback = read_image_sizes(fallback_file) if fallback_file.is_file() else None
    frames = []
    for image_path, lineno in rows:
        image_file = root / image_path
        sizes = fallback if fallback is not None and not image_file.exists() else None
        w, h = _image_size(image_name(image_path), image_file, sizes, listed_at=f" (listed at {path}:{lineno})")
        frames.append(Frame(image_path, (h, w), [], None, {"split": split}))
    return frames


def laneaf_lanes(instance: np.ndarray, geometry: Any, *, min_rows: int = 2) -> list[np.ndarray]:
    """The lanes of a decoded LaneAF instance map, in the original pixels of the geometry's image size.

    There is no LaneAF original for CurveLanes; the resampling is this one: for every id (ascending), one point
    per output row that holds it, its mean column (as LaneAF's writers take it), mapped to the original image by
    the continuous output -> original map of the frame's geometry (``x = j * 8 * wc / ws``,
    ``y = i * 8 * hc / hs + crop_top``: :meth:`lanebench.geometry.Geometry.map_points`, the inverse of the
    nearest-neighbour label chain) -- no spline, no truncation; points from the bottom row up (as CurveLanes
    labels run); ids on fewer than ``min_rows`` rows are dropped.

    >>> from lanebench.geometry import get_geometry
    >>> g = get_geometry("laneaf-curvelanes").at_size((720, 1280))
    >>> seg = np.zeros(g.output_size, np.uint8); seg[78:80, 100:102] = 1
    >>> laneaf_lanes(seg, g)[0].tolist()
    [[643.2, 711.0], [643.2, 702.0]]
    """
    seg = np.asarray(instance)
    if seg.shape != tuple(geometry.output_size) or not np.issubdtype(seg.dtype, np.integer):
        raise ValueError(f"instance: expected an integer map of shape {geometry.output_size} (the output of "
                         f"geometry {geometry.name!r}), got {seg.dtype} {seg.shape}")
    rows, cols = np.nonzero(seg)
    if not len(rows):
        return []
    ids = seg[rows, cols].astype(np.int64)
    height = seg.shape[0]
    key = ids * height + rows  # one group per (id, row); np.unique sorts by id, then row
    groups, inv = np.unique(key, return_inverse=True)
    mean_col = np.bincount(inv, weights=cols) / np.bincount(inv)
    g_id, g_row = groups // height, groups % height
    lanes = []
    starts = np.flatnonzero(np.r_[True, g_id[1:] != g_id[:-1]])
    for a, b in zip(starts, np.r_[starts[1:], len(groups)], strict=True):
        if b - a < max(int(min_rows), 1):
            continue
        pts = np.stack([mean_col[a:b], g_row[a:b].astype(np.float64)], axis=1)[::-1]  # bottom row first
        lanes.append(geometry.map_points(pts, "output", "original"))
    return lanes


def laneaf_prediction(instance: np.ndarray, frame: Frame, geometry: Any, *, min_rows: int | None = None,
                      run_time: float | None = None) -> Frame:
    """The registry's LaneAF lane writer for CurveLanes: a decoded instance map -> a prediction frame in the
    frame's own image pixels (:func:`laneaf_lanes`, ``min_rows`` default 2), whatever its size: a geometry for
    frames of any size is resolved for ``frame.image_size`` here (``run_time`` is not used)."""
    from lanebench.geometry import get_geometry

    g = get_geometry(geometry)
    g = g.at_size(frame.image_size) if g.per_frame else g
    if tuple(g.image_size) != tuple(frame.image_size):
        raise ValueError(f"frame {frame.image_path!r} is {frame.image_size} but geometry {g.name!r} is for "
                         f"{g.image_size}")
    lanes = laneaf_lanes(instance, g, min_rows=2 if min_rows is None else min_rows)
    return Frame(frame.image_path, frame.image_size, lanes)
