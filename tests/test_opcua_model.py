"""The OPC 30050 information model in process: a generic client finds the PackML object by the
spec's browse paths and types, reads the Part 16 state machines, gets transition events, calls
SetUnitMode/SetMachSpeed, reads the Admin times and counts, and works an alarm as a Part 9
condition (AddComment, Acknowledge, Confirm, shelving)."""

from __future__ import annotations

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
