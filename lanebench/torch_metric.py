"""A torchmetrics ``Metric`` per benchmark, for scoring inside a training loop (the only module that imports
torchmetrics).

:class:`LaneMetric` is a thin adapter over the offline evaluator: ``update(preds, targets)`` scores the batch's
frames with :func:`lanebench.evaluate` (the per-image partial results the evaluator's ``Result`` is made of), and
:meth:`LaneMetric.result` merges the partial results of every update on every rank with ``Result.merge`` (the
same merge the evaluator's ``--workers`` use).  So it *is* the offline evaluator's ``Result`` over all the frames,
and ``compute()`` (its ``metrics()``: every metric by name) equals
``lanebench.evaluate(benchmark, all_targets, all_preds).metrics()`` whatever the batches, ranks or order.
(``compute()`` returns the mapping, not the ``Result``: torchmetrics post-processes what ``compute`` returns and
refuses frozen dataclasses.)

Why torchmetrics (a dependency of the ``torch`` extra's users anyway, ~1 s to import, imported only here): its
``Metric`` gives ``update`` / ``compute`` / ``reset``, ``forward`` and state that syncs over DDP (gloo or NCCL)
with the training framework's own conventions (Lightning logs it as it is).

State that syncs: each image's partial result (``lanebench.evaluate`` of that one image) is pickled into a 1-D
tensor of byte values, with its length and its index in the whole set; both states are ``cat``-reduced across
ranks (rank order), and ``compute()`` splits, unpickles, orders and merges them.  The bytes
are held as ``float32`` (exact for 0..255), the metric's dtype, because torchmetrics stands in an empty tensor of
that dtype for a rank that got no update, and every rank must gather tensors of one dtype.

>>> from lanebench import Frame
>>> m = LaneMetric("culane")
>>> gt = [Frame("a/1.jpg", (590, 1640), [[(500, 580), (700, 300)]]), Frame("a/2.jpg", (590, 1640))]
>>> m.update({"a/1.jpg": [[(503, 580), (703, 300)]]}, gt[:1])
>>> m.update({"a/2.jpg": [[(100, 580), (200, 300)]]}, gt[1:])
>>> c = m.result().get("total", 0.5)
>>> (c.tp, c.fp, c.fn)
(1, 1, 0)
>>> m.compute()["groups"]["total"]["0.5"]["fp"]
1
"""

from __future__ import annotations

import pickle
from collections.abc import Iterable, Mapping
from typing import Any

import torch
from torchmetrics import Metric
from torchmetrics.utilities import dim_zero_cat

from lanebench.frame import Frame

__all__ = ["LaneMetric"]


class LaneMetric(Metric):
    """The ``benchmark``'s official metric as a torchmetrics ``Metric``: ``compute()`` is the evaluator's
    ``Result.metrics()`` and :meth:`result` the ``Result`` itself, both equal to :func:`lanebench.evaluate`'s.

    Parameters
    ----------
    benchmark:
        A registered benchmark with an evaluator (``culane``, ``tusimple``, ``llamas``, ...).
    **params:
        The evaluator's parameters (``iou_thresholds=``, ``width=``, ``impl=``; ``pred_attrs=`` for predictions
        given as plain lanes, see :func:`lanebench.evaluate`), the same for every update.
    """

    full_state_update = False
    is_differentiable = False
    higher_is_better = True

    def __init__(self, benchmark: str, **params: Any) -> None:
        from lanebench.benchmarks import get_benchmark

        super().__init__()
        get_benchmark(benchmark, "evaluator")  # an unknown name fails here, not at the first update
        self.benchmark = benchmark
        self.params = dict(params)
        self.add_state("payload", default=[], dist_reduce_fx="cat")
        self.add_state("sizes", default=[], dist_reduce_fx="cat")

    def update(self, preds: Iterable[Frame] | Mapping[str, Any], targets: Iterable[Frame],
               indexes: Iterable[int] | None = None) -> None:
        """Score one batch: ``targets`` are ground-truth frames, ``preds`` frames or ``{image_path: lanes}`` (paired
        with the targets by ``image_path``; a target without one has no predicted lanes).

        ``indexes`` (optional): each target's position in the whole evaluation set (e.g. a dataset index).  With
        them :meth:`result` merges the frames in that order, so that sums of floats (TuSimple's accuracy) are
        bit for bit those of the offline call on the frames in that order; without them the order is rank by
        rank, update by update (integer counts are the same in any order).
        """
        from lanebench.api import predictions_to_frames

        gt = list(targets)
        attrs = self.params.get("pred_attrs")
        by_path = {f.image_path: f for f in predictions_to_frames(preds, gt, attrs=attrs)}
        keys = list(indexes) if indexes is not None else [None] * len(gt)
        if len(keys) != len(gt):
            raise ValueError(f"{len(keys)} indexes for {len(gt)} targets")
        for g, key in zip(gt, keys, strict=True):
            self._add(g, by_path.get(g.image_path), key)

    def _add(self, target: Frame, pred: Frame | None, key: int | None) -> None:
        """Score one image (its per-image partial result) and append it to the states."""
        from lanebench.api import evaluate

        params = {k: v for k, v in self.params.items() if k != "pred_attrs"}
        if pred is None:  # no prediction for this image: an empty frame, as a missing prediction file
            pred = Frame(target.image_path, target.image_size, attrs=dict(self.params.get("pred_attrs") or {}))
        part = evaluate(self.benchmark, [target], [pred], **params)
        data = pickle.dumps(part, protocol=pickle.HIGHEST_PROTOCOL)
        values = torch.frombuffer(bytearray(data), dtype=torch.uint8).to(self.dtype)
        self.payload.append(values.to(self.device))
        order = -1.0 if key is None else float(key)
        self.sizes.append(torch.tensor([len(data), order], dtype=torch.float64).to(self.dtype).to(self.device))

    def compute(self) -> dict[str, Any]:
        """Every metric by name (the evaluator's ``Result.metrics()``) over every update of every rank."""
        return self._merged().metrics()

    def result(self) -> Any:
        """The evaluator's ``Result`` over every update of every rank (synced under DDP: call it on every rank)."""
        with self.sync_context(should_sync=self.sync_on_compute, should_unsync=True):
            return self._merged()

    def _merged(self) -> Any:
        """The merged ``Result`` of the states as they are now (ValueError when there was no update)."""
        meta = _as_tensor(self.sizes).reshape(-1, 2).tolist()
        if not meta:
            raise ValueError(f"LaneMetric({self.benchmark!r}).compute() before any update")
        data = bytes(_as_tensor(self.payload).to(torch.uint8).cpu().numpy().tobytes())
        sizes = [int(n) for n, _ in meta]
        if sum(sizes) != len(data):
            raise RuntimeError(f"LaneMetric state is inconsistent: {sum(sizes)} bytes announced, {len(data)} held")
        parts, start = [], 0
        for n in sizes:
            parts.append(pickle.loads(data[start:start + n]))  # noqa: S301 - our own ranks' partial results
            start += n
        keys = [k for _, k in meta]
        if all(k >= 0 for k in keys):  # every update gave indexes: the whole set's order
            parts = [parts[i] for i in sorted(range(len(parts)), key=keys.__getitem__)]
        return _merge_all(parts)


def _merge_all(parts: list[Any]) -> Any:
    """``parts[0].merge(parts[1]).merge(...)`` in order, as a balanced tree (each merge rebuilds the result from
    the frames of both, so a left-to-right chain would cost O(n^2) for n images)."""
    while len(parts) > 1:
        parts = [parts[i].merge(parts[i + 1]) if i + 1 < len(parts) else parts[i] for i in range(0, len(parts), 2)]
    return parts[0]


def _as_tensor(state: Any) -> torch.Tensor:
    """A ``cat`` state as one tensor: a list before sync (possibly empty), a tensor after."""
    if isinstance(state, torch.Tensor):
        return state.reshape(-1)
    if not state:
        return torch.zeros(0)
    return dim_zero_cat(state).reshape(-1)
