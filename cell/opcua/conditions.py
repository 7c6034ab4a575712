"""Alarms as OPC UA conditions: the status store's alarms as AlarmConditionType events with
their Active and Acked states. asyncua's server-side alarms are incomplete, so this is built on
its event generators (docs/opcua.md): the condition's state, the EventIds that acknowledge it,
and the event that carries a change.
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from typing import Any

from asyncua import Node, ua
from asyncua.server.event_generator import EventGenerator

from cell.status import AlarmCode, StatusSnapshot

SEVERITY = {1: 900, 2: 700, 3: 500}  # the HMI's priorities (urgent, high, medium)


@dataclass
class Condition:
    code: AlarmCode
    node: Node
    events: EventGenerator
    active: bool = False
    acked: bool = False
    event_ids: set[bytes] = field(default_factory=set)


async def condition_event(cond: Condition, text: str, subscription_id: int | None = None) -> None:
    """The condition's state as an event (to one subscription, or all); its EventId is then
    one that acknowledges it."""
    ev = cond.events.event
    ev.Retain = cond.active
    ev.ActiveState = ua.LocalizedText("Active" if cond.active else "Inactive")
    setattr(ev, "ActiveState/Id", cond.active)
    ev.AckedState = ua.LocalizedText("Acknowledged" if cond.acked else "Unacknowledged")
    setattr(ev, "AckedState/Id", cond.acked)
    await cond.events.trigger(message=text, subscription_id=subscription_id)
    cond.event_ids.add(ev.EventId.Value)


async def follow_alarms(
    conditions: dict[AlarmCode, Condition],
    snap: StatusSnapshot,
    publish: Callable[[str, Any], Awaitable[None]],
) -> None:
    """Each condition follows its alarm in the snapshot: its variables (``publish``) and an event
    where its Active or Acked state changed; a condition raised anew takes no earlier EventId."""
    active = {a.code: a for a in snap.alarms}
    for code, cond in conditions.items():
        alarm = active.get(code)
        is_active = alarm is not None
        acked = True if alarm is None else alarm.acknowledged
        if is_active == cond.active and acked == cond.acked:
            continue
        if is_active and not cond.active:
            cond.event_ids.clear()
            cond.events.event.Comment = ua.LocalizedText("")
            cond.events.event.ClientUserId = ""
        cond.active, cond.acked = is_active, acked
        path = f"PackML.Alarms.{code.name}"
        await publish(f"{path}.Active", is_active)
        await publish(f"{path}.Acked", acked)
        if alarm is not None:
            await publish(f"{path}.Text", alarm.text)
        await condition_event(cond, alarm.text if alarm else f"{code.name} cleared")
        if not is_active:
            cond.event_ids.clear()
