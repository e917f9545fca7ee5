"""CULane converter: .lines.txt and list parsing, the real files, round trips, bad input."""

from __future__ import annotations

import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lanebench.converters import culane
from lanebench.errors import LaneFormatError, SkipLog
from lanebench.frame import Frame
from lanebench.index import IndexHeader, iter_index, write_index

REAL = ("real", "culane")
CASES = ("official", "cases", "culane", "data")


def _real(shared: Path) -> Path:
    return shared.joinpath(*REAL)


def _real_label_files(root: Path) -> list[Path]:
    return sorted(root.glob("driver_23_30frame/*/*.lines.txt")) + sorted(
        root.glob("khaledmohammed_Data/*/*.lines.txt"))


def _lanes_equal(a: list[np.ndarray], b: list[np.ndarray]) -> bool:
    return len(a) == len(b) and all(x.shape == y.shape and np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def _write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8", newline="")
    return path


# ---------------------------------------------------------------------------------------------------------------
# .lines.txt parsing and formatting


def test_each_text_line_is_one_lane_empty_lines_included():
    text = "1 590 2.5 580 \n\n   \n3 590 \r\n"
    lanes = culane.parse_lines_txt(text)
    assert [lane.shape for lane in lanes] == [(2, 2), (0, 2), (0, 2), (1, 2)]
    assert lanes[0].tolist() == [[1.0, 590.0], [2.5, 580.0]]
    assert lanes[0].dtype == np.float64
    assert culane.parse_lines_txt("") == []
    assert [lane.shape for lane in culane.parse_lines_txt("\n")] == [(0, 2)]
    assert [lane.shape for lane in culane.parse_lines_txt("1 2")] == [(1, 2)]  # no final newline


def test_format_writes_trailing_spaces_and_integers_without_a_point():
    lanes = [np.array([[-14.426, 560.0], [1640.0, 550.0], [0.1 + 0.2, 1e-7]]), np.empty((0, 2))]
    text = culane.format_lines_txt(lanes)
    assert text == "-14.426 560 1640 550 0.30000000000000004 1e-07 \n\n"
    assert _lanes_equal(culane.parse_lines_txt(text), lanes)


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
coords = st.one_of(finite, st.integers(-10**6, 10**6).map(float), st.floats(-3000, 3000))
lanes_strategy = st.lists(
    st.lists(st.tuples(coords, coords), max_size=40).map(lambda pts: np.array(pts, dtype=np.float64).reshape(-1, 2)),
    max_size=6,
)


@settings(max_examples=200, deadline=None)
@given(lanes_strategy)
def test_format_then_parse_gives_the_same_numbers(lanes):
    text = culane.format_lines_txt(lanes)
    assert _lanes_equal(culane.parse_lines_txt(text), lanes)
    for row in text.split("\n")[:-1]:
        assert row == "" or row.endswith(" ")


def _lanes_of(count: int):
    return st.lists(lanes_strategy.map(lambda ls: ls[0] if ls else np.empty((0, 2))), min_size=count, max_size=count)


exist_patterns = st.sampled_from([(0, 0, 0, 0), (0, 1, 1, 0), (1, 1, 1, 0), (0, 1, 1, 1), (1, 1, 1, 1), (1, 0, 0, 1)])


@settings(max_examples=25, deadline=None)
@given(st.lists(exist_patterns.flatmap(lambda e: st.tuples(st.just(e), _lanes_of(sum(e)))), min_size=1, max_size=5))
def test_frames_round_trip_through_the_native_layout(items):
    frames = [
        Frame(f"driver_9_30frame/v.MP4/{k:05d}.jpg", culane.IMAGE_SIZE, lanes,
              [{"slot": s} for s, flag in enumerate(exist) if flag],
              {"split": "train", "exist": list(exist), "seg_path": f"seg/{k:05d}.png"})
        for k, (exist, lanes) in enumerate(items)
    ]
    with tempfile.TemporaryDirectory() as tmp:
        assert culane.write_dataset(frames, tmp) == len(frames)
        assert list(culane.read_dataset(tmp, split="train")) == frames
        plain = culane.parse_list(Path(tmp, "list/train.txt").read_text())
        assert [e.image_path for e in plain] == [f.image_path for f in frames] and plain[0].exist is None


# ---------------------------------------------------------------------------------------------------------------
# lists


def test_list_rows_leading_slash_trailing_space_seg_and_exist():
    text = ("/driver_100_30frame/a.MP4/00000.jpg\n"
            "driver_37_30frame/b.MP4/00270.jpg \n"
            "\n"
            "/driver_23_30frame/c.MP4/00020.jpg /laneseg_label_w16/driver_23_30frame/c.MP4/00020.png 1 1 1 0\n")
    entries = culane.parse_list(text, path="l.txt")
    assert [e.image_path for e in entries] == ["driver_100_30frame/a.MP4/00000.jpg",
                                               "driver_37_30frame/b.MP4/00270.jpg",
                                               "driver_23_30frame/c.MP4/00020.jpg"]
    assert [e.line for e in entries] == [1, 2, 4]
    assert entries[0].seg_path is None and entries[0].exist is None
    assert entries[2].seg_path == "laneseg_label_w16/driver_23_30frame/c.MP4/00020.png"
    assert entries[2].exist == (1, 1, 1, 0)
    assert culane.format_list_line(entries[2]) == text.split("\n")[3]


def test_label_path_replaces_only_the_file_suffix():
    assert culane.label_path_for("driver_37_30frame/05181432_0203.MP4/00000.jpg") == \
        "driver_37_30frame/05181432_0203.MP4/00000.lines.txt"
    assert culane.label_path_for("a.b/c.png") == "a.b/c.lines.txt"


def test_slots_follow_the_set_exist_flags_not_the_line_position(tmp_path):
    _write(tmp_path / "d/1.lines.txt", "1 590 2 580 \n\n3 590 4 580 \n")
    _write(tmp_path / "list/train_gt.txt", "/d/1.jpg /seg/d/1.png 0 1 1 1\n")
    (frame,) = culane.read_dataset(tmp_path, split="train")
    assert [a["slot"] for a in frame.lane_attrs] == [1, 2, 3]
    assert frame.lanes[1].shape == (0, 2)  # the blank line is a lane and takes slot 2
    assert dict(frame.attrs) == {"split": "train", "seg_path": "seg/d/1.png", "exist": [0, 1, 1, 1]}
    assert frame.image_size == (590, 1640)


def test_split_names_pick_the_list_files(tmp_path):
    _write(tmp_path / "d/1.lines.txt", "1 590 2 580 \n")
    _write(tmp_path / "list/train.txt", "/d/1.jpg\n")
    _write(tmp_path / "list/val_gt.txt", "/d/1.jpg /s.png 1 0 0 0\n")
    _write(tmp_path / "list/val.txt", "/d/1.jpg\n")
    _write(tmp_path / "list/mine.txt", "d/1.jpg\n")
    (train,) = culane.read_dataset(tmp_path, split="train")  # no train_gt.txt: falls back to train.txt
    assert dict(train.attrs) == {"split": "train"} and dict(train.lane_attrs[0]) == {}
    (val,) = culane.read_dataset(tmp_path, split="val")  # val_gt.txt wins over val.txt
    assert val.attrs["exist"] == [1, 0, 0, 0] and val.lane_attrs[0]["slot"] == 0
    (mine,) = culane.read_dataset(tmp_path, list_path="list/mine.txt")
    assert dict(mine.attrs) == {}
    (mine,) = culane.read_dataset(tmp_path, list_path=tmp_path / "list/mine.txt", split="test")
    assert dict(mine.attrs) == {"split": "test"}
    with pytest.raises(ValueError, match="unknown CULane split 'dev'"):
        next(culane.read_dataset(tmp_path, split="dev"))
    with pytest.raises(FileNotFoundError, match="no list file for split 'test'"):
        next(culane.read_dataset(tmp_path, split="test"))
    with pytest.raises(ValueError, match="give list_path or split"):
        next(culane.read_dataset(tmp_path))


# ---------------------------------------------------------------------------------------------------------------
# bad input: LaneFormatError(path, line, reason)


@pytest.mark.parametrize(
    ("line", "match"),
    [
        ("1 590 2", r"odd number of coordinates \(3\)"),
        ("1 590 abc 580", r"coordinate 3 is not a number: 'abc'"),
        ("1 590 1_0 580", r"coordinate 3 is not a number: '1_0'"),
        ("0x10 590", r"coordinate 1 is not a number: '0x10'"),
        ("\u0661 590", r"coordinate 1 is not a number"),
        ("1\u00a0590", r"non-ASCII characters"),
        ("nan 590", r"coordinate 1 is 'nan': NaN and infinity are not allowed"),
        ("1 590 -Infinity 580", r"coordinate 3 is '-Infinity': NaN and infinity"),
        ("1 590 1e999 580", r"coordinate 3 is '1e999', which overflows to infinity"),
    ],
)
def test_bad_label_lines_name_file_and_line(tmp_path, line, match):
    label = _write(tmp_path / "d/v.MP4/00000.lines.txt", f"1 590 2 580 \n{line} \n")
    _write(tmp_path / "list/test.txt", "/d/v.MP4/00000.jpg\n")
    with pytest.raises(LaneFormatError, match=match) as info:
        list(culane.read_dataset(tmp_path, split="test"))
    assert (info.value.path, info.value.line) == (str(label), 2)
    assert str(info.value).startswith(f"{label}:2: ")


@pytest.mark.parametrize(
    ("row", "match"),
    [
        ("/d/1.jpg /s.png 1 2 0 0", r"exist flag 2 is '2': exist flags must be 0 or 1"),
        ("/d/1.jpg /s.png 1 1 x 0", r"exist flag 3 is 'x'"),
        ("/d/1.jpg /s.png 1 1 1", r"got 5 fields"),
        ("/d/1.jpg /s.png 1 1 0 0", r"exist flags 1 1 0 0 mark 2 lane\(s\) but the label has 3 line\(s\)"),
        ("/d/1", r"image path '/d/1' has no file extension"),
    ],
)
def test_bad_list_rows_name_file_and_line(tmp_path, row, match):
    _write(tmp_path / "d/1.lines.txt", "1 590 2 580 \n3 590 4 580 \n5 590 6 580 \n")
    lst = _write(tmp_path / "list/train_gt.txt", f"/d/1.jpg /s.png 1 1 1 0\n{row}\n")
    with pytest.raises(LaneFormatError, match=match) as info:
        list(culane.read_dataset(tmp_path, split="train"))
    assert (info.value.path, info.value.line) == (str(lst), 2)


def test_missing_label_is_an_error_naming_it_or_skipped_and_counted(tmp_path):
    _write(tmp_path / "d/1.lines.txt", "1 590 2 580 \n")
    _write(tmp_path / "d/3.lines.txt", "1 590 2 580 1 \n")
    lst = _write(tmp_path / "list/test.txt", "/d/1.jpg\n/d/2.jpg\n/d/3.jpg\n/d/4.jpg\n")
    with pytest.raises(LaneFormatError, match=r"label file not found \(listed at .*test.txt:2\)") as info:
        list(culane.read_dataset(tmp_path, split="test"))
    assert info.value.path == str(tmp_path / "d/2.lines.txt") and info.value.line is None
    log = SkipLog()
    frames = list(culane.read_dataset(tmp_path, split="test", on_error="skip", log=log))
    assert [f.image_path for f in frames] == ["d/1.jpg"]
    assert [(Path(e.path).name, e.line) for e in log.errors] == [("2.lines.txt", None), ("3.lines.txt", 1),
                                                                 ("4.lines.txt", None)]
    assert log.summary().startswith("skipped 3 frame(s)")
    assert str(lst) in log.errors[0].reason


def test_an_image_in_two_categories_is_an_error(tmp_path):
    _write(tmp_path / "list/test_split/test0_normal.txt", "d/1.jpg\n")
    bad = _write(tmp_path / "list/test_split/test8_night.txt", "d/2.jpg\nd/1.jpg \n")
    with pytest.raises(LaneFormatError, match=r"d/1.jpg is also in category 'normal'") as info:
        culane.read_categories(tmp_path)
    assert (info.value.path, info.value.line) == (str(bad), 2)


def test_writer_refuses_frames_it_cannot_write_faithfully(tmp_path):
    lane = [(1.0, 590.0), (2.0, 580.0)]
    with pytest.raises(ValueError, match="has exist flags but no seg_path"):
        culane.write_dataset([Frame("d/1.jpg", (590, 1640), [lane], attrs={"exist": [1, 0, 0, 0]})], tmp_path)
    with pytest.raises(ValueError, match=r"exist flags 0 1 1 0 mark 2 lane\(s\) but the label has 1"):
        culane.frame_to_record(Frame("d/1.jpg", (590, 1640), [lane],
                                     attrs={"exist": [0, 1, 1, 0], "seg_path": "s.png"}))
    with pytest.raises(ValueError, match=r"lane slots \[2\] do not follow the exist flags"):
        culane.frame_to_record(Frame("d/1.jpg", (590, 1640), [lane], [{"slot": 2}],
                                     attrs={"exist": [0, 1, 0, 0], "seg_path": "s.png"}))
    with pytest.raises(ValueError, match="must not contain '..'"):
        culane.write_predictions([Frame("../1.jpg", (590, 1640), [lane])], tmp_path)
    with pytest.raises(ValueError, match="unknown CULane category 'fog'"):
        culane.write_dataset([Frame("d/1.jpg", (590, 1640), [lane], attrs={"category": "fog"})], tmp_path)


# ---------------------------------------------------------------------------------------------------------------
# the real files


def test_real_lines_txt_parse_with_their_oddities(shared_fixtures):
    root = _real(shared_fixtures)
    files = _real_label_files(root) + [root / "pytorch-auto-drive_test_images/culane_test_keypoint.txt"]
    assert len(files) == 56  # VALIDATION.md: Vbufa 8, khaledmohammed 47, pytorch-auto-drive 1
    first_y, odd = Counter(), Counter()
    for path in files:
        text = path.read_text()
        assert all(row.endswith(" ") for row in text.split("\n")[:-1]) and text.endswith("\n")
        lanes = culane.parse_lines_txt(text, path=str(path))
        assert 2 <= len(lanes) <= 4
        group = path.parts[len(root.parts)]
        for lane in lanes:
            assert 12 <= len(lane) <= 33
            ys = lane[:, 1]
            assert (ys == np.round(ys)).all() and ys.min() >= 270 and ys.max() <= 590
            assert (np.diff(ys) == -10).all()
            first_y[ys[0] == 590] += 1
            if ys[0] != 590:
                assert 390 <= ys[0] <= 580
            odd[group, "x<0"] += int((lane[:, 0] < 0).sum())
            odd[group, "x>=1640"] += int((lane[:, 0] >= 1640).sum())
    assert first_y[True] == 104  # VALIDATION.md: 104 lanes start at 590, the others from 390 to 580
    assert odd["driver_23_30frame", "x<0"] == 4 and odd["driver_23_30frame", "x>=1640"] == 8
    assert odd["khaledmohammed_Data", "x<0"] == 34 and odd["khaledmohammed_Data", "x>=1640"] == 30


def test_real_labels_round_trip_native_frame_index_native(shared_fixtures, tmp_path):
    root = _real(shared_fixtures)
    files = _real_label_files(root)
    rows = [str(f.relative_to(root)).removesuffix(".lines.txt") + ".jpg" for f in files]
    lst = _write(tmp_path / "all.txt", "".join(f"/{r}\n" for r in rows))
    frames = list(culane.read_dataset(root, list_path=lst))
    assert [f.image_path for f in frames] == rows and all(f.image_size == (590, 1640) for f in frames)
    # the pytorch-auto-drive label is not named .lines.txt: convert it through the pure record converter
    keypoints = root / "pytorch-auto-drive_test_images/culane_test_keypoint.txt"
    files.append(keypoints)
    frames.append(culane.record_to_frame(culane.ListEntry("pytorch-auto-drive_test_images/culane_test.jpg"),
                                         keypoints.read_text(), label_path=str(keypoints)))
    index = tmp_path / "culane.jsonl"
    write_index(index, IndexHeader(culane.DATASET, None, culane.VERSION, str(root)), frames)
    again = list(iter_index(index))
    assert again == frames
    out = tmp_path / "out"
    assert culane.write_dataset(again, out) == 56
    for src, frame in zip(files, again, strict=True):
        written = (out / culane.label_path_for(frame.image_path)).read_text()
        assert _lanes_equal(culane.parse_lines_txt(written), culane.parse_lines_txt(src.read_text()))
        assert written == src.read_text()  # the real files even come back byte for byte


def test_real_train_rows_give_slots_and_exist_sums_match(shared_fixtures):
    root = _real(shared_fixtures)
    frames = list(culane.read_dataset(root, list_path="list/train_gt.excerpt_vbufa.txt", split="train"))
    assert len(frames) == 8
    patterns = Counter("".join(map(str, f.attrs["exist"])) for f in frames)
    assert patterns == {"1111": 4, "1110": 1, "0110": 2, "0111": 1}  # the 8 rows of the excerpt
    for f in frames:
        assert f.num_lanes == sum(f.attrs["exist"])
        assert [a["slot"] for a in f.lane_attrs] == [k for k, e in enumerate(f.attrs["exist"]) if e]
        assert f.attrs["seg_path"] == "laneseg_label_w16/" + f.image_path.removesuffix(".jpg") + ".png"


def test_real_test_list_and_its_nine_categories(shared_fixtures):
    root = _real(shared_fixtures)
    text = (root / "list/test.txt").read_text()
    assert all(row.startswith("/") for row in text.splitlines())
    entries = culane.parse_list(text, path="test.txt")
    images = [e.image_path for e in entries]
    assert len(images) == len(set(images)) == 34_680
    assert Counter(i.split("/")[0] for i in images) == {"driver_100_30frame": 17_702, "driver_193_90frame": 13_621,
                                                         "driver_37_30frame": 3_357}
    categories = culane.read_categories(root)
    assert set(categories) == set(images)  # disjoint (read_categories checks) and their union is test.txt
    assert Counter(categories.values()) == {"normal": 9621, "crowd": 8113, "hlight": 486, "shadow": 930,
                                            "noline": 4067, "arrow": 890, "curve": 422, "cross": 3122, "night": 7029}
    d37 = Counter(c for i, c in categories.items() if i.startswith("driver_37_30frame/"))
    assert d37 == {"normal": 567, "crowd": 1318, "hlight": 292, "shadow": 16, "noline": 316, "arrow": 136,
                   "curve": 11, "cross": 521, "night": 180}
    trailing = 0
    for stem in culane.CATEGORIES:
        for row in (root / f"list/test_split/{stem}.txt").read_text().splitlines():
            assert not row.startswith("/") and row.endswith(" ") == row.startswith("driver_37_30frame/")
            trailing += row.endswith(" ")
    assert trailing == 3_357


def test_real_test_list_without_labels_fails_on_the_first_label_or_skips_all(shared_fixtures):
    root = _real(shared_fixtures)
    first = root / "driver_100_30frame/05251517_0433.MP4/00000.lines.txt"
    with pytest.raises(LaneFormatError, match="label file not found") as info:
        next(culane.read_dataset(root, split="test"))
    assert info.value.path == str(first)
    log = SkipLog()
    assert list(culane.read_dataset(root, split="test", on_error="skip", log=log)) == []
    assert log.count == 34_680


def test_real_val_gt_rows_and_exist_patterns(shared_fixtures):
    root = _real(shared_fixtures)
    entries = culane.parse_list((root / "list/val_gt.txt").read_text(), path="val_gt.txt")
    assert len(entries) == 9_675
    assert all(e.image_path.startswith("driver_23_30frame/") for e in entries)
    assert all(e.seg_path == "laneseg_label_w16/" + e.image_path.removesuffix(".jpg") + ".png" for e in entries)
    patterns = Counter("".join(map(str, e.exist)) for e in entries)
    assert patterns == {"1111": 6112, "1110": 1695, "0111": 892, "0000": 739, "0110": 235, "0010": 1, "1100": 1}


# ---------------------------------------------------------------------------------------------------------------
# a small dataset in the official layout: categories, writer, predictions


def test_test_split_tags_categories_and_the_layout_round_trips(shared_fixtures, tmp_path):
    root = shared_fixtures.joinpath(*CASES)
    frames = list(culane.read_dataset(root, split="test"))
    listed = culane.parse_list((root / "list/test.txt").read_text())
    assert [f.image_path for f in frames] == [e.image_path for e in listed]
    expected = {}
    for stem, name in culane.CATEGORIES.items():
        for e in culane.parse_list((root / f"list/test_split/{stem}.txt").read_text()):
            expected[e.image_path] = name
    assert {f.image_path: f.attrs["category"] for f in frames} == expected
    assert all(f.attrs["split"] == "test" for f in frames)
    night = next(culane.read_dataset(root, list_path="list/test_split/test8_night.txt"))
    assert dict(night.attrs) == {"split": "test", "category": "night"}

    out = tmp_path / "out"
    assert culane.write_dataset(frames, out) == len(frames)
    assert list(culane.read_dataset(out, split="test")) == frames
    assert (out / "list/test.txt").read_text().splitlines()[0] == "/" + frames[0].image_path
    for stem in culane.CATEGORIES:
        got = culane.parse_list((out / f"list/test_split/{stem}.txt").read_text())
        assert {e.image_path for e in got} == {i for i, c in expected.items() if c == culane.CATEGORIES[stem]}


def _cpp_read_lanes(path: Path) -> list[list[tuple[float, float]]]:
    """How SCNN lane_evaluation reads a lane file: getline per lane, `while (ss >> x >> y)` pairs."""
    lanes = []
    for row in path.read_text().split("\n")[:-1]:
        toks = row.split()
        lanes.append([(float(toks[i]), float(toks[i + 1])) for i in range(0, len(toks) - 1, 2)])
    return lanes


def test_predictions_land_where_the_cpp_evaluator_looks(shared_fixtures, tmp_path):
    root = shared_fixtures.joinpath(*CASES)
    gt = list(culane.read_dataset(root, split="test"))
    rng = np.random.default_rng(0)
    preds = [f.replace(lanes=[lane + rng.normal(0, 3, lane.shape) for lane in f.lanes] + [np.empty((0, 2))],
                       attrs={}) for f in gt]
    pred_dir = tmp_path / "pred"
    assert culane.write_predictions(preds, pred_dir) == len(preds)
    assert not (pred_dir / "list").exists()
    rows = (root / "list/test.txt").read_text().split("\n")[:-1]
    for row, frame in zip(rows, preds, strict=True):
        # SCNN lane_evaluation: det = detect_dir + line cut at its last '.' + ".lines.txt" (detect_dir ends in '/')
        det = Path(str(pred_dir) + "/" + row[: row.rfind(".")] + ".lines.txt")
        got = _cpp_read_lanes(det)
        assert len(got) == frame.num_lanes and got[-1] == []  # the empty lane is an empty line, as given
        for lane, pts in zip(frame.lanes, got, strict=True):
            assert np.array_equal(np.array(pts, dtype=np.float64).reshape(-1, 2), lane)


def test_importing_the_converter_does_not_import_torch():
    code = "import sys, lanebench.converters.culane; sys.exit('torch' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


def test_splits_tuple_names_the_accepted_splits(tmp_path):
    assert culane.SPLITS == ("train", "val", "test") == tuple(culane.SPLIT_LISTS)
    with pytest.raises(ValueError, match=r"unknown CULane split 'valid'; choose one of: train, val, test$"):
        next(culane.read_dataset(tmp_path, split="valid"))
