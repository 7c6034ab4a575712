"""What the controller runs for one part: an :class:`Inspector` turns a part into an outcome.

The recipe engine provides the full inspector (move, show pattern, capture, compare). Until a
camera and a robot are configured, :class:`PatternsOnlyInspector` shows the recipe's patterns and
returns INCOMPLETE with the reason, so a cell without them never passes a part.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from cell.clock import Clock
from cell.hal import DeviceError, PatternScreen, PatternSpec
from cell.recipe.schema import Recipe, load_recipe
from cell.status import Verdict


@dataclass(frozen=True)
class PartInfo:
    serial: int
    recipe_id: int


@dataclass(frozen=True)
class Outcome:
    verdict: Verdict
    reason: str
    details: dict[str, Any] = field(default_factory=dict)


class Inspector(Protocol):
    async def inspect(self, part: PartInfo) -> Outcome:
        """Inspect one part. Cancellation (hold, abort) is handled by the caller."""
        ...


def screen_pattern(recipe: Recipe, projector_px_per_mm: float) -> PatternSpec:
    """The pattern the screen generates for a recipe: regions of ``rog_mm`` on the part are
    ``rog_mm * projector_px_per_mm`` projector pixels (at least one)."""
    p = recipe.pattern
    cell_px = max(1, round(p.rog_mm * projector_px_per_mm))
    return PatternSpec(kind=p.kind, cell_px=cell_px, levels=p.levels, colour=p.colour)


class RecipeBookError(ValueError):
    pass


class RecipeBook:
    """Recipes by the id the PLC requests (input register 0). Every file is validated when the
    book is loaded, so a bad recipe is refused before the cell starts."""

    def __init__(self, recipes: dict[int, Recipe]) -> None:
        self._by_id = recipes

    @classmethod
    def from_dir(cls, directory: Path) -> RecipeBook:
        recipes: dict[int, Recipe] = {}
        for path in sorted(directory.glob("*.yaml")):
            recipe = load_recipe(path)
            if recipe.id in recipes:
                raise RecipeBookError(
                    f"{path}: recipe id {recipe.id} is also used by {recipes[recipe.id].source}"
                )
            recipes[recipe.id] = recipe
        return cls(recipes)

    def get(self, recipe_id: int) -> Recipe | None:
        return self._by_id.get(recipe_id)

    def ids(self) -> list[int]:
        return sorted(self._by_id)


class PatternsOnlyInspector:
    """Shows each capture's pattern; with no camera and no robot it cannot judge the part."""

    def __init__(
        self,
        screen: PatternScreen | None,
        recipes: RecipeBook,
        clock: Clock,
        projector_px_per_mm: float = 40.0,
    ) -> None:
        self._screen = screen
        self._recipes = recipes
        self._clock = clock
        self._projector_px_per_mm = projector_px_per_mm

    async def inspect(self, part: PartInfo) -> Outcome:
        recipe = self._recipes.get(part.recipe_id)
        if recipe is None:
            return Outcome(
                Verdict.INCOMPLETE,
                f"unknown recipe id {part.recipe_id}; known: {self._recipes.ids()}",
            )
        if self._screen is None:
            return Outcome(Verdict.INCOMPLETE, "no pattern screen, camera or robot configured")
        shown = 0
        try:
            spec = screen_pattern(recipe, self._projector_px_per_mm)
            await self._screen.set_brightness(recipe.pattern.brightness_pct)
            for capture in recipe.captures:
                await self._screen.show_pattern(spec)
                shown += 1
                await self._clock.sleep(capture.settle_s)
            await self._screen.blank()
        except DeviceError as exc:
            return Outcome(Verdict.INCOMPLETE, f"pattern screen failed: {exc}", {"shown": shown})
        return Outcome(
            Verdict.INCOMPLETE,
            f"no camera and robot configured: showed {shown} pattern(s) of recipe "
            f"{recipe.name!r} v{recipe.version}, took no image",
            {"shown": shown, "recipe": recipe.name},
        )
