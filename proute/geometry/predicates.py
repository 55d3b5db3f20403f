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
(edge k runs from ``starts[k]`` to ``ends[k]``); :class:`proute.geometry.Environment`
owns the arrays and wraps the kernels.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "cross2",
    "point_segment_distance",
    "points_in_polygon",
    "ray_exit",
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

    With ``stop_side = 0`` only exits stop the ray.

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
