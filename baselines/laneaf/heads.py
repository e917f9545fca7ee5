"""What every LaneAF model shares: the output heads' names and sizes, and how their biases start.

LaneAF (sel118/LaneAF) builds every backbone with ``heads = {'hm': 1, 'vaf': 2, 'haf': 1}``:

* ``hm``  -- 1 channel of lane/background **logits** (no activation; apply ``sigmoid`` for probabilities);
* ``vaf`` -- 2 channels, the vertical affinity field ``(x, y)`` components, no activation;
* ``haf`` -- 1 channel, the horizontal affinity field ``x`` component, no activation.

The original models return ``[{'hm': ..., 'vaf': ..., 'haf': ...}]`` (a one-element list); lanebench models return
the dict itself, so ``ours(x) == original(x)[-1]``.
"""

from __future__ import annotations

from collections.abc import Mapping

from torch import nn

__all__ = ["DEFAULT_HEADS", "HM_BIAS", "HM_BIAS_CONSTRUCTOR", "init_head_biases", "validate_heads"]

#: Heads of every LaneAF model, in the order the original registers (and returns) them.
DEFAULT_HEADS: Mapping[str, int] = {"hm": 1, "vaf": 2, "haf": 1}

#: Heat-map bias the original training scripts set before training (``model.hm[-1].bias <- -4.595`` in
#: ``train_*.py``, i.e. an initial foreground probability of 1 %).  lanebench applies it at construction.
HM_BIAS = -4.595

#: The value the original constructors write (CenterNet's ``-2.19``), overwritten by the training scripts.
HM_BIAS_CONSTRUCTOR = -2.19


def validate_heads(heads: Mapping[str, int] | None) -> dict[str, int]:
    """Return ``heads`` as a plain dict (``DEFAULT_HEADS`` for ``None``); raise ``ValueError`` when malformed.

    >>> validate_heads(None)
    {'hm': 1, 'vaf': 2, 'haf': 1}
    """
    if heads is None:
        return dict(DEFAULT_HEADS)
    if not isinstance(heads, Mapping) or not heads:
        raise ValueError(f"heads must be a non-empty mapping name -> channels, got {heads!r}")
    out: dict[str, int] = {}
    for name, channels in heads.items():
        if not isinstance(name, str) or not name.isidentifier():
            raise ValueError(f"head name must be an identifier, got {name!r}")
        if isinstance(channels, bool) or not isinstance(channels, int) or channels <= 0:
            raise ValueError(f"head {name!r} needs a positive int of channels, got {channels!r}")
        out[name] = channels
    return out


def init_head_biases(name: str, head: nn.Sequential, hm_bias: float) -> None:
    """Bias initialisation of the original constructors (``DLASeg`` / ``ERFNet`` / ``ENet`` ``__init__``).

    A head whose name contains ``'hm'`` gets ``hm_bias`` on its last layer's bias; every other head gets all its
    ``nn.Conv2d`` biases zeroed (``fill_fc_weights``; transposed convolutions are not ``nn.Conv2d`` and keep theirs).
    """
    if "hm" in name:
        last = head[-1]
        if not isinstance(last, nn.Conv2d) or last.bias is None:
            raise ValueError(f"head {name!r} must end in a Conv2d with a bias")
        nn.init.constant_(last.bias, hm_bias)
        return
    for m in head.modules():
        if isinstance(m, nn.Conv2d) and m.bias is not None:
            nn.init.constant_(m.bias, 0.0)
