"""Summary statistics of a set of frames (what ``lanebench info`` prints).

Frames whose attribute ``labelled`` is ``False`` (the LLAMAS test split, whose labels are not public) are
counted apart.  Converters that drop something because the official tool drops it (LLAMAS lanes under 20 px
tall, ...) record the count in the frame attribute ``dropped`` (a mapping ``reason -> count``); the summary adds
those up so that nothing disappears unnoticed.

What a user should look at before training on their own data is counted too: lanes with a point outside the
image (by side: x < 0, x > W - 1, y < 0, y > H - 1; CULane's own labels start at y = 590 = H, one row below the
image, so CULane indexes show many lanes "below"), lanes of a single point, lanes that turn back in y (not a
function of the row, which the row-based formats need), images listed twice, and duplicate lanes (two lanes of
one frame with the same points, in either direction).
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
    outside: Counter = field(default_factory=Counter)  # side -> lanes with a point beyond it; "any" -> lanes
    single_point_lanes: int = 0
    turning_lanes: int = 0
    duplicate_images: int = 0
    duplicate_lanes: int = 0
    examples: dict = field(default_factory=dict)  # what -> the first image path showing it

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

        def example(what: str) -> str:
            return f" (first: {self.examples[what]})" if what in self.examples else ""

        sides = ", ".join(f"{k} {self.outside[k]}" for k in ("left", "right", "above", "below") if self.outside[k])
        lines.append(f"leave the image:   {self.outside['any']} lanes" + (f" ({sides})" if sides else "")
                     + example("outside"))
        lines.append(f"1-point lanes:     {self.single_point_lanes}" + example("single"))
        lines.append(f"lanes turning in y: {self.turning_lanes}" + example("turning"))
        lines.append(f"duplicates:        {self.duplicate_images} images listed again, {self.duplicate_lanes} lanes "
                     "repeating another lane of their frame" + example("duplicate"))
        return "\n".join(lines)


def summarize(frames: Iterable[Frame]) -> IndexSummary:
    """Count frames, lanes, points, sizes, splits, categories and documented drops.

    >>> s = summarize([Frame("a.jpg", (2, 2), [[(0, 0), (1, 1)], []], attrs={"dropped": {"short lane": 1}})])
    >>> s.frames, dict(s.lanes_per_frame), s.empty_lanes, dict(s.dropped)
    (1, {2: 1}, 1, {'short lane': 1})
    >>> s = summarize([Frame("b.jpg", (10, 10), [[(-1, 9), (5, 0)], [(5, 0), (-1, 9)], [(3, 3)]])] * 2)
    >>> dict(s.outside), s.duplicate_images, s.duplicate_lanes, s.single_point_lanes
    ({'left': 4, 'any': 4}, 1, 2, 2)
    """
    n = 0
    lpf: Counter = Counter()
    sizes: Counter = Counter()
    splits: Counter = Counter()
    cats: Counter = Counter()
    dropped: Counter = Counter()
    points: list[int] = []
    unlabelled = 0
    outside: Counter = Counter()
    seen: set[str] = set()
    counts = {"single": 0, "turning": 0, "dup_images": 0, "dup_lanes": 0}
    examples: dict[str, str] = {}
    for f in frames:
        n += 1
        if f.image_path in seen:
            counts["dup_images"] += 1
            examples.setdefault("duplicate", f.image_path)
        seen.add(f.image_path)
        _lane_checks(f, outside, counts, examples)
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
    return IndexSummary(n, lpf, ppl, int((pts == 0).sum()), sizes, splits, cats, dropped, unlabelled, outside,
                        counts["single"], counts["turning"], counts["dup_images"], counts["dup_lanes"], examples)


def _lane_checks(f: Frame, outside: Counter, counts: dict[str, int], examples: dict[str, str]) -> None:
    """Count, for one frame, lanes outside the image, 1-point lanes, lanes turning in y and duplicate lanes."""
    h, w = f.image_size
    keys: set[bytes] = set()
    for lane in f.lanes:
        if len(lane) == 0:
            continue
        x, y = lane[:, 0], lane[:, 1]
        sides = {"left": bool((x < 0).any()), "right": bool((x > w - 1).any()),
                 "above": bool((y < 0).any()), "below": bool((y > h - 1).any())}
        for side, hit in sides.items():
            if hit:
                outside[side] += 1
        if any(sides.values()):
            outside["any"] += 1
            examples.setdefault("outside", f.image_path)
        if len(lane) == 1:
            counts["single"] += 1
            examples.setdefault("single", f.image_path)
        dy = np.diff(y)
        if (dy > 0).any() and (dy < 0).any():
            counts["turning"] += 1
            examples.setdefault("turning", f.image_path)
        canon = lane if (y[0], x[0]) <= (y[-1], x[-1]) else lane[::-1]  # the same lane drawn either way
        key = np.ascontiguousarray(canon).tobytes()
        if key in keys:
            counts["dup_lanes"] += 1
            examples.setdefault("duplicate", f.image_path)
        keys.add(key)
