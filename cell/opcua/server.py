"""The cell's OPC UA server: the PackML object (OPC 30050, as far as the cell needs it) on the
controller's public interface (docs/opcua.md).

It reads the status store (:class:`cell.status.CellStatus`: its snapshots, its subscription and
its part history), sends PackML commands through the controller's queue
(:meth:`cell.controller.CellController.request`), acknowledges alarms through the store's
:meth:`~cell.status.CellStatus.acknowledge` (as the HMI and ``cell ctl acknowledge`` do) and
asks :mod:`cell.packml` which commands a state allows. It holds no state of its own beyond what
it last published.

The store's subscriber runs inside the controller's scan, so it only keeps the snapshot and
wakes a task that publishes it; a burst of changes within one wake is published as its last
snapshot (part results are not: each part in the history gets its event).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, cast

from asyncua import Node, Server, ua
from asyncua.server.event_generator import EventGenerator

from cell.controller import CellController
from cell.hmi.alarms import priority_of
from cell.hmi.view import production
from cell.opcua import auth
from cell.opcua.certs import ClientTrust, ensure_certificate
from cell.opcua.conditions import SEVERITY, Condition, condition_event, follow_alarms
from cell.opcua.packml_model import (
    COMMANDS,
    UNIT_MODE_PRODUCTION,
    commands_in,
    state_name,
    transitions_from,
)
from cell.packml import Command, State
from cell.status import AlarmCode, PartResult, StatusSnapshot

log = logging.getLogger(__name__)

NAMESPACE = "urn:inspection-cell:packml"
PATH = "/inspection-cell/"

V = ua.VariantType


def _bad(code: int) -> ua.StatusCode:
    return ua.StatusCode(ua.UInt32(code))


class OpcUaServer:
    """Serve ``controller`` on ``opc.tcp://HOST:PORT/inspection-cell/`` (port 0: a free one).

    ``authenticator`` and ``rights`` decide who may call methods (none: nobody may);
    ``cert_dir`` holds the server's certificate for the secure endpoint (None: no secure
    endpoint, only the open one); ``audit`` records logins, commands and acknowledgements.
    """

    def __init__(
        self,
        controller: CellController,
        host: str = "127.0.0.1",
        port: int = 0,
        *,
        cell_name: str = "cell",
        authenticator: auth.Authenticator | None = None,
        rights: auth.Rights | None = None,
        cert_dir: Path | None = None,
        audit: auth.Audit | None = None,
    ) -> None:
        self.controller = controller
        self.status = controller.status
        self._host, self._port = host, port
        self._cell_name = cell_name
        self._authenticate = authenticator
        self._rights = rights or auth.fixed_rights({})
        self._cert_dir = cert_dir
        self._audit = audit
        self._server = Server(user_manager=auth.CellUserManager(authenticator, audit))  # type: ignore[arg-type]
        self._vars: dict[str, tuple[Node, V]] = {}
        self._published: dict[str, Any] = {}
        self._conditions: dict[AlarmCode, Condition] = {}
        self._by_node: dict[ua.NodeId, Condition] = {}
        self._latest: StatusSnapshot | None = None
        self._wake = asyncio.Event()
        self._task: asyncio.Task[None] | None = None
        self._unsubscribe: Any = None
        self._results_seen = 0
        self._result_events: EventGenerator | None = None
        self._refresh_marks: list[EventGenerator] = []
        self._links_node: Node | None = None
        self.url = ""
        self.idx = 0

    @classmethod
    def for_cell(
        cls, controller: CellController, data_dir: Path, cell_name: str, host: str, port: int
    ) -> OpcUaServer:
        """The face ``cell run --opcua`` serves: the HMI's users and roles in the data folder,
        its audit log (``DATA/audit.log``, entries with ``"via": "opcua"``), the certificate in
        ``DATA/opcua/``."""
        from cell.hmi.audit import AuditLog

        authenticate, rights = auth.hmi_authenticator(data_dir)
        return cls(
            controller,
            host,
            port,
            cell_name=cell_name,
            authenticator=authenticate,
            rights=rights,
            cert_dir=Path(data_dir) / "opcua",
            audit=AuditLog.in_data_dir(data_dir),
        )

    # ------------------------------------------------------------------ life
    async def start(self) -> None:
        s = self._server
        await s.init()
        app_uri = f"urn:inspection-cell:{self._cell_name}"
        await s.set_application_uri(app_uri)
        s.set_server_name(f"{self._cell_name} (inspection cell)")
        s.set_endpoint(f"opc.tcp://{self._host}:{self._port}{PATH}")
        policies = [ua.SecurityPolicyType.NoSecurity]
        if self._cert_dir is not None:
            cert, key = await ensure_certificate(self._cert_dir, app_uri, self._cell_name)
            await s.load_certificate(str(cert))
            await s.load_private_key(str(key))
            policies.append(ua.SecurityPolicyType.Basic256Sha256_SignAndEncrypt)
            s.set_certificate_validator(ClientTrust(self._cert_dir))
        s.set_security_policy(policies, permission_ruleset=auth.CellRuleset())
        s.set_identity_tokens([ua.AnonymousIdentityToken, ua.UserNameIdentityToken])
        self.idx = await s.register_namespace(NAMESPACE)
        await self._build()
        await s.start()
        self._fix_endpoint_urls()
        self._latest = self.status.snapshot()
        await self._publish(self._latest)
        self._unsubscribe = self.status.subscribe(self._on_status)
        self._task = asyncio.create_task(self._pump(), name="opcua-publish")

    async def close(self) -> None:
        if self._unsubscribe is not None:
            with contextlib.suppress(ValueError):
                self._unsubscribe()
            self._unsubscribe = None
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None
        await self._server.stop()

    async def __aenter__(self) -> OpcUaServer:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    def _fix_endpoint_urls(self) -> None:
        """Port 0 binds a free port after the endpoints were described: name the real one."""
        bserver = self._server.bserver
        assert bserver is not None
        self.url = f"opc.tcp://{self._host}:{bserver.port}{PATH}"
        self._server.set_endpoint(self.url)
        for edp in self._server.iserver.endpoints:
            edp.EndpointUrl = self.url
            edp.Server.DiscoveryUrls = [self.url]

    # ------------------------------------------------------------------ address space
    def nid(self, path: str) -> ua.NodeId:
        return ua.NodeId(ua.String(path), ua.Int16(self.idx))

    async def _var(self, parent: Node, path: str, value: Any, vt: V) -> Node:
        name = path.rsplit(".", 1)[-1]
        node = await parent.add_variable(
            self.nid(path), ua.QualifiedName(name, self.idx), ua.Variant(value, vt)
        )
        self._vars[path] = (node, vt)
        self._published[path] = value
        return node

    async def _build(self) -> None:
        s, idx = self._server, self.idx
        packml = await s.nodes.objects.add_object(
            self.nid("PackML"), ua.QualifiedName("PackML", idx)
        )
        self.packml_node = packml
        status = await packml.add_object(self.nid("PackML.Status"), ua.QualifiedName("Status", idx))
        for path, value, vt in (
            ("PackML.Status.StateCurrent", 0, V.Int32),
            ("PackML.Status.StateCurrentName", "", V.String),
            ("PackML.Status.UnitModeCurrent", UNIT_MODE_PRODUCTION, V.Int32),
            ("PackML.Status.UnitModeCurrentName", "Production", V.String),
            ("PackML.Status.MachSpeed", 0.0, V.Float),
            ("PackML.Status.CurMachSpeed", 0.0, V.Float),
            ("PackML.Status.RecipeId", 0, V.Int32),
            ("PackML.Status.RecipeVersion", "", V.String),
            ("PackML.Status.CyclePhase", "", V.String),
            ("PackML.Status.AlarmActive", False, V.Boolean),
            ("PackML.Status.StopReason", 0, V.Int32),
            ("PackML.Status.LinksDown", [], V.String),
        ):
            await self._var(status, path, value, vt)
        self._links_node = await status.add_object(
            self.nid("PackML.Status.Links"), ua.QualifiedName("Links", idx)
        )
        admin = await packml.add_object(self.nid("PackML.Admin"), ua.QualifiedName("Admin", idx))
        for path, value, vt in (
            ("PackML.Admin.ProdProcessedCount", 0, V.Int32),
            ("PackML.Admin.ProdDefectiveCount", 0, V.Int32),
            ("PackML.Admin.ProdGoodCount", 0, V.Int32),
            ("PackML.Admin.ProdNokCount", 0, V.Int32),
            ("PackML.Admin.ProdIncompleteCount", 0, V.Int32),
            ("PackML.Admin.PartsPerHour", 0.0, V.Double),
            ("PackML.Admin.CycleTimeLast", 0.0, V.Double),
            ("PackML.Admin.CycleTimeMean", 0.0, V.Double),
            ("PackML.Admin.CycleTimeP95", 0.0, V.Double),
        ):
            await self._var(admin, path, value, vt)
        await self._var(
            packml,
            "PackML.AvailableStates",
            [state_name(st) for st in State if st is not State.UNDEFINED],
            V.String,
        )
        await self._var(packml, "PackML.AvailableTransitions", [], V.String)
        await self._var(packml, "PackML.AvailableCommands", [], V.String)
        last = await packml.add_object(
            self.nid("PackML.LastResult"), ua.QualifiedName("LastResult", idx)
        )
        for path, value, vt in (
            ("PackML.LastResult.Serial", 0, V.Int64),
            ("PackML.LastResult.Verdict", "", V.String),
            ("PackML.LastResult.DefectCount", 0, V.Int32),
            ("PackML.LastResult.Reason", "", V.String),
            ("PackML.LastResult.RecipeId", 0, V.Int32),
            ("PackML.LastResult.CycleTime", 0.0, V.Double),
        ):
            await self._var(last, path, value, vt)
        for name, command in COMMANDS.items():
            await packml.add_method(
                self.nid(f"PackML.{name}"),
                ua.QualifiedName(name, idx),
                self._command_method(command),
                [],
                [],
            )
        # One event per part.
        etype = await s.create_custom_event_type(
            idx,
            "PartResultEventType",
            ua.ObjectIds.BaseEventType,
            [
                ("Serial", V.Int64),
                ("Verdict", V.String),
                ("DefectCount", V.Int32),
                ("Reason", V.String),
                ("RecipeId", V.Int32),
                ("CycleTime", V.Double),
            ],
        )
        self.part_event_type = etype
        self._result_events = await s.get_event_generator(etype, packml.nodeid)
        # Alarms: one condition per alarm code, events of AlarmConditionType from PackML.
        alarms = await packml.add_folder(self.nid("PackML.Alarms"), ua.QualifiedName("Alarms", idx))
        first = True
        for code in AlarmCode:
            path = f"PackML.Alarms.{code.name}"
            node = await alarms.add_object(self.nid(path), ua.QualifiedName(code.name, idx))
            await self._var(node, f"{path}.Code", int(code), V.Int32)
            await self._var(node, f"{path}.Active", False, V.Boolean)
            await self._var(node, f"{path}.Acked", True, V.Boolean)
            await self._var(node, f"{path}.Text", "", V.String)
            gen = EventGenerator(s.iserver.isession)
            await gen.init(ua.ObjectIds.AlarmConditionType, packml, add_generates_event=first)
            first = False
            ev = gen.event
            ev.NodeId = node.nodeid  # the ConditionId
            ev.SourceNode = packml.nodeid
            ev.SourceName = "PackML"
            ev.ConditionName = code.name
            ev.Severity = SEVERITY[priority_of(code)]
            ev.EnabledState = ua.LocalizedText("Enabled")
            setattr(ev, "EnabledState/Id", True)
            cond = Condition(code, node, gen, acked=True)
            self._conditions[code] = cond
            self._by_node[node.nodeid] = cond
        s.link_method(s.get_node(ua.ObjectIds.AcknowledgeableConditionType_Acknowledge), self._ack)
        for mark_type in (ua.ObjectIds.RefreshStartEventType, ua.ObjectIds.RefreshEndEventType):
            mark = EventGenerator(s.iserver.isession)
            await mark.init(mark_type, ua.ObjectIds.Server, add_generates_event=False)
            self._refresh_marks.append(mark)
        for method in (
            ua.ObjectIds.ConditionType_ConditionRefresh,
            ua.ObjectIds.ConditionType_ConditionRefresh2,
        ):
            s.link_method(s.get_node(method), self._refresh)

    # ------------------------------------------------------------------ methods
    def _refusal(self, right: str) -> ua.StatusCode | None:
        user = auth.current_user()
        if not isinstance(user, auth.CellUser):
            return _bad(ua.StatusCodes.BadUserAccessDenied)
        if right not in self._rights(user.cell_role):
            return _bad(ua.StatusCodes.BadUserAccessDenied)
        return None

    def _command_method(self, command: Command) -> Any:
        async def call(parent: ua.NodeId, *args: ua.Variant) -> ua.StatusCode | list[ua.Variant]:
            if args:
                return _bad(ua.StatusCodes.BadTooManyArguments)
            refused = self._refusal(auth.COMMAND)
            if refused is not None:
                return refused
            state = self.controller.packml.state
            name = command.name.lower()
            if not self.controller.packml.accepts(command):
                log.info("OPC UA %s refused in %s", command.name, state.name)
                self._record("command_refused", command=name, state=state.name)
                return _bad(ua.StatusCodes.BadInvalidState)
            user = auth.current_user()
            self.controller.request(command, f"OPC UA {getattr(user, 'name', '?')}")
            self._record("command", command=name, state=state.name)
            return []

        return call

    async def _ack(self, parent: ua.NodeId, *args: ua.Variant) -> ua.StatusCode | list[ua.Variant]:
        if len(args) < 2:
            return _bad(ua.StatusCodes.BadArgumentsMissing)
        if len(args) > 2:
            return _bad(ua.StatusCodes.BadTooManyArguments)
        refused = self._refusal(auth.ACKNOWLEDGE)
        if refused is not None:
            return refused
        cond = self._by_node.get(parent)
        if cond is None:
            return _bad(ua.StatusCodes.BadNodeIdInvalid)
        event_id, comment = args[0].Value, args[1].Value
        if not isinstance(event_id, bytes) or event_id not in cond.event_ids:
            return _bad(ua.StatusCodes.BadEventIdUnknown)
        if not self.status.has_alarm(cond.code):
            return _bad(ua.StatusCodes.BadEventIdUnknown)
        if cond.acked:
            return _bad(ua.StatusCodes.BadConditionBranchAlreadyAcked)
        user = auth.current_user()
        ev = cond.events.event
        ev.Comment = comment if isinstance(comment, ua.LocalizedText) else ua.LocalizedText("")
        ev.ClientUserId = getattr(user, "name", None) or ""
        self.status.acknowledge([cond.code])
        self._record("acknowledge", alarm=cond.code.name, code=int(cond.code))
        return []

    def _record(self, action: str, **fields: Any) -> None:
        user = auth.current_user()
        if self._audit is None or not isinstance(user, auth.CellUser):
            return
        try:
            self._audit.write(user.name or "", user.cell_role, action, via="opcua", **fields)
        except OSError as exc:  # the command stands; the log says why it is not in the trail
            log.error("OPC UA audit: %s", exc)

    async def _refresh(
        self, parent: ua.NodeId, *args: ua.Variant
    ) -> ua.StatusCode | list[ua.Variant]:
        """ConditionRefresh(SubscriptionId) and ConditionRefresh2(SubscriptionId,
        MonitoredItemId): RefreshStart, every retained condition's state as a fresh event (its
        EventId acknowledges it), RefreshEnd, to that subscription only."""
        if not args:
            return _bad(ua.StatusCodes.BadArgumentsMissing)
        if len(args) > 2:
            return _bad(ua.StatusCodes.BadTooManyArguments)
        sid = args[0].Value
        subscriptions = self._server.iserver.subscription_service.subscriptions
        if isinstance(sid, bool) or not isinstance(sid, int) or sid not in subscriptions:
            return _bad(ua.StatusCodes.BadSubscriptionIdInvalid)
        start, end = self._refresh_marks
        await start.trigger(subscription_id=sid)
        for cond in self._conditions.values():
            if cond.active:
                await condition_event(cond, cond.events.event.Message.Text or "", sid)
        await end.trigger(subscription_id=sid)
        return []

    # ------------------------------------------------------------------ publishing
    def _on_status(self, snap: StatusSnapshot) -> None:
        self._latest = snap
        self._wake.set()

    async def _pump(self) -> None:
        while True:
            await self._wake.wait()
            self._wake.clear()
            snap = self._latest
            if snap is None:
                continue
            try:
                await self._publish(snap)
            except Exception:  # never let one bad publish end the face
                log.exception("OPC UA publish failed")

    async def _set(self, path: str, value: Any) -> None:
        if self._published.get(path) == value:
            return
        node, vt = self._vars[path]
        now = datetime.now(UTC)
        await self._server.write_attribute_value(
            node.nodeid, ua.DataValue(ua.Variant(value, vt), SourceTimestamp=cast(ua.DateTime, now))
        )
        self._published[path] = value

    async def _publish(self, snap: StatusSnapshot) -> None:
        st = snap.state
        await self._set("PackML.Status.StateCurrent", int(st))
        await self._set("PackML.Status.StateCurrentName", state_name(st))
        await self._set("PackML.AvailableTransitions", transitions_from(st))
        await self._set("PackML.AvailableCommands", commands_in(st))
        await self._set("PackML.Status.CyclePhase", snap.cycle_phase)
        await self._set("PackML.Status.AlarmActive", snap.alarm_active)
        top = snap.top_alarm
        await self._set("PackML.Status.StopReason", 0 if top is None else int(top.code))
        history = self.status.history
        figures = production(snap.counters, history)
        await self._set("PackML.Admin.ProdProcessedCount", figures["processed"])
        await self._set("PackML.Admin.ProdDefectiveCount", figures["defective"])
        await self._set("PackML.Admin.ProdGoodCount", figures["good"])
        await self._set("PackML.Admin.ProdNokCount", figures["nok"])
        await self._set("PackML.Admin.ProdIncompleteCount", figures["incomplete"])
        per_hour = float(figures["parts_per_hour"] or 0.0)
        await self._set("PackML.Admin.PartsPerHour", per_hour)
        await self._set("PackML.Status.CurMachSpeed", per_hour / 60.0)
        await self._set("PackML.Status.MachSpeed", per_hour / 60.0)
        for key, path in (
            ("cycle_last_s", "PackML.Admin.CycleTimeLast"),
            ("cycle_mean_s", "PackML.Admin.CycleTimeMean"),
            ("cycle_p95_s", "PackML.Admin.CycleTimeP95"),
        ):
            await self._set(path, float(figures[key] or 0.0))
        last = snap.last_result
        if last is not None:
            await self._set("PackML.Status.RecipeId", int(last.recipe_id))
            version = last.details.get("recipe_version")
            await self._set("PackML.Status.RecipeVersion", "" if version is None else str(version))
            await self._set("PackML.LastResult.Serial", int(last.serial))
            await self._set("PackML.LastResult.Verdict", last.verdict.value)
            await self._set("PackML.LastResult.DefectCount", len(last.defects))
            await self._set("PackML.LastResult.Reason", last.reason)
            await self._set("PackML.LastResult.RecipeId", int(last.recipe_id))
            await self._set("PackML.LastResult.CycleTime", float(last.cycle_s))
        for result in history[self._results_seen :]:
            await self._part_event(result)
        self._results_seen = len(history)
        await self._links(snap.links)
        await follow_alarms(self._conditions, snap, self._set)

    async def _links(self, links: dict[str, bool]) -> None:
        """``Status/Links/<device>``: a Boolean per device the status store has a link report
        for, added when the first report comes; ``Status/LinksDown``: those down."""
        assert self._links_node is not None
        for device, up in sorted(links.items()):
            path = f"PackML.Status.Links.{device}"
            if path not in self._vars:
                await self._var(self._links_node, path, bool(up), V.Boolean)
            await self._set(path, bool(up))
        await self._set("PackML.Status.LinksDown", sorted(d for d, up in links.items() if not up))

    async def _part_event(self, result: PartResult) -> None:
        gen = self._result_events
        assert gen is not None
        ev = gen.event
        ev.Serial = int(result.serial)
        ev.Verdict = result.verdict.value
        ev.DefectCount = len(result.defects)
        ev.Reason = result.reason
        ev.RecipeId = int(result.recipe_id)
        ev.CycleTime = float(result.cycle_s)
        ev.Severity = 100 if result.verdict.value == "OK" else 300
        await gen.trigger(message=f"part {result.serial}: {result.verdict.value} ({result.reason})")
