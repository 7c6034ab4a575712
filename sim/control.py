"""The fault-injection and inspection port every twin serves beside its real wire.

The implementation is shared with the controller's own command port: see
:mod:`cell.protocols.jsonlines` for the framing (JSON lines over TCP on 127.0.0.1).
"""

from cell.protocols.jsonlines import ControlServer, Handler, request

__all__ = ["ControlServer", "Handler", "request"]
