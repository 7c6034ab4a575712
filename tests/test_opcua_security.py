"""The OPC UA face's security in process: logins against the HMI's user store, rights by role,
the secure endpoint with the cell's own certificate, and junk on the wire."""

from __future__ import annotations

import asyncio
import contextlib
import stat

import pytest
from asyncua import Client, ua
from asyncua.crypto.cert_gen import setup_self_signed_certificate
from cryptography.x509.oid import ExtendedKeyUsageOID
from test_opcua_server import ACK, PASSWORD, call, client, controller, nodes, serving, settle

from cell.hmi.audit import AuditLog
from cell.opcua import OpcUaServer
from cell.opcua.auth import fixed_rights
from cell.packml import State


async def test_methods_need_a_login_and_a_bad_password_gets_no_session(tmp_path):
    _, ctl = controller()
    async with serving(ctl, tmp_path) as server:
        async with client(server.url) as c:
            n = await nodes(c)
            assert await n("PackML.Status.StateCurrentName").read_value() == "Stopped"
            with pytest.raises(ua.uaerrors.BadUserAccessDenied):
                await call(n("PackML"), n("PackML.Reset"))
            with pytest.raises(ua.uaerrors.BadUserAccessDenied):
                await n("PackML.Status.StateCurrent").write_value(
                    ua.Variant(6, ua.VariantType.Int32)
                )
        with pytest.raises(ua.uaerrors.BadUserAccessDenied):
            async with client(server.url, "op", password="wrong-password"):
                pass
        await settle(ctl)
        assert ctl.packml.state is State.STOPPED
    trail = AuditLog.in_data_dir(tmp_path).read()
    assert [(e["user"], e["action"], e["via"]) for e in trail] == [("op", "login_failed", "opcua")]


async def test_secure_endpoint_with_the_cells_own_certificate(tmp_path):
    _, ctl = controller()
    certs = tmp_path / "opcua"
    async with serving(ctl, tmp_path, cert_dir=certs) as server:
        assert stat.S_IMODE((certs / "server-key.pem").stat().st_mode) == 0o600
        policies = {e.SecurityPolicyUri.rsplit("#", 1)[-1] for e in await server_endpoints(server)}
        assert policies == {"None", "Basic256Sha256"}
        key, cert = tmp_path / "client-key.pem", tmp_path / "client-cert.der"
        await setup_self_signed_certificate(
            key,
            cert,
            "urn:test:client",
            "localhost",
            [ExtendedKeyUsageOID.CLIENT_AUTH],
            {"commonName": "test client"},
        )

        async def secure() -> Client:
            c = Client(server.url, timeout=5)
            c.application_uri = "urn:test:client"
            await c.set_security_string(f"Basic256Sha256,SignAndEncrypt,{cert},{key}")
            c.set_user("op")
            c.set_password(PASSWORD)
            return c

        async with await secure() as c:  # no trust list yet: any client certificate
            n = await nodes(c)
            assert await n("PackML.Status.StateCurrentName").read_value() == "Stopped"
            await call(n("PackML"), n("PackML.Reset"))
        await settle(ctl)
        assert ctl.packml.state is State.IDLE

        # A trust list that does not hold the client's certificate refuses it and keeps it in
        # rejected/; moved to trusted/, it is accepted.
        (certs / "trusted").mkdir()
        (certs / "trusted" / "other.der").write_bytes((certs / "server-cert.der").read_bytes())
        with pytest.raises(ua.uaerrors.BadCertificateUntrusted):
            async with await secure():
                pass
        [rejected] = list((certs / "rejected").iterdir())
        rejected.rename(certs / "trusted" / rejected.name)
        async with await secure() as c:
            n = await nodes(c)
            assert await n("PackML.Status.StateCurrentName").read_value() == "Idle"
    # A second start reuses the certificate it made.
    before = (certs / "server-cert.der").read_bytes()
    async with serving(ctl, tmp_path, cert_dir=certs):
        assert (certs / "server-cert.der").read_bytes() == before


async def server_endpoints(server: OpcUaServer) -> list[ua.EndpointDescription]:
    async with client(server.url) as c:
        return await c.get_endpoints()


async def test_garbage_on_the_wire_leaves_the_face_serving(tmp_path):
    _, ctl = controller()
    async with serving(ctl, tmp_path) as server:
        host, port = server.url.removeprefix("opc.tcp://").split("/")[0].split(":")
        for junk in (
            b"GET / HTTP/1.1\r\n\r\n",
            b"HELF\xff\xff\xff\x7f" + b"\x00" * 32,  # a Hello that claims 2 GiB
            b"MSGF\x20\x00\x00\x00" + b"\x01" * 24,  # a message on no secure channel
        ):
            reader, writer = await asyncio.open_connection(host, int(port))
            writer.write(junk)
            await writer.drain()
            with contextlib.suppress(ConnectionError, TimeoutError):
                await asyncio.wait_for(reader.read(), 1)
            writer.close()
            with contextlib.suppress(ConnectionError):
                await writer.wait_closed()
        async with client(server.url, "op") as c:
            n = await nodes(c)
            assert await n("PackML.Status.StateCurrentName").read_value() == "Stopped"
            await call(n("PackML"), n("PackML.Reset"))
        await settle(ctl)
        assert ctl.packml.state is State.IDLE


async def test_a_role_without_the_right_is_refused(tmp_path):
    _, ctl = controller()
    server = OpcUaServer(
        ctl,
        authenticator=lambda user, password: "viewer" if password == PASSWORD else None,
        rights=fixed_rights({"viewer": frozenset({"view"})}),
    )
    async with server, client(server.url, "someone") as c:
        n = await nodes(c)
        with pytest.raises(ua.uaerrors.BadUserAccessDenied):
            await call(n("PackML"), n("PackML.Reset"))
        with pytest.raises(ua.uaerrors.BadUserAccessDenied):
            await n("PackML.Alarms.ESTOP").call_method(
                ACK, ua.Variant(b"x", ua.VariantType.ByteString), ua.LocalizedText("x")
            )
    await settle(ctl)
    assert ctl.packml.state is State.STOPPED
