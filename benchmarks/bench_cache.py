"""Speed of the LaneAF training cache: build frames/s with 1 and 2 workers, per-frame costs, read frames/s.

Run: ``.venv/bin/python benchmarks/bench_cache.py [--frames N] [--datasets culane tusimple llamas]``.

The frames come from the synthetic-dataset generator (:func:`lanebench.synth.iter_samples`): images written as
files at the benchmark's image size and suffix, labels as an annotation index, so the build reads real files.  Every
build starts from an empty directory, with ``fsync`` on (as the CLI does); the loky worker processes are started
before the clock (a one-off ~1 s in a real build).  On a shared 2-core machine the 2-worker speed-up is bounded
by the cores other processes leave free (the table prints the load average).
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from _timing import load_average

from lanebench.cache import CacheReader, build_cache
from lanebench.cache.laneaf import LaneAFSample, laneaf_sample_config
from lanebench.geometry import get_geometry
from lanebench.index import IndexHeader, iter_index, write_index

GEOMETRY = {"culane": "laneaf-culane", "tusimple": "laneaf-tusimple", "llamas": "laneaf-llamas"}


def make_index(dataset: str, root: Path, frames: int) -> Path:
    """``frames`` synthetic ``dataset`` frames: images written under ``root``, labels in an annotation index."""
    from lanebench.synth import iter_samples

    out = []
    for sample in iter_samples(dataset, frames=frames, splits={"train": frames}, seed=0):
        path = root / sample.frame.image_path
        path.parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(path), sample.image)
        out.append(sample.frame)
    index = root / "train.jsonl"
    write_index(index, IndexHeader(dataset, "train", "synth", str(root)), out)
    return index


def per_frame_ms(index: Path, root: Path, geometry: str, n: int = 20, cv2_threads: int | None = None
                 ) -> tuple[float, float, float]:
    """Median wall ms of the build's image read (:func:`lanebench.cache.load_image`: ``cv2.imread``'s pixels,
    JPEGs through simplejpeg where it agrees) and of the LaneAF sample (image + mask + HAF/VAF), one process, and
    the sample's mean CPU ms; ``cv2_threads``: OpenCV's thread count meanwhile (``None``: its default, all
    cores)."""
    from lanebench.cache import load_image

    sample = LaneAFSample(get_geometry(geometry))
    before = cv2.getNumThreads()
    if cv2_threads is not None:
        cv2.setNumThreads(cv2_threads)
    t_read, t_sample, cpu = [], [], 0.0
    try:
        for i, frame in enumerate(iter_index(index)):
            if i == n:
                break
            t0 = time.perf_counter()
            img = load_image(root, frame)
            t1, c1 = time.perf_counter(), time.process_time()
            sample(frame, img)
            t2, c2 = time.perf_counter(), time.process_time()
            t_read.append(t1 - t0)
            t_sample.append(t2 - t1)
            cpu += c2 - c1
    finally:
        cv2.setNumThreads(before)
    return statistics.median(t_read) * 1e3, statistics.median(t_sample) * 1e3, cpu / max(len(t_sample), 1) * 1e3


def _warm() -> int:
    import lanebench.cache.laneaf  # noqa: F401

    return os.getpid()


def build_rows(index: Path, geometry: str, work: Path, *, shard_size: int,
               configs: tuple[tuple[int, bool], ...] = ((1, False), (2, False), (2, True))) -> list[dict]:
    """Build the cache once per ``(workers, float16)``; frames/s, MiB written, read frames/s."""
    from joblib import Parallel, delayed

    g = get_geometry(geometry)
    rows = []
    for workers, half in configs:
        if workers > 1:  # start the loky workers (and their imports) before the clock: steady-state frames/s
            Parallel(n_jobs=workers, backend="loky")(delayed(_warm)() for _ in range(2 * workers))
        out = work / f"cache-{workers}-{int(half)}"
        shutil.rmtree(out, ignore_errors=True)
        report = build_cache(index, out, LaneAFSample(g), sample_config=laneaf_sample_config(g), workers=workers,
                             float16=half, shard_size=shard_size, progress=False)
        size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
        reader = CacheReader(out)
        t0 = time.perf_counter()
        for i in range(len(reader)):
            s = reader[i]
            int(s["image"][::16, ::16].sum()) + float(np.asarray(s["vaf"][0, 0, 0]))  # touch the maps
        t_read = time.perf_counter() - t0
        rows.append({"workers": workers, "float16": half, "frames": report.num_frames,
                     "seconds": report.seconds, "fps": report.frames_per_second, "mib": size / 2**20,
                     "read_fps": len(reader) / t_read})
    return rows


def cache_build_table(datasets: list[str], frames: int, shard_size: int) -> list[str]:
    """The table lines: one row per (dataset, workers, float16), then the per-frame costs."""
    load = load_average()
    lines = [f"LaneAF cache build over {frames} synthetic frames, shards of {shard_size}, loky backend; "
             f"{os.cpu_count()} cores, load average {load} at start; wall time, fsync on, "
             "workers started before timing",
             f"{'dataset':9} {'geometry':16} {'workers':>7} {'float16':>7} {'build s':>8} {'frames/s':>9} "
             f"{'MiB':>7} {'read frames/s':>14}"]
    notes = []
    for dataset in datasets:
        with tempfile.TemporaryDirectory() as tmp:
            work = Path(tmp)
            index = make_index(dataset, work / "data", frames)
            for threads in (None, 1):
                read_ms, sample_ms, sample_cpu = per_frame_ms(index, work / "data", GEOMETRY[dataset],
                                                              cv2_threads=threads)
                notes.append(f"{dataset}: per frame, one process, cv2 threads "
                             f"{'default' if threads is None else threads}: image read {read_ms:.1f} ms, "
                             f"laneaf_sample (input image + mask + HAF/VAF) {sample_ms:.1f} ms wall, "
                             f"{sample_cpu:.1f} ms CPU (target 5 ms)")
            for r in build_rows(index, GEOMETRY[dataset], work, shard_size=shard_size):
                lines.append(f"{dataset:9} {GEOMETRY[dataset]:16} {r['workers']:7d} "
                             f"{'yes' if r['float16'] else 'no':>7} {r['seconds']:8.2f} {r['fps']:9.1f} "
                             f"{r['mib']:7.1f} {r['read_fps']:14.0f}")
    return lines + notes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=96, help="synthetic train frames per dataset (default 96)")
    parser.add_argument("--shard-size", type=int, default=16, help="frames per shard (default 16)")
    parser.add_argument("--datasets", nargs="+", choices=sorted(GEOMETRY), default=["culane"])
    args = parser.parse_args()
    print("\n".join(cache_build_table(args.datasets, args.frames, args.shard_size)))


if __name__ == "__main__":
    main()
