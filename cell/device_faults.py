"""Device faults that end a part's cycle (issue 19's fault matrix): which alarm each device's
fault raises, and the count of such parts in a row after which the controller aborts.

A screen, camera or robot fault makes its part INCOMPLETE (never OK) and raises that device's
alarm, latched until an operator's reset. One such part lets the line run on (a transient fault
costs one part); ``CellSettings.device_fault_abort_after`` of them in a row abort the cell, so a
device that is gone does not reject the line's whole production one part at a time.
"""

from __future__ import annotations

from cell.cycle import Outcome
from cell.status import AlarmCode, Verdict

DEVICE_ALARM = {
    "robot": AlarmCode.ROBOT_FAULT,
    "screen": AlarmCode.SCREEN_FAULT,
    "camera": AlarmCode.CAMERA_FAULT,
}


class DeviceFaultCount:
    """Parts in a row whose cycle a device fault ended. A cycle the devices carried through
    (OK or NOK) starts the count again; any other INCOMPLETE part (an interruption, an
    unalignable frame, a protective stop) neither counts nor starts it again."""

    def __init__(self, limit: float) -> None:
        self.limit = limit
        self.in_a_row = 0

    def note(self, outcome: Outcome) -> AlarmCode | None:
        """The alarm this outcome raises, if any; counts it."""
        code = DEVICE_ALARM.get(outcome.device_fault or "")
        if code is not None:
            self.in_a_row += 1
        elif not outcome.protective_stop and outcome.verdict is not Verdict.INCOMPLETE:
            self.in_a_row = 0
        return code

    def reached(self) -> bool:
        return self.in_a_row >= self.limit

    def reset(self) -> None:
        self.in_a_row = 0
