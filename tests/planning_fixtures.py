"""Shared helpers of the planning tests: a synthetic success map and a simple viewpoint formula.

The success map is a made-up FIXTURE for tests only (never a study result): the rate is high
inside a view/light window and low outside it.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from cell.planning.admissible import SuccessMap

SCALES = (1.0, 2.0, 5.0, 10.0, 15.0)
ANGLES = tuple(float(a) for a in range(0, 91, 10))


def fixture_rate(scale: float, view: float, light: float) -> float:
    if scale < 5:
        return 0.2
    return 0.95 if view <= 40 and light <= 60 else 0.3


def fixture_map() -> SuccessMap:
    rate = np.array([[[fixture_rate(s, v, li) for li in ANGLES] for v in ANGLES] for s in SCALES])
    return SuccessMap(
        "metal", "interlaced-xy", 0.1, 120, ("crater",), "mean",
        np.array(SCALES), np.array(ANGLES), np.array(ANGLES), rate,
    )  # fmt: skip


def write_fixture_csv(
    path: Path, patterns: tuple[str, ...] = ("interlaced-xy", "reference")
) -> Path:
    cols = ["material", "pattern", "rog_mm", "levels", "px_per_mm", "view_deg", "light_deg"]
    cols += ["defect", "success_rate"]
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for pattern in patterns:
            rog, levels = (0.1, 120) if pattern != "reference" else (12.0, 1)
            for s in SCALES:
                for v in ANGLES:
                    for li in ANGLES:
                        for d in ("crater", "crack", "colour"):
                            r = fixture_rate(s, v, li)
                            if pattern == "reference":
                                r = 0.9 if v <= 20 and li <= 30 and s >= 5 else 0.1
                            w.writerow(["metal", pattern, rog, levels, s, v, li, d, r])
    return path


def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def pose_above(yaw_deg: float, pitch_deg: float, standoff_mm: float) -> np.ndarray:
    """A camera above the origin looking down (x right, y down = -y of the part), turned about
    the part's x by yaw, then about y by pitch. A test stand-in for the robot twin's formula."""
    r = _rot_y(math.radians(pitch_deg)) @ _rot_x(math.radians(yaw_deg))
    t = np.eye(4)
    t[:3, :3] = r @ np.diag([1.0, -1.0, -1.0])
    t[:3, 3] = r @ np.array([0.0, 0.0, standoff_mm])
    return t
