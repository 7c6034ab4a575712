"""Teach cycles: the recipe's plan run on good parts with nothing to compare against, keeping
every capture's image for the golden data (:mod:`cell.recipe.golden`).

A taught part is not judged: its verdict is INCOMPLETE with the reason (the line diverts it),
so a teach cycle can never pass a part as OK. A cycle that lost a capture teaches nothing and
is counted as a failure with its reason.
"""

from __future__ import annotations

import asyncio
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cell.cycle import Outcome, PartInfo
from cell.recipe import golden as golden_mod
from cell.recipe.engine import RecipeEngine
from cell.recipe.plan import Plan
from cell.status import Verdict

TAUGHT = "teach cycle: images kept for the golden data; the part was not judged"


@dataclass
class TeachInspector:
    engine: RecipeEngine
    plan: Plan
    images: list[list[np.ndarray]] = field(default_factory=list)
    taught: list[int] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.images = [[] for _ in self.plan.recipe.captures]

    async def inspect(self, part: PartInfo) -> Outcome:
        recipe = self.plan.recipe
        if part.recipe_id != recipe.id:
            why = f"teach of recipe {recipe.id}: part {part.serial} asks for {part.recipe_id}"
            self.failures.append(why)
            return Outcome(Verdict.INCOMPLETE, why)
        record = await self.engine.run(self.plan, None, part)
        lost = [rec for rec in record.captures if rec.frame is None]
        if lost or len(record.captures) != len(recipe.captures):
            first = lost[0] if lost else None
            why = (
                f"teach part {part.serial}: capture {first.index} failed: "
                f"{first.error or record.outcome.reason}"
                if first is not None
                else f"teach part {part.serial}: cycle stopped: {record.outcome.reason}"
            )
            self.failures.append(why)
            return Outcome(Verdict.INCOMPLETE, why)
        for rec in record.captures:
            assert rec.frame is not None
            self.images[rec.index].append(rec.frame.image)
        self.taught.append(part.serial)
        return Outcome(Verdict.INCOMPLETE, TAUGHT, {"taught": len(self.taught)})

    async def golden(
        self, directory: Path, context: dict[str, Any] | None = None
    ) -> golden_mod.GoldenSet:
        """The golden set from the parts taught so far (at least two), saved to ``directory``."""
        recipe = self.plan.recipe
        if len(self.taught) < 2:
            raise ValueError(f"teach needs at least 2 good parts, got {len(self.taught)}")
        thresholds = golden_mod.thresholds_of(recipe)
        models = [
            await asyncio.to_thread(golden_mod.teach_capture, imgs, thresholds)
            for imgs in self.images
        ]
        return golden_mod.save(recipe, models, directory, context)
