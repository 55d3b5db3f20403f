"""Polygons with holes: validation, predicates, visibility, geodesics (issue 19).

The paper's machinery (cuts, pockets, arc positions, star regions,
:class:`~proute.geometry.core.Boundary` and :class:`~proute.geometry.Environment`) is for
simple polygons only; this module gives P with holes the geometry that carries over
without it: :func:`normalize_rings` validates the rings, :class:`HoledEnvironment` holds
them with the point and segment predicates of SPEC.md section 0, the visibility polygon
of SPEC.md section 3 (triangular expansion, :mod:`proute.geometry.visibility`, on a
triangulation with the holes), geodesic distances and paths (SPEC.md section 5: the
visibility graph over the reflex vertices of every ring) and the compiled line-of-sight
fan (:class:`~proute.geometry.fan.FanSight`, which scans every ring).

Conventions
-----------
The rings are concatenated in :attr:`HoledEnvironment.vertices`: the outer ring CCW
first, then each hole CW, so P lies on the left of every edge ``k -> next_vertex[k]``.
``rings[0]`` is the outer ring and ``rings[i]`` (i >= 1) is hole i, numbered as in the
input (GeoJSON ``coordinates[i]``, or ``holes[i - 1]``). The tolerance is ``eps = 1e-9 *
diam`` with diam the diagonal of the bounding box of P (SPEC.md section 0).

Two meanings of line of sight, as in :mod:`proute.geometry.sight`:
:meth:`HoledEnvironment.segment_in_polygon` is the closed-P predicate (exact up to
eps); :meth:`HoledEnvironment.segments_in_polygon`, :meth:`HoledEnvironment.sees` and
the geodesics use P grown by eps (GEOS covers, or the compiled fan with the same
booleans). They agree except on segments that leave P by about eps.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray
from scipy.sparse.csgraph import shortest_path
from shapely.ops import nearest_points

from proute.errors import InvalidPolygon, OutsidePolygon
from proute.geometry import predicates
from proute.geometry.batch import tangent_mask
from proute.geometry.geodesic import reflex_visibility_graph
from proute.geometry.polygon import as_ring_array, normalize_ring_array
from proute.geometry.sight import FanSight, segments_in_grown
from proute.geometry.visibility import VisibilityIndex, index_visibility_polygon

__all__ = ["HoledEnvironment", "HoledGeodesics", "normalize_rings"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

#: Mitre limit of the grown polygon (as :func:`proute.geometry.batch.grown_polygon`).
_MITRE_LIMIT = 10.0
#: Entries of the (chunk, r, r) arrays of :meth:`HoledGeodesics.distances` per chunk.
_CHUNK_ENTRIES = 1 << 22


# ------------------------------------------------------------------- validation
def _split_rings(polygon: Any) -> tuple[Any, list[Any]]:
    """(outer, [hole, ...]) of the accepted input forms, unvalidated."""
    if isinstance(polygon, shapely.Polygon):
        return (
            np.asarray(polygon.exterior.coords)[:, :2],
            [np.asarray(r.coords)[:, :2] for r in polygon.interiors],
        )
    if isinstance(polygon, Mapping):
        if polygon.get("type") == "Polygon":
            rings = polygon.get("coordinates")
            if not isinstance(rings, Sequence) or isinstance(rings, str) or not rings:
                raise InvalidPolygon(
                    "a GeoJSON Polygon needs 'coordinates': [outer, hole1, ...]",
                    code="malformed",
                )
            return rings[0], list(rings[1:])
        if "vertices" in polygon:
            holes = polygon.get("holes") or []
            if not isinstance(holes, Sequence) or isinstance(holes, str):
                raise InvalidPolygon(
                    "'holes' must be a list of rings of [x, y] pairs", code="malformed"
                )
            return polygon["vertices"], list(holes)
        raise InvalidPolygon(
            "a polygon mapping needs 'vertices' (and optional 'holes') or GeoJSON "
            "'type': 'Polygon' with 'coordinates'",
            code="malformed",
        )
    return polygon, []


def _ring(raw: Any, eps: float | None, label: str, ring: int) -> FloatArray:
    """One ring through :func:`normalize_ring_array`, its errors prefixed by ``label``."""
    try:
        return normalize_ring_array(as_ring_array(raw), eps)
    except InvalidPolygon as exc:
        raise InvalidPolygon(
            f"{label}: {exc.message}", code=exc.code, ring=ring, **exc.details
        ) from None


def _check_holes_inside(outer: FloatArray, holes: list[FloatArray], eps: float) -> None:
    """``hole_outside`` / ``hole_touches_outer``, in hole order."""
    grown = shapely.Polygon(outer).buffer(eps, join_style="mitre", mitre_limit=_MITRE_LIMIT)
    rim = shapely.LinearRing(outer)
    for i, hole in enumerate(holes, start=1):
        shape = shapely.Polygon(hole)
        if not grown.covers(shape):
            far = shapely.Point(hole[int(np.argmax(shapely.distance(grown, shapely.points(hole))))])
            raise InvalidPolygon(
                f"hole {i} is not inside the outer ring (e.g. at ({far.x:.6g}, {far.y:.6g}))",
                code="hole_outside",
                ring=i,
                point=[far.x, far.y],
            )
        if shapely.dwithin(rim, shapely.LinearRing(hole), eps):
            near = nearest_points(shapely.LinearRing(hole), rim)[0]
            raise InvalidPolygon(
                f"hole {i} touches the outer ring at ({near.x:.6g}, {near.y:.6g})",
                code="hole_touches_outer",
                ring=i,
                point=[near.x, near.y],
            )


def _check_holes_apart(holes: list[FloatArray], eps: float) -> None:
    """``holes_overlap``: two holes (as closed regions) within eps of each other."""
    if len(holes) < 2:
        return
    shapes = [shapely.Polygon(h) for h in holes]
    tree = shapely.STRtree(shapes)
    left, right = tree.query(shapes, predicate="dwithin", distance=eps)
    keep = left < right
    if not keep.any():
        return
    pairs = sorted(zip(left[keep].tolist(), right[keep].tolist(), strict=True))
    i, j = pairs[0]
    where = nearest_points(shapes[i], shapes[j])[0]
    raise InvalidPolygon(
        f"holes {i + 1} and {j + 1} overlap or touch at ({where.x:.6g}, {where.y:.6g})",
        code="holes_overlap",
        rings=[i + 1, j + 1],
        point=[where.x, where.y],
    )


def normalize_rings(polygon: Any) -> tuple[FloatArray, tuple[FloatArray, ...]]:
    """Validate P with holes: the outer ring CCW and each hole CW (issue 19).

    Parameters
    ----------
    polygon
        A GeoJSON Polygon mapping ``{"type": "Polygon", "coordinates": [outer, hole1,
        ...]}``, a mapping ``{"vertices": outer, "holes": [hole1, ...]}`` (the shared
        polygons' files), a :class:`shapely.Polygon`, or a plain list of ``[x, y]`` pairs
        (no holes). Each ring may be CW or CCW, its closing vertex optional.

    Returns
    -------
    (outer, holes): the outer ring as a (k, 2) float64 CCW array and each hole as a
    (k_i, 2) float64 CW array, without closing vertices, read-only.

    Raises
    ------
    InvalidPolygon
        A bad ring gets :func:`~proute.geometry.polygon.normalize_polygon`'s codes
        (``malformed``, ``too_few_vertices``, ``non_finite``, ``huge_coordinates``,
        ``duplicate_vertex``, ``zero_area``, ``self_intersection``), the message
        prefixed by ``"outer ring: "`` or ``"hole i: "`` and ``details["ring"]`` the
        ring's number (0 outer, i for hole i). A hole is checked with P's tolerance
        ``eps = 1e-9 diam(P)``. Then ``hole_outside`` (a hole not inside the outer
        ring), ``hole_touches_outer`` (a hole within eps of the outer ring) and
        ``holes_overlap`` (two holes within eps of each other, nested included).
    """
    outer_raw, holes_raw = _split_rings(polygon)
    outer = _ring(outer_raw, None, "outer ring", 0)
    lo, hi = outer.min(axis=0), outer.max(axis=0)
    eps = 1e-9 * float(np.hypot(*(hi - lo)))
    holes = []
    for i, raw in enumerate(holes_raw, start=1):
        ccw = _ring(raw, eps, f"hole {i}", i)
        cw = np.ascontiguousarray(ccw[::-1])
        cw.setflags(write=False)
        holes.append(cw)
    _check_holes_inside(outer, holes, eps)
    _check_holes_apart(holes, eps)
    return outer, tuple(holes)


# ------------------------------------------------------------------ environment
def _ring_neighbours(rings: tuple[tuple[int, int], ...], n: int) -> tuple[IntArray, IntArray]:
    """(next_vertex, prev_vertex) of the concatenated rings."""
    idx = np.arange(n, dtype=np.int64)
    nxt = idx + 1
    prv = idx - 1
    for start, stop in rings:
        nxt[stop - 1] = start
        prv[start] = stop - 1
    nxt.setflags(write=False)
    prv.setflags(write=False)
    return nxt, prv


@dataclass(frozen=True, eq=False, init=False, repr=False)
class HoledEnvironment:
    """P with holes: rings, tolerance, predicates, visibility and geodesics (issue 19).

    Parameters
    ----------
    polygon
        Anything :func:`normalize_rings` accepts (a polygon without holes too).

    Attributes
    ----------
    vertices
        (n, 2) float64, every ring concatenated: the outer ring (CCW) first, then the
        holes (CW) in input order. Read-only.
    rings
        ``(start, stop)`` index range of each ring in :attr:`vertices`, outer ring first.
    n, n_holes
        Vertex count (all rings) and hole count.
    next_vertex, prev_vertex
        (n,) int64 ring-aware successor and predecessor of each vertex.
    starts, ends
        (n, 2) edge k runs from ``vertices[k]`` to ``vertices[next_vertex[k]]``, P on
        its left.
    eps, diam, bounds, area
        ``1e-9 * diam`` (SPEC.md section 0), the bounding box's diagonal, the bounding
        box ``(x0, y0, x1, y1)`` and the area of P (holes subtracted).

    Raises
    ------
    InvalidPolygon
        See :func:`normalize_rings`.

    Notes
    -----
    Frozen (``__setattr__`` raises) and compared by identity, like
    :class:`~proute.geometry.core.Boundary`; derived data (the shape, reflex vertices,
    the triangulation, the grown polygon and its fan, the geodesic graph) is a
    :func:`functools.cached_property`, computed on first use.
    """

    vertices: FloatArray
    rings: tuple[tuple[int, int], ...]
    n: int
    n_holes: int
    next_vertex: IntArray
    prev_vertex: IntArray
    starts: FloatArray
    ends: FloatArray
    eps: float
    diam: float
    bounds: tuple[float, float, float, float]
    area: float

    def __init__(self, polygon: Any) -> None:
        init = object.__setattr__
        outer, holes = normalize_rings(polygon)
        parts = [outer, *holes]
        verts = np.ascontiguousarray(np.concatenate(parts), dtype=np.float64)
        verts.setflags(write=False)
        stops = np.cumsum([len(p) for p in parts]).tolist()
        rings = tuple(zip([0, *stops[:-1]], stops, strict=True))
        n = len(verts)
        nxt, prv = _ring_neighbours(rings, n)
        ends = np.ascontiguousarray(verts[nxt])
        ends.setflags(write=False)
        lo, hi = outer.min(axis=0), outer.max(axis=0)
        diam = float(np.hypot(*(hi - lo)))
        init(self, "vertices", verts)
        init(self, "rings", rings)
        init(self, "n", n)
        init(self, "n_holes", len(holes))
        init(self, "next_vertex", nxt)
        init(self, "prev_vertex", prv)
        init(self, "starts", verts)
        init(self, "ends", ends)
        init(self, "diam", diam)
        init(self, "eps", 1e-9 * diam)
        init(self, "bounds", (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])))
        init(self, "area", float(self.shape.area))

    def __repr__(self) -> str:
        return (
            f"HoledEnvironment(n={self.n}, holes={self.n_holes}, "
            f"reflex={len(self.reflex_vertices)})"
        )

    def ring(self, i: int) -> FloatArray:
        """Ring ``i``'s vertices (0 the outer ring, CCW; i >= 1 hole i, CW)."""
        start, stop = self.rings[i]
        return self.vertices[start:stop]

    # ------------------------------------------------------------------ shapes
    @cached_property
    def shape(self) -> shapely.Polygon:
        """P as a prepared shapely polygon: the exact rings, holes as interiors."""
        poly = shapely.Polygon(self.ring(0), [self.ring(i) for i in range(1, len(self.rings))])
        shapely.prepare(poly)
        return poly

    @cached_property
    def grown(self) -> shapely.Polygon:
        """P grown by eps with mitred joins (holes shrink by eps), prepared.

        The grown-P meaning of :mod:`proute.geometry.sight`: every boundary contact of
        a segment of P lies strictly inside it, so GEOS's ``covers`` decides robustly.
        """
        grown = shapely.buffer(self.shape, self.eps, join_style="mitre", mitre_limit=_MITRE_LIMIT)
        shapely.prepare(grown)
        return grown

    @cached_property
    def reflex_vertices(self) -> tuple[int, ...]:
        """Vertices whose interior angle in P exceeds pi (SPEC.md section 1).

        The outer ring's reflex vertices and the holes' convex corners (P is on the
        left of every edge, so both turn right); collinear vertices are not reflex (the
        sine threshold of :attr:`~proute.geometry.core.Boundary.reflex_vertices`).
        """
        a = self.vertices - self.vertices[self.prev_vertex]
        b = self.ends - self.vertices
        turn = predicates.cross2(a, b) / (np.hypot(*a.T) * np.hypot(*b.T))
        return tuple(int(k) for k in np.nonzero(turn < -1e-9)[0])

    # -------------------------------------------------------------- predicates
    def contains(self, points: Any) -> BoolArray:
        """Closed, eps-tolerant point-in-P for (m, 2) points: (m,) bool.

        The crossing number over every ring's edges (a point in a hole crosses the
        hole's ring once more), or within eps of an edge.
        """
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        return predicates.points_in_polygon(pts, self.starts, self.ends, self.eps)

    def contains_points(self, points: Any) -> BoolArray:
        """:meth:`contains` under :class:`~proute.geometry.core.Boundary`'s name."""
        return self.contains(points)

    def contains_point(self, point: Any) -> bool:
        """Closed, eps-tolerant point-in-P for one (2,) point."""
        return bool(self.contains(np.asarray(point, dtype=float).reshape(1, 2))[0])

    def segment_in_polygon(self, a: Any, b: Any) -> bool:
        """Whether the closed segment [a, b] lies in the closed P (SPEC.md section 0).

        The exact closed-P predicate (:func:`proute.geometry.predicates.segment_in_polygon`
        over every ring's edges: the segment's boundary contacts split it into pieces
        wholly inside or outside P, one probe each); grazing a vertex or running along
        a wall, of the outer ring or of a hole, is allowed.
        """
        return predicates.segment_in_polygon(
            np.asarray(a, dtype=float), np.asarray(b, dtype=float), self.starts, self.ends, self.eps
        )

    def segments_in_polygon(self, a: Any, b: Any) -> BoolArray:
        """Whether each closed segment [a_i, b_i] lies in P grown by eps, vectorised.

        One GEOS call (:func:`proute.geometry.sight.segments_in_grown` on
        :attr:`grown`). ``a``, ``b`` are (m, 2), or one of them (2,) (broadcast).
        Agrees with :meth:`segment_in_polygon` except on segments that leave P by about
        eps (module docstring).
        """
        return segments_in_grown(self.grown, np.asarray(a, dtype=float), np.asarray(b, dtype=float))

    @cached_property
    def sight(self) -> FanSight:
        """The compiled line-of-sight fan on :attr:`grown` (every ring's edges)."""
        return FanSight(self.grown)

    def sees(self, origin: Any, targets: Any) -> BoolArray:
        """(m,) whether [origin, targets[k]] lies in P grown by eps (the compiled fan).

        The same booleans as :meth:`segments_in_polygon` from one point
        (:class:`~proute.geometry.fan.FanSight`: exact filters, GEOS for the rest).
        """
        pts = np.asarray(targets, dtype=float).reshape(-1, 2)
        return self.sight.sees(np.asarray(origin, dtype=float).reshape(2), pts)

    # -------------------------------------------------------------- visibility
    @cached_property
    def visibility_index(self) -> VisibilityIndex[HoledEnvironment]:
        """The triangulation with holes for the triangular expansion (SPEC.md 3)."""
        return VisibilityIndex.build(self)

    def visibility_polygon(self, point: Any) -> FloatArray:
        """Vis(z) as an (m, 2) CCW ring, not closed (SPEC.md section 3).

        Vis(z) is star-shaped from z, hence one simple ring even with holes in view.
        Exact as :func:`proute.geometry.visibility.visibility_polygon` (polygon vertices
        and ray-shot points; visible needles omitted); z may lie on any ring.

        Raises
        ------
        OutsidePolygon
            If ``point`` is farther than eps from P (in a hole, or outside).
        """
        return index_visibility_polygon(self.visibility_index, point)

    def visibility_shape(self, point: Any) -> shapely.Polygon:
        """:meth:`visibility_polygon` as a shapely Polygon (not prepared)."""
        return shapely.Polygon(self.visibility_polygon(point))

    # --------------------------------------------------------------- geodesics
    @cached_property
    def geodesics(self) -> HoledGeodesics:
        """The reflex visibility graph and its all-pairs shortest paths (SPEC.md 5)."""
        return HoledGeodesics(self)

    def geodesic_distances(self, sources: Any, targets: Any) -> FloatArray:
        """(m, k) lengths of the shortest paths in P from each source to each target.

        See :meth:`HoledGeodesics.distances` (sources (m, 2), targets (k, 2)).
        """
        return self.geodesics.distances(sources, targets)

    def geodesic_distance(self, a: Any, b: Any) -> float:
        """Length of the shortest path in P from a to b (as ``Environment``'s)."""
        return float(self.geodesics.distances(a, b)[0, 0])

    def geodesic_path(self, a: Any, b: Any) -> FloatArray:
        """(p, 2) a shortest path in P from a to b, bending at reflex vertices.

        See :meth:`HoledGeodesics.path`.
        """
        return self.geodesics.path(a, b)


class HoledGeodesics:
    """Shortest paths inside P with holes (SPEC.md section 5, issue 19).

    A shortest path between two points of a polygonal domain is a polyline that bends
    only at reflex vertices of P (here: the outer ring's reflex vertices and the holes'
    convex corners), each leg tangent to P at its bends. So the graph over the reflex
    vertices of every ring with the bitangent, visible pairs as edges
    (:func:`proute.geometry.geodesic.reflex_visibility_graph`, visibility in P grown by
    eps) and its all-pairs shortest paths G (scipy's Dijkstra) answer every query: d(a,
    b) = |a - b| when a sees b, else ``min_{u, w} |a - u| + G[u, w] + |w - b|`` over the
    reflex vertices u that a sees and w that b sees along legs tangent at u and w.

    Parameters
    ----------
    env
        The polygon (build it through ``env.geodesics``, cached).

    Attributes
    ----------
    reflex
        (r,) vertex indices (``env.reflex_vertices``).
    points
        (r, 2) their coordinates.
    table
        (r, r) G, path lengths between reflex vertices taken as bends.
    """

    def __init__(self, env: HoledEnvironment) -> None:
        self.env = env
        self.reflex: IntArray = np.asarray(env.reflex_vertices, dtype=np.int64)
        self.points: FloatArray = env.vertices[self.reflex]
        self._before: FloatArray = env.vertices[env.prev_vertex[self.reflex]]
        self._after: FloatArray = env.vertices[env.next_vertex[self.reflex]]
        graph = reflex_visibility_graph(self.points, self._before, self._after, env.grown, env.eps)
        self.edges: int = int(graph.nnz)
        if len(self.reflex):
            table, pred = shortest_path(graph, method="D", directed=False, return_predecessors=True)
        else:
            table, pred = np.zeros((0, 0)), np.zeros((0, 0), dtype=np.int32)
        self.table: FloatArray = table
        self._pred: NDArray[np.int32] = pred

    def __repr__(self) -> str:
        return f"HoledGeodesics(reflex={len(self.reflex)}, edges={self.edges})"

    def _check_inside(self, points: FloatArray) -> None:
        outside = np.nonzero(~self.env.contains(points))[0]
        if outside.size:
            p = points[int(outside[0])]
            raise OutsidePolygon(
                f"point ({p[0]:g}, {p[1]:g}) is not in the polygon",
                point=[float(p[0]), float(p[1])],
            )

    def legs(self, point: FloatArray) -> FloatArray:
        """(r,) |point - u| for the reflex vertices u that ``point`` sees along a leg
        tangent at u (a shortest path's first or last leg), ``inf`` for the others."""
        out = np.full(len(self.reflex), np.inf)
        if not len(self.reflex):
            return out
        tangent = np.nonzero(
            tangent_mask(self.points, self._before, self._after, point, self.env.eps)
        )[0]
        seen = tangent[self.env.sees(point, self.points[tangent])]
        out[seen] = np.hypot(*(self.points[seen] - point).T)
        return out

    def distances(self, sources: Any, targets: Any) -> FloatArray:
        """(m, k) geodesic distances from each source to each target (points of P).

        Parameters
        ----------
        sources, targets
            (m, 2) and (k, 2) points of P (a (2,) point is one row).

        Returns
        -------
        (m, k) float64: the Euclidean distance where the segment lies in P (grown by
        eps), else the shortest path through reflex vertices (class docstring).

        Raises
        ------
        OutsidePolygon
            If a point is farther than eps from P.
        """
        src = np.asarray(sources, dtype=float).reshape(-1, 2)
        dst = np.asarray(targets, dtype=float).reshape(-1, 2)
        self._check_inside(src)
        self._check_inside(dst)
        m, k, r = len(src), len(dst), len(self.reflex)
        out = np.full((m, k), np.inf)
        for s in range(m):
            seen = self.env.sees(src[s], dst)
            out[s, seen] = np.hypot(*(dst[seen] - src[s]).T)
        if r == 0 or m == 0 or k == 0 or bool(np.isfinite(out).all()):
            return out
        from_src = np.stack([self.legs(p) for p in src])  # (m, r)
        to_dst = np.stack([self.legs(p) for p in dst])  # (k, r)
        step = max(1, _CHUNK_ENTRIES // max(r * r, k * r))
        for lo in range(0, m, step):
            # via[s, w] = min_u |s - u| + G[u, w], then + |w - t| minimised over w
            via = np.min(from_src[lo : lo + step, :, None] + self.table[None, :, :], axis=1)
            around = np.min(via[:, None, :] + to_dst[None, :, :], axis=2)
            np.minimum(out[lo : lo + step], around, out=out[lo : lo + step])
        return out

    def path(self, a: Any, b: Any) -> FloatArray:
        """(p, 2) a shortest path from a to b in P: a, the reflex bends, b.

        Its length is :meth:`distances`' ``[a, b]`` (up to rounding); ``[a, b]`` itself
        when a sees b.

        Raises
        ------
        OutsidePolygon
            If a or b is farther than eps from P.
        """
        pa = np.asarray(a, dtype=float).reshape(2)
        pb = np.asarray(b, dtype=float).reshape(2)
        self._check_inside(np.stack([pa, pb]))
        if bool(self.env.sees(pa, pb[None, :])[0]) or not len(self.reflex):
            return np.stack([pa, pb])
        total = self.legs(pa)[:, None] + self.table + self.legs(pb)[None, :]
        u, w = np.unravel_index(int(np.argmin(total)), total.shape)
        if not np.isfinite(total[u, w]):  # P is connected: a bug, not an input error
            raise RuntimeError(f"no path from {pa.tolist()} to {pb.tolist()} in P")
        bends = [int(w)]
        # scipy's predecessors: pred[u, j] precedes j on the path from u (-9999 at u);
        # at most r steps
        for _ in range(len(self.reflex)):
            if bends[-1] == u:
                break
            bends.append(int(self._pred[u, bends[-1]]))
        bends.reverse()
        return np.vstack([pa[None, :], self.points[bends], pb[None, :]])
