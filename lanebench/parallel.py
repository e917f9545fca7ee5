"""Run a function over contiguous chunks of a list, in this process or on joblib workers; results in item order.

Standard library only at import time (joblib is imported when more than one worker gets work).  The evaluators
use it for their per-image work: the chunking never changes a result, only how the work is split.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, TypeVar

__all__ = ["chunks", "map_chunks", "run_chunked"]

R = TypeVar("R")


def chunks(n: int, workers: int) -> list[tuple[int, int]]:
    """Contiguous non-empty ``(start, stop)`` spans covering ``range(n)``: one for one worker, else up to four per
    worker (so a slow chunk does not hold the others up), of near-equal sizes.

    The bounds are ``numpy.linspace(0, n, k + 1).round()`` (round half to even), computed without numpy.

    >>> chunks(10, 1)
    [(0, 10)]
    >>> chunks(10, 2)
    [(0, 1), (1, 2), (2, 4), (4, 5), (5, 6), (6, 8), (8, 9), (9, 10)]
    >>> chunks(3, 4)
    [(0, 1), (1, 2), (2, 3)]
    >>> chunks(0, 4)
    []
    """
    if n <= 0:
        return []
    k = max(1, min(n, workers * 4 if workers > 1 else 1))
    step = n / k  # numpy.linspace: start + i * step, the last bound exactly ``n``
    bounds = [round(i * step) for i in range(k)] + [n]
    return [(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True) if b > a]


def map_chunks(fn: Callable[..., R], items: Sequence[Any], workers: int, *args: Any) -> list[R]:
    """``[fn(chunk, *args) for chunk in chunks of items]``, in chunk order: in this process for one worker (or a
    single chunk), else on ``workers`` joblib processes.

    Raises ``ValueError`` when ``workers < 1``.

    >>> map_chunks(sum, [1, 2, 3, 4], 1)
    [10]
    """
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    spans = chunks(len(items), workers)
    if workers == 1 or len(spans) <= 1:
        return [fn(items[a:b], *args) for a, b in spans]
    from joblib import Parallel, delayed

    return list(Parallel(n_jobs=workers)(delayed(fn)(items[a:b], *args) for a, b in spans))


def run_chunked(fn: Callable[..., Sequence[Any]], items: Sequence[Any], workers: int, *args: Any) -> list[Any]:
    """``fn(chunk, *args)`` over chunks of ``items`` (see :func:`map_chunks`), each returning one result per item;
    the results concatenated in item order.

    >>> run_chunked(lambda xs, k: [x * k for x in xs], [1, 2, 3], 1, 10)
    [10, 20, 30]
    """
    return [r for part in map_chunks(fn, items, workers, *args) for r in part]
