"""Index arithmetic on ragged arrays stored flat (offsets and counts): one numpy expression, written once.

Pure numpy; the evaluators of several benchmarks use it (raster pieces and spans, ground-truth rows).
"""

from __future__ import annotations

import numpy as np

__all__ = ["concat_ranges"]


def concat_ranges(starts: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """The indices ``starts[k] .. starts[k] + counts[k] - 1`` of every ``k``, one range after the other.

    Parameters
    ----------
    starts, counts:
        ndarray of shape (K,), integers; ``counts >= 0``.

    Returns
    -------
    ndarray of shape (counts.sum(),), integers

    >>> concat_ranges(np.array([5, 0, 9]), np.array([2, 0, 3])).tolist()
    [5, 6, 9, 10, 11]
    """
    return np.repeat(starts - np.cumsum(counts) + counts, counts) + np.arange(int(counts.sum()))
