"""``lanebench info``: what an annotation index holds."""

from __future__ import annotations

import argparse


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``info``."""
    p = sub.add_parser(
        "info",
        help="summarise an annotation index (frames, lanes, points, image sizes, drops)",
        description="Print frames, lanes per frame, points per lane, image sizes, splits, categories and what "
        "the converter dropped because the official tool drops it.",
    )
    p.add_argument("index", help="annotation index (.jsonl) written by 'lanebench convert'")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Print the summary."""
    from lanebench.index import iter_index, read_header
    from lanebench.stats import summarize

    header = read_header(args.index)
    print(f"index:             {args.index}")
    print(f"dataset:           {header.dataset} (converter v{header.converter_version}, "
          f"split {header.split or '-'}, source {header.source_root or '-'})")
    print(summarize(iter_index(args.index)).format())
    return 0
