"""Algorithm 4's selection rules (SPEC.md section 10; decisions 2 and 3 of :mod:`proute.tracking`).

- ``"paper"``: the (pair, end) approached fastest, else the previous one (:func:`_choose`);
- ``"urgent"``: the (pair, end) with the least slack (:func:`_choose_urgent`, compiled;
  :func:`_choose_urgent_reference`, its loop form and test oracle);
- ``"margin"`` (the default): the reachable sampled route point with the largest margin
  Phi that sees the intruder (:func:`_margin_move`), recovering toward the nearest route
  point that sees it when none in reach does.

:func:`proute.tracking.step.track_step` applies them; Algorithm 3's rule ``"margin"``
(:mod:`proute.tracking.start`) evaluates Phi with :func:`_margin_at`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from proute.geometry.visibility import grown_visibility_polygon
from proute.tracking.context import TrackingContext
from proute.tracking.kernels import _margin_kernel, _urgent_kernel
from proute.tracking.pairs import _visible_pieces
from proute.tracking.paths import (
    _candidate_pairs,
    _move_toward,
    _path_coordinate,
    _tree_gap,
)

FloatArray = NDArray[np.float64]


def _choose(
    ctx: TrackingContext,
    candidates: Sequence[int],
    x_prev: FloatArray,
    x_new: FloatArray,
    active: tuple[int, int] | None,
) -> tuple[int, int] | None:
    """The active (pair, end): fastest approach, else the previous one (decisions 2-3)."""
    if not candidates:
        return None
    wanted = ctx.pockets_of(candidates)
    d_prev = ctx.pocket_distances(x_prev, wanted)
    d_new = ctx.pocket_distances(x_new, wanted)
    eps = ctx.env.eps
    best: tuple[float, float, int, int] | None = None
    for q in candidates:
        for end in (0, 1):
            before = ctx.region_distance(q, end, d_prev)
            after = ctx.region_distance(q, end, d_new)
            rate = before - after
            if rate > eps:
                key = (-rate, after, q, end)
                if best is None or key < best:
                    best = key
    if best is not None:
        return best[2], best[3]
    if active is not None and active[0] in candidates:
        return active
    return None


def _choose_urgent(
    ctx: TrackingContext,
    candidates: Sequence[int],
    x_prev: FloatArray,
    x_new: FloatArray,
    edge: int | None,
    t: float,
) -> tuple[int, int] | None:
    """The (pair, end) with the least slack rho d_e(x_I(t+)) - d_tree(x_g, p_e).

    Ties go to the faster approach, then to the lower (pair index, end). The slack is
    negative exactly when the guard is too far from p_e to reach it before the intruder
    reaches R'_ij(p_e), so this follows the most endangered constraint.

    :func:`_choose_urgent_reference` compiled (:func:`_urgent_kernel`, over the flat rows
    of :meth:`TrackingContext.urgent_table`): the same IEEE operations on the same values
    in the same order, hence the same choice (tests/test_tracking_vectorised.py checks it
    on every plan of tests/data/tracking_losses.json). Why: on the 40-vertex bench plan a
    step has ~110 candidate (pair, end) rows, and once the sight tests were compiled the
    Python loop over them had the largest self time of a step under cProfile (112 of 651
    ms over 1600 recorded steps; issue 6). An inlined Python loop (~0.6 us per candidate)
    and a numpy form (~40 us fixed) came before and are gone.
    """
    if not candidates:
        return None
    wanted = ctx.pockets_of(candidates)
    d_prev = ctx.pocket_distances(x_prev, wanted)
    d_new = ctx.pocket_distances(x_new, wanted)
    table = ctx.urgent_table(edge, tuple(candidates))
    length = 0.0 if edge is None else ctx.edge_lengths[edge]
    found, q, end = _urgent_kernel(d_new, d_prev, float(t), length, ctx.env.eps, ctx.rho, *table)
    return (int(q), int(end)) if found else None


def _choose_urgent_reference(
    ctx: TrackingContext,
    candidates: Sequence[int],
    x_prev: FloatArray,
    x_new: FloatArray,
    edge: int | None,
    t: float,
) -> tuple[int, int] | None:
    """Loop form of :func:`_choose_urgent`, kept as its test oracle.

    The (pair, end) with the least slack rho d_e(x_I(t+)) - d_tree(x_g, p_e).

    Ties go to the faster approach, then to the lower (pair index, end). The slack is
    negative exactly when the guard is too far from p_e to reach it before the intruder
    reaches R'_ij(p_e), so this follows the most endangered constraint.
    """
    if not candidates:
        return None
    wanted = ctx.pockets_of(candidates)
    d_prev = ctx.pocket_distances(x_prev, wanted)
    d_new = ctx.pocket_distances(x_new, wanted)
    eps = ctx.env.eps
    rho = ctx.rho
    best: tuple[float, float, int, int] | None = None
    for q in candidates:
        pair = ctx.pairs[q]
        s_guard = _path_coordinate(ctx, q, edge, t)
        for end in (0, 1):
            after = ctx.region_distance(q, end, d_new)
            if math.isinf(after):
                continue  # the empty end of a one-ended pair
            before = ctx.region_distance(q, end, d_prev)
            reach = 0.0 if after <= eps else rho * after
            a_i, a_j = pair.cores
            gap = s_guard - a_i if end == 0 else pair.length - a_j - s_guard
            key = (reach - max(gap, 0.0), after - before, q, end)
            if best is None or key < best:
                best = key
    return None if best is None else (best[2], best[3])


#: Sample points per reachable piece of the route in one :func:`_margin_move`.
_MARGIN_SAMPLES = 8


#: Pieces of route (edge parts) explored within one step's reach, at most.
_MAX_PIECES = 64


def _margin_at(
    ctx: TrackingContext,
    edge: int,
    ts: FloatArray,
    candidates: tuple[int, ...],
    d_new: FloatArray,
    rho: float,
) -> tuple[FloatArray, list[tuple[int, int] | None]]:
    """Phi and its binding (pair, end) at parameters ``ts`` of ``edge`` for ``candidates``.

    ``d_new`` holds :meth:`TrackingContext.pocket_distances` of x_I(t+) for (at least) the
    candidates' pockets. No candidate pair at all (a route piece that no pair path uses,
    when the plan has pairs) is ``-inf``: no constraint there means no argument that the
    guard sees the intruder, so such a point is never preferred to one on a pair path.
    """
    if not candidates:
        value = -math.inf if ctx.pairs else math.inf
        return np.full(len(ts), value), [None] * len(ts)
    table, vid = ctx.margin_table(edge, candidates)
    length = ctx.edge_lengths[edge]
    phi, rows = _margin_kernel(d_new, ts, length, ctx.env.eps, rho, ctx.n_served, vid, *table)
    pair, end = table[0], table[1]
    binding = [None if k < 0 else (int(pair[k]), int(end[k])) for k in rows.tolist()]
    return phi, binding


def _reachable_pieces(
    ctx: TrackingContext, edge: int, t: float, budget: float
) -> list[tuple[int, float, float, float]]:
    """Pieces ``(edge, t0, t1, d0)`` of the route within tree distance ``budget``.

    The point at parameter t0 is at tree distance d0 from the guard, t1 at
    d0 + |t1 - t0| L_edge; t0 is the guard itself or a tree vertex. Explored breadth
    first from the guard's edge through tree vertices, at most :data:`_MAX_PIECES`.
    """
    # the lookups bound once: the loop below reads them up to three times a piece
    edge_ends, edge_lengths, incident = ctx.edge_ends, ctx.edge_lengths, ctx.incident_edges
    a, b = edge_ends[edge]
    length = edge_lengths[edge]
    pieces: list[tuple[int, float, float, float]] = []
    frontier: list[tuple[int, float, int]] = []  # (vertex, its distance, edge arrived by)
    for vertex, to_end, t_end in ((a, t * length, 0.0), (b, (1.0 - t) * length, 1.0)):
        if length <= 0.0 or budget >= to_end:
            if to_end > 0.0:
                pieces.append((edge, t, t_end, 0.0))
            frontier.append((vertex, to_end, edge))
        else:
            pieces.append((edge, t, t + math.copysign(budget / length, t_end - t), 0.0))
    while frontier and len(pieces) < _MAX_PIECES:
        vertex, dist, came = frontier.pop(0)
        for nxt in incident[vertex]:
            if nxt == came or len(pieces) >= _MAX_PIECES:
                continue
            ea, eb = edge_ends[nxt]
            other, t0 = (eb, 0.0) if ea == vertex else (ea, 1.0)
            seg = edge_lengths[nxt]
            left = budget - dist
            if seg <= left:
                pieces.append((nxt, t0, 1.0 - t0, dist))
                frontier.append((other, dist + seg, nxt))
            elif left > 0.0:
                pieces.append((nxt, t0, t0 + math.copysign(left / seg, 0.5 - t0), dist))
    return pieces


def _margin_candidates(
    ctx: TrackingContext, edge: int, t: float, budget: float, x_new: FloatArray, rho: float
) -> list[tuple[float, float, int, float, tuple[int, int] | None]]:
    """Every sampled reachable point as ``(phi, tree distance, edge, t, binding)``.

    The first entry is the guard's own position (distance 0). Each piece of
    :func:`_reachable_pieces` contributes :data:`_MARGIN_SAMPLES` points evenly spaced
    up to its far end (which is included); a point within ``eps`` of a tree vertex is
    evaluated with the vertex's candidates (:func:`_candidate_pairs`). The region
    distances of x_I(t+) are computed once, for the union of the groups' pockets.
    """
    eps = ctx.env.eps
    # (edge, candidates, parameters, tree distances) per group of samples
    groups: list[tuple[int, tuple[int, ...], list[float], list[float]]] = [
        (edge, _candidate_pairs(ctx, edge, t), [t], [0.0])
    ]
    for e, t0, t1, d0 in _reachable_pieces(ctx, edge, t, budget):
        length = ctx.edge_lengths[e]
        a, b = ctx.edge_ends[e]
        inner: tuple[list[float], list[float]] = ([], [])
        for k in range(1, _MARGIN_SAMPLES + 1):
            te = t0 + (t1 - t0) * (k / _MARGIN_SAMPLES)
            dist = d0 + abs(te - t0) * length
            if te * length <= eps:
                groups.append((e, ctx.vertex_pairs[a], [te], [dist]))
            elif (1.0 - te) * length <= eps:
                groups.append((e, ctx.vertex_pairs[b], [te], [dist]))
            else:
                inner[0].append(te)
                inner[1].append(dist)
        if inner[0]:
            groups.append((e, ctx.edge_pairs[e], inner[0], inner[1]))
    wanted: set[int] = set()
    for _, candidates, _, _ in groups:
        wanted.update(ctx.pockets_of(candidates))
    d_new = ctx.pocket_distances(x_new, sorted(wanted))
    out: list[tuple[float, float, int, float, tuple[int, int] | None]] = []
    for e, candidates, ts, dists in groups:
        phis, binds = _margin_at(ctx, e, np.array(ts), candidates, d_new, rho)
        for value, dist, te, bind in zip(phis.tolist(), dists, ts, binds, strict=True):
            out.append((value, dist, e, te, bind))
    return out


def _margin_move(
    ctx: TrackingContext, edge: int, t: float, x_new: FloatArray, budget: float, rho: float
) -> tuple[int, float, float, bool, tuple[int, int] | None, bool]:
    """Rule ``"margin"`` (decision 2): ``(edge, t, moved, reached, binding, recovering)``.

    Among the sampled route points within tree distance ``budget`` (the guard's own
    position first) the guard goes to the one with the largest Phi (:func:`_margin_kernel`)
    that sees x_I(t+), ties to the shorter move. While its own position sees x_I(t+) it
    moves only for a gain of Phi of more than ``eps``. When no point in reach sees
    x_I(t+) it *recovers* (``recovering``): it moves toward the nearest route point that
    does (:func:`_nearest_seeing`). A guard off every pair path (Phi = -inf there) with no
    pair path point in reach moves toward the nearest vertex of one
    (:func:`_nearest_pair_point`). ``reached``: the move ended inside the reach (the guard
    is where it wanted to be), not on its boundary.
    """
    eps = ctx.env.eps
    found = _margin_candidates(ctx, edge, t, budget, x_new, rho)
    here_phi, here_bind = found[0][0], found[0][4]
    here_sees = ctx.sees(ctx.point(edge, t), x_new)
    order = sorted(range(1, len(found)), key=lambda k: (-found[k][0], found[k][1], k))
    for k in order:
        phi, dist, e, te, bind = found[k]
        if phi == -math.inf or (here_sees and not phi > here_phi + eps):
            break
        if ctx.sees(ctx.point(e, te), x_new):
            return e, te, dist, dist < budget - eps, bind, False
    goal: tuple[int, float] | None
    if here_sees:
        if here_phi > -math.inf:
            return edge, t, 0.0, True, here_bind, False
        goal = _nearest_pair_point(ctx, edge, t)
        recovering = False
    else:
        goal = _nearest_seeing(ctx, edge, t, x_new)
        recovering = True
    if goal is None:
        return edge, t, 0.0, True, here_bind, recovering
    e, te, moved = _move_toward(ctx, edge, t, goal, budget)
    return e, te, moved, moved < budget - eps, here_bind, recovering


def _nearest_pair_point(ctx: TrackingContext, edge: int, t: float) -> tuple[int, float] | None:
    """The route vertex on some pair path nearest (along the tree) to the guard."""
    best: tuple[float, int, float] | None = None
    for e, (a, b) in enumerate(ctx.edge_ends):
        for vertex, te in ((a, 0.0), (b, 1.0)):
            if ctx.vertex_pairs[vertex]:
                cand = (_tree_gap(ctx, edge, t, e, te), e, te)
                if best is None or cand < best:
                    best = cand
    return None if best is None else (best[1], best[2])


def _nearest_seeing(
    ctx: TrackingContext, edge: int, t: float, x: FloatArray
) -> tuple[int, float] | None:
    """The route point nearest (along the tree) to the guard that sees x, or None.

    The route's pieces inside Vis(x) (SPEC.md section 3; grown by 10 eps as in
    Algorithm 3), each piece's end nearest to the guard (the tree distance is linear
    along an edge away from the guard's own edge).
    """
    vis = grown_visibility_polygon(ctx.env, x)
    best: tuple[float, int, float] | None = None
    for e, (a, b) in enumerate(ctx.edge_ends):
        pa, pb = ctx.route.vertices[a], ctx.route.vertices[b]
        for t_lo, t_hi in _visible_pieces(vis, pa, pb, 0.0, 1.0):
            options = [t_lo, t_hi]
            if e == edge:
                options.append(min(max(t, t_lo), t_hi))
            for te in options:
                cand = (_tree_gap(ctx, edge, t, e, te), e, te)
                if best is None or cand < best:
                    best = cand
    return None if best is None else (best[1], best[2])
