"""Frames of several sizes through the LaneAF pipeline (issue 15 item 3) and the CurveLanes configs (item 5).

CurveLanes has 2560x1440, 1570x660 and 1280x720 images; the ``laneaf-curvelanes`` geometry resizes each one from
its own size to the same network input and maps predictions back to the image's own pixels.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from lanebench.frame import Frame
from lanebench.geometry import GEOMETRIES, Geometry, derive_geometry, get_geometry

SIZES = ((1440, 2560), (660, 1570), (720, 1280))
#: The keys every fixed-size geometry's dict (and so every existing cache config) had before per-frame sizes.
OLD_FIELDS = ["name", "image_size", "crop_top", "resize_to", "input_scale", "output_stride", "line_width",
              "label_style", "x_truncation"]


def _curve(h: int, w: int, x0: float, bend: float, top: float = 0.45) -> np.ndarray:
    ys = np.linspace(h - 1, top * h, 25)
    t = (h - 1 - ys) / h
    return np.stack([w * (x0 + bend * t * t), ys], axis=1)


def _frame(size: tuple[int, int], name: str = "a") -> Frame:
    h, w = size
    lanes = [_curve(h, w, 0.2, 0.5), _curve(h, w, 0.55, 0.3), _curve(h, w, 0.85, -0.2)]
    return Frame(f"valid/images/{name}.jpg", size, lanes)


def test_per_frame_geometry_resolves_each_size():
    g = get_geometry("laneaf-curvelanes")
    assert g.per_frame and g.crop_fraction == 0.0 and g.input_size == (320, 800) and g.output_size == (80, 200)
    got = {s: g.at_size(s) for s in SIZES}
    for (h, w), f in got.items():
        assert not f.per_frame and f.name == f"laneaf-curvelanes@{h}x{w}" and f.image_size == (h, w)
        assert f.input_size == g.input_size and f.output_size == g.output_size
        rows, cols = f.label_index()
        assert rows.max() < h and cols.max() < w  # the nearest chain samples this frame's own pixels
    assert [got[s].line_width for s in SIZES] == [26, 16, 13]
    # x and y scales differ per aspect ratio: original pixels per output pixel
    fx = [got[s].map_points([[1, 1]], "output", "original")[0] for s in SIZES]
    assert np.allclose(fx, [[12.8, 18.0], [7.85, 8.25], [6.4, 9.0]])
    assert g.at_size(SIZES[1]) is got[SIZES[1]]  # memoised: the index maps are made once per size
    cropped = derive_geometry(g, {"crop_fraction": 0.25})
    assert [cropped.at_size(s).crop_top for s in SIZES] == [360, 165, 180] and cropped.crop_top == 360
    assert Geometry.from_dict(cropped.to_dict()) == cropped and cropped.to_dict()["crop_fraction"] == 0.25
    with pytest.raises(ValueError, match="crop_fraction must be None or in"):
        derive_geometry(g, {"crop_fraction": 1.0})
    with pytest.raises(ValueError, match="needs resize_to"):
        Geometry("x", (720, 1280), 0, None, crop_fraction=0.1)


def test_fixed_size_geometries_are_unchanged():
    from lanebench.cache.laneaf import laneaf_sample_config
    from lanebench.masks import instance_mask
    from lanebench.targets import SAMPLE_KEYS, laneaf_sample

    for name, g in GEOMETRIES.items():
        if g.per_frame:
            continue
        assert g.at_size((123, 456)) is g
        assert list(g.to_dict()) == OLD_FIELDS, name  # the cache configs (and their sha256) of these presets
        assert laneaf_sample_config(g)["keys"] == list(SAMPLE_KEYS)
    f = Frame("a.jpg", (720, 1280), [[(400, 710), (640, 400)]])
    with pytest.raises(ValueError, match="has image_size"):
        instance_mask(f, "laneaf-culane")  # a fixed-size geometry still refuses another size
    with pytest.raises(ValueError, match="image: expected shape"):
        laneaf_sample(_frame((590, 1640)), np.zeros((720, 1280, 3), np.uint8), "laneaf-culane")


@pytest.mark.parametrize("crop_fraction", [0.0, 0.25])
def test_lanes_map_back_to_each_images_own_pixels(crop_fraction):
    """Label -> output grid -> CurveLanes writer: every point lands on the lane in the frame's own pixels."""
    from lanebench.converters.curvelanes import laneaf_prediction
    from lanebench.masks import instance_mask

    g = derive_geometry("laneaf-curvelanes", {"crop_fraction": crop_fraction})
    for size in SIZES:
        frame = _frame(size)
        gf = g.at_size(size)
        fx, fy = gf.map_points([[1, 1]], "output", "original")[0] - gf.map_points([[0, 0]], "output", "original")[0]
        pred = laneaf_prediction(instance_mask(frame, g), frame, g)
        assert pred.image_size == size and pred.num_lanes == 3
        for lane, gt in zip(pred.lanes, frame.lanes, strict=True):
            assert lane[0, 1] > lane[-1, 1]  # bottom row first
            assert lane[:, 1].min() >= gf.crop_top - 1e-9 and lane[:, 1].max() < size[0]
            # the lane's x at each predicted row, from the ground truth (ys descending)
            x_gt = np.interp(lane[:, 1], gt[::-1, 1], gt[::-1, 0])
            assert np.abs(lane[:, 0] - x_gt).max() < fx  # within one output pixel across
            # the rows above the crop are gone, those below are all there (one per output row)
            first = max(gt[:, 1].min(), gf.crop_top)
            assert lane[-1, 1] - first < fy + 1e-9


def _synth(root, counts: str, seed: int = 33):
    from lanebench.cli import main

    assert main(["synth", "curvelanes", str(root), "--splits", counts, "--seed", str(seed), "--no-progress"]) == 0


def test_perfect_targets_of_three_sizes_score_one(tmp_path):
    """Cache frames of the three sizes, decode the perfect targets back, write them with the predictor's writer
    (each frame's own map back) and score them: F1 = 1 under every impl (the resampling of
    ``converters.curvelanes.laneaf_lanes`` keeps every lane inside IoU 0.5 on these frames)."""
    import torch

    from lanebench.baselines.laneaf.inference import Predictor, write_predictions
    from lanebench.cache import CacheReader
    from lanebench.cache.laneaf import IMAGE_SIZE_KEY, build_laneaf_cache
    from lanebench.converters import curvelanes as conv
    from lanebench.decode import decode
    from lanebench.evaluators import curvelanes as ev
    from lanebench.index import IndexHeader, write_index

    root = tmp_path / "data"
    _synth(root, "train=0,valid=3,test=0")
    frames = list(conv.read_dataset(root, split="valid"))
    assert sorted(f.image_size for f in frames) == sorted(SIZES)
    index = tmp_path / "valid.jsonl"
    write_index(index, IndexHeader("curvelanes", "valid", conv.VERSION, str(root)), frames)
    build_laneaf_cache(index, tmp_path / "cache", geometry="laneaf-curvelanes", progress=False)
    reader = CacheReader(tmp_path / "cache")
    assert reader.config["sample"]["keys"][-1] == IMAGE_SIZE_KEY
    assert reader.config["sample"]["geometry"]["crop_fraction"] == 0.0
    arrays = [reader[i] for i in range(len(reader))]
    assert [tuple(a[IMAGE_SIZE_KEY].tolist()) for a in arrays] == [f.image_size for f in frames]
    assert {a["image"].shape for a in arrays} == {(320, 800, 3)}
    fg = np.stack([(a["instance"] > 0).astype(np.uint8) * 255 for a in arrays])
    inst = decode(fg, np.stack([a["haf"] for a in arrays]), np.stack([a["vaf"] for a in arrays]))
    predictor = Predictor(torch.nn.Identity(), "laneaf-curvelanes", dataset="curvelanes")
    preds = predictor.to_frames(inst, frames)
    assert [p.image_size for p in preds] == [f.image_size for f in frames]
    assert sum(p.num_lanes for p in preds) == sum(f.num_lanes for f in frames)
    out = write_predictions("curvelanes", preds, tmp_path / "pred")
    for impl in ("condlanenet", "clrernet", "ufldv2"):
        m = ev.evaluate_files(root, out, split="valid", impl=impl).metrics()
        n = sum(f.num_lanes for f in frames)
        assert m["iou"]["0.5"] == {"tp": n, "fp": 0, "fn": 0, "gt_lanes": n, "pred_lanes": n, "precision": 1.0,
                                   "recall": 1.0, "f1": 1.0}, (impl, m)


def test_frame_dataset_takes_every_size(tmp_path):
    import cv2

    from lanebench.baselines.laneaf.data import Augmentation, FrameDataset
    from lanebench.targets import laneaf_sample

    frames = [_frame(s, f"f{i}") for i, s in enumerate(SIZES)]
    rng = np.random.default_rng(0)
    for f in frames:
        (tmp_path / f.image_path).parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(tmp_path / f.image_path), rng.integers(0, 255, (*f.image_size, 3), dtype=np.uint8))
    plain = FrameDataset(frames, tmp_path, "laneaf-curvelanes")
    aug = FrameDataset(frames, tmp_path, "laneaf-curvelanes", augment=Augmentation(), seed=3)
    for i, f in enumerate(frames):
        want = laneaf_sample(f, cv2.imread(str(tmp_path / f.image_path)), "laneaf-curvelanes")
        s = plain[i]
        assert np.array_equal(s["instance"].numpy(), want["instance"])
        assert set(np.unique(want["instance"]).tolist()) == {0, 1, 2, 3}
        a = aug[i]
        assert a["image"].shape == (3, 320, 800) and a["instance"].shape == (80, 200)
        assert set(np.unique(a["instance"].numpy())) - {255} >= {1, 2, 3}
    with pytest.raises(ValueError, match="has image_size"):
        FrameDataset(frames, tmp_path, "laneaf-tusimple")


def test_synth_convert_cache_train_predict_evaluate_through_the_cli(tmp_path, capsys):
    """The issue's acceptance chain, every step a CLI command, on tiny frames: 1 epoch of 2 steps of the small
    CPU config from a cache, then predictions in each image's own pixels, scored."""
    from lanebench.baselines.laneaf.config import load_config, parse_overrides, resolve_config, resolve_geometry
    from lanebench.cli import main
    from lanebench.converters import curvelanes as conv

    root = tmp_path / "data"
    _synth(root, "train=4,valid=3,test=0")
    for split in ("train", "valid"):
        assert main(["convert", "curvelanes", "--root", str(root), "--split", split, "--out",
                     str(tmp_path / f"{split}.jsonl"), "--no-progress"]) == 0
    # the small config made tinier still for a test (an eighth of the scale: 200x80 input), its cache built with
    # the geometry the config resolves to
    tiny = ["--set", 'data.geometry_options={name = "cl-tiny", input_scale = 0.125, line_width = 52}',
            "--data.scale_range", "0.125,0.15", "--model.options", "{width = 0.25}", "--optim.batch_size", "2"]
    geometry = resolve_geometry(load_config(resolve_config("curvelanes_small"), parse_overrides(tiny)).data)
    assert geometry.per_frame and geometry.input_size == (80, 200)
    (tmp_path / "geometry.json").write_text(json.dumps(geometry.to_dict()))
    assert main(["cache", "build", str(tmp_path / "train.jsonl"), "--geometry", str(tmp_path / "geometry.json"),
                 "--out", str(tmp_path / "cache"), "--no-progress"]) == 0
    run = tmp_path / "run"
    assert main(["train", "curvelanes_small", "--threads", "1", "--data.root", str(root), "--data.train_index",
                 str(tmp_path / "train.jsonl"), "--data.train_cache", str(tmp_path / "cache"),
                 "--data.val_index", str(tmp_path / "valid.jsonl"), *tiny, "--optim.epochs", "1",
                 "--optim.max_steps_per_epoch", "2", "--eval.val_every", "1", "--run.out_dir", str(run),
                 "--run.progress", "false"]) == 0
    val = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert any(r.get("event") == "val" and r["frames"] == 3 for r in val)
    pred = tmp_path / "pred"
    assert main(["predict", "--checkpoint", str(run / "checkpoints" / "last.pt"), "--root", str(root), "--list",
                 "valid/valid.txt", "--out", str(pred), "--fg-thresh", "1", "--no-progress", "--threads", "1"]) == 0
    gt = {conv.image_name(f.image_path): f for f in conv.read_dataset(root, split="valid")}
    assert sorted(p.name for p in pred.iterdir()) == sorted(f"{n}.lines.json" for n in gt)
    for name, f in gt.items():  # every point inside its own image (whatever the model learnt in 2 steps)
        pts = [(float(p["x"]), float(p["y"])) for lane in json.loads((pred / f"{name}.lines.json").read_text())
               ["Lines"] for p in lane]
        h, w = f.image_size
        assert all(0 <= x < w and 0 <= y < h for x, y in pts), name
    # from the training cache: its recorded sizes must be the frames' ones
    from lanebench.index import IndexHeader, iter_index, write_index

    capsys.readouterr()
    assert main(["predict", "--checkpoint", str(run / "checkpoints" / "last.pt"), "--root", str(root), "--index",
                 str(tmp_path / "train.jsonl"), "--cache", str(tmp_path / "cache"), "--out", str(tmp_path / "tp"),
                 "--no-progress", "--threads", "1"]) == 0
    assert len(list((tmp_path / "tp").iterdir())) == 4
    train = list(iter_index(tmp_path / "train.jsonl"))
    k = next(i for i, f in enumerate(train) if f.image_size == (660, 1570))
    train[k] = Frame(train[k].image_path, (720, 1280), [])
    write_index(tmp_path / "wrong.jsonl", IndexHeader("curvelanes", "train", conv.VERSION, str(root)), train)
    assert main(["predict", "--checkpoint", str(run / "checkpoints" / "last.pt"), "--root", str(root), "--index",
                 str(tmp_path / "wrong.jsonl"), "--cache", str(tmp_path / "cache"), "--out", str(tmp_path / "tp2"),
                 "--no-progress", "--threads", "1"]) == 2
    assert (f"the cache made {train[k].image_path!r} from a 660x1570 image, but it is 720x1280 (HxW) now"
            in capsys.readouterr().err)
    # show fields: the network input of a 1570x660 frame, made from its own size (checkpoint and index alike)
    wide = next(f for f in gt.values() if f.image_size == (660, 1570)).image_path
    capsys.readouterr()
    assert main(["show", "fields", "--checkpoint", str(run / "checkpoints" / "last.pt"), "--root", str(root),
                 "--image", wide, "--out", str(tmp_path / "pred_fields.png")]) == 0
    assert "predicted HAF and VAF on the 50 x 20 output grid" in capsys.readouterr().out
    assert main(["show", "fields", "--index", str(tmp_path / "valid.jsonl"), "--root", str(root), "--image", wide,
                 "--out", str(tmp_path / "target_fields.png")]) == 0
    out = capsys.readouterr().out
    assert "target HAF and VAF on the 200 x 80 output grid" in out and " 0 lane instance(s)" not in out
    assert main(["evaluate", "curvelanes", "--gt", str(root), "--pred", str(pred), "--split", "valid",
                 "--json", str(tmp_path / "eval.json")]) == 0
    result = json.loads((tmp_path / "eval.json").read_text())
    assert result["benchmark"] == "curvelanes" and "3 images" in capsys.readouterr().out
