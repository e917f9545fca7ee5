"""culane_raster's batched drawing against the slow step-by-step OpenCV 4.6 emulation, lane kinds mixed in one
batch: two-point lanes (inside, across the border, far outside), zig-zag (non-monotone) polylines and monotone
polylines hugging the border; and the memory bound on one very long lane (issue 11 item 2)."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from lanebench.evaluators.culane_raster import Rasteriser, draw_polyline_reference, lane_vertices

SIZE = (590, 1640)


def _two_point(rng: np.random.Generator, n: int) -> list[np.ndarray]:
    out = []
    for _ in range(n):
        lo, hi = ((0, 1640), (0, 590)) if rng.random() < 0.5 else ((-400, 2040), (-200, 790))
        p = np.stack([rng.uniform(*lo, 2), rng.uniform(*hi, 2)], 1)
        if rng.random() < 0.2:
            p[1] = p[0] + rng.integers(-3, 4, 2)  # short and degenerate steps
        out.append(np.rint(p).astype(np.int64))
    return out


def _zigzag(rng: np.random.Generator, n: int) -> list[np.ndarray]:
    out = []
    for _ in range(n):
        k = int(rng.integers(3, 40))
        x0, y0 = rng.uniform(-40, 1680), rng.uniform(-40, 630)
        steps = rng.integers(-9, 10, (k - 1, 2))
        p = np.vstack([[x0, y0], [x0, y0] + np.cumsum(steps, axis=0)])
        out.append(np.rint(p).astype(np.int64))
    return out


def _border_monotone(rng: np.random.Generator, n: int) -> list[np.ndarray]:
    out = []
    for _ in range(n):
        k = int(rng.integers(3, 60))
        y = 600 - np.cumsum(rng.integers(0, 4, k))
        x = rng.choice([-5.0, 1645.0, 820.0]) + np.cumsum(rng.integers(-3, 4, k))
        out.append(np.stack([x, y], 1).astype(np.int64))
    return out


@pytest.mark.parametrize("thickness", [30, 7])
def test_batch_equals_reference_on_mixed_lanes(thickness):
    rng = np.random.default_rng(1200 + thickness)
    lanes = _two_point(rng, 40) + _zigzag(rng, 12) + _border_monotone(rng, 12)
    # a U and a W: monotone pieces side by side on the same rows (their union is no longer one interval per row)
    lanes += [np.array([[100, 100], [300, 400], [500, 100]]), np.array([[900, 50], [950, 300], [990, 60],
                                                                         [1010, 320], [1100, 10]])]
    order = rng.permutation(len(lanes))
    lanes = [lanes[i] for i in order]
    pts = np.concatenate(lanes)
    offs = np.cumsum([0] + [len(v) for v in lanes])
    ras = Rasteriser(SIZE, thickness)
    for k, (lane, r) in enumerate(zip(lanes, ras.draw_batch(pts, offs), strict=True)):
        want = draw_polyline_reference(lane, SIZE, thickness)
        got = r.to_bitmap(SIZE)
        assert r.area == int(want.sum()), (k, lane[:3].tolist())
        assert np.array_equal(got, want), (k, lane[:3].tolist(), int((got != want).sum()))


def test_long_random_lane_has_bounded_memory():
    """Issue 11 item 2: one prediction lane of 5,000 random points (250,000 spline samples, long steps in every
    direction) took about 2.7 GB when every segment's spans were built at once; its painting now runs in chunks
    (a crop of at most the image plus a bounded buffer)."""
    from lanebench.evaluators.culane_spline import interpolate_lanes

    rng = np.random.default_rng(11)
    n = 5000
    lane = np.stack([rng.uniform(0, 1640, n), rng.uniform(0, 590, n)], 1).astype(np.float32)
    ras = Rasteriser(SIZE, 30)
    tracemalloc.start()
    try:
        pts, offs = interpolate_lanes([lane])
        verts, voff = lane_vertices(pts, offs)
        (r,) = ras.draw_batch(verts, voff, deduplicated=True)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 400e6, f"peak {peak / 1e6:.0f} MB"
    assert 0.9 * SIZE[0] * SIZE[1] < r.area <= SIZE[0] * SIZE[1]  # random segments everywhere cover the image


def test_memory_does_not_grow_with_the_number_of_lanes_drawn():
    """A rasteriser keeps the templates of long steps (one per two-point lane, mostly unique) only up to a bound:
    drawing more images must not grow its memory (the peak RSS of an evaluation is independent of the image
    count)."""
    rng = np.random.default_rng(3)
    ras = Rasteriser(SIZE, 30)

    def batch():
        lanes = [np.rint(np.stack([rng.uniform(0, 1640, 2), rng.uniform(0, 590, 2)], 1)).astype(np.int64)
                 for _ in range(50)]
        ras.draw_batch(np.concatenate(lanes), np.arange(0, 101, 2))

    tracemalloc.start()
    try:
        for _ in range(6):
            batch()
        early = tracemalloc.get_traced_memory()[0]
        for _ in range(12):
            batch()
        late = tracemalloc.get_traced_memory()[0]
    finally:
        tracemalloc.stop()
    assert late - early < 10e6, f"{(late - early) / 1e6:.1f} MB more after 600 more lanes"


def test_runs_of_many_lanes_at_once_equal_lane_by_lane():
    """culane_raster._Runs.many (the capsule kernel's lanes of several spans on a row, batched) gives each lane
    the runs _Runs.of gives it alone: same rows, area, row starts, spans and span rows, same dtypes; lanes
    with empty rows, without further spans, with no rows, and batches of no lane included."""
    from lanebench.evaluators.culane_raster import _Runs

    rng = np.random.default_rng(1)
    checked = 0
    for _ in range(400):
        m = int(rng.integers(0, 6))
        n = rng.integers(0, 12, m)
        tops = rng.integers(-5, 100, m)
        total = int(n.sum()) + 3
        lo = rng.integers(0, 50, total)
        hi = lo + rng.integers(-3, 10, total)  # lo > hi: an empty row
        first = 1 + np.concatenate([[0], np.cumsum(n)[:-1]]).astype(np.int64) if m else np.zeros(0, np.int64)
        ne = rng.integers(0, 5, m) * (n > 0)
        span_first = np.concatenate([[0], np.cumsum(ne)[:-1]]).astype(np.int64) if m else np.zeros(0, np.int64)
        owner = np.repeat(np.arange(m), ne)
        s = len(owner)
        spans = np.stack([tops[owner] + (rng.random(s) * n[owner]).astype(np.int64), rng.integers(60, 90, s),
                          rng.integers(90, 99, s)], axis=1).astype(np.int64).reshape(-1, 3)
        area = rng.integers(1, 100, m)
        got = _Runs.many(tops, first, first + n, lo, hi, spans, span_first, span_first + ne, area)
        assert len(got) == m
        for k in range(m):
            want = _Runs.of(int(tops[k]), lo[first[k] : first[k] + n[k]], hi[first[k] : first[k] + n[k]],
                            spans[span_first[k] : span_first[k] + ne[k]], int(area[k]))
            assert (got[k].y0, got[k].rows, got[k].area) == (want.y0, want.rows, want.area)
            for name in ("row_start", "lo", "hi", "run_row"):
                a, b = getattr(got[k], name), getattr(want, name)
                assert a.dtype == b.dtype and np.array_equal(a, b), name
            checked += 1
    assert checked > 500
