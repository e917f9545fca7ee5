"""lanebench.lane_writers: string-equal to the original writers; the full targets -> decode -> writer round trip."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from lanebench.affinity import affinity_fields
from lanebench.decode import decode
from lanebench.frame import Frame
from lanebench.geometry import get_geometry
from lanebench.lane_writers import (
    CULANE_SAMPLE_YS,
    culane_lanes,
    culane_lines,
    llamas_lanes,
    llamas_lines,
    llamas_match,
    tusimple_lanes,
    tusimple_record,
)
from lanebench.masks import instance_mask

WRITERS = Path(__file__).resolve().parents[1].parent / "shared" / "fixtures" / "laneaf" / "writers"


def _cases(writer: str) -> list[str]:
    index = WRITERS / writer / "index.json"
    if not index.is_file():
        return ["<fixtures absent>"]
    return [c["name"] for c in json.loads(index.read_text())["cases"]]


def _meta(folder: Path, name: str) -> dict:
    return next(c for c in json.loads((folder / "index.json").read_text())["cases"] if c["name"] == name)


@pytest.mark.fixtures
@pytest.mark.parametrize("name", _cases("culane"))
def test_golden_culane_writer(shared_fixtures, name):
    folder = shared_fixtures / "laneaf" / "writers" / "culane"
    meta = _meta(folder, name)
    seg = np.load(folder / f"{name}.npz")["seg"]
    lanes = culane_lanes(seg)
    assert culane_lines(lanes) == (folder / meta["lines_txt"]).read_text()
    assert len(lanes) == meta["n_lines"]
    assert [lane.ravel().tolist() for lane in lanes] == meta["lanes_xy"]


@pytest.mark.fixtures
@pytest.mark.parametrize("name", _cases("tusimple"))
def test_golden_tusimple_writer(shared_fixtures, name):
    folder = shared_fixtures / "laneaf" / "writers" / "tusimple"
    meta = _meta(folder, name)
    seg = np.load(folder / f"{name}.npz")["seg"]
    before = seg.copy()
    want = json.loads((folder / meta["output_json"]).read_text())
    notes: list[str] = []
    lanes = tusimple_lanes(seg, want["h_samples"], notes=notes)
    assert json.dumps(lanes) == want["lanes_json"]
    assert lanes == want["lanes"]
    assert "".join(n + "\n" for n in notes) == meta["printed"]  # the original's stdout
    assert np.array_equal(seg, before)  # the input map is not modified


@pytest.mark.fixtures
@pytest.mark.parametrize("name", _cases("llamas"))
def test_golden_llamas_writers(shared_fixtures, name):
    folder = shared_fixtures / "laneaf" / "writers" / "llamas"
    meta = _meta(folder, name)
    z = np.load(folder / f"{name}.npz")
    notes: list[str] = []
    matched = llamas_match(z["seg"], notes=notes)
    assert matched.dtype == z["matched"].dtype == np.int64 and np.array_equal(matched, z["matched"])
    assert "".join(n + "\n" for n in notes) == meta["printed"]
    assert llamas_lines(matched) == (folder / meta["lines_txt"]).read_text()
    lanes = llamas_lanes(matched)
    assert json.dumps(lanes) == json.loads((folder / meta["output_json"]).read_text())["lanes_json"]
    assert list(lanes) == meta["names"]


def test_tusimple_record_clamps_run_time_and_keeps_the_gt_keys():
    seg = np.zeros((88, 160), np.uint8)
    seg[30:88, 70:72] = 3
    gt = {"lanes": [[-2, 700]], "h_samples": [300, 700], "raw_file": "clips/0530/a/20.jpg"}
    rec = tusimple_record(seg, gt, 12.5)
    assert list(rec) == ["lanes", "h_samples", "raw_file", "run_time"]
    assert rec["run_time"] == 12.5 and rec["lanes"] == [[564.0, 564.0]]
    assert tusimple_record(seg, gt, 200.5)["run_time"] == 200
    assert gt["lanes"] == [[-2, 700]]
    with pytest.raises(ValueError, match="h_samples"):
        tusimple_record(seg, {"lanes": []}, 1.0)


@pytest.mark.parametrize(
    ("seg", "match"),
    [
        (np.zeros((72, 208)), "integer instance map"),
        (np.zeros((72, 208), bool), "integer instance map"),
        (np.zeros((88, 160), np.uint8), r"expected shape \(72, 208\)"),
        (np.full((72, 208), -1, np.int64), "lane ids must be >= 0"),
        ("seg", "numpy array"),
    ],
)
def test_bad_maps_are_value_errors(seg, match):
    with pytest.raises(ValueError, match=match):
        culane_lanes(seg)


def test_llamas_lanes_refuses_unmatched_maps():
    seg = np.zeros((88, 160), np.int64)
    for i in range(5):
        seg[:, 10 + 20 * i] = i + 1
    with pytest.raises(ValueError, match="apply llamas_match first"):
        llamas_lanes(seg)
    assert len(llamas_lanes(llamas_match(seg))) == 4


# --------------------------------------------------------------------------------------------------------------
# Round trip: synthetic frames -> instance masks -> ideal fields -> decode -> writer -> lane comparison.
# lanebench.evaluators.culane is not there yet, so the comparison is a simple CULane-style one: lanes drawn
# 30 px wide on the 1640x590 image (cv2.polylines), IoU between every GT and predicted lane, one-to-one
# matching (Hungarian), a match counts when IoU > 0.5.


def _synthetic_culane_frame(rng: np.random.Generator, i: int) -> Frame:
    vx, vy = 820 + rng.uniform(-80, 80), 250 + rng.uniform(-10, 20)
    bottoms = np.array([-250.0, 420.0, 1220.0, 1890.0]) + rng.uniform(-60, 60, 4)
    lanes, attrs = [], []
    for slot, xb in enumerate(bottoms):
        ys = np.arange(589.0, vy + rng.uniform(8, 40), -10.0)
        t = (ys - vy) / (589 - vy)
        xs = vx + (xb - vx) * t + rng.uniform(-60, 60) * t * (1 - t)
        ok = (xs >= 0) & (xs < 1640)
        if ok.sum() >= 2:
            lanes.append(np.stack([xs[ok], ys[ok]], axis=1))
            attrs.append({"slot": slot})
    return Frame(f"synth/{i:04d}.jpg", (590, 1640), lanes, lane_attrs=attrs)


def _raster(lane: np.ndarray, size: tuple[int, int]) -> tuple[int, int, np.ndarray]:
    """The lane drawn 30 px wide, as (top, left, bitmap of its bounding box)."""
    p = np.rint(lane).astype(np.int32)
    y0, x0 = max(int(p[:, 1].min()) - 16, 0), max(int(p[:, 0].min()) - 16, 0)
    y1, x1 = min(int(p[:, 1].max()) + 17, size[0]), min(int(p[:, 0].max()) + 17, size[1])
    img = np.zeros((max(y1 - y0, 1), max(x1 - x0, 1)), np.uint8)
    cv2.polylines(img, [p - [x0, y0]], False, 1, 30)  # same pixels as on the full image, clipped to it
    return y0, x0, img.astype(bool)


def _overlap(a: tuple[int, int, np.ndarray], b: tuple[int, int, np.ndarray]) -> int:
    (ay, ax, am), (by, bx, bm) = a, b
    y0, x0 = max(ay, by), max(ax, bx)
    y1, x1 = min(ay + am.shape[0], by + bm.shape[0]), min(ax + am.shape[1], bx + bm.shape[1])
    if y1 <= y0 or x1 <= x0:
        return 0
    return int(np.count_nonzero(am[y0 - ay:y1 - ay, x0 - ax:x1 - ax] & bm[y0 - by:y1 - by, x0 - bx:x1 - bx]))


def _match(gt: list[np.ndarray], pred: list[np.ndarray], size: tuple[int, int]) -> tuple[int, int, int]:
    g = [_raster(lane, size) for lane in gt if len(lane) >= 2]
    p = [_raster(lane, size) for lane in pred if len(lane) >= 2]
    if not g or not p:
        return 0, len(p), len(g)
    inter = np.array([[_overlap(a, b) for b in p] for a in g])
    area_g = np.array([a[2].sum() for a in g])[:, None]
    area_p = np.array([b[2].sum() for b in p])[None, :]
    iou = inter / (area_g + area_p - inter)
    r, c = linear_sum_assignment(-iou)
    tp = int((iou[r, c] > 0.5).sum())
    return tp, len(p) - tp, len(g) - tp


def _exact(mask: np.ndarray, decoded: np.ndarray) -> bool:
    """Every GT lane >= 99 % covered by one decoded id (the spec's 'exact recovery', section 7a)."""
    for lane in np.unique(mask[mask > 0]):
        ids = decoded[mask == lane]
        if np.bincount(ids).max() < 0.99 * len(ids):
            return False
    return True


def test_round_trip_culane_synthetic():
    """200 synthetic 4-lane CULane frames (w16 labels): every frame gives its lanes back through the writer.

    Decoder-level exact recovery is recorded (original LaneAF: 483/500 on its synthetic set, spec section 7a);
    the losses are rows near the vanishing point where lanes come within err_thresh.
    """
    g = get_geometry("laneaf-culane")
    rng = np.random.default_rng(2024)
    n = 200
    exact = {True: 0, False: 0}
    recovered = {True: 0, False: 0}
    for i in range(n):
        frame = _synthetic_culane_frame(rng, i)
        mask = instance_mask(frame, g)
        haf, vaf = affinity_fields(mask)
        bw = np.where(mask > 0, 255, 0).astype(np.uint8)
        matched: dict[str, tuple[int, int, int]] = {}
        for compat in (True, False):
            decoded = decode(bw, haf, vaf, compat=compat)
            exact[compat] += _exact(mask, decoded)
            pred = culane_lanes(decoded)
            assert all(len(p) == 0 or set(p[:, 1].tolist()) <= set(CULANE_SAMPLE_YS) for p in pred)
            key = culane_lines(pred)
            if key not in matched:  # compat and fixed decoders usually write the same lanes
                matched[key] = _match(list(frame.lanes), pred, g.image_size)
            tp, fp, fn = matched[key]
            recovered[compat] += fp == 0 and fn == 0
    report = (f"CULane round trip: {recovered[True]}/{n} frames recovered through the writer "
              f"({recovered[False]}/{n} with compat=False); decoder exact recovery {exact[True]}/{n} "
              f"(compat=False: {exact[False]}/{n})")
    print(report)  # shown with pytest -rP
    assert recovered[True] == recovered[False] == n, report
    assert exact[True] >= 0.9 * n and exact[False] >= exact[True], report


def test_round_trip_tusimple_synthetic():
    """TuSimple geometry (w15 labels, 160x88): the written lanes hit the GT x within 20 px at the h_samples."""
    g = get_geometry("laneaf-tusimple")
    rng = np.random.default_rng(7)
    h_samples = list(range(160, 720, 10))
    n, good = 60, 0
    for i in range(n):
        vx, vy = 640 + rng.uniform(-60, 60), 260 + rng.uniform(-10, 10)
        lanes, truth = [], []
        for xb in np.array([-100.0, 380.0, 900.0, 1380.0]) + rng.uniform(-40, 40, 4):
            ys = np.array([y for y in h_samples if y > vy + 20], dtype=np.float64)
            xs = vx + (xb - vx) * (ys - vy) / (710 - vy)
            ok = (xs >= 0) & (xs < 1280)
            lanes.append(np.stack([np.rint(xs[ok]), ys[ok]], axis=1))
            truth.append(dict(zip(ys[ok].astype(int).tolist(), np.rint(xs[ok]).tolist(), strict=True)))
        frame = Frame(f"clips/{i}.jpg", (720, 1280), lanes)
        mask = instance_mask(frame, g)
        haf, vaf = affinity_fields(mask)
        out = tusimple_lanes(decode(mask > 0, haf, vaf), h_samples)
        hits = 0
        for t in truth:
            best = max((np.mean([abs(p[h_samples.index(y)] - x) < 20 for y, x in t.items()]) for p in out),
                       default=0.0)
            hits += best >= 0.85
        good += hits == len(truth) and len(out) == len(truth)
    print(f"TuSimple round trip: {good}/{n} frames with every lane recovered")
    assert good == n, f"{good}/{n}"
