"""LLAMAS converter: the real label, the official per-row lane derivation, round trips, bad input, writers."""

from __future__ import annotations

import copy
import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lanebench.converters import llamas, llamas_lanes
from lanebench.converters.llamas_lanes import DerivationError, LaneMarkers
from lanebench.errors import LaneFormatError, OfficialToolError, SkipLog
from lanebench.frame import Frame
from lanebench.index import IndexHeader, iter_index, write_index
from lanebench.stats import summarize

REAL = ("real", "llamas", "benchmarks_website_pipeline", "1419287247_0942030000.json")
CASES = ("official", "cases", "llamas")


def _real(shared: Path) -> Path:
    return shared.joinpath(*REAL)


def _all_markers(frame) -> list[list]:
    kept = [m for a in frame.lane_attrs for m in a["markers"]]
    dropped = [m for lane in frame.attrs.get("dropped_lanes", ()) for m in lane["markers"]]
    return kept + dropped


def _marker(mid, ps, pe, ws=("-1.7", "1.5", "6"), we=("-1.7", "1.5", "9")) -> dict:
    return {"lane_marker_id": mid,
            "world_start": dict(zip("xyz", ws, strict=True)), "pixel_start": {"x": str(ps[0]), "y": str(ps[1])},
            "world_end": dict(zip("xyz", we, strict=True)), "pixel_end": {"x": str(pe[0]), "y": str(pe[1])}}


def _label(*lanes: tuple[str, list[dict]]) -> dict:
    return {"image_name": "seq/1", "projection_matrix": [[1000.0, 0.0, 638.0], [0.0, 1000.0, 300.0], [0, 0, 1]],
            "lanes": [{"lane_id": lane_id, "markers": ms} for lane_id, ms in lanes]}


def _good_lane(lane_id="l0", x0=355) -> tuple[str, list[dict]]:
    return lane_id, [_marker(f"{lane_id}a", (x0, 550), (x0 + 94, 467), ("-1.7", "1.5", "6"), ("-1.7", "1.5", "9")),
                     _marker(f"{lane_id}b", (x0 + 141, 425), (x0 + 169, 400), ("-1.7", "1.5", "12"),
                             ("-1.7", "1.5", "15"))]


# ---------------------------------------------------------------------------------------------------------------
# a literal reference of the original per-row derivation (pure Python, the original's arithmetic order)


def _ref_extend(markers: list[dict]) -> list[dict]:
    usable = [m for m in markers if m["ps"][1] != m["pe"][1] and m["ps"][0] != m["pe"][0]]
    best = usable[0]
    for m in usable[1:]:
        if m["ws"][2] < best["ws"][2]:
            best = m
    if best["ws"][2] < 0:
        return markers
    (sx, sy), (ex, ey) = best["ps"], best["pe"]
    gx = (ex - sx) / (ey - sy)
    gy = (ey - sy) / (ex - sx)
    bottom_x = sx + (716 - sy) * gx
    if bottom_x < 0:
        point = (0, sy - sx * gy)
    elif bottom_x > 1276:
        point = (1276, sy + (1276 - sx) * gy)
    else:
        point = (bottom_x, 716)
    fake = {"ps": (int(round(point[0])), int(round(point[1]))), "pe": best["ps"], "ws": (0, 0, 1), "we": best["ws"]}
    return [fake, *markers]


def _ref_sample(markers: list[dict]) -> list[float]:
    per_row: list[list[int]] = [[] for _ in range(717)]
    for m in markers:
        (sx, sy), (ex, ey) = m["ps"], m["pe"]
        per_row[sy].append(sx)
        height = sy - ey
        if height > 2:
            slope = (ex - sx) / height
            step = (sy - ey) / float(height)
            for i in range(height + 1):
                per_row[int(round(sy - step * i))].append(int(round(sx + slope * step * i)))
    values = [sum(xs) / float(len(xs)) if xs else -1 for xs in per_row]
    set_rows = [y for y, v in enumerate(values) if v != -1]
    for a, b in zip(set_rows[:-1], set_rows[1:], strict=True):
        for y in range(a + 1, b):  # one row after the other, from the previous (already filled) row
            values[y] = values[y - 1] + (values[b] - values[y - 1]) / (b - y + 1)
    return [float(v) for v in values]


def _as_dicts(m: LaneMarkers) -> list[dict]:
    return [{"ps": tuple(map(int, a)), "pe": tuple(map(int, b)), "ws": tuple(map(float, c)), "we": tuple(map(float, d))}
            for a, b, c, d in zip(m.pixel_start, m.pixel_end, m.world_start, m.world_end, strict=True)]


@st.composite
def lane_markers(draw) -> LaneMarkers:
    n = draw(st.integers(1, 8))
    rows = []
    for _ in range(n):
        sy = draw(st.integers(200, 716))
        ey = draw(st.integers(max(0, sy - 120), sy + 3))
        sx = draw(st.integers(-50, 1330))
        ex = sx + draw(st.integers(-90, 90))
        z = draw(st.floats(-5, 80, allow_nan=False))
        rows.append(((sx, sy), (ex, ey), (0.0, 1.5, z), (0.0, 1.5, z + draw(st.floats(0.5, 5)))))
    ps, pe, ws, we = (np.array([r[k] for r in rows]) for k in range(4))
    return LaneMarkers(ps, pe, ws, we)


@settings(max_examples=150, deadline=None)
@given(lane_markers())
def test_derivation_equals_a_literal_reference_of_the_original(markers):
    # spline_creator._extend_lane + _sample_points, row by row and bit for bit
    dicts = _as_dicts(markers)
    try:
        expected = _ref_sample(_ref_extend(dicts))
    except (ValueError, IndexError) as exc:  # the original fails: no usable marker, or a row outside the image
        with pytest.raises(DerivationError):
            llamas_lanes.lane_row_values(markers)
        assert isinstance(exc, (ValueError, IndexError))
        return
    if any(m["ps"][1] < 0 for m in _ref_extend(dicts)):
        return
    got = llamas_lanes.lane_row_values(markers)
    assert got.tolist() == expected


def test_several_lanes_at_once_equal_one_by_one():
    rng = np.random.default_rng(3)
    lanes = []
    for _ in range(6):
        sy = rng.integers(380, 716, size=5)
        ps = np.stack([rng.integers(0, 1276, size=5), sy], axis=1)
        pe = ps + np.stack([rng.integers(-40, 40, size=5), -rng.integers(3, 60, size=5)], axis=1)
        z = rng.uniform(3, 50, size=5)
        lanes.append(LaneMarkers(ps, pe, np.stack([z * 0, z * 0, z], 1), np.stack([z * 0, z * 0, z + 2], 1)))
    together = llamas_lanes.lanes_row_values(lanes)
    assert together.shape == (6, 717)
    for k, m in enumerate(lanes):
        assert together[k].tolist() == llamas_lanes.lane_row_values(m).tolist()


def test_gap_filling_is_the_original_recurrence_not_a_closed_form():
    # rows 600 (x 0) and 603 (x 1): the original fills 601 with 0 + 1/3 and 602 with 1/3 + (1 - 1/3)/2
    ps = np.array([[0, 600], [1, 603]])
    values = llamas_lanes.sample_points(ps, ps)
    assert values[601] == 0 + (1 - 0) / 3
    assert values[602] == values[601] + (1 - values[601]) / 2
    assert values[599] == -1 and values[604] == -1  # no extrapolation


def test_sampling_rounds_half_to_even_and_averages_each_row():
    # marker (10, 600) -> (13, 596): x = 10 + 0.75 i rounds 10.75 -> 11, 11.5 -> 12 (even), 12.25 -> 12
    values = llamas_lanes.sample_points(np.array([[10, 600]]), np.array([[13, 596]]))
    assert values[596:601].tolist() == [13.0, 12.0, 12.0, 11.0, 10.0]
    # two markers on one row: the row's value is their mean; start.x counts twice for tall markers, as there
    two = llamas_lanes.sample_points(np.array([[10, 500], [21, 500]]), np.array([[10, 500], [21, 500]]))
    assert two[500] == 15.5


def test_extension_reaches_the_bottom_row_or_the_image_side():
    def ext(ps, pe, z=5.0):
        m = LaneMarkers([ps], [pe], [[0, 0, z]], [[0, 0, z + 3]])
        return llamas_lanes.extend_lane(m)[0][0].tolist()

    assert ext((400, 600), (420, 580)) == [284, 716]  # bottom row
    assert ext((100, 600), (140, 580)) == [0, 650]  # leaves through the left side: (0, y at x = 0)
    assert ext((1200, 600), (1160, 580)) == [1276, 638]  # right side
    m = LaneMarkers([[400, 600]], [[420, 580]], [[0, 0, -1.0]], [[0, 0, 2.0]])
    assert len(llamas_lanes.extend_lane(m)[0]) == 1  # world_start.z < 0: no extension


def test_extension_failures_name_the_original_exception():
    vertical = LaneMarkers([[700, 700], [700, 590]], [[700, 600], [700, 500]], [[0, 0, 5]] * 2, [[0, 0, 8]] * 2)
    with pytest.raises(DerivationError) as err:
        llamas_lanes.lane_row_values(vertical)
    assert err.value.original == "ValueError"  # min() of an empty sequence
    flat_z = LaneMarkers([[400, 600]], [[420, 580]], [[0, 0, 5.0]], [[1, 0, 5.0]])
    with pytest.raises(DerivationError) as err:
        llamas_lanes.lane_row_values(flat_z)
    assert err.value.original == "ZeroDivisionError"
    low = LaneMarkers([[400, 717]], [[420, 700]], [[0, 0, 5.0]], [[0, 0, 7.0]])
    with pytest.raises(DerivationError) as err:
        llamas_lanes.sample_points(low.pixel_start, low.pixel_end)
    assert err.value.original == "IndexError"


def test_fix_lane_names_sorts_as_strings_and_renumbers():
    assert llamas_lanes.fix_lane_names(["l3", "l2", "l0", "r0", "r2"]) == ["l2", "l1", "l0", "r0", "r1"]
    assert llamas_lanes.fix_lane_names(["l10", "l2"]) == ["l0", "l1"]  # "l10" < "l2"
    assert llamas_lanes.fix_lane_names(["l2", "l0", "r1", "r3", "l2", "r2"]) == ["l2", "l0", "r0", "r2", "l2", "r1"]
    with pytest.raises(DerivationError) as err:
        llamas_lanes.fix_lane_names(["l0", "x1"])
    assert err.value.original == "KeyError"


def test_drop_rule_is_the_pixel_start_height_first():
    assert llamas_lanes.drop_reason(np.array([400, 419])) == llamas_lanes.REASON_SHORT
    assert llamas_lanes.drop_reason(np.array([400, 420])) is None
    assert llamas_lanes.drop_reason(np.array([600])) == llamas_lanes.REASON_SHORT
    with pytest.raises(DerivationError):
        llamas_lanes.drop_reason(np.array([], dtype=int))


# ---------------------------------------------------------------------------------------------------------------
# the real label file


def test_real_label_counts_match_validation(shared_fixtures):
    path = _real(shared_fixtures)
    frame = llamas.read_label(path)
    markers = _all_markers(frame)
    # VALIDATION.md: 9 lanes, 195 markers (r2 130, l0 and r0 18 each), 8 zero-length, 11 with start.y < end.y
    assert frame.num_lanes + len(frame.attrs["dropped_lanes"]) == 9
    assert len(markers) == 195
    per_lane = {a["source_lane_id"]: len(a["markers"]) for a in frame.lane_attrs}
    assert (per_lane["r2"], per_lane["l0"], per_lane["r0"]) == (130, 18, 18)
    assert sum(m[1] == m[2] for m in markers) == 8
    assert sum(int(m[1][1]) < int(m[2][1]) for m in markers) == 11
    assert len({m[0] for m in markers}) == 195
    values = [v for m in markers for point in m[1:5] for v in point]
    assert len(values) == 1950 and all(isinstance(v, str) for v in values)
    xs = [int(v) for m in markers for v in (m[1][0], m[2][0])]
    ys = [int(v) for m in markers for v in (m[1][1], m[2][1])]
    assert (min(xs), max(xs), min(ys), max(ys)) == (3, 1275, 384, 713)
    assert frame.image_size == (717, 1276)
    assert frame.attrs["image_name"] == "1419287247_0942030000"


def test_real_label_drops_what_read_json_drops(shared_fixtures):
    raw = json.loads(_real(shared_fixtures).read_text())
    frame = llamas.read_label(_real(shared_fixtures))
    short = [lane["lane_id"] for lane in raw["lanes"]
             if max(int(m["pixel_start"]["y"]) for m in lane["markers"])
             - min(int(m["pixel_start"]["y"]) for m in lane["markers"]) < 20]
    assert [d["lane_id"] for d in frame.attrs["dropped_lanes"]] == short
    assert frame.attrs["dropped"] == {llamas_lanes.REASON_SHORT: len(short)}
    assert [a["source_lane_id"] for a in frame.lane_attrs] == [lane["lane_id"] for lane in raw["lanes"]
                                                               if lane["lane_id"] not in short]
    summary = summarize([frame])
    assert summary.dropped[llamas_lanes.REASON_SHORT] == len(short)
    assert "dropped as the official tool does" in summary.format()
    # each kept lane: one point per row, rows contiguous from its top to the bottom row reached by the extension
    for lane in frame.lanes:
        rows = lane[:, 1]
        assert np.array_equal(rows, np.arange(rows[0], rows[-1] + 1))


@pytest.mark.parametrize("name", ["1419287247_0942030000.json", "1419287247_0942030000_bad.json"])
def test_real_label_round_trips_through_the_index(shared_fixtures, tmp_path, name):
    path = _real(shared_fixtures).with_name(name)
    frame = llamas.read_label(path)
    index = tmp_path / "index.jsonl"
    write_index(index, IndexHeader("llamas", None, llamas.VERSION, str(path.parent)), [frame])
    (back,) = list(iter_index(index))
    assert back == frame
    assert llamas.write_dataset([back], tmp_path / "out") == 1
    written = tmp_path / "out" / llamas.label_path_for_image(frame.image_path)
    assert json.loads(written.read_text()) == json.loads(path.read_text())


def test_fixture_labels_round_trip(shared_fixtures, tmp_path):
    labels = sorted(shared_fixtures.joinpath(*CASES).glob("labels*/**/*.json"))
    labels = [p for p in labels if "empty_marker" not in str(p) and "vertical" not in str(p)]
    assert len(labels) >= 30
    for path in labels:
        frame = llamas.read_label(path)
        assert llamas.frame_to_record(frame) == json.loads(path.read_text())


def test_renamed_ids_case(shared_fixtures):
    path = next(shared_fixtures.joinpath(*CASES, "labels_special", "renamed_ids").rglob("*.json"))
    frame = llamas.read_label(path)
    assert [a["source_lane_id"] for a in frame.lane_attrs] == ["l2", "l0", "r1", "r3", "l2", "r2"]
    assert [a["lane_id"] for a in frame.lane_attrs] == ["l2", "l0", "r0", "r2", "l2", "r1"]


@pytest.mark.parametrize(("case", "original"), [("empty_marker_list", "ValueError"),
                                                ("vertical_markers", "ValueError")])
def test_special_labels_the_original_cannot_read(shared_fixtures, case, original):
    path = next(shared_fixtures.joinpath(*CASES, "labels_special", case).rglob("*.json"))
    with pytest.raises(OfficialToolError) as err:
        llamas.read_label(path)
    assert err.value.original == original
    assert err.value.path == str(path) and "'r0'" in err.value.reason


# ---------------------------------------------------------------------------------------------------------------
# records, paths, layouts


def test_record_round_trip_keeps_strings_and_order():
    rec = _label(_good_lane("l2", 200), ("l9", [_marker("s", (600, 500), (605, 495))]), _good_lane("r1", 700))
    frame = llamas.record_to_frame(rec, label_path="labels/train/seq/1.json")
    assert frame.attrs["split"] == "train"
    assert [a["lane_id"] for a in frame.lane_attrs] == ["l0", "r0"]  # l9 dropped, then renumbered
    assert frame.attrs["dropped"] == {llamas_lanes.REASON_SHORT: 1}
    assert llamas.frame_to_record(frame) == rec
    assert list(llamas.frame_to_record(frame)) == ["image_name", "projection_matrix", "lanes"]


def test_unknown_keys_are_kept():
    rec = _label(_good_lane())
    rec["extra_top"] = {"a": 1}
    rec["lanes"][0]["note"] = "x"
    rec["lanes"][0]["markers"][0]["confidence"] = "0.5"
    frame = llamas.record_to_frame(rec, label_path="labels/valid/s/2.json")
    assert llamas.frame_to_record(frame) == rec


def test_paths_follow_the_dataset_layout(shared_fixtures):
    first = shared_fixtures.joinpath("real", "llamas", "lists", "test.txt").read_text().splitlines()[0]
    image = first.lstrip("/")
    label = llamas.label_path_for_image(image)
    assert label.startswith("labels/test/images-2014-12-22-13-22-35_mapping_280S_2nd_lane/")
    assert llamas.image_path_for_label("/data/" + label) == image
    assert llamas.label_key(label) == llamas.label_key(image) == "/".join(image.split("/")[2:]).replace(
        "_color_rect.png", "")


def test_read_dataset_by_split_and_by_list(shared_fixtures, tmp_path):
    frames = list(llamas.read_dataset(shared_fixtures.joinpath(*CASES, "labels", "valid")))
    assert len(frames) == 24 and all(f.attrs["split"] == "valid" for f in frames)
    assert [f.image_path for f in frames] == sorted(f.image_path for f in frames)
    llamas.write_dataset(frames, tmp_path)
    again = list(llamas.read_dataset(tmp_path, split="valid"))
    assert again == frames
    assert list(llamas.read_dataset(tmp_path)) == frames  # every split under labels/
    lst = tmp_path / "list" / "val.txt"
    lst.parent.mkdir()
    lst.write_text("".join(f"/{f.image_path} 1 1 1 1\n" for f in frames[::-1][:5]) + "\n")
    assert [f.image_path for f in llamas.read_dataset(tmp_path, list_path="list/val.txt")] == [
        f.image_path for f in frames[::-1][:5]]


def test_test_list_without_public_labels_gives_unlabelled_frames(shared_fixtures, tmp_path):
    lines = shared_fixtures.joinpath("real", "llamas", "lists", "test.txt").read_text().splitlines()[:3]
    (tmp_path / "list").mkdir()
    (tmp_path / "list" / "test.txt").write_text("\n".join(lines) + "\n")
    frames = list(llamas.read_dataset(tmp_path, list_path="list/test.txt"))
    assert [f.image_path for f in frames] == [line.lstrip("/") for line in lines]
    assert all(f.num_lanes == 0 and f.attrs["labelled"] is False for f in frames)
    (tmp_path / "labels" / "test").mkdir(parents=True)  # labels exist now, but not these: an error at line 1
    with pytest.raises(LaneFormatError, match=r"test\.txt:1: no label file"):
        list(llamas.read_dataset(tmp_path, list_path="list/test.txt"))


# ---------------------------------------------------------------------------------------------------------------
# bad input


def _bad(mutate) -> dict:
    rec = _label(_good_lane(), _good_lane("r0", 700))
    mutate(rec)
    return rec


@pytest.mark.parametrize(("mutate", "match"), [
    (lambda r: r["lanes"][0]["markers"][0]["pixel_start"].update(x="12.5"), "not an integer"),
    (lambda r: r["lanes"][0]["markers"][1]["world_end"].update(z="abc"), "not a number"),
    (lambda r: r["lanes"][0]["markers"][1]["world_end"].update(z="nan"), "not a finite number"),
    (lambda r: r["lanes"][1]["markers"][0]["pixel_end"].update(y=True), "expected an integer"),
    (lambda r: r["lanes"][1]["markers"][0].pop("world_start"), "world_start"),
    (lambda r: r["lanes"][1]["markers"][0]["pixel_start"].pop("y"), "lacks 'y'"),
    (lambda r: r["lanes"][1].pop("markers"), "missing key 'markers'"),
    (lambda r: r.pop("projection_matrix"), "missing key 'projection_matrix'"),
    (lambda r: r.update(projection_matrix=[[1, 0], [0, 1]]), "3 x 3"),
    (lambda r: r["lanes"][0].update(lane_id=3), "lane_id must be a string"),
])
def test_bad_values_raise_lane_format_errors(mutate, match):
    with pytest.raises(LaneFormatError, match=match):
        llamas.record_to_frame(_bad(mutate), label_path="labels/valid/s/1.json")


def test_marker_rows_outside_the_image_are_rejected():
    rec = _bad(lambda r: r["lanes"][0]["markers"][0]["pixel_start"].update(y="717"))
    with pytest.raises(OfficialToolError) as err:
        llamas.record_to_frame(rec, label_path="labels/valid/s/1.json")
    assert err.value.original == "IndexError" and "717" in err.value.reason
    rec = _bad(lambda r: r["lanes"][0]["markers"][1]["pixel_end"].update(y="-3"))
    with pytest.raises(LaneFormatError, match="row -1, outside") as err:  # the original wraps around: refused
        llamas.record_to_frame(rec, label_path="labels/valid/s/1.json")
    assert not isinstance(err.value, OfficialToolError)


def test_empty_marker_list_and_bad_lane_id_fail_as_in_the_original():
    with pytest.raises(OfficialToolError) as err:
        llamas.record_to_frame(_label(_good_lane(), ("r0", [])), label_path="x/1.json")
    assert err.value.original == "ValueError"
    with pytest.raises(OfficialToolError) as err:
        llamas.record_to_frame(_label(_good_lane("m0")), label_path="x/1.json")
    assert err.value.original == "KeyError"


def test_errors_name_file_and_line(tmp_path):
    good = json.dumps(_label(_good_lane(), _good_lane("r0", 700)), indent=1)
    path = tmp_path / "labels" / "valid" / "s" / "1.json"
    path.parent.mkdir(parents=True)
    path.write_text(good[: len(good) // 2])
    with pytest.raises(LaneFormatError) as err:
        llamas.read_label(path)
    assert err.value.path == str(path) and err.value.line is not None and "truncated" in err.value.reason
    bad = good.replace('"x": "841"', '"x": "8 1"')  # the r0 marker b pixel_start
    assert bad != good
    path.write_text(bad)
    with pytest.raises(LaneFormatError) as err:
        llamas.read_label(path)
    assert err.value.line == next(i for i, line in enumerate(bad.splitlines(), 1) if '"r0b"' in line)
    log = SkipLog()
    (tmp_path / "labels" / "valid" / "s" / "2.json").write_text(good)
    frames = list(llamas.read_dataset(tmp_path, split="valid", on_error="skip", log=log))
    assert len(frames) == 1 and log.count == 1 and log.errors[0].path == str(path)


# ---------------------------------------------------------------------------------------------------------------
# prediction formats


def test_lines_txt_round_trip_and_errors(tmp_path):
    lanes = [np.array([[1.5, 300.0], [2.25, 301.0], [-3.0, 310.0]]), np.empty((0, 2)), np.array([[1e-7, 5.0]])]
    text = llamas.format_lines_txt(lanes)
    back = llamas.parse_lines_txt(text)
    assert len(back) == 3 and all(np.array_equal(a, b) for a, b in zip(lanes, back, strict=True))
    with pytest.raises(OfficialToolError) as err:
        llamas.parse_lines_txt("1 2 3\n", path="p.lines.txt")
    assert err.value.original == "IndexError" and err.value.line == 1
    with pytest.raises(OfficialToolError, match="'x'"):
        llamas.parse_lines_txt("1 2\n1 x\n")
    with pytest.raises(LaneFormatError, match="NaN"):
        llamas.parse_lines_txt("nan 2\n")


def test_prediction_writer_uses_the_official_layout(shared_fixtures, tmp_path):
    frames = list(llamas.read_dataset(shared_fixtures.joinpath(*CASES, "labels", "valid")))
    assert llamas.write_predictions(frames, tmp_path, all_lanes=True) == 24
    for f in frames:
        assert (tmp_path / (llamas.frame_key(f) + ".lines.txt")).is_file()
    back = {llamas.frame_key(f): f for f in llamas.read_predictions(tmp_path)}
    for f in frames:
        assert all(np.array_equal(a, b) for a, b in zip(f.lanes, back[llamas.frame_key(f)].lanes, strict=True))
    # by default only the lanes the official ground truth can hold (l1, l0, r0, r1), in order
    assert llamas.write_predictions(frames, tmp_path / "scored") == 24
    back = {llamas.frame_key(f): f for f in llamas.read_predictions(tmp_path / "scored")}
    for f in frames:
        kept = [lane for lane, a in zip(f.lanes, f.lane_attrs, strict=True) if a["lane_id"] in llamas_lanes.FOUR_LANES]
        got = back[llamas.frame_key(f)].lanes
        assert len(kept) <= 4 and all(np.array_equal(a, b) for a, b in zip(kept, got, strict=True))


def test_prediction_lanes_keep_the_last_lane_of_an_id_and_unnamed_lanes():
    # the official derivation keys lanes by id: a repeated id keeps its last lane (fix_lane_names(["l0", "l0"]))
    lanes = [np.array([[float(k), 700.0], [float(k), 716.0]]) for k in range(5)]
    f = Frame("color_images/valid/s/1_color_rect.png", (717, 1276), lanes,
              lane_attrs=[{"lane_id": "l1"}, {"lane_id": "r2"}, {"lane_id": "l1"}, {}, {"lane_id": "r0"}])
    assert [lane[0, 0] for lane in llamas.prediction_lanes(f)] == [2.0, 3.0, 4.0]
    assert len(llamas.prediction_lanes(Frame(f.image_path, f.image_size, lanes))) == 5


def test_regression_record_interpolates_and_fills():
    frame = llamas.record_to_frame(_label(_good_lane()), label_path="labels/valid/s/1.json")
    rec = llamas.regression_record(frame, rows=717)
    lane = frame.lanes[0]
    assert rec["l0"][int(lane[0, 1])] == lane[0, 0] and rec["l0"][716] == lane[-1, 0]
    assert rec["l0"][int(lane[0, 1]) - 1] == -1.0 and rec["r0"] == [-1.0] * 717
    assert len(llamas.regression_record(frame)["l0"]) == 417
    with pytest.raises(ValueError):
        llamas.regression_record(frame, rows=400)


# ---------------------------------------------------------------------------------------------------------------
# synthetic datasets


@pytest.mark.parametrize("seed", [0, 7])
def test_synthetic_labels_round_trip(seed):
    from lanebench.synth import iter_samples

    for sample in iter_samples("llamas", frames=4, seed=seed):
        label = sample.native["label"]
        frame = llamas.record_to_frame(copy.deepcopy(label), label_path=sample.native["label_path"])
        assert frame == sample.frame
        assert llamas.frame_to_record(frame) == label
        assert Counter(a["lane_id"][0] for a in frame.lane_attrs) <= Counter(
            lane["lane_id"][0] for lane in label["lanes"])


def test_splits_tuple_names_the_accepted_splits(tmp_path):
    assert llamas.SPLITS == ("train", "valid", "val", "test") and llamas.SPLIT_FOLDERS == ("train", "valid", "test")
    with pytest.raises(ValueError, match=r"unknown LLAMAS split 'dev'; choose one of: train, valid, val, test \("):
        next(llamas.read_dataset(tmp_path, split="dev"))
    (tmp_path / "labels" / "dev").mkdir(parents=True)  # a folder of the layout is read under its own name
    assert list(llamas.read_dataset(tmp_path, split="dev")) == []


def test_gap_filling_kernel_gives_the_python_loops_bits():
    """_fill_gaps with numba (issue 12.2) against its Python loop on random rows: the same doubles, every cell."""
    pytest.importorskip("numba")
    from lanebench.converters.llamas_lanes import _fill_gaps

    rng = np.random.default_rng(21)
    filled = 0
    for _ in range(200):
        k = int(rng.integers(1, 6))
        values = rng.uniform(-50, 1300, (k, 717))
        is_set = rng.random((k, 717)) < rng.uniform(0.01, 0.5)
        values[~is_set] = -1.0
        a, b = values.copy(), values.copy()
        _fill_gaps(a, is_set, jit=True)
        _fill_gaps(b, is_set, jit=False)
        assert a.tobytes() == b.tobytes()
        filled += int((a != values).sum())
    assert filled > 10_000


def test_fast_lane_parser_gives_the_checking_parsers_lanes_or_defers_to_it():
    """llamas._fast_lanes (the one-pass path every well-formed label takes) either returns the lanes the checking
    parser (_parse_lane per lane) gives for the same label, or None (then the checking parser decides; it must
    then be the one to raise where a label is bad), on well-formed labels and on labels with one thing changed: a
    value's type (int, float, bool, None, a list), a point with a key missing or added, a marker with a key
    missing, added or renamed, a lane with a key added or a value of the wrong type."""
    rng = np.random.default_rng(3)

    def marker(k: int) -> dict:
        def xy() -> dict:
            return {"x": str(int(rng.integers(-50, 1300))), "y": str(int(rng.integers(0, 716)))}

        def xyz() -> dict:
            return {c: f"{rng.normal(0, 20):.6f}" for c in "xyz"}

        return {"lane_marker_id": f"l0_{k}", "world_start": xyz(), "world_end": xyz(), "pixel_start": xy(),
                "pixel_end": xy()}

    marker_changes = [
        lambda m: m["pixel_start"].update(x=int(m["pixel_start"]["x"])),
        lambda m: m["pixel_end"].update(y=float(m["pixel_end"]["y"])),
        lambda m: m["pixel_start"].update(x=True),
        lambda m: m["world_start"].update(z=1.5),
        lambda m: m["world_end"].update(x=None),
        lambda m: m["world_end"].update(y="nan"),
        lambda m: m["pixel_start"].update(y="12.5"),
        lambda m: m["pixel_start"].update(x=str(2**31)),
        lambda m: m["pixel_end"].pop("x"),
        lambda m: m["world_start"].update(w="1"),
        lambda m: m.pop("world_end"),
        lambda m: m.update(extra=1),
        lambda m: m.update(pixel_start=[1, 2]),
        lambda m: m.update(marker_id=m.pop("lane_marker_id")),
    ]
    lane_changes = [
        lambda lane: lane.update(extra="x"),
        lambda lane: lane.update(lane_id=3),
        lambda lane: lane.update(markers={}),
        lambda lane: lane.update(markers=[]),
        lambda lane: lane.pop("lane_id"),
    ]
    where = llamas._Where("<test>", None)
    fast_count = 0
    for trial in range(400):
        lanes = [{"lane_id": f"l{j}", "markers": [marker(k) for k in range(int(rng.integers(1, 8)))]}
                 for j in range(int(rng.integers(1, 5)))]
        lane = lanes[int(rng.integers(len(lanes)))]
        if trial % 3 == 1:
            marker_changes[int(rng.integers(len(marker_changes)))](lane["markers"][int(rng.integers(len(
                lane["markers"])))])
        elif trial % 3 == 2 and trial % 2:
            lane_changes[int(rng.integers(len(lane_changes)))](lane)
        for raw in (False, True):
            fast = llamas._fast_lanes(lanes, raw)
            if fast is None:
                continue
            fast_count += 1
            slow = [llamas._parse_lane(lane, i, where, raw) for i, lane in enumerate(lanes)]
            assert len(fast) == len(slow)
            for f, g in zip(fast, slow, strict=True):
                assert (f.lane_id, f.extra) == (g.lane_id, g.extra)
                assert f.markers == g.markers and (raw or f.markers == [])  # raw=False: no original values
                for name in ("pixel_start", "pixel_end", "world_start", "world_end"):
                    a, b = getattr(f.parsed, name), getattr(g.parsed, name)
                    assert a.dtype == b.dtype and np.array_equal(a, b)
    assert fast_count > 300


def test_raw_false_keeps_no_original_marker_values_on_either_parser():
    """parse_label(raw=False) leaves LabelLane.markers empty, also for a label the fast parser defers (a marker
    with an extra key: the checking parser); the parsed arrays are the same as with raw=True."""
    record = _label(_good_lane("l0"), _good_lane("l1", 600))
    record["lanes"][1]["markers"][0]["note"] = "extra"  # off the fast path
    assert llamas._fast_lanes(record["lanes"], False) is None
    quiet, full = llamas.parse_label(record, raw=False), llamas.parse_label(record, raw=True)
    assert [lane.markers for lane in quiet.lanes] == [[], []]
    assert [len(lane.markers) for lane in full.lanes] == [2, 2] and full.lanes[1].markers[0][-1] == {"note": "extra"}
    for q, f in zip(quiet.lanes, full.lanes, strict=True):
        assert np.array_equal(q.parsed.pixel_start, f.parsed.pixel_start)
        assert np.array_equal(q.parsed.world_end, f.parsed.world_end)
