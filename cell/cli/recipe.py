"""``cell recipe check FILE``: validate a recipe and dry-run it against the cell's model with
no device; exit 0 when it would run, 2 with every reason when it would not.

    cell recipe check recipes/emblem-demo.yaml --config cell/data/sim-cell.yaml [--data DIR]

The checks are the cell's own (:mod:`cell.recipe.check`): schema, part mesh, sensor region and
exposure, a collision-free arm configuration for every capture pose, every moveJ of the cycle
against the robot's collision model, and golden data in the cell's data folder matching its
camera (``--before-teach`` skips that one). ``--json`` prints one JSON object per recipe.
``cell recipe serve-check`` answers checks as JSON lines on stdin/stdout with the cell's model
loaded once (the HMI's authoring pages run it beside the cell).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from cell import config


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("recipe", help="recipe tools: check a recipe against the cell")
    rsub = p.add_subparsers(dest="recipe_command", metavar="ACTION")
    c = rsub.add_parser(
        "check",
        help="validate a recipe and dry-run it against the cell's model (no device)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    c.add_argument("files", nargs="+", metavar="FILE", help="recipe YAML file(s)")
    _cell_args(c)
    c.add_argument("--before-teach", action="store_true", help="do not require golden data")
    c.add_argument("--json", action="store_true", help="one JSON object per recipe")
    c.set_defaults(func=check)
    v = rsub.add_parser(
        "preview",
        help="render one capture of a recipe as the camera twin sees the golden part",
    )
    v.add_argument("file", metavar="FILE", help="recipe YAML file")
    v.add_argument("--capture", type=int, default=0, help="capture index (default 0)")
    v.add_argument("--out", required=True, help="PNG to write")
    _cell_args(v)
    v.set_defaults(func=preview)
    s = rsub.add_parser("serve-check", help="answer checks as JSON lines on stdin (for the HMI)")
    _cell_args(s)
    s.set_defaults(func=serve_check)
    p.set_defaults(func=lambda _args: p.print_help() or 2)


def _cell_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", default=None, help="cell config YAML (default: built-in sim cell)")
    p.add_argument("--data", default=None, help="the cell's data folder (default: the config's)")


def _model(args: argparse.Namespace) -> Any:
    from cell.compose.recipe_check import cell_model

    return cell_model(config.load(args.config).with_data_dir(args.data))


def check(args: argparse.Namespace) -> int:
    from cell.recipe.check import check_file

    try:
        model = _model(args)
    except config.ConfigError as exc:
        print(f"cell recipe check: {exc}", file=sys.stderr)
        return 2
    bad = 0
    for f in args.files:
        result = check_file(f, model, golden=not args.before_teach)
        bad += not result.ok
        if args.json:
            print(json.dumps(result.to_dict(), sort_keys=True), flush=True)
        elif result.ok:
            r = result.recipe
            assert r is not None
            cycle = "" if result.cycle_s is None else f", cycle ~{result.cycle_s:.1f} s"
            print(
                f"{f}: OK: {r.name} v{r.version} (id {r.id}) would run on {model.name}: "
                f"{len(r.captures)} captures{cycle}, golden data {result.golden}"
            )
        else:
            print(f"{f}: would NOT run on {model.name}: {len(result.problems)} problem(s)")
            for kind, problem in zip(result.kinds, result.problems, strict=True):
                print(f"  [{kind}] {problem}")
    return 2 if bad else 0


def serve_check(args: argparse.Namespace) -> int:
    """One JSON object a line in, one out: ``{"path": FILE}`` or ``{"text": YAML, "source":
    NAME, "folder": DIR}``, with ``"golden": false`` to skip golden data and ``"coverage":
    true`` for the inspected area by the planner's rule."""
    from cell.recipe.check import check_file, check_text

    try:
        model = _model(args)
    except config.ConfigError as exc:
        print(json.dumps({"ok": False, "fatal": str(exc)}), flush=True)
        return 2
    print(json.dumps({"ready": model.name}), flush=True)
    for line in sys.stdin:
        try:
            req = json.loads(line)
            golden = bool(req.get("golden", True))
            if "path" in req:
                result = check_file(str(req["path"]), model, golden)
            else:
                folder = Path(str(req["folder"]))
                result = check_text(str(req["text"]), str(req["source"]), folder, model, golden)
            out = result.to_dict()
            if req.get("coverage") and result.recipe is not None and "mesh" not in result.kinds:
                out["coverage_pct"] = _coverage_pct(result.recipe)
        except Exception as exc:  # one bad request answers an error; the server goes on
            out = {"ok": False, "error": f"{type(exc).__name__}: {exc}"}
        print(json.dumps(out, sort_keys=True), flush=True)
    return 0


def _coverage_pct(recipe: Any) -> float | None:
    """Inspected area of the part by the planner's rule for these captures (cell.planning)."""
    from cell.planning import parts
    from cell.planning.coverage import covered_faces
    from cell.planning.rig import mesh_path

    try:
        faces = covered_faces(recipe, audited=False)
        part = parts.load_part(mesh_path(recipe))
    except (OSError, ValueError, KeyError):
        return None
    areas = part.face_areas_mm2
    inspected = areas[faces][part.inspectable[faces]].sum()
    return round(100.0 * float(inspected) / part.inspectable_area_mm2, 3)


def preview(args: argparse.Namespace) -> int:
    """The camera twin's render of the golden part at one capture: its pose, the pattern at its
    phase on the cell's projector, an ideal sensor at the recipe's exposure, cut to its sensor
    region (cell.compose.diag.nominal_render, as the shift diagnostics render)."""
    from dataclasses import replace

    import cv2
    import numpy as np

    from cell.compose.build import cell_lighting
    from cell.compose.diag.nominal_render import NominalCamera, projector_views
    from cell.compose.shift_world import World
    from cell.patterns import render_pattern
    from cell.recipe.schema import load_recipe
    from cell.recipe.screen_pattern import screen_pattern
    from cell.recipe.yamlnodes import SchemaError

    try:
        light, _ = cell_lighting(config.load(args.config))
        recipe = load_recipe(args.file)
    except (config.ConfigError, SchemaError) as exc:
        print(f"cell recipe preview: {exc}", file=sys.stderr)
        return 2
    if not 0 <= args.capture < len(recipe.captures):
        print(
            f"cell recipe preview: {args.file} has captures 0..{len(recipe.captures) - 1}",
            file=sys.stderr,
        )
        return 2
    cap = recipe.captures[args.capture]
    exposure = cap.exposure_us or recipe.camera.exposure_us
    # the nominal camera exposes at the recipe's default: give it this capture's exposure
    recipe = replace(recipe, camera=replace(recipe.camera, exposure_us=exposure))
    world = World.build(recipe, [])
    camera = NominalCamera(recipe, world.golden)
    w, h = light.resolution_px
    base = screen_pattern(recipe, w * camera.projector_throw / recipe.captures[0].standoff_mm)
    fb = render_pattern(
        base.kind, max(base.levels, 2), base.cell_px, w, h, base.colour, base.shift_px
    )
    view = projector_views(recipe, fb, camera.projector_throw)[args.capture]
    image = np.asarray(camera.render(world.golden, args.capture, view))
    if image.dtype != np.uint8:
        image = np.clip(image, 0, 255).astype(np.uint8)
    out = image[..., ::-1] if image.ndim == 3 else image  # RGB to OpenCV's BGR
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(args.out), out)
    print(
        json.dumps(
            {
                "capture": args.capture,
                "out": str(args.out),
                "shape": list(image.shape),
                "roi": None
                if cap.roi is None
                else [cap.roi.x_px, cap.roi.y_px, cap.roi.width_px, cap.roi.height_px],
                "exposure_us": exposure,
                "pattern_shift": list(cap.pattern_shift),
            }
        )
    )
    return 0
