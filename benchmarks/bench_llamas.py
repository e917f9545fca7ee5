"""LLAMAS speed: the converter (frames/s) and the three evaluators, against the official scripts' times here.

Run: ``.venv/bin/python benchmarks/bench_llamas.py [--labels N] [--repeat R] [--only converter|evaluators]``.
``bench_evaluators.py`` and ``bench_converters.py`` run the same functions as their ``llamas`` sections.

Input: ``N`` (default 2,000) label files in a temporary folder, in the dataset layout
(``labels/valid/<sequence>/<timestamp>.json``), with ``.lines.txt`` predictions beside them:

* ``fixture-like``: the 24 synthetic labels of ``../shared/fixtures/official/cases/llamas`` repeated under new
  names, with their ``gt_exact`` and ``mixed`` predictions -- the inputs the official times below were taken on
  (``../shared/fixtures/official/expected/timing.tsv``: 37.4 s and 32.9 s for 2,000 labels with
  ``culane_metric/evaluate.py --sequential``, 5.7 s for ``lane_regression/evaluate.py``);
* ``synthetic``: labels drawn by ``lanebench.synth`` (bigger than the fixtures: ~110 markers each), predictions
  = the ground-truth lanes every 5th row, shifted by noise, 10 % of the lanes left out.

Target (lane F1): at least 10 times faster than the official script, i.e. at most 1/10 of its time (scaled to the
number of labels).  Because the official times were taken at another moment, the section also runs the original's
steps written out literally (:func:`literal_f1`: same counts, asserted) and lanebench on the same 200 labels,
interleaved, and prints that same-moment speed-up.  CPU seconds are this process's; the worker processes of the
2-worker rows are not counted (on a machine whose cores are busy, workers cannot help).
"""

from __future__ import annotations

import argparse
import importlib
import json
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np
from _timing import best_of

REPO = Path(__file__).resolve().parents[1]
CASES = REPO.parent / "shared" / "fixtures" / "official" / "cases" / "llamas"
REAL_LABEL = REPO.parent / "shared" / "fixtures" / "real" / "llamas" / "benchmarks_website_pipeline" / \
    "1419287247_0942030000.json"
OFFICIAL_F1 = {"gt_exact": 37.4, "mixed": 32.9}  # s for 2,000 labels, timing.tsv
OFFICIAL_REGRESSION = 5.7

Row = tuple[str, int, tuple[float, float], "float | None"]


# ---------------------------------------------------------------------------------------------------------- data
def fixture_like(root: Path, n: int, variant: str) -> bool:
    """``n`` labels repeated from the fixture cases, with the ``variant`` predictions; False when absent."""
    labels = sorted((CASES / "labels" / "valid").glob("*/*.json"))
    if not labels or not (CASES / "pred" / variant).is_dir():
        return False
    for k in range(n):
        src = labels[k % len(labels)]
        seq, name = f"images-bench-{k // 100:03d}", f"{src.stem}_{k:05d}"
        (root / "labels" / "valid" / seq).mkdir(parents=True, exist_ok=True)
        (root / "pred" / seq).mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src, root / "labels" / "valid" / seq / f"{name}.json")
        shutil.copyfile(CASES / "pred" / variant / src.parent.name / f"{src.stem}.lines.txt",
                        root / "pred" / seq / f"{name}.lines.txt")
    return True


def synthetic(root: Path, n: int, *, seed: int = 0) -> list:
    """``n`` lanebench.synth labels (no images) and noisy predictions; returns the ground-truth frames."""
    from lanebench.converters import llamas as conv
    from lanebench.synth.base import frame_rng

    gen = importlib.import_module("lanebench.synth.generate")
    fmt = gen.format_module("llamas")
    rng = np.random.default_rng(seed + 1)
    frames, preds = [], []
    for spec in gen.plan_frames("llamas", frames=n, seed=seed, splits={"valid": n}):
        draw = frame_rng(seed, fmt.DATASET, spec.split, spec.index)  # as lanebench.synth draws a frame (no image)
        scene = gen.sample_scene(draw, fmt.PROFILE, spec.category, max_lines=spec.info.get("max_lines"))
        frame, native = fmt.label(scene, spec, draw)
        path = root / native["label_path"]
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(native["text"])
        frames.append(frame)
        lanes = []
        for lane, attrs in zip(frame.lanes, frame.lane_attrs, strict=True):
            pts = lane[lane[:, 1] >= 300][::5].copy()
            if attrs["lane_id"] in ("l1", "l0", "r0", "r1") and len(pts) >= 2 and rng.random() > 0.1:
                pts[:, 0] += rng.normal(0, 3) + rng.normal(0, 1, len(pts))
                lanes.append(pts)
        preds.append(frame.replace(lanes=lanes))
    conv.write_predictions(preds, root / "pred")
    return frames


# ------------------------------------------------------------------------------------- the original, literally
def literal_f1(label_dir: Path, pred_dir: Path) -> tuple[int, int, int]:
    """The official lane F1 written out step by step as the original does it (Python row lists, one ``cv2.line``
    per segment on full-size images, full-image boolean masks): a same-machine, same-moment yardstick."""
    import cv2
    from scipy.interpolate import splev, splprep
    from scipy.optimize import linear_sum_assignment

    def lane_values(markers: list[dict]) -> list[float]:
        usable = [m for m in markers if m["ps"][1] != m["pe"][1] and m["ps"][0] != m["pe"][0]]
        best = min(usable, key=lambda m: m["wz"])
        if best["wz"] >= 0:
            (sx, sy), (ex, ey) = best["ps"], best["pe"]
            zero_x = sx + (716 - sy) * (ex - sx) / (ey - sy)
            if zero_x < 0:
                pt = (0, sy - sx * (ey - sy) / (ex - sx))
            elif zero_x > 1276:
                pt = (1276, sy + (1276 - sx) * (ey - sy) / (ex - sx))
            else:
                pt = (zero_x, 716)
            markers = [{"ps": (int(round(pt[0])), int(round(pt[1]))), "pe": best["ps"]}, *markers]
        rows: list = [[] for _ in range(717)]
        for m in markers:
            (sx, sy), (ex, ey) = m["ps"], m["pe"]
            rows[sy].append(sx)
            h = sy - ey
            if h > 2:
                for i in range(h + 1):
                    rows[int(round(sy - i))].append(int(round(sx + (ex - sx) / h * i)))
        vals = [sum(v) / float(len(v)) if v else -1 for v in rows]
        cur = 0
        while vals[cur] == -1:
            cur += 1
        nxt = 0
        while cur < 717:
            if vals[cur] != -1:
                cur += 1
                continue
            while nxt <= cur or vals[nxt] == -1:
                nxt += 1
                if nxt >= 717:
                    return vals
            vals[cur] = vals[cur - 1] + (vals[nxt] - vals[cur - 1]) / (nxt - cur + 1)
            cur += 1
        return vals

    def draw(lane: np.ndarray) -> np.ndarray:
        img = np.zeros((717, 1276), dtype=np.uint8)
        pts = lane.astype(np.int32)
        for p1, p2 in zip(pts[:-1], pts[1:], strict=True):
            cv2.line(img, (int(p1[0]), int(p1[1])), (int(p2[0]), int(p2[1])), color=(1,), thickness=30)
        return img > 0

    tp = fp = fn = 0
    for path in sorted(label_dir.rglob("*.json")):
        label = json.loads(path.read_text())
        lanes = []
        for lane in label["lanes"]:
            ys = [int(m["pixel_start"]["y"]) for m in lane["markers"]]
            if max(ys) - min(ys) >= 20 and len(ys) >= 2:
                lanes.append(lane)
        mapping, counters = {}, {"l": 0, "r": 0}
        for key in sorted(lane["lane_id"] for lane in lanes):
            mapping[key] = f"{key[0]}{counters[key[0]]}"
            counters[key[0]] += 1
        sampled = {}
        for lane in lanes:
            ms = [{"ps": (int(m["pixel_start"]["x"]), int(m["pixel_start"]["y"])),
                   "pe": (int(m["pixel_end"]["x"]), int(m["pixel_end"]["y"])), "wz": float(m["world_start"]["z"])}
                  for m in lane["markers"]]
            sampled[mapping[lane["lane_id"]]] = lane_values(ms)
        gt = []
        for name in ("l1", "l0", "r0", "r1"):
            xs = np.array(sampled.get(name, [-1] * 717))
            if (xs >= 0).sum() > 1:
                valid = xs[300:] >= 0
                gt.append(np.stack([xs[300:][valid], np.arange(300, 717)[valid]], axis=1))
        text = (pred_dir / path.parent.name / (path.stem + ".lines.txt")).read_text().splitlines()
        preds = [np.array(list(map(float, line.split()))).reshape(-1, 2) for line in text]
        preds = [p for p in preds if len(p) >= 2]
        if not preds or not gt:
            fp, fn = fp + len(preds), fn + len(gt)
            continue
        curves = []
        for p in preds:
            keep = np.ones(len(p), dtype=bool)
            keep[1:] = (p[1:] != p[:-1]).any(axis=1)
            p = p[keep]
            tck, _ = splprep([p[:, 0].tolist(), p[:, 1].tolist()], s=0, t=50, k=min(3, len(p) - 1))
            curves.append(np.array(splev(np.linspace(0.0, 1.0, 50), tck)).T)
        pm, gm = [draw(c) for c in curves], [draw(g) for g in gt]
        ious = np.array([[(a & b).sum() / (a | b).sum() for b in gm] for a in pm])
        r, c = linear_sum_assignment(1 - ious)
        t = int((ious[r, c] > 0.5).sum())
        tp, fp, fn = tp + t, fp + len(preds) - t, fn + len(gt) - t
    return tp, fp, fn


# ---------------------------------------------------------------------------------------------------- evaluators
def bench_evaluators(repeat: int, n: int = 2000) -> list[Row]:
    """Lane F1 (file runner, frames, 2 workers, 10 thresholds), regression and segmentation times."""
    import cv2

    from lanebench.converters import llamas as conv
    from lanebench.evaluators import llamas_f1, llamas_regression, llamas_segmentation

    rows: list[Row] = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp_path = Path(tmp)
        for variant in ("gt_exact", "mixed"):
            root = tmp_path / variant
            if not fixture_like(root, n, variant):
                print("fixture cases absent: the fixture-like rows are skipped")
                break
            labels, pred = root / "labels" / "valid", root / "pred"
            r = llamas_f1.evaluate_files(labels, pred)
            c = r.counts()
            print(f"fixture-like {variant}: {n} labels, TP {c.tp} FP {c.fp} FN {c.fn}, F1 {c.f1:.6f}; official "
                  f"culane_metric/evaluate.py --sequential: {OFFICIAL_F1[variant]} s here (timing.tsv)")
            target = OFFICIAL_F1[variant] * n / 2000 / 10
            rows.append((f"F1 evaluate_files, {variant} (read labels + predictions, score)", n,
                         best_of(lambda labels=labels, pred=pred: llamas_f1.evaluate_files(labels, pred), repeat),
                         target))
            llamas_f1.evaluate_files(labels, pred, workers=2)  # start the worker processes once
            rows.append((f"F1 evaluate_files, {variant}, 2 workers", n,
                         best_of(lambda labels=labels, pred=pred: llamas_f1.evaluate_files(labels, pred, workers=2),
                                 repeat), target))
            if variant == "mixed":
                gt_frames = list(conv.read_dataset(labels))
                pred_frames = list(conv.read_predictions(pred))
                rows.append(("F1 evaluate (frames already read)", n,
                             best_of(lambda g=gt_frames, q=pred_frames: llamas_f1.evaluate(g, q), repeat), None))
                rows.append(("F1 evaluate_files at 10 IoU thresholds 0.5:0.95", n,
                             best_of(lambda labels=labels, pred=pred: llamas_f1.evaluate_files(
                                 labels, pred, iou_thresholds="0.5:0.95:0.05"), repeat), target))
                sub = root / "submission.json"
                conv.write_regression_json(gt_frames, sub, rows=717)
                rows.append(("regression evaluate_files (717 values per lane)", n,
                             best_of(lambda labels=labels, sub=sub: llamas_regression.evaluate_regression_files(
                                 labels, sub), repeat), None))
                print(f"official lane_regression/evaluate.py: {OFFICIAL_REGRESSION} s for 2,000 labels here "
                      "(timing.tsv; no speed target)")
        small = tmp_path / "small"
        if fixture_like(small, 200, "mixed"):
            lab, prd = small / "labels" / "valid", small / "pred"
            lit = literal_f1(lab, prd)
            c = llamas_f1.evaluate_files(lab, prd).counts()
            assert lit == (c.tp, c.fp, c.fn), (lit, c)
            # interleaved, so that both see the same load on a shared machine
            times_lit, times_lb = [], []
            for _ in range(max(repeat, 2)):
                times_lit.append(best_of(lambda: literal_f1(lab, prd), 1))
                times_lb.append(best_of(lambda: llamas_f1.evaluate_files(lab, prd), 1))
            a, b = min(times_lit), min(times_lb)
            rows.append(("F1: the original's steps written out (same 200 labels)", 200, a, None))
            rows.append(("F1: lanebench evaluate_files (same 200 labels)", 200, b, a[1] / 10))
            print(f"same-moment speed-up on 200 mixed labels: {a[1] / b[1]:.1f}x CPU, {a[0] / b[0]:.1f}x wall")
        root = tmp_path / "synthetic"
        m = min(n, 500)
        frames = synthetic(root, m)
        labels, pred = root / "labels" / "valid", root / "pred"
        c = llamas_f1.evaluate_files(labels, pred).counts()
        print(f"synthetic: {m} lanebench.synth labels, TP {c.tp} FP {c.fp} FN {c.fn}")
        rows.append(("F1 evaluate_files, synthetic labels", m,
                     best_of(lambda: llamas_f1.evaluate_files(labels, pred), repeat), None))
        seg = root / "seg"
        k = 20
        for f in frames[:k]:
            target = llamas_segmentation.binary_target(conv.label_markers(f))
            out = seg / (conv.frame_key(f) + ".json_1.png")
            out.parent.mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(out), cv2.GaussianBlur(target * 255, (7, 7), 2))
        few = tmp_path / "few" / "valid"
        for f in frames[:k]:
            dst = few / (conv.frame_key(f) + ".json")
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(root / conv.label_path_for_image(f.image_path), dst)
        rows.append(("segmentation binary evaluate_files (PNG read + target + AUC)", k,
                     best_of(lambda: llamas_segmentation.evaluate_segmentation_files(few, seg), repeat), None))
    return rows


# ---------------------------------------------------------------------------------------------------- converter
def bench_converter(n_frames: int, repeat: int) -> list[tuple[str, int, float]]:
    """Converter steps on lanebench.synth labels (and the real label, repeated, when present)."""
    from lanebench.converters import llamas as conv
    from lanebench.index import IndexHeader, iter_index, write_index

    n = min(n_frames, 1000)
    out: list[tuple[str, int, float]] = []
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "native"
        synthetic(root, n)

        def read() -> list:
            return list(conv.read_dataset(root, split="valid"))

        frames = read()
        paths = conv.walk_labels(root / "labels" / "valid")
        records = [(json.loads(p.read_text()), str(p)) for p in paths]
        out.append(("record_to_frame (pure; synthetic labels)", n,
                    best_of(lambda: [conv.record_to_frame(r, label_path=p) for r, p in records], repeat)[0]))
        out.append(("frame_to_record (pure)", n, best_of(lambda: [conv.frame_to_record(f) for f in frames], repeat)[0]))
        out.append(("read_dataset (label JSON -> Frames)", n, best_of(read, repeat)[0]))
        out.append(("write_dataset (Frames -> label JSON)", n,
                    best_of(lambda: conv.write_dataset(frames, Path(tmp) / "out"), repeat)[0]))
        index = Path(tmp) / "llamas.jsonl"
        header = IndexHeader(conv.DATASET, "valid", conv.VERSION, str(root))
        out.append(("native -> index (lanebench convert)", n,
                    best_of(lambda: write_index(index, header, read()), repeat)[0]))
        out.append(("index -> native", n, best_of(lambda: conv.write_dataset(iter_index(index), Path(tmp) / "back"),
                                                  repeat)[0]))
        out.append(("write_predictions (.lines.txt)", n,
                    best_of(lambda: conv.write_predictions(frames, Path(tmp) / "pred"), repeat)[0]))
        if REAL_LABEL.is_file():
            real = json.loads(REAL_LABEL.read_text())
            out.append(("record_to_frame (the real 195-marker label)", 200,
                        best_of(lambda: [conv.record_to_frame(real, label_path="labels/valid/s/x.json")
                                         for _ in range(200)], repeat)[0]))
    return out


# ---------------------------------------------------------------------------------------------------- printing
def format_evaluator_table(rows: list[Row]) -> str:
    width = max(len(r[0]) for r in rows)
    lines = [f"{'LLAMAS evaluators':<{width}}  {'labels':>6}  {'wall s':>7}  {'CPU s':>7}  {'ms/label':>8}  "
             f"{'target s':>8}", "-" * (width + 48)]
    for what, n, (wall, cpu), target in rows:
        t = f"{target:>8.2f}" if target is not None else f"{'-':>8}"
        lines.append(f"{what:<{width}}  {n:>6}  {wall:>7.3f}  {cpu:>7.3f}  {1000 * wall / n:>8.3f}  {t}")
    return "\n".join(lines)


def format_converter_table(rows: list[tuple[str, int, float]]) -> str:
    width = max(len(r[0]) for r in rows)
    lines = [f"{'llamas converter':<{width}}  {'frames':>7}  {'seconds':>8}  {'frames/s':>10}", "-" * (width + 31)]
    lines += [f"{what:<{width}}  {n:>7}  {sec:>8.3f}  {n / sec:>10.0f}" for what, n, sec in rows]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--labels", type=int, default=2000, help="labels per evaluator benchmark (default 2000)")
    p.add_argument("--repeat", type=int, default=1, help="runs per step (the best is reported)")
    p.add_argument("--only", choices=["converter", "evaluators"])
    args = p.parse_args(argv)
    if args.only in (None, "converter"):
        print(format_converter_table(bench_converter(args.labels, args.repeat)))
        print()
    if args.only in (None, "evaluators"):
        print(format_evaluator_table(bench_evaluators(args.repeat, args.labels)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
