"""``lanebench show``: pictures of a run, for looking rather than reading.

``lanebench show lanes``
    Scores the predictions with the benchmark's evaluator (the same matches as ``lanebench evaluate``) and draws,
    per image, the ground truth and the predicted lanes coloured by match: TP green, FP red, FN (missed ground
    truth) blue, matched ground truth as a light band.  By default the 12 lowest-scoring images (per-image F1)
    are written, one PNG each, plus a grid of them (``worst_frames.png``); ``--all`` writes every image,
    ``--image`` the ones named.  Inputs are those of ``lanebench evaluate BENCHMARK`` plus ``--root`` for the
    images (an image that is missing is drawn on a grey canvas).  Needs OpenCV only.

``lanebench show fields``
    The HAF and VAF of one image as in the LaneAF paper's Fig. 5 (foreground coloured by decoded lane instance,
    field arrows in a zoomed window), from saved arrays (``--npz``), from a checkpoint run on an image
    (``--checkpoint``, imports torch), or the training targets of a labelled frame (``--index``).  Needs matplotlib
    (``pip install 'lanebench[plot]'``).
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from lanebench.benchmarks import benchmark_names, get_benchmark


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``show`` with its ``lanes`` and ``fields`` subcommands."""
    p = sub.add_parser(
        "show",
        help="pictures: lanes coloured by TP/FP/FN, the worst frames of a run, LaneAF's HAF/VAF fields",
        description="Write PNG pictures of a run: 'show lanes' draws ground truth and predictions coloured by how "
        "the official evaluator matched them (and a grid of the worst frames); 'show fields' draws LaneAF's "
        "horizontal and vertical affinity fields as in the paper's Fig. 5.",
    )
    kinds = p.add_subparsers(dest="kind", metavar="KIND")
    kinds.required = True

    lanes = kinds.add_parser(
        "lanes", help="ground truth and predictions coloured by match (TP green, FP red, FN blue)",
        description="Score the predictions with the benchmark's evaluator and draw each image's lanes coloured by "
        "match: TP prediction green, FP prediction red, missed ground truth (FN) blue, matched ground truth as a "
        "light band under its prediction. Writes the worst-scoring images (lowest per-image F1) and a grid.",
        epilog="examples:\n"
        "  lanebench show lanes --dataset culane --gt CULANE --pred PRED --split-dir CULANE/list/test_split "
        "--out pics\n"
        "  lanebench show lanes --dataset tusimple --gt test_label.json --pred pred.json --root TUSIMPLE --out pics\n"
        "  lanebench show lanes --dataset llamas --gt LLAMAS --split valid --pred PRED --out pics --worst 6",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    lanes.add_argument("--dataset", required=True, choices=benchmark_names("evaluator"),
                       help="benchmark (chooses the evaluator, whose show_matches hook reads the inputs)")
    lanes.add_argument("--gt", required=True, help="ground truth as 'lanebench evaluate' takes it: the CULane "
                       "annotation folder, the TuSimple label JSON, the LLAMAS label folder (or root with --split)")
    lanes.add_argument("--pred", required=True, help="predictions as 'lanebench evaluate' takes them: CULane or "
                       "LLAMAS .lines.txt folder, TuSimple prediction JSON")
    lanes.add_argument("--root", help="dataset root the image paths are relative to (default: CULane --gt, "
                       "the TuSimple label file's folder, the LLAMAS root above the label folder)")
    lanes.add_argument("--list", dest="list_file", help="CULane: image list (default GT/list/test.txt)")
    lanes.add_argument("--split-dir", help="CULane: folder of the nine category lists (names the category of "
                       "each image in its caption)")
    lanes.add_argument("--split", help="LLAMAS: take the labels from GT/labels/SPLIT")
    lanes.add_argument("--iou", type=float, default=0.5, help="CULane / LLAMAS: IoU threshold (default 0.5)")
    pick = lanes.add_mutually_exclusive_group()
    pick.add_argument("--worst", type=int, default=12, metavar="K",
                      help="write the K lowest-scoring images and their grid (default 12)")
    pick.add_argument("--all", action="store_true", help="write a picture of every image")
    pick.add_argument("--image", action="append", metavar="PATH", help="write this image (its path as the "
                      "evaluator names it; repeatable)")
    lanes.add_argument("--cols", type=int, default=3, help="columns of the grid (default 3)")
    lanes.add_argument("--no-progress", action="store_true", help="no progress bar (one is shown on stderr when it "
                       "is a terminal: scoring, then drawing)")
    lanes.add_argument("--workers", type=int, default=1, help="evaluator processes (default 1)")
    lanes.add_argument("--out", required=True, help="folder to write the PNGs to")
    lanes.set_defaults(func=run_lanes)

    fields = kinds.add_parser(
        "fields", help="LaneAF's HAF and VAF as in the paper's Fig. 5 (needs matplotlib)",
        description="Draw the horizontal and vertical affinity fields of one image: foreground coloured by the "
        "lane instance the decoder gives it, the field as arrows in a zoomed window. The fields come from saved "
        "arrays, from a checkpoint run on the image, or from the labels (the training targets).",
        epilog="examples:\n"
        "  lanebench show fields --npz outputs/frame.npz --out haf_vaf.png\n"
        "  lanebench show fields --checkpoint runs/best.pt --root CULANE --image driver_100_30frame/x.MP4/00000.jpg "
        "--out haf_vaf.png\n"
        "  lanebench show fields --index test.jsonl --root CULANE --image driver_100_30frame/x.MP4/00000.jpg "
        "--geometry laneaf-culane --out targets.png",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    src = fields.add_mutually_exclusive_group(required=True)
    src.add_argument("--npz", help="arrays fg (h, w) uint8 or probabilities, haf (h, w[, 1]), vaf (h, w, 2); "
                     "optional image (network input, RGB) and instance (decoded ids)")
    src.add_argument("--checkpoint", help="run this checkpoint (lanebench best.pt / last.pt) on --image; imports "
                     "torch")
    src.add_argument("--index", help="an annotation index (lanebench convert): draw the training targets of "
                     "--image")
    fields.add_argument("--root", help="dataset root (--checkpoint, --index)")
    fields.add_argument("--image", help="image path relative to --root (--checkpoint, --index)")
    fields.add_argument("--geometry", help="label geometry for --index (default: the index's dataset preset, e.g. "
                        "laneaf-culane)")
    fields.add_argument("--device", default="cpu", help="--checkpoint: torch device (default cpu)")
    fields.add_argument("--zoom", metavar="X0,Y0,X1,Y1", help="window of the arrows, in output-grid pixels (end "
                        "exclusive; default: where most lanes come together)")
    fields.add_argument("--fg-thresh", type=float, default=128, help="foreground threshold on 255 * sigmoid "
                        "(default 128, as the decoder)")
    fields.add_argument("--out", required=True, help="PNG file to write")
    fields.set_defaults(func=run_fields)


# ---------------------------------------------------------------------------------------------------------------
# show lanes: the benchmark's evaluator reads the inputs (its show_matches hook); this draws them
# ---------------------------------------------------------------------------------------------------------------


def _safe_name(image_path: str) -> str:
    """A file name for an image path: folders joined by ``__``, the suffix replaced by ``.png``.

    >>> _safe_name("/driver_100_30frame/05251517_0433.MP4/00000.jpg")
    'driver_100_30frame__05251517_0433.MP4__00000.png'
    """
    import re

    stem = image_path.strip().lstrip("/")
    dot = stem.rfind(".")
    if dot > stem.rfind("/"):
        stem = stem[:dot]
    return re.sub(r"[^A-Za-z0-9._-]+", "_", stem.replace("/", "__")) + ".png"


def _read_image(path: str, size: tuple[int, int]):
    import cv2

    from lanebench.app.pictures import blank_image

    img = cv2.imread(path, cv2.IMREAD_COLOR)
    return (img, True) if img is not None else (blank_image(size, f"image not found: {path}"), False)


def run_lanes(args: argparse.Namespace) -> int:
    """Evaluate, pick the frames, draw and write them."""
    import os

    from lanebench.app.pictures import grid, write_png
    from lanebench.matches import worst_frames
    from lanebench.options import check_shared_options

    check_shared_options(args)  # --iou, --workers: the same checks as 'lanebench evaluate'
    if args.worst is not None and args.worst < 1:
        print("lanebench show lanes: error: --worst must be at least 1", file=sys.stderr)
        return 2
    from lanebench.benchmarks import hook
    from lanebench.progress import progress_bar, wanted

    with progress_bar("show lanes: scoring", enabled=wanted(args.no_progress)):  # the evaluator's chunks tick it
        loaded, how = hook(args.dataset, "evaluator", "show_matches")(args)
    unique: dict[str, tuple] = {}
    for m, image in loaded:
        unique.setdefault(m.image_path, (m, image))  # an image in two category lists is drawn once
    where = {m.image_path: image for m, image in unique.values()}
    frames = [m for m, _ in unique.values()]
    tp, fp, fn = (sum(getattr(m, k) for m in frames) for k in ("tp", "fp", "fn"))
    print(f"scored {len(frames)} images with {how}: TP {tp}, FP {fp}, FN {fn}")
    if args.image:
        by_path = {m.image_path.strip().lstrip("/"): m for m in frames}
        missing = [p for p in args.image if p.strip().lstrip("/") not in by_path]
        if missing:
            print(f"lanebench show lanes: error: not among the scored images: {', '.join(missing)}", file=sys.stderr)
            return 2
        chosen, what, grid_name = [by_path[p.strip().lstrip("/")] for p in args.image], "the images asked for", \
            "frames.png"
    elif args.all:
        chosen, what, grid_name = frames, "every image", None
    else:
        chosen = worst_frames(frames, args.worst)
        what, grid_name = f"the {len(chosen)} lowest per-image F1 of {len(frames)}", "worst_frames.png"
    os.makedirs(args.out, exist_ok=True)
    size = get_benchmark(args.dataset).image_size or (720, 1280)  # for images that cannot be read
    make_grid = grid_name is not None and len(chosen) > 1
    print(f"{what}:")
    with progress_bar("show lanes: drawing", enabled=wanted(args.no_progress), unit="picture") as bar:
        tiles, missing_images = _draw_chosen(args, chosen, where, size, make_grid, bar)
    wrote = f"wrote {len(chosen)} picture{'s' if len(chosen) != 1 else ''}"
    if make_grid:
        write_png(os.path.join(args.out, grid_name), grid(tiles, cols=max(1, args.cols), tile_width=tiles[0].shape[1]))
        wrote += f" and {grid_name} (a grid of them)"
    print(f"{wrote} to {args.out}")
    if missing_images:
        print(f"{missing_images} image(s) could not be read (drawn on a grey canvas): check --root")
    return 0


def _draw_chosen(args: argparse.Namespace, chosen: list, where: dict, size: tuple[int, int], make_grid: bool,
                 bar: Any) -> tuple[list, int]:
    """Draw and write each chosen image, one line each on stdout; returns the grid tiles (when ``make_grid``) and
    how many images could not be read.  ``bar``: a :mod:`lanebench.progress` bar ticked per picture, or None."""
    import os

    from lanebench.app.pictures import draw_lanes, draw_tile, write_png

    if bar is not None:
        bar.add(len(chosen))
    tiles, missing_images = [], 0
    width = len(str(len(chosen)))
    for rank, m in enumerate(chosen, start=1):
        img, found = _read_image(where[m.image_path], size)
        missing_images += not found
        path = write_png(os.path.join(args.out, f"{rank:0{width}d}_{_safe_name(m.image_path)}"), draw_lanes(img, m))
        if make_grid:  # tiles drawn at their own size, so that the text stays readable
            tiles.append(draw_tile(img, m, min(820, img.shape[1]), legend=rank == 1))
        print(f"  F1 {m.score:.2f}  TP {m.tp} FP {m.fp} FN {m.fn}  {m.image_path.strip()}  -> {path}")
        if bar is not None:
            bar.advance()
    return tiles, missing_images


# ---------------------------------------------------------------------------------------------------------------
# show fields
# ---------------------------------------------------------------------------------------------------------------


def parse_zoom(text: str | None) -> tuple[int, int, int, int] | None:
    """``X0,Y0,X1,Y1`` -> a tuple of ints (None stays None).

    >>> parse_zoom("10,20,60,40")
    (10, 20, 60, 40)
    """
    if text is None:
        return None
    parts = text.split(",")
    if len(parts) != 4 or not all(p.strip().lstrip("-").isdigit() for p in parts):
        raise ValueError(f"--zoom expects X0,Y0,X1,Y1 (integers), got {text!r}")
    x0, y0, x1, y1 = (int(p) for p in parts)
    return x0, y0, x1, y1


def _squeeze(a, ndim: int):
    while a.ndim > ndim and a.shape[0] == 1:
        a = a[0]
    return a


def _fields_from_npz(path: str) -> dict:
    import numpy as np

    from lanebench.errors import LaneFormatError

    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    missing = [k for k in ("fg", "haf", "vaf") if k not in arrays]
    if missing:
        raise LaneFormatError(path, None, f"missing array(s) {', '.join(missing)} (have {', '.join(arrays)})")
    fg = _squeeze(arrays["fg"], 2)
    if fg.dtype != np.bool_ and np.issubdtype(fg.dtype, np.floating):
        fg = (np.clip(fg, 0, 1) * 255).astype(np.uint8)  # probabilities -> the decoder's uint8 scores
    haf = arrays["haf"]
    haf = _squeeze(haf, 3 if haf.ndim >= 3 and haf.shape[-1] == 1 else 2)
    out = {"fg": fg, "haf": haf, "vaf": _squeeze(arrays["vaf"], 3), "title": "Predicted"}
    if "image" in arrays:
        out["image"] = _squeeze(arrays["image"], 3)
    if "instance" in arrays:
        out["instance"] = _squeeze(arrays["instance"], 2)
    return out


def _need(args: argparse.Namespace, *names: str) -> None:
    for n in names:
        if not getattr(args, n):
            raise ValueError(f"--{n} is needed with --{'checkpoint' if args.checkpoint else 'index'}")


def _read_rgb(root: str, image: str):
    import os

    import cv2

    path = os.path.join(root, image)
    bgr = cv2.imread(path, cv2.IMREAD_COLOR)
    if bgr is None:
        raise FileNotFoundError(f"cannot read the image {path}")
    return bgr


def _fields_from_checkpoint(args: argparse.Namespace) -> dict:
    import torch

    from lanebench.baselines.laneaf.data import normalize_image
    from lanebench.baselines.laneaf.inference import Predictor
    from lanebench.targets import network_input

    _need(args, "root", "image")
    predictor = Predictor.from_checkpoint(args.checkpoint, device=args.device)
    bgr = _read_rgb(args.root, args.image)
    rgb = network_input(bgr, predictor.geometry)
    batch = torch.from_numpy(normalize_image(rgb))[None]
    fg, haf, vaf = predictor.fields(predictor.forward(batch))
    return {"fg": fg[0], "haf": haf[0], "vaf": vaf[0], "image": rgb, "title": "Predicted"}


def _fields_from_index(args: argparse.Namespace) -> dict:
    from lanebench.index import iter_index, read_header
    from lanebench.targets import laneaf_sample

    _need(args, "root", "image")
    header = read_header(args.index)
    wanted = args.image.strip().lstrip("/")
    frame = next((f for f in iter_index(args.index) if f.image_path == wanted), None)
    if frame is None:
        raise ValueError(f"{args.image!r} is not in {args.index}")
    geometry = args.geometry or get_benchmark(header.dataset, "geometry").geometry
    sample = laneaf_sample(frame, _read_rgb(args.root, frame.image_path), geometry)
    return {"fg": sample["instance"] > 0, "haf": sample["haf"], "vaf": sample["vaf"], "image": sample["image"],
            "instance": sample["instance"], "title": "Target"}


def run_fields(args: argparse.Namespace) -> int:
    """Load or compute the fields, draw them, write the PNG."""
    from lanebench.app.pictures import MissingPlotDependency, fields_picture, write_png

    try:
        zoom = parse_zoom(args.zoom)
        if args.npz:
            data = _fields_from_npz(args.npz)
        elif args.checkpoint:
            data = _fields_from_checkpoint(args)
        else:
            data = _fields_from_index(args)
        title = data.pop("title")
        pic = fields_picture(**data, fg_thresh=args.fg_thresh, zoom=zoom, title=title)
    except MissingPlotDependency as exc:
        print(f"lanebench show fields: error: {exc}", file=sys.stderr)
        return 1
    except ValueError as exc:
        from lanebench.errors import LaneFormatError

        if isinstance(exc, LaneFormatError):
            raise
        print(f"lanebench show fields: error: {exc}", file=sys.stderr)
        return 2
    write_png(args.out, pic.image, rgb=True)
    h, w = data["fg"].shape[:2]
    x0, y0, x1, y1 = pic.zoom
    print(f"wrote {args.out}: {title.lower()} HAF and VAF on the {w} x {h} output grid, {pic.lanes} lane "
          f"instance(s) in {pic.foreground} foreground pixels, arrows in the window x {x0}..{x1 - 1}, "
          f"y {y0}..{y1 - 1} (--zoom to choose another)")
    if not pic.foreground:
        print(f"no pixel is above the foreground threshold {args.fg_thresh:g}: no lanes to show (an untrained "
              "model? try --fg-thresh)")
    return 0
