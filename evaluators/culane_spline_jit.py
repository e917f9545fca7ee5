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

__all__ = ["spline_samples"]

_BOUND = 2.0**-44  # culane_spline's bound on what glibc's pow can change, relative to the terms' magnitudes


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
    h = np.empty(max(nmax, 1), np.float64)
    dxf = np.empty_like(h)
    dyf = np.empty_like(h)
    cc = np.empty_like(h)
    ddx = np.empty_like(h)
    ddy = np.empty_like(h)
    mx = np.empty_like(h)
    my = np.empty_like(h)
    for c in range(n_l):
        a0 = pstart[c]
        n = pstart[c + 1] - a0
        o = ostart[c]
        if n == 2:
            for j in range(2):
                out[0, o + j] = px[a0 + j]
                out[1, o + j] = py[a0 + j]
            continue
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
            delta = hi / times
            for axis in range(2):
                ca = coef[s, 4 * axis]
                cb = coef[s, 4 * axis + 1]
                cq = coef[s, 4 * axis + 2]
                cd = coef[s, 4 * axis + 3]
                bound = (abs(ca) + abs(cb) * hi + abs(cq) * hi * hi + abs(cd) * hi * hi * hi) * _BOUND
                for k in range(times):
                    t = delta * k
                    p2 = t * t
                    p3 = p2 * t
                    v = ((ca + cb * t) + cq * p2) + cd * p3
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
