"""``lanebench export``: an annotation index -> a benchmark's native layout (TuSimple, CULane, LLAMAS, ...).

Dispatch goes through the benchmark registry: the target's converter module provides the hook
``export_dataset(frames, out_root, **options) -> ExportReport`` and names the options it takes in
``EXPORT_OPTIONS``; a format without the hook cannot be exported to.
"""

from __future__ import annotations

import argparse
import sys

from lanebench.benchmarks import benchmark_names
from lanebench.commands._args import positive_int

_IMAGE_MODES = ("none", "copy", "symlink")


def _row_step(text: str) -> int:
    """``--row-step``: an integer >= 0 (0: keep the lane's own points where the format allows it)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {value}")
    return value


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``export``."""
    p = sub.add_parser(
        "export",
        help="write an annotation index in a benchmark's native layout (your own data as TuSimple, CULane, ...)",
        description="Write the frames of an annotation index (from any converter: labelme, CVAT, masks or a "
        "benchmark) in a benchmark's native layout, so that tools written for that benchmark read them. Lanes are "
        "resampled at fixed rows (never extrapolated); lanes that become too short, or that the benchmark has no "
        "slot for, are left out and listed.",
    )
    p.add_argument("index", help="annotation index (.jsonl) written by 'lanebench convert'")
    p.add_argument("--to", required=True, dest="target", choices=benchmark_names("converter"), metavar="FORMAT",
                   help="layout to write: " + ", ".join(benchmark_names("converter"))
                   + " (those whose converter has an export)")
    p.add_argument("out", help="output folder (created)")
    p.add_argument("--row-step", type=_row_step, default=None, metavar="N",
                   help="rows between resampled points (default 10, the benchmarks' spacing); TuSimple: the "
                   "h_samples step (a frame read from TuSimple keeps its own h_samples unless this is given); "
                   "CULane: 0 keeps each lane's own points (turned bottom-up)")
    p.add_argument("--min-points", type=positive_int, default=None, metavar="N",
                   help="lanes left with fewer points after resampling are left out and listed (default 2)")
    p.add_argument("--no-masks", dest="masks", action="store_false", default=None,
                   help="CULane: do not write the laneseg_label_w16 instance masks")
    p.add_argument("--images", choices=_IMAGE_MODES, default="none",
                   help="also place the images in the layout, copied or as symbolic links, from --root (default: "
                   "none, only labels are written)")
    p.add_argument("--root", help="where the images are (default: the index header's source_root)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Export and print the report (what was written, what was left out and why)."""
    from lanebench.benchmarks import get_benchmark, module_of
    from lanebench.export import place_images
    from lanebench.index import iter_index, read_header

    spec = get_benchmark(args.target, "converter")
    module = module_of(args.target, "converter")
    export = getattr(module, "export_dataset", None)
    if export is None:
        exportable = [n for n in benchmark_names("converter")
                      if hasattr(module_of(n, "converter"), "export_dataset")]
        raise ValueError(f"{spec.title} has no export; choose one of: {', '.join(exportable)}")
    accepted = tuple(getattr(module, "EXPORT_OPTIONS", ()))
    options = {}
    for name in ("row_step", "min_points", "masks"):
        value = getattr(args, name)
        if value is None:
            continue
        if name not in accepted:
            flag = "--no-masks" if name == "masks" else "--" + name.replace("_", "-")
            raise ValueError(f"{flag} is not an option of the {spec.title} export")
        options[name] = value
    header = read_header(args.index)
    report = export(iter_index(args.index), args.out, **options)
    if args.images != "none":
        root = args.root or header.source_root
        if not root:
            raise ValueError("the index header has no source_root: give --root, the folder of the images")
        report.images = place_images(iter_index(args.index), root, args.out, mode=args.images,
                                     names=report.image_names)
    print(report.format())
    sys.stdout.flush()
    return 0
