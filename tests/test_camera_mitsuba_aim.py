"""The Mitsuba reference's camera looks where the fast engines' camera looks, to float32
precision: its look_at runs in float32, so a target 1 mm ahead of a camera 300 mm away carried
~1e-5 rad of rounding (a 0.5 um misaim on the plate, enough to move the craters' narrow glints
by 0.007 px and cost several points of relative RMSE against the fast engines)."""

from __future__ import annotations

import numpy as np
import pytest

from sim.camera import plate
from sim.camera.scene import Defects, Scene


@pytest.mark.parametrize("view", [0.0, 30.0, 47.0, 80.0])
def test_sensor_axis_is_the_plate_cameras_axis(view: float) -> None:
    me = pytest.importorskip("sim.camera.mitsuba_engine")
    engine = me.MitsubaEngine(spp=1)
    mi, _ = me._mitsuba(engine.variant)
    scene = Scene(view_deg=view, light_deg=30.0, px_per_mm=15.0, defects=Defects("none"))
    d = engine.scene_dict(mi, scene)
    m = np.array(d["sensor"]["to_world"].matrix, dtype=np.float64)
    cam = plate.camera(scene)
    axis = m[:3, 2] / np.linalg.norm(m[:3, 2])
    assert np.linalg.norm(axis - cam.forward) < 3e-7
    assert np.allclose(m[:3, 3], cam.origin_mm, atol=1e-4)
