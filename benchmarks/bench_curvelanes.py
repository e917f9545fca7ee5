"""CurveLanes evaluator speed: lanebench's LaneMetricCore against CondLaneNet's own metric, on the fixture set.

Run: ``.venv/bin/python benchmarks/bench_curvelanes.py [--fixtures DIR] [--condlanenet DIR] [--repeat R]``

The data: ``../shared/fixtures/curvelanes`` (114 images of the three CurveLanes sizes, 31 prediction variants);
the variants on which the original crashes (``dup_consecutive_points``, ``three_points``) are left out, so 29
variants, 3,306 image pairs.  lanebench runs ``evaluate_files(impl="condlanenet")`` (reading the JSON labels and
predictions as CondLaneNet reads its ``.lines.txt`` files, scoring, summing), best of R, once at IoU 0.5 and once
at ten thresholds 0.50:0.95 in the same pass.

The original: with ``--condlanenet DIR`` (``DIR`` holding CondLaneNet's ``lane_metric.py`` and ``common.py``, i.e.
``tools/condlanenet`` of aliyun/conditional-lane-detection, unmodified) the script converts every label to the
``.lines.txt`` that ``prepare_labels`` writes and times ``parse_anno`` + ``LaneMetricCore.__call__`` over the list
as ``test_curvelanes.py`` runs them (one pass, it is slow), checking that both give the same TP/P/G.  Without it,
the ratio is taken against the original's time recorded below on the machine named there.

The ratio that counts is the CPU one: this machine is shared, and the wall clock of a run depends on what else
runs (the original's 4-minute pass sees another load than lanebench's seconds).

Recorded on 2 shared cores of an AMD EPYC (Python 3.11.7, numpy 2.4.6, scipy 1.17.1, opencv-python 5.1.0; other
jobs running, load average 5.8 at the start, 9 during the original's pass; 2026-12-22), with
``tools/condlanenet/{lane_metric,common}.py`` of aliyun/conditional-lane-detection@c57b242 in ``/tmp/orig_lmc``
(the output lines wrapped as the script prints them now)::

    $ .venv/bin/python benchmarks/bench_curvelanes.py --condlanenet /tmp/orig_lmc --repeat 3
    load average 5.81; 29 variants, 3306 image pairs
    lanebench condlanenet, IoU 0.5:            3.336 s wall,   3.037 s CPU (1.009 ms per image)
    lanebench condlanenet, 10 IoU in 1 pass:   3.300 s wall,   3.196 s CPU (0.998 ms per image)
    CondLaneNet LaneMetricCore, IoU 0.5:     255.794 s wall,  87.559 s CPU (measured now)
      counts identical on every variant
    speed-up at one threshold: 76.7x wall, 28.8x CPU (target 20x)
      ten thresholds (the original needs a run per threshold): 274.0x CPU
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import sys
import tempfile
import time
from pathlib import Path

from _timing import best_of

REPO = Path(__file__).resolve().parents[1]
TARGET = 20.0
#: (wall, CPU) seconds CondLaneNet's parse_anno + LaneMetricCore took for the 29 variants on the machine in the
#: docstring, or None.
RECORDED_ORIGINAL_S: tuple[float, float] | None = (255.794, 87.559)


def _write_lines_txt(label: Path, dst: Path) -> None:
    """The text prepare_labels writes for one label: str(value) and a space per value, a newline between lanes."""
    lines = json.loads(label.read_text())["Lines"]
    rows = ["".join(f"{v} " for p in lane for v in (p["x"], p["y"])) for lane in lines]
    dst.write_text("\n".join(rows))


def run_original(folder: str, gt: Path, pred: Path, sizes: dict, work: Path
                 ) -> tuple[float, float, tuple[int, int, int]]:
    """Wall and CPU seconds of CondLaneNet's parse_anno + LaneMetricCore over the list, and its (TP, P, G)."""
    sys.path.insert(0, folder)
    try:
        metric = importlib.import_module("lane_metric")
        common = importlib.import_module("common")
    finally:
        sys.path.pop(0)
    names = [Path(r.strip()).stem for r in (gt / "valid" / "valid.txt").read_text().splitlines() if r.strip()]
    items = []
    for n in names:
        g, p = work / f"{n}.jpg", work / f"{n}.pred.jpg"
        _write_lines_txt(gt / "valid" / "labels" / f"{n}.lines.json", work / f"{n}.lines.txt")
        pf = pred / f"{n}.lines.json"
        if pf.is_file():
            _write_lines_txt(pf, work / f"{n}.pred.lines.txt")
        else:
            (work / f"{n}.pred.lines.txt").write_text("")
        items.append((n, str(g), str(p)))
    t0, c0 = time.perf_counter(), time.process_time()
    core = metric.LaneMetricCore(eval_width=224, eval_height=224, iou_thresh=0.5, lane_width=5)
    for n, g, p in items:
        w, h = sizes[n]
        shape = {"height": h, "width": w}
        anno = common.parse_anno(g)
        lanes = [lane for lane in common.parse_anno(p) if len(lane) > 1]  # adjust_result's filter
        core({"Lines": anno, "Shape": shape}, {"Lines": lanes, "Shape": shape})
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    s = core.summary()
    return seconds, cpu, (sum(r["hit_num"] for r in core.result_record), s["pr_num"], s["gt_num"])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fixtures", default=str(REPO.parent / "shared" / "fixtures" / "curvelanes"))
    ap.add_argument("--condlanenet", help="folder with CondLaneNet's lane_metric.py and common.py (time the original)")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)

    import warnings

    from lanebench.evaluators import curvelanes as ev

    fx = Path(args.fixtures)
    gt = fx / "cases" / "gt"
    sizes = json.loads((gt / "image_sizes.json").read_text())
    variants = [v for v in json.loads((fx / "cases" / "cases.json").read_text())["variants"]
                if "error" not in json.loads((fx / "expected" / f"{v}.json").read_text())["condlanenet"]["iou_0.5"]]
    ev.evaluate_files(gt, fx / "cases" / "pred" / variants[0], image_sizes=gt / "image_sizes.json")  # imports

    def ours(thresholds):
        return [ev.evaluate_files(gt, fx / "cases" / "pred" / v, iou_thresholds=thresholds,
                                  image_sizes=gt / "image_sizes.json") for v in variants]

    one, one_cpu = best_of(lambda: ours((0.5,)), args.repeat)
    ten, ten_cpu = best_of(lambda: ours("0.5:0.95:0.05"), args.repeat)
    results = {v: r.get(0.5) for v, r in zip(variants, ours((0.5,)), strict=True)}
    pairs = 114 * len(variants)
    print(f"load average {os.getloadavg()[0]:.2f}; {len(variants)} variants, {pairs} image pairs")
    print(f"lanebench condlanenet, IoU 0.5:          {one:7.3f} s wall, {one_cpu:7.3f} s CPU "
          f"({1e3 * one / pairs:.3f} ms per image)")
    print(f"lanebench condlanenet, 10 IoU in 1 pass: {ten:7.3f} s wall, {ten_cpu:7.3f} s CPU "
          f"({1e3 * ten / pairs:.3f} ms per image)")
    if args.condlanenet:
        total = total_cpu = 0.0
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the original divides 0 by 0 on purpose-less inputs (RuntimeWarning)
            for v in variants:
                with tempfile.TemporaryDirectory() as tmp:
                    sec, cpu, counts = run_original(args.condlanenet, gt, fx / "cases" / "pred" / v, sizes,
                                                    Path(tmp))
                c = results[v]
                if counts != (c.tp, c.pred_lanes, c.gt_lanes):
                    print(f"MISMATCH {v}: original {counts}, lanebench {(c.tp, c.pred_lanes, c.gt_lanes)}")
                    return 1
                total += sec
                total_cpu += cpu
        source = "measured now"
    elif RECORDED_ORIGINAL_S is not None:
        (total, total_cpu), source = RECORDED_ORIGINAL_S, "recorded (see the docstring's machine)"
    else:
        print("pass --condlanenet DIR to time the original")
        return 0
    print(f"CondLaneNet LaneMetricCore, IoU 0.5:     {total:7.3f} s wall, {total_cpu:7.3f} s CPU ({source})")
    if args.condlanenet:
        print("  counts identical on every variant")
    print(f"speed-up at one threshold: {total / one:.1f}x wall, {total_cpu / one_cpu:.1f}x CPU (target "
          f"{TARGET:.0f}x)")
    print(f"  ten thresholds (the original needs a run per threshold): {10 * total_cpu / ten_cpu:.1f}x CPU")
    return 0 if total_cpu / one_cpu >= TARGET else 1


if __name__ == "__main__":
    sys.exit(main())
