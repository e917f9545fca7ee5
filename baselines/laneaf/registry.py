"""The LaneAF model registry and loading of local checkpoints.

``build_model(name, **cfg)`` is the one entry point the trainer, inference and ``lanebench profile`` use; names are
the keys of :data:`MODELS`.  Every model maps ``(B, 3, H, W)`` images (ImageNet-normalised RGB, as the original
datasets feed them) to ``{"hm": (B,1,H/4,W/4), "vaf": (B,2,H/4,W/4), "haf": (B,1,H/4,W/4)}`` -- the original models'
``output[-1]`` -- and has ``output_stride`` (4), ``input_multiple`` (H and W must be multiples of it), ``heads`` and
``unused_parameters`` (names of parameters that never get a gradient: DDP needs ``find_unused_parameters=True``
when it is not empty, as for ``dla34`` and ``erfnet``).

Weights are never downloaded.  :func:`load_pretrained` reads a local file (an original LaneAF ``net_XXXX.pth`` or a
lanebench checkpoint) through the explicit key map :func:`map_checkpoint_keys`.
"""

from __future__ import annotations

import inspect
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from os import PathLike
from types import MappingProxyType
from typing import Any

import torch
from torch import Tensor, nn

from .dla import laneaf_dla34
from .enet import laneaf_enet
from .erfnet import laneaf_erfnet

__all__ = ["CHECKPOINT_FORMAT", "MODELS", "NOT_A_CHECKPOINT", "ArchitectureMismatch", "CheckpointKeyMap", "ModelSpec",
           "build_model", "check_fit", "load_pretrained", "map_checkpoint_keys", "read_checkpoint", "unwrap_checkpoint"]

#: The one message for a file that ``torch.load(weights_only=True)`` cannot read as a checkpoint.
NOT_A_CHECKPOINT = "not a lanebench or LaneAF checkpoint"
#: The ``format`` of a lanebench checkpoint (written by the trainer, read by inference).
CHECKPOINT_FORMAT = "lanebench.laneaf.checkpoint"


def read_checkpoint(path: str | PathLike[str], *, map_location: str | torch.device = "cpu") -> Any:
    """``torch.load(path, weights_only=True)``, with one error for every file that is not a checkpoint.

    An empty, truncated or random file, a ``torch.save`` archive that is damaged, or a pickle that holds
    anything but tensors and plain containers raises :class:`~lanebench.errors.LaneFormatError`
    ``'<path>: not a lanebench or LaneAF checkpoint (<what was found>)'``; torch's own message, which invites
    ``weights_only=False`` (running the file's code), is never shown.  A missing path raises
    ``FileNotFoundError``, a folder ``IsADirectoryError``.
    """
    import errno
    import os
    import pickle
    import zipfile

    from lanebench.errors import LaneFormatError

    where = os.fspath(path)
    if not os.path.exists(where):
        raise FileNotFoundError(errno.ENOENT, "no such checkpoint file", where)
    if os.path.isdir(where):
        raise IsADirectoryError(errno.EISDIR, "a folder, not a checkpoint file", where)
    try:
        size = os.path.getsize(where)
        if size == 0:
            raise LaneFormatError(where, None, f"{NOT_A_CHECKPOINT} (empty file)")
        return torch.load(where, map_location=map_location, weights_only=True)
    except LaneFormatError:
        raise
    except (MemoryError, KeyboardInterrupt):
        raise
    except OSError as exc:  # unreadable (permissions, I/O): the CLI names the file and the cause
        if exc.filename is None:
            exc.filename = where
        raise
    except EOFError:
        why = "truncated"
    except pickle.UnpicklingError:
        why = "not a torch.save file, or one holding more than tensors and plain containers"
    except zipfile.BadZipFile:
        why = "a damaged archive"
    except Exception:  # noqa: BLE001 - torch raises RuntimeError / ValueError / ... on arbitrary bytes
        why = "unreadable as a torch.save file"
    raise LaneFormatError(where, None, f"{NOT_A_CHECKPOINT} ({why})")



@dataclass(frozen=True)
class ModelSpec:
    """A registered model: its builder, the defaults ``build_model`` applies and the paper's input sizes."""

    name: str
    builder: Callable[..., nn.Module]
    description: str
    defaults: Mapping[str, Any] = field(default_factory=dict)
    #: (H, W) network inputs the model is used at: CULane 288x832, TuSimple / LLAMAS 352x640.
    input_sizes: tuple[tuple[int, int], ...] = ((288, 832), (352, 640))

    def options(self) -> tuple[str, ...]:
        """Names of the keyword options ``build_model`` accepts for this model."""
        return tuple(inspect.signature(self.builder).parameters)


MODELS: Mapping[str, ModelSpec] = MappingProxyType({
    "dla34": ModelSpec("dla34", laneaf_dla34,
                       "DLA-34 + DLA-up/IDA-up with DCNv2 (the paper's model), 19,655,332 parameters"),
    "erfnet": ModelSpec("erfnet", laneaf_erfnet, "ERFNet encoder + one decoder per head, 2,708,544 parameters"),
    "enet": ModelSpec("enet", laneaf_enet, "ENet to stage 4 + two bottlenecks per head, 374,764 parameters"),
    "enet-small": ModelSpec("enet-small", laneaf_enet,
                            "ENet at half width for CPU training (not an original model, no checkpoints)",
                            defaults={"width": 0.5}, input_sizes=((144, 416), (176, 320))),
})


def build_model(name: str, **cfg: Any) -> nn.Module:
    """Build a registered LaneAF model with freshly initialised weights.

    Parameters
    ----------
    name : str
        A key of :data:`MODELS`: ``"dla34"``, ``"erfnet"``, ``"enet"``, ``"enet-small"``.
    **cfg
        Options of that model's builder (``heads``, ``hm_bias`` for all; ``head_conv``, ``with_base_fc``,
        ``dcn_impl`` for ``dla34``; ``width`` for the ENets), overriding the registry defaults.

    Raises
    ------
    ValueError
        For an unknown name, an option the model does not take, or a bad option value.
    """
    spec = MODELS.get(name)
    if spec is None:
        raise ValueError(f"unknown model {name!r}; choose one of {sorted(MODELS)}")
    unknown = sorted(set(cfg) - set(spec.options()))
    if unknown:
        raise ValueError(f"model {name!r} has no option(s) {unknown}; it takes {list(spec.options())}")
    return spec.builder(**{**spec.defaults, **cfg})


# ------------------------------------------------------------------------------------------------ checkpoints
#: Keys under which a checkpoint file may wrap the state dict, tried in this order.
WRAPPER_KEYS: tuple[str, ...] = ("model_state_dict", "state_dict", "model")
#: Prefixes that training wrappers add to every key: DataParallel / DDP (``module.``) and torch.compile
#: (``_orig_mod.``).  Each is stripped once, in this order.
STRIPPED_PREFIXES: tuple[str, ...] = ("module.", "_orig_mod.")
#: Keys dropped when the model does not have them: the unused ImageNet classifier that the original's
#: ``DLA.load_pretrained_model`` attaches to the backbone, present in checkpoints saved from ``get_pose_net``.
DROPPABLE_KEYS: tuple[str, ...] = ("base.fc.weight", "base.fc.bias")


@dataclass(frozen=True)
class CheckpointKeyMap:
    """How checkpoint keys were mapped onto the model's: ``{model_key: checkpoint_key}`` plus what was dropped."""

    mapping: Mapping[str, str]
    dropped: tuple[str, ...]

    @property
    def renamed(self) -> tuple[tuple[str, str], ...]:
        """``(checkpoint_key, model_key)`` for every key whose name changed."""
        return tuple((src, dst) for dst, src in self.mapping.items() if src != dst)


def unwrap_checkpoint(obj: Any) -> Mapping[str, Tensor]:
    """The state dict inside a loaded checkpoint object (see :data:`WRAPPER_KEYS`); ``ValueError`` if none."""
    if isinstance(obj, nn.Module):
        return obj.state_dict()
    if isinstance(obj, Mapping):
        for key in WRAPPER_KEYS:
            inner = obj.get(key)
            if isinstance(inner, Mapping) and inner:
                return unwrap_checkpoint(inner)
        if obj and all(isinstance(k, str) for k in obj) and all(isinstance(v, Tensor) for v in obj.values()):
            return obj
    raise ValueError(f"no state dict found in checkpoint (looked for a tensor mapping, or one under {WRAPPER_KEYS})")


def map_checkpoint_keys(checkpoint_keys: list[str] | tuple[str, ...],
                        model_keys: list[str] | tuple[str, ...]) -> CheckpointKeyMap:
    """The explicit key map from an original / wrapped checkpoint to a lanebench model.

    1. strip :data:`STRIPPED_PREFIXES` from each key (``module.base.x`` -> ``base.x``);
    2. drop :data:`DROPPABLE_KEYS` the model lacks (``base.fc.*`` into a model built without ``with_base_fc``);
    3. everything else keeps its name (the layouts are the original's), so a missing or extra key is an error for
       the strict load that follows.

    >>> m = map_checkpoint_keys(["module.hm.0.weight", "module.base.fc.bias"], ["hm.0.weight"])
    >>> dict(m.mapping), m.dropped
    ({'hm.0.weight': 'module.hm.0.weight'}, ('module.base.fc.bias',))
    """
    model_set = set(model_keys)
    mapping: dict[str, str] = {}
    dropped: list[str] = []
    for src in checkpoint_keys:
        dst = src
        for prefix in STRIPPED_PREFIXES:
            if dst.startswith(prefix):
                dst = dst[len(prefix):]
        if dst in DROPPABLE_KEYS and dst not in model_set:
            dropped.append(src)
            continue
        if dst in mapping:
            raise ValueError(f"checkpoint keys {mapping[dst]!r} and {src!r} both map to {dst!r}")
        mapping[dst] = src
    return CheckpointKeyMap(MappingProxyType(mapping), tuple(dropped))


def load_pretrained(model: nn.Module, path: str | PathLike[str], *, strict: bool = True,
                    map_location: str | torch.device = "cpu", weights_only: bool = True,
                    model_name: str | None = None) -> CheckpointKeyMap:
    """Load a local checkpoint file into ``model`` (in place) and return the key map that was applied.

    Parameters
    ----------
    model : nn.Module
        A model from :func:`build_model`.
    path : path-like
        A ``torch.save`` file: a bare state dict (the original LaneAF ``net_XXXX.pth``), or a dict wrapping one
        under ``model_state_dict`` / ``state_dict`` / ``model``; keys may carry ``module.`` prefixes.
    strict : bool
        Passed to ``load_state_dict`` after the key map; with ``True`` (default) every model key must be filled.
    map_location : str or torch.device
    weights_only : bool
        ``torch.load``'s safe unpickler (default).  Set ``False`` only for trusted files that pickle other objects.
    model_name : str or None
        The model's registry name, for the error message of a mismatch.

    Raises
    ------
    FileNotFoundError
        When ``path`` does not exist.
    ValueError
        When no state dict is found, or two keys collide after the map.
    ArchitectureMismatch
        With ``strict=True``, on missing / unexpected keys or shape mismatches after the key map (one line).
    """
    if weights_only:
        obj = read_checkpoint(path, map_location=map_location)
    else:
        obj = torch.load(path, map_location=map_location, weights_only=False)
    try:
        state = unwrap_checkpoint(obj)
    except ValueError as exc:
        from lanebench.errors import LaneFormatError

        raise LaneFormatError(str(path), None, f"{NOT_A_CHECKPOINT} ({exc})") from None
    key_map = map_checkpoint_keys(list(state), list(model.state_dict()))
    mapped = {dst: state[src] for dst, src in key_map.mapping.items()}
    if strict:
        check_fit(model, mapped, path, model_name=model_name)
    model.load_state_dict(mapped, strict=strict)
    return key_map


class ArchitectureMismatch(ValueError):
    """Weights made for another architecture than the model they are loaded into: one line naming the file, the
    model, and the first keys that are missing, unexpected or of another shape (all of them are attributes)."""

    def __init__(self, path: str, model_name: str, missing: tuple[str, ...], unexpected: tuple[str, ...],
                 shapes: tuple[str, ...]) -> None:
        self.path, self.model_name = str(path), model_name
        self.missing, self.unexpected, self.shapes = missing, unexpected, shapes

        def few(keys: tuple[str, ...]) -> str:
            return ", ".join(keys[:3]) + (f", ... ({len(keys)} in all)" if len(keys) > 3 else "")

        parts = [f"{len(missing)} missing ({few(missing)})" if missing else "",
                 f"{len(unexpected)} unexpected ({few(unexpected)})" if unexpected else "",
                 f"{len(shapes)} of another shape ({few(shapes)})" if shapes else ""]
        super().__init__(f"{self.path}: weights of another architecture than {model_name!r}: keys "
                         + "; ".join(p for p in parts if p))


def check_fit(model: nn.Module, state: Mapping[str, Tensor], path: str | PathLike[str] = "<state dict>", *,
              model_name: str | None = None) -> None:
    """Raise :class:`ArchitectureMismatch` when ``state`` (keys already mapped) does not fill ``model`` exactly:
    keys the model has and the state lacks, keys it does not have, tensors of another shape.  (torch's own
    ``load_state_dict`` error lists every key over many lines.)"""
    own = model.state_dict()
    missing = tuple(k for k in own if k not in state)
    unexpected = tuple(k for k in state if k not in own)
    shapes = tuple(f"{k} {tuple(state[k].shape)} vs {tuple(own[k].shape)}" for k in own
                   if k in state and tuple(state[k].shape) != tuple(own[k].shape))
    if missing or unexpected or shapes:
        name = model_name or getattr(model, "model_name", None) or type(model).__name__
        raise ArchitectureMismatch(os.fspath(path), str(name), missing, unexpected, shapes)
