"""Independent checks of a plan's invariants (SPEC.md section 11), shared by test modules.

Every check uses shapely as the oracle, not the predicates under test.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import shapely

from proute.geometry import Environment
from proute.route import Route


def _grown(env: Environment) -> shapely.Polygon:
    return shapely.Polygon(env.vertices).buffer(1e-7 * env.diam)


def route_samples(route: Route, spacing: float) -> np.ndarray:
    """Points along every edge every ``spacing`` (vertices included)."""
    pts = [route.vertices]
    for a, b in route.segments():
        m = max(1, int(np.ceil(np.hypot(*(b - a)) / spacing)))
        t = np.arange(1, m) / m
        pts.append(a[None, :] + t[:, None] * (b - a)[None, :])
    return np.vstack(pts)


def sees(poly: shapely.Polygon, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Oracle LOS from point ``a`` to every point of ``b`` (closed P, tiny tolerance)."""
    lines = shapely.linestrings(np.stack([np.broadcast_to(a, b.shape), b], axis=1))
    return shapely.covers(poly, lines)


def check_tree(route: Route) -> None:
    """The route is one connected tree."""
    n = route.n_vertices
    assert len(route.edges) == n - 1
    seen = {0}
    frontier = [0]
    adjacency: dict[int, list[int]] = {}
    for a, b in route.edges.tolist():
        adjacency.setdefault(a, []).append(b)
        adjacency.setdefault(b, []).append(a)
    while frontier:
        x = frontier.pop()
        for y in adjacency.get(x, []):
            if y not in seen:
                seen.add(y)
                frontier.append(y)
    assert len(seen) == n, "the route is not connected"


def check_edges_inside(env: Environment, route: Route) -> None:
    """Every route edge lies in the closed polygon."""
    poly = _grown(env)
    segs = route.segments()
    if len(segs):
        inside = shapely.covers(poly, shapely.linestrings(segs))
        assert inside.all(), f"edges outside P: {np.nonzero(~inside)[0].tolist()}"
    assert shapely.covers(poly, shapely.points(route.vertices)).all()


def check_coverage_points(env: Environment, route: Route) -> None:
    """Every essential cut has a coverage point lying on it."""
    for cid, cut in enumerate(env.essential_cuts):
        assert cid in route.coverage, f"essential cut {cid} has no coverage point"
        p = shapely.Point(route.vertices[route.coverage[cid]])
        assert shapely.LineString(cut.segment).distance(p) <= 1e-6 * env.diam


def check_representatives(env: Environment, route: Route, unserved: tuple[int, ...]) -> None:
    """One representative in R(v) for every reflex vertex the (sampled) route sees."""
    poly = _grown(env)
    samples = route_samples(route, env.diam / 150)
    reps = {r.reflex_vertex: r for r in route.representatives}
    assert len(reps) == len(route.representatives), "two representatives of one vertex"
    for k in env.reflex_vertices:
        v = env.vertices[k]
        if sees(poly, v, samples).any() and k not in unserved:
            assert k in reps, f"reflex vertex {k} is seen by the route but has no representative"
    for k, r in reps.items():
        p = route.vertices[r.vertex]
        assert env.in_wedge(k, p[None, :])[0], f"p({k}) is outside the wedge of R(v_{k})"
        assert sees(poly, env.vertices[k], p[None, :])[0], f"p({k}) does not see v_{k}"


def check_sampled_coverage(env: Environment, route: Route, seed: int = 0) -> None:
    """Sampled points of P are each seen by some sampled route point (Chin-Ntafos)."""
    from tests.strategies import sample_points

    poly = _grown(env)
    rng = np.random.default_rng(seed)
    targets = sample_points(env.vertices.tolist(), 60, rng)
    samples = route_samples(route, env.diam / 200)
    for x in targets:
        assert sees(poly, x, samples).any(), f"point {x.tolist()} sees no route point"


def check_pruned_leaves(route: Route) -> None:
    """Every leaf of a pruned tree is protected (coverage or representative)."""
    leaves = np.nonzero(route.degrees <= 1)[0]
    if route.n_vertices > 1:
        assert set(leaves.tolist()) <= route.protected


def untimed(value: Any) -> Any:
    """A plan document (or part) without its wall-clock ``seconds``."""
    if isinstance(value, dict):
        return {k: untimed(v) for k, v in value.items() if k != "seconds"}
    if isinstance(value, list):
        return [untimed(v) for v in value]
    return value
