"""LaneAF training: CPU, one GPU, or many through torchrun / DDP, with exact resume.

The schedule is the original's (``train_{culane,tusimple,llamas}.py``, ``../shared/specs/laneaf.md`` section 5):
Adam, ``StepLR`` stepped once per epoch, the LaneAF loss of :func:`~lanebench.baselines.laneaf.losses.laneaf_loss`.
What lanebench adds:

* **Distributed**: with ``WORLD_SIZE > 1`` in the environment (``torchrun``) the process group is initialised from
  the environment (``nccl`` on CUDA, ``gloo`` on CPU), the model is wrapped in ``DistributedDataParallel`` and
  every rank reads its shard of each epoch (``DistributedSampler``).  :func:`launch` starts N local processes
  without torchrun.  Rank 0 alone writes the run folder, logs and shows progress bars.
* **Mixed precision** on CUDA (``torch.amp.autocast`` float16 + ``GradScaler``); CPU runs in float32.
* **Checkpoints** after every epoch, written atomically: ``checkpoints/last.pt`` holds the full state (model,
  optimizer, scheduler, scaler, the RNG states of ``random``, NumPy and torch on every rank, epoch, step, best
  metric, config); ``best.pt`` is a copy of the epoch with the best validation F1.  **Resume** (``resume=True``)
  restores all of it and continues exactly: shuffling is seeded by ``(seed, epoch)`` and augmentation by
  ``(seed, epoch, frame)``, so with deterministic settings a resumed run ends with the same weights, bit for bit,
  as an uninterrupted one.
* **Validation** by the benchmark's own metric instead of the original's pixel F1: the validation frames are
  decoded (:func:`lanebench.decode.decode`), written as benchmark lanes (:mod:`lanebench.lane_writers`) and scored
  with the lanebench evaluator of ``data.dataset`` (CULane F1 at IoU 0.5 for CULane); the pixel F1 at 0.5 that the
  original selects by is logged too.
* **Run folder**: ``config.json`` (the full config, seed included), ``run.json`` (environment), ``metrics.jsonl``
  (one JSON record per logged step, epoch and validation).
* **Reproducibility record** (:func:`environment`, in ``run.json`` and every checkpoint): lanebench version and git
  commit, torch / NumPy / OpenCV / Python versions, torch threads, seed, device, world size, ``config_sha256``,
  ``data_sha256``.  Resuming under a record that differs in any of :data:`REPRODUCIBILITY_KEYS` prints a warning
  naming each difference.  On CPU, equal records give bit-identical weights (``tests/test_trainer.py``).
* **Schedules**: ``optim.schedule = "step"`` is the original's; ``"cosine"`` (linear warm-up, cosine decay) steps
  after every optimiser step.
"""

from __future__ import annotations

import hashlib
import json
import os
import random
import shutil
import socket
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.distributed as dist
from torch import nn
from torch.utils.data import DataLoader, DistributedSampler, Subset

from .config import TrainConfig, resolve_geometry
from .data import Augmentation, CacheDataset, FrameDataset, LaneAFDataset, worker_init
from .losses import laneaf_loss
from .registry import CHECKPOINT_FORMAT, build_model, load_pretrained

__all__ = ["CHECKPOINT_FORMAT", "DistContext", "TrainResult", "Trainer", "capture_rng", "compare_environments",
           "config_digest", "data_digest", "environment", "init_distributed", "launch", "model_digest",
           "read_metrics", "resolve_device", "restore_rng", "train"]

#: ``format`` field of lanebench training checkpoints (``version`` 1).
CHECKPOINT_VERSION = 1


# ------------------------------------------------------------------------------------------------ processes
@dataclass(frozen=True)
class DistContext:
    """This process's place in the run: rank, world size, local rank and device."""

    rank: int
    world_size: int
    local_rank: int
    device: torch.device
    #: True when :func:`init_distributed` created the process group (and so destroys it at the end).
    owns_group: bool = False

    @property
    def distributed(self) -> bool:
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def resolve_device(requested: str, local_rank: int = 0) -> torch.device:
    """``auto`` -> ``cuda:<local_rank>`` when CUDA is available, else ``cpu``; ``cuda`` -> ``cuda:<local_rank>``."""
    if requested == "auto":
        requested = "cuda" if torch.cuda.is_available() else "cpu"
    if requested == "cuda":
        requested = f"cuda:{local_rank}"
    device = torch.device(requested)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device {requested!r} was asked for but CUDA is not available")
    return device


def init_distributed(requested_device: str = "auto") -> DistContext:
    """Join the process group described by the environment (``RANK``, ``WORLD_SIZE``, ``LOCAL_RANK``, ...).

    With ``WORLD_SIZE`` unset or 1 this is a single process.  An already initialised group is used as it is.
    """
    if dist.is_available() and dist.is_initialized():
        rank, world = dist.get_rank(), dist.get_world_size()
        local = int(os.environ.get("LOCAL_RANK", rank))
        return DistContext(rank, world, local, resolve_device(requested_device, local), owns_group=False)
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local = int(os.environ.get("LOCAL_RANK", "0"))
    device = resolve_device(requested_device, local)
    if world <= 1:
        return DistContext(0, 1, 0, device)
    if device.type == "cuda":
        torch.cuda.set_device(device)
    dist.init_process_group(backend="nccl" if device.type == "cuda" else "gloo", init_method="env://",
                            rank=rank, world_size=world)
    return DistContext(rank, world, local, device, owns_group=True)


def _spawn_worker(local_rank: int, world: int, port: int, cfg_dict: dict[str, Any], resume: bool) -> None:
    os.environ.update({"MASTER_ADDR": "127.0.0.1", "MASTER_PORT": str(port), "RANK": str(local_rank),
                       "LOCAL_RANK": str(local_rank), "WORLD_SIZE": str(world), "LOCAL_WORLD_SIZE": str(world)})
    train(TrainConfig.from_dict(cfg_dict), resume=resume)


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def launch(cfg: TrainConfig, nprocs: int, *, resume: bool = False) -> TrainResult:
    """Train with ``nprocs`` local processes (``torch.multiprocessing.spawn``), as ``torchrun`` would start them.

    Returns the result read back from the run folder (rank 0's checkpoints and log).
    """
    if nprocs < 1:
        raise ValueError(f"nprocs must be >= 1, got {nprocs}")
    if nprocs == 1:
        return train(cfg, resume=resume)
    import torch.multiprocessing as mp

    mp.spawn(_spawn_worker, args=(nprocs, _free_port(), cfg.to_dict(), resume), nprocs=nprocs, join=True)
    return TrainResult.from_run_dir(cfg.run.out_dir)


# ------------------------------------------------------------------------------------------------ randomness
def seed_everything(seed: int) -> None:
    """Seed ``random``, NumPy's global generator and torch (CPU and CUDA)."""
    random.seed(seed)
    np.random.seed(seed % 2**32)  # noqa: NPY002 - the legacy global generator third-party code may use
    torch.manual_seed(seed)


def capture_rng() -> dict[str, Any]:
    """The RNG states of ``random``, NumPy's global generator, torch CPU and every CUDA device (tensor-friendly,
    so a checkpoint loads with ``torch.load(weights_only=True)``)."""
    name, keys, pos, has_gauss, cached = np.random.get_state()  # noqa: NPY002 - saved for exact resume
    state: dict[str, Any] = {
        "python": random.getstate(),
        "numpy": {"name": name, "keys": torch.from_numpy(np.array(keys, dtype=np.int64)), "pos": int(pos),
                  "has_gauss": int(has_gauss), "cached_gaussian": float(cached)},
        "torch": torch.get_rng_state(),
    }
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def restore_rng(state: dict[str, Any]) -> None:
    """Inverse of :func:`capture_rng`."""
    py = state["python"]
    random.setstate((py[0], tuple(py[1]), py[2]))
    n = state["numpy"]
    np.random.set_state((n[  # noqa: NPY002
                         "name"], n["keys"].numpy().astype(np.uint32), n["pos"], n["has_gauss"],
                         n["cached_gaussian"]))
    torch.set_rng_state(state["torch"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


# ------------------------------------------------------------------------------------------------ results
@dataclass
class TrainResult:
    """What a run left behind (read from its folder)."""

    out_dir: str
    epochs_done: int
    step: int
    best_metric: str
    best_value: float | None
    best_epoch: int | None
    last_checkpoint: str
    best_checkpoint: str | None
    history: list[dict[str, Any]] = field(default_factory=list)

    @classmethod
    def from_run_dir(cls, out_dir: str | os.PathLike[str]) -> TrainResult:
        """Summarise a run folder (its ``checkpoints/last.pt`` and ``metrics.jsonl``)."""
        out = Path(out_dir)
        last = out / "checkpoints" / "last.pt"
        from .registry import read_checkpoint

        ckpt = read_checkpoint(last)
        best = out / "checkpoints" / "best.pt"
        return cls(str(out), int(ckpt["epoch"]), int(ckpt["step"]), str(ckpt["best"]["metric"]),
                   ckpt["best"]["value"], ckpt["best"]["epoch"], str(last), str(best) if best.is_file() else None,
                   read_metrics(out / "metrics.jsonl"))


def read_metrics(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The records of a ``metrics.jsonl`` (empty list when absent)."""
    p = Path(path)
    if not p.is_file():
        return []
    return [json.loads(line) for line in p.read_text(encoding="utf-8").splitlines() if line.strip()]


# ------------------------------------------------------------------------------------------------ helpers
def _atomic_torch_save(obj: Any, path: Path) -> None:
    # lanebench.outputs: temp file, fsync, rename; on a full disk no last.pt.tmp is left and the old last.pt stays
    from lanebench.outputs import open_output

    with open_output(path, "wb") as fh:
        torch.save(obj, fh)


def _atomic_copy(src: Path, dst: Path) -> None:
    from lanebench.outputs import open_output

    with open(src, "rb") as fin, open_output(dst, "wb") as fout:
        shutil.copyfileobj(fin, fout)


def _write_text(path: Path, text: str) -> None:
    from lanebench.outputs import write_text

    write_text(path, text)


def _unwrap(model: nn.Module) -> nn.Module:
    return model.module if isinstance(model, nn.parallel.DistributedDataParallel) else model


def _to_device(batch: dict[str, torch.Tensor], device: torch.device) -> dict[str, torch.Tensor]:
    non_blocking = device.type == "cuda"
    return {k: v.to(device, non_blocking=non_blocking) for k, v in batch.items()}


def model_digest(model: nn.Module, *, buffers: bool = False) -> str:
    """sha256 of a model's parameters (names, dtypes, shapes and bytes), to compare weights across ranks and runs.

    ``buffers=True`` covers the whole state dict.  Under DDP only the parameters agree across ranks at the end
    of a step: each rank updates its own BatchNorm running statistics (rank 0's are broadcast at the next forward).
    """
    h = hashlib.sha256()
    items = model.state_dict().items() if buffers else model.named_parameters()
    for name, t in items:
        a = t.detach().cpu().contiguous().reshape(-1)
        h.update(f"{name}|{a.dtype}|{tuple(a.shape)}|".encode())
        h.update(a.view(torch.uint8).numpy().tobytes() if a.numel() else b"")
    return h.hexdigest()


def _split_rank_states(states: list[dict[str, Any]]) -> dict[str, list[Any]]:
    return {"rng": [s["rng"] for s in states], "rank_digests": [s["digest"] for s in states]}


def _diff_keys(a: dict[str, Any], b: dict[str, Any]) -> list[str]:
    out = []
    for sec in a:
        for key in a[sec]:
            if a[sec][key] != b.get(sec, {}).get(key):
                out.append(f"{sec}.{key}")
    return out


#: Keys that may change between a run and its resumption without breaking "continues exactly".
RESUME_FREE_KEYS = frozenset({"optim.epochs", "run.progress", "data.workers", "run.log_every",
                              "run.keep_epoch_checkpoints"})


#: Config keys left out of ``config_sha256``: those that cannot change the weights (progress bars, logging, loader
#: workers: augmentation is seeded per frame), the paths (the data's content is hashed separately, in
#: ``data_sha256``; where a run writes does not change its result), and the thread count and device, which the
#: environment records as they took effect (``threads``, ``device``).  ``optim.epochs`` counts: it is the result.
HASH_FREE_KEYS = (RESUME_FREE_KEYS - {"optim.epochs"}) | {
    "run.out_dir", "data.root", "data.train_index", "data.val_index", "data.train_cache", "data.val_cache",
    "run.threads", "run.device"}

#: ``run.json`` fields a result depends on; ``lanebench train`` warns when a resumed run's differ (see
#: :func:`compare_environments`).
REPRODUCIBILITY_KEYS = ("lanebench", "lanebench_commit", "torch", "numpy", "opencv", "python", "threads", "seed",
                        "world_size", "device", "amp", "deterministic", "config_sha256", "data_sha256")


def config_digest(cfg: TrainConfig) -> str:
    """sha256 of the config's canonical JSON without :data:`HASH_FREE_KEYS`: equal for two runs that train alike."""
    d = cfg.to_dict()
    kept = {sec: {k: v for k, v in d[sec].items() if f"{sec}.{k}" not in HASH_FREE_KEYS} for sec in d}
    return hashlib.sha256(json.dumps(kept, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def _index_digest(path: Path) -> str:
    # the header's source_root is where the data lay when the index was written, not what it holds
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for i, line in enumerate(fh):
            if i == 0:
                try:
                    head = json.loads(line)
                except ValueError:
                    head = None
                if isinstance(head, dict) and "lanebench_index" in head:
                    head.pop("source_root", None)
                    line = json.dumps(head, sort_keys=True).encode()
            h.update(line.rstrip(b"\r\n") + b"\n")
    return h.hexdigest()


def data_digest(cfg: TrainConfig) -> dict[str, str]:
    """sha256 of every data source the config reads, by config key: an index file's frame records (its header
    without ``source_root``), a cache's ``manifest.json`` (which holds its index's hash and every shard file's).

    A source that does not exist maps to ``"missing"``; the images under ``data.root`` are not read (an index run
    trusts them, as the index's own hash does)."""
    from lanebench.cache.manifest import MANIFEST_NAME

    out: dict[str, str] = {}
    d = cfg.data
    for key in ("train_index", "val_index", "train_cache", "val_cache"):
        value = getattr(d, key)
        if not value:
            continue
        path = Path(value)
        if key.endswith("cache"):
            path = path / MANIFEST_NAME
        if not path.is_file():
            out[f"data.{key}"] = "missing"
        elif key.endswith("cache"):
            manifest = json.loads(path.read_text(encoding="utf-8"))
            out[f"data.{key}"] = hashlib.sha256(json.dumps(manifest, sort_keys=True).encode()).hexdigest()
        else:
            out[f"data.{key}"] = _index_digest(path)
    return out


def _git_commit() -> str | None:
    """``<sha>`` of the lanebench checkout (``<sha>+dirty`` with uncommitted changes to tracked files), or ``None``
    for an installed package or when git is absent."""
    import subprocess

    import lanebench

    where = Path(lanebench.__file__).resolve().parent
    try:
        sha = subprocess.run(["git", "-C", str(where), "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(where), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return f"{sha}+dirty" if dirty else sha or None


def environment(cfg: TrainConfig) -> dict[str, Any]:
    """Everything a training result depends on besides the code paths taken: versions (lanebench and its git
    commit, torch, NumPy, OpenCV, Python), torch's thread count, the seed, the config and data hashes.

    ``device``, ``world_size``, ``amp`` and ``deterministic`` are added by the trainer (they are the run's)."""
    import cv2

    from lanebench import __version__

    return {"lanebench": __version__, "lanebench_commit": _git_commit(), "torch": str(torch.__version__),
            "numpy": str(np.__version__), "opencv": str(cv2.__version__), "python": sys.version.split()[0],
            "threads": torch.get_num_threads(), "seed": cfg.run.seed, "config_sha256": config_digest(cfg),
            "data_sha256": data_digest(cfg)}


def compare_environments(before: dict[str, Any], now: dict[str, Any], *, ignore: Iterable[str] = ()) -> list[str]:
    """``"key: old -> new"`` for every :data:`REPRODUCIBILITY_KEYS` field not in ``ignore`` that differs (absent
    fields count as ``None``); empty when the two records promise the same result."""
    out = []
    skip = set(ignore)
    for key in (k for k in REPRODUCIBILITY_KEYS if k not in skip):
        a, b = before.get(key), now.get(key)
        if a != b:
            out.append(f"{key}: {a!r} -> {b!r}")
    return out


def _build_dataset(cfg: TrainConfig, split: str, geometry: Any) -> LaneAFDataset | None:
    d = cfg.data
    index, cache = (d.train_index, d.train_cache) if split == "train" else (d.val_index, d.val_cache)
    augment = None
    if split == "train" and d.augment:
        augment = Augmentation(tuple(d.scale_range), d.flip_p, d.rotation_deg, d.rotation_p)  # type: ignore[arg-type]
    if cache:
        return CacheDataset(cache, geometry, augment=augment, seed=cfg.run.seed)
    if index:
        if not d.root:
            raise ValueError(f"config key data.root is needed to read the images of data.{split}_index")
        return FrameDataset.from_index(index, d.root, geometry, augment=augment, seed=cfg.run.seed)
    if split == "train":
        raise ValueError("the config names no training data: set data.train_cache or data.train_index")
    return None


def _warmup_cosine(warmup: int, total: int, min_ratio: float) -> Callable[[int], float]:
    """``LambdaLR`` factor of step ``i`` (0-based): ``(i + 1) / warmup`` during the warm-up, then a cosine from 1
    down to ``min_ratio`` at step ``total - 1``.  A plain function, so the scheduler's state dict holds no closure
    values and a resumed run recomputes them from its config."""
    import math

    def factor(i: int) -> float:
        if i < warmup:
            return (i + 1) / warmup
        t = min(max(i - warmup, 0) / max(total - 1 - warmup, 1), 1.0)
        return min_ratio + (1 - min_ratio) * 0.5 * (1 + math.cos(math.pi * t))

    return factor


# ------------------------------------------------------------------------------------------------ the trainer
EpochCallback = Callable[["Trainer", int, dict[str, Any]], None]


class Trainer:
    """One training run (one process of it under DDP).

    Parameters
    ----------
    cfg : TrainConfig
    resume : bool or path-like
        ``True``: continue from ``<run.out_dir>/checkpoints/last.pt``; a path: continue from that checkpoint.
    callbacks : iterable of callables
        ``callback(trainer, epoch, record)`` after every epoch's checkpoint is written (rank 0 and others alike);
        ``record`` holds the epoch's train and validation numbers.  An exception raised here ends the run as a
        crash would (the tests use it to interrupt a run after an epoch).
    """

    def __init__(self, cfg: TrainConfig, *, resume: bool | str | os.PathLike[str] = False,
                 callbacks: Iterable[EpochCallback] = ()) -> None:
        cfg.validate()
        self.cfg = cfg
        self.callbacks = list(callbacks)
        self.ctx = init_distributed(cfg.run.device)
        self.device = self.ctx.device
        self.out_dir = Path(cfg.run.out_dir)
        self.ckpt_dir = self.out_dir / "checkpoints"
        self.metrics_path = self.out_dir / "metrics.jsonl"
        if not resume and (self.ckpt_dir / "last.pt").is_file():
            raise ValueError(f"{self.out_dir} already holds a run (checkpoints/last.pt): continue it with --resume, "
                             "or choose another run.out_dir")
        r = cfg.run
        if r.threads:
            torch.set_num_threads(r.threads)
        if r.deterministic and self.device.type == "cuda":
            # cuDNN / cuBLAS choices fixed; ops without a deterministic CUDA kernel (ENet's max_unpool2d) warn
            torch.backends.cudnn.benchmark = False
            torch.backends.cudnn.deterministic = True
            os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
            torch.use_deterministic_algorithms(True, warn_only=True)
        elif r.deterministic:
            # CPU kernels are deterministic for a fixed thread count (run.threads); torch's global flag is not set
            # because it also refuses CPU ops that are deterministic here (max_unpool2d with pooling indices)
            pass
        elif self.device.type == "cuda":
            torch.backends.cudnn.benchmark = True
        self.use_amp = bool(r.amp and self.device.type == "cuda")
        #: What the result depends on (:func:`environment`), written to ``run.json`` and every checkpoint.
        self.environment: dict[str, Any] = {**environment(cfg), "world_size": self.ctx.world_size,
                                            "device": str(self.device), "amp": self.use_amp,
                                            "deterministic": r.deterministic}

        seed_everything(r.seed + self.ctx.rank)
        self.geometry = resolve_geometry(cfg.data)
        self.train_ds = _build_dataset(cfg, "train", self.geometry)
        self.val_ds = _build_dataset(cfg, "val", self.geometry) if cfg.eval.val_every else None
        self.val_frames = self._load_val_frames() if self.val_ds is not None else None

        torch.manual_seed(r.seed)  # identical initial weights on every rank
        model = build_model(cfg.model.name, **cfg.model.options)
        if cfg.model.pretrained:
            load_pretrained(model, cfg.model.pretrained)
        model.to(self.device)
        self.model: nn.Module = model
        if self.ctx.distributed:
            ids = [self.device.index] if self.device.type == "cuda" else None
            # dla34's dead projections and erfnet's encoder classifier never get a gradient (``unused_parameters``)
            unused = bool(getattr(model, "unused_parameters", ()))
            self.model = nn.parallel.DistributedDataParallel(model, device_ids=ids, find_unused_parameters=unused)
        o = cfg.optim
        self.optimizer = torch.optim.Adam(model.parameters(), lr=o.lr, weight_decay=o.weight_decay)
        #: ``cosine`` steps the learning rate after every optimiser step, ``step`` after every epoch.
        self.per_step_schedule = o.schedule == "cosine"
        if self.per_step_schedule:
            # the loader's length: DistributedSampler(drop_last=False) gives each rank ceil(n / world) frames
            import math

            loader_len = math.ceil(math.ceil(len(self.train_ds) / self.ctx.world_size) / o.batch_size)
            per_epoch = min(o.max_steps_per_epoch or loader_len, loader_len)
            lam = _warmup_cosine(o.warmup_steps, o.epochs * per_epoch, o.min_lr_ratio)
            self.scheduler: Any = torch.optim.lr_scheduler.LambdaLR(self.optimizer, lam)
        else:
            self.scheduler = torch.optim.lr_scheduler.StepLR(self.optimizer, step_size=o.lr_step, gamma=o.lr_gamma)
        self.scaler = torch.amp.GradScaler(self.device.type, enabled=self.use_amp)
        self.sampler = DistributedSampler(self.train_ds, num_replicas=self.ctx.world_size, rank=self.ctx.rank,
                                          shuffle=True, seed=r.seed, drop_last=False)
        self.train_loader = DataLoader(self.train_ds, batch_size=o.batch_size, sampler=self.sampler,
                                       num_workers=cfg.data.workers, pin_memory=self.device.type == "cuda",
                                       drop_last=False, worker_init_fn=worker_init)
        self.epoch = 0  # epochs completed
        self.step = 0  # optimiser steps completed
        self.best_value: float | None = None
        self.best_epoch: int | None = None
        if resume:
            path = self.ckpt_dir / "last.pt" if resume is True else Path(resume)
            self._load_checkpoint(path)
        else:
            seed_everything(r.seed + self.ctx.rank)
            if self.ctx.is_main:
                self._start_run_folder()
        self._barrier()

    # -------------------------------------------------------------------------------- run folder
    def _start_run_folder(self) -> None:
        self.ckpt_dir.mkdir(parents=True, exist_ok=True)
        _write_text(self.out_dir / "config.json", json.dumps(self.cfg.to_dict(), indent=2) + "\n")
        self._write_run_json({})
        _write_text(self.metrics_path, "")

    def _write_run_json(self, extra: dict[str, Any]) -> None:
        from lanebench import __version__

        info = {
            **self.environment,
            "lanebench": __version__,
            "host": socket.gethostname(),
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "geometry": self.geometry.to_dict(),
            "train_frames": len(self.train_ds),
            "val_frames": 0 if self.val_ds is None else len(self.val_ds),
            "argv": sys.argv,
            **extra,
        }
        path = self.out_dir / "run.json"
        runs = json.loads(path.read_text(encoding="utf-8")) if path.is_file() and extra else []
        if isinstance(runs, dict):
            runs = [runs]
        runs.append(info)
        _write_text(path, json.dumps(runs if len(runs) > 1 else info, indent=2) + "\n")

    def _log(self, record: dict[str, Any]) -> None:
        if self.ctx.is_main:
            with open(self.metrics_path, "a", encoding="utf-8") as fh:
                fh.write(json.dumps(record, allow_nan=True) + "\n")

    def _load_val_frames(self) -> list[Any]:
        from lanebench.index import iter_index

        d = self.cfg.data
        if not d.val_index:
            raise ValueError("validation needs data.val_index (the ground-truth lanes of the validation frames); "
                             "set it, or eval.val_every=0 to train without validation")
        frames = {f.image_path: f for f in iter_index(d.val_index)}
        ds = self.val_ds
        assert ds is not None
        missing = [ds.image_path(i) for i in range(len(ds)) if ds.image_path(i) not in frames]
        if missing:
            raise ValueError(f"{len(missing)} validation frame(s) are not in {d.val_index}, e.g. {missing[0]!r}")
        return [frames[ds.image_path(i)] for i in range(len(ds))]

    # -------------------------------------------------------------------------------- checkpoints
    def _barrier(self) -> None:
        if self.ctx.distributed:
            dist.barrier()

    def _gather_rank_states(self) -> list[dict[str, Any]]:
        """Every rank's RNG states and the digest of its parameters (equal on all ranks under DDP)."""
        state = {"rng": capture_rng(), "digest": model_digest(_unwrap(self.model))}
        if not self.ctx.distributed:
            return [state]
        out: list[Any] = [None] * self.ctx.world_size
        dist.all_gather_object(out, state)
        return out

    def state_dict(self) -> dict[str, Any]:
        """The full training state (see the module docstring); RNG states of every rank are gathered."""
        return {
            "format": CHECKPOINT_FORMAT,
            "version": CHECKPOINT_VERSION,
            "config": self.cfg.to_dict(),
            "geometry": self.geometry.to_dict(),
            "model_name": self.cfg.model.name,
            "model_options": dict(self.cfg.model.options),
            "model": _unwrap(self.model).state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "scheduler": self.scheduler.state_dict(),
            "scaler": self.scaler.state_dict(),
            **_split_rank_states(self._gather_rank_states()),
            "epoch": self.epoch,
            "step": self.step,
            "world_size": self.ctx.world_size,
            "best": {"metric": "f1", "value": self.best_value, "epoch": self.best_epoch},
            "environment": self.environment,
        }

    def _save_checkpoint(self, improved: bool) -> None:
        state = self.state_dict()  # collective: every rank takes part
        if self.ctx.is_main:
            self.ckpt_dir.mkdir(parents=True, exist_ok=True)
            last = self.ckpt_dir / "last.pt"
            _atomic_torch_save(state, last)
            if self.cfg.run.keep_epoch_checkpoints:
                _atomic_copy(last, self.ckpt_dir / f"epoch_{self.epoch:04d}.pt")
            if improved:
                _atomic_copy(last, self.ckpt_dir / "best.pt")
        self._barrier()

    def _load_checkpoint(self, path: Path) -> None:
        from .registry import read_checkpoint

        ckpt = read_checkpoint(path)  # one error line for anything that is not a checkpoint
        if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(f"{path} is not a lanebench training checkpoint (no format {CHECKPOINT_FORMAT!r}); "
                             "to start from other weights use model.pretrained")
        # under the per-step cosine schedule the epoch count shapes every step's learning rate: not free there
        free = RESUME_FREE_KEYS - ({"optim.epochs"} if self.per_step_schedule else set())
        changed = [k for k in _diff_keys(self.cfg.to_dict(), ckpt["config"]) if k not in free]
        if changed and self.ctx.is_main:
            print(f"lanebench train: resuming with changed config keys {changed}; the run will not continue "
                  "exactly", file=sys.stderr)
        # a checkpoint older than the environment record compares as all-unknown, so it warns too; the config is
        # compared key by key above (extending optim.epochs is a legitimate resume), not by its hash
        env_changes = compare_environments(ckpt.get("environment", {}), self.environment, ignore=("config_sha256",))
        if env_changes and self.ctx.is_main:
            print("lanebench train: warning: resuming under a different environment; the result may differ from "
                  "an uninterrupted run's (" + "; ".join(env_changes) + ")", file=sys.stderr)
        _unwrap(self.model).load_state_dict(ckpt["model"])
        self.optimizer.load_state_dict(ckpt["optimizer"])
        self.scheduler.load_state_dict(ckpt["scheduler"])
        self.scaler.load_state_dict(ckpt["scaler"])
        self.epoch = int(ckpt["epoch"])
        self.step = int(ckpt["step"])
        self.best_value = ckpt["best"]["value"]
        self.best_epoch = ckpt["best"]["epoch"]
        rngs = ckpt["rng"]
        restore_rng(rngs[self.ctx.rank] if len(rngs) == self.ctx.world_size else rngs[0])
        if self.ctx.is_main:
            # drop what the interrupted run logged after its last checkpoint
            kept = [r for r in read_metrics(self.metrics_path) if int(r.get("epoch", 0)) <= self.epoch]
            _write_text(self.metrics_path, "".join(json.dumps(r) + "\n" for r in kept))
            self._write_run_json({"resumed_from": str(path), "resumed_at_epoch": self.epoch,
                                  "changed_keys": changed, "environment_changes": env_changes})

    # -------------------------------------------------------------------------------- training
    def _autocast(self) -> Any:
        if self.use_amp:
            return torch.autocast(device_type="cuda", dtype=torch.float16)
        return nullcontext()

    def train_epoch(self, epoch: int) -> dict[str, Any]:
        """Run training epoch ``epoch`` (1-based) and return its mean losses."""
        from tqdm import tqdm

        cfg = self.cfg
        self.model.train()
        self.sampler.set_epoch(epoch)
        self.train_ds.set_epoch(epoch)
        limit = cfg.optim.max_steps_per_epoch or len(self.train_loader)
        sums: dict[str, torch.Tensor] = {}
        n = 0
        lr = self.optimizer.param_groups[0]["lr"]
        bar = tqdm(total=min(limit, len(self.train_loader)), desc=f"epoch {epoch}/{cfg.optim.epochs}",
                   unit="step", disable=not (cfg.run.progress and self.ctx.is_main), file=sys.stderr,
                   dynamic_ncols=True, leave=False)
        t0 = time.perf_counter()
        for i, batch in enumerate(self.train_loader):
            if i >= limit:
                break
            batch = _to_device(batch, self.device)
            with self._autocast():
                outputs = self.model(batch["image"])
            loss, parts = laneaf_loss(outputs, batch, loss_type=cfg.optim.loss_type, pos_weight=cfg.optim.pos_weight)
            self.optimizer.zero_grad(set_to_none=True)
            self.scaler.scale(loss).backward()
            self.scaler.step(self.optimizer)
            self.scaler.update()
            self.step += 1
            n += 1
            if self.per_step_schedule:
                lr = self.optimizer.param_groups[0]["lr"]  # the rate this step used
                self.scheduler.step()
            values = {"loss": loss.detach(), **{k: v.detach() for k, v in parts.items()}}
            for k, v in values.items():
                sums[k] = sums.get(k, torch.zeros((), device=self.device)) + v.float()
            if self.step % cfg.run.log_every == 0:
                now = {k: float(v) for k, v in values.items()}
                self._log({"event": "train", "epoch": epoch, "step": self.step, "lr": lr, **now})
                bar.set_postfix(loss=f"{now['loss']:.4f}", refresh=False)
            bar.update(1)
        bar.close()
        totals = torch.stack([sums[k] for k in sorted(sums)]) if sums else torch.zeros(0, device=self.device)
        count = torch.tensor([float(n)], device=self.device)
        if self.ctx.distributed:
            dist.all_reduce(totals)
            dist.all_reduce(count)
        means = {k: float(v) / max(float(count), 1.0) for k, v in zip(sorted(sums), totals.tolist(), strict=True)}
        return {"epoch": epoch, "steps": n, "lr": lr, "time_s": time.perf_counter() - t0,
                **{f"train_{k}": v for k, v in means.items()}}

    def validate(self, epoch: int) -> dict[str, Any]:
        """Decode the validation frames, score them with the benchmark's evaluator; every rank returns the same.

        Each rank scores its own frames into a :class:`lanebench.torch_metric.LaneMetric` (the evaluator's
        per-image partial results, synced over the process group and merged in dataset order), so the numbers are
        those of one offline ``lanebench.evaluate`` call on all the validation frames, exactly.
        """
        import inspect

        from tqdm import tqdm

        from lanebench.benchmarks import hook, module_of
        from lanebench.torch_metric import LaneMetric

        from .inference import Predictor

        assert self.val_ds is not None and self.val_frames is not None
        cfg = self.cfg
        n = len(self.val_ds)
        if cfg.eval.val_max_frames:
            n = min(n, cfg.eval.val_max_frames)
        mine = list(range(self.ctx.rank, n, self.ctx.world_size))
        loader = DataLoader(Subset(self.val_ds, mine), batch_size=cfg.optim.batch_size, shuffle=False,
                            num_workers=cfg.data.workers, pin_memory=self.device.type == "cuda",
                            worker_init_fn=worker_init)
        predictor = Predictor(_unwrap(self.model), self.geometry, dataset=cfg.data.dataset, device=self.device,
                              amp=self.use_amp, fg_thresh=cfg.eval.fg_thresh, err_thresh=cfg.eval.err_thresh,
                              min_rows=cfg.eval.min_rows or None)
        pixel = torch.zeros(3, dtype=torch.float64)  # tp, fp, fn of the original's pixel F1 at 0.5
        loss_sum = torch.zeros(1, dtype=torch.float64)
        thresholds = (cfg.eval.iou_threshold,)
        evaluate_params = inspect.signature(module_of(cfg.data.dataset, "evaluator").evaluate).parameters
        params: dict[str, Any] = {"iou_thresholds": thresholds} if "iou_thresholds" in evaluate_params else {}
        sizes = {tuple(f.image_size) for f in self.val_frames}
        if "image_size" in evaluate_params and len(sizes) == 1:
            # an evaluator that draws on one canvas (CULane's -r/-c) draws on the validation frames' own size, so
            # own data of another size (lanebench export --to culane) is not cut to the benchmark's default canvas
            (params["image_size"],) = sizes
        metric = LaneMetric(cfg.data.dataset, **params)
        metric = metric.to(self.device)  # nccl syncs CUDA tensors only
        for batch in tqdm(loader, desc=f"validate {epoch}", unit="batch", leave=False, file=sys.stderr,
                          disable=not (cfg.run.progress and self.ctx.is_main)):
            outputs = predictor.forward(batch["image"])
            mask = batch["mask"].to(self.device)
            targets = {"mask": mask, "vaf": batch["vaf"].to(self.device), "haf": batch["haf"].to(self.device)}
            loss, _ = laneaf_loss(outputs, targets, loss_type=cfg.optim.loss_type, pos_weight=cfg.optim.pos_weight,
                                  mask_logits=False)
            loss_sum += float(loss) * len(batch["index"])
            pred = torch.sigmoid(outputs["hm"].float()) > 0.5
            valid = mask != 255
            gt = (mask == 1) & valid
            pixel += torch.tensor([float((pred & gt).sum()), float((pred & ~gt & valid).sum()),
                                   float((~pred & gt).sum())], dtype=torch.float64)
            index = [int(i) for i in batch["index"]]
            frames = [self.val_frames[i] for i in index]
            metric.update(predictor.frames_from_outputs(outputs, frames), frames, indexes=index)
        totals = torch.cat([pixel, loss_sum]).to(self.device)  # nccl reduces CUDA tensors only
        if self.ctx.distributed:
            dist.all_reduce(totals)
        tp, fp, fn, loss_total = totals.tolist()
        record: dict[str, Any] = {"epoch": epoch, "frames": n, "val_loss": loss_total / max(n, 1),
                                  "pixel_f1": 2 * tp / max(2 * tp + fp + fn, 1.0)}
        result = metric.result()  # collective: every rank gets the merged result of all ranks' frames
        record.update(hook(cfg.data.dataset, "evaluator", "result_metrics")(result, iou_thresholds=thresholds))
        return record

    def fit(self) -> TrainResult:
        """Train from the current epoch to ``optim.epochs``; return the run's summary."""
        cfg = self.cfg
        try:
            while self.epoch < cfg.optim.epochs:
                epoch = self.epoch + 1
                rec = self.train_epoch(epoch)
                self._log({"event": "epoch", **rec})
                improved = False
                every = cfg.eval.val_every
                if self.val_ds is not None and every and (epoch % every == 0 or epoch == cfg.optim.epochs):
                    val = self.validate(epoch)
                    value = val.get("f1")
                    improved = value is not None and (self.best_value is None or value > self.best_value)
                    if improved:
                        self.best_value, self.best_epoch = float(value), epoch
                    self._log({"event": "val", **val, "best": improved})
                    rec["val"] = val
                if not self.per_step_schedule:
                    self.scheduler.step()
                self.epoch = epoch
                self._save_checkpoint(improved)
                for cb in self.callbacks:
                    cb(self, epoch, rec)
            result = TrainResult(str(self.out_dir), self.epoch, self.step, "f1", self.best_value, self.best_epoch,
                                 str(self.ckpt_dir / "last.pt"),
                                 str(self.ckpt_dir / "best.pt") if self.best_epoch is not None else None,
                                 read_metrics(self.metrics_path) if self.ctx.is_main else [])
            return result
        finally:
            if self.ctx.owns_group and dist.is_initialized():
                dist.destroy_process_group()


def train(cfg: TrainConfig, *, resume: bool | str | os.PathLike[str] = False,
          callbacks: Sequence[EpochCallback] = ()) -> TrainResult:
    """Build a :class:`Trainer` and run it to the end (``lanebench train``)."""
    return Trainer(cfg, resume=resume, callbacks=callbacks).fit()
