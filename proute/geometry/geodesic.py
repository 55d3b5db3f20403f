"""Geodesic distances inside P: points, chords, pockets, regions (SPEC.md section 5).

:class:`GeodesicIndex` is built once per :class:`~proute.geometry.Environment` (reach it
as ``env.geodesic``). It holds the visibility graph of the reflex vertices and its
all-pairs shortest paths G; every distance is then a small minimisation over G.

Why only bitangent edges
------------------------
A shortest path in a simple polygon is a polyline that bends only at reflex vertices,
and at each bend both legs are *tangent* to P (the bend's polygon neighbours lie on one
side of each leg's line; :func:`proute.geometry.batch.tangent_mask`). So the graph keeps
only reflex pairs tangent at both ends, and a query point x only considers the reflex
vertices u whose leg [x, u] is tangent at u. This removes most candidates before any
line-of-sight test. Consequence: ``table[u, w]`` is the shortest path from u to w *through
which u and w are bends*, which is what every formula below needs; the distance from a
reflex vertex as a path's start is :meth:`GeodesicIndex.point_distance` from its position.

Distance to a chord
-------------------
SPEC.md section 5 says d(x, c) is the distance to the nearest point of the part of c that
x sees. That is only the straight candidate: a path that bends round a reflex vertex can
be shorter (x = (0, 5), a spike with tip u = (5, 6), chord x = 10: the nearest visible
point (10, 7) is at 10.198, the path x -> u -> (10, 6) is 10.099). We compute the exact
d(x, c) = min over y in c of d(x, y): the last leg of a shortest path to c starts at x or
at a reflex bend z and ends at an endpoint of c or at z's foot on c (if it ended where z's
view of c is cut off, the cutting vertex would be a later bend). So d(x, c) is the
minimum of the visible straight legs from x to {p, q, foot(x)} and of |x - u| + R_c(u)
over the reflex vertices u that x sees, where R_c(u) = min_w G(u, w) + h_c(w) and
h_c(w) is the shortest visible tangent leg from w to {p, q, foot(w)}. The vectors h_c and
R_c are cached per chord.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import shortest_path

from proute.errors import OutsidePolygon
from proute.geometry import predicates
from proute.geometry.batch import closest_pair, project_onto_segment, tangent_mask
from proute.geometry.core import Boundary, Pocket
from proute.geometry.sight import FanSight, grown_polygon, segments_in_grown
from proute.jit import njit

__all__ = ["ChordDistances", "GeodesicIndex", "reflex_visibility_graph"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: Entries kept per cache before it is cleared (a plan repeats a few hundred keys).
_CACHE_LIMIT = 65536
#: Up to this many untested legs, a point query tests them all in one batch.
_EAGER_LEGS = 48
#: First batch size of the lazy leg tests (doubles every round).
_LAZY_CHUNK = 16


@dataclass(eq=False)
class _PointSight:
    """A query point's tangent-leg candidates; ``status`` is 0 untested, 1 seen, -1 hidden."""

    point: FloatArray
    candidates: IntArray
    lengths: FloatArray
    status: NDArray[np.int8]


@dataclass(frozen=True)
class ChordDistances:
    """Per-chord distance vectors over the reflex vertices (SPEC.md section 5).

    Attributes
    ----------
    leg
        (r,) h_c: length of the shortest straight leg, tangent at the reflex vertex and
        inside P, from each reflex vertex to the chord; ``inf`` if it sees none.
    reach
        (r,) R_c: geodesic distance from each reflex vertex, taken as a bend of the path,
        to the chord: ``min_w G[u, w] + leg[w]``.
    """

    leg: FloatArray
    reach: FloatArray


def reflex_visibility_graph(
    points: FloatArray,
    before: FloatArray,
    after: FloatArray,
    grown: shapely.Polygon,
    eps: float,
) -> csr_matrix:
    """Visibility graph of the reflex vertices, bitangent edges only (SPEC.md section 5).

    Parameters
    ----------
    points
        (r, 2) reflex vertices.
    before, after
        (r, 2) their predecessors and successors on the boundary.
    grown
        P grown by ``eps`` (:func:`proute.geometry.batch.grown_polygon`).
    eps
        Length tolerance.

    Returns
    -------
    (r, r) sparse matrix, upper triangle, Euclidean edge lengths.
    """
    r = len(points)
    i, j = np.triu_indices(r, 1)
    tangent = tangent_mask(points[i], before[i], after[i], points[j], eps) & tangent_mask(
        points[j], before[j], after[j], points[i], eps
    )
    i, j = i[tangent], j[tangent]
    visible = segments_in_grown(grown, points[i], points[j])
    i, j = i[visible], j[visible]
    lengths = np.hypot(*(points[i] - points[j]).T)
    return coo_matrix((lengths, (i, j)), shape=(r, r)).tocsr()


class GeodesicIndex:
    """Shortest-path distances inside P, precomputed once (SPEC.md section 5).

    Parameters
    ----------
    env
        The polygon (the frozen core; an Environment is one). Build the index through
        ``env.geodesic`` (cached on the Environment).

    Attributes
    ----------
    reflex
        (r,) vertex indices of the reflex vertices (``env.reflex_vertices``).
    points
        (r, 2) their coordinates.
    graph
        (r, r) sparse bitangent visibility graph (upper triangle).
    table
        (r, r) G: shortest-path lengths in the graph (``inf`` if disconnected).

    Notes
    -----
    Caches: the reflex legs of every query point, the per-chord vectors
    (:class:`ChordDistances`), and chord-to-chord and pocket-to-pocket results. Each is
    cleared when it exceeds 65536 entries. Query points must lie in P; a query that
    finds no path raises :class:`~proute.errors.OutsidePolygon` when a point is outside.
    """

    def __init__(self, env: Boundary) -> None:
        self.env = env
        self.eps: float = env.eps
        self.reflex: IntArray = np.asarray(env.reflex_vertices, dtype=np.intp)
        self.points: FloatArray = env.vertices[self.reflex]
        self._before: FloatArray = env.vertices[self.reflex - 1]
        self._after: FloatArray = env.vertices[(self.reflex + 1) % env.n]
        self.grown: shapely.Polygon = grown_polygon(env.vertices, env.eps)
        #: Fans of segments from one point (the queries below): GEOS's booleans, faster.
        self.fan = FanSight(self.grown)
        self.graph: csr_matrix = reflex_visibility_graph(
            self.points, self._before, self._after, self.grown, self.eps
        )
        if len(self.reflex):
            self.table: FloatArray = shortest_path(self.graph, method="D", directed=False)
        else:
            self.table = np.zeros((0, 0))
        self._edge_before: FloatArray = self._before - self.points
        self._edge_after: FloatArray = self._after - self.points
        # contiguous columns (x, y of the points, before-edges, after-edges) for the
        # per-query kernel of small polygons and tracking's compiled pocket distances
        col = np.ascontiguousarray
        self._columns: tuple[
            FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray
        ] = (
            col(self.points[:, 0]),
            col(self.points[:, 1]),
            col(self._edge_before[:, 0]),
            col(self._edge_before[:, 1]),
            col(self._edge_after[:, 0]),
            col(self._edge_after[:, 1]),
        )
        self._sights: dict[bytes, _PointSight] = {}
        self._chords: dict[bytes, ChordDistances] = {}
        self._chord_pairs: dict[tuple[bytes, bytes], float] = {}
        self._pocket_pairs: dict[tuple[bytes, bytes], float] = {}
        self._chains: dict[bytes, tuple[float, float]] = {}

    def __repr__(self) -> str:
        return f"GeodesicIndex(reflex={len(self.reflex)}, edges={self.graph.nnz})"

    # ----------------------------------------------------------------- point to point
    def sees(self, a: Any, b: Any) -> bool:
        """Line of sight between a and b, with the index's batched predicate.

        The grown-P meaning of :mod:`proute.geometry.sight`, by the compiled fan
        (:func:`~proute.geometry.sight.sees_grown`).
        """
        return self.fan.sees_one(_point(a), _point(b))

    def point_legs(self, x: Any) -> tuple[IntArray, FloatArray]:
        """Reflex vertices that can be the first bend of a shortest path from x.

        Parameters
        ----------
        x
            (2,) a point of P.

        Returns
        -------
        (positions, lengths): positions into :attr:`reflex` of the reflex vertices u that
        x sees with the leg [x, u] tangent at u, and the leg lengths |x - u|. Cached by x.
        """
        sight = self._sight(_point(x))
        self._resolve(sight, np.nonzero(sight.status == 0)[0])
        seen = sight.status == 1
        return sight.candidates[seen], sight.lengths[seen]

    def point_legs_and_sight(
        self, x: Any, targets: FloatArray, reflex_slot: IntArray
    ) -> tuple[IntArray, FloatArray, NDArray[np.bool_]]:
        """:meth:`point_legs` and line of sight from x to ``targets``, in one batch.

        Parameters
        ----------
        x
            (2,) a point of P.
        targets
            (m, 2) points; the segment [x, target] is tested for each.
        reflex_slot
            (r,) per reflex vertex (position into :attr:`points`), the row of ``targets``
            holding its exact coordinates, or -1. An untested leg [x, u] whose u has a
            row reuses that row's answer (the same segment, so the same boolean) instead
            of being tested again.

        Returns
        -------
        (positions, lengths, seen): what :meth:`point_legs` returns, and (m,) whether x
        sees each target (:func:`~proute.geometry.batch.segments_in_polygon`).

        Notes
        -----
        Why: a tracking step needs both for a new intruder position, and one
        ``shapely.covers`` call instead of two saves a call's fixed cost (~4 us); the
        shared rows (chord ends that are reflex vertices) save ~1 us of GEOS per segment.
        """
        point = _point(x)
        sight = self._sight(point)
        which = np.nonzero(sight.status == 0)[0]
        slots = reflex_slot[sight.candidates[which]]
        shared = slots >= 0
        own = which[~shared]
        m = len(targets)
        ends = np.concatenate([targets, self.points[sight.candidates[own]]])
        seen = self.fan.sees(point, ends) if len(ends) else np.zeros(0, dtype=bool)
        sight.status[which[shared]] = np.where(seen[slots[shared]], 1, -1)
        sight.status[own] = np.where(seen[m:], 1, -1)
        legs = sight.status == 1
        return sight.candidates[legs], sight.lengths[legs], seen[:m]

    def point_distance(self, a: Any, b: Any) -> float:
        """Geodesic distance d(a, b) between two points of P (SPEC.md section 5).

        ``|a - b|`` if a sees b, else ``min |a - u| + G(u, w) + |w - b|`` over the first
        bends u of a and the last bends w of b (:meth:`point_legs`). Line of sight to the
        bends is tested lazily, nearest lower bound first, and stops once no untested
        bend can beat the best path found.

        Raises
        ------
        OutsidePolygon
            If a or b is not in P (detected when no path is found).
        """
        a, b = _point(a), _point(b)
        direct = math.hypot(b[0] - a[0], b[1] - a[1])
        if direct <= self.eps:
            return direct
        key_a, key_b = a.tobytes(), b.tobytes()
        if len(self.reflex) <= _EAGER_LEGS and key_a not in self._sights:
            if key_b not in self._sights:
                return self._small_distance(a, b, direct)
        sight_a, sight_b = self._sight(a), self._sight(b)
        unknown_a = np.nonzero(sight_a.status == 0)[0]
        unknown_b = np.nonzero(sight_b.status == 0)[0]
        if unknown_a.size + unknown_b.size <= _EAGER_LEGS:
            # small polygons: one batched test of [a, b] and every untested leg
            if self._resolve_with(sight_a, unknown_a, sight_b, unknown_b, a, b):
                return direct
            return self._best_via(a, b, sight_a, sight_b, lazy=False)
        if self.sees(a, b):
            return direct
        return self._best_via(a, b, sight_a, sight_b, lazy=True)

    def _small_distance(self, a: FloatArray, b: FloatArray, direct: float) -> float:
        """:meth:`point_distance` for few reflex vertices and uncached points: one batch."""
        pts = self.points
        px, py, bx, by, ax, ay = self._columns
        dx = np.subtract.outer((a[0], b[0]), px)  # (2, r)
        dy = np.subtract.outer((a[1], b[1]), py)
        s_before = dx * by - dy * bx
        s_after = dx * ay - dy * ax
        lengths = np.hypot(dx, dy)
        tol = self.eps * lengths
        keep = ~(((s_before > tol) & (s_after < -tol)) | ((s_before < -tol) & (s_after > tol)))
        cand_a, cand_b = np.flatnonzero(keep[0]), np.flatnonzero(keep[1])
        # the compiled fan's booleans are GEOS's (covers_segments, fan.py), cheaper
        if self.fan.sees_one(a, b):
            return direct
        via_a = cand_a[self.fan.sees(a, pts[cand_a])] if cand_a.size else cand_a
        via_b = cand_b[self.fan.sees(b, pts[cand_b])] if cand_b.size else cand_b
        if via_a.size == 0 or via_b.size == 0:
            return self._unreachable(a, b)
        via = lengths[0, via_a][:, None] + self.table[via_a][:, via_b] + lengths[1, via_b][None, :]
        result = float(via.min())
        return result if np.isfinite(result) else self._unreachable(a, b)

    def _best_via(
        self, a: FloatArray, b: FloatArray, sight_a: _PointSight, sight_b: _PointSight, lazy: bool
    ) -> float:
        """min over visible first bends u of a and last bends w of b of the path length."""
        if sight_a.candidates.size == 0 or sight_b.candidates.size == 0:
            return self._unreachable(a, b)
        # the path lengths via (u, w) are (|a - u| + G(u, w)) + |w - b|; the compiled
        # rounds (_via_bounds) compute them on the fly instead of gathering the
        # (|A|, |B|) matrix and reducing it three times per round (issue 15: that was
        # most of a query at 1000 vertices once the fan tested the legs)
        bound_a = np.empty(sight_a.candidates.size)
        bound_b = np.empty(sight_b.candidates.size)
        chunk = _LAZY_CHUNK
        while True:
            if lazy and (not (sight_a.status >= 0).any() or not (sight_b.status >= 0).any()):
                return self._unreachable(a, b)
            best = _via_bounds(
                sight_a.lengths,
                sight_b.lengths,
                sight_a.candidates,
                sight_b.candidates,
                self.table,
                sight_a.status,
                sight_b.status,
                bound_a,
                bound_b,
            )
            if not lazy:
                break
            todo_a = np.nonzero((sight_a.status == 0) & (bound_a < best))[0]
            todo_b = np.nonzero((sight_b.status == 0) & (bound_b < best))[0]
            if todo_a.size == 0 and todo_b.size == 0:
                break
            todo_a = todo_a[np.argsort(bound_a[todo_a])[:chunk]]
            todo_b = todo_b[np.argsort(bound_b[todo_b])[:chunk]]
            self._resolve_with(sight_a, todo_a, sight_b, todo_b)
            chunk *= 2
        if not (sight_a.status == 1).any() or not (sight_b.status == 1).any():
            return self._unreachable(a, b)
        result = float(best)
        return result if np.isfinite(result) else self._unreachable(a, b)

    def _sight(self, x: FloatArray) -> _PointSight:
        """The cached tangent-leg candidates of x, with their (lazily tested) visibility."""
        key = x.tobytes()
        hit = self._sights.get(key)
        if hit is not None:
            return hit
        # the contiguous columns of _small_distance: the same values as the strided
        # slices (self.points[:, 0], ...), without six slicing calls per new point
        px, py, bx, by, ax, ay = self._columns
        dx = x[0] - px
        dy = x[1] - py
        s_before = dx * by - dy * bx
        s_after = dx * ay - dy * ax
        lengths = np.hypot(dx, dy)
        tol = self.eps * lengths
        opposite = ((s_before > tol) & (s_after < -tol)) | ((s_before < -tol) & (s_after > tol))
        candidates = np.nonzero(~opposite)[0]
        sight = _PointSight(
            point=x,
            candidates=candidates,
            lengths=lengths[candidates],
            status=np.zeros(candidates.size, dtype=np.int8),
        )
        _store(self._sights, key, sight)
        return sight

    def _resolve(self, sight: _PointSight, which: IntArray) -> None:
        """Test line of sight from the sight's point to the candidates ``which``."""
        if which.size:
            seen = self.fan.sees(sight.point, self.points[sight.candidates[which]])
            sight.status[which] = np.where(seen, 1, -1)

    def _resolve_with(
        self,
        sight_a: _PointSight,
        which_a: IntArray,
        sight_b: _PointSight,
        which_b: IntArray,
        a: FloatArray | None = None,
        b: FloatArray | None = None,
    ) -> bool:
        """Test the legs of two sights (and [a, b] if given) in one batch.

        Returns whether a sees b (False when [a, b] was not asked).
        """
        # two fans (from a and from b) and [a, b]: the compiled fan gives GEOS's booleans
        # (covers_segments on the same segments, fan.py) 13-33x cheaper (issue 15)
        if which_a.size:
            seen_a = self.fan.sees(sight_a.point, self.points[sight_a.candidates[which_a]])
            sight_a.status[which_a] = np.where(seen_a, 1, -1)
        if which_b.size:
            seen_b = self.fan.sees(sight_b.point, self.points[sight_b.candidates[which_b]])
            sight_b.status[which_b] = np.where(seen_b, 1, -1)
        if a is None or b is None:  # [a, b] not asked
            return False
        return self.fan.sees_one(a, b)

    # ------------------------------------------------------------------ chords
    def chord_distances(self, chord: Any) -> ChordDistances:
        """The per-chord vectors h_c and R_c over the reflex vertices (cached by chord)."""
        c = _chord(chord)
        key = _chord_key(c)
        hit = self._chords.get(key)
        if hit is not None:
            return hit
        leg = self._reflex_legs_to_chord(c)
        if len(leg):
            reach = (self.table + leg[None, :]).min(axis=1)
        else:
            reach = leg.copy()
        data = ChordDistances(leg=leg, reach=reach)
        _store(self._chords, key, data)
        return data

    def point_to_chord(self, x: Any, chord: Any) -> float:
        """d(x, c) = min over y in chord c of d(x, y) (SPEC.md section 5, exact).

        Parameters
        ----------
        x
            (2,) a point of P.
        chord
            (2, 2) endpoints of a chord of P (a segment inside P).
        """
        x, c = _point(x), _chord(chord)
        direct = float(self._straight_to_chord(x[None, :], c)[0])
        nearest = float(np.hypot(*(project_onto_segment(x[None, :], c[0], c[1])[0] - x)))
        if direct <= nearest + self.eps:  # the Euclidean lower bound is attained
            return direct
        positions, lengths = self.point_legs(x)
        if positions.size:
            direct = min(direct, float((lengths + self.chord_distances(c).reach[positions]).min()))
        return direct if np.isfinite(direct) else self._unreachable(x, c[0])

    def reflex_to_chord(self, k: int, chord: Any) -> float:
        """d(v_k, c) for the polygon vertex ``k`` (normally reflex) and a chord c.

        The exact distance with v_k as the path's start (see the module notes); the
        cached vector of bend distances is :meth:`chord_distances` ``.reach``.
        """
        return self.point_to_chord(self.env.vertices[int(k) % self.env.n], chord)

    def chord_to_chord(self, chord1: Any, chord2: Any) -> float:
        """Geodesic distance between two chords of P (SPEC.md section 5).

        0 if they touch; the Euclidean closest distance if that pair sees each other;
        otherwise ``min_u h_1(u) + R_2(u)`` over reflex vertices u (u = w allowed, as G
        has a zero diagonal), together with the straight legs from either chord's
        endpoints to the other chord. Those legs are a cheap safeguard for parallel
        chords, whose closest pair is not unique (the one tested may be hidden while
        another is visible; the reflex term also covers that case, since the visible
        closest pairs end where one grazes a reflex vertex). Cached by the unordered pair.
        """
        c1, c2 = _chord(chord1), _chord(chord2)
        k1, k2 = _chord_key(c1), _chord_key(c2)
        key = (k1, k2) if k1 <= k2 else (k2, k1)
        hit = self._chord_pairs.get(key)
        if hit is not None:
            return hit
        result = self._chord_to_chord(c1, c2)
        _store(self._chord_pairs, key, result)
        return result

    # ----------------------------------------------------------------- pockets, regions
    def pockets_intersect(self, pocket1: Pocket, pocket2: Pocket) -> bool:
        """Whether two closed pockets meet: their chains overlap or their chords touch.

        A pocket is bounded by its chord and the boundary chain between the chord's
        endpoints. If those chains are disjoint and the chords do not meet, neither pocket
        reaches into the other (it would have to contain the other's chain). The chain used
        is the full one between the chord's endpoints: a cut's :attr:`Pocket.start` and
        ``end`` may be trimmed of walls lying on the chord (environment ``chain_core``).
        """
        perimeter = self.env.perimeter
        start1, end1 = self._full_chain(pocket1)
        start2, end2 = self._full_chain(pocket2)
        if _arc_contains(start1, end1, start2, perimeter, self.eps) or _arc_contains(
            start2, end2, start1, perimeter, self.eps
        ):
            return True
        c1, c2 = _chord(pocket1.chord), _chord(pocket2.chord)
        return closest_pair(c1[0], c1[1], c2[0], c2[1])[0] <= self.eps

    def _full_chain(self, pocket: Pocket) -> tuple[float, float]:
        """The CCW arc between the chord's endpoints that holds the pocket's chain."""
        key = _pocket_key(pocket)
        hit = self._chains.get(key)
        if hit is not None:
            return hit
        chord = _chord(pocket.chord)
        perimeter = self.env.perimeter
        s0 = self.env.arc_position_of_point(chord[0])
        s1 = self.env.arc_position_of_point(chord[1])
        middle = pocket.start + 0.5 * ((pocket.end - pocket.start) % perimeter)
        chain = (s0, s1) if _arc_contains(s0, s1, middle, perimeter, 0.0) else (s1, s0)
        _store(self._chains, key, chain)
        return chain

    def pocket_distance(self, pocket1: Pocket, pocket2: Pocket) -> float:
        """d(pocket1, pocket2): 0 if the closed pockets meet, else chord to chord (§5, §7)."""
        k1, k2 = _pocket_key(pocket1), _pocket_key(pocket2)
        key = (k1, k2) if k1 <= k2 else (k2, k1)
        hit = self._pocket_pairs.get(key)
        if hit is not None:
            return hit
        if self.pockets_intersect(pocket1, pocket2):
            result = 0.0
        else:
            result = self.chord_to_chord(pocket1.chord, pocket2.chord)
        _store(self._pocket_pairs, key, result)
        return result

    def point_in_pocket(self, x: Any, pocket: Pocket) -> bool:
        """Whether x lies in the closed pocket (tolerance ``eps``)."""
        ring = pocket.ring
        inside = predicates.points_in_polygon(
            _point(x)[None, :], ring, np.roll(ring, -1, axis=0), self.eps
        )
        return bool(inside[0])

    def point_to_pocket(self, x: Any, pocket: Pocket) -> float:
        """d(x, pocket): 0 inside the closed pocket, else d(x, chord) (SPEC.md section 5)."""
        if self.point_in_pocket(x, pocket):
            return 0.0
        return self.point_to_chord(x, pocket.chord)

    def region_distance(self, region1: Sequence[Pocket], region2: Sequence[Pocket]) -> float:
        """Distance between two regions, each a union of 0, 1 or 2 pockets (SPEC.md 5, 7).

        The minimum of :meth:`pocket_distance` over the pieces. An empty region is at
        distance ``inf`` from everything, so that v'_ij = L_ij / D_ij = 0 for it, as
        SPEC.md section 7 prescribes.
        """
        best = np.inf
        for pocket1 in region1:
            for pocket2 in region2:
                best = min(best, self.pocket_distance(pocket1, pocket2))
                if best == 0.0:
                    return 0.0
        return float(best)

    def point_to_region(self, x: Any, region: Sequence[Pocket]) -> float:
        """d(x, region) for a union of 0, 1 or 2 pockets; ``inf`` if the region is empty."""
        best = np.inf
        for pocket in region:
            best = min(best, self.point_to_pocket(x, pocket))
        return float(best)

    # ------------------------------------------------------------------ internals
    def _chord_to_chord(self, c1: FloatArray, c2: FloatArray) -> float:
        gap, y1, y2 = closest_pair(c1[0], c1[1], c2[0], c2[1])
        if gap <= self.eps or self.sees(y1, y2):
            return gap
        best = float(
            min(self._straight_to_chord(c1, c2).min(), self._straight_to_chord(c2, c1).min())
        )
        if len(self.reflex):
            via = self.chord_distances(c1).leg + self.chord_distances(c2).reach
            best = min(best, float(via.min()))
        return best if np.isfinite(best) else self._unreachable(c1[0], c2[0])

    def _straight_to_chord(self, xs: FloatArray, c: FloatArray) -> FloatArray:
        """Per point: the shortest straight leg inside P to {p, q, foot} of chord c."""
        targets = _chord_targets(xs, c)  # (3, m, 2)
        starts = np.broadcast_to(xs, targets.shape)
        lengths = np.hypot(targets[..., 0] - starts[..., 0], targets[..., 1] - starts[..., 1])
        visible = segments_in_grown(
            self.grown, starts.reshape(-1, 2), targets.reshape(-1, 2)
        ).reshape(lengths.shape)
        return np.where(visible, lengths, np.inf).min(axis=0)

    def _reflex_legs_to_chord(self, c: FloatArray) -> FloatArray:
        """h_c: per reflex vertex, the shortest visible leg tangent at it to {p, q, foot}."""
        r = len(self.points)
        if r == 0:
            return np.zeros(0)
        targets = _chord_targets(self.points, c)  # (3, r, 2)
        starts = np.broadcast_to(self.points, targets.shape)
        lengths = np.hypot(targets[..., 0] - starts[..., 0], targets[..., 1] - starts[..., 1])
        tangent = np.stack(
            [tangent_mask(self.points, self._before, self._after, t, self.eps) for t in targets]
        )
        tangent |= lengths <= self.eps  # a reflex vertex on the chord is at distance 0
        rows, cols = np.nonzero(tangent)
        visible = segments_in_grown(self.grown, starts[rows, cols], targets[rows, cols])
        legs = np.full(lengths.shape, np.inf)
        legs[rows[visible], cols[visible]] = lengths[rows[visible], cols[visible]]
        return legs.min(axis=0)

    def _unreachable(self, *points: FloatArray) -> float:
        """No path found: name an outside point, else report ``inf`` (not expected in P)."""
        for p in points:
            if not self.env.contains_point(p):
                raise OutsidePolygon(
                    f"point ({p[0]:.9g}, {p[1]:.9g}) is not in the polygon",
                    point=[float(p[0]), float(p[1])],
                )
        return float("inf")


@njit
def _via_bounds(la, lb, ca, cb, table, status_a, status_b, bound_a, bound_b):  # type: ignore[no-untyped-def]
    """One round of GeodesicIndex._best_via: the best path over seen legs, and bounds.

    ``via[u, w] = (la[u] + table[ca[u], cb[w]]) + lb[w]`` (the numpy form's operations).
    Fills ``bound_a[u]`` with the least ``via[u, w]`` over the legs w of b not known
    hidden (status >= 0), for u not known hidden (``inf`` otherwise), ``bound_b``
    likewise, and returns the least ``via`` over the pairs of seen legs (status 1), or
    ``inf``.
    """
    bound_a[:] = np.inf
    bound_b[:] = np.inf
    best = np.inf
    for u in range(ca.shape[0]):
        if status_a[u] < 0:
            continue
        row = table[ca[u]]
        lu = la[u]
        low = np.inf
        for w in range(cb.shape[0]):
            if status_b[w] < 0:
                continue
            v = (lu + row[cb[w]]) + lb[w]
            if v < low:
                low = v
            if v < bound_b[w]:
                bound_b[w] = v
            if status_a[u] == 1 and status_b[w] == 1 and v < best:
                best = v
        bound_a[u] = low
    return best


def _point(x: Any) -> FloatArray:
    arr = np.asarray(x, dtype=float)
    return arr if arr.shape == (2,) else arr.reshape(2)


def _chord(chord: Any) -> FloatArray:
    return np.asarray(chord, dtype=float).reshape(2, 2)


def _chord_key(c: FloatArray) -> bytes:
    """Orientation-free cache key of a chord."""
    first, second = (c[0], c[1]) if tuple(c[0]) <= tuple(c[1]) else (c[1], c[0])
    return first.tobytes() + second.tobytes()


def _pocket_key(pocket: Pocket) -> bytes:
    return np.array([pocket.start, pocket.end]).tobytes() + _chord_key(_chord(pocket.chord))


def _chord_targets(xs: FloatArray, c: FloatArray) -> FloatArray:
    """(3, m, 2): the candidate last-leg ends p, q and foot(x) on chord c, per point."""
    m = len(xs)
    return np.stack(
        [
            np.broadcast_to(c[0], (m, 2)),
            np.broadcast_to(c[1], (m, 2)),
            project_onto_segment(xs, c[0], c[1]),
        ]
    )


def _arc_contains(start: float, end: float, s: float, perimeter: float, eps: float) -> bool:
    """Whether arc position ``s`` lies on the closed CCW arc from ``start`` to ``end``."""
    length = (end - start) % perimeter
    offset = (s - start) % perimeter
    return bool(offset <= length + eps or offset >= perimeter - eps)


def _store(cache: dict[Any, Any], key: Any, value: Any) -> None:
    if len(cache) >= _CACHE_LIMIT:
        cache.clear()
    cache[key] = value
