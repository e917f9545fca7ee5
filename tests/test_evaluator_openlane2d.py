"""OpenLane 2D evaluator against the official lane2d tool (OpenDriveLab/OpenLane ``eval/LANE_evaluation/lane2d``).

Golden numbers: ``../shared/fixtures/openlane2d`` (113 frames x 24 prediction variants, counts of the binary built
against OpenCV 4.6), the official repository's own two-frame example (``tests/data/openlane2d_example``, counts
of the same binary at several settings, see its SOURCES.md) and hand-made edge files scored by that binary.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from lanebench.converters import openlane2d as conv
from lanebench.errors import LaneFormatError
from lanebench.evaluators import openlane2d as ev
from lanebench.evaluators import openlane2d_io as io
from lanebench.evaluators.culane import format_cpp
from lanebench.frame import Frame

EXAMPLE = Path(__file__).parent / "data" / "openlane2d_example"
SIZE = (1280, 1920)


def _fixture_variants() -> list[str]:
    from tests.conftest import SHARED_FIXTURES

    summary = SHARED_FIXTURES / "openlane2d" / "expected" / "_summary.json"
    return sorted(json.loads(summary.read_text())) if summary.is_file() else ["perfect"]


def _check(c, exp: dict) -> None:
    assert (c.tp, c.fp, c.fn) == (exp["tp"], exp["fp"], exp["fn"])
    assert (format_cpp(c.precision), format_cpp(c.recall), format_cpp(c.f1)) == \
        (exp["precision"], exp["recall"], exp["f1_printed"])
    for got, key in ((c.precision, "precision_exact"), (c.recall, "recall_exact"), (c.f1, "f1_exact")):
        want = exp[key]
        if want is None or (isinstance(want, float) and math.isnan(want)):
            assert math.isnan(got)
        else:
            assert got == pytest.approx(want, abs=1e-12)


# ---------------------------------------------------------------------------------------------------------------
# golden numbers
# ---------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("variant", _fixture_variants())
def test_fixture_variant_exact(shared_fixtures, variant):
    """Every fixture variant, IoU 0.3 / 0.5 / 0.75 in one pass, and with -k where the fixtures have it."""
    base = shared_fixtures / "openlane2d"
    exp = json.loads((base / "expected" / f"{variant}.json").read_text())
    cases = base / "cases"
    args = (f"{cases}/annotations/", f"{cases}/results/{variant}/", cases / "test_list.txt")
    r = ev.evaluate_files(*args, iou_thresholds=(0.3, 0.5, 0.75))
    for t in (0.3, 0.5, 0.75):
        _check(r.get("total", t), exp[f"category_iou_{t}"])
    if "k1_nocategory_iou_0.3" in exp:
        _check(ev.evaluate_files(*args, category=False).get(), exp["k1_nocategory_iou_0.3"])


# The official binary on the repository's example: -w W -t T [-k 1] -> (tp, fp, fn).
EXAMPLE_COUNTS = {
    (30, True): {0.3: (8, 4, 2), 0.4: (8, 4, 2), 0.5: (8, 4, 2), 0.6: (8, 4, 2), 0.65: (7, 5, 3), 0.7: (5, 7, 5),
                 0.75: (3, 9, 7), 0.8: (1, 11, 9), 0.9: (0, 12, 10)},
    (30, False): {0.3: (10, 2, 0), 0.4: (10, 2, 0), 0.5: (10, 2, 0), 0.6: (8, 4, 2), 0.65: (7, 5, 3),
                  0.7: (5, 7, 5), 0.75: (3, 9, 7), 0.8: (1, 11, 9), 0.9: (0, 12, 10)},
    (10, True): {0.3: (8, 4, 2), 0.5: (4, 8, 6), 0.75: (0, 12, 10), 0.9: (0, 12, 10)},
    (10, False): {0.3: (8, 4, 2), 0.5: (4, 8, 6), 0.75: (0, 12, 10), 0.9: (0, 12, 10)},
    (50, True): {0.3: (8, 4, 2), 0.5: (8, 4, 2), 0.75: (7, 5, 3), 0.9: (0, 12, 10)},
    (50, False): {0.3: (10, 2, 0), 0.5: (10, 2, 0), 0.75: (7, 5, 3), 0.9: (0, 12, 10)},
}


@pytest.mark.parametrize(("width", "category"), list(EXAMPLE_COUNTS))
def test_official_example_counts(width, category):
    want = EXAMPLE_COUNTS[(width, category)]
    r = ev.evaluate_files(f"{EXAMPLE}/annotations/", f"{EXAMPLE}/results/", EXAMPLE / "test_list.txt",
                          iou_thresholds=tuple(want), width=width, category=category)
    assert {t: (r.get("total", t).tp, r.get("total", t).fp, r.get("total", t).fn) for t in want} == want
    assert r.warnings() == []


def test_official_example_printed_text():
    r = ev.evaluate_files(f"{EXAMPLE}/annotations/", f"{EXAMPLE}/results/", EXAMPLE / "test_list.txt",
                          iou_thresholds=(0.3, 0.75, 0.9))
    # the binary's stdout and output.txt (-o ./ writes ./output.txt)
    assert r.official_text(0.3, output_file="./output.txt") == (
        "precision: 0.666667\nrecall: 0.8\nFmeasure: 0.727273\n----------------------------------\n"
        "file: ./output.txt\ntp: 8 fp: 4 fn: 2\nprecision: 0.666667\nrecall: 0.8\nFmeasure: 0.727273")
    assert r.get("total", 0.75).cpp_text() == "precision: 0.25\nrecall: 0.3\nFmeasure: 0.272727"
    assert r.get("total", 0.9).cpp_text() == "precision: 0\nrecall: 0\nFmeasure: -nan"


def test_frames_path_equals_files_path_on_the_example():
    """The pure evaluate() on converted frames gives the file runner's numbers."""
    def frames(folder):
        return list(conv.read_dataset(folder, list_path=EXAMPLE / "test_list.txt"))

    gt, pred = frames(EXAMPLE / "annotations"), frames(EXAMPLE / "results")
    for category in (True, False):
        a = ev.evaluate(gt, pred, iou_thresholds="0.3:0.9:0.05", category=category)
        b = ev.evaluate_files(f"{EXAMPLE}/annotations/", f"{EXAMPLE}/results/", EXAMPLE / "test_list.txt",
                              iou_thresholds="0.3:0.9:0.05", category=category)
        assert a.counts == b.counts
        assert [f.iou for f in a.frames] == [f.iou for f in b.frames]


def _uv_doc(us: list[str], vs: list[str], category: int) -> str:
    """A one-lane prediction file with the number literals written as given."""
    return '{"lane_lines":[{"uv":[[' + ",".join(us) + "],[" + ",".join(vs) + ']],"category":' + str(category) + "}]}"


def _edge_files(root: Path) -> list[str]:
    """Hand-made predictions the official binary was run on (one list entry each; GT three 12- or 30-point lanes).

    The expected counts below are that binary's output with and without -k 1."""
    def lane(x0, k, n=12, v0=700):
        vs = np.linspace(v0, 1270, n)
        return [[float(x0 + k * (v - 700)) for v in vs], [float(v) for v in vs]]

    l1, l2, l3 = lane(600, -0.8), lane(1300, 0.8), lane(900, 0.1, n=30)
    gt = {"lane_lines": [{"uv": l1, "category": 1}, {"uv": l2, "category": 2}, {"uv": l3, "category": 3}]}
    ties = [[float(100 + 40 * i) for i in range(24)], [float(900 + (i // 8) * 50) for i in range(24)]]
    raw = {
        # exponent literals (cJSON: base * 10^(scale + exp))
        "e0": (gt, _uv_doc([f"{u:.6e}" for u in l1[0]], [f"{v:.6e}" for v in l1[1]], 1)),
        # an exponent without a fraction reads as 0 in cJSON (its base stays 0)
        "e1": (gt, _uv_doc([f"{int(u)}e0" for u in l1[0]], [f"{int(v / 10)}e1" for v in l1[1]], 1)),
        # keys are case-insensitive, first match wins
        "e2": (gt, '{"Lane_Lines":[{"UV":' + json.dumps(l1) + ',"Category":1,"category":2}],"lane_lines":[]}'),
        # text after the first value is ignored
        "e3": (gt, json.dumps({"lane_lines": [{"uv": l2, "category": 2}]}) + " garbage }}}"),
        # NaN is no JSON for cJSON: the whole file reads as empty
        "e4": (gt, '{"lane_lines":[{"uv":[[NaN,1,2],[3,4,5]],"category":2}, {"uv":' + json.dumps(l2)
               + ',"category":2}]}'),
        # equal v among more than 16 points: std::sort's order
        "e5": ({"lane_lines": [{"uv": ties, "category": 2}]},
               json.dumps({"lane_lines": [{"uv": [[u + 3 for u in ties[0]], ties[1]], "category": 2}]})),
        # categories 258 -> 2, 1.9 -> 1, -253 -> 3 (uint8 of the int32)
        "e6": (gt, json.dumps({"lane_lines": [{"uv": l2, "category": 258}, {"uv": l1, "category": 1.9},
                                              {"uv": l3, "category": -253}]})),
        # only uv[0]'s length counts
        "e7": (gt, json.dumps({"lane_lines": [{"uv": [l1[0][:5], l1[1]], "category": 1}]})),
        # a document that is not an object
        "e8": (gt, json.dumps([{"lane_lines": [{"uv": l1, "category": 1}]}])),
        # uv[0] an object, a lane that is a number, a one-point lane: skipped
        "e9": (gt, json.dumps({"lane_lines": [{"uv": [{"a": 1, "b": 2}, [1, 2]], "category": 1}, 5,
                                              {"uv": [[5], [6]], "category": 1}, {"uv": l1, "category": 1}]})),
    }
    for sub in ("anno/s", "pred/s"):
        (root / sub).mkdir(parents=True)
    for k, (g, p) in raw.items():
        (root / "anno" / "s" / f"{k}.json").write_text(json.dumps(g))
        (root / "pred" / "s" / f"{k}.json").write_text(p)
    return list(raw)


EDGE_COUNTS = {"e0": (1, 0, 2), "e1": (0, 1, 3), "e2": (1, 0, 2), "e3": (1, 0, 2), "e4": (0, 0, 3),
               "e5": (1, 0, 0), "e6": (3, 0, 0), "e7": (1, 0, 2), "e8": (0, 0, 3), "e9": (1, 0, 2)}


def test_edge_files_as_the_binary_reads_them(tmp_path):
    names = _edge_files(tmp_path)
    lst = tmp_path / "list.txt"
    lst.write_text("".join(f"s/{k}.jpg\n" for k in names))
    for category in (True, False):  # the binary gave the same counts with -k 1 on these
        r = ev.evaluate_files(f"{tmp_path}/anno/", f"{tmp_path}/pred/", lst, category=category)
        got = {f.image_path[2:-4]: (f.counts(0.3).tp, f.counts(0.3).fp, f.counts(0.3).fn) for f in r.frames}
        assert got == EDGE_COUNTS
    rows = {row["image_path"]: row for row in r.per_frame_rows()}
    assert rows["s/e4.jpg"]["pred_file"] == io.INVALID and rows["s/e8.jpg"]["pred_file"] == io.NO_LANE_LINES
    assert rows["s/e9.jpg"]["pred_lanes_skipped"] == 3


# ---------------------------------------------------------------------------------------------------------------
# the quirks kept on purpose, one test each
# ---------------------------------------------------------------------------------------------------------------


def _lane(x0: float, k: float, n: int = 12) -> list[tuple[float, float]]:
    return [(x0 + k * (v - 700), float(v)) for v in np.linspace(700, 1270, n)]


def _frame(lanes, cats) -> Frame:
    return Frame("s/a.jpg", SIZE, lanes, [{"category": c} for c in cats])


def test_quirk_one_point_lanes_are_skipped_not_counted():
    # evaluate.cpp read_lane_file: `if (uv[0].GetArraySize() < 2) continue;` -- the lane is not a lane at all:
    # neither a FP (prediction) nor a FN (ground truth); CULane's tool counts such a lane instead
    gt = _frame([_lane(600, -0.8), [(960.0, 1200.0)]], [1, 1])
    pred = _frame([_lane(600, -0.8), [(100.0, 900.0)], []], [1, 1, 1])
    c = ev.evaluate([gt], [pred]).get()
    assert (c.tp, c.fp, c.fn) == (1, 0, 0)
    assert ev.evaluate([gt], [pred]).frames[0].gt_skipped == 1
    r = ev.evaluate([gt], [pred])
    assert any("fewer than 2 points" in w and "1 annotation lanes" in w for w in r.warnings())
    assert any("2 prediction lanes" in w for w in r.warnings())


def test_quirk_category_gate():
    # counter.cpp count_im_pair: without -k (category_flag false) a pair of different uint8 categories has
    # similarity 0, whatever its IoU; -k (any argument) turns the check off
    gt = _frame([_lane(600, -0.8)], [1])
    pred = _frame([_lane(600, -0.8)], [2])
    c_on = ev.evaluate([gt], [pred]).get()
    c_off = ev.evaluate([gt], [pred], category=False).get()
    assert (c_on.tp, c_on.fp, c_on.fn) == (0, 1, 1) and (c_off.tp, c_off.fp, c_off.fn) == (1, 0, 0)
    # compared as uint8: 257 is 1
    assert ev.evaluate([gt], [_frame([_lane(600, -0.8)], [257])]).get().tp == 1


def test_quirk_points_sorted_by_v():
    # evaluate.cpp: std::sort(curr_lane, lessmark) with lessmark comparing y only, before the spline
    lane = _lane(600, -0.8)
    rng = np.random.default_rng(0)
    shuffled = [lane[i] for i in rng.permutation(len(lane))]
    a = ev.evaluate([_frame([lane], [1])], [_frame([shuffled], [1])])
    assert a.frames[0].iou[0][0] == 1.0
    lanes, _ = io.lanes_from_points([np.array(shuffled)])
    assert np.all(np.diff(lanes[0][:, 1]) > 0)


def test_quirk_std_sort_order_of_equal_v_as_libstdcxx():
    # orders printed by a C++ program calling libstdc++'s std::sort with the tool's comparator (g++ 12)
    y1 = [2, 2, 0, 2, 1, 1, 1, 0, 2, 0, 0, 1, 1, 1, 0, 0, 0, 0, 0, 2, 0, 1, 2, 0, 0, 1, 0, 2, 0, 2, 2, 2, 0, 1, 1, 1,
          1, 2, 1, 0]
    o1 = [20, 39, 32, 28, 26, 24, 23, 18, 17, 16, 15, 14, 10, 9, 7, 2, 13, 38, 36, 35, 34, 33, 4, 25, 5, 6, 21, 11,
          12, 22, 27, 3, 29, 30, 31, 0, 19, 8, 37, 1]
    o2 = [12, 23, 22, 21, 20, 19, 18, 17, 16, 15, 14, 13, 0, 11, 10, 9, 8, 7, 6, 5, 4, 3, 2, 1]
    assert io.cpp_sort_order(np.array(y1, np.float32)).tolist() == o1
    assert io.cpp_sort_order(np.full(24, 900.0, np.float32)).tolist() == o2
    assert io.cpp_sort_order(np.full(16, 900.0, np.float32)).tolist() == list(range(16))  # insertion sort


def test_the_file_wide_sort_is_each_lanes_std_sort():
    """cpp_sort_runs (one sort for a file's lanes) equals cpp_sort_order lane by lane: lanes with and without
    ties, at most and over 16 points, the libstdc++ orders of the test above among them."""
    rng = np.random.default_rng(3)
    runs = [np.array(y, np.float32) for y in ([2, 2, 0, 2, 1, 1, 1, 0, 2, 0, 0, 1, 1, 1, 0, 0, 0, 0, 0, 2, 0, 1, 2, 0,
                                                 0, 1, 0, 2, 0, 2, 2, 2, 0, 1, 1, 1, 1, 2, 1, 0], [900.0] * 24)]
    runs += [rng.integers(0, k, n).astype(np.float32) for n, k in [(2, 9), (16, 3), (17, 3), (40, 1000), (300, 50)]]
    runs += [rng.permutation(50).astype(np.float32)]
    order = rng.permutation(len(runs))
    runs = [runs[i] for i in order]
    want, start = [], 0
    for y in runs:
        want += (start + io.cpp_sort_order(y)).tolist()
        start += len(y)
    assert io.cpp_sort_runs(np.concatenate(runs), [len(y) for y in runs]).tolist() == want


def test_quirk_duplicate_consecutive_points_never_match():
    # spline.cpp: a zero chord divides by zero, the spline is NaN but for the last point (cvRound -> INT_MIN):
    # the lane is drawn as OpenCV draws that, and never reaches the threshold (fixture dup_consecutive_points)
    lane = _lane(600, -0.8)
    dup = [lane[0]] + lane
    r = ev.evaluate([_frame([lane], [1])], [_frame([dup], [1])], iou_thresholds=(0.0, 0.3))
    assert r.get("total", 0.3).tp == 0 and r.frames[0].iou[0][0] < 0.05


def test_quirk_missing_file_is_no_lanes(tmp_path):
    # evaluate.cpp read_lane_file: an ifstream that fails to open parses as an empty object: no lanes, no error
    shutil.copytree(EXAMPLE / "annotations", tmp_path / "anno")
    (tmp_path / "pred").mkdir()
    r = ev.evaluate_files(f"{tmp_path}/anno/", f"{tmp_path}/pred/", EXAMPLE / "test_list.txt")
    c = r.get()
    assert (c.tp, c.fp, c.fn) == (0, 0, 10) and c.cpp_text() == "precision: -1\nrecall: 0\nFmeasure: 0"
    assert r.warnings() == ["warning: 2 of 2 prediction files could not be opened; the official tool silently counts "
                            "them as images without lanes, and so do these numbers"]


def test_missing_files_fixture_warns_with_counts(shared_fixtures):
    cases = shared_fixtures / "openlane2d" / "cases"
    r = ev.evaluate_files(f"{cases}/annotations/", f"{cases}/results/missing_files/", cases / "test_list.txt")
    missing = sum(1 for f in r.frames if f.pred_status == io.MISSING)
    assert missing == 28  # entries k % 4 == 1 of the generator
    assert f"warning: {missing} of 113 prediction files could not be opened" in "\n".join(r.warnings())


# ---------------------------------------------------------------------------------------------------------------
# numbers as cJSON reads them
# ---------------------------------------------------------------------------------------------------------------


def test_cjson_numbers_as_the_bundled_parser():
    # valuedouble printed with %.17g by a C program linked with the tool's own cJSON.c
    assert io.cjson_number("1e3") == 0.0 and io.cjson_number("-5E+2") == 0.0  # no fraction: base stays 0
    assert io.cjson_number("1.5e2") == 150.0 and io.cjson_number("2.5e-1") == 0.25
    assert io.cjson_number("1920.0000000000002") == 1920.0000000000002
    # digit * 0.1^k summed in long double is not always strtod's correctly rounded double
    for text, c_value in (("6.754005011779141", 6.7540050117791415), ("0.6405554562536331", 0.6405554562536332),
                          ("0.3488233139044006", 0.34882331390440063)):
        assert float(text) != c_value and io.cjson_number(text) == c_value


def test_category_conversion():
    assert [io.cpp_category(v) for v in (0, 21, 256, -1, 20.7, -0.5, 1e12, None, "2", True)] == \
        [0, 21, 0, 255, 20, 0, 0, -1, -1, -1, ]


def test_missing_category_with_the_gate_is_an_error():
    gt = _frame([_lane(600, -0.8)], [1])
    pred = Frame("s/a.jpg", SIZE, [_lane(600, -0.8)])
    with pytest.raises(LaneFormatError, match="no numeric 'category'.*--ignore-category"):
        ev.evaluate([gt], [pred], category=True)
    # some predicted lanes with a category, some without: the gate needs them all
    mixed = Frame("s/a.jpg", SIZE, [_lane(600, -0.8), _lane(900, 0.1)], [{"category": 1}, {}])
    with pytest.raises(LaneFormatError, match="no numeric 'category'"):
        ev.evaluate([gt], [mixed])
    assert ev.evaluate([gt], [pred], category=False).get().tp == 1
    # default: predictions that carry no category at all are scored with the check off, and it is said
    r = ev.evaluate([gt], [pred])
    assert r.get().tp == 1 and r.params["category"] is False
    assert r.warnings() == ["warning: no predicted lane has a category: scored with the category check off (the "
                            "official tool's -k; with the check on it would compare uninitialised memory)"]


# ---------------------------------------------------------------------------------------------------------------
# lists, scenarios, results
# ---------------------------------------------------------------------------------------------------------------


def test_list_errors(tmp_path):
    with pytest.raises(LaneFormatError, match=r"Error: file .*nope\.txt not exist!"):
        ev.evaluate_files(f"{EXAMPLE}/annotations/", f"{EXAMPLE}/results/", tmp_path / "nope.txt")
    lst = tmp_path / "l.txt"
    lst.write_text("a.jpg\n\nb.jpg\n")
    with pytest.raises(LaneFormatError, match=r"l\.txt:2: blank line: the official tool aborts"):
        ev.evaluate_files(f"{EXAMPLE}/annotations/", f"{EXAMPLE}/results/", lst)


def test_scenarios_equal_one_run_per_list(shared_fixtures, tmp_path):
    cases = shared_fixtures / "openlane2d" / "cases"
    entries = [e for e in (cases / "test_list.txt").read_text().split("\n") if e]
    parts = {"curve": entries[:40], "night": entries[30:70], "merge_split": entries[100:]}
    for s, es in parts.items():
        (tmp_path / f"1000_{s}.txt").write_text("".join(e + "\n" for e in es))
    gt, pred = f"{cases}/annotations/", f"{cases}/results/mixed/"
    r = ev.evaluate_scenarios(gt, pred, tmp_path, iou_thresholds=(0.3, 0.5))
    assert list(r.counts) == ["total", "curve", "night", "merge_split"]  # OpenLane's README order
    for s in parts:
        one = ev.evaluate_files(gt, pred, tmp_path / f"1000_{s}.txt", iou_thresholds=(0.3, 0.5))
        assert r.counts[s] == one.counts["total"]
    for t in (0.3, 0.5):  # no main list: the total is every scenario entry (an image in two lists counts twice)
        s = [r.get(g, t) for g in parts]
        assert (r.get("total", t).tp, r.get("total", t).fn) == (sum(c.tp for c in s), sum(c.fn for c in s))
    with_list = ev.evaluate_scenarios(gt, pred, tmp_path, list_file=cases / "test_list.txt")
    assert with_list.counts["total"] == ev.evaluate_files(gt, pred, cases / "test_list.txt").counts["total"]
    assert with_list.counts["night"] == ev.evaluate_files(gt, pred, tmp_path / "1000_night.txt").counts["total"]


def test_merge_and_rows(shared_fixtures):
    cases = shared_fixtures / "openlane2d" / "cases"
    gt, pred = f"{cases}/annotations/", f"{cases}/results/noise_15/"
    r = ev.evaluate_files(gt, pred, cases / "test_list.txt", iou_thresholds=(0.3, 0.5))
    a = ev.Result.from_frames(r.frames[:50], r.thresholds, r.params)
    b = ev.Result.from_frames(r.frames[50:], r.thresholds, r.params)
    assert a.merge(b).counts == r.counts
    rows = r.per_frame_rows()
    assert len(rows) == 113 and list(rows[0])[0] == "image_path"
    assert sum(row["tp@0.5"] for row in rows) == r.get("total", 0.5).tp
    summary = r.summary_rows()
    assert [(s["scenario"], s["iou"]) for s in summary] == [("total", 0.3), ("total", 0.5)]
    assert summary[0]["F1_printed"] == format_cpp(r.get().f1)
    assert json.dumps(r.metrics(), allow_nan=True)
    assert "OpenLane 2D (official lane2d semantics): IoU > 0.3" in r.format()
    with pytest.raises(ValueError, match="different IoU thresholds"):
        a.merge(ev.Result.from_frames((), (0.3,), r.params))


def test_workers_do_not_change_the_result():
    a = ev.evaluate_files(f"{EXAMPLE}/annotations/", f"{EXAMPLE}/results/", EXAMPLE / "test_list.txt",
                          iou_thresholds=(0.3, 0.75))
    b = ev.evaluate_files(f"{EXAMPLE}/annotations/", f"{EXAMPLE}/results/", EXAMPLE / "test_list.txt",
                          iou_thresholds=(0.3, 0.75), workers=2)
    assert a.counts == b.counts and [f.match for f in a.frames] == [f.match for f in b.frames]


# ---------------------------------------------------------------------------------------------------------------
# command line (through the registry)
# ---------------------------------------------------------------------------------------------------------------


def test_cli_evaluate_openlane2d(tmp_path, capsys):
    from lanebench.cli import main

    out, per_frame = tmp_path / "r.json", tmp_path / "pf.jsonl"
    rc = main(["evaluate", "openlane2d", "--gt", f"{EXAMPLE}/annotations/", "--pred", f"{EXAMPLE}/results/",
               "--list", str(EXAMPLE / "test_list.txt"), "--iou", "0.3,0.75", "--json", str(out),
               "--per-frame", str(per_frame)])
    assert rc == 0
    text = capsys.readouterr().out
    assert "total             8        4        2   0.666667        0.8   0.727273" in text
    doc = json.loads(out.read_text())
    assert doc["benchmark"] == "openlane2d" and doc["parameters"]["category"] is True
    assert doc["metrics"]["groups"]["total"]["0.75"]["tp"] == 3
    rows = [json.loads(line) for line in per_frame.read_text().splitlines()]
    assert [r["tp@0.3"] for r in rows] == [4, 4]
    rc = main(["evaluate", "openlane2d", "--gt", f"{EXAMPLE}/annotations/", "--pred", f"{EXAMPLE}/results/",
               "--list", str(EXAMPLE / "test_list.txt"), "--ignore-category"])
    assert rc == 0 and "total            10        2        0   0.833333          1   0.909091" in \
        capsys.readouterr().out


def test_cli_warns_about_the_missing_trailing_slash(capsys):
    from lanebench.cli import main

    assert main(["evaluate", "openlane2d", "--gt", f"{EXAMPLE}/annotations", "--pred", f"{EXAMPLE}/results/",
                 "--list", str(EXAMPLE / "test_list.txt")]) == 0
    err = capsys.readouterr().err
    assert "warning: 2 of 2 annotation files could not be opened" in err
    assert "did you mean --gt" in err and "annotations/ ?" in err


def test_cli_convert_openlane2d(tmp_path, capsys):
    from lanebench.cli import main
    from lanebench.index import read_index

    out = tmp_path / "ex.jsonl"
    assert main(["convert", "openlane2d", "--root", str(EXAMPLE / "annotations"), "--list",
                 str(EXAMPLE / "test_list.txt"), "--out", str(out)]) == 0
    assert "wrote 2 frames" in capsys.readouterr().out
    _, frames = read_index(out)
    frames = list(frames)
    assert [f.num_lanes for f in frames] == [5, 5] and frames[0].lane_attrs[0]["category_name"] == "left-curbside"


def test_table_metrics_per_scenario():
    gt = _frame([_lane(600, -0.8), _lane(1300, 0.8)], [1, 2])
    g_night = Frame("s/b.jpg", SIZE, gt.lanes, gt.lane_attrs, {"scenario": "night"})
    pred = _frame([_lane(600, -0.8)], [1])
    r = ev.evaluate([gt.replace(attrs={"scenario": "curve"}), g_night],
                    [pred, pred.replace(image_path="s/b.jpg", lanes=[], lane_attrs=[])], iou_thresholds=(0.3, 0.5))
    m = json.loads(json.dumps(r.metrics(), allow_nan=True))
    t = ev.table_metrics(m, iou=0.5)
    assert t == {"total_f1": pytest.approx(100 * 2 / 5), "curve": pytest.approx(100 * 2 / 3), "night": 0.0}
    assert ev.table_metrics({"groups": {}}) is None  # not an OpenLane result (no category parameter)


# ---------------------------------------------------------------------------------------------------------------
# the two drawing paths
# ---------------------------------------------------------------------------------------------------------------


def _fixture_lanes(base: Path, variants: tuple[str, ...]) -> list[np.ndarray]:
    files = sorted((base / "annotations").rglob("*.json"))
    for v in variants:
        files += sorted((base / "results" / v).rglob("*.json"))
    return [lane for f in files for lane in io.read_lane_file(str(f)).lanes]


def test_cv2_path_draws_what_the_opencv46_emulation_draws(shared_fixtures):
    """Lanes whose vertices lie inside the canvas are drawn by cv2.polylines on a crop; every such fixture lane
    (ground truth, noisy and shifted predictions) gives the CULane raster's (OpenCV 4.6) mask."""
    from lanebench.evaluators.culane_raster import Rasteriser, lane_vertices
    from lanebench.evaluators.culane_spline import interpolate_lanes

    lanes = _fixture_lanes(shared_fixtures / "openlane2d" / "cases", ("noise_15", "partly_outside_right"))
    pts, off = interpolate_lanes(lanes)
    verts, voff = lane_vertices(pts, off)
    ras = Rasteriser(SIZE, 30)
    polys = [verts[voff[i] : voff[i + 1]] for i in range(len(lanes))]
    inside = [p for p in polys if ev._inside(p, SIZE)][::3]
    assert len(inside) > 150 and len(inside) < len(polys) // 3  # some lanes leave the canvas: the other path
    for p in inside:
        a, b = ev._cv2_raster(p, SIZE, 30), ras.draw(p)
        assert a.area == b.area and np.array_equal(a.to_bitmap(SIZE), b.to_bitmap(SIZE))


def test_lanes_leaving_the_canvas_drawn_in_pieces_as_the_emulation_draws_them(shared_fixtures):
    """A lane with vertices outside the canvas is cut into runs of inside segments (cv2) and runs of border
    segments (the 4.6 emulation); the union is the emulation's mask of the whole lane."""
    from lanebench.evaluators.culane_raster import Rasteriser, lane_vertices
    from lanebench.evaluators.culane_spline import interpolate_lanes

    lanes = _fixture_lanes(shared_fixtures / "openlane2d" / "cases", ("partly_outside_right", "noise_15"))
    pts, off = interpolate_lanes(lanes)
    verts, voff = lane_vertices(pts, off)
    outside = [i for i in range(len(lanes)) if not ev._inside(verts[voff[i] : voff[i + 1]], SIZE)][::4]
    assert len(outside) > 60
    ras = Rasteriser(SIZE, 30)
    pieces = ev._rasters([lanes[i] for i in outside], ras, use_cv2=True)
    whole = ev._rasters([lanes[i] for i in outside], ras, use_cv2=False)
    for a, b in zip(pieces, whole, strict=True):
        assert a.area == b.area and np.array_equal(a.to_bitmap(SIZE), b.to_bitmap(SIZE))


@pytest.mark.parametrize("variant", ["noise_15", "mixed"])
def test_without_cv2_the_counts_are_the_same(shared_fixtures, monkeypatch, variant):
    base = shared_fixtures / "openlane2d"
    cases = base / "cases"
    args = (f"{cases}/annotations/", f"{cases}/results/{variant}/", cases / "test_list.txt")
    fast = ev.evaluate_files(*args, iou_thresholds=(0.3, 0.5, 0.75))
    monkeypatch.setattr(ev, "_cv2_agrees", lambda ras: False)
    slow = ev.evaluate_files(*args, iou_thresholds=(0.3, 0.5, 0.75))
    assert [f.iou for f in fast.frames] == [f.iou for f in slow.frames]
    exp = json.loads((base / "expected" / f"{variant}.json").read_text())
    _check(slow.get("total", 0.5), exp["category_iou_0.5"])
