"""LaneAF training losses exactly as the original computes them.

Reproduces sel118/LaneAF ``train_{culane,tusimple,llamas}.py`` (``train()``) with ``models/loss.py``'s
``IoULoss`` / ``RegL1Loss`` / ``FocalLoss`` (``../shared/specs/laneaf.md`` section 5).  With ``mask`` the
``(B, 1, h, w)`` target (1 = lane, 0 = background, 255 = ignore) and ``m = (mask != 255)``:

* ``bce  = BCEWithLogits(pos_weight=9.6)(hm * m, mask * m)`` -- a mean over *all* pixels: ignored pixels become
  logit 0 / target 0 and add a constant ``log 2`` (no gradient) to the sum, as in the original;
* ``iou  = 1 - sum(p*t*m) / sum(p*m + t*m - p*t*m)``, ``p = sigmoid(hm)``, one ratio over the whole batch
  (the paper's Eq. 2 writes a per-pixel mean; the code, reproduced here, does not);
* ``seg  = bce + iou``;
* ``vaf  = 0.5 * sum|vaf*f - vaf_t*f| / (sum f + 1e-12)`` and ``haf`` likewise, ``f = (mask == 1)`` the
  foreground: the numerator sums both VAF channels, the denominator counts each pixel once;
* ``total = seg + vaf + haf``.

The original's ``pos_weight`` tensor is ``.cuda()`` unconditionally (``--no-cuda`` crashes); here it follows the
logits' device.  Losses are computed in at least float32, also under autocast.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Literal

import torch
import torch.nn.functional as F
from torch import Tensor

__all__ = ["IGNORE_INDEX", "POS_WEIGHT", "focal_loss", "laneaf_loss", "masked_l1", "seg_bce", "soft_iou_loss"]

#: Label value of pixels excluded from the losses (the rotation-border padding of the original's transforms).
IGNORE_INDEX = 255
#: Foreground weight of the BCE: "approximately 9.6 times as many background pixels than foreground" (paper, §IV).
POS_WEIGHT = 9.6

LossType = Literal["wbce", "bce", "focal"]


def _float(x: Tensor) -> Tensor:
    return x.to(torch.promote_types(x.dtype, torch.float32))


def seg_bce(hm: Tensor, mask: Tensor, *, pos_weight: float | None = POS_WEIGHT, ignore_index: int = IGNORE_INDEX,
            mask_logits: bool = True) -> Tensor:
    """The heat-map BCE term: ``BCEWithLogits(pos_weight)(hm * m, mask * m)``, a mean over every pixel.

    ``mask_logits=False`` reproduces the original's *validation* call ``criterion_1(hm, mask)``, which applies
    no ignore mask at all (ignored pixels then have target 255).  ``pos_weight=None`` is the ``bce`` loss type.
    """
    hm, mask = _float(hm), _float(mask)
    pw = None if pos_weight is None else torch.tensor([pos_weight], dtype=hm.dtype, device=hm.device)
    if mask_logits:
        keep = (mask != ignore_index).to(hm.dtype)
        hm, mask = hm * keep, mask * keep
    return F.binary_cross_entropy_with_logits(hm, mask, pos_weight=pw)


def focal_loss(hm: Tensor, mask: Tensor, *, gamma: float = 2.0, alpha: float = 0.25,
               ignore_index: int = IGNORE_INDEX, mask_logits: bool = True) -> Tensor:
    """The ``focal`` loss type: ``models/loss.py`` ``FocalLoss(gamma=2, alpha=0.25)`` on the masked logits.

    ``p_t`` is ``sigmoid(hm)`` for target 1 and ``1 - sigmoid(hm)`` for 0, ``a_t`` is ``alpha`` / ``1 - alpha``,
    and the loss is ``mean(-(1 - p_t)**gamma * a_t * log(p_t + 1e-10))``.
    """
    hm, mask = _float(hm), _float(mask)
    if mask_logits:
        keep = (mask != ignore_index).to(hm.dtype)
        hm, mask = hm * keep, mask * keep
    p = torch.sigmoid(hm)
    pos = mask.long() == 1
    pt = torch.where(pos, p, 1 - p)
    logpt = torch.log(torch.where(pos, p + 1e-10, (1 - p) + 1e-10))
    at = torch.where(pos, torch.full_like(p, alpha), torch.full_like(p, 1 - alpha))
    return (-((1 - pt) ** gamma) * logpt * at).mean()


def soft_iou_loss(prob: Tensor, mask: Tensor, *, ignore_index: int = IGNORE_INDEX) -> Tensor:
    """``IoULoss``: ``1 - sum(p*t*m) / sum(p*m + t*m - p*t*m)`` over the whole batch, ``m = (mask != ignore)``."""
    prob, mask = _float(prob), _float(mask)
    keep = (mask != ignore_index).to(prob.dtype)
    num = torch.sum(prob * mask * keep)
    den = torch.sum(prob * keep + mask * keep - prob * mask * keep)
    return 1 - num / den


def masked_l1(output: Tensor, target: Tensor, mask: Tensor, *, ignore_index: int = IGNORE_INDEX) -> Tensor:
    """``RegL1Loss``: ``sum|out*f - tgt*f| / (sum f + 1e-12)`` with ``f`` = mask with ignore set to 0.

    ``mask`` is ``(B, 1, h, w)`` and broadcasts over the channels of ``output``; the denominator counts pixels, not
    pixel-channels.
    """
    output, target, mask = _float(output), _float(target), _float(mask)
    fg = torch.where(mask == ignore_index, torch.zeros_like(mask), mask)
    loss = F.l1_loss(output * fg, target * fg, reduction="sum")
    return loss / (fg.sum() + 1e-12)


def _check(name: str, t: Tensor, shape: tuple[int, ...]) -> None:
    if tuple(t.shape) != shape:
        raise ValueError(f"{name} must have shape {shape}, got {tuple(t.shape)}")


def laneaf_loss(outputs: Mapping[str, Tensor], targets: Mapping[str, Tensor], *, loss_type: LossType = "wbce",
                pos_weight: float = POS_WEIGHT, vaf_weight: float = 0.5, haf_weight: float = 0.5,
                ignore_index: int = IGNORE_INDEX, mask_logits: bool = True) -> tuple[Tensor, dict[str, Tensor]]:
    """The LaneAF training loss.

    Parameters
    ----------
    outputs : mapping
        The model's ``{"hm": (B,1,h,w) logits, "vaf": (B,2,h,w), "haf": (B,1,h,w)}``.
    targets : mapping
        ``"mask"`` (B,1,h,w) with 1 = lane, 0 = background, ``ignore_index`` = ignored, and either ``"af"``
        (B,3,h,w) = VAF x, VAF y, HAF x (the original dataset's tensor) or ``"vaf"`` (B,2,h,w) + ``"haf"`` (B,1,h,w).
    loss_type : {"wbce", "bce", "focal"}
        The classification loss (the original's ``--loss-type``; ``wbce`` is its default).
    pos_weight : float
        Foreground weight of ``wbce``.
    vaf_weight, haf_weight : float
        Factors of the two L1 terms (0.5 each in the original).
    mask_logits : bool
        ``True`` as in training; ``False`` reproduces the validation loss, whose classification term ignores the
        ignore mask.

    Returns
    -------
    total : Tensor (scalar)
        ``seg + vaf + haf``.
    parts : dict
        ``{"seg", "cls", "iou", "vaf", "haf"}``: ``seg = cls + iou``; ``vaf`` / ``haf`` include their weights.
    """
    hm, mask = outputs["hm"], targets["mask"]
    if hm.dim() != 4 or hm.shape[1] != 1:
        raise ValueError(f"outputs['hm'] must be (B, 1, h, w), got {tuple(hm.shape)}")
    b, _, h, w = hm.shape
    _check("targets['mask']", mask, (b, 1, h, w))
    if "af" in targets:
        _check("targets['af']", targets["af"], (b, 3, h, w))
        vaf_t, haf_t = targets["af"][:, :2], targets["af"][:, 2:3]
    elif "vaf" in targets and "haf" in targets:
        vaf_t, haf_t = targets["vaf"], targets["haf"]
    else:
        raise ValueError(f"targets need 'af' or both 'vaf' and 'haf', got keys {sorted(targets)}")
    _check("outputs['vaf']", outputs["vaf"], (b, 2, h, w))
    _check("outputs['haf']", outputs["haf"], (b, 1, h, w))
    _check("VAF target", vaf_t, (b, 2, h, w))
    _check("HAF target", haf_t, (b, 1, h, w))

    if loss_type == "wbce":
        cls = seg_bce(hm, mask, pos_weight=pos_weight, ignore_index=ignore_index, mask_logits=mask_logits)
    elif loss_type == "bce":
        cls = seg_bce(hm, mask, pos_weight=None, ignore_index=ignore_index, mask_logits=mask_logits)
    elif loss_type == "focal":
        cls = focal_loss(hm, mask, ignore_index=ignore_index, mask_logits=mask_logits)
    else:
        raise ValueError(f"loss_type must be 'wbce', 'bce' or 'focal', got {loss_type!r}")
    iou = soft_iou_loss(torch.sigmoid(_float(hm)), mask, ignore_index=ignore_index)
    seg = cls + iou
    vaf = vaf_weight * masked_l1(outputs["vaf"], vaf_t, mask, ignore_index=ignore_index)
    haf = haf_weight * masked_l1(outputs["haf"], haf_t, mask, ignore_index=ignore_index)
    total = seg + vaf + haf
    return total, {"seg": seg, "cls": cls, "iou": iou, "vaf": vaf, "haf": haf}
