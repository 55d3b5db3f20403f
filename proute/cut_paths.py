"""Shortest paths from the RRT's tree to the essential cuts its sampling did not reach.

Why (issue 15): on the shared polygons of 60-1000 vertices that Algorithm 1 failed with
the default budget, the cuts left open lie behind passages a sampler can hardly enter:
randsimple-60-1's last cut is reachable only through a sliver between two edges that
narrows to 0.008 (the step is 2.65, the diameter 60); 10x or 50x the iterations do not
reach it in 20 s. Such a cut is still reachable (P is connected), and the geodesic
index (SPEC.md section 5) knows the shortest path to it. :func:`connect_open_cuts` runs
after the sampling phase of :func:`proute.rrt.grow_rrt` has stopped with cuts open: for
each open cut it joins the tree to the cut's midpoint by a shortest path in P (its
bends moved a little off the reflex vertices into P where that keeps every leg in P),
cut into pieces no longer than the step (at most 64 a leg), and marks the cuts that
point lies on. Ours, not the paper's.
"""

from __future__ import annotations

import itertools
import math
import time
from typing import Protocol

import numpy as np
from numpy.typing import NDArray
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from proute.geometry import Environment
from proute.geometry.predicates import inward_directions

__all__ = ["connect_open_cuts", "cuts_through", "shortest_path_points"]

FloatArray = NDArray[np.float64]

#: Tree vertices tried per candidate bend and near the target, and candidate bends.
_NEAREST = 4
_BENDS = 8
#: At most this many pieces per leg of a path (a tiny step must not make millions).
_MAX_PIECES = 64
#: Moves of a bend off its reflex vertex, as fractions of the step, tried in turn (0:
#: the vertex itself, in closed P).
_PUSHES = (1e-3, 1e-6, 0.0)


def cuts_through(
    point: FloatArray, cut_a: FloatArray, cut_b: FloatArray, tol: float
) -> NDArray[np.int64]:
    """Indices of cut segments passing within ``tol`` of ``point``."""
    e = cut_b - cut_a
    len2 = np.einsum("ij,ij->i", e, e)
    t = np.clip(np.einsum("ij,ij->i", point[None, :] - cut_a, e) / len2, 0.0, 1.0)
    closest = cut_a + t[:, None] * e
    return np.nonzero(np.hypot(*(closest - point[None, :]).T) <= tol)[0].astype(np.int64)


class _Growing(Protocol):
    """The part of proute.rrt's tree that the connection uses."""

    points: FloatArray
    size: int
    coverage: dict[int, int]

    def add(self, point: FloatArray, parent: int, clearance: float = math.nan) -> int: ...


def shortest_path_points(
    env: Environment, tree_points: FloatArray, target: FloatArray
) -> tuple[int, list[FloatArray]] | None:
    """A short path in P from one of ``tree_points`` to ``target`` (SPEC.md section 5).

    Returns
    -------
    (index of the tree point, the path's points after it, ``target`` last), or None when
    no candidate tree point sees a bend of a path to ``target`` (nor ``target``).

    Notes
    -----
    The exact geodesic would need the first bends of every tree point; this takes the
    shortest path from the tree points nearest to ``target`` and, for the bends u with
    the smallest ``d(u, target)`` plus distance to the tree, from the tree points
    nearest to u (each with its exact first bends, :meth:`GeodesicIndex.point_legs`).
    """
    if len(tree_points) == 0:
        return None
    kd = cKDTree(tree_points)
    k = min(_NEAREST, len(tree_points))
    _, near_target = kd.query(target, k=k)
    for i in np.atleast_1d(near_target).tolist():
        if env.segment_in_polygon(tree_points[i], target):
            return int(i), [target]
    geo = env.geodesic
    if len(geo.reflex) == 0:
        return None
    last, last_len = geo.point_legs(target)
    if len(last) == 0:
        return None
    # D(u): the graph distance from bend u to target through its last bend w
    via = geo.table[:, last] + last_len[None, :]
    best_last = np.argmin(via, axis=1)
    to_target = via[np.arange(len(geo.reflex)), best_last]
    # candidate tree points: the nearest to target and to the bends that look best
    # (graph distance plus distance to the tree); each one's exact first bends
    gap, _ = kd.query(geo.points)
    candidates = {int(i) for i in np.atleast_1d(near_target).tolist()}
    for u in np.argsort(to_target + gap)[:_BENDS].tolist():
        if math.isfinite(to_target[u]):
            _, near_u = kd.query(geo.points[u], k=k)
            candidates.update(int(i) for i in np.atleast_1d(near_u).tolist())
    best: tuple[float, int, int] | None = None
    for i in sorted(candidates):
        first, first_len = geo.point_legs(tree_points[i])
        if len(first) == 0:
            continue
        costs = first_len + to_target[first]
        j = int(np.argmin(costs))
        if math.isfinite(costs[j]) and (best is None or costs[j] < best[0]):
            best = (float(costs[j]), i, int(first[j]))
    if best is None:
        return None
    _, i, u = best
    w = int(last[best_last[u]])
    _, predecessors = dijkstra(geo.graph, directed=False, indices=u, return_predecessors=True)
    bends = [w]
    for _ in range(len(geo.reflex)):  # bounded: a shortest-path chain visits each once
        if bends[-1] == u:
            break
        bends.append(int(predecessors[bends[-1]]))
    bends.reverse()
    return i, [geo.points[b] for b in bends] + [target]


def _inward(env: Environment, vertex: int) -> FloatArray:
    """Unit vector into P at polygon vertex ``vertex`` (the sum of its edges' left normals)."""
    return inward_directions(env.vertices, env.prev_vertex, env.next_vertex, [vertex])[0]


def _pushed_path(
    env: Environment, start: FloatArray, path: list[FloatArray], step: float
) -> list[FloatArray] | None:
    """``path`` with its bends (all points but the last) moved into P, every leg in P.

    Tries the moves of ``_PUSHES`` in turn; None when even the unmoved path fails.
    """
    geo = env.geodesic
    index = {p.tobytes(): int(k) for p, k in zip(geo.points, geo.reflex, strict=True)}
    for push in _PUSHES:
        moved = [
            p + push * step * _inward(env, index[p.tobytes()]) if p.tobytes() in index else p
            for p in path[:-1]
        ] + [path[-1]]
        points = [start, *moved]
        if all(env.segment_in_polygon(a, b) for a, b in itertools.pairwise(points)):
            return moved
    return None


def connect_open_cuts(
    env: Environment,
    tree: _Growing,
    cut_a: FloatArray,
    cut_b: FloatArray,
    unvisited: NDArray[np.bool_],
    *,
    step: float,
    tol: float,
    deadline: float,
) -> int:
    """Join the tree to every open cut by a shortest path (module docstring).

    Parameters
    ----------
    env
        The polygon.
    tree
        proute.rrt's growing tree: vertices are added to it, coverage points set.
    cut_a, cut_b
        (c, 2) the essential cuts' endpoints.
    unvisited
        (c,) the open cuts; updated in place.
    step
        The RRT's step: legs are cut into pieces no longer than it (at most
        ``_MAX_PIECES`` per leg).
    tol
        Distance within which a point lies on a cut (the RRT's).
    deadline
        ``time.perf_counter()`` value after which no further cut is tried.

    Returns
    -------
    The number of cuts reached.
    """
    reached = 0
    for c in np.nonzero(unvisited)[0].tolist():
        if time.perf_counter() > deadline:
            break
        if not unvisited[c]:
            continue
        target = 0.5 * (cut_a[c] + cut_b[c])
        found = shortest_path_points(env, tree.points[: tree.size], target)
        if found is None:
            continue
        i, path = found
        moved = _pushed_path(env, tree.points[i], path, step)
        if moved is None:
            continue
        parent = i
        for point in moved:
            leg = point - tree.points[parent]
            ratio = float(np.hypot(*leg)) / step
            pieces = min(math.ceil(ratio), _MAX_PIECES) if math.isfinite(ratio) else _MAX_PIECES
            pieces = max(1, pieces)
            origin = tree.points[parent].copy()
            for j in range(1, pieces + 1):
                parent = tree.add(origin + (j / pieces) * leg if j < pieces else point, parent)
        for hit in cuts_through(moved[-1], cut_a, cut_b, tol).tolist():
            if unvisited[hit]:
                tree.coverage[hit] = parent
                unvisited[hit] = False
                reached += 1
    return reached
