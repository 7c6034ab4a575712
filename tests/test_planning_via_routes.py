"""Via points (issue 16, H2): a move whose straight joint path collides goes through one or two
reachable viewpoints whose legs are each free, the fastest such route, timed as the sum of its
legs; the penalty stays only where no route exists. The ordering then uses these costs."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from cell.compose import COLLIDING_MOVE_S, planner_robot
from cell.planning.ordering import Route, ViaRouter, order_captures, tour_routes


def _line_blocked(walls):
    """A leg is free unless the straight segment between its points crosses a wall segment."""

    def cross(p, q, a, b):
        def side(u, v, w):
            return np.sign((v[0] - u[0]) * (w[1] - u[1]) - (v[1] - u[1]) * (w[0] - u[0]))

        return side(p, q, a) != side(p, q, b) and side(a, b, p) != side(a, b, q)

    def free(qa, qb):
        return not any(cross(qa, qb, a, b) for a, b in walls)

    return free


def _dist(qa, qb):
    return float(np.hypot(qb[0] - qa[0], qb[1] - qa[1]))


def _grid(views):
    return {v: v for v in views}


def test_a_blocked_move_takes_the_fastest_free_via_point_and_its_legs_time():
    views = [(0.0, 0.0), (10.0, 0.0), (5.0, 3.0), (5.0, 8.0), (5.0, -6.0)]
    wall = [((5.0, -1.0), (5.0, 2.0))]  # between the first two, below (5, 3)
    router = ViaRouter(_grid(views), _line_blocked(wall), _dist, 1000.0)
    r = router.route((0.0, 0.0), (10.0, 0.0))
    assert r.free and r.via == ((5.0, 3.0),)
    assert r.seconds == pytest.approx(2 * np.hypot(5.0, 3.0))
    assert router((0.0, 0.0), (10.0, 0.0)) == pytest.approx(r.seconds)
    # the way back is the same route reversed
    assert router.route((10.0, 0.0), (0.0, 0.0)) == r.reversed()


def test_two_via_points_where_one_is_not_enough_and_the_penalty_only_without_a_route():
    # a wall between the two ends, tall enough that each diagonal to a point above the other
    # end crosses it: the way round is up one side, across, and down the other
    walls = [((5.0, -1.0), (5.0, 4.0))]
    views = [(0.0, 0.0), (10.0, 0.0), (0.0, 6.0), (10.0, 6.0)]
    router = ViaRouter(_grid(views), _line_blocked(walls), _dist, 1000.0)
    r = router.route((0.0, 0.0), (10.0, 0.0))
    assert r.free and r.via == ((0.0, 6.0), (10.0, 6.0))
    legs = [(0.0, 0.0), *r.via, (10.0, 0.0)]
    free = _line_blocked(walls)
    assert all(free(legs[k], legs[k + 1]) for k in range(len(legs) - 1))
    assert r.seconds == pytest.approx(sum(_dist(legs[k], legs[k + 1]) for k in range(3)))
    boxed = ViaRouter(_grid(views), lambda qa, qb: False, _dist, 1000.0)
    stuck = boxed.route((0.0, 0.0), (10.0, 0.0))
    assert not stuck.free and stuck.via == ()
    assert boxed((0.0, 0.0), (10.0, 0.0)) == pytest.approx(1000.0 + 10.0)


def test_a_via_point_may_change_the_arm_configuration_where_the_maps_own_is_cut_off():
    # viewpoint c's map configuration lies beyond the wall from a; its other configuration
    # (5, 4) reaches both ends
    joints = {(0.0, 0.0): (0.0, 0.0), (10.0, 0.0): (10.0, 0.0), (5.0, 3.0): (6.0, -3.0)}
    wall = [((5.0, -5.0), (5.0, 2.0))]
    plain = ViaRouter(joints, _line_blocked(wall), _dist, 1000.0)
    assert not plain.route((0.0, 0.0), (10.0, 0.0)).free
    router = ViaRouter(
        joints, _line_blocked(wall), _dist, 1000.0, alternatives={(5.0, 3.0): [(5.0, 4.0)]}
    )
    r = router.route((0.0, 0.0), (10.0, 0.0))
    assert r.free and r.via == ((5.0, 3.0),) and r.joints == ((5.0, 4.0),)
    assert r.seconds == pytest.approx(2 * np.hypot(5.0, 4.0))


def test_the_ordering_uses_the_via_costs_and_tour_routes_names_each_move():
    views = [(0.0, 0.0), (10.0, 0.0), (5.0, 3.0)]
    router = ViaRouter(_grid(views), _line_blocked([((5.0, -1.0), (5.0, 2.0))]), _dist, 1000.0)
    _order, tour, _cost = order_captures([(10.0, 0.0)], router)
    assert tour < 1000.0  # home -> (10, 0) -> home, each way through (5, 3)
    routes = tour_routes([(10.0, 0.0)], router)
    assert routes is not None and [r.via for r in routes] == [((5.0, 3.0),)] * 2
    assert tour == pytest.approx(sum(r.seconds for r in routes))
    assert tour_routes([(10.0, 0.0)], _dist) is None


def test_the_robot_twins_colliding_move_gets_a_via_route_free_leg_by_leg():
    """The emblem v2's protective stop, (-30, 10) -> (-70, 50): the planner now routes it."""
    from dataclasses import replace

    from cell.geometry.layout import DEFAULT_LAYOUT
    from sim.robot.collision import CollisionChecker
    from sim.robot.motion import movej_time_s

    reach, travel = planner_robot(10.0, 80.0, 300.0)  # cell plan's defaults
    a, b = (-30.0, 10.0), (-70.0, 50.0)
    r = travel.route(a, b)
    assert isinstance(r, Route) and r.free and 1 <= len(r.via) <= 2
    assert reach(list(r.via), 300.0) == [True] * len(r.via)
    assert len(r.joints) == len(r.via)  # the configuration timed at each via point
    qs = [travel.joints[a], *r.joints, travel.joints[b]]
    checker = CollisionChecker(replace(DEFAULT_LAYOUT, standoff_m=0.3, tool_extras=()))
    assert checker.first_collision(np.stack([qs[0], qs[-1]])) is not None  # straight: collides
    for qa, qb in itertools.pairwise(qs):
        assert checker.first_collision(np.stack([qa, qb])) is None
    legs = sum(movej_time_s(qa, qb) for qa, qb in itertools.pairwise(qs))
    assert r.seconds == pytest.approx(legs)
    assert travel(a, b) == pytest.approx(legs) and travel(a, b) < COLLIDING_MOVE_S
