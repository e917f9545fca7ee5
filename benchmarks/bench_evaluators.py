"""Evaluator speed against the issue's targets, one section per benchmark.

Run: ``.venv/bin/python benchmarks/bench_evaluators.py [--repeat R] [--only NAME]``.

Each section is one entry of :data:`SECTIONS`: a name and a function ``(repeat) -> rows`` with rows
``(what, frames, (wall seconds, CPU seconds), target_seconds or None)``, each the best of ``repeat`` runs (the
CPU time is printed too because the machine may be shared: on an idle machine wall = CPU for these
single-threaded steps).  A section makes its own
input (synthetic files in a temporary folder; the real templates of ``../shared/fixtures`` where they help).  To add
a benchmark, write ``bench_<name>(repeat)`` and append ``("<name>", bench_<name>)`` to :data:`SECTIONS`.

TuSimple: a 2,782-frame test set like the real one (the real test template's raw_file and h_samples when present;
2-6 GT lanes of integer x, predictions = GT + noise with dropped and extra lanes, a few over 200 ms).  The official
``lane.py`` takes about 7 s on it here (``../shared/specs/evaluators.md``); targets: 0.3 s in-process, 1.5 s from the
command line including Python start-up.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
from _timing import best_of

Row = tuple[str, int, tuple[float, float], "float | None"]
REPO = Path(__file__).resolve().parents[1]
TUSIMPLE_TEMPLATE = REPO.parent / "shared" / "fixtures" / "real" / "tusimple" / "test_set" / "test_tasks_0627.json"


# ---------------------------------------------------------------------------------------------------- TuSimple
def tusimple_test_set(n: int = 2782, *, seed: int = 0) -> tuple[list[dict], list[dict]]:
    """GT and prediction records of a TuSimple-like test set (``n`` frames; the real template's rows if present)."""
    rng = np.random.default_rng(seed)
    if TUSIMPLE_TEMPLATE.is_file() and n <= 2782:
        template = [json.loads(line) for line in TUSIMPLE_TEMPLATE.read_text().splitlines()[:n]]
        names, rows_of = [t["raw_file"] for t in template], [t["h_samples"] for t in template]
    else:
        names = [f"clips/0530/{1492626047222176976 + k}_0/20.jpg" for k in range(n)]
        rows_of = [list(range(160, 720, 10))] * n
    gts, preds = [], []
    for name, rows in zip(names, rows_of, strict=True):
        h = np.asarray(rows, dtype=np.float64)
        lanes = []
        for _ in range(int(rng.choice([2, 3, 4, 4, 4, 5, 6]))):
            x = np.round(rng.uniform(200, 1100) + rng.uniform(-1.5, 1.5) * (h - 400))
            top = int(rng.integers(0, h.size // 3))
            x[:top] = -2
            x[(x < 0) | (x >= 1280)] = -2
            lanes.append(x)
        gts.append({"raw_file": name, "lanes": [x.astype(int).tolist() for x in lanes], "h_samples": rows})
        pred = []
        for x in lanes:
            if rng.random() < 0.1:
                continue
            p = np.where(x >= 0, np.round(x + rng.normal(0, 6, x.size)), -2)
            pred.append(p.astype(int).tolist())
        if rng.random() < 0.1:
            pred.append(np.round(rng.uniform(0, 1280) + np.zeros(h.size)).astype(int).tolist())
        run_time = float(rng.uniform(5, 50)) if rng.random() > 0.01 else 250.0
        preds.append({"raw_file": name, "lanes": pred, "run_time": run_time})
    return gts, preds


def _cli_command(gt: Path, pred: Path) -> list[str]:
    """``lanebench evaluate tusimple`` as a subprocess (through a parser built here while the CLI lacks it)."""
    from lanebench.cli import COMMANDS

    if "evaluate" in COMMANDS:
        return [sys.executable, "-m", "lanebench", "evaluate", "tusimple", "--gt", str(gt), "--pred", str(pred)]
    code = ("import argparse, sys; from lanebench.commands import evaluate; p = argparse.ArgumentParser(); "
            "s = p.add_subparsers(dest='command'); evaluate.add_parser(s); a = p.parse_args(sys.argv[1:]); "
            "sys.exit(a.func(a))")
    return [sys.executable, "-c", code, "evaluate", "tusimple", "--gt", str(gt), "--pred", str(pred)]


def bench_tusimple(repeat: int) -> list[Row]:
    """In-process and command-line times for a 2,782-frame TuSimple test set."""
    from lanebench.converters import tusimple as conv
    from lanebench.evaluators import tusimple

    gts, preds = tusimple_test_set()
    n = len(gts)
    with tempfile.TemporaryDirectory() as tmp:
        gt_file, pred_file = Path(tmp) / "test_label.json", Path(tmp) / "pred.json"
        gt_file.write_text("".join(json.dumps(r) + "\n" for r in gts))
        pred_file.write_text("".join(json.dumps(r) + "\n" for r in preds))
        gt_frames = list(conv.read_label_file(gt_file))
        pred_frames = list(conv.read_label_file(pred_file, h_samples={g["raw_file"]: g["h_samples"] for g in gts}))
        a = tusimple.evaluate_files(gt_file, pred_file)
        b = tusimple.evaluate(gt_frames, pred_frames)
        assert (a.accuracy, a.fp, a.fn) == (b.accuracy, b.fp, b.fn), "files and frames disagree"
        cmd = _cli_command(gt_file, pred_file)
        env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
        subprocess.run(cmd, check=True, capture_output=True, env=env)  # warm the page cache
        rows: list[Row] = [
            ("evaluate_files (read both files + score)", n,
             best_of(lambda: tusimple.evaluate_files(gt_file, pred_file), repeat), 0.3),
            ("evaluate (frames already read)", n, best_of(lambda: tusimple.evaluate(gt_frames, pred_frames), repeat),
             None),
            ("lanebench evaluate tusimple (incl. start-up)", n,
             best_of(lambda: subprocess.run(cmd, check=True, capture_output=True, env=env), repeat), 1.5),
        ]
    print(f"TuSimple test set: {n} frames, Accuracy {a.accuracy:.4f}, FP {a.fp:.4f}, FN {a.fn:.4f}; "
          f"official lane.py: ~6.9 s on this machine's 2 cores (specs/evaluators.md)")
    return rows


# ------------------------------------------------------------------------------------------------------ LLAMAS
def bench_llamas(repeat: int) -> list[Row]:
    """LLAMAS lane F1 / regression / segmentation on 2,000 labels (see ``bench_llamas.py``)."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import bench_llamas as llamas_bench

    return llamas_bench.bench_evaluators(repeat)


# ---------------------------------------------------------------------------------------------------- CULane
def bench_culane(repeat: int) -> list[Row]:
    """A 2,000-image CULane-like test set (4 GT lanes each), 10 IoU thresholds, all categories; the official C++
    takes 15-20 ms per image for one threshold here.  Target 1.5 ms per image per core.  Details and the data
    generator: ``benchmarks/bench_evaluator_culane.py``."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import bench_evaluator_culane as culane_bench

    return culane_bench.bench_evaluators(repeat)


def _culane_lanes(data: Path, pred: Path, lst: Path, limit: int) -> list[tuple[list, list]]:
    """The interpolated (predictions, annotations) of the first ``limit`` images that have both (LaneATT's way)."""
    from lanebench.evaluators import culane_laneatt as la

    lines = la.read_list(lst)[:limit]
    out = []
    for p, a in zip(la.lane_file_paths(pred, lines), la.lane_file_paths(data, lines), strict=True):
        pl, ga = la.read_lane_file(p)[0], la.read_lane_file(a)[0]
        if pl and ga:
            out.append(([la.interpolate(x) for x in pl], [la.interpolate(x) for x in ga]))
    return out


def _laneatt_raster_loop(images: list[tuple[list, list]]) -> list[np.ndarray]:
    """LaneATT's discrete_cross_iou as written: each lane drawn on a full (590, 1640, 3) image, pixel sums."""
    import cv2

    def draw(lane: np.ndarray) -> np.ndarray:
        img = np.zeros((590, 1640, 3), dtype=np.uint8)
        pts = lane.astype(np.int32)
        for p1, p2 in zip(pts[:-1], pts[1:], strict=True):
            cv2.line(img, (int(p1[0]), int(p1[1])), (int(p2[0]), int(p2[1])), (255, 255, 255), thickness=30)
        return img > 0

    out = []
    for pred, gt in images:
        xs, ys = [draw(p) for p in pred], [draw(g) for g in gt]
        out.append(np.array([[(x & y).sum() / (x | y).sum() for y in ys] for x in xs]))
    return out


def _laneatt_shapely_loop(images: list[tuple[list, list]]) -> list[np.ndarray]:
    """LaneATT's continuous_cross_iou as written: one shapely call per lane and per pair."""
    from shapely.geometry import LineString, Polygon

    image = Polygon([(0, 0), (0, 589), (1639, 589), (1639, 0)])
    out = []
    for pred, gt in images:
        xs = [LineString(p).buffer(distance=15.0, cap_style=1, join_style=2).intersection(image) for p in pred]
        ys = [LineString(g).buffer(distance=15.0, cap_style=1, join_style=2).intersection(image) for g in gt]
        out.append(np.array([[x.intersection(y).area / x.union(y).area for y in ys] for x in xs]))
    return out


def bench_culane_impls(repeat: int, n: int = 400) -> list[Row]:
    """The three CULane scorers on the same CULane-like test set (``bench_evaluator_culane.write_test_set``):
    the official C++ semantics, LaneATT's raster IoU and its shapely ("continuous") IoU, end to end; then the IoU
    step alone, lanebench's way beside the original's own loops on the same interpolated lanes (the shapely array
    functions must beat the per-pair loop, the cropped masks the full-image drawing).  Target for the LaneATT
    runners: the original script, 102-119 s for 3,000 images sequential (34 ms per image, specs/evaluators.md)."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import bench_evaluator_culane as culane_bench

    from lanebench.evaluators import culane, culane_laneatt
    from lanebench.evaluators.culane_continuous import continuous_ious_many

    with tempfile.TemporaryDirectory() as tmp:
        root = culane_bench.write_test_set(Path(tmp), n)
        data, pred, lst = root / "data", root / "pred", root / "data" / "list" / "test.txt"
        results = {"official": culane.evaluate_files(f"{data}/", f"{pred}/", lst)}
        for impl in culane_laneatt.IMPLS:
            results[impl] = culane_laneatt.evaluate_files(data, pred, lst, impl=impl)
        images = _culane_lanes(data, pred, lst, n)
        few = images[:60]
        vec = continuous_ious_many(images)
        assert all((a == m).all() for a, (m, _) in zip(_laneatt_shapely_loop(images), vec, strict=True)), \
            "the shapely arrays disagree with the per-pair loop"
        mine = [culane_laneatt.raster_ious(p, g)[0] for p, g in few]
        assert all((a == b).all() for a, b in zip(_laneatt_raster_loop(few), mine, strict=True)), \
            "the cropped masks disagree with the full-image drawing"
        original = 0.034 * n
        rows: list[Row] = [
            ("official (C++ semantics): evaluate_files", n,
             best_of(lambda: culane.evaluate_files(f"{data}/", f"{pred}/", lst), repeat), None),
            ("laneatt (raster IoU): evaluate_files", n,
             best_of(lambda: culane_laneatt.evaluate_files(data, pred, lst, impl="laneatt"), repeat), original),
            ("continuous (shapely IoU): evaluate_files", n,
             best_of(lambda: culane_laneatt.evaluate_files(data, pred, lst, impl="continuous"), repeat), original),
        ]
        loop_shp = best_of(lambda: _laneatt_shapely_loop(images), max(1, repeat // 2))
        loop_ras = best_of(lambda: _laneatt_raster_loop(few), 1)
        rows += [
            ("  IoU step: shapely array functions (lanebench)", len(images),
             best_of(lambda: continuous_ious_many(images), repeat), loop_shp[0]),
            ("  IoU step: shapely per-pair loop (the original's)", len(images), loop_shp, None),
            ("  IoU step: cropped cv2 masks (lanebench)", len(few),
             best_of(lambda: [culane_laneatt.raster_ious(p, g) for p, g in few], repeat), loop_ras[0]),
            ("  IoU step: full-image draw_lane (the original's)", len(few), loop_ras, None),
        ]
    print(f"CULane-like test set: {n} images x 4 GT lanes, IoU > 0.5: " + ", ".join(
        f"{impl} TP {r.get().tp} FP {r.get().fp} FN {r.get().fn} F1 {r.get().f1:.4f}" for impl, r in results.items()))
    return rows


#: One entry per benchmark: (name, function (repeat) -> rows).
SECTIONS: list[tuple[str, Callable[[int], list[Row]]]] = [
    ("tusimple", bench_tusimple),
    ("culane", bench_culane),
    ("culane_impls", bench_culane_impls),
    ("llamas", bench_llamas),
]


def format_table(title: str, rows: list[Row]) -> str:
    """Rows as a readable table with ms per frame and the target."""
    width = max(len(r[0]) for r in rows)
    lines = [f"{title:<{width}}  {'frames':>6}  {'wall s':>7}  {'CPU s':>6}  {'ms/frame':>8}  {'target s':>8}  ok",
             "-" * (width + 54)]
    for what, n, (sec, cpu), target in rows:
        ok = "" if target is None else ("yes" if sec <= target else ("CPU only" if cpu <= target else "NO"))
        tgt = "" if target is None else f"{target:.2f}"
        lines.append(f"{what:<{width}}  {n:>6}  {sec:>7.3f}  {cpu:>6.3f}  {1000 * sec / n:>8.3f}  {tgt:>8}  {ok}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the sections and print one table each."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=5, help="runs per step (the best is reported)")
    p.add_argument("--only", choices=[name for name, _ in SECTIONS], help="run one section only")
    args = p.parse_args(argv)
    for name, fn in SECTIONS:
        if args.only and name != args.only:
            continue
        print(format_table(f"{name} evaluator", fn(args.repeat)))
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
