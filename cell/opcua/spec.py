"""The OPC 30050 (PackML) information model, as the OPC Foundation publishes it: its NodeSet2 file
(``nodesets/Opc.Ua.PackML.NodeSet2.xml``, shipped with the package, never downloaded) imported
with asyncua's ``import_xml``, and what the cell reads out of that file: the three state machines'
states with their StateNumber, the transitions with their FromState/ToState and the method that
causes them.

The cell's PackML state (:class:`cell.packml.State`, PackTags numbering) maps onto the spec's three
nested machines: BaseStateMachine (Aborting, Aborted, Cleared), inside Cleared the MachineState
(Stopped, Stopping, Clearing, Running), inside Running the ExecuteState (Idle, Starting, Execute,
Holding, ..., Resetting, Completing, Complete).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any, cast

from asyncua import Node, Server, ua
from asyncua.common.instantiate_util import instantiate

from cell.packml import State

NODESET = Path(__file__).with_name("nodesets") / "Opc.Ua.PackML.NodeSet2.xml"
PACKML_URI = "http://opcfoundation.org/UA/PackML/"

# Numeric ids in the PackML namespace, as the NodeSet2 file gives them.
BASE_OBJECT_TYPE = 6  # PackMLBaseObjectType
PACKML_OBJECTS = 72  # the PackMLObjects folder under Objects, where instances live
MODE_ENUM = 11  # ProductionMaintenanceModeEnum
COUNT_DT, ALARM_DT, DESCRIPTOR_DT, PRODUCT_DT = 14, 15, 16, 18

# The three machines, outermost first: their browse names (the instance's browse path) and the
# numeric id of their type.
MACHINES = ("BaseStateMachine", "MachineState", "ExecuteState")
_MACHINE_TYPES = {"ns=1;i=3": 0, "ns=1;i=2": 1, "ns=1;i=1": 2}
# The command methods on each machine, by the spec's browse names (ToComplete is not offered:
# the cell never completes a production order).
MACHINE_METHODS = (
    ("Abort", "Clear"),
    ("Stop", "Reset"),
    ("Start", "Hold", "Unhold", "Suspend", "Unsuspend", "Reset"),
)

_UA = "{http://opcfoundation.org/UA/2011/03/UANodeSet.xsd}"
_STATE_TYPE, _TRANSITION_TYPE = "i=2307", "i=2310"


@dataclass(frozen=True)
class SpecState:
    name: str  # browse name, "Execute"
    ident: int  # numeric id in the PackML namespace
    number: int  # its StateNumber (PackTags numbering; Running 18, Cleared 19)
    machine: int  # 0 base, 1 machine, 2 execute


@dataclass(frozen=True)
class SpecTransition:
    name: str  # "IdleToStarting"
    ident: int
    source: str
    target: str
    machine: int
    cause: str | None  # the method that causes it, "Start"; None for a state-complete


@dataclass(frozen=True)
class Model:
    states: dict[str, SpecState]
    transitions: dict[tuple[str, str], SpecTransition]

    def of_machine(self, machine: int) -> list[SpecState]:
        return [s for s in self.states.values() if s.machine == machine]


def node_id(identifier: int | str, ns: int = 0) -> ua.NodeId:
    """``ua.NodeId`` from a plain int or str (its stubs want ua.Int32/ua.String/ua.Int16)."""
    return ua.NodeId(cast(Any, identifier), cast(Any, ns))


def _ident(nodeid: str) -> int:
    return int(nodeid.rsplit("=", 1)[1])


@cache
def read_model(path: Path = NODESET) -> Model:
    """States and transitions of the three machines, read from the NodeSet2 file."""
    root = ET.parse(path).getroot()
    nodes = {el.get("NodeId") or "": el for el in root if el.get("NodeId")}

    def refs(el: ET.Element) -> list[tuple[str, bool, str]]:
        found = el.find(f"{_UA}References")
        if found is None:
            return []
        return [
            (r.get("ReferenceType") or "", r.get("IsForward") != "false", (r.text or "").strip())
            for r in found
        ]

    def name(nid: str) -> str:
        return (nodes[nid].get("BrowseName") or "").split(":", 1)[-1]

    numbers: dict[str, int] = {}
    for el in root:
        if el.get("BrowseName") == "StateNumber" and el.get("ParentNodeId"):
            value = "".join(el.find(f"{_UA}Value").itertext()).strip()  # type: ignore[union-attr]
            numbers[el.get("ParentNodeId") or ""] = int(value)
    states: dict[str, SpecState] = {}
    transitions: dict[tuple[str, str], SpecTransition] = {}
    for nid, el in nodes.items():
        if el.tag != f"{_UA}UAObject":
            continue
        rs = refs(el)
        typedef = next((t for r, fwd, t in rs if r == "HasTypeDefinition"), "")
        owner = next((t for r, fwd, t in rs if r == "HasComponent" and not fwd), "")
        if owner not in _MACHINE_TYPES:
            continue
        machine = _MACHINE_TYPES[owner]
        if typedef == _STATE_TYPE:
            states[name(nid)] = SpecState(name(nid), _ident(nid), numbers[nid], machine)
        elif typedef == _TRANSITION_TYPE:
            source = next(t for r, fwd, t in rs if r == "FromState" and fwd)
            target = next(t for r, fwd, t in rs if r == "ToState" and fwd)
            cause = next((t for r, fwd, t in rs if r == "HasCause" and fwd), None)
            tr = SpecTransition(
                name(nid),
                _ident(nid),
                name(source),
                name(target),
                machine,
                None if cause is None else name(cause),
            )
            transitions[(tr.source, tr.target)] = tr
    return Model(states, transitions)


def machine_states(state: State) -> tuple[str | None, str | None, str | None]:
    """The spec's state of each machine (outermost first) for the cell's state; None where a
    machine is not active (MachineState while aborted, ExecuteState outside Running)."""
    if state is State.UNDEFINED:
        return (None, None, None)
    name = state.name.capitalize()
    if state in (State.ABORTING, State.ABORTED):
        return (name, None, None)
    if state in (State.STOPPED, State.STOPPING, State.CLEARING):
        return ("Cleared", name, None)
    return ("Cleared", "Running", name)


async def load(server: Server) -> int:
    """Import the nodeset (once per server) and return the PackML namespace's index."""
    if PACKML_URI not in await server.get_namespace_array():
        await server.import_xml(str(NODESET))
    return await server.get_namespace_index(PACKML_URI)


async def instantiate_packml(
    server: Server, pidx: int, nodeid: ua.NodeId, browse_name: ua.QualifiedName
) -> Node:
    """A PackMLBaseObjectType instance in the PackMLObjects folder with the type's mandatory
    children (Status, Admin, BaseStateMachine/MachineState/ExecuteState, the Set* methods);
    its children's node ids are ``<nodeid>.<browse name>...``."""
    folder = server.get_node(node_id(PACKML_OBJECTS, pidx))
    created = await instantiate(
        folder,
        server.get_node(node_id(BASE_OBJECT_TYPE, pidx)),
        nodeid=nodeid,
        bname=browse_name,
        dname=ua.LocalizedText(browse_name.Name),
        instantiate_optional=False,
    )
    return created[0]
