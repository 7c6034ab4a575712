"""The HMI's pages and assets: plain HTML, CSS and JavaScript files in ``cell/hmi/static/``,
shipped as package data (no build step, nothing from a CDN). A page needs a session (else a
redirect to the login page); what it shows it fetches from the API with the same rights."""

from __future__ import annotations

from typing import TYPE_CHECKING

from aiohttp import web

from cell.hmi.server import PUBLIC, STATIC, needs
from cell.hmi.users import Right

if TYPE_CHECKING:
    from cell.hmi.server import HmiServer

_TYPES = {".js": "text/javascript", ".css": "text/css", ".svg": "image/svg+xml"}


def _page(name: str) -> web.FileResponse:
    return web.FileResponse(STATIC / name, headers={"Content-Type": "text/html; charset=utf-8"})


def add_routes(app: web.Application, hmi: HmiServer) -> None:
    assets = {p.name for p in STATIC.iterdir() if p.suffix in _TYPES}

    @needs(PUBLIC)
    async def asset(request: web.Request) -> web.StreamResponse:
        name = request.match_info["name"]
        if name not in assets:
            raise web.HTTPNotFound()
        path = STATIC / name
        return web.FileResponse(path, headers={"Content-Type": _TYPES[path.suffix]})

    @needs(PUBLIC)
    async def login(request: web.Request) -> web.StreamResponse:
        return _page("login.html")

    @needs(Right.VIEW, page=True)
    async def overview(request: web.Request) -> web.StreamResponse:
        return _page("overview.html")

    @needs(Right.VIEW, page=True)
    async def alarms(request: web.Request) -> web.StreamResponse:
        return _page("alarms.html")

    @needs(Right.VIEW, page=True)
    async def results(request: web.Request) -> web.StreamResponse:
        return _page("results.html")

    @needs(Right.VIEW, page=True)
    async def part(request: web.Request) -> web.StreamResponse:
        return _page("part.html")

    @needs(Right.AUDIT, page=True)
    async def audit(request: web.Request) -> web.StreamResponse:
        return _page("audit.html")

    @needs(Right.USERS, page=True)
    async def users(request: web.Request) -> web.StreamResponse:
        return _page("users.html")

    app.router.add_get("/static/{name}", asset)
    app.router.add_get("/login", login)
    app.router.add_get("/", overview)
    app.router.add_get("/alarms", alarms)
    app.router.add_get("/results", results)
    app.router.add_get("/results/{id:\\d+}", part)
    app.router.add_get("/audit", audit)
    app.router.add_get("/users", users)
