"""``lanebench train`` validates through ``lanebench.torch_metric.LaneMetric``, and its numbers are those of one
offline ``lanebench.evaluate`` call on the same predictions."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("torchmetrics")

import lanebench  # noqa: E402
from lanebench.baselines.laneaf.config import TrainConfig, apply_overrides, parse_overrides  # noqa: E402
from lanebench.baselines.laneaf.trainer import train  # noqa: E402
from lanebench.torch_metric import LaneMetric  # noqa: E402


@pytest.fixture(scope="module")
def synth(tmp_path_factory) -> Path:
    from lanebench.converters import get_converter
    from lanebench.index import IndexHeader, write_index
    from lanebench.synth import generate

    root = tmp_path_factory.mktemp("synth_val")
    generate("culane", root, frames=None, seed=4, splits={"train": 8, "val": 6})
    conv = get_converter("culane")
    for split in ("train", "val"):
        frames = list(conv.read_dataset(root, split=split))
        write_index(root / f"{split}.jsonl", IndexHeader("culane", split, conv.VERSION, str(root)), frames)
    return root


def test_validation_uses_the_metric_and_equals_one_offline_call(synth, tmp_path, monkeypatch):
    from lanebench.baselines.laneaf.data import FrameDataset
    from lanebench.baselines.laneaf.inference import Predictor, predict
    from lanebench.index import iter_index

    words = ["--data.root", str(synth), "--train_index", str(synth / "train.jsonl"),
             "--val_index", str(synth / "val.jsonl"), "--geometry_options", "{input_scale = 0.125}",
             "--augment", "false", "--model.name", "enet-small", "--model.options", "{width = 0.25}",
             "--epochs", "1", "--batch_size", "4", "--max_steps_per_epoch", "2", "--workers", "0",
             "--val_every", "1", "--min_rows", "2", "--fg_thresh", "1", "--lr", "1e-2", "--out_dir",
             str(tmp_path / "run"), "--threads", "1", "--deterministic", "true", "--progress", "false", "--seed", "3"]
    cfg = apply_overrides(TrainConfig(), parse_overrides(words))
    updates = []
    real = LaneMetric.update

    def counting(self, preds, targets, indexes=None):
        updates.append(len(list(targets)))
        return real(self, preds, targets, indexes)

    monkeypatch.setattr(LaneMetric, "update", counting)
    made = []
    real_init = LaneMetric.__init__

    def recording(self, benchmark, **params):
        made.append(params)
        real_init(self, benchmark, **params)

    monkeypatch.setattr(LaneMetric, "__init__", recording)
    result = train(cfg)
    frames = list(iter_index(synth / "val.jsonl"))
    assert sum(updates) == len(frames) and len(updates) == 2  # two batches of the 6 validation frames
    # the canvas is the validation frames' own size (own data exported at another size is not cut to 590 x 1640)
    assert made and all(p["image_size"] == frames[0].image_size for p in made)
    (val,) = [json.loads(line) for line in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()
              if json.loads(line).get("event") == "val"]
    # offline: the same weights (the checkpoint written after this validation), the same decoder settings
    pred = Predictor.from_checkpoint(result.last_checkpoint, fg_thresh=1, min_rows=2)
    preds, _ = predict(pred, FrameDataset(frames, synth, pred.geometry), frames, None, progress=False)
    offline = lanebench.evaluate("culane", frames, preds, iou_thresholds=(0.5,)).get("total", 0.5)
    assert (val["tp"], val["fp"], val["fn"]) == (offline.tp, offline.fp, offline.fn)
    assert val["frames"] == len(frames)
    assert offline.tp + offline.fp > 0, "no predicted lane: the comparison would say little"
