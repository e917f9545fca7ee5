"""LaneAF training: config, a short run that learns, exact resume, DDP on CPU (gloo, 2 processes)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")

from lanebench.baselines.laneaf.config import (  # noqa: E402
    TrainConfig,
    apply_overrides,
    load_config,
    parse_overrides,
    resolve_geometry,
)
from lanebench.baselines.laneaf.trainer import TrainResult, launch, model_digest, read_metrics, train  # noqa: E402

CONFIGS = Path(__file__).resolve().parents[1] / "baselines" / "laneaf" / "configs"


# ------------------------------------------------------------------------------------------------ config
def test_defaults_are_the_papers():
    c = TrainConfig()
    assert (c.optim.lr, c.optim.weight_decay, c.optim.lr_step, c.optim.lr_gamma) == (1e-4, 1e-3, 10, 0.2)
    assert (c.optim.epochs, c.optim.batch_size, c.optim.loss_type, c.run.seed) == (40, 8, "wbce", 1)
    assert (c.data.scale_range, c.data.flip_p, c.data.rotation_deg, c.data.rotation_p) == ((0.5, 0.6), 0.5, 1.0,
                                                                                          0.5)
    assert (c.eval.fg_thresh, c.eval.err_thresh, c.model.name) == (128, 5.0, "dla34")


@pytest.mark.parametrize("name, dataset, size", [("culane_dla34", "culane", (288, 832)),
                                                 ("tusimple_dla34", "tusimple", (352, 640)),
                                                 ("llamas_dla34", "llamas", (352, 640)),
                                                 ("synth_small", "culane", (88, 416))])
def test_shipped_configs_load(name, dataset, size):
    cfg = load_config(CONFIGS / f"{name}.toml")
    assert cfg.data.dataset == dataset and resolve_geometry(cfg.data).input_size == size
    if name.endswith("dla34"):
        assert cfg.model.name == "dla34" and cfg.optim == TrainConfig().optim


def test_overrides_every_spelling():
    words = ["--set", "optim.lr=3e-4", "--epochs", "2", "--data.augment=false", "--scale-range", "0.25,0.3",
             "--model.options", '{"width": 0.25}', "--set", "geometry_options={input_scale = 0.25}"]
    cfg = apply_overrides(TrainConfig(), parse_overrides(words))
    assert (cfg.optim.lr, cfg.optim.epochs, cfg.data.augment, cfg.data.scale_range) == (3e-4, 2, False, (0.25, 0.3))
    assert cfg.model.options == {"width": 0.25} and cfg.data.geometry_options == {"input_scale": 0.25}
    assert TrainConfig().optim.lr == 1e-4  # the input config is not modified


@pytest.mark.parametrize("override, message", [
    ("lrr=1", r"unknown config key 'lrr'; did you mean lr"),
    ("epochs=0", r"optim.epochs must be >= 1"),
    ("epochs=two", r"optim.epochs: expected int"),
    ("augment=maybe", r"data.augment: expected bool"),
    ("scale_range=0.5", r"expected 2 values"),
    ("loss_type=l2", r"optim.loss_type must be one of"),
    ("device=tpu", r"run.device must be"),
])
def test_bad_overrides_name_the_key(override, message):
    with pytest.raises(ValueError, match=message):
        apply_overrides(TrainConfig(), [override])


def test_config_files_toml_and_json(tmp_path):
    (tmp_path / "a.toml").write_text('[optim]\nlr = 0.01\n[run]\nseed = 3\n', encoding="utf-8")
    (tmp_path / "b.json").write_text(json.dumps({"optim": {"epochs": 3}, "batch_size": 2}), encoding="utf-8")
    a = load_config(tmp_path / "a.toml", ["seed=4"])
    b = load_config(tmp_path / "b.json")
    assert (a.optim.lr, a.run.seed, b.optim.epochs, b.optim.batch_size) == (0.01, 4, 3, 2)
    assert TrainConfig.from_dict(a.to_dict()).to_dict() == a.to_dict()
    (tmp_path / "c.toml").write_text('[optim]\nlearning_rate = 0.1\n', encoding="utf-8")
    with pytest.raises(ValueError, match=r"c.toml: unknown config key 'optim.learning_rate'"):
        load_config(tmp_path / "c.toml")
    (tmp_path / "d.toml").write_text('[optim\n', encoding="utf-8")
    with pytest.raises(ValueError, match="not valid TOML"):
        load_config(tmp_path / "d.toml")


def test_custom_geometry_from_options():
    cfg = apply_overrides(TrainConfig(), ["geometry_options={input_scale = 0.125}"])
    g = resolve_geometry(cfg.data)
    assert g.input_size == (72, 208) and g.output_size == (18, 52) and g.crop_top == 14
    with pytest.raises(ValueError, match="geometry_options"):
        resolve_geometry(apply_overrides(TrainConfig(), ["geometry_options={nope = 1}"]).data)


def test_train_command_prints_the_resolved_config(capsys):
    from lanebench.commands import train as train_cmd

    p = argparse.ArgumentParser()
    train_cmd.add_parser(p.add_subparsers())
    args = p.parse_args(["train", str(CONFIGS / "culane_dla34.toml"), "--lr", "3e-4", "--print-config",
                         "--set", "run.seed=7"])
    assert args.func(args) == 0
    cfg = json.loads(capsys.readouterr().out)
    assert cfg["optim"]["lr"] == 3e-4 and cfg["run"]["seed"] == 7 and cfg["model"]["name"] == "dla34"
    args = p.parse_args(["train", "defaults", "--nope", "1"])
    assert args.func(args) == 2
    assert "unknown config key 'nope'" in capsys.readouterr().err


# ------------------------------------------------------------------------------------------------ runs
@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    """A tiny synthetic CULane set with its train / val indexes."""
    from lanebench.converters import get_converter
    from lanebench.index import IndexHeader, write_index
    from lanebench.synth import generate

    root = tmp_path_factory.mktemp("synth_train")
    generate("culane", root, frames=None, seed=11, splits={"train": 24, "val": 8})
    conv = get_converter("culane")
    for split in ("train", "val"):
        frames = list(conv.read_dataset(root, split=split))
        write_index(root / f"{split}.jsonl", IndexHeader("culane", split, conv.VERSION, str(root)), frames)
    return root


def _tiny(synth: Path, out: Path, *extra: str) -> TrainConfig:
    """A seconds-long config: 1/8-scale geometry (208x72 input), a quarter-width ENet, two steps an epoch."""
    words = ["--data.root", str(synth), "--train_index", str(synth / "train.jsonl"),
             "--val_index", str(synth / "val.jsonl"), "--geometry_options", "{input_scale = 0.125}",
             "--scale_range", "0.125,0.15", "--model.name", "enet-small", "--model.options", "{width = 0.25}",
             "--epochs", "2", "--batch_size", "2", "--max_steps_per_epoch", "2", "--workers", "0",
             "--val_max_frames", "2", "--min_rows", "5", "--lr", "1e-3", "--out_dir", str(out), "--threads", "1",
             "--deterministic", "true", "--progress", "false", "--log_every", "1", "--seed", "5", *extra]
    return apply_overrides(TrainConfig(), parse_overrides(words))


class _Crash(RuntimeError):
    pass


def _crash_after_first_epoch(trainer, epoch, record):
    if epoch == 1:
        raise _Crash("killed after epoch 1")


def _without_times(records):
    return [{k: v for k, v in r.items() if k != "time_s"} for r in records]


def test_resume_continues_exactly(synth, tmp_path):
    from lanebench.commands import train as train_cmd

    straight = train(_tiny(synth, tmp_path / "a"))
    cfg_b = _tiny(synth, tmp_path / "b")
    with pytest.raises(_Crash):
        train(cfg_b, callbacks=[_crash_after_first_epoch])
    first = TrainResult.from_run_dir(tmp_path / "b")
    assert first.epochs_done == 1 and first.step == 2
    with pytest.raises(ValueError, match="already holds a run"):  # no silent restart over a run
        train(cfg_b)
    # resume through the command line, as a user would after the crash
    p = argparse.ArgumentParser()
    train_cmd.add_parser(p.add_subparsers())
    (tmp_path / "b.json").write_text(json.dumps(cfg_b.to_dict()), encoding="utf-8")
    args = p.parse_args(["train", str(tmp_path / "b.json"), "--resume"])
    assert args.func(args) == 0
    resumed = TrainResult.from_run_dir(tmp_path / "b")

    a = torch.load(straight.last_checkpoint, weights_only=True)
    b = torch.load(resumed.last_checkpoint, weights_only=True)
    assert (a["epoch"], a["step"], b["epoch"], b["step"]) == (2, 4, 2, 4)
    assert list(a["model"]) == list(b["model"])
    for k in a["model"]:
        assert torch.equal(a["model"][k], b["model"][k]), k
    assert a["rank_digests"] == b["rank_digests"]
    for sa, sb in zip(a["optimizer"]["state"].values(), b["optimizer"]["state"].values(), strict=True):
        assert all(torch.equal(sa[n], sb[n]) for n in sa)
    assert a["scheduler"] == b["scheduler"] and a["best"] == b["best"]
    assert torch.equal(a["rng"][0]["torch"], b["rng"][0]["torch"])
    assert _without_times(read_metrics(tmp_path / "a" / "metrics.jsonl")) == \
        _without_times(read_metrics(tmp_path / "b" / "metrics.jsonl"))
    runs = json.loads((tmp_path / "b" / "run.json").read_text(encoding="utf-8"))
    assert runs[-1]["resumed_at_epoch"] == 1 and runs[0]["seed"] == 5
    assert json.loads((tmp_path / "a" / "config.json").read_text(encoding="utf-8")) == _tiny(synth, tmp_path / "a"
                                                                                            ).to_dict()


def test_ddp_two_processes_on_cpu_with_gloo(synth, tmp_path):
    cfg = _tiny(synth, tmp_path / "ddp", "--epochs", "1")
    result = launch(cfg, 2)
    ckpt = torch.load(result.last_checkpoint, weights_only=True)
    assert ckpt["world_size"] == 2 and ckpt["epoch"] == 1 and ckpt["step"] == 2
    assert len(ckpt["rank_digests"]) == 2 and ckpt["rank_digests"][0] == ckpt["rank_digests"][1]  # ranks agree
    assert not torch.equal(ckpt["rng"][0]["torch"], ckpt["rng"][1]["torch"])  # each rank's own RNG is kept
    from lanebench.baselines.laneaf.registry import build_model

    model = build_model("enet-small", width=0.25)
    model.load_state_dict(ckpt["model"])
    assert model_digest(model) == ckpt["rank_digests"][0]
    files = sorted(p.name for p in (tmp_path / "ddp" / "checkpoints").iterdir())
    assert files == ["best.pt", "last.pt"]  # written once, by rank 0, no temp files left
    events = [r["event"] for r in result.history]
    assert events.count("epoch") == 1 and events.count("val") == 1 and events.count("train") == 2


def _f1_of(checkpoint: str, synth: Path, split: str = "val") -> float:
    from lanebench.baselines.laneaf.data import FrameDataset
    from lanebench.baselines.laneaf.inference import Predictor, predict, score_frames
    from lanebench.index import iter_index

    pred = Predictor.from_checkpoint(checkpoint)
    frames = list(iter_index(synth / f"{split}.jsonl"))
    preds, _ = predict(pred, FrameDataset(frames, synth, pred.geometry), frames, None, progress=False)
    return score_frames("culane", frames, preds)["f1"]


#: Overrides that bound the CI run of synth_small.toml (benchmarks/bench_train_small.py runs it in full): 72 steps
#: of batch 4 from a cache, the learning-rate drop after 60 of them, without augmentation (it slows the first hundred
#: steps down), one thread, no validation.
CI_SMALL = ["--epochs", "12", "--lr_step", "10", "--batch_size", "4", "--augment", "false", "--val_every", "0",
            "--threads", "1", "--deterministic", "true"]


@pytest.mark.slow
def test_small_config_learns(synth, tmp_path):
    """The CI run of the small config: the loss falls and the decoded lanes score far above an untrained model."""
    from lanebench.cache.laneaf import build_laneaf_cache

    cfg = load_config(CONFIGS / "synth_small.toml", parse_overrides([
        "--data.root", str(synth), "--train_index", str(synth / "train.jsonl"),
        "--val_index", str(synth / "val.jsonl"), "--out_dir", str(tmp_path / "small"),
        "--progress", "false", "--log_every", "1", *CI_SMALL]))
    build_laneaf_cache(synth / "train.jsonl", tmp_path / "cache", geometry=resolve_geometry(cfg.data), root=synth,
                       workers=1, progress=False)
    cfg = apply_overrides(cfg, [f"train_cache={tmp_path / 'cache'}"])
    untrained = apply_overrides(cfg, ["epochs=1", "max_steps_per_epoch=1", "lr=1e-12",
                                      f"out_dir={tmp_path / 'untrained'}"])
    f1_untrained = _f1_of(train(untrained).last_checkpoint, synth)

    result = train(cfg)
    losses = [r["loss"] for r in result.history if r["event"] == "train"]
    assert len(losses) == 72
    first, last = sum(losses[:16]) / 16, sum(losses[-16:]) / 16
    assert last < 0.7 * first, (first, last)
    f1 = _f1_of(result.last_checkpoint, synth)
    assert f1 > f1_untrained + 0.3, (f1, f1_untrained)  # 0.50 vs 0.0 here (CULane evaluator, 8 frames)


# ------------------------------------------------------------------------------------------------ reproducibility
def _state_dicts_equal(a: dict, b: dict) -> list[str]:
    """Names of the state-dict tensors that differ in dtype, shape or any bit (empty: bit-identical)."""
    assert list(a) == list(b)
    return [k for k in a if a[k].dtype != b[k].dtype or a[k].shape != b[k].shape
            or not torch.equal(a[k].view(-1).view(torch.uint8) if a[k].numel() else a[k],
                               b[k].view(-1).view(torch.uint8) if b[k].numel() else b[k])]


def test_training_twice_gives_bit_identical_weights_and_scores(synth, tmp_path):
    """The promise of issue 18: the same config and seed train to the same bits and the same F1 (CPU, 2 threads,
    augmentation on, validation every epoch); a different seed does not."""
    runs = [train(_tiny(synth, tmp_path / name, "--threads", "2", "--augment", "true", "--seed", seed, *extra))
            for name, seed, extra in (("a", "5", ()), ("b", "5", ()),
                                      ("c", "6", ("--epochs", "1", "--val_every", "0")))]
    ckpts = [torch.load(r.last_checkpoint, weights_only=True) for r in runs]
    assert _state_dicts_equal(ckpts[0]["model"], ckpts[1]["model"]) == []
    assert _state_dicts_equal(ckpts[0]["model"], ckpts[2]["model"]) != []  # the comparison can fail
    vals = [[r["f1"] for r in run.history if r["event"] == "val"] for run in runs]
    assert len(vals[0]) == 2 and vals[0] == vals[1]
    assert _f1_of(runs[0].last_checkpoint, synth) == _f1_of(runs[1].last_checkpoint, synth)
    assert _without_times(runs[0].history) == _without_times(runs[1].history)
    env = [json.loads((tmp_path / n / "run.json").read_text(encoding="utf-8")) for n in "ac"]
    for key in ("lanebench", "lanebench_commit", "torch", "numpy", "opencv", "threads", "seed", "config_sha256",
                "data_sha256"):
        assert key in env[0], key
    assert env[0]["threads"] == 2 and env[0]["seed"] == 5 and env[1]["seed"] == 6
    assert env[0]["config_sha256"] != env[1]["config_sha256"]  # the seed is part of the config
    assert env[0]["data_sha256"] == env[1]["data_sha256"] and set(env[0]["data_sha256"]) == {
        "data.train_index", "data.val_index"}
    assert ckpts[0]["environment"]["config_sha256"] == env[0]["config_sha256"]


def test_resume_under_another_environment_warns(synth, tmp_path, capsys):
    from lanebench.baselines.laneaf.trainer import compare_environments, config_digest, data_digest

    cfg = _tiny(synth, tmp_path / "r", "--threads", "1")
    with pytest.raises(_Crash):
        train(cfg, callbacks=[_crash_after_first_epoch])
    capsys.readouterr()
    train(cfg, resume=True)  # same environment: silent
    assert "different environment" not in capsys.readouterr().err
    cfg2 = _tiny(synth, tmp_path / "r2", "--threads", "1")
    with pytest.raises(_Crash):
        train(cfg2, callbacks=[_crash_after_first_epoch])
    capsys.readouterr()
    train(apply_overrides(cfg2, ["threads=2"]), resume=True)
    err = capsys.readouterr().err
    assert "warning: resuming under a different environment" in err and "threads: 1 -> 2" in err
    runs = json.loads((tmp_path / "r2" / "run.json").read_text(encoding="utf-8"))
    assert runs[-1]["environment_changes"] == ["threads: 1 -> 2"]

    # the hashes: paths and resume-free keys do not count, content and seeds do
    assert config_digest(cfg) == config_digest(apply_overrides(cfg, ["out_dir=elsewhere", "log_every=3", "threads=2"]))
    assert config_digest(cfg) != config_digest(apply_overrides(cfg, ["lr=2e-3"]))
    assert config_digest(cfg) != config_digest(apply_overrides(cfg, ["epochs=9"]))
    moved = tmp_path / "moved"
    moved.mkdir()
    lines = (synth / "train.jsonl").read_text(encoding="utf-8").splitlines(keepends=True)
    head = json.loads(lines[0])
    head["source_root"] = "/somewhere/else"
    (moved / "train.jsonl").write_text(json.dumps(head) + "\n" + "".join(lines[1:]), encoding="utf-8")
    (moved / "cut.jsonl").write_text(json.dumps(head) + "\n" + "".join(lines[1:-1]), encoding="utf-8")
    digest = data_digest(cfg)["data.train_index"]
    assert data_digest(apply_overrides(cfg, [f"train_index={moved / 'train.jsonl'}"]))["data.train_index"] == digest
    assert data_digest(apply_overrides(cfg, [f"train_index={moved / 'cut.jsonl'}"]))["data.train_index"] != digest
    assert compare_environments({"seed": 1, "torch": "2.1"}, {"seed": 1, "torch": "2.2"})[0] == \
        "torch: '2.1' -> '2.2'"


def test_cosine_schedule_warms_up_and_decays_per_step(synth, tmp_path):
    result = train(_tiny(synth, tmp_path / "cos", "--schedule", "cosine", "--warmup_steps", "2",
                         "--min_lr_ratio", "0.1", "--val_every", "0"))
    lrs = [r["lr"] for r in result.history if r["event"] == "train"]
    assert lrs == pytest.approx([5e-4, 1e-3, 1e-3, 1e-4])  # 2 warm-up steps, then cosine from 1 to 0.1 over 2
    with pytest.raises(ValueError, match="optim.schedule must be one of"):
        apply_overrides(TrainConfig(), ["schedule=linear"])


def test_pos_weight_is_the_papers_by_default_and_reaches_the_loss(synth, tmp_path):
    from lanebench.baselines.laneaf.losses import POS_WEIGHT

    assert TrainConfig().optim.pos_weight == POS_WEIGHT == 9.6
    losses = {}
    for w in (9.6, 20.0):
        result = train(_tiny(synth, tmp_path / f"w{w}", "--pos_weight", str(w), "--val_every", "0", "--epochs", "1",
                             "--max_steps_per_epoch", "1"))
        losses[w] = [r["loss"] for r in result.history if r["event"] == "train"]
    assert losses[20.0][0] > losses[9.6][0]  # same weights and batch: a heavier foreground term, a larger loss
    with pytest.raises(ValueError, match="optim.pos_weight must be > 0"):
        apply_overrides(TrainConfig(), ["pos_weight=0"])


def test_the_trainers_loaders_start_their_workers_with_worker_init(synth, tmp_path, monkeypatch):
    """Both DataLoaders of a run (training, validation) pass data.worker_init, which keeps freed memory for reuse
    in each worker (tests/test_data.py)."""
    from torch.utils.data import DataLoader

    from lanebench.baselines.laneaf import trainer as trainer_module
    from lanebench.baselines.laneaf.data import worker_init

    seen = []

    class Recording(DataLoader):
        def __init__(self, *args, **kwargs):
            seen.append(kwargs.get("worker_init_fn"))
            super().__init__(*args, **kwargs)

    monkeypatch.setattr(trainer_module, "DataLoader", Recording)
    train(_tiny(synth, tmp_path / "w", "--epochs", "1", "--max_steps_per_epoch", "1"))
    assert len(seen) == 2 and all(f is worker_init for f in seen), seen
