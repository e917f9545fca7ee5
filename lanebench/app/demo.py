"""The end-to-end demo: the whole LaneAF job on a synthetic CULane set, in one work folder, with no downloads.

:func:`run_demo` runs eight stages, each a plain function of paths and options that returns what it made:

1. :func:`make_dataset` -- a synthetic CULane-format dataset (:func:`lanebench.synth.generate`): train, val and a
   test split covering the nine CULane test categories, in the native layout (``list/``, ``driver_*``);
2. :func:`convert_dataset` -- annotation indexes of the three splits (:mod:`lanebench.converters.culane`);
3. :func:`build_caches` -- LaneAF training caches (:func:`lanebench.cache.laneaf.build_laneaf_cache`) with the
   geometry of the small training config (``baselines/laneaf/configs/synth_small.toml``);
4. :func:`train_detector` -- that config trained on the CPU (:func:`lanebench.baselines.laneaf.trainer.train`);
5. :func:`predict_test` -- the best checkpoint run over the test split, CULane ``.lines.txt`` predictions written,
   plus the predicted affinity fields of one test frame saved for the pictures;
6. :func:`evaluate_test` and :func:`write_results` -- the CULane evaluator over the native files (official C++
   rules, the nine category lists, IoU 0.5 to 0.95), written as ``lanebench evaluate --json`` writes it;
7. :func:`paper_table` -- the paper-style CULane table (:mod:`lanebench.app.tables`);
8. :func:`draw_pictures` -- the worst test frames with lanes coloured by match and the HAF / VAF pictures
   (:mod:`lanebench.app.pictures`; the fields pictures need matplotlib and are skipped, with a note, without it).

Only :func:`train_detector` and :func:`predict_test` import torch.

A work folder holds ``demo.json``: the plan (the options that shape the numbers: quick, frames, epochs, seed) and
the stages that have finished.  Running the demo again on the same folder with the same plan reuses every finished
stage (an interrupted training continues from its last checkpoint); a different plan is refused unless
``force=True``, which deletes what the earlier demo wrote and starts over.  A folder that is not empty and holds
no ``demo.json`` is never written into.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib.util
import json
import math
import os
import shlex
import shutil
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lanebench.locks import exclusive_lock

__all__ = [
    "CONFIG_NAME",
    "IOU_THRESHOLDS",
    "STAGES",
    "DemoError",
    "DemoLayout",
    "DemoPlan",
    "DemoResult",
    "PicturesReport",
    "PredictSummary",
    "TrainSummary",
    "auto_threads",
    "build_caches",
    "config_path",
    "convert_dataset",
    "demo_geometry",
    "draw_pictures",
    "evaluate_test",
    "format_seconds",
    "make_dataset",
    "paper_table",
    "predict_test",
    "run_demo",
    "split_sizes",
    "train_detector",
    "write_results",
]

#: The training config the demo trains (in ``baselines/laneaf/configs/``).
CONFIG_NAME = "synth_small.toml"
#: IoU thresholds of the evaluation: F1 at 0.5 (the CULane metric) and mF1 over 0.50:0.95:0.05.
IOU_THRESHOLDS = "0.5:0.95:0.05"
SPLITS: tuple[str, ...] = ("train", "val", "test")
STATE_NAME = "demo.json"
LOCK_NAME = ".demo.lock"
STATE_VERSION = 1
METHOD = "LaneAF ENet-small (lanebench demo)"
#: Frames of the full and the quick demo, and their training epochs (None: the config's).
FULL_FRAMES, QUICK_FRAMES = 560, 72
QUICK_EPOCHS = 4  # enough for a few predicted lanes, so every stage has lanes to handle
#: The smallest test split that holds every CULane test category twice.
MIN_TEST, MIN_VAL, MIN_TRAIN = 18, 8, 16
WORST_FRAMES = 6


class DemoError(ValueError):
    """The work folder cannot take this demo (it holds other files, or a demo made with other options)."""


# ---------------------------------------------------------------------------------------------------------------
# plan and layout
# ---------------------------------------------------------------------------------------------------------------


def split_sizes(frames: int) -> dict[str, int]:
    """Frames per split: 20 % test (at least 18: every test category twice), 10 % val (at least 8), the rest
    train (at least 16).

    >>> split_sizes(560)
    {'train': 392, 'val': 56, 'test': 112}
    >>> split_sizes(72)
    {'train': 46, 'val': 8, 'test': 18}
    >>> split_sizes(30)
    Traceback (most recent call last):
    ...
    ValueError: --frames 30 is too few: the demo needs at least 42 (16 train, 8 val, 18 test)
    """
    least = MIN_TRAIN + MIN_VAL + MIN_TEST
    if frames < least:
        raise ValueError(f"--frames {frames} is too few: the demo needs at least {least} ({MIN_TRAIN} train, "
                         f"{MIN_VAL} val, {MIN_TEST} test)")
    test = max(MIN_TEST, round(0.2 * frames))
    val = max(MIN_VAL, round(0.1 * frames))
    return {"train": frames - test - val, "val": val, "test": test}


@dataclass(frozen=True)
class DemoPlan:
    """The options that shape the demo's numbers (a work folder is reused only for the same plan).

    ``epochs`` None means the training config's own.
    """

    quick: bool = False
    frames: int = FULL_FRAMES
    epochs: int | None = None
    seed: int = 0

    @classmethod
    def make(cls, *, quick: bool = False, frames: int | None = None, epochs: int | None = None,
             seed: int = 0) -> DemoPlan:
        """The plan of the full or the quick demo, with any of its defaults replaced.

        >>> DemoPlan.make(quick=True)
        DemoPlan(quick=True, frames=72, epochs=4, seed=0)
        """
        if frames is None:
            frames = QUICK_FRAMES if quick else FULL_FRAMES
        if epochs is None and quick:
            epochs = QUICK_EPOCHS
        if epochs is not None and epochs < 1:
            raise ValueError(f"--epochs must be at least 1, got {epochs}")
        split_sizes(frames)  # checks frames
        return cls(bool(quick), int(frames), None if epochs is None else int(epochs), int(seed))

    @property
    def splits(self) -> dict[str, int]:
        return split_sizes(self.frames)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def differences(self, other: Mapping[str, Any]) -> list[str]:
        """``key: earlier -> now`` for every option that differs from ``other`` (a plan's ``to_dict``)."""
        mine = self.to_dict()
        return [f"{k} {other.get(k)!r} -> {v!r}" for k, v in mine.items() if other.get(k) != v]


def demo_benchmark() -> str:
    """The benchmark the demo runs: its training config's ``data.dataset`` (read without torch)."""
    from lanebench.benchmarks import get_benchmark

    path = config_path()
    name = _config_value(path, "data", "dataset", None)
    if not isinstance(name, str):
        raise DemoError(f"{path}: the demo needs data.dataset, the benchmark it runs")
    return get_benchmark(name).name


@dataclass(frozen=True)
class DemoLayout:
    """Where everything lives in a work folder (``benchmark``: the demo's, which names the results file)."""

    workdir: Path
    benchmark: str = field(default_factory=demo_benchmark)

    @property
    def state(self) -> Path:
        return self.workdir / STATE_NAME

    @property
    def dataset(self) -> Path:
        return self.workdir / "dataset"

    @property
    def index_dir(self) -> Path:
        return self.workdir / "index"

    def index(self, split: str) -> Path:
        return self.index_dir / f"{split}.jsonl"

    @property
    def cache_dir(self) -> Path:
        return self.workdir / "cache"

    def cache(self, split: str) -> Path:
        return self.cache_dir / split

    @property
    def run(self) -> Path:
        return self.workdir / "run"

    @property
    def predictions(self) -> Path:
        return self.workdir / "predictions"

    @property
    def results(self) -> Path:
        return self.workdir / "results"

    @property
    def results_json(self) -> Path:
        return self.results / f"{self.benchmark}.json"

    @property
    def per_frame(self) -> Path:
        return self.results / "per_frame.jsonl"

    @property
    def evaluation_txt(self) -> Path:
        return self.results / "evaluation.txt"

    @property
    def fields_npz(self) -> Path:
        return self.results / "fields.npz"

    @property
    def table(self) -> Path:
        return self.results / "table.md"

    @property
    def pictures(self) -> Path:
        return self.workdir / "pictures"

    def owned(self) -> tuple[Path, ...]:
        """Everything the demo writes (what ``force`` deletes)."""
        return (self.dataset, self.index_dir, self.cache_dir, self.run, self.predictions, self.results,
                self.pictures, self.state)


def format_seconds(seconds: float) -> str:
    """``4.2 s``, ``2 min 05 s``.

    >>> format_seconds(4.23), format_seconds(125.4)
    ('4.2 s', '2 min 05 s')
    """
    if seconds < 60:
        return f"{seconds:.1f} s"
    m, s = divmod(int(round(seconds)), 60)
    return f"{m} min {s:02d} s"


def auto_threads() -> int:
    """CPU threads for torch: the cores that other work on the machine leaves free (1-minute load average),
    at least 1 (:func:`lanebench.threads.auto_threads`, the rule ``train`` and ``predict`` follow too)."""
    from lanebench.threads import auto_threads as free_cores

    return free_cores()


def config_path() -> Path:
    """The demo's training config file (``baselines/laneaf/configs/synth_small.toml``), found without importing
    :mod:`lanebench.baselines.laneaf` (which imports torch)."""
    spec = importlib.util.find_spec("lanebench.baselines")
    if spec is None or not spec.submodule_search_locations:
        raise FileNotFoundError("lanebench.baselines is not installed: the demo needs its training configs")
    for folder in spec.submodule_search_locations:
        path = Path(folder) / "laneaf" / "configs" / CONFIG_NAME
        if path.is_file():
            return path
    raise FileNotFoundError(f"the demo's training config {CONFIG_NAME} is missing from lanebench.baselines.laneaf")


def demo_geometry(path: str | os.PathLike[str]) -> Any:
    """The label geometry of a training config's ``[data]`` section (``geometry`` + ``geometry_options``),
    derived by :func:`lanebench.geometry.derive_geometry` as the training config derives it, but without torch: the
    caches are built before torch is needed.  :func:`train_detector` checks that both agree."""
    from lanebench.geometry import derive_geometry

    try:
        from lanebench import _toml as tomllib
    except ModuleNotFoundError as exc:  # Python 3.10
        raise ValueError(f"{path}: reading TOML needs Python >= 3.11") from exc
    data = tomllib.loads(Path(path).read_text(encoding="utf-8")).get("data", {})
    if "geometry" not in data:
        raise DemoError(f"{path}: the demo needs data.geometry, the label geometry it trains with")
    return derive_geometry(data["geometry"], data.get("geometry_options"))


# ---------------------------------------------------------------------------------------------------------------
# stages 1-3: data (no torch)
# ---------------------------------------------------------------------------------------------------------------


def make_dataset(root: str | os.PathLike[str], splits: Mapping[str, int], *, seed: int = 0,
                 progress: bool | None = None, benchmark: str | None = None) -> Any:
    """Stage 1: write a synthetic dataset in ``benchmark``'s format (default: :func:`demo_benchmark`) under
    ``root`` (which must be empty or absent).

    Returns the :class:`lanebench.synth.SynthSummary`.
    """
    from lanebench.synth import generate

    return generate(benchmark or demo_benchmark(), root, frames=None, seed=seed, splits=dict(splits),
                    progress=progress)


def convert_dataset(root: str | os.PathLike[str], index_dir: str | os.PathLike[str],
                    splits: Sequence[str] = SPLITS, *, benchmark: str | None = None) -> dict[str, int]:
    """Stage 2: read each split with the benchmark's converter (default: :func:`demo_benchmark`) and write
    ``index_dir/<split>.jsonl``; frames per split."""
    from lanebench.converters import get_converter
    from lanebench.index import IndexHeader, write_index

    benchmark = benchmark or demo_benchmark()
    conv = get_converter(benchmark)
    out = {}
    for split in splits:
        frames = conv.read_dataset(root, split=split)
        header = IndexHeader(benchmark, split, conv.VERSION, str(Path(root).resolve()))
        out[split] = write_index(Path(index_dir) / f"{split}.jsonl", header, frames)
    return out


def build_caches(index_paths: Mapping[str, str | os.PathLike[str]], cache_dir: str | os.PathLike[str],
                 root: str | os.PathLike[str], geometry: Any, *, workers: int = 1,
                 progress: bool = True) -> dict[str, Any]:
    """Stage 3: a LaneAF cache per split (``cache_dir/<split>``); the :class:`lanebench.cache.BuildReport` of each.

    An interrupted build of the same index is resumed (finished shards are kept).
    """
    from lanebench.cache.laneaf import build_laneaf_cache

    return {split: build_laneaf_cache(path, Path(cache_dir) / split, geometry=geometry, root=root, workers=workers,
                                      progress=progress)
            for split, path in index_paths.items()}


# ---------------------------------------------------------------------------------------------------------------
# stages 4-5: training and prediction (torch)
# ---------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrainSummary:
    """What :func:`train_detector` left in the run folder."""

    run_dir: str
    model: str
    parameters: int
    epochs: int
    steps: int
    batch_size: int
    best_f1: float | None
    best_epoch: int | None
    checkpoint: str  #: the checkpoint to predict with (best, else last)
    resumed_from_epoch: int = 0

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _epoch_line(epoch: int, epochs: int, record: Mapping[str, Any], seconds: float, best: bool) -> str:
    line = f"      epoch {epoch}/{epochs}: training loss {record.get('train_loss', math.nan):.3f}"
    val = record.get("val")
    if val:
        line += (f", validation F1 {val.get('f1', 0.0):.3f} on {val.get('frames', 0)} frames"
                 + (" (best so far: saved as best.pt)" if best else ""))
    return line + f" ({format_seconds(seconds)})"


def train_detector(config: str | os.PathLike[str], *, root: str | os.PathLike[str],
                   index: Mapping[str, str | os.PathLike[str]], cache: Mapping[str, str | os.PathLike[str]],
                   run_dir: str | os.PathLike[str], epochs: int | None = None, seed: int = 0, threads: int = 1,
                   progress: bool = False, resume: bool = False, geometry: Any = None,
                   on_epoch: Callable[[str], None] | None = None) -> TrainSummary:
    """Stage 4: train ``config`` on the CPU with the demo's data (imports torch).

    Parameters
    ----------
    config:
        Training config file (:func:`config_path`).
    root, index, cache:
        Dataset root; ``train`` and ``val`` annotation indexes and caches.
    run_dir:
        Run folder (``config.json``, ``metrics.jsonl``, ``checkpoints/{last,best}.pt``).
    epochs:
        Training epochs (None: the config's).
    seed:
        The run's seed (shuffling, augmentation, initialisation).
    threads:
        ``torch.set_num_threads``.
    progress:
        The trainer's progress bars.
    resume:
        Continue the run in ``run_dir`` from its ``checkpoints/last.pt``.
    geometry:
        The geometry the caches were built with; checked against the config's.
    on_epoch:
        Called with a line of text after every epoch.
    """
    from lanebench.baselines.laneaf.config import load_config, resolve_geometry
    from lanebench.baselines.laneaf.profile import count_parameters
    from lanebench.baselines.laneaf.trainer import Trainer, TrainResult

    overrides = [f"data.root={Path(root).resolve()}", f"data.train_index={index['train']}",
                 f"data.val_index={index['val']}", f"data.train_cache={cache['train']}",
                 f"data.val_cache={cache['val']}", f"run.out_dir={run_dir}", f"run.seed={seed}",
                 f"run.threads={threads}", "run.device=cpu", f"run.progress={'true' if progress else 'false'}"]
    if epochs is not None:
        overrides.append(f"optim.epochs={epochs}")
    cfg = load_config(config, overrides)
    if geometry is not None:
        mine = {k: v for k, v in resolve_geometry(cfg.data).to_dict().items() if k != "name"}
        theirs = {k: v for k, v in geometry.to_dict().items() if k != "name"}
        if mine != theirs:
            raise ValueError(f"{config}: the config's geometry differs from the one the caches were built with "
                             f"(lanebench.app.demo.demo_geometry is out of date): {mine} != {theirs}")
    last = Path(run_dir) / "checkpoints" / "last.pt"
    resume = bool(resume and last.is_file())
    clock = [time.perf_counter()]

    def report(trainer: Any, epoch: int, record: dict[str, Any]) -> None:
        now = time.perf_counter()
        if on_epoch is not None:
            on_epoch(_epoch_line(epoch, cfg.optim.epochs, record, now - clock[0], trainer.best_epoch == epoch))
        clock[0] = now

    trainer = Trainer(cfg, resume=resume, callbacks=[report])
    start_epoch = trainer.epoch
    result: TrainResult = trainer.fit()
    return TrainSummary(str(run_dir), cfg.model.name, count_parameters(trainer.model), result.epochs_done,
                        result.step, cfg.optim.batch_size, result.best_value, result.best_epoch,
                        result.best_checkpoint or result.last_checkpoint, start_epoch)


@dataclass(frozen=True)
class PredictSummary:
    """What :func:`predict_test` wrote."""

    frames: int
    seconds: float
    fps: float
    macs_g: float  #: convolution giga-MACs of one forward pass at the network input size
    input_size: tuple[int, int]  #: (H, W) of the network input
    out_dir: str
    fields_npz: str
    fields_image: str  #: the test image whose fields were saved

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _fields_frame(frames: Sequence[Any]) -> int:
    """The test frame whose fields are drawn: the most labelled lanes, a ``normal`` scene preferred, then by path."""
    def key(k: int) -> tuple:
        f = frames[k]
        return (-len(f.lanes), f.attrs.get("category") != "normal", f.image_path)

    return min(range(len(frames)), key=key)


def predict_test(checkpoint: str | os.PathLike[str], index: str | os.PathLike[str], cache: str | os.PathLike[str],
                 out_dir: str | os.PathLike[str], *, fields_npz: str | os.PathLike[str], threads: int = 1,
                 batch_size: int = 8, progress: bool = False) -> PredictSummary:
    """Stage 5: run ``checkpoint`` over the test frames (network inputs from their cache), write CULane
    ``.lines.txt`` predictions under ``out_dir``, and save the predicted fields of one frame to ``fields_npz``
    (the arrays ``lanebench show fields --npz`` reads: ``fg``, ``haf``, ``vaf``, ``image``, ``instance``).
    Imports torch."""
    import numpy as np
    import torch

    from lanebench.baselines.laneaf.data import CacheDataset
    from lanebench.baselines.laneaf.inference import Predictor, predict
    from lanebench.baselines.laneaf.profile import count_macs
    from lanebench.index import iter_index

    torch.set_num_threads(max(1, threads))
    predictor = Predictor.from_checkpoint(checkpoint, device="cpu")
    frames = list(iter_index(index))
    ds = CacheDataset(cache, predictor.geometry)
    paths = [ds.image_path(i) for i in range(len(ds))]
    if paths != [f.image_path for f in frames]:
        raise ValueError(f"the cache {cache} does not hold the frames of {index} in order: rebuild it")
    preds, report = predict(predictor, ds, frames, out_dir, batch_size=batch_size, progress=progress)
    k = _fields_frame(frames)
    sample = ds[k]
    macs = count_macs(predictor.model, sample["image"][None])
    outputs = predictor.forward(sample["image"][None])
    fg, haf, vaf = predictor.fields(outputs)
    instance = predictor.decode(outputs)
    Path(fields_npz).parent.mkdir(parents=True, exist_ok=True)
    from lanebench.outputs import open_output

    with open_output(fields_npz, "wb") as fh:
        np.savez_compressed(fh, fg=fg[0], haf=haf[0], vaf=vaf[0], instance=instance[0],
                            image=np.asarray(ds.reader[k]["image"]))
    h, w = predictor.geometry.input_size
    return PredictSummary(len(preds), report.seconds, report.fps, macs.total / 1e9, (int(h), int(w)), str(out_dir),
                          str(fields_npz), frames[k].image_path)


# ---------------------------------------------------------------------------------------------------------------
# stages 6-8: evaluation, table, pictures (no torch)
# ---------------------------------------------------------------------------------------------------------------


def _folder(path: str | os.PathLike[str]) -> str:
    """A folder with its trailing ``/``: the C++ evaluator joins folder and list entry as strings."""
    text = os.fspath(path)
    return text if text.endswith(("/", os.sep)) else text + "/"


def evaluate_test(root: str | os.PathLike[str], predictions: str | os.PathLike[str], *,
                  iou_thresholds: str = IOU_THRESHOLDS, workers: int = 1, benchmark: str | None = None) -> Any:
    """Stage 6: the benchmark's evaluator (default: :func:`demo_benchmark`'s, the CULane one: official C++ rules)
    over the native files, category by category (``root/list/test_split/test0_normal.txt`` ...
    ``test8_night.txt``, as ``Run.sh``); a :class:`lanebench.evaluators.culane.Result` with the nine categories
    and their total."""
    from lanebench.evaluators import get_evaluator

    ev = get_evaluator(benchmark or demo_benchmark())
    return ev.evaluate_splits(_folder(root), _folder(predictions), Path(root) / "list" / "test_split",
                              iou_thresholds=iou_thresholds, workers=workers)


def _finite(value: Any) -> Any:
    """NaN and infinities as None, recursively (JSON has no NaN; ``lanebench evaluate --json`` does the same)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(k): _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def _write_text(path: Path, text: str) -> None:
    from lanebench.outputs import write_text  # atomic, never through a link, 'disk full' named

    path.parent.mkdir(parents=True, exist_ok=True)
    write_text(path, text, newline=None)


def write_results(result: Any, path: str | os.PathLike[str], *, inputs: Mapping[str, str], method: str = METHOD,
                  seed: int | None = None, macs_g: float | None = None,
                  per_frame: str | os.PathLike[str] | None = None,
                  text: str | os.PathLike[str] | None = None, benchmark: str | None = None) -> dict[str, Any]:
    """Write the evaluator's result as ``lanebench evaluate BENCHMARK --json`` does (plus ``method``, ``seed``,
    ``ours`` and ``macs_g``, which ``lanebench table`` reads), and optionally the per-image rows (JSON Lines)
    and the evaluator's readable table; returns the document.  ``benchmark``: default :func:`demo_benchmark`.
    The protocol record is the one ``--json`` writes (:func:`lanebench.protocol.evaluation_protocol`), so
    ``lanebench table`` prints it under the table and compares it with other runs'."""
    from lanebench import __version__
    from lanebench.evaluation import Evaluation
    from lanebench.evaluators import get_evaluator
    from lanebench.protocol import evaluation_protocol

    benchmark = benchmark or demo_benchmark()
    ev = get_evaluator(benchmark)
    protocol = evaluation_protocol(benchmark, ev.VERSION, Evaluation(result, dict(result.params), dict(inputs)))
    doc = {
        "lanebench_version": __version__,
        "benchmark": benchmark,
        "evaluator": ev.__name__,
        "evaluator_version": ev.VERSION,
        "method": method,
        "seed": seed,
        "ours": True,
        "macs_g": macs_g,
        "parameters": dict(result.params),
        "protocol": protocol.to_dict(),
        "inputs": {k: os.path.abspath(v) for k, v in inputs.items()},
        "metrics": result.metrics(),
        "summary": result.summary_rows(),
    }
    doc = _finite(doc)
    _write_text(Path(path), json.dumps(doc, indent=1, allow_nan=False) + "\n")
    if per_frame is not None:
        rows = "".join(json.dumps(_finite(r), allow_nan=False) + "\n" for r in result.per_frame_rows())
        _write_text(Path(per_frame), rows)
    if text is not None:
        _write_text(Path(text), result.format() + "\n")
    return doc


def paper_table(results_json: str | os.PathLike[str], out: str | os.PathLike[str] | None = None, *,
                fmt: str = "markdown") -> str:
    """Stage 7: the paper-style CULane table (Total, the nine categories with Cross as an FP count, MACs) of a
    results file, rendered as ``fmt`` (``markdown``, ``csv``, ``latex``) and written to ``out`` if given."""
    from lanebench.app.tables import build_table, render, runs_from_document
    from lanebench.benchmarks import get_benchmark

    doc = json.loads(Path(results_json).read_text(encoding="utf-8"))
    runs = runs_from_document(doc, source=str(results_json))
    title = get_benchmark(runs[0].benchmark).title
    text = render(build_table(runs, caption=f"{title} metrics on the synthetic test split (F1 in %, IoU 0.5)"), fmt)
    if out is not None:
        _write_text(Path(out), text + "\n")
    return text


@dataclass(frozen=True)
class PicturesReport:
    """What :func:`draw_pictures` wrote (``skipped`` says why a picture is missing)."""

    worst: tuple[str, ...] = ()
    grid: str | None = None
    fields: tuple[str, ...] = ()
    skipped: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _picture_name(rank: int, image_path: str) -> str:
    stem = image_path.strip().lstrip("/").rsplit(".", 1)[0]
    return f"{rank:02d}_" + "".join(c if c.isalnum() or c in "._-" else "_" for c in stem.replace("/", "__")) + ".png"


def draw_pictures(root: str | os.PathLike[str], predictions: str | os.PathLike[str],
                  out_dir: str | os.PathLike[str], *,
                  fields_npz: str | os.PathLike[str] | None = None, cache: str | os.PathLike[str] | None = None,
                  fields_image: str | None = None, worst: int = WORST_FRAMES, threshold: float = 0.5,
                  workers: int = 1, benchmark: str | None = None) -> PicturesReport:
    """Stage 8: pictures of the run under ``out_dir``.

    * ``worst/NN_<image>.png`` and ``worst_frames.png``: the ``worst`` lowest-scoring test images (per-image F1 at
      IoU ``threshold``, matched by the evaluator's ``show_matches`` hook, as ``lanebench show lanes`` does) with
      ground truth and predictions coloured by match (OpenCV only);
    * ``fields_predicted.png``: the predicted HAF and VAF of ``fields_npz`` (saved by :func:`predict_test`), and
      ``fields_target.png``: the training targets of the same image from the test ``cache``, as in the LaneAF
      paper's Fig. 5 (matplotlib; skipped with a note when it is not installed).
    """
    import argparse

    import cv2
    import numpy as np

    from lanebench.app import pictures as pic
    from lanebench.benchmarks import get_benchmark, hook
    from lanebench.matches import worst_frames

    out = Path(out_dir)
    benchmark = benchmark or demo_benchmark()
    args = argparse.Namespace(gt=os.fspath(root), pred=os.fspath(predictions), root=os.fspath(root),
                              split_dir=os.fspath(Path(root) / "list" / "test_split"), list_file=None,
                              split=None, iou=threshold, workers=workers)
    seen: dict[str, tuple[Any, str]] = {}
    for m, image_file in hook(benchmark, "evaluator", "show_matches")(args)[0]:
        seen.setdefault(m.image_path, (m, image_file))  # an image in two category lists is drawn once
    chosen = worst_frames([m for m, _ in seen.values()], worst)
    size = get_benchmark(benchmark).image_size
    worst_paths, tiles = [], []
    for rank, m in enumerate(chosen, start=1):
        image = cv2.imread(seen[m.image_path][1], cv2.IMREAD_COLOR)
        if image is None:
            image = pic.blank_image(size, f"image not found: {m.image_path.strip()}")
        worst_paths.append(pic.write_png(out / "worst" / _picture_name(rank, m.image_path), pic.draw_lanes(image, m)))
        tiles.append(pic.draw_tile(image, m, 820, legend=rank == 1))
    grid = pic.write_png(out / "worst_frames.png", pic.grid(tiles, cols=2, tile_width=820)) if tiles else None

    fields: list[str] = []
    skipped: list[str] = []
    if fields_npz is not None:
        try:
            target = None
            if cache is not None and fields_image is not None:  # the targets first: their window shows the lanes
                from lanebench.cache import CacheReader

                reader = CacheReader(cache)
                t = reader[[reader.image_path(i) for i in range(len(reader))].index(fields_image)]
                inst = np.asarray(t["instance"])
                target = pic.fields_picture((inst > 0) & (inst != 255), t["haf"], t["vaf"],
                                            image=np.asarray(t["image"]), instance=inst, title="Target")
            with np.load(fields_npz) as z:
                arrays = {k: z[k] for k in z.files}
            predicted = pic.fields_picture(arrays["fg"], arrays["haf"], arrays["vaf"], image=arrays["image"],
                                           instance=arrays["instance"], title="Predicted",
                                           zoom=None if target is None else target.zoom)
            fields.append(pic.write_png(out / "fields_predicted.png", predicted.image, rgb=True))
            if target is not None:
                fields.append(pic.write_png(out / "fields_target.png", target.image, rgb=True))
        except pic.MissingPlotDependency as exc:
            skipped.append(f"the HAF/VAF pictures: {exc}")
    return PicturesReport(tuple(worst_paths), grid, tuple(fields), tuple(skipped))


# ---------------------------------------------------------------------------------------------------------------
# the orchestration
# ---------------------------------------------------------------------------------------------------------------


@dataclass
class DemoResult:
    """What :func:`run_demo` did: the layout, per-stage seconds (None for a reused stage) and stage outputs."""

    layout: DemoLayout
    plan: DemoPlan
    seconds: dict[str, float | None] = field(default_factory=dict)
    info: dict[str, dict[str, Any]] = field(default_factory=dict)
    total_seconds: float = 0.0
    table: str = ""


def _read_state(layout: DemoLayout) -> dict[str, Any] | None:
    if not layout.state.is_file():
        return None
    try:
        state = json.loads(layout.state.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise DemoError(f"{layout.state} is not a readable demo record ({exc}); use --force to start over") from None
    if not isinstance(state, dict) or state.get("version") != STATE_VERSION:
        raise DemoError(f"{layout.state} was written by another lanebench version; use --force to start over")
    return state


def _write_state(layout: DemoLayout, state: Mapping[str, Any]) -> None:
    _write_text(layout.state, json.dumps(state, indent=1) + "\n")


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    elif path.exists() or path.is_symlink():
        path.unlink()


def _check_workdir(layout: DemoLayout, plan: DemoPlan, force: bool) -> dict[str, Any] | None:
    """The state in the work folder (None for a new or empty one), or :class:`DemoError`; writes nothing."""
    wd = layout.workdir
    if wd.exists() and not wd.is_dir():
        raise DemoError(f"{wd} exists and is not a folder")
    state = _read_state(layout) if wd.is_dir() else None
    if state is None and wd.is_dir() and any(p.name != LOCK_NAME for p in wd.iterdir()):
        raise DemoError(f"{wd} is not empty and holds no {STATE_NAME}, so it is not a demo folder; refusing to "
                        "write into it (choose a new or empty folder with --workdir)")
    if state is not None and not force:
        diff = plan.differences(state.get("plan", {}))
        if diff:
            raise DemoError(f"{wd} holds a demo made with other options ({'; '.join(diff)}); add --force to delete "
                            "it and start over, or choose another --workdir")
    return state


def open_workdir(layout: DemoLayout, plan: DemoPlan, *, force: bool = False) -> dict[str, Any]:
    """Check the work folder can take ``plan`` and record the plan in it; return its state (the finished stages
    to reuse, or none).

    Raises
    ------
    DemoError
        The folder holds files and no ``demo.json`` (never written into, even with ``force``), or a demo of
        another plan (unless ``force``, which deletes what the earlier demo wrote, whatever its plan).
    """
    state = _check_workdir(layout, plan, force)
    if state is not None and force:
        for path in layout.owned():
            _remove(path)
        state = None
    if state is None:
        state = {"version": STATE_VERSION, "plan": plan.to_dict(), "stages": {}}
    layout.workdir.mkdir(parents=True, exist_ok=True)
    _write_state(layout, state)
    return state


@contextlib.contextmanager
def _locked(layout: DemoLayout) -> Iterator[None]:
    """Hold ``.demo.lock`` in the work folder: a second demo started on the same folder is refused."""
    layout.workdir.mkdir(parents=True, exist_ok=True)
    busy = DemoError(f"another lanebench demo is running in {layout.workdir} right now; wait for it or choose "
                     "another --workdir")
    with exclusive_lock(layout.workdir / LOCK_NAME, busy, chain=False):
        yield


def _rel(path: str | os.PathLike[str], layout: DemoLayout) -> str:
    """``path`` as the user would type it: under the work folder as given (relative stays relative)."""
    p = Path(path)
    try:
        return str(layout.workdir / p.resolve().relative_to(layout.workdir.resolve()))
    except ValueError:
        return str(p)


#: Stands for the work folder in the stage lines kept in ``demo.json`` (the folder may be named another way, or
#: from another directory, when a later run reuses them).
_WD = "{WORKDIR}"


def _inside(path: str | os.PathLike[str], layout: DemoLayout) -> str:
    """``path`` relative to the work folder (as kept in ``demo.json``)."""
    return Path(path).resolve().relative_to(layout.workdir.resolve()).as_posix()


def _shown(path: str | os.PathLike[str], layout: DemoLayout) -> str:
    """``path`` in a stage line: the work-folder token plus the path inside it."""
    return f"{_WD}/{_inside(path, layout)}"


def _epochs_logged(run_dir: Path) -> int:
    """The last epoch a run's ``metrics.jsonl`` records (0 when none), read without torch."""
    path = run_dir / "metrics.jsonl"
    lines = path.read_text(encoding="utf-8").splitlines() if path.is_file() else []
    return max((int(r.get("epoch", 0)) for r in map(json.loads, filter(None, lines)) if r.get("event") == "epoch"),
               default=0)


def _plural(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


def run_demo(workdir: str | os.PathLike[str], plan: DemoPlan, *, workers: int = 1, threads: int | None = None,
             force: bool = False, progress: bool | None = None,
             echo: Callable[[str], None] = print) -> DemoResult:
    """Run the demo's eight stages in ``workdir`` (see the module docstring), reusing finished ones.

    Parameters
    ----------
    workdir:
        The work folder (created; see :func:`open_workdir` for what is refused).
    plan:
        :meth:`DemoPlan.make`.
    workers:
        Processes for the cache build and the evaluator.
    threads:
        Torch CPU threads (None: :func:`auto_threads`).
    force:
        Delete an earlier demo in ``workdir`` (of any plan) and start over.
    progress:
        Progress bars on stderr (None: when stderr is a terminal).
    echo:
        Where the stage lines go.
    """
    layout = DemoLayout(Path(workdir))
    _check_workdir(layout, plan, force)  # before the lock file is made: a foreign folder is left untouched
    with _locked(layout):
        return _run_stages(layout, plan, open_workdir(layout, plan, force=force), workers=workers, threads=threads,
                           progress=progress, echo=echo)


@dataclass
class StageContext:
    """What the stages read: the work folder, the plan, the options, and what the earlier stages made."""

    layout: DemoLayout
    plan: DemoPlan
    config: Path
    geometry: Any
    epochs: int
    workers: int
    threads: int
    bars: bool
    echo: Callable[[str], None]
    info: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def sizes(self) -> dict[str, int]:
        return self.plan.splits

    @property
    def title(self) -> str:
        """How people write the demo's benchmark (its registry title)."""
        from lanebench.benchmarks import get_benchmark

        return get_benchmark(self.layout.benchmark).title


@dataclass(frozen=True)
class Stage:
    """One step of the demo: its name, the files it declares as outputs (a finished stage whose outputs all still
    exist is reused), and ``run(ctx, upstream_ran) -> (line, info)``: the line printed and kept in ``demo.json``
    (paths under the work folder written with :data:`_WD`), and what later stages and the summary read."""

    name: str
    outputs: Callable[[DemoLayout], tuple[Path, ...]]
    run: Callable[[StageContext, bool], tuple[str, dict[str, Any]]]


def _stage_dataset(ctx: StageContext, upstream_ran: bool) -> tuple[str, dict[str, Any]]:
    layout, sizes = ctx.layout, ctx.sizes
    _remove(layout.dataset)
    s = make_dataset(layout.dataset, sizes, seed=ctx.plan.seed, progress=ctx.bars, benchmark=layout.benchmark)
    cats = sum(1 for v in s.test_categories.values() if v)
    n_cats = len(s.test_categories)
    covering = f"all {n_cats} {ctx.title} test categories" if cats == n_cats else \
        f"{cats} of the {n_cats} {ctx.title} test categories"
    h, w = ctx.geometry.image_size
    line = (f"drew {s.frames} synthetic road images, {w}x{h}, with their lane labels in the {ctx.title} folder "
            f"layout: train {s.splits['train']}, val {s.splits['val']}, test {s.splits['test']} (covering "
            f"{covering}) -> {_shown(layout.dataset, layout)}")
    return line, {"splits": dict(s.splits), "lanes": s.lanes, "test_categories": dict(s.test_categories)}


def _stage_index(ctx: StageContext, upstream_ran: bool) -> tuple[str, dict[str, Any]]:
    layout = ctx.layout
    n = convert_dataset(layout.dataset, layout.index_dir, benchmark=layout.benchmark)
    line = (f"converted the labels with the {ctx.title} converter into annotation indexes (one JSON line per "
            f"frame): train {n['train']}, val {n['val']}, test {n['test']} frames -> "
            f"{_shown(layout.index_dir, layout)}/{{train,val,test}}.jsonl")
    return line, {"frames": n}


def _stage_cache(ctx: StageContext, upstream_ran: bool) -> tuple[str, dict[str, Any]]:
    layout, geometry = ctx.layout, ctx.geometry
    if upstream_ran:  # new indexes: an old cache cannot be resumed
        _remove(layout.cache_dir)
    reports = build_caches({s: layout.index(s) for s in SPLITS}, layout.cache_dir, layout.dataset, geometry,
                           workers=ctx.workers, progress=ctx.bars)
    frames = sum(r.num_frames for r in reports.values())
    (h, w), (ho, wo) = geometry.input_size, geometry.output_size
    line = (f"built LaneAF caches of the {frames} frames: network-input images {w}x{h} and training targets "
            f"{wo}x{ho} (lane mask, horizontal and vertical affinity fields) -> "
            f"{_shown(layout.cache_dir, layout)}/{{train,val,test}}")
    return line, {"frames": frames, "geometry": geometry.name}


def _stage_train(ctx: StageContext, upstream_ran: bool) -> tuple[str, dict[str, Any]]:
    layout, sizes, epochs = ctx.layout, ctx.sizes, ctx.epochs
    resume = not upstream_ran and (layout.run / "checkpoints" / "last.pt").is_file()
    if not resume:
        _remove(layout.run)
    else:
        ctx.echo(f"      continuing the interrupted training from its last checkpoint (after epoch "
                 f"{_epochs_logged(layout.run)} of {epochs})")
    batch = int(_config_value(ctx.config, "optim", "batch_size", 8))
    steps = -(-sizes["train"] // batch)
    ctx.echo(f"      training {_plural(epochs, 'epoch')} of {steps} steps ({batch} frames a step) on the CPU, "
             f"validated on the {sizes['val']} val frames; a line after each epoch:")
    s = train_detector(ctx.config, root=layout.dataset, index={s: layout.index(s) for s in SPLITS},
                       cache={s: layout.cache(s) for s in SPLITS}, run_dir=layout.run, epochs=ctx.plan.epochs,
                       seed=ctx.plan.seed, threads=ctx.threads, progress=ctx.bars, resume=resume,
                       geometry=ctx.geometry, on_epoch=ctx.echo)
    best = ("no validation F1" if s.best_f1 is None else
            f"best validation F1 {s.best_f1:.3f} (epoch {s.best_epoch})")
    line = (f"trained LaneAF {s.model} ({s.parameters / 1000:.0f}k parameters) on the CPU: "
            f"{_plural(s.epochs, 'epoch')}, {s.steps} steps of {s.batch_size} frames; {best} -> "
            f"{_shown(layout.run, layout)}")
    info = s.to_dict()
    info["checkpoint"] = _inside(s.checkpoint, layout)
    info["run_dir"] = _inside(s.run_dir, layout)
    return line, info


def _stage_predict(ctx: StageContext, upstream_ran: bool) -> tuple[str, dict[str, Any]]:
    layout, train_info = ctx.layout, ctx.info["train"]
    _remove(layout.predictions)
    s = predict_test(layout.workdir / train_info["checkpoint"], layout.index("test"), layout.cache("test"),
                     layout.predictions, fields_npz=layout.fields_npz, threads=ctx.threads, progress=ctx.bars)
    line = (f"ran {Path(train_info['checkpoint']).name} over the {s.frames} test frames ({s.fps:.1f} frames/s, "
            f"{s.macs_g:.2f} GMACs per frame at {s.input_size[1]}x{s.input_size[0]}): one {ctx.title} .lines.txt "
            f"per image -> {_shown(layout.predictions, layout)}")
    info = s.to_dict()
    info.update(out_dir=_inside(s.out_dir, layout), fields_npz=_inside(s.fields_npz, layout))
    return line, info


def _stage_evaluate(ctx: StageContext, upstream_ran: bool) -> tuple[str, dict[str, Any]]:
    layout = ctx.layout
    res = evaluate_test(layout.dataset, layout.predictions, workers=ctx.workers, benchmark=layout.benchmark)
    write_results(res, layout.results_json, inputs={"gt": layout.dataset, "pred": layout.predictions,
                                                     "split_dir": layout.dataset / "list" / "test_split"},
                  seed=ctx.plan.seed, macs_g=ctx.info["predict"]["macs_g"], per_frame=layout.per_frame,
                  text=layout.evaluation_txt, benchmark=layout.benchmark)
    c = res.get("total", 0.5)
    f1, mf1, f75 = res.f1("total", 0.5), res.mf1("total"), res.f1("total", 0.75)
    n_cats = len(res.counts) - 1
    line = (f"{ctx.title} evaluator (official C++ rules) on {len(res.frames)} test images in the {n_cats} category "
            f"lists: F1 {_score(f1)} at IoU 0.5 (found {c.tp} of {c.tp + c.fn} labelled lanes, {c.fp} false "
            f"detections), F1 {_score(f75)} at IoU 0.75, mF1 "
            f"{mf1:.3f} over IoU 0.50:0.95 -> {_shown(layout.results_json, layout)}")
    return line, {"f1": _finite(f1), "f1_75": _finite(f75), "mf1": mf1, "tp": c.tp, "fp": c.fp, "fn": c.fn,
                  "images": len(res.frames)}


def _stage_table(ctx: StageContext, upstream_ran: bool) -> tuple[str, dict[str, Any]]:
    paper_table(ctx.layout.results_json, ctx.layout.table)
    n_cats = len(ctx.info["dataset"]["test_categories"])
    line = (f"the {ctx.title} results table in the paper's layout (Total, the {n_cats} categories, Cross as a "
            f"false-positive count, MACs) -> {_shown(ctx.layout.table, ctx.layout)}")
    return line, {}


def _stage_pictures(ctx: StageContext, upstream_ran: bool) -> tuple[str, dict[str, Any]]:
    layout = ctx.layout
    _remove(layout.pictures)
    r = draw_pictures(layout.dataset, layout.predictions, layout.pictures, fields_npz=layout.fields_npz,
                      cache=layout.cache("test"), fields_image=ctx.info["predict"]["fields_image"],
                      workers=ctx.workers, benchmark=layout.benchmark)
    parts = [f"the {len(r.worst)} worst test frames with lanes coloured by match (green TP, red FP, blue "
             "missed) and a grid of them"]
    if r.fields:
        parts.append("predicted and target HAF/VAF fields")
    line = ", ".join(parts) + f" -> {_shown(layout.pictures, layout)}"
    for note in r.skipped:
        line += f"; skipped {note}"
    return line, {"worst": [_inside(p, layout) for p in r.worst], "grid": r.grid and _inside(r.grid, layout),
                  "fields": [_inside(p, layout) for p in r.fields], "skipped": list(r.skipped)}


#: The demo, stage by stage, with the outputs each declares.
DEMO_STAGES: tuple[Stage, ...] = (
    Stage("dataset", lambda L: (L.dataset / "list" / "test.txt",), _stage_dataset),
    Stage("index", lambda L: tuple(L.index(s) for s in SPLITS), _stage_index),
    Stage("cache", lambda L: tuple(L.cache(s) / "manifest.json" for s in SPLITS), _stage_cache),
    Stage("train", lambda L: (L.run / "checkpoints" / "last.pt",), _stage_train),
    Stage("predict", lambda L: (L.predictions, L.fields_npz), _stage_predict),
    Stage("evaluate", lambda L: (L.results_json, L.per_frame), _stage_evaluate),
    Stage("table", lambda L: (L.table,), _stage_table),
    Stage("pictures", lambda L: (L.pictures,), _stage_pictures),
)
#: Stage names, in order.
STAGES: tuple[str, ...] = tuple(s.name for s in DEMO_STAGES)


def _run_stages(layout: DemoLayout, plan: DemoPlan, state: dict[str, Any], *, workers: int, threads: int | None,
                progress: bool | None, echo: Callable[[str], None]) -> DemoResult:
    t_start = time.perf_counter()
    bars = sys.stderr.isatty() if progress is None else bool(progress)
    chosen_threads = threads is not None
    threads = auto_threads() if threads is None else max(1, int(threads))
    result = DemoResult(layout, plan)
    sizes = plan.splits
    config = config_path()
    stages: dict[str, Any] = state["stages"]
    epochs = plan.epochs or int(_config_value(config, "optim", "epochs", 1))
    ctx = StageContext(layout, plan, config, demo_geometry(config), epochs, workers, threads, bars, echo,
                       result.info)

    wd = str(layout.workdir)
    if plan.quick:
        kind = (f"quick run: {plan.frames} frames, {_plural(epochs, 'training epoch')} (checks that every stage "
                "works; the detector trains too briefly to find more than a few lanes)")
    else:
        kind = f"full run: {plan.frames} frames, {_plural(epochs, 'training epoch')}"
    echo(f"lanebench demo: make a synthetic {ctx.title}-style dataset, train a small LaneAF lane detector on it and "
         f"score it as the {ctx.title} benchmark does (nothing is downloaded)")
    echo(f"  work folder: {wd}; {kind}; seed {plan.seed}")
    cores = os.cpu_count() or 1
    try:
        load = f", 1-minute load average {os.getloadavg()[0]:.1f} (work already running on the machine)"
    except (OSError, AttributeError):  # pragma: no cover
        load = ""
    echo(f"  CPU: {_plural(cores, 'core')}{load}; training and prediction use {_plural(threads, 'thread')} "
         f"({'chosen with --threads' if chosen_threads else 'the cores left free; --threads N to choose'})")
    if any(stages.get(s) for s in STAGES):
        echo("  reusing the finished stages of the earlier run in this folder (--force to start over)")

    fresh = False  # once a stage runs, every later stage runs too
    for k, st in enumerate(DEMO_STAGES, start=1):
        done = stages.get(st.name)
        if done and not fresh and all(p.exists() for p in st.outputs(layout)):
            echo(f"[{k}/{len(STAGES)}] {st.name:<9} {done['line'].replace(_WD, wd)} (reused: made by an earlier run)")
            result.seconds[st.name] = None
            result.info[st.name] = done["info"]
            continue
        upstream_ran, fresh = fresh, True
        t0 = time.perf_counter()
        line, info = st.run(ctx, upstream_ran)
        seconds = time.perf_counter() - t0
        echo(f"[{k}/{len(STAGES)}] {st.name:<9} {line.replace(_WD, wd)} ({format_seconds(seconds)})")
        stages[st.name] = {"line": line, "info": info, "seconds": seconds}
        for later in STAGES[k:]:
            stages.pop(later, None)
        _write_state(layout, state)
        result.seconds[st.name] = seconds
        result.info[st.name] = info
    pictures_info = result.info["pictures"]

    # results and where everything is ---------------------------------------------------------------------------
    result.total_seconds = time.perf_counter() - t_start
    result.table = layout.table.read_text(encoding="utf-8").rstrip("\n")
    ev = result.info["evaluate"]
    test_n = sizes["test"]
    echo("")
    echo(result.table)
    echo("")
    echo(f"F1 at IoU 0.5: {_score(ev['f1'])} overall; mF1 (mean F1 over IoU 0.50, 0.55, ..., 0.95): "
         f"{ev['mf1']:.3f}. These are scores on {test_n} synthetic test images (a category has as few as "
         f"{min(v for v in result.info['dataset']['test_categories'].values())}), not comparable with CULane "
         "results; the whole evaluator output is in " + _rel(layout.evaluation_txt, layout) + ".")
    if plan.quick:
        echo("This was the quick run: the detector trained too briefly to find more than a few lanes, so low scores "
             "are expected. Run 'lanebench demo' without --quick for a detector that does (a few minutes).")
    echo("")
    echo(f"done in {format_seconds(result.total_seconds)}. Everything is in {wd}:")
    rows = [
        ("dataset", f"{_rel(layout.dataset, layout)}/", "synthetic CULane images and labels (list/, driver_*/, "
                                                         "laneseg_label_w16/)"),
        ("index", f"{_rel(layout.index_dir, layout)}/", "annotation indexes train/val/test.jsonl (lanebench convert)"),
        ("cache", f"{_rel(layout.cache_dir, layout)}/", "LaneAF training caches train/, val/, test/ "
                                                        "(lanebench cache build)"),
        ("run", f"{_rel(layout.run, layout)}/", "training run: config.json, metrics.jsonl (the training log), "
                                                "checkpoints/best.pt and last.pt"),
        ("predictions", f"{_rel(layout.predictions, layout)}/", "the detector's lanes on the test images, one "
                                                                 ".lines.txt each (CULane format)"),
        ("results", _rel(layout.results_json, layout), "every metric (the format of lanebench evaluate --json); "
                                                       "per_frame.jsonl, evaluation.txt beside it"),
        ("table", _rel(layout.table, layout), "the paper-style table above (Markdown)"),
        ("pictures", f"{_rel(layout.pictures, layout)}/", ", ".join(
            (["worst_frames.png", "worst/*.png"] if pictures_info["worst"] else [])
            + [Path(p).name for p in pictures_info["fields"]]) or "none"),
    ]
    width = max(len(r[1]) for r in rows)
    for name, path, what in rows:
        echo(f"  {name:<12} {path:<{width}}  {what}")
    ds, pred = _folder(_rel(layout.dataset, layout)), _folder(_rel(layout.predictions, layout))
    q = shlex.quote
    echo("To score the predictions again, or tabulate them in LaTeX:")
    echo(f"  lanebench evaluate {layout.benchmark} --gt {q(ds)} --pred {q(pred)} "
         f"--split-dir {q(ds + 'list/test_split')} --iou {IOU_THRESHOLDS}")
    echo(f"  lanebench table {q(_rel(layout.results_json, layout))} --format latex")
    return result


def _config_value(path: Path, section: str, key: str, default: Any) -> Any:
    """One value of a TOML training config (read without torch)."""
    from lanebench import _toml as tomllib

    return tomllib.loads(path.read_text(encoding="utf-8")).get(section, {}).get(key, default)


def _score(value: float | None) -> str:
    """An F1 for people: the C++'s NaN (nothing found) as 0.000."""
    return "0.000" if value is None or not math.isfinite(value) or value < 0 else f"{value:.3f}"
