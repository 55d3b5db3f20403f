"""A route for a polygon with holes: exact visibility coverage and a geodesic tree (issue 19).

The paper (SPEC.md) restricts itself to simple polygons: with holes a cut from a hole's
vertex does not split P, so essential cuts, pockets and the speed bound v' of SPEC.md
section 7 are not defined. What carries over is what a route has to do: every point of P
must be seen from it. This module builds such a route; its speed is the pursuit game's
(:mod:`proute.game`), which never needed P simply connected.

Algorithm (:func:`coverage_route`)
----------------------------------
1. **Loops**: round every hole, its outline offset outwards by ``loop_offset`` of its
   clearance (distance to the rest of the boundary), when that ring lies in P
   (:func:`_hole_loop`). Why: an intruder circling a pillar can only be followed by a
   guard that can circle too. Measured on a square room with a square pillar: on a route
   that covers three sides of the pillar (a tree) the certified game finds no speed at
   all (even a guard jumping anywhere along the route must pass samples that do not see
   the intruder), on the closed loop it certifies 3.98 (estimate 1.93).
2. **Candidates** (seeded): the centroid of every triangle of a constrained Delaunay
   triangulation of P (a triangle is convex and lies in P, so its centroid sees it whole:
   together they are a complete cover, which makes step 3 always succeed), a point just
   inside P at every reflex vertex (offset along the interior bisector) and
   ``random_candidates`` uniform points of P.
3. **Greedy set cover by area** of what the loops' vertices do not see: repeatedly take
   the candidate whose exact visibility polygon (triangular expansion,
   :meth:`HoledEnvironment.visibility_polygon`) adds the most uncovered area, until what
   is left is at most ``area_tolerance`` times the area of P. Gains only shrink as the
   cover grows (submodular), so a candidate's last gain is an upper bound and only the
   top of a heap is re-evaluated (lazy greedy).
4. **Joins** (:func:`_join`): loops and guards are the nodes; each is joined to its three
   nearest (geodesic distance between nearest points) and along a minimum spanning tree,
   by geodesic paths whose bends move ``bend_offset`` times diam(P) into P where both legs
   stay in P.
5. **Certificate**: the union of the visibility polygons of the final route's vertices is
   recomputed and its uncovered area reported (:attr:`CoverageRoute.uncovered_area`).

Decision: the route is a graph with cycles (the loops), not a tree. The pursuit game
handles it by up to four spanning trees of its sample graph
(:func:`proute.game.grid._spanning_trees`): every certified move is a path of one of them,
hence a real path of the route. With one or two trees (cycles sharing edges defeat the
antipodal cuts) the certified fixed point of openplan-33-2 lost every cell even at an
unbounded guard speed; with the shortest-path trees from the extreme samples it holds
them all. What it does not achieve yet (bench/holes.py): a finite certified speed within
the plan's budget on most shared polygons with holes: the game's grid and search on
these routes (hundreds of route vertices round 10-20 small holes) take longer than the
budget.

Every loop is bounded: ``max_guards`` guards, the candidate list, ``max_rounds`` rounds of
fallback candidates, and a deadline (``time_limit_s``).
"""

from __future__ import annotations

import heapq
import itertools
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, minimum_spanning_tree

from proute.errors import InvalidOption, PlannerExhausted
from proute.geometry.predicates import inward_directions
from proute.route import Route

__all__ = ["CoverageOptions", "CoverageRoute", "coverage_route", "uncovered_area"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class CoverageOptions:
    """Options of :func:`coverage_route` (module docstring).

    Attributes
    ----------
    random_candidates
        Uniform random candidate viewpoints in P (besides triangle centroids and points at
        reflex vertices).
    area_tolerance
        The cover stops when the uncovered area is at most this share of area(P).
    bend_offset
        A path's bend at a reflex vertex moves this share of diam(P) into P.
    max_guards
        Upper bound on the number of guards.
    max_rounds
        Rounds of fallback candidates (points of what is still uncovered) when the
        candidate list is used up before the cover is complete.
    time_limit_s
        Wall-clock bound of the whole construction.
    """

    random_candidates: int = 64
    area_tolerance: float = 1e-9
    bend_offset: float = 1e-3
    max_guards: int = 500
    max_rounds: int = 3
    time_limit_s: float = 60.0
    loops: bool = True
    loop_offset: float = 0.4
    loop_points: int = 3

    def __post_init__(self) -> None:
        checks = (
            ("random_candidates", 0 <= self.random_candidates <= 100_000),
            ("area_tolerance", 0 < self.area_tolerance < 1),
            ("bend_offset", 0 <= self.bend_offset < 0.1),
            ("max_guards", 1 <= self.max_guards <= 100_000),
            ("max_rounds", 0 <= self.max_rounds <= 100),
            ("loop_offset", 0 < self.loop_offset < 0.5),
            ("loop_points", 1 <= self.loop_points <= 64),
            ("time_limit_s", math.isfinite(self.time_limit_s) and self.time_limit_s > 0),
        )
        for name, ok in checks:
            if not ok:
                raise InvalidOption(
                    f"coverage option {name}={getattr(self, name)!r} is out of range",
                    field=name,
                )


@dataclass(frozen=True, eq=False)
class CoverageRoute:
    """A covering route of P with holes and how it was found.

    Attributes
    ----------
    route
        The tree (no coverage points, no representatives: those are the paper's).
    guards
        Indices in ``route.vertices`` of the cover's guards.
    uncovered_area
        Area of P not seen from any route vertex (the certificate; <= the tolerance).
    area
        area(P).
    candidates
        Candidate viewpoints considered.
    seconds
        Wall-clock time.
    """

    route: Route
    guards: tuple[int, ...]
    uncovered_area: float
    area: float
    candidates: int
    seconds: float
    loops: int = 0

    def to_dict(self) -> dict[str, Any]:
        """The plan document's ``coverage`` section (docs/api.md)."""
        return {
            "method": "visibility_cover",
            "guards": list(self.guards),
            "candidates": self.candidates,
            "uncovered_area": self.uncovered_area,
            "uncovered_share": self.uncovered_area / self.area if self.area > 0 else 0.0,
            "complete": True,
            "loops": self.loops,
        }


# ------------------------------------------------------------------------ candidates
def _triangle_centroids(shape: shapely.Polygon) -> FloatArray:
    """Centroids of a constrained Delaunay triangulation of P (each sees its triangle)."""
    parts = shapely.get_parts(shapely.constrained_delaunay_triangles(shape))
    if len(parts) == 0:
        return np.zeros((0, 2))
    rings = [np.asarray(p.exterior.coords)[:3] for p in parts]
    return np.asarray([r.mean(axis=0) for r in rings], dtype=float)


def _bisector_points(env: Any, vertices: IntArray, offset: float) -> FloatArray:
    """``v + offset * u`` for reflex vertices v, u the unit interior bisector at v
    (:func:`proute.geometry.predicates.inward_directions`)."""
    if len(vertices) == 0 or offset <= 0:
        return np.zeros((0, 2))
    u = inward_directions(env.vertices, env.prev_vertex, env.next_vertex, vertices)
    return np.asarray(env.vertices[vertices] + offset * u, dtype=float)


def _random_points(env: Any, count: int, rng: np.random.Generator) -> FloatArray:
    """``count`` uniform points of P (rejection in the bounding box, bounded tries)."""
    if count == 0:
        return np.zeros((0, 2))
    x0, y0, x1, y1 = env.bounds
    fill = max(env.area / max((x1 - x0) * (y1 - y0), 1e-300), 1e-3)
    out: list[FloatArray] = []
    have = 0
    for _ in range(20):
        batch = rng.uniform((x0, y0), (x1, y1), size=(int(2 * count / fill) + 8, 2))
        keep = batch[env.contains(batch)]
        out.append(keep)
        have += len(keep)
        if have >= count:
            break
    pts = np.vstack(out) if out else np.zeros((0, 2))
    return np.asarray(pts[:count], dtype=float)


def _candidates(env: Any, options: CoverageOptions, rng: np.random.Generator) -> FloatArray:
    reflex = np.asarray(env.reflex_vertices, dtype=np.int64)
    near = _bisector_points(env, reflex, options.bend_offset * env.diam)
    if len(near):
        near = near[env.contains(near)]
    pts = np.vstack(
        [
            _triangle_centroids(env.shape),
            near,
            _random_points(env, options.random_candidates, rng),
        ]
    )
    return np.asarray(pts, dtype=float)


# ---------------------------------------------------------------------------- cover
def _visibility(env: Any, point: FloatArray) -> shapely.Polygon:
    return shapely.make_valid(env.visibility_shape(point))


def uncovered_area(env: Any, points: FloatArray) -> float:
    """Area of P not seen from any of ``points`` (exact visibility polygons, shapely union)."""
    if len(points) == 0:
        return float(env.area)
    seen = shapely.union_all([_visibility(env, p) for p in points])
    return float(shapely.difference(env.shape, seen).area)


def _greedy_cover(
    env: Any,
    candidates: FloatArray,
    options: CoverageOptions,
    deadline: float,
    uncovered: shapely.Geometry,
) -> list[FloatArray]:
    """Guards chosen by lazy greedy set cover of the ``uncovered`` part of P's area
    (module docstring, step 3)."""
    target = options.area_tolerance * env.area
    guards: list[FloatArray] = []
    pool = list(candidates)
    rounds = 0
    while True:
        vis = [_visibility(env, p) for p in pool]
        heap = [(-float(v.area), k) for k, v in enumerate(vis)]
        heapq.heapify(heap)
        while heap and uncovered.area > target:
            if len(guards) >= options.max_guards:
                raise PlannerExhausted(
                    f"the visibility cover needs more than max_guards={options.max_guards} "
                    f"guards ({uncovered.area / env.area:.3g} of P still unseen)",
                    code="coverage_exhausted",
                )
            if time.perf_counter() > deadline:
                raise PlannerExhausted(
                    f"the visibility cover ran out of its {options.time_limit_s:g} s "
                    f"({uncovered.area / env.area:.3g} of P still unseen, "
                    f"{len(guards)} guards)",
                    code="coverage_exhausted",
                )
            _, k = heapq.heappop(heap)
            gain = float(shapely.intersection(vis[k], uncovered).area)
            if gain <= 0.5 * target:
                continue
            if heap and gain < -heap[0][0]:
                heapq.heappush(heap, (-gain, k))
                continue
            guards.append(np.asarray(pool[k], dtype=float))
            uncovered = shapely.difference(uncovered, vis[k])
        if uncovered.area <= target:
            return guards
        rounds += 1
        if rounds > options.max_rounds:
            raise PlannerExhausted(
                f"the visibility cover stopped with {uncovered.area / env.area:.3g} of P "
                f"unseen after {options.max_rounds} rounds of fallback candidates",
                code="coverage_exhausted",
            )
        # fallback: a point of every uncovered piece sees a neighbourhood of itself
        pieces = [p for p in shapely.get_parts(uncovered) if p.area > 0.5 * target]
        pool = [np.asarray(shapely.get_coordinates(p.point_on_surface())[0]) for p in pieces]
        pool = [p for p in pool if env.contains_point(p)]
        if not pool:
            raise PlannerExhausted(
                "the visibility cover has unseen pieces without a point inside P",
                code="coverage_exhausted",
            )


# ------------------------------------------------------------------------ connection
def _offset_bends(env: Any, path: FloatArray, offset: float) -> FloatArray:
    """Move interior bends of a geodesic path into P when both legs stay in P (step 4)."""
    if len(path) <= 2 or offset <= 0:
        return path
    out = path.copy()
    reflex = np.asarray(env.reflex_vertices, dtype=np.int64)
    rv = env.vertices[reflex]
    for k in range(1, len(path) - 1):
        d = np.hypot(rv[:, 0] - path[k, 0], rv[:, 1] - path[k, 1])
        j = int(np.argmin(d)) if len(d) else -1
        if j < 0 or d[j] > env.eps:
            continue
        moved = _bisector_points(env, reflex[j : j + 1], offset)[0]
        starts = np.stack([out[k - 1], moved])
        ends = np.stack([moved, path[k + 1]])
        if env.contains_point(moved) and bool(env.segments_in_polygon(starts, ends).all()):
            out[k] = moved
    return out


def _hole_loop(env: Any, ring: int, options: CoverageOptions) -> FloatArray | None:
    """A closed route ring round hole ``ring`` inside P, or None when none fits (step 1).

    The hole's outline offset outwards (mitred) by ``loop_offset`` of its clearance (its
    distance to the rest of the boundary, at most a tenth of diam(P)), simplified, each
    edge split into up to ``loop_points`` pieces (attachment points for the connection);
    the offset is halved up to four times until every vertex and edge lies in P.
    """
    hole = shapely.Polygon(env.ring(ring))
    others = [shapely.LinearRing(env.ring(0))] + [
        shapely.LinearRing(env.ring(k)) for k in range(1, len(env.rings)) if k != ring
    ]
    clearance = float(shapely.distance(hole, shapely.union_all(others)))
    d = min(options.loop_offset * clearance, 0.1 * env.diam)
    for _ in range(5):
        if d <= 100 * env.eps:
            return None
        grown = shapely.buffer(hole, d, join_style="mitre", mitre_limit=2.0)
        outline = shapely.simplify(grown.exterior, 0.05 * d)
        corners = np.asarray(outline.coords, dtype=float)[:-1]
        nxt = np.roll(corners, -1, axis=0)
        if (
            len(corners) >= 3
            and env.contains(corners).all()
            and env.segments_in_polygon(corners, nxt).all()
        ):
            t = np.arange(options.loop_points) / options.loop_points
            pts = corners[:, None, :] + t[None, :, None] * (nxt - corners)[:, None, :]
            return np.asarray(pts.reshape(-1, 2), dtype=float)
        d *= 0.5
    return None


class _Graph:
    """Route vertices merged within eps, and undirected edges between them."""

    def __init__(self, eps: float) -> None:
        self.eps = eps
        self.keys: dict[tuple[int, int], int] = {}
        self.points: list[FloatArray] = []
        self.edges: set[tuple[int, int]] = set()

    def vertex(self, p: FloatArray) -> int:
        key = (round(float(p[0]) / self.eps), round(float(p[1]) / self.eps))
        if key not in self.keys:
            self.keys[key] = len(self.points)
            self.points.append(np.asarray(p, dtype=float))
        return self.keys[key]

    def polyline(self, pts: FloatArray, closed: bool = False) -> list[int]:
        ids = [self.vertex(p) for p in pts]
        ring = [*ids, ids[0]] if closed else ids
        for a, b in itertools.pairwise(ring):
            if a != b:
                self.edges.add((min(a, b), max(a, b)))
        return ids


def _neighbour_pairs(cost: FloatArray, nearest: int = 3) -> list[tuple[int, int]]:
    """Pairs of nodes to join: each node with its ``nearest`` nearest under ``cost``,
    and a minimum spanning tree (so the route is connected).

    Why more than a tree: measured on openplan-33-2, a spanning tree (and the relative
    neighbourhood graph) of the loops left the space between two loops without a route,
    and an intruder there could threaten both; the pursuit game then certified no speed.
    """
    k = len(cost)
    pairs: set[tuple[int, int]] = set()
    for a in range(k):
        for b in np.argsort(cost[a], kind="stable")[:nearest].tolist():
            if b != a and np.isfinite(cost[a, b]):
                pairs.add((min(a, b), max(a, b)))
    # csgraph drops explicit zeros: distinct nodes are never at distance 0 in P
    weights = np.where(np.eye(k, dtype=bool), 0.0, np.maximum(cost, 1e-300))
    mst = minimum_spanning_tree(weights).tocoo()
    pairs |= {
        (min(a, b), max(a, b)) for a, b in zip(mst.row.tolist(), mst.col.tolist(), strict=True)
    }
    return sorted(pairs)


def _join(
    env: Any, loops: list[FloatArray], guards: FloatArray, offset: float
) -> tuple[FloatArray, IntArray, list[int]]:
    """Loops and guards joined into one connected route graph (module docstring, step 4).

    Nodes are the loops (each its ring of points) and the guards; the cost of joining two
    nodes is the geodesic distance between their nearest points, and every pair of the
    nodes' relative neighbourhood graph (:func:`_neighbour_pairs`) is joined by that
    geodesic path. So two loops are joined across the space between them (where the guard
    must be to watch it), not round a far corner, and every two neighbouring loops are
    joined: measured on openplan-33-2, a spanning tree of the loops left the space between
    two of them without a route, and an intruder there could threaten both.
    """
    nodes = [*loops, *(g[None, :] for g in guards)]
    graph = _Graph(env.eps)
    guard_ids = [graph.vertex(g) for g in guards]
    for loop in loops:
        graph.polyline(loop, closed=True)
    k = len(nodes)
    if k > 1:
        pts = np.vstack(nodes)
        owner = np.repeat(np.arange(k), [len(n) for n in nodes])
        dist = np.asarray(env.geodesic_distances(pts, pts), dtype=float)
        cost = np.full((k, k), np.inf)
        pick: dict[tuple[int, int], tuple[int, int]] = {}
        for a in range(k):
            ia = np.nonzero(owner == a)[0]
            for b in range(a + 1, k):
                ib = np.nonzero(owner == b)[0]
                sub = dist[np.ix_(ia, ib)]
                flat = int(np.argmin(sub))
                cost[a, b] = cost[b, a] = float(sub.flat[flat])
                pick[(a, b)] = (int(ia[flat // len(ib)]), int(ib[flat % len(ib)]))
        if not np.isfinite(cost[np.triu_indices(k, 1)]).all():
            raise PlannerExhausted(
                "two parts of the route have no path between them in P",
                code="coverage_exhausted",
            )
        for a, b in _neighbour_pairs(cost):
            i, j = pick[(a, b)]
            path = np.asarray(env.geodesic_path(pts[i], pts[j]), dtype=float)
            path = _offset_bends(env, path, offset)
            path[0], path[-1] = pts[i], pts[j]
            graph.polyline(path)
    verts = np.asarray(graph.points, dtype=float).reshape(-1, 2)
    edges = np.array(sorted(graph.edges), dtype=np.int64).reshape(-1, 2)
    if len(verts) > 1:
        n_comp, _ = connected_components(
            coo_matrix(
                (np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(len(verts), len(verts))
            ),
            directed=False,
        )
        if n_comp != 1:
            raise PlannerExhausted(
                f"the route's parts do not join into one graph ({n_comp} parts)",
                code="coverage_exhausted",
            )
    return verts, edges, sorted(set(guard_ids))


def coverage_route(
    env: Any, *, seed: int | None = None, options: CoverageOptions | None = None
) -> CoverageRoute:
    """A tree route in P from whose vertices every point of P is seen (module docstring).

    Parameters
    ----------
    env
        A :class:`proute.geometry.holes.HoledEnvironment` (anything with its interface).
    seed
        Seed of the random candidates (the same seed gives the same route).
    options
        :class:`CoverageOptions`.

    Returns
    -------
    CoverageRoute

    Raises
    ------
    PlannerExhausted
        ``coverage_exhausted``: the cover or the connection ran out of a bound.
    """
    started = time.perf_counter()
    options = options or CoverageOptions()
    deadline = started + options.time_limit_s
    rng = np.random.default_rng(seed)
    loops = (
        [] if not options.loops else [_hole_loop(env, r, options) for r in range(1, len(env.rings))]
    )
    rings = [loop for loop in loops if loop is not None]
    uncovered = env.shape
    if rings:
        seen = shapely.union_all([_visibility(env, p) for p in np.vstack(rings)])
        uncovered = shapely.difference(env.shape, seen)
    candidates = _candidates(env, options, rng)
    guards = np.asarray(
        _greedy_cover(env, candidates, options, deadline, uncovered), dtype=float
    ).reshape(-1, 2)
    if not rings and len(guards) == 0:  # P seen whole from nowhere yet: one candidate
        guards = candidates[:1]
    verts, edges, guard_ids = _join(env, rings, guards, options.bend_offset * env.diam)
    route = Route(verts, edges)
    if len(edges) and not bool(
        env.segments_in_polygon(verts[edges[:, 0]], verts[edges[:, 1]]).all()
    ):
        raise PlannerExhausted("a route edge leaves P (geodesic path)", code="coverage_exhausted")
    left = uncovered_area(env, verts)
    return CoverageRoute(
        route=route,
        guards=tuple(guard_ids),
        uncovered_area=left,
        area=float(env.area),
        candidates=len(candidates),
        seconds=time.perf_counter() - started,
        loops=len(rings),
    )
