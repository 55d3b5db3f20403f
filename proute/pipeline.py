"""plan(polygon, options) -> Plan, stage by stage (SPEC.md section 8).

Order: rrt -> pruned -> (representatives completed) -> simplified. The refined stage is
added by ``optim.refine``, and ``optim.pipeline`` composes the whole pipeline (plan ->
refine -> game -> guard start -> document); package ``optim`` imports this module, never
the reverse. The plan document's fields are written by :mod:`proute.document`.

Every stage records its tree, vertex count, length, v' and seconds. The v' of the rrt
stage is the v' of its pair paths between the pruned tree's representatives: pruning
removes only branches that no pair path uses, so those paths (hence L_ij, R'_ij, D_ij)
are the same in both trees, and we report the same value rather than recompute it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any, cast

import numpy as np
import shapely

from proute.document import plan_to_dict
from proute.errors import InvalidOption, PlannerExhausted
from proute.geometry import Environment
from proute.prune import prune
from proute.representatives import assign_representatives
from proute.route import Representative, Route
from proute.rrt import RRTOptions, ValidityChecker, extend_to_regions, grow_rrt
from proute.simplify import simplify
from proute.speeds import SpeedReport, compute_speeds

__all__ = ["Plan", "Stage", "plan"]

#: Stage status when the plan's time budget ran out (issue 15).
BUDGET_EXHAUSTED = "budget_exhausted"
#: Plan.extras key: seconds of the final route's pair table (not in the document; the
#: refiner budgets its steps with it, since each step ends with one such table).
TABLE_SECONDS = "table_seconds"
#: The clock of the plan's budget (a module attribute so tests can drive it).
_clock = time.perf_counter


@dataclass(frozen=True)
class Stage:
    """One construction stage (SPEC.md section 8).

    Attributes
    ----------
    name
        ``"rrt"``, ``"pruned"``, ``"simplified"`` or ``"refined"``.
    route
        The stage's tree.
    v_prime
        v' of the stage's route (``math.inf`` when unbounded).
    seconds
        Wall-clock time of the stage (its speed table included).
    status
        ``"done"``, or ``"budget_exhausted"`` when the plan's ``time_limit_s`` ran out
        before or during the stage: its route is then the best valid route so far (the
        previous stage's, when the stage did not run).
    """

    name: str
    route: Route
    v_prime: float
    seconds: float
    status: str = "done"


@dataclass(frozen=True, eq=False)
class Plan:
    """A planned p-route with everything the plan document reports (API.md).

    Attributes
    ----------
    env
        The environment.
    route
        The final route (last stage).
    speeds
        The speed bound of the final route (SPEC.md section 7).
    stages
        Every stage in order.
    seed
        The seed used (None when a Generator was passed in).
    intruder_speed
        v_I.
    rrt_iterations
        Samples drawn by Algorithm 1 (including any extension for representatives).
    unserved
        Reflex vertices the route sees whose R(v) it never met (v' unbounded then).
    extras
        Further report sections (``refinement``, ``game``, a footprint's ``robot_radius``
        and ``unguarded``; :func:`proute.document.plan_to_dict` writes them).
    route_env
        Footprint only (issue 18): the route region P (-) r, where every route edge must
        lie (the refiner's corridors use it); None: the route may use all of P.
    """

    env: Environment
    route: Route
    speeds: SpeedReport
    stages: tuple[Stage, ...]
    seed: int | None
    intruder_speed: float
    rrt_iterations: int = 0
    unserved: tuple[int, ...] = ()
    extras: Mapping[str, Any] = field(default_factory=dict)
    route_env: Environment | None = None

    @property
    def v_prime(self) -> float:
        """v' of the final route."""
        return self.speeds.v_prime

    @property
    def budget_exhausted(self) -> bool:
        """Whether some stage ran out of the plan's time budget (its route is still valid)."""
        return any(s.status == BUDGET_EXHAUSTED for s in self.stages)

    def with_stage(self, stage: Stage, speeds: SpeedReport, **extras: Any) -> Plan:
        """A copy with one more stage that becomes the final route."""
        return replace(
            self,
            route=stage.route,
            speeds=speeds,
            stages=(*self.stages, stage),
            extras={**self.extras, **extras},
        )

    def to_dict(self) -> dict[str, Any]:
        """The plan document of docs/api.md (:func:`proute.document.plan_to_dict`)."""
        return plan_to_dict(self)


def _convex_plan(
    env: Environment, seed: int | None, intruder_speed: float, region: Any = None
) -> Plan:
    """SPEC.md section 1: a convex P has no cuts; the route is its centroid, v' = 0.

    With a footprint whose region meets no essential cut (every pocket too narrow), the
    route is one point of P (-) r (its centroid when inside, else a point on its surface).
    """
    c = shapely.Polygon(env.vertices).centroid
    extras: dict[str, Any] = {}
    if region is not None:
        if not region.polygon.covers(c):
            c = region.polygon.point_on_surface()
        extras = _footprint_extras(region)
    route = Route(np.array([[c.x, c.y]]), np.zeros((0, 2), dtype=np.int64))
    speeds = compute_speeds(env, route, intruder_speed=intruder_speed)
    stages = tuple(
        Stage(name, route, speeds.v_prime, 0.0) for name in ("rrt", "pruned", "simplified")
    )
    return Plan(env, route, speeds, stages, seed, intruder_speed, extras=extras)


def _resolve_seed(seed: int | np.random.Generator | None) -> tuple[np.random.Generator, int | None]:
    if isinstance(seed, np.random.Generator):
        return seed, None
    if seed is None:
        entropy = cast(int, np.random.SeedSequence().entropy)  # an int when drawn
        seed = int(entropy % (2**31))  # recorded in the plan
    if not (0 <= int(seed) < 2**63):
        raise InvalidOption(f"seed must be a non-negative integer, got {seed}", field="seed")
    return np.random.default_rng(int(seed)), int(seed)


def plan(
    polygon: Any,
    *,
    seed: int | np.random.Generator | None = None,
    intruder_speed: float = 1.0,
    rrt: RRTOptions | Mapping[str, Any] | None = None,
    progress: Callable[[Stage], None] | None = None,
    time_limit_s: float | None = None,
    robot_radius: float = 0.0,
) -> Plan:
    """Plan a p-route: Algorithms 1, 2, representatives, Algorithm 5, speeds (SPEC.md 6-8).

    Parameters
    ----------
    polygon
        The environment: ``[x, y]`` pairs, a GeoJSON Polygon, or an :class:`Environment`.
    seed
        Seed or Generator; the same polygon and seed give the same plan.
    intruder_speed
        v_I > 0 (speeds scale with it).
    rrt
        :class:`RRTOptions` or a mapping of its fields.
    progress
        Called with each :class:`Stage` as it completes (``rrt`` and ``pruned`` together,
        once the pruned tree's speeds give both their v'); for progress reports of a long
        plan (the service's jobs, ``proute plan``'s progress bar). Exceptions it raises
        abort the plan (that is how a cancelled job stops).
    time_limit_s
        Budget of this call (issue 15); None: only the RRT's own limit. Algorithm 1 and
        its extension get at most what is left of it (a route must exist: running out
        there raises PlannerExhausted). The speed tables of a stage always complete (a
        v' must be exact); a stage that would start after the budget ran out is not run
        and reported with status ``budget_exhausted`` and the previous stage's route.
    robot_radius
        The guard's radius r (input units, issue 18): the route keeps clearance r from
        every wall (it is planned in P (-) r, :mod:`proute.footprint`); 0 is a point guard.

    Returns
    -------
    Plan

    Raises
    ------
    InvalidPolygon, InvalidOption
        Bad input; ``robot_does_not_fit`` and ``floor_splits`` for a footprint whose route
        region is empty or in pieces.
    PlannerExhausted
        Algorithm 1 ran out of budget before touching every essential cut; ``details``
        lists the unvisited cut ids and the iterations used.
    """
    env = polygon if isinstance(polygon, Environment) else Environment(polygon)
    if not (math.isfinite(intruder_speed) and intruder_speed > 0):
        raise InvalidOption(
            f"intruder_speed must be a positive number, got {intruder_speed}",
            field="intruder_speed",
            value=intruder_speed,
        )
    options = rrt if isinstance(rrt, RRTOptions) else RRTOptions(**dict(rrt or {}))
    rng, seed_used = _resolve_seed(seed)
    report = progress or (lambda stage: None)
    region = None
    if robot_radius != 0:
        from proute.footprint import route_region

        region = route_region(env, float(robot_radius))
    if not env.essential_cuts or (region is not None and not region.cut_pieces):
        convex = _convex_plan(env, seed_used, intruder_speed, region)
        for stage in convex.stages:
            report(stage)
        return convex

    started = _clock()

    def left() -> float:
        return math.inf if time_limit_s is None else time_limit_s - (_clock() - started)

    if time_limit_s is not None:
        options = replace(options, time_limit_s=min(options.time_limit_s, max(left(), 1e-3)))
    checker = ValidityChecker(env if region is None else region.env)
    t0 = _clock()
    grown = grow_rrt(
        env,
        seed=rng,
        options=options,
        checker=checker,
        cut_pieces=None if region is None else region.cut_pieces,
    )
    t_rrt = _clock() - t0
    if grown.status != "success":
        # what to raise, with the other budget's use (a user's next request): the iteration
        # cap often binds long before the time limit (200000 iterations took ~4 s on
        # agplib randsimple-500-1, which planned with 2000000)
        hint = (
            f"rrt.max_iterations (at most 10000000; this run used {grown.seconds:.1f} s of "
            f"its {options.time_limit_s:g} s time limit)"
            if grown.status == "exhausted_iterations"
            else f"rrt.time_limit_s (this run drew {grown.iterations} of its "
            f"{options.max_iterations} iterations"
            + (
                ""
                if time_limit_s is None
                else f"; {time_limit_s:.3g} s were left of the plan's time_limit_s"
            )
            + ")"
        )
        raise PlannerExhausted(
            f"Algorithm 1 stopped ({grown.status}) after {grown.iterations} iterations with "
            f"{len(grown.unvisited)} essential cut(s) unvisited: {list(grown.unvisited)}; "
            f"a larger {hint} may reach them",
            unvisited_cuts=list(grown.unvisited),
            iterations=grown.iterations,
            reason=grown.status,
            seconds=round(grown.seconds, 3),
        )
    iterations = grown.iterations

    t0 = _clock()
    if time_limit_s is not None:
        options = replace(options, time_limit_s=max(left(), 1e-3))
    pruned = prune(grown.route)
    route, unserved, extra = _complete_representatives(env, pruned, rng, options, checker, region)
    blocked: tuple[int, ...] = ()
    if region is not None:  # R(v) wholly outside P (-) r: reported, not served (footprint)
        blocked = tuple(k for k in unserved if region.polygon.disjoint(env.star_region_shape(k)))
        unserved = tuple(k for k in unserved if k not in blocked)
    iterations += extra
    # the pruned table belongs to the pruned stage (issue 15: it was outside every timer)
    t_table = _clock()
    pruned_speeds = compute_speeds(env, route, intruder_speed=intruder_speed, unserved=unserved)
    t_table = _clock() - t_table
    t_prune = _clock() - t0
    stage_rrt = Stage("rrt", grown.route, pruned_speeds.v_prime, t_rrt)
    stage_pruned = Stage("pruned", route, pruned_speeds.v_prime, t_prune)
    report(stage_rrt)
    report(stage_pruned)

    t0 = _clock()
    route_env = env if region is None else region.env  # shortcuts stay in P (-) r
    simplified = simplify(route_env, route) if left() > 0.0 else route
    # the simplified stage needs one more table; its cost grows with the tree's edges
    # (k x E shadow evaluations), so it is estimated from the pruned table's: the stage
    # is not completed when that would end past the budget (a table cannot stop
    # half-way). bench/buildings.py on the office floors (load ~13): the pruned stage
    # (mostly its table: the first one pays the environment's lazy visibility set-up,
    # and its tree has the most edges) took 26-59 s, the simplified stage 6-17 s.
    estimate = t_table * len(simplified.edges) / max(len(route.edges), 1)
    if left() <= estimate:
        stage_skipped = Stage(
            "simplified", route, pruned_speeds.v_prime, _clock() - t0, BUDGET_EXHAUSTED
        )
        report(stage_skipped)
        stages = (stage_rrt, stage_pruned, stage_skipped)
        return Plan(
            env,
            route,
            pruned_speeds,
            stages,
            seed_used,
            intruder_speed,
            iterations,
            unserved,
            extras={
                TABLE_SECONDS: t_table,
                **({} if region is None else _footprint_extras(region, blocked)),
            },
            route_env=None if region is None else region.env,
        )
    t_table = _clock()
    speeds = compute_speeds(env, simplified, intruder_speed=intruder_speed, unserved=unserved)
    t_table = _clock() - t_table
    if speeds.v_prime > pruned_speeds.v_prime:
        # SPEC.md section 11 (a documented deviation from the paper): shortcuts can move
        # the route so that shadows grow and some D_ij shrinks. When the result raised
        # v', simplify again keeping only the passes that do not raise it. Measured
        # rare (1 of 105 shared polygons in one bench/plan.py run, 0 in another), so the
        # extra speed tables are paid only then.
        simplified = simplify(route_env, route, accept=_no_rise(env, intruder_speed, unserved))
        speeds = compute_speeds(env, simplified, intruder_speed=intruder_speed, unserved=unserved)
    t_simplify = _clock() - t0

    stage_simplified = Stage("simplified", simplified, speeds.v_prime, t_simplify)
    report(stage_simplified)
    stages = (stage_rrt, stage_pruned, stage_simplified)
    extras = {TABLE_SECONDS: t_table}
    if region is not None:
        extras.update(_footprint_extras(region, blocked))
    return Plan(
        env,
        simplified,
        speeds,
        stages,
        seed_used,
        intruder_speed,
        iterations,
        unserved,
        extras=extras,
        route_env=None if region is None else region.env,
    )


def _footprint_extras(region: Any, blocked: tuple[int, ...] = ()) -> dict[str, Any]:
    """The plan document's footprint sections: ``robot_radius`` and ``summary.unguarded``.

    ``unguarded`` lists the essential cuts wholly outside P (-) r (pockets too narrow for
    the robot; the route never sees into them) and the reflex vertices whose R(v) lies
    wholly outside P (-) r (the route cannot stand where such a v cannot break LOS, so
    the speed table leaves v out: v' covers the rest of P, not the regions behind v).
    """
    unguarded = [dict(u) for u in region.unguarded]
    unguarded += [
        {
            "reflex_vertex": k,
            "cut": None,
            "reason": "the star region R(v) of this reflex vertex lies wholly outside the "
            "route region: the guard cannot stand where v cannot hide the intruder",
        }
        for k in blocked
    ]
    return {"robot_radius": region.radius, "unguarded": unguarded}


def _no_rise(
    env: Environment, intruder_speed: float, unserved: tuple[int, ...]
) -> Callable[[Route, Route], bool]:
    """An ``accept`` veto for :func:`simplify`: the pass must not raise v'."""

    def accept(before: Route, after: Route) -> bool:
        after_v = compute_speeds(env, after, intruder_speed=intruder_speed, unserved=unserved)
        before_v = compute_speeds(env, before, intruder_speed=intruder_speed, unserved=unserved)
        return after_v.v_prime <= before_v.v_prime

    return accept


#: Rounds of "assign representatives, grow into the R(v) still missed": a branch grown
#: into one R(v) can bring new reflex vertices into view, which may need another round.
MAX_REPRESENTATIVE_ROUNDS = 4


def _complete_representatives(
    env: Environment,
    route: Route,
    rng: np.random.Generator,
    options: RRTOptions,
    checker: ValidityChecker,
    region: Any = None,
) -> tuple[Route, tuple[int, ...], int]:
    """Representatives for every reflex vertex the route sees (SPEC.md section 6).

    Returns the route, the reflex vertices still unserved, and the samples drawn.
    """
    iterations = 0
    unserved: tuple[int, ...] = ()
    for _ in range(MAX_REPRESENTATIVE_ROUNDS):
        assigned = assign_representatives(env, route)
        route = assigned.route
        if not assigned.needs_growth:
            return route, (), iterations
        targets = {k: env.star_region_shape(k).buffer(10 * env.eps) for k in assigned.needs_growth}
        if region is not None:  # footprint: only the part of R(v) the robot can stand in
            targets = {k: t.intersection(region.polygon) for k, t in targets.items()}
            targets = {k: t for k, t in targets.items() if not t.is_empty}
            if not targets:
                break
        ext = extend_to_regions(env, route, targets, seed=rng, options=options, checker=checker)
        iterations += ext.iterations
        reps = [*route.representatives, *(Representative(k, v) for k, v in ext.reached.items())]
        route = prune(ext.route.with_representatives(reps))
        unserved = ext.unreached
        if unserved:
            break
    final = assign_representatives(env, route)
    return final.route, tuple(sorted({*unserved, *final.needs_growth})), iterations
