"""Draw a :class:`~lanebench.synth.scene.Scene` as a camera image (numpy + OpenCV, no Python loop over pixels).

Layers, back to front: sky and terrain, asphalt, lane paint and road marks (arrows, crosswalk), vehicles, all drawn
into one uint8 image; then light: a per-channel lookup table for the day's gain and tint, or a gain map (tree
shadows, night ambient plus headlights) multiplied in; then additive light (road texture, sensor grain, glare) and
a light blur.  Light maps are computed at half resolution and upsampled by OpenCV.  Polygons are filled with
OpenCV's anti-aliased scan converter at 1/16 px precision.  Lane paint is drawn from the same geometry the labels
come from, so a label lies on the centre of its painted line.
"""

from __future__ import annotations

import cv2
import numpy as np

from lanebench.synth.scene import Camera, Scene, lateral, line_visible_intervals

__all__ = ["render"]

_SHIFT = 4  # fractional bits of polygon coordinates given to cv2.fillPoly
_SCALE = float(1 << _SHIFT)
_LIMIT = 1e5  # clamp for coordinates of points far outside the image


def _to_bgr8(colour: tuple[float, float, float]) -> tuple[float, float, float]:
    return tuple(float(np.clip(c, 0.0, 1.0) * 255.0) for c in colour)  # type: ignore[return-value]


def _poly(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Polygon vertices for ``cv2.fillPoly(..., shift=_SHIFT)``; the last axis of ``u``/``v`` runs along it."""
    pts = np.stack([np.clip(u, -_LIMIT, _LIMIT), np.clip(v, -_LIMIT, _LIMIT)], axis=-1)
    return np.round(pts * _SCALE).astype(np.int32)


def _ground_quads(scene: Scene, left: np.ndarray, right: np.ndarray, z0: np.ndarray, z1: np.ndarray,
                  samples: int) -> np.ndarray:
    """Polygons of ground strips: strip ``k`` spans lateral ``[left[k], right[k]]`` (offsets from the road's centre
    line, following its bends) and depth ``[z0[k], z1[k]]``; shape ``(K, 2 * samples, 2)``."""
    cam = scene.camera
    t = np.linspace(0.0, 1.0, samples)
    inv = 1.0 / z0[:, None] + t[None, :] * (1.0 / z1[:, None] - 1.0 / z0[:, None])  # uniform in image rows
    z = 1.0 / inv
    ul, v = cam.project(lateral(scene, left[:, None], z), z)
    ur, _ = cam.project(lateral(scene, right[:, None], z), z)
    u = np.concatenate([ul, ur[:, ::-1]], axis=1)
    vv = np.concatenate([v, v[:, ::-1]], axis=1)
    return _poly(u, vv)


def _fill(img: np.ndarray, polys: np.ndarray | list[np.ndarray], colour: tuple[float, float, float]) -> None:
    if len(polys):
        cv2.fillPoly(img, list(polys), _to_bgr8(colour), cv2.LINE_AA, _SHIFT)


def _mix(a: tuple[float, float, float], b: tuple[float, float, float], t: float) -> tuple[float, float, float]:
    return tuple(x + (y - x) * t for x, y in zip(a, b, strict=True))  # type: ignore[return-value]


def _background(scene: Scene) -> np.ndarray:
    cam, st = scene.camera, scene.style
    rows = np.arange(cam.height, dtype=np.float32)[:, None]
    t = np.clip(rows / max(cam.cy, 1.0), 0.0, 1.0)
    top, low = np.asarray(st.sky[0], np.float32), np.asarray(st.sky[1], np.float32)
    sky = top + (low - top) * t
    haze = np.clip(1.0 - (rows - cam.cy) / 25.0, 0.0, 1.0)  # terrain fades into the sky at the horizon
    terrain = np.asarray(st.terrain, np.float32) + (low - np.asarray(st.terrain, np.float32)) * haze * 0.6
    column = np.where(rows < cam.cy, sky, terrain)  # (H, 3)
    column8 = np.round(np.clip(column, 0, 1) * 255).astype(np.uint8)[:, None, :]
    return cv2.resize(column8, (cam.width, cam.height), interpolation=cv2.INTER_NEAREST)


def _draw_road(img: np.ndarray, scene: Scene) -> None:
    cam, st = scene.camera, scene.style
    z_near = float(cam.row_to_z(cam.height + 40))  # start the asphalt below the image
    z_road = float(cam.row_to_z(cam.cy + 1.5))
    quad = _ground_quads(scene, np.array([scene.road_left]), np.array([scene.road_right]), np.array([z_near]),
                         np.array([z_road]), 96)
    _fill(img, quad, st.asphalt)
    if st.crossing is not None:
        zc = st.crossing
        cross = _ground_quads(scene, np.array([-300.0]), np.array([300.0]), np.array([zc + 3.5]),
                              np.array([zc + 3.5 + 12.0]), 8)
        _fill(img, cross, st.asphalt)


def _draw_lines(img: np.ndarray, scene: Scene) -> None:
    st = scene.style
    for line in scene.lines:
        ivals = line_visible_intervals(scene, line)
        if not len(ivals) or line.wear <= 0:
            continue
        half = line.width / 2
        n = len(ivals)
        samples = 48 if not line.dashed else 8
        polys = _ground_quads(scene, np.full(n, line.offset - half), np.full(n, line.offset + half),
                              ivals[:, 0], ivals[:, 1], samples)
        _fill(img, polys, _mix(st.asphalt, line.colour, line.wear))


def _ego_centre(scene: Scene) -> float:
    left = [ln.offset for ln in scene.lines if ln.index < 0]
    right = [ln.offset for ln in scene.lines if ln.index > 0]
    return (max(left) + min(right)) / 2 if left and right else 0.0


def _draw_marks(img: np.ndarray, scene: Scene) -> None:
    """Arrows in the ego lane; the stop line and crosswalk of a crossroad."""
    cam, st = scene.camera, scene.style
    paint = _mix(st.asphalt, (0.92, 0.93, 0.94), 0.9)
    centre = _ego_centre(scene)
    for z0 in st.arrows:
        # straight-ahead arrow: shaft 4 m, head 2.5 m, in (lateral offset, depth) relative to the lane centre
        shape = np.array([[-0.15, 0.0], [0.15, 0.0], [0.15, 4.0], [0.6, 4.0], [0.0, 6.5], [-0.6, 4.0], [-0.15, 4.0]])
        z = z0 + shape[:, 1]
        u, v = cam.project(lateral(scene, centre + shape[:, 0], z), z)
        _fill(img, [_poly(u, v)], paint)
    if st.crossing is not None:
        zc = st.crossing
        stripes = np.arange(scene.road_left + 0.3, scene.road_right - 0.5, 1.1)
        _fill(img, _ground_quads(scene, stripes, stripes + 0.55, np.full(len(stripes), zc),
                                 np.full(len(stripes), zc + 3.0), 4), paint)
        stop = _ground_quads(scene, np.array([scene.road_left]), np.array([scene.road_right]),
                             np.array([zc - 2.0]), np.array([zc - 1.6]), 4)
        _fill(img, stop, paint)


def _vehicle_boxes(scene: Scene) -> list[tuple[int, int, int, int, object]]:
    cam = scene.camera
    boxes = []
    for veh in scene.vehicles:  # far to near: nearer vehicles are drawn over farther ones
        z = np.array([veh.z])
        x = lateral(scene, veh.lateral, z)
        ul, vb = cam.project(x - veh.width / 2, z)
        ur, _ = cam.project(x + veh.width / 2, z)
        top = vb - cam.fy * veh.height / z
        boxes.append((int(round(ul[0])), int(round(top[0])), int(round(ur[0])), int(round(vb[0])), veh))
    return boxes


def _draw_vehicles(img: np.ndarray, scene: Scene) -> list[tuple[int, int, int, int]]:
    """Draw the vehicles; return their taillight rectangles (lit at night)."""
    lights = []
    for x0, y0, x1, y1, veh in _vehicle_boxes(scene):
        w, h = max(x1 - x0, 2), max(y1 - y0, 2)
        body = _to_bgr8(veh.colour)  # type: ignore[attr-defined]
        dark = tuple(c * 0.55 for c in body)
        cv2.rectangle(img, (x0 - w // 20, y1 - h // 12), (x1 + w // 20, y1 + max(h // 30, 1)), (25, 25, 25), -1)
        cv2.rectangle(img, (x0, y0), (x1, y1 - h // 10), body, -1)
        if not veh.truck:  # type: ignore[attr-defined]
            cv2.rectangle(img, (x0 + w // 8, y0 + h // 12), (x1 - w // 8, y0 + (2 * h) // 5), (45, 40, 40), -1)
        cv2.rectangle(img, (x0, y1 - h // 4), (x1, y1 - h // 10), dark, -1)
        for wx in (x0 + w // 20, x1 - w // 20 - w // 6):
            cv2.rectangle(img, (wx, y1 - h // 8), (wx + w // 6, y1), (20, 20, 20), -1)
        ly = y0 + (11 * h) // 20
        lw, lh = max(w // 7, 1), max(h // 10, 1)
        for lx in (x0 + w // 25, x1 - w // 25 - lw):
            cv2.rectangle(img, (lx, ly), (lx + lw, ly + lh), (30, 30, 190), -1)
            lights.append((lx, ly, lx + lw, ly + lh))
    return lights


def _half_grid(cam: Camera) -> tuple[np.ndarray, np.ndarray]:
    """Full-resolution x and y of the pixel centres of the half-resolution light maps."""
    h2, w2 = (cam.height + 1) // 2, (cam.width + 1) // 2
    return np.arange(w2, dtype=np.float32) * 2 + 0.5, np.arange(h2, dtype=np.float32) * 2 + 0.5


def _gain(scene: Scene) -> np.ndarray | None:
    """Spatially varying light at half resolution, ``(ceil(H/2), ceil(W/2))`` float32: tree shadows darken, night
    headlights light the road ahead.  ``None`` when the light is uniform (a plain day scene)."""
    cam, st = scene.camera, scene.style
    if not st.shadows and not st.night:
        return None
    xs, ys = _half_grid(cam)
    gain = np.full((len(ys), len(xs)), st.ambient if st.night else 1.0, np.float32)
    if st.shadows:
        mask = np.zeros(gain.shape, np.uint8)
        for z0, depth, slant, dark in st.shadows:
            lat = np.linspace(-40.0, 40.0, 9)
            za = np.maximum(z0 + slant * lat, 1.0)
            zb = np.maximum(za + depth, 1.5)
            ua, va = cam.project(lateral(scene, lat, za), za)
            ub, vb = cam.project(lateral(scene, lat, zb), zb)
            u = np.concatenate([ua, ub[::-1]]) * 0.5
            v = np.concatenate([va, vb[::-1]]) * 0.5
            layer = np.zeros_like(mask)
            cv2.fillPoly(layer, [_poly(u, v)], int(round(dark * 255)), cv2.LINE_AA, _SHIFT)
            np.maximum(mask, layer, out=mask)
        gain *= 1.0 - cv2.blur(mask, (3, 3)).astype(np.float32) / 255.0
    if st.night:  # headlights: a wide beam on the road ahead, brightest at the bottom centre
        bx = np.exp(-(((xs - cam.cx) / (0.5 * cam.width)) ** 2))
        by = np.exp(-(((ys - 1.1 * cam.height) / (0.6 * (cam.height - cam.cy))) ** 2))
        by[ys < cam.cy] = 0.0
        gain += st.headlight * by[:, None] * bx[None, :]
    return gain


def _light(scene: Scene, rng: np.random.Generator) -> np.ndarray:
    """Additive light at half resolution, in grey levels (int16): road texture (smooth blotches), sensor grain and
    glare (a low sun or oncoming headlights, saturating)."""
    cam, st = scene.camera, scene.style
    xs, ys = _half_grid(cam)
    coarse = rng.standard_normal((cam.height // 16 + 2, cam.width // 16 + 2), dtype=np.float32)
    add = cv2.resize(coarse, (len(xs), len(ys)), interpolation=cv2.INTER_LINEAR) * np.float32(st.texture * 255)
    add += rng.standard_normal((len(ys), len(xs)), dtype=np.float32) * np.float32(st.grain * 255)
    add[ys < cam.cy] *= 0.15  # the sky is smooth
    if st.glare is not None:
        gu, gv, radius, strength = st.glare
        gx = np.exp(-(((xs - gu) / radius) ** 2))
        gy = np.exp(-(((ys - gv) / radius) ** 2))
        add += (strength * 255) * gy[:, None] * gx[None, :]
    return np.rint(add).astype(np.int16)


def _full(field: np.ndarray, cam: Camera, interpolation: int) -> np.ndarray:
    """A half-resolution single-channel map as a full-resolution 3-channel one."""
    return cv2.resize(cv2.merge([field, field, field]), (cam.width, cam.height), interpolation=interpolation)


def render(scene: Scene, rng: np.random.Generator) -> np.ndarray:
    """The camera image of ``scene``: ``ndarray of shape (H, W, 3)``, uint8, BGR (OpenCV's channel order).

    ``rng`` draws the texture and sensor noise only, so the same scene and generator state give the same image.

    Examples
    --------
    >>> from lanebench.synth.scene import sample_scene
    >>> from lanebench.synth.tusimple import PROFILE
    >>> rng = np.random.default_rng(1)
    >>> img = render(sample_scene(rng, PROFILE), rng)
    >>> img.shape, img.dtype
    ((720, 1280, 3), dtype('uint8'))
    """
    cam, st = scene.camera, scene.style
    img = _background(scene)
    _draw_road(img, scene)
    if scene.label_lanes:
        _draw_lines(img, scene)
    _draw_marks(img, scene)
    lights = _draw_vehicles(img, scene)
    # out = img * tint * gain + light; OpenCV saturates each step to 0..255 (cvRound)
    tint = np.asarray(st.tint, np.float64) * st.gain
    gain = _gain(scene)
    if gain is None:
        lut = np.clip(np.rint(np.arange(256)[:, None] * tint[None, :]), 0, 255).astype(np.uint8)
        img = cv2.LUT(img, lut.reshape(256, 1, 3))
    else:
        scale = cv2.merge([gain * np.float32(t) for t in tint])
        img = cv2.multiply(img, cv2.resize(scale, (cam.width, cam.height), interpolation=cv2.INTER_LINEAR),
                           dtype=cv2.CV_8U)
    img = cv2.add(img, _full(_light(scene, rng), cam, cv2.INTER_NEAREST), dtype=cv2.CV_8U)
    if st.night:
        for x0, y0, x1, y1 in lights:  # taillights glow in the dark
            cv2.rectangle(img, (x0, y0), (x1, y1), (90, 90, 255), -1)
    return cv2.GaussianBlur(img, (3, 3), 0.7)
