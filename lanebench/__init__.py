"""lanebench: lane-detection benchmarks made exact and fast.

Converters to one lane representation (:class:`lanebench.frame.Frame`), LaneAF training targets and caches,
faithful reimplementations of the official TuSimple / CULane / LLAMAS evaluators, and a LaneAF baseline.

The one-call API (:mod:`lanebench.api`): ``lanebench.evaluate(benchmark, gt, pred, **params)``,
``lanebench.read(benchmark, root, split=...)``, ``lanebench.write(benchmark, frames, out)``.

Importing this package is cheap: it never imports torch (only :mod:`lanebench.baselines` does), and the API
functions and the evaluators are imported when first used.
"""

from __future__ import annotations

import importlib
from typing import Any

from lanebench.errors import LaneFormatError
from lanebench.frame import Frame

__version__ = "0.1.0"

#: Names exported lazily: attribute -> module that defines it (imported on first access).
_LAZY = {"evaluate": "lanebench.api", "read": "lanebench.api", "write": "lanebench.api",
         "Protocol": "lanebench.protocol"}

__all__ = ["Frame", "LaneFormatError", "Protocol", "__version__", "evaluate", "read", "write"]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'lanebench' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
