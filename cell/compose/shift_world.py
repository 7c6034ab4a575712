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

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cell.planning.coverage import place_on_face
from cell.planning.rig import mesh_path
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
    # camera twin and robot twin settings; None: the config's (cell/data/sim-cell.yaml)
    quality: str | None = None
    engine: str | None = None
    robot_host: str | None = None  # the robot twin's loopback address; None: the config's
    # the robot twin's clock factor (simulated seconds per second); None: the config's
    robot_speed: float | None = None
    size_mm: tuple[float, float] = (0.45, 0.75)  # seeded defect sizes, uniform, around 0.6 mm
    placement_jitter_mm: float | None = None
    placement_jitter_deg: float | None = None
    teach_design: str = "tolerance"  # placements spread over +-teach_span sigma, or "random"
    # Half-width of the tolerance teach box in placement sigmas: +-3 sigma holds 99.2 % of
    # placements on all three axes (+-2.5: 96.3 %); a part beyond the taught box is where the
    # good parts' rejects came from (docs/shift.md).
    teach_span: float = 3.0
    save_images: bool = True
    config: Path | None = None  # the cell's config (None: the built-in sim cell)
    reuse_golden: bool = True  # a matching golden set in OUT is used instead of a new teach
    # where defects are seeded: "inspectable" (anywhere on the part's inspectable surface, the
    # cell's real measure) or "covered" (only where the recipe looks; for diagnosis)
    seed_area: str = "inspectable"


# ----------------------------------------------------------------------------- the world


SEED_AREAS = ("inspectable", "covered")


def seed_manifest(
    recipe: Recipe,
    opts: ShiftOptions,
    faces: np.ndarray,
    covered: np.ndarray | None = None,
) -> list[dict[str, Any]]:
    """The shift's parts: a seeded mix of good parts and parts with one defect of the three
    kinds, at a random place (area-weighted over ``faces``) and size. Each defect records
    whether its face is one the recipe covers (``covered``; all of them where not given)."""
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
                    "covered": bool(covered is None or np.isin(faces[k], covered)),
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
