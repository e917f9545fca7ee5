"""lanebench.lane_writers: string-equal to the original writers; the full targets -> decode -> writer round trip."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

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
# Round trip: lanebench.synth CULane frames -> instance masks -> ideal fields -> decode -> writer -> the CULane
# evaluator (lanebench.evaluators.culane.evaluate: the official C++ rules, 30 px lanes, IoU > 0.5).

#: Frames whose decoded map gives every GT lane back (>= 99 % of its mask pixels under one id), for
#: ``iter_samples("culane", frames=200, seed=2024, splits=["train"])``, with compat=True and compat=False.  The
#: count is deterministic for this seed; it changes only when the synthetic data, the targets or the decoder
#: change (then look at the frames before updating it).  The losses are rows near the vanishing point, where
#: lanes come within err_thresh of each other (the original LaneAF: 483/500 on its synthetic set, spec 7a).
EXACT_DECODES = {True: 196, False: 196}
MIN_ROWS = 20  # culane_lanes(min_rows=20), LaneAF's get_lanes_culane: shorter lanes are not written


def _exact(mask: np.ndarray, decoded: np.ndarray) -> bool:
    """Every GT lane >= 99 % covered by one decoded id (the spec's 'exact recovery', section 7a)."""
    for lane in np.unique(mask[mask > 0]):
        ids = decoded[mask == lane]
        if np.bincount(ids).max() < 0.99 * len(ids):
            return False
    return True


def _short_lanes(frame: Frame, mask: np.ndarray) -> int:
    """GT lanes the writer drops by design: fewer than MIN_ROWS output rows in the label mask."""
    rows = [int(np.any(mask == slot + 1, axis=1).sum()) for slot in (a["slot"] for a in frame.lane_attrs)]
    return sum(r < MIN_ROWS for r in rows)


def test_round_trip_culane_synthetic():
    """200 lanebench.synth CULane frames (w16 labels) through decode and the writer, scored by the CULane
    evaluator: every lane the writer can write (MIN_ROWS output rows) is a TP, nothing else is predicted."""
    from lanebench.evaluators import culane
    from lanebench.synth import iter_samples

    g = get_geometry("laneaf-culane")
    n = 200
    gt = [s.frame for s in iter_samples("culane", frames=n, seed=2024, splits=["train"])]
    assert len(gt) == n
    exact = {True: 0, False: 0}
    preds: dict[bool, list[Frame]] = {True: [], False: []}
    short = {}
    for frame in gt:
        mask = instance_mask(frame, g)
        short[frame.image_path] = _short_lanes(frame, mask)
        haf, vaf = affinity_fields(mask)
        bw = np.where(mask > 0, 255, 0).astype(np.uint8)
        for compat in (True, False):
            decoded = decode(bw, haf, vaf, compat=compat)
            exact[compat] += _exact(mask, decoded)
            pred = culane_lanes(decoded)
            assert all(len(p) == 0 or set(p[:, 1].tolist()) <= set(CULANE_SAMPLE_YS) for p in pred)
            preds[compat].append(Frame(frame.image_path, frame.image_size, pred))
    lanes, dropped = sum(len(f.lanes) for f in gt), sum(short.values())
    assert dropped > 0  # the synthetic set has lanes too short for the writer: the test covers them
    for compat in (True, False):
        result = culane.evaluate(gt, preds[compat])
        total = result.get("total", 0.5)
        recovered = sum(fr.counts(0.5).fp == 0 and fr.counts(0.5).fn == 0 for fr in result.frames)
        report = (f"CULane round trip (compat={compat}): {recovered}/{n} frames recovered through the writer, "
                  f"{total.tp}/{lanes} lanes (the {dropped} others are shorter than {MIN_ROWS} output rows); "
                  f"decoder exact recovery {exact[compat]}/{n}")
        print(report)  # shown with pytest -rP
        assert (total.tp, total.fp, total.fn) == (lanes - dropped, 0, dropped), report
        assert {fr.image_path: fr.counts(0.5).fn for fr in result.frames} == short, report
        assert recovered == sum(v == 0 for v in short.values()), report
    assert exact == EXACT_DECODES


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
