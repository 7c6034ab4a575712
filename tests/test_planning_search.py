"""Capture search: greedy, branch and bound within one of the MILP optimum, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from cell.planning import search


def _random_problem(seed: int, n_c: int = 16, n_f: int = 80, coverage: float = 0.999):
    rng = np.random.default_rng(seed)
    inspected = rng.random((n_c, n_f)) < rng.uniform(0.05, 0.3)
    areas = rng.uniform(0.2, 2.0, n_f)
    return search.build_problem(inspected, areas, np.ones(n_f, bool), coverage)


@pytest.mark.parametrize(("seed", "coverage"), [(s, c) for s in range(6) for c in (0.9, 0.999)])
def test_bnb_within_one_of_the_milp_optimum(seed, coverage):
    p = _random_problem(seed, coverage=coverage)
    opt = search.exact_optimum(p, time_limit_s=30)
    bnb = search.branch_and_bound(p, time_limit_s=30)
    gr = search.greedy(p)
    assert opt.optimal
    assert len(opt.captures) <= len(bnb.captures) <= len(opt.captures) + 1
    assert len(bnb.captures) <= len(gr.captures)
    for res in (bnb, gr):
        got = p.weights[p.covers[res.captures].any(axis=0)].sum()
        assert got >= p.target - 1e-6


def test_greedy_trap_is_escaped():
    # two halves cover everything; greedy first takes the big middle set and needs three
    inspected = np.zeros((3, 14), bool)
    inspected[0, :7] = True
    inspected[1, 7:] = True
    inspected[2, [0, 1, 2, 7, 8, 9, 10, 3]] = True
    areas = np.ones(14)
    areas[[0, 1, 2, 3, 7, 8, 9, 10]] = 2.0
    p = search.build_problem(inspected, areas, np.ones(14, bool), 1.0)
    assert len(search.greedy(p).captures) == 3
    assert sorted(search.branch_and_bound(p).captures) == [0, 1]
    assert sorted(search.exact_optimum(p).captures) == [0, 1]


def test_target_falls_back_to_the_reachable_area():
    inspected = np.zeros((2, 4), bool)
    inspected[0, 0] = inspected[1, 1] = True
    p = search.build_problem(inspected, np.ones(4), np.ones(4, bool), 0.999)
    assert p.total_area == 4 and p.reachable_area == 2 and p.target == 2
    assert sorted(search.branch_and_bound(p).captures) == [0, 1]
    assert list(p.face_element[2:]) == [-1, -1]


def test_faces_with_one_cover_signature_merge():
    inspected = np.array([[1, 1, 0, 0], [0, 0, 1, 1]], bool)
    p = search.build_problem(inspected, np.array([1.0, 2.0, 3.0, 4.0]), np.ones(4, bool))
    assert p.covers.shape == (2, 2)
    assert sorted(p.weights) == [3.0, 7.0]


def test_deterministic_and_limits_reported():
    p = _random_problem(3, n_c=40, n_f=400, coverage=0.9)
    a = search.branch_and_bound(p, node_limit=3)
    b = search.branch_and_bound(p, node_limit=3)
    assert a.captures == b.captures and a.nodes == b.nodes == 3
    assert not a.complete and not a.time_limit_hit
    small = _random_problem(3)
    assert search.branch_and_bound(small).complete


def test_children_per_node_are_capped():
    p = _random_problem(5)
    one = search.branch_and_bound(p, max_children=1)
    assert one.captures == search.greedy(p).captures  # one child a node: the greedy path
