"""Render confirmation of a plan's claimed area with the camera twin (issue 16 s2: the planner's
claimed area and the rendered coverage must agree within 2 % of the part).

On a random sample of the part's inspectable faces (drawn by area, from its own seed), one
defect of each kind the plan looks for, of the planned size, at a random point and direction
of the face (cell.planning.coverage.place_on_face, the shift's draw) is rendered by the camera
twin's numpy reference (``fine``: 4 x 4 sub-samples a pixel) from the plan's poses, under the
light and pattern the plan assumed (the recipe's pattern at the projector's scale, its
brightness and exposure, an ideal 8-bit sensor), in a 40 x 40 px window about the defect, and
judged by the study's metric at the plan's band: the share of the defect's pixels (its area at
the face's scale) whose golden and defective renders differ by the band in some channel,
combined over the kinds as the plan combines them, against chi. A face counts as rendered
covered where some pose gets there.

Which poses are rendered: for a face the plan claims, the poses that claim it; for one it does
not, the poses from which the physics rated it highest (``unclaimed_poses``). The rendered
area is then estimated from the two strata (claimed and not), each face weighing its area, and
reported with its standard error beside the claimed area, both as % of the inspectable area.

``cell design`` runs the plans and these renders as tasks (:func:`executor`: in this process,
or on Dask as the study's sweep does): :func:`design_plan` and :func:`design_summary` per
layout, :func:`confirm_draw` then :func:`confirm_faces` on a few faces a task, then
:func:`confirm_summary`. Each face's draw comes from its own seed (the confirmation's seed and
the face), so the result does not depend on how the faces are split into tasks.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np

from cell.planning.coverage import place_on_face

WINDOW_PX = 40
CHUNK_FACES = 4  # faces a render task holds (a face: up to 3 poses x 3 kinds x 2 renders)


class _Lazy:
    """A task run in this process when its result is first asked for (so a progress bar
    advances as results are collected), with a Dask future's ``result``."""

    def __init__(self, fn: Callable[..., Any], args: tuple[Any, ...], kw: dict[str, Any]) -> None:
        self._call: tuple[Callable[..., Any], tuple[Any, ...], dict[str, Any]] | None = (
            fn, args, kw,
        )  # fmt: skip
        self._value: Any = None

    def result(self) -> Any:
        if self._call is not None:
            fn, args, kw = self._call
            args = tuple(a.result() if isinstance(a, _Lazy) else a for a in args)
            self._value, self._call = fn(*args, **kw), None
        return self._value


class _InProcess:
    def submit(self, fn: Callable[..., Any], *args: Any, **kw: Any) -> _Lazy:
        return _Lazy(fn, args, kw)

    def as_completed(self, futures: list[Any]) -> Iterator[Any]:
        return iter(futures)


class _Dask:
    def __init__(self, client: Any) -> None:
        self.client = client

    def submit(self, fn: Callable[..., Any], *args: Any, **kw: Any) -> Any:
        return self.client.submit(fn, *args, pure=False, **kw)

    def as_completed(self, futures: list[Any]) -> Iterator[Any]:
        from distributed import as_completed

        return iter(as_completed(futures))


@contextmanager
def executor(scheduler: str | None, workers: int = 2) -> Iterator[Any]:
    """Where ``cell design``'s tasks run: None in this process; ``local`` a Dask cluster on
    loopback with ``workers`` single-threaded processes; else the address of a running Dask
    scheduler (sim/study/runner.py's choices)."""
    if scheduler is None:
        yield _InProcess()
        return
    from distributed import Client, LocalCluster

    cluster = None
    if scheduler == "local":
        cluster = LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
            dashboard_address="127.0.0.1:0",
        )  # fmt: skip
    client = Client(cluster if cluster is not None else scheduler)
    try:
        yield _Dask(client)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def design_plan(opts: dict[str, Any], part: Any, layout: Any) -> Any:
    """One layout's plan (cell.planning.planner.Plan) under the physics rule, with the robot
    twin's reach (the layout's tool) and moveJ times at ``opts``' joint speed and acceleration;
    a screen layout's poses each with their own exposures."""
    from cell.compose.planner import planner_physics, planner_robot, planner_screen_physics
    from cell.planning import design
    from cell.planning.planner import PlanSettings, make_plan
    from cell.planning.rig import planner_geometry, planner_pose_fn
    from cell.planning.visibility import Rig

    physics = dict(
        material=opts["material"], exposure_us=layout.exposure_us, pattern=opts["pattern"],
        levels=opts["levels"], colour=True, brightness_pct=80.0, band_dn=opts["detect_dn"],
        chi=opts["threshold"], size_mm=opts["defect_mm"], defects=None, aggregate="mean",
    )  # fmt: skip
    light0 = layout.lights[0]
    if light0.kind == "screen":
        rule: Any = planner_screen_physics(
            mount=design.screen_mount(light0), fixed=not light0.on_tool,
            screen_mm=design.screen_size_mm(light0), pitch_mm=light0.pixel_pitch_mm,
            standoff_mm=layout.standoff_mm, **physics,
        )  # fmt: skip
    else:
        rule = planner_physics(**physics)
    rigs, extras = [], []
    for light in layout.lights:
        geo = planner_geometry(light, fixed_ok=True)
        rigs.append(
            Rig(
                standoff_mm=layout.standoff_mm or geo["standoff_mm"],
                px_per_mm=opts["px_per_mm"],
                projector_offset_mm=geo["projector_offset_mm"],
                light_in_part_mm=geo["light_in_part_mm"],
            )
        )
        if light.on_tool:
            from cell.geometry.layout import DEFAULT_LAYOUT

            extras.append(light.tool_box(DEFAULT_LAYOUT.tcp_offset_m))
    pose_fn = planner_pose_fn()
    if opts["no_robot"]:
        from cell.planning.ordering import angular_proxy

        reach_fn = None
        travel_fn = angular_proxy(
            pose_fn, rigs[0].standoff_mm, opts["joint_speed"], opts["joint_accel"]
        )
    else:
        reach_fn, travel_fn = planner_robot(
            opts["step_deg"], opts["limit_deg"], rigs[0].standoff_mm, tuple(extras),
            opts["joint_speed"], opts["joint_accel"],
        )  # fmt: skip
    settings = PlanSettings(
        chi=opts["threshold"], coverage=opts["coverage"], step_deg=opts["step_deg"],
        limit_deg=opts["limit_deg"], time_limit_s=opts["time_limit_s"],
    )  # fmt: skip
    return make_plan(
        part, None, rigs[0], pose_fn, travel_fn, reach_fn, settings,
        physics=rule, rule="physics", more_lights=rigs[1:],
    )  # fmt: skip


def design_summary(plan: Any, opts: dict[str, Any], layout: Any) -> dict[str, Any]:
    """What the table needs of a plan (small: it travels back from a worker): the row's
    figures, each face's owning capture and the captures' labels (for the picture)."""
    from cell.compose.planner import COLLIDING_MOVE_S
    from cell.planning import design
    from cell.planning.planner import uncovered_reasons

    total = plan.part.inspectable_area_mm2
    per_source = 1
    if plan.exposure_sets:
        exposures = sum(e.count for e in plan.exposure_sets)
    else:
        per_source = int(getattr(plan.physics, "exposures", 1))
        exposures = int(sum(plan.exposures)) * per_source
    # moves with no collision-free route: the travel fn (planner_robot's ViaRouter) routes the
    # others through via points at their legs' time and adds the penalty only to these
    colliding = int(plan.tour_s // COLLIDING_MOVE_S)
    tour = plan.tour_s - colliding * COLLIDING_MOVE_S
    cycle = design.cycle_s(tour, exposures, layout.exposure_us, plan.exposure_sets)
    limits = design.limits_text(uncovered_reasons(plan), total)
    if colliding:
        limits += f"; {colliding} moves of the tour have no collision-free route"
    per_pose = [
        {"n": r.n, "yaw_deg": r.yaw_deg, "pitch_deg": r.pitch_deg, "travel_s": round(r.travel_s, 3),
         **(plan.exposure_sets[k].as_dict() if plan.exposure_sets
            else {"exposures": plan.exposures[k] * per_source})}
        for k, r in enumerate(plan.rows)
    ]  # fmt: skip
    row = {
        "poses": len(plan.order),
        "standoff_mm": round(float(plan.rig.standoff_mm), 1),
        "exposures": int(exposures),
        "claimed_pct": round(plan.coverage_pct, 2),
        "reachable_pct": round(100 * plan.problem.reachable_area / plan.problem.total_area, 2),
        "cycle_s": round(cycle, 1),
        "tour_s": round(tour, 2),
        "exposure_s": round(cycle - tour, 2),
        "colliding_moves": colliding,
        "limits": limits,
        "per_pose": per_pose,
        "seconds": round(sum(plan.seconds.values()), 1),
    }
    labels = [f"{r.n}: yaw {r.yaw_deg:g}, pitch {r.pitch_deg:g}" for r in plan.rows]
    return {"row": row, "owner": plan.owner, "labels": labels}


def confirm(plan: Any, *, samples: int = 60, seed: int = 16, **kw: Any) -> dict[str, Any]:
    """Rendered vs claimed coverage of ``plan`` on ``samples`` claimed and ``samples``
    unclaimed faces, in this process (:func:`confirm_draw`, :func:`confirm_faces`,
    :func:`confirm_summary`; ``kw`` as :func:`confirm_faces` takes them)."""
    progress = kw.pop("progress", None)
    unclaimed_poses = kw.pop("unclaimed_poses", 3)
    items = confirm_draw(plan, samples, seed, unclaimed_poses)
    rows: list[dict[str, Any]] = []
    for k in range(0, len(items), CHUNK_FACES):
        rows += confirm_faces(plan, items[k : k + CHUNK_FACES], seed=seed, **kw)
        if progress is not None:
            progress(len(rows), len(items))
    return confirm_summary(plan, rows)


def confirm_draw(
    plan: Any,
    samples: int,
    seed: int = 16,
    unclaimed_poses: int = 3,
    unclaimed_samples: int | None = None,
) -> list[dict[str, Any]]:
    """The faces to render, drawn by area: up to ``samples`` the plan claims and
    ``unclaimed_samples`` (default ``samples``) it does not, each with the poses (indices into the tour) to render it from: for a claimed
    face the poses that claim it, for another the ``unclaimed_poses`` the physics rated best."""
    part = plan.part
    areas = part.face_areas_mm2
    rng = np.random.default_rng(seed)
    covered = plan.owner >= 0
    claimed = np.flatnonzero(covered & part.inspectable)
    other = np.flatnonzero(~covered & part.inspectable)
    rate = plan.visibility.success

    def pick(pool: np.ndarray, n: int) -> np.ndarray:
        if not len(pool) or n <= 0:
            return pool[:0]
        w = areas[pool] / areas[pool].sum()
        return rng.choice(pool, size=min(n, len(pool)), replace=False, p=w)

    n_other = samples if unclaimed_samples is None else unclaimed_samples
    out = []
    for f in [*pick(claimed, samples), *pick(other, n_other)]:
        is_claimed = bool(covered[f])
        if is_claimed:
            cand = [k for k, faces in enumerate(plan.claimed) if f in set(faces.tolist())]
        else:
            score = np.nan_to_num(rate[plan.order, f], nan=-1.0) if rate is not None else None
            order = np.argsort(-score) if score is not None else np.arange(len(plan.order))
            cand = [int(k) for k in order[:unclaimed_poses] if score is None or score[k] >= 0]
        out.append({"face": int(f), "claimed": is_claimed, "poses": cand})
    return out


def confirm_summary(plan: Any, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """:func:`summarise` for ``plan``'s strata."""
    part = plan.part
    covered = plan.owner >= 0
    claimed = np.flatnonzero(covered & part.inspectable)
    other = np.flatnonzero(~covered & part.inspectable)
    return summarise(rows, part.face_areas_mm2, claimed, other, part.inspectable_area_mm2)


def confirm_faces(
    plan: Any,
    items: list[dict[str, Any]],
    *,
    material: str,
    exposure_us: float,
    pattern: str,
    levels: int,
    rog_mm: float,
    brightness_pct: float,
    band_dn: float,
    size_mm: float,
    seed: int = 16,
    screen: tuple[Any, bool, tuple[float, float]] | None = None,
) -> list[dict[str, Any]]:
    """Render each drawn face (:func:`confirm_draw`) from its poses until one shows its defects
    (a plan with a tool or cell-fixed point source, or a pattern screen).

    ``screen`` = (mount, fixed, size_mm): the plan's light is a pattern screen (mount in the
    camera frame, or with ``fixed`` in the part frame), rendered by the reference's fast
    screen method under each of the pose's exposures as the plan chose them (each shift's
    pattern image, each bracket an exposure scale of the same render), a pixel changed where
    any exposure moves it by the band."""
    from cell.geometry.frames import DEFAULT_PROJECTOR_OFFSET
    from cell.lighting import DEFAULT_LIGHTS
    from cell.patterns import render_pattern
    from cell.planning.visibility import project
    from sim.camera.mesh_part import MeshDefect, MeshPart
    from sim.camera.mesh_reference import NumpyMeshRenderer
    from sim.camera.mesh_scene import Intrinsics, MeshScene, Projector, look_at
    from sim.camera.scene import MATERIALS
    from sim.camera.sensor import STUDY_EXPOSURE, Sensor
    from sim.camera.twin import REFERENCE_EXPOSURE_US
    from sim.camera.twin_wiring import view_from_framebuffer

    part, rig = plan.part, plan.rig
    mesh = part.mesh
    mpart = MeshPart.from_trimesh(part.name, mesh, MATERIALS[material])
    light = DEFAULT_LIGHTS[0]
    cell_px = max(1, round(light.px_per_mm_at(rig.standoff_mm) * rog_mm))
    fb = render_pattern(pattern, max(levels, 2), cell_px, *light.resolution_px, True)  # type: ignore[arg-type]
    view = view_from_framebuffer(fb, brightness_pct)
    exposure = STUDY_EXPOSURE * exposure_us / REFERENCE_EXPOSURE_US
    kinds = [k for k in ("colour", "crack", "crater") if k in plan.defects]
    renderer, sensor = NumpyMeshRenderer("fine"), Sensor()
    poses = [plan.candidates[i] for i in plan.order]
    rng = np.random.default_rng(seed)

    def rendered_ok(face: int, vp: Any, k: int) -> tuple[bool, float]:
        cam = vp.camera_to_part
        if rig.light_in_part_mm is not None:
            proj = look_at(rig.light_in_part_mm, (0.0, 0.0, 0.0))  # aimed at the part
        else:
            proj = cam @ DEFAULT_PROJECTOR_OFFSET
        projector = Projector(proj, view.image, light.throw or 1.875, view.brightness)
        if screen is not None:
            return _screen_ok(face, vp, k)
        vals = []
        for kind in kinds:
            point, t = place_on_face(rng, mesh.triangles[face], mesh.face_normals[face])
            u, v, z = project(rig, cam, point[None])[0]
            cx, cy = rig.principal_px
            intr = Intrinsics(WINDOW_PX, WINDOW_PX, rig.focal_px,
                              cx - (u - WINDOW_PX / 2), cy - (v - WINDOW_PX / 2))  # fmt: skip
            scene = MeshScene(mpart, intr, cam, projector, 1.0, exposure, 300.0)
            golden = sensor.expose(renderer.render(scene)).astype(np.int32)
            dft = MeshDefect(kind, tuple(point), int(face), size_mm, tuple(t))  # type: ignore[arg-type]
            d = mpart.with_defects([dft])
            img = sensor.expose(renderer.render(scene.with_(part=d))).astype(np.int32)
            changed = int((np.abs(img - golden) >= band_dn).any(axis=-1).sum())
            expected = _area(kind, size_mm) * (rig.focal_px / z) ** 2
            vals.append(min(changed / expected, 1.0))
        comb = min(vals) if plan.aggregate == "min" else float(np.mean(vals))
        return comb >= plan.settings.chi, comb

    sources: dict[int, list[Any]] = {}

    def _screen_ok(face: int, vp: Any, k: int) -> tuple[bool, float]:
        from sim import admissibility_screen as ads
        from sim import screen_prefilter as sp
        from sim import screen_reflection as sr

        assert screen is not None
        mount, fixed, size = screen
        cam = vp.camera_to_part
        # the screen's frame where the rule rates it and the twin draws it (not the mount's)
        pose = ads.screen_pose(np.asarray(mount) if fixed else cam @ np.asarray(mount))
        rule = plan.physics
        option = plan.exposure_sets[k] if plan.exposure_sets else getattr(rule, "full", None)
        if hasattr(rule, "_screen") and option is not None:
            spec = rule._screen(pose, option)  # the pose's own shifts and brackets
        else:
            spec = ads.Screen(pose, size)
        phys = getattr(rule, "_physics", None)
        if hasattr(ads, "table_white") and phys is not None:
            white = float(ads.table_white(mpart.material, phys))
        else:
            white = float(sp.table_lookup(sp.brdf_table(mpart.material), np.array([1.0]))[0])
        radiance = spec.mirror_fs / white
        if hasattr(ads, "screen_image") and phys is not None:
            # the very images the screen physics evaluates (and the screen twin shows)
            images = [ads.screen_image(phys, spec, i, 256) for i in range(spec.images)]
        else:
            images = _fringe_images(spec, size)
        if k not in sources:  # a source's blur stack is built once per pose, not per face
            sources[k] = [sr.ScreenSource(pose, size, im, radiance) for im in images]
        srcs = sources[k]
        rend = NumpyMeshRenderer("standard", screen_method="fast")
        vals = []
        for kind in kinds:
            point, t = place_on_face(rng, mesh.triangles[face], mesh.face_normals[face])
            u, v, z = project(rig, cam, point[None])[0]
            cx, cy = rig.principal_px
            intr = Intrinsics(WINDOW_PX, WINDOW_PX, rig.focal_px,
                              cx - (u - WINDOW_PX / 2), cy - (v - WINDOW_PX / 2))  # fmt: skip
            dft = MeshDefect(kind, tuple(point), int(face), size_mm, tuple(t))  # type: ignore[arg-type]
            d = mpart.with_defects([dft])
            changed = np.zeros((WINDOW_PX, WINDOW_PX), bool)
            for src in srcs:
                scene = MeshScene(mpart, intr, cam, None, exposure=1.0, screen=src)
                g_raw = rend.render(scene)
                d_raw = rend.render(scene.with_(part=d))
                for b in spec.brackets:  # the brackets the pose takes
                    g_dn = sensor.expose(g_raw * b).astype(np.int32)
                    d_dn = sensor.expose(d_raw * b).astype(np.int32)
                    changed |= (np.abs(d_dn - g_dn) >= band_dn).any(axis=-1)
            expected = _area(kind, size_mm) * (rig.focal_px / z) ** 2
            vals.append(min(int(changed.sum()) / expected, 1.0))
        comb = min(vals) if plan.aggregate == "min" else float(np.mean(vals))
        return comb >= plan.settings.chi, comb

    rows: list[dict[str, Any]] = []
    for item in items:
        f = int(item["face"])
        rng = np.random.default_rng([seed, f])  # the face's own draw, however tasks split
        ok, best = False, 0.0
        for k in item["poses"]:
            ok_k, comb = rendered_ok(f, poses[k], k)
            best = max(best, comb)
            if ok_k:
                ok = True
                break
        rows.append({"face": f, "claimed": item["claimed"], "rendered": ok, "best": best})
    return rows


def _fringe_images(spec: Any, size: tuple[float, float]) -> list[np.ndarray]:
    """The phase-shifted sinusoids of a fringe screen (sim/admissibility_screen.py before it
    modelled the recipe's pattern)."""
    w_px = 256
    xs = ((np.arange(w_px) + 0.5) / w_px - 0.5) * size[0]
    h_px = max(2, round(w_px * size[1] / size[0]))
    ys = (0.5 - (np.arange(h_px) + 0.5) / h_px) * size[1]
    images = []
    for axis, coord in ((0, xs), (1, ys)):
        for j in range(spec.phases):
            f = 0.5 + 0.5 * np.cos(2 * np.pi * coord / spec.period + 2 * np.pi * j / spec.phases)
            img = np.tile(f[None, :], (h_px, 1)) if axis == 0 else np.tile(f[:, None], (1, w_px))
            images.append(np.repeat(img[..., None], 3, axis=-1))
    return images


def _area(kind: str, size_mm: float) -> float:
    if kind == "crater":
        return math.pi * (size_mm / 2) ** 2
    if kind == "crack":
        return size_mm * 0.1
    return size_mm * size_mm


def summarise(
    rows: list[dict[str, Any]],
    areas: np.ndarray,
    claimed: np.ndarray,
    other: np.ndarray,
    total_mm2: float,
) -> dict[str, Any]:
    """The rendered area estimated from the two strata, as % of the inspectable area."""
    out: dict[str, Any] = {"faces_rendered": len(rows)}
    est, var = 0.0, 0.0
    for name, pool, flag in (("claimed", claimed, True), ("unclaimed", other, False)):
        rs = [r for r in rows if r["claimed"] is flag]
        stratum = float(areas[pool].sum())
        p = float(np.mean([r["rendered"] for r in rs])) if rs else 0.0
        est += p * stratum
        if rs:
            # the variance of a share seen as 0 or 1 in few samples is not 0: (k + 1/2) /
            # (n + 1) in the binomial variance (Jeffreys' centre) keeps it honest
            k = sum(bool(r["rendered"]) for r in rs)
            q = (k + 0.5) / (len(rs) + 1)
            var += (stratum**2) * q * (1 - q) / len(rs)
        out[f"{name}_sampled"] = len(rs)
        out[f"{name}_confirmed_share"] = round(p, 4)
        out[f"{name}_pct"] = round(100 * stratum / total_mm2, 3)
    out["rendered_pct"] = round(100 * est / total_mm2, 3)
    out["rendered_se_pct"] = round(100 * math.sqrt(var) / total_mm2, 3)
    out["claimed_minus_rendered_pct"] = round(out["claimed_pct"] - out["rendered_pct"], 3)
    out["rows"] = rows
    return out
