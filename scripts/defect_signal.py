"""Ground-truth signal of seeded defects in a finished shift: what the cell could have seen.

    .venv/bin/python scripts/defect_signal.py runs/s3-shift200 1071 1013 [--recipe=PATH]

For each serial, renders the part with its seeded defect and the golden part at the nominal
placement from every capture of the recipe (the commanded pose, the pattern the screen twin
last showed: DIR/.frames/frame.npy), through an ideal sensor (no noise) at the recipe's exposure
and region, and prints per capture the largest change and how many pixels change by >= 6 DN
(the emblem recipe's band floor). A defect with a large change that the shift missed was lost
to the compare's bands, not to the physics. A diagnostic, not a test.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import shift_store

from cell.compose.shift_world import World
from cell.geometry.cell_model import tcp_pose_fn
from cell.geometry.layout import DEFAULT_LAYOUT
from cell.hal import CameraSettings
from cell.inspection import screen_pattern
from cell.patterns import render_pattern
from cell.planning.rig import rig_for
from cell.recipe.plan import shifted
from cell.recipe.schema import Recipe, load_recipe
from sim.camera.mesh_scene import Intrinsics
from sim.camera.twin import SimCamera
from sim.camera.twin_wiring import make_renderer, tcp_in_part_mm, view_from_framebuffer


def _views(rec: Recipe, last: np.ndarray, throw: float) -> list[Any]:
    """The projector view of each capture: the frame the screen twin last showed where the
    recipe has one pattern phase; where it alternates phases (pattern_shift), each capture's
    pattern as the firmware renders it (cell.patterns, the shift runner's projector scale)."""
    brightness = rec.pattern.brightness_pct
    if all(c.pattern_shift == (0.0, 0.0) for c in rec.captures):
        return [view_from_framebuffer(last, brightness)] * len(rec.captures)
    h, w = last.shape[:2]
    base = screen_pattern(rec, w * throw / rec.captures[0].standoff_mm)
    out: dict[tuple[int, int], Any] = {}
    views = []
    for c in rec.captures:
        spec = shifted(base, c.pattern_shift)
        if spec.shift_px not in out:
            fb = render_pattern(
                spec.kind, max(spec.levels, 2), spec.cell_px, w, h, spec.colour, spec.shift_px
            )
            out[spec.shift_px] = view_from_framebuffer(fb, brightness)
        views.append(out[spec.shift_px])
    return views


def nominal_renders(
    run: Path, rec: Recipe, chosen: list[dict[str, Any]]
) -> Iterator[tuple[int, int, np.ndarray, np.ndarray]]:
    """(serial, capture index, golden image, image with the part's seeded defects) for every
    chosen part and capture: the nominal placement, the commanded pose, the pattern the screen
    twin last showed (DIR/.frames/frame.npy), an ideal sensor at the recipe's exposure and
    region. The golden image of a capture is rendered once."""
    world = World.build(rec, chosen)
    rig = rig_for(rec)
    w, h = rig.sensor_px
    camera = SimCamera(
        world.golden, Intrinsics(w, h, rig.focal_px, w / 2, h / 2), None, None,  # type: ignore[arg-type]
        ideal=True, quality="draft",
    )  # fmt: skip
    renderer = make_renderer("gl", "draft")
    last = np.load(run / ".frames" / "frame.npy")
    views = _views(rec, last, camera.projector_throw)
    pose_for = tcp_pose_fn(DEFAULT_LAYOUT)
    golden: dict[int, np.ndarray] = {}

    def render(part: Any, i: int) -> np.ndarray:
        c = rec.captures[i]
        camera.settings = CameraSettings(exposure_us=rec.camera.exposure_us, roi=c.roi)
        pose = tcp_in_part_mm(
            pose_for(c.yaw_deg, c.pitch_deg, c.standoff_mm),
            DEFAULT_LAYOUT.part_centre_base_m,
            DEFAULT_LAYOUT.part_yaw_rad,
        )
        camera.part = part
        return np.asarray(camera._expose(renderer.render(camera.scene(pose, views[i])), 0))

    for p in chosen:
        s = int(p["serial"])
        for i in range(len(rec.captures)):
            if i not in golden:
                golden[i] = render(world.golden, i)
            yield s, i, golden[i], render(world.by_serial[s], i)


def main(argv: list[str]) -> int:
    if len(argv) < 2:
        print(__doc__)
        return 2
    recipe_arg = next((a for a in argv if a.startswith("--recipe=")), None)
    argv = [a for a in argv if not a.startswith("--recipe=")]
    run, serials = Path(argv[0]), [int(s) for s in argv[1:]]
    rec = load_recipe(
        recipe_arg.split("=", 1)[1] if recipe_arg else "recipes/emblem-interlaced-xy.yaml"
    )
    manifest = shift_store.manifest(run)
    chosen = [p for p in manifest if int(p["serial"]) in serials]
    last = None
    for s, i, g, d in nominal_renders(run, rec, chosen):
        if s != last:
            p = next(p for p in chosen if int(p["serial"]) == s)
            print(s, [(x["kind"], x["size_mm"]) for x in p["truth"]["defects"]])
            last = s
        gi, di = g.astype(int), d.astype(int)
        diff = np.abs(di - gi).max(axis=-1)
        if diff.max() == 0:
            continue
        ys, xs = np.nonzero(diff)
        print(
            f"  capture {i:2d}: max {diff.max():3d} DN, {(diff >= 6).sum():4d} px >= 6 DN, "
            f"{len(xs):4d} px changed, at ({xs.mean():.0f}, {ys.mean():.0f}) px; golden there "
            f"{gi[ys, xs].mean():.0f} DN, {(gi[ys, xs] >= 255).mean():.0%} saturated"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
