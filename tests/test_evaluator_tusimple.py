"""TuSimple evaluator: every official case, the real-data reference numbers, one test per quirk, hypothesis."""

from __future__ import annotations

import json
import random
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lanebench.converters import tusimple as conv
from lanebench.errors import LaneFormatError
from lanebench.evaluators import tusimple as ev
from lanebench.evaluators import tusimple_kernel as kernel
from lanebench.evaluators.tusimple_files import read_submission
from lanebench.evaluators.tusimple_rules import MSG_COUNT, MSG_FORMAT, MSG_KEYS, MSG_UNKNOWN
from lanebench.frame import Frame

TOL = 1e-12
FIXTURES = Path(__file__).resolve().parents[2] / "shared" / "fixtures"
EXPECTED = FIXTURES / "official" / "expected" / "tusimple"
CASES = sorted(p.stem for p in EXPECTED.glob("*.json")) or ["<fixtures absent>"]
ERRORS = sorted(p.stem for p in (EXPECTED / "errors").glob("*.json")) or ["<fixtures absent>"]
ROWS = list(range(160, 720, 10))


def _expected(shared: Path, name: str) -> tuple[dict, Path, Path]:
    path = shared / "official" / "expected" / "tusimple" / f"{name}.json"
    if not path.is_file():
        pytest.skip(f"no expected output {path}")
    d = json.loads(path.read_text())
    return d, shared / "official" / d["pred"], shared / "official" / d["gt"]


def _files(tmp: Path, gt: list[dict], pred: list[dict]) -> tuple[Path, Path]:
    g, p = tmp / "gt.json", tmp / "pred.json"
    g.write_text("".join(json.dumps(r) + "\n" for r in gt))
    p.write_text("".join(json.dumps(r) + "\n" for r in pred))
    return p, g


def _score(tmp: Path, gt_lanes: list, pred_lanes: list, *, rows=ROWS, run_time=10.0, params=ev.OFFICIAL):
    """One frame through the file path; returns its FrameScore."""
    p, g = _files(tmp, [{"raw_file": "a.jpg", "lanes": gt_lanes, "h_samples": rows}],
                  [{"raw_file": "a.jpg", "lanes": pred_lanes, "run_time": run_time}])
    return ev.evaluate_files(g, p, params=params).frames[0]


def _lane(x0: float, slope: float = 0.0, rows=ROWS) -> list:
    return [int(round(x0 + slope * (y - rows[0]))) for y in rows]


# ------------------------------------------------------------------------------------------- official cases
@pytest.mark.parametrize("name", CASES)
def test_official_case(shared_fixtures, name):
    d, pred, gt = _expected(shared_fixtures, name)
    off = d["official"]
    r = ev.evaluate_files(gt, pred)
    m = off["metrics"]
    assert abs(r.accuracy - m["Accuracy"]) <= TOL and abs(r.fp - m["FP"]) <= TOL and abs(r.fn - m["FN"]) <= TOL
    assert abs(r.f1_rates - off["derived"]["F1_rates"]) <= TOL
    assert abs(r.f1_clrnet - off["derived"]["F1_clrnet"]) <= TOL
    assert r.official_text() == off["stdout"]  # the very line lane.py printed
    if "per_frame" in off:
        assert [f.image_path for f in r.frames] == [x["raw_file"] for x in off["per_frame"]]
        for f, x in zip(r.frames, off["per_frame"], strict=True):
            assert abs(f.acc - x["acc"]) <= TOL and abs(f.fp - x["fp"]) <= TOL and abs(f.fn - x["fn"]) <= TOL
    # LaneATT's copy differs only in its 20 s run-time limit
    la = d["laneatt"]["metrics"]
    r2 = ev.evaluate_files(gt, pred, params=ev.LANEATT)
    assert abs(r2.accuracy - la["Accuracy"]) <= TOL and abs(r2.fp - la["FP"]) <= TOL and abs(r2.fn - la["FN"]) <= TOL
    # the frames path and the record-by-record reading path give the same floats
    gt_frames = list(conv.read_label_file(gt))
    rows = {f.image_path: f.attrs["h_samples"] for f in gt_frames}
    r3 = ev.evaluate(gt_frames, conv.read_label_file(pred, h_samples=rows))
    assert (r3.accuracy, r3.fp, r3.fn) == (r.accuracy, r.fp, r.fn)
    assert r3.frames == r.frames
    s_fast, s_slow = (kernel.score(read_submission(str(pred), str(gt), fast=f).batch) for f in (True, False))
    for key in ("acc", "fp", "fn", "line_acc", "best", "thresh"):
        np.testing.assert_array_equal(getattr(s_fast, key), getattr(s_slow, key))


@pytest.mark.parametrize("name", ERRORS)
def test_official_error_case(shared_fixtures, name):
    d, pred, gt = _expected(shared_fixtures, f"errors/{name}")
    off = d["official"]
    if "error" in off:
        with pytest.raises(ev.OfficialCheckError) as info:
            ev.evaluate_files(gt, pred)
        assert info.value.message == off["error"]
        assert info.value.path == str(pred)
        with pytest.raises(ev.OfficialCheckError) as slow:
            read_submission(str(pred), str(gt), fast=False)
        assert (slow.value.message, slow.value.line) == (info.value.message, info.value.line)
    else:  # accepted by lane.py (a frame predicted twice, another never)
        r = ev.evaluate_files(gt, pred)
        assert r.official_text() == off["stdout"]


@pytest.mark.parametrize(("name", "line"), [("not_json", 37), ("trailing_blank_line", 38), ("missing_run_time", 2),
                                            ("unknown_raw_file", 3), ("wrong_lane_length", 1)])
def test_official_errors_name_the_line(shared_fixtures, name, line):
    _, pred, gt = _expected(shared_fixtures, f"errors/{name}")
    with pytest.raises(ev.OfficialCheckError) as info:
        ev.evaluate_files(gt, pred)
    assert info.value.line == line
    assert str(info.value).startswith(f"{pred}:{line}: ")


def test_real_lanenet_prediction_reference_numbers(shared_fixtures, tmp_path):
    # VALIDATION.md: gadm21's LaneNet prediction for the first test frame against its line of test_label.json
    real = shared_fixtures / "real" / "tusimple"
    gt_line = (real / "oddities" / "mohtashimbutt_test_baseline_TRUNCATED_copy_of_test_label.json").read_text()
    gt = tmp_path / "gt.json"
    gt.write_text(gt_line.splitlines(keepends=True)[0])
    pred = real / "predictions" / "gadm21_lanenet" / "pred_file.json"
    r = ev.evaluate_files(gt, pred)
    assert (r.accuracy, r.fp, r.fn) == (0.0, 0.0, 1.0)  # run_time 1000 > 200
    assert r.frames[0].rule == "run_time"
    rec = json.loads(pred.read_text())
    zero = tmp_path / "pred0.json"
    zero.write_text(json.dumps({**rec, "run_time": 0}) + "\n")
    r0 = ev.evaluate_files(gt, zero)
    assert abs(r0.accuracy - 0.9196428571428571) <= TOL and r0.fp == 0.0 and abs(r0.fn - 0.25) <= TOL


# ------------------------------------------------------------------------------------------- quirks, one each
def test_quirk_negative_fp_when_one_prediction_serves_two_gt_lanes(tmp_path):
    # lane.py has no one-to-one matching: one prediction between two GT lanes 8 px apart matches both
    f = _score(tmp_path, [_lane(400), _lane(408)], [_lane(404)])
    assert (f.matched, f.fp_count, f.fp) == (2, -1, -1.0)


def test_quirk_accuracy_and_fn_above_one_with_six_gt_lanes(tmp_path):
    gt = [_lane(100 + 150 * i) for i in range(6)]
    assert _score(tmp_path, gt, gt).acc == 1.25  # 6 - 1 (lowest forgiven) = 5 lanes / 4
    assert _score(tmp_path, gt, []).fn == 1.25  # 6 - 1 (one FN forgiven) = 5 / 4


def test_quirk_more_than_four_lanes_forgives_one_fn_and_the_lowest_accuracy(tmp_path):
    gt = [_lane(100 + 200 * i) for i in range(5)]
    f = _score(tmp_path, gt, gt[:4])
    assert (f.fn_count, f.fn) == (0, 0.0)
    assert f.acc == sum(f.line_accs[:4]) / 4  # the unmatched lane's accuracy is the one subtracted


def test_quirk_rows_missing_in_both_count_as_correct(tmp_path):
    gt = [-2] * 20 + _lane(500, 0.5)[20:]
    f = _score(tmp_path, [gt], [[-2] * len(ROWS)])
    assert f.line_accs == (20 / len(ROWS),)  # the 20 rows missing in both are "correct"
    assert _score(tmp_path, [[-2] * len(ROWS)], [[-2] * len(ROWS)]).line_accs == (1.0,)  # all -2 matches all -2


def test_quirk_any_negative_x_is_missing(tmp_path):
    gt = [_lane(300, 1.0)]
    a = _score(tmp_path, gt, [[-2] * 30 + _lane(300, 1.0)[30:]])
    b = _score(tmp_path, gt, [[-7] * 30 + _lane(300, 1.0)[30:]])
    c = _score(tmp_path, gt, [[float("nan")] * 30 + _lane(300, 1.0)[30:]])  # NaN < 0 is false, yet it is missing
    assert a.line_accs == b.line_accs == c.line_accs == (26 / 56,)


def test_quirk_threshold_is_strict_and_grows_with_the_angle(tmp_path):
    vertical = [_lane(600)]
    assert _score(tmp_path, vertical, [_lane(620)]).line_accs == (0.0,)  # |d| = 20 is not < 20
    assert _score(tmp_path, vertical, [_lane(619)]).line_accs == (1.0,)
    slanted = _score(tmp_path, [_lane(100, 1.0)], [_lane(126, 1.0)])  # slope 1: threshold 20 * sqrt(2)
    assert slanted.line_accs == (1.0,) and abs(slanted.thresholds[0] - 20 * 2 ** 0.5) < 1e-9


def test_quirk_a_three_four_five_slope_takes_lapacks_last_bits(tmp_path):
    # slope 3/4 -> threshold 25 in real numbers; sklearn's solve lands at 25.000000000000004, so a 25 px miss counts
    rows = [240, 260, 280, 300]
    gt = [_lane(100, 0.75, rows)]
    f = _score(tmp_path, gt, [_lane(125, 0.75, rows)], rows=rows)
    assert f.thresholds == (25.000000000000004,) and f.line_accs == (1.0,)
    closed = kernel.thresholds(np.array(gt, dtype=float), np.array([rows], dtype=float), 20)
    assert closed.tolist() == [25.0]  # the closed form alone would have said 0.0


def test_quirk_pt_thresh_boundary_counts_as_matched(tmp_path):
    rows = list(range(240, 640, 20))  # 20 rows: 17 hits give exactly 0.85
    gt = _lane(300, 0.2, rows)
    pred = [x if i < 17 else x + 100 for i, x in enumerate(gt)]
    f = _score(tmp_path, [gt], [pred], rows=rows)
    assert f.line_accs == (0.85,) and f.matched == 1 and f.fn == 0.0


def test_quirk_run_time_rule(tmp_path):
    gt = [_lane(300), _lane(700)]
    assert (_score(tmp_path, gt, gt, run_time=200.0).acc, _score(tmp_path, gt, gt, run_time=200).fn) == (1.0, 0.0)
    f = _score(tmp_path, gt, gt, run_time=200.5)
    assert (f.acc, f.fp, f.fn, f.rule) == (0.0, 0.0, 1.0, "run_time")
    assert _score(tmp_path, gt, gt, run_time=201.0, params=ev.LANEATT).acc == 1.0  # LaneATT's copy: 20000 ms
    assert _score(tmp_path, gt, gt, run_time=float("nan")).acc == 1.0  # NaN > 200 is false
    assert _score(tmp_path, gt, gt, run_time=True).acc == 1.0  # a bool compares as 1


def test_quirk_too_many_predictions_scores_zero_even_without_gt(tmp_path):
    gt = [_lane(300)]
    assert _score(tmp_path, gt, [_lane(300)] * 3).rule == ""  # len(gt) + 2 is still fine
    f = _score(tmp_path, gt, [_lane(300)] * 4)
    assert (f.acc, f.fp, f.fn, f.rule) == (0.0, 0.0, 1.0, "too_many_lanes")
    f = _score(tmp_path, [], [_lane(300)] * 3)
    assert (f.fp, f.fn) == (0.0, 1.0)  # FN 1 although there is no GT lane


def test_quirk_frame_without_gt_lanes(tmp_path):
    assert (lambda f: (f.acc, f.fp, f.fn))(_score(tmp_path, [], [_lane(300)])) == (0.0, 1.0, 0.0)
    assert (lambda f: (f.acc, f.fp, f.fn))(_score(tmp_path, [], [])) == (0.0, 0.0, 0.0)


def test_quirk_best_prediction_may_serve_several_lanes_and_first_wins_ties(tmp_path):
    f = _score(tmp_path, [_lane(400), _lane(900)], [_lane(405), _lane(403), _lane(2000)])
    assert f.best_pred == (0, 0) and f.matched == 1 and f.fp_count == 2


def test_quirk_x_values_are_read_only_when_the_frame_is_compared(tmp_path):
    words = ["a"] * len(ROWS)
    assert _score(tmp_path, [], [words]).fp == 1.0  # no GT lane: lane.py never reads the values
    assert _score(tmp_path, [_lane(300)], [words], run_time=500).rule == "run_time"
    with pytest.raises(ev.OfficialCheckError) as info:
        _score(tmp_path, [_lane(300)], [words])
    assert info.value.message == MSG_FORMAT


def test_quirk_what_lane_py_accepts_is_accepted(tmp_path):
    gt = [_lane(300)]
    assert _score(tmp_path, gt, [[True] + _lane(300)[1:]]).line_accs == (55 / 56,)  # true is 1
    assert _score(tmp_path, gt, [[10 ** 30] + _lane(300)[1:]]).line_accs == (55 / 56,)  # any int size
    assert _score(tmp_path, gt, [[float("inf")] + _lane(300)[1:]]).line_accs == (55 / 56,)
    assert _score(tmp_path, gt, [[300.25] * len(ROWS)]).line_accs == (1.0,)  # floats
    assert _score(tmp_path, gt, {}).n_pred == 0  # an empty object iterates as no lanes


@pytest.mark.parametrize(
    ("pred", "message"),
    [
        ({"raw_file": "a.jpg", "lanes": [[1, 2]], "run_time": 1.0}, MSG_FORMAT),  # wrong length
        ({"raw_file": "a.jpg", "lanes": [5], "run_time": 1.0}, MSG_FORMAT),  # a lane that is not a list
        ({"raw_file": "a.jpg", "lanes": 5, "run_time": 1.0}, MSG_FORMAT),
        ({"raw_file": "a.jpg", "lanes": [], "run_time": "1"}, MSG_FORMAT),  # py3 cannot compare '1' > 200
        ({"raw_file": "a.jpg", "lanes": [[None] * 56], "run_time": 1.0}, MSG_FORMAT),
        ({"raw_file": "b.jpg", "lanes": [], "run_time": 1.0}, MSG_UNKNOWN),
        ({"raw_file": "a.jpg", "lanes": []}, MSG_KEYS),
        (["raw_file"], MSG_KEYS),  # lane.py tests membership, which a list supports
    ],
)
def test_rejected_predictions_give_the_official_message(tmp_path, pred, message):
    p, g = _files(tmp_path, [{"raw_file": "a.jpg", "lanes": [_lane(300)], "h_samples": ROWS}], [pred])
    with pytest.raises(ev.OfficialCheckError) as info:
        ev.evaluate_files(g, p)
    assert info.value.message == message and info.value.line == 1


def test_first_bad_line_decides_the_message(tmp_path):
    gt = [{"raw_file": n, "lanes": [_lane(300)], "h_samples": ROWS} for n in ("a.jpg", "b.jpg")]
    pred = [{"raw_file": "a.jpg", "lanes": [[1]], "run_time": 1.0}, {"raw_file": "zzz", "lanes": [], "run_time": 1}]
    p, g = _files(tmp_path, gt, pred)
    with pytest.raises(ev.OfficialCheckError) as info:
        ev.evaluate_files(g, p)
    assert (info.value.message, info.value.line) == (MSG_FORMAT, 1)
    p, g = _files(tmp_path, gt, pred[:1])
    with pytest.raises(ev.OfficialCheckError, match=MSG_COUNT):
        ev.evaluate_files(g, p)


def test_missing_prediction_file_is_a_load_failure(tmp_path):
    with pytest.raises(ev.OfficialCheckError, match="Fail to load json file of the prediction"):
        ev.evaluate_files(tmp_path / "gt.json", tmp_path / "nope.json")


@pytest.mark.parametrize(
    ("gt_line", "reason"),
    [
        ('{"raw_file": "a.jpg", "lanes": [[1, 2]], "h_samples": [1, 2, 3]}', "lane 0 has 2 values but h_samples has 3"),
        ('{"raw_file": "a.jpg", "lanes": []}', "lacks key 'h_samples'"),
        ('{"raw_file": "a.jpg", "lanes": [[NaN]], "h_samples": [1]}', "lane 0 value 0 is not a finite number"),
        ('{"raw_file": "a.jpg", "lanes": [["x"]], "h_samples": [1]}', "not a number"),
        ('{"raw_file": "a.jpg", ', "not valid JSON"),
    ],
)
def test_malformed_ground_truth_names_file_and_line(tmp_path, gt_line, reason):
    g = tmp_path / "gt.json"
    g.write_text('{"raw_file": "b.jpg", "lanes": [], "h_samples": [1]}\n' + gt_line + "\n")
    p = tmp_path / "p.json"
    p.write_text("")
    with pytest.raises(LaneFormatError, match=r"gt\.json:2: .*" + reason):
        ev.evaluate_files(g, p)


# ------------------------------------------------------------------------------------------- frames API
def test_evaluate_frames_checks_like_lane_py():
    gt = [Frame("a.jpg", (720, 1280), [[(10, 240), (11, 250)]], attrs={"h_samples": [240, 250]})]
    pred = Frame("a.jpg", (720, 1280), [[(12, 240), (13, 250)]], attrs={"run_time": 3.0})
    assert ev.evaluate(gt, [pred]).accuracy == 1.0
    with pytest.raises(ev.OfficialCheckError, match=MSG_KEYS):
        ev.evaluate(gt, [pred.replace(attrs={})])
    with pytest.raises(ev.OfficialCheckError, match=MSG_UNKNOWN):
        ev.evaluate(gt, [pred.replace(image_path="b.jpg")])
    with pytest.raises(ev.OfficialCheckError, match=MSG_COUNT):
        ev.evaluate(gt, [pred, pred])
    with pytest.raises(ev.OfficialCheckError, match=MSG_FORMAT):
        ev.evaluate(gt, [pred.replace(attrs={"run_time": [3.0]})])  # the readme's "list of floats": py3 fails
    off_rows = pred.replace(lanes=[[(12, 245)]])
    with pytest.raises(LaneFormatError, match="not one of the rows"):
        ev.evaluate(gt, [off_rows])
    assert ev.evaluate(gt, [pred.replace(lanes=[[(12, 235), (14, 255)]])], interpolate=True).frames[0].line_accs == (
        1.0,)


def test_result_merge_split_and_order(shared_fixtures, tmp_path):
    _, pred, gt = _expected(shared_fixtures, "mixed")
    whole = ev.evaluate_files(gt, pred)
    g_lines, p_lines = gt.read_text().splitlines(), pred.read_text().splitlines()
    parts = []
    for lo, hi in ((0, 10), (10, 25), (25, len(g_lines))):
        (tmp_path / "g.json").write_text("\n".join(g_lines[lo:hi]) + "\n")
        (tmp_path / "p.json").write_text("\n".join(p_lines[lo:hi]) + "\n")
        parts.append(ev.evaluate_files(tmp_path / "g.json", tmp_path / "p.json"))
    merged = parts[0].merge(*parts[1:])
    assert merged == whole and (parts[0] + parts[1] + parts[2]) == whole
    shuffled = p_lines[:]
    random.Random(3).shuffle(shuffled)
    (tmp_path / "p.json").write_text("\n".join(shuffled) + "\n")
    r = ev.evaluate_files(gt, tmp_path / "p.json")
    assert abs(r.accuracy - whole.accuracy) <= TOL and abs(r.fp - whole.fp) <= TOL and abs(r.fn - whole.fn) <= TOL
    assert sorted(r.frames, key=lambda f: f.image_path) == sorted(whole.frames, key=lambda f: f.image_path)
    with pytest.raises(ValueError, match="different parameters"):
        whole.merge(ev.evaluate_files(gt, pred, params=ev.LANEATT))


def test_result_views(shared_fixtures):
    _, pred, gt = _expected(shared_fixtures, "extra_three")
    r = ev.evaluate_files(gt, pred)
    m = r.metrics()
    assert (m["frames"], m["gt_frames"], m["too_many_lanes_rule"]) == (37, 37, 37)
    df = r.to_frame()  # the summary rows, as for every benchmark
    assert len(df) == 1 and df["too_many_lanes_rule"].tolist() == [37] and list(df.columns) == list(m)
    assert sum(row["rule"] == "too_many_lanes" for row in r.per_frame_rows()) == 37
    text = r.format()
    assert "Accuracy" in text and "37 frame(s) scored (0, 0, 1) because more than len(gt) + 2" in text
    rows = list(r.per_frame_rows())
    assert rows[0]["image_path"] == r.frames[0].image_path and json.dumps(rows)


def test_official_output_uses_ujson_float_format():
    f = ev.FrameScore("a.jpg", 1e-5 * 3, 0.0, 0.0, 1, 1)
    assert ev.Result((f,), 3).official_text().startswith('[{"name":"Accuracy","value":1e-5,"order":"desc"}')


def test_f1_conventions():
    assert ev.f1_rates(0.0356, 0.0301) == pytest.approx(0.9671, abs=5e-5)  # LaneATT README, ResNet-18
    assert ev.f1_rates(1.0, 1.0) == 0.0 and ev.f1_clrnet(1.0, 1.0) == 0.0
    assert ev.f1_clrnet(0.0, 0.979730) == pytest.approx(0.671202, abs=1e-6)  # an empty submission


def test_evaluator_does_not_import_torch():
    code = "import lanebench.evaluators.tusimple, sys; assert 'torch' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


# ------------------------------------------------------------------------------------------- differential
def _reference_bench(pred: np.ndarray, gt: np.ndarray, rows: np.ndarray, run_time: float) -> tuple:
    """LaneEval.bench written out plainly from ../shared/specs/evaluators.md, one frame at a time."""
    if run_time > 200 or len(pred) > len(gt) + 2:
        return 0.0, 0.0, 1.0
    line_accs, matched = [], 0
    for g in gt:
        keep = g >= 0
        if keep.sum() > 1:  # sklearn: centre with np.average, solve with LAPACK gelsd
            x = rows[keep][:, None] - np.average(rows[keep][:, None], axis=0)
            y = g[keep] - np.average(g[keep])
            theta = np.arctan(np.linalg.lstsq(x, y, rcond=None)[0][0])
        else:
            theta = 0
        thresh = 20 / np.cos(theta)
        gg = np.where(g >= 0, g, -100)
        accs = [np.sum(np.abs(np.where(p >= 0, p, -100) - gg) < thresh) / len(g) for p in pred]
        best = max(accs) if accs else 0.0
        matched += best >= 0.85
        line_accs.append(best)
    fn = len(gt) - matched
    if len(gt) > 4 and fn > 0:
        fn -= 1
    s = sum(line_accs)
    if len(gt) > 4:
        s -= min(line_accs)
    return (s / max(min(4, len(gt)), 1), (len(pred) - matched) / len(pred) if len(pred) else 0.0,
            fn / max(min(len(gt), 4), 1))


@st.composite
def frames(draw):
    step = draw(st.sampled_from([10, 20]))
    n_rows = draw(st.integers(2, 30))
    rows = np.arange(160, 160 + step * n_rows, step, dtype=np.float64)
    slope = st.sampled_from([0.0, 0.75, -0.75, 1.05, 0.5, 2.4]) | st.floats(-3, 3)
    gt = []
    for _ in range(draw(st.integers(0, 6))):
        x = np.round(draw(st.floats(0, 1280)) + draw(slope) * (rows - rows[0]))
        x[np.asarray(draw(st.lists(st.booleans(), min_size=n_rows, max_size=n_rows)))] = -2
        gt.append(x)
    pred = []
    for _ in range(draw(st.integers(0, 8))):
        base = gt[draw(st.integers(0, len(gt) - 1))] if gt and draw(st.booleans()) else np.full(n_rows, 600.0)
        shift = draw(st.sampled_from([0.0, 19.0, 20.0, -20.0, 25.0, 29.0, 52.0]) | st.floats(-60, 60))
        p = np.where(base >= 0, base + shift, -2.0)
        if draw(st.booleans()):
            p = np.round(p)
        pred.append(p)
    run_time = draw(st.sampled_from([1.0, 200.0, 200.5]))
    return np.array(gt).reshape(-1, n_rows), np.array(pred).reshape(-1, n_rows), rows, run_time


@settings(max_examples=200, deadline=None)
@given(st.lists(frames(), min_size=1, max_size=6))
def test_kernel_equals_a_plain_per_frame_reference(data):
    s = kernel.score(kernel.pack(*zip(*data, strict=True)))
    for i, (gt, pred, rows, run_time) in enumerate(data):
        assert (s.acc[i], s.fp[i], s.fn[i]) == _reference_bench(pred, gt, rows, run_time)


@settings(max_examples=50, deadline=None)
@given(st.lists(frames(), min_size=1, max_size=5))
def test_random_valid_files_never_crash_and_perfect_scores_f1_one(tmp_path_factory, data):
    tmp = tmp_path_factory.mktemp("h")
    gt = [{"raw_file": f"{i}.jpg", "lanes": g.astype(int).tolist(), "h_samples": r.astype(int).tolist()}
          for i, (g, _, r, _) in enumerate(data)]
    pred = [{"raw_file": f"{i}.jpg", "lanes": p.tolist(), "run_time": t} for i, (_, p, _, t) in enumerate(data)]
    r = ev.evaluate_files(*_files(tmp, gt, pred)[::-1])
    assert len(r.frames) == len(data) and np.isfinite([r.accuracy, r.fp, r.fn, r.f1_rates, r.f1_clrnet]).all()
    perfect = [{"raw_file": g["raw_file"], "lanes": g["lanes"], "run_time": 5.0} for g in gt]
    r = ev.evaluate_files(*_files(tmp, gt, perfect)[::-1])
    assert (r.fp, r.fn, r.f1_rates, r.f1_clrnet) == (0.0, 0.0, 1.0, 1.0)


def test_written_predictions_are_what_lane_py_reads(shared_fixtures, tmp_path):
    cases = shared_fixtures / "official" / "cases" / "tusimple"
    gt = list(conv.read_label_file(cases / "gt.json"))
    # predictions from elsewhere: points between the GT rows, sampled back onto them by the writer
    preds = [g.replace(lanes=[lane + [0.0, 5.0] for lane in g.lanes], attrs={"run_time": 7.0}) for g in gt]
    out = tmp_path / "pred.json"
    conv.write_predictions(preds, out, gt, interpolate=True)
    r = ev.evaluate_files(cases / "gt.json", out)
    assert ev.evaluate(gt, preds, interpolate=True) == r
    assert r.fp == 0.0 and r.fn == 0.0  # a 5 px step in y moves x by less than the threshold


def test_results_and_errors_cross_process_boundaries(shared_fixtures):
    import pickle

    _, pred, gt = _expected(shared_fixtures, "mixed")
    r = ev.evaluate_files(gt, pred)
    assert pickle.loads(pickle.dumps(r)) == r
    err = ev.OfficialCheckError("p.json", 3, MSG_FORMAT, "x.jpg")
    back = pickle.loads(pickle.dumps(err))
    assert (back.path, back.line, back.message, str(back)) == ("p.json", 3, MSG_FORMAT, str(err))


# ------------------------------------------------------------------------------------------- orjson parsing
def _outcome(g: Path, p: Path):
    try:
        r = ev.evaluate_files(g, p)
    except Exception as exc:  # noqa: BLE001 - the outcome compared is whatever lane.py's rules give
        return type(exc).__name__, str(exc)
    return r.summary_rows(), [(f.tp, f.fp, f.fn) for f in r.frames] if hasattr(r.frames[0], "tp") else len(r.frames)


_BIG = "123456789012345678901234567890"  # beyond 64 bits: orjson would give a float, json.loads an int
_TRICKY = {  # name: (GT line, prediction line); {lane} is a plain lane, {rows} the h_samples
    "plain": ('{{"raw_file": "a.jpg", "lanes": [{lane}], "h_samples": {rows}}}',
              '{{"raw_file": "a.jpg", "lanes": [{lane}], "run_time": 10}}'),
    "big int in a predicted lane": (None, '{{"raw_file": "a.jpg", "lanes": [[' + _BIG + ', {tail}]], "run_time": 10}}'),
    "big int in a GT lane": ('{{"raw_file": "a.jpg", "lanes": [[' + _BIG + ', {tail}]], "h_samples": {rows}}}', None),
    "2**63 in a predicted lane": (None, '{{"raw_file": "a.jpg", "lanes": [[9223372036854775808, {tail}]], '
                                        '"run_time": 10}}'),
    "big int run_time": (None, '{{"raw_file": "a.jpg", "lanes": [{lane}], "run_time": ' + _BIG + '}}'),
    "1e400 run_time": (None, '{{"raw_file": "a.jpg", "lanes": [{lane}], "run_time": 1e400}}'),
    "NaN run_time": (None, '{{"raw_file": "a.jpg", "lanes": [{lane}], "run_time": NaN}}'),
    "Infinity in a lane": (None, '{{"raw_file": "a.jpg", "lanes": [[Infinity, {tail}]], "run_time": 10}}'),
    "many digits": (None, '{{"raw_file": "a.jpg", "lanes": [[300.000000000000000000000001, {tail}]], '
                          '"run_time": 10}}'),
    "-0 and -0.0": (None, '{{"raw_file": "a.jpg", "lanes": [[-0, -0.0, {tail2}]], "run_time": 10}}'),
    "lone surrogate": ('{{"raw_file": "a\\ud800.jpg", "lanes": [{lane}], "h_samples": {rows}}}',
                       '{{"raw_file": "a\\ud800.jpg", "lanes": [{lane}], "run_time": 10}}'),
    "duplicate key": (None, '{{"raw_file": "a.jpg", "lanes": [[1, 2]], "lanes": [{lane}], "run_time": 10}}'),
}


@pytest.mark.parametrize("name", sorted(_TRICKY))
def test_orjson_parsing_gives_what_json_loads_gives(tmp_path, monkeypatch, name):
    """Every line is parsed by orjson first; where its value could differ from json.loads's (integers beyond
    64 bits, NaN / Infinity / 1e400, lone surrogates) the reader falls back, so the outcome -- numbers or the
    error lane.py's rules give -- is the one of the standard parser."""
    from lanebench.evaluators import tusimple_files

    lane = _lane(300)
    fill = {"lane": json.dumps(lane), "rows": json.dumps(ROWS), "tail": ", ".join(map(str, lane[1:])),
            "tail2": ", ".join(map(str, lane[2:]))}
    gt_t, pred_t = (t if t is not None else _TRICKY["plain"][k] for k, t in enumerate(_TRICKY[name]))
    g, p = tmp_path / "gt.json", tmp_path / "pred.json"
    g.write_text(gt_t.format(**fill) + "\n", encoding="utf-8")
    p.write_text(pred_t.format(**fill) + "\n", encoding="utf-8")
    fast = _outcome(g, p)
    monkeypatch.setattr(tusimple_files, "_fast_loads", lambda text: tusimple_files._FAILED)
    assert fast == _outcome(g, p)


def test_fast_paths_refuse_numbers_orjson_may_parse_differently():
    """orjson turns an integer beyond 64 bits into a float; the fast paths take no number of magnitude >= 2**63,
    so such a record goes to the checked path, parsed again by json.loads."""
    import orjson

    from lanebench.evaluators import tusimple_files as tf

    lane = _lane(300)
    big = f'{{"raw_file": "a.jpg", "lanes": [[{_BIG}, {", ".join(map(str, lane[1:]))}]], "h_samples": {ROWS}}}'
    ok = json.dumps({"raw_file": "a.jpg", "lanes": [lane], "h_samples": ROWS})
    assert isinstance(orjson.loads(big)["lanes"][0][0], float) and isinstance(json.loads(big)["lanes"][0][0], int)
    assert tf._batch_gt_records([tf._plain_gt_parts(orjson.loads(ok))]) is not None
    assert tf._batch_gt_records([tf._plain_gt_parts(orjson.loads(big))]) is None
    gt = tf.GroundTruth(1, {"a.jpg": 0}, np.array([lane], float), np.array([0]), np.array([1]),
                        np.array([ROWS], float), np.array([len(ROWS)]))
    pred = orjson.loads(big.replace('"h_samples": ' + json.dumps(ROWS), '"run_time": 10'))
    assert tf._fast_submission([pred], gt) is None
    assert tf._fast_submission([{"raw_file": "a.jpg", "lanes": [lane], "run_time": 10}], gt) is not None
    assert tf._fast_submission([{"raw_file": "a.jpg", "lanes": [lane], "run_time": 2.0**64}], gt) is None


def _gt_outcome(path: Path):
    from lanebench.evaluators import tusimple_files as tf

    try:
        g = tf.load_ground_truth(str(path))
    except LaneFormatError as exc:
        return "error", str(exc)
    return (g.lines, g.index, g.x.tobytes(), g.off.tolist(), g.n.tolist(), g.rows.tobytes(), g.n_rows.tolist())


def _gt_line(raw: str, lanes: list, rows: list = ROWS) -> str:
    return json.dumps({"raw_file": raw, "lanes": lanes, "h_samples": rows})


_SHORT = list(range(240, 720, 10))  # 48 rows, as some TuSimple clips have
_GT_FILES = {
    "mixed row counts": [_gt_line(f"{k}.jpg", [_lane(300 + k), _lane(700)], ROWS if k % 3 else _SHORT)
                         for k in range(40)],
    "bad lane length mid-batch": [_gt_line(f"{k}.jpg", [_lane(300)] if k != 17 else [_lane(300)[:-1]])
                                  for k in range(30)],
    "string in a lane": [_gt_line(f"{k}.jpg", [_lane(300)] if k != 5 else [["x", *_lane(300)[1:]]])
                         for k in range(12)],
    "not JSON after a bad record": [_gt_line("0.jpg", [[1, 2]]), _gt_line("1.jpg", [_lane(300)]), "{oops"],
    "repeated raw_file": [_gt_line("a.jpg", [_lane(300)]), _gt_line("b.jpg", []), _gt_line("a.jpg", [_lane(500)])],
    "floats and integers": [_gt_line(f"{k}.jpg", [[x + (0.5 if k == 3 else 0) for x in _lane(300)]])
                            for k in range(8)],
    "booleans": [_gt_line("0.jpg", [_lane(300)]), _gt_line("1.jpg", [[True] * len(ROWS)]),
                 _gt_line("2.jpg", [_lane(400)])],
    "no lanes": [_gt_line(f"{k}.jpg", []) for k in range(5)],
    "NaN mid-batch": [_gt_line("0.jpg", [_lane(300)]), _gt_line("1.jpg", [[float("nan"), *_lane(300)[1:]]]),
                      _gt_line("2.jpg", [_lane(300)])],
}


@pytest.mark.parametrize("name", sorted(_GT_FILES))
def test_ground_truth_batches_read_as_record_by_record(tmp_path, monkeypatch, name):
    """Plain GT records are converted in batches; the arrays, the index and the first error are those of the
    record-by-record reading (a batch of one record) on files where a batch must fall back."""
    from lanebench.evaluators import tusimple_files as tf

    path = tmp_path / "gt.json"
    path.write_text("\n".join(_GT_FILES[name]) + "\n", encoding="utf-8")
    batched = _gt_outcome(path)
    monkeypatch.setattr(tf, "_GT_BATCH", 1)
    assert batched == _gt_outcome(path)
