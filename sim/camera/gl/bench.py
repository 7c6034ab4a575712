"""Per-image cost of the GL engine on the study's mix of scenes (a benchmark, not a test).

    python -m sim.camera.gl.bench [--quality standard] [--per-scale 200] [--batch 64]

For each study scale it renders ``--per-scale`` scenes drawn evenly from the study's grid
(patterns, materials, view and light angles 0-90, golden and the three defect kinds) in batches
of ``--batch`` through ``render_batch``, and prints wall and CPU ms per image (CPU time counts
all of llvmpipe's threads and is what other load on a shared machine disturbs least), then
estimates the full 68,000-image study (13,600 images per scale) on ``--workers`` busy cores.
"""

from __future__ import annotations

import argparse
import itertools
import os
import time

from cell.patterns import STUDY_ROG_MM, study_levels
from sim.camera.gl_engine import GlEngine
from sim.camera.scene import DEFECT_KINDS, MATERIALS, Defects, Lighting, Scene
from sim.camera.sensor import STUDY_EXPOSURE

SCALES = (1.0, 2.0, 5.0, 10.0, 15.0)
IMAGES_PER_SCALE = 68_000 // len(SCALES)


def study_scenes(px_per_mm: float, count: int) -> list[Scene]:
    lightings = [Lighting("reference", 0.6, 1)] + [
        Lighting(k, r, study_levels(k, r))
        for k in ("linear-x", "interlaced-x", "linear-xy", "interlaced-xy")
        for r in STUDY_ROG_MM
    ]
    grid = list(
        itertools.product(
            lightings, MATERIALS.values(), range(0, 91, 10), range(0, 91, 10), DEFECT_KINDS
        )
    )
    step = max(1, len(grid) // count)
    return [
        Scene(
            material=m,
            lighting=lt,
            defects=Defects(d),
            view_deg=float(v),
            light_deg=float(li),
            px_per_mm=px_per_mm,
            exposure=STUDY_EXPOSURE,
        )
        for lt, m, v, li, d in grid[::step][:count]
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quality", default="standard")
    ap.add_argument("--per-scale", type=int, default=200)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--workers", type=int, default=2, help="cores for the CPU-time estimate")
    args = ap.parse_args()
    with GlEngine(args.quality) as eng:
        # one-off costs (context, one program compile per variant) kept out of the table
        eng.render_batch(study_scenes(1.0, 50) + study_scenes(15.0, 20))
        print(f"GL engine, quality {args.quality}, batches of {args.batch}, {os.cpu_count()} CPUs")
        print(f"{'px/mm':>6} {'images':>7} {'wall ms/img':>12} {'CPU ms/img':>11} {'Mpx/s':>7}")
        wall_total = cpu_total = 0.0
        for scale in SCALES:
            scenes = study_scenes(scale, args.per_scale)
            t0, c0 = time.perf_counter(), time.process_time()
            pixels = 0
            for i in range(0, len(scenes), args.batch):
                for img in eng.render_batch(scenes[i : i + args.batch]):
                    pixels += img.shape[0] * img.shape[1]
            dt, dc = time.perf_counter() - t0, time.process_time() - c0
            wall_total += dt / len(scenes) * IMAGES_PER_SCALE
            cpu_total += dc / len(scenes) * IMAGES_PER_SCALE
            print(
                f"{scale:6g} {len(scenes):7d} {dt / len(scenes) * 1e3:12.2f} "
                f"{dc / len(scenes) * 1e3:11.2f} {pixels / dt / 1e6:7.2f}"
            )
    print(
        f"68,000 images: {wall_total:.0f} s wall in this process (all its GL threads), "
        f"{cpu_total:.0f} CPU-s = {cpu_total / args.workers:.0f} s on {args.workers} busy cores "
        f"(rendering only; the machine's other load inflates the wall figure, not the CPU one)"
    )


if __name__ == "__main__":
    main()
