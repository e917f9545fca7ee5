"""Training configuration of the LaneAF baseline: one dataclass tree, loaded from TOML / JSON, overridable per key.

The defaults are the paper's (and ``train_{culane,tusimple,llamas}.py``'s, ``../shared/specs/laneaf.md`` section
5): Adam with learning rate 1e-4 and weight decay 1e-3, ``StepLR`` x0.2 every 10 epochs, 40 epochs, batch 8,
seed 1, the weighted BCE (``wbce``); plus the original train augmentation (``--random-transforms``: scale
U(0.5, 0.6), crop, flip, rotation U(-1, 1) degrees with p = 0.5).

A config has five sections; every key is addressed as ``section.key`` (``optim.lr``), or by its bare name when no
other section has a key of that name (``lr``)::

    [data]   dataset, root, train_index, val_index, train_cache, val_cache, geometry, augment, scale_range, ...
    [model]  name, options, pretrained
    [optim]  lr, weight_decay, lr_step, lr_gamma, epochs, batch_size, loss_type, pos_weight, max_steps_per_epoch
    [eval]   val_every, fg_thresh, err_thresh, iou_threshold, min_rows, val_max_frames
    [run]    out_dir, seed, device, amp, deterministic, threads, log_every, progress, keep_epoch_checkpoints

On the command line an override is ``--set optim.lr=3e-4``, ``--optim.lr 3e-4``, ``--lr=3e-4`` or ``--lr 3e-4``
(see :func:`parse_overrides`); values are parsed by the key's type (``true``/``false`` for booleans,
``0.5,0.6`` or ``[0.5, 0.6]`` for pairs, a JSON object or a TOML inline table for ``model.options``).

This module imports no torch.

Examples
--------
>>> cfg = apply_overrides(TrainConfig(), ["lr=3e-4", "data.augment=false", "model.options={\\"width\\": 0.5}"])
>>> cfg.optim.lr, cfg.data.augment, cfg.model.options
(0.0003, False, {'width': 0.5})
>>> parse_overrides(["--set", "optim.epochs=2", "--batch-size", "4", "--amp=false"])
['optim.epochs=2', 'batch_size=4', 'amp=false']
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import os
import typing
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["LOSS_TYPES", "SECTIONS", "DataConfig", "EvalConfig", "ModelConfig", "OptimConfig",
           "RunConfig", "TrainConfig", "apply_overrides", "config_keys", "load_config", "parse_overrides",
           "describe_config", "resolve_config", "resolve_geometry", "shipped_configs"]

#: The label geometry preset a config starts from (the LaneAF paper's CULane setting).
DEFAULT_GEOMETRY = "laneaf-culane"
#: Classification losses of :func:`lanebench.baselines.laneaf.losses.laneaf_loss` (``optim.loss_type``).
LOSS_TYPES: tuple[str, ...] = ("wbce", "bce", "focal")
#: Learning-rate schedules (``optim.schedule``).
SCHEDULES: tuple[str, ...] = ("step", "cosine")


def _datasets() -> tuple[str, ...]:
    """Benchmarks whose writer and evaluator validate a run (``data.dataset``): those with a lane writer."""
    from lanebench.benchmarks import benchmark_names

    return benchmark_names("lane_writer")


def _benchmark_of_geometry(preset: str) -> str:
    from lanebench.benchmarks import specs

    return next(s.name for s in specs("geometry") if s.geometry == preset)


@dataclass
class DataConfig:
    """Where the frames come from, how they are mapped to the network and how they are augmented."""

    #: Benchmark of the frames: picks the prediction writer and the evaluator used for validation (a registered
    #: benchmark with a lane writer; default: the one whose geometry preset is :data:`DEFAULT_GEOMETRY`).
    dataset: str = field(default_factory=lambda: _benchmark_of_geometry(DEFAULT_GEOMETRY))
    #: Dataset root folder; image paths in the indexes are relative to it.
    root: str = ""
    #: lanebench annotation index (``lanebench convert``) of the training frames.
    train_index: str = ""
    #: Annotation index of the validation frames (their lanes are the ground truth of the validation F1).
    val_index: str = ""
    #: Optional training cache (``lanebench cache build``) over ``train_index`` with the same geometry.
    train_cache: str = ""
    #: Optional validation cache over ``val_index``.
    val_cache: str = ""
    #: Label geometry preset (``laneaf-culane``, ``laneaf-tusimple``, ``laneaf-llamas``) of :mod:`lanebench.geometry`.
    geometry: str = DEFAULT_GEOMETRY
    #: Options that derive a custom geometry from the preset (passed to :func:`lanebench.geometry.get_geometry`).
    geometry_options: dict[str, Any] = field(default_factory=dict)
    #: The original's ``--random-transforms`` (its README trains with it).
    augment: bool = True
    #: Random scale of the cropped, resized original image (the original's ``GroupRandomScale(0.5, 0.6)``); the
    #: geometry's own scale (0.5 for the presets) is the no-augmentation value and must be the lower bound or less.
    scale_range: tuple[float, float] = (0.5, 0.6)
    #: Probability of a horizontal flip (``GroupRandomHorizontalFlip``).
    flip_p: float = 0.5
    #: Rotation angle bound in degrees (``GroupRandomRotation(degree=(-1, 1))``).
    rotation_deg: float = 1.0
    #: Probability of a rotation.
    rotation_p: float = 0.5
    #: DataLoader worker processes (the original uses 8).
    workers: int = 8


@dataclass
class ModelConfig:
    """Which network (a name of :data:`lanebench.baselines.laneaf.registry.MODELS`) and its start weights."""

    name: str = "dla34"
    #: Keyword options of the model builder (e.g. ``{"width": 0.5}`` for the ENets).
    options: dict[str, Any] = field(default_factory=dict)
    #: Local checkpoint to start from (an original ``net_XXXX.pth`` or a lanebench checkpoint); never downloaded.
    pretrained: str = ""


@dataclass
class OptimConfig:
    """Optimiser, schedule and loss (the paper's defaults)."""

    lr: float = 1e-4
    weight_decay: float = 1e-3
    #: ``StepLR`` step size in epochs.
    lr_step: int = 10
    #: ``StepLR`` factor.
    lr_gamma: float = 0.2
    epochs: int = 40
    #: Batch size per process (the global batch under DDP is ``batch_size * world_size``).
    batch_size: int = 8
    loss_type: str = "wbce"
    #: Foreground weight of the ``wbce`` loss.  The paper sets 9.6 "because there are approximately 9.6 times as
    #: many background pixels than there are foreground (lane) pixels in most public datasets"; a geometry whose
    #: output has another ratio (``lanebench.baselines.laneaf.data.foreground_ratio`` measures it) may set its own.
    pos_weight: float = 9.6
    #: Stop each epoch after this many optimiser steps (0: the whole training set); for bounded smoke runs.
    max_steps_per_epoch: int = 0
    #: Learning-rate schedule: ``step`` (the original's ``StepLR(lr_step, lr_gamma)``, stepped once per epoch) or
    #: ``cosine`` (stepped every optimiser step: linear warm-up from 0 over ``warmup_steps``, then a cosine decay to
    #: ``lr * min_lr_ratio`` at the last step; ``lr_step`` / ``lr_gamma`` are then unused).
    schedule: str = "step"
    #: Linear warm-up length of the ``cosine`` schedule, in optimiser steps.
    warmup_steps: int = 0
    #: Final learning rate of the ``cosine`` schedule, as a fraction of ``lr``.
    min_lr_ratio: float = 0.0


@dataclass
class EvalConfig:
    """Validation: decoding, writing and scoring the validation frames after an epoch."""

    #: Validate every this many epochs (and after the last); 0 disables validation (no best checkpoint).
    val_every: int = 1
    #: Decoder foreground threshold on ``uint8(255 * sigmoid(hm))`` (the original's 128).
    fg_thresh: int = 128
    #: Decoder cost threshold (the original's ``err_thresh=5``).
    err_thresh: float = 5.0
    #: IoU threshold of the CULane evaluator.
    iou_threshold: float = 0.5
    #: Minimum rows for a lane to be written (0: the writer's default, e.g. 20 for CULane at 72 output rows).
    min_rows: int = 0
    #: Validate on the first N validation frames only (0: all).
    val_max_frames: int = 0


@dataclass
class RunConfig:
    """Where a run writes, on what it runs, and how reproducibly."""

    #: Run folder: ``config.json``, ``run.json``, ``metrics.jsonl``, ``checkpoints/{last,best}.pt``.
    out_dir: str = "runs/laneaf"
    #: Seed of every random draw: shuffling, augmentation (per epoch and frame), initialisation, dropout.
    seed: int = 1
    #: ``auto`` (CUDA when available, per local rank), ``cpu``, ``cuda``, ``cuda:1``.
    device: str = "auto"
    #: Mixed precision (``torch.amp`` float16 autocast + ``GradScaler``) on CUDA; ignored on CPU.
    amp: bool = True
    #: Reproducible kernels.  On CUDA: ``cudnn.deterministic = True``, ``cudnn.benchmark = False`` (no autotuning),
    #: ``torch.use_deterministic_algorithms(True, warn_only=True)`` and ``CUBLAS_WORKSPACE_CONFIG=:4096:8`` (unless
    #: already set).  The cost, from PyTorch's reproducibility notes (NOT measured here: no GPU was available when
    #: this was written): cuDNN no longer picks the fastest convolution algorithm per shape (slower convolutions;
    #: how much depends on the shapes and the GPU), cuBLAS keeps a fixed workspace (a few MiB more memory), and
    #: atomics-based kernels (the backward of bilinear upsampling, scatter / index_add) use slower deterministic
    #: versions.  Ops with no deterministic CUDA version only warn (``warn_only``): ENet's ``max_unpool2d`` is one,
    #: so an ENet run on CUDA is not guaranteed bit-identical even with this set.  On CPU nothing is set: torch's
    #: CPU kernels are already deterministic for a fixed ``threads`` (tests/test_trainer.py checks two runs give
    #: bit-identical weights), and the global flag would refuse ``max_unpool2d`` although it is deterministic here.
    deterministic: bool = False
    #: ``torch.set_num_threads`` (0: leave torch's default).
    threads: int = 0
    #: Write a ``train`` record to ``metrics.jsonl`` every this many steps.
    log_every: int = 10
    #: tqdm progress bars (rank 0 only).
    progress: bool = True
    #: Also keep ``checkpoints/epoch_XXXX.pt`` for every epoch (``last.pt`` is always overwritten).
    keep_epoch_checkpoints: bool = False


#: Section name -> dataclass, in the order of :class:`TrainConfig`.
SECTIONS: Mapping[str, type] = {"data": DataConfig, "model": ModelConfig, "optim": OptimConfig, "eval": EvalConfig,
                                "run": RunConfig}


@dataclass
class TrainConfig:
    """The full configuration of a LaneAF training run (see the module docstring for the keys)."""

    data: DataConfig = field(default_factory=DataConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    run: RunConfig = field(default_factory=RunConfig)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """Plain, JSON-serialisable nested dict (pairs become lists)."""
        out = {}
        for name in SECTIONS:
            sec = dataclasses.asdict(getattr(self, name))
            out[name] = {k: (list(v) if isinstance(v, tuple) else v) for k, v in sec.items()}
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "<config>") -> TrainConfig:
        """Build from a nested mapping (``{"optim": {"lr": ...}}``); unknown keys and bad values raise ``ValueError``.

        A top-level key that is not a section is taken as a (dotted or bare) key, so flat files work too.
        """
        if not isinstance(data, Mapping):
            raise ValueError(f"{source}: a config is a mapping of sections, got {type(data).__name__}")
        cfg = cls()
        for top, value in data.items():
            if top in SECTIONS:
                if not isinstance(value, Mapping):
                    raise ValueError(f"{source}: section [{top}] must be a table, got {type(value).__name__}")
                for key, v in value.items():
                    _set_value(cfg, f"{top}.{key}", v, source=source, from_text=False)
            else:
                _set_value(cfg, str(top), value, source=source, from_text=False)
        cfg.validate()
        return cfg

    def validate(self) -> None:
        """Raise ``ValueError`` naming the key of the first out-of-range value."""
        d, o, e, r = self.data, self.optim, self.eval, self.run
        checks: list[tuple[bool, str, str]] = [
            (d.dataset in _datasets(), "data.dataset", f"one of {list(_datasets())}"),
            (len(d.scale_range) == 2 and 0 < d.scale_range[0] <= d.scale_range[1], "data.scale_range",
             "a pair 0 < low <= high"),
            (0 <= d.flip_p <= 1, "data.flip_p", "a probability in [0, 1]"),
            (0 <= d.rotation_p <= 1, "data.rotation_p", "a probability in [0, 1]"),
            (0 <= d.rotation_deg <= 45, "data.rotation_deg", "an angle in [0, 45] degrees"),
            (d.workers >= 0, "data.workers", ">= 0"),
            (bool(self.model.name), "model.name", "a registered model name"),
            (o.lr > 0, "optim.lr", "> 0"),
            (o.weight_decay >= 0, "optim.weight_decay", ">= 0"),
            (o.lr_step >= 1, "optim.lr_step", ">= 1"),
            (0 < o.lr_gamma <= 1, "optim.lr_gamma", "in (0, 1]"),
            (o.epochs >= 1, "optim.epochs", ">= 1"),
            (o.batch_size >= 1, "optim.batch_size", ">= 1"),
            (o.loss_type in LOSS_TYPES, "optim.loss_type", f"one of {list(LOSS_TYPES)}"),
            (o.pos_weight > 0, "optim.pos_weight", "> 0"),
            (o.max_steps_per_epoch >= 0, "optim.max_steps_per_epoch", ">= 0"),
            (o.schedule in SCHEDULES, "optim.schedule", f"one of {list(SCHEDULES)}"),
            (o.warmup_steps >= 0, "optim.warmup_steps", ">= 0"),
            (0 <= o.min_lr_ratio <= 1, "optim.min_lr_ratio", "in [0, 1]"),
            (e.val_every >= 0, "eval.val_every", ">= 0"),
            (0 <= e.fg_thresh <= 255, "eval.fg_thresh", "in [0, 255]"),
            (e.err_thresh > 0, "eval.err_thresh", "> 0"),
            (0 < e.iou_threshold < 1, "eval.iou_threshold", "in (0, 1)"),
            (e.min_rows >= 0, "eval.min_rows", ">= 0"),
            (e.val_max_frames >= 0, "eval.val_max_frames", ">= 0"),
            (bool(r.out_dir), "run.out_dir", "a folder"),
            (r.threads >= 0, "run.threads", ">= 0"),
            (r.log_every >= 1, "run.log_every", ">= 1"),
            (r.device == "auto" or r.device == "cpu" or r.device.startswith("cuda"), "run.device",
             "auto, cpu, cuda or cuda:N"),
        ]
        for ok, key, want in checks:
            if not ok:
                raise ValueError(f"config key {key} must be {want}, got {_get(self, key)!r}")


def resolve_geometry(data: DataConfig) -> Any:
    """The :class:`lanebench.geometry.Geometry` of ``data``: the preset, with ``geometry_options`` replaced.

    A custom geometry is named ``geometry_options["name"]``, or ``<preset>+key=value,...`` when no name is given.

    >>> g = resolve_geometry(DataConfig(geometry="laneaf-culane", geometry_options={"input_scale": 0.25}))
    >>> g.name, g.input_size, g.output_size
    ('laneaf-culane+input_scale=0.25', (144, 416), (36, 104))
    """
    from lanebench.geometry import derive_geometry

    try:
        return derive_geometry(data.geometry, data.geometry_options)
    except (TypeError, ValueError) as exc:
        if not data.geometry_options:
            raise
        raise ValueError(f"config key data.geometry_options: {exc}") from None


# ------------------------------------------------------------------------------------------------ keys and values
def config_keys() -> dict[str, type]:
    """Every dotted key (``optim.lr``) -> its declared type (``float``, ``tuple[float, float]``, ...)."""
    out: dict[str, type] = {}
    for sec, klass in SECTIONS.items():
        hints = typing.get_type_hints(klass)
        for f in dataclasses.fields(klass):
            out[f"{sec}.{f.name}"] = hints[f.name]
    return out


def _resolve_key(key: str) -> str:
    keys = config_keys()
    key = key.strip().replace("-", "_")
    if key in keys:
        return key
    matches = [k for k in keys if k.split(".", 1)[1] == key]
    if len(matches) == 1:
        return matches[0]
    if len(matches) > 1:
        raise ValueError(f"config key {key!r} is ambiguous: say {' or '.join(matches)}")
    names = list(keys) + sorted({k.split(".", 1)[1] for k in keys})
    close = difflib.get_close_matches(key, names, n=3)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    raise ValueError(f"unknown config key {key!r}{hint}")


def _get(cfg: TrainConfig, key: str) -> Any:
    sec, name = key.split(".", 1)
    return getattr(getattr(cfg, sec), name)


def _parse_text(text: str) -> Any:
    """A literal from the command line: JSON first, then a TOML value, else the text itself."""
    try:
        return json.loads(text)
    except ValueError:
        pass
    try:
        from lanebench import _toml as tomllib
    except ModuleNotFoundError:  # Python 3.10
        return text
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


_TRUE = {"true", "1", "yes", "on"}
_FALSE = {"false", "0", "no", "off"}


def _coerce(key: str, kind: Any, value: Any, *, from_text: bool) -> Any:
    """``value`` converted to the key's declared type, or ``ValueError``."""
    origin = typing.get_origin(kind)
    bad = ValueError(f"config key {key}: expected {getattr(kind, '__name__', kind)}, got {value!r}")
    if kind is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.strip().lower() in _TRUE | _FALSE:
            return value.strip().lower() in _TRUE
        raise bad
    if kind is int:
        if isinstance(value, str) and from_text:
            value = _parse_text(value)
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        if isinstance(value, float) and value.is_integer():
            return int(value)
        raise bad
    if kind is float:
        if isinstance(value, str) and from_text:
            value = _parse_text(value)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        raise bad
    if kind is str:
        if isinstance(value, str):
            return value
        if isinstance(value, os.PathLike):
            return os.fspath(value)
        raise bad
    if origin is tuple:
        if isinstance(value, str) and from_text:
            text = value.strip()
            value = _parse_text(text) if text.startswith("[") else [v for v in text.split(",") if v.strip()]
        if not isinstance(value, Sequence) or isinstance(value, str):
            raise bad
        args = typing.get_args(kind)
        if len(value) != len(args):
            raise ValueError(f"config key {key}: expected {len(args)} values, got {value!r}")
        return tuple(_coerce(key, a, v, from_text=True) for a, v in zip(args, value, strict=True))
    if origin is dict:
        if isinstance(value, str) and from_text:
            value = _parse_text(value)
        if not isinstance(value, Mapping):
            raise bad
        return json.loads(json.dumps(dict(value)))  # plain JSON types only
    raise TypeError(f"config key {key}: unsupported type {kind!r}")  # pragma: no cover - a bug in this module


def _set_value(cfg: TrainConfig, key: str, value: Any, *, source: str, from_text: bool) -> None:
    try:
        full = _resolve_key(key)
        value = _coerce(full, config_keys()[full], value, from_text=from_text)
    except ValueError as exc:
        raise ValueError(f"{source}: {exc}") from None
    sec, name = full.split(".", 1)
    setattr(getattr(cfg, sec), name, value)


def apply_overrides(cfg: TrainConfig, overrides: Iterable[str]) -> TrainConfig:
    """A copy of ``cfg`` with ``key=value`` overrides applied in order (values parsed by the key's type)."""
    out = TrainConfig.from_dict(cfg.to_dict())
    for item in overrides:
        if "=" not in item:
            raise ValueError(f"override {item!r} is not key=value")
        key, text = item.split("=", 1)
        _set_value(out, key, text, source="command line", from_text=True)
    out.validate()
    return out


def parse_overrides(args: Sequence[str]) -> list[str]:
    """Command-line words -> ``key=value`` strings.

    Accepts ``--set key=value``, ``--key=value`` and ``--key value`` (dashes in a key are read as underscores);
    anything else raises ``ValueError``.
    """
    out: list[str] = []
    i = 0
    while i < len(args):
        word = args[i]
        if word == "--set":
            if i + 1 >= len(args) or "=" not in args[i + 1]:
                raise ValueError("--set needs key=value")
            out.append(args[i + 1])
            i += 2
        elif word.startswith("--") and len(word) > 2:
            body = word[2:]
            if "=" in body:
                key, value = body.split("=", 1)
                i += 1
            else:
                if i + 1 >= len(args):
                    raise ValueError(f"{word} needs a value")
                key, value = body, args[i + 1]
                i += 2
            out.append(f"{key.replace('-', '_')}={value}")
        else:
            raise ValueError(f"unexpected argument {word!r} (overrides are --key value or --set key=value)")
    return out


def load_config(path: str | os.PathLike[str] | None, overrides: Iterable[str] = ()) -> TrainConfig:
    """Read a ``.toml`` or ``.json`` config (``None``: the defaults) and apply ``key=value`` overrides.

    Raises ``FileNotFoundError`` for a missing file and ``ValueError`` for a file that does not parse, an unknown
    key or a bad value (the message names the file or the key).
    """
    if path is None:
        cfg = TrainConfig()
    else:
        p = Path(path)
        text = p.read_text(encoding="utf-8")
        if p.suffix.lower() == ".json":
            try:
                data = json.loads(text)
            except json.JSONDecodeError as exc:
                raise ValueError(f"{p}:{exc.lineno}: not valid JSON: {exc.msg}") from None
        else:
            try:
                from lanebench import _toml as tomllib
            except ModuleNotFoundError as exc:  # Python 3.10
                raise ValueError(f"{p}: reading TOML needs Python >= 3.11 (use a .json config)") from exc
            try:
                data = tomllib.loads(text)
            except tomllib.TOMLDecodeError as exc:
                raise ValueError(f"{p}: not valid TOML: {exc}") from None
        cfg = TrainConfig.from_dict(data, source=str(p))
    return apply_overrides(cfg, overrides)


def shipped_configs() -> dict[str, Path]:
    """The training configs shipped inside the package (``lanebench/baselines/laneaf/configs``), by name.

    The name is the file's stem (``synth_small``, ``culane_dla34``, ...); the files travel in the wheel, so
    ``lanebench train synth_small`` works from any install, not only from a clone.

    >>> "synth_small" in shipped_configs()
    True
    """
    folder = Path(__file__).with_name("configs")
    return {p.stem: p for p in sorted(folder.glob("*.toml"))}


def resolve_config(name_or_path: str | os.PathLike[str]) -> Path:
    """The config file that ``lanebench train CONFIG`` means: an existing file as given, else a shipped config by
    name (``synth_small`` or ``synth_small.toml``, see :func:`shipped_configs`).

    Raises ``FileNotFoundError`` naming the argument and the shipped names when it is neither.

    >>> resolve_config("synth_small").name
    'synth_small.toml'
    >>> resolve_config("no_such_config")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    FileNotFoundError: no config file 'no_such_config' and no shipped config of that name (shipped: culane_dla34, \
...synth_small, tusimple_dla34; lanebench train --list-configs)
    """
    path = Path(name_or_path)
    if path.is_file():
        return path
    shipped = shipped_configs()
    text = os.fspath(name_or_path)
    if os.sep not in text and "/" not in text:  # a bare name: never swap a path the user typed for a shipped file
        name = path.stem if path.suffix.lower() == ".toml" else text
        if name in shipped:
            return shipped[name]
    raise FileNotFoundError(f"no config file {text!r} and no shipped config of that name (shipped: "
                            f"{', '.join(shipped)}; lanebench train --list-configs)")


def describe_config(path: str | os.PathLike[str]) -> str:
    """The first sentence of a config file's leading comment (what ``lanebench train --list-configs`` shows)."""
    lines = []
    for line in Path(path).read_text(encoding="utf-8").splitlines():
        if not line.startswith("#"):
            break
        text = line.lstrip("#").strip()
        if not text:
            break
        lines.append(text)
    summary = " ".join(lines)
    for end in (": ", "; ", ". "):
        cut = summary.find(end)
        if cut > 0:
            summary = summary[:cut]
    return summary.rstrip(".:;")
