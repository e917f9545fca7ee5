"""CULane evaluator: every official case at every threshold the fixtures hold, one test per quirk, KM, hypothesis.

The official C++ outputs are in ``../shared/fixtures/official/expected/culane*``.  Each variant is scored once
(``test.txt`` and the nine category lists, all thresholds in one pass) and the results are shared by the tests.
"""

from __future__ import annotations

import json
import math
import random
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lanebench.errors import LaneFormatError
from lanebench.evaluators import culane as ev
from lanebench.evaluators.culane_io import annotation_name, parse_lane_line, read_lane_file, read_list
from lanebench.evaluators.culane_km import km_match
from lanebench.evaluators.culane_raster import Rasteriser, cv_round, raster_iou
from lanebench.evaluators.culane_spline import interpolate_lane
from lanebench.frame import Frame

TOL = 1e-12
FIXTURES = Path(__file__).resolve().parents[2] / "shared" / "fixtures"
EXPECTED = FIXTURES / "official" / "expected"
CASES = sorted(p.stem for p in (EXPECTED / "culane").glob("*.json")) or ["<fixtures absent>"]
CASES_03 = sorted(p.stem for p in (EXPECTED / "culane" / "iou0.3").glob("*.json")) or ["<fixtures absent>"]
CASES_MULTI = sorted(p.stem for p in (EXPECTED / "culane_multi_iou").glob("*.json")) or ["<fixtures absent>"]
#: every threshold some fixture holds, scored in one pass
ALL_T = (0.3,) + ev.parse_iou_thresholds("0.5:0.95:0.05")
LISTS = [f"test{i}_{c}" for i, c in enumerate(ev.CATEGORIES)]


@cache
def _scored(variant: str) -> tuple[ev.Result, ev.Result]:
    """``test.txt`` and the nine category lists of one prediction variant, at every threshold (cached)."""
    data = str(FIXTURES / "official" / "cases" / "culane" / "data") + "/"
    pred = str(FIXTURES / "official" / "cases" / "culane" / "pred" / variant) + "/"
    whole = ev.evaluate_files(data, pred, data + "list/test.txt", iou_thresholds=ALL_T)
    splits = ev.evaluate_splits(data, pred, data + "list/test_split", iou_thresholds=ALL_T)
    return whole, splits


def _counts_for(variant: str, lst: str, t: float) -> ev.Counts:
    whole, splits = _scored(variant)
    if lst == "test":
        return whole.get("total", t)
    if lst == "total_9_splits":
        return splits.get("total", t)
    return splits.get(lst.split("_", 1)[1], t)


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or abs(a - b) <= TOL


def _check(c: ev.Counts, e: dict, where: str) -> None:
    assert (c.tp, c.fp, c.fn) == (e["TP"], e["FP"], e["FN"]), f"{where}: ours {c}, C++ {e}"
    assert _same(c.precision, e["precision"]) and _same(c.recall, e["recall"]) and _same(c.f1, e["F"]), where
    if "out_file" in e:  # the strings the binary wrote, 6 significant digits
        assert c.out_file_text() == e["out_file"], where
        assert c.cpp_text().split("\n") == [f"precision: {e['precision_printed']}", f"recall: {e['recall_printed']}",
                                            f"Fmeasure: {e['Fmeasure_printed']}"], where


# ---------------------------------------------------------------------------------------- official cases
@pytest.mark.parametrize("variant", CASES)
def test_official_case(shared_fixtures, variant):
    path = shared_fixtures / "official" / "expected" / "culane" / f"{variant}.json"
    if not path.is_file():
        pytest.skip(f"no expected output {path}")
    exp = json.loads(path.read_text())
    assert exp["iou"] == 0.5 and exp["width"] == 30
    for lst in ["test", *LISTS, "total_9_splits"]:
        _check(_counts_for(variant, lst, 0.5), exp["cpp"][lst], f"{variant}/{lst}")
    per = exp.get("cpp_per_image_TP_FP_FN")
    if per:
        whole, _ = _scored(variant)
        got = {f.image_path: [*map(int, (f.counts(0.5).tp, f.counts(0.5).fp, f.counts(0.5).fn))] for f in whole.frames}
        assert got == per


@pytest.mark.parametrize("variant", CASES_03)
def test_official_case_iou_03(shared_fixtures, variant):
    exp = json.loads((shared_fixtures / "official" / "expected" / "culane" / "iou0.3" / f"{variant}.json").read_text())
    assert exp["iou"] == 0.3
    for lst, e in exp["cpp"].items():
        _check(_counts_for(variant, lst, 0.3), e, f"{variant}/{lst}@0.3")


@pytest.mark.parametrize("variant", CASES_MULTI)
def test_official_case_many_thresholds(shared_fixtures, variant):
    exp = json.loads((shared_fixtures / "official" / "expected" / "culane_multi_iou" / f"{variant}.json").read_text())
    assert [float(t) for t in exp["thresholds"]] == list(ALL_T[1:])
    for tk in exp["thresholds"]:
        for lst, e in exp["results"][tk].items():
            _check(_counts_for(variant, lst, float(tk)), e, f"{variant}/{lst}@{tk}")


def test_many_thresholds_equal_one_threshold_runs(shared_fixtures):
    """One pass over ten thresholds gives what ten one-threshold runs give (matching is threshold independent)."""
    data = str(shared_fixtures / "official" / "cases" / "culane" / "data") + "/"
    pred = str(shared_fixtures / "official" / "cases" / "culane" / "pred" / "shift_15") + "/"
    many = ev.evaluate_files(data, pred, data + "list/test.txt", iou_thresholds="0.5:0.95:0.05")
    for t in (0.5, 0.75, 0.95):
        one = ev.evaluate_files(data, pred, data + "list/test.txt", iou_thresholds=t)
        assert one.get("total", t) == many.get("total", t)
    f1s = [many.f1("total", t) for t in many.thresholds]
    assert many.mf1() == pytest.approx(np.mean([f if f == f and f >= 0 else 0.0 for f in f1s]), abs=TOL)


# ---------------------------------------------------------------------------------------- quirks, one each
LANE = [(600.0 + 3 * k, 590.0 - 10 * k) for k in range(25)]
OTHER = [(1200.0 - 4 * k, 590.0 - 10 * k) for k in range(25)]


def _frame(lanes, name="a.jpg", category=None):
    return Frame(name, (590, 1640), lanes, attrs={} if category is None else {"category": category})


def _write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


def _line(points) -> str:
    return " ".join(f"{x:.3f} {y:.0f}" for x, y in points) + " \n"


def test_quirk_blank_line_is_a_lane_and_counts_as_fp(tmp_path):
    # evaluate.cpp read_lane_file: every getline is a lane, an empty line a lane of 0 points (blank_line_between)
    _write(tmp_path / "gt" / "a.lines.txt", _line(LANE))
    _write(tmp_path / "pred" / "a.lines.txt", _line(LANE) + "\n")
    _write(tmp_path / "list.txt", "a.jpg\n")
    assert [len(lane) for lane in read_lane_file(str(tmp_path / "pred" / "a.lines.txt"))] == [25, 0]
    c = ev.evaluate_files(f"{tmp_path}/gt/", f"{tmp_path}/pred/", tmp_path / "list.txt").get()
    assert (c.tp, c.fp, c.fn) == (1, 1, 0)


def test_per_frame_image_path_drops_the_list_lines_trailing_space(tmp_path):
    """CULane's lists end some lines with a space; the C++ reads the files all the same (the name is cut at the
    last '.'), and the per-frame row names the image without it."""
    _write(tmp_path / "gt" / "a.lines.txt", _line(LANE))
    _write(tmp_path / "pred" / "a.lines.txt", _line(LANE))
    _write(tmp_path / "list.txt", "a.jpg \n")
    r = ev.evaluate_files(f"{tmp_path}/gt/", f"{tmp_path}/pred/", tmp_path / "list.txt")
    (row,) = r.per_frame_rows()
    assert row["image_path"] == "a.jpg" and (row["tp@0.5"], row["fn@0.5"]) == (1, 0)


def test_quirk_missing_prediction_file_means_no_lanes(tmp_path):
    # read_lane_file returns silently when the file cannot be opened: all GT lanes are FN (missing_files)
    _write(tmp_path / "gt" / "a.lines.txt", _line(LANE) + _line(OTHER))
    _write(tmp_path / "list.txt", "a.jpg\n")
    c = ev.evaluate_files(f"{tmp_path}/gt/", f"{tmp_path}/nothing/", tmp_path / "list.txt").get()
    assert (c.tp, c.fp, c.fn) == (0, 0, 2)
    assert (c.precision, c.recall, ev.format_cpp(c.f1)) == (-1.0, 0.0, "0")


def test_quirk_duplicate_consecutive_points_never_match():
    # cal_fun divides by the zero chord: the spline is NaN except the appended last point; OpenCV 4.6 then draws
    # only the circle at the last point and two 1 px outline lines, so the IoU is tiny (the spec says 0: no TP)
    dup = [LANE[0], *LANE]
    pts = interpolate_lane(np.array(dup, np.float32))
    assert np.isnan(pts[:-1]).all() and np.isfinite(pts[-1]).all()
    assert (cv_round(pts[:-1]) == -(2**31)).all()
    ras = Rasteriser((590, 1640), 30)
    a = ras.draw(cv_round(interpolate_lane(np.array(LANE, np.float32))))
    b = ras.draw(cv_round(pts))
    assert 0 < raster_iou(a, b) < 0.1
    c = ev.evaluate([_frame([LANE])], [_frame([dup])], iou_thresholds="0.1,0.5").get("total", 0.1)
    assert (c.tp, c.fp, c.fn) == (0, 1, 1)


def test_quirk_one_point_lane_has_similarity_zero():
    # get_lane_similarity: "lane size must be greater or equal to 2" -> 0, still counted (one_point)
    r = ev.evaluate([_frame([[LANE[3]]])], [_frame([[LANE[3]]])], iou_thresholds=0.0)
    assert r.frames[0].iou == ((0.0,),)
    c = r.get("total", 0.0)
    assert (c.tp, c.fp, c.fn) == (0, 1, 1)


def test_quirk_reversed_points_are_perfect():
    r = ev.evaluate([_frame([LANE])], [_frame([LANE[::-1]])])
    assert r.frames[0].iou == ((1.0,),)
    assert r.get().tp == 1


def test_quirk_odd_trailing_number_is_dropped():
    # while (ss >> x >> y): a lone last number never makes a point (odd_coord_count)
    assert parse_lane_line("1 2 3 4 5").tolist() == [[1.0, 2.0], [3.0, 4.0]]
    assert parse_lane_line("1 2 3 4 5 \r").tolist() == [[1.0, 2.0], [3.0, 4.0]]
    assert parse_lane_line("1 2 x 4 5 6").tolist() == [[1.0, 2.0]]  # reading stops at the first non-number
    assert parse_lane_line("1e 2 3 4").tolist() == []  # libstdc++: "1e" is not a number
    assert parse_lane_line(".5 -2. +3 1e2").tolist() == [[0.5, -2.0], [3.0, 100.0]]
    assert parse_lane_line("7 1e400").tolist() == []  # overflow sets failbit


def test_reader_crlf_directory_and_no_final_newline(tmp_path):
    # getline keeps the '\r', which is whitespace for operator>>; a directory opens but reads nothing
    _write(tmp_path / "a.lines.txt", "1 2 3 4\r\n5 6 7 8")
    assert [lane.tolist() for lane in read_lane_file(str(tmp_path / "a.lines.txt"))] == [
        [[1.0, 2.0], [3.0, 4.0]], [[5.0, 6.0], [7.0, 8.0]]]
    assert read_lane_file(str(tmp_path)) == []


def test_evaluator_imports_neither_torch_nor_cv2():
    import subprocess
    import sys

    code = ("import sys, lanebench.evaluators.culane as c; c.evaluate([], []); "
            "sys.exit(bool({'torch', 'cv2'} & set(sys.modules)))")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_quirk_cross_category_counts_detections_as_fp():
    # cross GT files have no lanes: count_im_pair returns fp = #det; P = 0, R = -1, F = 0 (test7_cross)
    gts = [_frame([], f"{k}.jpg", "cross") for k in range(3)]
    r = ev.evaluate(gts, [_frame([LANE, OTHER], "0.jpg"), _frame([LANE], "1.jpg")])
    c = r.get("cross", 0.5)
    assert (c.tp, c.fp, c.fn, c.precision, c.recall, c.f1) == (0, 3, 0, 0.0, -1.0, 0.0)
    c = ev.evaluate(gts, []).get("cross", 0.5)
    assert (c.precision, c.recall, c.f1, c.cpp_text()) == (-1.0, -1.0, -1.0,
                                                           "precision: -1\nrecall: -1\nFmeasure: -1")


def test_quirk_precision_recall_minus_one_and_nan_f():
    # Counter::get_precision / get_recall return -1 for a zero denominator; F = 2PR/(P+R) has no guard
    assert ev.Counts(0, 5, 5).cpp_text() == "precision: 0\nrecall: 0\nFmeasure: -nan"
    assert ev.Counts(0, 0, 5).cpp_text() == "precision: -1\nrecall: 0\nFmeasure: 0"
    assert ev.Counts(0, 3, 0).cpp_text() == "precision: 0\nrecall: -1\nFmeasure: 0"
    assert math.isnan(ev.Counts(0, 1, 1).f1)
    assert ev.Counts(211, 24, 65).out_file_text("OUT").startswith("file: OUT\ntp: 211 fp: 24 fn: 65\n")


def test_quirk_threshold_is_strict():
    f = ev.FrameScore("a.jpg", None, 1, 1, ((0.5,),), (0,))
    assert (f.tp_at(0.5), f.tp_at(0.4999999)) == (0, 1)


def test_quirk_list_entries_concatenated_and_cut_at_last_dot(tmp_path):
    # anno = anno_dir + line.substr(0, find_last_of('.')) + ".lines.txt": no path join, no trimming
    assert annotation_name("driver_37_30frame/x.MP4/00060.jpg ") == "driver_37_30frame/x.MP4/00060.lines.txt"
    assert annotation_name("a/b.MP4/noext") == "a/b.lines.txt"
    _write(tmp_path / "gtX" / "a.lines.txt", _line(LANE))
    _write(tmp_path / "predX" / "a.lines.txt", _line(LANE))
    _write(tmp_path / "list.txt", "a.jpg\n\n")
    assert read_list(str(tmp_path / "list.txt")) == ["a.jpg", ""]  # the empty entry names ".lines.txt"
    r = ev.evaluate_files(f"{tmp_path}/gtX", f"{tmp_path}/predX", tmp_path / "list.txt")  # no '/': gtXa.lines.txt
    assert (r.get().tp, r.get().fn, len(r.frames)) == (0, 0, 2)
    r = ev.evaluate_files(f"{tmp_path}/gtX/", f"{tmp_path}/predX/", tmp_path / "list.txt")
    assert (r.get().tp, len(r.frames)) == (1, 2)


def test_missing_list_gives_the_official_message(tmp_path):
    with pytest.raises(LaneFormatError, match="Error: file .*nope.txt not exist!"):
        ev.evaluate_files(tmp_path, tmp_path, tmp_path / "nope.txt")
    with pytest.raises(ValueError, match="width_lane must be positive"):
        ev.evaluate([], [], width=0)


# ---------------------------------------------------------------------------------------- matching
def test_km_port_differs_from_an_exact_assignment():
    """hungarianGraph.hpp treats totals within 1e-2 as equal: here it keeps 0.427 + 0.86 = 1.287 over the optimal
    0.663 + 0.63 = 1.293, so it finds 1 TP where an exact solver finds 2 (the spec's km_check)."""
    from scipy.optimize import linear_sum_assignment

    sim = [[0.663, 0.427], [0.86, 0.63]]
    match = km_match(sim)
    assert match == [1, 0]
    rows, cols = linear_sum_assignment(-np.array(sim))
    exact_tp = int((np.array(sim)[rows, cols] > 0.5).sum())
    km_tp = sum(1 for i, j in enumerate(match) if sim[i][j] > 0.5)
    assert (km_tp, exact_tp) == (1, 2)
    # and the other way round: KM may also find more TP than the optimum of total IoU
    sim2 = [[0.821, 0.533], [0.709, 0.428]]
    assert km_match(sim2) == [1, 0]
    rows, cols = linear_sum_assignment(-np.array(sim2))
    assert int((np.array(sim2)[rows, cols] > 0.5).sum()) == 1


def test_km_transposes_when_more_annotations_and_skips_nan():
    assert km_match([[0.1], [0.9], [0.3]]) == [-1, 0, -1]
    assert km_match([[0.2, 0.8, 0.1]]) == [1]
    # a NaN IoU (both masks empty) is never tight and never the minimal slack; a row of NaN ends the matching
    assert km_match([[float("nan"), float("nan")], [0.7, 0.2]]) == [-1, -1]
    assert km_match([[0.7, 0.2], [float("nan"), float("nan")]]) == [0, -1]


# ---------------------------------------------------------------------------------------- API
def test_thresholds_and_printing():
    assert ev.parse_iou_thresholds("0.5:0.95:0.05") == tuple(float(f"0.{k}") for k in
                                                              ("5", "55", "6", "65", "7", "75", "8", "85", "9", "95"))
    assert ev.parse_iou_thresholds(0.5) == (0.5,) and ev.parse_iou_thresholds([0.3, 0.5]) == (0.3, 0.5)
    with pytest.raises(ValueError, match="start:stop:step"):
        ev.parse_iou_thresholds("0.5:0.9")
    assert [ev.format_cpp(v) for v in (0.137681159, 1e-7, 123456789.0)] == ["0.137681", "1e-07", "1.23457e+08"]


def test_result_outputs_and_merge():
    gts = [_frame([LANE, OTHER], "a.jpg", "normal"), _frame([LANE], "b.jpg", "night"), _frame([], "c.jpg", "cross")]
    preds = [_frame([LANE, [(10.0, 500.0), (20.0, 300.0)]], "a.jpg"), _frame([LANE], "c.jpg")]
    r = ev.evaluate(gts, preds, iou_thresholds="0.5:0.95:0.05")
    assert list(r.counts) == ["total", "normal", "cross", "night"]
    assert r.get("total", 0.5) == r.get("normal", 0.5) + r.get("night", 0.5) + r.get("cross", 0.5)
    assert r.get("total", 0.5) == ev.Counts(1, 2, 2)
    d = r.metrics()
    json.dumps(d, allow_nan=True)
    assert set(d) >= {"params", "thresholds", "groups", "mF1", "F1@50", "F1@75"}
    assert d["params"] == {"impl": "official", "iou_thresholds": list(r.thresholds), "width": 30,
                           "image_size": [590, 1640]}
    df = r.to_frame()
    assert len(df) == 4 * 10 and set(df.columns) >= {"category", "iou", "TP", "FP", "FN", "F1"}
    text = r.format()
    assert "mF1" in text and "night" in text and "0.75" in text
    rec = r.per_frame_rows()
    assert [x["image_path"] for x in rec] == ["a.jpg", "b.jpg", "c.jpg"]
    assert rec[0]["tp@0.5"] == 1 and rec[0]["matches"][0][:2] == [0, 0] and rec[2]["fp@0.5"] == 1
    parts = [ev.evaluate(gts[:1], preds, iou_thresholds="0.5:0.95:0.05"),
             ev.evaluate(gts[1:], preds, iou_thresholds="0.5:0.95:0.05")]
    merged = parts[0].merge(parts[1])
    assert merged.counts == r.counts
    with pytest.raises(ValueError, match="different IoU thresholds"):
        parts[0].merge(ev.evaluate(gts[1:], preds))
    with pytest.raises(KeyError, match="no group"):
        r.get("curve")


def test_workers_do_not_change_the_result(shared_fixtures):
    data = str(shared_fixtures / "official" / "cases" / "culane" / "data") + "/"
    pred = str(shared_fixtures / "official" / "cases" / "culane" / "pred" / "mixed") + "/"
    one = ev.evaluate_splits(data, pred, data + "list/test_split", iou_thresholds="0.5:0.95:0.05")
    two = ev.evaluate_splits(data, pred, data + "list/test_split", iou_thresholds="0.5:0.95:0.05", workers=2)
    assert one.counts == two.counts
    assert [f.iou for f in one.frames] == [f.iou for f in two.frames]


def test_cli_hook(shared_fixtures, tmp_path, capsys):
    from lanebench.cli import main

    data = str(shared_fixtures / "official" / "cases" / "culane" / "data") + "/"
    pred = str(shared_fixtures / "official" / "cases" / "culane" / "pred" / "mixed") + "/"
    out = tmp_path / "m.json"
    assert main(["evaluate", "culane", "--gt", data, "--pred", pred, "--split-dir", data + "list/test_split",
                 "--iou", "0.5:0.95:0.05", "--json", str(out), "--per-frame", str(tmp_path / "f.jsonl")]) == 0
    printed = capsys.readouterr().out
    assert "cross" in printed and "mF1" in printed
    doc = json.loads(out.read_text())
    assert doc["metrics"]["groups"]["total"]["0.5"]["tp"] == 211
    assert doc["parameters"]["impl"] == "official"
    assert len((tmp_path / "f.jsonl").read_text().splitlines()) == 90
    assert main(["evaluate", "culane", "--gt", data, "--pred", pred, "--iou", "0.5"]) == 0
    assert "0.825832" in capsys.readouterr().out


def test_missing_files_are_counted_and_reported(tmp_path):
    # evaluate.cpp read_lane_file: a file that cannot be opened is an image without lanes; the counts stay so
    _write(tmp_path / "gt" / "a.lines.txt", _line(LANE) + _line(OTHER))
    _write(tmp_path / "gt" / "b.lines.txt", _line(LANE))
    _write(tmp_path / "pred" / "a.lines.txt", _line(LANE))
    _write(tmp_path / "pred" / "c.lines.txt", _line(LANE))
    _write(tmp_path / "list.txt", "a.jpg\nb.jpg\nc.jpg\n")
    r = ev.evaluate_files(f"{tmp_path}/gt/", f"{tmp_path}/pred/", tmp_path / "list.txt")
    assert (r.get().tp, r.get().fp, r.get().fn) == (1, 1, 2)
    assert (r.missing_annotations, r.missing_predictions) == (1, 1)
    d = r.metrics()
    assert (d["missing_annotations"], d["missing_predictions"]) == (1, 1)
    rec = r.per_frame_rows()
    assert [(x["gt_file_missing"], x["pred_file_missing"]) for x in rec] == [(False, False), (False, True),
                                                                           (True, False)]
    assert r.format().splitlines()[-1].startswith("note: 1 of 3 annotation files and 1 of 3 prediction files")
    # an empty file is not a missing one
    _write(tmp_path / "pred" / "b.lines.txt", "")
    r = ev.evaluate_files(f"{tmp_path}/gt/", f"{tmp_path}/pred/", tmp_path / "list.txt")
    assert (r.missing_annotations, r.missing_predictions) == (1, 0)
    both = ev.evaluate_files(f"{tmp_path}/gt/", f"{tmp_path}/pred/", tmp_path / "list.txt").merge(r)
    assert both.missing_annotations == 2
    _write(tmp_path / "ab.txt", "a.jpg\nb.jpg\n")
    none = ev.evaluate_files(f"{tmp_path}/gt/", f"{tmp_path}/pred/", tmp_path / "ab.txt")
    assert (none.missing_annotations, none.missing_predictions) == (0, 0) and "note:" not in none.format()


def _lane_lines(folder: Path, entries: list[str]) -> int:
    """Lanes the C++ reads from the files of ``entries`` under ``folder``: one per line (blank lines too)."""
    total = 0
    for e in entries:
        f = folder / (e.rsplit(".", 1)[0] + ".lines.txt")
        if f.is_file():
            text = f.read_text()
            total += text.count("\n") + (not text.endswith("\n") and text != "")
    return total


def test_cli_folder_without_trailing_slash_warns_and_suggests(shared_fixtures, tmp_path, capsys):
    from lanebench.cli import main

    data = shared_fixtures / "official" / "cases" / "culane" / "data"
    pred = shared_fixtures / "official" / "cases" / "culane" / "pred" / "mixed"
    split = data / "list" / "test_split"
    entries = [e for name in ev.SPLIT_LISTS for e in (split / name).read_text().splitlines()]
    assert len(entries) == 90 and not any(e.startswith("/") for e in entries)
    exp = json.loads((shared_fixtures / "official" / "expected" / "culane" / "mixed.json").read_text())["cpp"]
    exp = exp["total_9_splits"]
    out = tmp_path / "m.json"
    # --gt DATA: the C++ opens DATAdriver_..., no annotation at all, every detection a FP
    assert main(["evaluate", "culane", "--gt", str(data), "--pred", f"{pred}/", "--split-dir", str(split),
                 "--json", str(out)]) == 0
    cap = capsys.readouterr()
    assert cap.err.strip() == (f"warning: 90 of 90 annotation files were not found under {data} (the official tool "
                               f"counts them as images without lanes); the list entries have no leading '/' and 90 "
                               f"of these exist with one: did you mean --gt {data}/ ?")
    assert "note: 90 of 90 annotation files" in cap.out
    doc = json.loads(out.read_text())["metrics"]
    total = doc["groups"]["total"]["0.5"]
    assert (total["tp"], total["fp"], total["fn"]) == (0, exp["TP"] + exp["FP"], 0)
    assert total["fp"] == _lane_lines(pred, entries)
    assert (doc["missing_annotations"], doc["missing_predictions"]) == (90, 0)
    # --pred PRED: no detection at all, every annotated lane a FN
    assert main(["evaluate", "culane", "--gt", f"{data}/", "--pred", str(pred), "--split-dir", str(split),
                 "--json", str(out)]) == 0
    err = capsys.readouterr().err
    assert err.startswith(f"warning: 90 of 90 prediction files were not found under {pred} (the official tool counts "
                          f"them as images without detections)") and f"did you mean --pred {pred}/ ?" in err
    assert "annotation" not in err
    doc = json.loads(out.read_text())["metrics"]
    total = doc["groups"]["total"]["0.5"]
    assert (total["tp"], total["fp"], total["fn"]) == (0, 0, exp["TP"] + exp["FN"])
    assert (doc["missing_annotations"], doc["missing_predictions"]) == (0, 90)
    # test.txt entries have a leading '/': no slash needed, nothing missing, nothing printed
    assert main(["evaluate", "culane", "--gt", str(data), "--pred", str(pred), "--list",
                 str(data / "list" / "test.txt")]) == 0
    cap = capsys.readouterr()
    assert cap.err == "" and "0.825832" in cap.out and "note:" not in cap.out


def test_cli_missing_prediction_files_counted_without_a_wrong_suggestion(shared_fixtures, tmp_path, capsys):
    from lanebench.cli import main

    data = shared_fixtures / "official" / "cases" / "culane" / "data"
    pred = shared_fixtures / "official" / "cases" / "culane" / "pred" / "missing_half_files"
    entries = (data / "list" / "test.txt").read_text().splitlines()
    absent = sum(not (pred / e.lstrip("/")).with_suffix(".lines.txt").is_file() for e in entries)
    assert 0 < absent < len(entries)
    exp = json.loads((shared_fixtures / "official" / "expected" / "culane" / "missing_half_files.json").read_text())
    out = tmp_path / "m.json"
    assert main(["evaluate", "culane", "--gt", f"{data}/", "--pred", f"{pred}/", "--json", str(out)]) == 0
    err = capsys.readouterr().err
    assert err.strip() == (f"warning: {absent} of 90 prediction files were not found under {pred}/ (the official "
                           f"tool counts them as images without detections)")
    doc = json.loads(out.read_text())["metrics"]
    total = doc["groups"]["total"]["0.5"]
    assert (total["tp"], total["fp"], total["fn"]) == tuple(exp["cpp"]["test"][k] for k in ("TP", "FP", "FN"))
    assert (doc["missing_annotations"], doc["missing_predictions"]) == (0, absent)
    # a folder without its '/' whose files do not exist with one either: warned, no suggestion
    (tmp_path / "empty").mkdir()
    split = data / "list" / "test_split"
    assert main(["evaluate", "culane", "--gt", f"{data}/", "--pred", str(tmp_path / "empty"), "--split-dir",
                 str(split)]) == 0
    err = capsys.readouterr().err
    assert "90 of 90 prediction files" in err and "did you mean" not in err


def test_cli_gt_or_pred_not_a_folder_is_an_error(shared_fixtures, tmp_path, capsys):
    from lanebench.cli import main

    data = f"{shared_fixtures / 'official' / 'cases' / 'culane' / 'data'}/"
    pred = f"{shared_fixtures / 'official' / 'cases' / 'culane' / 'pred' / 'mixed'}/"
    nowhere = str(tmp_path / "nowhere")
    assert main(["evaluate", "culane", "--gt", data, "--pred", nowhere]) == 1
    err = capsys.readouterr().err
    assert f"{nowhere}: --pred does not exist" in err and "every annotated lane a FN" in err
    _write(tmp_path / "file.txt", "x\n")
    assert main(["evaluate", "culane", "--gt", str(tmp_path / "file.txt"), "--pred", pred]) == 1
    err = capsys.readouterr().err
    assert "--gt is not a directory" in err and "every detection a FP" in err


# ---------------------------------------------------------------------------------------- hypothesis
def _lane_strategy(inside: bool):
    coord = st.floats(min_value=20, max_value=570) if inside else st.floats(min_value=-400, max_value=2000)
    xs = st.floats(min_value=20, max_value=1620) if inside else st.floats(min_value=-400, max_value=2000)
    return st.lists(st.tuples(xs, coord), min_size=0 if not inside else 2, max_size=12)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.lists(_lane_strategy(False), max_size=5), st.lists(_lane_strategy(False), max_size=5)),
                min_size=1, max_size=4))
def test_random_inputs_never_crash(images):
    gts = [_frame(g, f"{k}.jpg", ev.CATEGORIES[k % 9]) for k, (g, _) in enumerate(images)]
    preds = [_frame(p, f"{k}.jpg") for k, (_, p) in enumerate(images)]
    r = ev.evaluate(gts, preds, iou_thresholds="0.1,0.5,0.9")
    for f in r.frames:
        assert len(f.match) == f.num_gt
        for row in f.iou:
            assert all((0.0 <= v <= 1.0) or math.isnan(v) for v in row)
    assert r.get("total", 0.1).tp >= r.get("total", 0.9).tp


def _separated_lanes(draw_lane, n):
    """n lanes far enough apart that each matches only itself."""
    return [[(x + 400 * k, y) for x, y in draw_lane] for k in range(n)]


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.floats(0, 300), st.floats(40, 560)), min_size=2, max_size=10, unique_by=lambda p: p[1]),
       st.integers(1, 4))
def test_perfect_predictions_score_one(lane, n):
    lane = sorted(lane, key=lambda p: -p[1])  # a lane of distinct rows, within one 400 px band
    lanes = _separated_lanes(lane, n)
    r = ev.evaluate([_frame(lanes, category="curve")], [_frame(lanes)], iou_thresholds="0.5:0.95:0.05")
    assert r.get("curve", 0.95) == ev.Counts(n, 0, 0)
    assert r.f1("total", 0.95) == 1.0 and r.mf1() == 1.0


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.randoms(use_true_random=False))
def test_results_do_not_depend_on_frame_order(rnd: random.Random):
    gts, preds = [], []
    for k in range(6):
        x0 = rnd.uniform(100, 1200)
        lane = [(x0 + rnd.uniform(-2, 2) + 2 * j, 590.0 - 12 * j) for j in range(rnd.randint(2, 15))]
        gts.append(_frame([lane, OTHER] if k % 2 else [lane], f"{k}.jpg", ev.CATEGORIES[k % 9]))
        shift = rnd.choice([0.0, 8.0, 20.0])
        preds.append(_frame([[(x + shift, y) for x, y in lane]], f"{k}.jpg"))
    a = ev.evaluate(gts, preds, iou_thresholds="0.3,0.5,0.75")
    order = list(range(6))
    rnd.shuffle(order)
    b = ev.evaluate([gts[i] for i in order], [preds[i] for i in reversed(order)], iou_thresholds="0.3,0.5,0.75")
    assert a.counts == b.counts
