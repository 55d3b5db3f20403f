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

from proute.geometry import Environment
from proute.geometry.shadows import ShadowUnion, shadow_extremes_along_segment
from proute.route import Route

__all__ = ["EdgeShadows", "PairSpeed", "SpeedReport", "compute_speeds", "pair_regions"]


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
        Every pair row.
    unserved
        Reflex vertices seen by the route without a representative (v' unbounded).
    """

    v_prime: float
    intruder_speed: float
    worst_pair: tuple[int, int] | None
    pairs: tuple[PairSpeed, ...]
    unserved: tuple[int, ...] = ()

    @property
    def bounded(self) -> bool:
        """Whether v' is finite."""
        return math.isfinite(self.v_prime)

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
        }
        if self.unserved:
            out["unbounded_reason"] = (
                "the route sees reflex vertices "
                f"{list(self.unserved)} but never meets their star regions R(v)"
            )
        elif not self.bounded and self.worst_pair is not None:
            i, j = self.worst_pair
            out["unbounded_reason"] = (
                f"D_ij = 0 for pair ({i}, {j}): the regions R'_ij(p_i) and R'_ij(p_j) touch"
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
        self.edge_id = {(min(a, b), max(a, b)): e for e, (a, b) in enumerate(route.edges.tolist())}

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


def compute_speeds(
    env: Environment,
    route: Route,
    *,
    intruder_speed: float = 1.0,
    unserved: Sequence[int] = (),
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

    Returns
    -------
    SpeedReport
    """
    reps = route.representatives
    cache = EdgeShadows(env, route)
    geodesic = env.geodesic
    rows: list[PairSpeed] = []
    index = route.index
    for i in range(len(reps)):
        for j in range(i + 1, len(reps)):
            length = index.path_length(reps[i].vertex, reps[j].vertex)
            if length <= env.eps:
                rows.append(PairSpeed(i, j, length, None, 0.0))
                continue
            r_i, r_j, _ = pair_regions(env, route, i, j, cache=cache)
            region_i, region_j = r_i.pockets, r_j.pockets
            if not region_i or not region_j:
                rows.append(PairSpeed(i, j, length, None, 0.0))
                continue
            distance = geodesic.region_distance(region_i, region_j)
            speed = math.inf if distance <= env.eps else intruder_speed * length / distance
            rows.append(PairSpeed(i, j, length, distance, speed))
    if unserved:
        return SpeedReport(math.inf, intruder_speed, None, tuple(rows), tuple(unserved))
    if not rows:
        return SpeedReport(0.0, intruder_speed, None, ())
    speeds = np.array([r.speed for r in rows])
    worst = int(np.argmax(speeds))
    return SpeedReport(
        float(speeds[worst]), intruder_speed, (rows[worst].i, rows[worst].j), tuple(rows)
    )
