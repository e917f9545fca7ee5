"""numba kernels behind :meth:`~lanebench.evaluators.culane_raster.Rasteriser.draw_batch` (monotone lanes).

They compute what ``Rasteriser._monotone_batch`` computes (OpenCV 4.6 ``cv::line`` thick lines, LINE_8, the
union of a lane's segments as one ``[lo, hi]`` interval per row), with scalar loops per lane instead of array
bookkeeping per batch:

* :func:`step_codes`: each segment's step on the 33 x 33 grid of steps of at most :data:`STEP` = 15 px per axis
  (lanes with a longer step are left to the capsule kernel or the numpy path);
* :func:`segment_masks`: which outline edges of each segment's quadrilateral lie inside the 16.16 image box
  (drawn from the cached template) and which cross its border (drawn here by ``clipLine`` + ``Line2``, as OpenCV
  4.6 clips them);
* :func:`draw_lanes`: the min-plus pass of the end discs, the template pixels outside the discs (per-step
  ``variant`` hulls made by the numpy code and cached), the clipped outline pixels attached where they touch the
  interval.  A lane whose pixels would not be one interval per row, or that needs the numpy path's exact
  per-segment handling, is flagged and drawn by ``Rasteriser.draw`` (the numpy reference path) instead.

numba is imported only by this module, which :mod:`.culane_raster` imports when a rasteriser first draws; compiled
kernels are cached on disk (``cache=True``).
"""

from __future__ import annotations

import threading

import numba
import numpy as np

XY_SHIFT = 16
XY_ONE = 1 << XY_SHIFT
HALF = XY_ONE >> 1
BIG = 1 << 30  # as _monotone_batch's int32 sentinels
# Steps of at most STEP px per axis are coded (dx + OFF) * GRID + (dy + OFF) and get tables.  15, not 7: the 50
# spline samples of a LLAMAS lane step 9-15 px, and the monotone kernel draws such a lane ~10x faster than the
# capsule kernel (the templates are general; only the tables' size depends on the bound).
STEP = 15
OFF = STEP + 1
GRID = 2 * STEP + 3
NCODES = GRID * GRID

__all__ = ["draw_lanes", "monotone_lanes", "segment_masks", "shared_tables", "single_segments", "step_codes",
           "vertices", "Tables"]


@numba.njit(cache=True, nogil=True)
def step_codes(x, y, vbeg, vend):  # pragma: no cover - compiled
    """Per segment of every lane ``c`` (vertices ``vbeg[c] .. vend[c] - 1``), stored at its first vertex's index:
    step code ``(dx + OFF) * GRID + (dy + OFF)``; per lane: whether all steps are small (and none is zero); per code:
    whether a small lane has it (the steps the tables need)."""
    n_l = len(vbeg)
    codes = np.zeros(len(x), np.int64)
    ok = np.ones(n_l, np.bool_)
    present = np.zeros(NCODES, np.bool_)
    for c in range(n_l):
        for i in range(vbeg[c], vend[c] - 1):
            dx = x[i + 1] - x[i]
            dy = y[i + 1] - y[i]
            if dx < -STEP or dx > STEP or dy < -STEP or dy > STEP or (dx == 0 and dy == 0):
                ok[c] = False
            else:
                codes[i] = (dx + OFF) * GRID + (dy + OFF)
        if ok[c]:
            for i in range(vbeg[c], vend[c] - 1):
                present[codes[i]] = True
    return codes, ok, present


@numba.njit(cache=True, nogil=True)
def segment_masks(x, y, vbeg, vend, codes, quad_off, w, h, r, full_ext, gtab):  # pragma: no cover - compiled
    """``_monotone_batch``'s edge masks: bit i of ``mask`` when edge i (vertex i - 1 -> i) is wholly inside the
    16.16 image box, bit i of ``cross`` when it crosses the border (clipped by OpenCV); and the keys
    ``code * 16 + mask`` that ``draw_lanes`` will read and ``gtab`` lacks (sorted, unique)."""
    mask = np.full(len(x), 15, np.int64)
    cross = np.zeros(len(x), np.int64)
    m = r + 2 + OFF  # a quadrilateral reaches at most the step plus the radius (and rounding) from its start
    right = (w << XY_SHIFT) - 1
    bottom = (h << XY_SHIFT) - 1
    code = np.empty(4, np.int64)
    for c in range(len(vbeg)):
        for i in range(vbeg[c], vend[c] - 1):
            sx = x[i]
            sy = y[i]
            if sx < m or sx > w - 1 - m or sy < m or sy > h - 1 - m:
                k = codes[i]
                for v in range(4):
                    qx = quad_off[k, v, 0] + (sx << XY_SHIFT)
                    qy = quad_off[k, v, 1] + (sy << XY_SHIFT)
                    code[v] = (qx < 0) * 1 + (qx > right) * 2 + (qy < 0) * 4 + (qy > bottom) * 8
                mk = 0
                cr = 0
                for e in range(4):
                    a = code[(e + 3) % 4]
                    b = code[e]
                    if a == 0 and b == 0:
                        mk |= 1 << e
                    elif (a & b) == 0:
                        cr |= 1 << e
                mask[i] = mk
                cross[i] = cr
    seen = np.zeros(NCODES * 16, np.bool_)
    for c in range(len(vbeg)):
        for i in range(vbeg[c], vend[c] - 1):
            if mask[i] != 15 or full_ext[codes[i]]:
                p = codes[i] * 16 + mask[i]
                if gtab[p] < 0:
                    seen[p] = True
    return mask, cross, np.flatnonzero(seen)


@numba.njit(cache=True, inline="always")
def _cdiv(a, b):  # pragma: no cover - compiled
    q = abs(a) // abs(b)
    if (a >= 0) == (b > 0):
        return q
    return -q


@numba.njit(cache=True, nogil=True)
def _edge_pixels(x1, y1, x2, y2, w, h, out):  # pragma: no cover - compiled
    """OpenCV 4.6 ``Line2`` of 16.16 end points clipped by ``clipLine`` to the image (as ``_line2`` with a size);
    writes in-image pixels ``(x, y)`` to ``out`` and returns their number (``out`` is large enough)."""
    right = (w << XY_SHIFT) - 1
    bottom = (h << XY_SHIFT) - 1
    c1 = (x1 < 0) * 1 + (x1 > right) * 2 + (y1 < 0) * 4 + (y1 > bottom) * 8
    c2 = (x2 < 0) * 1 + (x2 > right) * 2 + (y2 < 0) * 4 + (y2 > bottom) * 8
    if (c1 & c2) == 0 and (c1 | c2) != 0:
        if c1 & 12:
            a = 0 if c1 < 8 else bottom
            x1 += np.int64(float(a - y1) * float(x2 - x1) / float(y2 - y1))
            y1 = a
            c1 = (x1 < 0) * 1 + (x1 > right) * 2
        if c2 & 12:
            a = 0 if c2 < 8 else bottom
            x2 += np.int64(float(a - y2) * float(x2 - x1) / float(y2 - y1))
            y2 = a
            c2 = (x2 < 0) * 1 + (x2 > right) * 2
        if (c1 & c2) == 0 and (c1 | c2) != 0:
            if c1:
                a = 0 if c1 == 1 else right
                y1 += np.int64(float(a - x1) * float(y2 - y1) / float(x2 - x1))
                x1 = a
                c1 = 0
            if c2:
                a = 0 if c2 == 1 else right
                y2 += np.int64(float(a - x2) * float(y2 - y1) / float(x2 - x1))
                x2 = a
                c2 = 0
    if c1 | c2:
        return 0
    dx = x2 - x1
    dy = y2 - y1
    n = 0
    if abs(dx) > abs(dy):
        if dx < 0:
            dy = -dy
            x1, x2 = x2, x1
            y1, y2 = y2, y1
        step = _cdiv(dy * XY_ONE, abs(dx) | 1)
        ecount = (x2 - x1) >> XY_SHIFT
        px0 = (x1 + HALF) >> XY_SHIFT
        for i in range(ecount + 1):
            px = px0 + i
            py = (y1 + HALF + i * step) >> XY_SHIFT
            if px >= 0 and px < w and py >= 0 and py < h:
                out[n, 0] = px
                out[n, 1] = py
                n += 1
    else:
        if dy < 0:
            dx = -dx
            x1, x2 = x2, x1
            y1, y2 = y2, y1
        step = _cdiv(dx * XY_ONE, abs(dy) | 1)
        ecount = (y2 - y1) >> XY_SHIFT
        py0 = (y1 + HALF) >> XY_SHIFT
        for i in range(ecount + 1):
            px = (x1 + HALF + i * step) >> XY_SHIFT
            py = py0 + i
            if px >= 0 and px < w and py >= 0 and py < h:
                out[n, 0] = px
                out[n, 1] = py
                n += 1
    px = (x2 + HALF) >> XY_SHIFT
    py = (y2 + HALF) >> XY_SHIFT
    if px >= 0 and px < w and py >= 0 and py < h:
        out[n, 0] = px
        out[n, 1] = py
        n += 1
    return n


@numba.njit(cache=True, nogil=True)
def _outside_spans(edge, cnt, row0, n, lo, hi, base, buf, n_buf):  # pragma: no cover - compiled
    """Append to ``buf`` the first ``cnt`` edge pixels of ``edge`` that lie outside their row's span
    ``lo[base + k] .. hi[base + k]`` (``k`` = row - ``row0``), as ``k << 32 | x``, growing ``buf`` by doubling.
    Returns ``(buf, n_buf, bad)``; ``bad`` when a pixel's row is outside the ``n`` rows (the caller's fallback)."""
    for t in range(cnt):
        px = edge[t, 0]
        k = edge[t, 1] - row0
        if k < 0 or k >= n:
            return buf, n_buf, True
        if px < lo[base + k] or px > hi[base + k]:
            if n_buf == len(buf):
                nb = np.empty(2 * len(buf), np.int64)
                nb[:n_buf] = buf[:n_buf]
                buf = nb
            buf[n_buf] = k * (1 << 32) + px
            n_buf += 1
    return buf, n_buf, False


@numba.njit(cache=True, nogil=True, inline="always")
def _box_covered(x1, y1, x2, y2, w, h, row0, n, lo, hi, base):  # pragma: no cover - compiled
    """Whether the pixel box of the 16.16 edge ``(x1, y1) -> (x2, y2)``, grown by 2 px (``clipLine`` moves its
    ends along the edge and ``Line2`` rounds within a pixel of them), lies inside the rows' intervals
    ``lo[base + k] .. hi[base + k]`` (``k`` = row - ``row0``; clipped to the image) on every image row it spans,
    within the image's columns: then :func:`_outside_spans` would find none of its pixels (``_edge_pixels`` keeps
    only pixels inside the image), and drawing it can be skipped.  False when unsure."""
    xa = max((min(x1, x2) >> XY_SHIFT) - 2, 0)
    xb = min((max(x1, x2) >> XY_SHIFT) + 3, w - 1)
    if xa > xb:
        return False
    ya = max((min(y1, y2) >> XY_SHIFT) - 2, 0)
    yb = min((max(y1, y2) >> XY_SHIFT) + 3, h - 1)
    if ya - row0 < 0 or yb - row0 >= n:
        return False
    for row in range(ya, yb + 1):
        k = base + row - row0
        if lo[k] > xa or hi[k] < xb:
            return False
    return True


@numba.njit(cache=True, nogil=True, inline="always")
def _result_arrays(total, n_l):  # pragma: no cover - compiled
    """The kernels' outputs: ``lo``/``hi`` for ``total`` rows and ``status, top, first, last, area`` per lane."""
    return (np.empty(total, np.int64), np.empty(total, np.int64), np.zeros(n_l, np.int64), np.zeros(n_l, np.int64),
            np.zeros(n_l, np.int64), np.zeros(n_l, np.int64), np.zeros(n_l, np.int64))


@numba.njit(cache=True, nogil=True)
def draw_lanes(x, y, vbeg, vend, codes, mask, cross, quad_off, full_ok, full_ext, gtab, g_off, g_rows, g_lo, g_hi,
               g_ok, hw, r, w, h):  # pragma: no cover - compiled
    """Monotone lanes with small steps as one interval per row (``_monotone_batch``'s result).

    Returns ``(out_off, lo, hi, status, top, first, last, area)``: lane ``c``'s rows ``top[c] ..`` are
    ``lo[first[c]:last[c]]`` / ``hi[...]`` (clipped to the image); ``status`` 0 ok, 1 to be drawn by the numpy
    path, 2 empty.
    """
    n_l = len(vbeg)
    out_off = np.zeros(n_l + 1, np.int64)
    for c in range(n_l):
        ya = y[vbeg[c]]
        yb = y[vend[c] - 1]
        out_off[c + 1] = out_off[c] + abs(yb - ya) + 1 + 2 * r
    total = out_off[n_l]
    lo, hi, status, top, first, last, area = _result_arrays(total, n_l)
    edge = np.empty((4 * (w + h) + 64, 2), np.int64)
    buf = np.empty(64, np.int64)
    n_max = 0
    for c in range(n_l):
        n_max = max(n_max, out_off[c + 1] - out_off[c])
    gl = np.empty(n_max + 2 * r, np.int32)
    gh = np.empty(n_max + 2 * r, np.int32)
    wl = np.empty(n_max, np.int32)
    wh = np.empty(n_max, np.int32)
    hw32 = hw.astype(np.int32)
    for c in range(n_l):
        v0 = vbeg[c]
        v1 = vend[c]
        base = out_off[c]
        n = out_off[c + 1] - base
        row0 = min(y[v0], y[v1 - 1]) - r
        # the end discs (one per vertex): per vertex row the x range of its vertices, then a min-plus pass over
        # the disc's row offsets (hw is symmetric), row-contiguous so that it vectorises
        for k in range(n + 2 * r):
            gl[k] = BIG
            gh[k] = -BIG
        for i in range(v0, v1):
            k = y[i] - row0 + r
            xi = np.int32(x[i])
            if xi < gl[k]:
                gl[k] = xi
            if xi > gh[k]:
                gh[k] = xi
        for k in range(n):
            wl[k] = BIG
            wh[k] = -BIG
        for t in range(2 * r + 1):
            c_ = hw32[t]
            for k in range(n):
                wl[k] = min(wl[k], gl[k + t] - c_)
                wh[k] = max(wh[k], gh[k + t] + c_)
        for k in range(n):
            lo[base + k] = wl[k]
            hi[base + k] = wh[k]
        bad = False
        # template pixels of each capsule outside its discs (the variant hulls)
        for j in range(v0, v1 - 1):
            d = codes[j]
            mk = mask[j]
            if mk == 15 and not full_ok[d]:
                bad = True
                break
            if mk != 15 or full_ext[d]:
                g = gtab[d * 16 + mk]
                if g < 0 or not g_ok[g]:
                    bad = True
                    break
                sx = x[j]
                sy = y[j]
                for t in range(g_off[g], g_off[g + 1]):
                    k = sy + g_rows[t] - row0
                    if k < 0 or k >= n:
                        bad = True
                        break
                    a = sx + g_lo[t]
                    b = sx + g_hi[t]
                    if a < lo[base + k]:
                        lo[base + k] = a
                    if b > hi[base + k]:
                        hi[base + k] = b
                if bad:
                    break
        if bad:
            status[c] = 1
            continue
        for k in range(n):
            if lo[base + k] < 0:
                lo[base + k] = 0
            if hi[base + k] > w - 1:
                hi[base + k] = w - 1
        # outline edges that OpenCV clips at the image border: their pixels outside the interval
        n_buf = 0
        for j in range(v0, v1 - 1):
            cr = cross[j]
            if cr == 0:
                continue
            d = codes[j]
            sx = x[j] << XY_SHIFT
            sy = y[j] << XY_SHIFT
            for e in range(4):
                if not (cr >> e) & 1:
                    continue
                pa = (e + 3) % 4
                ex1 = quad_off[d, pa, 0] + sx
                ey1 = quad_off[d, pa, 1] + sy
                ex2 = quad_off[d, e, 0] + sx
                ey2 = quad_off[d, e, 1] + sy
                if _box_covered(ex1, ey1, ex2, ey2, w, h, row0, n, lo, hi, base):
                    continue  # every pixel the clipped edge can have is inside its row's interval already
                cnt = _edge_pixels(ex1, ey1, ex2, ey2, w, h, edge)
                buf, n_buf, bad = _outside_spans(edge, cnt, row0, n, lo, hi, base, buf, n_buf)
                if bad:
                    break
            if bad:
                break
        if bad:
            status[c] = 1
            continue
        ra = min(max(0, -row0), n)
        rb = min(n, h - row0)
        if n_buf:
            keys = np.sort(buf[:n_buf])
            t = 0
            while t < n_buf:
                k = keys[t] >> 32
                a = lo[base + k]
                b = hi[base + k]
                if a > b:
                    bad = True
                    break
                nl = 0
                nr = 0
                mn = a
                mx = b
                prev = -1
                while t < n_buf and (keys[t] >> 32) == k:
                    if keys[t] != prev:
                        px = keys[t] & 0xFFFFFFFF
                        if px < a:
                            nl += 1
                            if px < mn:
                                mn = px
                        else:
                            nr += 1
                            if px > mx:
                                mx = px
                        prev = keys[t]
                    t += 1
                if (nl and mn != a - nl) or (nr and mx != b + nr):
                    bad = True
                    break
                lo[base + k] = mn
                hi[base + k] = mx
            if bad:
                status[c] = 1
                continue
        ar = 0
        for k in range(ra, max(ra, rb)):
            wd = hi[base + k] - lo[base + k] + 1
            if wd > 0:
                ar += wd
        if rb <= ra or ar == 0:
            status[c] = 2
            continue
        top[c] = row0 + ra
        first[c] = base + ra
        last[c] = base + rb
        area[c] = ar
    return out_off, lo, hi, status, top, first, last, area


@numba.njit(cache=True, nogil=True)
def _fill_quad(vx, vy, w, h, rows, los, his, scratch):  # pragma: no cover - compiled
    """OpenCV 4.6 ``FillConvexPoly`` of 4 vertices (16.16, LINE_8) clipped to the image, as
    ``_fill_convex_spans`` with a size: writes row spans to ``rows``/``los``/``his``, returns their number.
    ``scratch``: int64 (5, 2) the two edges' state is kept in (allocated once by the caller)."""
    npts = 4
    xmin = vx[0]
    xmax = vx[0]
    ymin = vy[0]
    ymax = vy[0]
    imin = 0
    for i in range(npts):
        if vy[i] < ymin:
            ymin = vy[i]
            imin = i
        ymax = max(ymax, vy[i])
        xmax = max(xmax, vx[i])
        xmin = min(xmin, vx[i])
    xmin = (xmin + HALF) >> XY_SHIFT
    xmax = (xmax + HALF) >> XY_SHIFT
    ymin = (ymin + HALF) >> XY_SHIFT
    ymax = (ymax + HALF) >> XY_SHIFT
    if xmax < 0 or ymax < 0 or xmin >= w or ymin >= h:
        return 0
    ymax = min(ymax, h - 1)
    y = ymin
    ylast = ymax
    e_idx = scratch[0]
    e_di = scratch[1]
    e_x = scratch[2]
    e_dx = scratch[3]
    e_ye = scratch[4]
    e_idx[0] = imin
    e_idx[1] = imin
    e_di[0] = 1
    e_di[1] = npts - 1
    e_x[0] = -XY_ONE
    e_x[1] = -XY_ONE
    e_dx[0] = 0
    e_dx[1] = 0
    e_ye[0] = y
    e_ye[1] = y
    edges = npts
    cnt = 0
    while True:
        for sd in range(2):
            if y >= e_ye[sd]:
                idx0 = e_idx[sd]
                di = e_di[sd]
                idx = idx0 + di
                if idx >= npts:
                    idx -= npts
                while True:
                    more = edges > 0
                    edges -= 1
                    if not more:
                        break
                    ty = (vy[idx] + HALF) >> XY_SHIFT
                    if ty > y:
                        xs = vx[idx0]
                        xe = vx[idx]
                        e_ye[sd] = ty
                        e_dx[sd] = _cdiv((xe - xs) * 2 + (ty - y), 2 * (ty - y))
                        e_x[sd] = xs
                        e_idx[sd] = idx
                        break
                    idx0 = idx
                    idx += di
                    if idx >= npts:
                        idx -= npts
        if edges < 0:
            break
        y_next = min(e_ye[0], e_ye[1], ylast + 1)
        n = y_next - y
        for k in range(max(0, -y), max(n, 0)):
            xa = e_x[0] + k * e_dx[0]
            xb = e_x[1] + k * e_dx[1]
            lo = (min(xa, xb) + HALF) >> XY_SHIFT
            hi = (max(xa, xb) + HALF) >> XY_SHIFT
            if hi >= 0 and lo < w:
                rows[cnt] = y + k
                los[cnt] = max(lo, 0)
                his[cnt] = min(hi, w - 1)
                cnt += 1
        e_x[0] += n * e_dx[0]
        e_x[1] += n * e_dx[1]
        y = y_next
        if y > ylast:
            break
    return cnt


@numba.njit(cache=True, nogil=True, inline="always")
def _finish(c, lo, hi, base, n, t0, extra, status, top, first, last, area):  # pragma: no cover - compiled
    """Lane ``c``'s result from its rows ``lo[base:base + n]`` (image rows ``t0 ..``): the first and last non-empty
    rows and the area (plus ``extra`` pixels kept elsewhere).  False when every row is empty."""
    ka = -1
    kb = -1
    ar = extra
    for k in range(n):
        if lo[base + k] <= hi[base + k]:
            if ka < 0:
                ka = k
            kb = k
            ar += hi[base + k] - lo[base + k] + 1
    if ka < 0:
        return False
    top[c] = t0 + ka
    first[c] = base + ka
    last[c] = base + kb + 1
    area[c] = ar
    return True


@numba.njit(cache=True, nogil=True, inline="always")
def _quad(ax, ay, bx, by, thickness, vx, vy):  # pragma: no cover - compiled
    """``ThickLine``'s quadrilateral of the segment a -> b (16.16 fixed point) into ``vx``/``vy``; False for a
    zero segment (``fabs(r) <= DBL_EPSILON``: no polygon, only the discs)."""
    x0 = ax << XY_SHIFT
    y0 = ay << XY_SHIFT
    x1 = bx << XY_SHIFT
    y1 = by << XY_SHIFT
    fdx = float(x0 - x1) / XY_ONE
    fdy = float(y1 - y0) / XY_ONE
    rr = fdx * fdx + fdy * fdy
    if not abs(rr) > 2.220446049250313e-16:
        return False
    sc = ((thickness << (XY_SHIFT - 1)) + (thickness & 1) * XY_ONE * 0.5) / np.sqrt(rr)
    dpx = np.int64(np.rint(fdy * sc))
    dpy = np.int64(np.rint(fdx * sc))
    vx[0] = x0 + dpx
    vy[0] = y0 + dpy
    vx[1] = x0 - dpx
    vy[1] = y0 - dpy
    vx[2] = x1 - dpx
    vy[2] = y1 - dpy
    vx[3] = x1 + dpx
    vy[3] = y1 + dpy
    return True


@numba.njit(cache=True, nogil=True)
def single_segments(ax, ay, bx, by, thickness, hw, r, w, h):  # pragma: no cover - compiled
    """Two-point lanes as ``Rasteriser._single_segment`` draws them (discs, clipped fill, clipped outline attached),
    one interval per row.  Returns ``(lo, hi, status, top, first, last, area)`` as :func:`draw_lanes`."""
    n_l = len(ax)
    out_off = np.zeros(n_l + 1, np.int64)
    for c in range(n_l):
        out_off[c + 1] = out_off[c] + abs(by[c] - ay[c]) + 2 * r + 3
    total = out_off[n_l]
    lo, hi, status, top, first, last, area = _result_arrays(total, n_l)
    big = np.int64(1) << 40
    edge = np.empty((4 * (w + h) + 64, 2), np.int64)
    buf = np.empty(64, np.int64)
    fr = np.empty(h + 8, np.int64)
    fl = np.empty(h + 8, np.int64)
    fh = np.empty(h + 8, np.int64)
    lo3 = np.empty(3, np.int64)
    hi3 = np.empty(3, np.int64)
    vx = np.empty(4, np.int64)
    vy = np.empty(4, np.int64)
    scratch = np.empty((5, 2), np.int64)
    for c in range(n_l):
        if not _quad(ax[c], ay[c], bx[c], by[c], thickness, vx, vy):
            status[c] = 1
            continue
        y_lo = min(ay[c], by[c]) - r - 1
        y_hi = max(ay[c], by[c]) + r + 1
        t0 = max(y_lo, 0)
        bot = min(y_hi, h - 1)
        if bot < t0:
            status[c] = 2
            continue
        n = bot - t0 + 1
        base = out_off[c]
        nf = _fill_quad(vx, vy, w, h, fr, fl, fh, scratch)
        bad = False
        for i in range(nf):
            if fr[i] < t0 or fr[i] > bot or (i and fr[i] <= fr[i - 1]):
                bad = True
        if bad:
            status[c] = 1
            continue
        i_f = 0
        for k in range(n):
            row = t0 + k
            for col in range(3):
                lo3[col] = big
                hi3[col] = -big
            for col in range(2):
                cx = ax[c] if col == 0 else bx[c]
                cy = ay[c] if col == 0 else by[c]
                o = row - cy
                if o >= -r and o <= r:
                    a_ = max(cx - hw[o + r], 0)
                    b_ = min(cx + hw[o + r], w - 1)
                    if a_ <= b_:
                        lo3[col] = a_
                        hi3[col] = b_
            if i_f < nf and fr[i_f] == row:
                if fl[i_f] <= fh[i_f]:
                    lo3[2] = fl[i_f]
                    hi3[2] = fh[i_f]
                i_f += 1
            # sort the three spans by lo (stable as np.argsort on 3 is not needed: ties give the same union)
            for p_ in range(3):
                for q_ in range(2 - p_):
                    if lo3[q_] > lo3[q_ + 1]:
                        lo3[q_], lo3[q_ + 1] = lo3[q_ + 1], lo3[q_]
                        hi3[q_], hi3[q_ + 1] = hi3[q_ + 1], hi3[q_]
            reach = hi3[0]
            for q_ in range(1, 3):
                if lo3[q_] < big and lo3[q_] > reach + 1:
                    bad = True
                reach = max(reach, hi3[q_])
            if lo3[0] >= big:
                lo[base + k] = 1
                hi[base + k] = 0
            else:
                lo[base + k] = lo3[0]
                hi[base + k] = reach
        if bad:
            status[c] = 1
            continue
        n_buf = 0
        for e in range(4):
            pa = (e + 3) % 4
            cnt = _edge_pixels(vx[pa], vy[pa], vx[e], vy[e], w, h, edge)
            buf, n_buf, bad = _outside_spans(edge, cnt, t0, n, lo, hi, base, buf, n_buf)
            if bad:
                break
        if not bad and n_buf:
            bad = _attach(buf, n_buf, lo, hi, base)
        if bad:
            status[c] = 1
            continue
        if not _finish(c, lo, hi, base, n, t0, 0, status, top, first, last, area):
            status[c] = 2
    return lo, hi, status, top, first, last, area


@numba.njit(cache=True, nogil=True)
def _attach(buf, n_buf, lo, hi, base):  # pragma: no cover - compiled
    """``_attach_pixels``: add the outside pixels ``buf`` (row * 2**32 + x) to the intervals ``lo``/``hi`` from
    ``base``; True (and nothing reliable left) when one would leave a gap."""
    keys = np.sort(buf[:n_buf])
    t = 0
    while t < n_buf:
        k = keys[t] >> 32
        a = lo[base + k]
        b = hi[base + k]
        if a > b:
            return True
        nl = 0
        nr = 0
        mn = a
        mx = b
        prev = -1
        while t < n_buf and (keys[t] >> 32) == k:
            if keys[t] != prev:
                px = keys[t] & 0xFFFFFFFF
                if px < a:
                    nl += 1
                    mn = min(mn, px)
                else:
                    nr += 1
                    mx = max(mx, px)
                prev = keys[t]
            t += 1
        if (nl and mn != a - nl) or (nr and mx != b + nr):
            return True
        lo[base + k] = mn
        hi[base + k] = mx
    return False


@numba.njit(cache=True, nogil=True)
def vertices(px, py, offsets):  # pragma: no cover - compiled
    """``lane_vertices``' fast branch: rounded points without consecutive repeats, per lane.  Returns
    ``(x, y, counts, ok)``; ``ok`` False when a kept value is not finite or beyond ``2**31 - 256`` (the caller then
    takes the ``cvRound`` path)."""
    n_l = len(offsets) - 1
    n = len(px)
    xs = np.empty(n, np.int64)
    ys = np.empty(n, np.int64)
    counts = np.zeros(n_l, np.int64)
    lim = 2.0**31 - 256
    k = 0
    for c in range(n_l):
        prx = 0.0
        pry = 0.0
        for i in range(offsets[c], min(offsets[c + 1], n)):
            rx = np.rint(np.float64(px[i]))
            ry = np.rint(np.float64(py[i]))
            if i > offsets[c] and rx == prx and ry == pry:
                continue
            prx = rx
            pry = ry
            if not (abs(rx) < lim and abs(ry) < lim):  # NaN too
                return xs[:0], ys[:0], counts, False
            xs[k] = np.int64(rx)
            ys[k] = np.int64(ry)
            counts[c] += 1
            k += 1
    return xs[:k], ys[:k], counts, True


class Tables:
    """Step tables the kernels read, filled lazily from the numpy templates of a
    :class:`~lanebench.evaluators.culane_raster.Rasteriser` of the lane width: quadrilateral offsets, whether a
    step's full capsule is one interval per row on its discs' rows (``full_ok``) and has pixels outside its discs
    (``full_ext``), and the ``variant`` hulls of (step, edge mask) pairs in CSR form.

    They depend on the lane width only, so :func:`shared_tables` keeps one per width for the process (a cache of
    derived constants, like numba's own: filling them costs ~0.1 s for an OpenLane set, which every evaluation
    in a training loop would otherwise pay again).  Filling is locked; readers never see an entry before its data:
    ``csr`` is replaced before ``gtab`` points into it, ``known`` is set after the step's arrays."""

    def __init__(self, ras) -> None:
        self.ras = ras
        self.quad = np.zeros((NCODES, 4, 2), np.int64)
        self.known = np.zeros(NCODES, np.bool_)
        self.full_ok = np.ones(NCODES, np.bool_)
        self.full_ext = np.zeros(NCODES, np.bool_)
        self.gtab = np.full(NCODES * 16, -1, np.int64)
        self._rows: list[np.ndarray] = []
        self._lo: list[np.ndarray] = []
        self._hi: list[np.ndarray] = []
        self._ok: list[bool] = []
        self._lock = threading.Lock()
        self.csr = self._pack()

    @staticmethod
    def key(code: int) -> tuple[int, int]:
        return code // GRID - OFF, code % GRID - OFF

    def steps(self, present: np.ndarray) -> None:
        """Fill the tables of the step codes flagged in ``present`` (bool (NCODES,), from :func:`step_codes`)."""
        if not (present & ~self.known).any():
            return
        with self._lock:
            new = np.flatnonzero(present & ~self.known)
            if not new.size:
                return
            keys = [self.key(int(c)) for c in new]
            quad, _ = self.ras._quads(keys)
            self.quad[new] = quad
            for c, k in zip(new.tolist(), keys, strict=True):
                f = self.ras.variant(k, 15)
                self.full_ok[c] = f[3]
                self.full_ext[c] = f[0].size > 0
            self.known[new] = True

    def pairs(self, new: np.ndarray) -> None:
        """Add the variant hulls of the keys ``code * 16 + mask`` in ``new`` (from :func:`segment_masks`)."""
        if not new.size:
            return
        with self._lock:
            new = new[self.gtab[new] < 0]
            first = len(self._ok)
            for p in new.tolist():
                rows, lo, hi, ok = self.ras.variant(self.key(p // 16), p % 16)
                self._rows.append(np.asarray(rows, np.int64))
                self._lo.append(np.asarray(lo, np.int64))
                self._hi.append(np.asarray(hi, np.int64))
                self._ok.append(bool(ok))
            self.csr = self._pack()
            self.gtab[new] = np.arange(first, first + len(new))

    def _pack(self):
        n = np.array([len(r) for r in self._rows], np.int64)
        off = np.concatenate([[0], np.cumsum(n)]).astype(np.int64)
        e = np.empty(0, np.int64)
        cat = (lambda v: np.concatenate(v).astype(np.int64)) if self._rows else (lambda v: e)
        return off, cat(self._rows), cat(self._lo), cat(self._hi), np.array(self._ok, np.bool_)


_SHARED: dict[int, Tables] = {}
_SHARED_LOCK = threading.Lock()


def shared_tables(thickness: int) -> Tables:
    """The process's :class:`Tables` for lane width ``thickness`` (made on first use)."""
    t = _SHARED.get(thickness)
    if t is None:
        from lanebench.evaluators.culane_raster import Rasteriser  # (that module imports this one lazily)

        with _SHARED_LOCK:
            t = _SHARED.get(thickness)
            if t is None:
                # the size only bounds drawing; the tables use the templates, which depend on the width alone
                t = _SHARED[thickness] = Tables(Rasteriser((1 << 16, 1 << 16), thickness, jit=True))
    return t


def monotone_lanes(ras, tables: Tables, x: np.ndarray, y: np.ndarray, vbeg: np.ndarray, vend: np.ndarray):
    """Rasters of monotone lanes (>= 3 vertices each; lane ``c`` is vertices ``vbeg[c] .. vend[c] - 1`` of ``x``,
    ``y``) drawn by the kernels.

    Returns ``(lanes, status, top, lo, hi, first, last, area)``: the kernels' results for the lanes ``lanes``
    (indices into ``vbeg``; those with a step over STEP px or a zero step are left out, for numpy).
    """
    codes, small, present = step_codes(x, y, vbeg, vend)
    lanes = np.arange(len(vbeg))
    if not small.all():
        lanes = np.flatnonzero(small)
        vbeg, vend = np.ascontiguousarray(vbeg[lanes]), np.ascontiguousarray(vend[lanes])
    h, w = ras.size
    r = ras.radius
    tables.steps(present)
    mask, cross, new = segment_masks(x, y, vbeg, vend, codes, tables.quad, w, h, r, tables.full_ext, tables.gtab)
    tables.pairs(new)
    g_off, g_rows, g_lo, g_hi, g_ok = tables.csr
    _, lo, hi, status, top, first, last, area = draw_lanes(
        x, y, vbeg, vend, codes, mask, cross, tables.quad, tables.full_ok, tables.full_ext, tables.gtab, g_off,
        g_rows, g_lo, g_hi, g_ok, ras._hw, r, w, h)
    return lanes, status, top, lo, hi, first, last, area


@numba.njit(cache=True, nogil=True, inline="always")
def _keep_aside(k, a, b, ov, n_ov):  # pragma: no cover - compiled
    """Append the span ``(k, a, b)`` to the overflow list ``ov`` (rows merged at the end).  Returns ``(ov,
    n_ov)``."""
    if n_ov == len(ov):
        grown = np.empty((2 * n_ov, 3), np.int64)
        grown[:n_ov] = ov[:n_ov]
        ov = grown
    ov[n_ov, 0] = k
    ov[n_ov, 1] = a
    ov[n_ov, 2] = b
    return ov, n_ov + 1


@numba.njit(cache=True, nogil=True)
def _disc_spans(cx, cy, hw, r, w, h, raw, n_raw):  # pragma: no cover - compiled
    """Append the filled ``Circle`` of a cap (half-widths ``hw`` per row offset), clipped to the image, to
    ``raw`` as row spans ``(row, lo, hi)``.  Returns the new count."""
    for o in range(-r, r + 1):
        row = cy + o
        if row < 0 or row >= h:
            continue
        a = max(cx - hw[o + r], 0)
        b = min(cx + hw[o + r], w - 1)
        if a <= b:
            raw[n_raw, 0] = row
            raw[n_raw, 1] = a
            raw[n_raw, 2] = b
            n_raw += 1
    return n_raw


_TD = 32  # steps of at most this many pixels per axis get a template in capsule_lanes


@numba.njit(cache=True, nogil=True)
def _segment_raw(ax, ay, bx, by, thickness, w, h, fr, fl, fh, edge, scratch, vx, vy, raw):  # pragma: no cover
    """What ``ThickLine`` draws for the segment a -> b besides its end discs, as raw row spans ``(row, lo, hi)``
    in ``raw``: the ``FillConvexPoly`` spans of its quadrilateral and its outline pixels, clipped to the image.
    Returns their number (0 for a zero segment, which draws only its discs)."""
    if not _quad(ax, ay, bx, by, thickness, vx, vy):
        return 0
    nf = _fill_quad(vx, vy, w, h, fr, fl, fh, scratch)
    for q in range(nf):
        raw[q, 0] = fr[q]
        raw[q, 1] = fl[q]
        raw[q, 2] = fh[q]
    n_raw = nf
    for e in range(4):
        pa = (e + 3) % 4
        cnt = _edge_pixels(vx[pa], vy[pa], vx[e], vy[e], w, h, edge)
        for t in range(cnt):
            raw[n_raw, 0] = edge[t, 1]
            raw[n_raw, 1] = edge[t, 0]
            raw[n_raw, 2] = edge[t, 0]
            n_raw += 1
    return n_raw


@numba.njit(cache=True, nogil=True)
def _template(dx, dy, thickness, hw, r, fr, fl, fh, edge, scratch, vx, vy, raw, tpl, n_tpl):  # pragma: no cover
    """Append to ``tpl`` the merged spans ``(row, lo, hi)`` (relative to the start vertex) of an unclipped
    segment of step ``(dx, dy)`` and its start disc: :func:`_segment_raw` drawn from the centre of an image large
    enough for no clipping, sorted and merged per row (touching spans join).  Integer moves of both vertices move every
    fixed-point quantity of ``ThickLine`` by whole pixels, so the template is exact anywhere it fits.
    Returns ``(tpl, n_tpl)``."""
    c0 = _TD + thickness + 8
    size = 2 * c0 + 1
    n_raw = _segment_raw(c0, c0, c0 + dx, c0 + dy, thickness, size, size, fr, fl, fh, edge, scratch, vx, vy, raw)
    for o in range(-r, r + 1):  # and the start vertex's disc
        raw[n_raw, 0] = c0 + o
        raw[n_raw, 1] = c0 - hw[o + r]
        raw[n_raw, 2] = c0 + hw[o + r]
        n_raw += 1
    keys = np.empty(n_raw, np.int64)
    for q in range(n_raw):
        keys[q] = raw[q, 0] * (1 << 32) + raw[q, 1]
    order = np.argsort(keys)
    if n_tpl + n_raw > len(tpl):
        grown = np.empty((2 * (n_tpl + n_raw), 3), np.int64)
        grown[:n_tpl] = tpl[:n_tpl]
        tpl = grown
    g = n_tpl - 1
    for q in range(n_raw):
        row = raw[order[q], 0] - c0
        a = raw[order[q], 1] - c0
        b = raw[order[q], 2] - c0
        if g >= n_tpl and tpl[g, 0] == row and a <= tpl[g, 2] + 1:
            if b > tpl[g, 2]:
                tpl[g, 2] = b
        else:
            g += 1
            tpl[g, 0] = row
            tpl[g, 1] = a
            tpl[g, 2] = b
    return tpl, g + 1


@numba.njit(cache=True, nogil=True)
def capsule_lanes(x, y, vstart, thickness, hw, r, w, h):  # pragma: no cover - compiled
    """Any lane (deduplicated integer vertices, not far outside the image) as the union of what ``cv::line`` draws
    for each of its segments in OpenCV 4.6: the two end discs, the ``FillConvexPoly`` spans of the segment's
    quadrilateral clipped to the image, and its outline (``Line2`` after ``clipLine``), row by row.

    This is :func:`single_segments` for every segment of a lane, without the one-interval assumption: a span that
    does not touch its row's interval is kept aside and merged at the end.  Returns ``(lo, hi, status, top,
    first, last, area, spans, span_start)``: status 0 -- rows ``top ..`` are ``lo[first:last]`` (one interval
    per row); 2 -- empty; 3 -- some row has several intervals: the lane is the rows ``spans[span_start[c]:
    span_start[c + 1]]`` of ``(row, lo, hi)``; 1 -- a primitive reached a row this kernel did not expect (left to
    the numpy path).
    """
    n_l = len(vstart) - 1
    out_off = np.zeros(n_l + 1, np.int64)
    row0 = np.zeros(n_l, np.int64)  # each lane's first row: its lowest vertex row less the discs' reach
    for c in range(n_l):
        ymin = y[vstart[c]]
        ymax = ymin
        for i in range(vstart[c], vstart[c + 1]):
            ymin = min(ymin, y[i])
            ymax = max(ymax, y[i])
        row0[c] = max(ymin - r - 2, 0)
        out_off[c + 1] = out_off[c] + max(min(ymax + r + 2, h - 1) - row0[c] + 1, 0)
    total = out_off[n_l]
    lo, hi, status, top, first, last, area = _result_arrays(total, n_l)
    spans = np.empty((64, 3), np.int64)
    span_start = np.zeros(n_l + 1, np.int64)
    n_sp = 0
    edge = np.empty((4 * (w + h) + 64, 2), np.int64)
    ov = np.empty((64, 3), np.int64)
    fr = np.empty(h + 8, np.int64)
    fl = np.empty(h + 8, np.int64)
    fh = np.empty(h + 8, np.int64)
    vx = np.empty(4, np.int64)
    vy = np.empty(4, np.int64)
    scratch = np.empty((5, 2), np.int64)
    raw = np.empty((h + 8 + len(edge) + 2 * r + 1, 3), np.int64)  # a segment's spans and its start disc
    m = r + 3  # a vertex this far inside: its segment's shapes are not clipped
    t_first = np.full((2 * _TD + 1) ** 2, -1, np.int64)
    t_last = np.full((2 * _TD + 1) ** 2, -1, np.int64)
    tpl = np.empty((256, 3), np.int64)
    n_tpl = 0
    n_tpl_prev = np.zeros(1, np.int64)
    for c in range(n_l):
        span_start[c] = n_sp
        a0 = vstart[c]
        nv = vstart[c + 1] - a0
        t0 = row0[c]
        base = out_off[c]
        n = out_off[c + 1] - base
        if n == 0 or nv == 0:
            status[c] = 2
            continue
        for k in range(n):
            lo[base + k] = 1
            hi[base + k] = 0
        n_ov = 0
        bad = False
        for i in range(a0, a0 + nv):
            # segment i -> i + 1 with its start disc; at the last vertex, its disc alone
            sx = x[i]
            sy = y[i]
            last_vertex = i == a0 + nv - 1
            dx = 0 if last_vertex else x[i + 1] - sx
            dy = 0 if last_vertex else y[i + 1] - sy
            if (not last_vertex and -_TD <= dx <= _TD and -_TD <= dy <= _TD and m <= sx <= w - 1 - m
                    and m <= sy <= h - 1 - m and m <= sx + dx <= w - 1 - m and m <= sy + dy <= h - 1 - m):
                # wholly inside: the segment's fill, outline and start disc are its step's template moved by
                # (sx, sy)
                key = (dx + _TD) * (2 * _TD + 1) + dy + _TD
                if t_first[key] < 0:
                    tpl, n_tpl = _template(dx, dy, thickness, hw, r, fr, fl, fh, edge, scratch, vx, vy, raw, tpl,
                                           n_tpl)
                    t_first[key] = n_tpl_prev[0]
                    t_last[key] = n_tpl
                    n_tpl_prev[0] = n_tpl
                src, q0, q1, ox, oy = tpl, t_first[key], t_last[key], sx, sy - t0
            else:
                n_raw = 0 if last_vertex else _segment_raw(sx, sy, sx + dx, sy + dy, thickness, w, h, fr, fl, fh,
                                                           edge, scratch, vx, vy, raw)
                n_raw = _disc_spans(sx, sy, hw, r, w, h, raw, n_raw)
                src, q0, q1, ox, oy = raw, 0, n_raw, 0, -t0
            # each span into its row's interval, or aside where it neither overlaps nor touches it.  Written out
            # here, not called: with the row arrays passed to a helper at every span (even one numba inlines)
            # this loop ran at 1/2 to 1/3 of the speed (the arrays' reference counting)
            for q in range(q0, q1):
                k = oy + src[q, 0]
                if k < 0 or k >= n:
                    bad = True
                    break
                a = ox + src[q, 1]
                b = ox + src[q, 2]
                j = base + k
                cl = lo[j]
                ch = hi[j]
                if cl > ch:
                    lo[j] = a
                    hi[j] = b
                elif a <= ch + 1 and b >= cl - 1:
                    if a < cl:
                        lo[j] = a
                    if b > ch:
                        hi[j] = b
                else:
                    ov, n_ov = _keep_aside(k, a, b, ov, n_ov)
            if bad:
                break
        if bad:
            status[c] = 1
            continue
        if n_ov:
            # the kept-aside spans: merged with their rows' intervals; rows left with one interval stay in lo/hi
            keys = np.empty(n_ov, np.int64)
            for q in range(n_ov):
                keys[q] = ov[q, 0] * (1 << 32) + ov[q, 1]
            order = np.argsort(keys)
            multi = False
            q = 0
            while q < n_ov:
                k = ov[order[q], 0]
                cur_lo = lo[base + k]
                cur_hi = hi[base + k]
                # the row's spans sorted by lo: its interval among the kept-aside ones
                q_end = q
                while q_end < n_ov and ov[order[q_end], 0] == k:
                    q_end += 1
                m_lo = np.empty(q_end - q + 1, np.int64)
                m_hi = np.empty(q_end - q + 1, np.int64)
                placed = False
                p = 0
                for s in range(q, q_end):
                    sl = ov[order[s], 1]
                    if not placed and cur_lo <= sl:
                        m_lo[p] = cur_lo
                        m_hi[p] = cur_hi
                        p += 1
                        placed = True
                    m_lo[p] = sl
                    m_hi[p] = ov[order[s], 2]
                    p += 1
                if not placed:
                    m_lo[p] = cur_lo
                    m_hi[p] = cur_hi
                    p += 1
                # merge (touching spans join, as pixels of one run)
                g = 0
                for s in range(1, p):
                    if m_lo[s] <= m_hi[g] + 1:
                        if m_hi[s] > m_hi[g]:
                            m_hi[g] = m_hi[s]
                    else:
                        g += 1
                        m_lo[g] = m_lo[s]
                        m_hi[g] = m_hi[s]
                if g == 0:
                    lo[base + k] = m_lo[0]
                    hi[base + k] = m_hi[0]
                else:
                    multi = True
                    lo[base + k] = m_lo[0]
                    hi[base + k] = m_hi[0]
                    for s in range(1, g + 1):
                        if n_sp == len(spans):
                            grown = np.empty((2 * n_sp, 3), np.int64)
                            grown[:n_sp] = spans[:n_sp]
                            spans = grown
                        spans[n_sp, 0] = t0 + k
                        spans[n_sp, 1] = m_lo[s]
                        spans[n_sp, 2] = m_hi[s]
                        n_sp += 1
                q = q_end
            if multi:
                status[c] = 3
        extra = 0
        for s in range(span_start[c], n_sp):
            extra += spans[s, 2] - spans[s, 1] + 1
        if not _finish(c, lo, hi, base, n, t0, extra, status, top, first, last, area):
            status[c] = 2
    span_start[n_l] = n_sp
    return lo, hi, status, top, first, last, area, spans[:n_sp], span_start


@numba.njit(cache=True, nogil=True, inline="always")
def _row_spans(kind, off, k, row_start):  # pragma: no cover - compiled
    """Row ``k`` of a raster of ``span_intersections``: the range ``i .. e - 1`` of its spans in ``lo``/``hi``."""
    if kind == 0:
        return off + k, off + k + 1
    return row_start[off + k], row_start[off + k + 1]


@numba.njit(cache=True, nogil=True)
def span_intersections(kind, y0, nrows, off, lo, hi, row_start, pa, pb):  # pragma: no cover - compiled
    """Pixels in both rasters of each pair ``(pa[p], pb[p])``.

    Raster ``q`` covers rows ``y0[q] .. y0[q] + nrows[q] - 1``.  ``kind[q] == 0``: one span per row, row ``k``'s
    is ``lo[off[q] + k] .. hi[off[q] + k]`` (empty when ``lo > hi``); otherwise row ``k``'s spans are
    ``lo[i] .. hi[i]`` for ``i`` in ``row_start[off[q] + k] .. row_start[off[q] + k + 1] - 1``, sorted and
    disjoint."""
    out = np.zeros(len(pa), np.int64)
    for p in range(len(pa)):
        a = pa[p]
        b = pb[p]
        ya = max(y0[a], y0[b])
        yb = min(y0[a] + nrows[a], y0[b] + nrows[b])
        tot = 0
        for row in range(ya, yb):
            i, ea = _row_spans(kind[a], off[a], row - y0[a], row_start)
            j, eb = _row_spans(kind[b], off[b], row - y0[b], row_start)
            while i < ea and j < eb:
                if lo[i] > hi[i]:
                    i += 1
                    continue
                if lo[j] > hi[j]:
                    j += 1
                    continue
                left = max(lo[i], lo[j])
                right = min(hi[i], hi[j])
                if right >= left:
                    tot += right - left + 1
                if hi[i] < hi[j]:
                    i += 1
                else:
                    j += 1
        out[p] = tot
    return out


@numba.njit(cache=True, nogil=True)
def fill_runs(crop, rows, lo, hi, x0):  # pragma: no cover - compiled
    """Set ``crop[rows[i], lo[i] - x0 .. hi[i] - x0]`` for every run ``i`` (a bitmap from its runs, in time
    proportional to its pixels rather than to its box)."""
    for i in range(len(rows)):
        for c in range(lo[i] - x0, hi[i] - x0 + 1):
            crop[rows[i], c] = True
