"""The admin's users API: list, add, disable/enable, reset a password; 403 for every other role,
each change (and each refused one) in the audit log, never a password."""

from __future__ import annotations

import pytest
from test_hmi_api import PASSWORD, client, rig  # noqa: F401  (the HMI rig: olga, erik, ada)

from cell.hmi import Role, UserError, UserStore


async def test_only_an_admin_may_manage_users(rig):  # noqa: F811
    for user in ("olga", "erik"):
        async with client(rig, user) as c:
            assert (await c.get("/api/users")).status == 403
            assert (await c.get("/users")).status == 403  # the page too, not only the API
            for path, body in (
                ("/api/users", {"name": "max", "role": "admin", "password": "x" * 12}),
                ("/api/users/olga/enabled", {"enabled": False}),
                ("/api/users/ada/password", {"password": "y" * 12}),
            ):
                assert (await c.post(path, body)).status == 403, (user, path)
    assert UserStore.in_data_dir(rig.hmi.data_dir).get("ada").hash  # nothing changed
    assert UserStore.in_data_dir(rig.hmi.data_dir).get("max") is None


async def test_an_admin_adds_disables_enables_and_resets(rig):  # noqa: F811
    async with client(rig, "ada") as admin:
        assert (await admin.get("/users")).status == 200
        listed = (await (await admin.get("/api/users")).json())["users"]
        assert {u["name"]: (u["role"], u["disabled"]) for u in listed} == {
            "olga": ("operator", False),
            "erik": ("engineer", False),
            "ada": ("admin", False),
        }
        r = await admin.post(
            "/api/users", {"name": "max", "role": "engineer", "password": "m" * 10}
        )
        assert r.status == 200 and (await r.json())["role"] == "engineer"
        bad = await admin.post(
            "/api/users", {"name": "Max!", "role": "operator", "password": "m" * 9}
        )
        assert bad.status == 400 and "user name" in (await bad.json())["error"]

        async with client(rig, "olga") as olga:
            assert (await olga.get("/api/status")).status == 200
            r = await admin.post("/api/users/olga/enabled", {"enabled": False})
            assert r.status == 200 and (await r.json())["disabled"] is True
            assert (await olga.get("/api/status")).status == 401  # her session ended at once
        async with client(rig) as anonymous:
            r = await anonymous.post(
                "/api/login", {"username": "olga", "password": PASSWORD}, csrf=False
            )
        assert r.status == 401
        assert (await admin.post("/api/users/olga/enabled", {"enabled": True})).status == 200
        async with client(rig, "olga"):
            pass  # she logs in again

        assert (await admin.post("/api/users/ada/enabled", {"enabled": False})).status == 400
        assert (await admin.post("/api/users/nobody/enabled", {"enabled": True})).status == 404
        assert (await admin.post("/api/users/olga/enabled", {"enabled": "no"})).status == 400

        r = await admin.post("/api/users/erik/password", {"password": "new secret 1"})
        assert r.status == 200 and "password" not in await r.json()
        r = await admin.post("/api/users/erik/password", {})
        made = (await r.json())["password"]
        users = UserStore.in_data_dir(rig.hmi.data_dir)
        assert users.authenticate("erik", PASSWORD) is None
        assert users.authenticate("erik", made) is not None
        r = await admin.post("/api/users/erik/password", {"password": "short"})
        assert r.status == 400
    actions = [(e["user"], e["action"], e.get("name")) for e in rig.hmi.audit.read(100)]
    for expected in (
        ("ada", "user_add", "max"),
        ("ada", "user_disable", "olga"),
        ("ada", "user_enable", "olga"),
        ("ada", "user_password_reset", "erik"),
        ("ada", "user_change_refused", "ada"),
    ):
        assert expected in actions
    log = rig.hmi.audit.path.read_text()
    assert made not in log and "new secret 1" not in log and "m" * 10 not in log


def test_the_last_enabled_admin_cannot_be_disabled(tmp_path):
    users = UserStore.in_data_dir(tmp_path)
    users.add("ada", Role.ADMIN, PASSWORD)
    with pytest.raises(UserError, match="last enabled admin"):
        users.set_enabled("ada", False)
    users.add("bo", Role.ADMIN, PASSWORD)
    assert users.set_enabled("ada", False).disabled
    assert users.authenticate("ada", PASSWORD) is None  # disabled: no login
    with pytest.raises(UserError, match="last enabled admin"):
        users.set_enabled("bo", False)


def test_cell_users_list_marks_a_disabled_user(tmp_path, capsys):
    from cell.cli import main

    users = UserStore.in_data_dir(tmp_path)
    users.add("ada", Role.ADMIN, PASSWORD)
    users.add("olga", Role.OPERATOR, PASSWORD)
    users.set_enabled("olga", False)
    assert main(["users", "list", "--data", str(tmp_path)]) == 0
    assert capsys.readouterr().out.splitlines() == ["ada\tadmin", "olga\toperator\tdisabled"]
