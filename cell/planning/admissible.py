"""Admissible scene magnitudes from the study's success maps (paper sections 5.2 and 6).

The study (``cell study run``) writes ``success.csv``: one success rate per material, pattern,
region size, scale, viewing angle, lighting angle and defect kind. For a recipe's material and
pattern, :class:`SuccessMap` holds the success rate on the study's grid (scale x viewing angle x
lighting angle), combined over the defect kinds the recipe looks for (``mean`` by default, as the
paper's averaged success rates; ``min`` demands every kind), and answers for any (scale, view,
light) in between:

- between grid points the rate is interpolated linearly in the angles and in log(scale) (the
  study's scales are 1, 2, 5, 10, 15 px/mm, roughly geometric);
- outside the grid the nearest grid value is used (no extrapolation);
- a grid point the CSV lacks is NaN and never admissible.

A face is admissible when the interpolated rate reaches ``chi`` (default 0.8). No angle limits are
typed in anywhere: the only inputs are the CSV, the recipe's pattern and ``chi``. The lighting
angle is not chosen by the recipe: camera and projector ride on one tool, so it follows from each
face's normal and the projector's position (see :mod:`cell.planning.visibility`).
"""

from __future__ import annotations

import csv
import gzip
import math
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

DEFAULT_CHI = 0.8
Aggregate = Literal["mean", "min"]


def rate_column(detect_dn: int = 1) -> str:
    """The study CSV's column of success rates at a pixel threshold of ``detect_dn`` DN.

    ``success_rate`` is the study's first threshold (1 DN by default); ``cell study run
    --chi-dn 1,4,8,16`` adds ``success_rate_chi4`` etc. A cell whose compare needs a defect to
    clear a noise and variation band of several DN should plan with the column at that band,
    or the planner claims faces the cell cannot judge (docs/planning.md).
    """
    if detect_dn < 1:
        raise ValueError(f"detect_dn must be >= 1 DN, got {detect_dn}")
    return "success_rate" if detect_dn == 1 else f"success_rate_chi{detect_dn}"


@dataclass(frozen=True)
class SuccessMap:
    """Success rate on the study grid for one material and lighting configuration."""

    material: str
    pattern: str
    rog_mm: float
    levels: int
    defects: tuple[str, ...]
    aggregate: str
    scales: np.ndarray  # (S,) px/mm, ascending
    view_deg: np.ndarray  # (V,) ascending
    light_deg: np.ndarray  # (L,) ascending
    rate: np.ndarray  # (S, V, L), NaN where the CSV has no row

    def success(self, scale: np.ndarray, view_deg: np.ndarray, light_deg: np.ndarray) -> np.ndarray:
        """Interpolated success rate (NaN where a needed grid point is missing)."""
        scale = np.asarray(scale, dtype=np.float64)
        view = np.asarray(view_deg, dtype=np.float64)
        light = np.asarray(light_deg, dtype=np.float64)
        shape = np.broadcast_shapes(scale.shape, view.shape, light.shape)
        axes = [
            _axis_weights(np.log(self.scales), np.log(np.maximum(scale, 1e-9))),
            _axis_weights(self.view_deg, view),
            _axis_weights(self.light_deg, light),
        ]
        out = np.zeros(shape)
        for corner in range(8):
            idx, w = [], np.ones(shape)
            for d in range(3):
                lo, hi, t = axes[d]
                upper = (corner >> d) & 1
                idx.append(np.broadcast_to(hi if upper else lo, shape))
                w = w * (t if upper else 1.0 - t)
            vals = self.rate[idx[0], idx[1], idx[2]]
            # a corner of zero weight must not turn a good value into NaN
            out = out + np.where(w > 0, w * np.nan_to_num(vals, nan=0.0), 0.0)
            out = np.where((w > 0) & np.isnan(vals), np.nan, out)
        return out

    def admissible(
        self, scale: np.ndarray, view_deg: np.ndarray, light_deg: np.ndarray, chi: float
    ) -> np.ndarray:
        with np.errstate(invalid="ignore"):
            return np.asarray(self.success(scale, view_deg, light_deg) >= chi)

    def admissible_cells(self, chi: float) -> int:
        """How many grid points of the study reach ``chi``."""
        with np.errstate(invalid="ignore"):
            return int(np.sum(self.rate >= chi))

    def pairs_table(self, chi: float, scale: float) -> list[tuple[float, list[float]]]:
        """For one scale: per lighting angle, the viewing angles whose rate reaches chi."""
        out = []
        for light in self.light_deg:
            ok = self.admissible(np.full(self.view_deg.shape, scale), self.view_deg, light, chi)
            out.append((float(light), [float(v) for v in self.view_deg[ok]]))
        return out

    def light_averaged(self) -> SuccessMap:
        """The paper's planning rule (section 6): a face is admissible by its viewing angle and
        scale alone, the success rates averaged over the study's lighting angles (a grid point
        with no lighting angle rendered stays NaN). One lighting angle remains (0): any lookup
        gets the average."""
        with np.errstate(invalid="ignore"):
            counts = np.sum(~np.isnan(self.rate), axis=2, keepdims=True)
            total = np.nansum(self.rate, axis=2, keepdims=True)
            rate = np.where(counts > 0, total / np.maximum(counts, 1), np.nan)
        return SuccessMap(
            self.material, self.pattern, self.rog_mm, self.levels, self.defects,
            self.aggregate, self.scales, self.view_deg, np.array([0.0]), rate,
        )  # fmt: skip

    @property
    def label(self) -> str:
        if self.pattern == "reference":
            return f"{self.material} reference"
        return f"{self.material} {self.pattern} {self.rog_mm:g} mm x {self.levels}"


def _axis_weights(grid: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lower and upper grid indices and the weight of the upper one, clamped to the grid."""
    if len(grid) == 1:
        zero = np.zeros(np.shape(x), dtype=np.intp)
        return zero, zero, np.zeros(np.shape(x))
    xc = np.clip(x, grid[0], grid[-1])
    hi = np.clip(np.searchsorted(grid, xc, side="right"), 1, len(grid) - 1)
    lo = hi - 1
    t = (xc - grid[lo]) / (grid[hi] - grid[lo])
    return lo, hi, t


def read_study_rows(path: str | Path, column: str = "success_rate") -> list[dict[str, str]]:
    """The rows of a study's success.csv (or success.csv.gz, as docs/study/ keeps it); each row's
    ``success_rate`` is taken from ``column`` (see :func:`rate_column`)."""
    path = Path(path)
    if path.suffix == ".gz":
        with gzip.open(path, "rt", newline="") as fh:
            rows = list(csv.DictReader(fh))
    else:
        with path.open(newline="") as fh:
            rows = list(csv.DictReader(fh))
    need = {"material", "pattern", "rog_mm", "levels", "px_per_mm", "view_deg", "light_deg"}
    need |= {"defect", column}
    if rows and not need <= rows[0].keys():
        missing = sorted(need - rows[0].keys())
        hint = " (run the study with --chi-dn to add it)" if column in missing else ""
        raise ValueError(f"{path}: missing columns {missing}{hint}")
    if column != "success_rate":
        for r in rows:
            r["success_rate"] = r[column]
    return rows


def success_maps(
    rows: Sequence[dict[str, str]],
    material: str,
    pattern: str,
    defects: Sequence[str] | None = None,
    aggregate: Aggregate = "mean",
) -> list[SuccessMap]:
    """Every lighting configuration (region size, levels) of ``pattern`` for ``material``."""
    groups: dict[tuple[float, int], list[dict[str, str]]] = defaultdict(list)
    for r in rows:
        same = r["material"] == material and r["pattern"] == pattern
        if same and (defects is None or r["defect"] in defects):
            groups[(round(float(r["rog_mm"]), 6), int(r["levels"]))].append(r)
    return [_build(material, pattern, k, v, aggregate) for k, v in sorted(groups.items())]


def _build(
    material: str, pattern: str, key: tuple[float, int], rows: list[dict[str, str]], agg: str
) -> SuccessMap:
    s = sorted({float(r["px_per_mm"]) for r in rows})
    v = sorted({float(r["view_deg"]) for r in rows})
    li = sorted({float(r["light_deg"]) for r in rows})
    kinds = sorted({r["defect"] for r in rows})
    cells: dict[tuple[int, int, int], dict[str, float]] = defaultdict(dict)
    si, vi, lj = ({x: i for i, x in enumerate(a)} for a in (s, v, li))
    for r in rows:
        k = (si[float(r["px_per_mm"])], vi[float(r["view_deg"])], lj[float(r["light_deg"])])
        cells[k][r["defect"]] = float(r["success_rate"])
    rate = np.full((len(s), len(v), len(li)), np.nan)
    for k, by_kind in cells.items():
        if len(by_kind) == len(kinds):  # a cell missing a defect kind stays NaN
            vals = [by_kind[d] for d in kinds]
            rate[k] = min(vals) if agg == "min" else float(np.mean(vals))
    return SuccessMap(
        material, pattern, key[0], key[1], tuple(kinds), agg,
        np.asarray(s), np.asarray(v), np.asarray(li), rate,
    )  # fmt: skip


def pick_map(
    maps: Sequence[SuccessMap], chi: float, rog_mm: float | None = None, scale: float | None = None
) -> SuccessMap:
    """The map of the requested region size, or (``rog_mm=None``) the configuration with the most
    admissible grid points at the recipe's scale (all scales if ``scale`` is None); ties go to the
    smaller region. Raises ValueError when nothing matches."""
    if not maps:
        raise ValueError("the study has no rows for this material and pattern")
    if rog_mm is not None:
        hit = [m for m in maps if math.isclose(m.rog_mm, rog_mm, abs_tol=1e-6)]
        if not hit:
            have = ", ".join(f"{m.rog_mm:g}" for m in maps)
            raise ValueError(f"the study has no region size {rog_mm:g} mm (has {have})")
        return hit[0]

    def score(m: SuccessMap) -> int:
        if scale is None:
            return m.admissible_cells(chi)
        grid = np.meshgrid(m.view_deg, m.light_deg, indexing="ij")
        return int(m.admissible(np.full(grid[0].shape, scale), grid[0], grid[1], chi).sum())

    return sorted(maps, key=lambda m: (-score(m), m.rog_mm))[0]
