"""Capture order: exact below 13 captures, 2-opt above, proxy travel times."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from planning_fixtures import pose_above

from cell.planning.ordering import angular_proxy, order_captures, tour_time_s, trapezoid_s


def _euclid(a, b):
    return float(np.hypot(a[0] - b[0], a[1] - b[1]))


def test_exact_order_matches_brute_force():
    rng = np.random.default_rng(1)
    views = [tuple(v) for v in rng.uniform(-80, 80, (7, 2))]
    order, t, cost = order_captures(views, _euclid)
    best = min(tour_time_s(list(p), cost) for p in itertools.permutations(range(7)))
    assert sorted(order) == list(range(7))
    assert t == pytest.approx(best)


def test_large_tours_use_two_opt_and_visit_everything_once():
    views = [(float(y), float(p)) for y in (-60, -20, 20, 60) for p in (-60, 0, 60, 80)]
    order, t, cost = order_captures(views, _euclid)
    assert sorted(order) == list(range(16))
    assert t <= tour_time_s(list(range(16)), cost) + 1e-9


def test_proxy_is_a_moveJ_like_trapezoid_of_the_camera_rotation():
    travel = angular_proxy(pose_above, 300.0)
    assert travel((10, 20), (10, 20)) == pytest.approx(0.0, abs=1e-6)
    assert travel((0, 0), (0, 30)) == pytest.approx(trapezoid_s(np.radians(30), 1.05, 1.4))
    assert travel((0, 0), (0, 60)) > travel((0, 0), (0, 30))
    assert travel((0, 0), (40, 0)) == pytest.approx(travel((40, 0), (0, 0)))


def test_empty_plan():
    assert order_captures([], _euclid)[:2] == ([], 0.0)
