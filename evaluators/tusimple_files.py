"""Reading a TuSimple submission as ``LaneEval.bench_one_submit`` does, into a :class:`~.tusimple_kernel.Batch`.

lane.py reads both files with ``open(f).readlines()`` and one JSON document per line, checks the line counts,
builds ``{raw_file: gt_line}`` (a repeated raw_file keeps the last line and shrinks the divisor) and then walks the
prediction lines in order (:mod:`lanebench.evaluators.tusimple_rules` has the checks and their messages).

Speed: a well-formed chunk of predictions takes a fast path that converts all its lanes with one ``np.array``
call.  Anything the fast path is not sure about (a missing key, an unknown image, a lane of the wrong length, a
value that is not a plain number, rows of different lengths, ...) sends the chunk through the record-by-record
path, which applies lane.py's checks in lane.py's order and so raises what lane.py would raise.  Both paths give
the same batch (tested).

Parsing: each line goes to orjson first (3-5x faster than the standard parser on these integer lists).  Its
result is used only by the fast paths, and only where it equals ``json.loads``'s: any line orjson refuses (NaN,
Infinity, 1e400, a lone surrogate, deep nesting) is parsed by ``json.loads`` as lane.py parses it, and a fast path
that meets a number of magnitude 2**63 or more (orjson turns integers beyond 64 bits into floats) hands the record
or chunk, parsed again by ``json.loads``, to the record-by-record path.

Memory: both files are streamed (lane.py's ``readlines()`` is reproduced line by line, its error order kept): the
ground truth is held as compact arrays, the predictions are read, checked and scored :data:`CHUNK` lines at a
time (:func:`iter_submission`), so the peak stays under twice the input size
(``benchmarks/bench_tusimple_memory.py``: 100,000 frames).
"""

from __future__ import annotations

import json
import re
from collections import Counter
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import orjson

from lanebench.errors import LaneFormatError
from lanebench.evaluators.tusimple_kernel import Batch, pack
from lanebench.evaluators.tusimple_rules import (
    MSG_COUNT,
    MSG_FORMAT,
    MSG_KEYS,
    MSG_LOAD,
    MSG_UNKNOWN,
    OfficialCheckError,
    gt_from_record,
    prediction_lanes,
    run_time_value,
)
from lanebench.ranges import concat_ranges
from lanebench.textio import iter_lines

__all__ = ["CHUNK", "GroundTruth", "Submission", "iter_submission", "load_ground_truth", "load_predictions",
           "read_submission", "submission_warnings"]

_KEYS = ("raw_file", "lanes", "run_time")
#: Prediction lines read, checked and scored together by :func:`lanebench.evaluators.tusimple.evaluate_files`.
CHUNK = 4096


#: Magnitude from which a number orjson parsed may differ from ``json.loads``'s (an integer beyond 64 bits).
_EXACT_BELOW = 2.0**63
_FAILED = object()


def _fast_loads(text: str) -> Any:
    """orjson's parse of one line, or :data:`_FAILED` where orjson refuses it (``json.loads`` then decides)."""
    try:
        return orjson.loads(text)
    except orjson.JSONDecodeError:
        return _FAILED


def _exact(values: np.ndarray) -> bool:
    """Whether every number of a fast-path array is one orjson and ``json.loads`` parse alike."""
    return not values.size or bool(np.abs(values).max() < _EXACT_BELOW)


def _prediction_records(path: str, *, fast: bool = False) -> Iterator[tuple[int, Any, str]]:
    """``(line, parsed record, text)`` of each prediction line, streamed; any failure is lane.py's ``MSG_LOAD``
    (it loads every line before it checks anything, so the first line that fails to load is the one reported).
    ``fast``: orjson's parse where it takes the line (for the fast path only; see the module docstring)."""
    try:
        for i, text in iter_lines(path):
            if fast and (rec := _fast_loads(text)) is not _FAILED:
                yield i, rec, text
                continue
            try:
                rec = json.loads(text)
            except (ValueError, RecursionError) as exc:
                raise OfficialCheckError(path, i, MSG_LOAD, "blank line" if not text.strip() else str(exc)) from exc
            yield i, rec, text
    except OSError as exc:  # lane.py catches every exception while loading predictions
        raise OfficialCheckError(path, None, MSG_LOAD, str(exc)) from exc
    except OfficialCheckError:
        raise
    except LaneFormatError as exc:  # not UTF-8 (lane.py's open() fails the same way: MSG_LOAD)
        raise OfficialCheckError(path, exc.line, MSG_LOAD, exc.reason) from exc


def load_predictions(path: str) -> list[Any]:
    """The parsed prediction lines; any failure (a blank line included) is lane.py's ``MSG_LOAD``."""
    return [rec for _, rec, _ in _prediction_records(path)]


@dataclass(frozen=True, eq=False)
class GroundTruth:
    """The GT file: ``index`` maps raw_file to a record number (the last line wins, as in lane.py's dict);
    record ``r`` has lanes ``x[off[r]:off[r] + n[r]]`` (NaN-padded to ``H`` columns) and rows ``rows[r]``."""

    lines: int
    index: dict[str, int]
    x: np.ndarray
    off: np.ndarray
    n: np.ndarray
    rows: np.ndarray
    n_rows: np.ndarray

    def lanes(self, r: int) -> np.ndarray:
        """Record ``r``'s lanes, shape (n[r], n_rows[r])."""
        return self.x[self.off[r]:self.off[r] + self.n[r], : self.n_rows[r]]


def _numeric(values: list, width: int) -> np.ndarray | None:
    if not values:
        return np.zeros((0, width))
    try:
        arr = np.array(values)
    except (ValueError, OverflowError):
        return None
    if arr.ndim == 2 and arr.shape[1] == width and arr.dtype.kind in "iuf":
        return arr.astype(np.float64, copy=False)
    return None


def _compact(x: np.ndarray) -> np.ndarray:
    """``x`` as int32 when that holds every value exactly (TuSimple's integer pixels: half the memory)."""
    if x.size and np.abs(x).max() < 2**31 and (x == np.trunc(x)).all():
        return x.astype(np.int32)
    return x


#: GT records converted to arrays together (one ``np.array`` call instead of one per record).
_GT_BATCH = 512


def _plain_gt_parts(rec: Any) -> tuple[str, list, list] | None:
    """``(raw_file, lanes, h_samples)`` of a record whose types :func:`_batch_gt_records` can take, else None."""
    if type(rec) is not dict or "raw_file" not in rec or "lanes" not in rec or "h_samples" not in rec:
        return None
    raw, lanes, h_list = rec["raw_file"], rec["lanes"], rec["h_samples"]
    if type(raw) is not str or type(h_list) is not list or not h_list or type(lanes) is not list:
        return None
    if not all(type(lane) is list for lane in lanes):
        return None
    return raw, lanes, h_list


def _batch_gt_records(parts: Sequence[tuple[str, list, list]]) -> list[tuple[str, np.ndarray, np.ndarray]] | None:
    """``(raw_file, x, h_samples)`` of each record, converted together (``x`` compact: int32 where every value of
    the batch is an integer); None where any record (rows of another length, a value that is not a plain finite
    number, ...) needs to be looked at on its own."""
    width = len(parts[0][2])
    if any(len(h) != width for _, _, h in parts):
        return None
    x = _numeric([lane for _, lanes, _ in parts for lane in lanes], width)
    rows = _numeric([h for _, _, h in parts], width)
    if x is None or rows is None or not (np.isfinite(x).all() and np.isfinite(rows).all() and _exact(x)
                                         and _exact(rows)):
        return None
    x = _compact(x)
    out, o = [], 0
    for k, (raw, lanes, _) in enumerate(parts):
        out.append((raw, x[o:o + len(lanes)], rows[k]))
        o += len(lanes)
    return out


def load_ground_truth(path: str) -> GroundTruth:
    """Parse and check a GT label file, streamed (a malformed line raises :class:`LaneFormatError` at its line).

    As before the streaming, a line that is not JSON is reported before a record that is malformed, wherever
    they are; memory is the compact arrays (int32 where the values are integers) plus :data:`_GT_BATCH` lines.
    Plain records are converted :data:`_GT_BATCH` at a time; a batch with anything unusual is converted record
    by record, as before (tests/test_evaluator_tusimple.py compares the two readings on such files).
    """
    raws: list[str] = []
    xs: list[np.ndarray] = []
    row_ids: list[int] = []
    uniq_rows: dict[bytes, int] = {}
    rows_list: list[np.ndarray] = []
    record_error: LaneFormatError | None = None
    count = 0
    pending: list[tuple[int, str, tuple[str, list, list]]] = []

    def add(parsed: tuple[str, np.ndarray, np.ndarray]) -> None:
        raw, x, h = parsed
        key = h.tobytes()
        if key not in uniq_rows:
            uniq_rows[key] = len(rows_list)
            rows_list.append(h)
        raws.append(raw)
        xs.append(x)
        row_ids.append(uniq_rows[key])

    def checked(i: int, rec: Any) -> bool:
        """The record of line ``i`` as ``json.loads`` read it, through lane.py's checks; False when it is
        malformed (``record_error`` set)."""
        nonlocal record_error
        try:
            raw, x, h = gt_from_record(rec, path=path, line=i)
        except LaneFormatError as exc:
            record_error = exc
            return False
        add((raw, _compact(x), h))
        return True

    def flush() -> None:
        batch = _batch_gt_records([parts for *_, parts in pending]) if pending else None
        for k, (i, text, parts) in enumerate(pending):
            got = batch[k:k + 1] if batch is not None else _batch_gt_records([parts])
            if got:
                add(got[0])
            elif not checked(i, json.loads(text)):  # valid JSON (orjson took it): lane.py's values
                break
        pending.clear()

    for i, text in iter_lines(path):
        count += 1
        rec = _fast_loads(text)
        if rec is _FAILED:  # JSON only for the standard parser (NaN, 1e400, ...), or not JSON at all
            try:
                rec = json.loads(text)
            except (ValueError, RecursionError) as exc:
                raise LaneFormatError(path, i, f"ground truth is not valid JSON: {exc}") from exc
            if record_error is None:
                flush()
                if record_error is None:
                    checked(i, rec)
            continue
        if record_error is not None:
            continue  # keep reading: a later line that is not JSON is reported first
        parts = _plain_gt_parts(rec)
        if parts is None:
            flush()
            if record_error is None:
                checked(i, json.loads(text))
            continue
        pending.append((i, text, parts))
        if len(pending) >= _GT_BATCH:
            flush()
    if record_error is None:
        flush()
    if record_error is not None:
        raise record_error
    n_rows_u = np.fromiter((len(r) for r in rows_list), dtype=np.intp, count=len(rows_list))
    h = int(n_rows_u.max(initial=1))
    ids = np.asarray(row_ids, dtype=np.intp)
    n_rows = n_rows_u[ids] if len(ids) else np.zeros(0, dtype=np.intp)
    rows_u = np.full((len(rows_list), h), np.nan)
    for k, r in enumerate(rows_list):
        rows_u[k, : len(r)] = r
    n = np.fromiter((len(x) for x in xs), dtype=np.intp, count=len(xs))
    x_all = np.full((int(n.sum()), h), np.nan)  # filled record by record: no second copy of the lanes
    o = 0
    for x, w in zip(xs, n_rows, strict=True):
        x_all[o:o + len(x), :w] = x
        o += len(x)
    xs.clear()  # the compact copies, no longer needed
    index = {raw: i for i, raw in enumerate(raws)}
    return GroundTruth(count, index, x_all, np.cumsum(n) - n, n, rows_u[ids] if len(ids) else np.zeros((0, h)),
                       n_rows)


@dataclass(frozen=True, eq=False)
class Submission:
    """A read submission: the predicted images in file order, their batch and lane.py's divisor (unique GT)."""

    images: list[str]
    batch: Batch
    num_gt: int


def _gt_rows_for(gt: GroundTruth, recs_gt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The flat GT lanes (and per-frame counts) of the GT records ``recs_gt``, one per predicted frame."""
    n = gt.n[recs_gt]
    return gt.x[concat_ranges(gt.off[recs_gt], n)], n


def _fast_submission(recs: list[Any], gt: GroundTruth) -> Submission | None:
    h = gt.rows.shape[1]
    if not (gt.n_rows == h).all():
        return None
    index = gt.index
    images, which, run_times, n_pred, lanes = [], [], [], [], []
    for rec in recs:
        if type(rec) is not dict or "raw_file" not in rec or "lanes" not in rec or "run_time" not in rec:
            return None
        raw, pl = rec["raw_file"], rec["lanes"]
        r = index.get(raw) if type(raw) is str else None
        rt = run_time_value(rec["run_time"])
        if r is None or rt is None or type(pl) is not list:
            return None
        images.append(raw)
        which.append(r)
        run_times.append(rt)
        n_pred.append(len(pl))
        lanes.extend(pl)
    if not all(type(lane) is list for lane in lanes):
        return None
    pred = _numeric(lanes, h)
    if pred is None or not (_exact(pred) and _exact(np.asarray(run_times, dtype=np.float64))):
        return None
    recs_gt = np.asarray(which, dtype=np.intp)
    gx, n_gt = _gt_rows_for(gt, recs_gt)
    batch = Batch(gx, n_gt, pred, np.asarray(n_pred, dtype=np.intp), gt.rows[recs_gt], gt.n_rows[recs_gt],
                  np.asarray(run_times, dtype=np.float64))
    return Submission(images, batch, len(index))


def _checked_submission(recs: list[Any], gt: GroundTruth, path: str, max_run_time: float, *,
                        first_line: int = 1) -> Submission:
    images, gx, px, rows, rts = [], [], [], [], []
    for i, rec in enumerate(recs, start=first_line):
        if not isinstance(rec, dict):
            if isinstance(rec, (list, str)) and not all(k in rec for k in _KEYS):
                raise OfficialCheckError(path, i, MSG_KEYS, "not a JSON object")
            raise LaneFormatError(path, i, f"prediction is not a JSON object ({type(rec).__name__}); "
                                           "lane.py crashes on it")
        if not all(k in rec for k in _KEYS):
            raise OfficialCheckError(path, i, MSG_KEYS, "missing " + ", ".join(k for k in _KEYS if k not in rec))
        raw = rec["raw_file"]
        try:
            r = gt.index.get(raw)
        except TypeError:
            raise LaneFormatError(path, i, f"raw_file {raw!r} is not a string; lane.py crashes on it") from None
        if r is None:
            raise OfficialCheckError(path, i, MSG_UNKNOWN, str(raw))
        x_gt = gt.lanes(r)
        x_pred = prediction_lanes(rec["lanes"], int(gt.n_rows[r]), len(x_gt), rec["run_time"], max_run_time)
        if x_pred is None:
            raise OfficialCheckError(path, i, MSG_FORMAT, str(raw))
        images.append(raw)
        gx.append(x_gt)
        px.append(x_pred)
        rows.append(gt.rows[r, : gt.n_rows[r]])
        rts.append(run_time_value(rec["run_time"]))
    return Submission(images, pack(gx, px, rows, rts), len(gt.index))


def iter_submission(pred_path: str, gt_path: str, *, max_run_time: float = 200, fast: bool = True,
                    chunk: int | None = None) -> Iterator[Submission]:
    """Read and check a submission as :func:`read_submission`, ``chunk`` prediction lines at a time (None: all).

    The chunks come in file order; scored one by one and concatenated they give the numbers of the whole file
    (lane.py scores each line on its own), while memory holds the GT's compact arrays and one chunk.  The errors
    are lane.py's, in lane.py's order: a prediction line that does not load (wherever it is), then a malformed
    GT, then the line counts, then the first rejected record; so a chunk may be yielded before an error that a
    later line raises.
    """
    try:
        gt: GroundTruth | None = load_ground_truth(gt_path)
        gt_error: Exception | None = None
    except (LaneFormatError, OSError) as exc:  # lane.py loads the predictions first: their errors win
        gt, gt_error = None, exc
    lines = 0
    pending: list[Any] = []
    texts: list[str] = []
    first = 1
    record_error: LaneFormatError | None = None
    yielded = False
    for i, rec, text in _prediction_records(pred_path, fast=fast):
        lines += 1
        if gt is None or record_error is not None:
            continue
        pending.append(rec)
        texts.append(text)
        if chunk is not None and len(pending) >= chunk:
            try:
                sub = _chunk(pending, texts, gt, pred_path, max_run_time, fast, first)
            except LaneFormatError as exc:
                record_error = exc  # reported after the line counts are known to agree
            else:
                yield sub
                yielded = True
            pending, texts, first = [], [], i + 1
    if gt_error is not None:
        raise gt_error
    assert gt is not None
    if gt.lines == 0:
        # lane.py reports this as the prediction file's fault ('We do not get the predictions of all the test
        # tasks'), or divides by zero when the predictions are empty too: the file to fix is the ground truth
        raise LaneFormatError(gt_path, None, "the ground-truth file holds no labels (it is empty); the official "
                              "lane.py cannot score against it (it blames the predictions, or divides by zero)")
    if gt.lines != lines:
        raise OfficialCheckError(pred_path, None, MSG_COUNT, f"{lines} prediction lines for {gt.lines} ground-truth "
                                                             "lines")
    if record_error is not None:
        raise record_error
    if pending or not yielded:
        yield _chunk(pending, texts, gt, pred_path, max_run_time, fast, first)


def _chunk(recs: list[Any], texts: list[str], gt: GroundTruth, path: str, max_run_time: float, fast: bool,
           first_line: int) -> Submission:
    sub = _fast_submission(recs, gt) if fast else None
    if sub is not None:
        return sub
    if fast:  # the records as lane.py's json.loads reads them (every line is valid JSON by now)
        recs = [json.loads(text) for text in texts]
    return _checked_submission(recs, gt, path, max_run_time, first_line=first_line)


def read_submission(pred_path: str, gt_path: str, *, max_run_time: float = 200, fast: bool = True) -> Submission:
    """Read and check a prediction file against a GT file, in lane.py's order; ``fast=False`` skips the fast path.

    Raises :class:`~.tusimple_rules.OfficialCheckError` with lane.py's message where lane.py rejects the
    submission, :class:`LaneFormatError` for a malformed GT file.
    """
    (sub,) = iter_submission(pred_path, gt_path, max_run_time=max_run_time, fast=fast)
    return sub


# ------------------------------------------------------------------------------------ what lane.py does silently
_RAW_FILE = re.compile(r'"raw_file"\s*:\s*"((?:[^"\\]|\\.)*)"')


def _mentions(path: str, words: tuple[bytes, ...]) -> bool:
    """Whether the file holds any of ``words`` (read in 16 MiB chunks that overlap, so memory stays flat)."""
    keep = max(len(w) for w in words) - 1
    tail = b""
    with open(path, "rb") as fh:
        while chunk := fh.read(1 << 24):
            data = tail + chunk
            if any(w in data for w in words):
                return True
            tail = data[-keep:]
    return False


def _bool_coordinate_lines(path: str) -> list[int]:
    """Lines whose ``lanes`` or ``h_samples`` hold ``true`` / ``false`` (JSON booleans)."""
    if not _mentions(path, (b"true", b"false")):
        return []
    found = []
    for i, text in iter_lines(path):
        if "true" not in text and "false" not in text:
            continue
        try:
            rec = json.loads(text)
        except (ValueError, RecursionError):
            continue
        if not isinstance(rec, dict):
            continue
        values = [v for lane in rec.get("lanes") or [] if isinstance(lane, list) for v in lane]
        values += list(rec.get("h_samples") or []) if isinstance(rec.get("h_samples"), list) else []
        if any(isinstance(v, bool) for v in values):
            found.append(i)
    return found


def _shown(names: list[str], most: int = 5) -> str:
    more = f", ... ({len(names)} in all)" if len(names) > most else ""
    return ", ".join(names[:most]) + more


def submission_warnings(gt_path: str, pred_path: str, images: Sequence[str], num_gt: int) -> tuple[str, ...]:
    """What lane.py scores without a word, said: duplicated images and JSON booleans used as coordinates.

    ``images`` are the scored prediction lines' ``raw_file`` values in file order, ``num_gt`` the number of distinct
    ground-truth images (lane.py's divisor).  The numbers stay lane.py's; these lines say why they may look absurd:

    * a ``raw_file`` on several prediction lines is scored once per line, and a ``raw_file`` on several GT lines
      keeps its last line while lane.py still divides by the distinct images, so accuracy can exceed 100 %;
    * ``true`` / ``false`` in ``lanes`` or ``h_samples`` are read by lane.py (numpy) as 1 / 0 and scored so,
      while ``lanebench convert`` refuses them.
    """
    out = []
    dup_pred = [name for name, n in Counter(images).items() if n > 1]
    if dup_pred:
        out.append(f"{pred_path}: warning: {len(dup_pred)} image(s) on more than one prediction line, each line "
                   f"scored as lane.py does (accuracy can exceed 100 %): {_shown(dup_pred)}")
    if len(images) != num_gt:
        names = [m.group(1) for _, text in iter_lines(gt_path) if (m := _RAW_FILE.search(text))]
        dup_gt = [name for name, n in Counter(names).items() if n > 1]
        if dup_gt:
            out.append(f"{gt_path}: warning: {len(dup_gt)} image(s) on more than one ground-truth line: lane.py keeps "
                       f"the last line of each and divides by the {num_gt} distinct images: {_shown(dup_gt)}")
    for path in (gt_path, pred_path):
        lines = _bool_coordinate_lines(path)
        if lines:
            where = ", ".join(map(str, lines[:5])) + (f", ... ({len(lines)} lines)" if len(lines) > 5 else "")
            out.append(f"{path}: warning: true/false used as a lane coordinate on line(s) {where}: lane.py reads "
                       "them as 1/0, and so does this score ('lanebench convert' refuses them)")
    return tuple(out)
