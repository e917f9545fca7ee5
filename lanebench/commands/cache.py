"""``lanebench cache``: build, verify and describe LaneAF training caches."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from lanebench.commands._args import positive_float, positive_int

_BACKENDS = ("loky", "threading", "dask", "ray")  # = lanebench.cache.BACKENDS (not imported: start-up stays light)
_CONNECT_TIMEOUT = 10.0  # = lanebench.parallel.DEFAULT_CONNECT_TIMEOUT


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``cache build``, ``cache verify`` and ``cache info``."""
    p = sub.add_parser(
        "cache",
        help="build, verify and describe LaneAF training caches (sharded, memory-mappable arrays)",
        description="A training cache holds, for every frame of an annotation index, the network-input image "
        "(uint8), the instance mask and the HAF/VAF targets at output resolution, in shards of .npy files that "
        "are memory-mapped when read, with a manifest of the config, the frame list and every file's sha256.",
    )
    csub = p.add_subparsers(dest="cache_command", metavar="ACTION")
    csub.required = True

    b = csub.add_parser("build", help="build a cache from an annotation index (resumes an interrupted build)",
                        description="Build a cache; run it again with the same options to resume an interrupted "
                        "build (finished shards are kept, the result is byte-identical to an uninterrupted build); "
                        "on a complete cache it re-hashes every shard against the sizes and sha256 of its manifest and "
                        "rebuilds (and names) the ones that are missing, damaged or reached through a link. "
                        "A directory holding a cache of another config is refused.")
    b.add_argument("index", help="annotation index (.jsonl) written by 'lanebench convert'")
    b.add_argument("--geometry", required=True, metavar="PRESET|FILE",
                   help="label geometry: a preset (laneaf-culane, laneaf-tusimple or laneaf-llamas) or a .json / "
                   ".toml file holding one object of lanebench.geometry.Geometry fields: name, image_size [H, W], "
                   "crop_top, resize_to [H, W] (left out or null: no resize), and optionally input_scale, "
                   "output_stride, line_width, label_style, x_truncation (the form a cache's manifest.json "
                   "records under config.sample.geometry); or \"base\": a preset with the fields to replace (as "
                   "a training config's geometry + geometry_options)")
    b.add_argument("--root", help="dataset root the images are read from (default: the index header's source_root)")
    b.add_argument("--out", required=True, help="cache directory to create (or to resume)")
    b.add_argument("--workers", type=positive_int, default=None,
                   help="parallel workers: processes (loky) or threads (default 1); with dask/ray the size of "
                   "the local cluster started when no --scheduler is given (default: all cores)")
    b.add_argument("--backend", choices=_BACKENDS, default="loky",
                   help="joblib backend (default loky); dask and ray need their packages and a shared file "
                   "system for --out")
    b.add_argument("--scheduler", help="address of a Dask scheduler or Ray cluster (default: "
                   "$DASK_SCHEDULER_ADDRESS / $RAY_ADDRESS; without one a local cluster is started)")
    b.add_argument("--connect-timeout", type=positive_float, default=_CONNECT_TIMEOUT, metavar="SECONDS",
                   help=f"give up on a --scheduler that does not answer after this long (default {_CONNECT_TIMEOUT:g}; "
                   "an address where nothing listens fails at once)")
    b.add_argument("--shard-size", type=positive_int, default=256, help="frames per shard (default 256)")
    b.add_argument("--float16", action="store_true", help="store the affinity fields (HAF, VAF) as float16")
    b.add_argument("--no-progress", action="store_true", help="do not show a progress bar")
    b.set_defaults(func=run)

    v = csub.add_parser("verify", help="re-hash every shard and name the bad ones (exit 1 if any)")
    v.add_argument("dir", help="cache directory")
    v.add_argument("--no-progress", action="store_true", help="do not show a progress bar")
    v.set_defaults(func=run)

    i = csub.add_parser("info", help="describe a cache: config, geometry, arrays, shards, size")
    i.add_argument("dir", help="cache directory")
    i.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Dispatch to the action; backend and usage problems are printed as ``lanebench cache: error: ...``."""
    from lanebench.cache import BackendError

    action = {"build": _build, "verify": _verify, "info": _info}[args.cache_command]
    try:
        return action(args)
    except (BackendError, ValueError) as exc:
        from lanebench.errors import LaneFormatError

        if isinstance(exc, LaneFormatError):
            raise
        print(f"lanebench cache {args.cache_command}: error: {exc}", file=sys.stderr)
        return 1


_GEOMETRY_FILE_SUFFIXES = (".json", ".toml")


def load_geometry_file(path: str | Path) -> Any:
    """The :class:`lanebench.geometry.Geometry` of a ``.json`` or ``.toml`` file (one object of its fields).

    ``resize_to`` may be left out (TOML has no null): no resize.  A missing or malformed file, unknown or missing
    fields and values the geometry refuses raise :class:`~lanebench.errors.LaneFormatError` naming the file.
    """
    import dataclasses
    import json

    from lanebench.errors import LaneFormatError
    from lanebench.geometry import Geometry

    path = Path(path)
    where = str(path)
    suffix = path.suffix.lower()
    if suffix not in _GEOMETRY_FILE_SUFFIXES:
        raise LaneFormatError(where, None, "a geometry file must end in .json or .toml")
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise LaneFormatError(where, None, "geometry file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise LaneFormatError(where, None, f"cannot read the geometry file: {exc}") from None
    if suffix == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise LaneFormatError(where, exc.lineno, f"not valid JSON: {exc.msg}") from None
        except RecursionError:  # the parser recurses once per [ or {: a file of 200,000 [
            raise LaneFormatError(where, None, "JSON nested too deeply", kind="JSON nested too deep") from None
    else:
        try:
            from lanebench import _toml as tomllib
        except ModuleNotFoundError:  # Python 3.10
            raise LaneFormatError(where, None, "reading TOML needs Python >= 3.11; use a .json file") from None
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise LaneFormatError(where, None, f"not valid TOML: {exc}") from None
        except RecursionError:
            raise LaneFormatError(where, None, "TOML nested too deeply", kind="TOML nested too deep") from None
    if not isinstance(data, dict):
        raise LaneFormatError(where, None, f"expected one object of geometry fields, got {type(data).__name__}")
    if "base" in data:  # a preset with some fields replaced: the one way to derive a geometry
        from lanebench.geometry import derive_geometry

        options = {k: v for k, v in data.items() if k != "base"}
        try:
            return derive_geometry(data["base"], options)
        except (TypeError, ValueError) as exc:
            raise LaneFormatError(where, None, str(exc)) from None
    fields = [f.name for f in dataclasses.fields(Geometry)]
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise LaneFormatError(where, None, f"unknown geometry field(s) {', '.join(map(repr, unknown))}; known: "
                              f"{', '.join(fields)}")
    missing = [k for k in ("name", "image_size", "crop_top") if k not in data]
    if missing:
        raise LaneFormatError(where, None, f"missing geometry field(s) {', '.join(map(repr, missing))}")
    try:
        return Geometry.from_dict({"resize_to": None, **data})
    except (TypeError, ValueError) as exc:
        raise LaneFormatError(where, None, str(exc)) from None


def _geometry(text: str) -> Any:
    """``--geometry``: a preset name, or a geometry file (a path ending in .json or .toml)."""
    from lanebench.geometry import GEOMETRIES

    if text in GEOMETRIES:
        return text
    if Path(text).suffix.lower() in _GEOMETRY_FILE_SUFFIXES:
        return load_geometry_file(text)
    raise ValueError(f"unknown geometry {text!r}: give a preset ({', '.join(GEOMETRIES)}) or a .json / .toml "
                     "geometry file")


def _build(args: argparse.Namespace) -> int:
    from lanebench.cache.laneaf import build_laneaf_cache

    report = build_laneaf_cache(args.index, args.out, geometry=_geometry(args.geometry), root=args.root,
                                shard_size=args.shard_size, float16=args.float16, workers=args.workers,
                                backend=args.backend, scheduler=args.scheduler,
                                connect_timeout=args.connect_timeout, progress=not args.no_progress)
    print(report.format())
    note = _parallelism_note(args.workers, report.shards_built, report.frames_built)
    if note:
        print(note, file=sys.stderr)
    return 0


def _parallelism_note(workers: int | None, shards: int, frames: int) -> str | None:
    """The stderr note when ``--workers`` asked for more parallelism than there were shards to build (a shard is
    one worker's task), with the ``--shard-size`` that would give every worker one.

    >>> _parallelism_note(2, 1, 200)
    'note: --workers 2 but only 1 shard to build: a shard is one task, so it ran in one worker; --shard-size 100 \
would split these 200 frames into 2 shards'
    >>> _parallelism_note(2, 4, 900) is None
    True
    """
    if not workers or workers <= 1 or not shards or shards >= workers:
        return None
    size = max(1, -(-frames // workers))
    return (f"note: --workers {workers} but only {shards} shard{'s' if shards > 1 else ''} to build: a shard is one "
            f"task, so it ran in {'one worker' if shards == 1 else f'{shards} workers'}; --shard-size {size} would "
            f"split these {frames} frames into {-(-frames // size)} shards")


def _verify(args: argparse.Namespace) -> int:
    from lanebench.cache import verify_cache

    report = verify_cache(args.dir, progress=not args.no_progress)
    print(report.format())
    return 0 if report.ok else 1


def _info(args: argparse.Namespace) -> int:
    from lanebench.cache.info import describe

    print(describe(args.dir))
    return 0
