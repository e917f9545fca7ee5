"""The numba kernels of culane_raster_jit (issue 12): the rasters Rasteriser.draw_batch makes with them equal the
slow step-by-step OpenCV 4.6 emulation and the numpy path (``jit=False``), lane by lane, on monotone lanes across
the border, two-point lanes and spline-interpolated CULane-like lanes; numba is imported only when drawing."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from lanebench.evaluators.culane_raster import Rasteriser, draw_polyline_reference, lane_vertices
from lanebench.evaluators.culane_spline import interpolate_lanes

pytest.importorskip("numba")

SIZE = (590, 1640)


def _same(a, b) -> bool:
    return a.area == b.area and np.array_equal(a.to_bitmap(SIZE), b.to_bitmap(SIZE))


def _culane_like(rng: np.random.Generator, n: int, x0: tuple[float, float] = (-300, 1940)
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Interpolated lanes as the evaluator draws them: a few control points from below the image to the horizon,
    many leaving it at the sides or the bottom."""
    lanes = []
    for _ in range(n):
        k = int(rng.integers(2, 8))
        y = np.sort(rng.uniform(-60, 680, k))[::-1]
        x = rng.uniform(*x0) + np.cumsum(rng.normal(0, 90, k))
        lanes.append(np.stack([x, y], 1).astype(np.float32))
    pts, offs = interpolate_lanes(lanes)
    return lane_vertices(pts, offs)


def _two_point(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    lanes = []
    for _ in range(n):
        lo, hi = ((0, 1640), (0, 590)) if rng.random() < 0.5 else ((-400, 2040), (-200, 790))
        p = np.stack([rng.uniform(*lo, 2), rng.uniform(*hi, 2)], 1)
        if rng.random() < 0.3:
            p[1] = p[0] + rng.integers(-9, 10, 2)
        lanes.append(np.rint(p).astype(np.int64))
    return np.concatenate(lanes), np.cumsum([0] + [len(v) for v in lanes])


@pytest.mark.parametrize("thickness", [30, 7, 31])
def test_kernels_equal_numpy_path_on_interpolated_lanes(thickness):
    rng = np.random.default_rng(40 + thickness)
    verts, offs = _culane_like(rng, 150)
    ref = Rasteriser(SIZE, thickness, jit=False).draw_batch(verts, offs, deduplicated=True)
    ras = Rasteriser(SIZE, thickness, jit=True)
    got = ras.draw_batch(verts, offs, deduplicated=True)
    assert ras._jit_tables is not None  # the kernels were used
    bad = [i for i, (a, b) in enumerate(zip(ref, got, strict=True)) if not _same(a, b)]
    assert bad == []


@pytest.mark.parametrize("thickness", [30, 7, 2, 31])
def test_kernels_equal_the_reference_on_steps_up_to_15_px(thickness):
    """Monotone lanes whose steps are 8-15 px (a LLAMAS lane's 50 spline samples), inside the image, across its
    border and along it: the kernels (tables for steps up to STEP = 15) give the numpy path's and the step-by-step
    emulation's pixels, and most of them are drawn by the monotone kernel itself."""
    from lanebench.evaluators import culane_raster_jit

    rng = np.random.default_rng(90 + thickness)
    lanes = []
    for k in range(120):
        n = int(rng.integers(3, 40))
        dy = rng.integers(1, 16, n - 1) * (1 if k % 2 else -1)
        dx = rng.integers(-15, 16, n - 1)
        start = rng.integers([-40, -40], [SIZE[1] + 40, SIZE[0] + 40]) if k % 3 else rng.integers([0, 0], [40, 40])
        v = np.concatenate([[start], start + np.cumsum(np.stack([dx, dy], 1), axis=0)])
        lanes.append(v.astype(np.int64))
    r = (thickness + 1) // 2
    h, w = SIZE
    for k in range(80):
        # steps of 12-15 px from r + 11 or r + 12 px off a border to r - 3 .. r - 1 px off it: the quadrilateral
        # crosses the border although its start is farther from it than a 7 px step could reach
        n = int(rng.integers(4, 30))
        far_ = r + 11 + rng.integers(0, 2, n)
        near_ = r - 1 - rng.integers(0, 3, n)
        dist = np.where(np.arange(n) % 2, near_, far_)
        along = int(rng.integers(0, 200)) + np.concatenate([[0], np.cumsum(rng.integers(1, 16, n - 1))])
        if k % 4 == 0:
            v = np.stack([w - 1 - dist, along], 1)
        elif k % 4 == 1:
            v = np.stack([dist, along], 1)
        else:  # to the bottom (top) border: along it first, then one step onto it
            d = np.concatenate([np.full(n - 1, far_[0]), [near_[0]]])
            x = int(rng.integers(100, 1400)) + np.cumsum(rng.integers(-15, 16, n))
            v = np.stack([x, h - 1 - d if k % 4 == 2 else d], 1)
        lanes.append(np.asarray(v, np.int64))
    verts = np.concatenate(lanes)
    offs = np.cumsum([0] + [len(v) for v in lanes])
    ras = Rasteriser(SIZE, thickness, jit=True)
    got = ras.draw_batch(verts, offs, deduplicated=True)
    ref = Rasteriser(SIZE, thickness, jit=False).draw_batch(verts, offs, deduplicated=True)
    assert [i for i, (a, b) in enumerate(zip(ref, got, strict=True)) if not _same(a, b)] == []
    for i in range(0, len(lanes), 12):
        slow = draw_polyline_reference(lanes[i], SIZE, thickness)
        assert np.array_equal(got[i].to_bitmap(SIZE), slow)
    x, y = np.ascontiguousarray(verts[:, 0]), np.ascontiguousarray(verts[:, 1])
    done, status, *_ = culane_raster_jit.monotone_lanes(ras, culane_raster_jit.Tables(ras), x, y,
                                                        offs[:-1].astype(np.int64), offs[1:].astype(np.int64))
    big = np.array([np.abs(np.diff(v, axis=0)).max() > 7 for v in lanes])
    # lanes with a step over 7 px that the monotone kernel finished at the LLAMAS width (it hands back nearly
    # horizontal steps, and thin lines' long steps, whose capsule is not one interval per row on its discs' rows)
    assert thickness != 30 or ((status != 1) & big[done]).sum() >= 15


def test_kernels_draw_the_lanes_themselves():
    """Most lanes that start in the image are finished by the kernels (status 0 or 2), not handed back to numpy
    (on the 2,000-image CULane timing set: 26 of 9,709 lanes handed back)."""
    from lanebench.evaluators import culane_raster_jit

    verts, offs = _culane_like(np.random.default_rng(7), 80, (100, 1540))
    counts = np.diff(offs)
    mono = [np.all(np.diff(verts[a:b, 1]) <= 0) or np.all(np.diff(verts[a:b, 1]) >= 0)
            for a, b in zip(offs[:-1], offs[1:], strict=True)]
    sel = np.flatnonzero((counts >= 3) & np.array(mono))  # the kernels' input: monotone lanes (draw_batch's split)
    n = counts[sel]
    idx = np.repeat(offs[sel] - np.cumsum(n) + n, n) + np.arange(int(n.sum()))
    ras = Rasteriser(SIZE, 30, jit=True)
    vstart = np.concatenate([[0], np.cumsum(n)]).astype(np.int64)
    lanes, status, *_ = culane_raster_jit.monotone_lanes(
        ras, culane_raster_jit.Tables(ras), np.ascontiguousarray(verts[idx, 0]), np.ascontiguousarray(verts[idx, 1]),
        vstart[:-1].copy(), vstart[1:].copy())
    assert len(sel) >= 40 and len(lanes) >= 0.6 * len(sel)  # the others: a step over STEP = 15 px, or handed back
    # (handed back: segments outside the image whose clipped outline is not one interval per row, drawn exactly
    # by the numpy path's per-segment handling)
    assert np.mean(status != 1) >= 0.6


@pytest.mark.parametrize("thickness", [30, 31, 3])
def test_kernels_equal_opencv46_emulation(thickness):
    rng = np.random.default_rng(90 + thickness)
    verts, offs = _culane_like(rng, 14)
    tp, to = _two_point(rng, 14)
    # (a two-point lane from outside the right border to just left of the left one, width 31: the numpy batch path
    # misses pixel (0, 344) of its clipped outline here, the kernels and the emulation draw it)
    tp = np.concatenate([tp, [[2035, 703], [-2, 360]]])
    to = np.concatenate([to, [to[-1] + 2]])
    pts = np.concatenate([verts, tp])
    offs = np.concatenate([offs, to[1:] + offs[-1]])
    got = Rasteriser(SIZE, thickness, jit=True).draw_batch(pts, offs)
    for i, r in enumerate(got):
        lane = pts[offs[i] : offs[i + 1]]
        want = draw_polyline_reference(lane, SIZE, thickness)
        assert r.area == int(want.sum()), i
        assert np.array_equal(r.to_bitmap(SIZE), want), i


def test_two_point_lanes_equal_numpy_path():
    pts, offs = _two_point(np.random.default_rng(5), 300)
    ref = Rasteriser(SIZE, 30, jit=False).draw_batch(pts, offs)
    got = Rasteriser(SIZE, 30, jit=True).draw_batch(pts, offs)
    assert [i for i, (a, b) in enumerate(zip(ref, got, strict=True)) if not _same(a, b)] == []


def test_numba_imported_only_when_drawing():
    code = ("import sys; import lanebench.evaluators.culane, lanebench.evaluators.culane_raster as cr; "
            "assert 'numba' not in sys.modules; r = cr.Rasteriser((590, 1640), 30, jit=False); "
            "import numpy as np; r.draw_batch(np.array([[1, 1], [5, 9], [7, 20]]), np.array([0, 3])); "
            "assert 'numba' not in sys.modules; cr.Rasteriser((590, 1640), 30).draw_batch("
            "np.array([[1, 1], [5, 9], [7, 20]]), np.array([0, 3])); assert 'numba' in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_lane_vertices_kernel_equals_numpy():
    """Rounding (half to even) and run removal per lane; NaN and huge values go through the cvRound path."""
    rng = np.random.default_rng(3)
    for trial in range(120):
        n = int(rng.integers(1, 300))
        pts = np.round(rng.normal(0, 3, (n, 2)) * rng.choice([0.3, 1, 10, 100]) * 2) / 2
        pts[rng.random(n) < 0.3] = pts[0]
        if trial % 20 == 0:
            pts[rng.integers(n)] = np.nan
        if trial % 33 == 0:
            pts[rng.integers(n)] = 3e9
        offs = np.unique(np.concatenate([[0], rng.integers(0, n, int(rng.integers(0, 5))), [n]]))
        pts = pts.astype(np.float32)
        want = lane_vertices(pts, offs, jit=False)
        got = lane_vertices(pts, offs, jit=True)
        assert got[0].dtype == want[0].dtype and np.array_equal(got[0], want[0]), trial
        assert np.array_equal(got[1], want[1]), trial


def test_shared_tables_filled_from_many_threads_give_the_numpy_rasters():
    """The step tables are shared by every Rasteriser of a lane width (culane_raster_jit.shared_tables): several
    threads drawing with fresh rasterisers of an unused width at once (the tables filling while others read them)
    get the numpy path's rasters, and the rasterisers hold the same tables."""
    from concurrent.futures import ThreadPoolExecutor

    from lanebench.evaluators import culane_raster_jit

    thickness = 27  # a width no other test draws with: its tables start empty here
    assert thickness not in culane_raster_jit._SHARED
    rng = np.random.default_rng(31)
    jobs = [_culane_like(rng, 40) for _ in range(8)]

    def draw(job):
        verts, offs = job
        ras = Rasteriser(SIZE, thickness)
        return ras, ras.draw_batch(verts, offs, deduplicated=True)

    with ThreadPoolExecutor(4) as pool:
        results = list(pool.map(draw, jobs))
    assert len({id(ras._kernels()[1]) for ras, _ in results}) == 1
    ref = Rasteriser(SIZE, thickness, jit=False)
    for (verts, offs), (_, got) in zip(jobs, results, strict=True):
        for a, b in zip(got, ref.draw_batch(verts, offs, deduplicated=True), strict=True):
            assert _same(a, b)
