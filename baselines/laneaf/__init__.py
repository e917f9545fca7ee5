"""LaneAF (Abualsaud et al., "LaneAF: Robust Multi-Lane Detection with Affinity Fields", RA-L 2021).

Backbones, heads, losses, trainer and inference.  The decoder and the affinity fields are pure numpy and live in
:mod:`lanebench.affinity` / :mod:`lanebench.decode` so that evaluation and cache building never import torch.
"""

from lanebench.baselines.laneaf.losses import laneaf_loss
from lanebench.baselines.laneaf.registry import MODELS, build_model, load_pretrained

__all__ = ["MODELS", "build_model", "laneaf_loss", "load_pretrained"]
