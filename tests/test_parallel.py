"""lanebench.parallel: the chunking the evaluators share (the same spans as numpy.linspace(...).round())."""

from __future__ import annotations

import numpy as np
import pytest

from lanebench.parallel import chunks, map_chunks, run_chunked


def _linspace_spans(n: int, workers: int) -> list[tuple[int, int]]:
    k = max(1, min(n, workers * 4 if workers > 1 else 1))
    b = np.linspace(0, n, k + 1).round().astype(int)
    return [(int(x), int(y)) for x, y in zip(b[:-1], b[1:], strict=True) if y > x]


@pytest.mark.parametrize("n", [0, 1, 2, 3, 7, 10, 99, 1000, 88_880])
@pytest.mark.parametrize("workers", [1, 2, 3, 8, 16])
def test_chunks_are_numpy_linspace_rounded_and_cover_every_item(n, workers):
    spans = chunks(n, workers)
    assert spans == (_linspace_spans(n, workers) if n else [])
    assert [i for a, b in spans for i in range(a, b)] == list(range(n))
    assert len(spans) == (min(n, 1 if workers == 1 else 4 * workers))


def _tag(chunk, k):
    return [(x * k, len(chunk)) for x in chunk]


def test_run_chunked_keeps_item_order_in_process_and_on_workers():
    items = list(range(11))
    one = run_chunked(_tag, items, 1, 3)
    assert one == [(3 * x, 11) for x in items]  # one chunk in-process
    two = run_chunked(_tag, items, 2, 3)  # 8 chunks on 2 joblib processes
    assert [r[0] for r in two] == [3 * x for x in items] and {r[1] for r in two} == {1, 2}
    assert map_chunks(len, items, 2) == [b - a for a, b in chunks(11, 2)]
    assert run_chunked(_tag, [], 2, 3) == [] and map_chunks(len, [], 1) == []


@pytest.mark.parametrize("workers", [0, -1])
def test_fewer_than_one_worker_is_refused(workers):
    with pytest.raises(ValueError, match="workers must be at least 1"):
        run_chunked(_tag, [1, 2], workers, 1)
