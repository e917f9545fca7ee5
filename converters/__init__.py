"""Converters between each benchmark's native labels and :class:`lanebench.frame.Frame`.

Which converters exist is said once, by the benchmark registry (:mod:`lanebench.benchmarks`: a spec's
``converter`` module path); :func:`get_converter` imports one.  Each converter module provides (see
``docs/architecture.md``, "Adding a benchmark, step by step"):

* ``DATASET`` (its registry name), ``VERSION`` (bumped when its output changes), ``SPLITS``;
* pure record converters (``record_to_frame`` / ``frame_to_record`` or the format's equivalent);
* ``read_dataset(root, *, list_path=None, split=None, on_error="raise", log=None) -> Iterator[Frame]``;
* ``write_dataset(frames, out_root) -> int``, the native writer;
* ``write_prediction_files(frames, out, *, gt_frames=None) -> Path``, predictions in the layout the evaluator reads.

Modules are imported on first use, so listing the registry costs nothing.
"""

from __future__ import annotations

from types import ModuleType


def get_converter(name: str) -> ModuleType:
    """The converter module of the registered benchmark (or annotation format) ``name``.

    >>> get_converter("nope")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: unknown dataset 'nope'; choose one of: tusimple, culane, llamas...
    """
    from lanebench.benchmarks import module_of

    return module_of(name, "converter")
