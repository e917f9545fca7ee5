"""Bring your own data (issue 14): labelme / CVAT / mask readers, `lanebench export`, `lanebench info`.

Every sample is written by the test itself (no downloaded data): small hand-written labelme files, a CVAT XML and
masks drawn with OpenCV, with 1-point polylines, lanes drawn bottom-up and top-down, lanes crossing the image
border, overlapping mask instances and image sizes that no benchmark has.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from lanebench.cli import main
from lanebench.converters import culane, cvat, labelme, llamas, masks, tusimple
from lanebench.errors import LaneFormatError, SkipLog
from lanebench.export import ExportReport, ego_positions, lane_on_rows, sample_rows, step_rows
from lanebench.frame import Frame
from lanebench.index import IndexHeader, iter_index, write_index

H, W = 480, 640  # an image size of no benchmark


# ------------------------------------------------------------------------------------------------ sample writers
def _labelme(path: Path, image: str, shapes: list[dict], size: tuple[int, int] = (H, W), **extra) -> None:
    rec = {"version": "5.4.1", "flags": {}, "shapes": shapes, "imagePath": image, "imageData": None,
           "imageHeight": size[0], "imageWidth": size[1], **extra}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(rec, indent=2), encoding="utf-8")


def _shape(points, label="lane", kind="linestrip", **extra) -> dict:
    return {"label": label, "points": points, "group_id": None, "description": "", "shape_type": kind,
            "flags": {}, **extra}


# Lanes of the labelme sample (x, y), in drawing order:
LEFT_UP = [[150.0, 470.0], [230.0, 350.0], [300.0, 250.0]]           # drawn bottom-up
RIGHT_DOWN = [[360.0, 250.0], [450.0, 350.0], [560.0, 470.0]]        # drawn top-down
CROSSING = [[-40.0, 460.0], [60.0, 330.0], [120.0, 255.0]]            # starts left of the image
OUTER_RIGHT = [[500.0, 250.0], [700.0, 420.0]]                        # leaves through the right border


@pytest.fixture()
def labelme_root(tmp_path: Path) -> Path:
    root = tmp_path / "data"
    _labelme(root / "train" / "a.json", "a.jpg",
             [_shape(LEFT_UP, "solid"), _shape(RIGHT_DOWN, "dashed", group_id=2),
              _shape(CROSSING, kind="line"), _shape(OUTER_RIGHT, kind="polygon"),
              _shape([[10, 10], [50, 40]], "car", kind="rectangle"),
              _shape([[320.0, 300.0]], "dot")])                       # a 1-point polyline
    _labelme(root / "test" / "b.json", "..\\images\\b.jpg", [_shape(LEFT_UP)], size=(720, 1280))
    return root


# --------------------------------------------------------------------------------------------------- row sampling
def test_sample_rows_interpolates_without_extrapolating_either_direction():
    rows = step_rows(H, 10)
    up, down = np.array(LEFT_UP), np.array(LEFT_UP)[::-1]
    x_up, x_down = sample_rows(up, rows), sample_rows(down, rows)
    np.testing.assert_array_equal(x_up, x_down)
    inside = (rows >= 250) & (rows <= 470)
    assert np.isnan(x_up[~inside]).all() and not np.isnan(x_up[inside]).any()
    np.testing.assert_allclose(x_up[inside], np.interp(rows[inside], up[::-1, 1], up[::-1, 0]))
    assert x_up[rows == 350][0] == 230.0  # a row holding a point gets exactly its x


def test_ego_positions_order_lanes_from_the_centre():
    lanes = [np.array(p) for p in (LEFT_UP, RIGHT_DOWN, CROSSING, OUTER_RIGHT)]
    assert ego_positions(lanes, (H, W)) == [-1, 1, -2, 2]


# -------------------------------------------------------------------------------------------------------- labelme
def test_labelme_reads_lanes_in_order_with_labels_and_sizes(labelme_root: Path):
    frames = list(labelme.read_dataset(labelme_root))
    assert [f.image_path for f in frames] == ["images/b.jpg", "train/a.jpg"]  # sorted by JSON path
    b, a = frames
    assert b.image_size == (720, 1280) and b.attrs["split"] == "test"
    assert a.image_size == (H, W) and a.attrs["split"] == "train"
    assert [lane.tolist() for lane in a.lanes] == [LEFT_UP, RIGHT_DOWN, CROSSING, OUTER_RIGHT, [[320.0, 300.0]]]
    assert [la["label"] for la in a.lane_attrs] == ["solid", "dashed", "lane", "lane", "dot"]
    assert [la["index"] for la in a.lane_attrs] == [0, 1, 2, 3, 5]
    assert a.lane_attrs[1]["group_id"] == 2 and a.lane_attrs[3]["shape_type"] == "polygon"
    assert dict(a.attrs["dropped"]) == {"labelme shape 'rectangle'": 1}


def test_labelme_split_reads_one_folder(labelme_root: Path):
    assert [f.image_path for f in labelme.read_dataset(labelme_root, split="train")] == ["train/a.jpg"]


@pytest.mark.parametrize(("text", "line", "match"), [
    ('{"shapes": [\n  {"points": [[1, 2]]\n', 3, "invalid JSON"),
    ('{"imagePath": "a.jpg", "imageHeight": 4, "imageWidth": 4,\n "shapes": [\n {"shape_type": "line",\n'
     ' "points": [[1, "x"]]}]}', 4, r"shape 0 .* point 0: expected \[x, y\]"),
    ('{"imagePath": "a.jpg", "imageWidth": 4, "shapes": []}', None, "missing key 'imageHeight'"),
    ('{"imagePath": "../../a.jpg", "imageHeight": 4, "imageWidth": 4, "shapes": []}', None, "outside the root"),
])
def test_labelme_errors_name_file_and_line(tmp_path: Path, text: str, line: int | None, match: str):
    (tmp_path / "x.json").write_text(text, encoding="utf-8")
    with pytest.raises(LaneFormatError, match=match) as info:
        list(labelme.read_dataset(tmp_path))
    assert info.value.path.endswith("x.json") and info.value.line == line
    log = SkipLog()
    assert list(labelme.read_dataset(tmp_path, on_error="skip", log=log)) == [] and log.count == 1


def test_labelme_write_read_round_trip(labelme_root: Path, tmp_path: Path):
    frames = list(labelme.read_dataset(labelme_root, split="train"))
    labelme.write_dataset(frames, tmp_path / "out")
    back = list(labelme.read_dataset(tmp_path / "out"))
    assert [f.image_path for f in back] == ["train/a.jpg"]
    assert [lane.tolist() for lane in back[0].lanes] == [lane.tolist() for lane in frames[0].lanes]
    assert [a["label"] for a in back[0].lane_attrs] == [a["label"] for a in frames[0].lane_attrs]


# ----------------------------------------------------------------------------------------------------------- CVAT
CVAT_XML = """<?xml version="1.0" encoding="utf-8"?>
<annotations>
  <version>1.1</version>
  <meta><task><name>roads</name></task></meta>
  <image id="0" name="seq/0001.png" subset="train" width="640" height="480">
    <polyline label="lane" source="manual" occluded="0" points="150.0,470.0;230.0,350.0;300.0,250.0" z_order="0">
      <attribute name="type">solid</attribute>
    </polyline>
    <box label="car" source="manual" occluded="1" xtl="1" ytl="2" xbr="30" ybr="40" z_order="0"/>
    <polyline label="lane" source="manual" occluded="1" points="360,250;450,350;560,470" z_order="1">
      <attribute name="type">dashed</attribute>
    </polyline>
    <polygon label="curb" source="manual" occluded="0" points="-40,460;60,330;120,255" z_order="0"/>
    <polyline label="lane" source="manual" occluded="0" points="320,300" z_order="0"/>
  </image>
  <image id="1" name="seq/0002.png" subset="val" width="1920" height="1080">
  </image>
</annotations>
"""


def test_cvat_reads_images_lanes_and_attributes(tmp_path: Path):
    (tmp_path / "annotations.xml").write_text(CVAT_XML, encoding="utf-8")
    a, b = cvat.read_dataset(tmp_path)
    assert (a.image_path, a.image_size, a.attrs["split"], a.attrs["cvat_id"]) == ("seq/0001.png", (H, W), "train", 0)
    assert [lane.tolist() for lane in a.lanes] == [LEFT_UP, RIGHT_DOWN, CROSSING, [[320.0, 300.0]]]
    assert [la.get("attributes") for la in a.lane_attrs] == [{"type": "solid"}, {"type": "dashed"}, None, None]
    assert [la["shape"] for la in a.lane_attrs] == ["polyline", "polyline", "polygon", "polyline"]
    assert [la["index"] for la in a.lane_attrs] == [0, 2, 3, 4] and a.lane_attrs[1]["occluded"] == 1
    assert dict(a.attrs["dropped"]) == {"cvat <box>": 1}
    assert b.image_size == (1080, 1920) and b.num_lanes == 0
    assert [f.image_path for f in cvat.read_dataset(tmp_path, split="val")] == ["seq/0002.png"]


@pytest.mark.parametrize(("xml", "line", "match"), [
    ('<annotations>\n<image id="0" name="a.jpg" width="4" height="4">\n<polyline label="l" points="1,2;3"/>\n'
     '</image></annotations>', 3, "points: point 2 is '3'"),
    ('<annotations>\n<image id="0" name="a.jpg" width="4" height="0">\n</image></annotations>', 2, "height='0'"),
    ('<annotations>\n<track id="0" label="lane"></track></annotations>', 2, "CVAT for video"),
    ('<annotations>\n<image id="0" name="a.jpg" width="4" height="4">\n</annotations>', 3, "invalid XML"),
    ('<?xml version="1.0"?>\n<!DOCTYPE a [<!ENTITY x SYSTEM "file:///etc/passwd">]>\n<annotations>&x;</annotations>',
     2, "DOCTYPE"),
    ('<?xml version="1.0"?>\n<!DOCTYPE a [<!ENTITY l0 "ha"><!ENTITY l1 "&l0;&l0;&l0;&l0;">]><annotations>&l1;'
     '</annotations>', 2, "DOCTYPE"),
])
def test_cvat_errors_name_file_and_line_and_entities_are_refused(tmp_path: Path, xml: str, line: int, match: str):
    path = tmp_path / "bad.xml"
    path.write_text(xml, encoding="utf-8")
    with pytest.raises(LaneFormatError, match=match) as info:
        list(cvat.read_dataset(tmp_path, list_path="bad.xml"))
    assert info.value.path == str(path) and info.value.line == line


def test_cvat_skip_keeps_the_good_images(tmp_path: Path):
    xml = ('<annotations><image id="0" name="a.jpg" width="4" height="4"><polyline label="l" points="x"/></image>'
           '<image id="1" name="b.jpg" width="4" height="4"/></annotations>')
    (tmp_path / "annotations.xml").write_text(xml, encoding="utf-8")
    log = SkipLog()
    assert [f.image_path for f in cvat.read_dataset(tmp_path, on_error="skip", log=log)] == ["b.jpg"]
    assert log.count == 1


# ---------------------------------------------------------------------------------------------------------- masks
def _draw(mask: np.ndarray, pts, value: int, width: int = 9) -> None:
    p = np.asarray(pts, dtype=np.int32)
    cv2.polylines(mask, [p], False, int(value), width)


def _write_png(path: Path, image: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), image)


def test_instance_mask_lanes_are_row_centres_and_overlaps_keep_their_rows(tmp_path: Path):
    m = np.zeros((H, W), np.uint8)
    _draw(m, [[100, 470], [300, 250]], 1)
    _draw(m, [[140, 470], [260, 250]], 2, 25)  # crosses lane 1 at a shallow angle, wider, drawn over it
    _draw(m, [[600, 300], [601, 302]], 3, 3)  # 5 rows: noise under min_rows
    m[0:5, 0:5] = 255  # ignore value, not a lane
    _write_png(tmp_path / "masks" / "cam" / "f1.png", m)
    [f] = masks.read_dataset(tmp_path, mask_dir="masks", image_suffix=".png")
    assert f.image_path == "cam/f1.png" and f.image_size == (H, W)
    assert [a["value"] for a in f.lane_attrs] == [1, 2] and dict(f.attrs["dropped"]) == {masks.REASON_SHORT: 1}
    for lane, (x0, x1) in zip(f.lanes, [(100, 300), (140, 260)], strict=True):
        y = lane[:, 1]
        assert np.all(np.diff(y) > 0)  # one point per row, top to bottom
        truth = x1 + (x0 - x1) * (y - 250) / 220
        far = (np.abs(y - 360) > 70) & (y > 265) & (y < 455)  # off the crossing and the line caps
        assert np.abs(lane[far, 0] - truth[far]).max() <= 1.0
    # lane 1 lost the rows where lane 2 covers it completely, lane 2 (drawn last) kept all of its rows
    assert len(f.lanes[0]) < len(f.lanes[1])
    assert len(f.lanes[1]) >= 220


def test_binary_mask_connected_components_smoothing_and_merging(tmp_path: Path):
    m = np.zeros((300, 200), np.uint8)
    _draw(m, [[20, 290], [60, 100]], 255 - 1)
    _draw(m, [[180, 290], [140, 100]], 1)
    lanes, attrs, dropped = masks.mask_to_lanes(m, instances="connected")
    assert [a["component"] for a in attrs] == [1, 2] and not dropped
    assert lanes[0][:, 0].mean() < lanes[1][:, 0].mean()  # left to right
    smooth, _, _ = masks.mask_to_lanes(m, instances="connected", smooth=21)
    assert np.abs(np.diff(smooth[0][:, 0], 2)).max() < np.abs(np.diff(lanes[0][:, 0], 2)).max()
    np.testing.assert_array_equal(smooth[0][:, 1], lanes[0][:, 1])  # rows never move
    crossing = np.zeros((300, 200), np.uint8)
    _draw(crossing, [[20, 290], [180, 100]], 1)
    _draw(crossing, [[180, 290], [20, 100]], 1)
    merged, attrs, _ = masks.mask_to_lanes(crossing, instances="connected")
    assert len(merged) == 1 and attrs[0]["multi_run_rows"] > 100  # documented: touching lanes become one
    values, _, _ = masks.mask_to_lanes(crossing * np.uint8(1))
    assert len(values) == 1


def test_mask_errors(tmp_path: Path):
    _write_png(tmp_path / "c.png", np.dstack([np.zeros((4, 4), np.uint8), np.ones((4, 4), np.uint8),
                                              np.zeros((4, 4), np.uint8)]))
    (tmp_path / "d.png").write_bytes(b"not a png")
    log = SkipLog()
    assert list(masks.read_dataset(tmp_path, on_error="skip", log=log)) == []
    assert sorted(Path(e.path).name for e in log.errors) == ["c.png", "d.png"]
    with pytest.raises(LaneFormatError, match="colour image"):
        list(masks.read_dataset(tmp_path))
    with pytest.raises(ValueError, match="smooth must be an odd"):
        masks.mask_to_lanes(np.zeros((4, 4), np.uint8), smooth=4)


# --------------------------------------------------------------------------------------------------------- export
def _index(tmp_path: Path, frames, name="own") -> Path:
    path = tmp_path / f"{name}.jsonl"
    write_index(path, IndexHeader(name, None, "1", str(tmp_path)), frames)
    return path


def test_labelme_to_culane_and_back_gives_the_same_lanes(labelme_root: Path, tmp_path: Path):
    src = list(labelme.read_dataset(labelme_root, split="train"))
    index = _index(tmp_path, src)
    frames = list(iter_index(index))
    # --row-step 0: the lanes' own points, bottom-up, in slot order; the 1-point lane is left out and reported
    report = culane.export_dataset(frames, tmp_path / "keep", row_step=0)
    assert dict(report.dropped) == {"lane too short after resampling": 1}
    assert report.details == [("train/a.jpg", 4, "lane too short after resampling")]
    [back] = culane.read_dataset(tmp_path / "keep", split="train", image_size=(H, W))
    slots = {-2: 0, -1: 1, 1: 2, 2: 3}
    order = sorted(range(4), key=lambda i: slots[ego_positions(src[0].lanes[:4], (H, W))[i]])
    expected = [src[0].lanes[i] for i in order]
    for got, want in zip(back.lanes, expected, strict=True):
        want = want if want[0, 1] > want[-1, 1] else want[::-1]
        np.testing.assert_array_equal(got, want)
    assert [a["slot"] for a in back.lane_attrs] == [0, 1, 2, 3] and back.attrs["exist"] == [1, 1, 1, 1]
    assert (back.lanes[0][:, 0] < 0).any()  # negative x kept, as CULane's labels have them
    # the default resampling: points every 10 rows, the lane's own range, bottom-up
    culane.export_dataset(frames, tmp_path / "step")
    [back10] = culane.read_dataset(tmp_path / "step", split="train", image_size=(H, W))
    for got, want in zip(back10.lanes, expected, strict=True):
        np.testing.assert_array_equal(got, lane_on_rows(want, step_rows(H, 10), bottom_up=True))


def test_culane_export_masks_hold_slot_values_16_px_wide(labelme_root: Path, tmp_path: Path):
    frames = list(labelme.read_dataset(labelme_root, split="train"))
    culane.export_dataset(frames, tmp_path / "out")
    [back] = culane.read_dataset(tmp_path / "out", split="train", image_size=(H, W))
    mask = cv2.imread(str(tmp_path / "out" / back.attrs["seg_path"]), cv2.IMREAD_UNCHANGED)
    assert mask.shape == (H, W) and sorted(np.unique(mask).tolist()) == [0, 1, 2, 3, 4]
    for lane, slot in zip(back.lanes, [a["slot"] for a in back.lane_attrs], strict=True):
        k = len(lane) // 2
        (x, y), (x1, y1) = lane[k], lane[k + 1]
        run = np.flatnonzero(mask[int(y)] == slot + 1)
        run = run[np.abs(run - x) < 30]
        across = 16 * np.hypot(1, (x1 - x) / (y1 - y))  # a 16 px wide line, cut along a row
        assert abs(run.mean() - x) <= 1.0 and abs(run.size - across) <= 3
    # the masks read back with the mask converter give the same lanes, to the row centre
    again = {a["value"]: lane for lane, a in zip(*masks.mask_to_lanes(mask, min_rows=5)[:2], strict=True)}
    for lane, a in zip(back.lanes, back.lane_attrs, strict=True):
        got = again[a["slot"] + 1]
        common = np.intersect1d(got[:, 1], lane[:, 1])
        common = common[(common > lane[:, 1].min() + 12) & (common < lane[:, 1].max() - 12)]
        gx = got[np.isin(got[:, 1], common), 0]
        top_down = lane[np.argsort(lane[:, 1])]
        lx = top_down[np.isin(top_down[:, 1], common), 0]
        inside = (lx > 10) & (lx < W - 10)
        assert np.abs(gx[inside] - lx[inside]).max() <= 1.5


def test_culane_export_of_a_culane_frame_keeps_slots_and_matches_label_image():
    from lanebench.masks import draw_lanes, label_image

    f = Frame("d/1.jpg", (590, 1640), [[(700.0, 590), (760, 400)], [(1200.0, 590), (1000, 400)]],
              [{"slot": 1}, {"slot": 3}], {"exist": [0, 1, 0, 1], "seg_path": "x.png", "split": "train"})
    out = culane.export_frame(f, row_step=None)
    assert [a["slot"] for a in out.lane_attrs] == [1, 3] and out.attrs["exist"] == [0, 1, 0, 1]
    np.testing.assert_array_equal(draw_lanes(out.image_size, out.lanes, [2, 4]), label_image(out, "laneaf-culane"))


def _culane_sample(root: Path, n: int = 6) -> list[Frame]:
    rng = np.random.default_rng(3)
    frames = []
    for i in range(n):
        lanes, slots = [], []
        for slot, x0 in enumerate((-30.0, 500.0, 1100.0, 1700.0)):
            if rng.random() < 0.2:
                continue
            rows = np.arange(590.0, 250.0 - 1, -10.0)[: int(rng.integers(10, 35))]
            xs = x0 + (820 - x0) * (590 - rows) / 340 * 0.8 + rng.normal(0, 0.3, rows.size)
            lanes.append(np.column_stack((np.round(xs, 3), rows)))
            slots.append(slot)
        exist = [int(s in slots) for s in range(4)]
        frames.append(Frame(f"driver_1/{i:05d}.jpg", (590, 1640), lanes, [{"slot": s} for s in slots],
                            {"split": "test"} if i % 2 else
                            {"split": "train", "exist": exist, "seg_path": f"seg/{i:05d}.png"}))
    culane.write_dataset(frames, root)
    return frames


def test_culane_to_tusimple_scores_accuracy_1_against_itself(tmp_path: Path):
    from lanebench.evaluators import tusimple as ts_eval

    _culane_sample(tmp_path / "cu")
    frames = list(culane.read_dataset(tmp_path / "cu", split="test"))
    index = _index(tmp_path, frames, "cu")
    report = tusimple.export_dataset(iter_index(index), tmp_path / "ts")
    assert report.frames == 3 and not report.dropped
    gt = tmp_path / "ts" / "test_label.json"
    assert (tmp_path / "ts" / "test_tasks_0627.json").is_file()
    back = list(tusimple.read_dataset(tmp_path / "ts", split="test"))
    pred = tmp_path / "pred.json"
    tusimple.write_predictions(back, pred, back, run_time=10.0)
    result = ts_eval.evaluate_files(gt_file=gt, pred_file=pred)
    assert (result.accuracy, result.fp, result.fn) == (1.0, 0.0, 0.0)
    # the exported rows are every 10 rows, and every CULane point (on multiples of 10) kept at its row
    for f, g in zip(frames, back, strict=True):
        assert all(r % 10 == 0 for r in g.attrs["h_samples"])
        for lane, got in zip(f.lanes, g.lanes, strict=True):
            inside = (lane[:, 0] >= 0) & (lane[:, 0] <= 1639) & (lane[:, 1] <= 589)  # in the 590 x 1640 image
            want = lane[inside][np.argsort(lane[inside][:, 1])]
            np.testing.assert_array_equal(got[:, 1], want[:, 1])
            assert np.abs(got[:, 0] - want[:, 0]).max() <= 0.5  # rounded to integers as TuSimple's labels


def test_culane_export_scores_100_percent_against_itself(tmp_path: Path):
    from lanebench.evaluators import culane as cu_eval

    _culane_sample(tmp_path / "cu")
    frames = list(culane.read_dataset(tmp_path / "cu", split="test"))
    culane.export_dataset(frames, tmp_path / "out")
    out = tmp_path / "out"
    result = cu_eval.evaluate_files(out, out, out / "list" / "test.txt")
    counts = result.get()
    n = sum(f.num_lanes for f in frames)
    assert (counts.tp, counts.fp, counts.fn) == (n, 0, 0) and n > 0
    back = list(culane.read_dataset(out, split="test"))
    for f, g in zip(frames, back, strict=True):
        for a, b in zip(f.lanes, g.lanes, strict=True):
            np.testing.assert_array_equal(b, a[a[:, 1] < 590])  # y = 590 is outside the 590-row image


def test_tusimple_frames_keep_their_h_samples(tmp_path: Path):
    rows = list(range(160, 720, 10))
    rec = {"lanes": [[-2] * 10 + list(range(600, 646)), [-2] * 56], "h_samples": rows, "raw_file": "clips/1/20.jpg"}
    f = tusimple.record_to_frame(rec, attrs={"split": "test"})
    report = ExportReport("tusimple", "x")
    out = tusimple.export_frame(f, report=report)
    assert out.attrs["h_samples"] == rows and dict(report.dropped) == {"lane too short after resampling": 1}
    assert tusimple.frame_to_record(out)["lanes"] == [rec["lanes"][0]]


def test_llamas_export_reads_back_through_the_official_derivation(tmp_path: Path):
    size = llamas.IMAGE_SIZE
    lanes = [[(300.0, 700.0), (600.0, 350.0)], [(1000.0, 710.0), (700.0, 350.0)], [(5.0, 400.0)],
             [(640.0, 360.0), (700.0, 350.0)]]
    f = Frame("cam/a.jpg", size, lanes, attrs={"split": "val"})
    report = llamas.export_dataset([f], tmp_path / "ll")
    assert sorted(r for _, _, r in report.details) == ["lane too short after resampling",
                                                       "lane under 20 px tall (dropped by the official read_json)"]
    [back] = llamas.read_dataset(tmp_path / "ll", split="valid")
    assert back.image_path == report.image_names["cam/a.jpg"] == "color_images/valid/cam/a_color_rect.png"
    assert [a["lane_id"] for a in back.lane_attrs] == ["l0", "r0"]
    for lane, src in zip(back.lanes, lanes[:2], strict=True):
        x = sample_rows(np.array(src), lane[:, 1])
        ok = ~np.isnan(x)
        assert ok.sum() > 300 and np.abs(lane[ok, 0] - x[ok]).max() <= 1.0
    with pytest.raises(ValueError, match="LLAMAS labels are for 717x1276 images"):
        llamas.export_dataset([Frame.empty("b.jpg", (H, W))], tmp_path / "x")


# ---------------------------------------------------------------------------------------------------- the commands
def test_cli_convert_info_export(labelme_root: Path, tmp_path: Path, capsys):
    index = tmp_path / "own.jsonl"
    assert main(["convert", "labelme", "--root", str(labelme_root), "--out", str(index), "--no-progress"]) == 0
    assert main(["info", str(index)]) == 0
    out = capsys.readouterr().out
    assert "image sizes:       720x1280 (HxW): 1, 480x640 (HxW): 1" in out
    assert "leave the image:   2 lanes (left 1, right 1)" in out and "1-point lanes:     1" in out
    assert "1 x labelme shape 'rectangle'" in out
    assert main(["export", str(index), "--to", "culane", str(tmp_path / "cu"), "--row-step", "5"]) == 0
    out = capsys.readouterr().out
    assert "exported 2 frames, 5 lanes" in out and "train/a.jpg lane 4: lane too short" in out
    assert (tmp_path / "cu" / "list" / "train_gt.txt").is_file()
    assert main(["export", str(index), "--to", "tusimple", str(tmp_path / "ts"), "--no-masks"]) == 1
    assert "--no-masks is not an option of the TuSimple export" in capsys.readouterr().err
    assert main(["export", str(index), "--to", "cvat", str(tmp_path / "cv")]) == 1
    assert "CVAT has no export" in capsys.readouterr().err


def test_cli_convert_masks_options(tmp_path: Path, capsys):
    m = np.zeros((100, 120), np.uint8)
    _draw(m, [[10, 95], [50, 20]], 1, 5)
    _draw(m, [[110, 95], [70, 20]], 1, 5)
    _write_png(tmp_path / "m" / "train" / "x.png", m)
    index = tmp_path / "m.jsonl"
    args = ["convert", "masks", "--root", str(tmp_path), "--mask-dir", "m", "--split", "train", "--out", str(index),
            "--instances", "connected", "--min-rows", "30", "--smooth", "5", "--no-progress"]
    assert main(args) == 0
    [f] = iter_index(index)
    assert f.image_path == "train/x.jpg" and f.num_lanes == 2 and f.attrs["split"] == "train"
    assert main(["convert", "labelme", "--root", str(tmp_path), "--out", str(index), "--instances", "connected"]) == 1
    assert "--instances" in capsys.readouterr().err


def test_labelme_to_tusimple_marks_points_outside_the_image_as_absent(labelme_root: Path, tmp_path: Path):
    frames = list(labelme.read_dataset(labelme_root, split="train"))
    report = tusimple.export_dataset(frames, tmp_path / "ts", row_step=20)
    assert report.files == ["label_data_0313.json", "label_data_0531.json", "label_data_0601.json"]
    assert report.notes[tusimple._NOTE_OUTSIDE] > 0 and report.dropped["lane too short after resampling"] == 1
    [back] = tusimple.read_dataset(tmp_path / "ts", split="train_0313_0601", image_size=(H, W))
    assert back.image_path == "train/a.jpg" and back.image_size == (H, W)
    rows = np.asarray(back.attrs["h_samples"], dtype=np.float64)
    assert rows[0] == 240 and rows[-1] == 460 and np.all(np.diff(rows) == 20)
    for got, src in zip(back.lanes, frames[0].lanes[:4], strict=True):
        x = np.rint(sample_rows(src, rows))
        keep = ~np.isnan(x) & (x >= 0) & (x <= W - 1)
        np.testing.assert_array_equal(got, np.column_stack((x[keep], rows[keep])))
    assert (back.lanes[2][:, 0] >= 0).all() and (back.lanes[3][:, 0] <= W - 1).all()


def test_export_places_images_by_copy_or_link(tmp_path: Path, capsys):
    src = tmp_path / "src"
    (src / "cam").mkdir(parents=True)
    (src / "cam" / "a.jpg").write_bytes(b"jpeg bytes")
    frames = [Frame("cam/a.jpg", (H, W), [[(10.0, 470.0), (60.0, 300.0)]], attrs={"split": "test"})]
    index = tmp_path / "i.jsonl"
    write_index(index, IndexHeader("labelme", None, "1", str(src)), frames)
    assert main(["export", str(index), "--to", "culane", str(tmp_path / "cp"), "--images", "copy"]) == 0
    assert (tmp_path / "cp" / "cam" / "a.jpg").read_bytes() == b"jpeg bytes"
    assert not (tmp_path / "cp" / "cam" / "a.jpg").is_symlink()
    assert main(["export", str(index), "--to", "tusimple", str(tmp_path / "ln"), "--images", "symlink"]) == 0
    assert (tmp_path / "ln" / "cam" / "a.jpg").is_symlink()
    assert "images placed: 1" in capsys.readouterr().out
    (src / "cam" / "a.jpg").unlink()
    assert main(["export", str(index), "--to", "culane", str(tmp_path / "x"), "--images", "copy"]) == 1
    assert "cam/a.jpg not found" in capsys.readouterr().err
