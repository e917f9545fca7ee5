"""lanebench.app.pictures and ``lanebench show``: lanes coloured by the evaluator's matches, the worst-frames grid and
the HAF / VAF picture, rendered for synthetic frames and checked pixel by pixel where the lanes are."""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from lanebench import matches
from lanebench.app import pictures
from lanebench.commands import show
from lanebench.converters import culane as culane_conv
from lanebench.evaluators import culane as culane_ev
from lanebench.frame import Frame
from lanebench.synth import generate, iter_samples
from lanebench.targets import laneaf_sample

REPO = Path(__file__).resolve().parents[1]


def run_cli(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="lanebench")
    show.add_parser(parser.add_subparsers())
    args = parser.parse_args(["show", *argv])
    return args.func(args)


@pytest.fixture(scope="module")
def sample():
    """One synthetic CULane test frame (image and labels) with at least three lanes."""
    for s in iter_samples("culane", frames=None, seed=5, splits={"test": 6}):
        if sum(len(lane) >= 10 for lane in s.frame.lanes) >= 3:
            return s
    raise AssertionError("no synthetic frame with three lanes")


def _lanes(frame: Frame) -> list[np.ndarray]:
    return [np.asarray(lane) for lane in frame.lanes if len(lane) >= 10]


def _colour_near(img: np.ndarray, x: float, y: float, colour, radius: int = 1, tol: int = 8) -> bool:
    xi, yi = int(round(x)), int(round(y))
    patch = img[max(0, yi - radius):yi + radius + 1, max(0, xi - radius):xi + radius + 1].reshape(-1, 3)
    return bool((np.abs(patch.astype(int) - np.asarray(colour)).max(axis=1) <= tol).any())


def _mid(lane: np.ndarray) -> tuple[float, float]:
    """A point of the lane half way along it (well below the legend and caption boxes)."""
    seg = np.linalg.norm(np.diff(lane, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = s[-1] * 0.5
    return float(np.interp(t, s, lane[:, 0])), float(np.interp(t, s, lane[:, 1]))


# ------------------------------------------------------------------------------------------- lane overlay
def test_lane_picture_colours_tp_fp_fn_where_the_lanes_are(sample):
    gt_lanes = _lanes(sample.frame)[:3]
    gt = Frame(sample.frame.image_path, sample.frame.image_size, gt_lanes, attrs={"category": "crowd"})
    far = np.array([[150.0, 585.0], [420.0, 340.0]])  # on the grass, far from every lane
    pred_lanes = [gt_lanes[0] + [2.0, 0.0], gt_lanes[2], far]  # TP, TP, FP; GT lane 1 is missed (FN)
    result = culane_ev.evaluate([gt], [Frame(gt.image_path, gt.image_size, pred_lanes)])
    (record,) = result.per_frame_rows()
    m = culane_ev.frame_matches(record, gt_lanes, pred_lanes)
    assert (m.gt_matched, m.pred_matched, (m.tp, m.fp, m.fn)) == ((True, False, True), (True, True, False),
                                                                   (2, 1, 1))
    assert m.note == "IoU > 0.5, crowd" and m.score == pytest.approx(4 / 6)

    img = pictures.draw_lanes(sample.image, m)
    assert img.shape == sample.image.shape and img.dtype == np.uint8
    assert not np.shares_memory(img, sample.image)
    c = pictures.COLOURS
    for lane, colour in ((pred_lanes[0], c["tp"]), (pred_lanes[1], c["tp"]), (far, c["fp"]), (gt_lanes[1], c["fn"])):
        x, y = _mid(lane)
        assert _colour_near(img, x, y, colour), (colour, x, y)
    x, y = _mid(gt_lanes[1])
    assert not _colour_near(img, x, y, c["tp"], radius=3) and not _colour_near(img, x, y, c["fp"], radius=3)
    x, y = _mid(far)
    assert not _colour_near(img, x, y, c["fn"], radius=3)
    # the legend shows every colour
    legend = img[:120, :300]
    for key in ("tp", "fp", "fn", "gt"):
        assert (np.abs(legend.astype(int) - c[key]).max(axis=2) <= 8).any(), key
    # without predictions, every GT lane is blue and nothing is green or red
    m0 = culane_ev.frame_matches({"image_path": "x", "matches": []}, gt_lanes, [])
    img0 = pictures.draw_lanes(sample.image, m0, legend=False, caption=False)
    assert all(_colour_near(img0, *_mid(lane), c["fn"]) for lane in gt_lanes)
    assert not (np.abs(img0.astype(int) - c["tp"]).max(axis=2) <= 8).any()


def test_lane_picture_without_matplotlib(monkeypatch, sample):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib now raises ImportError
    m = matches.FrameMatches("a.jpg", [[(100, 500), (300, 300)]], [], (False,), (), fn=1)
    assert pictures.draw_lanes(sample.image, m).shape == sample.image.shape
    with pytest.raises(pictures.MissingPlotDependency, match=r"pip install 'lanebench\[plot\]'"):
        pictures.fields_picture(np.zeros((4, 4), np.uint8), np.zeros((4, 4)), np.zeros((4, 4, 2)))


def test_matches_from_tusimple_and_llamas_records():
    from lanebench.evaluators import llamas, tusimple
    from lanebench.evaluators.llamas_f1 import F1Result, FrameScore

    rows = list(range(300, 700, 20))
    lane_a, lane_b, lane_c = ([(x0 + 0.5 * (y - 300), y) for y in rows] for x0 in (200, 600, 1000))
    gt = Frame("a.jpg", (720, 1280), [lane_a, lane_b, lane_c], attrs={"h_samples": rows})
    wrong = [(x + 300, y) for x, y in lane_c]
    pred = Frame("a.jpg", (720, 1280), [lane_b, wrong, lane_a], attrs={"run_time": 5.0})
    (row,) = tusimple.evaluate([gt], [pred]).per_frame_rows()
    m = tusimple.frame_matches(row, gt.lanes, pred.lanes)
    assert (m.gt_matched, m.pred_matched) == ((True, True, False), (True, False, True))
    assert (m.tp, m.fp, m.fn) == (2, 1, 1) and m.note.startswith("acc 0.")
    assert {(g, p) for g, p, _ in m.pairs} == {(0, 2), (1, 0)}

    res = F1Result((0.5, 0.75), (FrameScore("s/1", 3, 2, (1, 1), ((0, 1, 0.8), (2, 0, 0.6))),))
    (rec,) = res.per_frame_rows()
    lanes2 = [[(0, 0), (1, 1)]] * 2
    lanes3 = [[(0, 0), (1, 1)]] * 3
    m5 = llamas.frame_matches(rec, lanes2, lanes3, threshold=0.5)
    m75 = llamas.frame_matches(rec, lanes2, lanes3, threshold=0.75)
    assert (m5.gt_matched, m5.pred_matched, m5.tp) == ((True, True), (True, False, True), 2)
    assert (m75.gt_matched, m75.pred_matched, (m75.tp, m75.fp, m75.fn)) == ((False, True), (True, False, False),
                                                                              (1, 2, 1))


def test_worst_frames_order_and_grid_size():
    def fm(name, tp, fp, fn):
        n_gt, n_pred = tp + fn, tp + fp
        return matches.FrameMatches(name, [[(0, 0)]] * n_gt, [[(0, 0)]] * n_pred, (True,) * tp + (False,) * fn,
                                     (True,) * tp + (False,) * fp, tp=tp, fp=fp, fn=fn)

    frames = [fm("a", 4, 0, 0), fm("b", 1, 1, 1), fm("c", 1, 3, 3), fm("d", 0, 0, 0), fm("e", 0, 2, 0)]
    assert [m.image_path for m in matches.worst_frames(frames, 3)] == ["e", "c", "b"]
    assert frames[3].score == 1.0  # nothing to find, nothing found
    tiles = [np.full((30, 80, 3), 60 * k, np.uint8) for k in range(5)]
    g = pictures.grid(tiles, cols=2, tile_width=40, gap=3)
    assert g.shape == (3 * 15 + 2 * 3, 2 * 40 + 3, 3)
    assert (g[15:18] == 0).all() and int(g[20, 45, 0]) == 180  # gap rows are black; tile 3 sits at row 1, col 1


# ------------------------------------------------------------------------------------------- show lanes
@pytest.fixture(scope="module")
def culane_run(tmp_path_factory):
    """A synthetic CULane test split and predictions with known misses: frame k loses its first lane when
    k % 3 == 0, gains a false lane when k % 3 == 1."""
    root = tmp_path_factory.mktemp("culane")
    data, pred = root / "data", root / "pred"
    generate("culane", data, frames=None, seed=11, splits={"test": 6})
    frames = list(culane_conv.read_dataset(data, split="test"))
    preds = []
    for k, f in enumerate(frames):
        lanes = [np.asarray(lane) for lane in f.lanes if len(lane) >= 2]
        if k % 3 == 0:
            lanes = lanes[1:]
        if k % 3 == 1:
            lanes = lanes + [np.array([[300.0, 585.0], [520.0, 330.0]])]
        preds.append(Frame(f.image_path, f.image_size, lanes))
    culane_conv.write_predictions(preds, pred)
    return data, pred, frames


def test_show_lanes_culane_writes_the_worst_frames_and_their_grid(culane_run, tmp_path, capsys):
    data, pred, frames = culane_run
    out = tmp_path / "pics"
    assert run_cli(["lanes", "--dataset", "culane", "--gt", str(data), "--pred", str(pred), "--split-dir",
                    str(data / "list" / "test_split"), "--out", str(out), "--worst", "3"]) == 0
    text = capsys.readouterr().out
    # the evaluator's own per-image counts decide which frames are worst
    result = culane_ev.evaluate_files(str(data) + "/", str(pred) + "/", data / "list" / "test.txt")
    counts = {r["image_path"].lstrip("/"): (r["tp@0.5"], r["fp@0.5"], r["fn@0.5"]) for r in result.per_frame_rows()}
    f1 = {k: (1.0 if 2 * t + p + n == 0 else 2 * t / (2 * t + p + n)) for k, (t, p, n) in counts.items()}
    worst = sorted(f1, key=lambda k: (f1[k], -(counts[k][1] + counts[k][2]), k))[:3]
    files = sorted(p.name for p in out.iterdir())
    assert files == sorted([f"{i}_{show._safe_name(k)}" for i, k in enumerate(worst, start=1)] + ["worst_frames.png"])
    tp, fp, fn = (sum(c[i] for c in counts.values()) for i in range(3))
    assert f"scored {len(frames)} images" in text and f"TP {tp}, FP {fp}, FN {fn}" in text
    assert (fp, fn) == (2, 2)
    for i, k in enumerate(worst, start=1):
        pic = cv2.imread(str(out / f"{i}_{show._safe_name(k)}"))
        assert pic.shape == (590, 1640, 3)
    sheet = cv2.imread(str(out / "worst_frames.png"))
    assert sheet.shape == (295, 3 * 820 + 2 * 4, 3)
    # the frame that lost its first lane shows it in blue where that lane is
    by_path = {f.image_path: f for f in frames}
    lost = next(k for k in worst if counts[k][2])
    first = next(np.asarray(lane) for lane in by_path[lost].lanes if len(lane) >= 2)
    pic = cv2.imread(str(out / f"{worst.index(lost) + 1}_{show._safe_name(lost)}"))
    assert _colour_near(pic, *_mid(first), pictures.COLOURS["fn"], tol=10)


def test_show_lanes_named_images_and_missing_images(culane_run, tmp_path, capsys):
    data, pred, frames = culane_run
    out = tmp_path / "pics"
    wanted = [frames[1].image_path, frames[4].image_path]
    argv = ["lanes", "--dataset", "culane", "--gt", str(data), "--pred", str(pred), "--out", str(out),
            "--root", str(tmp_path / "nowhere")]
    assert run_cli([*argv, "--image", wanted[0], "--image", wanted[1]]) == 0
    text = capsys.readouterr().out
    assert "2 image(s) could not be read (drawn on a grey canvas): check --root" in text
    assert sorted(p.name for p in out.iterdir()) == sorted([f"1_{show._safe_name(wanted[0])}",
                                                            f"2_{show._safe_name(wanted[1])}", "frames.png"])
    pic = cv2.imread(str(out / f"1_{show._safe_name(wanted[0])}"))
    assert pic.shape == (590, 1640, 3) and int(np.median(pic)) == 48  # the grey canvas
    assert run_cli([*argv, "--image", "not/there.jpg"]) == 2
    assert "not among the scored images: not/there.jpg" in capsys.readouterr().err


# ------------------------------------------------------------------------------------------- fields
def test_fields_picture_colours_instances_and_draws_arrows_in_the_window(sample):
    s = laneaf_sample(sample.frame, sample.image, "laneaf-culane")
    inst = s["instance"]
    pic = pictures.fields_picture(inst > 0, s["haf"], s["vaf"], instance=inst, title="Target", dpi=80)
    assert pic.image.dtype == np.uint8 and pic.image.shape[1] == 16 * 80
    assert set(pic.panels) == {"haf", "vaf", "haf_full", "vaf_full"}
    ids = [int(k) for k in np.unique(inst) if k]
    palette = pictures.lane_palette(inst)[1:]  # coloured by position (the same lane alike in every picture)
    for k in ids:  # a pixel of each lane instance, in both full panels: 70 % of the instance's colour on black
        ys, xs = np.nonzero(inst == k)
        j = len(ys) // 2
        for panel in ("haf_full", "vaf_full"):
            px, py = pic.to_pixel(panel, xs[j], ys[j])
            assert np.abs(pic.image[py, px].astype(int) - 0.7 * palette[k - 1]).max() <= 6, (k, panel)
    # background stays black; arrows (white) are drawn only in the zoomed window, on lane pixels
    ys, xs = np.nonzero(inst == 0)
    px, py = pic.to_pixel("haf_full", xs[0], ys[0])
    assert pic.image[py, px].max() <= 3
    x0, y0, x1, y1 = pic.zoom
    assert (inst[y0:y1, x0:x1] > 0).any()

    def white(panel):
        (a, b, c, d), _ = pic.panels[panel]
        region = pic.image[int(b) + 2:int(d) - 2, int(a) + 2:int(c) - 2]
        return int((region.min(axis=2) >= 240).sum())

    assert white("haf") > 0 and white("vaf") > 0 and white("haf_full") == white("vaf_full") == 0
    # the window is outlined in yellow in the full panels
    (a, b, c, d), _ = pic.panels["vaf_full"]
    bx, by = pic.to_pixel("vaf_full", x0, (y0 + y1) / 2)
    edge = pic.image[by, bx - 12:bx + 3].astype(int)
    assert ((edge[:, 0] > 200) & (edge[:, 1] > 170) & (edge[:, 2] < 80)).any()


def test_fields_decoded_when_no_instance_is_given(sample):
    s = laneaf_sample(sample.frame, sample.image, "laneaf-culane")
    fg = np.where(s["instance"] > 0, 230, 10).astype(np.uint8)
    pic = pictures.fields_picture(fg, s["haf"][..., None], s["vaf"], image=s["image"], zoom=(0, 40, 60, 72), dpi=50)
    assert pic.zoom == (0, 40, 60, 72)
    with pytest.raises(ValueError, match="not inside the 208 x 72 grid"):
        pictures.fields_picture(fg, s["haf"], s["vaf"], zoom=(0, 0, 300, 10))
    with pytest.raises(ValueError, match=r"expected fg \(h, w\)"):
        pictures.fields_picture(fg, s["haf"][:10], s["vaf"])


def test_show_fields_from_npz_and_from_an_index(sample, tmp_path, capsys):
    from lanebench.index import IndexHeader, write_index

    s = laneaf_sample(sample.frame, sample.image, "laneaf-culane")
    npz = tmp_path / "f.npz"
    prob = np.where(s["instance"] > 0, 0.95, 0.02).astype(np.float32)
    np.savez(npz, fg=prob[None], haf=s["haf"][None, ..., None], vaf=s["vaf"][None], image=s["image"])
    out = tmp_path / "fields.png"
    assert run_cli(["fields", "--npz", str(npz), "--out", str(out), "--zoom", "20,30,80,50"]) == 0
    n_fg, n_ids = int((s["instance"] > 0).sum()), len(np.unique(s["instance"])) - 1
    assert (f"predicted HAF and VAF on the 208 x 72 output grid, {n_ids} lane instance(s) in {n_fg} foreground "
            "pixels, arrows in the window x 20..79, y 30..49") in capsys.readouterr().out
    assert cv2.imread(str(out)).shape[1] == 1600

    root = tmp_path / "data"
    (root / sample.frame.image_path).parent.mkdir(parents=True)
    assert cv2.imwrite(str(root / sample.frame.image_path), sample.image)
    index = tmp_path / "test.jsonl"
    write_index(index, IndexHeader("culane", "test", culane_conv.VERSION, str(root)), [sample.frame])
    out2 = tmp_path / "targets.png"
    assert run_cli(["fields", "--index", str(index), "--root", str(root), "--image", sample.frame.image_path,
                    "--out", str(out2)]) == 0
    assert "target HAF and VAF" in capsys.readouterr().out and out2.is_file()
    assert run_cli(["fields", "--index", str(index), "--root", str(root), "--out", str(out2)]) == 2
    assert "--image is needed with --index" in capsys.readouterr().err
    np.savez(npz, fg=prob)
    with pytest.raises(Exception, match=r"f.npz: missing array\(s\) haf, vaf"):
        run_cli(["fields", "--npz", str(npz), "--out", str(out2)])


def test_no_torch_or_matplotlib_at_import():
    code = ("import sys; import lanebench.app.pictures, lanebench.app.tables, lanebench.commands.show, "
            "lanebench.commands.table; bad = [m for m in ('torch', 'matplotlib') if m in sys.modules]; "
            "print(bad); sys.exit(1 if bad else 0)")
    done = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
