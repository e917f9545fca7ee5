"""numba kernel behind :func:`~lanebench.evaluators.culane_spline.interpolate_lanes`: the SCNN C++
``Spline::splineInterpTimes`` of many lanes in one scalar loop, bit for bit what the numpy code computes.

The arithmetic is the C++'s (see :mod:`.culane_spline` for why each step is exact): float32 differences, double
TDMA in the C++ order, ``((a + b t) + c t^2) + d t^3`` with the powers as products, float32 samples.  numba does
not contract ``a * b + c`` into a fused multiply-add unless asked (``fastmath`` is off), and ``error_model="numpy"``
makes a zero chord give the C++'s inf / NaN instead of raising.  A sample whose float32 value could depend on the
last bits of glibc's ``pow`` (the rigorous bound of :mod:`.culane_spline` straddles a float32 rounding boundary)
is listed in ``unsure``; :func:`~lanebench.evaluators.culane_spline.interpolate_lanes` recomputes those with the C
library's ``pow`` (``numpy.float_power``), as the numpy path does.

numba is imported only here; the kernel is cached on disk (``cache=True``).
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["spline_samples", "spline_vertices"]

_BOUND = 2.0**-44  # culane_spline's bound on what glibc's pow can change, relative to the terms' magnitudes


@numba.njit(cache=True, inline="always")
def _cubic(a, b, c, d, t):  # pragma: no cover - compiled
    """A spline sample in the C++ order, ``((a + b t) + c t^2) + d t^3``, the powers as products."""
    p2 = t * t
    return ((a + b * t) + c * p2) + d * (p2 * t)


@numba.njit(cache=True, inline="always")
def _pow_bound(a, b, c, d, h):  # pragma: no cover - compiled
    """:data:`_BOUND` scaled to a segment's terms (``t < h``): how far glibc's ``pow`` can move its samples."""
    return (abs(a) + abs(b) * h + abs(c) * h * h + abs(d) * h * h * h) * _BOUND


@numba.njit(cache=True, nogil=True, inline="always")
def _scratch(n):  # pragma: no cover - compiled
    """The eight float64 scratch arrays :func:`_coefficients` needs for lanes of up to ``n`` points."""
    m = max(n, 1)
    return (np.empty(m, np.float64), np.empty(m, np.float64), np.empty(m, np.float64), np.empty(m, np.float64),
            np.empty(m, np.float64), np.empty(m, np.float64), np.empty(m, np.float64), np.empty(m, np.float64))


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _coefficients(px, py, a0, n, s0, coef, h, dxf, dyf, cc, ddx, ddy, mx, my):  # pragma: no cover - compiled
    """``Spline::cal_fun`` of the lane ``px[a0:a0 + n]`` (n >= 3): rows ``s0 .. s0 + n - 2`` of ``coef`` get the
    ``ax bx cx dx ay by cy dy h`` of its segments (``h`` and the other arrays: scratch of at least n values)."""
    for i in range(n - 1):
        dxf[i] = np.float64(px[a0 + i + 1] - px[a0 + i])  # float32 subtraction, as the C++
        dyf[i] = np.float64(py[a0 + i + 1] - py[a0 + i])
        h[i] = np.sqrt(dxf[i] * dxf[i] + dyf[i] * dyf[i])
    # TDMA (Spline::cal_fun): m = n - 2 unknowns; a_i = h_i, b_i = 2 (h_i + h_i+1), c_i = h_i+1
    m = n - 2
    for i in range(m):
        cc[i] = h[i + 1]
        ddx[i] = 6.0 * (dxf[i + 1] / h[i + 1] - dxf[i] / h[i])
        ddy[i] = 6.0 * (dyf[i + 1] / h[i + 1] - dyf[i] / h[i])
    b0 = 2.0 * (h[0] + h[1])
    cc[0] = cc[0] / b0
    ddx[0] = ddx[0] / b0
    ddy[0] = ddy[0] / b0
    for i in range(1, m):
        tmp = 2.0 * (h[i] + h[i + 1]) - h[i] * cc[i - 1]
        cc[i] = cc[i] / tmp
        ddx[i] = (ddx[i] - h[i] * ddx[i - 1]) / tmp
        ddy[i] = (ddy[i] - h[i] * ddy[i - 1]) / tmp
    mx[n - 2] = ddx[m - 1]
    my[n - 2] = ddy[m - 1]
    for i in range(n - 4, -1, -1):
        mx[i + 1] = ddx[i] - cc[i] * mx[i + 2]
        my[i + 1] = ddy[i] - cc[i] * my[i + 2]
    mx[0] = 0.0
    mx[n - 1] = 0.0
    my[0] = 0.0
    my[n - 1] = 0.0
    for i in range(n - 1):
        hi = h[i]
        s = s0 + i
        coef[s, 0] = np.float64(px[a0 + i])
        coef[s, 1] = dxf[i] / hi - (2.0 * hi * mx[i] + hi * mx[i + 1]) / 6.0
        coef[s, 2] = mx[i] / 2.0
        coef[s, 3] = (mx[i + 1] - mx[i]) / (6.0 * hi)
        coef[s, 4] = np.float64(py[a0 + i])
        coef[s, 5] = dyf[i] / hi - (2.0 * hi * my[i] + hi * my[i + 1]) / 6.0
        coef[s, 6] = my[i] / 2.0
        coef[s, 7] = (my[i + 1] - my[i]) / (6.0 * hi)
        coef[s, 8] = hi


@numba.njit(cache=True, nogil=True, error_model="numpy")
def spline_samples(px, py, pstart, times):  # pragma: no cover - compiled
    """Samples of every lane ``px[pstart[i]:pstart[i + 1]]`` (float32, at least 2 points each).

    Returns ``(out, ostart, coef, unsure)``: float32 (M, 2) samples (Fortran order) lane after lane (a two-point
    lane as it is, otherwise ``(n - 1) * times`` samples and the last point), their offsets, the float64 (S, 9)
    coefficients ``ax bx cx dx ay by cy dy h`` of every spline segment, and int64 (U, 4) rows ``(sample, axis,
    segment, k)`` of the samples to recompute with the C library's ``pow`` at ``t = h / times * k``.
    """
    n_l = len(pstart) - 1
    ostart = np.empty(n_l + 1, np.int64)
    ostart[0] = 0
    n_seg = 0
    for c in range(n_l):
        n = pstart[c + 1] - pstart[c]
        ostart[c + 1] = ostart[c] + (2 if n == 2 else (n - 1) * times + 1)
        if n > 2:
            n_seg += n - 1
    out = np.empty((2, ostart[n_l]), np.float32)  # returned transposed: x and y contiguous (Fortran order)
    coef = np.empty((n_seg, 9), np.float64)
    unsure = np.empty((16, 4), np.int64)
    n_u = 0
    s0 = 0
    nmax = 0
    for c in range(n_l):
        nmax = max(nmax, pstart[c + 1] - pstart[c])
    h, dxf, dyf, cc, ddx, ddy, mx, my = _scratch(nmax)
    for c in range(n_l):
        a0 = pstart[c]
        n = pstart[c + 1] - a0
        o = ostart[c]
        if n == 2:
            for j in range(2):
                out[0, o + j] = px[a0 + j]
                out[1, o + j] = py[a0 + j]
            continue
        _coefficients(px, py, a0, n, s0, coef, h, dxf, dyf, cc, ddx, ddy, mx, my)
        for i in range(n - 1):
            hi = h[i]
            s = s0 + i
            delta = hi / times
            for axis in range(2):
                ca = coef[s, 4 * axis]
                cb = coef[s, 4 * axis + 1]
                cq = coef[s, 4 * axis + 2]
                cd = coef[s, 4 * axis + 3]
                bound = _pow_bound(ca, cb, cq, cd, hi)
                for k in range(times):
                    v = _cubic(ca, cb, cq, cd, delta * k)
                    j = o + i * times + k
                    out[axis, j] = np.float32(v)
                    if np.isfinite(v) and np.float32(v - bound) != np.float32(v + bound):
                        if n_u == len(unsure):
                            grown = np.empty((2 * n_u, 4), np.int64)
                            grown[:n_u] = unsure
                            unsure = grown
                        unsure[n_u, 0] = j
                        unsure[n_u, 1] = axis
                        unsure[n_u, 2] = s
                        unsure[n_u, 3] = k
                        n_u += 1
        e = ostart[c + 1] - 1
        out[0, e] = px[a0 + n - 1]
        out[1, e] = py[a0 + n - 1]
        s0 += n - 1
    return out.T, ostart, coef, unsure[:n_u]


_LIM = 2.0**31 - 256  # culane_raster.lane_vertices' bound on a kept vertex (beyond it: the cvRound path)


@numba.njit(cache=True, inline="always")
def _keep(rx, ry, prx, pry, xs, ys, k):  # pragma: no cover - compiled
    """Write the rounded vertex ``(rx, ry)`` at ``k`` and keep it (``k + 1``) when it differs from the last kept
    one ``(prx, pry)``, without a branch (NaN never equals: a NaN vertex is kept, and flagged).  Returns ``(k, ok)``;
    ``ok`` False for a value that is NaN or beyond ``2**31 - 256``."""
    ok = abs(rx) < _LIM and abs(ry) < _LIM
    xs[k] = np.int64(rx) if ok else 0
    ys[k] = np.int64(ry) if ok else 0
    return k + ((rx != prx) | (ry != pry)), ok


@numba.njit(cache=True, inline="always")
def _not_plain(v, bound):  # pragma: no cover - compiled
    """1 when :func:`_round_sample` cannot answer ``floor(v + 0.5)`` (near a half-integer, large or NaN)."""
    d = abs(v - np.floor(v) - 0.5)
    return np.int64(not (d > bound + abs(v) * 2.0**-23 + 2.0**-40 and abs(v) < 4194304.0))


@numba.njit(cache=True, inline="always")
def _round_sample(v, bound):  # pragma: no cover - compiled
    """``rint(float32(v'))`` for every ``v'`` within ``bound`` of ``v`` when they all agree (the vertex the C++
    draws, whatever glibc's ``pow`` gave), else NaN.

    Fast case: ``v`` farther than ``bound`` plus a float32 rounding step from the half-integer between two
    candidates, so float32 rounding cannot carry it across; otherwise both ends of the interval are rounded."""
    f = np.floor(v)
    if abs(v - f - 0.5) > bound + abs(v) * 2.0**-23 + 2.0**-40 and abs(v) < 4194304.0:
        # 2**22: float32 holds every half-integer below it; v + 0.5 is exact enough this far from one
        return np.floor(v + 0.5)
    a = np.rint(np.float64(np.float32(v - bound)))
    b = np.rint(np.float64(np.float32(v + bound)))
    return a if a == b else np.nan


@numba.njit(cache=True, nogil=True, error_model="numpy")
def spline_vertices(px, py, pstart, times, w, h):  # pragma: no cover - compiled
    """:func:`spline_samples` followed by ``lane_vertices`` (``cvRound`` of the float32 samples, consecutive
    repeats dropped) without materialising the samples: the integer vertices ``cv::line`` draws.

    Returns ``(verts, vstart, status, far, up, down)``: the int64 vertices lane after lane as a ``(2, K)`` array of
    x and y rows (lane ``c`` is columns ``vstart[c] .. vstart[c + 1] - 1``; its transpose is the ``(K, 2)`` vertex
    array without a copy, each column contiguous), and per lane: ``status`` 1 when this kernel could not settle it (a
    sample whose vertex could depend on glibc's ``pow``, a non-finite sample or one beyond ``2**31 - 256``: the
    caller takes :func:`spline_samples` and ``lane_vertices`` for it; it has no vertices here), ``far`` when a
    vertex lies beyond ``8 w + 64`` / ``8 h + 64``, ``up`` / ``down`` when a step goes down / up the image.
    """
    n_l = len(pstart) - 1
    cap = 0
    nmax = 1
    for c in range(n_l):
        n = pstart[c + 1] - pstart[c]
        cap += 2 if n == 2 else (n - 1) * times + 1
        nmax = max(nmax, n)
    verts = np.empty((2, cap), np.int64)  # x row and y row: the caller's (K, 2) vertices are its transpose
    xs = verts[0]
    ys = verts[1]
    vstart = np.zeros(n_l + 1, np.int64)
    status = np.zeros(n_l, np.int64)
    far = np.zeros(n_l, np.bool_)
    up = np.zeros(n_l, np.bool_)
    down = np.zeros(n_l, np.bool_)
    coef = np.empty((nmax, 9), np.float64)
    sx = np.empty(times, np.float64)
    sy = np.empty(times, np.float64)
    hh, dxf, dyf, cc, ddx, ddy, mx, my = _scratch(nmax)
    fx = 8 * w + 64
    fy = 8 * h + 64
    k = 0
    for c in range(n_l):
        a0 = pstart[c]
        n = pstart[c + 1] - a0
        k0 = k
        bad = False
        prx = np.nan
        pry = np.nan
        if n > 2:
            _coefficients(px, py, a0, n, 0, coef, hh, dxf, dyf, cc, ddx, ddy, mx, my)
        for s in range(n - 1 if n > 2 else 0):
            hi = coef[s, 8]
            delta = hi / times
            xa, xb, xc, xd = coef[s, 0], coef[s, 1], coef[s, 2], coef[s, 3]
            ya, yb, yc, yd = coef[s, 4], coef[s, 5], coef[s, 6], coef[s, 7]
            bx = _pow_bound(xa, xb, xc, xd, hi)
            by = _pow_bound(ya, yb, yc, yd, hi)
            # the segment's samples in a loop without branches (it vectorises), then the rare unsure ones again
            unsure = 0
            for kk in range(times):
                vx = _cubic(xa, xb, xc, xd, delta * kk)
                vy = _cubic(ya, yb, yc, yd, delta * kk)
                sx[kk] = np.floor(vx + 0.5)
                sy[kk] = np.floor(vy + 0.5)
                unsure += _not_plain(vx, bx) | _not_plain(vy, by)
            if unsure:
                for kk in range(times):
                    sx[kk] = _round_sample(_cubic(xa, xb, xc, xd, delta * kk), bx)
                    sy[kk] = _round_sample(_cubic(ya, yb, yc, yd, delta * kk), by)
            for kk in range(times):
                k, ok = _keep(sx[kk], sy[kk], prx, pry, xs, ys, k)
                bad |= not ok
                prx = sx[kk]
                pry = sy[kk]
        # a two-point lane's points and every lane's last point: the float32 values themselves
        for i in range(a0 + (0 if n == 2 else n - 1), a0 + n):
            rx = np.rint(np.float64(px[i]))
            ry = np.rint(np.float64(py[i]))
            k, ok = _keep(rx, ry, prx, pry, xs, ys, k)
            bad |= not ok
            prx = rx
            pry = ry
        if bad:
            k = k0
            status[c] = 1
        for i in range(k0, k):
            if abs(xs[i]) > fx or abs(ys[i]) > fy:
                far[c] = True
            if i > k0:
                if ys[i] > ys[i - 1]:
                    up[c] = True
                elif ys[i] < ys[i - 1]:
                    down[c] = True
        vstart[c + 1] = k
    return verts[:, :k], vstart, status, far, up, down
