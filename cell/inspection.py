"""The inspector of a cell that cannot judge: :class:`PatternsOnlyInspector` shows the
recipe's patterns and returns INCOMPLETE with the reason, so a cell without a camera and a
robot never passes a part. (The full inspector is :class:`cell.recipe.inspector.RecipeInspector`;
the cycle's values are in :mod:`cell.cycle`, the recipe book in :mod:`cell.recipe.book`.)
"""

from __future__ import annotations

from cell.clock import Clock
from cell.cycle import Outcome, PartInfo
from cell.hal import DeviceError, PatternScreen
from cell.recipe.book import RecipeBook
from cell.recipe.screen_pattern import screen_pattern
from cell.status import Verdict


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
