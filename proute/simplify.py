"""Algorithm 5: shortcut degree-2 vertices (SPEC.md section 8).

For each vertex of degree 2 that is neither a coverage nor a representative point, with
neighbours a and b: if [a, b] lies in P, replace the two edges by [a, b]. The paper makes
one pass; we iterate to a fixed point (bounded by the vertex count, since every
replacement removes a vertex).

An optional ``accept`` callback lets the pipeline veto replacements that would raise v'
(SPEC.md section 11: a documented deviation, used only when measured to matter).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from proute.geometry import Environment
from proute.route import Route

__all__ = ["simplify"]


def simplify(
    env: Environment,
    route: Route,
    *,
    accept: Callable[[Route, Route], bool] | None = None,
) -> Route:
    """Algorithm 5 iterated to a fixed point.

    Parameters
    ----------
    env
        The environment (containment of the shortcut [a, b]).
    route
        The tree to simplify (coverage and representative points are kept).
    accept
        Optional ``accept(before, after) -> bool`` veto on a pass's result.

    Returns
    -------
    Route
        The simplified tree, vertices renumbered in their original order.
    """
    n = route.n_vertices
    protected = route.protected
    adjacency: list[set[int]] = [set() for _ in range(n)]
    for a, b in route.edges.tolist():
        adjacency[a].add(b)
        adjacency[b].add(a)
    alive = np.ones(n, dtype=bool)
    points = route.vertices
    current = route
    for _ in range(n + 1):  # each productive pass removes at least one vertex
        changed = False
        for i in range(n):
            if not alive[i] or i in protected or len(adjacency[i]) != 2:
                continue
            a, b = adjacency[i]
            if not env.segment_in_polygon(points[a], points[b]):
                continue
            adjacency[a].discard(i)
            adjacency[b].discard(i)
            adjacency[a].add(b)
            adjacency[b].add(a)
            adjacency[i].clear()
            alive[i] = False
            changed = True
        if not changed:
            break
        candidate = _rebuild(route, alive, adjacency)
        if accept is not None and not accept(current, candidate):
            return current
        current = candidate
    return current


def _rebuild(route: Route, alive: np.ndarray, adjacency: list[set[int]]) -> Route:
    keep = np.nonzero(alive)[0]
    new_id = -np.ones(route.n_vertices, dtype=np.int64)
    new_id[keep] = np.arange(len(keep))
    edges = sorted({(min(a, b), max(a, b)) for a in keep.tolist() for b in adjacency[a]})
    e = new_id[np.array(edges, dtype=np.int64)] if edges else np.zeros((0, 2), dtype=np.int64)
    coverage = {c: int(new_id[v]) for c, v in route.coverage.items()}
    reps = route.relabel(keep).representatives
    return Route(route.vertices[keep], e, coverage, reps)
