"""numba kernel for text files of blank-separated decimal numbers, one lane per line (CULane's ``.lines.txt``,
LLAMAS' lane-F1 predictions, ...): every file of a batch parsed in one pass, exactly, or left to its reader.

A file passes when each of its ``\\n``-separated lines holds numbers ``-?[0-9]+(\\.[0-9]*)?`` separated by spaces
or tabs (leading and trailing blanks allowed) and every number can be converted exactly by Clinger's fast path:
its digits as an integer mantissa below ``2**53`` and at most 22 digits after the point, so that
``mantissa / 10**k`` is one correctly rounded IEEE division of two exact doubles, i.e. the value ``strtod`` (the
C++ ``>>``) and Python's ``float`` give.  Two readers' rules, by ``strict``:

* ``strict=False`` (the CULane C++ ``while (ss >> x >> y)``): trailing ``\\r`` before the line end is allowed
  and an odd trailing number is dropped;
* ``strict=True`` (Python ``splitlines`` + ``float`` on each token, where ``\\r`` is a line end of its own and an
  odd count is an error): a ``\\r`` or an odd count leaves the file to its reader.

Any other file is flagged and read by the caller's reference parser, which also gives its errors.  numba is
imported only here; the kernel is cached on disk (``cache=True``).
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["parse_files"]

_POW10 = np.array([10.0**k for k in range(23)])  # exact doubles: 10**k < 2**53 * 2**k for k <= 22
_MANTISSA_LIMIT = 1 << 53


@numba.njit(cache=True, nogil=True)
def parse_files(buf, fstart, strict=False):  # pragma: no cover - compiled
    """Parse the files ``buf[fstart[f]:fstart[f + 1]]`` (uint8).

    Returns ``(values, lane_start, file_lanes, ok)``: float64 x, y pairs of every lane one after the other
    (``values[2 * lane_start[l]:2 * lane_start[l + 1]]`` is lane ``l``, an odd trailing number dropped as
    ``while (ss >> x >> y)`` drops it; with ``strict`` such a file is left out), each file's number of lanes,
    and whether the file was parsed here (a file with ``ok[f] == False`` has no lanes in the output and is left to
    the reference parser).
    """
    n_f = len(fstart) - 1
    # bounds: in a file of L bytes, n numbers need n digits and n - 1 separators (n <= (L + 1) / 2) and there are at
    # most L + 1 lines, so the batch holds at most (len(buf) + n_f) / 2 numbers and len(buf) + n_f lines
    values = np.empty((len(buf) + n_f) // 2 + 2, np.float64)
    lane_start = np.empty(len(buf) + n_f + 2, np.int64)
    file_lanes = np.zeros(n_f, np.int64)
    ok = np.ones(n_f, np.bool_)
    pow10 = _POW10
    n_v = 0
    n_l = 0
    lane_start[0] = 0
    for f in range(n_f):
        a = fstart[f]
        b = fstart[f + 1]
        v_file = n_v
        l_file = n_l
        pos = a
        good = True
        while pos < b and good:
            # one line: [pos, end)
            end = pos
            while end < b and buf[end] != 10:
                end += 1
            v_line = n_v
            i = pos
            while i < end and (buf[i] == 32 or buf[i] == 9):
                i += 1
            while i < end:
                ch = buf[i]
                if ch == 13:
                    if strict:
                        good = False  # a line end of its own for splitlines
                    break  # trailing \r and blanks only, checked below
                neg = False
                if ch == 45:  # '-'
                    neg = True
                    i += 1
                mant = 0
                nd = 0
                while i < end and 48 <= buf[i] <= 57:
                    mant = mant * 10 + (buf[i] - 48)
                    nd += 1
                    if mant >= _MANTISSA_LIMIT:
                        good = False
                        break
                    i += 1
                if not good or nd == 0:
                    good = False
                    break
                k = 0
                if i < end and buf[i] == 46:  # '.'
                    i += 1
                    while i < end and 48 <= buf[i] <= 57:
                        mant = mant * 10 + (buf[i] - 48)
                        k += 1
                        if mant >= _MANTISSA_LIMIT or k > 22:
                            good = False
                            break
                        i += 1
                    if not good:
                        break
                val = np.float64(mant) / pow10[k]
                values[n_v] = -val if neg else val
                n_v += 1
                # a separator (blanks), the end of the line, or the trailing \r / blanks
                if i < end and buf[i] != 32 and buf[i] != 9 and buf[i] != 13:
                    good = False
                    break
                while i < end and (buf[i] == 32 or buf[i] == 9):
                    i += 1
            while good and i < end:
                if buf[i] != 13 and buf[i] != 32 and buf[i] != 9:
                    good = False
                i += 1
            if not good:
                break
            if (n_v - v_line) % 2:
                if strict:
                    good = False
                    break
                n_v -= 1
            lane_start[n_l + 1] = n_v // 2
            n_l += 1
            pos = end + 1  # past the '\n'; a final '\n' ends the last line and makes no empty lane
        if good:
            file_lanes[f] = n_l - l_file
        else:
            ok[f] = False
            n_v = v_file
            n_l = l_file
    return values[:n_v], lane_start[: n_l + 1], file_lanes, ok
