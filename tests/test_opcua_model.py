"""The OPC 30050 information model in process: a generic client finds the PackML object by the
spec's browse paths and types, reads the Part 16 state machines, gets transition events, calls
SetUnitMode/SetMachSpeed, reads the Admin times and counts, and works an alarm as a Part 9
condition (AddComment, Acknowledge, Confirm, shelving)."""

from __future__ import annotations

import asyncio
import contextlib
import math
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

import pytest
from asyncua import Client, Node, ua
from fakes import FakePlc, ScriptedInspector, run_part
from test_opcua_server import Handler, client, controller, eventually, settle

from cell.clock import ManualClock
from cell.config import CellSettings
from cell.controller import CellController
from cell.hmi.audit import AuditLog
from cell.hmi.users import Role, UserStore
from cell.opcua import NAMESPACE, OpcUaServer, hmi_authenticator
from cell.packml import Command, State
from cell.status import AlarmCode, CellStatus, Verdict

PACKML = "http://opcfoundation.org/UA/PackML/"
PASSWORD = "op-secret-1"
O = ua.ObjectIds  # noqa: E741
X = ua.VariantType.ExtensionObject


class Clock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


@contextlib.asynccontextmanager
async def serving(ctl: CellController, data: Path, clock: Clock) -> AsyncIterator[OpcUaServer]:
    users = UserStore.in_data_dir(data)
    users.add("op", Role.OPERATOR, PASSWORD)
    authenticate, rights = hmi_authenticator(data)
    server = OpcUaServer(
        ctl,
        "127.0.0.1",
        0,
        cell_name="cell-7",
        authenticator=authenticate,
        rights=rights,
        audit=AuditLog.in_data_dir(data),
        clock=clock,
    )
    await server.start()
    try:
        yield server
    finally:
        await server.close()


class Spec:
    """Browse by the spec's paths: ``await sp("Status", "UnitModeCurrent")``."""

    def __init__(self, c: Client, pidx: int, cidx: int) -> None:
        self.c, self.p, self.cidx = c, pidx, cidx

    async def __call__(self, *path: str) -> Node:
        parts = [f"{self.p}:PackMLObjects", f"{self.cidx}:PackML"]
        for name in path:
            # Part 16/9 children (CurrentState, Id, ...) are in namespace 0, PackML's in its own.
            ns = 0 if name in _UA_NAMES else self.p
            parts.append(f"{ns}:{name}")
        return await self.c.nodes.objects.get_child(parts)

    def state(self, ident: int) -> ua.NodeId:
        return ua.NodeId(ident, self.p)


_UA_NAMES = {
    "CurrentState",
    "LastTransition",
    "Id",
    "Number",
    "TransitionTime",
    "AvailableStates",
    "AvailableTransitions",
}
SM = ("BaseStateMachine",)
MS = ("BaseStateMachine", "MachineState")
ES = ("BaseStateMachine", "MachineState", "ExecuteState")


async def spec_of(c: Client) -> Spec:
    return Spec(c, await c.get_namespace_index(PACKML), await c.get_namespace_index(NAMESPACE))


async def current(sp: Spec, machine: tuple[str, ...]) -> tuple[str | None, Any, Any]:
    name = await (await sp(*machine, "CurrentState")).read_value()
    ident = await (await sp(*machine, "CurrentState", "Id")).read_value()
    number = await (await sp(*machine, "CurrentState", "Number")).read_value()
    return (name.Text if name is not None else None, ident, number)


async def test_the_packml_object_by_the_specs_types_and_browse_paths(tmp_path):
    _, ctl = controller()
    async with serving(ctl, tmp_path, Clock()) as server, client(server.url) as c:
        sp = await spec_of(c)
        obj = await sp()
        assert await obj.read_type_definition() == ua.NodeId(6, sp.p)  # PackMLBaseObjectType
        children = [*await obj.get_children(), *await obj.get_properties()]
        names = {(await n.read_browse_name()).to_string() for n in children}
        assert {f"{sp.p}:{x}" for x in ("Status", "Admin", "BaseStateMachine")} <= names
        assert {
            f"{sp.p}:{x}" for x in ("SetUnitMode", "SetMachSpeed", "TagID", "PackMLVersion")
        } <= names
        assert await (await sp("TagID")).read_value() == "cell-7"
        assert await (await sp("Status")).read_type_definition() == ua.NodeId(4, sp.p)
        assert await (await sp("Admin")).read_type_definition() == ua.NodeId(5, sp.p)
        assert await (await sp("Status", "UnitModeCurrent")).read_value() == 1  # Produce
        machine_types = [await (await sp(*m)).read_type_definition() for m in (SM, MS, ES)]
        assert machine_types == [ua.NodeId(3, sp.p), ua.NodeId(2, sp.p), ua.NodeId(1, sp.p)]
        # Stopped: Cleared / Stopped / (ExecuteState not active), Ids are the spec's states.
        assert await current(sp, SM) == ("Cleared", sp.state(71), 19)
        assert await current(sp, MS) == ("Stopped", sp.state(53), 2)
        assert (await current(sp, ES))[0] is None
        states = await (await sp(*ES, "AvailableStates")).read_value()
        assert sp.state(36) in states and len(states) == 12  # Execute, of the 12 execute states
        # From Stopped: Reset (StoppedToRunning) and Abort (ClearedToAborting).
        assert await (await sp(*MS, "AvailableTransitions")).read_value() == [sp.state(59)]
        assert await (await sp(*SM, "AvailableTransitions")).read_value() == [sp.state(67)]
        # The states and transitions are StateType / TransitionType nodes of the spec's type.
        execute = c.get_node(sp.state(36))
        assert await execute.read_type_definition() == ua.NodeId(O.StateType)
        assert await (await execute.get_child("0:StateNumber")).read_value() == 6
        start = c.get_node(sp.state(40))  # IdleToStarting
        assert await start.read_type_definition() == ua.NodeId(O.TransitionType)
        for machine, methods in (
            (SM, ("Abort", "Clear")),
            (MS, ("Stop", "Reset")),
            (ES, ("Start", "Hold", "Unhold", "Suspend", "Unsuspend", "Reset")),
        ):
            for m in methods:
                assert await (await sp(*machine, m)).read_node_class() == ua.NodeClass.Method


async def test_commands_on_the_machines_and_transition_events(tmp_path):
    _, ctl = controller()
    async with serving(ctl, tmp_path, Clock()) as server, client(server.url, "op") as c:
        sp = await spec_of(c)
        handler = Handler()
        sub = await c.create_subscription(20, handler)
        await sub.subscribe_events(await sp(), c.get_node(ua.NodeId(O.TransitionEventType)))
        await settle(ctl)
        machine, execute = await sp(*MS), await sp(*ES)
        await machine.call_method(await sp(*MS, "Reset"))
        await settle(ctl)
        assert ctl.packml.state is State.IDLE
        await execute.call_method(await sp(*ES, "Start"), ua.Variant([], X))
        await settle(ctl)
        await execute.call_method(await sp(*ES, "Hold"))
        await settle(ctl)
        assert ctl.packml.state is State.HELD
        assert await current(sp, ES) == ("Held", sp.state(34), 11)
        assert await current(sp, MS) == ("Running", sp.state(75), 18)
        last = await (await sp(*ES, "LastTransition")).read_value()
        assert last.Text == "HoldingToHeld"
        assert await (await sp(*ES, "LastTransition", "Id")).read_value() == sp.state(46)
        want = [
            "StoppedToRunning",
            "ResettingToIdle",
            "IdleToStarting",
            "StartingToExecute",
            "ExecuteToHolding",
            "HoldingToHeld",
        ]
        await eventually(lambda: len(handler.events) >= len(want))
        got = [e.Transition.Text for e in handler.events]
        assert got == want  # every step, the acting states included
        held = handler.events[-1]
        assert getattr(held, "FromState/Id") == sp.state(33)
        assert getattr(held, "ToState/Id") == sp.state(34)
        assert held.SourceNode == execute.nodeid
        # A command the state does not accept, on the spec's node: refused, nothing changes.
        with pytest.raises(ua.uaerrors.BadInvalidState):
            await execute.call_method(await sp(*ES, "Start"), ua.Variant([], X))
        # Start parameters: the cell has none.
        param = ua.PackMLDescriptorDataType(ID=1, Name="speed", Value=1.0)  # type: ignore[attr-defined]
        await execute.call_method(await sp(*ES, "Unhold"))
        await settle(ctl)
        with pytest.raises(ua.uaerrors.BadNotSupported):
            await execute.call_method(await sp(*ES, "Start"), ua.Variant([param], X))
        await (await sp(*SM)).call_method(await sp(*SM, "Abort"))
        await settle(ctl)
        assert ctl.packml.state is State.ABORTED
        assert await current(sp, SM) == ("Aborted", sp.state(62), 9)
        assert (await current(sp, MS))[0] is None
        await eventually(lambda: handler.events[-1].Transition.Text == "AbortingToAborted")
        assert "ClearedToAborting" in [e.Transition.Text for e in handler.events]


async def test_set_unit_mode_and_machine_speed_accepted_or_refused_with_the_code(tmp_path):
    _, ctl = controller()
    async with serving(ctl, tmp_path, Clock()) as server:
        async with client(server.url) as anonymous:
            sp = await spec_of(anonymous)
            with pytest.raises(ua.uaerrors.BadUserAccessDenied):
                await (await sp()).call_method(
                    await sp("SetUnitMode"), ua.Variant(1, ua.VariantType.Int32)
                )
        async with client(server.url, "op") as c:
            sp = await spec_of(c)
            obj = await sp()

            async def call(method: str, *args: Any) -> Any:
                return await obj.call_method(await sp(method), *args)

            i32 = ua.VariantType.Int32
            assert (
                await call("SetUnitMode", ua.Variant(1, i32)) is None
            )  # Produce: the mode it is in
            with pytest.raises(ua.uaerrors.BadNotSupported):
                await call("SetUnitMode", ua.Variant(2, i32))  # Maintenance
            with pytest.raises(ua.uaerrors.BadOutOfRange):
                await call("SetUnitMode", ua.Variant(7, i32))
            with pytest.raises(ua.uaerrors.BadTypeMismatch):
                await call("SetUnitMode", ua.Variant("Produce", ua.VariantType.String))
            with pytest.raises(ua.uaerrors.BadArgumentsMissing):
                await call("SetUnitMode")
            fl = ua.VariantType.Float
            with pytest.raises(ua.uaerrors.BadNotSupported):
                await call("SetMachSpeed", ua.Variant(60.0, fl))
            with pytest.raises(ua.uaerrors.BadOutOfRange):
                await call("SetMachSpeed", ua.Variant(math.nan, fl))
            with pytest.raises(ua.uaerrors.BadTooManyArguments):
                await call("SetMachSpeed", ua.Variant(1.0, fl), ua.Variant(2.0, fl))
            with pytest.raises(ua.uaerrors.BadNotSupported):
                await call("SetParameter", ua.Variant([], X))
            with pytest.raises(ua.uaerrors.BadNotSupported):
                await call("SetProduct", ua.Variant([], X))
            assert await (await sp("Status", "UnitModeCurrent")).read_value() == 1
        await settle(ctl)
        assert ctl.packml.state is State.STOPPED
    actions = [e["action"] for e in AuditLog.in_data_dir(tmp_path).read()]
    assert "mach_speed_refused" in actions and "unit_mode_refused" in actions


async def test_admin_times_counts_and_the_recipe_in_status(tmp_path):
    clock = Clock()
    plc = FakePlc()
    ctl = CellController(
        plc,
        ScriptedInspector(Verdict.NOK),
        CellStatus(),
        ManualClock(),
        CellSettings(scan_period_s=0.01),
        auto_start=True,
        recipe_info=lambda rid: ("emblem-demo", 3),  # the recipe book's name and version
    )
    async with serving(ctl, tmp_path, clock) as server, client(server.url) as c:
        sp = await spec_of(c)
        await settle(ctl)
        clock.t += 7.0  # seven seconds in Stopped
        ctl.request(Command.RESET)
        await settle(ctl)
        assert ctl.packml.state is State.EXECUTE
        clock.t += 3.0
        await run_part(plc, ctl, serial=5)
        await settle(ctl)
        cumulative = await (await sp("Admin", "StateCumulativeTime")).read_value()
        assert cumulative[1][int(State.STOPPED)] == 7  # [mode Produce][state Stopped]
        assert cumulative[1][int(State.EXECUTE)] == 3
        assert all(v == 0 for row in (cumulative[0], cumulative[2], cumulative[3]) for v in row)
        current_ = await (await sp("Admin", "StateCurrentTime")).read_value()
        assert current_[1][int(State.EXECUTE)] == 3 and sum(map(sum, current_)) == 3
        assert await (await sp("Admin", "AccTimeSinceReset")).read_value() == 10
        assert (await (await sp("Admin", "ModeCurrentTime")).read_value())[1] == 10
        [processed] = await (await sp("Admin", "ProdProcessedCount")).read_value()
        assert (processed.Count, processed.Unit.DisplayName.Text) == (1, "pcs")
        [consumed] = await (await sp("Admin", "ProdConsumedCount")).read_value()
        assert consumed.Count == 1
        defective = await (await sp("Admin", "ProdDefectiveCount")).read_value()
        assert sum(d.Count for d in defective) == 1
        [product] = await (await sp("Status", "Product")).read_value()
        assert product.ProductID == 1
        cell = c.get_node
        assert await cell(ua.NodeId("PackML.Status.RecipeId", sp.cidx)).read_value() == 1
        assert (
            await cell(ua.NodeId("PackML.Status.RecipeName", sp.cidx)).read_value() == "emblem-demo"
        )
        assert await cell(ua.NodeId("PackML.Status.RecipeVersion", sp.cidx)).read_value() == "3"
        # The door: Admin.StopReason and Admin.Alarm carry it as PackMLAlarmDataType.
        plc.set(door_closed=False)
        await settle(ctl)
        stop = await (await sp("Admin", "StopReason")).read_value()
        assert (stop.ID, stop.Trigger) == (int(AlarmCode.DOOR_OPEN), True)
        assert [a.ID for a in await (await sp("Admin", "Alarm")).read_value()] == [stop.ID]


async def test_an_alarm_as_a_condition_comment_acknowledge_confirm_and_shelve(tmp_path):
    clock = Clock()
    plc, ctl = controller(auto_start=True)
    async with serving(ctl, tmp_path, clock) as server, client(server.url, "op") as c:
        cidx = await c.get_namespace_index(NAMESPACE)
        cond = c.get_node(ua.NodeId("PackML.Alarms.DOOR_OPEN", cidx))
        assert await cond.read_type_definition() == ua.NodeId(O.AlarmConditionType)
        handler, on_server = Handler(), Handler()
        sub = await c.create_subscription(20, handler)
        alarm_type = c.get_node(ua.NodeId(O.AlarmConditionType))
        await sub.subscribe_events(c.get_node(ua.NodeId("PackML", cidx)), alarm_type)
        sub2 = await c.create_subscription(20, on_server)
        await sub2.subscribe_events(c.nodes.server, alarm_type)  # a SCADA's alarm list
        ctl.request(Command.RESET)
        await settle(ctl)
        plc.set(door_closed=False)
        await settle(ctl)
        await eventually(lambda: [e for e in on_server.events if e.ConditionName == "DOOR_OPEN"])
        await eventually(lambda: [e for e in handler.events if e.ConditionName == "DOOR_OPEN"])

        async def child(*path: str) -> Any:
            return await (await cond.get_child([f"0:{p}" for p in path])).read_value()

        assert await child("ActiveState", "Id") is True
        assert await child("AckedState", "Id") is False
        assert await child("ConfirmedState", "Id") is False
        assert await child("Retain") is True
        event_id = handler.events[-1].EventId
        assert await child("EventId") == event_id

        def text(s: str) -> ua.Variant:
            return ua.Variant(ua.LocalizedText(s), ua.VariantType.LocalizedText)

        eid = ua.Variant(event_id, ua.VariantType.ByteString)
        # AddComment, through the condition's own method node.
        await cond.call_method(await cond.get_child("0:AddComment"), eid, text("door opened by QA"))
        await eventually(lambda: handler.events[-1].Comment.Text == "door opened by QA")
        assert (await child("Comment")).Text == "door opened by QA"
        assert await child("ClientUserId") == "op"
        # Confirm needs the acknowledgement first; then the type's Confirm method (i=9113).
        confirm = ua.NodeId(O.AcknowledgeableConditionType_Confirm)
        with pytest.raises(ua.uaerrors.BadInvalidState):
            await cond.call_method(confirm, eid, text("x"))
        await cond.call_method(
            ua.NodeId(O.AcknowledgeableConditionType_Acknowledge), eid, text("ok")
        )
        assert [a.acknowledged for a in ctl.status.snapshot().alarms] == [True]
        await eventually(lambda: getattr(handler.events[-1], "AckedState/Id") is True)
        await cond.call_method(confirm, eid, text("checked"))
        await eventually(lambda: getattr(handler.events[-1], "ConfirmedState/Id") is True)
        assert await child("ConfirmedState", "Id") is True
        with pytest.raises(ua.uaerrors.BadConditionBranchAlreadyConfirmed):
            await cond.call_method(confirm, eid, text("again"))
        # Shelving: one-shot until the alarm clears, timed until its time runs out.
        shelving = await cond.get_child("0:ShelvingState")
        unshelve = ua.NodeId(O.ShelvedStateMachineType_Unshelve)
        with pytest.raises(ua.uaerrors.BadConditionNotShelved):
            await shelving.call_method(unshelve)
        await shelving.call_method(ua.NodeId(O.ShelvedStateMachineType_OneShotShelve))
        assert (await child("ShelvingState", "CurrentState")).Text == "OneShotShelved"
        assert await child("SuppressedOrShelved") is True
        await eventually(lambda: handler.events[-1].SuppressedOrShelved is True)
        with pytest.raises(ua.uaerrors.BadConditionAlreadyShelved):
            await shelving.call_method(ua.NodeId(O.ShelvedStateMachineType_OneShotShelve))
        await shelving.call_method(unshelve)
        timed = await shelving.get_child("0:TimedShelve")
        with pytest.raises(ua.uaerrors.BadShelvingTimeOutOfRange):
            await shelving.call_method(timed, ua.Variant(0.0, ua.VariantType.Double))
        await shelving.call_method(timed, ua.Variant(60_000.0, ua.VariantType.Double))
        assert (await child("ShelvingState", "CurrentState")).Text == "TimedShelved"
        assert 0 < await child("ShelvingState", "UnshelveTime") <= 60_000.0
        await eventually(lambda: handler.events[-1].SuppressedOrShelved is True)
        clock.t += 30.0  # the face's once-a-second tick counts UnshelveTime down...
        remaining = await cond.get_child(["0:ShelvingState", "0:UnshelveTime"])

        async def counted_down() -> None:
            while await remaining.read_value() > 30_000.0:  # noqa: ASYNC110 - the server's tick
                await asyncio.sleep(0.05)

        await asyncio.wait_for(counted_down(), 5.0)
        clock.t += 31.0  # ...and ends the shelve
        await eventually(lambda: handler.events[-1].SuppressedOrShelved is False, 5.0)
        assert (await child("ShelvingState", "CurrentState")).Text == "Unshelved"
        # The door closes and a reset clears it: no longer retained (acked and confirmed).
        plc.set(door_closed=True)
        await settle(ctl)
        for command in (Command.STOP, Command.RESET):
            ctl.request(command)
            await settle(ctl)
        assert ctl.status.snapshot().alarms == ()
        await eventually(lambda: getattr(handler.events[-1], "ActiveState/Id") is False)
        assert handler.events[-1].Retain is False
        with pytest.raises(ua.uaerrors.BadNotSupported):
            await cond.call_method(ua.NodeId(O.ConditionType_Disable))
    actions = [e["action"] for e in AuditLog.in_data_dir(tmp_path).read()]
    assert {"comment", "acknowledge", "confirm", "shelve"} <= set(actions)


async def test_malformed_condition_and_model_calls_change_nothing(tmp_path):
    plc, ctl = controller(auto_start=True)
    async with serving(ctl, tmp_path, Clock()) as server, client(server.url, "op") as c:
        sp = await spec_of(c)
        cidx = sp.cidx
        cond = c.get_node(ua.NodeId("PackML.Alarms.ESTOP", cidx))
        confirm = ua.NodeId(O.AcknowledgeableConditionType_Confirm)
        with pytest.raises(ua.uaerrors.BadArgumentsMissing):
            await cond.call_method(confirm)
        with pytest.raises(ua.uaerrors.BadEventIdUnknown):
            await cond.call_method(
                confirm, ua.Variant(b"nope", ua.VariantType.ByteString), ua.LocalizedText("x")
            )
        with pytest.raises(ua.uaerrors.BadNodeIdInvalid):  # shelving something not a condition
            await (await sp()).call_method(ua.NodeId(O.ShelvedStateMachineType_OneShotShelve))
        shelving = await cond.get_child("0:ShelvingState")
        with pytest.raises(ua.uaerrors.BadTypeMismatch):
            await shelving.call_method(
                ua.NodeId(O.ShelvedStateMachineType_TimedShelve),
                ua.Variant("1h", ua.VariantType.String),
            )
        with pytest.raises(ua.uaerrors.BadShelvingTimeOutOfRange):
            await shelving.call_method(
                ua.NodeId(O.ShelvedStateMachineType_TimedShelve),
                ua.Variant(math.inf, ua.VariantType.Double),
            )
        with pytest.raises(ua.uaerrors.BadTooManyArguments):
            await (await sp(*MS)).call_method(
                await sp(*MS, "Reset"), ua.Variant(1, ua.VariantType.Int32)
            )
        with pytest.raises(ua.uaerrors.BadUserAccessDenied):
            await (await sp("Status", "UnitModeCurrent")).write_value(
                ua.Variant(3, ua.VariantType.Int32)
            )
        await settle(ctl)
        assert ctl.packml.state is State.STOPPED
        assert await (await sp("Status", "UnitModeCurrent")).read_value() == 1
        assert (await (await cond.get_child("0:ShelvingState")).get_child("0:CurrentState")).nodeid
        # ...and the face still serves.
        await (await sp(*MS)).call_method(await sp(*MS, "Reset"))
        await settle(ctl)
        assert ctl.packml.state is State.EXECUTE
        assert plc.outputs.cell_ready


async def test_a_cleared_unacknowledged_alarm_stays_a_condition_until_acknowledged(tmp_path):
    """ISA-18.2 as the HMI keeps it: an alarm a reset cleared before anyone acknowledged it is
    inactive, unacknowledged and retained; acknowledging it over OPC UA (through the
    controller's one path) closes it for every face, and an acknowledgement on another face
    shows who made it."""
    plc, ctl = controller(auto_start=True)
    async with serving(ctl, tmp_path, Clock()) as server, client(server.url, "op") as c:
        cidx = await c.get_namespace_index(NAMESPACE)
        handler = Handler()
        sub = await c.create_subscription(20, handler)
        await sub.subscribe_events(
            c.get_node(ua.NodeId("PackML", cidx)), c.get_node(ua.NodeId(O.AlarmConditionType))
        )
        ctl.request(Command.RESET)
        await settle(ctl)
        plc.set(door_closed=False)
        await settle(ctl)
        plc.set(door_closed=True)
        for command in (Command.STOP, Command.RESET):
            ctl.request(command)
            await settle(ctl)
        [left] = ctl.status.snapshot().cleared_unacked
        assert left.code is AlarmCode.DOOR_OPEN
        door = [e for e in handler.events if e.ConditionName == "DOOR_OPEN"]
        await eventually(lambda: getattr(handler.events[-1], "ActiveState/Id") is False)
        last = handler.events[-1]
        assert (getattr(last, "AckedState/Id"), last.Retain) == (False, True)
        cond = c.get_node(ua.NodeId("PackML.Alarms.DOOR_OPEN", cidx))
        await cond.call_method(
            ua.NodeId(O.AcknowledgeableConditionType_Acknowledge),
            ua.Variant(last.EventId, ua.VariantType.ByteString),
            ua.LocalizedText("seen late"),
        )
        assert ctl.status.snapshot().cleared_unacked == ()
        [entry] = [a for a in ctl.status.alarm_history() if a.code is AlarmCode.DOOR_OPEN]
        assert entry.acknowledged_by == "opcua:op"
        await eventually(lambda: getattr(handler.events[-1], "AckedState/Id") is True)
        assert handler.events[-1].ClientUserId == "op"
        assert door  # it was raised as a condition first
        # Admin.AlarmHistory: the journal's occurrence, cleared and acknowledged.
        history_node = c.get_node(ua.NodeId("PackML.Admin.AlarmHistory", cidx))

        async def in_history() -> Any:
            while True:
                records = await history_node.read_value()
                found = [r for r in records if int(AlarmCode.DOOR_OPEN) == r.ID]
                if found and found[0].AckDateTime.year > 1601:
                    return found[0]
                await asyncio.sleep(0.05)

        record = await asyncio.wait_for(in_history(), 5.0)
        assert record.Trigger is False
        # Acknowledged in another face: the condition says by whom.
        plc.set(estop_ok=False)
        await settle(ctl)
        await eventually(lambda: handler.events[-1].ConditionName == "ESTOP")
        ctl.acknowledge([AlarmCode.ESTOP], "hmi:alice")
        await eventually(lambda: getattr(handler.events[-1], "AckedState/Id") is True)
        assert handler.events[-1].ClientUserId == "hmi:alice"
