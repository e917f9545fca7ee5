"""OpenLane (2D lanes): per-frame JSON labels and list files <-> :class:`~lanebench.frame.Frame`.

OpenLane (OpenDriveLab, 200k Waymo front-camera frames, 1920 x 1280) labels every frame with one JSON file
(``anno_criterion/Lane/README.md`` of OpenDriveLab/OpenLane)::

    {"intrinsic": [3x3], "extrinsic": [4x4], "file_path": "validation/segment-.../152268801497018700.jpg",
     "lane_lines": [{"category": 20, "visibility": [n], "uv": [[u1, u2, ...], [v1, v2, ...]],
                     "xyz": [[x...], [y...], [z...]], "attribute": 0, "track_id": 1}, ...]}

The native layout (``ROOT`` is the annotation folder, ``lane3d_1000/`` or ``lane3d_300/``; the images live in a
sibling ``images/`` folder with the same relative paths)::

    ROOT/training/segment-xxx/152268801497018700.json
    ROOT/validation/segment-xxx/152268801497018700.json
    ROOT/test/1000_curve.txt, 1000_night.txt, ...   (lane3d_300: curve.txt, ...) one image path per line,
                                                     e.g. validation/segment-xxx/152268801497018700.jpg

A list entry names an image relative to ``ROOT``; its label is the entry with the suffix replaced by ``.json``
(as the official 2D evaluator builds it: ``substr(0, find_last_of(".")) + ".json"``).  Predictions use the same
format (``{"file_path", "lane_lines": [{"category", "uv"}]}``) and layout.

Reading rules (strict, so that bad labels are found when a dataset is converted; the evaluator reads with the
official tool's lenient rules instead, :mod:`lanebench.evaluators.openlane2d_io`):

* ``image_path`` is the list entry (or, without a list, the label's path under ``ROOT`` with ``.jpg``);
  ``attrs["file_path"]`` keeps the JSON's own ``file_path``;
* every lane of ``lane_lines`` is kept, in file order, with its points in file order (``uv`` columns; the
  evaluator sorts them by v, the converter does not), lanes of 0 or 1 point included (the evaluator skips them);
* per lane: ``category`` (the number as written) and ``category_name`` (:data:`CATEGORY_NAMES`), ``attribute``
  and ``attribute_name`` (:data:`ATTRIBUTE_NAMES`), ``track_id``, ``visibility`` and ``xyz`` when present; any other
  key in ``extra``; ``uv_int`` when coordinates were written as JSON integers (True: all of them; else
  ``[u indices, v indices]``), so that they are written back so;
* per frame: ``file_path``, ``intrinsic``, ``extrinsic`` when present, other keys in ``extra``,
  ``lane_lines_absent`` when the file has no ``lane_lines`` key, ``split`` and ``scenario`` (the test case list
  the frame was read from, :data:`SCENARIOS`);
* a ``uv`` that is not two lists of the same length of finite numbers, a missing label, invalid JSON: a
  :class:`~lanebench.errors.LaneFormatError` naming the file (and the lane);
* every frame is 1920 x 1280 (``image_size=(1280, 1920)``); images are not opened.

``frame_to_record(record_to_frame(d))`` gives ``d`` back (same keys, values and number types).

Examples
--------
>>> rec = {"file_path": "validation/s/1.jpg", "lane_lines": [{"uv": [[10.5, 12], [700, 710]], "category": 20}]}
>>> f = record_to_frame(rec, image_path="s/1.jpg")
>>> f.lanes[0].tolist(), f.lane_attrs[0]["category_name"]
([[10.5, 700.0], [12.0, 710.0]], 'left-curbside')
>>> frame_to_record(f) == rec
True
"""

from __future__ import annotations

import json
import os
from collections import defaultdict
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from lanebench.errors import LaneFormatError, OnError, SkipLog, handle
from lanebench.frame import Frame
from lanebench.textio import loads_json, read_text

__all__ = [
    "ATTRIBUTE_NAMES", "CATEGORY_NAMES", "DATASET", "IMAGE_SIZE", "SCENARIOS", "SCENARIO_TITLES", "SPLITS",
    "VERSION", "frame_to_record", "laneaf_prediction", "label_path_for", "read_dataset", "read_image_list",
    "read_label", "read_list", "record_to_frame", "scenario_list_names", "write_dataset", "write_prediction_files",
    "write_predictions",
]

DATASET = "openlane2d"
VERSION = "1"

#: Every OpenLane image is 1920 x 1280 (``(H, W)``): the Waymo front camera.
IMAGE_SIZE: tuple[int, int] = (1280, 1920)

#: Lane categories as OpenLane's ``anno_criterion/Lane/README.md`` names them (its spelling, 'unkown' included).
CATEGORY_NAMES: Mapping[int, str] = {
    0: "unkown", 1: "white-dash", 2: "white-solid", 3: "double-white-dash", 4: "double-white-solid",
    5: "white-ldash-rsolid", 6: "white-lsolid-rdash", 7: "yellow-dash", 8: "yellow-solid", 9: "double-yellow-dash",
    10: "double-yellow-solid", 11: "yellow-ldash-rsolid", 12: "yellow-lsolid-rdash", 20: "left-curbside",
    21: "right-curbside",
}
#: Left-right attribute of the four main lanes (0: none of them), as the README names them.
ATTRIBUTE_NAMES: Mapping[int, str] = {1: "left-left", 2: "left", 3: "right", 4: "right-right"}

#: The six test scenarios (``lane3d_1000/test/1000_<name>.txt``), in the order of OpenLane's README.
SCENARIOS: tuple[str, ...] = ("up_down", "curve", "extreme_weather", "night", "intersection", "merge_split")
#: How papers title them (PersFormer's table).
SCENARIO_TITLES: Mapping[str, str] = {
    "up_down": "Up & Down", "curve": "Curve", "extreme_weather": "Extreme Weather", "night": "Night",
    "intersection": "Intersection", "merge_split": "Merge & Split",
}
#: Splits ``read_dataset(split=...)`` accepts: the two label folders, and the test scenarios (their lists).
SPLITS: tuple[str, ...] = ("training", "validation", "test")

_LANE_KEYS = ("uv", "category", "attribute", "track_id", "visibility", "xyz")
_FRAME_KEYS = ("file_path", "lane_lines", "intrinsic", "extrinsic")


def scenario_list_names(scenario: str) -> tuple[str, str]:
    """The list file names of a scenario under ``test/``: ``lane3d_1000``'s and ``lane3d_300``'s.

    >>> scenario_list_names("curve")
    ('1000_curve.txt', 'curve.txt')
    """
    if scenario not in SCENARIOS:
        raise ValueError(f"unknown OpenLane scenario {scenario!r}; choose one of: {', '.join(SCENARIOS)}")
    return f"1000_{scenario}.txt", f"{scenario}.txt"


def label_path_for(image_path: str) -> str:
    """The label of an image entry, as the official evaluator names it (suffix after the last ``.`` -> ``.json``).

    >>> label_path_for("validation/segment-1/152268801497018700.jpg")
    'validation/segment-1/152268801497018700.json'
    """
    cut = image_path.rfind(".")
    return (image_path if cut < 0 else image_path[:cut]) + ".json"


# ---------------------------------------------------------------------------------------------------------------
# pure record <-> frame
# ---------------------------------------------------------------------------------------------------------------


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _parse_uv(uv: Any, *, path: str, lane: int) -> tuple[np.ndarray, Any]:
    if not (isinstance(uv, list) and len(uv) == 2 and all(isinstance(r, list) for r in uv)):
        raise LaneFormatError(path, None, f"lane {lane}: 'uv' must be two lists [[u...], [v...]]",
                              kind="uv is not two lists")
    us, vs = uv
    if len(us) != len(vs):
        raise LaneFormatError(path, None, f"lane {lane}: 'uv' has {len(us)} u values but {len(vs)} v values",
                              kind="uv rows of different lengths")
    if not all(_is_number(v) for v in us) or not all(_is_number(v) for v in vs):
        raise LaneFormatError(path, None, f"lane {lane}: 'uv' holds a value that is not a number",
                              kind="uv value not a number")
    try:
        pts = np.array([us, vs], dtype=np.float64).T.reshape(-1, 2)
    except OverflowError:  # an integer with hundreds of digits
        raise LaneFormatError(path, None, f"lane {lane}: 'uv' holds an integer too large for a float",
                              kind="uv not finite") from None
    if not np.isfinite(pts).all():
        raise LaneFormatError(path, None, f"lane {lane}: 'uv' holds NaN or infinity", kind="uv not finite")
    iu = [i for i, v in enumerate(us) if isinstance(v, int)]
    iv = [i for i, v in enumerate(vs) if isinstance(v, int)]
    if us and len(iu) == len(us) and len(iv) == len(vs):
        return pts, True
    return pts, [iu, iv] if iu or iv else None


def record_to_frame(record: Mapping[str, Any], *, image_path: str, path: str = "<label>",
                    image_size: tuple[int, int] = IMAGE_SIZE, split: str | None = None,
                    scenario: str | None = None) -> Frame:
    """One label (the parsed JSON object) as a :class:`Frame` (see the module docstring for the attributes).

    Raises :class:`LaneFormatError` naming ``path`` when the record is not an object, ``lane_lines`` is not a
    list of objects, or a ``uv`` is malformed.
    """
    if not isinstance(record, Mapping):
        raise LaneFormatError(path, None, "the label is not a JSON object", kind="label is not a JSON object")
    attrs: dict[str, Any] = {}
    for key in ("file_path", "intrinsic", "extrinsic"):
        if key in record:
            attrs[key] = record[key]
    extra = {k: v for k, v in record.items() if k not in _FRAME_KEYS}
    if extra:
        attrs["extra"] = extra
    if split is not None:
        attrs["split"] = split
    if scenario is not None:
        attrs["scenario"] = scenario
    lane_lines = record.get("lane_lines")
    if "lane_lines" not in record:
        attrs["lane_lines_absent"] = True
        lane_lines = []
    if not isinstance(lane_lines, list):
        raise LaneFormatError(path, None, "'lane_lines' is not a list", kind="lane_lines is not a list")
    lanes, lane_attrs = [], []
    for j, lane in enumerate(lane_lines):
        if not isinstance(lane, Mapping):
            raise LaneFormatError(path, None, f"lane {j} is not a JSON object", kind="lane is not a JSON object")
        if "uv" not in lane:
            raise LaneFormatError(path, None, f"lane {j} has no 'uv'", kind="lane without uv")
        pts, all_int = _parse_uv(lane["uv"], path=path, lane=j)
        la: dict[str, Any] = {}
        if "category" in lane:
            cat = lane["category"]
            if not _is_number(cat):
                raise LaneFormatError(path, None, f"lane {j}: 'category' is not a number: {cat!r}",
                                      kind="category not a number")
            try:
                name = CATEGORY_NAMES.get(int(cat)) if float(cat) == int(cat) else None
            except (OverflowError, ValueError):  # a huge integer, infinity or NaN
                raise LaneFormatError(path, None, f"lane {j}: 'category' is not a finite number a float can hold: "
                                      f"{str(cat)[:20]}{'...' if len(str(cat)) > 20 else ''}",
                                      kind="category not a number") from None
            la["category"] = cat
            if name is not None:
                la["category_name"] = name
        if "attribute" in lane:
            la["attribute"] = lane["attribute"]
            if lane["attribute"] in ATTRIBUTE_NAMES:
                la["attribute_name"] = ATTRIBUTE_NAMES[lane["attribute"]]
        for key in ("track_id", "visibility", "xyz"):
            if key in lane:
                la[key] = lane[key]
        if all_int:
            la["uv_int"] = all_int
        lane_extra = {k: v for k, v in lane.items() if k not in _LANE_KEYS}
        if lane_extra:
            la["extra"] = lane_extra
        lanes.append(pts)
        lane_attrs.append(la)
    return Frame(image_path, image_size, lanes, lane_attrs, attrs)


def _uv_lists(lane: np.ndarray, as_int: Any) -> list[list[float]]:
    """``uv`` rows; ``as_int`` (the ``uv_int`` attribute): True (every value an integer) or ``[u indices, v
    indices]`` of the values written as integers."""
    rows: list[list[Any]] = [lane[:, 0].tolist(), lane[:, 1].tolist()]
    if as_int is True:
        as_int = [range(len(lane)), range(len(lane))]
    if as_int:
        for row, idx in zip(rows, as_int, strict=True):
            for i in idx:
                if i < len(row) and row[i] == int(row[i]):
                    row[i] = int(row[i])
    return rows


def frame_to_record(frame: Frame, *, default_category: int | None = None) -> dict[str, Any]:
    """The label JSON object of a frame: the inverse of :func:`record_to_frame`.

    A lane without a ``category`` attribute gets ``default_category`` (or none when that is None: the official
    evaluator's category check then reads garbage, so write predictions with a category).  ``file_path``
    defaults to the image path.
    """
    a = frame.attrs
    rec: dict[str, Any] = {}
    for key in ("intrinsic", "extrinsic"):
        if key in a:
            rec[key] = a[key]
    rec["file_path"] = a.get("file_path", frame.image_path)
    lanes = []
    for lane, la in zip(frame.lanes, frame.lane_attrs, strict=True):
        out: dict[str, Any] = {"uv": _uv_lists(lane, la.get("uv_int"))}
        if "category" in la:
            out["category"] = la["category"]
        elif default_category is not None:
            out["category"] = default_category
        for key in ("attribute", "track_id", "visibility", "xyz"):
            if key in la:
                out[key] = la[key]
        out.update(la.get("extra", {}))
        lanes.append(out)
    if not (a.get("lane_lines_absent") and not lanes):
        rec["lane_lines"] = lanes
    rec.update(a.get("extra", {}))
    return rec


# ---------------------------------------------------------------------------------------------------------------
# files
# ---------------------------------------------------------------------------------------------------------------


def read_label(path: str | os.PathLike[str], **kwargs: Any) -> Frame:
    """Read one label file strictly (:func:`record_to_frame`'s keywords; ``image_path`` is required)."""
    spath = str(path)
    try:
        text = read_text(spath)  # a byte that is not UTF-8: LaneFormatError naming file and line
    except FileNotFoundError:
        raise LaneFormatError(spath, None, "label file not found", kind="label file not found") from None
    # finite: the record's other values (intrinsic, extrinsic, xyz, ...) are kept in the index, strict JSON
    record = loads_json(text, path=spath, line=None, finite=True)
    return record_to_frame(record, path=spath, **kwargs)


def read_list(path: str | os.PathLike[str]) -> list[tuple[int, str]]:
    """``(line number, entry)`` of a list file: entries stripped of whitespace and a leading ``/``; blank lines
    are passed over (``FileNotFoundError`` when the file does not exist)."""
    text = read_text(path)  # universal newlines, as open() read it; bytes that are not UTF-8 name their line
    out = []
    for lineno, row in enumerate(text.split("\n"), start=1):
        entry = row.strip().lstrip("/")
        if entry:
            out.append((lineno, entry))
    return out


def _find_scenario_list(root: Path, scenario: str) -> Path | None:
    for name in scenario_list_names(scenario):
        p = root / "test" / name
        if p.is_file():
            return p
    return None


def _walk_labels(folder: Path) -> list[str]:
    out = []
    for dirpath, dirnames, filenames in os.walk(folder):
        dirnames.sort()
        for name in sorted(filenames):
            if name.endswith(".json"):
                out.append(os.path.join(dirpath, name))
    return out


def read_dataset(
    root: str | os.PathLike[str],
    *,
    list_path: str | os.PathLike[str] | None = None,
    split: str | None = None,
    on_error: OnError = "raise",
    log: SkipLog | None = None,
    image_size: tuple[int, int] = IMAGE_SIZE,
) -> Iterator[Frame]:
    """Stream the frames of an OpenLane annotation folder.

    Parameters
    ----------
    root:
        The annotation folder (``lane3d_1000/``).
    list_path:
        A list of image entries (relative to ``root``; a relative ``list_path`` is looked for under ``root``, then
        from the working folder).  A
        scenario list (``test/1000_curve.txt`` ...) tags its frames with ``attrs["scenario"]``.
    split:
        Without ``list_path``: ``training`` / ``validation`` (every label under ``root/<split>/``, in sorted
        order) or ``test`` (the six scenario lists under ``root/test/``, frames tagged with their scenario; an
        image in two scenarios is read once per scenario).  With ``list_path`` it only sets ``attrs["split"]``.
    on_error, log:
        ``"raise"`` stops at the first bad label; ``"skip"`` records it in ``log`` (a :class:`SkipLog`).
    image_size:
        ``(H, W)`` of every frame (OpenLane's is ``(1280, 1920)``).
    """
    root = Path(root)
    jobs: list[tuple[str, str, str | None, str | None]] = []  # (label file, image path, scenario, where listed)
    if list_path is not None:
        lp = Path(list_path)
        if not lp.is_absolute() and (root / lp).is_file():
            lp = root / lp  # relative to the root first, then to the working folder
        if not lp.is_file():
            raise LaneFormatError(str(list_path), None, "list file not found", kind="list file not found")
        stem = lp.stem[5:] if lp.stem.startswith("1000_") else lp.stem
        scenario = stem if stem in SCENARIOS else None
        lists = [(lp, scenario)]
    elif split in ("training", "validation"):
        lists = []
        for f in _walk_labels(root / split):
            rel = os.path.relpath(f, root).replace(os.sep, "/")
            jobs.append((f, rel[: -len(".json")] + ".jpg", None, None))
    elif split == "test":
        lists = []
        for s in SCENARIOS:
            p = _find_scenario_list(root, s)
            if p is not None:
                lists.append((p, s))
        if not lists:
            raise FileNotFoundError(f"no scenario list under {root / 'test'} (expected e.g. 1000_curve.txt)")
    elif split is None:
        raise ValueError("give list_path or split (one of: " + ", ".join(SPLITS) + ")")
    else:
        raise ValueError(f"unknown OpenLane split {split!r}; choose one of: {', '.join(SPLITS)}")
    for lp, scenario in lists:
        for lineno, entry in read_list(lp):
            jobs.append((str(root / label_path_for(entry)), entry, scenario, f"{lp}:{lineno}"))
    for label, image_path, scenario, where in jobs:
        try:
            if not os.path.isfile(label):
                raise LaneFormatError(label, None, "label file not found" + (f" (listed at {where})" if where
                                                                              else ""), kind="label file not found")
            yield read_label(label, image_path=image_path, image_size=image_size, split=split, scenario=scenario)
        except LaneFormatError as exc:
            handle(exc, on_error, log)


def _write_json(root: Path, image_path: str, obj: Any) -> None:
    """Write ``obj`` as the label of ``image_path`` below ``root``; an image path with ``..`` or absolute is
    refused (it comes from the input), and no folder link planted below ``root`` is followed."""
    from lanebench.outputs import make_dirs, open_output, safe_join  # atomic, 'disk full' named

    path = safe_join(root, label_path_for(image_path), source=image_path)
    make_dirs(root, path.parent)
    with open_output(path, "w", encoding="utf-8", newline="\n") as fh:
        json.dump(obj, fh, separators=(",", ":"), allow_nan=False)


def write_predictions(frames: Iterable[Frame], out_root: str | os.PathLike[str], *,
                      default_category: int = 0) -> int:
    """Write one prediction JSON per frame under ``out_root`` as the official evaluator reads them.

    ``OUT/<image path with .json>``: ``{"file_path", "lane_lines": [{"category", "uv"}]}`` (plus whatever the
    frame's attributes hold).  A lane without a category gets ``default_category``: the official tool compares
    categories by default, so a detector that predicts none should be scored with ``--ignore-category``.
    Returns the number of files written.
    """
    out_root = Path(out_root)
    n = 0
    for frame in frames:
        _write_json(out_root, frame.image_path, frame_to_record(frame, default_category=default_category))
        n += 1
    return n


def write_prediction_files(frames: Iterable[Frame], out: str | os.PathLike[str], *,
                           gt_frames: Iterable[Frame] | None = None) -> Path:
    """Prediction frames in the layout ``lanebench evaluate openlane2d --pred`` reads (:func:`write_predictions`);
    returns the folder.  ``gt_frames`` is not needed (every prediction file stands alone)."""
    write_predictions(frames, out)
    return Path(out)


def read_image_list(path: str | os.PathLike[str]) -> list[Frame]:
    """The images of a list file (a scenario list, ``test_list.txt``) as frames without lanes, to predict on (no
    label is read; every OpenLane image is 1920 x 1280)."""
    return [Frame.empty(entry, IMAGE_SIZE) for _, entry in read_list(path)]


#: Rows a LaneAF lane is sampled at (original pixels, every 10 rows below the geometry's crop).
LANEAF_SAMPLE_YS: tuple[int, ...] = tuple(range(1270, 320, -10))


def laneaf_prediction(instance: np.ndarray, frame: Frame, geometry: Any, *, min_rows: int | None = None,
                      run_time: float | None = None) -> Frame:
    """The lane writer of the LaneAF baseline (``BenchmarkSpec.lane_writer``): the decoded instance map's lanes
    as CULane's writer fits them (a spline per instance, >= 20 output rows unless ``min_rows``), sampled at
    :data:`LANEAF_SAMPLE_YS`, as a prediction frame of ``frame``'s image.  LaneAF predicts no category, so the
    lanes have none (written as 0): score them with ``--ignore-category``."""
    from lanebench.lane_writers import culane_lanes

    lanes = culane_lanes(instance, geometry=geometry, min_rows=20 if min_rows is None else min_rows,
                         sample_ys=LANEAF_SAMPLE_YS)
    return Frame(frame.image_path, frame.image_size, [lane[::-1] for lane in lanes])


def write_dataset(frames: Iterable[Frame], out_root: str | os.PathLike[str]) -> int:
    """Write frames in the OpenLane layout under ``out_root``; return the number of frames written.

    One label per frame at ``OUT/<image path with .json>``; frames with a ``scenario`` are also listed in
    ``OUT/test/1000_<scenario>.txt``, and every frame in ``OUT/list.txt`` (one image path per line, in order), so
    ``read_dataset(OUT, list_path="list.txt")`` or ``split="test"`` gives them back.
    """
    out_root = Path(out_root)
    by_scenario: dict[str, list[str]] = defaultdict(list)
    listed: list[str] = []
    written: set[str] = set()
    n = 0
    for frame in frames:
        if frame.image_path not in written:
            _write_json(out_root, frame.image_path, frame_to_record(frame))
            written.add(frame.image_path)
            listed.append(frame.image_path)
        scenario = frame.attrs.get("scenario")
        if scenario is not None:
            if scenario not in SCENARIOS:
                raise ValueError(f"Frame {frame.image_path!r}: unknown OpenLane scenario {scenario!r}")
            by_scenario[scenario].append(frame.image_path)
        n += 1
    from lanebench.outputs import make_dirs, write_text

    make_dirs(out_root, out_root)
    write_text(out_root / "list.txt", "".join(p + "\n" for p in listed), newline=None)
    for s, entries in by_scenario.items():
        p = out_root / "test" / scenario_list_names(s)[0]
        make_dirs(out_root, p.parent)
        write_text(p, "".join(e + "\n" for e in entries), newline=None)
    return n
