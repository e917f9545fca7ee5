"""lanebench: lane-detection benchmarks made exact and fast.

Converters to one lane representation (:class:`lanebench.frame.Frame`), LaneAF training targets and caches,
faithful reimplementations of the official TuSimple / CULane / LLAMAS evaluators, and a LaneAF baseline.

The one-call API (:mod:`lanebench.api`): ``lanebench.evaluate(benchmark, gt, pred, **params)``,
``lanebench.read(benchmark, root, split=...)``, ``lanebench.write(benchmark, frames, out)``.

Importing this package is cheap: it never imports torch (only :mod:`lanebench.baselines` does) nor numpy, and
:class:`Frame`, the API functions and the evaluators are imported when first used.
"""

from __future__ import annotations

import importlib
import os
from typing import Any

from lanebench.errors import LaneFormatError

__version__ = "0.1.0"


def _source_tree_path(init_file: str, path: list[str]) -> list[str]:
    """Where Python looks for ``lanebench.*`` submodules when this file comes from a source checkout.

    pyproject.toml maps ``lanebench.converters`` / ``.evaluators`` / ``.baselines`` onto the top-level folders of the
    checkout. A wheel holds them inside the package and is left alone (its ``lanebench/converters`` exists). In a
    checkout -- Python started in the clone's root, or setuptools' strict editable install, whose link tree under
    ``build/`` symlinks this file -- the search goes to the real package folder first and then to the checkout's
    root, so the mapped folders are found and a module added after the install is too. (The strict link tree is what
    makes ``import lanebench`` win over a folder *holding* a clone named ``lanebench``, which Python would otherwise
    import as an empty namespace package.)
    """
    package = os.path.dirname(os.path.realpath(init_file))
    root = os.path.dirname(package)
    mapped = ("converters", "evaluators", "baselines")
    if os.path.isdir(os.path.join(package, "converters")) or not all(
            os.path.isfile(os.path.join(root, name, "__init__.py")) for name in mapped):
        return path
    return [package, root]


__path__ = _source_tree_path(__file__, list(__path__))

#: Names exported lazily: attribute -> module that defines it (imported on first access).
_LAZY = {"evaluate": "lanebench.api", "read": "lanebench.api", "write": "lanebench.api",
         "Protocol": "lanebench.protocol", "Frame": "lanebench.frame"}

__all__ = ["Frame", "LaneFormatError", "Protocol", "__version__", "evaluate", "read", "write"]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'lanebench' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
