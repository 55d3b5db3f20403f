"""Batched geometric predicates: many segments at once (SPEC.md sections 0 and 5).

The geodesic index (:mod:`proute.geometry.geodesic`) tests thousands of segments for line
of sight while it builds the reflex visibility graph, and tens per distance query. One
numpy call per segment is too slow, so this module tests whole batches with shapely's
vectorised predicates.

Tolerance
---------
SPEC.md section 0 asks for closed, ``eps``-tolerant predicates (``eps = 1e-9 diam(P)``).
Exact predicates on P itself are fragile exactly where LOS matters (a segment along a
collinear wall, or grazing a reflex vertex, lies on the boundary and float rounding puts it
a hair outside). We therefore test against P grown by ``eps`` with mitred joins: a segment
counts as inside when it lies within ``eps`` of P. Every boundary contact of a segment in P
is then strictly interior to the grown polygon, so the exact GEOS predicate decides it
robustly. This agrees with :func:`proute.geometry.predicates.segment_in_polygon` except on
segments that leave P by about ``eps``.
"""

from __future__ import annotations

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely import lib

from proute.geometry.predicates import cross2

__all__ = [
    "closest_pair",
    "covers_segments",
    "grown_polygon",
    "project_onto_segment",
    "segments_in_polygon",
    "tangent_mask",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: ``handle_nan="allow"``, the default of :func:`shapely.linestrings` (shapely >= 2.1);
#: None on shapely 2.0 (pyproject allows it), whose ``lib.linestrings`` has no such
#: argument: :func:`covers_segments` then takes the public functions.
_ALLOW_NAN: np.intc | None
try:
    from shapely.creation import HandleNaN
except ImportError:  # pragma: no cover - shapely 2.0
    _ALLOW_NAN = None
else:
    _ALLOW_NAN = np.intc(HandleNaN.allow)

#: Mitre joins keep the grown polygon's vertex count near n; the limit bevels spikes
#: sharper than about 11 degrees (the bevel still contains P).
_MITRE_LIMIT = 10.0


def grown_polygon(vertices: FloatArray, eps: float) -> shapely.Polygon:
    """P grown by ``eps`` (mitred), prepared for repeated predicates.

    Parameters
    ----------
    vertices
        (n, 2) CCW ring of P, closing vertex dropped.
    eps
        The tolerance of SPEC.md section 0.

    Returns
    -------
    A prepared shapely polygon containing every point within ``eps`` of P (up to the bevel
    at very sharp convex vertices, which only drops points farther than ``eps``).
    """
    poly = shapely.Polygon(vertices)
    grown = shapely.buffer(poly, eps, join_style="mitre", mitre_limit=_MITRE_LIMIT)
    shapely.prepare(grown)
    return grown


def segments_in_polygon(grown: shapely.Polygon, a: FloatArray, b: FloatArray) -> BoolArray:
    """Line of sight for many segments: whether each closed segment [a_i, b_i] lies in P.

    Parameters
    ----------
    grown
        P grown by ``eps``, from :func:`grown_polygon`.
    a, b
        (m, 2) endpoints (either may be a single (2,) point, broadcast).

    Returns
    -------
    (m,) boolean array. A zero-length segment is tested as a point.
    """
    a_arr = np.asarray(a, dtype=float)
    b_arr = np.asarray(b, dtype=float)
    m = max(len(a_arr) if a_arr.ndim == 2 else 1, len(b_arr) if b_arr.ndim == 2 else 1)
    if (a_arr.ndim == 2 and len(a_arr) == 0) or (b_arr.ndim == 2 and len(b_arr) == 0):
        return np.zeros(0, dtype=bool)
    coords = np.empty((m, 2, 2))
    coords[:, 0] = a_arr
    coords[:, 1] = b_arr
    return covers_segments(grown, coords)


def covers_segments(grown: shapely.Polygon, coords: FloatArray) -> BoolArray:
    """``shapely.covers(grown, shapely.linestrings(coords))`` without shapely's wrappers.

    The same two ufuncs of ``shapely.lib`` that :func:`shapely.linestrings` and
    :func:`shapely.covers` call (with linestrings' default ``handle_nan="allow"``), so
    the same booleans (tests/geometry/test_batch_segments.py checks it). Why: the Python
    wrappers (argument handling, the deprecation decorator) cost ~3 us per call (measured:
    one segment 7.0 us through the wrappers, 4.2 us without), and a tracking step makes
    three such calls.

    Parameters
    ----------
    grown
        P grown by ``eps``, from :func:`grown_polygon`.
    coords
        (m, 2, 2) float64 segment endpoints.

    Returns
    -------
    (m,) boolean array.
    """
    if _ALLOW_NAN is None:  # pragma: no cover - shapely 2.0
        return np.asarray(shapely.covers(grown, shapely.linestrings(coords)), dtype=bool)
    return np.asarray(lib.covers(grown, lib.linestrings(coords, _ALLOW_NAN)), dtype=bool)


def tangent_mask(
    vertex: FloatArray,
    before: FloatArray,
    after: FloatArray,
    other: FloatArray,
    eps: float,
) -> BoolArray:
    """Whether the line from each vertex to ``other`` is tangent to P at that vertex.

    A taut (shortest) path can bend at a reflex vertex v only if each of its two legs lies
    on a line that does not separate v's polygon neighbours: the neighbours lie in the
    closed turning angle, which sits on one side of either leg's line. Legs failing this
    are never part of a shortest path through v (SPEC.md section 5), so they need no
    visibility test. The test is tolerant: a neighbour within ``eps`` of the line counts
    as on it.

    Parameters
    ----------
    vertex, before, after
        (m, 2) the vertex v, its predecessor and successor on the boundary.
    other
        (m, 2) or (2,) the other end of each leg.
    eps
        Length tolerance.

    Returns
    -------
    (m,) boolean array; True where the leg may be part of a shortest path through v.
    """
    d = other - vertex
    length = np.hypot(d[..., 0], d[..., 1])
    s_before = cross2(d, before - vertex)
    s_after = cross2(d, after - vertex)
    tol = eps * length
    opposite = ((s_before > tol) & (s_after < -tol)) | ((s_before < -tol) & (s_after > tol))
    return ~opposite


def project_onto_segment(points: FloatArray, p: FloatArray, q: FloatArray) -> FloatArray:
    """The nearest point of segment [p, q] to each point (clipped foot of perpendicular).

    Parameters
    ----------
    points
        (m, 2) query points.
    p, q
        (2,) segment endpoints.

    Returns
    -------
    (m, 2) nearest points.
    """
    d = q - p
    len2 = float(d @ d)
    if len2 == 0.0:
        return np.broadcast_to(p, points.shape).copy()
    t = np.clip((points - p) @ d / len2, 0.0, 1.0)
    return p + t[:, None] * d


def closest_pair(
    p1: FloatArray, q1: FloatArray, p2: FloatArray, q2: FloatArray
) -> tuple[float, FloatArray, FloatArray]:
    """Euclidean closest pair of two segments.

    Parameters
    ----------
    p1, q1, p2, q2
        (2,) endpoints of segments [p1, q1] and [p2, q2].

    Returns
    -------
    (distance, y1, y2) with y1 on the first segment and y2 on the second. Crossing
    segments give distance 0 at their intersection point.
    """
    d1, d2 = q1 - p1, q2 - p2
    denom = float(cross2(d1, d2))
    if denom != 0.0:
        w = p2 - p1
        t = float(cross2(w, d2)) / denom
        u = float(cross2(w, d1)) / denom
        if 0.0 <= t <= 1.0 and 0.0 <= u <= 1.0:
            y = p1 + t * d1
            return 0.0, y, y.copy()
    # otherwise the minimum is attained at an endpoint of one of them
    ends = np.stack([p1, q1])
    on2 = project_onto_segment(ends, p2, q2)
    others = np.stack([p2, q2])
    on1 = project_onto_segment(others, p1, q1)
    cand_a = np.vstack([ends, on1])
    cand_b = np.vstack([on2, others])
    dist = np.hypot(*(cand_a - cand_b).T)
    k = int(np.argmin(dist))
    return float(dist[k]), cand_a[k], cand_b[k]
