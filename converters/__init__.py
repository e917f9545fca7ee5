"""Converters between each benchmark's native labels and :class:`lanebench.frame.Frame`.

One registry, :data:`CONVERTERS`, feeds the CLI's choices and all dispatch.  Each converter module provides:

* ``DATASET`` (its registry name) and ``VERSION`` (bumped when its output changes);
* pure record converters (``record_to_frame`` / ``frame_to_record`` or the format's equivalent);
* ``read_dataset(root, *, list_path=None, split=None, on_error="raise", log=None) -> Iterator[Frame]``;
* ``write_dataset(frames, out_root) -> int``, the native writer.

Modules are imported on first use, so listing the registry costs nothing.
"""

from __future__ import annotations

import importlib
from types import ModuleType

CONVERTERS: dict[str, str] = {
    "tusimple": "lanebench.converters.tusimple",
    "culane": "lanebench.converters.culane",
    "llamas": "lanebench.converters.llamas",
}


def get_converter(name: str) -> ModuleType:
    """The converter module registered as ``name``.

    >>> get_converter("nope")
    Traceback (most recent call last):
    ...
    ValueError: unknown dataset 'nope'; choose one of: tusimple, culane, llamas
    """
    try:
        return importlib.import_module(CONVERTERS[name])
    except KeyError:
        raise ValueError(f"unknown dataset {name!r}; choose one of: {', '.join(CONVERTERS)}") from None
