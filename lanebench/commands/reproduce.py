"""``lanebench reproduce RECIPE``: predict -> evaluate -> compare with a published row.

The command only parses, calls :mod:`lanebench.app.reproduce` and prints.
"""

from __future__ import annotations

import argparse
import sys

from lanebench.commands._args import positive_int


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``reproduce``."""
    p = sub.add_parser(
        "reproduce",
        help="reproduce a paper's row: predict with a checkpoint, score exactly, compare cell by cell",
        description="Run a recipe: predict the recipe's frames with the checkpoint (an original LaneAF net_XXXX.pth "
        "or a lanebench checkpoint), score them with 'lanebench evaluate' as the recipe says, and print the "
        "published row beside the reproduced one (difference, tolerance, protocol fingerprint of both) and the "
        "latency (batch 1, synchronised, median and p90). Predictions are kept in --out: running again with the "
        "same checkpoint scores them without predicting. Exit status 0 when every cell is within tolerance and "
        "the protocols agree, 3 when not. The recipe format is documented in lanebench.app.reproduce.",
    )
    p.add_argument("recipe", nargs="?", help="a shipped recipe's name (--list) or a recipe file (.toml)")
    p.add_argument("--list", action="store_true", help="list the shipped recipes and exit")
    p.add_argument("--data", help="the dataset root (the recipe's lists and paths are relative to it)")
    p.add_argument("--checkpoint", help="an original LaneAF net_XXXX.pth or a lanebench checkpoint")
    p.add_argument("--out", help="where predictions and results go (default: reproduce-RECIPE)")
    p.add_argument("--device", default="auto", help="auto (default), cpu, cuda, cuda:N")
    p.add_argument("--amp", action="store_true", help="float16 autocast on CUDA")
    p.add_argument("--batch-size", type=positive_int, default=None, help="frames per forward pass (default: the "
                   "recipe's)")
    p.add_argument("--threads", type=positive_int, default=None,
                   help="CPU threads for torch (default: the cores the machine's load leaves free, at least 1)")
    p.add_argument("--warmup", type=_non_negative_int, default=5, help="latency: untimed iterations (default 5)")
    p.add_argument("--latency-runs", type=_non_negative_int, default=20,
                   help="latency: timed batch-1 iterations on the first frame (default 20; 0: no latency)")
    p.add_argument("--force-predict", action="store_true", help="predict again even if --out holds predictions "
                   "of this checkpoint and recipe")
    p.add_argument("--json", dest="json_path", metavar="FILE", help="also write the comparison as JSON to FILE "
                   "(it is always written to OUT/reproduce.json)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Reproduce, print the table; 0 when the row is reproduced, 3 when not."""
    from lanebench.app import reproduce as lib

    if args.list:
        for name, title in lib.list_recipes():
            print(f"{name:24s} {title}")
        return 0
    missing = [flag for flag, value in (("RECIPE", args.recipe), ("--data", args.data),
                                        ("--checkpoint", args.checkpoint)) if not value]
    if missing:
        print(f"{args.command_path}: error: {', '.join(missing)} required (lanebench reproduce --list shows the "
              "recipes)", file=sys.stderr)
        return 2
    recipe = lib.load_recipe(args.recipe)
    import torch

    from lanebench.baselines.laneaf.trainer import resolve_device
    from lanebench.threads import choose_threads

    threads, why = choose_threads(args.threads)
    torch.set_num_threads(threads)
    print(f"{args.command_path}: {threads} torch thread{'s' if threads > 1 else ''} ({why})", file=sys.stderr)
    result = lib.reproduce(recipe, args.data, args.checkpoint, args.out, device=resolve_device(args.device),
                           amp=args.amp, batch_size=args.batch_size, warmup=args.warmup,
                           latency_runs=args.latency_runs, force_predict=args.force_predict,
                           progress=not args.no_progress)
    for warning in result.warnings:  # the evaluator's (missing prediction files, ...), as evaluate prints them
        print(warning, file=sys.stderr)
    print(lib.format_reproduction(result))
    if args.json_path:
        import json

        from lanebench.outputs import open_output

        with open_output(args.json_path, "w", encoding="utf-8") as fh:
            json.dump(result.to_dict(), fh, indent=1, allow_nan=False, default=str)
            fh.write("\n")
    return result.exit_status
