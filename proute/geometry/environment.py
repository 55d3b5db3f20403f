"""The environment P and everything derived from it once (SPEC.md sections 0-2).

:class:`Environment` validates the polygon, then lazily computes and caches the derived
data every later stage needs: reflex vertices, cuts with their pockets, essential cuts,
star regions, and (through the sibling modules) visibility, shadows and geodesics.

Boundary positions
------------------
A point on the boundary is located by its *arc position* ``s`` in ``[0, perimeter)``:
the CCW arc length from vertex 0. A pocket (SPEC.md section 1) is the chord plus one
boundary chain; we store the chain as the CCW interval ``[start, end]`` of arc positions
(it may wrap through 0), so pocket inclusion is interval inclusion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import shapely
from numpy.typing import NDArray

from proute.geometry import predicates
from proute.geometry.polygon import normalize_polygon
from proute.jit import njit

if TYPE_CHECKING:
    from proute.geometry.geodesic import GeodesicIndex
    from proute.geometry.visibility import VisibilityIndex

__all__ = ["Cut", "Environment", "Pocket"]

FloatArray = NDArray[np.float64]
CutKind = Literal["forward", "backward"]


@dataclass(frozen=True, eq=False)
class Pocket:
    """One side of a chord: the chord [chord[0], chord[1]] plus a boundary chain.

    Attributes
    ----------
    start, end
        The chain as a CCW interval of arc positions (SPEC.md section 1). For a cut's
        pocket the chain is trimmed of end pieces that lie on the chord's line (walls
        the cut runs along, see :meth:`Environment.chain_core`): the region is the same,
        but the ring stays simple and equal regions get equal intervals.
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


@dataclass(frozen=True, eq=False)
class Cut:
    """A cut C+(v) or C-(v) of a reflex vertex (SPEC.md section 1).

    Attributes
    ----------
    index
        Position in :attr:`Environment.cuts`.
    vertex
        Index of the reflex vertex v.
    kind
        ``"forward"`` (extends edge (u, v)) or ``"backward"`` (extends edge (w, v)).
    segment
        (2, 2) array ``[v, h]``.
    hit
        Boundary location of h as ``edge_index + parameter``.
    pocket
        The side of the chord that holds the extended edge.
    """

    index: int
    vertex: int
    kind: CutKind
    segment: FloatArray
    hit: float
    pocket: Pocket

    @property
    def length(self) -> float:
        """Euclidean length of the cut."""
        return float(np.hypot(*(self.segment[1] - self.segment[0])))


class Environment:
    """A validated simple polygon with cached derived data.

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
    Tolerance: ``eps = 1e-9 * diam(P)`` (SPEC.md section 0). Instances are immutable;
    derived data is computed on first use and cached.
    """

    def __init__(self, vertices: Any) -> None:
        self.vertices: FloatArray = normalize_polygon(vertices)
        self.n: int = len(self.vertices)
        self.starts: FloatArray = self.vertices
        ends = np.roll(self.vertices, -1, axis=0)
        ends.setflags(write=False)
        self.ends: FloatArray = ends
        lo, hi = self.vertices.min(axis=0), self.vertices.max(axis=0)
        self.bounds: tuple[float, float, float, float] = (
            float(lo[0]),
            float(lo[1]),
            float(hi[0]),
            float(hi[1]),
        )
        self.diam: float = float(np.hypot(*(hi - lo)))
        self.eps: float = 1e-9 * self.diam
        self.edge_lengths: FloatArray = np.hypot(*(self.ends - self.starts).T)
        self.cumulative: FloatArray = np.concatenate(([0.0], np.cumsum(self.edge_lengths)))
        self.perimeter: float = float(self.cumulative[-1])
        # pocket chain closures of the cuts (see chain_closure), filled in by ``cuts``
        self._cut_chains: tuple[tuple[float, float], ...] = ()

    def __repr__(self) -> str:
        return f"Environment(n={self.n}, reflex={len(self.reflex_vertices)})"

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
        """Whether the closed segment [a, b] lies in P: the LOS predicate (SPEC.md 0)."""
        return predicates.segment_in_polygon(
            np.asarray(a, dtype=float), np.asarray(b, dtype=float), self.starts, self.ends, self.eps
        )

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

    def chain_contains(self, outer: Pocket, inner: Pocket) -> bool:
        """Whether ``inner``'s chain lies within ``outer``'s chain (pocket inclusion)."""
        return bool(
            _chain_inclusion(
                np.array([outer.start]),
                np.array([outer.end]),
                np.array([inner.start]),
                np.array([inner.end]),
                self.perimeter,
                self.eps,
            )[0, 0]
        )

    def chain_core(self, start: float, end: float, chord: Any) -> tuple[float, float]:
        """The chain ``[start, end]`` without its end pieces on the chord's line.

        A cut that runs along a collinear wall to where it leaves P (see
        :func:`predicates.ray_exit`) leaves boundary pieces on the chord's line at the
        ends of its pocket's chain: they add nothing to the region but make its ring
        fold back on itself and make equal regions have different intervals (the two
        cuts closing a room in a floor plan). Dropping them fixes both.

        Parameters
        ----------
        start, end
            CCW chain as arc positions; its endpoints are the chord's endpoints.
        chord
            (2, 2) chord endpoints.

        Returns
        -------
        (start, end) of the trimmed chain as arc positions.
        """
        chord_arr = np.asarray(chord, dtype=float).reshape(2, 2)
        d = chord_arr[1] - chord_arr[0]
        norm = float(np.hypot(*d))
        length = self.chain_length(start, end)
        inner = self._chain_inner(start, length)
        if norm <= self.eps or inner.size == 0:
            return float(start % self.perimeter), float(end % self.perimeter)
        # the chain's endpoints lie on the chord, so a run of on-line vertices at either
        # end means the boundary runs along the chord's line there (compiled: only the
        # runs are tested, not the whole chain)
        lo, hi = _on_line_runs(
            self.vertices,
            inner,
            float(chord_arr[0, 0]),
            float(chord_arr[0, 1]),
            float(d[0]),
            float(d[1]),
            self.eps * norm,
        )
        new_start = float(self.cumulative[inner[lo - 1]]) if lo > 0 else start
        new_end = float(self.cumulative[inner[hi]]) if hi < inner.size else end
        return float(new_start % self.perimeter), float(new_end % self.perimeter)

    def chain_closure(self, start: float, end: float, chord: Any, side: int) -> tuple[float, float]:
        """The trimmed chain extended by the walls on the chord that face the region.

        Where a cut runs along a wall whose interior side is the region's side, the
        wall bounds the region (through the chord) even when it belongs to the other
        chain. Pocket j lies in pocket i iff j's :meth:`chain_core` lies in this
        closure of i's chain.

        Parameters
        ----------
        start, end
            The trimmed chain (:meth:`chain_core`) as arc positions.
        chord
            (2, 2) chord endpoints [v, h].
        side
            +1 when the region is left of v -> h (forward cuts), -1 when right.
        """
        chord_arr = np.asarray(chord, dtype=float).reshape(2, 2)
        d = chord_arr[1] - chord_arr[0]
        norm = float(np.hypot(*d))
        if norm <= self.eps:
            return start, end

        def on_line(k: int) -> bool:
            rel = self.vertices[k] - chord_arr[0]
            return abs(float(d[0] * rel[1] - d[1] * rel[0])) <= self.eps * norm

        def walk(s: float, step: int) -> float:
            # the vertex nearest to s along the boundary (compiled: np.argmin of
            # |(cumulative - s + half) % perimeter - half|, the same operations)
            k, gap = _nearest_vertex_kernel(self.cumulative, float(s), self.perimeter)
            if gap > self.eps:
                return s  # inside an edge: no wall starts here
            for _ in range(self.n):
                nk = (k + step) % self.n
                if not on_line(nk):
                    break
                # a CCW edge has P on its left: it faces the region iff it runs along
                # v -> h for a region on the left, against it for one on the right
                direction = self.vertices[nk] - self.vertices[k]
                if step * side * float(direction @ d) <= 0.0:
                    break
                k = nk
            return float(self.cumulative[k])

        return walk(start, -1), walk(end, +1)

    def make_pocket(self, start: float, end: float, chord: Any) -> Pocket:
        """A :class:`Pocket` for the CCW chain ``[start, end]`` closed by ``chord``."""
        chord_arr = np.asarray(chord, dtype=float).reshape(2, 2)
        return Pocket(
            start=float(start % self.perimeter),
            end=float(end % self.perimeter),
            chord=chord_arr,
            ring=self.chain_ring(start, end),
        )

    # ------------------------------------------------- reflex vertices and cuts (§1)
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

    @cached_property
    def cuts(self) -> tuple[Cut, ...]:
        """Every cut C+(v), C-(v) of every reflex vertex, in (vertex, kind) order."""
        # the rays first (RayShooter), then every cut's chain, trimmed chain, closure and
        # ring in one compiled pass (_cut_chains_kernel, the same operations as
        # chain_core, chain_closure and make_pocket, which stay for a cut it cannot
        # decide exactly): per-cut Python was most of the cuts' time (issue 15)
        rays: list[tuple[int, CutKind, FloatArray, FloatArray, float]] = []
        for k in self.reflex_vertices:
            v = self.vertices[k]
            u = self.vertices[k - 1]
            w = self.vertices[(k + 1) % self.n]
            for kind, direction in (("forward", v - u), ("backward", v - w)):
                # the pocket lies left of v -> h for forward cuts, right for backward
                hit = self.ray_exit(v, direction, 1 if kind == "forward" else -1)
                if hit is None:  # a reflex vertex always has interior ahead of both edges
                    raise RuntimeError(f"cut ray of reflex vertex {k} ({kind}) leaves P at once")
                rays.append((k, kind, v, hit[0], hit[1]))  # type: ignore[arg-type]
        if not rays:
            self._cut_chains = ()
            return ()
        core, closure, ring_start, rings, ok = _cut_chains_kernel(
            self.cumulative,
            self.vertices,
            self.edge_lengths,
            self.perimeter,
            self.eps,
            np.array([r[0] for r in rays], dtype=np.int64),
            np.array([r[1] == "forward" for r in rays]),
            np.array([r[3] for r in rays]),
            np.array([r[4] for r in rays]),
        )
        out: list[Cut] = []
        chains: list[tuple[float, float]] = []
        for i, (k, kind, v, point, where) in enumerate(rays):
            if ok[i]:
                chains.append((float(closure[i, 0]), float(closure[i, 1])))
                pocket = Pocket(
                    start=float(core[i, 0]),
                    end=float(core[i, 1]),
                    chord=np.vstack([v, point]),
                    ring=rings[ring_start[i] : ring_start[i + 1]].copy(),
                )
            else:
                s_v = float(self.cumulative[k])
                s_h = self.arc_position(where)
                # forward: pocket holds u, chain from h CCW to v; backward: holds w,
                # chain from v CCW to h
                chain = (s_h, s_v) if kind == "forward" else (s_v, s_h)
                trimmed = self.chain_core(*chain, [v, point])
                side = 1 if kind == "forward" else -1
                chains.append(self.chain_closure(*trimmed, [v, point], side))
                pocket = self.make_pocket(*trimmed, [v, point])
            out.append(
                Cut(
                    index=len(out),
                    vertex=k,
                    kind=kind,
                    segment=np.vstack([v, point]),
                    hit=where,
                    pocket=pocket,
                )
            )
        # the pockets' chain closures, for pocket inclusion in essential_cuts
        self._cut_chains = tuple(chains)
        return tuple(out)

    @cached_property
    def essential_cuts(self) -> tuple[Cut, ...]:
        """Cuts whose pocket contains no other cut's pocket (SPEC.md section 1).

        Identical pockets keep one cut, the lowest (vertex, kind) index.

        Pocket j lies in pocket i iff j's trimmed chain (:meth:`chain_core`) lies in the
        closure of i's (:meth:`chain_closure`: plus the walls on i's chord facing i).
        Comparing the plain chains misses equal and nested regions when cuts run along
        collinear walls (SPEC.md: the ray runs on to where it leaves P).
        """
        cuts = self.cuts
        if not cuts:
            return ()
        starts = np.array([c.pocket.start for c in cuts])
        ends = np.array([c.pocket.end for c in cuts])
        outer_starts = np.array([chain[0] for chain in self._cut_chains])
        outer_ends = np.array([chain[1] for chain in self._cut_chains])
        dominated = _dominated_kernel(
            outer_starts, outer_ends, starts, ends, self.perimeter, self.eps
        )
        return tuple(c for c, d in zip(cuts, dominated, strict=True) if not d)

    def cuts_of(self, k: int) -> tuple[Cut, ...]:
        """The cuts (forward, backward) of reflex vertex ``k``."""
        return tuple(c for c in self.cuts if c.vertex == k)

    # ------------------------------------------------------------- star region (§2)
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

    def star_region(self, k: int) -> FloatArray:
        """R(v_k): the part of Vis(v_k) in the closed wedge of C+ and C- (SPEC.md 2).

        Returns
        -------
        (m, 2) CCW ring (not closed).
        """
        return self._star_regions[k]

    @cached_property
    def _star_regions(self) -> dict[int, FloatArray]:
        from proute.geometry.visibility import star_region_ring

        return {k: star_region_ring(self, k) for k in self.reflex_vertices}

    def star_region_shape(self, k: int) -> shapely.Polygon:
        """R(v_k) as a prepared shapely polygon (for clipping and tests)."""
        return self._star_shapes[k]

    @cached_property
    def _star_shapes(self) -> dict[int, shapely.Polygon]:
        out = {}
        for k in self.reflex_vertices:
            poly = shapely.Polygon(self.star_region(k))
            shapely.prepare(poly)
            out[k] = poly
        return out

    # ------------------------------------------------------- visibility, shadows (§3-4)
    @cached_property
    def _visibility_index(self) -> VisibilityIndex:
        """Triangulation and per-vertex Vis cache for visibility queries (SPEC.md 3)."""
        from proute.geometry.visibility import VisibilityIndex

        return VisibilityIndex.build(self.vertices)

    def visibility_polygon(self, point: Any) -> FloatArray:
        """Vis(x) as an (m, 2) CCW ring (SPEC.md section 3); x may lie on the boundary."""
        from proute.geometry.visibility import visibility_polygon

        return visibility_polygon(self, np.asarray(point, dtype=float))

    def shadow(self, k: int, x: Any) -> FloatArray | None:
        """A_{v_k}(x) as a ring, or None when empty (SPEC.md section 4)."""
        from proute.geometry.shadows import shadow_pocket

        pocket = shadow_pocket(self, k, np.asarray(x, dtype=float))
        return None if pocket is None else pocket.ring

    # ---------------------------------------------------------------- geodesics (§5)
    @cached_property
    def geodesic(self) -> GeodesicIndex:
        """The reflex-vertex visibility graph and all-pairs shortest paths (SPEC.md 5)."""
        from proute.geometry.geodesic import GeodesicIndex

        return GeodesicIndex(self)

    def geodesic_distance(self, a: Any, b: Any) -> float:
        """Length of the shortest path from a to b inside P (SPEC.md section 5)."""
        return self.geodesic.point_distance(np.asarray(a, dtype=float), np.asarray(b, dtype=float))


def _chain_inclusion(
    outer_start: FloatArray,
    outer_end: FloatArray,
    inner_start: FloatArray,
    inner_end: FloatArray,
    perimeter: float,
    eps: float,
) -> NDArray[np.bool_]:
    """``out[i, j]``: chain j (inner) lies within chain i (outer), CCW intervals.

    Positions are arc positions modulo ``perimeter``; ``eps`` is a length tolerance.
    """
    length = (outer_end - outer_start) % perimeter  # (i,)
    off0 = (inner_start[None, :] - outer_start[:, None]) % perimeter
    off1 = (inner_end[None, :] - outer_start[:, None]) % perimeter
    off0 = np.where(off0 > perimeter - eps, off0 - perimeter, off0)
    inner_len = ((inner_end - inner_start) % perimeter)[None, :]
    return (off0 >= -eps) & (off0 + inner_len <= length[:, None] + eps) & (off1 >= -eps)


@njit
def _chain_inclusion_one(os_i, oe_i, s_j, e_j, perimeter, eps):  # type: ignore[no-untyped-def]
    """:func:`_chain_inclusion`'s entry (i, j), the same operations on scalars."""
    length = (oe_i - os_i) % perimeter
    off0 = (s_j - os_i) % perimeter
    off1 = (e_j - os_i) % perimeter
    if off0 > perimeter - eps:
        off0 = off0 - perimeter
    inner_len = (e_j - s_j) % perimeter
    return off0 >= -eps and off0 + inner_len <= length + eps and off1 >= -eps


@njit
def _dominated_kernel(outer_start, outer_end, inner_start, inner_end, perimeter, eps):  # type: ignore[no-untyped-def]
    """Per cut i: its pocket strictly contains another, or equals one of lower index.

    ``inc[i, j]`` = :func:`_chain_inclusion` (pocket j inside pocket i); i is dominated
    when some j != i has ``inc[i, j]`` and not ``inc[j, i]`` (strict), or both with j < i
    (an equal pocket of lower index). The numpy form built the whole (c, c) matrix; this
    stops at the first witness (issue 15).
    """
    c = outer_start.shape[0]
    out = np.zeros(c, np.bool_)
    for i in range(c):
        for j in range(c):
            if j == i:
                continue
            if not _chain_inclusion_one(
                outer_start[i], outer_end[i], inner_start[j], inner_end[j], perimeter, eps
            ):
                continue
            back = _chain_inclusion_one(
                outer_start[j], outer_end[j], inner_start[i], inner_end[i], perimeter, eps
            )
            if not back or j < i:
                out[i] = True
                break
    return out


@njit
def _chain_inner_kernel(cumulative, start, length, eps, perimeter):  # type: ignore[no-untyped-def]
    """(inner, ok): Environment._chain_inner's vertices in CCW order, ok False on a tie.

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


@njit
def _nearest_vertex_kernel(cumulative, s, perimeter):  # type: ignore[no-untyped-def]
    """First argmin over vertices of |(cumulative - s + half) % perimeter - half|, and it."""
    half = 0.5 * perimeter
    best = 0
    best_gap = np.inf
    for k in range(cumulative.shape[0] - 1):
        gap = abs((cumulative[k] - s + half) % perimeter - half)
        if gap < best_gap:
            best = k
            best_gap = gap
    return best, best_gap


@njit
def _on_line_runs(vertices, inner, x0, y0, d0, d1, tol):  # type: ignore[no-untyped-def]
    """(lo, hi): inner[:lo] and inner[hi:] are the runs of vertices on the line through
    (x0, y0) along d, ``|cross2(d, v - (x0, y0))| <= tol`` (Environment.chain_core)."""
    m = inner.shape[0]
    lo = 0
    while lo < m:
        v = inner[lo]
        if not abs(d0 * (vertices[v, 1] - y0) - d1 * (vertices[v, 0] - x0)) <= tol:
            break
        lo += 1
    hi = m
    while hi > lo:
        v = inner[hi - 1]
        if not abs(d0 * (vertices[v, 1] - y0) - d1 * (vertices[v, 0] - x0)) <= tol:
            break
        hi -= 1
    return lo, hi


@njit
def _walk_kernel(cumulative, vertices, perimeter, eps, s, step, side, c0x, c0y, d0, d1, tol):  # type: ignore[no-untyped-def]
    """Environment.chain_closure's ``walk`` (ok False when a dot product's sign is
    within rounding of 0: the numpy form decides then)."""
    n = vertices.shape[0]
    k, gap = _nearest_vertex_kernel(cumulative, s, perimeter)
    if gap > eps:
        return s, True
    for _ in range(n):
        nk = (k + step) % n
        rx = vertices[nk, 0] - c0x
        ry = vertices[nk, 1] - c0y
        if not abs(d0 * ry - d1 * rx) <= tol:
            break
        ux = vertices[nk, 0] - vertices[k, 0]
        uy = vertices[nk, 1] - vertices[k, 1]
        a = ux * d0
        b = uy * d1
        dot = a + b
        if abs(dot) <= 1e-12 * (abs(a) + abs(b)):
            return s, False  # numpy's dot (BLAS, maybe fused) decides the sign
        if step * side * dot <= 0.0:
            break
        k = nk
    return cumulative[k], True


@njit
def _point_at_kernel(cumulative, vertices, edge_lengths, perimeter, s):  # type: ignore[no-untyped-def]
    """Environment.point_at: (x, y) of arc position s (searchsorted right, minus 1)."""
    n = vertices.shape[0]
    s = s % perimeter
    lo = 0
    hi = cumulative.shape[0]
    while lo < hi:  # first index with cumulative > s
        mid = (lo + hi) // 2
        if cumulative[mid] > s:
            hi = mid
        else:
            lo = mid + 1
    k = min(max(lo - 1, 0), n - 1)
    frac = (s - cumulative[k]) / edge_lengths[k]
    nxt = (k + 1) % n
    x = vertices[k, 0] + frac * (vertices[nxt, 0] - vertices[k, 0])
    y = vertices[k, 1] + frac * (vertices[nxt, 1] - vertices[k, 1])
    return x, y


@njit
def _cut_chains_kernel(
    cumulative, vertices, edge_lengths, perimeter, eps, ks, forward, hits, wheres
):  # type: ignore[no-untyped-def]
    """Per cut: the trimmed chain (chain_core), its closure (chain_closure) and the
    pocket's ring (make_pocket), with those methods' operations (Environment.cuts).

    Returns (core (c, 2), closure (c, 2), ring offsets (c + 1,), rings (R, 2), ok (c,));
    a cut with ok False (a tie in the chain's order or a dot product's sign within
    rounding of 0) is left to the methods.
    """
    c = ks.shape[0]
    n = vertices.shape[0]
    core = np.empty((c, 2))
    closure = np.empty((c, 2))
    ok = np.ones(c, np.bool_)
    sizes = np.zeros(c + 1, np.int64)
    inners = []
    for i in range(c):
        k = ks[i]
        vx = vertices[k, 0]
        vy = vertices[k, 1]
        d0 = hits[i, 0] - vx
        d1 = hits[i, 1] - vy
        norm = math.hypot(d0, d1)  # C's hypot, as np.hypot
        where = wheres[i]
        k2 = math.floor(where) % n
        frac = where - math.floor(where)
        s_h = cumulative[k2] + frac * edge_lengths[k2]
        s_v = cumulative[k]
        start, end = (s_h, s_v) if forward[i] else (s_v, s_h)
        # chain_core
        length = (end - start) % perimeter
        inner, fine = _chain_inner_kernel(cumulative, start, length, eps, perimeter)
        if not fine:
            ok[i] = False
            inners.append(inner)
            continue
        if norm <= eps or inner.shape[0] == 0:
            c_s = start % perimeter
            c_e = end % perimeter
        else:
            lo, hi = _on_line_runs(vertices, inner, vx, vy, d0, d1, eps * norm)
            new_start = cumulative[inner[lo - 1]] if lo > 0 else start
            new_end = cumulative[inner[hi]] if hi < inner.shape[0] else end
            c_s = new_start % perimeter
            c_e = new_end % perimeter
        core[i, 0] = c_s % perimeter  # make_pocket's start % perimeter
        core[i, 1] = c_e % perimeter
        # chain_closure
        if norm <= eps:
            closure[i, 0] = c_s
            closure[i, 1] = c_e
        else:
            side = 1 if forward[i] else -1
            w0, f0 = _walk_kernel(
                cumulative, vertices, perimeter, eps, c_s, -1, side, vx, vy, d0, d1, eps * norm
            )
            w1, f1 = _walk_kernel(
                cumulative, vertices, perimeter, eps, c_e, 1, side, vx, vy, d0, d1, eps * norm
            )
            closure[i, 0] = w0
            closure[i, 1] = w1
            if not (f0 and f1):
                ok[i] = False
        # make_pocket's ring: chain_ring(c_s, c_e)
        ring_inner, fine = _chain_inner_kernel(
            cumulative, c_s, (c_e - c_s) % perimeter, eps, perimeter
        )
        if not fine:
            ok[i] = False
        inners.append(ring_inner)
        sizes[i + 1] = ring_inner.shape[0] + 2
    offsets = np.cumsum(sizes)
    rings = np.empty((offsets[c], 2))
    for i in range(c):
        if not ok[i]:
            continue
        o = offsets[i]
        x, y = _point_at_kernel(cumulative, vertices, edge_lengths, perimeter, core[i, 0])
        rings[o, 0] = x
        rings[o, 1] = y
        ring_inner = inners[i]
        for j in range(ring_inner.shape[0]):
            rings[o + 1 + j, 0] = vertices[ring_inner[j], 0]
            rings[o + 1 + j, 1] = vertices[ring_inner[j], 1]
        x, y = _point_at_kernel(cumulative, vertices, edge_lengths, perimeter, core[i, 1])
        last = o + 1 + ring_inner.shape[0]
        rings[last, 0] = x
        rings[last, 1] = y
    return core, closure, offsets, rings, ok
