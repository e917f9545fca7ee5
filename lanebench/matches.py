"""Which lanes of an image an evaluator paired: one type for every benchmark (``lanebench show``, the demo).

:class:`FrameMatches` holds one image's ground-truth and predicted lanes, the true-positive pairs and the counts;
each evaluator's ``show_matches`` hook (see :mod:`lanebench.evaluation`) builds them from its per-frame rows with
:func:`from_pairs`.  :func:`worst_frames` ranks them.  numpy only.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["FrameMatches", "from_pairs", "worst_frames"]


@dataclass(frozen=True)
class FrameMatches:
    """One image's lanes and what the evaluator made of them.

    ``gt_lanes`` and ``pred_lanes`` are ``(N, 2)`` arrays of ``(x, y)`` in original image pixels, in the
    evaluator's order (the indices of ``pairs``).  ``gt_matched[i]`` / ``pred_matched[j]`` say whether a lane is
    part of a true-positive pair; ``pairs`` holds ``(gt, pred, score)`` for every true-positive pair (score: IoU,
    or TuSimple's line accuracy).  ``tp``, ``fp``, ``fn`` are the evaluator's counts for the image (TuSimple's FP
    can be negative: lane.py lets one prediction serve several lanes).  ``score`` ranks images
    (:func:`worst_frames`): the per-image F1 ``2 tp / (2 tp + fp + fn)``, 1 for an image without lanes and
    predictions.
    """

    image_path: str
    gt_lanes: tuple[np.ndarray, ...]
    pred_lanes: tuple[np.ndarray, ...]
    gt_matched: tuple[bool, ...]
    pred_matched: tuple[bool, ...]
    pairs: tuple[tuple[int, int, float], ...] = ()
    tp: int = 0
    fp: int = 0
    fn: int = 0
    note: str = ""

    def __post_init__(self) -> None:
        gt = tuple(_as_points(lane) for lane in self.gt_lanes)
        pred = tuple(_as_points(lane) for lane in self.pred_lanes)
        object.__setattr__(self, "gt_lanes", gt)
        object.__setattr__(self, "pred_lanes", pred)
        if len(self.gt_matched) != len(gt) or len(self.pred_matched) != len(pred):
            raise ValueError(f"{self.image_path}: {len(gt)} GT and {len(pred)} predicted lanes but match flags for "
                             f"{len(self.gt_matched)} and {len(self.pred_matched)}")

    @property
    def score(self) -> float:
        """Per-image F1 from the counts (1.0 when there is nothing to count)."""
        den = 2 * self.tp + max(self.fp, 0) + self.fn
        return 1.0 if den == 0 else 2 * self.tp / den

    def scaled(self, factor: float) -> FrameMatches:
        """The same matches with every lane's coordinates multiplied by ``factor`` (to draw on a resized image)."""
        return FrameMatches(self.image_path, tuple(lane * factor for lane in self.gt_lanes),
                            tuple(lane * factor for lane in self.pred_lanes), self.gt_matched, self.pred_matched,
                            self.pairs, self.tp, self.fp, self.fn, self.note)

    def caption(self) -> str:
        """One line for the picture: image, counts, F1 and the note (threshold, category)."""
        parts = [self.image_path, f"TP {self.tp}  FP {self.fp}  FN {self.fn}", f"F1 {self.score:.2f}"]
        return "  |  ".join(parts + ([self.note] if self.note else []))


def _as_points(lane: Any) -> np.ndarray:
    arr = np.asarray(lane, dtype=np.float64)
    return arr.reshape(0, 2) if arr.size == 0 else arr.reshape(-1, 2)


def _flags(n: int, matched: Iterable[int]) -> tuple[bool, ...]:
    on = set(matched)
    return tuple(i in on for i in range(n))


def from_pairs(image_path: str, gt_lanes: Sequence[Any], pred_lanes: Sequence[Any],
               pairs: Iterable[tuple[int, int, float]], *, note: str = "", tp: int | None = None,
               fp: int | None = None, fn: int | None = None) -> FrameMatches:
    """The matches of one image from its true-positive ``(gt, pred, score)`` pairs; the counts default to
    ``tp = len(pairs)``, ``fp = #pred - tp``, ``fn = #gt - tp``.

    >>> m = from_pairs("a.jpg", [[(0, 0), (1, 1)]] * 2, [[(0, 0), (1, 1)]] * 3, [(0, 1, 0.8)], note="IoU > 0.5")
    >>> m.gt_matched, m.pred_matched, (m.tp, m.fp, m.fn)
    ((True, False), (False, True, False), (1, 2, 1))
    """
    pairs = tuple((int(i), int(j), float(v)) for i, j, v in pairs)
    n = len(pairs)
    return FrameMatches(str(image_path), tuple(gt_lanes), tuple(pred_lanes),
                        _flags(len(gt_lanes), (p[0] for p in pairs)), _flags(len(pred_lanes), (p[1] for p in pairs)),
                        pairs, n if tp is None else int(tp), len(pred_lanes) - n if fp is None else int(fp),
                        len(gt_lanes) - n if fn is None else int(fn), note)


def worst_frames(matches: Iterable[FrameMatches], k: int) -> list[FrameMatches]:
    """The ``k`` lowest-scoring images: lowest per-image F1 first, then most errors (FP + FN), then by path.

    >>> ok = FrameMatches("a.jpg", [[(0, 0)]], [[(0, 0)]], (True,), (True,), tp=1)
    >>> bad = FrameMatches("b.jpg", [[(0, 0)]], [], (False,), (), fn=1)
    >>> [m.image_path for m in worst_frames([ok, bad], 1)]
    ['b.jpg']
    """
    if k < 0:
        raise ValueError(f"k must be >= 0, got {k}")
    return sorted(matches, key=lambda m: (m.score, -(abs(m.fp) + m.fn), m.image_path))[:k]
