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
from .solve import SafeSet, _components, _fixed_point, _initial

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
    """

    sample: int
    point: tuple[float, float]
    cell: int
    safe: bool
    reason: str
    distance: float


class GamePolicy:
    """Guard strategy from the conservative fixed point (module docstring).

    Parameters
    ----------
    grid
        The discretisation.
    guard_speed
        v_g > 0.
    dt
        Simulator step (> 0); None means one decision per tau.

    Attributes
    ----------
    period
        T = k dt, time between decisions.
    radius
        r = v_g T.
    fixed_point
        The conservative :class:`~proute.game.solve.SafeSet` at r.
    guaranteed
        Whether the fixed point is feasible and dt <= tau (then LOS is kept at all times
        from a start returned by :meth:`start`).
    """

    def __init__(self, grid: GameGrid, guard_speed: float, *, dt: float | None = None) -> None:
        if not (math.isfinite(guard_speed) and guard_speed > 0):
            raise InvalidOption(f"guard_speed must be > 0, got {guard_speed}", field="guard_speed")
        self.grid = grid
        self.guard_speed = float(guard_speed)
        self.dt = grid.tau if dt is None else float(dt)
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise InvalidOption(f"dt must be > 0, got {dt}", field="dt")
        self.steps_per_decision = max(1, math.floor(grid.tau / self.dt + 1e-9))
        self.period = self.steps_per_decision * self.dt
        self.radius = self.guard_speed * self.period
        self._comps = _components(grid)
        self.fixed_point: SafeSet = _fixed_point(
            grid,
            "conservative",
            self.radius,
            _initial(grid, "conservative"),
            self._comps,
            math.inf,
            stop_when_infeasible=False,
        )
        self.guaranteed = self.fixed_point.feasible and self.dt <= grid.tau * (1 + 1e-9)
        safe = self.fixed_point.safe
        bad = grid.reach_conservative @ (~safe).T.astype(np.float32)
        self._witness = (bad.T < 0.5) & grid.sees_reach  # g' whose next states are all safe

    # ------------------------------------------------------------------ decisions
    def start(self, intruder: Any) -> int:
        """A safe start sample for the intruder's start (the one seeing most of N_C(c)).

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
        reach = dist <= self.radius * (1 + 1e-12) + grid.env.eps
        label = self._comps.label[:, c]
        if label[g] >= 0:
            ok = reach & (label == label[g]) & self._witness[:, c]
            if ok.any():
                return self._move(g, ok, c, True, "safe")
        ok = reach & self.fixed_point.safe[:, c]
        if ok.any():
            return self._move(g, ok, c, False, "fallback_safe")
        seen = grid.reach_conservative[[c], :].toarray().ravel() > 0
        score = np.where(reach, grid.sees_cell[:, seen].sum(axis=1), -1)
        best = score == score.max()
        return self._move(g, best, c, False, "fallback_visibility")

    def _move(self, g: int, ok: NDArray[np.bool_], c: int, safe: bool, reason: str) -> GameMove:
        cand = np.nonzero(ok)[0]
        k = int(cand[np.argmin(self.grid.distances[g, cand])])
        p = self.grid.samples[k]
        return GameMove(
            k, (float(p[0]), float(p[1])), c, safe, reason, float(self.grid.distances[g, k])
        )

    # ---------------------------------------------------------- stepping with dt
    def initial_state(self, intruder: Any) -> dict[str, Any]:
        """JSON-serialisable tracking state at the start (guard at :meth:`start`)."""
        g = self.start(intruder)
        return {"strategy": "game", "path": [g], "travelled": 0.0, "clock": 0}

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
        """
        try:
            path = [int(k) for k in state["path"]]
            travelled = float(state["travelled"])
            clock = int(state["clock"])
        except (KeyError, TypeError, ValueError) as exc:
            raise InvalidState(f"malformed game state: {exc}") from exc
        move = None
        if clock % self.steps_per_decision == 0:
            here = path[-1] if travelled > 0 else path[0]
            move = self.step(here, intruder)
            path = self.grid.sample_tree.path(here, move.sample)
            travelled = 0.0
        total = float(self.grid.distances[path[0], path[-1]])
        travelled = min(total, travelled + self.guard_speed * self.dt)
        state_out = {"strategy": "game", "path": path, "travelled": travelled, "clock": clock + 1}
        return state_out, move
