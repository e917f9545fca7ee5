"""The CULane C++ lane interpolation (SCNN lane_evaluation ``Spline::splineInterpTimes``), bit for bit.

A lane of more than two points is interpolated by a natural cubic spline (end moments zero) of x and of y against
the cumulative chord length, solved with the Thomas algorithm (TDMA), and sampled ``times`` (50) times per segment
at ``t = k * h / times``, ``k = 0 .. times - 1``; the last input point is appended.  A two-point lane is used as
it is.

What makes it bit-exact:

* the points are ``cv::Point2f``: the file's doubles are rounded to float32, and the differences
  ``p[i+1].x - p[i].x`` are float32 subtractions (the C++ subtracts two floats);
* everything else is double arithmetic in the C++ order of operations;
* ``pow(t, 2)`` and ``pow(t, 3)`` are glibc's ``pow`` (the tool is built without optimisation, so they are calls,
  and glibc's ``pow`` is not always correctly rounded).  Products ``t * t`` and ``t * t * t`` are used first and
  every sample whose float32 result could depend on the last bits of the powers (a rigorous error bound
  straddles a float32 rounding boundary) is recomputed with ``numpy.float_power``, which calls the C library's
  ``pow``;
* the samples are rounded to float32 (``Point2f(x1, y1)``);
* a zero chord (consecutive duplicate points) divides by zero: the spline becomes NaN everywhere except the
  appended last point, as in the C++.
"""

from __future__ import annotations

import math

import numpy as np

from lanebench.jit import kernels

__all__ = ["interpolate_lane", "interpolate_lanes", "spline_coefficients", "spline_vertices"]

_TIMES = 50
_LONG_LANE = 256  # lanes of more points are interpolated one by one (the batch pads every lane to the longest)


def spline_coefficients(points: np.ndarray) -> tuple[np.ndarray, ...]:
    """Per-segment coefficients ``(ax, bx, cx, dx, ay, by, cy, dy, h)`` of the C++ ``Spline::cal_fun``.

    Parameters
    ----------
    points:
        float32 array of shape (n, 2), n >= 3.

    Returns
    -------
    Nine float64 arrays of length n - 1.
    """
    p = np.asarray(points, dtype=np.float32)
    n = len(p)
    if n < 3:
        raise ValueError(f"the spline needs at least 3 points, got {n}")
    # float32 differences, as the C++ subtracts two floats
    dxf = (p[1:, 0] - p[:-1, 0]).astype(np.float64)
    dyf = (p[1:, 1] - p[:-1, 1]).astype(np.float64)
    # pow(float, 2) of a float is exact in double, so it equals the product
    h = np.sqrt(dxf * dxf + dyf * dyf)
    if np.all(h > 0) and np.all(np.isfinite(h)):
        try:
            mx, my = _moments(h.tolist(), dxf.tolist(), dyf.tolist())
        except (ZeroDivisionError, OverflowError):
            mx, my = _moments(h, dxf, dyf, np.float64)
    else:
        mx, my = _moments(h, dxf, dyf, np.float64)
    with np.errstate(all="ignore"):
        ax = p[:-1, 0].astype(np.float64)
        ay = p[:-1, 1].astype(np.float64)
        bx = dxf / h - (2 * h * mx[:-1] + h * mx[1:]) / 6
        by = dyf / h - (2 * h * my[:-1] + h * my[1:]) / 6
        cx = mx[:-1] / 2
        cy = my[:-1] / 2
        dx = (mx[1:] - mx[:-1]) / (6 * h)
        dy = (my[1:] - my[:-1]) / (6 * h)
    return ax, bx, cx, dx, ay, by, cy, dy, h


def _moments(h, dxf, dyf, f: type = float) -> tuple[np.ndarray, np.ndarray]:
    """Second derivatives M (natural spline) by the C++ TDMA, one pass down and one back up.

    With ``f=float`` it runs on Python floats (the same IEEE doubles, and fast for short lanes; a zero chord raises
    ``ZeroDivisionError``); with ``f=np.float64`` division by zero gives inf / NaN as the C++ gets for a zero chord.
    """
    if f is not float:
        h, dxf, dyf = ([f(v) for v in seq] for seq in (h, dxf, dyf))
    m = len(h) - 1  # n - 2 unknowns
    with np.errstate(all="ignore"):
        a = h[:m]
        b = [f(2) * (h[i] + h[i + 1]) for i in range(m)]
        c = list(h[1 : m + 1])
        ddx = [f(6) * (dxf[i + 1] / h[i + 1] - dxf[i] / h[i]) for i in range(m)]
        ddy = [f(6) * (dyf[i + 1] / h[i + 1] - dyf[i] / h[i]) for i in range(m)]
        c[0] = c[0] / b[0]
        ddx[0] = ddx[0] / b[0]
        ddy[0] = ddy[0] / b[0]
        for i in range(1, m):
            tmp = b[i] - a[i] * c[i - 1]
            c[i] = c[i] / tmp
            ddx[i] = (ddx[i] - a[i] * ddx[i - 1]) / tmp
            ddy[i] = (ddy[i] - a[i] * ddy[i - 1]) / tmp
        n = m + 2
        mx = [f(0)] * n
        my = [f(0)] * n
        mx[n - 2] = ddx[m - 1]
        my[n - 2] = ddy[m - 1]
        for i in range(n - 4, -1, -1):
            mx[i + 1] = ddx[i] - c[i] * mx[i + 2]
            my[i + 1] = ddy[i] - c[i] * my[i + 2]
    mx[0] = mx[n - 1] = f(0)
    my[0] = my[n - 1] = f(0)
    return np.array(mx, dtype=np.float64), np.array(my, dtype=np.float64)


def _eval_axis(a, b, c, d, t, p2, p3):
    """``a + b*t1 + c*pow(t1,2) + d*pow(t1,3)`` in the C++ order."""
    return ((a + b * t) + c * p2) + d * p3


def interpolate_lane(points: np.ndarray, times: int = _TIMES) -> np.ndarray:
    """The C++ ``splineInterpTimes(lane, times)`` result as float32 points (two-point lanes are returned as is).

    Parameters
    ----------
    points:
        float32 (or float64, rounded to float32 as ``Point2f`` does) array of shape (n, 2), n >= 2.
    times:
        Samples per segment (the C++ uses 50).

    Returns
    -------
    float32 array of shape ``((n - 1) * times + 1, 2)`` for n > 2, the input for n == 2.

    Examples
    --------
    >>> out = interpolate_lane(np.array([[0, 0], [10, 10], [20, 30]], np.float32), times=2)
    >>> out.shape, out[0].tolist(), out[-1].tolist()
    ((5, 2), [0.0, 0.0], [20.0, 30.0])
    """
    p = np.asarray(points, dtype=np.float32)
    n = len(p)
    if n < 2:
        raise ValueError(f"a lane needs at least 2 points to be drawn, got {n}")
    if n == 2:
        return p.copy()
    ax, bx, cx, dx, ay, by, cy, dy, h = spline_coefficients(p)
    k = np.arange(times, dtype=np.float64)
    with np.errstate(all="ignore"):
        delta = h / times
        t = (delta[:, None] * k[None, :]).ravel()
        seg = np.repeat(np.arange(n - 1), times)
        cols = (ax[seg], bx[seg], cx[seg], dx[seg], ay[seg], by[seg], cy[seg], dy[seg])
        p2 = t * t
        p3 = p2 * t
        out = np.empty((len(t) + 1, 2), dtype=np.float32)
        for axis, (a, b, c, d) in enumerate((cols[:4], cols[4:])):
            v = _eval_axis(a, b, c, d, t, p2, p3)
            f = v.astype(np.float32)
            # rigorous bound on what glibc pow could change: 2**-44 of the sum of the terms' magnitudes
            bound = (np.abs(a) + np.abs(b * t) + np.abs(c) * p2 + np.abs(d) * p3) * 2.0**-44
            unsure = (v - bound).astype(np.float32) != (v + bound).astype(np.float32)
            unsure &= np.isfinite(v)
            if unsure.any():
                tu = t[unsure]
                v_exact = _eval_axis(a[unsure], b[unsure], c[unsure], d[unsure], tu,
                                     np.float_power(tu, 2.0), np.float_power(tu, 3.0))
                f[unsure] = v_exact.astype(np.float32)
            out[:-1, axis] = f
    out[-1] = p[-1]
    return out


def _reference_interpolate(points: np.ndarray, times: int = _TIMES) -> np.ndarray:
    """Slow scalar version with ``math.pow`` (glibc) for every sample, for tests."""
    p = np.asarray(points, dtype=np.float32)
    if len(p) == 2:
        return p.copy()
    ax, bx, cx, dx, ay, by, cy, dy, h = spline_coefficients(p)
    res = []
    for j in range(len(h)):
        delta = float(h[j]) / times
        for kk in range(times):
            t1 = delta * kk
            x1 = float(ax[j]) + float(bx[j]) * t1 + float(cx[j]) * math.pow(t1, 2) + float(dx[j]) * math.pow(t1, 3)
            y1 = float(ay[j]) + float(by[j]) * t1 + float(cy[j]) * math.pow(t1, 2) + float(dy[j]) * math.pow(t1, 3)
            res.append((x1, y1))
    res.append((float(p[-1, 0]), float(p[-1, 1])))
    return np.array(res, dtype=np.float64).astype(np.float32)


def _moments_padded(h: np.ndarray, dxf: np.ndarray, dyf: np.ndarray, nseg: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """The C++ TDMA for many lanes at once, padded to a common length.

    ``h``, ``dxf``, ``dyf``: (L, S) with each lane's ``nseg[l]`` real segments first (all ``h > 0``, finite).  The
    rows past a lane's ``nseg - 1`` unknowns are identity rows (a = c = d = 0, b = 1): the forward sweep of the
    real rows is unchanged, the padded moments are 0, and the last real row gets ``d - c * 0 = d``, which is the
    C++'s ``Mx[n-2] = Dx[n-3]`` (c is finite for h > 0).  Element-wise IEEE arithmetic: each lane's moments are
    the C++'s.
    """
    n_lanes, smax = h.shape
    m = smax - 1
    real = np.arange(m)[None, :] < (nseg - 1)[:, None]
    h0, h1 = h[:, :m], h[:, 1 : m + 1]
    a = np.where(real, h0, 0.0)
    b = np.where(real, 2 * (h0 + h1), 1.0)
    c = np.where(real, h1, 0.0)
    ddx = np.where(real, 6 * (dxf[:, 1 : m + 1] / h1 - dxf[:, :m] / h0), 0.0)
    ddy = np.where(real, 6 * (dyf[:, 1 : m + 1] / h1 - dyf[:, :m] / h0), 0.0)
    c[:, 0] = c[:, 0] / b[:, 0]
    ddx[:, 0] = ddx[:, 0] / b[:, 0]
    ddy[:, 0] = ddy[:, 0] / b[:, 0]
    for i in range(1, m):
        tmp = b[:, i] - a[:, i] * c[:, i - 1]
        c[:, i] = c[:, i] / tmp
        ddx[:, i] = (ddx[:, i] - a[:, i] * ddx[:, i - 1]) / tmp
        ddy[:, i] = (ddy[:, i] - a[:, i] * ddy[:, i - 1]) / tmp
    mx = np.zeros((n_lanes, smax + 1))
    my = np.zeros((n_lanes, smax + 1))
    mx[:, m] = ddx[:, m - 1]
    my[:, m] = ddy[:, m - 1]
    for i in range(m - 2, -1, -1):
        mx[:, i + 1] = ddx[:, i] - c[:, i] * mx[:, i + 2]
        my[:, i + 1] = ddy[:, i] - c[:, i] * my[:, i + 2]
    mx[:, 0] = 0.0
    my[:, 0] = 0.0
    last = nseg  # index n - 1 of each lane
    mx[np.arange(n_lanes), last] = 0.0
    my[np.arange(n_lanes), last] = 0.0
    return mx, my


def interpolate_lanes(lanes: list[np.ndarray], times: int = _TIMES, *, jit: bool | None = None
                      ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`interpolate_lane` for many lanes at once (each with at least 2 points), bit for bit the same.

    Parameters
    ----------
    lanes:
        float32 (or float64, rounded to float32) arrays of shape (n, 2), n >= 2.
    times:
        Samples per segment (the C++ uses 50).
    jit:
        The numba kernel of :mod:`.culane_spline_jit` when numba can be imported (``None``; ``LANEBENCH_JIT=0``
        turns it off), never (``False``, the numpy code below), always (``True``).  Both give the same bits.

    Returns
    -------
    ``(points, offsets)``: float32 array (M, 2) of all lanes' samples one after the other, and int64 offsets
    (len(lanes) + 1) so that lane ``i`` is ``points[offsets[i]:offsets[i + 1]]``.
    """
    sizes = np.array([len(p) for p in lanes], dtype=np.int64)
    if (sizes < 2).any():
        raise ValueError("every lane needs at least 2 points")
    kernel = _kernel(jit)
    if kernel is not None and len(lanes):
        return _interpolate_jit(kernel, lanes, sizes, times)
    return _interpolate_numpy(lanes, sizes, times)


def _kernel(jit: bool | None):
    """:func:`.culane_spline_jit.spline_samples`, or ``None`` for the numpy path."""
    mod = kernels("lanebench.evaluators.culane_spline_jit", jit)
    return None if mod is None else mod.spline_samples


def _interpolate_jit(kernel, lanes: list[np.ndarray], sizes: np.ndarray, times: int
                     ) -> tuple[np.ndarray, np.ndarray]:
    pstart = np.zeros(len(lanes) + 1, dtype=np.int64)
    np.cumsum(sizes, out=pstart[1:])
    pts = np.concatenate([np.asarray(p, dtype=np.float32).reshape(-1, 2) for p in lanes])
    with np.errstate(all="ignore"):
        out, offsets, coef, unsure = kernel(np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1]),
                                            pstart, times)
        if len(unsure):
            # the samples the kernel could not settle with t * t, t * t * t: the C library's pow, as the C++
            j, axis, s, k = unsure.T
            tu = coef[s, 8] / times * k
            c = coef[s[:, None], 4 * axis[:, None] + np.arange(4)[None, :]]
            out[j, axis] = _eval_axis(c[:, 0], c[:, 1], c[:, 2], c[:, 3], tu, np.float_power(tu, 2.0),
                                      np.float_power(tu, 3.0)).astype(np.float32)
    return out, offsets


def _interpolate_numpy(lanes: list[np.ndarray], sizes: np.ndarray, times: int) -> tuple[np.ndarray, np.ndarray]:
    out_sizes = np.where(sizes == 2, 2, (sizes - 1) * times + 1)
    offsets = np.concatenate([[0], np.cumsum(out_sizes)]).astype(np.int64)
    out = np.empty((int(offsets[-1]), 2), dtype=np.float32)
    spline_idx = []
    for i, n in enumerate(sizes.tolist()):
        if n == 2:
            out[offsets[i] : offsets[i] + 2] = np.asarray(lanes[i], dtype=np.float32)
        elif n > _LONG_LANE:
            # a very long lane on its own: the padded TDMA below loops over the longest lane of the batch
            out[offsets[i] : offsets[i + 1]] = interpolate_lane(lanes[i], times)
        else:
            spline_idx.append(i)
    if not spline_idx:
        return out, offsets
    nmax = int(sizes[spline_idx].max())
    p = np.empty((len(spline_idx), nmax, 2), dtype=np.float32)
    for r, i in enumerate(spline_idx):
        lane = np.asarray(lanes[i], dtype=np.float32)
        p[r, : len(lane)] = lane
        p[r, len(lane) :] = lane[-1]
    n_pts = sizes[spline_idx]
    nseg = n_pts - 1
    with np.errstate(all="ignore"):
        dxf = (p[:, 1:, 0] - p[:, :-1, 0]).astype(np.float64)
        dyf = (p[:, 1:, 1] - p[:, :-1, 1]).astype(np.float64)
        h = np.sqrt(dxf * dxf + dyf * dyf)
        real_seg = np.arange(nmax - 1)[None, :] < nseg[:, None]
        good = np.all(~real_seg | ((h > 0) & np.isfinite(h)), axis=1)
        for r in np.flatnonzero(~good).tolist():
            # a zero or non-finite chord: the exact NaN/inf arithmetic of the scalar path
            i = spline_idx[r]
            out[offsets[i] : offsets[i + 1]] = interpolate_lane(lanes[i], times)
        if not good.any():
            return out, offsets
        rows = np.flatnonzero(good)
        p, dxf, dyf, h, nseg, real_seg = p[rows], dxf[rows], dyf[rows], h[rows], nseg[rows], real_seg[rows]
        h = np.where(real_seg, h, 1.0)
        mx, my = _moments_padded(h, dxf, dyf, nseg)
        ax = p[:, :-1, 0].astype(np.float64)
        ay = p[:, :-1, 1].astype(np.float64)
        bx = dxf / h - (2 * h * mx[:, :-1] + h * mx[:, 1:]) / 6
        by = dyf / h - (2 * h * my[:, :-1] + h * my[:, 1:]) / 6
        cx = mx[:, :-1] / 2
        cy = my[:, :-1] / 2
        ddx = (mx[:, 1:] - mx[:, :-1]) / (6 * h)
        ddy = (my[:, 1:] - my[:, :-1]) / (6 * h)
        coef = np.stack([ax, bx, cx, ddx, ay, by, cy, ddy, h], axis=-1)[real_seg]  # (S, 9) real segments
        last_pts = p[np.arange(len(rows)), nseg]
        k = np.arange(times, dtype=np.float64)
        t = coef[:, 8:9] / times * k[None, :]  # (S, times): delta * k
        p2 = t * t
        p3 = p2 * t
        hh = coef[:, 8:9]
        # lane-major: each lane's segments' samples, then its last point; stored column by column (Fortran
        # order) so that x and y are contiguous for what follows
        seg_count = nseg * times
        ends = np.cumsum(seg_count + 1) - 1  # where each lane's last point goes
        good_out = np.empty((int(ends[-1]) + 1, 2), dtype=np.float32, order="F")
        is_sample = np.ones(len(good_out), dtype=bool)
        is_sample[ends] = False
        for axis in (0, 1):
            a, b, c, d = (coef[:, 4 * axis + j : 4 * axis + j + 1] for j in range(4))
            v = _eval_axis(a, b, c, d, t, p2, p3)
            f = v.astype(np.float32)
            # per-segment bound (t < h) on what glibc's pow could change: see interpolate_lane
            bound = (np.abs(a) + np.abs(b) * hh + np.abs(c) * hh * hh + np.abs(d) * hh * hh * hh) * 2.0**-44
            unsure = (v - bound).astype(np.float32) != (v + bound).astype(np.float32)
            if unsure.any():
                ui, uj = np.nonzero(unsure)
                tu = t[ui, uj]
                f[ui, uj] = _eval_axis(a[ui, 0], b[ui, 0], c[ui, 0], d[ui, 0], tu, np.float_power(tu, 2.0),
                                       np.float_power(tu, 3.0)).astype(np.float32)
            col = good_out[:, axis]
            col[is_sample] = f.ravel()
            col[ends] = last_pts[:, axis]
        lane_of = np.asarray(spline_idx)[rows]
        if len(lane_of) == len(lanes):
            return good_out, offsets  # every lane was a regular spline lane: already in place
        go = np.concatenate([[0], np.cumsum(seg_count + 1)])
        for j, i in enumerate(lane_of.tolist()):
            out[offsets[i] : offsets[i + 1]] = good_out[go[j] : go[j + 1]]
    return out, offsets


def spline_vertices(lanes: list[np.ndarray], size: tuple[int, int], times: int = _TIMES, *, jit: bool | None = None
                    ) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray] | None]:
    """The integer vertices the C++ draws for each lane: :func:`interpolate_lanes`, then ``cvRound`` and no
    consecutive repeats (:func:`~lanebench.evaluators.culane_raster.lane_vertices`), the same vertices.

    Parameters
    ----------
    lanes:
        float arrays of shape (n, 2), n >= 2 (rounded to float32, as ``Point2f``).
    size:
        ``(H, W)`` of the evaluation image (for the ``far`` flags).
    jit:
        As :func:`interpolate_lanes`: with the kernel, samples are rounded as they are made
        (:func:`.culane_spline_jit.spline_vertices`) and never stored; a lane it cannot settle takes the two steps.

    Returns
    -------
    ``(vertices, offsets, flags)``: int64 (K, 2), offsets (len(lanes) + 1), and ``(far, up, down)`` per lane
    (bool: a vertex beyond ``8 W + 64`` / ``8 H + 64``; a step down / up the image), ``None`` without the kernel
    (:meth:`~lanebench.evaluators.culane_raster.Rasteriser.draw_batch` then works them out).
    """
    # (culane_raster does not import this module)
    from lanebench.evaluators.culane_raster import lane_flags, lane_vertices

    mod = kernels("lanebench.evaluators.culane_spline_jit", jit)
    if mod is None or not len(lanes):
        pts, offsets = interpolate_lanes(lanes, times, jit=jit)
        verts, voff = lane_vertices(pts, offsets, jit=jit)
        return verts, voff, None
    sizes = np.fromiter((len(p) for p in lanes), dtype=np.int64, count=len(lanes))
    if (sizes < 2).any():
        raise ValueError("every lane needs at least 2 points")
    pstart = np.zeros(len(lanes) + 1, dtype=np.int64)
    np.cumsum(sizes, out=pstart[1:])
    with np.errstate(over="ignore"):  # a double beyond float32's range is +-inf in Point2f too
        pts = np.concatenate(lanes).reshape(-1, 2).astype(np.float32)
    xy, vstart, status, far, up, down = mod.spline_vertices(
        np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1]), pstart, times, int(size[1]), int(size[0]))
    verts = xy.T  # (K, 2) with contiguous columns, no copy: a fresh copy of ~2 MB a batch cost page faults
    redo = np.flatnonzero(status)
    if redo.size:
        # the lanes the kernel left (a vertex that could depend on glibc's pow, NaN, huge values): both steps,
        # spliced in at their places
        p2, o2 = interpolate_lanes([pts[pstart[i] : pstart[i + 1]] for i in redo.tolist()], times, jit=jit)
        v2, vo2 = lane_vertices(p2, o2, jit=jit)
        counts = np.diff(vstart)
        counts[redo] = np.diff(vo2)
        parts = np.split(verts, vstart[1:-1])
        for k, i in enumerate(redo.tolist()):
            parts[i] = v2[vo2[k] : vo2[k + 1]]
        verts = np.asfortranarray(np.concatenate(parts)) if parts else verts
        vstart = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        f2, u2, d2 = lane_flags(v2, vo2, size)
        far[redo], up[redo], down[redo] = f2, u2, d2
    return verts, vstart, (far, up, down)
