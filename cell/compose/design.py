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
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from cell.planning.coverage import place_on_face

WINDOW_PX = 40


def confirm(
    plan: Any,
    *,
    material: str,
    exposure_us: float,
    pattern: str,
    levels: int,
    rog_mm: float,
    brightness_pct: float,
    band_dn: float,
    size_mm: float,
    samples: int = 60,
    unclaimed_poses: int = 3,
    seed: int = 16,
    progress: Callable[[int, int], None] | None = None,
    screen: tuple[Any, bool, tuple[float, float]] | None = None,
) -> dict[str, Any]:
    """Rendered vs claimed coverage of ``plan`` (a cell.planning.planner.Plan with a tool or
    cell-fixed point source) on ``samples`` claimed and ``samples`` unclaimed faces.

    ``screen`` = (mount, fixed, size_mm): the plan's light is a pattern screen (mount in the
    camera frame, or with ``fixed`` in the part frame), rendered by the reference's fast
    screen method under each of the fringe images sim/admissibility_screen.py assumes (the
    brackets as exposure scales of the same render), a pixel changed where any exposure moves
    it by the band."""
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
    areas = part.face_areas_mm2
    rng = np.random.default_rng(seed)
    covered = plan.owner >= 0
    claimed = np.flatnonzero(covered & part.inspectable)
    other = np.flatnonzero(~covered & part.inspectable)
    light = DEFAULT_LIGHTS[0]
    cell_px = max(1, round(light.px_per_mm_at(rig.standoff_mm) * rog_mm))
    fb = render_pattern(pattern, max(levels, 2), cell_px, *light.resolution_px, True)  # type: ignore[arg-type]
    view = view_from_framebuffer(fb, brightness_pct)
    exposure = STUDY_EXPOSURE * exposure_us / REFERENCE_EXPOSURE_US
    kinds = [k for k in ("colour", "crack", "crater") if k in plan.defects]
    renderer, sensor = NumpyMeshRenderer("fine"), Sensor()
    rate = plan.visibility.success
    poses = [plan.candidates[i] for i in plan.order]

    def pick(pool: np.ndarray) -> np.ndarray:
        if not len(pool):
            return pool
        w = areas[pool] / areas[pool].sum()
        return rng.choice(pool, size=min(samples, len(pool)), replace=False, p=w)

    def rendered_ok(face: int, vp: Any) -> tuple[bool, float]:
        cam = vp.camera_to_part
        if rig.light_in_part_mm is not None:
            proj = look_at(rig.light_in_part_mm, (0.0, 0.0, 0.0))  # aimed at the part
        else:
            proj = cam @ DEFAULT_PROJECTOR_OFFSET
        projector = Projector(proj, view.image, light.throw or 1.875, view.brightness)
        if screen is not None:
            return _screen_ok(face, vp)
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

    def _screen_ok(face: int, vp: Any) -> tuple[bool, float]:
        from sim import admissibility_screen as ads
        from sim import screen_reflection as sr

        assert screen is not None
        mount, fixed, size = screen
        cam = vp.camera_to_part
        pose = np.asarray(mount) if fixed else cam @ np.asarray(mount)
        spec = ads.Screen(pose, size)
        white = float(sr.table_lookup(sr.brdf_table(mpart.material), np.array([1.0]))[0])
        radiance = spec.mirror_fs / white
        w_px = 256
        xs = ((np.arange(w_px) + 0.5) / w_px - 0.5) * size[0]
        h_px = max(2, round(w_px * size[1] / size[0]))
        ys = (0.5 - (np.arange(h_px) + 0.5) / h_px) * size[1]
        images = []
        for axis, coord in ((0, xs), (1, ys)):
            for j in range(spec.phases):
                f = 0.5 + 0.5 * np.cos(
                    2 * np.pi * coord / spec.period + 2 * np.pi * j / spec.phases
                )
                img = (
                    np.tile(f[None, :], (h_px, 1)) if axis == 0 else np.tile(f[:, None], (1, w_px))
                )
                images.append(np.repeat(img[..., None], 3, axis=-1))
        srcs = [sr.ScreenSource(pose, size, im, radiance) for im in images]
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
                for b in spec.brackets:
                    g_dn = sensor.expose(g_raw * b).astype(np.int32)
                    d_dn = sensor.expose(d_raw * b).astype(np.int32)
                    changed |= (np.abs(d_dn - g_dn) >= band_dn).any(axis=-1)
            expected = _area(kind, size_mm) * (rig.focal_px / z) ** 2
            vals.append(min(int(changed.sum()) / expected, 1.0))
        comb = min(vals) if plan.aggregate == "min" else float(np.mean(vals))
        return comb >= plan.settings.chi, comb

    faces_c, faces_u = pick(claimed), pick(other)
    total = len(faces_c) + len(faces_u)
    rows: list[dict[str, Any]] = []
    for n, f in enumerate([*faces_c, *faces_u]):
        is_claimed = bool(covered[f])
        if is_claimed:
            cand = [k for k, faces in enumerate(plan.claimed) if f in set(faces.tolist())]
        else:
            score = np.nan_to_num(rate[plan.order, f], nan=-1.0) if rate is not None else None
            order = np.argsort(-score) if score is not None else np.arange(len(poses))
            cand = [int(k) for k in order[:unclaimed_poses] if score is None or score[k] >= 0]
        ok, best = False, 0.0
        for k in cand:
            ok_k, comb = rendered_ok(int(f), poses[k])
            best = max(best, comb)
            if ok_k:
                ok = True
                break
        rows.append({"face": int(f), "claimed": is_claimed, "rendered": ok, "best": best})
        if progress is not None:
            progress(n + 1, total)
    return summarise(rows, areas, claimed, other, part.inspectable_area_mm2)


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
