"""The planner's travel cost knows which moves collide: the reachability map checked moveJ paths
only between grid neighbours, and a tour may join any two captures. The emblem's v2 captures
(-30, 10) -> (-70, 50) in that order drove the forearm into the tool (protective stop). Since via points (tests/test_planning_via_routes.py) such a move is routed
round through a via viewpoint and costs that route's time; the penalty is left only for a move
with no collision-free route."""

from cell.compose import COLLIDING_MOVE_S, planner_robot


def test_a_colliding_move_goes_through_a_via_point_and_a_free_one_costs_its_time():
    reach, travel = planner_robot(10.0, 80.0, 300.0)  # cell plan's defaults
    assert reach([(-30.0, 10.0), (-70.0, 50.0)], 300.0) == [True, True]
    assert travel.route((-30.0, 10.0), (-70.0, 50.0)).via  # the straight path collides
    assert travel((-30.0, 10.0), (-70.0, 50.0)) < COLLIDING_MOVE_S
    assert travel((-70.0, 50.0), (-30.0, 10.0)) < COLLIDING_MOVE_S
    assert travel.route((0.0, 0.0), (10.0, 0.0)).via == ()
    assert 0.0 < travel((0.0, 0.0), (10.0, 0.0)) < 10.0
