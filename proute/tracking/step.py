"""Algorithm 4: one stateless feedback step of the guard (SPEC.md section 10).

:func:`track_step` validates the state and the intruder's new position
(:mod:`proute.tracking.state`), applies the selection rule (:data:`RULES`,
:mod:`proute.tracking.rules`; decisions 2-3 of :mod:`proute.tracking`) and moves the guard
along the tree, selecting again at each tree vertex it reaches (decision 6), and returns
the :class:`~proute.tracking.state.StepResult` with the next state.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from proute.errors import InvalidOption
from proute.tracking.context import TrackingContext
from proute.tracking.paths import (
    _candidate_pairs,
    _first_vertex_between,
    _path_coordinate,
    _path_position,
    _target_coordinate,
)
from proute.tracking.rules import _choose, _choose_urgent, _margin_move
from proute.tracking.state import (
    StepResult,
    _check_jump,
    _check_speed,
    _intruder_point,
    _make_state,
    _pair_of,
    _parse_state,
)

__all__ = ["DEFAULT_RULE", "RULES", "track_step"]

FloatArray = NDArray[np.float64]


#: The (pair, end) selection rule of Algorithm 4 used by default (:mod:`proute.tracking`).
DEFAULT_RULE = "margin"


#: The selection rules of Algorithm 4 that :func:`track_step` accepts (:mod:`proute.tracking`).
RULES = ("margin", "urgent", "paper")


#: Tree vertices a guard may cross (selecting again at each) within one step.
_MAX_HOPS = 8


def track_step(
    ctx: TrackingContext,
    state: Mapping[str, Any],
    intruder: Any,
    *,
    dt: float,
    guard_speed: float | None = None,
    rule: str = DEFAULT_RULE,
) -> StepResult:
    """Algorithm 4 and the guard's motion: one feedback step (SPEC.md section 10).

    Parameters
    ----------
    ctx
        The plan's tracking context.
    state
        The state of the previous :class:`StepResult` (validated: see Raises).
    intruder
        x_I(t+), a point of P.
    dt
        Time step (> 0); the guard moves at most ``guard_speed * dt`` along the tree.
    guard_speed
        v_g >= 0; None means v' (unbounded when v' is).
    rule
        Which (pair, end) Algorithm 4 follows: ``"paper"`` (fastest approach) or
        ``"urgent"`` (least slack) or ``"margin"`` (the default); see :mod:`proute.tracking`.

    Returns
    -------
    StepResult

    Raises
    ------
    InvalidState
        Malformed state, another plan's fingerprint, edge or parameter out of range, or
        an intruder that moved farther than v_I dt since the state's position.
    OutsidePolygon
        If x_I(t+) is not in P.
    InvalidOption
        If dt or guard_speed is out of range.
    """
    if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
        raise InvalidOption(f"dt must be a positive number, got {dt!r}", field="dt")
    _check_speed(guard_speed)
    edge, t, x_prev, active, step = _parse_state(ctx, state)
    x_new = _intruder_point(ctx, intruder)
    _check_jump(ctx, x_prev, x_new, dt)
    speed = ctx.v_prime if guard_speed is None else float(guard_speed)
    budget = speed * dt
    if rule not in RULES:
        raise InvalidOption(f"rule must be one of {list(RULES)}, got {rule!r}", field="rule")
    if rule == "margin" and edge is not None:
        return _margin_step(ctx, edge, t, x_new, step, budget, speed)
    eps = ctx.env.eps
    moved = 0.0
    chosen: tuple[int, int] | None = None
    target: FloatArray | None = None
    reached = True
    # decision 6: a move that would cross a tree vertex stops there and selects again
    for _ in range(_MAX_HOPS):
        candidates = _candidate_pairs(ctx, edge, t)
        if rule == "paper":
            pick = _choose(ctx, candidates, x_prev, x_new, active if chosen is None else chosen)
        else:
            pick = _choose_urgent(ctx, candidates, x_prev, x_new, edge, t)
        if pick is None:
            break
        chosen = pick
        q, end = chosen
        s_guard = _path_coordinate(ctx, q, edge, t)
        distances = ctx.pocket_distances(x_new, ctx.pockets_of([q]))
        s_target = _target_coordinate(ctx, q, end, ctx.region_distance(q, end, distances))
        target = ctx.point(*_path_position(ctx, q, s_target))
        gap = s_target - s_guard
        left = budget - moved
        move = min(abs(gap), left) if math.isfinite(left) else abs(gap)
        s_new = s_guard + math.copysign(move, gap)
        crossing = _first_vertex_between(ctx.pair_cums[q], s_guard, s_new, eps)
        if crossing is not None:
            move = abs(crossing - s_guard)
            s_new = crossing
        reached = crossing is None and abs(s_target - s_new) <= eps
        if reached:
            s_new = s_target
        moved += move
        edge, t = _path_position(ctx, q, s_new)
        if crossing is None or move <= eps:
            break
    guard = ctx.point(edge, t)
    visible = ctx.sees(guard, x_new)
    state_out = _make_state(ctx, edge, t, x_new, chosen, step + 1)
    if chosen is None or target is None:
        return StepResult(_pair_of(guard), visible, _pair_of(guard), True, None, state_out)
    pair = ctx.pairs[chosen[0]]
    return StepResult(
        guard=_pair_of(guard),
        visible=visible,
        target=_pair_of(target),
        reached=reached,
        active_pair=(pair.i, pair.j),
        state=state_out,
        moved=moved,
    )


def _margin_step(
    ctx: TrackingContext,
    edge: int,
    t: float,
    x_new: FloatArray,
    step: int,
    budget: float,
    speed: float,
) -> StepResult:
    """One step of rule ``"margin"`` (decision 2): :func:`_margin_move`, then the result.

    Phi uses rho_g = v_g / v_I, the guard's real speed (v' by default): the constraint
    d_tree(x_g, core_e) <= rho_g d_e says that the guard reaches the core before the
    intruder reaches the region.
    """
    rho = speed / ctx.intruder_speed
    new_edge, new_t, moved, reached, binding, recovering = _margin_move(
        ctx, edge, t, x_new, budget, rho
    )
    guard = ctx.point(new_edge, new_t)
    state_out = _make_state(ctx, new_edge, new_t, x_new, binding, step + 1)
    pair = None if binding is None else ctx.pairs[binding[0]]
    return StepResult(
        guard=_pair_of(guard),
        visible=ctx.sees(guard, x_new),
        target=_pair_of(guard),
        reached=reached,
        active_pair=None if pair is None else (pair.i, pair.j),
        state=state_out,
        moved=moved,
        recovering=recovering,
    )
