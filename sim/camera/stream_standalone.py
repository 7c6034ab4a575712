"""Run the camera twin in the foreground as a network camera: MJPEG over HTTP on 127.0.0.1.

The first line printed is one JSON object, e.g. ``{"twin": "camera", "url":
"http://127.0.0.1:8081/stream", "settings": "http://127.0.0.1:8081/settings", "control":
"127.0.0.1:40213", ...}``. Open the URL with the driver (``OpenCvCamera(url)``), OpenCV
(``cv2.VideoCapture(url)``), ffplay or a browser. With ``--robot-host`` the twin renders from the
robot twin's actual TCP pose (RTDE); with ``--screen-control`` under the screen twin's actual
framebuffer. SIGINT or SIGTERM stops it cleanly (exit 0). Transport, stamps and faults:
docs/protocols/camera-twin.md.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
from typing import Any

from cell.protocols.loopback import serve_until_signal
from sim.camera.quality import PRESETS
from sim.camera.scene import MATERIALS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    parser.add_argument("--port", type=int, default=8081, help="HTTP port, 0 = a free one")
    parser.add_argument("--control-port", type=int, default=0, help="control port, 0 = free")
    parser.add_argument("--robot-host", help="robot twin host: render from its actual TCP pose")
    parser.add_argument("--screen-control", help="screen twin control host:port: its framebuffer")
    parser.add_argument("--width", type=int, default=320, help="sensor width in pixels")
    parser.add_argument("--height", type=int, default=240, help="sensor height in pixels")
    parser.add_argument(
        "--field-mm", type=float, default=16.0, help="field of view width at --standoff-mm"
    )
    parser.add_argument("--standoff-mm", type=float, default=300.0, help="working distance")
    parser.add_argument("--material", choices=sorted(MATERIALS), default="metal")
    parser.add_argument("--part", help="a mesh file (mm) instead of the study's 12 mm plate")
    parser.add_argument("--engine", choices=("gl", "numpy"), default="gl")
    parser.add_argument("--quality", choices=sorted(PRESETS), default="draft")
    parser.add_argument("--ideal", action="store_true", help="no sensor noise")
    parser.add_argument("--seed", type=int, default=0, help="sensor noise and placement seed")
    parser.add_argument("--fps", type=float, default=10.0, help="free-running frame rate limit")
    parser.add_argument("--jpeg-quality", type=int, default=90, help="JPEG quality 1..100")
    parser.add_argument(
        "--chroma", choices=("444", "420"), default="444", help="JPEG chroma subsampling"
    )
    parser.add_argument("--exposure-us", type=float, default=10_000.0, help="initial exposure")


def build(args: argparse.Namespace) -> Any:
    """The stream server (not started) for ``args``; also used by tests in-process."""
    from cell.clock import MonotonicClock
    from cell.hal import CameraSettings
    from sim.camera.mesh_scene import Intrinsics, load_part, plate_part
    from sim.camera.stream import CameraStreamServer
    from sim.camera.stream_sources import (
        RtdePoseSource,
        ScreenPatternSource,
        fixed_pose,
        uniform_light,
    )
    from sim.camera.twin import SimCamera

    part = load_part(args.part, args.material) if args.part else plate_part(args.material)
    focal = args.width / args.field_mm * args.standoff_mm
    intr = Intrinsics(args.width, args.height, focal, args.width / 2, args.height / 2)
    pose = RtdePoseSource(args.robot_host) if args.robot_host else fixed_pose(args.standoff_mm)
    light = ScreenPatternSource(args.screen_control) if args.screen_control else uniform_light()
    clock = MonotonicClock()
    camera = SimCamera(
        part,
        intr,
        pose,
        light,
        clock=clock,
        seed=args.seed,
        engine=args.engine,
        quality=args.quality,
        ideal=args.ideal,
        reference_mm=args.standoff_mm,
        name="camera-twin",
    )
    camera.settings = CameraSettings(exposure_us=float(round(args.exposure_us)))
    server = CameraStreamServer(
        camera,
        host=args.host,
        port=args.port,
        control_port=args.control_port,
        fps=args.fps,
        jpeg_quality=args.jpeg_quality,
        chroma=args.chroma,
        clock=clock,
    )
    server.sources = (pose, light)  # type: ignore[attr-defined]  # closed by _serve
    return server


def run(args: argparse.Namespace) -> int:
    return asyncio.run(_serve(args))


async def _serve(args: argparse.Namespace) -> int:
    server = build(args)

    async def close() -> None:
        await server.close()
        for source in server.sources:
            closer = getattr(source, "close", None)
            if closer is not None:
                with contextlib.suppress(Exception):
                    await closer()

    return await serve_until_signal(
        server.start,
        close,
        server.addresses,
        name="camera twin",
        where=f"{args.host}:{args.port}",
    )
