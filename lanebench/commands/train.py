"""``lanebench train``: train the LaneAF baseline from a config file, with per-key overrides and exact resume."""

from __future__ import annotations

import argparse
import json
import os
import sys

from lanebench.commands._args import positive_int


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``train``."""
    p = sub.add_parser(
        "train",
        help="train the LaneAF baseline (CPU, one GPU, or torchrun / DDP)",
        description="Train a LaneAF model from a TOML or JSON config (defaults: the paper's Adam 1e-4, weight decay "
        "1e-3, StepLR x0.2 every 10 epochs, 40 epochs, batch 8). CONFIG is a file or the name of a shipped config "
        "(--list-configs lists them: synth_small, culane_dla34, ...). "
        "Any config key can be overridden after CONFIG as '--set optim.lr=3e-4', '--optim.lr 3e-4' or "
        "'--lr 3e-4' (a bare key when it is unique). For several GPUs or processes start it with "
        "'torchrun --nproc_per_node N -m lanebench train CONFIG', or use --nproc N on one machine.",
        epilog="Example: lanebench train synth_small --data.root /tmp/synth "
        "--epochs 4 --run.out_dir runs/small",
    )
    p.add_argument("config", nargs="?", help="config file (.toml or .json), the name of a shipped config "
                   "(synth_small, ...; see --list-configs), or 'defaults' for the built-in defaults")
    p.add_argument("--list-configs", action="store_true", help="list the shipped configs and exit")
    p.add_argument("--threads", type=positive_int, default=None,
                   help="CPU threads for torch per process (default: run.threads when the config sets it, else "
                   "the cores the machine's load leaves free, split over --nproc)")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in run.out_dir from its checkpoints/last.pt, exactly where it stopped")
    p.add_argument("--resume-from", metavar="CKPT", help="continue from this checkpoint file instead")
    p.add_argument("--nproc", type=int, default=1,
                   help="start this many local processes (DDP; gloo on CPU, nccl on CUDA) without torchrun")
    p.add_argument("--print-config", action="store_true", help="print the resolved config as JSON and exit")
    p.add_argument("overrides", nargs=argparse.REMAINDER, metavar="...",
                   help="config overrides: --set key=value, --key value or --key=value")
    p.set_defaults(func=run, help_text=p.format_help)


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
        elif w == "--list-configs":
            args.list_configs = True
        elif w in ("--resume-from", "--nproc", "--threads") or w.startswith(("--resume-from=", "--nproc=",
                                                                              "--threads=")):
            key, _, value = w.partition("=")
            if not value:
                if i + 1 >= len(words):
                    raise ValueError(f"{key} needs a value")
                i += 1
                value = words[i]
            if key == "--nproc":
                args.nproc = int(value)
            elif key == "--threads":
                args.threads = positive_int(value)
            else:
                args.resume_from = value
        else:
            rest.append(w)
        i += 1
    return rest


def run(args: argparse.Namespace) -> int:
    """Resolve the config, then train (or print it)."""
    from lanebench.baselines.laneaf.config import (
        apply_overrides,
        describe_config,
        load_config,
        parse_overrides,
        resolve_config,
        shipped_configs,
    )
    from lanebench.threads import choose_threads

    if any(w in ("-h", "--help") for w in args.overrides or []):  # after CONFIG, REMAINDER swallowed it
        print(args.help_text(), end="")
        return 0
    try:
        words = _split_own_options(list(args.overrides or []), args)
    except (ValueError, argparse.ArgumentTypeError) as exc:
        print(f"lanebench train: error: {exc}", file=sys.stderr)
        return 2
    if args.list_configs:
        for name, path in shipped_configs().items():
            print(f"{name:16s} {describe_config(path)}")
            print(f"{'':16s} {path}")
        return 0
    if args.config is None:
        print("lanebench train: error: give CONFIG (a config file or a shipped config's name; --list-configs "
              "lists them)", file=sys.stderr)
        return 2
    try:
        overrides = parse_overrides(words)
        cfg = load_config(None if args.config == "defaults" else resolve_config(args.config), overrides)
        if args.threads is not None or not cfg.run.threads:
            # one rule for demo, train and predict (lanebench.threads); written into the config, so run folder
            # and checkpoints record it and spawned or torchrun processes use it
            share = max(args.nproc, int(os.environ.get("LOCAL_WORLD_SIZE", "1")))
            threads, why = choose_threads(args.threads, share=share)
            cfg = apply_overrides(cfg, [f"run.threads={threads}"])
            if not args.print_config and os.environ.get("RANK", "0") == "0":
                print(f"lanebench train: {threads} torch thread{'s' if threads > 1 else ''} per process ({why})",
                      file=sys.stderr)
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
