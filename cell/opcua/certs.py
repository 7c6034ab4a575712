"""The server's own certificate for the secure endpoint (Basic256Sha256, SignAndEncrypt).

Generated on first start into the cell's data folder (``DATA/opcua/server-key.pem``, mode 0600,
and ``DATA/opcua/server-cert.der``), self-signed, valid one year, with the application URI and
host name in its subject alternative names; regenerated when missing or no longer valid for
them. A plant that runs its own CA replaces the two files with its own.
"""

from __future__ import annotations

import asyncio
import os
import socket
from pathlib import Path

from asyncua.crypto.cert_gen import setup_self_signed_certificate
from cryptography.x509.oid import ExtendedKeyUsageOID


async def ensure_certificate(folder: Path, app_uri: str, cell_name: str) -> tuple[Path, Path]:
    """``(certificate, private key)`` in ``folder``, generated where missing."""
    await asyncio.to_thread(folder.mkdir, parents=True, exist_ok=True)
    key, cert = folder / "server-key.pem", folder / "server-cert.der"
    await setup_self_signed_certificate(
        key,
        cert,
        app_uri,
        socket.gethostname(),
        [ExtendedKeyUsageOID.CLIENT_AUTH, ExtendedKeyUsageOID.SERVER_AUTH],
        {"commonName": f"{cell_name} OPC UA", "organizationName": "inspection-cell"},
    )
    os.chmod(key, 0o600)
    return cert, key
