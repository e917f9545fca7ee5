"""Modulated deformable convolution (``lanebench.baselines.laneaf.dcn``) against a slow, explicit reference.

The reference below is written for obviousness, not speed: for every output pixel and every kernel tap it computes
the sampling point, reads the four neighbouring input pixels one by one (zero when outside the image) and
accumulates ``weight * mask * bilinear value``.  The ``(dy, dx)`` per-tap interleaving of the offset channels and the
zero padding are those of lbin/DCNv2 ``dmcn_im2col_bilinear`` / torchvision ``deform_conv2d``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from lanebench.baselines.laneaf.dcn import DCN, deform_conv2d, resolve_impl, torchvision_deform_conv2d

TOL = 1e-10


def _bilinear(img: np.ndarray, py: float, px: float) -> float:
    """Zero-padded bilinear read of a 2-D array at (py, px)."""
    h, w = img.shape
    y0, x0 = math.floor(py), math.floor(px)
    ly, lx = py - y0, px - x0
    total = 0.0
    for yy, wy in ((y0, 1.0 - ly), (y0 + 1, ly)):
        for xx, wx in ((x0, 1.0 - lx), (x0 + 1, lx)):
            if 0 <= yy < h and 0 <= xx < w:
                total += wy * wx * img[yy, xx]
    return total


def reference_dcn(x, offset, weight, bias=None, stride=(1, 1), padding=(0, 0), dilation=(1, 1), mask=None):
    """Loop-over-taps modulated deformable convolution in float64 numpy."""
    x, offset, weight = (t.detach().double().numpy() for t in (x, offset, weight))
    b, c, h, w = x.shape
    o, _, kh, kw = weight.shape
    k = kh * kw
    _, _, ho, wo = offset.shape
    groups = offset.shape[1] // (2 * k)
    cpg = c // groups
    m = np.ones((b, groups * k, ho, wo)) if mask is None else mask.detach().double().numpy()
    out = np.zeros((b, o, ho, wo))
    for bi in range(b):
        for y in range(ho):
            for xo in range(wo):
                for i in range(kh):
                    for j in range(kw):
                        tap = i * kw + j
                        for ch in range(c):
                            g = ch // cpg
                            dy = offset[bi, g * 2 * k + 2 * tap, y, xo]
                            dx = offset[bi, g * 2 * k + 2 * tap + 1, y, xo]
                            py = y * stride[0] - padding[0] + i * dilation[0] + dy
                            px = xo * stride[1] - padding[1] + j * dilation[1] + dx
                            val = _bilinear(x[bi, ch], py, px) * m[bi, g * k + tap, y, xo]
                            out[bi, :, y, xo] += weight[:, ch, i, j] * val
    if bias is not None:
        out += bias.detach().double().numpy()[None, :, None, None]
    return torch.from_numpy(out)


def _case(seed, b=2, c=4, h=5, w=6, o=3, kernel=(3, 3), stride=(1, 1), padding=(1, 1), dilation=(1, 1), groups=1,
          scale=3.0, mask=True):
    gen = torch.Generator().manual_seed(seed)
    kh, kw = kernel
    ho = (h + 2 * padding[0] - (dilation[0] * (kh - 1) + 1)) // stride[0] + 1
    wo = (w + 2 * padding[1] - (dilation[1] * (kw - 1) + 1)) // stride[1] + 1
    dt = torch.float64
    x = torch.randn(b, c, h, w, generator=gen, dtype=dt)
    offset = torch.randn(b, 2 * groups * kh * kw, ho, wo, generator=gen, dtype=dt) * scale
    weight = torch.randn(o, c, kh, kw, generator=gen, dtype=dt)
    bias = torch.randn(o, generator=gen, dtype=dt)
    m = torch.rand(b, groups * kh * kw, ho, wo, generator=gen, dtype=dt) if mask else None
    return dict(x=x, offset=offset, weight=weight, bias=bias, stride=stride, padding=padding, dilation=dilation,
                mask=m)


def _run(case):
    return deform_conv2d(case["x"], case["offset"], case["weight"], case["bias"], stride=case["stride"],
                         padding=case["padding"], dilation=case["dilation"], mask=case["mask"])


CASES = {
    "3x3_pad1": dict(),
    "large_offsets_mostly_outside": dict(scale=8.0),
    "no_mask_dcnv1": dict(mask=False),
    "stride2": dict(stride=(2, 2), h=7, w=8),
    "dilation2_pad2": dict(dilation=(2, 2), padding=(2, 2)),
    "two_offset_groups": dict(groups=2, c=4),
    "kernel_2x3_no_pad": dict(kernel=(2, 3), padding=(0, 0)),
    "height_1": dict(h=1, w=6, padding=(1, 1)),
    "width_1": dict(h=4, w=1, padding=(1, 1)),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_matches_loop_reference_float64(name):
    case = _case(seed=sorted(CASES).index(name), **CASES[name])
    got = _run(case)
    want = reference_dcn(**case)
    assert got.dtype == torch.float64
    assert got.shape == want.shape
    assert torch.allclose(got, want, rtol=0, atol=TOL), (got - want).abs().max().item()


def test_offsets_that_leave_the_image_read_zeros():
    """Taps at or beyond -1 / size contribute nothing; half-way past the border reads half the edge pixel."""
    x = torch.arange(1.0, 13.0, dtype=torch.float64).view(1, 1, 3, 4)
    weight = torch.zeros(1, 1, 1, 1, dtype=torch.float64)
    weight[0, 0, 0, 0] = 1.0
    # 1x1 kernel, no padding: output (y, x) samples input (y + dy, x + dx).
    offset = torch.zeros(1, 2, 3, 4, dtype=torch.float64)
    offset[0, 0] = -10.0  # far above the image
    assert torch.equal(deform_conv2d(x, offset, weight), torch.zeros(1, 1, 3, 4, dtype=torch.float64))
    offset[0, 0] = 0.0
    offset[0, 1] = -0.5  # half a pixel to the left: column 0 blends with the zero outside
    got = deform_conv2d(x, offset, weight)
    assert torch.allclose(got[0, 0, :, 0], 0.5 * x[0, 0, :, 0], atol=TOL)
    assert torch.allclose(got[0, 0, :, 1:], 0.5 * (x[0, 0, :, :-1] + x[0, 0, :, 1:]), atol=TOL)
    offset[0, 1] = 4.0 - torch.arange(4.0, dtype=torch.float64)  # every output lands exactly on x = 4 = W
    assert torch.equal(deform_conv2d(x, offset, weight), torch.zeros(1, 1, 3, 4, dtype=torch.float64))


def test_offset_channels_are_dy_dx_interleaved_per_tap():
    """dy = +1 on every tap equals a plain conv of the image shifted up by one row (zero-filled at the bottom).

    The first output row is left out: there the deformable taps still read image row 0, which the shifted image's
    zero padding has lost.  Likewise the last column for dx = -1.
    """
    gen = torch.Generator().manual_seed(3)
    x = torch.randn(1, 2, 6, 7, generator=gen, dtype=torch.float64)
    weight = torch.randn(3, 2, 3, 3, generator=gen, dtype=torch.float64)
    offset = torch.zeros(1, 18, 6, 7, dtype=torch.float64)
    offset[:, 0::2] = 1.0  # channel 2k = dy of tap k
    shifted = torch.cat([x[:, :, 1:], torch.zeros_like(x[:, :, :1])], dim=2)
    got, want = deform_conv2d(x, offset, weight, padding=1), F.conv2d(shifted, weight, padding=1)
    assert torch.allclose(got[:, :, 1:], want[:, :, 1:], atol=TOL)
    assert not torch.allclose(got[:, :, :1], want[:, :, :1], atol=TOL)
    offset.zero_()
    offset[:, 1::2] = -1.0  # channel 2k + 1 = dx of tap k
    shifted = torch.cat([torch.zeros_like(x[..., :1]), x[..., :-1]], dim=3)
    got, want = deform_conv2d(x, offset, weight, padding=1), F.conv2d(shifted, weight, padding=1)
    assert torch.allclose(got[..., :-1], want[..., :-1], atol=TOL)


def test_zero_offsets_unit_mask_is_a_plain_convolution():
    case = _case(seed=11, b=1, c=3, h=6, w=5, o=4, stride=(2, 1), dilation=(1, 2), padding=(1, 2))
    case["offset"].zero_()
    case["mask"].fill_(1.0)
    want = F.conv2d(case["x"], case["weight"], case["bias"], stride=(2, 1), padding=(1, 2), dilation=(1, 2))
    assert torch.allclose(_run(case), want, atol=TOL)


def test_float32_agrees_with_float64():
    case = _case(seed=5, b=1, c=16, h=12, w=20, o=8)
    want = _run(case)
    got = deform_conv2d(*(case[k].float() for k in ("x", "offset", "weight", "bias")), padding=1,
                        mask=case["mask"].float())
    assert got.dtype == torch.float32
    assert torch.allclose(got.double(), want, rtol=1e-5, atol=1e-4)


def test_reduced_precision_is_sampled_in_float32():
    """bfloat16 pixel coordinates near x = 200 would be off by ~1 px; the op samples in float32 instead."""
    gen = torch.Generator().manual_seed(9)
    x = torch.randn(1, 2, 4, 256, generator=gen, dtype=torch.float64)
    weight = torch.randn(2, 2, 1, 1, generator=gen, dtype=torch.float64)
    offset = torch.full((1, 2, 4, 256), 0.3, dtype=torch.float64)
    offset[:, 0] = 0.0
    want = reference_dcn(x, offset, weight)
    got = deform_conv2d(x.bfloat16(), offset.bfloat16(), weight.bfloat16())
    assert got.dtype == torch.bfloat16
    exact_inputs = reference_dcn(x.bfloat16().double(), offset.bfloat16().double(), weight.bfloat16().double())
    assert torch.allclose(got.double(), exact_inputs, rtol=2e-2, atol=2e-2)
    assert (got.double() - want).abs().max() < 0.1


def test_gradcheck_all_inputs():
    case = _case(seed=7, b=1, c=2, h=3, w=4, o=2, scale=1.5)
    inputs = tuple(case[k].clone().requires_grad_(True) for k in ("x", "offset", "weight", "bias", "mask"))

    def fn(x, offset, weight, bias, mask):
        return deform_conv2d(x, offset, weight, bias, padding=1, mask=mask)

    assert torch.autograd.gradcheck(fn, inputs, eps=1e-6, atol=1e-7)


@pytest.mark.skipif(torchvision_deform_conv2d() is None,
                    reason="torchvision.ops.deform_conv2d is not importable here (torchvision not installed)")
@pytest.mark.parametrize("name", ["3x3_pad1", "stride2", "two_offset_groups", "large_offsets_mostly_outside"])
def test_matches_torchvision(name):
    case = _case(seed=sorted(CASES).index(name), **CASES[name])
    tv = torchvision_deform_conv2d()
    want = tv(case["x"], case["offset"], case["weight"], case["bias"], stride=case["stride"],
              padding=case["padding"], dilation=case["dilation"], mask=case["mask"])
    assert torch.allclose(_run(case), want, rtol=0, atol=TOL)


def test_module_chunks_offsets_and_sigmoid_mask_like_lbin_dcnv2():
    gen = torch.Generator().manual_seed(13)
    dcn = DCN(3, 4, kernel_size=3, padding=1, impl="torch").double()
    with torch.no_grad():
        for p in dcn.parameters():
            p.copy_(torch.randn(p.shape, generator=gen, dtype=torch.float64) * 0.5)
    x = torch.randn(2, 3, 5, 6, generator=gen, dtype=torch.float64)
    raw = F.conv2d(x, dcn.conv_offset_mask.weight, dcn.conv_offset_mask.bias, padding=1)
    o1, o2, m = torch.chunk(raw, 3, dim=1)
    want = reference_dcn(x, torch.cat((o1, o2), dim=1), dcn.weight, dcn.bias, padding=(1, 1), mask=torch.sigmoid(m))
    assert torch.allclose(dcn(x), want, rtol=0, atol=TOL)


def test_module_layout_and_initialisation():
    dcn = DCN(5, 7, impl="torch")
    assert [(k, tuple(v.shape)) for k, v in dcn.state_dict().items()] == [
        ("weight", (7, 5, 3, 3)), ("bias", (7,)),
        ("conv_offset_mask.weight", (27, 5, 3, 3)), ("conv_offset_mask.bias", (27,))]
    assert dcn.weight.abs().max() <= 1 / math.sqrt(5 * 9)
    assert not dcn.bias.any() and not dcn.conv_offset_mask.weight.any() and not dcn.conv_offset_mask.bias.any()
    # Zero offset conv: offsets 0 and mask sigmoid(0) = 0.5, i.e. half a plain convolution plus the bias.
    x = torch.randn(1, 5, 4, 6)
    assert torch.allclose(dcn(x), 0.5 * F.conv2d(x, dcn.weight, padding=1) + dcn.bias.view(1, -1, 1, 1), atol=1e-6)


def test_bad_configuration_raises_value_error():
    with pytest.raises(ValueError, match="impl"):
        DCN(4, 4, impl="cuda")
    with pytest.raises(ValueError, match="groups"):
        DCN(5, 4, deformable_groups=2)
    if torchvision_deform_conv2d() is None:
        with pytest.raises(ValueError, match="torchvision"):
            resolve_impl("torchvision")
    assert resolve_impl("torch") == "torch"
    x, w = torch.zeros(1, 4, 5, 5), torch.zeros(2, 4, 3, 3)
    with pytest.raises(ValueError, match="offset must have shape"):
        deform_conv2d(x, torch.zeros(1, 17, 5, 5), w, padding=1)
    with pytest.raises(ValueError, match="mask must have shape"):
        deform_conv2d(x, torch.zeros(1, 18, 5, 5), w, padding=1, mask=torch.zeros(1, 8, 5, 5))
    with pytest.raises(ValueError, match="input channels"):
        deform_conv2d(x, torch.zeros(1, 18, 5, 5), torch.zeros(2, 3, 3, 3), padding=1)
