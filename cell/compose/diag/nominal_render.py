"""A shift's parts rendered at the nominal placement, as the cell could have seen them: the
commanded pose of each capture, the pattern the screen twin showed, an ideal sensor (no noise)
at the recipe's exposure and region. The renders ``defect-signal``, ``escape-audit``,
``coverage-audit`` and ``pattern-phase`` judge."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from cell.compose.shift_world import World
from cell.geometry.cell_model import tcp_pose_fn
from cell.geometry.frames import tcp_in_part_mm
from cell.geometry.layout import DEFAULT_LAYOUT
from cell.hal import CameraSettings
from cell.patterns import render_pattern
from cell.planning.rig import rig_for
from cell.recipe.plan import shifted
from cell.recipe.schema import Recipe
from cell.recipe.screen_pattern import screen_pattern
from cell.results import shift_run


class NominalCamera:
    """The camera twin with an ideal sensor, posed by hand: no robot, screen or fixture behind
    it, the part and projector view given per render."""

    def __init__(self, recipe: Recipe, part: Any) -> None:
        from sim.camera.mesh_scene import Intrinsics
        from sim.camera.twin import SimCamera
        from sim.camera.twin_wiring import make_renderer

        rig = rig_for(recipe)
        w, h = rig.sensor_px
        self.recipe = recipe
        self.camera = SimCamera(
            part, Intrinsics(w, h, rig.focal_px, w / 2, h / 2), None, None,  # type: ignore[arg-type]
            ideal=True, quality="draft",
        )  # fmt: skip
        self.renderer = make_renderer("gl", "draft")
        pose_for = tcp_pose_fn(DEFAULT_LAYOUT)
        self.poses = [
            tcp_in_part_mm(
                pose_for(c.yaw_deg, c.pitch_deg, c.standoff_mm),
                DEFAULT_LAYOUT.part_centre_base_m,
                DEFAULT_LAYOUT.part_yaw_rad,
            )
            for c in recipe.captures
        ]

    @property
    def projector_throw(self) -> float:
        return float(self.camera.projector_throw)

    def render(self, part: Any, index: int, view: Any) -> np.ndarray:
        """Capture ``index`` of ``part`` under the projector ``view``, as the sensor delivers it."""
        c = self.recipe.captures[index]
        self.camera.settings = CameraSettings(exposure_us=self.recipe.camera.exposure_us, roi=c.roi)
        self.camera.part = part
        raw = self.renderer.render(self.camera.scene(self.poses[index], view))
        return np.asarray(self.camera._expose(raw, 0))


def view_of(framebuffer: np.ndarray, brightness_pct: float) -> Any:
    """The projector view of a screen framebuffer (sim.camera.twin_wiring)."""
    from sim.camera.twin_wiring import view_from_framebuffer

    return view_from_framebuffer(framebuffer, brightness_pct)


def projector_views(recipe: Recipe, last: np.ndarray, throw: float) -> list[Any]:
    """The projector view of each capture: the frame the screen twin last showed where the
    recipe has one pattern phase; where it alternates phases (pattern_shift), each capture's
    pattern as the firmware renders it (cell.patterns, the shift's projector scale)."""
    brightness = recipe.pattern.brightness_pct
    if all(c.pattern_shift == (0.0, 0.0) for c in recipe.captures):
        return [view_of(last, brightness)] * len(recipe.captures)
    h, w = last.shape[:2]
    base = screen_pattern(recipe, w * throw / recipe.captures[0].standoff_mm)
    out: dict[tuple[int, int], Any] = {}
    views = []
    for c in recipe.captures:
        spec = shifted(base, c.pattern_shift)
        if spec.shift_px not in out:
            fb = render_pattern(
                spec.kind, max(spec.levels, 2), spec.cell_px, w, h, spec.colour, spec.shift_px
            )
            out[spec.shift_px] = view_of(fb, brightness)
        views.append(out[spec.shift_px])
    return views


def nominal_renders(
    run: Path, recipe: Recipe, chosen: list[dict[str, Any]]
) -> Iterator[tuple[int, int, np.ndarray, np.ndarray]]:
    """(serial, capture index, golden image, image with the part's seeded defects) for every
    chosen manifest part and capture (the pattern: RUN/.frames/frame.npy, see
    :func:`projector_views`). The golden image of a capture is rendered once."""
    last = shift_run.frame(run)
    world = World.build(recipe, chosen)
    camera = NominalCamera(recipe, world.golden)
    views = projector_views(recipe, last, camera.projector_throw)
    golden: dict[int, np.ndarray] = {}
    for p in chosen:
        s = int(p["serial"])
        for i in range(len(recipe.captures)):
            if i not in golden:
                golden[i] = camera.render(world.golden, i, views[i])
            yield s, i, golden[i], camera.render(world.by_serial[s], i, views[i])
