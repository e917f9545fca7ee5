"""Pictures for looking rather than reading: lanes coloured by match, LaneAF's affinity fields, the worst frames.

* :func:`draw_lanes` draws one image's ground truth and predicted lanes coloured by how the evaluator matched
  them (:data:`COLOURS`): a true-positive prediction green, a false-positive prediction red, a missed ground-truth
  lane (false negative) blue, a matched ground-truth lane as a light band under its prediction; a legend and
  a caption with the image's counts.  The matches (:class:`lanebench.matches.FrameMatches`) come from the
  evaluator's ``show_matches`` hook, built from its per-frame rows (what ``lanebench evaluate --per-frame``
  writes).  Drawn with OpenCV, so it needs no plotting library.
* :func:`lanebench.matches.worst_frames` and :func:`grid` make a contact sheet of the lowest-scoring images.
* :func:`fields_picture` shows predicted (or target) HAF and VAF as in Fig. 5 of the LaneAF paper: the foreground
  pixels coloured by the lane instance the decoder gives them, and the field as arrows (HAF: towards the lane's
  centre in its row; VAF: towards the lane's pixels in the row above).  It needs matplotlib (the ``plot`` extra:
  ``pip install 'lanebench[plot]'``), imported inside the function; :class:`MissingPlotDependency` says so when
  it is missing.

Images are ``uint8`` arrays: BGR for the OpenCV functions (as ``cv2.imread`` gives them), RGB where noted.
:func:`write_png` writes either.  Nothing here imports torch.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from lanebench.matches import FrameMatches

__all__ = [
    "COLOURS",
    "FieldsPicture",
    "MissingPlotDependency",
    "blank_image",
    "draw_lanes",
    "draw_tile",
    "fields_picture",
    "grid",
    "instance_colours",
    "lane_palette",
    "write_png",
    "zoom_window",
]

#: BGR colours of the lane overlay.
COLOURS: Mapping[str, tuple[int, int, int]] = {
    "tp": (40, 200, 40),  # prediction matched to a ground-truth lane: green
    "fp": (40, 40, 235),  # prediction matched to nothing: red
    "fn": (255, 150, 0),  # ground-truth lane no prediction matched: blue
    "gt": (255, 255, 255),  # ground-truth lane that was matched: a light band under its prediction
}
_LEGEND = (("tp", "TP prediction"), ("fp", "FP prediction"), ("fn", "FN ground truth"),
           ("gt", "matched ground truth"))


class MissingPlotDependency(ImportError):
    """A picture needs matplotlib, which is not installed (``pip install 'lanebench[plot]'``)."""


# ---------------------------------------------------------------------------------------------------------------
# the lane overlay (OpenCV)
# ---------------------------------------------------------------------------------------------------------------


def _check_image(image: Any, name: str = "image") -> np.ndarray:
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        got = f"{getattr(image, 'dtype', type(image).__name__)} {getattr(image, 'shape', '')}"
        raise ValueError(f"{name}: expected a uint8 array of shape (H, W, 3), got {got}")
    return image


def _polyline(img: np.ndarray, lane: np.ndarray, colour: tuple[int, int, int], thickness: int) -> None:
    if len(lane) == 0:
        return
    pts = np.round(lane * 16).astype(np.int32).reshape(-1, 1, 2)  # 4 fractional bits: sub-pixel placement
    if len(lane) == 1:
        cv2.circle(img, tuple(int(v) for v in pts[0, 0]), thickness * 16, colour, -1, cv2.LINE_AA, shift=4)
        return
    cv2.polylines(img, [pts], False, colour, thickness, cv2.LINE_AA, shift=4)


def _text_box(img: np.ndarray, lines: Sequence[tuple[str, tuple[int, int, int] | None]], origin: tuple[int, int],
              scale: float) -> tuple[int, int]:
    """Lines of text (each with an optional colour swatch) on a translucent dark box; returns the box size."""
    font = cv2.FONT_HERSHEY_SIMPLEX
    th = max(1, int(round(scale * 2)))
    sizes = [cv2.getTextSize(text, font, scale, th) for text, _ in lines]
    line_h = max(s[0][1] + s[1] for s in sizes) + int(8 * scale)
    swatch = int(28 * scale) if any(c is not None for _, c in lines) else 0
    pad = int(8 * scale) + 2
    w = pad * 2 + swatch + max(s[0][0] for s in sizes)
    h = pad * 2 + line_h * len(lines)
    x0, y0 = origin
    x1, y1 = min(img.shape[1], x0 + w), min(img.shape[0], y0 + h)
    if x1 > x0 and y1 > y0:
        roi = img[y0:y1, x0:x1]
        roi[:] = (roi.astype(np.uint16) * 2 // 7).astype(np.uint8)  # darken to ~30 %
    for k, ((text, colour), ((_, th_text), _)) in enumerate(zip(lines, sizes, strict=True)):
        base = y0 + pad + line_h * k + th_text + int(3 * scale)
        if colour is not None:
            yc = base - th_text // 2
            cv2.line(img, (x0 + pad, yc), (x0 + pad + swatch - int(6 * scale), yc), colour, max(2, th * 2),
                     cv2.LINE_AA)
        cv2.putText(img, text, (x0 + pad + swatch, base), font, scale, (255, 255, 255), th, cv2.LINE_AA)
    return w, h


def draw_lanes(image: np.ndarray, matches: FrameMatches, *, thickness: int | None = None, legend: bool = True,
               caption: bool = True) -> np.ndarray:
    """The image with its lanes drawn and coloured by match (:data:`COLOURS`); a new array, same size.

    Parameters
    ----------
    image:
        ndarray of shape (H, W, 3), uint8, BGR: the original image the lanes' coordinates refer to.
    matches:
        The image's lanes and matches (:func:`culane_matches`, ...).
    thickness:
        Line width in pixels of the predicted and missed lanes (default ``W / 320``, at least 2); matched ground
        truth is a band three times as wide, blended at 45 %.
    legend, caption:
        Draw the colour legend (top left) and the caption line with the counts (top right, or under the legend
        when the image is too narrow for both).

    Returns
    -------
    ndarray of shape (H, W, 3), uint8, BGR

    Examples
    --------
    >>> m = FrameMatches("a.jpg", [[(10, 90), (12, 10)]], [[(60, 90), (62, 10)]], (False,), (False,), fp=1, fn=1)
    >>> out = draw_lanes(np.zeros((100, 100, 3), np.uint8), m, legend=False, caption=False)
    >>> out[50, 11].tolist() == list(COLOURS["fn"]), out[50, 61].tolist() == list(COLOURS["fp"])
    (True, True)
    """
    img = _check_image(image).copy()
    h, w = img.shape[:2]
    t = thickness if thickness is not None else max(2, int(round(w / 320)))
    halo = img.copy()
    for lane, hit in zip(matches.gt_lanes, matches.gt_matched, strict=True):
        if hit:  # a light band under its prediction: where the two differ, the band shows beside the green
            _polyline(halo, lane, COLOURS["gt"], 3 * t)
    cv2.addWeighted(halo, 0.45, img, 0.55, 0, dst=img)
    for lane, hit in zip(matches.gt_lanes, matches.gt_matched, strict=True):
        if not hit:
            _polyline(img, lane, COLOURS["fn"], t)
    for lane, hit in zip(matches.pred_lanes, matches.pred_matched, strict=True):
        _polyline(img, lane, COLOURS["tp" if hit else "fp"], t)
    scale = max(0.35, min(1.0, w / 2300))
    legend_w, legend_h = _text_box(img, [(label, COLOURS[key]) for key, label in _LEGEND], (0, 0), scale) \
        if legend else (0, 0)
    if caption:
        text = matches.caption()
        font_w = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, max(1, int(round(scale * 2))))[0][0]
        box_w = font_w + 2 * (int(8 * scale) + 2)
        x = max(0, w - box_w)
        _text_box(img, [(text, None)], (x, 0 if x >= legend_w else legend_h), scale)
    return img


def draw_tile(image: np.ndarray, matches: FrameMatches, width: int, *, legend: bool = False) -> np.ndarray:
    """:func:`draw_lanes` on the image scaled to ``width`` pixels (aspect kept), with text at that size: a tile
    for :func:`grid`."""
    img = _check_image(image)
    factor = width / img.shape[1]
    small = cv2.resize(img, (width, max(1, int(round(img.shape[0] * factor)))), interpolation=cv2.INTER_AREA)
    return draw_lanes(small, matches.scaled(factor), legend=legend)


def blank_image(size: tuple[int, int], text: str = "image not found") -> np.ndarray:
    """A dark grey BGR canvas of ``size = (H, W)`` with ``text`` in the middle (for a missing image)."""
    h, w = size
    img = np.full((h, w, 3), 48, np.uint8)
    scale = max(0.5, w / 1200)
    (tw, tht), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 2)
    cv2.putText(img, text, ((w - tw) // 2, (h + tht) // 2), cv2.FONT_HERSHEY_SIMPLEX, scale, (160, 160, 160), 2,
                cv2.LINE_AA)
    return img


def grid(images: Sequence[np.ndarray], *, cols: int = 3, tile_width: int = 820, gap: int = 4,
         titles: Sequence[str] | None = None) -> np.ndarray:
    """Images side by side in rows of ``cols``, each scaled to ``tile_width`` (aspect kept), on black.

    ``titles`` (optional) are written on a strip above each tile.  Returns a BGR uint8 array.

    >>> g = grid([np.zeros((50, 100, 3), np.uint8)] * 4, cols=3, tile_width=100, gap=2)
    >>> g.shape
    (102, 304, 3)
    """
    if not images:
        raise ValueError("grid: no images")
    if cols < 1 or tile_width < 1:
        raise ValueError("grid: cols and tile_width must be positive")
    tiles = []
    for k, im in enumerate(images):
        im = _check_image(im, f"images[{k}]")
        th = max(1, int(round(im.shape[0] * tile_width / im.shape[1])))
        tile = cv2.resize(im, (tile_width, th), interpolation=cv2.INTER_AREA)
        if titles is not None:
            strip = np.zeros((26, tile_width, 3), np.uint8)
            cv2.putText(strip, titles[k], (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
            tile = np.vstack([strip, tile])
        tiles.append(tile)
    cols = min(cols, len(tiles))
    rows = math.ceil(len(tiles) / cols)
    tile_h = max(t.shape[0] for t in tiles)
    out = np.zeros((rows * tile_h + (rows - 1) * gap, cols * tile_width + (cols - 1) * gap, 3), np.uint8)
    for k, tile in enumerate(tiles):
        r, c = divmod(k, cols)
        y, x = r * (tile_h + gap), c * (tile_width + gap)
        out[y:y + tile.shape[0], x:x + tile_width] = tile
    return out


def write_png(path: str | os.PathLike[str], image: np.ndarray, *, rgb: bool = False) -> str:
    """Write ``image`` (BGR, or RGB with ``rgb=True``) as a PNG, creating the folder; returns the path."""
    img = _check_image(image)
    path = os.fspath(path)
    folder = os.path.dirname(path)
    if folder:
        os.makedirs(folder, exist_ok=True)
    ok, buf = cv2.imencode(".png", img[..., ::-1] if rgb else img)
    if not ok:
        raise OSError(f"could not encode {path} as PNG")
    from lanebench.outputs import write_bytes  # atomic, never through a link, 'disk full' named

    write_bytes(path, buf.tobytes())
    return path


# ---------------------------------------------------------------------------------------------------------------
# affinity fields (matplotlib)
# ---------------------------------------------------------------------------------------------------------------


def instance_colours(n: int) -> np.ndarray:
    """``n`` distinct RGB colours (uint8, shape ``(n, 3)``) for lane instances 1..n, bright on dark roads.

    >>> instance_colours(3).shape, bool((instance_colours(12)[0] != instance_colours(12)[10]).any())
    ((3, 3), True)
    """
    base = np.array([[255, 215, 0], [0, 200, 255], [255, 80, 200], [80, 255, 80], [255, 130, 40],
                     [150, 120, 255], [0, 255, 190], [255, 60, 60], [200, 255, 0], [120, 200, 255]], np.uint8)
    if n <= len(base):
        return base[:n].copy()
    hues = (np.arange(n - len(base)) * 0.618034 % 1.0 * 180).astype(np.uint8)
    hsv = np.stack([hues, np.full_like(hues, 200), np.full_like(hues, 255)], axis=1)[None]
    extra = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0]
    return np.concatenate([base, extra])


def lane_palette(ids: np.ndarray) -> np.ndarray:
    """RGB colours (uint8, shape ``(ids.max() + 1, 3)``, row 0 black) for the lanes of an instance map, chosen by
    *where* each lane is, not by its id: the hue follows the mean x of the lane's lowest 3 rows across the width.

    Decoders number lanes in the order they meet them, so the predicted and the target map of one image give the
    same lane different ids; coloured by position, it has one colour in both pictures.

    >>> a = np.zeros((4, 10), np.intp); a[:, 1], a[:, 8] = 1, 2
    >>> b = np.where(a == 1, 2, np.where(a == 2, 1, 0))  # the same two lanes, ids swapped
    >>> bool((lane_palette(a)[a] == lane_palette(b)[b]).all()), lane_palette(a).shape
    (True, (3, 3))
    """
    ids = np.asarray(ids)
    n = max(int(ids.max(initial=0)), 0)
    palette = np.zeros((n + 1, 3), np.uint8)
    if n == 0:
        return palette
    w = ids.shape[1]
    rows, cols = np.nonzero(ids > 0)
    lane = ids[rows, cols].astype(np.intp)
    bottom = np.zeros(n + 1, np.intp)
    np.maximum.at(bottom, lane, rows)
    low = rows >= bottom[lane] - 2  # the lane's lowest 3 rows
    sums = np.bincount(lane[low], weights=cols[low], minlength=n + 1)
    counts = np.bincount(lane[low], minlength=n + 1)
    present = counts > 0
    x = np.where(present, sums / np.maximum(counts, 1), 0.0) / max(w - 1, 1)
    hues = (np.clip(x, 0.0, 1.0) * 150).astype(np.uint8)  # OpenCV hue 0..150 of 180: red .. violet, no wrap
    hsv = np.stack([hues, np.full_like(hues, 210), np.full_like(hues, 255)], axis=1)[None]
    palette[:] = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0]
    palette[~present] = 0
    palette[0] = 0
    return palette


def _require_matplotlib(what: str):
    try:
        import matplotlib
    except ImportError:
        raise MissingPlotDependency(f"{what} needs matplotlib, which is not installed: pip install "
                                    "'lanebench[plot]' (or pip install matplotlib)") from None
    return matplotlib


@dataclass(frozen=True, eq=False)
class FieldsPicture:
    """A rendered fields figure: ``image`` (RGB uint8) and its panels.

    ``panels[name] = (box, extent)``: ``box = (x0, y0, x1, y1)`` is where the panel lies in ``image`` (pixels) and
    ``extent = (gx0, gy0, gx1, gy1)`` the part of the field grid it shows (grid pixels, end exclusive).  Panels:
    ``"haf"``, ``"vaf"`` (the zoomed window, with arrows) and ``"haf_full"``, ``"vaf_full"`` (the whole grid,
    with the window outlined).  ``zoom`` is the window, as an extent.
    """

    image: np.ndarray
    panels: Mapping[str, tuple[tuple[float, float, float, float], tuple[int, int, int, int]]]
    zoom: tuple[int, int, int, int]
    foreground: int = 0  #: foreground pixels (above the threshold)
    lanes: int = 0  #: lane instances among them

    def to_pixel(self, panel: str, x: float, y: float) -> tuple[int, int]:
        """Image pixel ``(column, row)`` of the centre of grid pixel ``(x, y)`` in ``panel``."""
        (x0, y0, x1, y1), (gx0, gy0, gx1, gy1) = self.panels[panel]
        return (int(x0 + (x - gx0 + 0.5) * (x1 - x0) / (gx1 - gx0)),
                int(y0 + (y - gy0 + 0.5) * (y1 - y0) / (gy1 - gy0)))


def zoom_window(ids: np.ndarray, *, size: tuple[int, int] | None = None) -> tuple[int, int, int, int]:
    """The window ``(x0, y0, x1, y1)`` (grid pixels, end exclusive) that shows the most lane instances, then the
    most lane pixels: where lanes come close, the interesting part of the fields.

    ``ids`` is an (h, w) array of instance ids (0 = background); ``size = (zh, zw)`` defaults to a quarter of
    each side (at least 8 x 8).

    >>> ids = np.zeros((40, 80), np.uint8); ids[30:, 10] = 1; ids[30:, 70] = 2; ids[5:15, 38] = 1; ids[5:15, 42] = 2
    >>> zoom_window(ids)
    (23, 5, 43, 15)
    """
    h, w = ids.shape
    zh, zw = size or (max(8, h // 4), max(8, w // 4))
    zh, zw = min(zh, h), min(zw, w)
    # box sums of every window position from integral images: one per instance, and one of all lane pixels
    def box_sums(mask: np.ndarray) -> np.ndarray:
        ii = np.zeros((h + 1, w + 1), np.int64)
        ii[1:, 1:] = mask.cumsum(0).cumsum(1)
        return ii[zh:, zw:] - ii[:-zh, zw:] - ii[zh:, :-zw] + ii[:-zh, :-zw]

    present = np.zeros((h - zh + 1, w - zw + 1), np.int64)
    for k in np.unique(ids[ids > 0]):
        present += box_sums(ids == k) > 0
    score = present * (h * w + 1) + box_sums(ids > 0)
    y0, x0 = np.unravel_index(int(np.argmax(score)), score.shape)
    return int(x0), int(y0), int(x0 + zw), int(y0 + zh)


def _field_inputs(fg: Any, haf: Any, vaf: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    fg = np.asarray(fg)
    haf = np.asarray(haf, dtype=np.float32)
    vaf = np.asarray(vaf, dtype=np.float32)
    if haf.ndim == 3 and haf.shape[2] == 1:
        haf = haf[..., 0]
    if fg.ndim != 2 or haf.shape != fg.shape or vaf.shape != fg.shape + (2,):
        raise ValueError(f"fields: expected fg (h, w), haf (h, w) or (h, w, 1) and vaf (h, w, 2); got fg "
                         f"{fg.shape}, haf {haf.shape}, vaf {vaf.shape}")
    return fg, haf, vaf


def fields_picture(fg: Any, haf: Any, vaf: Any, *, image: np.ndarray | None = None,
                   instance: np.ndarray | None = None, fg_thresh: float = 128,
                   zoom: tuple[int, int, int, int] | None = None, title: str = "Predicted", width_in: float = 16.0,
                   dpi: int = 100) -> FieldsPicture:
    """HAF and VAF drawn as in the LaneAF paper's Fig. 5: a row per field, the whole frame and a zoomed window.

    The foreground pixels are coloured by lane instance (:func:`instance_colours`) over the dimmed ``image``.  The
    left panel shows the whole grid with the window outlined in yellow; the right panel the window, with the
    field as an arrow at every foreground pixel: HAF arrows ``(haf, 0)`` point to the lane's centre in the row,
    VAF arrows ``(vx, vy)`` (image coordinates, y down) to the lane's pixels in the row above.  The field grid is
    small (CULane 72 x 208), so arrows are only readable zoomed in.

    Parameters
    ----------
    fg:
        ndarray of shape (h, w): foreground scores (uint8 ``255 * sigmoid``, foreground is ``> fg_thresh``) or a
        bool mask.
    haf:
        ndarray of shape (h, w) or (h, w, 1).
    vaf:
        ndarray of shape (h, w, 2), ``(dx, dy)``.
    image:
        Background, RGB uint8 of any size (the network input; it is stretched over the field grid), or None for
        black.
    instance:
        Lane ids (h, w), 0 = background; by default decoded from the fields with :func:`lanebench.decode.decode`.
    fg_thresh:
        Foreground threshold for uint8 scores.
    zoom:
        The window ``(x0, y0, x1, y1)`` in grid pixels (end exclusive); default :func:`zoom_window`.
    title:
        First word of the panel titles (``"Predicted"``, ``"Target"``).
    width_in, dpi:
        Figure width in inches and resolution.

    Returns
    -------
    FieldsPicture

    Raises
    ------
    MissingPlotDependency
        When matplotlib is not installed.
    """
    _require_matplotlib("the fields picture")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    from lanebench.decode import decode

    fg, haf, vaf = _field_inputs(fg, haf, vaf)
    h, w = fg.shape
    mask = fg if fg.dtype == np.bool_ else fg > fg_thresh
    if instance is None:
        instance = decode(fg, haf, vaf, fg_thresh=fg_thresh)
    instance = np.asarray(instance)
    if instance.shape != (h, w):
        raise ValueError(f"fields: instance has shape {instance.shape}, the fields {(h, w)}")
    ids = np.where(mask, instance, 0).astype(np.intp)
    n_ids = len(np.unique(ids[ids > 0]))
    palette = lane_palette(ids)  # by where each lane is: the same lane has one colour in every picture
    up = 8  # overlay resolution: 8 image pixels per grid pixel
    if image is not None:
        _check_image(image, "image")
        back = cv2.resize(image, (w * up, h * up), interpolation=cv2.INTER_AREA)
    else:
        back = np.zeros((h * up, w * up, 3), np.uint8)
    back = (back.astype(np.float32) * 0.55).astype(np.uint8)
    big_ids = cv2.resize(ids.astype(np.int32), (w * up, h * up), interpolation=cv2.INTER_NEAREST)
    on = cv2.resize(mask.astype(np.uint8), (w * up, h * up), interpolation=cv2.INTER_NEAREST).astype(bool)
    overlay = back.copy()
    overlay[on] = (0.3 * back[on] + 0.7 * palette[big_ids[on]]).astype(np.uint8)
    unassigned = on & (big_ids == 0)  # foreground the decoder gave no lane: light grey
    overlay[unassigned] = 200

    if zoom is None and ids.any():
        zoom = zoom_window(ids)
    elif zoom is None:  # nothing to find: the lower middle, where lanes usually are
        zw, zh = max(1, w // 4), max(1, h // 4)
        zoom = ((w - zw) // 2, max(0, h - zh - h // 8), (w - zw) // 2 + zw, max(0, h - zh - h // 8) + zh)
    zx0, zy0, zx1, zy1 = (int(v) for v in zoom)
    if not (0 <= zx0 < zx1 <= w and 0 <= zy0 < zy1 <= h):
        raise ValueError(f"fields: zoom window {zoom} is not inside the {w} x {h} grid")
    ys, xs = np.nonzero(mask[zy0:zy1, zx0:zx1])
    ys, xs = ys + zy0, xs + zx0

    # layout (inches): two columns, the full grid left and the window right, each panel as tall as its aspect asks
    margin, gap, head = 0.15, 0.3, 0.35
    col_w = (width_in - 2 * margin - gap) / 2
    full_h = col_w * h / w
    zoom_h = col_w * (zy1 - zy0) / (zx1 - zx0)
    row_h = max(full_h, zoom_h) + head
    fig_h = 2 * row_h + 2 * margin
    fig = Figure(figsize=(width_in, fig_h), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    axes = {}
    fields = (("haf", "horizontal affinity field (HAF)", haf[ys, xs], np.zeros(len(ys), np.float32)),
              ("vaf", "vertical affinity field (VAF)", vaf[ys, xs, 0], vaf[ys, xs, 1]))
    extent = (-0.5, w - 0.5, h - 0.5, -0.5)
    for k, (key, name, u, v) in enumerate(fields):
        top = fig_h - margin - k * row_h - head
        for col, (panel, ph, lim) in enumerate(((f"{key}_full", full_h, (0, 0, w, h)),
                                                (key, zoom_h, (zx0, zy0, zx1, zy1)))):
            left = margin + col * (col_w + gap)
            ax = fig.add_axes((left / width_in, (top - ph) / fig_h, col_w / width_in, ph / fig_h))
            ax.imshow(overlay, extent=extent, interpolation="nearest", aspect="auto")
            ax.set_xlim(lim[0] - 0.5, lim[2] - 0.5)
            ax.set_ylim(lim[3] - 0.5, lim[1] - 0.5)
            ax.set_xticks([])
            ax.set_yticks([])
            if col == 0:
                ax.add_patch(Rectangle((zx0 - 0.5, zy0 - 0.5), zx1 - zx0, zy1 - zy0, fill=False,
                                       edgecolor=(1.0, 0.85, 0.0), linewidth=1.5))
                ax.set_title(f"{title} {name}: {n_ids} lane instance{'s' if n_ids != 1 else ''}", fontsize=10)
            else:
                ax.quiver(xs, ys, u, v, color="white", edgecolor="black", linewidth=0.5, angles="xy",
                          scale_units="xy", scale=1.25, units="width", width=0.12 / (zx1 - zx0), headwidth=3,
                          headlength=3, headaxislength=2.6, pivot="mid")
                ax.set_title(f"{key.upper()} arrows in the window x {zx0}..{zx1 - 1}, y {zy0}..{zy1 - 1} "
                             f"(output grid {w} x {h})", fontsize=10)
            axes[panel] = (ax, lim)
    canvas.draw()
    rgba = np.asarray(canvas.buffer_rgba())
    height = rgba.shape[0]
    panels = {}
    for panel, (ax, lim) in axes.items():
        (x0, y0), (x1, y1) = ax.transData.transform([(lim[0] - 0.5, lim[1] - 0.5), (lim[2] - 0.5, lim[3] - 0.5)])
        panels[panel] = ((float(x0), float(height - y0), float(x1), float(height - y1)), tuple(int(v) for v in lim))
    return FieldsPicture(np.ascontiguousarray(rgba[..., :3]), panels, (zx0, zy0, zx1, zy1), int(mask.sum()), n_ids)
