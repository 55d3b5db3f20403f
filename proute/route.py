"""The route: one tree data model for every stage (SPEC.md section 6).

A :class:`Route` is an undirected tree drawn with straight edges inside P. Some vertices
are *coverage points* (one on each essential cut, placed by Algorithm 1) and some are
*representative points* p(v) (one per reflex vertex the route sees, in R(v)). Stages
(rrt, pruned, simplified, refined) produce new Route values; a Route is never mutated.

:class:`TreeIndex` answers the path queries of SPEC.md section 6 (gamma_ij, L_ij) in
O(depth) after an O(N) rooting pass.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["Representative", "Route", "TreeIndex", "edge_index"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class Representative:
    """A representative point p(v) of reflex vertex v (SPEC.md section 6).

    Attributes
    ----------
    reflex_vertex
        Index of v in the polygon.
    vertex
        Index of p(v) in :attr:`Route.vertices`.
    cut
        Id of the essential cut p(v) lies on (its coverage point), or None.
    """

    reflex_vertex: int
    vertex: int
    cut: int | None = None


@dataclass(frozen=True, eq=False)
class Route:
    """A tree route with its coverage and representative points.

    Attributes
    ----------
    vertices
        (N, 2) float64 positions.
    edges
        (E, 2) int64 vertex index pairs; E = N - 1 for a tree (0 for a single point).
    coverage
        Mapping essential-cut id -> vertex index of its coverage point.
    representatives
        One :class:`Representative` per reflex vertex the route sees.
    """

    vertices: FloatArray
    edges: IntArray
    coverage: Mapping[int, int] = field(default_factory=dict)
    representatives: tuple[Representative, ...] = ()

    def __post_init__(self) -> None:
        verts = np.array(self.vertices, dtype=np.float64).reshape(-1, 2)
        edges = np.array(self.edges, dtype=np.int64).reshape(-1, 2)
        verts.setflags(write=False)
        edges.setflags(write=False)
        object.__setattr__(self, "vertices", verts)
        object.__setattr__(self, "edges", edges)
        object.__setattr__(self, "coverage", dict(self.coverage))

    @property
    def n_vertices(self) -> int:
        """Number of vertices."""
        return len(self.vertices)

    @cached_property
    def edge_lengths(self) -> FloatArray:
        """Euclidean length of every edge."""
        if len(self.edges) == 0:
            return np.zeros(0)
        d = self.vertices[self.edges[:, 1]] - self.vertices[self.edges[:, 0]]
        return np.hypot(d[:, 0], d[:, 1])

    @property
    def length(self) -> float:
        """Total length of the tree."""
        return float(self.edge_lengths.sum())

    @cached_property
    def degrees(self) -> IntArray:
        """Degree of every vertex."""
        return np.bincount(self.edges.ravel(), minlength=self.n_vertices).astype(np.int64)

    @cached_property
    def protected(self) -> frozenset[int]:
        """Vertices that pruning and simplification never remove (SPEC.md section 6)."""
        return frozenset(self.coverage.values()) | frozenset(r.vertex for r in self.representatives)

    @cached_property
    def index(self) -> TreeIndex:
        """Path queries on this tree."""
        return TreeIndex(self.n_vertices, self.edges, self.edge_lengths)

    def segments(self) -> FloatArray:
        """(E, 2, 2) array of edge segments."""
        return np.stack([self.vertices[self.edges[:, 0]], self.vertices[self.edges[:, 1]]], axis=1)

    def with_representatives(self, representatives: Iterable[Representative]) -> Route:
        """A copy with another representative list."""
        return Route(self.vertices, self.edges, self.coverage, tuple(representatives))

    def with_vertices(self, vertices: Any) -> Route:
        """A copy with moved vertices (same topology; used by the refiner)."""
        return Route(
            np.asarray(vertices, dtype=float), self.edges, self.coverage, self.representatives
        )

    def relabel(self, keep: IntArray | list[int]) -> Route:
        """The subtree on the vertices ``keep`` (in that order), dropping other edges."""
        keep_arr = np.asarray(keep, dtype=np.int64)
        new_id = -np.ones(self.n_vertices, dtype=np.int64)
        new_id[keep_arr] = np.arange(len(keep_arr))
        e = new_id[self.edges] if len(self.edges) else np.zeros((0, 2), dtype=np.int64)
        e = e[(e >= 0).all(axis=1)] if len(e) else e
        coverage = {c: int(new_id[v]) for c, v in self.coverage.items() if new_id[v] >= 0}
        reps = tuple(
            Representative(r.reflex_vertex, int(new_id[r.vertex]), r.cut)
            for r in self.representatives
            if new_id[r.vertex] >= 0
        )
        return Route(self.vertices[keep_arr], e, coverage, reps)


def edge_index(edges: Any) -> dict[tuple[int, int], int]:
    """The edge-id map of a tree: ``(min(a, b), max(a, b)) -> e`` for every edge e = (a, b).

    The one copy of it (issue 14): the speed table, tracking and the refiner turn tree
    paths (vertex sequences, :meth:`TreeIndex.path`) into edge ids with it.

    Parameters
    ----------
    edges
        (E, 2) vertex index pairs (:attr:`Route.edges`).
    """
    pairs = edges.tolist() if hasattr(edges, "tolist") else edges
    return {(min(a, b), max(a, b)): e for e, (a, b) in enumerate(pairs)}


class TreeIndex:
    """Rooted view of a tree for path queries (SPEC.md section 6: gamma_ij, L_ij).

    Parameters
    ----------
    n
        Number of vertices.
    edges
        (E, 2) vertex pairs forming a tree (or a forest; paths across components raise).
    lengths
        (E,) edge lengths.
    """

    def __init__(self, n: int, edges: IntArray, lengths: FloatArray) -> None:
        self.n = n
        adjacency: list[list[tuple[int, float]]] = [[] for _ in range(n)]
        for (a, b), w in zip(edges.tolist(), lengths.tolist(), strict=True):
            adjacency[a].append((b, w))
            adjacency[b].append((a, w))
        self.adjacency = adjacency
        self.parent = -np.ones(n, dtype=np.int64)
        self.depth = np.zeros(n, dtype=np.int64)
        self.dist = np.zeros(n, dtype=np.float64)
        self.component = -np.ones(n, dtype=np.int64)
        for root in range(n):
            if self.component[root] >= 0:
                continue
            self.component[root] = root
            queue = deque([root])
            while queue:
                a = queue.popleft()
                for b, w in adjacency[a]:
                    if self.component[b] < 0:
                        self.component[b] = root
                        self.parent[b] = a
                        self.depth[b] = self.depth[a] + 1
                        self.dist[b] = self.dist[a] + w
                        queue.append(b)

    def lca(self, a: int, b: int) -> int:
        """Lowest common ancestor of a and b."""
        if self.component[a] != self.component[b]:
            raise ValueError(f"vertices {a} and {b} are not connected")
        depth, parent = self.depth, self.parent
        while depth[a] > depth[b]:
            a = int(parent[a])
        while depth[b] > depth[a]:
            b = int(parent[b])
        while a != b:
            a, b = int(parent[a]), int(parent[b])
        return a

    def path_length(self, a: int, b: int) -> float:
        """L_ab: length of the tree path between vertices a and b."""
        c = self.lca(a, b)
        return float(self.dist[a] + self.dist[b] - 2.0 * self.dist[c])

    def path(self, a: int, b: int) -> list[int]:
        """Vertex sequence of the tree path gamma_ab from a to b."""
        c = self.lca(a, b)
        up: list[int] = []
        x = a
        while x != c:
            up.append(x)
            x = int(self.parent[x])
        down: list[int] = []
        x = b
        while x != c:
            down.append(x)
            x = int(self.parent[x])
        return [*up, c, *reversed(down)]
