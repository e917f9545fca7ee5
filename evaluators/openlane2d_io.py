"""Reading OpenLane lane files exactly as the official 2D evaluator does (OpenDriveLab/OpenLane
``eval/LANE_evaluation/lane2d/src/evaluate.cpp`` ``read_lane_file``, with its bundled cJSON / CJsonObject).

What the C++ does, and what is reproduced here:

* the file is parsed by the bundled cJSON.  A missing or unreadable file, invalid JSON or a document that is not
  an object give an empty object, hence **no lanes and no error** (:data:`MISSING`, :data:`INVALID`); text after
  the first complete value is ignored (``cJSON_Parse`` does not require the end of input); object keys are looked
  up **case-insensitively, first match** (``cJSON_GetObjectItem`` uses ``cJSON_strcasecmp``).  A missing
  ``lane_lines`` key, or one that is not an array, gives no lanes (:data:`NO_LANE_LINES`);
* a lane whose ``uv[0]`` has fewer than 2 elements is skipped, not counted at all (only ``uv[0]``'s length is
  checked; a ``uv`` or ``uv[0]`` that is not an array has size 0);
* points are ``Point2f(u, v)``: the numbers as cJSON's own ``parse_number`` computes them (digits in an int64,
  fractional digits added as ``double(0.1^k * digit)`` to a ``long double``, exponents as
  ``base * pow(10, scale + exp)`` with ``base`` 0 when there is no fraction: ``1e3`` reads as 0), then rounded to
  float32.  The correctly rounded value of Python's ``json`` is used whenever it gives the same float32 (a rigorous
  bound decides), the exact cJSON arithmetic (``numpy.longdouble``, x86 80-bit) otherwise and for every file with an
  exponent;
* the points are then sorted by v with ``std::sort`` comparing y only: for equal v the order is libstdc++'s
  introsort's, reproduced by :func:`cpp_sort_order` (stable for up to 16 points, where it is an insertion sort);
* ``category`` is read as ``int32`` (an integer literal wraps to 32 bits, a real is truncated toward zero) and
  stored as ``uint8`` (so 256 reads as 0).  A missing or non-numeric category is left uninitialised by the C++:
  :data:`UNKNOWN_CATEGORY` here, an error only when the category check needs it;
* values the C++ reads as uninitialised memory (a ``uv`` value that is not a number, a ``uv[1]`` shorter than
  ``uv[0]``) raise :class:`~lanebench.errors.LaneFormatError`: the official result is undefined there.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from lanebench.errors import LaneFormatError

__all__ = ["INVALID", "MISSING", "NO_LANE_LINES", "OK", "UNKNOWN_CATEGORY", "LaneFile", "cjson_number",
           "cpp_category", "cpp_sort_order", "cpp_sort_runs", "lanes_from_points", "list_entries", "json_name",
           "parse_lane_text", "read_lane_file"]

OK = "ok"
MISSING = "missing"  # the file could not be opened
INVALID = "invalid"  # cJSON could not parse it (or it is not an object)
NO_LANE_LINES = "no_lane_lines"  # no lane_lines array
#: The category of a lane whose ``category`` the C++ would leave uninitialised.
UNKNOWN_CATEGORY = -1


@dataclass(frozen=True)
class LaneFile:
    """One lane file as the C++ reads it: the lanes (float32 ``(n, 2)``, sorted by v, n >= 2), their categories
    (0..255, or :data:`UNKNOWN_CATEGORY`), how many lanes were skipped for having fewer than 2 points, and the
    file's status (:data:`OK`, :data:`MISSING`, :data:`INVALID`, :data:`NO_LANE_LINES`)."""

    lanes: tuple[np.ndarray, ...]
    categories: tuple[int, ...]
    skipped: int
    status: str


_EMPTY_STATUS = {s: LaneFile((), (), 0, s) for s in (MISSING, INVALID, NO_LANE_LINES)}


# ---------------------------------------------------------------------------------------------------------------
# cJSON numbers
# ---------------------------------------------------------------------------------------------------------------


class _Literal(str):
    """A number literal kept as text (the exact path parses with ``parse_float=parse_int=_Literal``)."""


def _wrap64(n: int) -> int:
    n &= (1 << 64) - 1
    return n - (1 << 64) if n >> 63 else n


def _cjson_parts(text: str) -> tuple[float, bool, int]:
    """``(valuedouble, is_int, valueint)`` of cJSON's ``parse_number`` on a JSON number literal."""
    s = text
    sign = 1
    i = 0
    if s.startswith("-"):
        sign, i = -1, 1
    if i < len(s) and s[i] == "0":
        i += 1
    n = 0
    while i < len(s) and s[i].isdigit():
        n = _wrap64(n * 10 + int(s[i]))
        i += 1
    d = np.longdouble(n)
    base = 0.0
    scale = 0
    if i + 1 < len(s) and s[i] == "." and s[i + 1].isdigit():
        i += 1
        base = float(d)
        point = 0.1
        while i < len(s) and s[i].isdigit():
            c = int(s[i])
            d = d + np.longdouble(point * c)  # the product is a double, the sum a long double
            point *= 0.1
            base = base * 10.0 + c
            scale -= 1
            i += 1
    subscale, signsub = 0, 1
    if i < len(s) and s[i] in "eE":
        i += 1
        if i < len(s) and s[i] in "+-":
            signsub = -1 if s[i] == "-" else 1
            i += 1
        while i < len(s) and s[i].isdigit():
            subscale = subscale * 10 + int(s[i])
            i += 1
    if scale == 0 and subscale == 0:
        return float(sign * d), True, _wrap64(sign * n)
    if subscale != 0:
        try:
            p = math.pow(10.0, scale + subscale * signsub)
        except OverflowError:
            p = math.inf
        with np.errstate(all="ignore"):
            return float(np.float64(sign * base) * np.float64(p)), False, n
    return float(-d if sign < 0 else d), False, n


def cjson_number(text: str) -> float:
    """The double the OpenLane tool's cJSON reads from a number literal (not always Python's ``float``).

    >>> cjson_number("1920.0000000000002"), cjson_number("-12"), cjson_number("1e3"), cjson_number("2.5e1")
    (1920.0000000000002, -12.0, 0.0, 25.0)
    """
    return _cjson_parts(text)[0]


def cpp_category(value: Any) -> int:
    """``uint8_t(category)`` after ``CJsonObject::Get(key, int32&)``, from a parsed value (a :class:`_Literal`,
    an int or a float); :data:`UNKNOWN_CATEGORY` for anything that is not a number.

    >>> cpp_category(20), cpp_category(256), cpp_category(20.9), cpp_category(-1), cpp_category("x")
    (20, 0, 20, 255, -1)
    """
    if isinstance(value, _Literal):
        vd, is_int, vi = _cjson_parts(value)
        v = vi if is_int else vd
    elif isinstance(value, bool) or not isinstance(value, (int, float)):
        return UNKNOWN_CATEGORY
    else:
        v = value
    if isinstance(v, int):
        return v & 0xFF  # (int32)valueint, then uint8_t: both keep the low bits
    if not math.isfinite(v) or not -(2.0**31) < v < 2.0**31:
        return 0  # cvttsd2si gives INT_MIN (0x80000000) out of range: low byte 0
    return int(v) & 0xFF


# ---------------------------------------------------------------------------------------------------------------
# std::sort (libstdc++) by y
# ---------------------------------------------------------------------------------------------------------------


def _introsort(key: list[float]) -> list[int]:
    """Indices in the order libstdc++'s ``std::sort`` leaves them, comparing ``key[a] < key[b]``."""
    a = list(range(len(key)))
    n = len(a)

    def less(i: int, j: int) -> bool:
        return key[i] < key[j]

    def heap_adjust(first: int, hole: int, length: int, value: int) -> None:
        top = hole
        child = hole
        while child < (length - 1) // 2:
            child = 2 * (child + 1)
            if less(a[first + child], a[first + child - 1]):
                child -= 1
            a[first + hole] = a[first + child]
            hole = child
        if (length & 1) == 0 and child == (length - 2) // 2:
            child = 2 * (child + 1)
            a[first + hole] = a[first + child - 1]
            hole = child - 1
        parent = (hole - 1) // 2
        while hole > top and less(a[first + parent], value):
            a[first + hole] = a[first + parent]
            hole = parent
            parent = (hole - 1) // 2
        a[first + hole] = value

    def heap_sort(first: int, last: int) -> None:
        length = last - first
        if length >= 2:
            parent = (length - 2) // 2
            while True:
                heap_adjust(first, parent, length, a[first + parent])
                if parent == 0:
                    break
                parent -= 1
        while last - first > 1:
            last -= 1
            value = a[last]
            a[last] = a[first]
            heap_adjust(first, 0, last - first, value)

    def median_to_first(result: int, x: int, y: int, z: int) -> None:
        if less(a[x], a[y]):
            if less(a[y], a[z]):
                m = y
            elif less(a[x], a[z]):
                m = z
            else:
                m = x
        elif less(a[x], a[z]):
            m = x
        elif less(a[y], a[z]):
            m = z
        else:
            m = y
        a[result], a[m] = a[m], a[result]

    def partition(first: int, last: int, pivot: int) -> int:
        while True:
            while less(a[first], a[pivot]):
                first += 1
            last -= 1
            while less(a[pivot], a[last]):
                last -= 1
            if not first < last:
                return first
            a[first], a[last] = a[last], a[first]
            first += 1

    def loop(first: int, last: int, depth: int) -> None:
        while last - first > 16:
            if depth == 0:
                heap_sort(first, last)
                return
            depth -= 1
            mid = first + (last - first) // 2
            median_to_first(first, first + 1, mid, last - 1)
            cut = partition(first + 1, last, first)
            loop(cut, last, depth)
            last = cut

    def linear_insert(last: int) -> None:
        val = a[last]
        nxt = last - 1
        while less(val, a[nxt]):
            a[last] = a[nxt]
            last = nxt
            nxt -= 1
        a[last] = val

    def insertion(first: int, last: int) -> None:
        for i in range(first + 1, last):
            if less(a[i], a[first]):
                val = a[i]
                a[first + 1 : i + 1] = a[first:i]
                a[first] = val
            else:
                linear_insert(i)

    if n > 1:
        loop(0, n, 2 * (n.bit_length() - 1))
        if n > 16:
            insertion(0, 16)
            for i in range(16, n):
                linear_insert(i)
        else:
            insertion(0, n)
    return a


def cpp_sort_order(y: np.ndarray) -> np.ndarray:
    """The permutation ``std::sort(points, lessmark)`` applies (``lessmark``: ``a.y < b.y``), as libstdc++ does.

    Without equal values every correct sort gives it, and with at most 16 points libstdc++ runs an insertion sort
    (stable), so numpy's stable argsort is used; otherwise the introsort is replayed.

    >>> cpp_sort_order(np.array([3.0, 1.0, 2.0])).tolist()
    [1, 2, 0]
    >>> y = np.array([5.0] * 10 + [1.0] * 10)  # 20 points, ties: libstdc++'s order, not a stable one
    >>> cpp_sort_order(y).tolist()[:10]
    [10, 19, 18, 17, 16, 15, 14, 13, 12, 11]
    """
    y = np.asarray(y)
    order = np.argsort(y, kind="stable")
    if len(y) <= 16:
        return order
    s = y[order]
    if not (s[1:] == s[:-1]).any():
        return order
    return np.asarray(_introsort(y.tolist()), dtype=np.int64)


def cpp_sort_runs(y: np.ndarray, counts: Sequence[int]) -> np.ndarray:
    """:func:`cpp_sort_order` of each run of ``counts`` consecutive values of ``y`` (a lane each), as one
    permutation of ``y`` that keeps every run in its place: one stable sort of all of them by (run, y), the
    introsort replayed only for a run of more than 16 points with equal values.

    >>> cpp_sort_runs(np.array([3.0, 1.0, 2.0, 5.0, 4.0]), [3, 2]).tolist()
    [1, 2, 0, 4, 3]
    """
    y = np.asarray(y)
    run = np.repeat(np.arange(len(counts)), counts)
    perm = np.lexsort((y, run))  # stable: within a run, numpy's stable argsort of its y
    s = y[perm]
    tied = np.unique(run[1:][(s[1:] == s[:-1]) & (run[1:] == run[:-1])])
    starts = np.cumsum([0, *counts])
    for i in tied.tolist():
        a, b = starts[i], starts[i + 1]
        if b - a > 16:
            perm[a:b] = a + cpp_sort_order(y[a:b])
    return perm


def lanes_from_points(lanes: Sequence[np.ndarray]) -> tuple[list[np.ndarray], list[int]]:
    """The C++'s lane list from point arrays in file order: lanes of fewer than 2 points dropped, the rest as
    float32 sorted by v.  Returns ``(lanes, kept indices)``."""
    out, kept = [], []
    for i, lane in enumerate(lanes):
        p = np.asarray(lane, dtype=np.float64).astype(np.float32).reshape(-1, 2)
        if len(p) < 2:
            continue
        out.append(p[cpp_sort_order(p[:, 1])])
        kept.append(i)
    return out, kept


# ---------------------------------------------------------------------------------------------------------------
# files
# ---------------------------------------------------------------------------------------------------------------


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not JSON")  # Python's json accepts NaN/Infinity; cJSON fails on them


def _loads(text: str, exact: bool) -> Any:
    kw: dict[str, Any] = {"parse_constant": _no_constant}
    if exact:
        kw["parse_float"] = kw["parse_int"] = _Literal
    dec = json.JSONDecoder(**kw)
    # cJSON_Parse skips leading whitespace and ignores what follows the first value
    return dec.raw_decode(text, len(text) - len(text.lstrip(" \t\n\r")))[0]


def _get(obj: Any, key: str) -> Any:
    """``cJSON_GetObjectItem``: case-insensitive, first match (``None`` when absent or not an object)."""
    if not _is_object(obj):
        return None
    for k, v in obj:
        if k.lower() == key:
            return v
    return None


# a number with an exponent: a digit, e or E, then a sign or a digit.  Searched as e/E + sign-or-digit, then the
# character before each match: the same matches, 3x faster than a pattern starting with [0-9] (which the engine
# tries at every digit, and a lane file is mostly digits)
_EXPONENT_TAIL = re.compile(r"[eE][-+0-9]")
_BOUND = 2.0**-44  # relative: well above cJSON's rounding error (a few ulps of double)


def _pairs_hook(pairs: list[tuple[str, Any]]) -> list[tuple[str, Any]]:
    return list(pairs)


def _exact_values(values: list[Any], path: str, lane: int) -> np.ndarray:
    out = np.empty(len(values), dtype=np.float64)
    for k, v in enumerate(values):
        if isinstance(v, _Literal):
            out[k] = cjson_number(v)
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            out[k] = float(v)
        else:
            raise LaneFormatError(path, None, f"lane {lane}: uv value {v!r} is not a number; the official tool "
                                  "reads uninitialised memory there", kind="uv value not a number")
    return out


def _unsure(values: np.ndarray) -> np.ndarray:
    with np.errstate(all="ignore"):
        b = np.abs(values) * _BOUND + 1e-300
        return (values - b).astype(np.float32) != (values + b).astype(np.float32)


def parse_lane_text(text: str, *, path: str = "<lanes>") -> LaneFile:
    """A lane file's text as the C++ ``read_lane_file`` reads it (see the module docstring)."""
    exact = any(m.start() and "0" <= text[m.start() - 1] <= "9" for m in _EXPONENT_TAIL.finditer(text))
    return _parse(text, path, exact)


def _parse(text: str, path: str, exact: bool) -> LaneFile:
    # Fast path: Python's json with dicts.  The slow path (object_pairs_hook + literals) is taken when the
    # document could read differently in cJSON: case variants or repeats of the keys read, exponents, or a
    # coordinate whose float32 could depend on cJSON's rounding.
    low = text.lower()
    slow_keys = exact
    if not slow_keys:
        for key in ('"lane_lines"', '"uv"', '"category"'):
            if low.count(key) != text.count(key):
                slow_keys = True
        if low.count('"lane_lines"') > 1:
            slow_keys = True
    try:
        if slow_keys:
            dec = json.JSONDecoder(object_pairs_hook=_pairs_hook, parse_constant=_no_constant,
                                   parse_float=_Literal, parse_int=_Literal)
            doc = dec.raw_decode(text, len(text) - len(text.lstrip(" \t\n\r")))[0]
        else:
            doc = _loads(text, False)
    except (ValueError, RecursionError):
        return _EMPTY_STATUS[INVALID]
    if not slow_keys:
        if not isinstance(doc, dict):
            return _EMPTY_STATUS[NO_LANE_LINES]  # parsed, but not an object: every lookup fails
        ll = doc.get("lane_lines")
        # each lane's keys must be unambiguous too (a repeated "uv" / "category" in one lane)
        if isinstance(ll, list) and (low.count('"uv"') != sum(1 for x in ll if isinstance(x, dict) and "uv" in x)
                                     or low.count('"category"') != sum(1 for x in ll if isinstance(x, dict)
                                                                       and "category" in x)):
            return _parse_slow(text, path)
        return _from_dict(doc, text, path)
    if not _is_object(doc):
        return _EMPTY_STATUS[NO_LANE_LINES]
    return _from_pairs(doc, path)


def _is_object(v: Any) -> bool:
    """In the slow path's view an object is a list of (key, value) tuples (``[]`` is ambiguous: it has no keys
    and no elements, which reads the same)."""
    return isinstance(v, list) and (not v or isinstance(v[0], tuple))


def _is_array(v: Any) -> bool:
    return isinstance(v, list) and (not v or not isinstance(v[0], tuple))


def _parse_slow(text: str, path: str) -> LaneFile:
    dec = json.JSONDecoder(object_pairs_hook=_pairs_hook, parse_constant=_no_constant, parse_float=_Literal,
                           parse_int=_Literal)
    doc = dec.raw_decode(text, len(text) - len(text.lstrip(" \t\n\r")))[0]
    return _from_pairs(doc, path) if _is_object(doc) else _EMPTY_STATUS[NO_LANE_LINES]


_NUMBER_TYPES = frozenset((int, float))


def _from_dict(doc: Mapping[str, Any], text: str, path: str) -> LaneFile:
    ll = doc.get("lane_lines")
    if not isinstance(ll, list):
        return _EMPTY_STATUS[NO_LANE_LINES]
    values: list[np.ndarray] = []
    cats: list[int] = []
    skipped = 0
    for j, lane in enumerate(ll):
        uv = lane.get("uv") if isinstance(lane, dict) else None
        u = uv[0] if isinstance(uv, list) and uv else None
        if not isinstance(u, list) or len(u) < 2:  # GetArraySize is 0 for anything but an array
            skipped += 1
            continue
        v = uv[1] if len(uv) > 1 else None
        if not isinstance(v, list) or len(v) < len(u):
            # (the slow path, which a lane before this one may still send the file to, raises the same error here)
            raise LaneFormatError(path, None, f"lane {j}: uv[1] is missing or shorter than uv[0]; the official "
                                  "tool reads uninitialised memory there", kind="uv[1] shorter than uv[0]")
        v = v[: len(u)]
        # only JSON numbers (not true/false, which are ints to Python, nor "100", which numpy would convert):
        # anything else is decided by the slow path, as cJSON reads it
        if not set(map(type, u)).union(map(type, v)) <= _NUMBER_TYPES:
            return _parse_slow(text, path)
        try:
            values.append(np.array([u, v], dtype=np.float64))
        except OverflowError:  # an integer too large for a double: the slow path reads it as cJSON does
            return _parse_slow(text, path)
        cats.append(cpp_category(lane.get("category")))
    if not values:
        return LaneFile((), (), skipped, OK)
    # every lane's numbers at once: a float32 that could depend on cJSON's rounding sends the file to the slow
    # path (which reads every lane as the C++ does, so deciding after the loop changes nothing)
    uv_all = np.concatenate(values, axis=1)
    if _unsure(uv_all).any():
        return _parse_slow(text, path)
    pts = uv_all.T.astype(np.float32)
    counts = [a.shape[1] for a in values]
    # each lane a contiguous view of the file's sorted points
    lanes = np.split(pts[cpp_sort_runs(pts[:, 1], counts)], np.cumsum(counts)[:-1])
    return LaneFile(tuple(lanes), tuple(cats), skipped, OK)


def _from_pairs(doc: list, path: str) -> LaneFile:
    ll = _get(doc, "lane_lines")
    if not _is_array(ll):
        return _EMPTY_STATUS[NO_LANE_LINES]  # GetArraySize of anything but an array is 0
    lanes: list[np.ndarray] = []
    cats: list[int] = []
    skipped = 0
    for j, lane in enumerate(ll):
        uv = _get(lane, "uv") if _is_object(lane) else None
        u = uv[0] if _is_array(uv) and uv else None
        if not _is_array(u) or len(u) < 2:
            skipped += 1
            continue
        v = uv[1] if len(uv) > 1 else None
        if not _is_array(v) or len(v) < len(u):
            raise LaneFormatError(path, None, f"lane {j}: uv[1] is missing or shorter than uv[0]; the official "
                                  "tool reads uninitialised memory there", kind="uv[1] shorter than uv[0]")
        us = _exact_values(u, path, j)
        vs = _exact_values(v[: len(u)], path, j)
        pts = np.stack([us, vs], axis=1).astype(np.float32)
        lanes.append(np.ascontiguousarray(pts[cpp_sort_order(pts[:, 1])]))
        cats.append(cpp_category(_get(lane, "category")))
    return LaneFile(tuple(lanes), tuple(cats), skipped, OK)


def read_lane_file(path: str) -> LaneFile:
    """Read one lane file (annotation or prediction) as the C++ does; a file that cannot be opened is
    :data:`MISSING` (no lanes)."""
    try:
        # the C++ opens the path's c_str(): a NUL byte in a list entry ends the path there (Python's open()
        # would refuse it with "embedded null byte")
        with open(path.split("\0", 1)[0], "rb") as fh:
            data = fh.read()
    except OSError:
        return _EMPTY_STATUS[MISSING]
    # bytes 1:1 (cJSON reads bytes; only ASCII matters to the structure); cJSON stops at a NUL byte (c_str())
    text = data.split(b"\0", 1)[0].decode("latin-1")
    return parse_lane_text(text, path=path)


def json_name(entry: str) -> str:
    """``entry.substr(0, entry.find_last_of(".")) + ".json"`` (the whole entry when it has no ``.``).

    >>> json_name("segment-1/152268801497018700.jpg"), json_name("a.b/c")
    ('segment-1/152268801497018700.json', 'a.json')
    """
    cut = entry.rfind(".")
    return (entry if cut < 0 else entry[:cut]) + ".json"


def list_entries(path: str) -> list[str]:
    """Entries of a list file as ``std::getline`` returns them: a final newline adds no entry, a blank line does,
    ``\\r`` is kept (``FileNotFoundError`` / ``OSError`` when it cannot be opened)."""
    with open(path, "rb") as fh:
        text = fh.read().decode("latin-1")
    entries = text.split("\n")
    if entries and entries[-1] == "":
        entries.pop()
    return entries
