"""The conservative game's guard policy as a tracking strategy (issue 8; SPEC.md 10).

At a decision the guard, at sample g, snaps the intruder's position at the period's
start (the last observed one, :meth:`GamePolicy.advance`) to its cell c and picks the
longest usable step level whose chain of sub-steps is safe (:func:`proute.game.solve.
_stages`): sub-step by sub-step, the nearest sample g_j within ``r / K`` (tree distance,
r = v_g T, T the decision period, K = ``grid.substeps``) along a path whose samples all
see the sub-step's neighbourhood whole and from which the rest of the chain is safe. It
then runs along the walk g -> g_1 -> ... -> g_K at speed v_g and waits at g_K: it is
never later than the game's schedule (sub-step j ends at time j T / K; arriving early
puts it on a later sub-step's path, whose samples see a larger neighbourhood), so while
the intruder's speed is <= v_I it keeps line of sight at every instant (the argument in
:mod:`proute.game.solve`). Decisions come every ``k = floor(T_l / dt)`` simulator steps
(the period ``k dt <= T_l``, so the intruder's move between decisions stays in ``N_C``);
the fixed point is solved at ``r = v_g k dt``. When dt does not divide the step,
``k dt < T_l`` and the guard's reach per decision shrinks by the factor ``k dt / T_l``:
:attr:`GamePolicy.speed_factor` says by how much the guard speed must exceed the grid's
certified speed for a guarantee at this dt.

When no safe move exists (the state left the safe set: a slower guard, a start outside
the safe set, or dt > tau) the policy falls back and says so (``reason``): first to a
reachable sample with ``(g', c)`` safe ("fallback_safe"), else to the reachable sample
seeing the most cells of ``N_C(c)`` ("fallback_visibility").
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from proute.errors import InvalidOption, InvalidState

from .grid import GameGrid
from .solve import (
    SafeSet,
    _fixed_point,
    _game_components,
    _initial,
    _plans,
    _stages,
    _tree_reaches,
)

__all__ = ["GameMove", "GamePolicy"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class GameMove:
    """One decision of :class:`GamePolicy`.

    Attributes
    ----------
    sample
        The chosen next sample g'.
    point
        Its position.
    cell
        The intruder's cell c.
    safe
        Whether g' is the game's witness (False: a fallback).
    reason
        ``"safe"``, ``"fallback_safe"`` or ``"fallback_visibility"``.
    distance
        Tree distance from g to g'.
    steps
        Simulator steps until the next decision (the chosen step's duration over dt).
    waypoints
        The sub-step ends g_1 .. g_K (``(sample,)`` for a fallback).
    carried
        Distance already travelled, before this step, on the part of the previous walk
        the new one keeps (0 unless a re-deciding policy decided mid-walk): the step's
        own move is the new ``travelled`` minus this.
    """

    sample: int
    point: tuple[float, float]
    cell: int
    safe: bool
    reason: str
    distance: float
    steps: int
    waypoints: tuple[int, ...] = ()
    carried: float = 0.0


class GamePolicy:
    """Guard strategy from a game's fixed point (module docstring).

    Parameters
    ----------
    grid
        The discretisation.
    guard_speed
        v_g >= 0 (0: the guard stays where it starts).
    dt
        Simulator step (> 0); None means one decision per (shortest) step.
    game
        ``"conservative"`` (the certified game, default), ``"reactive"`` (the issue's
        "conservative" discretisation, :mod:`proute.game.solve`: the guard snaps the
        intruder's observed position to its cell c' and runs toward the nearest sample
        g' within ``v_g tau`` with ``(g', c')`` safe; not a guarantee) or ``"estimate"``
        (the same with the estimate's fixed point). How far these two can be trusted is
        for the simulator to say (bench/game.py).

    Attributes
    ----------
    steps_per_decision
        (D,) simulator steps between decisions, per step duration of the grid:
        ``k = floor(T / dt)`` (at least 1).
    periods
        (D,) ``k dt``, time between decisions.
    radii
        (D,) ``v_g k dt``, the guard's reach per decision.
    fixed_point
        The game's :class:`~proute.game.solve.SafeSet` at those radii.
    guaranteed
        Conservative game only: the fixed point is feasible and ``dt <= T`` for some
        duration (then LOS is kept at all times from a start returned by :meth:`start`).
        Always False for the reactive game and the estimate.
    speed_factor
        ``max T / (k dt)`` over usable durations: at this dt, ``speed_factor`` times the
        grid's speed is needed for the same fixed point (1.0 when dt divides every step).
    """

    def __init__(
        self,
        grid: GameGrid,
        guard_speed: float,
        *,
        dt: float | None = None,
        game: str = "conservative",
    ) -> None:
        if not (math.isfinite(guard_speed) and guard_speed >= 0):
            raise InvalidOption(f"guard_speed must be >= 0, got {guard_speed}", field="guard_speed")
        if game not in ("conservative", "reactive", "estimate"):
            raise InvalidOption(
                f"unknown game {game!r}; choose 'conservative', 'reactive' or 'estimate'",
                field="game",
            )
        self.grid = grid
        self.game = game
        self.guard_speed = float(guard_speed)
        taus = grid.step_durations if game == "conservative" else np.array([grid.tau])
        self.dt = float(taus.min()) if dt is None else float(dt)
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise InvalidOption(f"dt must be > 0, got {dt}", field="dt")
        usable = taus >= self.dt * (1 - 1e-9)  # a step shorter than dt cannot be kept
        self.steps_per_decision = np.maximum(1, np.floor(taus / self.dt + 1e-9)).astype(np.int64)
        self.periods = self.steps_per_decision * self.dt
        self.radii = np.where(usable, self.guard_speed * self.periods, np.nan)
        self.speed_factor = (
            float(np.max(taus[usable] / self.periods[usable])) if usable.any() else math.inf
        )
        if game != "conservative":
            # Neither game is a bound, and both let the guard answer a move it sees only
            # at the period's end: run once per period, the policy would answer a period
            # late (measured: LOS lost within the first period, at any speed). So these
            # policies decide at every simulator step, toward the game's answer at the
            # period's reach ``v_g tau``: a heuristic, judged by the simulator.
            self.steps_per_decision = np.ones(1, dtype=np.int64)
            self.periods = np.array([self.dt])
            self.radii = np.where(usable, self.guard_speed * taus, np.nan)
            self.speed_factor = 1.0 if usable.any() else math.inf
        self._comps = _game_components(grid, game)  # type: ignore[arg-type]
        self.fixed_point: SafeSet = _fixed_point(
            grid,
            game,  # type: ignore[arg-type]
            self.radii,
            _initial(grid, game),  # type: ignore[arg-type]
            self._comps,
            math.inf,
            stop_when_infeasible=False,
        )
        self.guaranteed = bool(
            game == "conservative" and self.fixed_point.feasible and usable.any()
        )
        self._chains: list[list[NDArray[np.bool_]]] = []
        if game == "conservative":
            reaches = _tree_reaches(grid, self.radii)
            # per level: W_0 .. W_K of the fixed point (the chains the decisions follow)
            comps = self._comps
            assert comps is not None  # the conservative game's path moves need them
            self._chains = _stages(
                grid, self.fixed_point.safe, _plans(grid, comps, self.radii), reaches
            )
        self._tree_edges = {(int(a), int(b)) for a, b in grid.sample_edges} | {
            (int(b), int(a)) for a, b in grid.sample_edges
        }
        self._key: dict[str, Any] = {
            "guard_speed": self.guard_speed,
            "dt": self.dt,
            "samples": grid.n_samples,
            "cells": grid.n_cells,
        }
        if game != "conservative":  # states of the two games must not mix
            self._key["game"] = game

    # ------------------------------------------------------------------ decisions
    def start(self, intruder: Any) -> int:
        """A safe start sample for the intruder's start (the lowest-numbered one).

        Raises
        ------
        InvalidState
            When no sample is safe for that cell (the policy cannot guarantee tracking).
        """
        c = self.grid.locate(intruder)
        safe = np.nonzero(self.fixed_point.safe[:, c])[0]
        if safe.size == 0:
            raise InvalidState(f"no safe guard sample for intruder cell {c}", cell=c)
        return int(safe[0])

    def step(self, guard_sample: int, intruder_point: Any) -> GameMove:
        """The next sample for the guard at ``guard_sample`` seeing the intruder's point.

        Parameters
        ----------
        guard_sample
            Index of the guard's sample (see :meth:`GameGrid.nearest_sample`).
        intruder_point
            (2,) the intruder's observed position (snapped to its cell).

        Returns
        -------
        GameMove
        """
        grid = self.grid
        g = int(guard_sample)
        if not 0 <= g < grid.n_samples:
            raise InvalidState(f"guard sample {g} out of range", sample=g)
        c = grid.locate(intruder_point)
        dist = grid.distances[g]
        if self.game != "conservative":
            return self._react(g, c)
        for lv in range(len(grid.reach_levels)):  # the longest usable step first
            k = int(grid.cell_step[lv, c])
            if not self.radii[k] == self.radii[k] or not self._chains[lv][0][g, c]:
                continue
            found = self._chain(lv, k, g, c)
            if found is not None:
                return self._move(g, found[0], c, k, True, "safe", found[1])
        k = int(np.nanargmax(np.where(self.radii == self.radii, self.periods, np.nan)))
        reach = dist <= float(self.radii[k]) * (1 + 1e-12) + grid.env.eps
        ok = reach & self.fixed_point.safe[:, c]
        if not ok.any():
            seen = grid.reach_conservative[[c], :].toarray().ravel() > 0
            score = np.where(reach, grid.sees_cell[:, seen].sum(axis=1), -1)
            ok = score == score.max()
            reason = "fallback_visibility"
        else:
            reason = "fallback_safe"
        cand = np.nonzero(ok)[0]
        target = int(cand[np.argmin(dist[cand])])
        return self._move(g, (target,), c, k, False, reason)

    def _react(self, g: int, c: int) -> GameMove:
        """Reactive game and estimate: the nearest sample within the period's reach
        with ``(g', c)`` safe for the observed cell c, else the nearest reachable one
        seeing c (whole, for the reactive game; its centre, for the estimate)."""
        grid = self.grid
        dist = grid.distances[g]
        reach = dist <= float(self.radii[0]) * (1 + 1e-12) + grid.env.eps
        safe = self.fixed_point.safe[:, c]
        ok, reason = reach & safe, "safe"
        if not ok.any():
            seen = grid.sees_cell if self.game == "reactive" else grid.sees_centre
            ok = reach & seen[:, c]
            ok = ok if ok.any() else reach
            reason = "fallback_visibility"
        cand = np.nonzero(ok)[0]
        target = int(cand[np.argmin(dist[cand])])
        return self._move(g, (target,), c, 0, reason == "safe", reason)

    def _chain(
        self, lv: int, k: int, g: int, c: int
    ) -> tuple[tuple[int, ...], tuple[int, ...]] | None:
        """The sub-step ends g_1 .. g_K of a safe step from ``(g, c)`` at level lv, and
        the spanning tree each sub-step walks along.

        Each g_j is the nearest sample within a sub-step's reach along some spanning tree
        (one for a tree route), in that tree's component of the sub-step's mask holding
        the previous end, with ``W_j[g_j, c]`` (so a g_j exists whenever ``W_{j-1}``
        holds at the previous end: :func:`proute.game.solve._move_any`).
        """
        grid = self.grid
        radius = float(self.radii[k]) / grid.substeps * (1 + 1e-12) + grid.env.eps
        chain = self._chains[lv]
        comps = self._comps
        assert comps is not None  # only the conservative game walks chains
        here, out, trees = g, [], []
        for j in range(grid.substeps):
            best: tuple[float, int, int] | None = None
            for t in range(grid.n_trees):
                label = comps[lv][j][t].label[:, c]
                if label[here] < 0:
                    continue
                dist = grid.trees[t][1][here]
                ok = (dist <= radius) & (label == label[here]) & chain[j + 1][:, c]
                if not ok.any():
                    continue
                cand = np.nonzero(ok)[0]
                pick = int(cand[np.argmin(dist[cand])])
                if best is None or dist[pick] < best[0]:
                    best = (float(dist[pick]), pick, t)
            if best is None:
                return None
            here = best[1]
            out.append(here)
            trees.append(best[2])
        return tuple(out), tuple(trees)

    def _move(
        self,
        g: int,
        waypoints: tuple[int, ...],
        c: int,
        step: int,
        safe: bool,
        reason: str,
        trees: tuple[int, ...] | None = None,
    ) -> GameMove:
        walk = self._walk(g, waypoints, trees)
        p = self.grid.samples[walk[-1]]
        return GameMove(
            walk[-1],
            (float(p[0]), float(p[1])),
            c,
            safe,
            reason,
            self.walk_length(walk),
            int(self.steps_per_decision[step]),
            waypoints,
        )

    def _walk(
        self, g: int, waypoints: tuple[int, ...], trees: tuple[int, ...] | None = None
    ) -> list[int]:
        """The sample walk g -> g_1 -> ... (tree paths joined; ``trees[j]`` the spanning
        tree of the j-th leg, default the one with the shortest leg)."""
        walk = [g]
        for j, w in enumerate(waypoints):
            if trees is not None:
                t = trees[j]
            else:
                t = int(np.argmin([d[walk[-1], w] for _, d in self.grid.trees]))
            walk += self.grid.trees[t][0].path(walk[-1], w)[1:]
        return walk

    def walk_length(self, path: list[int]) -> float:
        """Length of a walk of adjacent samples (a state's ``path``)."""
        d = self.grid.distances
        return float(sum(d[a, b] for a, b in itertools.pairwise(path)))

    # ---------------------------------------------------------- stepping with dt
    def initial_state(self, intruder: Any) -> dict[str, Any]:
        """JSON-serialisable tracking state at the start (guard at :meth:`start`).

        ``path`` is the sample walk being followed, ``travelled`` the distance along it,
        ``wait`` the steps left before the next decision, ``key`` the policy's parameters
        (a state is refused by a policy with other parameters), ``intruder`` the last
        observed intruder position (the next one must be within ``v_I dt`` of it).

        Raises
        ------
        InvalidState
            No safe sample for the intruder's start (:meth:`start`).
        """
        g = self.start(intruder)
        x = [float(v) for v in np.asarray(intruder, dtype=float).reshape(2)]
        return {
            "strategy": "game",
            "path": [g],
            "travelled": 0.0,
            "wait": 0,
            "key": self._key,
            "intruder": x,
        }

    def _parse(self, state: Any) -> tuple[list[int], float, int]:
        """Validate a state (see :meth:`initial_state`)."""
        if not isinstance(state, dict) or state.get("strategy") != "game":
            raise InvalidState('not a state of strategy "game"', field="state")
        if state.get("key") != self._key:
            raise InvalidState(
                "state was issued for other game-policy parameters (plan, guard_speed, dt)",
                field="state",
            )
        try:
            path = [int(k) for k in state["path"]]
            travelled = float(state["travelled"])
            wait = int(state["wait"])
        except (KeyError, TypeError, ValueError) as exc:
            raise InvalidState(f"malformed game state: {exc}", field="state") from exc
        n = self.grid.n_samples
        if not path or any(not 0 <= k < n for k in path) or wait < 0:
            raise InvalidState("malformed game state: bad path or wait", field="state")
        if len(path) > (self.grid.substeps + 1) * n + 1 or any(
            (a, b) not in self._tree_edges for a, b in itertools.pairwise(path)
        ):
            raise InvalidState(
                "malformed game state: path is not a walk on the sample tree", field="state"
            )
        total = self.walk_length(path)
        if not (math.isfinite(travelled) and 0.0 <= travelled <= total + 1e-9):
            raise InvalidState("malformed game state: travelled", field="state")
        return path, travelled, wait

    def position(self, state: dict[str, Any]) -> FloatArray:
        """The guard's point for a tracking state (on the route)."""
        path = [int(k) for k in state["path"]]
        s = float(state["travelled"])
        pts = self.grid.samples[path]
        for a, b in itertools.pairwise(pts):
            seg = float(np.hypot(*(b - a)))
            if s <= seg:
                return a + (b - a) * (s / seg if seg > 0 else 0.0)
            s -= seg
        return pts[-1].copy()

    def advance(
        self, state: dict[str, Any], intruder: Any
    ) -> tuple[dict[str, Any], GameMove | None]:
        """One simulator step of length dt: decide when due, then move <= v_g dt.

        Parameters
        ----------
        state
            The previous state (:meth:`initial_state` or this method's).
        intruder
            x_I after the intruder's move.

        Returns
        -------
        (next state, the decision taken this step or None)

        Raises
        ------
        InvalidState
            A malformed state, or one issued by a policy with other parameters.
        """
        path, travelled, wait = self._parse(state)
        x_new = np.asarray(intruder, dtype=float).reshape(2)
        if "intruder" in state:  # states issued before the field existed are not checked
            self._check_jump(state["intruder"], x_new)
        move = None
        if wait <= 0:
            keep: list[int] = []
            if travelled < self.walk_length(path) - 1e-12:
                # Mid-walk (only the re-deciding policies decide before arriving): keep
                # the walk up to the next sample ahead and decide from there, so the
                # guard's position stays continuous and its speed capped.
                cum = np.cumsum(
                    [0.0, *(self.grid.distances[a, b] for a, b in itertools.pairwise(path))]
                )
                j = max(1, int(np.searchsorted(cum, travelled - 1e-12)))
                keep, travelled = [path[j - 1]], travelled - float(cum[j - 1])
                here = path[j]
            else:
                here, travelled = path[-1], 0.0
            move = replace(self.step(here, self._decision_point(state, x_new)), carried=travelled)
            path = keep + self._walk(here, move.waypoints)
            wait = move.steps
        total = self.walk_length(path)
        travelled = min(total, travelled + self.guard_speed * self.dt)
        out = {
            "strategy": "game",
            "path": [int(k) for k in path],
            "travelled": travelled,
            "wait": wait - 1,
            "key": self._key,
            "intruder": [float(x_new[0]), float(x_new[1])],
        }
        return out, move

    def _decision_point(self, state: dict[str, Any], x_new: FloatArray) -> Any:
        """The intruder position a decision is taken on.

        The certified game's state at a decision is (guard sample, intruder cell) at the
        start of the period: the last observed position, before this simulator step's
        move (``state["intruder"]``). The previous decision's witness is safe for every
        cell the intruder can reach in one period, not in one period plus dt, so
        deciding on the position after the move (dt later) can leave the safe set: at
        the first decision the start sample is safe for the start cell only, and the
        policy fell back from there on (measured, issue 19: LOS lost on the comb
        example at 1.1 x v_conservative). The re-deciding policies (reactive, estimate)
        answer the move they observe, as their games do.
        """
        if self.game == "conservative" and "intruder" in state:
            return state["intruder"]
        return x_new

    def _check_jump(self, previous: Any, x_new: FloatArray) -> None:
        """The intruder cannot have moved farther than ``v_I dt`` (geodesically): the
        policy's guarantee assumes it (as :func:`proute.tracking.track_step` does)."""
        try:
            x_prev = np.asarray(previous, dtype=float).reshape(2)
        except (TypeError, ValueError) as exc:
            raise InvalidState(f"malformed game state: intruder: {exc}", field="state") from exc
        if not np.isfinite(x_prev).all():
            raise InvalidState("malformed game state: intruder", field="state")
        env = self.grid.env
        speed = self.grid.intruder_speed
        limit = speed * self.dt * (1.0 + 1e-6) + 10.0 * env.eps
        straight = float(np.hypot(*(x_new - x_prev)))
        if straight <= limit and env.segment_in_polygon(x_prev, x_new):
            return
        travelled = straight if straight > limit else env.geodesic_distance(x_prev, x_new)
        if travelled > limit:
            raise InvalidState(
                f"the intruder moved {travelled:.6g} (geodesic) from {x_prev.tolist()} to "
                f"{x_new.tolist()} in dt = {self.dt:g}, more than v_I dt = "
                f"{speed * self.dt:.6g}",
                code="impossible_motion",
                distance=travelled,
                limit=speed * self.dt,
            )
