"""lanebench.geometry: the LaneAF presets, coordinate maps and the nearest-neighbour label sampling."""

from __future__ import annotations

import dataclasses
import json

import cv2
import numpy as np
import pytest

from lanebench.geometry import GEOMETRIES, Geometry, get_geometry

# spec laneaf.md section 0: original -> crop -> resize -> x0.5 (input) -> /4 (output), label line width
PRESETS = {
    "laneaf-culane": ((590, 1640), 14, (576, 1664), (288, 832), (72, 208), 16),
    "laneaf-tusimple": ((720, 1280), 16, None, (352, 640), (88, 160), 15),
    "laneaf-llamas": ((717, 1276), 13, (704, 1280), (352, 640), (88, 160), 16),
    "laneaf-openlane2d": ((1280, 1920), 320, None, (480, 960), (120, 240), 20),  # no LaneAF original
}


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_presets(name):
    size, crop, resize, inp, out, width = PRESETS[name]
    g = get_geometry(name)
    assert (g.image_size, g.crop_top, g.resize_to, g.input_size, g.output_size, g.line_width) == (
        size, crop, resize, inp, out, width)
    assert g.samp_factor == 8.0
    assert g.label_style == {"laneaf-openlane2d": "order"}.get(name, name.split("-")[1])
    # laneaf-curvelanes takes frames of any size (crop_fraction): tests/test_curvelanes_laneaf.py
    assert set(GEOMETRIES) == set(PRESETS) | {"laneaf-curvelanes"}


def _original_coord_op_to_ip(name: str, x: float, y: float) -> tuple[float, float]:
    """The three coord_op_to_ip of datasets/{culane,tusimple,llamas}.py, written from spec section 0/1."""
    if name == "laneaf-culane":
        return int(8.0 * x) * 1640. / 1664., int(8.0 * y + 14)
    if name == "laneaf-tusimple":
        return int(8.0 * x), int(8.0 * y + 16)
    if name == "laneaf-openlane2d":  # no original: TuSimple's map (no resize) below a 320-row crop
        return int(8.0 * x), int(8.0 * y + 320)
    return int(8.0 * x * 1276. / 1280.), int(8.0 * y + 13)


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_output_to_original_laneaf_is_the_originals_truncating_map(name):
    g = get_geometry(name)
    h, w = g.output_size
    rng = np.random.default_rng(0)
    xs = np.concatenate([np.arange(w) / 1.0, np.arange(w) + 0.5, rng.uniform(0, w - 1, 500),
                         np.arange(w) + 1 / 3])
    ys = np.resize(np.arange(h), len(xs)).astype(np.float64)
    got_x, got_y = g.output_to_original_laneaf(xs, ys)
    want = [_original_coord_op_to_ip(name, float(x), float(y)) for x, y in zip(xs, ys, strict=True)]
    assert got_x.tolist() == [float(a) for a, _ in want]
    assert got_y.tolist() == [float(b) for _, b in want]


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_map_points_round_trips_and_agrees_with_the_original_scale(name):
    g = get_geometry(name)
    rng = np.random.default_rng(1)
    h, w = g.image_size
    pts = np.stack([rng.uniform(0, w, 200), rng.uniform(g.crop_top, h, 200)], axis=1)
    for space in ("input", "output"):
        there = g.map_points(pts, "original", space)
        assert np.allclose(g.map_points(there, space, "original"), pts, atol=1e-9)
    out = g.map_points(pts, "original", "output")
    assert np.allclose(g.map_points(pts, "original", "input"), out * 4)
    assert np.allclose(g.map_points(out, "output", "input"), out * 4)
    # output pixel x -> 8 x (resized crop pixels) -> original; y -> 8 y + crop (no vertical resize in presets)
    wc, ws = g.cropped_size[1], g.scaled_size[1]
    back = g.map_points(out, "output", "original")
    assert np.allclose(back[:, 0], out[:, 0] * 8 * wc / ws)
    assert np.allclose(back[:, 1], out[:, 1] * 8 + g.crop_top)
    assert g.map_points(np.zeros((0, 2)), "original", "output").shape == (0, 2)


def _literal_label_path(label: np.ndarray, g: Geometry) -> tuple[np.ndarray, np.ndarray]:
    """The original __getitem__ label path with cv2 calls (tile to 3 channels, crop, resize, x0.5, x0.25)."""
    seg = np.tile(label[..., None], (1, 1, 3))[g.crop_top:]
    if g.resize_to is not None:
        seg = cv2.resize(seg, (g.resize_to[1], g.resize_to[0]), interpolation=cv2.INTER_NEAREST)
    half = cv2.resize(seg, None, fx=g.input_scale, fy=g.input_scale, interpolation=cv2.INTER_NEAREST)
    norm = half.astype(np.float64)  # GroupNormalize with mean 0, std 1
    q = 1.0 / g.output_stride
    out = cv2.resize(norm, None, fx=q, fy=q, interpolation=cv2.INTER_NEAREST)
    return half[..., 0], out[..., 0].astype(np.uint8)


@pytest.mark.parametrize("name", [*sorted(PRESETS), "custom"])
def test_label_index_is_the_cv2_nearest_chain(name):
    g = get_geometry(name) if name != "custom" else Geometry("custom", (600, 1000), 7, (590, 1003), line_width=9)
    label = np.random.default_rng(2).integers(0, 255, g.image_size, dtype=np.uint8)
    half, out = _literal_label_path(label, g)
    r, c = g.label_index("input")
    assert np.array_equal(label[np.ix_(r, c)], half)
    r, c = g.label_index("output")
    assert np.array_equal(label[np.ix_(r, c)], out)
    assert out.shape == g.output_size and half.shape == g.input_size
    with pytest.raises(ValueError, match="read-only"):
        r[0] = 0


def test_custom_geometry_and_serialisation():
    base = get_geometry("laneaf-culane")
    wide = dataclasses.replace(base, name="culane-w32", line_width=32)
    assert wide.output_size == base.output_size and wide.line_width == 32
    for g in (*GEOMETRIES.values(), wide):
        d = json.loads(json.dumps(g.to_dict()))
        assert Geometry.from_dict(d) == g
    assert get_geometry(wide) is wide
    with pytest.raises(ValueError, match="unknown keys"):
        Geometry.from_dict({**base.to_dict(), "colour": 1})


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"image_size": (0, 10)}, "image_size must be two positive integers"),
        ({"crop_top": -1}, "crop_top must be in"),
        ({"resize_to": (10,)}, "resize_to must be two positive integers"),
        ({"input_scale": 0.0}, "input_scale must be in"),
        ({"output_stride": 0}, "output_stride must be a positive integer"),
        ({"line_width": 0}, "line_width must be an integer"),
        ({"label_style": "coco"}, "label_style must be one of"),
        ({"x_truncation": "round"}, "x_truncation must be one of"),
        ({"image_size": (4, 4), "crop_top": 0, "resize_to": None}, "output grid is empty"),
    ],
)
def test_bad_geometry(kwargs, match):
    args = {"name": "x", "image_size": (590, 1640), "crop_top": 14, "resize_to": (576, 1664)} | kwargs
    with pytest.raises(ValueError, match=match):
        Geometry(**args)


def test_get_geometry_errors():
    with pytest.raises(ValueError, match="unknown geometry 'tusimple'"):
        get_geometry("tusimple")
    with pytest.raises(ValueError, match="unknown coordinate space"):
        get_geometry("laneaf-culane").map_points([[0, 0]], "original", "net")
    with pytest.raises(ValueError, match="stage must be"):
        get_geometry("laneaf-culane").label_index("original")  # type: ignore[arg-type]
