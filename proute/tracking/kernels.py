"""The compiled (numba) kernels of a tracking step, and their warm-up (issue 6).

- :func:`_pocket_distances_kernel` (with :func:`_sight_row`): the region distances of
  SPEC.md section 5 (:meth:`~proute.tracking.TrackingContext.pocket_distances`), the
  compiled form of :func:`proute.tracking.distances.batched_distances`;
- :func:`_urgent_kernel` (with :func:`_row_slack`): rule ``"urgent"`` of Algorithm 4
  (:func:`proute.tracking.rules._choose_urgent`);
- :func:`_margin_kernel`: the margin Phi of rule ``"margin"`` (decision 2 of
  :mod:`proute.tracking`; :func:`proute.tracking.rules._margin_at`);
- :func:`warm_up`: compiles them (or loads them from numba's disk cache) before a first
  request.

The kernels take flat arrays and Python floats only, never a context, so this module
imports nothing of the package (it is the bottom of its import graph). numba caches
compiled code per source file (:mod:`proute.jit`, ``cache=True``).
"""

from __future__ import annotations

import math

import numpy as np

from proute.geometry.fan import warm_up as fan_warm_up
from proute.geometry.sight import grown_locate, grown_segment
from proute.jit import njit

__all__ = ["warm_up"]


@njit
def _sight_row(px, py, fixed, row, cx, cy, dx, dy, side, memo):  # type: ignore[no-untyped-def]
    """:func:`proute.geometry.sight.grown_segment` to ``fixed[row]``, memoised in ``memo``."""
    code = memo[row]
    if code == 2:
        code = grown_segment(px, py, fixed[row, 0], fixed[row, 1], cx, cy, dx, dy, side)
        memo[row] = code
    return code


@njit
def _pocket_distances_kernel(  # type: ignore[no-untyped-def]
    x0,
    x1,
    p,
    q,
    d,
    scale,
    fixed,
    slot_p,
    slot_q,
    reflex_slot,
    reach,
    rx,
    ry,
    rbx,
    rby,
    rax,
    ray,
    eps,
    cx,
    cy,
    dx,
    dy,
    inside,
):
    """:func:`~proute.tracking.distances.batched_distances` compiled: (decided, distances).

    The same IEEE operations per pocket on the same values (the projection's two-term
    dot product, the clipped foot, the ``==`` tests that let a foot reuse an end's
    answer, hypot legs, the tangent test of :meth:`GeodesicIndex._sight`, the minimum of
    ``|x - u| + R_c(u)`` over the seen first bends u), so the same floats; sight from x
    by :mod:`proute.geometry.fan`'s exact filter, each fixed target once. False (and no
    distances) as soon as a sight test is undecided or x is not decidedly inside the
    grown polygon: the caller then takes the batched form, where GEOS decides.
    ``inside`` pockets are 0 and cost nothing.
    """
    k = p.shape[0]
    legs = np.zeros(k)
    side = np.empty(cx.shape[0], np.int8)
    if grown_locate(x0, x1, cx, cy, dx, dy, side) != 1:
        return False, legs
    memo = np.full(fixed.shape[0], 2, np.int8)
    for m in range(k):
        if inside[m]:
            continue
        t = ((x0 - p[m, 0]) * d[m, 0] + (x1 - p[m, 1]) * d[m, 1]) / scale[m]
        if t < 0.0:
            t = 0.0
        elif t > 1.0:
            t = 1.0
        f0 = p[m, 0] + t * d[m, 0]
        f1 = p[m, 1] + t * d[m, 1]
        sp = _sight_row(x0, x1, fixed, slot_p[m], cx, cy, dx, dy, side, memo)
        sq = _sight_row(x0, x1, fixed, slot_q[m], cx, cy, dx, dy, side, memo)
        if f0 == p[m, 0] and f1 == p[m, 1]:
            sf = sp
        elif f0 == q[m, 0] and f1 == q[m, 1]:
            sf = sq
        else:
            sf = grown_segment(x0, x1, f0, f1, cx, cy, dx, dy, side)
        if sf < 0 or sp < 0 or sq < 0:
            return False, legs
        best = math.inf
        if sf == 1:
            best = math.hypot(f0 - x0, f1 - x1)
        if sp == 1:
            v = math.hypot(p[m, 0] - x0, p[m, 1] - x1)
            if v < best:
                best = v
        if sq == 1:
            v = math.hypot(q[m, 0] - x0, q[m, 1] - x1)
            if v < best:
                best = v
        legs[m] = best
    # tangent legs to reflex vertices (the first bends), then R_c beyond them
    r = rx.shape[0]
    any_leg = False
    via = np.full(k, math.inf)
    for u in range(r):
        ux = x0 - rx[u]
        uy = x1 - ry[u]
        s_before = ux * rby[u] - uy * rbx[u]
        s_after = ux * ray[u] - uy * rax[u]
        length = math.hypot(ux, uy)
        tol = eps * length
        if (s_before > tol and s_after < -tol) or (s_before < -tol and s_after > tol):
            continue  # not tangent: never a first bend
        slot = reflex_slot[u]
        if slot >= 0:
            code = _sight_row(x0, x1, fixed, slot, cx, cy, dx, dy, side, memo)
        else:
            code = grown_segment(x0, x1, rx[u], ry[u], cx, cy, dx, dy, side)
        if code < 0:
            return False, legs
        if code == 0:
            continue
        any_leg = True
        for m in range(k):
            v = length + reach[m, u]
            if v < via[m]:
                via[m] = v
    for m in range(k):
        if inside[m]:
            legs[m] = 0.0
        elif any_leg and via[m] < legs[m]:
            legs[m] = via[m]
    return True, legs


@njit
def _row_slack(after, t, length, eps, rho, base, step, core, far, end):  # type: ignore[no-untyped-def]
    """rho d_e - max(0, d_tree(x_g, core_e)) of one row of an urgent table.

    The table is :meth:`~proute.tracking.TrackingContext.urgent_table`'s.

    ``after`` is d_e(x_I(t+)) (finite); the guard's path coordinate is ``base`` (``step``
    0) or ``base + (+-t) length``, as :func:`~proute.tracking.paths._path_coordinate`
    computes it.
    """
    if step > 0:
        s_guard = base + t * length
    elif step < 0:
        s_guard = base + (-t) * length
    else:
        s_guard = base
    reach = 0.0 if after <= eps else rho * after
    gap = s_guard - core if end == 0 else far - s_guard
    return reach - (0.0 if 0.0 > gap else gap)


@njit
def _urgent_kernel(  # type: ignore[no-untyped-def]
    d_new, d_prev, t, length, eps, rho, pair, end, lo, hi, ids, core, far, base, step
):
    """The loop of :func:`~proute.tracking.rules._choose_urgent_reference` over flat rows.

    Row k: pair ``pair[k]``, end ``end[k]``, region pocket ids ``ids[lo[k]:hi[k]]``
    (empty: a one-ended pair's empty end), a_i ``core[k]``, L - a_j ``far[k]``, and the
    guard's path coordinate ``base[k]`` (``step[k] == 0``) or ``base[k] + (+-t) length``.
    A region's distance is Python's ``min`` over its pockets (the first, replaced by
    any smaller one). The key ``(slack, approach, pair, end)`` is compared as tuple
    ``<`` does: the first element that is not ``==`` decides.
    """
    found = False
    best_slack = 0.0
    best_approach = 0.0
    best_q = -1
    best_end = -1
    for k in range(pair.shape[0]):
        if lo[k] == hi[k]:
            continue  # the empty end of a one-ended pair
        after = d_new[ids[lo[k]]]
        before = d_prev[ids[lo[k]]]
        for m in range(lo[k] + 1, hi[k]):
            if d_new[ids[m]] < after:
                after = d_new[ids[m]]
            if d_prev[ids[m]] < before:
                before = d_prev[ids[m]]
        if math.isinf(after):
            continue
        slack = _row_slack(after, t, length, eps, rho, base[k], step[k], core[k], far[k], end[k])
        approach = after - before
        q = pair[k]
        e = end[k]
        if found:
            if slack != best_slack:
                if not slack < best_slack:
                    continue
            elif approach != best_approach:
                if not approach < best_approach:
                    continue
            elif q != best_q:
                if not q < best_q:
                    continue
            elif not e < best_end:
                continue
        found = True
        best_slack = slack
        best_approach = approach
        best_q = q
        best_end = e
    return found, best_q, best_end


@njit
def _margin_kernel(  # type: ignore[no-untyped-def]
    d_new, ts, length, eps, rho, n_vid, vid, pair, end, lo, hi, ids, core, far, base, step
):
    """Phi at each parameter of ``ts`` on one edge, and the row that attains it.

    Phi(x) = min over reflex vertices v of max over the rows (pair q, end e) of v of
    slack_qe(x) = rho d(x_I, R'_q(p_e)) - max(0, d_tree(x, core_e)), the rows of
    :meth:`~proute.tracking.TrackingContext.urgent_table` (same arithmetic as
    :func:`_urgent_kernel`).
    A row whose region is empty (a one-ended pair) gives v nothing to hide: +inf. No
    row at all gives +inf (the caller decides what an unconstrained point means).
    """
    out_phi = np.empty(ts.shape[0])
    out_row = np.empty(ts.shape[0], dtype=np.int64)
    best_v = np.empty(n_vid)
    arg_v = np.empty(n_vid, dtype=np.int64)
    for m in range(ts.shape[0]):
        t = ts[m]
        best_v[:] = -np.inf
        arg_v[:] = -1
        for k in range(pair.shape[0]):
            v = vid[k]
            if lo[k] == hi[k]:
                slack = np.inf  # the empty end of a one-ended pair: v hides nothing here
            else:
                after = d_new[ids[lo[k]]]
                for r in range(lo[k] + 1, hi[k]):
                    if d_new[ids[r]] < after:
                        after = d_new[ids[r]]
                if math.isinf(after):
                    slack = np.inf
                else:
                    slack = _row_slack(
                        after, t, length, eps, rho, base[k], step[k], core[k], far[k], end[k]
                    )
            if arg_v[v] < 0 or slack > best_v[v]:
                best_v[v] = slack
                arg_v[v] = k
        phi = np.inf
        row = -1
        for v in range(n_vid):
            if arg_v[v] >= 0 and (row < 0 or best_v[v] < phi):
                phi = best_v[v]
                row = arg_v[v]
        out_phi[m] = phi
        out_row[m] = row
    return out_phi, out_row


def warm_up() -> None:
    """Compile (or load from numba's cache) the step's kernels now, not on a first request.

    The line-of-sight fan (:func:`proute.geometry.fan.warm_up`), :func:`_urgent_kernel`,
    :func:`_margin_kernel` and :func:`_pocket_distances_kernel`, called with the argument
    types a step uses (C-contiguous, writable float64 and int64 arrays, Python floats), so
    no other
    specialisation is compiled later. A cold compile takes ~1.3 s (with the RRT's,
    :func:`proute.rrt.warm_up`); a cached one ~0.17 s.
    """
    fan_warm_up()
    floats = np.zeros(2)
    ints = np.zeros(2, dtype=np.int64)
    square = (np.array([0.0, 1.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0, 1.0]))
    edges = (*square, np.roll(square[0], -1), np.roll(square[1], -1))
    chord = np.array([[0.25, 0.5]])
    _pocket_distances_kernel(
        0.5,
        0.5,
        chord,
        chord + 0.25,
        np.full((1, 2), 0.25),
        np.ones(1),
        np.zeros((2, 2)),
        ints[:1],
        ints[:1] + 1,
        ints,
        np.zeros((1, 2)),
        *(floats,) * 6,
        1e-9,
        *edges,
        np.zeros(1, dtype=bool),
    )
    # one table row: pair, end, lo, hi, ids, core, far, base, step (urgent_table's layout)
    table = (ints, ints, ints, ints + 1, ints, floats, floats, floats, ints)
    _urgent_kernel(floats, floats, 0.5, 1.0, 1e-9, 1.0, *table)
    _margin_kernel(floats, floats, 1.0, 1e-9, 1.0, 1, ints * 0, *table)
