"""Moves for an unbounded v' (issue 15: "0 unbounded plans; where the bound cannot be made
finite, say exactly why in the plan document").

A pair {i, j} with D_ij = 0 < L_ij (SPEC.md section 7) often joins two representatives
far apart along the tree whose reflex vertices u, w are close (the two jambs of a door, a
corridor corner). When the star regions meet, one point q of R(u) ∩ R(w) can serve both
(L_ij = 0 then, so v'_ij = 0): :func:`merge_unbounded_pairs` puts a tree vertex there
(the route's own point in R(u) ∩ R(w), or a straight branch from the nearest tree point
that lies in P), re-selects the representatives of the reflex vertices the new branch
brings into view (SPEC.md section 6) and keeps the move only if the exact v' (the full
pair table) is lower, or equal with fewer unbounded pairs. Coverage points are never
moved or removed, so every essential cut stays covered.

The pipeline (:func:`proute.pipeline.plan`) applies it to an unbounded simplified route,
then retries Algorithm 1 with seeds derived from the request's (:func:`derived_seed`)
while the budget allows, and keeps the best attempt. :func:`unbounded_explanation` is
the plan document's ``unbounded`` section: every unbounded pair, its reflex vertices,
whether their star regions meet (if not, no single representative can serve both), and
what was tried.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from shapely.ops import nearest_points

from proute.geometry import Environment
from proute.geometry.predicates import point_segment_distance
from proute.prune import prune
from proute.representatives import assign_representatives, insert_point, route_point_in
from proute.route import Representative, Route
from proute.simplify import simplify
from proute.speeds import SpeedReport, compute_speeds

__all__ = [
    "MAX_MERGE_MOVES",
    "MERGE_KEPT",
    "MergeResult",
    "derived_seed",
    "merge_unbounded_pairs",
    "unbounded_explanation",
    "unbounded_key",
]

#: Merge attempts per route (each costs one or two exact pair tables).
MAX_MERGE_MOVES = 6
#: Unbounded pairs listed in the plan document's ``unbounded`` section (all are counted).
MAX_PAIRS_LISTED = 20
#: ``outcome`` of a merge move that lowered v' (or the number of unbounded pairs).
MERGE_KEPT = "merged: v' lower, kept"
#: ``outcome`` of a merge move the budget did not allow.
BUDGET_OUT = "not tried: the time budget ran out"
#: Tree vertices tried as the start of a straight branch into R(u) ∩ R(w).
_BRANCH_STARTS = 12


def derived_seed(seed: int, attempt: int) -> int:
    """The seed of retry ``attempt`` (1, 2, ...) of a plan with seed ``seed``.

    Deterministic, in [0, 2**63), and independent of the machine: ``plan(seed=s)`` of the
    returned value reproduces that retry's Algorithm 1 run.
    """
    state = np.random.SeedSequence([int(seed), int(attempt)]).generate_state(2, np.uint32)
    return (int(state[0]) << 31 | int(state[1]) >> 1) % 2**63


def unbounded_key(speeds: SpeedReport) -> tuple[float, int]:
    """Order of routes for the moves: v', then the number of unbounded pairs (lower: better)."""
    n_inf = len(speeds.unserved) + sum(1 for p in speeds.pairs if math.isinf(p.speed))
    return speeds.v_prime, n_inf if math.isinf(speeds.v_prime) else 0


@dataclass(frozen=True)
class MergeResult:
    """Outcome of :func:`merge_unbounded_pairs`.

    Attributes
    ----------
    route, speeds
        The best route found (the input's when no move was accepted) and its table.
    moves
        One entry per pair tried: ``{"reflex_vertices", "star_regions_intersect",
        "outcome"}``.
    """

    route: Route
    speeds: SpeedReport
    moves: tuple[dict[str, Any], ...]


def _tree_shape(route: Route) -> shapely.Geometry:
    if len(route.edges) == 0:
        return shapely.MultiPoint(route.vertices)
    return shapely.MultiLineString(list(route.segments()))


def _branch_into(
    env: Environment, route_env: Environment, route: Route, target: shapely.Geometry
) -> tuple[Route, int] | None:
    """A tree vertex in ``target``: the route's own point, else a straight branch in P.

    The branch ends at a point q of ``target`` (the point nearest the tree, a point on
    its surface, its centroid when inside) and starts at the tree point nearest q or at
    one of the tree vertices nearest q; the shortest branch whose segment lies in
    ``route_env`` (closed P, or P (-) r with a footprint) is taken.
    """
    tol = 1e3 * env.eps
    centre = np.asarray(target.representative_point().coords[0])
    own = route_point_in(route, target, centre, tol)
    if own is not None:
        return own
    tree = _tree_shape(route)
    inner = target.buffer(-100 * env.eps)
    aim = inner if not inner.is_empty else target
    ends = [np.asarray(nearest_points(tree, aim)[1].coords[0]), centre]
    if aim.contains(aim.centroid):
        ends.append(np.asarray(aim.centroid.coords[0]))
    best: tuple[float, np.ndarray, np.ndarray] | None = None
    for q in ends:
        if not (route_env.contains_point(q) and target.covers(shapely.Point(q))):
            continue
        starts = [np.asarray(nearest_points(tree, shapely.Point(q))[0].coords[0])]
        order = np.argsort(np.hypot(*(route.vertices - q).T))[:_BRANCH_STARTS]
        starts += [route.vertices[k] for k in order.tolist()]
        for t in starts:
            length = float(np.hypot(*(q - t)))
            if (best is None or length < best[0]) and route_env.segment_in_polygon(t, q):
                best = (length, t, q)
    if best is None:
        return None
    _, t, q = best
    if len(route.edges):
        segs = route.segments()
        edge = int(np.argmin(point_segment_distance(t[None, :], segs[:, 0], segs[:, 1])[0]))
        route, start = insert_point(route, t, edge, tol)
    else:
        start = 0
    if float(np.hypot(*(route.vertices[start] - q))) <= tol:
        return route, start
    new = route.n_vertices
    grown = Route(
        np.vstack([route.vertices, q[None, :]]),
        np.vstack([route.edges, [[start, new]]]),
        route.coverage,
        route.representatives,
    )
    return grown, new


def _merged(route: Route, group: frozenset[int], vertex: int) -> Route:
    """``route`` with the representatives of the reflex vertices ``group`` at ``vertex``."""
    reps = [r for r in route.representatives if r.reflex_vertex not in group]
    reps += [Representative(k, vertex) for k in group]
    return route.with_representatives(sorted(reps, key=lambda r: r.reflex_vertex))


def _pending(
    route: Route, speeds: SpeedReport, tried: set[tuple[int, int]]
) -> list[tuple[int, int]]:
    """The unbounded pairs' reflex vertices (u < w) not tried yet, in table order."""
    reps = route.representatives
    out = []
    for p in speeds.pairs:
        if math.isinf(p.speed):
            a, b = reps[p.i].reflex_vertex, reps[p.j].reflex_vertex
            key = (min(a, b), max(a, b))
            if key not in tried and key not in out:
                out.append(key)
    return out


def _group(route: Route, u: int, w: int) -> frozenset[int]:
    """u, w and the reflex vertices sharing a representative point with either."""
    at = {r.reflex_vertex: r.vertex for r in route.representatives}
    points = {at.get(u), at.get(w)}
    return frozenset({u, w} | {k for k, v in at.items() if v in points})


def _targets(env: Environment, route: Route, u: int, w: int) -> list[tuple[frozenset[int], Any]]:
    """Where one representative could serve u and w: R over their group, then R(u) ∩ R(w)."""
    out = []
    for group in dict.fromkeys((_group(route, u, w), frozenset({u, w}))):
        region = env.star_region_shape(u)
        for k in group - {u}:
            region = region.intersection(env.star_region_shape(k))
        if not region.is_empty:
            out.append((group, region))
    return out


def merge_unbounded_pairs(
    env: Environment,
    route: Route,
    speeds: SpeedReport,
    *,
    intruder_speed: float,
    route_env: Environment | None = None,
    time_left: Callable[[], float] = lambda: math.inf,
    table_seconds: float = 0.0,
    max_moves: int = MAX_MERGE_MOVES,
) -> MergeResult:
    """Give both reflex vertices of an unbounded pair one representative (issue 15).

    For each unbounded pair's reflex vertices u, w (in table order, each pair once; a
    pair that failed is not tried again after a later move: measured on cgshop2025
    simple-polygon_150, it failed again at twice the cost): the
    target is the intersection of the star regions of u, w and the reflex vertices
    already sharing a representative with them (else R(u) ∩ R(w)); a tree vertex is put
    in it (:func:`_branch_into`), the group's representatives move there, branches left
    serving nothing are pruned (Algorithm 2), reflex vertices the branch brings into
    view get theirs (SPEC.md section 6; a move is
    refused when one cannot), and the exact table of the result and of its
    simplification is computed. A move that removes the pair without adding unbounded
    pairs is followed (a merge often uncovers the next pair of a door); the route
    returned is the best one met: a lower v', or an equal v' with fewer unbounded pairs.

    Parameters
    ----------
    env
        The environment.
    route, speeds
        A route with representatives and its full pair table (SPEC.md section 7).
    intruder_speed
        v_I.
    route_env
        Where route edges must lie (P (-) r with a footprint); None: P.
    time_left, table_seconds
        The budget left and the cost of one pair table: no placement is evaluated unless
        two tables fit (the merged route and its simplification).
    max_moves
        At most this many pairs are tried with a merge (pairs whose star regions are
        disjoint are only recorded; randvon-300-1 had 5 of them among its first 6).

    Returns
    -------
    MergeResult
        The best route (exact v' never higher than the input's) and what was tried.
    """
    route_env = route_env or env
    moves: list[dict[str, Any]] = []
    tried: set[tuple[int, int]] = set()
    if speeds.unserved:
        return MergeResult(route, speeds, ())
    best_route, best_speeds = route, speeds
    evaluated = 0  # moves that computed tables (a disjoint pair costs none)
    while evaluated < max_moves and not speeds.bounded:
        pending = _pending(route, speeds, tried)
        if not pending:
            break
        u, w = pending[0]
        tried.add((u, w))
        targets = _targets(env, route, u, w)
        move: dict[str, Any] = {"reflex_vertices": [u, w], "star_regions_intersect": bool(targets)}
        moves.append(move)
        if not targets:
            move["outcome"] = "R(u) and R(w) are disjoint: no point can serve both"
            continue
        evaluated += 1
        step = _merge_step(
            env, route_env, route, speeds, (u, w), targets, intruder_speed, time_left, table_seconds
        )
        if isinstance(step, str):
            move["outcome"] = step
            if step == BUDGET_OUT:
                break
            continue
        route, speeds = step
        if unbounded_key(speeds) < unbounded_key(best_speeds):
            best_route, best_speeds = route, speeds
            move["outcome"] = MERGE_KEPT
        else:
            move["outcome"] = "merged: the pair is gone, as many unbounded pairs remain"
    return MergeResult(best_route, best_speeds, tuple(moves))


def _placements(
    env: Environment,
    route_env: Environment,
    route: Route,
    pair: tuple[int, int],
    target: Any,
) -> list[tuple[Route, int]]:
    """Tree vertices in ``target`` for the merged representative, in the order tried.

    The present representative point of u, then of w, when it lies in ``target`` (a
    merge that moves one representative only); then the route's own point in it or a
    straight branch into it (:func:`_branch_into`).
    """
    grown = target.buffer(10 * env.eps)
    at = {r.reflex_vertex: r.vertex for r in route.representatives}
    out = [
        (route, at[k])
        for k in pair
        if k in at and grown.covers(shapely.Point(route.vertices[at[k]]))
    ]
    branch = _branch_into(env, route_env, route, grown)
    if branch is not None and all(branch[1] != v or branch[0] is not route for _, v in out):
        out.append(branch)
    return out


def _merge_step(
    env: Environment,
    route_env: Environment,
    route: Route,
    before: SpeedReport,
    pair: tuple[int, int],
    targets: list[tuple[frozenset[int], Any]],
    intruder_speed: float,
    time_left: Callable[[], float],
    table_seconds: float,
) -> tuple[Route, SpeedReport] | str:
    """One merge of ``pair`` into the first target that works; its route and table.

    A string says why no target worked: no branch in P, a reflex vertex left without a
    representative, or no result without ``pair`` that has at most as many unbounded
    pairs as before.
    """
    why = "no straight branch inside P joins the tree to R(u) ∩ R(w)"
    for group, target in targets:
        for grown, vertex in _placements(env, route_env, route, pair, target):
            if time_left() <= 2 * table_seconds:  # a placement costs up to two tables
                return BUDGET_OUT
            # the branch to a representative that moved away may now serve nothing
            assigned = assign_representatives(env, prune(_merged(grown, group, vertex)))
            if assigned.needs_growth:
                why = (
                    f"the branch sees reflex vertices {list(assigned.needs_growth)} "
                    "without meeting their R(v)"
                )
                continue
            found = None
            for candidate in (simplify(route_env, assigned.route), assigned.route):
                table = compute_speeds(env, candidate, intruder_speed=intruder_speed)
                if pair in _pending(candidate, table, set()):
                    continue
                if unbounded_key(table) <= unbounded_key(before) and (
                    found is None or unbounded_key(table) < unbounded_key(found[1])
                ):
                    found = (candidate, table)
            if found is not None:
                return found
            why = "merged, but the exact v' (or the unbounded pairs) did not go down: not kept"
    return why


def unbounded_explanation(
    env: Environment, route: Route, speeds: SpeedReport, repair: dict[str, Any] | None
) -> dict[str, Any] | None:
    """The plan document's ``unbounded`` section (None when v' is finite).

    ``{"pairs", "pairs_unbounded", "unserved_reflex_vertices", "tried", "reason"}``:
    every unbounded pair (at most :data:`MAX_PAIRS_LISTED` listed) with its
    representatives, reflex vertices u, w, their distance and whether R(u) and R(w)
    meet; ``tried`` summarises the moves of ``repair`` (the ``unbounded_repair``
    section); ``reason`` is one sentence saying why v' stays unbounded.
    """
    if speeds.bounded:
        return None
    reps = route.representatives
    rows = []
    meets: dict[tuple[int, int], bool] = {}
    for p in speeds.pairs:
        if not math.isinf(p.speed):
            continue
        u, w = reps[p.i].reflex_vertex, reps[p.j].reflex_vertex
        if (u, w) not in meets:
            both = env.star_region_shape(u).intersection(env.star_region_shape(w))
            meets[(u, w)] = not both.is_empty
        meet = meets[(u, w)]
        rows.append(
            {
                "pair": [p.i, p.j],
                "reflex_vertices": [u, w],
                "reflex_distance": float(np.hypot(*(env.vertices[u] - env.vertices[w]))),
                "star_regions_intersect": meet,
            }
        )
    tried = _tried(repair)
    if speeds.unserved:
        reason = (
            f"the route sees reflex vertices {list(speeds.unserved)} but never meets their "
            f"star regions R(v) (Algorithm 1's extension ran out of budget); tried: {tried}"
        )
    else:
        disjoint = sum(1 for r in rows if not r["star_regions_intersect"])
        reason = (
            f"{len(rows)} pair(s) have D_ij = 0 < L_ij: along the tree path between their "
            "representatives the shadows of u and of w touch, so the intruder can threaten "
            f"both ends at once; for {disjoint} of them R(u) and R(w) are disjoint, so no "
            "single representative can serve both (the paper's bound needs distinct "
            "points there)"
            + (
                f"; for {len(rows) - disjoint} R(u) and R(w) meet, but no merge into "
                "R(u) ∩ R(w) lowered v' within the budget"
                if disjoint < len(rows)
                else ""
            )
            + f"; tried: {tried}"
        )
    return {
        "pairs": rows[:MAX_PAIRS_LISTED],
        "pairs_unbounded": len(rows),
        "unserved_reflex_vertices": list(speeds.unserved),
        "tried": tried,
        "reason": reason,
    }


def _tried(repair: dict[str, Any] | None) -> str:
    """The ``unbounded_repair`` section in one phrase."""
    attempts = (repair or {}).get("attempts") or []
    if not attempts:
        return "no repair move (the budget ran out, or the moves were disabled)"
    merges = [m for a in attempts for m in a.get("merges") or []]
    kept = sum(1 for m in merges if m.get("outcome") == MERGE_KEPT)
    phrase = (
        f"{len(attempts)} Algorithm 1 run(s) (seeds {[a.get('seed') for a in attempts]}), "
        f"{len(merges)} unbounded pair(s) considered for a merge ({kept} merge(s) kept)"
    )
    if repair and "repaired_refined_v_prime" in repair:
        phrase += "; the repaired route, refined, was not better than the first plan"
    return phrase
