"""The refiner: minimise v' of a plan's route with CasADi (SPEC.md section 9; issue 4).

Trust region with convex inner problems. Each outer iteration:

1. from the current route X_k compute the exact pair table (SPEC.md section 7): D_ij,
   L_ij, v';
2. build a safe corridor K_e inside P around every tree edge (:mod:`optim.corridor`),
   with trust-box half-width Delta;
3. solve with ipopt (CasADi ``nlpsol`` over SX, built once per outer iteration)::

       min  tau + rho |z - z_k|^2 (+ w * mean L_ij over unbounded pairs, see below)
       s.t. v_I L_ij(X(z)) / (D_ij v'_k) <= tau   for every pair with 0 < D_ij < inf
            both endpoints of every edge in its K_e
            |z - z_k|_inf <= Delta (trust box; for a sliding point along its cut)
            coverage points p = v + t (h - v), t in [0, 1], on their essential cut
            other representatives in R(v): two wedge half-planes at v, and the point in
            a safe corridor around the segment [v, p] (so that v sees it)

   with D_ij held fixed at X_k and smoothed norms sqrt(|d|^2 + eps_s^2); the problem is
   convex, the small proximal term rho keeps ipopt's iteration count low;
4. the candidate is checked exactly (every edge with ``env.segment_in_polygon``, every
   representative in R(v), no newly seen reflex vertex without a representative) and its
   exact v' recomputed; it is accepted only if it is better, else Delta is halved (the
   same solver is re-used, only the bounds change). A failed ipopt solve is a rejected
   step, never an exception.

Unbounded pairs (v'_ij = inf, D_ij = 0 < L_ij): they are attacked first. Their D_ij is 0
so they cannot enter the epigraph; instead the objective adds the mean length of their
tree paths (a shorter path sweeps a smaller union of shadows, SPEC.md section 4, which is
what separates R'_ij(p_i) from R'_ij(p_j)), while the finite pairs stay bounded by tau.
A step is accepted when it lowers the pair (number of unbounded pairs, largest finite
v'_ij) lexicographically. What remains unbounded is reported.

Two additions measured on the shared polygons (bench/refine.py): a second trust-region
run from the first one's result with the radius reset (``RefineOptions.restart``; the
first run often stops on one small-gain step), and a final collapse of edges shorter
than ``collapse_length`` (pair paths that converge towards length 0 reach v'_ij = 0
exactly). Differentiating D_ij through the vertex that defines its extreme chord
(SPEC.md section 9; central differences of the exact D_ij, first-order model in the
epigraph rows) was measured and not kept: on the 37 shared polygons up to 60 vertices
the second phase with it gave the same v' as the plain restart (within 2e-7 relative).
On the worst pairs inspected, D_ij was the distance between the two reflex vertices
themselves (D_ij <= d(v_i, v_j) always, since both pockets hold their vertex), so the
chord's rotation does not change it and only L_ij can be lowered.

Acceptance is by the exact v', so the returned route never has a larger v' than the
input, never leaves P, keeps the topology, keeps every coverage point on its cut and
every representative in R(v).
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from enum import StrEnum
from typing import Any, ClassVar

import casadi as ca
import numpy as np
import shapely
from numpy.typing import NDArray
from scipy.optimize import linprog

from optim.corridor import Corridor, CorridorBuilder
from proute.geometry import Environment
from proute.pipeline import BUDGET_EXHAUSTED, TABLE_SECONDS, Plan, Stage
from proute.route import Route, edge_index
from proute.speeds import SpeedReport, compute_speeds

__all__ = [
    "CollapseReport",
    "InnerSolve",
    "PhaseReport",
    "RefineOptions",
    "RefineReport",
    "StopReason",
    "UnboundedReport",
    "refine",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class RefineOptions:
    """Numerical settings of the refiner (all lengths relative to diam(P)).

    Attributes
    ----------
    initial_radius, min_radius, max_radius
        Trust-box half-width Delta: start, stop below, cap.
    rel_tol
        Stop when an accepted step gains less than this relative decrease of v'.
    proximal
        rho of the proximal term rho |z - z_k|^2.
    smoothing
        eps_s of the smoothed norms sqrt(|d|^2 + eps_s^2).
    margin
        Corridor and wedge half-planes are tightened by this much (where there is room)
        so that ipopt's tiny constraint violations never put an edge outside P.
    unbounded_weight
        Weight of the mean path length of unbounded pairs in the objective.
    restart
        After the first trust-region run stops, run a second one from its result with
        the trust radius reset to ``initial_radius`` (measured on the shared polygons:
        the first run often stops on one small-gain step, see bench/refine.py).
    collapse_length
        Final polish: tree edges shorter than this are collapsed to a point where the
        vertices' roles allow it (see :func:`_collapse_short_edges`); kept only if the
        exact v' decreases.
    active_fraction
        Active set (issue 15): only finite pairs with v'_ij >= this fraction of the
        largest finite v'_ij enter the epigraph of the inner problem; a pair once active
        stays active. Acceptance still uses the exact v' of every pair, so this changes
        the model's size, never the guarantee. 0 puts every pair in (the former model).
        Measured on office-17-0 (124 vertices, 1770 pairs): with every pair one ipopt
        solve took 10-26 s and the first hit ``max_iter``.
    accept_inexact
        An ipopt run stopped by ``max_iter`` or ``max_wall_time`` still proposes its
        last (finite) iterate to the exact checks, which accept it only if it is valid
        and lowers v' (the record says ``inexact``). Measured on office-17-0: the
        first two solves stopped at 300 iterations and were thrown away before.
    ipopt
        Extra ipopt options (e.g. ``{"max_iter": 1}``), merged over the defaults.
    """

    initial_radius: float = 0.05
    min_radius: float = 1e-5
    max_radius: float = 0.5
    rel_tol: float = 1e-4
    proximal: float = 0.1
    smoothing: float = 1e-4
    margin: float = 1e-7
    unbounded_weight: float = 1.0
    restart: bool = True
    collapse_length: float = 1e-4
    active_fraction: float = 0.5
    accept_inexact: bool = True
    ipopt: Mapping[str, Any] | None = None


#: ipopt settings: quiet (issue 4), bounded work per inner solve. Measured on shared
#: polygons of 20-40 vertices: the adaptive barrier update and eps_s = 1e-4 (scaled) cut
#: the inner iterations from 100-300 (many hitting max_iter) to about 20-60. max_iter 60
#: (was 300; issue 15): on office-17-0 (124 vertices) a first solve ran 300 iterations
#: (~15 s) where the iterate after 60, checked exactly (``accept_inexact``), already
#: took v' from 10.8 to 3.5; with 60 the 40 s run reached 2.17 instead of 3.52.
IPOPT_DEFAULTS: dict[str, Any] = {
    "print_level": 0,
    "sb": "yes",
    "max_iter": 60,
    "tol": 1e-9,
    "mu_strategy": "adaptive",
}


class StopReason(StrEnum):
    """Why the refiner stopped (the report's ``stop_reason``; issue 14 item 4).

    A ``str`` enum, so the plan document keeps the same strings.
    """

    ITERATION_LIMIT = "iteration limit"
    TIME_LIMIT = "time limit"
    TRUST_RADIUS = "trust radius below minimum"
    SMALL_GAIN = "small relative gain"
    NO_PAIRS = "nothing to refine (no pair with 0 < v'_ij)"
    NOT_MOVABLE = "nothing to refine (no movable vertex)"
    ZERO = "v' is 0"

    @property
    def converged(self) -> bool:
        """Whether the trust region converged (not stopped by a budget)."""
        return self in (
            StopReason.TRUST_RADIUS,
            StopReason.SMALL_GAIN,
            StopReason.NO_PAIRS,
            StopReason.NOT_MOVABLE,
            StopReason.ZERO,
        )


# ------------------------------------------------------------------------------ report
def _v(x: float) -> float | None:
    """A v' as the plan document writes it: null when unbounded."""
    return None if math.isinf(x) else float(x)


@dataclass(frozen=True)
class InnerSolve:
    """One outer iteration: its inner ipopt solve and what became of its candidate.

    Attributes
    ----------
    iteration, phase
        Outer iteration (over both phases) and trust-region run (1: the restart).
    trust_radius
        Delta in user units.
    status, ipopt_iterations
        ipopt's return status (or ``"exception: ..."``) and iteration count.
    pinned_vertices
        Vertices held fixed for want of room (:func:`_pinned`).
    accepted
        Whether the candidate became the route.
    inexact
        An ipopt run stopped by a budget whose last iterate was checked (``accept_inexact``).
    reason
        Why the candidate was rejected (None when accepted).
    v_prime, n_unbounded
        The exact v' (``math.inf`` when unbounded) and unbounded pair count of the
        candidate; None when it was not scored (a failed solve, an inadmissible route).
    """

    iteration: int
    phase: int
    trust_radius: float
    status: str
    ipopt_iterations: int
    pinned_vertices: int
    accepted: bool = False
    inexact: bool = False
    reason: str | None = None
    v_prime: float | None = None
    n_unbounded: int | None = None

    def to_dict(self) -> dict[str, Any]:
        """The ``refinement.inner_solves`` entry (optional keys only when they apply)."""
        out: dict[str, Any] = {
            "iteration": self.iteration,
            "phase": self.phase,
            "trust_radius": self.trust_radius,
            "status": self.status,
            "ipopt_iterations": self.ipopt_iterations,
            "pinned_vertices": self.pinned_vertices,
            "accepted": self.accepted,
        }
        if self.inexact:
            out["inexact"] = True
        if self.v_prime is not None:
            out["v_prime"] = _v(self.v_prime)
            out["n_unbounded"] = self.n_unbounded
        if self.reason is not None:
            out["reason"] = self.reason
        return out


@dataclass(frozen=True)
class PhaseReport:
    """One trust-region run (phase 0, then the restart of ``RefineOptions.restart``)."""

    phase: int
    v_prime_before: float
    v_prime_after: float
    accepted_steps: int
    stop_reason: StopReason

    def to_dict(self) -> dict[str, Any]:
        """The ``refinement.phases`` entry."""
        return {
            "phase": self.phase,
            "v_prime_before": _v(self.v_prime_before),
            "v_prime_after": _v(self.v_prime_after),
            "accepted_steps": self.accepted_steps,
            "stop_reason": self.stop_reason.value,
        }


@dataclass(frozen=True)
class CollapseReport:
    """The final polish (:func:`_collapse_short_edges`).

    ``v_prime`` is the exact v' of the collapsed route (``math.inf`` when unbounded), None
    when no admissible collapse was scored.
    """

    tried: bool = False
    accepted: bool = False
    v_prime: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """The ``refinement.collapse`` object."""
        out: dict[str, Any] = {"tried": self.tried, "accepted": self.accepted}
        if self.v_prime is not None:
            out["v_prime"] = _v(self.v_prime)
        return out


@dataclass(frozen=True)
class UnboundedReport:
    """How the unbounded pairs (D_ij = 0) were handled (module docstring)."""

    pairs_before: int
    pairs_after: int
    unserved_reflex_vertices: tuple[int, ...]
    note: str

    METHOD: ClassVar[str] = (
        "unbounded pairs (D_ij = 0) are attacked first: the inner objective adds the mean "
        "tree-path length of those pairs (shorter paths sweep smaller shadow unions), "
        "finite pairs stay bounded by tau, and a step is accepted when it lowers "
        "(number of unbounded pairs, largest finite v'_ij) lexicographically"
    )

    def to_dict(self) -> dict[str, Any]:
        """The ``refinement.unbounded`` object."""
        return {
            "pairs_before": self.pairs_before,
            "pairs_after": self.pairs_after,
            "unserved_reflex_vertices": list(self.unserved_reflex_vertices),
            "method": self.METHOD,
            "note": self.note,
        }


@dataclass(frozen=True)
class RefineReport:
    """What :func:`refine` did (the plan document's ``refinement``; issue 14 item 4).

    Like an OMPL planner's status, :attr:`stop_reason` says why it stopped. v' values
    are ``math.inf`` when unbounded (null in :meth:`to_dict`).

    Attributes
    ----------
    v_prime_before, v_prime_after, bounded_before, bounded_after
        v' of the input and the refined route, and whether each is finite.
    accepted_steps
        Steps that became the route (both phases).
    trust_radius_history
        Delta of every outer iteration, user units.
    inner_solves
        One :class:`InnerSolve` per outer iteration.
    stop_reason
        Why the last phase stopped.
    phases
        One :class:`PhaseReport` per trust-region run.
    model_builds
        nlpsol builds (a model is re-used while its structure holds, :class:`_Model`).
    active_pairs, pairs
        Pairs that entered the epigraph at some point, and pairs of the final table.
    collapse
        The final polish.
    geometry_seconds, solver_seconds, seconds
        Wall time in corridors and exact checks, in model building and ipopt, in all.
    unbounded
        How unbounded pairs were handled.
    slide_representatives
        The option the refiner ran with.
    seed
        The refined plan's seed (the refiner itself draws no random numbers).
    """

    v_prime_before: float
    v_prime_after: float
    bounded_before: bool
    bounded_after: bool
    accepted_steps: int
    trust_radius_history: tuple[float, ...]
    inner_solves: tuple[InnerSolve, ...]
    stop_reason: StopReason
    phases: tuple[PhaseReport, ...]
    model_builds: int
    active_pairs: int
    pairs: int
    collapse: CollapseReport
    geometry_seconds: float
    solver_seconds: float
    seconds: float
    unbounded: UnboundedReport
    slide_representatives: bool
    seed: int | None

    @property
    def outer_iterations(self) -> int:
        """Outer iterations run (one inner solve each)."""
        return len(self.inner_solves)

    @property
    def converged(self) -> bool:
        """Whether the trust region converged (:attr:`StopReason.converged`)."""
        return self.stop_reason.converged

    def to_dict(self) -> dict[str, Any]:
        """The plan document's ``refinement`` object (docs/api.md; key order is part of it)."""
        return {
            "v_prime_before": _v(self.v_prime_before),
            "v_prime_after": _v(self.v_prime_after),
            "bounded_before": self.bounded_before,
            "bounded_after": self.bounded_after,
            "outer_iterations": self.outer_iterations,
            "accepted_steps": self.accepted_steps,
            "trust_radius_history": list(self.trust_radius_history),
            "inner_solves": [s.to_dict() for s in self.inner_solves],
            "stop_reason": self.stop_reason.value,
            "converged": self.converged,
            "phases": [p.to_dict() for p in self.phases],
            "model_builds": self.model_builds,
            "active_pairs": self.active_pairs,
            "pairs": self.pairs,
            "collapse": self.collapse.to_dict(),
            "seconds": {
                "geometry": self.geometry_seconds,
                "solver": self.solver_seconds,
                "total": self.seconds,
            },
            "unbounded": self.unbounded.to_dict(),
            "slide_representatives": self.slide_representatives,
            "seed": self.seed,
        }


# ----------------------------------------------------------------------------- scoring
@dataclass(frozen=True)
class _Score:
    """Exact evaluation of a route: the acceptance key and its speed report."""

    speeds: SpeedReport
    n_unbounded: int
    finite_max: float

    @property
    def key(self) -> tuple[int, float]:
        return (self.n_unbounded, self.finite_max)


def _score(env: Environment, route: Route, v_i: float, unserved: tuple[int, ...]) -> _Score:
    return _score_of(compute_speeds(env, route, intruder_speed=v_i, unserved=unserved))


def _score_of(speeds: SpeedReport) -> _Score:
    finite = [p.speed for p in speeds.pairs if math.isfinite(p.speed)]
    n_inf = sum(1 for p in speeds.pairs if math.isinf(p.speed))
    return _Score(speeds, n_inf, max(finite, default=0.0))


def _better(new: _Score, old: _Score) -> bool:
    if new.n_unbounded != old.n_unbounded:
        return new.n_unbounded < old.n_unbounded
    return new.finite_max < old.finite_max * (1.0 - 1e-12)


# ----------------------------------------------------------------------------- layout
@dataclass(frozen=True)
class _Layout:
    """How route vertices map to optimisation variables z (scaled coordinates).

    ``kind[i]`` is ``"fixed"``, ``"free"`` (two variables) or ``"slide"`` (one variable t,
    position ``base[i] + t * direction[i]``).
    """

    kind: tuple[str, ...]
    offset: tuple[int, ...]
    base: FloatArray
    direction: FloatArray
    n_var: int


@dataclass(frozen=True)
class _Frame:
    """Scaled coordinates x~ = (x - origin) / scale (scale = diam(P))."""

    origin: FloatArray
    scale: float

    def to_scaled(self, x: FloatArray) -> FloatArray:
        return (np.asarray(x, dtype=float) - self.origin) / self.scale

    def to_user(self, x: FloatArray) -> FloatArray:
        return self.origin + self.scale * np.asarray(x, dtype=float)


def _base_roles(
    env: Environment, route: Route, slide: bool
) -> tuple[dict[int, int], set[int], list[tuple[int, int]]]:
    """Sliding coverage vertices, fixed vertices, and (rep vertex, reflex vertex) needing R(v).

    Returns
    -------
    slide_cut
        vertex -> essential cut id along which it slides.
    fixed
        vertices that do not move.
    star
        (vertex, reflex vertex) pairs whose R(v) membership needs explicit constraints.
    """
    cuts = env.essential_cuts
    on_cuts: dict[int, list[int]] = {}
    for cid, vertex in route.coverage.items():
        on_cuts.setdefault(vertex, []).append(cid)
    fixed: set[int] = set()
    slide_cut: dict[int, int] = {}
    if not slide:
        fixed |= set(route.protected)
    for vertex, cids in on_cuts.items():
        if vertex in fixed:
            continue
        if len(cids) > 1 or cuts[cids[0]].length <= env.eps:
            fixed.add(vertex)
        else:
            slide_cut[vertex] = cids[0]
    star: list[tuple[int, int]] = []
    for rep in route.representatives:
        if rep.vertex in fixed:
            continue
        sliding = slide_cut.get(rep.vertex)
        if sliding is not None and cuts[sliding].vertex == rep.reflex_vertex:
            continue  # every point of a cut of v lies in R(v) (SPEC.md section 2)
        star.append((rep.vertex, rep.reflex_vertex))
    return slide_cut, fixed, star


def _layout(
    env: Environment, route: Route, frame: _Frame, slide_cut: dict[int, int], fixed: set[int]
) -> _Layout:
    n = route.n_vertices
    kind: list[str] = []
    offset: list[int] = []
    base = np.zeros((n, 2))
    direction = np.zeros((n, 2))
    n_var = 0
    for i in range(n):
        offset.append(n_var)
        if i in fixed:
            kind.append("fixed")
        elif i in slide_cut:
            seg = env.essential_cuts[slide_cut[i]].segment
            base[i] = frame.to_scaled(seg[0])
            direction[i] = (seg[1] - seg[0]) / frame.scale
            kind.append("slide")
            n_var += 1
        else:
            kind.append("free")
            n_var += 2
    return _Layout(tuple(kind), tuple(offset), base, direction, n_var)


def _initial_z(layout: _Layout, route: Route, frame: _Frame) -> FloatArray:
    z = np.zeros(layout.n_var)
    scaled = frame.to_scaled(route.vertices)
    for i, kind in enumerate(layout.kind):
        o = layout.offset[i]
        if kind == "free":
            z[o : o + 2] = scaled[i]
        elif kind == "slide":
            d = layout.direction[i]
            z[o] = float(np.clip((scaled[i] - layout.base[i]) @ d / (d @ d), 0.0, 1.0))
    return z


def _trust_bounds(layout: _Layout, z: FloatArray, delta: float) -> tuple[FloatArray, FloatArray]:
    lo = np.empty_like(z)
    hi = np.empty_like(z)
    for i, kind in enumerate(layout.kind):
        o = layout.offset[i]
        if kind == "free":
            lo[o : o + 2] = z[o : o + 2] - delta
            hi[o : o + 2] = z[o : o + 2] + delta
        elif kind == "slide":
            step = delta / float(np.hypot(*layout.direction[i]))
            lo[o] = max(0.0, z[o] - step)
            hi[o] = min(1.0, z[o] + step)
    return lo, hi


def _positions_from_z(
    layout: _Layout,
    z: FloatArray,
    route: Route,
    frame: _Frame,
    env: Environment,
    slide_cut: dict[int, int],
) -> FloatArray:
    """User-coordinate vertices for z; fixed vertices keep their exact input values."""
    out = np.array(route.vertices, dtype=float)
    for i, kind in enumerate(layout.kind):
        o = layout.offset[i]
        if kind == "free":
            out[i] = frame.to_user(z[o : o + 2])
        elif kind == "slide":
            seg = env.essential_cuts[slide_cut[i]].segment
            t = float(np.clip(z[o], 0.0, 1.0))
            out[i] = seg[0] + t * (seg[1] - seg[0])
    return out


# ----------------------------------------------------------------------- inner problem
@dataclass(frozen=True)
class _Model:
    """One built nlpsol of step 3, re-used across outer iterations (issue 15).

    Everything that changes between outer iterations of one topology enters as a
    parameter ``p = [X, z_ref, coef, N, C]``: X the scaled positions of all vertices (the
    fixed ones are read from it), z_ref the proximal centre, coef the epigraph
    coefficients v_I scale / (D_ij v_ref), and the half-plane rows ``N_r . x(slot_r) + C_r
    <= -margin_r``, padded to a power-of-two number of slots per movable vertex (a padded
    slot is ``0 . x - 1 <= 0``). So a model is rebuilt only when the layout (which vertices
    move), the active pairs, the unbounded pairs or the row bucket change, and not for a
    new route, trust radius or D_ij.
    """

    solver: ca.Function
    slot_vertex: tuple[int, ...]
    n_pair: int
    wall_time: float


@dataclass(frozen=True)
class _Inner:
    """The current inner problem: a model plus its parameter values at X_k."""

    model: _Model
    layout: _Layout
    z_k: FloatArray
    affine: list[tuple[list[int], FloatArray, float]]
    params: FloatArray
    slot_of_row: NDArray[np.int64]
    n_pair: int
    tau0: float
    n_pinned: int


def _build_model(
    layout: _Layout,
    n_vertices: int,
    edges: list[list[int]],
    slot_vertex: tuple[int, ...],
    pair_paths: list[list[int]],
    unbounded_paths: list[list[int]],
    options: RefineOptions,
    wall_time: float,
) -> _Model:
    """The parametric SX nlpsol of step 3 (SPEC.md section 9); see :class:`_Model`."""
    z = ca.SX.sym("z", layout.n_var)
    tau = ca.SX.sym("tau")
    x_all = ca.SX.sym("X", 2 * n_vertices)
    z_ref = ca.SX.sym("z_ref", layout.n_var)
    coef = ca.SX.sym("coef", len(pair_paths))
    m = len(slot_vertex)
    normals = ca.SX.sym("N", 2 * m)
    consts = ca.SX.sym("C", m)
    pos: list[Any] = []
    for i, kind in enumerate(layout.kind):
        o = layout.offset[i]
        if kind == "free":
            pos.append(z[o : o + 2])
        elif kind == "slide":
            pos.append(ca.DM(layout.base[i]) + z[o] * ca.DM(layout.direction[i]))
        else:
            pos.append(x_all[2 * i : 2 * i + 2])
    eps2 = options.smoothing**2
    edge_len = []
    for a, b in edges:
        d = pos[b] - pos[a]
        edge_len.append(ca.sqrt(ca.dot(d, d) + eps2))
    g: list[Any] = []
    for r, vertex in enumerate(slot_vertex):
        g.append(ca.dot(normals[2 * r : 2 * r + 2], pos[vertex]) + consts[r])
    for q, path in enumerate(pair_paths):
        g.append(coef[q] * ca.sum1(ca.vertcat(*[edge_len[e] for e in path])) - tau)
    f = tau + options.proximal * ca.sumsqr(z - z_ref)
    if unbounded_paths:
        lengths = [ca.sum1(ca.vertcat(*[edge_len[e] for e in path])) for path in unbounded_paths]
        f = f + options.unbounded_weight * ca.sum1(ca.vertcat(*lengths)) / len(lengths)
    ipopt = {**IPOPT_DEFAULTS, "max_wall_time": wall_time, **dict(options.ipopt or {})}
    opts = {"print_time": 0, **{f"ipopt.{k}": v for k, v in ipopt.items()}}
    nlp = {
        "x": ca.vertcat(z, tau),
        "p": ca.vertcat(x_all, z_ref, coef, normals, consts),
        "f": f,
        "g": ca.vertcat(*g) if g else ca.SX(0, 1),
    }
    solver = ca.nlpsol("refine_inner", "ipopt", nlp, opts)
    return _Model(solver, slot_vertex, len(pair_paths), wall_time)


def _row_slots(
    layout: _Layout, rows: list[tuple[int, FloatArray, float]], kept: list[int]
) -> tuple[tuple[int, ...], NDArray[np.int64]]:
    """Slot layout of the kept rows: per movable vertex, a power-of-two number of slots.

    Each vertex's bucket is the next power of two >= its row count (at least 2), so
    that small changes of the corridors keep the same model.
    """
    movable = [i for i, kind in enumerate(layout.kind) if kind != "fixed"]
    count = dict.fromkeys(movable, 0)
    for r in kept:
        count[rows[r][0]] += 1
    first: dict[int, int] = {}
    slot_vertex: list[int] = []
    for vertex in movable:
        per = 2
        while per < count[vertex]:
            per *= 2
        first[vertex] = len(slot_vertex)
        slot_vertex.extend([vertex] * per)
    used = dict.fromkeys(movable, 0)
    slot_of_row = np.empty(len(kept), dtype=np.int64)
    for q, r in enumerate(kept):
        vertex = rows[r][0]
        slot_of_row[q] = first[vertex] + used[vertex]
        used[vertex] += 1
    return tuple(slot_vertex), slot_of_row


def _binding(
    affine: list[tuple[list[int], FloatArray, float]],
    kept: list[int],
    lo: FloatArray,
    hi: FloatArray,
    margin: float,
) -> tuple[list[tuple[list[int], FloatArray, float]], list[int]]:
    """The rows that can bind inside the trust box (the others hold on all of it).

    A corridor has one half-plane per polygon edge meeting its box, most of them far
    from the edge: measured on office-17-0 (124 vertices), up to 256 rows per vertex,
    12288 in all, which made each ipopt iteration slow. A row whose maximum over the
    vertex's trust box is below ``-2 margin`` is left out; it stays redundant while the
    same model is re-solved with a smaller trust radius (the box only shrinks).
    """
    out_affine = []
    out_kept = []
    for (ids, coef, const), r in zip(affine, kept, strict=True):
        top = float(np.sum(np.maximum(coef * lo[ids], coef * hi[ids]))) + const
        if top > -2.0 * margin:
            out_affine.append((ids, coef, const))
            out_kept.append(r)
    return out_affine, out_kept


def _parameters(
    route: Route,
    frame: _Frame,
    z_k: FloatArray,
    coefs: list[float],
    rows: list[tuple[int, FloatArray, float]],
    kept: list[int],
    slot_of_row: NDArray[np.int64],
    n_slots: int,
) -> FloatArray:
    """The parameter vector ``[X, z_ref, coef, N, C]`` of a :class:`_Model`."""
    normals = np.zeros((n_slots, 2))
    consts = np.full(n_slots, -1.0)  # a padded slot: 0 . x - 1 <= 0 always holds
    for q, r in enumerate(kept):
        _, n, c = rows[r]
        normals[slot_of_row[q]] = n
        consts[slot_of_row[q]] = -c
    return np.concatenate(
        [
            frame.to_scaled(route.vertices).ravel(),
            z_k,
            np.asarray(coefs, float),
            normals.ravel(),
            consts,
        ]
    )


#: ipopt stops whose last iterate is still worth the exact checks (a budget ran out; the
#: iterate is finite, usually feasible and better than X_k).
_INEXACT = frozenset({"Maximum_Iterations_Exceeded", "Maximum_WallTime_Exceeded"})

#: Rows whose coefficients are all below this (scaled units) are constant in z.
_CONSTANT_ROW = 1e-12


def _affine_rows(
    layout: _Layout, rows: list[tuple[int, FloatArray, float]]
) -> tuple[list[tuple[list[int], FloatArray, float]], list[int]]:
    """Each half-plane row n . x~(vertex) <= c as (variable ids, coefficients, constant)."""
    out = []
    kept = []
    for r, (vertex, n, c) in enumerate(rows):
        kind = layout.kind[vertex]
        o = layout.offset[vertex]
        if kind == "free":
            coef, const = np.asarray(n, dtype=float), -c
        elif kind == "slide":
            coef = np.array([float(n @ layout.direction[vertex])])
            const = float(n @ layout.base[vertex]) - c
        else:
            continue
        if np.max(np.abs(coef)) <= _CONSTANT_ROW:
            # a cut along the row's line: the row does not depend on t and holds at z_k
            continue
        out.append(([o, o + 1] if kind == "free" else [o], coef, const))
        kept.append(r)
    return out, kept


def _room(
    affine: list[tuple[list[int], FloatArray, float]],
    lo: FloatArray,
    hi: FloatArray,
    cap: float,
) -> dict[tuple[int, ...], tuple[list[int], float]]:
    """Per vertex (its variable ids): its rows and the room left by them in the trust box.

    Every row involves one vertex, so room is decided per vertex: the largest common
    slack s <= cap of its rows over its trust box (a tiny LP; 0 when none).
    """
    by_ids: dict[tuple[int, ...], list[int]] = {}
    for r, (ids, _, _) in enumerate(affine):
        by_ids.setdefault(tuple(ids), []).append(r)
    out: dict[tuple[int, ...], tuple[list[int], float]] = {}
    centre = 0.5 * (lo + hi)
    for key, rows in by_ids.items():
        cols = list(key)
        # fast path (most vertices): the box centre already has slack >= cap on every
        # row, so the LP's optimum is the cap (measured: 144 HiGHS calls were 2.6 s of
        # one office-floor refinement)
        slack = min(-(float(affine[r][1] @ centre[cols]) + affine[r][2]) for r in rows)
        if slack >= cap:
            out[key] = (rows, cap)
            continue
        a_ub = np.array([np.append(affine[r][1], 1.0) for r in rows])
        b_ub = np.array([-affine[r][2] for r in rows])
        bounds = [(lo[c], hi[c]) for c in cols] + [(None, cap)]
        cost = np.zeros(len(cols) + 1)
        cost[-1] = -1.0
        res = linprog(cost, A_ub=a_ub, b_ub=b_ub, bounds=bounds, method="highs")
        out[key] = (rows, max(0.0, float(-res.fun)) if res.status == 0 else 0.0)
    return out


def _margins(
    affine: list[tuple[list[int], FloatArray, float]],
    lo: FloatArray,
    hi: FloatArray,
    margin: float,
) -> FloatArray:
    """Per-row tightening: ``min(margin, room / 2)`` of the row's vertex (see :func:`_room`)."""
    out = np.zeros(len(affine))
    for rows, room in _room(affine, lo, hi, margin).values():
        out[rows] = min(margin, 0.5 * room)
    return out


def _pinned(
    layout: _Layout,
    affine: list[tuple[list[int], FloatArray, float]],
    z_k: FloatArray,
    delta: float,
    margin: float,
) -> set[int]:
    """Vertices whose rows leave (almost) no room: held fixed for this outer iteration.

    A vertex pinned between opposite walls (a tree edge grazing reflex vertices on both
    sides, a representative on its wedge ray with an edge along it) cannot take the
    margin, and ipopt's tiny violations would then put it outside P by more than eps.
    """
    lo, hi = _trust_bounds(layout, z_k, delta)
    first = {layout.offset[i]: i for i, kind in enumerate(layout.kind) if kind != "fixed"}
    return {
        first[ids[0]]
        for ids, (_, room) in _room(affine, lo, hi, margin).items()
        if room < 1e-3 * margin
    }


# ----------------------------------------------------------------------- constraints
def _corridor_rows(
    corridors: list[Corridor], route: Route, frame: _Frame
) -> list[tuple[int, FloatArray, float]]:
    """Rows (vertex, normal, scaled offset): both endpoints of every edge in its K_e."""
    rows = []
    for corridor, (a, b) in zip(corridors, route.edges.tolist(), strict=True):
        for n, c in zip(corridor.normals, corridor.offsets, strict=True):
            c_scaled = float((c - n @ frame.origin) / frame.scale)
            rows.append((a, n, c_scaled))
            rows.append((b, n, c_scaled))
    return rows


def _star_rows(
    env: Environment,
    route: Route,
    frame: _Frame,
    star: list[tuple[int, int]],
    builder: CorridorBuilder,
    delta_user: float,
) -> tuple[list[tuple[int, FloatArray, float]], set[int]]:
    """Rows keeping representative points in R(v): wedge + a visibility corridor from v.

    Returns the rows and the vertices whose visibility corridor is frozen.
    """
    rows: list[tuple[int, FloatArray, float]] = []
    frozen: set[int] = set()
    if not star:
        return rows, frozen
    segments = np.array([[env.vertices[k], route.vertices[vertex]] for vertex, k in star])
    corridors = builder.corridors(segments, delta_user)
    for (vertex, k), corridor in zip(star, corridors, strict=True):
        if corridor.frozen:
            frozen.add(vertex)
            continue
        v = env.vertices[k]
        d_plus, d_minus = env.wedge_directions(k)
        mid = d_plus + d_minus
        for d in (d_plus, d_minus):
            sign = np.sign(d[0] * mid[1] - d[1] * mid[0])
            # in the wedge: sign * cross(d, x - v) >= 0, i.e. n . x <= n . v
            n = -sign * np.array([-d[1], d[0]])
            rows.append((vertex, n, float((n @ v - n @ frame.origin) / frame.scale)))
        for n, c in zip(corridor.normals, corridor.offsets, strict=True):
            rows.append((vertex, n, float((c - n @ frame.origin) / frame.scale)))
    return rows, frozen


def _pair_data(
    route: Route,
    speeds: SpeedReport,
    frame: _Frame,
    v_i: float,
    v_ref: float,
    active: set[tuple[int, int]],
) -> tuple[list[tuple[tuple[int, int], list[int], float]], list[tuple[tuple[int, int], list[int]]]]:
    """Epigraph rows (pair, path edges, coefficient) of the active finite pairs; unbounded ones.

    Only the pairs in ``active`` enter the epigraph (issue 15: the pairs near the
    maximum; acceptance still uses the exact v' of every pair). Every unbounded pair
    enters the objective.
    """
    edge_id = edge_index(route.edges)
    reps = route.representatives
    finite: list[tuple[tuple[int, int], list[int], float]] = []
    unbounded: list[tuple[tuple[int, int], list[int]]] = []
    for row in speeds.pairs:
        if row.distance is None or row.speed == 0.0:
            continue
        key = (row.i, row.j)
        if math.isfinite(row.speed) and key not in active:
            continue
        path = route.index.path(reps[row.i].vertex, reps[row.j].vertex)
        edges = [edge_id[(min(a, b), max(a, b))] for a, b in itertools.pairwise(path)]
        if not edges:
            continue
        if math.isinf(row.speed):
            unbounded.append((key, edges))
        else:
            finite.append((key, edges, v_i * frame.scale / (row.distance * v_ref)))
    return finite, unbounded


def _near_max(speeds: SpeedReport, finite_max: float, fraction: float) -> set[tuple[int, int]]:
    """Finite pairs with v'_ij >= fraction * (largest finite v'_ij) (the active set)."""
    return {
        (row.i, row.j)
        for row in speeds.pairs
        if math.isfinite(row.speed) and row.speed > 0.0 and row.speed >= fraction * finite_max
    }


# ------------------------------------------------------------------------ verification
def _unseen_watch(env: Environment, route: Route, unserved: tuple[int, ...]) -> list[Any]:
    """Vis polygons of reflex vertices without a representative that the route does not see.

    A refined route must keep not seeing them (SPEC.md section 6: every reflex vertex the
    route sees needs a representative).
    """
    represented = {r.reflex_vertex for r in route.representatives} | set(unserved)
    geom = _route_geometry(route)
    watch = []
    for k in env.reflex_vertices:
        if k in represented:
            continue
        vis = shapely.Polygon(env.visibility_polygon(env.vertices[k])).buffer(10 * env.eps)
        if not vis.intersects(geom):
            shapely.prepare(vis)
            watch.append(vis)
    return watch


def _route_geometry(route: Route) -> Any:
    if len(route.edges) == 0:
        return shapely.MultiPoint(route.vertices)
    return shapely.MultiLineString(list(route.segments()))


def _violation(
    env: Environment,
    route: Route,
    star: list[tuple[int, int]],
    watch: list[Any],
    route_env: Environment | None = None,
) -> str | None:
    """Why a candidate route is not admissible, or None (exact predicates).

    ``route_env``: where the edges must lie (P (-) r with a footprint; default P).
    """
    for e, (a, b) in enumerate(route.edges.tolist()):
        if not (route_env or env).segment_in_polygon(route.vertices[a], route.vertices[b]):
            return f"edge {e} leaves P" if route_env is None else f"edge {e} leaves P (-) r"
    for vertex, k in star:
        p = route.vertices[vertex]
        if not (env.in_wedge(k, p)[0] and env.segment_in_polygon(env.vertices[k], p)):
            return f"representative vertex {vertex} leaves R({k})"
    if watch:
        geom = _route_geometry(route)
        for vis in watch:
            if vis.intersects(geom):
                return "route would see a reflex vertex without a representative"
    return None


# ------------------------------------------------------------------------------ driver
def refine(
    plan: Plan,
    *,
    slide_representatives: bool = True,
    max_iterations: int = 30,
    time_limit_s: float = 60.0,
    options: RefineOptions | None = None,
    progress: Callable[[float], None] | None = None,
) -> Plan:
    """Refine a plan's route to lower v' (SPEC.md section 9; issue 4).

    Parameters
    ----------
    plan
        A plan from :func:`proute.pipeline.plan` (its last stage is refined).
    slide_representatives
        Let coverage points slide along their essential cuts and other representative
        points move within R(v). False holds every coverage and representative point;
        only the free vertices move.
    max_iterations
        Outer (trust-region) iterations, one inner solve each.
    time_limit_s
        Wall-clock budget; the best route found so far is returned when it runs out, and
        the stage's status is then ``budget_exhausted`` (issue 15). 0 runs nothing.
    options
        Numerical settings, :class:`RefineOptions`.
    progress
        Called after every outer iteration with the share of the budget used, in [0, 1]
        (the larger of iterations / ``max_iterations`` and seconds / ``time_limit_s``);
        exceptions it raises abort the refinement (a cancelled job).

    Returns
    -------
    Plan
        With stage ``"refined"`` and ``extras["refinement"]``, the report
        (:meth:`RefineReport.to_dict`): v' before and after, outer iterations, accepted
        steps, trust-radius history (user units), ipopt status and iterations per inner
        solve, seconds in geometry and in the solver, how unbounded pairs were handled,
        and the :class:`StopReason`.
    """
    opts = options or RefineOptions()
    t_start = time.perf_counter()
    env, route, v_i = plan.env, plan.route, plan.intruder_speed
    unserved = tuple(plan.unserved)
    lo_b = env.vertices.min(axis=0)
    frame = _Frame(origin=lo_b, scale=env.diam)
    t_geometry = 0.0
    t_solver = 0.0

    t0 = time.perf_counter()
    # the plan's speeds are those of its route (Plan's invariant): not recomputed
    current = _score_of(plan.speeds)
    score_in = current
    slide_cut, base_fixed, star = _base_roles(env, route, slide_representatives)
    watch = _unseen_watch(env, route, unserved)
    builder = CorridorBuilder(env)
    # issue 18: with a footprint the route's edges stay in P (-) r; the visibility
    # corridors of representatives (builder) stay in P
    route_env = plan.route_env or env
    route_builder = builder if route_env is env else CorridorBuilder(route_env)
    t_geometry += time.perf_counter() - t0

    history: list[float] = []
    solves: list[InnerSolve] = []
    models: dict[Any, _Model] = {}
    builds = 0
    # seconds of the last exact table (a step ends with one); before the first, the
    # table of the input route as the pipeline timed it
    last_step = float(plan.extras.get(TABLE_SECONDS, 0.0))
    active: set[tuple[int, int]] = set()
    accepted = 0
    stop = StopReason.ITERATION_LIMIT
    movable = any(i not in base_fixed for i in range(route.n_vertices))
    if not current.speeds.pairs or (current.finite_max == 0.0 and current.n_unbounded == 0):
        stop = StopReason.NO_PAIRS
        max_iterations = 0
    elif not movable or len(route.edges) == 0:
        stop = StopReason.NOT_MOVABLE
        max_iterations = 0

    # Phase 1 (options.restart) restarts the trust region from phase 0's result; both
    # accept only exact decreases of v'.
    phases = [0, 1] if opts.restart else [0]
    phase_reports: list[PhaseReport] = []
    iteration = 0
    for phase in phases:
        delta = opts.initial_radius
        inner: _Inner | None = None
        phase_start = current
        phase_accepted = 0
        phase_stop = StopReason.ITERATION_LIMIT
        budget = max_iterations if phase == 0 else max(max_iterations - iteration, 0)
        if phase > 0 and budget == 0:
            phase_stop = StopReason.ITERATION_LIMIT
        for _ in range(budget):
            # a step costs one solve (capped by ipopt's max_wall_time) and one exact
            # table (timed on the last candidate): do not start one that
            # would end past the budget (the plan's time_limit_s is a promise to the
            # caller, and the service stops an overrunning worker a few seconds later)
            if time.perf_counter() - t_start + last_step > time_limit_s:
                phase_stop = StopReason.TIME_LIMIT
                break
            if delta < opts.min_radius:
                phase_stop = StopReason.TRUST_RADIUS
                break
            history.append(delta * frame.scale)
            if inner is None:
                t0 = time.perf_counter()
                delta_user = delta * frame.scale
                corridors = route_builder.corridors(route.segments(), delta_user)
                star_rows, star_frozen = _star_rows(env, route, frame, star, builder, delta_user)
                fixed = set(base_fixed) | star_frozen
                for corridor, (a, b) in zip(corridors, route.edges.tolist(), strict=True):
                    if corridor.frozen:
                        fixed |= {a, b}
                layout = _layout(env, route, frame, slide_cut, fixed)
                rows = _corridor_rows(corridors, route, frame) + star_rows
                affine, _ = _affine_rows(layout, rows)
                z_init = _initial_z(layout, route, frame)
                pinned = _pinned(layout, affine, z_init, delta, opts.margin)
                if pinned:
                    layout = _layout(env, route, frame, slide_cut, fixed | pinned)
                v_ref = current.finite_max if current.finite_max > 0 else 1.0
                active |= _near_max(current.speeds, current.finite_max, opts.active_fraction)
                pair_rows, unbounded_rows = _pair_data(
                    route, current.speeds, frame, v_i, v_ref, active
                )
                z_k = _initial_z(layout, route, frame)
                affine, kept = _affine_rows(layout, rows)
                lo_k, hi_k = _trust_bounds(layout, z_k, delta)
                affine, kept = _binding(affine, kept, lo_k, hi_k, opts.margin)
                slot_vertex, slot_of_row = _row_slots(layout, rows, kept)
                t_geometry += time.perf_counter() - t0
                t0 = time.perf_counter()
                # bound each inner solve by the time left (the loop checks the limit only
                # between outer iterations; a long ipopt solve overshot it 2.7x at 100
                # vertices): a model whose ipopt wall-time cap exceeds what is left by
                # far is rebuilt with a smaller cap
                left = max(time_limit_s - (time.perf_counter() - t_start) - last_step, 0.5)
                key = (
                    layout.kind,
                    slot_vertex,
                    tuple(k for k, _, _ in pair_rows),
                    tuple(k for k, _ in unbounded_rows),
                )
                model = models.get(key)
                if model is None or model.wall_time > 1.5 * left + 1.0:
                    model = _build_model(
                        layout,
                        route.n_vertices,
                        route.edges.tolist(),
                        slot_vertex,
                        [e for _, e, _ in pair_rows],
                        [e for _, e in unbounded_rows],
                        opts,
                        left,
                    )
                    models[key] = model
                    builds += 1
                params = _parameters(
                    route,
                    frame,
                    z_k,
                    [c for _, _, c in pair_rows],
                    rows,
                    kept,
                    slot_of_row,
                    len(slot_vertex),
                )
                tau0 = _tau0(route, frame, pair_rows, opts.smoothing)
                t_solver += time.perf_counter() - t0
                inner = _Inner(
                    model,
                    layout,
                    z_k,
                    affine,
                    params,
                    slot_of_row,
                    len(pair_rows),
                    tau0,
                    len(pinned),
                )
            t0 = time.perf_counter()
            lo, hi = _trust_bounds(inner.layout, inner.z_k, delta)
            margins = _margins(inner.affine, lo, hi, opts.margin)
            status, success, n_iter, z_new, tau_new = _solve(inner, lo, hi, margins)
            t_solver += time.perf_counter() - t0
            # the entry is replaced as the candidate advances (solves[-1] = replace(...))
            solves.append(
                InnerSolve(iteration, phase, delta * frame.scale, status, n_iter, inner.n_pinned)
            )
            iteration += 1
            if progress is not None:
                spent = (time.perf_counter() - t_start) / time_limit_s
                progress(min(max(iteration / max(max_iterations, 1), spent), 1.0))
            inexact = not success and z_new is not None and status in _INEXACT
            if inexact and opts.accept_inexact:
                solves[-1] = replace(solves[-1], inexact=True)
            elif not success or z_new is None:
                solves[-1] = replace(solves[-1], reason="ipopt failed")
                delta *= 0.5
                continue
            assert z_new is not None  # an inexact iterate is finite (_solve)
            t0 = time.perf_counter()
            new_vertices = _positions_from_z(inner.layout, z_new, route, frame, env, slide_cut)
            candidate = route.with_vertices(new_vertices)
            why = _violation(env, candidate, star, watch, plan.route_env)
            t_table = time.perf_counter()
            new_score = None if why else _score(env, candidate, v_i, unserved)
            last_step = time.perf_counter() - t_table
            t_geometry += time.perf_counter() - t0
            if why is not None or new_score is None:
                solves[-1] = replace(solves[-1], reason=why)
                delta *= 0.5
                continue
            solves[-1] = replace(
                solves[-1],
                v_prime=new_score.speeds.v_prime,
                n_unbounded=new_score.n_unbounded,
            )
            if not _better(new_score, current):
                solves[-1] = replace(solves[-1], reason="exact v' did not decrease")
                delta *= 0.5
                continue
            solves[-1] = replace(solves[-1], accepted=True)
            accepted += 1
            phase_accepted += 1
            step = float(np.max(np.abs(z_new - inner.z_k), initial=0.0))
            gain = _relative_gain(current, new_score)
            predicted = max(1.0 - tau_new / inner.tau0, 0.0) if inner.tau0 > 0 else 0.0
            route, current = candidate, new_score
            inner = None
            if current.n_unbounded == 0 and current.finite_max == 0.0:
                phase_stop = StopReason.ZERO
                break
            if current.n_unbounded == 0 and score_in.n_unbounded == 0 and gain < opts.rel_tol:
                phase_stop = StopReason.SMALL_GAIN
                break
            if step >= 0.9 * delta and gain >= 0.75 * predicted:
                delta = min(2.0 * delta, opts.max_radius)
        stop = phase_stop
        phase_reports.append(
            PhaseReport(
                phase,
                phase_start.speeds.v_prime,
                current.speeds.v_prime,
                phase_accepted,
                phase_stop,
            )
        )
        if max_iterations == 0 or phase_stop in (StopReason.TIME_LIMIT, StopReason.ZERO):
            break

    collapse = CollapseReport()
    in_time = time.perf_counter() - t_start < time_limit_s
    if max_iterations > 0 and current.finite_max > 0.0 and opts.collapse_length > 0.0 and in_time:
        t0 = time.perf_counter()
        moved = _collapse_short_edges(
            env, route, slide_cut, base_fixed, opts.collapse_length * frame.scale
        )
        if moved is not None:
            candidate = route.with_vertices(moved)
            collapse = CollapseReport(tried=True)
            if _violation(env, candidate, star, watch, plan.route_env) is None:
                new_score = _score(env, candidate, v_i, unserved)
                better = _better(new_score, current)
                collapse = CollapseReport(True, better, new_score.speeds.v_prime)
                if better:
                    route, current = candidate, new_score
        t_geometry += time.perf_counter() - t0

    final = current
    seconds = time.perf_counter() - t_start
    report = RefineReport(
        v_prime_before=score_in.speeds.v_prime,
        v_prime_after=final.speeds.v_prime,
        bounded_before=score_in.speeds.bounded,
        bounded_after=final.speeds.bounded,
        accepted_steps=accepted,
        trust_radius_history=tuple(history),
        inner_solves=tuple(solves),
        stop_reason=stop,
        phases=tuple(phase_reports),
        model_builds=builds,
        active_pairs=len(active),
        pairs=len(final.speeds.pairs),
        collapse=collapse,
        geometry_seconds=t_geometry,
        solver_seconds=t_solver,
        seconds=seconds,
        unbounded=_unbounded_report(score_in, final, unserved),
        slide_representatives=slide_representatives,
        seed=plan.seed,
    )
    status = BUDGET_EXHAUSTED if stop == StopReason.TIME_LIMIT else "done"
    stage = Stage("refined", route, final.speeds.v_prime, seconds, status)
    # the document's section as a dict (RefineReport.to_dict), not the object: Plan.extras
    # holds JSON-ready sections, and the plan document embeds that same dict
    return plan.with_stage(stage, final.speeds, refinement=report.to_dict())


def _collapse_short_edges(
    env: Environment,
    route: Route,
    slide_cut: dict[int, int],
    fixed: set[int],
    length: float,
) -> FloatArray | None:
    """Vertices with every tree edge shorter than ``length`` collapsed, or None.

    The trust region converges slowly to a zero-length pair path (the smoothed norms
    flatten near 0), leaving v'_ij of order 1e-7 where 0 is reachable: two coverage
    points on crossing cuts, say. Each short edge (a, b) is collapsed as the roles allow:
    two sliding points to the crossing of their cuts (if it lies on both), a sliding
    point to the projection of a fixed one on its cut, a free vertex onto the other end.
    The caller checks the candidate exactly and keeps it only if v' decreases.
    """
    out = np.array(route.vertices, dtype=float)
    changed = False

    def role(i: int) -> str:
        if i in fixed:
            return "fixed"
        return "slide" if i in slide_cut else "free"

    for a, b in route.edges.tolist():
        pa, pb = out[a], out[b]
        if float(np.hypot(*(pb - pa))) >= length or np.array_equal(pa, pb):
            continue
        ra, rb = role(a), role(b)
        if ra == "free" and rb == "free":
            out[a] = out[b] = 0.5 * (pa + pb)
        elif ra == "free":
            out[a] = pb
        elif rb == "free":
            out[b] = pa
        elif ra == "slide" and rb == "slide":
            hit = _cut_crossing(env, slide_cut[a], slide_cut[b])
            if hit is None:
                continue
            out[a] = out[b] = hit
        elif ra == "slide" or rb == "slide":
            s, f = (a, b) if ra == "slide" else (b, a)
            seg = env.essential_cuts[slide_cut[s]].segment
            d = seg[1] - seg[0]
            t = float(np.clip((out[f] - seg[0]) @ d / (d @ d), 0.0, 1.0))
            out[s] = seg[0] + t * d
        else:
            continue
        changed = True
    return out if changed else None


def _cut_crossing(env: Environment, c1: int, c2: int) -> FloatArray | None:
    """The crossing point of two essential cuts, or None if they do not cross."""
    s1 = env.essential_cuts[c1].segment
    s2 = env.essential_cuts[c2].segment
    d1, d2 = s1[1] - s1[0], s2[1] - s2[0]
    den = float(d1[0] * d2[1] - d1[1] * d2[0])
    if abs(den) <= 1e-15 * float(np.hypot(*d1) * np.hypot(*d2)):
        return None
    w = s2[0] - s1[0]
    t = float(w[0] * d2[1] - w[1] * d2[0]) / den
    u = float(w[0] * d1[1] - w[1] * d1[0]) / den
    if not (0.0 <= t <= 1.0 and 0.0 <= u <= 1.0):
        return None
    return s1[0] + t * d1


def _relative_gain(old: _Score, new: _Score) -> float:
    if old.finite_max <= 0:
        return 0.0
    return (old.finite_max - new.finite_max) / old.finite_max


def _tau0(
    route: Route,
    frame: _Frame,
    pair_rows: list[tuple[tuple[int, int], list[int], float]],
    smoothing: float,
) -> float:
    """The epigraph variable's start: the largest modelled v'_ij / v_ref at X_k."""
    scaled = frame.to_scaled(route.vertices)
    d = scaled[route.edges[:, 1]] - scaled[route.edges[:, 0]] if len(route.edges) else scaled[:0]
    lengths = np.sqrt(np.sum(d * d, axis=1) + smoothing**2)
    return max((coef * float(lengths[edges].sum()) for _, edges, coef in pair_rows), default=0.0)


def _solve(
    inner: _Inner, lo: FloatArray, hi: FloatArray, margins: FloatArray
) -> tuple[str, bool, int, FloatArray | None, float]:
    """One ipopt call; failures become a status string, never an exception."""
    x0 = np.concatenate([inner.z_k, [inner.tau0]])
    lbx = np.concatenate([lo, [0.0]])
    ubx = np.concatenate([hi, [np.inf]])
    slots = np.zeros(len(inner.model.slot_vertex))
    slots[inner.slot_of_row] = -margins
    ubg = np.concatenate([slots, np.zeros(inner.n_pair)])
    lbg = np.full(len(ubg), -np.inf)
    solver = inner.model.solver
    try:
        sol = solver(x0=x0, p=inner.params, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        stats = solver.stats()
    except RuntimeError as exc:  # casadi raises RuntimeError for evaluation errors
        return f"exception: {exc}".splitlines()[0][:200], False, 0, None, math.inf
    x = np.asarray(sol["x"], dtype=float).ravel()
    status = str(stats.get("return_status", "unknown"))
    success = bool(stats.get("success", False))
    n_iter = int(stats.get("iter_count", 0))
    if not np.all(np.isfinite(x)):
        return status, False, n_iter, None, math.inf
    return status, success, n_iter, x[:-1], float(x[-1])


def _unbounded_report(before: _Score, after: _Score, unserved: tuple[int, ...]) -> UnboundedReport:
    if before.n_unbounded == 0 and not unserved:
        note = "no unbounded pairs"
    elif after.n_unbounded == 0 and not unserved:
        note = "all unbounded pairs were made finite"
    else:
        parts = []
        if after.n_unbounded:
            parts.append(f"{after.n_unbounded} pair(s) still have D_ij = 0")
        if unserved:
            parts.append(
                f"reflex vertices {list(unserved)} are unserved (the route never meets their "
                "R(v)); moving vertices cannot fix that"
            )
        note = "could not be made finite: " + "; ".join(parts)
    return UnboundedReport(before.n_unbounded, after.n_unbounded, tuple(unserved), note)
