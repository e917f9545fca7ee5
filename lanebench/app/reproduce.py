"""Reproduce a published row in one command: predict -> evaluate -> compare (``lanebench reproduce``).

"I can't reproduce the paper's numbers" usually means another scorer, lane width, split, checkpoint or timing
method.  A *recipe* pins all of them down next to the row it should give, so one command runs the released
checkpoint over the data, scores the predictions with the benchmark's faithful scorer (``lanebench evaluate``,
exactly as that command runs) and prints published, reproduced and their difference cell by cell, with the
protocol fingerprint of both (:mod:`lanebench.protocol`) and the latency measured with the shared protocol
(:mod:`lanebench.baselines.laneaf.latency`).

The recipe format
-----------------
A TOML file (the shipped ones are in ``lanebench/recipes/``, ``lanebench reproduce --list`` lists them; any path
works too)::

    [recipe]
    title = "LaneAF (DLA-34), CULane test"      # what the table's caption says
    source = "Abualsaud et al. 2021, Table 2"   # where the published numbers come from
    benchmark = "culane"                        # a registered benchmark with an evaluator and a LaneAF writer
    split = "test"                              # the split the row was scored on (shown; the lists say which files)

    [model]                                     # which network the checkpoint must hold; either
    config = "culane_dla34"                     #   a training config (shipped name or path: model + geometry), or
    # name = "enet"                             #   a model of `lanebench profile --list` (+ options = {...},
    # geometry = "laneaf-culane"                #   geometry: default the benchmark's LaneAF preset)

    [predict]                                   # the frames to predict (exactly one of list / split / index)
    list = "list/test.txt"                      # relative to --data
    batch_size = 8                              # optional: also fg_thresh, err_thresh, min_rows

    [evaluate]                                  # the `lanebench evaluate BENCHMARK` arguments; {data} is --data,
    args = ["--gt", "{data}/", "--pred", "{pred}/", "--split-dir", "{data}/list/test_split"]  # {pred} the predictions
    table_options = {}                          # optional: iou, tusimple_f1 (as `lanebench table`)

    [protocol]                                  # how the published numbers were computed (fields of
    scorer = "official"                         # lanebench.protocol.Protocol; fields not given are taken to be
    lane_width = 30                             # those of the run)
    image_size = [590, 1640]
    iou_thresholds = [0.5]

    [published]                                 # the row: keys of the benchmark's table columns, paper units
    total_f1 = 77.41

    [published_metrics]                         # optional: entries of the evaluator's metrics() by dotted path
    # "thresholds.0.TP" = 71793                 # (what `evaluate --json` writes under "metrics"; lists by index)

    [tolerance]                                 # absolute, in the cell's units; `default` for the others
    default = 0.1

Results go to ``--out`` (default ``reproduce-<recipe>``): ``predictions/`` (the native files), ``predict.json``
(what made them: checkpoint sha256, recipe, frames, timing; a second run with the same checkpoint and recipe
scores these instead of predicting again), ``evaluation.json`` (the ``evaluate --json`` document) and
``reproduce.json`` (the table).
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lanebench.errors import LaneFormatError

__all__ = ["EXIT_MISSED", "Cell", "Recipe", "Reproduction", "compare", "evaluate_predictions", "fitting_recipes",
           "format_reproduction", "kept_predictions", "list_recipes", "load_predictor", "load_recipe", "recipe_names",
           "reproduce", "resolve_recipe", "run_predictions", "shipped_recipes"]

#: Exit status of ``lanebench reproduce`` when a cell is outside its tolerance (or the protocols differ).
EXIT_MISSED = 3
#: The protocol fields a recipe's ``[protocol]`` may state.
PROTOCOL_KEYS = ("scorer", "scorer_version", "lane_width", "image_size", "iou_thresholds", "split", "f1_formula",
                 "options")
_SECTIONS = {"recipe": {"title", "source", "benchmark", "split"},
             "model": {"config", "name", "options", "geometry"},
             "predict": {"list", "split", "index", "batch_size", "fg_thresh", "err_thresh", "min_rows"},
             "evaluate": {"args", "table_options"},
             "protocol": set(PROTOCOL_KEYS), "published": None, "published_metrics": None, "tolerance": None}
_RECIPE_FOLDER = Path(__file__).resolve().parent.parent / "recipes"


# ---------------------------------------------------------------------------------------------------------------
# recipes
# ---------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Recipe:
    """A parsed recipe (see the module docstring for the file format)."""

    name: str
    path: str
    title: str
    source: str
    benchmark: str
    split: str
    model: Mapping[str, Any]
    predict: Mapping[str, Any]
    evaluate_args: tuple[str, ...]
    table_options: Mapping[str, Any]
    protocol: Mapping[str, Any]
    published: Mapping[str, float]
    published_metrics: Mapping[str, float] = field(default_factory=dict)
    tolerance: Mapping[str, float] = field(default_factory=dict)

    def tolerance_of(self, key: str) -> float:
        """The tolerance of cell ``key`` (its own, else ``default``, else 0)."""
        return float(self.tolerance.get(key, self.tolerance.get("default", 0.0)))

    def digest(self) -> str:
        """sha256 of what shapes the predictions (model and predict sections, benchmark): kept predictions are
        reused only when it is unchanged."""
        text = json.dumps({"benchmark": self.benchmark, "model": dict(self.model), "predict": dict(self.predict)},
                          sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()


def shipped_recipes() -> dict[str, Path]:
    """The recipes shipped inside the package (``lanebench/recipes/*.toml``), by name (the file's stem).

    >>> "laneaf-dla34-culane" in shipped_recipes()
    True
    """
    return {p.stem: p for p in sorted(_RECIPE_FOLDER.glob("*.toml"))}


def recipe_names() -> tuple[str, ...]:
    """Names of the shipped recipes."""
    return tuple(shipped_recipes())


def resolve_recipe(name_or_path: str | os.PathLike[str]) -> Path:
    """An existing file as given, else a shipped recipe by name (``FileNotFoundError`` naming the choices)."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    text = os.fspath(name_or_path)
    shipped = shipped_recipes()
    if "/" not in text and os.sep not in text:
        stem = path.stem if path.suffix.lower() == ".toml" else text
        if stem in shipped:
            return shipped[stem]
    raise FileNotFoundError(f"no recipe file {text!r} and no shipped recipe of that name (shipped: "
                            f"{', '.join(shipped)}; lanebench reproduce --list)")


def _number(path: str, where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise LaneFormatError(path, None, f"{where} must be a finite number, got {value!r}")
    return float(value)


def load_recipe(name_or_path: str | os.PathLike[str]) -> Recipe:
    """Read and check a recipe; a bad one raises :class:`~lanebench.errors.LaneFormatError` naming the file and
    the section or key."""
    from lanebench import _toml
    from lanebench.benchmarks import get_benchmark

    path = resolve_recipe(name_or_path)
    where = str(path)
    try:
        data = _toml.loads(path.read_text(encoding="utf-8"))
    except _toml.TOMLDecodeError as exc:
        raise LaneFormatError(where, None, f"not valid TOML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise LaneFormatError(where, None, f"not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    for section, value in data.items():
        if section not in _SECTIONS:
            raise LaneFormatError(where, None, f"unknown section [{section}]; the sections are "
                                  f"{', '.join(_SECTIONS)}")
        if not isinstance(value, Mapping):
            raise LaneFormatError(where, None, f"[{section}] must be a table")
        allowed = _SECTIONS[section]
        unknown = sorted(set(value) - allowed) if allowed is not None else []
        if unknown:
            raise LaneFormatError(where, None, f"[{section}] has unknown key(s) {', '.join(unknown)}; it takes "
                                  f"{', '.join(sorted(allowed))}")
    head = data.get("recipe", {})
    for key in ("benchmark", "title"):
        if not isinstance(head.get(key), str) or not head.get(key):
            raise LaneFormatError(where, None, f"[recipe] needs {key} = \"...\"")
    try:
        spec = get_benchmark(head["benchmark"], "evaluator")
        get_benchmark(head["benchmark"], "lane_writer")
        columns = {c.key: c for c in get_benchmark(head["benchmark"], "table").table_columns}
    except ValueError as exc:
        raise LaneFormatError(where, None, f"[recipe] benchmark: {exc}") from None
    model = dict(data.get("model", {}))
    if ("config" in model) == ("name" in model):
        raise LaneFormatError(where, None, "[model] needs either config = \"...\" or name = \"...\"")
    predict = dict(data.get("predict", {}))
    sources = [k for k in ("list", "split", "index") if k in predict]
    if len(sources) != 1:
        raise LaneFormatError(where, None, "[predict] needs exactly one of list, split, index")
    args = data.get("evaluate", {}).get("args")
    if not isinstance(args, list) or not args or not all(isinstance(a, str) for a in args):
        raise LaneFormatError(where, None, "[evaluate] needs args = [\"--gt\", \"{data}/\", ...] (strings)")
    if not any("{pred}" in a for a in args):
        raise LaneFormatError(where, None, "[evaluate] args never name the predictions ({pred})")
    published = {}
    for key, value in data.get("published", {}).items():
        if key not in columns:
            raise LaneFormatError(where, None, f"[published] {key}: not a {spec.title} table column; the columns "
                                  f"are {', '.join(columns)}")
        published[key] = _number(where, f"[published] {key}", value)
    published_metrics = {k: _number(where, f"[published_metrics] {k}", v)
                         for k, v in data.get("published_metrics", {}).items()}
    if not published and not published_metrics:
        raise LaneFormatError(where, None, "no [published] values to compare")
    tolerance = {k: _number(where, f"[tolerance] {k}", v) for k, v in data.get("tolerance", {}).items()}
    for key, value in tolerance.items():
        if value < 0:
            raise LaneFormatError(where, None, f"[tolerance] {key} must be >= 0")
        if key != "default" and key not in published and key not in published_metrics:
            raise LaneFormatError(where, None, f"[tolerance] {key}: no published value of that name")
    return Recipe(name=path.stem, path=where, title=head["title"], source=str(head.get("source", "")),
                  benchmark=spec.name, split=str(head.get("split", "")), model=model, predict=predict,
                  evaluate_args=tuple(args), table_options=dict(data.get("evaluate", {}).get("table_options", {})),
                  protocol=dict(data.get("protocol", {})), published=published,
                  published_metrics=published_metrics, tolerance=tolerance)


# ---------------------------------------------------------------------------------------------------------------
# the model a recipe names, and checkpoints that hold another one
# ---------------------------------------------------------------------------------------------------------------


def _model_of(recipe: Recipe) -> tuple[str, dict[str, Any], Any]:
    """``(model name, builder options, geometry)`` of a recipe (``[model]`` config, or name + options)."""
    from lanebench.geometry import get_geometry

    if "config" in recipe.model:
        from lanebench.baselines.laneaf.config import load_config, resolve_config, resolve_geometry

        cfg = load_config(resolve_config(str(recipe.model["config"])))
        return cfg.model.name, dict(cfg.model.options), resolve_geometry(cfg.data)
    from lanebench.benchmarks import get_benchmark

    geometry = recipe.model.get("geometry") or get_benchmark(recipe.benchmark, "geometry").geometry
    return str(recipe.model["name"]), dict(recipe.model.get("options", {})), get_geometry(geometry)


def fitting_recipes(state_keys_shapes: Mapping[str, tuple[int, ...]]) -> list[str]:
    """The shipped recipes whose model has exactly these keys and shapes (models built on the meta device: no
    weights are allocated)."""
    import torch

    from lanebench.baselines.laneaf.registry import build_model

    fits: list[str] = []
    seen: dict[str, bool] = {}
    for name in recipe_names():
        try:
            model_name, options, _ = _model_of(load_recipe(name))
        except (LaneFormatError, ValueError, FileNotFoundError):
            continue
        key = json.dumps([model_name, options], sort_keys=True, default=str)
        if key not in seen:
            with torch.device("meta"):
                own = build_model(model_name, **options).state_dict()
            seen[key] = {k: tuple(v.shape) for k, v in own.items()} == dict(state_keys_shapes)
        if seen[key]:
            fits.append(name)
    return fits


def _checkpoint_state(path: str) -> tuple[dict[str, tuple[int, ...]], str | None]:
    """Key -> shape of the weights in a checkpoint, after the original-checkpoint key map, and the model a
    lanebench checkpoint says it holds (None for an original one)."""
    from lanebench.baselines.laneaf.registry import (
        CHECKPOINT_FORMAT,
        DROPPABLE_KEYS,
        STRIPPED_PREFIXES,
        read_checkpoint,
        unwrap_checkpoint,
    )

    obj = read_checkpoint(path)
    model_name = None
    if isinstance(obj, Mapping) and obj.get("format") == CHECKPOINT_FORMAT:
        model_name = obj.get("model_name")
        obj = obj.get("model", {})
    state = unwrap_checkpoint(obj)
    out = {}
    for key, value in state.items():
        for prefix in STRIPPED_PREFIXES:
            key = key.removeprefix(prefix)
        if key not in DROPPABLE_KEYS:
            out[key] = tuple(value.shape)
    return out, (str(model_name) if model_name else None)


def load_predictor(recipe: Recipe, checkpoint: str, *, device: Any = "cpu", amp: bool = False) -> Any:
    """The :class:`~lanebench.baselines.laneaf.inference.Predictor` of ``checkpoint`` for ``recipe``: an original
    LaneAF ``net_XXXX.pth`` (the recipe's model, strict key map) or a lanebench checkpoint (its own model must be
    the recipe's).  Weights of another architecture raise ``ValueError``: one line naming the keys that are
    missing or unexpected and the shipped recipes whose model they fit."""
    from lanebench.baselines.laneaf.inference import Predictor
    from lanebench.baselines.laneaf.registry import ArchitectureMismatch

    model_name, options, geometry = _model_of(recipe)
    decoder = {k: recipe.predict[k] for k in ("fg_thresh", "err_thresh", "min_rows") if k in recipe.predict}
    try:
        return Predictor.from_checkpoint(checkpoint, dataset=recipe.benchmark, model_name=model_name,
                                         model_options=options, geometry=geometry, device=device, amp=amp, **decoder)
    except ArchitectureMismatch as exc:
        shapes, holds = _checkpoint_state(checkpoint)
        fits = [r for r in fitting_recipes(shapes) if r != recipe.name]
        hint = f"; the checkpoint holds model {holds!r}" if holds else ""
        hint += (f"; it fits recipe {', '.join(fits)}" if fits else
                 "; no shipped recipe fits it (lanebench reproduce --list)")
        raise ValueError(f"{exc} (recipe {recipe.name}){hint}") from None


# ---------------------------------------------------------------------------------------------------------------
# predict (resumable), evaluate, compare
# ---------------------------------------------------------------------------------------------------------------


def file_sha256(path: str | os.PathLike[str]) -> str:
    """sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _write_json(path: Path, doc: Any) -> None:
    from lanebench.outputs import open_output

    with open_output(path, "w", encoding="utf-8") as fh:
        json.dump(doc, fh, indent=1, allow_nan=False, default=str)
        fh.write("\n")


def kept_predictions(out: str | os.PathLike[str], recipe: Recipe, checkpoint_sha256: str, *,
                     data: str | os.PathLike[str], amp: bool = False) -> dict[str, Any] | None:
    """The ``predict.json`` record of an earlier run when its predictions can be scored again (same recipe model
    and frames, same ``--data`` folder, same checkpoint bytes, same precision, predictions still there), else
    None."""
    marker = Path(out) / "predict.json"
    try:
        record = json.loads(marker.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(record, Mapping):
        return None
    same = (record.get("recipe_sha256") == recipe.digest() and record.get("checkpoint_sha256") == checkpoint_sha256
            and record.get("data") == os.path.abspath(data) and bool(record.get("amp")) == bool(amp)
            and (Path(out) / "predictions").exists())
    return dict(record) if same else None


def run_predictions(recipe: Recipe, data: str, checkpoint: str, out: str | os.PathLike[str], *,
                    checkpoint_sha256: str, device: Any = "cpu", amp: bool = False, batch_size: int | None = None,
                    warmup: int = 5, latency_runs: int = 20, progress: bool = False) -> dict[str, Any]:
    """Predict the recipe's frames into ``OUT/predictions``, time the model with the latency protocol on the
    first frame, and write ``OUT/predict.json`` last (a run cut short leaves no record, so it is redone)."""
    from lanebench.baselines.laneaf.data import FrameDataset
    from lanebench.baselines.laneaf.inference import frames_for_prediction, predict

    predictor = load_predictor(recipe, checkpoint, device=device, amp=amp)
    source = {k: recipe.predict.get(k) for k in ("list", "split", "index")}
    index = source["index"]
    if index is not None and not os.path.isabs(index):
        index = os.path.join(data, index)
    frames = frames_for_prediction(predictor.dataset, data, list_path=source["list"], index_path=index,
                                   split=source["split"])
    if not frames:
        raise ValueError(f"recipe {recipe.name}: no frames to predict under {data}")
    marker = Path(out) / "predict.json"
    marker.unlink(missing_ok=True)  # the record of older predictions goes before they are overwritten
    ds = FrameDataset(frames, data, predictor.geometry)
    pred_dir = Path(out) / "predictions"
    bs = int(batch_size or recipe.predict.get("batch_size", 8))
    _, report = predict(predictor, ds, frames, pred_dir, batch_size=bs, progress=progress)
    latency = None
    if latency_runs > 0:
        from lanebench.baselines.laneaf.latency import predictor_latency

        latency = predictor_latency(predictor, ds[0]["image"], frames[0], warmup=warmup, runs=latency_runs).to_dict()
    record = {"recipe": recipe.name, "recipe_sha256": recipe.digest(), "data": os.path.abspath(data),
              "checkpoint": os.path.abspath(checkpoint),
              "checkpoint_sha256": checkpoint_sha256, "frames": len(frames), "amp": predictor.amp,
              "device": str(predictor.device),
              "model": predictor.model.__class__.__name__, "geometry": predictor.geometry.name,
              "predict": report.to_dict(), "latency": latency}
    _write_json(marker, record)
    return record


def evaluate_predictions(recipe: Recipe, data: str, out: str | os.PathLike[str]) -> tuple[dict[str, Any], str,
                                                                                      tuple[str, ...]]:
    """Score ``OUT/predictions`` as ``lanebench evaluate BENCHMARK <recipe args> --json OUT/evaluation.json`` does
    (the evaluator's own options and checks, its ``run_cli`` hook, the same document:
    :func:`lanebench.evaluation.evaluation_document`) and return the document, the text the command would print
    and its warnings."""
    import argparse

    from lanebench.benchmarks import module_of
    from lanebench.evaluation import evaluation_document
    from lanebench.options import check_shared_options

    module = module_of(recipe.benchmark, "evaluator")
    pred = str(Path(out) / "predictions")
    argv = [a.replace("{data}", str(data).rstrip("/")).replace("{pred}", pred) for a in recipe.evaluate_args]
    parser = argparse.ArgumentParser(prog=f"lanebench evaluate {recipe.benchmark}", exit_on_error=False)
    module.add_arguments(parser)
    printed = io.StringIO()
    try:
        with contextlib.redirect_stderr(printed):
            args = parser.parse_args(argv)
        args.benchmark = recipe.benchmark
        check_shared_options(args)
    except (SystemExit, argparse.ArgumentError, ValueError) as exc:
        lines = printed.getvalue().strip().splitlines()
        detail = lines[-1] if lines else str(exc)
        raise ValueError(f"{recipe.path}: [evaluate] args are not lanebench evaluate {recipe.benchmark} options "
                         f"({detail})") from None
    ev = module.run_cli(args)
    if ev.exit_message is not None:  # the official tool's own failure (e.g. TuSimple's prediction count)
        raise ValueError(f"lanebench evaluate {recipe.benchmark}: {ev.exit_message}")
    document = evaluation_document(recipe.benchmark, module, ev)
    _write_json(Path(out) / "evaluation.json", document)
    return document, ev.stdout if ev.stdout is not None else ev.result.format(), tuple(ev.warnings)


@dataclass(frozen=True)
class Cell:
    """One compared number."""

    key: str
    header: str
    published: float
    reproduced: float | None
    tolerance: float

    @property
    def difference(self) -> float | None:
        return None if self.reproduced is None else self.reproduced - self.published

    @property
    def ok(self) -> bool:
        """Within tolerance (a small slack for the float rounding of printed values)."""
        d = self.difference
        return d is not None and abs(d) <= self.tolerance + 1e-9 * max(1.0, abs(self.published))


@dataclass(frozen=True)
class Reproduction:
    """What ``lanebench reproduce`` found: the cells, both protocols, the latency and where things are."""

    recipe: Recipe
    cells: tuple[Cell, ...]
    published_protocol: Any
    reproduced_protocol: Any
    latency: Mapping[str, Any] | None
    predicted: bool
    out: str
    evaluator_text: str = ""
    warnings: tuple[str, ...] = ()

    @property
    def protocol_differences(self) -> list[str]:
        """``field: published X, reproduced Y`` for every fingerprint field that differs."""
        from lanebench.protocol import FINGERPRINT_FIELDS

        a, b = self.published_protocol.to_dict(), self.reproduced_protocol.to_dict()
        return [f"{k}: published {a[k]!r}, reproduced {b[k]!r}" for k in FINGERPRINT_FIELDS if a[k] != b[k]]

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.cells) and not self.protocol_differences

    @property
    def exit_status(self) -> int:
        return 0 if self.ok else EXIT_MISSED

    def to_dict(self) -> dict[str, Any]:
        return {"recipe": self.recipe.name, "title": self.recipe.title, "source": self.recipe.source,
                "ok": self.ok, "predicted": self.predicted,
                "cells": [{"key": c.key, "header": c.header, "published": c.published, "reproduced": c.reproduced,
                           "difference": c.difference, "tolerance": c.tolerance, "ok": c.ok} for c in self.cells],
                "protocol": {"published": self.published_protocol.to_dict(),
                             "reproduced": self.reproduced_protocol.to_dict(),
                             "differences": self.protocol_differences},
                "latency": self.latency}


def _metric_at(metrics: Any, path: str) -> float | None:
    """``metrics`` entry at a dotted path (a list is indexed by number); a key may itself hold dots (``"0.5"``), so
    the longest key that matches is taken at each level.

    >>> _metric_at({"thresholds": [{"iou": 0.5, "TP": 7}], "g": {"0.5": {"tp": 3}}}, "thresholds.0.TP")
    7.0
    >>> _metric_at({"g": {"0.5": {"tp": 3}}}, "g.0.5.tp"), _metric_at({"g": {}}, "g.x")
    (3.0, None)
    """
    node, rest = metrics, path
    while rest:
        if isinstance(node, list):
            head, _, tail = rest.partition(".")
            if not head.isdigit() or int(head) >= len(node):
                return None
            node, rest = node[int(head)], tail
            continue
        if not isinstance(node, Mapping):
            return None
        key = next((k for k in sorted(node, key=len, reverse=True) if rest == k or rest.startswith(k + ".")), None)
        if key is None:
            return None
        node, rest = node[key], rest[len(key) + 1:]
    return float(node) if isinstance(node, (int, float)) and not isinstance(node, bool) else None


def compare(recipe: Recipe, document: Mapping[str, Any]) -> tuple[list[Cell], Any, Any]:
    """The cells and the two protocols of an ``evaluate --json`` document against the recipe's published row."""
    from lanebench.app.tables import evaluator_metrics
    from lanebench.benchmarks import get_benchmark
    from lanebench.protocol import Protocol

    metrics = document.get("metrics") or {}
    options = dict(recipe.table_options)
    iou = float(options.pop("iou", 0.5))
    values = evaluator_metrics(recipe.benchmark, metrics, iou=iou, **options) or {}
    headers = {c.key: c.header for c in get_benchmark(recipe.benchmark, "table").table_columns}
    cells = [Cell(k, headers[k], v, values.get(k), recipe.tolerance_of(k)) for k, v in recipe.published.items()]
    cells += [Cell(k, k, v, _metric_at(metrics, k), recipe.tolerance_of(k))
              for k, v in recipe.published_metrics.items()]
    reproduced = Protocol.from_dict(document["protocol"])
    stated = dict(recipe.protocol)
    if "image_size" in stated:
        stated["image_size"] = tuple(stated["image_size"])
    if "iou_thresholds" in stated:
        stated["iou_thresholds"] = tuple(stated["iou_thresholds"])
    published = reproduced.replace(**stated)  # fields the paper does not state are taken to be the run's
    return cells, published, reproduced


def reproduce(recipe: Recipe, data: str | os.PathLike[str], checkpoint: str | os.PathLike[str],
              out: str | os.PathLike[str] | None = None, *, device: Any = "cpu", amp: bool = False,
              batch_size: int | None = None, warmup: int = 5, latency_runs: int = 20, force_predict: bool = False,
              progress: bool = False) -> Reproduction:
    """Predict (unless kept predictions of the same checkpoint and recipe are in ``out``), evaluate, compare.

    ``out`` defaults to ``reproduce-<recipe name>`` in the working folder.
    """
    data, checkpoint = os.fspath(data), os.fspath(checkpoint)
    if not os.path.isdir(data):
        raise FileNotFoundError(f"--data {data}: no such folder")
    if not os.path.isfile(checkpoint):
        raise FileNotFoundError(f"--checkpoint {checkpoint}: no such file")
    out_dir = Path(out if out is not None else f"reproduce-{recipe.name}")
    out_dir.mkdir(parents=True, exist_ok=True)
    digest = file_sha256(checkpoint)
    amp = bool(amp and getattr(device, "type", str(device)).startswith("cuda"))  # autocast runs on CUDA only
    record = None if force_predict else kept_predictions(out_dir, recipe, digest, data=data, amp=amp)
    predicted = record is None
    if record is None:
        record = run_predictions(recipe, data, checkpoint, out_dir, checkpoint_sha256=digest, device=device, amp=amp,
                                 batch_size=batch_size, warmup=warmup, latency_runs=latency_runs, progress=progress)
    document, text, warnings = evaluate_predictions(recipe, data, out_dir)
    cells, published, reproduced = compare(recipe, document)
    result = Reproduction(recipe, tuple(cells), published, reproduced, record.get("latency"), predicted, str(out_dir),
                          evaluator_text=text, warnings=warnings)
    _write_json(out_dir / "reproduce.json", result.to_dict())
    return result


# ---------------------------------------------------------------------------------------------------------------
# the table
# ---------------------------------------------------------------------------------------------------------------


def _fmt(value: float | None, decimals: int) -> str:
    return "-" if value is None else f"{value:.{decimals}f}"


def _decimals(value: float) -> int:
    """Decimals to print a published value with: as many as it has, 0 to 4."""
    text = f"{value:.4f}".rstrip("0")
    return min(4, len(text.split(".")[1])) if "." in text else 0


def format_reproduction(result: Reproduction) -> str:
    """The side-by-side table: published, reproduced, difference, tolerance per cell; the protocol fingerprint of
    both (and which fields differ); the latency; the verdict."""
    r = result.recipe
    from lanebench.benchmarks import get_benchmark

    decimals = {c.key: c.decimals for c in get_benchmark(r.benchmark, "table").table_columns}
    rows = [("metric", "published", "reproduced", "difference", "tolerance", "")]
    for c in result.cells:
        # a table column as papers print it (F1 2 decimals, TuSimple FP/FN 4, counts 0); a metric as published
        d = decimals.get(c.key, max(_decimals(c.published), _decimals(c.tolerance)))
        diff = c.difference
        rows.append((c.header, _fmt(c.published, d), _fmt(c.reproduced, d),
                     "-" if diff is None else f"{diff:+.{d}f}", f"±{c.tolerance:.{d}f}", "ok" if c.ok else "MISS"))
    pub, rep = result.published_protocol, result.reproduced_protocol
    rows.append(("protocol", pub.fingerprint, rep.fingerprint, "same" if pub.fingerprint == rep.fingerprint
                 else "differs", "", "ok" if pub.fingerprint == rep.fingerprint else "MISS"))
    widths = [max(len(row[i]) for row in rows) for i in range(6)]
    lines = [f"{r.title} (recipe {r.name})" + (f" -- {r.source}" if r.source else "")]
    for i, row in enumerate(rows):
        lines.append("  ".join(cell.ljust(widths[j]) if j == 0 else cell.rjust(widths[j])
                               for j, cell in enumerate(row)).rstrip())
        if i == 0 or i == len(rows) - 2:
            lines.append("  ".join("-" * w for w in widths))
    lines.append(f"published protocol:  {pub.describe()}")
    lines.append(f"reproduced protocol: {rep.describe()}")
    lines += [f"  differs in {d}" for d in result.protocol_differences]
    if result.latency:
        lat = result.latency
        h, w = lat["input_size"]
        parts = [f"{name} median {s['median_ms']:.1f} ms, p90 {s['p90_ms']:.1f} ms"
                 for name, s in lat["stages"].items()]
        lines.append("latency: " + "; ".join(parts))
        lines.append(f"  (batch {lat['batch']}, input {w}x{h}, {lat['precision']}, {lat['device']} "
                     f"({lat['device_name']}), {lat['threads']} CPU thread{'s' if lat['threads'] != 1 else ''}, "
                     f"{lat['warmup']} warm-up, "
                     f"{lat['runs']} runs, synchronised)")
    missed = sum(not c.ok for c in result.cells)
    how = "predicted now" if result.predicted else "kept predictions scored again (not predicted)"
    lines.append(f"{len(result.cells) - missed} of {len(result.cells)} cells within tolerance"
                 + ("" if pub.fingerprint == rep.fingerprint else ", protocols differ")
                 + f"; {how}; files in {result.out}")
    return "\n".join(lines)


def list_recipes() -> list[tuple[str, str]]:
    """``(name, title)`` of every shipped recipe."""
    return [(name, load_recipe(path).title) for name, path in shipped_recipes().items()]

