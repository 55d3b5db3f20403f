"""Visibility polygons and star regions (SPEC.md sections 2 and 3).

Algorithm
---------
:func:`visibility_polygon` uses *triangular expansion* (Bungiu, Hemmer, Hershberger,
Huang, Kröller, "Efficient computation of visibility polygons", EuroCG 2014; CGAL's
``Triangular_expansion_visibility_2``). P is triangulated once per environment
(GEOS's constrained Delaunay triangulation, cached on the :class:`VisibilityIndex`).
A query locates the triangles that contain the query point z, then walks outward
through triangle edges carrying a *view cone* (two rays from z, each through a polygon
vertex). Crossing a diagonal into a triangle whose third vertex c lies strictly inside
the cone splits the cone at c; reaching a polygon edge emits the part of that edge
between the cone's rays. Processing the right sub-cone first emits the region's
boundary in CCW order. The cost is proportional to the number of triangles the cones
visit, i.e. to the visible part of P, not to n.

Exactness: every output vertex is a polygon vertex or the intersection of a ray from z
through a polygon vertex with a polygon edge (a ray-shot point), as SPEC.md section 3
asks. Decisions on degenerate input (documented here once):

- A vertex within ``eps`` of a cone ray counts as *on* the ray; the zero-width sub-cone
  it would create is dropped. So visible *needles* (zero-area spikes of the closed set
  Vis(z) along a ray that grazes two vertices) are not part of the returned ring. This
  changes no area, and only points within ``eps`` of such a ray are classified
  differently from :meth:`Environment.segment_in_polygon`.
- A query point within ``eps`` of the boundary is treated as on the boundary: it is a
  vertex of the ring, and the region is what it sees of P (closed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Generic, Protocol, TypeVar

import numpy as np
import shapely
from numpy.typing import NDArray

from proute.errors import OutsidePolygon
from proute.geometry import predicates
from proute.geometry.core import Boundary
from proute.geometry.polygon import signed_area
from proute.geometry.sight import segments_from

__all__ = [
    "HasVisibilityIndex",
    "RingBoundary",
    "VisibilityIndex",
    "grown_visibility_polygon",
    "index_visibility_polygon",
    "star_region_contains",
    "star_region_ring",
    "vertex_seen_by",
    "vertex_visibility",
    "vertex_visibility_shapes",
    "visibility_polygon",
    "visible_mask",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


class RingBoundary(Protocol):
    """What the triangular expansion reads of a polygon, with or without holes (issue 19).

    :class:`~proute.geometry.core.Boundary` (one ring) and
    :class:`~proute.geometry.holes.HoledEnvironment` (outer ring CCW, then each hole
    CW: P on the left of every edge) are ones.
    """

    @property
    def vertices(self) -> FloatArray:
        """(n, 2) every ring's vertices, concatenated."""
        ...

    @property
    def n(self) -> int:
        """The number of vertices."""
        ...

    @property
    def eps(self) -> float:
        """The length tolerance of SPEC.md section 0."""
        ...

    @property
    def rings(self) -> tuple[tuple[int, int], ...]:
        """``(start, stop)`` index range of each ring, outer ring first."""
        ...

    @property
    def next_vertex(self) -> NDArray[np.int64]:
        """(n,) the successor of each vertex on its ring."""
        ...

    @property
    def prev_vertex(self) -> NDArray[np.int64]:
        """(n,) the predecessor of each vertex on its ring."""
        ...


#: The polygon type an index was built for.
B = TypeVar("B", bound=RingBoundary)


@dataclass(frozen=True, eq=False)
class VisibilityIndex(Generic[B]):
    """Per-polygon data for visibility queries (computed once, cached on the Environment).

    Attributes
    ----------
    boundary
        The polygon (the frozen core, or a polygon with holes) the index was built for.
    triangles
        (t, 3) vertex indices of a triangulation of P, each triangle CCW.
    third
        ``third[(i, j)]`` is the third vertex of the triangle on the left of the directed
        edge i -> j. A polygon edge (v_k, v_{next(k)}), on any ring, has no entry for
        (v_{next(k)}, v_k): that is how the walk recognises the boundary.
    xs, ys
        Vertex coordinates as Python floats (the walk is scalar code).
    normals, offsets
        (t, 3, 2) inward unit normals and (t, 3) offsets of the triangles' edge lines:
        ``normals @ z - offsets`` is the signed distance of z inside each edge.
    lo, hi
        (t, 2) bounding boxes of the triangles (degenerate triangles need them).
    vertex_rings
        Lazily filled cache ``k -> Vis(v_k)`` (see :func:`vertex_visibility`).
    vertex_shapes
        Lazily filled cache ``k -> Vis(v_k)`` as prepared shapely polygons, exact and
        grown by 10 eps (see :func:`vertex_visibility_shapes`).

    Notes
    -----
    The two caches are declared fields of this frozen index (dicts filled by this
    module's functions), so nothing is patched onto the environment (issue 14).
    """

    boundary: B = field(repr=False)
    triangles: IntArray
    third: dict[tuple[int, int], int]
    xs: list[float]
    ys: list[float]
    normals: FloatArray
    offsets: FloatArray
    lo: FloatArray
    hi: FloatArray
    vertex_rings: dict[int, FloatArray] = field(default_factory=dict, repr=False)
    vertex_shapes: dict[int, tuple[shapely.Polygon, shapely.Polygon]] = field(
        default_factory=dict, repr=False
    )

    @classmethod
    def build(cls, boundary: B) -> VisibilityIndex[B]:
        """Triangulate the polygon (its rings) and index the triangles' edges."""
        vertices = boundary.vertices
        if len(boundary.rings) == 1:
            triangles = _triangulate(vertices)
        else:
            triangles = _triangulate_rings(vertices, boundary.rings)
        third: dict[tuple[int, int], int] = {}
        for i, j, k in triangles.tolist():
            third[(i, j)] = k
            third[(j, k)] = i
            third[(k, i)] = j
        corners = vertices[triangles]  # (t, 3, 2)
        edges = np.roll(corners, -1, axis=1) - corners
        lengths = np.hypot(edges[..., 0], edges[..., 1])
        lengths = np.where(lengths > 0.0, lengths, 1.0)
        normals = np.stack([-edges[..., 1], edges[..., 0]], axis=-1) / lengths[..., None]
        offsets = np.einsum("tkj,tkj->tk", normals, corners)
        return cls(
            boundary=boundary,
            triangles=triangles,
            third=third,
            xs=vertices[:, 0].tolist(),
            ys=vertices[:, 1].tolist(),
            normals=normals,
            offsets=offsets,
            lo=corners.min(axis=1),
            hi=corners.max(axis=1),
        )

    def locate(self, point: FloatArray, eps: float) -> IntArray:
        """Indices of the triangles whose closed (eps-grown) area contains ``point``."""
        inside = (self.normals @ point - self.offsets).min(axis=1) >= -eps
        inside &= np.all((self.lo - eps <= point) & (point <= self.hi + eps), axis=1)
        return np.nonzero(inside)[0]


def _triangulate(vertices: FloatArray) -> IntArray:
    """Triangles of the simple CCW polygon ``vertices`` as (n - 2, 3) CCW index triples.

    GEOS's constrained Delaunay triangulation keeps every input vertex (collinear ones
    included, checked on the shared benchmark polygons); if its output ever fails to map
    back onto the input vertices we fall back to ear clipping.
    """
    n = len(vertices)
    tris = _cdt_indices(shapely.Polygon(vertices), vertices)
    if tris is None or len(tris) != n - 2:
        return _ear_clip(vertices)
    return _orient_ccw(tris, vertices)


def _cdt_indices(poly: shapely.Polygon, vertices: FloatArray) -> IntArray | None:
    """GEOS's constrained Delaunay triangles of ``poly`` as (t, 3) indices into
    ``vertices``, or None when a triangle corner is not an input vertex."""
    parts = shapely.get_parts(shapely.constrained_delaunay_triangles(poly))
    index = {xy: i for i, xy in enumerate(map(tuple, vertices.tolist()))}
    try:
        coords = shapely.get_coordinates(parts).reshape(len(parts), 4, 2)[:, :3]
        return np.array(
            [[index[xy] for xy in map(tuple, tri)] for tri in coords.tolist()], dtype=np.intp
        ).reshape(-1, 3)
    except (KeyError, ValueError):
        return None


def _orient_ccw(tris: IntArray, vertices: FloatArray) -> IntArray:
    """The triangles with their corners reordered CCW where they were CW (in place)."""
    corners = vertices[tris]
    area2 = predicates.cross2(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    flip = area2 < 0.0
    tris[flip] = tris[flip][:, ::-1]
    return tris


def _triangulate_rings(vertices: FloatArray, rings: tuple[tuple[int, int], ...]) -> IntArray:
    """Triangles of a polygon with holes (outer ring, then holes) as CCW index triples.

    GEOS's constrained Delaunay triangulation of the polygon with its holes as
    interiors: n - 2 + 2 h triangles over the input vertices (n vertices, h holes).
    There is no fallback (ear clipping does not handle holes): a triangulation that
    does not map back onto the input vertices is a bug, reported as a RuntimeError
    (never seen on the shared polygons or the generated ones of
    tests/geometry/test_holes.py).
    """
    outer = vertices[rings[0][0] : rings[0][1]]
    holes = [vertices[start:stop] for start, stop in rings[1:]]
    tris = _cdt_indices(shapely.Polygon(outer, holes), vertices)
    if tris is None:
        raise RuntimeError("GEOS's triangulation added or moved a vertex")
    expected = len(vertices) - 2 + 2 * (len(rings) - 1)
    if len(tris) != expected:
        raise RuntimeError(f"GEOS's triangulation has {len(tris)} triangles, not {expected}")
    return _orient_ccw(tris, vertices)


def _ear_clip(vertices: FloatArray) -> IntArray:
    """Plain O(n^2) ear clipping (fallback only); accepts collinear vertices."""
    remaining = list(range(len(vertices)))
    out: list[tuple[int, int, int]] = []
    guard = 0
    while len(remaining) > 3 and guard < 4 * len(vertices) ** 2:
        guard += 1
        m = len(remaining)
        for pos in range(m):
            i, j, k = remaining[pos - 1], remaining[pos], remaining[(pos + 1) % m]
            a, b, c = vertices[i], vertices[j], vertices[k]
            if predicates.cross2(b - a, c - b) <= 0.0:
                continue
            others = vertices[[r for r in remaining if r not in (i, j, k)]]
            if others.size and np.any(_in_closed_triangle(others, a, b, c)):
                continue
            out.append((i, j, k))
            del remaining[pos]
            break
        else:  # only flat corners left: clip one anyway (zero-area triangle)
            out.append((remaining[-1], remaining[0], remaining[1]))
            del remaining[0]
    out.append((remaining[0], remaining[1], remaining[2]))
    return np.array(out, dtype=np.intp)


def _in_closed_triangle(
    points: FloatArray, a: FloatArray, b: FloatArray, c: FloatArray
) -> NDArray[np.bool_]:
    d1 = predicates.cross2(b - a, points - a)
    d2 = predicates.cross2(c - b, points - b)
    d3 = predicates.cross2(a - c, points - c)
    return (d1 >= 0.0) & (d2 >= 0.0) & (d3 >= 0.0)


# --------------------------------------------------------------------------- queries
class HasVisibilityIndex(Protocol):
    """What the queries take: anything that caches its polygon's :class:`VisibilityIndex`.

    :class:`~proute.geometry.Environment` is one (``env.visibility_index``, a declared
    cached property). The index knows its :class:`~proute.geometry.core.Boundary`, so
    this module needs nothing else of the environment and never imports it.
    """

    @property
    def visibility_index(self) -> VisibilityIndex[Boundary]:
        """The polygon's triangulation and per-vertex caches (built once)."""
        ...


def _index(env: HasVisibilityIndex) -> VisibilityIndex[Boundary]:
    return env.visibility_index


def visibility_polygon(env: HasVisibilityIndex, point: Any) -> FloatArray:
    """Vis(x), the visibility polygon of ``point`` in P (SPEC.md section 3).

    Parameters
    ----------
    env
        The environment.
    point
        (2,) query point in P (closed): interior, on an edge or on a vertex.

    Returns
    -------
    (m, 2) float64 CCW ring, not closed. Its vertices are polygon vertices and ray-shot
    points behind visible reflex vertices; for a boundary query point the point itself is
    a vertex. Visible needles (zero area) are omitted, see the module docstring.

    Raises
    ------
    OutsidePolygon
        If ``point`` is farther than ``eps`` from P.
    """
    return index_visibility_polygon(_index(env), point)


def index_visibility_polygon(index: VisibilityIndex[Any], point: Any) -> FloatArray:
    """:func:`visibility_polygon` from the index itself (any :class:`RingBoundary`).

    The entry for polygons with holes (:class:`~proute.geometry.holes.HoledEnvironment`,
    issue 19): the walk is the same, the triangulation has the holes' edges as
    boundary edges. Same arguments, result and errors as :func:`visibility_polygon`.
    """
    z = np.asarray(point, dtype=float).reshape(2)
    found = index.locate(z, index.boundary.eps)
    if found.size == 0:
        raise OutsidePolygon(
            f"query point ({z[0]:g}, {z[1]:g}) is not in the polygon",
            point=[float(z[0]), float(z[1])],
        )
    return _visibility_from(index.boundary, index, z, found)


def _visibility_from(
    env: RingBoundary, index: VisibilityIndex[Any], z: FloatArray, found: IntArray
) -> FloatArray:
    """Vis(z) given the triangles that contain z."""
    cones, on_boundary = _start_cones(env, index, z, found)
    out = [(float(z[0]), float(z[1]))] if on_boundary else []
    for a, b in cones:
        _expand(index, float(z[0]), float(z[1]), a, b, env.eps, out)
    return _clean_ring(out, env.eps)


def _start_cones(
    env: RingBoundary, index: VisibilityIndex[Any], z: FloatArray, found: IntArray
) -> tuple[list[tuple[int, int]], bool]:
    """The initial cones (edges of the containing triangles that z is not on), CCW.

    Returns the cones sorted by angle from a reference direction in the exterior (for a
    boundary point) or any direction (interior point), and whether z is on the boundary.
    """
    eps = env.eps
    zx, zy = float(z[0]), float(z[1])
    xs, ys = index.xs, index.ys
    cones: list[tuple[int, int]] = []
    boundary_edges: list[tuple[int, int]] = []
    for i, j, k in index.triangles[found].tolist():
        for a, b in ((i, j), (j, k), (k, i)):
            ax, ay, bx, by = xs[a] - zx, ys[a] - zy, xs[b] - zx, ys[b] - zy
            if _origin_segment_distance(ax, ay, bx, by) <= eps:
                if (b, a) not in index.third:
                    boundary_edges.append((a, b))
                continue
            if ax * by - ay * bx > eps * math.hypot(bx - ax, by - ay):
                cones.append((a, b))
    on_boundary = bool(boundary_edges)
    reference = _exterior_angle(env, z, boundary_edges[0]) if on_boundary else 0.0
    angles = [
        (math.atan2(index.ys[a] - z[1], index.xs[a] - z[0]) - reference) % (2.0 * math.pi)
        for a, _ in cones
    ]
    order = sorted(range(len(cones)), key=angles.__getitem__)
    return [cones[i] for i in order], on_boundary


def _origin_segment_distance(ax: float, ay: float, bx: float, by: float) -> float:
    """Distance from the origin to the segment [a, b] (scalar kernel)."""
    ex, ey = bx - ax, by - ay
    len2 = ex * ex + ey * ey
    t = 0.0 if len2 == 0.0 else min(1.0, max(0.0, -(ax * ex + ay * ey) / len2))
    return math.hypot(ax + t * ex, ay + t * ey)


def _exterior_angle(env: RingBoundary, z: FloatArray, edge: tuple[int, int]) -> float:
    """A direction (angle) from boundary point z that points out of P.

    At a vertex it is the bisector of the exterior angle; on an edge's interior, the
    outward normal. Cones are sorted by angle measured from it, so the ring starts just
    after z's exterior gap.
    """
    a, b = edge
    if float(np.hypot(*(z - env.vertices[a]))) <= env.eps:
        k = a
    elif float(np.hypot(*(z - env.vertices[b]))) <= env.eps:
        k = b
    else:
        e = env.vertices[b] - env.vertices[a]
        return math.atan2(e[1], e[0]) - 0.5 * math.pi
    v = env.vertices[k]
    # ring-aware neighbours (a hole's vertex, issue 19): for one ring these are the
    # vertices (k + 1) % n and k - 1 as before
    nxt = env.vertices[env.next_vertex[k]] - v
    prv = env.vertices[env.prev_vertex[k]] - v
    start = math.atan2(nxt[1], nxt[0])
    interior = (math.atan2(prv[1], prv[0]) - start) % (2.0 * math.pi)
    return start - 0.5 * (2.0 * math.pi - interior)


def _expand(
    index: VisibilityIndex[Any],
    zx: float,
    zy: float,
    a0: int,
    b0: int,
    eps: float,
    out: list[tuple[float, float]],
) -> None:
    """Walk the triangulation from edge (a0, b0) with the cone (z->a0, z->b0).

    Appends the visible boundary pieces to ``out`` in CCW order. Cones are
    ``(a, b, right, left)``: the entry edge a -> b (z on its left) and the vertices the
    right and left rays pass through.
    """
    xs, ys, third = index.xs, index.ys, index.third
    hypot = math.hypot
    stack = [(a0, b0, a0, b0)]
    pop, push = stack.pop, stack.append
    while stack:
        a, b, right, left = pop()
        c = third.get((b, a))
        if c is None:
            _emit(xs, ys, zx, zy, a, b, right, left, out)
            continue
        cx, cy = xs[c] - zx, ys[c] - zy
        rx, ry = xs[right] - zx, ys[right] - zy
        lx, ly = xs[left] - zx, ys[left] - zy
        # signed distances of c from the two ray lines: > 0 left of the right ray,
        # < 0 right of the left ray
        side_r = (rx * cy - ry * cx) / hypot(rx, ry)
        side_l = (lx * cy - ly * cx) / hypot(lx, ly)
        if side_r <= eps:
            push((c, b, right, left))
        elif side_l >= -eps:
            push((a, c, right, left))
        else:
            push((c, b, c, left))
            push((a, c, right, c))


def _emit(
    xs: list[float],
    ys: list[float],
    zx: float,
    zy: float,
    a: int,
    b: int,
    right: int,
    left: int,
    out: list[tuple[float, float]],
) -> None:
    """Append the part of polygon edge a -> b between the rays z->right and z->left."""
    ax, ay, bx, by = xs[a], ys[a], xs[b], ys[b]
    ex, ey = bx - ax, by - ay
    if right == a:
        out.append((ax, ay))
    else:
        out.append(
            _ray_edge_point(xs[right] - zx, ys[right] - zy, zx - ax, zy - ay, ax, ay, ex, ey, 0.0)
        )
    if left == b:
        out.append((bx, by))
    else:
        out.append(
            _ray_edge_point(xs[left] - zx, ys[left] - zy, zx - ax, zy - ay, ax, ay, ex, ey, 1.0)
        )


def _ray_edge_point(
    dx: float,
    dy: float,
    qx: float,
    qy: float,
    ax: float,
    ay: float,
    ex: float,
    ey: float,
    fallback: float,
) -> tuple[float, float]:
    """Where the line z + t d meets edge a + s e (q = z - a); s clipped to [0, 1]."""
    denom = dx * ey - dy * ex
    if denom == 0.0:
        s = fallback
    else:
        s = min(1.0, max(0.0, (dx * qy - dy * qx) / denom))
    return (ax + s * ex, ay + s * ey)


def _clean_ring(points: list[tuple[float, float]], eps: float) -> FloatArray:
    """Drop consecutive duplicates (within eps, cyclically) from the emitted ring."""
    ring: list[tuple[float, float]] = []
    for p in points:
        if ring and abs(p[0] - ring[-1][0]) <= eps and abs(p[1] - ring[-1][1]) <= eps:
            continue
        ring.append(p)
    while (
        len(ring) > 1
        and abs(ring[0][0] - ring[-1][0]) <= eps
        and abs(ring[0][1] - ring[-1][1]) <= eps
    ):
        ring.pop()
    return np.array(ring, dtype=float).reshape(-1, 2)


def vertex_visibility(env: HasVisibilityIndex, k: int) -> FloatArray:
    """Vis(v_k), cached per vertex on the environment (used by star regions and R').

    Parameters
    ----------
    env
        The environment.
    k
        Vertex index.

    Returns
    -------
    (m, 2) CCW ring, see :func:`visibility_polygon`.
    """
    cache = _index(env).vertex_rings
    ring = cache.get(k)
    if ring is None:
        index = _index(env)
        fan = np.nonzero((index.triangles == k).any(axis=1))[0]
        ring = _visibility_from(index.boundary, index, index.boundary.vertices[k], fan)
        ring.setflags(write=False)
        cache[k] = ring
    return ring


def vertex_visibility_shapes(
    env: HasVisibilityIndex, k: int
) -> tuple[shapely.Polygon, shapely.Polygon]:
    """Vis(v_k) as prepared shapely polygons: exact, and grown by 10 eps (cached).

    The shadows (:mod:`proute.geometry.shadows`) and the speed table's pocket bounds
    (:mod:`proute.speeds`) test points and route edges against them: a point outside
    the grown one does not see v_k, one inside the exact one does (SPEC.md 3, 4).

    Parameters
    ----------
    env
        The environment.
    k
        Vertex index.

    Returns
    -------
    (exact, grown): the ring of :func:`vertex_visibility` and its 10 eps buffer.
    """
    index = _index(env)
    shapes = index.vertex_shapes.get(k)
    if shapes is None:
        exact = shapely.Polygon(vertex_visibility(env, k))
        grown = exact.buffer(10 * index.boundary.eps)
        shapely.prepare(exact)
        shapely.prepare(grown)
        shapes = index.vertex_shapes[k] = (exact, grown)
    return shapes


def vertex_seen_by(env: HasVisibilityIndex, k: int, geometry: shapely.Geometry) -> bool:
    """Whether some point of ``geometry`` sees v_k: it meets Vis(v_k) grown by 10 eps.

    The closed-P meaning of :mod:`proute.geometry.sight` for a set of viewpoints (a
    route), with 10 eps of slack so that a route grazing Vis(v_k)'s boundary counts
    (SPEC.md section 6: every reflex vertex the route sees needs a representative).

    Parameters
    ----------
    env
        The environment.
    k
        Vertex index.
    geometry
        A shapely geometry (the route's segments or points).

    Notes
    -----
    Vis(v_k) is :func:`visibility_polygon` at v_k's position, not the cached
    :func:`vertex_visibility` (which starts from the triangles at v_k only): this is
    the representatives' predicate as it was, kept to the bit (issue 14).
    """
    boundary = _index(env).boundary
    vis = grown_visibility_polygon(env, np.asarray(boundary.vertices[k], dtype=float))
    return bool(vis.intersects(geometry))


def grown_visibility_polygon(env: HasVisibilityIndex, point: Any) -> shapely.Polygon:
    """Vis(x) as a shapely polygon grown by 10 eps (not prepared, not cached).

    The tolerance of Algorithm 3 and of the representatives (SPEC.md sections 3, 6): a
    geometry that meets it has a point that sees x, up to 10 eps. Tracking's start and
    its nearest seeing route point build the same polygon.

    Parameters
    ----------
    env
        The environment.
    point
        (2,) a point of P.
    """
    ring = visibility_polygon(env, point)
    return shapely.Polygon(ring).buffer(10 * _index(env).boundary.eps)


def visible_mask(env: HasVisibilityIndex, point: Any, targets: Any) -> NDArray[np.bool_]:
    """Line of sight from one point to many (SPEC.md sections 0 and 3).

    Parameters
    ----------
    env
        The environment.
    point
        (2,) viewpoint in P.
    targets
        (m, 2) points.

    Returns
    -------
    (m,) bool: ``targets[i]`` lies in the closed Vis(point) (tolerance ``eps``). Agrees
    with :meth:`Environment.segment_in_polygon` except within ``eps`` of the region's
    boundary and on visible needles (module docstring).
    """
    ring = visibility_polygon(env, point)
    pts = np.asarray(targets, dtype=float).reshape(-1, 2)
    eps = _index(env).boundary.eps
    return predicates.points_in_polygon(pts, ring, np.roll(ring, -1, axis=0), eps)


def star_region_contains(env: Boundary, k: int, points: Any) -> NDArray[np.bool_]:
    """Whether points lie in R(v_k), exactly (needles included), SPEC.md section 2.

    Parameters
    ----------
    env
        The environment.
    k
        Index of a reflex vertex.
    points
        (m, 2) points.

    Returns
    -------
    (m,) bool: in the closed wedge of v_k (tolerance ``eps``) and seen from v_k by
    :meth:`Environment.segment_in_polygon`. Every point of the cuts of v_k passes.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    out = env.in_wedge(k, pts)
    # the closed-P line of sight (proute.geometry.sight), for the points in the wedge
    wedge = np.nonzero(out)[0]
    out[wedge] = segments_from(env, env.vertices[k], pts[wedge])
    return out


def star_region_ring(env: HasVisibilityIndex, k: int) -> FloatArray:
    """R(v_k) = Vis(v_k) ∩ closed wedge of C+(v_k), C-(v_k) (SPEC.md section 2).

    Parameters
    ----------
    env
        The environment.
    k
        Index of a reflex vertex.

    Returns
    -------
    (m, 2) CCW ring, not closed.

    Notes
    -----
    The wedge is convex (its angle is 2 pi minus the interior angle, below pi), so it is
    clipped as a pentagon that covers the wedge's sector of radius 2 diam(P). The cuts
    of v_k run along the wedge's rays and lie on the boundary of R(v_k), except past a
    vertex the cut ray grazes with the obstacle on the wedge's side (a cut that runs
    along a collinear wall, e.g. scene "step"): there R(v_k) is a needle, which the ring
    (a simple polygon) omits. Use :func:`star_region_contains` for membership: it is
    exact, needles included.
    """
    boundary = _index(env).boundary
    v = boundary.vertices[k]
    d_plus, d_minus = boundary.wedge_directions(k)
    mid = d_plus + d_minus
    mid = mid / np.hypot(*mid)
    reach = 2.0 * boundary.diam
    wedge = shapely.Polygon(
        v + reach * np.array([[0.0, 0.0], d_plus, d_plus + mid, d_minus + mid, d_minus])
    )
    vis = shapely.Polygon(vertex_visibility(env, k))
    region = shapely.intersection(shapely.make_valid(vis), shapely.make_valid(wedge))
    polygons = [g for g in shapely.get_parts(region) if isinstance(g, shapely.Polygon)]
    best = max(polygons, key=lambda g: g.area)
    ring = np.asarray(best.exterior.coords, dtype=float)[:-1]
    if signed_area(ring) < 0.0:
        ring = ring[::-1].copy()
    return ring
