"""The manifest of a training cache: how it was made, what it holds, and the hash of every file.

A cache directory looks like this::

    DIR/manifest.json            config, frame list, array specs, shard records (written last)
    DIR/shards/00000/image.npy   one .npy file per array per shard, frames stacked on axis 0
    DIR/shards/00000/...
    DIR/shards/00000/shard.json  the shard's record (its files' sha256), written after its arrays

``manifest.json`` is written twice: when a build starts (``"complete": false``, no shard records) and when it ends
(``"complete": true``, every shard record).  Its content depends only on the build's config and the data, never on
timing, worker count or interruptions, so a resumed build ends byte-identical to an uninterrupted one.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lanebench.errors import LaneFormatError

__all__ = ["CACHE_SCHEMA_VERSION", "MANIFEST_NAME", "SHARD_RECORD_NAME", "ArraySpec", "CacheError", "FileRecord",
           "Manifest", "ShardRecord", "canonical_json", "config_digest", "read_manifest", "shard_dirname",
           "shard_ranges"]

#: Version of the cache layout and manifest; a reader refuses any other.
CACHE_SCHEMA_VERSION = 1
MANIFEST_NAME = "manifest.json"
SHARD_RECORD_NAME = "shard.json"


class CacheError(LaneFormatError):
    """A cache directory that cannot be used as asked (another config, incomplete, corrupt, not a cache).

    ``path`` is the file or directory at fault; ``line`` is ``None`` unless a JSON line is meant.

    >>> str(CacheError("out/manifest.json", None, "built with another config"))
    'out/manifest.json: built with another config'
    """


def canonical_json(value: Any) -> str:
    """JSON with sorted keys and no spaces: the form that is hashed.

    >>> canonical_json({"b": 1, "a": [1.5, None]})
    '{"a":[1.5,null],"b":1}'
    """
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False)


def config_digest(config: Mapping[str, Any]) -> str:
    """sha256 (hex) of the canonical JSON of a build config."""
    return hashlib.sha256(canonical_json(config).encode("utf-8")).hexdigest()


def shard_ranges(num_frames: int, shard_size: int) -> list[tuple[int, int]]:
    """``[start, stop)`` frame ranges of the shards: ``shard_size`` frames each, the last one shorter.

    >>> shard_ranges(10, 4)
    [(0, 4), (4, 8), (8, 10)]
    >>> shard_ranges(0, 4)
    []
    """
    if shard_size < 1:
        raise ValueError(f"shard_size must be >= 1, got {shard_size}")
    return [(s, min(s + shard_size, num_frames)) for s in range(0, num_frames, shard_size)]


def shard_dirname(index: int) -> str:
    """Relative folder of shard ``index``.

    >>> shard_dirname(3)
    'shards/00003'
    """
    return f"shards/{index:05d}"


@dataclass(frozen=True)
class ArraySpec:
    """dtype and per-frame shape of one cached array.

    >>> ArraySpec.of(np.zeros((8, 72, 208), np.uint8), per_frame=True)
    ArraySpec(dtype='|u1', shape=(72, 208))
    """

    dtype: str
    shape: tuple[int, ...]

    @classmethod
    def of(cls, array: np.ndarray, *, per_frame: bool = False) -> ArraySpec:
        """The spec of ``array`` (without its first axis when ``per_frame``)."""
        shape = array.shape[1:] if per_frame else array.shape
        return cls(array.dtype.str, tuple(int(s) for s in shape))

    def to_dict(self) -> dict[str, Any]:
        return {"dtype": self.dtype, "shape": list(self.shape)}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ArraySpec:
        return cls(str(d["dtype"]), tuple(int(s) for s in d["shape"]))


@dataclass(frozen=True)
class FileRecord:
    """One array file of a shard: its name relative to the shard folder, size and sha256."""

    file: str
    nbytes: int
    sha256: str

    def to_dict(self) -> dict[str, Any]:
        return {"file": self.file, "nbytes": self.nbytes, "sha256": self.sha256}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> FileRecord:
        return cls(str(d["file"]), int(d["nbytes"]), str(d["sha256"]))


@dataclass(frozen=True)
class ShardRecord:
    """What a finished shard holds: frames ``[start, stop)``, one file and one spec per array.

    ``sha256`` is the shard's own digest (over its array names and file digests), ``config_sha256`` the digest of
    the build config that wrote it, so that a shard can never be mixed into a cache of another config.
    """

    index: int
    start: int
    stop: int
    config_sha256: str
    files: Mapping[str, FileRecord]
    arrays: Mapping[str, ArraySpec]

    @property
    def num_frames(self) -> int:
        return self.stop - self.start

    @property
    def dirname(self) -> str:
        return shard_dirname(self.index)

    @property
    def sha256(self) -> str:
        """Digest of the shard: sha256 over ``name:file-sha256`` lines in name order."""
        text = "".join(f"{name}:{self.files[name].sha256}\n" for name in sorted(self.files))
        return hashlib.sha256(text.encode("utf-8")).hexdigest()

    def to_dict(self) -> dict[str, Any]:
        return {
            "index": self.index, "start": self.start, "stop": self.stop, "sha256": self.sha256,
            "config_sha256": self.config_sha256,
            "files": {k: self.files[k].to_dict() for k in sorted(self.files)},
            "arrays": {k: self.arrays[k].to_dict() for k in sorted(self.arrays)},
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], *, path: str = "<shard record>") -> ShardRecord:
        try:
            rec = cls(int(d["index"]), int(d["start"]), int(d["stop"]), str(d["config_sha256"]),
                      {k: FileRecord.from_dict(v) for k, v in d["files"].items()},
                      {k: ArraySpec.from_dict(v) for k, v in d["arrays"].items()})
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise CacheError(path, None, f"malformed shard record: {exc!r}") from exc
        if "sha256" in d and d["sha256"] != rec.sha256:
            raise CacheError(path, None, "shard record's sha256 does not match its file digests (edited record?)")
        return rec


@dataclass(frozen=True)
class Manifest:
    """The content of ``manifest.json``.

    Parameters
    ----------
    config:
        The build config (JSON-serialisable): sample function and its settings (geometry), ``float16``,
        ``shard_size``, the index digest.  A build refuses to resume into a cache whose config differs.
    frames:
        ``image_path`` of every frame, in cache order.
    shard_size:
        Frames per shard (the last one may hold fewer).
    complete:
        ``True`` once every shard is written and recorded.
    shards:
        Shard records in index order (empty until complete).
    arrays:
        Name -> per-frame :class:`ArraySpec` (empty until complete).
    """

    config: Mapping[str, Any]
    frames: tuple[str, ...]
    shard_size: int
    complete: bool = False
    shards: tuple[ShardRecord, ...] = ()
    arrays: Mapping[str, ArraySpec] = field(default_factory=dict)
    schema_version: int = CACHE_SCHEMA_VERSION

    @property
    def num_frames(self) -> int:
        return len(self.frames)

    @property
    def num_shards(self) -> int:
        return len(shard_ranges(self.num_frames, self.shard_size))

    @property
    def config_sha256(self) -> str:
        return config_digest(self.config)

    def to_dict(self) -> dict[str, Any]:
        return {
            "lanebench_cache": self.schema_version,
            "complete": self.complete,
            "config": self.config,
            "config_sha256": self.config_sha256,
            "num_frames": self.num_frames,
            "shard_size": self.shard_size,
            "num_shards": self.num_shards,
            "arrays": {k: self.arrays[k].to_dict() for k in sorted(self.arrays)},
            "shards": [s.to_dict() for s in self.shards],
            "frames": list(self.frames),
        }

    def to_bytes(self) -> bytes:
        """The file content: deterministic (key order fixed, one frame per line)."""
        return (json.dumps(self.to_dict(), indent=1, allow_nan=False) + "\n").encode("utf-8")

    @classmethod
    def from_dict(cls, d: Any, *, path: str = MANIFEST_NAME) -> Manifest:
        if not isinstance(d, dict) or "lanebench_cache" not in d:
            raise CacheError(path, None, "not a lanebench cache manifest (no 'lanebench_cache' key)")
        version = d["lanebench_cache"]
        if version != CACHE_SCHEMA_VERSION:
            raise CacheError(path, None, f"cache schema version {version!r} is not supported (this lanebench "
                                         f"reads version {CACHE_SCHEMA_VERSION}); rebuild the cache")
        try:
            man = cls(dict(d["config"]), tuple(str(f) for f in d["frames"]), int(d["shard_size"]),
                      bool(d["complete"]), tuple(ShardRecord.from_dict(s, path=path) for s in d["shards"]),
                      {k: ArraySpec.from_dict(v) for k, v in d["arrays"].items()}, version)
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise CacheError(path, None, f"malformed manifest: {exc!r}") from exc
        if man.complete and len(man.shards) != man.num_shards:
            raise CacheError(path, None, f"manifest lists {len(man.shards)} shards, expected {man.num_shards}")
        return man


def read_manifest(cache_dir: str | os.PathLike[str]) -> Manifest:
    """Read ``DIR/manifest.json``; a missing or malformed one raises :class:`CacheError`."""
    path = Path(cache_dir) / MANIFEST_NAME
    if not path.is_file():
        raise CacheError(str(cache_dir), None, f"not a lanebench cache (no {MANIFEST_NAME})")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CacheError(str(path), None, f"manifest is not valid JSON: {exc}") from exc
    return Manifest.from_dict(data, path=str(path))
