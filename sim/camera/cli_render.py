"""``cell render``: render one scene of the camera twin and write what the camera records.

    cell render --material metal --pattern interlaced-xy --rog-mm 0.3 --defects crater \\
        --view-deg 30 --light-deg 30 --px-per-mm 15 --quality standard --out runs/render

writes into ``--out`` (a directory): ``NAME.png`` (the 8-bit ideal sensor's image, or 16-bit
PNG with ``--bits 12``), ``NAME.npy`` (float32 linear radiance x exposure, H x W x 3) and
``NAME.json`` (the scene description, engine, quality, image size, render time), so the same
scene can be rendered again by another engine (``--scene NAME.json``) and compared.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from cell.hal import PATTERN_KINDS
from cell.patterns import study_levels
from sim.camera.engines import engine_names, get_engine
from sim.camera.quality import PRESETS
from sim.camera.scene import DEFECT_KINDS, MATERIALS, Defects, Lighting, Scene
from sim.camera.sensor import STUDY_EXPOSURE, Sensor


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "render",
        help="render one camera-twin scene to PNG + float radiance + JSON scene",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--name", default="render", help="file name stem (default: render)")
    p.add_argument("--scene", type=Path, help="a scene JSON (as written here) instead of options")
    p.add_argument("--material", choices=sorted(MATERIALS), default="metal")
    p.add_argument("--pattern", choices=PATTERN_KINDS, default="interlaced-xy")
    p.add_argument("--rog-mm", type=float, default=0.3, help="pattern region size on the part")
    p.add_argument("--levels", type=int, help="number of levels (default: Table 3's)")
    p.add_argument("--mono", action="store_true", help="grey-level pattern (monochrome screen)")
    p.add_argument("--view-deg", type=float, default=30.0)
    p.add_argument("--light-deg", type=float, default=30.0)
    p.add_argument("--px-per-mm", type=float, default=15.0)
    p.add_argument("--defects", choices=DEFECT_KINDS, default="none")
    p.add_argument("--emitter", choices=("projector", "screen"), default="projector")
    p.add_argument("--exposure", type=float, default=STUDY_EXPOSURE)
    p.add_argument("--margin-px", type=int, default=0)
    p.add_argument("--quality", choices=sorted(PRESETS), default="standard")
    p.add_argument("--engine", choices=engine_names(), default="gl")
    p.add_argument("--spp", type=int, default=256, help="Mitsuba samples per pixel")
    p.add_argument("--bits", type=int, choices=(8, 12), default=8, help="sensor bit depth")
    p.set_defaults(func=run)


def scene_from_args(args: argparse.Namespace) -> Scene:
    if args.scene is not None:
        data = json.loads(args.scene.read_text())
        return Scene.from_dict(data.get("scene", data))
    if args.rog_mm <= 0 or args.px_per_mm <= 0:
        raise ValueError("--rog-mm and --px-per-mm must be > 0")
    levels = args.levels if args.levels is not None else study_levels(args.pattern, args.rog_mm)
    return Scene(
        material=MATERIALS[args.material],
        lighting=Lighting(args.pattern, args.rog_mm, levels, colour=not args.mono),
        defects=Defects(args.defects),
        view_deg=args.view_deg,
        light_deg=args.light_deg,
        px_per_mm=args.px_per_mm,
        emitter=args.emitter,
        exposure=args.exposure,
        margin_px=args.margin_px,
    )


def write_png(path: Path, dn: np.ndarray) -> None:
    from PIL import Image

    if dn.dtype == np.uint8:
        Image.fromarray(dn, mode="RGB").save(path)
    else:  # 12-bit DN scaled into a 16-bit PNG per channel
        import cv2

        cv2.imwrite(str(path), (dn.astype(np.uint16) << 4)[..., ::-1])


def run(args: argparse.Namespace) -> int:
    try:
        scene = scene_from_args(args)
    except (ValueError, KeyError, TypeError) as exc:
        print(f"cell render: {exc}", file=sys.stderr)
        return 2
    kwargs: dict[str, Any] = {"spp": args.spp} if args.engine == "mitsuba" else {}
    engine = get_engine(args.engine, quality=args.quality, **kwargs)
    t0 = time.perf_counter()
    try:
        radiance = np.asarray(engine.render(scene), dtype=np.float32)
    finally:
        close = getattr(engine, "close", None)
        if close is not None:
            close()
    seconds = time.perf_counter() - t0
    dn = Sensor(bits=args.bits, ideal=True).expose(radiance)
    args.out.mkdir(parents=True, exist_ok=True)
    stem = args.out / args.name
    write_png(stem.with_suffix(".png"), dn)
    np.save(stem.with_suffix(".npy"), radiance)
    meta = {
        "scene": asdict(scene),
        "engine": args.engine,
        "quality": args.quality if args.engine != "mitsuba" else None,
        "spp": args.spp if args.engine == "mitsuba" else None,
        "sensor": {"bits": args.bits, "ideal": True},
        "image_px": [int(radiance.shape[1]), int(radiance.shape[0])],
        "render_s": round(seconds, 4),
        "saturated_fraction": float((radiance >= 1.0).any(axis=-1).mean()),
    }
    stem.with_suffix(".json").write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n")
    print(json.dumps({"png": str(stem.with_suffix(".png")), "render_s": meta["render_s"]}))
    return 0
