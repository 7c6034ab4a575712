"""The server's own certificate for the secure endpoint (Basic256Sha256, SignAndEncrypt).

Generated on first start into the cell's data folder (``DATA/opcua/server-key.pem``, mode 0600,
and ``DATA/opcua/server-cert.der``), self-signed, valid one year, with the application URI and
host name in its subject alternative names; regenerated when missing or no longer valid for
them. A plant that runs its own CA replaces the two files with its own. :class:`ClientTrust` is
the trust list for client certificates.
"""

from __future__ import annotations

import asyncio
import logging
import os
import socket
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from asyncua import ua
from asyncua.common.utils import ServiceError
from asyncua.crypto.cert_gen import setup_self_signed_certificate
from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.x509.oid import ExtendedKeyUsageOID

log = logging.getLogger(__name__)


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


class ClientTrust:
    """Which client certificates the secure endpoint accepts: ``DATA/opcua/trusted/`` (DER or
    PEM files). While that folder holds none, any client certificate is accepted (commissioning:
    the user's password is still checked); once it holds one, only those certificates are, and
    any other is refused with BadCertificateUntrusted and kept in ``DATA/opcua/rejected/`` for
    an engineer to move to ``trusted/``. The folder is read at every session."""

    def __init__(self, folder: Path) -> None:
        self.trusted = folder / "trusted"
        self.rejected = folder / "rejected"

    async def __call__(self, cert: x509.Certificate, app_description: Any) -> None:
        await asyncio.to_thread(self._check, cert)

    def _check(self, cert: x509.Certificate) -> None:
        if cert.not_valid_after_utc < datetime.now(UTC):
            raise ServiceError(ua.StatusCodes.BadCertificateTimeInvalid)
        trusted = self._fingerprints()
        if not trusted:
            return
        fingerprint = cert.fingerprint(hashes.SHA256())
        if fingerprint in trusted:
            return
        self.rejected.mkdir(parents=True, exist_ok=True)
        (self.rejected / f"{fingerprint.hex()[:16]}.der").write_bytes(
            cert.public_bytes(serialization.Encoding.DER)
        )
        log.warning("OPC UA client certificate %s refused: not in %s", cert.subject, self.trusted)
        raise ServiceError(ua.StatusCodes.BadCertificateUntrusted)

    def _fingerprints(self) -> set[bytes]:
        out: set[bytes] = set()
        if not self.trusted.is_dir():
            return out
        for path in sorted(self.trusted.iterdir()):
            data = path.read_bytes() if path.is_file() else b""
            try:
                if data.startswith(b"-----BEGIN"):
                    cert = x509.load_pem_x509_certificate(data)
                else:
                    cert = x509.load_der_x509_certificate(data)
            except ValueError:
                log.warning("OPC UA trust list: %s is not a certificate", path)
                continue
            out.add(cert.fingerprint(hashes.SHA256()))
        return out
