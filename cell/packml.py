"""The PackML state machine (ISA-TR88.00.02), with the OPC UA / PackTags state numbering.

Commands move the machine from a waiting state into an acting state ("...ing"); the controller
reports that an acting state's work is done with :meth:`PackML.state_complete`, which moves it on
to the next waiting state. Nothing here resets a stop by itself: Aborted needs Clear, then Stopped
needs Reset.
"""

from __future__ import annotations

from collections.abc import Callable
from enum import IntEnum


class State(IntEnum):
    """PackML states, numbered as in PackTags StateCurrent and OPC 30050 (holding register 0)."""

    UNDEFINED = 0
    CLEARING = 1
    STOPPED = 2
    STARTING = 3
    IDLE = 4
    SUSPENDED = 5
    EXECUTE = 6
    STOPPING = 7
    ABORTING = 8
    ABORTED = 9
    HOLDING = 10
    HELD = 11
    UNHOLDING = 12
    SUSPENDING = 13
    UNSUSPENDING = 14
    RESETTING = 15
    COMPLETING = 16
    COMPLETE = 17


class Command(IntEnum):
    """PackML commands, numbered as in PackTags CntrlCmd."""

    RESET = 1
    START = 2
    STOP = 3
    HOLD = 4
    UNHOLD = 5
    SUSPEND = 6
    UNSUSPEND = 7
    ABORT = 8
    CLEAR = 9
    COMPLETE = 10


S, C = State, Command

ACTING: frozenset[State] = frozenset(
    {
        S.CLEARING,
        S.STARTING,
        S.STOPPING,
        S.ABORTING,
        S.HOLDING,
        S.UNHOLDING,
        S.SUSPENDING,
        S.UNSUSPENDING,
        S.RESETTING,
        S.COMPLETING,
    }
)

# Where an acting state goes once its work is done (the "SC" transitions).
_ON_COMPLETE: dict[State, State] = {
    S.CLEARING: S.STOPPED,
    S.STARTING: S.EXECUTE,
    S.STOPPING: S.STOPPED,
    S.ABORTING: S.ABORTED,
    S.HOLDING: S.HELD,
    S.UNHOLDING: S.EXECUTE,
    S.SUSPENDING: S.SUSPENDED,
    S.UNSUSPENDING: S.EXECUTE,
    S.RESETTING: S.IDLE,
    S.COMPLETING: S.COMPLETE,
}

# Stop is accepted from every state but the stopped/aborting/aborted/clearing group.
_STOPPABLE = frozenset(State) - {
    S.UNDEFINED,
    S.STOPPED,
    S.STOPPING,
    S.ABORTING,
    S.ABORTED,
    S.CLEARING,
}
_ABORTABLE = frozenset(State) - {S.UNDEFINED, S.ABORTING, S.ABORTED}

_TRANSITIONS: dict[tuple[State, Command], State] = {
    (S.STOPPED, C.RESET): S.RESETTING,
    (S.COMPLETE, C.RESET): S.RESETTING,
    (S.IDLE, C.START): S.STARTING,
    (S.EXECUTE, C.HOLD): S.HOLDING,
    (S.SUSPENDED, C.HOLD): S.HOLDING,
    (S.UNSUSPENDING, C.HOLD): S.HOLDING,
    (S.HELD, C.UNHOLD): S.UNHOLDING,
    (S.EXECUTE, C.SUSPEND): S.SUSPENDING,
    (S.SUSPENDED, C.UNSUSPEND): S.UNSUSPENDING,
    (S.EXECUTE, C.COMPLETE): S.COMPLETING,
    (S.ABORTED, C.CLEAR): S.CLEARING,
    **{(s, C.STOP): S.STOPPING for s in _STOPPABLE},
    **{(s, C.ABORT): S.ABORTING for s in _ABORTABLE},
}


class InvalidCommand(Exception):
    """A command that PackML does not accept in the current state."""

    def __init__(self, state: State, command: Command) -> None:
        allowed = sorted(c.name for (s, c) in _TRANSITIONS if s == state)
        super().__init__(
            f"command {command.name} is not accepted in state {state.name}; "
            f"accepted there: {', '.join(allowed) or 'none'}"
        )
        self.state = state
        self.command = command


Listener = Callable[[State, State, str], None]


class PackML:
    """The state machine. Listeners get (old, new, why) on every change."""

    def __init__(self, initial: State = State.STOPPED) -> None:
        self._state = initial
        self._listeners: list[Listener] = []

    @property
    def state(self) -> State:
        return self._state

    def subscribe(self, listener: Listener) -> None:
        self._listeners.append(listener)

    def accepts(self, command: Command) -> bool:
        return (self._state, command) in _TRANSITIONS

    def command(self, command: Command, why: str = "") -> State:
        """Apply a command; raise :class:`InvalidCommand` where PackML does not allow it."""
        target = _TRANSITIONS.get((self._state, command))
        if target is None:
            raise InvalidCommand(self._state, command)
        self._set(target, why or command.name)
        return target

    def state_complete(self, why: str = "") -> State:
        """The acting state's work is done: move on. A waiting state stays as it is."""
        target = _ON_COMPLETE.get(self._state)
        if target is not None:
            self._set(target, why or f"{self._state.name} complete")
        return self._state

    def _set(self, new: State, why: str) -> None:
        old, self._state = self._state, new
        if old != new:
            for listener in self._listeners:
                listener(old, new, why)
