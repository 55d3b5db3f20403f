"""The frozen core of the environment: the boundary of P and its predicates (SPEC.md 0-2).

:class:`Boundary` is the bottom layer of :mod:`proute.geometry` (issue 14): the
validated vertices, the tolerance ``eps``, arc positions, boundary chains and pockets,
reflex vertices and their wedges, point and segment predicates and the compiled ray
shooter. It imports nothing of the geometry above it (cuts, visibility, shadows,
geodesic, the :class:`~proute.geometry.Environment` facade); they import it.

Caches: a boundary is immutable (a frozen dataclass; ``__setattr__`` raises). What it
derives from its own data alone (reflex vertices, the ray shooter, the shapely shape)
is a :func:`functools.cached_property`, i.e. a declared field filled on first use; the
data of the layers above is cached by the facade, never set on it from elsewhere.

Boundary positions
------------------
A point on the boundary is located by its *arc position* ``s`` in ``[0, perimeter)``:
the CCW arc length from vertex 0. A pocket (SPEC.md section 1) is the chord plus one
boundary chain; we store the chain as the CCW interval ``[start, end]`` of arc positions
(it may wrap through 0), so pocket inclusion is interval inclusion.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray

from proute.geometry import predicates, sight
from proute.geometry.polygon import normalize_polygon
from proute.jit import njit

__all__ = ["Boundary", "Pocket"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Pocket:
    """One side of a chord: the chord [chord[0], chord[1]] plus a boundary chain.

    Attributes
    ----------
    start, end
        The chain as a CCW interval of arc positions (SPEC.md section 1). For a cut's
        pocket the chain is trimmed of end pieces that lie on the chord's line (walls
        the cut runs along, see :func:`proute.geometry.cuts.chain_core`): the region is
        the same, but the ring stays simple and equal regions get equal intervals.
    chord
        (2, 2) array: the chord's endpoints (for a cut: reflex vertex, hit point).
    ring
        (m, 2) CCW ring of the region: the chain's points from ``start`` to ``end``
        (closing it runs along the chord's line).
    """

    start: float
    end: float
    chord: FloatArray
    ring: FloatArray = field(repr=False)


@dataclass(frozen=True, eq=False, init=False, repr=False)
class Boundary:
    """A validated simple polygon: its boundary, tolerance and predicates (frozen).

    Parameters
    ----------
    vertices
        The outer ring as ``[x, y]`` pairs (CW or CCW, closing vertex optional) or a
        GeoJSON Polygon mapping. See :func:`proute.geometry.polygon.normalize_polygon`.

    Raises
    ------
    InvalidPolygon
        When the input is not a simple polygon; the message names the defect.

    Notes
    -----
    Tolerance: ``eps = 1e-9 * diam(P)`` (SPEC.md section 0). ``eq=False``: boundaries
    (and environments) compare and hash by identity, as the caches keyed by them expect.
    """

    vertices: FloatArray
    n: int
    starts: FloatArray
    ends: FloatArray
    bounds: tuple[float, float, float, float]
    diam: float
    eps: float
    edge_lengths: FloatArray
    cumulative: FloatArray
    perimeter: float

    def __init__(self, vertices: Any) -> None:
        # a frozen dataclass with its own __init__ (the input is normalised first):
        # fields are set once here, through object.__setattr__
        init = object.__setattr__
        verts = normalize_polygon(vertices)
        init(self, "vertices", verts)
        init(self, "n", len(verts))
        init(self, "starts", verts)
        ends = np.roll(verts, -1, axis=0)
        ends.setflags(write=False)
        init(self, "ends", ends)
        lo, hi = verts.min(axis=0), verts.max(axis=0)
        init(self, "bounds", (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])))
        diam = float(np.hypot(*(hi - lo)))
        init(self, "diam", diam)
        init(self, "eps", 1e-9 * diam)
        edge_lengths = np.hypot(*(ends - verts).T)
        init(self, "edge_lengths", edge_lengths)
        cumulative = np.concatenate(([0.0], np.cumsum(edge_lengths)))
        init(self, "cumulative", cumulative)
        init(self, "perimeter", float(cumulative[-1]))

    def __repr__(self) -> str:
        return f"{type(self).__name__}(n={self.n}, reflex={len(self.reflex_vertices)})"

    # ------------------------------------------------------------------ rings
    @cached_property
    def rings(self) -> tuple[tuple[int, int], ...]:
        """``(start, stop)`` index range of each ring: one, the outer ring ``(0, n)``.

        The ring layout of :class:`proute.geometry.holes.HoledEnvironment` (issue 19),
        so that code shared with polygons with holes reads it from either.
        """
        return ((0, self.n),)

    @cached_property
    def next_vertex(self) -> NDArray[np.int64]:
        """(n,) the successor of each vertex on its ring: ``(k + 1) % n`` (issue 19)."""
        out = (np.arange(self.n, dtype=np.int64) + 1) % self.n
        out.setflags(write=False)
        return out

    @cached_property
    def prev_vertex(self) -> NDArray[np.int64]:
        """(n,) the predecessor of each vertex on its ring: ``(k - 1) % n`` (issue 19)."""
        out = (np.arange(self.n, dtype=np.int64) - 1) % self.n
        out.setflags(write=False)
        return out

    # ------------------------------------------------------------------ predicates
    @cached_property
    def shape(self) -> shapely.Polygon:
        """The polygon as a prepared shapely geometry (for oracles and clipping)."""
        poly = shapely.Polygon(self.vertices)
        shapely.prepare(poly)
        return poly

    def contains_points(self, points: Any) -> NDArray[np.bool_]:
        """Closed, tolerant point-in-P for an (m, 2) array."""
        return predicates.points_in_polygon(
            np.asarray(points, dtype=float), self.starts, self.ends, self.eps
        )

    def contains_point(self, point: Any) -> bool:
        """Closed, tolerant point-in-P."""
        return bool(self.contains_points(np.asarray(point, dtype=float)[None, :])[0])

    def segment_in_polygon(self, a: Any, b: Any) -> bool:
        """Whether the closed segment [a, b] lies in P: the LOS predicate (SPEC.md 0).

        The closed-P meaning of :mod:`proute.geometry.sight`
        (:func:`~proute.geometry.sight.segment_in_polygon`).
        """
        return sight.segment_in_polygon(self, a, b)

    def sees(self, a: Any, b: Any) -> bool:
        """Line of sight between two points of P (alias of :meth:`segment_in_polygon`)."""
        return self.segment_in_polygon(a, b)

    def ray_exit(
        self, origin: Any, direction: Any, stop_side: int = 0
    ) -> tuple[FloatArray, float] | None:
        """End of a ray from a point of P (exit, or a contact from ``stop_side``).

        See :func:`predicates.ray_exit`: ``stop_side`` is the side (+1 left, -1 right of
        the ray) of the region the resulting chord bounds.
        """
        return self._ray_shooter.shoot(
            np.asarray(origin, dtype=float), np.asarray(direction, dtype=float), stop_side
        )

    def ray_exits(
        self, origins: Any, directions: Any, stop_sides: Any
    ) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
        """:meth:`ray_exit` of every ray ``(origins[i], directions[i], stop_sides[i])``,
        in one compiled pass: (points, wheres, ends) as
        :meth:`predicates.RayShooter.shoot_many` returns them (the cuts, issue 15).
        """
        return self._ray_shooter.shoot_many(origins, directions, stop_sides)

    @cached_property
    def _ray_shooter(self) -> predicates.RayShooter:
        """The compiled :func:`predicates.ray_exit` with this polygon's edges (issue 15)."""
        return predicates.RayShooter(self.starts, self.ends, self.eps, self.diam)

    # ------------------------------------------------------------ boundary positions
    def arc_position(self, where: float) -> float:
        """Arc position of the boundary location ``edge_index + parameter``."""
        k = int(np.floor(where)) % self.n
        frac = where - np.floor(where)
        return float(self.cumulative[k] + frac * self.edge_lengths[k])

    def arc_position_of_point(self, point: Any) -> float:
        """Arc position of the boundary point nearest to ``point``."""
        p = np.asarray(point, dtype=float)
        d = predicates.point_segment_distance(p[None, :], self.starts, self.ends)[0]
        k = int(np.argmin(d))
        e = self.ends[k] - self.starts[k]
        t = float(np.clip((p - self.starts[k]) @ e / (e @ e), 0.0, 1.0))
        return float(self.cumulative[k] + t * self.edge_lengths[k]) % self.perimeter

    def point_at(self, s: float) -> FloatArray:
        """The boundary point at arc position ``s`` (taken modulo the perimeter)."""
        s = s % self.perimeter
        k = int(np.searchsorted(self.cumulative, s, side="right") - 1)
        k = min(max(k, 0), self.n - 1)
        frac = (s - self.cumulative[k]) / self.edge_lengths[k]
        return self.starts[k] + frac * (self.ends[k] - self.starts[k])

    def chain_length(self, start: float, end: float) -> float:
        """Length of the CCW chain from ``start`` to ``end``."""
        return float((end - start) % self.perimeter)

    def chain_ring(self, start: float, end: float) -> FloatArray:
        """Points of the CCW boundary chain from ``start`` to ``end``, endpoints included.

        Closing the ring (end back to start) adds the chord: the result is the ring of
        the region bounded by the chain and the chord.
        """
        length = self.chain_length(start, end)
        inner = self._chain_inner(start, length)
        return np.vstack(
            [self.point_at(start)[None, :], self.vertices[inner], self.point_at(end)[None, :]]
        )

    def _chain_inner(self, start: float, length: float) -> NDArray[np.intp]:
        """The vertices strictly inside the chain of ``length`` from ``start``, CCW order.

        That is ``inner[argsort(offsets[inner])]`` for the offsets ``(cumulative - start)
        % perimeter`` of the vertices with ``eps < offset < length - eps``: compiled
        (:func:`_chain_inner_kernel`, the offsets are a rotation of an increasing
        sequence, so no sort), with the numpy form where the rotated offsets are not
        strictly increasing (ties, which the sort would order arbitrarily).
        """
        inner, ok = _chain_inner_kernel(
            self.cumulative, float(start), float(length), self.eps, self.perimeter
        )
        if ok:
            return inner
        offsets = (self.cumulative[:-1] - start) % self.perimeter
        inner = np.nonzero((offsets > self.eps) & (offsets < length - self.eps))[0]
        return inner[np.argsort(offsets[inner])]

    def make_pocket(self, start: float, end: float, chord: Any) -> Pocket:
        """A :class:`Pocket` for the CCW chain ``[start, end]`` closed by ``chord``."""
        chord_arr = np.asarray(chord, dtype=float).reshape(2, 2)
        return Pocket(
            start=float(start % self.perimeter),
            end=float(end % self.perimeter),
            chord=chord_arr,
            ring=self.chain_ring(start, end),
        )

    # ------------------------------------------------------- reflex vertices (§1)
    @cached_property
    def reflex_vertices(self) -> tuple[int, ...]:
        """Indices of reflex vertices (interior angle > pi beyond tolerance), SPEC.md 1."""
        prev = np.roll(self.vertices, 1, axis=0)
        nxt = self.ends
        a = self.vertices - prev
        b = nxt - self.vertices
        turn = predicates.cross2(a, b) / (np.hypot(*a.T) * np.hypot(*b.T))
        # a sine threshold, scale-free; collinear vertices (angle pi) are not reflex
        return tuple(int(k) for k in np.nonzero(turn < -1e-9)[0])

    # ------------------------------------------------------- star region wedge (§2)
    def wedge_directions(self, k: int) -> tuple[FloatArray, FloatArray]:
        """Unit directions of C+(v_k) and C-(v_k): the rays bounding R(v_k)'s wedge."""
        v = self.vertices[k]
        d_plus = v - self.vertices[k - 1]
        d_minus = v - self.vertices[(k + 1) % self.n]
        return d_plus / np.hypot(*d_plus), d_minus / np.hypot(*d_minus)

    def in_wedge(self, k: int, points: Any) -> NDArray[np.bool_]:
        """Whether points lie in the closed wedge of R(v_k) (cone of C+ and C- at v_k)."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        d_plus, d_minus = self.wedge_directions(k)
        rel = pts - self.vertices[k]
        # the wedge is convex (angle < pi); as the polygon is CCW, C- lies clockwise... so
        # orient the two half-planes by the cone's bisector.
        mid = d_plus + d_minus
        s1 = predicates.cross2(d_plus[None, :], rel)
        s2 = predicates.cross2(d_minus[None, :], rel)
        sign1 = np.sign(predicates.cross2(d_plus, mid))
        sign2 = np.sign(predicates.cross2(d_minus, mid))
        tol = self.eps * np.maximum(1.0, np.hypot(*rel.T) / self.diam)
        return (s1 * sign1 >= -tol) & (s2 * sign2 >= -tol)


@njit
def _chain_inner_kernel(cumulative, start, length, eps, perimeter):  # type: ignore[no-untyped-def]
    """(inner, ok): Boundary._chain_inner's vertices in CCW order, ok False on a tie.

    For 0 <= start < perimeter the offsets ``(cumulative - start) % perimeter`` are
    ``d = cumulative - start`` from the first vertex at or after start on and ``d +
    perimeter`` before it (numpy's %: fmod, then + perimeter for a negative d), a
    non-decreasing rotation: a binary search finds where it starts and the chain's
    vertices are one run of it, so the cost is the chain's length, not n. Otherwise
    every offset is computed.
    """
    n = cumulative.shape[0] - 1
    if not (0.0 <= start < perimeter):
        return _chain_inner_scan(cumulative, start, length, eps, perimeter)
    lo = 0
    hi = n
    while lo < hi:  # first vertex with cumulative >= start
        mid = (lo + hi) // 2
        if cumulative[mid] >= start:
            hi = mid
        else:
            lo = mid + 1
    out = np.empty(n, np.intp)
    m = 0
    last = -np.inf
    for j in range(n):
        k = (lo + j) % n
        d = cumulative[k] - start
        off = d if d >= 0.0 else d + perimeter
        if not off < length - eps:
            break
        if off > eps:
            if m > 0 and not off > last:
                return out[:m], False
            out[m] = k
            m += 1
            last = off
    return out[:m], True


@njit
def _chain_inner_scan(cumulative, start, length, eps, perimeter):  # type: ignore[no-untyped-def]
    """:func:`_chain_inner_kernel` by computing every offset (any start)."""
    n = cumulative.shape[0] - 1
    offsets = np.empty(n)
    idx = np.empty(n, np.intp)
    m = 0
    first = 0
    for k in range(n):
        off = (cumulative[k] - start) % perimeter
        if off > eps and off < length - eps:
            offsets[m] = off
            idx[m] = k
            if off < offsets[first]:
                first = m
            m += 1
    out = np.empty(m, np.intp)
    for j in range(m):
        out[j] = idx[(first + j) % m]
        if j > 0 and not offsets[(first + j) % m] > offsets[(first + j - 1) % m]:
            return out, False
    return out, True
