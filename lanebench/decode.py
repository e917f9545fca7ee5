"""LaneAF decoding (paper Alg. 2): foreground + HAF + VAF -> lane instance map, equal to the original.

Behaviour of ``utils/affinity_fields.py:decodeAFs`` (sel118/LaneAF) as called by every ``infer_*.py``
(``fg_thresh=128, err_thresh=5``), reproduced exactly when ``compat=True``:

* Rows are decoded bottom to top.  Foreground is ``fg > fg_thresh``.
* **Clustering** (per row, columns left to right): a new cluster starts when ``col - prev_col > err_thresh`` or
  when ``HAF[prev] < 0 and HAF[col] >= 0``; otherwise the column joins the current cluster (HAF 0 counts as
  ``>= 0``).  A pixel whose HAF is NaN (or whose predecessor's is) takes none of the original's four branches: it
  is dropped and ``prev_col`` stays where it was.
* **Assignment**: each lane keeps the pixels of its last cluster as end points.  The cost of lane ``r`` for
  cluster ``c`` is ``mean_i || p_i + u_i * ||p_i - m_c|| - m_c ||`` with ``u_i`` the unit VAF at end point
  ``p_i`` and ``m_c = (mean x of c, row)``.  The arithmetic is the original's mix of float32 (cluster mean, VAF
  and its normalisation) and float64 (end points, norms), and the mean is NumPy's pairwise summation, so the
  costs are bit-identical.  Pairs are taken in ascending cost -- ties in (lane, cluster) order, NaN last (a
  stable sort, which is what the original's ``np.argsort`` gives on the golden fixtures) -- until the first cost
  ``>= err_thresh``; each cluster is used once, a lane can take several clusters in one row (the last one taken
  sets its end points), unmatched clusters start new ids from left to right, and lanes never terminate.
* **The NaN quirk**: a zero VAF at an end point (the top row of every lane in ideal fields) makes that lane's
  costs NaN.  NaN sorts last and ``NaN >= err_thresh`` is False, so such a lane never wins on a finite cost, but
  when *every* finite cost of the row is below the threshold its NaN pairs are accepted, gluing a new cluster to a
  finished lane (two lanes that never share a row can come out as one id).

``compat=False`` fixes the quirks and changes nothing else: a NaN cost never matches (the lane is finished and
the cluster starts a new id), and a NaN HAF counts as 0 instead of dropping pixels.

Speed: :func:`decode` runs a numba-compiled scalar transcription of the algorithm (:mod:`lanebench._decode_jit`,
imported on the first decode, compiled once and cached on disk), about 0.12 ms per 72 x 208 frame, a stack of
frames in one call.  The vectorised NumPy path below (:func:`decode_numpy`) gives the same labels; it is the
reference of the kernel's differential tests and the fallback where numba is not installed.  In it, all per-pixel
and per-pair arithmetic is vectorised (the costs between the clusters of consecutive
non-empty rows are computed in one batch before the row loop; those of lanes that skipped rows are computed in a
batch when first needed); only the tiny greedy assignment per row runs in Python.  A stack of frames shares the
vectorised work, and a stack of 4 or more frames runs the row loop once for all its frames (the greedy pass as a
per-cluster argmin over a dense frame x lane x cluster cost array, :func:`_assign_lockstep`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["decode", "pairwise_mean"]


def pairwise_mean(values: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Means of consecutive groups of ``values``, bit-identical to ``np.mean`` of each group.

    ``np.mean`` of a 1-D float64 array sums with NumPy's pairwise summation (sequential below 8 values, eight
    interleaved partial sums above).  ``np.add.reduceat`` runs the same summation on ``values[1:]`` of each
    segment and adds ``values[0]`` in front, so a 0.0 put before every group makes it sum each group exactly as
    ``np.mean`` does (``0.0 + s == s``); ``tests/test_decode.py`` checks this for group lengths 1..400.

    Parameters
    ----------
    values:
        ndarray of shape (N,), float64: the groups one after the other.
    lengths:
        ndarray of shape (G,), positive integers summing to N.

    Returns
    -------
    ndarray of shape (G,), float64

    >>> v = np.array([1e16, 1.0, 1.0, 0.1, 0.2, 0.3])
    >>> bool(np.all(pairwise_mean(v, np.array([3, 3])) == [np.mean(v[:3]), np.mean(v[3:])]))
    True
    """
    lengths = np.asarray(lengths, dtype=np.intp)
    g = len(lengths)
    if g == 0:
        return np.empty(0)
    shift = np.arange(g)
    buf = np.zeros(len(values) + g)
    buf[np.arange(len(values)) + np.repeat(shift + 1, lengths)] = values
    return np.add.reduceat(buf, np.cumsum(lengths) - lengths + shift) / lengths


def _real_array(a: object, name: str) -> np.ndarray:
    if not isinstance(a, np.ndarray):
        raise ValueError(f"decode: {name} must be a numpy array, got {type(a).__name__}")
    if a.dtype != np.bool_ and not (np.issubdtype(a.dtype, np.integer) or np.issubdtype(a.dtype, np.floating)):
        raise ValueError(f"decode: {name} must be a real-valued array, got dtype {a.dtype}")
    return a


def _check(fg_in: object, haf_in: object, vaf_in: object, fg_thresh: float, err_thresh: float
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    fg, haf, vaf = _real_array(fg_in, "fg"), _real_array(haf_in, "haf"), _real_array(vaf_in, "vaf")
    if fg.ndim not in (2, 3) or min(fg.shape) < 1:
        raise ValueError(f"decode: fg must have shape (H, W) or (B, H, W), got {fg.shape}")
    if fg.ndim == 3 and fg.shape[2] == 1:
        raise ValueError(f"decode: fg of shape {fg.shape} looks like (H, W, 1); pass fg[..., 0] (a stack is (B, H, W))")
    single = fg.ndim == 2
    if haf.shape == fg.shape + (1,):
        haf = haf[..., 0]
    if haf.shape != fg.shape:
        raise ValueError(f"decode: haf must have shape {fg.shape} or {fg.shape + (1,)}, got {haf.shape}")
    if vaf.shape != fg.shape + (2,):
        raise ValueError(f"decode: vaf must have shape {fg.shape + (2,)}, got {vaf.shape}")
    if not np.isfinite(err_thresh) or err_thresh < 0:
        raise ValueError(f"decode: err_thresh must be a finite number >= 0, got {err_thresh!r}")
    if fg.dtype != np.bool_ and not np.isfinite(fg_thresh):
        raise ValueError(f"decode: fg_thresh must be finite, got {fg_thresh!r}")
    if single:
        fg, haf, vaf = fg[None], haf[None], vaf[None]
    return fg, haf, vaf, single


def _scan_row_with_nan(xs: list[int], hs: list[float], thresh: float) -> tuple[list[bool], list[bool], bool]:
    """The original's left-to-right clustering of one row whose HAF has NaNs.

    Returns, per pixel, whether it is kept and whether it starts a cluster, and whether the row's first
    cluster stays empty (an all-infinite cost column in the original).
    """
    n = len(xs)
    keep = [False] * n
    new = [False] * n
    first_empty = True
    n_clusters = 1
    prev, prev_h = xs[0], hs[0]
    for i in range(n):
        c, hc = xs[i], hs[i]
        if c - prev > thresh:
            start = True
        elif prev_h >= 0 and hc >= 0 or prev_h >= 0 and hc < 0 or prev_h < 0 and hc < 0:
            start = False
        elif prev_h < 0 and hc >= 0:
            start = True
        else:  # a NaN on either side: no branch of the original is taken, the pixel is dropped
            continue
        keep[i] = True
        if start:
            n_clusters += 1
            new[i] = True
        elif n_clusters == 1 and first_empty:
            new[i] = True  # the first pixel of clusters[0]
        if n_clusters == 1:
            first_empty = False
        prev, prev_h = c, hc
    return keep, new, first_empty and n_clusters > 1


class _Costs:
    """Pair costs between end-point clusters ``e`` and candidate clusters ``c`` (vectorised, exact)."""

    def __init__(self, px: np.ndarray, py: np.ndarray, ux: np.ndarray, uy: np.ndarray, cl_start: np.ndarray,
                 cl_len: np.ndarray, cl_mx: np.ndarray, cl_my: np.ndarray) -> None:
        self.px, self.py, self.ux, self.uy = px, py, ux, uy
        self.cl_start, self.cl_len, self.cl_mx, self.cl_my = cl_start, cl_len, cl_mx, cl_my

    def __call__(self, e: np.ndarray, c: np.ndarray) -> np.ndarray:
        if len(e) == 0:
            return np.empty(0)
        k = self.cl_len[e]
        tot = int(k.sum())
        first = np.cumsum(k) - k
        pos = np.arange(tot) - np.repeat(first, k)
        pix = np.repeat(self.cl_start[e], k) + pos
        px, py = self.px[pix], self.py[pix]
        mx, my = np.repeat(self.cl_mx[c], k), np.repeat(self.cl_my[c], k)
        # float64 throughout, in the original's order of operations:
        # pred = pts + vafs * ||pts - mean||;  err = ||pred - mean||
        dx = px - mx
        dy = py - my
        nd = np.sqrt(dx * dx + dy * dy)
        ex = (px + self.ux[pix] * nd) - mx
        ey = (py + self.uy[pix] * nd) - my
        err = np.sqrt(ex * ex + ey * ey)
        return pairwise_mean(err, k)


def decode(fg: np.ndarray, haf: np.ndarray, vaf: np.ndarray, *, fg_thresh: float = 128, err_thresh: float = 5,
           compat: bool = True) -> np.ndarray:
    """Decode lane instances from a foreground map and affinity fields.

    Parameters
    ----------
    fg:
        ndarray of shape (H, W), or (B, H, W) for a stack: the foreground score, as the original's
        ``BW = uint8(255 * sigmoid(hm))``; foreground is ``fg > fg_thresh``.  A bool array is used as the
        foreground directly.
    haf:
        ndarray of shape (H, W) or (H, W, 1) (with a leading B for a stack): horizontal affinity field.
    vaf:
        ndarray of shape (H, W, 2) (with a leading B for a stack): vertical affinity field; cast to float32 as the
        original does.
    fg_thresh:
        Foreground threshold on ``fg`` (128 in every ``infer_*.py``).
    err_thresh:
        Both the horizontal gap threshold and the assignment threshold (5 output pixels in the original).
    compat:
        ``True`` reproduces the original exactly, NaN quirk included; ``False`` fixes it (see the module
        docstring).

    Returns
    -------
    ndarray of shape (H, W), or (B, H, W), uint8
        0 = background, 1.. = lane ids in order of creation.

    Examples
    --------
    >>> fg = np.zeros((4, 8), np.uint8); fg[:, 2:4] = 255
    >>> haf = np.zeros((4, 8), np.float32); haf[:, 2], haf[:, 3] = 1, -1
    >>> vaf = np.zeros((4, 8, 2), np.float32); vaf[1:, 2:4] = (0, -1)
    >>> decode(fg, haf, vaf)[:, 1:5].tolist()
    [[0, 1, 1, 0], [0, 1, 1, 0], [0, 1, 1, 0], [0, 1, 1, 0]]
    """
    fg3, haf3, vaf3, single = _check(fg, haf, vaf, fg_thresh, err_thresh)
    try:
        from lanebench import _decode_jit
    except ModuleNotFoundError as exc:  # no numba wheel for this Python: the NumPy path gives the same labels
        if exc.name != "numba":
            raise
        return _decode_numpy(fg3, haf3, vaf3, single, fg_thresh, err_thresh, compat)
    # C-contiguous, writeable, native: the kernel is compiled (and cached) for two argument types only, float32 and
    # float64 HAF (a read-only or strided array would be a new specialisation, compiled on its first use)
    req = ("C", "W")
    fgm = np.require(fg3 if fg3.dtype == np.bool_ else fg3 > fg_thresh, np.bool_, req)
    hf = np.require(haf3, haf3.dtype if haf3.dtype in (np.float32, np.float64) else np.float64, req)
    out = np.zeros(fg3.shape, dtype=np.uint8)
    bad, n_lanes = _decode_jit.decode_stack(fgm, hf, np.require(vaf3, np.float32, req), float(err_thresh),
                                            bool(compat), out)
    if bad >= 0:
        raise ValueError(f"decode: {n_lanes} lanes in frame {bad} do not fit the uint8 output (the original "
                         "fails on this too)")
    return out[0] if single else out


def decode_numpy(fg: np.ndarray, haf: np.ndarray, vaf: np.ndarray, *, fg_thresh: float = 128,
                 err_thresh: float = 5, compat: bool = True) -> np.ndarray:
    """:func:`decode` by the vectorised NumPy path only (no numba): the same labels, the reference that
    ``tests/test_decode.py`` compares the compiled kernel with, and the fallback where numba is not installed.

    Parameters and return value as :func:`decode`.

    >>> fg = np.zeros((4, 8), np.uint8); fg[:, 2:4] = 255
    >>> haf = np.zeros((4, 8), np.float32); haf[:, 2], haf[:, 3] = 1, -1
    >>> vaf = np.zeros((4, 8, 2), np.float32); vaf[1:, 2:4] = (0, -1)
    >>> bool(np.array_equal(decode_numpy(fg, haf, vaf), decode(fg, haf, vaf)))
    True
    """
    fg3, haf3, vaf3, single = _check(fg, haf, vaf, fg_thresh, err_thresh)
    return _decode_numpy(fg3, haf3, vaf3, single, fg_thresh, err_thresh, compat)


def _decode_numpy(fg3: np.ndarray, haf3: np.ndarray, vaf3: np.ndarray, single: bool, fg_thresh: float,
                  err_thresh: float, compat: bool) -> np.ndarray:
    nb, h, w = fg3.shape
    out = np.zeros(nb * h * w, dtype=np.uint8)
    fgm = fg3 if fg3.dtype == np.bool_ else fg3 > fg_thresh
    b, y, x = np.nonzero(fgm)
    if len(x):
        labels_px, pix = _decode_pixels(b, y, x, haf3, vaf3, h, err_thresh, compat)
        out[pix] = labels_px
    out = out.reshape(nb, h, w)
    return out[0] if single else out


def _decode_pixels(b: np.ndarray, y: np.ndarray, x: np.ndarray, haf3: np.ndarray, vaf3: np.ndarray, h: int,
                   thresh: float, compat: bool) -> tuple[np.ndarray, np.ndarray]:
    w = haf3.shape[2]
    nb_frames = haf3.shape[0]
    hv = haf3[b, y, x]
    nan = np.isnan(hv) if np.issubdtype(hv.dtype, np.floating) else np.zeros(len(hv), bool)
    if not compat and nan.any():
        hv = np.where(nan, 0, hv)
        nan = np.zeros(len(hv), bool)
    rowkey = b * h + y  # sorted: np.nonzero is row-major
    new = np.empty(len(x), dtype=bool)
    new[0] = True
    new[1:] = (rowkey[1:] != rowkey[:-1]) | (x[1:] - x[:-1] > thresh) | ((hv[:-1] < 0) & (hv[1:] >= 0))
    empty_first: set[int] = set()
    if nan.any():
        keep = np.ones(len(x), dtype=bool)
        for rk in np.unique(rowkey[nan]).tolist():
            s, e = np.searchsorted(rowkey, [rk, rk + 1]).tolist()
            k, nw, empty = _scan_row_with_nan(x[s:e].tolist(), hv[s:e].tolist(), thresh)
            keep[s:e] = k
            new[s:e] = nw
            if empty:
                empty_first.add(rk)
        b, y, x, rowkey, new = b[keep], y[keep], x[keep], rowkey[keep], new[keep]
        if len(x) == 0:
            return np.empty(0, np.uint8), np.empty(0, np.intp)

    # clusters: contiguous runs of pixels
    cl_start = np.flatnonzero(new)
    n_px = len(x)
    cl_len = np.diff(np.append(cl_start, n_px))
    cl_key = rowkey[cl_start]
    cl_sum = np.add.reduceat(x.astype(np.float64), cl_start)  # integer sums: exact
    cl_mx = (cl_sum / cl_len).astype(np.float32).astype(np.float64)  # np.array([[np.mean(cluster), row]], f32)
    cl_my = (cl_key % h).astype(np.float64)

    # groups: the clusters of one (frame, row), ordered by frame then row (top to bottom)
    g_first = np.flatnonzero(np.r_[True, cl_key[1:] != cl_key[:-1]])
    g_n = np.diff(np.append(g_first, len(cl_start)))
    g_key = cl_key[g_first]
    g_frame = g_key // h
    g_of_cl = np.repeat(np.arange(len(g_first)), g_n)
    # the next non-empty row above a cluster's row, in the same frame (-1: none)
    g_above = np.arange(len(g_first)) - 1
    g_above[0] = -1
    g_above[1:][g_frame[1:] != g_frame[:-1]] = -1
    nxt = g_above[g_of_cl]

    # unit VAF at every pixel, float32 like the original (vafs / np.linalg.norm(vafs, axis=1, keepdims=True))
    v = np.ascontiguousarray(vaf3[b, y, x], dtype=np.float32)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        nrm = np.sqrt(v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1])
        ux = (v[:, 0] / nrm).astype(np.float64)
        uy = (v[:, 1] / nrm).astype(np.float64)
    costs = _Costs(x.astype(np.float64), y.astype(np.float64), ux, uy, cl_start, cl_len, cl_mx, cl_my)

    # a NaN unit VAF at any end point makes every cost of that end-point cluster NaN (the "dead" lanes of the
    # NaN quirk); other costs are finite or +inf
    dead = np.logical_or.reduceat(np.isnan(ux) | np.isnan(uy), cl_start)

    if nb_frames >= _LOCKSTEP_MIN_FRAMES:
        labels_arr = _assign_lockstep(costs, g_first, g_n, g_key, g_frame, dead, cl_start, h, nb_frames, thresh,
                                      compat, empty_first)
        return np.repeat(labels_arr, cl_len), (b * h + y) * w + x

    # costs from every live cluster to the clusters of the next non-empty row above it, in one batch
    with_next = np.flatnonzero((nxt >= 0) & ~dead)
    cnt = g_n[nxt[with_next]]
    adj_off = np.zeros(len(cl_start), dtype=np.intp)
    adj_off[with_next] = np.cumsum(cnt) - cnt
    pe = np.repeat(with_next, cnt)
    pc = np.repeat(g_first[nxt[with_next]], cnt) + (np.arange(int(cnt.sum())) - np.repeat(adj_off[with_next], cnt))
    with np.errstate(invalid="ignore", over="ignore"):
        adj_cost = costs(pe, pc).tolist()

    labels = [0] * len(cl_start)
    frame_bounds = np.flatnonzero(np.r_[True, g_frame[1:] != g_frame[:-1], True]).tolist()
    g_first_l, g_n_l, nxt_l, adj_off_l = g_first.tolist(), g_n.tolist(), nxt.tolist(), adj_off.tolist()
    g_key_l, g_of_cl_l, dead_l = g_key.tolist(), g_of_cl.tolist(), dead.tolist()
    nan = float("nan")
    for f0, f1 in zip(frame_bounds[:-1], frame_bounds[1:], strict=True):
        frame_c0 = g_first_l[f0]
        ends: list[int] = []  # end-point cluster of each lane (lane id = index + 1)
        stale: dict[int, list[float]] = {}  # cluster -> costs to every cluster above its row (from frame_c0)
        for g in range(f1 - 1, f0 - 1, -1):
            s, k = g_first_l[g], g_n_l[g]
            assigned = [False] * k
            if ends:
                need = [e for e in ends if nxt_l[e] != g and not dead_l[e] and e not in stale]
                if need:
                    _stale_costs(costs, sorted(set(need)), frame_c0, g_first_l, g_of_cl_l, stale)
                flat: list[float] = []
                nans = [nan] * k
                o_stale = s - frame_c0
                for e in ends:
                    if dead_l[e]:
                        flat += nans
                    elif nxt_l[e] == g:
                        o = adj_off_l[e]
                        flat += adj_cost[o:o + k]
                    else:
                        flat += stale[e][o_stale:o_stale + k]
                _assign(flat, k, s, ends, assigned, labels, thresh, compat, has_inf=g_key_l[g] in empty_first)
            for c in range(k):
                if not assigned[c]:
                    ends.append(s + c)
                    labels[s + c] = len(ends)
        if len(ends) > 255:
            raise ValueError(f"decode: {len(ends)} lanes in frame {g_key_l[f0] // h} do not fit the uint8 "
                             "output (the original fails on this too)")
    pix = (b * h + y) * w + x
    return np.repeat(np.array(labels, dtype=np.uint8), cl_len), pix


def _stale_costs(costs: _Costs, need: list[int], frame_c0: int, g_first: list[int], g_of_cl: list[int],
                 stale: dict[int, list[float]]) -> None:
    """Costs of lanes that skipped rows: their end-point cluster against every cluster above its row."""
    e_arr = np.array(need, dtype=np.intp)
    stop = np.array([g_first[g_of_cl[e]] for e in need], dtype=np.intp)
    cnt = stop - frame_c0
    off = np.cumsum(cnt) - cnt
    pe = np.repeat(e_arr, cnt)
    pc = frame_c0 + np.arange(int(cnt.sum())) - np.repeat(off, cnt)
    with np.errstate(invalid="ignore", over="ignore"):
        cost = costs(pe, pc).tolist()
    for e, o, n in zip(need, off.tolist(), cnt.tolist(), strict=True):
        stale[e] = cost[o:o + n]


def _assign(flat: list[float], k: int, s: int, ends: list[int], assigned: list[bool], labels: list[int],
            thresh: float, compat: bool, *, has_inf: bool) -> None:
    """The greedy assignment of one row (row-major cost matrix ``flat`` of len(ends) x k)."""
    # stable ascending order with NaN last, stopping at the first cost >= thresh: the costs below thresh in
    # (cost, flat index) order, then -- only if no cost is >= thresh -- the NaN pairs in flat index order
    cand = sorted((v, i) for i, v in enumerate(flat) if v < thresh)
    for _, i in cand:
        r, c = divmod(i, k)
        if assigned[c]:
            continue
        assigned[c] = True
        labels[s + c] = r + 1
        ends[r] = s + c
    if not compat or has_inf:
        return
    if len(cand) == len(flat) or any(v >= thresh for v in flat):
        return
    for i, v in enumerate(flat):
        if v != v:  # NaN
            r, c = divmod(i, k)
            if assigned[c]:
                continue
            assigned[c] = True
            labels[s + c] = r + 1
            ends[r] = s + c


# a stack of at least this many frames is decoded row by row for all frames at once (the greedy assignment
# vectorised across frames); fewer frames take the per-frame loop above, which has less fixed cost per row
_LOCKSTEP_MIN_FRAMES = 4


def _assign_lockstep(costs: _Costs, g_first: np.ndarray, g_n: np.ndarray, g_key: np.ndarray, g_frame: np.ndarray,
                     dead: np.ndarray, cl_start: np.ndarray, h: int, nb: int, thresh: float, compat: bool,
                     empty_first: set[int]) -> np.ndarray:
    """The per-frame row loop of :func:`_decode_pixels` for all frames of a stack at once; the same labels.

    Rows are visited bottom to top; at each row the frames with clusters there take part, as a dense
    (frame, lane, cluster) cost array.  :func:`_assign`'s greedy pass is the same as, per cluster, the lane of the
    smallest (cost, lane) among its costs below the threshold (each cluster is taken once, a lane may take
    several); a lane's new end points are those of the cluster it took last in that order, the largest
    (cost, cluster).  The NaN pass of the quirk (no cost of the row's matrix ``>= thresh``, at least one NaN, no
    empty first cluster) gives each still free cluster the first lane with a NaN cost for it (row-major order),
    and that lane's end the last such cluster.  Unmatched clusters start new lanes left to right.  Returns the
    label of every cluster (uint8).
    """
    n_cl = len(cl_start)
    labels = np.zeros(n_cl, dtype=np.int64)
    g_row = g_key % h
    order = np.argsort(-g_row, kind="stable")  # bottom row first; frames in order within a row
    rows_sorted = g_row[order]
    cut = (np.flatnonzero(rows_sorted[1:] != rows_sorted[:-1]) + 1).tolist()
    bounds = list(zip([0] + cut, cut + [len(order)], strict=True))
    has_inf = np.zeros(len(g_first), dtype=bool)
    if empty_first:
        has_inf = np.isin(g_key, np.fromiter(empty_first, dtype=g_key.dtype))
    width = 16
    ends = np.full((nb, width), -1, dtype=np.intp)  # end cluster of lane r of frame f (-1: no such lane)
    n_lanes = np.zeros(nb, dtype=np.intp)
    kmax_all = int(g_n.max())
    kk = np.arange(kmax_all)
    for a, z in bounds:
        grp = order[a:z]
        gf = g_frame[grp]
        k_g = g_n[grp]
        kmax = int(k_g.max())
        # the clusters of this row: (frame, k), -1 past a frame's own count
        cl = g_first[grp][:, None] + kk[None, :kmax]
        cl_ok = kk[None, :kmax] < k_g[:, None]
        cl = np.where(cl_ok, cl, -1)
        taken = np.zeros(cl.shape, dtype=bool)
        lmax = int(n_lanes[gf].max())
        if lmax:
            e = ends[gf, :lmax]  # (F, L)
            pair = (e >= 0)[:, :, None] & cl_ok[:, None, :]
            live = pair & ~dead[e][:, :, None]
            v = np.full(pair.shape, np.nan)
            if live.any():
                fi, ri, ki = np.nonzero(live)
                with np.errstate(invalid="ignore", over="ignore"):
                    v[fi, ri, ki] = costs(e[fi, ri], cl[fi, ki])
            with np.errstate(invalid="ignore"):
                vp = np.where(v < thresh, v, np.inf)  # NaN and >= thresh never win the greedy pass
            best = vp.min(axis=1)  # (F, K)
            won = best < np.inf
            if won.any():
                win_r = vp.argmin(axis=1)  # first lane of the smallest cost: (cost, lane) order
                taken |= won
                # each lane's new end: the largest (cost, cluster) among the clusters it won
                mine = won[:, None, :] & (win_r[:, None, :] == np.arange(lmax)[None, :, None])
                wv = np.where(mine, v, -np.inf)
                rev = wv[:, :, ::-1]
                last_k = kmax - 1 - rev.argmax(axis=2)  # (F, L): last position of the max
                got = mine.any(axis=2)
                fsel, rsel = np.nonzero(got)
                ends[gf[fsel], rsel] = cl[fsel, last_k[fsel, rsel]]
                fw, kw = np.nonzero(won)
                labels[cl[fw, kw]] = win_r[fw, kw] + 1
            if compat:
                nan_p = pair & np.isnan(v)
                if nan_p.any():
                    with np.errstate(invalid="ignore"):
                        ge = (pair & (v >= thresh)).any(axis=(1, 2))
                    cond = nan_p.any(axis=(1, 2)) & ~ge & ~has_inf[grp]
                    cand = nan_p & cond[:, None, None] & ~taken[:, None, :]
                    free = cand.any(axis=1)  # (F, K)
                    if free.any():
                        win_r = cand.argmax(axis=1)  # first lane with a NaN cost
                        taken |= free
                        mine = free[:, None, :] & (win_r[:, None, :] == np.arange(lmax)[None, :, None])
                        last_k = kmax - 1 - mine[:, :, ::-1].argmax(axis=2)
                        fsel, rsel = np.nonzero(mine.any(axis=2))
                        ends[gf[fsel], rsel] = cl[fsel, last_k[fsel, rsel]]
                        fw, kw = np.nonzero(free)
                        labels[cl[fw, kw]] = win_r[fw, kw] + 1
        new = cl_ok & ~taken
        if new.any():
            rank = np.cumsum(new, axis=1) - 1
            local = n_lanes[gf][:, None] + rank  # new lanes left to right
            fn, kn = np.nonzero(new)
            lid = local[fn, kn]
            need = int(lid.max()) + 1
            if need > width:
                width = max(2 * width, need)
                ends = np.pad(ends, ((0, 0), (0, width - ends.shape[1])), constant_values=-1)
            ends[gf[fn], lid] = cl[fn, kn]
            labels[cl[fn, kn]] = lid + 1
            n_lanes[gf] += new.sum(axis=1)
    over = np.flatnonzero(n_lanes > 255)
    if over.size:
        f = int(over[0])
        raise ValueError(f"decode: {int(n_lanes[f])} lanes in frame {f} do not fit the uint8 output (the original "
                         "fails on this too)")
    return labels.astype(np.uint8)
