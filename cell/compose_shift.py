"""The simulated shift: the whole cell with every device behind its real wire, and the world
around it (which part is on the fixture, where its seeded defects are).

Part of the composition root (with :mod:`cell.compose`): it is allowed to know both drivers and
twins. Wiring (docs/shift.md):
- PLC: ``cell twin plc --manifest`` feeds the seeded parts over Modbus TCP (ModbusPlc driver);
  its log is the ground truth of which part went to which bin.
- Screen: ``cell twin screen`` (SerialPatternScreen over socket://); the camera twin lights the
  part with the screen's actual framebuffer (read over its control port).
- Robot: ``cell twin robot --host 127.0.0.N`` driven through ur-rtde (UrRobot driver); the camera
  twin's pose is the robot's *actual* TCP pose.
- Camera: SimCamera in this process (lossless), rendering the part that the line put on the
  fixture: the world looks the part up by the serial the PLC reports.
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cell.hal import Pose
from cell.inspection import Outcome, PartInfo
from cell.protocols.jsonlines import request
from cell.recipe.schema import Recipe

log = logging.getLogger(__name__)

DEFECT_KINDS = ("crater", "crack", "colour")
ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class ShiftOptions:
    recipe: Path
    out: Path
    parts: int = 6
    seed: int = 1
    good_fraction: float = 0.5
    teach: int = 5
    quality: str = "draft"
    engine: str = "gl"
    robot_host: str = "127.0.0.61"
    robot_speed: float = 1.0  # the robot twin's clock factor (simulated seconds per second)
    size_mm: tuple[float, float] = (0.45, 0.75)  # seeded defect sizes, uniform, around 0.6 mm
    placement_jitter_mm: float = 0.05
    placement_jitter_deg: float = 0.05
    teach_design: str = "tolerance"  # placements spread over +-teach_span sigma, or "random"
    # Half-width of the tolerance teach box in placement sigmas: +-3 sigma holds 99.2 % of
    # placements on all three axes (+-2.5: 96.3 %); a part beyond the taught box is where the
    # good parts' rejects came from (docs/shift.md).
    teach_span: float = 3.0
    save_images: bool = True


# ----------------------------------------------------------------------------- the world


def rig_for(recipe: Recipe) -> Any:
    """The planner's rig for a recipe: scale and standoff as planned, the cell's sensor."""
    from cell.planning.visibility import Rig

    plan = recipe.extra.get("plan", {})
    px_per_mm = float(plan.get("px_per_mm", 15.0))
    standoff = recipe.captures[0].standoff_mm
    return Rig(standoff_mm=standoff, px_per_mm=px_per_mm)


def _recipe_path(recipe: Recipe, rel: str) -> Path:
    for base in (recipe.source.parent if recipe.source else Path.cwd(), ROOT, Path.cwd()):
        p = (base / rel).resolve()
        if p.exists():
            return p
    raise FileNotFoundError(f"{rel} (named by recipe {recipe.name})")


def mesh_path(recipe: Recipe) -> Path:
    return _recipe_path(recipe, recipe.part.mesh)


def covered_faces(recipe: Recipe, audited: bool = True) -> np.ndarray:
    """Faces the recipe's captures inspect, by the planner's own rule (cell.planning); where
    the recipe names a coverage audit (plan.audit.faces, scripts/coverage_audit.py), only the
    faces it confirmed on the mesh against the taught bands."""
    from cell.compose import planner_geometry, planner_pose_fn
    from cell.planning import admissible, parts, visibility

    plan = recipe.extra.get("plan", {})
    study = _recipe_path(recipe, str(plan.get("study", "docs/study/success.csv")))
    part = parts.load_part(mesh_path(recipe))
    maps = admissible.success_maps(
        admissible.read_study_rows(study, admissible.rate_column(int(plan.get("detect_dn", 1)))),
        recipe.part.material,
        recipe.pattern.kind,
        plan.get("defects"),
        plan.get("aggregate", "mean"),
    )
    success = admissible.pick_map(maps, float(plan.get("chi", 0.8)), recipe.pattern.rog_mm)
    geo = planner_geometry()
    rig = visibility.Rig(
        standoff_mm=recipe.captures[0].standoff_mm,
        px_per_mm=float(plan.get("px_per_mm", 15.0)),
        projector_offset_mm=geo["projector_offset_mm"],
    )
    views = visibility.viewpoints(
        [(c.yaw_deg, c.pitch_deg) for c in recipe.captures], planner_pose_fn(), rig.standoff_mm
    )
    vis = visibility.evaluate(part, views, rig, success, float(plan.get("chi", 0.8)))
    faces = np.flatnonzero(vis.inspected.any(axis=0))
    audit = plan.get("audit")
    if audited and audit:
        confirmed = json.loads(_recipe_path(recipe, str(audit["faces"])).read_text())["faces"]
        faces = np.intersect1d(faces, np.asarray(confirmed, dtype=faces.dtype))
    return faces


def place_on_face(
    rng: np.random.Generator, triangle: np.ndarray, normal: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """A uniform point of a triangle and a random unit direction in its plane (a defect's
    centre and orientation; the shift and scripts/coverage_audit.py draw them alike)."""
    r1, r2 = rng.random(2)
    a, b = 1 - math.sqrt(r1), math.sqrt(r1) * (1 - r2)
    point = a * triangle[0] + b * triangle[1] + (1 - a - b) * triangle[2]
    t = np.cross(normal, rng.normal(size=3))
    t /= np.linalg.norm(t) or 1.0
    return point, t


def seed_manifest(recipe: Recipe, opts: ShiftOptions, faces: np.ndarray) -> list[dict[str, Any]]:
    """The shift's parts: a seeded mix of good parts and parts with one defect of the three
    kinds, at a random place (area-weighted over the covered faces) and size."""
    from cell.planning.parts import load_mesh

    mesh = load_mesh(mesh_path(recipe))
    rng = np.random.default_rng(opts.seed)
    tri = np.asarray(mesh.triangles)[faces]
    areas = np.asarray(mesh.area_faces)[faces]
    normals = np.asarray(mesh.face_normals)[faces]
    parts = []
    for i in range(opts.parts):
        defects = []
        if rng.random() >= opts.good_fraction:
            k = int(rng.choice(len(faces), p=areas / areas.sum()))
            point, t = place_on_face(rng, tri[k], normals[k])
            defects.append(
                {
                    "kind": str(rng.choice(DEFECT_KINDS)),
                    "size_mm": round(float(rng.uniform(*opts.size_mm)), 3),
                    "point_mm": [float(x) for x in point],
                    "face": int(faces[k]),
                    "direction": [float(x) for x in t],
                }
            )
        parts.append({"serial": 1001 + i, "recipe_id": recipe.id, "truth": {"defects": defects}})
    return parts


@dataclass
class World:
    """What is physically in the cell: the part on the fixture, by serial."""

    golden: Any  # sim.camera.mesh_part.MeshPart
    by_serial: dict[int, Any] = field(default_factory=dict)

    @staticmethod
    def build(recipe: Recipe, manifest: list[dict[str, Any]]) -> World:
        from sim.camera.mesh_part import MeshDefect, load_part

        golden = load_part(str(mesh_path(recipe)), recipe.part.material, name=recipe.name)
        world = World(golden)
        for p in manifest:
            defects = [
                MeshDefect(
                    d["kind"], tuple(d["point_mm"]), d["face"], d["size_mm"], tuple(d["direction"])
                )
                for d in p["truth"]["defects"]
            ]
            world.by_serial[int(p["serial"])] = golden.with_defects(defects)
        return world


class WorldInspector:
    """Puts the part the PLC names onto the camera twin's fixture, then inspects it."""

    def __init__(self, inner: Any, camera: Any, world: World) -> None:
        self.inner, self.camera, self.world = inner, camera, world

    async def inspect(self, part: PartInfo) -> Outcome:
        placed = self.world.by_serial.get(part.serial)
        if placed is None:  # an unknown part: the camera sees a golden part, the cell must judge
            placed = self.world.golden
        self.camera.set_part(placed, new_placement=True)
        outcome: Outcome = await self.inner.inspect(part)
        return outcome


# ----------------------------------------------------------------------------- devices


def tcp_pose_fn(layout: Any) -> Any:
    """(yaw, pitch, standoff_mm) -> TCP pose in the base frame (sim.robot.viewpoints)."""
    from sim.robot.viewpoints import capture_pose

    def pose(yaw: float, pitch: float, standoff_mm: float) -> Pose:
        return capture_pose(yaw, pitch, standoff_mm, layout=layout)

    return pose


VIEW_CACHE = 4
"""Projector views kept by the shift's pattern source: a recipe that alternates pattern phases
(pattern_shift) shows two patterns a cycle; each is read and tabled once a shift."""


def display_key(state: dict[str, Any]) -> str:
    """The identity of what the screen shows, from its ``display`` state: a generated pattern is
    its parameters (the firmware renders the same pixels for the same spec), an image its CRC,
    anything else the display sequence. Brightness is not part of it (the view carries it)."""
    pattern = state.get("pattern")
    if state.get("source") == "pattern" and pattern:
        shift = tuple(pattern.get("shift_px") or (0, 0))
        return (
            f"pattern:{pattern['kind']}:{pattern['cell_px']}:{pattern['levels']}:"
            f"{int(bool(pattern['colour']))}:{shift[0]}:{shift[1]}"
        )
    if state.get("image_crc32") is not None:
        return f"image:{state['image_crc32']}"
    return f"{state.get('source')}:{state.get('sequence')}"


def screen_pattern_source(control: str, cache_dir: Path) -> Any:
    """The projector view from the screen twin's actual display (control port ``frame``)."""
    from sim.camera.twin_wiring import ProjectorView, view_from_framebuffer

    cache: dict[str, Any] = {}
    cache_dir.mkdir(parents=True, exist_ok=True)

    async def source() -> Any:
        info = await request(control, "display")
        state = info.get("display", info)
        key = display_key(state)
        brightness = float(state.get("brightness_pct", 100.0))
        view = cache.pop(key, None)
        if view is None:
            path = cache_dir / "frame.npy"
            answer = await request(control, "frame", path=str(path))
            if not answer.get("ok"):
                raise RuntimeError(f"screen twin frame: {answer}")
            fb = np.load(path)
            view = view_from_framebuffer(fb, brightness, int(state.get("sequence", 0)), key)
        view = ProjectorView(view.image, brightness / 100.0, int(state.get("sequence", 0)), key)
        cache[key] = view  # most recent last
        while len(cache) > VIEW_CACHE:
            cache.pop(next(iter(cache)))
        return view

    return source


def path_check_fn(layout: Any) -> Any:
    """moveJ's straight joint path against the robot twin's collision model, for the dry run."""
    from sim.robot.collision import CollisionChecker

    checker = CollisionChecker(layout)

    def check(a: Any, b: Any) -> str | None:
        hit = checker.first_collision(np.stack([np.asarray(a, float), np.asarray(b, float)]))
        if hit is None:
            return None
        s, contact = hit
        return f"collides {s:.0%} along the way: {contact}"

    return check


def retract_for(layout: Any) -> tuple[Pose, Any]:
    """The robot twin's home: where the arm waits while the line exchanges the part, and where
    every cycle starts (joints_for_fn chooses the first configuration from it)."""
    from sim.robot import kinematics as kin
    from sim.robot.controller import HOME_Q

    return kin.fk_pose(HOME_Q, layout.tcp_offset), tuple(float(v) for v in HOME_Q)


def joints_for_fn(layout: Any) -> Any:
    """Arm configurations for a plan's capture poses: per pose the collision-free IK solution
    nearest the previous one (from home), as the robot twin's reachability map chooses them,
    among those whose straight joint path from the previous one (moveJ's path) is free too.
    Where none is, the nearest: the robot then stops on the way and the part is INCOMPLETE."""
    from sim.robot import kinematics as kin
    from sim.robot.collision import CollisionChecker
    from sim.robot.controller import HOME_Q

    checker = CollisionChecker(layout)

    def joints_for(poses: list[Pose]) -> list[Any]:
        previous = np.asarray(HOME_Q, float)
        out: list[Any] = []
        for pose in poses:
            free = [
                q
                for q in kin.ik(pose, layout.tcp_offset, q6_singular=float(previous[5]))
                if not checker.in_collision(q)
            ]
            if not free:
                out.append(None)
                continue
            arr = np.asarray(free)
            ranked = arr[np.argsort(np.max(np.abs(arr - previous), axis=1), kind="stable")]
            best = next(
                (q for q in ranked if checker.first_collision(np.stack([previous, q])) is None),
                ranked[0],
            )
            out.append(tuple(float(v) for v in best))
            previous = best
        return out

    return joints_for


def locator(recipe: Recipe, mesh: Any, intrinsics: Any, layout: Any) -> Any:
    """Blob centroid (px in the capture's region) -> point on the part [mm]: the pixel's ray from
    the camera at the robot's actual TCP pose, intersected with the part's nominal mesh."""
    import trimesh

    from sim.camera.twin_wiring import tcp_in_part_mm

    rays = trimesh.ray.ray_pyembree.RayMeshIntersector(mesh)

    def locate(index: int, tcp: Pose, px: tuple[float, float]) -> tuple[float, float, float] | None:
        roi = recipe.captures[index].roi
        u = px[0] + (roi.x_px if roi else 0) + 0.5
        v = px[1] + (roi.y_px if roi else 0) + 0.5
        cam = tcp_in_part_mm(tcp, layout.part_centre_base_m, layout.part_yaw_rad)
        d_cam = np.array(
            [
                (u - intrinsics.cx_px) / intrinsics.focal_px,
                (v - intrinsics.cy_px) / intrinsics.focal_px,
                1.0,
            ]
        )
        d = cam[:3, :3] @ (d_cam / np.linalg.norm(d_cam))
        hits, _, _ = rays.intersects_location([cam[:3, 3]], [d], multiple_hits=False)
        if len(hits) == 0:
            return None
        return (float(hits[0][0]), float(hits[0][1]), float(hits[0][2]))

    return locate
