"""The speed bound v' of a route (SPEC.md section 7; paper Sections III-A, V, VI).

For every pair {i, j} of representative points of different reflex vertices:

- gamma_ij is the tree path between p_i and p_j and L_ij its length;
- R'_ij(p_i) is the union of the shadows A_{v(i)}(x) over x in gamma_ij (at most two
  pockets, SPEC.md section 4), likewise R'_ij(p_j);
- D_ij = d(R'_ij(p_i), R'_ij(p_j)) (pocket-to-pocket geodesic distance, section 5);
- v'_ij = v_I L_ij / D_ij, with 0 when L_ij = 0 or either region is empty, and +inf when
  D_ij = 0 < L_ij.

v' = max over pairs. The per-pair work is shared: the shadow union of reflex vertex v
along a tree edge is computed once per (v, edge) and a path's union is the per-side
maximum over its edges (shadows of v on one side are nested), so the table costs
O(k * E) shadow evaluations plus O(k^2) cheap combinations and distance look-ups.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray

from proute.geometry import Environment, predicates
from proute.geometry.environment import Pocket
from proute.geometry.shadows import ShadowUnion, ray_pocket, shadow_extremes_along_segment

# the prepared Vis(v) shapes the shadows use (cached on the environment's visibility
# index), shared so that the bounds and the exact shadows test against the same polygons
from proute.geometry.visibility import vertex_visibility_shapes
from proute.route import Route, edge_index

__all__ = [
    "EdgeShadows",
    "PairSpeed",
    "SpeedReport",
    "compute_speeds",
    "pair_regions",
    "tree_shadow_bounds",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class PairSpeed:
    """One row of the pair table (SPEC.md section 7).

    Attributes
    ----------
    i, j
        Indices into the route's representatives (i < j).
    length
        L_ij.
    distance
        D_ij, or None when a region is empty (the pair cannot break LOS).
    speed
        v'_ij (``math.inf`` when unbounded).
    """

    i: int
    j: int
    length: float
    distance: float | None
    speed: float

    def to_dict(self) -> dict[str, Any]:
        """JSON row: an unbounded speed is null (JSON has no infinity)."""
        return {
            "i": self.i,
            "j": self.j,
            "length": self.length,
            "distance": self.distance,
            "speed": None if math.isinf(self.speed) else self.speed,
        }


@dataclass(frozen=True)
class SpeedReport:
    """v', rho, the worst pair and the pair table of a route.

    Attributes
    ----------
    v_prime
        max_ij v'_ij (0 without pairs; ``math.inf`` when unbounded).
    intruder_speed
        v_I.
    worst_pair
        (i*, j*) or None without pairs.
    pairs
        The evaluated pair rows, in (i, j) order: every pair of the table, or with a
        pruned evaluation (:func:`compute_speeds`) every pair whose upper bound reached
        the threshold; every pair left out has v'_ij below it.
    unserved
        Reflex vertices seen by the route without a representative (v' unbounded).
    pairs_in_table
        Pairs of the whole table (k (k - 1) / 2 for k representatives); None: all of
        them are in ``pairs``.
    worst_reflex
        The reflex vertices (v(i*), v(j*)) of the worst pair, or None.
    """

    v_prime: float
    intruder_speed: float
    worst_pair: tuple[int, int] | None
    pairs: tuple[PairSpeed, ...]
    unserved: tuple[int, ...] = ()
    pairs_in_table: int | None = None
    worst_reflex: tuple[int, int] | None = None

    @property
    def bounded(self) -> bool:
        """Whether v' is finite."""
        return math.isfinite(self.v_prime)

    @property
    def table_size(self) -> int:
        """Pairs of the whole table (evaluated or not)."""
        return len(self.pairs) if self.pairs_in_table is None else self.pairs_in_table

    @property
    def rho(self) -> float:
        """The scale-free figure v'/v_I."""
        return self.v_prime / self.intruder_speed

    def to_dict(self) -> dict[str, Any]:
        """The ``speeds`` object of the plan document (API.md)."""
        out: dict[str, Any] = {
            "bounded": self.bounded,
            "v_prime": self.v_prime if self.bounded else None,
            "rho": self.rho if self.bounded else None,
            "worst_pair": list(self.worst_pair) if self.worst_pair else None,
            "pairs": [p.to_dict() for p in self.pairs],
            "worst_reflex_vertices": list(self.worst_reflex) if self.worst_reflex else None,
            "pairs_in_table": self.table_size,
            "pairs_evaluated": len(self.pairs),
        }
        if self.table_size != len(self.pairs):
            out["pairs_note"] = (
                f"{len(self.pairs)} of {self.table_size} pairs evaluated exactly: the others "
                "have an upper bound L_ij / d(U_i, U_j) on v'_ij below the largest finite "
                "v'_ij (U: the tree-wide superset of R', SPEC.md section 7)"
            )
        if self.unserved:
            out["unbounded_reason"] = (
                "the route sees reflex vertices "
                f"{list(self.unserved)} but never meets their star regions R(v)"
            )
        elif not self.bounded and self.worst_pair is not None:
            i, j = self.worst_pair
            n_inf = sum(1 for p in self.pairs if math.isinf(p.speed))
            where = ""
            if self.worst_reflex is not None:
                a, b = self.worst_reflex
                where = f" (reflex vertices {a} and {b})"
            out["unbounded_reason"] = (
                f"D_ij = 0 for pair ({i}, {j}){where}: the regions R'_ij(p_i) and "
                f"R'_ij(p_j) touch ({n_inf} unbounded pair(s) in all)"
            )
        return out


class EdgeShadows:
    """Cache of shadow unions per (reflex vertex, tree edge) of one route.

    Share one instance across :func:`pair_regions` calls on the same route (the speed
    table and the tracking precomputation do).
    """

    def __init__(self, env: Environment, route: Route) -> None:
        self.env = env
        self.route = route
        self.cache: dict[tuple[int, int], ShadowUnion] = {}
        self.edge_id = edge_index(route.edges)

    def get(self, k: int, edge: int) -> ShadowUnion:
        key = (k, edge)
        hit = self.cache.get(key)
        if hit is None:
            a, b = self.route.edges[edge]
            hit = shadow_extremes_along_segment(
                self.env, k, self.route.vertices[a], self.route.vertices[b]
            )
            self.cache[key] = hit
        return hit


def _path_edges(path: Sequence[int], edge_id: dict[tuple[int, int], int]) -> list[int]:
    return [edge_id[(min(a, b), max(a, b))] for a, b in itertools.pairwise(path)]


def _union(k: int, parts: Sequence[ShadowUnion]) -> ShadowUnion:
    return ShadowUnion(k).combine(*parts)


#: Former private name, kept for callers written against it.
_EdgeShadows = EdgeShadows


def pair_regions(
    env: Environment,
    route: Route,
    i: int,
    j: int,
    *,
    cache: EdgeShadows | None = None,
    _cache: EdgeShadows | None = None,
) -> tuple[ShadowUnion, ShadowUnion, list[int]]:
    """R'_ij(p_i), R'_ij(p_j) and the vertex path gamma_ij for representatives i, j.

    ``cache`` (an :class:`EdgeShadows` of this route) shares per-edge work across calls.
    """
    cache = cache or _cache or EdgeShadows(env, route)
    ri, rj = route.representatives[i], route.representatives[j]
    path = route.index.path(ri.vertex, rj.vertex)
    edges = _path_edges(path, cache.edge_id)
    if not edges:  # a single point: the shadows at that point
        point = route.vertices[ri.vertex]
        return (
            shadow_extremes_along_segment(env, ri.reflex_vertex, point, point),
            shadow_extremes_along_segment(env, rj.reflex_vertex, point, point),
            path,
        )
    return (
        _union(ri.reflex_vertex, [cache.get(ri.reflex_vertex, e) for e in edges]),
        _union(rj.reflex_vertex, [cache.get(rj.reflex_vertex, e) for e in edges]),
        path,
    )


#: Slack on the lower bound of D_ij, in multiples of ``env.eps`` (the exact distance
#: treats pockets within tolerance as touching).
_BOUND_SLACK = 10.0


def compute_speeds(
    env: Environment,
    route: Route,
    *,
    intruder_speed: float = 1.0,
    unserved: Sequence[int] = (),
    prune: bool = False,
    evaluate_above: float = 1.0,
) -> SpeedReport:
    """The pair table and v' of a route (SPEC.md section 7).

    Parameters
    ----------
    env
        The environment.
    route
        A tree with its representatives.
    intruder_speed
        v_I.
    unserved
        Reflex vertices the route sees without a representative: v' is then unbounded.
    prune
        Evaluate only the pairs that can matter (issue 15): every pair gets a cheap upper
        bound L_ij / LB_ij, where LB_ij <= D_ij is the Euclidean distance between
        tree-wide supersets U_i of R'_ij(p_i) (:func:`tree_shadow_bounds`); pairs are
        evaluated exactly in decreasing order of bound until the bound falls below
        ``evaluate_above`` times the largest finite v'_ij found. Every unbounded pair
        (its bound is infinite) is evaluated, so v', the worst pair, the finite maximum
        and the unbounded pairs are those of the full table. Off by default, measured:
        on office-17-0 (1770 pairs), randsimple-80-1/100-1 and office-17-3 it evaluates
        50-75 % of the pairs but is not faster (5.3 s full vs 7.2 s pruned, 1.9 vs 1.9,
        2.1 vs 2.4, 2.3 vs 2.0 s at load ~9), because most bounds are infinite (the
        supersets touch) and the per-(vertex, edge) shadows, which the evaluated pairs
        still need, are most of the cost. The plan document therefore keeps its full
        table.
    evaluate_above
        The pruning threshold as a fraction of the largest finite v'_ij (in (0, 1]); the
        refiner asks for its active set this way.

    Returns
    -------
    SpeedReport
        With the evaluated rows in ``pairs`` and the table's size in ``pairs_in_table``.
    """
    reps = route.representatives
    k = len(reps)
    n_table = k * (k - 1) // 2
    if not (0.0 < evaluate_above <= 1.0):
        raise ValueError(f"evaluate_above must be in (0, 1], got {evaluate_above}")
    cache = EdgeShadows(env, route)
    index = route.index
    lengths = {
        (i, j): index.path_length(reps[i].vertex, reps[j].vertex)
        for i in range(k)
        for j in range(i + 1, k)
    }
    if prune and len(route.edges):
        order = _pair_bounds(env, route, lengths, intruder_speed)
    else:
        prune = False
        order = [(math.inf, i, j, None) for (i, j) in lengths]
    rows: list[PairSpeed] = []
    best = 0.0  # largest finite v'_ij evaluated
    for bound, i, j, refine_bound in order:
        if bound < evaluate_above * best:
            break  # every later bound is smaller still
        if refine_bound is not None and refine_bound() < evaluate_above * best:
            continue
        row = _exact_row(env, route, i, j, lengths[(i, j)], cache, intruder_speed)
        rows.append(row)
        if math.isfinite(row.speed):
            best = max(best, row.speed)
    rows.sort(key=lambda r: (r.i, r.j))
    size = n_table if prune else None
    if unserved:
        return SpeedReport(math.inf, intruder_speed, None, tuple(rows), tuple(unserved), size)
    if not rows:
        return SpeedReport(0.0, intruder_speed, None, (), (), size)
    speeds = np.array([r.speed for r in rows])
    worst = int(np.argmax(speeds))  # the first maximum in (i, j) order, as for a full table
    wi, wj = rows[worst].i, rows[worst].j
    return SpeedReport(
        float(speeds[worst]),
        intruder_speed,
        (wi, wj),
        tuple(rows),
        (),
        size,
        (reps[wi].reflex_vertex, reps[wj].reflex_vertex),
    )


def _exact_row(
    env: Environment,
    route: Route,
    i: int,
    j: int,
    length: float,
    cache: EdgeShadows,
    intruder_speed: float,
) -> PairSpeed:
    """One exact row of the table (SPEC.md section 7)."""
    if length <= env.eps:
        return PairSpeed(i, j, length, None, 0.0)
    r_i, r_j, _ = pair_regions(env, route, i, j, cache=cache)
    region_i, region_j = r_i.pockets, r_j.pockets
    if not region_i or not region_j:
        return PairSpeed(i, j, length, None, 0.0)
    distance = env.geodesic.region_distance(region_i, region_j)
    speed = math.inf if distance <= env.eps else intruder_speed * length / distance
    return PairSpeed(i, j, length, distance, speed)


def _pair_bounds(
    env: Environment, route: Route, lengths: dict[tuple[int, int], float], intruder_speed: float
) -> list[tuple[float, int, int, Any]]:
    """Pairs in decreasing order of a cheap upper bound on v'_ij.

    Each entry is ``(bound, i, j, refine)``: ``bound = v_I L_ij / d_box`` with d_box the
    distance between the bounding boxes of the supersets U_i, U_j, and ``refine()`` the
    tighter ``v_I L_ij / d(U_i, U_j)`` (shapely, computed only for the pairs reached).
    D_ij >= d(U_i, U_j) >= d_box because R'_ij(p_i) lies in U_i and a geodesic is at
    least as long as the straight distance; both are lowered by ``_BOUND_SLACK eps``
    (the exact D_ij calls pockets within tolerance touching).
    """
    reps = route.representatives
    supersets = tree_shadow_bounds(env, route, sorted({r.reflex_vertex for r in reps}))
    slack = _BOUND_SLACK * env.eps
    boxes: dict[int, FloatArray | None] = {}
    shapes: dict[int, list[Any]] = {}
    for kv, pockets in supersets.items():
        if pockets:
            rings = np.vstack([p.ring for p in pockets])
            boxes[kv] = np.concatenate([rings.min(axis=0), rings.max(axis=0)])
        else:
            boxes[kv] = None
        shapes[kv] = [_region_shape(p.ring) for p in pockets]
    out: list[tuple[float, int, int, Any]] = []
    for (i, j), length in lengths.items():
        ki, kj = reps[i].reflex_vertex, reps[j].reflex_vertex
        bi, bj = boxes[ki], boxes[kj]
        if length <= env.eps or bi is None or bj is None:
            out.append((0.0, i, j, None))  # v'_ij = 0: L_ij = 0 or an empty region
            continue
        gap = np.maximum(np.maximum(bi[:2] - bj[2:], bj[:2] - bi[2:]), 0.0)
        d_box = float(np.hypot(*gap)) - slack
        bound = math.inf if d_box <= slack else intruder_speed * length / d_box

        def refine(ki: int = ki, kj: int = kj, length: float = length) -> float:
            d = min(a.distance(b) for a in shapes[ki] for b in shapes[kj]) - slack
            return math.inf if d <= slack else intruder_speed * length / d

        out.append((bound, i, j, refine))
    out.sort(key=lambda e: (-e[0], e[1], e[2]))
    return out


def tree_shadow_bounds(
    env: Environment, route: Route, vertices: Sequence[int]
) -> dict[int, tuple[Pocket, ...]]:
    """Per reflex vertex v: pockets U_v holding A_v(x) for every x on the route.

    SPEC.md sections 4 and 7. Hence R'_ij(p_i) lies in U_{v(i)} for every pair, and
    d(U_{v(i)}, U_{v(j)}) <= D_ij: the lower bound of the pruned table. Cheap: no shadow
    is evaluated, one ray per side of v.

    Directions are measured as the CCW angle phi from e_w = unit(w - v) (u, w the
    neighbours of v, P counter-clockwise, interior angle alpha > pi). For a guard at x
    the chord of A_v(x) runs along d = unit(v - x): side ``"w"`` when phi(d) lies in
    [0, alpha - pi], growing with phi (the ray from v turns away from edge (v, w), and
    chords from v never cross, so the pockets are nested); side ``"u"`` when phi lies
    in [pi, alpha], growing as phi decreases; phi in the exterior (alpha, 2 pi) is the
    wedge (empty shadow); phi in (alpha - pi, pi) cannot be seen from v. Along a segment
    d sweeps the shorter arc between its endpoint directions, so the largest shadow on
    a side is at the arc's extreme in that side's interval; over the tree it is the
    extreme over the edges that meet Vis(v) grown by 10 eps (the others see nothing of
    v). An edge passing within 10 eps of v gets both sides' largest pockets. The pocket
    at the extreme direction is the region the ray from v cuts off on that side, built
    as :func:`proute.geometry.shadows.shadow` builds A_v(x).
    """
    out: dict[int, tuple[Pocket, ...]] = {}
    segs = route.segments()
    if len(segs) == 0:
        return {int(kv): () for kv in vertices}
    lines = shapely.linestrings(segs)
    a, b = segs[:, 0], segs[:, 1]
    for kv in vertices:
        v = env.vertices[kv]
        u, w = env.vertices[kv - 1], env.vertices[(kv + 1) % env.n]
        e_w = (w - v) / np.hypot(*(w - v))
        alpha = _ccw_angle(e_w, (u - v)[None, :])[0]
        _, grown = vertex_visibility_shapes(env, kv)
        seen = shapely.intersects(grown, lines)
        if not seen.any():
            out[int(kv)] = ()
            continue
        pa, pb = a[seen], b[seen]
        phi_a = _ccw_angle(e_w, v - pa)
        phi_b = _ccw_angle(e_w, v - pb)
        sweep = (phi_b - phi_a + np.pi) % (2 * np.pi) - np.pi  # in [-pi, pi)
        start = np.where(sweep >= 0, phi_a, phi_b)
        end = start + np.abs(sweep)
        near = predicates.point_segment_distance(v[None, :], pa, pb)[0] <= 10 * env.eps
        w_top = alpha - np.pi
        best_w = -np.inf
        best_u = np.inf
        for shift in (0.0, -2 * np.pi):
            lo, hi = start + shift, end + shift
            w_hi = np.minimum(hi, w_top)
            hit_w = np.maximum(lo, 0.0) <= w_hi
            if hit_w.any():
                best_w = max(best_w, float(w_hi[hit_w].max()))
            u_lo = np.maximum(lo, np.pi)
            hit_u = u_lo <= np.minimum(hi, alpha)
            if hit_u.any():
                best_u = min(best_u, float(u_lo[hit_u].min()))
        if near.any():
            best_w, best_u = w_top, np.pi
        pockets = []
        if np.isfinite(best_w) and best_w > 0.0:
            pockets.append(ray_pocket(env, kv, _rotate(e_w, best_w), "w"))
        if np.isfinite(best_u) and best_u < alpha:
            pockets.append(ray_pocket(env, kv, _rotate(e_w, best_u), "u"))
        out[int(kv)] = tuple(p for p in pockets if p is not None)
    return out


def _region_shape(ring: FloatArray) -> Any:
    """A pocket's region for shapely distances (a degenerate ring as its points)."""
    pts = np.unique(np.asarray(ring, dtype=float), axis=0)
    if len(pts) >= 3:
        return shapely.Polygon(ring)
    return shapely.LineString(pts) if len(pts) == 2 else shapely.Point(pts[0])


def _ccw_angle(ref: FloatArray, vectors: FloatArray) -> FloatArray:
    """CCW angle in [0, 2 pi) from ``ref`` to each row of ``vectors``."""
    vec = np.asarray(vectors, dtype=float).reshape(-1, 2)
    ang = np.arctan2(ref[0] * vec[:, 1] - ref[1] * vec[:, 0], vec @ ref)
    return np.mod(ang, 2 * np.pi)


def _rotate(vector: FloatArray, angle: float) -> FloatArray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([c * vector[0] - s * vector[1], s * vector[0] + c * vector[1]])
