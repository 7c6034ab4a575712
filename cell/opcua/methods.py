"""The PackML object's methods: the commands (through the controller's own queue, refused where
the state does not accept them) and OPC 30050's SetUnitMode, SetMachSpeed, SetParameter and
SetProduct, answered as far as the cell has what they set.

Every method checks its arguments, then the caller's right, then the state; a refusal changes
nothing and says why in its status code (docs/opcua.md, "Commands").
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import Any

from asyncua import Node, Server, ua

from cell.controller import CellController
from cell.opcua import auth, spec
from cell.opcua.admin import MODES, PRODUCE
from cell.opcua.conditions import Record, Refusal, Result, bad
from cell.opcua.packml_model import COMMANDS
from cell.opcua.spec import node_id
from cell.opcua.state_machine import CAUSES
from cell.packml import Command

log = logging.getLogger(__name__)


class Methods:
    def __init__(self, controller: CellController, refusal: Refusal, record: Record) -> None:
        self._ctl = controller
        self._refusal = refusal
        self._record = record

    async def add(self, s: Server, packml: Node, idx: int, pidx: int) -> None:
        """The commands on the spec's three machines (their browse names in the PackML
        namespace), the same commands on the object itself (the cell's short cut, no
        arguments), and the spec's Set* methods the type created."""
        m = self

        def nid(path: str) -> ua.NodeId:
            return node_id(path, idx)

        path = "PackML"
        for names, machine in zip(spec.MACHINE_METHODS, spec.MACHINES, strict=True):
            path = f"{path}.{machine}"
            node = s.get_node(nid(path))
            for name in names:
                takes = name == "Start"
                inputs = (
                    [
                        ua.Argument(
                            Name="Parameter",
                            DataType=node_id(spec.DESCRIPTOR_DT, pidx),
                            ValueRank=1,
                            ArrayDimensions=[0],
                            Description=ua.LocalizedText("start parameters (the cell takes none)"),
                        )
                    ]
                    if takes
                    else []
                )
                await node.add_method(
                    nid(f"{path}.{name}"),
                    ua.QualifiedName(name, pidx),
                    m.command(CAUSES[name], takes_parameters=takes),
                    inputs,
                    [],
                )
        for name, command in COMMANDS.items():
            await packml.add_method(
                nid(f"PackML.{name}"),
                ua.QualifiedName(name, idx),
                m.command(command),
                [],
                [],
            )
        for name, callback in (
            ("SetUnitMode", m.set_unit_mode),
            ("SetMachSpeed", m.set_mach_speed),
            ("SetParameter", m.not_supported("parameter")),
            ("SetProduct", m.not_supported("product")),
        ):
            s.link_method(s.get_node(nid(f"PackML.{name}")), callback)

    def command(self, command: Command, takes_parameters: bool = False) -> Callable[..., Any]:
        """A PackML command as a method callback. ``Start`` on the spec's ExecuteState takes a
        PackMLDescriptorDataType[] of start parameters: the cell has none, so only an empty
        array (or none) is accepted."""

        async def call(parent: ua.NodeId, *args: ua.Variant) -> Result:
            if args and not takes_parameters:
                return bad(ua.StatusCodes.BadTooManyArguments)
            if len(args) > 1:
                return bad(ua.StatusCodes.BadTooManyArguments)
            if args and args[0].Value not in (None, []):
                return bad(ua.StatusCodes.BadNotSupported)  # no start parameters
            refused = self._refusal(auth.COMMAND)
            if refused is not None:
                return refused
            packml = self._ctl.packml
            state, name = packml.state, command.name.lower()
            if not packml.accepts(command):
                log.info("OPC UA %s refused in %s", command.name, state.name)
                self._record("command_refused", command=name, state=state.name)
                return bad(ua.StatusCodes.BadInvalidState)
            user = auth.current_user()
            self._ctl.request(command, f"OPC UA {getattr(user, 'name', '?')}")
            self._record("command", command=name, state=state.name)
            return []

        return call

    async def set_unit_mode(self, parent: ua.NodeId, *args: ua.Variant) -> Result:
        """SetUnitMode(RequestedMode): the cell has one mode, Produce (1): asking for it is
        Good and changes nothing; Maintenance and Manual are BadNotSupported (the cell has no
        such modes); any other number BadOutOfRange."""
        mode = _one(args)
        if isinstance(mode, ua.StatusCode):
            return mode
        if isinstance(mode, bool) or not isinstance(mode, int):
            return bad(ua.StatusCodes.BadTypeMismatch)
        refused = self._refusal(auth.COMMAND)
        if refused is not None:
            return refused
        if not 0 < mode < MODES:
            return bad(ua.StatusCodes.BadOutOfRange)
        if mode != PRODUCE:
            self._record("unit_mode_refused", mode=mode)
            return bad(ua.StatusCodes.BadNotSupported)
        return []

    async def set_mach_speed(self, parent: ua.NodeId, *args: ua.Variant) -> Result:
        """SetMachSpeed(RequestedMachineSpeed): the cell has no speed set point (it inspects
        each part as the line presents it), so a finite speed is BadNotSupported."""
        speed = _one(args)
        if isinstance(speed, ua.StatusCode):
            return speed
        if isinstance(speed, bool) or not isinstance(speed, int | float):
            return bad(ua.StatusCodes.BadTypeMismatch)
        if not math.isfinite(speed) or speed < 0:
            return bad(ua.StatusCodes.BadOutOfRange)
        refused = self._refusal(auth.COMMAND)
        if refused is not None:
            return refused
        self._record("mach_speed_refused", speed=float(speed))
        return bad(ua.StatusCodes.BadNotSupported)

    def not_supported(self, what: str) -> Callable[..., Any]:
        """SetParameter and SetProduct: the cell's settings come from its config file and its
        recipe per part from the PLC, so neither can be set here."""

        async def call(parent: ua.NodeId, *args: ua.Variant) -> Result:
            value = _one(args)
            if isinstance(value, ua.StatusCode):
                return value
            refused = self._refusal(auth.COMMAND)
            if refused is not None:
                return refused
            self._record(f"{what}_refused")
            return bad(ua.StatusCodes.BadNotSupported)

        return call


def _one(args: tuple[ua.Variant, ...]) -> Any:
    if not args:
        return bad(ua.StatusCodes.BadArgumentsMissing)
    if len(args) > 1:
        return bad(ua.StatusCodes.BadTooManyArguments)
    return args[0].Value
