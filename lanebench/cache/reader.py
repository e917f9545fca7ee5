"""Read a finished training cache: frame ``i`` as a dict of memory-mapped, read-only array views."""

from __future__ import annotations

import bisect
import os
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from lanebench.cache.manifest import SHARD_RECORD_NAME, ArraySpec, CacheError, Manifest, read_manifest, shard_dirname
from lanebench.cache.shards import open_shard_arrays

__all__ = ["CacheReader"]


class CacheReader:
    """Random access to the frames of a cache built by :func:`lanebench.cache.build_cache`.

    Shards are memory-mapped on first use (``np.load(mmap_mode="r")``), so ``reader[i]`` copies nothing: each
    value is a read-only view into the shard file.  Floating-point arrays are float16 when the cache was built
    with ``float16=True``.  A reader pickles without its open maps (each DataLoader worker maps its own).

    Parameters
    ----------
    cache_dir:
        A directory holding a *complete* cache; an unfinished build or a missing manifest raises
        :class:`~lanebench.cache.manifest.CacheError`.

    Examples
    --------
    ``reader = CacheReader("cache/culane-train"); sample = reader[0]; sample["image"].shape  # (288, 832, 3)``
    """

    def __init__(self, cache_dir: str | os.PathLike[str]) -> None:
        self._dir = Path(cache_dir)
        man = read_manifest(self._dir)
        if not man.complete:
            done = sum((self._dir / shard_dirname(k) / SHARD_RECORD_NAME).is_file() for k in range(man.num_shards))
            raise CacheError(str(self._dir), None, f"the cache is unfinished ({done} of {man.num_shards} shards "
                             "written); run 'lanebench cache build' again with the same options to resume it")
        self._manifest = man
        self._starts = [s.start for s in man.shards]
        self._maps: dict[int, dict[str, np.ndarray]] = {}

    @property
    def manifest(self) -> Manifest:
        """The cache's manifest (config, frame list, shard records)."""
        return self._manifest

    @property
    def arrays(self) -> Mapping[str, ArraySpec]:
        """Name -> per-frame dtype and shape."""
        return self._manifest.arrays

    @property
    def config(self) -> Mapping[str, Any]:
        """The build config (sample settings, geometry, float16, shard size, index digest)."""
        return self._manifest.config

    def __len__(self) -> int:
        return self._manifest.num_frames

    def image_path(self, i: int) -> str:
        """``image_path`` of frame ``i`` (as in the index)."""
        return self._manifest.frames[self._index(i)]

    def _index(self, i: int) -> int:
        n = len(self)
        if not isinstance(i, (int, np.integer)) or isinstance(i, bool):
            raise TypeError(f"cache index must be an integer, not {type(i).__name__}")
        j = int(i) + n if i < 0 else int(i)
        if not 0 <= j < n:
            raise IndexError(f"frame {i} out of range for a cache of {n} frames")
        return j

    def shard(self, k: int) -> dict[str, np.ndarray]:
        """The memory-mapped arrays of shard ``k`` (frames stacked on axis 0)."""
        if not 0 <= k < len(self._manifest.shards):
            raise IndexError(f"shard {k} out of range ({len(self._manifest.shards)} shards)")
        maps = self._maps.get(k)
        if maps is None:
            maps = open_shard_arrays(self._dir, self._manifest.shards[k])
            self._maps[k] = maps
        return maps

    def __getitem__(self, i: int) -> dict[str, np.ndarray]:
        j = self._index(i)
        k = bisect.bisect_right(self._starts, j) - 1
        local = j - self._starts[k]
        return {name: np.asarray(arr[local]) for name, arr in self.shard(k).items()}

    def __iter__(self) -> Iterator[dict[str, np.ndarray]]:
        for i in range(len(self)):
            yield self[i]

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_maps"] = {}
        return state

    def __repr__(self) -> str:
        return f"CacheReader({str(self._dir)!r}, frames={len(self)}, shards={len(self._manifest.shards)})"
