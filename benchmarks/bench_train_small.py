"""The full run of the small LaneAF config on a synthetic CULane set: loss curve and CULane F1 on its test split.

Run: ``.venv/bin/python benchmarks/bench_train_small.py [--seeds 3] [--train 400] [--out DIR] [key=value ...]``.

Steps: write a synthetic CULane dataset (``lanebench.synth``: train / val / test), convert it to annotation indexes,
build training caches with the config's geometry (``lanebench.cache.laneaf``), train
``baselines/laneaf/configs/synth_small.toml`` (ENet at half width, 416x88 input) with the caches, then decode the
test split with the best checkpoint and score it with the lanebench CULane evaluator (IoU 0.5, width 30), per
category too.  The data is made once; the training runs once per seed (``run.seed`` = 1..N, or the listed seeds).

Each run prints its epoch table, loss curve and per-category counts with the number of ground-truth lanes of each
category (a category of four lanes moves by 0.25 per lane: noise, not signal); the summary gives every seed's F1
and the mean +- sample std over the seeds.  The target is an F1 of at least ``--target`` (0.92) on the synthetic
test split for *every* seed; the script exits with status 1 when any seed misses it.  ``noline`` frames (worn
paint: faint and partly missing, lanes fully labelled) are the hard ones.

Measured on a clean clone at 99ddad7 (torch 2.13.0+cpu, 1 thread, the 2-core machine at load 0.5-1.9), the
defaults: seeds 1 / 2 / 3 -> F1 0.9530 / 0.9433 / 0.9431, ``0.9465 +- 0.0056``, each trained in 239-282 s; noline
(37 lanes) 0.8521 +- 0.0349, hlight (4 lanes) 0.52, curve (4 lanes) 0.92: "OK: every seed reaches F1 >= 0.92".
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

from _timing import load_average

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


def parse_seeds(text: str) -> list[int]:
    """``"3"`` -> seeds 1, 2, 3; ``"4,9"`` -> seeds 4 and 9."""
    if "," in text:
        return [int(t) for t in text.split(",") if t.strip()]
    n = int(text)
    if n < 1:
        raise argparse.ArgumentTypeError(f"--seeds must be >= 1, got {n}")
    return list(range(1, n + 1))


def loss_curve(hist: list[dict]) -> list[float]:
    """Mean training loss per tenth of the run."""
    steps = [r["loss"] for r in hist if r["event"] == "train"]
    k = max(len(steps) // 10, 1)
    return [sum(steps[i:i + k]) / len(steps[i:i + k]) for i in range(0, len(steps), k)]


def run_seed(cfg, seed: int, base: Path, data: Path) -> dict:
    """Train and test one seed; print its numbers; return ``{"f1", "groups": {name: (f1, lanes)}, ...}``."""
    from lanebench.baselines.laneaf.config import apply_overrides
    from lanebench.baselines.laneaf.data import CacheDataset
    from lanebench.baselines.laneaf.inference import Predictor, predict
    from lanebench.baselines.laneaf.trainer import train
    from lanebench.evaluators import culane
    from lanebench.index import iter_index

    cfg = apply_overrides(cfg, [f"run.seed={seed}", f"out_dir={base / f'run_seed{seed}'}"])
    print(f"\n=== seed {seed} ===")
    t0 = time.perf_counter()
    result = train(cfg)
    train_s = time.perf_counter() - t0
    hist = result.history
    print(f"{'epoch':>5s} {'steps':>6s} {'lr':>8s} {'train loss':>10s} {'seg':>7s} {'vaf':>7s} {'haf':>7s} "
          f"{'val loss':>8s} {'pixel F1':>8s} {'val F1':>7s} {'time s':>7s}")
    vals = {r["epoch"]: r for r in hist if r["event"] == "val"}
    for r in (r for r in hist if r["event"] == "epoch"):
        v = vals.get(r["epoch"], {})
        val_cols = (f"{v['val_loss']:>8.4f} {v['pixel_f1']:>8.4f} {v['f1']:>7.4f}" if v else
                    f"{'':>8s} {'':>8s} {'':>7s}")
        print(f"{r['epoch']:>5d} {r['steps']:>6d} {r['lr']:>8.1e} "
              f"{r['train_loss']:>10.4f} {r['train_seg']:>7.4f} {r['train_vaf']:>7.4f} {r['train_haf']:>7.4f} "
              f"{val_cols} {r['time_s']:>7.1f}")
    curve = loss_curve(hist)
    print("loss curve (mean per tenth of the run): " + " ".join(f"{c:.3f}" for c in curve))
    print(f"trained {result.epochs_done} epochs / {result.step} steps in {train_s:.1f} s "
          f"({train_s / max(result.step, 1):.3f} s/step); best val F1 {result.best_value} at epoch "
          f"{result.best_epoch}")

    ckpt = result.best_checkpoint or result.last_checkpoint
    predictor = Predictor.from_checkpoint(ckpt)
    frames = list(iter_index(data / "test.jsonl"))
    ds = CacheDataset(data / "cache_test", predictor.geometry)
    preds, report = predict(predictor, ds, frames, base / f"pred_seed{seed}", batch_size=8, progress=False)
    res = culane.evaluate(frames, preds, iou_thresholds=(0.5,))
    n_frames = {g: sum(1 for f in frames if f.attrs.get("category") == g) for g in res.counts}
    print(f"test split ({len(frames)} frames), checkpoint {Path(ckpt).name}: CULane evaluator, IoU 0.5, width 30")
    print(f"{'group':>8s} {'frames':>6s} {'lanes':>5s} {'tp':>5s} {'fp':>5s} {'fn':>5s} {'precision':>9s} "
          f"{'recall':>7s} {'F1':>7s}")
    groups = {}
    for group in res.counts:
        c = res.get(group, 0.5)
        lanes = c.tp + c.fn  # ground-truth lanes of the group
        frames_in = len(frames) if group == "total" else n_frames.get(group, 0)
        print(f"{group:>8s} {frames_in:>6d} {lanes:>5d} {c.tp:>5d} {c.fp:>5d} {c.fn:>5d} {c.precision:>9.4f} "
              f"{c.recall:>7.4f} {c.f1:>7.4f}")
        groups[group] = (c.f1, lanes, c.fp)
    print(report.format())
    f1 = res.f1("total", 0.5)
    print(f"seed {seed}: CULane F1 on the synthetic test split {f1:.4f}")
    return {"seed": seed, "f1": f1, "groups": groups, "train_s": train_s, "steps": result.step, "curve": curve,
            "best_epoch": result.best_epoch}


def _mean_std(values: list[float]) -> str:
    std = statistics.stdev(values) if len(values) > 1 else 0.0
    return f"{statistics.fmean(values):.4f} +- {std:.4f}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=parse_seeds, default=[1, 2, 3],
                        help="training seeds: a count N (seeds 1..N, default 3) or a list '4,9'")
    parser.add_argument("--target", type=float, default=0.92, help="F1 every seed must reach (default 0.92)")
    parser.add_argument("--train", type=int, default=400, help="synthetic training frames (default 400)")
    parser.add_argument("--val", type=int, default=50)
    parser.add_argument("--test", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0, help="seed of the synthetic data (the runs' are --seeds)")
    parser.add_argument("--out", help="keep data and runs here (default: a temporary folder)")
    parser.add_argument("--progress", action="store_true", help="show the trainer's progress bars")
    parser.add_argument("overrides", nargs="*", help="config overrides key=value (e.g. optim.epochs=4 run.threads=1)")
    args = parser.parse_args()

    import torch

    from lanebench.baselines.laneaf.config import load_config, resolve_geometry

    with tempfile.TemporaryDirectory() as tmpdir:
        base = Path(args.out) if args.out else Path(tmpdir)
        data = base / "data"
        cfg = load_config(CONFIG, [f"data.root={data}", f"train_index={data / 'train.jsonl'}",
                                   f"val_index={data / 'val.jsonl'}", f"train_cache={data / 'cache_train'}",
                                   f"val_cache={data / 'cache_val'}",
                                   f"progress={'true' if args.progress else 'false'}", *args.overrides])
        geometry = resolve_geometry(cfg.data)
        o = cfg.optim
        sched = (f"cosine, warm-up {o.warmup_steps} steps, to x{o.min_lr_ratio}" if o.schedule == "cosine" else
                 f"x{o.lr_gamma} every {o.lr_step} epochs")
        print(f"torch {torch.__version__}; config {CONFIG.name}: {cfg.model.name} {cfg.model.options or ''} at "
              f"{geometry.input_size[1]}x{geometry.input_size[0]} input, {o.epochs} epochs, batch {o.batch_size}, "
              f"lr {o.lr} ({sched}), threads {cfg.run.threads}; seeds {args.seeds}; load average at start "
              f"{load_average()}")
        times = prepare(data, args.train, args.val, args.test, args.seed, geometry)
        print(f"synthetic CULane {args.train}/{args.val}/{args.test} frames in {times['synth']:.1f} s, indexes + "
              f"caches in {times['cache']:.1f} s")
        from lanebench.baselines.laneaf.data import CacheDataset, foreground_ratio

        train_ds = CacheDataset(data / "cache_train", geometry)
        ratio = foreground_ratio(train_ds.reader[j]["instance"] for j in range(len(train_ds)))
        print(f"background pixels per lane pixel of the training targets: {ratio:.1f} (optim.pos_weight "
              f"{cfg.optim.pos_weight}; the paper's 9.6 is this ratio on the public datasets)")
        runs = [run_seed(cfg, s, base, data) for s in args.seeds]

    print(f"\n=== {len(runs)} seed(s), target F1 >= {args.target} for every seed ===")
    print(f"{'seed':>5s} {'F1':>7s} {'train s':>8s} {'steps':>6s} {'best ep':>7s}  loss curve")
    for r in runs:
        print(f"{r['seed']:>5d} {r['f1']:>7.4f} {r['train_s']:>8.1f} {r['steps']:>6d} {r['best_epoch']!s:>7s}  "
              + " ".join(f"{c:.3f}" for c in r["curve"]))
    print(f"{'group':>8s} {'lanes':>5s}  F1 mean +- std over seeds (per seed)")
    for group in runs[0]["groups"]:
        lanes = runs[0]["groups"][group][1]
        if not lanes:  # CULane's cross: no ground-truth lanes, only false positives are counted
            fps = [r["groups"][group][2] for r in runs]
            print(f"{group:>8s} {lanes:>5d}  no lanes, false positives per seed: {' '.join(map(str, fps))}")
            continue
        f1s = [r["groups"][group][0] for r in runs]
        print(f"{group:>8s} {lanes:>5d}  {_mean_std(f1s)}  ({' '.join(f'{v:.4f}' for v in f1s)})")
    f1s = [r["f1"] for r in runs]
    missed = [r["seed"] for r in runs if r["f1"] < args.target]
    print(f"CULane F1 on the synthetic test split: {_mean_std(f1s)} over seeds {args.seeds}; "
          f"load average at end {load_average()}")
    if missed:
        print(f"FAILED: seed(s) {missed} below the target F1 {args.target}", file=sys.stderr)
        return 1
    print(f"OK: every seed reaches F1 >= {args.target}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
