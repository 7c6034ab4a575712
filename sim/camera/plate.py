"""The part, its defects and the camera: the geometry every camera engine shares.

One camera model (:func:`camera`, :func:`image_size`, :func:`camera_rays`) so that the numpy,
GL and Mitsuba images align pixel for pixel; the plate z = 0 with its defect height field
h(x, y) <= 0 and its analytic gradient; the albedo map; the projector pattern laid on the plate
with an exact box integral (summed-area table); and the rule that picks the cheap (normal map)
or the full (parallax) path. Conventions are those of :mod:`sim.camera.scene`; the defect
geometry is drawn and justified in docs/camera-physics.md.

Pixel (i, j) is column i from the left, row j from the top; its centre is at image coordinates
u = i + 0.5 - W/2 (right), v = H/2 - (j + 0.5) (up), and the principal point is the image
centre. Sub-sample (a, b) of an n x n supersampling sits at the centre of stratum (a, b).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from cell import patterns
from sim.camera.scene import DefectKind, Defects, Scene

DEPTH_MM = 0.05  # crater and crack depth
CRACK_WIDTH_MM = 0.1  # full width of the crack's cosine groove
CRACK_TAPER_MM = 0.05  # cosine window over the last 0.05 mm of the crack's length
# Cheap path (normal map only) when the parallax depth * tan(angle) is below this fraction of
# a pixel and of a pattern region (see needs_parallax). Shifting the pattern by a fraction q of
# a pixel (or of a region, when regions are smaller) moves a pixel's mean by at most q x the
# local contrast, so 1/256 keeps the 8-bit images equal to within 1 DN; 5% measured up to 9 DN.
PARALLAX_FRACTION = 1 / 256


# ------------------------------------------------------------------------------------ camera


@dataclass(frozen=True)
class Camera:
    """Pinhole camera of a scene. Vectors in plate coordinates [mm]; ``focal_px`` is the focal
    length in pixels (px_per_mm x camera distance, so the scale at the centre is px_per_mm)."""

    origin_mm: NDArray[np.float64]
    forward: NDArray[np.float64]
    right: NDArray[np.float64]
    up: NDArray[np.float64]
    focal_px: float
    width_px: int
    height_px: int

    def intrinsics(self) -> tuple[float, float, float, float]:
        """(fx, fy, cx, cy) in pixels, image origin at the top-left corner of pixel (0, 0)."""
        return self.focal_px, self.focal_px, self.width_px / 2, self.height_px / 2

    def pose(self) -> NDArray[np.float64]:
        """Camera-to-world 4x4 in the OpenGL convention (x right, y up, looking along -z)."""
        m = np.eye(4)
        m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = self.right, self.up, -self.forward, self.origin_mm
        return m


def _camera_frame(scene: Scene) -> tuple[NDArray, NDArray, NDArray, NDArray, float]:
    v = math.radians(scene.view_deg)
    d = scene.camera_distance_mm
    origin = np.array([-d * math.sin(v), 0.0, d * math.cos(v)])
    forward = np.array([math.sin(v), 0.0, -math.cos(v)])
    right = np.array([math.cos(v), 0.0, math.sin(v)])
    up = np.array([0.0, 1.0, 0.0])
    return origin, forward, right, up, scene.px_per_mm * d


def image_size(scene: Scene) -> tuple[int, int]:
    """(width_px, height_px): the plate's whole projection, symmetric about the optical axis,
    plus ``margin_px`` on each side; at least 1 x 1."""
    origin, forward, right, up, focal = _camera_frame(scene)
    half = scene.plate_mm / 2
    corners = np.array([[sx * half, sy * half, 0.0] for sx in (-1, 1) for sy in (-1, 1)])
    rel = corners - origin
    depth = rel @ forward
    u = np.abs(rel @ right) / depth * focal
    v = np.abs(rel @ up) / depth * focal
    # 1e-6 keeps an exact fit (180.0 px) from rounding up to the next pixel pair.
    w = max(1, 2 * math.ceil(float(u.max()) - 1e-6))
    h = max(1, 2 * math.ceil(float(v.max()) - 1e-6))
    return w + 2 * scene.margin_px, h + 2 * scene.margin_px


def camera(scene: Scene) -> Camera:
    origin, forward, right, up, focal = _camera_frame(scene)
    w, h = image_size(scene)
    return Camera(origin, forward, right, up, focal, w, h)


@dataclass(frozen=True)
class Rays:
    """Camera rays of rows ``row0 .. row0 + directions.shape[0]``: one origin, unit directions
    (rows, W, sub*sub, 3) ordered stratum by stratum (a fastest along u)."""

    origin_mm: NDArray[np.float64]
    directions: NDArray[np.float64]
    sub: int
    row0: int


def camera_rays(scene: Scene, sub: int = 1, rows: slice | None = None) -> Rays:
    """The rays of every sub-sample of every pixel (or of a slice of rows, to bound memory)."""
    if sub < 1:
        raise ValueError(f"supersampling must be >= 1, got {sub}")
    cam = camera(scene)
    r0, r1, _ = (rows or slice(None)).indices(cam.height_px)
    offs = (np.arange(sub) + 0.5) / sub
    u = np.arange(cam.width_px)[:, None] + offs[None, :] - cam.width_px / 2  # (W, sub)
    v = cam.height_px / 2 - (np.arange(r0, r1)[:, None] + offs[None, :])  # (h, sub)
    a = u[None, :, None, :] / cam.focal_px  # (1, W, 1, sub): along u, fastest
    b = v[:, None, :, None] / cam.focal_px  # (h, 1, sub, 1)
    d = (
        cam.forward
        + a[..., None] * cam.right
        + b[..., None] * cam.up
        + np.zeros((r1 - r0, cam.width_px, sub, sub, 1))
    )
    d = d.reshape(r1 - r0, cam.width_px, sub * sub, 3)
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    return Rays(cam.origin_mm, d, sub, r0)


def intersect_plane(origin: NDArray, directions: NDArray) -> tuple[NDArray, NDArray]:
    """Points where rays meet z = 0, and the mask of rays that do (going down, in front)."""
    dz = directions[..., 2]
    t = np.zeros(dz.shape)
    np.divide(-origin[2], dz, out=t, where=dz < 0)
    hit = (dz < 0) & (t > 0)
    return origin + t[..., None] * directions, hit


def on_plate(scene: Scene, x: NDArray, y: NDArray) -> NDArray:
    half = scene.plate_mm / 2
    return (np.abs(x) <= half) & (np.abs(y) <= half)


def footprint_mm(scene: Scene, directions: NDArray, sub: int) -> tuple[NDArray, NDArray]:
    """Widths (along x, along y) [mm] on z = 0 of each sub-sample's 1/sub-pixel square, from the
    exact derivative of the ray-plane hit with respect to the image coordinates (the small
    shear of off-axis pixels is left out)."""
    cam = camera(scene)
    dd = directions / (directions @ cam.forward)[..., None]  # forward component 1
    dz = np.minimum(dd[..., 2], -1e-300)
    t = -cam.origin_mm[2] / dz
    dxdu = t * (cam.right[0] - cam.right[2] / dz * dd[..., 0]) / cam.focal_px
    dydv = t / cam.focal_px
    return np.abs(dxdu) / sub, np.abs(dydv) / sub


# ------------------------------------------------------------------------------ defects


def defect_area_mm2(kind: DefectKind, size_mm: float) -> float:
    """The area of one defect, for the success metric's estimated defect pixels."""
    if kind == "crater":
        return math.pi * (size_mm / 2) ** 2
    if kind == "crack":
        return size_mm * CRACK_WIDTH_MM
    if kind == "colour":
        return size_mm * size_mm
    if kind == "none":
        return 0.0
    raise ValueError(f"unknown defect kind {kind!r}")


def has_relief(defects: Defects) -> bool:
    return defects.kind in ("crater", "crack") and defects.count > 0


def local_offsets(defects: Defects, plate_mm: float, x: NDArray, y: NDArray):
    """(dx, dy) from each point to the nearest defect centre (defects never overlap)."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if defects.positions_mm is None:
        pitch = plate_mm / defects.grid
        half = plate_mm / 2
        ix = np.clip(np.floor((x + half) / pitch), 0, defects.grid - 1)
        iy = np.clip(np.floor((y + half) / pitch), 0, defects.grid - 1)
        return x - ((ix + 0.5) * pitch - half), y - ((iy + 0.5) * pitch - half)
    centres = defects.centres_mm(plate_mm)
    best = np.full(np.broadcast(x, y).shape, np.inf)
    dx = np.zeros_like(best)
    dy = np.zeros_like(best)
    for cx, cy in centres:
        ex, ey = x - cx, y - cy
        r2 = ex * ex + ey * ey
        closer = r2 < best
        best = np.where(closer, r2, best)
        dx, dy = np.where(closer, ex, dx), np.where(closer, ey, dy)
    return dx, dy


def _crack_window(v: NDArray, length: float) -> tuple[NDArray, NDArray]:
    """Cosine taper along the crack and its derivative d/dv."""
    v0 = length / 2 - CRACK_TAPER_MM
    av = np.abs(v)
    phase = np.clip((av - v0) / CRACK_TAPER_MM, 0, 1)
    w = np.where(av >= length / 2, 0.0, (1 + np.cos(np.pi * phase)) / 2)
    dw = np.where(
        (av > v0) & (av < length / 2),
        -np.pi / (2 * CRACK_TAPER_MM) * np.sin(np.pi * phase) * np.sign(v),
        0.0,
    )
    return w, dw


def height_and_gradient(
    defects: Defects, plate_mm: float, x: NDArray, y: NDArray
) -> tuple[NDArray, NDArray, NDArray]:
    """h(x, y) [mm] (<= 0 inside a crater or crack, 0 elsewhere) and its analytic gradient."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    shape = np.broadcast(x, y).shape
    zero = np.zeros(shape)
    if not has_relief(defects):
        return zero, zero.copy(), zero.copy()
    dx, dy = local_offsets(defects, plate_mm, x, y)
    s = defects.size_mm
    if defects.kind == "crater":
        rad = s / 2
        r = np.hypot(dx, dy)
        inside = r < rad
        h = np.where(inside, -DEPTH_MM * (1 + np.cos(np.pi * r / rad)) / 2, 0.0)
        # dh/dr * (dx, dy) / r, with sin(pi r / R) / r = (pi / R) sinc(r / R): finite at r = 0.
        k = np.where(inside, DEPTH_MM * np.pi**2 / (2 * rad * rad) * np.sinc(r / rad), 0.0)
        return h, k * dx, k * dy
    # crack: groove along y (across the plane of incidence), cosine profile across x.
    hw = CRACK_WIDTH_MM / 2
    across = np.abs(dx) < hw
    prof = np.where(across, (1 + np.cos(np.pi * dx / hw)) / 2, 0.0)
    dprof = np.where(across, -np.pi / (2 * hw) * np.sin(np.pi * dx / hw), 0.0)
    win, dwin = _crack_window(dy, s)
    return -DEPTH_MM * prof * win, -DEPTH_MM * dprof * win, -DEPTH_MM * prof * dwin


def height(defects: Defects, plate_mm: float, x: NDArray, y: NDArray) -> NDArray:
    return height_and_gradient(defects, plate_mm, x, y)[0]


def normal(defects: Defects, plate_mm: float, x: NDArray, y: NDArray) -> NDArray:
    """Unit surface normals (..., 3) from the analytic gradient: (-h_x, -h_y, 1) normalised."""
    _, gx, gy = height_and_gradient(defects, plate_mm, x, y)
    n = np.stack([-gx, -gy, np.ones_like(gx)], axis=-1)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def relief_half_extent_mm(defects: Defects) -> tuple[float, float]:
    """Half sizes (x, y) of one defect's relief, for ray marching."""
    if defects.kind == "crater":
        return defects.size_mm / 2, defects.size_mm / 2
    if defects.kind == "crack":
        return CRACK_WIDTH_MM / 2, defects.size_mm / 2
    return 0.0, 0.0


def albedo(scene: Scene, x: NDArray, y: NDArray) -> NDArray:
    """Diffuse albedo at (x, y): the material's, or defect_albedo inside a colour patch."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    base = np.full(np.broadcast(x, y).shape, scene.material.albedo)
    d = scene.defects
    if d.kind != "colour" or d.count == 0:
        return base
    dx, dy = local_offsets(d, scene.plate_mm, x, y)
    half = d.size_mm / 2
    inside = (np.abs(dx) < half) & (np.abs(dy) < half)
    return np.where(inside, scene.material.defect_albedo, base)


def max_view_angle_deg(scene: Scene) -> float:
    """The largest angle from the plate's normal of a camera ray reaching the plate."""
    origin = _camera_frame(scene)[0]
    half = scene.plate_mm / 2
    worst = 0.0
    for sx in (-1, 1):
        for sy in (-1, 1):
            rel = np.array([sx * half, sy * half, 0.0]) - origin
            worst = max(worst, math.degrees(math.acos(min(1.0, -rel[2] / np.linalg.norm(rel)))))
    return worst


def max_slope(defects: Defects) -> float:
    """An upper bound of |grad h| over the relief (the profiles' steepest slopes)."""
    if defects.kind == "crater":
        return DEPTH_MM * math.pi / defects.size_mm
    if defects.kind == "crack":
        return math.hypot(
            DEPTH_MM * math.pi / CRACK_WIDTH_MM, DEPTH_MM * math.pi / (2 * CRACK_TAPER_MM)
        )
    return 0.0


def needs_parallax(scene: Scene) -> bool:
    """True when the full (ray-marched) path changes the image by more than PARALLAX_FRACTION
    of full scale, by either of two effects of the defects' depth:

    - shift: depth x tan(max(view, light)) against a pixel or (projector) a pattern region,
      the view angle being the steepest camera ray over the plate (perspective adds up to
      1.6 deg at 300 mm). The screen's light-side shift is far below its blur, so only the view
      side counts there;
    - warp: a wall of slope s seen at angle v covers 1 / (1 - s tan v) of its normal-map image
      (the wall facing the camera more, the other less), so the share of a pixel each wall's
      shading gets moves by about s x tan(view). Resolved defects make this visible (a crack's
      walls are 57 deg steep: 4.6% at a 1.6 deg view); the rule requires s tan(view) below the
      fraction too, so at 300 mm every plate with relief takes the full path.

    Flat plates (golden, colour) never need it."""
    if not has_relief(scene.defects):
        return False
    view = max_view_angle_deg(scene)
    angle = view if scene.emitter == "screen" else max(view, abs(scene.light_deg))
    if angle >= 90:
        return True
    if max_slope(scene.defects) * math.tan(math.radians(view)) > PARALLAX_FRACTION:
        return True
    shift = DEPTH_MM * math.tan(math.radians(angle))
    scale = 1 / scene.px_per_mm
    if scene.emitter == "projector":
        scale = min(scale, scene.lighting.rog_mm)
    return shift > PARALLAX_FRACTION * scale


# ------------------------------------------------------------------------------ pattern


def light_direction(scene: Scene) -> NDArray[np.float64]:
    """Unit vector towards the light (+x side, light_deg from the normal; a negative light_deg
    puts it on the camera's side, -x)."""
    a = math.radians(scene.light_deg)
    return np.array([math.sin(a), 0.0, math.cos(a)])


def pattern_values(kind: str, levels: int, colour: bool, cols: int, rows: int) -> NDArray:
    """Linear RGB (rows, cols, 3) of each region; ``reference`` is uniform white."""
    if kind == "reference":
        return np.ones((rows, cols, 3))
    if colour:
        return patterns.rgb_grid(kind, levels, cols, rows)
    g = patterns.grey_grid(kind, levels, cols, rows)
    return np.repeat(g[..., None], 3, axis=-1)


class PlatePattern:
    """A pattern of square regions of ``rog_mm`` on a plane: region (col, row) covers
    x in [left + col rog, left + (col + 1) rog), y in (top - (row + 1) rog, top - row rog].

    Point look-ups and exact means over axis-aligned boxes (the summed-area table of the cell
    values, bilinearly interpolated, is the exact integral of the piecewise-constant pattern).
    Outside the square the edge regions extend (a shifted look-up of a point near the edge, or
    at a grazing light, stays finite and plausible).
    """

    def __init__(self, values: NDArray, rog_mm: float, left_mm: float, top_mm: float) -> None:
        self.values = np.asarray(values, dtype=np.float64)
        self.rows, self.cols = self.values.shape[:2]
        self.rog_mm = rog_mm
        self.left_mm = left_mm
        self.top_mm = top_mm
        sat = np.zeros((self.rows + 1, self.cols + 1, 3))
        sat[1:, 1:] = self.values.cumsum(0).cumsum(1)
        self.sat = sat

    def _grid(self, x: NDArray, y: NDArray) -> tuple[NDArray, NDArray]:
        gx = (np.asarray(x) - self.left_mm) / self.rog_mm
        return gx, (self.top_mm - np.asarray(y)) / self.rog_mm

    def lookup(self, x: NDArray, y: NDArray) -> NDArray:
        gx, gy = self._grid(x, y)
        c = np.clip(np.floor(gx), 0, self.cols - 1).astype(np.intp)
        r = np.clip(np.floor(gy), 0, self.rows - 1).astype(np.intp)
        return self.values[r, c]

    def _integral(self, gx: NDArray, gy: NDArray) -> NDArray:
        c0 = np.clip(np.floor(gx), 0, self.cols - 1).astype(np.intp)
        r0 = np.clip(np.floor(gy), 0, self.rows - 1).astype(np.intp)
        fx = (gx - c0)[..., None]
        fy = (gy - r0)[..., None]
        s = self.sat
        top = s[r0, c0] * (1 - fx) + s[r0, c0 + 1] * fx
        bot = s[r0 + 1, c0] * (1 - fx) + s[r0 + 1, c0 + 1] * fx
        return top * (1 - fy) + bot * fy

    @staticmethod
    def _clamp(lo: NDArray, hi: NDArray, n: int) -> tuple[NDArray, NDArray]:
        eps = 1e-4  # a box thinner than this (in regions) becomes a point look-up
        a, b = np.clip(lo, 0, n), np.clip(hi, 0, n)
        thin = b - a < 2 * eps
        mid = np.clip((lo + hi) / 2, eps, n - eps)
        return np.where(thin, mid - eps, a), np.where(thin, mid + eps, b)

    def box_mean(self, x: NDArray, y: NDArray, wx: NDArray, wy: NDArray) -> NDArray:
        """Mean pattern value (..., 3) over the boxes centred at (x, y) of widths (wx, wy)."""
        gx, gy = self._grid(x, y)
        hx, hy = np.asarray(wx) / (2 * self.rog_mm), np.asarray(wy) / (2 * self.rog_mm)
        x0, x1 = self._clamp(gx - hx, gx + hx, self.cols)
        y0, y1 = self._clamp(gy - hy, gy + hy, self.rows)
        total = (
            self._integral(x1, y1)
            - self._integral(x0, y1)
            - self._integral(x1, y0)
            + self._integral(x0, y0)
        )
        return np.clip(total / ((x1 - x0) * (y1 - y0))[..., None], 0, None)


def plate_pattern(scene: Scene) -> PlatePattern:
    """The projector's pattern laid on the plate (Table 3 gives the regions on the part)."""
    lt = scene.lighting
    n = max(1, math.ceil(scene.plate_mm / lt.rog_mm - 1e-9))
    values = pattern_values(lt.kind, lt.levels, lt.colour, n, n)
    half = scene.plate_mm / 2
    return PlatePattern(values, lt.rog_mm, -half, half)


# ------------------------------------------------------------------- full path: ray marching

# March steps: small against the crack's 0.1 mm width and the 0.05 mm depth.
_STEP_MM = 0.004
_MAX_STEPS = 400


def _first_crossing(defects: Defects, plate_mm: float, p0: NDArray, d: NDArray, s_end: NDArray):
    """Smallest s in (0, s_end] with z(s) <= h(x(s), y(s)) along p0 + s d (one exists at s_end
    by construction), found by uniform steps then bisection; also whether any step went below
    the surface by more than a tolerance (for shadow tests, where s_end is the exit)."""
    steps = int(min(_MAX_STEPS, max(8, math.ceil(float(np.max(s_end, initial=0)) / _STEP_MM))))
    frac = (np.arange(1, steps + 1) / steps)[None, :]
    s = s_end[:, None] * frac  # (N, steps)
    pts = p0[:, None, :] + s[..., None] * d[:, None, :]
    f = pts[..., 2] - height(defects, plate_mm, pts[..., 0], pts[..., 1])
    below = f <= 0
    k = np.where(below.any(axis=1), below.argmax(axis=1), steps - 1)
    rows = np.arange(len(p0))
    lo = np.where(k > 0, s[rows, np.maximum(k - 1, 0)], 0.0)
    hi = s[rows, k]
    for _ in range(30):
        mid = (lo + hi) / 2
        pm = p0 + mid[:, None] * d
        fm = pm[:, 2] - height(defects, plate_mm, pm[:, 0], pm[:, 1])
        lo, hi = np.where(fm > 0, mid, lo), np.where(fm > 0, hi, mid)
    return hi, (f < -1e-6).any(axis=1)


def _run_length(defects: Defects, d: NDArray, vertical: NDArray | float) -> NDArray:
    """How far to march: until the ray has dropped (or risen) ``vertical`` mm, or travelled a
    full defect extent sideways (beyond which the surface is flat at z = 0)."""
    ex, ey = relief_half_extent_mm(defects)
    horiz = np.hypot(d[:, 0], d[:, 1])
    side = np.divide(4 * max(ex, ey), horiz, out=np.full(len(d), np.inf), where=horiz > 0)
    down = np.divide(vertical, np.abs(d[:, 2]), out=np.full(len(d), np.inf), where=d[:, 2] != 0)
    return np.minimum(side, down)


def march_view_rays(defects: Defects, plate_mm: float, p0: NDArray, d: NDArray) -> NDArray:
    """Where view rays (N, 3), entering z = 0 at p0 (N, 3) going down, first meet the relief."""
    if len(p0) == 0 or not has_relief(defects):
        return p0.copy()
    inside = height(defects, plate_mm, p0[:, 0], p0[:, 1]) < 0
    out = p0.copy()
    if inside.any():
        pi, di = p0[inside], d[inside]
        s, _ = _first_crossing(defects, plate_mm, pi, di, _run_length(defects, di, DEPTH_MM))
        out[inside] = pi + s[:, None] * di
    return out


def shadowed(defects: Defects, plate_mm: float, p: NDArray, to_light: NDArray) -> NDArray:
    """True where the relief blocks the collimated light from points p (N, 3) on the surface."""
    result = np.zeros(len(p), dtype=bool)
    if len(p) == 0 or not has_relief(defects):
        return result
    deep = p[:, 2] < -1e-9
    if deep.any():
        pi = p[deep]
        li = np.broadcast_to(to_light, pi.shape)
        s_end = _run_length(defects, li, -pi[:, 2])
        # Start a hair above the surface so the point does not shadow itself.
        start = pi + 1e-7 * li
        _, blocked = _first_crossing(defects, plate_mm, start, li, s_end)
        result[deep] = blocked
    return result


def pattern_point(p: NDArray, to_light: NDArray) -> NDArray:
    """Where the light ray through surface points p (..., 3) meets z = 0: x - h tan(light)."""
    lz = max(float(to_light[2]), 1e-12)
    s = -p[..., 2] / lz
    return p[..., :2] + s[..., None] * to_light[:2]
