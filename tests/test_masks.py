"""lanebench.masks and lanebench.targets: the original label path, checked on real TuSimple labels."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from lanebench.frame import Frame
from lanebench.geometry import Geometry, derive_geometry, get_geometry
from lanebench.masks import downsample_label, instance_mask, label_image, lane_ids, tusimple_slots
from lanebench.targets import SAMPLE_KEYS, laneaf_sample, network_input

LANEAF_FIXTURES = Path(__file__).resolve().parents[1].parent / "shared" / "fixtures" / "laneaf"


def _cases() -> list[str]:
    index = LANEAF_FIXTURES / "tusimple_labels" / "index.json"
    if not index.is_file():
        return ["<fixtures absent>"]
    return [c["name"] for c in json.loads(index.read_text())["cases"]]


def _tusimple_frame(line: str) -> Frame:
    """A TuSimple label line as a Frame: the -2 (x < 0) samples are not lane points."""
    rec = json.loads(line)
    lanes = [[(x, y) for x, y in zip(lane, rec["h_samples"], strict=True) if x >= 0] for lane in rec["lanes"]]
    return Frame(rec["raw_file"], (720, 1280), lanes)


@pytest.fixture(scope="module")
def label_cases(shared_fixtures):
    folder = shared_fixtures / "laneaf" / "tusimple_labels"
    return folder, {c["name"]: c for c in json.loads((folder / "index.json").read_text())["cases"]}


@pytest.mark.fixtures
@pytest.mark.parametrize("name", _cases())
def test_golden_tusimple_label_path(label_cases, name):
    """_gen_label_for_json (PNG, exist flags) and TuSimple.__getitem__ (seg_half, seg, mask, af) on real labels."""
    folder, meta = label_cases
    case = meta[name]
    z = np.load(folder / f"{name}.npz")
    frame = _tusimple_frame(case["label_json_line"])
    g = get_geometry("laneaf-tusimple")
    label = label_image(frame, g)
    assert label.dtype == np.uint8 and np.array_equal(label, z["label_ch0"])
    png = cv2.imread(str(folder / f"{name}.png"), cv2.IMREAD_UNCHANGED)
    assert np.array_equal(label, png)
    assert tusimple_slots(frame.lanes)[1] == z["exist"].tolist() == case["exist"]
    assert np.array_equal(downsample_label(label, g, stage="input"), z["seg_half"])
    sample = laneaf_sample(frame, np.zeros((720, 1280, 3), np.uint8), g)
    assert np.array_equal(sample["instance"], z["seg"][0]) and sample["instance"].dtype == np.uint8
    assert np.array_equal((sample["instance"] >= 1).astype(np.float32), z["mask"][0])
    af = np.concatenate([sample["vaf"], sample["haf"][..., None]], axis=2).transpose(2, 0, 1)
    assert np.array_equal(af, z["af"])
    assert sorted(set(sample["instance"].ravel().tolist()) - {0}) == case["ids_at_output"]


def _lane(x_bottom, x_top, y_bottom=710, y_top=300, n=20):
    """A straight lane listed top to bottom (as TuSimple lists its h_samples)."""
    ys = np.linspace(y_top, y_bottom, n).round()
    return np.stack([np.linspace(x_top, x_bottom, n).round(), ys], axis=1)


def test_tusimple_slots_extra_lanes_are_background_and_short_lanes_not_drawn():
    lanes = [_lane(100, 600), _lane(350, 620), _lane(900, 660), _lane(1200, 680), _lane(1270, 700),
             _lane(-400, 590)]
    slots, exist = tusimple_slots(lanes)
    # slopes: left lanes (<= 90 deg) sorted, the last two left ones are slots 1 and 2; right ones 3 and 4
    assert slots == [0, 1, 2, 3] and exist == [1, 1, 1, 1]
    f = Frame("a.jpg", (720, 1280), lanes)
    ids = lane_ids(f, "laneaf-tusimple")
    assert ids == [1, 2, 3, 4, 0, 0]
    assert set(np.unique(label_image(f, "laneaf-tusimple")).tolist()) == {0, 1, 2, 3, 4}
    short = [_lane(350, 620), _lane(900, 660, n=3)]
    assert tusimple_slots(short) == ([None, 0, 1, None], [0, 1, 0, 0])
    assert lane_ids(Frame("a.jpg", (720, 1280), short), "laneaf-tusimple") == [2, 0]


def test_culane_ids_from_slots_exist_flags_or_order():
    lanes = [_lane(300, 780, 589, 260), _lane(1300, 860, 589, 260)]
    by_slot = Frame("a.jpg", (590, 1640), lanes, lane_attrs=[{"slot": 1}, {"slot": 3}])
    by_exist = Frame("a.jpg", (590, 1640), lanes, attrs={"exist": [0, 1, 0, 1]})
    plain = Frame("a.jpg", (590, 1640), lanes)
    assert lane_ids(by_slot, "laneaf-culane") == lane_ids(by_exist, "laneaf-culane") == [2, 4]
    assert lane_ids(plain, "laneaf-culane") == [1, 2]
    m = instance_mask(by_slot, "laneaf-culane")
    assert m.shape == (72, 208) and set(np.unique(m).tolist()) == {0, 2, 4}
    # width 16 at 1640x590 is ~2 px at 208x72
    widths = [(m[r] == 2).sum() for r in range(40, 70)]
    assert 1 <= min(widths) and max(widths) <= 4


def test_llamas_ids_and_row_to_row_drawing():
    h, w = 717, 1276
    rows = np.arange(300, 717)
    dense = {"l1": np.stack([200 + 0.9 * (716 - rows), rows], 1), "r0": np.stack([700 + 0.61 * (rows - 300), rows], 1)}
    sparse_r1 = np.array([[900.0, 716.0], [700.0, 300.0]])  # two points: interpolated per row
    lanes = [dense["l1"], dense["r0"], sparse_r1, np.array([[10.0, 716.0], [500.0, 300.0]])]
    f = Frame("a.png", (h, w), lanes, lane_attrs=[{"lane_id": "l1"}, {"lane_id": "r0"}, {"lane_id": "r1"},
                                                  {"lane_id": "l2"}])
    assert lane_ids(f, "laneaf-llamas") == [1, 3, 4, 0]
    # reference: create_interp_segmentation_label's loop, rows outer, lanes inner, round half to even
    per_row = []
    for lane in lanes[:3]:
        o = np.argsort(lane[:, 1])
        per_row.append(np.interp(np.arange(h), lane[o, 1], lane[o, 0], left=-1, right=-1))
    ref = np.zeros((h, w), np.uint8)
    for r in range(h - 1):
        for x, i in zip(per_row, (1, 3, 4), strict=True):
            if x[r] >= 0 and x[r + 1] >= 0:
                cv2.line(ref, (round(x[r]), r), (round(x[r + 1]), r + 1), i, 16)
    assert np.array_equal(label_image(f, "laneaf-llamas"), ref)
    assert instance_mask(f, "laneaf-llamas").shape == (88, 160)


def test_frame_of_another_size_is_refused():
    f = Frame("a.jpg", (720, 1280), [])
    with pytest.raises(ValueError, match="has image_size"):
        instance_mask(f, "laneaf-culane")
    with pytest.raises(ValueError, match="expected a lanebench Frame"):
        label_image("a.jpg", "laneaf-culane")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="label must have shape"):
        downsample_label(np.zeros((10, 10), np.uint8), "laneaf-culane")


@pytest.mark.parametrize("name", ["laneaf-culane", "laneaf-tusimple", "laneaf-llamas"])
def test_network_input_is_the_originals_float_path_quantised(name):
    """cv2.imread(...).astype(float32)/255, crop, resize, BGR->RGB, GroupRandomScale(0.5): within 0.5/255."""
    g = get_geometry(name)
    rng = np.random.default_rng(5)
    img = rng.integers(0, 256, g.image_size + (3,), dtype=np.uint8)
    ref = img.astype(np.float32)[g.crop_top:] / 255.0
    if g.resize_to is not None:
        ref = cv2.resize(ref, (g.resize_to[1], g.resize_to[0]), interpolation=cv2.INTER_LINEAR)
    ref = cv2.cvtColor(ref, cv2.COLOR_BGR2RGB)
    ref = cv2.resize(ref, None, fx=0.5, fy=0.5, interpolation=cv2.INTER_LINEAR)
    got = network_input(img, g)
    assert got.dtype == np.uint8 and got.shape == g.input_size + (3,)
    assert np.abs(got / 255.0 - ref).max() <= 0.5 / 255 + 1e-6


# Geometries besides the fixed presets: three whose crop rows are not independent (odd crop height, a resize that
# changes the height, a x0.25 scale: network_input resizes their crop at once instead of in strips) ...
_GEOMETRIES = {"odd-crop": Geometry("odd-crop", (590, 1640), 15, (575, 1664)),
               "new-height": Geometry("new-height", (590, 1640), 14, (300, 1664)),
               "quarter": derive_geometry("laneaf-culane", {"input_scale": 0.25})}


# ... and a frame of the any-size CurveLanes geometry, resized from its own size (in strips: the height is kept),
# and two in strips whose x0.5 width rounds up (1003 -> 502: cv2 rounds half to even)
_GEOMETRIES["curvelanes-640x1001"] = get_geometry("laneaf-curvelanes").at_size((640, 1001))
_GEOMETRIES["odd-width"] = Geometry("odd-width", (590, 1003), 14, None)
_GEOMETRIES["odd-resize"] = Geometry("odd-resize", (590, 1640), 14, (576, 1003))


@pytest.mark.parametrize("name", ["laneaf-culane", "laneaf-tusimple", "laneaf-llamas", "laneaf-openlane2d",
                                  *_GEOMETRIES])
def test_network_input_rounds_half_to_even_and_swaps_channels_exactly(name):
    """The OpenCV quantisation (convertScaleAbs, cvtColor) equals np.clip(np.rint(x), 0, 255) and x[..., ::-1]
    of the same float resize of the whole crop, bit for bit (the cache's images did not change when it replaced
    them, nor when the presets' crops were resized in strips of rows)."""
    g = _GEOMETRIES.get(name) or get_geometry(name)
    rng = np.random.default_rng(7)
    img = rng.integers(0, 256, g.image_size + (3,), dtype=np.uint8)
    img[::3, ::2] = 255  # saturated and half-way values after the resize
    img[1::4, 1::2] = 0
    x = img[g.crop_top:].astype(np.float32)
    if g.resize_to is not None:
        x = cv2.resize(x, (g.resize_to[1], g.resize_to[0]), interpolation=cv2.INTER_LINEAR)
    x = cv2.resize(x, None, fx=g.input_scale, fy=g.input_scale, interpolation=cv2.INTER_LINEAR)
    want = np.clip(np.rint(x), 0, 255).astype(np.uint8)
    assert (x - np.floor(x) == 0.5).any()  # exact halves occur: the rounding rule is exercised
    np.testing.assert_array_equal(network_input(img, g), want[..., ::-1])
    np.testing.assert_array_equal(network_input(img[..., ::-1].copy(), g, bgr=False), want[..., ::-1])


# A fresh process with glibc's default malloc settings (as a DataLoader or cache worker of a Python caller):
# network_input of a CULane frame ten times, then the page faults per call.
_FRESH = """
import resource
import numpy as np
from lanebench.targets import network_input
img = np.random.default_rng(0).integers(0, 256, (590, 1640, 3), dtype=np.uint8)
network_input(img, "laneaf-culane")
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(10):
    network_input(img, "laneaf-culane")
print((resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / 10)
"""


def test_network_input_reuses_its_pages_in_a_fresh_process():
    """The strips' float temporaries are views of one buffer: glibc keeps its pages between strips and frames
    (strips with temporaries of their own: ~4,800 page faults per CULane frame here, ~15 ms instead of ~2)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_") and k != "GLIBC_TUNABLES"}
    out = subprocess.run([sys.executable, "-c", _FRESH], capture_output=True, text=True, check=True, env=env)
    assert float(out.stdout.split()[-1]) < 500


def test_laneaf_sample_keys_and_types():
    f = Frame("a.jpg", (590, 1640), [_lane(300, 780, 589, 260)], lane_attrs=[{"slot": 0}])
    s = laneaf_sample(f, np.zeros((590, 1640, 3), np.uint8), "laneaf-culane")
    assert tuple(s) == SAMPLE_KEYS
    assert (s["image"].shape, s["image"].dtype) == ((288, 832, 3), np.uint8)
    assert (s["instance"].shape, s["instance"].dtype) == ((72, 208), np.uint8)
    assert (s["haf"].shape, s["haf"].dtype) == ((72, 208), np.float32)
    assert (s["vaf"].shape, s["vaf"].dtype) == ((72, 208, 2), np.float32)
    with pytest.raises(ValueError, match="image: expected shape"):
        laneaf_sample(f, np.zeros((720, 1280, 3), np.uint8), "laneaf-culane")
    with pytest.raises(ValueError, match="uint8"):
        laneaf_sample(f, np.zeros((590, 1640, 3), np.float32), "laneaf-culane")


def test_draw_lanes_equals_cv2_line_segment_by_segment():
    """masks._draw_polyline draws a lane in one cv2.polylines call: the pixels of cv2.line between each pair of
    consecutive points (rounded half to even), as the original label scripts draw them, for thin and thick lines,
    points outside the image, zero-length segments and a point too far for int32 (then drawn by cv2.line)."""
    from lanebench.masks import draw_lanes

    rng = np.random.default_rng(5)
    for trial in range(300):
        h, w = 96, 160
        n = int(rng.integers(1, 9))
        pts = np.stack([rng.uniform(-60, w + 60, n), rng.uniform(-30, h + 30, n)], axis=1)
        if trial % 4 == 0 and n > 1:
            pts[1] = pts[0]
        if trial % 9 == 0:
            pts = np.round(pts) + 0.5  # halves: rounded to even
        thickness = int(rng.choice([1, 2, 5, 16]))
        want = np.zeros((h, w), np.uint8)
        r = np.rint(pts).astype(np.int64)
        for a, b in zip(r[:-1].tolist(), r[1:].tolist(), strict=True):
            cv2.line(want, tuple(a), tuple(b), 7, thickness)
        assert np.array_equal(draw_lanes((h, w), [pts], [7], thickness=thickness), want)
    far = np.array([[10.0, 10.0], [3e9, 50.0]])
    with pytest.raises(cv2.error, match="pt2"):  # as cv2.line itself refuses it (not wrapped to int32)
        draw_lanes((96, 160), [far], [7])
