"""LaneAF inference: batched forward, the decoder, the benchmark writers, and where the time goes.

:class:`Predictor` turns network-input batches into benchmark lanes, as the original ``infer_{culane,tusimple,
llamas}.py`` do (``../shared/specs/laneaf.md`` sections 1 and 3) but in batches:

1. forward (``torch.inference_mode``, float16 autocast on CUDA when ``amp``);
2. ``fg = uint8(255 * sigmoid(hm))`` (the original's ``tensor2image`` truncation), HAF and VAF moved to the host;
3. :func:`lanebench.decode.decode` on the stack of frames (``fg_thresh`` 128, ``err_thresh`` 5);
4. the writer of the benchmark (:mod:`lanebench.lane_writers`): CULane (>= 20 rows, spline samples at
   y = 589..249), TuSimple (4 largest ids, >= 10 rows, the ground truth's ``h_samples``, ``run_time``), LLAMAS
   (4 largest ids relabelled left to right, >= 10 rows, y = 300..716), giving prediction
   :class:`~lanebench.frame.Frame` objects that the converters' ``write_predictions`` write in the native layout.

:func:`predict` runs this over a dataset and writes the prediction files; it measures every stage with device
synchronisation (``torch.cuda.synchronize`` before a timer is read), so the per-stage milliseconds add up to the
wall time and the FPS is honest.
"""

from __future__ import annotations

import os
import statistics
import sys
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager, nullcontext
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from lanebench.decode import decode
from lanebench.frame import Frame
from lanebench.geometry import Geometry, get_geometry

__all__ = ["PredictReport", "Predictor", "StageTimer", "dataset_geometry", "frames_for_prediction",
           "lanes_from_instance", "load_checkpoint", "predict", "score_frames", "write_predictions"]

def dataset_geometry(dataset: str) -> str:
    """The registry's geometry preset of ``dataset`` (for original checkpoints, which record none)."""
    from lanebench.benchmarks import get_benchmark

    return str(get_benchmark(dataset, "geometry").geometry)


# ------------------------------------------------------------------------------------------------ writers
def lanes_from_instance(instance: np.ndarray, frame: Frame, dataset: str, geometry: Geometry, *,
                        min_rows: int | None = None, run_time: float | None = None) -> Frame:
    """The prediction frame of one decoded instance map, by the benchmark's lane writer (its spec's
    ``lane_writer``, e.g. :func:`lanebench.lane_writers.culane_prediction`; ``frame`` gives the image path, size
    and, for TuSimple, the ``h_samples``).

    ``min_rows`` overrides the writer's row minimum (CULane 20, TuSimple and LLAMAS 10); scale it with the
    output height for a custom geometry.
    """
    return _lane_writer(dataset)(instance, frame, geometry, min_rows=min_rows, run_time=run_time)


def _lane_writer(dataset: str) -> Any:
    from lanebench.benchmarks import get_benchmark, resolve_reference

    return resolve_reference(str(get_benchmark(dataset, "lane_writer").lane_writer))


def write_predictions(dataset: str, frames: Sequence[Frame], out: str | os.PathLike[str], *,
                      gt_frames: Sequence[Frame] | None = None) -> Path:
    """Write prediction frames in the benchmark's native layout with its converter's ``write_prediction_files``;
    returns what was written (CULane: ``OUT/<image stem>.lines.txt``; LLAMAS: ``OUT/<sequence>/<timestamp>.lines.txt``;
    TuSimple: one JSON lines file, ``OUT`` itself or ``OUT/predictions.json`` for a folder, in ground-truth order).
    """
    from lanebench.benchmarks import hook

    return hook(dataset, "converter", "write_prediction_files")(frames, out, gt_frames=gt_frames)


def score_frames(dataset: str, gt_frames: Sequence[Frame], pred_frames: Sequence[Frame], *,
                 iou_thresholds: float | Sequence[float] = (0.5,)) -> dict[str, float]:
    """Lane metrics of predictions as plain floats, from the benchmark's evaluator (its ``validation_metrics``
    hook): CULane and LLAMAS ``f1``, ``precision``, ``recall``, ``tp``, ``fp``, ``fn`` at the first threshold;
    TuSimple ``f1`` (from the dataset FP and FN rates), ``accuracy``, ``fp``, ``fn``."""
    from lanebench.benchmarks import hook

    return hook(dataset, "evaluator", "validation_metrics")(gt_frames, pred_frames, iou_thresholds=iou_thresholds)


# ------------------------------------------------------------------------------------------------ timing
class StageTimer:
    """Per-stage wall time with device synchronisation (CUDA work is finished before a stage's clock stops)."""

    def __init__(self, device: torch.device) -> None:
        self.device = device
        self.totals: dict[str, float] = {}
        self.samples: dict[str, list[float]] = {}

    def sync(self) -> None:
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)

    @contextmanager
    def stage(self, name: str, frames: int = 1) -> Iterator[None]:
        """Time the ``with`` body as stage ``name`` (``frames`` frames were processed), synchronised."""
        self.sync()
        t0 = time.perf_counter()
        yield
        self.sync()
        self.add(name, time.perf_counter() - t0, frames)

    def add(self, name: str, seconds: float, frames: int = 1) -> None:
        self.totals[name] = self.totals.get(name, 0.0) + seconds
        self.samples.setdefault(name, []).append(seconds / max(frames, 1))

    def ms_per_frame(self, frames: int) -> dict[str, float]:
        """Mean milliseconds per frame of every stage."""
        return {k: 1000.0 * v / max(frames, 1) for k, v in self.totals.items()}


# ------------------------------------------------------------------------------------------------ predictor
class Predictor:
    """A model plus the decoding and writing settings of one benchmark.

    Parameters
    ----------
    model : nn.Module
        A LaneAF model (outputs ``{"hm", "vaf", "haf"}``); it is put in eval mode and moved to ``device``.
    geometry : str or Geometry
        The label geometry the model was trained with.
    dataset : str
        Which benchmark's lane writer turns instance maps into lanes (a registered benchmark with a
        ``lane_writer``: :func:`lanebench.benchmarks.benchmark_names` ``("lane_writer")``).
    device : str or torch.device
    amp : bool
        float16 autocast for the forward pass (CUDA only).
    fg_thresh, err_thresh : float
        Decoder thresholds (the original's 128 and 5).
    compat : bool
        ``decode(compat=...)``: ``True`` reproduces the original decoder's NaN quirk.
    min_rows : int or None
        Row minimum of the writer (``None``: the benchmark's).
    """

    def __init__(self, model: nn.Module, geometry: str | Geometry, *, dataset: str,
                 device: str | torch.device = "cpu", amp: bool = False, fg_thresh: float = 128,
                 err_thresh: float = 5, compat: bool = True, min_rows: int | None = None) -> None:
        _lane_writer(dataset)  # an unknown dataset, or one without a lane writer: ValueError naming the choices
        self.device = torch.device(device)
        self.model = model.to(self.device).eval()
        self.geometry = get_geometry(geometry)
        self.dataset = dataset
        self.amp = bool(amp and self.device.type == "cuda")
        self.fg_thresh = fg_thresh
        self.err_thresh = err_thresh
        self.compat = compat
        self.min_rows = min_rows

    @classmethod
    def from_checkpoint(cls, path: str | os.PathLike[str], *, dataset: str | None = None,
                        model_name: str | None = None, model_options: Mapping[str, Any] | None = None,
                        geometry: str | Geometry | None = None, **kwargs: Any) -> Predictor:
        """A predictor from a lanebench checkpoint (its config gives model, geometry, dataset and decoder settings)
        or from an original LaneAF ``net_XXXX.pth`` (then ``model_name`` and ``dataset`` are needed)."""
        model, info = load_checkpoint(path, model_name=model_name, model_options=model_options)
        ds = dataset or info.get("dataset")
        if ds is None:
            from lanebench.benchmarks import benchmark_names

            raise ValueError(f"{path} records no dataset: pass dataset= ({', '.join(benchmark_names('lane_writer'))})")
        geo = geometry or info.get("geometry") or dataset_geometry(ds)
        opts = {k: info[k] for k in ("fg_thresh", "err_thresh", "min_rows") if info.get(k) is not None}
        opts.update(kwargs)
        return cls(model, geo, dataset=ds, **opts)

    def _autocast(self) -> Any:
        if self.amp:
            return torch.autocast(device_type="cuda", dtype=torch.float16)
        return nullcontext()

    def forward(self, images: Tensor) -> dict[str, Tensor]:
        """Network outputs (float32, on the device) of a batch of normalised images ``(B, 3, H, W)``."""
        with torch.inference_mode(), self._autocast():
            out = self.model(images.to(self.device, non_blocking=self.device.type == "cuda"))
        return {k: v.float() for k, v in out.items()}

    def fields(self, outputs: Mapping[str, Tensor]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``fg`` (B, h, w) uint8, ``haf`` (B, h, w, 1) and ``vaf`` (B, h, w, 2) float32 on the host."""
        with torch.inference_mode():
            # infer_*.py: tensor2image(sigmoid(hm)) = (255.0 * p).astype(np.uint8), a truncation
            fg = (torch.sigmoid(outputs["hm"][:, 0]) * 255.0).to(torch.uint8)
            haf = outputs["haf"].permute(0, 2, 3, 1)
            vaf = outputs["vaf"].permute(0, 2, 3, 1)
            return fg.cpu().numpy(), haf.float().cpu().numpy(), vaf.float().cpu().numpy()

    def decode(self, outputs: Mapping[str, Tensor]) -> np.ndarray:
        """Instance maps ``(B, h, w)`` uint8 of a batch of outputs."""
        fg, haf, vaf = self.fields(outputs)
        return decode(fg, haf, vaf, fg_thresh=self.fg_thresh, err_thresh=self.err_thresh, compat=self.compat)

    def to_frames(self, instances: np.ndarray, frames: Sequence[Frame], *,
                  run_times: Sequence[float] | None = None) -> list[Frame]:
        """Prediction frames of decoded maps (one per input frame)."""
        if len(instances) != len(frames):
            raise ValueError(f"{len(instances)} instance maps for {len(frames)} frames")
        rts = list(run_times) if run_times is not None else [None] * len(frames)
        g = self.geometry  # a per-frame geometry is resolved for each frame's size: its own map back
        return [lanes_from_instance(inst, f, self.dataset, g.at_size(f.image_size) if g.per_frame else g,
                                    min_rows=self.min_rows, run_time=rt)
                for inst, f, rt in zip(instances, frames, rts, strict=True)]

    def frames_from_outputs(self, outputs: Mapping[str, Tensor], frames: Sequence[Frame]) -> list[Frame]:
        """Decode and write a batch of outputs."""
        return self.to_frames(self.decode(outputs), frames)


def load_checkpoint(path: str | os.PathLike[str], *, model_name: str | None = None,
                    model_options: Mapping[str, Any] | None = None) -> tuple[nn.Module, dict[str, Any]]:
    """A model with the weights of ``path`` and what the checkpoint says about how it was trained.

    A lanebench checkpoint (``registry.CHECKPOINT_FORMAT``) records the model, its options, the geometry, the
    dataset and the decoder settings; an original LaneAF checkpoint records only weights, so ``model_name`` is
    required (``dla34``, ``erfnet``, ``enet``).
    """
    from .registry import CHECKPOINT_FORMAT, NOT_A_CHECKPOINT, build_model, load_pretrained, read_checkpoint

    obj = read_checkpoint(path)  # one error line for anything that is not a checkpoint
    info: dict[str, Any] = {}
    if isinstance(obj, Mapping) and obj.get("format") == CHECKPOINT_FORMAT:
        from lanebench.geometry import Geometry as _G

        try:
            cfg = obj["config"]
            name = model_name or obj["model_name"]
            opts = dict(obj.get("model_options", {})) if model_options is None else dict(model_options)
            info = {"dataset": cfg["data"]["dataset"], "geometry": _G.from_dict(obj["geometry"]),
                    "fg_thresh": cfg["eval"]["fg_thresh"], "err_thresh": cfg["eval"]["err_thresh"],
                    "min_rows": cfg["eval"]["min_rows"] or None, "epoch": obj.get("epoch"), "model_name": name}
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            from lanebench.errors import LaneFormatError

            raise LaneFormatError(str(path), None, f"{NOT_A_CHECKPOINT} (a lanebench checkpoint without a valid "
                                  f"{exc} entry)") from None
        model = build_model(name, **opts)
        from .registry import check_fit

        check_fit(model, obj["model"], path, model_name=name)  # another architecture: one line naming the keys
        model.load_state_dict(obj["model"])
        return model, info
    if model_name is None:
        raise ValueError(f"{path} is not a lanebench checkpoint: say which model it holds (--model dla34, erfnet "
                         "or enet)")
    model = build_model(model_name, **dict(model_options or {}))
    load_pretrained(model, path, model_name=model_name)
    return model, {"model_name": model_name}


# ------------------------------------------------------------------------------------------------ predict
@dataclass
class PredictReport:
    """What :func:`predict` did and how long each stage took."""

    frames: int
    batches: int
    seconds: float
    fps: float
    #: Mean ms per frame: ``load`` (waiting for the next batch), ``forward`` (incl. host->device copy),
    #: ``fields`` (sigmoid, uint8, device->host), ``decode``, ``write`` (splines + prediction frames) and
    #: ``files`` (the native prediction files, when written).
    ms_per_frame: dict[str, float] = field(default_factory=dict)
    #: Median ms per frame of the forward pass over the batches (the first batch excluded when there are more).
    forward_median_ms: float = 0.0
    device: str = "cpu"
    out: str = ""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def format(self) -> str:
        """A readable table of the stages."""
        lines = [f"{self.frames} frames in {self.seconds:.2f} s on {self.device}: {self.fps:.2f} FPS",
                 f"{'stage':<10} {'ms/frame':>10}"]
        for k, v in self.ms_per_frame.items():
            lines.append(f"{k:<10} {v:>10.2f}")
        lines.append(f"{'total':<10} {sum(self.ms_per_frame.values()):>10.2f}")
        return "\n".join(lines)


def predict(predictor: Predictor, dataset: Any, frames: Sequence[Frame], out: str | os.PathLike[str] | None, *,
            batch_size: int = 8, workers: int = 0, progress: bool = True,
            gt_frames: Sequence[Frame] | None = None) -> tuple[list[Frame], PredictReport]:
    """Run ``predictor`` over a dataset (a :class:`~lanebench.baselines.laneaf.data.LaneAFDataset` without
    augmentation, frame ``i`` = ``frames[i]``), write the native predictions to ``out`` (unless ``None``) and
    return the prediction frames and the timing report.

    TuSimple frames get ``run_time`` = the per-frame forward + decode ms of their batch (clamped to 200, as
    ``infer_tusimple.py``).
    """
    from torch.utils.data import DataLoader
    from tqdm import tqdm

    from .data import worker_init

    if len(dataset) != len(frames):
        raise ValueError(f"dataset has {len(dataset)} frames but {len(frames)} frames were given")
    loader = DataLoader(dataset, batch_size=batch_size, shuffle=False, num_workers=workers,
                        pin_memory=predictor.device.type == "cuda", worker_init_fn=worker_init)
    timer = StageTimer(predictor.device)
    preds: list[Frame] = []
    forward_ms: list[float] = []
    t_start = time.perf_counter()
    it = iter(loader)
    bar = tqdm(total=len(frames), unit="frame", desc="predict", disable=not progress, file=sys.stderr)
    batches = 0
    while True:
        t0 = time.perf_counter()
        try:
            batch = next(it)
        except StopIteration:
            break
        n = len(batch["index"])
        timer.add("load", time.perf_counter() - t0, n)
        with timer.stage("forward", n):
            outputs = predictor.forward(batch["image"])
        with timer.stage("fields", n):
            fg, haf, vaf = predictor.fields(outputs)
        with timer.stage("decode", n):
            inst = decode(fg, haf, vaf, fg_thresh=predictor.fg_thresh, err_thresh=predictor.err_thresh,
                          compat=predictor.compat)
        last = {k: timer.samples[k][-1] for k in ("forward", "fields", "decode")}
        forward_ms.append(1000.0 * last["forward"])
        batch_frames = [frames[int(i)] for i in batch["index"]]
        rts = [1000.0 * sum(last.values())] * n  # the writers that record a run time (TuSimple) take it
        with timer.stage("write", n):
            preds.extend(predictor.to_frames(inst, batch_frames, run_times=rts))
        batches += 1
        bar.update(n)
    bar.close()
    if out is not None:
        with timer.stage("files", max(len(preds), 1)):
            write_predictions(predictor.dataset, preds, out, gt_frames=gt_frames or frames)
    seconds = time.perf_counter() - t_start
    ms = timer.ms_per_frame(len(preds))
    steady = forward_ms[1:] if len(forward_ms) > 1 else forward_ms
    report = PredictReport(frames=len(preds), batches=batches, seconds=seconds,
                           fps=len(preds) / seconds if seconds > 0 else float("inf"), ms_per_frame=ms,
                           forward_median_ms=statistics.median(steady) if steady else 0.0,
                           device=str(predictor.device), out="" if out is None else str(out))
    return preds, report


def frames_for_prediction(dataset: str, root: str | os.PathLike[str], *, list_path: str | None = None,
                          index_path: str | None = None, split: str | None = None) -> list[Frame]:
    """The frames to predict: from an annotation index, a list file, or a named split.

    A CULane or LLAMAS list gives image paths only (no labels are read, so unlabelled test sets work); a TuSimple
    list is a label JSON (the test template ``test_tasks_0627.json`` or a label file), which carries the rows
    predictions are sampled at.  ``split`` reads the split with the dataset's converter (labels needed).
    """
    from lanebench.converters import get_converter

    conv = get_converter(dataset)
    if index_path:
        from lanebench.index import iter_index

        return list(iter_index(index_path))
    if list_path:
        p = Path(list_path)
        p = p if p.is_absolute() else Path(root) / p
        return list(conv.read_image_list(p))  # the converter's hook: a list of images, or a label file
    if split:
        return list(conv.read_dataset(root, split=split))
    raise ValueError("give an index, a list or a split")
