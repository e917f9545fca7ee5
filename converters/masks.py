"""Lane masks (a folder of PNGs) -> :class:`~lanebench.frame.Frame`: one point per row and lane instance.

Two kinds of mask are read:

* ``instances="values"`` (default) -- an **instance mask**: each lane is drawn with its own value (1, 2, ...; 0
  is background, 255 is the "ignore" value of segmentation datasets and is not a lane), like CULane's
  ``laneseg_label_w16``.  Lanes are ordered by value; each lane's ``value`` is kept in its attributes;
* ``instances="connected"`` -- a **binary mask** (any non-zero value but 255 is lane): each 8-connected component
  is a lane, ordered left to right by the mean x of its lowest row; ``component`` (1, 2, ...) is kept.  Lanes that
  touch or cross become one component (one lane): draw such data as an instance mask instead.

A lane becomes **one point per image row** that holds pixels of it: ``(x, y)`` with ``x`` the mean column of that
instance's pixels in row ``y`` (the row centre), top to bottom.  Where a lane is covered by another (overlapping
instances: the later one drawn wins the pixels) its rows simply have fewer pixels, or none: the lane keeps the rows
it still owns.  A row where the instance has several separate runs of pixels (a merged component, a lane that turns
back) still gets one point, the centre of all its pixels; the number of such rows is kept in the lane attribute
``multi_run_rows`` so that such lanes can be found.

Options (``lanebench convert masks --instances ... --min-rows N --smooth K``):

* ``min_rows`` (default :data:`MIN_ROWS` = 10): an instance that covers fewer rows is noise, not a lane; it is not
  a lane of the frame and is counted in ``attrs["dropped"]`` (``lanebench info`` prints it);
* ``smooth`` (default 1 = none): x is replaced by its moving average over ``smooth`` consecutive points of the lane
  (an odd window, shortened symmetrically at the lane's ends), which removes the staircase of thin or aliased
  masks.  Rows are never moved.

Paths: ``--root`` is the dataset root (image paths are relative to it); the masks are the ``*.png`` below
``ROOT/<mask_dir>`` (``--mask-dir``; default the root itself) and mask ``<mask_dir>/a/b.png`` belongs to image
``a/b<image_suffix>`` (default ``.jpg``), so CULane's masks read with ``--root CULANE --mask-dir
laneseg_label_w16``.  ``split=NAME`` reads the masks below ``<mask_dir>/NAME`` and gives their frames that split;
``list_path`` names a text file of mask paths (one per line, relative to the mask folder) to read instead.
The image size is the mask's (any size).  A file that is not a readable single-channel 8-bit (or 16-bit) PNG
raises :class:`~lanebench.errors.LaneFormatError` naming it.

Examples
--------
>>> m = np.zeros((6, 8), np.uint8); m[1:5, 2:4] = 1; m[0:6, 6] = 2
>>> lanes, attrs, dropped = mask_to_lanes(m, min_rows=2)
>>> lanes[0].tolist(), [a["value"] for a in attrs], dropped
([[2.5, 1.0], [2.5, 2.0], [2.5, 3.0], [2.5, 4.0]], [1, 2], {})
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from lanebench.errors import LaneFormatError, OnError, SkipLog, handle
from lanebench.frame import Frame
from lanebench.textio import iter_lines

__all__ = ["DATASET", "INSTANCE_MODES", "MIN_ROWS", "READ_OPTIONS", "SPLITS", "VERSION", "mask_to_lanes",
           "read_dataset", "read_mask", "row_centres", "smooth_x"]

DATASET = "masks"
#: Bumped whenever the frames this converter produces change.
VERSION = "1"
#: ``split=`` reads a sub-folder of that name (any name is accepted).
SPLITS: tuple[str, ...] = ("train", "val", "test")
#: ``lanebench convert`` without ``--split`` or ``--list`` reads everything.
SPLIT_OPTIONAL = True
#: How instances are told apart.
INSTANCE_MODES: tuple[str, ...] = ("values", "connected")
#: Default minimum number of rows of a lane.
MIN_ROWS = 10
#: The ``lanebench convert`` options this reader takes (argparse ``dest`` names).
READ_OPTIONS: tuple[str, ...] = ("mask_dir", "instances", "min_rows", "smooth", "image_suffix")
IGNORE = 255
REASON_SHORT = "mask instance under min_rows rows"


def row_centres(labels: np.ndarray, n_labels: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per ``(instance, row)``: the mean column of the instance's pixels in that row, and its number of runs.

    Parameters
    ----------
    labels:
        ndarray of shape (H, W), int: 0 = background, 1..n_labels = instances.
    n_labels:
        The largest instance id.

    Returns
    -------
    inst, row, x, runs : ndarray of shape (K,)
        One entry per (instance, row) that holds pixels, sorted by instance then row.

    >>> lab = np.array([[0, 1, 1, 0], [1, 0, 1, 0], [0, 0, 0, 2]])
    >>> [a.tolist() for a in row_centres(lab, 2)]
    [[1, 1, 2], [0, 1, 2], [1.5, 1.0, 3.0], [1, 2, 1]]
    """
    lab = np.asarray(labels)
    h, w = lab.shape
    ys, xs = np.nonzero(lab)
    ids = lab[ys, xs].astype(np.int64)
    key = ids * h + ys
    size = (n_labels + 1) * h
    count = np.bincount(key, minlength=size)
    sums = np.bincount(key, weights=xs.astype(np.float64), minlength=size)
    # a run starts where a pixel's left neighbour holds another value
    left = np.zeros_like(lab)
    left[:, 1:] = lab[:, :-1]
    start = (lab != 0) & (lab != left)
    sy, sx = np.nonzero(start)
    runs = np.bincount(lab[sy, sx].astype(np.int64) * h + sy, minlength=size)
    occupied = np.flatnonzero(count)
    return occupied // h, occupied % h, sums[occupied] / count[occupied], runs[occupied]


def smooth_x(x: np.ndarray, window: int) -> np.ndarray:
    """Moving average of ``x`` over ``window`` (odd) consecutive values, the window shortened at the ends.

    >>> smooth_x(np.array([0.0, 0.0, 3.0, 0.0, 0.0]), 3).tolist()
    [0.0, 1.0, 1.0, 1.0, 0.0]
    """
    if window < 1 or window % 2 == 0:
        raise ValueError(f"smooth must be an odd positive integer, got {window}")
    n = x.size
    if window == 1 or n < 3:
        return x.astype(np.float64)
    half = np.minimum(window // 2, np.minimum(np.arange(n), np.arange(n)[::-1]))
    c = np.concatenate([[0.0], np.cumsum(x, dtype=np.float64)])
    i = np.arange(n)
    return (c[i + half + 1] - c[i - half]) / (2 * half + 1)


def _connected(mask: np.ndarray) -> tuple[np.ndarray, int]:
    import cv2

    binary = ((mask != 0) & (mask != IGNORE)).astype(np.uint8)
    n, lab = cv2.connectedComponents(binary, connectivity=8)
    return lab, n - 1


def mask_to_lanes(mask: np.ndarray, *, instances: str = "values", min_rows: int = MIN_ROWS,
                  smooth: int = 1) -> tuple[list[np.ndarray], list[dict[str, Any]], dict[str, int]]:
    """The lanes of one mask (pure): points, lane attributes and ``{reason: count}`` of instances left out.

    Parameters
    ----------
    mask:
        ndarray of shape (H, W), integer.
    instances:
        ``"values"`` (instance mask) or ``"connected"`` (binary mask, 8-connected components).
    min_rows:
        Instances covering fewer rows are left out (counted).
    smooth:
        Odd moving-average window over each lane's x (1 = none).
    """
    if instances not in INSTANCE_MODES:
        raise ValueError(f"instances must be one of {', '.join(INSTANCE_MODES)}, not {instances!r}")
    if min_rows < 1:
        raise ValueError(f"min_rows must be a positive integer, got {min_rows}")
    smooth_x(np.zeros(1), smooth)  # validates the window
    m = np.asarray(mask)
    if instances == "values":
        values = np.unique(m)
        values = values[(values != 0) & (values != IGNORE)]
        lut = np.zeros(int(m.max()) + 1 if m.size else 1, dtype=np.int64)
        lut[values] = np.arange(1, values.size + 1)
        lab = lut[m]
        n = int(values.size)
        names = [{"value": int(v)} for v in values]
    else:
        lab, n = _connected(m)
        names = [{"component": k} for k in range(1, n + 1)]
    inst, row, x, runs = row_centres(lab, n)
    bounds = np.searchsorted(inst, np.arange(1, n + 2))
    lanes, attrs = [], []
    dropped = 0
    order = list(range(n))
    if instances == "connected" and n:
        # left to right by the mean x of each component's lowest row (every component has pixels)
        order = np.argsort(x[bounds[1:] - 1], kind="stable").tolist()
    for k in order:
        lo, hi = bounds[k], bounds[k + 1]
        if hi - lo < min_rows:
            dropped += 1
            continue
        xs = smooth_x(x[lo:hi], smooth)
        lanes.append(np.column_stack((xs, row[lo:hi].astype(np.float64))))
        a = dict(names[k])
        if instances == "connected":
            a["component"] = len(lanes)
        multi = int((runs[lo:hi] > 1).sum())
        if multi:
            a["multi_run_rows"] = multi
        attrs.append(a)
    return lanes, attrs, ({REASON_SHORT: dropped} if dropped else {})


_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def png_damage(data: bytes) -> str | None:
    """Why ``data`` (a file that starts with the PNG signature) is not a whole PNG, or None: a chunk that runs
    past the end, a chunk whose CRC does not match, no ``IEND``.  Checked before decoding, so that libpng never
    sees a damaged file (it prints its own ``libpng error: ...`` lines to stderr before failing).

    >>> png_damage(_PNG_SIGNATURE + bytes(4))
    'truncated in a chunk header at byte 8'
    """
    import struct
    import zlib

    pos, n = len(_PNG_SIGNATURE), len(data)
    while True:
        if pos + 8 > n:
            return f"truncated in a chunk header at byte {pos}"
        length, kind = struct.unpack(">I4s", data[pos:pos + 8])
        end = pos + 8 + length + 4
        if end > n:
            return f"truncated in chunk {kind!r} at byte {pos}"
        crc = struct.unpack(">I", data[end - 4:end])[0]
        if zlib.crc32(data[pos + 4:end - 4]) != crc:
            return f"chunk {kind!r} at byte {pos} is damaged (CRC mismatch)"
        if kind == b"IEND":
            return None
        pos = end


def read_mask(path: str | os.PathLike[str]) -> np.ndarray:
    """A mask PNG as a 2-d integer array (LaneFormatError naming the file if it is not one)."""
    import cv2

    data = np.fromfile(str(path), dtype=np.uint8)
    raw = data.tobytes()
    if raw.startswith(_PNG_SIGNATURE):
        damage = png_damage(raw)
        if damage is not None:
            raise LaneFormatError(str(path), None, f"not a readable PNG image: {damage}", kind="unreadable mask")
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if img is None:
        raise LaneFormatError(str(path), None, "not a readable PNG image", kind="unreadable mask")
    if img.ndim == 3:
        if img.shape[2] in (3, 4) and np.array_equal(img[..., 0], img[..., 1]) \
                and np.array_equal(img[..., 0], img[..., 2]):
            return img[..., 0]  # a grey image saved as RGB
        raise LaneFormatError(str(path), None, f"a colour image ({img.shape[2]} channels): a lane mask has one "
                                               "channel (one value per lane)", kind="colour mask")
    if img.dtype not in (np.uint8, np.uint16):
        raise LaneFormatError(str(path), None, f"pixel type {img.dtype}: expected 8- or 16-bit values")
    return img


def read_dataset(
    root: str | os.PathLike[str],
    *,
    list_path: str | os.PathLike[str] | None = None,
    split: str | None = None,
    on_error: OnError = "raise",
    log: SkipLog | None = None,
    mask_dir: str | os.PathLike[str] | None = None,
    instances: str = "values",
    min_rows: int = MIN_ROWS,
    smooth: int = 1,
    image_suffix: str = ".jpg",
) -> Iterator[Frame]:
    """Stream one frame per ``*.png`` below the mask folder (sorted by path); see the module docstring.

    Parameters
    ----------
    root:
        Dataset root; image paths are relative to it.
    list_path:
        A text file naming one mask per line (relative to the mask folder; relative ``list_path`` from ``root``).
    mask_dir:
        The mask folder, relative to ``root`` (default: ``root``).
    split:
        Read ``<mask folder>/<split>`` only and tag its frames with that split.
    instances, min_rows, smooth:
        See :func:`mask_to_lanes`.
    image_suffix:
        The image file suffix that replaces ``.png`` (``.jpg`` by default; ``.png`` when images are PNGs).
    """
    if instances not in INSTANCE_MODES:
        raise ValueError(f"instances must be one of {', '.join(INSTANCE_MODES)}, not {instances!r}")
    if not image_suffix.startswith("."):
        raise ValueError(f"image_suffix must start with '.', got {image_suffix!r}")
    root = Path(root)
    folder = root if mask_dir is None else root / mask_dir
    if not folder.is_dir():
        raise NotADirectoryError(f"mask folder {folder} is not a folder (give the folder of PNG masks)")
    base = folder
    if list_path is not None and split is not None:
        raise ValueError("give list_path or split, not both")
    if list_path is not None:
        lp = Path(list_path) if Path(list_path).is_absolute() else root / list_path
        items = [(folder / line.strip(), (str(lp), i)) for i, line in iter_lines(lp) if line.strip()]
    else:
        if split is not None:
            folder = folder / split
            if not folder.is_dir():
                raise FileNotFoundError(f"no folder {folder} for split {split!r}")
        items = [(p, None) for p in sorted(p for p in folder.rglob("*.png") if p.is_file())]
    for path, listed in items:
        try:
            if listed is not None and not path.is_file():
                raise LaneFormatError(listed[0], listed[1], f"mask {path} not found", kind="mask not found")
            mask = read_mask(path)
            lanes, attrs, dropped = mask_to_lanes(mask, instances=instances, min_rows=min_rows, smooth=smooth)
            rel = path.relative_to(base).with_suffix(image_suffix).as_posix()
            fattrs: dict[str, Any] = {"mask_path": path.relative_to(root).as_posix() if path.is_relative_to(root)
                                      else path.as_posix()}
            if split is not None:
                fattrs["split"] = split
            if dropped:
                fattrs["dropped"] = dropped
            yield Frame(rel, tuple(int(v) for v in mask.shape), lanes, attrs, fattrs)
        except LaneFormatError as exc:
            handle(exc, on_error, log)
