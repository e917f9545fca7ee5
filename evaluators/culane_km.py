"""The CULane C++ lane matching: its own Kuhn-Munkres port (SCNN lane_evaluation ``hungarianGraph.hpp``).

It is not an exact assignment solver.  It maximises the total IoU with the equal-slack test
``fabs(lw + rw - w) < 1e-2``, so two assignments whose totals differ by less than about 0.01 are treated as equal
and the first one found in its iteration order wins; the TP count (pairs with IoU above the threshold) can then
differ from an optimal assignment's (``tests/test_evaluator_culane.py`` has such a matrix).  What is reproduced:

* ``Counter::makeMatch``: with more annotations than detections the matrix is transposed (detections on the
  left), and the matches are swapped back;
* ``pipartiteGraph::match``: left labels start at the row maximum (from -1e5, strict ``<``), right labels at 0;
  for each left vertex in order, a DFS over right vertices in index order along "tight" edges
  (``fabs(lw[u] + rw[v] - w[u][v]) < 1e-2``), augmenting as soon as a free or re-matchable vertex is found;
  otherwise the labels move by the minimal slack over visited-left x unvisited-right (``std::min``, so NaN
  entries are skipped) and the DFS is retried; a slack still at 1e10 ends the whole matching;
* all arithmetic is IEEE double in the C++ order, so the result is the C++'s to the bit (NaN IoUs included).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lanebench.jit import kernels

__all__ = ["km_match", "km_matches", "count_tp"]

_EPS = 1e-2


def _match(mat: list[list[float]], n_left: int, n_right: int) -> tuple[list[int], list[int]]:
    left_match = [-1] * n_left
    right_match = [-1] * n_right
    right_w = [0.0] * n_right
    left_w = []
    for i in range(n_left):
        w = -1e5
        for j in range(n_right):
            if w < mat[i][j]:
                w = mat[i][j]
        left_w.append(w)
    left_used = [False] * n_left
    right_used = [False] * n_right

    def dfs(u: int) -> bool:
        left_used[u] = True
        row = mat[u]
        for v in range(n_right):
            if not right_used[v] and abs(left_w[u] + right_w[v] - row[v]) < _EPS:
                right_used[v] = True
                if right_match[v] == -1 or dfs(right_match[v]):
                    right_match[v] = u
                    left_match[u] = v
                    return True
        return False

    for u in range(n_left):
        while True:
            for i in range(n_left):
                left_used[i] = False
            for j in range(n_right):
                right_used[j] = False
            if dfs(u):
                break
            d = 1e10
            for i in range(n_left):
                if left_used[i]:
                    for j in range(n_right):
                        if not right_used[j]:
                            slack = left_w[i] + right_w[j] - mat[i][j]
                            if slack < d:  # std::min(d, slack): NaN never wins
                                d = slack
            if d == 1e10:
                return left_match, right_match
            for i in range(n_left):
                if left_used[i]:
                    left_w[i] -= d
            for j in range(n_right):
                if right_used[j]:
                    right_w[j] += d
    return left_match, right_match


def km_match(similarity: Sequence[Sequence[float]]) -> list[int]:
    """The C++ ``makeMatch``: for each annotation (row) the matched detection (column) or -1.

    Parameters
    ----------
    similarity:
        ``#anno x #det`` IoU matrix (both at least 1).

    Returns
    -------
    list of int, one per row.

    Examples
    --------
    >>> km_match([[0.9, 0.1], [0.8, 0.7]])
    [0, 1]
    >>> km_match([[0.2], [0.9], [0.5]])  # more annotations than detections: transposed, then swapped back
    [-1, 0, -1]
    """
    m = len(similarity)
    n = len(similarity[0]) if m else 0
    if m == 0 or n == 0:
        return [-1] * m
    if m > n:
        mat = [[float(similarity[j][i]) for j in range(m)] for i in range(n)]
        _, right = _match(mat, n, m)
        return right
    mat = [[float(v) for v in row] for row in similarity]
    left, _ = _match(mat, m, n)
    return left


def km_matches(values: np.ndarray, shapes: Sequence[tuple[int, int]], *, jit: bool | None = None
               ) -> list[list[int]]:
    """:func:`km_match` of many matrices at once, the same matches.

    Parameters
    ----------
    values:
        float64, the matrices one after the other, each row-major (``#anno x #det``).
    shapes:
        ``(#anno, #det)`` of each (either may be 0: every annotation unmatched).
    jit:
        The numba kernel :func:`.culane_km_jit.km_batch` when numba can be imported (``None``; ``LANEBENCH_JIT=0``
        turns it off), never (``False``: :func:`km_match` per matrix), always (``True``).
    """
    rows = np.fromiter((m for m, _ in shapes), np.int64, len(shapes))
    cols = np.fromiter((n for _, n in shapes), np.int64, len(shapes))
    start = np.zeros(len(shapes), np.int64)
    np.cumsum((rows * cols)[:-1], out=start[1:])
    vals = np.ascontiguousarray(values, dtype=np.float64)
    mod = kernels("lanebench.evaluators.culane_km_jit", jit)
    if mod is None:
        return [km_match(vals[a : a + m * n].reshape(m, n).tolist()) if m and n else [-1] * m
                for a, m, n in zip(start.tolist(), rows.tolist(), cols.tolist(), strict=True)]
    flat = mod.km_batch(vals, start, rows, cols).tolist()
    out = []
    o = 0
    for m in rows.tolist():
        out.append(flat[o : o + m])
        o += m
    return out


def count_tp(similarity: Sequence[Sequence[float]], match: Sequence[int], threshold: float) -> int:
    """Matched pairs with IoU strictly above ``threshold`` (``similarity[i][match[i]] > sim_threshold``)."""
    return sum(1 for i, j in enumerate(match) if j >= 0 and similarity[i][j] > threshold)
