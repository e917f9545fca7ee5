"""TuSimple converter: the real label files (counts, round trip), bad input, prediction files, writers."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lanebench.converters import tusimple
from lanebench.errors import LaneFormatError, SkipLog
from lanebench.frame import Frame
from lanebench.index import IndexHeader, iter_index, write_index
from lanebench.stats import summarize

ROWS_56 = list(range(160, 720, 10))


def _real(shared: Path) -> Path:
    return shared / "real" / "tusimple"


def _canon(line: str) -> str:
    """A parsed JSON line in a form where 1 and 1.0 differ and key order does not matter."""
    return json.dumps(json.loads(line), sort_keys=True)


def _write(path: Path, lines: list[str]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(line + "\n" for line in lines), encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def train_frames(shared_fixtures: Path) -> list[Frame]:
    return list(tusimple.read_dataset(_real(shared_fixtures) / "train_set", split="train"))


# ------------------------------------------------------------------------------------------------ real files
@pytest.mark.parametrize(
    ("name", "frames", "lanes_per_frame", "rows", "pts", "short_lanes", "prefixes"),
    [
        ("label_data_0313.json", 2858, {4: 2858}, range(240, 720, 10), (0, 25, 48), {0: 537, 1: 4, 2: 2},
         {"0313-1": 1355, "0313-2": 1503}),
        ("label_data_0531.json", 358, {2: 1, 3: 312, 4: 45}, range(160, 720, 10), (9, 42, 56), {},
         {"0531": 358}),
        ("label_data_0601.json", 410, {3: 92, 4: 79, 5: 239}, range(160, 720, 10), (1, 21, 55), {1: 1, 2: 3},
         {"0601": 410}),
    ],
)
def test_real_label_files_give_the_validated_counts(train_frames, name, frames, lanes_per_frame, rows, pts,
                                                    short_lanes, prefixes):
    # expected numbers from ../shared/fixtures/real/VALIDATION.md
    got = [f for f in train_frames if f.attrs["label_file"] == name]
    assert len(got) == frames
    s = summarize(got)
    assert dict(s.lanes_per_frame) == lanes_per_frame
    assert s.empty_lanes == short_lanes.get(0, 0)  # all -2 lanes are kept as lanes with no points
    counts = np.array([len(lane) for f in got for lane in f.lanes])
    assert (counts.min(), int(np.median(counts)), counts.max()) == pts
    assert {k: v for k, v in Counter(counts.tolist()).items() if k <= 2} == short_lanes
    assert all(f.attrs["h_samples"] == list(rows) for f in got)
    assert Counter(f.image_path.split("/")[1] for f in got) == prefixes
    assert len({f.image_path for f in got}) == frames  # no duplicate raw_file
    xs = np.concatenate([lane[:, 0] for f in got for lane in f.lanes])
    assert xs.min() >= 0 and xs.max() < 1280 and np.all(xs == np.round(xs))  # the only negative x was -2
    assert {f.image_size for f in got} == {(720, 1280)}
    assert {f.attrs["split"] for f in got} == {"train"}


def test_real_classes_key_becomes_a_lane_attribute(train_frames):
    f = train_frames[0]
    assert [a["tusimple_class"] for a in f.lane_attrs] == [1, 1, 1, 1]  # visionna's per-lane classes
    assert "extra" not in f.attrs


def test_test_task_template(shared_fixtures):
    frames = list(tusimple.read_dataset(_real(shared_fixtures) / "test_set", split="test_tasks"))
    assert len(frames) == 2782
    assert all(f.num_lanes == 0 and f.attrs["run_time"] == 1000 and f.attrs["h_samples"] == ROWS_56 for f in frames)
    assert Counter(f.image_path.split("/")[1] for f in frames) == {"0530": 1248, "0531": 715, "0601": 819}
    assert frames[0].image_path == "clips/0530/1492626760788443246_0/20.jpg"  # the \/ escapes are read
    assert {f.attrs["split"] for f in frames} == {"test"}


def test_real_files_round_trip_through_the_index(train_frames, shared_fixtures, tmp_path):
    root = _real(shared_fixtures)
    template = list(tusimple.read_dataset(root / "test_set", split="test_tasks"))
    for frames, src in ((train_frames, root / "train_set"), (template, root / "test_set")):
        index = tmp_path / f"{src.name}.jsonl"
        write_index(index, IndexHeader("tusimple", None, tusimple.VERSION, str(src)), frames)
        out = tmp_path / f"{src.name}_back"
        assert tusimple.write_dataset(iter_index(index), out) == len(frames)
        for name in sorted({f.attrs["label_file"] for f in frames}):
            original = (src / name).read_text().splitlines()
            back = (out / name).read_text().splitlines()
            assert len(back) == len(original)
            bad = [i for i, (a, b) in enumerate(zip(original, back, strict=True)) if _canon(a) != _canon(b)]
            assert not bad, f"{name}: line {bad[0] + 1} differs"


def test_other_real_files_round_trip(shared_fixtures, tmp_path):
    real = _real(shared_fixtures)
    odd = real / "oddities" / "mohtashimbutt_test_baseline_TRUNCATED_copy_of_test_label.json"  # test_label.json
    for src in (real / "predictions" / "gadm21_lanenet" / "pred_file.json", odd):
        frames = list(tusimple.read_label_file(src, on_error="skip", log=SkipLog()))
        out = tmp_path / src.name
        tusimple.write_label_file(frames, out)
        original = src.read_text().splitlines()[: len(frames)]
        assert [_canon(line) for line in out.read_text().splitlines()] == [_canon(line) for line in original]


def test_truncated_real_file_names_the_line(shared_fixtures):
    path = _real(shared_fixtures) / "oddities" / "mohtashimbutt_test_baseline_TRUNCATED_copy_of_test_label.json"
    with pytest.raises(LaneFormatError, match=r"TRUNCATED_copy_of_test_label\.json:1144: truncated JSON") as info:
        list(tusimple.read_label_file(path))
    assert info.value.line == 1144
    log = SkipLog()
    frames = list(tusimple.read_label_file(path, on_error="skip", log=log))
    assert len(frames) == 1143 and log.count == 1 and log.errors[0].line == 1144
    assert "truncated JSON" in log.summary()


def test_real_prediction_file(shared_fixtures):
    frames = list(tusimple.read_label_file(_real(shared_fixtures) / "predictions" / "gadm21_lanenet" /
                                           "pred_file.json"))
    assert len(frames) == 1
    f = frames[0]
    assert f.attrs["run_time"] == 1000 and [len(lane) for lane in f.lanes] == [47, 46, 18]


def test_official_prediction_files_need_the_gt_rows_and_round_trip(shared_fixtures, tmp_path):
    cases = shared_fixtures / "official" / "cases" / "tusimple"
    gt = list(tusimple.read_label_file(cases / "gt.json"))
    rows = {f.image_path: f.attrs["h_samples"] for f in gt}
    with pytest.raises(LaneFormatError, match=r"pred/float_x\.json:1: missing key 'h_samples'"):
        list(tusimple.read_label_file(cases / "pred" / "float_x.json"))
    for name in ("float_x", "negative_x", "perfect", "run_time_int", "beyond_width"):
        src = cases / "pred" / f"{name}.json"
        preds = list(tusimple.read_label_file(src, h_samples=rows))
        out = tmp_path / f"{name}.json"
        tusimple.write_predictions(preds, out, gt)
        original = [json.loads(line) for line in src.read_text().splitlines()]
        back = [json.loads(line) for line in out.read_text().splitlines()]
        assert back == original  # same numbers (a whole float is written as an int)
        assert all(set(b) == {"raw_file", "lanes", "run_time"} for b in back)


def test_split_layout_with_train_and_test_folders(tmp_path):
    rec = {"raw_file": "clips/0601/1/20.jpg", "lanes": [[-2, 5, 6]], "h_samples": [240, 250, 260]}
    _write(tmp_path / "train_set" / "label_data_0531.json", [json.dumps(rec)])
    _write(tmp_path / "test_set" / "test_label.json", [json.dumps({**rec, "raw_file": "clips/0530/9/20.jpg"})])
    (val,) = tusimple.read_dataset(tmp_path, split="val_0531")
    assert val.image_path == "train_set/clips/0601/1/20.jpg"
    assert val.attrs["label_file"] == "train_set/label_data_0531.json" and val.attrs["split"] == "val"
    (test,) = tusimple.read_dataset(tmp_path, list_path="test_set/test_label.json")
    assert test.image_path == "test_set/clips/0530/9/20.jpg" and test.attrs["split"] == "test"
    tusimple.write_dataset([val, test], tmp_path / "out")
    assert json.loads((tmp_path / "out" / "train_set" / "label_data_0531.json").read_text()) == rec
    with pytest.raises(FileNotFoundError, match="label_data_0313.json"):
        list(tusimple.read_dataset(tmp_path, split="train"))
    with pytest.raises(ValueError, match="unknown TuSimple split 'nope'"):
        list(tusimple.read_dataset(tmp_path, split="nope"))


# ------------------------------------------------------------------------------------------------ bad input
GOOD = {"raw_file": "clips/a/20.jpg", "lanes": [[-2, 10, 12]], "h_samples": [240, 250, 260]}


@pytest.mark.parametrize(
    ("change", "reason"),
    [
        ({"lanes": [[-2, 10]]}, "lane 0 has 2 x values but h_samples has 3"),
        ({"lanes": [[-2, "10", 12]]}, r"lane 0\[1\] is not a number: '10'"),
        ({"lanes": [[-2, None, 12]]}, r"lane 0\[1\] is not a number: None"),
        ({"lanes": [[-2, True, 12]]}, r"lane 0\[1\] is not a number: True"),
        ({"lanes": [[-2, float("nan"), 12]]}, "lane 0 value 1 is not a finite number"),
        ({"lanes": [[-2, 10, float("inf")]]}, "lane 0 value 2 is not a finite number"),
        ({"lanes": [-2, 10, 12]}, "lane 0 must be a list"),
        ({"lanes": "x"}, "lanes must be a list of lanes"),
        ({"h_samples": [240, 240, 260]}, "h_samples repeats a row"),
        ({"h_samples": []}, "h_samples is empty"),
        ({"raw_file": ""}, "raw_file must be a non-empty string"),
        ({"run_time": "fast"}, r"run_time\[0\] is not a number"),
    ],
)
def test_bad_records_name_file_line_and_reason(tmp_path, change, reason):
    path = _write(tmp_path / "labels.json", [json.dumps(GOOD), json.dumps({**GOOD, **change})])
    with pytest.raises(LaneFormatError, match=r"labels\.json:2: " + reason) as info:
        list(tusimple.read_label_file(path))
    assert info.value.line == 2


@pytest.mark.parametrize("key", ["raw_file", "lanes", "h_samples"])
def test_missing_keys(tmp_path, key):
    rec = {k: v for k, v in GOOD.items() if k != key}
    path = _write(tmp_path / "labels.json", [json.dumps(rec)])
    with pytest.raises(LaneFormatError, match=rf"labels\.json:1: missing key '{key}'"):
        list(tusimple.read_label_file(path))


def test_invalid_json_in_the_middle_of_a_line(tmp_path):
    path = _write(tmp_path / "labels.json", ["", json.dumps(GOOD), '{"raw_file": x}'])
    with pytest.raises(LaneFormatError, match=r"labels\.json:3: invalid JSON: Expecting value at column 14"):
        list(tusimple.read_label_file(path))


def test_skip_mode_counts_each_reason(tmp_path):
    path = _write(tmp_path / "labels.json", [json.dumps(GOOD), '{"raw_file": ', json.dumps({**GOOD, "lanes": [[1]]})])
    log = SkipLog()
    assert len(list(tusimple.read_label_file(path, on_error="skip", log=log))) == 1
    assert log.count == 2 and [e.line for e in log.errors] == [2, 3]


def test_unknown_keys_are_kept_for_the_round_trip():
    rec = {**GOOD, "classes": [1, 2], "note": {"by": "me"}}  # classes does not match the lane count: kept as is
    f = tusimple.record_to_frame(rec)
    assert f.attrs["extra"] == {"classes": [1, 2], "note": {"by": "me"}}
    assert tusimple.frame_to_record(f) == rec


# ------------------------------------------------------------------------------------------------ writers
def test_lanes_at_rows_exact_and_interpolated():
    f = Frame("a.jpg", (720, 1280), [[(10.0, 250), (14.0, 270)], []])
    assert tusimple.lanes_at_rows(f, [240, 250, 260, 270]).tolist() == [[-2, 10, -2, 14], [-2, -2, -2, -2]]
    assert tusimple.lanes_at_rows(f, [240, 250, 260, 270, 280], interpolate=True).tolist() == [
        [-2, 10, 12, 14, -2], [-2, -2, -2, -2, -2]]
    with pytest.raises(ValueError, match="y=270.0 is not one of the rows"):
        tusimple.lanes_at_rows(f, [250, 260])
    twice = Frame("a.jpg", (720, 1280), [[(10.0, 250), (11.0, 250)]])
    with pytest.raises(ValueError, match="two points at y=250.0"):
        tusimple.lanes_at_rows(twice, [250, 260])


def test_write_predictions_fills_missing_frames_and_checks_images(tmp_path):
    gt = [tusimple.record_to_frame({**GOOD, "raw_file": n}) for n in ("a.jpg", "b.jpg")]
    pred = [Frame("b.jpg", (720, 1280), [[(10.5, 250), (11.0, 260)]])]
    with pytest.raises(ValueError, match="no prediction for ground-truth frame 'a.jpg'"):
        tusimple.write_predictions(pred, tmp_path / "p.json", gt, run_time=5.0)
    assert not (tmp_path / "p.json").exists() and not list(tmp_path.iterdir())  # nothing half-written
    with pytest.raises(ValueError, match="no run_time"):
        tusimple.write_predictions(pred, tmp_path / "p.json", gt, missing="empty")
    n = tusimple.write_predictions(pred, tmp_path / "p.json", gt, run_time=5.0, missing="empty")
    lines = [json.loads(line) for line in (tmp_path / "p.json").read_text().splitlines()]
    assert n == 2 and lines == [{"raw_file": "a.jpg", "lanes": [], "run_time": 5.0},
                                {"raw_file": "b.jpg", "lanes": [[-2, 10.5, 11]], "run_time": 5.0}]
    with pytest.raises(ValueError, match="not in the ground truth"):
        tusimple.write_predictions([Frame.empty("c.jpg", (720, 1280))], tmp_path / "q.json", gt, run_time=1.0)
    with pytest.raises(ValueError, match="two predictions for 'b.jpg'"):
        tusimple.write_predictions(pred * 2, tmp_path / "q.json", gt, run_time=1.0)


def test_frame_to_record_needs_h_samples():
    with pytest.raises(ValueError, match="has no h_samples"):
        tusimple.frame_to_record(Frame.empty("a.jpg", (720, 1280)))


# ------------------------------------------------------------------------------------------------ hypothesis
@st.composite
def records(draw):
    n_rows = draw(st.integers(1, 12))
    rows = sorted(draw(st.sets(st.integers(0, 719), min_size=n_rows, max_size=n_rows)))
    value = st.one_of(st.just(-2), st.integers(-50, 1400), st.floats(-50, 1400, allow_nan=False).map(
        lambda v: round(v, 3)))
    lanes = draw(st.lists(st.lists(value, min_size=n_rows, max_size=n_rows), max_size=6))
    rec = {"raw_file": f"clips/{draw(st.integers(0, 99))}/20.jpg", "lanes": lanes, "h_samples": rows}
    if draw(st.booleans()):
        rec["run_time"] = draw(st.one_of(st.integers(0, 1000), st.floats(0, 1000)))
    return rec


@settings(max_examples=60, deadline=None)
@given(st.lists(records(), min_size=1, max_size=5))
def test_random_files_round_trip(tmp_path_factory, recs):
    path = _write(tmp_path_factory.mktemp("rt") / "labels.json", [json.dumps(r) for r in recs])
    frames = list(tusimple.read_label_file(path))
    back = [tusimple.frame_to_record(f) for f in frames]
    # whole floats come back as ints (TuSimple x are integers); everything else is identical
    expect = [{**r, "lanes": [[int(v) if float(v).is_integer() else v for v in lane] for lane in r["lanes"]]}
              for r in recs]
    assert [json.dumps(b, sort_keys=True) for b in back] == [json.dumps(e, sort_keys=True) for e in expect]
    again = tmp_path_factory.mktemp("rt2") / "labels.json"
    tusimple.write_label_file(frames, again)
    assert list(tusimple.read_label_file(again)) == frames


def test_val_is_val_0531_so_the_synthetic_val_split_converts(tmp_path):
    from lanebench.synth import generate

    generate("tusimple", tmp_path, frames=None, splits={"val": 2, "test": 1}, seed=1)  # writes label_data_0531
    assert isinstance(tusimple.SPLITS, tuple) and {"val", "val_0531"} <= set(tusimple.SPLITS)
    val = list(tusimple.read_dataset(tmp_path, split="val"))
    assert len(val) == 2 and {f.attrs["split"] for f in val} == {"val"}
    assert [f.image_path for f in tusimple.read_dataset(tmp_path, split="val_0531")] == [f.image_path for f in val]
    with pytest.raises(ValueError, match=r"choose one of: train, train_0313_0601, val, val_0531, test, test_tasks$"):
        next(tusimple.read_dataset(tmp_path, split="valid"))
