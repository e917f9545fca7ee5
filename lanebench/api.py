"""The one-call Python API: ``lanebench.evaluate``, ``lanebench.read``, ``lanebench.write``.

Each call finds the benchmark's own modules through the registry (:mod:`lanebench.benchmarks`) and calls their
hooks (:mod:`lanebench.evaluation`); nothing here names a benchmark.  ``import lanebench`` does not import this
module: the package exports these functions lazily, and each imports only the chosen benchmark's converter or
evaluator when it is called.

>>> import lanebench
>>> gt = [lanebench.Frame("driver_1/0001.jpg", (590, 1640), [[(500, 580), (700, 300)]])]
>>> result = lanebench.evaluate("culane", gt, {"driver_1/0001.jpg": [[(503, 580), (703, 300)]]})
>>> result.metrics()["groups"]["total"]["0.5"]["tp"]
1
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from lanebench.frame import Frame

__all__ = ["evaluate", "predictions_to_frames", "read", "write"]

#: ``evaluate`` keywords that say how to read a ground truth given as a path when the predictions are in memory;
#: they go to the converter's ``read_dataset``, the others to the evaluator.
READ_OPTIONS: tuple[str, ...] = ("split", "list_path")

Predictions = Iterable[Frame] | Mapping[str, Sequence[Sequence[Sequence[float]]]]


def _is_path(value: Any) -> bool:
    return isinstance(value, (str, os.PathLike))


def read(benchmark: str, root: str | os.PathLike[str], split: str | None = None, **options: Any) -> list[Frame]:
    """The frames of a dataset in ``benchmark``'s native layout (the converter's ``read_dataset``).

    Parameters
    ----------
    benchmark:
        A registered name (``lanebench.benchmarks.benchmark_names()``): ``culane``, ``tusimple``, ``llamas``, ...
    root:
        The dataset root (or what the converter takes as its root).
    split:
        A split name of the benchmark (``spec.splits``), or None for the converter's default.
    **options:
        Passed on to the converter (``list_path=``, ``on_error=``, ``log=``, ...).

    A second frame of the same image is refused as ``lanebench convert`` refuses it
    (:func:`lanebench.index.unique_frames`; with ``on_error="skip"`` it is skipped and recorded in ``log``).
    """
    from lanebench.benchmarks import hook
    from lanebench.index import unique_frames

    frames = hook(benchmark, "converter", "read_dataset")(root, split=split, **options)
    return list(unique_frames(frames, root, list_path=options.get("list_path"),
                              on_error=options.get("on_error", "raise"), log=options.get("log")))


def write(benchmark: str, frames: Iterable[Frame], out: str | os.PathLike[str], **options: Any) -> Any:
    """Write ``frames`` in ``benchmark``'s native label layout under ``out`` (the converter's ``write_dataset``);
    returns what the converter returns (the number of frames written)."""
    from lanebench.benchmarks import hook

    return hook(benchmark, "converter", "write_dataset")(list(frames), out, **options)


def predictions_to_frames(pred: Predictions, gt_frames: Sequence[Frame], *,
                          image_size: tuple[int, int] | None = None,
                          attrs: Mapping[str, Any] | None = None) -> list[Frame]:
    """Predictions as frames: frames pass through; a mapping ``{image_path: [[(x, y), ...], ...]}`` becomes one frame
    per key (a leading ``/`` of a list-style path is dropped), sized like the ground-truth frame of that image,
    else ``image_size``, with frame attributes ``attrs`` (e.g. TuSimple's ``{"run_time": 10}``).

    >>> gt = [Frame("a/1.jpg", (720, 1280))]
    >>> [(f.image_path, f.image_size, f.num_lanes) for f in predictions_to_frames({"/a/1.jpg": [[(1, 2), (3, 4)]]}, gt)]
    [('a/1.jpg', (720, 1280), 1)]
    """
    if not isinstance(pred, Mapping):
        frames = list(pred)
        bad = next((f for f in frames if not isinstance(f, Frame)), None)
        if bad is not None:
            raise TypeError(f"predictions must be Frames or a mapping image_path -> lanes, got {type(bad).__name__}")
        return frames
    sizes = {f.image_path: f.image_size for f in gt_frames}
    out = []
    for path, lanes in pred.items():
        key = str(path).lstrip("/")
        size = sizes.get(key, image_size)
        if size is None:
            raise ValueError(f"prediction for {path!r}: no ground-truth frame of that image to take its size from")
        out.append(Frame(key, size, [list(lane) for lane in lanes], attrs=dict(attrs or {})))
    return out


def evaluate(benchmark: str, gt: str | os.PathLike[str] | Iterable[Frame], pred: str | os.PathLike[str] | Predictions,
             **params: Any) -> Any:
    """Score predictions exactly as ``lanebench evaluate BENCHMARK`` does; returns the evaluator's ``Result``.

    Parameters
    ----------
    benchmark:
        A registered benchmark with an evaluator (``culane``, ``tusimple``, ``llamas``, ...).
    gt:
        The ground truth: a path in the native layout (what ``--gt`` takes), or frames (``lanebench.read``).
    pred:
        The predictions: a path in the native layout (what ``--pred`` takes; then ``gt`` must be a path too), frames,
        or plain lanes per image ``{image_path: [[(x, y), ...], ...]}``.
    **params:
        The evaluator's parameters (``iou_thresholds=``, ``width=``, ``impl=``, ``workers=``, ... and, for two
        paths, the file-level runner's, e.g. CULane's ``list_file=``).  With a ``gt`` path and in-memory
        predictions, ``split=`` / ``list_path=`` say which frames to read (:func:`read`); ``pred_attrs=`` are the
        frame attributes of predictions given as plain lanes (TuSimple's ``lane.py`` needs ``{"run_time": ms}``).

    Two paths go to the evaluator's ``evaluate_files`` (the native files read as the official tool reads them);
    anything in memory goes to its ``evaluate`` (frames matched by ``image_path``).
    """
    from lanebench.benchmarks import get_benchmark, module_of

    spec = get_benchmark(benchmark, "evaluator")
    module = module_of(benchmark, "evaluator")
    if _is_path(pred):
        if not _is_path(gt):
            raise TypeError("predictions given as a path need the ground truth as a path too (the native layout "
                            "pairs them); give in-memory predictions for in-memory ground truth")
        return module.evaluate_files(os.fspath(gt), os.fspath(pred), **params)
    pred_attrs = params.pop("pred_attrs", None)
    if _is_path(gt):
        read_opts = {k: params.pop(k) for k in READ_OPTIONS if k in params}
        gt_frames = read(benchmark, gt, **read_opts)
    else:
        gt_frames = list(gt)
    pred_frames = predictions_to_frames(pred, gt_frames, image_size=spec.image_size, attrs=pred_attrs)
    return module.evaluate(gt_frames, pred_frames, **params)
