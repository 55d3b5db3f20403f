"""Cuts, their pockets and the essential cuts: functions of the boundary (SPEC.md 1).

Issue 14: the cuts are computed from a :class:`~proute.geometry.core.Boundary` by
:func:`compute_cuts`, which *returns* the pockets' chain closures with the cuts (a
:class:`CutSet`) instead of storing them on the environment as a side effect;
:func:`essential_cuts` reads them from there. The facade
(:class:`~proute.geometry.Environment`) caches the :class:`CutSet` once per polygon.

Pocket inclusion: pocket j lies in pocket i iff j's trimmed chain (:func:`chain_core`)
lies in the closure of i's (:func:`chain_closure`: plus the walls on i's chord facing
i). Comparing the plain chains misses equal and nested regions when cuts run along
collinear walls (SPEC.md: the ray runs on to where it leaves P).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

# _chain_inner_kernel: the core's compiled chain walk, which the cuts' compiled pass
# calls from inside its own kernel (a package-internal name, not API)
from proute.geometry.core import Boundary, Pocket, _chain_inner_kernel
from proute.jit import njit

__all__ = [
    "Cut",
    "CutKind",
    "CutSet",
    "chain_closure",
    "chain_contains",
    "chain_core",
    "compute_cuts",
    "essential_cuts",
]

FloatArray = NDArray[np.float64]
CutKind = Literal["forward", "backward"]


@dataclass(frozen=True, eq=False)
class Cut:
    """A cut C+(v) or C-(v) of a reflex vertex (SPEC.md section 1).

    Attributes
    ----------
    index
        Position in :attr:`Environment.cuts`.
    vertex
        Index of the reflex vertex v.
    kind
        ``"forward"`` (extends edge (u, v)) or ``"backward"`` (extends edge (w, v)).
    segment
        (2, 2) array ``[v, h]``.
    hit
        Boundary location of h as ``edge_index + parameter``.
    pocket
        The side of the chord that holds the extended edge.
    """

    index: int
    vertex: int
    kind: CutKind
    segment: FloatArray
    hit: float
    pocket: Pocket

    @property
    def length(self) -> float:
        """Euclidean length of the cut."""
        return float(np.hypot(*(self.segment[1] - self.segment[0])))


@dataclass(frozen=True, eq=False)
class CutSet:
    """Every cut of a polygon with its pocket's chain closure (what pocket inclusion needs).

    Attributes
    ----------
    cuts
        Every cut C+(v), C-(v) of every reflex vertex, in (vertex, kind) order.
    closures
        ``closures[i]``: :func:`chain_closure` of ``cuts[i]``'s trimmed chain, as
        (start, end) arc positions.
    pocket_bounds, closure_bounds
        The same as (c, 2) arrays: the pockets' (start, end) and ``closures`` (what
        :func:`essential_cuts` reads; None: built from the tuples).
    """

    cuts: tuple[Cut, ...]
    closures: tuple[tuple[float, float], ...]
    pocket_bounds: FloatArray | None = None
    closure_bounds: FloatArray | None = None


def compute_cuts(boundary: Boundary) -> CutSet:
    """Every cut C+(v), C-(v) of every reflex vertex, with the chain closures (SPEC.md 1).

    Parameters
    ----------
    boundary
        The polygon.

    Returns
    -------
    The :class:`CutSet`: cuts in (vertex, kind) order, pockets trimmed by
    :func:`chain_core`, and each pocket's :func:`chain_closure`.
    """
    # the rays first (RayShooter.shoot_many, one compiled pass), then every cut's chain,
    # trimmed chain, closure and ring in one compiled pass (_cut_chains_kernel, the same
    # operations as chain_core, chain_closure and make_pocket, which stay for a cut it
    # cannot decide exactly): per-cut Python was most of the cuts' time (issue 15)
    reflex = np.asarray(boundary.reflex_vertices, dtype=np.int64)
    if reflex.size == 0:
        return CutSet((), ())
    verts = boundary.vertices
    v = verts[reflex]
    # per reflex vertex: forward (extends (u, v), pocket left of v -> h), then backward
    # (extends (w, v), pocket right)
    origins = np.repeat(v, 2, axis=0)
    directions = np.empty_like(origins)
    directions[0::2] = v - verts[reflex - 1]
    directions[1::2] = v - verts[(reflex + 1) % boundary.n]
    ks = np.repeat(reflex, 2)
    forward = np.tile(np.array([True, False]), reflex.size)
    points, wheres, ends = boundary.ray_exits(origins, directions, np.where(forward, 1, -1))
    if not ends.all():  # a reflex vertex always has interior ahead of both edges
        i = int(np.argmin(ends))
        name = "forward" if forward[i] else "backward"
        raise RuntimeError(f"cut ray of reflex vertex {ks[i]} ({name}) leaves P at once")
    core, closure, ring_start, rings, ok = _cut_chains_kernel(
        boundary.cumulative,
        boundary.vertices,
        boundary.edge_lengths,
        boundary.perimeter,
        boundary.eps,
        ks,
        forward,
        points,
        wheres,
    )
    # one (c, 2, 2) array of segments [v, h] (and one of chords) whose rows the cuts
    # hold: read-only views instead of two np.vstack per cut
    segments = np.stack([origins, points], axis=1)
    chords = segments.copy()
    for array in (segments, chords, rings):
        array.setflags(write=False)
    out: list[Cut] = []
    chains = closure.tolist()
    bounds = core.tolist()
    ring_bounds = ring_start.tolist()
    rows = zip(
        ks.tolist(), forward.tolist(), wheres.tolist(), ok.tolist(), segments, chords, strict=True
    )
    for i, (k, is_forward, where, fine, segment, chord) in enumerate(rows):
        kind: CutKind = "forward" if is_forward else "backward"
        if fine:
            start, end = bounds[i]
            ring = rings[ring_bounds[i] : ring_bounds[i + 1]]
            fields = {"start": start, "end": end, "chord": chord, "ring": ring}
            pocket = _frozen(Pocket, fields)
        else:
            pocket, chains[i] = _pocket_by_methods(boundary, k, kind, where, segment)
            bounds[i] = [pocket.start, pocket.end]
        fields = {
            "index": i,
            "vertex": k,
            "kind": kind,
            "segment": segment,
            "hit": where,
            "pocket": pocket,
        }
        out.append(_frozen(Cut, fields))
    return CutSet(
        tuple(out),
        tuple((s, e) for s, e in chains),
        np.array(bounds, dtype=float).reshape(-1, 2),
        np.array(chains, dtype=float).reshape(-1, 2),
    )


def _frozen(cls: type[Any], fields: dict[str, Any]) -> Any:
    """An instance of the frozen dataclass ``cls`` with ``fields``, without its __init__.

    Its generated __init__ sets each field through ``object.__setattr__`` (~2 us for a
    :class:`Cut`); a thousand cuts and pockets made that a few ms of the cuts (issue
    15). The instance is the same: ``fields`` must be exactly the class's fields.
    """
    instance = object.__new__(cls)
    object.__setattr__(instance, "__dict__", fields)
    return instance


def _pocket_by_methods(
    boundary: Boundary, k: int, kind: CutKind, where: float, segment: FloatArray
) -> tuple[Pocket, tuple[float, float]]:
    """(pocket, chain closure) of one cut by chain_core, chain_closure and make_pocket:
    for the cuts :func:`_cut_chains_kernel` cannot decide exactly."""
    v, point = segment
    s_v = float(boundary.cumulative[k])
    s_h = boundary.arc_position(where)
    # forward: pocket holds u, chain from h CCW to v; backward: holds w, chain from v
    # CCW to h
    chain = (s_h, s_v) if kind == "forward" else (s_v, s_h)
    trimmed = chain_core(boundary, *chain, [v, point])
    side = 1 if kind == "forward" else -1
    closure = chain_closure(boundary, *trimmed, [v, point], side)
    return boundary.make_pocket(*trimmed, [v, point]), closure


def essential_cuts(boundary: Boundary, cut_set: CutSet) -> tuple[Cut, ...]:
    """Cuts whose pocket contains no other cut's pocket (SPEC.md section 1).

    Identical pockets keep one cut, the lowest (vertex, kind) index. Inclusion as in
    the module docstring (trimmed chains against the closures of ``cut_set``).
    """
    cuts = cut_set.cuts
    if not cuts:
        return ()
    pockets = cut_set.pocket_bounds
    if pockets is None:
        pockets = np.array([(c.pocket.start, c.pocket.end) for c in cuts])
    outer = cut_set.closure_bounds
    if outer is None:
        outer = np.array(cut_set.closures)
    dominated = _dominated_kernel(
        outer[:, 0], outer[:, 1], pockets[:, 0], pockets[:, 1], boundary.perimeter, boundary.eps
    )
    return tuple(c for c, d in zip(cuts, dominated.tolist(), strict=True) if not d)


# ------------------------------------------------------------------ chains of P
def chain_contains(boundary: Boundary, outer: Pocket, inner: Pocket) -> bool:
    """Whether ``inner``'s chain lies within ``outer``'s chain (pocket inclusion)."""
    return bool(
        _chain_inclusion(
            np.array([outer.start]),
            np.array([outer.end]),
            np.array([inner.start]),
            np.array([inner.end]),
            boundary.perimeter,
            boundary.eps,
        )[0, 0]
    )


def chain_core(boundary: Boundary, start: float, end: float, chord: Any) -> tuple[float, float]:
    """The chain ``[start, end]`` without its end pieces on the chord's line.

    A cut that runs along a collinear wall to where it leaves P (see
    :func:`predicates.ray_exit`) leaves boundary pieces on the chord's line at the
    ends of its pocket's chain: they add nothing to the region but make its ring
    fold back on itself and make equal regions have different intervals (the two
    cuts closing a room in a floor plan). Dropping them fixes both.

    Parameters
    ----------
    start, end
        CCW chain as arc positions; its endpoints are the chord's endpoints.
    chord
        (2, 2) chord endpoints.

    Returns
    -------
    (start, end) of the trimmed chain as arc positions.
    """
    chord_arr = np.asarray(chord, dtype=float).reshape(2, 2)
    d = chord_arr[1] - chord_arr[0]
    norm = float(np.hypot(*d))
    length = boundary.chain_length(start, end)
    inner = boundary._chain_inner(start, length)
    if norm <= boundary.eps or inner.size == 0:
        return float(start % boundary.perimeter), float(end % boundary.perimeter)
    # the chain's endpoints lie on the chord, so a run of on-line vertices at either
    # end means the boundary runs along the chord's line there (compiled: only the
    # runs are tested, not the whole chain)
    lo, hi = _on_line_runs(
        boundary.vertices,
        inner,
        float(chord_arr[0, 0]),
        float(chord_arr[0, 1]),
        float(d[0]),
        float(d[1]),
        boundary.eps * norm,
    )
    new_start = float(boundary.cumulative[inner[lo - 1]]) if lo > 0 else start
    new_end = float(boundary.cumulative[inner[hi]]) if hi < inner.size else end
    return float(new_start % boundary.perimeter), float(new_end % boundary.perimeter)


def chain_closure(
    boundary: Boundary, start: float, end: float, chord: Any, side: int
) -> tuple[float, float]:
    """The trimmed chain extended by the walls on the chord that face the region.

    Where a cut runs along a wall whose interior side is the region's side, the
    wall bounds the region (through the chord) even when it belongs to the other
    chain. Pocket j lies in pocket i iff j's :func:`chain_core` lies in this
    closure of i's chain.

    Parameters
    ----------
    start, end
        The trimmed chain (:func:`chain_core`) as arc positions.
    chord
        (2, 2) chord endpoints [v, h].
    side
        +1 when the region is left of v -> h (forward cuts), -1 when right.
    """
    chord_arr = np.asarray(chord, dtype=float).reshape(2, 2)
    d = chord_arr[1] - chord_arr[0]
    norm = float(np.hypot(*d))
    if norm <= boundary.eps:
        return start, end

    def on_line(k: int) -> bool:
        rel = boundary.vertices[k] - chord_arr[0]
        return abs(float(d[0] * rel[1] - d[1] * rel[0])) <= boundary.eps * norm

    def walk(s: float, step: int) -> float:
        # the vertex nearest to s along the boundary where it is within eps (compiled:
        # np.argmin of |(cumulative - s + half) % perimeter - half|, the same operations)
        k, gap = _vertex_within_kernel(
            boundary.cumulative, float(s), boundary.perimeter, boundary.eps
        )
        if gap > boundary.eps:
            return s  # inside an edge: no wall starts here
        for _ in range(boundary.n):
            nk = (k + step) % boundary.n
            if not on_line(nk):
                break
            # a CCW edge has P on its left: it faces the region iff it runs along
            # v -> h for a region on the left, against it for one on the right
            direction = boundary.vertices[nk] - boundary.vertices[k]
            if step * side * float(direction @ d) <= 0.0:
                break
            k = nk
        return float(boundary.cumulative[k])

    return walk(start, -1), walk(end, +1)


def _chain_inclusion(
    outer_start: FloatArray,
    outer_end: FloatArray,
    inner_start: FloatArray,
    inner_end: FloatArray,
    perimeter: float,
    eps: float,
) -> NDArray[np.bool_]:
    """``out[i, j]``: chain j (inner) lies within chain i (outer), CCW intervals.

    Positions are arc positions modulo ``perimeter``; ``eps`` is a length tolerance.
    """
    length = (outer_end - outer_start) % perimeter  # (i,)
    off0 = (inner_start[None, :] - outer_start[:, None]) % perimeter
    off1 = (inner_end[None, :] - outer_start[:, None]) % perimeter
    off0 = np.where(off0 > perimeter - eps, off0 - perimeter, off0)
    inner_len = ((inner_end - inner_start) % perimeter)[None, :]
    return (off0 >= -eps) & (off0 + inner_len <= length[:, None] + eps) & (off1 >= -eps)


@njit
def _chain_inclusion_one(os_i, oe_i, s_j, e_j, perimeter, eps):  # type: ignore[no-untyped-def]
    """:func:`_chain_inclusion`'s entry (i, j), the same operations on scalars."""
    length = (oe_i - os_i) % perimeter
    off0 = (s_j - os_i) % perimeter
    off1 = (e_j - os_i) % perimeter
    if off0 > perimeter - eps:
        off0 = off0 - perimeter
    inner_len = (e_j - s_j) % perimeter
    return off0 >= -eps and off0 + inner_len <= length + eps and off1 >= -eps


@njit
def _dominated_kernel(outer_start, outer_end, inner_start, inner_end, perimeter, eps):  # type: ignore[no-untyped-def]
    """Per cut i: its pocket strictly contains another, or equals one of lower index.

    ``inc[i, j]`` = :func:`_chain_inclusion` (pocket j inside pocket i); i is dominated
    when some j != i has ``inc[i, j]`` and not ``inc[j, i]`` (strict), or both with j < i
    (an equal pocket of lower index). The numpy form built the whole (c, c) matrix; this
    stops at the first witness (issue 15).
    """
    c = outer_start.shape[0]
    out = np.zeros(c, np.bool_)
    for i in range(c):
        for j in range(c):
            if j == i:
                continue
            if not _chain_inclusion_one(
                outer_start[i], outer_end[i], inner_start[j], inner_end[j], perimeter, eps
            ):
                continue
            back = _chain_inclusion_one(
                outer_start[j], outer_end[j], inner_start[i], inner_end[i], perimeter, eps
            )
            if not back or j < i:
                out[i] = True
                break
    return out


@njit
def _nearest_vertex_kernel(cumulative, s, perimeter):  # type: ignore[no-untyped-def]
    """First argmin over vertices of |(cumulative - s + half) % perimeter - half|, and it."""
    half = 0.5 * perimeter
    best = 0
    best_gap = np.inf
    for k in range(cumulative.shape[0] - 1):
        gap = abs((cumulative[k] - s + half) % perimeter - half)
        if gap < best_gap:
            best = k
            best_gap = gap
    return best, best_gap


@njit
def _vertex_within_kernel(cumulative, s, perimeter, eps):  # type: ignore[no-untyped-def]
    """:func:`_nearest_vertex_kernel`'s answer where its gap is at most eps; else a gap > eps.

    That is all chain_closure's walk asks (a gap above eps: s lies inside an edge), and
    only the vertices within a few eps of s along the boundary can have a gap that small:
    a bisection finds them, and the same expression ranks them (lowest index on a
    tie), in O(log n) instead of O(n) per cut (issue 15). The window 4 eps +
    1e-12 perimeter exceeds eps by far more than the gap's rounding.
    """
    n = cumulative.shape[0] - 1
    if not (0.0 <= s < perimeter):
        return _nearest_vertex_kernel(cumulative, s, perimeter)
    window = 4.0 * eps + 1e-12 * perimeter
    lo = 0
    hi = n
    while lo < hi:  # first vertex with cumulative >= s (n: none)
        mid = (lo + hi) // 2
        if cumulative[mid] >= s:
            hi = mid
        else:
            lo = mid + 1
    half = 0.5 * perimeter
    best = -1
    best_gap = np.inf
    for step in (1, -1):
        j = lo if step == 1 else lo - 1
        for _ in range(n):
            k = j % n
            ahead = cumulative[k] - s if step == 1 else s - cumulative[k]
            if ahead < 0.0:
                ahead += perimeter  # wrapped through vertex 0
            if ahead > window:
                break
            gap = abs((cumulative[k] - s + half) % perimeter - half)
            if gap < best_gap or (gap == best_gap and k < best):
                best = k
                best_gap = gap
            j += step
    if best < 0:
        return lo % n, np.inf
    return best, best_gap


@njit
def _on_line_runs(vertices, inner, x0, y0, d0, d1, tol):  # type: ignore[no-untyped-def]
    """(lo, hi): inner[:lo] and inner[hi:] are the runs of vertices on the line through
    (x0, y0) along d, ``|cross2(d, v - (x0, y0))| <= tol`` (chain_core)."""
    m = inner.shape[0]
    lo = 0
    while lo < m:
        v = inner[lo]
        if not abs(d0 * (vertices[v, 1] - y0) - d1 * (vertices[v, 0] - x0)) <= tol:
            break
        lo += 1
    hi = m
    while hi > lo:
        v = inner[hi - 1]
        if not abs(d0 * (vertices[v, 1] - y0) - d1 * (vertices[v, 0] - x0)) <= tol:
            break
        hi -= 1
    return lo, hi


@njit
def _walk_kernel(cumulative, vertices, perimeter, eps, s, step, side, c0x, c0y, d0, d1, tol):  # type: ignore[no-untyped-def]
    """chain_closure's ``walk`` (ok False when a dot product's sign is
    within rounding of 0: the numpy form decides then)."""
    n = vertices.shape[0]
    k, gap = _vertex_within_kernel(cumulative, s, perimeter, eps)
    if gap > eps:
        return s, True
    for _ in range(n):
        nk = (k + step) % n
        rx = vertices[nk, 0] - c0x
        ry = vertices[nk, 1] - c0y
        if not abs(d0 * ry - d1 * rx) <= tol:
            break
        ux = vertices[nk, 0] - vertices[k, 0]
        uy = vertices[nk, 1] - vertices[k, 1]
        a = ux * d0
        b = uy * d1
        dot = a + b
        if abs(dot) <= 1e-12 * (abs(a) + abs(b)):
            return s, False  # numpy's dot (BLAS, maybe fused) decides the sign
        if step * side * dot <= 0.0:
            break
        k = nk
    return cumulative[k], True


@njit
def _point_at_kernel(cumulative, vertices, edge_lengths, perimeter, s):  # type: ignore[no-untyped-def]
    """Boundary.point_at: (x, y) of arc position s (searchsorted right, minus 1)."""
    n = vertices.shape[0]
    s = s % perimeter
    lo = 0
    hi = cumulative.shape[0]
    while lo < hi:  # first index with cumulative > s
        mid = (lo + hi) // 2
        if cumulative[mid] > s:
            hi = mid
        else:
            lo = mid + 1
    k = min(max(lo - 1, 0), n - 1)
    frac = (s - cumulative[k]) / edge_lengths[k]
    nxt = (k + 1) % n
    x = vertices[k, 0] + frac * (vertices[nxt, 0] - vertices[k, 0])
    y = vertices[k, 1] + frac * (vertices[nxt, 1] - vertices[k, 1])
    return x, y


@njit
def _cut_chains_kernel(
    cumulative, vertices, edge_lengths, perimeter, eps, ks, forward, hits, wheres
):  # type: ignore[no-untyped-def]
    """Per cut: the trimmed chain (chain_core), its closure (chain_closure) and the
    pocket's ring (make_pocket), with those functions' operations (compute_cuts).

    Returns (core (c, 2), closure (c, 2), ring offsets (c + 1,), rings (R, 2), ok (c,));
    a cut with ok False (a tie in the chain's order or a dot product's sign within
    rounding of 0) is left to the methods.
    """
    c = ks.shape[0]
    n = vertices.shape[0]
    core = np.empty((c, 2))
    closure = np.empty((c, 2))
    ok = np.ones(c, np.bool_)
    sizes = np.zeros(c + 1, np.int64)
    inners = []
    for i in range(c):
        k = ks[i]
        vx = vertices[k, 0]
        vy = vertices[k, 1]
        d0 = hits[i, 0] - vx
        d1 = hits[i, 1] - vy
        norm = math.hypot(d0, d1)  # C's hypot, as np.hypot
        where = wheres[i]
        k2 = math.floor(where) % n
        frac = where - math.floor(where)
        s_h = cumulative[k2] + frac * edge_lengths[k2]
        s_v = cumulative[k]
        start, end = (s_h, s_v) if forward[i] else (s_v, s_h)
        # chain_core
        length = (end - start) % perimeter
        inner, fine = _chain_inner_kernel(cumulative, start, length, eps, perimeter)
        if not fine:
            ok[i] = False
            inners.append(inner)
            continue
        if norm <= eps or inner.shape[0] == 0:
            c_s = start % perimeter
            c_e = end % perimeter
        else:
            lo, hi = _on_line_runs(vertices, inner, vx, vy, d0, d1, eps * norm)
            new_start = cumulative[inner[lo - 1]] if lo > 0 else start
            new_end = cumulative[inner[hi]] if hi < inner.shape[0] else end
            c_s = new_start % perimeter
            c_e = new_end % perimeter
        core[i, 0] = c_s % perimeter  # make_pocket's start % perimeter
        core[i, 1] = c_e % perimeter
        # chain_closure
        if norm <= eps:
            closure[i, 0] = c_s
            closure[i, 1] = c_e
        else:
            side = 1 if forward[i] else -1
            w0, f0 = _walk_kernel(
                cumulative, vertices, perimeter, eps, c_s, -1, side, vx, vy, d0, d1, eps * norm
            )
            w1, f1 = _walk_kernel(
                cumulative, vertices, perimeter, eps, c_e, 1, side, vx, vy, d0, d1, eps * norm
            )
            closure[i, 0] = w0
            closure[i, 1] = w1
            if not (f0 and f1):
                ok[i] = False
        # make_pocket's ring: chain_ring(c_s, c_e)
        ring_inner, fine = _chain_inner_kernel(
            cumulative, c_s, (c_e - c_s) % perimeter, eps, perimeter
        )
        if not fine:
            ok[i] = False
        inners.append(ring_inner)
        sizes[i + 1] = ring_inner.shape[0] + 2
    offsets = np.cumsum(sizes)
    rings = np.empty((offsets[c], 2))
    for i in range(c):
        if not ok[i]:
            continue
        o = offsets[i]
        x, y = _point_at_kernel(cumulative, vertices, edge_lengths, perimeter, core[i, 0])
        rings[o, 0] = x
        rings[o, 1] = y
        ring_inner = inners[i]
        for j in range(ring_inner.shape[0]):
            rings[o + 1 + j, 0] = vertices[ring_inner[j], 0]
            rings[o + 1 + j, 1] = vertices[ring_inner[j], 1]
        x, y = _point_at_kernel(cumulative, vertices, edge_lengths, perimeter, core[i, 1])
        last = o + 1 + ring_inner.shape[0]
        rings[last, 0] = x
        rings[last, 1] = y
    return core, closure, offsets, rings, ok
