"""numba kernel behind :func:`~lanebench.evaluators.culane_km.km_matches`: the SCNN C++ Kuhn-Munkres port
(``hungarianGraph.hpp``, as :mod:`.culane_km` reproduces it) for many IoU matrices in one call.

The same steps in the same order as :func:`.culane_km._match`: left labels from the row maximum (from -1e5, strict
``<``, so NaN never wins), the DFS over right vertices in index order along edges with ``fabs(lw + rw - w) < 1e-2``
(written with an explicit stack instead of recursion: the same visiting order, the same augmenting path), the
label update by the minimal slack (``std::min``: NaN skipped), and the early end when that slack stays at 1e10.
IEEE double throughout (no ``fastmath``), so the matches are the Python port's.

numba is imported only here; the kernel is cached on disk (``cache=True``).
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["km_batch"]

_EPS = 1e-2


@numba.njit(cache=True, nogil=True)
def _dfs(start, mat, n_right, lw, rw, left_used, right_used, left_match, right_match, su, sv, chosen
         ):  # pragma: no cover - compiled
    """``dfs(start)`` of the C++ (recursive there): True when an augmenting path was found and applied."""
    depth = 0
    su[0] = start
    sv[0] = 0
    left_used[start] = True
    while depth >= 0:
        u = su[depth]
        v = sv[depth]
        descended = False
        while v < n_right:
            if not right_used[v] and abs(lw[u] + rw[v] - mat[u, v]) < _EPS:
                right_used[v] = True
                chosen[depth] = v
                if right_match[v] == -1:
                    # augment: every level of the path takes the right vertex it chose (innermost first, as
                    # the recursion assigns on its way back)
                    for k in range(depth, -1, -1):
                        right_match[chosen[k]] = su[k]
                        left_match[su[k]] = chosen[k]
                    return True
                sv[depth] = v + 1  # where this level goes on if the deeper search fails
                depth += 1
                su[depth] = right_match[v]
                sv[depth] = 0
                left_used[su[depth]] = True
                descended = True
                break
            v += 1
        if not descended:
            depth -= 1
    return False


@numba.njit(cache=True, nogil=True)
def _match(mat, n_left, n_right, left_match, right_match):  # pragma: no cover - compiled
    """``pipartiteGraph::match`` on ``mat`` (n_left x n_right): fills ``left_match`` / ``right_match``."""
    lw = np.empty(n_left, np.float64)
    rw = np.zeros(n_right, np.float64)
    for i in range(n_left):
        w = -1e5
        for j in range(n_right):
            if w < mat[i, j]:
                w = mat[i, j]
        lw[i] = w
    left_used = np.zeros(n_left, np.bool_)
    right_used = np.zeros(n_right, np.bool_)
    su = np.empty(n_left + 1, np.int64)
    sv = np.empty(n_left + 1, np.int64)
    chosen = np.empty(n_left + 1, np.int64)
    for u in range(n_left):
        while True:
            left_used[:] = False
            right_used[:] = False
            if _dfs(u, mat, n_right, lw, rw, left_used, right_used, left_match, right_match, su, sv, chosen):
                break
            d = 1e10
            for i in range(n_left):
                if left_used[i]:
                    for j in range(n_right):
                        if not right_used[j]:
                            slack = lw[i] + rw[j] - mat[i, j]
                            if slack < d:
                                d = slack
            if d == 1e10:
                return
            for i in range(n_left):
                if left_used[i]:
                    lw[i] -= d
            for j in range(n_right):
                if right_used[j]:
                    rw[j] += d


@numba.njit(cache=True, nogil=True)
def km_batch(values, start, rows, cols):  # pragma: no cover - compiled
    """``Counter::makeMatch`` of every matrix ``k``: ``values[start[k] : start[k] + rows[k] * cols[k]]``
    row-major (annotations x detections).  Returns int64 matches, ``rows[k]`` per matrix one after the other:
    the detection matched to each annotation or -1.  With more annotations than detections the matrix is
    transposed (detections on the left) and the matches read back, as the C++."""
    total = 0
    for k in range(len(rows)):
        total += rows[k]
    out = np.full(total, -1, np.int64)
    o = 0
    for k in range(len(rows)):
        m = rows[k]
        n = cols[k]
        if m and n:
            block = values[start[k] : start[k] + m * n].reshape(m, n)
            if m > n:
                mat = np.ascontiguousarray(block.T)
                left = np.full(n, -1, np.int64)
                _match(mat, n, m, left, out[o : o + m])
            else:
                right = np.full(n, -1, np.int64)
                _match(np.ascontiguousarray(block), m, n, out[o : o + m], right)
        o += m
    return out
