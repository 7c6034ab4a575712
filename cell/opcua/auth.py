"""Who may do what on the OPC UA face.

Anonymous sessions read, browse and subscribe; methods need a user who logged in with a name and
password that the :class:`Authenticator` accepts, and whose role carries the method's right. The
cell's authenticator is the HMI's user store (``DATA/users.json``, :func:`hmi_authenticator`), so
one set of users and roles serves both faces.

asyncua hands a method callback no session, so the user is carried to it through a context
variable that the permission ruleset sets on every request (the server processes a connection's
requests one at a time in that connection's task, so the variable is that request's user).
"""

from __future__ import annotations

import contextvars
import logging
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from asyncua import ua
from asyncua.crypto.permission_rules import (
    ADMIN_TYPES,
    USER_TYPES,
    SimpleRoleRuleset,
    User,
    UserRole,
)

log = logging.getLogger(__name__)

# The rights a method needs, named as the HMI names them (cell.hmi.users.Right).
COMMAND = "command"
ACKNOWLEDGE = "acknowledge"


class Authenticator(Protocol):
    """``(username, password) -> role`` (None: refused)."""

    def __call__(self, username: str, password: str) -> str | None: ...


class Rights(Protocol):
    """``role -> the rights it carries``."""

    def __call__(self, role: str) -> frozenset[str]: ...


def hmi_authenticator(data_dir: str | Path) -> tuple[Authenticator, Rights]:
    """The HMI's user store in the cell's data folder, and its roles' rights."""
    from cell.hmi.users import RIGHTS, Role, UserStore

    store = UserStore.in_data_dir(data_dir)

    def authenticate(username: str, password: str) -> str | None:
        try:
            user = store.authenticate(username, password)
        except (OSError, ValueError, KeyError) as exc:  # unreadable users file: nobody
            log.error("OPC UA login: cannot read %s: %s", store.path, exc)
            return None
        return None if user is None else user.role.value

    def rights(role: str) -> frozenset[str]:
        try:
            return frozenset(r.value for r in RIGHTS[Role(role)])
        except ValueError:
            return frozenset()

    return authenticate, rights


class Audit(Protocol):
    """Where logins, commands and acknowledgements are recorded (the HMI's ``AuditLog``)."""

    def write(self, user: str, role: str, action: str, **fields: Any) -> Any: ...


def fixed_rights(table: Mapping[str, frozenset[str]]) -> Rights:
    return lambda role: table.get(role, frozenset())


# ------------------------------------------------------------------ asyncua glue
@dataclass
class CellUser(User):
    """A logged-in user: asyncua's role ``User``, with the cell's role beside it."""

    cell_role: str = ""


_current: contextvars.ContextVar[User | None] = contextvars.ContextVar("opcua_user", default=None)


def current_user() -> User | None:
    """The user of the request being served (None: an internal call)."""
    return _current.get()


class CellUserManager:
    """asyncua's user manager on an :class:`Authenticator`: an anonymous token gets an anonymous
    user, a user name and password the role the authenticator answers, a refused one nothing
    (the session is refused with BadUserAccessDenied)."""

    def __init__(self, authenticate: Authenticator | None, audit: Audit | None = None) -> None:
        self._authenticate = authenticate
        self._audit = audit

    def get_user(
        self,
        iserver: Any,
        username: str | None = None,
        password: str | None = None,
        certificate: Any = None,
    ) -> User | None:
        if username is None:  # an anonymous token (user certificates are not offered; the
            return User(role=UserRole.Anonymous)  # certificate here is the secure channel's)
        if self._authenticate is None:
            return None
        role = self._authenticate(username, password or "")
        if role is None:
            log.warning("OPC UA login refused for %r", username)
            self._record(username[:32], "", "login_failed")
            return None
        self._record(username, role, "login")
        return CellUser(role=UserRole.User, name=username, cell_role=role)

    def _record(self, user: str, role: str, action: str) -> None:
        if self._audit is None:
            return
        try:
            self._audit.write(user, role, action, via="opcua")
        except OSError as exc:
            log.error("OPC UA audit: %s", exc)


_READ = frozenset(ua.NodeId(ua.Int32(t)) for t in USER_TYPES) - {
    ua.NodeId(ua.Int32(ua.ObjectIds.WriteRequest_Encoding_DefaultBinary))
}
_NEVER = frozenset(ua.NodeId(ua.Int32(t)) for t in ADMIN_TYPES)


class CellRuleset(SimpleRoleRuleset):
    """Every session reads, browses, subscribes and may call (the method itself checks the
    user's right, so a refusal names the method); nobody writes attributes or edits the
    address space from a client."""

    def check_validity(self, user: User, action_type_id: ua.NodeId, body: Any) -> bool:
        _current.set(user)
        return action_type_id in _READ and action_type_id not in _NEVER
