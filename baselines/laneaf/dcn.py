"""Modulated deformable convolution (DCNv2) without compiled extensions.

Zhu et al., "Deformable ConvNets v2: More Deformable, Better Results", CVPR 2019.

LaneAF's DLA-34 neck uses lbin/DCNv2's ``DCN`` (a CUDA/C++ extension that no longer builds against current PyTorch,
see ``../shared/specs/laneaf.md`` section 6).  This module reproduces it in plain PyTorch:

* :func:`deform_conv2d` -- the operator, with the signature and tensor layouts of
  ``torchvision.ops.deform_conv2d``: ``offset`` is ``(B, 2*G*kh*kw, Ho, Wo)`` with the ``(dy, dx)`` pair of tap
  ``k = i*kw + j`` of offset group ``g`` in channels ``g*2*kh*kw + 2*k`` and ``... + 2*k + 1`` (the layout of
  lbin/DCNv2 ``dmcn_im2col`` and of torchvision), ``mask`` is ``(B, G*kh*kw, Ho, Wo)``.
* :class:`DCN` -- the module, with lbin/DCNv2's parameter layout (``weight``, ``bias``, ``conv_offset_mask``) so the
  released LaneAF checkpoints load strictly.  As in lbin/DCNv2 ``DCN.forward``, the offset/mask convolution's output
  is chunked into ``o1, o2, m``, ``offset = cat(o1, o2)`` and ``mask = sigmoid(m)``.

Sampling is bilinear with zero padding: a tap at ``(py, px)`` reads the four neighbours ``floor(p)``,
``floor(p) + 1``, each contributing zero when it lies outside the image.  That is exactly lbin/DCNv2's
``dmcn_im2col_bilinear`` (which also returns 0 for ``p <= -1`` or ``p >= size``, where all four neighbours are
outside).  The pure path gathers all taps with one ``F.grid_sample`` call (``align_corners=True``, so normalised
coordinates map back to pixel centres) and contracts the sampled columns with the weight in one ``matmul``.

When ``torchvision.ops.deform_conv2d`` is importable it is used instead (``impl="auto"``); it implements the same
operator with compiled CPU and CUDA kernels.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Literal

import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torch.nn.modules.utils import _pair

__all__ = ["DCN", "DcnImpl", "deform_conv2d", "resolve_impl", "torchvision_deform_conv2d"]

DcnImpl = Literal["auto", "torch", "torchvision"]
_IMPLS = ("auto", "torch", "torchvision")


@functools.cache
def torchvision_deform_conv2d() -> Callable[..., Tensor] | None:
    """``torchvision.ops.deform_conv2d`` when torchvision imports and its compiled op loads, else ``None``."""
    try:
        from torchvision.ops import deform_conv2d as tv_deform_conv2d
    except Exception:  # noqa: BLE001 - a broken torchvision build (e.g. a CUDA wheel on CPU torch) raises anything
        return None
    return tv_deform_conv2d


def resolve_impl(impl: str) -> Literal["torch", "torchvision"]:
    """Turn ``"auto"`` into the implementation that will run; raise ``ValueError`` for an unusable choice."""
    if impl not in _IMPLS:
        raise ValueError(f"DCN impl must be one of {_IMPLS}, got {impl!r}")
    if impl == "torch":
        return "torch"
    available = torchvision_deform_conv2d() is not None
    if impl == "torchvision" and not available:
        raise ValueError("DCN impl 'torchvision' requested but torchvision.ops.deform_conv2d is not importable")
    return "torchvision" if available else "torch"


def deform_conv2d(
    input: Tensor,
    offset: Tensor,
    weight: Tensor,
    bias: Tensor | None = None,
    stride: int | tuple[int, int] = 1,
    padding: int | tuple[int, int] = 0,
    dilation: int | tuple[int, int] = 1,
    mask: Tensor | None = None,
) -> Tensor:
    """Modulated deformable 2-D convolution in pure PyTorch (same contract as ``torchvision.ops.deform_conv2d``).

    Parameters
    ----------
    input : Tensor of shape (B, C, H, W)
    offset : Tensor of shape (B, 2*G*kh*kw, Ho, Wo)
        Per-tap ``(dy, dx)`` displacements in pixels, interleaved per tap; ``G`` offset groups split ``C``.
    weight : Tensor of shape (O, C, kh, kw)
        Only ``groups=1`` weights are supported.
    bias : Tensor of shape (O,), optional
    stride, padding, dilation : int or (int, int)
    mask : Tensor of shape (B, G*kh*kw, Ho, Wo), optional
        Modulation scalar per tap (already passed through the sigmoid); ``None`` means 1 (DCNv1).

    Returns
    -------
    Tensor of shape (B, O, Ho, Wo), with ``input``'s dtype (float16 / bfloat16 inputs are computed in float32)
        ``out[b, o, y, x] = bias[o] + sum_{c, k} weight[o, c, k] * mask[b, g(c), k, y, x] *
        bilinear(input[b, c], y*sh - ph + i*dh + dy, x*sw - pw + j*dw + dx)`` with zero outside the image.

    Examples
    --------
    >>> x = torch.randn(1, 2, 5, 6, dtype=torch.float64)
    >>> w = torch.randn(3, 2, 3, 3, dtype=torch.float64)
    >>> zero = torch.zeros(1, 18, 5, 6, dtype=torch.float64)
    >>> torch.allclose(deform_conv2d(x, zero, w, padding=1), F.conv2d(x, w, padding=1))
    True
    """
    sh, sw = _pair(stride)
    ph, pw = _pair(padding)
    dh, dw = _pair(dilation)
    if input.dim() != 4 or weight.dim() != 4 or offset.dim() != 4:
        raise ValueError(f"input, offset and weight must be 4-D, got {input.dim()}, {offset.dim()}, {weight.dim()}")
    b, c, h, w = input.shape
    o, cw, kh, kw = weight.shape
    if cw != c:
        raise ValueError(f"weight has {cw} input channels but input has {c} (grouped weights are not supported)")
    k = kh * kw
    ho = (h + 2 * ph - (dh * (kh - 1) + 1)) // sh + 1
    wo = (w + 2 * pw - (dw * (kw - 1) + 1)) // sw + 1
    if ho <= 0 or wo <= 0:
        raise ValueError(f"input {h}x{w} is too small for kernel {kh}x{kw} with padding {ph},{pw}")
    if offset.shape[0] != b or offset.shape[2:] != (ho, wo) or offset.shape[1] % (2 * k):
        raise ValueError(f"offset must have shape ({b}, 2*G*{k}, {ho}, {wo}), got {tuple(offset.shape)}")
    g = offset.shape[1] // (2 * k)
    if c % g:
        raise ValueError(f"{c} input channels cannot be split into {g} offset groups")
    if mask is not None and (mask.shape[0] != b or mask.shape[1] != g * k or mask.shape[2:] != (ho, wo)):
        raise ValueError(f"mask must have shape ({b}, {g * k}, {ho}, {wo}), got {tuple(mask.shape)}")
    if bias is not None and bias.shape != (o,):
        raise ValueError(f"bias must have shape ({o},), got {tuple(bias.shape)}")

    # Sampling positions in input pixels, laid out (B, G, K, Ho, Wo).  Half-precision coordinates would be off by up
    # to 1/8 px at x ~ 200, so reduced-precision inputs are sampled in float32 (the result keeps the input's dtype).
    out_dtype, dev = input.dtype, input.device
    dt = torch.promote_types(out_dtype, torch.float32)
    off = offset.to(dt).view(b, g, k, 2, ho, wo)
    base_y = torch.arange(ho, device=dev, dtype=dt) * sh - ph
    base_x = torch.arange(wo, device=dev, dtype=dt) * sw - pw
    tap_y = (torch.arange(kh, device=dev, dtype=dt) * dh).repeat_interleave(kw)
    tap_x = (torch.arange(kw, device=dev, dtype=dt) * dw).repeat(kh)
    py = base_y.view(1, 1, 1, ho, 1) + tap_y.view(1, 1, k, 1, 1) + off[:, :, :, 0]
    px = base_x.view(1, 1, 1, 1, wo) + tap_x.view(1, 1, k, 1, 1) + off[:, :, :, 1]

    # grid_sample with align_corners=True maps -1/+1 to the centres of the first/last pixel, which needs a size of
    # at least 2; a size-1 dimension gets one zero row/column appended, which is what zero padding reads there anyway.
    x = input.to(dt).reshape(b * g, c // g, h, w)
    hp, wp = max(h, 2), max(w, 2)
    if (hp, wp) != (h, w):
        x = F.pad(x, (0, wp - w, 0, hp - h))
    grid = torch.stack((px * (2.0 / (wp - 1)) - 1.0, py * (2.0 / (hp - 1)) - 1.0), dim=-1)
    cols = F.grid_sample(x, grid.view(b * g, k * ho, wo, 2), mode="bilinear", padding_mode="zeros",
                         align_corners=True)  # (B*G, C/G, K*Ho, Wo)
    cols = cols.view(b, g, c // g, k, ho, wo)
    if mask is not None:
        cols = cols * mask.to(dt).view(b, g, 1, k, ho, wo)
    # weight (O, C, kh, kw) flattens to index c*K + k, which is the (G, C/G, K) order of ``cols``.
    out = torch.matmul(weight.to(dt).reshape(o, c * k), cols.reshape(b, c * k, ho * wo))
    if bias is not None:
        out = out + bias.to(out.dtype).view(1, o, 1)
    return out.view(b, o, ho, wo).to(out_dtype)


class DCN(nn.Module):
    """DCNv2 layer with lbin/DCNv2 ``DCN``'s parameters: ``weight``, ``bias``, ``conv_offset_mask``.

    Parameters
    ----------
    in_channels, out_channels : int
    kernel_size, stride, padding, dilation : int or (int, int)
    deformable_groups : int
        Offset groups ``G``; ``conv_offset_mask`` predicts ``3*G*kh*kw`` channels.
    impl : {"auto", "torch", "torchvision"}
        ``"auto"`` uses torchvision's compiled op when importable, else :func:`deform_conv2d`.

    Notes
    -----
    Initialisation follows lbin/DCNv2 ``DCNv2.reset_parameters`` / ``DCN.init_offset``: weight uniform in
    ``+-1/sqrt(in_channels*kh*kw)``, zero bias, and a zero offset/mask convolution (zero offsets, mask 0.5).
    """

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        kernel_size: int | tuple[int, int] = 3,
        stride: int | tuple[int, int] = 1,
        padding: int | tuple[int, int] = 1,
        dilation: int | tuple[int, int] = 1,
        deformable_groups: int = 1,
        impl: DcnImpl = "auto",
    ) -> None:
        super().__init__()
        if in_channels <= 0 or out_channels <= 0 or deformable_groups <= 0 or in_channels % deformable_groups:
            raise ValueError(f"bad DCN channels: in={in_channels}, out={out_channels}, groups={deformable_groups}")
        self.in_channels = in_channels
        self.out_channels = out_channels
        self.kernel_size = _pair(kernel_size)
        self.stride = _pair(stride)
        self.padding = _pair(padding)
        self.dilation = _pair(dilation)
        self.deformable_groups = deformable_groups
        self.impl = resolve_impl(impl)
        self.weight = nn.Parameter(torch.empty(out_channels, in_channels, *self.kernel_size))
        self.bias = nn.Parameter(torch.empty(out_channels))
        taps = self.kernel_size[0] * self.kernel_size[1]
        self.conv_offset_mask = nn.Conv2d(in_channels, 3 * deformable_groups * taps, self.kernel_size,
                                          stride=self.stride, padding=self.padding, dilation=self.dilation,
                                          bias=True)
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """lbin/DCNv2 initialisation (see the class notes)."""
        stdv = 1.0 / math.sqrt(self.in_channels * self.kernel_size[0] * self.kernel_size[1])
        with torch.no_grad():
            self.weight.uniform_(-stdv, stdv)
            self.bias.zero_()
            self.conv_offset_mask.weight.zero_()
            self.conv_offset_mask.bias.zero_()

    def offsets_and_mask(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """``(offset, mask)`` as lbin/DCNv2 derives them: ``cat(o1, o2)`` and ``sigmoid(m)`` of the chunked conv."""
        out = self.conv_offset_mask(x)
        n_off = 2 * self.deformable_groups * self.kernel_size[0] * self.kernel_size[1]
        return out[:, :n_off], torch.sigmoid(out[:, n_off:])

    def forward(self, x: Tensor) -> Tensor:
        offset, mask = self.offsets_and_mask(x)
        op = torchvision_deform_conv2d() if self.impl == "torchvision" else deform_conv2d
        return op(x, offset, self.weight, self.bias, stride=self.stride, padding=self.padding,
                  dilation=self.dilation, mask=mask)

    def extra_repr(self) -> str:
        return (f"{self.in_channels}, {self.out_channels}, kernel_size={self.kernel_size}, stride={self.stride}, "
                f"padding={self.padding}, dilation={self.dilation}, deformable_groups={self.deformable_groups}, "
                f"impl={self.impl!r}")
