"""The latency protocol shared by ``lanebench reproduce``, ``lanebench predict`` and ``lanebench profile``.

Papers' FPS figures are rarely comparable: some time the batched forward, some include decoding, few say whether
the GPU was synchronised, how many warm-up passes ran or which statistic they print.  lanebench times one way:

* **batch 1**, the input a detector sees in deployment (``profile --batch`` may ask for more; the record says so);
* ``warmup`` untimed iterations first (cuDNN autotuning, allocator, caches);
* the device is **synchronised before every clock read** (``torch.cuda.synchronize`` on CUDA), so a stage's time is
  the time its work took, not the time it took to queue;
* the **median and the 90th percentile** of ``runs`` timed iterations (the mean hides the tail, the minimum flatters);
* the **stages are timed separately**: ``network`` (the forward pass) and ``decode + write`` (fields to the host,
  the affinity-field decoder, the lane writer and the native prediction file), since papers mix them;
* next to the numbers: the device and its name, the precision, the CPU thread count and the input size.

>>> import torch
>>> report = time_stages([("network", lambda x: x * 2), ("decode + write", lambda y: y.sum())],
...                      torch.ones(1, 3, 8, 8), warmup=1, runs=3)
>>> [s.name for s in report.stages], len(report.stage("network").times_ms), report.input_size
(['network', 'decode + write'], 3, (8, 8))
"""

from __future__ import annotations

import os
import platform
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

__all__ = ["DEFAULT_RUNS", "DEFAULT_WARMUP", "LatencyReport", "StageTimes", "device_name", "predictor_latency",
           "sync", "time_stages"]

#: Defaults of the protocol (``--warmup`` / ``--latency-runs`` of the commands).
DEFAULT_WARMUP = 5
DEFAULT_RUNS = 20


def sync(device: torch.device | str) -> None:
    """Wait for the device's queued work (``torch.cuda.synchronize`` on CUDA; nothing to wait for on the CPU)."""
    device = torch.device(device)
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def device_name(device: torch.device | str) -> str:
    """The hardware's name: the GPU's (``torch.cuda.get_device_name``) or the CPU model (``/proc/cpuinfo``)."""
    device = torch.device(device)
    if device.type == "cuda":
        return torch.cuda.get_device_name(device)
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
            for line in fh:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "cpu"


@dataclass(frozen=True)
class StageTimes:
    """The timed iterations of one stage, in milliseconds."""

    name: str
    times_ms: tuple[float, ...]

    @property
    def median(self) -> float:
        return float(np.median(self.times_ms))

    @property
    def p90(self) -> float:
        """90th percentile (linear interpolation between order statistics, numpy's default)."""
        return float(np.percentile(self.times_ms, 90))

    def to_dict(self) -> dict[str, Any]:
        return {"median_ms": self.median, "p90_ms": self.p90, "runs_ms": list(self.times_ms)}


@dataclass(frozen=True)
class LatencyReport:
    """Per-stage latency measured with the protocol of this module, and the conditions it was measured under."""

    stages: tuple[StageTimes, ...]
    device: str
    device_name: str
    precision: str
    threads: int
    input_size: tuple[int, int]
    batch: int
    warmup: int
    runs: int

    def stage(self, name: str) -> StageTimes:
        """The stage called ``name`` (KeyError naming the stages)."""
        for s in self.stages:
            if s.name == name:
                return s
        raise KeyError(f"no stage {name!r}; the stages are {', '.join(s.name for s in self.stages)}")

    @property
    def total_median(self) -> float:
        """Median of the per-iteration sum over the stages (not the sum of the medians)."""
        return float(np.median(np.sum([s.times_ms for s in self.stages], axis=0)))

    def conditions(self) -> str:
        """One line: batch, input, precision, device, threads, warm-up and runs."""
        h, w = self.input_size
        return (f"batch {self.batch}, input {w}x{h}, {self.precision}, {self.device} ({self.device_name}), "
                f"{self.threads} CPU thread{'s' if self.threads != 1 else ''}, {self.warmup} warm-up, "
                f"{self.runs} runs, synchronised")

    def format(self) -> str:
        """A small table: median and p90 per stage, their per-iteration total, FPS, and the conditions."""
        lines = [f"latency ({self.conditions()})", f"  {'stage':<16} {'median ms':>10} {'p90 ms':>10}"]
        for s in self.stages:
            lines.append(f"  {s.name:<16} {s.median:>10.2f} {s.p90:>10.2f}")
        if len(self.stages) > 1:
            total = np.sum([s.times_ms for s in self.stages], axis=0)
            lines.append(f"  {'total':<16} {float(np.median(total)):>10.2f} {float(np.percentile(total, 90)):>10.2f}")
        med = self.total_median
        lines.append(f"  FPS (1000 / median total) {1000.0 / med:.1f}" if med > 0 else "  FPS -")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable record (stages by name)."""
        return {"protocol": "lanebench latency v1", "batch": self.batch, "warmup": self.warmup, "runs": self.runs,
                "synchronised": True, "device": self.device, "device_name": self.device_name,
                "precision": self.precision, "threads": self.threads, "input_size": list(self.input_size),
                "stages": {s.name: s.to_dict() for s in self.stages}, "total_median_ms": self.total_median}


def time_stages(stages: Sequence[tuple[str, Callable[[Any], Any]]], x: torch.Tensor, *,
                warmup: int = DEFAULT_WARMUP, runs: int = DEFAULT_RUNS, device: torch.device | str | None = None,
                precision: str = "float32") -> LatencyReport:
    """Run the chain ``stages`` (each function takes the previous one's output, the first takes ``x``)
    ``warmup + runs`` times and time every stage, synchronising the device before each clock read.

    Parameters
    ----------
    stages:
        ``(name, function)`` pairs, in order.
    x:
        The input, ``(B, 3, H, W)``; its batch and spatial size are recorded.
    warmup, runs:
        Untimed and timed iterations (``runs >= 1``, ``warmup >= 0``).
    device:
        The device to synchronise (default: ``x``'s).
    precision:
        What the stages compute in, recorded as given (``float32``, ``float16 autocast``, ...).
    """
    if runs < 1 or warmup < 0:
        raise ValueError(f"need runs >= 1 and warmup >= 0, got runs={runs}, warmup={warmup}")
    if not stages:
        raise ValueError("no stages to time")
    dev = torch.device(device) if device is not None else x.device
    times: dict[str, list[float]] = {name: [] for name, _ in stages}
    for i in range(warmup + runs):
        value: Any = x
        for name, fn in stages:
            sync(dev)
            t0 = time.perf_counter()
            value = fn(value)
            sync(dev)
            t1 = time.perf_counter()
            if i >= warmup:
                times[name].append(1000.0 * (t1 - t0))
    return LatencyReport(
        stages=tuple(StageTimes(name, tuple(times[name])) for name, _ in stages), device=str(dev),
        device_name=device_name(dev), precision=precision, threads=torch.get_num_threads(),
        input_size=(int(x.shape[-2]), int(x.shape[-1])), batch=int(x.shape[0]), warmup=warmup, runs=runs)


def predictor_latency(predictor: Any, image: torch.Tensor, frame: Any, *, warmup: int = DEFAULT_WARMUP,
                      runs: int = DEFAULT_RUNS) -> LatencyReport:
    """The latency protocol on a :class:`~lanebench.baselines.laneaf.inference.Predictor`: stage ``network``
    (the forward pass, the input already on the device) and stage ``decode + write`` (``fg``/HAF/VAF to the host,
    the decoder, the benchmark's lane writer and its native prediction file, written into a temporary folder).

    ``image`` is one network input ``(3, H, W)`` (or ``(1, 3, H, W)``), ``frame`` the frame it shows.
    """
    from lanebench.baselines.laneaf.inference import write_predictions

    x = image if image.dim() == 4 else image.unsqueeze(0)
    if x.shape[0] != 1:
        raise ValueError(f"the latency protocol runs batch 1, got a batch of {x.shape[0]}")
    x = x.to(predictor.device)
    with tempfile.TemporaryDirectory(prefix="lanebench-latency-") as tmp:
        out = os.path.join(tmp, "pred")

        def decode_write(outputs: Mapping[str, torch.Tensor]) -> Any:
            preds = predictor.to_frames(predictor.decode(outputs), [frame], run_times=[0.0])
            return write_predictions(predictor.dataset, preds, out, gt_frames=[frame])

        precision = "float16 autocast" if predictor.amp else "float32"
        return time_stages([("network", predictor.forward), ("decode + write", decode_write)], x,
                           warmup=warmup, runs=runs, device=predictor.device, precision=precision)
