"""Algorithm 3: the guard's start x_g(0) for the intruder's start x_I(0) (SPEC.md 10).

:func:`start_tracking` places the guard by rule ``"strict"`` (the paper's reachability
balls, :func:`_scan_strict`) or, when no route point meets it, rule ``"margin"``
(:func:`_scan_margin`, the margin Phi of decision 2 of :mod:`proute.tracking`); without
candidate pairs the guard never moves (:func:`_still_start`, decision 5).

Algorithm 3 (start) decisions
-----------------------------
The paper's condition (SPEC.md section 10) is d_tree(x_g, p_e) <= rho d_e(x_I(0)) for
*every* candidate pair and both ends. On many real plans (e.g. agplib randsimple-20-1 and
officelike simple_40_1, seed 1) no route point meets all of them for any intruder start:
the tree balls of two far-apart representatives with nearby regions do not meet. We
therefore try two rules in order and report the one used as ``start_rule`` of the
:class:`StepResult` (and in its ``to_dict()``, an extra key the API allows):

1. ``"strict"`` (the paper): every candidate pair, both ends. Among the feasible route
   points that see x_I(0) we take the one with the largest slack
   min_e (rho d_e - d_tree(x_g, p_e)) (evaluated on a fine grid of every feasible
   interval plus its ends), then the one nearest to x_I(0).
2. ``"margin"`` (ours), when no point meets rule 1: the route point that sees x_I(0)
   with the largest margin Phi of decision 2 (with v_g / v_I), then the nearest, if that
   margin is >= 0: for every reflex vertex one pair path through x_g meets its
   constraint, which implies LOS (decision 2) and is what the margin rule then keeps.
   Points off every pair path have Phi = -inf and are never chosen.

Otherwise :func:`start_tracking` raises :class:`NoFeasibleStart`: ``"visibility"`` when
no route point sees x_I(0), ``"reachability"`` (with the best point's shortfall) when
every one that does misses a constraint; the service answers 409. (The ``best_slack``
rule that used to place the guard anyway, outside every guarantee, lost LOS at step 1
against issue 13's adversary.) ``start_tracking(..., strict=True)`` keeps the paper's
behaviour (rule 1 only).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray

from proute.errors import NoFeasibleStart
from proute.geometry.visibility import grown_visibility_polygon
from proute.tracking.context import TrackingContext
from proute.tracking.pairs import _edge_parameters, _visible_pieces
from proute.tracking.paths import _candidate_pairs
from proute.tracking.rules import _margin_at
from proute.tracking.state import (
    StepResult,
    _check_speed,
    _intruder_point,
    _make_state,
    _pair_of,
)

__all__ = ["START_RULES", "start_tracking"]

FloatArray = NDArray[np.float64]


#: Grid points per feasible interval tried by Algorithm 3 (besides its ends).
_START_GRID = 16


#: Algorithm 3's rules, in the order tried (module docstring).
START_RULES = ("strict", "margin")


def start_tracking(
    ctx: TrackingContext,
    intruder: Any,
    *,
    guard_speed: float | None = None,
    strict: bool = False,
) -> StepResult:
    """Algorithm 3: the guard's start x_g(0) for the intruder's start x_I(0) (SPEC.md 10).

    x_g(0) is a route point that sees x_I(0) with d_tree(x_g, p_e) <= rho d(x_I(0),
    R'_ij(p_e)) for every candidate pair (i, j) and both ends e (rule ``"strict"``); when
    no route point meets that, rule ``"margin"`` (Phi >= 0; :mod:`proute.tracking.start`).
    The rule used is the result's ``start_rule``.

    Parameters
    ----------
    ctx
        The plan's tracking context.
    intruder
        x_I(0), a point of P.
    guard_speed
        v_g for rule ``"margin"``'s constraints (rho_g = v_g / v_I); None means v'.
    strict
        Only the paper's rule: raise instead of relaxing.

    Returns
    -------
    StepResult
        With ``reached = True``, ``target = guard``, ``start_rule`` and the initial state.

    Raises
    ------
    OutsidePolygon
        If x_I(0) is not in P.
    NoFeasibleStart
        If no route point sees x_I(0) (``constraint="visibility"``), or, with
        ``strict``, if no route point meets the paper's constraints (the message and
        ``constraint`` name the failing one).
    """
    _check_speed(guard_speed)
    x0 = _intruder_point(ctx, intruder)
    rho = None if guard_speed is None else float(guard_speed) / ctx.intruder_speed
    edge, t, start_rule = _feasible_start(ctx, x0, strict=strict, rho=rho)
    guard = ctx.point(edge, t)
    state = _make_state(ctx, edge, t, x0, None, 0)
    return StepResult(
        guard=_pair_of(guard),
        visible=ctx.sees(guard, x0),
        target=_pair_of(guard),
        reached=True,
        active_pair=None,
        state=state,
        start_rule=start_rule,
    )


#: (vertex of p_e, rho d(x_I(0), R'_ij(p_e))) for the two ends of a pair.
_EndRadii = tuple[tuple[int, float], tuple[int, float]]


def _end_radii(ctx: TrackingContext, x0: FloatArray) -> list[_EndRadii]:
    """Per candidate pair, both ends' representative vertex and ball radius."""
    rho = ctx.rho
    distances = ctx.pocket_distances(x0)
    out: list[_EndRadii] = []
    for q, pair in enumerate(ctx.pairs):
        ends = []
        for end, rep in ((0, pair.i), (1, pair.j)):
            d = ctx.region_distance(q, end, distances)  # inf for an empty region
            radius = 0.0 if d <= ctx.env.eps else rho * d
            ends.append((ctx.route.representatives[rep].vertex, radius))
        out.append((ends[0], ends[1]))
    return out


def _merge_radii(ends: Sequence[_EndRadii], pair_ids: Sequence[int]) -> dict[int, float]:
    """Per representative vertex: the least radius over the given pairs' ends."""
    radii: dict[int, float] = {}
    for q in pair_ids:
        for vertex, radius in ends[q]:
            radii[vertex] = min(radii.get(vertex, math.inf), radius)
    return radii


def _feasible_start(
    ctx: TrackingContext, x0: FloatArray, *, strict: bool = False, rho: float | None = None
) -> tuple[int | None, float, str]:
    """Algorithm 3's choice and the rule used (module docstring), or NoFeasibleStart.

    ``rho`` is v_g / v_I for rule ``"margin"`` (None: v' / v_I); rule ``"strict"`` is the
    paper's, with v'.
    """
    if rho is None:
        rho = ctx.rho
    env, route = ctx.env, ctx.route
    if len(route.edges) == 0:
        if not ctx.sees(route.vertices[0], x0):
            raise NoFeasibleStart(
                f"the route's only point {route.vertices[0].tolist()} does not see the "
                f"intruder at {x0.tolist()}",
                intruder=x0.tolist(),
                constraint="visibility",
            )
        return None, 0.0, "strict"
    if not ctx.pairs or ctx.v_prime == 0.0:  # decision 5: the guard never moves
        return (*_still_start(ctx, x0), "strict")
    ends = _end_radii(ctx, x0)
    radii = _merge_radii(ends, range(len(ctx.pairs)))
    vis = grown_visibility_polygon(env, x0)
    failure: NoFeasibleStart | None = None
    try:
        _check_balls_meet(ctx, radii)
    except NoFeasibleStart as exc:
        failure = exc
    if failure is None:
        best, feasible_somewhere = _scan_strict(ctx, x0, vis, radii)
        if best is not None:
            return best[2], best[3], "strict"
        if not feasible_somewhere:  # the balls meet (Helly) but no edge piece holds it
            failure = NoFeasibleStart(
                "the reachability constraints have no common route point",
                constraint="reachability",
            )
        else:
            failure = NoFeasibleStart(
                f"no route point that satisfies the reachability constraints "
                f"d_tree(x_g, p_i) <= (v'/v_I) d(x_I(0), R'_ij(p_i)) sees the intruder at "
                f"{x0.tolist()}",
                intruder=x0.tolist(),
                constraint="visibility",
            )
    if strict:
        raise failure
    found = _scan_margin(ctx, x0, vis, rho)
    if found is None:
        raise NoFeasibleStart(
            f"no route point sees the intruder at {x0.tolist()}",
            intruder=x0.tolist(),
            constraint="visibility",
        )
    phi, _, edge, t, binding = found
    if phi >= -env.eps:
        return edge, t, "margin"
    reps = ctx.route.representatives
    pair = served = None
    if binding is not None:
        pair = ctx.pairs[binding[0]]
        served = reps[pair.i if binding[1] == 0 else pair.j]
    raise NoFeasibleStart(
        f"no route point that sees the intruder at {x0.tolist()} can reach every "
        "representative before the intruder reaches its region "
        "(d_tree(x_g, p) <= (v_g/v_I) d(x_I(0), R'(p))): the best point "
        f"{_pair_of(ctx.point(edge, t))} misses by {-phi:.6g} for the representative of "
        f"reflex vertex {None if served is None else served.reflex_vertex}",
        intruder=x0.tolist(),
        constraint="reachability",
        margin=float(phi),
        pair=None if pair is None else [pair.i, pair.j],
    )


def _scan_margin(
    ctx: TrackingContext, x0: FloatArray, vis: Any, rho: float
) -> tuple[float, float, int, float, tuple[int, int] | None] | None:
    """Rule ``"margin"``: the route point that sees x_I(0) with the largest Phi.

    Phi is the margin of decision 2 of :mod:`proute.tracking`
    (:func:`~proute.tracking.kernels._margin_kernel`): a point where it is >= 0 meets, for
    every reflex vertex, the reachability constraint of at least one pair path through it,
    which is what the step keeps (and implies LOS: decision 2). Sampled on a grid of
    :data:`_START_GRID` + 2 points of each visible piece of every edge plus the point
    nearest to x_I(0); returns ``(phi, distance to x_I(0), edge, t, binding)``
    of the best (largest Phi, then nearest), or None when no route point sees x_I(0).
    """
    eps = ctx.env.eps
    best: tuple[float, float, int, float, tuple[int, int] | None] | None = None
    for e, (a, b) in enumerate(ctx.edge_ends):
        pa, pb = ctx.route.vertices[a], ctx.route.vertices[b]
        length = ctx.edge_lengths[e]
        nearest = _edge_parameters(x0[None, :], pa, pb)
        for t_lo, t_hi in _visible_pieces(vis, pa, pb, 0.0, 1.0):
            grid = np.unique(
                np.concatenate(
                    [np.linspace(t_lo, t_hi, _START_GRID + 2), np.clip(nearest, t_lo, t_hi)]
                )
            )
            for t in grid.tolist():
                point = pa + t * (pb - pa)
                if not ctx.sees(point, x0):
                    continue
                at_vertex = t * length <= eps or (1.0 - t) * length <= eps
                candidates = _candidate_pairs(ctx, e, t) if at_vertex else ctx.edge_pairs[e]
                d0 = ctx.pocket_distances(x0, ctx.pockets_of(candidates))
                phis, binds = _margin_at(ctx, e, np.array([t]), candidates, d0, rho)
                cand = (float(phis[0]), float(np.hypot(*(point - x0))), e, t, binds[0])
                if best is None or (-cand[0], cand[1]) < (-best[0], best[1]):
                    best = cand
    return best


def _still_start(ctx: TrackingContext, x0: FloatArray) -> tuple[int, float]:
    """Algorithm 3 without candidate pairs (decision 5 of :mod:`proute.tracking`).

    Nothing ever moves the guard, so its start is its position for ever: a route point in
    the kernel of P (it sees all of P, so x_I(0) too) when the route meets the kernel,
    the one nearest to x_I(0); otherwise, among the sampled route points that see x_I(0),
    the one that sees the largest area of P, then the nearest.
    """
    env, route = ctx.env, ctx.route
    kernel = _kernel(env.vertices)
    best: tuple[float, float, int, float] | None = None
    if not kernel.is_empty:
        grown = kernel.buffer(env.eps)
        for e, (a, b) in enumerate(route.edges.tolist()):
            pa, pb = route.vertices[a], route.vertices[b]
            for t_lo, t_hi in _visible_pieces(grown, pa, pb, 0.0, 1.0):
                t = float(np.clip(_edge_parameters(x0[None, :], pa, pb)[0], t_lo, t_hi))
                point = pa + t * (pb - pa)
                if not ctx.sees(point, x0):
                    continue
                cand = (0.0, float(np.hypot(*(point - x0))), e, t)
                if best is None or cand < best:
                    best = cand
    if best is None:
        for e, (a, b) in enumerate(route.edges.tolist()):
            pa, pb = route.vertices[a], route.vertices[b]
            for t in np.linspace(0.0, 1.0, _START_GRID + 2).tolist():
                point = pa + t * (pb - pa)
                if not ctx.sees(point, x0):
                    continue
                area = shapely.Polygon(env.visibility_polygon(point)).area
                cand = (-area, float(np.hypot(*(point - x0))), e, t)
                if best is None or cand < best:
                    best = cand
    if best is None:
        raise NoFeasibleStart(
            f"no route point sees the intruder at {x0.tolist()}",
            intruder=x0.tolist(),
            constraint="visibility",
        )
    return best[2], best[3]


def _kernel(vertices: FloatArray) -> Any:
    """The kernel of a simple polygon (the points that see all of it), maybe empty."""
    ring = np.asarray(vertices, dtype=float)
    x, y = ring[:, 0], ring[:, 1]
    ccw = float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y)) > 0
    lo, hi = ring.min(axis=0), ring.max(axis=0)
    span = float(max(hi - lo)) or 1.0
    out = shapely.box(*(lo - span), *(hi + span))
    for a, b in itertools.pairwise([*ring, ring[0]]):
        d = (b - a) if ccw else (a - b)
        norm = float(np.hypot(*d))
        if norm == 0.0:
            continue
        left = np.array([-d[1], d[0]]) / norm * 4.0 * span
        far = d / norm * 4.0 * span
        out = out.intersection(shapely.Polygon([a - far, a + far, a + far + left, a - far + left]))
        if out.is_empty:
            break
    return out


def _interval(
    ctx: TrackingContext, radii: Mapping[int, float], a: int, b: int, length: float
) -> tuple[float, float]:
    """The parameters of edge (a, b) within every tree ball (lo > hi: none)."""
    tol = ctx.env.eps
    lo, hi = 0.0, 1.0
    for vertex, radius in radii.items():
        da, db = ctx.tree_distance[a, vertex], ctx.tree_distance[b, vertex]
        if length <= tol:
            if min(da, db) > radius + tol:
                lo, hi = 1.0, 0.0
            continue
        if da <= db:
            hi = min(hi, (radius - da + tol) / length)
        else:
            lo = max(lo, 1.0 - (radius - db + tol) / length)
    return lo, hi


def _scan_strict(
    ctx: TrackingContext, x0: FloatArray, vis: Any, radii: Mapping[int, float]
) -> tuple[tuple[float, float, int, float] | None, bool]:
    """Rule ``"strict"``: the best (-slack, dist, edge, t) and whether any edge is feasible."""
    route = ctx.route
    best: tuple[float, float, int, float] | None = None
    feasible_somewhere = False
    for e, (a, b) in enumerate(route.edges.tolist()):
        length = float(route.edge_lengths[e])
        lo, hi = _interval(ctx, radii, a, b, length)
        if lo > hi:
            continue
        feasible_somewhere = True
        pa, pb = route.vertices[a], route.vertices[b]
        for t_lo, t_hi in _visible_pieces(vis, pa, pb, lo, hi):
            nearest = _edge_parameters(x0[None, :], pa, pb)
            grid = np.unique(
                np.clip(
                    np.concatenate(
                        [np.linspace(t_lo, t_hi, _START_GRID + 2), np.clip(nearest, t_lo, t_hi)]
                    ),
                    lo,
                    hi,
                )
            )
            for t in grid.tolist():
                point = pa + t * (pb - pa)
                if not ctx.sees(point, x0):
                    continue
                slack = _slack(ctx, radii, a, b, length, t)
                dist = float(np.hypot(*(point - x0)))
                cand = (-slack, dist, e, t)
                if best is None or cand < best:
                    best = cand
    return best, feasible_somewhere


def _check_balls_meet(ctx: TrackingContext, radii: Mapping[int, float]) -> None:
    """Tree balls meet iff they meet pairwise (subtrees of a tree are Helly, number 2)."""
    items = sorted(radii.items())
    reps = {r.vertex: k for k, r in enumerate(ctx.route.representatives)}
    for k, (va, ra) in enumerate(items):
        for vb, rb in items[k + 1 :]:
            gap = ctx.tree_distance[va, vb]
            if gap > ra + rb + ctx.env.eps:
                raise NoFeasibleStart(
                    f"representatives {reps.get(va)} and {reps.get(vb)} are {gap:.6g} apart "
                    f"along the route, but the guard must be within {ra:.6g} of the first "
                    f"and {rb:.6g} of the second ((v'/v_I) times the intruder's distance to "
                    "their regions)",
                    constraint="reachability",
                    representatives=[reps.get(va), reps.get(vb)],
                    tree_distance=float(gap),
                    radii=[float(ra), float(rb)],
                )


def _slack(
    ctx: TrackingContext, radii: Mapping[int, float], a: int, b: int, length: float, t: float
) -> float:
    if not radii:
        return math.inf
    best = math.inf
    for vertex, radius in radii.items():
        d = min(
            ctx.tree_distance[a, vertex] + t * length,
            ctx.tree_distance[b, vertex] + (1.0 - t) * length,
        )
        best = min(best, radius - d)
    return best
