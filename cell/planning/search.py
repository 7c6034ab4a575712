"""Choosing the captures: branch and bound as the paper describes it, a greedy baseline, and the
exact optimum on the same candidates (a MILP solved by HiGHS through scipy) to report the gap.

The problem is a weighted partial set cover: candidates cover faces, faces weigh their area, and
the fewest candidates must reach a target area. Faces that the same set of candidates covers
are merged into one element first (same answer, far smaller problem); faces no candidate covers
are unreachable and drop out.

Branch and bound (paper section 6): a depth-first search tree whose nodes hold the captures
chosen so far. Each node branches into at most ``max_children`` (5) children, ranked by new area
(ties to the lower candidate index), child k also excluding the candidates of children 1..k-1 so
no set is visited twice. A node is pruned when the captures
it holds plus a lower bound on those still needed (the fewest of the remaining gains, largest
first, that could reach the target) cannot beat the best plan found. The greedy plan is the
first incumbent. Where it fits in five children, a node branches on one uncovered element
instead: one child per candidate still able to cover it, plus one that leaves it uncovered if
the target allows that; such a node loses no completion (see :func:`_branching`). The search
stops at a node budget (deterministic) or at the time limit (a safety
net; a run cut by it says so, since its answer may then depend on the machine's speed).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy import sparse
from scipy.optimize import Bounds, LinearConstraint, milp

MAX_CHILDREN = 5
_TOL = 1e-9


@dataclass(frozen=True)
class CoverProblem:
    """``covers[c, e]``: candidate c covers element e of area ``weights[e]`` (mm^2)."""

    covers: np.ndarray  # (C, E) bool
    weights: np.ndarray  # (E,)
    target: float  # mm^2 to reach
    face_element: np.ndarray  # (F,) element of each face, -1 for unreachable or not inspected
    total_area: float  # inspectable area
    reachable_area: float

    @property
    def n_candidates(self) -> int:
        return self.covers.shape[0]


def build_problem(
    inspected: np.ndarray, areas: np.ndarray, inspectable: np.ndarray, coverage: float = 0.999
) -> CoverProblem:
    """Merge faces by the candidates that cover them. Target: ``coverage`` of the inspectable
    area, or all the reachable area when less can be reached."""
    cols = np.asarray(inspected, bool) & inspectable[None, :]
    reach = cols.any(axis=0)
    packed = np.packbits(cols[:, reach], axis=0).T  # one byte string per reachable face
    keys, inverse = np.unique(packed, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    weights = np.bincount(inverse, weights=areas[reach], minlength=len(keys))
    covers = np.unpackbits(keys.T, axis=0, count=cols.shape[0]).astype(bool)
    face_element = np.full(len(areas), -1, np.int64)
    face_element[np.flatnonzero(reach)] = inverse
    total = float(areas[inspectable].sum())
    reachable = float(weights.sum())
    target = min(coverage * total, reachable)
    return CoverProblem(covers, weights, target, face_element, total, reachable)


@dataclass
class SearchResult:
    captures: list[int]  # candidate indices, in the order chosen
    area: float
    nodes: int = 0
    complete: bool = True  # the tree was searched to the end (no budget or time cut)
    time_limit_hit: bool = False
    seconds: float = 0.0
    notes: dict[str, object] = field(default_factory=dict)


def greedy(p: CoverProblem) -> SearchResult:
    """The candidate with the most new area each time (ties to the lower index)."""
    t0 = time.perf_counter()
    uncovered = np.ones(p.covers.shape[1], bool)
    chosen: list[int] = []
    area = 0.0
    while area < p.target - _TOL * max(p.total_area, 1.0):
        gains = p.covers[:, uncovered].astype(np.float64) @ p.weights[uncovered]
        best = int(np.argmax(gains))
        if gains[best] <= 0:
            break
        chosen.append(best)
        area += float(gains[best])
        uncovered &= ~p.covers[best]
    return SearchResult(chosen, area, seconds=time.perf_counter() - t0)


def branch_and_bound(
    p: CoverProblem,
    *,
    max_children: int = MAX_CHILDREN,
    time_limit_s: float = 120.0,
    node_limit: int = 100_000,
) -> SearchResult:
    t0 = time.perf_counter()
    covers = p.covers.astype(np.float64)
    tol = _TOL * max(p.total_area, 1.0)
    incumbent = greedy(p)
    best = _swap_two_for_one(p, _without_redundant(p, list(incumbent.captures)))
    best_area = _area(p, best)
    nodes = 0
    cut = False
    timed_out = False

    bits = _element_bits(p)
    # explicit stack of (chosen, uncovered, area, excluded, dropped) for a depth-first walk
    n_c, n_e = covers.shape
    Node = tuple[list[int], np.ndarray, float, np.ndarray, np.ndarray]
    stack: list[Node] = [([], np.ones(n_e, bool), 0.0, np.zeros(n_c, bool), np.zeros(n_e, bool))]
    while stack:
        if nodes >= node_limit:
            cut = True
            break
        if (nodes & 255) == 0 and time.perf_counter() - t0 > time_limit_s:
            cut = timed_out = True
            break
        chosen, uncovered, area, excluded, dropped = stack.pop()
        nodes += 1
        if area >= p.target - tol:
            lean = _without_redundant(p, chosen)
            if len(lean) < len(best):
                lean = _swap_two_for_one(p, lean)
            lean_area = _area(p, lean)
            if len(lean) < len(best) or (len(lean) == len(best) and lean_area > best_area + tol):
                best, best_area = lean, lean_area
            continue
        gains = covers[:, uncovered] @ p.weights[uncovered]
        gains[excluded] = 0.0
        need = p.target - area - tol
        ranked = np.sort(gains)[::-1]
        reach = np.cumsum(ranked)
        if reach[-1] < need:
            continue  # the target cannot be reached below this node
        lower = int(np.searchsorted(reach, need)) + 1
        if len(chosen) + lower >= len(best):
            continue
        if len(chosen) + _disjoint_bound(p, bits, uncovered, excluded, need) >= len(best):
            continue
        branch = _branching(p, uncovered, excluded, dropped, gains, need, max_children)
        if branch is None:
            continue  # an element that must be covered has no candidate left
        kids, skip = branch
        # pushed in reverse so the best child is explored first; child k excludes kids[:k]
        if skip is not None:
            # the last child: leave element `skip` to chance (its covers are all excluded)
            ex = excluded.copy()
            ex[kids] = True
            dr = dropped.copy()
            dr[skip] = True
            stack.append((chosen, uncovered, area, ex, dr))
        for k in range(len(kids) - 1, -1, -1):
            c = kids[k]
            ex = excluded.copy()
            ex[kids[:k]] = True
            child_uncovered = uncovered & ~p.covers[c]
            stack.append(([*chosen, c], child_uncovered, area + float(gains[c]), ex, dropped))
    return SearchResult(
        best,
        best_area,
        nodes=nodes,
        complete=not cut,
        time_limit_hit=timed_out,
        seconds=time.perf_counter() - t0,
        notes={"greedy_captures": len(incumbent.captures)},
    )


def _element_bits(p: CoverProblem) -> list[int]:
    """Each element's covering candidates as one Python integer bit set (fast AND / OR)."""
    packed = np.packbits(p.covers, axis=0, bitorder="little")  # (ceil(C/8), E)
    return [int.from_bytes(packed[:, e].tobytes(), "little") for e in range(p.covers.shape[1])]


def _disjoint_bound(
    p: CoverProblem, bits: list[int], uncovered: np.ndarray, excluded: np.ndarray, need: float
) -> int:
    """A lower bound on the captures still needed: elements that must be covered (heavier than
    the slack) and share no remaining candidate each need a capture of their own. Greedy
    packing, elements with the fewest candidates first."""
    elems = np.flatnonzero(uncovered)
    if not len(elems):
        return 0
    allowed = int.from_bytes(np.packbits(~excluded, bitorder="little").tobytes(), "little")
    counts = p.covers[:, elems][~excluded].sum(axis=0)
    slack = float(p.weights[elems[counts > 0]].sum()) - need
    must = elems[(p.weights[elems] > slack) & (counts > 0)]
    if not len(must):
        return 0
    order = must[np.argsort(counts[np.searchsorted(elems, must)], kind="stable")]
    used, picked = 0, 0
    for e in order:
        b = bits[e] & allowed
        if not b & used:
            picked += 1
            used |= b
    return picked


def _area(p: CoverProblem, chosen: list[int]) -> float:
    return float(p.weights[p.covers[chosen].any(axis=0)].sum()) if chosen else 0.0


def _without_redundant(p: CoverProblem, chosen: list[int]) -> list[int]:
    """Drop captures the others make unnecessary, latest first (a capture chosen early for its
    large area is often covered by later, more specific ones)."""
    tol = _TOL * max(p.total_area, 1.0)
    keep = list(chosen)
    for c in reversed(chosen):
        rest = [k for k in keep if k != c]
        if _area(p, rest) >= p.target - tol:
            keep = rest
    return keep


def _swap_two_for_one(p: CoverProblem, chosen: list[int]) -> list[int]:
    """Local improvement of a plan: replace two captures by one candidate that covers all the
    area only those two covered (the target is then still met), until no such swap is left.
    Pairs are tried in plan order, candidates by index, so the result is deterministic."""
    sol = list(chosen)
    improved = True
    while improved and len(sol) >= 2:
        improved = False
        count = p.covers[sol].sum(axis=0)
        for i in range(len(sol)):
            for j in range(i + 1, len(sol)):
                a, b = sol[i], sol[j]
                only = (count - p.covers[a] - p.covers[b] == 0) & (p.covers[a] | p.covers[b])
                fits = np.asarray(p.covers[:, only].all(axis=1))
                fits[sol] = False
                hit = np.flatnonzero(fits)
                if len(hit):
                    sol = [c for c in sol if c not in (a, b)] + [int(hit[0])]
                    improved = True
                    break
            if improved:
                break
    return sol


def _branching(
    p: CoverProblem,
    uncovered: np.ndarray,
    excluded: np.ndarray,
    dropped: np.ndarray,
    gains: np.ndarray,
    need: float,
    max_children: int,
) -> tuple[list[int], int | None] | None:
    """The node's children: (candidates to add, element of the "leave it" child or None), or
    None when the node cannot be completed.

    Element branching, where it fits in ``max_children``: every completion either covers an
    uncovered element (by one of its remaining candidates) or leaves it uncovered, which it may
    only where the element weighs no more than the slack (the coverable uncovered area minus
    what is still needed). The node branches on the element with the fewest such children
    (ties to the heavier, then the lower index), so no completion is lost. Where every element
    needs more children than that, the node branches on the largest gains, as the paper does.
    Children are ranked by new area, ties to the lower candidate index.
    """
    allowed = ~excluded & (gains > 0)
    open_cov = p.covers[:, uncovered] & allowed[:, None]  # (C, U)
    counts = open_cov.sum(axis=0)
    elems = np.flatnonzero(uncovered)
    slack = float(p.weights[elems[counts > 0]].sum()) - need
    must = p.weights[elems] > slack
    if (must & (dropped[elems] | (counts == 0))).any():
        return None
    n_kids = counts + (~must).astype(np.int64)  # the "leave it" child where allowed
    n_kids = np.where(dropped[elems] | (counts == 0), np.iinfo(np.int64).max, n_kids)
    if len(elems):
        k = int(np.lexsort((elems, -p.weights[elems], n_kids))[0])
        if n_kids[k] <= max_children:
            pool = np.flatnonzero(open_cov[:, k])
            kids = [int(c) for c in pool[np.lexsort((pool, -gains[pool]))]]
            return kids, (None if must[k] else int(elems[k]))
    pool = np.flatnonzero(allowed)
    order = pool[np.lexsort((pool, -gains[pool]))]
    return [int(c) for c in order[:max_children]], None


@dataclass
class OptimumResult:
    captures: list[int]
    optimal: bool  # HiGHS proved optimality
    lower_bound: float
    status: str
    seconds: float


def exact_optimum(p: CoverProblem, time_limit_s: float = 60.0) -> OptimumResult:
    """The fewest candidates reaching the target, by HiGHS.

    Full cover (the target is all the reachable area): ``sum_c covers[c, e] x_c >= 1`` for
    every element. Partial cover: ``y_e <= sum_c covers[c, e] x_c`` and
    ``sum_e w_e y_e >= target`` with ``0 <= y <= 1`` (y needs no integrality: it can reach 1
    only where covered) and the weights taken as fractions of the area, for conditioning. The
    full case is not left to the partial form: with the target equal to the total weight its
    one constraint is tight to the solver's tolerance, and HiGHS was seen to return a worse
    "optimum" there. The answer is checked against the target before it is reported optimal.
    """
    t0 = time.perf_counter()
    n_c, n_e = p.covers.shape
    cov_t = sparse.csr_matrix(p.covers.T.astype(np.float64))
    scale = max(float(p.weights.sum()), 1e-12)
    full = p.target >= p.reachable_area * (1.0 - 1e-12)
    if full:
        cost = np.ones(n_c)
        cons = [LinearConstraint(cov_t, 1.0, np.inf)]
        integrality = np.ones(n_c)
    else:
        cost = np.concatenate([np.ones(n_c), np.zeros(n_e)])
        a_cov = sparse.hstack([-cov_t, sparse.eye(n_e)])
        a_tgt = sparse.csr_matrix(np.concatenate([np.zeros(n_c), p.weights / scale])[None, :])
        cons = [
            LinearConstraint(a_cov, -np.inf, 0.0),
            LinearConstraint(a_tgt, p.target / scale - _TOL, np.inf),
        ]
        integrality = np.concatenate([np.ones(n_c), np.zeros(n_e)])
    res = milp(
        cost,
        constraints=cons,
        integrality=integrality,
        bounds=Bounds(0.0, 1.0),
        options={"time_limit": time_limit_s, "disp": False},
    )
    x = res.x[:n_c] if res.x is not None else np.zeros(n_c)
    chosen = [int(i) for i in np.flatnonzero(x > 0.5)]
    got = float(p.weights[p.covers[chosen].any(axis=0)].sum()) if chosen else 0.0
    reaches = got >= p.target - _TOL * max(p.total_area, 1.0)
    bound = getattr(res, "mip_dual_bound", None)
    lower = float(bound) if bound is not None and np.isfinite(bound) else float("nan")
    optimal = bool(res.status == 0 and reaches)
    if optimal:
        lower = float(len(chosen))
    status = str(res.message) if reaches else f"{res.message} (solution misses the target)"
    return OptimumResult(chosen, optimal, lower, status, time.perf_counter() - t0)
