"""OpenLane 2D evaluator speed against the official C++ (``eval/LANE_evaluation/lane2d/evaluate``).

Run: ``.venv/bin/python benchmarks/bench_openlane2d.py [--repeat R] [--cpp PATH_TO_evaluate]``

The data: the shared fixtures' 113 frames (``../shared/fixtures/openlane2d/cases``, 431 GT lanes) against the
``noise_15`` and ``mixed`` predictions, width 30, IoU 0.3 (the official default) and also 0.3/0.5/0.75 in one pass.
lanebench is timed in-process (best of R: wall and CPU seconds).  With ``--cpp`` the official binary is run on the
same files (8x8 black JPEGs as the images its visualisation needs, written to a scratch folder) and timed the same
way; otherwise the recorded C++ time below is used.

Recorded C++ (2026-12-21, the binary built unmodified from OpenDriveLab/OpenLane@8a0ce6b with g++ 12 and Debian
12's OpenCV 4.6.0, this 2-core machine shared with other jobs, load average about 11): noise_15 took 10.8-14.8 s
wall, 4.0-4.9 s CPU (user 2.0 s + sys 2.2 s: it allocates and sums two 1920x1280 images per lane pair, and writes a
visualisation per frame).  The issue measured 15-25 s wall on this machine.  Target: >= 50x the C++.

Measured the same day (load ~9), ``--cpp``, best of 3, with lanes inside the canvas drawn by cv2.polylines and
lanes leaving it in pieces: lanebench noise_15 0.96-1.01 s CPU (4.2-4.3x the C++ by CPU, 3.8-4.5x by wall), mixed
0.48-0.49 s CPU (7.0-7.1x by CPU, 6.4-7.3x by wall): far below the 50x target.  Before the cv2 path: 1.6-3.5x.
Where the time goes (cProfile, noise_15): cv2.polylines itself (~1 ms per 30 px lane of
~400 vertices: a disc and a quadrilateral per segment, as the C++ draws it), turning its crops into rasters, the
CULane raster for lanes that leave the canvas (its one-lane fallback for steps such as (4, 1), (8, 2) px, which
OpenLane's flat lanes have and CULane's rarely do), and pairwise bitmap intersections for lanes whose rows are not
one interval.  A per-pixel raster in Python cannot be 50x faster than OpenCV drawing the same pixels: the C++ is
slow by wall clock (allocating, summing and writing images), not by its drawing.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _timing import best_of, cpu_seconds

ROOT = Path(__file__).resolve().parents[1]
CASES = ROOT.parent / "shared" / "fixtures" / "openlane2d" / "cases"
RECORDED_CPP = {"wall_s": 14.08, "cpu_s": 4.27, "note": "noise_15, 2 shared cores, load ~11"}
TARGET = 50.0


def _cpp_time(binary: str, variant: str, repeat: int) -> tuple[float, float]:
    entries = [e for e in (CASES / "test_list.txt").read_text().split("\n") if e]
    with tempfile.TemporaryDirectory() as tmp:
        import cv2
        import numpy as np

        img = cv2.imencode(".jpg", np.zeros((8, 8, 3), np.uint8))[1].tobytes()
        for e in entries:
            p = Path(tmp, "img", e)
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_bytes(img)
        cmd = [binary, "-a", f"{CASES}/annotations/", "-d", f"{CASES}/results/{variant}/", "-i", f"{tmp}/img/",
               "-l", str(CASES / "test_list.txt"), "-o", f"{tmp}/out_"]
        best = (float("inf"), float("inf"))
        for _ in range(repeat):
            c0, t0 = cpu_seconds(), time.perf_counter()
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            best = min(best, (time.perf_counter() - t0, cpu_seconds() - c0))
            shutil.rmtree(f"{tmp}/out_", ignore_errors=True)
    return best


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--cpp", help="path of the official lane2d 'evaluate' binary (default: the recorded time)")
    ap.add_argument("--workers", type=int, default=1)
    args = ap.parse_args(argv)
    if not CASES.is_dir():
        print(f"needs the shared fixtures at {CASES}", file=sys.stderr)
        return 1
    from lanebench.evaluators import openlane2d as ev

    print(f"load average: {', '.join(f'{v:.1f}' for v in os.getloadavg())} on {os.cpu_count()} cores")
    for variant in ("noise_15", "mixed"):
        for thresholds in ((0.3,), (0.3, 0.5, 0.75)):
            def run(variant=variant, thresholds=thresholds):
                return ev.evaluate_files(f"{CASES}/annotations/", f"{CASES}/results/{variant}/",
                                         CASES / "test_list.txt", iou_thresholds=thresholds, workers=args.workers)

            c = run().get("total", 0.3)
            wall, cpu = best_of(run, args.repeat)
            if args.cpp:
                cpp_wall, cpp_cpu = _cpp_time(args.cpp, variant, args.repeat)
                src = "measured now"
            else:
                cpp_wall, cpp_cpu = RECORDED_CPP["wall_s"], RECORDED_CPP["cpu_s"]
                src = "recorded"
            ratio = cpp_cpu / cpu  # CPU seconds: fair under a shared machine's load
            mark = "ok" if ratio >= TARGET else f"below the {TARGET:.0f}x target"
            print(f"{variant:9s} IoU {','.join(map(str, thresholds)):13s} tp {c.tp} fp {c.fp} fn {c.fn}: lanebench "
                  f"{wall:.3f} s wall / {cpu:.3f} s CPU; C++ ({src}, one threshold) {cpp_wall:.2f} s wall / "
                  f"{cpp_cpu:.2f} s CPU -> {ratio:.1f}x by CPU, {cpp_wall / wall:.1f}x by wall ({mark})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
