"""Model size, convolution MACs and forward latency.

MACs are counted with forward hooks, one multiply-accumulate per weight tap that touches an output (bias adds,
BN, activations, pooling and the bilinear sampling are not counted):

* ``nn.Conv2d``: ``out.numel() * in_channels/groups * kh * kw`` (DCN offset/mask convolutions included);
* :class:`~lanebench.baselines.laneaf.dcn.DCN`: the same formula for its deformable product;
* ``nn.ConvTranspose2d``: ``in.numel() * out_channels/groups * kh * kw``.

This is the counting behind the figures in ``../shared/specs/laneaf.md`` section 4 (DLA-34 at 1x3x288x832: 29.95 G,
of which conv 23.44 incl. 2.13 in the offset convs, DCN product 6.49, deconv 0.02; ERFNet 19.50 G; ENet 2.02 G).
Latency is the wall time of ``model(x)`` in eval mode under ``torch.inference_mode``, timed with the protocol of
:mod:`lanebench.baselines.laneaf.latency` (warm-up, ``torch.cuda.synchronize`` before every clock read on CUDA,
median and 90th percentile, the device name, precision, thread count and input size recorded).
"""

from __future__ import annotations

import statistics
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from typing import Any

import torch
from torch import Tensor, nn

from .dcn import DCN
from .registry import build_model

__all__ = ["LatencyStats", "MacCount", "ProfileResult", "count_macs", "count_parameters", "measure_latency",
           "profile_model"]


def count_parameters(model: nn.Module, *, trainable_only: bool = False) -> int:
    """Number of unique parameter elements (shared parameters count once, as ``model.parameters()`` yields them)."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad or not trainable_only)


@dataclass(frozen=True)
class MacCount:
    """Hook-counted MACs of one forward: by kind (``conv``, ``dcn``, ``deconv``) and by top-level child module."""

    by_kind: dict[str, int]
    by_module: dict[str, int]
    offset_conv: int

    @property
    def total(self) -> int:
        return sum(self.by_kind.values())


def _conv_macs(module: nn.Module, inp: Tensor, out: Tensor) -> tuple[str, int] | None:
    if isinstance(module, DCN):
        kh, kw = module.kernel_size
        return "dcn", out.numel() * module.in_channels * kh * kw
    if isinstance(module, nn.Conv2d):
        kh, kw = module.kernel_size
        return "conv", out.numel() * (module.in_channels // module.groups) * kh * kw
    if isinstance(module, nn.ConvTranspose2d):
        kh, kw = module.kernel_size
        return "deconv", inp.numel() * (module.out_channels // module.groups) * kh * kw
    return None


@contextmanager
def _hooks(model: nn.Module, fn: Callable[[str, nn.Module, Tensor, Tensor], None]) -> Iterator[None]:
    handles = []
    for name, module in model.named_modules():
        if isinstance(module, DCN | nn.Conv2d | nn.ConvTranspose2d):
            handles.append(module.register_forward_hook(
                lambda m, args, out, name=name: fn(name, m, args[0], out)))
    try:
        yield
    finally:
        for h in handles:
            h.remove()


def count_macs(model: nn.Module, x: Tensor) -> MacCount:
    """Run ``model(x)`` once (eval, no grad) and count the MACs of its convolutions (see the module docstring)."""
    return _count_macs(model, x)[0]


def _count_macs(model: nn.Module, x: Tensor) -> tuple[MacCount, Any]:
    by_kind = {"conv": 0, "dcn": 0, "deconv": 0}
    by_module: dict[str, int] = {}
    offset = [0]

    def record(name: str, module: nn.Module, inp: Tensor, out: Tensor) -> None:
        kind_macs = _conv_macs(module, inp, out)
        if kind_macs is None:
            return
        kind, macs = kind_macs
        by_kind[kind] += macs
        top = name.split(".", 1)[0]
        by_module[top] = by_module.get(top, 0) + macs
        if name.endswith("conv_offset_mask"):
            offset[0] += macs

    was_training = model.training
    model.eval()
    try:
        with _hooks(model, record), torch.inference_mode():
            outputs = model(x)
    finally:
        model.train(was_training)
    return MacCount(by_kind, by_module, offset[0]), outputs


@dataclass(frozen=True)
class LatencyStats:
    """Forward wall times in milliseconds, measured with the shared latency protocol
    (:mod:`lanebench.baselines.laneaf.latency`), and the conditions they were measured under."""

    times_ms: tuple[float, ...]
    device: str
    threads: int
    warmup: int
    device_name: str = ""
    precision: str = "float32"
    input_size: tuple[int, int] | None = None
    batch: int = 1

    @property
    def median(self) -> float:
        return statistics.median(self.times_ms)

    @property
    def p90(self) -> float:
        """90th percentile (as :class:`lanebench.baselines.laneaf.latency.StageTimes`)."""
        from .latency import StageTimes

        return StageTimes("network", self.times_ms).p90

    @property
    def min(self) -> float:
        return min(self.times_ms)

    @property
    def mean(self) -> float:
        return statistics.fmean(self.times_ms)


def measure_latency(model: nn.Module, x: Tensor, *, warmup: int = 2, repeats: int = 10,
                    autocast: bool = False) -> LatencyStats:
    """Time ``repeats`` forwards of ``model`` on ``x`` (eval, inference mode) after ``warmup`` untimed ones, with
    the latency protocol of :func:`lanebench.baselines.laneaf.latency.time_stages` (device synchronised before
    every clock read).

    ``autocast`` runs the forward under ``torch.autocast`` (float16 on CUDA, bfloat16 on CPU).
    """
    from .latency import time_stages

    if repeats < 1 or warmup < 0:
        raise ValueError(f"need repeats >= 1 and warmup >= 0, got {repeats}, {warmup}")
    device = x.device
    was_training = model.training
    model.eval()
    dtype = torch.float16 if device.type == "cuda" else torch.bfloat16
    precision = f"{str(dtype).removeprefix('torch.')} autocast" if autocast else "float32"
    try:
        with torch.inference_mode(), torch.autocast(device.type, dtype=dtype, enabled=autocast):
            report = time_stages([("network", model)], x, warmup=warmup, runs=repeats, precision=precision)
    finally:
        model.train(was_training)
    return LatencyStats(report.stage("network").times_ms, report.device, report.threads, warmup,
                        device_name=report.device_name, precision=precision, input_size=report.input_size,
                        batch=report.batch)


@dataclass(frozen=True)
class ProfileResult:
    """What ``lanebench profile`` reports for one model and input size."""

    model: str
    input_shape: tuple[int, int, int, int]
    output_shapes: dict[str, tuple[int, ...]]
    parameters: int
    macs: MacCount
    latency: LatencyStats | None = None
    config: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable view (MACs as integers, latency in ms)."""
        out = {"model": self.model, "input_shape": list(self.input_shape), "config": dict(self.config),
               "output_shapes": {k: list(v) for k, v in self.output_shapes.items()}, "parameters": self.parameters,
               "macs": {"total": self.macs.total, **asdict(self.macs)}, "latency_ms": None}
        if self.latency is not None:
            lat = self.latency
            out["latency_ms"] = {"median": lat.median, "p90": lat.p90, "min": lat.min, "mean": lat.mean,
                                 "runs": list(lat.times_ms), "device": lat.device, "device_name": lat.device_name,
                                 "precision": lat.precision, "threads": lat.threads, "warmup": lat.warmup,
                                 "batch": lat.batch, "synchronised": True,
                                 "input_size": list(lat.input_size) if lat.input_size else None}
        return out

    def format(self) -> str:
        """A readable multi-line report."""
        g = 1e9
        m = self.macs
        kinds = f"conv {m.by_kind['conv'] / g:.2f} G"
        if m.by_kind["dcn"]:
            kinds += f" (offset/mask convs {m.offset_conv / g:.2f} G), DCN product {m.by_kind['dcn'] / g:.2f} G"
        kinds += f", deconv {m.by_kind['deconv'] / g:.2f} G"
        mods = ", ".join(f"{k} {v / g:.2f}" for k, v in m.by_module.items())
        shapes = ", ".join(f"{k} {'x'.join(map(str, v))}" for k, v in self.output_shapes.items())
        cfg = ", ".join(f"{k}={v!r}" for k, v in self.config.items()) or "defaults"
        lines = [
            f"model        {self.model} ({cfg})",
            f"input        {'x'.join(map(str, self.input_shape))}",
            f"outputs      {shapes}",
            f"parameters   {self.parameters:,}",
            f"conv MACs    {m.total / g:.2f} G per forward: {kinds}",
            f"  by module  {mods} (G)",
        ]
        if self.latency is not None:
            lat = self.latency
            lines.append(f"latency      median {lat.median:.1f} ms, p90 {lat.p90:.1f} ms, min {lat.min:.1f} ms, "
                         f"mean {lat.mean:.1f} ms ({len(lat.times_ms)} runs after {lat.warmup} warm-up, batch "
                         f"{lat.batch}, {lat.precision}, {lat.device} ({lat.device_name}), {lat.threads} CPU threads, "
                         "synchronised)")
        return "\n".join(lines)


def profile_model(name: str, input_hw: tuple[int, int], *, batch: int = 1, device: str | torch.device = "cpu",
                  latency: bool = True, warmup: int = 2, repeats: int = 10, autocast: bool = False,
                  seed: int = 0, **cfg: Any) -> ProfileResult:
    """Build ``name`` with ``cfg``, count parameters and MACs, and optionally time the forward.

    The input is seeded standard-normal noise of shape ``(batch, 3, H, W)``.
    """
    h, w = input_hw
    if batch < 1 or h < 1 or w < 1:
        raise ValueError(f"batch and input size must be positive, got batch={batch}, input={h}x{w}")
    try:
        dev = torch.device(device)
    except RuntimeError as exc:
        raise ValueError(f"bad device {device!r}: {exc}") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device {device!r} requested but CUDA is not available")
    model = build_model(name, **cfg).to(dev)
    gen = torch.Generator().manual_seed(seed)
    x = torch.randn(batch, 3, h, w, generator=gen).to(dev)
    macs, outputs = _count_macs(model, x)
    shapes = {k: tuple(v.shape) for k, v in outputs.items()}
    lat = measure_latency(model, x, warmup=warmup, repeats=repeats, autocast=autocast) if latency else None
    return ProfileResult(name, (batch, 3, h, w), shapes, count_parameters(model), macs, lat, dict(cfg))
