"""The recipe authoring API on a real HMI server (127.0.0.1, a free port) over a controller on
the Fake PLC: engineers only (403 for operators, from the server), mesh uploads refused with the
reason and nothing kept, names that cannot leave the data folder, every edit checked with
``cell recipe check``'s code, saves as new versions with a diff, activation only while the cell
is Idle or Stopped and only of a version that would run, a plan that can be cancelled."""

from __future__ import annotations

import asyncio
import contextlib
import shutil
from collections.abc import AsyncIterator
from pathlib import Path

import aiohttp
import numpy as np
import pytest
import pytest_asyncio
import trimesh
import yaml
from fakes import make, start

from cell.hmi import DeviceInfo, HmiServer, Role, UserStore
from cell.hmi.sessions import CSRF_HEADER
from cell.recipe import versions

ROOT = Path(__file__).resolve().parents[1]
PASSWORD = "correct horse"
DEMO = yaml.safe_load((ROOT / "recipes" / "emblem-demo.yaml").read_text())
EMBLEM = ROOT / "recipes" / "parts" / "emblem.ply"


class Client:
    def __init__(self, base: str) -> None:
        self.base = base
        self.http = aiohttp.ClientSession(cookie_jar=aiohttp.CookieJar(unsafe=True))
        self.csrf = ""

    async def login(self, user: str) -> None:
        r = await self.http.post(
            self.base + "/api/login", json={"username": user, "password": PASSWORD}
        )
        assert r.status == 200, await r.text()
        self.csrf = (await r.json())["csrf"]

    async def get(self, path: str) -> tuple[int, dict]:
        async with self.http.get(self.base + path, allow_redirects=False) as r:
            return r.status, (await r.json() if r.content_type == "application/json" else {})

    async def post(self, path: str, body: object) -> tuple[int, dict]:
        h = {CSRF_HEADER: self.csrf}
        async with self.http.post(self.base + path, json=body, headers=h) as r:
            return r.status, await r.json()

    async def put(self, path: str, data: bytes) -> tuple[int, dict]:
        h = {CSRF_HEADER: self.csrf, "Content-Type": "application/octet-stream"}
        async with self.http.put(self.base + path, data=data, headers=h) as r:
            return r.status, await r.json()

    async def upload(self, name: str, data: bytes) -> tuple[int, dict]:
        status, begun = await self.post(
            "/api/authoring/uploads", {"filename": name, "size": len(data)}
        )
        if status != 200:
            return status, begun
        step = begun["piece_bytes"]
        for at in range(0, len(data), step):
            status, got = await self.put(
                f"/api/authoring/uploads/{begun['id']}?offset={at}", data[at : at + step]
            )
            assert status == 200, got
        return await self.post(f"/api/authoring/uploads/{begun['id']}/finish", {})


@pytest_asyncio.fixture
async def rig(tmp_path) -> AsyncIterator[tuple[HmiServer, object]]:
    users = UserStore.in_data_dir(tmp_path)
    users.add("olga", Role.OPERATOR, PASSWORD)
    users.add("erik", Role.ENGINEER, PASSWORD)
    _, ctl = make()
    hmi = HmiServer(ctl, tmp_path, [DeviceInfo("plc", "modbus", True)], cell_name="test-cell")
    await hmi.start()
    try:
        yield hmi, ctl
    finally:
        await hmi.close()


@contextlib.asynccontextmanager
async def client(hmi: HmiServer, user: str) -> AsyncIterator[Client]:
    c = Client(hmi.url)
    try:
        await c.login(user)
        yield c
    finally:
        await c.http.close()


def uploads_left(hmi: HmiServer) -> list[Path]:
    folder = versions.root(hmi.data_dir) / ".uploads"
    return sorted(folder.iterdir()) if folder.is_dir() else []


def demo_recipe(hmi: HmiServer, name: str = "emblem") -> dict:
    """The demo recipe as an engineer's draft, its mesh in the recipe's folder."""
    parts = versions.folder(hmi.data_dir, name) / "parts"
    parts.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(EMBLEM, parts / "emblem.ply")
    return {**DEMO, "name": name}


async def test_operators_get_403_from_the_server(rig):
    hmi, _ = rig
    async with client(hmi, "olga") as c:
        for path in ("/recipes", "/api/authoring/recipes", "/recipes/static/authoring.js"):
            status, body = await c.get(path)
            assert status == 403, path
        status, body = await c.post(
            "/api/authoring/plan", {"name": "x", "mesh": {"part": "emblem.ply"}}
        )
        assert status == 403 and body["error"] == "role operator may not author recipes"
    async with client(hmi, "erik") as c:
        status, body = await c.get("/api/authoring/recipes")
        assert status == 200 and "emblem.ply" in body["parts"] and body["state"] == "STOPPED"
        assert (await c.http.get(hmi.url + "/recipes")).status == 200


async def test_uploads_are_refused_with_the_reason_and_nothing_kept(rig, tmp_path):
    hmi, _ = rig
    async with client(hmi, "erik") as c:
        big = 32 * 1024 * 1024 + 1  # one byte over the limit
        status, body = await c.post("/api/authoring/uploads", {"filename": "x.stl", "size": big})
        assert status == 413 and "over the limit" in body["error"] and uploads_left(hmi) == []
        status, body = await c.post("/api/authoring/uploads", {"filename": "x.step", "size": 10})
        assert status == 400 and "STL, PLY or OBJ" in body["error"]
        # more bytes than declared: dropped
        status, begun = await c.post("/api/authoring/uploads", {"filename": "x.stl", "size": 4})
        status, body = await c.put(f"/api/authoring/uploads/{begun['id']}?offset=0", b"12345")
        assert status == 413 and uploads_left(hmi) == []

        status, body = await c.upload("junk.ply", b"this is not a mesh\n" * 50)
        assert status == 400 and "junk.ply: cannot be read as a mesh" in body["error"]
        status, body = await c.upload("empty.obj", b"# nothing here\n")
        assert status == 400 and "no triangles" in body["error"]
        metres = trimesh.load(EMBLEM, process=False)
        metres.apply_scale(0.001)
        status, body = await c.upload("metres.stl", metres.export(file_type="stl"))
        assert status == 400 and "not a part in millimetres" in body["error"]
        flat = trimesh.Trimesh(
            vertices=[[0, 0, 0], [50, 0, 0], [0, 50, 0], [100, 0, 0]],
            faces=[[0, 1, 2], [0, 1, 3]],  # the second has zero area
            process=False,
        )
        status, body = await c.upload("flat.ply", flat.export(file_type="ply"))
        assert status == 400 and "1 degenerate face(s)" in body["error"]
        assert uploads_left(hmi) == [] and versions.names(hmi.data_dir) == []

        status, body = await c.upload("emblem.ply", EMBLEM.read_bytes())
        assert status == 200 and body["mesh"]["faces"] == 6520
        assert max(body["mesh"]["extent_mm"]) < 200


@pytest.mark.parametrize("name", ["../x", "..", "a/b", "X", "/etc/passwd", "a\\b", ""])
async def test_names_cannot_escape_the_data_folder(rig, name):
    hmi, _ = rig
    async with client(hmi, "erik") as c:
        status, body = await c.post(
            "/api/authoring/plan", {"name": name, "mesh": {"part": "emblem.ply"}}
        )
        assert status == 400 and "recipe name" in body["error"]
        status, body = await c.post(
            "/api/authoring/plan", {"name": "ok", "mesh": {"part": "../../cell/data/sim-cell.yaml"}}
        )
        assert status == 400 and "part file name" in body["error"]
    assert not (hmi.data_dir.parent / "x").exists()


async def test_edits_are_checked_saved_as_versions_with_a_diff(rig):
    hmi, _ = rig
    recipe = demo_recipe(hmi)
    async with client(hmi, "erik") as c:
        status, body = await c.post("/api/authoring/check", {"name": "emblem", "recipe": recipe})
        assert status == 200 and body["check"]["ok"], body
        assert body["check"]["cycle_s"] > 0 and 0 < body["check"]["coverage_pct"] < 100

        bad = {
            **recipe,
            "captures": [{**recipe["captures"][0], "yaw_deg": 120}, *recipe["captures"][1:]],
        }
        status, body = await c.post("/api/authoring/check", {"name": "emblem", "recipe": bad})
        assert not body["check"]["ok"]
        assert (
            "captures[0].yaw_deg: expected a number in [-90.0, 90.0], got 120"
            in body["check"]["problems"][0]["text"]
        )

        far = {
            **recipe,
            "captures": [{**recipe["captures"][0], "standoff_mm": 1500}, *recipe["captures"][1:]],
        }
        status, body = await c.post("/api/authoring/recipes/emblem/save", {"recipe": far})
        assert status == 422 and body["error"] == "the recipe would not run; nothing saved"
        assert [p["kind"] for p in body["check"]["problems"]] == ["reach"]
        assert versions.versions(hmi.data_dir, "emblem") == []

        status, body = await c.post(
            "/api/authoring/recipes/emblem/save", {"recipe": recipe, "note": "first"}
        )
        assert (
            status == 200
            and body["version"]["version"] == 1
            and body["version"]["author"] == "erik"
        )
        moved = {
            **recipe,
            "captures": [{**recipe["captures"][0], "yaw_deg": 12.0}, *recipe["captures"][1:]],
        }
        status, body = await c.post("/api/authoring/recipes/emblem/save", {"recipe": moved})
        assert status == 200 and body["version"]["version"] == 2
        assert "-- yaw_deg: 10.0\n+- yaw_deg: 12.0\n" in body["diff"]

        status, body = await c.get("/api/authoring/recipes")
        (row,) = body["recipes"]
        assert [v["version"] for v in row["versions"]] == [1, 2] and row["active"] is None
        async with c.http.get(hmi.url + "/api/authoring/recipes/emblem/v/2/yaml") as r:
            exported = await r.text()
        assert r.status == 200 and "yaw_deg: 12.0" in exported and "version: 2" in exported
        status, body = await c.post("/api/authoring/recipes/emblem/import", {"yaml": exported})
        assert status == 200 and body["version"]["version"] == 3
        # an import cannot point the mesh outside the recipe's folder
        outside = exported.replace(
            "mesh: parts/emblem.ply", "mesh: ../../../recipes/parts/emblem.ply"
        )
        status, body = await c.post("/api/authoring/recipes/emblem/import", {"yaml": outside})
        assert status == 422 and body["check"]["problems"][0]["kind"] == "mesh"
    actions = [e["action"] for e in hmi.audit.read(100)]
    assert actions.count("recipe_save") == 2 and "recipe_import" in actions
    assert [v.version for v in versions.versions(hmi.data_dir, "emblem")] == [1, 2, 3]


async def test_activation_needs_idle_or_stopped_and_a_version_that_would_run(rig):
    hmi, ctl = rig
    async with client(hmi, "erik") as c:
        await c.post("/api/authoring/recipes/emblem/save", {"recipe": demo_recipe(hmi)})
        status, body = await c.post("/api/authoring/recipes/emblem/v/1/activate", {})
        assert status == 409 and body["error"] == "emblem v1 would not run on the cell"
        assert "no golden data" in body["check"]["problems"][0]["text"]
        await start(ctl)
        status, body = await c.post("/api/authoring/recipes/emblem/v/1/activate", {})
        assert status == 409 and "the cell is EXECUTE" in body["error"]
    assert versions.active(hmi.data_dir) == {}
    refused = [e for e in hmi.audit.read(100) if e["action"] == "recipe_activate_refused"]
    assert len(refused) == 2


async def test_a_plan_runs_in_the_background_and_can_be_cancelled(rig):
    hmi, _ = rig
    async with client(hmi, "erik") as c:
        plan = {"name": "emblem", "mesh": {"part": "emblem.ply"}, "step_deg": 30, "limit_deg": 60}
        status, body = await c.post("/api/authoring/plan", plan)
        assert status == 200 and body["job"]["state"] in ("queued", "running")
        jid = body["job"]["id"]
        status, second = await c.post("/api/authoring/plan", plan)
        assert status == 409 and "running" in second["error"]
        status, _ = await c.get("/api/status")  # the server answers while it plans
        assert status == 200
        status, body = await c.post(f"/api/authoring/jobs/{jid}/cancel", {})
        assert body["job"]["state"] in ("running", "cancelled")
        for _ in range(100):
            status, body = await c.get(f"/api/authoring/jobs/{jid}")
            if body["job"]["state"] not in ("queued", "running"):
                break
            await asyncio.sleep(0.1)
        assert body["job"]["state"] == "cancelled"
    assert (versions.folder(hmi.data_dir, "emblem") / "parts" / "emblem.ply").is_file()
    assert np.isfinite(body["job"]["elapsed_s"])
