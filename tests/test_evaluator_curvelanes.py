"""CurveLanes scorers against what the originals gave (``../shared/fixtures/curvelanes``), and their quirks."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from lanebench.converters import curvelanes as conv
from lanebench.errors import LaneFormatError
from lanebench.evaluators import curvelanes as ev
from lanebench.evaluators import curvelanes_metric as lmc
from lanebench.evaluators import curvelanes_ufld as ufld
from lanebench.evaluators.curvelanes_io import OriginalCrash
from lanebench.frame import Frame

THRESHOLDS = (0.5, 0.3, 0.75)
# expected-file key of each lanebench impl
KEYS = {"condlanenet": "condlanenet", "clrernet": "no_filter", "ufldv2": "ufldv2_cpp"}


@pytest.fixture(scope="module")
def cases(shared_fixtures: Path) -> Path:
    return shared_fixtures / "curvelanes"


def _variants() -> list[str]:
    from tests.conftest import SHARED_FIXTURES

    path = SHARED_FIXTURES / "curvelanes" / "cases" / "cases.json"
    if not path.is_file():
        return ["perfect"]  # the test skips through the fixture
    return json.loads(path.read_text())["variants"]


def _check_counts(result: ev.Result, expected: dict, impl: str, label: str) -> None:
    for t in THRESHOLDS:
        want = expected[f"iou_{t}"]
        c = result.get(t)
        assert (c.tp, c.fp, c.fn) == (want["tp"], want["fp"], want["fn"]), f"{label} {impl} IoU {t}"
        if impl == "ufldv2":
            # the C++ prints 6 significant digits
            assert ev.format_cpp(c.precision) == want["precision"], f"{label} {impl} IoU {t} precision"
            assert ev.format_cpp(c.recall) == want["recall"], f"{label} {impl} IoU {t} recall"
            assert c.f1_printed == want["f1_printed"], f"{label} {impl} IoU {t} F"
        else:
            assert (c.gt_lanes, c.pred_lanes) == (want["gt_num"], want["pr_num"])
            for key in ("precision", "recall", "f1"):
                assert getattr(c, key) == pytest.approx(want[key], abs=1e-12, rel=0), f"{label} {impl} {key}"
        if "per_image" in want:
            got = [[Path(f.image_path).stem, f.num_gt, f.num_pred, f.tp_at(t)] for f in result.frames]
            assert got == want["per_image"], f"{label} {impl} IoU {t} per-image counts"


@pytest.mark.parametrize("variant", _variants())
def test_fixture_case_every_impl_and_threshold(cases: Path, variant: str) -> None:
    expected = json.loads((cases / "expected" / f"{variant}.json").read_text())
    gt = cases / "cases" / "gt"
    for impl, key in KEYS.items():
        want = expected[key]
        if "error" in want["iou_0.5"]:
            # the original crashed: lanebench names the file of the image the original stopped at
            with pytest.raises(OriginalCrash, match=r"NaN to integer|could not convert") as info:
                ev.evaluate_files(gt, cases / "cases" / "pred" / variant, impl=impl, iou_thresholds=THRESHOLDS,
                                  image_sizes=gt / "image_sizes.json")
            assert want["iou_0.5"]["failed_at_image"] in info.value.path
            continue
        result = ev.evaluate_files(gt, cases / "cases" / "pred" / variant, impl=impl, iou_thresholds=THRESHOLDS,
                                   image_sizes=gt / "image_sizes.json")
        _check_counts(result, want, impl, variant)


def _probes() -> list[str]:
    from tests.conftest import SHARED_FIXTURES

    folder = SHARED_FIXTURES / "curvelanes" / "probes" / "cases"
    return sorted(p.name for p in folder.iterdir()) if folder.is_dir() else ["comma_in_number"]


@pytest.mark.parametrize("probe", _probes())
def test_probe_behaves_as_the_original(cases: Path, probe: str) -> None:
    expected = json.loads((cases / "probes" / "expected" / probe / "pred.json").read_text())
    root = cases / "probes" / "cases" / probe
    for impl, key in KEYS.items():
        want = expected[key]
        run = dict(impl=impl, iou_thresholds=THRESHOLDS, image_sizes=root / "gt" / "image_sizes.json")
        if "error" in want["iou_0.5"]:
            message = want["iou_0.5"]["error"].split(": ", 1)[-1] if impl != "ufldv2" else \
                want["iou_0.5"]["error"].split("ValueError: ", 1)[-1]
            with pytest.raises(OriginalCrash) as info:
                ev.evaluate_files(root / "gt", root / "pred" / "pred", **run)
            # the original's own message is part of lanebench's
            assert message.split(": ")[-1] in str(info.value)
            continue
        _check_counts(ev.evaluate_files(root / "gt", root / "pred" / "pred", **run), want, impl, probe)


def test_frames_give_the_same_counts_as_files(cases: Path) -> None:
    gt = cases / "cases" / "gt"
    frames = list(conv.read_dataset(gt, split="valid", image_sizes=gt / "image_sizes.json"))
    by_name = {Path(f.image_path).stem: f for f in frames}
    for variant in ("noise_20", "one_point", "missing_files"):
        folder = cases / "cases" / "pred" / variant
        preds = []
        for path in sorted(folder.glob("*.lines.json")):
            name = path.name[: -len(".lines.json")]
            doc = json.loads(path.read_text())
            preds.append(conv.record_to_frame(doc, image_path=by_name[name].image_path,
                                              image_size=by_name[name].image_size))
        for impl in ev.IMPLS:
            a = ev.evaluate(frames, preds, impl=impl, iou_thresholds=THRESHOLDS)
            b = ev.evaluate_files(gt, folder, impl=impl, iou_thresholds=THRESHOLDS,
                                  image_sizes=gt / "image_sizes.json")
            assert a.summary_rows() == b.summary_rows(), (variant, impl)
            assert a.missing_predictions == b.missing_predictions


def test_merge_of_halves_is_the_whole(cases: Path) -> None:
    gt = cases / "cases" / "gt"
    frames = list(conv.read_dataset(gt, split="valid", image_sizes=gt / "image_sizes.json"))
    shifted = [f.replace(lanes=[lane + [25.0, 0.0] for lane in f.lanes]) for f in frames]
    whole = ev.evaluate(frames, shifted, iou_thresholds=THRESHOLDS)
    half = len(frames) // 2
    merged = ev.evaluate(frames[:half], shifted[:half], iou_thresholds=THRESHOLDS).merge(
        ev.evaluate(frames[half:], shifted[half:], iou_thresholds=THRESHOLDS))
    assert merged.metrics() == whole.metrics()
    assert [r["image_path"] for r in merged.per_frame_rows()] == [f.image_path for f in frames]


# ---------------------------------------------------------------------------------------------------------------
# quirks kept on purpose


def _frame(lanes, size=(1440, 2560), name="valid/images/a.jpg") -> Frame:
    return Frame(name, size, lanes)


LANE_A = [(600 + 0.5 * (1439 - y), float(y)) for y in np.linspace(1439, 800, 12)]
LANE_B = [(1900 - 0.5 * (1439 - y), float(y)) for y in np.linspace(1439, 800, 12)]


def test_quirk_last_empty_lane_vanishes_for_lanemetriccore() -> None:
    # CondLaneNet prepare_labels writes a newline *between* lanes and parse_anno uses readlines(): a trailing
    # empty lane leaves no line; the C++ (UFLDv2) counts the empty line as a lane (a FN)
    gt = [_frame([LANE_A, []])]
    pred = [_frame([LANE_A])]
    assert ev.evaluate(gt, pred, impl="condlanenet").get(0.5).fn == 0
    assert ev.evaluate(gt, pred, impl="clrernet").get(0.5).fn == 0
    assert ev.evaluate(gt, pred, impl="ufldv2").get(0.5).fn == 1


def test_quirk_empty_lane_not_last_crashes_lanemetriccore() -> None:
    # parse_anno: an empty line splits into [''] and float('') raises ValueError; the C++ scores the lane as empty
    gt = [_frame([[], LANE_A])]
    with pytest.raises(OriginalCrash, match=r"could not convert string to float: ''"):
        ev.evaluate(gt, gt, impl="condlanenet")
    assert ev.evaluate(gt, gt, impl="ufldv2").get(0.5).tp == 1


def test_quirk_one_point_predictions_dropped_only_by_condlanenet() -> None:
    # test_curvelanes.py adjust_result keeps predicted lanes of > 1 point; CLRerNet (and the C++) count them
    gt = [_frame([LANE_A])]
    pred = [_frame([LANE_A, [(1280.0, 1400.0)]])]
    assert ev.evaluate(gt, pred, impl="condlanenet").get(0.5).fp == 0
    assert ev.evaluate(gt, pred, impl="clrernet").get(0.5).fp == 1
    assert ev.evaluate(gt, pred, impl="ufldv2").get(0.5).fp == 1


def test_quirk_zero_chord_crashes_lanemetriccore_only_when_the_image_is_drawn() -> None:
    # calc_params divides by a zero chord: the spline is NaN and calc_iou's int() raises; evaluate_core draws
    # nothing for an image without predictions, so the same label does not crash there
    dup = [LANE_A[0], *LANE_A]
    gt = [_frame([dup, LANE_B])]
    with pytest.raises(OriginalCrash, match="cannot convert float NaN to integer"):
        ev.evaluate(gt, [_frame([LANE_B])], impl="condlanenet")
    assert ev.evaluate(gt, [_frame([])]).get(0.5).fn == 2
    # the C++ survives: the NaN lane just never matches
    c = ev.evaluate(gt, [_frame([LANE_B, LANE_A])], impl="ufldv2").get(0.5)
    assert (c.tp, c.fp, c.fn) == (1, 1, 1)


def test_quirk_two_identical_points_empty_for_lanemetriccore_a_disc_for_the_cpp() -> None:
    # spline_interp: a 2-point lane of chord 0 has no samples, only its last point: nothing is drawn (IoU 0);
    # the C++ draws a zero-length cv::line, a filled disc, so two such lanes have IoU 1
    dot = [(1280.0, 1000.0), (1280.0, 1000.0)]
    gt = [_frame([dot])]
    assert ev.evaluate(gt, gt, impl="condlanenet").get(0.5).tp == 0
    assert ev.evaluate(gt, gt, impl="ufldv2").get(0.5).tp == 1


def test_quirk_cpp_sorts_points_by_y() -> None:
    # make_curvelane_as_culane_test.py sorts each lane by y; LaneMetricCore draws the points in file order
    rng = np.random.default_rng(3)
    shuffled = [LANE_A[i] for i in rng.permutation(len(LANE_A))]
    gt, pred = [_frame([LANE_A])], [_frame([shuffled])]
    # sorted back, the C++ sees the very lane of the ground truth; LaneMetricCore draws a zig-zag
    assert ev.evaluate(gt, pred, impl="ufldv2").frames[0].iou == ((1.0,),)
    assert ev.evaluate(gt, gt, impl="condlanenet").frames[0].iou == ((1.0,),)
    assert ev.evaluate(gt, pred, impl="condlanenet").frames[0].iou[0][0] < 1.0


def test_quirk_assignment_is_made_before_the_threshold() -> None:
    # evaluate_core: linear_sum_assignment on 1 - IoU over all pairs, then the threshold: a pair of IoU 0.9 is lost
    # when the two pairs of 0.46 sum higher
    iou = np.array([[0.9, 0.46], [0.46, 0.0]])
    pairs = lmc.assign(iou)
    assert sorted(pairs) == [(0, 1), (1, 0)]
    fs = ev.FrameScore("a.jpg", 2, 2, tuple(map(tuple, iou.tolist())), pairs)
    assert fs.tp_at(0.5) == 0 and fs.tp_at(0.45) == 2


def test_quirk_hit_needs_iou_strictly_above_the_threshold() -> None:
    # `if iou_val > iou_thresh` (and the C++'s `similarity > sim_threshold`)
    fs = ev.FrameScore("a.jpg", 1, 1, ((0.5,),), ((0, 0),))
    assert fs.tp_at(0.5) == 0 and fs.tp_at(0.4999) == 1


def test_quirk_epsilon_ratios_versus_the_cpp_minus_one() -> None:
    # LaneMetricCore.summary adds sys.float_info.epsilon to every denominator (0, not -1 or NaN); the C++ returns
    # -1 for an empty set and prints -nan for F when P = R = 0
    lm = ev.Counts(0, 0, 5, "condlanenet")
    cpp = ev.Counts(0, 0, 5, "ufldv2")
    assert (lm.precision, lm.recall, lm.f1) == (0.0, 0.0, 0.0)
    assert (cpp.precision, cpp.recall, cpp.f1_printed) == (-1.0, 0.0, "0")
    assert math.isnan(ev.Counts(0, 3, 3, "ufldv2").f1) and ev.Counts(0, 3, 3, "ufldv2").f1_printed == "-nan"
    assert ev.Counts(1, 1, 1, "condlanenet").f1 == 0.4999999999999999


def test_quirk_cpp_scales_by_float32_factors() -> None:
    # read_lane_file takes `float x_factor`: atof("0.0875") rounded to float32, the product in double
    assert ufld.X_FACTOR == float(np.float32(0.0875)) != 0.0875
    assert ufld.Y_FACTOR == float(np.float32(224 / 1440)) != 224 / 1440
    pts = ufld.to_eval_points(np.array([[2559.0, 1439.0]]))
    assert pts.dtype == np.float32 and pts[0, 0] == np.float32(2559.0 * ufld.X_FACTOR)


def test_quirk_lanemetriccore_divides_by_the_ratio() -> None:
    # resize_lane: x / (W / 224), not x * (224 / W); the two differ in the last bit for some values
    x = np.array([[1333.0, 700.0]])
    got = lmc.resize(x, 2560, 1440)
    assert got[0, 0] == 1333.0 / (2560 / 224)
    xs = np.arange(0, 2560, 0.25)
    assert np.any(xs / (2560 / 224) != xs * (224 / 2560))


# ---------------------------------------------------------------------------------------------------------------
# differential: the vectorised metric against a direct scalar reading of LaneMetricCore's rules, drawn by cv2


def _scalar_points(lane: list[tuple[float, float]]) -> list[tuple[int, int]]:
    """spline_interp(step_t=1) and int() written out point by point (own code, the rules of the spec)."""
    n = len(lane)
    xs = [p[0] for p in lane]
    ys = [p[1] for p in lane]
    if n == 2:
        h0 = math.sqrt((xs[0] - xs[1]) ** 2 + (ys[0] - ys[1]) ** 2)
        segs = [(xs[0], (xs[1] - xs[0]) / h0, 0.0, 0.0, ys[0], (ys[1] - ys[0]) / h0, 0.0, 0.0, h0)]
    else:
        h = [math.sqrt((xs[i] - xs[i + 1]) * (xs[i] - xs[i + 1]) + (ys[i] - ys[i + 1]) * (ys[i] - ys[i + 1]))
             for i in range(n - 1)]
        cc, dx_, dy_ = [], [], []
        for i in range(n - 2):
            b = 2 * (h[i] + h[i + 1])
            tx = 6 * ((xs[i + 2] - xs[i + 1]) / h[i + 1] - (xs[i + 1] - xs[i]) / h[i])
            ty = 6 * ((ys[i + 2] - ys[i + 1]) / h[i + 1] - (ys[i + 1] - ys[i]) / h[i])
            if i == 0:
                cc.append(h[i + 1] / b)
                dx_.append(tx / b)
                dy_.append(ty / b)
            else:
                base = b - h[i] * cc[i - 1]
                cc.append(h[i + 1] / base)
                dx_.append((tx - h[i] * dx_[i - 1]) / base)
                dy_.append((ty - h[i] * dy_[i - 1]) / base)
        mx, my = [0.0] * n, [0.0] * n
        mx[n - 2], my[n - 2] = dx_[n - 3], dy_[n - 3]
        for i in range(n - 4, -1, -1):
            mx[i + 1] = dx_[i] - cc[i] * mx[i + 2]
            my[i + 1] = dy_[i] - cc[i] * my[i + 2]
        mx[0] = mx[-1] = my[0] = my[-1] = 0.0
        segs = [(xs[i], (xs[i + 1] - xs[i]) / h[i] - (2 * h[i] * mx[i] + h[i] * mx[i + 1]) / 6, mx[i] / 2,
                 (mx[i + 1] - mx[i]) / (6 * h[i]), ys[i], (ys[i + 1] - ys[i]) / h[i]
                 - (2 * h[i] * my[i] + h[i] * my[i + 1]) / 6, my[i] / 2, (my[i + 1] - my[i]) / (6 * h[i]), h[i])
                for i in range(n - 1)]
    out = []
    for ax, bx, cx, dx, ay, by, cy, dy, hh in segs:
        t = 0
        while t < hh:
            out.append((int(ax + bx * t + cx * t * t + dx * t * t * t), int(ay + by * t + cy * t * t + dy * t * t * t)))
            t += 1
    out.append((int(xs[-1]), int(ys[-1])))
    return out


def test_lanemetriccore_matches_a_scalar_port_drawn_by_opencv() -> None:
    cv2 = pytest.importorskip("cv2")
    from lanebench.evaluators.culane_raster import Rasteriser

    rng = np.random.default_rng(15)
    ras = Rasteriser((224, 224), 5)
    lanes = []
    for _ in range(150):
        n = int(rng.integers(2, 14))
        y = np.sort(rng.uniform(20, 204, n))[::-1]
        x = 112 + rng.uniform(-60, 60) + np.cumsum(rng.normal(0, 6, n))
        lane = np.stack([np.clip(x, 12, 212), y], axis=1)
        if len(lanes) % 5 == 4:  # not monotone in y: drawn as a bitmap, not as one interval per row
            lane = lane[rng.permutation(n)]
            lane = lane[np.concatenate([[True], np.any(np.diff(lane, axis=0) != 0, axis=1)])]
        lanes.append(lane)
    points, failed = lmc.drawn_points(lanes)
    rasters = lmc.rasterise(points, ras)
    masks = []
    for lane, pts, r, bad in zip(lanes, points, rasters, failed, strict=True):
        assert not bad
        ref = _scalar_points([(float(a), float(b)) for a, b in lane])
        assert pts.tolist() == [list(p) for p in ref]
        img = np.zeros((224, 224), np.uint8)
        for p, q in zip(ref[:-1], ref[1:], strict=True):
            cv2.line(img, p, q, 255, 5)
        assert np.array_equal(r.to_bitmap((224, 224)) > 0, img > 0)
        masks.append(img > 0)
    iou = lmc.iou_matrix(rasters[:10], rasters[10:20])
    for i in range(10):
        for j in range(10):
            union = np.count_nonzero(masks[i] | masks[10 + j])
            inter = np.count_nonzero(masks[i]) + np.count_nonzero(masks[10 + j]) - union
            assert iou[i, j] == (inter / float(union) if union else 0)
    # the batched form (all pairs of all images of a chunk at once) gives the same matrices
    blocks = [(rasters[a : a + 4], rasters[a + 4 : a + 10]) for a in range(0, 140, 10)]
    for (g, p), m in zip(blocks, lmc.iou_matrices(blocks), strict=True):
        assert np.array_equal(m, lmc.iou_matrix(g, p))


# ---------------------------------------------------------------------------------------------------------------
# inputs and outputs


def _write_case(root: Path, gt_lanes, pred_lanes, size=(2560, 1440), jpeg: bool = True) -> Path:
    (root / "valid" / "labels").mkdir(parents=True)
    (root / "valid" / "images").mkdir()
    (root / "valid" / "valid.txt").write_text("images/a.jpg\n")
    conv.write_predictions([_frame(gt_lanes)], root / "tmp")
    (root / "tmp" / "a.lines.json").rename(root / "valid" / "labels" / "a.lines.json")
    if jpeg:  # only the header: the size is all the evaluators read from the image
        w, h = size
        head = bytes.fromhex("ffd8ffe000104a46494600010100000100010000ffc0000b08") + h.to_bytes(2, "big") + \
            w.to_bytes(2, "big") + bytes.fromhex("01011100")
        (root / "valid" / "images" / "a.jpg").write_bytes(head)
    pred = root / "pred"
    conv.write_predictions([_frame(pred_lanes)], pred)
    return pred


def test_image_size_from_the_jpeg_header(tmp_path: Path) -> None:
    lane = [(x / 2, y / 2) for x, y in LANE_A]
    pred = _write_case(tmp_path, [lane], [lane], size=(1280, 720))
    r = ev.evaluate_files(tmp_path, pred)
    assert r.get(0.5).tp == 1
    # the same lanes in a 2560x1440 image are half as large on the 224 canvas: the size was read
    assert [f.image_path for f in r.frames] == ["valid/images/a.jpg"]
    sizes = tmp_path / "sizes.json"
    sizes.write_text(json.dumps({"a": [640, 360]}))
    wrong = ev.evaluate_files(tmp_path, pred, image_sizes=sizes)
    assert wrong.frames[0].iou != r.frames[0].iou


def test_missing_label_image_and_folders_are_errors(tmp_path: Path) -> None:
    pred = _write_case(tmp_path, [LANE_A], [LANE_A], jpeg=False)
    with pytest.raises(LaneFormatError, match=r"a\.jpg: image not found.*--image-sizes"):
        ev.evaluate_files(tmp_path, pred)
    sizes = tmp_path / "sizes.json"
    sizes.write_text(json.dumps({"b": [2560, 1440]}))
    with pytest.raises(LaneFormatError, match="no size for 'a'"):
        ev.evaluate_files(tmp_path, pred, image_sizes=sizes)
    (tmp_path / "valid" / "labels" / "a.lines.json").unlink()
    sizes.write_text(json.dumps({"a": [2560, 1440]}))
    with pytest.raises(LaneFormatError, match=r"a\.lines\.json: label file not found \(listed at .*valid\.txt:1\)"):
        ev.evaluate_files(tmp_path, pred, image_sizes=sizes)
    with pytest.raises(LaneFormatError, match="--pred is not a folder"):
        ev.evaluate_files(tmp_path, tmp_path / "nope", image_sizes=sizes)
    with pytest.raises(ValueError, match="unknown CurveLanes scorer 'vega'"):
        ev.evaluate_files(tmp_path, pred, image_sizes=sizes, impl="vega")


def test_result_outputs() -> None:
    gt = [_frame([LANE_A, LANE_B])]
    pred = [_frame([[(x + 30, y) for x, y in LANE_A]])]
    r = ev.evaluate(gt, pred, iou_thresholds="0.3:0.7:0.2")
    assert r.thresholds == (0.3, 0.5, 0.7)
    m = r.metrics()
    assert m["impl"] == "condlanenet" and set(m["iou"]) == {"0.3", "0.5", "0.7"} and "mF1" in m
    json.dumps(m, allow_nan=False)
    rows = r.per_frame_rows()
    assert rows[0]["image_path"] == "valid/images/a.jpg" and rows[0]["gt_lanes"] == 2
    assert [row["iou"] for row in r.summary_rows()] == [0.3, 0.5, 0.7]
    assert list(r.to_frame()["TP"]) == [row["TP"] for row in r.summary_rows()]
    assert "f1_measure" in r.official_text() and "pr_num" in r.official_text()
    assert "Fmeasure:" in ev.evaluate(gt, pred, impl="ufldv2").official_text()
    assert "LaneMetricCore" in r.format() and "mF1" in r.format()


def test_table_and_validation_hooks() -> None:
    gt = [_frame([LANE_A, LANE_B])]
    m = ev.evaluate(gt, gt).metrics()
    assert ev.table_metrics(m) == {"f1": pytest.approx(100.0), "precision": pytest.approx(100.0),
                                   "recall": pytest.approx(100.0)}
    assert ev.table_metrics({"groups": {}}) is None
    v = ev.validation_metrics(gt, gt)
    assert list(v)[0] == "f1" and v["tp"] == 2.0


# ---------------------------------------------------------------------------------------------------------------
# the command line


def test_cli_evaluate_and_convert(cases: Path, tmp_path: Path, capsys) -> None:
    from lanebench.cli import main

    gt, pred = cases / "cases" / "gt", cases / "cases" / "pred" / "shift_30"
    out, per_frame = tmp_path / "m.json", tmp_path / "pf.jsonl"
    assert main(["evaluate", "curvelanes", "--gt", str(gt), "--pred", str(pred), "--image-sizes",
                 str(gt / "image_sizes.json"), "--iou", "0.5", "0.3", "--json", str(out), "--per-frame",
                 str(per_frame)]) == 0
    assert "238" in capsys.readouterr().out
    doc = json.loads(out.read_text())
    assert doc["benchmark"] == "curvelanes" and doc["metrics"]["iou"]["0.5"]["tp"] == 238
    assert doc["metrics"]["iou"]["0.3"]["tp"] == 487
    rows = [json.loads(line) for line in per_frame.read_text().splitlines()]
    assert len(rows) == 114 and rows[0]["image_path"].startswith("valid/images/")
    assert main(["evaluate", "curvelanes", "--gt", str(gt), "--pred", str(pred), "--impl", "ufldv2"]) == 0
    assert " 256 " in capsys.readouterr().out  # GT/image_sizes.json stands in for the absent images
    index = tmp_path / "cl.jsonl"
    assert main(["convert", "curvelanes", "--root", str(gt), "--split", "valid", "--out", str(index),
                 "--image-sizes", str(gt / "image_sizes.json"), "--no-progress"]) == 0
    assert "wrote 114 frames" in capsys.readouterr().out


def test_cli_reports_an_original_crash_in_one_line(cases: Path, capsys) -> None:
    from lanebench.cli import main

    gt = cases / "cases" / "gt"
    code = main(["evaluate", "curvelanes", "--gt", str(gt), "--pred", str(cases / "cases" / "pred" / "three_points")])
    err = capsys.readouterr().err
    assert code == 1 and len(err.strip().splitlines()) == 1
    assert "3cc37aeaeb65e7ec66c1de6f794122fd.lines.json" in err and "cannot convert float NaN to integer" in err


# ---------------------------------------------------------------------------------------------------------------
# synthetic CurveLanes end to end


def test_synthetic_perfect_predictions_score_one_under_every_impl(tmp_path: Path) -> None:
    from lanebench.cli import main
    from lanebench.synth import generate

    root = tmp_path / "synth"
    summary = generate("curvelanes", root, frames=None, splits={"valid": 10}, seed=4)
    assert summary.frames == 10 and summary.lanes > 40
    frames = list(conv.read_dataset(root, split="valid"))  # sizes from the JPEG headers
    assert {f.image_size for f in frames} == set(conv.IMAGE_SIZES)
    assert max(f.num_lanes for f in frames) >= 5
    pred = conv.write_prediction_files(frames, tmp_path / "pred")
    for impl in ev.IMPLS:
        c = ev.evaluate_files(root, pred, impl=impl, iou_thresholds=THRESHOLDS).get(0.75)
        assert (c.fp, c.fn, c.f1) == (0, 0, 1.0), impl
    shifted = [f.replace(lanes=[lane + [40.0, 0.0] for lane in f.lanes]) for f in frames]
    assert ev.evaluate(frames, shifted).get(0.5).f1 < 1.0
    assert main(["evaluate", "curvelanes", "--gt", str(root), "--pred", str(pred), "--impl", "ufldv2"]) == 0


def test_show_matches_uses_the_lanes_the_scorer_read(cases: Path) -> None:
    import argparse

    gt = cases / "cases" / "gt"
    for impl in ev.IMPLS:
        args = argparse.Namespace(gt=str(gt), pred=str(cases / "cases" / "pred" / "one_point"), iou=0.5, impl=impl,
                                  image_sizes=str(gt / "image_sizes.json"), split="valid", root=None)
        matches, what = ev.show_matches(args)
        assert len(matches) == 114 and "CurveLanes" in what
        result = ev.evaluate_files(gt, args.pred, impl=impl, image_sizes=args.image_sizes)
        for (m, image), fs in zip(matches, result.frames, strict=True):
            # condlanenet drops the 1-point predictions before scoring, the others keep them
            assert (len(m.gt_lanes), len(m.pred_lanes)) == (fs.num_gt, fs.num_pred)
            assert (m.tp, m.fp, m.fn) == (fs.tp_at(0.5), fs.num_pred - fs.tp_at(0.5), fs.num_gt - fs.tp_at(0.5))
            assert image.endswith(fs.image_path)


def test_quirk_nan_string_is_read_then_crashes_the_drawing(tmp_path: Path) -> None:
    # parse_anno's float('nan') accepts the token; the NaN reaches calc_iou's int() only when the image is drawn
    lane = [(float(100 + 40 * i), float(1400 - 50 * i)) for i in range(5)]
    pred = _write_case(tmp_path, [lane], [lane])
    label = tmp_path / "valid" / "labels" / "a.lines.json"
    doc = json.loads(label.read_text())
    doc["Lines"][0][2]["x"] = "nan"
    label.write_text(json.dumps(doc))
    with pytest.raises(OriginalCrash, match=r"a\.lines\.json: ground-truth lane 0 has a NaN coordinate"):
        ev.evaluate_files(tmp_path, pred)
    (pred / "a.lines.json").write_text('{"Lines": []}')
    assert ev.evaluate_files(tmp_path, pred).get(0.5).fn == 1


def test_workers_change_no_number_and_the_earliest_crash_wins(cases: Path) -> None:
    gt = cases / "cases" / "gt"
    run = dict(iou_thresholds=THRESHOLDS, image_sizes=gt / "image_sizes.json")
    one = ev.evaluate_files(gt, cases / "cases" / "pred" / "noise_20", **run)
    two = ev.evaluate_files(gt, cases / "cases" / "pred" / "noise_20", workers=2, **run)
    assert two.per_frame_rows() == one.per_frame_rows()
    with pytest.raises(OriginalCrash, match="3cc37aeaeb65e7ec66c1de6f794122fd") as info:
        ev.evaluate_files(gt, cases / "cases" / "pred" / "three_points", workers=2, **run)
    assert info.value.original == "ValueError"


def test_table_with_the_published_rows(cases: Path, tmp_path: Path, capsys) -> None:
    from lanebench.cli import main

    gt = cases / "cases" / "gt"
    ours = tmp_path / "ours.json"
    assert main(["evaluate", "curvelanes", "--gt", str(gt), "--pred", str(cases / "cases" / "pred" / "noise_5"),
                 "--json", str(ours)]) == 0
    published = Path(__file__).parent / "data" / "paper_tables" / "published_curvelanes.json"
    capsys.readouterr()
    assert main(["table", "--benchmark", "curvelanes", str(published), f"noise 5={ours}"]) == 0
    out = capsys.readouterr().out
    for row in ("| CondLaneNet-S (ResNet-18)  |     85.09 |", "| UFLDv2 (ResNet-34)         |     81.34 |",
                "| CLRerNet (DLA-34)          |     86.47 |"):
        assert row in out
    # the fixture's noise_5 case: 561 TP of 571 predicted and 572 annotated lanes
    assert "| noise 5                    | **98.16** |    98.25 |      98.08 |" in out
