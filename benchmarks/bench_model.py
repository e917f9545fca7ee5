"""Forward latency of the LaneAF models at the paper's input sizes (CPU, and CUDA where available).

Run: ``.venv/bin/python benchmarks/bench_model.py [--models dla34,enet] [--repeats 5] [--threads 2] [--device cpu]``.

Inputs are batch-1 random images at 288x832 (CULane) and 352x640 (TuSimple / LLAMAS), plus each model's own
registered sizes (``enet-small``: 144x416, 176x320).  Each figure is over ``--repeats`` timed forwards after
``--warmup`` untimed ones, in eval mode under ``torch.inference_mode``, synchronised on CUDA (where float16 autocast
is timed too).  ``--train-step`` adds forward + backward + Adam step of the small CPU-training setup.

On a shared CPU the median moves with the load; the minimum is the least-disturbed run.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from lanebench.baselines.laneaf.losses import laneaf_loss
from lanebench.baselines.laneaf.profile import count_parameters, measure_latency
from lanebench.baselines.laneaf.registry import MODELS, build_model

PAPER_SIZES = ((288, 832), (352, 640))


def forward_rows(models: list[str], devices: list[str], *, warmup: int, repeats: int) -> list[dict]:
    """One row per (model, input size, device, precision)."""
    rows = []
    for name in models:
        sizes = list(dict.fromkeys(PAPER_SIZES + MODELS[name].input_sizes))
        model = build_model(name)
        dcn = next((m.impl for m in model.modules() if hasattr(m, "conv_offset_mask")), "-")
        for device in devices:
            model = model.to(device)
            for h, w in sizes:
                x = torch.randn(1, 3, h, w, device=device)
                for amp in (False, True) if device.startswith("cuda") else (False,):
                    lat = measure_latency(model, x, warmup=warmup, repeats=repeats, autocast=amp)
                    rows.append({"model": name, "params": count_parameters(model), "input": f"{h}x{w}",
                                 "device": device + (" fp16" if amp else ""), "dcn": dcn, "median": lat.median,
                                 "min": lat.min})
        del model
    return rows


def train_step_rows(*, batch: int, steps: int, threads: int) -> list[dict]:
    """Forward + loss + backward + Adam step of ENet(-small) at the small training size, on CPU."""
    rows = []
    for name, (h, w) in (("enet-small", (144, 416)), ("enet", (144, 416))):
        torch.manual_seed(0)
        model = build_model(name).train()
        opt = torch.optim.Adam(model.parameters(), lr=1e-4, weight_decay=1e-3)
        x = torch.randn(batch, 3, h, w)
        mask = (torch.rand(batch, 1, h // 4, w // 4) < 0.1).float()
        targets = {"mask": mask, "af": torch.randn(batch, 3, h // 4, w // 4)}
        times = []
        for i in range(steps + 1):
            t0 = time.perf_counter()
            opt.zero_grad(set_to_none=True)
            loss, _ = laneaf_loss(model(x), targets)
            loss.backward()
            opt.step()
            if i:  # the first step allocates optimizer state
                times.append((time.perf_counter() - t0) * 1000)
        rows.append({"model": name, "input": f"{batch}x3x{h}x{w}", "threads": threads,
                     "median": statistics.median(times), "min": min(times)})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--models", default=",".join(MODELS), help="comma-separated registry names")
    parser.add_argument("--device", choices=("auto", "cpu", "cuda"), default="auto",
                        help="auto = CPU, plus CUDA when available")
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: torch's choice)")
    parser.add_argument("--warmup", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--train-step", action="store_true", help="also time CPU training steps of ENet(-small)")
    parser.add_argument("--batch", type=int, default=8, help="batch of --train-step (default 8)")
    parser.add_argument("--no-decode", action="store_true",
                        help="skip the decoder + writer rows (bench_inference.py: per frame, on ideal fields)")
    parser.add_argument("--decode-frames", type=int, default=20, help="synthetic frames per benchmark for them")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    models = [m.strip() for m in args.models.split(",") if m.strip()]
    unknown = [m for m in models if m not in MODELS]
    if unknown:
        parser.error(f"unknown models {unknown}; choose from {list(MODELS)}")
    if args.device == "cuda" and not torch.cuda.is_available():
        parser.error("CUDA is not available")
    devices = {"cpu": ["cpu"], "cuda": ["cuda"],
               "auto": ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])}[args.device]
    gpu = torch.cuda.get_device_name(0) if torch.cuda.is_available() else "none"
    print(f"torch {torch.__version__}, {torch.get_num_threads()} CPU threads, GPU: {gpu}; "
          f"{args.repeats} timed runs after {args.warmup} warm-up, batch 1")
    print()
    print(f"{'model':11s} {'params':>11s} {'input':>8s} {'device':>9s} {'dcn':>11s} {'median ms':>10s} "
          f"{'min ms':>9s} {'FPS (min)':>9s}")
    for r in forward_rows(models, devices, warmup=args.warmup, repeats=args.repeats):
        print(f"{r['model']:11s} {r['params']:>11,} {r['input']:>8s} {r['device']:>9s} {r['dcn']:>11s} "
              f"{r['median']:>10.1f} {r['min']:>9.1f} {1000 / r['min']:>9.1f}")
    if args.train_step:
        print()
        print(f"CPU training step (forward + LaneAF loss + backward + Adam), batch {args.batch}:")
        print(f"{'model':11s} {'input':>14s} {'median ms':>10s} {'min ms':>9s}")
        for r in train_step_rows(batch=args.batch, steps=3, threads=torch.get_num_threads()):
            print(f"{r['model']:11s} {r['input']:>14s} {r['median']:>10.1f} {r['min']:>9.1f}")
    if not args.no_decode:
        decode_rows(args.decode_frames)


def decode_rows(frames: int) -> None:
    """Decoder and writer time per frame after the network (rows of ``bench_inference.py``)."""
    import tempfile
    from pathlib import Path

    from bench_inference import decode_write_rows  # benchmarks/ is on sys.path when run as a script

    print()
    print(f"After the network, per frame (decoder on ideal fields of {frames} synthetic frames, CPU):")
    print(f"{'dataset':9s} {'output':>7s} {'decode ms':>9s} {'stacked':>8s} {'write ms':>8s} {'total ms':>8s}")
    with tempfile.TemporaryDirectory() as d:
        for r in decode_write_rows(frames, 3, Path(d)):
            print(f"{r['dataset']:9s} {r['output']:>7s} {r['decode_ms']:>9.3f} {r['stacked_ms']:>8.3f} "
                  f"{r['write_ms']:>8.3f} {r['decode_ms'] + r['write_ms']:>8.3f}")


if __name__ == "__main__":
    main()
