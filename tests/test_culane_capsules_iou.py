"""The general numba path of the OpenCV 4.6 emulation (issue 12, issue 16's speed): lanes the monotone kernels
leave (zig-zags, steps over 7 px, rows of several intervals) are drawn by culane_raster_jit.capsule_lanes -- the
same pixels as the slow step-by-step reference -- and the IoU of every pair of many images comes from
iou_matrices' one kernel call, equal to iou_matrix's values (NaN for two empty masks included)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lanebench.evaluators.culane_raster import (
    LaneRaster,
    Rasteriser,
    RasterTable,
    block_ious,
    draw_polyline_reference,
    iou_matrices,
    iou_matrix,
)

pytest.importorskip("numba")


def _lanes(rng: np.random.Generator, size: tuple[int, int], n: int) -> list[np.ndarray]:
    h, w = size
    out = []
    for _ in range(n):
        k = int(rng.integers(1, 10))
        kind = rng.random()
        if kind < 0.35:  # long steps anywhere, across the border
            pts = np.stack([rng.integers(-60, w + 60, k), rng.integers(-60, h + 60, k)], 1)
        elif kind < 0.7:  # a wandering (zig-zag) lane of short steps
            x = rng.uniform(0, w) + np.cumsum(rng.normal(0, 12, 5 * k))
            y = rng.uniform(0, h) + np.cumsum(rng.normal(0, 6, 5 * k))
            pts = np.stack([x, y], 1).round().astype(np.int64)
        else:  # a flat S-curve (several intervals on some rows)
            t = np.linspace(0, 1, 40 * k)
            x = rng.uniform(0, w) + t * rng.uniform(-w, w)
            y = rng.uniform(0, h) + 40 * np.sin(t * rng.uniform(3, 12))
            pts = np.stack([x, y], 1).round().astype(np.int64)
        keep = np.ones(len(pts), dtype=bool)
        keep[1:] = np.any(pts[1:] != pts[:-1], axis=1)
        out.append(pts[keep])
    return out


@pytest.mark.parametrize(("size", "thickness"), [((590, 1640), 30), ((1280, 1920), 30), ((224, 224), 10),
                                                 ((100, 120), 31)])
def test_capsule_lanes_draw_the_reference_pixels(size, thickness, monkeypatch):
    from lanebench.evaluators import culane_raster_jit

    seen = np.zeros(4, np.int64)
    kernel = culane_raster_jit.capsule_lanes

    def spy(*args):
        res = kernel(*args)
        seen[:] += np.bincount(res[2], minlength=4)
        return res

    monkeypatch.setattr(culane_raster_jit, "capsule_lanes", spy)
    rng = np.random.default_rng(sum(size) + thickness)
    ras = Rasteriser(size, thickness)
    for _ in range(12):
        lanes = _lanes(rng, size, 10)
        offs = np.concatenate([[0], np.cumsum([len(p) for p in lanes])])
        for pts, r in zip(lanes, ras.draw_batch(np.concatenate(lanes), offs, deduplicated=True), strict=True):
            want = draw_polyline_reference(pts, size, thickness)
            assert r.area == int(want.sum())
            assert np.array_equal(r.to_bitmap(size), want)
            if r.runs is not None:  # the runs a bitmap raster carries are its pixels
                row_start, lo, hi = r.runs
                again = np.zeros_like(want)
                for k in range(len(row_start) - 1):
                    for i in range(row_start[k], row_start[k + 1]):
                        again[r.y0 + k, lo[i] : hi[i] + 1] = True
                assert np.array_equal(again, want)
    # the lanes went through the kernel, both as one interval per row and as several
    assert seen[0] > 10 and seen[3] > 10


def test_iou_matrices_equal_iou_matrix():
    rng = np.random.default_rng(8)
    size = (590, 1640)
    ras = Rasteriser(size, 30)
    blocks = []
    for _ in range(30):
        lanes = _lanes(rng, size, int(rng.integers(1, 9)))
        rs: list[LaneRaster | None] = list(ras.draw_batch(np.concatenate(lanes),
                                                          np.concatenate([[0], np.cumsum([len(p) for p in lanes])])))
        rs = [None if rng.random() < 0.1 else r for r in rs]
        cut = int(rng.integers(0, len(rs) + 1))
        blocks.append((rs[:cut], rs[cut:]))
    empty = LaneRaster(0, np.empty(0, np.int64), np.empty(0, np.int64), 0, None, 0)
    blocks.append(([empty, blocks[0][0][0] if blocks[0][0] else empty], [empty]))
    got = iou_matrices(blocks, jit=True)
    assert any(r is not None and r.bitmap is not None for g, p in blocks for r in (*g, *p))
    for (g, p), m in zip(blocks, got, strict=True):
        want = iou_matrix(list(g), list(p))
        assert len(m) == len(want)
        for row_m, row_w in zip(m, want, strict=True):
            for a, b in zip(row_m, row_w, strict=True):
                assert (math.isnan(a) and math.isnan(b)) or a == b
    assert math.isnan(got[-1][0][0])


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b


def test_block_ious_of_draw_table_equal_iou_matrices():
    """Rasteriser.draw_table + block_ious (the CULane scorer's path: no LaneRaster per lane) give iou_matrices'
    values on draw_batch's rasters: lanes of every kind (kernel spans, capsule runs, far lanes drawn by the
    reference path as bitmaps), lanes without a raster, empty lanes, blocks with no annotation or detection."""
    rng = np.random.default_rng(21)
    size = (590, 1640)
    ras = Rasteriser(size, 30)
    lanes = _lanes(rng, size, 60)
    lanes += [np.array([[-30000, 10], [30000, 20]]), np.array([[5000, 5000], [5001, 5003]]),  # far, empty
              np.array([[100, 100]])]
    offs = np.concatenate([[0], np.cumsum([len(p) for p in lanes])])
    table = ras.draw_table(np.concatenate(lanes), offs)
    rasters: list[LaneRaster | None] = list(ras.draw_batch(np.concatenate(lanes), offs, deduplicated=True))
    assert any(r.bitmap is not None for r in rasters) and any(r.area == 0 for r in rasters)
    assert (table.kind == 1).any() and (table.kind == 0).any()
    # a table row without a raster (area -1), as the scorer's lanes of fewer than 2 points
    table = RasterTable.concat([table, RasterTable.from_rasters([None])])
    rasters.append(None)
    n = len(rasters)
    blocks = []
    for _ in range(40):
        g = rng.choice(n, int(rng.integers(0, 6)), replace=False)
        p = rng.choice(n, int(rng.integers(0, 6)), replace=False)
        blocks.append((g, p))
    blocks.append((np.array([n - 1, n - 2]), np.array([n - 2, 0])))
    blocks.append((np.array([-1, 0]), np.array([1, -1])))  # -1: no raster (not the table's last row)
    got = block_ious(table, blocks)
    want = iou_matrices([([rasters[i] if i >= 0 else None for i in g], [rasters[j] if j >= 0 else None for j in p])
                         for g, p in blocks], jit=True)
    assert len(got) == len(want)
    for gm, wm in zip(got, want, strict=True):
        assert len(gm) == len(wm)
        for gr, wr in zip(gm, wm, strict=True):
            assert len(gr) == len(wr) and all(_same(a, b) for a, b in zip(gr, wr, strict=True))
    assert got[-2][0] == (0.0, 0.0)  # no raster: 0 even against an empty mask
    assert got[-1][0] == (0.0, 0.0) and got[-1][1][1] == 0.0


_CULANE_VARIANTS = ("mixed", "noise_10", "far_outside", "dup_consecutive_points", "partly_left_outside",
                    "reversed_points", "extended_beyond_bottom", "two_points", "subsample_3")
_OPENLANE_VARIANTS = ("noise_15", "mixed", "far_outside", "partly_outside_right", "dup_consecutive_points",
                      "reversed_points", "two_points", "shift_30")


def test_culane_kernels_give_the_reference_ious(shared_fixtures, monkeypatch):
    """Every image's IoU matrix of the official CULane cases is the same with the numba kernels as with the numpy
    reference path (LANEBENCH_JIT=0) -- a check on the IoU values themselves, finer than the fixtures' counts."""
    from lanebench.evaluators import culane

    root = shared_fixtures / "official" / "cases" / "culane"
    data = f"{root}/data/"
    for variant in _CULANE_VARIANTS:
        pred = f"{root}/pred/{variant}/"
        monkeypatch.delenv("LANEBENCH_JIT", raising=False)
        fast = culane.evaluate_files(data, pred, f"{data}list/test.txt")
        monkeypatch.setenv("LANEBENCH_JIT", "0")
        ref = culane.evaluate_files(data, pred, f"{data}list/test.txt")
        assert [f.iou for f in fast.frames] == [f.iou for f in ref.frames], variant


def test_openlane_kernels_give_the_reference_ious(shared_fixtures, monkeypatch):
    """The same for the OpenLane-2D cases (lanes of 1920 x 1280: long steps, zig-zags, several intervals a row)."""
    from lanebench.evaluators import openlane2d

    cases = shared_fixtures / "openlane2d" / "cases"
    for variant in _OPENLANE_VARIANTS:
        args = (f"{cases}/annotations/", f"{cases}/results/{variant}/", cases / "test_list.txt")
        monkeypatch.delenv("LANEBENCH_JIT", raising=False)
        fast = openlane2d.evaluate_files(*args, iou_thresholds=(0.3, 0.5))
        monkeypatch.setenv("LANEBENCH_JIT", "0")
        ref = openlane2d.evaluate_files(*args, iou_thresholds=(0.3, 0.5))
        assert [f.iou for f in fast.frames] == [f.iou for f in ref.frames], variant
