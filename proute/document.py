"""The plan document (docs/api.md): the one module that reads and writes its fields.

Writer: :func:`plan_to_dict` is ``Plan.to_dict()`` (the library's document, SPEC.md
section 8: every stage, the final route, its speeds), :func:`finish_document` adds what a
client is served on top of it (``summary``, ``warnings``, stage trees only on request),
:func:`encode_document` gives the stored and served bytes. Reader: :func:`read_plan`
turns a stored document back into the environment, the final route and the numbers that
tracking (Algorithms 3, 4) and the pursuit game need.

Sections written by other modules are passed through unchanged: ``speeds``
(:meth:`proute.speeds.SpeedReport.to_dict`), ``speeds.game``
(:meth:`proute.game.GameResult.to_dict`), ``refinement`` (``optim.refine.RefineReport``),
``guard_start`` (Algorithm 3's start, filled by ``optim.pipeline``).

Decision (issue 14): the edge-id map of a route is not here but in :mod:`proute.route`
(:func:`proute.route.edge_index`): it is a property of the tree, used by the speed table,
tracking and the refiner alike, and no document field holds it.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from proute.errors import InvalidState
from proute.geometry import Environment
from proute.geometry.holes import HoledEnvironment
from proute.repair import unbounded_explanation
from proute.route import Representative, Route

if TYPE_CHECKING:  # proute.pipeline imports this module
    from proute.pipeline import Plan, Stage

__all__ = [
    "HOLES_V_PRIME_REASON",
    "MAX_STAGE_ROUTE_VERTICES",
    "TREES_OMITTED",
    "VERSION",
    "PlanDocument",
    "coverage_plan_to_dict",
    "encode_document",
    "finish_document",
    "finite",
    "lonlat_warning",
    "plan_summary",
    "plan_to_dict",
    "read_plan",
    "route_to_dict",
    "stage_to_dict",
]

#: The document's ``version``.
VERSION = "0.1.0"
#: Stage trees larger than this are not embedded in the plan document (:func:`stage_to_dict`).
MAX_STAGE_ROUTE_VERTICES = 5000
#: ``stages[k].route_omitted`` when a client did not ask for the trees.
TREES_OMITTED = 'the stage trees are sent with "include": ["trees"]'


# ------------------------------------------------------------------------------ writer
def route_to_dict(route: Route) -> dict[str, Any]:
    """The ``route`` object of the plan document (docs/api.md).

    Coverage points are not in it: they are ``essential_cuts[k].vertex`` of the document
    (:func:`plan_to_dict`).
    """
    return {
        "vertices": route.vertices.tolist(),
        "edges": route.edges.tolist(),
        "representatives": [
            {"reflex_vertex": r.reflex_vertex, "cut": r.cut, "vertex": r.vertex}
            for r in route.representatives
        ],
    }


def stage_to_dict(stage: Stage) -> dict[str, Any]:
    """The stage's entry in the plan document's ``stages`` list.

    Each entry carries its tree (``route``, the same shape as the document's ``route``)
    so viewers can draw every stage; a tree over :data:`MAX_STAGE_ROUTE_VERTICES`
    vertices (a large RRT) is left out, with ``route: null`` and ``route_omitted`` saying
    why, to keep documents small.
    """
    out: dict[str, Any] = {
        "name": stage.name,
        "vertices": stage.route.n_vertices,
        "length": stage.route.length,
        "v_prime": None if math.isinf(stage.v_prime) else stage.v_prime,
        "seconds": stage.seconds,
        "status": stage.status,
    }
    if stage.route.n_vertices <= MAX_STAGE_ROUTE_VERTICES:
        out["route"] = route_to_dict(stage.route)
    else:
        out["route"] = None
        out["route_omitted"] = (
            f"the {stage.name} tree has {stage.route.n_vertices} vertices "
            f"(more than {MAX_STAGE_ROUTE_VERTICES})"
        )
    return out


def plan_to_dict(plan: Plan) -> dict[str, Any]:
    """The library's plan document (docs/api.md, without ``plan_id``, which the service adds).

    ``Plan.extras`` sections: ``robot_radius`` and ``unguarded`` (a footprint, issue 18:
    ``robot_radius`` and ``summary.unguarded``), ``refinement`` (the refiner's report, the
    same object) and ``game`` (``speeds.game``).
    """
    env = plan.env
    doc: dict[str, Any] = {
        "polygon": env.vertices.tolist(),
        "reflex_vertices": list(env.reflex_vertices),
        "essential_cuts": [
            {
                "id": cid,
                "reflex_vertex": cut.vertex,
                "kind": cut.kind,
                "segment": cut.segment.tolist(),
                "vertex": plan.route.coverage.get(cid),
            }
            for cid, cut in enumerate(env.essential_cuts)
        ],
        "route": route_to_dict(plan.route),
        "speeds": plan.speeds.to_dict(),
        "stages": [stage_to_dict(s) for s in plan.stages],
        "unserved_reflex_vertices": list(plan.unserved),
        "intruder_speed": plan.intruder_speed,
        "seed": plan.seed,
        "version": VERSION,
    }
    extras = plan.extras
    if "robot_radius" in extras:  # issue 18; absent for a point guard
        doc["robot_radius"] = extras["robot_radius"]
        doc.setdefault("summary", {})["unguarded"] = extras["unguarded"]
    if "refinement" in extras:
        doc["refinement"] = extras["refinement"]
    if "game" in extras:
        doc["speeds"]["game"] = extras["game"]
    if "unbounded_repair" in extras:  # issue 15: what was tried on an unbounded v'
        doc["unbounded_repair"] = extras["unbounded_repair"]
    why = unbounded_explanation(plan.env, plan.route, plan.speeds, extras.get("unbounded_repair"))
    if why is not None:
        doc["unbounded"] = why
    return doc


#: ``speeds.v_prime_reason`` of a plan of P with holes (issue 19).
HOLES_V_PRIME_REASON = (
    "P has holes: the paper's bound v' (SPEC.md section 7) is defined for simple polygons "
    "only (a cut from a hole's vertex does not split P, so essential cuts and pockets do "
    "not carry over); the certified speed is the pursuit game's, speeds.game.v_conservative"
)


def coverage_plan_to_dict(
    env: Any,
    coverage: Any,
    game: Mapping[str, Any] | None,
    *,
    seed: int | None,
    intruder_speed: float,
    stages: Sequence[Mapping[str, Any]],
) -> dict[str, Any]:
    """The plan document of P with holes (issue 19; docs/api.md, "Polygons with holes").

    The same top-level keys as :func:`plan_to_dict` so that every reader finds them,
    plus ``holes`` (the holes' rings, CW, after the outer ring's indices in
    ``reflex_vertices``) and ``coverage`` (the route's visibility certificate,
    :meth:`proute.coverage.CoverageRoute.to_dict`). ``essential_cuts`` is empty and
    ``speeds`` says why v' is null (:data:`HOLES_V_PRIME_REASON`); ``speeds.game`` is the
    route's pursuit game (:meth:`proute.game.GameResult.to_dict`; null when its grid
    could not be built within the plan's budget, with a ``game_budget_exhausted`` warning).
    """
    start, stop = env.rings[0]
    return {
        "polygon": env.vertices[start:stop].tolist(),
        "holes": [env.vertices[a:b].tolist() for a, b in env.rings[1:]],
        "reflex_vertices": list(env.reflex_vertices),
        "essential_cuts": [],
        "route": route_to_dict(coverage.route),
        "coverage": coverage.to_dict(),
        "speeds": {
            "bounded": False,
            "v_prime": None,
            "rho": None,
            "v_prime_reason": HOLES_V_PRIME_REASON,
            "worst_pair": None,
            "pairs": [],
            "worst_reflex_vertices": None,
            "pairs_in_table": 0,
            "pairs_evaluated": 0,
            "game": None if game is None else dict(game),
        },
        "stages": [dict(s) for s in stages],
        "unserved_reflex_vertices": [],
        "intruder_speed": intruder_speed,
        "seed": seed,
        "version": VERSION,
    }


def finite(value: Any) -> Any:
    """A JSON-ready copy of ``value`` with NaN and infinities replaced by None."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite(v) for v in value]
    if hasattr(value, "tolist"):
        return finite(value.tolist())
    return value


def encode_document(doc: Mapping[str, Any]) -> bytes:
    """The stored and served bytes of a document (compact, strictly finite JSON)."""
    return json.dumps(finite(dict(doc)), separators=(",", ":"), allow_nan=False).encode()


def plan_summary(doc: Mapping[str, Any]) -> dict[str, Any]:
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
    if doc.get("holes"):
        return _holes_summary(speeds, v_i)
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


def _holes_summary(speeds: Mapping[str, Any], v_i: float) -> dict[str, Any]:
    """The summary of a plan with holes: its speed is the game's certified one (issue 19)."""
    v = (speeds.get("game") or {}).get("v_conservative")
    if v is None:
        return {
            "feasible": False,
            "guard_speed": None,
            "speed_ratio": None,
            "message": (
                "no finite guard speed is certified on this route: P has holes, so the "
                "paper's v' is not defined, and the pursuit game found no safe strategy on "
                "its grid (speeds.game.v_conservative is null)"
            ),
        }
    return {
        "feasible": True,
        "guard_speed": v,
        "speed_ratio": v / v_i,
        "message": (
            f"A guard moving at {v:.4g} units/s along the route with the pursuit game's "
            f'policy (POST /track, strategy "game") keeps an intruder of speed {v_i:g} '
            "units/s in sight (the game's certified speed: P has holes, so the paper's v' "
            "is not defined)."
        ),
    }


def _unbounded_sentence(doc: Mapping[str, Any]) -> str:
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

    Runs after :func:`plan_to_dict` (and after Algorithm 3's ``guard_start``): it adds
    keys and drops the stage trees a client did not ask for; it never changes what
    :func:`plan_to_dict` wrote (issue 17).

    Parameters
    ----------
    doc
        The library's plan document (modified in place and returned).
    ring
        The polygon's outer ring as given (for the degree check, :func:`lonlat_warning`).
    include
        Extra parts asked for (``PlanRequest.include``): ``"trees"`` keeps every stage's
        tree.
    """
    # merged into what the library put there (summary.unguarded of a robot footprint)
    doc["summary"] = {**plan_summary(doc), **(doc.get("summary") or {})}
    warning = lonlat_warning(ring)
    if warning is not None:
        doc.setdefault("warnings", []).append(warning)
    if doc.get("unbounded"):  # issue 15: why no finite speed, in the client's warnings
        doc.setdefault("warnings", []).append(
            {"code": "unbounded_v_prime", "message": doc["unbounded"]["reason"]}
        )
    if "trees" not in include:
        for stage in doc.get("stages") or []:
            if stage.pop("route", None) is not None:
                stage["route_omitted"] = TREES_OMITTED
    return doc


# ------------------------------------------------------------------------------ reader
def _document_environment(doc: Mapping[str, Any]) -> Any:
    """``polygon`` (and ``holes``, issue 19) as an environment."""
    holes = doc.get("holes")
    if holes:
        return HoledEnvironment({"type": "Polygon", "coordinates": [doc["polygon"], *holes]})
    return Environment(doc["polygon"])


@dataclass(frozen=True, eq=False)
class PlanDocument:
    """What a stored plan document holds for tracking and the pursuit game.

    Attributes
    ----------
    env
        The environment (recomputed deterministically from ``polygon``; a
        :class:`~proute.geometry.holes.HoledEnvironment` when the document has ``holes``).
    route
        The final route with its coverage points (``essential_cuts[k].vertex``) and
        representatives.
    v_prime
        ``speeds.v_prime``; ``math.inf`` when null (unbounded).
    intruder_speed
        v_I (1.0, SPEC.md's default, when absent).
    game_resolution
        ``speeds.game.resolution``; None for a plan without the pursuit game.
    """

    env: Any  # Environment, or HoledEnvironment for a plan with holes (issue 19)
    route: Route
    v_prime: float
    intruder_speed: float
    game_resolution: float | None = None


def read_plan(doc: Mapping[str, Any]) -> PlanDocument:
    """Read a stored plan document (docs/api.md, POST /plan).

    Reads ``polygon``, ``route`` (vertices, edges, representatives),
    ``essential_cuts[k].vertex`` (coverage points), ``speeds.v_prime`` (null =
    unbounded), ``intruder_speed`` (1.0 when absent) and ``speeds.game.resolution`` (when
    the plan has a game).

    Raises
    ------
    InvalidState
        If the document lacks a field or has a malformed one (a wrong type included: an
        ``AttributeError`` of a malformed entry is a client's error too, not a bug).
    InvalidPolygon
        If ``polygon`` is not a valid polygon.
    """
    try:
        env = _document_environment(doc)
        route_doc = doc["route"]
        coverage = {
            int(c["id"]): int(c["vertex"])
            for c in doc.get("essential_cuts", [])
            if c.get("vertex") is not None
        }
        reps = tuple(
            Representative(
                int(r["reflex_vertex"]),
                int(r["vertex"]),
                None if r.get("cut") is None else int(r["cut"]),
            )
            for r in route_doc["representatives"]
        )
        route = Route(
            np.asarray(route_doc["vertices"], dtype=float).reshape(-1, 2),
            np.asarray(route_doc["edges"], dtype=np.int64).reshape(-1, 2),
            coverage,
            reps,
        )
        speeds = doc["speeds"]
        v_doc = speeds["v_prime"]
        v_prime = math.inf if v_doc is None else float(v_doc)
        intruder_speed = float(doc.get("intruder_speed", 1.0))
        game = speeds.get("game")
        game_resolution = None if game is None else float(game["resolution"])
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise InvalidState(f"malformed plan document: {exc!r}") from exc
    return PlanDocument(env, route, v_prime, intruder_speed, game_resolution)
