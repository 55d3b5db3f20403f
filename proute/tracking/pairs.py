"""Pair paths gamma_ij and their regions, computed once per plan (SPEC.md sections 4, 6, 7).

:class:`PairPath` (a pair path with its arc-length coordinates, its regions R'_ij(p_i),
R'_ij(p_j) as ids into a table of unique pockets, and its cores), :func:`_pair_paths`
(every candidate pair of a route: decision 1 of :mod:`proute.tracking`) with its helpers
(prefix unions of R' along the tree, the cores of decision 7, the pocket table), the tree
distances between route vertices, and the pieces of a route edge inside a shape
(:func:`_visible_pieces`, also used by Algorithm 3 and by recovery).

Nothing here reads a :class:`~proute.tracking.TrackingContext`: the context is built from
these results (:meth:`~proute.tracking.TrackingContext.build`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import shortest_path

from proute.geometry import Environment, Pocket
from proute.geometry.shadows import ShadowUnion
from proute.route import Representative, Route
from proute.speeds import EdgeShadows

__all__ = ["PairPath"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class PairPath:
    """A pair path gamma_ij with its regions, in arc-length coordinates (SPEC.md 6-7).

    Attributes
    ----------
    i, j
        Indices into the route's representatives (i < j), as in the plan's pair table.
    vertices
        Tree vertices of gamma_ij from p_i to p_j.
    cum
        Tree distance from p_i of every vertex of ``vertices``; ``cum[-1]`` = L_ij.
    regions
        ``(pocket ids of R'_ij(p_i), pocket ids of R'_ij(p_j))`` into
        :attr:`TrackingContext.pockets`; one of them may be empty (a one-ended pair,
        decision 1 of :mod:`proute.tracking`).
    cores
        ``(a_i, a_j)``: gamma_ij's points within tree distance a_i of p_i (a_j of p_j)
        lie in R(v(i)) (R(v(j))), so v(i) (v(j)) hides nothing from them (decision 7).
    """

    i: int
    j: int
    vertices: tuple[int, ...]
    cum: FloatArray
    regions: tuple[tuple[int, ...], tuple[int, ...]]
    cores: tuple[float, float] = (0.0, 0.0)

    @property
    def length(self) -> float:
        """L_ij."""
        return float(self.cum[-1])


def _pair_paths(env: Environment, route: Route) -> tuple[list[PairPath], list[Pocket]]:
    """Every candidate pair path of a route and the unique pockets of their regions.

    Decision 1 of :mod:`proute.tracking`: a pair (i, j) of representatives of different
    reflex vertices with L_ij > eps (else v'_ij = 0, SPEC.md section 7) and at least one
    non-empty region R'_ij(p_i), R'_ij(p_j) (SPEC.md section 4). Regions are pocket ids
    into the returned list (one entry per distinct pocket); the cores are decision 7's.
    """
    reps = route.representatives
    index = route.index
    pocket_ids: dict[bytes, int] = {}
    pockets: list[Pocket] = []
    pairs: list[PairPath] = []
    cache = EdgeShadows(env, route)  # per-(reflex vertex, edge) shadows, shared by all pairs
    stars: dict[int, Any] = {}
    cores: dict[tuple[int, int, int], float | None] = {}
    # R' of every representative's vertex along the tree path from it to every tree
    # vertex (a prefix union per root), so a pair costs two lookups, not one union
    # per edge of its path (the per-(vertex, edge) shadows are cached either way)
    prefix = [_prefix_unions(route, cache, rep) for rep in reps]
    # decision 7's core of every representative toward every tree vertex, one walk of
    # the tree per representative (issue 15: walking each pair's path again cost
    # pairs x path length, ~r^3 on a comb)
    core_of = [_core_walk(env, route, rep.reflex_vertex, rep.vertex, stars, cores) for rep in reps]
    for i in range(len(reps)):
        for j in range(i + 1, len(reps)):
            if reps[i].reflex_vertex == reps[j].reflex_vertex:
                continue
            if index.path_length(reps[i].vertex, reps[j].vertex) <= env.eps:
                continue  # v'_ij = 0 (SPEC.md section 7)
            region_i = _pockets_of_union(prefix[i][reps[j].vertex])
            region_j = _pockets_of_union(prefix[j][reps[i].vertex])
            if not region_i and not region_j:
                continue  # neither vertex can break LOS on gamma_ij
            path = index.path(reps[i].vertex, reps[j].vertex)
            ids = tuple(
                tuple(_pocket_id(p, pocket_ids, pockets) for p in region)
                for region in (region_i, region_j)
            )
            cum = _path_cum(route, path)
            length = cum[-1]
            cores_ij = (
                float(min(core_of[i][reps[j].vertex], length)),
                float(min(core_of[j][reps[i].vertex], length)),
            )
            pairs.append(PairPath(i, j, tuple(path), cum, (ids[0], ids[1]), cores_ij))
    return pairs, pockets


def _path_cum(route: Route, path: Sequence[int]) -> FloatArray:
    """Tree distance from ``path[0]`` of every vertex of a tree path (PairPath.cum)."""
    steps = np.diff(route.vertices[np.asarray(path)], axis=0)
    return np.concatenate(([0.0], np.cumsum(np.hypot(steps[:, 0], steps[:, 1]))))


def _prefix_unions(route: Route, cache: EdgeShadows, rep: Representative) -> dict[int, ShadowUnion]:
    """Per tree vertex u: R' of ``rep``'s reflex vertex along the tree path rep -> u.

    The union of the per-edge shadow extremes (``cache``, :class:`speeds.EdgeShadows`) in
    path order from the representative, as :func:`speeds.pair_regions` forms it for the
    pair's first end (SPEC.md section 4, union along a path); one walk of the tree.
    """
    k = rep.reflex_vertex
    out: dict[int, ShadowUnion] = {rep.vertex: ShadowUnion(k)}
    stack = [rep.vertex]
    adjacency = route.index.adjacency
    while stack:
        a = stack.pop()
        for b, _ in adjacency[a]:
            if b in out:
                continue
            out[b] = out[a].combine(cache.get(k, cache.edge_id[(min(a, b), max(a, b))]))
            stack.append(b)
    return out


def _pockets_of_union(union: ShadowUnion) -> list[Pocket]:
    """The (at most two) pockets of R' (:attr:`ShadowUnion.pockets`), as a list."""
    return list(union.pockets)


def _core_walk(
    env: Environment,
    route: Route,
    reflex: int,
    root: int,
    stars: dict[int, Any],
    memo: dict[tuple[int, int, int], float | None],
) -> list[float]:
    """Per tree vertex u: :func:`_core_length` of the tree path from ``root`` to u.

    One walk of the tree from ``root``, carrying what :func:`_core_length` carries along
    a path (the covered length and whether the path is still inside R(v_reflex)), so
    the same floats in the same order of additions, and the same ``memo`` entries: an
    edge is tested only while the path to it is still covered, as there. The minimum
    with L_ij is the caller's.
    """
    verts = route.vertices
    covered = [0.0] * route.n_vertices
    inside = [False] * route.n_vertices
    inside[root] = True
    seen = {root}
    stack = [root]
    adjacency = route.index.adjacency
    while stack:
        a = stack.pop()
        for b, _ in adjacency[a]:
            if b in seen:
                continue
            seen.add(b)
            stack.append(b)
            covered[b] = covered[a]
            if not inside[a]:
                continue
            hi = _covered_fraction(env, verts, reflex, a, b, stars, memo)
            if hi is None:
                continue
            covered[b] += hi * float(np.hypot(*(verts[b] - verts[a])))
            inside[b] = hi >= 1.0 - 1e-9
    return covered


def _covered_fraction(
    env: Environment,
    verts: FloatArray,
    reflex: int,
    a: int,
    b: int,
    stars: dict[int, Any],
    memo: dict[tuple[int, int, int], float | None],
) -> float | None:
    """The fraction of edge a -> b from a inside R(v_reflex) grown by eps (None: not a).

    Memoised in ``memo`` per (reflex vertex, directed edge) (:func:`_core_length`).
    """
    key = (reflex, a, b)
    if key in memo:
        return memo[key]
    shape = stars.get(reflex)
    if shape is None:
        shape = stars[reflex] = env.star_region_shape(reflex).buffer(env.eps)
    pieces = _visible_pieces(shape, verts[a], verts[b], 0.0, 1.0)
    start = [top for lo, top in pieces if lo <= 1e-9]
    hi = memo[key] = max(start) if start else None
    return hi


def _core_length(
    env: Environment,
    route: Route,
    reflex: int,
    path: Sequence[int],
    cum: FloatArray,
    stars: dict[int, Any],
    memo: dict[tuple[int, int, int], float | None],
) -> float:
    """Tree distance from path[0] along ``path`` over which the path stays in R(v_reflex).

    Decision 7 of :mod:`proute.tracking`: from every point of that piece the reflex vertex
    casts no shadow (SPEC.md section 4: the closed wedge of R(v)). R(v) is grown by
    eps, the tolerance of :meth:`Environment.in_wedge` (the planner places p(v) on its
    boundary, e.g. on a cut). 0 when path[0] itself is not in R(v) (numerical noise).
    ``memo`` keeps per (reflex vertex, directed edge) the fraction of the edge from its
    first end that lies in R(v) (None: not even its first end), shared by all pairs.

    The per-pair form: :func:`_pair_paths` uses :func:`_core_walk` (one walk per
    representative, the same floats), and the tests compare the two.
    """
    verts = route.vertices
    covered = 0.0
    for k in range(len(path) - 1):
        hi = _covered_fraction(env, verts, reflex, path[k], path[k + 1], stars, memo)
        if hi is None:
            break
        covered += hi * float(np.hypot(*(verts[path[k + 1]] - verts[path[k]])))
        if hi < 1.0 - 1e-9:
            break
    return float(min(covered, cum[-1]))


def _pocket_id(pocket: Pocket, ids: dict[bytes, int], pockets: list[Pocket]) -> int:
    key = np.array([pocket.start, pocket.end]).tobytes() + np.asarray(pocket.chord).tobytes()
    found = ids.get(key)
    if found is None:
        found = len(pockets)
        ids[key] = found
        pockets.append(pocket)
    return found


def _tree_distances(route: Route) -> FloatArray:
    """(N, N) tree distances between route vertices (N is small after simplification)."""
    n = route.n_vertices
    if len(route.edges) == 0:
        return np.zeros((n, n))
    e = route.edges
    graph = coo_matrix((route.edge_lengths, (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    return shortest_path(graph, method="D", directed=False)


def _visible_pieces(
    vis: Any, pa: FloatArray, pb: FloatArray, lo: float, hi: float
) -> list[tuple[float, float]]:
    """Parameter ranges of [pa + lo (pb - pa), pa + hi (pb - pa)] inside ``vis``."""
    piece = shapely.LineString([pa + lo * (pb - pa), pa + hi * (pb - pa)])
    if hi - lo <= 1e-15:
        piece = shapely.Point(pa + lo * (pb - pa))
    out = []
    for part in shapely.get_parts(vis.intersection(piece)):
        coords = np.asarray(shapely.get_coordinates(part))
        if len(coords) == 0:
            continue
        t_ends = _edge_parameters(coords, pa, pb)
        out.append((float(t_ends.min()), float(t_ends.max())))
    return out


def _edge_parameters(coords: FloatArray, pa: FloatArray, pb: FloatArray) -> FloatArray:
    d = pb - pa
    len2 = float(d @ d)
    if len2 == 0.0:
        return np.zeros(len(coords))
    return np.clip((coords - pa) @ d / len2, 0.0, 1.0)
