"""CULane evaluator speed: synthetic CULane-like test set in the native layout, 10 IoU thresholds, all categories.

Run: ``.venv/bin/python benchmarks/bench_evaluator_culane.py [--images N] [--repeat R]`` (also the ``culane``
section of ``benchmarks/bench_evaluators.py``).

The data: N images (default 2,000) of 1640 x 590, each with 4 ground-truth lanes of CULane's shape (points every
10 rows from row 590 up towards a vanishing point near row 285, the outer lanes flat and leaving the image at the
sides: about 28 points and 700 drawn vertices per lane, as the real labels in ``../shared/fixtures/real/culane``),
predictions = GT + a per-lane offset and per-point noise (some lanes shifted by 12-18 px, 10 % dropped, 15 % of
images with an extra lane), written as ``.lines.txt`` with ``list/test.txt`` and the nine ``list/test_split``
lists.  The official
C++ takes 15-20 ms per image for ONE threshold on one core here (``../shared/specs/evaluators.md``); the target is
1.5 ms per image per core for 10 thresholds and all categories.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np
from _timing import best_of

CATEGORIES = ("normal", "crowd", "hlight", "shadow", "noline", "arrow", "curve", "cross", "night")
TARGET_MS = 1.5


def _line(xs: np.ndarray, ys: np.ndarray) -> str:
    return " ".join(f"{x:.5g} {y:.0f}" for x, y in zip(xs, ys, strict=True)) + " \n"


def write_test_set(root: Path, n: int = 2000, *, seed: int = 0) -> Path:
    """A CULane-like test set under ``root`` (``data/`` GT with lists, ``pred/`` predictions)."""
    rng = np.random.default_rng(seed)
    test, split = [], {c: [] for c in CATEGORIES}
    for k in range(n):
        rel = f"driver_{(37, 100, 193)[k % 3]}_30frame/{k // 30:05d}.MP4/{(k % 30) * 30:05d}"
        test.append(f"/{rel}.jpg\n")
        split[CATEGORIES[k % 9]].append(f"{rel}.jpg\n")
        gt, pred = [], []
        # lanes converge to a vanishing point near (820, 285) like CULane's (whose labels have a median |dx/dy|
        # of 2.2, up to 4.4, a median length of 700 px, and leave the image at the sides)
        vx, vy = 820 + rng.uniform(-80, 80), rng.uniform(265, 300)
        for x_bottom in (-650.0, 280.0, 1360.0, 2290.0):
            xb = x_bottom + rng.uniform(-120, 120)
            ys = np.arange(590.0, vy + 8, -10.0)
            t = (590.0 - ys) / (590.0 - vy)  # 0 at the bottom row, 1 at the vanishing point
            xs = xb + (vx - xb) * t + rng.uniform(-60, 60) * t * (1 - t)
            keep = (xs > -40) & (xs < 1680)
            xs, ys = xs[keep], ys[keep]
            if len(xs) < 2:
                continue
            gt.append(_line(xs, ys))
            if rng.random() < 0.1:
                continue
            px = xs + rng.normal(0, 2) + rng.normal(0, 1.0, len(xs)) + rng.choice([0.0, 0.0, 0.0, 12.0, -18.0])
            pred.append(_line(px, ys))
        if rng.random() < 0.15:
            ys = np.arange(590.0, 330.0, -10.0)
            pred.append(_line(rng.uniform(100, 1500) + rng.uniform(-1, 1) * (590 - ys), ys))
        for sub, lines in (("data", gt), ("pred", pred)):
            f = root / sub / f"{rel}.lines.txt"
            f.parent.mkdir(parents=True, exist_ok=True)
            f.write_text("".join(lines))
    lists = root / "data" / "list"
    (lists / "test_split").mkdir(parents=True, exist_ok=True)
    (lists / "test.txt").write_text("".join(test))
    for i, c in enumerate(CATEGORIES):
        (lists / "test_split" / f"test{i}_{c}.txt").write_text("".join(split[c]))
    return root


def bench_evaluators(repeat: int = 3, n: int = 2000) -> list[tuple[str, int, tuple[float, float], float | None]]:
    """Rows ``(what, images, (wall s, CPU s), target s)`` for the CULane evaluator."""
    from lanebench.converters import culane as conv
    from lanebench.evaluators import culane

    t10 = "0.5:0.95:0.05"
    with tempfile.TemporaryDirectory() as tmp:
        root = write_test_set(Path(tmp), n)
        data, pred = f"{root}/data/", f"{root}/pred/"
        lst, split_dir = f"{data}list/test.txt", f"{data}list/test_split"
        gt_frames = [f.replace(attrs={**f.attrs, "category": CATEGORIES[k % 9]})
                     for k, f in enumerate(conv.read_dataset(data, list_path=lst))]
        pred_frames = list(conv.read_dataset(pred, list_path=lst))
        r = culane.evaluate_splits(data, pred, split_dir, iou_thresholds=t10)
        a = culane.evaluate_files(data, pred, lst, iou_thresholds=t10)
        b = culane.evaluate(gt_frames, pred_frames, iou_thresholds=t10)
        assert a.get("total", 0.5) == r.get("total", 0.5) == b.get("total", 0.5), "runners disagree"
        target = TARGET_MS * n / 1000
        rows = [
            ("evaluate_files, 1 threshold (the C++'s job)", n,
             best_of(lambda: culane.evaluate_files(data, pred, lst), repeat), None),
            ("evaluate_files, 10 thresholds", n,
             best_of(lambda: culane.evaluate_files(data, pred, lst, iou_thresholds=t10), repeat), target),
            ("evaluate_splits, 9 lists + total, 10 thresholds", n,
             best_of(lambda: culane.evaluate_splits(data, pred, split_dir, iou_thresholds=t10), repeat), target),
            ("evaluate (frames in memory), 10 thresholds", n,
             best_of(lambda: culane.evaluate(gt_frames, pred_frames, iou_thresholds=t10), repeat), target),
            ("evaluate_splits, 10 thresholds, workers=2 (wall)", n,
             best_of(lambda: culane.evaluate_splits(data, pred, split_dir, iou_thresholds=t10, workers=2), repeat),
             target / 2),
        ]
    c = r.get("total", 0.5)
    print(f"CULane-like test set: {n} images x 4 GT lanes; total@0.5 TP {c.tp} FP {c.fp} FN {c.fn} "
          f"F1 {c.f1:.4f}, mF1 {r.mf1():.4f}, F1@75 {r.f1('total', 0.75):.4f}; the official C++: 15-20 ms per image "
          "for one threshold on one core (specs/evaluators.md)")
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--images", type=int, default=2000)
    p.add_argument("--repeat", type=int, default=3)
    args = p.parse_args(argv)
    rows = bench_evaluators(args.repeat, args.images)
    width = max(len(r[0]) for r in rows)
    print(f"{'culane evaluator':<{width}}  {'images':>6}  {'wall s':>7}  {'CPU s':>6}  {'ms/img':>7}  "
          f"{'CPU ms/img':>10}  {'target s':>8}  ok")
    for what, n, (sec, cpu), target in rows:
        ok = "" if target is None else ("yes" if sec <= target else ("CPU only" if cpu <= target else "NO"))
        tgt = "" if target is None else f"{target:.2f}"
        print(f"{what:<{width}}  {n:>6}  {sec:>7.3f}  {cpu:>6.3f}  {1000 * sec / n:>7.3f}  {1000 * cpu / n:>10.3f}  "
              f"{tgt:>8}  {ok}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
