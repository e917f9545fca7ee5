"""``lanebench convert``: native labels -> annotation index."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from lanebench.benchmarks import benchmark_names, specs
from lanebench.commands._args import positive_int


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``convert``."""
    p = sub.add_parser(
        "convert",
        help="convert a benchmark's native labels into a lanebench annotation index",
        description="Read a dataset in its native layout (" + ", ".join(
            f"{s.title}: {s.source_help}" if s.source_help else s.title for s in specs("converter"))
        + ") and write one annotation index (JSON Lines, see docs/index-format.md).",
    )
    p.add_argument("dataset", choices=sorted(benchmark_names("converter")), help="benchmark format of the source")
    p.add_argument("--root", required=True, help="dataset root folder (the paths in the labels are relative to it)")
    # required unless the converter reads a whole folder by default (SPLIT_OPTIONAL: labelme, CVAT, masks); run checks
    g = p.add_mutually_exclusive_group(required=False)
    g.add_argument("--list", dest="list_path", help="a list or label file to read (CULane list/*.txt, a TuSimple "
                   "label JSON, a LLAMAS list); relative paths are taken from --root")
    g.add_argument("--split", help="a named split of the dataset: " + "; ".join(
        f"{s.name}: {', '.join(s.splits)}" for s in specs("converter") if s.splits))
    p.add_argument("--out", required=True, help="index file to write (.jsonl)")
    p.add_argument("--on-error", choices=("raise", "skip"), default="raise",
                   help="on a malformed frame: stop with an error naming file and line (default), or skip the "
                   "frame and report what was skipped at the end")
    p.add_argument("--no-progress", action="store_true", help="do not show a progress bar")
    # Options of some annotation formats: a converter names those it takes in READ_OPTIONS (argparse dests).
    f = p.add_argument_group("options of some formats (lane masks, CurveLanes)")
    f.add_argument("--mask-dir", help="the folder of the PNG masks, relative to --root (default: --root)")
    f.add_argument("--instances", choices=("values", "connected"),
                   help="values (default): each lane has its own mask value; connected: a binary mask, each "
                   "8-connected component is a lane")
    f.add_argument("--min-rows", type=positive_int, help="instances covering fewer rows are not lanes (default 10)")
    f.add_argument("--smooth", type=positive_int, metavar="K",
                   help="moving average of x over K (odd) consecutive rows (default 1: none)")
    f.add_argument("--image-suffix", help="suffix of the image of a mask (default .jpg)")
    f.add_argument("--image-sizes", metavar="FILE", help="JSON {name: [width, height]} giving the image sizes "
                   "instead of reading them from the image headers (CurveLanes, whose images have three sizes)")
    p.set_defaults(func=run, convert_parser=p)


def run(args: argparse.Namespace) -> int:
    """Convert and report how many frames were written (and skipped)."""
    from tqdm import tqdm

    from lanebench.converters import get_converter
    from lanebench.errors import SkipLog
    from lanebench.index import IndexHeader, unique_frames, write_index

    conv = get_converter(args.dataset)
    if args.list_path is None and args.split is None and not getattr(conv, "SPLIT_OPTIONAL", False):
        args.convert_parser.error("one of the arguments --list --split is required")
    options = {}
    for name in ("mask_dir", "instances", "min_rows", "smooth", "image_suffix", "image_sizes"):
        if getattr(args, name) is not None:
            if name not in getattr(conv, "READ_OPTIONS", ()):
                raise ValueError(f"--{name.replace('_', '-')} is not an option of the {args.dataset} converter")
            options[name] = getattr(args, name)
    log = SkipLog()
    frames = conv.read_dataset(args.root, list_path=args.list_path, split=args.split,
                               on_error=args.on_error, log=log, **options)
    frames = unique_frames(frames, args.root, list_path=args.list_path, on_error=args.on_error, log=log)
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
