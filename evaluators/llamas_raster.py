"""Lane masks of the LLAMAS lane F1, exactly as the official ``draw_lane`` draws them.

The official ``culane_metric/evaluate.py`` draws every lane with ``cv2.line(img, p_i, p_i+1, 1, thickness=30)``
segment by segment on a 717 x 1276 ``uint8`` image (after ``astype(np.int32)``) and counts pixels.  Here a lane is
drawn once with ``cv2.polylines``: the same OpenCV ``ThickLine`` calls (a quadrilateral and round caps per segment;
every vertex gets its cap), so the union of pixels is the same.  The canvas is cropped to the lane's bounding box
plus the line's reach: that only removes rows and columns nothing is drawn in, and every edge a primitive is
clipped at is an edge of the image too, so the pixels are those of the full image (lanes with coordinates beyond
2**24 are drawn on the full image).  ``tests/test_evaluator_llamas.py`` compares the IoU with the original's
full-image drawing on random lanes, far outside the image and beyond the int32 range included.

Two alternatives were measured and dropped: drawing each segment's stadium from cached templates and taking per-row
interval unions (exact, but slower than OpenCV in numpy), and full-image boolean masks (the original's way).
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["BitmapMask", "intersection_area"]

IMAGE_HEIGHT, IMAGE_WIDTH = 717, 1276
_FAR = 1 << 24


class BitmapMask:
    """A lane drawn with thickness ``thickness`` on a canvas cropped to its bounding box (origin ``y0, x0``).

    ``pts`` are int32 ``(x, y)`` points (already truncated), ``size`` the image ``(H, W)`` (LLAMAS: 717 x 1276;
    the LaneATT CULane scorer passes its own); ``area`` is the number of pixels drawn.
    """

    __slots__ = ("area", "bits", "x0", "x1", "y0", "y1")

    def __init__(self, pts: np.ndarray, thickness: int, size: tuple[int, int] = (IMAGE_HEIGHT, IMAGE_WIDTH)) -> None:
        h, w = size
        margin = thickness // 2 + 3
        p64 = pts.astype(np.int64)
        if len(pts) and np.abs(p64).max() > _FAR:  # huge coordinates: the whole image, exactly as the original
            x0, y0, x1, y1 = 0, 0, w, h
        elif len(pts):
            x0 = int(max(p64[:, 0].min() - margin, 0))
            y0 = int(max(p64[:, 1].min() - margin, 0))
            x1 = int(min(p64[:, 0].max() + margin + 1, w))
            y1 = int(min(p64[:, 1].max() + margin + 1, h))
        else:
            x0 = y0 = x1 = y1 = 0
        self.x0, self.y0, self.x1, self.y1 = x0, y0, x1, y1
        if x1 <= x0 or y1 <= y0 or len(pts) < 2:  # a single point: draw_lane draws no segment
            self.bits = np.zeros((0, 0), dtype=np.uint8)
            self.area = 0
            return
        canvas = np.zeros((y1 - y0, x1 - x0), dtype=np.uint8)
        local = pts if (x0 == 0 and y0 == 0) else np.ascontiguousarray((p64 - (x0, y0)).astype(np.int32))
        cv2.polylines(canvas, [local.reshape(-1, 1, 2)], False, 1, thickness=thickness)
        self.bits = canvas
        self.area = int(cv2.countNonZero(canvas))

    def intersection(self, other: BitmapMask) -> int:
        """Pixels set in both masks (counted where their boxes overlap)."""
        if not self.area or not other.area:
            return 0
        y0, y1 = max(self.y0, other.y0), min(self.y1, other.y1)
        x0, x1 = max(self.x0, other.x0), min(self.x1, other.x1)
        if y1 <= y0 or x1 <= x0:
            return 0
        sa = self.bits[y0 - self.y0:y1 - self.y0, x0 - self.x0:x1 - self.x0]
        sb = other.bits[y0 - other.y0:y1 - other.y0, x0 - other.x0:x1 - other.x0]
        return int(cv2.countNonZero(cv2.bitwise_and(sa, sb)))


def intersection_area(a: BitmapMask, b: BitmapMask) -> int:
    """Pixels in both masks (counted where their boxes overlap): ``a.intersection(b)``."""
    return a.intersection(b)
