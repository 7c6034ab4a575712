from fakes import make, scans

from cell.operator_port import operator_server
from cell.packml import State
from cell.protocols.jsonlines import request
from cell.status import AlarmCode


async def test_commands_status_and_acknowledge_over_the_port():
    _, ctl = make()
    server = operator_server(ctl)
    await server.start()
    try:
        answer = await request(server.address, "command", name="reset")
        assert answer["ok"] and answer["queued"] == "reset"
        await scans(ctl, 4)
        assert ctl.packml.state is State.EXECUTE
        status = (await request(server.address, "status"))["status"]
        assert status["state"] == "EXECUTE" and status["state_number"] == 6
        bad = await request(server.address, "command", name="launch")
        assert not bad["ok"] and "unknown command" in bad["error"]
        ctl.status.raise_alarm(AlarmCode.DOOR_OPEN, "test")
        acked = await request(server.address, "acknowledge")
        assert acked["alarms"][0]["acknowledged"] is True
        assert ctl.status.has_alarm(AlarmCode.DOOR_OPEN)  # acknowledged, not cleared
    finally:
        await server.close()
