"""CurveLanes converter: native layout <-> Frame, image sizes from headers, round trip, errors."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest

from lanebench.converters import curvelanes as conv
from lanebench.converters.curvelanes_sizes import jpeg_size, jpeg_size_of, read_image_sizes
from lanebench.errors import LaneFormatError, SkipLog


def _jpeg_header(w: int, h: int, *, sof: int = 0xC0, app1: bytes = b"") -> bytes:
    """SOI, APP0 (JFIF), optionally APP1, then a SOF segment: all a size reader needs (no scan data)."""
    out = bytes.fromhex("ffd8ffe000104a46494600010100000100010000")
    if app1:
        out += b"\xff\xe1" + (len(app1) + 2).to_bytes(2, "big") + app1
    return out + bytes([0xFF, sof]) + bytes.fromhex("000b08") + h.to_bytes(2, "big") + w.to_bytes(2, "big") + \
        bytes.fromhex("01011100")


# ---------------------------------------------------------------------------------------------------------------
# the fixtures: every label and prediction file back byte for byte


def test_round_trip_is_exact_on_the_fixture_labels(shared_fixtures: Path, tmp_path: Path) -> None:
    root = shared_fixtures / "curvelanes" / "cases" / "gt"
    frames = list(conv.read_dataset(root, split="valid", image_sizes=root / "image_sizes.json"))
    assert len(frames) == 114
    assert {f.image_size for f in frames} == set(conv.IMAGE_SIZES)
    assert max(f.num_lanes for f in frames) > 4  # CurveLanes has many lanes per image
    out = tmp_path / "out"
    assert conv.write_dataset(frames, out) == 114
    assert (out / "valid" / "valid.txt").read_bytes() == (root / "valid" / "valid.txt").read_bytes()
    for f in frames:
        rel = conv.label_path_for(f.image_path)
        assert (out / rel).read_bytes() == (root / rel).read_bytes(), rel
    assert read_image_sizes(out / conv.IMAGE_SIZES_FILE) == read_image_sizes(root / "image_sizes.json")
    # no images in the copy: the written image-size file gives the sizes back
    assert list(conv.read_dataset(out, split="valid")) == frames


def test_round_trip_is_exact_on_the_fixture_predictions(shared_fixtures: Path) -> None:
    preds = shared_fixtures / "curvelanes" / "cases" / "pred"
    n = 0
    for path in sorted(preds.glob("*/*.lines.json")):
        text = path.read_text()
        frame = conv.record_to_frame(json.loads(text), image_path="valid/images/x.jpg", image_size=(1440, 2560),
                                     text=text)
        assert conv.format_lines_json(conv.frame_to_record(frame), style=frame.attrs.get("json_style")) == text, path
        n += 1
    assert n > 3000


def test_numbers_and_strings(shared_fixtures: Path) -> None:
    path = next((shared_fixtures / "curvelanes" / "cases" / "pred" / "numeric_values").glob("*.lines.json"))
    doc = json.loads(path.read_text())
    frame = conv.record_to_frame(doc, image_path="valid/images/x.jpg", image_size=(1440, 2560))
    assert frame.attrs["values"] == "number"
    assert frame.lanes[0][0].tolist() == [float(doc["Lines"][0][0]["x"]), float(doc["Lines"][0][0]["y"])]
    # strings that Python would not write back the same way keep their text
    f = conv.record_to_frame({"Lines": [[{"x": "700", "y": "1439.0"}, {"x": "1.50", "y": "1e3"}]]},
                             image_path="valid/images/x.jpg", image_size=(1440, 2560))
    assert f.lanes[0].tolist() == [[700.0, 1439.0], [1.5, 1000.0]]
    assert conv.frame_to_record(f)["Lines"][0][1] == {"x": "1.50", "y": "1e3"}
    # a moved lane is written from its values (the kept text no longer holds them)
    moved = f.replace(lanes=[f.lanes[0] + 1.0], lane_attrs=f.lane_attrs)
    assert conv.frame_to_record(moved)["Lines"][0][0] == {"x": "701.0", "y": "1440.0"}


# ---------------------------------------------------------------------------------------------------------------
# image sizes


@pytest.mark.parametrize("size", [(2560, 1440), (1570, 660), (1280, 720)])
def test_jpeg_size_from_a_real_jpeg(tmp_path: Path, size: tuple[int, int]) -> None:
    cv2 = pytest.importorskip("cv2")
    w, h = size
    img = np.zeros((h, w, 3), np.uint8)
    for name, params in (("base.jpg", []), ("progressive.jpg", [cv2.IMWRITE_JPEG_PROGRESSIVE, 1])):
        ok, data = cv2.imencode(".jpg", img, params)
        assert ok
        (tmp_path / name).write_bytes(data.tobytes())
        assert jpeg_size(tmp_path / name) == size


def test_jpeg_size_skips_segments_and_refuses_non_jpegs() -> None:
    assert jpeg_size_of(io.BytesIO(_jpeg_header(1570, 660, app1=b"Exif\0\0" + b"\xff\xc0" * 40))) == (1570, 660)
    assert jpeg_size_of(io.BytesIO(_jpeg_header(1280, 720, sof=0xC2))) == (1280, 720)  # progressive
    with pytest.raises(LaneFormatError, match="x.png: not a JPEG file"):
        jpeg_size_of(io.BytesIO(b"\x89PNG...."), path="x.png")
    with pytest.raises(LaneFormatError, match="truncated image header"):
        jpeg_size_of(io.BytesIO(_jpeg_header(1280, 720)[:26]), path="a.jpg")


def test_sizes_from_headers_and_from_a_file(tmp_path: Path) -> None:
    (tmp_path / "valid" / "images").mkdir(parents=True)
    (tmp_path / "valid" / "labels").mkdir()
    (tmp_path / "valid" / "valid.txt").write_text("images/a.jpg\nimages/b.jpg\n")
    for name, (w, h) in (("a", (1570, 660)), ("b", (1280, 720))):
        (tmp_path / "valid" / "images" / f"{name}.jpg").write_bytes(_jpeg_header(w, h))
        (tmp_path / "valid" / "labels" / f"{name}.lines.json").write_text('{"Lines":[]}')
    frames = list(conv.read_dataset(tmp_path, split="val"))
    assert [(f.image_path, f.image_size, f.attrs["split"]) for f in frames] == [
        ("valid/images/a.jpg", (660, 1570), "valid"), ("valid/images/b.jpg", (720, 1280), "valid")]
    sizes = tmp_path / "sizes.json"
    sizes.write_text(json.dumps({"a": [2560, 1440], "b": [2560, 1440]}))
    assert {f.image_size for f in conv.read_dataset(tmp_path, split="valid", image_sizes=sizes)} == {(1440, 2560)}
    sizes.write_text(json.dumps({"a": [2560, 0]}))
    with pytest.raises(LaneFormatError, match=r"sizes\.json: size of 'a' must be \[width, height\]"):
        list(conv.read_dataset(tmp_path, split="valid", image_sizes=sizes))
    (tmp_path / "valid" / "images" / "b.jpg").unlink()
    with pytest.raises(LaneFormatError, match=r"b\.jpg: image not found.*valid\.txt:2.*--image-sizes"):
        list(conv.read_dataset(tmp_path, split="valid"))


# ---------------------------------------------------------------------------------------------------------------
# errors name the file and line


def _one(tmp_path: Path, label: str, rows: str = "images/a.jpg\n") -> Path:
    (tmp_path / "valid" / "labels").mkdir(parents=True, exist_ok=True)
    (tmp_path / "valid" / "valid.txt").write_text(rows)
    (tmp_path / "valid" / "labels" / "a.lines.json").write_text(label)
    (tmp_path / "image_sizes.json").write_text('{"a": [2560, 1440], "b": [2560, 1440]}')
    return tmp_path


@pytest.mark.parametrize(("label", "message"), [
    ('{"Lines": [[{"x": "700,0", "y": "1439.0"}]]}', r"a\.lines\.json:1: lane 0 point 0 x is not a decimal number: "
                                                     r"'700,0'"),
    ('{"Lines": [[{"x": "nan", "y": "1.0"}]]}', r"a\.lines\.json:1: lane 0 point 0 x is not a decimal number"),
    ('{"Lines": [[{"x": "1", "y": true}]]}', r"lane 0 point 0 y must be a number"),
    ('{"Lines": [[{"x": "1"}]]}', r'lane 0 point 0 must be an object with "x" and "y"'),
    ('{"lines": []}', r'expected an object with a "Lines" key'),
    ('{"Lines": [\n[{"x": 1,\n', r"a\.lines\.json:3: not valid JSON"),
])
def test_malformed_labels(tmp_path: Path, label: str, message: str) -> None:
    root = _one(tmp_path, label)
    with pytest.raises(LaneFormatError, match=message):
        list(conv.read_dataset(root, split="valid"))


def test_list_errors_and_skipping(tmp_path: Path) -> None:
    root = _one(tmp_path, '{"Lines": []}', "images/a.jpg\nimages/a.jpg\n")
    with pytest.raises(LaneFormatError, match=r"valid\.txt:2: valid/images/a\.jpg is listed twice"):
        list(conv.read_dataset(root, split="valid"))
    (root / "valid" / "valid.txt").write_text("images/a.jpg\nimages/b.jpg\n")
    log = SkipLog()
    frames = list(conv.read_dataset(root, split="valid", on_error="skip", log=log))
    assert len(frames) == 1 and log.count == 1 and "label file not found" in log.summary()
    (root / "valid" / "valid.txt").write_text("/abs/a.jpg\n")
    with pytest.raises(LaneFormatError, match=r"valid\.txt:1: image path '/abs/a\.jpg' must be relative"):
        list(conv.read_dataset(root, split="valid"))
    with pytest.raises(ValueError, match="unknown CurveLanes split 'dev'"):
        list(conv.read_dataset(root, split="dev"))


def test_test_split_without_labels(tmp_path: Path) -> None:
    (tmp_path / "test").mkdir()
    (tmp_path / "test" / "test.txt").write_text("images/t.jpg\n")
    (tmp_path / "image_sizes.json").write_text('{"t": [1570, 660]}')
    [frame] = conv.read_dataset(tmp_path, split="test")
    assert frame.attrs == {"split": "test", "labelled": False} and frame.num_lanes == 0
    out = tmp_path / "out"
    conv.write_dataset([frame], out)
    assert not (out / "test" / "labels").exists() and (out / "test" / "test.txt").read_text() == "images/t.jpg\n"


def test_many_lanes_and_predictions_writer(tmp_path: Path) -> None:
    lanes = [[(100.0 * k + 0.5 * i, 1439.0 - 10 * i) for i in range(6)] for k in range(10)]
    frame = conv.record_to_frame({"Lines": [[{"x": repr(x), "y": repr(y)} for x, y in lane] for lane in lanes]},
                                 image_path="valid/images/m.jpg", image_size=(1440, 2560), split="valid")
    assert frame.num_lanes == 10
    assert conv.write_predictions([frame], tmp_path / "pred") == 1
    doc = json.loads((tmp_path / "pred" / "m.lines.json").read_text())
    assert [[(float(p["x"]), float(p["y"])) for p in lane] for lane in doc["Lines"]] == lanes
