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
import time
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, cast

from asyncua import Node, Server, ua
from asyncua.server.event_generator import EventGenerator

from cell.controller import CellController
from cell.hmi.view import production
from cell.opcua import admin, auth, spec
from cell.opcua.certs import ClientTrust, ensure_certificate
from cell.opcua.conditions import Conditions
from cell.opcua.methods import Methods
from cell.opcua.packml_model import (
    UNIT_MODE_PRODUCTION,
    commands_in,
    state_name,
    transitions_from,
)
from cell.opcua.spec import node_id
from cell.opcua.state_machine import StateMachines
from cell.packml import State
from cell.status import AlarmCode, PartResult, StatusSnapshot

log = logging.getLogger(__name__)

NAMESPACE = "urn:inspection-cell:packml"
PATH = "/inspection-cell/"
TICK_S = 1.0  # the Admin times and timed shelves advance this often without a change

V = ua.VariantType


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
        clock: Callable[[], float] = time.monotonic,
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
        self._methods = Methods(controller, self._refusal, self._record)
        self._conditions = Conditions(
            self._server,
            self.status,
            lambda code, by: controller.acknowledge([code], by),
            self._refusal,
            self._record,
            lambda: getattr(auth.current_user(), "name", None) or "",
            auth.ACKNOWLEDGE,
            clock,
        )
        self._machines: StateMachines | None = None
        self._state_clock = admin.StateClock(self.status.snapshot().state, clock)
        self._states: list[State] = []  # every state since the last publish, in order
        self._history = admin.AlarmHistory()
        self._latest: StatusSnapshot | None = None
        self._wake = asyncio.Event()
        self._task: asyncio.Task[None] | None = None
        self._unsubscribe: Any = None
        self._results_seen = 0
        self._result_events: EventGenerator | None = None
        self._links_node: Node | None = None
        self.url = ""
        self.idx = 0
        self.pidx = 0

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
        return node_id(ua.String(path), ua.Int16(self.idx))

    async def _var(
        self,
        parent: Node,
        path: str,
        value: Any,
        vt: V,
        ns: int | None = None,
        datatype: int | None = None,
        rank: int = -1,
    ) -> Node:
        """A variable at ``path`` (its node id); ``ns``: the browse name's namespace (default
        the cell's); ``datatype``: a PackML structure's numeric id; ``rank``: 1 or 2 for arrays."""
        name = path.rsplit(".", 1)[-1]
        node = await parent.add_variable(
            self.nid(path),
            ua.QualifiedName(name, self.idx if ns is None else ns),
            ua.Variant(value, vt),
            datatype=None if datatype is None else node_id(datatype, self.pidx),
        )
        if rank > 0:
            await node.write_value_rank(ua.ValueRank(rank))
        self._vars[path] = (node, vt)
        self._published[path] = value
        return node

    async def _adopt(self, path: str, value: Any, vt: V) -> None:
        """A variable the spec's type created: publish through it."""
        node = self._server.get_node(self.nid(path))
        self._vars[path] = (node, vt)
        self._published.pop(path, None)
        await self._set(path, value)

    async def _build(self) -> None:
        s, idx = self._server, self.idx
        value: Any  # the loops below publish values of every type
        self.pidx = pidx = await spec.load(s)
        self.model = spec.read_model()
        self._machines = StateMachines(s, self.model, pidx)
        packml = await spec.instantiate_packml(
            s, pidx, self.nid("PackML"), ua.QualifiedName("PackML", idx)
        )
        self.packml_node = packml
        status = s.get_node(self.nid("PackML.Status"))
        admin_node = s.get_node(self.nid("PackML.Admin"))
        # The spec's own variables (PackML namespace browse names).
        # The optional properties: TagID (the cell's name), PackMLVersion (the type's value).
        version = await s.get_node(node_id(221, pidx)).read_value()  # PackMLBaseObjectType's
        for name, value in (("TagID", self._cell_name), ("PackMLVersion", version)):
            await packml.add_property(
                self.nid(f"PackML.{name}"),
                ua.QualifiedName(name, pidx),
                ua.Variant(value, V.String),
            )
        await self._adopt("PackML.Status.UnitModeCurrent", UNIT_MODE_PRODUCTION, V.Int32)
        await self._adopt(
            "PackML.Status.UnitSupportedModes", node_id(spec.MODE_ENUM, pidx), V.NodeId
        )
        for path, value, vt in (
            ("PackML.Status.MachSpeed", 0.0, V.Float),
            ("PackML.Status.CurMachSpeed", 0.0, V.Float),
            ("PackML.Status.EquipmentBlocked", False, V.Boolean),
            ("PackML.Status.EquipmentStarved", False, V.Boolean),
        ):
            await self._adopt(path, value, vt)
        x = V.ExtensionObject
        await self._var(status, "PackML.Status.Product", [], x, pidx, spec.PRODUCT_DT, 1)
        for name, value in self._state_clock.figures().items():
            rank = -1 if isinstance(value, int) else 2 if isinstance(value[0], list) else 1
            await self._var(admin_node, f"PackML.Admin.{name}", value, V.Int32, pidx, rank=rank)
        for name in ("ProdProcessedCount", "ProdDefectiveCount", "ProdConsumedCount"):
            await self._var(admin_node, f"PackML.Admin.{name}", [], x, pidx, spec.COUNT_DT, 1)
        none = admin.alarm_record(None, None)
        await self._var(admin_node, "PackML.Admin.StopReason", none, x, pidx, spec.ALARM_DT)
        await self._var(admin_node, "PackML.Admin.Alarm", [], x, pidx, spec.ALARM_DT, 1)
        await self._var(admin_node, "PackML.Admin.AlarmExtent", len(AlarmCode), V.Int32, pidx)
        await self._var(admin_node, "PackML.Admin.AlarmHistory", [], x, pidx, spec.ALARM_DT, 1)
        extent = admin.HISTORY
        await self._var(admin_node, "PackML.Admin.AlarmHistoryExtent", extent, V.Int32, pidx)
        # The cell's own figures beside them (the cell's namespace).
        for path, value, vt in (
            ("PackML.Status.StateCurrent", 0, V.Int32),
            ("PackML.Status.StateCurrentName", "", V.String),
            ("PackML.Status.UnitModeCurrentName", "Produce", V.String),
            ("PackML.Status.RecipeId", 0, V.Int32),
            ("PackML.Status.RecipeName", "", V.String),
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
        for path, value, vt in (
            ("PackML.Admin.ProdGoodCount", 0, V.Int32),
            ("PackML.Admin.ProdNokCount", 0, V.Int32),
            ("PackML.Admin.ProdIncompleteCount", 0, V.Int32),
            ("PackML.Admin.PartsPerHour", 0.0, V.Double),
            ("PackML.Admin.CycleTimeLast", 0.0, V.Double),
            ("PackML.Admin.CycleTimeMean", 0.0, V.Double),
            ("PackML.Admin.CycleTimeP95", 0.0, V.Double),
        ):
            await self._var(admin_node, path, value, vt)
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
            ("PackML.LastResult.RecipeVersion", "", V.String),
            ("PackML.LastResult.CycleTime", 0.0, V.Double),
        ):
            await self._var(last, path, value, vt)
        await self._methods.add(s, packml, self.idx, pidx)
        await self._machines.build(packml, "PackML")
        await self._machines.follow([self.status.snapshot().state])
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
        # Alarms: an AlarmConditionType instance per alarm code, its events from PackML.
        alarms = await packml.add_folder(self.nid("PackML.Alarms"), ua.QualifiedName("Alarms", idx))
        await self._conditions.build(alarms, packml, "PackML.Alarms")
        for code in AlarmCode:
            cnode = self._conditions.by_code[code].node
            path = f"PackML.Alarms.{code.name}"
            await self._var(cnode, f"{path}.Code", int(code), V.Int32)
            await self._var(cnode, f"{path}.Active", False, V.Boolean)
            await self._var(cnode, f"{path}.Acked", True, V.Boolean)
            await self._var(cnode, f"{path}.Text", "", V.String)

    # ------------------------------------------------------------------ methods
    def _refusal(self, right: str) -> ua.StatusCode | None:
        user = auth.current_user()
        if not isinstance(user, auth.CellUser) or right not in self._rights(user.cell_role):
            return ua.StatusCode(ua.UInt32(ua.StatusCodes.BadUserAccessDenied))
        return None

    def _record(self, action: str, **fields: Any) -> None:
        user = auth.current_user()
        if self._audit is None or not isinstance(user, auth.CellUser):
            return
        try:
            self._audit.write(user.name or "", user.cell_role, action, via="opcua", **fields)
        except OSError as exc:  # the command stands; the log says why it is not in the trail
            log.error("OPC UA audit: %s", exc)

    # ------------------------------------------------------------------ publishing
    def _on_status(self, snap: StatusSnapshot) -> None:
        """Inside the scan: keep the snapshot and each state it passes through (for the
        transition events and the time in each state), and wake the publisher."""
        self._latest = snap
        if not self._states or self._states[-1] is not snap.state:
            self._states.append(snap.state)
        self._state_clock.enter(snap.state)
        self._wake.set()

    async def _pump(self) -> None:
        """Publish each change; once a second without one, the times and shelves that run."""
        while True:
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._wake.wait(), TICK_S)
            woke = self._wake.is_set()
            self._wake.clear()
            try:
                if woke and self._latest is not None:
                    await self._publish(self._latest)
                else:
                    await self._times()
                    await self._conditions.tick()
            except Exception:  # never let one bad publish end the face
                log.exception("OPC UA publish failed")

    async def _times(self) -> None:
        for name, value in self._state_clock.figures().items():
            await self._set(f"PackML.Admin.{name}", value)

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
        states, self._states = self._states, []
        assert self._machines is not None
        await self._machines.follow(states or [st])
        await self._times()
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
        for name, value in admin.counts(figures, ua).items():
            await self._set(f"PackML.Admin.{name}", value)
        await self._set("PackML.Admin.ProdGoodCount", figures["good"])
        await self._set("PackML.Admin.ProdNokCount", figures["nok"])
        await self._set("PackML.Admin.ProdIncompleteCount", figures["incomplete"])
        per_hour = float(figures["parts_per_hour"] or 0.0)
        await self._set("PackML.Admin.PartsPerHour", per_hour)
        await self._set("PackML.Status.CurMachSpeed", per_hour / 60.0)
        await self._set("PackML.Status.MachSpeed", per_hour / 60.0)
        await self._set(
            "PackML.Status.EquipmentStarved",
            st is State.EXECUTE and snap.cycle_phase == "wait_part",
        )
        await self._set("PackML.Status.EquipmentBlocked", snap.cycle_phase == "result_valid")
        stop, records = admin.alarm_records(snap)
        await self._set("PackML.Admin.StopReason", stop)
        await self._set("PackML.Admin.Alarm", records)
        journal = self._history.records(snap, self.status)
        if journal is not None:
            await self._set("PackML.Admin.AlarmHistory", journal)
        for key, path in (
            ("cycle_last_s", "PackML.Admin.CycleTimeLast"),
            ("cycle_mean_s", "PackML.Admin.CycleTimeMean"),
            ("cycle_p95_s", "PackML.Admin.CycleTimeP95"),
        ):
            await self._set(path, float(figures[key] or 0.0))
        recipe = admin.recipe_of(snap)
        if recipe is not None:
            rid, name, version = recipe
            await self._set("PackML.Status.RecipeId", rid)
            await self._set("PackML.Status.RecipeName", name)
            await self._set("PackML.Status.RecipeVersion", version)
            product = ua.PackMLProductDataType(  # type: ignore[attr-defined]
                ProductID=rid, ProcessVariables=[], Ingredients=[]
            )
            await self._set("PackML.Status.Product", [product])
        last = snap.last_result
        if last is not None:
            await self._set("PackML.LastResult.RecipeVersion", admin.recipe_version(last))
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
        await self._conditions.follow(snap, self._set)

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
