"""The numba kernels of culane_spline_jit and lanebench.decimal_lines_jit (issue 12) give the bits of the numpy /
reference paths: the spline samples of random lanes (zero chords, float32 overflow, two-point and long lanes,
glibc pow cases) and the lanes read from random lane files (every parsing rule of culane_io: odd counts, blank
lines, ``\\r``, numbers strtod and Clinger's fast path disagree on, bytes the fast path must leave to the
reference); the same kernel in its strict mode reads LLAMAS predictions as read_lines_txt does.  The fused
spline-to-vertices kernel gives the two-step vertices, the Kuhn-Munkres kernel the Python port's matches."""

from __future__ import annotations

import random

import numpy as np
import pytest

from lanebench.evaluators.culane_io import read_lane_file_or_none, read_lane_files
from lanebench.evaluators.culane_raster import lane_flags, lane_vertices
from lanebench.evaluators.culane_spline import _reference_interpolate, interpolate_lanes, spline_vertices

pytest.importorskip("numba")


def _bits_equal(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def _random_lanes(rng: np.random.Generator) -> list[np.ndarray]:
    lanes = []
    for _ in range(int(rng.integers(1, 30))):
        n = int(rng.choice([2, 3, 4, 7, 18, 40, 300]))
        y = np.sort(rng.uniform(-50, 640, n))[::-1]
        x = rng.uniform(-200, 1800) + np.cumsum(rng.normal(0, 25, n))
        p = np.stack([x, y], 1).astype(np.float32)
        r = rng.random()
        if r < 0.08 and n > 2:
            p[n // 2] = p[n // 2 - 1]  # a zero chord: NaN samples in the C++
        elif r < 0.12 and n > 2:
            p[0, 0] = np.inf  # a value beyond float32, as Point2f stores it
        elif r < 0.25:
            p = np.round(p)  # integer points, as many ground-truth files
        lanes.append(p)
    return lanes


def test_spline_kernel_gives_the_numpy_bits():
    rng = np.random.default_rng(12)
    checked = 0
    for _ in range(120):
        lanes = _random_lanes(rng)
        with np.errstate(all="ignore"):
            a, oa = interpolate_lanes(lanes, jit=True)
            b, ob = interpolate_lanes(lanes, jit=False)
        assert np.array_equal(oa, ob)
        assert _bits_equal(a, b)
        checked += len(lanes)
    assert checked > 1000


def test_spline_kernel_gives_the_reference_bits():
    """Against the scalar reference with math.pow (glibc) for every sample, lane by lane."""
    rng = np.random.default_rng(5)
    for _ in range(6):
        lanes = _random_lanes(rng)
        with np.errstate(all="ignore"):
            pts, offs = interpolate_lanes(lanes, jit=True)
            for i, lane in enumerate(lanes):
                assert _bits_equal(pts[offs[i] : offs[i + 1]], _reference_interpolate(lane))


def test_spline_kernel_recomputes_samples_near_a_float32_boundary(monkeypatch):
    """The samples the kernel flags are recomputed with the C library's pow: with the fix-up skipped, some of the
    flagged samples of many lanes would be taken from t*t and t*t*t instead -- the check is not vacuous."""
    from lanebench.evaluators import culane_spline_jit

    rng = np.random.default_rng(3)
    lanes = [lane for _ in range(40) for lane in _random_lanes(rng)]
    with np.errstate(all="ignore"):
        *_, unsure = culane_spline_jit.spline_samples(
            *(np.ascontiguousarray(np.concatenate(lanes)[:, k]) for k in (0, 1)),
            np.concatenate([[0], np.cumsum([len(p) for p in lanes])]).astype(np.int64), 50)
    assert len(unsure) > 0


def test_fused_spline_vertices_give_the_two_step_vertices():
    """culane_spline_jit.spline_vertices rounds each sample as it makes it: the vertices (and lane_flags) of
    interpolate_lanes + lane_vertices on the numpy paths, for random lanes, lanes of half-integer samples (every
    one on a rounding tie: the kernel's slow branch) and lanes it hands back (NaN, huge values)."""
    from lanebench.evaluators import culane_spline_jit

    rng = np.random.default_rng(44)
    size = (590, 1640)
    handed_back = 0
    for _ in range(60):
        lanes = _random_lanes(rng)
        lanes.append(np.array([[10.5, 0.5], [10.5, 20.5], [10.5, 40.5]], np.float32))  # ties all along
        lanes.append(np.array([[2.5, 3.5], [7.5, 9.5]], np.float32))
        lanes.append(np.array([[3e9, 1], [5, 9], [6, 20]], np.float32))  # beyond 2**31 - 256
        lanes.append(np.array([[20000.25, 1], [5, 9], [6, 20]], np.float32))  # far
        with np.errstate(all="ignore"):
            verts, voff, flags = spline_vertices(lanes, size, jit=True)
            pts, offs = interpolate_lanes(lanes, jit=False)
            want, woff = lane_vertices(pts, offs, jit=False)
            st = culane_spline_jit.spline_vertices(
                *(np.ascontiguousarray(np.concatenate(lanes)[:, k]) for k in (0, 1)),
                np.concatenate([[0], np.cumsum([len(p) for p in lanes])]).astype(np.int64), 50, 1640, 590)[2]
        handed_back += int(st.sum())
        assert np.array_equal(voff, woff)
        assert np.array_equal(verts, want)
        for got, ref in zip(flags, lane_flags(want, woff, size), strict=True):
            assert np.array_equal(got, ref)
    assert handed_back >= 60  # the NaN / huge lanes went the two-step way


def _random_file(rnd: random.Random) -> str:
    if rnd.random() < 0.4:  # a detector's output: plain decimals
        lines = [" ".join(f"{rnd.uniform(-100, 1700):.{rnd.randint(0, 8)}f}" for _ in range(rnd.randint(0, 41)))
                 + rnd.choice(["", "\r", " ", "\t"]) for _ in range(rnd.randint(0, 6))]
        return "\n".join(lines) + rnd.choice(["", "\n"])
    atoms = ["1", "-2", "3.5", "0.000001", "-0", "007", "12345678901234567", "9007199254740993", "1.",
             "1.0000000000000000000000001", "0.1234567890123456789012", ".5", "1e3", "nan", "inf", "+4", " ", "\t",
             "\r", "\n", "\n", "-", "x", "\xe9", "\x00", "28.04868", "590.00000", "123456.123456789012"]
    return "".join(rnd.choice(atoms) + rnd.choice([" ", " ", "\n", ""]) for _ in range(rnd.randint(0, 30)))


def test_batch_reader_reads_what_the_reference_reads(tmp_path):
    rnd = random.Random(7)
    paths = []
    for i in range(1500):
        p = tmp_path / f"{i}.lines.txt"
        p.write_bytes(_random_file(rnd).encode("latin-1"))
        paths.append(str(p))
    paths += [str(tmp_path / "missing.lines.txt"), str(tmp_path), paths[3] + "\x00ignored"]
    for jit in (True, False):
        got_all = read_lane_files(paths, jit=jit)
        assert len(got_all) == len(paths)
        for path, got in zip(paths, got_all, strict=True):
            want = read_lane_file_or_none(path)
            assert (got is None) == (want is None), path
            if want is not None:
                assert len(got) == len(want), path
                for u, v in zip(got, want, strict=True):
                    assert _bits_equal(u, v), path
        assert got_all[-3] is None and got_all[-2] is None and got_all[-1] is not None


def test_batch_reader_fast_path_takes_plain_files(tmp_path):
    """Plain detector files are parsed by the kernel itself (not all handed back to the reference parser)."""
    from lanebench import decimal_lines_jit

    text = b"1.5 590 2.25 580\n\n-0 570 3 560 7\r\n"
    _, lane_start, file_lanes, ok = decimal_lines_jit.parse_files(np.frombuffer(text, np.uint8),
                                                              np.array([0, len(text)], np.int64))
    assert ok.tolist() == [True] and file_lanes.tolist() == [3]
    assert np.diff(lane_start).tolist() == [2, 0, 2]
    (tmp_path / "a.txt").write_bytes(text)
    lanes = read_lane_files([str(tmp_path / "a.txt")])[0]
    assert [lane.tolist() for lane in lanes] == [[[1.5, 590.0], [2.25, 580.0]], [], [[-0.0, 570.0], [3.0, 560.0]]]
    assert np.signbit(lanes[2][0, 0])


def test_llamas_batch_reader_reads_what_read_lines_txt_reads(tmp_path):
    """strict mode: a file the kernel takes gives read_lines_txt's lanes; \\r, odd counts, other characters and
    unreadable files are left to read_lines_txt (None), and plain files are taken."""
    from lanebench.converters.llamas import read_lines_txt, read_lines_txts

    rnd = random.Random(11)
    paths = []
    for i in range(1200):
        p = tmp_path / f"{i}.lines.txt"
        p.write_bytes(_random_file(rnd).encode("latin-1"))
        paths.append(p)
    paths.append(tmp_path / "missing.lines.txt")
    fast = read_lines_txts(paths, jit=True)
    assert read_lines_txts(paths, jit=False) == [None] * len(paths)
    taken = 0
    for path, got in zip(paths, fast, strict=True):
        if got is None:
            continue
        taken += 1
        want = read_lines_txt(path)
        assert len(got) == len(want), path
        for u, v in zip(got, want, strict=True):
            assert _bits_equal(u, v), path
    assert fast[-1] is None and taken > 100
    left = [p for p, got in zip(paths[:-1], fast, strict=False) if got is None]
    assert any(b"\r" in p.read_bytes() for p in left)


def test_decimal_kernel_takes_batches_of_tiny_files():
    """Many files of one or two bytes: the kernel's output bounds count the numbers and lines of every file (a
    one-digit file has one number in one byte), and the lanes come out right in both modes."""
    from lanebench import decimal_lines_jit

    parts = [b"7", b"1 2", b"\n", b"3\n", b"4 5\n6 7", b"", b"1 2", b"1 2", b"1 2"] * 700  # 2 numbers in 3 bytes
    buf = np.frombuffer(b"".join(parts), np.uint8)
    fstart = np.concatenate([[0], np.cumsum([len(p) for p in parts])]).astype(np.int64)
    # the compiled kernel, and its Python body, whose numpy indexing raises where the output bounds were too small
    # (the compiled code does not check them)
    for strict, kernel in ((False, decimal_lines_jit.parse_files), (True, decimal_lines_jit.parse_files),
                           (False, decimal_lines_jit.parse_files.py_func)):
        values, lane_start, file_lanes, ok = kernel(buf, fstart, strict)
        odd = [p in (b"7", b"3\n") for p in parts]
        assert ok.tolist() == [not (strict and o) for o in odd]
        assert file_lanes.tolist() == [0 if (strict and o) else {b"": 0, b"\n": 1, b"4 5\n6 7": 2}.get(p, 1)
                                       for p, o in zip(parts, odd, strict=True)]
        assert values.tolist() == [1.0, 2.0, 4.0, 5.0, 6.0, 7.0, 1.0, 2.0, 1.0, 2.0, 1.0, 2.0] * 700
        assert len(lane_start) == int(file_lanes.sum()) + 1


def test_km_kernel_gives_the_python_ports_matches():
    """culane_km_jit.km_batch (the C++ Kuhn-Munkres with an explicit DFS stack) matches as km_match does on
    thousands of matrices: ties within the 1e-2 slack, NaN entries, more annotations than detections, empty."""
    from lanebench.evaluators.culane_km import km_match, km_matches

    rng = np.random.default_rng(17)
    mats = []
    for _ in range(4000):
        m, n = int(rng.integers(0, 8)), int(rng.integers(0, 8))
        r = rng.random()
        if r < 0.15:
            a = rng.choice([0.0, 0.6], (m, n))  # many tight edges: the DFS backtracks and tries the next vertex
        elif r < 0.3:
            a = rng.choice([0.0, 0.5, 0.505, 0.51, 0.9, 0.2], (m, n))  # near-ties the slack test lumps together
        elif r < 0.45:
            a = rng.choice([0.0, np.nan, 0.7, 0.705], (m, n))
        else:
            a = rng.random((m, n)) * rng.choice([1.0, 0.05])
        mats.append(a)
    values = np.concatenate([a.ravel() for a in mats])
    got = km_matches(values, [a.shape for a in mats], jit=True)
    assert got == km_matches(values, [a.shape for a in mats], jit=False)
    assert got == [km_match(a.tolist()) if a.size else [-1] * a.shape[0] for a in mats]
    assert sum(1 for g in got if -1 in g) > 100 and sum(1 for a in mats if a.shape[0] > a.shape[1] > 0) > 100
