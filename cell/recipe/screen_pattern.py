"""The pattern the screen generates for a recipe: the recipe's region size on the part, in
projector pixels."""

from __future__ import annotations

from cell.hal import PatternSpec
from cell.recipe.schema import Recipe


def screen_pattern(recipe: Recipe, projector_px_per_mm: float) -> PatternSpec:
    """The pattern the screen generates for a recipe: regions of ``rog_mm`` on the part are
    ``rog_mm * projector_px_per_mm`` projector pixels (at least one)."""
    p = recipe.pattern
    cell_px = max(1, round(p.rog_mm * projector_px_per_mm))
    return PatternSpec(kind=p.kind, cell_px=cell_px, levels=p.levels, colour=p.colour)
