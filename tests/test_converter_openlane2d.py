"""OpenLane 2D converter: round trip on the fixtures and the official example, layout, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from lanebench.converters import openlane2d as ol
from lanebench.errors import LaneFormatError, SkipLog
from lanebench.frame import Frame

EXAMPLE = Path(__file__).parent / "data" / "openlane2d_example"


def _canon(obj) -> str:
    # sort_keys: key order is not part of the format; json.dumps tells 20 from 20.0, so number types count
    return json.dumps(obj, sort_keys=True)


def _label_files(root: Path) -> list[Path]:
    return sorted(root.rglob("*.json"))


def test_round_trip_every_fixture_file_exact(shared_fixtures):
    cases = shared_fixtures / "openlane2d" / "cases"
    files = _label_files(cases / "annotations") + _label_files(cases / "results")
    assert len(files) > 2000
    for f in files:
        rec = json.loads(f.read_text())
        frame = ol.record_to_frame(rec, image_path="seg/x.jpg", path=str(f))
        assert _canon(ol.frame_to_record(frame)) == _canon(rec), f


def test_round_trip_official_example_exact():
    files = _label_files(EXAMPLE)
    assert len(files) == 4
    for f in files:
        rec = json.loads(f.read_text())
        frame = ol.record_to_frame(rec, image_path="seg/x.jpg", path=str(f))
        assert _canon(ol.frame_to_record(frame)) == _canon(rec), f
        if "annotations" in f.parts:
            # the example's GT carries camera matrices and its own 'trackid' key (kept in extra)
            assert np.asarray(frame.attrs["intrinsic"]).shape == (3, 3)
            assert np.asarray(frame.attrs["extrinsic"]).shape == (4, 4)
            assert "trackid" in frame.lane_attrs[0]["extra"]


def test_lane_attributes_and_names():
    rec = {"file_path": "validation/s/1.jpg", "intrinsic": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
           "lane_lines": [{"uv": [[3, 2, 1], [700, 800, 900]], "category": 21, "attribute": 3, "track_id": 7,
                           "visibility": [1.0, 1.0, 0.0], "xyz": [[0, 1, 2], [3, 4, 5], [6, 7, 8]],
                           "mystery": "kept"}], "extra_key": 1}
    f = ol.record_to_frame(rec, image_path="s/1.jpg", scenario="curve")
    la = f.lane_attrs[0]
    assert (la["category"], la["category_name"], la["attribute"], la["attribute_name"]) == \
        (21, "right-curbside", 3, "right")
    assert la["track_id"] == 7 and la["visibility"] == [1.0, 1.0, 0.0] and la["xyz"][2] == [6, 7, 8]
    assert la["uv_int"] is True and la["extra"] == {"mystery": "kept"}
    assert f.lanes[0].tolist() == [[3, 700], [2, 800], [1, 900]]  # file order kept (the evaluator sorts)
    assert f.attrs["scenario"] == "curve" and f.attrs["extra"] == {"extra_key": 1}
    assert _canon(ol.frame_to_record(f)) == _canon(rec)


def test_category_names_are_the_readme_table():
    assert sorted(ol.CATEGORY_NAMES) == [*range(13), 20, 21]
    assert ol.CATEGORY_NAMES[0] == "unkown"  # OpenLane's own spelling
    assert ol.CATEGORY_NAMES[10] == "double-yellow-solid" and ol.CATEGORY_NAMES[20] == "left-curbside"
    assert ol.ATTRIBUTE_NAMES == {1: "left-left", 2: "left", 3: "right", 4: "right-right"}


def test_read_fixture_list(shared_fixtures):
    cases = shared_fixtures / "openlane2d" / "cases"
    frames = list(ol.read_dataset(cases / "annotations", list_path=cases / "test_list.txt", split="validation"))
    entries = [e for e in (cases / "test_list.txt").read_text().split("\n") if e]
    assert [f.image_path for f in frames] == entries
    assert all(f.image_size == (1280, 1920) and f.attrs["split"] == "validation" for f in frames)
    raw = [json.loads((cases / "annotations" / (e[:-4] + ".json")).read_text()) for e in entries]
    # every lane, 0- and 1-point lanes included (the evaluator skips those, the converter does not)
    assert [f.num_lanes for f in frames] == [len(r.get("lane_lines", [])) for r in raw]
    assert any(len(lane) < 2 for f in frames for lane in f.lanes)
    absent = [f for f in frames if f.attrs.get("lane_lines_absent")]
    assert len(absent) == 1 and absent[0].num_lanes == 0


def test_write_then_read_dataset(tmp_path):
    a = Frame("validation/seg/1.jpg", (1280, 1920), [[(1.5, 700), (3.25, 900)]],
              [{"category": 2, "category_name": "white-solid"}],
              {"file_path": "validation/seg/1.jpg", "scenario": "night"})
    b = Frame("validation/seg/2.jpg", (1280, 1920), [], None, {"file_path": "validation/seg/2.jpg"})
    assert ol.write_dataset([a, b], tmp_path) == 2
    back = list(ol.read_dataset(tmp_path, list_path="list.txt"))
    assert back == [a.replace(attrs={"file_path": a.attrs["file_path"]}), b]
    night = list(ol.read_dataset(tmp_path, split="test"))
    assert night == [a.replace(attrs={**a.attrs, "split": "test"})]
    walked = list(ol.read_dataset(tmp_path, split="validation"))
    assert [f.image_path for f in walked] == ["validation/seg/1.jpg", "validation/seg/2.jpg"]


def test_write_predictions_native_layout(tmp_path):
    f = Frame("seg/1.jpg", (1280, 1920), [[(1.0, 700.0), (3.0, 900.0)]])
    assert ol.write_predictions([f], tmp_path) == 1
    doc = json.loads((tmp_path / "seg" / "1.json").read_text())
    assert doc == {"file_path": "seg/1.jpg", "lane_lines": [{"uv": [[1.0, 3.0], [700.0, 900.0]], "category": 0}]}


@pytest.mark.parametrize(("text", "match"), [
    ('{"lane_lines": [{"uv": [[1, 2], [3]]}]}', r"x\.json: lane 0: 'uv' has 2 u values but 1 v values"),
    ('{"lane_lines": [{"uv": [[1, "a"], [3, 4]]}]}', r"x\.json: lane 0: 'uv' holds a value that is not a number"),
    ('{"lane_lines": [{"uv": [[1, 2]]}]}', r"x\.json: lane 0: 'uv' must be two lists"),
    ('{"lane_lines": [{"category": 1}]}', r"x\.json: lane 0 has no 'uv'"),
    ('{"lane_lines": {"uv": 1}}', r"x\.json: 'lane_lines' is not a list"),
    ('{"lane_lines": [}', r"x\.json:1: invalid JSON"),
    ('[1, 2]', r"x\.json: the label is not a JSON object"),
])
def test_bad_labels_one_line_error(tmp_path, text, match):
    p = tmp_path / "x.json"
    p.write_text(text)
    with pytest.raises(LaneFormatError, match=match) as info:
        ol.read_label(p, image_path="x.jpg")
    assert "\n" not in str(info.value)


def test_missing_label_named_and_skippable(tmp_path):
    (tmp_path / "list.txt").write_text("seg/1.jpg\nseg/2.jpg\n")
    (tmp_path / "seg").mkdir()
    (tmp_path / "seg" / "2.json").write_text('{"lane_lines": []}')
    with pytest.raises(LaneFormatError, match=r"seg/1\.json: label file not found \(listed at .*list\.txt:1\)"):
        list(ol.read_dataset(tmp_path, list_path="list.txt"))
    log = SkipLog()
    frames = list(ol.read_dataset(tmp_path, list_path="list.txt", on_error="skip", log=log))
    assert [f.image_path for f in frames] == ["seg/2.jpg"] and log.count == 1


def test_unknown_split_named():
    with pytest.raises(ValueError, match="unknown OpenLane split 'train'; choose one of: training, validation"):
        list(ol.read_dataset(".", split="train"))


def test_laneaf_writer_gives_the_ground_truth_back_within_the_tool(tmp_path):
    """Geometry preset + lane writer + evaluator: the instance mask of synthetic labels, written back as lanes,
    matches the labels (category check off: LaneAF predicts no category)."""
    from lanebench.evaluators import openlane2d as ev
    from lanebench.masks import instance_mask
    from lanebench.synth import iter_samples

    gts = [s.frame for s in iter_samples("openlane2d", frames=6, seed=5)]
    preds = [ol.laneaf_prediction(instance_mask(f, "laneaf-openlane2d"), f, "laneaf-openlane2d") for f in gts]
    assert all(not a for p in preds for a in p.lane_attrs)
    r = ev.evaluate(gts, preds, category=False)
    c = r.get()
    assert c.tp >= 0.9 * (c.tp + c.fn) and c.fp <= 0.1 * (c.tp + c.fp)
    assert ev.validation_metrics(gts, preds)["tp"] == c.tp  # no predicted category: the check is off
    ol.write_prediction_files(preds, tmp_path)
    doc = json.loads((tmp_path / ol.label_path_for(preds[0].image_path)).read_text())
    assert all(lane["category"] == 0 for lane in doc["lane_lines"])


def test_synthetic_set_layout_and_scenarios(tmp_path):
    from lanebench.evaluators import openlane2d as ev
    from lanebench.synth import generate

    generate("openlane2d", tmp_path, frames=10, seed=2)
    lists = sorted(p.name for p in (tmp_path / "test").iterdir())
    assert lists == sorted(f"1000_{s}.txt" for s in ol.SCENARIOS)
    val = list(ol.read_dataset(tmp_path, split="validation"))
    assert val and all(f.image_path.startswith("validation/segment-") for f in val)
    assert all((tmp_path / f.image_path).is_file() for f in val)
    cats = {a["category"] for f in val for a in f.lane_attrs}
    assert cats <= set(ol.CATEGORY_NAMES) and len(cats) >= 2
    # the labels scored against themselves: every scenario row perfect
    r = ev.evaluate_scenarios(f"{tmp_path}/", f"{tmp_path}/", tmp_path / "test")
    assert all(c.fp == 0 and c.fn == 0 for by_t in r.counts.values() for c in by_t.values())
    tagged = [f.attrs["scenario"] for f in ol.read_dataset(tmp_path, split="test")]
    assert len(tagged) == len(val)


def test_read_image_list_for_predict(tmp_path):
    (tmp_path / "l.txt").write_text("validation/seg/1.jpg\n\n/validation/seg/2.jpg\n")
    frames = ol.read_image_list(tmp_path / "l.txt")
    assert [(f.image_path, f.image_size, f.num_lanes) for f in frames] == \
        [("validation/seg/1.jpg", (1280, 1920), 0), ("validation/seg/2.jpg", (1280, 1920), 0)]
