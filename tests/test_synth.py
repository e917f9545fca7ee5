"""Synthetic datasets: geometry, pictures, native layouts (checked against the real samples), converter round
trips, determinism and the ``lanebench synth`` command."""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import tempfile
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lanebench.benchmarks import benchmark_names, module_of
from lanebench.commands import synth as synth_cmd
from lanebench.converters import culane as culane_conv
from lanebench.converters import llamas as llamas_conv
from lanebench.converters import tusimple as tusimple_conv
from lanebench.masks import label_image
from lanebench.synth import generate, iter_samples, plan_frames
from lanebench.synth.base import allocate, split_counts
from lanebench.synth.render import render
from lanebench.synth.scene import (
    CATEGORIES,
    Camera,
    Scene,
    Vehicle,
    dash_intervals,
    lane_rows,
    lateral,
    line_visible_intervals,
    sample_scene,
)

#: Every registered benchmark with a synthetic writer: its converter and synth split -> converter split.
READERS = {name: (module_of(name, "converter"), module_of(name, "synth").CONVERT_SPLITS)
           for name in benchmark_names("synth")}
PROFILES = {name: module_of(name, "synth").PROFILE for name in benchmark_names("synth")}


def _files(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def _straight_scene(category: str = "normal", seed: int = 0) -> Scene:
    """A CULane scene with solid fresh paint on a straight road and no traffic."""
    scene = sample_scene(np.random.default_rng(seed), PROFILES["culane"], category)
    lines = tuple(dataclasses.replace(ln, dashed=False, wear=ln.wear if category == "noline" else 1.0)
                  for ln in scene.lines)
    return dataclasses.replace(scene, lines=lines, vehicles=(), yaw=0.0, curvature=0.0, curvature_rate=0.0)


# ---------------------------------------------------------------------------------------------------- geometry
def test_projection_round_trips_and_horizon():
    cam = Camera(1640, 590, 1100.0, 1100.0, 820.0, 270.0, 1.5)
    x, z = np.array([-3.0, 0.0, 5.5]), np.array([5.0, 20.0, 80.0])
    u, v = cam.project(x, z)
    x2, z2 = cam.unproject(u, v)
    np.testing.assert_allclose(x2, x, rtol=1e-12)
    np.testing.assert_allclose(z2, z, rtol=1e-12)
    assert (v > cam.cy).all() and v[0] > v[1] > v[2]  # farther is higher, never above the horizon


def test_straight_lanes_meet_at_the_vanishing_point():
    scene = _straight_scene()
    cam = scene.camera
    far = np.array([cam.cy + 0.5])
    xs = [lane_rows(dataclasses.replace(scene, z_far=1e9), ln, far)[0] for ln in scene.lines]
    assert np.ptp(xs) < 0.5 * 4 * len(xs)  # lines 3.5 m apart are within a few px at half a row under the horizon
    assert abs(np.mean(xs) - cam.cx) < 10


def test_lane_rows_follow_the_lane_geometry():
    scene = sample_scene(np.random.default_rng(7), PROFILES["tusimple"], "curve")
    line = scene.lines[0]
    rows = np.arange(scene.camera.height - 1, scene.top_row, -7.0)
    x = lane_rows(scene, line, rows)
    z = scene.camera.row_to_z(rows)
    u, v = scene.camera.project(lateral(scene, line.offset, z), z)
    np.testing.assert_allclose(x, u)
    np.testing.assert_allclose(v, rows)
    assert np.isnan(lane_rows(scene, line, np.array([scene.top_row - 5, scene.camera.cy]))).all()


def test_dashes_are_periodic_and_inside_the_range():
    line = sample_scene(np.random.default_rng(1), PROFILES["culane"]).lines[0]
    line = dataclasses.replace(line, dashed=True, dash_length=4.0, gap_length=8.0, phase=5.0)
    iv = dash_intervals(line, 6.0, 90.0)
    assert (iv[:, 0] >= 6.0).all() and (iv[:, 1] <= 90.0).all() and (np.diff(iv, axis=1) > 0).all()
    inner = iv[1:-1]
    np.testing.assert_allclose(np.diff(inner, axis=1), 4.0)
    np.testing.assert_allclose(np.diff(inner[:, 0]), 12.0)
    np.testing.assert_allclose((inner[:, 0] + 5.0) % 12.0, 0.0, atol=1e-9)


@pytest.mark.parametrize("dataset", sorted(PROFILES))
def test_scenes_have_two_to_six_lines_around_the_car(dataset):
    for seed in range(40):
        scene = sample_scene(np.random.default_rng(seed), PROFILES[dataset])
        idx = [ln.index for ln in scene.lines]
        offsets = [ln.offset for ln in scene.lines]
        assert 2 <= len(idx) <= 6 and -1 in idx and 1 in idx
        left = [o for o, i in zip(offsets, idx, strict=True) if i < 0]
        right = [o for o, i in zip(offsets, idx, strict=True) if i > 0]
        assert offsets == sorted(offsets) and max(left) < 0 < min(right)


def test_scene_categories_change_what_they_should():
    rng = np.random.default_rng
    curve = [abs(sample_scene(rng(s), PROFILES["culane"], "curve").curvature) for s in range(20)]
    normal = [abs(sample_scene(rng(s), PROFILES["culane"], "normal").curvature) for s in range(20)]
    assert min(curve) > max(normal)
    crowd = [len(sample_scene(rng(s), PROFILES["culane"], "crowd").vehicles) for s in range(20)]
    assert min(crowd) >= 4 and np.mean(crowd) > np.mean([len(sample_scene(rng(s), PROFILES["culane"]).vehicles)
                                                         for s in range(20)])
    assert not sample_scene(rng(0), PROFILES["culane"], "cross").label_lanes
    for seed in range(10):
        worn = sample_scene(rng(seed), PROFILES["culane"], "noline")
        assert all(0.15 <= ln.wear <= 0.3 and ln.worn for ln in worn.lines)  # faint and partly gone, still there
        assert all(ln.wear >= 0.7 and not ln.worn for ln in sample_scene(rng(seed), PROFILES["culane"]).lines)
    with pytest.raises(ValueError, match="unknown scene category"):
        sample_scene(rng(0), PROFILES["culane"], "snow")


# ---------------------------------------------------------------------------------------------------- pictures
def _paint_contrast(scene: Scene, img: np.ndarray, painted: bool | None = None) -> float:
    """Mean grey level on the labelled lane points minus that 0.5 m beside them, lower image half; with
    ``painted`` True (False) only at the points 0.3 m or more inside (outside) the line's painted stretches."""
    gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY).astype(np.float64)
    cam = scene.camera
    rows = np.arange(cam.height - 5, (cam.height + cam.cy) / 2, -4.0)
    z = cam.row_to_z(rows)
    on, off = [], []
    for ln in scene.lines:
        beside = dataclasses.replace(ln, offset=ln.offset + 0.5)
        ivals = line_visible_intervals(scene, ln)
        inside = ((z[:, None] > ivals[None, :, 0] + 0.3) & (z[:, None] < ivals[None, :, 1] - 0.3)).any(axis=1)
        outside = ~((z[:, None] > ivals[None, :, 0] - 0.3) & (z[:, None] < ivals[None, :, 1] + 0.3)).any(axis=1)
        where = {None: np.ones_like(inside), True: inside, False: outside}[painted]
        for lane, acc in ((ln, on), (beside, off)):
            x = np.rint(lane_rows(scene, lane, rows))
            ok = np.isfinite(x) & (x >= 0) & (x < cam.width) & where
            acc.extend(gray[rows[ok].astype(int), x[ok].astype(int)])
    return float(np.mean(on) - np.mean(off))


def test_rendered_paint_lies_on_the_labels():
    scene = _straight_scene()
    img = render(scene, np.random.default_rng(0))
    assert img.shape == (590, 1640, 3) and img.dtype == np.uint8
    assert _paint_contrast(scene, img) > 60  # white paint on grey asphalt, where the labels say


def test_worn_lines_lose_stretches_of_paint():
    for seed in range(5):
        scene = _straight_scene("noline", seed)
        for ln in scene.lines:
            painted = line_visible_intervals(scene, ln)
            fraction = np.diff(painted, axis=1).sum() / (scene.z_far - scene.z_near)
            assert len(painted) > 3 and 0.3 < fraction < 0.9  # fragments of paint, bare stretches between them
            for a, b in ln.worn:  # no paint where it is worn away
                assert not ((painted[:, 0] < b - 1e-9) & (painted[:, 1] > a + 1e-9)).any()


def test_worn_paint_is_faint_but_present_and_crossroads_have_no_lane_paint():
    for seed in range(3):
        noline = _straight_scene("noline", seed)
        fresh = dataclasses.replace(noline, lines=tuple(dataclasses.replace(ln, wear=1.0, worn=())
                                                         for ln in noline.lines))
        worn_img, fresh_img = render(noline, np.random.default_rng(0)), render(fresh, np.random.default_rng(0))
        fresh_contrast = _paint_contrast(fresh, fresh_img)
        # on the labelled lane pixels: overall much fainter than fresh paint; where paint is left it is there at
        # low contrast (15-30 % of fresh), where it is worn away nothing is left
        assert _paint_contrast(noline, worn_img) < 0.35 * fresh_contrast
        assert 0.12 * fresh_contrast < _paint_contrast(noline, worn_img, painted=True) < 0.4 * fresh_contrast
        assert abs(_paint_contrast(noline, worn_img, painted=False)) < 0.1 * fresh_contrast
    cross = _straight_scene("cross")
    assert abs(_paint_contrast(cross, render(cross, np.random.default_rng(0)))) < 25


def test_night_is_darker_and_glare_brighter_than_day():
    def mean(cat):
        scene = sample_scene(np.random.default_rng(3), PROFILES["culane"], cat)
        return render(scene, np.random.default_rng(3)).mean()

    assert mean("night") < 0.6 * mean("normal") < mean("hlight")


def test_vehicles_hide_the_paint():
    scene = _straight_scene()
    ego = [ln for ln in scene.lines if ln.index == 1][0]
    car = Vehicle(lateral=ego.offset, z=9.0, width=2.0, height=1.6, colour=(0.1, 0.1, 0.6))
    img_free = render(scene, np.random.default_rng(0))
    img_car = render(dataclasses.replace(scene, vehicles=(car,)), np.random.default_rng(0))
    row = int(round(scene.camera.project(np.zeros(1), np.array([9.3]))[1][0]))
    x = int(round(lane_rows(scene, ego, np.array([row]))[0]))
    assert img_free[row, x].mean() > 150 > img_car[row, x].mean()


# ------------------------------------------------------------------------------------------------ split sizes
def test_split_counts_and_allocation():
    assert split_counts(50, None, {"train": 0.6, "val": 0.2, "test": 0.2}) == {"train": 30, "val": 10, "test": 10}
    assert split_counts(2, None, {"train": 0.6, "val": 0.2, "test": 0.2}) == {"train": 1, "val": 1, "test": 0}
    counts = allocate(9, PROFILES["culane"].category_weights, at_least_one=True)
    assert sum(counts.values()) == 9 and set(counts.values()) == {1}
    big = allocate(34680, PROFILES["culane"].category_weights)
    assert big == dict(PROFILES["culane"].category_weights)  # the weights are the real test-set sizes
    with pytest.raises(ValueError, match="differs from the sum"):
        split_counts(5, {"train": 3}, {"train": 1})


def test_culane_test_split_has_every_category_once_it_can():
    specs = plan_frames("culane", frames=None, splits={"test": 9})
    assert sorted(s.category for s in specs) == sorted(CATEGORIES)
    assert len({s.image_path for s in plan_frames("culane", frames=300, seed=4)}) == 300


# ------------------------------------------------------------------------------------------- native layouts
@pytest.fixture(scope="module")
def culane_root(tmp_path_factory) -> Path:
    # the first seed whose plan puts test frames in driver_37_30frame (whose test_split rows end in a space)
    seed = next(s for s in range(100) if any(
        sp.split == "test" and sp.image_path.startswith("driver_37_30frame/")
        for sp in plan_frames("culane", frames=None, seed=s, splits={"train": 12, "val": 3, "test": 12})))
    root = tmp_path_factory.mktemp("culane")
    generate("culane", root, frames=None, seed=seed, splits={"train": 12, "val": 3, "test": 12})
    return root


_CULANE_LANE_LINE = re.compile(r"^(-?\d+(\.\d+)?(e-?\d+)? \d+ )+$")


def test_culane_lines_files_look_like_the_real_ones(culane_root, shared_fixtures):
    real = sorted((shared_fixtures / "real" / "culane").rglob("*.lines.txt"))
    ours = sorted(culane_root.rglob("*.lines.txt"))
    assert real and len(ours) == 27
    for path in real + ours:
        text = path.read_text()
        rows = text.split("\n")
        assert rows[-1] == "" and all(_CULANE_LANE_LINE.match(r) for r in rows[:-1]), path
        for r in rows[:-1]:
            vals = np.array(r.split(), dtype=np.float64).reshape(-1, 2)
            ys = vals[:, 1]
            assert ys[0] <= 590 and (np.diff(ys) == -10).all(), path
            assert all(len(re.sub(r"[-.]|e-?\d+", "", t).lstrip("0")) <= 6 for t in r.split()[::2])
    xs = np.concatenate([np.array(r.split(), float).reshape(-1, 2)[:, 0]
                         for p in ours for r in p.read_text().splitlines()])
    assert xs.min() > -50 and xs.max() < 1640 + 50


def test_culane_lists_look_like_the_real_ones(culane_root, shared_fixtures):
    real_list = shared_fixtures / "real" / "culane" / "list"
    lst = culane_root / "list"
    for name in ("train.txt", "val.txt", "test.txt"):
        assert all(r.startswith("/driver_") and r.endswith(".jpg") for r in (lst / name).read_text().splitlines())
    gt_pattern = re.compile(r"^/(\S+)\.jpg /laneseg_label_w16/\1\.png [01] [01] [01] [01]$")
    for gt in [real_list / "val_gt.txt", lst / "train_gt.txt", lst / "val_gt.txt"]:
        assert all(gt_pattern.match(r) for r in gt.read_text().splitlines()), gt
    real_splits = sorted(p.name for p in (real_list / "test_split").iterdir())
    assert sorted(p.name for p in (lst / "test_split").iterdir()) == real_splits
    rows = [r for p in (lst / "test_split").iterdir() for r in p.read_text().split("\n")[:-1]]
    assert sorted(r.strip() for r in rows) == sorted(r[1:] for r in (lst / "test.txt").read_text().splitlines())
    assert len(rows) == len({r.strip() for r in rows})  # disjoint categories
    # the real quirk: exactly the driver_37_30frame rows end in one space
    assert any(r.startswith("driver_37_30frame/") for r in rows)
    assert all(r.endswith(".jpg ") == r.startswith("driver_37_30frame/") for r in rows)
    real_rows = [r for p in (real_list / "test_split").iterdir() for r in p.read_text().split("\n")[:-1]]
    assert all(r.endswith(".jpg ") == r.startswith("driver_37_30frame/") for r in real_rows)


def test_culane_masks_hold_the_slots_of_the_exist_flags(culane_root):
    rows = [r.split() for r in (culane_root / "list" / "train_gt.txt").read_text().splitlines()]
    frames = {f.image_path: f for f in culane_conv.read_dataset(culane_root, split="train")}
    checked = 0
    for img, seg, *flags in rows:
        exist = [int(f) for f in flags]
        lanes = (culane_root / (img[1:-4] + ".lines.txt")).read_text().splitlines()
        assert sum(exist) == len(lanes)  # as in the real labels
        mask = cv2.imread(str(culane_root / seg[1:]), cv2.IMREAD_UNCHANGED)
        assert mask.shape == (590, 1640) and mask.dtype == np.uint8
        assert np.array_equal(mask, label_image(frames[img[1:]], "laneaf-culane"))
        assert set(np.unique(mask).tolist()) == {0} | {s + 1 for s in range(4) if exist[s]}
        for slot, line in zip([s for s in range(4) if exist[s]], lanes, strict=True):
            pts = np.array(line.split(), float).reshape(-1, 2)
            inside = (pts[:, 0] >= 0) & (pts[:, 0] < 1640) & (pts[:, 1] < 590)
            vals = mask[pts[inside, 1].astype(int), np.rint(pts[inside, 0]).astype(int)]
            assert np.mean(vals == slot + 1) > 0.8  # lanes may cross near the horizon
            checked += 1
        image = cv2.imread(str(culane_root / img[1:]))
        assert image.shape == (590, 1640, 3)
    assert checked > 10


def test_culane_crossroads_have_no_lanes(culane_root):
    cross = (culane_root / "list" / "test_split" / "test7_cross.txt").read_text().split()
    assert cross
    for row in cross:
        assert (culane_root / (row[:-4] + ".lines.txt")).read_text() == ""


@pytest.fixture(scope="module")
def tusimple_root(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("tusimple")
    generate("tusimple", root, frames=15, seed=2)
    return root


def test_tusimple_label_files_look_like_the_real_ones(tusimple_root, shared_fixtures):
    # the train-label copies in the fixtures carry a third party's extra "classes" key; this copy of the official
    # test_label.json (truncated further down) does not
    oddities = shared_fixtures / "real" / "tusimple" / "oddities"
    real_file = oddities / "mohtashimbutt_test_baseline_TRUNCATED_copy_of_test_label.json"
    real_line = real_file.read_text().split("\n")[0]
    real = json.loads(real_line)
    assert json.dumps(real) == real_line  # the official files are json.dumps output
    assert sorted(p.name for p in tusimple_root.glob("*.json")) == [
        "label_data_0313.json", "label_data_0531.json", "label_data_0601.json", "test_label.json",
        "test_tasks_0627.json"]
    for name in ("label_data_0313.json", "label_data_0531.json", "label_data_0601.json", "test_label.json"):
        for line in (tusimple_root / name).read_text().splitlines():
            rec = json.loads(line)
            assert json.dumps(rec) == line and list(rec) == list(real)  # lanes, h_samples, raw_file
            h = rec["h_samples"]
            assert h == (list(range(240, 711, 10)) if name.endswith("0313.json") else real["h_samples"])
            if name.endswith("0313.json"):
                assert len(rec["lanes"]) == 4
            else:
                assert 2 <= len(rec["lanes"]) <= 5
            for lane in rec["lanes"]:
                assert len(lane) == len(h) and all(isinstance(x, int) for x in lane)
                valid = np.flatnonzero(np.array(lane) != -2)
                assert all(0 <= x < 1280 for x in lane if x != -2)
                assert len(valid) == 0 or (np.diff(valid) == 1).all()  # no -2 inside a lane
            img = cv2.imread(str(tusimple_root / rec["raw_file"]))
            assert img.shape == (720, 1280, 3)


def test_tusimple_test_tasks_look_like_the_real_template(tusimple_root, shared_fixtures):
    real = (shared_fixtures / "real" / "tusimple" / "test_set" / "test_tasks_0627.json").read_text().splitlines()
    ours = (tusimple_root / "test_tasks_0627.json").read_text().splitlines()
    labels = [json.loads(r)["raw_file"] for r in (tusimple_root / "test_label.json").read_text().splitlines()]
    assert len(ours) == len(labels) > 0
    for line in real[:50] + ours:
        rec = json.loads(line)
        assert line == json.dumps(rec, separators=(",", ":")).replace("/", "\\/")
        assert list(rec) == ["h_samples", "lanes", "run_time", "raw_file"] and rec["lanes"] == []
    assert [json.loads(r)["raw_file"] for r in ours] == labels
    assert all(re.fullmatch(r"clips/(0530/\d+_0|0531/\d+|0601/\d+)/20\.jpg", f) for f in labels)


@pytest.fixture(scope="module")
def llamas_root(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("llamas")
    generate("llamas", root, frames=6, seed=5)
    return root


def _keys_tree(obj) -> object:
    """Structure of a label: key order of every object, value types of leaves (lists of markers collapsed)."""
    if isinstance(obj, dict):
        return [(k, _keys_tree(v)) for k, v in obj.items()]
    if isinstance(obj, list):
        return [_keys_tree(obj[0])] if obj and isinstance(obj[0], dict) else "list"
    return type(obj).__name__


def test_llamas_labels_look_like_the_real_one(llamas_root, shared_fixtures):
    real_path = shared_fixtures / "real" / "llamas" / "benchmarks_website_pipeline" / "1419287247_0942030000.json"
    real_text = real_path.read_text()
    real = json.loads(real_text)
    assert json.dumps(real) == real_text  # one line, default separators, no trailing newline
    labels = sorted((llamas_root / "labels").rglob("*.json"))
    assert len(labels) == 6
    for path in labels:
        text = path.read_text()
        lab = json.loads(text)
        assert json.dumps(lab) == text
        assert _keys_tree(lab["lanes"][0]["markers"][0]) == _keys_tree(real["lanes"][0]["markers"][0])
        assert list(lab) == list(real) and lab["image_name"] == path.stem
        K = np.array(lab["projection_matrix"], dtype=np.float64)
        assert (K.astype(np.float32) == K).all()  # float32 values, as in the real matrices
        ids = [m["lane_marker_id"] for lane in lab["lanes"] for m in lane["markers"]]
        assert len(set(ids)) == len(ids) and all(re.fullmatch(r"\d{39}", i) for i in ids)
        lane_ids = [lane["lane_id"] for lane in lab["lanes"]]
        assert all(re.fullmatch(r"[lr]\d", i) for i in lane_ids)
        for lane in lab["lanes"]:
            for m in lane["markers"]:
                for key in ("pixel_start", "pixel_end"):
                    px, py = int(m[key]["x"]), int(m[key]["y"])
                    assert 0 <= px <= 1275 and 0 <= py <= 716
                    w = np.array([float(m[key.replace("pixel", "world")][c]) for c in "xyz"])
                    proj = K @ w / w[2]
                    assert abs(proj[0] - px) <= 0.5 + 1e-6 and abs(proj[1] - py) <= 0.5 + 1e-6
                assert int(m["pixel_start"]["y"]) >= int(m["pixel_end"]["y"])  # start is the near end
        image = cv2.imread(str(llamas_root / "color_images" / path.relative_to(llamas_root / "labels").parent
                               / f"{path.stem}_color_rect.png"))
        assert image.shape == (717, 1276, 3)


# ---------------------------------------------------------------------------------------- round trips, seeds
@pytest.mark.parametrize("dataset", sorted(READERS))
@settings(max_examples=3, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_converters_read_back_the_generated_frames(dataset, seed):
    conv, splits = READERS[dataset]
    samples = list(iter_samples(dataset, frames=4, seed=seed))
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        summary = generate(dataset, root, frames=4, seed=seed)
        assert summary.frames == 4 and summary.lanes == sum(
            sum(len(lane) > 0 for lane in s.frame.lanes) for s in samples)
        for split in {s.spec.split for s in samples}:
            got = {f.image_path: f for f in conv.read_dataset(root, split=splits[split])}
            expected = [s.frame for s in samples if s.spec.split == split]
            assert sorted(got) == sorted(f.image_path for f in expected)
            for frame in expected:
                assert got[frame.image_path] == frame
                assert (root / frame.image_path).is_file()


def test_culane_native_writer_gives_back_the_same_labels(tmp_path, culane_root):
    frames = list(culane_conv.read_dataset(culane_root, split="train"))
    culane_conv.write_dataset(frames, tmp_path)
    for frame in frames:
        rel = culane_conv.label_path_for(frame.image_path)
        ours = culane_conv.parse_lines_txt((culane_root / rel).read_text())
        again = culane_conv.parse_lines_txt((tmp_path / rel).read_text())
        assert len(ours) == len(again) and all(np.array_equal(a, b) for a, b in zip(ours, again, strict=True))
    assert (tmp_path / "list" / "train_gt.txt").read_text() == (culane_root / "list" / "train_gt.txt").read_text()


def test_tusimple_and_llamas_records_come_back(tusimple_root, llamas_root):
    for line in (tusimple_root / "label_data_0601.json").read_text().splitlines():
        rec = json.loads(line)
        frame = tusimple_conv.record_to_frame(rec)
        back = tusimple_conv.frame_to_record(frame)
        assert {k: back[k] for k in rec} == rec
    for frame in llamas_conv.read_dataset(llamas_root):
        path = llamas_root / llamas_conv.label_path_for_image(frame.image_path)
        assert llamas_conv.frame_to_record(frame) == json.loads(path.read_text())


@pytest.mark.parametrize("dataset", sorted(READERS))
def test_same_seed_same_bytes_other_seed_other_bytes(tmp_path, dataset):
    generate(dataset, tmp_path / "a", frames=3, seed=11)
    generate(dataset, tmp_path / "b", frames=3, seed=11)
    generate(dataset, tmp_path / "c", frames=3, seed=12)
    a, b, c = (_files(tmp_path / k) for k in "abc")
    assert a == b
    assert a != c


def test_a_frame_does_not_depend_on_the_other_splits():
    small = {s.spec.image_path: s for s in iter_samples("tusimple", frames=None, splits={"train": 2, "test": 1})}
    big = {s.spec.image_path: s for s in iter_samples("tusimple", frames=None, splits={"train": 2, "test": 4})}
    for path, s in small.items():
        if s.spec.split == "train":
            assert np.array_equal(big[path].image, s.image) and big[path].frame == s.frame


def test_refuses_a_folder_that_is_not_empty(tmp_path):
    (tmp_path / "keep.txt").write_text("x")
    with pytest.raises(FileExistsError, match="not empty"):
        generate("culane", tmp_path, frames=1)
    assert generate("culane", tmp_path, frames=1, overwrite=True).frames == 1
    assert (tmp_path / "keep.txt").read_text() == "x"


# --------------------------------------------------------------------------------------------------------- CLI
def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="lanebench")
    synth_cmd.add_parser(parser.add_subparsers(dest="command"))
    return parser


def test_cli_writes_a_dataset_and_says_what(tmp_path, capsys):
    out = tmp_path / "ds"
    args = _parser().parse_args(["synth", "llamas", str(out), "--splits", "val=1,test=1", "--seed", "3",
                                 "--no-progress"])
    assert args.func(args) == 0
    text = capsys.readouterr().out
    assert f"synthetic llamas dataset to {out}" in text and "valid 1, test 1" in text
    assert len(list((out / "labels" / "valid").rglob("*.json"))) == 1
    assert args.func(args) == 1  # not empty any more
    err = capsys.readouterr().err
    assert "not empty; choose an empty or new folder, or pass --force" in err and "overwrite=True" not in err
    forced = _parser().parse_args(["synth", "llamas", str(out), "--splits", "val=1,test=1", "--seed", "3",
                                   "--no-progress", "--force"])
    assert forced.func(forced) == 0


def test_cli_checks_its_options(capsys):
    parser = _parser()
    args = parser.parse_args(["synth", "culane", "x"])
    assert args.func(args) == 2 and "--frames" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        parser.parse_args(["synth", "culane", "x", "--frames", "-3"])
    with pytest.raises(SystemExit):
        parser.parse_args(["synth", "culane", "x", "--splits", "train=1,test"])
    assert synth_cmd.parse_splits("train=5,valid=2") == {"train": 5, "valid": 2}


def test_cli_refuses_zero_frames_and_writes_nothing(tmp_path, capsys):
    parser = _parser()
    with pytest.raises(SystemExit) as info:
        parser.parse_args(["synth", "culane", str(tmp_path / "a"), "--frames", "0"])
    assert info.value.code == 2 and "--frames: must be at least 1, got 0" in capsys.readouterr().err
    args = parser.parse_args(["synth", "culane", str(tmp_path / "b"), "--splits", "train=0,test=0", "--no-progress"])
    assert args.func(args) == 2 and "add up to 0 frames" in capsys.readouterr().err
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
