"""Build a training cache from an annotation index: one task per shard, run in parallel through joblib.

The build is generic over a *sample function* ``sample_fn(frame, image) -> {name: ndarray}`` (for LaneAF:
:func:`lanebench.cache.laneaf.laneaf_sample_fn`), which must return the same names, dtypes and shapes for every
frame.  A shard is a slice of ``shard_size`` consecutive frames; its task reads the images, calls the sample
function, stacks the results and writes one ``.npy`` file per name (see :mod:`lanebench.cache.shards`).

Parallelism is a joblib backend switch: ``loky`` (processes, the default), ``threading``, ``dask`` (a
``distributed`` cluster) or ``ray``.  With ``dask`` and ``ray`` the workers write the shard files themselves, so
``out_dir`` must be on a file system that every worker sees.

Resume: the build writes ``manifest.json`` first (``complete: false``), every shard atomically, and the final
manifest last.  A build started on a directory that holds an unfinished cache of the same config keeps every
finished shard whose files still match their record (re-hashed) and builds the rest; the directory then ends
byte-identical to one built without interruption.  A build started on a complete cache of the same config checks
every shard it would keep (no symbolic link on its way, its record and its files present with the sizes and the
sha256 the manifest records: one sequential read, far cheaper than building, and a flipped byte is caught) and
rebuilds the shards that fail, saying which and why (:attr:`BuildReport.repaired`); with nothing to rebuild it
does nothing.  A directory built with another config
is refused.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import re
import sys
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lanebench.cache.manifest import (
    MANIFEST_NAME,
    ArraySpec,
    CacheError,
    Manifest,
    ShardRecord,
    canonical_json,
    read_manifest,
    shard_dirname,
    shard_ranges,
)
from lanebench.cache.shards import (
    TMP_SUFFIX,
    atomic_write_bytes,
    hash_file,
    read_shard_record,
    remove_stale_temps,
    shard_kept_problems,
    specs_text,
    write_shard,
)
from lanebench.errors import LaneFormatError
from lanebench.frame import Frame
from lanebench.index import frame_from_record, frame_to_record, iter_index, read_header
from lanebench.locks import exclusive_lock
from lanebench.parallel import BACKENDS, CLUSTER_BACKENDS, DEFAULT_CONNECT_TIMEOUT, BackendError, parallel_backend

__all__ = ["BACKENDS", "BackendError", "BuildReport", "SampleFn", "build_cache", "load_image"]

#: A per-frame sample function: ``(frame, image) -> {name: array}`` with fixed names, dtypes and shapes.
SampleFn = Callable[[Frame, np.ndarray], Mapping[str, np.ndarray]]

# BACKENDS (the joblib backends a build can run on) and BackendError come from lanebench.parallel

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_LOCK_NAME = ".lock"


@dataclass(frozen=True)
class BuildReport:
    """What a build did: shards built now and shards kept from an earlier build.

    ``repaired`` names the shards an earlier build had finished that were rebuilt because their files were not
    as recorded, one ``"shard 00003 (frames 9-11): haf.npy: missing"`` line each (they count in
    ``shards_built``).
    """

    out_dir: str
    num_frames: int
    num_shards: int
    shards_built: int
    shards_reused: int
    frames_built: int
    seconds: float
    repaired: tuple[str, ...] = ()

    @property
    def frames_per_second(self) -> float:
        """Frames built per second of wall time (reused shards not counted)."""
        return self.frames_built / self.seconds if self.seconds > 0 else float("nan")

    def format(self) -> str:
        """One line for the CLI."""
        if not self.shards_built:
            return (f"cache {self.out_dir}: {self.num_frames} frames in {self.num_shards} shard(s), all already "
                    "built: nothing to do")
        kept = f", kept {self.shards_reused} finished shard(s)" if self.shards_reused else ""
        line = (f"cache {self.out_dir}: {self.num_frames} frames in {self.num_shards} shard(s); built "
                f"{self.shards_built} shard(s) ({self.frames_built} frames) in {self.seconds:.1f} s "
                f"({self.frames_per_second:.1f} frames/s){kept}")
        if not self.repaired:
            return line
        head = (f"rebuilt {len(self.repaired)} finished shard(s) whose files were not as recorded "
                "(missing, another size or another hash):")
        return "\n".join([line, head, *(f"  {r}" for r in self.repaired)])


# --------------------------------------------------------------------------------------------------------------
# per-shard work (runs in the workers)


def load_image(root: str | os.PathLike[str], frame: Frame, *, where: str = "") -> np.ndarray:
    """Read ``root / frame.image_path`` as ``cv2.imread`` does (uint8 H x W x 3, BGR; JPEG files through a faster
    decoder where it gives the same pixels, :func:`lanebench.images.read_color`) and check its size.

    A missing, unreadable or undecodable image, or one whose size differs from ``frame.image_size``, raises
    :class:`LaneFormatError` naming the image file (``where`` says which index entry needs it).
    """
    from lanebench.images import read_color

    path = Path(root) / frame.image_path
    suffix = f" (needed by {where})" if where else ""
    if not path.is_file():  # checked first: a clearer message than open()'s
        raise LaneFormatError(str(path), None, "image file not found" + suffix)
    try:
        img = read_color(path)
    except OSError as exc:
        raise LaneFormatError(str(path), None, f"cannot read the image: {exc.strerror or exc}{suffix}") from None
    if img is None:
        raise LaneFormatError(str(path), None, "cv2 cannot decode this image" + suffix)
    if img.shape[:2] != tuple(frame.image_size):
        raise LaneFormatError(str(path), None, f"image is {img.shape[0]}x{img.shape[1]} (HxW) but the index says "
                                               f"{frame.image_size[0]}x{frame.image_size[1]}{suffix}")
    return img


def _check_sample(sample: Any, frame: Frame, float16: bool) -> dict[str, np.ndarray]:
    if not isinstance(sample, Mapping) or not sample:
        raise ValueError(f"sample function returned {type(sample).__name__} for {frame.image_path!r}; "
                         "expected a non-empty dict of numpy arrays")
    out = {}
    for name, arr in sample.items():
        if not isinstance(name, str) or not _NAME.match(name):
            raise ValueError(f"sample array name {name!r} for {frame.image_path!r} is not an identifier")
        if not isinstance(arr, np.ndarray) or arr.dtype.kind not in "biuf":
            raise ValueError(f"sample array {name!r} for {frame.image_path!r} must be a numeric numpy array, got "
                             f"{getattr(arr, 'dtype', type(arr).__name__)}")
        if float16 and arr.dtype.kind == "f" and arr.dtype != np.float16:
            with np.errstate(over="ignore"):
                half = arr.astype(np.float16)
            if not np.isfinite(half).all() and np.isfinite(arr).all():
                raise ValueError(f"sample array {name!r} for {frame.image_path!r} overflows float16")
            arr = half
        else:
            # a copy of its own: the shard is written when all its frames are made, and a sample function may
            # hand back the same buffer at every call (or a view that would keep its whole image alive)
            arr = arr.copy()
        out[name] = arr
    return out


@dataclass(frozen=True)
class _ShardTask:
    index: int
    start: int
    records: tuple[dict[str, Any], ...]  # index records (Frame objects do not pickle: mappingproxy attrs)
    index_path: str
    root: str
    out_dir: str
    sample_fn: SampleFn
    float16: bool
    config_sha256: str
    fsync: bool
    cv2_threads: int | None  # set in worker processes so that N workers x cv2's own threads fit the cores


def _build_shard(task: _ShardTask) -> ShardRecord:
    if task.cv2_threads is not None:
        import cv2

        cv2.setNumThreads(task.cv2_threads)
    samples: list[dict[str, np.ndarray]] = []
    want: dict[str, ArraySpec] = {}
    for j, rec in enumerate(task.records):
        frame = frame_from_record(rec, path=task.index_path)
        where = f"frame {task.start + j} of {task.index_path}"
        image = load_image(task.root, frame, where=where)
        try:
            sample = task.sample_fn(frame, image)
        except Exception as exc:
            if not isinstance(exc, LaneFormatError) and hasattr(exc, "add_note"):  # Python >= 3.11
                exc.add_note(f"while making the sample of {frame.image_path!r} ({where})")
            raise
        sample = _check_sample(sample, frame, task.float16)
        got = {k: ArraySpec.of(a) for k, a in sample.items()}
        if j == 0:
            first, want = frame.image_path, got
        elif got != want:
            raise ValueError(f"sample function returned {specs_text(got)} for {frame.image_path!r} but "
                             f"{specs_text(want)} for {first!r}: every frame must give the same names, dtypes "
                             "and shapes")
        samples.append(sample)
    return write_shard(Path(task.out_dir), task.index, task.start, samples, config_sha256=task.config_sha256,
                       fsync=task.fsync)


# --------------------------------------------------------------------------------------------------------------
# backends: lanebench.parallel.parallel_backend (the same for the evaluators)


def _cluster_failure(exc: BaseException, backend: str) -> BackendError | None:
    """The error to report when a cluster lost a worker (or its connection) during the build, else None.

    Dask gives up on a task after a few workers died running it (``KilledWorker``), Ray when the actor that ran
    it died; any exception of the cluster's own packages counts, but an error raised by the task itself (a
    missing image, a bad sample) is re-raised as it is.
    """
    if backend not in CLUSTER_BACKENDS or isinstance(exc, (LaneFormatError, ValueError)):
        return None
    module = type(exc).__module__ or ""
    if module.split(".")[0] not in ("distributed", "dask", "ray"):
        return None
    return BackendError(f"backend {backend!r}: the cluster failed during the build ({type(exc).__name__}: "
                        f"{str(exc).splitlines()[0] if str(exc) else ''}); every finished shard is kept: run the "
                        "same command again to resume")


# --------------------------------------------------------------------------------------------------------------
# the build


def _cv2_threads(backend: str, workers: int | None) -> int | None:
    """cv2 threads per worker process: the cores shared among the loky workers, 1 on a cluster, else untouched."""
    if backend == "loky" and (workers or 1) > 1:
        import joblib

        return max(1, joblib.cpu_count() // workers)
    return 1 if backend in ("dask", "ray") else None


# ray's joblib backend only returns lists: it is fed chunks of tasks so that the progress bar still moves
_RETURN_AS = {"loky": "generator_unordered", "threading": "generator_unordered", "dask": "generator_unordered",
              "ray": "list"}
_LIST_CHUNK = 32


def _results(parallel: Any, tasks: Iterator[Any]) -> Iterator[ShardRecord]:
    if parallel.return_generator:
        yield from parallel(tasks)
        return
    while chunk := list(itertools.islice(tasks, _LIST_CHUNK)):
        yield from parallel(chunk)


def _flatten(d: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(d, Mapping):
        out: dict[str, Any] = {}
        for k, v in d.items():
            out.update(_flatten(v, f"{prefix}{k}."))
        return out or {prefix[:-1]: {}}
    return {prefix[:-1]: d}


def _config_difference(old: Mapping[str, Any], new: Mapping[str, Any]) -> str:
    a, b = _flatten(old), _flatten(new)
    diffs = [f"{k}: cache has {a.get(k, '<absent>')!r}, this build has {b.get(k, '<absent>')!r}"
             for k in sorted(set(a) | set(b)) if a.get(k, "<absent>") != b.get(k, "<absent>")]
    shown = "; ".join(diffs[:5]) + (f"; and {len(diffs) - 5} more" if len(diffs) > 5 else "")
    return shown


@contextlib.contextmanager
def _locked(out: Path) -> Iterator[None]:
    busy = CacheError(str(out), None, f"another build is writing this cache right now (it holds {_LOCK_NAME})")
    with exclusive_lock(out / _LOCK_NAME, busy):
        yield


def _open_dir(out: Path, fresh: Manifest) -> Manifest | None:
    """Check ``out`` can take this build; return the manifest already there (None for a new cache)."""
    man_path = out / MANIFEST_NAME
    if man_path.exists():
        old = read_manifest(out)
        if old.config != fresh.config:
            raise CacheError(str(man_path), None, "this cache was built with another config and cannot be resumed "
                             f"with this one ({_config_difference(old.config, fresh.config)}); use another --out "
                             "or delete the directory")
        if old.frames != fresh.frames or old.shard_size != fresh.shard_size:
            raise CacheError(str(man_path), None, "this cache holds another frame list; use another --out or "
                             "delete the directory")
        return old
    others = [p.name for p in out.iterdir() if p.name != _LOCK_NAME and not p.name.endswith(TMP_SUFFIX)]
    if others:
        raise CacheError(str(out), None, f"directory is not empty and holds no {MANIFEST_NAME} (found "
                         f"{', '.join(sorted(others)[:3])}{', ...' if len(others) > 3 else ''}); refusing to "
                         "write a cache into it")
    return None


def build_cache(
    index_path: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    sample_fn: SampleFn,
    *,
    sample_config: Mapping[str, Any],
    root: str | os.PathLike[str] | None = None,
    shard_size: int = 256,
    float16: bool = False,
    workers: int | None = None,
    backend: str = "loky",
    scheduler: str | None = None,
    connect_timeout: float = DEFAULT_CONNECT_TIMEOUT,
    progress: bool = True,
    fsync: bool = True,
) -> BuildReport:
    """Build (or resume building) a sharded, memory-mappable cache of ``sample_fn`` over an index.

    Parameters
    ----------
    index_path:
        Annotation index (``.jsonl``) whose frames are cached, in index order.
    out_dir:
        Cache directory: new, empty, or holding a build of the same config: an unfinished one is resumed, a
        complete one has the shards that fail the check of a kept shard rebuilt (a file missing, a link, another
        size or a sha256 that differs from the manifest's: :func:`~lanebench.cache.shards.shard_kept_problems`).
    sample_fn:
        ``(frame, image) -> {name: ndarray}``; ``image`` is ``cv2.imread``'s uint8 H x W x 3 BGR array.  The
        same names, dtypes and shapes for every frame.  Must be picklable for process backends.
    sample_config:
        JSON-serialisable description of ``sample_fn`` and its settings (e.g. the geometry); part of the
        cache's config, so that a cache made with other settings is never resumed.
    root:
        Dataset root the images are read from (default: the index header's ``source_root``).
    shard_size:
        Frames per shard.
    float16:
        Store floating-point arrays as float16 (integer arrays are kept as they are).
    workers:
        Parallel tasks: processes for ``loky``, threads for ``threading`` (default 1); for ``dask``/``ray`` the
        size of the local cluster started when no cluster address is given (default: all cores).
    backend:
        One of :data:`BACKENDS`.
    scheduler:
        Address of a Dask scheduler or Ray cluster (default: ``$DASK_SCHEDULER_ADDRESS`` / ``$RAY_ADDRESS``;
        without one a local cluster is started).
    connect_timeout:
        Seconds to reach ``scheduler`` before giving up (an address where nothing listens fails at once).
    progress:
        Show a tqdm progress bar on stderr (when stderr is a terminal).
    fsync:
        ``fsync`` every file before renaming it into place (durable across power loss).

    Returns
    -------
    BuildReport

    Raises
    ------
    CacheError
        ``out_dir`` holds a cache of another config, or is a non-empty directory that is not a cache.
    LaneFormatError
        A malformed index, a missing or unreadable image (the message names the file).
    BackendError
        The backend's package is not installed or its cluster cannot be reached.
    """
    from tqdm import tqdm

    from lanebench import __version__

    t0 = time.perf_counter()
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS)}")
    if workers is not None and workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    index_path = str(index_path)
    header = read_header(index_path)
    if root is None:
        if not header.source_root:
            raise LaneFormatError(index_path, 1, "the index header has no source_root; give the dataset root")
        root = header.source_root
    frames = tuple(f.image_path for f in iter_index(index_path))  # pass 1: validates every record up front
    if not frames:
        raise LaneFormatError(index_path, None, "the index holds no frames: nothing to cache")
    config = {
        "lanebench_version": __version__,
        "sample": dict(sample_config),
        "float16": bool(float16),
        "shard_size": int(shard_size),
        "index": {"sha256": hash_file(Path(index_path))[1], "frames": len(frames), "dataset": header.dataset,
                  "split": header.split, "converter_version": header.converter_version},
    }
    try:  # the JSON form (sorted keys, lists for tuples) is what a resumed build compares against
        config = json.loads(canonical_json(config))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"sample_config must be JSON-serialisable: {exc}") from exc
    fresh = Manifest(config, frames, int(shard_size))
    cfg_sha = fresh.config_sha256
    ranges = shard_ranges(len(frames), int(shard_size))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)

    with _locked(out):
        old = _open_dir(out, fresh)
        records: dict[int, ShardRecord] = {}
        repaired: list[str] = []
        if old is not None and old.complete:  # sizes, then each file's sha256 against the manifest (one read)
            for k, rec in enumerate(old.shards):
                problems = shard_kept_problems(out, rec)
                if problems:
                    repaired.append(_repair_line(k, ranges[k], problems))
                else:
                    records[k] = rec
            if not repaired:
                return BuildReport(str(out), len(frames), len(ranges), 0, len(ranges), 0,
                                   time.perf_counter() - t0)
        remove_stale_temps(out)
        if old is None or not old.complete:
            for k, (start, stop) in enumerate(ranges):
                rec = read_shard_record(out, k)
                if rec is None or rec.config_sha256 != cfg_sha or (rec.start, rec.stop) != (start, stop):
                    continue
                problems = shard_kept_problems(out, rec)
                if problems:
                    repaired.append(_repair_line(k, ranges[k], problems))
                else:
                    records[k] = rec
        reused = len(records)
        todo_frames = sum(stop - start for k, (start, stop) in enumerate(ranges) if k not in records)

        cv2_threads = _cv2_threads(backend, workers)
        abs_root, abs_out = os.path.abspath(root), os.path.abspath(out)  # workers may run elsewhere

        def tasks() -> Iterator[Any]:  # pass 2: stream the index, one task per unfinished shard
            from joblib import delayed

            buf: list[dict[str, Any]] = []
            k = 0
            for frame in iter_index(index_path):
                buf.append(frame_to_record(frame))
                if len(buf) == ranges[k][1] - ranges[k][0]:
                    if k not in records:
                        yield delayed(_build_shard)(_ShardTask(k, ranges[k][0], tuple(buf), index_path, abs_root,
                                                               abs_out, sample_fn, bool(float16), cfg_sha,
                                                               fsync, cv2_threads))
                    buf = []
                    k += 1

        if todo_frames:
            from joblib import Parallel

            with parallel_backend(backend, workers=workers, scheduler=scheduler,  # reach the cluster first
                                  connect_timeout=connect_timeout) as n_jobs:
                if old is None or old.complete:  # a complete cache under repair reads as unfinished until done
                    atomic_write_bytes(out / MANIFEST_NAME, fresh.to_bytes(), fsync=fsync)
                with tqdm(total=len(frames), initial=len(frames) - todo_frames, unit="frame", desc="cache build",
                          disable=None if progress else True, file=sys.stderr) as bar:
                    try:
                        for rec in _results(Parallel(n_jobs=n_jobs, return_as=_RETURN_AS[backend]), tasks()):
                            records[rec.index] = rec
                            bar.update(rec.num_frames)
                    except Exception as exc:
                        failure = _cluster_failure(exc, backend)
                        if failure is None:
                            raise
                        raise failure from exc
            # A worker killed while writing a shard leaves that shard's temporary file behind; the shard itself was
            # written again (Dask reruns the task elsewhere), so the leftover goes before the manifest says done.
            remove_stale_temps(out)

        ordered = tuple(records[k] for k in range(len(ranges)))
        arrays = dict(ordered[0].arrays)
        for rec in ordered[1:]:
            if dict(rec.arrays) != arrays:
                raise CacheError(str(out / shard_dirname(rec.index)), None,
                                 f"shard holds {specs_text(rec.arrays)} but shard 0 holds {specs_text(arrays)}: "
                                 "the sample function must give the same names, dtypes and shapes for every frame")
        final = Manifest(config, frames, int(shard_size), True, ordered, arrays)
        atomic_write_bytes(out / MANIFEST_NAME, final.to_bytes(), fsync=fsync)
    built = len(ranges) - reused
    return BuildReport(str(out), len(frames), len(ranges), built, reused, todo_frames, time.perf_counter() - t0,
                       tuple(repaired))


def _repair_line(k: int, frame_range: tuple[int, int], problems: list[str]) -> str:
    return f"shard {k:05d} (frames {frame_range[0]}-{frame_range[1] - 1}): {'; '.join(problems)}"
