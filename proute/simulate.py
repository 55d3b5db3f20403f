"""Adversarial simulation of the tracking strategy (SPEC.md section 10).

:func:`simulate` runs an intruder strategy against the guard of Algorithms 3 and 4
(:mod:`proute.tracking`), through the same stateless step function the HTTP service uses,
and measures what the paper does not prove for discrete steps: the fraction of steps
with line of sight, the first loss, the largest guard speed used, and two checks that
must stay at 0 (guard off the route, guard faster than its cap).

Intruder strategies (each moves at most v_I dt per step, along geodesic shortest paths,
so it stays in P):

- ``"random_waypoints"``: uniform random points of P, one after the other.
- ``"greedy_escape"``: every step, toward the geodesically nearest point hidden from the
  guard's current position, among a fixed sample of P (uniform points plus a small ring
  of points around every reflex vertex, where shadows open first). When nothing in the
  sample is hidden it walks to random waypoints.
- ``"worst_pair_shuttle"``: back and forth between the regions R'_ij(p_i), R'_ij(p_j) of
  the worst pair (largest v'_ij), aiming at the points that realise D_ij (just inside
  each region), which forces the guard to run the whole of L_ij while the intruder runs
  about D_ij. Without a pair (v' = 0) it walks to random waypoints.
- ``"scripted"``: a given list of points visited in order (geodesically), then it stays.

Shortest paths come from the reflex-vertex visibility graph of
:class:`~proute.geometry.geodesic.GeodesicIndex` with scipy's predecessor matrix.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import shortest_path

from proute.errors import InvalidOption, NoFeasibleStart, ProuteError
from proute.geometry import Environment
from proute.geometry.visibility import visible_mask
from proute.tracking import DEFAULT_RULE, StepResult, TrackingContext, start_tracking, track_step

__all__ = [
    "GUARDS",
    "STRATEGIES",
    "GameContext",
    "HoledNavigator",
    "Navigator",
    "SimulationResult",
    "simulate",
]

FloatArray = NDArray[np.float64]

STRATEGIES = ("random_waypoints", "greedy_escape", "worst_pair_shuttle", "margin_race", "scripted")

#: Guard strategies of :func:`simulate`: the paper's Algorithms 3-4, the pursuit game's.
GUARDS = ("paper", "game", "game_reactive", "game_estimate")

#: Random starts tried before reporting that no feasible guard start exists.
_START_TRIES = 200

#: Uniform samples of P for the greedy intruder, and points per reflex-vertex ring.
_GREEDY_SAMPLES = 400
_RING_POINTS = 8

#: Route sample points of the margin racer (at most), and its hysteresis in steps of dt.
_RACE_ROUTE_SAMPLES = 300
_RACE_HYSTERESIS_STEPS = 2.0


# ------------------------------------------------------------------------ navigation
class Navigator:
    """Geodesic shortest paths between points of P (SPEC.md section 5), as polylines.

    Parameters
    ----------
    env
        The environment; uses its :class:`GeodesicIndex` (bitangent reflex graph).
    """

    def __init__(self, env: Environment) -> None:
        self.env = env
        self.geodesic = env.geodesic
        if len(self.geodesic.reflex):
            _, pred = shortest_path(
                self.geodesic.graph, method="D", directed=False, return_predecessors=True
            )
        else:
            pred = np.zeros((0, 0), dtype=np.int32)
        self.predecessors = pred

    def path(self, a: FloatArray, b: FloatArray) -> FloatArray:
        """The shortest path from a to b inside P as an (m, 2) polyline (a first, b last)."""
        g = self.geodesic
        if float(np.hypot(*(b - a))) <= self.env.eps or g.sees(a, b):
            return np.vstack([a, b])
        pos_a, len_a = g.point_legs(a)
        pos_b, len_b = g.point_legs(b)
        if pos_a.size == 0 or pos_b.size == 0:
            return np.vstack([a, a])  # unreachable (not expected in P): stay
        via = len_a[:, None] + g.table[np.ix_(pos_a, pos_b)] + len_b[None, :]
        k = int(np.argmin(via))
        if not np.isfinite(via.flat[k]):
            return np.vstack([a, a])
        u, w = int(pos_a[k // via.shape[1]]), int(pos_b[k % via.shape[1]])
        chain = [w]
        while chain[-1] != u:
            chain.append(int(self.predecessors[u, chain[-1]]))
        return np.vstack([a, g.points[chain[::-1]], b])

    def distances_from(self, x: FloatArray, legs_table: FloatArray, samples: FloatArray) -> Any:
        """Geodesic distances from x to every sample (``legs_table``: reflex -> sample)."""
        direct = np.hypot(*(samples - x).T)
        seen = visible_mask(self.env, x, samples)
        out = np.where(seen, direct, np.inf)
        pos, lengths = self.geodesic.point_legs(x)
        if pos.size:
            out = np.minimum(out, (lengths[:, None] + legs_table[pos]).min(axis=0))
        return out

    def reflex_to_samples(self, samples: FloatArray) -> FloatArray:
        """(r, S): geodesic distance from every reflex vertex (as a bend) to each sample."""
        g = self.geodesic
        r = len(g.reflex)
        out = np.full((r, len(samples)), np.inf)
        for s, point in enumerate(samples):
            pos, lengths = g.point_legs(point)
            if pos.size:
                out[:, s] = (g.table[:, pos] + lengths[None, :]).min(axis=1)
        return out


class HoledNavigator(Navigator):
    """:class:`Navigator` for P with holes (issue 19): geodesics of the holed environment.

    :class:`~proute.geometry.holes.HoledEnvironment` answers paths and distances itself
    (its reflex visibility graph over every ring); ``legs_table`` is not used.
    """

    def __init__(self, env: Any) -> None:
        self.env = env
        self.holed = env

    def path(self, a: FloatArray, b: FloatArray) -> FloatArray:
        """The shortest path from a to b inside P (a first, b last)."""
        if float(np.hypot(*(b - a))) <= self.env.eps:
            return np.vstack([a, b])
        return np.asarray(self.holed.geodesic_path(a, b), dtype=np.float64)

    def distances_from(self, x: FloatArray, legs_table: FloatArray, samples: FloatArray) -> Any:
        """Geodesic distances from x to every sample."""
        return np.asarray(self.holed.geodesic_distances(x[None, :], samples))[0]

    def reflex_to_samples(self, samples: FloatArray) -> FloatArray:
        """Not needed with holes (:meth:`distances_from` is direct): an empty table."""
        return np.zeros((0, len(samples)))


@dataclass(frozen=True, eq=False)
class GameContext:
    """What the simulator needs of a plan of P with holes (issue 19), in place of a
    :class:`~proute.tracking.TrackingContext` (the paper's tracking is not defined there).

    ``v_prime`` is the plan's certified game speed (``speeds.game.v_conservative``), the
    default guard speed; only the game's guards (``guard="game"`` and its variants) and
    the intruders that need no speed table (random waypoints, greedy escape, the margin
    racer, scripted) run on it.
    """

    env: Any
    route: Any
    intruder_speed: float
    v_prime: float

    def sees(self, a: Any, b: Any) -> bool:
        """Line of sight between two points of P."""
        return bool(self.env.segment_in_polygon(np.asarray(a, float), np.asarray(b, float)))

    @classmethod
    def from_document(cls, doc: dict[str, Any]) -> GameContext:
        """The context of a stored plan document with holes."""
        from proute.document import read_plan

        plan = read_plan(doc)
        v = ((doc.get("speeds") or {}).get("game") or {}).get("v_conservative")
        return cls(plan.env, plan.route, plan.intruder_speed, math.inf if v is None else float(v))


def _advance(path: FloatArray, budget: float) -> tuple[FloatArray, FloatArray, float]:
    """Move along a polyline by ``budget``: (new point, rest of the path, unused budget)."""
    point = path[0]
    for k in range(1, len(path)):
        seg = float(np.hypot(*(path[k] - point)))
        if seg >= budget:
            frac = budget / seg if seg > 0 else 0.0
            new = point + frac * (path[k] - point)
            return new, np.vstack([new, path[k:]]), 0.0
        budget -= seg
        point = path[k]
    return point, point[None, :].copy(), budget


def random_point(env: Environment, rng: np.random.Generator) -> FloatArray:
    """A uniform random point of P (rejection sampling in the bounding box)."""
    x0, y0, x1, y1 = env.bounds
    while True:
        batch = np.column_stack([rng.uniform(x0, x1, 64), rng.uniform(y0, y1, 64)])
        inside = env.contains_points(batch)
        if inside.any():
            return batch[int(np.argmax(inside))]


# ------------------------------------------------------------------------ intruders
class _Intruder:
    """An intruder strategy: ``step(x, guard, budget) -> x'`` with |x' - x|_geo <= budget."""

    def __init__(self, nav: Navigator, rng: np.random.Generator) -> None:
        self.nav = nav
        self.rng = rng
        self.path: FloatArray | None = None

    def start(self) -> FloatArray | None:
        """A preferred start, or None for a random one."""
        return None

    def step(self, x: FloatArray, guard: FloatArray, budget: float) -> FloatArray:
        raise NotImplementedError

    def _follow(self, x: FloatArray, budget: float, goals: Any) -> FloatArray:
        """Walk along the current path, asking ``goals()`` for the next goal when done."""
        for _ in range(64):
            if self.path is None or len(self.path) < 2:
                goal = goals()
                if goal is None:
                    return x
                self.path = self.nav.path(x, goal)
            x, self.path, budget = _advance(self.path, budget)
            if budget <= 0.0:
                return x
            self.path = None
        return x


class _RandomWaypoints(_Intruder):
    def step(self, x: FloatArray, guard: FloatArray, budget: float) -> FloatArray:
        return self._follow(x, budget, lambda: random_point(self.nav.env, self.rng))


class _Scripted(_Intruder):
    def __init__(self, nav: Navigator, rng: np.random.Generator, points: FloatArray) -> None:
        super().__init__(nav, rng)
        self.points = points
        self.next_index = 1

    def start(self) -> FloatArray | None:
        return self.points[0]

    def _goal(self) -> FloatArray | None:
        if self.next_index >= len(self.points):
            return None
        goal = self.points[self.next_index]
        self.next_index += 1
        return goal

    def step(self, x: FloatArray, guard: FloatArray, budget: float) -> FloatArray:
        return self._follow(x, budget, self._goal)


class _GreedyEscape(_Intruder):
    def __init__(self, nav: Navigator, rng: np.random.Generator) -> None:
        super().__init__(nav, rng)
        self.samples = _sample_targets(nav, rng)
        self.legs_table = nav.reflex_to_samples(self.samples)
        self.wander: _RandomWaypoints = _RandomWaypoints(nav, rng)

    def step(self, x: FloatArray, guard: FloatArray, budget: float) -> FloatArray:
        hidden = ~visible_mask(self.nav.env, guard, self.samples)
        if not hidden.any():
            return self.wander.step(x, guard, budget)
        self.wander.path = None
        dist = self.nav.distances_from(x, self.legs_table, self.samples)
        dist = np.where(hidden, dist, np.inf)
        goal = self.samples[int(np.argmin(dist))]
        self.path = self.nav.path(x, goal)
        new, self.path, _ = _advance(self.path, budget)
        return new


def _sample_targets(nav: Navigator, rng: np.random.Generator) -> FloatArray:
    """Uniform points of P plus small rings round every reflex vertex (where LOS breaks)."""
    env = nav.env
    uniform = np.array([random_point(env, rng) for _ in range(_GREEDY_SAMPLES)])
    rings = [uniform]
    radius = 0.02 * env.diam
    angles = np.linspace(0.0, 2 * math.pi, _RING_POINTS, endpoint=False)
    circle = np.column_stack([np.cos(angles), np.sin(angles)])
    for k in env.reflex_vertices:
        ring = env.vertices[k] + radius * circle
        rings.append(ring[env.contains_points(ring)])
    return np.vstack(rings)


class _MarginRace(_Intruder):
    """The adversary of issue 13: race to the hidden point the guard can see latest.

    Per step, for every sample point z hidden from the guard: T_guard(z) = the tree
    distance from the guard to the nearest route point that sees z, over v_g, and
    T_intruder(z) = d(x_I, z) / v_I (geodesic); the intruder walks toward the z with the
    largest margin T_guard(z) - T_intruder(z) (where it is positive the intruder gets
    there unseen by a guard that had to walk). Hysteresis: the current goal is kept while
    its margin is within :data:`_RACE_HYSTERESIS_STEPS` dt of the best (so it does not
    dither between two goals); with no hidden sample it takes the largest margin over all.
    Route points are sampled (at most :data:`_RACE_ROUTE_SAMPLES`) and the guard is put
    at the nearest sample, so T_guard is exact up to the sample spacing.
    """

    def __init__(
        self,
        nav: Navigator,
        rng: np.random.Generator,
        ctx: TrackingContext,
        guard_speed: float,
        dt: float,
    ) -> None:
        super().__init__(nav, rng)
        env = nav.env
        self.samples = _sample_targets(nav, rng)
        self.legs_table = nav.reflex_to_samples(self.samples)
        self.intruder_speed = ctx.intruder_speed
        self.guard_speed = guard_speed
        self.hysteresis = _RACE_HYSTERESIS_STEPS * dt
        self.goal: int | None = None
        route = ctx.route
        if len(route.edges) == 0:
            points = route.vertices[:1].copy()
            tree = np.zeros((1, 1))
        else:
            spacing = max(route.length / _RACE_ROUTE_SAMPLES, env.eps)
            nodes: list[FloatArray] = list(route.vertices)
            links: list[tuple[int, int, float]] = []
            for (a, b), length in zip(
                route.edges.tolist(), route.edge_lengths.tolist(), strict=True
            ):
                pieces = max(1, min(math.ceil(length / spacing), _RACE_ROUTE_SAMPLES))
                previous = a
                for k in range(1, pieces):
                    nodes.append(
                        route.vertices[a] + (k / pieces) * (route.vertices[b] - route.vertices[a])
                    )
                    links.append((previous, len(nodes) - 1, length / pieces))
                    previous = len(nodes) - 1
                links.append((previous, b, length / pieces))
            points = np.array(nodes)
            rows, cols, weights = zip(*links, strict=True)
            graph = coo_matrix((weights, (rows, cols)), shape=(len(points), len(points))).tocsr()
            tree = shortest_path(graph, method="D", directed=False)
        self.route_points = points
        # sees[r, s]: route sample r sees target sample s
        self.sees = np.array([visible_mask(env, point, self.samples) for point in points])
        # reach[r, s]: tree distance from route sample r to the nearest route sample seeing s
        reach = np.full((len(points), len(self.samples)), np.inf)
        for s in range(len(self.samples)):
            seeing = np.nonzero(self.sees[:, s])[0]
            if seeing.size:
                reach[:, s] = tree[:, seeing].min(axis=1)
        self.reach = reach

    def step(self, x: FloatArray, guard: FloatArray, budget: float) -> FloatArray:
        r = int(np.argmin(np.hypot(*(self.route_points - guard).T)))
        hidden = ~visible_mask(self.nav.env, guard, self.samples)
        t_guard = self.reach[r] / self.guard_speed if self.guard_speed > 0 else np.inf
        t_intruder = self.nav.distances_from(x, self.legs_table, self.samples) / self.intruder_speed
        margin = np.where(np.isfinite(t_intruder), t_guard - t_intruder, -np.inf)
        if hidden.any():
            margin = np.where(hidden, margin, -np.inf)
        best = int(np.argmax(margin))
        if self.goal is None or margin[self.goal] < margin[best] - self.hysteresis:
            self.goal = best
            self.path = None
        if self.path is None or len(self.path) < 2:
            self.path = self.nav.path(x, self.samples[self.goal])
        new, self.path, _ = _advance(self.path, budget)
        return new


class _WorstPairShuttle(_Intruder):
    def __init__(self, nav: Navigator, rng: np.random.Generator, ctx: TrackingContext) -> None:
        super().__init__(nav, rng)
        self.ends = _worst_pair_points(ctx)
        self.toward = 0
        self.wander = _RandomWaypoints(nav, rng)

    def start(self) -> FloatArray | None:
        return None if self.ends is None else self.ends[0]

    def _goal(self) -> FloatArray:
        assert self.ends is not None
        self.toward = 1 - self.toward
        return self.ends[self.toward]

    def step(self, x: FloatArray, guard: FloatArray, budget: float) -> FloatArray:
        if self.ends is None:
            return self.wander.step(x, guard, budget)
        return self._follow(x, budget, self._goal)


def worst_pair(ctx: TrackingContext) -> int | None:
    """Index into ``ctx.pairs`` of the pair with the largest L_ij / D_ij (SPEC.md 7)."""
    geodesic = ctx.env.geodesic
    best, best_ratio = None, -1.0
    for q, pair in enumerate(ctx.pairs):
        if not (pair.regions[0] and pair.regions[1]):
            continue  # a one-ended pair (v'_ij = 0): nothing to shuttle between
        regions = [[ctx.pockets[m] for m in ids] for ids in pair.regions]
        distance = geodesic.region_distance(regions[0], regions[1])
        ratio = math.inf if distance <= ctx.env.eps else pair.length / distance
        if ratio > best_ratio:
            best, best_ratio = q, ratio
    return best


def _worst_pair_points(ctx: TrackingContext) -> tuple[FloatArray, FloatArray] | None:
    """Points just inside R'_ij(p_i) and R'_ij(p_j) of the worst pair, nearly realising D_ij."""
    q = worst_pair(ctx)
    if q is None:
        return None
    env = ctx.env
    pair = ctx.pairs[q]
    samples = [_chord_samples(ctx, ids) for ids in pair.regions]
    wanted_j = list(pair.regions[1])
    d_to_j = [min(ctx.pocket_distances(a, wanted_j)[m] for m in wanted_j) for a in samples[0][0]]
    k = int(np.argmin(d_to_j))
    a, pocket_a = samples[0][0][k], samples[0][1][k]
    geodesic = env.geodesic
    d_b = [geodesic.point_distance(a, b) for b in samples[1][0]]
    k_b = int(np.argmin(d_b))
    b, pocket_b = samples[1][0][k_b], samples[1][1][k_b]
    return _nudge_inside(ctx, a, pocket_a), _nudge_inside(ctx, b, pocket_b)


def _chord_samples(ctx: TrackingContext, ids: Sequence[int]) -> tuple[FloatArray, list[int]]:
    points, owners = [], []
    for m in ids:
        chord = ctx.pockets[m].chord
        for t in np.linspace(0.0, 1.0, 17):
            points.append((1 - t) * chord[0] + t * chord[1])
            owners.append(m)
    return np.array(points), owners


def _nudge_inside(ctx: TrackingContext, point: FloatArray, pocket_id: int) -> FloatArray:
    """A point of P strictly inside the pocket near ``point`` (falls back to ``point``)."""
    env = ctx.env
    chord = ctx.pockets[pocket_id].chord
    d = chord[1] - chord[0]
    normal = np.array([-d[1], d[0]]) / max(float(np.hypot(*d)), env.eps)
    ring = ctx.pockets[pocket_id].ring
    from proute.geometry.predicates import points_in_polygon

    for scale in (1e-3, 1e-4, 1e-5):
        for sign in (1.0, -1.0):
            cand = point + sign * scale * env.diam * normal
            inside = points_in_polygon(cand[None, :], ring, np.roll(ring, -1, axis=0), 0.0)
            if inside[0] and env.contains_point(cand):
                return cand
    return point


def _make_intruder(
    strategy: str,
    nav: Navigator,
    rng: np.random.Generator,
    ctx: TrackingContext,
    script: Any,
    guard_speed: float | None = None,
    dt: float = 0.05,
) -> _Intruder:
    if strategy == "margin_race":
        speed = ctx.v_prime if guard_speed is None else float(guard_speed)
        return _MarginRace(nav, rng, ctx, speed, dt)
    if strategy == "random_waypoints":
        return _RandomWaypoints(nav, rng)
    if strategy == "greedy_escape":
        return _GreedyEscape(nav, rng)
    if strategy == "worst_pair_shuttle":
        return _WorstPairShuttle(nav, rng, ctx)
    if strategy == "scripted":
        if script is None:
            raise InvalidOption("strategy 'scripted' needs script=[[x, y], ...]")
        points = np.asarray(script, dtype=float).reshape(-1, 2)
        if len(points) == 0 or not np.isfinite(points).all():
            raise InvalidOption("script must be a non-empty list of finite [x, y] points")
        outside = np.nonzero(~nav.env.contains_points(points))[0]
        if outside.size:
            raise InvalidOption(
                f"script point {int(outside[0])} {points[outside[0]].tolist()} is not in P"
            )
        return _Scripted(nav, rng, points)
    raise InvalidOption(f"unknown intruder strategy {strategy!r}; choose from {list(STRATEGIES)}")


# ------------------------------------------------------------------------- results
@dataclass(frozen=True)
class SimulationResult:
    """Metrics of one simulation (SPEC.md section 10).

    Attributes
    ----------
    strategy, steps, dt
        The run's intruder strategy, number of steps and time step.
    guard_speed
        The cap v_g used (``math.inf`` when unbounded).
    v_prime
        The plan's v'.
    los_fraction
        Fraction of the steps (after each move) with line of sight.
    first_loss
        ``{"step", "guard", "intruder"}`` of the first step without LOS, or None.
    max_guard_speed
        Largest tree distance per time the guard used.
    off_route
        Steps where the guard was farther than tolerance from the route (must be 0).
    speed_cap_violations
        Steps where the guard moved more than v_g dt (must be 0).
    intruder_violations
        Steps where the intruder left P or moved more than v_I dt (must be 0).
    step_us
        (p50, p99) of the wall time of :func:`track_step` in microseconds.
    guard_path, intruder_path
        (steps + 1, 2) trajectories (start included).
    start_rule
        Which rule of Algorithm 3 placed the guard (:data:`proute.tracking.START_RULES`).
    """

    strategy: str
    steps: int
    dt: float
    guard_speed: float
    v_prime: float
    los_fraction: float
    first_loss: dict[str, Any] | None
    max_guard_speed: float
    off_route: int
    speed_cap_violations: int
    intruder_violations: int
    step_us: tuple[float, float]
    guard_path: FloatArray = field(repr=False)
    intruder_path: FloatArray = field(repr=False)
    start_rule: str | None = None

    def to_dict(self) -> dict[str, Any]:
        """The metrics as JSON (trajectories left out; infinities as null)."""
        return {
            "strategy": self.strategy,
            "steps": self.steps,
            "dt": self.dt,
            "guard_speed": None if math.isinf(self.guard_speed) else self.guard_speed,
            "v_prime": None if math.isinf(self.v_prime) else self.v_prime,
            "los_fraction": self.los_fraction,
            "first_loss": self.first_loss,
            "max_guard_speed": self.max_guard_speed,
            "off_route": self.off_route,
            "speed_cap_violations": self.speed_cap_violations,
            "intruder_violations": self.intruder_violations,
            "step_us": {"p50": self.step_us[0], "p99": self.step_us[1]},
            "start_rule": self.start_rule,
        }


def _route_distance(ctx: TrackingContext, point: FloatArray) -> float:
    route = ctx.route
    if len(route.edges) == 0:
        return float(np.hypot(*(route.vertices[0] - point)))
    p = route.vertices[route.edges[:, 0]]
    q = route.vertices[route.edges[:, 1]]
    d = q - p
    len2 = np.einsum("ij,ij->i", d, d)
    t = np.clip(np.einsum("ij,ij->i", point - p, d) / np.where(len2 > 0, len2, 1.0), 0.0, 1.0)
    return float(np.hypot(*(p + t[:, None] * d - point).T).min())


def _first_start(
    ctx: TrackingContext, intruder: _Intruder, rng: np.random.Generator, guard_speed: Any
) -> StepResult:
    preferred = intruder.start()
    if preferred is not None:
        try:
            return start_tracking(ctx, preferred, guard_speed=guard_speed)
        except NoFeasibleStart:
            if isinstance(intruder, _Scripted):
                raise
    last: ProuteError | None = None
    for _ in range(_START_TRIES):
        try:
            return start_tracking(ctx, random_point(ctx.env, rng), guard_speed=guard_speed)
        except NoFeasibleStart as exc:
            last = exc
    raise NoFeasibleStart(
        f"no feasible guard start in {_START_TRIES} random intruder starts; last: {last}",
        constraint="reachability",
    )


def simulate(
    plan_or_ctx: Any,
    intruder: str,
    *,
    guard_speed: float | None = None,
    dt: float = 0.05,
    steps: int = 2000,
    seed: int | np.random.Generator | None = None,
    script: Any = None,
    rule: str | None = None,
    guard: str = "paper",
    game_grid: Any = None,
) -> SimulationResult:
    """Run an intruder strategy against Algorithms 3 and 4 (SPEC.md section 10).

    Parameters
    ----------
    plan_or_ctx
        A :class:`~proute.pipeline.Plan`, a :class:`~proute.tracking.TrackingContext` or
        a plan document (dict).
    intruder
        One of :data:`STRATEGIES`.
    guard_speed
        v_g; None means v'.
    dt
        Time step (> 0).
    steps
        Number of steps (>= 1).
    seed
        Seed or Generator for the intruder (and its random start).
    script
        Points for ``"scripted"``: the start, then waypoints.
    rule
        Algorithm 4's selection rule (:func:`proute.tracking.track_step`); None = default.
    guard
        ``"paper"`` (Algorithms 3 and 4), ``"game"`` (:class:`proute.game.GamePolicy`
        of the discretised pursuit game's certified fixed point, built once; see
        :func:`_simulate_game`), ``"game_reactive"`` (the policy of the reactive game,
        the issue's "conservative" discretisation, which is not a bound) or
        ``"game_estimate"`` (the estimate's policy, not a bound either).
    game_grid
        For ``guard="game"``: a prebuilt :class:`proute.game.GameGrid` of this route
        (default ``build_grid(env, route, intruder_speed=v_I)``).

    Returns
    -------
    SimulationResult

    Raises
    ------
    InvalidOption
        Unknown strategy or bad numbers.
    NoFeasibleStart
        When Algorithm 3 finds no start (for a scripted start, or after many random ones).
    """
    ctx = _as_context(plan_or_ctx)
    if isinstance(ctx, GameContext) and not guard.startswith("game"):
        raise InvalidOption(
            "a plan of P with holes is tracked by the pursuit game's policy (guard='game'): "
            "Algorithms 3 and 4 are defined for simple polygons only (issue 19)",
            field="guard",
        )
    if isinstance(ctx, GameContext) and intruder == "worst_pair_shuttle":
        raise InvalidOption(
            "intruder 'worst_pair_shuttle' needs the paper's pair table, which a plan of P "
            "with holes has not",
            field="intruder",
        )
    if not (math.isfinite(dt) and dt > 0):
        raise InvalidOption(f"dt must be positive, got {dt}", field="dt")
    if int(steps) < 1:
        raise InvalidOption(f"steps must be >= 1, got {steps}", field="steps")
    if guard not in GUARDS:
        raise InvalidOption(f"unknown guard {guard!r}; choose from {list(GUARDS)}", field="guard")
    if guard in ("game", "game_reactive", "game_estimate"):
        game = "conservative" if guard == "game" else guard.removeprefix("game_")
        return _simulate_game(
            ctx, intruder, guard_speed, dt, int(steps), seed, script, game_grid, game
        )
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    nav = Navigator(ctx.env)
    agent = _make_intruder(intruder, nav, rng, ctx, script, guard_speed, dt)
    result = _first_start(ctx, agent, rng, guard_speed)
    start_rule = result.start_rule
    cap = ctx.v_prime if guard_speed is None else float(guard_speed)
    x = np.asarray(result.state["intruder"], dtype=float)
    tally = _Tally(ctx, dt, cap, int(steps), np.asarray(result.guard), x)
    state = result.state
    for k in range(int(steps)):
        x_new = agent.step(tally.x, tally.guard, tally.budget)
        t0 = time.perf_counter_ns()
        result = track_step(
            ctx, state, x_new, dt=dt, guard_speed=guard_speed, rule=rule or DEFAULT_RULE
        )
        step_us = (time.perf_counter_ns() - t0) / 1e3
        tally.record(k, x_new, np.asarray(result.guard), result.moved, result.visible, step_us)
        state = result.state
    return tally.result(intruder, start_rule)


def _simulate_game(
    ctx: TrackingContext,
    intruder: str,
    guard_speed: float | None,
    dt: float,
    steps: int,
    seed: int | np.random.Generator | None,
    script: Any,
    grid: Any,
    game: str = "conservative",
) -> SimulationResult:
    """:func:`simulate` with the pursuit game's guard (issue 8): same intruders, metrics.

    The policy (:class:`proute.game.GamePolicy`) is built once; the guard starts at the
    policy's safe sample for the intruder's start (instead of Algorithm 3) and follows
    :meth:`~proute.game.GamePolicy.advance` every step. ``guard_speed`` None means v'.
    Raises NoFeasibleStart when no tried intruder start has a safe guard sample.
    """
    from proute.errors import InvalidState
    from proute.game import GamePolicy, build_grid

    cap = ctx.v_prime if guard_speed is None else float(guard_speed)
    if not (math.isfinite(cap) and cap >= 0):
        raise InvalidOption(
            f"guard 'game' needs a finite guard_speed >= 0, got {cap}", field="guard_speed"
        )
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    nav = HoledNavigator(ctx.env) if isinstance(ctx, GameContext) else Navigator(ctx.env)
    agent = _make_intruder(intruder, nav, rng, ctx, script, guard_speed, dt)
    if grid is None:
        grid = build_grid(ctx.env, ctx.route, intruder_speed=ctx.intruder_speed)
    policy = GamePolicy(grid, cap, dt=dt, game=game)
    starts = [agent.start()] + [None] * _START_TRIES
    state, x, last = None, None, None
    for k, preferred in enumerate(starts):
        if preferred is None and k == 0:
            continue
        x = preferred if preferred is not None else random_point(ctx.env, rng)
        try:
            state = policy.initial_state(x)
            break
        except InvalidState as exc:
            last = exc
            if isinstance(agent, _Scripted):
                raise NoFeasibleStart(str(exc), constraint="game_safe_set") from exc
    if state is None or x is None:
        raise NoFeasibleStart(
            f"no intruder start with a safe game-policy guard sample in {_START_TRIES} "
            f"tries; last: {last}",
            constraint="game_safe_set",
        )
    tally = _Tally(ctx, dt, cap, steps, policy.position(state), np.asarray(x, dtype=float))
    for k in range(steps):
        x_new = agent.step(tally.x, tally.guard, tally.budget)
        before = float(state["travelled"])
        t0 = time.perf_counter_ns()
        state, move = policy.advance(state, x_new)
        step_us = (time.perf_counter_ns() - t0) / 1e3
        new_guard = policy.position(state)
        moved = float(state["travelled"]) - (move.carried if move is not None else before)
        tally.record(k, x_new, new_guard, moved, ctx.sees(new_guard, x_new), step_us)
    return tally.result(intruder, "game")


@dataclass
class _Tally:
    """The per-step checks and metrics both guards' simulation loops share."""

    ctx: TrackingContext
    dt: float
    cap: float
    steps: int
    guard: FloatArray
    x: FloatArray
    visible_steps: int = 0
    max_speed: float = 0.0
    off_route: int = 0
    cap_violations: int = 0
    intruder_violations: int = 0
    first_loss: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        self.budget = self.ctx.intruder_speed * self.dt
        self.tol = 1e3 * self.ctx.env.eps
        self.times = np.zeros(self.steps)
        self.guards, self.intruders = [self.guard], [self.x]

    def record(
        self,
        k: int,
        x_new: FloatArray,
        new_guard: FloatArray,
        moved: float,
        visible: bool,
        step_us: float,
    ) -> None:
        """Step k: the intruder's move to ``x_new``, the guard's to ``new_guard``
        (``moved`` along the route), LOS after both, the guard step's wall time."""
        if (
            not self.ctx.env.contains_point(x_new)
            or float(np.hypot(*(x_new - self.x))) > self.budget + self.tol
        ):
            self.intruder_violations += 1
        self.times[k] = step_us
        self.max_speed = max(self.max_speed, moved / self.dt)
        euclid = float(np.hypot(*(new_guard - self.guard)))
        limit = self.cap * self.dt * (1 + 1e-9) + self.tol
        if math.isfinite(self.cap) and max(moved, euclid) > limit:
            self.cap_violations += 1
        if _route_distance(self.ctx, new_guard) > self.tol:
            self.off_route += 1
        if visible:
            self.visible_steps += 1
        elif self.first_loss is None:
            self.first_loss = {
                "step": k + 1,
                "guard": new_guard.tolist(),
                "intruder": x_new.tolist(),
            }
        self.x, self.guard = x_new, new_guard
        self.guards.append(new_guard)
        self.intruders.append(x_new)

    def result(self, strategy: str, start_rule: str | None) -> SimulationResult:
        """The run's :class:`SimulationResult`."""
        return SimulationResult(
            strategy=strategy,
            steps=self.steps,
            dt=float(self.dt),
            guard_speed=self.cap,
            v_prime=self.ctx.v_prime,
            los_fraction=self.visible_steps / self.steps,
            first_loss=self.first_loss,
            max_guard_speed=self.max_speed,
            off_route=self.off_route,
            speed_cap_violations=self.cap_violations,
            intruder_violations=self.intruder_violations,
            step_us=(float(np.percentile(self.times, 50)), float(np.percentile(self.times, 99))),
            guard_path=np.array(self.guards),
            intruder_path=np.array(self.intruders),
            start_rule=start_rule,
        )


def _as_context(plan_or_ctx: Any) -> Any:
    """A TrackingContext, or a :class:`GameContext` for a plan document with holes."""
    if isinstance(plan_or_ctx, (TrackingContext, GameContext)):
        return plan_or_ctx
    if isinstance(plan_or_ctx, dict):
        if plan_or_ctx.get("holes"):
            return GameContext.from_document(plan_or_ctx)
        return TrackingContext.from_document(plan_or_ctx)
    return TrackingContext.from_plan(plan_or_ctx)
