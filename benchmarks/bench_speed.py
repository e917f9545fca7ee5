"""The speed table of issue 12: each row in ms per item and as a ratio to the original tool's recorded time.

Run: ``.venv/bin/python benchmarks/bench_speed.py [--repeat R] [--only NAME ...]`` (``make bench``; about 2-4 min on
a quiet 2-core machine, more under load).

Every row is timed in CPU seconds of this process (best of ``--repeat`` runs, one worker) except ``culane_cli`` and
``llamas_cli``, which time a whole ``lanebench evaluate culane`` / ``llamas`` child process (start-up included) by
its own CPU seconds, as the originals' times are whole processes (issue 12 sets the LLAMAS goal on the whole
process: ``llamas_cli``; ``llamas_f1`` is the same work in-process, without the start-up).  The
load average is printed at the start and at the end: on a shared machine CPU seconds are inflated by contention
(hyper-threads, caches), so compare ratios measured in one run.

The inputs are the official timing sets of ``../shared/fixtures/official/make_cases.py`` where they can be made
(CULane ``mixed``: ``--big --only culane --culane-images 2000``; TuSimple: ``--big --only tusimple``, 2,782 frames),
the fixture-like LLAMAS set of ``bench_llamas.py`` (2,000 labels from the 24 fixture labels, ``mixed``
predictions), the 60 LaneAF golden cases of ``../shared/fixtures/laneaf`` (the 30 CULane-size cases x 3
variants, 72 x 208, decoded as one stack) and, for the cache rows (goals in ms, :data:`ABSOLUTE`), 96 synthetic
CULane frames written as JPEG files by ``bench_cache.make_index``.

The originals' times (:data:`ORIGINAL`) were measured side by side with lanebench on the same inputs, alternating
the tools in one run, on the 2-core development machine shared with other jobs (load 2-6), CPU seconds of the whole
process with one worker (issue 12's table): SCNN's C++ ``lane_evaluation`` built with g++ 12 and Debian 12's OpenCV
4.6.0; LaneATT's ``utils/culane_metric.py``; unsupervised_llamas ``culane_metric/evaluate.py --sequential``;
TuSimple's ``evaluate/lane.py``; LaneAF's ``generateAFs`` / ``decodeAFs`` (sel118/LaneAF 8cf6dd6) per frame.

Measured 2026-12-22 09:57-10:01 (load 1.1-1.3, this 2-core machine), ``--repeat 3``, the code at 488205b and at
0097d5c alternating twice in one run (each tree's own copy of this script), ms per item (ratio):

    row          488205b                  0097d5c                  goal
    culane_10t   0.476 / 0.591 (78x, 63x)  0.250 / 0.242 (149x, 154x)  <= 0.3 ms, 124x: ok
    culane_cli   1.062 / 1.197 (35x, 31x)  0.809 / 0.839 (46x, 44x)    <= 0.5 ms, 75x: missed (numba start-up)
    culane_laneatt          (132x, 117x)              (246x, 257x)     100x: ok
    llamas_f1    3.171 / 3.020 (8.8x, 9.2x)  1.195 / 1.175 (23.3x, 23.8x)  30x: missed
    tusimple     0.053 / 0.054 (109x)       0.053 / 0.055 (111x, 105x)    60x: ok
    decode_stack 0.112 / 0.076              0.068 / 0.087               564x: ok

Measured 2026-12-22 11:39-11:41 (load 0.5-1.4), ``--repeat 2``, 01a5174 and HEAD (affaf91, then d8e8318)
alternating twice in one run, this script for both trees (``PYTHONPATH`` set to each), ms per item (ratio):

    row            01a5174                    HEAD                       goal
    culane_10t     0.265 / 0.256 (141x, 146x)  0.245 / 0.247 (152x, 151x)  <= 0.3 ms: ok
    culane_cli     0.761 / 0.873 (49x, 43x)    0.853 / 0.821 (44x, 45x)    <= 0.5 ms: missed (numba start-up)
    llamas_f1      1.175 / 1.206 (23.7x, 23.1x)  1.171 / 1.141 (23.8x, 24.5x)  30x: missed
    tusimple       0.053 / 0.058 (110x, 100x)  0.055 / 0.055 (106x, 105x)  60x: ok
    decode_stack   0.078 / 0.090               0.082 / 0.085               ok
    cache_frame    9.356 / 10.260              8.272 / 9.045               <= 6.67 ms: missed
    laneaf_sample  4.136 / 4.606               3.063 / 3.165               <= 5 ms: ok (old: ok here, see below)

The cache rows depend on what the process did before (glibc hands the old code's big temporaries fresh pages or
not): alone (``--only cache``, a fresh process as ``lanebench cache build`` is), alternating twice, 11:42, load
0.7-0.8: cache_frame 15.447 / 14.239 ms (old) against 8.372 / 7.964 ms (HEAD), laneaf_sample 7.613 / 6.688 ms
against 3.085 / 2.732 ms.  What is left of a frame: the JPEG decode (~3.2 ms, libjpeg-turbo), the exact float
resize (~2 ms), hashing, writing and fsync (~1.5 ms).

What changed the CULane rows: the spline kernel's vertices no longer copied (the copy's page faults, ~58,000 per
evaluation, were ~20 % of it); the LLAMAS row: its masks by the CULane cv::line emulation in one table per batch,
the labels' lanes derived in batches, the monotone kernel's step tables up to 15 px.

Measured 2026-12-22 13:23-13:25 (load 0.5-1.1), ``--repeat 2``, b3eb41c and HEAD (then d5558ac: before the
GC, ``_Runs.many`` and scipy changes) alternating twice in one run, this script for both trees (so b3eb41c has a
``llamas_cli`` row too), ms per item (ratio):

    row            b3eb41c                     HEAD                        goal
    culane_10t     0.242 / 0.258 (154x, 145x)  0.236 / 0.239 (158x, 156x)  <= 0.3 ms: ok
    culane_cli     0.792 / 0.778 (47x, 48x)    0.663 / 0.640 (56x, 58x)    <= 0.5 ms: missed (numba start-up)
    llamas_f1      1.078 / 1.156 (26x, 24x)    0.905 / 0.898 (31x, 31x)    (in-process: 30x reached)
    llamas_cli     1.895 / 1.978 (15x, 14x)    1.584 / 1.562 (18x, 18x)    30x: missed (start-up, see below)
    tusimple       0.060 / 0.061 (98x, 96x)    0.062 / 0.053 (94x, 110x)   60x: ok
    decode_stack   0.082 / 0.094               0.084 / 0.078               ok
    cache_frame    8.379 / 8.106               7.989 / 7.776               <= 6.67 ms: missed
    laneaf_sample  3.320 / 3.235               2.749 / 2.439               <= 5 ms: ok

The same at the stop's final HEAD, 13:50-13:53, the machine busier (load 0.9-1.1; b3eb41c's own rows ~5-10 %
slower than at 13:23), ms per item (ratio):

    row            b3eb41c                     HEAD                        goal
    culane_10t     0.250 / 0.276 (149x, 135x)  0.252 / 0.262 (148x, 143x)  <= 0.3 ms: ok
    culane_cli     0.818 / 0.849 (46x, 44x)    0.703 / 0.767 (53x, 49x)    <= 0.5 ms: missed
    llamas_f1      1.202 / 1.147 (23x, 24x)    1.025 / 0.973 (27x, 29x)    (in-process; 30x at 13:23, not here)
    llamas_cli     1.964 / 1.914 (14x, 15x)    1.538 / 1.482 (18x, 19x)    30x: missed
    tusimple       0.063 / 0.058 (93x, 101x)   0.071 / 0.067 (82x, 87x)    60x: ok
    cache_frame    8.791 / 7.887               9.105 / 10.342              <= 6.67 ms: missed (noise: alone,
                                                                           three alternations 8.2-10.2 vs 8.8-9.4)
    laneaf_sample  3.638 / 2.990               3.378 / 3.702               <= 5 ms: ok

What changed: the LLAMAS label parser converts a label's markers in one pass, the ground-truth polylines of a
batch are found in one pass, the prediction splines are fitted in one ``warnings`` context per batch, and
``LaneMarkers`` no longer converts arrays that are already right; the CLI skips numba's import-time scipy BLAS
probe (``lanebench.jit``); label masks are drawn by one ``cv2.polylines`` per lane.  What is left of
``llamas_cli`` beyond ``llamas_f1``: importing ``scipy.optimize`` / ``scipy.interpolate`` (~0.45 s, for
``linear_sum_assignment`` and FITPACK, both needed for exactness), numba and its first kernel loads (~0.5 s), the
first pass's cold caches; of ``culane_cli`` beyond ``culane_10t``: numba (~0.25 s), kernel loads (~0.2 s) and the
first pass's fresh pages (~0.2 s).

Measured 2026-12-22 15:04-15:07 (load 0.6-0.9), ``--repeat 2``, cd3ae41 and HEAD (83ff7f5) alternating twice in
one run, this script for both trees, ms per item (ratio):

    row            cd3ae41                     HEAD                        goal
    culane_10t     0.250 / 0.249 (149x, 150x)  0.236 / 0.270 (158x, 138x)  <= 0.3 ms: ok
    culane_cli     0.763 / 0.711 (49x, 52x)    0.633 / 0.653 (59x, 57x)    <= 0.5 ms: missed
    llamas_f1      0.940 / 0.903 (30x, 31x)    0.903 / 0.912 (31x, 31x)    (in-process)
    llamas_cli     1.438 / 1.421 (19x, 20x)    1.390 / 1.388 (20x, 20x)    30x: missed
    tusimple       0.053 / 0.060 (111x, 97x)   0.066 / 0.054 (88x, 108x)   60x: ok
    decode_stack   0.081 / 0.075               0.078 / 0.080               ok
    cache_frame    7.654 / 8.033               7.597 / 8.576               <= 6.67 ms: missed
    laneaf_sample  2.822 / 2.798               2.501 / 2.874               <= 5 ms: ok
    sample_fresh   6.617 / 6.723               3.225 / 3.507               <= 5 ms: ok (cd3ae41: missed)

What changed: the CLI fixes glibc's mmap / trim thresholds (``lanebench.heap``: page faults of ``evaluate culane``
37.6k -> 23.4k, of ``evaluate llamas`` 78k -> 50k), and ``network_input`` resizes its strips through one shared
buffer (``sample_fresh``: a fresh process no longer refaults the strips' pages).  What the whole-process rows pay
before the first image (three runs each between 14:52 and 15:00, user + system CPU): ``lanebench evaluate culane`` takes
0.89-0.92 s on 18 images against 1.40-1.52 s on the 2,000, ``evaluate llamas`` 0.91-0.95 s on 10 labels against
2.73-2.86 s on the 2,000; so ~0.45 ms of ``culane_cli``'s per-image figure and ~0.46 ms of ``llamas_cli``'s are
that fixed start-up (Python, numpy, numba, numba's registries and the cached kernels' loads), against budgets of
0.5 and 0.93 ms.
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
from collections.abc import Callable
from pathlib import Path

import numpy as np
from _timing import best_of, load_average

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "fixtures"
MAKE_CASES = SHARED / "official" / "make_cases.py"

# item, ms per item of the original, what was measured, goal (ratio original / lanebench, or None)
ORIGINAL: dict[str, tuple[str, float, str, float | None]] = {
    "culane_1t": ("image", 37.3, "SCNN C++ evaluate, IoU 0.5 (74.7 s / 2,000 images)", None),
    "culane_10t": ("image", 37.3, "one C++ run at IoU 0.5 (the lanebench row does 10 thresholds + 9 lists + total; "
                   "10 C++ runs would be 10x this)", 124.0),
    "culane_cli": ("image", 37.3, "one C++ run at IoU 0.5 (lanebench: the whole CLI process, 10 thresholds, "
                   "9 lists + total)", 74.6),
    "culane_laneatt": ("image", 62.2, "LaneATT culane_metric.py --official, IoU 0.5 (124.3 s / 2,000); lanebench "
                       "official scorer, IoU 0.5", 100.0),
    "llamas_f1": ("label", 27.9, "culane_metric/evaluate.py --sequential (55.8 s / 2,000 labels; lanebench "
                  "in-process)", None),
    "llamas_cli": ("label", 27.9, "culane_metric/evaluate.py --sequential (lanebench: the whole CLI process, as "
                   "the original's time is)", 30.0),
    "tusimple": ("frame", 5.82, "lane.py (16.2 s / 2,782 frames)", 60.0),
    "generate_afs": ("frame", 31.3, "LaneAF generateAFs per frame", None),
    "decode_stack": ("frame", 141.0, "LaneAF decodeAFs per frame (lanebench: one stack of 90 72x208 frames)", 564.0),
    "decode_single": ("frame", 141.0, "LaneAF decodeAFs per frame (lanebench: frame by frame)", None),
}

# rows whose goal is a time, not a ratio (issue 12, item 5): item, goal in ms per item, what is measured
ABSOLUTE: dict[str, tuple[str, float, str]] = {
    "cache_frame": ("frame", 1000 / 150, "one-worker LaneAF cache build, CULane geometry, 96 synthetic 1640x590 "
                    "JPEG frames, cv2 on one thread, fsync on (goal 150 frames/s per core)"),
    "laneaf_sample": ("frame", 5.0, "laneaf_sample of a frame just read (input image + mask + HAF/VAF), cv2 on one "
                      "thread"),
    "sample_fresh": ("frame", 5.0, "the same in a fresh process with glibc's default malloc settings (a "
                            "DataLoader worker of a Python script; the row above runs after the other rows)"),
}


def _uptime() -> str:
    return f"load average {load_average()}"


def _make_cases(args: list[str], out: Path) -> bool:
    if not MAKE_CASES.is_file():
        return False
    r = subprocess.run([sys.executable, str(MAKE_CASES), "--big", *args, "--out", str(out)], capture_output=True,
                       text=True)
    return r.returncode == 0


def _cpu(fn: Callable[[], object], repeat: int) -> float:
    return best_of(fn, repeat)[1]


def culane_rows(tmp: Path, repeat: int) -> dict[str, tuple[int, float]]:
    from lanebench.evaluators import culane

    if not _make_cases(["--only", "culane", "--culane-images", "2000"], tmp / "c"):
        return {}
    root = tmp / "c" / "culane"
    data, pred = f"{root}/data/", f"{root}/pred/mixed/"
    lst, split = f"{data}list/test.txt", f"{data}list/test_split"
    n = len(Path(lst).read_text().splitlines())
    t10 = "0.5:0.95:0.05"
    out = {"culane_1t": (n, _cpu(lambda: culane.evaluate_files(data, pred, lst), repeat)),
           "culane_10t": (n, _cpu(lambda: culane.evaluate_splits(data, pred, split, iou_thresholds=t10), repeat))}
    out["culane_laneatt"] = out["culane_1t"]
    out["culane_cli"] = (n, _cli_cpu(["culane", "--gt", data, "--pred", pred, "--split-dir", split, "--iou", t10],
                                     repeat))
    return out


def _cli_cpu(args: list[str], repeat: int) -> float:
    """CPU seconds (user + system, best of ``repeat``) of a whole ``lanebench evaluate ARGS`` child process."""
    best = float("inf")
    for _ in range(repeat):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        cmd = [sys.executable, "-m", "lanebench", "evaluate", *args]
        if subprocess.run([*cmd, "--no-progress"], capture_output=True).returncode:
            before = resource.getrusage(resource.RUSAGE_CHILDREN)  # an older CLI without --no-progress
            subprocess.run(cmd, check=True, capture_output=True)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        best = min(best, after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime)
    return best


def llamas_rows(tmp: Path, repeat: int) -> dict[str, tuple[int, float]]:
    import bench_llamas

    from lanebench.evaluators import llamas_f1

    root = tmp / "l"
    if not bench_llamas.fixture_like(root, 2000, "mixed"):
        return {}
    labels, pred = root / "labels" / "valid", root / "pred"
    return {"llamas_f1": (2000, _cpu(lambda: llamas_f1.evaluate_files(labels, pred), repeat)),
            "llamas_cli": (2000, _cli_cpu(["llamas", "--gt", str(labels), "--pred", str(pred)], repeat))}


def tusimple_rows(tmp: Path, repeat: int) -> dict[str, tuple[int, float]]:
    from lanebench.evaluators import tusimple

    if not _make_cases(["--only", "tusimple", "--tusimple-frames", "2782"], tmp / "t"):
        return {}
    gt, pred = tmp / "t" / "tusimple" / "gt.json", tmp / "t" / "tusimple" / "pred" / "mixed.json"
    n = len(gt.read_text().splitlines())
    return {"tusimple": (n, _cpu(lambda: tusimple.evaluate_files(gt_file=gt, pred_file=pred), repeat))}


def laneaf_rows(tmp: Path, repeat: int) -> dict[str, tuple[int, float]]:
    from lanebench.affinity import affinity_fields
    from lanebench.decode import decode

    out = {}
    aff = SHARED / "laneaf" / "affinity"
    masks = [np.load(p)["mask"] for p in sorted(aff.glob("*.npz"))]
    if masks:
        out["generate_afs"] = (len(masks), _cpu(lambda: [affinity_fields(m) for m in masks], repeat))
    dec = SHARED / "laneaf" / "decode"
    index = dec / "index.json"
    if index.is_file():
        cases = [c["name"] for c in json.loads(index.read_text())["cases"] if c["res"] == "culane"]
        zs = [np.load(dec / f"{name}.npz") for name in cases]
        bw = np.stack([z[f"{v}_BW"] for v in "abc" for z in zs])
        haf = np.stack([z[f"{v}_haf"] for v in "abc" for z in zs])
        vaf = np.stack([z[f"{v}_vaf"] for v in "abc" for z in zs])
        want = np.stack([z[f"{v}_out"] for v in "abc" for z in zs])
        assert np.array_equal(decode(bw, haf, vaf), want), "the stacked decode differs from the golden outputs"
        out["decode_stack"] = (len(bw), _cpu(lambda: decode(bw, haf, vaf), repeat))
        out["decode_single"] = (len(bw), _cpu(lambda: [decode(bw[i], haf[i], vaf[i]) for i in range(len(bw))],
                                              repeat))
    return out


def cache_rows(tmp: Path, repeat: int) -> dict[str, tuple[int, float]]:
    import bench_cache
    import cv2

    from lanebench.cache import build_cache, load_image
    from lanebench.cache.laneaf import LaneAFSample, laneaf_sample_config
    from lanebench.geometry import get_geometry
    from lanebench.index import iter_index

    g = get_geometry("laneaf-culane")
    root = tmp / "cache-data"
    index = bench_cache.make_index("culane", root, 96)
    frames = list(iter_index(index))
    sample = LaneAFSample(g)

    builds = iter(range(1 << 30))

    def build() -> None:  # into a new folder each time: no removal of the last build inside the clock
        build_cache(index, tmp / f"cache-{next(builds)}", sample, sample_config=laneaf_sample_config(g), workers=1,
                    shard_size=16, progress=False)

    def samples() -> None:
        for f in frames:
            image = load_image(root, f)
            t0 = time.process_time()
            sample(f, image)
            spent[0] += time.process_time() - t0

    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        out = {"cache_frame": (len(frames), _cpu(build, repeat))}
        best = float("inf")
        for _ in range(repeat):
            spent = [0.0]
            samples()
            best = min(best, spent[0])
        out["laneaf_sample"] = (len(frames), best)
    finally:
        cv2.setNumThreads(threads)
    env = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_") and k != "GLIBC_TUNABLES"}
    fresh = [float(subprocess.run([sys.executable, "-c", _FRESH_SAMPLES, str(index), str(root)], check=True, env=env,
                                  capture_output=True, text=True).stdout.split()[-1]) for _ in range(repeat)]
    out["sample_fresh"] = (len(frames), min(fresh))
    return out


# sample_fresh's child: the frames of the index read first, then laneaf_sample of each, CPU seconds summed
_FRESH_SAMPLES = """
import sys, time
from pathlib import Path
import cv2
from lanebench.cache import load_image
from lanebench.cache.laneaf import LaneAFSample
from lanebench.geometry import get_geometry
from lanebench.index import iter_index
cv2.setNumThreads(1)
index, root = Path(sys.argv[1]), Path(sys.argv[2])
frames = list(iter_index(index))
sample = LaneAFSample(get_geometry("laneaf-culane"))
spent = 0.0
for f in frames:
    image = load_image(root, f)
    t0 = time.process_time()
    sample(f, image)
    spent += time.process_time() - t0
print(spent)
"""


SECTIONS = {"culane": culane_rows, "llamas": llamas_rows, "tusimple": tusimple_rows, "laneaf": laneaf_rows,
            "cache": cache_rows}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=2)
    p.add_argument("--only", nargs="*", choices=sorted(SECTIONS), default=None)
    args = p.parse_args(argv)
    print(f"start: {_uptime()}, {os.cpu_count()} CPUs, {time.strftime('%Y-%m-%d %H:%M:%S')}")
    got: dict[str, tuple[int, float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.only or SECTIONS:
            got.update(SECTIONS[name](Path(tmp), args.repeat))
    print(f"{'row':<15} {'items':>6} {'CPU s':>7} {'ms/item':>8} {'orig ms':>8} {'ratio':>7} {'goal':>6}  original")
    for key, (item, orig_ms, what, goal) in ORIGINAL.items():
        if key not in got:
            print(f"{key:<15} {'-':>6}  (inputs absent)")
            continue
        n, cpu = got[key]
        ms = 1000 * cpu / n
        ratio = orig_ms / ms
        g = "" if goal is None else f"{goal:.0f}x"
        mark = "" if goal is None else (" ok" if ratio >= goal else " MISSED")
        print(f"{key:<15} {n:>6} {cpu:>7.3f} {ms:>8.3f} {orig_ms:>8.2f} {ratio:>6.1f}x {g:>6}{mark}  "
              f"per {item}: {what}")
    for key, (item, goal_ms, what) in ABSOLUTE.items():
        if key not in got:
            print(f"{key:<15} {'-':>6}  (not run)")
            continue
        n, cpu = got[key]
        ms = 1000 * cpu / n
        print(f"{key:<15} {n:>6} {cpu:>7.3f} {ms:>8.3f} {'-':>8} {'-':>7} {goal_ms:>4.2f}ms"
              f"{' ok' if ms <= goal_ms else ' MISSED'}  per {item}: {what}")
    print(f"end: {_uptime()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
