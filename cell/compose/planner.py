"""Planner hooks of ``cell plan`` (cell/cli/plan.py): the robot's reachability and travel times
from its MuJoCo collision model, and the face-id renderer. The imports stay lazy so planning
loads no MuJoCo or GL unless used; the cell's geometry itself is plain numpy
(:mod:`cell.geometry`)."""

from __future__ import annotations

from typing import Any

# The travel cost added to a move with no collision-free route (straight, or through one or two
# via viewpoints): a tour shows each such move as >= this.
COLLIDING_MOVE_S = 1000.0


def planner_robot(
    step_deg: float,
    limit_deg: float,
    standoff_mm: float,
    tool_extras: tuple[Any, ...] = (),
    speed_rad_s: float = 1.05,
    accel_rad_s2: float = 1.4,
) -> tuple[Any, Any]:
    """(reach_fn, travel_fn) from the robot twin's reachability map: viewpoints reachable without
    collision, and moveJ time between the joint configurations the map chose, at the leading
    joint's ``speed_rad_s`` and ``accel_rad_s2`` (default: URScript's movej defaults, what the
    recipe engine sends unless the recipe says otherwise). ``travel_fn`` is a
    :class:`cell.planning.ordering.ViaRouter`: a move whose straight joint path collides goes
    through one or two via viewpoints of the map, each in its map configuration or another
    collision-free one (its ``route``), and costs COLLIDING_MOVE_S on top only where no
    collision-free route exists."""
    from dataclasses import replace

    import numpy as np

    from cell.geometry import kinematics as kin
    from cell.geometry.layout import DEFAULT_LAYOUT
    from cell.geometry.viewpoints import capture_pose
    from cell.planning.ordering import ViaRouter
    from sim.robot.collision import CollisionChecker
    from sim.robot.motion import movej_time_s
    from sim.robot.reach import reach_map

    # the tool carries what the cell's light adds to it (cell.lighting: its housing)
    layout = replace(DEFAULT_LAYOUT, standoff_m=standoff_mm / 1000.0, tool_extras=tool_extras)
    q = {(p.yaw_deg, p.pitch_deg): p.q for p in reach_map(layout, step_deg, limit_deg)}

    def reach(views: Any, _standoff_mm: float) -> list[bool]:
        return [q.get((float(y), float(p))) is not None for y, p in views]

    checker = CollisionChecker(layout)

    # moveJ goes straight in joint space; the map checked that path only between grid
    # neighbours, and a tour may join any two captures: each leg is checked here
    def leg_free(qa: Any, qb: Any) -> bool:
        return checker.first_collision(np.stack([qa, qb])) is None

    def leg_s(qa: Any, qb: Any) -> float:
        return movej_time_s(qa, qb, speed_rad_s, accel_rad_s2)

    # a viewpoint's other collision-free arm configurations (each the variant nearest the map's
    # own), via points where the map's configurations lie in branches no free straight path
    # joins (the emblem's tool screen: two such moves of its tour, issue 16)
    alternatives: dict[tuple[float, float], list[Any]] = {}
    for (yaw, pitch), qv in q.items():
        if qv is None:
            continue
        here = np.asarray(qv)
        pose = capture_pose(yaw, pitch, layout=layout)
        branches: dict[tuple[float, ...], Any] = {}
        for sol in kin.ik(pose, layout.tcp_offset, q6_singular=float(here[5])):
            key = tuple(np.round(np.mod(sol + np.pi, 2 * np.pi), 3))
            best = branches.get(key)
            if best is None or np.max(np.abs(sol - here)) < np.max(np.abs(best - here)):
                branches[key] = sol
        own = tuple(np.round(np.mod(here + np.pi, 2 * np.pi), 3))
        alternatives[(yaw, pitch)] = [
            tuple(float(v) for v in sol)
            for key, sol in sorted(branches.items())
            if key != own and not checker.in_collision(sol)
        ]
    return reach, ViaRouter(q, leg_free, leg_s, COLLIDING_MOVE_S, alternatives=alternatives)


def planner_face_id_renderer(
    mesh: Any, width_px: int, height_px: int, focal_px: float, principal_px: tuple[float, float]
) -> Any:
    """A face-id renderer (sim.camera.faceid) with the planner's pinhole camera."""
    from sim.camera.faceid import FaceIdRenderer

    return FaceIdRenderer(mesh, width_px, height_px, focal_px, principal_px)


class PhysicsRule:
    """The planner's physics rule (cell.planning.visibility.PairRule) over
    :mod:`sim.admissibility`: a point source's light on the face's real geometry, the defect's
    change over its footprint, the recipe's exposure and the compare's band."""

    def __init__(
        self,
        *,
        material: str,
        exposure_us: float,
        pattern: str,
        levels: int,
        colour: bool,
        brightness_pct: float,
        band_dn: float,
        chi: float,
        size_mm: float,
        defects: tuple[str, ...] | None,
        aggregate: str,
    ) -> None:
        from sim import admissibility

        kinds = tuple(defects) if defects else admissibility.KINDS
        unknown = sorted(set(kinds) - set(admissibility.KINDS))
        if unknown:
            raise ValueError(f"defect kinds {unknown}: the physics knows {admissibility.KINDS}")
        self._physics = admissibility.physics_for(
            material, exposure_us, pattern, levels, colour, brightness_pct,
            band_dn=band_dn, chi=chi, size_mm=size_mm, kinds=kinds, aggregate=aggregate,
        )  # fmt: skip
        self._evaluate = admissibility.evaluate
        self.defects = tuple(sorted(kinds))
        self.aggregate = aggregate
        self.label = (
            f"physics: {material} {pattern} x {levels} at {exposure_us / 1000:g} ms, band "
            f"{band_dn:g} DN, {size_mm:g} mm defects"
        )

    def __call__(
        self,
        centroid: Any,
        normal: Any,
        camera_to_part: Any,
        focal_px: float,
        light_mm: Any,
    ) -> tuple[Any, Any]:
        r = self._evaluate(self._physics, centroid, normal, camera_to_part, focal_px, light_mm)
        return r.admissible, r.combined


def planner_physics(**settings: Any) -> PhysicsRule:
    """The physics admissibility rule for ``cell plan --admissibility physics``."""
    return PhysicsRule(**settings)


class ScreenRule(PhysicsRule):
    """The physics rule under a pattern screen seen in reflection (sim/admissibility_screen.py):
    ``mount`` is the screen's pose in the camera frame (a screen on the tool) or, with
    ``fixed``, in the part frame [mm]; ``screen_mm`` its active area. Candidates are rated
    under the screen's full exposure set (every pattern shift at every bracket); after the plan
    has chosen its poses, :meth:`choose_exposures` gives each pose the cheapest subset that
    keeps the faces it is credited with (cell.planning.exposures)."""

    def __init__(
        self,
        *,
        mount: Any,
        fixed: bool,
        screen_mm: tuple[float, float],
        pitch_mm: float | None = None,
        standoff_mm: float | None = None,
        **settings: Any,
    ) -> None:
        super().__init__(**settings)
        import numpy as np

        from sim import admissibility_screen

        self._np = np
        self._screen_mod = admissibility_screen
        self._mount = np.asarray(mount, float)
        self._fixed = fixed
        self._size = (float(screen_mm[0]), float(screen_mm[1]))
        self._pitch = pitch_mm
        from cell.geometry.layout import DEFAULT_LAYOUT
        from cell.planning.rig import planner_pose_fn

        # the screen where the camera looks straight down on the part at the plan's working
        # distance (the pattern's regions are sized in angle seen from the part)
        distance = standoff_mm if standoff_mm is not None else DEFAULT_LAYOUT.standoff_m * 1e3
        cam0 = planner_pose_fn()(0.0, 0.0, distance)
        probe = self._screen(self.screen_pose(cam0))
        self.probe = probe
        # the pattern's region on the screen's face [mm] (what a recipe's rog_mm states)
        self.region_mm: float | None = (
            float(probe.region(self._physics.material.m)) if probe.pattern != "fringes" else None
        )
        self.exposures = probe.exposures
        self.full = self._full_set(probe)
        pattern = (
            f"{probe.pattern} regions of {self.region_mm:.1f} mm"
            if self.region_mm is not None
            else f"fringes of {probe.period:g} mm x {probe.phases} phases x 2 axes"
        )
        self.label = self.label.replace("physics:", "physics (screen in reflection):")
        self.label = self.label.split(" at ")[0] + (
            f", {pattern}, {self.full.label()}, chosen per pose"
        )

    def _screen(self, pose: Any, option: Any = None) -> Any:
        """The screen at ``pose``; under ``option`` (an ExposureSet) only its shifts and
        brackets."""
        kw: dict[str, Any] = {}
        if self._pitch is not None:
            kw["pitch_mm"] = self._pitch  # regions and shifts on whole pixels, as the twin draws
        if option is not None:
            kw["brackets"] = tuple(option.brackets)
            kw["shifts"] = tuple(tuple(s) for s in option.shifts)
        return self._screen_mod.Screen(pose, self._size, **kw)

    def _full_set(self, probe: Any) -> Any:
        from cell.planning.exposures import ExposureSet

        first = self._screen_mod.exposure_plan(self._physics, probe)[0]
        base_us = float(first.exposure_us) / float(first.bracket)  # the physics's x1 exposure
        if probe.pattern != "fringes":
            shifts = tuple((float(a), float(b)) for a, b in probe.shifts)
            per_shift = 1
        else:  # sinusoidal fringes: one "shift" is 2 axes x phases images
            shifts, per_shift = ((0.0, 0.0),), 2 * int(probe.phases)
        brackets = tuple(float(b) for b in probe.brackets)
        return ExposureSet(shifts, brackets, base_us, per_shift)

    def screen_pose(self, cam: Any) -> Any:
        """The screen's frame (sim.admissibility_screen.Screen's) in the part frame for the
        camera at ``cam``: the mount (camera frame on the tool, part frame when fixed) turned
        as the camera twin turns it (screen_pose; the image reads the right way from the
        part). Before, the mount itself was taken: every pose rated under the pattern turned
        by 180 deg (tests/test_screen_rule_pose.py)."""
        return self._screen_mod.screen_pose(self._mount if self._fixed else cam @ self._mount)

    def __call__(
        self, centroid: Any, normal: Any, camera_to_part: Any, focal_px: float, light_mm: Any
    ) -> tuple[Any, Any]:
        np = self._np
        adm = np.zeros(len(centroid), bool)
        comb = np.zeros(len(centroid))
        keys = np.round(camera_to_part.reshape(len(camera_to_part), -1), 6)
        _, group = np.unique(keys, axis=0, return_inverse=True)
        for g in range(int(group.max()) + 1 if len(group) else 0):
            i = np.flatnonzero(group.reshape(-1) == g)
            cam = camera_to_part[i[0]]
            screen = self._screen(self.screen_pose(cam))
            r = self._screen_mod.evaluate(
                self._physics, screen, centroid[i], normal[i], camera_to_part[i], focal_px
            )
            adm[i], comb[i] = r.admissible, r.combined
        return adm, comb

    def choose_exposures(
        self, centroid: Any, normal: Any, camera_to_part: Any, focal_px: float, keep: Any
    ) -> tuple[Any, Any]:
        """(the cheapest ExposureSet keeping the faces ``keep`` marks, the admissible mask of
        the given faces under it) for one pose (``camera_to_part`` 4 x 4)."""
        np = self._np
        from cell.planning.exposures import cheapest

        cam = np.asarray(camera_to_part, float)
        cams = np.broadcast_to(cam, (len(centroid), 4, 4))

        def admissible(option: Any, mask: Any) -> Any:
            i = np.flatnonzero(mask)
            if not len(i):
                return np.zeros(0, bool)
            screen = self._screen(self.screen_pose(cam), option)
            r = self._screen_mod.evaluate(
                self._physics, screen, centroid[i], normal[i],
                np.ascontiguousarray(cams[i]), focal_px,
            )  # fmt: skip
            return r.admissible

        return cheapest(self.full, admissible, keep)

    def exposure_plan(self, camera_to_part: Any, option: Any) -> list[dict[str, Any]]:
        """What a recipe writes for a pose under ``option``: each exposure's pattern shift and
        exposure time (sim.admissibility_screen.exposure_plan)."""
        screen = self._screen(self.screen_pose(self._np.asarray(camera_to_part, float)), option)
        return [
            {"pattern_shift": [float(e.shift[0]), float(e.shift[1])],
             "exposure_us": float(e.exposure_us), "bracket": float(e.bracket)}
            for e in self._screen_mod.exposure_plan(self._physics, screen)
        ]  # fmt: skip


def planner_screen_physics(**settings: Any) -> ScreenRule:
    """The physics rule for a layout with a pattern screen (``cell design``)."""
    return ScreenRule(**settings)
