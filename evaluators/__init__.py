"""Faithful reimplementations of the official lane-detection evaluators.

Which evaluators exist is said once, by the benchmark registry (:mod:`lanebench.benchmarks`: a spec's ``evaluator``
module path); :func:`get_evaluator` imports one.  Each evaluator module provides the hooks of
:mod:`lanebench.evaluation`: a pure ``evaluate(gt_frames, pred_frames, **params) -> Result`` (a frozen dataclass
with ``metrics()``, ``summary_rows()``, ``per_frame_rows()``, ``to_frame()``, ``merge``, ``format()``,
``official_text()``), ``evaluate_files(gt, pred, **params)`` over the native layouts, and the CLI, table, show and
validation hooks.  None of them imports torch.
"""

from __future__ import annotations

from types import ModuleType


def get_evaluator(name: str) -> ModuleType:
    """The evaluator module of the registered benchmark ``name``.

    >>> get_evaluator("kitti")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: unknown benchmark 'kitti'; choose one of: tusimple, culane, llamas...
    """
    from lanebench.benchmarks import module_of

    return module_of(name, "evaluator")
