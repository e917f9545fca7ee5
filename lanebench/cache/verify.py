"""Re-hash every file of a cache and name the shards whose files do not match the manifest."""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path

from lanebench.cache.manifest import SHARD_RECORD_NAME, read_manifest, shard_dirname, shard_ranges
from lanebench.cache.shards import read_shard_record, shard_record_ok

__all__ = ["ShardProblem", "VerifyReport", "verify_cache"]


@dataclass(frozen=True)
class ShardProblem:
    """One bad shard: its index, frame range and what is wrong (file by file)."""

    shard: int
    start: int
    stop: int
    reason: str

    def format(self) -> str:
        """``shard 00003 (frames 6-8, shards/00003): haf.npy: sha256 mismatch ...``"""
        where = f"frames {self.start}-{self.stop - 1}, {shard_dirname(self.shard)}"
        return f"shard {self.shard:05d} ({where}): {self.reason}"


@dataclass(frozen=True)
class VerifyReport:
    """Outcome of :func:`verify_cache`; ``ok`` when every shard is complete and every file matches."""

    cache_dir: str
    complete: bool
    num_shards: int
    files_checked: int
    bytes_checked: int
    problems: tuple[ShardProblem, ...]

    @property
    def ok(self) -> bool:
        return self.complete and not self.problems

    @property
    def bad_shards(self) -> tuple[int, ...]:
        """Indices of the shards with a problem, ascending."""
        return tuple(sorted({p.shard for p in self.problems}))

    def format(self) -> str:
        """What the CLI prints: one line when all is well, else one line per problem."""
        head = (f"{self.cache_dir}: {self.num_shards} shard(s), {self.files_checked} file(s), "
                f"{self.bytes_checked / 2**20:.1f} MiB re-hashed")
        if self.ok:
            return head + ": OK"
        lines = [head + f": {len(self.bad_shards)} bad shard(s)" + ("" if self.complete else
                                                                    " (the build is unfinished)")]
        lines += [f"  {p.format()}" for p in self.problems]
        return "\n".join(lines)


def verify_cache(cache_dir: str | os.PathLike[str], *, progress: bool = False) -> VerifyReport:
    """Re-hash all shard files of a cache against the manifest (and each shard's own record).

    A complete cache is checked against the shard records in ``manifest.json``; an unfinished one against the
    records of the shards already written, and every shard not yet written is reported.  A missing or
    malformed manifest raises :class:`~lanebench.cache.manifest.CacheError`.
    """
    from tqdm import tqdm

    root = Path(cache_dir)
    man = read_manifest(root)
    problems: list[ShardProblem] = []
    files = nbytes = 0
    ranges = shard_ranges(man.num_frames, man.shard_size)
    bar = tqdm(ranges, desc="cache verify", unit="shard", disable=None if progress else True, file=sys.stderr)
    for k, (start, stop) in enumerate(bar):
        on_disk = read_shard_record(root, k)
        record = man.shards[k] if man.complete else on_disk
        if record is None:
            problems.append(ShardProblem(k, start, stop, "not written yet"))
            continue
        if (record.start, record.stop) != (start, stop) or record.config_sha256 != man.config_sha256:
            problems.append(ShardProblem(k, start, stop, "record belongs to another build (frame range or config "
                                                         "differs from the manifest)"))
            continue
        if man.complete and (on_disk is None or on_disk.to_dict() != record.to_dict()):
            problems.append(ShardProblem(k, start, stop, f"{SHARD_RECORD_NAME} is missing or differs from the "
                                                         "manifest"))
        for reason in shard_record_ok(root, record):
            problems.append(ShardProblem(k, start, stop, reason))
        for frec in record.files.values():
            path = root / record.dirname / frec.file
            if path.is_file():
                files += 1
                nbytes += path.stat().st_size
    return VerifyReport(str(root), man.complete, len(ranges), files, nbytes, tuple(problems))

