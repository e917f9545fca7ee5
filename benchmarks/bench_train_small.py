"""The full run of the small LaneAF config on a synthetic CULane set: loss curve and CULane F1 on its test split.

Run: ``.venv/bin/python benchmarks/bench_train_small.py [--train 400] [--epochs N] [--out DIR] [--threads 2]``.

Steps: write a synthetic CULane dataset (``lanebench.synth``: train / val / test), convert it to annotation indexes,
build training caches with the config's geometry (``lanebench.cache.laneaf``), train
``baselines/laneaf/configs/synth_small.toml`` (ENet at half width, 416x88 input) with the caches, then decode the
test split with the best checkpoint and score it with the lanebench CULane evaluator (IoU 0.5, width 30), per
category too.  An F1 of 0.9 or more is expected on the synthetic test split; ``noline`` frames (worn paint: faint and
partly missing, lanes fully labelled) are the hard ones.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "baselines" / "laneaf" / "configs" / "synth_small.toml"


def prepare(data: Path, n_train: int, n_val: int, n_test: int, seed: int, geometry) -> dict[str, float]:
    from lanebench.cache.laneaf import build_laneaf_cache
    from lanebench.converters import get_converter
    from lanebench.index import IndexHeader, write_index
    from lanebench.synth import generate

    times: dict[str, float] = {}
    t = time.perf_counter()
    generate("culane", data, frames=None, seed=seed, splits={"train": n_train, "val": n_val, "test": n_test})
    times["synth"] = time.perf_counter() - t
    conv = get_converter("culane")
    t = time.perf_counter()
    for split in ("train", "val", "test"):
        frames = list(conv.read_dataset(data, split=split))
        write_index(data / f"{split}.jsonl", IndexHeader("culane", split, conv.VERSION, str(data)), frames)
        build_laneaf_cache(data / f"{split}.jsonl", data / f"cache_{split}", geometry=geometry, root=data,
                           workers=2, progress=False)
    times["cache"] = time.perf_counter() - t
    return times


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--train", type=int, default=400, help="synthetic training frames (default 400)")
    parser.add_argument("--val", type=int, default=50)
    parser.add_argument("--test", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0, help="seed of the synthetic data (the run's is the config's)")
    parser.add_argument("--out", help="keep data and run here (default: a temporary folder)")
    parser.add_argument("--progress", action="store_true", help="show the trainer's progress bars")
    parser.add_argument("overrides", nargs="*", help="config overrides key=value (e.g. optim.epochs=4 run.threads=1)")
    args = parser.parse_args()

    import torch

    from lanebench.baselines.laneaf.config import load_config, resolve_geometry
    from lanebench.baselines.laneaf.data import CacheDataset
    from lanebench.baselines.laneaf.inference import Predictor, predict
    from lanebench.baselines.laneaf.trainer import train
    from lanebench.evaluators import culane
    from lanebench.index import iter_index

    with tempfile.TemporaryDirectory() as tmpdir:
        base = Path(args.out) if args.out else Path(tmpdir)
        data, run = base / "data", base / "run"
        cfg = load_config(CONFIG, [f"data.root={data}", f"train_index={data / 'train.jsonl'}",
                                   f"val_index={data / 'val.jsonl'}", f"train_cache={data / 'cache_train'}",
                                   f"val_cache={data / 'cache_val'}", f"out_dir={run}",
                                   f"progress={'true' if args.progress else 'false'}", *args.overrides])
        geometry = resolve_geometry(cfg.data)
        print(f"torch {torch.__version__}; config {CONFIG.name}: {cfg.model.name} {cfg.model.options or ''} at "
              f"{geometry.input_size[1]}x{geometry.input_size[0]} input, {cfg.optim.epochs} epochs, batch "
              f"{cfg.optim.batch_size}, lr {cfg.optim.lr} (x{cfg.optim.lr_gamma} every {cfg.optim.lr_step}), "
              f"threads {cfg.run.threads}")
        times = prepare(data, args.train, args.val, args.test, args.seed, geometry)
        print(f"synthetic CULane {args.train}/{args.val}/{args.test} frames in {times['synth']:.1f} s, indexes + "
              f"caches in {times['cache']:.1f} s")

        t0 = time.perf_counter()
        result = train(cfg)
        train_s = time.perf_counter() - t0
        hist = result.history
        print()
        print(f"{'epoch':>5s} {'steps':>6s} {'lr':>8s} {'train loss':>10s} {'seg':>7s} {'vaf':>7s} {'haf':>7s} "
              f"{'val loss':>8s} {'pixel F1':>8s} {'val F1':>7s} {'time s':>7s}")
        vals = {r["epoch"]: r for r in hist if r["event"] == "val"}
        for r in (r for r in hist if r["event"] == "epoch"):
            v = vals.get(r["epoch"], {})
            val_cols = (f"{v['val_loss']:>8.4f} {v['pixel_f1']:>8.4f} {v['f1']:>7.4f}" if v else
                        f"{'':>8s} {'':>8s} {'':>7s}")
            print(f"{r['epoch']:>5d} {r['step'] if 'step' in r else r['steps']:>6d} {r['lr']:>8.1e} "
                  f"{r['train_loss']:>10.4f} {r['train_seg']:>7.4f} {r['train_vaf']:>7.4f} {r['train_haf']:>7.4f} "
                  f"{val_cols} {r['time_s']:>7.1f}")
        steps = [r for r in hist if r["event"] == "train"]
        if steps:
            k = max(len(steps) // 10, 1)
            curve = [sum(s["loss"] for s in steps[i:i + k]) / len(steps[i:i + k]) for i in range(0, len(steps), k)]
            print("loss curve (mean per tenth of the run): " + " ".join(f"{c:.3f}" for c in curve))
        print(f"trained {result.epochs_done} epochs / {result.step} steps in {train_s:.1f} s "
              f"({train_s / max(result.step, 1):.3f} s/step); best val F1 {result.best_value} at epoch "
              f"{result.best_epoch}")

        ckpt = result.best_checkpoint or result.last_checkpoint
        predictor = Predictor.from_checkpoint(ckpt)
        frames = list(iter_index(data / "test.jsonl"))
        ds = CacheDataset(data / "cache_test", predictor.geometry)
        preds, report = predict(predictor, ds, frames, base / "pred", batch_size=8, progress=False)
        res = culane.evaluate(frames, preds, iou_thresholds=(0.5,))
        print()
        print(f"test split ({len(frames)} frames), checkpoint {Path(ckpt).name}: CULane evaluator, IoU 0.5, width 30")
        print(f"{'group':>8s} {'tp':>5s} {'fp':>5s} {'fn':>5s} {'precision':>9s} {'recall':>7s} {'F1':>7s}")
        for group in res.counts:
            c = res.get(group, 0.5)
            print(f"{group:>8s} {c.tp:>5d} {c.fp:>5d} {c.fn:>5d} {c.precision:>9.4f} {c.recall:>7.4f} {c.f1:>7.4f}")
        print()
        print(report.format())
        f1 = res.f1("total", 0.5)
        print(f"\nCULane F1 on the synthetic test split: {f1:.4f} (expected >= 0.9)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
