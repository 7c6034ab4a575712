"""The operator HMI in the browser (docs/hmi.md, docs/decisions/0005-operator-hmi.md).

Its own package: it talks to the cell only through the controller's public interface (commands
with :meth:`~cell.controller.CellController.request`, the status store it reads and subscribes
to) and the results store, and is a second source of truth for nothing.

- :mod:`cell.hmi.server`: the aiohttp server, its guard (session, role, CSRF, body size).
- :mod:`cell.hmi.api`, :mod:`cell.hmi.pages`: the JSON API; the pages and assets in ``static/``.
- :mod:`cell.hmi.view`: the overview's data from a snapshot (allowed commands, counters, links).
- :mod:`cell.hmi.alarms`: the alarm journal (ISA-18.2 states, who acknowledged, history).
- :mod:`cell.hmi.live`: live updates over Server-Sent Events.
- :mod:`cell.hmi.users`, :mod:`cell.hmi.sessions`, :mod:`cell.hmi.audit`: users and roles with
  scrypt hashes, sessions with CSRF tokens, the audit log, all in the cell's data folder.
"""

from __future__ import annotations

from cell.hmi.server import HmiServer
from cell.hmi.users import Right, Role, UserError, UserStore
from cell.hmi.view import DeviceInfo, devices_of

__all__ = ["DeviceInfo", "HmiServer", "Right", "Role", "UserError", "UserStore", "devices_of"]
