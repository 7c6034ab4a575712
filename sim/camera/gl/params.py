"""Scenes packed into what camera.frag reads: one row of RGBA32F texels per tile (scene), the
distinct patterns as texture layers with their summed-area tables, explicit defect centres.

Layout of a tile's row (texel: x, y, z, w), mirrored in camera.frag's main():
  0 camera position [mm], focal length [px]     1 forward, principal point cx [px from left]
  2 right, cy [px from top]                      3 up, irradiance x exposure
  4 unit vector to the light, screen distance    5 material n, k, m, s
  6 albedo, defect albedo, defect kind, size     7 defect grid, plate side, rog, pattern layer
  8 pattern cols, rows, emitter, full path       9 explicit centres count, their row, depth, width
 10 crack taper, -, -, -
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.camera import plate
from sim.camera.scene import Lighting, Scene

N_TEXELS = 11
KIND_CODES = {"none": 0, "crater": 1, "crack": 2, "colour": 3}
EMITTER_CODES = {"projector": 0, "screen": 1}


def pattern_shape(scene: Scene) -> tuple[int, int]:
    """(cols, rows) of the projector's regions over the plate, as :func:`plate.plate_pattern`."""
    n = max(1, math.ceil(scene.plate_mm / scene.lighting.rog_mm - 1e-9))
    return n, n


def pattern_rgb(scene: Scene) -> np.ndarray:
    lt = scene.lighting
    cols, rows = pattern_shape(scene)
    return plate.pattern_values(lt.kind, lt.levels, lt.colour, cols, rows)


def summed_area(values: np.ndarray) -> np.ndarray:
    """(rows + 1, cols + 1, C) table: entry [j, i] sums regions row < j, col < i (float64)."""
    rows, cols, c = values.shape
    out = np.zeros((rows + 1, cols + 1, c))
    out[1:, 1:] = values.cumsum(axis=0).cumsum(axis=1)
    return out


@dataclass
class Packed:
    params: np.ndarray  # (ntiles, N_TEXELS, 4)
    pattern: np.ndarray  # (layers, rows, cols, 4)
    sat: np.ndarray  # (layers, rows + 1, cols + 1, 4)
    positions: np.ndarray  # (ntiles, max centres, 4)


def pack(scenes: list[Scene], full_path: bool | None = None) -> Packed:
    """Parameters of every scene; ``full_path`` forces the parallax path on or off (tests),
    ``None`` lets :func:`sim.camera.plate.needs_parallax` choose per scene."""
    layers: dict[tuple[Lighting, float], int] = {}
    tables: list[np.ndarray] = []
    for s in scenes:
        key = (s.lighting, s.plate_mm)
        if key not in layers:
            layers[key] = len(tables)
            tables.append(pattern_rgb(s))
    rmax = max(t.shape[0] for t in tables)
    cmax = max(t.shape[1] for t in tables)
    pattern = np.zeros((len(tables), rmax, cmax, 4), np.float32)
    sat = np.zeros((len(tables), rmax + 1, cmax + 1, 4), np.float32)
    for i, table in enumerate(tables):
        pattern[i, : table.shape[0], : table.shape[1], :3] = table
        sat[i, : table.shape[0] + 1, : table.shape[1] + 1, :3] = summed_area(table)

    explicit = [s.defects.positions_mm for s in scenes if s.defects.positions_mm is not None]
    npos = max((len(p) for p in explicit), default=0)
    positions = np.zeros((len(scenes), max(npos, 1), 4), np.float32)
    params = np.zeros((len(scenes), N_TEXELS, 4), np.float32)
    for t, s in enumerate(scenes):
        cam = plate.camera(s)
        m = s.material
        d = s.defects
        cols, rows = pattern_shape(s)
        full = plate.needs_parallax(s) if full_path is None else full_path
        explicit_here = d.positions_mm is not None and d.kind != "none"
        centres = d.centres_mm(s.plate_mm) if explicit_here else np.zeros((0, 2))
        count = len(centres)
        positions[t, :count, :2] = centres
        params[t] = [
            [*cam.origin_mm, cam.focal_px],
            [*cam.forward, cam.width_px / 2],
            [*cam.right, cam.height_px / 2],
            [*cam.up, s.irradiance * s.exposure],
            [*plate.light_direction(s), s.light_distance_mm],
            [m.n, m.k, m.m, m.s],
            [m.albedo, m.defect_albedo, KIND_CODES[d.kind], d.size_mm],
            [d.grid, s.plate_mm, s.lighting.rog_mm, layers[(s.lighting, s.plate_mm)]],
            [cols, rows, EMITTER_CODES[s.emitter], float(full)],
            [count, t, plate.DEPTH_MM, plate.CRACK_WIDTH_MM],
            [plate.CRACK_TAPER_MM, 0.0, 0.0, 0.0],
        ]
    return Packed(params, pattern, sat, positions)
