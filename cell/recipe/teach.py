"""Teach cycles: the recipe's plan run on good parts with nothing to compare against, keeping
every capture's image for the golden data (:mod:`cell.recipe.golden`).

A taught part is not judged: its verdict is INCOMPLETE with the reason (the line diverts it),
so a teach cycle can never pass a part as OK. A cycle that lost a capture teaches nothing and
is counted as a failure with its reason, and so is one whose frame shows no lit part (black or
saturated, :func:`cell.vision.frame_check.teach_problem`): a golden set taught from a blank frame
would later pass blank frames as "like the golden". Before the set is saved, a part whose frame
of some capture is far darker or brighter than the other taught parts' is refused by name.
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
from cell.vision import frame_check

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
        limits = frame_check.limits_of(recipe.detection)
        for rec in record.captures:
            assert rec.frame is not None
            try:
                blank = frame_check.teach_problem(rec.frame.image, limits)
            except ValueError as exc:  # a dtype the cell does not know
                blank = f"frame check failed: {exc}"
            if blank is not None:
                why = f"teach part {part.serial}: capture {rec.index}: {blank}; not taught"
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
        limits = frame_check.limits_of(recipe.detection)
        odd = [
            f"capture {c}: part {self.taught[i]}: {why}"
            for c, imgs in enumerate(self.images)
            for i, why in frame_check.odd_one_out(imgs, limits)
        ]
        if odd:
            raise ValueError(
                "teach: a taught part's frame is unlike the others' (a camera fault during the "
                "teach?); nothing saved: " + "; ".join(odd)
            )
        thresholds = golden_mod.thresholds_of(recipe)
        models = [
            await asyncio.to_thread(golden_mod.teach_capture, imgs, thresholds)
            for imgs in self.images
        ]
        # off the loop too: compressing the models took 17 s at load 10 on the running cell,
        # its scans (PLC heartbeat, e-stop, HMI) stopped meanwhile (H1)
        return await asyncio.to_thread(golden_mod.save, recipe, models, directory, context)
