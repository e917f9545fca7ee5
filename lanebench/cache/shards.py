"""Shard files on disk: atomic writes, hashing, and memory-mapped reading.

Every file of a cache is written to a temporary name in its final folder and renamed into place with
:func:`os.replace`, so a reader (or a build that resumes after a crash) only ever sees complete files.  A shard is
finished when its record (``shard.json``) exists: it is written after all of the shard's arrays.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np

from lanebench.cache.manifest import SHARD_RECORD_NAME, ArraySpec, CacheError, FileRecord, ShardRecord, shard_dirname
from lanebench.outputs import TMP_SUFFIX as _OUTPUT_TMP_SUFFIX
from lanebench.outputs import open_output

__all__ = ["TMP_SUFFIX", "atomic_write", "atomic_write_bytes", "hash_file", "open_shard_arrays", "read_shard_record",
           "remove_stale_temps", "shard_files_present", "shard_folder", "shard_kept_problems", "shard_links",
           "shard_record_ok", "specs_text", "write_shard"]

#: Temporary files end with this; a build removes leftovers of an interrupted run before it starts.
TMP_SUFFIX = _OUTPUT_TMP_SUFFIX
_CHUNK = 1 << 22


class _HashingWriter:
    """File-like object that hashes and counts what passes through it."""

    def __init__(self, fh: IO[bytes]) -> None:
        self._fh = fh
        self.hash = hashlib.sha256()
        self.nbytes = 0

    def write(self, data: bytes | memoryview) -> int:
        self.hash.update(data)
        self.nbytes += len(data)
        return self._fh.write(data)

    def flush(self) -> None:
        self._fh.flush()


def atomic_write(path: Path, write: Callable[[IO[bytes]], None], *, fsync: bool = True) -> tuple[int, str]:
    """Write ``path`` through a temporary file in the same folder, then rename it into place.

    ``write(fh)`` receives a binary file object.  Returns ``(nbytes, sha256 hex)`` of what was written.  On any
    exception the temporary file is removed and ``path`` is left as it was.
    """
    # lanebench.outputs: temp file in the same folder, fsync, os.replace (a link at ``path`` is replaced, never
    # written through), the temp file removed on failure, an OSError re-raised as OutputError naming ``path``.
    with open_output(path, "wb", fsync=fsync) as fh:
        hw = _HashingWriter(fh)
        write(hw)  # type: ignore[arg-type]
    return hw.nbytes, hw.hash.hexdigest()


def atomic_write_bytes(path: Path, data: bytes, *, fsync: bool = True) -> tuple[int, str]:
    """:func:`atomic_write` of a bytes object."""
    return atomic_write(path, lambda fh: fh.write(data), fsync=fsync)


def remove_stale_temps(cache_dir: Path) -> int:
    """Remove temporary files left by an interrupted build (in ``DIR`` and ``DIR/shards/*``); return how many."""
    n = 0
    folders = [cache_dir]
    shards = cache_dir / "shards"
    if shards.is_dir():
        folders += [p for p in shards.iterdir() if p.is_dir() and not p.is_symlink()]  # never clean a link's target
    for folder in folders:
        for p in folder.glob(f".*{TMP_SUFFIX}"):
            p.unlink(missing_ok=True)
            n += 1
    return n


def hash_file(path: Path) -> tuple[int, str]:
    """``(nbytes, sha256 hex)`` of a file, read in 4 MiB chunks."""
    h = hashlib.sha256()
    n = 0
    with open(path, "rb") as fh:
        while chunk := fh.read(_CHUNK):
            h.update(chunk)
            n += len(chunk)
    return n, h.hexdigest()


def _kill_hook_armed(shard_index: int) -> bool:
    # Test hook for the resume test: LANEBENCH_CACHE_TEST_KILL_SHARD=k makes the process that writes shard k
    # SIGKILL itself halfway through (one array renamed into place, the next one only in its temporary file;
    # with a single array, that one only in its temporary file).  With LANEBENCH_CACHE_TEST_KILL_ONCE=FILE as well,
    # only while FILE exists, and only the process that removes it: one kill, so that a cluster that reruns the
    # task on another worker (which inherits the same environment) can finish the build.
    value = os.environ.get("LANEBENCH_CACHE_TEST_KILL_SHARD")
    if value is None or value.strip() != str(shard_index):
        return False
    once = os.environ.get("LANEBENCH_CACHE_TEST_KILL_ONCE")
    if once is None:
        return True
    try:
        os.unlink(once)
    except FileNotFoundError:
        return False
    return True


def _die_hard() -> None:
    import signal

    os.kill(os.getpid(), signal.SIGKILL)


def write_shard(cache_dir: Path, index: int, start: int, frames: Sequence[Mapping[str, np.ndarray]], *,
                config_sha256: str, fsync: bool = True) -> ShardRecord:
    """Write the samples of shard ``index`` (frames ``start ...``, each a dict of arrays with the same names,
    dtypes and shapes), then its record; return the record.

    Each name's arrays are written as ``DIR/shards/NNNNN/<name>.npy`` through a temporary file: the bytes
    ``np.save`` writes for the frames stacked along a first axis (no pickles), the header then each frame's data,
    so the shard is never stacked in memory (an extra copy of ~14 MB per 16 CULane frames, on fresh pages).
    The record ``shard.json`` is written last, so a shard without a record is unfinished.
    """
    folder = shard_folder(cache_dir, index)
    if not frames:
        raise ValueError(f"shard {index}: no frames")
    specs = {k: ArraySpec.of(a) for k, a in frames[0].items()}
    for j, sample in enumerate(frames):
        got = {k: ArraySpec.of(a) for k, a in sample.items()}
        if got != specs:
            raise ValueError(f"shard {index}: frame {j} has arrays {specs_text(got)}, frame 0 {specs_text(specs)}")
    count = len(frames)
    files: dict[str, FileRecord] = {}
    kill = _kill_hook_armed(index)
    for j, name in enumerate(sorted(specs)):
        parts = [sample[name] for sample in frames]
        target = folder / f"{name}.npy"
        if kill and j == min(1, len(specs) - 1):
            tmp = target.with_name(f".{target.name}.killed{TMP_SUFFIX}")
            with open(tmp, "wb") as fh:
                _write_npy(fh, parts[: max(1, count // 2)])
            _die_hard()
        nbytes, digest = atomic_write(target, lambda fh, p=parts: _write_npy(fh, p), fsync=fsync)
        files[name] = FileRecord(target.name, nbytes, digest)
    record = ShardRecord(index, start, start + count, config_sha256, files, specs)
    atomic_write_bytes(folder / SHARD_RECORD_NAME, _record_bytes(record), fsync=fsync)
    return record


def specs_text(specs: Mapping[str, ArraySpec]) -> str:
    """Array specs for a message: ``{name: dtype[shape], ...}``."""
    return "{" + ", ".join(f"{k}: {s.dtype}{list(s.shape)}" for k, s in sorted(specs.items())) + "}"


def _write_npy(fh: IO[bytes], parts: Sequence[np.ndarray]) -> None:
    """The bytes ``np.save(fh, stack, allow_pickle=False)`` writes for ``stack``, the parts (of one dtype and
    shape) stacked along a new first axis in an array of their dtype, without making it: the format 1.0 header
    (which ``np.save`` picks whenever the header fits in it, as a shard's always does), then each part's C-order
    bytes."""
    first = np.asarray(parts[0])
    header = {"descr": np.lib.format.dtype_to_descr(first.dtype), "fortran_order": False,
              "shape": (len(parts), *first.shape)}
    np.lib.format.write_array_header_1_0(fh, header)
    for part in parts:
        fh.write(np.ascontiguousarray(part).reshape(-1).view(np.uint8))  # 0-d and empty parts included


def shard_folder(cache_dir: Path, index: int) -> Path:
    """``DIR/shards/NNNNN``, made a real folder: a symbolic link at ``shards`` or at the shard's own folder (planted
    there, or left by a copy) is removed, never written through, so a shard is always written inside ``DIR``."""
    cache_dir = Path(cache_dir)
    folder = cache_dir / shard_dirname(index)
    here = cache_dir
    for part in folder.relative_to(cache_dir).parts:
        here = here / part
        if here.is_symlink():
            here.unlink()  # the link only; its target is left alone
        here.mkdir(exist_ok=True)
    return folder


def shard_links(cache_dir: Path, record: ShardRecord) -> list[str]:
    """The symbolic links on the way to a shard's files (``shards``, the shard folder, its files): a kept shard
    must have none (a link would make a later rebuild write outside the cache)."""
    problems = []
    here = Path(cache_dir)
    for part in Path(record.dirname).parts:
        here = here / part
        if here.is_symlink():
            problems.append(f"{here.relative_to(cache_dir)}: a symbolic link")
            return problems
    for name in [SHARD_RECORD_NAME, *(record.files[k].file for k in sorted(record.files))]:
        if (here / name).is_symlink():
            problems.append(f"{name}: a symbolic link")
    return problems


def shard_kept_problems(cache_dir: Path, record: ShardRecord) -> list[str]:
    """What a resumed build checks before keeping a finished shard (empty list: keep it).

    No links on the way (:func:`shard_links`), the record and every file present with the size the manifest
    records (:func:`shard_files_present`), then every file's sha256 against the manifest's
    (:func:`shard_record_ok`): one sequential read of the shard, far cheaper than building it, and it catches
    a flipped byte that leaves the size as it was.
    """
    problems = shard_links(cache_dir, record)
    if problems:
        return problems
    problems = shard_files_present(cache_dir, record)
    if problems:
        return problems
    return shard_record_ok(cache_dir, record)


def _record_bytes(record: ShardRecord) -> bytes:
    return (json.dumps(record.to_dict(), indent=1) + "\n").encode("utf-8")


def read_shard_record(cache_dir: Path, index: int) -> ShardRecord | None:
    """The record of shard ``index`` if the shard was finished, else ``None`` (no record, or an unreadable one)."""
    path = cache_dir / shard_dirname(index) / SHARD_RECORD_NAME
    try:
        data: Any = json.loads(path.read_text(encoding="utf-8"))
        return ShardRecord.from_dict(data, path=str(path))
    except (OSError, json.JSONDecodeError, UnicodeDecodeError, CacheError):
        return None


def shard_record_ok(cache_dir: Path, record: ShardRecord) -> list[str]:
    """Re-hash the files of a shard; return the problems found (empty when every file matches its record)."""
    problems = []
    folder = cache_dir / record.dirname
    for name in sorted(record.files):
        frec = record.files[name]
        path = folder / frec.file
        if not path.is_file():
            problems.append(f"{frec.file}: missing")
            continue
        nbytes, digest = hash_file(path)
        if nbytes != frec.nbytes:
            problems.append(f"{frec.file}: {nbytes} bytes, the record says {frec.nbytes}")
        elif digest != frec.sha256:
            problems.append(f"{frec.file}: sha256 mismatch (file {digest[:12]}..., record {frec.sha256[:12]}...)")
    return problems


def shard_files_present(cache_dir: Path, record: ShardRecord) -> list[str]:
    """The cheap check of a finished shard: no hashing, only what the file system says.

    ``record`` is the shard's record as the manifest gives it.  The shard's own ``shard.json`` must exist and
    equal it, and every array file must exist with the size the record gives.  Returns the problems found (empty
    when all is there); :func:`shard_record_ok` re-hashes the files (``lanebench cache verify``).
    """
    problems = []
    on_disk = read_shard_record(cache_dir, record.index)
    if on_disk is None:
        problems.append(f"{SHARD_RECORD_NAME}: missing or unreadable")
    elif on_disk.to_dict() != record.to_dict():
        problems.append(f"{SHARD_RECORD_NAME}: differs from the manifest")
    folder = cache_dir / record.dirname
    for name in sorted(record.files):
        frec = record.files[name]
        try:
            nbytes = (folder / frec.file).stat().st_size
        except OSError:  # absent (or a folder on its path is not one)
            problems.append(f"{frec.file}: missing")
            continue
        if nbytes != frec.nbytes:
            problems.append(f"{frec.file}: {nbytes} bytes, the record says {frec.nbytes}")
    return problems


def open_shard_arrays(cache_dir: Path, record: ShardRecord) -> dict[str, np.ndarray]:
    """Memory-map the arrays of one shard read-only (``np.load(mmap_mode="r")``) and check their specs."""
    out = {}
    folder = cache_dir / record.dirname
    for name in sorted(record.files):
        path = folder / record.files[name].file
        try:
            arr = np.load(path, mmap_mode="r", allow_pickle=False)
        except FileNotFoundError as exc:
            raise CacheError(str(path), None, "shard file is missing (run 'lanebench cache verify')") from exc
        except (ValueError, OSError) as exc:
            raise CacheError(str(path), None, f"cannot read shard file: {exc}") from exc
        spec = record.arrays[name]
        got = ArraySpec.of(arr, per_frame=True)
        if got != spec or len(arr) != record.num_frames:
            raise CacheError(str(path), None, f"holds {arr.dtype.str} {arr.shape}, the manifest says {spec.dtype} "
                                              f"({record.num_frames}, {', '.join(map(str, spec.shape))})")
        out[name] = arr
    return out
