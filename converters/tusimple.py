"""TuSimple lane labels <-> :class:`~lanebench.frame.Frame`.

The native format is JSON Lines: one JSON object per line and image, e.g. (shortened)::

    {"raw_file": "clips/0313-1/6040/20.jpg", "lanes": [[-2, -2, 632, 625, ...], ...],
     "h_samples": [240, 250, 260, ...]}

* ``lanes[i][j]`` is the x of lane ``i`` at row ``h_samples[j]``; **-2 means "no point"**. Only -2 is "no point"
  here: any other value, negative ones included, is kept as a point (the official evaluator treats every negative x
  as missing, see :mod:`lanebench.evaluators.tusimple`).
* The same layout is used by the train labels (``label_data_0313/0531/0601.json``), the test labels
  (``test_label.json``), the test-task template (``test_tasks_0627.json``: ``lanes: []`` and ``run_time``) and
  prediction files (``raw_file``, ``lanes``, ``run_time``; they carry no ``h_samples``: the GT's rows apply).
* Images are 1280 x 720, so every frame gets ``image_size = (720, 1280)``.

Mapping to frames (nothing is dropped: a lane that is all -2 becomes a lane with 0 points):

=================  ============================================================================================
native             frame
=================  ============================================================================================
``raw_file``       ``image_path`` (prefixed with the label file's folder relative to the dataset root)
``lanes``          ``lanes``: the ``(x, h_samples[j])`` points whose x is not -2, top to bottom as in the file
``h_samples``      ``attrs["h_samples"]`` (kept as written, ints stay ints)
``run_time``       ``attrs["run_time"]`` (template and predictions)
``classes``        lane attribute ``tusimple_class`` when it has one entry per lane (a third-party per-lane class)
other keys         ``attrs["extra"]`` (kept so that writing the frame back gives the same record)
the file           ``attrs["label_file"]`` (path relative to the dataset root) and ``attrs["split"]`` when known
=================  ============================================================================================

Writing back (:func:`frame_to_record`) puts every point back at its row and -2 elsewhere. x values that are whole
numbers are written as JSON integers (TuSimple labels are integers), others as the shortest round-trip float, so
``native -> frames -> native`` gives back the same parsed JSON for every real label file (tested).
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path, PurePosixPath
from typing import Any

import numpy as np

from lanebench.errors import LaneFormatError, OnError, SkipLog, handle
from lanebench.frame import Frame

__all__ = [
    "DATASET",
    "EXPORT_FILES",
    "EXPORT_OPTIONS",
    "IMAGE_SIZE",
    "SPLITS",
    "SPLIT_ALIASES",
    "SPLIT_ATTR",
    "SPLIT_FILES",
    "VERSION",
    "export_dataset",
    "export_frame",
    "frame_to_record",
    "lanes_at_rows",
    "prediction_record",
    "read_dataset",
    "read_label_file",
    "record_to_frame",
    "write_dataset",
    "write_label_file",
    "write_predictions",
]

DATASET = "tusimple"
#: Bumped whenever the frames this converter produces change.
VERSION = "1"
#: ``(H, W)`` of every TuSimple image.
IMAGE_SIZE: tuple[int, int] = (720, 1280)
#: The value TuSimple writes where a lane has no point.
NO_POINT = -2

#: Named splits: the standard label files of each (looked up in the root, then in ``train_set/`` and
#: ``test_set/``).  ``train`` is the official train set; ``train_0313_0601`` / ``val_0531`` is the train/val split
#: most papers (RESA, LaneATT, CLRNet) use.
SPLIT_FILES: dict[str, tuple[str, ...]] = {
    "train": ("label_data_0313.json", "label_data_0531.json", "label_data_0601.json"),
    "train_0313_0601": ("label_data_0313.json", "label_data_0601.json"),
    "val_0531": ("label_data_0531.json",),
    "test": ("test_label.json",),
    "test_tasks": ("test_tasks_0627.json",),
}
#: Other names of a split: ``val`` is ``val_0531`` (the name ``lanebench synth tusimple`` gives that split).
SPLIT_ALIASES: dict[str, str] = {"val": "val_0531"}
#: Every split name ``read_dataset(split=...)`` accepts.
SPLITS: tuple[str, ...] = ("train", "train_0313_0601", "val", "val_0531", "test", "test_tasks")
#: The ``split`` frame attribute each named split gives its frames.
SPLIT_ATTR: dict[str, str] = {"train": "train", "train_0313_0601": "train", "val_0531": "val", "test": "test",
                              "test_tasks": "test"}
_SEARCH_DIRS = ("", "train_set", "test_set")
_KNOWN_KEYS = frozenset({"raw_file", "lanes", "h_samples", "run_time", "classes"})


# ----------------------------------------------------------------------------------------------- pure converters
def _numbers(values: Any, what: str) -> list:
    """``values`` as a list of JSON numbers (int or float, never bool), or ValueError naming ``what``."""
    if not isinstance(values, list):
        raise ValueError(f"{what} must be a list, got {type(values).__name__}")
    if {type(v) for v in values} - {int, float}:
        bad = next(i for i, v in enumerate(values) if type(v) not in (int, float))
        raise ValueError(f"{what}[{bad}] is not a number: {values[bad]!r}")
    return values


def _check_finite(arr: np.ndarray, what: str) -> None:
    """ValueError naming the first NaN or infinite entry: ``{what}[j]`` (1-d) or ``lane i value j`` (2-d)."""
    if not np.isfinite(arr).all():
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        where = f"lane {bad[0]} value {bad[1]}" if arr.ndim == 2 else f"{what}[{bad[0]}]"
        raise ValueError(f"{where} is not a finite number ({float(arr[bad])!r})")


def _parse_record(record: Any, h_samples: Sequence[float] | None) -> tuple[str, list, np.ndarray, list, dict]:
    """Validate one native record; returns (raw_file, h_samples list, x matrix, lanes, rest of the keys)."""
    if not isinstance(record, dict):
        raise ValueError(f"expected a JSON object, got {type(record).__name__}")
    for key in ("raw_file", "lanes"):
        if key not in record:
            raise ValueError(f"missing key {key!r}")
    raw_file = record["raw_file"]
    if not isinstance(raw_file, str) or not raw_file:
        raise ValueError(f"raw_file must be a non-empty string, got {raw_file!r}")
    if "h_samples" in record:
        rows = _numbers(record["h_samples"], "h_samples")
    elif h_samples is not None:
        rows = list(h_samples)
    else:
        raise ValueError("missing key 'h_samples' (a prediction file has none: pass the ground truth's h_samples)")
    if not rows:
        raise ValueError("h_samples is empty")
    h = np.asarray(rows, dtype=np.float64)
    _check_finite(h, "h_samples")
    if np.unique(h).size != h.size:
        raise ValueError("h_samples repeats a row")
    lanes = record["lanes"]
    if not isinstance(lanes, list):
        raise ValueError(f"lanes must be a list of lanes, got {type(lanes).__name__}")
    for i, lane in enumerate(lanes):
        _numbers(lane, f"lane {i}")
        if len(lane) != len(rows):
            raise ValueError(f"lane {i} has {len(lane)} x values but h_samples has {len(rows)}")
    xs = np.asarray(lanes, dtype=np.float64).reshape(len(lanes), len(rows))
    _check_finite(xs, "lanes")
    return raw_file, rows, xs, lanes, record


def record_to_frame(
    record: Any,
    *,
    path: str = "<record>",
    line: int | None = None,
    h_samples: Sequence[float] | None = None,
    image_prefix: str = "",
    attrs: Mapping[str, Any] | None = None,
    image_size: tuple[int, int] = IMAGE_SIZE,
) -> Frame:
    """One native record (a parsed JSON line) as a frame.

    Parameters
    ----------
    record:
        The parsed JSON object.
    path, line:
        Where the record comes from, for the error message.
    h_samples:
        Rows to use when the record has no ``h_samples`` (prediction files): the ground truth's rows.
    image_prefix:
        Folder of the label file relative to the dataset root (``""`` when the label file is in the root).
    attrs:
        Extra frame attributes (``split``, ``label_file``).
    image_size:
        ``(H, W)`` of the frame: TuSimple's 720 x 1280 unless the labels are of other images (a TuSimple label file
        does not say; ``lanebench export --to tusimple`` writes such files for data of any size).

    Raises
    ------
    LaneFormatError
        At ``path:line`` when a key is missing, a lane's length differs from ``h_samples``, a value is not a number,
        is NaN or infinite, or ``h_samples`` repeats a row.

    Examples
    --------
    >>> f = record_to_frame({"raw_file": "clips/a/20.jpg", "lanes": [[-2, 10, 12], [-2, -2, -2]],
    ...                      "h_samples": [240, 250, 260]})
    >>> f.lanes[0].tolist(), f.lanes[1].shape, f.attrs["h_samples"], f.image_size
    ([[10.0, 250.0], [12.0, 260.0]], (0, 2), [240, 250, 260], (720, 1280))
    >>> record_to_frame({"raw_file": "a.jpg", "lanes": [[1, 2]], "h_samples": [240, 250, 260]}, path="x.json", line=3)
    Traceback (most recent call last):
    ...
    lanebench.errors.LaneFormatError: x.json:3: lane 0 has 2 x values but h_samples has 3
    """
    try:
        raw_file, rows, xs, _, rec = _parse_record(record, h_samples)
        fattrs: dict[str, Any] = {"h_samples": rows}
        if "run_time" in rec:
            run_time = rec["run_time"]
            rt = run_time if isinstance(run_time, list) else [run_time]
            _numbers(rt, "run_time")
            _check_finite(np.asarray(rt, dtype=np.float64), "run_time")
            fattrs["run_time"] = run_time
        classes = rec.get("classes")
        lane_attrs = None
        extra = {k: v for k, v in rec.items() if k not in _KNOWN_KEYS}
        if isinstance(classes, list) and len(classes) == xs.shape[0] and xs.shape[0] > 0:
            lane_attrs = [{"tusimple_class": c} for c in classes]
        elif "classes" in rec:
            extra["classes"] = classes
        if extra:
            fattrs["extra"] = extra
        if attrs:
            fattrs.update(attrs)
        h = np.asarray(rows, dtype=np.float64)
        keep = xs != NO_POINT
        lanes = [np.column_stack((x[k], h[k])) for x, k in zip(xs, keep, strict=True)]
        prefix = image_prefix.strip("/")
        image = f"{prefix}/{raw_file}" if prefix else raw_file
        return Frame(image, image_size, lanes, lane_attrs, fattrs)
    except LaneFormatError:
        raise
    except (ValueError, TypeError, OverflowError) as exc:
        raise LaneFormatError(path, line, str(exc)) from exc


def lanes_at_rows(frame: Frame, rows: Sequence[float], *, interpolate: bool = False) -> np.ndarray:
    """The frame's lanes sampled at ``rows``: an array of shape ``(num_lanes, len(rows))``, -2 where no point.

    With ``interpolate=False`` every point must lie exactly on one of ``rows`` (as in TuSimple files), at most one
    point per row and lane.  With ``interpolate=True`` each lane is sampled at the rows inside its y range by
    linear interpolation between its points (no extrapolation); rows that carry a point get exactly its x.

    >>> f = Frame("a.jpg", (720, 1280), [[(10, 250), (14, 270)]])
    >>> lanes_at_rows(f, [240, 250, 260, 270]).tolist()
    [[-2.0, 10.0, -2.0, 14.0]]
    >>> lanes_at_rows(f, [240, 250, 260]).tolist()
    Traceback (most recent call last):
    ...
    ValueError: Frame 'a.jpg' lane 0: y=270.0 is not one of the rows (pass interpolate=True)
    >>> lanes_at_rows(f, [240, 250, 260, 270, 280], interpolate=True).tolist()
    [[-2.0, 10.0, 12.0, 14.0, -2.0]]
    """
    h = np.asarray(rows, dtype=np.float64)
    lanes = frame.lanes
    n = len(lanes)
    out = np.full((n, h.size), float(NO_POINT))
    if n == 0 or h.size == 0:
        return out
    if interpolate:
        for i, lane in enumerate(lanes):
            if len(lane) == 0:
                continue
            order = np.argsort(lane[:, 1], kind="stable")
            ys, xv = lane[order, 1], lane[order, 0]
            inside = (h >= ys[0]) & (h <= ys[-1])
            out[i, inside] = np.interp(h[inside], ys, xv)
        return out
    ascending = bool(np.all(h[1:] > h[:-1]))  # TuSimple rows are; then no sorting is needed
    order = np.arange(h.size) if ascending else np.argsort(h, kind="stable")
    hs = h if ascending else h[order]
    counts = [len(lane) for lane in lanes]
    if not any(counts):
        return out
    pts = np.concatenate(lanes)
    lane_id = np.repeat(np.arange(n), counts)
    pos = np.minimum(np.searchsorted(hs, pts[:, 1]), hs.size - 1)
    ok = hs[pos] == pts[:, 1]
    if not ok.all():
        k = int(np.argmin(ok))
        raise ValueError(f"Frame {frame.image_path!r} lane {lane_id[k]}: y={float(pts[k, 1])!r} is not one of the "
                         "rows (pass interpolate=True)")
    col = pos if ascending else order[pos]
    flat = lane_id * h.size + col
    per_cell = np.bincount(flat)
    if per_cell.max() > 1:
        k = int(np.flatnonzero(per_cell > 1)[0])
        raise ValueError(f"Frame {frame.image_path!r} lane {k // h.size}: two points at y={float(h[k % h.size])!r}")
    out.reshape(-1)[flat] = pts[:, 0]
    return out


def _json_row(values: np.ndarray) -> list:
    """x values for JSON: whole numbers as ints, other values as floats."""
    if np.all(np.floor(values) == values):
        return values.astype(np.int64).tolist()
    return [int(v) if v.is_integer() else v for v in values.tolist()]


def _raw_file(frame: Frame) -> str:
    label_file = frame.attrs.get("label_file")
    prefix = str(PurePosixPath(label_file).parent) if label_file else "."
    if prefix not in ("", ".") and frame.image_path.startswith(prefix + "/"):
        return frame.image_path[len(prefix) + 1:]
    return frame.image_path


def frame_to_record(frame: Frame) -> dict[str, Any]:
    """The native record of a frame (the inverse of :func:`record_to_frame`).

    The frame needs ``attrs["h_samples"]`` and every point on one of those rows.  Keys are written as
    ``raw_file, lanes, h_samples``, then ``classes`` and ``run_time`` when the frame has them, then the kept
    extra keys.

    >>> f = record_to_frame({"raw_file": "a.jpg", "lanes": [[-2, 10, 12.5]], "h_samples": [240, 250, 260]})
    >>> frame_to_record(f)
    {'raw_file': 'a.jpg', 'lanes': [[-2, 10, 12.5]], 'h_samples': [240, 250, 260]}
    """
    rows = frame.attrs.get("h_samples")
    if rows is None:
        raise ValueError(f"Frame {frame.image_path!r} has no h_samples attribute: use prediction_record() "
                         "with the ground truth's rows")
    xs = lanes_at_rows(frame, rows)
    rec: dict[str, Any] = {"raw_file": _raw_file(frame), "lanes": [_json_row(x) for x in xs],
                           "h_samples": list(rows)}
    if frame.lane_attrs and all("tusimple_class" in a for a in frame.lane_attrs):
        rec["classes"] = [a["tusimple_class"] for a in frame.lane_attrs]
    if "run_time" in frame.attrs:
        rec["run_time"] = frame.attrs["run_time"]
    for key, value in dict(frame.attrs.get("extra", {})).items():
        rec.setdefault(key, value)
    return rec


def prediction_record(
    frame: Frame, h_samples: Sequence[float], *, run_time: float | None = None, interpolate: bool = False
) -> dict[str, Any]:
    """A prediction line the official ``lane.py`` accepts: ``raw_file``, ``lanes`` at the GT's rows, ``run_time``.

    ``run_time`` (ms) comes from ``frame.attrs["run_time"]``, else from the argument; the official tool requires
    it (and scores a frame 0 when it exceeds 200 ms).  See :func:`lanes_at_rows` for ``interpolate``.

    >>> f = Frame("clips/a/20.jpg", (720, 1280), [[(10.0, 250), (11.5, 260)]])
    >>> prediction_record(f, [240, 250, 260], run_time=12.0)
    {'raw_file': 'clips/a/20.jpg', 'lanes': [[-2, 10, 11.5]], 'run_time': 12.0}
    """
    rt = frame.attrs.get("run_time", run_time)
    if rt is None:
        raise ValueError(f"Frame {frame.image_path!r}: no run_time (the official tool requires one; pass run_time=)")
    xs = lanes_at_rows(frame, h_samples, interpolate=interpolate)
    return {"raw_file": _raw_file(frame), "lanes": [_json_row(x) for x in xs], "run_time": rt}


# ------------------------------------------------------------------------------------------------------- reading
def _decode_error(exc: json.JSONDecodeError, text: str) -> str:
    if exc.pos >= len(text.rstrip()):
        return f"truncated JSON: the line ends inside a value ({exc.msg})"
    return f"invalid JSON: {exc.msg} at column {exc.colno}"


def read_label_file(
    path: str | os.PathLike[str],
    *,
    h_samples: Sequence[float] | Mapping[str, Sequence[float]] | None = None,
    image_prefix: str = "",
    attrs: Mapping[str, Any] | None = None,
    on_error: OnError = "raise",
    log: SkipLog | None = None,
    image_size: tuple[int, int] = IMAGE_SIZE,
) -> Iterator[Frame]:
    """Stream the frames of one TuSimple JSON-lines file (labels, the test template or predictions).

    Blank lines are skipped.  ``h_samples`` supplies the rows of records that have none (prediction files): one
    list for all, or a mapping ``raw_file -> rows`` (e.g. from the ground truth).  Bad lines raise
    :class:`LaneFormatError` naming the file and line, or with ``on_error="skip"`` are recorded in ``log``.
    """
    from lanebench.textio import iter_lines  # a byte that is not UTF-8: an error naming the file and line

    spath = str(path)
    for lineno, text in iter_lines(path):
        if not text.strip():
            continue
        try:
            try:
                rec = json.loads(text)
            except json.JSONDecodeError as exc:
                raise LaneFormatError(spath, lineno, _decode_error(exc, text)) from exc
            except RecursionError:  # 200,000 nested '[': the parser's recursion limit
                raise LaneFormatError(spath, lineno, "JSON nested too deeply", kind="JSON nested too deeply") from None
            rows = h_samples
            if isinstance(h_samples, Mapping):
                rows = h_samples.get(rec.get("raw_file")) if isinstance(rec, dict) else None
            yield record_to_frame(rec, path=spath, line=lineno, h_samples=rows, image_prefix=image_prefix,
                                  attrs=attrs, image_size=image_size)
        except LaneFormatError as err:
            handle(err, on_error, log)


def _split_of(name: str) -> str | None:
    if name.startswith("label_data_"):
        return "train"
    if name.startswith(("test_label", "test_tasks")):
        return "test"
    return None


def _find(root: Path, name: str) -> Path:
    for sub in _SEARCH_DIRS:
        cand = root / sub / name
        if cand.is_file():
            return cand
    looked = ", ".join(str(root / sub / name) for sub in _SEARCH_DIRS)
    raise FileNotFoundError(f"TuSimple label file {name!r} not found (looked at {looked})")


def read_dataset(
    root: str | os.PathLike[str],
    *,
    list_path: str | os.PathLike[str] | Sequence[str | os.PathLike[str]] | None = None,
    split: str | None = None,
    on_error: OnError = "raise",
    log: SkipLog | None = None,
    image_size: tuple[int, int] = IMAGE_SIZE,
) -> Iterator[Frame]:
    """Stream the frames of TuSimple label files under ``root``.

    Parameters
    ----------
    root:
        Dataset root.  Image paths in the frames are relative to it: ``raw_file`` prefixed by the label file's
        folder (``raw_file`` is relative to the folder that holds its label file).
    list_path:
        A label file or a list of them (relative paths are taken from ``root``).
    split:
        A name in :data:`SPLITS` (``train``, ``val`` = ``val_0531``, ``test``, ``test_tasks``, ...); its files
        (:data:`SPLIT_FILES`) are looked up in ``root``, ``root/train_set`` and ``root/test_set``.  Default
        (neither given): ``train``.
    on_error, log:
        ``"raise"`` (default) or ``"skip"`` bad frames, recording them in ``log``.
    image_size:
        ``(H, W)`` of every frame (TuSimple's 720 x 1280 by default; see :func:`record_to_frame`).

    Every frame gets ``attrs["label_file"]`` (its file relative to ``root``) and ``attrs["split"]`` (``train``,
    ``val`` or ``test`` as :data:`SPLIT_ATTR` says, or for a ``list_path`` the split of a standard file name:
    ``label_data_*`` train, ``test_*`` test, none otherwise).
    """
    root = Path(root)
    if list_path is not None and split is not None:
        raise ValueError("give list_path or split, not both")
    if list_path is None:
        split = split or "train"
        if split not in SPLITS:
            raise ValueError(f"unknown TuSimple split {split!r}; choose one of: {', '.join(SPLITS)}")
        split = SPLIT_ALIASES.get(split, split)
        files = [_find(root, name) for name in SPLIT_FILES[split]]
    else:
        items = [list_path] if isinstance(list_path, (str, os.PathLike)) else list(list_path)
        files = [p if p.is_absolute() else root / p for p in map(Path, items)]
    for file in files:
        try:
            rel = file.resolve().relative_to(root.resolve())
        except ValueError:
            rel = Path(file.name)
        attrs: dict[str, Any] = {"label_file": rel.as_posix()}
        file_split = SPLIT_ATTR[split] if split is not None else _split_of(file.name)
        if file_split:
            attrs["split"] = file_split
        prefix = rel.parent.as_posix()
        yield from read_label_file(file, image_prefix="" if prefix == "." else prefix, attrs=attrs,
                                   on_error=on_error, log=log, image_size=image_size)


# ------------------------------------------------------------------------------------------------------- writing
def _dump(rec: Mapping[str, Any]) -> str:
    return json.dumps(rec, allow_nan=False)


def _write_lines(path: str | os.PathLike[str], records: Iterable[Mapping[str, Any]]) -> int:
    """Write records as JSON lines atomically (:mod:`lanebench.outputs`: temp file, then rename; nothing left
    on error, never through a link)."""
    from lanebench.outputs import open_output

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    n = 0
    with open_output(path, "w", encoding="utf-8") as fh:
        for rec in records:
            fh.write(_dump(rec) + "\n")
            n += 1
    return n


def write_label_file(frames: Iterable[Frame], path: str | os.PathLike[str]) -> int:
    """Write frames as one TuSimple label file (atomically); returns the number of lines written."""
    return _write_lines(path, (frame_to_record(f) for f in frames))


def write_dataset(frames: Iterable[Frame], out_root: str | os.PathLike[str], *,
                  label_file: str = "label_data.json") -> int:
    """Write frames in the native layout under ``out_root``; returns the number of frames written.

    Frames go to the file named by their ``attrs["label_file"]`` (so a converted train split comes back as its
    three ``label_data_*.json`` files, in their folders), frames without one to ``label_file``.  Image files are
    not copied.
    """
    out_root = Path(out_root)
    groups: dict[str, list[Frame]] = {}
    for frame in frames:
        groups.setdefault(str(frame.attrs.get("label_file", label_file)), []).append(frame)
    from lanebench.outputs import make_dirs, safe_join

    written = 0
    for name, group in groups.items():
        # label_file comes from the input (attrs): refuse one that would leave out_root
        path = safe_join(out_root, name, source=group[0].image_path)
        make_dirs(out_root, path.parent)
        written += write_label_file(group, path)
    return written


# ------------------------------------------------------------------------------------------------------- export
#: Where ``lanebench export --to tusimple`` puts each split's frames (label files in the output root, so that
#: ``raw_file`` is the index's image path).  ``label_data_0601.json`` is written empty beside the train and val
#: files, so that the converter's named splits resolve on the export: ``train_0313_0601`` is the exported train
#: split, ``val`` the exported val split and ``train`` both (as the official train set holds both).
EXPORT_FILES: dict[str, str] = {"train": "label_data_0313.json", "val": "label_data_0531.json",
                                "test": "test_label.json"}
_EXPORT_EMPTY = "label_data_0601.json"
_EXPORT_TASKS = "test_tasks_0627.json"
#: The ``lanebench export`` options this export takes.
EXPORT_OPTIONS: tuple[str, ...] = ("row_step", "min_points")
_NOTE_OUTSIDE = "points outside the image written as -2 (a TuSimple label holds points in the image only)"
_NOTE_MANY = "frames with more than 4 lanes (lane.py forgives one FN and the worst lane there: accuracy can exceed 1)"


def export_frame(frame: Frame, *, row_step: int | None = None, min_points: int = 2,
                 label_file: str = "label_data.json", report: Any = None) -> Frame:
    """A frame from any source as a TuSimple label frame: each lane sampled at ``h_samples``.

    ``h_samples``: the frame's own (a frame read from TuSimple) unless ``row_step`` is given; else every
    ``row_step`` rows (default 10, TuSimple's spacing) from the first multiple of the step at or below the top of
    the highest lane to the bottom row.  Each lane's x at a row is the linear interpolation between its points
    (:func:`lanebench.export.sample_rows`: never extrapolated; -2 where the lane does not reach the row), rounded
    to an integer as in TuSimple's labels; points outside the image (x < 0 or x > W - 1) become -2 (TuSimple's
    labels hold none and lane.py ignores negative x).  A lane left with fewer than ``min_points`` points is left
    out and recorded in ``report`` (an :class:`lanebench.export.ExportReport`).

    >>> f = Frame("a.jpg", (100, 200), [[(50.0, 95.0), (60.0, 45.0)], [(5.0, 50.0)]])
    >>> g = export_frame(f)
    >>> g.attrs["h_samples"], g.lanes[0][:, 0].tolist(), g.num_lanes
    ([40, 50, 60, 70, 80, 90], [59.0, 57.0, 55.0, 53.0, 51.0], 1)
    """
    from lanebench.export import REASON_SHORT, sample_rows, step_rows

    h, w = frame.image_size
    rows_attr = frame.attrs.get("h_samples")
    if row_step is None and rows_attr is not None:
        rows = np.asarray(rows_attr, dtype=np.float64)
    else:
        step = 10 if row_step is None else int(row_step)
        tops = [float(lane[:, 1].min()) for lane in frame.lanes if len(lane)]
        top = max(0.0, min(tops)) if tops else 0.0
        rows = step_rows(h, step, start=int(top // step) * step)
    lanes, lane_attrs = [], []
    for i, (lane, attrs) in enumerate(zip(frame.lanes, frame.lane_attrs, strict=True)):
        x = np.rint(sample_rows(lane, rows))
        outside = ~np.isnan(x) & ((x < 0) | (x > w - 1))
        if outside.any() and report is not None:
            report.notes[_NOTE_OUTSIDE] += int(outside.sum())
        ok = ~np.isnan(x) & ~outside
        if ok.sum() < min_points:
            if report is not None:
                report.drop(frame.image_path, i, REASON_SHORT)
            continue
        lanes.append(np.column_stack((x[ok], rows[ok])))
        lane_attrs.append({"tusimple_class": attrs["tusimple_class"]} if "tusimple_class" in attrs else {})
    if len(lanes) > 4 and report is not None:
        report.notes[_NOTE_MANY] += 1
    if lane_attrs and not all(lane_attrs):
        lane_attrs = [{} for _ in lane_attrs]
    fattrs: dict[str, Any] = {"h_samples": [int(r) if float(r).is_integer() else float(r) for r in rows],
                              "label_file": label_file}
    for key in ("split", "extra"):
        if key in frame.attrs:
            fattrs[key] = frame.attrs[key]
    return Frame(frame.image_path, frame.image_size, lanes, lane_attrs, fattrs)


def export_dataset(frames: Iterable[Frame], out_root: str | os.PathLike[str], *, row_step: int | None = None,
                   min_points: int = 2) -> Any:
    """``lanebench export --to tusimple``: frames from any source as TuSimple label files under ``out_root``.

    Frames go to :data:`EXPORT_FILES` by their ``split`` (train -> ``label_data_0313.json``, val ->
    ``label_data_0531.json``, test -> ``test_label.json``; another split ``s`` -> ``label_data_s.json``, none ->
    ``label_data.json``), all in ``out_root``, so ``raw_file`` is the frame's image path (the images belong at
    ``out_root/<image path>``: ``lanebench export --images`` puts them there).  With train or val frames an empty
    ``label_data_0601.json`` is written too, so that ``read_dataset(out, split="train_0313_0601")`` reads the
    train split; with test frames the task template ``test_tasks_0627.json`` (no lanes, ``run_time`` 1000) is
    written beside ``test_label.json``.  Lanes are sampled as :func:`export_frame` says.  TuSimple files do not
    store an image size: frames of another size than 720 x 1280 are read back with ``read_dataset(...,
    image_size=(H, W))``.  Returns an :class:`lanebench.export.ExportReport`.
    """
    from lanebench.export import ExportReport

    out_root = Path(out_root)
    report = ExportReport(DATASET, str(out_root))
    groups: dict[str, list[Frame]] = {}
    tasks: list[Frame] = []
    sizes: set[tuple[int, int]] = set()
    for frame in frames:
        split = frame.attrs.get("split")
        name = EXPORT_FILES.get(split) or (f"label_data_{split}.json" if split else "label_data.json")
        out = export_frame(frame, row_step=row_step, min_points=min_points, label_file=name, report=report)
        groups.setdefault(name, []).append(out)
        if split == "test":
            tasks.append(Frame(out.image_path, out.image_size, (), None,
                               {"h_samples": out.attrs["h_samples"], "run_time": 1000, "label_file": _EXPORT_TASKS}))
        report.frames += 1
        report.lanes += out.num_lanes
        sizes.add(frame.image_size)
    if EXPORT_FILES["train"] in groups or EXPORT_FILES["val"] in groups:
        for name in (EXPORT_FILES["train"], EXPORT_FILES["val"], _EXPORT_EMPTY):
            groups.setdefault(name, [])
    if tasks:
        groups[_EXPORT_TASKS] = tasks
    for name, group in groups.items():
        write_label_file(group, out_root / name)
    report.files = sorted(groups)
    other = sorted(s for s in sizes if s != IMAGE_SIZE)
    if other:
        report.notes[f"frames not 720x1280 (HxW; TuSimple files hold no size: read them back with image_size=): "
                     f"{', '.join(f'{h}x{w}' for h, w in other)}"] += 1
    return report


def write_predictions(
    frames: Iterable[Frame],
    path: str | os.PathLike[str],
    gt: Iterable[Frame] | Mapping[str, Sequence[float]],
    *,
    run_time: float | None = None,
    interpolate: bool = False,
    missing: str = "error",
) -> int:
    """Write a prediction file the official ``lane.py`` accepts, one line per ground-truth frame, in GT order.

    Parameters
    ----------
    frames:
        Predicted frames, matched to the GT by ``image_path``.
    gt:
        Ground-truth frames (with ``h_samples``) or a mapping ``image_path -> h_samples``.
    run_time:
        ms per frame for frames without ``attrs["run_time"]``.
    interpolate:
        Sample lanes whose points are not on the GT rows by linear interpolation (see :func:`lanes_at_rows`).
    missing:
        What to do with a GT frame that has no prediction: ``"error"`` (default) or ``"empty"`` (write it with no
        lanes, as the official tool needs a line for every test task).

    Returns
    -------
    int
        Lines written.
    """
    if missing not in ("error", "empty"):
        raise ValueError(f"missing must be 'error' or 'empty', not {missing!r}")
    if isinstance(gt, Mapping):
        rows_of = dict(gt)
    else:
        rows_of = {}
        for g in gt:
            if "h_samples" not in g.attrs:
                raise ValueError(f"ground-truth frame {g.image_path!r} has no h_samples")
            rows_of[g.image_path] = g.attrs["h_samples"]
    preds: dict[str, Frame] = {}
    for f in frames:
        if f.image_path in preds:
            raise ValueError(f"two predictions for {f.image_path!r}")
        if f.image_path not in rows_of:
            raise ValueError(f"prediction for {f.image_path!r}, which is not in the ground truth")
        preds[f.image_path] = f
    def records() -> Iterator[dict[str, Any]]:
        for image, rows in rows_of.items():
            frame = preds.get(image)
            if frame is None:
                if missing == "error":
                    raise ValueError(f"no prediction for ground-truth frame {image!r} (pass missing='empty')")
                frame = Frame.empty(image, IMAGE_SIZE)
            yield prediction_record(frame, rows, run_time=run_time, interpolate=interpolate)

    return _write_lines(path, records())


# ---------------------------------------------------------------------------------------------------------------
# benchmark hooks (docs/architecture.md, "Adding a benchmark, step by step")


def write_prediction_files(frames: Sequence[Frame], out: str | os.PathLike[str], *,
                           gt_frames: Sequence[Frame] | None = None) -> Path:
    """Prediction frames as one JSON lines file in ground-truth order (``OUT`` itself, or ``OUT/predictions.json``
    when ``OUT`` is a folder or has no suffix); returns the file.  Frames without ``run_time`` get 0."""
    out = Path(out)
    path = out / "predictions.json" if out.is_dir() or not out.suffix else out
    path.parent.mkdir(parents=True, exist_ok=True)
    write_predictions(frames, path, gt_frames if gt_frames is not None else frames, run_time=0.0)
    return path


def read_image_list(path: str | os.PathLike[str]) -> list[Frame]:
    """The frames of a label file (the test template ``test_tasks_0627.json`` or a label file): they carry the rows
    predictions are sampled at."""
    return list(read_label_file(Path(path)))


#: How :mod:`lanebench.masks` draws a TuSimple frame's lanes: slot 1..4 in order, the points with x < 0 left out
#: (``_gen_label_for_json``).
LANEAF_DRAWING = "nonneg"


def laneaf_lane_ids(frame: Frame) -> list[int]:
    """LaneAF instance ids of a TuSimple frame (the ``"tusimple"`` label style): the slots of
    :func:`lanebench.masks.tusimple_slots` (``_gen_label_for_json``), 0 for a lane that is not drawn."""
    from lanebench.masks import tusimple_slots

    slots, exist = tusimple_slots(frame.lanes)
    ids = [0] * frame.num_lanes
    for s, (k, e) in enumerate(zip(slots, exist, strict=True)):
        if k is not None and e:
            ids[k] = s + 1
    return ids
