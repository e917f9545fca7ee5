"""The benchmark registry: one :class:`BenchmarkSpec` per benchmark (or annotation format), nothing else.

Everything that differs between benchmarks is either a field of its spec (names, splits, sizes, table layout) or a
*hook*: a function with a fixed name on one of the benchmark's own modules (``converters/<name>.py``,
``evaluators/<name>.py``, ``lanebench/synth/<name>.py``), found through the spec.  The CLI's choice lists, the
table titles, ``lanebench show``, ``lanebench predict``, ``lanebench synth``, the LaneAF baseline and the tests all
read this registry; none of them spells a benchmark's name.  ``docs/architecture.md`` ("Adding a benchmark, step
by step") lists the hooks each module provides.

This module imports only the standard library (``lanebench --help`` reads it), and resolving a hook imports only
the module that holds it.

>>> get_benchmark("culane").title
'CULane'
>>> "llamas" in benchmark_names(kind="evaluator")
True
>>> get_benchmark("kitti")  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
ValueError: unknown benchmark 'kitti'; choose one of: tusimple, culane, llamas...
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any

__all__ = ["KINDS", "REGISTRY", "BenchmarkSpec", "TableColumn", "TableOption", "benchmark_names", "get_benchmark",
           "hook", "module_of", "register", "resolve_reference", "specs", "unregister"]

#: What a spec can be asked for: ``benchmark_names(kind=...)`` keeps the specs that have that module.
KINDS: tuple[str, ...] = ("converter", "evaluator", "synth", "geometry", "table", "lane_writer")


@dataclass(frozen=True)
class TableColumn:
    """One metric column of a paper-style table (``lanebench table``).

    ``key`` is the metric's name in a run and in the simple results schema, ``header`` the column header as papers
    print it, ``better`` ``"higher"`` or ``"lower"`` (which value is marked best), ``decimals`` how it is printed.
    """

    key: str
    header: str
    better: str
    decimals: int

    def __post_init__(self) -> None:
        if self.better not in ("higher", "lower"):
            raise ValueError(f"column {self.key!r}: better must be 'higher' or 'lower', not {self.better!r}")


@dataclass(frozen=True)
class TableOption:
    """A ``lanebench table`` option that only one benchmark reads; its value reaches the evaluator's
    ``table_metrics`` hook as the keyword ``dest``."""

    flag: str
    dest: str
    choices: tuple[str, ...]
    default: str
    help: str


@dataclass(frozen=True)
class BenchmarkSpec:
    """Everything lanebench needs to know about one benchmark, without importing any of its code.

    Parameters
    ----------
    name:
        Registry name: the CLI's word for it (``lanebench convert NAME``), the ``benchmark`` of an index header and
        of an ``evaluate --json`` file.  Lower case, no spaces.
    title:
        How people write it (table captions, help texts).
    converter:
        Module path of the converter (``read_dataset``, ``write_dataset``, ``write_prediction_files``, ``SPLITS``,
        ``VERSION``); every benchmark and annotation format has one.
    splits:
        The split names ``read_dataset(split=...)`` accepts (a test checks them against the converter's
        ``SPLITS``).
    image_sizes:
        The native image size(s) ``(H, W)``; the first is the default (pictures of missing images, synthetic
        data).
    evaluator:
        Module path of the evaluator (the hooks of :mod:`lanebench.evaluation`), or None (an annotation format).
    synth:
        Module path of the synthetic-data writer (``plan``, ``label``, ``Writer``, ``PROFILE``), or None.
    geometry:
        Name of the LaneAF label geometry preset (:func:`lanebench.geometry.get_geometry`), or None.
    geometry_fields:
        The preset's :class:`~lanebench.geometry.Geometry` fields (``image_size``, ``crop_top``, ``resize_to``,
        ``line_width``, ``label_style``, ...) when this spec defines it; empty when ``geometry`` names a preset
        defined elsewhere (another spec's, or one of :mod:`lanebench.geometry`'s own).  A ``label_style`` equal to
        the benchmark's name means its converter's ``laneaf_lane_ids`` and ``LANEAF_DRAWING`` hooks make the
        instance masks (:mod:`lanebench.masks`).
    lane_writer:
        ``"module:function"`` that turns a decoded LaneAF instance map into a prediction
        :class:`~lanebench.frame.Frame` (``(instance, frame, geometry, *, min_rows=None, run_time=None)``), or None.
    table_columns:
        The columns of its paper-style table, in the paper's order (empty: no table).
    table_options:
        ``lanebench table`` options only this benchmark reads (passed to its ``table_metrics``).
    source_help:
        A few words on the native layout, for ``lanebench convert --help``.
    """

    name: str
    title: str
    converter: str
    splits: tuple[str, ...] = ()
    image_sizes: tuple[tuple[int, int], ...] = ()
    evaluator: str | None = None
    synth: str | None = None
    geometry: str | None = None
    geometry_fields: Mapping[str, Any] = field(default_factory=dict, hash=False)
    lane_writer: str | None = None
    table_columns: tuple[TableColumn, ...] = ()
    table_options: tuple[TableOption, ...] = ()
    source_help: str = ""

    def __post_init__(self) -> None:
        if not self.name or self.name != self.name.strip().lower() or " " in self.name:
            raise ValueError(f"benchmark name {self.name!r}: lower case, no spaces")
        for h, w in self.image_sizes:
            if not (isinstance(h, int) and isinstance(w, int) and h > 0 and w > 0):
                raise ValueError(f"benchmark {self.name!r}: image sizes are positive (H, W) ints, got {(h, w)}")

    @property
    def image_size(self) -> tuple[int, int] | None:
        """The default native image size ``(H, W)`` (the first of :attr:`image_sizes`), or None."""
        return self.image_sizes[0] if self.image_sizes else None

    def has(self, kind: str) -> bool:
        """Whether the spec has a ``kind`` (one of :data:`KINDS`: a module, a geometry, a table)."""
        if kind not in KINDS:
            raise ValueError(f"unknown kind {kind!r}; choose one of: {', '.join(KINDS)}")
        if kind == "table":
            return bool(self.table_columns) and self.evaluator is not None
        return getattr(self, kind) is not None


#: name -> spec, in registration order (the order the CLI lists them).
REGISTRY: dict[str, BenchmarkSpec] = {}


def register(spec: BenchmarkSpec, *, replace: bool = False) -> BenchmarkSpec:
    """Add ``spec`` to the registry (``replace=True`` to overwrite a spec of that name, e.g. in a test)."""
    if spec.name in REGISTRY and not replace:
        raise ValueError(f"benchmark {spec.name!r} is already registered")
    REGISTRY[spec.name] = spec
    return spec


def unregister(name: str) -> None:
    """Remove a spec (tests that register a toy benchmark clean up with this)."""
    REGISTRY.pop(name, None)


def benchmark_names(kind: str | None = None) -> tuple[str, ...]:
    """Registered names in registration order; with ``kind``, only those that have it (see :data:`KINDS`)."""
    return tuple(n for n, s in REGISTRY.items() if kind is None or s.has(kind))


def specs(kind: str | None = None) -> tuple[BenchmarkSpec, ...]:
    """The registered specs (those that have ``kind``, when given), in registration order."""
    return tuple(REGISTRY[n] for n in benchmark_names(kind))


def get_benchmark(name: str, kind: str | None = None) -> BenchmarkSpec:
    """The spec registered as ``name``; with ``kind``, it must have that (ValueError naming the choices)."""
    spec = REGISTRY.get(name)
    if spec is None or (kind is not None and not spec.has(kind)):
        what = "dataset" if kind == "converter" else "benchmark"
        extra = "" if spec is None else f" (it has no {kind})"
        raise ValueError(f"unknown {what} {name!r}{extra}; choose one of: {', '.join(benchmark_names(kind))}")
    return spec


def module_of(name: str, kind: str) -> ModuleType:
    """The ``kind`` module (``converter``, ``evaluator`` or ``synth``) of benchmark ``name``, imported now.

    A registered module that cannot be imported raises its ImportError: a spec that names a missing module is a
    bug, not something to skip.
    """
    if kind not in ("converter", "evaluator", "synth"):
        raise ValueError(f"{kind!r} is not a module kind; choose one of: converter, evaluator, synth")
    return importlib.import_module(getattr(get_benchmark(name, kind), kind))


def hook(name: str, kind: str, function: str) -> Callable[..., Any]:
    """The hook ``function`` of benchmark ``name``'s ``kind`` module (AttributeError naming what is missing)."""
    module = module_of(name, kind)
    try:
        return getattr(module, function)
    except AttributeError:
        raise AttributeError(f"{module.__name__} (the {kind} of benchmark {name!r}) has no hook {function!r}") \
            from None


def resolve_reference(reference: str) -> Any:
    """The object a ``"module:attribute"`` reference names (``lane_writer``), imported now."""
    module, _, attr = reference.partition(":")
    if not attr:
        raise ValueError(f"{reference!r} is not a 'module:attribute' reference")
    return getattr(importlib.import_module(module), attr)


# ---------------------------------------------------------------------------------------------------------------
# the registered benchmarks
# ---------------------------------------------------------------------------------------------------------------


def _f1(key: str, header: str) -> TableColumn:
    return TableColumn(key, header, "higher", 2)


_MACS = TableColumn("macs_g", "MACs (G)", "lower", 1)

# The table layouts are those of the LaneAF paper's results tables (Abualsaud et al., 2021), which most
# lane-detection papers share.
register(BenchmarkSpec(
    name="tusimple", title="TuSimple",
    converter="lanebench.converters.tusimple", evaluator="lanebench.evaluators.tusimple",
    synth="lanebench.synth.tusimple", geometry="laneaf-tusimple",
    # datasets/tusimple.py: img[16:] -> x0.5 -> 640x352 -> /4 -> 160x88; _gen_label_for_json SEG_WIDTH // 2 = 15
    geometry_fields={"image_size": (720, 1280), "crop_top": 16, "resize_to": None, "line_width": 15,
                     "label_style": "tusimple", "x_truncation": "before_scale"},
    lane_writer="lanebench.lane_writers:tusimple_prediction",
    splits=("train", "val", "test", "test_tasks"), image_sizes=((720, 1280),),
    table_columns=(_f1("f1", "F1 (%)"), _f1("accuracy", "Acc (%)"), TableColumn("fp", "FP", "lower", 4),
                   TableColumn("fn", "FN", "lower", 4), _MACS),
    table_options=(TableOption(
        "--tusimple-f1", "tusimple_f1", ("rates", "clrnet"), "rates",
        "TuSimple: which F1 of an evaluator file to show: rates = 2(1-FP)(1-FN)/(2-FP-FN), as in LaneATT's and the "
        "LaneAF paper's tables (default); clrnet = CLRNet's F1 from the lane counts"),),
    source_help="TuSimple label JSON lines",
))
register(BenchmarkSpec(
    name="culane", title="CULane",
    converter="lanebench.converters.culane", evaluator="lanebench.evaluators.culane",
    synth="lanebench.synth.culane", geometry="laneaf-culane",
    # datasets/culane.py: img[14:] -> resize (1664, 576) -> x0.5 -> 832x288 -> /4 -> 208x72; laneseg_label_w16
    geometry_fields={"image_size": (590, 1640), "crop_top": 14, "resize_to": (576, 1664), "line_width": 16,
                     "label_style": "culane", "x_truncation": "before_scale"},
    lane_writer="lanebench.lane_writers:culane_prediction",
    splits=("train", "val", "test"), image_sizes=((590, 1640),),
    table_columns=(_f1("total_f1", "Total"), _f1("normal", "Normal"), _f1("crowded", "Crowded"),
                   _f1("dazzle", "Dazzle"), _f1("shadow", "Shadow"), _f1("no_line", "No line"),
                   _f1("arrow", "Arrow"), _f1("curve", "Curve"), TableColumn("cross_fp", "Cross", "lower", 0),
                   _f1("night", "Night"), _MACS),
    source_help="CULane list + .lines.txt",
))
register(BenchmarkSpec(
    name="llamas", title="LLAMAS",
    converter="lanebench.converters.llamas", evaluator="lanebench.evaluators.llamas",
    synth="lanebench.synth.llamas", geometry="laneaf-llamas",
    # datasets/llamas.py: img[13:] -> resize (1280, 704) -> x0.5 -> 640x352 -> /4 -> 160x88; thickness 16
    geometry_fields={"image_size": (717, 1276), "crop_top": 13, "resize_to": (704, 1280), "line_width": 16,
                     "label_style": "llamas", "x_truncation": "after_scale"},
    lane_writer="lanebench.lane_writers:llamas_prediction",
    splits=("train", "valid", "val", "test"), image_sizes=((717, 1276),),
    table_columns=(_f1("f1", "F1 (%)"), _f1("precision", "Prec (%)"), _f1("recall", "Recall (%)")),
    source_help="LLAMAS label JSON",
))

# Annotation formats (issue 14, "bring your own data"): a converter only, no evaluator; `lanebench convert NAME`
# reads them, and `lanebench export --to NAME` writes the formats whose converter has an `export_dataset` hook.
register(BenchmarkSpec(
    name="labelme", title="labelme", converter="lanebench.converters.labelme",
    splits=("train", "val", "test"), source_help="labelme JSON, one file per image",
))
register(BenchmarkSpec(
    name="cvat", title="CVAT", converter="lanebench.converters.cvat",
    splits=("train", "val", "test"), source_help='CVAT "CVAT for images 1.1" XML',
))
register(BenchmarkSpec(
    name="masks", title="lane masks", converter="lanebench.converters.masks",
    splits=("train", "val", "test"), source_help="a folder of PNG lane masks (instance values or binary)",
))
# CurveLanes (issue 15): three image sizes, no official evaluator; the scorer is chosen with --impl.
register(BenchmarkSpec(
    name="curvelanes", title="CurveLanes",
    converter="lanebench.converters.curvelanes", evaluator="lanebench.evaluators.curvelanes",
    synth="lanebench.synth.curvelanes", geometry="laneaf-curvelanes",
    # No LaneAF original: CondLaneNet's CurveLanes setting (configs/condlanenet/curvelanes/*: the whole image
    # resized to 800x320, no crop), in LaneAF's chain: every frame, whatever its size, crop_fraction 0 of its
    # height -> resize (1600, 640) from its own size -> x0.5 = 800x320 input -> /4 = 200x80 output.  x and y
    # scales differ per size (2560x1440: 0.625 / 0.444; 1570x660: 1.019 / 0.970).  26 px lines at 2560 wide
    # (about 2 output pixels, as CULane's 16 at 1640), scaled with the width (13 at 1280, 16 at 1570); ids in
    # label order (CurveLanes has up to ~10 lanes).
    geometry_fields={"image_size": (1440, 2560), "crop_top": 0, "resize_to": (640, 1600), "line_width": 26,
                     "label_style": "order", "x_truncation": "before_scale", "crop_fraction": 0.0},
    lane_writer="lanebench.converters.curvelanes:laneaf_prediction",
    splits=("train", "valid", "test"), image_sizes=((1440, 2560), (660, 1570), (720, 1280)),
    table_columns=(_f1("f1", "F1 (%)"), _f1("precision", "Prec (%)"), _f1("recall", "Recall (%)")),
    source_help="CurveLanes <split>/<split>.txt + labels/*.lines.json",
))
# OpenLane 2D (issue 16): the official lane2d tool (SCNN's CULane evaluator with a JSON reader and a category
# check); the table is F1 per test scenario, as PersFormer's 2D table.
register(BenchmarkSpec(
    name="openlane2d", title="OpenLane 2D",
    converter="lanebench.converters.openlane2d", evaluator="lanebench.evaluators.openlane2d",
    synth="lanebench.synth.openlane2d", geometry="laneaf-openlane2d",
    lane_writer="lanebench.converters.openlane2d:laneaf_prediction",
    splits=("training", "validation", "test"), image_sizes=((1280, 1920),),
    table_columns=(_f1("total_f1", "All"), _f1("up_down", "Up & Down"), _f1("curve", "Curve"),
                   _f1("extreme_weather", "Extreme Weather"), _f1("night", "Night"),
                   _f1("intersection", "Intersection"), _f1("merge_split", "Merge & Split")),
    source_help="OpenLane lane3d_1000/ per-frame JSON (+ list files)",
))
