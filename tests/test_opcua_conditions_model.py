"""The cell's alarms as Part 9 conditions in the OPC 30050 model, in process: AddComment,
Acknowledge, Confirm and shelving on a condition, malformed calls that change nothing, and a
cleared-unacknowledged alarm that stays a condition until acknowledged (the model's browse paths,
state machines and Admin figures: tests/test_opcua_model.py)."""

from __future__ import annotations

import asyncio
import math
from typing import Any

import pytest
from asyncua import ua
from test_opcua_model import MS, Clock, O, serving, spec_of
from test_opcua_server import Handler, client, controller, eventually, settle

from cell.hmi.audit import AuditLog
from cell.opcua import NAMESPACE
from cell.packml import Command, State
from cell.status import AlarmCode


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
