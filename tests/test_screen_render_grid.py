"""The diffuse term's cells under the emblem recipe's 160 mm regions: how far the cells' means
are from the exact diffuse integral, for the planner's DIFFUSE_GRID and a finer grid the camera
twin's screen pass can take (sim.screen_prefilter.RENDER_GRID; issue 16: 4 x 4 cells are
0.8-0.9 % off on the emblem's hub, near the twin's 1 % budget on their own)."""

from __future__ import annotations

import dataclasses

import numpy as np

from sim import screen_prefilter as sp
from sim import screen_reflection as sr
from sim.camera.scene import METAL
from sim.camera.screen_bench import TOOL_SCREEN_MM, recipe_screen_image

POSE = np.eye(4)
POSE[:3, 3] = [0.0, 0.0, 300.0]
POSE[:3, :3] = np.diag([1.0, -1.0, -1.0])  # 300 mm above the part, emitting down


def test_finer_cells_follow_the_exact_diffuse_term_under_the_recipes_regions():
    """Faces tilted 30-60 deg (the mirror misses the screen: the diffuse term alone) at points
    within 40 mm of the axis: 6 x 6 cells within 0.5 % relative RMSE of the reference's area
    sampling (measured 0.20 %; 0.2 % on the emblem's hub and upper windows), 4 x 4 cells worse
    (measured 0.75 %; 0.8-0.9 % on the emblem)."""
    rng = np.random.default_rng(2)
    count = 300
    th = np.radians(rng.uniform(30, 60, count))
    ph = rng.uniform(0, 2 * np.pi, count)
    n = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1)
    p = np.c_[rng.uniform(-40, 40, (count, 2)), np.zeros(count)]
    v = sr._unit(np.array([0.0, 0.0, 300.0]) - p)
    scr = sr.ScreenSource(POSE, TOOL_SCREEN_MM, recipe_screen_image())
    diffuse = dataclasses.replace(METAL, s=0.0)
    ref = sr.reflected_radiance(p, n, v, scr, diffuse, samples=1, diffuse_samples=16384)
    err = {}
    for grid in (4, 6):
        _, fast = sp.prefiltered_radiance(p, n, v, scr, diffuse, parts=True, grid=grid)
        err[grid] = np.sqrt(np.mean((fast - ref) ** 2)) / np.sqrt(np.mean(ref**2))
    assert err[6] < 0.005, err
    assert err[4] > err[6], err
    assert sp.RENDER_GRID in (4, 6) and sp.DIFFUSE_GRID == 4
