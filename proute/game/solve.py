"""The discretised pursuit game: safe sets, minimum guard speeds (issue 8; SPEC.md 7, 10).

Both games run on one :class:`~proute.game.grid.GameGrid` (same cells, samples, tau); a
state is (guard sample g, intruder cell c), a safe set is a (G, C) boolean array, and a
guard speed v_g allows moves to samples within tree distance ``r = v_g tau``.

Estimate (intruder moves first, visibility to cell centres)
    ``S_0(g, c)``: g sees c's centre. ``S(g, c)`` survives while for every intruder move
    ``c' in N_E(c)`` some guard move ``g'`` (``d_tree(g, g') <= r``) has ``S(g', c')``.
    The guard reacts to the observed move and is checked only at step ends, at centres:
    an approximation of the continuous game, neither an upper nor a lower bound.
Conservative (guard moves first, whole cells, whole moves)
    ``S_0(g, c)``: g sees every cell of ``N_C(c)``. ``S(g, c)`` survives while some guard
    move ``g'`` (``d_tree(g, g') <= r``) has every sample of the tree path g -> g' seeing
    every cell of ``N_C(c)``, and ``S(g', c')`` for every ``c' in N_C(c)``.
    This is an **upper bound** on the minimum speed of the continuous game on this route
    (up to ``eps``), when the guard may choose its start after seeing the intruder's
    (as Algorithm 3 does): if every cell c has a safe g, the guard wins at speed v_g by
    moving, during each step [k tau, (k+1) tau], along the path to the witness g' at
    constant speed. Meanwhile the intruder (speed <= v_I) stays within geodesic distance
    R_I of its position at k tau, hence in a cell of ``N_C(c_k)``; the guard is between
    two samples of one straight edge that both see that cell whole, so it sees the
    intruder (the triangle argument of :mod:`proute.game.grid`); at (k+1) tau the state
    (g', c_{k+1}) is safe again. The grid only restricts the guard, never the intruder.
    Its price: the guard must see a neighbourhood of radius about R_I + h of the intruder
    and does not know where in its cell the intruder is, which makes the game's intruder
    up to (1 + sqrt(2) / m) times faster; the gap closes as h -> 0 with m -> infinity
    (:func:`game_convergence` doubles m every two halvings of h).

Every conservative-safe state is estimate-safe (same witness g', ``N_E`` within ``N_C``,
seeing a cell whole includes its centre), so v_conservative >= v_estimate; the solver
bisects the conservative speed above the estimate's bracket and keeps the inequality.

Fixed points are computed by Kleene iteration from ``S_0`` (bounded by G * C rounds, as
each round removes a state or stops) with dense float32 products for "some sample within
r" and sparse products for "every cell of N(c)". Speeds are searched over the sorted
distinct sample-to-sample tree distances (the only values where the answer can change),
so each bisection is exact on the grid up to ``tolerance``, warm-started from the safe set
of the slowest feasible speed found so far (a superset of every slower speed's safe set).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from proute.errors import InvalidOption
from proute.geometry import Environment
from proute.route import Route

from .grid import GameGrid, build_grid

__all__ = [
    "GameResult",
    "SafeSet",
    "attach_game",
    "game_convergence",
    "game_speed",
    "safe_set",
]

BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]
Game = Literal["estimate", "conservative"]


class _Timeout(Exception):
    """The time limit ran out (internal; turned into a result status)."""


@dataclass(frozen=True, eq=False)
class SafeSet:
    """A fixed point of one game at one guard reach (issue 8).

    Attributes
    ----------
    game
        ``"estimate"`` or ``"conservative"``.
    radius
        r = v_g tau, the guard's reach per step along the tree.
    safe
        (G, C) boolean greatest fixed point.
    feasible
        Every cell has a safe sample (the guard wins from every intruder start).
    iterations
        Kleene rounds used.
    """

    game: Game
    radius: float
    safe: BoolArray
    feasible: bool
    iterations: int


@dataclass(frozen=True, eq=False)
class _Components:
    """Components of the sample forest induced by sees_reach[:, c], for every c."""

    label: NDArray[np.int32]  # (G, C) global component id, -1 outside sees_reach
    count: int


def _components(grid: GameGrid) -> _Components:
    mask = grid.sees_reach
    n_g, n_c = mask.shape
    parent = np.arange(n_g)
    if grid.n_samples > 1:
        index = grid.sample_tree
        parent = np.where(index.parent >= 0, index.parent, np.arange(n_g))
    up = np.where(mask & mask[parent], parent[:, None], np.arange(n_g)[:, None]).astype(np.int64)
    for _ in range(max(1, math.ceil(math.log2(max(n_g, 2)))) + 1):
        up = np.take_along_axis(up, up, axis=0)
    keys = up * n_c + np.arange(n_c)[None, :]
    label = np.full((n_g, n_c), -1, dtype=np.int32)
    uniq, inverse = np.unique(keys[mask], return_inverse=True)
    label[mask] = inverse.ravel().astype(np.int32)
    return _Components(label, len(uniq))


def _check_time(deadline: float) -> None:
    if time.perf_counter() > deadline:
        raise _Timeout


def _fixed_point(
    grid: GameGrid,
    game: Game,
    radius: float,
    start: BoolArray,
    comps: _Components | None,
    deadline: float,
    stop_when_infeasible: bool = True,
) -> SafeSet:
    """Greatest fixed point below ``start`` (which must contain it) at reach ``radius``."""
    reach = (grid.distances <= radius * (1 + 1e-12) + grid.env.eps).astype(np.float32)
    s = start.copy()
    n_g, n_c = s.shape
    rounds = 0
    for rounds in range(1, n_g * n_c + 2):
        _check_time(deadline)
        if game == "estimate":
            some = (reach @ s.astype(np.float32)) > 0.5  # (G, C): a safe g' for cell c'
            bad = grid.reach_estimate @ (~some).T.astype(np.float32)  # (C, G)
            new = s & (bad.T < 0.5)
        else:
            assert comps is not None
            bad = grid.reach_conservative @ (~s).T.astype(np.float32)
            good = (bad.T < 0.5) & grid.sees_reach  # every next cell safe from g'
            label = comps.label
            gi, ci = np.nonzero(good)
            expanded = np.zeros((n_g, comps.count), dtype=np.float32)
            expanded[gi, label[gi, ci]] = 1.0
            hit = reach @ expanded  # (G, Q)
            rows = np.broadcast_to(np.arange(n_g)[:, None], label.shape)
            some = np.where(label >= 0, hit[rows, np.maximum(label, 0)] > 0.5, False)
            new = s & some
        feasible = bool(new.any(axis=0).all())
        if np.array_equal(new, s):
            return SafeSet(game, radius, new, feasible, rounds)
        s = new
        if stop_when_infeasible and not feasible:
            return SafeSet(game, radius, s, False, rounds)
    return SafeSet(game, radius, s, bool(s.any(axis=0).all()), rounds)


def _initial(grid: GameGrid, game: Game) -> BoolArray:
    return grid.sees_centre.copy() if game == "estimate" else grid.sees_reach.copy()


def safe_set(grid: GameGrid, game: Game, guard_speed: float) -> SafeSet:
    """The safe set of one game at guard speed ``guard_speed`` (the full fixed point).

    Parameters
    ----------
    grid
        The discretisation.
    game
        ``"estimate"`` or ``"conservative"`` (module docstring).
    guard_speed
        v_g >= 0 (``math.inf``: the guard reaches every sample in one step).

    Returns
    -------
    SafeSet
    """
    if game not in ("estimate", "conservative"):
        raise InvalidOption(f"unknown game {game!r}", field="game")
    if not guard_speed >= 0:
        raise InvalidOption(f"guard_speed must be >= 0, got {guard_speed}", field="guard_speed")
    radius = min(guard_speed * grid.tau, float(grid.distances.max()) + 1.0)
    comps = _components(grid) if game == "conservative" else None
    return _fixed_point(
        grid, game, radius, _initial(grid, game), comps, math.inf, stop_when_infeasible=False
    )


def _radii(grid: GameGrid) -> NDArray[np.float64]:
    d = grid.distances[np.triu_indices(grid.n_samples, 1)]
    tol = max(grid.env.eps, 1e-12 * grid.resolution)
    return np.unique(np.r_[0.0, np.round(d / tol) * tol])


@dataclass
class _Search:
    lo: int  # index of the largest radius known infeasible (-1: none)
    hi: int  # index of the smallest radius known feasible (len: none)
    best: SafeSet | None
    rounds: int = 0


def _bisect(
    grid: GameGrid,
    game: Game,
    radii: NDArray[np.float64],
    lo: int,
    tolerance: float,
    deadline: float,
    max_tests: int,
) -> _Search:
    comps = _components(grid) if game == "conservative" else None
    search = _Search(lo, len(radii), None)
    start = _initial(grid, game)

    def test(k: int) -> bool:
        base = search.best.safe if search.best is not None else start
        result = _fixed_point(grid, game, float(radii[k]), base, comps, deadline)
        search.rounds += result.iterations
        if result.feasible:
            search.hi, search.best = k, result
        else:
            search.lo = k
        return result.feasible

    tests = 0
    if lo < 0 and test(0):
        return search
    tests += 1
    if not test(len(radii) - 1):
        search.hi = len(radii)
        return search
    tests += 1
    while search.hi - search.lo > 1 and tests < max_tests:
        r_lo, r_hi = radii[max(search.lo, 0)], radii[search.hi]
        if r_hi - r_lo <= tolerance * r_hi:
            break
        test((search.lo + search.hi) // 2)
        tests += 1
    return search


@dataclass(frozen=True)
class GameResult:
    """Minimum guard speeds of a route from the discretised game (issue 8; API.md).

    Attributes
    ----------
    v_estimate
        Estimated minimum guard speed (approximation; ``math.inf`` when even a guard that
        jumps anywhere loses, e.g. some cell's centre is seen by no sample).
    v_conservative
        Certified guard speed: an upper bound of the minimum speed (module docstring).
    resolution
        h.
    seconds
        Wall-clock time (grid and both searches).
    status
        ``"ok"``, or ``"time_limit"`` / ``"test_limit"`` when a search stopped early (then
        the speeds are the smallest feasible ones found, still valid for the conservative).
    estimate_bracket, conservative_bracket
        (infeasible, feasible) speeds bracketing each threshold.
    n_cells, n_samples, tau, guard_step, intruder_reach, intruder_speed
        The discretisation (:class:`~proute.game.grid.GameGrid`).
    rounds
        Kleene rounds over both searches.
    """

    v_estimate: float
    v_conservative: float
    resolution: float
    seconds: float
    status: str
    estimate_bracket: tuple[float, float]
    conservative_bracket: tuple[float, float]
    n_cells: int
    n_samples: int
    tau: float
    guard_step: float
    intruder_reach: float
    intruder_speed: float
    rounds: int

    def to_dict(self) -> dict[str, Any]:
        """``speeds.game`` of the plan document (API.md): unbounded speeds are null."""
        return {
            "v_estimate": _json_speed(self.v_estimate),
            "v_conservative": _json_speed(self.v_conservative),
            "resolution": self.resolution,
            "seconds": self.seconds,
        }


def _json_speed(v: float) -> float | None:
    return None if math.isinf(v) else float(v)


def _speed(radii: NDArray[np.float64], k: int, tau: float) -> float:
    return math.inf if k >= len(radii) else float(radii[k]) / tau


def game_speed(
    env: Environment,
    route: Route,
    *,
    intruder_speed: float = 1.0,
    resolution: float | None = None,
    intruder_reach: float = 2.0,
    guard_step: float | None = None,
    conservative: bool = True,
    tolerance: float = 0.01,
    time_limit_s: float = 60.0,
    max_tests: int = 64,
    grid: GameGrid | None = None,
) -> GameResult:
    """Minimum guard speed of a route by the discretised pursuit game (issue 8).

    Parameters
    ----------
    env
        The environment P.
    route
        The guard's route.
    intruder_speed
        v_I > 0.
    resolution
        h, the grid side (default ``diam / 40``).
    intruder_reach
        m: ``tau = m h / v_I`` (default 2; see :mod:`proute.game.grid`).
    guard_step
        delta, the guard sample spacing (default ``h / 8``).
    conservative
        Also compute the certified speed (when False, ``v_conservative`` is NaN).
    tolerance
        Relative width at which a bisection stops (the grid's own quantum, about
        ``v_I delta / (m h)``, is usually coarser).
    time_limit_s
        Wall-clock budget of both searches (the grid is built first).
    max_tests
        Cap on fixed points per search.
    grid
        A prebuilt discretisation (then the discretisation arguments are ignored).

    Returns
    -------
    GameResult
        ``v_estimate <= v_conservative``; both ``math.inf`` when no guard speed suffices.

    Raises
    ------
    InvalidOption
        For out-of-range numbers.
    """
    start = time.perf_counter()
    if not (math.isfinite(tolerance) and tolerance >= 0):
        raise InvalidOption(f"tolerance must be >= 0, got {tolerance}", field="tolerance")
    if not (time_limit_s > 0):
        raise InvalidOption(f"time_limit_s must be > 0, got {time_limit_s}", field="time_limit_s")
    if grid is None:
        grid = build_grid(
            env,
            route,
            resolution=resolution,
            intruder_speed=intruder_speed,
            intruder_reach=intruder_reach,
            guard_step=guard_step,
        )
    deadline = time.perf_counter() + time_limit_s
    radii = _radii(grid)
    status = "ok"
    rounds = 0
    est = _Search(-1, len(radii), None)
    cons = _Search(-1, len(radii), None)
    try:
        est = _bisect(grid, "estimate", radii, -1, tolerance, deadline, max_tests)
        rounds += est.rounds
        if conservative:
            cons = _bisect(grid, "conservative", radii, est.lo, tolerance, deadline, max_tests)
            rounds += cons.rounds
    except _Timeout:
        status = "time_limit"
    tau = grid.tau
    v_est = _speed(radii, est.hi, tau)
    v_cons = _speed(radii, cons.hi, tau) if conservative else math.nan
    if conservative and v_cons < v_est:  # a feasible conservative speed is feasible here too
        v_est = v_cons
    searches = (est, cons) if conservative else (est,)
    if status == "ok" and any(_open(radii, s, tolerance) for s in searches):
        status = "test_limit"
    return GameResult(
        v_estimate=v_est,
        v_conservative=v_cons,
        resolution=grid.resolution,
        seconds=time.perf_counter() - start + (grid.seconds if grid is not None else 0.0),
        status=status,
        estimate_bracket=(_bracket_lo(radii, est.lo, tau), v_est),
        conservative_bracket=(_bracket_lo(radii, cons.lo, tau), v_cons),
        n_cells=grid.n_cells,
        n_samples=grid.n_samples,
        tau=tau,
        guard_step=grid.guard_step,
        intruder_reach=grid.intruder_reach,
        intruder_speed=grid.intruder_speed,
        rounds=rounds,
    )


def _open(radii: NDArray[np.float64], search: _Search, tolerance: float) -> bool:
    """Whether a finished search still has a bracket wider than the tolerance."""
    if search.hi >= len(radii) or search.hi - search.lo <= 1:
        return False
    r_hi = radii[search.hi]
    return bool(r_hi - radii[max(search.lo, 0)] > tolerance * r_hi)


def _bracket_lo(radii: NDArray[np.float64], k: int, tau: float) -> float:
    return math.nan if k < 0 else float(radii[k]) / tau


def game_convergence(
    env: Environment,
    route: Route,
    *,
    resolution: float | None = None,
    levels: int = 3,
    intruder_reach: float = 2.0,
    **options: Any,
) -> tuple[GameResult, ...]:
    """:func:`game_speed` at h, h/2, h/4, ... (``levels`` values) to show convergence.

    The intruder's reach grows as ``m_k = m sqrt(2)^k`` cells while h halves, so that both
    ``R_I = m_k h_k`` (the conservative game's lag) and ``1 / m_k`` (its cell uncertainty)
    shrink (module docstring); the guard step stays ``h_k / 8`` unless given.

    Parameters
    ----------
    env, route
        As :func:`game_speed`.
    resolution
        The coarsest h (default ``diam / 40``).
    levels
        Number of halvings plus one (>= 1).
    intruder_reach
        m at the coarsest level.
    **options
        Passed to :func:`game_speed`.

    Returns
    -------
    One :class:`GameResult` per level, coarsest first.
    """
    if int(levels) < 1:
        raise InvalidOption(f"levels must be >= 1, got {levels}", field="levels")
    h = env.diam / 40.0 if resolution is None else float(resolution)
    return tuple(
        game_speed(
            env,
            route,
            resolution=h / 2**k,
            intruder_reach=intruder_reach * math.sqrt(2) ** k,
            **options,
        )
        for k in range(int(levels))
    )


def attach_game(plan: Any, *, resolution: float | None = None, **options: Any) -> Any:
    """A copy of ``plan`` whose ``extras["game"]`` is :meth:`GameResult.to_dict`.

    :meth:`proute.pipeline.Plan.to_dict` reports it as ``speeds.game`` (API.md).

    Parameters
    ----------
    plan
        A :class:`proute.pipeline.Plan`.
    resolution
        h (default ``diam / 40``).
    **options
        Passed to :func:`game_speed`.

    Returns
    -------
    Plan
    """
    result = game_speed(
        plan.env,
        plan.route,
        intruder_speed=plan.intruder_speed,
        resolution=resolution,
        **options,
    )
    extras: Mapping[str, Any] = {**plan.extras, "game": result.to_dict()}
    return replace(plan, extras=extras)
