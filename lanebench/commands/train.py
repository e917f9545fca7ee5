"""``lanebench train``: train the LaneAF baseline from a config file, with per-key overrides and exact resume."""

from __future__ import annotations

import argparse
import json
import os
import sys


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``train``."""
    p = sub.add_parser(
        "train",
        help="train the LaneAF baseline (CPU, one GPU, or torchrun / DDP)",
        description="Train a LaneAF model from a TOML or JSON config (defaults: the paper's Adam 1e-4, weight decay "
        "1e-3, StepLR x0.2 every 10 epochs, 40 epochs, batch 8; shipped configs in baselines/laneaf/configs/). "
        "Any config key can be overridden after CONFIG as '--set optim.lr=3e-4', '--optim.lr 3e-4' or "
        "'--lr 3e-4' (a bare key when it is unique). For several GPUs or processes start it with "
        "'torchrun --nproc_per_node N -m lanebench train CONFIG', or use --nproc N on one machine.",
        epilog="Example: lanebench train baselines/laneaf/configs/synth_small.toml --data.root /tmp/synth "
        "--epochs 4 --run.out_dir runs/small",
    )
    p.add_argument("config", help="config file (.toml or .json); 'defaults' for the built-in defaults")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in run.out_dir from its checkpoints/last.pt, exactly where it stopped")
    p.add_argument("--resume-from", metavar="CKPT", help="continue from this checkpoint file instead")
    p.add_argument("--nproc", type=int, default=1,
                   help="start this many local processes (DDP; gloo on CPU, nccl on CUDA) without torchrun")
    p.add_argument("--print-config", action="store_true", help="print the resolved config as JSON and exit")
    p.add_argument("overrides", nargs=argparse.REMAINDER, metavar="...",
                   help="config overrides: --set key=value, --key value or --key=value")
    p.set_defaults(func=run)


def _split_own_options(words: list[str], args: argparse.Namespace) -> list[str]:
    """Take this command's own options out of the override words (they may follow CONFIG)."""
    rest: list[str] = []
    i = 0
    while i < len(words):
        w = words[i]
        if w == "--resume":
            args.resume = True
        elif w == "--print-config":
            args.print_config = True
        elif w in ("--resume-from", "--nproc") or w.startswith(("--resume-from=", "--nproc=")):
            key, _, value = w.partition("=")
            if not value:
                if i + 1 >= len(words):
                    raise ValueError(f"{key} needs a value")
                i += 1
                value = words[i]
            if key == "--nproc":
                args.nproc = int(value)
            else:
                args.resume_from = value
        else:
            rest.append(w)
        i += 1
    return rest


def run(args: argparse.Namespace) -> int:
    """Resolve the config, then train (or print it)."""
    from lanebench.baselines.laneaf.config import load_config, parse_overrides

    try:
        words = _split_own_options(list(args.overrides or []), args)
        overrides = parse_overrides(words)
        cfg = load_config(None if args.config == "defaults" else args.config, overrides)
    except ValueError as exc:
        print(f"lanebench train: error: {exc}", file=sys.stderr)
        return 2
    if args.print_config:
        print(json.dumps(cfg.to_dict(), indent=2))
        return 0
    from lanebench.baselines.laneaf.trainer import launch, train

    resume = args.resume_from or bool(args.resume)
    try:
        if args.nproc > 1:
            if args.resume_from:
                print("lanebench train: error: --resume-from cannot be combined with --nproc (use --resume)",
                      file=sys.stderr)
                return 2
            result = launch(cfg, args.nproc, resume=bool(resume))
        else:
            result = train(cfg, resume=resume)
    except ValueError as exc:
        print(f"lanebench train: error: {exc}", file=sys.stderr)
        return 2
    if os.environ.get("RANK", "0") != "0":  # under torchrun every rank gets here; rank 0 reports
        return 0
    best = "n/a" if result.best_value is None else f"{result.best_value:.4f} (epoch {result.best_epoch})"
    print(f"trained {result.epochs_done} epochs, {result.step} steps; best validation F1 {best}")
    print(f"run folder: {result.out_dir}")
    return 0
