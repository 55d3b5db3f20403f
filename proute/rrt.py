"""Algorithm 1: an RRT grown until it touches every essential cut (SPEC.md section 8).

Errata applied (SPEC.md section 8): the standard Steer rule with step ``c_r``, the
containment test is on the segment actually added, and a segment that crosses unvisited
essential cuts is cut at the first crossing, which becomes that cut's coverage point.

Ours, not the paper's: an optional goal bias ``beta`` (probability of sampling a uniform
point of a random unvisited essential cut); ``beta = 0`` is the paper's baseline.

Defaults (chosen with ``bench/plan.py``, see the constants below): the planner's default
step and goal bias are :data:`DEFAULT_STEP_FRACTION` and :data:`DEFAULT_GOAL_BIAS`.

The planner sees P only through :class:`ValidityChecker` (OMPL's habit), so the checker
can be swapped or sped up without touching the algorithm.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import shapely
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from proute.cut_paths import connect_open_cuts
from proute.cut_paths import cuts_through as _cuts_through
from proute.errors import InvalidOption
from proute.geometry import Environment
from proute.geometry.predicates import cross2, point_segment_distance
from proute.jit import njit
from proute.route import Route

__all__ = [
    "DEFAULT_GOAL_BIAS",
    "DEFAULT_STEP_FRACTION",
    "ExtensionResult",
    "RRTOptions",
    "RRTResult",
    "ValidityChecker",
    "default_step",
    "extend_to_regions",
    "grow_rrt",
    "warm_up",
]

FloatArray = NDArray[np.float64]

#: Upper bound of the default Steer step c_r as a fraction of diam(P) (bench/plan.py).
DEFAULT_STEP_FRACTION = 0.05
#: The default c_r is this multiple of the median clearance of interior points, clipped
#: to [diam/400, DEFAULT_STEP_FRACTION * diam]: a fixed fraction of diam makes almost
#: every step cross a wall in polygons with narrow corridors (measured: 19 vertices in
#: 3000 iterations on a 1000-vertex AGPLIB polygon at diam/20).
DEFAULT_STEP_CLEARANCES = 3.0
#: Blocked steps are discarded by default, as in the paper. bench/rrt_defaults.py (16
#: shared polygons up to 150 vertices x 5 seeds, all runs successful) measured the
#: geometric-mean iterations relative to the paper's configuration: truncation 1.35x
#: (beta = 0) and 0.97x (beta = 0.1), against 0.68x for beta = 0.1 alone.
DEFAULT_TRUNCATE = False
#: Default goal bias beta: 0.1 needed 0.68x the paper's iterations (median CPU 0.038 s
#: against 0.051 s) in bench/rrt_defaults.py; 0.3 was worse (1.13x with truncation).
#: beta = 0 reproduces the paper. A doubled step was worse too (1.08x), so the adaptive
#: step (DEFAULT_STEP_CLEARANCES) stands.
DEFAULT_GOAL_BIAS = 0.1

Status = Literal["success", "exhausted_iterations", "exhausted_time"]


@dataclass(frozen=True)
class RRTOptions:
    """Options of Algorithm 1.

    Attributes
    ----------
    step
        Steer step c_r in the user's units; None means ``DEFAULT_STEP_FRACTION * diam``.
    goal_bias
        Probability beta of sampling a point of an unvisited essential cut; None means
        :data:`DEFAULT_GOAL_BIAS`. 0 is the paper's algorithm.
    max_iterations
        Iteration budget (each iteration draws one sample). The default 200000 (API.md's
        example shows 50000) lets 100-300-vertex shared polygons with narrow corridors
        finish: at 50000, 14 of 29 of them ran out (bench/plan.py); the 20 s time limit
        still bounds the run.
    time_limit_s
        Wall-clock budget in seconds.
    truncate
        When a steered segment leaves P, keep its part before the first wall crossing
        (shortened by a margin) instead of discarding the sample. Ours, not the paper's:
        ``False`` (with ``goal_bias=0``) is the paper's Algorithm 1. None means
        :data:`DEFAULT_TRUNCATE`.
    connect
        When the sampling stops (the iteration cap, or :data:`SAMPLING_SHARE` of the time
        limit) with cuts open, join each to the tree by a shortest path in P
        (:mod:`proute.cut_paths`, issue 15; ours, not the paper's). ``False`` stops there,
        as the paper's algorithm does. Not with a footprint's cut pieces.
    """

    step: float | None = None
    goal_bias: float | None = None
    max_iterations: int = 200_000
    time_limit_s: float = 20.0
    truncate: bool | None = None
    connect: bool = True

    def __post_init__(self) -> None:
        if self.step is not None and not (np.isfinite(self.step) and self.step > 0):
            raise InvalidOption(
                f"rrt.step must be a positive number, got {self.step}",
                field="rrt.step",
                value=self.step,
            )
        if self.goal_bias is not None and not (0.0 <= self.goal_bias < 1.0):
            raise InvalidOption(
                f"rrt.goal_bias must be in [0, 1), got {self.goal_bias}",
                field="rrt.goal_bias",
                value=self.goal_bias,
            )
        if not (1 <= self.max_iterations <= 10_000_000):
            raise InvalidOption(
                f"rrt.max_iterations must be in [1, 10000000], got {self.max_iterations}",
                field="rrt.max_iterations",
                value=self.max_iterations,
            )
        if not (np.isfinite(self.time_limit_s) and 0 < self.time_limit_s <= 3600):
            raise InvalidOption(
                f"rrt.time_limit_s must be in (0, 3600], got {self.time_limit_s}",
                field="rrt.time_limit_s",
                value=self.time_limit_s,
            )

    def resolved_step(self, env: Environment) -> float:
        """c_r in the user's units (see :func:`default_step`)."""
        return self.step if self.step is not None else default_step(env)

    def resolved_truncate(self) -> bool:
        """Whether blocked steps are truncated."""
        return DEFAULT_TRUNCATE if self.truncate is None else self.truncate

    def resolved_goal_bias(self) -> float:
        """beta."""
        return DEFAULT_GOAL_BIAS if self.goal_bias is None else self.goal_bias


def default_step(env: Environment) -> float:
    """The planner's default Steer step c_r for P (deterministic in P).

    ``DEFAULT_STEP_CLEARANCES`` times the median distance to the boundary of 256 interior
    points drawn with a fixed seed, clipped to ``[diam/400, DEFAULT_STEP_FRACTION diam]``.
    """
    rng = np.random.default_rng(0)
    lo = np.array(env.bounds[:2])
    hi = np.array(env.bounds[2:])
    inside = np.zeros((0, 2))
    for _ in range(20):  # bounded: each round draws 1024 candidates
        pts = lo + rng.random((1024, 2)) * (hi - lo)
        inside = np.vstack([inside, pts[env.contains_points(pts)]])
        if len(inside) >= 256:
            break
    if len(inside) == 0:
        return DEFAULT_STEP_FRACTION * env.diam
    inside = inside[:256]
    clearance = np.empty(len(inside))
    for start in range(0, len(inside), 64):
        chunk = inside[start : start + 64]
        clearance[start : start + 64] = point_segment_distance(chunk, env.starts, env.ends).min(
            axis=1
        )
    step = DEFAULT_STEP_CLEARANCES * float(np.median(clearance))
    return float(np.clip(step, env.diam / 400.0, DEFAULT_STEP_FRACTION * env.diam))


@dataclass(frozen=True)
class RRTResult:
    """Outcome of Algorithm 1 ("not found" is a result, STYLE.md).

    Attributes
    ----------
    status
        ``"success"`` when every essential cut was touched.
    route
        The tree grown (its coverage points name the visited cuts).
    iterations
        Samples drawn.
    unvisited
        Ids of essential cuts never touched (empty on success).
    seconds
        Wall-clock time.
    connected
        Cuts reached by a shortest path after the sampling stopped
        (:mod:`proute.cut_paths`), not by a sample.
    """

    status: Status
    route: Route
    iterations: int
    unvisited: tuple[int, ...]
    seconds: float
    connected: int = 0


class ValidityChecker:
    """The planner's view of P: segment containment (OMPL's validity checker).

    Two fast paths decide almost every RRT segment without the exact predicate:

    - clearance: each tree vertex stores a lower bound of its distance to the boundary
      (nearest of dense boundary samples minus their spacing); a segment shorter than its
      start's clearance lies in P;
    - a uniform grid of edges: only the edges in the cells under the segment's bounding
      box are tested. No edge within eps of the segment means the segment lies in P (its
      start does); a proper crossing means it does not. Only a contact within eps (a
      graze, a run along a wall) goes to :meth:`Environment.segment_in_polygon`.

    Parameters
    ----------
    env
        The environment.
    cell
        Grid cell size; default diam / 32.
    """

    def __init__(self, env: Environment, cell: float | None = None) -> None:
        self.env = env
        spacing = env.diam / 400.0
        pts = []
        for a, b, length in zip(env.starts, env.ends, env.edge_lengths, strict=True):
            m = max(1, int(np.ceil(length / spacing)))
            t = np.arange(m) / m
            pts.append(a[None, :] + t[:, None] * (b - a)[None, :])
        samples = np.vstack(pts)
        self._samples = cKDTree(samples)
        self._slack = 0.5 * spacing + env.eps
        # the same samples in a CSR grid, for the compiled clearance (_clearance_kernel):
        # cell (i, j) holds samples _sample_start[i * sny + j] : _sample_start[... + 1]
        s_cell = env.diam / 64.0
        s_origin = samples.min(axis=0)
        ij = np.floor((samples - s_origin) / s_cell).astype(np.int64)
        snx, sny = int(ij[:, 0].max()) + 1, int(ij[:, 1].max()) + 1
        key = ij[:, 0] * sny + ij[:, 1]
        order = np.argsort(key, kind="stable")
        self._sample_grid = (
            np.ascontiguousarray(samples[order, 0]),
            np.ascontiguousarray(samples[order, 1]),
            np.searchsorted(key[order], np.arange(snx * sny + 1)).astype(np.int64),
            float(s_origin[0]),
            float(s_origin[1]),
            float(s_cell),
            snx,
            sny,
            float(self._slack),
        )
        self._cell = cell or env.diam / 32.0
        self._origin = np.array(env.bounds[:2]) - env.eps
        lo = np.floor((np.minimum(env.starts, env.ends) - self._origin) / self._cell).astype(int)
        hi = np.floor((np.maximum(env.starts, env.ends) - self._origin) / self._cell).astype(int)
        self._shape = (int(hi[:, 0].max()) + 1, int(hi[:, 1].max()) + 1)
        buckets: dict[tuple[int, int], list[int]] = {}
        for k in range(env.n):
            for i in range(lo[k, 0], hi[k, 0] + 1):
                for j in range(lo[k, 1], hi[k, 1] + 1):
                    buckets.setdefault((i, j), []).append(k)
        # one CSR table: cell (i, j) holds the edges
        # _cell_edges[_cell_start[i * ny + j] : _cell_start[i * ny + j + 1]]
        ny = self._shape[1]
        cells = sorted(buckets, key=lambda key: key[0] * ny + key[1])
        sizes = np.zeros(self._shape[0] * ny + 1, dtype=np.int64)
        for i, j in cells:
            sizes[i * ny + j + 1] = len(buckets[(i, j)])
        self._cell_start = np.cumsum(sizes)
        self._cell_edges = np.array([k for key in cells for k in buckets[key]], dtype=np.int64)
        # edge data as flat arrays: gathering 1-D arrays is cheaper than (k, 2) slices
        self._px, self._py = env.starts[:, 0].copy(), env.starts[:, 1].copy()
        self._qx, self._qy = env.ends[:, 0].copy(), env.ends[:, 1].copy()
        self._ex, self._ey = self._qx - self._px, self._qy - self._py
        self._elen = np.hypot(self._ex, self._ey)
        # _blocked_kernel's arguments after the segment and clearance, built once
        self._grid = (
            float(env.eps),
            float(self._cell),
            float(self._origin[0]),
            float(self._origin[1]),
            self._shape[0],
            self._shape[1],
            self._cell_start,
            self._cell_edges,
            self._px,
            self._py,
            self._qx,
            self._qy,
            self._ex,
            self._ey,
            self._elen,
        )

    def clearance(self, point: FloatArray) -> float:
        """Lower bound of the distance from an interior point to the boundary.

        The nearest boundary sample's distance minus the samples' slack, compiled
        (:func:`_clearance_kernel`, a ring search of the samples' grid); the same value
        as :meth:`clearance_reference`'s KD-tree query (tests/test_rrt_kernels.py).
        """
        return float(_clearance_kernel(float(point[0]), float(point[1]), *self._sample_grid))

    def clearance_reference(self, point: FloatArray) -> float:
        """:meth:`clearance` with scipy's KD-tree over the samples (the test oracle)."""
        d, _ = self._samples.query(point)
        return max(0.0, float(d) - self._slack)

    def _candidates(self, a: FloatArray, b: FloatArray) -> NDArray[np.int64]:
        """Edges listed in the grid cells under [a, b]'s box (grown by eps), with repeats."""
        eps, cell = self.env.eps, self._cell
        ox, oy = self._origin
        ax, ay, bx, by = float(a[0]), float(a[1]), float(b[0]), float(b[1])
        i0 = max(math.floor((min(ax, bx) - eps - ox) / cell), 0)
        i1 = min(math.floor((max(ax, bx) + eps - ox) / cell), self._shape[0] - 1)
        j0 = max(math.floor((min(ay, by) - eps - oy) / cell), 0)
        j1 = min(math.floor((max(ay, by) + eps - oy) / cell), self._shape[1] - 1)
        ny, start, edges = self._shape[1], self._cell_start, self._cell_edges
        parts = [
            edges[start[i * ny + j] : start[i * ny + j + 1]]
            for i in range(i0, i1 + 1)
            for j in range(j0, j1 + 1)
        ]
        return np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)

    def segment_valid(self, a: FloatArray, b: FloatArray, clearance_a: float) -> bool:
        """Whether [a, b] lies in P, given a's clearance (a must be in P)."""
        return self.blocked_at(a, b, clearance_a) is None

    def blocked_at(self, a: FloatArray, b: FloatArray, clearance_a: float) -> float | None:
        """None if [a, b] lies in P, else a parameter t in [0, 1] where it first fails.

        ``t`` is the first proper crossing of an edge when there is one (so [a, a + s (b -
        a)] for s < t misses those edges), else 0.
        """
        code, t = _blocked_kernel(
            float(a[0]), float(a[1]), float(b[0]), float(b[1]), float(clearance_a), *self._grid
        )
        if code == 0:
            return None
        if code == 1:
            return float(t)
        return None if self.env.segment_in_polygon(a, b) else 0.0

    def blocked_at_reference(
        self, a: FloatArray, b: FloatArray, clearance_a: float
    ) -> float | None:
        """:meth:`blocked_at` in numpy, kept as the test oracle of :func:`_blocked_kernel`."""
        dx, dy = float(b[0] - a[0]), float(b[1] - a[1])
        length = math.hypot(dx, dy)
        if length < clearance_a:
            return None
        idx = self._candidates(a, b)
        if idx.size == 0:
            return None
        eps = self.env.eps
        ax, ay, bx, by = float(a[0]), float(a[1]), float(b[0]), float(b[1])
        px, py, qx, qy = self._px[idx], self._py[idx], self._qx[idx], self._qy[idx]
        ex, ey, e_len = self._ex[idx], self._ey[idx], self._elen[idx]
        side_p = (dx * (py - ay) - dy * (px - ax)) / length
        side_q = (dx * (qy - ay) - dy * (qx - ax)) / length
        side_a = (ex * (ay - py) - ey * (ax - px)) / e_len
        side_b = (ex * (by - py) - ey * (bx - px)) / e_len
        apart = ((side_p > eps) & (side_q > eps)) | ((side_p < -eps) & (side_q < -eps))
        apart |= ((side_a > eps) & (side_b > eps)) | ((side_a < -eps) & (side_b < -eps))
        if apart.all():
            return None
        proper = (((side_p > eps) & (side_q < -eps)) | ((side_p < -eps) & (side_q > eps))) & (
            ((side_a > eps) & (side_b < -eps)) | ((side_a < -eps) & (side_b > eps))
        )
        if proper.any():
            # parameter of each crossing along [a, b]: side_a / (side_a - side_b)
            t = side_a[proper] / (side_a[proper] - side_b[proper])
            return float(t.min())
        return None if self.env.segment_in_polygon(a, b) else 0.0


@njit
def _clearance_kernel(x, y, sx, sy, start, ox, oy, cell, nx, ny, slack):  # type: ignore[no-untyped-def]
    """``max(0, d - slack)`` for d the distance from (x, y) to the nearest sample.

    Rings of grid cells around (x, y)'s cell, until the best distance found is no more
    than the distance to any cell not yet scanned (r cells away: at least r * cell; a
    relative margin covers rounding). d is ``sqrt(dx * dx + dy * dy)`` of the nearest
    sample, the value scipy's cKDTree returns.
    """
    ci = min(max(math.floor((x - ox) / cell), 0), nx - 1)
    cj = min(max(math.floor((y - oy) / cell), 0), ny - 1)
    best = np.inf
    reach = max(nx, ny)
    for r in range(reach + 1):
        for i in range(ci - r, ci + r + 1):
            if i < 0 or i >= nx:
                continue
            edge_i = i == ci - r or i == ci + r
            for j in range(cj - r, cj + r + 1):
                if j < 0 or j >= ny:
                    continue
                if not edge_i and j != cj - r and j != cj + r:
                    continue  # inside the ring: scanned before
                c = i * ny + j
                for k in range(start[c], start[c + 1]):
                    dx = sx[k] - x
                    dy = sy[k] - y
                    d2 = dx * dx + dy * dy
                    if d2 < best:
                        best = d2
        # an unscanned cell is r + 1 or more cells away along one axis, so at least
        # r * cell from (x, y) (also when (x, y) lies outside the grid's box: its cell
        # index is clamped toward it)
        bound = r * cell
        if best <= bound * bound * (1.0 - 1e-9):
            break
    return max(0.0, math.sqrt(best) - slack)


@njit
def _blocked_kernel(  # type: ignore[no-untyped-def]
    ax,
    ay,
    bx,
    by,
    clearance_a,
    eps,
    cell,
    ox,
    oy,
    nx,
    ny,
    cell_start,
    cell_edges,
    px,
    py,
    qx,
    qy,
    ex,
    ey,
    elen,
):
    """:meth:`ValidityChecker.blocked_at_reference` compiled: (code, t).

    Code 0: [a, b] lies in P (shorter than a's clearance, no edge under its box, or every
    edge apart from it by more than eps); 1: it first crosses an edge properly at
    parameter t; 2: an edge within eps and no proper crossing, for the exact predicate.
    The same operations on the same values per edge as the numpy form (an edge listed in
    several cells is tested again, as there), so the same decisions and t.
    """
    dx = bx - ax
    dy = by - ay
    length = math.hypot(dx, dy)
    if length < clearance_a:
        return 0, 0.0
    i0 = max(math.floor((min(ax, bx) - eps - ox) / cell), 0)
    i1 = min(math.floor((max(ax, bx) + eps - ox) / cell), nx - 1)
    j0 = max(math.floor((min(ay, by) - eps - oy) / cell), 0)
    j1 = min(math.floor((max(ay, by) + eps - oy) / cell), ny - 1)
    seen = False
    near = False
    crossed = False
    best = math.inf
    for i in range(i0, i1 + 1):
        for j in range(j0, j1 + 1):
            c = i * ny + j
            for m in range(cell_start[c], cell_start[c + 1]):
                k = cell_edges[m]
                seen = True
                side_p = (dx * (py[k] - ay) - dy * (px[k] - ax)) / length
                side_q = (dx * (qy[k] - ay) - dy * (qx[k] - ax)) / length
                side_a = (ex[k] * (ay - py[k]) - ey[k] * (ax - px[k])) / elen[k]
                side_b = (ex[k] * (by - py[k]) - ey[k] * (bx - px[k])) / elen[k]
                if (side_p > eps and side_q > eps) or (side_p < -eps and side_q < -eps):
                    continue
                if (side_a > eps and side_b > eps) or (side_a < -eps and side_b < -eps):
                    continue
                near = True
                if ((side_p > eps and side_q < -eps) or (side_p < -eps and side_q > eps)) and (
                    (side_a > eps and side_b < -eps) or (side_a < -eps and side_b > eps)
                ):
                    crossed = True
                    t = side_a / (side_a - side_b)
                    if t < best:
                        best = t
    if not seen or not near:
        return 0, 0.0
    if crossed:
        return 1, best
    return 2, 0.0


#: A truncated step keeps this fraction of the free part before the first crossing, and
#: is dropped when shorter than MIN_TRUNCATED of the full step.
TRUNCATE_KEEP = 0.9
MIN_TRUNCATED = 0.05


def _steer_valid(
    checker: ValidityChecker, a: FloatArray, b: FloatArray, clearance_a: float, truncate: bool
) -> FloatArray | None:
    """The end of the valid step from a toward b, or None (see RRTOptions.truncate)."""
    t = checker.blocked_at(a, b, clearance_a)
    if t is None:
        return b
    if not truncate or t * TRUNCATE_KEEP < MIN_TRUNCATED:
        return None
    end = a + (t * TRUNCATE_KEEP) * (b - a)
    return end if checker.blocked_at(a, end, clearance_a) is None else None


def _first_cut_crossing(
    a: FloatArray, b: FloatArray, cut_a: FloatArray, cut_b: FloatArray, tol: float
) -> tuple[NDArray[np.int64], float] | None:
    """Cuts crossed by [a, b] at the smallest parameter t > 0 (ties within ``tol``).

    Compiled (:func:`_first_crossing_kernel`); :func:`_first_cut_crossing_reference` is
    the numpy form and its test oracle (the same operations, so the same answer).
    """
    hit, ids, t = _first_crossing_kernel(
        float(a[0]), float(a[1]), float(b[0]), float(b[1]), cut_a, cut_b, float(tol)
    )
    return (ids, t) if hit else None


@njit
def _first_crossing_kernel(a0, a1, b0, b1, cut_a, cut_b, tol):  # type: ignore[no-untyped-def]
    """:func:`_first_cut_crossing_reference` per cut: (any hit, hit ids, t)."""
    k = cut_a.shape[0]
    t_hit = np.empty(k)
    hit, t, limit = _first_open_crossing(
        a0, a1, b0, b1, cut_a, cut_b, np.ones(k, np.bool_), tol, t_hit
    )
    if not hit:
        return False, np.zeros(0, dtype=np.int64), 0.0
    return True, np.nonzero(t_hit <= limit)[0].astype(np.int64), t


@njit
def _first_open_crossing(a0, a1, b0, b1, cut_a, cut_b, open_cuts, tol, t_hit):  # type: ignore[no-untyped-def]
    """:func:`_first_crossing_kernel` on the cuts with ``open_cuts`` set, in place.

    The same operations per cut; fills ``t_hit`` (``inf`` for cuts not hit or not open)
    and returns (any hit, min(t_min, 1), t_min + tol_t): the hit cuts are the open
    ones with ``t_hit <= t_min + tol_t``.
    """
    d0 = b0 - a0
    d1 = b1 - a1
    length = math.hypot(d0, d1)
    tol_t = tol / max(length, tol)
    t_min = np.inf
    for c in range(cut_a.shape[0]):
        t_hit[c] = np.inf
        if not open_cuts[c]:
            continue
        e0 = cut_b[c, 0] - cut_a[c, 0]
        e1 = cut_b[c, 1] - cut_a[c, 1]
        denom = d0 * e1 - d1 * e0
        if not abs(denom) > 0:
            continue
        r0 = cut_a[c, 0] - a0
        r1 = cut_a[c, 1] - a1
        t = (r0 * e1 - r1 * e0) / denom
        u = (r0 * d1 - r1 * d0) / denom
        tol_u = tol / max(math.hypot(e0, e1), tol)
        if t > tol_t and t <= 1.0 + tol_t and u >= -tol_u and u <= 1 + tol_u:
            t_hit[c] = t
            if t < t_min:
                t_min = t
    if t_min == np.inf:
        return False, 0.0, 0.0
    return True, min(t_min, 1.0), t_min + tol_t


@njit
def _py_hypot(x, y):  # type: ignore[no-untyped-def]
    """Python's ``math.hypot(x, y)``, bit for bit: CPython 3.11's ``vector_norm``
    (Modules/mathmodule.c: power-of-two scaling, Veltkamp-Dekker squaring, compensated
    sum, one differential correction of the square root).

    numba's ``math.hypot`` is C's hypot, which differs from Python's in the last bit for
    ~0.3 % of inputs (measured): the compiled RRT steps would then not be the Python
    steps. Checked against ``math.hypot`` in tests/test_rrt_kernels.py (CPython 3.12
    computes the squares with fma instead; both are correctly rounded but for rare
    inputs, so they agree but for those).
    """
    x = abs(x)
    y = abs(y)
    if math.isinf(x) or math.isinf(y):
        return math.inf
    if math.isnan(x) or math.isnan(y):
        return math.nan
    big = x if x > y else y
    if big == 0.0:
        return big
    _, max_e = math.frexp(big)
    t27 = 134217729.0  # ldexp(1.0, 27) + 1.0
    csum = 1.0
    frac1 = 0.0
    frac2 = 0.0
    frac3 = 0.0
    if max_e < -1023:  # subnormal: divide by the maximum instead of scaling
        for v in (x, y):
            v = v / big
            v = v * v
            old = csum
            csum += v
            frac1 += (old - csum) + v
        return big * math.sqrt(csum - 1.0 + frac1)
    scale = math.ldexp(1.0, -max_e)
    for v in (x, y):
        v = v * scale
        t = v * t27
        hi = t - (t - v)
        lo = v - hi
        v = hi * hi
        old = csum
        csum += v
        frac1 += (old - csum) + v
        v = 2.0 * hi * lo
        old = csum
        csum += v
        frac2 += (old - csum) + v
        frac3 += lo * lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2 + frac3))
    t = h * t27
    hi = t - (t - h)
    lo = h - hi
    v = -hi * hi
    old = csum
    csum += v
    frac1 += (old - csum) + v
    v = -2.0 * hi * lo
    old = csum
    csum += v
    frac2 += (old - csum) + v
    v = -lo * lo
    old = csum
    csum += v
    frac3 += (old - csum) + v
    v = csum - 1.0 + (frac1 + frac2 + frac3)
    return (h + v / (2.0 * h)) / scale


def _first_cut_crossing_reference(
    a: FloatArray, b: FloatArray, cut_a: FloatArray, cut_b: FloatArray, tol: float
) -> tuple[NDArray[np.int64], float] | None:
    """:func:`_first_cut_crossing` in numpy (the test oracle of its kernel)."""
    d = b - a
    e = cut_b - cut_a
    denom = cross2(d[None, :], e)
    rel = cut_a - a[None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = cross2(rel, e) / denom
        u = cross2(rel, np.broadcast_to(d, e.shape)) / denom
    length = float(np.hypot(*d))
    tol_t = tol / max(length, tol)
    e_len = np.hypot(e[:, 0], e[:, 1])
    tol_u = tol / np.maximum(e_len, tol)
    hit = (np.abs(denom) > 0) & (t > tol_t) & (t <= 1.0 + tol_t) & (u >= -tol_u) & (u <= 1 + tol_u)
    if not np.any(hit):
        return None
    t_hit = np.where(hit, t, np.inf)
    t_min = float(t_hit.min())
    ids = np.nonzero(t_hit <= t_min + tol_t)[0]
    return ids.astype(np.int64), min(t_min, 1.0)


@dataclass
class _Tree:
    """Growable arrays of the RRT (private, mutable during growth only)."""

    points: FloatArray
    parent: NDArray[np.int64]
    clearance: FloatArray
    size: int = 0
    coverage: dict[int, int] = field(default_factory=dict)

    @classmethod
    def with_capacity(cls, capacity: int) -> _Tree:
        return cls(np.empty((capacity, 2)), np.empty(capacity, dtype=np.int64), np.empty(capacity))

    def reserve(self) -> None:
        """Make room for at least one more vertex (doubling the arrays when full)."""
        if self.size == len(self.points):
            grow = len(self.points)
            self.points = np.vstack([self.points, np.empty((grow, 2))])
            self.parent = np.concatenate([self.parent, np.empty(grow, dtype=np.int64)])
            self.clearance = np.concatenate([self.clearance, np.empty(grow)])

    def add(self, point: FloatArray, parent: int, clearance: float = math.nan) -> int:
        """Append a vertex; its clearance is computed when first asked (NaN: not yet)."""
        self.reserve()
        i = self.size
        self.points[i] = point
        self.parent[i] = parent
        self.clearance[i] = clearance
        self.size += 1
        return i

    def clearance_of(self, i: int, checker: ValidityChecker) -> float:
        """Vertex i's clearance (:meth:`ValidityChecker.clearance`), computed on first use.

        Lazy (issue 15): the clearance only serves the steps from a vertex, when it is the
        nearest to a sample, and many vertices never are; the KD-tree query per added
        vertex was half of :func:`grow_rrt`. The value is the same function of the point,
        so the tree is the same.
        """
        c = float(self.clearance[i])
        if c != c:  # NaN: not computed yet
            c = checker.clearance(self.points[i])
            self.clearance[i] = c
        return c

    def route(self) -> Route:
        n = self.size
        child = np.arange(1, n)
        edges = np.stack([self.parent[1:n], child], axis=1) if n > 1 else np.zeros((0, 2), int)
        return Route(self.points[:n].copy(), edges, dict(self.coverage))


def grow_rrt(
    env: Environment,
    *,
    seed: int | np.random.Generator | None,
    options: RRTOptions | None = None,
    checker: ValidityChecker | None = None,
    cut_pieces: Mapping[int, shapely.LineString] | None = None,
) -> RRTResult:
    """Algorithm 1 of the paper with the errata of SPEC.md section 8.

    Parameters
    ----------
    env
        The environment; must have at least one essential cut.
    seed
        Seed or Generator (the same seed gives the same tree).
    options
        :class:`RRTOptions`; defaults when None.
    checker
        Validity checker to use (built from ``env`` when None). With a robot footprint it
        checks the route region P (-) r instead of P (proute/footprint.py).
    cut_pieces
        Footprint only: the part of each essential cut inside the route region; cuts left
        out are not targets, and the root is drawn on a piece. None: every cut, whole.

    Returns
    -------
    RRTResult
        ``status == "success"`` when every essential cut has a coverage point.

    Raises
    ------
    InvalidOption
        When ``env`` has no essential cut (a convex polygon needs no RRT).
    """
    options = options or RRTOptions()
    rng = np.random.default_rng(seed)
    started = time.perf_counter()
    cuts = env.essential_cuts
    if not cuts:
        raise InvalidOption("the polygon is convex: it has no essential cut to reach")
    checker = checker or ValidityChecker(env)
    step = options.resolved_step(env)
    beta = options.resolved_goal_bias()
    truncate = options.resolved_truncate()
    cut_a = np.array([c.segment[0] for c in cuts])
    cut_b = np.array([c.segment[1] for c in cuts])
    unvisited = np.ones(len(cuts), dtype=bool)
    if cut_pieces is not None:
        unvisited[[c for c in range(len(cuts)) if c not in cut_pieces]] = False
    tol = 1e3 * env.eps
    lo = np.array(env.bounds[:2])
    hi = np.array(env.bounds[2:])

    tree = _Tree.with_capacity(1024)
    if cut_pieces is None:
        first = int(rng.integers(len(cuts)))
        start = cut_a[first] + rng.random() * (cut_b[first] - cut_a[first])
    else:
        first = sorted(cut_pieces)[int(rng.integers(len(cut_pieces)))]
        at = cut_pieces[first].interpolate(rng.random(), normalized=True)
        start = np.array([at.x, at.y])
    root = tree.add(start, -1)
    for c in sorted({first, *_cuts_through(start, cut_a, cut_b, tol).tolist()}):
        tree.coverage[c] = root
        unvisited[c] = False

    kd = cKDTree(tree.points[:1].copy())
    kd_size = 1
    iterations = 0
    status: Status = "success"
    eps = env.eps
    n_open = int(np.count_nonzero(unvisited))
    # (cut, vertex) of the coverage points the compiled block loop adds, in order
    covered = np.empty((len(cuts), 2), dtype=np.int64)
    # the fixed arguments of _grow_block after the block's own
    fixed = (
        cut_a,
        cut_b,
        float(tol),
        float(step),
        float(eps),
        bool(truncate),
        covered,
        checker._grid,
        checker._sample_grid,
    )

    def aim_biased(j0: int) -> None:
        """The points of the biased samples j0, j0 + 1, ... of the block (uniform points
        of the cuts open now) and their nearest vertices from the current KD-tree, in one
        query. Re-aimed whenever a cut is reached (its samples then pick among fewer
        cuts), so each biased sample picks among the cuts open at its iteration, as the
        first form of the loop did."""
        if not COMPILED_STEPS:
            return
        idx = np.nonzero(biased[j0:])[0] + j0
        if idx.size == 0 or not n_open:
            return
        open_ids = np.nonzero(unvisited)[0]
        c = open_ids[(picks[idx] * len(open_ids)).astype(np.int64)]
        samples[idx] = cut_a[c] + along[idx, None] * (cut_b[c] - cut_a[c])
        d, i = kd.query(samples[idx])
        d_kd[idx] = d
        i_kd[idx] = i
        base[idx] = kd_size

    def python_iteration(j: int) -> None:
        """Iteration j of the block in Python: a step the exact predicate decides (code
        2), or every step when COMPILED_STEPS is False (the first form of the loop: a
        biased sample's nearest vertex from the current KD-tree)."""
        nonlocal kd, kd_size
        if biased[j] and not COMPILED_STEPS:
            open_ids = np.nonzero(unvisited)[0]
            c = int(open_ids[int(picks[j] * len(open_ids))])
            x_rand = cut_a[c] + along[j] * (cut_b[c] - cut_a[c])
            nearest = _nearest(kd, kd_size, tree, x_rand)
        else:
            x_rand = samples[j]
            nearest = _nearest_from(int(i_kd[j]), float(d_kd[j]), int(base[j]), tree, x_rand)
        x_near = tree.points[nearest]
        dx, dy = float(x_rand[0] - x_near[0]), float(x_rand[1] - x_near[1])
        dist = math.hypot(dx, dy)
        if dist <= eps:
            return
        if dist <= step:
            x_new = x_rand
        else:
            x_new = x_near + (step / dist) * np.array([dx, dy])
        x_new = _steer_valid(checker, x_near, x_new, tree.clearance_of(nearest, checker), truncate)
        if x_new is None:
            return
        open_ids = np.nonzero(unvisited)[0]
        crossing = _first_cut_crossing(x_near, x_new, cut_a[open_ids], cut_b[open_ids], tol)
        if crossing is not None:
            ids, t = crossing
            x_new = x_near + t * (x_new - x_near)
        i = tree.add(x_new, nearest)
        if crossing is not None:
            for c in open_ids[ids].tolist():
                tree.coverage[c] = i
                unvisited[c] = False
        if tree.size - kd_size >= _rebuild_after(kd_size):
            kd = cKDTree(tree.points[: tree.size])
            kd_size = tree.size

    # the sampling's share of the time limit: the rest is for the shortest paths to the
    # cuts it leaves open (proute.cut_paths; not with a footprint's cut pieces)
    connect = options.connect and cut_pieces is None
    sampling_limit = options.time_limit_s * (SAMPLING_SHARE if connect else 1.0)
    while n_open:
        if iterations >= options.max_iterations:
            status = "exhausted_iterations"
            break
        if time.perf_counter() - started > sampling_limit:
            status = "exhausted_time"
            break
        # Samples are drawn in blocks, and their nearest vertices among the KD-tree's
        # points found with one vectorised query; vertices added since (the tail) are
        # scanned per sample, so the result is the exact nearest vertex.
        block = min(SAMPLE_BLOCK, options.max_iterations - iterations)
        biased = rng.random(block) < beta if beta > 0.0 else np.zeros(block, dtype=bool)
        uniform = lo + rng.random((block, 2)) * (hi - lo)
        along = rng.random(block)
        picks = rng.random(block)
        d_kd, i_kd = kd.query(uniform)
        # per sample: the point, and its nearest vertex among the first base[j] tree
        # vertices (a KD-tree answer; the vertices added since are scanned per sample)
        samples = uniform.copy()
        base = np.full(block, kd_size, dtype=np.int64)
        aim_biased(0)
        j = 0
        while j < block and n_open:
            if not COMPILED_STEPS:  # the Python loop (the test oracle of _grow_block)
                iterations += 1
                python_iteration(j)
                n_open = int(np.count_nonzero(unvisited))
                j += 1
                continue
            # the block's steps run compiled (_grow_block, the same operations as
            # python_iteration) until one needs Python, the KD-tree or more room
            tree.reserve()
            j_next, event, size, n_cov = _grow_block(
                j,
                block,
                samples,
                i_kd,
                d_kd,
                base,
                kd_size,
                tree.points,
                tree.parent,
                tree.clearance,
                tree.size,
                unvisited,
                *fixed,
            )
            iterations += j_next - j
            tree.size = size
            for c, i in covered[:n_cov].tolist():
                tree.coverage[c] = i
            n_open -= n_cov
            j = j_next
            if event == _EV_REBUILD:
                kd = cKDTree(tree.points[: tree.size])
                kd_size = tree.size
            elif event == _EV_PYTHON:
                iterations += 1
                open_before = n_open
                python_iteration(j)
                n_open = int(np.count_nonzero(unvisited))
                j += 1
                if n_open < open_before:
                    aim_biased(j)
            if n_cov:
                aim_biased(j)  # the open cuts changed: re-aim the biased samples left
    connected = 0
    if n_open and connect:
        connected = connect_open_cuts(
            checker.env,
            tree,
            cut_a,
            cut_b,
            unvisited,
            step=step,
            tol=tol,
            deadline=started + options.time_limit_s,
        )
        if not unvisited.any():
            status = "success"
    return RRTResult(
        status=status,
        route=tree.route(),
        iterations=iterations,
        unvisited=tuple(int(c) for c in np.nonzero(unvisited)[0]),
        seconds=time.perf_counter() - started,
        connected=connected,
    )


#: Share of RRTOptions.time_limit_s for the sampling; what is left (and the time the
#: iteration cap leaves) joins the open cuts by shortest paths (proute.cut_paths). Every
#: shared polygon that Algorithm 1 solved with the default options took at most 6 s of
#: its 20 s (seed 1, measured for issue 15), so the share changes none of their trees.
SAMPLING_SHARE = 0.5


#: Samples drawn (and nearest-neighbour queries batched) per block of Algorithm 1.
SAMPLE_BLOCK = 256
#: The KD-tree over the first kd_size vertices is rebuilt once the vertices added since
#: (scanned per sample) reach max(64, kd_size // REBUILD_FRACTION). It was 4: with trees
#: of 10^5 vertices (500-1000-vertex polygons) the scan of up to a quarter of the tree
#: per sample made an iteration O(tree size), most of a long run (issue 15); 16 scans a
#: sixteenth, for a rebuild (O(N log N)) four times as often. The nearest vertex is the
#: same (both are exact).
REBUILD_FRACTION = 16


@njit
def _rebuild_after(kd_size):  # type: ignore[no-untyped-def]
    """Vertices added since the KD-tree's build at which it is rebuilt."""
    return max(64, kd_size // REBUILD_FRACTION)


#: Run the block's steps compiled (:func:`_grow_block`); False runs every step in Python
#: (``python_iteration`` in :func:`grow_rrt`, the loop's first form): the same tree, the
#: tests' oracle.
COMPILED_STEPS = True

#: _grow_block's events: the block is done, every cut is reached or a cut was reached
#: (the biased samples left re-aim), iteration j needs Python (the exact predicate), the
#: KD-tree is due for a rebuild (after iteration j - 1), the tree's arrays are full.
_EV_END = 0
_EV_PYTHON = 1
_EV_REBUILD = 2
_EV_FULL = 3


@njit
def _grow_block(  # type: ignore[no-untyped-def]
    j,
    block,
    samples,
    i_kd,
    d_kd,
    base,
    kd_size,
    points,
    parent,
    clearance,
    size,
    unvisited,
    cut_a,
    cut_b,
    tol,
    step,
    eps,
    truncate,
    covered,
    grid,
    sample_grid,
):
    """grow_rrt's iterations j, j + 1, ... of a block, compiled: (next j, event, tree
    size, coverage points written to ``covered``).

    Why (issue 15): the per-iteration Python around the compiled kernels was most of
    what the clearance queries left of :func:`grow_rrt`. The same operations as the
    Python iteration, in the same order: the nearest vertex from a KD-tree answer over
    the first ``base[j]`` vertices and the tail scan (:func:`_nearest_from`), Python's
    ``math.hypot`` (:func:`_py_hypot`, CPython 3.11's algorithm: numba's differs in the
    last bit), :func:`_steer_valid` on :func:`_blocked_kernel`, the lazy clearance
    (:func:`_clearance_kernel`), :func:`_first_crossing_kernel` over the unvisited
    cuts, so the same tree. The one difference from the loop's first form: a biased
    sample's nearest vertex comes from the KD-tree of when it was aimed plus the tail
    scan, not from the current KD-tree; both are the nearest vertex, and only an exact
    tie (or one within the rounding of a KD-tree distance squared) could pick another
    (none in the plan checks over seeds 0-2, see the commit). It stops before an
    iteration it cannot do (a step for the exact predicate: ``_EV_PYTHON``; full
    arrays: ``_EV_FULL``), after one that makes the KD-tree due for a rebuild
    (``_EV_REBUILD``) or reaches a cut, and when every cut is reached or the block ends
    (``_EV_END``).
    """
    n_cov = 0
    n_open = 0
    for c in range(unvisited.shape[0]):
        if unvisited[c]:
            n_open += 1
    capacity = points.shape[0]
    t_hit = np.empty(unvisited.shape[0])
    while j < block:
        if n_open == 0:
            return j, _EV_END, size, n_cov
        if size == capacity:
            return j, _EV_FULL, size, n_cov
        rx = samples[j, 0]
        ry = samples[j, 1]
        nearest = i_kd[j]
        if size > base[j]:
            tail, d2 = _tail_nearest(points, base[j], size, rx, ry)
            if d2 < d_kd[j] * d_kd[j]:
                nearest = tail
        ax = points[nearest, 0]
        ay = points[nearest, 1]
        dx = rx - ax
        dy = ry - ay
        dist = _py_hypot(dx, dy)
        if dist <= eps:
            j += 1
            continue
        if dist <= step:
            bx = rx
            by = ry
        else:
            f = step / dist
            bx = ax + f * dx
            by = ay + f * dy
        c_a = clearance[nearest]
        if c_a != c_a:
            c_a = _clearance_kernel(ax, ay, *sample_grid)
            clearance[nearest] = c_a
        code, t = _blocked_kernel(ax, ay, bx, by, c_a, *grid)
        if code == 2:
            return j, _EV_PYTHON, size, n_cov
        if code == 1:
            if not truncate or t * TRUNCATE_KEEP < MIN_TRUNCATED:
                j += 1
                continue
            keep = t * TRUNCATE_KEEP
            ex = ax + keep * (bx - ax)
            ey = ay + keep * (by - ay)
            code, t = _blocked_kernel(ax, ay, ex, ey, c_a, *grid)
            if code == 2:
                return j, _EV_PYTHON, size, n_cov
            if code != 0:
                j += 1
                continue
            bx = ex
            by = ey
        hit, t_cut, limit = _first_open_crossing(
            ax, ay, bx, by, cut_a, cut_b, unvisited, tol, t_hit
        )
        if hit:
            bx = ax + t_cut * (bx - ax)
            by = ay + t_cut * (by - ay)
        points[size, 0] = bx
        points[size, 1] = by
        parent[size] = nearest
        clearance[size] = np.nan
        if hit:
            for c in range(unvisited.shape[0]):
                if unvisited[c] and t_hit[c] <= limit:
                    covered[n_cov, 0] = c
                    covered[n_cov, 1] = size
                    n_cov += 1
                    unvisited[c] = False
                    n_open -= 1
        size += 1
        j += 1
        if size - kd_size >= _rebuild_after(kd_size):
            return j, _EV_REBUILD, size, n_cov
        if hit:
            return j, _EV_END, size, n_cov  # the open cuts changed: biased samples re-aim
    return j, _EV_END, size, n_cov


def _nearest_from(best: int, best_d: float, kd_size: int, tree: _Tree, x: FloatArray) -> int:
    """Nearest vertex given the nearest among the first ``kd_size`` (index, distance)."""
    if tree.size > kd_size:
        j, d2 = _tail_nearest(tree.points, kd_size, tree.size, float(x[0]), float(x[1]))
        if d2 < best_d * best_d:
            return int(j)
    return best


@njit
def _tail_nearest(points, start, stop, x0, x1):  # type: ignore[no-untyped-def]
    """First index of the least squared distance to x over points[start:stop], and it.

    The numpy form's operations (``tail = points - x``, ``tail . tail`` per row, the
    first argmin), compiled: the scan of the points added since the KD-tree was built.
    """
    best = start
    best_d2 = np.inf
    for i in range(start, stop):
        tx = points[i, 0] - x0
        ty = points[i, 1] - x1
        d2 = tx * tx + ty * ty
        if d2 < best_d2:
            best = i
            best_d2 = d2
    return best, best_d2


def _nearest(kd: cKDTree, kd_size: int, tree: _Tree, x: FloatArray) -> int:
    """Nearest tree vertex: a KD-tree over the first ``kd_size`` points plus a scan of the rest."""
    d_kd, i_kd = kd.query(x)
    return _nearest_from(int(i_kd), float(d_kd), kd_size, tree, x)


@dataclass(frozen=True)
class ExtensionResult:
    """Outcome of :func:`extend_to_regions`.

    Attributes
    ----------
    route
        The grown tree (the input tree is its prefix: vertex ids are kept).
    reached
        Mapping target key -> vertex index of the first tree point in that region.
    unreached
        Keys of targets not reached within the budget.
    iterations
        Samples drawn.
    """

    route: Route
    reached: dict[int, int]
    unreached: tuple[int, ...]
    iterations: int


def extend_to_regions(
    env: Environment,
    route: Route,
    targets: dict[int, shapely.Polygon],
    *,
    seed: int | np.random.Generator | None,
    options: RRTOptions | None = None,
    checker: ValidityChecker | None = None,
) -> ExtensionResult:
    """Grow an existing tree until it meets every target region (SPEC.md section 6).

    Algorithm 1 with regions as extra targets: used when the route sees a reflex vertex
    v but never meets R(v). A new segment that enters a target is cut at its first point
    in the target, which becomes that target's vertex. Goal-biased samples are drawn
    uniformly from the targets' bounding boxes.

    Parameters
    ----------
    env
        The environment.
    route
        The tree to extend (kept as the prefix of the result).
    targets
        Mapping key (e.g. a reflex vertex) -> closed region to reach.
    seed
        Seed or Generator.
    options
        Budget and step, as for :func:`grow_rrt`.
    checker
        Validity checker (built from ``env`` when None).
    """
    options = options or RRTOptions()
    rng = np.random.default_rng(seed)
    checker = checker or ValidityChecker(env)
    step = options.resolved_step(env)
    beta = max(options.resolved_goal_bias(), 0.2)
    truncate = options.resolved_truncate()
    started = time.perf_counter()
    tree = _Tree.with_capacity(max(1024, 2 * route.n_vertices))
    tree.coverage = dict(route.coverage)
    index = route.index
    for i, p in enumerate(route.vertices):
        tree.add(p, int(index.parent[i]))
    if len(route.edges) != route.n_vertices - 1:
        raise ValueError("route is not a tree")
    lo = np.array(env.bounds[:2])
    hi = np.array(env.bounds[2:])
    reached: dict[int, int] = {}
    for key, region in targets.items():
        inside = shapely.covers(region, shapely.points(route.vertices))
        if np.any(inside):
            reached[key] = int(np.nonzero(inside)[0][0])
    open_keys = [k for k in targets if k not in reached]
    kd = cKDTree(tree.points[: tree.size])
    kd_size = tree.size
    iterations = 0
    while open_keys and iterations < options.max_iterations:
        if iterations % 256 == 0 and time.perf_counter() - started > options.time_limit_s:
            break
        iterations += 1
        if rng.random() < beta:
            key = open_keys[int(rng.integers(len(open_keys)))]
            x0, y0, x1, y1 = targets[key].bounds
            x_rand = np.array([x0, y0]) + rng.random(2) * np.array([x1 - x0, y1 - y0])
        else:
            x_rand = lo + rng.random(2) * (hi - lo)
        nearest = _nearest(kd, kd_size, tree, x_rand)
        x_near = tree.points[nearest]
        delta = x_rand - x_near
        dist = float(np.hypot(*delta))
        if dist <= env.eps:
            continue
        x_new = x_rand if dist <= step else x_near + (step / dist) * delta
        x_new = _steer_valid(checker, x_near, x_new, tree.clearance_of(nearest, checker), truncate)
        if x_new is None:
            continue
        seg = shapely.LineString([x_near, x_new])
        hit_key, hit_t = None, 2.0
        for key in open_keys:
            piece = targets[key].intersection(seg)
            if piece.is_empty:
                continue
            t = min(seg.project(shapely.Point(c)) for c in _coords(piece)) / seg.length
            if t < hit_t:
                hit_key, hit_t = key, t
        if hit_key is not None:
            x_new = x_near + hit_t * (x_new - x_near)
        i = tree.add(x_new, nearest)
        if hit_key is not None:
            reached[hit_key] = i
            open_keys.remove(hit_key)
        if tree.size - kd_size >= max(64, kd_size // 4):
            kd = cKDTree(tree.points[: tree.size])
            kd_size = tree.size
    grown = tree.route()
    # rows of grown.edges are (parent, child) for child = 1..N-1; the first rows are the
    # original vertices' edges, so keep the original edge list and append the new rows
    new_edges = grown.edges[route.n_vertices - 1 :] if route.n_vertices > 0 else grown.edges
    edges = np.vstack([route.edges, new_edges]) if len(new_edges) else route.edges
    out = Route(grown.vertices, edges, route.coverage, route.representatives)
    return ExtensionResult(out, reached, tuple(open_keys), iterations)


def _coords(geom: shapely.Geometry) -> list[tuple[float, float]]:
    """All coordinates of a (multi-part) geometry."""
    return [tuple(c) for c in shapely.get_coordinates(geom).tolist()]


def warm_up() -> None:
    """Compile (or load from numba's cache) the RRT's kernels, with a planner's arg types.

    A short :func:`grow_rrt` on an L-shaped room compiles the block loop
    (:func:`_grow_block`, the clearance and crossing kernels) with the types a planner
    passes; the first plan of a process would otherwise pay the compilation inside its
    time budget.
    """
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    checker = ValidityChecker(Environment(square))
    checker.blocked_at(np.array([0.5, 0.5]), np.array([0.9, 0.9]), 0.0)
    # (fresh, writable arrays: numba compiles another specialisation for read-only ones)
    _first_cut_crossing(np.zeros(2), np.ones(2), np.eye(2), np.eye(2)[::-1].copy(), 1e-9)
    tree = _Tree.with_capacity(2)
    tree.add(np.zeros(2), -1, 0.0)
    tree.add(np.ones(2), 0, 0.0)
    _nearest_from(0, 1.0, 1, tree, np.full(2, 0.5))
    room = Environment([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [1.0, 1.0], [1.0, 2.0], [0.0, 2.0]])
    for truncate in (False, True):
        grow_rrt(room, seed=0, options=RRTOptions(max_iterations=300, truncate=truncate))
