"""``lanebench profile``: parameters, convolution MACs and forward latency of a LaneAF model."""

from __future__ import annotations

import argparse
import json
import sys


def parse_hw(text: str) -> tuple[int, int]:
    """Parse ``HxW`` (e.g. ``288x832``) into ``(H, W)``; an ``argparse`` type.

    >>> parse_hw("288x832")
    (288, 832)
    """
    parts = text.lower().split("x")
    if len(parts) != 2 or not all(p.strip().isdigit() for p in parts) or min(int(p) for p in parts) < 1:
        raise argparse.ArgumentTypeError(f"expected HxW with positive integers (e.g. 288x832), got {text!r}")
    return int(parts[0]), int(parts[1])


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``profile``."""
    p = sub.add_parser(
        "profile",
        help="parameters, conv MACs and forward latency of a LaneAF model",
        description="Build a LaneAF model with fresh weights, count its parameters and the multiply-accumulates of "
        "its convolutions (forward hooks; DCN offset convs and the deformable product included), and time its "
        "forward pass on random input.",
    )
    p.add_argument("--model", default="dla34", help="registered model name (default dla34; --list shows all)")
    p.add_argument("--list", action="store_true", help="list the registered models and exit")
    p.add_argument("--input", type=parse_hw, default=(288, 832), metavar="HxW",
                   help="network input size, height x width (default 288x832, the CULane input; TuSimple and "
                   "LLAMAS use 352x640)")
    p.add_argument("--batch", type=int, default=1, help="batch size (default 1)")
    p.add_argument("--device", default="cpu", help="torch device for the timing, e.g. cpu, cuda, cuda:1 "
                   "(default cpu)")
    p.add_argument("--threads", type=int, default=None, help="CPU threads for torch (default: torch's choice)")
    p.add_argument("--warmup", type=int, default=2, help="untimed forward passes before timing (default 2)")
    p.add_argument("--repeats", type=int, default=10, help="timed forward passes (default 10)")
    p.add_argument("--amp", action="store_true", help="time under autocast (float16 on CUDA, bfloat16 on CPU)")
    p.add_argument("--no-latency", action="store_true", help="only count parameters and MACs")
    p.add_argument("--dcn", choices=("auto", "torch", "torchvision"), default=None,
                   help="DCN implementation of dla34 (default auto: torchvision when importable)")
    p.add_argument("--json", dest="json_path", metavar="PATH",
                   help="also write the result as JSON to PATH ('-' for stdout instead of the table)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Print the profile table (and/or JSON); bad options exit with code 2."""
    import torch

    from lanebench.baselines.laneaf.profile import profile_model
    from lanebench.baselines.laneaf.registry import MODELS

    if args.list:
        for name, spec in MODELS.items():
            print(f"{name:12s} {spec.description}")
        return 0
    if args.threads is not None:
        if args.threads < 1:
            print("lanebench profile: error: --threads must be >= 1", file=sys.stderr)
            return 2
        torch.set_num_threads(args.threads)
    cfg = {} if args.dcn is None else {"dcn_impl": args.dcn}
    try:
        result = profile_model(args.model, args.input, batch=args.batch, device=args.device,
                               latency=not args.no_latency, warmup=args.warmup, repeats=args.repeats,
                               autocast=args.amp, **cfg)
    except ValueError as exc:
        print(f"lanebench profile: error: {exc}", file=sys.stderr)
        return 2
    if args.json_path == "-":
        print(json.dumps(result.to_dict(), indent=1))
        return 0
    print(result.format())
    if args.json_path:
        from lanebench.outputs import open_output

        with open_output(args.json_path, "w", encoding="utf-8") as f:
            json.dump(result.to_dict(), f, indent=1)
    return 0
