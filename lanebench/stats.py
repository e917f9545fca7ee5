"""Summary statistics of a set of frames (what ``lanebench info`` prints).

Frames whose attribute ``labelled`` is ``False`` (the LLAMAS test split, whose labels are not public) are
counted apart.  Converters that drop something because the official tool drops it (LLAMAS lanes under 20 px
tall, ...) record the count in the frame attribute ``dropped`` (a mapping ``reason -> count``); the summary adds
those up so that nothing disappears unnoticed.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from lanebench.frame import Frame


@dataclass(frozen=True)
class IndexSummary:
    """Counts over a set of frames."""

    frames: int
    lanes_per_frame: Counter = field(default_factory=Counter)
    points_per_lane: tuple[int, int, float, int] = (0, 0, 0.0, 0)  # min, median, mean, max
    empty_lanes: int = 0
    image_sizes: Counter = field(default_factory=Counter)
    splits: Counter = field(default_factory=Counter)
    categories: Counter = field(default_factory=Counter)
    dropped: Counter = field(default_factory=Counter)
    unlabelled: int = 0

    def format(self) -> str:
        """A readable multi-line report."""
        lanes = sum(k * v for k, v in self.lanes_per_frame.items())
        lpf = ", ".join(f"{k}: {v}" for k, v in sorted(self.lanes_per_frame.items()))
        sizes = ", ".join(f"{h}x{w} (HxW): {n}" for (h, w), n in self.image_sizes.most_common())
        mn, med, mean, mx = self.points_per_lane
        ppl = f"min {mn}, median {med}, mean {mean:.1f}, max {mx}" if lanes else "-"
        frames = f"{self.frames}" + (f" ({self.unlabelled} without labels)" if self.unlabelled else "")
        lines = [
            f"frames:            {frames}",
            f"lanes:             {lanes} ({self.empty_lanes} with no points)",
            f"lanes per frame:   {lpf or '-'}",
            f"points per lane:   {ppl}",
            f"image sizes:       {sizes or '-'}",
        ]
        if self.splits:
            lines.append("splits:            " + ", ".join(f"{k}: {v}" for k, v in sorted(self.splits.items())))
        if self.categories:
            lines.append("categories:        " + ", ".join(f"{k}: {v}" for k, v in sorted(self.categories.items())))
        if self.dropped:
            lines.append("dropped as the official tool does: "
                         + ", ".join(f"{v} x {k}" for k, v in self.dropped.most_common()))
        return "\n".join(lines)


def summarize(frames: Iterable[Frame]) -> IndexSummary:
    """Count frames, lanes, points, sizes, splits, categories and documented drops.

    >>> s = summarize([Frame("a.jpg", (2, 2), [[(0, 0), (1, 1)], []], attrs={"dropped": {"short lane": 1}})])
    >>> s.frames, dict(s.lanes_per_frame), s.empty_lanes, dict(s.dropped)
    (1, {2: 1}, 1, {'short lane': 1})
    """
    n = 0
    lpf: Counter = Counter()
    sizes: Counter = Counter()
    splits: Counter = Counter()
    cats: Counter = Counter()
    dropped: Counter = Counter()
    points: list[int] = []
    unlabelled = 0
    for f in frames:
        n += 1
        unlabelled += f.attrs.get("labelled", True) is False
        lpf[f.num_lanes] += 1
        sizes[f.image_size] += 1
        points.extend(len(lane) for lane in f.lanes)
        if "split" in f.attrs:
            splits[f.attrs["split"]] += 1
        if "category" in f.attrs:
            cats[f.attrs["category"]] += 1
        for reason, count in dict(f.attrs.get("dropped", {})).items():
            dropped[reason] += int(count)
    pts = np.asarray(points, dtype=np.int64)
    ppl = (int(pts.min()), int(np.median(pts)), float(pts.mean()), int(pts.max())) if pts.size else (0, 0, 0.0, 0)
    return IndexSummary(n, lpf, ppl, int((pts == 0).sum()), sizes, splits, cats, dropped, unlabelled)
