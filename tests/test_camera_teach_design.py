"""The designed teach: placements spread over the tolerance box, and the twin takes them."""

import numpy as np

from sim.camera.twin_wiring import placement_at, placement_pose, tolerance_design


def test_tolerance_design_spreads_over_the_box_and_is_deterministic():
    d = tolerance_design(40, 0.05, 0.05)
    assert d.shape == (40, 3)
    assert np.array_equal(d, tolerance_design(40, 0.05, 0.05))
    limit = 2.5 * 0.05
    assert np.all(np.abs(d) <= limit + 1e-12)
    # covers the box: every octant of (dx, dy, yaw) is taught, and reaches near the limits
    octants = {tuple(row >= 0) for row in d}
    assert len(octants) == 8
    assert np.all(np.abs(d).max(axis=0) > 0.8 * limit)


def test_placement_at_is_the_pose_placement_pose_draws():
    rng = np.random.default_rng(4)
    drawn = placement_pose(rng, 0.05, 0.05)
    rng = np.random.default_rng(4)
    dx, dy = rng.normal(0.0, 0.05, 2)
    yaw = rng.normal(0.0, 0.05)
    assert np.allclose(drawn, placement_at(float(dx), float(dy), float(yaw)))
    t = placement_at(0.1, -0.2, 90.0)
    assert np.allclose(t[:3, 3], [0.1, -0.2, 0.0])
    assert np.allclose(t[:2, :2], [[0.0, -1.0], [1.0, 0.0]])
