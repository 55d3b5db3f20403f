"""Positions on the route and along pair paths (SPEC.md sections 6 and 10).

A guard position is a route point (edge, t); along pair path q it has the coordinate s,
its tree distance from p_i (:func:`_path_coordinate`, :func:`_path_position`). Here are
the candidate pairs through a position (decision 1 of :mod:`proute.tracking`),
Algorithm 4's target on a pair path (decisions 4 and 7), the first path vertex a move
passes (decision 6), tree distances between route points and moves along the tree
(recovery of rule ``"margin"``, decision 2).
"""

from __future__ import annotations

import bisect
import itertools
from collections.abc import Sequence

from proute.errors import InvalidState
from proute.tracking.context import TrackingContext


def _candidate_pairs(ctx: TrackingContext, edge: int | None, t: float) -> tuple[int, ...]:
    """Pair paths through the guard's position (decision 1 of :mod:`proute.tracking`)."""
    if edge is None:
        return ctx.vertex_pairs[0] if ctx.vertex_pairs else ()
    a, b = ctx.edge_ends[edge]
    length = ctx.edge_lengths[edge]
    if t * length <= ctx.env.eps:
        return ctx.vertex_pairs[a]
    if (1.0 - t) * length <= ctx.env.eps:
        return ctx.vertex_pairs[b]
    return ctx.edge_pairs[edge]


def _target_coordinate(ctx: TrackingContext, q: int, end: int, d_end: float) -> float:
    """Algorithm 4's target on pair path q for end ``end`` (decisions 4 and 7).

    At tree distance rho d_e beyond the end's core (a_e from p_e), clamped to the far
    end's core: s in [min(a_i, L - a_j), max(L - a_j, a_i)].
    """
    pair = ctx.pairs[q]
    length = pair.length
    a_i, a_j = pair.cores
    reach = 0.0 if d_end <= ctx.env.eps else ctx.rho * d_end
    if end == 0:
        return float(min(a_i + reach, max(length - a_j, a_i), length))
    return float(max(length - a_j - reach, min(a_i, length - a_j), 0.0))


def _first_vertex_between(
    cum: Sequence[float], s_from: float, s_to: float, eps: float
) -> float | None:
    """The first interior path vertex strictly passed when moving from s_from to s_to.

    A Python loop over ``cum`` (an array or :attr:`TrackingContext.pair_cums`' floats): a
    pair path has a handful of vertices, for which numpy's masks cost more than the
    comparisons (performance only; the same comparisons and the same min / max).
    """
    if abs(s_to - s_from) <= eps:
        return None
    inner = cum[1:-1]
    if s_to > s_from:
        lo, hi = s_from + eps, s_to - eps
        hits = [c for c in inner if c > lo and c < hi]
        return float(min(hits)) if hits else None
    lo, hi = s_to + eps, s_from - eps
    hits = [c for c in inner if c < hi and c > lo]
    return float(max(hits)) if hits else None


def _path_coordinate(ctx: TrackingContext, q: int, edge: int | None, t: float) -> float:
    """Tree distance from p_i of the guard, on pair path q (which passes through it)."""
    cum = ctx.pair_cums[q]  # pair q's cum as Python floats (same values)
    position = ctx.path_index[q]
    if edge is None:
        return 0.0
    a, b = ctx.edge_ends[edge]
    length = ctx.edge_lengths[edge]
    ka, kb = position.get(a), position.get(b)
    if ka is not None and kb is not None:
        return float(cum[ka] + (t if kb > ka else -t) * length)
    # the guard is at a vertex of the path on an edge off it (a branching vertex)
    if ka is not None:
        return cum[ka]
    if kb is not None:
        return cum[kb]
    raise InvalidState(f"pair path {q} does not pass through edge {edge}")  # not reachable


def _path_position(ctx: TrackingContext, q: int, s: float) -> tuple[int, float]:
    """(edge, t) of the point at tree distance s from p_i along pair path q."""
    pair = ctx.pairs[q]
    cum = ctx.pair_cums[q]  # pair.cum as Python floats: bisect_right = searchsorted(side="right")
    s = min(max(s, 0.0), cum[-1])
    k = bisect.bisect_right(cum, s) - 1
    k = min(max(k, 0), len(pair.vertices) - 2)
    a, b = pair.vertices[k], pair.vertices[k + 1]
    seg = cum[k + 1] - cum[k]
    frac = 0.0 if seg <= 0.0 else min(max((s - cum[k]) / seg, 0.0), 1.0)
    edge = ctx.edge_index(a, b)
    ea = ctx.edge_ends[edge][0]
    return edge, (frac if ea == a else 1.0 - frac)


def _tree_gap(ctx: TrackingContext, edge: int, t: float, goal_edge: int, goal_t: float) -> float:
    """Tree distance from the route point (edge, t) to the route point (goal_edge, goal_t)."""
    length = ctx.edge_lengths[edge]
    if goal_edge == edge:
        return abs(goal_t - t) * length
    a, b = ctx.edge_ends[edge]
    c, d = ctx.edge_ends[goal_edge]
    seg = ctx.edge_lengths[goal_edge]
    tree = ctx.tree_distance
    to_c = min(t * length + tree[a, c], (1.0 - t) * length + tree[b, c])
    to_d = min(t * length + tree[a, d], (1.0 - t) * length + tree[b, d])
    return float(min(to_c + goal_t * seg, to_d + (1.0 - goal_t) * seg))


def _move_toward(
    ctx: TrackingContext, edge: int, t: float, goal: tuple[int, float], budget: float
) -> tuple[int, float, float]:
    """Move along the tree from (edge, t) toward ``goal`` by at most ``budget``.

    Returns the new ``(edge, t)`` and the tree distance moved.
    """
    goal_edge, goal_t = goal
    legs: list[tuple[int, float, float]] = []  # (edge, t from, t to), in order
    if goal_edge == edge:
        legs.append((edge, t, goal_t))
    else:
        c, d = ctx.edge_ends[goal_edge]
        seg = ctx.edge_lengths[goal_edge]
        via_c = _tree_gap(ctx, edge, t, goal_edge, 0.0) + goal_t * seg
        via_d = _tree_gap(ctx, edge, t, goal_edge, 1.0) + (1.0 - goal_t) * seg
        entry, t_entry = (c, 0.0) if via_c <= via_d else (d, 1.0)
        a, b = ctx.edge_ends[edge]
        length = ctx.edge_lengths[edge]
        tree = ctx.tree_distance
        via_a = t * length + tree[a, entry]
        exit_vertex, t_exit = (a, 0.0) if via_a <= (1.0 - t) * length + tree[b, entry] else (b, 1.0)
        legs.append((edge, t, t_exit))
        path = ctx.route.index.path(exit_vertex, entry)
        for u, w in itertools.pairwise(path):
            e = ctx.edge_index(u, w)
            legs.append((e, 0.0, 1.0) if ctx.edge_ends[e][0] == u else (e, 1.0, 0.0))
        legs.append((goal_edge, t_entry, goal_t))
    left = budget
    moved = 0.0
    where = (edge, t)
    for e, t0, t1 in legs:
        span = abs(t1 - t0) * ctx.edge_lengths[e]
        if span <= left:
            left -= span
            moved += span
            where = (e, t1)
            continue
        frac = left / span if span > 0.0 else 0.0
        where = (e, t0 + (t1 - t0) * frac)
        moved += left
        break
    return where[0], where[1], moved
