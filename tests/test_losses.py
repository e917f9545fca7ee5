"""LaneAF losses against the original training step (``train_culane.py`` ``train()`` + ``models/loss.py``).

``_original_step`` restates the original's loss expressions with torch's own criteria (the calls the original makes,
written out here, not imported); the other tests pin the quirks one by one with hand-computed values.
"""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F

from lanebench.baselines.laneaf.losses import (
    IGNORE_INDEX,
    POS_WEIGHT,
    focal_loss,
    laneaf_loss,
    masked_l1,
    seg_bce,
    soft_iou_loss,
)


def _batch(seed=0, b=2, h=9, w=11, fg=0.2, ignore=0.1, dtype=torch.float64):
    gen = torch.Generator().manual_seed(seed)
    u = torch.rand(b, 1, h, w, generator=gen, dtype=dtype)
    mask = torch.where(u < fg, 1.0, 0.0).to(dtype)
    mask[u > 1 - ignore] = IGNORE_INDEX
    outputs = {"hm": torch.randn(b, 1, h, w, generator=gen, dtype=dtype) * 3,
               "vaf": torch.randn(b, 2, h, w, generator=gen, dtype=dtype),
               "haf": torch.randn(b, 1, h, w, generator=gen, dtype=dtype)}
    af = torch.randn(b, 3, h, w, generator=gen, dtype=dtype)
    return outputs, {"mask": mask, "af": af}


def _original_step(outputs, mask, af):
    """The loss lines of the original ``train()``, restated."""
    _mask = (mask != 255).float().to(mask.dtype)
    bce = torch.nn.BCEWithLogitsLoss(pos_weight=torch.tensor([9.6], dtype=mask.dtype))
    keep = (mask != 255).to(mask.dtype)
    iou = 1 - torch.sum(torch.sigmoid(outputs["hm"]) * mask * keep) / torch.sum(
        torch.sigmoid(outputs["hm"]) * keep + mask * keep - torch.sigmoid(outputs["hm"]) * mask * keep)
    loss_seg = bce(outputs["hm"] * _mask, mask * _mask) + iou

    def reg_l1(output, target, m):
        fg = m.detach().clone()
        fg[m == 255] = 0.0
        return F.l1_loss(output * fg, target * fg, reduction="sum") / (fg.sum() + 1e-12)

    loss_vaf = 0.5 * reg_l1(outputs["vaf"], af[:, :2], mask)
    loss_haf = 0.5 * reg_l1(outputs["haf"], af[:, 2:3], mask)
    return loss_seg + loss_vaf + loss_haf, loss_seg, loss_vaf, loss_haf


@pytest.mark.parametrize("seed", range(5))
def test_matches_the_original_training_step(seed):
    outputs, targets = _batch(seed, fg=0.05 + 0.1 * seed, ignore=0.05 * seed)
    total, parts = laneaf_loss(outputs, targets)
    want_total, want_seg, want_vaf, want_haf = _original_step(outputs, targets["mask"], targets["af"])
    for got, want in ((total, want_total), (parts["seg"], want_seg), (parts["vaf"], want_vaf),
                      (parts["haf"], want_haf)):
        assert torch.allclose(got, want, rtol=1e-13, atol=0), (got.item(), want.item())
    assert torch.allclose(parts["seg"], parts["cls"] + parts["iou"], rtol=1e-15)
    assert torch.allclose(total, parts["seg"] + parts["vaf"] + parts["haf"], rtol=1e-15)


def test_bce_by_hand_with_pos_weight_and_ignored_pixels_as_log2():
    hm = torch.tensor([[[[2.0, -1.0, 0.5, 3.0]]]], dtype=torch.float64)
    mask = torch.tensor([[[[1.0, 0.0, 1.0, 255.0]]]], dtype=torch.float64)
    s = torch.sigmoid(hm[0, 0, 0])
    terms = [-POS_WEIGHT * math.log(s[0]), -math.log(1 - s[1]), -POS_WEIGHT * math.log(s[2]), math.log(2.0)]
    assert seg_bce(hm, mask).item() == pytest.approx(sum(terms) / 4, rel=1e-14)
    # Everything ignored: exactly log 2, and no gradient reaches the logits.
    hm = hm.clone().requires_grad_(True)
    loss = seg_bce(hm, torch.full_like(mask, 255.0))
    assert loss.item() == pytest.approx(math.log(2.0), rel=1e-15)
    loss.backward()
    assert not hm.grad.any()


def test_ignored_pixels_do_not_change_the_training_loss_nor_get_gradient():
    outputs, targets = _batch(7, ignore=0.3)
    ignored = targets["mask"] == IGNORE_INDEX
    assert ignored.any()
    base_total, base_parts = laneaf_loss(outputs, targets)
    changed = {k: v.clone() for k, v in outputs.items()}
    for v in changed.values():
        v[ignored.expand_as(v)] = 1e3
    total, parts = laneaf_loss(changed, targets)
    assert torch.equal(total, base_total)
    assert all(torch.equal(parts[k], base_parts[k]) for k in parts)
    leaves = {k: v.clone().requires_grad_(True) for k, v in outputs.items()}
    laneaf_loss(leaves, targets)[0].backward()
    for v in leaves.values():
        assert not v.grad[ignored.expand_as(v)].any()


def test_affinity_losses_only_see_foreground():
    outputs, targets = _batch(8)
    background = targets["mask"] == 0
    _, base = laneaf_loss(outputs, targets)
    changed = {k: v.clone() for k, v in outputs.items()}
    for k in ("vaf", "haf"):
        changed[k][background.expand_as(changed[k])] = -50.0
    _, parts = laneaf_loss(changed, targets)
    assert torch.equal(parts["vaf"], base["vaf"]) and torch.equal(parts["haf"], base["haf"])


def test_l1_denominator_counts_pixels_once():
    """Two VAF channels summed over one fg pixel, divided by 1 pixel (not 2 pixel-channels), times 0.5."""
    mask = torch.zeros(1, 1, 3, 3, dtype=torch.float64)
    mask[0, 0, 1, 2] = 1.0
    mask[0, 0, 0, 0] = IGNORE_INDEX
    vaf = torch.zeros(1, 2, 3, 3, dtype=torch.float64)
    vaf[0, :, 1, 2] = torch.tensor([0.25, -0.5], dtype=torch.float64)
    vaf[0, :, 0, 0] = 7.0  # ignored
    target = torch.zeros_like(vaf)
    assert masked_l1(vaf, target, mask).item() == pytest.approx(0.75 / (1 + 1e-12), rel=1e-15)
    outputs = {"hm": torch.zeros_like(mask), "vaf": vaf, "haf": torch.zeros_like(mask)}
    _, parts = laneaf_loss(outputs, {"mask": mask, "vaf": target, "haf": torch.zeros_like(mask)})
    assert parts["vaf"].item() == pytest.approx(0.5 * 0.75, rel=1e-11)
    # No foreground at all: 0 / 1e-12 = 0, not NaN.
    assert masked_l1(vaf, target, torch.zeros_like(mask)).item() == 0.0


def test_iou_is_one_ratio_over_the_whole_batch():
    prob = torch.tensor([[[[0.5, 0.2]]], [[[0.9, 0.4]]]], dtype=torch.float64)
    mask = torch.tensor([[[[1.0, 0.0]]], [[[255.0, 1.0]]]], dtype=torch.float64)
    num = 0.5 * 1 + 0.4 * 1
    den = (0.5 + 1 - 0.5) + 0.2 + (0.4 + 1 - 0.4)
    assert soft_iou_loss(prob, mask).item() == pytest.approx(1 - num / den, rel=1e-15)
    per_image_mean = 1 - 0.5 * (0.5 / 1.2 + 0.4 / 1.0)
    assert soft_iou_loss(prob, mask).item() != pytest.approx(per_image_mean)


def test_validation_mode_keeps_the_originals_unmasked_bce():
    outputs, targets = _batch(9, ignore=0.2)
    _, parts = laneaf_loss(outputs, targets, mask_logits=False)
    want = torch.nn.BCEWithLogitsLoss(pos_weight=torch.tensor([9.6], dtype=torch.float64))(
        outputs["hm"], targets["mask"])
    assert torch.allclose(parts["cls"], want, rtol=1e-14)
    _, train_parts = laneaf_loss(outputs, targets)
    assert not torch.allclose(parts["cls"], train_parts["cls"])
    assert torch.equal(parts["iou"], train_parts["iou"]) and torch.equal(parts["vaf"], train_parts["vaf"])


def test_other_loss_types():
    outputs, targets = _batch(10, ignore=0.0)
    _, bce = laneaf_loss(outputs, targets, loss_type="bce")
    assert torch.allclose(bce["cls"], F.binary_cross_entropy_with_logits(outputs["hm"], targets["mask"]),
                          rtol=1e-14)
    _, foc = laneaf_loss(outputs, targets, loss_type="focal")
    p = torch.sigmoid(outputs["hm"]).flatten()
    t = targets["mask"].flatten().long()
    pt = torch.where(t == 1, p, 1 - p)
    at = torch.where(t == 1, 0.25, 0.75).to(p.dtype)
    want = (-(1 - pt) ** 2 * torch.log(pt + 1e-10) * at).mean()
    assert torch.allclose(foc["cls"], want, rtol=1e-13)
    assert torch.allclose(focal_loss(outputs["hm"], targets["mask"]), want, rtol=1e-13)


def test_af_and_separate_targets_agree_and_float16_is_computed_in_float32():
    outputs, targets = _batch(11, dtype=torch.float32)
    split = {"mask": targets["mask"], "vaf": targets["af"][:, :2], "haf": targets["af"][:, 2:3]}
    assert torch.equal(laneaf_loss(outputs, targets)[0], laneaf_loss(outputs, split)[0])
    half = {k: v.half() for k, v in outputs.items()}
    total, parts = laneaf_loss(half, targets)
    assert total.dtype == torch.float32 and all(v.dtype == torch.float32 for v in parts.values())
    assert torch.isfinite(total)


def test_bad_input_raises_value_error():
    outputs, targets = _batch(12)
    with pytest.raises(ValueError, match="loss_type"):
        laneaf_loss(outputs, targets, loss_type="dice")
    with pytest.raises(ValueError, match="'af' or both"):
        laneaf_loss(outputs, {"mask": targets["mask"]})
    with pytest.raises(ValueError, match="mask"):
        laneaf_loss(outputs, {"mask": targets["mask"][:, :, 1:], "af": targets["af"]})
    with pytest.raises(ValueError, match="vaf"):
        laneaf_loss({**outputs, "vaf": outputs["vaf"][:, :1]}, targets)
    with pytest.raises(ValueError, match="hm"):
        laneaf_loss({**outputs, "hm": outputs["vaf"]}, targets)
