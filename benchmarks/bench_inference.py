"""LaneAF inference cost per frame beyond the network: decoder and benchmark writer, and the whole predict pipeline.

Run: ``.venv/bin/python benchmarks/bench_inference.py [--frames 40] [--pipeline] [--threads 2]``.

* **decode + write**: for each benchmark geometry (CULane 208x72, TuSimple / LLAMAS 160x88 output) the fields of
  synthetic frames (ideal HAF / VAF, foreground 255 on the lanes) are decoded (:func:`lanebench.decode.decode`,
  per frame and as one stacked call) and written as that benchmark's lanes (:mod:`lanebench.lane_writers` via
  :func:`lanebench.baselines.laneaf.inference.lanes_from_instance`).  The original code takes 23.8 ms (decode) and
  2.0 ms (CULane writer) per frame on ideal fields (``../shared/specs/laneaf.md`` section 7a).
* **--pipeline**: ``lanebench predict``'s stages (load, forward, fields, decode, write, files) with an untrained
  model of each kind at its benchmark's input size, device-synchronised.

CPU time (``time.process_time``) is reported next to wall time, because the box is shared.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from lanebench.decode import decode
from lanebench.geometry import get_geometry

DATASETS = (("culane", "laneaf-culane", "val"), ("tusimple", "laneaf-tusimple", "test"),
            ("llamas", "laneaf-llamas", "valid"))


def _frames(dataset: str, split: str, n: int, root: Path):
    from lanebench.converters import get_converter
    from lanebench.synth import generate

    generate(dataset, root, frames=None, seed=0, splits={split: n})
    return list(get_converter(dataset).read_dataset(root, split=split))


def _ideal_fields(frames, root: Path, geometry):
    from lanebench.cache import load_image
    from lanebench.targets import laneaf_sample

    fg, haf, vaf = [], [], []
    for f in frames:
        s = laneaf_sample(f, load_image(root, f), geometry)
        fg.append(np.where(s["instance"] > 0, 255, 0).astype(np.uint8))
        haf.append(s["haf"][..., None])
        vaf.append(s["vaf"])
    return np.stack(fg), np.stack(haf), np.stack(vaf)


def _time(fn, repeats: int) -> tuple[float, float]:
    walls, cpus = [], []
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    return min(walls), statistics.median(cpus)


def decode_write_rows(n: int, repeats: int, tmp: Path) -> list[dict]:
    from lanebench.baselines.laneaf.inference import lanes_from_instance

    rows = []
    for dataset, geo_name, split in DATASETS:
        g = get_geometry(geo_name)
        frames = _frames(dataset, split, n, tmp / dataset)
        fg, haf, vaf = _ideal_fields(frames, tmp / dataset, g)
        per_frame = _time(lambda fg=fg, haf=haf, vaf=vaf: [decode(a, b, c) for a, b, c in zip(fg, haf, vaf,
                                                                                                strict=True)],
                          repeats)
        stacked = _time(lambda fg=fg, haf=haf, vaf=vaf: decode(fg, haf, vaf), repeats)
        inst = decode(fg, haf, vaf)
        write = _time(lambda inst=inst, frames=frames, g=g, dataset=dataset: [
            lanes_from_instance(m, f, dataset, g) for m, f in zip(inst, frames, strict=True)], repeats)
        lanes = sum(len(lanes_from_instance(m, f, dataset, g).lanes) for m, f in zip(inst, frames, strict=True))
        rows.append({"dataset": dataset, "output": f"{g.output_size[1]}x{g.output_size[0]}", "frames": len(frames),
                     "fg_px": float(np.mean((fg > 0).sum(axis=(1, 2)))), "lanes": lanes,
                     "decode_ms": 1000 * per_frame[0] / len(frames), "decode_cpu_ms": 1000 * per_frame[1] / len(frames),
                     "stacked_ms": 1000 * stacked[0] / len(frames), "write_ms": 1000 * write[0] / len(frames),
                     "write_cpu_ms": 1000 * write[1] / len(frames)})
    return rows


def pipeline_rows(n: int, tmp: Path, device: str) -> list[tuple[str, str, object]]:
    import torch

    from lanebench.baselines.laneaf.data import FrameDataset
    from lanebench.baselines.laneaf.inference import Predictor, predict
    from lanebench.baselines.laneaf.registry import build_model

    out = []
    for model in ("enet", "erfnet", "dla34"):
        for dataset, geo_name, split in DATASETS[:2]:
            frames = _frames(dataset, split, n, tmp / f"p_{model}_{dataset}")
            torch.manual_seed(0)
            pred = Predictor(build_model(model), geo_name, dataset=dataset, device=device)
            ds = FrameDataset(frames, tmp / f"p_{model}_{dataset}", geo_name)
            _, report = predict(pred, ds, frames, tmp / f"out_{model}_{dataset}", batch_size=4, progress=False)
            out.append((model, dataset, report))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=40, help="synthetic frames per benchmark (default 40)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--pipeline", action="store_true", help="also time the whole predict pipeline")
    parser.add_argument("--pipeline-frames", type=int, default=8)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--threads", type=int, default=None)
    args = parser.parse_args()
    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        print("Decoder and writer per frame on ideal fields (min wall of the repeats; CPU = median process time)")
        print(f"{'dataset':9s} {'output':>7s} {'frames':>6s} {'fg px':>6s} {'lanes':>5s} {'decode ms':>9s} "
              f"{'(cpu)':>6s} {'stacked':>8s} {'write ms':>8s} {'(cpu)':>6s} {'total':>6s}")
        for r in decode_write_rows(args.frames, args.repeats, tmp):
            print(f"{r['dataset']:9s} {r['output']:>7s} {r['frames']:>6d} {r['fg_px']:>6.0f} {r['lanes']:>5d} "
                  f"{r['decode_ms']:>9.3f} {r['decode_cpu_ms']:>6.3f} {r['stacked_ms']:>8.3f} {r['write_ms']:>8.3f} "
                  f"{r['write_cpu_ms']:>6.3f} {r['decode_ms'] + r['write_ms']:>6.3f}")
        print("original (laneaf.md 7a, CULane): decodeAFs 23.8 ms, get_lanes_culane 2.0 ms per frame")
        if args.pipeline:
            print()
            print(f"lanebench predict pipeline, untrained models, {args.pipeline_frames} frames, batch 4, "
                  f"device {args.device} (ms per frame)")
            rows = pipeline_rows(args.pipeline_frames, tmp, args.device)
            stages = ("load", "forward", "fields", "decode", "write", "files")
            print(f"{'model':7s} {'dataset':9s} " + " ".join(f"{s:>8s}" for s in stages) + f" {'FPS':>6s}")
            for model, dataset, rep in rows:
                ms = rep.ms_per_frame
                print(f"{model:7s} {dataset:9s} " + " ".join(f"{ms.get(s, 0.0):>8.2f}" for s in stages)
                      + f" {rep.fps:>6.2f}")


if __name__ == "__main__":
    main()
