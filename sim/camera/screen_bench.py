"""The camera twin under a pattern screen seen in reflection: time and error against Mitsuba,
printed as a table (a benchmark, not a test).

    python -m sim.camera.screen_bench [--sizes 180,360,1455] [--compare 180,360] [--spp 1024]
                                      [--presets draft,standard] [--repeats 3]
                                      [--layout tool-screen|old-15in]

The scene: the emblem (recipes/parts/emblem.ply, 100 x 100 x 8 mm, metal) seen from 300 mm at
10 deg off its normal by the cell camera (field 2 x atan(60/300)) under the emblem cell's chosen
layout (``--layout tool-screen``, recipes/layouts/tool-screen.yaml, cell/data/sim-cell-screen.yaml):
a 13.3 inch LCD (1920 x 1080 at 0.153 mm: 294 x 165 mm) carried on the tool in the camera's
image plane, facing the part, the camera looking through it, showing the recipe's pattern
(recipes/emblem-screen.yaml: interlaced-xy, 20 levels, colour, regions of 159.6 mm, shifted by
half a region, at 80 % brightness), drawn as the screen twin's firmware draws it. ``--layout
old-15in`` is the bench's earlier scene: a 15.6 inch screen (344 x 194 mm) 20 mm behind the
camera's centre showing interlaced-xy regions of 192 px (35 mm). For each size: the GL renderer's time per preset (median of ``--repeats``
after a warm-up render, which builds the screen's blur stack and compiles the program), and
where the size is in ``--compare``, the relative RMSE against Mitsuba at ``--spp`` (over the
whole image) and Mitsuba's own noise (two seeds: RMSE(a - b) / sqrt 2, relative), and the
numpy fast method's and the reference integral's error (small sizes); ``--crops N`` compares
N-pixel windows of the largest size with Mitsuba rendering the same windows (kept under
.cache/screen_bench); ``--msaa 4`` antialiases the screen pass's edges. Prints the load first:
the machine is shared, so say the load beside a time.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cell import patterns
from sim.camera.mesh_scene import Intrinsics, MeshScene, load_part, look_at
from sim.camera.quality import PRESETS
from sim.screen_reflection import ScreenSource

EMBLEM = Path(__file__).resolve().parents[2] / "recipes" / "parts" / "emblem.ply"
SCREEN_PX = (1920, 1080)


@dataclass(frozen=True)
class Layout:
    """A screen layout the bench renders: the screen's size, how far behind the camera's
    centre it sits along the optical axis, and the image it shows."""

    size_mm: tuple[float, float]
    back_mm: float
    image: Callable[[], np.ndarray]


def old_screen_image(region_px: int = 192) -> np.ndarray:
    """The earlier bench's image: interlaced-xy regions of ``region_px``, 4 levels."""
    cols = math.ceil(SCREEN_PX[0] / region_px)
    rows = math.ceil(SCREEN_PX[1] / region_px)
    rgb = patterns.rgb_grid("interlaced-xy", 4, cols, rows).astype(np.float32)
    big = np.repeat(np.repeat(rgb, region_px, 0), region_px, 1)
    return np.ascontiguousarray(big[: SCREEN_PX[1], : SCREEN_PX[0]])


# recipes/emblem-screen.yaml's pattern on the 0.153 mm LCD
RECIPE_REGION_MM = 159.579
RECIPE_LEVELS = 20
RECIPE_BRIGHTNESS = 0.8
PITCH_MM = 0.153


def recipe_screen_image(shift: tuple[float, float] = (0.5, 0.5)) -> np.ndarray:
    """The recipe's pattern as the screen twin's firmware draws it (cell.patterns.render_pattern,
    the shift rounded as cell.recipe.plan does), in linear units of a full-brightness white."""
    cell = round(RECIPE_REGION_MM / PITCH_MM)
    sx, sy = (round(f * cell) % cell for f in shift)
    fb = patterns.render_pattern(
        "interlaced-xy", RECIPE_LEVELS, cell, SCREEN_PX[0], SCREEN_PX[1], True, (sx, sy)
    )
    return np.ascontiguousarray(fb.astype(np.float32) / 255.0 * RECIPE_BRIGHTNESS)


TOOL_SCREEN_MM = (SCREEN_PX[0] * PITCH_MM, SCREEN_PX[1] * PITCH_MM)  # 293.8 x 165.2
LAYOUTS = {
    "tool-screen": Layout(TOOL_SCREEN_MM, 0.0, recipe_screen_image),
    "old-15in": Layout((344.0, 194.0), 20.0, old_screen_image),
}


def tool_screen(camera_pose: np.ndarray, back_mm: float = 20.0) -> np.ndarray:
    """The screen's pose for a screen carried on the tool ``back_mm`` behind the camera centre,
    facing where the camera looks: its image's right is the camera's left (seen from the part)
    and its up the camera's up."""
    pose = np.eye(4)
    pose[:3, 0] = -camera_pose[:3, 0]
    pose[:3, 1] = -camera_pose[:3, 1]
    pose[:3, 2] = camera_pose[:3, 2]
    pose[:3, 3] = camera_pose[:3, 3] - back_mm * camera_pose[:3, 2]
    return pose


def bench_scene(size_px: int, g: str = "smith", layout: str = "tool-screen") -> MeshScene:
    lay = LAYOUTS[layout]
    part = load_part(str(EMBLEM), "metal", name="emblem")
    a = math.radians(10)
    cam = look_at((300 * math.sin(a), 0.0, 300 * math.cos(a) + 4.0), (0, 0, 4.0))
    intr = Intrinsics.from_fov(size_px, size_px, 2 * math.degrees(math.atan(60 / 300)))
    screen = ScreenSource(tool_screen(cam, lay.back_mm), lay.size_mm, lay.image(), radiance=1.0)
    return MeshScene(part, intr, cam, None, g=g, screen=screen)  # type: ignore[arg-type]


def rel_rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(b**2)))


def _time(fn, repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--sizes", default="180,360,1455")
    ap.add_argument("--compare", default="180,360", help="sizes compared with Mitsuba")
    ap.add_argument("--spp", type=int, default=1024)
    ap.add_argument("--presets", default="draft,standard")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--numpy", default="", help="sizes also rendered by the numpy methods")
    ap.add_argument("--msaa", type=int, default=0, help="the GL screen pass's MSAA (0, 2, 4)")
    ap.add_argument(
        "--crops",
        type=int,
        default=0,
        help="also compare windows of this many pixels at the largest size with Mitsuba",
    )
    ap.add_argument("--layout", default="tool-screen", choices=sorted(LAYOUTS))
    args = ap.parse_args(argv)
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    from sim.camera.mesh_mitsuba import MeshScreenMitsuba
    from sim.camera.mesh_reference import NumpyMeshRenderer
    from sim.camera.mesh_renderer import MeshRenderer

    print("load:", os.getloadavg(), "cpus:", os.cpu_count(), "layout:", args.layout)
    sizes = [int(s) for s in args.sizes.split(",") if s]
    compare = {int(s) for s in args.compare.split(",") if s}
    with_numpy = {int(s) for s in args.numpy.split(",") if s}
    print(
        f"{'size':>6} {'preset':>9} {'gl_s':>7} {'vs_mitsuba':>10} {'mitsuba_noise':>13} "
        f"{'mitsuba_s':>9} {'numpy_fast':>10} {'numpy_ref':>9}"
    )
    for size in sizes:
        scene = bench_scene(size, layout=args.layout)
        mts = mts_noise = mts_s = None
        if size in compare:
            t0 = time.perf_counter()
            mts = MeshScreenMitsuba(args.spp, seed=0).render(scene)
            mts_s = time.perf_counter() - t0
            other = MeshScreenMitsuba(args.spp, seed=1).render(scene)
            mts_noise = float(np.sqrt(np.mean((mts - other) ** 2) / 2) / np.sqrt(np.mean(mts**2)))
            mts = 0.5 * (mts + other)  # the mean of both seeds is the reference
        for name in args.presets.split(","):
            q = PRESETS[name]
            with MeshRenderer(q, screen_msaa=args.msaa) as r:
                t = _time(lambda r=r, s=scene: r.render(s), args.repeats)
                img = r.render(scene)
            err = rel_rmse(img, mts) if mts is not None else float("nan")
            fast = ref = float("nan")
            if size in with_numpy and mts is not None:
                fast = rel_rmse(NumpyMeshRenderer(q, screen_method="fast").render(scene), mts)
                ref = rel_rmse(NumpyMeshRenderer(q, screen_samples=256).render(scene), mts)
            noise = mts_noise if mts_noise is not None else float("nan")
            ms = mts_s if mts_s is not None else float("nan")
            print(
                f"{size:>6} {name:>9} {t:>7.3f} {err:>10.4f} {noise / math.sqrt(2):>13.4f} "
                f"{ms:>9.1f} {fast:>10.4f} {ref:>9.4f}"
            )
    if args.crops:
        crop_table(
            max(sizes), args.crops, args.spp, args.presets.split(","), args.msaa, args.layout
        )
    return 0


def crop_windows(size: int, side: int) -> list[tuple[str, tuple[int, int, int, int]]]:
    """Three windows of the emblem: its hub, a point on its upper half, its ring's right side."""
    c = size // 2
    px_per_mm = size / 120.0  # the field is 120 mm across at the part
    out = []
    for name, (x_mm, y_mm) in (("hub", (0.0, 0.0)), ("upper", (0.0, -22.0)), ("ring", (44.0, 0.0))):
        x, y = round(c + x_mm * px_per_mm - side / 2), round(c + y_mm * px_per_mm - side / 2)
        out.append((name, (x, y, side, side)))
    return out


def _mitsuba_window(scene: MeshScene, window: tuple[int, int, int, int], spp: int, seed: int):
    """Mitsuba's render of a window, kept under .cache/screen_bench (minutes each on 2 cores)."""
    from sim.camera.mesh_mitsuba import MeshScreenMitsuba

    cache = Path(__file__).resolve().parents[2] / ".cache" / "screen_bench"
    key = f"{scene.scene_hash()}-{'_'.join(map(str, window))}-{spp}-{seed}.npy"
    path = cache / key
    if path.exists():
        return np.load(path), float("nan")
    t0 = time.perf_counter()
    img = MeshScreenMitsuba(spp, seed=seed, crop=window).render(scene)
    cache.mkdir(parents=True, exist_ok=True)
    np.save(path, img)
    return img, time.perf_counter() - t0


def crop_table(
    size: int, side: int, spp: int, presets: list[str], msaa: int = 0,
    layout: str = "tool-screen",
) -> None:  # fmt: skip
    """Windows of the full-size image against Mitsuba rendering the same windows (its film's
    crop) at the full image's pixel scale: the error at the resolution a shift runs at."""
    from sim.camera.mesh_renderer import MeshRenderer

    scene = bench_scene(size, layout=layout)
    images = {}
    for name in presets:
        with MeshRenderer(PRESETS[name], screen_msaa=msaa) as r:
            images[name] = r.render(scene)
    print(f"{'window':>8} {'preset':>14} {'vs_mitsuba':>10} {'mitsuba_noise':>13} {'mitsuba_s':>9}")
    for wname, (x, y, w, h) in crop_windows(size, side):
        a, ms = _mitsuba_window(scene, (x, y, w, h), spp, 0)
        b, _ = _mitsuba_window(scene, (x, y, w, h), spp, 1)
        noise = float(np.sqrt(np.mean((a - b) ** 2) / 2) / np.sqrt(np.mean(a**2))) / math.sqrt(2)
        ref = 0.5 * (a + b)
        for name in presets:
            err = rel_rmse(images[name][y : y + h, x : x + w], ref)
            label = f"{name}+msaa{msaa}" if msaa else name
            print(f"{wname:>8} {label:>14} {err:>10.4f} {noise:>13.4f} {ms:>9.1f}")


if __name__ == "__main__":
    raise SystemExit(main())
