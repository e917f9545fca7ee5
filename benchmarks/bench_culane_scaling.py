"""CULane scorer scaling (issue 12's acceptance): CPU per image and peak memory on 2,000 vs 6,000 images.

Run: ``.venv/bin/python benchmarks/bench_culane_scaling.py [--sizes 2000 6000] [--repeat R]``.

The inputs are ``../shared/fixtures/official/make_cases.py --big --only culane --culane-images N`` (the ``mixed``
timing set the speed targets refer to) for each N.  Each run is a fresh child process that scores the nine
category lists at 10 thresholds (``evaluate_splits``, as ``lanebench evaluate culane --split-dir``) and reports its
own CPU seconds for the scoring (start-up excluded), the first call (which also pays numba's one-off set-up,
about 0.5 s, and the loading of the cached kernels) and a second one, and its peak RSS (``ru_maxrss``); best of
``--repeat``.  The
time should grow linearly with N (CPU ms per image within 10 %) and the peak RSS should not depend on N: the
scorer reads, draws and scores 32 images at a time and keeps only the per-image counts.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from _timing import load_average

MAKE_CASES = Path(__file__).resolve().parents[1].parent / "shared" / "fixtures" / "official" / "make_cases.py"

_CHILD = """
import json, resource, sys, time
from lanebench.evaluators import culane
data, pred, split = sys.argv[1:4]
c0 = time.process_time()
r = culane.evaluate_splits(data, pred, split, iou_thresholds="0.5:0.95:0.05")
c1 = time.process_time()
r = culane.evaluate_splits(data, pred, split, iou_thresholds="0.5:0.95:0.05")
c2 = time.process_time()
print(json.dumps({"first": c1 - c0, "cpu": c2 - c1, "maxrss_kib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
                  "f1": r.f1("total", 0.5)}))
"""


def run(n: int, tmp: Path, repeat: int) -> dict[str, float]:
    out = tmp / str(n)
    subprocess.run([sys.executable, str(MAKE_CASES), "--big", "--only", "culane", "--culane-images", str(n),
                    "--out", str(out)], check=True, capture_output=True)
    root = out / "culane"
    args = [f"{root}/data/", f"{root}/pred/mixed/", f"{root}/data/list/test_split"]
    best: dict[str, float] | None = None
    for _ in range(repeat):
        res = json.loads(subprocess.run([sys.executable, "-c", _CHILD, *args], check=True, capture_output=True,
                                        text=True).stdout)
        if best is None or res["cpu"] < best["cpu"]:
            best = res
    assert best is not None
    return best


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[2000, 6000])
    p.add_argument("--repeat", type=int, default=2)
    args = p.parse_args(argv)
    if not MAKE_CASES.is_file():
        print(f"needs {MAKE_CASES}", file=sys.stderr)
        return 1
    print(f"load average {load_average()} on {os.cpu_count()} cores")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.sizes:
            r = run(n, Path(tmp), args.repeat)
            rows.append((n, r))
            print(f"{n:6d} images: first call {r['first']:.3f} s CPU, second {r['cpu']:.3f} s, "
                  f"{1000 * r['cpu'] / n:.3f} ms/img, peak RSS "
                  f"{r['maxrss_kib'] / 1024:.0f} MiB, F1@0.5 {r['f1']:.4f}")
    if len(rows) > 1:
        per = [r["cpu"] / n for n, r in rows]
        rss = [r["maxrss_kib"] for _, r in rows]
        print(f"ms/img (second call) ratio largest/smallest set: {per[-1] / per[0]:.3f} (linear within 10 %: "
              f"{'yes' if abs(per[-1] / per[0] - 1) <= 0.10 else 'no'}); peak RSS ratio {rss[-1] / rss[0]:.3f}")
    print(f"load average at end {load_average()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
