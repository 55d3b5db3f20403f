"""Representative points: one p(v) in R(v) per reflex vertex the route sees (SPEC.md 6).

Erratum of the paper (SPEC.md section 6): Algorithm 1 marks only the crossings of
essential cuts, but every reflex vertex the route sees needs a representative, or the
tracking strategy ignores it. After pruning, for every reflex vertex v, in this order:

1. a coverage point on a cut of v is the natural p(v); when both cuts of v are essential,
   the lower cut id is taken (both lie in R(v); which one gives the lower v' is left to
   the refiner, which slides them along their cuts);
2. else the crossing of a tree edge with a cut of v that lies nearest to v (cuts of v lie
   in R(v), and a point near v is robustly inside it), inserted as a tree vertex;
3. else a point of gamma ∩ R(v): the existing tree vertex in R(v) nearest to v, or else
   the midpoint of the longest piece of gamma ∩ R(v), inserted as a tree vertex;
4. else, if some route point sees v, the tree is grown (Algorithm 1 with R(v) as the
   target) until it meets R(v); if the budget runs out, v is reported as unserved and the
   plan's v' is unbounded, naming v;
5. else v needs no representative.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from numpy.typing import NDArray

from proute.geometry import Environment
from proute.geometry.predicates import cross2
from proute.geometry.visibility import vertex_seen_by
from proute.route import Representative, Route

__all__ = ["RepresentativeResult", "assign_representatives", "insert_point", "route_point_in"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class RepresentativeResult:
    """Outcome of :func:`assign_representatives`.

    Attributes
    ----------
    route
        The route with representatives (and any inserted vertices).
    needs_growth
        Reflex vertices seen by the route whose R(v) the route does not meet.
    """

    route: Route
    needs_growth: tuple[int, ...]


def insert_point(route: Route, point: FloatArray, edge: int, tol: float) -> tuple[Route, int]:
    """Insert ``point`` on edge ``edge`` of the route (or reuse an endpoint within tol).

    Returns
    -------
    (route, vertex index of the point)
    """
    a, b = (int(x) for x in route.edges[edge])
    for end in (a, b):
        if float(np.hypot(*(route.vertices[end] - point))) <= tol:
            return route, end
    new = route.n_vertices
    vertices = np.vstack([route.vertices, point[None, :]])
    edges = np.vstack([np.delete(route.edges, edge, axis=0), [[a, new], [new, b]]])
    return Route(vertices, edges, route.coverage, route.representatives), new


def _cut_crossings(
    route: Route, cut_a: FloatArray, cut_b: FloatArray, tol: float
) -> list[tuple[FloatArray, int]]:
    """Points where tree edges meet the segment [cut_a, cut_b], with the edge index."""
    if len(route.edges) == 0:
        return []
    p = route.vertices[route.edges[:, 0]]
    q = route.vertices[route.edges[:, 1]]
    d = q - p
    e = cut_b - cut_a
    denom = cross2(d, np.broadcast_to(e, d.shape))
    rel = cut_a[None, :] - p
    out: list[tuple[FloatArray, int]] = []
    with np.errstate(divide="ignore", invalid="ignore"):
        t = cross2(rel, np.broadcast_to(e, d.shape)) / denom
        u = cross2(rel, d) / denom
    e_len = float(np.hypot(*e))
    d_len = np.hypot(d[:, 0], d[:, 1])
    tol_t = tol / np.maximum(d_len, tol)
    tol_u = tol / max(e_len, tol)
    ok = (np.abs(denom) > 0) & (t >= -tol_t) & (t <= 1 + tol_t) & (u >= -tol_u) & (u <= 1 + tol_u)
    for k in np.nonzero(ok)[0].tolist():
        out.append((p[k] + np.clip(t[k], 0.0, 1.0) * d[k], k))
    return out


def _route_geometry(route: Route) -> shapely.Geometry:
    if len(route.edges) == 0:
        return shapely.MultiPoint(route.vertices)
    return shapely.MultiLineString(list(route.segments()))


def _representative_for(env: Environment, route: Route, k: int) -> tuple[Route, int] | None:
    """Steps 2-3 of the module rule: a route point in R(v_k), inserted as a vertex."""
    tol = 1e3 * env.eps
    v = env.vertices[k]
    candidates: list[tuple[float, FloatArray, int]] = []
    for cut in env.cuts_of(k):
        for point, edge in _cut_crossings(route, cut.segment[0], cut.segment[1], tol):
            candidates.append((float(np.hypot(*(point - v))), point, edge))
    if candidates:
        _, point, edge = min(candidates, key=lambda c: c[0])
        return insert_point(route, point, edge, tol)
    return route_point_in(route, env.star_region_shape(k).buffer(10 * env.eps), v, tol)


def route_point_in(
    route: Route, region: shapely.Geometry, near: FloatArray, tol: float
) -> tuple[Route, int] | None:
    """A route vertex in ``region``: step 3 of the module rule (None: the route misses it).

    The existing vertex in ``region`` nearest to ``near``, else the midpoint of the
    longest piece of route ∩ region, inserted as a vertex (within ``tol`` of an edge's
    endpoint, that endpoint). Also used to give two reflex vertices one shared
    representative in R(u) ∩ R(w) (:mod:`proute.repair`, issue 15).
    """
    inside = shapely.covers(region, shapely.points(route.vertices))
    if np.any(inside):
        idx = np.nonzero(inside)[0]
        nearest = idx[np.argmin(np.hypot(*(route.vertices[idx] - near).T))]
        return route, int(nearest)
    if len(route.edges) == 0:
        return None
    best: tuple[float, FloatArray, int] | None = None
    for edge, seg in enumerate(route.segments()):
        piece = region.intersection(shapely.LineString(seg))
        if piece.is_empty or piece.length <= 0:
            continue
        parts = getattr(piece, "geoms", [piece])
        for part in parts:
            if part.length > 0 and (best is None or part.length > best[0]):
                mid = part.interpolate(0.5, normalized=True)
                best = (part.length, np.array([mid.x, mid.y]), edge)
    if best is None:
        return None
    return insert_point(route, best[1], best[2], tol)


def assign_representatives(env: Environment, route: Route) -> RepresentativeResult:
    """Give every reflex vertex the route sees a representative point (SPEC.md 6).

    Parameters
    ----------
    env
        The environment.
    route
        A pruned tree with its coverage points; representatives it already has are kept.

    Returns
    -------
    RepresentativeResult
        The route with one representative per served reflex vertex, and the reflex
        vertices that need the tree to grow (step 4 of the module rule).
    """
    reps: list[Representative] = []
    needs_growth: list[int] = []
    essential = env.essential_cuts
    existing = {r.reflex_vertex: r for r in route.representatives}
    for k in env.reflex_vertices:
        if k in existing:  # placed by an earlier round (e.g. a tree extension into R(v))
            reps.append(existing[k])
            continue
        on_cut = sorted(
            (cid, route.coverage[cid])
            for cid, cut in enumerate(essential)
            if cut.vertex == k and cid in route.coverage
        )
        if on_cut:
            cid, vertex = on_cut[0]
            reps.append(Representative(k, vertex, cid))
            continue
        found = _representative_for(env, route, k)
        if found is not None:
            route, vertex = found
            reps.append(Representative(k, vertex, None))
        elif vertex_seen_by(env, k, _route_geometry(route)):
            needs_growth.append(k)
    return RepresentativeResult(route.with_representatives(reps), tuple(needs_growth))
