"""The HMI's JSON API (docs/hmi.md). The guard in :mod:`cell.hmi.server` has checked the session,
the right and the CSRF token before any of these runs."""

from __future__ import annotations

import asyncio
import json
from typing import TYPE_CHECKING, Any

from aiohttp import web

from cell.hmi.alarms import history
from cell.hmi.server import PUBLIC, SESSION_KEY, needs, refuse
from cell.hmi.sessions import COOKIE
from cell.hmi.users import RIGHTS, Right
from cell.hmi.view import COMMAND_NAMES, allowed_commands
from cell.status import AlarmCode

UNLOCK_AFTER_S = 5.0  # a protective stop may be unlocked this long after it happened, not before

if TYPE_CHECKING:
    from cell.hmi.server import HmiServer


def _bad_query(error: str) -> web.HTTPBadRequest:
    return web.HTTPBadRequest(
        text=json.dumps({"ok": False, "error": error}), content_type="application/json"
    )


def _int(value: str | None, name: str) -> int | None:
    if value in (None, ""):
        return None
    try:
        return int(value)
    except ValueError:
        raise _bad_query(f"{name} must be a whole number") from None


def _float(value: str | None, name: str) -> float | None:
    if value in (None, ""):
        return None
    try:
        return float(value)
    except ValueError:
        raise _bad_query(f"{name} must be a number") from None


def add_routes(app: web.Application, hmi: HmiServer) -> None:
    def session_of(request: web.Request) -> dict[str, Any]:
        s = request[SESSION_KEY]
        return {
            "user": s.user,
            "role": s.role.value,
            "rights": sorted(r.value for r in RIGHTS[s.role]),
            "csrf": s.csrf,
            "idle_s": hmi.sessions.idle_s,
        }

    def audit(request: web.Request, action: str, **fields: Any) -> None:
        s = request[SESSION_KEY]
        hmi.audit.write(s.user, s.role.value, action, **fields)

    # ------------------------------------------------------------------ login
    @needs(PUBLIC)
    async def login(request: web.Request) -> web.StreamResponse:
        body = await hmi.json_body(request)
        if isinstance(body, web.Response):
            return body
        name, password = str(body.get("username", "")), str(body.get("password", ""))
        wait = hmi.login_blocked(name)
        if wait:
            return refuse(429, f"too many failed logins; try again in {wait:.0f} s")
        user = hmi.users.authenticate(name, password)
        if user is None:
            hmi.login_failed(name)
            hmi.audit.write(name[:32], "", "login_failed")
            return refuse(401, "wrong user name or password")
        hmi.login_ok(name)
        s = hmi.sessions.create(user.name, user.role)
        hmi.audit.write(user.name, user.role.value, "login")
        request[SESSION_KEY] = s
        resp = web.json_response({"ok": True, **session_of(request)})
        resp.set_cookie(COOKIE, s.token, httponly=True, samesite="Strict", path="/")
        return resp

    @needs(Right.VIEW)
    async def logout(request: web.Request) -> web.StreamResponse:
        audit(request, "logout")
        hmi.sessions.end(request.cookies.get(COOKIE))
        resp = web.json_response({"ok": True})
        resp.del_cookie(COOKIE, path="/")
        return resp

    @needs(Right.VIEW)
    async def session(request: web.Request) -> web.StreamResponse:
        return web.json_response({"ok": True, **session_of(request)})

    # ------------------------------------------------------------------ status and commands
    @needs(Right.VIEW)
    async def status(request: web.Request) -> web.StreamResponse:
        return web.json_response(hmi.status.snapshot().to_dict(), dumps=_dumps)

    @needs(Right.VIEW)
    async def view(request: web.Request) -> web.StreamResponse:
        return web.json_response(hmi.view(), dumps=_dumps)

    @needs(Right.VIEW)
    async def events(request: web.Request) -> web.StreamResponse:
        return await hmi.event_stream(request)

    @needs(Right.COMMAND)
    async def command(request: web.Request) -> web.StreamResponse:
        body = await hmi.json_body(request)
        if isinstance(body, web.Response):
            return body
        name = str(body.get("name", "")).lower()[:32]
        snap = hmi.status.snapshot()
        if name not in COMMAND_NAMES:
            audit(request, "command_refused", command=name, why="unknown")
            return refuse(400, f"unknown command {name!r}; known: {', '.join(COMMAND_NAMES)}")
        allowed = allowed_commands(snap)
        if name not in allowed:
            audit(request, "command_refused", command=name, state=snap.state.name)
            return refuse(
                409,
                f"command {name} is not accepted in state {snap.state.name}; "
                f"accepted there: {', '.join(allowed) or 'none'}",
                state=snap.state.name,
                allowed=allowed,
            )
        s = request[SESSION_KEY]
        hmi.controller.request(COMMAND_NAMES[name], f"HMI {s.user}")
        audit(request, "command", command=name, state=snap.state.name)
        return web.json_response({"ok": True, "queued": name, "state": snap.state.name}, status=202)

    @needs(Right.ACKNOWLEDGE)
    async def acknowledge(request: web.Request) -> web.StreamResponse:
        """``{"id": N}`` (one occurrence, as the page's rows send it), ``{"code": N}`` or
        ``{"codes": [N, ...]}`` (every open occurrence of each), through the controller as OPC
        UA and ``cell ctl`` do; nothing open to match is a 404, and a list with one such code
        acknowledges nothing."""
        body = await hmi.json_body(request)
        if isinstance(body, web.Response):
            return body
        open_alarms = hmi.status.open_alarms()
        s = request[SESSION_KEY]
        if "id" in body:
            oid = body["id"]
            if isinstance(oid, bool) or not isinstance(oid, int):
                return refuse(400, "id must be an alarm occurrence's id")
            if oid not in {a.id for a in open_alarms}:
                return refuse(404, f"no open alarm occurrence {oid} to acknowledge")
            done = hmi.controller.acknowledge(None, s.user, ids=[oid])
        else:
            raw = body["codes"] if "codes" in body else [body.get("code")]
            open_codes = {int(a.code) for a in open_alarms}
            if not isinstance(raw, list) or not raw or len(raw) > len(AlarmCode):
                return refuse(400, "send id: N, code: N or codes: [N, ...]")
            bad = [
                c
                for c in raw
                if isinstance(c, bool) or not isinstance(c, int) or c not in open_codes
            ]
            if bad:
                return refuse(404, f"no open alarm {bad[0]!r} to acknowledge")
            done = hmi.controller.acknowledge([AlarmCode(c) for c in raw], s.user)
        for a in done:
            audit(
                request,
                "acknowledge",
                alarm=a.code.name,
                code=int(a.code),
                occurrence=a.id,
                alarm_state=a.state,
            )
        hmi.hub.poke()
        acked = [a.to_dict() for a in done]
        return web.json_response(
            {"ok": True, "alarm": acked[0] if acked else None, "alarms": acked}, dumps=_dumps
        )

    @needs(Right.VIEW)
    async def alarm_history(request: web.Request) -> web.StreamResponse:
        """The journal, newest first: ``search`` (name, text, who acknowledged), ``state``,
        ``since``/``until`` (seconds since the epoch), ``last`` (at most 1000)."""
        q = request.query
        last = _int(q.get("last"), "last") or 200
        try:
            hits = history(
                hmi.status,
                q.get("search", "")[:100],
                q.get("state") or None,
                _float(q.get("since"), "since"),
                _float(q.get("until"), "until"),
                min(last, 1000),
            )
        except ValueError as exc:
            return refuse(400, str(exc))
        return web.json_response({"ok": True, "alarms": hits}, dumps=_dumps)

    @needs(Right.UNLOCK)
    async def robot_unlock(request: web.Request) -> web.StreamResponse:
        body = await hmi.json_body(request)
        if isinstance(body, web.Response):
            return body
        reason = str(body.get("reason", "")).strip()[:500]
        alarm = next(
            (a for a in hmi.status.snapshot().alarms if a.code is AlarmCode.ROBOT_PROTECTIVE_STOP),
            None,
        )
        refusal: tuple[int, str] | None = None
        if alarm is None:
            refusal = (409, "the robot is not in a protective stop")
        elif len(reason) < 3:
            refusal = (400, "give the reason for the unlock (it goes to the audit log)")
        elif (age := hmi.clock() - alarm.raised_at) < UNLOCK_AFTER_S:
            refusal = (
                409,
                f"unlock refused until {UNLOCK_AFTER_S:.0f} s after the stop ({age:.1f} s)",
            )
        elif hmi.unlock is None:
            refusal = (501, "this cell offers no protective-stop unlock")
        if refusal is not None:
            audit(request, "unlock_refused", reason=reason, why=refusal[1])
            return refuse(*refusal)
        assert hmi.unlock is not None
        try:
            await hmi.unlock()
        except Exception as exc:  # the robot said no: tell the engineer, keep the record
            audit(request, "unlock_failed", reason=reason, error=str(exc))
            return refuse(502, f"the robot refused the unlock: {exc}")
        audit(request, "unlock", reason=reason)
        return web.json_response({"ok": True, "unlocked": True})

    # ------------------------------------------------------------------ results
    @needs(Right.VIEW)
    async def parts(request: web.Request) -> web.StreamResponse:
        q = request.query
        verdict = q.get("verdict") or None
        try:
            rows = hmi.results.parts(
                verdict=verdict.upper() if verdict else None,
                serial=_int(q.get("serial"), "serial"),
                since=_float(q.get("since"), "since"),
                until=_float(q.get("until"), "until"),
                limit=min(_int(q.get("limit"), "limit") or 200, 1000),
            )
        except ValueError as exc:
            return refuse(400, str(exc))
        return web.json_response(
            {"ok": True, "source": hmi.results.source, "parts": rows}, dumps=_dumps
        )

    @needs(Right.VIEW)
    async def part(request: web.Request) -> web.StreamResponse:
        pid = _int(request.match_info["id"], "id")
        found = None if pid is None else hmi.results.part(pid)
        if found is None:
            return refuse(404, f"no part {request.match_info['id']} in the results store")
        return web.json_response({"ok": True, **found}, dumps=_dumps)

    @needs(Right.VIEW)
    async def last_part(request: web.Request) -> web.StreamResponse:
        last = hmi.status.snapshot().last_result
        found = None if last is None else hmi.results.latest_of_serial(last.serial)
        return web.json_response({"ok": True, "stored": found}, dumps=_dumps)

    @needs(Right.VIEW)
    async def image(request: web.Request) -> web.StreamResponse:
        m = request.match_info
        path = hmi.results.image(
            _int(m["id"], "id") or 0, _int(m["capture"], "capture") or 0, m["kind"]
        )
        if path is None:
            return refuse(404, "no such image")
        return web.FileResponse(path, headers={"Content-Type": "image/png"})

    @needs(Right.VIEW)
    async def parts_csv(request: web.Request) -> web.StreamResponse:
        if hmi.results.store is None:
            return refuse(404, "this cell has no results store (it does not inspect)")
        data = await asyncio.to_thread(hmi.results.csv)
        return web.Response(
            body=data,
            content_type="text/csv",
            headers={"Content-Disposition": 'attachment; filename="results.csv"'},
        )

    # ------------------------------------------------------------------ engineers and admins
    @needs(Right.AUDIT)
    async def audit_log(request: web.Request) -> web.StreamResponse:
        q = request.query
        last = min(_int(q.get("last"), "last") or 200, 5000)
        return web.json_response(
            {"ok": True, "entries": hmi.audit.read(last, q.get("search", "")[:100])}
        )

    app.router.add_post("/api/login", login)
    app.router.add_post("/api/logout", logout)
    app.router.add_get("/api/session", session)
    app.router.add_get("/api/status", status)
    app.router.add_get("/api/view", view)
    app.router.add_get("/api/events", events)
    app.router.add_post("/api/command", command)
    app.router.add_post("/api/alarms/ack", acknowledge)
    app.router.add_post("/api/robot/unlock", robot_unlock)
    app.router.add_get("/api/alarms/history", alarm_history)
    app.router.add_get("/api/parts", parts)
    app.router.add_get("/api/parts.csv", parts_csv)
    app.router.add_get("/api/parts/last", last_part)
    app.router.add_get("/api/parts/{id:\\d+}", part)
    app.router.add_get("/api/parts/{id:\\d+}/captures/{capture:\\d+}/{kind}", image)
    app.router.add_get("/api/audit", audit_log)


def _dumps(value: Any) -> str:
    return json.dumps(value, default=str)
