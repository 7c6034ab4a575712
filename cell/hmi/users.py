"""The HMI's users: names, roles and salted scrypt hashes in the cell's data folder
(``DATA/users.json``, mode 0600). Rights follow from the role (:data:`RIGHTS`); the server checks
them on every request, the page only hides what a role cannot do."""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import hmac
import json
import os
import secrets
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path


class Role(StrEnum):
    OPERATOR = "operator"
    ENGINEER = "engineer"
    ADMIN = "admin"


class Right(StrEnum):
    VIEW = "view"  # status, alarms, results, images
    COMMAND = "command"  # PackML commands
    ACKNOWLEDGE = "acknowledge"  # alarms
    AUDIT = "audit"  # read the audit log
    UNLOCK = "unlock"  # robot protective-stop unlock
    USERS = "users"  # list, add, disable/enable users and reset their passwords


_OPERATOR = frozenset({Right.VIEW, Right.COMMAND, Right.ACKNOWLEDGE})
_ENGINEER = _OPERATOR | {Right.AUDIT, Right.UNLOCK}
RIGHTS: dict[Role, frozenset[Right]] = {
    Role.OPERATOR: _OPERATOR,
    Role.ENGINEER: _ENGINEER,
    Role.ADMIN: _ENGINEER | {Right.USERS},
}

# scrypt at n=2**14, r=8, p=1: about 16 MiB and a few tens of ms per check (OWASP's minimum).
_N, _R, _P, _DKLEN = 2**14, 8, 1, 32
MIN_PASSWORD = 8
_NAME_CHARS = set("abcdefghijklmnopqrstuvwxyz0123456789_.-")


class UserError(ValueError):
    """A bad user name, role or password, or a name that exists already."""


@dataclass(frozen=True)
class User:
    name: str
    role: Role
    hash: str  # scrypt$n$r$p$salt_hex$key_hex
    disabled: bool = False  # a disabled user cannot log in (kept, so the audit log's names stay)

    def can(self, right: Right) -> bool:
        return right in RIGHTS[self.role]


def hash_password(password: str, salt: bytes | None = None) -> str:
    salt = salt if salt is not None else secrets.token_bytes(16)
    key = hashlib.scrypt(password.encode(), salt=salt, n=_N, r=_R, p=_P, dklen=_DKLEN)
    return f"scrypt${_N}${_R}${_P}${salt.hex()}${key.hex()}"


def check_password(password: str, stored: str) -> bool:
    try:
        kind, n, r, p, salt, key = stored.split("$")
        if kind != "scrypt":
            return False
        got = hashlib.scrypt(
            password.encode(),
            salt=bytes.fromhex(salt),
            n=int(n),
            r=int(r),
            p=int(p),
            dklen=len(bytes.fromhex(key)),
        )
    except ValueError:
        return False
    return hmac.compare_digest(got, bytes.fromhex(key))


def _check_password(password: str) -> None:
    if len(password) < MIN_PASSWORD:
        raise UserError(f"the password needs at least {MIN_PASSWORD} characters")
    if len(password) > 256:
        raise UserError("the password may have at most 256 characters")


@functools.cache
def _dummy_hash() -> str:
    """A hash to check against when the name is unknown, so a wrong name costs as long as a
    wrong password (no user enumeration by timing)."""
    return hash_password(secrets.token_hex(8))


class UserStore:
    """``DATA/users.json``: ``{"users": [{"name", "role", "hash", "disabled"}]}``."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    @classmethod
    def in_data_dir(cls, data_dir: str | Path) -> UserStore:
        return cls(Path(data_dir) / "users.json")

    def exists(self) -> bool:
        return self.path.is_file()

    def users(self) -> dict[str, User]:
        if not self.path.is_file():
            return {}
        raw = json.loads(self.path.read_text())
        return {
            u["name"]: User(u["name"], Role(u["role"]), u["hash"], bool(u.get("disabled", False)))
            for u in raw.get("users", [])
        }

    def get(self, name: str) -> User | None:
        return self.users().get(name)

    def add(self, name: str, role: Role | str, password: str, replace: bool = False) -> User:
        if not name or set(name) - _NAME_CHARS or len(name) > 32:
            raise UserError(f"user name {name!r}: 1-32 of a-z, 0-9, '_', '.', '-'")
        try:
            role = Role(role)
        except ValueError:
            raise UserError(f"role {role!r} is not one of {', '.join(Role)}") from None
        _check_password(password)
        users = self.users()
        if name in users and not replace:
            raise UserError(f"user {name!r} exists already")
        users[name] = User(name, role, hash_password(password))
        self._write(users)
        return users[name]

    def authenticate(self, name: str, password: str) -> User | None:
        """The user, if the password is right and the user is not disabled (a disabled user's
        check costs the same, so it tells nothing by timing either)."""
        user = self.get(name)
        ok = check_password(password, user.hash if user else _dummy_hash())
        return user if ok and user is not None and not user.disabled else None

    def set_enabled(self, name: str, enabled: bool) -> User:
        """Enable or disable a user. The last enabled admin cannot be disabled (nobody could
        manage users any more)."""
        users = self._existing(name)
        user = users[name]
        if not enabled and user.role is Role.ADMIN and not user.disabled:
            admins = [u for u in users.values() if u.role is Role.ADMIN and not u.disabled]
            if len(admins) <= 1:
                raise UserError(f"{name!r} is the last enabled admin: add another admin first")
        users[name] = dataclasses.replace(user, disabled=not enabled)
        self._write(users)
        return users[name]

    def set_password(self, name: str, password: str) -> User:
        """A new password for a user (an admin's reset)."""
        users = self._existing(name)
        _check_password(password)
        users[name] = dataclasses.replace(users[name], hash=hash_password(password))
        self._write(users)
        return users[name]

    def _existing(self, name: str) -> dict[str, User]:
        users = self.users()
        if name not in users:
            raise UserError(f"no user {name!r}")
        return users

    def ensure_first_admin(self) -> str | None:
        """On first start (no users file): create ``admin`` with a random password and return
        it, to be shown once; otherwise None."""
        if self.exists():
            return None
        password = secrets.token_urlsafe(12)
        self.add("admin", Role.ADMIN, password)
        return password

    def _write(self, users: dict[str, User]) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        body = {
            "users": [
                {"name": u.name, "role": u.role.value, "hash": u.hash, "disabled": u.disabled}
                for u in users.values()
            ]
        }
        tmp = self.path.with_name(self.path.name + ".tmp")
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "w") as f:
            json.dump(body, f, indent=2)
        tmp.replace(self.path)
