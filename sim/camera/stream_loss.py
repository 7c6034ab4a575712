"""What the MJPEG transport loses: ``python -m sim.camera.stream_loss`` prints a table.

The same noise-free (ideal) twin renders one static scene; its in-process frame (lossless) is
compared with the frame plain ``cv2.VideoCapture`` (the driver's reader) gets over HTTP from :class:`CameraStreamServer` at
several JPEG qualities, for a uniformly lit part and for the study's interlaced pattern (the
high-frequency case). A benchmark, not a test; docs/protocols/camera-twin.md quotes its output.
"""

from __future__ import annotations

import argparse
import asyncio
import math

import cv2
import numpy as np

from cell import patterns
from cell.clock import MonotonicClock
from cell.hal import CameraSettings
from cell.protocols import camera_stream as P
from sim.camera.mesh_scene import Intrinsics, plate_part
from sim.camera.stream import CameraStreamServer
from sim.camera.stream_sources import fixed_pose, uniform_light
from sim.camera.twin import ProjectorView, SimCamera


def _read_stream(url: str) -> np.ndarray:
    """The picture of the second frame read by plain ``cv2.VideoCapture`` (the first may be the
    one a new client is sent at once), as RGB."""
    cap = cv2.VideoCapture(url, cv2.CAP_FFMPEG)
    try:
        for _ in range(2):
            ok, frame = cap.read()
            if not ok:
                raise RuntimeError(f"{url}: no frame")
        stamp = P.read_stamp(frame)
        return cv2.cvtColor(P.picture(frame, stamp), cv2.COLOR_BGR2RGB)
    finally:
        cap.release()


def _patterned() -> object:
    rgb = patterns.rgb_grid("interlaced-xy", 30, 64, 64).astype(np.float32)
    view = ProjectorView(np.repeat(np.repeat(rgb, 4, 0), 4, 1), 1.0, 1, "interlaced")

    async def source() -> ProjectorView:
        return view

    return source


async def _measure(
    light: str, quality: int, chroma: str, width: int, height: int, engine: str
) -> dict:
    # the projector on the tool throws about 160 mm at 300 mm: a 64-cell grid puts ~2.5 mm
    # cells on the part, several camera pixels each
    source = _patterned() if light == "interlaced" else uniform_light()
    intr = Intrinsics(width, height, width / 16.0 * 300.0, width / 2, height / 2)
    twin = SimCamera(
        plate_part("dielectric"),
        intr,
        fixed_pose(),
        source,  # type: ignore[arg-type]
        clock=MonotonicClock(),
        engine=engine,
        quality="draft",
        ideal=True,
    )
    server = CameraStreamServer(
        twin, control_port=None, fps=10.0, jpeg_quality=quality, chroma=chroma
    )
    await server.start()
    try:
        await server.configure(CameraSettings(exposure_us=8000.0))
        async with server._lock:  # between two stream frames
            exact = (await twin.capture()).image.astype(np.float64)
        streamed = (await asyncio.to_thread(_read_stream, server.url)).astype(np.float64)
        jpeg_bytes = len(server.last.jpeg) if server.last is not None else 0
    finally:
        await server.close()
    err = streamed - exact
    return {
        "light": light,
        "quality": quality,
        "chroma": chroma,
        "rmse_dn": math.sqrt(float(np.mean(err**2))),
        "rel_rmse_pct": 100 * math.sqrt(float(np.mean(err**2))) / max(1e-9, float(exact.mean())),
        "max_abs_dn": float(np.abs(err).max()),
        "over_2dn_pct": 100 * float(np.mean(np.abs(err) > 2)),
        "kib": jpeg_bytes / 1024,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--width", type=int, default=320)
    p.add_argument("--height", type=int, default=240)
    p.add_argument("--engine", choices=("gl", "numpy"), default="numpy")
    p.add_argument("--qualities", type=int, nargs="+", default=[75, 90, 95, 100])
    args = p.parse_args(argv)
    print(f"MJPEG transport vs in-process twin, {args.width}x{args.height} rgb8, ideal sensor")
    print("light      chroma   q    RMSE DN  rel RMSE %  max |err| DN  >2 DN %   frame KiB")
    for light in ("uniform", "interlaced"):
        for chroma in ("444", "420"):
            for q in args.qualities:
                r = asyncio.run(_measure(light, q, chroma, args.width, args.height, args.engine))
                print(
                    f"{r['light']:<10} {chroma:>6} {q:>3} {r['rmse_dn']:>10.2f}"
                    f" {r['rel_rmse_pct']:>11.2f}"
                    f" {r['max_abs_dn']:>13.0f} {r['over_2dn_pct']:>8.2f} {r['kib']:>11.1f}"
                )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
