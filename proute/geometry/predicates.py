"""Tolerant geometric predicates on a simple polygon (SPEC.md section 0).

All predicates treat P as *closed* (the boundary belongs to P) and use one length
tolerance ``eps`` (SPEC.md: ``1e-9 * diam(P)``), never an absolute constant.

The central tool is :func:`segment_contacts`: the parameters ``t`` in ``[0, 1]`` where a
segment touches or crosses the boundary. Between two consecutive contacts a segment is
either wholly inside or wholly outside P, so testing one midpoint per piece decides
containment exactly up to ``eps``. This handles the degeneracies SPEC.md lists (rays
through vertices, segments along collinear walls, grazing a reflex vertex) without
special cases.

These are plain numpy kernels over the edge arrays ``starts`` (n, 2) and ``ends`` (n, 2)
(edge k runs from ``starts[k]`` to ``ends[k]``); :class:`proute.geometry.core.Boundary`
owns the arrays and wraps the kernels.
"""

from __future__ import annotations

import math
from functools import cache
from typing import Any

import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic
from numpy.typing import NDArray

from proute.jit import njit

__all__ = [
    "RayShooter",
    "cross2",
    "inward_directions",
    "point_segment_distance",
    "points_in_polygon",
    "ray_exit",
    "ray_exit_reference",
    "segment_contacts",
    "segment_in_polygon",
]

FloatArray = NDArray[np.float64]


def inward_directions(
    vertices: FloatArray, prev_vertex: NDArray[np.int64], next_vertex: NDArray[np.int64], ks: Any
) -> FloatArray:
    """Unit vectors into P at polygon vertices ``ks``: the sum of their two edges' left
    normals, normalised (P lies left of every edge, on any ring); zero at a spike.

    At a reflex vertex this is the interior bisector; at a straight angle the edge's
    normal. Used to move path bends and candidate points just off the boundary
    (:mod:`proute.cut_paths`, :mod:`proute.coverage`).
    """
    k = np.asarray(ks, dtype=np.int64).reshape(-1)
    p = vertices[k]
    a = p - vertices[prev_vertex[k]]
    b = vertices[next_vertex[k]] - p
    normal = np.stack([-a[:, 1], a[:, 0]], axis=1) / np.hypot(a[:, 0], a[:, 1])[:, None] + (
        np.stack([-b[:, 1], b[:, 0]], axis=1) / np.hypot(b[:, 0], b[:, 1])[:, None]
    )
    norm = np.hypot(normal[:, 0], normal[:, 1])
    safe = np.where(norm > 0.0, norm, 1.0)
    return np.where((norm > 0.0)[:, None], normal / safe[:, None], 0.0)


def cross2(a: FloatArray, b: FloatArray) -> FloatArray:
    """z-component of the cross product of 2-vectors (broadcasting over leading axes)."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def point_segment_distance(points: FloatArray, starts: FloatArray, ends: FloatArray) -> FloatArray:
    """Distances from every point to every segment, shape (m, n).

    Parameters
    ----------
    points
        (m, 2) query points.
    starts, ends
        (n, 2) segment endpoints.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    d = ends - starts  # (n, 2)
    len2 = np.einsum("ij,ij->i", d, d)
    len2 = np.where(len2 > 0.0, len2, 1.0)
    rel = points[:, None, :] - starts[None, :, :]  # (m, n, 2)
    t = np.clip(np.einsum("mnj,nj->mn", rel, d) / len2, 0.0, 1.0)
    closest = starts[None, :, :] + t[..., None] * d[None, :, :]
    diff = points[:, None, :] - closest
    return np.sqrt(np.einsum("mnj,mnj->mn", diff, diff))


def points_in_polygon(
    points: FloatArray, starts: FloatArray, ends: FloatArray, eps: float
) -> NDArray[np.bool_]:
    """Closed point-in-polygon test with tolerance, vectorised.

    A point is inside if the crossing number is odd or it lies within ``eps`` of the
    boundary.

    Parameters
    ----------
    points
        (m, 2) query points.
    starts, ends
        (n, 2) polygon edges.
    eps
        Length tolerance.

    Returns
    -------
    (m,) boolean array.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    x = points[:, 0:1]
    y = points[:, 1:2]
    x1, y1 = starts[None, :, 0], starts[None, :, 1]
    x2, y2 = ends[None, :, 0], ends[None, :, 1]
    straddle = (y1 > y) != (y2 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
    crossings = np.count_nonzero(straddle & (x < x_at), axis=1)
    inside = (crossings % 2) == 1
    if eps > 0.0 and not inside.all():
        # only points the crossing number puts outside can be within eps of the boundary
        out = np.nonzero(~inside)[0]
        near = point_segment_distance(points[out], starts, ends).min(axis=1) <= eps
        inside[out[near]] = True
    return inside


def segment_contacts(
    a: FloatArray, b: FloatArray, starts: FloatArray, ends: FloatArray, eps: float
) -> tuple[FloatArray, FloatArray]:
    """Parameters where segment [a, b] meets the boundary, with boundary locations.

    Contacts are (i) polygon vertices within ``eps`` of the segment and (ii) proper
    crossings of an edge's interior. The segment's own endpoints are *not* included
    (callers add 0 and 1 as needed).

    Parameters
    ----------
    a, b
        Segment endpoints, shape (2,).
    starts, ends
        (n, 2) polygon edges; vertex k is ``starts[k]``.
    eps
        Length tolerance.

    Returns
    -------
    t : (c,) float array
        Sorted contact parameters in the open interval (0, 1) (up to ``eps`` in length).
    where : (c,) float array
        Boundary location of each contact as ``edge_index + parameter`` (so vertex k is
        ``k + 0.0``).
    """
    d = b - a
    length2 = float(d @ d)
    if length2 <= eps * eps:
        return np.empty(0), np.empty(0)
    length = np.sqrt(length2)
    tol_t = eps / length

    # (i) vertices near the segment
    rel = starts - a
    t_v = (rel @ d) / length2
    perp = np.abs(cross2(d[None, :], rel)) / length
    near = (perp <= eps) & (t_v > tol_t) & (t_v < 1.0 - tol_t)
    t_list = [t_v[near]]
    w_list = [np.nonzero(near)[0].astype(float)]

    # (ii) proper crossings: edge endpoints strictly on opposite sides of the segment's
    # line and segment endpoints strictly on opposite sides of the edge's line.
    e = ends - starts
    e_len = np.sqrt(np.einsum("ij,ij->i", e, e))
    e_len = np.where(e_len > 0.0, e_len, 1.0)
    side_s = cross2(d[None, :], starts - a) / length
    side_e = cross2(d[None, :], ends - a) / length
    side_a = cross2(e, a[None, :] - starts) / e_len
    side_b = cross2(e, b[None, :] - starts) / e_len
    proper = (((side_s > eps) & (side_e < -eps)) | ((side_s < -eps) & (side_e > eps))) & (
        ((side_a > eps) & (side_b < -eps)) | ((side_a < -eps) & (side_b > eps))
    )
    if np.any(proper):
        idx = np.nonzero(proper)[0]
        denom = cross2(d[None, :], e[idx])
        # a + t d = s_k + u e_k  =>  t = cross(s_k - a, e_k) / cross(d, e_k)
        t_c = cross2(starts[idx] - a, e[idx]) / denom
        u_c = cross2(starts[idx] - a, np.broadcast_to(d, e[idx].shape)) / denom
        t_list.append(t_c)
        w_list.append(idx + np.clip(u_c, 0.0, 1.0 - 1e-15))
    t = np.concatenate(t_list)
    where = np.concatenate(w_list)
    order = np.argsort(t, kind="stable")
    return t[order], where[order]


def _piece_midpoints(a: FloatArray, b: FloatArray, t: FloatArray, tol_t: float) -> FloatArray:
    """Midpoints of the pieces of [a, b] between consecutive contact parameters."""
    knots = np.concatenate(([0.0], t, [1.0]))
    lo, hi = knots[:-1], knots[1:]
    keep = (hi - lo) > tol_t
    mids = 0.5 * (lo[keep] + hi[keep])
    return a[None, :] + mids[:, None] * (b - a)[None, :]


def segment_in_polygon(
    a: FloatArray, b: FloatArray, starts: FloatArray, ends: FloatArray, eps: float
) -> bool:
    """Whether the closed segment [a, b] lies in the closed polygon (tolerance ``eps``).

    This is the line-of-sight predicate of SPEC.md section 0: grazing a reflex vertex
    or running along an edge is allowed.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    t, _ = segment_contacts(a, b, starts, ends, eps)
    length = float(np.hypot(*(b - a)))
    tol_t = eps / length if length > 0 else 1.0
    probes = np.vstack([a[None, :], b[None, :], _piece_midpoints(a, b, t, tol_t)])
    return bool(np.all(points_in_polygon(probes, starts, ends, eps)))


def ray_exit_reference(
    origin: FloatArray,
    direction: FloatArray,
    starts: FloatArray,
    ends: FloatArray,
    eps: float,
    reach: float,
    stop_side: int = 0,
) -> tuple[FloatArray, float] | None:
    """:func:`ray_exit` in numpy, its first form: the test oracle of :class:`RayShooter`
    and its fallback (same arguments, same result; the rule is :func:`ray_exit`'s).

    O(n) distance test per piece that the crossing number puts outside: O(n^2) per ray
    along a collinear wall run (issue 15), which is why :class:`RayShooter` replaced it.
    """
    origin = np.asarray(origin, dtype=float)
    u = np.asarray(direction, dtype=float)
    u = u / np.hypot(*u)
    far = origin + 2.0 * reach * u
    t, where = segment_contacts(origin, far, starts, ends, eps)
    total = 2.0 * reach
    tol_t = eps / total
    knots = np.concatenate(([0.0], t, [1.0]))
    mids = 0.5 * (knots[:-1] + knots[1:])
    gaps = knots[1:] - knots[:-1]
    probes = origin[None, :] + (mids * total)[:, None] * u[None, :]
    # Crossing numbers for every piece first; the eps test (a piece running along the
    # boundary counts as inside) is O(n) per probe, so it runs only on the pieces the
    # crossing number puts outside, in order, until a real exit is found.
    inside = points_in_polygon(probes, starts, ends, 0.0) | (gaps <= tol_t)
    # stop[c]: (stop_side) contact c is a vertex whose boundary leaves the ray on the
    # region's side, so the ray ends there
    stop = np.zeros(t.size, dtype=bool)
    if stop_side and t.size:
        n = len(starts)
        is_vertex = np.abs(where - np.round(where)) == 0.0
        idx = np.round(where).astype(np.int64) % n
        for nb in (idx - 1, (idx + 1) % n):
            side = cross2(u[None, :], starts[nb] - origin[None, :])
            stop |= is_vertex & (side * stop_side > eps)
    first_stop = int(np.argmax(stop)) if stop.any() else t.size
    for piece in np.nonzero(~inside)[0].tolist():
        if piece - 1 >= first_stop:
            break
        near = point_segment_distance(probes[piece : piece + 1], starts, ends).min() <= eps
        if near:
            continue  # the piece runs along the boundary: still in P
        if piece == 0:
            return None  # the ray leaves P at once
        c = piece - 1  # the ray ends at the contact that starts this piece
        return origin + knots[c + 1] * total * u, float(where[c])
    if first_stop < t.size:
        return origin + knots[first_stop + 1] * total * u, float(where[first_stop])
    return None  # unreachable for a bounded P: the far end is outside


def ray_exit(
    origin: FloatArray,
    direction: FloatArray,
    starts: FloatArray,
    ends: FloatArray,
    eps: float,
    reach: float,
    stop_side: int = 0,
) -> tuple[FloatArray, float] | None:
    """Where the ray from ``origin`` along ``direction`` ends: it leaves P, or it meets
    the boundary from the side ``stop_side``.

    SPEC.md section 1 says "first boundary point". In general position that is where
    the ray leaves P; at a degenerate contact (the ray grazes a vertex, or runs along a
    collinear wall) the two readings differ, and the right one depends on the side of
    the region the chord bounds (the pocket, or a shadow):

    - the boundary touches the ray from the region's side (``stop_side``: +1 left of the
      ray, -1 right): the region ends there, beyond it lies another part of P that the
      region's points cannot see past the contact, so the ray stops;
    - the boundary touches it from the other side: the region goes on past the contact,
      so the ray goes on (stopping there would give a chord that does not separate the
      region from the rest of P).

    With ``stop_side = 0`` only exits stop the ray. The answer is
    :func:`ray_exit_reference`'s (the same float operations, :class:`RayShooter`); build
    a :class:`RayShooter` once to shoot many rays in one polygon.

    Parameters
    ----------
    origin
        (2,) start point, in P.
    direction
        (2,) direction (need not be unit).
    starts, ends
        (n, 2) polygon edges; vertex k is ``starts[k]``.
    eps
        Length tolerance.
    reach
        A length larger than the polygon's diameter.
    stop_side
        +1, -1 or 0, see above.

    Returns
    -------
    (point, where) with ``where = edge_index + parameter`` of the end point, or None if
    the ray leaves P at once (the first piece is outside).
    """
    return RayShooter(starts, ends, eps, reach).shoot(origin, direction, stop_side)


class RayShooter:
    """:func:`ray_exit` for many rays in one polygon: the edge data built once, one
    compiled pass per ray.

    Why (issue 15): the numpy form (:func:`ray_exit_reference`) tests every piece of the
    ray that the crossing number puts outside with its own O(n) distance test, and a
    ray along a collinear wall run (a comb's base) has O(n) such pieces: O(n^2) per ray,
    O(n^3) for the cuts of a comb (1000 vertices: 10 s). :func:`_ray_exit_kernel` walks
    the pieces in order and stops where the numpy form stops; a piece's distance test
    only looks at the edges within a few eps of the ray's line whose extent along the
    ray overlaps the piece's midpoint (a sweep, in order along the ray), and its
    crossing number runs only when that test finds the piece off the boundary.

    Same answers: every value the numpy form computes elementwise (sides, crossings,
    contact parameters, probes, crossing numbers) is computed with the same float
    operations in the same order; the values numpy computes through BLAS or einsum,
    whose fused multiply-adds a loop cannot reproduce bit for bit (the contact
    parameters of vertices ``(starts - a) @ d``, the edge lengths), are computed with
    numpy as before and passed in. The one comparison that remains, a probe's distance
    to an edge against eps, falls back to :func:`ray_exit_reference` for the whole ray
    when it lies within rounding of eps (``_AMBIGUOUS`` code): so the result is always
    the reference's (tests/geometry/test_cuts.py checks it on the shared and generated
    polygons).

    Parameters
    ----------
    starts, ends
        (n, 2) polygon edges; vertex k is ``starts[k]``.
    eps
        Length tolerance.
    reach
        A length larger than the polygon's diameter.
    """

    def __init__(self, starts: FloatArray, ends: FloatArray, eps: float, reach: float) -> None:
        self.starts = np.asarray(starts, dtype=float)
        self.ends = np.asarray(ends, dtype=float)
        self.eps = float(eps)
        self.reach = float(reach)
        e = self.ends - self.starts
        # segment_contacts' edge lengths, computed as there (einsum), once
        e_len = np.sqrt(np.einsum("ij,ij->i", e, e))
        e_len = np.where(e_len > 0.0, e_len, 1.0)
        col = np.ascontiguousarray
        scale = float(np.abs(self.starts).max()) if len(self.starts) else 0.0
        self._rel = np.empty_like(self.starts)
        slab_start, slab_edges, slab_y0, slab_h = _build_slabs(
            col(self.starts[:, 1]), col(self.ends[:, 1])
        )
        self._edges = (
            col(self.starts[:, 0]),
            col(self.starts[:, 1]),
            col(self.ends[:, 0]),
            col(self.ends[:, 1]),
            col(e[:, 0]),
            col(e[:, 1]),
            col(e_len),
            self.eps,
            scale,
            slab_y0,
            slab_h,
            slab_start,
            slab_edges,
        )

    def shoot(
        self, origin: FloatArray, direction: FloatArray, stop_side: int = 0
    ) -> tuple[FloatArray, float] | None:
        """:func:`ray_exit` of one ray (see there for the arguments and the result)."""
        origin = np.asarray(origin, dtype=float)
        u = np.asarray(direction, dtype=float)
        u = u / np.hypot(*u)
        far = origin + 2.0 * self.reach * u
        # segment_contacts' values computed with numpy (BLAS), as there
        d = far - origin
        length2 = float(d @ d)
        eps = self.eps
        if not length2 > eps * eps or not np.all(np.isfinite(far)):
            return ray_exit_reference(
                origin, direction, self.starts, self.ends, eps, self.reach, stop_side
            )
        length = np.sqrt(length2)
        # ``starts - origin`` (elementwise, so the same values; numpy's broadcast over
        # (n, 2) costs ~20 us), then numpy's matrix product as in segment_contacts
        _subtract_point(self.starts, float(origin[0]), float(origin[1]), self._rel)
        t_v = (self._rel @ d) / length2
        total = 2.0 * self.reach
        code, knot, where = _ray_exit_kernel(
            float(origin[0]),
            float(origin[1]),
            float(u[0]),
            float(u[1]),
            float(far[0]),
            float(far[1]),
            float(d[0]),
            float(d[1]),
            float(length),
            float(eps / length),
            float(total),
            float(eps / total),
            t_v,
            int(stop_side),
            *self._edges,
        )
        if code == _LEAVES:
            return None
        if code == _AMBIGUOUS:
            return ray_exit_reference(
                origin, direction, self.starts, self.ends, eps, self.reach, stop_side
            )
        return origin + knot * total * u, float(where)

    def shoot_many(
        self, origins: FloatArray, directions: FloatArray, stop_sides: NDArray[np.int64]
    ) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
        """:meth:`shoot` of every ray ``(origins[i], directions[i], stop_sides[i])``.

        One compiled pass over the rays (:func:`_shoot_many_kernel`) instead of one Python
        call each (issue 15: at 40 vertices the calls were 10x the ray-shot floor). The
        two dot products that :meth:`shoot` leaves to numpy's BLAS are computed in the
        kernel with the fused multiply-adds this machine's BLAS uses
        (:func:`blas_dots_reproduced` checks that once per process; where it fails every
        ray goes through :meth:`shoot`), and a ray the kernel cannot decide exactly goes
        through :meth:`shoot` too: so every answer is :meth:`shoot`'s, bit for bit.

        Returns
        -------
        (points (r, 2), wheres (r,), ends (r,)): where ``ends[i]``, ray i ends at
        ``points[i]``, boundary location ``wheres[i]`` (:meth:`shoot`'s pair); elsewhere
        it leaves P at once (:meth:`shoot`'s None) and the row holds zeros.
        """
        origins = np.ascontiguousarray(origins, dtype=float).reshape(-1, 2)
        directions = np.asarray(directions, dtype=float).reshape(-1, 2)
        sides = np.asarray(stop_sides, dtype=np.int64).reshape(-1)
        r = len(origins)
        if blas_dots_reproduced():
            # shoot's elementwise numpy operations, on every ray at once (the same values)
            u = directions / np.hypot(directions[:, 0], directions[:, 1])[:, None]
            total = 2.0 * self.reach
            far = origins + total * u
            codes, knots, wheres = _shoot_many_kernel(origins, u, far, sides, total, self._edges)
            points = origins + (knots * total)[:, None] * u
        else:
            codes = np.full(r, _AMBIGUOUS)
            points, wheres = np.zeros((r, 2)), np.zeros(r)
        ends = codes == _ENDS
        for i in np.nonzero(codes == _AMBIGUOUS)[0].tolist():
            one = self.shoot(origins[i], directions[i], int(sides[i]))
            if one is not None:
                points[i], wheres[i], ends[i] = one[0], one[1], True
        points[~ends] = 0.0
        wheres[~ends] = 0.0
        return points, wheres, ends


@intrinsic
def _fma(typingctx, a, b, c):  # type: ignore[no-untyped-def]
    """``a * b + c`` with one rounding (LLVM's ``llvm.fma.f64``; numba has no fma)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        double = ir.DoubleType()
        fnty = ir.FunctionType(double, [double, double, double])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.fma.f64")
        return builder.call(fn, args)

    return sig, codegen


@njit
def _blas_forms(rel, d):  # type: ignore[no-untyped-def]
    """(``rel @ d`` (m,), ``d @ d``) as :func:`_shoot_many_kernel` computes them."""
    out = np.empty(rel.shape[0])
    for k in range(rel.shape[0]):
        out[k] = _fma(rel[k, 0], d[0], rel[k, 1] * d[1])
    return out, _fma(d[1], d[1], d[0] * d[0])


@cache
def blas_dots_reproduced() -> bool:
    """Whether :func:`_shoot_many_kernel`'s two dot products equal numpy's, bit for bit.

    :meth:`RayShooter.shoot` computes ``(starts - origin) @ d`` and ``d @ d`` with numpy,
    i.e. with BLAS (dgemv, ddot), whose kernels use fused multiply-adds in an order a
    compiled loop cannot know; measured here (OpenBLAS 0.3.31, x86-64 with AVX-512):
    ``fma(r0, d0, r1 * d1)`` and ``fma(d1, d1, d0 * d0)``, on every one of 6357 and 20000
    random cases. This checks those forms once per process on seeded random data of
    every size from 1 to 70 rows and a few larger ones, magnitudes 1e-3 to 1e3; any
    difference and :meth:`RayShooter.shoot_many` shoots through :meth:`shoot` instead.
    """
    rng = np.random.default_rng(15)
    for m in [*range(1, 71), 127, 500, 1001, 2048]:
        rel = rng.normal(size=(m, 2)) * 10.0 ** rng.uniform(-3.0, 3.0, size=(m, 1))
        d = rng.normal(size=2) * 10.0 ** rng.uniform(-3.0, 3.0, size=2)
        t_v, length2 = _blas_forms(rel, d)
        if not (np.array_equal(t_v, rel @ d) and length2 == float(d @ d)):
            return False
    return True


@njit
def _shoot_many_kernel(origins, u, far, stop_sides, total, edges):  # type: ignore[no-untyped-def]
    """:meth:`RayShooter.shoot`'s kernel part for every ray: (codes, knots, wheres).

    Code ``_AMBIGUOUS`` also where shoot would call the numpy form at once (a zero or
    non-finite far end). ``edges``: RayShooter's edge data (_ray_exit_kernel's last
    arguments).
    """
    sx, sy, eps = edges[0], edges[1], edges[7]
    r = origins.shape[0]
    n = sx.shape[0]
    codes = np.empty(r, np.int64)
    knots = np.zeros(r)
    wheres = np.zeros(r)
    t_v = np.empty(n)
    for i in range(r):
        ax = origins[i, 0]
        ay = origins[i, 1]
        bx = far[i, 0]
        by = far[i, 1]
        dx = bx - ax
        dy = by - ay
        length2 = _fma(dy, dy, dx * dx)
        if not length2 > eps * eps or not (math.isfinite(bx) and math.isfinite(by)):
            codes[i] = _AMBIGUOUS
            continue
        length = math.sqrt(length2)
        for k in range(n):
            t_v[k] = _fma(sx[k] - ax, dx, (sy[k] - ay) * dy) / length2
        code, knot, where = _ray_exit_kernel(
            ax,
            ay,
            u[i, 0],
            u[i, 1],
            bx,
            by,
            dx,
            dy,
            length,
            eps / length,
            total,
            eps / total,
            t_v,
            stop_sides[i],
            *edges,
        )
        codes[i] = code
        knots[i] = knot
        wheres[i] = where
    return codes, knots, wheres


@njit
def _slab_of(y, y0, h, count):  # type: ignore[no-untyped-def]
    """The slab of height y: floor((y - y0) / h) clamped to [0, count) (monotone in y)."""
    s = math.floor((y - y0) / h)
    if not s >= 0.0:
        return 0
    if s > count - 1:
        return count - 1
    return int(s)


@njit
def _build_slabs(sy, qy):  # type: ignore[no-untyped-def]
    """Horizontal slabs of P with the non-horizontal edges whose y-range meets each.

    Returns (start (B + 1,), edges, y0, h): slab b's edges are ``edges[start[b]:start[b
    + 1]]`` in increasing order. An edge that straddles a probe's height y (the crossing
    number's test ``(sy > y) != (qy > y)``) has min(sy, qy) <= y <= max(sy, qy), so, as
    :func:`_slab_of` is monotone, it is listed in y's slab: the crossing number over the
    slab's edges is the one over all edges (the same tests; the others never straddle).
    B starts at n and halves while the lists would hold more than 32 n + 1024 entries.
    """
    n = sy.shape[0]
    y0 = np.inf
    y1 = -np.inf
    for k in range(n):
        y0 = min(y0, sy[k])
        y1 = max(y1, sy[k])
    count = max(n, 1)
    while True:
        h = (y1 - y0) / count
        if not (h > 0.0 and math.isfinite(h)):
            count = 1
            h = 1.0
        sizes = np.zeros(count + 1, np.int64)
        for k in range(n):
            if sy[k] == qy[k]:
                continue  # a horizontal edge never straddles
            b0 = _slab_of(min(sy[k], qy[k]), y0, h, count)
            b1 = _slab_of(max(sy[k], qy[k]), y0, h, count)
            for b in range(b0, b1 + 1):
                sizes[b + 1] += 1
        if count == 1 or sizes.sum() <= 32 * n + 1024:
            break
        count = max(count // 2, 1)
    start = np.cumsum(sizes)
    fill = start[:-1].copy()
    edges = np.empty(start[count], np.int64)
    for k in range(n):
        if sy[k] == qy[k]:
            continue
        b0 = _slab_of(min(sy[k], qy[k]), y0, h, count)
        b1 = _slab_of(max(sy[k], qy[k]), y0, h, count)
        for b in range(b0, b1 + 1):
            edges[fill[b]] = k
            fill[b] += 1
    return start, edges, y0, h


@njit
def _subtract_point(points, x, y, out):  # type: ignore[no-untyped-def]
    """``out[:] = points - (x, y)``."""
    for k in range(points.shape[0]):
        out[k, 0] = points[k, 0] - x
        out[k, 1] = points[k, 1] - y


@njit
def _crossing_inside(px, py, sx, sy, qy, ex, ey, slab_y0, slab_h, slab_start, slab_edges):  # type: ignore[no-untyped-def]
    """points_in_polygon's crossing number (eps = 0) of (px, py) over its slab's edges."""
    b = _slab_of(py, slab_y0, slab_h, slab_start.shape[0] - 1)
    inside = False
    for j in range(slab_start[b], slab_start[b + 1]):
        k = slab_edges[j]
        if (sy[k] > py) != (qy[k] > py):
            x_at = sx[k] + (py - sy[k]) * ex[k] / ey[k]
            if px < x_at:
                inside = not inside
    return inside


@njit
def _line_crossings(px, py, sx, sy, qy, ex, ey, slab_y0, slab_h, slab_start, slab_edges):  # type: ignore[no-untyped-def]
    """(sorted x_at, count) of the edges that straddle height py: the crossing number of
    any probe at that height is the parity of the x_at above its abscissa."""
    b = _slab_of(py, slab_y0, slab_h, slab_start.shape[0] - 1)
    out = np.empty(slab_start[b + 1] - slab_start[b])
    m = 0
    for j in range(slab_start[b], slab_start[b + 1]):
        k = slab_edges[j]
        if (sy[k] > py) != (qy[k] > py):
            x_at = sx[k] + (py - sy[k]) * ex[k] / ey[k]
            if x_at == x_at:  # a nan never counts (px < nan is False): left out
                out[m] = x_at
                m += 1
    return np.sort(out[:m]), m


@njit
def _count_greater(values, m, x):  # type: ignore[no-untyped-def]
    """How many of the sorted ``values[:m]`` exceed x (``x < value``), by bisection."""
    lo = 0
    hi = m
    while lo < hi:  # first index with values > x
        mid = (lo + hi) // 2
        if values[mid] > x:
            hi = mid
        else:
            lo = mid + 1
    return m - lo


#: _ray_exit_kernel's codes: the ray leaves P at once, it ends at (knot, where), or a
#: distance lies within rounding of eps (the numpy form decides).
_LEAVES = 0
_ENDS = 1
_AMBIGUOUS = 2


@njit
def _ray_exit_kernel(  # type: ignore[no-untyped-def]
    ax,
    ay,
    ux,
    uy,
    bx,
    by,
    dx,
    dy,
    length,
    tol_c,
    total,
    tol_r,
    t_v,
    stop_side,
    sx,
    sy,
    qx,
    qy,
    ex,
    ey,
    elen,
    eps,
    scale,
    slab_y0,
    slab_h,
    slab_start,
    slab_edges,
):
    """:func:`ray_exit_reference` on the segment [a, b] (b = a + d, the far end):
    (code, knot, where) with the end point ``a + knot * total * u`` (RayShooter).

    ``tol_c`` is segment_contacts' ``eps / |d|``, ``tol_r`` ray_exit's ``eps / total``;
    ``t_v`` the vertices' contact parameters from numpy; ``scale`` bounds the
    coordinates' magnitude (for the rounding band of the distance test); ``slab_*``
    the crossing number's slabs (:func:`_build_slabs`).

    The crossing number of a piece's probe looks only at the edges of the probe's slab;
    on a horizontal ray (``uy == 0``: every probe has the same y, ``ay``) it counts the
    sorted abscissae where the straddling edges cross that line, found once per ray:
    the same comparisons as the loop over every edge (a comb's base ray has O(n) pieces
    off the boundary, O(n^2) per ray before, issue 15).
    """
    n = sx.shape[0]
    # --- segment_contacts: (i) vertices within eps of the segment, (ii) proper crossings
    t_all = np.empty(2 * n)
    w_all = np.empty(2 * n)
    c = 0
    for k in range(n):
        perp = abs(dx * (sy[k] - ay) - dy * (sx[k] - ax)) / length
        if perp <= eps and t_v[k] > tol_c and t_v[k] < 1.0 - tol_c:
            t_all[c] = t_v[k]
            w_all[c] = float(k)
            c += 1
    # edges near the segment's line (not both ends beyond 2 eps on one side): the only
    # ones a probe on the line can be within eps of
    near_line = np.empty(n, np.int64)
    m = 0
    band = 1e-12 * scale
    for k in range(n):
        side_s = (dx * (sy[k] - ay) - dy * (sx[k] - ax)) / length
        side_e = (dx * (qy[k] - ay) - dy * (qx[k] - ax)) / length
        if not (
            (side_s > 2.0 * eps + band and side_e > 2.0 * eps + band)
            or (side_s < -2.0 * eps - band and side_e < -2.0 * eps - band)
        ):
            near_line[m] = k
            m += 1
        if not ((side_s > eps and side_e < -eps) or (side_s < -eps and side_e > eps)):
            continue
        side_a = (ex[k] * (ay - sy[k]) - ey[k] * (ax - sx[k])) / elen[k]
        side_b = (ex[k] * (by - sy[k]) - ey[k] * (bx - sx[k])) / elen[k]
        if not ((side_a > eps and side_b < -eps) or (side_a < -eps and side_b > eps)):
            continue
        denom = dx * ey[k] - dy * ex[k]
        rx = sx[k] - ax
        ry = sy[k] - ay
        t_all[c] = (rx * ey[k] - ry * ex[k]) / denom
        u_c = (rx * dy - ry * dx) / denom
        w_all[c] = float(k) + min(max(u_c, 0.0), 1.0 - 1e-15)
        c += 1
    order = np.argsort(t_all[:c], kind="mergesort")
    t = t_all[:c][order]
    where = w_all[:c][order]
    # --- ray_exit: the contact where the boundary leaves the ray on the region's side
    first_stop = c
    if stop_side != 0:
        for j in range(c):
            w = where[j]
            if w != math.floor(w):
                continue  # not a vertex (where >= 0: the numpy form's round test)
            idx = int(w) % n
            for nb in ((idx - 1) % n, (idx + 1) % n):
                side = ux * (sy[nb] - ay) - uy * (sx[nb] - ax)
                if side * stop_side > eps:
                    first_stop = j
                    break
            if first_stop == j:
                break
    # the near-line edges' extents along the ray, for the sweep over the pieces
    lo = np.empty(m)
    hi = np.empty(m)
    for j in range(m):
        k = near_line[j]
        s0 = (sx[k] - ax) * ux + (sy[k] - ay) * uy
        s1 = (qx[k] - ax) * ux + (qy[k] - ay) * uy
        lo[j] = min(s0, s1)
        hi[j] = max(s0, s1)
    by_lo = np.argsort(lo, kind="mergesort")
    active = np.empty(m, np.int64)
    n_active = 0
    nxt = 0
    margin = 4.0 * eps + band
    line_x = np.empty(0)
    n_line = -1  # the horizontal ray's crossings, not yet found
    for piece in range(c + 1):
        if piece - 1 >= first_stop:
            break
        k_lo = 0.0 if piece == 0 else t[piece - 1]
        k_hi = 1.0 if piece == c else t[piece]
        if k_hi - k_lo <= tol_r:
            continue  # a piece shorter than eps counts as inside
        mid = 0.5 * (k_lo + k_hi)
        px = ax + (mid * total) * ux
        py = ay + (mid * total) * uy
        # distance test (point_segment_distance over the edges that can be within eps)
        s_mid = mid * total
        while nxt < m and lo[by_lo[nxt]] <= s_mid + margin:
            active[n_active] = by_lo[nxt]
            n_active += 1
            nxt += 1
        near = False
        unsure = False
        j = 0
        while j < n_active:
            a_j = active[j]
            if hi[a_j] < s_mid - margin:
                n_active -= 1
                active[j] = active[n_active]
                continue
            j += 1
            k = near_line[a_j]
            len2 = ex[k] * ex[k] + ey[k] * ey[k]
            if not len2 > 0.0:
                len2 = 1.0
            tt = ((px - sx[k]) * ex[k] + (py - sy[k]) * ey[k]) / len2
            tt = min(max(tt, 0.0), 1.0)
            fx = px - (sx[k] + tt * ex[k])
            fy = py - (sy[k] + tt * ey[k])
            dist = math.sqrt(fx * fx + fy * fy)
            rounding = 1e-12 * (scale + abs(px) + abs(py)) + 1e-12 * eps
            if dist <= eps - rounding:
                near = True
                break
            if dist <= eps + rounding:
                unsure = True
        if near:
            continue  # the piece runs along the boundary: still in P
        # crossing number of the probe (points_in_polygon with eps = 0)
        if uy == 0.0:
            if n_line < 0:
                line_x, n_line = _line_crossings(
                    px, py, sx, sy, qy, ex, ey, slab_y0, slab_h, slab_start, slab_edges
                )
            inside = _count_greater(line_x, n_line, px) % 2 == 1
        else:
            inside = _crossing_inside(
                px, py, sx, sy, qy, ex, ey, slab_y0, slab_h, slab_start, slab_edges
            )
        if inside:
            continue
        if unsure:
            return _AMBIGUOUS, 0.0, 0.0
        if piece == 0:
            return _LEAVES, 0.0, 0.0
        return _ENDS, t[piece - 1], where[piece - 1]
    if first_stop < c:
        return _ENDS, t[first_stop], where[first_stop]
    return _LEAVES, 0.0, 0.0
