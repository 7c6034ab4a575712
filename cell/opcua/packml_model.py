"""The PackML vocabulary the OPC UA face speaks (OPC 30050): the unit mode, the command methods'
names, and for a state its name, the commands it accepts and the transitions they take.

Asked of :mod:`cell.packml`, never kept: the state machine decides, this names it.
"""

from __future__ import annotations

from cell.packml import Command, PackML, State

UNIT_MODE_PRODUCTION = 1  # PackML unit mode 1 = Production (the only mode the cell has)

COMMANDS: dict[str, Command] = {
    c.name.capitalize(): c
    for c in (
        Command.RESET,
        Command.START,
        Command.STOP,
        Command.HOLD,
        Command.UNHOLD,
        Command.SUSPEND,
        Command.UNSUSPEND,
        Command.ABORT,
        Command.CLEAR,
    )
}


def state_name(state: State) -> str:
    return state.name.capitalize()


def transitions_from(state: State) -> list[str]:
    """``"Start: Idle -> Starting"`` for every command the state accepts."""
    out = []
    for name, command in COMMANDS.items():
        machine = PackML(initial=state)
        if machine.accepts(command):
            target = machine.command(command)
            out.append(f"{name}: {state_name(state)} -> {state_name(target)}")
    return out


def commands_in(state: State) -> list[str]:
    machine = PackML(initial=state)
    return [name for name, c in COMMANDS.items() if machine.accepts(c)]
