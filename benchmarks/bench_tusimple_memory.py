"""Peak memory of ``lanebench evaluate tusimple`` on a large submission, against the size of its input files.

Run: ``.venv/bin/python benchmarks/bench_tusimple_memory.py [--frames 100000] [--keep DIR]``.

Writes a TuSimple-like ground truth (56 ``h_samples``, 4 or 5 lanes per frame, x values with decimals on some
frames as real submissions have) and a prediction file of the same frames (each x moved by a few pixels, a lane
dropped or added here and there, run times), then runs ``lanebench evaluate tusimple --json`` in a child process and
reports its peak RSS (``ru_maxrss`` of the child), the input size, their ratio and the wall time.  The target
(issue 11 item 14) is a peak of at most 2x the input size.  The process baseline (Python + numpy, about 40 MB) is
reported too; it is included in the peak.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

H_SAMPLES = list(range(160, 720, 10))


def write_inputs(folder: Path, frames: int, seed: int = 0) -> tuple[Path, Path]:
    """A ground truth and a prediction file of ``frames`` frames; returns their paths."""
    rng = np.random.default_rng(seed)
    gt_path, pred_path = folder / "gt.json", folder / "pred.json"
    ys = np.array(H_SAMPLES, dtype=np.float64)
    with open(gt_path, "w", encoding="utf-8") as g, open(pred_path, "w", encoding="utf-8") as p:
        for i in range(frames):
            n = int(rng.integers(4, 6))
            start = rng.integers(0, 20, n)
            base = rng.uniform(100, 1180, n)
            slope = rng.uniform(-1.2, 1.2, n)
            gt_lanes, pred_lanes = [], []
            for k in range(n):
                x = base[k] + slope[k] * (ys - 160)
                valid = (np.arange(len(ys)) >= start[k]) & (x > 0) & (x < 1280)
                xs = np.where(valid, np.round(x), -2).astype(int).tolist()
                gt_lanes.append(xs)
                moved = np.where(valid, x + rng.normal(0, 6, len(ys)), -2)
                pred_lanes.append(np.round(moved, 2 if i % 3 == 0 else 0).tolist() if i % 3 == 0
                                  else np.round(moved).astype(int).tolist())
            if i % 7 == 0:
                pred_lanes = pred_lanes[:-1]
            raw = f"clips/{i // 1000:04d}/{i}/20.jpg"
            g.write(json.dumps({"lanes": gt_lanes, "h_samples": H_SAMPLES, "raw_file": raw}) + "\n")
            p.write(json.dumps({"lanes": pred_lanes, "raw_file": raw, "run_time": float(rng.uniform(5, 50))}) + "\n")
    return gt_path, pred_path


def peak_rss_of(argv: list[str]) -> tuple[int, float, int]:
    """``(peak RSS bytes, wall seconds, exit status)`` of a child process."""
    t0 = time.perf_counter()
    proc = subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode:
        print(proc.stderr, file=sys.stderr)
    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024, wall, proc.returncode


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=100_000)
    ap.add_argument("--keep", help="write the inputs into this folder and keep them")
    args = ap.parse_args()
    folder = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="bench_tusimple_memory_"))
    folder.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    gt, pred = write_inputs(folder, args.frames)
    size = gt.stat().st_size + pred.stat().st_size
    print(f"{args.frames} frames: GT {gt.stat().st_size / 1e6:.1f} MB, predictions {pred.stat().st_size / 1e6:.1f} MB "
          f"(written in {time.perf_counter() - t0:.0f} s); load {os.getloadavg()[0]:.1f}")
    base, _, _ = peak_rss_of([sys.executable, "-c", "import numpy, lanebench.evaluators.tusimple"])
    peak, wall, rc = peak_rss_of([sys.executable, "-m", "lanebench", "evaluate", "tusimple", "--gt", str(gt),
                                  "--pred", str(pred), "--json", str(folder / "result.json")])
    print(f"evaluate tusimple: peak RSS {peak / 1e6:.0f} MB = {peak / size:.2f} x the input "
          f"({size / 1e6:.0f} MB), {wall:.1f} s, exit {rc}; the bare process takes {base / 1e6:.0f} MB")
    if not args.keep:
        for p in folder.iterdir():
            p.unlink()
        folder.rmdir()
    return rc


if __name__ == "__main__":
    sys.exit(main())
