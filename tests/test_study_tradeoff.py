"""The trade-off bench's error measure and speed-up rule (the bench itself is not a test)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.camera import plate
from sim.study import bench, tradeoff


def test_rel_rmse_ignores_a_global_gain_and_masks_the_background() -> None:
    rng = np.random.default_rng(0)
    ref = rng.uniform(0.5, 1.5, (10, 12, 3))
    mask = np.zeros((10, 12), bool)
    mask[2:8, 2:10] = True
    img = 0.5 * ref
    img[~mask] = 99.0  # background garbage is not counted
    assert tradeoff.rel_rmse(img, ref, mask) == pytest.approx(0.0, abs=1e-12)
    noisy = ref * (1 + 0.01 * rng.standard_normal(ref.shape))
    assert tradeoff.rel_rmse(noisy, ref, mask) == pytest.approx(0.01, rel=0.25)


def test_part_mask_is_the_plate_without_its_edge_pixels() -> None:
    scene = bench.bench_scene("projector", "metal", "bright", 1.0)
    mask = tradeoff.part_mask(scene)
    assert mask.shape == (14, 12)  # plate 12 mm at 1 px/mm, viewed at 30 deg (cos 30 = 0.87)
    assert 0 < mask.sum() < mask.size
    assert not mask[0].any() and not mask[-1].any()


def test_time_at_target() -> None:
    # Mitsuba-like: error halves when time quadruples.
    pts = [(1.0, 0.04), (4.0, 0.02), (16.0, 0.01 * 1.0001), (64.0, 0.005)]
    t = tradeoff.time_at(pts, 0.01, interpolate=True)
    assert 16.0 < t < 64.0 and t == pytest.approx(16.0, rel=0.01)
    assert tradeoff.time_at(pts[:2], 0.01, interpolate=True) == pytest.approx(16.0)  # extrapolated
    assert tradeoff.time_at(pts, 0.01, interpolate=False) == 64.0  # cheapest measured <= 1 %
    assert tradeoff.time_at(pts[:2], 0.01, interpolate=False) == math.inf


def test_speedups_per_scene() -> None:
    rows = [
        {"scene": "projector-a", "engine": "gl", "time_s": 0.01, "rel_rmse": 0.005},
        {"scene": "projector-a", "engine": "gl", "time_s": 0.002, "rel_rmse": 0.02},
        {"scene": "projector-a", "engine": "mitsuba", "time_s": 1.0, "rel_rmse": 0.02},
        {"scene": "projector-a", "engine": "mitsuba", "time_s": 4.0, "rel_rmse": 0.01},
        {"scene": "screen-b", "engine": "gl", "time_s": 0.1, "rel_rmse": 0.03},
        {"scene": "screen-b", "engine": "mitsuba", "time_s": 1.0, "rel_rmse": 0.01},
    ]
    sp = {r["scene"]: r for r in tradeoff.speedups(rows, "gl")}
    assert sp["projector-a"]["speedup"] == pytest.approx(400.0)
    assert sp["projector-a"]["emitter"] == "projector"
    assert sp["screen-b"]["speedup"] == 0.0  # gl never reached 1 %


def test_bench_scene_names_say_their_emitter() -> None:
    for quick in (True, False):
        for name, scene in bench.bench_scenes(quick).items():
            assert scene.emitter in name
    assert len(bench.bench_scenes(False)) == 16


def test_speedups_in_cpu_time() -> None:
    rows = [
        {"scene": "projector-a", "engine": "gl", "time_s": 0.5, "cpu_s": 0.01, "rel_rmse": 0.005},
        {
            "scene": "projector-a",
            "engine": "mitsuba",
            "time_s": 1.0,
            "cpu_s": 2.0,
            "rel_rmse": 0.01,
        },
    ]
    assert tradeoff.speedups(rows, "gl")[0]["speedup"] == pytest.approx(2.0)
    assert tradeoff.speedups(rows, "gl", time_key="cpu_s")[0]["speedup"] == pytest.approx(200.0)


def test_timed_repeats_fast_calls_at_least_three_times() -> None:
    calls: list[int] = []
    wall, cpu = bench._timed(lambda: calls.append(1), budget_s=0.0)
    assert len(calls) == 3 and wall >= 0 and cpu >= 0


def test_part_mask_excludes_pixels_with_a_sliver_of_background() -> None:
    # At 1 px/mm, 30 deg, the plate's near edge cuts some border pixels by less than the 1/8 px
    # a 4 x 4 sub-sample grid resolves; the corner rule drops them, the old rule kept them.
    scene = bench.bench_scene("projector", "metal", "bright", 1.0)
    mask = tradeoff.part_mask(scene)
    rays = plate.camera_rays(scene, 4)
    p, hit = plate.intersect_plane(rays.origin_mm, rays.directions)
    centres_on = (hit & plate.on_plate(scene, p[..., 0], p[..., 1])).all(axis=-1)
    assert (mask <= centres_on).all() and (centres_on & ~mask).any()


def test_speedups_name_the_configuration_they_chose() -> None:
    rows = [
        {"scene": "projector-a", "engine": "gl", "preset": "fine", "time_s": 0.02, "rel_rmse": 0.001},
        {"scene": "projector-a", "engine": "gl", "preset": "s1-d05", "time_s": 0.01, "rel_rmse": 0.005},
        {"scene": "projector-a", "engine": "gl", "preset": "draft", "time_s": 0.005, "rel_rmse": 0.02},
        {"scene": "projector-a", "engine": "mitsuba", "preset": "spp4", "time_s": 1.0, "rel_rmse": 0.01},
    ]  # fmt: skip
    assert tradeoff.speedups(rows, "gl")[0]["gl_config"] == "s1-d05"


def test_explicit_configurations_are_measured_where_they_say() -> None:
    scenes = bench.bench_scenes(False)
    cfgs = {c.preset: c for c in bench.configs(False)[0] if c.engine == "gl"}
    assert {"s1-d05", "s1-d01", "s1-l512", "s3-l256"} <= set(cfgs)
    assert [n for n, s in scenes.items() if cfgs["s3-l256"].measures(s)] == [
        n for n in scenes if n.startswith("screen") and n.endswith("-1px")
    ]
    assert all(cfgs["draft"].measures(s) for s in scenes.values())
