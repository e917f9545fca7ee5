"""ENet encoder up to stage 3, one upsampling stage, and two bottlenecks + 1x1 conv per LaneAF head (stride 4).

* Paszke et al., "ENet: A Deep Neural Network Architecture for Real-Time Semantic Segmentation", 2016.
* Abualsaud et al., "LaneAF: Robust Multi-Lane Detection with Affinity Fields", RA-L 2021.

Reimplements sel118/LaneAF ``models/enet/ENet.py`` (iArunava/ENet-Real-Time-Semantic-Segmentation's blocks
``InitialBlock``, ``RDDNeck``, ``ASNeck``, ``UBNeck``) with the same module names and order: stages b10..b14,
b20..b28, b31..b38, then ``b40`` (``UBNeck(128 -> 64)``, max-unpooling with b20's indices) + b41, b42 give stride 4;
the original's b50/b51/fullconv are commented out.  Each head is ``RDDNeck, RDDNeck, Conv2d(64, k, 1)``.

Quirks kept for checkpoint compatibility: an ``RDDNeck`` registers *one* activation module three times
(``prelu1``, ``prelu2``, ``prelu3``), so with PReLU the state dict holds three names for one parameter (36 aliased
entries; 670 entries, 374,764 unique parameters).  ``ASNeck`` has three separate PReLUs and applies dropout *before*
its last BN.

Differences: the channel padding of the main branch is created on the input's device and dtype (the original moves
it to ``.cuda()`` whenever CUDA is available, which breaks CPU inference on a GPU machine).  The heat-map bias starts
at ``-4.595``; ``forward`` returns the heads dict.  ``width`` scales every channel count (multiples of 4) for the
small CPU variant ``enet-small``; ``width=1`` is the original network.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
from torch import Tensor, nn

from .heads import HM_BIAS, init_head_biases, validate_heads

__all__ = ["ASNeck", "InitialBlock", "LaneAFENet", "RDDNeck", "UBNeck", "laneaf_enet"]


def _pad_channels(x: Tensor, channels: int) -> Tensor:
    """Append zero channels to ``x`` up to ``channels`` (ENet's main-branch channel padding)."""
    if x.shape[1] == channels:
        return x
    extra = x.new_zeros((x.shape[0], channels - x.shape[1], x.shape[2], x.shape[3]))
    return torch.cat((x, extra), dim=1)


class InitialBlock(nn.Module):
    """Concatenate a stride-2 3x3 conv (+BN) with a 2x2 max-pool of the input, then PReLU over all channels."""

    def __init__(self, in_channels: int = 3, out_channels: int = 13) -> None:
        super().__init__()
        self.maxpool = nn.MaxPool2d(kernel_size=2, stride=2, padding=0)
        self.conv = nn.Conv2d(in_channels, out_channels, kernel_size=3, stride=2, padding=1)
        self.prelu = nn.PReLU(out_channels + in_channels)
        self.batchnorm = nn.BatchNorm2d(out_channels)

    def forward(self, x: Tensor) -> Tensor:
        return self.prelu(torch.cat((self.batchnorm(self.conv(x)), self.maxpool(x)), dim=1))


class RDDNeck(nn.Module):
    """Regular / dilated / downsampling bottleneck (1x1 reduce, 3x3, 1x1 expand, dropout + main branch).

    With ``down_flag`` the 3x3 has stride 2, the main branch is max-pooled and ``forward`` also returns the pooling
    indices.  ``relu`` selects ReLU instead of PReLU; the one activation module is shared by all three slots.
    """

    def __init__(self, dilation: int, in_channels: int, out_channels: int, down_flag: bool, relu: bool = False,
                 projection_ratio: int = 4, p: float = 0.1) -> None:
        super().__init__()
        self.in_channels = in_channels
        self.out_channels = out_channels
        self.down_flag = down_flag
        stride = 2 if down_flag else 1
        reduced = (in_channels if down_flag else out_channels) // projection_ratio
        if reduced <= 0 or out_channels < in_channels:
            raise ValueError(f"RDDNeck {in_channels} -> {out_channels} with ratio {projection_ratio} is not valid")
        activation: nn.Module = nn.ReLU() if relu else nn.PReLU()
        self.maxpool = nn.MaxPool2d(kernel_size=2, stride=2, padding=0, return_indices=True)
        self.dropout = nn.Dropout2d(p=p)
        self.conv1 = nn.Conv2d(in_channels, reduced, kernel_size=1, stride=1, padding=0, bias=False)
        self.prelu1 = activation
        self.conv2 = nn.Conv2d(reduced, reduced, kernel_size=3, stride=stride, padding=dilation, bias=True,
                               dilation=dilation)
        self.prelu2 = activation
        self.conv3 = nn.Conv2d(reduced, out_channels, kernel_size=1, stride=1, padding=0, bias=False)
        self.prelu3 = activation
        self.batchnorm1 = nn.BatchNorm2d(reduced)
        self.batchnorm2 = nn.BatchNorm2d(reduced)
        self.batchnorm3 = nn.BatchNorm2d(out_channels)

    def forward(self, x: Tensor) -> Tensor | tuple[Tensor, Tensor]:
        main = x
        x = self.prelu1(self.batchnorm1(self.conv1(x)))
        x = self.prelu2(self.batchnorm2(self.conv2(x)))
        x = self.dropout(self.batchnorm3(self.conv3(x)))
        indices = None
        if self.down_flag:
            main, indices = self.maxpool(main)
        x = self.prelu3(x + _pad_channels(main, self.out_channels))
        return (x, indices) if indices is not None else x


class ASNeck(nn.Module):
    """Asymmetric bottleneck: 1x1 reduce, 1x5 then 5x1, 1x1 expand (dropout before its BN), residual."""

    def __init__(self, in_channels: int, out_channels: int, projection_ratio: int = 4) -> None:
        super().__init__()
        self.in_channels = in_channels
        self.out_channels = out_channels
        reduced = int(in_channels / projection_ratio)
        if reduced <= 0 or out_channels < in_channels:
            raise ValueError(f"ASNeck {in_channels} -> {out_channels} with ratio {projection_ratio} is not valid")
        self.dropout = nn.Dropout2d(p=0.1)
        self.conv1 = nn.Conv2d(in_channels, reduced, kernel_size=1, stride=1, padding=0, bias=False)
        self.prelu1 = nn.PReLU()
        self.conv21 = nn.Conv2d(reduced, reduced, kernel_size=(1, 5), stride=1, padding=(0, 2), bias=False)
        self.conv22 = nn.Conv2d(reduced, reduced, kernel_size=(5, 1), stride=1, padding=(2, 0), bias=False)
        self.prelu2 = nn.PReLU()
        self.conv3 = nn.Conv2d(reduced, out_channels, kernel_size=1, stride=1, padding=0, bias=False)
        self.prelu3 = nn.PReLU()
        self.batchnorm1 = nn.BatchNorm2d(reduced)
        self.batchnorm2 = nn.BatchNorm2d(reduced)
        self.batchnorm3 = nn.BatchNorm2d(out_channels)

    def forward(self, x: Tensor) -> Tensor:
        main = x
        x = self.prelu1(self.batchnorm1(self.conv1(x)))
        x = self.prelu2(self.batchnorm2(self.conv22(self.conv21(x))))
        x = self.batchnorm3(self.dropout(self.conv3(x)))
        return self.prelu3(x + _pad_channels(main, self.out_channels))


class UBNeck(nn.Module):
    """Upsampling bottleneck: transposed-conv side branch + (1x1 conv, max-unpool with the encoder's indices)."""

    def __init__(self, in_channels: int, out_channels: int, relu: bool = False, projection_ratio: int = 4) -> None:
        super().__init__()
        self.in_channels = in_channels
        self.out_channels = out_channels
        reduced = int(in_channels / projection_ratio)
        if reduced <= 0:
            raise ValueError(f"UBNeck {in_channels} -> {out_channels} with ratio {projection_ratio} is not valid")
        activation: nn.Module = nn.ReLU() if relu else nn.PReLU()
        self.unpool = nn.MaxUnpool2d(kernel_size=2, stride=2)
        self.main_conv = nn.Conv2d(in_channels, out_channels, kernel_size=1)
        self.dropout = nn.Dropout2d(p=0.1)
        self.convt1 = nn.ConvTranspose2d(in_channels, reduced, kernel_size=1, padding=0, bias=False)
        self.prelu1 = activation
        self.convt2 = nn.ConvTranspose2d(reduced, reduced, kernel_size=3, stride=2, padding=1, output_padding=1,
                                         bias=False)
        self.prelu2 = activation
        self.convt3 = nn.ConvTranspose2d(reduced, out_channels, kernel_size=1, padding=0, bias=False)
        self.prelu3 = activation
        self.batchnorm1 = nn.BatchNorm2d(reduced)
        self.batchnorm2 = nn.BatchNorm2d(reduced)
        self.batchnorm3 = nn.BatchNorm2d(out_channels)

    def forward(self, x: Tensor, indices: Tensor) -> Tensor:
        main = x
        x = self.prelu1(self.batchnorm1(self.convt1(x)))
        x = self.prelu2(self.batchnorm2(self.convt2(x)))
        x = self.dropout(self.batchnorm3(self.convt3(x)))
        main = self.unpool(self.main_conv(main), indices, output_size=x.size())
        return self.prelu3(x + main)


#: Stages 2 and 3 after b20: (name, dilation), dilation 0 marking an asymmetric 5x5 ``ASNeck``.
_STAGE23: tuple[tuple[str, int], ...] = tuple(
    (f"b{stage}{idx}", dilation) for stage in (2, 3)
    for idx, dilation in ((1, 1), (2, 2), (3, 0), (4, 4), (5, 1), (6, 8), (7, 0), (8, 16)))


def _width(channels: int, width: float) -> int:
    return channels if width == 1.0 else max(4, round(channels * width / 4) * 4)


class LaneAFENet(nn.Module):
    """LaneAF ENet (see the module docstring).  Input height and width must be multiples of 8.

    Parameters
    ----------
    heads : mapping name -> channels, default ``{"hm": 1, "vaf": 2, "haf": 1}``
    hm_bias : float
    width : float
        Channel multiplier (``1.0`` is the original; channel counts are rounded to multiples of 4).
    """

    output_stride = 4
    input_multiple = 8
    #: Parameters that never receive a gradient: none in ENet.
    unused_parameters: tuple[str, ...] = ()

    def __init__(self, heads: Mapping[str, int] | None = None, hm_bias: float = HM_BIAS, width: float = 1.0) -> None:
        super().__init__()
        heads = validate_heads(heads)
        if isinstance(width, bool) or not isinstance(width, int | float) or not 0 < width <= 4:
            raise ValueError(f"width must be a number in (0, 4], got {width!r}")
        c16, c64, c128 = _width(16, width), _width(64, width), _width(128, width)
        self.width = float(width)
        self.heads = heads
        self.init = InitialBlock(3, c16 - 3)
        self.b10 = RDDNeck(1, c16, c64, down_flag=True, p=0.01)
        for name in ("b11", "b12", "b13", "b14"):
            setattr(self, name, RDDNeck(1, c64, c64, down_flag=False, p=0.01))
        self.b20 = RDDNeck(1, c64, c128, down_flag=True)
        for name, dilation in _STAGE23:
            block = ASNeck(c128, c128) if dilation == 0 else RDDNeck(dilation, c128, c128, down_flag=False)
            setattr(self, name, block)
        self.b40 = UBNeck(c128, c64, relu=True)
        self.b41 = RDDNeck(1, c64, c64, down_flag=False, relu=True)
        self.b42 = RDDNeck(1, c64, c64, down_flag=False, relu=True)
        for name, classes in heads.items():
            head = nn.Sequential(RDDNeck(1, c64, c64, down_flag=False, relu=True),
                                 RDDNeck(1, c64, c64, down_flag=False, relu=True),
                                 nn.Conv2d(c64, classes, kernel_size=1, stride=1, padding=0, bias=True))
            init_head_biases(name, head, hm_bias)
            setattr(self, name, head)

    def forward(self, x: Tensor) -> dict[str, Tensor]:
        if x.dim() != 4 or x.shape[1] != 3 or x.shape[2] % self.input_multiple or x.shape[3] % self.input_multiple:
            raise ValueError(f"ENet needs (B, 3, H, W) with H and W multiples of {self.input_multiple}, "
                             f"got {tuple(x.shape)}")
        x = self.init(x)
        x, _ = self.b10(x)
        x = self.b14(self.b13(self.b12(self.b11(x))))
        x, i2 = self.b20(x)
        for name, _ in _STAGE23:
            x = getattr(self, name)(x)
        x = self.b42(self.b41(self.b40(x, i2)))
        return {name: getattr(self, name)(x) for name in self.heads}


def laneaf_enet(*, heads: Mapping[str, int] | None = None, hm_bias: float = HM_BIAS, width: float = 1.0) -> LaneAFENet:
    """LaneAF ENet (374,764 parameters at ``width=1``)."""
    return LaneAFENet(heads=heads, hm_bias=hm_bias, width=width)
