"""The reachability map over (yaw, pitch): which viewpoints the arm reaches without collision,
with which joint configuration, and how long the moveJ between neighbouring viewpoints takes.

Configurations are chosen greedily along a serpentine over the grid (each the collision-free IK
solution closest to the previous viewpoint's), so neighbouring viewpoints keep the same arm
configuration where they can and the motion times are those of a scan that follows the grid.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cell.geometry import kinematics as kin
from cell.geometry.layout import DEFAULT_LAYOUT, HOME_Q, CellLayout
from cell.geometry.viewpoints import capture_pose, viewing_angle_deg
from sim.robot.collision import CollisionChecker
from sim.robot.motion import movej_time_s


@dataclass
class ReachPoint:
    yaw_deg: float
    pitch_deg: float
    solutions: int  # collision-free IK solutions (joint angles mod 2 pi)
    q: tuple[float, ...] | None
    time_to_next_yaw_s: float | None = None
    time_to_next_pitch_s: float | None = None


def reach_map(
    layout: CellLayout = DEFAULT_LAYOUT,
    step_deg: float = 10.0,
    limit_deg: float = 80.0,
    speed_rad_s: float = 1.05,
    accel_rad_s2: float = 1.4,
) -> list[ReachPoint]:
    checker = CollisionChecker(layout)
    angles = np.arange(-limit_deg, limit_deg + 1e-9, step_deg)
    tcp = layout.tcp_offset
    grid: dict[tuple[int, int], ReachPoint] = {}
    previous = np.asarray(HOME_Q)
    for i, pitch in enumerate(angles):
        order = range(len(angles)) if i % 2 == 0 else reversed(range(len(angles)))
        for j in order:
            yaw = angles[j]
            pose = capture_pose(float(yaw), float(pitch), layout=layout)
            sols = kin.ik(pose, tcp, q6_singular=float(previous[5]))
            free = [s for s in sols if not checker.in_collision(s)]
            distinct = {tuple(np.round(np.mod(s + np.pi, 2 * np.pi), 4)) for s in free}
            q = None
            if free:
                arr = np.asarray(free)
                best = arr[int(np.argmin(np.max(np.abs(arr - previous), axis=1)))]
                q = tuple(float(v) for v in best)
                previous = best
            grid[(i, j)] = ReachPoint(float(yaw), float(pitch), len(distinct), q)
    for (i, j), p in grid.items():
        for di, dj, attr in ((0, 1, "time_to_next_yaw_s"), (1, 0, "time_to_next_pitch_s")):
            other = grid.get((i + di, j + dj))
            if p.q is not None and other is not None and other.q is not None:
                path = np.stack([p.q, other.q])
                if checker.first_collision(path) is None:
                    setattr(p, attr, movej_time_s(p.q, other.q, speed_rad_s, accel_rad_s2))
    return [grid[k] for k in sorted(grid)]


def write_csv(points: list[ReachPoint], path: Path) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            ["yaw_deg", "pitch_deg", "view_angle_deg", "reachable", "solutions"]
            + [f"q{k}_rad" for k in range(6)]
            + ["time_to_next_yaw_s", "time_to_next_pitch_s"]
        )
        for p in points:
            qs = [f"{v:.5f}" for v in p.q] if p.q else [""] * 6
            times = [
                "" if t is None else f"{t:.3f}"
                for t in (p.time_to_next_yaw_s, p.time_to_next_pitch_s)
            ]
            w.writerow(
                [
                    f"{p.yaw_deg:g}",
                    f"{p.pitch_deg:g}",
                    f"{viewing_angle_deg(p.yaw_deg, p.pitch_deg):.1f}",
                    int(p.q is not None),
                    p.solutions,
                    *qs,
                    *times,
                ]
            )


def write_png(points: list[ReachPoint], path: Path, layout: CellLayout = DEFAULT_LAYOUT) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    yaws = sorted({p.yaw_deg for p in points})
    pitches = sorted({p.pitch_deg for p in points})
    sol = np.full((len(pitches), len(yaws)), np.nan)
    tnext = np.full_like(sol, np.nan)
    for p in points:
        r, c = pitches.index(p.pitch_deg), yaws.index(p.yaw_deg)
        if p.q is not None:
            sol[r, c] = p.solutions
            ts = [t for t in (p.time_to_next_yaw_s, p.time_to_next_pitch_s) if t is not None]
            tnext[r, c] = max(ts) if ts else np.nan
    ext = (yaws[0] - 5, yaws[-1] + 5, pitches[0] - 5, pitches[-1] + 5)
    fig, axes = plt.subplots(1, 2, figsize=(12, 5), constrained_layout=True)
    for ax, data, title, label in (
        (axes[0], sol, "reachable without collision", "collision-free IK solutions"),
        (
            axes[1],
            tnext,
            "moveJ to the next viewpoint (1.05 rad/s, 1.4 rad/s²)",
            "slowest neighbour [s]",
        ),
    ):
        im = ax.imshow(data, origin="lower", extent=ext, cmap="viridis", aspect="equal")
        ax.set_facecolor("0.85")
        ax.set_xlabel("yaw [deg] (about part X)")
        ax.set_ylabel("pitch [deg] (about part Y)")
        ax.set_title(title)
        fig.colorbar(im, ax=ax, label=label)
    fig.suptitle(
        f"UR5e reach: part centre {layout.part_centre_base_m} m, standoff {layout.standoff_m * 1000:.0f} mm"
        " (grey: unreachable)"
    )
    fig.savefig(path, dpi=110)
    plt.close(fig)
