"""lanebench.decode: equal to the original decodeAFs on the golden fixtures, and to a slow reference."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from lanebench.affinity import affinity_fields
from lanebench.decode import decode, decode_numpy, pairwise_mean

VARIANTS = ("a", "b", "c")


LANEAF_FIXTURES = Path(__file__).resolve().parents[1].parent / "shared" / "fixtures" / "laneaf"


def _decode_cases() -> list[str]:
    index = LANEAF_FIXTURES / "decode" / "index.json"
    if not index.is_file():
        return ["<fixtures absent>"]
    return [c["name"] for c in json.loads(index.read_text())["cases"]]


@pytest.fixture(scope="module")
def decode_dir(shared_fixtures):
    return shared_fixtures / "laneaf" / "decode"


@pytest.fixture(scope="module")
def decode_index(decode_dir):
    return {c["name"]: c for c in json.loads((decode_dir / "index.json").read_text())["cases"]}


@pytest.mark.fixtures
@pytest.mark.parametrize("name", _decode_cases())
def test_golden_decode(decode_dir, decode_index, name):
    """Ideal (a), ideal + 1e-3 (b) and noisy (c) inputs decode to the original's output, dtype included."""
    z = np.load(decode_dir / f"{name}.npz")
    meta = decode_index[name]
    for v in VARIANTS:
        out = decode(z[f"{v}_BW"], z[f"{v}_haf"], z[f"{v}_vaf"], fg_thresh=128, err_thresh=5)
        want = z[f"{v}_out"]
        assert out.dtype == want.dtype == np.uint8
        assert np.array_equal(out, want), f"{name}/{v}: {(out != want).sum()} pixels differ"
        assert len(np.unique(out[out > 0])) == meta[v]["n_ids"]
        if f"{v}_out_stable" in z:  # tie-sensitive pairs: the stored output is the stable-sort one
            assert np.array_equal(out, z[f"{v}_out_stable"])


@pytest.mark.fixtures
def test_nan_quirk_cases_change_between_a_and_b(decode_dir, decode_index):
    """The fixtures' NaN flag is reproduced: a (zero VAF at lane tops) and b (+1e-3) differ on the same 24 cases."""
    changed = []
    for name in decode_index:
        z = np.load(decode_dir / f"{name}.npz")
        a = decode(z["a_BW"], z["a_haf"], z["a_vaf"])
        b = decode(z["b_BW"], z["b_haf"], z["b_vaf"])
        if not np.array_equal(a, b):
            changed.append(name)
    assert changed == [n for n, c in decode_index.items() if c["nan_quirk_changed_output"]]
    assert len(changed) == 24


@pytest.mark.fixtures
def test_stack_equals_single_frames(decode_dir, decode_index):
    """A (B, H, W) stack decodes to the per-frame results (one stack per resolution, all variants)."""
    for res in ("culane", "tusimple"):
        names = [n for n, c in decode_index.items() if c["res"] == res]
        zs = [np.load(decode_dir / f"{n}.npz") for n in names]
        for v in VARIANTS:
            bw = np.stack([z[f"{v}_BW"] for z in zs])
            haf = np.stack([z[f"{v}_haf"] for z in zs])
            vaf = np.stack([z[f"{v}_vaf"] for z in zs])
            out = decode(bw, haf, vaf)
            assert out.shape == bw.shape
            assert np.array_equal(out, np.stack([z[f"{v}_out"] for z in zs]))


@pytest.mark.fixtures
def test_compat_false_changes_nothing_without_nan(decode_dir, decode_index):
    """b and c carry no exact-zero VAF and no NaN: the fixed decoder gives the original's output there."""
    for name in decode_index:
        z = np.load(decode_dir / f"{name}.npz")
        for v in ("b", "c"):
            out = decode(z[f"{v}_BW"], z[f"{v}_haf"], z[f"{v}_vaf"], compat=False)
            assert np.array_equal(out, z[f"{v}_out"]), f"{name}/{v}"


def test_pairwise_mean_is_numpy_mean_bit_for_bit():
    rng = np.random.default_rng(7)
    lengths = np.concatenate([np.arange(1, 401), rng.integers(1, 9, 300)])
    values = rng.random(int(lengths.sum())) * 10.0 ** rng.integers(-4, 7, int(lengths.sum()))
    got = pairwise_mean(values, lengths)
    starts = np.cumsum(lengths) - lengths
    want = np.array([np.mean(values[s:s + n]) for s, n in zip(starts, lengths, strict=True)])
    assert np.array_equal(got, want)


# --------------------------------------------------------------------------------------------------------------
# a slow, literal reference of the documented behaviour (spec laneaf.md section 3), for differential tests
def _reference_decode(bw, vaf, haf, thresh=5.0, fg_thresh=128):
    h, w = bw.shape
    out = np.zeros((h, w), np.uint8)
    lanes: list[np.ndarray] = []
    for row in range(h - 1, -1, -1):
        cols = [int(c) for c in np.flatnonzero(bw[row] > fg_thresh)]
        groups: list[list[int]] = [[]]
        prev = cols[0] if cols else 0
        for col in cols:
            hp, hc = haf[row, prev, 0], haf[row, col, 0]
            if col - prev > thresh or (hp < 0 and hc >= 0):
                groups.append([col])
            elif hp >= 0 or hp < 0 and hc < 0:
                if not (hc >= 0 or hc < 0):  # NaN current with a finite previous: no branch taken
                    continue
                groups[-1].append(col)
            else:  # NaN previous: nothing
                continue
            prev = col
        cost = np.full((len(lanes), len(groups)), np.inf)
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            for r, pts in enumerate(lanes):
                u = vaf[pts[:, 1].astype(int), pts[:, 0].astype(int)].astype(np.float32)
                u = u / np.sqrt((u * u).sum(axis=1, dtype=np.float32))[:, None]
                for c, grp in enumerate(groups):
                    if grp:
                        m = np.array([[np.mean(grp), row]], np.float32)
                        d = pts - m
                        pred = pts + u * np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])[:, None]
                        e = pred - m
                        cost[r, c] = np.mean(np.sqrt(e[:, 0] * e[:, 0] + e[:, 1] * e[:, 1]))
        taken = [False] * len(groups)
        for flat in np.argsort(cost, axis=None, kind="stable"):
            r, c = divmod(int(flat), len(groups))
            if cost[r, c] >= thresh:
                break
            if taken[c]:
                continue
            taken[c] = True
            out[row, groups[c]] = r + 1
            lanes[r] = np.array([[x, row] for x in groups[c]], np.float64)
        for c, grp in enumerate(groups):
            if grp and not taken[c]:
                lanes.append(np.array([[x, row] for x in grp], np.float64))
                out[row, grp] = len(lanes)
    return out


def _random_fields(rng, h=36, w=56):
    mask = np.zeros((h, w), np.uint8)
    import cv2

    for lane in range(1, rng.integers(1, 6) + 1):
        top, bottom = int(rng.integers(0, h // 2)), int(rng.integers(h // 2, h))
        x0, x1 = rng.uniform(0, w, 2)
        pts = np.array([[x0, bottom], [x1, top]], np.int32)
        cv2.polylines(mask, [pts], False, int(lane), int(rng.integers(1, 4)))
    haf, vaf = affinity_fields(mask)
    bw = np.where(mask > 0, 255, 0).astype(np.uint8)
    kind = rng.integers(0, 4)
    haf = haf[..., None].copy()
    if kind >= 1:  # noise
        vaf = vaf + rng.normal(0, 0.3, vaf.shape).astype(np.float32)
        haf = haf + rng.normal(0, 0.3, haf.shape).astype(np.float32)
        flip = rng.random((h, w)) < 0.03
        bw = np.where(flip, 255 - bw, bw).astype(np.uint8)
        bw[rng.random((h, w)) < 0.01] = 128  # exactly the threshold: background
    if kind >= 2:  # exact zeros and NaNs in the fields
        vaf[rng.random((h, w)) < 0.05] = 0
        haf[rng.random((h, w)) < 0.03] = np.nan
    if kind == 3:
        vaf[rng.random((h, w)) < 0.05] = np.float32(1e-30)  # squares underflow: infinite unit vectors
        vaf[rng.random((h, w)) < 0.02] = np.nan
    return bw, haf.astype(np.float32), vaf.astype(np.float32)


def test_differential_against_reference_on_random_fields():
    """Seeded random masks, noise, zeros, NaN HAF/VAF and underflowing VAF: equal to the slow reference."""
    rng = np.random.default_rng(20240601)
    for i in range(60):
        bw, haf, vaf = _random_fields(rng)
        want = _reference_decode(bw, vaf, haf)
        got = decode(bw, haf, vaf)
        assert np.array_equal(got, want), f"case {i}: {(got != want).sum()} pixels differ"


def test_nan_haf_drops_pixels_like_the_original():
    """A NaN HAF pixel takes none of the original's branches: it is dropped, and so are the pixels within
    err_thresh of a NaN first pixel (prev_col stays on it)."""
    bw = np.zeros((2, 20), np.uint8)
    bw[1, [2, 3, 4, 12, 13]] = 255
    haf = np.zeros((2, 20, 1), np.float32)
    haf[1, 2] = np.nan
    vaf = np.zeros((2, 20, 2), np.float32)
    out = decode(bw, haf, vaf)
    assert out[1].tolist() == [0] * 12 + [1, 1] + [0] * 6
    fixed = decode(bw, haf, vaf, compat=False)  # NaN HAF counts as 0
    assert fixed[1].tolist() == [0, 0, 1, 1, 1] + [0] * 7 + [2, 2] + [0] * 6


def test_nan_quirk_glues_vertically_disjoint_lanes():
    """Two lanes that never share a row: the zero VAF on the lower lane's top row glues them (compat), the fixed
    decoder keeps them apart.  (spec laneaf.md section 3.4: ids [1] and [1] in the original.)"""
    mask = np.zeros((20, 30), np.uint8)
    mask[12:20, 5:7] = 1
    mask[0:8, 22:24] = 2
    haf, vaf = affinity_fields(mask)
    bw = np.where(mask > 0, 255, 0).astype(np.uint8)
    assert np.unique(decode(bw, haf, vaf)[mask > 0]).tolist() == [1]
    fixed = decode(bw, haf, vaf, compat=False)
    assert np.unique(fixed[mask == 1]).tolist() == [1] and np.unique(fixed[mask == 2]).tolist() == [2]


def test_bool_foreground_and_two_dimensional_haf():
    mask = np.zeros((20, 30), np.uint8)
    mask[2:20, 5:8] = 1
    mask[2:20, 20:23] = 2
    haf, vaf = affinity_fields(mask)
    ref = decode(np.where(mask > 0, 255, 0).astype(np.uint8), haf[..., None], vaf)
    assert np.array_equal(decode(mask > 0, haf, vaf), ref)
    assert np.unique(ref[ref > 0]).tolist() == [1, 2]


def test_more_than_255_lanes_is_an_error():
    bw = np.zeros((1, 2 * 256 * 7), np.uint8)
    bw[0, ::7] = 255
    with pytest.raises(ValueError, match="do not fit the uint8"):
        decode(bw, np.zeros(bw.shape, np.float32), np.zeros(bw.shape + (2,), np.float32))


@pytest.mark.parametrize(
    ("fg", "haf", "vaf", "match"),
    [
        (np.zeros((4, 5), np.uint8), np.zeros((4, 6)), np.zeros((4, 5, 2)), "haf must have shape"),
        (np.zeros((4, 5), np.uint8), np.zeros((4, 5)), np.zeros((4, 5, 3)), "vaf must have shape"),
        (np.zeros(5, np.uint8), np.zeros(5), np.zeros((5, 2)), "fg must have shape"),
        (np.zeros((4, 5), np.complex64), np.zeros((4, 5)), np.zeros((4, 5, 2)), "real-valued"),
        ([[0]], np.zeros((1, 1)), np.zeros((1, 1, 2)), "numpy array"),
        (np.zeros((4, 5, 1), np.uint8), np.zeros((4, 5, 1)), np.zeros((4, 5, 2)), "looks like"),
    ],
)
def test_bad_input_is_a_value_error(fg, haf, vaf, match):
    with pytest.raises(ValueError, match=match):
        decode(fg, haf, vaf)


def test_bad_thresholds():
    z = np.zeros((3, 3), np.uint8)
    with pytest.raises(ValueError, match="err_thresh"):
        decode(z, np.zeros((3, 3)), np.zeros((3, 3, 2)), err_thresh=float("nan"))


# --------------------------------------------------------------------------------------------------------------
# the numba kernel (lanebench/_decode_jit.py) against the vectorised NumPy path: exact labels


def _wild_fields(rng, h, w):
    """Dense random foreground (many clusters and lanes), random HAF signs, noisy VAF with exact zeros, NaN and
    underflowing vectors, and sometimes a band wider than 128 px (pairwise sums above NumPy's block size)."""
    bw = np.where(rng.random((h, w)) < rng.uniform(0.01, 0.2), 255, 0).astype(np.uint8)
    haf = rng.normal(0, 1, (h, w, 1)).astype(np.float32)
    vaf = rng.normal(0, 1, (h, w, 2)).astype(np.float32)
    if rng.random() < 0.5:
        lo = int(rng.integers(0, w // 4))
        bw[:, lo:lo + 140] = 255
        haf[:, lo:lo + 140] = 1
        vaf[:, lo:lo + 140] = (0, -1)
    vaf[rng.random((h, w)) < 0.05] = 0
    if rng.random() < 0.5:
        haf[rng.random((h, w)) < 0.03] = np.nan
        vaf[rng.random((h, w)) < 0.02] = np.nan
        vaf[rng.random((h, w)) < 0.02] = np.float32(1e-30)
    return bw, haf, vaf


def _both(fn, *args, **kw):
    try:
        return fn(*args, **kw)
    except ValueError as exc:
        return str(exc)


@pytest.mark.parametrize("compat", [True, False])
def test_jit_equals_numpy_path_on_random_fields(compat):
    """Single frames and stacks (the NumPy path's lockstep branch too) of wild and lane-like fields, float32 and
    float64 HAF, 72 x 208 and 160 px wide: the compiled kernel gives the NumPy path's labels (or its error)."""
    rng = np.random.default_rng(99 + compat)
    frames = [_wild_fields(rng, 72, int(rng.choice([208, 160]))) for _ in range(24)]
    frames += [_random_fields(rng) for _ in range(24)]
    for i, (bw, haf, vaf) in enumerate(frames):
        for hf in (haf, haf.astype(np.float64)):
            got = _both(decode, bw, hf, vaf, compat=compat)
            want = _both(decode_numpy, bw, hf, vaf, compat=compat)
            assert type(got) is type(want), f"frame {i}: {got!r} vs {want!r}"
            if isinstance(want, str):
                assert got == want
            else:
                assert got.dtype == want.dtype == np.uint8
                assert np.array_equal(got, want), f"frame {i}: {(got != want).sum()} pixels differ"
    shape_groups: dict[tuple[int, ...], list[int]] = {}
    for i, f in enumerate(frames):
        shape_groups.setdefault(f[0].shape, []).append(i)
    for idx in shape_groups.values():
        stack = [np.stack([frames[i][j] for i in idx]) for j in range(3)]
        got = _both(decode, *stack, compat=compat)
        want = _both(decode_numpy, *stack, compat=compat)
        if isinstance(want, str):
            assert got == want
        else:
            assert np.array_equal(got, want)


def test_jit_pairwise_sum_is_numpy_mean_bit_for_bit():
    from lanebench._decode_jit import pairwise_sum

    rng = np.random.default_rng(8)
    for n in [*range(1, 300), 511, 512, 1000, 1031, 4097]:
        v = rng.random(n) * 10.0 ** rng.integers(-4, 7, n)
        assert pairwise_sum(v, n) / n == np.mean(v), n


def test_numba_is_imported_only_when_decoding():
    import subprocess
    import sys

    code = ("import sys, numpy as np, lanebench, lanebench.decode as d; a = 'numba' in sys.modules; "
            "d.decode(np.zeros((2, 3), np.uint8), np.zeros((2, 3)), np.zeros((2, 3, 2))); "
            "print(a, 'numba' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert r.stdout.split() == ["False", "True"]


def test_without_numba_the_numpy_path_decodes(monkeypatch):
    import sys

    import lanebench
    import lanebench.decode as d

    bw, haf, vaf = _random_fields(np.random.default_rng(5))
    want = decode(bw, haf, vaf)
    assert want.max() > 0
    calls = []

    def spy(*args):
        calls.append(1)
        return numpy_path(*args)

    numpy_path = d._decode_numpy
    monkeypatch.setattr(d, "_decode_numpy", spy)
    monkeypatch.delitem(sys.modules, "lanebench._decode_jit", raising=False)
    monkeypatch.delattr(lanebench, "_decode_jit", raising=False)
    monkeypatch.setitem(sys.modules, "numba", None)  # import numba -> ModuleNotFoundError
    assert np.array_equal(decode(bw, haf, vaf), want)
    assert calls == [1]


def test_kernel_has_two_specialisations_only():
    """Read-only, strided, big-endian, float16 and integer inputs are normalised before the kernel: it is
    compiled (and cached) for float32 and float64 HAF only, and decodes all of them like the NumPy path."""
    from lanebench import _decode_jit

    bw, haf, vaf = _random_fields(np.random.default_rng(11))
    ro = [a.copy() for a in (bw, haf, vaf)]
    for a in ro:
        a.flags.writeable = False
    variants = [ro, (bw > 128, haf[..., 0], vaf.astype(">f8")), (bw.astype(np.float32), haf.astype(np.float16), vaf),
                (np.asfortranarray(bw), np.sign(np.nan_to_num(haf)).astype(np.int8), vaf[::1, ::1].astype(np.float64))]
    for args in variants:
        assert np.array_equal(decode(*args), decode_numpy(*args))
    sigs = _decode_jit.decode_stack.signatures
    assert 1 <= len(sigs) <= 2
    assert all(t.layout == "C" and t.mutable for sig in sigs for t in (sig[0], sig[1], sig[2], sig[5]))
