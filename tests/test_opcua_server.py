"""The OPC UA face in process: the server on 127.0.0.1 port 0 and an asyncua client, against a
controller on the Fake PLC (scanned by hand), with users in the HMI's user store."""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator, Callable
from pathlib import Path
from typing import Any

import pytest
from asyncua import Client, Node, ua
from fakes import FakePlc, ScriptedInspector, run_part, scans

from cell.clock import ManualClock
from cell.config import CellSettings
from cell.controller import CellController
from cell.hmi.audit import AuditLog
from cell.hmi.users import Role, UserStore
from cell.opcua import NAMESPACE, OpcUaServer, hmi_authenticator
from cell.packml import Command, State
from cell.status import AlarmCode, CellStatus, Verdict

PASSWORD = "op-secret-1"
ACK = ua.NodeId(ua.ObjectIds.AcknowledgeableConditionType_Acknowledge)


def controller(verdict: Verdict = Verdict.OK, auto_start: bool = False):
    plc = FakePlc()
    ctl = CellController(
        plc,
        ScriptedInspector(verdict),
        CellStatus(),
        ManualClock(),
        CellSettings(scan_period_s=0.01),
        auto_start=auto_start,
    )
    return plc, ctl


@contextlib.asynccontextmanager
async def serving(
    ctl: CellController, data: Path, cert_dir: Path | None = None
) -> AsyncIterator[OpcUaServer]:
    users = UserStore.in_data_dir(data)
    if not users.exists():
        users.add("op", Role.OPERATOR, PASSWORD)
    authenticate, rights = hmi_authenticator(data)
    server = OpcUaServer(
        ctl,
        "127.0.0.1",
        0,
        authenticator=authenticate,
        rights=rights,
        cert_dir=cert_dir,
        audit=AuditLog.in_data_dir(data),
    )
    await server.start()
    try:
        yield server
    finally:
        await server.close()


@contextlib.asynccontextmanager
async def client(url: str, user: str | None = None, password: str = PASSWORD):
    c = Client(url, timeout=5)
    if user is not None:
        c.set_user(user)
        c.set_password(password)
    async with c:
        yield c


async def nodes(c: Client) -> Callable[[str], Node]:
    idx = await c.get_namespace_index(NAMESPACE)
    return lambda path: c.get_node(ua.NodeId(path, idx))


async def settle(ctl: CellController, n: int = 4) -> None:
    """Scan, then let the server publish what changed."""
    await scans(ctl, n)
    await asyncio.sleep(0.05)


async def eventually(predicate: Callable[[], object], timeout_s: float = 5.0) -> None:
    async def poll() -> None:
        while not predicate():  # noqa: ASYNC110 - the client's subscription delivers it
            await asyncio.sleep(0.02)

    await asyncio.wait_for(poll(), timeout_s)


class Handler:
    def __init__(self) -> None:
        self.changes: list[Any] = []
        self.events: list[Any] = []

    def datachange_notification(self, node: Node, val: Any, data: Any) -> None:
        self.changes.append(val)

    def event_notification(self, event: Any) -> None:
        self.events.append(event)


async def call(node: Node, method: Node, *args: Any) -> Any:
    return await node.call_method(method, *args)


async def test_browse_the_packml_object_read_state_and_links(tmp_path):
    plc, ctl = controller()
    async with serving(ctl, tmp_path) as server, client(server.url) as c:
        assert server.url.startswith("opc.tcp://127.0.0.1:")
        n = await nodes(c)
        names = {(await ch.read_browse_name()).Name for ch in await n("PackML").get_children()}
        assert {"Status", "Admin", "LastResult", "Alarms"} <= names
        assert {"AvailableStates", "AvailableTransitions", "AvailableCommands"} <= names
        assert {
            "Reset",
            "Start",
            "Stop",
            "Hold",
            "Unhold",
            "Suspend",
            "Unsuspend",
            "Abort",
            "Clear",
        } <= names
        assert await n("PackML.Status.StateCurrent").read_value() == int(State.STOPPED)
        assert await n("PackML.Status.StateCurrentName").read_value() == "Stopped"
        assert await n("PackML.Status.UnitModeCurrent").read_value() == 1
        assert "Execute" in await n("PackML.AvailableStates").read_value()
        transitions = await n("PackML.AvailableTransitions").read_value()
        assert "Reset: Stopped -> Resetting" in transitions
        assert await n("PackML.AvailableCommands").read_value() == ["Reset", "Abort"]
        alarms = {
            (await a.read_browse_name()).Name for a in await n("PackML.Alarms").get_children()
        }
        assert {c.name for c in AlarmCode} == alarms
        # Device links, as the status store reports them.
        await settle(ctl, 1)
        assert await n("PackML.Status.Links.plc").read_value() is True
        assert await n("PackML.Status.LinksDown").read_value() == []
        plc.down = True
        await settle(ctl, 1)
        assert await n("PackML.Status.Links.plc").read_value() is False
        assert await n("PackML.Status.LinksDown").read_value() == ["plc"]
        assert await n("PackML.Status.StopReason").read_value() == int(AlarmCode.PLC_LINK_LOST)


async def test_counters_last_result_and_a_part_event(tmp_path):
    plc, ctl = controller(Verdict.NOK, auto_start=True)
    async with serving(ctl, tmp_path) as server, client(server.url) as c:
        n = await nodes(c)
        handler = Handler()
        sub = await c.create_subscription(20, handler)
        etype = c.get_node(server.part_event_type.nodeid)
        await sub.subscribe_events(n("PackML"), etype)
        ctl.request(Command.RESET)
        await settle(ctl)
        await run_part(plc, ctl, serial=41)
        await asyncio.sleep(0.05)
        # OPC 30050's PackMLCountDataType arrays (the model tests read them by browse path).
        [processed] = await n("PackML.Admin.ProdProcessedCount").read_value()
        assert (processed.Count, processed.AccCount) == (1, 1)
        defective = await n("PackML.Admin.ProdDefectiveCount").read_value()
        assert [(d.Name, d.Count) for d in defective] == [("NOK", 1), ("INCOMPLETE", 0)]
        assert await n("PackML.Admin.ProdGoodCount").read_value() == 0
        assert await n("PackML.Admin.CycleTimeLast").read_value() >= 0.0
        assert await n("PackML.LastResult.Serial").read_value() == 41
        assert await n("PackML.LastResult.Verdict").read_value() == "NOK"
        assert await n("PackML.LastResult.Reason").read_value() == "scripted"
        assert await n("PackML.LastResult.DefectCount").read_value() == 0
        assert await n("PackML.Status.RecipeId").read_value() == 1
        await eventually(lambda: handler.events)
        event = handler.events[0]
        assert (event.Serial, event.Verdict, event.DefectCount) == (41, "NOK", 0)


async def test_subscribe_to_state_change_and_call_reset_start_stop(tmp_path):
    _, ctl = controller()
    async with serving(ctl, tmp_path) as server, client(server.url, "op") as c:
        n = await nodes(c)
        handler = Handler()
        sub = await c.create_subscription(20, handler)
        await sub.subscribe_data_change(n("PackML.Status.StateCurrent"))
        await eventually(lambda: handler.changes == [int(State.STOPPED)])
        packml = n("PackML")
        await call(packml, n("PackML.Reset"))
        await settle(ctl)
        assert ctl.packml.state is State.IDLE
        await call(packml, n("PackML.Start"))
        await settle(ctl)
        assert ctl.packml.state is State.EXECUTE
        await eventually(lambda: handler.changes[-1] == int(State.EXECUTE))
        await call(packml, n("PackML.Stop"))
        await settle(ctl)
        assert ctl.packml.state is State.STOPPED
        await eventually(lambda: handler.changes[-1] == int(State.STOPPED))
        assert int(State.IDLE) in handler.changes
    # One audit trail with the HMI's.
    trail = list(reversed(AuditLog.in_data_dir(tmp_path).read()))
    assert [(e["action"], e.get("command")) for e in trail] == [
        ("login", None),
        ("command", "reset"),
        ("command", "start"),
        ("command", "stop"),
    ]
    assert {(e["user"], e["role"], e["via"]) for e in trail} == {("op", "operator", "opcua")}


async def test_a_command_the_state_does_not_allow_is_refused(tmp_path):
    _, ctl = controller()
    async with serving(ctl, tmp_path) as server, client(server.url, "op") as c:
        n = await nodes(c)
        for method in ("Start", "Hold", "Unhold", "Suspend", "Unsuspend", "Clear", "Stop"):
            with pytest.raises(ua.uaerrors.BadInvalidState):
                await call(n("PackML"), n(f"PackML.{method}"))
        await settle(ctl)
        assert ctl.packml.state is State.STOPPED
    refused = [e for e in AuditLog.in_data_dir(tmp_path).read() if e["action"] != "login"]
    assert len(refused) == 7 and {e["action"] for e in refused} == {"command_refused"}


async def test_acknowledge_an_alarm_both_ways(tmp_path):
    plc, ctl = controller(auto_start=True)
    async with serving(ctl, tmp_path) as server, client(server.url, "op") as c:
        n = await nodes(c)
        handler = Handler()
        sub = await c.create_subscription(20, handler)
        await sub.subscribe_events(
            n("PackML"), c.get_node(ua.NodeId(ua.ObjectIds.AlarmConditionType))
        )
        ctl.request(Command.RESET)
        await settle(ctl)
        plc.set(door_closed=False)
        await settle(ctl)
        assert ctl.packml.state is State.HELD
        await eventually(lambda: any(e.ConditionName == "DOOR_OPEN" for e in handler.events))
        raised = [e for e in handler.events if e.ConditionName == "DOOR_OPEN"][-1]
        assert getattr(raised, "ActiveState/Id") is True
        assert getattr(raised, "AckedState/Id") is False
        assert raised.Retain is True
        condition = n("PackML.Alarms.DOOR_OPEN")
        assert raised.NodeId == condition.nodeid
        assert await n("PackML.Alarms.DOOR_OPEN.Acked").read_value() is False

        # A client that comes later asks for the conditions (ConditionRefresh) and acknowledges
        # with the EventId the refresh gave it.
        late = Handler()
        late_sub = await c.create_subscription(20, late)
        await late_sub.subscribe_events(
            n("PackML"), c.get_node(ua.NodeId(ua.ObjectIds.AlarmConditionType))
        )
        await c.get_node(ua.NodeId(ua.ObjectIds.ConditionType)).call_method(
            ua.NodeId(ua.ObjectIds.ConditionType_ConditionRefresh),
            ua.Variant(late_sub.subscription_id, ua.VariantType.UInt32),
        )
        await eventually(lambda: any(e.ConditionName == "DOOR_OPEN" for e in late.events))
        refreshed = [e for e in late.events if e.ConditionName == "DOOR_OPEN"][-1]
        assert getattr(refreshed, "AckedState/Id") is False
        assert refreshed.EventId != raised.EventId
        await late_sub.delete()

        await condition.call_method(
            ACK, ua.Variant(refreshed.EventId, ua.VariantType.ByteString), ua.LocalizedText("seen")
        )
        snap = ctl.status.snapshot()
        assert [a.acknowledged for a in snap.alarms if a.code is AlarmCode.DOOR_OPEN] == [True]
        await eventually(lambda: getattr(handler.events[-1], "AckedState/Id") is True)
        assert handler.events[-1].ClientUserId == "op"
        assert await n("PackML.Alarms.DOOR_OPEN.Acked").read_value() is True
        with pytest.raises(ua.uaerrors.BadConditionBranchAlreadyAcked):
            await condition.call_method(
                ACK, ua.Variant(raised.EventId, ua.VariantType.ByteString), ua.LocalizedText("")
            )

        # The other way: acknowledged in the status store (as the HMI and cell ctl do).
        plc.set(estop_ok=False)
        await settle(ctl)
        await eventually(lambda: handler.events[-1].ConditionName == "ESTOP")
        assert await n("PackML.Alarms.ESTOP.Acked").read_value() is False
        ctl.status.acknowledge([AlarmCode.ESTOP])
        await eventually(
            lambda: (
                handler.events[-1].ConditionName == "ESTOP"
                and getattr(handler.events[-1], "AckedState/Id") is True
            )
        )
        assert await n("PackML.Alarms.ESTOP.Acked").read_value() is True


async def test_malformed_calls_change_nothing(tmp_path):
    plc, ctl = controller(auto_start=True)
    async with serving(ctl, tmp_path) as server, client(server.url, "op") as c:
        n = await nodes(c)
        packml = n("PackML")
        with pytest.raises(ua.uaerrors.BadTooManyArguments):
            await call(packml, n("PackML.Reset"), ua.Variant(1, ua.VariantType.Int32))
        with pytest.raises(ua.UaStatusCodeError):
            await call(packml, n("PackML.NoSuchMethod"))
        condition = n("PackML.Alarms.ESTOP")
        with pytest.raises(ua.uaerrors.BadArgumentsMissing):
            await condition.call_method(ACK)
        with pytest.raises(ua.uaerrors.BadEventIdUnknown):
            await condition.call_method(
                ACK, ua.Variant(b"made-up", ua.VariantType.ByteString), ua.LocalizedText("x")
            )
        with pytest.raises(ua.uaerrors.BadEventIdUnknown):
            await condition.call_method(ACK, ua.Variant(3, ua.VariantType.Int32), "x")
        with pytest.raises(ua.uaerrors.BadNodeIdInvalid):  # Acknowledge on a non-condition
            await packml.call_method(
                ACK, ua.Variant(b"x", ua.VariantType.ByteString), ua.LocalizedText("x")
            )
        with pytest.raises(ua.uaerrors.BadUserAccessDenied):
            await n("PackML.Admin.ProdGoodCount").write_value(ua.Variant(9, ua.VariantType.Int32))
        await settle(ctl)
        assert ctl.packml.state is State.STOPPED
        assert ctl.status.snapshot().counters.inspected == 0
        assert await n("PackML.Admin.ProdGoodCount").read_value() == 0
        # ...and the face still serves.
        await call(packml, n("PackML.Reset"))
        await settle(ctl)
        assert ctl.packml.state is State.EXECUTE
        assert plc.outputs.cell_ready
