"""The one switch between lanebench's numba kernels and their numpy / Python reference paths.

Every kernel module (``*_jit.py``) is imported through :func:`kernels`, only when a kernel is about to run, so
that importing lanebench, a converter or an evaluator never imports numba.
"""

from __future__ import annotations

import importlib
import os
import sys
import threading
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
        if os.environ.get("LANEBENCH_NUMBA_BLAS_PROBE") == "0":
            _skip_blas_probe()
        return importlib.import_module(module)
    except ImportError:
        if jit:
            raise
        return None


#: The module numba's array maths imports at its own import only to learn whether BLAS is there.
_BLAS_PROBE = "scipy.linalg.cython_blas"


def _skip_blas_probe() -> None:
    """Import ``numba.np.arraymath`` without its import-time BLAS probe, where ``LANEBENCH_NUMBA_BLAS_PROBE=0``
    (the ``lanebench`` command sets it; a library caller's process is left alone unless it sets it).

    The probe imports ``scipy.linalg`` (~0.1-0.15 s of CPU, mostly scipy's array-API layer, on every command
    whose first kernel loads) only to set ``_HAVE_BLAS``, which numba reads for one thing: whether
    ``np.correlate`` / ``np.convolve`` in jitted code use BLAS (no lanebench kernel calls them; without BLAS numba
    uses its own loop, same results).  ``np.dot`` and ``np.linalg`` look for BLAS again when they compile, so
    they keep working.  The probe's import is made to fail by a ``None`` entry in ``sys.modules`` for the time of
    the import only, and only in a process with one thread (so that no other import can meet that entry) where
    neither module is loaded yet.
    """
    if "numba.np.arraymath" in sys.modules or _BLAS_PROBE in sys.modules or threading.active_count() != 1:
        return
    sys.modules[_BLAS_PROBE] = None  # type: ignore[assignment]
    try:
        import numba.np.arraymath  # noqa: F401
    except ImportError:
        pass  # no numba: kernels() decides
    finally:
        if _BLAS_PROBE in sys.modules and sys.modules[_BLAS_PROBE] is None:
            del sys.modules[_BLAS_PROBE]
