"""ERFNet encoder with one ERFNet-style decoder per LaneAF head (output stride 4).

* Romera et al., "ERFNet: Efficient Residual Factorized ConvNet for Real-time Semantic Segmentation", T-ITS 2018.
* Abualsaud et al., "LaneAF: Robust Multi-Lane Detection with Affinity Fields", RA-L 2021.

Reimplements sel118/LaneAF ``models/erfnet/erfnet.py`` ``ERFNet(heads)`` with the same module names and order, so
the state dict equals the original's (500 entries, 2,708,544 parameters).  The encoder (stride 8, 128 channels)
keeps its unused ``output_conv`` (128 -> 128, 1x1) for the layout.  Each head is ``Sequential(Decoder, Conv2d(64,
k, 1))`` where the decoder is one ``UpsamplerBlock(128 -> 64)`` and four ``non_bottleneck_1d(64)``.

Differences: the original constructor always ``torch.load``s ``models/erfnet/erfnet_encoder_pretrained.pth.tar``
(relative to the working directory); here nothing is loaded -- pass a local file to
:func:`~lanebench.baselines.laneaf.registry.load_pretrained`.  The heat-map bias starts at ``-4.595``; ``forward``
returns the heads dict instead of a one-element list.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .heads import HM_BIAS, init_head_biases, validate_heads

__all__ = ["Decoder", "Encoder", "LaneAFERFNet", "laneaf_erfnet"]


class DownsamplerBlock(nn.Module):
    """Concatenate a stride-2 3x3 conv (``noutput - ninput`` channels) with a 2x2 max-pool, BN, ReLU."""

    def __init__(self, ninput: int, noutput: int) -> None:
        super().__init__()
        if noutput <= ninput:
            raise ValueError(f"DownsamplerBlock needs noutput > ninput, got {ninput} -> {noutput}")
        self.conv = nn.Conv2d(ninput, noutput - ninput, (3, 3), stride=2, padding=1, bias=True)
        self.pool = nn.MaxPool2d(2, stride=2)
        self.bn = nn.BatchNorm2d(noutput, eps=1e-3)

    def forward(self, x: Tensor) -> Tensor:
        return F.relu(self.bn(torch.cat([self.conv(x), self.pool(x)], 1)))


class NonBottleneck1d(nn.Module):
    """Factorised residual block: (3x1, ReLU, 1x3, BN, ReLU) then the same dilated, dropout, residual ReLU.

    Named ``non_bottleneck_1d`` in ERFNet; attribute names are the original's.
    """

    def __init__(self, chann: int, dropprob: float, dilated: int) -> None:
        super().__init__()
        self.conv3x1_1 = nn.Conv2d(chann, chann, (3, 1), stride=1, padding=(1, 0), bias=True)
        self.conv1x3_1 = nn.Conv2d(chann, chann, (1, 3), stride=1, padding=(0, 1), bias=True)
        self.bn1 = nn.BatchNorm2d(chann, eps=1e-03)
        self.conv3x1_2 = nn.Conv2d(chann, chann, (3, 1), stride=1, padding=(dilated, 0), bias=True,
                                   dilation=(dilated, 1))
        self.conv1x3_2 = nn.Conv2d(chann, chann, (1, 3), stride=1, padding=(0, dilated), bias=True,
                                   dilation=(1, dilated))
        self.bn2 = nn.BatchNorm2d(chann, eps=1e-03)
        self.dropout = nn.Dropout2d(dropprob)

    def forward(self, x: Tensor) -> Tensor:
        out = F.relu(self.conv3x1_1(x))
        out = F.relu(self.bn1(self.conv1x3_1(out)))
        out = F.relu(self.conv3x1_2(out))
        out = self.bn2(self.conv1x3_2(out))
        if self.dropout.p != 0:
            out = self.dropout(out)
        return F.relu(out + x)


class Encoder(nn.Module):
    """ERFNet encoder: 3 -> 16 -> 64 (5 blocks) -> 128 (8 dilated blocks), stride 8."""

    out_channels = 128
    output_stride = 8

    def __init__(self, num_classes: int = 128) -> None:
        super().__init__()
        self.initial_block = DownsamplerBlock(3, 16)
        self.layers = nn.ModuleList()
        self.layers.append(DownsamplerBlock(16, 64))
        for _ in range(5):
            self.layers.append(NonBottleneck1d(64, 0.03, 1))
        self.layers.append(DownsamplerBlock(64, 128))
        for _ in range(2):
            for dilation in (2, 4, 8, 16):
                self.layers.append(NonBottleneck1d(128, 0.3, dilation))
        # Only used by ERFNet's encoder-only training mode; kept for the state-dict layout.
        self.output_conv = nn.Conv2d(128, num_classes, 1, stride=1, padding=0, bias=True)

    def forward(self, x: Tensor, predict: bool = False) -> Tensor:
        out = self.initial_block(x)
        for layer in self.layers:
            out = layer(out)
        return self.output_conv(out) if predict else out


class UpsamplerBlock(nn.Module):
    """Stride-2 3x3 transposed conv, BN, ReLU."""

    def __init__(self, ninput: int, noutput: int) -> None:
        super().__init__()
        self.conv = nn.ConvTranspose2d(ninput, noutput, 3, stride=2, padding=1, output_padding=1, bias=True)
        self.bn = nn.BatchNorm2d(noutput, eps=1e-3)

    def forward(self, x: Tensor) -> Tensor:
        return F.relu(self.bn(self.conv(x)))


class Decoder(nn.Module):
    """LaneAF's per-head decoder: ``UpsamplerBlock(128, 64)`` + 4 x ``non_bottleneck_1d(64, 0, 1)`` (stride 8 -> 4)."""

    def __init__(self) -> None:
        super().__init__()
        self.layers = nn.ModuleList([UpsamplerBlock(128, 64)] + [NonBottleneck1d(64, 0.0, 1) for _ in range(4)])

    def forward(self, x: Tensor) -> Tensor:
        for layer in self.layers:
            x = layer(x)
        return x


class LaneAFERFNet(nn.Module):
    """LaneAF ERFNet: shared encoder, one decoder + 1x1 conv per head.

    Input height and width must be multiples of 8.  ``forward(x)`` returns the heads dict at stride 4.
    """

    output_stride = 4
    input_multiple = 8
    #: Parameters that never receive a gradient (the encoder-only classifier; for DDP's find_unused_parameters).
    unused_parameters: tuple[str, ...] = ("encoder.output_conv.weight", "encoder.output_conv.bias")

    def __init__(self, heads: Mapping[str, int] | None = None, hm_bias: float = HM_BIAS) -> None:
        super().__init__()
        heads = validate_heads(heads)
        self.encoder = Encoder(128)
        self.heads = heads
        for name, classes in heads.items():
            head = nn.Sequential(Decoder(), nn.Conv2d(64, classes, kernel_size=1, stride=1, padding=0, bias=True))
            init_head_biases(name, head, hm_bias)
            setattr(self, name, head)

    def forward(self, x: Tensor) -> dict[str, Tensor]:
        if x.dim() != 4 or x.shape[1] != 3 or x.shape[2] % self.input_multiple or x.shape[3] % self.input_multiple:
            raise ValueError(f"ERFNet needs (B, 3, H, W) with H and W multiples of {self.input_multiple}, "
                             f"got {tuple(x.shape)}")
        out = self.encoder(x)
        return {name: getattr(self, name)(out) for name in self.heads}


def laneaf_erfnet(*, heads: Mapping[str, int] | None = None, hm_bias: float = HM_BIAS) -> LaneAFERFNet:
    """LaneAF ERFNet (2,708,544 parameters)."""
    return LaneAFERFNet(heads=heads, hm_bias=hm_bias)
