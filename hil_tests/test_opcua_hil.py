"""The OPC UA face of ``cell run`` as a plant's SCADA sees it: the backbone cell (PLC and screen
twins as their own processes; every part INCOMPLETE, it has no camera or robot) run as a
subprocess with ``--opcua 127.0.0.1:0``, an asyncua client in the test process."""

from __future__ import annotations

import asyncio
import contextlib
import json
import signal
import sys
from collections.abc import AsyncIterator, Callable
from pathlib import Path
from typing import Any

import pytest
from asyncua import Client, Node, ua

from cell.hmi.users import Role, UserStore
from cell.opcua import NAMESPACE
from cell.packml import State
from cell.protocols.jsonlines import request

ROOT = Path(__file__).resolve().parents[1]
CELL = [sys.executable, "-m", "cell"]
PASSWORD = "op-secret-1"
ACK = ua.NodeId(ua.ObjectIds.AcknowledgeableConditionType_Acknowledge)
PACKML = "http://opcfoundation.org/UA/PackML/"
O = ua.ObjectIds  # noqa: E741

pytestmark = pytest.mark.slow


@contextlib.asynccontextmanager
async def cell_run(data: Path, *start: str) -> AsyncIterator[dict[str, Any]]:
    UserStore.in_data_dir(data).add("op", Role.OPERATOR, PASSWORD)
    err_path = data / "cell-run.stderr"
    with err_path.open("w") as err:
        proc = await asyncio.create_subprocess_exec(
            *CELL,
            "run",
            "--config",
            "backbone-cell",
            *start,
            "--operator-port",
            "0",
            "--opcua",
            "127.0.0.1:0",
            "--data",
            str(data),
            stdout=asyncio.subprocess.PIPE,
            stderr=err,
            cwd=ROOT,
        )
    try:
        assert proc.stdout is not None
        line = await asyncio.wait_for(proc.stdout.readline(), 60)
        assert line, f"cell run printed nothing: {err_path.read_text()[-3000:]}"
        yield json.loads(line)
    finally:
        if proc.returncode is None:
            proc.send_signal(signal.SIGTERM)
        try:
            await asyncio.wait_for(proc.wait(), 60)
        except TimeoutError:
            proc.kill()
            await proc.wait()
    assert proc.returncode == 0, err_path.read_text()[-3000:]


class Handler:
    def __init__(self) -> None:
        self.states: list[int] = []
        self.events: list[Any] = []

    def datachange_notification(self, node: Node, val: Any, data: Any) -> None:
        self.states.append(val)

    def event_notification(self, event: Any) -> None:
        self.events.append(event)


async def eventually(predicate: Callable[[], object], timeout_s: float, what: str) -> None:
    async def poll() -> None:
        while not predicate():  # noqa: ASYNC110 - another process's effect, over the wire
            await asyncio.sleep(0.05)

    try:
        await asyncio.wait_for(poll(), timeout_s)
    except TimeoutError:
        pytest.fail(f"timed out after {timeout_s} s waiting for {what}")


async def test_supervise_and_command_cell_run_over_opc_ua(tmp_path):
    async with cell_run(tmp_path / "data", "--start") as first:
        url = first["opcua"]
        assert url.startswith("opc.tcp://127.0.0.1:") and not url.startswith(
            "opc.tcp://127.0.0.1:0/"
        )
        operator, plc_control = first["operator"], first["twins"]["plc"]["control"]
        anonymous = Client(url, timeout=10)
        op = Client(url, timeout=10)
        op.set_user("op")
        op.set_password(PASSWORD)
        async with anonymous, op:
            idx = await anonymous.get_namespace_index(NAMESPACE)

            def n(path: str, c: Client = anonymous) -> Node:
                return c.get_node(ua.NodeId(path, idx))

            names = {(await ch.read_browse_name()).Name for ch in await n("PackML").get_children()}
            assert {"Status", "Admin", "LastResult", "Start", "Stop"} <= names

            parts, alarms = Handler(), Handler()
            sub = await anonymous.create_subscription(50, parts)
            await sub.subscribe_data_change(n("PackML.Status.StateCurrent"))
            etype = await anonymous.nodes.base_event_type.get_child(f"{idx}:PartResultEventType")
            await sub.subscribe_events(n("PackML"), etype)
            alarm_sub = await anonymous.create_subscription(50, alarms)
            await alarm_sub.subscribe_events(
                n("PackML"), anonymous.get_node(ua.NodeId(ua.ObjectIds.AlarmConditionType))
            )

            # Parts run: counters, the last result and one event per part.
            await eventually(lambda: len(parts.events) >= 2, 90, "two part events")
            assert int(State.EXECUTE) in parts.states
            await anonymous.load_data_type_definitions()  # OPC 30050's structures
            [processed] = await n("PackML.Admin.ProdProcessedCount").read_value()
            assert processed.Count >= 2
            assert await n("PackML.Admin.ProdGoodCount").read_value() == 0
            assert await n("PackML.Admin.ProdIncompleteCount").read_value() >= 2
            assert await n("PackML.LastResult.Verdict").read_value() == "INCOMPLETE"
            assert "no camera and robot" in await n("PackML.LastResult.Reason").read_value()
            assert {e.Verdict for e in parts.events} == {"INCOMPLETE"}
            assert len({e.Serial for e in parts.events}) == len(parts.events)

            # Commands: anonymous refused; Stop; Start refused in Stopped; Reset (auto start).
            with pytest.raises(ua.uaerrors.BadUserAccessDenied):
                await n("PackML").call_method(n("PackML.Stop"))
            await n("PackML", op).call_method(n("PackML.Stop", op))
            await eventually(lambda: parts.states[-1] == int(State.STOPPED), 10, "Stopped")
            with pytest.raises(ua.uaerrors.BadInvalidState):
                await n("PackML", op).call_method(n("PackML.Start", op))
            await n("PackML", op).call_method(n("PackML.Reset", op))
            await eventually(lambda: parts.states[-1] == int(State.EXECUTE), 10, "Execute")

            # An alarm from the line: acknowledged over OPC UA, seen in the status store.
            await request(plc_control, "door_open")
            await eventually(
                lambda: any(e.ConditionName == "DOOR_OPEN" for e in alarms.events), 10, "alarm"
            )
            raised = [e for e in alarms.events if e.ConditionName == "DOOR_OPEN"][-1]
            await n("PackML.Alarms.DOOR_OPEN", op).call_method(
                ACK, ua.Variant(raised.EventId, ua.VariantType.ByteString), ua.LocalizedText("ok")
            )
            status = (await request(operator, "status"))["status"]
            door = [a for a in status["alarms"] if a["name"] == "DOOR_OPEN"]
            assert door and door[0]["acknowledged"] is True
            await eventually(
                lambda: getattr(alarms.events[-1], "AckedState/Id") is True, 10, "acked event"
            )
            await request(plc_control, "door_close")
        # The secure endpoint's certificate, made on first start; the commands in the audit log.
        data = tmp_path / "data"
        assert (data / "opcua" / "server-cert.der").is_file()
        assert (data / "opcua" / "server-key.pem").stat().st_mode & 0o077 == 0
        trail = [json.loads(line) for line in (data / "audit.log").read_text().splitlines()]
        assert [e["action"] for e in trail if e["action"] != "login"] == [
            "command",
            "command_refused",
            "command",
            "acknowledge",
        ]


async def test_reset_start_and_stop_a_cell_run_without_auto_start(tmp_path):
    async with cell_run(tmp_path / "data") as first:
        op = Client(first["opcua"], timeout=10)
        op.set_user("op")
        op.set_password(PASSWORD)
        async with op:
            idx = await op.get_namespace_index(NAMESPACE)

            def n(path: str) -> Node:
                return op.get_node(ua.NodeId(path, idx))

            handler = Handler()
            sub = await op.create_subscription(50, handler)
            await sub.subscribe_data_change(n("PackML.Status.StateCurrent"))
            etype = await op.nodes.base_event_type.get_child(f"{idx}:PartResultEventType")
            await sub.subscribe_events(n("PackML"), etype)
            await eventually(lambda: handler.states == [int(State.STOPPED)], 10, "Stopped")
            await n("PackML").call_method(n("PackML.Reset"))
            await eventually(lambda: handler.states[-1] == int(State.IDLE), 10, "Idle")
            await n("PackML").call_method(n("PackML.Start"))
            await eventually(lambda: handler.states[-1] == int(State.EXECUTE), 10, "Execute")
            await eventually(lambda: handler.events, 60, "a part event")
            await n("PackML").call_method(n("PackML.Stop"))
            await eventually(lambda: handler.states[-1] == int(State.STOPPED), 10, "Stopped")
            assert await n("PackML.AvailableCommands").read_value() == ["Reset", "Abort"]


async def test_a_generic_packml_client_by_the_specs_browse_paths(tmp_path):
    """What a PackML client written against OPC 30050 does, knowing nothing of the cell: find
    the object by browse paths, read the Part 16 states, follow the transition events, command
    through the machines' methods, set mode and speed, and work an alarm from the Server
    object's events (comment, acknowledge, confirm, shelve), seen by the operator port too."""
    async with cell_run(tmp_path / "data") as first:
        operator, plc_control = first["operator"], first["twins"]["plc"]["control"]
        c = Client(first["opcua"], timeout=10)
        c.set_user("op")
        c.set_password(PASSWORD)
        async with c:
            await c.load_data_type_definitions()
            p = await c.get_namespace_index(PACKML)
            folder = await c.nodes.objects.get_child(f"{p}:PackMLObjects")
            [obj] = [
                o
                for o in await folder.get_children()
                if await o.read_type_definition() == ua.NodeId(6, p)  # PackMLBaseObjectType
            ]

            async def at(*path: str) -> Node:
                return await obj.get_child(list(path))

            base = f"{p}:BaseStateMachine"
            ms = (base, f"{p}:MachineState")
            es = (*ms, f"{p}:ExecuteState")

            async def state(machine: tuple[str, ...]) -> str | None:
                text = await (await at(*machine, "0:CurrentState")).read_value()
                return None if text is None else text.Text

            assert await state(ms) == "Stopped"
            assert await (await at(*ms, "0:CurrentState", "0:Number")).read_value() == 2
            handler, on_server = Handler(), Handler()
            sub = await c.create_subscription(50, handler)
            await sub.subscribe_events(obj, c.get_node(ua.NodeId(O.TransitionEventType)))
            alarm_sub = await c.create_subscription(50, on_server)
            await alarm_sub.subscribe_events(
                c.nodes.server, c.get_node(ua.NodeId(O.AlarmConditionType))
            )

            await (await at(*ms)).call_method(await at(*ms, f"{p}:Reset"))
            await eventually(lambda: _transitions(handler)[-1:] == ["ResettingToIdle"], 10, "Idle")
            execute = await at(*es)
            await execute.call_method(
                await at(*es, f"{p}:Start"), ua.Variant([], ua.VariantType.ExtensionObject)
            )
            await eventually(lambda: "StartingToExecute" in _transitions(handler), 10, "Execute")
            assert await state(es) == "Execute"
            with pytest.raises(ua.uaerrors.BadInvalidState):
                await (await at(*ms)).call_method(await at(*ms, f"{p}:Reset"))
            await obj.call_method(await at(f"{p}:SetUnitMode"), ua.Variant(1, ua.VariantType.Int32))
            with pytest.raises(ua.uaerrors.BadNotSupported):
                await obj.call_method(
                    await at(f"{p}:SetMachSpeed"), ua.Variant(90.0, ua.VariantType.Float)
                )
            # A malformed call and junk arguments leave it running.
            with pytest.raises(ua.UaStatusCodeError):
                await obj.call_method(await at(f"{p}:SetMachSpeed"), ua.Variant(b"\x00" * 64))
            assert await state(es) == "Execute"

            # The door opens: the alarm reaches the Server object's subscribers.
            await request(plc_control, "door_open")
            await eventually(
                lambda: any(e.ConditionName == "DOOR_OPEN" for e in on_server.events), 10, "alarm"
            )
            raised = [e for e in on_server.events if e.ConditionName == "DOOR_OPEN"][-1]
            cond = c.get_node(raised.NodeId)
            eid = ua.Variant(raised.EventId, ua.VariantType.ByteString)
            await cond.call_method(
                ua.NodeId(O.ConditionType_AddComment), eid, ua.LocalizedText("QA at the door")
            )
            await eventually(
                lambda: on_server.events[-1].Comment.Text == "QA at the door", 10, "comment"
            )
            # Acknowledged from the operator port: the condition shows it.
            await request(operator, "acknowledge")
            await eventually(
                lambda: getattr(on_server.events[-1], "AckedState/Id") is True, 10, "acked"
            )
            await cond.call_method(
                ua.NodeId(O.AcknowledgeableConditionType_Confirm), eid, ua.LocalizedText("ok")
            )
            await eventually(
                lambda: getattr(on_server.events[-1], "ConfirmedState/Id") is True, 10, "confirmed"
            )
            shelving = await cond.get_child("0:ShelvingState")
            await shelving.call_method(ua.NodeId(O.ShelvedStateMachineType_OneShotShelve))
            await eventually(
                lambda: on_server.events[-1].SuppressedOrShelved is True, 10, "shelved"
            )
            assert await state(es) == "Held"
            await request(plc_control, "door_close")
            status = (await request(operator, "status"))["status"]
            assert [a["acknowledged"] for a in status["alarms"] if a["name"] == "DOOR_OPEN"] == [
                True
            ]
        trail = [
            json.loads(line) for line in (tmp_path / "data" / "audit.log").read_text().splitlines()
        ]
        actions = [e["action"] for e in trail]
        assert {"comment", "confirm", "shelve", "mach_speed_refused"} <= set(actions)


def _transitions(handler: Handler) -> list[str]:
    return [e.Transition.Text for e in handler.events]
