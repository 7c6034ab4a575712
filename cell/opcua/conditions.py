"""Alarms as OPC UA conditions (Part 9): one ``AlarmConditionType`` instance per alarm code under
``PackML/Alarms``, with ConfirmedState and a ShelvingState machine, following the status store.

asyncua creates the instances (their mandatory children) and generates events, but has no
condition logic: nothing answers Acknowledge, Confirm, AddComment, the shelving methods or
ConditionRefresh, and the instance's variables do not follow its events. This module is that
logic (docs/opcua.md): the state of each condition, the EventIds that address its current
activation, an event whenever its state changes (to the PackML object's and the Server object's
event subscribers) and the instance's variables written to match.

Active and Acked come from the status store's open alarms (active, and cleared but not yet
acknowledged: ISA-18.2's occurrences, which the HMI shows too), and an acknowledgement goes
through the controller's one path (``CellController.acknowledge(codes, by)``), so the HMI, the
operator port and OPC UA show the same; Confirmed, the comment and the shelving state are this
face's own (the HMI has neither).
"""

from __future__ import annotations

import math
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any

from asyncua import Node, Server, ua
from asyncua.common.instantiate_util import instantiate
from asyncua.server.event_generator import EventGenerator

from cell.hmi.alarms import priority_of
from cell.opcua.spec import node_id
from cell.status import Alarm, AlarmCode, CellStatus, StatusSnapshot

V = ua.VariantType
O = ua.ObjectIds  # noqa: E741 - the standard node ids, read as O.X
SEVERITY = {1: 900, 2: 700, 3: 500}  # the HMI's priorities (urgent, high, medium)
MAX_SHELVE_MS = 8 * 3600 * 1000.0  # a timed shelve lasts at most one shift (MaxTimeShelved)
SHELVING = {
    "Unshelved": O.ShelvedStateMachineType_Unshelved,
    "TimedShelved": O.ShelvedStateMachineType_TimedShelved,
    "OneShotShelved": O.ShelvedStateMachineType_OneShotShelved,
}
Result = ua.StatusCode | list[ua.Variant]
Refusal = Callable[[str], ua.StatusCode | None]
Record = Callable[..., None]
Acknowledge = Callable[[AlarmCode, str], object]  # (code, by): the controller's one path


def bad(code: int) -> ua.StatusCode:
    return ua.StatusCode(ua.UInt32(code))


@dataclass
class Condition:
    code: AlarmCode
    node: Node
    events: EventGenerator
    path: str
    active: bool = False
    acked: bool = True
    confirmed: bool = True
    shelving: str = "Unshelved"
    unshelve_at: float | None = None  # monotonic time a timed shelve ends
    text: str = ""
    event_ids: set[bytes] = field(default_factory=set)

    @property
    def retain(self) -> bool:
        return self.active or not self.acked or not self.confirmed


class Conditions:
    """The conditions of one server: built under a folder, following the store's snapshots."""

    def __init__(
        self,
        server: Server,
        status: CellStatus,
        acknowledge: Acknowledge,
        refusal: Refusal,
        record: Record,
        user: Callable[[], str],
        right: str,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._server = server
        self._status = status
        self._acknowledge = acknowledge
        self._refusal = refusal
        self._record = record
        self._user = user
        self._right = right
        self._clock = clock
        self.by_code: dict[AlarmCode, Condition] = {}
        self._by_node: dict[ua.NodeId, Condition] = {}
        self._marks: list[EventGenerator] = []

    # ------------------------------------------------------------------ address space
    async def build(self, folder: Node, source: Node, path: str) -> None:
        s, ns = self._server, folder.nodeid.NamespaceIndex
        first = True
        for code in AlarmCode:
            cpath = f"{path}.{code.name}"
            node = (
                await instantiate(
                    folder,
                    s.get_node(node_id(O.AlarmConditionType)),
                    nodeid=node_id(cpath, ns),
                    bname=ua.QualifiedName(code.name, ns),
                    dname=ua.LocalizedText(code.name),
                    instantiate_optional=False,
                )
            )[0]
            await instantiate(
                node,
                s.get_node(node_id(O.ShelvedStateMachineType)),
                nodeid=node_id(f"{cpath}.ShelvingState", ns),
                bname=ua.QualifiedName("ShelvingState", 0),
                dname=ua.LocalizedText("ShelvingState"),
                instantiate_optional=False,
            )
            confirmed = await node.add_variable(
                node_id(f"{cpath}.ConfirmedState", ns),
                ua.QualifiedName("ConfirmedState", 0),
                ua.Variant(ua.LocalizedText("Confirmed"), V.LocalizedText),
            )
            await confirmed.add_reference(
                node_id(O.TwoStateVariableType), O.HasTypeDefinition, bidirectional=False
            )
            await confirmed.add_property(
                node_id(f"{cpath}.ConfirmedState.Id", ns),
                ua.QualifiedName("Id", 0),
                ua.Variant(True, V.Boolean),
            )
            await node.add_method(
                node_id(f"{cpath}.Confirm", ns),
                ua.QualifiedName("Confirm", 0),
                self._confirm,
                [ua.VariantType.ByteString, ua.VariantType.LocalizedText],
                [],
            )
            gen = EventGenerator(s.iserver.isession)
            await gen.init(O.AlarmConditionType, source, add_generates_event=first)
            first = False
            ev = gen.event
            ev.NodeId = node.nodeid  # the ConditionId
            ev.SourceNode = source.nodeid
            ev.SourceName = (await source.read_browse_name()).Name
            ev.ConditionName = code.name
            ev.Severity = SEVERITY[priority_of(code)]
            ev.EnabledState = ua.LocalizedText("Enabled")
            setattr(ev, "EnabledState/Id", True)
            ev.add_property("ShelvingState/CurrentState", None, V.LocalizedText)
            ev.add_property("ShelvingState/CurrentState/Id", None, V.NodeId)
            ev.add_property("ShelvingState/UnshelveTime", None, V.Double)
            cond = Condition(code, node, gen, cpath)
            self.by_code[code] = cond
            self._by_node[node.nodeid] = cond
            self._by_node[node_id(f"{cpath}.ShelvingState", ns)] = cond
            await self._write_state(cond)
            await self._write(cond, "ConditionName", code.name, V.String)
            await self._write(cond, "Severity", ev.Severity, V.UInt16)
            await self._write(cond, "EnabledState", ua.LocalizedText("Enabled"), V.LocalizedText)
            await self._write(cond, "EnabledState.Id", True, V.Boolean)
            await self._write(cond, "SourceNode", source.nodeid, V.NodeId)
            for name, method in (
                ("Acknowledge", self._ack),
                ("AddComment", self._comment),
                ("Enable", self._enable),
                ("Disable", self._enable),
                ("ShelvingState.OneShotShelve", self._one_shot),
                ("ShelvingState.TimedShelve", self._timed),
                ("ShelvingState.Unshelve", self._unshelve),
            ):
                s.link_method(s.get_node(node_id(f"{cpath}.{name}", ns)), method)
        # The type's methods, which clients call with the condition as the object.
        for method_id, method in (
            (O.AcknowledgeableConditionType_Acknowledge, self._ack),
            (O.AcknowledgeableConditionType_Confirm, self._confirm),
            (O.ConditionType_AddComment, self._comment),
            (O.ConditionType_Enable, self._enable),
            (O.ConditionType_Disable, self._enable),
            (O.ShelvedStateMachineType_OneShotShelve, self._one_shot),
            (O.ShelvedStateMachineType_TimedShelve, self._timed),
            (O.ShelvedStateMachineType_Unshelve, self._unshelve),
            (O.ConditionType_ConditionRefresh, self._refresh),
            (O.ConditionType_ConditionRefresh2, self._refresh),
        ):
            s.link_method(s.get_node(node_id(method_id)), method)
        for mark_type in (O.RefreshStartEventType, O.RefreshEndEventType):
            mark = EventGenerator(s.iserver.isession)
            await mark.init(mark_type, O.Server, add_generates_event=False)
            self._marks.append(mark)

    async def _write(self, cond: Condition, child: str, value: Any, vt: V) -> None:
        nodeid = node_id(f"{cond.path}.{child}", cond.node.nodeid.NamespaceIndex)
        await self._server.write_attribute_value(
            nodeid,
            ua.DataValue(ua.Variant(value, vt), SourceTimestamp=datetime.now(UTC)),  # type: ignore[arg-type]
        )

    async def _write_state(self, cond: Condition) -> None:
        """The instance's variables, as its last event says."""
        for name, value, true, false in (
            ("ActiveState", cond.active, "Active", "Inactive"),
            ("AckedState", cond.acked, "Acknowledged", "Unacknowledged"),
            ("ConfirmedState", cond.confirmed, "Confirmed", "Unconfirmed"),
        ):
            await self._write(
                cond, name, ua.LocalizedText(true if value else false), V.LocalizedText
            )
            await self._write(cond, f"{name}.Id", value, V.Boolean)
        await self._write(cond, "Retain", cond.retain, V.Boolean)
        await self._write(cond, "SuppressedOrShelved", cond.shelving != "Unshelved", V.Boolean)
        await self._write(
            cond, "ShelvingState.CurrentState", ua.LocalizedText(cond.shelving), V.LocalizedText
        )
        await self._write(
            cond, "ShelvingState.CurrentState.Id", node_id(SHELVING[cond.shelving]), V.NodeId
        )
        await self._write(cond, "ShelvingState.UnshelveTime", self._unshelve_ms(cond), V.Double)

    def _unshelve_ms(self, cond: Condition) -> float:
        if cond.unshelve_at is None:
            return 0.0
        return max(0.0, (cond.unshelve_at - self._clock()) * 1000.0)

    # ------------------------------------------------------------------ events
    async def event(self, cond: Condition, subscription_id: int | None = None) -> None:
        """The condition's state as an event (to one subscription, or every subscriber of its
        source and of the Server object); its EventId then addresses it."""
        ev = cond.events.event
        ev.Retain = cond.retain
        for name, value, true, false in (
            ("ActiveState", cond.active, "Active", "Inactive"),
            ("AckedState", cond.acked, "Acknowledged", "Unacknowledged"),
            ("ConfirmedState", cond.confirmed, "Confirmed", "Unconfirmed"),
        ):
            setattr(ev, name, ua.LocalizedText(true if value else false))
            setattr(ev, f"{name}/Id", value)
        ev.SuppressedOrShelved = cond.shelving != "Unshelved"
        setattr(ev, "ShelvingState/CurrentState", ua.LocalizedText(cond.shelving))
        setattr(ev, "ShelvingState/CurrentState/Id", node_id(SHELVING[cond.shelving]))
        setattr(ev, "ShelvingState/UnshelveTime", self._unshelve_ms(cond))
        await cond.events.trigger(
            message=cond.text or cond.code.name, subscription_id=subscription_id
        )
        if (
            subscription_id is None
        ):  # also to the Server object's subscribers (a SCADA's alarm list)
            source = ev.emitting_node
            ev.emitting_node = node_id(O.Server)
            try:
                await self._server.iserver.isession.subscription_service.trigger_event(ev)
            finally:
                ev.emitting_node = source
        cond.event_ids.add(ev.EventId.Value)
        await self._write_state(cond)
        await self._write(cond, "Comment", ev.Comment or ua.LocalizedText(""), V.LocalizedText)
        await self._write(cond, "ClientUserId", ev.ClientUserId or "", V.String)
        await self._write(cond, "EventId", ev.EventId.Value, V.ByteString)
        await self._write(cond, "Message", ev.Message, V.LocalizedText)
        await self._write(cond, "Time", ev.Time, V.DateTime)

    async def follow(
        self, snap: StatusSnapshot, publish: Callable[[str, Any], Awaitable[None]]
    ) -> None:
        """Each condition follows its code's open alarm in the snapshot (the active
        occurrence, else one cleared but unacknowledged): the cell's own variables
        (``publish``: Code/Active/Acked/Text) and an event where Active or Acked changed. A
        condition raised anew takes no earlier EventId and needs acknowledging and confirming;
        one that goes inactive ends a one-shot shelve."""
        current = _by_code(snap)
        for code, cond in self.by_code.items():
            alarm = current.get(code)
            is_active = alarm is not None and alarm.active
            acked = True if alarm is None else alarm.acknowledged
            if is_active == cond.active and acked == cond.acked:
                continue
            ev = cond.events.event
            if is_active and not cond.active:
                cond.event_ids.clear()
                ev.Comment = ua.LocalizedText("")
                ev.ClientUserId = ""
                cond.confirmed = acked  # a fresh activation waits for its confirmation
            if not cond.acked and alarm is None:
                # Gone from the store unacknowledged (a store without the journal's open
                # occurrences): nothing is left to acknowledge or confirm.
                cond.confirmed = True
            if acked and not cond.acked and alarm is not None and not ev.ClientUserId:
                ev.ClientUserId = alarm.acknowledged_by or ""  # acknowledged on another face
            if not acked:
                cond.confirmed = False
            if not is_active and cond.shelving == "OneShotShelved":
                cond.shelving, cond.unshelve_at = "Unshelved", None
            cond.active, cond.acked = is_active, acked
            cond.text = alarm.text if alarm and alarm.active else f"{code.name} cleared"
            await publish(f"{cond.path}.Active", is_active)
            await publish(f"{cond.path}.Acked", acked)
            if alarm is not None:
                await publish(f"{cond.path}.Text", alarm.text)
            await self.event(cond)
            if not cond.retain:
                cond.event_ids.clear()

    async def tick(self) -> None:
        """End the timed shelves that ran out; count the others' UnshelveTime down."""
        now = self._clock()
        for cond in self.by_code.values():
            if cond.unshelve_at is not None and now >= cond.unshelve_at:
                cond.shelving, cond.unshelve_at = "Unshelved", None
                await self.event(cond)
            elif cond.unshelve_at is not None:
                await self._write(
                    cond, "ShelvingState.UnshelveTime", self._unshelve_ms(cond), V.Double
                )

    # ------------------------------------------------------------------ methods
    def _condition(self, parent: ua.NodeId) -> Condition | ua.StatusCode:
        cond = self._by_node.get(parent)
        return bad(ua.StatusCodes.BadNodeIdInvalid) if cond is None else cond

    def _checked(
        self, parent: ua.NodeId, args: tuple[ua.Variant, ...], n: int
    ) -> Condition | ua.StatusCode:
        """Argument count, the caller's right, the object; then for (EventId, Comment)
        methods an EventId of the condition's current activation and a comment."""
        if len(args) < n:
            return bad(ua.StatusCodes.BadArgumentsMissing)
        if len(args) > n:
            return bad(ua.StatusCodes.BadTooManyArguments)
        refused = self._refusal(self._right)
        if refused is not None:
            return refused
        cond = self._condition(parent)
        if isinstance(cond, ua.StatusCode) or n != 2:
            return cond
        event_id, comment = args[0].Value, args[1].Value
        if not isinstance(event_id, bytes) or event_id not in cond.event_ids:
            return bad(ua.StatusCodes.BadEventIdUnknown)
        if comment is not None and not isinstance(comment, ua.LocalizedText | str):
            return bad(ua.StatusCodes.BadTypeMismatch)
        return cond

    def _note(self, cond: Condition, comment: Any) -> None:
        ev = cond.events.event
        text = comment if isinstance(comment, str) else getattr(comment, "Text", None) or ""
        ev.Comment = ua.LocalizedText(text)
        ev.ClientUserId = self._user()

    async def _ack(self, parent: ua.NodeId, *args: ua.Variant) -> Result:
        cond = self._checked(parent, args, 2)
        if isinstance(cond, ua.StatusCode):
            return cond
        if cond.acked:
            return bad(ua.StatusCodes.BadConditionBranchAlreadyAcked)
        if cond.code not in _by_code(self._status.snapshot()):
            return bad(ua.StatusCodes.BadEventIdUnknown)
        self._note(cond, args[1].Value)
        # The store's change makes the event (as an acknowledgement in the HMI does).
        self._acknowledge(cond.code, f"opcua:{self._user()}")
        self._record("acknowledge", alarm=cond.code.name, code=int(cond.code))
        return []

    async def _confirm(self, parent: ua.NodeId, *args: ua.Variant) -> Result:
        cond = self._checked(parent, args, 2)
        if isinstance(cond, ua.StatusCode):
            return cond
        if cond.confirmed:
            return bad(ua.StatusCodes.BadConditionBranchAlreadyConfirmed)
        if not cond.acked:
            return bad(ua.StatusCodes.BadInvalidState)  # acknowledge first
        self._note(cond, args[1].Value)
        cond.confirmed = True
        self._record("confirm", alarm=cond.code.name, code=int(cond.code))
        await self.event(cond)
        if not cond.retain:
            cond.event_ids.clear()
        return []

    async def _comment(self, parent: ua.NodeId, *args: ua.Variant) -> Result:
        cond = self._checked(parent, args, 2)
        if isinstance(cond, ua.StatusCode):
            return cond
        self._note(cond, args[1].Value)
        self._record("comment", alarm=cond.code.name, text=cond.events.event.Comment.Text)
        await self.event(cond)
        return []

    async def _enable(self, parent: ua.NodeId, *args: ua.Variant) -> Result:
        """Enable/Disable: the cell's alarms are its interlocks, always enabled."""
        return bad(ua.StatusCodes.BadNotSupported)

    async def _shelve(self, cond: Condition, state: str, until: float | None) -> Result:
        cond.shelving, cond.unshelve_at = state, until
        self._record("shelve", alarm=cond.code.name, shelving=state)
        await self.event(cond)
        return []

    async def _one_shot(self, parent: ua.NodeId, *args: ua.Variant) -> Result:
        cond = self._checked(parent, args, 0)
        if isinstance(cond, ua.StatusCode):
            return cond
        if cond.shelving == "OneShotShelved":
            return bad(ua.StatusCodes.BadConditionAlreadyShelved)
        return await self._shelve(cond, "OneShotShelved", None)

    async def _timed(self, parent: ua.NodeId, *args: ua.Variant) -> Result:
        cond = self._checked(parent, args, 1)
        if isinstance(cond, ua.StatusCode):
            return cond
        ms = args[0].Value
        if isinstance(ms, bool) or not isinstance(ms, int | float):
            return bad(ua.StatusCodes.BadTypeMismatch)
        if not math.isfinite(ms) or ms <= 0 or ms > MAX_SHELVE_MS:
            return bad(ua.StatusCodes.BadShelvingTimeOutOfRange)
        if cond.shelving == "TimedShelved":
            return bad(ua.StatusCodes.BadConditionAlreadyShelved)
        return await self._shelve(cond, "TimedShelved", self._clock() + ms / 1000.0)

    async def _unshelve(self, parent: ua.NodeId, *args: ua.Variant) -> Result:
        cond = self._checked(parent, args, 0)
        if isinstance(cond, ua.StatusCode):
            return cond
        if cond.shelving == "Unshelved":
            return bad(ua.StatusCodes.BadConditionNotShelved)
        return await self._shelve(cond, "Unshelved", None)

    async def _refresh(self, parent: ua.NodeId, *args: ua.Variant) -> Result:
        """ConditionRefresh(SubscriptionId) and ConditionRefresh2(SubscriptionId,
        MonitoredItemId): RefreshStart, every retained condition's state as a fresh event (its
        EventId addresses it), RefreshEnd, to that subscription only."""
        if not args:
            return bad(ua.StatusCodes.BadArgumentsMissing)
        if len(args) > 2:
            return bad(ua.StatusCodes.BadTooManyArguments)
        sid = args[0].Value
        subscriptions = self._server.iserver.subscription_service.subscriptions
        if isinstance(sid, bool) or not isinstance(sid, int) or sid not in subscriptions:
            return bad(ua.StatusCodes.BadSubscriptionIdInvalid)
        start, end = self._marks
        await start.trigger(subscription_id=sid)
        for cond in self.by_code.values():
            if cond.retain:
                await self.event(cond, sid)
        await end.trigger(subscription_id=sid)
        return []


def _by_code(snap: StatusSnapshot) -> dict[AlarmCode, Alarm]:
    """Each code's open alarm: the active occurrence, else the newest cleared-unacknowledged
    one (a store without the journal has only the active ones)."""
    found: dict[AlarmCode, Alarm] = {}
    for a in getattr(snap, "cleared_unacked", ()):
        if a.code not in found or a.raised_at > found[a.code].raised_at:
            found[a.code] = a
    for a in snap.alarms:
        found[a.code] = a
    return found
