"""``lanebench synth``: write a synthetic dataset in a benchmark's native layout."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from lanebench.benchmarks import benchmark_names


def parse_splits(text: str) -> list[str] | dict[str, int]:
    """``--splits`` value: ``train,val`` (names) or ``train=60,test=20`` (frames per split).

    >>> parse_splits("train,test")
    ['train', 'test']
    >>> parse_splits("train=60, test=20")
    {'train': 60, 'test': 20}
    >>> parse_splits("train=6,test")
    Traceback (most recent call last):
    ...
    argparse.ArgumentTypeError: give every split a size (train=60,test=20) or none (train,test), not a mix
    """
    parts = [p.strip() for p in text.split(",") if p.strip()]
    if not parts:
        raise argparse.ArgumentTypeError("no split named")
    sized = ["=" in p for p in parts]
    if any(sized) and not all(sized):
        raise argparse.ArgumentTypeError("give every split a size (train=60,test=20) or none (train,test), not a mix")
    if not any(sized):
        return parts
    out: dict[str, int] = {}
    for p in parts:
        name, _, n = p.partition("=")
        try:
            out[name.strip()] = int(n)
        except ValueError:
            raise argparse.ArgumentTypeError(f"split size {n!r} of {name.strip()!r} is not an integer") from None
        if out[name.strip()] < 0:
            raise argparse.ArgumentTypeError(f"split size of {name.strip()!r} must be >= 0")
    return out


def _frames(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {n}")
    return n


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``synth``."""
    p = sub.add_parser(
        "synth",
        help="write a synthetic dataset (road images + labels) in a benchmark's native layout",
        description="Render road scenes (perspective lanes, curves, dashed and solid paint, 2-6 lane lines, "
        "vehicles, night, shadows, glare, arrows, crossroads) and write images and labels exactly as TuSimple, "
        "CULane or LLAMAS lay them out, so that 'lanebench convert', the evaluators and LaneAF read them like "
        "the real data. Nothing is downloaded; the same seed writes the same bytes.",
    )
    p.add_argument("dataset", choices=sorted(benchmark_names("synth")), help="native layout to write")
    p.add_argument("out", help="dataset root to create (must be empty or absent unless --force)")
    p.add_argument("--frames", type=_frames, default=None,
                   help="total number of frames, shared among the splits (default 60/20/20 %% train/val/test); "
                   "required unless --splits gives sizes")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--splits", type=parse_splits, default=None,
                   help="splits to write: names ('train,test') sharing --frames, or sizes ('train=60,val=20,"
                   "test=20'); LLAMAS names its validation split 'valid' ('val' is accepted)")
    p.add_argument("--jpeg-quality", type=int, default=90, choices=range(50, 101), metavar="{50..100}",
                   help="JPEG quality of TuSimple and CULane images (default 90)")
    p.add_argument("--force", action="store_true",
                   help="write into a folder that is not empty (same-named files are replaced)")
    p.add_argument("--no-progress", action="store_true", help="do not show a progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Generate the dataset and print what was written."""
    from lanebench.synth import generate

    if args.frames is None and not isinstance(args.splits, dict):
        print("lanebench synth: error: give --frames N, or sizes in --splits (train=60,test=20)", file=sys.stderr)
        return 2
    if isinstance(args.splits, dict) and sum(args.splits.values()) < 1:
        print("lanebench synth: error: the --splits sizes add up to 0 frames; give at least one", file=sys.stderr)
        return 2
    out = Path(args.out)
    if not args.force and out.is_dir() and any(out.iterdir()):
        print(f"lanebench synth: error: {out} is not empty; choose an empty or new folder, or pass --force to write "
              "into it (files of the same name are replaced, others are left alone)", file=sys.stderr)
        return 1
    try:
        summary = generate(args.dataset, args.out, frames=args.frames, seed=args.seed, splits=args.splits,
                           jpeg_quality=args.jpeg_quality, overwrite=args.force,
                           progress=False if args.no_progress else None)
    except (ValueError, FileExistsError) as exc:
        print(f"lanebench synth: error: {exc}", file=sys.stderr)
        return 1
    print(summary.format())
    return 0
