"""The planner's travel cost knows which moves collide: the reachability map checked moveJ paths
only between grid neighbours, and a tour may join any two captures. The emblem's v2 captures
(-30, 10) -> (-70, 50) in that order drove the forearm into the tool (protective stop)."""

from cell.compose import COLLIDING_MOVE_S, planner_robot


def test_a_colliding_move_costs_more_than_any_tour_and_a_free_one_its_time():
    reach, travel = planner_robot(10.0, 80.0, 300.0)  # cell plan's defaults
    assert reach([(-30.0, 10.0), (-70.0, 50.0)], 300.0) == [True, True]
    assert travel((-30.0, 10.0), (-70.0, 50.0)) >= COLLIDING_MOVE_S
    assert travel((-70.0, 50.0), (-30.0, 10.0)) >= COLLIDING_MOVE_S
    assert 0.0 < travel((0.0, 0.0), (10.0, 0.0)) < 10.0
