"""Does the pattern's phase hide small defects? The largest change a seeded defect makes in each
capture under the pattern the screen twin showed and under the same pattern rolled by a few
projector pixels.

    .venv/bin/python scripts/pattern_phase.py runs/s4-shift200-v4:1009,1082,1189 \
        runs/s5-shift200-v5:1005,1025 [--recipe=PATH]

Renders at the nominal placement, ideal sensor, the recipe's exposure and regions (as
scripts/defect_signal.py), golden and defective, for each roll in ROLLS (dy, dx) of the
framebuffer (RUN/.frames/frame.npy: 7 px regions of the 0.6 mm interlaced-xy here). A
diagnostic for the next design step (a second exposure at another phase), not a test: no
golden bands exist for the rolled patterns, so the figures are raw changes in DN.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import shift_store

from cell.compose.shift_world import World
from cell.geometry.cell_model import tcp_pose_fn
from cell.geometry.layout import DEFAULT_LAYOUT
from cell.hal import CameraSettings
from cell.planning.rig import rig_for
from cell.recipe.schema import load_recipe
from sim.camera.mesh_scene import Intrinsics
from sim.camera.twin import SimCamera
from sim.camera.twin_wiring import make_renderer, tcp_in_part_mm, view_from_framebuffer

ROLLS = [(0, 0), (0, 3), (3, 0), (3, 3), (0, 7), (7, 7)]


def main(argv: list[str]) -> int:
    recipe_arg = next((a for a in argv if a.startswith("--recipe=")), None)
    jobs = [a.split(":", 1) for a in argv if not a.startswith("--")]
    if not jobs or any(len(j) != 2 for j in jobs):
        print(__doc__)
        return 2
    rec = load_recipe(
        recipe_arg.split("=", 1)[1] if recipe_arg else "recipes/emblem-interlaced-xy.yaml"
    )
    rig = rig_for(rec)
    w, h = rig.sensor_px
    renderer = make_renderer("gl", "draft")
    pose_for = tcp_pose_fn(DEFAULT_LAYOUT)
    print(f"largest change [DN] per capture, for rolls (dy, dx) of the pattern: {ROLLS}")
    for run_arg, serial_arg in jobs:
        run, serials = Path(run_arg), {int(s) for s in serial_arg.split(",")}
        chosen = [p for p in shift_store.manifest(run) if int(p["serial"]) in serials]
        world = World.build(rec, chosen)
        cam = SimCamera(
            world.golden, Intrinsics(w, h, rig.focal_px, w / 2, h / 2), None, None,  # type: ignore[arg-type]
            ideal=True, quality="draft",
        )  # fmt: skip
        fb = np.load(run / ".frames" / "frame.npy")
        views = [
            view_from_framebuffer(np.roll(fb, r, axis=(0, 1)), rec.pattern.brightness_pct)
            for r in ROLLS
        ]
        for p in chosen:
            s, d = int(p["serial"]), p["truth"]["defects"][0]
            print(f"{run.name} {s} {d['kind']} {d['size_mm']} mm")
            for i, c in enumerate(rec.captures):
                cam.settings = CameraSettings(exposure_us=rec.camera.exposure_us, roi=c.roi)
                pose = tcp_in_part_mm(
                    pose_for(c.yaw_deg, c.pitch_deg, c.standoff_mm),
                    DEFAULT_LAYOUT.part_centre_base_m,
                    DEFAULT_LAYOUT.part_yaw_rad,
                )
                row = []
                for view in views:
                    imgs = []
                    for part in (world.golden, world.by_serial[s]):
                        cam.part = part
                        raw = renderer.render(cam.scene(pose, view))
                        imgs.append(np.asarray(cam._expose(raw, 0)).astype(int))
                    row.append(int(np.abs(imgs[1] - imgs[0]).max()))
                if max(row) > 0:
                    print(f"   capture {i:2d}: {row}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
