"""The guard's footprint: the route region P (-) r of a round robot of radius r (issue 18).

A robot of radius r can stand at x iff the disc of radius r around x lies in P, i.e. x is
in the inward offset (erosion) P (-) r. The route is planned in that region, while
visibility, cuts, shadows and the intruder stay in P (the robot's sensor sees from its
centre, the intruder is a point anywhere in P).

- The region is shapely's ``buffer(-r')`` with round joins. shapely draws the arcs around
  reflex vertices with chords, which cut into the disc by r (1 - cos(theta / 2)); the
  radius is inflated to r' = r / cos(theta / 2) (+ a few eps) so that every point of the
  drawn region keeps clearance >= r (theta = 90 / ARC_SEGMENTS degrees).
- An empty region: the robot does not fit anywhere (422 ``robot_does_not_fit``, with the
  widest radius that fits: the largest inscribed circle). A region in several pieces:
  the floor splits at a passage narrower than 2r (422 ``floor_splits``, with the pieces,
  the passage between the two largest and the widest radius that keeps one piece).
- An essential cut that lies wholly outside the region cannot get a coverage point. When
  the region lies inside the cut's pocket, any route meets the pocket and the cut needs
  none (SPEC.md section 1). Otherwise (a pocket too narrow for the robot) it is reported
  in the plan document's
  ``summary.unguarded`` with its reflex vertex and the widest robot that could reach it
  (the largest clearance along the cut), and the plan covers the rest (SPEC.md section 1:
  the route then need not see into that pocket).

The planners see the region only through their validity checker (an
:class:`~proute.geometry.Environment` of P (-) r), per STYLE.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely

from proute.errors import InvalidOption, InvalidPolygon
from proute.geometry import Environment

__all__ = ["ARC_SEGMENTS", "RouteRegion", "route_region"]

#: shapely's ``quad_segs`` for the offset's arcs (segments per quarter circle).
ARC_SEGMENTS = 16
#: Samples along a cut for its largest clearance (the widest robot that reaches it).
CUT_SAMPLES = 257
#: Bisection steps for the widest radius that keeps the floor in one piece.
BISECTION_STEPS = 30


@dataclass(frozen=True, eq=False)
class RouteRegion:
    """P (-) r and what the robot cannot reach.

    Attributes
    ----------
    radius
        r, the robot's radius (input units).
    polygon
        The region (a shapely Polygon without holes).
    env
        The region as an :class:`Environment` (what the planners' checker sees).
    cut_pieces
        Essential cut id -> its part inside the region (a LineString), for every cut
        that meets the region (the RRT's targets).
    unguarded
        One entry per essential cut wholly outside the region (plan document's
        ``summary.unguarded``).
    """

    radius: float
    polygon: shapely.Polygon
    env: Environment
    cut_pieces: dict[int, shapely.LineString]
    unguarded: tuple[dict[str, Any], ...]


def _offset(shape: shapely.Polygon, radius: float, eps: float) -> shapely.Geometry:
    inflated = radius / math.cos(math.pi / (4 * ARC_SEGMENTS)) + 10 * eps
    return shape.buffer(-inflated, quad_segs=ARC_SEGMENTS)


def _pieces(geom: shapely.Geometry) -> list[shapely.Polygon]:
    if geom.is_empty:
        return []
    parts = list(geom.geoms) if hasattr(geom, "geoms") else [geom]
    return sorted((p for p in parts if p.area > 0), key=lambda p: -p.area)


def _widest_connected(shape: shapely.Polygon, radius: float, eps: float) -> float:
    """The largest radius (<= ``radius``) whose offset is in one piece, by bisection."""
    lo, hi = 0.0, radius
    for _ in range(BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        if len(_pieces(_offset(shape, mid, eps))) <= 1:
            lo = mid
        else:
            hi = mid
    return lo


def route_region(env: Environment, radius: float) -> RouteRegion:
    """The route region P (-) r of a robot of radius ``radius`` (module docstring).

    Raises
    ------
    InvalidOption
        ``robot_radius`` negative or not finite; ``robot_does_not_fit`` (empty region);
        ``floor_splits`` (the region has several pieces).
    """
    if not (math.isfinite(radius) and radius >= 0):
        raise InvalidOption(
            f"robot_radius must be a finite number >= 0, got {radius}",
            field="robot_radius",
            value=radius,
        )
    shape = shapely.Polygon(env.vertices)
    pieces = _pieces(_offset(shape, radius, env.eps))
    if not pieces:
        circle = shapely.maximum_inscribed_circle(shape, env.eps * 1e3)
        widest = float(circle.length)  # the circle's radius line
        centre = list(shapely.get_coordinates(circle)[0])
        raise InvalidOption(
            f"the robot does not fit: no point of the polygon is {radius:g} from every wall; "
            f"the widest robot that fits has radius {widest:.4g} (at {centre})",
            code="robot_does_not_fit",
            field="robot_radius",
            robot_radius=radius,
            widest_radius=widest,
            at=centre,
        )
    if len(pieces) > 1:
        a, b = shapely.ops.nearest_points(pieces[0], pieces[1])
        door = [(a.x + b.x) / 2, (a.y + b.y) / 2]
        widest = _widest_connected(shape, radius, env.eps)
        raise InvalidOption(
            f"the floor splits into {len(pieces)} pieces for a robot of radius {radius:g}: "
            f"a passage narrower than {2 * radius:g} near {[round(v, 6) for v in door]} "
            f"separates the two largest (areas {pieces[0].area:.4g} and {pieces[1].area:.4g}); "
            f"the widest robot that reaches the whole floor has radius {widest:.4g}",
            code="floor_splits",
            field="robot_radius",
            robot_radius=radius,
            pieces=len(pieces),
            passage=door,
            piece_areas=[p.area for p in pieces],
            widest_radius=widest,
        )
    region = shapely.Polygon(pieces[0].exterior)
    shapely.prepare(region)
    cut_pieces: dict[int, shapely.LineString] = {}
    unguarded: list[dict[str, Any]] = []
    boundary = shape.exterior
    for cid, cut in enumerate(env.essential_cuts):
        seg = shapely.LineString(cut.segment)
        inside = _pieces_of_line(region.intersection(seg))
        if inside is not None and inside.length > env.eps:
            cut_pieces[cid] = inside
            continue
        if shapely.Polygon(cut.pocket.ring).covers(region.point_on_surface()):
            # the region (connected, not meeting the chord) lies inside the pocket: every
            # route meets the pocket, so the cut needs no coverage point (SPEC.md 1)
            continue
        t = np.linspace(0.0, 1.0, CUT_SAMPLES)
        pts = cut.segment[0] + t[:, None] * (cut.segment[1] - cut.segment[0])
        clearance = shapely.distance(shapely.points(pts), boundary)
        unguarded.append(
            {
                "cut": cid,
                "reflex_vertex": cut.vertex,
                "kind": cut.kind,
                "segment": cut.segment.tolist(),
                "widest_robot_radius": float(clearance.max()),
                "reason": f"the pocket behind this cut is narrower than {2 * radius:g}",
            }
        )
    try:
        region_env = Environment(np.asarray(region.exterior.coords))
    except InvalidPolygon as exc:  # e.g. offset vertices closer than eps (never seen)
        raise InvalidOption(
            f"the route region of a robot of radius {radius:g} is degenerate ({exc.message})",
            code="route_region_invalid",
            field="robot_radius",
            robot_radius=radius,
        ) from None
    return RouteRegion(radius, region, region_env, cut_pieces, tuple(unguarded))


def _pieces_of_line(geom: shapely.Geometry) -> shapely.LineString | None:
    """The longest line of an intersection result (None when it holds no line)."""
    if geom.is_empty:
        return None
    parts = list(geom.geoms) if hasattr(geom, "geoms") else [geom]
    lines = [p for p in parts if isinstance(p, shapely.LineString)]
    return max(lines, key=lambda g: g.length) if lines else None
