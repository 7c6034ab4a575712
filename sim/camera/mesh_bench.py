"""Render times of the cell camera twin, printed as a table (a benchmark, not a test).

    python -m sim.camera.mesh_bench [--sizes 640x480,1456x1456] [--repeats 3] [--numpy]

The scene is a cell view: a 100 mm square metal plate with a crater, crack and colour patch,
seen from 300 mm at 20 deg, under a 1920 x 1080 interlaced-xy pattern from the tool-mounted
projector's position. Times are the median of ``--repeats`` renders after one warm-up render
(which compiles the program and uploads the mesh, the image and the shadow map).
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np

from cell import patterns
from sim.camera.mesh_scene import (
    Intrinsics,
    MeshDefect,
    MeshPart,
    MeshScene,
    Projector,
    look_at,
    plate_part,
)
from sim.camera.quality import PRESETS


def bench_scene(width_px: int, height_px: int) -> MeshScene:
    base = plate_part("metal", side_mm=100.0)
    part: MeshPart = base.with_defects(
        [
            MeshDefect("crater", (10.0, 10.0, 0.0), 0),
            MeshDefect("crack", (-10.0, 10.0, 0.0), 1),
            MeshDefect("colour", (10.0, -10.0, 0.0), 0),
        ]
    )
    a = math.radians(20)
    cam = look_at((-300 * math.sin(a), 0.0, 300 * math.cos(a)), (0, 0, 0))
    proj = look_at((300 * math.sin(a), 0.0, 300 * math.cos(a)), (0, 0, 0))
    rgb = patterns.rgb_grid("interlaced-xy", 120, 240, 135).astype(np.float32)
    image = np.repeat(np.repeat(rgb, 8, 0), 8, 1)  # 1920 x 1080, 8 px regions
    intr = Intrinsics.from_fov(width_px, height_px, 2 * math.degrees(math.atan(60 / 300)))
    return MeshScene(part, intr, cam, Projector(proj, image, throw=1.5), exposure=1.0)


def _time(fn, repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--sizes", default="640x480,1456x1456")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--numpy", action="store_true", help="also time the numpy reference")
    args = ap.parse_args(argv)
    from sim.camera.mesh_reference import NumpyMeshRenderer
    from sim.camera.mesh_renderer import MeshRenderer

    sizes = [tuple(int(v) for v in s.split("x")) for s in args.sizes.split(",")]
    print(f"{'image':>11} {'preset':>9} {'engine':>6} {'fragments':>10} {'time_s':>8}")
    for w, h in sizes:
        scene = bench_scene(w, h)
        for name, q in PRESETS.items():
            with MeshRenderer(q) as r:
                t0 = time.perf_counter()
                r.render(scene)
                first = time.perf_counter() - t0
                t = _time(lambda r=r, s=scene: r.render(s), args.repeats)
            frags = w * h * q.supersample**2
            print(f"{w:>5}x{h:<5} {name:>9} {'gl':>6} {frags:>10} {t:>8.3f}  (first {first:.2f} s)")
            if args.numpy:
                ref = NumpyMeshRenderer(q)
                t = _time(lambda ref=ref, s=scene: ref.render(s), 1)
                print(f"{w:>5}x{h:<5} {name:>9} {'numpy':>6} {frags:>10} {t:>8.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
