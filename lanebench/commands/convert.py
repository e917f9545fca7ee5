"""``lanebench convert``: native labels -> annotation index."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from lanebench.converters import CONVERTERS

# Split names each converter accepts (kept here, not imported, so that --help stays cheap; a test checks them
# against each converter's SPLITS).
_SPLITS = {
    "culane": ("train", "val", "test"),
    "llamas": ("train", "valid", "test"),
    "tusimple": ("train", "val", "test", "test_tasks"),
}


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``convert``."""
    p = sub.add_parser(
        "convert",
        help="convert a benchmark's native labels into a lanebench annotation index",
        description="Read a dataset in its native layout (TuSimple label JSON lines, CULane list + .lines.txt, "
        "LLAMAS label JSON) and write one annotation index (JSON Lines, see docs/index-format.md).",
    )
    p.add_argument("dataset", choices=sorted(CONVERTERS), help="benchmark format of the source")
    p.add_argument("--root", required=True, help="dataset root folder (the paths in the labels are relative to it)")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--list", dest="list_path", help="a list or label file to read (CULane list/*.txt, a TuSimple "
                   "label JSON, a LLAMAS list); relative paths are taken from --root")
    g.add_argument("--split", help="a named split of the dataset: " + "; ".join(
        f"{name}: {', '.join(splits)}" for name, splits in _SPLITS.items()))
    p.add_argument("--out", required=True, help="index file to write (.jsonl)")
    p.add_argument("--on-error", choices=("raise", "skip"), default="raise",
                   help="on a malformed frame: stop with an error naming file and line (default), or skip the "
                   "frame and report what was skipped at the end")
    p.add_argument("--no-progress", action="store_true", help="do not show a progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Convert and report how many frames were written (and skipped)."""
    from tqdm import tqdm

    from lanebench.converters import get_converter
    from lanebench.errors import SkipLog
    from lanebench.index import IndexHeader, write_index

    conv = get_converter(args.dataset)
    log = SkipLog()
    frames = conv.read_dataset(args.root, list_path=args.list_path, split=args.split,
                               on_error=args.on_error, log=log)
    frames = tqdm(frames, desc=f"convert {args.dataset}", unit="frame", disable=args.no_progress or None,
                  file=sys.stderr)
    split = args.split
    # An absolute root, so that 'cache build' and 'show' find the images from any working directory.
    header = IndexHeader(args.dataset, split, conv.VERSION, str(Path(args.root).resolve()))
    n = write_index(args.out, header, frames)
    print(f"wrote {n} frames to {args.out}")
    if log.count or args.on_error == "skip":
        print(log.summary())
        for err in log.errors[:20]:
            print(f"  {err}")
        if log.count > 20:
            print(f"  ... and {log.count - 20} more")
    return 0
