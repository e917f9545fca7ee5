"""LaneAF (Abualsaud et al., "LaneAF: Robust Multi-Lane Detection with Affinity Fields", RA-L 2021).

Backbones, heads, losses, trainer and inference.  The decoder and the affinity fields are pure numpy and live in
:mod:`lanebench.affinity` / :mod:`lanebench.decode` so that evaluation and cache building never import torch.

The model API is re-exported lazily: importing this package (e.g. for :mod:`.config`) does not import torch;
touching ``build_model`` and friends does.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "MODELS": "registry",
    "build_model": "registry",
    "load_pretrained": "registry",
    "laneaf_loss": "losses",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
