"""The cell's light in its config: what it is, where it rides, what the planner, the camera twin
and the robot's collision model take from it, and clear refusals for what the cell cannot run."""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np
import pytest
import yaml

from cell import config
from cell.compose.build import cell_lighting, describe_light, light_twin_args
from cell.geometry.frames import DEFAULT_PROJECTOR_OFFSET
from cell.geometry.layout import DEFAULT_LAYOUT, HOME_Q
from cell.lighting import DEFAULT_LIGHTS, LightingError, parse_lights, runnable_light
from cell.planning.rig import planner_geometry

PROJECTOR = {
    "name": "projector",
    "kind": "projector",
    "resolution_px": [1920, 1080],
    "throw": 1.875,
    "mount": {"at": "tool", "offset_mm": [60, 0, 0], "aim_mm": 300},
}


def test_the_default_light_is_the_geometry_every_recipe_was_planned_with():
    (light,) = parse_lights([PROJECTOR])
    assert light == DEFAULT_LIGHTS[0]
    assert np.allclose(light.mount.camera_to_source(), DEFAULT_PROJECTOR_OFFSET)
    assert light.px_per_mm_at(300.0) == pytest.approx(12.0)  # 1920 px over 160 mm
    assert planner_geometry(light)["projector_offset_mm"] == (60.0, 0.0, 0.0)


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"kind": "laser"}, r"lights\[0\]\.kind"),
        ({"resolution_px": [1920]}, r"lights\[0\]\.resolution_px"),
        ({"resolution_px": [1920.5, 1080]}, "whole pixels"),
        ({"throw": 0}, r"lights\[0\]\.throw"),
        ({"pixel_pitch_mm": 0.1}, "a projector has a throw"),
        ({"mount": {"at": "wall"}}, r"mount\.at"),
        ({"mount": {"at": "tool", "aim_mm": 300, "tilt_deg": [0, 10, 0]}}, "not both"),
        ({"mount": {"at": "cell", "pose_base": [0, 0, 1]}}, r"mount\.pose_base"),
        ({"colour": "red"}, "unknown keys"),
    ],
)
def test_a_wrong_light_names_its_field(change, field):
    with pytest.raises(LightingError, match=field):
        parse_lights([{**PROJECTOR, **change}])


def test_yamls_unquoted_on_is_not_mistaken_for_a_mount():
    raw = yaml.safe_load("- {name: p, kind: projector, resolution_px: [8, 8], mount: {on: tool}}")
    with pytest.raises(LightingError, match=r"mount.*'at: tool'|unknown keys|mount\.at"):
        parse_lights(raw)


def test_what_the_cell_cannot_run_yet_is_refused_with_the_reason():
    screen = {"name": "lcd", "kind": "screen", "resolution_px": [2560, 1440],
              "pixel_pitch_mm": 0.12, "mount": {"at": "tool"}}  # fmt: skip
    lcd = runnable_light(parse_lights([screen]))  # issue 16: the twin renders a screen now
    assert lcd.size_mm == pytest.approx((2560 * 0.12, 1440 * 0.12))
    assert lcd.px_per_mm_at(300.0) == pytest.approx(1 / 0.12)  # on the screen's face
    with pytest.raises(LightingError, match="2 sources"):
        runnable_light(parse_lights([PROJECTOR, {**PROJECTOR, "name": "second"}]))
    fixed = parse_lights(
        [{**PROJECTOR, "mount": {"at": "cell", "pose_base": [0, -0.45, 0.5, 3.14, 0, 0]}}]
    )
    assert runnable_light(fixed).on_tool is False  # the camera twin renders it from the cell
    with pytest.raises(LightingError, match="fixed in the cell is not planned"):
        planner_geometry(fixed[0])


def test_a_config_whose_light_the_cell_cannot_run_is_refused_before_anything_starts():
    cfg = config.load("sim-cell")
    light = DEFAULT_LIGHTS[0]
    screen = replace(light, kind="screen", throw=None, pixel_pitch_mm=0.1)
    assert cell_lighting(replace(cfg, lights=(screen,)))[0] is screen
    second = replace(light, name="second")
    with pytest.raises(config.ConfigError, match=r"sim-cell\.yaml.*2 sources"):
        cell_lighting(replace(cfg, lights=(light, second)))


def test_the_tool_carries_the_housing_in_every_collision_model():
    from sim.robot.collision import CollisionChecker
    from sim.robot.model import mjcf
    from sim.robot.standalone import add_arguments, layout_of

    light, layout = cell_lighting(config.load("sim-cell"))
    ((name, centre, size),) = layout.tool_extras
    assert name == "light_projector" and centre[0] > 0.03  # beside the camera, on +x
    assert size[2] >= 0.08  # the turned housing's bounds hold its 80 mm length
    assert f'name="{name}"' in mjcf(layout)
    assert not CollisionChecker(layout).in_collision(HOME_Q)
    # the robot twin, spawned with the same boxes, builds the same layout
    args = light_twin_args("robot", light, layout)
    p = argparse.ArgumentParser()
    add_arguments(p)
    twin_layout = layout_of(p.parse_args(list(args)))
    assert twin_layout.tool_extras[0][0] == name
    assert np.allclose(twin_layout.tool_extras[0][1], centre, atol=1e-6)
    assert light_twin_args("screen", light, layout) == ("--width", "1920", "--height", "1080")
    assert DEFAULT_LAYOUT.tool_extras == ()


def test_golden_data_depends_on_the_light():
    light = DEFAULT_LIGHTS[0]
    moved = replace(light, mount=replace(light.mount, offset_mm=(80.0, 0.0, 0.0)))
    assert describe_light(light) != describe_light(moved)
