"""The per-frame arithmetic of TuSimple's ``evaluate/lane.py`` (``LaneEval.bench``), vectorised across frames.

Frames are packed into flat arrays (:func:`pack`: all GT lanes in one array, all predicted lanes in another) and
scored together (:func:`score`), one (GT lane, prediction) pair per row of the work array; the result is
bit-for-bit what ``LaneEval.bench`` returns frame by frame.  What each step reproduces (TuSimple/tusimple-benchmark
``evaluate/lane.py``; ``../shared/specs/evaluators.md`` section 1):

* ``get_angle``: a least-squares line ``x = k*y + b`` through the GT points with ``x >= 0`` (sklearn's
  ``LinearRegression`` with intercept); ``theta = arctan(k)``, or 0 with fewer than 2 points; threshold
  ``pixel_thresh / cos(theta)``.  All lanes get the closed form ``k = Sxy / Sxx`` on centred data, vectorised.  It
  differs from sklearn's LAPACK solve by a few units in the last place, which matters only where a compared
  distance lies within those few units of the threshold: integer pixels with a slope such as 3/4 give a threshold
  of exactly 25 in real numbers, and the rounding then decides whether a 25 px miss counts.  For those lanes
  (any compared distance within a relative 1e-9 of the threshold) the threshold is recomputed exactly as lane.py
  computes it, :func:`official_threshold` (sklearn's centring with ``np.average``, then LAPACK's least-squares
  solver, ``np.linalg.lstsq``, and scalar ``arctan`` / ``cos``), which gives sklearn's bits.
* ``line_accuracy``: every value < 0 (and NaN) in pred or GT becomes -100; a row is correct when
  ``|pred - gt| < thresh`` (strict); the accuracy divides by **all** rows (``len(h_samples)``).
* ``bench``: the max accuracy over **all** predictions per GT lane (no one-to-one matching; the first prediction
  wins a tie), matched when ``>= pt_thresh``; ``fp = len(pred) - matched`` (can be negative); with more than 4 GT
  lanes one FN and the lowest line accuracy are forgiven; the divisors ``max(min(4, len(gt)), 1)`` and
  ``len(pred)``; and the early ``(0, 0, 1)`` when ``run_time > max_run_time`` or ``len(pred) > len(gt) + 2``.

The sums keep lane.py's order of additions (GT lanes left to right), so the results are not merely close: they are
the same floats.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["FRAGILE_RTOL", "RULE_NONE", "RULE_RUN_TIME", "RULE_TOO_MANY", "Batch", "Scores", "official_threshold",
           "pack", "score", "thresholds"]

#: ``Scores.rule`` codes: scored normally, or given (0, 0, 1) by the run-time rule or the too-many-lanes rule.
RULE_NONE, RULE_RUN_TIME, RULE_TOO_MANY = 0, 1, 2
#: A compared distance this close (relative) to a lane's threshold makes the lane take :func:`official_threshold`.
FRAGILE_RTOL = 1e-9
#: Work-array elements per chunk (pairs x rows): bounds the temporary arrays to a few MB.
_CHUNK_ELEMENTS = 1 << 20


@dataclass(frozen=True, eq=False)
class Batch:
    """Frames packed for :func:`score`.

    Attributes
    ----------
    gt : ndarray of shape (Lg, H)
        Every GT lane, frame after frame (x per row; any value < 0 means no point).  NaN marks the columns beyond
        a frame's own rows, so a real GT value must never be NaN.
    n_gt : ndarray of shape (F,)
        GT lanes per frame.
    pred : ndarray of shape (Lp, H)
        Every predicted lane, frame after frame (NaN is a missing point, as in lane.py).
    n_pred : ndarray of shape (F,)
        Predicted lanes per frame.
    rows : ndarray of shape (F, H)
        Each frame's ``h_samples``, NaN-padded.
    n_rows : ndarray of shape (F,)
        Rows per frame (at least 1).
    run_time : ndarray of shape (F,)
        Run time per frame in ms (NaN is never above the limit, as in Python).
    """

    gt: np.ndarray
    n_gt: np.ndarray
    pred: np.ndarray
    n_pred: np.ndarray
    rows: np.ndarray
    n_rows: np.ndarray
    run_time: np.ndarray

    @property
    def num_frames(self) -> int:
        """F."""
        return int(self.n_gt.shape[0])


def _stack(arrays: Sequence[np.ndarray], widths: np.ndarray, h: int) -> np.ndarray:
    """Concatenate ``(n_i, w_i)`` arrays (``w_i = widths[i]``) into ``(sum n_i, h)``, NaN-padding beyond ``w_i``."""
    if not arrays:
        return np.zeros((0, h))
    if (widths == h).all():
        return np.concatenate(arrays, axis=0).astype(np.float64, copy=False)
    out = np.full((sum(len(a) for a in arrays), h), np.nan)
    i = 0
    for a, w in zip(arrays, widths, strict=True):
        out[i:i + len(a), :w] = a
        i += len(a)
    return out


def pack(gt: Sequence[np.ndarray], pred: Sequence[np.ndarray], rows: Sequence[np.ndarray],
         run_time: Sequence[float]) -> Batch:
    """Pack per-frame arrays: ``gt[f]`` of shape ``(G_f, H_f)``, ``pred[f]`` ``(P_f, H_f)``, ``rows[f]`` ``(H_f,)``.

    >>> b = pack([np.array([[1.0, 2.0]]), np.zeros((0, 3))], [np.zeros((0, 2)), np.ones((2, 3))],
    ...          [np.array([240.0, 250.0]), np.array([240.0, 250.0, 260.0])], [5.0, 6.0])
    >>> b.gt.tolist(), b.n_pred.tolist(), b.rows.shape
    ([[1.0, 2.0, nan]], [0, 2], (2, 3))
    """
    n = len(rows)
    n_gt = np.fromiter((len(g) for g in gt), dtype=np.intp, count=n)
    n_pred = np.fromiter((len(p) for p in pred), dtype=np.intp, count=n)
    n_rows = np.fromiter((len(r) for r in rows), dtype=np.intp, count=n)
    h = int(n_rows.max(initial=0))
    rows_arr = _stack([np.asarray(r, dtype=np.float64)[None] for r in rows], n_rows, h)
    return Batch(_stack(gt, n_rows, h), n_gt, _stack(pred, n_rows, h), n_pred,
                 rows_arr, n_rows, np.asarray(run_time, dtype=np.float64).reshape(n))


@dataclass(frozen=True, eq=False)
class Scores:
    """Per-frame outcome of :func:`score`.

    Per frame (shape (F,)): ``acc``, ``fp``, ``fn``, the three numbers ``LaneEval.bench`` returns; ``matched``, the
    GT lanes whose best accuracy reached ``pt_thresh``; ``fp_count = n_pred - matched`` and ``fn_count`` (after the
    > 4 lanes rule), the counts behind the rates; ``rule``, a ``RULE_*`` code.  Per GT lane (shape (Lg,), in
    :class:`Batch` order): ``line_acc``, the best accuracy over the frame's predictions; ``best``, the index within
    the frame of the prediction giving it (-1: none); ``thresh``, the angle-adjusted threshold.
    """

    acc: np.ndarray
    fp: np.ndarray
    fn: np.ndarray
    matched: np.ndarray
    fp_count: np.ndarray
    fn_count: np.ndarray
    rule: np.ndarray
    line_acc: np.ndarray
    best: np.ndarray
    thresh: np.ndarray


def thresholds(gt: np.ndarray, rows: np.ndarray, pixel_thresh: float) -> np.ndarray:
    """``pixel_thresh / cos(arctan(k))`` per GT lane, ``k`` the least-squares slope of x against y (closed form).

    ``gt`` and ``rows`` have shape (L, H): x and y per lane and row (NaN columns are ignored).  A vertical lane
    (all x equal) gets exactly ``pixel_thresh``:

    >>> gt = np.array([[100.0, 100.0, 100.0], [0.0, 10.0, -2.0]])
    >>> thresholds(gt, np.array([[0.0, 10.0, 20.0]] * 2), 20).tolist()  # the second lane has slope 1
    [20.0, 28.2842712474619]
    """
    valid = gt >= 0  # lane.py get_angle: the points with x >= 0 (NaN is not)
    cnt = valid.sum(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        ym = np.where(valid, rows, 0.0).sum(axis=-1) / cnt
        xm = np.where(valid, gt, 0.0).sum(axis=-1) / cnt
        dy = np.where(valid, rows - ym[:, None], 0.0)
        dx = np.where(valid, gt - xm[:, None], 0.0)
        sxx = np.einsum("lh,lh->l", dy, dy)
        sxy = np.einsum("lh,lh->l", dy, dx)
        k = np.where((cnt > 1) & (sxx > 0), sxy / sxx, 0.0)
    return pixel_thresh / np.cos(np.arctan(k))


def official_threshold(xs: np.ndarray, ys: np.ndarray, pixel_thresh: float) -> float:
    """The threshold of one GT lane computed as lane.py does it, step by step (slow; used for fragile lanes).

    ``LaneEval.get_angle``: keep the points with ``x >= 0``; with more than one, sklearn's ``LinearRegression``
    centres X and y with ``np.average`` and solves with LAPACK's ``gelsd`` (here through ``np.linalg.lstsq``, the
    same routine), ``theta = np.arctan(k)`` on the scalar; else ``theta = 0``.  Then ``pixel_thresh / np.cos``.

    A lane of slope 3/4 has the threshold 25 in real numbers; lane.py's arithmetic lands just above it (so a miss of
    exactly 25 px counts as correct), the closed form exactly on it:

    >>> xs, ys = np.array([100.0, 115.0, 130.0, 145.0]), np.array([240.0, 260.0, 280.0, 300.0])
    >>> official_threshold(xs, ys, 20)
    25.000000000000004
    >>> float(thresholds(xs[None], ys[None], 20)[0])
    25.0
    """
    keep = xs >= 0
    if keep.sum() > 1:
        x = np.asarray(ys[keep], dtype=np.float64)[:, None]
        y = np.asarray(xs[keep], dtype=np.float64)
        x = x - np.average(x, axis=0)
        y = y - np.average(y, axis=0)
        theta = np.arctan(np.linalg.lstsq(x, y, rcond=None)[0][0])
    else:
        theta = 0
    return float(pixel_thresh / np.cos(theta))


def _pair_counts(gv: np.ndarray, pv: np.ndarray, gi: np.ndarray, pi: np.ndarray, thresh: np.ndarray,
                 official: np.ndarray, gt: np.ndarray, rows: np.ndarray, gt_frame: np.ndarray,
                 pixel_thresh: float) -> np.ndarray:
    """Rows with ``|pred - gt| < thresh`` per (GT lane ``gi``, prediction ``pi``) pair; updates fragile thresholds.

    A pair whose count is the same for every threshold within ``FRAGILE_RTOL`` is exact whatever the last bits of
    the threshold.  The others belong to fragile lanes: those get :func:`official_threshold` (``thresh`` and
    ``official`` are updated in place) and their pairs are counted against it.
    """
    h = gv.shape[1]
    counts = np.empty(gi.size, dtype=np.intp)
    step = max(1, _CHUNK_ELEMENTS // max(h, 1))
    for lo in range(0, gi.size, step):
        g, p = gi[lo:lo + step], pi[lo:lo + step]
        d = np.take(pv, p, axis=0)
        d -= np.take(gv, g, axis=0)
        np.abs(d, out=d)
        t = thresh[g][:, None]
        below = np.add.reduce(d < t * (1 - FRAGILE_RTOL), axis=1, dtype=np.intp)
        fragile = below != np.add.reduce(d < t * (1 + FRAGILE_RTOL), axis=1, dtype=np.intp)
        if fragile.any():
            for lane in np.unique(g[fragile]):
                if not official[lane]:
                    w = int(np.count_nonzero(~np.isnan(gt[lane])))
                    thresh[lane] = official_threshold(gt[lane, :w], rows[gt_frame[lane], :w], pixel_thresh)
                    official[lane] = True
            below[fragile] = (d[fragile] < thresh[g[fragile]][:, None]).sum(axis=1)
        counts[lo:lo + step] = below
    return counts


def score(batch: Batch, *, pixel_thresh: float = 20, pt_thresh: float = 0.85,
          max_run_time: float = 200) -> Scores:
    """Score every frame of ``batch`` as ``LaneEval.bench`` does.

    >>> rows = np.arange(240.0, 720.0, 10.0)
    >>> gt = np.vstack([np.linspace(600, 300, rows.size), np.linspace(700, 1000, rows.size)])
    >>> s = score(pack([gt], [gt + 5], [rows], [10.0]))
    >>> float(s.acc[0]), float(s.fp[0]), float(s.fn[0])
    (1.0, 0.0, 0.0)
    >>> s = score(pack([gt], [gt[:1]], [rows], [201.0]))  # over 200 ms: (0, 0, 1)
    >>> float(s.acc[0]), float(s.fp[0]), float(s.fn[0]), int(s.rule[0]) == RULE_RUN_TIME
    (0.0, 0.0, 1.0, True)
    """
    b = batch
    f = b.num_frames
    n_gt, n_pred, n_rows = b.n_gt, b.n_pred, b.n_rows
    frame_ids = np.arange(f)
    gt_frame = np.repeat(frame_ids, n_gt)
    gt_off = np.cumsum(n_gt) - n_gt
    pred_off = np.cumsum(n_pred) - n_pred
    # lane.py: `if running_time > 200 or len(gt) + 2 < len(pred): return 0., 0., 1.` (run time tested first)
    rule = np.where(b.run_time > max_run_time, RULE_RUN_TIME, np.where(n_pred > n_gt + 2, RULE_TOO_MANY, RULE_NONE))
    thresh = thresholds(b.gt, b.rows[gt_frame], pixel_thresh)
    official = np.zeros(thresh.shape, dtype=bool)

    # one pair per (GT lane, prediction) of every frame that is compared, ordered frame, GT lane, prediction
    n_pairs = np.where(rule == RULE_NONE, n_gt * n_pred, 0)
    pair_frame = np.repeat(frame_ids, n_pairs)
    q = np.arange(pair_frame.size) - np.repeat(np.cumsum(n_pairs) - n_pairs, n_pairs)
    p_of = n_pred[pair_frame]
    g_local = q // np.maximum(p_of, 1)
    p_local = q - g_local * p_of
    gi = gt_off[pair_frame] + g_local
    pi = pred_off[pair_frame] + p_local
    # lane.py line_accuracy: values < 0 (NaN too) become -100; NaN stays only in the padding, which never matches
    gv = np.where(b.gt >= 0, b.gt, -100.0)
    gv[np.isnan(b.gt)] = np.nan
    pv = np.where(b.pred >= 0, b.pred, -100.0)
    counts = _pair_counts(gv, pv, gi, pi, thresh, official, b.gt, b.rows, gt_frame, pixel_thresh)
    acc = counts / n_rows[pair_frame]

    line_acc = np.zeros(thresh.shape)
    best = np.full(thresh.shape, -1, dtype=np.intp)
    if acc.size:
        starts = np.flatnonzero(p_local == 0)
        seg_max = np.maximum.reduceat(acc, starts)
        seg = np.repeat(np.arange(starts.size), np.diff(np.append(starts, acc.size)))
        first = np.minimum.reduceat(np.where(acc == seg_max[seg], p_local, np.iinfo(np.intp).max), starts)
        line_acc[gi[starts]] = seg_max
        best[gi[starts]] = first

    # per frame, on a (F, G) matrix so that the sum runs over the GT lanes left to right as Python's sum() does
    g_max = int(n_gt.max(initial=0))
    lane_pos = np.arange(thresh.size) - gt_off[gt_frame]
    la = np.zeros((f, g_max))
    la[gt_frame, lane_pos] = line_acc
    lane_ok = np.arange(g_max) < n_gt[:, None]
    matched = ((la >= pt_thresh) & lane_ok).sum(axis=1)
    fn = n_gt - matched
    fn = np.where((n_gt > 4) & (fn > 0), fn - 1, fn)
    s = np.zeros(f)
    for j in range(g_max):
        s = s + la[:, j]  # padding adds 0.0, which changes nothing
    low = np.where(lane_ok, la, np.inf).min(axis=1, initial=np.inf)
    s = np.where(n_gt > 4, s - low, s)
    fp_count = n_pred - matched
    early = rule != RULE_NONE
    acc_f = np.where(early, 0.0, s / np.maximum(np.minimum(4, n_gt), 1))
    fp_f = np.where(early | (n_pred == 0), 0.0, fp_count / np.maximum(n_pred, 1))
    fn_f = np.where(early, 1.0, fn / np.maximum(np.minimum(n_gt, 4), 1))
    zero = np.zeros(f, dtype=np.intp)
    return Scores(acc_f, fp_f, fn_f, np.where(early, zero, matched), np.where(early, zero, fp_count),
                  np.where(early, zero, fn), rule, line_acc, best, thresh)
