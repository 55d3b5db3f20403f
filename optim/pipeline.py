"""The whole pipeline in one place: plan -> refine -> game -> guard start -> document.

::

    polygon -> proute.pipeline.plan (rrt, pruned, simplified; SPEC.md section 8)
            -> optim.refine (stage refined, SPEC.md section 9)          when refine
            -> proute.game.attach_game (speeds.game, issue 8)           when game
            -> proute.document.plan_to_dict, then Algorithm 3's guard_start
               for intruder_start (proute.tracking)                      when given
            -> proute.document.finish_document (summary, warnings, trees)

Issue 14: this composition lived in ``service.planning``, so the CLI reached the refined
pipeline only through the service package. It lives here because ``optim`` is the
lowest package that may import both the library and the refiner (the direction stays
``service -> optim -> proute``). The service keeps only its own concerns (the request
schema, job processes, signals, the progress file) and calls :func:`plan_document`
through ``service.planning.plan_document``; ``proute plan`` calls it directly.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from typing import Any, ClassVar

from optim.refine import refine as refine_route
from proute.document import coverage_plan_to_dict, finish_document, finite, route_to_dict
from proute.errors import InvalidOption, OutsidePolygon, PlannerExhausted, ProuteError
from proute.geometry import Environment
from proute.geometry.holes import HoledEnvironment
from proute.pipeline import UNBOUNDED_REPAIR, Plan, Stage, plan, repair
from proute.repair import unbounded_key

__all__ = [
    "COVERAGE_SHARE",
    "DEFAULT_REFINE_TIME_LIMIT_S",
    "REPAIR_RESERVE",
    "RRT_SHARE",
    "ProgressReport",
    "has_holes",
    "plan_document",
]

#: Share of the plan's ``time_limit_s`` that Algorithm 1 may use unless ``rrt`` gives its
#: own ``time_limit_s`` (issue 15). Without a tree there is no route at all, so it gets the
#: largest share; the pair tables always complete and the refiner takes what is left.
RRT_SHARE = 0.5
#: Share of the budget left after an unbounded simplified stage that the first refinement
#: leaves for issue 15's moves (:func:`_repair_unbounded`; unused when the refined v' is
#: finite). Measured on randsimple-100-1 (bench/unbounded.py, seed 1, 60 s): the refiner
#: used all that was left and the moves never ran.
REPAIR_RESERVE = 0.25
#: The refiner's limit of a plan without a budget (``time_limit_s=None``): refine()'s own
#: default, since "what is left" of no budget is unbounded.
DEFAULT_REFINE_TIME_LIMIT_S = 60.0


class ProgressReport:
    """Turns the pipeline's and the refiner's callbacks into a job's progress (issue 16).

    Each report is ``{"stage", "progress", "stages_done"}``: the stage now running (the
    names of the plan document's ``stages``, then ``"game"`` and ``"guard_start"``), the
    share of the work done in [0, 1] (monotone; 1 only when the job is done, which the
    job's owner records) and ``[{"name", "seconds", "v_prime"}]`` of the finished stages.

    The share is a fixed weight per stage, because the stages' costs are not known in
    advance: without refinement the RRT usually dominates (rrt 0.6, pruned 0.75,
    simplified 0.9); with it the refiner's budget does (rrt 0.25, pruned 0.3, simplified
    0.4, then 0.4 to 0.9 by the refiner's own share of its budget per outer iteration).

    Parameters
    ----------
    sink
        Receives every report (a file write in a worker, a progress bar in the CLI).
    refine, game
        Whether those stages will run.
    """

    _WEIGHTS: ClassVar[dict[bool, dict[str, float]]] = {
        False: {"rrt": 0.6, "pruned": 0.75, "simplified": 0.9, "refined": 0.9},
        True: {"rrt": 0.25, "pruned": 0.3, "simplified": 0.4, "refined": 0.9},
    }
    _NEXT: ClassVar[dict[str, str]] = {
        "rrt": "simplified",
        "pruned": "simplified",
        "simplified": "refined",
    }

    def __init__(self, sink: Callable[[dict[str, Any]], None], *, refine: bool, game: bool) -> None:
        self._sink = sink
        self._weights = self._WEIGHTS[refine]
        self._refine, self._game = refine, game
        self.stage = "rrt"
        self.progress = 0.0
        self.stages_done: list[dict[str, Any]] = []

    def _emit(self, stage: str, progress: float) -> None:
        self.stage = stage
        self.progress = max(self.progress, min(progress, 0.99))
        self._sink(
            {"stage": stage, "progress": self.progress, "stages_done": list(self.stages_done)}
        )

    def on_stage(self, stage: Stage) -> None:
        """Callback of :func:`proute.pipeline.plan` (a finished ``Stage``)."""
        v = float(stage.v_prime)
        self.stages_done.append(
            {"name": stage.name, "seconds": float(stage.seconds), "v_prime": finite(v)}
        )
        following = self._NEXT.get(stage.name, "finish")
        if following == "refined" and not self._refine:
            following = "game" if self._game else "finish"
        self._emit(following, self._weights.get(stage.name, self.progress))

    def on_refine(self, share: float) -> None:
        """Callback of :func:`optim.refine.refine`: its share of the budget after an iteration."""
        lo, hi = self._weights["simplified"], self._weights["refined"]
        self._emit("refined", lo + (hi - lo) * min(max(share, 0.0), 1.0))

    def on_step(self, stage: str, progress: float) -> None:
        """A later step of the composition (``game``, ``guard_start``)."""
        self._emit(stage, progress)


def _outer_ring(polygon: Any) -> Any:
    """The outer ring as given: a GeoJSON Polygon's first ring, a ring, an Environment's."""
    if isinstance(polygon, Environment):
        return polygon.vertices.tolist()
    if isinstance(polygon, Mapping):
        return polygon["coordinates"][0]
    return polygon


def _guard_start(doc: dict[str, Any], start: list[float]) -> Any:
    """Fill ``guard_start`` (or ``guard_start_reason``) of ``doc`` by Algorithm 3.

    The context is rebuilt from the document, as /track rebuilds it, so the start is the
    one a first /track call of the stored plan computes. Returns that context.
    """
    # tracking's kernels load on first use: only plans with an intruder_start pay for them
    from proute.tracking import TrackingContext, start_tracking

    ctx = TrackingContext.from_document(doc)
    try:
        step = start_tracking(ctx, start)
    except ProuteError as exc:
        if exc.code != "no_feasible_start":
            raise
        doc["guard_start"] = None
        doc["guard_start_reason"] = exc.message
        return ctx
    doc["guard_start"] = step.to_dict()["guard"]
    return ctx


def has_holes(polygon: Any) -> bool:
    """Whether ``polygon`` (any form :func:`plan_document` takes) has holes (issue 19)."""
    if isinstance(polygon, HoledEnvironment):
        return polygon.n_holes > 0
    if isinstance(polygon, Mapping):
        if polygon.get("type") == "Polygon":
            return len(polygon.get("coordinates") or []) > 1
        return bool(polygon.get("holes"))
    return False


#: Share of a plan's ``time_limit_s`` for the covering route of P with holes (issue 19);
#: the pursuit game, which gives the plan its speed, takes what is left.
COVERAGE_SHARE = 0.4
#: ``warnings[k]`` of a plan with holes that asked for refinement (issue 19).
HOLES_NOT_REFINED = (
    "routes of P with holes are not refined: the refiner minimises v', which is not "
    "defined with holes, and no cheap proxy of the game's speed is known to it"
)


def _plan_holes(
    polygon: Any,
    *,
    seed: int | None,
    intruder_speed: float,
    intruder_start: Sequence[float] | None,
    robot_radius: float,
    time_limit_s: float | None,
    refine: bool,
    game_resolution: float | None,
    game_grid: Mapping[str, Any] | None,
    include: Sequence[str],
    progress: Callable[[dict[str, Any]], None] | None,
) -> dict[str, Any]:
    """:func:`plan_document` for P with holes: covering route, then the game (issue 19).

    Decisions: the route is :func:`proute.coverage.coverage_route`'s tree; its speed is
    the pursuit game's certified ``v_conservative`` (the game always runs: it is the only
    speed), the guard's start and moves come from the game's policy (POST /track with
    ``strategy: "game"``), the route is not refined (:data:`HOLES_NOT_REFINED`), and a
    robot footprint is refused (its erosion of P is not implemented for holes).
    """
    from proute.coverage import CoverageOptions, coverage_route
    from proute.game import game_speed

    started = time.perf_counter()
    if robot_radius > 0:
        raise InvalidOption(
            "robot_radius > 0 is not supported for polygons with holes yet (the footprint's "
            "erosion of P is implemented for simple polygons only)",
            code="holes_footprint_not_supported",
            field="robot_radius",
        )
    env = polygon if isinstance(polygon, HoledEnvironment) else HoledEnvironment(polygon)
    if intruder_start is not None and not env.contains_point(intruder_start):
        raise OutsidePolygon(
            f"intruder_start {intruder_start} is not in the polygon",
            field="intruder_start",
            point=intruder_start,
        )
    sink = progress or (lambda _: None)
    done: list[dict[str, Any]] = []

    def report(stage: str, share: float) -> None:
        sink({"stage": stage, "progress": share, "stages_done": list(done)})

    budget = 60.0 if time_limit_s is None else float(time_limit_s)
    report("coverage", 0.0)
    cover = coverage_route(
        env, seed=seed, options=CoverageOptions(time_limit_s=max(COVERAGE_SHARE * budget, 1e-3))
    )
    stage = {
        "name": "coverage",
        "vertices": cover.route.n_vertices,
        "length": cover.route.length,
        "v_prime": None,
        "seconds": cover.seconds,
        "status": "done",
        "route": route_to_dict(cover.route),
    }
    done.append({"name": "coverage", "seconds": cover.seconds, "v_prime": None})
    report("game", 0.4)
    left = max(budget - (time.perf_counter() - started), 1e-3)
    warnings: list[dict[str, str]] = []
    game_doc: dict[str, Any] | None
    try:
        # the grid's build gets what is left; the search stops between its rounds, so
        # it gets half of that (a round can take seconds on a large grid)
        game = game_speed(
            env,
            cover.route,
            intruder_speed=intruder_speed,
            resolution=game_resolution,
            time_limit_s=max(0.5 * left, 1e-3),
            deadline=started + budget,
            **(game_grid or {}),
        )
        game_doc = game.to_dict()
        if game.status != "ok":
            warnings.append(
                {
                    "code": "game_budget_exhausted",
                    "message": f"the pursuit game stopped early ({game.status}): its speed "
                    "is the smallest feasible one it found, still certified (null: none)",
                }
            )
    except PlannerExhausted as exc:
        if exc.code != "game_budget_exhausted":
            raise
        game_doc = None
        warnings.append({"code": "game_budget_exhausted", "message": exc.message})
    doc = finite(
        coverage_plan_to_dict(
            env, cover, game_doc, seed=seed, intruder_speed=intruder_speed, stages=[stage]
        )
    )
    if warnings:
        doc.setdefault("warnings", []).extend(warnings)
    if refine:
        doc.setdefault("warnings", []).append(
            {"code": "holes_not_refined", "message": HOLES_NOT_REFINED}
        )
    if intruder_start is not None:
        doc["guard_start"] = None
        doc["guard_start_reason"] = (
            "P has holes: the guard's start and moves come from the pursuit game's policy "
            '(POST /track with strategy "game")'
        )
    return finish_document(doc, ring=doc["polygon"], include=include)


def _repair_unbounded(
    unrefined: Plan, result: Plan, refined: Callable[[Plan], Plan], left: Callable[[], float]
) -> Plan:
    """Issue 15's moves when the refined v' is unbounded; the better refined plan.

    :func:`proute.pipeline.repair` (merges, then more runs of Algorithm 1) on the
    unrefined plan within what is left of the budget; when it found a better simplified
    route, that route is refined too, and the refined plan with the lower v' (then fewer
    unbounded pairs; the first on a tie) is kept. Either way the kept plan's document
    lists what was tried (``unbounded_repair``; with ``repaired_refined_v_prime`` when
    the repaired route was refined and not kept).
    """
    repaired = repair(unrefined, time_limit_s=None if math.isinf(left()) else left())
    section = repaired.extras.get(UNBOUNDED_REPAIR)
    if section is None:
        return result
    if unbounded_key(repaired.speeds) < unbounded_key(unrefined.speeds):
        candidate = refined(repaired)
        if unbounded_key(candidate.speeds) < unbounded_key(result.speeds):
            return candidate
        # refined, the repaired route was not better: the first plan is kept
        section = {**section, "repaired_refined_v_prime": candidate.v_prime}
    return replace(result, extras={**result.extras, UNBOUNDED_REPAIR: section})


def plan_document(
    polygon: Any,
    *,
    seed: int | None = None,
    intruder_speed: float = 1.0,
    intruder_start: Sequence[float] | None = None,
    robot_radius: float = 0.0,
    rrt: Mapping[str, Any] | None = None,
    time_limit_s: float | None = None,
    refine: bool = True,
    slide_representatives: bool = True,
    refine_iterations: int = 30,
    refine_time_limit_s: float | None = None,
    game: bool = False,
    game_resolution: float | None = None,
    game_grid: Mapping[str, Any] | None = None,
    include: Sequence[str] = (),
    progress: Callable[[dict[str, Any]], None] | None = None,
    on_context: Callable[[Any], None] | None = None,
) -> dict[str, Any]:
    """Plan end to end and return the plan document (docs/api.md, without ``plan_id``).

    Parameters
    ----------
    polygon
        A ring of ``[x, y]`` points, a GeoJSON Polygon dict, or an :class:`Environment`.
    seed, intruder_speed, robot_radius
        As :func:`proute.pipeline.plan`.
    intruder_start
        x_I(0): when given, the document's ``guard_start`` is Algorithm 3's start (or
        null with ``guard_start_reason``).
    rrt
        Algorithm 1's options (:class:`proute.rrt.RRTOptions` fields); without a
        ``time_limit_s`` it gets :data:`RRT_SHARE` of the plan's budget.
    time_limit_s
        One budget for the whole plan (issue 15); None: each stage's own limit.
    refine, slide_representatives, refine_iterations
        Whether to run :func:`optim.refine.refine`, and its options.
    refine_time_limit_s
        The refiner's limit, capped by what is left of the budget; None: what is left.
    game, game_resolution
        Whether to solve the pursuit game on the final route (``speeds.game``), and h.
    game_grid
        Further :func:`proute.game.attach_game` grid options (``grade_reflex``,
        ``refine``; None values: the library's defaults, issue 19).
    include
        ``"trees"`` keeps every stage's tree in the document.
    progress
        Receives the reports of a :class:`ProgressReport` as the plan advances; an
        exception it raises stops the plan (a cancelled job).
    on_context
        Receives the :class:`proute.tracking.TrackingContext` that the guard start was
        computed with (only with ``intruder_start``), so that a caller storing the
        context does not build it twice (issue 15).

    Returns
    -------
    dict
        The plan document with finite JSON values.

    Raises
    ------
    ProuteError
        InvalidPolygon, InvalidOption, OutsidePolygon, PlannerExhausted (client input).
    """
    if has_holes(polygon):
        # issue 19: P with holes has no v'; its route covers P, its speed is the game's
        return _plan_holes(
            polygon,
            seed=seed,
            intruder_speed=intruder_speed,
            intruder_start=intruder_start,
            robot_radius=robot_radius,
            time_limit_s=time_limit_s,
            refine=refine,
            game_resolution=game_resolution,
            game_grid=game_grid,
            include=include,
            progress=progress,
        )
    started = time.perf_counter()
    budget = math.inf if time_limit_s is None else time_limit_s

    def left() -> float:
        return budget - (time.perf_counter() - started)

    env = polygon if isinstance(polygon, Environment) else Environment(polygon)
    if intruder_start is not None and not env.contains_point(intruder_start):
        raise OutsidePolygon(
            f"intruder_start {intruder_start} is not in the polygon",
            field="intruder_start",
            point=intruder_start,
        )
    report = ProgressReport(progress or (lambda _: None), refine=refine, game=game)
    rrt_options = dict(rrt or {})
    if time_limit_s is not None:
        rrt_options.setdefault("time_limit_s", RRT_SHARE * time_limit_s)
    result = plan(
        env,
        seed=seed,
        intruder_speed=intruder_speed,
        rrt=rrt_options,
        time_limit_s=None if time_limit_s is None else max(left(), 1e-3),
        progress=report.on_stage,
        robot_radius=robot_radius,
        # with refinement, issue 15's moves wait for the refined v' (the refiner makes
        # half of the unbounded simplified routes finite: 10 of 20 in bench/unbounded.py)
        unbounded_repair=not refine,
    )
    if refine:

        def refined(unrefined: Plan, share: float = 1.0) -> Plan:
            # the refiner gets what is left of the plan's budget (its own limit, when
            # given, is an override capped by that); with nothing left it reports a
            # budget_exhausted stage holding the simplified route
            limit = share * max(left(), 0.0)
            if refine_time_limit_s is not None:
                limit = min(limit, refine_time_limit_s)
            if math.isinf(limit):
                limit = DEFAULT_REFINE_TIME_LIMIT_S
            return refine_route(
                unrefined,
                slide_representatives=slide_representatives,
                max_iterations=refine_iterations,
                time_limit_s=limit,
                progress=report.on_refine,
            )

        # an unbounded simplified route keeps REPAIR_RESERVE of the budget for the moves
        # of issue 15 in case the refiner does not make it finite
        unrefined = result
        result = refined(result, 1.0 if result.speeds.bounded else 1.0 - REPAIR_RESERVE)
        if not result.speeds.bounded and left() > 0.0:
            result = _repair_unbounded(unrefined, result, refined, left)
        report.on_stage(result.stages[-1])
    if game:
        # issue 8: the pursuit game's minimum speed of the final route, as speeds.game
        from proute.game import attach_game

        report.on_step("game", report.progress)
        result = attach_game(result, resolution=game_resolution, **(game_grid or {}))
    doc = finite(result.to_dict())
    if intruder_start is not None:
        report.on_step("guard_start", max(report.progress, 0.95))
        ctx = _guard_start(doc, list(intruder_start))
        if on_context is not None:
            on_context(ctx)
    # issue 17: summary and warnings added, stage trees only on request
    return finish_document(doc, ring=_outer_ring(polygon), include=include)
