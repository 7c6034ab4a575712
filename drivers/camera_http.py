"""The settings and clock endpoints of a network camera that speaks the camera-twin transport
(``GET/PUT /settings``, ``GET /time``: :mod:`cell.protocols.camera_stream`). Blocking
(``urllib``); :class:`drivers.opencv_camera.OpenCvCamera` calls it off the event loop.
"""

from __future__ import annotations

import json
import urllib.error
import urllib.request
from dataclasses import dataclass
from typing import Any
from urllib.parse import urlsplit, urlunsplit

from cell.hal import CameraSettings, DeviceDisconnected, DeviceProtocolError, SettingRefused
from cell.protocols import camera_stream as P


@dataclass(frozen=True)
class ClockSync:
    """The camera's clock minus ours (``offset_s``), known to within ``uncertainty_s``."""

    offset_s: float
    uncertainty_s: float


def base_url(stream_url: str) -> str:
    """``http://host:port`` of a stream URL."""
    parts = urlsplit(stream_url)
    return urlunsplit((parts.scheme, parts.netloc, "", "", ""))


class HttpCameraControl:
    """One network camera's control endpoints; ``who`` names the device in every error."""

    def __init__(self, base: str, who: str, timeout_s: float) -> None:
        self.base = base.rstrip("/")
        self.who = who
        self.timeout_s = timeout_s

    def _call(self, method: str, path: str, body: dict[str, Any] | None = None) -> dict[str, Any]:
        url = self.base + path
        data = json.dumps(body).encode() if body is not None else None
        req = urllib.request.Request(url, data=data, method=method)
        if data is not None:
            req.add_header("Content-Type", "application/json")
        try:
            with urllib.request.urlopen(req, timeout=self.timeout_s) as resp:
                raw = resp.read()
        except urllib.error.HTTPError as exc:
            raw = exc.read()
            try:
                answer = json.loads(raw)
            except ValueError:
                answer = {}
            answer["_status"] = exc.code
            if exc.code in (400, 409):
                return dict(answer)
            raise DeviceProtocolError(self.who, f"{method} {url}: HTTP {exc.code}") from exc
        except (urllib.error.URLError, OSError, TimeoutError) as exc:
            reason = getattr(exc, "reason", exc)
            raise DeviceDisconnected(self.who, f"cannot reach {url}: {reason}") from exc
        try:
            answer = json.loads(raw)
        except ValueError as exc:
            raise DeviceProtocolError(self.who, f"{method} {url}: not JSON: {raw[:80]!r}") from exc
        if not isinstance(answer, dict):
            raise DeviceProtocolError(self.who, f"{method} {url}: not a JSON object")
        answer["_status"] = 200
        return answer

    def info(self) -> dict[str, Any]:
        """``GET /settings``: settings, generation, sensor size, formats."""
        return self._call("GET", P.SETTINGS_PATH)

    def put(self, settings: CameraSettings) -> tuple[CameraSettings, int]:
        """Apply ``settings``; returns the read-back and its generation.

        Raises :class:`SettingRefused` with the device's own account of what it refused.
        """
        answer = self._call("PUT", P.SETTINGS_PATH, P.settings_to_json(settings))
        if answer["_status"] == 409:
            setting = str(answer.get("setting", "?"))
            requested = getattr(settings, setting, answer.get("requested"))
            read_back = answer.get("read_back")
            if setting == "roi" and isinstance(read_back, dict):
                read_back = P.settings_from_json({"exposure_us": 1.0, "roi": read_back}).roi
            raise SettingRefused(self.who, setting, requested, read_back)
        if answer["_status"] != 200:
            raise DeviceProtocolError(self.who, f"settings refused: {answer.get('error')}")
        return self.parse(answer)

    def parse(self, answer: dict[str, Any]) -> tuple[CameraSettings, int]:
        try:
            return P.settings_from_json(answer["settings"]), int(answer["generation"])
        except (KeyError, TypeError, ValueError) as exc:
            raise DeviceProtocolError(self.who, f"malformed settings answer: {exc}") from exc

    def sync(self, now_s: Any, samples: int = 5) -> ClockSync:
        """The camera clock's offset from ``now_s()`` (ours): the sample with the shortest round
        trip wins; its half round trip bounds the error."""
        best: ClockSync | None = None
        for _ in range(samples):
            t0 = now_s()
            answer = self._call("GET", P.TIME_PATH)
            t1 = now_s()
            try:
                remote = float(answer["now_s"])
            except (KeyError, TypeError, ValueError) as exc:
                raise DeviceProtocolError(self.who, f"malformed time answer: {exc}") from exc
            half = max(0.0, (t1 - t0) / 2)
            if best is None or half < best.uncertainty_s:
                best = ClockSync(remote - (t0 + t1) / 2, half)
        assert best is not None
        return best
