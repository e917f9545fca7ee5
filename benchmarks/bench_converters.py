"""Converter throughput (frames/s) for each benchmark format: pure record converters, native reading and writing,
and the round trip through the annotation index.

Run: ``.venv/bin/python benchmarks/bench_converters.py [--frames N] [--repeat R] [--only NAME]``.

Each converter is one entry of :data:`BENCHES`: a name and a function ``(frames, repeat) -> rows`` with rows
``(what, frames, seconds)`` (each the best of ``repeat`` runs).  A function makes its own input: the real files of
``../shared/fixtures`` when present, else frames it writes with the converter's ``write_dataset`` to a temporary
folder.  To add a converter, append ``("name", bench_name)`` to :data:`BENCHES`.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
from _timing import best_wall

from lanebench.frame import Frame
from lanebench.index import IndexHeader, iter_index, write_index

Row = tuple[str, int, float]
REPO = Path(__file__).resolve().parents[1]
TUSIMPLE_REAL = REPO.parent / "shared" / "fixtures" / "real" / "tusimple" / "train_set"


def tusimple_frames(n: int, *, seed: int = 0) -> list[Frame]:
    """``n`` TuSimple-like train frames: 56 rows 160..710, 3-5 lanes of integer x, -2 above and below each lane."""
    from lanebench.converters import tusimple

    rng = np.random.default_rng(seed)
    rows = list(range(160, 720, 10))
    h = np.asarray(rows, dtype=np.float64)
    frames = []
    for k in range(n):
        lanes = []
        for _ in range(int(rng.integers(3, 6))):
            top, bottom = int(rng.integers(5, 20)), int(rng.integers(40, 57))
            x = np.round(rng.uniform(200, 1100) + rng.uniform(-1.5, 1.5) * (h - 400))
            keep = (np.arange(h.size) >= top) & (np.arange(h.size) < bottom) & (x >= 0) & (x < 1280)
            lanes.append(np.column_stack((x[keep], h[keep])))
        frames.append(Frame(f"clips/0313-1/{k * 20}/20.jpg", tusimple.IMAGE_SIZE, lanes,
                            attrs={"h_samples": rows, "label_file": f"label_data_{k % 3}.json", "split": "train"}))
    return frames


def bench_tusimple(n_frames: int, repeat: int) -> list[Row]:
    """TuSimple converter steps, on the real train labels (3,626 frames) when present, else synthetic frames."""
    from lanebench.converters import tusimple

    with tempfile.TemporaryDirectory() as tmp:
        tmp_path = Path(tmp)
        if TUSIMPLE_REAL.is_dir():
            root, source = TUSIMPLE_REAL, "real train labels"
        else:
            root, source = tmp_path / "native", "synthetic"
            tusimple.write_dataset(tusimple_frames(n_frames), root)

        files = sorted(p.name for p in root.glob("label_data_*.json"))

        def read() -> list[Frame]:
            return list(tusimple.read_dataset(root, list_path=files))

        frames = read()
        n = len(frames)
        records = [json.loads(line) for name in files for line in (root / name).read_text().splitlines()]
        rows: list[Row] = [
            (f"record_to_frame (pure; {source})", n,
             best_wall(lambda: [tusimple.record_to_frame(r) for r in records], repeat)),
            ("frame_to_record (pure)", n, best_wall(lambda: [tusimple.frame_to_record(f) for f in frames], repeat)),
            ("read_dataset (JSON lines -> Frames)", n, best_wall(read, repeat)),
            ("write_dataset (Frames -> JSON lines)", n,
             best_wall(lambda: tusimple.write_dataset(frames, tmp_path / "out"), repeat)),
        ]
        index = tmp_path / "tusimple.jsonl"
        header = IndexHeader(tusimple.DATASET, "train", tusimple.VERSION, str(root))
        rows.append(("native -> index (lanebench convert)", n,
                     best_wall(lambda: write_index(index, header, read()), repeat)))
        rows.append(("index -> native", n,
                     best_wall(lambda: tusimple.write_dataset(iter_index(index), tmp_path / "back"), repeat)))
        gt_rows = {f.image_path: f.attrs["h_samples"] for f in frames}
        preds = [f.replace(attrs={"run_time": 10.0}) for f in frames]
        rows.append(("write_predictions (at the GT rows)", n,
                     best_wall(lambda: tusimple.write_predictions(preds, tmp_path / "pred.json", gt_rows), repeat)))
    return rows


def bench_culane(n_frames: int, repeat: int) -> list[Row]:
    """CULane converter steps on CULane-like frames written to a temporary folder (see
    ``bench_converter_culane.py``)."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import bench_converter_culane as culane_bench

    return culane_bench.bench(n_frames, repeat)


def bench_llamas(n_frames: int, repeat: int) -> list[Row]:
    """LLAMAS converter steps on lanebench.synth labels (see ``bench_llamas.py``; at most 1,000 frames)."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import bench_llamas as llamas_bench

    return llamas_bench.bench_converter(n_frames, repeat)


#: One entry per converter: (name, function (frames, repeat) -> rows).
BENCHES: list[tuple[str, Callable[[int, int], list[Row]]]] = [
    ("tusimple", bench_tusimple),
    ("culane", bench_culane),
    ("llamas", bench_llamas),
]


def format_table(title: str, rows: list[Row]) -> str:
    """Rows as a readable table with frames/s."""
    width = max(len(r[0]) for r in rows)
    lines = [f"{title:<{width}}  {'frames':>7}  {'seconds':>8}  {'frames/s':>10}", "-" * (width + 31)]
    lines += [f"{what:<{width}}  {n:>7}  {sec:>8.3f}  {n / sec:>10.0f}" for what, n, sec in rows]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmarks and print one table per converter."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=3000, help="synthetic frames when the real files are absent")
    p.add_argument("--repeat", type=int, default=3, help="runs per step (the best is reported)")
    p.add_argument("--only", choices=[name for name, _ in BENCHES], help="run one converter only")
    args = p.parse_args(argv)
    for name, fn in BENCHES:
        if args.only and name != args.only:
            continue
        print(format_table(f"{name} converter", fn(args.frames, args.repeat)))
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
