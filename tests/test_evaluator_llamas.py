"""LLAMAS lane F1: every official case (three implementations), the raster against the original's drawing,
one test per quirk, hypothesis."""

from __future__ import annotations

import json
import random
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.interpolate import splev, splprep

from lanebench.converters import llamas as conv
from lanebench.errors import LaneFormatError, OfficialToolError
from lanebench.evaluators import llamas as ev
from lanebench.evaluators import llamas_f1 as f1
from lanebench.evaluators.llamas_regression import label_lane_values
from lanebench.frame import Frame

TOL = 1e-12
FIXTURES = Path(__file__).resolve().parents[2] / "shared" / "fixtures"
EXPECTED = FIXTURES / "official" / "expected" / "llamas"
F1_CASES = sorted(p.stem for p in (EXPECTED / "f1").glob("*.json")) or ["<fixtures absent>"]
SPECIAL_CASES = sorted(p.stem for p in (EXPECTED / "f1_special").glob("*.json")) or ["<fixtures absent>"]
UNOFFICIAL_CASES = sorted(p.stem for p in (EXPECTED / "f1_unofficial").glob("*.json")) or ["<fixtures absent>"]
MULTI_CASES = sorted(p.stem for p in (EXPECTED.parent / "llamas_multi_iou").glob("*.json")) or ["<fixtures absent>"]


def _expected(shared: Path, *parts: str) -> dict:
    path = shared.joinpath("official", "expected", *parts)
    if not path.is_file():
        pytest.skip(f"no expected output {path}")
    return json.loads(path.read_text())


def _labels(shared: Path) -> Path:
    return shared / "official" / "cases" / "llamas" / "labels" / "valid"


def _check(result: f1.F1Result, expected: dict, iou: float = 0.5) -> None:
    c = result.counts(iou)
    assert (c.tp, c.fp, c.fn) == (expected["TP"], expected["FP"], expected["FN"])
    for got, name in ((c.precision, "Precision"), (c.recall, "Recall"), (c.f1, "F1")):
        assert abs(got - expected[name]) <= TOL, (name, got, expected[name])


def _check_error(exc: OfficialToolError, expected: dict) -> None:
    assert expected["error"].startswith(exc.original), (exc.original, expected["error"])


@pytest.fixture(scope="module")
def gt_frames(shared_fixtures) -> list[Frame]:
    return list(conv.read_dataset(_labels(shared_fixtures)))


# ---------------------------------------------------------------------------------------------------------------
# official cases


@pytest.mark.parametrize("name", F1_CASES)
def test_official_case_files(shared_fixtures, name):
    # culane_metric/evaluate.py on cases/llamas/labels/valid, through the file runner
    d = _expected(shared_fixtures, "llamas", "f1", f"{name}.json")
    expected = d["result"]["official"]
    if "error" in expected:
        with pytest.raises(OfficialToolError) as err:
            f1.evaluate_files(_labels(shared_fixtures), shared_fixtures / "official" / d["pred"])
        _check_error(err.value, expected)
        return
    result = f1.evaluate_files(_labels(shared_fixtures), shared_fixtures / "official" / d["pred"])
    _check(result, expected)
    assert result.duplicates_removed == expected["n_warnings"]  # one warnings.warn per removed point there


@pytest.mark.parametrize("name", F1_CASES)
def test_laneatt_case_frames(shared_fixtures, gt_frames, name):
    # LaneATT utils/llamas_metric.py, through the pure API on frames
    d = _expected(shared_fixtures, "llamas", "f1", f"{name}.json")
    expected = d["result"]["laneatt"]
    pred_dir = shared_fixtures / "official" / d["pred"]
    if not pred_dir.is_dir():
        assert "FileNotFoundError" in expected["error"]
        with pytest.raises(OfficialToolError) as err:
            f1.evaluate(gt_frames, [], impl="laneatt")
        _check_error(err.value, expected)
        return
    preds = list(conv.read_predictions(pred_dir))
    if "error" in expected:
        with pytest.raises(OfficialToolError) as err:
            f1.evaluate(gt_frames, preds, impl="laneatt")
        _check_error(err.value, expected)
        return
    _check(f1.evaluate(gt_frames, preds, impl="laneatt"), expected)


@pytest.mark.parametrize("name", SPECIAL_CASES)
@pytest.mark.parametrize("impl", ["official", "laneatt"])
def test_special_case(shared_fixtures, name, impl):
    d = _expected(shared_fixtures, "llamas", "f1_special", f"{name}.json")
    expected = d["result"][impl]
    case = name.split("__")[0]
    labels = shared_fixtures / "official" / "cases" / "llamas" / "labels_special" / case / "valid"
    pred = shared_fixtures / "official" / d["pred"]
    if "error" in expected:
        with pytest.raises(OfficialToolError) as err:
            f1.evaluate_files(labels, pred, impl=impl)
        _check_error(err.value, expected)
    else:
        _check(f1.evaluate_files(labels, pred, impl=impl), expected)


@pytest.mark.parametrize("name", UNOFFICIAL_CASES)
def test_unofficial_shapely_case(shared_fixtures, name):
    # the original's --unofficial: shapely buffers (LaneATT's copy of that path fails with a NameError)
    d = _expected(shared_fixtures, "llamas", "f1_unofficial", f"{name}.json")
    result = f1.evaluate_files(_labels(shared_fixtures), shared_fixtures / "official" / d["pred"], impl="continuous")
    _check(result, d["result"]["official"])
    assert d["result"]["laneatt"]["error"].startswith("NameError")


@pytest.mark.parametrize("name", MULTI_CASES)
def test_several_thresholds_in_one_pass(shared_fixtures, name):
    d = _expected(shared_fixtures, "llamas_multi_iou", f"{name}.json")
    thresholds = [float(t) for t in d["thresholds"]]
    first = d["results"][d["thresholds"][0]]["official"]
    if "error" in first:
        with pytest.raises(OfficialToolError):
            f1.evaluate_files(_labels(shared_fixtures), shared_fixtures / "official" / d["pred"],
                              iou_thresholds=thresholds)
        return
    result = f1.evaluate_files(_labels(shared_fixtures), shared_fixtures / "official" / d["pred"],
                               iou_thresholds=thresholds)
    for key, t in zip(d["thresholds"], thresholds, strict=True):
        _check(result, d["results"][key]["official"], iou=t)


# ---------------------------------------------------------------------------------------------------------------
# the raster IoU against the original's drawing (cv2.line per segment on the full image)


def _original_mask(lane: np.ndarray) -> np.ndarray:
    img = np.zeros((717, 1276), dtype=np.uint8)
    with np.errstate(invalid="ignore", over="ignore"):
        pts = lane.astype(np.int32)
    for p1, p2 in zip(pts[:-1], pts[1:], strict=True):
        cv2.line(img, (int(p1[0]), int(p1[1])), (int(p2[0]), int(p2[1])), color=(1,), thickness=30)
    return img > 0


def _original_ious(pred: list[np.ndarray], gt: list[np.ndarray]) -> np.ndarray:
    pm = [_original_mask(p) for p in pred]
    gm = [_original_mask(g) for g in gt]
    out = np.zeros((len(pm), len(gm)))
    for i, a in enumerate(pm):
        for j, b in enumerate(gm):
            out[i, j] = (a & b).sum() / (a | b).sum()
    return out


def _random_gt(rng: np.random.Generator) -> np.ndarray:
    top = int(rng.integers(300, 700))
    rows = np.arange(top, 717)
    x = rng.uniform(-20, 1300) + np.cumsum(rng.normal(rng.uniform(-3, 3), 0.5, rows.size))
    keep = x >= 0
    return np.stack([x[keep], rows[keep].astype(float)], axis=1)


def _random_pred(rng: np.random.Generator) -> np.ndarray:
    kind = rng.integers(0, 4)
    t = np.linspace(0, 1, int(rng.integers(2, 8)))
    x0, x1 = rng.uniform(-400, 1700, size=2)
    y0, y1 = rng.uniform(250, 760), rng.uniform(-50, 760)
    pts = np.stack([x0 + (x1 - x0) * t + rng.normal(0, 20, t.size), y0 + (y1 - y0) * t], axis=1)
    if kind == 0:
        pts *= rng.choice([1.0, 30.0, 1e6])  # far outside, and beyond the int32 range after scaling
    return f1.interpolate_lane(f1.remove_consecutive_duplicates(pts)[0])


def test_raster_iou_equals_the_original_drawing():
    rng = np.random.default_rng(12)
    checked = 0
    for _ in range(40):
        gt = [_random_gt(rng) for _ in range(int(rng.integers(1, 4)))]
        gt = [g for g in gt if len(g) >= 2]
        pred = [_random_pred(rng) for _ in range(int(rng.integers(1, 4)))]
        try:
            expected = _original_ious(pred, gt)
        except ZeroDivisionError:
            continue
        if not np.isfinite(expected).all():
            with pytest.raises(OfficialToolError):
                f1.raster_ious(pred, gt)
            continue
        assert f1.raster_ious(pred, gt).tolist() == expected.tolist()
        checked += 1
    assert checked >= 30


def _table_mask(table, q: int) -> np.ndarray:
    """Row ``q`` of a RasterTable as a full-image mask."""
    out = np.zeros((717, 1276), dtype=bool)
    for k in range(int(table.nrows[q])):
        y = int(table.y0[q]) + k
        if table.kind[q] == 0:
            spans = [int(table.off[q]) + k]
        else:
            spans = range(int(table.row_start[table.off[q] + k]), int(table.row_start[table.off[q] + k + 1]))
        for s in spans:
            out[y, int(table.lo[s]) : int(table.hi[s]) + 1] = True
    return out


def test_mask_table_draws_the_installed_cv2s_pixels():
    """llamas_raster.mask_table (the numba emulation of cv::line for lanes inside the image, cv2 where a lane
    leaves it and the two differ) gives, lane by lane, the mask cv2.line draws segment by segment: ground-truth
    like lanes, zig-zags inside and across the border, lanes far outside and beyond int32, one repeated point."""
    pytest.importorskip("numba")
    from lanebench.evaluators.culane_raster import Rasteriser, far_vertices
    from lanebench.evaluators.llamas_raster import mask_table

    rng = np.random.default_rng(21)
    lanes = []
    for t in range(150):
        n = int(rng.integers(1, 40))
        kind = t % 6
        if kind == 0:
            lanes.append(_random_gt(rng))
            continue
        if kind == 1:
            xs, ys = rng.uniform(0, 1275, n), rng.uniform(0, 716, n)
        elif kind == 2:
            xs, ys = rng.uniform(-60, 1340, n), rng.uniform(-60, 780, n)
        elif kind == 3:
            xs, ys = np.full(n, rng.uniform(-20, 1290)), np.full(n, rng.uniform(-20, 730))
        elif kind == 4:
            xs, ys = rng.uniform(-3e9, 3e9, n), rng.uniform(-1e5, 1e5, n)
        else:
            lanes.append(_random_pred(rng))
            continue
        lanes.append(np.stack([xs, ys], axis=1))
    ints = [f1._int32_points(lane) for lane in lanes]
    table, row = mask_table(np.concatenate(ints), np.array([len(a) for a in ints]), Rasteriser((717, 1276), 30))
    for lane, q in zip(lanes, row.tolist(), strict=True):
        expected = _original_mask(lane) if len(lane) >= 2 else np.zeros((717, 1276), bool)
        assert table.area[q] == expected.sum()
        assert np.array_equal(_table_mask(table, q), expected)
    # lanes that cv2 drew although the emulation drew them too (they cross the border and the two differed):
    # the installed cv2 decides there; with OpenCV 4.6 itself there would be none
    short_or_far = [len(a) < 2 or far_vertices(a.astype(np.int64), (717, 1276)).any() for a in ints]
    emulated = len(lanes) - sum(short_or_far)
    differed = sum(q >= emulated for q, sf in zip(row.tolist(), short_or_far, strict=True) if not sf)
    assert differed > 0 or cv2.__version__.startswith("4.6.")


def test_batched_scoring_equals_the_per_image_cv2_path(monkeypatch):
    """The scorer's batched path (all images' masks in one table, numba) and its path without numba
    (LANEBENCH_JIT=0: cv2 mask by mask) give the same IoU values and matches, image by image, and the same first
    error (a 0/0 IoU) at the same image."""
    pytest.importorskip("numba")
    rng = np.random.default_rng(8)
    items = []
    for k in range(60):
        gt = [g for g in (_random_gt(rng) for _ in range(int(rng.integers(0, 4)))) if len(g) >= 2]
        pred = [np.cumsum(rng.normal(0, 30, (int(rng.integers(1, 8)), 2)), axis=0) + rng.uniform(0, 900, 2)
                for _ in range(int(rng.integers(0, 4)))]
        items.append((f"im{k}", gt, [], pred, f"im{k}.lines.txt"))
    runs = []
    for jit in ("1", "0"):
        monkeypatch.setenv("LANEBENCH_JIT", jit)
        runs.append(f1._score_items(items, (0.3, 0.5), 30, "official"))
    assert runs[0] == runs[1] and len(runs[0][0]) == len(items) and runs[0][1] is None
    assert sum(len(s.matches) for s in runs[0][0]) > 40
    far = np.array([[-5000.0, -5000.0], [-4000.0, -4900.0]])  # both lanes off the image: 0/0 at image 7
    bad = items[:7] + [("im7", [far], [], [far], "im7.lines.txt")] + items[8:]
    errs = []
    for jit in ("1", "0"):
        monkeypatch.setenv("LANEBENCH_JIT", jit)
        scores, err = f1._score_items(bad, (0.5,), 30, "official")
        errs.append((len(scores), err[0], err[1].original, err[1].path))
    assert errs[0] == errs[1] == (7, 7, "ValueError", "im7.lines.txt")


def test_labels_lane_values_derive_together_as_file_by_file(shared_fixtures, tmp_path):
    """llamas_regression.labels_lane_values (the lanes of many labels derived in one vectorised call) gives each
    file's label_lane_values (the same derivation of that file alone), and where a file cannot be derived, stops
    at the first such file with its error, as the file-by-file derivation does -- also when the failing lane comes
    late among the files and a later file is bad too.  (The runners' batches of 256: the file-runner test below.)"""
    from lanebench.evaluators.llamas_regression import labels_lane_values

    labels = sorted(_labels(shared_fixtures).rglob("*.json"))
    paths = [str(p) for p in labels] * 3
    values, err = labels_lane_values(paths)
    assert err is None and len(values) == len(paths)
    assert all(np.array_equal(v, label_lane_values(p)) for v, p in zip(values, paths, strict=True))
    record = json.loads(labels[0].read_text())
    for marker in record["lanes"][-1]["markers"]:  # no marker with both an x and a y change: ValueError
        marker["pixel_end"]["x"] = marker["pixel_start"]["x"]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(record))
    broken = tmp_path / "broken.json"
    broken.write_text("{")
    mixed = paths[:21] + [str(bad)] + paths[:5] + [str(broken)]
    with pytest.raises(OfficialToolError) as one:
        label_lane_values(bad)
    values, err = labels_lane_values(mixed)
    assert len(values) == 21 and err[0] == 21 and str(err[1]) == str(one.value)
    assert err[1].original == one.value.original == "ValueError"
    values, err = labels_lane_values(mixed[:21] + mixed[22:])  # the broken file alone: its parse error
    assert len(values) == 26 and err[0] == 26 and isinstance(err[1], LaneFormatError)


def test_batched_lane_values_are_the_files_values_in_batches_up_to_the_first_error(shared_fixtures, tmp_path,
                                                                                   monkeypatch):
    """llamas_regression.batched_lane_values (both LLAMAS file runners' loop): LABEL_BATCH files at a time, their
    offsets, the same values as one call over all the files, and no batch after the one that fails."""
    from lanebench.evaluators import llamas_regression as reg

    monkeypatch.setattr(reg, "LABEL_BATCH", 10)
    paths = [str(p) for p in sorted(_labels(shared_fixtures).rglob("*.json"))] * 2
    batches = list(reg.batched_lane_values(paths))
    assert [a for a, _, _ in batches] == list(range(0, len(paths), 10)) and all(e is None for *_, e in batches)
    whole, _ = reg.labels_lane_values(paths)
    got = [v for _, values, _ in batches for v in values]
    assert len(got) == len(whole) and all(np.array_equal(a, b) for a, b in zip(got, whole, strict=True))
    broken = tmp_path / "broken.json"
    broken.write_text("{")
    batches = list(reg.batched_lane_values(paths[:13] + [str(broken)] + paths))
    assert [(a, len(v), e and e[0]) for a, v, e in batches] == [(0, 10, None), (10, 3, 3)]
    assert isinstance(batches[-1][2][1], LaneFormatError)


def test_a_one_pixel_lane_width_is_drawn_by_cv2():
    """--width 1 (the CLI accepts it, as the original's cv2.line does): the emulation draws thick lines only, so
    1 px lanes are cv2's, mask by mask; the IoU is the original drawing's."""
    rng = np.random.default_rng(31)
    gt = [g for g in (_random_gt(rng) for _ in range(3)) if len(g) >= 2]
    pred = [f1.interpolate_lane(g[::7] + [1.0, 0.0]) for g in gt]

    def mask(lane: np.ndarray) -> np.ndarray:
        img = np.zeros((717, 1276), np.uint8)
        pts = lane.astype(np.int32)
        for p1, p2 in zip(pts[:-1], pts[1:], strict=True):
            cv2.line(img, (int(p1[0]), int(p1[1])), (int(p2[0]), int(p2[1])), color=(1,), thickness=1)
        return img > 0

    expected = np.array([[(mask(a) & mask(b)).sum() / (mask(a) | mask(b)).sum() for b in gt] for a in pred])
    assert f1.raster_ious(pred, gt, width=1).tolist() == expected.tolist()
    assert f1.score_image(gt, [g[::7] for g in gt], width=1).n_gt == len(gt)


def _upper_only_label(shared: Path, out: Path) -> Path:
    """A fixture label whose last lane lies above row 300 only (markers near the camera with z < 0: no
    extension to the bottom): the official add_ys asserts on it."""
    record = json.loads(sorted(_labels(shared).rglob("*.json"))[0].read_text())
    for k, m in enumerate(record["lanes"][-1]["markers"]):
        m["pixel_start"] = {"x": str(500 + 3 * k), "y": str(250 - 12 * k)}
        m["pixel_end"] = {"x": str(505 + 3 * k), "y": str(240 - 12 * k)}
        m["world_start"]["z"], m["world_end"]["z"] = "-1.0", "-0.5"
    out.write_text(json.dumps(record))
    return out


def test_an_earlier_labels_official_error_comes_before_a_later_files_os_error(shared_fixtures, tmp_path):
    """The labels are read in order, as the original reads them: an upper-only label (AssertionError in the
    original) before a file that cannot be read at all (a symlink loop: OSError) is the error reported; the loop
    alone raises its OSError as it is."""
    upper = _upper_only_label(shared_fixtures, tmp_path / "upper.json")
    loop = tmp_path / "loop.json"
    loop.symlink_to(loop)
    pred = tmp_path / "pred"
    parts, err = f1._file_chunk([str(upper), str(loop)], str(pred), (0.5,), 30, "official")
    assert parts == [] and err[:2] == (0, 0) and err[2].original == "AssertionError"
    with pytest.raises(OSError):
        f1._file_chunk([str(loop), str(upper)], str(pred), (0.5,), 30, "official")


def test_label_errors_past_the_first_batch_of_256_keep_their_index(shared_fixtures, tmp_path):
    """The file runner derives 256 labels at a time: a bad label in a later batch is reported at its own index
    in the chunk (an upper-only lane's AssertionError, a broken JSON file's LaneFormatError)."""
    from lanebench.evaluators.llamas_regression import labels_lane_values

    good = []
    for p in sorted(_labels(shared_fixtures).rglob("*.json")):  # (some fixture labels are the error cases)
        values, err = labels_lane_values([str(p)])
        try:
            if err is None and f1.gt_polylines_from_values(values[0]) is not None:
                good.append(str(p))
        except OfficialToolError:
            pass
    labels = good * (320 // len(good) + 1)
    upper = str(_upper_only_label(shared_fixtures, tmp_path / "upper.json"))
    broken = tmp_path / "broken.json"
    broken.write_text("{")
    for bad, where in ((upper, 280), (str(broken), 300), (upper, 256)):
        chunk = labels[:where] + [bad] + labels[:3]
        _, err = f1._file_chunk(chunk, str(tmp_path / "pred"), (0.5,), 30, "official")
        assert err[:2] == (0, where) and str(err[2]).startswith(bad)


def test_an_earlier_images_zero_by_zero_iou_comes_before_a_later_images_bad_lanes():
    """Images are scored in order: a 0/0 IoU (both lanes off the image: ValueError in linear_sum_assignment) in
    image 0 is reported although image 1's prediction is not even an array of points; image 1 alone raises."""
    far = np.array([[-5000.0, -5000.0], [-4000.0, -4900.0]])
    ragged = [[[1.0, 2.0], [3.0]]]
    items = [("a", [far], [], [far], "a.lines.txt"), ("b", [far], [], ragged, "b.lines.txt")]
    scores, err = f1._score_items(items, (0.5,), 30, "official")
    assert scores == [] and err[0] == 0 and err[1].original == "ValueError"
    with pytest.raises(ValueError):
        f1._score_items(items[1:], (0.5,), 30, "official")


def test_spline_is_scipy_splprep_with_50_samples_in_total():
    pts = np.array([[10.0, 700.0], [40.0, 600.0], [55.0, 500.0], [60.0, 400.0], [62.0, 350.0]])
    tck, _ = splprep([pts[:, 0].tolist(), pts[:, 1].tolist()], s=0, t=50, k=3)
    expected = np.array(splev(np.linspace(0.0, 1.0, 50), tck)).T
    got = f1.interpolate_lane(pts)
    assert got.shape == (50, 2) and got.tolist() == expected.tolist()
    assert f1.interpolate_lane(pts[:2]).shape == (50, 2)  # k = min(3, n - 1) = 1
    rng = np.random.default_rng(4)  # the direct FITPACK calls equal the public functions, bit for bit
    for _ in range(200):
        m = int(rng.integers(2, 40))
        pts = np.cumsum(rng.normal(0, 25, (m, 2)), axis=0)
        tck, _ = splprep([pts[:, 0].tolist(), pts[:, 1].tolist()], s=0, t=50, k=min(3, m - 1))
        assert f1.interpolate_lane(pts).tolist() == np.array(splev(np.linspace(0.0, 1.0, 50), tck)).T.tolist()


# ---------------------------------------------------------------------------------------------------------------
# quirks kept on purpose


def _one(shared: Path, case: str, index: int = 0) -> tuple[list[np.ndarray], list[np.ndarray]]:
    labels = sorted(_labels(shared).rglob("*.json"))
    gt, _ = f1.gt_polylines_from_values(label_lane_values(labels[index]), path=str(labels[index]))
    pred = conv.read_lines_txt(f1.prediction_path(shared / "official" / "cases" / "llamas" / "pred" / case,
                                                  labels[index]))
    return gt, pred


def test_duplicate_points_are_removed_and_counted_not_warned(shared_fixtures):
    # the 2022 fix: remove_consecutive_duplicates warns once per point; lanebench counts (warnings are errors here)
    gt, pred = _one(shared_fixtures, "dup_consecutive_points")
    im = f1.score_image(gt, pred)
    assert im.duplicates_removed > 0 and im.tp == (len(gt),)
    with pytest.raises(OfficialToolError) as err:  # LaneATT's copy has no such step: splprep fails
        f1.score_image(gt, pred, impl="laneatt")
    assert err.value.original == "ValueError" and "Invalid inputs" in err.value.reason


def test_one_point_lanes_are_ignored_not_false_positives():
    gt = [np.array([[500.0, 400.0 + k] for k in range(300)])]
    im = f1.score_image(gt, [np.array([[500.0, 500.0]]), np.empty((0, 2))])
    assert (im.n_pred, im.short_pred_lanes, im.counts(0)) == (0, 2, f1.F1Counts(0, 0, 1))


def test_a_lane_left_with_one_point_after_duplicate_removal_cannot_be_scored():
    gt = [np.array([[500.0, 400.0 + k] for k in range(300)])]
    with pytest.raises(OfficialToolError) as err:
        f1.score_image(gt, [np.array([[500.0, 500.0], [500.0, 500.0]])])
    assert err.value.original == "TypeError"  # splprep: 1 <= k = 0 <= 5 must hold
    # ... but only when there is ground truth: without it culane_metric returns before the spline
    assert f1.score_image([], [np.array([[500.0, 500.0], [500.0, 500.0]])]).counts(0) == f1.F1Counts(0, 1, 0)


def test_missing_prediction_is_an_error_not_zero_lanes(gt_frames):
    preds = [Frame(f.image_path, f.image_size, []) for f in gt_frames[1:]]
    with pytest.raises(OfficialToolError) as err:
        f1.evaluate(gt_frames, preds)
    assert err.value.original == "FileNotFoundError" and conv.frame_key(gt_frames[0]) in err.value.reason


def test_ground_truth_is_rows_300_to_716_with_x_at_least_0():
    values = np.full((4, 717), -1.0)
    values[1, 100:717] = np.linspace(-50, 600, 617)
    lanes, ids = f1.gt_polylines_from_values(values)
    assert ids == ["l0"]
    assert lanes[0][0, 1] >= 300 and (lanes[0][:, 0] >= 0).all() and lanes[0][-1, 1] == 716
    values[2, 120:140] = 300.0  # more than one valid row, but none below row 300: add_ys asserts
    with pytest.raises(OfficialToolError) as err:
        f1.gt_polylines_from_values(values)
    assert err.value.original == "AssertionError"
    values[2] = -1.0
    values[3, 500] = 10.0  # a single valid row: the lane is ignored
    assert f1.gt_polylines_from_values(values)[1] == ["l0"]


def test_true_positive_needs_iou_strictly_above_the_threshold(shared_fixtures):
    gt, pred = _one(shared_fixtures, "mixed")
    im = f1.score_image(gt, pred)
    iou = max(v for _, _, v in im.matches)
    below = float(np.nextafter(iou, 0))
    strict = f1.score_image(gt, pred, thresholds=(iou, below))
    assert strict.tp[1] == strict.tp[0] + sum(v == iou for _, _, v in im.matches)


def test_no_true_positive_gives_integer_zero_ratios():
    c = f1.F1Counts(0, 3, 4)
    assert (c.precision, c.recall, c.f1) == (0, 0, 0) and isinstance(c.f1, int)


def test_assignment_is_scipy_linear_sum_assignment_on_one_minus_iou():
    gt = [np.array([[400.0 + 0.5 * k, 300.0 + k] for k in range(417)]),
          np.array([[430.0 + 0.5 * k, 300.0 + k] for k in range(417)])]
    pred = [np.array([[415.0 + 0.5 * k, 300.0 + k] for k in range(0, 417, 8)])]
    im = f1.score_image(gt, pred, thresholds=(0.0, 0.5))
    ious = f1.raster_ious([f1.interpolate_lane(pred[0])], gt)
    assert im.matches[0][1] == int(np.argmax(ious[0])) and im.n_gt == 2 and im.counts(0).fn == 1


def test_merge_and_totals(gt_frames):
    preds = [Frame(f.image_path, f.image_size, [p for p in f1.gt_polylines(f)[0]]) for f in gt_frames]
    a = f1.evaluate(gt_frames[:10], preds)
    b = f1.evaluate(gt_frames[10:], preds)
    both = a.merge(b)
    assert both.counts() == f1.evaluate(gt_frames, preds).counts() == a.counts() + b.counts()
    with pytest.raises(ValueError):
        a.merge(f1.evaluate(gt_frames[10:], preds, iou_thresholds=0.7))
    assert "TP" in both.format() and both.to_frame().shape[0] == 1
    assert both.per_frame_rows()[0]["key"] == conv.frame_key(gt_frames[0])
    assert both.per_frame_rows()[0]["image_path"] == gt_frames[0].image_path
    assert both.official_text().splitlines()[1] == f"TP: {both.counts().tp}"


def test_parse_thresholds():
    assert f1.parse_thresholds("0.5:0.95:0.05") == tuple(round(0.5 + 0.05 * i, 10) for i in range(10))
    assert f1.parse_thresholds(0.5) == (0.5,)
    with pytest.raises(ValueError):
        f1.parse_thresholds("1.5")


# ---------------------------------------------------------------------------------------------------------------
# hypothesis and invariances


@st.composite
def image_inputs(draw):
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    gt = [g for g in (_random_gt(rng) for _ in range(draw(st.integers(0, 4)))) if len(g) >= 2]
    gt = [g for g in gt if (g[:, 0] < 1260).any()]  # inside the image somewhere (else the original's IoU is 0/0)
    preds = []
    for _ in range(draw(st.integers(0, 5))):
        n = draw(st.integers(0, 12))
        x = rng.uniform(-100, 1400) + np.cumsum(rng.normal(0, 15, n))
        y = np.sort(rng.uniform(250, 716, n))[::-1] if n else np.empty(0)
        y = y - np.arange(n) * 1e-3  # distinct consecutive points
        preds.append(np.stack([x, y], axis=1) if n else np.empty((0, 2)))
    return gt, preds


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(image_inputs())
def test_random_valid_input_never_crashes(inputs):
    gt, pred = inputs
    for impl in ("official", "continuous"):
        im = f1.score_image(gt, pred, thresholds=(0.3, 0.5), impl=impl)
        assert 0 <= im.tp[1] <= im.tp[0] <= min(im.n_pred, im.n_gt)
        assert im.n_gt == len(gt) and im.n_pred == sum(len(p) >= 2 for p in pred)


def test_perfect_prediction_scores_f1_one(gt_frames):
    from lanebench.synth import iter_samples

    frames = list(gt_frames) + [s.frame for s in iter_samples("llamas", frames=6, seed=3)]
    preds = [Frame(f.image_path, f.image_size, f1.gt_polylines(f)[0]) for f in frames]
    result = f1.evaluate(frames, preds, iou_thresholds=(0.5, 0.9))
    assert result.counts(0.5).f1 == 1.0 and result.counts(0.5).tp == sum(len(f1.gt_polylines(f)[0]) for f in frames)


def test_ground_truth_through_the_prediction_hook_scores_as_the_official_gt_exact(shared_fixtures, gt_frames,
                                                                                   tmp_path):
    # The fixture labels hold l2 / r2 lanes, which the official ground truth (l1, l0, r0, r1) leaves out; written
    # as predictions they were false positives (FP 4).  The hook writes what the official evaluation can match, and
    # the counts are the original's on its own GT-derived submission (cases/llamas/pred/gt_exact).
    from lanebench.benchmarks import hook

    extra = sum(a["lane_id"] not in ("l1", "l0", "r0", "r1") for f in gt_frames for a in f.lane_attrs)
    assert extra == 4
    pred = hook("llamas", "converter", "write_prediction_files")(gt_frames, tmp_path / "pred", gt_frames=gt_frames)
    expected = _expected(shared_fixtures, "llamas", "f1", "gt_exact.json")["result"]["official"]
    _check(f1.evaluate_files(_labels(shared_fixtures), pred), expected)
    _check(f1.evaluate(gt_frames, gt_frames), expected)  # in memory: the lanes the files hold
    written = sum(len(conv.read_lines_txt(p)) for p in pred.rglob("*.lines.txt"))
    assert written == expected["TP"] == sum(len(f.lanes) for f in gt_frames) - extra
    conv.write_predictions(gt_frames, tmp_path / "all", all_lanes=True)  # every lane, on request
    assert sum(len(conv.read_lines_txt(p)) for p in (tmp_path / "all").rglob("*.lines.txt")) == written + extra


def test_synthetic_ground_truth_written_as_predictions_scores_f1_one(tmp_path, capsys):
    # The reported path: synth -> convert -> the converter's prediction hook on the GT frames -> evaluate
    # (CLI and lanebench.evaluate).  Seed 0's two valid frames hold an r2 lane, which scored FP 1 (F1 0.941).
    import lanebench
    from lanebench.benchmarks import hook
    from lanebench.cli import main
    from lanebench.index import read_index

    root, index = tmp_path / "ll", tmp_path / "valid.jsonl"
    assert main(["synth", "llamas", str(root), "--splits", "valid=2", "--seed", "0", "--no-progress"]) == 0
    assert main(["convert", "llamas", "--root", str(root), "--split", "valid", "--out", str(index),
                 "--no-progress"]) == 0
    _, frames = read_index(index)
    assert any(a["lane_id"] not in ("l1", "l0", "r0", "r1") for f in frames for a in f.lane_attrs)
    pred = hook("llamas", "converter", "write_prediction_files")(frames, tmp_path / "pred", gt_frames=frames)
    assert main(["evaluate", "llamas", "--gt", str(root), "--split", "valid", "--pred", str(pred),
                 "--json", str(tmp_path / "r.json"), "--no-progress"]) == 0
    capsys.readouterr()
    row = json.loads((tmp_path / "r.json").read_text())["metrics"]["thresholds"][0]
    n_gt = sum(len(f1.gt_polylines(f)[0]) for f in frames)
    assert (row["TP"], row["FP"], row["FN"], row["F1"]) == (n_gt, 0, 0, 1.0)
    for gt in (str(root / "labels" / "valid"), frames):
        c = lanebench.evaluate("llamas", gt, str(pred) if isinstance(gt, str) else frames).counts(0.5)
        assert (c.tp, c.fp, c.fn) == (n_gt, 0, 0)


def test_independent_of_worker_count_and_file_order(shared_fixtures, gt_frames):
    preds = list(conv.read_predictions(shared_fixtures / "official" / "cases" / "llamas" / "pred" / "mixed"))
    serial = f1.evaluate(gt_frames, preds, iou_thresholds=(0.5, 0.75))
    parallel = f1.evaluate(gt_frames, preds, iou_thresholds=(0.5, 0.75), workers=2)
    assert parallel.images == serial.images
    shuffled = list(gt_frames)
    random.Random(5).shuffle(shuffled)
    again = f1.evaluate(shuffled, preds[::-1], iou_thresholds=(0.5, 0.75))
    assert again.by_threshold == serial.by_threshold
    files = f1.evaluate_files(_labels(shared_fixtures), shared_fixtures / "official" / "cases" / "llamas" / "pred"
                              / "mixed", iou_thresholds=(0.5, 0.75), workers=2)
    assert files.by_threshold == serial.by_threshold


def test_registry_module_exposes_the_metrics():
    assert ev.evaluate is f1.evaluate and ev.METRICS == ("f1", "regression", "segmentation")
    assert set(ev.IMPLS) == {"official", "laneatt", "continuous"}
