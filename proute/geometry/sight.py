"""Line of sight: does a see b? One module, two documented meanings (SPEC.md 0, 5; issue 14).

Every line-of-sight question of proute is one of these two predicates; the planners, the
geodesic index, the game and the simulator call them here (or the methods of
:class:`~proute.geometry.Environment` that wrap them).

Closed P (the SPEC.md section 0 predicate)
------------------------------------------
*a sees b* iff the closed segment [a, b] lies in the closed polygon P, within the
tolerance ``eps = 1e-9 diam(P)``: grazing a reflex vertex or running along a wall is
allowed. :func:`segment_in_polygon` decides it exactly (the boundary contacts of the
segment split it into pieces wholly inside or outside, one probe per piece:
:func:`proute.geometry.predicates.segment_in_polygon`); :func:`segments_from` is the fan
from one point. The planners (RRT's exact fallback, simplification, the refiner's final
check), star regions and shadows use this meaning.

A target *seen from x* in the sense of the visibility polygon (``b`` in the closed
Vis(x), :func:`proute.geometry.visibility.visible_mask`) is this meaning computed through
Vis(x): it agrees except within ``eps`` of Vis(x)'s boundary and on its needles
(zero-area spikes), see :mod:`proute.geometry.visibility`. The game's grid has the same
meaning vectorised over boundary sites (:func:`proute.game.grid.sees_many`, tested
against :func:`segment_in_polygon`), and the RRT's validity checker decides most
segments with a grid of edges and asks :func:`segment_in_polygon` about every contact
(:class:`proute.rrt.ValidityChecker`). *v_k seen from some point of a set* (a route,
a segment) is Vis(v_k) met: :func:`proute.geometry.visibility.vertex_seen_by` and
:func:`~proute.geometry.visibility.vertex_visibility_shapes` (shadows, speed bounds).

Grown P (the geodesic index's predicate)
----------------------------------------
*a sees b* iff the closed segment is covered by P grown by ``eps`` with mitred joins
(:func:`grown_polygon`). Every boundary contact of a segment of P is then strictly inside
the grown polygon, so GEOS's exact ``covers`` decides it robustly; it agrees with the
closed meaning except on segments that leave P by about ``eps``. Three interchangeable
evaluations, the same booleans:

- :func:`segments_in_grown`: many arbitrary segments, one GEOS call
  (:func:`proute.geometry.batch.segments_in_polygon`);
- :class:`FanSight` (:func:`sees_grown`, :func:`sees_grown_from`): segments from one
  point, a compiled, exactly filtered test with GEOS deciding what the filter cannot
  (:mod:`proute.geometry.fan`); 13-33x cheaper than GEOS;
- :func:`proute.geometry.batch.covers_segments`: GEOS without shapely's wrappers.

The geodesic index (``env.geodesic.sees``) and tracking use this meaning; tracking's own
compiled loops call the fan's kernels (:data:`grown_locate`, :data:`grown_segment`).

Layering: this module reads only the edge arrays and ``eps`` (:class:`PolygonEdges`),
so it sits below the frozen core (:mod:`proute.geometry.core`), which calls it.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
import shapely
from numpy.typing import NDArray

from proute.geometry import predicates
from proute.geometry.batch import grown_polygon, segments_in_polygon
from proute.geometry.fan import FanSight, _locate, _segment

__all__ = [
    "FanSight",
    "PolygonEdges",
    "grown_locate",
    "grown_polygon",
    "grown_segment",
    "sees_grown",
    "sees_grown_from",
    "segment_in_polygon",
    "segments_from",
    "segments_in_grown",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: :class:`FanSight`'s compiled kernels, public for callers that run them inside their
#: own compiled loops (tracking's memoised sight rows): ``grown_locate(x, y, cx, cy, dx,
#: dy, side)`` locates a point against the grown rings (1 interior, 0 exterior, -1
#: undecided) and fills ``side``; ``grown_segment(x, y, bx, by, cx, cy, dx, dy, side)``
#: then decides [x, b] (1 covered, 0 not, -1 undecided: ask
#: :func:`segments_in_grown`). See :mod:`proute.geometry.fan`.
grown_locate = _locate
grown_segment = _segment


class PolygonEdges(Protocol):
    """What the closed-P predicate reads: the edge arrays and the tolerance.

    :class:`proute.geometry.core.Boundary` (hence every Environment) is one.
    """

    @property
    def starts(self) -> FloatArray:
        """(n, 2) edge starts (the CCW vertices)."""
        ...

    @property
    def ends(self) -> FloatArray:
        """(n, 2) edge ends."""
        ...

    @property
    def eps(self) -> float:
        """The length tolerance of SPEC.md section 0."""
        ...


# ----------------------------------------------------------------------- closed P
def segment_in_polygon(polygon: PolygonEdges, a: Any, b: Any) -> bool:
    """Whether the closed segment [a, b] lies in the closed P (SPEC.md section 0).

    Parameters
    ----------
    polygon
        The polygon's edges and ``eps`` (an Environment).
    a, b
        (2,) endpoints.

    Returns
    -------
    True when the segment lies in P within ``eps`` (grazing and wall runs allowed).
    """
    return predicates.segment_in_polygon(
        np.asarray(a, dtype=float),
        np.asarray(b, dtype=float),
        polygon.starts,
        polygon.ends,
        polygon.eps,
    )


def segments_from(polygon: PolygonEdges, x: Any, targets: Any) -> BoolArray:
    """:func:`segment_in_polygon` from one point ``x`` to each of ``targets``, (m,) bool.

    One exact test per target (the same booleans as calling :func:`segment_in_polygon`
    in a loop, which this is).
    """
    pts = np.asarray(targets, dtype=float).reshape(-1, 2)
    out = np.zeros(len(pts), dtype=bool)
    for i in range(len(pts)):
        out[i] = segment_in_polygon(polygon, x, pts[i])
    return out


# ----------------------------------------------------------------------- grown P
def segments_in_grown(grown: shapely.Polygon, a: Any, b: Any) -> BoolArray:
    """Whether each closed segment [a_i, b_i] is covered by the grown P (GEOS, batched).

    ``grown`` is :func:`grown_polygon`'s; ``a``, ``b`` are (m, 2) or (2,) (broadcast).
    See :func:`proute.geometry.batch.segments_in_polygon`.
    """
    return segments_in_polygon(grown, a, b)


def sees_grown(fan: FanSight, a: Any, b: Any) -> bool:
    """Whether the closed segment [a, b] is covered by the grown P (compiled, one segment).

    ``fan`` holds the grown polygon's edges (``env.geodesic.fan``); the answer is GEOS's.
    """
    return fan.sees_one(np.asarray(a, dtype=float), np.asarray(b, dtype=float))


def sees_grown_from(fan: FanSight, x: Any, targets: Any) -> BoolArray:
    """:func:`sees_grown` from one point ``x`` to each (m, 2) target (compiled fan)."""
    return fan.sees(np.asarray(x, dtype=float), np.asarray(targets, dtype=float))
