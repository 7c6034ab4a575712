"""The cell's model for ``cell recipe check`` (:mod:`cell.recipe.check`) from its config: the
layout with the light's housing on the tool, the robot's collision model (the cell's MuJoCo
model, as the controller's dry run uses), the camera's sensor, the projector's scale, the
camera's identity (what golden data depends on, as :func:`cell.compose.build.open_cell` states
it) and the robot's moveJ timing. No device is connected and no twin is started."""

from __future__ import annotations

from typing import Any

from cell.config import CellConfig
from cell.recipe.check import CellModel
from cell.recipe.plan import Limits


def cell_model(config: CellConfig) -> CellModel:
    from cell.compose.build import camera_model, cell_lighting, describe_light
    from sim.robot.collision import CollisionChecker
    from sim.robot.motion import movej_time_s

    light, layout = cell_lighting(config)
    model = camera_model(config)
    cam = config.devices["camera"]
    identity: dict[str, Any] = {}
    if cam.backend == "sim":
        from cell.compose import sim_camera

        identity = sim_camera.identity(cam, model)
    elif cam.backend == "opencv":
        identity = {
            "kind": "opencv",
            "source": str(cam.options.get("url", "twin")),
            "sensor": f"{model.width_px}x{model.height_px}@{model.focal_px:g}px",
        }
    if identity:
        identity["light"] = describe_light(light)
    return CellModel(
        layout=layout,
        collision=CollisionChecker(layout),
        limits=Limits(model.width_px, model.height_px),
        px_per_mm_at=light.px_per_mm_at,
        data_dir=config.data_dir,
        camera_identity=identity,
        move_time_s=movej_time_s,
        name=config.cell.name,
    )
