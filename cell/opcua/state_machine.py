"""The PackML state as Part 16 state machines on the OPC 30050 object: each of the three machines'
``CurrentState`` (its name, ``Id`` = the spec's state node, ``Number`` = its StateNumber),
``LastTransition`` (``Id`` = the spec's transition node, ``TransitionTime``),
``AvailableStates`` and ``AvailableTransitions`` (NodeIds), and a ``TransitionEventType`` event
for every transition the spec's model has, from the PackML object with the machine as its
source.

The states come in order (every state the status store went through, not only the last one of a
burst), so a client sees ExecuteToHolding and HoldingToHeld even where both happened between two
publishes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any

from asyncua import Node, Server, ua
from asyncua.server.event_generator import EventGenerator

from cell.opcua.spec import MACHINES, Model, SpecState, machine_states, node_id
from cell.packml import Command, PackML, State

V = ua.VariantType
_NULL = ua.NodeId()

# The spec's method names that cause a transition, as the cell's commands (ToComplete: none).
CAUSES: dict[str, Command] = {
    "Abort": Command.ABORT,
    "Clear": Command.CLEAR,
    "Stop": Command.STOP,
    "Reset": Command.RESET,
    "Start": Command.START,
    "Hold": Command.HOLD,
    "Unhold": Command.UNHOLD,
    "Suspend": Command.SUSPEND,
    "Unsuspend": Command.UNSUSPEND,
}


@dataclass
class _Machine:
    index: int
    node: Node
    current: Node
    current_id: Node
    current_number: Node
    last: Node
    last_id: Node
    last_time: Node
    available_states: Node
    available_transitions: Node
    events: EventGenerator
    state: str | None = None
    written: dict[str, Any] = field(default_factory=dict)


class StateMachines:
    """The three machines of one PackML object; :meth:`follow` moves them to a cell state."""

    def __init__(self, server: Server, model: Model, pidx: int) -> None:
        self._server = server
        self._model = model
        self._pidx = pidx
        self._machines: list[_Machine] = []
        self.transitions_sent = 0

    def _nid(self, ident: int) -> ua.NodeId:
        return node_id(ident, self._pidx)

    async def build(self, packml: Node, path: str) -> None:
        """Add the optional Part 16 children the type leaves out (CurrentState/Number,
        LastTransition with Id and TransitionTime) and the event generators."""
        s = self._server
        node_path = path
        for index, name in enumerate(MACHINES):
            node_path = f"{node_path}.{name}"
            node = s.get_node(node_id(node_path, packml.nodeid.NamespaceIndex))
            ns = packml.nodeid.NamespaceIndex
            current = s.get_node(node_id(f"{node_path}.CurrentState", ns))
            number = await current.add_property(
                node_id(f"{node_path}.CurrentState.Number", ns),
                ua.QualifiedName("Number", 0),
                ua.Variant(),
                datatype=node_id(ua.ObjectIds.UInt32),
            )
            last = await node.add_variable(
                node_id(f"{node_path}.LastTransition", ns),
                ua.QualifiedName("LastTransition", 0),
                ua.Variant(),
                varianttype=V.LocalizedText,
                datatype=node_id(ua.ObjectIds.LocalizedText),
            )
            await last.add_reference(
                node_id(ua.ObjectIds.TransitionVariableType),
                ua.ObjectIds.HasTypeDefinition,
                bidirectional=False,
            )
            last_id = await last.add_property(
                node_id(f"{node_path}.LastTransition.Id", ns),
                ua.QualifiedName("Id", 0),
                ua.Variant(_NULL, V.NodeId),
                datatype=node_id(ua.ObjectIds.NodeId),
            )
            last_time = await last.add_property(
                node_id(f"{node_path}.LastTransition.TransitionTime", ns),
                ua.QualifiedName("TransitionTime", 0),
                ua.Variant(),
                datatype=node_id(ua.ObjectIds.UtcTime),
            )
            gen = EventGenerator(s.iserver.isession)
            await gen.init(ua.ObjectIds.TransitionEventType, packml, add_generates_event=index == 0)
            gen.event.SourceNode = node.nodeid
            for key in ("Transition/Id", "FromState/Id", "ToState/Id"):
                gen.event.data_types[key] = V.NodeId  # BaseDataType in the type: say which
            gen.event.SourceName = name
            machine = _Machine(
                index,
                node,
                current,
                s.get_node(node_id(f"{node_path}.CurrentState.Id", ns)),
                number,
                last,
                last_id,
                last_time,
                s.get_node(node_id(f"{node_path}.AvailableStates", ns)),
                s.get_node(node_id(f"{node_path}.AvailableTransitions", ns)),
                gen,
            )
            self._machines.append(machine)
            await self._write(
                machine,
                "available_states",
                [self._nid(st.ident) for st in model_states(self._model, index)],
                V.NodeId,
            )

    def machine_node(self, index: int) -> Node:
        return self._machines[index].node

    async def _write(self, m: _Machine, key: str, value: Any, vt: V) -> None:
        if key in m.written and m.written[key] == value:
            return
        node = getattr(m, key)
        await self._server.write_attribute_value(
            node.nodeid,
            ua.DataValue(
                ua.Variant() if value is None else ua.Variant(value, vt),
                SourceTimestamp=datetime.now(UTC),  # type: ignore[arg-type]
            ),
        )
        m.written[key] = value

    async def follow(self, states: list[State]) -> None:
        """Move the machines through ``states`` in order: a transition event for each step
        the spec's model has a transition for, then the variables of the last state."""
        for state in states:
            await self._step(state)

    async def _step(self, state: State) -> None:
        names = machine_states(state)
        now = datetime.now(UTC)
        for m, name in zip(self._machines, names, strict=True):
            if name == m.state:
                continue
            tr = None if m.state is None or name is None else self._transition(m.state, name)
            m.state = name
            spec = None if name is None else self._model.states[name]
            await self._write(m, "current", ua.LocalizedText(name), V.LocalizedText)
            await self._write(
                m, "current_id", _NULL if spec is None else self._nid(spec.ident), V.NodeId
            )
            await self._write(m, "current_number", None if spec is None else spec.number, V.UInt32)
            if tr is not None:
                await self._write(m, "last", ua.LocalizedText(tr[0]), V.LocalizedText)
                await self._write(m, "last_id", self._nid(tr[1]), V.NodeId)
                await self._write(m, "last_time", now, V.DateTime)
                await self._event(m, tr, now)
        await self._available(state)

    def _transition(self, source: str, target: str) -> tuple[str, int, SpecState, SpecState] | None:
        tr = self._model.transitions.get((source, target))
        if tr is None:
            return None
        return (tr.name, tr.ident, self._model.states[source], self._model.states[target])

    async def _event(
        self, m: _Machine, tr: tuple[str, int, SpecState, SpecState], now: datetime
    ) -> None:
        name, ident, source, target = tr
        ev = m.events.event
        ev.Transition = ua.LocalizedText(name)
        setattr(ev, "Transition/Id", self._nid(ident))
        ev.FromState = ua.LocalizedText(source.name)
        setattr(ev, "FromState/Id", self._nid(source.ident))
        ev.ToState = ua.LocalizedText(target.name)
        setattr(ev, "ToState/Id", self._nid(target.ident))
        await m.events.trigger(time_attr=now, message=f"{MACHINES[m.index]}: {name}")
        self.transitions_sent += 1

    async def _available(self, state: State) -> None:
        """The transitions each machine can take from its state now: those caused by a command
        the cell accepts in this state, and the state-complete ones out of an acting state."""
        machine = PackML(initial=state)
        for m in self._machines:
            ids = []
            for tr in self._model.transitions.values():
                if tr.machine != m.index or tr.source != m.state:
                    continue
                if tr.cause is None:
                    ok = True
                else:
                    command = CAUSES.get(tr.cause)
                    ok = command is not None and machine.accepts(command)
                if ok:
                    ids.append(self._nid(tr.ident))
            await self._write(m, "available_transitions", ids, V.NodeId)


def model_states(model: Model, machine: int) -> list[SpecState]:
    return sorted(model.of_machine(machine), key=lambda s: s.number)
