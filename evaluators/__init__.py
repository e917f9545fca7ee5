"""Faithful reimplementations of the official lane-detection evaluators.

One registry, :data:`EVALUATORS`, feeds the CLI.  Each evaluator module provides a pure
``evaluate(gt_frames, pred_frames, *, ...) -> Result`` (a frozen dataclass with ``to_frame()`` and ``format()``),
per-frame partial results that merge, and file-level runners over the native layouts.  None of them imports torch.
"""

from __future__ import annotations

import importlib
from types import ModuleType

EVALUATORS: dict[str, str] = {
    "tusimple": "lanebench.evaluators.tusimple",
    "culane": "lanebench.evaluators.culane",
    "llamas": "lanebench.evaluators.llamas",
}


def get_evaluator(name: str) -> ModuleType:
    """The evaluator module registered as ``name``.

    >>> get_evaluator("kitti")
    Traceback (most recent call last):
    ...
    ValueError: unknown benchmark 'kitti'; choose one of: tusimple, culane, llamas
    """
    try:
        return importlib.import_module(EVALUATORS[name])
    except KeyError:
        raise ValueError(f"unknown benchmark {name!r}; choose one of: {', '.join(EVALUATORS)}") from None
