"""CULane as LaneATT's ``utils/culane_metric.py`` scores it (raster and shapely IoU): every fixture case for each
implementation, the original's crashes as errors, one test per quirk, differential tests against the original's
own drawing / spline / per-pair shapely loop, and the side-by-side comparison."""

from __future__ import annotations

import json
import math
import pickle
import re
import subprocess
import sys
from dataclasses import replace
from functools import cache
from pathlib import Path

import cv2
import numpy as np
import pytest
import shapely
from scipy.interpolate import splev, splprep

from lanebench.errors import LaneFormatError
from lanebench.evaluators import culane as official
from lanebench.evaluators import culane_compare as cmp
from lanebench.evaluators import culane_continuous as cont
from lanebench.evaluators import culane_laneatt as la
from lanebench.evaluators.culane_io import read_lane_file as cpp_read_lane_file
from lanebench.frame import Frame

TOL = 1e-12
FIXTURES = Path(__file__).resolve().parents[2] / "shared" / "fixtures" / "official"
CASES = sorted(p.stem for p in (FIXTURES / "expected" / "culane").glob("*.json")) or ["<fixtures absent>"]
IMPLS = la.IMPLS
#: where the fixtures keep each implementation's output
FIXTURE_KEY = {"laneatt": "laneatt", "continuous": "laneatt-continuous"}
LISTS = [f"test{i}_{c}" for i, c in enumerate(la.CATEGORIES)]


def _data(shared: Path) -> Path:
    return shared / "official" / "cases" / "culane" / "data"


def _pred(shared: Path, variant: str) -> Path:
    return shared / "official" / "cases" / "culane" / "pred" / variant


@cache
def _scored(shared: Path, variant: str, impl: str) -> la.Result | la.LaneATTMetricError:
    """``test.txt`` of one variant (cached: the golden test and the comparison test share it)."""
    data = _data(shared)
    try:
        return la.evaluate_files(data, _pred(shared, variant), data / "list" / "test.txt", impl=impl)
    except la.LaneATTMetricError as exc:
        return exc


@cache
def _categories(shared: Path) -> dict[str, str]:
    """``test.txt`` entry -> category, from the nine split lists (they hold the same 90 images)."""
    out = {}
    for name, cat in zip(LISTS, la.CATEGORIES, strict=True):
        for line in (_data(shared) / "list" / "test_split" / f"{name}.txt").read_text().splitlines():
            out["/" + line] = cat
    return out


def _check(c, e: dict, where: str) -> None:
    p, r, f = (e["Precision"], e["Recall"], e["F1"]) if "F1" in e else (e["precision"], e["recall"], e["F"])
    assert (c.tp, c.fp, c.fn) == (e["TP"], e["FP"], e["FN"]), f"{where}: ours {c}, original {e}"
    for got, want, name in ((c.precision, p, "precision"), (c.recall, r, "recall"), (c.f1, f, "F1")):
        assert abs(got - want) <= TOL, f"{where} {name}: ours {got!r}, original {want!r}"
        assert isinstance(got, int) == isinstance(want, int), f"{where} {name}: the original gives {want!r}"


def _check_error(err: la.LaneATTMetricError, message: str, where: str) -> None:
    """The original's message is ``Type: text``; for a missing file the text names it."""
    original = message.split(":", 1)[0]
    assert err.original == original, f"{where}: ours {err.original} ({err}), original {message}"
    missing = re.search(r"No such file or directory: '(.*)'", message)
    if missing:  # the fixtures ran from the official/ folder
        assert err.path.replace("\\", "/").endswith(missing.group(1)), f"{where}: {err.path} vs {message}"


# ---------------------------------------------------------------------------------------- every fixture case
@pytest.mark.parametrize("impl", IMPLS)
@pytest.mark.parametrize("variant", CASES)
def test_fixture_case(shared_fixtures, variant, impl):
    path = shared_fixtures / "official" / "expected" / "culane" / f"{variant}.json"
    if not path.is_file():
        pytest.skip(f"no expected output {path}")
    exp = json.loads(path.read_text())
    assert exp["iou"] == 0.5 and exp["width"] == 30
    exp = exp[FIXTURE_KEY[impl]]
    got = _scored(shared_fixtures, variant, impl)
    data = _data(shared_fixtures)
    if "error" in exp["test"]:
        assert isinstance(got, la.LaneATTMetricError), f"{variant}: the original fails with {exp['test']['error']}"
        _check_error(got, exp["test"]["error"], f"{variant}/test")
        for name in LISTS:  # each category list on its own, as the fixtures ran them
            lst = data / "list" / "test_split" / f"{name}.txt"
            if "error" in exp[name]:
                with pytest.raises(la.LaneATTMetricError) as err:
                    la.evaluate_files(data, _pred(shared_fixtures, variant), lst, impl=impl)
                _check_error(err.value, exp[name]["error"], f"{variant}/{name}")
            else:
                _check(la.evaluate_files(data, _pred(shared_fixtures, variant), lst, impl=impl).get(), exp[name],
                       f"{variant}/{name}")
        return
    assert not isinstance(got, Exception), f"{variant}: {got}"
    _check(got.get(), exp["test"], f"{variant}/test")
    # the category lists hold the same images: group test.txt's per-image scores by them
    cats = _categories(shared_fixtures)
    split = la.Result(got.thresholds, [replace(im, category=cats[im.image_path]) for im in got.images], got.params)
    for name, cat in zip(LISTS, la.CATEGORIES, strict=True):
        _check(split.get(cat), exp[name], f"{variant}/{name}")
    _check(split.get("total"), exp["total_9_splits"], f"{variant}/total_9_splits")


@pytest.mark.parametrize("impl", IMPLS)
@pytest.mark.parametrize("variant", ["shift_15", "odd_coord_count"])
def test_fixture_splits_runner(shared_fixtures, variant, impl):
    # evaluate_splits reads the nine lists itself (entries without a leading '/', os.path.join)
    exp = json.loads((shared_fixtures / "official" / "expected" / "culane" / f"{variant}.json").read_text())
    exp = exp[FIXTURE_KEY[impl]]
    data = _data(shared_fixtures)
    run = lambda: la.evaluate_splits(data, _pred(shared_fixtures, variant), data / "list" / "test_split", impl=impl)  # noqa: E731
    first_error = next((exp[n]["error"] for n in LISTS if "error" in exp[n]), None)
    if first_error:  # the original runs the lists in turn and stops at the first that fails
        with pytest.raises(la.LaneATTMetricError) as err:
            run()
        _check_error(err.value, first_error, variant)
        return
    r = run()
    for name, cat in zip(LISTS, la.CATEGORIES, strict=True):
        _check(r.get(cat), exp[name], f"{variant}/{name}")
    _check(r.get("total"), exp["total_9_splits"], f"{variant}/total")


def test_frames_give_what_the_files_give(shared_fixtures):
    # the pure API on frames (read with the C++ reader, which keeps short lanes) against the file runner
    data, pred = _data(shared_fixtures), _pred(shared_fixtures, "mixed")
    cats = _categories(shared_fixtures)
    gts, preds = [], []
    for entry, cat in cats.items():
        name = entry.lstrip("/").replace(".jpg", ".lines.txt")
        gts.append(Frame(entry.lstrip("/"), (590, 1640), cpp_read_lane_file(str(data / name)), attrs={"category": cat}))
        preds.append(Frame(entry.lstrip("/"), (590, 1640), cpp_read_lane_file(str(pred / name))))
    for impl in IMPLS:
        files = _scored(shared_fixtures, "mixed", impl)
        frames = la.evaluate(gts, preds, impl=impl)
        assert frames.get() == files.get()
        assert sorted(im.matches for im in frames.images) == sorted(im.matches for im in files.images)
    assert cont.evaluate(gts, preds).get() == _scored(shared_fixtures, "mixed", "continuous").get()


# ---------------------------------------------------------------------------------------- quirks, one each
LANE = [(600.0 + 3 * k, 590.0 - 10 * k) for k in range(25)]
OTHER = [(1200.0 - 4 * k, 590.0 - 10 * k) for k in range(25)]


def _write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


def _line(points) -> str:
    return " ".join(f"{x:.3f} {y:.0f}" for x, y in points) + " \n"


def _frame(lanes, name="a.jpg", category=None):
    return Frame(name, (590, 1640), lanes, attrs={} if category is None else {"category": category})


def _one_image(tmp_path: Path, gt: str, pred: str | None, *, impl: str = "laneatt", **kw) -> la.Result:
    _write(tmp_path / "gt" / "a.lines.txt", gt)
    if pred is not None:
        _write(tmp_path / "pred" / "a.lines.txt", pred)
    _write(tmp_path / "list.txt", "/a.jpg\n")
    return la.evaluate_files(tmp_path / "gt", tmp_path / "pred", tmp_path / "list.txt", impl=impl, **kw)


def test_quirk_list_lines_lose_one_slash_and_trailing_blanks_and_every_jpg(tmp_path):
    # load_culane_data: line[1 if line[0] == '/' else 0:].rstrip().replace('.jpg', '.lines.txt'), os.path.join
    lines = ["/d/a.MP4/1.jpg  \n", "d/b.jpg.jpg\r\n", "//c.jpg\n", " /e.jpg\n"]
    assert la.lane_file_paths("P", lines) == ["P/d/a.MP4/1.lines.txt", "P/d/b.lines.txt.lines.txt", "/c.lines.txt",
                                              "P/ /e.lines.txt"]
    _write(tmp_path / "list.txt", "/a.jpg\r\nb.jpg\rc.jpg")
    assert la.read_list(tmp_path / "list.txt") == ["/a.jpg\n", "b.jpg\n", "c.jpg"]  # text mode: \r ends a line
    # no trailing '/' needed on the folders (the C++ concatenates and would look for "gta.lines.txt")
    r = _one_image(tmp_path, _line(LANE), _line(LANE))
    assert (r.get().tp, r.images[0].image_path) == (1, "/a.jpg")


def test_quirk_lanes_with_fewer_than_two_points_are_dropped(tmp_path):
    # load_culane_img_data keeps lanes with len >= 2: a blank line or a single point is no lane (one_point,
    # blank_line_between), where the C++ counts each as a lane that matches nothing
    r = _one_image(tmp_path, _line(LANE) + "\n" + _line(OTHER), _line(LANE) + "\n" + _line(LANE[:1]) + _line(OTHER))
    c = r.get()
    assert (c.tp, c.fp, c.fn, r.dropped_lanes) == (2, 0, 0, {"gt": 1, "pred": 2})
    assert {(g, p) for g, p, _ in r.images[0].matches} == {(0, 0), (2, 3)}  # positions in the files
    cpp = official.evaluate_files(f"{tmp_path}/gt", f"{tmp_path}/pred", tmp_path / "list.txt").get()
    assert (cpp.tp, cpp.fp, cpp.fn) == (2, 2, 1)


def test_quirk_odd_number_count_raises_index_error(tmp_path):
    # pairs by index: lane[i + 1] past the end (odd_coord_count), where the C++ drops the lone number
    with pytest.raises(la.LaneATTMetricError, match=r"a.lines.txt:2: 5 numbers.*fails here with IndexError") as e:
        _one_image(tmp_path, _line(LANE), _line(LANE) + "1 2 3 4 5\n")
    assert (e.value.original, e.value.line) == ("IndexError", 2)


def test_quirk_every_token_is_converted_before_pairing(tmp_path):
    # list(map(float, lane)) runs over all lines before the pairs are made: a bad token on line 3 wins over an
    # odd count on line 2; float() accepts what Python accepts ('1e2', '1_0', ' nan ')
    with pytest.raises(la.LaneATTMetricError, match="a.lines.txt:3: a token is not a number") as e:
        _one_image(tmp_path, _line(LANE), _line(LANE) + "1 2 3\n7 x\n")
    assert e.value.original == "ValueError"
    lanes, index, dropped = la._parse_lanes("1e2 1_0 3 4\n\n", "t")
    assert (lanes[0].tolist(), index, dropped) == ([[100.0, 10.0], [3.0, 4.0]], (0,), 1)


def test_quirk_predictions_are_read_before_annotations(tmp_path):
    # eval_predictions loads every prediction, then every annotation: a bad prediction of the second image is
    # reported although the first image's annotation is missing; a missing prediction raises FileNotFoundError
    _write(tmp_path / "pred" / "a.lines.txt", _line(LANE))
    _write(tmp_path / "pred" / "b.lines.txt", "1 2 3\n")
    _write(tmp_path / "gt" / "b.lines.txt", _line(LANE))
    _write(tmp_path / "list.txt", "a.jpg\nb.jpg\nc.jpg\n")
    with pytest.raises(la.LaneATTMetricError, match="b.lines.txt:1") as e:
        la.evaluate_files(tmp_path / "gt", tmp_path / "pred", tmp_path / "list.txt")
    assert e.value.original == "IndexError"
    _write(tmp_path / "pred" / "b.lines.txt", _line(LANE))
    with pytest.raises(la.LaneATTMetricError, match=r"pred/c.lines.txt: cannot open") as e:
        la.evaluate_files(tmp_path / "gt", tmp_path / "pred", tmp_path / "list.txt")
    assert e.value.original == "FileNotFoundError"
    with pytest.raises(la.LaneATTMetricError, match="no predicted frame") as e:
        la.evaluate([_frame([LANE]), _frame([LANE], "b.jpg")], [_frame([LANE])])
    assert e.value.original == "FileNotFoundError"


def test_reading_errors_win_over_scoring_errors_whatever_the_batches(tmp_path, monkeypatch):
    # the original reads everything before it scores: a crash while scoring image 1 is never reached when the
    # prediction of image 3 is missing, even though lanebench reads and scores BATCH images at a time
    monkeypatch.setattr(la, "BATCH", 1)
    for name in "abc":
        _write(tmp_path / "gt" / f"{name}.lines.txt", _line(LANE))
    _write(tmp_path / "pred" / "a.lines.txt", _line([LANE[0], *LANE]))
    _write(tmp_path / "pred" / "b.lines.txt", _line(LANE))
    _write(tmp_path / "list.txt", "a.jpg\nb.jpg\nc.jpg\n")
    with pytest.raises(la.LaneATTMetricError, match="c.lines.txt") as e:
        la.evaluate_files(tmp_path / "gt", tmp_path / "pred", tmp_path / "list.txt")
    assert e.value.original == "FileNotFoundError"
    _write(tmp_path / "pred" / "c.lines.txt", _line(LANE))
    with pytest.raises(la.LaneATTMetricError, match="a.lines.txt:1: splprep") as e:
        la.evaluate_files(tmp_path / "gt", tmp_path / "pred", tmp_path / "list.txt")


@pytest.mark.parametrize("impl", IMPLS)
def test_quirk_consecutive_duplicate_points_crash_splprep(tmp_path, impl):
    # splprep: "ValueError: Invalid inputs." (dup_consecutive_points); the C++ scores such a lane 0
    with pytest.raises(la.LaneATTMetricError, match=r"pred/a.lines.txt:1: splprep cannot fit") as e:
        _one_image(tmp_path, _line(LANE), _line([LANE[0], *LANE]), impl=impl)
    assert e.value.original == "ValueError"
    # an image without annotations returns before interpolating: no crash there
    assert la.evaluate([_frame([])], [_frame([[LANE[0], *LANE]])], impl=impl).get().fp == 1


def test_quirk_points_are_truncated_not_rounded():
    # draw_lane: lane.astype(np.int32) truncates; 100.1 and 100.9 draw the same pixels, the C++ rounds them apart
    a = [np.array([[100.1, 580.0 - 20 * k] for k in range(20)])]
    b = [np.array([[100.9, 580.0 - 20 * k] for k in range(20)])]
    ious, _ = la.raster_ious([la.interpolate(p) for p in a], [la.interpolate(p) for p in b])
    assert ious[0, 0] == 1.0
    cpp = official.evaluate([_frame(a)], [_frame(b)], iou_thresholds=0.0).frames[0].iou[0][0]
    shp, _ = cont.continuous_ious([la.interpolate(p) for p in a], [la.interpolate(p) for p in b])
    assert cpp < 1.0 and shp[0, 0] < 1.0


def test_quirk_no_true_positive_gives_zero_ratios():
    # eval_predictions: if total_tp == 0, precision = recall = f1 = 0 (ints), never the C++'s -1 or -nan
    r = la.evaluate([_frame([], category="cross"), _frame([LANE], "b.jpg")], [_frame([LANE]), _frame([OTHER], "b.jpg")])
    c = r.get()
    assert (c.tp, c.fp, c.fn, c.precision, c.recall, c.f1) == (0, 2, 1, 0, 0, 0)
    assert r.get("cross") == la.F1Counts(0, 1, 0)
    assert r.official_text().splitlines()[1:7] == ["TP: 0", "FP: 2", "FN: 1", "Precision: 0", "Recall: 0", "F1: 0"]
    assert math.isnan(official.evaluate([_frame([LANE])], [_frame([OTHER])]).get().f1)  # the C++'s -nan


def test_quirk_iou_threshold_is_strict():
    s = la.FrameScore("a.jpg", None, (0,), (0,), ((0, 0, 0.5),))
    assert (s.tp_at(0.5), s.tp_at(0.4999999)) == (0, 1)


@pytest.mark.parametrize(("impl", "original"), [("laneatt", "ValueError"), ("continuous", "ZeroDivisionError")])
def test_quirk_both_lanes_outside_the_image(impl, original):
    # raster: (x|y).sum() == 0 gives NaN and linear_sum_assignment rejects the matrix; shapely: 0.0 / 0.0 raises
    far = [(3000.0 + 3 * k, 590.0 - 10 * k) for k in range(25)]
    with pytest.raises(la.LaneATTMetricError, match="both lie outside the image") as e:
        la.evaluate([_frame([far])], [_frame([far])], impl=impl)
    assert e.value.original == original
    assert la.evaluate([_frame([LANE])], [_frame([far, LANE])], impl=impl).get() == la.F1Counts(1, 1, 0)


def test_thresholds_in_one_pass_equal_separate_runs():
    shifted = [[(x + d, y) for x, y in LANE] for d in (2.0, 6.0, 9.0)]
    gts = [_frame([LANE], f"{k}.jpg") for k in range(3)]
    preds = [_frame([p], f"{k}.jpg") for k, p in enumerate(shifted)]
    for impl in IMPLS:
        many = la.evaluate(gts, preds, impl=impl, iou_thresholds="0.5:0.95:0.05")
        for t in many.thresholds:
            assert many.get("total", t) == la.evaluate(gts, preds, impl=impl, iou_thresholds=t).get()
        assert many.mf1() == pytest.approx(np.mean([many.f1("total", t) for t in many.thresholds]), abs=TOL)


def test_splits_stop_at_the_first_list_that_fails(tmp_path):
    # main() runs --list A B ... in turn: the first failing list's error; a missing list fails when reached
    for name in ("a", "b"):
        _write(tmp_path / "gt" / f"{name}.lines.txt", _line(LANE))
    _write(tmp_path / "pred" / "a.lines.txt", _line(LANE))
    split = tmp_path / "split"
    for k, lst in enumerate(la.SPLIT_LISTS):
        if k != 4:
            _write(split / lst, "a.jpg\n" if k < 2 else "b.jpg\n")
    with pytest.raises(la.LaneATTMetricError, match=r"pred/b.lines.txt") as e:
        la.evaluate_splits(tmp_path / "gt", tmp_path / "pred", split)
    assert e.value.original == "FileNotFoundError"
    _write(tmp_path / "pred" / "b.lines.txt", _line(LANE))
    with pytest.raises(la.LaneATTMetricError, match="test4_noline.txt: cannot read the list"):
        la.evaluate_splits(tmp_path / "gt", tmp_path / "pred", split)
    _write(split / la.SPLIT_LISTS[4], "a.jpg\n")
    r = la.evaluate_splits(tmp_path / "gt", tmp_path / "pred", split)
    assert (r.get().tp, r.get("cross").tp, len(r.images)) == (9, 1, 9)


def test_bad_parameters_and_errors_survive_pickling():
    with pytest.raises(ValueError, match="impl must be one of"):
        la.evaluate([], [], impl="official")
    with pytest.raises(ValueError, match="width must be a positive"):
        la.evaluate([], [], width=0)
    err = la.LaneATTMetricError("a.lines.txt", 3, "odd", original="IndexError")
    back = pickle.loads(pickle.dumps(err))
    assert (type(back), str(back), back.original, back.line) == (la.LaneATTMetricError, str(err), "IndexError", 3)
    assert isinstance(back, LaneFormatError)


# ---------------------------------------------------------------------------------------- against the original
def _original_draw(lane: np.ndarray) -> np.ndarray:
    """LaneATT draw_lane on a (590, 1640, 3) image, segment by segment, > 0."""
    img = np.zeros((590, 1640, 3), dtype=np.uint8)
    with np.errstate(invalid="ignore"):
        pts = lane.astype(np.int32)
    for p1, p2 in zip(pts[:-1], pts[1:], strict=True):
        cv2.line(img, tuple(int(v) for v in p1), tuple(int(v) for v in p2), color=(255, 255, 255), thickness=30)
    return img > 0


def _random_lane(rng: np.random.Generator, spread: float) -> np.ndarray:
    n = int(rng.integers(2, 12))
    y = np.sort(rng.uniform(-0.2, 1.2, n))[::-1] * 590 * spread
    x = rng.uniform(-200, 1840) + np.cumsum(rng.normal(0, 40 * spread, n))
    return np.stack([x, y], axis=1)


def test_raster_masks_equal_the_original_drawing():
    # the cropped cv2.polylines masks against draw_lane's full 3-channel images: the same IoU, to the bit
    rng = np.random.default_rng(7)
    lanes = [la.interpolate(_random_lane(rng, s)) for s in [1.0] * 14 + [3.0] * 4 + [40.0] * 2]
    lanes.append(np.array([[2e9, 100.0], [800.0, 300.0], [-5e9, 500.0]]))  # int32 wrap-around, far outside
    masks = [_original_draw(lane) for lane in lanes]
    ours, union = la.raster_ious(lanes[:11], lanes[11:])
    for i in range(11):
        for j in range(len(lanes) - 11):
            x, y = masks[i], masks[11 + j]
            u = (x | y).sum()
            assert union[i, j] * 3 == u
            if u:
                assert ours[i, j] == (x & y).sum() / u, (i, j)


def test_interpolation_equals_splprep_splev():
    rng = np.random.default_rng(3)
    for n in [2, 3, 4, 5, 8, 20, 41]:
        pts = np.stack([np.cumsum(rng.uniform(-30, 30, n)) + 800, 590 - np.sort(rng.uniform(0, 400, n))], axis=1)
        tck, u = splprep([pts[:, 0].tolist(), pts[:, 1].tolist()], s=0, t=5, k=min(3, n - 1))
        want = np.array(splev(np.linspace(0.0, 1.0, num=(len(u) - 1) * 5 + 1), tck)).T
        got = la.interpolate(pts)
        assert got.shape == want.shape and (got == want).all(), n


def test_continuous_equals_the_per_pair_shapely_loop():
    # continuous_cross_iou with LineString.buffer / intersection / union per pair, as the original, to the bit
    rng = np.random.default_rng(11)
    image = shapely.Polygon([(0, 0), (0, 589), (1639, 589), (1639, 0)])
    images = []
    for _ in range(12):
        gt = [la.interpolate(_random_lane(rng, 1.0)) for _ in range(int(rng.integers(1, 5)))]
        pred = [g + rng.normal(0, 6, size=2) for g in gt[: int(rng.integers(0, len(gt) + 1))]]
        pred += [la.interpolate(_random_lane(rng, 1.0)) for _ in range(int(rng.integers(1, 3)))]
        images.append((pred, gt))
    got = cont.continuous_ious_many(images)
    for (pred, gt), (ious, zero) in zip(images, got, strict=True):
        xs = [shapely.LineString(p).buffer(distance=15.0, cap_style=1, join_style=2).intersection(image) for p in pred]
        ys = [shapely.LineString(g).buffer(distance=15.0, cap_style=1, join_style=2).intersection(image) for g in gt]
        for i, x in enumerate(xs):
            for j, y in enumerate(ys):
                u = x.union(y).area
                assert zero[i, j] == (u == 0)
                if u:
                    assert ious[i, j] == x.intersection(y).area / u, (i, j)


def test_workers_do_not_change_the_result(tmp_path):
    rng = np.random.default_rng(5)
    lines = []
    for k in range(12):
        gt = [LANE, OTHER]
        pred = [[(x + rng.normal(0, 8), y) for x, y in lane] for lane in gt]
        _write(tmp_path / "gt" / f"{k}.lines.txt", "".join(_line(lane) for lane in gt))
        _write(tmp_path / "pred" / f"{k}.lines.txt", "".join(_line(lane) for lane in pred))
        lines.append(f"/{k}.jpg\n")
    _write(tmp_path / "list.txt", "".join(lines))
    for impl in IMPLS:
        one = la.evaluate_files(tmp_path / "gt", tmp_path / "pred", tmp_path / "list.txt", impl=impl,
                                iou_thresholds="0.3,0.5,0.7")
        two = la.evaluate_files(tmp_path / "gt", tmp_path / "pred", tmp_path / "list.txt", impl=impl,
                                iou_thresholds="0.3,0.5,0.7", workers=2)
        assert one.images == two.images


# ---------------------------------------------------------------------------------------- outputs
def test_result_outputs_and_merge():
    gts = [_frame([LANE, OTHER], "a.jpg", "normal"), _frame([LANE, [(1.0, 2.0)]], "b.jpg", "night")]
    preds = [_frame([LANE], "a.jpg"), _frame([[(x + 40, y) for x, y in LANE]], "b.jpg")]
    r = la.evaluate(gts, preds, iou_thresholds="0.5,0.75")
    assert r.groups == ("total", "normal", "night")
    assert r.get() == la.F1Counts(1, 1, 2)
    text = r.format()
    assert "raster IoU" in text and "night" in text and "mF1" in text and "1 ground truth" in text
    doc = json.loads(json.dumps(r.metrics(), allow_nan=False))
    assert doc["impl"] == "laneatt" and doc["groups"]["night"]["0.5"]["fp"] == 1
    rows = r.summary_rows()
    assert {row["impl"] for row in rows} == {"laneatt"} and len(rows) == 6
    rec = r.per_frame_rows()
    assert rec[0]["matches"] == [[0, 0, 1.0]] and rec[1]["short_lanes_dropped"] == {"gt": 1, "pred": 0}
    assert list(r.to_frame()["F1"]) == [row["F1"] for row in rows]
    halves = la.evaluate(gts[:1], preds, iou_thresholds="0.5,0.75").merge(
        la.evaluate(gts[1:], preds, iou_thresholds="0.5,0.75"))
    assert halves.images == r.images
    with pytest.raises(ValueError, match="cannot merge"):
        r.merge(la.evaluate(gts, preds, impl="continuous", iou_thresholds="0.5,0.75"))
    with pytest.raises(KeyError, match="no group"):
        r.get("curve")
    assert r.official_text("test.txt").startswith("=" * 20 + " Results (test.txt)" + "=" * 20 + "\nTP: 1\n")


def test_comparison_of_the_three_scorers(shared_fixtures):
    data = _data(shared_fixtures)
    exp = json.loads((shared_fixtures / "official" / "expected" / "culane" / "shift_15.json").read_text())
    c = cmp.compare_files(f"{data}/", f"{_pred(shared_fixtures, 'shift_15')}/", data / "list" / "test.txt")
    rows = {row["impl"]: row for row in c.rows()}
    ref = exp["cpp"]["test"]
    for impl, key in (("official", "cpp"), *FIXTURE_KEY.items()):
        e = exp[key]["test"]
        assert (rows[impl]["TP"], rows[impl]["FP"], rows[impl]["FN"]) == (e["TP"], e["FP"], e["FN"])
        assert (rows[impl]["dTP"], rows[impl]["dFN"]) == (e["TP"] - ref["TP"], e["FN"] - ref["FN"])
        assert rows[impl]["dF1"] == pytest.approx(e.get("F1", e.get("F")) - ref["F"], abs=TOL)
    text = c.format()
    assert text.count("\n") == 4 and "official" in text and "shapely" in text
    doc = c.metrics()
    assert set(doc["impls"]) == {"official", "laneatt", "continuous"}
    assert all("impl" in row for row in c.summary_rows()) and {r["impl"] for r in c.per_frame_rows()} == set(IMPLS) | {
        "official"}
    # where the LaneATT script crashes, its rows say so and the C++ row is still there
    exp = json.loads((shared_fixtures / "official" / "expected" / "culane" / "missing_files.json").read_text())
    miss = cmp.compare_files(f"{data}/", f"{_pred(shared_fixtures, 'missing_files')}/", data / "list" / "test.txt")
    assert set(miss.errors) == {"laneatt", "continuous"} and miss.get("official").fn == exp["cpp"]["test"]["FN"]
    assert "cannot score these inputs" in miss.format()
    assert miss.metrics()["impls"]["laneatt"]["original"] == "FileNotFoundError"


def test_scorer_modules_do_not_import_torch():
    code = ("import sys, lanebench.evaluators.culane_laneatt, lanebench.evaluators.culane_continuous, "
            "lanebench.evaluators.culane_compare; assert 'torch' not in sys.modules, 'torch imported'")
    subprocess.run([sys.executable, "-c", code], check=True)


# ---------------------------------------------------------------------------------------- the official API and CLI
def test_official_evaluators_take_impl(shared_fixtures):
    data = _data(shared_fixtures)
    pred = _pred(shared_fixtures, "shift_15")
    for impl in IMPLS:
        r = official.evaluate_files(f"{data}/", f"{pred}/", data / "list" / "test.txt", impl=impl)
        assert isinstance(r, la.Result) and r.params["impl"] == impl
        assert r.images == _scored(shared_fixtures, "shift_15", impl).images
    assert official.evaluate_files(f"{data}/", f"{pred}/", data / "list" / "test.txt").params["impl"] == "official"
    assert official.evaluate([_frame([LANE])], [_frame([LANE])], impl="continuous").get() == la.F1Counts(1, 0, 0)
    with pytest.raises(la.LaneATTMetricError, match="IndexError"):
        official.evaluate_splits(f"{data}/", f"{_pred(shared_fixtures, 'odd_coord_count')}/",
                                 data / "list" / "test_split", impl="laneatt")
    with pytest.raises(ValueError, match="impl must be one of official, laneatt, continuous"):
        official.evaluate([], [], impl="scnn")
    assert official.IMPLS == ("official", *IMPLS) == cmp.IMPLS


def test_cli_impl(shared_fixtures, tmp_path, capsys):
    from lanebench.cli import main

    data, pred = f"{_data(shared_fixtures)}/", f"{_pred(shared_fixtures, 'shift_15')}/"
    exp = json.loads((shared_fixtures / "official" / "expected" / "culane" / "shift_15.json").read_text())
    want = {"official": exp["cpp"]["test"], **{impl: exp[key]["test"] for impl, key in FIXTURE_KEY.items()}}
    out = tmp_path / "la.json"
    assert main(["evaluate", "culane", "--gt", data, "--pred", pred, "--impl", "laneatt", "--json", str(out)]) == 0
    assert "raster IoU" in capsys.readouterr().out
    doc = json.loads(out.read_text())
    assert doc["parameters"]["impl"] == "laneatt" and doc["metrics"]["impl"] == "laneatt"
    assert doc["metrics"]["groups"]["total"]["0.5"]["tp"] == want["laneatt"]["TP"]
    # --impl all: one table, a row per scorer with its difference from the C++; the JSON names each figure's scorer
    out = tmp_path / "all.json"
    assert main(["evaluate", "culane", "--gt", data, "--pred", pred, "--impl", "all", "--json", str(out),
                 "--per-frame", str(tmp_path / "f.jsonl")]) == 0
    table = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in table[2:5]] == ["official", "laneatt", "continuous"]
    for line in table[2:5]:
        impl, tp, fp, fn = line.split()[:4]
        assert (int(tp), int(fp), int(fn)) == (want[impl]["TP"], want[impl]["FP"], want[impl]["FN"])
        assert int(line.split()[7]) == want[impl]["TP"] - want["official"]["TP"]
    doc = json.loads(out.read_text())
    assert doc["parameters"]["impl"] == "all" and doc["parameters"]["impls"] == list(cmp.IMPLS)
    for impl, e in want.items():
        assert doc["metrics"]["impls"][impl]["impl"] == impl
        assert doc["metrics"]["impls"][impl]["groups"]["total"]["0.5"]["tp"] == e["TP"]
    assert {(row["impl"], row["TP"], row["dFN"]) for row in doc["summary"]} == {
        (impl, e["TP"], e["FN"] - want["official"]["FN"]) for impl, e in want.items()}
    frames = [json.loads(line) for line in (tmp_path / "f.jsonl").read_text().splitlines()]
    assert len(frames) == 270 and {f["impl"] for f in frames} == set(cmp.IMPLS)
    # where LaneATT's script crashes, --impl laneatt is an error naming the file; --impl all still has the C++ row
    missing = f"{_pred(shared_fixtures, 'missing_half_files')}/"
    assert main(["evaluate", "culane", "--gt", data, "--pred", missing, "--impl", "continuous"]) == 1
    assert "fails here with FileNotFoundError" in capsys.readouterr().err
    assert main(["evaluate", "culane", "--gt", data, "--pred", missing, "--impl", "all"]) == 0
    assert capsys.readouterr().out.count("cannot score these inputs") == 2
