"""The authoring pages' routes. The HMI's guard checks the session and the CSRF token; every
route here then asks for the engineer's role (engineer or admin) and answers anyone else 403,
pages and API alike: the page only hides what the server refuses."""

from __future__ import annotations

import asyncio
import json
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from aiohttp import web

from cell.hmi.authoring.service import Authoring, AuthoringError, plan_options
from cell.hmi.authoring.uploads import PIECE_BYTES, UploadError
from cell.hmi.server import SESSION_KEY, needs, refuse
from cell.hmi.users import Right, Role
from cell.recipe import versions

if TYPE_CHECKING:
    from cell.hmi.server import HmiServer

STATIC = Path(__file__).with_name("static")
AUTHORS = (Role.ENGINEER, Role.ADMIN)
_TYPES = {".js": "text/javascript", ".css": "text/css", ".html": "text/html; charset=utf-8"}
Handler = Callable[[web.Request], Awaitable[web.StreamResponse]]
_WARM = web.AppKey("authoring_warm_up", asyncio.Future)


def author(page: bool = False) -> Callable[[Handler], Handler]:
    """A route for engineers: the guard's session and CSRF checks (``Right.VIEW``), then the
    role, so an operator gets 403 from the server whatever the page shows."""

    def wrap(handler: Handler) -> Handler:
        async def guarded(request: web.Request) -> web.StreamResponse:
            role = request[SESSION_KEY].role
            if role not in AUTHORS:
                return refuse(403, f"role {role.value} may not author recipes", need="engineer")
            try:
                return await handler(request)
            except AuthoringError as exc:
                return refuse(exc.status, str(exc), **exc.extra)
            except UploadError as exc:
                return refuse(exc.status, str(exc))
            except (versions.VersionError, ValueError) as exc:
                return refuse(400, str(exc))

        guarded.__name__ = handler.__name__
        return needs(Right.VIEW, page=page)(guarded)

    return wrap


def add_routes(app: web.Application, hmi: HmiServer) -> None:
    """The recipe authoring pages and API on the HMI's app (cell.hmi.server registers them)."""
    svc = Authoring(
        hmi.data_dir, getattr(hmi, "authoring_config", None), getattr(hmi, "teach", None)
    )
    app.on_cleanup.append(lambda _app: svc.close())

    async def warm_up(_app: web.Application) -> None:  # cell plan's own choices, read once
        task = asyncio.get_running_loop().run_in_executor(None, plan_options)
        _app[_WARM] = task

    app.on_startup.append(warm_up)

    def who(request: web.Request) -> tuple[str, str]:
        s = request[SESSION_KEY]
        return s.user, s.role.value

    def audit(request: web.Request, action: str, **fields: Any) -> None:
        user, role = who(request)
        hmi.audit.write(user, role, action, **fields)

    async def body_of(request: web.Request) -> dict[str, Any]:
        body = await hmi.json_body(request)
        if isinstance(body, web.Response):
            raise AuthoringError(
                json.loads(body.text or "{}").get("error", "bad body"), body.status
            )
        return body

    def name_of(request: web.Request) -> str:
        return versions.check_name(request.match_info["name"])

    def number_of(request: web.Request) -> int:
        return int(request.match_info["n"])

    # ------------------------------------------------------------------ pages and assets
    @author(page=True)
    async def page(request: web.Request) -> web.StreamResponse:
        return web.FileResponse(STATIC / "recipes.html", headers={"Content-Type": _TYPES[".html"]})

    @author()
    async def asset(request: web.Request) -> web.StreamResponse:
        name = request.match_info["file"]
        path = STATIC / name
        if path.suffix not in (".js", ".css") or not path.is_file() or path.name != name:
            raise web.HTTPNotFound()
        return web.FileResponse(path, headers={"Content-Type": _TYPES[path.suffix]})

    # ------------------------------------------------------------------ recipes
    @author()
    async def catalogue(request: web.Request) -> web.StreamResponse:
        snap = hmi.status.snapshot()
        options = await asyncio.to_thread(plan_options)
        return web.json_response(
            {"ok": True, "state": snap.state.name, "plan_options": options, **svc.catalogue()}
        )

    @author()
    async def version(request: web.Request) -> web.StreamResponse:
        return web.json_response(
            {"ok": True, **await svc.version(name_of(request), number_of(request))}
        )

    @author()
    async def export(request: web.Request) -> web.StreamResponse:
        name, n = name_of(request), number_of(request)
        path = versions.version_path(hmi.data_dir, name, n)
        return web.Response(
            text=path.read_text(),
            content_type="application/yaml",
            headers={"Content-Disposition": f'attachment; filename="{name}-v{n}.yaml"'},
        )

    @author()
    async def picture(request: web.Request) -> web.StreamResponse:
        path = versions.version_path(hmi.data_dir, name_of(request), number_of(request))
        png = path.with_suffix(".plan.png")
        if not png.is_file():
            raise web.HTTPNotFound()
        return web.FileResponse(png, headers={"Content-Type": "image/png"})

    @author()
    async def preview(request: web.Request) -> web.StreamResponse:
        index = int(request.match_info["i"])
        png = await svc.preview(name_of(request), number_of(request), index)
        return web.FileResponse(png, headers={"Content-Type": "image/png"})

    # ------------------------------------------------------------------ uploads
    @author()
    async def upload_begin(request: web.Request) -> web.StreamResponse:
        body = await body_of(request)
        up = svc.uploads.begin(str(body.get("filename", "")), body.get("size"))
        return web.json_response({"ok": True, "id": up.id, "piece_bytes": PIECE_BYTES})

    @author()
    async def upload_piece(request: web.Request) -> web.StreamResponse:
        try:
            offset = int(request.query.get("offset", ""))
        except ValueError:
            return refuse(400, "offset: the piece's first byte, a whole number")
        data = await request.read()
        up = svc.uploads.piece(request.match_info["id"], offset, data)
        return web.json_response({"ok": True, "received": up.received, "size": up.size})

    @author()
    async def upload_finish(request: web.Request) -> web.StreamResponse:
        up = await asyncio.to_thread(svc.uploads.finish, request.match_info["id"])
        return web.json_response(
            {"ok": True, "id": up.id, "filename": up.filename, "mesh": up.summary}
        )

    # ------------------------------------------------------------------ plan and jobs
    @author()
    async def plan(request: web.Request) -> web.StreamResponse:
        body = await body_of(request)
        user, _ = who(request)
        job = svc.start_plan(body, user)
        audit(request, "recipe_plan", recipe=job.name, job=job.id)
        return web.json_response({"ok": True, "job": job.to_dict()})

    def job_of(request: web.Request) -> Any:
        job = svc.jobs.get(request.match_info["id"])
        if job is None:
            raise AuthoringError("no such job", 404)
        return job

    @author()
    async def job(request: web.Request) -> web.StreamResponse:
        j = job_of(request)
        svc.progress(j)
        return web.json_response({"ok": True, "job": j.to_dict()})

    @author()
    async def job_cancel(request: web.Request) -> web.StreamResponse:
        j = job_of(request)
        await svc.jobs.cancel(j)
        audit(request, f"recipe_{j.kind}_cancel", recipe=j.name, job=j.id)
        return web.json_response({"ok": True, "job": j.to_dict()})

    @author()
    async def job_picture(request: web.Request) -> web.StreamResponse:
        j = job_of(request)
        png = j.folder / f"{j.name}.plan.png"
        if j.kind != "plan" or not png.is_file():
            raise web.HTTPNotFound()
        return web.FileResponse(png, headers={"Content-Type": "image/png"})

    # ------------------------------------------------------------------ check, save, import
    @author()
    async def check(request: web.Request) -> web.StreamResponse:
        body = await body_of(request)
        result = await svc.check(str(body.get("name", "")), body.get("recipe"))
        return web.json_response({"ok": True, "check": result})

    @author()
    async def save(request: web.Request) -> web.StreamResponse:
        body = await body_of(request)
        name = name_of(request)
        user, _ = who(request)
        plan_dir = body.get("plan_dir")
        out = await svc.save(
            name, body.get("recipe"), str(body.get("note", "")), user,
            str(plan_dir) if plan_dir else None,
        )  # fmt: skip
        v = out["version"]
        audit(request, "recipe_save", recipe=name, version=v["version"], sha256=v["sha256"])
        return web.json_response({"ok": True, **out})

    @author()
    async def import_yaml(request: web.Request) -> web.StreamResponse:
        body = await body_of(request)
        name = name_of(request)
        import yaml

        try:
            recipe = yaml.safe_load(str(body.get("yaml", "")))
        except yaml.YAMLError as exc:
            raise AuthoringError(f"not valid YAML: {exc}") from exc
        user, _ = who(request)
        out = await svc.save(name, recipe, "imported", user)
        v = out["version"]
        audit(request, "recipe_import", recipe=name, version=v["version"], sha256=v["sha256"])
        return web.json_response({"ok": True, **out})

    # ------------------------------------------------------------------ teach and activate
    @author()
    async def teach(request: web.Request) -> web.StreamResponse:
        body = await body_of(request)
        name, n = name_of(request), number_of(request)
        job = svc.start_teach(name, n, body.get("parts"))
        audit(request, "recipe_teach", recipe=name, version=n, parts=body.get("parts"), job=job.id)
        return web.json_response({"ok": True, "job": job.to_dict()})

    @author()
    async def confirm(request: web.Request) -> web.StreamResponse:
        body = await body_of(request)
        name, n = name_of(request), number_of(request)
        user, _ = who(request)
        job = svc.start_confirm(name, n, body.get("faces"), user)
        audit(
            request, "recipe_confirm", recipe=name, version=n, faces=body.get("faces"), job=job.id
        )
        return web.json_response({"ok": True, "job": job.to_dict()})

    def alarms_now() -> list[str]:
        """The cell's active alarms, the most urgent first, for a refusal (why it ABORTED)."""
        alarms = sorted(hmi.status.snapshot().alarms, key=lambda a: (a.priority, int(a.code)))
        return [f"{a.code.name}: {a.text}" for a in alarms]

    @author()
    async def activate(request: web.Request) -> web.StreamResponse:
        name, n = name_of(request), number_of(request)
        state = hmi.status.snapshot().state.name
        live = getattr(hmi, "activation", None)
        try:
            out = await svc.activate(
                name, n, lambda: hmi.status.snapshot().state.name, live, alarms_now
            )
        except AuthoringError as exc:
            audit(request, "recipe_activate_refused", recipe=name, version=n, why=str(exc))
            raise
        audit(request, "recipe_activate", state=state, **out)
        return web.json_response({"ok": True, **out})

    r = app.router
    r.add_get("/recipes", page)
    r.add_get("/recipes/static/{file}", asset)
    r.add_get("/api/authoring/recipes", catalogue)
    r.add_get("/api/authoring/recipes/{name}/v/{n:\\d{1,9}}", version)
    r.add_get("/api/authoring/recipes/{name}/v/{n:\\d{1,9}}/yaml", export)
    r.add_get("/api/authoring/recipes/{name}/v/{n:\\d{1,9}}/picture", picture)
    r.add_get("/api/authoring/recipes/{name}/v/{n:\\d{1,9}}/preview/{i:\\d{1,4}}", preview)
    r.add_post("/api/authoring/recipes/{name}/save", save)
    r.add_post("/api/authoring/recipes/{name}/import", import_yaml)
    r.add_post("/api/authoring/recipes/{name}/v/{n:\\d{1,9}}/teach", teach)
    r.add_post("/api/authoring/recipes/{name}/v/{n:\\d{1,9}}/activate", activate)
    r.add_post("/api/authoring/recipes/{name}/v/{n:\\d{1,9}}/confirm", confirm)
    r.add_post("/api/authoring/uploads", upload_begin)
    r.add_put("/api/authoring/uploads/{id}", upload_piece)
    r.add_post("/api/authoring/uploads/{id}/finish", upload_finish)
    r.add_post("/api/authoring/plan", plan)
    r.add_post("/api/authoring/check", check)
    r.add_get("/api/authoring/jobs/{id}", job)
    r.add_post("/api/authoring/jobs/{id}/cancel", job_cancel)
    r.add_get("/api/authoring/jobs/{id}/picture", job_picture)
