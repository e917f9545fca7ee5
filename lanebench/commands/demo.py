"""``lanebench demo``: the whole job on a synthetic CULane set, from an empty folder, with no downloads."""

from __future__ import annotations

import argparse
import sys

from lanebench.commands._args import positive_int

#: Default work folders (the quick run has its own: its options differ, so it could not reuse the full one's).
WORKDIR = "lanebench-demo"
QUICK_WORKDIR = "lanebench-demo-quick"


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``demo``."""
    p = sub.add_parser(
        "demo",
        help="the whole job end to end on a synthetic CULane set: data, cache, training, evaluation, table, "
        "pictures (no downloads)",
        description="Run lanebench's main job in one work folder, on data it makes itself: (1) write a synthetic "
        "dataset in the CULane layout (train, val and a test split covering the 9 CULane test categories), "
        "(2) convert its labels to annotation indexes, (3) build LaneAF training caches, (4) train a small LaneAF "
        "(ENet at half width, baselines/laneaf/configs/synth_small.toml) on the CPU, (5) predict the test lanes, "
        "(6) score them with the CULane evaluator (official C++ rules, each category and the total, F1 at IoU 0.5 "
        "and mF1 over 0.50:0.95), (7) print the paper-style CULane table and (8) draw pictures (the worst "
        "frames with lanes coloured by match; the predicted HAF/VAF fields, which need matplotlib: "
        "pip install 'lanebench[plot]'). The full run takes a few minutes (about 5 on 2 otherwise idle CPU cores) "
        "and gives a detector that finds most synthetic lanes; --quick runs every stage in well under a minute, "
        "without a useful detector. "
        "Running it again on the same --workdir reuses every finished stage (an interrupted training continues "
        "from its last checkpoint) when the options are the same; other --quick/--frames/--epochs/--seed "
        "values are refused unless --force, which deletes the earlier demo and starts over. A folder that is "
        "not empty and was not made by the demo is never written into.",
    )
    p.add_argument("--workdir", default=None,
                   help=f"work folder for everything the demo writes (default ./{WORKDIR}; ./{QUICK_WORKDIR} with "
                   "--quick, so that a quick run and a full run never share a folder)")
    p.add_argument("--quick", action="store_true",
                   help="a reduced run (72 frames, 4 training epochs) that checks every stage in well under a minute; "
                   "its detector finds only a few lanes")
    p.add_argument("--frames", type=positive_int, default=None,
                   help="synthetic frames in all (default 560, quick 72; at least 42): 20%% test (at least 18), "
                   "10%% val (at least 8), the rest train")
    p.add_argument("--epochs", type=positive_int, default=None,
                   help="training epochs (default: the training config's; quick 4)")
    p.add_argument("--seed", type=int, default=0, help="seed of the synthetic data and of the training (default 0)")
    p.add_argument("--workers", type=positive_int, default=1,
                   help="processes for the cache build and the evaluator (default 1)")
    p.add_argument("--threads", type=positive_int, default=None,
                   help="CPU threads for torch (default: the cores the machine's load leaves free, at least 1)")
    p.add_argument("--force", action="store_true",
                   help="delete the earlier demo in --workdir (whatever its options) and start over")
    p.add_argument("--no-progress", action="store_true", help="no progress bars (they are shown on a terminal)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the demo; a work folder that cannot take it, or bad options, end in one error line."""
    from lanebench.app.demo import DemoError, DemoPlan, run_demo

    try:
        plan = DemoPlan.make(quick=args.quick, frames=args.frames, epochs=args.epochs, seed=args.seed)
    except ValueError as exc:
        print(f"lanebench demo: error: {exc}", file=sys.stderr)
        return 2
    try:
        workdir = args.workdir or (QUICK_WORKDIR if args.quick else WORKDIR)
        run_demo(workdir, plan, workers=args.workers, threads=args.threads, force=args.force,
                 progress=False if args.no_progress else None, echo=lambda line: print(line, flush=True))
    except DemoError as exc:
        print(f"lanebench demo: error: {exc}", file=sys.stderr)
        return 1
    return 0
