"""LaneAF affinity fields (paper Alg. 1), vectorised, equal to the original ``generateAFs``.

Semantics of ``utils/affinity_fields.py:generateAFs`` (sel118/LaneAF), reproduced exactly:

* **HAF** at every pixel of lane ``l`` in row ``y``: +1 if its column is left of the mean column of *all* pixels
  of ``l`` in that row, -1 if right of it, 0 if equal (so a 1-px row gets 0 and two segments of one id point at
  their common mean).
* **VAF** at every pixel ``(y0, c)`` of ``l``: the unit vector ``(mean_x(y1) - c, y1 - y0)`` to the mean column of
  the next non-empty row ``y1 < y0`` of ``l`` above it (empty rows are bridged); the top-most row of each lane
  keeps ``(0, 0)``.  Each vector is computed in float32 like the original (``np.array([...], np.float32)``,
  float32 norm and quotient), which makes the values bit-identical to it.
* Background is 0 in both fields.  The ignore value (255 by default) is background here, as the datasets zero it
  (``seg_wo_ignore``) before calling ``generateAFs``.

Differences on purpose: the fields are returned as float32 (the values are the float32 results the original
stores in float64 arrays), and HAF is one channel (the original's second HAF channel is always 0 and dropped by
the datasets).  The work is a handful of array operations over the foreground pixels (row means with
``np.bincount``) instead of a Python loop over lanes, rows and pixels.
"""

from __future__ import annotations

import numpy as np

__all__ = ["affinity_fields", "check_instance_mask"]


def check_instance_mask(mask: object, *, name: str = "instance_mask") -> np.ndarray:
    """Return ``mask`` as an ndarray after checking it is a 2-D array of non-negative integers.

    Raises ``ValueError`` naming the expected and the actual dtype or shape.

    >>> check_instance_mask(np.zeros((2, 3), np.uint8)).shape
    (2, 3)
    >>> check_instance_mask(np.zeros((2, 3)))
    Traceback (most recent call last):
    ...
    ValueError: instance_mask: expected an integer array (uint8 ids), got dtype float64
    """
    if not isinstance(mask, np.ndarray):
        raise ValueError(f"{name}: expected a numpy array, got {type(mask).__name__}")
    if mask.dtype == np.bool_ or not np.issubdtype(mask.dtype, np.integer):
        raise ValueError(f"{name}: expected an integer array (uint8 ids), got dtype {mask.dtype}")
    if mask.ndim != 2 or min(mask.shape) < 1:
        raise ValueError(f"{name}: expected a non-empty 2-D array (H, W), got shape {mask.shape}")
    if np.issubdtype(mask.dtype, np.signedinteger) and mask.size and mask.min() < 0:
        raise ValueError(f"{name}: lane ids must be >= 0, found {int(mask.min())}")
    return mask


def affinity_fields(instance_mask: np.ndarray, *, ignore: int | None = 255) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal and vertical affinity fields of an instance mask.

    Parameters
    ----------
    instance_mask:
        ndarray of shape (H, W), integer dtype: 0 = background, ``ignore`` = ignore, other values = lane ids.
    ignore:
        Value treated as background (the original zeroes it first); ``None`` makes every non-zero value a lane.

    Returns
    -------
    haf : ndarray of shape (H, W), float32
        Values in {-1, 0, +1}.
    vaf : ndarray of shape (H, W, 2), float32
        ``(dx, dy)`` unit vectors, ``(0, 0)`` off the lanes and on each lane's top row.

    Examples
    --------
    >>> m = np.zeros((4, 6), np.uint8)
    >>> m[3, 1:4] = 1; m[2, 2:4] = 1; m[0, 4] = 1
    >>> haf, vaf = affinity_fields(m)
    >>> haf[3].tolist(), haf[2].tolist()
    ([0.0, 1.0, 0.0, -1.0, 0.0, 0.0], [0.0, 0.0, 1.0, -1.0, 0.0, 0.0])
    >>> vaf[3, 2].tolist(), [round(v, 4) for v in vaf[2, 2].tolist()], vaf[0, 4].tolist()
    ([0.4472135901451111, -0.8944271802902222], [0.7071, -0.7071], [0.0, 0.0])
    """
    m = check_instance_mask(instance_mask)
    h, w = m.shape
    haf = np.zeros((h, w), dtype=np.float32)
    vaf = np.zeros((h, w, 2), dtype=np.float32)
    flat = m.ravel()
    if ignore is None:
        idx = np.flatnonzero(flat)
    else:
        idx = np.flatnonzero((flat != 0) & (flat != ignore))
    if idx.size == 0:
        return haf, vaf
    ids = flat[idx].astype(np.intp)
    rows = idx // w
    cols = idx - rows * w
    n_ids = int(ids.max()) + 1
    key = ids * h + rows  # one group per (lane, row)
    count = np.bincount(key, minlength=n_ids * h)
    total = np.bincount(key, weights=cols, minlength=n_ids * h)  # integer sums: exact in float64
    nonempty = count > 0
    mean = np.zeros(n_ids * h)
    np.divide(total, count, out=mean, where=nonempty)  # = np.mean(cols) of the original, bit for bit

    # HAF: compare each column with the (float64) row mean
    m_px = mean[key]
    haf.ravel()[idx] = np.sign(m_px - cols).astype(np.float32)

    # VAF: for every (lane, row) the next non-empty row above it; -1 for the top-most row of each lane
    ne = nonempty.reshape(n_ids, h)
    last = np.where(ne, np.arange(h), -1)
    np.maximum.accumulate(last, axis=1, out=last)
    above = np.full((n_ids, h), -1, dtype=np.intp)
    above[:, 1:] = last[:, :-1]
    up = above.ravel()[key]
    has = up >= 0
    if not has.any():
        return haf, vaf
    sel = idx[has]
    # float32 recipe of the original: vec = np.array([mean - c, row - prev_row], float32); vec / norm(vec)
    dx = (mean[ids[has] * h + up[has]] - cols[has]).astype(np.float32)
    dy = (up[has] - rows[has]).astype(np.float32)
    norm = np.sqrt(dx * dx + dy * dy)
    v = vaf.reshape(h * w, 2)
    v[sel, 0] = dx / norm
    v[sel, 1] = dy / norm
    return haf, vaf
