"""lanebench.affinity: bit-equal to the original generateAFs on the golden fixtures."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from lanebench.affinity import affinity_fields

LANEAF_FIXTURES = Path(__file__).resolve().parents[1].parent / "shared" / "fixtures" / "laneaf"


def _cases(folder: str) -> list[str]:
    index = LANEAF_FIXTURES / folder / "index.json"
    if not index.is_file():
        return ["<fixtures absent>"]
    return [c["name"] for c in json.loads(index.read_text())["cases"]]


@pytest.mark.fixtures
@pytest.mark.parametrize("name", _cases("affinity"))
def test_golden_affinity_fields(shared_fixtures, name):
    """HAF and VAF equal the original exactly (the float32 recipe: no tolerance)."""
    z = np.load(shared_fixtures / "laneaf" / "affinity" / f"{name}.npz")
    haf, vaf = affinity_fields(z["mask"])
    assert haf.dtype == vaf.dtype == np.float32
    assert haf.shape == z["mask"].shape and vaf.shape == z["mask"].shape + (2,)
    assert not z["haf"][..., 1].any()  # the original's second HAF channel, dropped here
    assert np.array_equal(haf.astype(np.float64), z["haf"][..., 0])
    assert np.array_equal(vaf.astype(np.float64), z["vaf"])


@pytest.mark.fixtures
def test_float32_recipe_matters(shared_fixtures):
    """Some fixtures differ from a float64 computation (up to 9.4e-8): exact equality above is not luck."""
    cases = json.loads((shared_fixtures / "laneaf" / "affinity" / "index.json").read_text())["cases"]
    assert max(c["max_abs_diff_vs_float64_vaf"] for c in cases) > 1e-8


@pytest.mark.fixtures
@pytest.mark.parametrize("name", _cases("tusimple_labels"))
def test_golden_tusimple_getitem_fields(shared_fixtures, name):
    """On the TuSimple label path output, the fields equal generateAFs and the dataset's float32 `af` tensor."""
    z = np.load(shared_fixtures / "laneaf" / "tusimple_labels" / f"{name}.npz")
    seg = z["seg"][0]
    haf, vaf = affinity_fields(seg.astype(np.uint8))
    assert np.array_equal(haf.astype(np.float64), z["haf"][..., 0])
    assert np.array_equal(vaf.astype(np.float64), z["vaf"])
    af = np.concatenate([vaf, haf[..., None]], axis=2).transpose(2, 0, 1)  # concat(VAF, HAF[..., :1])
    assert np.array_equal(af, z["af"])
    assert np.array_equal(affinity_fields(seg)[1], vaf)  # int64 input (seg_wo_ignore.astype(np.long))


def test_semantics_on_a_small_mask():
    m = np.zeros((6, 8), np.uint8)
    m[5, 1:4] = 1          # bottom row of lane 1
    m[2, 4:6] = 1          # rows 3-4 empty: bridged
    m[5, 6] = 2            # a 1-px row
    m[4, 6] = 2
    m[1, 0] = 1            # top row of lane 1, and a second segment in row 2 pointing at the common mean:
    m[2, 0] = 1
    haf, vaf = affinity_fields(m)
    assert haf[5].tolist() == [0, 1, 0, -1, 0, 0, 0, 0]
    # row 2 of lane 1 has columns 0, 4, 5 -> mean 3: all three point at it
    assert haf[2].tolist() == [1, 0, 0, 0, -1, -1, 0, 0]
    assert haf[5, 6] == 0 and haf[4, 6] == 0
    # VAF of the bottom row points to the mean of row 2 (3.0), bridging rows 3-4
    for c in (1, 2, 3):
        v = np.array([3.0 - c, 2 - 5], np.float32)
        assert vaf[5, c].tolist() == (v / np.sqrt(v[0] * v[0] + v[1] * v[1])).tolist()
    assert vaf[1, 0].tolist() == [0.0, 0.0]  # top row of lane 1
    assert vaf[4, 6].tolist() == [0.0, 0.0]  # top row of lane 2
    assert vaf[5, 6].tolist() == [0.0, -1.0]
    assert not haf[m == 0].any() and not vaf[m == 0].any()


def test_unit_vectors_and_top_rows_on_random_masks():
    rng = np.random.default_rng(3)
    for _ in range(20):
        m = rng.integers(0, 4, (30, 40)).astype(np.uint8) * (rng.random((30, 40)) < 0.2)
        haf, vaf = affinity_fields(m)
        norm = np.linalg.norm(vaf, axis=2)
        for lane in range(1, 4):
            rows = np.flatnonzero((m == lane).any(axis=1))
            if not len(rows):
                continue
            top = rows[0]
            assert not vaf[top][m[top] == lane].any()
            below = (m == lane) & (np.arange(30)[:, None] > top)
            assert np.allclose(norm[below], 1, atol=1e-6)
            assert (vaf[..., 1][below] < 0).all()  # always points up
        assert set(np.unique(haf).tolist()) <= {-1.0, 0.0, 1.0}


def test_ignore_value_is_background():
    m = np.zeros((5, 5), np.uint8)
    m[:, 2] = 1
    m[2:4, 3] = 255
    haf, vaf = affinity_fields(m)
    ref_haf, ref_vaf = affinity_fields(np.where(m == 255, 0, m).astype(np.uint8))
    assert np.array_equal(haf, ref_haf) and np.array_equal(vaf, ref_vaf)
    assert vaf[3, 3].tolist() == [0.0, 0.0]
    _, vaf_n = affinity_fields(m, ignore=None)  # 255 is a lane id like any other
    assert vaf_n[3, 3].tolist() == [0.0, -1.0]


def test_empty_mask():
    haf, vaf = affinity_fields(np.zeros((72, 208), np.uint8))
    assert not haf.any() and not vaf.any() and vaf.shape == (72, 208, 2)


@pytest.mark.parametrize(
    ("mask", "match"),
    [
        (np.zeros((4, 4), np.float32), "expected an integer array"),
        (np.zeros((4, 4), bool), "expected an integer array"),
        (np.zeros((4, 4, 1), np.uint8), "expected a non-empty 2-D array"),
        (np.zeros((0, 4), np.uint8), "expected a non-empty 2-D array"),
        (np.full((4, 4), -1, np.int64), "lane ids must be >= 0"),
        ([[1, 0]], "expected a numpy array"),
    ],
)
def test_bad_mask_is_a_value_error(mask, match):
    with pytest.raises(ValueError, match=match):
        affinity_fields(mask)
