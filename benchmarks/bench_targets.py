"""Speed of the LaneAF targets and decoding: ms per frame, against the original's measured cost.

Run: ``.venv/bin/python benchmarks/bench_targets.py [--frames N] [--batch B]``.

Frames are synthetic 4-lane road scenes (lanes from a vanishing point with random curvature) at the CULane
(1640x590 -> 208x72) and TuSimple (1280x720 -> 160x88) geometries, with label line widths 8 x {2, 4, 6} px at
the original resolution, i.e. about 2, 4 and 6 px at the output grid (16/32/48 px at 1640x590 are the widths of
the original's measurements, spec laneaf.md section 7a).  Each step is timed per frame; the table gives the
median **CPU** time (``time.process_time``, robust to other processes on a shared machine) and the median wall
time.  Decoding runs on ideal fields (BW = 255 * (mask > 0), the GT HAF/VAF), one frame per call and as a
stack of ``--batch`` frames per call.

Reference numbers (original LaneAF code, spec laneaf.md section 7a, CPU ms median on this 2-core machine):
``generateAFs`` 6.8 / 11.9 / 16.9 ms and ``decodeAFs`` 23.8 / 33.5 / 40.5 ms at 16 / 32 / 48 px (CULane);
TuSimple (thickness 15): 7.3 and 30.9 ms.  Targets: generation <= 0.15 ms (>= 50x), decoding <= 1.2 ms (>= 20x).
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time
from collections.abc import Callable

import numpy as np

from lanebench.affinity import affinity_fields
from lanebench.decode import decode
from lanebench.frame import Frame
from lanebench.geometry import Geometry, get_geometry
from lanebench.lane_writers import culane_lanes, tusimple_lanes
from lanebench.masks import instance_mask
from lanebench.targets import laneaf_sample

# (geometry, output line width) -> original's (generateAFs, decodeAFs) CPU ms, spec section 7a
ORIGINAL_MS = {
    ("laneaf-culane", 2): (6.8, 23.8),
    ("laneaf-culane", 4): (11.9, 33.5),
    ("laneaf-culane", 6): (16.9, 40.5),
    ("laneaf-tusimple", 2): (7.3, 30.9),
}
TUSIMPLE_H_SAMPLES = list(range(160, 720, 10))


def synthetic_frame(rng: np.random.Generator, g: Geometry, i: int) -> Frame:
    """Four lanes from a vanishing point, listed top to bottom, with CULane slots and LLAMAS ids."""
    h, w = g.image_size
    vx, vy = w / 2 + rng.uniform(-0.05, 0.05) * w, 0.43 * h + rng.uniform(-10, 15)
    bottoms = np.array([-0.15, 0.26, 0.74, 1.15]) * w + rng.uniform(-0.04, 0.04, 4) * w
    lanes, attrs = [], []
    for slot, xb in enumerate(bottoms):
        ys = np.arange(vy + rng.uniform(8, 40), h - 1, 10.0)
        t = (ys - vy) / (h - 1 - vy)
        xs = vx + (xb - vx) * t + rng.uniform(-0.04, 0.04) * w * t * (1 - t)
        ok = (xs >= 0) & (xs < w)
        if ok.sum() >= 4:
            lanes.append(np.rint(np.stack([xs[ok], ys[ok]], axis=1)))
            attrs.append({"slot": slot, "lane_id": ("l1", "l0", "r0", "r1")[slot]})
    return Frame(f"synth/{i:05d}.jpg", (h, w), lanes, lane_attrs=attrs)


def timed(fn: Callable[[], object]) -> tuple[float, float, object]:
    """(CPU ms, wall ms, result) of one call."""
    c0, w0 = time.process_time(), time.perf_counter()
    out = fn()
    return (time.process_time() - c0) * 1e3, (time.perf_counter() - w0) * 1e3, out


def med(values: list[float]) -> float:
    return statistics.median(values) if values else float("nan")


def bench_config(name: str, width: int, frames: int, batch: int, seed: int = 0) -> dict[str, object]:
    base = get_geometry(name)
    g = dataclasses.replace(base, name=f"{name}-w{width}", line_width=8 * width)
    rng = np.random.default_rng(seed)
    fs = [synthetic_frame(rng, base, i) for i in range(frames)]
    cpu: dict[str, list[float]] = {k: [] for k in ("mask", "af", "decode", "writer")}
    wall: dict[str, list[float]] = {k: [] for k in cpu}
    fields = []
    fg = []
    for f in fs:
        c, t, mask = timed(lambda f=f: instance_mask(f, g))
        cpu["mask"].append(c)
        wall["mask"].append(t)
        c, t, (haf, vaf) = timed(lambda m=mask: affinity_fields(m))
        cpu["af"].append(c)
        wall["af"].append(t)
        bw = np.where(mask > 0, 255, 0).astype(np.uint8)
        fields.append((bw, haf, vaf))
        fg.append(int((mask > 0).sum()))
    for bw, haf, vaf in fields:
        c, t, seg = timed(lambda a=bw, b=haf, v=vaf: decode(a, b, v))
        cpu["decode"].append(c)
        wall["decode"].append(t)
        if name == "laneaf-culane":
            c, t, _ = timed(lambda s=seg: culane_lanes(s))
        else:
            c, t, _ = timed(lambda s=seg: tusimple_lanes(s, TUSIMPLE_H_SAMPLES))
        cpu["writer"].append(c)
        wall["writer"].append(t)
    batch_cpu, batch_wall = [], []
    for k in range(0, frames - batch + 1, batch):
        stack = [np.stack(x) for x in zip(*fields[k:k + batch], strict=True)]
        c, t, _ = timed(lambda s=stack: decode(*s))
        batch_cpu.append(c / batch)
        batch_wall.append(t / batch)
    row: dict[str, object] = {"geometry": name, "width": width, "fg": int(np.median(fg))}
    for k in cpu:
        row[k] = (med(cpu[k]), med(wall[k]))
    row["decode_batch"] = (med(batch_cpu), med(batch_wall))
    return row


def bench_sample(name: str, frames: int) -> tuple[float, float]:
    """laneaf_sample (network input + mask + fields) per frame, on a random image."""
    g = get_geometry(name)
    rng = np.random.default_rng(1)
    img = rng.integers(0, 256, g.image_size + (3,), dtype=np.uint8)
    cpu, wall = [], []
    for i in range(frames):
        f = synthetic_frame(rng, g, i)
        c, t, _ = timed(lambda f=f: laneaf_sample(f, img, g))
        cpu.append(c)
        wall.append(t)
    return med(cpu), med(wall)


# ---- cache build frames/s ------------------------------------------------------------------------------------
# Owned by the cache engineer: the rows come from `benchmarks/bench_cache.py` (run it alone for more frames or
# the LLAMAS geometry).
def cache_build_section(frames: int = 48, shard_size: int = 8) -> list[str]:
    """``lanebench cache build`` frames/s with 1 and 2 loky workers (and float16), CULane and TuSimple."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("bench_cache", Path(__file__).with_name("bench_cache.py"))
    bench_cache = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
    spec.loader.exec_module(bench_cache)  # type: ignore[union-attr]
    return bench_cache.cache_build_table(["culane", "tusimple"], frames, shard_size)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=200, help="frames per configuration (default 200)")
    ap.add_argument("--batch", type=int, default=25, help="frames per stacked decode call (default 25)")
    args = ap.parse_args(argv)
    frames, batch = max(args.frames, 1), max(1, min(args.batch, args.frames))
    configs = [("laneaf-culane", w) for w in (2, 4, 6)] + [("laneaf-tusimple", w) for w in (2, 4, 6)]
    rows = [bench_config(n, w, frames, batch) for n, w in configs]

    print(f"LaneAF targets and decoding, {frames} synthetic frames per row; ms per frame, median CPU (wall)")
    print("width = label line width at the output grid (x8 at the original image); fg = foreground pixels")
    head = (f"{'geometry':<16} {'out':>7} {'width':>5} {'fg':>5} | {'mask':>11} {'AF gen':>11} {'vs orig':>8} | "
            f"{'decode':>11} {'batched':>11} {'vs orig':>8} | {'writer':>11}")
    print(head)
    print("-" * len(head))
    for r in rows:
        g = get_geometry(str(r["geometry"]))
        out = f"{g.output_size[1]}x{g.output_size[0]}"
        orig = ORIGINAL_MS.get((str(r["geometry"]), int(r["width"])))  # type: ignore[arg-type]
        af_c, af_w = r["af"]  # type: ignore[misc]
        de_c, de_w = r["decode"]  # type: ignore[misc]
        db_c, db_w = r["decode_batch"]  # type: ignore[misc]
        mk_c, mk_w = r["mask"]  # type: ignore[misc]
        wr_c, wr_w = r["writer"]  # type: ignore[misc]
        vs_af = f"{orig[0] / af_c:7.0f}x" if orig else "       -"
        vs_de = f"{orig[1] / min(de_c, db_c):7.0f}x" if orig else "       -"
        print(f"{r['geometry']:<16} {out:>7} {r['width']:>5} {r['fg']:>5} | {mk_c:5.2f} ({mk_w:4.2f}) "
              f"{af_c:5.3f} ({af_w:4.3f}) {vs_af} | {de_c:5.2f} ({de_w:4.2f}) {db_c:5.2f} ({db_w:4.2f}) {vs_de} | "
              f"{wr_c:5.2f} ({wr_w:4.2f})")
    print()
    print("mask = label drawn at the original resolution + nearest-neighbour sampling; AF gen = affinity_fields;")
    print(f"decode = one frame per call; batched = stacks of {batch}; vs orig = original CPU ms (spec 7a) / ours")
    print("(best of single and batched); writer = CULane lines (CULane rows) or TuSimple lanes at 56 h_samples.")
    print()
    for name in ("laneaf-culane", "laneaf-tusimple", "laneaf-llamas"):
        c, t = bench_sample(name, min(frames, 50))
        print(f"laneaf_sample {name:<16} (network input + mask + fields): {c:6.2f} ms CPU ({t:6.2f} wall) per frame")
    print()
    for line in cache_build_section():
        print(line)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
