"""Each pose's exposures chosen per pose (cell.planning.exposures): the cheapest subset of the
full set that keeps the faces the pose is credited with."""

from __future__ import annotations

import numpy as np

from cell.planning.exposures import (
    EXPOSURE_OVERHEAD_S,
    PATTERN_SWITCH_S,
    READOUT_S,
    SETTLE_S,
    ExposureSet,
    cheapest,
    family,
)

FULL = ExposureSet(((0.0, 0.0), (0.5, 0.5)), (1.0, 8.0), 41700.0)


def test_the_family_runs_cheapest_first_and_ends_with_the_full_set():
    got = family(FULL)
    assert got[0] == ExposureSet(((0.0, 0.0),), (1.0,), 41700.0)
    assert got[-1] == FULL and len(got) == 6
    assert [e.cycle_s for e in got] == sorted(e.cycle_s for e in got)
    assert FULL.count == 4
    # each exposure's settle and read-out, and one switch (the second shift; the first is
    # shown during the move, and a bracket shares its shift's pattern)
    per = SETTLE_S + READOUT_S
    assert abs(FULL.cycle_s - (2 * (0.0417 + 8 * 0.0417) + 4 * per + PATTERN_SWITCH_S)) < 1e-9
    assert per + PATTERN_SWITCH_S == EXPOSURE_OVERHEAD_S


def test_the_cheapest_subset_keeping_the_credited_faces_wins():
    # faces 0-1 need the second shift, face 2 the x8 bracket, face 3 everything
    def admissible(e: ExposureSet, mask: np.ndarray) -> np.ndarray:
        two = len(e.shifts) == 2
        bright = 8.0 in e.brackets
        both = len(e.brackets) == 2
        return np.array([two, two, bright, both and two])[mask]

    chosen, adm = cheapest(FULL, admissible, np.array([True, True, False, False]))
    assert chosen.shifts == FULL.shifts and chosen.brackets == (1.0,)
    assert adm.tolist() == [True, True, False, False]
    chosen, _ = cheapest(FULL, admissible, np.array([True, False, True, False]))
    assert chosen == ExposureSet(FULL.shifts, (8.0,), 41700.0)  # cheaper than both brackets
    chosen, _ = cheapest(FULL, admissible, np.array([False, False, False, False]))
    assert chosen.count == 1  # nothing credited: the cheapest
    chosen, adm = cheapest(FULL, admissible, np.array([True, False, True, True]))
    assert chosen == FULL and adm.all()  # only the full set keeps face 3: not re-evaluated


def test_a_recipe_gets_every_shift_at_every_bracket():
    items = FULL.items()
    assert [(i["pattern_shift"], i["exposure_us"]) for i in items] == [
        ([0.0, 0.0], 41700.0), ([0.0, 0.0], 333600.0),
        ([0.5, 0.5], 41700.0), ([0.5, 0.5], 333600.0),
    ]  # fmt: skip
