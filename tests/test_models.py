"""LaneAF models: layouts against the original's state dicts, shapes, registry, checkpoint loading, profile.

The layouts in ``../shared/fixtures/laneaf/state_dicts/`` were produced by building the original sel118/LaneAF
models (README there, section state_dicts); every check here compares against those files.
"""

from __future__ import annotations

import argparse
import doctest
import json
import math

import pytest
import torch
from torch import nn

import lanebench.baselines.laneaf.dcn as dcn_module
import lanebench.baselines.laneaf.heads as heads_module
import lanebench.baselines.laneaf.registry as registry_module
from lanebench.baselines.laneaf.dla import DLA, UNUSED_PARAMETERS, IDAUp, dla34_backbone
from lanebench.baselines.laneaf.enet import LaneAFENet
from lanebench.baselines.laneaf.erfnet import Encoder
from lanebench.baselines.laneaf.heads import DEFAULT_HEADS, HM_BIAS
from lanebench.baselines.laneaf.profile import count_macs, count_parameters, profile_model
from lanebench.baselines.laneaf.registry import (
    DROPPABLE_KEYS,
    MODELS,
    ArchitectureMismatch,
    build_model,
    load_pretrained,
    map_checkpoint_keys,
    unwrap_checkpoint,
)
from lanebench.commands import profile as profile_command

#: fixture file -> (registry name, build options)
FIXTURE_MODELS = {
    "dla34": ("dla34", {}),
    "dla34_with_base_fc": ("dla34", {"with_base_fc": True}),
    "erfnet": ("erfnet", {}),
    "enet": ("enet", {}),
}


@pytest.fixture(scope="module")
def state_dicts(shared_fixtures):
    folder = shared_fixtures / "laneaf" / "state_dicts"
    layouts = {name: json.loads((folder / f"{name}.json").read_text()) for name in FIXTURE_MODELS}
    summary = json.loads((folder / "summary.json").read_text())
    return layouts, summary


@pytest.fixture(scope="module")
def built():
    """One model per fixture layout (DCN forced to the pure path so the test is the same everywhere)."""
    out = {}
    for fixture, (name, cfg) in FIXTURE_MODELS.items():
        cfg = {**cfg, "dcn_impl": "torch"} if name == "dla34" else cfg
        out[fixture] = build_model(name, **cfg)
    return out


def _layout(model: nn.Module) -> list[list]:
    return [[k, list(v.shape), str(v.dtype).removeprefix("torch.")] for k, v in model.state_dict().items()]


def _random_state_dict(layout, aliases, seed=0):
    """Random tensors following a fixture layout; aliased entries share one tensor, as in the original."""
    gen = torch.Generator().manual_seed(seed)
    alias_of = {name: target for name, target in aliases}
    sd = {}
    for name, shape, dtype in layout:
        if name in alias_of:
            sd[name] = sd[alias_of[name]]
        elif dtype == "int64":
            sd[name] = torch.randint(0, 1000, shape, generator=gen, dtype=torch.int64)
        else:
            sd[name] = torch.randn(shape, generator=gen, dtype=getattr(torch, dtype))
    return sd


# ------------------------------------------------------------------------------------------------ layouts
@pytest.mark.parametrize("fixture", sorted(FIXTURE_MODELS))
def test_state_dict_layout_equals_original(fixture, state_dicts, built):
    layouts, summary = state_dicts
    model = built[fixture]
    assert _layout(model) == layouts[fixture]
    info = summary["models"][fixture]
    assert count_parameters(model) == info["parameters"]
    assert len(model.state_dict()) == info["state_dict_entries"]
    assert len(list(model.parameters())) == info["parameter_tensors"]
    assert sum(b.numel() for b in model.buffers()) == info["buffers"]


def test_enet_aliases_one_prelu_under_three_names(state_dicts, built):
    _, summary = state_dicts
    sd = built["enet"].state_dict()
    aliases = summary["models"]["enet"]["aliased_state_dict_entries"]
    assert aliases
    for name, target in aliases:
        assert sd[name].data_ptr() == sd[target].data_ptr(), name
    by_storage: dict[int, set[str]] = {}
    for name, tensor in sd.items():
        if tensor.numel():
            by_storage.setdefault(tensor.data_ptr(), set()).add(name)
    groups = [names for names in by_storage.values() if len(names) > 1]
    expected: dict[str, set[str]] = {}
    for name, target in aliases:
        expected.setdefault(target, {target}).add(name)
    assert sorted(map(sorted, groups)) == sorted(map(sorted, expected.values()))  # no other entry is shared


@pytest.mark.parametrize("fixture", sorted(FIXTURE_MODELS))
def test_strict_load_of_an_original_layout_checkpoint(fixture, state_dicts, built):
    layouts, summary = state_dicts
    model = built[fixture]
    sd = _random_state_dict(layouts[fixture], summary["models"][fixture]["aliased_state_dict_entries"])
    result = model.load_state_dict(sd, strict=True)
    assert not result.missing_keys and not result.unexpected_keys
    loaded = model.state_dict()
    for name, tensor in sd.items():
        assert torch.equal(loaded[name], tensor), name


@pytest.mark.parametrize("fixture", sorted(FIXTURE_MODELS))
def test_output_shapes_at_both_paper_sizes_meta(fixture, state_dicts):
    """Shapes from summary.json (1x3x288x832 and 1x3x352x640), on the meta device (no compute)."""
    _, summary = state_dicts
    name, cfg = FIXTURE_MODELS[fixture]
    model = build_model(name, **cfg).to("meta").eval()
    for size, heads in summary["models"][fixture]["outputs"].items():
        shape = tuple(int(s) for s in size.split("x"))
        out = model(torch.empty(shape, device="meta"))
        assert list(out) == list(heads)  # the original's dict order: hm, vaf, haf
        assert {k: list(v.shape) for k, v in out.items()} == heads


@pytest.mark.parametrize("name", ["dla34", "erfnet", "enet"])
def test_real_forward_at_culane_size(name, state_dicts):
    _, summary = state_dicts
    model = build_model(name, **({"dcn_impl": "torch"} if name == "dla34" else {})).eval()
    with torch.inference_mode():
        out = model(torch.randn(1, 3, 288, 832, generator=torch.Generator().manual_seed(0)))
    assert {k: list(v.shape) for k, v in out.items()} == summary["models"][name]["outputs"]["1x3x288x832"]
    assert all(torch.isfinite(v).all() for v in out.values())
    assert out["hm"].dtype == torch.float32


# ------------------------------------------------------------------------------------------------ structure
def test_dla_backbone_declares_its_channels_and_strides():
    backbone = dla34_backbone().eval()
    with torch.inference_mode():
        feats = backbone(torch.randn(1, 3, 64, 96))
    assert [f.shape[1] for f in feats] == list(backbone.channels)
    assert [64 // f.shape[2] for f in feats] == list(DLA.strides)
    assert [96 // f.shape[3] for f in feats] == list(DLA.strides)


def test_erfnet_encoder_declares_its_channels_and_stride():
    enc = Encoder().eval()
    with torch.inference_mode():
        out = enc(torch.randn(1, 3, 32, 48))
    assert out.shape == (1, Encoder.out_channels, 32 // Encoder.output_stride, 48 // Encoder.output_stride)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_every_model_has_output_stride_4_and_the_laneaf_heads(name):
    model = build_model(name, **({"dcn_impl": "torch"} if name == "dla34" else {}))
    assert model.output_stride == 4
    assert dict(model.heads) == dict(DEFAULT_HEADS)
    h, w = 2 * model.input_multiple, 3 * model.input_multiple
    out = model.to("meta").eval()(torch.empty(2, 3, h, w, device="meta"))
    assert {k: tuple(v.shape) for k, v in out.items()} == {k: (2, c, h // 4, w // 4) for k, c in DEFAULT_HEADS.items()}


@pytest.mark.parametrize("name", sorted(MODELS))
def test_head_bias_initialisation(name):
    model = build_model(name)
    assert torch.all(model.hm[-1].bias == torch.tensor(HM_BIAS))
    for head in ("vaf", "haf"):
        convs = [m for m in getattr(model, head).modules() if isinstance(m, nn.Conv2d) and m.bias is not None]
        assert convs and all(not m.bias.any() for m in convs)
    assert torch.all(build_model(name, hm_bias=-2.19).hm[-1].bias == torch.tensor(-2.19))


def test_ida_upsampling_starts_bilinear():
    """``fill_up_weights``: the depthwise transposed conv upsamples a constant map to the same constant inside."""
    ida = IDAUp(3, [3, 3, 3], [1, 2, 4], dcn_impl="torch")
    for i, f in ((1, 2), (2, 4)):
        up = getattr(ida, f"up_{i}")
        with torch.no_grad():
            out = up(torch.full((1, 3, 6, 6), 2.5))
        assert out.shape == (1, 3, 6 * f, 6 * f)
        assert torch.allclose(out[..., f:-f, f:-f], torch.tensor(2.5))


@pytest.mark.parametrize(("name", "cfg"), [("dla34", {"with_base_fc": True}), ("dla34", {}), ("erfnet", {}),
                                           ("enet", {}), ("enet-small", {})])
def test_unused_parameters_are_exactly_those_without_gradient(name, cfg):
    model = build_model(name, **cfg).train()
    out = model(torch.randn(2, 3, 64, 64, generator=torch.Generator().manual_seed(1)))
    sum(v.float().pow(2).mean() for v in out.values()).backward()
    no_grad = {n for n, p in model.named_parameters() if p.grad is None}
    assert no_grad == set(model.unused_parameters)


def test_dla_dead_projection_still_runs_as_in_the_original():
    model = build_model("dla34", dcn_impl="torch", with_base_fc=True).train()
    assert set(model.unused_parameters) == set(UNUSED_PARAMETERS)
    bn = model.base.level3.project[1]
    before = bn.running_mean.clone()
    with torch.no_grad():
        model(torch.randn(2, 3, 64, 64, generator=torch.Generator().manual_seed(1)))
    assert not torch.equal(before, bn.running_mean)  # its BN statistics update although its output is discarded


def test_enet_small_is_a_narrow_enet_that_trains():
    small, full = build_model("enet-small"), build_model("enet")
    assert isinstance(small, LaneAFENet) and small.width == 0.5
    assert count_parameters(small) < count_parameters(full) / 3
    x = torch.randn(2, 3, 64, 128, generator=torch.Generator().manual_seed(2))
    out = small.train()(x)
    assert {k: tuple(v.shape) for k, v in out.items()} == {"hm": (2, 1, 16, 32), "vaf": (2, 2, 16, 32),
                                                           "haf": (2, 1, 16, 32)}
    sum(v.mean() for v in out.values()).backward()
    assert all(p.grad is not None for p in small.parameters())


# ------------------------------------------------------------------------------------------------ registry
def test_registry_bad_configuration_raises_value_error():
    with pytest.raises(ValueError, match="unknown model"):
        build_model("resnet18")
    with pytest.raises(ValueError, match="no option"):
        build_model("erfnet", width=0.5)
    with pytest.raises(ValueError, match="no option"):
        build_model("enet", dcn_impl="torch")
    with pytest.raises(ValueError, match="head"):
        build_model("enet", heads={"hm": 0})
    with pytest.raises(ValueError, match="heads"):
        build_model("enet", heads={})
    with pytest.raises(ValueError, match="width"):
        build_model("enet", width=0)
    with pytest.raises(ValueError, match="head_conv"):
        build_model("dla34", head_conv=-1)
    with pytest.raises(ValueError, match="impl"):
        build_model("dla34", dcn_impl="cudnn")


@pytest.mark.parametrize(("name", "shape"), [("dla34", (1, 3, 64, 80)), ("erfnet", (1, 3, 36, 64)),
                                             ("enet", (1, 3, 64, 60)), ("enet", (1, 1, 64, 64))])
def test_bad_input_size_raises_value_error(name, shape):
    model = build_model(name).to("meta")
    with pytest.raises(ValueError, match="multiples of"):
        model(torch.empty(shape, device="meta"))


def test_doctests_of_the_model_modules_run():
    for module in (dcn_module, heads_module, registry_module):
        result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
        assert result.attempted > 0 and result.failed == 0, module.__name__


# ------------------------------------------------------------------------------------------------ checkpoints
def test_key_map_strips_wrappers_and_drops_base_fc(state_dicts):
    layouts, _ = state_dicts
    with_fc = [k for k, _, _ in layouts["dla34_with_base_fc"]]
    without = [k for k, _, _ in layouts["dla34"]]
    key_map = map_checkpoint_keys(["module." + k for k in with_fc], without)
    assert key_map.dropped == tuple("module." + k for k in DROPPABLE_KEYS)
    assert list(key_map.mapping) == without
    assert all(src == "module." + dst for dst, src in key_map.mapping.items())
    assert len(key_map.renamed) == len(without)
    # Into a model that has base.fc nothing is dropped, and plain keys map to themselves.
    same = map_checkpoint_keys(with_fc, with_fc)
    assert same.dropped == () and same.renamed == () and list(same.mapping) == with_fc
    with pytest.raises(ValueError, match="both map"):
        map_checkpoint_keys(["module.hm.0.weight", "hm.0.weight"], ["hm.0.weight"])


@pytest.mark.parametrize("wrapper", [None, "model_state_dict", "state_dict", "model"])
@pytest.mark.parametrize("prefix", ["", "module."])
def test_load_pretrained_local_file(tmp_path, state_dicts, wrapper, prefix):
    layouts, summary = state_dicts
    sd = _random_state_dict(layouts["enet"], summary["models"]["enet"]["aliased_state_dict_entries"], seed=4)
    payload = {prefix + k: v for k, v in sd.items()}
    if wrapper is not None:
        payload = {wrapper: payload, "epoch": 3, "optimizer": {"lr": 1e-4}}
    path = tmp_path / "net_0003.pth"
    torch.save(payload, path)
    model = build_model("enet")
    key_map = load_pretrained(model, path)
    assert key_map.dropped == ()
    loaded = model.state_dict()
    assert all(torch.equal(loaded[k], v) for k, v in sd.items())


def test_load_pretrained_original_dla_checkpoint_with_base_fc(tmp_path, state_dicts, built):
    layouts, _ = state_dicts
    sd = _random_state_dict(layouts["dla34_with_base_fc"], [], seed=5)
    path = tmp_path / "net_0040.pth"
    torch.save(sd, path)
    model = built["dla34"]
    key_map = load_pretrained(model, path)
    assert key_map.dropped == DROPPABLE_KEYS
    assert torch.equal(model.state_dict()["hm.2.bias"], sd["hm.2.bias"])
    # The reverse direction is a strict failure: a with-fc model needs base.fc from the file.
    torch.save({k: v for k, v in sd.items() if not k.startswith("base.fc.")}, path)
    with pytest.raises(ArchitectureMismatch, match=r"2 missing \(base\.fc\.weight, base\.fc\.bias\)"):
        load_pretrained(built["dla34_with_base_fc"], path)


def test_load_pretrained_errors(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_pretrained(build_model("enet"), tmp_path / "missing.pth")
    with pytest.raises(ValueError, match="no state dict"):
        unwrap_checkpoint({"epoch": 1, "optimizer": {}})
    path = tmp_path / "other.pth"
    torch.save({"hm.0.weight": torch.zeros(1)}, path)
    with pytest.raises(ArchitectureMismatch, match=r"other\.pth: weights of another architecture than 'enet': keys "
                       r"\d+ missing \(init\.conv\.weight, .*\); 1 unexpected \(hm\.0\.weight\)$"):
        load_pretrained(build_model("enet"), path, model_name="enet")


# ------------------------------------------------------------------------------------------------ profile
def test_mac_counting_by_hand():
    model = nn.Sequential(nn.Conv2d(3, 8, 3, padding=1), nn.ConvTranspose2d(8, 4, 4, stride=2, padding=1, groups=2),
                          dcn_module.DCN(4, 5, impl="torch"))
    macs = count_macs(model, torch.zeros(1, 3, 10, 12))
    conv = 10 * 12 * 8 * 3 * 9
    deconv = (8 * 10 * 12) * (4 // 2) * 16
    offset = 20 * 24 * 27 * 4 * 9
    product = 20 * 24 * 5 * 4 * 9
    assert macs.by_kind == {"conv": conv + offset, "deconv": deconv, "dcn": product}
    assert macs.offset_conv == offset
    assert macs.total == conv + deconv + offset + product
    assert macs.by_module == {"0": conv, "1": deconv, "2": offset + product}


def test_macs_equal_the_originals_measurement():
    """The original's hook-counted conv MACs at 1x3x288x832 (specs/laneaf.md section 4, "Sizes"), in G."""
    got = {}
    for name in ("dla34", "erfnet", "enet"):
        model = build_model(name).to("meta")
        got[name] = count_macs(model, torch.empty(1, 3, 288, 832, device="meta"))
    dla = got["dla34"]
    assert round(dla.total / 1e9, 2) == 29.95
    assert round(dla.by_kind["conv"] / 1e9, 2) == 23.44
    assert round(dla.offset_conv / 1e9, 2) == 2.13
    assert round(dla.by_kind["dcn"] / 1e9, 2) == 6.49
    assert round(dla.by_kind["deconv"] / 1e9, 2) == 0.02
    assert round(dla.by_module["base"] / 1e9, 2) == 14.67
    assert round(got["erfnet"].total / 1e9, 2) == 19.50
    assert round(got["enet"].total / 1e9, 2) == 2.02


def test_profile_model_reports_latency():
    res = profile_model("enet-small", (64, 128), warmup=0, repeats=2)
    assert res.parameters == count_parameters(build_model("enet-small"))
    assert res.output_shapes == {"hm": (1, 1, 16, 32), "vaf": (1, 2, 16, 32), "haf": (1, 1, 16, 32)}
    assert len(res.latency.times_ms) == 2 and res.latency.min > 0
    d = res.to_dict()
    assert json.loads(json.dumps(d)) == d
    assert "parameters" in res.format() and f"{res.parameters:,}" in res.format()
    with pytest.raises(ValueError, match="CUDA|device"):
        profile_model("enet", (64, 64), device="cuda" if not torch.cuda.is_available() else "nonsense")


def _cli(argv):
    parser = argparse.ArgumentParser(prog="lanebench")
    sub = parser.add_subparsers(dest="command")
    profile_command.add_parser(sub)
    args = parser.parse_args(argv)
    return args.func(args)


def test_profile_command(capsys):
    assert _cli(["profile", "--model", "enet", "--input", "64x128", "--warmup", "0", "--repeats", "1"]) == 0
    out = capsys.readouterr().out
    assert f"parameters   {count_parameters(build_model('enet')):,}" in out
    assert "input        1x3x64x128" in out and "latency" in out
    assert _cli(["profile", "--model", "dla34", "--input", "64x96", "--no-latency", "--json", "-"]) == 0
    d = json.loads(capsys.readouterr().out)
    want = count_macs(build_model("dla34").to("meta"), torch.empty(1, 3, 64, 96, device="meta"))
    assert d["parameters"] == 19_655_332 and d["macs"]["total"] == want.total
    assert d["macs"]["by_kind"] == want.by_kind and d["output_shapes"]["vaf"] == [1, 2, 16, 24]
    assert d["latency_ms"] is None
    assert _cli(["profile", "--list"]) == 0
    assert set(capsys.readouterr().out.split()) >= set(MODELS)


def test_profile_command_errors(capsys):
    assert _cli(["profile", "--model", "vgg", "--no-latency"]) == 2
    assert "unknown model" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        _cli(["profile", "--input", "288by832"])
    assert "HxW" in capsys.readouterr().err
    assert profile_command.parse_hw("352X640") == (352, 640)
    assert math.prod(profile_command.parse_hw("8x8")) == 64
