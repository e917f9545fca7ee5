"""Training caches: sharded, memory-mappable arrays of per-frame samples, with a manifest of sha256 digests.

* :func:`build_cache` — build (or resume) a cache over an annotation index with any per-frame sample function,
  in parallel through joblib (``loky``, ``threading``, ``dask``, ``ray``);
* :func:`verify_cache` — re-hash every shard and name the bad ones;
* :class:`CacheReader` — ``len(reader)``, ``reader[i] -> {name: array}`` as zero-copy memory-mapped views;
* :mod:`lanebench.cache.laneaf` — the LaneAF sample function (network-input image, instance mask, HAF, VAF).

This package never imports torch.
"""

from lanebench.cache.build import BACKENDS, BackendError, BuildReport, build_cache, load_image
from lanebench.cache.manifest import CACHE_SCHEMA_VERSION, CacheError, Manifest, read_manifest
from lanebench.cache.reader import CacheReader
from lanebench.cache.verify import ShardProblem, VerifyReport, verify_cache

__all__ = ["BACKENDS", "CACHE_SCHEMA_VERSION", "BackendError", "BuildReport", "CacheError", "CacheReader",
           "Manifest", "ShardProblem", "VerifyReport", "build_cache", "load_image", "read_manifest",
           "verify_cache"]
