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
from proute.repair import derived_seed, merge_unbounded_pairs, unbounded_key
from proute.representatives import assign_representatives
from proute.route import Representative, Route
from proute.rrt import RRTOptions, ValidityChecker, extend_to_regions, grow_rrt
from proute.simplify import simplify
from proute.speeds import SpeedReport, compute_speeds

__all__ = ["Plan", "Stage", "plan", "repair"]

#: Stage status when the plan's time budget ran out (issue 15).
BUDGET_EXHAUSTED = "budget_exhausted"
#: Plan.extras key: seconds of the final route's pair table (not in the document; the
#: refiner budgets its steps with it, since each step ends with one such table).
TABLE_SECONDS = "table_seconds"
#: The clock of the plan's budget (a module attribute so tests can drive it).
_clock = time.perf_counter
#: Further runs of Algorithm 1 when the simplified v' is unbounded (issue 15).
RRT_RETRIES = 4
#: Share of the budget left after the first attempt that the retries may use.
RETRY_SHARE = 0.5
#: Plan.extras key (and plan document section) of what was tried on an unbounded v'.
UNBOUNDED_REPAIR = "unbounded_repair"
#: Plan.extras key of one attempt's merge moves (not in the document, which lists them
#: under ``unbounded_repair``).
_MERGES = "_merges"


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
    repair_context
        What :func:`repair` needs to run Algorithm 1 again (issue 15; set by
        :func:`plan`, None otherwise). Not part of the document.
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
    repair_context: Any = field(default=None, repr=False)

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
    unbounded_repair: bool = True,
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
    unbounded_repair
        Only when the simplified v' is unbounded (issue 15): :func:`repair` with its
        defaults (merge moves, then up to :data:`RRT_RETRIES` more runs of Algorithm 1)
        within what is left of ``time_limit_s``. A plan with a finite simplified v' is
        the same with or without it.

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
    attempt = _Attempt(env, intruder_speed, checker, region, rng, options)
    first = _run_attempt(attempt, rng, seed_used, options, report, left, time_limit_s)
    first = replace(first, repair_context=attempt)
    if not unbounded_repair:
        return first
    return repair(first, time_limit_s=None if time_limit_s is None else left())


def repair(
    first: Plan,
    *,
    time_limit_s: float | None = None,
    rrt_retries: int = RRT_RETRIES,
    merge: bool = True,
) -> Plan:
    """Issue 15's moves on a plan whose simplified v' is unbounded; the best plan found.

    1. Merge (``merge``): give both reflex vertices of an unbounded pair one
       representative in R(u) ∩ R(w) (:func:`proute.repair.merge_unbounded_pairs`),
       kept when the exact v' is lower.
    2. While v' is unbounded: rerun Algorithm 1 (then prune, representatives, simplify
       and the merge) with the seed :func:`proute.repair.derived_seed` of the request's
       seed and k = 1, 2, ... (of a number drawn from the request's generator when a
       Generator was passed in), at most ``rrt_retries`` times. The retries share
       :data:`RETRY_SHARE` of ``time_limit_s``; one starts only while the first
       attempt's seconds still fit in what is left of that share.

    The kept plan is the attempt with the lowest v' (then the fewest unbounded pairs;
    the earliest on a tie): its stages (the merge inside its simplified stage), and
    ``extras["unbounded_repair"]``: ``attempts`` (``{"seed", "v_prime",
    "unbounded_pairs", "merges"}`` or ``{"seed", "error"}``), ``kept`` (its index),
    ``seconds`` (all of the repair, the kept stages included). A plan with a finite
    simplified v', a plan whose simplified stage did not run (budget) and a plan not
    made by :func:`plan` (no ``repair_context``) are returned unchanged.

    Parameters
    ----------
    first
        A plan from :func:`plan` (with ``unbounded_repair=False``, or a refined one's
        unrefined input: its stages must end with ``simplified``).
    time_limit_s
        The budget of the repair; None: no limit (every retry runs: deterministic).
    rrt_retries, merge
        Which moves to make.
    """
    attempt = first.repair_context
    if (
        attempt is None
        or first.speeds.bounded
        or first.stages[-1].name != "simplified"
        or first.stages[-1].status != "done"
    ):
        return first
    if rrt_retries < 0:
        raise InvalidOption(f"rrt_retries must be >= 0, got {rrt_retries}", field="rrt_retries")
    started = _clock()
    end = math.inf if time_limit_s is None else started + time_limit_s

    def left() -> float:
        return end - _clock()

    best = attempt.merged(first, left) if merge else first
    best_index, entries = 0, [_attempt_entry(first.seed, best)]
    first_seconds = sum(s.seconds for s in first.stages)
    share_end = _clock() + RETRY_SHARE * max(left(), 0.0)

    def share_left() -> float:
        return share_end - _clock()

    base = first.seed if first.seed is not None else int(attempt.rng.integers(2**62))
    for k in range(1, rrt_retries + 1):
        if best.speeds.bounded or share_left() <= first_seconds:
            break
        seed_k = derived_seed(base, k)
        opts = attempt.options
        opts = replace(opts, time_limit_s=min(opts.time_limit_s, max(share_left(), 1e-3)))
        try:
            candidate = _run_attempt(
                attempt,
                np.random.default_rng(seed_k),
                first.seed,
                opts,
                lambda _: None,
                share_left,
                None if math.isinf(share_left()) else max(share_left(), 0.0),
            )
        except PlannerExhausted as exc:
            entries.append({"seed": seed_k, "error": exc.message})
            continue
        if merge and not candidate.speeds.bounded and candidate.stages[-1].status == "done":
            candidate = attempt.merged(candidate, share_left)
        entries.append(_attempt_entry(seed_k, candidate))
        if unbounded_key(candidate.speeds) < unbounded_key(best.speeds):
            best, best_index = candidate, k
    section = {"attempts": entries, "kept": best_index, "seconds": _clock() - started}
    extras = {key: v for key, v in best.extras.items() if key != _MERGES}
    return replace(best, extras={**extras, UNBOUNDED_REPAIR: section}, repair_context=attempt)


def _attempt_entry(seed: int | None, attempt: Plan) -> dict[str, Any]:
    """One attempt of ``unbounded_repair.attempts``."""
    return {
        "seed": seed,
        "v_prime": attempt.v_prime if attempt.speeds.bounded else None,
        "unbounded_pairs": unbounded_key(attempt.speeds)[1],
        "merges": list(attempt.extras.get(_MERGES, ())),
    }


class _Attempt:
    """One run of the pipeline's stages on one environment (Algorithm 1 to simplified).

    Issue 15's retries (:func:`repair`) run it again with another generator; everything
    that does not depend on the seed (the environment, the validity checker, the
    footprint region, the RRT options) is shared between the runs; ``rng`` is the
    request's generator (a retry's base seed is drawn from it when no seed was given).
    """

    def __init__(
        self,
        env: Environment,
        intruder_speed: float,
        checker: ValidityChecker,
        region: Any,
        rng: np.random.Generator,
        options: RRTOptions,
    ) -> None:
        self.env, self.intruder_speed = env, intruder_speed
        self.checker, self.region = checker, region
        self.rng, self.options = rng, options

    def merged(self, attempt: Plan, left: Callable[[], float]) -> Plan:
        """``attempt`` after the merge moves, inside its simplified stage (issue 15)."""
        t0 = _clock()
        result = merge_unbounded_pairs(
            self.env,
            attempt.route,
            attempt.speeds,
            intruder_speed=self.intruder_speed,
            route_env=self.env if self.region is None else self.region.env,
            time_left=left,
            table_seconds=float(attempt.extras.get(TABLE_SECONDS, 0.0)),
        )
        last = attempt.stages[-1]
        last = replace(
            last,
            route=result.route,
            v_prime=result.speeds.v_prime,
            seconds=last.seconds + (_clock() - t0),
        )
        return replace(
            attempt,
            route=result.route,
            speeds=result.speeds,
            stages=(*attempt.stages[:-1], last),
            extras={**attempt.extras, _MERGES: list(result.moves)},
        )


def _run_attempt(
    ctx: _Attempt,
    rng: np.random.Generator,
    seed_used: int | None,
    options: RRTOptions,
    report: Callable[[Stage], None],
    left: Callable[[], float],
    time_limit_s: float | None,
) -> Plan:
    """Algorithm 1, prune, representatives, simplify and their speed tables.

    ``left`` is the budget left (``math.inf`` without one); ``time_limit_s`` is None
    when there is no budget. Raises PlannerExhausted as :func:`plan` does.
    """
    env, intruder_speed = ctx.env, ctx.intruder_speed
    checker, region = ctx.checker, ctx.region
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
    extras: dict[str, Any] = {TABLE_SECONDS: t_table}
    t_simplify = _clock() - t0

    stage_simplified = Stage("simplified", simplified, speeds.v_prime, t_simplify)
    report(stage_simplified)
    stages = (stage_rrt, stage_pruned, stage_simplified)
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
