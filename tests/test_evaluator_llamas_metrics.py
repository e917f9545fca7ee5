"""LLAMAS lane regression and segmentation: every official case, one test per quirk, and the CLI hook."""

from __future__ import annotations

import argparse
import json
import math
import re
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lanebench.commands import evaluate as evaluate_command
from lanebench.converters import llamas as conv
from lanebench.errors import OfficialToolError
from lanebench.evaluators import llamas_regression as reg
from lanebench.evaluators import llamas_segmentation as seg

TOL = 1e-12
FIXTURES = Path(__file__).resolve().parents[2] / "shared" / "fixtures"
EXPECTED = FIXTURES / "official" / "expected" / "llamas"
REG_CASES = sorted(p.stem for p in (EXPECTED / "regression").glob("*.json")) or ["<fixtures absent>"]
SEG_CASES = sorted(f"{k}/{p.stem}" for k in ("seg_binary", "seg_multi") for p in (EXPECTED / k).glob("*.json")) or [
    "<fixtures absent>/x"]
LLAMAS = ("official", "cases", "llamas")
NUMBER = re.compile(r"-?\d+\.\d+(?:e-?\d+)?|nan")


def _expected(shared: Path, *parts: str) -> dict:
    path = shared.joinpath("official", "expected", "llamas", *parts)
    if not path.is_file():
        pytest.skip(f"no expected output {path}")
    return json.loads(path.read_text())


def _labels(shared: Path, kind: str = "labels") -> Path:
    return shared.joinpath(*LLAMAS, kind, "valid")


# ---------------------------------------------------------------------------------------------------------------
# lane regression


@pytest.mark.parametrize("name", REG_CASES)
def test_regression_case(shared_fixtures, name):
    d = _expected(shared_fixtures, "regression", f"{name}.json")
    expected = d["result"]
    sub = shared_fixtures / "official" / d["pred"]
    if "error" in expected:
        with pytest.raises(OfficialToolError) as err:
            reg.evaluate_regression_files(_labels(shared_fixtures), sub)
        assert expected["error"].startswith(err.value.original)
        assert expected["error"].split(": ", 1)[1].strip("'") in err.value.reason
        return
    result = reg.evaluate_regression_files(_labels(shared_fixtures), sub)
    assert abs(result.overall - expected["overall_mean_abs_error"]) <= TOL
    assert result.per_lane.keys() == expected["per_lane"].keys()
    for lane, value in expected["per_lane"].items():
        assert abs(result.per_lane[lane] - value) <= TOL * max(1.0, abs(value))
    assert result.empty_lanes == expected["n_warnings"]  # one "Mean of empty slice" warning each in the original
    text, printed = result.official_text(), expected["stdout"].rstrip("\n")
    assert NUMBER.sub("#", text) == NUMBER.sub("#", printed)
    for a, b in zip(NUMBER.findall(text), NUMBER.findall(printed), strict=True):
        assert abs(float(a) - float(b)) <= TOL * max(1.0, abs(float(b)))


def _frames(shared: Path) -> list:
    return list(conv.read_dataset(_labels(shared)))


def test_perfect_submission_written_by_the_converter_scores_zero(shared_fixtures, tmp_path):
    frames = _frames(shared_fixtures)
    for rows in (417, 717):
        path = tmp_path / f"sub_{rows}.json"
        conv.write_regression_json(frames, path, rows=rows)
        result = reg.evaluate_regression_files(_labels(shared_fixtures), path)
        assert result.overall == 0.0 and all(v == 0.0 for v in result.per_lane.values())
        pure = {im.key: im.errors for im in reg.evaluate_regression(frames, conv.read_regression_json(path)).images}
        assert pure.keys() == {im.key for im in result.images}
        assert all(np.array_equal(pure[im.key], im.errors, equal_nan=True) for im in result.images)


def _ref_and_sub(shared: Path) -> tuple[list, dict]:
    frames = _frames(shared)
    sub = {conv.frame_key(f) + ".json": conv.regression_record(f, rows=717) for f in frames}
    return frames, sub


def test_minus_one_in_a_prediction_is_a_number(shared_fixtures):
    frames, sub = _ref_and_sub(shared_fixtures)
    key = conv.frame_key(frames[0]) + ".json"
    lane = next(k for k in ("l1", "l0", "r0", "r1") if any(v != -1 for v in sub[key][k][300:]))
    ref = np.array(sub[key][lane][300:])
    sub[key][lane] = [-1.0] * 717
    result = reg.evaluate_regression(frames, sub)
    expected = np.mean(np.abs(ref[ref != -1] + 1))
    got = result.images[0].errors[("l1", "l0", "r0", "r1").index(lane)]
    assert abs(got - expected) <= 1e-9


def test_nan_is_allowed_only_where_the_reference_has_no_value(shared_fixtures):
    frames, sub = _ref_and_sub(shared_fixtures)
    for rec in sub.values():
        for lane in rec.values():
            lane[:] = [float("nan") if v == -1 else v for v in lane]
    assert reg.evaluate_regression(frames, sub).overall == 0.0
    key = conv.frame_key(frames[0]) + ".json"
    lane = next(k for k in ("l1", "l0", "r0", "r1") if not math.isnan(sub[key][k][716]))
    sub[key][lane][716] = float("nan")
    with pytest.raises(OfficialToolError, match="NaNs not allowe") as err:
        reg.evaluate_regression(frames, sub)
    assert err.value.original == "AssertionError"


@pytest.mark.parametrize(("length", "original"), [(416, "AssertionError"), (500, "NotImplementedError"),
                                                  (718, "NotImplementedError")])
def test_lengths_other_than_417_or_717_fail_as_in_the_original(length, original):
    with pytest.raises(OfficialToolError) as err:
        reg.compare_lane(np.zeros(717), [0.0] * length)
    assert err.value.original == original


def test_missing_lane_and_non_numbers_fail_as_in_the_original(shared_fixtures):
    frames, sub = _ref_and_sub(shared_fixtures)
    key = conv.frame_key(frames[3]) + ".json"
    broken = json.loads(json.dumps(sub))
    del broken[key]["r1"]
    with pytest.raises(OfficialToolError) as err:
        reg.evaluate_regression(frames, broken)
    assert err.value.original == "KeyError" and "'r1'" in err.value.reason
    broken = json.loads(json.dumps(sub))
    broken[key]["l0"][400] = None
    with pytest.raises(OfficialToolError) as err:
        reg.evaluate_regression(frames, broken)
    assert err.value.original == "TypeError"


def test_an_image_without_a_lane_is_skipped_in_the_means():
    ref = np.full((4, 717), -1.0)
    ref[1, 300:] = 50.0
    a = reg.ImageRegression("a", (float("nan"), 2.0, float("nan"), float("nan")))
    b = reg.ImageRegression("b", (4.0, 6.0, float("nan"), float("nan")))
    r = reg.RegressionResult((a, b))
    assert r.per_lane["l1"] == 4.0 and r.per_lane["l0"] == 4.0 and math.isnan(r.per_lane["r0"])
    assert r.overall == 4.0 and r.empty_lanes == 5
    assert r.merge(r).per_lane["l0"] == 4.0
    assert math.isnan(reg.compare_lane(ref[0], [1.0] * 417))  # no reference on rows 300..716


@settings(max_examples=60, deadline=None)
@given(st.lists(st.one_of(st.floats(-1e4, 1e4), st.just(float("nan"))), min_size=1, max_size=600))
def test_nanmean_is_numpy_nanmean(values):
    arr = np.array(values)
    if np.isnan(arr).all():
        assert math.isnan(reg.nanmean(arr))
    else:
        assert reg.nanmean(arr) == float(np.nanmean(arr))


# ---------------------------------------------------------------------------------------------------------------
# segmentation


@pytest.mark.parametrize("case", SEG_CASES)
def test_segmentation_case(shared_fixtures, case):
    kind, name = case.split("/")
    d = _expected(shared_fixtures, kind, f"{name}.json")
    result = seg.evaluate_segmentation_files(_labels(shared_fixtures, "labels_seg"), shared_fixtures / "official"
                                             / d["pred"], multi_class=kind == "seg_multi")
    got = result.metrics()["mean_results"]
    expected = d["result"]["mean_results"]
    assert got.keys() == expected.keys()
    for k in expected:
        for metric, value in expected[k].items():
            assert abs(got[k][metric] - value) <= TOL, (k, metric, got[k][metric], value)


def _seg_case(shared: Path, kind: str, name: str) -> seg.SegmentationResult:
    folder = shared.joinpath(*LLAMAS, kind, name)
    if not folder.is_dir():
        pytest.skip(f"no case {folder}")
    return seg.evaluate_segmentation_files(_labels(shared, "labels_seg"), folder, multi_class=kind == "seg_multi")


def test_all_255_prediction_gets_auc_one(shared_fixtures):
    # recall jumps to 1 at t = 1.0 while the previous precision is the initial 1
    m = _seg_case(shared_fixtures, "seg_binary", "all_ones").mean_results[1]
    assert m["auc"] == 1.0 and m["recall"] == 1.0 and m["precision"] < 0.01


def test_perfect_mask_stored_at_128_gets_auc_zero(shared_fixtures):
    # 128 / 255 < t for every t > 0.5; at t = 0.5 recall jumps to 1 but the previous precision was 0
    m = _seg_case(shared_fixtures, "seg_binary", "half_intensity").mean_results[1]
    assert m["auc"] == 0.0 and (m["precision"], m["recall"], m["threshold"]) == (1.0, 1.0, 0.5)


def test_images_without_a_lane_score_zero_for_it(shared_fixtures):
    m = _seg_case(shared_fixtures, "seg_multi", "perfect").mean_results
    assert m[2]["auc"] == m[3]["auc"] == 1.0
    assert m[1]["auc"] == m[4]["auc"] == 0.5  # half of the 4 images have no l1 / r1


def _literal_auc(prediction: np.ndarray, label: np.ndarray) -> dict:
    """segmentation_metrics.binary_approx_auc as written there: full-image comparisons per threshold."""
    precisions, recalls, auc = [1], [0], 0
    corner = {"recall": 0, "precision": 0, "threshold": 0, "auc": 0}
    best = 0
    for i in range(101):
        t = (100 - i) / 100
        binary = (prediction >= t).astype(int)
        tp = np.sum(np.logical_and(label != 0, binary == label))
        fn = np.sum(np.logical_and(label != 0, binary == 0))
        fp = np.sum(np.logical_and(label == 0, binary != 0))
        p = 0 if tp + fp == 0 else tp / (tp + fp)
        r = 0 if tp + fn == 0 else tp / (tp + fn)
        if p * r > best:
            best = p * r
            corner.update(recall=r, precision=p, threshold=t)
        precisions.append(p)
        recalls.append(r)
        auc += (recalls[-1] - recalls[-2]) * precisions[-2]
    corner["auc"] = auc
    return corner


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(["uniform", "sparse", "binary", "empty_label"]))
def test_auc_equals_the_literal_metric(seed, kind):
    rng = np.random.default_rng(seed)
    label = (rng.random((23, 31)) < 0.2).astype(np.uint8)
    if kind == "empty_label":
        label[:] = 0
    png = rng.integers(0, 256, size=label.shape).astype(np.uint8)
    if kind == "sparse":
        png[rng.random(label.shape) < 0.7] = 0
    elif kind == "binary":
        png = label * rng.choice([128, 255]).astype(np.uint8)
    expected = _literal_auc(png.astype(float) / 255, label)
    assert seg.uint8_approx_auc(png, label) == expected
    assert seg.binary_approx_auc(png.astype(float) / 255, label) == expected


def test_target_rendering_rules(shared_fixtures):
    path = next(_labels(shared_fixtures, "labels_seg").rglob("*.json"))
    label = conv.parse_label(json.loads(path.read_text()))
    binary = seg.binary_target(label)
    multi = seg.multi_class_target(label)
    assert binary.shape == (717, 1276) and set(np.unique(binary)) <= {0, 1} and binary.sum() > 0
    assert multi.shape == (717, 1276, 5) and multi.dtype == np.uint8
    assert (multi.sum(axis=2) == 1).all()  # every pixel in exactly one class (background = none of the four)
    assert (multi[:, :, 1:].sum(axis=2) <= binary).all()  # lane classes only where a marker is drawn
    polygons = seg.marker_polygons(label, range(len(label.lanes)))
    assert all(c.dtype == np.int32 and c.shape == (4, 2) and c[0, 1] != c[3, 1] for _, c in polygons)


def test_missing_or_wrongly_sized_prediction_images(shared_fixtures):
    real = shared_fixtures / "real" / "llamas" / "benchmarks_website_pipeline"
    frame = conv.read_label(real / "1419287247_0942030000.json")
    with pytest.raises(OfficialToolError) as err:
        seg.evaluate_segmentation([frame], {})
    assert err.value.original == "AttributeError"  # cv2.imread gives None, then .astype fails
    inference = cv2.imread(str(real / "1419287247_0942030000_inference.png"), cv2.IMREAD_GRAYSCALE)
    assert inference.shape == (720, 1276)  # the author's inference mask is 3 rows too tall
    with pytest.raises(OfficialToolError) as err:
        seg.evaluate_segmentation([frame], {conv.frame_key(frame): {1: inference}})
    assert err.value.original == "ValueError"
    ok = seg.evaluate_segmentation([frame], {conv.frame_key(frame): {1: inference[:717]}})
    assert 0 < ok.mean_results[1]["auc"] < 1


def test_pure_api_equals_the_file_runner(shared_fixtures):
    folder = shared_fixtures.joinpath(*LLAMAS, "seg_binary", "blurred")
    frames = list(conv.read_dataset(_labels(shared_fixtures, "labels_seg")))

    def read(key: str, k: int):
        return cv2.imread(str(folder / f"{key}.json_{k}.png"), cv2.IMREAD_GRAYSCALE)

    pure = seg.evaluate_segmentation(frames, read)
    files = seg.evaluate_segmentation_files(_labels(shared_fixtures, "labels_seg"), folder, workers=2)
    assert {im.key: im.classes for im in pure.images} == {im.key: im.classes for im in files.images}
    assert "AUC" in files.format() and files.to_frame().shape == (1, 6)
    assert files.per_frame_rows()[0]["1_auc"] == files.images[0].classes[1]["auc"]


# ---------------------------------------------------------------------------------------------------------------
# lanebench evaluate llamas


def _run(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="lanebench")
    evaluate_command.add_parser(p.add_subparsers(dest="command"))
    args = p.parse_args(argv)
    return args.func(args)


def test_cli_f1_with_every_output(shared_fixtures, tmp_path, capsys):
    cases = shared_fixtures.joinpath(*LLAMAS)
    out = tmp_path / "r.json"
    rc = _run(["evaluate", "llamas", "--gt", str(cases / "labels" / "valid"), "--pred", str(cases / "pred" / "mixed"),
               "--iou", "0.5,0.75", "--json", str(out), "--per-frame", str(tmp_path / "pf.jsonl"),
               "--csv", str(tmp_path / "r.csv")])
    assert rc == 0
    assert "    63       4      21" in capsys.readouterr().out
    doc = json.loads(out.read_text())
    assert doc["parameters"]["iou_thresholds"] == [0.5, 0.75] and doc["metrics"]["thresholds"][0]["TP"] == 63
    assert len((tmp_path / "pf.jsonl").read_text().splitlines()) == 24
    assert (tmp_path / "r.csv").read_text().splitlines()[0].startswith("iou,TP,FP,FN")
    _run(["evaluate", "llamas", "--gt", str(cases), "--split", "valid", "--pred", str(cases / "pred" / "mixed"),
          "--official-output"])  # --gt ROOT --split valid reads ROOT/labels/valid
    assert capsys.readouterr().out.splitlines()[1:4] == ["TP: 63", "FP: 4", "FN: 21"]


def test_cli_regression_and_segmentation(shared_fixtures, capsys):
    cases = shared_fixtures.joinpath(*LLAMAS)
    _run(["evaluate", "llamas", "--metric", "regression", "--gt", str(cases / "labels" / "valid"),
          "--pred", str(cases / "regression" / "shift_10_717.json"), "--official-output"])
    assert capsys.readouterr().out.startswith("Overall mean absolute error 10.0\n")
    _run(["evaluate", "llamas", "--metric", "segmentation", "--gt", str(cases / "labels_seg" / "valid"),
          "--pred", str(cases / "seg_multi" / "perfect"), "--multi-class", "--markdown"])
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "| class | name | recall | precision | threshold | auc |" and len(lines) == 7


def test_cli_reports_input_the_original_cannot_score(shared_fixtures):
    cases = shared_fixtures.joinpath(*LLAMAS)
    with pytest.raises(OfficialToolError, match="add_ys"):
        _run(["evaluate", "llamas", "--gt", str(cases / "labels_special" / "upper_only_lane" / "valid"),
              "--pred", str(cases / "pred_special" / "upper_only_lane" / "gt_exact")])
    with pytest.raises(FileNotFoundError):
        _run(["evaluate", "llamas", "--gt", str(cases), "--split", "nope", "--pred", str(cases)])


@pytest.mark.parametrize("metric, extra, option", [
    ("regression", ["--iou", "0.5"], "--iou"),
    ("regression", ["--width", "30"], "--width"),  # the default value, given explicitly, is refused too
    ("regression", ["--impl", "official"], "--impl"),
    ("regression", ["--workers", "2"], "--workers"),
    ("f1", ["--multi-class"], "--multi-class"),
    ("regression", ["--multi-class"], "--multi-class"),
    ("segmentation", ["--official-output"], "--official-output"),
    ("segmentation", ["--iou", "0.75"], "--iou"),
])
def test_cli_refuses_an_option_the_metric_does_not_use(tmp_path, capsys, metric, extra, option):
    with pytest.raises(SystemExit) as info:
        _run(["evaluate", "llamas", "--metric", metric, "--gt", str(tmp_path), "--pred", str(tmp_path), *extra])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("usage: lanebench evaluate llamas")
    assert f"error: {option} applies to --metric" in err and f"only, not to --metric {metric}" in err


def test_cli_names_every_option_the_metric_does_not_use(tmp_path, capsys):
    with pytest.raises(SystemExit):
        _run(["evaluate", "llamas", "--metric", "regression", "--gt", str(tmp_path), "--pred", str(tmp_path),
              "--impl", "laneatt", "--workers", "2"])
    err = capsys.readouterr().err
    assert ("--impl applies to --metric f1 only, not to --metric regression; "
            "--workers applies to --metric f1 and segmentation only, not to --metric regression") in err


def test_lane_f1_and_regression_read_their_ground_truth_through_one_derivation(shared_fixtures):
    from lanebench.evaluators import llamas_f1 as f1

    def f1_gt(path):  # the lane F1 file runner's derivation: labels_lane_values, then gt_polylines_from_values
        values, err = reg.labels_lane_values([path])
        if err is not None:
            raise err[1]
        return f1.gt_polylines_from_values(values[0], path=str(path))

    root = shared_fixtures.joinpath(*LLAMAS)
    paths = sorted((root / "labels").rglob("*.json")) + sorted((root / "labels_special").rglob("*.json"))
    derived = 0
    for path in paths:
        try:
            values = reg.label_lane_values(path)
        except OfficialToolError as exc:  # empty_marker_list, vertical_markers: the original crashes on them
            with pytest.raises(OfficialToolError, match=re.escape(exc.reason)):
                f1_gt(path)
            continue
        frame = conv.read_label(path)
        assert values.shape == (4, 717) and np.array_equal(values, reg._frame_values(frame)), path
        derived += 1
        try:
            want_lanes, want_ids = f1.gt_polylines(frame)
        except OfficialToolError as exc:  # upper_only_lane: lane F1's add_ys fails where the regression has values
            with pytest.raises(OfficialToolError, match=re.escape(exc.reason)):
                f1_gt(path)
            continue
        lanes, ids = f1_gt(path)
        assert ids == want_ids and all(np.array_equal(a, b) for a, b in zip(lanes, want_lanes, strict=True)), path
    assert derived == len(paths) - 2 > 0
