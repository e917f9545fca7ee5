"""DLA-34 with the DLA-up / IDA-up neck (deformable convolutions) and the LaneAF heads.

* Yu et al., "Deep Layer Aggregation", CVPR 2018 (the backbone, ucbdrive/dla).
* Zhou et al., "Objects as Points", 2019 (CenterNet's ``pose_dla_dcn.py``: DLA-up / IDA-up with DCNv2).
* Abualsaud et al., "LaneAF: Robust Multi-Lane Detection with Affinity Fields", RA-L 2021.

Reimplements sel118/LaneAF ``models/dla/pose_dla_dcn.py`` (CenterNet's file) as built by
``get_pose_net(34, {'hm': 1, 'vaf': 2, 'haf': 1}, head_conv=256, down_ratio=4)``, with the same module names and
registration order, so ``state_dict()`` keys, shapes and dtypes equal the original's and released checkpoints load
with ``strict=True``.  Differences, all deliberate:

* DCN is :class:`~lanebench.baselines.laneaf.dcn.DCN` (pure PyTorch or torchvision) instead of the compiled
  lbin/DCNv2; the parameter layout is lbin/DCNv2's.
* No ImageNet download (the original's ``pretrained=True`` is hard-coded and its host is dead).  The ``base.fc``
  1x1 conv that ``DLA.load_pretrained_model`` attaches -- unused by the forward -- exists only with
  ``with_base_fc=True``; :func:`~lanebench.baselines.laneaf.registry.load_pretrained` drops it from a checkpoint
  loaded into a model without it.
* The heat-map bias starts at ``-4.595`` (what ``train_*.py`` sets) instead of the constructor's ``-2.19``.
* ``forward`` returns the heads dict, not a one-element list of it, and does not mutate lists in place.

Kept quirk: in ``Tree`` levels 3 and 4 (``levels == 2``) the original computes ``project(downsample(x))`` and passes
it to a child ``Tree`` that ignores it.  It is computed and discarded here too (0.06 G MACs at 288x832, BN running
statistics updated in training), so its parameters never receive gradients (:data:`UNUSED_PARAMETERS`; DDP needs
``find_unused_parameters=True``, as the original used).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import torch
from torch import Tensor, nn

from .dcn import DCN, DcnImpl
from .heads import HM_BIAS, init_head_biases, validate_heads

__all__ = ["DLA", "DLAUp", "IDAUp", "LaneAFDLA", "UNUSED_PARAMETERS", "dla34_backbone", "laneaf_dla34"]

BN_MOMENTUM = 0.1

#: Parameters of the DLA-34 LaneAF model that never influence the outputs (see the module docstring).
UNUSED_PARAMETERS: tuple[str, ...] = (
    "base.level3.project.0.weight", "base.level3.project.1.weight", "base.level3.project.1.bias",
    "base.level4.project.0.weight", "base.level4.project.1.weight", "base.level4.project.1.bias",
    "base.fc.weight", "base.fc.bias",
)


# --------------------------------------------------------------------------------------------------- backbone
class BasicBlock(nn.Module):
    """Two 3x3 conv + BN, residual add, ReLU (DLA's ``BasicBlock``; the caller may pass the residual)."""

    def __init__(self, inplanes: int, planes: int, stride: int = 1, dilation: int = 1) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(inplanes, planes, 3, stride=stride, padding=dilation, bias=False, dilation=dilation)
        self.bn1 = nn.BatchNorm2d(planes, momentum=BN_MOMENTUM)
        self.relu = nn.ReLU(inplace=True)
        self.conv2 = nn.Conv2d(planes, planes, 3, stride=1, padding=dilation, bias=False, dilation=dilation)
        self.bn2 = nn.BatchNorm2d(planes, momentum=BN_MOMENTUM)

    def forward(self, x: Tensor, residual: Tensor | None = None) -> Tensor:
        residual = x if residual is None else residual
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        return self.relu(out + residual)


class Root(nn.Module):
    """Aggregation node: 1x1 conv over the concatenated children, BN, ReLU (no residual in DLA-34)."""

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int = 1, residual: bool = False) -> None:
        super().__init__()
        self.conv = nn.Conv2d(in_channels, out_channels, 1, stride=1, bias=False, padding=(kernel_size - 1) // 2)
        self.bn = nn.BatchNorm2d(out_channels, momentum=BN_MOMENTUM)
        self.relu = nn.ReLU(inplace=True)
        self.residual = residual

    def forward(self, *children: Tensor) -> Tensor:
        x = self.bn(self.conv(torch.cat(children, 1)))
        if self.residual:
            x = x + children[0]
        return self.relu(x)


class Tree(nn.Module):
    """Hierarchical deep aggregation tree (DLA ``Tree``); ``levels`` is its depth."""

    def __init__(self, levels: int, in_channels: int, out_channels: int, stride: int = 1, level_root: bool = False,
                 root_dim: int = 0, root_kernel_size: int = 1, dilation: int = 1,
                 root_residual: bool = False) -> None:
        super().__init__()
        if levels < 1:
            raise ValueError(f"Tree levels must be >= 1, got {levels}")
        if root_dim == 0:
            root_dim = 2 * out_channels
        if level_root:
            root_dim += in_channels
        self.tree1: nn.Module
        self.tree2: nn.Module
        if levels == 1:
            self.tree1 = BasicBlock(in_channels, out_channels, stride, dilation=dilation)
            self.tree2 = BasicBlock(out_channels, out_channels, 1, dilation=dilation)
            self.root = Root(root_dim, out_channels, root_kernel_size, root_residual)
        else:
            self.tree1 = Tree(levels - 1, in_channels, out_channels, stride, root_dim=0,
                              root_kernel_size=root_kernel_size, dilation=dilation, root_residual=root_residual)
            self.tree2 = Tree(levels - 1, out_channels, out_channels, root_dim=root_dim + out_channels,
                              root_kernel_size=root_kernel_size, dilation=dilation, root_residual=root_residual)
        self.level_root = level_root
        self.levels = levels
        self.downsample = nn.MaxPool2d(stride, stride=stride) if stride > 1 else None
        self.project = None
        if in_channels != out_channels:
            self.project = nn.Sequential(nn.Conv2d(in_channels, out_channels, kernel_size=1, stride=1, bias=False),
                                         nn.BatchNorm2d(out_channels, momentum=BN_MOMENTUM))

    def forward(self, x: Tensor, residual: Tensor | None = None, children: Sequence[Tensor] = ()) -> Tensor:
        # ``residual`` is accepted for call compatibility and ignored, as in the original: a Tree always derives
        # its own residual from its input.
        children = list(children)
        bottom = self.downsample(x) if self.downsample is not None else x
        if self.level_root:
            children.append(bottom)
        if self.levels == 1:
            res = self.project(bottom) if self.project is not None else bottom
            x1 = self.tree1(x, res)
            x2 = self.tree2(x1)
            return self.root(x2, x1, *children)
        # levels > 1: the original passes project(bottom) to self.tree1, a Tree that ignores it.  It is still
        # computed, as in the original: the output is discarded, but in training mode the projection's BN updates
        # its running statistics (so checkpoints evolve alike) and the MAC count matches the original's.
        if self.project is not None:
            self.project(bottom)
        x1 = self.tree1(x)
        children.append(x1)
        return self.tree2(x1, children=children)


def _conv_level(inplanes: int, planes: int, convs: int, stride: int = 1, dilation: int = 1) -> nn.Sequential:
    modules: list[nn.Module] = []
    for i in range(convs):
        modules += [nn.Conv2d(inplanes, planes, 3, stride=stride if i == 0 else 1, padding=dilation, bias=False,
                              dilation=dilation),
                    nn.BatchNorm2d(planes, momentum=BN_MOMENTUM), nn.ReLU(inplace=True)]
        inplanes = planes
    return nn.Sequential(*modules)


class DLA(nn.Module):
    """DLA backbone with BasicBlocks; ``forward`` returns the six level outputs at strides 1, 2, 4, ..., 32.

    Parameters
    ----------
    levels : six ints
        Convs in level0/level1 and tree depths of level2..level5 (DLA-34: ``1, 1, 1, 2, 2, 1``).
    channels : six ints
        Output channels of each level (DLA-34: ``16, 32, 64, 128, 256, 512``).
    with_fc : bool
        Attach the unused ``fc`` 1x1 conv (``channels[-1] -> 1000``) that ``DLA.load_pretrained_model`` adds,
        for checkpoints saved with it.
    """

    #: Output stride of each entry of ``forward``'s list.
    strides: tuple[int, ...] = (1, 2, 4, 8, 16, 32)

    def __init__(self, levels: Sequence[int], channels: Sequence[int], with_fc: bool = False,
                 residual_root: bool = False) -> None:
        super().__init__()
        if len(levels) != 6 or len(channels) != 6:
            raise ValueError(f"DLA needs 6 levels and 6 channel counts, got {len(levels)} and {len(channels)}")
        self.channels = tuple(int(c) for c in channels)
        self.base_layer = nn.Sequential(nn.Conv2d(3, channels[0], kernel_size=7, stride=1, padding=3, bias=False),
                                        nn.BatchNorm2d(channels[0], momentum=BN_MOMENTUM), nn.ReLU(inplace=True))
        self.level0 = _conv_level(channels[0], channels[0], levels[0])
        self.level1 = _conv_level(channels[0], channels[1], levels[1], stride=2)
        self.level2 = Tree(levels[2], channels[1], channels[2], 2, level_root=False, root_residual=residual_root)
        self.level3 = Tree(levels[3], channels[2], channels[3], 2, level_root=True, root_residual=residual_root)
        self.level4 = Tree(levels[4], channels[3], channels[4], 2, level_root=True, root_residual=residual_root)
        self.level5 = Tree(levels[5], channels[4], channels[5], 2, level_root=True, root_residual=residual_root)
        if with_fc:
            self.fc = nn.Conv2d(channels[-1], 1000, kernel_size=1, stride=1, padding=0, bias=True)

    def forward(self, x: Tensor) -> list[Tensor]:
        x = self.base_layer(x)
        out = []
        for level in (self.level0, self.level1, self.level2, self.level3, self.level4, self.level5):
            x = level(x)
            out.append(x)
        return out


def dla34_backbone(with_fc: bool = False) -> DLA:
    """DLA-34: levels ``1, 1, 1, 2, 2, 1``, channels ``16, 32, 64, 128, 256, 512``, BasicBlock."""
    return DLA((1, 1, 1, 2, 2, 1), (16, 32, 64, 128, 256, 512), with_fc=with_fc)


# --------------------------------------------------------------------------------------------------- neck
def fill_up_weights(up: nn.ConvTranspose2d) -> None:
    """Bilinear-upsampling initialisation of a depthwise transposed conv (CenterNet ``fill_up_weights``)."""
    w = up.weight.data
    f = math.ceil(w.size(2) / 2)
    c = (2 * f - 1 - f % 2) / (2.0 * f)
    i = torch.arange(w.size(2), dtype=torch.float64)
    j = torch.arange(w.size(3), dtype=torch.float64)
    kernel = (1 - (i / f - c).abs()).unsqueeze(1) * (1 - (j / f - c).abs()).unsqueeze(0)
    w.copy_(kernel.to(w.dtype).expand_as(w))


class DeformConv(nn.Module):
    """DCN 3x3 -> BN -> ReLU.  ``actf`` is registered before ``conv``, as in the original (state-dict order)."""

    def __init__(self, chi: int, cho: int, dcn_impl: DcnImpl = "auto") -> None:
        super().__init__()
        self.actf = nn.Sequential(nn.BatchNorm2d(cho, momentum=BN_MOMENTUM), nn.ReLU(inplace=True))
        self.conv = DCN(chi, cho, kernel_size=3, stride=1, padding=1, dilation=1, deformable_groups=1, impl=dcn_impl)

    def forward(self, x: Tensor) -> Tensor:
        return self.actf(self.conv(x))


class IDAUp(nn.Module):
    """Iterative deep aggregation: project each coarser map to ``o`` channels, upsample it and merge it upwards.

    For ``i = 1 .. len(channels)-1`` there are ``proj_i`` (DCN ``channels[i] -> o``), ``up_i`` (depthwise
    ``ConvTranspose2d`` by ``up_f[i]``, bilinear init, no bias) and ``node_i`` (DCN ``o -> o``).
    """

    def __init__(self, o: int, channels: Sequence[int], up_f: Sequence[int], dcn_impl: DcnImpl = "auto") -> None:
        super().__init__()
        for i in range(1, len(channels)):
            f = int(up_f[i])
            proj = DeformConv(int(channels[i]), o, dcn_impl)
            node = DeformConv(o, o, dcn_impl)
            up = nn.ConvTranspose2d(o, o, f * 2, stride=f, padding=f // 2, output_padding=0, groups=o, bias=False)
            fill_up_weights(up)
            setattr(self, f"proj_{i}", proj)
            setattr(self, f"up_{i}", up)
            setattr(self, f"node_{i}", node)

    def forward(self, layers: Sequence[Tensor], startp: int, endp: int) -> list[Tensor]:
        """Return a copy of ``layers`` with entries ``startp+1 .. endp-1`` replaced by the aggregated maps."""
        layers = list(layers)
        for i in range(startp + 1, endp):
            up = getattr(self, f"up_{i - startp}")
            proj = getattr(self, f"proj_{i - startp}")
            node = getattr(self, f"node_{i - startp}")
            layers[i] = node(up(proj(layers[i])) + layers[i - 1])
        return layers


class DLAUp(nn.Module):
    """DLA-up: IDA steps from the coarsest level down; ``forward`` returns maps from fine (stride 4) to coarse."""

    def __init__(self, startp: int, channels: Sequence[int], scales: Sequence[int],
                 dcn_impl: DcnImpl = "auto") -> None:
        super().__init__()
        self.startp = startp
        channels = [int(c) for c in channels]
        in_channels = list(channels)
        scales = [int(s) for s in scales]
        for i in range(len(channels) - 1):
            j = -i - 2
            setattr(self, f"ida_{i}", IDAUp(channels[j], in_channels[j:], [s // scales[j] for s in scales[j:]],
                                           dcn_impl))
            scales[j + 1:] = [scales[j]] * len(scales[j + 1:])
            in_channels[j + 1:] = [channels[j]] * len(in_channels[j + 1:])

    def forward(self, layers: Sequence[Tensor]) -> list[Tensor]:
        layers = list(layers)
        out = [layers[-1]]
        n = len(layers)
        for i in range(n - self.startp - 1):
            layers = getattr(self, f"ida_{i}")(layers, n - i - 2, n)
            out.insert(0, layers[-1])
        return out


# --------------------------------------------------------------------------------------------------- model
class LaneAFDLA(nn.Module):
    """LaneAF's DLA-34 model (``DLASeg``): backbone, DLA-up + IDA-up neck, one head per output.

    Output stride 4; input height and width must be multiples of 32.  ``forward(x)`` returns
    ``{"hm": (B,1,H/4,W/4), "vaf": (B,2,H/4,W/4), "haf": (B,1,H/4,W/4)}`` (heads order).

    Parameters
    ----------
    heads : mapping name -> channels, default ``{"hm": 1, "vaf": 2, "haf": 1}``
    head_conv : int
        Width of each head's 3x3 conv (256); ``0`` makes each head a single 1x1 conv, as the original allows.
    hm_bias : float
        Initial bias of the heat-map head's last conv.
    with_base_fc : bool
        Register the unused ``base.fc`` (checkpoints saved from ``get_pose_net(..., pretrained=True)`` hold it).
    dcn_impl : {"auto", "torch", "torchvision"}
    """

    output_stride = 4
    input_multiple = 32

    def __init__(self, heads: Mapping[str, int] | None = None, head_conv: int = 256, hm_bias: float = HM_BIAS,
                 with_base_fc: bool = False, dcn_impl: DcnImpl = "auto", down_ratio: int = 4,
                 last_level: int = 5) -> None:
        super().__init__()
        heads = validate_heads(heads)
        if down_ratio != 4 or last_level != 5:
            raise ValueError(f"only down_ratio=4 and last_level=5 (LaneAF's) are supported, got {down_ratio}, "
                             f"{last_level}")
        if isinstance(head_conv, bool) or not isinstance(head_conv, int) or head_conv < 0:
            raise ValueError(f"head_conv must be an int >= 0, got {head_conv!r}")
        #: Parameters that never receive a gradient (for DDP's ``find_unused_parameters``).
        self.unused_parameters = tuple(n for n in UNUSED_PARAMETERS if with_base_fc or not n.startswith("base.fc."))
        self.first_level = int(math.log2(down_ratio))
        self.last_level = last_level
        self.heads = heads
        self.base = dla34_backbone(with_fc=with_base_fc)
        channels = self.base.channels
        scales = [2**i for i in range(len(channels[self.first_level:]))]
        self.dla_up = DLAUp(self.first_level, channels[self.first_level:], scales, dcn_impl)
        out_channel = channels[self.first_level]
        self.ida_up = IDAUp(out_channel, channels[self.first_level:self.last_level],
                            [2**i for i in range(self.last_level - self.first_level)], dcn_impl)
        for name, classes in heads.items():
            if head_conv > 0:
                head = nn.Sequential(nn.Conv2d(out_channel, head_conv, kernel_size=3, padding=1, bias=True),
                                     nn.ReLU(inplace=True),
                                     nn.Conv2d(head_conv, classes, kernel_size=1, stride=1, padding=0, bias=True))
            else:
                head = nn.Sequential(nn.Conv2d(out_channel, classes, kernel_size=1, stride=1, padding=0, bias=True))
            init_head_biases(name, head, hm_bias)
            setattr(self, name, head)

    def forward(self, x: Tensor) -> dict[str, Tensor]:
        if x.dim() != 4 or x.shape[1] != 3 or x.shape[2] % self.input_multiple or x.shape[3] % self.input_multiple:
            raise ValueError(f"DLA-34 needs (B, 3, H, W) with H and W multiples of {self.input_multiple}, "
                             f"got {tuple(x.shape)}")
        feats = self.dla_up(self.base(x))
        y = self.ida_up(feats[: self.last_level - self.first_level], 0, self.last_level - self.first_level)
        return {name: getattr(self, name)(y[-1]) for name in self.heads}


def laneaf_dla34(*, heads: Mapping[str, int] | None = None, head_conv: int = 256, hm_bias: float = HM_BIAS,
                 with_base_fc: bool = False, dcn_impl: DcnImpl = "auto") -> LaneAFDLA:
    """LaneAF DLA-34 (19,655,332 parameters; 20,168,332 with ``with_base_fc=True``)."""
    return LaneAFDLA(heads=heads, head_conv=head_conv, hm_bias=hm_bias, with_base_fc=with_base_fc,
                     dcn_impl=dcn_impl)
