"""What a viewpoint inspects, on simple meshes with known answers; success-map interpolation."""

from __future__ import annotations

import gzip
import math

import numpy as np
import pytest
import trimesh
from planning_fixtures import ANGLES, SCALES, fixture_map, pose_above, write_fixture_csv

from cell.planning.admissible import SuccessMap, pick_map, read_study_rows, success_maps
from cell.planning.parts import Part, inspectable_mask
from cell.planning.visibility import Rig, Viewpoint, evaluate, roi_for


def _plate_and_wall() -> Part:
    """A 10 mm plate (200 faces) at z = 0 and a 20 mm high wall beside it at x = 6..7."""
    plate = trimesh.creation.box(extents=(10.0, 10.0, 0.01))
    plate = plate.subdivide().subdivide()
    plate.apply_translation((0, 0, -0.005))
    wall = trimesh.creation.box(extents=(1.0, 12.0, 20.0))
    wall.apply_translation((6.5, 0.0, 10.0))
    mesh = trimesh.util.concatenate([plate, wall])
    return Part("plate-wall", mesh, inspectable_mask(mesh), "test")


def _top_faces(part: Part) -> np.ndarray:
    c = part.mesh.triangles_center
    return (part.mesh.face_normals[:, 2] > 0.99) & (np.abs(c[:, 2]) < 0.01)


def _all_admissible() -> SuccessMap:
    rate = np.ones((len(SCALES), len(ANGLES), len(ANGLES)))
    m = fixture_map()
    return SuccessMap(
        "metal", "x", 0.1, 2, ("crater",), "mean", m.scales, m.view_deg, m.light_deg, rate
    )


def _view(yaw: float, pitch: float, standoff: float = 300.0) -> Viewpoint:
    return Viewpoint(yaw, pitch, pose_above(yaw, pitch, standoff))


def test_occlusion_by_the_part_itself():
    part = _plate_and_wall()
    top = _top_faces(part)
    # pitch +60 puts the camera on the +x side: the wall hides the whole plate; -60: nothing hides
    vis = evaluate(part, [_view(0, 60), _view(0, -60), _view(0, 0)], Rig(), _all_admissible(), 0.8)
    assert vis.front[0, top].all()
    assert not vis.visible[0, top].any()
    assert vis.visible[1, top].all()
    assert vis.visible[2, top].all()


def test_angles_scale_and_lighting_follow_the_geometry():
    part = _plate_and_wall()
    top = _top_faces(part)
    rig = Rig(projector_offset_mm=(50.0, 0.0, 0.0))
    vis = evaluate(part, [_view(0, 0), _view(30, 0)], rig, _all_admissible(), 0.8)
    centre = np.argmin(np.linalg.norm(part.mesh.triangles_center[:, :2], axis=1) + ~top * 1e9)
    assert vis.view_deg[0, centre] == pytest.approx(0.0, abs=0.3)
    assert vis.light_deg[0, centre] == pytest.approx(math.degrees(math.atan(50 / 300)), abs=0.3)
    assert vis.view_deg[1, centre] == pytest.approx(30.0, abs=0.3)
    assert vis.scale_px_per_mm[0, centre] == pytest.approx(15.0, rel=1e-3)
    # the projector on the camera's +x (the part's +x from straight above) is behind the wall
    assert not vis.lit[0, top].all()
    assert vis.lit[0, top].any()


def test_field_of_view_and_admissibility_gate_inspection():
    part = _plate_and_wall()
    top = _top_faces(part)
    small = Rig(sensor_px=(128, 128))  # 8.5 mm at 15 px/mm: only the plate's centre fits
    vis = evaluate(part, [_view(0, -20)], small, _all_admissible(), 0.8)
    assert 0 < vis.in_fov[0, top].sum() < top.sum()
    assert not (vis.inspected[0] & ~vis.in_fov[0]).any()
    # the fixture map refuses view angles above 40 deg
    vis = evaluate(part, [_view(0, -50)], Rig(), fixture_map(), 0.8)
    assert vis.visible[0, top].all()
    assert not vis.inspected[0, top].any()


def test_roi_holds_the_faces_and_is_aligned():
    part = _plate_and_wall()
    top = np.flatnonzero(_top_faces(part))
    rig = Rig()
    x, y, w, h = roi_for(rig, _view(0, 0), part, top)
    assert (x % 8, y % 8, w % 8, h % 8) == (0, 0, 0, 0)
    assert w >= 150 and h >= 150  # 10 mm at 15 px/mm
    assert x + w <= rig.sensor_px[0] and y + h <= rig.sensor_px[1]


def test_success_map_interpolation_and_missing_cells():
    m = fixture_map()
    assert m.success(15.0, 40.0, 60.0) == pytest.approx(0.95)
    assert m.success(15.0, 45.0, 0.0) == pytest.approx((0.95 + 0.3) / 2)
    assert m.success(100.0, 0.0, 0.0) == pytest.approx(0.95)  # clamped, not extrapolated
    rate = m.rate.copy()
    rate[-1, 0, 0] = np.nan
    holes = SuccessMap(
        m.material, m.pattern, 0.1, 120, m.defects, "mean", m.scales, m.view_deg, m.light_deg, rate
    )
    assert np.isnan(holes.success(15.0, 5.0, 0.0))
    assert not holes.admissible(15.0, 5.0, 0.0, 0.8)
    assert holes.admissible(15.0, 10.0, 5.0, 0.8)  # the hole has zero weight here


def test_maps_from_csv_pick_and_aggregate(tmp_path):
    rows = read_study_rows(write_fixture_csv(tmp_path / "s.csv"))
    maps = success_maps(rows, "metal", "interlaced-xy")
    assert [(m.rog_mm, m.levels) for m in maps] == [(0.1, 120)]
    assert maps[0].defects == ("colour", "crack", "crater")
    assert pick_map(maps, 0.8).rate.shape == (5, 10, 10)
    with pytest.raises(ValueError, match="no region size"):
        pick_map(maps, 0.8, rog_mm=0.3)
    assert success_maps(rows, "dielectric", "interlaced-xy") == []
    packed = tmp_path / "s.csv.gz"
    packed.write_bytes(gzip.compress((tmp_path / "s.csv").read_bytes()))
    assert read_study_rows(packed) == rows
