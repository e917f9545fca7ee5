"""Format-independent pieces of ``lanebench export``: row sampling, ego-lane positions and the export report.

A benchmark's export hook (``export_dataset`` on its converter module, found through the benchmark registry) turns
frames from any source (an annotation tool, masks, another benchmark) into what its native writer
(``write_dataset``) accepts.  The steps that do not depend on the benchmark live here, as pure numpy functions:

* :func:`sample_rows` -- a lane as a function of the image row: its x at given rows, by linear interpolation
  between consecutive points, **never extrapolated** (rows above the lane's top or below its bottom get no value).
  A polyline that turns back in y (a U-shaped annotation) is read from its bottom end: at each row the crossing
  of the first segment met from the lowest end point is used, so a lane that is monotone in y gives exactly what
  ``numpy.interp`` over its points gives.  A row that holds one of the lane's points gets exactly that point's x.
* :func:`step_rows` -- the rows ``0, step, 2 step, ... < H`` (TuSimple's ``h_samples`` are every 10 rows; CULane's
  labels are points 10 rows apart).
* :func:`ego_positions` -- which lane is the first, second, ... to the left and to the right of the camera, from
  where each lane meets the bottom row (its lowest segment extended, only to order lanes).  CULane's 4 slots and
  LLAMAS's ``l1, l0, r0, r1`` are such positions.
* :class:`ExportReport` -- what was written and what was left out (lanes that became too short, lanes beyond a
  benchmark's slots, points outside the image), frame by frame, so that nothing disappears unnoticed.

>>> lane = np.array([[10.0, 5.0], [20.0, 25.0]])
>>> sample_rows(lane, np.array([0.0, 5.0, 10.0, 20.0, 30.0])).tolist()
[nan, 10.0, 12.5, 17.5, nan]
"""

from __future__ import annotations

import os
import shutil
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lanebench.frame import Frame

__all__ = ["REASON_OUTSIDE", "REASON_SHORT", "REASON_SLOTS", "ExportReport", "bottom_intercepts", "ego_positions",
           "lane_on_rows", "place_images", "sample_rows", "step_rows"]

#: Why an export leaves a lane out (the keys of :attr:`ExportReport.dropped`).
REASON_SHORT = "lane too short after resampling"
REASON_SLOTS = "lane beyond the benchmark's lane slots"
REASON_OUTSIDE = "lane outside the image"


def step_rows(height: int, step: int, *, start: int = 0) -> np.ndarray:
    """The rows ``start, start + step, ... <= height - 1`` (float64).

    >>> step_rows(590, 100).tolist()
    [0.0, 100.0, 200.0, 300.0, 400.0, 500.0]
    """
    if step < 1:
        raise ValueError(f"row step must be a positive integer, got {step}")
    return np.arange(start, height, step, dtype=np.float64)


def sample_rows(lane: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """x of ``lane`` at each of ``rows``; NaN where the lane does not reach the row (see the module docstring).

    Parameters
    ----------
    lane:
        ndarray of shape (N, 2), ``(x, y)`` points in drawing order (either direction).
    rows:
        ndarray of shape (R,), the rows (y) to sample.

    Returns
    -------
    ndarray of shape (R,), float64

    Examples
    --------
    >>> up = np.array([[100.0, 50.0], [90.0, 30.0], [100.0, 10.0]])      # bottom-up, bends left
    >>> sample_rows(up, np.array([10.0, 20.0, 40.0, 50.0, 60.0])).tolist()
    [100.0, 95.0, 95.0, 100.0, nan]
    >>> sample_rows(up[::-1], np.array([10.0, 20.0, 40.0, 50.0])).tolist()   # the same lane top-down
    [100.0, 95.0, 95.0, 100.0]
    >>> sample_rows(np.array([[7.0, 20.0]]), np.array([10.0, 20.0])).tolist()  # one point: only its own row
    [nan, 7.0]
    """
    pts = np.asarray(lane, dtype=np.float64).reshape(-1, 2)
    h = np.asarray(rows, dtype=np.float64).reshape(-1)
    out = np.full(h.shape, np.nan)
    if len(pts) == 0 or h.size == 0:
        return out
    if pts[0, 1] < pts[-1, 1]:  # walk from the lowest end (the largest y), as the lane is seen from the camera
        pts = pts[::-1]
    if len(pts) == 1:
        out[h == pts[0, 1]] = pts[0, 0]
        return out
    a, b = pts[:-1], pts[1:]
    lo = np.minimum(a[:, 1], b[:, 1])[:, None]
    hi = np.maximum(a[:, 1], b[:, 1])[:, None]
    hit = (h[None, :] >= lo) & (h[None, :] <= hi)  # (segments, rows)
    dy = (b[:, 1] - a[:, 1])[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(dy != 0, (h[None, :] - a[:, 1:2]) / dy, 0.0)
    x = a[:, :1] + t * (b[:, :1] - a[:, :1])
    # exact x at rows that hold a point (no rounding from the interpolation formula)
    x = np.where(h[None, :] == a[:, 1:2], a[:, :1], x)
    x = np.where((h[None, :] == b[:, 1:2]) & (dy != 0), b[:, :1], x)
    any_hit = hit.any(axis=0)
    first = np.argmax(hit, axis=0)
    out[any_hit] = x[first[any_hit], np.flatnonzero(any_hit)]
    return out


def lane_on_rows(lane: np.ndarray, rows: np.ndarray, *, bottom_up: bool = False) -> np.ndarray:
    """The points of ``lane`` at ``rows`` (rows it does not reach left out), top-down or ``bottom_up``.

    >>> lane_on_rows(np.array([[10.0, 5.0], [20.0, 25.0]]), np.arange(0.0, 30.0, 10.0), bottom_up=True).tolist()
    [[17.5, 20.0], [12.5, 10.0]]
    """
    h = np.asarray(rows, dtype=np.float64)
    x = sample_rows(lane, h)
    ok = ~np.isnan(x)
    pts = np.column_stack((x[ok], h[ok]))
    order = np.argsort(pts[:, 1], kind="stable")
    return pts[order[::-1]] if bottom_up else pts[order]


def bottom_intercepts(lanes: Sequence[np.ndarray], height: int) -> np.ndarray:
    """Where each lane meets the bottom row ``height - 1``: its lowest segment extended (NaN for no points).

    Used only to order lanes from left to right; nothing extended is written.

    >>> bottom_intercepts([np.array([[100.0, 80.0], [110.0, 90.0]]), np.array([[5.0, 3.0]])], 101).tolist()
    [120.0, 5.0]
    """
    out = np.full(len(lanes), np.nan)
    for i, lane in enumerate(lanes):
        pts = np.asarray(lane, dtype=np.float64).reshape(-1, 2)
        if len(pts) == 0:
            continue
        order = np.argsort(-pts[:, 1], kind="stable")
        p0 = pts[order[0]]
        rest = pts[order[1:]]
        rest = rest[rest[:, 1] != p0[1]]
        if len(rest) == 0:
            out[i] = p0[0]
            continue
        p1 = rest[0]
        out[i] = p0[0] + (height - 1 - p0[1]) * (p1[0] - p0[0]) / (p1[1] - p0[1])
    return out


def ego_positions(lanes: Sequence[np.ndarray], image_size: tuple[int, int]) -> list[int | None]:
    """The ego position of each lane: -1 the first lane left of the image centre, -2 the next, ..., +1 the first
    lane right of it, +2 the next; ``None`` for a lane with no points.

    Lanes are placed by where they meet the bottom row (:func:`bottom_intercepts`); the centre column is
    ``(W - 1) / 2`` (a lane exactly there counts as right).

    >>> lanes = [np.array([[900.0, 589], [850, 400]]), np.array([[100.0, 589], [500, 300]]),
    ...          np.array([[600.0, 589], [700, 300]]), np.array([[1500.0, 589], [1000, 300]])]
    >>> ego_positions(lanes, (590, 1640))
    [1, -2, -1, 2]
    """
    h, w = image_size
    xb = bottom_intercepts(lanes, h)
    centre = (w - 1) / 2
    pos: list[int | None] = [None] * len(lanes)
    ok = ~np.isnan(xb)
    left = [i for i in np.flatnonzero(ok & (xb < centre))]
    right = [i for i in np.flatnonzero(ok & (xb >= centre))]
    for k, i in enumerate(sorted(left, key=lambda i: -xb[i]), start=1):
        pos[int(i)] = -k
    for k, i in enumerate(sorted(right, key=lambda i: xb[i]), start=1):
        pos[int(i)] = k
    return pos


@dataclass
class ExportReport:
    """What an export wrote and what it left out.

    ``dropped`` counts lanes left out by reason; ``details`` holds one ``(image_path, lane index, reason)`` per
    lane left out (the first :attr:`max_details`), ``notes`` counts changes that kept the lane (e.g. points
    outside the image written as "no point").
    """

    benchmark: str
    out: str
    frames: int = 0
    lanes: int = 0
    dropped: Counter = field(default_factory=Counter)
    notes: Counter = field(default_factory=Counter)
    details: list[tuple[str, int, str]] = field(default_factory=list)
    files: list[str] = field(default_factory=list)
    images: int = 0
    image_names: dict[str, str] = field(default_factory=dict)  # image path -> its path in the export, if other
    max_details: int = 1000

    def drop(self, image_path: str, lane: int, reason: str) -> None:
        """Record one lane left out."""
        self.dropped[reason] += 1
        if len(self.details) < self.max_details:
            self.details.append((image_path, lane, reason))

    def format(self, *, most: int = 20) -> str:
        """A readable report: counts, then the first ``most`` lanes left out."""
        lines = [f"exported {self.frames} frames, {self.lanes} lanes to {self.out} ({self.benchmark} layout)"]
        if self.images:
            lines.append(f"images placed: {self.images}")
        if self.files:
            lines.append("files: " + ", ".join(self.files))
        if self.dropped:
            lines.append("lanes left out: " + ", ".join(f"{n} x {k}" for k, n in self.dropped.most_common()))
            for image, lane, reason in self.details[:most]:
                lines.append(f"  {image} lane {lane}: {reason}")
            if sum(self.dropped.values()) > most:
                lines.append(f"  ... and {sum(self.dropped.values()) - most} more")
        else:
            lines.append("lanes left out: none")
        for k, n in self.notes.most_common():
            lines.append(f"note: {n} x {k}")
        return "\n".join(lines)


def place_images(frames: Iterable[Frame], source_root: str | os.PathLike[str], out_root: str | os.PathLike[str],
                 *, mode: str, names: dict[str, str] | None = None) -> int:
    """Copy or symlink each frame's image from ``source_root`` into ``out_root`` at the same relative path (or at
    ``names[image_path]``); returns the number placed.  ``mode`` is ``"copy"`` or ``"symlink"``.

    A missing source image raises ``FileNotFoundError`` naming it; an existing destination file is left as it is.
    Copies are written through :mod:`lanebench.outputs` (atomically, never through a link); a symbolic link is
    made only where nothing exists yet.
    """
    from lanebench.outputs import make_dirs, open_output, safe_join

    if mode not in ("copy", "symlink"):
        raise ValueError(f"mode must be 'copy' or 'symlink', not {mode!r}")
    src_root, dst_root = Path(source_root), Path(out_root)
    count = 0
    for frame in frames:
        src = src_root / frame.image_path
        dst = safe_join(dst_root, (names or {}).get(frame.image_path, frame.image_path))
        if not src.is_file():
            raise FileNotFoundError(f"image {src} not found (the index's source root is {src_root})")
        count += 1
        if dst.exists() or dst.is_symlink():
            continue
        make_dirs(dst_root, dst.parent)
        if mode == "copy":
            with open(src, "rb") as fh_in, open_output(dst, "wb") as fh_out:
                shutil.copyfileobj(fh_in, fh_out, 1 << 20)
        else:
            os.symlink(src.resolve(), dst)
    return count
