"""``cell line``: a simulated shift of the whole cell, then its report.

Part of the composition root (see :mod:`cell.compose_shift` for the wiring). Steps: seed the
shift's parts in the covered area of the recipe, start the PLC, screen and robot twins as
their own processes, connect the real drivers, teach the golden data from good parts placed with
jitter, run the controller until the line has passed every part, and write the report.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import time
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

from tqdm import tqdm

from cell.clock import MonotonicClock
from cell.compose import TwinProcess
from cell.compose_shift import (
    ShiftOptions,
    World,
    WorldInspector,
    covered_faces,
    joints_for_fn,
    locator,
    path_check_fn,
    retract_for,
    rig_for,
    screen_pattern_source,
    seed_manifest,
    tcp_pose_fn,
)
from cell.config import CellSettings
from cell.controller import CellController
from cell.inspection import PartInfo, RecipeBook
from cell.packml import Command
from cell.protocols.jsonlines import request
from cell.recipe import golden as golden_mod
from cell.recipe.engine import RecipeEngine
from cell.recipe.inspector import RecipeInspector
from cell.recipe.plan import Limits, compile_plan, path_problems
from cell.recipe.schema import load_recipe
from cell.results.report import SeededDefect, ShiftPart, write_report
from cell.results.store import ResultStore
from cell.results.timing import headline, stage_timings, table
from cell.status import CellStatus

log = logging.getLogger(__name__)


async def run_shift(opts: ShiftOptions, progress: bool = True) -> dict[str, Any]:
    from drivers.plc_modbus import ModbusPlc
    from drivers.screen_serial import SerialPatternScreen
    from drivers.ur_robot import UrRobot
    from sim.camera.mesh_scene import Intrinsics
    from sim.camera.twin import SimCamera
    from sim.camera.twin_wiring import tcp_in_part_mm
    from sim.robot.layout import DEFAULT_LAYOUT

    t_start = time.monotonic()
    out = opts.out
    out.mkdir(parents=True, exist_ok=True)
    recipe = load_recipe(opts.recipe)
    faces = covered_faces(recipe)
    manifest = seed_manifest(recipe, opts, faces)
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1))
    world = World.build(recipe, manifest)
    layout = DEFAULT_LAYOUT
    rig = rig_for(recipe)
    w, h = rig.sensor_px
    intrinsics = Intrinsics(w, h, rig.focal_px, w / 2, h / 2)

    twins: dict[str, TwinProcess] = {}
    devices: list[Any] = []
    clock = MonotonicClock()
    try:
        twins["plc"] = await TwinProcess.start(
            "plc",
            (
                "--port",
                "0",
                "--manifest",
                str(out / "manifest.json"),
                "--index-s",
                "1.0",
                "--result-timeout-s",
                "900",
            ),
        )
        twins["screen"] = await TwinProcess.start("screen", ("--port", "0", "--no-pty"))
        twins["robot"] = await TwinProcess.start(
            "robot", ("--host", opts.robot_host, "--speed", str(opts.robot_speed))
        )
        host, port = str(twins["plc"].info["address"]).rsplit(":", 1)
        plc = ModbusPlc(host, int(port))
        screen = SerialPatternScreen(str(twins["screen"].info["url"]))
        robot = UrRobot(opts.robot_host)
        for d in (plc, screen, robot):
            await d.connect()
            devices.append(d)

        async def pose_source() -> Any:
            return tcp_in_part_mm(
                await robot.actual_pose(), layout.part_centre_base_m, layout.part_yaw_rad
            )

        camera = SimCamera(
            world.golden,
            intrinsics,
            pose_source,
            screen_pattern_source(str(twins["screen"].info["control"]), out / ".frames"),
            clock=clock,
            seed=opts.seed,
            engine=opts.engine,
            quality=opts.quality,
            placement_jitter_mm=opts.placement_jitter_mm,
            placement_jitter_deg=opts.placement_jitter_deg,
        )
        await camera.connect()
        devices.append(camera)
        width_px = int(twins["screen"].info.get("resolution", [1920, 1080])[0])
        projector_px_per_mm = width_px * camera.projector_throw / recipe.captures[0].standoff_mm

        engine = RecipeEngine(
            robot,
            screen,
            camera,
            clock,
            locate=locator(recipe, world.golden.mesh, intrinsics, layout),
        )
        pose_for, joints_for = tcp_pose_fn(layout), joints_for_fn(layout)
        retract, path = retract_for(layout), path_check_fn(layout)
        golden_dir = out / "golden"
        await _teach(
            engine,
            camera,
            world,
            recipe,
            opts,
            pose_for,
            joints_for,
            retract,
            path,
            projector_px_per_mm,
            golden_dir,
            progress,
        )

        store = ResultStore(out / "store")
        store.open()
        inspector = RecipeInspector(
            engine,
            RecipeBook({recipe.id: recipe}),
            pose_for,
            Limits(w, h),
            projector_px_per_mm,
            store=store,
            joints_for=joints_for,
            golden_dir=golden_dir,
            save_images=opts.save_images,
            retract=retract,
            path=path,
        )
        refused = inspector.problems()
        if refused:
            raise RuntimeError(f"recipe refused by its dry run: {refused}")
        status = CellStatus()
        settings = replace(CellSettings(), cycle_timeout_s=600.0, result_ack_timeout_s=30.0)
        controller = CellController(
            plc, WorldInspector(inspector, camera, world), status, clock, settings, auto_start=True
        )
        runner = asyncio.create_task(controller.run(), name="controller")
        controller.request(Command.RESET, "cell line")
        plc_control = str(twins["plc"].info["control"])
        done: list[dict[str, Any]] = []
        bar = tqdm(total=opts.parts, desc="shift", unit="part", disable=not progress)
        shown = 0
        try:
            while not runner.done():
                done = [p for p in (await request(plc_control, "log"))["parts"] if p.get("bin")]
                if not progress:  # no terminal for a bar: one line per part instead
                    for p in done[shown:]:
                        r = next((r for r in status.history if r.serial == p["serial"]), None)
                        verdict = r.verdict.value if r else "no result"
                        print(f"part {p['serial']}: {verdict} -> {p['bin']}", flush=True)
                bar.update(len(done) - shown)
                shown = len(done)
                if len(done) >= opts.parts:
                    break
                await asyncio.sleep(0.5)
        finally:
            bar.close()
            controller.shutdown()
            await asyncio.gather(runner, return_exceptions=True)
            store.close()
        reader = ResultStore(out / "store")
        reader.open_for_reading()
        try:
            timing = stage_timings(reader)
        finally:
            reader.close()
        print(table(timing), flush=True)
        seconds = time.monotonic() - t_start
        covered_mm2 = float(world.golden.mesh.area_faces[faces].sum())
        return _report(out, manifest, done, status, recipe, opts, seconds, timing, covered_mm2)
    finally:
        for d in reversed(devices):
            with contextlib.suppress(Exception):
                await d.close()
        for t in twins.values():
            await t.stop()


async def _teach(
    engine: RecipeEngine,
    camera: Any,
    world: World,
    recipe: Any,
    opts: ShiftOptions,
    pose_for: Any,
    joints_for: Any,
    retract: Any,
    path: Any,
    projector_px_per_mm: float,
    golden_dir: Path,
    progress: bool,
) -> None:
    """Golden teach: ``opts.teach`` good parts, each placed anew (jitter) and imaged with
    noise, through the same engine and devices as the shift."""
    plan = compile_plan(recipe, pose_for, projector_px_per_mm, joints_for, retract)
    blocked = path_problems(plan, path)
    if blocked:  # refused before anything moves
        raise RuntimeError(f"recipe {recipe.name} refused: {'; '.join(blocked)}")
    images: list[list[Any]] = [[] for _ in recipe.captures]
    design = None
    if opts.teach_design == "tolerance":
        from sim.camera.twin_wiring import tolerance_design

        design = tolerance_design(
            opts.teach, opts.placement_jitter_mm, opts.placement_jitter_deg, opts.teach_span
        )
    for i in tqdm(range(opts.teach), desc="teach", unit="part", disable=not progress):
        camera.set_part(world.golden)
        camera.new_placement(None if design is None else tuple(float(v) for v in design[i]))
        record = await engine.run(plan, None, PartInfo(serial=-(i + 1), recipe_id=recipe.id))
        for rec in record.captures:
            if rec.frame is None:  # the cycle stopped before this capture: say why
                why = rec.error or record.outcome.reason
                raise RuntimeError(f"teach part {i + 1}: capture {rec.index} failed: {why}")
            images[rec.index].append(rec.frame.image)
        if not progress:  # no terminal for a bar: one line per taught part instead
            print(f"teach {i + 1}/{opts.teach}", flush=True)
    thresholds = golden_mod.thresholds_of(recipe)
    models = [
        await asyncio.to_thread(golden_mod.teach_capture, imgs, thresholds) for imgs in images
    ]
    golden_mod.save(recipe, models, golden_dir)


def _report(
    out: Path,
    manifest: list[dict[str, Any]],
    done: list[dict[str, Any]],
    status: CellStatus,
    recipe: Any,
    opts: ShiftOptions,
    seconds: float,
    timing: list[Any],
    covered_mm2: float,
) -> dict[str, Any]:
    truth = {int(p["serial"]): p["truth"] for p in manifest}
    results = {r.serial: r for r in status.history}
    parts: list[ShiftPart] = []
    for entry in done:
        serial = int(entry["serial"])
        r = results.get(serial)
        seeded = [
            SeededDefect(d["kind"], d["size_mm"], tuple(d["point_mm"]))
            for d in truth.get(serial, {}).get("defects", [])
        ]
        reported = []
        if r is not None:
            for d in r.details.get("defect_list", []):
                if d.get("x_mm") is not None:
                    reported.append((d["x_mm"], d["y_mm"], d["z_mm"]))
        parts.append(
            ShiftPart(
                serial,
                seeded,
                r.verdict.value if r else "none",
                r.reason if r else "no result",
                entry.get("bin"),
                r.cycle_s if r else None,
                reported,
            )
        )
    meta = {
        "recipe": f"{recipe.name} v{recipe.version}",
        "parts": opts.parts,
        "seed": opts.seed,
        "quality": opts.quality,
        "engine": opts.engine,
        "teach": opts.teach,
        "robot_speed": opts.robot_speed,
        "seconds": round(seconds, 1),
        # The area the defects were seeded over: what "detected in the covered area" covers.
        "covered_mm2": round(covered_mm2, 1),
        "coverage": (
            f"audited ({recipe.extra['plan']['audit']['faces']})"
            if recipe.extra.get("plan", {}).get("audit")
            else "planner"
        ),
    }
    path = write_report(parts, out, meta, [t.to_dict() for t in timing])
    summary = json.loads((out / "summary.json").read_text())
    return {
        **{
            k: summary[k]
            for k in (
                "parts",
                "ok",
                "nok",
                "incomplete",
                "detection_rate",
                "false_reject_rate",
                "mean_cycle_s",
            )
        },
        "escapes": summary["escapes"],
        **headline(timing),
        "report": str(path),
        "options": asdict(opts) | {"recipe": str(opts.recipe), "out": str(opts.out)},
    }
