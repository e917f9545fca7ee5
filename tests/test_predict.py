"""LaneAF inference: forward -> decoder -> native writers -> evaluators, and ``lanebench predict``."""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from lanebench.baselines.laneaf.data import FrameDataset  # noqa: E402
from lanebench.baselines.laneaf.inference import (  # noqa: E402
    Predictor,
    StageTimer,
    lanes_from_instance,
    load_checkpoint,
    predict,
    score_frames,
)
from lanebench.geometry import get_geometry  # noqa: E402


class Oracle(torch.nn.Module):
    """Returns ideal outputs for the frames of a dataset, in order: logits +-10 from the masks, the true fields."""

    def __init__(self, dataset) -> None:
        super().__init__()
        self.samples = [dataset[i] for i in range(len(dataset))]
        self.next = 0
        self.anchor = torch.nn.Parameter(torch.zeros(()))  # so that .to(device) has something to move

    def forward(self, x):
        batch = self.samples[self.next:self.next + len(x)]
        self.next += len(x)
        mask = torch.stack([s["mask"] for s in batch])
        return {"hm": torch.where(mask == 1, 10.0, -10.0), "vaf": torch.stack([s["vaf"] for s in batch]),
                "haf": torch.stack([s["haf"] for s in batch])}


def _synth(tmp_path_factory, dataset: str, split: str, n: int):
    from lanebench.converters import get_converter
    from lanebench.synth import generate

    root = tmp_path_factory.mktemp(f"synth_{dataset}")
    generate(dataset, root, frames=None, seed=2, splits={split: n})
    return root, list(get_converter(dataset).read_dataset(root, split=split))


@pytest.fixture(scope="module")
def culane(tmp_path_factory):
    return _synth(tmp_path_factory, "culane", "val", 8)


def test_ideal_outputs_are_written_and_score_high_on_culane(culane, tmp_path):
    from lanebench.converters.culane import label_path_for, parse_lines_txt

    root, frames = culane
    ds = FrameDataset(frames, root, "laneaf-culane")
    predictor = Predictor(Oracle(ds), "laneaf-culane", dataset="culane")
    preds, report = predict(predictor, ds, frames, tmp_path / "pred", batch_size=3, progress=False)
    assert [p.image_path for p in preds] == [f.image_path for f in frames]
    for p in preds:
        text = (tmp_path / "pred" / label_path_for(p.image_path)).read_text(encoding="utf-8")
        back = parse_lines_txt(text)
        assert len(back) == len(p.lanes)
        for a, b in zip(back, p.lanes, strict=True):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-3)
            assert np.all(np.isin(b[:, 1], np.arange(589, 240, -10)))  # get_lanes_culane rows
    n_gt = sum(1 for f in frames for lane in f.lanes if len(lane) > 1)
    assert sum(len(p.lanes) for p in preds) >= n_gt - 1
    scores = score_frames("culane", frames, preds)
    assert scores["f1"] >= 0.9, scores
    assert report.frames == len(frames) and report.batches == 3 and report.fps > 0
    assert {"load", "forward", "fields", "decode", "write", "files"} <= set(report.ms_per_frame)


def test_untrained_outputs_find_nothing(culane):
    from lanebench.baselines.laneaf.registry import build_model

    root, frames = culane
    quarter = dataclasses.replace(get_geometry("laneaf-culane"), name="quarter", input_scale=0.25)
    ds = FrameDataset(frames[:2], root, quarter)
    torch.manual_seed(0)
    predictor = Predictor(build_model("enet-small"), quarter, dataset="culane", min_rows=10)
    preds, _ = predict(predictor, ds, frames[:2], None, progress=False)
    assert all(len(p.lanes) == 0 for p in preds)  # hm bias -4.595: sigmoid 0.01 < 128/255 everywhere
    assert score_frames("culane", frames[:2], preds)["f1"] == 0


def test_tusimple_predictions_with_run_time(tmp_path_factory, tmp_path):
    from lanebench.converters import tusimple as conv

    root, frames = _synth(tmp_path_factory, "tusimple", "test", 4)
    ds = FrameDataset(frames, root, "laneaf-tusimple")
    predictor = Predictor(Oracle(ds), "laneaf-tusimple", dataset="tusimple")
    preds, _ = predict(predictor, ds, frames, tmp_path / "pred.json", batch_size=4, progress=False)
    lines = (tmp_path / "pred.json").read_text(encoding="utf-8").splitlines()
    records = [json.loads(line) for line in lines]
    assert [r["raw_file"] for r in records] == [conv.frame_to_record(f)["raw_file"] for f in frames]
    assert all(0 <= r["run_time"] <= 200 for r in records)
    for r, f in zip(records, frames, strict=True):
        assert all(len(lane) == len(f.attrs["h_samples"]) for lane in r["lanes"]) and len(r["lanes"]) <= 4
    scores = score_frames("tusimple", frames, preds)
    assert scores["accuracy"] > 0.9, scores


def test_llamas_predictions_layout(tmp_path_factory, tmp_path):
    root, frames = _synth(tmp_path_factory, "llamas", "valid", 3)
    ds = FrameDataset(frames, root, "laneaf-llamas")
    predictor = Predictor(Oracle(ds), "laneaf-llamas", dataset="llamas")
    preds, _ = predict(predictor, ds, frames, tmp_path / "pred", progress=False)
    files = sorted((tmp_path / "pred").rglob("*.lines.txt"))
    assert len(files) == len(frames)
    assert all(len(p.lanes) <= 4 for p in preds) and any(p.lanes for p in preds)
    ys = np.concatenate([lane[:, 1] for p in preds for lane in p.lanes])
    assert ys.min() >= 300 and ys.max() <= 716


def test_writer_row_minimum():
    g = get_geometry("laneaf-culane")
    seg = np.zeros(g.output_size, np.uint8)
    seg[50:65, 100] = 1  # 15 rows: below CULane's 20
    from lanebench.frame import Frame

    f = Frame.empty("a/b.jpg", g.image_size)
    assert lanes_from_instance(seg, f, "culane", g).lanes == ()
    assert len(lanes_from_instance(seg, f, "culane", g, min_rows=10).lanes) == 1
    with pytest.raises(ValueError, match="h_samples"):
        lanes_from_instance(seg, f, "tusimple", get_geometry("laneaf-tusimple").__class__(
            "t", (590, 1640), 14, (576, 1664)))


def test_stage_timer_adds_up():
    t = StageTimer(torch.device("cpu"))
    with t.stage("a", 2):
        sum(range(1000))
    t.add("b", 0.5, 5)
    ms = t.ms_per_frame(5)
    assert ms["b"] == pytest.approx(100.0) and ms["a"] > 0


# ------------------------------------------------------------------------------------------------ checkpoints
def test_original_checkpoints_need_the_model_name(tmp_path):
    from lanebench.baselines.laneaf.registry import build_model

    torch.manual_seed(0)
    m = build_model("enet")
    torch.save(m.state_dict(), tmp_path / "net_0001.pth")
    with pytest.raises(ValueError, match="say which model"):
        load_checkpoint(tmp_path / "net_0001.pth")
    p = Predictor.from_checkpoint(tmp_path / "net_0001.pth", model_name="enet", dataset="tusimple")
    assert p.geometry.name == "laneaf-tusimple" and p.dataset == "tusimple"
    assert all(torch.equal(a, b) for a, b in zip(p.model.state_dict().values(), m.state_dict().values(),
                                                 strict=True))


@pytest.fixture(scope="module")
def checkpoint(culane, tmp_path_factory):
    """A lanebench checkpoint of a one-step run at 1/8 scale."""
    from lanebench.baselines.laneaf.config import TrainConfig, apply_overrides
    from lanebench.baselines.laneaf.trainer import train
    from lanebench.index import IndexHeader, write_index

    root, frames = culane
    index = root / "val.jsonl"
    write_index(index, IndexHeader("culane", "val", "1", str(root)), frames)
    out = tmp_path_factory.mktemp("run")
    cfg = apply_overrides(TrainConfig(), [
        f"data.root={root}", f"train_index={index}", "val_every=0", "geometry_options={input_scale = 0.125}",
        "scale_range=0.125,0.15", "model.name=enet-small", "epochs=1", "max_steps_per_epoch=1", "batch_size=2",
        "workers=0", "threads=1", "progress=false", f"out_dir={out}", "min_rows=5"])
    return train(cfg).last_checkpoint, index


def test_lanebench_checkpoints_carry_model_geometry_and_writer(checkpoint):
    path, _ = checkpoint
    model, info = load_checkpoint(path)
    assert info["dataset"] == "culane" and info["min_rows"] == 5 and info["model_name"] == "enet-small"
    assert info["geometry"].input_size == (72, 208)
    out = model(torch.zeros(1, 3, 72, 208))
    assert out["hm"].shape == (1, 1, 18, 52)


def test_predict_command(culane, checkpoint, tmp_path, capsys):
    from lanebench.commands import predict as predict_cmd

    root, frames = culane
    path, index = checkpoint
    p = argparse.ArgumentParser()
    predict_cmd.add_parser(p.add_subparsers())
    args = p.parse_args(["predict", "--checkpoint", path, "--root", str(root), "--index", str(index),
                         "--out", str(tmp_path / "pred"), "--batch-size", "4", "--limit", "5", "--no-progress",
                         "--timing-json", str(tmp_path / "t.json"), "--device", "cpu"])
    assert args.func(args) == 0
    out = capsys.readouterr().out
    assert "FPS" in out and "decode" in out and "wrote culane predictions for 5 frames" in out
    assert len(list((tmp_path / "pred").rglob("*.lines.txt"))) == 5
    timing = json.loads((tmp_path / "t.json").read_text(encoding="utf-8"))
    assert timing["frames"] == 5 and timing["batches"] == 2
    # from a cache of the same frames: the same files, byte for byte
    from lanebench.cache.laneaf import build_laneaf_cache

    build_laneaf_cache(index, tmp_path / "cache", geometry=Predictor.from_checkpoint(path).geometry, root=root,
                       workers=1, progress=False)
    args = p.parse_args(["predict", "--checkpoint", path, "--root", str(root), "--index", str(index),
                         "--cache", str(tmp_path / "cache"), "--out", str(tmp_path / "pred_c"), "--limit", "5",
                         "--no-progress", "--device", "cpu"])
    assert args.func(args) == 0
    for f in (tmp_path / "pred").rglob("*.lines.txt"):
        assert (tmp_path / "pred_c" / f.relative_to(tmp_path / "pred")).read_bytes() == f.read_bytes()
    # the list of the dataset works too (image paths only, no labels needed)
    args = p.parse_args(["predict", "--checkpoint", path, "--root", str(root), "--list", "list/val.txt",
                         "--out", str(tmp_path / "pred2"), "--no-progress", "--device", "cpu", "--limit", "2"])
    assert args.func(args) == 0
    assert sorted(x.name for x in Path(tmp_path / "pred2").rglob("*.lines.txt")) == sorted(
        Path(f.image_path).with_suffix(".lines.txt").name for f in frames[:2])


def test_predict_threads_follow_the_load(culane, checkpoint, tmp_path, monkeypatch, capsys):
    """--threads unset: the cores the load leaves free (lanebench.threads, as demo and train); --threads N wins."""
    import os

    from lanebench.cli import main

    root, _ = culane
    path, index = checkpoint
    before = torch.get_num_threads()
    monkeypatch.setattr(os, "cpu_count", lambda: 4)
    monkeypatch.setattr(os, "getloadavg", lambda: (1.2, 0.0, 0.0))
    argv = ["predict", "--checkpoint", path, "--root", str(root), "--index", str(index), "--out",
            str(tmp_path / "p"), "--limit", "2", "--no-progress", "--device", "cpu"]
    try:
        assert main(argv) == 0
        assert torch.get_num_threads() == 3
        assert "lanebench predict: 3 torch threads (the cores the load leaves free (load 1.2 on 4 cores)" in \
            capsys.readouterr().err
        assert main([*argv, "--threads", "1"]) == 0
        assert torch.get_num_threads() == 1 and "chosen with --threads" in capsys.readouterr().err
    finally:
        torch.set_num_threads(before)


def test_predict_starts_its_workers_with_worker_init(monkeypatch):
    """predict's DataLoader passes data.worker_init (freed memory kept for reuse in each worker)."""
    import types

    import torch.utils.data

    from lanebench.baselines.laneaf.data import worker_init

    class Built(Exception):
        pass

    def recording(*args, **kwargs):
        raise Built(kwargs.get("worker_init_fn"))

    monkeypatch.setattr(torch.utils.data, "DataLoader", recording)
    with pytest.raises(Built) as built:
        predict(types.SimpleNamespace(device=torch.device("cpu")), [], [], None, workers=2, progress=False)
    assert built.value.args[0] is worker_init
