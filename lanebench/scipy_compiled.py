"""scipy's compiled modules without their packages: FITPACK and ``linear_sum_assignment`` for the LLAMAS, CULane
(LaneATT) and CurveLanes scorers, without the ~0.45 s of CPU that importing ``scipy.interpolate`` or
``scipy.optimize`` costs per process (their ``__init__`` imports scipy.linalg, scipy.sparse, scipy.special and
their array-API layer), against ~2 s for scoring 2,000 LLAMAS labels.

:func:`scipy_extension` loads one extension module file (``scipy/optimize/_lsap*.so``, ...) under its own name,
as the package would (the package's ``__init__``, imported later, finds it in ``sys.modules`` and exports the same
function objects); where the package is loaded already, or scipy has another layout (no such file), it is a plain
import.  One difference remains once the package is imported: its attribute for that module (``scipy.optimize._lsap``
as an attribute of ``scipy.optimize``) is not set, as the import system sets it only when it loads the module
itself; ``from scipy.optimize import _lsap`` and ``import scipy.optimize._lsap`` still find it (scipy's own
modules import it so).  Standard library and scipy's top package only.
"""

from __future__ import annotations

import importlib
import importlib.machinery
import importlib.util
import os
import sys
import threading
from types import ModuleType
from typing import Any

__all__ = ["linear_sum_assignment", "scipy_extension"]

_LOCK = threading.Lock()


def scipy_extension(name: str) -> ModuleType:
    """The compiled module ``name`` (``"scipy.optimize._lsap"``, ``"scipy.interpolate._fitpack"``, ...).

    Loaded from its file without its package's ``__init__`` where the package is not imported yet; otherwise (or
    where no such extension file exists) ``importlib.import_module(name)``.
    """
    module = sys.modules.get(name)
    if module is not None:
        return module
    package, _, leaf = name.rpartition(".")
    if package in sys.modules or not name.startswith("scipy."):
        return importlib.import_module(name)
    import scipy  # the top package only (~10 ms): its folder

    folder = os.path.join(os.path.dirname(scipy.__file__), *package.split(".")[1:])
    files = [os.path.join(folder, leaf + s) for s in importlib.machinery.EXTENSION_SUFFIXES]
    path = next((f for f in files if os.path.isfile(f)), None)
    if path is None:
        return importlib.import_module(name)
    with _LOCK:
        module = sys.modules.get(name)
        if module is None:
            loader = importlib.machinery.ExtensionFileLoader(name, path)
            spec = importlib.util.spec_from_file_location(name, path, loader=loader)
            assert spec is not None
            module = importlib.util.module_from_spec(spec)
            loader.exec_module(module)
            sys.modules[name] = module
    return module


def linear_sum_assignment(cost: Any, maximize: bool = False) -> tuple[Any, Any]:
    """``scipy.optimize.linear_sum_assignment`` (the function ``scipy.optimize`` exports from its compiled
    ``_lsap``), loaded without importing ``scipy.optimize``."""
    return scipy_extension("scipy.optimize._lsap").linear_sum_assignment(cost, maximize=maximize)
