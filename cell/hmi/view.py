"""What the overview page shows, computed from the status store's snapshot and history (never
kept here): the commands the PackML state accepts now, the PackML Admin counters, yield, cycle
times, interlocks, the recipe, device links, the open alarms and the banner's most severe alarm."""

from __future__ import annotations

import statistics
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from cell.config import CellConfig
from cell.hmi.alarms import open_alarms as open_alarm_dicts
from cell.packml import Command, PackML
from cell.status import AlarmCode, Counters, PartResult, StatusSnapshot

# The operator's commands, in the order of the buttons (COMPLETE, SUSPEND, UNSUSPEND are the
# line's, not the operator's).
COMMANDS: tuple[Command, ...] = (
    Command.RESET,
    Command.START,
    Command.STOP,
    Command.HOLD,
    Command.UNHOLD,
    Command.ABORT,
    Command.CLEAR,
)
COMMAND_NAMES = {c.name.lower(): c for c in COMMANDS}
DEVICES = ("plc", "screen", "robot", "camera")


@dataclass(frozen=True)
class DeviceInfo:
    """One configured device, as the config says (the status store says whether it is up)."""

    name: str
    backend: str  # "none" = not in this cell
    simulated: bool


def devices_of(config: CellConfig) -> list[DeviceInfo]:
    """The four devices as a config has them (backend, served by a twin or not)."""
    return [
        DeviceInfo(n, config.devices[n].backend, config.is_simulated(n))
        for n in DEVICES
        if n in config.devices
    ]


def allowed_commands(snap: StatusSnapshot) -> list[str]:
    machine = PackML(initial=snap.state)
    return [c.name.lower() for c in COMMANDS if machine.accepts(c)]


def _p95(values: Sequence[float]) -> float | None:
    if not values:
        return None
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, round(0.95 * len(ordered)) - 1))]


def production(
    counters: Counters, history: Sequence[PartResult], trend: int = 30
) -> dict[str, Any]:
    """Counters as the PackML Admin tags have them, from the store's counters:
    ProdProcessedCount (every judged part), ProdDefectiveCount (diverted: NOK and INCOMPLETE),
    good (OK); yield; and from its history parts per hour and the cycle time last / mean / p95
    with the last ``trend`` cycles."""
    cycles = [r.cycle_s for r in history]
    processed = counters.inspected
    good = counters.ok
    per_hour = None
    if len(history) >= 2:
        span = history[-1].finished_at - history[0].finished_at
        per_hour = (len(history) - 1) * 3600.0 / span if span > 0 else None
    return {
        "processed": processed,
        "defective": processed - good,
        "good": good,
        "nok": counters.nok,
        "incomplete": counters.incomplete,
        "yield": good / processed if processed else None,
        "parts_per_hour": per_hour,
        "cycle_last_s": cycles[-1] if cycles else None,
        "cycle_mean_s": statistics.fmean(cycles) if cycles else None,
        "cycle_p95_s": _p95(cycles),
        "cycle_trend_s": cycles[-trend:],
    }


def interlocks(snap: StatusSnapshot) -> dict[str, dict[str, Any]]:
    """The e-stop chain and the door: the PLC's input now (``ok`` None: not available, no PLC
    reading; never shown as OK) and whether its alarm is still latched. ``tripped``: either."""
    codes = {a.code for a in snap.alarms}
    out = {}
    for name, ok, code, source in (
        ("estop", snap.interlocks.estop_ok, AlarmCode.ESTOP, "PLC discrete input 3 estop_ok"),
        (
            "door",
            snap.interlocks.door_closed,
            AlarmCode.DOOR_OPEN,
            "PLC discrete input 2 door_closed",
        ),
    ):
        latched = code in codes
        out[name] = {
            "ok": ok,
            "available": ok is not None,
            "latched": latched,
            "tripped": latched or ok is False,
            "source": source,
        }
    return out


def recipe(snap: StatusSnapshot) -> dict[str, Any] | None:
    """The recipe the PLC last asked for, with the book's name and version (None: no part has
    asked for one yet)."""
    return None if snap.recipe is None else snap.recipe.to_dict()


def links(snap: StatusSnapshot, devices: Sequence[DeviceInfo]) -> dict[str, dict[str, Any]]:
    out = {}
    for d in devices:
        up = snap.links.get(d.name)
        out[d.name] = {
            "configured": d.backend != "none",
            "backend": d.backend,
            "simulated": d.simulated,
            "up": up,  # None: the status store has no report for it
        }
    return out


def build_view(
    snap: StatusSnapshot,
    history: Sequence[PartResult],
    devices: Sequence[DeviceInfo],
    cell_name: str,
) -> dict[str, Any]:
    open_alarms = open_alarm_dicts(snap)
    banner = open_alarms[0] if open_alarms else None
    return {
        "cell": cell_name,
        "status": snap.to_dict(),
        "state": snap.state.name,
        "unit_mode": "PRODUCTION",
        "allowed_commands": allowed_commands(snap),
        "production": production(snap.counters, history),
        "interlocks": interlocks(snap),
        "recipe": recipe(snap),
        "links": links(snap, devices),
        "alarms": open_alarms,
        "banner": banner,
        "protective_stop": next(
            (
                {"raised_at": a.raised_at, "text": a.text}
                for a in snap.alarms
                if a.code is AlarmCode.ROBOT_PROTECTIVE_STOP
            ),
            None,
        ),
    }
