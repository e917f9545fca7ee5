"""Road scenes for synthetic datasets: pure geometry, no pixels.

A scene is a flat road seen by a pinhole camera with no pitch or roll.  Camera coordinates are x to the right,
y down, z forward (metres); the ground is the plane ``y = camera height``.  A point ``(X, h, Z)`` projects to

    u = fx * X / Z + cx,    v = fy * h / Z + cy,

so the horizon is the row ``v = cy`` and image row ``v > cy`` sees the ground at ``Z = fy * h / (v - cy)``.  The
intrinsic matrix is what LLAMAS stores as ``projection_matrix``.

The road centre line bends as ``c(Z) = yaw * Z + curvature * Z**2 / 2 + curvature_rate * Z**3 / 6`` (a clothoid
to third order) and each lane line is the centre line moved sideways by a fixed offset, so all lines meet near one
vanishing point.  Everything here is a pure function of its arguments; randomness comes in only through the
``numpy.random.Generator`` given to :func:`sample_scene`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np

__all__ = [
    "CATEGORIES", "Camera", "LaneLine", "Profile", "Scene", "Style", "Vehicle", "dash_intervals",
    "lane_rows", "lateral", "line_visible_intervals", "remove_intervals", "sample_scene",
]

#: Scene styles, named after the CULane test categories (every dataset uses a subset).
CATEGORIES: tuple[str, ...] = ("normal", "crowd", "hlight", "shadow", "noline", "arrow", "curve", "cross", "night")


@dataclass(frozen=True)
class Camera:
    """A pinhole camera over a flat ground plane.

    Examples
    --------
    >>> cam = Camera(width=1640, height=590, fx=1000.0, fy=1000.0, cx=820.0, cy=270.0, cam_height=1.5)
    >>> cam.project(np.array([0.0]), np.array([15.0]))
    (array([820.]), array([370.]))
    >>> float(cam.row_to_z(370.0))
    15.0
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    cam_height: float

    def project(self, x: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Image ``(u, v)`` of ground points at lateral ``x`` and depth ``z`` (arrays of the same shape)."""
        return self.fx * x / z + self.cx, self.fy * self.cam_height / z + self.cy

    def row_to_z(self, v: np.ndarray | float) -> np.ndarray:
        """Depth of the ground seen at image row ``v`` (rows below the horizon only)."""
        return self.fy * self.cam_height / (np.asarray(v, dtype=np.float64) - self.cy)

    def unproject(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ground point ``(x, z)`` seen at pixel ``(u, v)``."""
        z = self.row_to_z(v)
        return (np.asarray(u, dtype=np.float64) - self.cx) * z / self.fx, z

    @property
    def matrix(self) -> list[list[float]]:
        """The 3x3 intrinsic matrix as nested lists (LLAMAS ``projection_matrix``)."""
        return [[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1]]


@dataclass(frozen=True)
class LaneLine:
    """One painted lane line.

    ``index`` says where the line is relative to the ego lane: ``-1`` is its left line, ``-2`` the next one to the
    left, ``+1`` its right line, ``+2`` the next one to the right (CULane slots 1, 0, 2, 3; LLAMAS ``l0``, ``l1``,
    ``r0``, ``r1``).  ``offset`` is the lateral position in metres.  ``wear`` scales the paint's contrast
    (0 = invisible, 1 = fresh).  ``worn`` lists depth intervals ``(start, end)`` (m, sorted, disjoint) where the
    paint has worn away completely; the line is still there (and labelled) along them.
    """

    index: int
    offset: float
    dashed: bool
    dash_length: float
    gap_length: float
    phase: float
    width: float
    colour: tuple[float, float, float]
    wear: float
    worn: tuple[tuple[float, float], ...] = ()


@dataclass(frozen=True)
class Vehicle:
    """A box-shaped vehicle standing on the road: centre ``lateral`` (m), rear at depth ``z`` (m)."""

    lateral: float
    z: float
    width: float
    height: float
    colour: tuple[float, float, float]
    truck: bool = False


@dataclass(frozen=True)
class Style:
    """How the scene looks (lighting and extra road marks); the lanes do not depend on it."""

    category: str = "normal"
    gain: float = 1.0
    tint: tuple[float, float, float] = (1.0, 1.0, 1.0)
    night: bool = False
    ambient: float = 1.0
    headlight: float = 0.0
    glare: tuple[float, float, float, float] | None = None  # (u, v, radius px, strength)
    shadows: tuple[tuple[float, float, float, float], ...] = ()  # (z0, depth m, slant dz/dx, darkness)
    arrows: tuple[float, ...] = ()  # depth of each arrow's tail in the ego lane (m)
    crossing: float | None = None  # depth of the near edge of a crossroad (m)
    sky: tuple[tuple[float, float, float], tuple[float, float, float]] = ((0.85, 0.7, 0.5), (0.95, 0.9, 0.85))
    terrain: tuple[float, float, float] = (0.3, 0.45, 0.35)
    asphalt: tuple[float, float, float] = (0.42, 0.42, 0.42)
    texture: float = 0.04
    grain: float = 0.02


@dataclass(frozen=True)
class Scene:
    """Everything needed to draw a frame and to write its labels.

    ``lines`` are sorted left to right.  Lane lines are painted and labelled between ``z_near`` (the bottom image
    row) and ``z_far``; ``road_left`` / ``road_right`` are the lateral positions of the asphalt's edges.
    """

    camera: Camera
    yaw: float
    curvature: float
    curvature_rate: float
    z_far: float
    lines: tuple[LaneLine, ...]
    road_left: float
    road_right: float
    vehicles: tuple[Vehicle, ...] = ()
    style: Style = field(default_factory=Style)
    label_lanes: bool = True  # False for crossroads: CULane labels no lane there

    @property
    def z_near(self) -> float:
        """Depth of the ground at the bottom image row."""
        return float(self.camera.row_to_z(self.camera.height - 1))

    @property
    def top_row(self) -> float:
        """Image row where the lane lines end (the row of ``z_far``)."""
        return float(self.camera.project(np.zeros(1), np.array([self.z_far]))[1][0])


def lateral(scene: Scene, offset: float | np.ndarray, z: np.ndarray) -> np.ndarray:
    """Lateral position (m) at depth ``z`` of a line that is ``offset`` metres from the road's centre line.

    >>> cam = Camera(100, 100, 100.0, 100.0, 50.0, 40.0, 1.5)
    >>> s = Scene(cam, yaw=0.0, curvature=0.01, curvature_rate=0.0, z_far=50.0, lines=(), road_left=-5,
    ...           road_right=5)
    >>> lateral(s, 1.0, np.array([0.0, 10.0])).tolist()
    [1.0, 1.5]
    """
    z = np.asarray(z, dtype=np.float64)
    return offset + z * (scene.yaw + z * (scene.curvature / 2 + z * scene.curvature_rate / 6))


def lane_rows(scene: Scene, line: LaneLine, rows: np.ndarray) -> np.ndarray:
    """Image x of ``line`` at each image row in ``rows``; NaN where the row is above the line's end or at or
    above the horizon.  Rows below the image (``v >= height``) are allowed: their x is the line's extension.
    """
    rows = np.asarray(rows, dtype=np.float64)
    cam = scene.camera
    x = np.full(rows.shape, np.nan)
    ok = rows >= scene.top_row - 1e-9
    ok &= rows > cam.cy
    z = cam.row_to_z(rows[ok])
    x[ok] = cam.fx * lateral(scene, line.offset, z) / z + cam.cx
    return x


def dash_intervals(line: LaneLine, z0: float, z1: float) -> np.ndarray:
    """Painted intervals ``[start, end]`` (m, shape ``(K, 2)``) of ``line`` between depths ``z0`` and ``z1``.

    A solid line is one interval.  A dashed line is painted where ``(z + phase) mod period < dash_length``.

    >>> solid = LaneLine(1, 1.8, False, 3.0, 9.0, 0.0, 0.15, (1, 1, 1), 1.0)
    >>> dash_intervals(solid, 5.0, 50.0).tolist()
    [[5.0, 50.0]]
    >>> dashed = LaneLine(1, 1.8, True, 3.0, 9.0, 0.0, 0.15, (1, 1, 1), 1.0)
    >>> dash_intervals(dashed, 5.0, 30.0).tolist()
    [[12.0, 15.0], [24.0, 27.0]]
    """
    if not line.dashed:
        return np.array([[z0, z1]], dtype=np.float64)
    period = line.dash_length + line.gap_length
    first = np.floor((z0 + line.phase) / period)
    last = np.ceil((z1 + line.phase) / period)
    starts = np.arange(first, last + 1) * period - line.phase
    ivals = np.stack([starts, starts + line.dash_length], axis=1)
    ivals = np.clip(ivals, z0, z1)
    return ivals[ivals[:, 1] - ivals[:, 0] > 1e-6]


def remove_intervals(ivals: np.ndarray, holes: np.ndarray) -> np.ndarray:
    """What is left of the intervals ``ivals`` (shape ``(K, 2)``) after cutting out ``holes`` (shape ``(M, 2)``,
    sorted and disjoint); intervals of what is left, shape ``(L, 2)``, in the order of ``ivals``.

    >>> remove_intervals(np.array([[0.0, 10.0], [12.0, 20.0]]), np.array([[2.0, 3.0], [9.0, 13.0]])).tolist()
    [[0.0, 2.0], [3.0, 9.0], [13.0, 20.0]]
    """
    ivals = np.asarray(ivals, dtype=np.float64).reshape(-1, 2)
    holes = np.asarray(holes, dtype=np.float64).reshape(-1, 2)
    if not len(holes):
        return ivals
    # the complement of the holes, as intervals, intersected with every interval of ivals at once
    keep = np.stack([np.concatenate([[-np.inf], holes[:, 1]]), np.concatenate([holes[:, 0], [np.inf]])], axis=1)
    lo = np.maximum(ivals[:, None, 0], keep[None, :, 0])
    hi = np.minimum(ivals[:, None, 1], keep[None, :, 1])
    ok = hi - lo > 1e-6
    return np.stack([lo[ok], hi[ok]], axis=1)


def line_visible_intervals(scene: Scene, line: LaneLine) -> np.ndarray:
    """Painted intervals of ``line`` between the bottom row and ``z_far`` (see :func:`dash_intervals`), less the
    stretches where its paint is worn away (``line.worn``)."""
    return remove_intervals(dash_intervals(line, scene.z_near, scene.z_far), np.asarray(line.worn).reshape(-1, 2))


# ---------------------------------------------------------------------------------------------------------------
# random scenes


@dataclass(frozen=True)
class Profile:
    """Camera and road statistics of one benchmark's footage.

    Ranges are ``(low, high)`` of a uniform draw.  ``lines_left`` / ``lines_right`` weight the number of lane lines
    on each side of the ego car (index 0 = one line); ``max_lines`` caps their sum.
    """

    width: int
    height: int
    focal: tuple[float, float]
    aspect: tuple[float, float]  # fy / fx
    cx_jitter: float
    cy: tuple[float, float]
    cam_height: tuple[float, float]
    lane_width: tuple[float, float]
    top_gap: tuple[float, float]  # rows between the horizon and the lines' end
    lines_left: tuple[float, ...]
    lines_right: tuple[float, ...]
    max_lines: int
    gentle_curvature: float
    strong_curvature: tuple[float, float]
    yellow_left: float
    category_weights: Mapping[str, float]


def _float32(value: float) -> float:
    return float(np.float32(value))


def _u(rng: np.random.Generator, lo_hi: tuple[float, float]) -> float:
    return float(rng.uniform(lo_hi[0], lo_hi[1]))


def _line_counts(rng: np.random.Generator, profile: Profile, max_lines: int) -> tuple[int, int]:
    pl = np.asarray(profile.lines_left) / np.sum(profile.lines_left)
    pr = np.asarray(profile.lines_right) / np.sum(profile.lines_right)
    while True:
        n_left = int(rng.choice(len(pl), p=pl)) + 1
        n_right = int(rng.choice(len(pr), p=pr)) + 1
        if n_left + n_right <= max_lines:
            return n_left, n_right


#: Worn paint (``noline``): contrast as a fraction of fresh paint, and the lengths (m) of the stretches of paint
#: left and of paint gone, drawn alternately along the line out to ``_WORN_RANGE`` m.
_WORN_WEAR = (0.15, 0.3)
_WORN_KEPT = (1.5, 8.0)
_WORN_GONE = (1.0, 5.0)
_WORN_RANGE = 300.0


def _worn_gaps(rng: np.random.Generator) -> tuple[tuple[float, float], ...]:
    """Depth intervals where a worn line's paint is gone: paint and gaps alternate with random lengths, so about
    40 % of the line is bare (real CULane "No line" frames: faint, worn, partly missing markings)."""
    n = int(np.ceil(_WORN_RANGE / (_WORN_KEPT[0] + _WORN_GONE[0])))
    kept = rng.uniform(*_WORN_KEPT, size=n)
    gone = rng.uniform(*_WORN_GONE, size=n)
    start = -float(rng.uniform(0.0, _WORN_KEPT[1] + _WORN_GONE[1]))  # random phase, the first gap may start below 0
    gap_start = start + np.cumsum(kept) + np.concatenate([[0.0], np.cumsum(gone)[:-1]])
    gap_end = gap_start + gone
    ok = (gap_end > 0.0) & (gap_start < _WORN_RANGE)
    return tuple((float(a), float(b)) for a, b in zip(gap_start[ok], gap_end[ok], strict=True))


def _lines(rng: np.random.Generator, profile: Profile, n_left: int, n_right: int, lane_w: float,
           category: str) -> tuple[LaneLine, ...]:
    ego_centre = -float(rng.uniform(-0.35, 0.35)) * lane_w
    dash = float(rng.uniform(2.5, 6.0))
    gap = dash * float(rng.uniform(1.5, 3.0))
    indices = list(range(-n_left, 0)) + list(range(1, n_right + 1))
    lines = []
    for idx in indices:
        k = -idx - 1 if idx < 0 else idx - 1  # 0 for the ego lane's own lines
        offset = ego_centre + (-1 if idx < 0 else 1) * (lane_w / 2 + k * lane_w)
        outer = idx == -n_left or idx == n_right
        dashed = bool(rng.random() < (0.2 if outer else 0.85))
        yellow = idx == -n_left and rng.random() < profile.yellow_left
        colour = (0.15, 0.75, 0.9) if yellow else (0.93, 0.94, 0.95)
        wear = float(rng.uniform(*_WORN_WEAR)) if category == "noline" else float(rng.uniform(0.7, 1.0))
        line = LaneLine(
            index=idx, offset=float(offset), dashed=dashed, dash_length=dash, gap_length=gap,
            phase=float(rng.uniform(0, dash + gap)), width=float(rng.uniform(0.12, 0.2)), colour=colour, wear=wear,
        )
        if category == "noline":  # drawn after the line so that the other styles draw exactly what they did
            line = replace(line, worn=_worn_gaps(rng))
        lines.append(line)
    return tuple(lines)


def _vehicles(rng: np.random.Generator, lines: tuple[LaneLine, ...], category: str,
              z_far: float) -> tuple[Vehicle, ...]:
    if category == "crowd":
        count = int(rng.integers(4, 9))
    elif category == "cross":
        count = int(rng.integers(0, 2))
    else:
        count = int(rng.choice(4, p=[0.35, 0.35, 0.2, 0.1]))
    offsets = [ln.offset for ln in lines]
    lanes = [(a, b) for a, b in zip(offsets[:-1], offsets[1:], strict=True)]
    placed: list[Vehicle] = []
    for _ in range(count * 4):
        if len(placed) == count or not lanes:
            break
        lane = int(rng.integers(len(lanes)))
        left, right = lanes[lane]
        ego_lane = left < 0 < right
        z_lo = 12.0 if ego_lane else 6.0
        z = float(rng.uniform(z_lo, min(70.0, 0.8 * z_far)))
        centre = (left + right) / 2 + float(rng.uniform(-0.3, 0.3))
        if any(abs(v.lateral - centre) < 2.0 and abs(v.z - z) < 9.0 for v in placed):
            continue
        truck = bool(rng.random() < 0.15)
        width = float(rng.uniform(2.3, 2.6)) if truck else float(rng.uniform(1.7, 2.0))
        height = float(rng.uniform(2.8, 3.6)) if truck else float(rng.uniform(1.35, 1.8))
        colour = tuple(float(c) for c in rng.uniform(0.05, 0.95, size=3))
        if truck:
            colour = (float(rng.uniform(0.6, 0.9)),) * 3
        placed.append(Vehicle(centre, z, width, height, colour, truck))  # type: ignore[arg-type]
    return tuple(sorted(placed, key=lambda v: -v.z))


def _style(rng: np.random.Generator, cam: Camera, category: str, lines: tuple[LaneLine, ...],
           z_far: float) -> Style:
    overcast = rng.random() < 0.3
    sky_top = (0.8, 0.8, 0.8) if overcast else tuple(float(c) for c in rng.uniform([0.75, 0.55, 0.35],
                                                                                   [0.95, 0.75, 0.55]))
    sky_low = tuple(float(c) for c in rng.uniform([0.85, 0.85, 0.8], [0.97, 0.95, 0.95]))
    grey = float(rng.uniform(0.3, 0.5))
    asphalt = tuple(grey * float(t) for t in rng.uniform(0.95, 1.05, size=3))
    terrain = tuple(float(c) for c in rng.choice([[0.25, 0.45, 0.3], [0.35, 0.5, 0.55], [0.5, 0.5, 0.5],
                                                  [0.2, 0.35, 0.25]]) * rng.uniform(0.8, 1.2))
    kw: dict = dict(
        category=category, gain=float(rng.uniform(0.8, 1.15)),
        tint=tuple(float(t) for t in rng.uniform(0.95, 1.05, size=3)),
        sky=(sky_top, sky_low), terrain=terrain, asphalt=asphalt,
        texture=float(rng.uniform(0.015, 0.04)), grain=float(rng.uniform(0.01, 0.025)),
    )
    if category == "night":
        kw.update(night=True, ambient=float(rng.uniform(0.2, 0.35)), headlight=float(rng.uniform(0.4, 0.75)),
                  gain=1.0, sky=((0.05, 0.04, 0.04), (0.12, 0.1, 0.1)))
    if category == "hlight":
        kw["glare"] = (float(rng.uniform(0.25, 0.75) * cam.width), float(cam.cy + rng.uniform(-40, 60)),
                       float(rng.uniform(0.12, 0.3) * cam.width), float(rng.uniform(0.7, 1.2)))
    if category == "shadow":
        kw["shadows"] = tuple(
            (float(rng.uniform(4.0, min(40.0, 0.6 * z_far))), float(rng.uniform(1.5, 6.0)),
             float(rng.uniform(-0.6, 0.6)), float(rng.uniform(0.35, 0.65)))
            for _ in range(int(rng.integers(2, 6)))
        )
    if category == "arrow":
        kw["arrows"] = tuple(float(rng.uniform(5.0, 10.0)) + 14.0 * k for k in range(int(rng.integers(1, 3))))
    if category == "cross":
        kw["crossing"] = float(rng.uniform(10.0, 25.0))
    return Style(**kw)


def sample_scene(rng: np.random.Generator, profile: Profile, category: str = "normal", *,
                 max_lines: int | None = None) -> Scene:
    """Draw a random scene for ``profile`` in the style ``category`` (one of :data:`CATEGORIES`).

    Parameters
    ----------
    rng:
        The only source of randomness: the same generator state gives the same scene.
    profile:
        Camera and road statistics (each synthetic format's ``PROFILE``, e.g.
        :data:`lanebench.synth.culane.PROFILE`).
    category:
        Scene style: ``curve`` bends the road strongly, ``noline`` wears the paint (faint, with stretches gone;
        the lanes are still there), ``cross`` is a crossroad whose lanes are not labelled, the others change light,
        traffic and road marks.
    max_lines:
        Cap on the number of lane lines (2 to 6); defaults to the profile's.

    Examples
    --------
    >>> from lanebench.synth.culane import PROFILE
    >>> s = sample_scene(np.random.default_rng(0), PROFILE, "curve")
    >>> 2 <= len(s.lines) <= 6, [ln.index for ln in s.lines] == sorted(ln.index for ln in s.lines)
    (True, True)
    >>> abs(s.curvature) >= 0.003
    True
    """
    if category not in CATEGORIES:
        raise ValueError(f"unknown scene category {category!r}; choose one of: {', '.join(CATEGORIES)}")
    max_lines = profile.max_lines if max_lines is None else max_lines
    if not 2 <= max_lines <= 6:
        raise ValueError(f"max_lines must be between 2 and 6, got {max_lines}")
    focal = _u(rng, profile.focal)
    f32 = _float32  # intrinsics are float32 values, as in LLAMAS' projection matrices
    cam = Camera(
        width=profile.width, height=profile.height, fx=f32(focal), fy=f32(focal * _u(rng, profile.aspect)),
        cx=f32(profile.width / 2 + rng.uniform(-profile.cx_jitter, profile.cx_jitter)), cy=f32(_u(rng, profile.cy)),
        cam_height=_u(rng, profile.cam_height),
    )
    lane_w = _u(rng, profile.lane_width)
    n_left, n_right = _line_counts(rng, profile, max_lines)
    lines = _lines(rng, profile, n_left, n_right, lane_w, category)
    if category == "curve":
        curvature = float(rng.choice([-1.0, 1.0]) * rng.uniform(*profile.strong_curvature))
    else:
        curvature = float(np.clip(rng.normal(0.0, profile.gentle_curvature / 2), -profile.gentle_curvature,
                                  profile.gentle_curvature))
    z_far = float(cam.row_to_z(cam.cy + _u(rng, profile.top_gap)))
    if category == "cross":
        z_far = min(z_far, 60.0)
    shoulder_l, shoulder_r = float(rng.uniform(0.3, 2.5)), float(rng.uniform(0.3, 2.5))
    return Scene(
        camera=cam, yaw=float(rng.uniform(-0.02, 0.02)), curvature=curvature,
        curvature_rate=float(rng.uniform(-2e-6, 2e-6)), z_far=z_far, lines=lines,
        road_left=lines[0].offset - shoulder_l, road_right=lines[-1].offset + shoulder_r,
        vehicles=_vehicles(rng, lines, category, z_far), style=_style(rng, cam, category, lines, z_far),
        label_lanes=category != "cross",
    )
