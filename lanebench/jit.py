"""The one switch between lanebench's numba kernels and their numpy / Python reference paths.

Every kernel module (``*_jit.py``) is imported through :func:`kernels`, only when a kernel is about to run, so
that importing lanebench, a converter or an evaluator never imports numba.
"""

from __future__ import annotations

import importlib
import os
from types import ModuleType

__all__ = ["kernels"]


def kernels(module: str, jit: bool | None = None) -> ModuleType | None:
    """The kernel module ``module`` (e.g. ``"lanebench.evaluators.culane_raster_jit"``), or ``None`` for the
    reference path.

    ``jit=None``: the kernels when numba can be imported, unless the environment sets ``LANEBENCH_JIT=0``;
    ``True``: the kernels (an ``ImportError`` is raised); ``False``: the reference path.  Both paths give the same
    results, which the tests check.
    """
    if jit is False or (jit is None and os.environ.get("LANEBENCH_JIT") == "0"):
        return None
    try:
        return importlib.import_module(module)
    except ImportError:
        if jit:
            raise
        return None
