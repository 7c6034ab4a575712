import pytest

from cell.packml import Command, InvalidCommand, PackML, State


def test_happy_path_to_execute_and_back():
    m = PackML()
    assert m.state is State.STOPPED
    m.command(Command.RESET)
    assert m.state is State.RESETTING
    assert m.state_complete() is State.IDLE
    m.command(Command.START)
    assert m.state_complete() is State.EXECUTE
    m.command(Command.HOLD)
    assert m.state_complete() is State.HELD
    m.command(Command.UNHOLD)
    assert m.state_complete() is State.EXECUTE
    m.command(Command.STOP)
    assert m.state_complete() is State.STOPPED


def test_abort_needs_clear_then_reset():
    m = PackML(State.EXECUTE)
    m.command(Command.ABORT)
    assert m.state_complete() is State.ABORTED
    with pytest.raises(InvalidCommand, match="accepted there: CLEAR"):
        m.command(Command.RESET)
    m.command(Command.CLEAR)
    assert m.state_complete() is State.STOPPED
    assert m.state_complete() is State.STOPPED  # waiting states do not move by themselves


@pytest.mark.parametrize(
    "state", [s for s in State if s not in (State.UNDEFINED, State.ABORTING, State.ABORTED)]
)
def test_abort_is_accepted_everywhere_but_aborting_and_aborted(state):
    assert PackML(state).accepts(Command.ABORT)


def test_numbering_is_packtags():
    assert (State.STOPPED, State.IDLE, State.EXECUTE, State.ABORTED, State.HELD) == (2, 4, 6, 9, 11)
    assert State.COMPLETE == 17 and State.RESETTING == 15


def test_listeners_see_every_change():
    seen = []
    m = PackML()
    m.subscribe(lambda old, new, why: seen.append((old, new)))
    m.command(Command.RESET)
    m.state_complete()
    assert seen == [(State.STOPPED, State.RESETTING), (State.RESETTING, State.IDLE)]
