"""The paper's simulation study (section 5) as data: which scenes are rendered and compared.

The full sweep is 17 lighting configurations (4 pattern kinds x 4 region sizes with the numbers
of levels of Table 3, plus the uniform reference) x 2 materials x 5 scales x 10 viewing angles x
10 lighting angles, each rendered golden and with 25 craters, cracks or colour patches:
17 x 2 x 5 x 10 x 10 x 4 = 68,000 images, 51,000 success rates.

A :class:`Case` is one golden scene and the defect kinds compared against it; the runner renders
the golden once per case. Subsets come from the command line as lists or START:STOP:STEP ranges
(:func:`parse_values`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass

from cell.patterns import STUDY_PLATE_MM, STUDY_ROG_MM, study_levels
from sim.camera.scene import MATERIALS, DefectKind, Defects, Lighting, Scene
from sim.camera.sensor import STUDY_EXPOSURE

PATTERNS: tuple[str, ...] = ("reference", "linear-x", "interlaced-x", "linear-xy", "interlaced-xy")
STUDY_DEFECTS: tuple[DefectKind, ...] = ("crater", "crack", "colour")
STUDY_SCALES: tuple[float, ...] = (1.0, 2.0, 5.0, 10.0, 15.0)
STUDY_ANGLES: tuple[float, ...] = tuple(float(a) for a in range(0, 91, 10))

# The reference lighting (eq 30) is one uniform region; it is recorded with the region size of
# the whole plate so that every row has a real, positive region size (and no engine divides by a
# placeholder zero).
REFERENCE_ROG_MM = STUDY_PLATE_MM

# One fixed exposure for the whole study, chosen a priori in sim.camera.sensor (a white
# Lambertian surface at normal incidence reaches 80% of full scale; the plates' specular
# highlights saturate). The plates' own diffuse term (albedo 0.6, weight 1 - s) sits near 12%.


@dataclass(frozen=True, order=True)
class LightingConfig:
    """One of the 17 lighting configurations."""

    pattern: str
    rog_mm: float
    levels: int

    def lighting(self) -> Lighting:
        return Lighting(kind=self.pattern, rog_mm=self.rog_mm, levels=self.levels)  # type: ignore[arg-type]


@dataclass(frozen=True, order=True)
class Case:
    """One golden scene of the sweep and the defect kinds to compare against it."""

    material: str
    config: LightingConfig
    px_per_mm: float
    view_deg: float
    light_deg: float
    defects: tuple[DefectKind, ...] = STUDY_DEFECTS
    exposure: float = STUDY_EXPOSURE

    def scene(self, defect: DefectKind = "none", exposure: float | None = None) -> Scene:
        return Scene(
            material=MATERIALS[self.material],
            lighting=self.config.lighting(),
            defects=Defects(kind=defect),
            view_deg=self.view_deg,
            light_deg=self.light_deg,
            px_per_mm=self.px_per_mm,
            emitter="projector",
            exposure=self.exposure if exposure is None else exposure,
        )

    @property
    def images(self) -> int:
        return 1 + len(self.defects)


def lighting_configs(
    patterns: Iterable[str] = PATTERNS, rog_mm: Iterable[float] = STUDY_ROG_MM
) -> list[LightingConfig]:
    """Table 3's configurations for the given pattern kinds and region sizes (the reference,
    when asked for, appears once whatever the region sizes)."""
    sizes = [float(r) for r in rog_mm]
    out: list[LightingConfig] = []
    for p in patterns:
        if p not in PATTERNS:
            raise ValueError(f"unknown pattern {p!r}; expected one of {', '.join(PATTERNS)}")
        if p == "reference":
            out.append(LightingConfig("reference", REFERENCE_ROG_MM, study_levels(p, 1.0)))
            continue
        for r in sizes:
            if not r > 0:
                raise ValueError(f"region size must be > 0 mm, got {r}")
            out.append(LightingConfig(p, r, study_levels(p, r)))
    return out


@dataclass(frozen=True)
class Sweep:
    """A subset of the study; the defaults are the paper's full sweep."""

    materials: tuple[str, ...] = ("metal", "dielectric")
    patterns: tuple[str, ...] = PATTERNS
    rog_mm: tuple[float, ...] = STUDY_ROG_MM
    scales: tuple[float, ...] = STUDY_SCALES
    view_deg: tuple[float, ...] = STUDY_ANGLES
    light_deg: tuple[float, ...] = STUDY_ANGLES
    defects: tuple[DefectKind, ...] = STUDY_DEFECTS
    # The paper's study keeps one exposure; a cell's recipe may expose longer (a multiple of it,
    # ``cell study run --exposure-x``) to see what that recipe's camera records.
    exposure: float = STUDY_EXPOSURE

    def __post_init__(self) -> None:
        if not (self.exposure > 0 and self.exposure < float("inf")):
            raise ValueError(f"exposure must be finite and > 0, got {self.exposure}")
        for m in self.materials:
            if m not in MATERIALS:
                raise ValueError(f"unknown material {m!r}; expected one of {', '.join(MATERIALS)}")
        for d in self.defects:
            if d not in STUDY_DEFECTS:
                raise ValueError(
                    f"unknown defect kind {d!r}; expected one of {', '.join(STUDY_DEFECTS)}"
                )
        if not self.defects:
            raise ValueError("a sweep needs at least one defect kind")
        for a in self.view_deg:
            if not 0.0 <= a <= 90.0:
                raise ValueError(f"viewing angles must lie in 0..90 deg, got {a}")
        # A negative lighting angle puts the light on the camera's side of the normal (the
        # paper's study has it opposite; a cell's projector beside the camera does not).
        for a in self.light_deg:
            if not -90.0 <= a <= 90.0:
                raise ValueError(f"lighting angles must lie in -90..90 deg, got {a}")
        for s in self.scales:
            if not s > 0:
                raise ValueError(f"scales must be > 0 px/mm, got {s}")

    def configs(self) -> list[LightingConfig]:
        return lighting_configs(self.patterns, self.rog_mm)

    def cases(self) -> Iterator[Case]:
        for material in self.materials:
            for config in self.configs():
                for scale in self.scales:
                    for view in self.view_deg:
                        for light in self.light_deg:
                            yield Case(
                                material, config, scale, view, light, self.defects, self.exposure
                            )

    @property
    def case_count(self) -> int:
        return (
            len(self.materials)
            * len(self.configs())
            * len(self.scales)
            * len(self.view_deg)
            * len(self.light_deg)
        )

    @property
    def image_count(self) -> int:
        return self.case_count * (1 + len(self.defects))

    @property
    def row_count(self) -> int:
        return self.case_count * len(self.defects)


# ------------------------------------------------------------------------ command-line values


def parse_values(text: str) -> tuple[float, ...]:
    """Numbers from a comma-separated list whose items are numbers or START:STOP:STEP ranges.

    A range includes STOP when it falls on a step (``0:90:10`` is the study's 10 angles, like
    MATLAB's ``0:10:90`` but in Python's order); ``START:STOP`` steps by 1. Order is kept,
    duplicates dropped. Raises ValueError on anything else.
    """
    out: list[float] = []
    for item in (t.strip() for t in text.split(",")):
        if not item:
            raise ValueError(f"empty item in {text!r}")
        parts = item.split(":")
        try:
            nums = [float(p) for p in parts]
        except ValueError:
            raise ValueError(f"not a number or START:STOP:STEP range: {item!r}") from None
        if not all(math.isfinite(x) for x in nums):
            raise ValueError(f"values must be finite: {item!r}")
        if len(nums) == 1:
            out.append(nums[0])
            continue
        if len(nums) > 3:
            raise ValueError(f"a range is START:STOP or START:STOP:STEP, got {item!r}")
        start, stop = nums[0], nums[1]
        step = nums[2] if len(nums) == 3 else 1.0
        if step <= 0:
            raise ValueError(f"a range needs a positive step, got {item!r}")
        if stop < start:
            raise ValueError(f"a range needs START <= STOP, got {item!r}")
        # Count steps with a tolerance so 0:0.3:0.1 includes 0.3 despite binary fractions.
        n = math.floor((stop - start) / step + 1e-9)
        out.extend(round(start + i * step, 12) for i in range(n + 1))
    return tuple(dict.fromkeys(out))


def parse_names(text: str, choices: Sequence[str], what: str) -> tuple[str, ...]:
    """A comma-separated list of names, each one of ``choices`` (``all`` for every one)."""
    if text.strip() == "all":
        return tuple(choices)
    names = tuple(t.strip() for t in text.split(",") if t.strip())
    for n in names:
        if n not in choices:
            raise ValueError(f"unknown {what} {n!r}; expected one of {', '.join(choices)}")
    if not names:
        raise ValueError(f"no {what} given")
    return tuple(dict.fromkeys(names))
