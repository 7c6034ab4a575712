"""The values of one part's cycle, from the engine through the controller and the store to the
report: the part asked for, a defect found, what a capture came to, and the outcome.

Typed values rather than dicts: a field renamed in one place is a type error everywhere else.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, Protocol

from cell.status import Verdict

__all__ = ["CaptureOutcome", "Defect", "Inspector", "Outcome", "PartInfo", "Verdict"]


@dataclass(frozen=True)
class PartInfo:
    serial: int
    recipe_id: int


class CaptureOutcome(StrEnum):
    """What one capture came to (the store's ``captures.outcome``)."""

    CLEAN = "clean"
    DEFECT = "defect"
    UNALIGNABLE = "unalignable"
    ERROR = "error"


@dataclass(frozen=True)
class Defect:
    """One blob of a capture's compare, placed on the part where the locator could.

    ``merged_into`` is the index, in the cycle's defect list, of the defect this one repeats (the
    same place on the part seen in another capture); None for a distinct defect."""

    capture: int
    polarity: str
    area_px: int
    contrast_dn: float
    centroid_px: tuple[float, float]
    point_mm: tuple[float, float, float] | None = None
    merged_into: int | None = None

    @property
    def distinct(self) -> bool:
        return self.merged_into is None


@dataclass(frozen=True)
class Outcome:
    verdict: Verdict
    reason: str
    details: dict[str, Any] = field(default_factory=dict)
    defects: tuple[Defect, ...] = ()  # the distinct defects (one per place on the part)
    # what the cycle learnt of each device's link ("robot", "screen", "camera": up or down)
    links: dict[str, bool] = field(default_factory=dict)
    protective_stop: bool = False  # the robot stopped itself during the cycle
    # the device ("robot", "screen", "camera") whose fault ended or spoilt the cycle (its error,
    # or a frame the camera gave before); None when none did. A protective stop is not one: it
    # has its own alarm and path (``protective_stop``).
    device_fault: str | None = None


class Inspector(Protocol):
    async def inspect(self, part: PartInfo) -> Outcome:
        """Inspect one part. Cancellation (hold, abort) is handled by the caller."""
        ...
