"""The scene description every camera-twin engine renders from (GL, numpy reference, Mitsuba).

One frozen, JSON-serialisable value holds everything that decides an image, so the same scene
can be rendered by two engines and compared, written next to its image (``cell render``), and
used as a key by the study. Engines implement :class:`Engine`.

Geometry conventions of the study (docs/camera-twin.md has the figure):
- The part is a square plate of side ``plate_mm`` centred at the origin in the z = 0 plane, its
  normal +z, x to the right, y up (as seen from the camera at 0 deg).
- Camera and lighting lie in the x-z plane of incidence, on opposite sides of the normal: the
  camera at ``view_deg`` from the normal on the -x side, the light at ``light_deg`` on the +x side,
  so ``view_deg == light_deg`` is the mirror (bright-field) direction. A negative ``light_deg``
  puts the light on the camera's side (-x), as in a cell whose projector rides beside the camera.
- The camera looks at the plate's centre from ``camera_distance_mm``; its scale ``px_per_mm`` is
  measured at the centre, perpendicular to the optical axis. The image covers the plate's whole
  projection plus ``margin_px``.
- Projector emitter: the pattern's regions (ROL) are squares of ``rog_mm`` on the plate's plane
  (Table 3 gives them on the part), cast along the lighting direction; irradiance is
  ``irradiance`` x pattern value x cos(incidence).
- Screen emitter: an emissive plane of the pattern at ``light_distance_mm`` facing the plate along
  the lighting direction, seen in reflection.
- One fixed exposure for the whole study (no auto-exposure): ``exposure`` scales radiance to
  sensor full scale (1.0 = saturation).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Literal, Protocol

import numpy as np

from cell.hal import PatternKind

DefectKind = Literal["none", "crater", "crack", "colour"]
EmitterKind = Literal["projector", "screen"]
DEFECT_KINDS: tuple[DefectKind, ...] = ("none", "crater", "crack", "colour")


@dataclass(frozen=True)
class Material:
    """Cook-Torrance parameters (Table 1). ``m`` is the Beckmann rms slope, ``s`` the specular
    fraction; ``n + ik`` the complex index (k = 0 for a dielectric)."""

    name: str
    n: float
    k: float
    m: float = 0.1
    s: float = 0.75
    albedo: float = 0.6
    defect_albedo: float = 0.4


METAL = Material("metal", n=2.8, k=3.2)
DIELECTRIC = Material("dielectric", n=1.6, k=0.0)
MATERIALS: dict[str, Material] = {"metal": METAL, "dielectric": DIELECTRIC}


@dataclass(frozen=True)
class Lighting:
    """The pattern (see :mod:`cell.patterns`): region size on the part and number of levels."""

    kind: PatternKind = "interlaced-xy"
    rog_mm: float = 0.1
    levels: int = 120
    colour: bool = True


@dataclass(frozen=True)
class Defects:
    """Defects on the plate: ``grid`` x ``grid`` of one kind, evenly spaced, each ``size_mm``
    (diameter of a crater, length of a crack, side of a colour patch). ``positions_mm`` overrides
    the grid with explicit (x, y) centres, for parts of a simulated shift."""

    kind: DefectKind = "none"
    size_mm: float = 0.6
    grid: int = 5
    positions_mm: tuple[tuple[float, float], ...] | None = None

    def centres_mm(self, plate_mm: float) -> np.ndarray:
        """(N, 2) defect centres; empty for ``none``."""
        if self.kind == "none":
            return np.zeros((0, 2))
        if self.positions_mm is not None:
            return np.asarray(self.positions_mm, dtype=np.float64).reshape(-1, 2)
        pitch = plate_mm / self.grid
        c = (np.arange(self.grid) + 0.5) * pitch - plate_mm / 2
        xx, yy = np.meshgrid(c, c)
        return np.stack([xx.ravel(), yy.ravel()], axis=-1)

    @property
    def count(self) -> int:
        if self.kind == "none":
            return 0
        return len(self.positions_mm) if self.positions_mm is not None else self.grid**2


@dataclass(frozen=True)
class Scene:
    """Everything that decides one image of the study's plate."""

    material: Material = METAL
    lighting: Lighting = field(default_factory=Lighting)
    defects: Defects = field(default_factory=Defects)
    view_deg: float = 0.0
    light_deg: float = 0.0
    px_per_mm: float = 15.0
    plate_mm: float = 12.0
    emitter: EmitterKind = "projector"
    camera_distance_mm: float = 300.0
    light_distance_mm: float = 20.0
    irradiance: float = 1.0
    exposure: float = 1.0
    margin_px: int = 0

    def with_(self, **changes: Any) -> Scene:
        return replace(self, **changes)

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)

    @staticmethod
    def from_dict(d: dict[str, Any]) -> Scene:
        d = dict(d)
        d["material"] = Material(**d["material"])
        d["lighting"] = Lighting(**d["lighting"])
        defects = dict(d["defects"])
        if defects.get("positions_mm") is not None:
            defects["positions_mm"] = tuple(tuple(p) for p in defects["positions_mm"])
        d["defects"] = Defects(**defects)
        return Scene(**d)


class Engine(Protocol):
    """A renderer of :class:`Scene`: returns float32 linear radiance (H, W, 3) times exposure,
    i.e. sensor units before quantisation (1.0 = full scale), never NaN or Inf."""

    def render(self, scene: Scene) -> np.ndarray: ...
