"""``lanebench predict``: run a LaneAF checkpoint over a dataset and write the benchmark's native predictions."""

from __future__ import annotations

import argparse
import json
import sys

from lanebench.benchmarks import benchmark_names
from lanebench.commands._args import positive_int


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``predict``."""
    p = sub.add_parser(
        "predict",
        help="run a LaneAF checkpoint and write native prediction files (scored by 'lanebench evaluate')",
        description="Batched forward pass, the LaneAF decoder and the benchmark writer, as the original "
        "infer_*.py: CULane .lines.txt files (OUT/<image stem>.lines.txt), a TuSimple prediction JSON (OUT, or "
        "OUT/predictions.json for a folder), LLAMAS .lines.txt files (OUT/<sequence>/<timestamp>.lines.txt). "
        "Prints FPS and per-stage latency measured with device synchronisation.",
    )
    p.add_argument("--checkpoint", required=True, help="a lanebench checkpoint (best.pt / last.pt) or an "
                   "original LaneAF net_XXXX.pth (then give --model)")
    p.add_argument("--dataset", choices=benchmark_names("lane_writer"),
                   help="benchmark format (default: the one the checkpoint was trained on)")
    p.add_argument("--root", required=True, help="dataset root (image paths are relative to it)")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--list", dest="list_path", help="CULane / LLAMAS list of image paths, or a TuSimple label "
                     "or test-task JSON (relative paths are taken from --root)")
    src.add_argument("--index", dest="index_path", help="a lanebench annotation index (.jsonl)")
    src.add_argument("--split", help="a named split read with the dataset's converter (labels needed)")
    p.add_argument("--cache", help="read network inputs from this cache (built over the same frames) instead of "
                   "the images")
    p.add_argument("--out", required=True, help="where to write the predictions")
    p.add_argument("--model", help="model name for an original checkpoint (dla34, erfnet, enet)")
    p.add_argument("--device", default="auto", help="auto (default), cpu, cuda, cuda:N")
    p.add_argument("--amp", action="store_true", help="float16 autocast on CUDA")
    p.add_argument("--batch-size", type=int, default=8, help="frames per forward pass (default 8)")
    p.add_argument("--workers", type=int, default=0, help="DataLoader worker processes (default 0)")
    p.add_argument("--threads", type=positive_int, default=None,
                   help="CPU threads for torch (default: the cores the machine's load leaves free, at least 1)")
    p.add_argument("--fg-thresh", type=float, default=None, help="decoder foreground threshold (default 128)")
    p.add_argument("--err-thresh", type=float, default=None, help="decoder cost threshold (default 5)")
    p.add_argument("--min-rows", type=int, default=None, help="writer row minimum (default: the benchmark's)")
    p.add_argument("--no-compat", action="store_true", help="decoder without the original's NaN quirk")
    p.add_argument("--limit", type=int, default=None, help="only the first N frames")
    p.add_argument("--latency", type=int, default=0, metavar="RUNS", help="also time RUNS batch-1 iterations on "
                   "the first frame with the latency protocol shared with 'reproduce' and 'profile' (network and "
                   "decode + write apart, synchronised, median and p90; default 0: not timed)")
    p.add_argument("--warmup", type=int, default=5, help="untimed iterations before --latency's (default 5)")
    p.add_argument("--timing-json", metavar="PATH", help="also write the timing report as JSON")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Predict, write, report."""
    import torch

    from lanebench.baselines.laneaf.data import CacheDataset, FrameDataset
    from lanebench.baselines.laneaf.inference import Predictor, frames_for_prediction, predict
    from lanebench.baselines.laneaf.trainer import resolve_device
    from lanebench.threads import choose_threads

    threads, why = choose_threads(args.threads)
    torch.set_num_threads(threads)
    print(f"lanebench predict: {threads} torch thread{'s' if threads > 1 else ''} ({why})", file=sys.stderr)
    kwargs = {k: v for k, v in (("fg_thresh", args.fg_thresh), ("err_thresh", args.err_thresh),
                                ("min_rows", args.min_rows)) if v is not None}
    try:
        device = resolve_device(args.device)
        predictor = Predictor.from_checkpoint(args.checkpoint, dataset=args.dataset, model_name=args.model,
                                              device=device, amp=args.amp, compat=not args.no_compat, **kwargs)
        frames = frames_for_prediction(predictor.dataset, args.root, list_path=args.list_path,
                                       index_path=args.index_path, split=args.split)
    except ValueError as exc:
        print(f"lanebench predict: error: {exc}", file=sys.stderr)
        return 2
    if args.latency < 0 or args.warmup < 0:
        print("lanebench predict: error: --latency and --warmup must be >= 0", file=sys.stderr)
        return 2
    if args.limit is not None:
        frames = frames[: args.limit]
    if args.cache:
        ds = CacheDataset(args.cache, predictor.geometry)
        paths = [ds.image_path(i) for i in range(len(ds))]
        by_path = {f.image_path: f for f in frames}
        missing = [p for p in paths[: len(frames)] if p not in by_path]
        if missing:
            print(f"lanebench predict: error: the cache holds frames that are not in the list, e.g. {missing[0]!r}",
                  file=sys.stderr)
            return 2
        frames = [by_path[p] for p in paths[: len(frames)]]
        other = next((f for i, f in enumerate(frames) if ds.image_size(i) not in (None, f.image_size)), None)
        if other is not None:  # a per-frame cache maps back with the sizes it was made from
            print(f"lanebench predict: error: the cache made {other.image_path!r} from a "
                  f"{'x'.join(map(str, ds.image_size(frames.index(other))))} image, but it is "
                  f"{other.image_size[0]}x{other.image_size[1]} (HxW) now", file=sys.stderr)
            return 2
        if len(frames) < len(ds):
            from torch.utils.data import Subset

            ds = Subset(ds, range(len(frames)))
    else:
        ds = FrameDataset(frames, args.root, predictor.geometry)
    preds, report = predict(predictor, ds, frames, args.out, batch_size=args.batch_size, workers=args.workers,
                            progress=not args.no_progress)
    print(report.format())
    print(f"wrote {predictor.dataset} predictions for {len(preds)} frames to {args.out}")
    timing = report.to_dict()
    if args.latency > 0 and len(frames):
        from lanebench.baselines.laneaf.latency import predictor_latency

        latency = predictor_latency(predictor, ds[0]["image"], frames[0], warmup=args.warmup, runs=args.latency)
        print(latency.format())
        timing["latency"] = latency.to_dict()
    if args.timing_json:
        from lanebench.outputs import open_output

        with open_output(args.timing_json, "w", encoding="utf-8") as fh:
            json.dump(timing, fh, indent=2)
    return 0
