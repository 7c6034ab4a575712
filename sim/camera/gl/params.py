"""Scenes packed into what camera.frag reads: one row of RGBA32F texels per tile (scene), the
distinct patterns as texture layers with their summed-area tables, explicit defect centres.

Layout of a tile's row (texel: x, y, z, w), mirrored in camera.frag's main():
  0 camera position [mm], focal length [px]     1 forward, principal point cx [px from left]
  2 right, cy [px from top]                      3 up, exposure
  4 unit vector to the light, screen distance    5 material n, k, m, s
  6 albedo, defect albedo, defect kind, size     7 defect grid, plate side, rog, pattern layer
  8 pattern cols, rows, emitter, half side [mm]  9 explicit centres count, their row, depth,
 10 crack width, light angle [rad], crack taper     irradiance
 11 the pattern's mean RGB (its summed-area table holds value - mean)
 12 image width, height [px] (the tile may be larger: padding is left black)
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from sim.camera import plate
from sim.camera.quality import Quality
from sim.camera.scene import Lighting, Scene

N_TEXELS = 13
KIND_CODES = {"none": 0, "crater": 1, "crack": 2, "colour": 3}
EMITTER_CODES = {"projector": 0, "screen": 1}


def pattern_side_mm(scene: Scene) -> float:
    """The side of the square the pattern covers: the plate (projector, as
    :func:`sim.camera.plate.plate_pattern`) or the screen (:func:`numpy_engine.screen_side_mm`:
    the plate plus the screen distance on each side)."""
    if scene.emitter == "screen":
        return scene.plate_mm + 2 * scene.light_distance_mm
    return scene.plate_mm


def pattern_shape(lighting: Lighting, side_mm: float) -> tuple[int, int]:
    """(cols, rows) of the regions over the pattern's square."""
    n = max(1, math.ceil(side_mm / lighting.rog_mm - 1e-9))
    return n, n


def pattern_rgb(lighting: Lighting, side_mm: float) -> np.ndarray:
    cols, rows = pattern_shape(lighting, side_mm)
    return plate.pattern_values(lighting.kind, lighting.levels, lighting.colour, cols, rows)


def max_footprint_regions(scene: Scene, quality: Quality) -> float:
    """The widest sub-sample footprint on the plate over the image, in pattern regions (the
    image's corners bound it: the footprint grows with the distance along the ray)."""
    cam = plate.camera(scene)
    w, h = cam.width_px, cam.height_px
    u = np.array([0.5, w - 0.5, 0.5, w - 0.5, w / 2]) - w / 2
    v = h / 2 - np.array([0.5, 0.5, h - 0.5, h - 0.5, h / 2])
    d = cam.forward + (u[:, None] * cam.right + v[:, None] * cam.up) / cam.focal_px
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    d = d[d[:, 2] < -1e-9]
    if len(d) == 0:
        return 0.0
    wx, wy = plate.footprint_mm(scene, d, quality.supersample)
    return float(max(wx.max(), wy.max()) / scene.lighting.rog_mm)


def summed_area(values: np.ndarray) -> np.ndarray:
    """(rows + 1, cols + 1, C) table: entry [j, i] sums (value - mean) over regions row < j,
    col < i, in float64 (centred, so that float32 keeps the small differences a box needs)."""
    rows, cols, c = values.shape
    out = np.zeros((rows + 1, cols + 1, c))
    out[1:, 1:] = (values - values.mean(axis=(0, 1))).cumsum(axis=0).cumsum(axis=1)
    return out


@functools.lru_cache(maxsize=64)
def _tables(lighting: Lighting, side_mm: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    values = pattern_rgb(lighting, side_mm)
    return values, summed_area(values), values.mean(axis=(0, 1))


LayerKey = tuple[Lighting, float]  # a pattern and the side [mm] of the square it covers


@dataclass
class Packed:
    params: np.ndarray  # (ntiles, N_TEXELS, 4)
    pattern: np.ndarray  # (layers, rows, cols, 4)
    sat: np.ndarray  # (layers, rows + 1, cols + 1, 4)
    positions: np.ndarray  # (ntiles, max centres, 4)
    # what the pattern and sat arrays hold (equal keys, equal arrays): the engine uploads them
    # again only when it changes
    layers: tuple[LayerKey, ...] = ()


@functools.lru_cache(maxsize=8)
def pattern_layers(keys: tuple[LayerKey, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The (pattern, sat) texture arrays of these layers, in order; built once per distinct
    tuple (read-only: shared between calls)."""
    tables = [_tables(*key) for key in keys]
    rmax = max(t[0].shape[0] for t in tables)
    cmax = max(t[0].shape[1] for t in tables)
    pattern = np.zeros((len(tables), rmax, cmax, 4), np.float32)
    sat = np.zeros((len(tables), rmax + 1, cmax + 1, 4), np.float32)
    for i, (values, table, _) in enumerate(tables):
        pattern[i, : values.shape[0], : values.shape[1], :3] = values
        sat[i, : table.shape[0], : table.shape[1], :3] = table
    pattern.flags.writeable = False
    sat.flags.writeable = False
    return pattern, sat


def pack(scenes: list[Scene]) -> Packed:
    """Parameters, pattern layers and explicit defect centres of ``scenes`` (one tile each)."""
    layers: dict[LayerKey, int] = {}
    keys = [(s.lighting, pattern_side_mm(s)) for s in scenes]
    for key in keys:
        layers.setdefault(key, len(layers))
    layer_keys = tuple(layers)
    tables = [_tables(*key) for key in layer_keys]
    pattern, sat = pattern_layers(layer_keys)

    explicit = [s.defects.positions_mm for s in scenes if s.defects.positions_mm is not None]
    npos = max((len(p) for p in explicit), default=0)
    positions = np.zeros((len(scenes), max(npos, 1), 4), np.float32)
    params = np.zeros((len(scenes), N_TEXELS, 4), np.float32)
    for t, s in enumerate(scenes):
        cam = plate.camera(s)
        m = s.material
        d = s.defects
        layer = layers[keys[t]]
        cols, rows = pattern_shape(*keys[t])
        explicit_here = d.positions_mm is not None and d.kind != "none"
        centres = d.centres_mm(s.plate_mm) if explicit_here else np.zeros((0, 2))
        count = len(centres)
        positions[t, :count, :2] = centres
        params[t] = [
            [*cam.origin_mm, cam.focal_px],
            [*cam.forward, cam.width_px / 2],
            [*cam.right, cam.height_px / 2],
            [*cam.up, s.exposure],
            [*plate.light_direction(s), s.light_distance_mm],
            [m.n, m.k, m.m, m.s],
            [m.albedo, m.defect_albedo, KIND_CODES[d.kind], d.size_mm],
            [d.grid, s.plate_mm, s.lighting.rog_mm, layer],
            [cols, rows, EMITTER_CODES[s.emitter], keys[t][1] / 2],
            [count, t, plate.DEPTH_MM, s.irradiance],
            [plate.CRACK_WIDTH_MM, math.radians(s.light_deg), plate.CRACK_TAPER_MM, 0.0],
            [*tables[layer][2], 0.0],
            [cam.width_px, cam.height_px, 0.0, 0.0],
        ]
    return Packed(params, pattern, sat, positions, layer_keys)
