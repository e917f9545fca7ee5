"""One validation of the options the commands share, and the resource bounds they enforce.

Every ``lanebench evaluate BENCHMARK`` (and ``lanebench show lanes``) passes its parsed arguments through
:func:`check_shared_options` before anything is read, so the same option means the same thing and is refused the
same way whatever the benchmark: ``--iou`` thresholds in (0, 1], ``--workers`` >= 1, a lane ``--width`` of at least
1 pixel and at most the canvas's longer side, a canvas ``--size`` of at most :data:`MAX_CANVAS_SIDE` pixels a side,
and finite numbers everywhere.  A refused value is a ``ValueError`` whose message names the option, which the CLI
prints as one line.

Why these bounds (README, "Resource bounds"): the official CULane raster draws a lane with a disc of the lane width,
so its memory grows with the square of the width (``--width 100000`` asked for 37 GiB); a width beyond the
canvas's longer side covers the whole canvas anyway.  An IoU threshold above 1 can never be exceeded (no true
positive at all) and one <= 0 counts every touching pair.

Standard library only.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from typing import Any

__all__ = ["MAX_CANVAS_SIDE", "MAX_IOU_THRESHOLDS", "MAX_LANE_WIDTH", "check_iou_thresholds", "check_shared_options",
           "check_workers", "max_workers", "parse_size"]

#: Longest canvas side ``--size`` accepts (pixels).
MAX_CANVAS_SIDE = 65_536
#: Most IoU thresholds one run scores (``0.5:0.95:0.05`` is 10).
MAX_IOU_THRESHOLDS = 1_000
#: Widest ``--width`` where the canvas size is not an option (LLAMAS: 1276 x 717): the longest side of any
#: benchmark's images here (CurveLanes 2560 x 1440) rounded up.
MAX_LANE_WIDTH = 4_096


def max_workers() -> int:
    """The most worker processes an option may ask for: 4 per CPU core, and at least 64."""
    return max(64, 4 * (os.cpu_count() or 1))


def _number(text: str, option: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{option}: {text!r} is not a number") from None
    if not math.isfinite(value):
        raise ValueError(f"{option}: {text!r} is not a finite number")
    return value


def check_iou_thresholds(value: Any, *, option: str = "--iou") -> tuple[float, ...]:
    """The thresholds of an ``--iou`` value (``0.5``, ``0.5,0.75``, ``0.5:0.95:0.05`` or a list of such), each in
    (0, 1].

    >>> check_iou_thresholds("0.5:0.95:0.05")[-1], check_iou_thresholds(["0.3", "0.5"])
    (0.95, (0.3, 0.5))
    >>> check_iou_thresholds("1.5")
    Traceback (most recent call last):
    ...
    ValueError: --iou 1.5: an IoU threshold must be in (0, 1]
    """
    items = [value] if isinstance(value, (str, int, float)) else list(value)
    out: list[float] = []
    for item in items:
        for part in str(item).split(","):
            part = part.strip()
            if not part:
                raise ValueError(f"{option}: empty IoU threshold in {str(item)!r}")
            if ":" in part:
                bits = part.split(":")
                if len(bits) != 3:
                    raise ValueError(f"{option}: an IoU range is start:stop:step, got {part!r}")
                start, stop, step = (_number(b, option) for b in bits)
                if step <= 0:
                    raise ValueError(f"{option} {part}: the step of an IoU range must be positive")
                count = math.floor((stop - start) / step + 1e-9) + 1
                if count > MAX_IOU_THRESHOLDS:
                    raise ValueError(f"{option} {part}: {count} thresholds, at most {MAX_IOU_THRESHOLDS}")
                values = [start + k * step for k in range(max(count, 0))]
                bad = [v for v in (start, stop) if not 0 < v <= 1]
            else:
                values = [_number(part, option)]
                bad = [v for v in values if not 0 < v <= 1]
            if bad:
                raise ValueError(f"{option} {part}: an IoU threshold must be in (0, 1]")
            out.extend(values)
    if len(out) > MAX_IOU_THRESHOLDS:
        raise ValueError(f"{option}: {len(out)} thresholds, at most {MAX_IOU_THRESHOLDS}")
    return tuple(out)


def check_workers(value: Any, *, option: str = "--workers") -> int:
    """A worker count: an integer from 1 to :func:`max_workers`.

    >>> check_workers(2)
    2
    >>> check_workers(0)
    Traceback (most recent call last):
    ...
    ValueError: --workers 0: must be at least 1
    """
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"{option} {value!r}: must be a whole number")
    if value < 1:
        raise ValueError(f"{option} {value}: must be at least 1")
    if value > max_workers():
        raise ValueError(f"{option} {value}: at most {max_workers()} on this machine "
                         f"({os.cpu_count() or 1} CPU cores)")
    return value


def parse_size(text: str, *, option: str = "--size") -> tuple[int, int]:
    """``WxH`` -> ``(W, H)``, each side from 1 to :data:`MAX_CANVAS_SIDE`.

    >>> parse_size("1640x590")
    (1640, 590)
    """
    parts = str(text).lower().split("x")
    try:
        w, h = (int(p) for p in parts)
    except ValueError:
        raise ValueError(f"{option} {text!r}: expected WIDTHxHEIGHT, e.g. 1640x590") from None
    if not (1 <= w <= MAX_CANVAS_SIDE and 1 <= h <= MAX_CANVAS_SIDE):
        raise ValueError(f"{option} {text}: each side must be from 1 to {MAX_CANVAS_SIDE} pixels")
    return w, h


def _check_width(width: Any, size: tuple[int, int] | None) -> None:
    if isinstance(width, bool) or not isinstance(width, int):
        raise ValueError(f"--width {width!r}: must be a whole number of pixels")
    if width < 1:
        raise ValueError(f"--width {width}: must be at least 1 pixel")
    longest = max(size) if size is not None else MAX_LANE_WIDTH
    if width > longest:
        where = f"the canvas's longer side ({longest} px)" if size is not None else f"{longest} px"
        raise ValueError(f"--width {width}: at most {where}; a wider lane covers the whole canvas, and the raster's "
                         "memory grows with the square of the width")


def check_shared_options(args: Any, *, default_size: Sequence[int] | None = None) -> None:
    """Validate the shared options present on ``args`` (an ``argparse.Namespace``); ``None`` means not given.

    ``--iou``, ``--workers``, ``--size``, ``--width`` (against ``--size``, or ``default_size`` ``(W, H)``), and
    ``--max-run-time`` (finite, >= 0).  Raises ``ValueError`` naming the option.
    """
    iou = getattr(args, "iou", None)
    if iou is not None:
        check_iou_thresholds(iou)
    workers = getattr(args, "workers", None)
    if workers is not None:
        check_workers(workers)
    size_text = getattr(args, "size", None)
    size = parse_size(size_text) if isinstance(size_text, str) else (tuple(default_size) if default_size else None)
    width = getattr(args, "width", None)
    if width is not None:
        _check_width(width, size)  # type: ignore[arg-type]
    run_time = getattr(args, "max_run_time", None)
    if run_time is not None and not (isinstance(run_time, (int, float)) and math.isfinite(run_time)
                                     and run_time >= 0):
        raise ValueError(f"--max-run-time {run_time}: must be a finite number of milliseconds >= 0")
