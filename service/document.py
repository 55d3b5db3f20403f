"""The service's additions to the library's plan document: ``summary``, ``warnings``, trees.

:func:`finish_document` runs in the planning worker after the library's
``Plan.to_dict()`` (docs/api.md): it adds keys and drops the stage trees a client did not
ask for; it never changes what the library wrote. Other parts of the service add their own
keys the same way, so every change here is additive.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

__all__ = ["finish_document", "lonlat_warning", "plan_summary"]

#: ``stages[k].route_omitted`` when a client did not ask for the trees.
TREES_OMITTED = 'the stage trees are sent with "include": ["trees"]'


def plan_summary(doc: dict[str, Any]) -> dict[str, Any]:
    """Whether the route is usable, from the document's ``speeds`` (SPEC.md section 7).

    Parameters
    ----------
    doc
        A plan document (``speeds``, ``route``, ``intruder_speed``).

    Returns
    -------
    dict
        ``{"feasible", "guard_speed", "speed_ratio", "message"}``: ``guard_speed`` is v' in
        the input's length units per second for the request's ``intruder_speed``,
        ``speed_ratio`` is v'/v_I (per unit of intruder speed).
    """
    speeds = doc.get("speeds") or {}
    v_prime = speeds.get("v_prime")
    rho = speeds.get("rho")
    v_i = float(doc.get("intruder_speed") or 1.0)
    if speeds.get("bounded") and v_prime is not None:
        if v_prime == 0:
            message = (
                "v' = 0: no intruder move can break line of sight while the guard is on this "
                "route (a convex polygon's route is a single point); the guard need not move."
            )
        else:
            message = (
                f"A guard moving at {v_prime:.4g} units/s along the route keeps an intruder "
                f"of speed {v_i:g} units/s in sight ({rho:.4g} times the intruder's speed)."
            )
        return {"feasible": True, "guard_speed": v_prime, "speed_ratio": rho, "message": message}
    return {
        "feasible": False,
        "guard_speed": None,
        "speed_ratio": None,
        "message": _unbounded_sentence(doc),
    }


def _unbounded_sentence(doc: dict[str, Any]) -> str:
    speeds = doc.get("speeds") or {}
    unserved = doc.get("unserved_reflex_vertices") or []
    head = "no finite guard speed is certified on this route: "
    if unserved:
        return head + (
            f"the route sees reflex vertices {list(unserved)} but never enters their star "
            "regions R(v), so the guard cannot watch the intruder behind them."
        )
    pair = speeds.get("worst_pair")
    reps = (doc.get("route") or {}).get("representatives") or []
    if pair is not None and len(pair) == 2 and max(pair) < len(reps):
        i, j = pair
        vi, vj = reps[i]["reflex_vertex"], reps[j]["reflex_vertex"]
        return head + (
            f"pair {i}, {j} (representatives of reflex vertices {vi} and {vj}) has D_ij = 0: "
            "the regions from which the intruder breaks sight at the two ends touch, so no "
            "guard speed is fast enough to reach both in time."
        )
    return head + "the speed table has an unbounded pair."


def lonlat_warning(ring: Sequence[Sequence[float]]) -> dict[str, Any] | None:
    """A warning when the coordinates look like longitude/latitude degrees, else None.

    Planning treats x and y as one length unit; in degrees a step east is cos(latitude)
    times a step north, so distances, v' and every speed would be anisotropic. The rule:
    every point in [-180, 180] x [-90, 90], the bounding box under half a degree wide and
    high (a building, not a country) and offset from the origin by more than ten times its
    extent (a floor plan drawn in metres near the origin does not qualify).

    Decision (issue 17): a warning, not a pyproj projection on ``"crs": "EPSG:4326"``. A
    projection would make the document's coordinates differ from the request's, and every
    /track call would have to be projected the same way by the client or by us; a client
    that holds GPS data projects it once, with the frame it also uses for its sensors.
    """
    if len(ring) < 3:
        return None
    xs = [float(p[0]) for p in ring]
    ys = [float(p[1]) for p in ring]
    if min(xs) < -180 or max(xs) > 180 or min(ys) < -90 or max(ys) > 90:
        return None
    extent = max(max(xs) - min(xs), max(ys) - min(ys))
    cx, cy = (max(xs) + min(xs)) / 2, (max(ys) + min(ys)) / 2
    if not (0 < extent < 0.5 and max(abs(cx), abs(cy)) > 10 * extent):
        return None
    import math

    return {
        "code": "lonlat_coordinates",
        "message": (
            f"the coordinates look like longitude/latitude degrees (centre ({cx:.6g}, "
            f"{cy:.6g}), extent {extent:.3g}); planning treats x and y as one length unit, "
            f"and here a degree of x is {math.cos(math.radians(cy)):.3f} of a degree of y, "
            "so distances and speeds are distorted: project to a metric frame (e.g. UTM) "
            "first"
        ),
    }


def finish_document(
    doc: dict[str, Any], *, ring: Sequence[Sequence[float]], include: Sequence[str] = ()
) -> dict[str, Any]:
    """Add ``summary`` and ``warnings``, and drop stage trees unless ``"trees"`` is included.

    Parameters
    ----------
    doc
        The library's plan document (modified in place and returned).
    ring
        The request's outer ring (for the degree check).
    include
        ``PlanRequest.include``.
    """
    # merged into what the library put there (summary.unguarded of a robot footprint)
    doc["summary"] = {**plan_summary(doc), **(doc.get("summary") or {})}
    warning = lonlat_warning(ring)
    if warning is not None:
        doc.setdefault("warnings", []).append(warning)
    if "trees" not in include:
        for stage in doc.get("stages") or []:
            if stage.pop("route", None) is not None:
                stage["route_omitted"] = TREES_OMITTED
    return doc
