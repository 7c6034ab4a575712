"""The admin's users API (``Right.USERS``; the guard answers 403 to every other role): list,
add, disable/enable and reset a password. Every change and every refused change goes to the
audit log with the admin's name; no password is ever written there or sent back, except a
generated one, once, to the admin who asked for it. Disabling a user or resetting their
password ends that user's open sessions at once."""

from __future__ import annotations

import secrets
from typing import TYPE_CHECKING, Any

from aiohttp import web

from cell.hmi.server import SESSION_KEY, needs, refuse
from cell.hmi.users import Right, User, UserError

if TYPE_CHECKING:
    from cell.hmi.server import HmiServer


def user_dict(u: User) -> dict[str, Any]:
    return {"name": u.name, "role": u.role.value, "disabled": u.disabled}


def add_routes(app: web.Application, hmi: HmiServer) -> None:
    def audit(request: web.Request, action: str, **fields: Any) -> None:
        s = request[SESSION_KEY]
        hmi.audit.write(s.user, s.role.value, action, **fields)

    def refused(request: web.Request, action: str, name: str, exc: UserError) -> web.Response:
        audit(request, "user_change_refused", change=action, name=name[:32], why=str(exc))
        return refuse(404 if str(exc).startswith("no user") else 400, str(exc))

    @needs(Right.USERS)
    async def users(request: web.Request) -> web.StreamResponse:
        listed = [user_dict(u) for u in hmi.users.users().values()]
        return web.json_response({"ok": True, "users": listed})

    @needs(Right.USERS)
    async def add_user(request: web.Request) -> web.StreamResponse:
        body = await hmi.json_body(request)
        if isinstance(body, web.Response):
            return body
        name, role = str(body.get("name", "")), str(body.get("role", ""))
        try:
            user = hmi.users.add(name, role, str(body.get("password", "")))
        except UserError as exc:
            return refused(request, "add", name, exc)
        audit(request, "user_add", name=user.name, new_role=user.role.value)
        return web.json_response({"ok": True, **user_dict(user)})

    @needs(Right.USERS)
    async def set_enabled(request: web.Request) -> web.StreamResponse:
        body = await hmi.json_body(request)
        if isinstance(body, web.Response):
            return body
        name, enabled = request.match_info["name"], body.get("enabled")
        if not isinstance(enabled, bool):
            return refuse(400, "send enabled: true or false")
        if not enabled and name == request[SESSION_KEY].user:
            return refused(request, "disable", name, UserError("an admin cannot disable itself"))
        try:
            user = hmi.users.set_enabled(name, enabled)
        except UserError as exc:
            return refused(request, "enable" if enabled else "disable", name, exc)
        ended = 0 if enabled else hmi.sessions.end_user(name)
        audit(
            request, "user_enable" if enabled else "user_disable", name=name, sessions_ended=ended
        )
        return web.json_response({"ok": True, **user_dict(user)})

    @needs(Right.USERS)
    async def reset_password(request: web.Request) -> web.StreamResponse:
        """``{"password": "..."}`` sets it; ``{}`` makes a random one, shown once in the answer."""
        body = await hmi.json_body(request)
        if isinstance(body, web.Response):
            return body
        name = request.match_info["name"]
        given = body.get("password")
        if given is not None and not isinstance(given, str):
            return refuse(400, "password must be a string (or left out: one is made for you)")
        password = given if given else secrets.token_urlsafe(12)
        try:
            user = hmi.users.set_password(name, password)
        except UserError as exc:
            return refused(request, "password_reset", name, exc)
        ended = hmi.sessions.end_user(name)
        audit(request, "user_password_reset", name=name, generated=not given, sessions_ended=ended)
        answer: dict[str, Any] = {"ok": True, **user_dict(user)}
        if not given:
            answer["password"] = password
        return web.json_response(answer)

    app.router.add_get("/api/users", users)
    app.router.add_post("/api/users", add_user)
    app.router.add_post("/api/users/{name}/enabled", set_enabled)
    app.router.add_post("/api/users/{name}/password", reset_password)
