"""The exposures a pose takes, chosen per pose (issue 16 s2: "a pose may take several exposures
(bracketing) and pattern phases ... the planner chooses them per pose and the cycle-time model
counts them").

A rule that lights a pose with more than one exposure (the pattern screen: every pattern shift
at every bracket) offers a small family of subsets of its full set; after the plan has chosen
its poses, each pose takes the cheapest subset under which every face it is credited with stays
admissible (the full set always does: it is what admitted them). Cheapest = the least time the
subset adds to the cycle (each exposure's time, settle and read-out, and the pattern switches
no move hides: SETTLE_S, READOUT_S, PATTERN_SWITCH_S), then the fewest exposures.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from cell.recipe.schema import Capture

# The cycle's model of an exposure beyond its own integration, one for the planner and
# `cell recipe check` (cell.recipe.check), as the recipe engine spends it: every capture waits
# its settle after the move (the recipe's default), every frame its read-out (a 5 MP frame over
# GigE at ~100 MB/s), and a pattern shown at a pose the robot is already at waits for the
# screen's next frame (60 Hz, two frames to settle); the pose's first pattern is shown while
# the robot moves there, and brackets of one shift share its frame.
SETTLE_S = Capture.settle_s
READOUT_S = 0.050
PATTERN_SWITCH_S = 0.033
# an exposure with its own pattern, not hidden by a move (a layout's sources, one each a pose)
EXPOSURE_OVERHEAD_S = SETTLE_S + READOUT_S + PATTERN_SWITCH_S


@dataclass(frozen=True)
class ExposureSet:
    """Every shift at every bracket: ``len(shifts) x len(brackets) x per_shift`` exposures, the
    k-th bracket at ``exposure_us x brackets[k]``. ``per_shift`` > 1 where a shift is itself
    several images (sinusoidal fringes: phases along two axes)."""

    shifts: tuple[tuple[float, float], ...]
    brackets: tuple[float, ...]
    exposure_us: float
    per_shift: int = 1

    @property
    def count(self) -> int:
        return len(self.shifts) * len(self.brackets) * self.per_shift

    @property
    def exposure_s(self) -> float:
        """The time the sensor integrates, over the set."""
        per = sum(self.exposure_us * 1e-6 * b for b in self.brackets)
        return per * len(self.shifts) * self.per_shift

    @property
    def switches(self) -> int:
        """Pattern switches at the pose the robot does not hide: every pattern but the first
        (shown during the move); a shift's brackets share its pattern."""
        return max(0, len(self.shifts) * self.per_shift - 1)

    @property
    def cycle_s(self) -> float:
        """What the set adds to the cycle: its exposures, each one's settle and read-out, and
        the switches no move hides."""
        return (
            self.exposure_s + self.count * (SETTLE_S + READOUT_S) + self.switches * PATTERN_SWITCH_S
        )

    def items(self) -> list[dict[str, object]]:
        """The captures a recipe writes for the pose, in the order taken: each shift at each
        bracket (the shift outer: one pattern switch per shift, the brackets on the same
        frame)."""
        return [
            {"pattern_shift": [float(s[0]), float(s[1])], "exposure_us": self.exposure_us * b,
             "bracket": float(b)}
            for s, b in itertools.product(self.shifts, self.brackets)
        ]  # fmt: skip

    def label(self) -> str:
        b = "/".join(f"x{v:g}" for v in self.brackets)
        extra = f" x {self.per_shift} images" if self.per_shift > 1 else ""
        return f"{len(self.shifts)} shift{'s' if len(self.shifts) > 1 else ''}{extra} at {b}"

    def as_dict(self) -> dict[str, object]:
        return {
            "shifts": [list(s) for s in self.shifts],
            "brackets": list(self.brackets),
            "exposures": self.count,
            "exposure_s": round(self.exposure_s, 4),
            "cycle_s": round(self.cycle_s, 4),
        }


def family(full: ExposureSet) -> list[ExposureSet]:
    """The subsets tried, cheapest first: the first shift or all of them, times each bracket
    alone or all of them (the full set last among equals)."""
    shift_opts = [full.shifts[:1], full.shifts] if len(full.shifts) > 1 else [full.shifts]
    br = full.brackets
    bracket_opts = [(b,) for b in br] + ([br] if len(br) > 1 else [])
    out = {
        (s, b): ExposureSet(s, b, full.exposure_us, full.per_shift)
        for s in shift_opts
        for b in bracket_opts
    }
    return sorted(out.values(), key=lambda e: (e.cycle_s, e.count, e == full))


def cheapest(
    full: ExposureSet,
    admissible: Callable[[ExposureSet, np.ndarray], np.ndarray],
    keep: np.ndarray,
) -> tuple[ExposureSet, np.ndarray]:
    """The cheapest subset of ``full`` under which every face in ``keep`` (a mask over the
    faces ``admissible(option, mask)`` answers for, on the faces ``mask`` selects) stays
    admissible, and its admissible mask over all the faces. Options are tried on the kept
    faces alone; the chosen one is then evaluated on the rest. The full set is not evaluated:
    it is what admitted every face."""
    keep = np.asarray(keep, bool)
    for option in family(full):
        if option == full:
            return option, np.ones(len(keep), bool)
        if keep.any() and not np.asarray(admissible(option, keep), bool).all():
            continue
        adm = np.zeros(len(keep), bool)
        adm[keep] = True
        if (~keep).any():
            adm[~keep] = np.asarray(admissible(option, ~keep), bool)
        return option, adm
    raise AssertionError("the family holds the full set")  # pragma: no cover


def total_cycle_s(tour_s: float, sets: Sequence[ExposureSet]) -> float:
    return tour_s + sum(e.cycle_s for e in sets)
