"""The discretised pursuit game: safe sets, minimum guard speeds (issue 8; SPEC.md 7, 10).

Both games run on one :class:`~proute.game.grid.GameGrid` (same cells, samples, tau); a
state is (guard sample g, intruder cell c), a safe set is a (G, C) boolean array, and a
guard speed v_g allows moves to samples within tree distance ``r = v_g tau``.

Estimate (intruder moves first, visibility to cell centres)
    ``S_0(g, c)``: g sees c's centre. ``S(g, c)`` survives while for every intruder move
    ``c' in N_E(c)`` some guard move ``g'`` (``d_tree(g, g') <= r``) has ``S(g', c')``.
    The guard reacts to the observed move and is checked only at step ends, at centres:
    an approximation of the continuous game, neither an upper nor a lower bound.
Reactive (intruder moves first, whole cells: the issue's "conservative", as far as finite)
    ``S_0(g, c)``: g sees c whole. ``S(g, c)`` survives while for every intruder move
    ``c' in N_C(c)`` (every cell within reach ``m h`` of c, one tau) some guard move
    ``g'`` (``d_tree(g, g') <= r``) has ``S(g', c')``. Every reactive-safe state is
    estimate-safe (a whole cell includes its centre, ``N_E`` is within ``N_C``), so
    ``v_reactive >= v_estimate``. The issue also asks for "guard visibility along its
    whole move": that is left out, because it makes the game infinite on every
    non-trivial shared polygon (measured, bench/game.py): the move starts at g, so g
    would have to see every cell the intruder may reach whole, the conservative game's
    requirement without its guarantee. Not a bound either (the guard answers a move it
    sees at the step's end, and nothing is checked during its move); its policy,
    deciding at every simulator step, is judged by the simulator (bench/game.py,
    table 2, and below).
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

Step lengths chosen by the guard (``grid.reach_levels``, default one level)
    With levels f_1 > f_2 > ..., a state (g, c) also survives when, for some level f,
    the conditions above hold for a step of duration ``f m s_c / v_I`` (s_c the side of
    c's square), with ``N_C`` at reach ``f m s_c`` and the guard's reach ``v_g`` times
    that duration. The argument above is per step, so it holds for any durations
    bounded below: the bound stays valid. Short steps shrink the neighbourhood the guard
    must see whole (near reflex vertices, and in pockets seen from a single route point,
    it is only seen from one sample at the full step, and no hand-over exists), at the
    price of a larger cell uncertainty (the intruder crosses a cell in one short step).
    With a mesh graded toward reflex vertices (``build_grid(grade_reflex=...)``) this
    makes the bound finite where the uniform one is not (bench/game.py).

Which value is a bound
    Only ``v_conservative`` is: a guard at that speed provably keeps LOS at all times
    (from a start in the safe set, up to ``eps``). The estimate and the reactive game
    are neither upper nor lower bounds: they check the intruder only at step ends,
    while in continuous time the guard has to react before the step ends (at
    k tau + epsilon the intruder can already be in a cell adjacent to c that g does not
    see). Cell splitting alone cannot repair the uniform bound: on the shared polygons
    every cell is seen whole by some sample after splitting; what fails is seeing the
    step's whole neighbourhood.
    With one level, one sub-step and no grading, every conservative-safe state is
    reactive-safe (one witness g' for every c', seeing all of ``N_C(c)``), so
    v_conservative >= v_reactive >= v_estimate; with several levels that need not hold,
    and the reported estimate is capped at v_conservative (the true minimum speed is at
    most the bound).
    What the simulator shows (bench/game.py, table 2; 21 shared polygons up to 44
    vertices, 3 intruders, 2000 steps, at 1.1 x each game's speed): the certified
    policy kept LOS in all 63 runs (45 with a moving guard); the reactive policy lost
    the intruder in 51 of 108 (LOS down to 0.63), the estimate's in 58 of 108 (down to
    0.005: an intruder hiding behind a reflex vertex in a cell whose centre stays in
    sight). Neither cheap speed is one a guard can be bought for.

Fixed points are computed by Kleene iteration from ``S_0`` (bounded by G * C rounds, as
each round removes a state or stops) with dense float32 products for "some sample within
r" and sparse products for "every cell of N(c)". Speeds are searched over the sorted
distinct sample-to-sample tree distances over each step duration (the only values where
the answer can change),
so each bisection is exact on the grid up to ``tolerance``, warm-started from the safe set
of the slowest feasible speed found so far (a superset of every slower speed's safe set).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray
from scipy import sparse

from proute.errors import InvalidOption
from proute.route import Route

from .grid import GameEnvironment, GameGrid, build_grid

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
Game = Literal["estimate", "reactive", "conservative"]


class _Timeout(Exception):
    """The time limit ran out (internal; turned into a result status)."""


@dataclass(frozen=True, eq=False)
class SafeSet:
    """A fixed point of one game at one guard reach (issue 8).

    Attributes
    ----------
    game
        ``"estimate"``, ``"reactive"`` or ``"conservative"``.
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
    cell: IntArray  # (count,) the cell of each component


def _components(grid: GameGrid, mask: BoolArray, tree: int = 0) -> _Components:
    """Components of ``mask`` (G, C) along spanning tree ``tree`` of the sample graph."""
    n_g, n_c = mask.shape
    parent = np.arange(n_g)
    if grid.n_samples > 1:
        index = grid.trees[tree][0]
        parent = np.where(index.parent >= 0, index.parent, np.arange(n_g))
    up = np.where(mask & mask[parent], parent[:, None], np.arange(n_g)[:, None]).astype(np.int64)
    for _ in range(max(1, math.ceil(math.log2(max(n_g, 2)))) + 1):
        up = np.take_along_axis(up, up, axis=0)
    keys = up * n_c + np.arange(n_c)[None, :]
    label = np.full((n_g, n_c), -1, dtype=np.int32)
    uniq, inverse = np.unique(keys[mask], return_inverse=True)
    label[mask] = inverse.ravel().astype(np.int32)
    return _Components(label, len(uniq), (uniq % max(n_c, 1)).astype(np.int64))


def _reach_matrix(grid: GameGrid, radius: float, tree: int | None = None) -> Any:
    """(G, G) float32: sample g' within distance ``radius`` of g.

    The distance along the sample graph (``tree`` None; the sample tree's for a tree
    route), or along spanning tree ``tree`` (the conservative game's moves, issue 19).
    Sparse (CSR) when under a tenth of the pairs are within reach (short sub-steps), as
    the products with it then cost nnz * Q instead of G^2 * Q.
    """
    dist = grid.distances if tree is None else grid.trees[tree][1]
    near = dist <= radius * (1 + 1e-12) + grid.env.eps
    if near.mean() < 0.1:
        return sparse.csr_array(near.astype(np.float32))
    return near.astype(np.float32)


def _check_time(deadline: float) -> None:
    if time.perf_counter() > deadline:
        raise _Timeout


#: Components per level, sub-step and spanning tree (``[lv][j][t]``; one tree for a
#: tree route).
_Comps = tuple[tuple[tuple[_Components, ...], ...], ...]
#: Per level, sub-step and spanning tree: the components of ``sub_sees[l, j]`` and, per
#: step duration index k in use, the components whose cell has that duration at level l.
_Plan = list[list[list[tuple[_Components, list[tuple[int, IntArray]]]]]]
#: Per step duration index k, the reach matrix of each spanning tree.
_Reaches = Mapping[int, tuple[Any, ...]]


def _plans(grid: GameGrid, comps: _Comps, radii: Any) -> _Plan:
    usable = [k for k in range(len(radii)) if radii[k] == radii[k]]
    out: _Plan = []
    for lv, row in enumerate(comps):
        subs = []
        for per_tree in row:
            trees = []
            for comp in per_tree:
                comp_step = grid.cell_step[lv][comp.cell]
                groups = [(k, np.nonzero(comp_step == k)[0]) for k in usable]
                trees.append((comp, [(k, cols) for k, cols in groups if cols.size]))
            subs.append(trees)
        out.append(subs)
    return out


def _tree_reaches(grid: GameGrid, radii: Any) -> _Reaches:
    """The conservative game's sub-step reach along every spanning tree, per duration."""
    return {
        k: tuple(
            _reach_matrix(grid, float(radii[k]) / grid.substeps, tree=t)
            for t in range(grid.n_trees)
        )
        for k in range(len(radii))
        if radii[k] == radii[k]
    }


def _move_any(
    trees: list[tuple[_Components, list[tuple[int, IntArray]]]],
    reaches: _Reaches,
    good: BoolArray,
) -> BoolArray:
    """:func:`_move` along any spanning tree (each tree's moves are real route paths)."""
    out: BoolArray | None = None
    for t, (comp, groups) in enumerate(trees):
        hit = _move(comp, groups, {k: r[t] for k, r in reaches.items()}, good)
        out = hit if out is None else out | hit
    assert out is not None
    return out


def _move(
    comp: _Components,
    groups: list[tuple[int, IntArray]],
    reaches: Mapping[int, Any],
    good: BoolArray,
) -> BoolArray:
    """(G, C): some g' with ``good[g', c]`` within one sub-step of g along a path of
    samples that all lie in c's component of the sub-step's mask (so all see its
    neighbourhood whole); False outside the mask."""
    n_g, n_c = good.shape
    label = comp.label
    gi, ci = np.nonzero(good & (label >= 0))
    # (G, Q) indicator of the good samples of each component, sparse: a component holds
    # a few samples, and only components holding one can be reached (the products are
    # sums of ones, exact in float32, so this gives the dense product's booleans)
    expanded = sparse.csc_array(
        (np.ones(len(gi), dtype=np.float32), (gi, label[gi, ci])), shape=(n_g, comp.count)
    )
    hit = np.zeros((n_g, comp.count), dtype=bool)
    for k, cols in groups:
        sub = expanded[:, cols]
        used = np.diff(sub.indptr) > 0
        if not used.any():
            continue
        prod = reaches[k] @ sub[:, used]  # (G, Q_k used)
        dense = prod.toarray() if sparse.issparse(prod) else np.asarray(prod)
        hit[:, cols[used]] = dense > 0.5
    rows = np.broadcast_to(np.arange(n_g)[:, None], (n_g, n_c))
    return np.where(label >= 0, hit[rows, np.maximum(label, 0)], False)


def _stages(
    grid: GameGrid, safe: BoolArray, plans: _Plan, reaches: _Reaches
) -> list[list[BoolArray]]:
    """Per level, ``W_0 .. W_K`` (G, C) of the conservative game at safe set ``safe``.

    ``W_K[g, c]``: a guard at g at the end of a step begun with the intruder in c sees
    the step's whole neighbourhood and every next state ``(g, c')`` is safe;
    ``W_{j-1}``: one sub-step (reach r / K, every sample of the path seeing the
    sub-step's neighbourhood whole) leads to ``W_j``. ``W_0`` is the survival condition.
    """
    unsafe = (~safe).T.astype(np.float32)
    out = []
    for lv, subs in enumerate(plans):
        if not any(groups for trees in subs for _, groups in trees):
            out.append([np.zeros_like(safe)] * (grid.substeps + 1))
            continue
        w = ((grid.level_reach[lv] @ unsafe).T < 0.5) & grid.sub_sees[lv, -1]
        chain = [w]
        for trees in reversed(subs):
            w = _move_any(trees, reaches, w)
            chain.append(w)
        out.append(chain[::-1])
    return out


def _fixed_point(
    grid: GameGrid,
    game: Game,
    radii: Any,
    start: BoolArray,
    comps: _Comps | None,
    deadline: float,
    stop_when_infeasible: bool = True,
) -> SafeSet:
    """Greatest fixed point below ``start`` (which must contain it).

    ``radii``: the guard's reach per step, one value for the estimate, one per entry of
    ``grid.step_fractions`` for the conservative game (NaN: that step is not allowed);
    a sub-step reaches ``radii / grid.substeps``.
    """
    r = np.atleast_1d(np.asarray(radii, dtype=float))
    s = start.copy()
    n_g, n_c = s.shape
    rounds = 0
    if game == "estimate":
        reach = _reach_matrix(grid, float(r[0]))
    elif game == "reactive":
        reach = _reach_matrix(grid, float(r[0]))
    else:
        assert comps is not None
        reaches = _tree_reaches(grid, r)
        plans = _plans(grid, comps, r)
    for rounds in range(1, n_g * n_c + 2):
        _check_time(deadline)
        if game in ("estimate", "reactive"):
            some = (reach @ s.astype(np.float32)) > 0.5  # (G, C): a safe g' for cell c'
            moves = grid.reach_estimate if game == "estimate" else grid.reach_tau
            bad = moves @ (~some).T.astype(np.float32)  # (C, G)
            new = s & (bad.T < 0.5)
        else:
            some = np.zeros_like(s)
            for chain in _stages(grid, s, plans, reaches):
                some |= chain[0]
            new = s & some
        feasible = bool(new.any(axis=0).all())
        if np.array_equal(new, s):
            return SafeSet(game, float(r[0]), new, feasible, rounds)
        s = new
        if stop_when_infeasible and not feasible:
            return SafeSet(game, float(r[0]), s, False, rounds)
    return SafeSet(game, float(r[0]), s, bool(s.any(axis=0).all()), rounds)


def _game_components(grid: GameGrid, game: Game) -> _Comps | None:
    """The sample-forest components a game's path moves need (None for the estimate)."""
    if game in ("estimate", "reactive"):
        return None
    return _all_components(grid)


def _all_components(grid: GameGrid) -> _Comps:
    """Components of every level's and sub-step's mask (``grid.sub_sees``), per tree."""
    return tuple(
        tuple(
            tuple(_components(grid, grid.sub_sees[lv, j], t) for t in range(grid.n_trees))
            for j in range(grid.substeps)
        )
        for lv in range(len(grid.reach_levels))
    )


def _level_radii(grid: GameGrid, game: Game, guard_speed: float) -> NDArray[np.float64]:
    """The guard's reach per step at ``guard_speed``: v_g tau, or v_g times each duration."""
    # beyond every distance along the graph and along each spanning tree nothing changes
    cap = max(float(d.max()) for d in [grid.distances] + [t[1] for t in grid.trees]) + 1.0
    if game in ("estimate", "reactive"):
        return np.array([min(guard_speed * grid.tau, cap)])
    return np.minimum(guard_speed * grid.step_durations, cap)


def _initial(grid: GameGrid, game: Game) -> BoolArray:
    """The start of the Kleene iteration: a superset of the game's fixed point.

    Conservative: g sees the first sub-step's neighbourhood whole at some level (W_0
    requires it; with one sub-step that is ``sees_reach``).
    """
    if game == "estimate":
        return grid.sees_centre.copy()
    if game == "reactive":
        return grid.sees_cell.copy()
    return np.ascontiguousarray(grid.sub_sees[:, 0].any(axis=0))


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
    if game not in ("estimate", "reactive", "conservative"):
        raise InvalidOption(f"unknown game {game!r}", field="game")
    if not guard_speed >= 0:
        raise InvalidOption(f"guard_speed must be >= 0, got {guard_speed}", field="guard_speed")
    comps = _game_components(grid, game)
    return _fixed_point(
        grid,
        game,
        _level_radii(grid, game, float(guard_speed)),
        _initial(grid, game),
        comps,
        math.inf,
        stop_when_infeasible=False,
    )


def _speeds(grid: GameGrid, game: Game) -> NDArray[np.float64]:
    """Candidate guard speeds: where some step's reach meets a sample-to-sample distance."""
    d = grid.distances[np.triu_indices(grid.n_samples, 1)]
    tol = max(grid.env.eps, 1e-12 * grid.resolution)
    d = np.unique(np.r_[0.0, np.round(d / tol) * tol])
    if game in ("estimate", "reactive"):
        taus = np.array([grid.tau])
    else:
        taus = grid.step_durations / grid.substeps  # a sub-step's reach is v_g tau / K
    return np.unique(np.concatenate([d / t for t in taus]))


@dataclass
class _Search:
    lo: int  # index of the largest radius known infeasible (-1: none)
    hi: int  # index of the smallest radius known feasible (len: none)
    best: SafeSet | None
    rounds: int = 0


def _bisect(
    grid: GameGrid,
    game: Game,
    speeds: NDArray[np.float64],
    search: _Search,
    tolerance: float,
    deadline: float,
    max_tests: int,
) -> _Search:
    """Bisect ``speeds`` from ``search`` (its ``lo`` a known infeasible index, or -1).

    ``search`` is updated in place, so that when the time limit interrupts the search
    (``_Timeout``) the caller keeps the smallest feasible speed found so far (a valid
    bound for the conservative game).
    """
    comps = _game_components(grid, game)
    radii = speeds  # bisection over candidate speeds (the name is kept for the bracket)
    lo = search.lo
    start = _initial(grid, game)

    def test(k: int) -> bool:
        base = search.best.safe if search.best is not None else start
        level = _level_radii(grid, game, float(speeds[k]))
        result = _fixed_point(grid, game, level, base, comps, deadline)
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
    v_reactive
        The reactive game's speed (the issue's "conservative" discretisation; not a
        bound, module docstring).
    v_conservative
        Certified guard speed: an upper bound of the minimum speed (module docstring).
    resolution
        h.
    seconds
        Wall-clock time (grid and both searches).
    status
        ``"ok"``, or ``"time_limit"`` / ``"test_limit"`` when a search stopped early (then
        the speeds are the smallest feasible ones found, still valid for the conservative).
    estimate_bracket, reactive_bracket, conservative_bracket
        (infeasible, feasible) speeds bracketing each threshold.
    n_cells, n_samples, tau, guard_step, intruder_reach, intruder_speed
        The discretisation (:class:`~proute.game.grid.GameGrid`).
    rounds
        Kleene rounds over both searches.
    grid
        The grid the speeds were solved on (:meth:`~proute.game.grid.GameGrid.describe`):
        the plan document's ``speeds.game.grid``.
    """

    v_estimate: float
    v_reactive: float
    v_conservative: float
    resolution: float
    seconds: float
    status: str
    estimate_bracket: tuple[float, float]
    reactive_bracket: tuple[float, float]
    conservative_bracket: tuple[float, float]
    n_cells: int
    n_samples: int
    tau: float
    guard_step: float
    intruder_reach: float
    intruder_speed: float
    rounds: int
    grid: Mapping[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """``speeds.game`` of the plan document (API.md): unbounded speeds are null.

        ``grid`` says which grid the speeds were solved on (issue 19), so that a stored
        plan's policy is rebuilt on it (:func:`~proute.game.grid.grid_options`).
        """
        return {
            "v_estimate": _json_speed(self.v_estimate),
            "v_reactive": _json_speed(self.v_reactive),
            "v_conservative": _json_speed(self.v_conservative),
            "resolution": self.resolution,
            "grid": dict(self.grid),
            "seconds": self.seconds,
        }


def _json_speed(v: float) -> float | None:
    return None if not math.isfinite(v) else float(v)


def _speed(speeds: NDArray[np.float64], k: int) -> float:
    return math.inf if k >= len(speeds) else float(speeds[k])


def game_speed(
    env: GameEnvironment,
    route: Route,
    *,
    intruder_speed: float = 1.0,
    resolution: float | None = None,
    intruder_reach: float = 2.0,
    guard_step: float | None = None,
    conservative: bool = True,
    reactive: bool = True,
    tolerance: float = 0.01,
    time_limit_s: float = 60.0,
    max_tests: int = 64,
    grid: GameGrid | None = None,
    **grid_options: Any,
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
    reactive
        Also compute the reactive game's speed (when False, ``v_reactive`` is NaN).
    tolerance
        Relative width at which a bisection stops (the grid's own quantum, about
        ``v_I delta / (m h)``, is usually coarser).
    time_limit_s
        Wall-clock budget of both searches (the grid is built first).
    max_tests
        Cap on fixed points per search.
    grid
        A prebuilt discretisation (then the discretisation arguments are ignored).
    **grid_options
        Further :func:`~proute.game.grid.build_grid` options (``substeps``,
        ``reach_levels``, ``grade_reflex``, ``refine``, ``max_split``; their defaults are
        the graded grid of issue 19, :mod:`proute.game.grid`, Defaults).

    Returns
    -------
    GameResult
        ``v_estimate <= v_reactive``; the estimate is capped at ``v_conservative``;
        ``math.inf`` when no guard speed suffices.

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
    prebuilt = grid is not None
    if grid is None:
        grid = build_grid(
            env,
            route,
            resolution=resolution,
            intruder_speed=intruder_speed,
            intruder_reach=intruder_reach,
            guard_step=guard_step,
            **grid_options,
        )
    deadline = time.perf_counter() + time_limit_s
    speeds_est = _speeds(grid, "estimate")  # the reactive game has the same candidates
    speeds_cons = _speeds(grid, "conservative")
    status = "ok"
    est = _Search(-1, len(speeds_est), None)
    rea = _Search(-1, len(speeds_est), None)
    cons = _Search(-1, len(speeds_cons), None)
    # One uniform step: conservative-safe implies reactive- and estimate-safe (module
    # docstring), so the cheap games run first and their infeasible speeds start the
    # certified search. Otherwise (the graded default) nothing carries over, and the
    # certified search runs first: it is the one a policy and a 409 depend on, so a
    # time limit should cut the others.
    uniform = len(grid.step_fractions) == 1 and grid.substeps == 1
    try:
        if conservative and not uniform:
            _bisect(grid, "conservative", speeds_cons, cons, tolerance, deadline, max_tests)
        _bisect(grid, "estimate", speeds_est, est, tolerance, deadline, max_tests)
        if reactive:
            # reactive-safe implies estimate-safe: the estimate's infeasible speeds are
            # infeasible here too
            rea.lo = est.lo
            _bisect(grid, "reactive", speeds_est, rea, tolerance, deadline, max_tests)
        if conservative and uniform:
            floor = rea.lo if reactive else est.lo
            if floor >= 0:
                cons.lo = int(np.searchsorted(speeds_cons, speeds_est[floor], side="right")) - 1
            _bisect(grid, "conservative", speeds_cons, cons, tolerance, deadline, max_tests)
    except _Timeout:
        status = "time_limit"
    rounds = est.rounds + rea.rounds + cons.rounds
    tau = grid.tau
    v_est = _speed(speeds_est, est.hi)
    v_rea = _speed(speeds_est, rea.hi) if reactive else math.nan
    v_cons = _speed(speeds_cons, cons.hi) if conservative else math.nan
    if conservative:  # the true minimum speed is <= the certified bound
        v_est = min(v_est, v_cons)
    # v_rea is not capped: it is its own game's value (its policy needs a feasible fixed
    # point; capped, a reported finite speed could have no safe start)
    searches = [(speeds_est, est)]
    searches += [(speeds_est, rea)] if reactive else []
    searches += [(speeds_cons, cons)] if conservative else []
    if status == "ok" and any(_open(sp, se, tolerance) for sp, se in searches):
        status = "test_limit"
    return GameResult(
        v_estimate=v_est,
        v_reactive=v_rea,
        v_conservative=v_cons,
        resolution=grid.resolution,
        seconds=time.perf_counter() - start + (grid.seconds if prebuilt else 0.0),
        status=status,
        estimate_bracket=(_bracket_lo(speeds_est, est.lo), v_est),
        reactive_bracket=(_bracket_lo(speeds_est, rea.lo), v_rea),
        conservative_bracket=(_bracket_lo(speeds_cons, cons.lo), v_cons),
        n_cells=grid.n_cells,
        n_samples=grid.n_samples,
        tau=tau,
        guard_step=grid.guard_step,
        intruder_reach=grid.intruder_reach,
        intruder_speed=grid.intruder_speed,
        rounds=rounds,
        grid=grid.describe(),
    )


def _open(radii: NDArray[np.float64], search: _Search, tolerance: float) -> bool:
    """Whether a finished search still has a bracket wider than the tolerance."""
    if search.hi >= len(radii) or search.hi - search.lo <= 1:
        return False
    r_hi = radii[search.hi]
    return bool(r_hi - radii[max(search.lo, 0)] > tolerance * r_hi)


def _bracket_lo(speeds: NDArray[np.float64], k: int) -> float:
    return math.nan if k < 0 else float(speeds[k])


def game_convergence(
    env: GameEnvironment,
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
        Passed to :func:`game_speed` (grid options such as ``reach_levels``,
        ``grade_reflex``, ``substeps``, ``refine`` included).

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


def attach_game(
    plan: Any,
    *,
    resolution: float | None = None,
    grade_reflex: int | None = None,
    refine: int | None = None,
    **options: Any,
) -> Any:
    """A copy of ``plan`` whose ``extras["game"]`` is :meth:`GameResult.to_dict`.

    :meth:`proute.pipeline.Plan.to_dict` reports it as ``speeds.game`` (API.md), with
    ``speeds.game.grid`` saying which grid was used. The keyword names are those of the
    service's ``GameOptions`` (``service/schemas.py``), so that
    ``attach_game(plan, **req.game.model_dump(exclude={"enabled"}))`` passes a request's
    options through; None means the :func:`~proute.game.grid.build_grid` default (the
    graded grid of issue 19, which certifies a finite speed where the uniform one does
    not: :mod:`proute.game.grid`, Defaults).

    Parameters
    ----------
    plan
        A :class:`proute.pipeline.Plan`.
    resolution
        h (default ``diam / 40``).
    grade_reflex
        Grading toward reflex vertices (default
        :data:`~proute.game.grid.DEFAULT_GRADE_REFLEX`).
    refine
        Rounds of adaptive refinement (default :data:`~proute.game.grid.DEFAULT_REFINE`).
    **options
        Passed to :func:`game_speed` (and on to :func:`~proute.game.grid.build_grid`).

    Returns
    -------
    Plan
    """
    result = game_speed(
        plan.env,
        plan.route,
        intruder_speed=plan.intruder_speed,
        resolution=resolution,
        grade_reflex=grade_reflex,
        refine=refine,
        **options,
    )
    extras: Mapping[str, Any] = {**plan.extras, "game": result.to_dict()}
    return replace(plan, extras=extras)
