"""CULane: list files and ``.lines.txt`` labels <-> :class:`~lanebench.frame.Frame`.

The native layout (``ROOT`` is the dataset root)::

    ROOT/list/test.txt                  /driver_37_30frame/05181432_0203.MP4/00000.jpg      (leading '/')
    ROOT/list/train_gt.txt, val_gt.txt  /driver.../00000.jpg /laneseg_label_w16/driver.../00000.png 1 1 1 0
    ROOT/list/test_split/test0_normal.txt ... test8_night.txt   (no leading '/', some lines end in a space)
    ROOT/driver_37_30frame/05181432_0203.MP4/00000.lines.txt    one lane per line: ``x y x y ... `` (trailing space)

Reading rules (the converter is strict where the official C++ evaluator is lenient, so that bad labels are found
when a dataset is converted rather than silently scored):

* a list line is ``img``, ``img seg`` or ``img seg e1 e2 e3 e4``; a leading ``/`` and surrounding whitespace are
  dropped; blank list lines name no image and are passed over;
* the label of ``a/b/00000.jpg`` is ``ROOT/a/b/00000.lines.txt`` (the image suffix is replaced, as the C++
  evaluator does);
* every line of a ``.lines.txt`` is one lane, an empty line included (a lane with no points: the C++ evaluator
  counts it too); an odd number of coordinates, a token that is not a decimal number, NaN or infinity raise
  :class:`~lanebench.errors.LaneFormatError` naming the file and the line;
* negative x, x >= 1640 and lanes that start above the bottom row occur in the real labels and are kept as they are;
* a missing ``.lines.txt`` is an error naming the file (the C++ evaluator reads a missing file as "no lanes", which
  for ground truth hides a broken copy of the dataset); ``on_error="skip"`` skips such frames and logs them;
* with exist flags (``*_gt.txt``) the i-th line of the label goes to the i-th set flag: ``lane_attrs[i]["slot"]``
  is that flag's index (0..3).  A line's position in the file is not its slot.  When the number of set flags
  differs from the number of lines the slot of a lane is unknown and the frame is rejected
  (``LaneFormatError`` at the list line; ``on_error="skip"`` skips and logs it);
* every frame has the CULane image size ``(590, 1640)``; images are not opened;
* ``split="test"`` (or reading ``list/test.txt``) tags each frame with ``attrs["category"]`` from
  ``list/test_split/`` when that folder is present; reading a category list tags its frames with its category.

Examples
--------
>>> lanes = parse_lines_txt("-14.426 560 15.1483 550 \\n\\n", path="x.lines.txt")
>>> [lane.tolist() for lane in lanes]
[[[-14.426, 560.0], [15.1483, 550.0]], []]
>>> format_lines_txt(lanes)
'-14.426 560 15.1483 550 \\n\\n'
"""

from __future__ import annotations

import os
import posixpath
import re
from collections import defaultdict
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from lanebench.errors import LaneFormatError, OnError, SkipLog, handle
from lanebench.frame import Frame

__all__ = [
    "CATEGORIES", "DATASET", "EXPORT_OPTIONS", "IMAGE_SIZE", "SEG_FOLDER", "SPLITS", "SPLIT_LISTS", "VERSION",
    "ListEntry", "NativeRecord", "assign_slots", "export_dataset", "export_frame", "format_lane", "format_lines_txt",
    "format_list_line", "frame_to_record", "label_path_for",
    "parse_lines_txt", "parse_list", "parse_list_line", "read_categories", "read_dataset", "record_to_frame",
    "write_dataset", "write_predictions",
]

DATASET = "culane"
VERSION = "1"

#: CULane image size ``(H, W)``: every CULane image is 1640 x 590.
IMAGE_SIZE: tuple[int, int] = (590, 1640)

#: The 9 test categories: file stem in ``list/test_split/`` -> category name (``attrs["category"]``).
CATEGORIES: Mapping[str, str] = {
    "test0_normal": "normal",
    "test1_crowd": "crowd",
    "test2_hlight": "hlight",
    "test3_shadow": "shadow",
    "test4_noline": "noline",
    "test5_arrow": "arrow",
    "test6_curve": "curve",
    "test7_cross": "cross",
    "test8_night": "night",
}

#: Named splits -> list files tried in order (relative to the root).  CULane ships ``train_gt.txt`` and
#: ``val_gt.txt`` (with seg paths and exist flags) beside the plain ``train.txt`` / ``val.txt``.
SPLIT_LISTS: Mapping[str, tuple[str, ...]] = {
    "train": ("list/train_gt.txt", "list/train.txt"),
    "val": ("list/val_gt.txt", "list/val.txt"),
    "test": ("list/test.txt",),
}
#: Every split name ``read_dataset(split=...)`` accepts.
SPLITS: tuple[str, ...] = tuple(SPLIT_LISTS)

# List file stem -> split, for lists read through ``list_path``.
_STEM_SPLITS = {"train_gt": "train", "train": "train", "val_gt": "val", "val": "val", "test": "test", "test_gt": "test",
                **{stem: "test" for stem in CATEGORIES}}

# A decimal number as C++ ``istream >> double`` reads it (no NaN/inf, no hex, no '_' digit separators).
_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?", re.ASCII)


# ---------------------------------------------------------------------------------------------------------------
# .lines.txt: pure text <-> lanes


def _bad_token_reason(tokens: Sequence[str]) -> str:
    """Why ``tokens`` are not all finite decimal numbers (called only once parsing has failed)."""
    for k, tok in enumerate(tokens, start=1):
        if _NUMBER.fullmatch(tok):
            if np.isfinite(float(tok)):
                continue
            return f"coordinate {k} is {tok!r}, which overflows to infinity"
        if tok.lower().lstrip("+-") in ("nan", "inf", "infinity"):
            return f"coordinate {k} is {tok!r}: NaN and infinity are not allowed"
        return f"coordinate {k} is not a number: {tok!r}"
    return "non-ASCII characters between the numbers"  # e.g. a no-break space, which str.split() takes as a space


def _parse_lane_line(text: str, *, path: str, line: int) -> np.ndarray:
    tokens = text.split()
    if len(tokens) % 2:
        raise LaneFormatError(path, line, f"odd number of coordinates ({len(tokens)}): expected x y pairs")
    if not tokens:
        return np.empty((0, 2), dtype=np.float64)
    # numpy's float parsing also takes '1_0', 'nan', 'inf' and non-ASCII digits: rule those out cheaply first
    ok = text.isascii() and "_" not in text
    values = None
    if ok:
        try:
            values = np.array(tokens, dtype=np.float64)
        except ValueError:
            ok = False
    if not ok or not np.isfinite(values).all():
        raise LaneFormatError(path, line, _bad_token_reason(tokens))
    return values.reshape(-1, 2)


def parse_lines_txt(text: str, *, path: str = "<text>") -> list[np.ndarray]:
    """Parse the text of a CULane ``.lines.txt`` file into lanes.

    Parameters
    ----------
    text:
        The file's text: one lane per line, ``x y x y ...``.
    path:
        The file name used in error messages.

    Returns
    -------
    list of ndarray of shape (N, 2)
        One float64 array of ``(x, y)`` points per text line, in file order.  An empty (or blank) line gives a lane
        with ``N = 0``; the newline that ends the last line does not start another lane.

    Raises
    ------
    LaneFormatError
        At ``path:line`` for an odd number of coordinates, a token that is not a decimal number, NaN or infinity.

    Examples
    --------
    >>> [lane.shape for lane in parse_lines_txt("1 590 2 580 \\n3 590 \\n")]
    [(2, 2), (1, 2)]
    >>> parse_lines_txt("1 590 2 \\n", path="a.lines.txt")
    Traceback (most recent call last):
    ...
    lanebench.errors.LaneFormatError: a.lines.txt:1: odd number of coordinates (3): expected x y pairs
    """
    rows = text.split("\n")
    if rows and rows[-1] == "":
        rows.pop()
    return [_parse_lane_line(row, path=path, line=i) for i, row in enumerate(rows, start=1)]


def format_lane(lane: np.ndarray) -> str:
    """One ``.lines.txt`` line for a lane, without the newline: ``x y x y ... `` with the trailing space.

    Integral values are written without a decimal point; other values with the shortest text that parses back to
    the same double (Python ``repr``), which C++ ``istream >> double`` reads too.

    >>> format_lane(np.array([[-14.426, 560.0], [1640.0, 550.0]]))
    '-14.426 560 1640 550 '
    >>> format_lane(np.empty((0, 2)))
    ''
    """
    values = np.asarray(lane, dtype=np.float64).reshape(-1).tolist()
    if not values:
        return ""
    # every token is followed by a space, and repr writes an integral float as '590.0' (large ones as '1e+16'),
    # so ".0 " only ever ends an integral token
    return (" ".join(map(repr, values)) + " ").replace(".0 ", " ")


def format_lines_txt(lanes: Iterable[np.ndarray]) -> str:
    """The text of a ``.lines.txt`` file: one :func:`format_lane` line per lane, each ending in a newline.

    ``parse_lines_txt(format_lines_txt(lanes))`` gives back the same lanes, empty ones included.

    >>> format_lines_txt([np.array([[1.5, 590.0]]), np.empty((0, 2))])
    '1.5 590 \\n\\n'
    """
    return "".join(format_lane(lane) + "\n" for lane in lanes)


# ---------------------------------------------------------------------------------------------------------------
# list files: pure text <-> entries


@dataclass(frozen=True)
class ListEntry:
    """One row of a CULane list file.

    ``image_path`` has no leading slash; ``seg_path`` (also without) and ``exist`` (4 flags, 0 or 1) are present
    only in ``train_gt.txt`` / ``val_gt.txt`` rows; ``line`` is the row's 1-based line number.
    """

    image_path: str
    seg_path: str | None = None
    exist: tuple[int, ...] | None = None
    line: int | None = None


def _relative(token: str) -> str:
    return token[1:] if token.startswith("/") else token


def parse_list_line(text: str, *, path: str = "<list>", line: int | None = None) -> ListEntry | None:
    """Parse one list row; ``None`` for a blank row.

    >>> parse_list_line("/driver_23_30frame/a.MP4/00020.jpg /laneseg_label_w16/a.png 1 1 1 0", line=1)
    ListEntry(image_path='driver_23_30frame/a.MP4/00020.jpg', seg_path='laneseg_label_w16/a.png', \
exist=(1, 1, 1, 0), line=1)
    >>> parse_list_line("driver_37_30frame/b.MP4/00270.jpg ").image_path
    'driver_37_30frame/b.MP4/00270.jpg'
    >>> parse_list_line("a.jpg a.png 1 2 0 0", path="val_gt.txt", line=7)
    Traceback (most recent call last):
    ...
    lanebench.errors.LaneFormatError: val_gt.txt:7: exist flag 2 is '2': exist flags must be 0 or 1
    """
    tokens = text.split()
    if not tokens:
        return None
    if len(tokens) not in (1, 2, 6):
        raise LaneFormatError(path, line, f"expected 'image', 'image seg' or 'image seg e1 e2 e3 e4', "
                                          f"got {len(tokens)} fields")
    if "\x00" in text:  # no file name holds one (a UTF-16 list, a damaged file)
        raise LaneFormatError(path, line, "a NUL byte in the row: not a list of file names")
    image = _relative(tokens[0])
    if not posixpath.splitext(posixpath.basename(image))[1]:
        raise LaneFormatError(path, line, f"image path {tokens[0]!r} has no file extension")
    seg = _relative(tokens[1]) if len(tokens) > 1 else None
    exist = None
    if len(tokens) == 6:
        for k, flag in enumerate(tokens[2:], start=1):
            if flag not in ("0", "1"):
                raise LaneFormatError(path, line, f"exist flag {k} is {flag!r}: exist flags must be 0 or 1")
        exist = tuple(int(flag) for flag in tokens[2:])
    return ListEntry(image, seg, exist, line)


def parse_list(text: str, *, path: str = "<list>") -> list[ListEntry]:
    """Parse a whole list file (``test.txt``, a ``test_split`` file, ``train_gt.txt`` ...).

    >>> [e.image_path for e in parse_list("/a/00000.jpg\\n\\nb/00030.jpg \\n")]
    ['a/00000.jpg', 'b/00030.jpg']
    """
    entries = (parse_list_line(row, path=path, line=i) for i, row in enumerate(text.split("\n"), start=1))
    return [e for e in entries if e is not None]


def format_list_line(entry: ListEntry, *, leading_slash: bool = True) -> str:
    """One list row (no newline), as CULane writes it: ``/img`` or ``/img /seg e1 e2 e3 e4``.

    >>> format_list_line(ListEntry("d/a.jpg", "seg/d/a.png", (0, 1, 1, 0)))
    '/d/a.jpg /seg/d/a.png 0 1 1 0'
    >>> format_list_line(ListEntry("d/a.jpg"), leading_slash=False)
    'd/a.jpg'
    """
    slash = "/" if leading_slash else ""
    parts = [slash + entry.image_path]
    if entry.seg_path is not None:
        parts.append(slash + entry.seg_path)
    if entry.exist is not None:
        parts.extend(str(flag) for flag in entry.exist)
    return " ".join(parts)


def label_path_for(image_path: str) -> str:
    """The ``.lines.txt`` path of an image (its suffix replaced, folders kept).

    >>> label_path_for("driver_37_30frame/05181432_0203.MP4/00000.jpg")
    'driver_37_30frame/05181432_0203.MP4/00000.lines.txt'
    """
    return posixpath.splitext(image_path)[0] + ".lines.txt"


# ---------------------------------------------------------------------------------------------------------------
# records: (list entry, label text) <-> Frame


def assign_slots(exist: Sequence[int], num_lanes: int, *, path: str = "<list>", line: int | None = None) -> list[int]:
    """Slots of the lanes of a label, from the exist flags: the i-th line goes to the i-th set flag.

    >>> assign_slots((0, 1, 1, 1), 3)
    [1, 2, 3]
    >>> assign_slots((0, 1, 1, 0), 3, path="train_gt.txt", line=4)
    Traceback (most recent call last):
    ...
    lanebench.errors.LaneFormatError: train_gt.txt:4: exist flags 0 1 1 0 mark 2 lane(s) but the label has 3 line(s)
    """
    slots = [k for k, flag in enumerate(exist) if flag]
    if len(slots) != num_lanes:
        flags = " ".join(map(str, exist))
        raise LaneFormatError(path, line, f"exist flags {flags} mark {len(slots)} lane(s) but the label has "
                                          f"{num_lanes} line(s)")
    return slots


def record_to_frame(
    entry: ListEntry,
    lines_text: str,
    *,
    label_path: str = "<label>",
    list_path: str = "<list>",
    image_size: tuple[int, int] = IMAGE_SIZE,
    split: str | None = None,
    category: str | None = None,
) -> Frame:
    """Build the frame of one list entry from the text of its ``.lines.txt`` (pure).

    Parameters
    ----------
    entry:
        The list row.
    lines_text:
        The text of the entry's ``.lines.txt``.
    label_path, list_path:
        File names for error messages.
    image_size:
        ``(H, W)``; CULane's is ``(590, 1640)``.
    split, category:
        Written to ``attrs["split"]`` / ``attrs["category"]`` when given.

    Examples
    --------
    >>> f = record_to_frame(ListEntry("d/1.jpg", "s/d/1.png", (0, 1, 1, 0)), "1 590 2 580 \\n5 590 6 580 \\n")
    >>> [a["slot"] for a in f.lane_attrs], f.attrs["exist"], f.attrs["seg_path"]
    ([1, 2], [0, 1, 1, 0], 's/d/1.png')
    """
    lanes = parse_lines_txt(lines_text, path=label_path)
    lane_attrs = None
    attrs: dict[str, Any] = {}
    if split is not None:
        attrs["split"] = split
    if category is not None:
        attrs["category"] = category
    if entry.seg_path is not None:
        attrs["seg_path"] = entry.seg_path
    if entry.exist is not None:
        attrs["exist"] = list(entry.exist)
        lane_attrs = [{"slot": s} for s in assign_slots(entry.exist, len(lanes), path=list_path, line=entry.line)]
    try:
        return Frame(entry.image_path, image_size, lanes, lane_attrs, attrs)
    except ValueError as exc:
        raise LaneFormatError(list_path, entry.line, str(exc)) from exc


class NativeRecord(NamedTuple):
    """What a frame becomes in the native layout."""

    label_path: str  #: the ``.lines.txt`` path relative to the root
    lines_text: str  #: the ``.lines.txt`` text
    entry: ListEntry  #: the list row (with seg path and exist flags when the frame has them)


def _check_writable(frame: Frame) -> None:
    parts = frame.image_path.split("/")
    if ".." in parts or "" in parts:
        raise ValueError(f"Frame {frame.image_path!r}: image_path must not contain '..' or empty parts")
    if not posixpath.splitext(parts[-1])[1]:
        raise ValueError(f"Frame {frame.image_path!r}: image_path has no file extension")


def frame_to_record(frame: Frame) -> NativeRecord:
    """The native form of a frame (pure): its label path, label text and list row.

    Lanes are written in the frame's order.  A frame with ``attrs["exist"]`` must have ``attrs["seg_path"]`` too
    (a ``*_gt.txt`` row holds both) and as many lanes as set flags; lanes that carry a ``slot`` must have the slots
    the reader would give them back.  Anything else raises ``ValueError``.

    >>> rec = frame_to_record(Frame("d/1.jpg", (590, 1640), [[(1, 590), (2.5, 580)]]))
    >>> rec.label_path, rec.lines_text
    ('d/1.lines.txt', '1 590 2.5 580 \\n')
    """
    _check_writable(frame)
    exist = frame.attrs.get("exist")
    seg = frame.attrs.get("seg_path")
    name = f"Frame {frame.image_path!r}"
    if exist is not None:
        exist = tuple(int(v) for v in exist)
        if len(exist) != 4 or set(exist) - {0, 1}:
            raise ValueError(f"{name}: exist must be 4 flags of 0 or 1, got {list(exist)}")
        if seg is None:
            raise ValueError(f"{name}: has exist flags but no seg_path (a *_gt.txt row needs both)")
        try:
            expected = assign_slots(exist, frame.num_lanes)
        except LaneFormatError as exc:
            raise ValueError(f"{name}: {exc.reason}") from None
        slots = [a.get("slot") for a in frame.lane_attrs]
        if any(s is not None and s != e for s, e in zip(slots, expected, strict=True)):
            raise ValueError(f"{name}: lane slots {slots} do not follow the exist flags {list(exist)} "
                             f"(the i-th lane must have the slot of the i-th set flag: {expected})")
    entry = ListEntry(frame.image_path, seg, exist)
    return NativeRecord(label_path_for(frame.image_path), format_lines_txt(frame.lanes), entry)


# ---------------------------------------------------------------------------------------------------------------
# file I/O


def _read_text(path: Path) -> str:
    from lanebench.textio import read_text  # a byte that is not UTF-8: an error naming the file and line

    return read_text(path, newline="")  # keep '\r' as C++ getline does (it is whitespace)


def read_categories(root: str | os.PathLike[str]) -> dict[str, str]:
    """``image_path -> category`` from the 9 ``ROOT/list/test_split/*.txt`` files that exist ({} if none).

    Other files in that folder are not read.  An image listed in two categories raises ``LaneFormatError``.
    """
    folder = Path(root) / "list" / "test_split"
    found: dict[str, tuple[str, str, int | None]] = {}
    for stem, category in CATEGORIES.items():
        path = folder / f"{stem}.txt"
        if not path.is_file():
            continue
        for entry in parse_list(_read_text(path), path=str(path)):
            seen = found.get(entry.image_path)
            if seen is not None:
                raise LaneFormatError(str(path), entry.line, f"{entry.image_path} is also in category {seen[0]!r} "
                                                             f"({seen[1]}:{seen[2]}); categories must be disjoint")
            found[entry.image_path] = (category, str(path), entry.line)
    return {image: cat for image, (cat, _, _) in found.items()}


def _resolve_list(root: Path, list_path: str | os.PathLike[str] | None, split: str | None) -> Path:
    if list_path is not None:
        path = Path(list_path)
        return path if path.is_absolute() else root / path
    if split is None:
        raise ValueError("give list_path or split (one of: " + ", ".join(SPLITS) + ")")
    if split not in SPLITS:
        raise ValueError(f"unknown CULane split {split!r}; choose one of: {', '.join(SPLITS)}")
    candidates = [root / rel for rel in SPLIT_LISTS[split]]
    for path in candidates:
        if path.is_file():
            return path
    raise FileNotFoundError(f"no list file for split {split!r}: tried {', '.join(map(str, candidates))}")


def read_dataset(
    root: str | os.PathLike[str],
    *,
    list_path: str | os.PathLike[str] | None = None,
    split: str | None = None,
    on_error: OnError = "raise",
    log: SkipLog | None = None,
    image_size: tuple[int, int] = IMAGE_SIZE,
) -> Iterator[Frame]:
    """Stream the frames of a CULane list, in list order.

    Parameters
    ----------
    root:
        The dataset root (the folder holding ``list/`` and the ``driver_*`` folders).
    list_path:
        A list file; a relative path is taken from ``root``.  Its name gives the split (``train_gt.txt`` -> train,
        ``test.txt`` and the ``test_split`` files -> test); a category file tags its frames with its category.
    split:
        ``train``, ``val`` or ``test`` (see :data:`SPLIT_LISTS`) when ``list_path`` is not given; with
        ``list_path`` it only sets ``attrs["split"]``.
    on_error:
        ``"raise"`` (default) stops at the first malformed frame; ``"skip"`` records it in ``log`` and goes on.
    log:
        The :class:`~lanebench.errors.SkipLog` that ``on_error="skip"`` fills.
    image_size:
        ``(H, W)`` of every frame; CULane's is ``(590, 1640)``.

    Yields
    ------
    Frame
        With ``split``, ``category`` (test frames, when ``list/test_split/`` exists), ``seg_path`` and ``exist``
        (``*_gt.txt`` rows) in ``attrs`` and ``slot`` per lane when the row has exist flags.

    Raises
    ------
    LaneFormatError
        For a malformed list row or label, a missing label, or exist flags that disagree with the label (with
        ``on_error="raise"``), and for an image listed in two categories.
    """
    root = Path(root)
    path = _resolve_list(root, list_path, split)
    spath = str(path)
    stem = path.stem
    if split is None:
        split = _STEM_SPLITS.get(stem)
    fixed_category = CATEGORIES.get(stem)
    categories: Mapping[str, str] = {}
    if fixed_category is None and (split == "test" or path.resolve() == (root / "list" / "test.txt").resolve()):
        categories = read_categories(root)
    for lineno, row in enumerate(_read_text(path).split("\n"), start=1):
        try:
            entry = parse_list_line(row, path=spath, line=lineno)
            if entry is None:
                continue
            label = label_path_for(entry.image_path)
            label_file = root / label
            try:
                text = _read_text(label_file)
            except FileNotFoundError:
                raise LaneFormatError(str(label_file), None, f"label file not found (listed at {spath}:{lineno})",
                                      kind="label file not found") from None
            except UnicodeDecodeError as exc:
                raise LaneFormatError(str(label_file), None, f"not UTF-8 text: {exc.reason}") from None
            yield record_to_frame(entry, text, label_path=str(label_file), list_path=spath,
                                  image_size=image_size, split=split,
                                  category=fixed_category or categories.get(entry.image_path))
        except LaneFormatError as exc:
            handle(exc, on_error, log)


def _write_text(root: Path, path: Path, text: str) -> None:
    # Every output through lanebench.outputs: atomic, never through a link planted below root.
    from lanebench.outputs import make_dirs, write_text

    make_dirs(root, path.parent)
    write_text(path, text)


def write_predictions(frames: Iterable[Frame], out_root: str | os.PathLike[str]) -> int:
    """Write one ``.lines.txt`` per frame under ``out_root`` as the official C++ evaluator reads predictions.

    The layout is the dataset's (``OUT/driver_.../00000.lines.txt``), so ``evaluate -d OUT/ -l list/test.txt``
    finds every file.  Lanes are written as they are, in order; an empty lane becomes an empty line, which the
    C++ evaluator counts as a detection.  No list file is written.  Returns the number of files written.
    """
    out_root = Path(out_root)
    count = 0
    for frame in frames:
        _check_writable(frame)
        _write_text(out_root, out_root / label_path_for(frame.image_path), format_lines_txt(frame.lanes))
        count += 1
    return count


def _list_files(split: str | None, entries: list[ListEntry]) -> dict[str, list[str]]:
    """The list files of one split: the plain list, plus ``<split>_gt.txt`` when every row has exist flags."""
    name = split if split is not None else "frames"
    files = {f"list/{name}.txt": [format_list_line(ListEntry(e.image_path)) for e in entries]}
    if all(e.exist is not None for e in entries):
        files[f"list/{name}_gt.txt"] = [format_list_line(e) for e in entries]
    return files


def write_dataset(frames: Iterable[Frame], out_root: str | os.PathLike[str]) -> int:
    """Write frames in the CULane layout under ``out_root``; return the number of frames written.

    * ``OUT/<image stem>.lines.txt`` per frame (see :func:`frame_to_record`);
    * per ``attrs["split"]``: ``OUT/list/<split>.txt`` (``/img`` rows), and ``OUT/list/<split>_gt.txt``
      (``/img /seg e1 e2 e3 e4``) when every frame of that split has exist flags (train and val in CULane;
      ``split="test"`` reads ``test.txt`` only, so read a ``test_gt.txt`` through ``list_path``);
      frames without a split go to ``OUT/list/frames.txt``;
    * ``OUT/list/test_split/<stem>.txt`` (rows without the leading slash) for frames with a ``category``.

    Images are not copied.  ``read_dataset(OUT, split=...)`` gives the frames back.
    """
    out_root = Path(out_root)
    by_split: dict[str | None, list[ListEntry]] = defaultdict(list)
    by_category: dict[str, list[str]] = defaultdict(list)
    stems = {name: stem for stem, name in CATEGORIES.items()}
    count = 0
    for frame in frames:
        rec = frame_to_record(frame)
        _write_text(out_root, out_root / rec.label_path, rec.lines_text)
        by_split[frame.attrs.get("split")].append(rec.entry)
        category = frame.attrs.get("category")
        if category is not None:
            if category not in stems:
                raise ValueError(f"Frame {frame.image_path!r}: unknown CULane category {category!r}")
            by_category[stems[category]].append(frame.image_path)
        count += 1
    for split, entries in by_split.items():
        for rel, rows in _list_files(split, entries).items():
            _write_text(out_root, out_root / rel, "".join(row + "\n" for row in rows))
    for stem, images in by_category.items():
        _write_text(out_root, out_root / "list" / "test_split" / f"{stem}.txt",
                    "".join(image + "\n" for image in images))
    return count


# ---------------------------------------------------------------------------------------------------------------
# export: frames from any source -> the CULane layout

#: The folder of the instance masks (``laneseg_label_w16``: lanes drawn 16 px wide).
SEG_FOLDER = "laneseg_label_w16"
SEG_WIDTH = 16
#: The ``lanebench export`` options this export takes.
EXPORT_OPTIONS: tuple[str, ...] = ("row_step", "min_points", "masks")
#: Ego position (:func:`lanebench.export.ego_positions`) -> CULane slot: the outer left, left, right and outer right
#: lines of the ego lane's neighbourhood, the order of the exist flags and of the mask values 1..4.
_SLOT_OF_POSITION = {-2: 0, -1: 1, 1: 2, 2: 3}
_NOTE_CATEGORY = "category attributes that are not CULane test categories left out"


def _slots_of(frame: Frame, lanes: Sequence[np.ndarray], kept: Sequence[int]) -> list[int | None]:
    """CULane slots of the kept lanes: the frame's own (read from CULane), else by ego position."""
    from lanebench.export import ego_positions

    own = [frame.lane_attrs[i].get("slot") for i in kept]
    if own and all(isinstance(s, int) and 0 <= s < 4 for s in own) and len(set(own)) == len(own):
        return list(own)
    return [_SLOT_OF_POSITION.get(p) if p is not None else None for p in ego_positions(lanes, frame.image_size)]


def export_frame(frame: Frame, *, row_step: int | None = 10, min_points: int = 2, report: Any = None) -> Frame:
    """A frame from any source as a CULane train/val/test frame: resampled lanes in slots, exist flags, seg path.

    * ``row_step`` (default 10, the spacing of CULane's labels): each lane becomes its points at the rows
      ``0, row_step, 2 row_step, ...`` that it reaches (:func:`lanebench.export.sample_rows`: linear
      interpolation, never extrapolated), bottom-up as CULane writes them.  ``row_step=None`` or 0 keeps the
      lane's own points, only turned bottom-up when drawn top-down.  x is not clipped: negative x and x beyond
      the image are written as CULane's own labels have them;
    * a lane left with fewer than ``min_points`` points is left out (``report``);
    * slots (0..3: outer left, left, right, outer right): the lanes' own ``slot`` attributes when they have
      distinct ones (a frame read from CULane), else from where each lane meets the bottom row
      (:func:`lanebench.export.ego_positions`); lanes beyond the 4 slots are left out (``report``).  Lanes are
      written in slot order with the exist flags and ``seg_path`` ``laneseg_label_w16/<image stem>.png``.

    >>> f = Frame("a/1.jpg", (100, 200), [[(150.0, 99.0), (120.0, 40.0)], [(20.0, 60.0), (60.0, 95.0)]])
    >>> g = export_frame(f, row_step=20)
    >>> [a["slot"] for a in g.lane_attrs], g.attrs["exist"], g.lanes[0].tolist()
    ([1, 2], [0, 1, 1, 0], [[42.85714285714286, 80.0], [20.0, 60.0]])
    """
    from lanebench.export import REASON_SHORT, REASON_SLOTS, lane_on_rows, step_rows

    h, _ = frame.image_size
    rows = step_rows(h, int(row_step)) if row_step else None
    lanes, kept = [], []
    for i, lane in enumerate(frame.lanes):
        if rows is not None:
            pts = lane_on_rows(lane, rows, bottom_up=True)
        else:
            pts = lane[::-1] if len(lane) and lane[0, 1] < lane[-1, 1] else lane
        if len(pts) < min_points:
            if report is not None:
                report.drop(frame.image_path, i, REASON_SHORT)
            continue
        lanes.append(np.asarray(pts))
        kept.append(i)
    slots = _slots_of(frame, lanes, kept)
    pairs = []
    for lane, i, slot in zip(lanes, kept, slots, strict=True):
        if slot is None:
            if report is not None:
                report.drop(frame.image_path, i, REASON_SLOTS)
            continue
        pairs.append((slot, lane))
    pairs.sort(key=lambda p: p[0])
    exist = [0, 0, 0, 0]
    for slot, _ in pairs:
        exist[slot] = 1
    attrs: dict[str, Any] = {"exist": exist,
                             "seg_path": f"{SEG_FOLDER}/{posixpath.splitext(frame.image_path)[0]}.png"}
    if "split" in frame.attrs:
        attrs["split"] = frame.attrs["split"]
    category = frame.attrs.get("category")
    if category is not None:
        if category in CATEGORIES.values():
            attrs["category"] = category
        elif report is not None:
            report.notes[_NOTE_CATEGORY] += 1
    return Frame(frame.image_path, frame.image_size, [p[1] for p in pairs], [{"slot": p[0]} for p in pairs], attrs)


def _write_png(root: Path, rel: str, image: np.ndarray) -> None:
    import cv2

    from lanebench.outputs import make_dirs, safe_join, write_bytes

    path = safe_join(root, rel)
    ok, data = cv2.imencode(".png", image)
    if not ok:
        raise ValueError(f"could not encode {path}")
    make_dirs(root, path.parent)
    write_bytes(path, data.tobytes())


def export_dataset(frames: Iterable[Frame], out_root: str | os.PathLike[str], *, row_step: int | None = 10,
                   min_points: int = 2, masks: bool = True) -> Any:
    """``lanebench export --to culane``: frames from any source in the CULane layout under ``out_root``.

    Each frame as :func:`export_frame` makes it, written by :func:`write_dataset`: ``<image stem>.lines.txt``,
    ``list/<split>.txt`` and ``list/<split>_gt.txt`` (``/img /seg e1 e2 e3 e4``; frames without a split in
    ``list/frames.txt``), ``list/test_split/`` for CULane categories; and, with ``masks``, the instance mask
    ``laneseg_label_w16/<image stem>.png`` of the frame's size: each lane drawn 16 px wide with the value
    slot + 1 (1..4, the order of the exist flags: what SCNN's and its successors' CULane loaders assume), 0
    elsewhere (:func:`lanebench.masks.draw_lanes`).  Returns an :class:`lanebench.export.ExportReport`.
    """
    from lanebench.export import ExportReport
    from lanebench.masks import draw_lanes

    out_root = Path(out_root)
    report = ExportReport(DATASET, str(out_root))
    splits: set[str] = set()

    def prepared() -> Iterator[Frame]:
        for frame in frames:
            out = export_frame(frame, row_step=row_step, min_points=min_points, report=report)
            if masks:
                values = [a["slot"] + 1 for a in out.lane_attrs]
                _write_png(out_root, out.attrs["seg_path"], draw_lanes(out.image_size, out.lanes, values,
                                                                       thickness=SEG_WIDTH))
            report.frames += 1
            report.lanes += out.num_lanes
            splits.add(out.attrs.get("split") or "frames")
            yield out

    write_dataset(prepared(), out_root)
    report.files = [f"list/{s}.txt, list/{s}_gt.txt" for s in sorted(splits)] + ["<image stem>.lines.txt"]
    if masks:
        report.files.append(f"{SEG_FOLDER}/<image stem>.png")
    return report


# ---------------------------------------------------------------------------------------------------------------
# benchmark hooks (docs/architecture.md, "Adding a benchmark, step by step")


def write_prediction_files(frames: Iterable[Frame], out: str | os.PathLike[str], *,
                           gt_frames: Iterable[Frame] | None = None) -> Path:
    """Prediction frames as ``OUT/<image stem>.lines.txt`` (what ``lanebench evaluate culane --pred`` reads);
    returns the folder.  ``gt_frames`` is not needed."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_predictions(frames, out)
    return out


def read_image_list(path: str | os.PathLike[str]) -> list[Frame]:
    """The images of a list file (``list/test.txt``) as frames without lanes, to predict on (no label is read)."""
    p = Path(path)
    from lanebench.textio import read_text

    entries = parse_list(read_text(p), path=str(p))
    return [Frame.empty(e.image_path, IMAGE_SIZE) for e in entries]


#: How :mod:`lanebench.masks` draws a CULane frame's lanes (``cv2.line`` between consecutive points, thickness 16):
#: the closest reproduction of the official ``laneseg_label_w16`` PNGs available without those files.
LANEAF_DRAWING = "polyline"


def laneaf_lane_ids(frame: Frame) -> list[int]:
    """LaneAF instance ids of a CULane frame (the ``"culane"`` label style): slot + 1, from ``lane_attrs[i]["slot"]``
    (set from the exist flags) or else from ``attrs["exist"]`` (the i-th lane takes the i-th set flag); without
    either, 1, 2, ... in file order."""
    from lanebench.masks import IGNORE, order_ids

    n = frame.num_lanes
    if n and all("slot" in a for a in frame.lane_attrs):
        ids = [int(a["slot"]) + 1 for a in frame.lane_attrs]
        if min(ids) < 1 or max(ids) >= IGNORE:
            raise ValueError(f"Frame {frame.image_path!r}: CULane slots must be in [0, 254), got {ids}")
        return ids
    exist = frame.attrs.get("exist")
    if exist is not None:
        slots = [k for k, flag in enumerate(exist) if flag]
        if len(slots) == n:
            return [k + 1 for k in slots]
    return order_ids(frame)
