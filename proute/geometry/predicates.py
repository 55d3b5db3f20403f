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

import numpy as np
from numpy.typing import NDArray

from proute.jit import njit

__all__ = [
    "RayShooter",
    "cross2",
    "point_segment_distance",
    "points_in_polygon",
    "ray_exit",
    "ray_exit_reference",
    "segment_contacts",
    "segment_in_polygon",
]

FloatArray = NDArray[np.float64]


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


@njit
def _subtract_point(points, x, y, out):  # type: ignore[no-untyped-def]
    """``out[:] = points - (x, y)``."""
    for k in range(points.shape[0]):
        out[k, 0] = points[k, 0] - x
        out[k, 1] = points[k, 1] - y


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
):
    """:func:`ray_exit_reference` on the segment [a, b] (b = a + d, the far end):
    (code, knot, where) with the end point ``a + knot * total * u`` (RayShooter).

    ``tol_c`` is segment_contacts' ``eps / |d|``, ``tol_r`` ray_exit's ``eps / total``;
    ``t_v`` the vertices' contact parameters from numpy; ``scale`` bounds the
    coordinates' magnitude (for the rounding band of the distance test).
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
        inside = False
        for k in range(n):
            if (sy[k] > py) != (qy[k] > py):
                x_at = sx[k] + (py - sy[k]) * ex[k] / ey[k]
                if px < x_at:
                    inside = not inside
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
