"""The order of the captures that minimises the robot's travel time.

The tour starts at a home viewpoint (by default straight above the part, yaw = pitch = 0), visits
every capture once and returns home, ready for the next part. Up to 12 captures the order is
exact (Held-Karp dynamic programming); above that, the best of nearest-neighbour tours from
every first capture, each improved by 2-opt and Or-opt (moving a run of one to three captures
elsewhere, either way round) until neither finds a shorter tour. The cost matrix need not be
symmetric (a move that collides one way round is charged both ways by the caller).

Travel time between two viewpoints comes from a function passed in: the robot twin's motion
timing (moveJ between the inverse-kinematics solutions the twin would pick) when the composition
root provides it, else :func:`angular_proxy`: the rotation between the two camera orientations,
covered with a trapezoid profile at moveJ's default speed and acceleration (1.05 rad/s,
1.4 rad/s^2), on the grounds that turning the camera by an angle about the part centre turns the
wrist and base joints by about that angle (a joint-free proxy, reported as such).

Where the robot's straight joint path between two viewpoints collides, :class:`ViaRouter` routes
the move through one or two other reachable viewpoints whose legs are each collision-free (the
fastest such route; moveJ stops at each via point, so the route's time is the sum of its legs),
and charges a fixed penalty only where no such route exists.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from cell.planning.visibility import PoseFn

TravelFn = Callable[[tuple[float, float], tuple[float, float]], float]
"""((yaw_deg, pitch_deg), (yaw_deg, pitch_deg)) -> seconds."""

PROXY_SPEED_RAD_S = 1.05
PROXY_ACCEL_RAD_S2 = 1.4
EXACT_UP_TO = 12


def trapezoid_s(dist: float, v: float, a: float) -> float:
    if dist <= 0:
        return 0.0
    if dist <= v * v / a:
        return 2.0 * math.sqrt(dist / a)
    return dist / v + v / a


def angular_proxy(
    pose_fn: PoseFn,
    standoff_mm: float,
    speed_rad_s: float = PROXY_SPEED_RAD_S,
    accel_rad_s2: float = PROXY_ACCEL_RAD_S2,
) -> TravelFn:
    """Travel time from the rotation between the two camera orientations (the geodesic angle
    of R_a^T R_b), covered at moveJ's default speed and acceleration (or those given)."""

    def travel(a: tuple[float, float], b: tuple[float, float]) -> float:
        ra = np.asarray(pose_fn(a[0], a[1], standoff_mm))[:3, :3]
        rb = np.asarray(pose_fn(b[0], b[1], standoff_mm))[:3, :3]
        cos = float(np.clip((np.trace(ra.T @ rb) - 1.0) / 2.0, -1.0, 1.0))
        return trapezoid_s(math.acos(cos), speed_rad_s, accel_rad_s2)

    return travel


View = tuple[float, float]
"""(yaw_deg, pitch_deg)."""


@dataclass(frozen=True)
class Route:
    """How the robot goes from one viewpoint to the next: through ``via`` (viewpoints, in order;
    empty for the straight move) in ``seconds`` (the sum of its legs' moveJ times); ``free``:
    every leg collision-free (False only where no route of at most two via points is);
    ``joints``: the arm configuration the planner timed at each via point."""

    via: tuple[View, ...]
    seconds: float
    free: bool
    joints: tuple[Any, ...] = ()

    def reversed(self) -> Route:
        return Route(self.via[::-1], self.seconds, self.free, self.joints[::-1])


class ViaRouter:
    """A :data:`TravelFn` over a robot's reachability map (``joints``: viewpoint -> the joint
    configuration a capture there takes) whose straight moves may collide: :meth:`route` gives
    the fastest collision-free route of at most ``max_via`` via points, and a call its seconds,
    plus ``colliding_s`` where no route is free (the straight move's time then, so the
    ordering still sees how far it is). A via point is a viewpoint of the map in its map
    configuration or in one of ``alternatives`` (viewpoint -> other collision-free
    configurations): the map holds one configuration a viewpoint, and two viewpoints in
    different arm configurations may have no free straight path between them through any
    number of map configurations, only through a change of configuration on the way.
    ``leg_free(qa, qb)`` checks one straight joint path, ``leg_s(qa, qb)`` times it; both
    symmetric, so a route back is the route there reversed."""

    def __init__(
        self,
        joints: Mapping[View, Any],
        leg_free: Callable[[Any, Any], bool],
        leg_s: Callable[[Any, Any], float],
        colliding_s: float,
        max_via: int = 2,
        alternatives: Mapping[View, Sequence[Any]] | None = None,
    ) -> None:
        self.joints = {(float(v[0]), float(v[1])): q for v, q in joints.items() if q is not None}
        # nodes: every map configuration (index = its place in self.joints), then alternatives
        self._nodes: list[tuple[View, Any]] = list(self.joints.items())
        self._index = {v: i for i, (v, _q) in enumerate(self._nodes)}
        for v, qs in (alternatives or {}).items():
            key = (float(v[0]), float(v[1]))
            if key in self.joints:
                self._nodes += [(key, q) for q in qs if tuple(q) != tuple(self.joints[key])]
        self._free_fn, self._time_fn = leg_free, leg_s
        self.colliding_s = colliding_s
        self.max_via = max_via
        self._free: dict[tuple[int, int], bool] = {}
        self._time: dict[tuple[int, int], float] = {}
        self._routes: dict[tuple[int, int], Route] = {}
        self.legs_checked = 0

    def leg_free(self, i: int, j: int) -> bool:
        k = (i, j) if i <= j else (j, i)
        if k not in self._free:
            self._free[k] = bool(self._free_fn(self._nodes[i][1], self._nodes[j][1]))
            self.legs_checked += 1
        return self._free[k]

    def leg_s(self, i: int, j: int) -> float:
        k = (i, j) if i <= j else (j, i)
        if k not in self._time:
            self._time[k] = float(self._time_fn(self._nodes[i][1], self._nodes[j][1]))
        return self._time[k]

    def _node(self, v: View) -> int:
        key = (float(v[0]), float(v[1]))
        if key not in self._index:
            raise ValueError(f"no joint configuration for viewpoint {v}")
        return self._index[key]

    def route(self, a: View, b: View) -> Route:
        i, j = self._node(a), self._node(b)
        k = (i, j) if i <= j else (j, i)
        if k not in self._routes:
            self._routes[k] = self._search(*k)
        r = self._routes[k]
        return r if (i, j) == k else r.reversed()

    def __call__(self, a: View, b: View) -> float:
        r = self.route(a, b)
        return r.seconds + (0.0 if r.free else self.colliding_s)

    def _route(self, t: float, nodes: Sequence[int]) -> Route:
        return Route(
            tuple(self._nodes[n][0] for n in nodes),
            t,
            True,
            tuple(self._nodes[n][1] for n in nodes),
        )

    def _search(self, a: int, b: int) -> Route:
        if a == b or self.leg_free(a, b):
            return Route((), self.leg_s(a, b), True)
        others = [n for n in range(len(self._nodes)) if n not in (a, b)]
        # one via point: candidates by their route's time, the first whose legs are both free
        # is the fastest (the time is exact, not a bound)
        if self.max_via >= 1:
            for t, n in sorted((self.leg_s(a, n) + self.leg_s(n, b), n) for n in others):
                if self.leg_free(a, n) and self.leg_free(n, b):
                    return self._route(t, (n,))
        if self.max_via >= 2:
            from_a = [n for n in others if self.leg_free(a, n)]
            to_b = [n for n in others if self.leg_free(n, b)]
            pairs = sorted(
                (self.leg_s(a, u) + self.leg_s(u, w) + self.leg_s(w, b), u, w)
                for u in from_a
                for w in to_b
                if u != w
            )
            for t, u, w in pairs:
                if self.leg_free(u, w):
                    return self._route(t, (u, w))
        return Route((), self.leg_s(a, b), False)


def tour_routes(
    views: Sequence[View], travel: TravelFn, home: View = (0.0, 0.0)
) -> list[Route] | None:
    """The route of each move of the tour home -> ``views`` (in capture order) -> home, or None
    where ``travel`` is not a :class:`ViaRouter` (the angular proxy: straight moves)."""
    route = getattr(travel, "route", None)
    if route is None:
        return None
    pts = [home, *views, home]
    return [route(pts[k], pts[k + 1]) for k in range(len(pts) - 1)]


def tour_time_s(order: Sequence[int], cost: np.ndarray) -> float:
    """Home (index 0 of ``cost``) -> captures in ``order`` (1-based in cost) -> home."""
    path = [0, *[i + 1 for i in order], 0]
    return float(sum(cost[path[k], path[k + 1]] for k in range(len(path) - 1)))


def order_captures(
    views: Sequence[tuple[float, float]],
    travel: TravelFn,
    home: tuple[float, float] = (0.0, 0.0),
) -> tuple[list[int], float, np.ndarray]:
    """(order as indices into ``views``, tour seconds, the cost matrix with home at index 0)."""
    pts = [home, *views]
    n = len(pts)
    cost = np.zeros((n, n))
    for i, j in itertools.permutations(range(n), 2):
        cost[i, j] = travel(pts[i], pts[j])
    m = len(views)
    if m == 0:
        return [], 0.0, cost
    order = _held_karp(cost) if m <= EXACT_UP_TO else _heuristic(cost)
    return order, tour_time_s(order, cost), cost


def _heuristic(cost: np.ndarray) -> list[int]:
    best: list[int] | None = None
    for first in range(cost.shape[0] - 1):
        order = _nearest(cost, first)
        while True:
            before = tour_time_s(order, cost)
            order = _or_opt(cost, _two_opt(cost, order))
            if tour_time_s(order, cost) >= before - 1e-12:
                break
        if best is None or tour_time_s(order, cost) < tour_time_s(best, cost) - 1e-12:
            best = order
    assert best is not None
    return best


def _or_opt(cost: np.ndarray, order: list[int]) -> list[int]:
    """Move a run of 1-3 captures to another place in the tour (either way round) while that
    shortens it."""
    best, improved = list(order), True
    while improved:
        improved = False
        t_best = tour_time_s(best, cost)
        for length in (1, 2, 3):
            for i in range(len(best) - length + 1):
                seg, rest = best[i : i + length], best[:i] + best[i + length :]
                for j in range(len(rest) + 1):
                    if j == i:
                        continue
                    for s in (seg, seg[::-1]):
                        cand = rest[:j] + s + rest[j:]
                        t = tour_time_s(cand, cost)
                        if t < t_best - 1e-12:
                            best, t_best, improved = cand, t, True
        # restart the scan from the improved tour
    return best


def _held_karp(cost: np.ndarray) -> list[int]:
    m = cost.shape[0] - 1
    full = (1 << m) - 1
    inf = math.inf
    best = np.full((1 << m, m), inf)
    parent = np.full((1 << m, m), -1, np.int64)
    for j in range(m):
        best[1 << j, j] = cost[0, j + 1]
    for mask in range(1, full + 1):
        for j in range(m):
            if not (mask >> j) & 1 or best[mask, j] == inf:
                continue
            for k in range(m):
                if (mask >> k) & 1:
                    continue
                nm = mask | (1 << k)
                c = best[mask, j] + cost[j + 1, k + 1]
                if c < best[nm, k] - 1e-12:
                    best[nm, k], parent[nm, k] = c, j
    ends = best[full] + cost[1:, 0]
    j = int(np.argmin(ends))
    order, mask = [], full
    while j >= 0:
        order.append(j)
        pj = int(parent[mask, j])
        mask &= ~(1 << j)
        j = pj
    return order[::-1]


def _nearest(cost: np.ndarray, first: int | None = None) -> list[int]:
    left = set(range(cost.shape[0] - 1))
    order, here = [], 0
    if first is not None:
        order.append(first)
        left.remove(first)
        here = first + 1
    while left:
        nxt = min(left, key=lambda k: (cost[here, k + 1], k))
        order.append(nxt)
        left.remove(nxt)
        here = nxt + 1
    return order


def _two_opt(cost: np.ndarray, order: list[int]) -> list[int]:
    best, improved = list(order), True
    while improved:
        improved = False
        for i in range(len(best) - 1):
            for j in range(i + 1, len(best)):
                cand = best[:i] + best[i : j + 1][::-1] + best[j + 1 :]
                if tour_time_s(cand, cost) < tour_time_s(best, cost) - 1e-12:
                    best, improved = cand, True
    return best
