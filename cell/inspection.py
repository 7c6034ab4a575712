"""What the controller runs for one part: an :class:`Inspector` turns a part into an outcome.

The recipe engine provides the full inspector (move, show pattern, capture, compare). Until a
camera and a robot are configured, :class:`PatternsOnlyInspector` shows the recipe's patterns and
returns INCOMPLETE with the reason, so a cell without them never passes a part.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import yaml

from cell.clock import Clock
from cell.hal import PATTERN_KINDS, DeviceError, PatternScreen, PatternSpec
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


@dataclass(frozen=True)
class RecipeSummary:
    """The part of a recipe the controller itself needs (the recipe engine reads the rest)."""

    recipe_id: int
    name: str
    version: int
    brightness_pct: float
    patterns: tuple[PatternSpec, ...]
    captures: int
    path: Path


class RecipeBookError(ValueError):
    pass


def load_recipe_summary(path: Path) -> RecipeSummary:
    """Read id, name, version, pattern and number of captures from a recipe file."""
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise RecipeBookError(f"{path}: cannot read recipe: {exc}") from exc
    if not isinstance(data, dict):
        raise RecipeBookError(f"{path}: a recipe is a mapping")
    try:
        pattern = data["pattern"]
        kind = pattern["kind"]
        if kind not in PATTERN_KINDS:
            raise RecipeBookError(f"{path}: pattern.kind {kind!r} is not one of {PATTERN_KINDS}")
        spec = PatternSpec(
            kind=kind,
            cell_px=int(pattern.get("cell_px", 8)),
            levels=int(pattern.get("levels", 2)),
            colour=bool(pattern.get("colour", True)),
        )
        captures = data.get("captures", [])
        return RecipeSummary(
            recipe_id=int(data["id"]),
            name=str(data["name"]),
            version=int(data.get("version", 1)),
            brightness_pct=float(pattern.get("brightness_pct", 100.0)),
            patterns=(spec,),
            captures=len(captures) if isinstance(captures, list) else 0,
            path=path,
        )
    except (KeyError, TypeError, ValueError) as exc:
        if isinstance(exc, RecipeBookError):
            raise
        raise RecipeBookError(f"{path}: missing or bad field: {exc}") from exc


class RecipeBook:
    """Recipes by the id the PLC requests (input register 0)."""

    def __init__(self, recipes: dict[int, RecipeSummary]) -> None:
        self._by_id = recipes

    @classmethod
    def from_dir(cls, directory: Path) -> RecipeBook:
        recipes: dict[int, RecipeSummary] = {}
        for path in sorted(directory.glob("*.yaml")):
            summary = load_recipe_summary(path)
            if summary.recipe_id in recipes:
                raise RecipeBookError(
                    f"{path}: recipe id {summary.recipe_id} is also used by "
                    f"{recipes[summary.recipe_id].path}"
                )
            recipes[summary.recipe_id] = summary
        return cls(recipes)

    def get(self, recipe_id: int) -> RecipeSummary | None:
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
        settle_s: float = 0.05,
    ) -> None:
        self._screen = screen
        self._recipes = recipes
        self._clock = clock
        self._settle_s = settle_s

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
            await self._screen.set_brightness(recipe.brightness_pct)
            for _ in range(max(1, recipe.captures)):
                for spec in recipe.patterns:
                    await self._screen.show_pattern(spec)
                    shown += 1
                    await self._clock.sleep(self._settle_s)
            await self._screen.blank()
        except DeviceError as exc:
            return Outcome(Verdict.INCOMPLETE, f"pattern screen failed: {exc}", {"shown": shown})
        return Outcome(
            Verdict.INCOMPLETE,
            f"no camera and robot configured: showed {shown} pattern(s) of recipe "
            f"{recipe.name!r} v{recipe.version}, took no image",
            {"shown": shown, "recipe": recipe.name},
        )
