"""The planner's lookup of a face's lighting angle when the study has same-side lighting."""

import numpy as np

from cell.planning.visibility import _signed_light


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def test_projector_beside_the_camera_is_looked_up_on_the_cameras_side():
    n = np.array([[0.0, 0.0, 1.0]] * 3)
    to_cam = _unit([[0.5, 0, 1], [0.5, 0, 1], [0.5, 0, 1]])
    to_proj = _unit([[0.6, 0.1, 1], [-0.5, 0, 1], [0.0, 0.7, 1]])
    la = np.array([31.0, 26.6, 35.0])
    got = _signed_light(n, to_cam, to_proj, la)
    # beside the camera: negative; opposite it (the study's geometry): positive; at right angles
    # to the plane of incidence: the opposite-side angle (not the same side)
    assert got.tolist() == [-31.0, 26.6, 35.0]
