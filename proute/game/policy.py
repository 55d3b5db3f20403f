"""The conservative game's guard policy as a tracking strategy (issue 8; SPEC.md 10).

At a decision the guard, at sample g, snaps the intruder to its cell c and moves to the
nearest sample g' (tree distance <= r = v_g T, T the decision period) such that every
sample of the path g -> g' sees every cell of ``N_C(c)`` and every ``(g', c')``,
``c' in N_C(c)``, is safe: the witness of :mod:`proute.game.solve`'s conservative fixed
point. Between decisions it runs along that path at speed <= v_g, so, while the intruder's
speed is <= v_I, it keeps line of sight at every instant (the argument in
:mod:`proute.game.solve`). Decisions come every ``k = floor(tau / dt)`` simulator steps
(T = k dt <= tau, so the intruder's move between decisions stays in ``N_C``); the fixed
point is solved at ``r = v_g T``.

When no safe move exists (the state left the safe set: a slower guard, a start outside
the safe set, or dt > tau) the policy falls back and says so (``reason``): first to a
reachable sample with ``(g', c)`` safe ("fallback_safe"), else to the reachable sample
seeing the most cells of ``N_C(c)`` ("fallback_visibility").
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from proute.errors import InvalidOption, InvalidState

from .grid import GameGrid
from .solve import SafeSet, _all_components, _fixed_point, _initial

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
    """

    sample: int
    point: tuple[float, float]
    cell: int
    safe: bool
    reason: str
    distance: float
    steps: int


class GamePolicy:
    """Guard strategy from the conservative fixed point (module docstring).

    Parameters
    ----------
    grid
        The discretisation.
    guard_speed
        v_g >= 0 (0: the guard stays where it starts).
    dt
        Simulator step (> 0); None means one decision per tau.

    Attributes
    ----------
    steps_per_decision
        (L,) simulator steps between decisions, per reach level of the intruder's cell:
        ``k_l = floor(tau_l / dt)`` (at least 1), ``tau_l = tau * grid.reach_levels[l]``.
    periods
        (L,) ``T_l = k_l dt``, time between decisions.
    radii
        (L,) ``r_l = v_g T_l``, the guard's reach per decision.
    fixed_point
        The conservative :class:`~proute.game.solve.SafeSet` at those radii.
    guaranteed
        Whether the fixed point is feasible and ``dt <= tau_l`` for every level in use
        (then LOS is kept at all times from a start returned by :meth:`start`).
    """

    def __init__(self, grid: GameGrid, guard_speed: float, *, dt: float | None = None) -> None:
        if not (math.isfinite(guard_speed) and guard_speed >= 0):
            raise InvalidOption(f"guard_speed must be >= 0, got {guard_speed}", field="guard_speed")
        self.grid = grid
        self.guard_speed = float(guard_speed)
        taus = grid.step_durations
        self.dt = float(taus.min()) if dt is None else float(dt)
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise InvalidOption(f"dt must be > 0, got {dt}", field="dt")
        usable = taus >= self.dt * (1 - 1e-9)  # a step shorter than dt cannot be kept
        self.steps_per_decision = np.maximum(1, np.floor(taus / self.dt + 1e-9)).astype(np.int64)
        self.periods = self.steps_per_decision * self.dt
        self.radii = np.where(usable, self.guard_speed * self.periods, np.nan)
        self._comps = _all_components(grid)
        self.fixed_point: SafeSet = _fixed_point(
            grid,
            "conservative",
            self.radii,
            _initial(grid, "conservative"),
            self._comps,
            math.inf,
            stop_when_infeasible=False,
        )
        self.guaranteed = bool(self.fixed_point.feasible and usable.any())
        unsafe = (~self.fixed_point.safe).T.astype(np.float32)
        # per level: g' whose every next state is safe (and which sees the neighbourhood)
        self._witness = [
            ((grid.level_reach[lv] @ unsafe).T < 0.5) & grid.level_sees[lv]
            for lv in range(len(grid.reach_levels))
        ]
        self._key = {
            "guard_speed": self.guard_speed,
            "dt": self.dt,
            "samples": grid.n_samples,
            "cells": grid.n_cells,
        }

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
        for lv in range(len(grid.reach_levels)):  # the longest usable step first
            k = int(grid.cell_step[lv, c])
            if not self.radii[k] == self.radii[k]:
                continue
            reach = dist <= float(self.radii[k]) * (1 + 1e-12) + grid.env.eps
            label = self._comps[lv].label[:, c]
            if label[g] >= 0:
                ok = reach & (label == label[g]) & self._witness[lv][:, c]
                if ok.any():
                    return self._move(g, ok, c, k, True, "safe")
        k = int(np.nanargmax(np.where(self.radii == self.radii, self.periods, np.nan)))
        reach = dist <= float(self.radii[k]) * (1 + 1e-12) + grid.env.eps
        ok = reach & self.fixed_point.safe[:, c]
        if ok.any():
            return self._move(g, ok, c, k, False, "fallback_safe")
        seen = grid.reach_conservative[[c], :].toarray().ravel() > 0
        score = np.where(reach, grid.sees_cell[:, seen].sum(axis=1), -1)
        best = score == score.max()
        return self._move(g, best, c, k, False, "fallback_visibility")

    def _move(
        self, g: int, ok: NDArray[np.bool_], c: int, step: int, safe: bool, reason: str
    ) -> GameMove:
        cand = np.nonzero(ok)[0]
        k = int(cand[np.argmin(self.grid.distances[g, cand])])
        p = self.grid.samples[k]
        return GameMove(
            k,
            (float(p[0]), float(p[1])),
            c,
            safe,
            reason,
            float(self.grid.distances[g, k]),
            int(self.steps_per_decision[step]),
        )

    # ---------------------------------------------------------- stepping with dt
    def initial_state(self, intruder: Any) -> dict[str, Any]:
        """JSON-serialisable tracking state at the start (guard at :meth:`start`).

        ``path`` is the sample path being followed, ``travelled`` the distance along it,
        ``wait`` the steps left before the next decision, ``key`` the policy's parameters
        (a state is refused by a policy with other parameters).

        Raises
        ------
        InvalidState
            No safe sample for the intruder's start (:meth:`start`).
        """
        g = self.start(intruder)
        return {"strategy": "game", "path": [g], "travelled": 0.0, "wait": 0, "key": self._key}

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
        tree = self.grid.distances
        steps = [float(tree[a, b]) for a, b in itertools.pairwise(path)]
        total = float(tree[path[0], path[-1]])
        if not (math.isfinite(travelled) and 0.0 <= travelled <= total + 1e-9):
            raise InvalidState("malformed game state: travelled", field="state")
        if abs(sum(steps) - total) > 1e-6 * max(1.0, total):
            raise InvalidState("malformed game state: path is not a tree path", field="state")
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
        move = None
        if wait <= 0:
            here = path[-1]
            move = self.step(here, intruder)
            path = self.grid.sample_tree.path(here, move.sample)
            travelled = 0.0
            wait = move.steps
        total = float(self.grid.distances[path[0], path[-1]])
        travelled = min(total, travelled + self.guard_speed * self.dt)
        out = {
            "strategy": "game",
            "path": [int(k) for k in path],
            "travelled": travelled,
            "wait": wait - 1,
            "key": self._key,
        }
        return out, move
