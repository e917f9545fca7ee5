"""Speed of the synthetic datasets: per-frame scene, labels, rendering and encoding, and end-to-end frames/s.

Run: ``.venv/bin/python benchmarks/bench_synth.py [--frames N]``.  Target: a 1640 x 590 CULane frame renders in
well under 50 ms on one core.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time

from lanebench.synth.base import encode_image, frame_rng
from lanebench.synth.generate import format_module, generate, plan_frames
from lanebench.synth.render import render
from lanebench.synth.scene import sample_scene


def _ms(times: list[float]) -> str:
    return f"{statistics.median(times) * 1000:7.1f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=40, help="frames per dataset (default 40)")
    args = parser.parse_args()
    print(f"median ms per frame over {args.frames} frames; end-to-end includes writing files")
    print(f"{'dataset':9} {'size':>9} {'scene':>7} {'labels':>7} {'render':>7} {'encode':>7} {'frames/s':>9}")
    for dataset in ("culane", "tusimple", "llamas"):
        fmt = format_module(dataset)
        t_scene, t_label, t_render, t_encode = [], [], [], []
        for spec in plan_frames(dataset, frames=args.frames, seed=0):
            rng = frame_rng(0, dataset, spec.split, spec.index)
            t0 = time.perf_counter()
            scene = sample_scene(rng, fmt.PROFILE, spec.category, max_lines=spec.info.get("max_lines"))
            t1 = time.perf_counter()
            fmt.label(scene, spec, rng)
            t2 = time.perf_counter()
            image = render(scene, rng)
            t3 = time.perf_counter()
            encode_image(image, fmt.IMAGE_SUFFIX)
            t4 = time.perf_counter()
            t_scene.append(t1 - t0)
            t_label.append(t2 - t1)
            t_render.append(t3 - t2)
            t_encode.append(t4 - t3)
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            generate(dataset, tmp, frames=args.frames, seed=0)
            fps = args.frames / (time.perf_counter() - t0)
        size = f"{fmt.PROFILE.width}x{fmt.PROFILE.height}"
        print(f"{dataset:9} {size:>9} {_ms(t_scene)} {_ms(t_label)} {_ms(t_render)} {_ms(t_encode)} {fps:9.1f}")


if __name__ == "__main__":
    main()
