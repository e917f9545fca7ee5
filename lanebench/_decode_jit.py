"""The LaneAF decoder as one numba-compiled kernel: :func:`lanebench.decode.decode`'s fast path.

Imported only when something is decoded (never by ``import lanebench``); compiled once per HAF dtype (float32 or
float64) and cached on disk (``cache=True``), so only the first decode after an install pays the compile.

The kernel is a literal, scalar transcription of the behaviour documented in :mod:`lanebench.decode` (the
original ``decodeAFs``, sel118/LaneAF ``utils/affinity_fields.py``): rows bottom to top, the four-branch
clustering of each row (NaN HAF pixels dropped), the float32/float64 cost arithmetic with NumPy's pairwise mean,
the greedy assignment in stable (cost, lane, cluster) order that stops at the first cost ``>= err_thresh``, the
NaN pass of the quirk, and new ids left to right.  ``tests/test_decode.py`` checks it against the golden outputs,
against the vectorised NumPy path and against a slow reference on random fields.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# error_model="numpy": a float division by zero gives inf/NaN (the original's 0/0 unit VAF), not an exception
_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}


@njit(**_JIT)
def pairwise_sum(a: np.ndarray, n: int) -> float:  # pragma: no cover - compiled
    """Sum of ``a[:n]`` in NumPy's pairwise order (``pairwise_sum`` of numpy's umath loops): sequential below 8
    values, eight interleaved partial sums up to 128, halves (at a multiple of 8) above.  ``np.mean(a[:n])`` is
    this sum divided by ``n``, bit for bit."""
    return _pairwise(a, 0, n)


@njit(**_JIT)
def _pairwise_block(a, s, n):  # pragma: no cover - compiled
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[s + i]
        return res
    r0, r1, r2, r3 = a[s], a[s + 1], a[s + 2], a[s + 3]
    r4, r5, r6, r7 = a[s + 4], a[s + 5], a[s + 6], a[s + 7]
    i = 8
    stop = n - n % 8
    while i < stop:
        r0 += a[s + i]
        r1 += a[s + i + 1]
        r2 += a[s + i + 2]
        r3 += a[s + i + 3]
        r4 += a[s + i + 4]
        r5 += a[s + i + 5]
        r6 += a[s + i + 6]
        r7 += a[s + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[s + i]
        i += 1
    return res


@njit(**_JIT)
def _pairwise(a, s, n):  # pragma: no cover - compiled
    # NumPy's recursion (left half at a multiple of 8, then right half, summed) with an explicit stack: numba's
    # on-disk cache cannot hold a self-recursive function
    if n <= 128:
        return _pairwise_block(a, s, n)
    st_s = np.empty(64, np.int64)
    st_n = np.empty(64, np.int64)
    st_right = np.zeros(64, np.bool_)  # the left half is done, its sum in st_left
    st_left = np.empty(64, np.float64)
    top = 0
    st_s[0] = s
    st_n[0] = n
    while True:
        if st_n[top] > 128:  # descend into the left half
            n2 = st_n[top] // 2
            n2 -= n2 % 8
            st_right[top] = False
            st_s[top + 1] = st_s[top]
            st_n[top + 1] = n2
            top += 1
            continue
        val = _pairwise_block(a, st_s[top], st_n[top])
        while True:  # return val to the parents
            if top == 0:
                return val
            top -= 1
            if st_right[top]:
                val = st_left[top] + val
                continue
            st_left[top] = val
            st_right[top] = True
            n2 = st_n[top] // 2
            n2 -= n2 % 8
            st_s[top + 1] = st_s[top] + n2
            st_n[top + 1] = st_n[top] - n2
            top += 1
            break


@njit(**_JIT)
def _accept(i, k, row_c0, taken, c_lab, ends):  # pragma: no cover - compiled
    """Pair ``i`` of a row's flat (lane, cluster) cost array: the cluster joins the lane unless already taken."""
    r = i // k
    c = i - r * k
    if not taken[c]:
        taken[c] = True
        c_lab[row_c0 + c] = r + 1
        ends[r] = row_c0 + c


@njit(**_JIT)
def decode_stack(fgm, haf, vaf, thresh, compat, out):  # pragma: no cover - compiled
    """Decode every frame of a stack into ``out`` (zeros on entry).

    ``fgm``: (B, H, W) bool foreground; ``haf``: (B, H, W) float32/float64; ``vaf``: (B, H, W, 2) float32;
    ``out``: (B, H, W) uint8.  Returns ``(frame, n_lanes)`` of the first frame with more than 255 lanes (its
    output left unwritten), or ``(-1, 0)``.
    """
    nb, h, w = fgm.shape
    cap = h * w
    px = np.empty(cap, np.int64)  # the frame's kept pixels, cluster after cluster
    ux = np.empty(cap, np.float64)  # their unit VAF (float32 arithmetic, widened)
    uy = np.empty(cap, np.float64)
    c_start = np.empty(cap, np.int64)  # clusters of the frame, in creation order
    c_len = np.empty(cap, np.int64)
    c_row = np.empty(cap, np.int64)
    c_sum = np.empty(cap, np.int64)
    c_mx = np.empty(cap, np.float64)
    c_lab = np.empty(cap, np.int64)
    ends = np.empty(cap, np.int64)  # end-point cluster of each lane (lane id = index + 1)
    err = np.empty(w, np.float64)
    cost = np.empty(64, np.float64)
    cand = np.empty(64, np.int64)
    cand_v = np.empty(64, np.float64)
    taken = np.empty(w, np.bool_)
    for b in range(nb):
        npx = 0
        ncl = 0
        nl = 0
        for row in range(h - 1, -1, -1):
            # -- clustering, columns left to right: the original's four branches (a NaN on either side takes
            # none of them: the pixel is dropped and prev_col stays)
            row_c0 = ncl
            has_inf = False  # the original's clusters[0] stayed empty while others exist: an inf cost column
            found = False
            prev = 0
            prev_h = 0.0
            for x in range(w):
                if not fgm[b, row, x]:
                    continue
                hc = np.float64(haf[b, row, x])
                if not compat and hc != hc:
                    hc = 0.0  # the fixed decoder: a NaN HAF counts as 0
                if not found:
                    found = True
                    prev = x
                    prev_h = hc
                if x - prev > thresh:
                    start = True
                elif (prev_h >= 0 and hc >= 0) or (prev_h >= 0 and hc < 0) or (prev_h < 0 and hc < 0):
                    start = False
                elif prev_h < 0 and hc >= 0:
                    start = True
                else:
                    continue
                if start or ncl == row_c0:
                    if start and ncl == row_c0:
                        has_inf = True
                    c_start[ncl] = npx
                    c_len[ncl] = 0
                    c_row[ncl] = row
                    c_sum[ncl] = 0
                    ncl += 1
                cl = ncl - 1
                px[npx] = x
                v0 = vaf[b, row, x, 0]
                v1 = vaf[b, row, x, 1]
                nrm = np.sqrt(v0 * v0 + v1 * v1)  # float32, as vafs / np.linalg.norm(vafs) on float32
                ux[npx] = np.float64(v0 / nrm)
                uy[npx] = np.float64(v1 / nrm)
                npx += 1
                c_len[cl] += 1
                c_sum[cl] += x
                prev = x
                prev_h = hc
            k = ncl - row_c0
            if k == 0:
                continue
            for c in range(row_c0, ncl):
                # np.array([[np.mean(cluster), row]], dtype=np.float32): an exact integer sum, float64 mean
                c_mx[c] = np.float64(np.float32(c_sum[c] / c_len[c]))
            for c in range(k):
                taken[c] = False
            if nl > 0:
                # -- cost of lane r for cluster c: mean_i || p_i + u_i * ||p_i - m_c|| - m_c ||, float64
                m = nl * k
                if m > cost.shape[0]:
                    cost = np.empty(2 * m, np.float64)
                    cand = np.empty(2 * m, np.int64)
                    cand_v = np.empty(2 * m, np.float64)
                my = np.float64(row)
                for r in range(nl):
                    e = ends[r]
                    s = c_start[e]
                    n = c_len[e]
                    ey0 = np.float64(c_row[e])
                    for c in range(k):
                        mx = c_mx[row_c0 + c]
                        for i in range(n):
                            pxf = np.float64(px[s + i])
                            dx = pxf - mx
                            dy = ey0 - my
                            nd = np.sqrt(dx * dx + dy * dy)
                            ex = (pxf + ux[s + i] * nd) - mx
                            ey = (ey0 + uy[s + i] * nd) - my
                            err[i] = np.sqrt(ex * ex + ey * ey)
                        cost[r * k + c] = _pairwise(err, 0, n) / n
                # -- greedy pass: np.argsort(C, axis=None) (stable: ties in (lane, cluster) order, NaN last), break
                # at the first cost >= thresh, each cluster taken once; a lane's last cluster sets its end points
                nc = 0
                any_ge = False
                any_nan = False
                for i in range(m):
                    v = cost[i]
                    if v < thresh:
                        cand[nc] = i
                        cand_v[nc] = v
                        nc += 1
                    elif v >= thresh:
                        any_ge = True
                    else:
                        any_nan = True
                order = np.argsort(cand_v[:nc], kind="mergesort")
                for j in range(nc):
                    _accept(cand[order[j]], k, row_c0, taken, c_lab, ends)
                # -- the NaN quirk: with no cost >= thresh (an empty clusters[0] is an inf column) the sorted loop
                # reaches the NaN pairs and accepts them, in flat order
                if compat and any_nan and not any_ge and not has_inf:
                    for i in range(m):
                        if cost[i] != cost[i]:  # NaN
                            _accept(i, k, row_c0, taken, c_lab, ends)
            # -- unmatched clusters start new lanes, left to right
            for c in range(k):
                if not taken[c]:
                    ends[nl] = row_c0 + c
                    nl += 1
                    c_lab[row_c0 + c] = nl
        if nl > 255:
            return b, nl
        for c in range(ncl):
            lab = np.uint8(c_lab[c])
            row = c_row[c]
            s = c_start[c]
            for i in range(s, s + c_len[c]):
                out[b, row, px[i]] = lab
    return -1, 0
