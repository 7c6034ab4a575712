"""The capture-pose convention (Figure 16b) and the reachability map."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from cell.geometry import kinematics as kin
from cell.geometry.layout import DEFAULT_LAYOUT
from cell.geometry.viewpoints import capture_pose, viewing_angle_deg

CENTRE = np.asarray(DEFAULT_LAYOUT.part_centre_base_m)


def _camera(pose: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    t = kin.pose_to_matrix(pose)
    return t[:3, 3], t[:3, 2]


@pytest.mark.parametrize("yaw", [-80, -30, 0, 45, 80])
@pytest.mark.parametrize("pitch", [-80, 0, 20, 80])
def test_camera_looks_at_the_centre_from_the_standoff(yaw: float, pitch: float) -> None:
    pos, axis = _camera(capture_pose(yaw, pitch, 250.0))
    assert np.linalg.norm(pos - CENTRE) == pytest.approx(0.25)
    assert np.allclose(pos + axis * 0.25, CENTRE, atol=1e-9)
    assert np.degrees(np.arccos(-axis[2])) == pytest.approx(viewing_angle_deg(yaw, pitch))


def test_signs_of_yaw_and_pitch() -> None:
    above, _ = _camera(capture_pose(0, 0))
    assert np.allclose(above, CENTRE + np.array([0.0, 0.0, DEFAULT_LAYOUT.standoff_m]))
    yawed, _ = _camera(capture_pose(30, 0))  # about +X: the camera moves towards -y
    assert yawed[1] < CENTRE[1] and yawed[0] == pytest.approx(CENTRE[0])
    pitched, _ = _camera(capture_pose(0, 30))  # about +Y: the camera moves towards +x
    assert pitched[0] > CENTRE[0] and pitched[1] == pytest.approx(CENTRE[1])


def test_viewpoint_geometry_does_not_need_mujoco() -> None:
    import subprocess
    import sys

    code = "import sys, cell.geometry.viewpoints; sys.exit('mujoco' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


def test_reach_command_writes_png_and_table(tmp_path: Path) -> None:
    from cell.cli import main

    assert main(["robot", "reach", "--out", str(tmp_path), "--step", "40"]) == 0
    rows = list(csv.DictReader((tmp_path / "reach.csv").read_text().splitlines()))
    assert len(rows) == 25 and (tmp_path / "reach.png").stat().st_size > 1000
    centre = next(r for r in rows if r["yaw_deg"] == "0" and r["pitch_deg"] == "0")
    assert centre["reachable"] == "1"
    q = [float(centre[f"q{k}_rad"]) for k in range(6)]
    assert np.allclose(kin.fk_pose(q, DEFAULT_LAYOUT.tcp_offset), capture_pose(0, 0), atol=1e-4)
    assert any(r["time_to_next_yaw_s"] for r in rows)
