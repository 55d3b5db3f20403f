"""Line of sight from one point to many: a compiled, exactly filtered fan test (SPEC.md 0, 5).

Every query of a tracking step is a *fan*: segments [x, t_k] from one point x (the
intruder, a guard position) to many targets t_k (chord ends and feet, reflex vertices).
:func:`proute.geometry.batch.covers_segments` answers them with GEOS, ~1-1.5 us per segment
plus a call's fixed cost; on a 40-vertex plan that was a quarter of a /track request
(issue 6). :class:`FanSight` answers the same question, "is the closed segment covered by
P grown by eps", with the *same booleans*, in ~0.1-0.3 us per segment:

- **Exact where it answers.** Every decision is the sign of a 2x2 orientation determinant
  that passes Shewchuk's static filter (``|det| > (3 + 16u) u (|l| + |r|)``, u = 2^-53;
  J. R. Shewchuk, *Adaptive precision floating-point arithmetic and fast robust geometric
  predicates*, 1997): the float sign is then the exact sign. x is located by the
  crossing number over every ring of the grown polygon; a segment from an interior x is
  covered iff it meets no boundary edge, and not covered as soon as it crosses an edge
  properly (at an interior point of both: it enters the exterior there). An edge whose
  bounding box is disjoint from the segment's (exact comparisons) is skipped: it cannot
  meet it.
- **Undecided otherwise, and GEOS decides.** A filter that fails (x, a target or an edge
  end on or within ~1e-16 relative of a line it is tested against), a segment touching
  an edge, x on the boundary, non-finite input: the row is sent to
  :func:`~proute.geometry.batch.covers_segments`, so the answer is always GEOS's. On
  random and vertex-anchored fans of the shared polygons 0 of 23100 (randsimple-40-1,
  0.14 us per segment against GEOS's 1.53) and 20 of 193500 (srpg_iso_aligned0000199, an
  orthogonal one: collinear walls; 0.18 against 2.26 us) were undecided (272 before the
  bounding-box test), and no decided row differed from GEOS (tests/geometry/test_fan.py checks
  the equality on generated polygons, orthogonal and collinear ones included).

The grown polygon of :func:`~proute.geometry.batch.grown_polygon` puts every boundary
contact of a segment of P strictly inside it (by eps), so the filter almost never fails
on the segments tracking asks about.

Polygons with holes (issue 19): the grown P with holes is one Polygon whose interiors
are the holes shrunk by eps, and the crossing number and the edge scan run over every
ring, so ``FanSight(env.grown)`` of a :class:`~proute.geometry.holes.HoledEnvironment`
(its ``sight``) needs nothing more. On the 27 shared polygons with holes, fans from
interior points and from vertices of every ring: 70 of 168435 segments undecided, 0.22
us per segment against GEOS's 3.12 (measured once, under load).

Why numba (a dependency since issue 6): the test is two nested loops over ~40-200 edges
and ~30 targets; a numpy form was estimated at ~50 us per fan in small-array calls (no
better than GEOS; not written), pure Python would take milliseconds. :func:`proute.jit.njit`
compiles once per machine (all of proute's kernels: ~1.3 s cold, ~0.17 s from the disk
cache) and :func:`warm_up` lets the service pay that at start-up, not on a request.
"""

from __future__ import annotations

import numpy as np
import shapely
from numpy.typing import NDArray

from proute.geometry.batch import segments_in_polygon
from proute.jit import njit

__all__ = ["FanSight", "warm_up"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Shewchuk's ccwerrboundA, (3 + 16 u) u with u = 2^-53: an orientation determinant
#: evaluated in floats as l - r has the exact sign when |l - r| exceeds this times
#: (|l| + |r|).
_ERR = (3.0 + 16.0 * 2.0**-53) * 2.0**-53


@njit
def _locate(px: float, py: float, cx, cy, dx, dy, side) -> int:  # type: ignore[no-untyped-def]
    """x against the rings: 1 interior, 0 exterior, -1 undecided; fills ``side``.

    ``side[e]`` is the exact sign of orient(c_e, d_e, x) (+1 left, -1 right) or 0 when
    the filter fails. Crossing number with the half-open rule ``(c_y > y) != (d_y > y)``
    (exact comparisons); x is undecided when an edge's side is undecided and the edge
    straddles x's horizontal line or its bounding box holds x (x may be on the boundary:
    the count alone would call a point of a horizontal edge inside or outside).
    """
    if not (np.isfinite(px) and np.isfinite(py)):
        return -1
    inside = False
    for e in range(cx.shape[0]):
        left = (cx[e] - px) * (dy[e] - py)
        right = (cy[e] - py) * (dx[e] - px)
        det = left - right
        if abs(det) > _ERR * (abs(left) + abs(right)):
            side[e] = 1 if det > 0.0 else -1
        else:
            side[e] = 0
            if min(cx[e], dx[e]) <= px <= max(cx[e], dx[e]) and (
                min(cy[e], dy[e]) <= py <= max(cy[e], dy[e])
            ):
                return -1  # x may lie on this edge (a horizontal one escapes the count)
        if (cy[e] > py) != (dy[e] > py):
            if side[e] == 0:
                return -1
            # the crossing of the horizontal ray lies right of x: x left of an upward
            # edge, or right of a downward one
            if (side[e] > 0) == (dy[e] > cy[e]):
                inside = not inside
    return 1 if inside else 0


@njit
def _segment(px: float, py: float, bx: float, by: float, cx, cy, dx, dy, side) -> int:  # type: ignore[no-untyped-def]
    """[x, b] from an interior x: 1 covered, 0 not covered, -1 undecided."""
    if not (np.isfinite(bx) and np.isfinite(by)):
        return -1
    ux = bx - px
    uy = by - py
    if ux == 0.0 and uy == 0.0:
        return 1  # a point: x itself, interior
    unsure = False
    lo_x = min(px, bx)
    hi_x = max(px, bx)
    lo_y = min(py, by)
    hi_y = max(py, by)
    for e in range(cx.shape[0]):
        # an edge whose bounding box is disjoint from the segment's cannot touch it
        # (exact comparisons of input coordinates)
        if (cx[e] < lo_x and dx[e] < lo_x) or (cx[e] > hi_x and dx[e] > hi_x):
            continue
        if (cy[e] < lo_y and dy[e] < lo_y) or (cy[e] > hi_y and dy[e] > hi_y):
            continue
        # the edge's ends against the line x -> b: orient(x, b, c) and orient(x, b, d)
        left = ux * (cy[e] - py)
        right = uy * (cx[e] - px)
        sc = left - right
        bc = _ERR * (abs(left) + abs(right))
        left = ux * (dy[e] - py)
        right = uy * (dx[e] - px)
        sd = left - right
        bd = _ERR * (abs(left) + abs(right))
        if (sc > bc and sd > bd) or (sc < -bc and sd < -bd):
            continue  # both ends strictly on one side: no contact
        if abs(sc) <= bc or abs(sd) <= bd or side[e] == 0:
            unsure = True  # an end on the line, or x on the edge's line: GEOS decides
            continue
        # the line separates c and d strictly; the segment meets the edge iff x and b
        # are not strictly on the same side of the edge's line
        left = (cx[e] - bx) * (dy[e] - by)
        right = (cy[e] - by) * (dx[e] - bx)
        tb = left - right
        if abs(tb) <= _ERR * (abs(left) + abs(right)):
            unsure = True
            continue
        if (tb > 0.0) != (side[e] > 0):
            return 0  # a proper crossing: the segment enters the exterior
    return -1 if unsure else 1


@njit
def _fan(px: float, py: float, tx, ty, cx, cy, dx, dy):  # type: ignore[no-untyped-def]
    """Per target: 1 covered, 0 not covered, -1 undecided (module docstring)."""
    m = tx.shape[0]
    out = np.full(m, -1, np.int8)
    side = np.empty(cx.shape[0], np.int8)
    where = _locate(px, py, cx, cy, dx, dy, side)
    if where == 0:
        out[:] = 0  # an exterior endpoint: no segment from x is covered
    elif where == 1:
        for s in range(m):
            out[s] = _segment(px, py, tx[s], ty[s], cx, cy, dx, dy, side)
    return out


@njit
def _one(px: float, py: float, bx: float, by: float, cx, cy, dx, dy) -> int:  # type: ignore[no-untyped-def]
    """:func:`_fan` for one target, without arrays for it."""
    side = np.empty(cx.shape[0], np.int8)
    where = _locate(px, py, cx, cy, dx, dy, side)
    if where != 1:
        return where
    return _segment(px, py, bx, by, cx, cy, dx, dy, side)


def _edges(grown: shapely.Polygon) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Contiguous (c_x, c_y, d_x, d_y) of every edge of every ring of ``grown``."""
    rings = [np.asarray(grown.exterior.coords), *(np.asarray(r.coords) for r in grown.interiors)]
    starts = np.concatenate([r[:-1, :2] for r in rings])
    ends = np.concatenate([r[1:, :2] for r in rings])
    return (
        np.ascontiguousarray(starts[:, 0]),
        np.ascontiguousarray(starts[:, 1]),
        np.ascontiguousarray(ends[:, 0]),
        np.ascontiguousarray(ends[:, 1]),
    )


class FanSight:
    """Line of sight from one point to many targets in the grown polygon.

    Parameters
    ----------
    grown
        P grown by eps (:func:`~proute.geometry.batch.grown_polygon`, a Polygon).

    Notes
    -----
    Answers are :func:`~proute.geometry.batch.covers_segments`'s booleans on the same
    segments (module docstring); rows the exact filter leaves undecided are asked to it.
    """

    def __init__(self, grown: shapely.Polygon) -> None:
        self.grown = grown
        # (a grown polygon, with or without holes, is a Polygon; anything else is left
        # to GEOS entirely)
        self._edges = _edges(grown) if grown.geom_type == "Polygon" else None
        #: Rows answered by GEOS because the filter left them undecided (diagnostics).
        self.undecided = 0

    def sees(self, x: FloatArray, targets: FloatArray) -> BoolArray:
        """(m,) whether [x, targets[k]] is covered, for a (2,) x and (m, 2) targets."""
        targets = np.asarray(targets, dtype=float)
        if self._edges is None:
            return segments_in_polygon(self.grown, x, targets)
        codes = _fan(
            float(x[0]),
            float(x[1]),
            np.ascontiguousarray(targets[:, 0]),
            np.ascontiguousarray(targets[:, 1]),
            *self._edges,
        )
        seen = codes == 1
        unsure = np.nonzero(codes < 0)[0]
        if unsure.size:
            self.undecided += int(unsure.size)
            seen[unsure] = segments_in_polygon(self.grown, x, targets[unsure])
        return seen

    def sees_one(self, a: FloatArray, b: FloatArray) -> bool:
        """Whether the closed segment [a, b] is covered."""
        if self._edges is not None:
            code = _one(float(a[0]), float(a[1]), float(b[0]), float(b[1]), *self._edges)
        else:
            code = -1
        if code >= 0:
            return bool(code)
        self.undecided += self._edges is not None
        return bool(segments_in_polygon(self.grown, a, b)[0])


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernels now, on a unit square."""
    square = shapely.Polygon([(0, 0), (1, 0), (1, 1), (0, 1)])
    fan = FanSight(square)
    fan.sees(np.array([0.5, 0.5]), np.array([[0.25, 0.75]]))
    fan.sees_one(np.array([0.5, 0.5]), np.array([0.75, 0.25]))
