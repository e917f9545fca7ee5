"""A readable summary of a cache directory (``lanebench cache info``)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from lanebench.cache.manifest import SHARD_RECORD_NAME, read_manifest, shard_dirname, shard_ranges

__all__ = ["describe"]


def _mib(n: float) -> str:
    return f"{n / 2**20:.1f} MiB"


def _value(value: object) -> str:
    if isinstance(value, str):
        return value
    if isinstance(value, dict):  # e.g. the geometry: its name, then its fields
        rest = ", ".join(f"{k}={json.dumps(v, separators=(',', ':'))}" for k, v in value.items() if k != "name")
        return f"{value['name']} ({rest})" if "name" in value else rest
    return json.dumps(value, separators=(",", ":"))


def describe(cache_dir: str | os.PathLike[str]) -> str:
    """Status, config, arrays (dtype, per-frame shape, total size) and shards of a cache, as text."""
    root = Path(cache_dir)
    man = read_manifest(root)
    cfg = man.config
    ranges = shard_ranges(man.num_frames, man.shard_size)
    if man.complete:
        status = "complete"
    else:
        done = sum((root / shard_dirname(k) / SHARD_RECORD_NAME).is_file() for k in range(len(ranges)))
        status = f"unfinished: {done} of {len(ranges)} shards written (run 'lanebench cache build' to resume)"
    idx = cfg.get("index", {})
    lines = [
        f"cache:      {root}",
        f"status:     {status}",
        f"format:     lanebench cache v{man.schema_version}, written by lanebench {cfg.get('lanebench_version')}",
        f"index:      {idx.get('dataset')} split {idx.get('split') or '-'}, {man.num_frames} frames, "
        f"sha256 {str(idx.get('sha256'))[:16]}...",
    ]
    for key, value in cfg.get("sample", {}).items():
        lines.append(f"{key + ':':<11} {_value(value)}")
    lines.append(f"float16:    {'yes (floating-point arrays stored as float16)' if cfg.get('float16') else 'no'}")
    last = ranges[-1][1] - ranges[-1][0] if ranges else 0
    tail = f" (last one {last})" if ranges and last != man.shard_size else ""
    lines.append(f"shards:     {len(ranges)}, {man.shard_size} frames each{tail}")
    if man.arrays:
        lines.append("arrays:     name       dtype     shape per frame   total")
        for name, spec in man.arrays.items():
            total = man.num_frames * int(np.prod(spec.shape, dtype=np.int64)) * np.dtype(spec.dtype).itemsize
            shape = "x".join(map(str, spec.shape))
            lines.append(f"            {name:<10} {np.dtype(spec.dtype).name:<9} {shape:<17} {_mib(total)}")
    on_disk = sum(p.stat().st_size for p in root.rglob("*") if p.is_file())
    lines.append(f"on disk:    {_mib(on_disk)}")
    return "\n".join(lines)
