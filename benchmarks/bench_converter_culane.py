"""CULane converter throughput (frames/s): parsing, formatting, reading and writing the native layout.

Run: ``.venv/bin/python benchmarks/bench_converter_culane.py [--frames 2000] [--repeat 3]``.

The frames are CULane-like (4 lanes of 32 points, x with 3 decimals, y = 590, 580, ..., 280, exist flags 1111),
written to a temporary folder in the native layout; disk reads hit the page cache after the first pass.  Each
figure is the best of ``--repeat`` runs.  :func:`bench` returns the rows for a combined converter benchmark.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
from _timing import best_wall

from lanebench.converters import culane
from lanebench.frame import Frame
from lanebench.index import IndexHeader, iter_index, write_index


def make_frames(n: int, *, seed: int = 0) -> list[Frame]:
    """``n`` CULane-like train frames with 4 lanes each."""
    rng = np.random.default_rng(seed)
    ys = np.arange(590.0, 270.0, -10.0)
    frames = []
    for k in range(n):
        xs = rng.uniform(-50, 1700, (4, 1)) + rng.uniform(-30, 30, (4, 1)) * np.arange(len(ys))
        lanes = [np.stack([np.round(x, 3), ys], axis=1) for x in xs]
        frames.append(Frame(f"driver_0_30frame/{k // 100:08d}.MP4/{k % 100 * 30:05d}.jpg", culane.IMAGE_SIZE, lanes,
                            [{"slot": s} for s in range(4)],
                            {"split": "train", "exist": [1, 1, 1, 1], "seg_path": f"seg/{k:05d}.png"}))
    return frames


def bench(n_frames: int = 2000, repeat: int = 3) -> list[tuple[str, int, float]]:
    """Rows ``(what, frames, seconds)``, one per measured step."""
    frames = make_frames(n_frames)
    texts = [culane.format_lines_txt(f.lanes) for f in frames]
    rows = [
        ("parse .lines.txt text (pure)", n_frames,
         best_wall(lambda: [culane.parse_lines_txt(t) for t in texts], repeat)),
        ("format .lines.txt text (pure)", n_frames,
         best_wall(lambda: [culane.format_lines_txt(f.lanes) for f in frames], repeat)),
    ]
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "culane"
        rows.append(("write_dataset (native layout)", n_frames,
                     best_wall(lambda: culane.write_dataset(frames, root), repeat)))
        rows.append(("read_dataset (list + labels -> Frames)", n_frames,
                     best_wall(lambda: sum(1 for _ in culane.read_dataset(root, split="train")), repeat)))
        index = Path(tmp) / "culane.jsonl"
        header = IndexHeader(culane.DATASET, "train", culane.VERSION, str(root))
        rows.append(("native -> index (lanebench convert)", n_frames,
                     best_wall(lambda: write_index(index, header, culane.read_dataset(root, split="train")), repeat)))
        out = Path(tmp) / "back"
        rows.append(("index -> native", n_frames,
                     best_wall(lambda: culane.write_dataset(iter_index(index), out), repeat)))
        preds = Path(tmp) / "pred"
        rows.append(("write_predictions", n_frames, best_wall(lambda: culane.write_predictions(frames, preds), repeat)))
    return rows


def format_table(rows: list[tuple[str, int, float]]) -> str:
    """The rows as a readable table."""
    width = max(len(r[0]) for r in rows)
    lines = [f"{'CULane converter':<{width}}  {'frames':>7}  {'seconds':>8}  {'frames/s':>10}",
             "-" * (width + 31)]
    lines += [f"{what:<{width}}  {n:>7}  {sec:>8.3f}  {n / sec:>10,.0f}" for what, n, sec in rows]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=2000, help="number of synthetic frames (default 2000)")
    parser.add_argument("--repeat", type=int, default=3, help="runs per step; the best is reported (default 3)")
    args = parser.parse_args()
    print(format_table(bench(args.frames, args.repeat)))


if __name__ == "__main__":
    main()
