"""Tracking on a p-route: Algorithms 3 and 4 and the guard's motion (SPEC.md section 10).

A :class:`TrackingContext` holds everything a step needs, computed once per plan: the
pair paths gamma_ij (SPEC.md section 6) with their arc-length coordinates, the regions
R'_ij(p_i), R'_ij(p_j) (section 4) as ids into a table of unique pockets, the per-pocket
geodesic vectors of section 5, and which pair paths pass through every tree edge and
vertex. A step then costs one reflex-leg query from the intruder's position plus a few
batched line-of-sight tests, independent of the number of pairs.

The tracking *state* is a small JSON value (guard edge and parameter, the previous
intruder position, the active pair, a fingerprint of the plan, the step count), so the
HTTP service can stay stateless; :func:`track_step` validates any state it receives.

Decisions where the paper (Algorithm 4) is ambiguous
----------------------------------------------------
Let rho = v'/v_I and, for an end e of a pair (i, j), d_e(x) = d(x, R'_ij(p_e)).

1. *Candidate pairs.* Every pair with L_ij > 0 and at least one non-empty region. A
   pair with one empty region (SPEC.md section 7 gives it v'_ij = 0: it adds nothing to
   v') is kept *one-ended*: only its non-empty end constrains the guard (the empty end's
   distance is ``inf``). Dropping it, as we did before, left the other vertex unwatched
   wherever gamma_ij is the only pair path of that vertex through the guard: on
   officelike_scot general_40_2 (refined plan, seed 1), the leaf edge from p(v(9, 21)) to
   p(v(9, 19)) carries only pairs of v(9, 21), so nothing pulled the guard to p(v(9, 19))
   when the intruder entered the corridor behind (9, 19). The candidates
   of a step are the pair paths through the guard's position: through the interior of its
   edge, or, when the guard is at a tree vertex (within ``eps``; e.g. a branching
   vertex), through that vertex, whichever edge the state names.
2. *Selection* (``rule``). ``"margin"`` (the default, ours, issue 13). For a route
   point x and a candidate (pair q, end e) let slack_qe(x) = rho_g d_e(x_I(t+)) -
   max(0, d_tree(x, core_e)) along gamma_q (decision 7), with rho_g = v_g / v_I (v' by
   default), and let the *margin* be
   Phi(x) = min over reflex vertices v of max over the candidate pairs q through x with
   an end e serving v of slack_qe(x)
   (+inf for an end whose region is empty: v hides nothing from gamma_q; -inf for a
   point that no pair path passes). Why Phi >= 0 means line of sight: if v hides x_I
   from x, then x is outside R(v), so outside every core of v, and x_I lies in the
   shadow A_v(x), which is inside R'_q(p_v) for *every* pair path q through x (R' is the
   union of the shadows along gamma_q, SPEC.md section 4), so every slack of v is
   -d_tree(x, core) < 0. If x lies on some pair path, every reflex vertex v with a
   representative has one through x: representatives of two vertices lie on two sides
   of x, so p_v and one of them are on different sides (not argued: a v whose only
   counterpart beyond x is its own second representative); a pair dropped because both
   its regions are empty is one along which v hides nothing. So Phi(x) >= 0 implies
   that x sees x_I. The step: among sampled route points within tree distance
   v_g dt (:data:`_MARGIN_SAMPLES` per piece, the guard's own point included), go to the
   one that sees x_I(t+) with the largest Phi, ties to the shorter move, and move only
   for a gain of more than eps. *Progress*: while the intruder stands still Phi is a
   fixed function and every move raises it by more than eps, so no position repeats (no
   two-cycle, no chattering); when it moves by v_I dt every d_e changes by at most
   v_I dt (geodesic distance is 1-Lipschitz), so Phi at the guard drops by at most
   v_g dt, and the guard's move of up to v_g dt along a slope of 1 toward the binding
   core wins that back: a single pair's interval of positions
   [L - rho d_j, rho d_i] (non-empty since L_ij <= rho D_ij <= rho (d_i + d_j)) moves
   by at most v' dt per step, which is the paper's argument and the reason v' suffices.
   The guard loses only where constraints of different pairs pull apart, which is what
   a bound over pairs cannot see; bench/track.py --adversary measures it.
   The older rules stay selectable. ``"urgent"``: the (pair, end) with the least slack,
   the guard walking to that end's target. It chattered (issue 13): its target is the
   boundary of one constraint's ball, so the guard overshoots the balance point of two
   opposing constraints by a whole step and the least-slack pair flips every step; and it
   follows one constraint while ignoring every other, so the guard sat at slack 0 of one
   ball while another pair's slack ran from +7 to -4 (the adversary's 45-vertex radial
   polygon, steps 40-150, before LOS was lost for good at step 158, at v', 2 v' and
   10 v' alike, as its target does not depend on v_g). ``"paper"``: an end e is
   approached when d_e(x_I(t)) - d_e(x_I(t+)) > eps; the active (pair, end) is the one
   with the largest decrease ("fastest approach"); ties go to the smaller d_e(x_I(t+)),
   then to the lower (pair index, end). With the paper's rule the target jumps when the
   active pair switches, the guard lags behind it, and once the intruder is inside
   R'_ij(p_i) (d = 0, no longer "approaching") a faster approach to another region
   takes over, so the guard never goes to p_i; on the comb scene (seed 1, random
   waypoints, seed 3) LOS is lost at v_g = v' at step 93 at the reflex vertex (3, 2).
   *Recovery* (``"margin"``): when no point in reach sees x_I(t+) (a start outside the
   guarantee, v_g below v', noisy positions) the guard walks along the tree toward the
   nearest route point that sees it and the step says ``recovering``; a guard off every
   pair path (a pair-free leaf edge: issue 13's frozen guard) walks toward the nearest
   vertex of a pair path.
3. *No approached region* (``"paper"`` only). The previous active (pair, end) is kept
   if its path still passes through the guard (the guard keeps converging to its
   target, which moves with the intruder); otherwise the guard holds its position (every constraint
   d_tree(x_g, p_e) <= rho d_e that held still holds, as no distance decreased).
4. *Target beyond the path's end.* The target is at tree distance a_e + rho d_e(x_I(t+))
   from p_e (decision 7), clamped to the far end's core: at most L_ij - a_f (a_f of the
   other end f) from p_e, or a_e when the two cores overlap.
5. *v' unbounded* (rho = inf): the formula is kept, with inf * 0 = 0: the target is p_e
   while the intruder is inside R'_ij(p_e), else the far end; the default guard speed
   is unbounded too (the guard jumps to the target). *v' = 0* (or, more generally, no
   candidate pair): the guard never moves, so Algorithm 3's start is its position for
   ever. The paper's constraints are vacuous then, but a route point that sees x_I(0)
   need not see the rest of P (SPEC.md section 7 gives v'_ij = 0 to a pair with one
   empty region, while the other end's region is not empty), so the start is a route
   point in the kernel of P when the route meets it (it sees all of P), else the sampled
   route point that sees x_I(0) and the largest area of P (:func:`_still_start`). With
   the nearest visible route point instead, a greedy intruder broke LOS at v_g = v' = 0
   on cgshop2025 simple-polygon_10_297edd18 (refined plan, seed 1, step 641) although
   the route meets the kernel.
6. *Motion.* The guard moves along gamma_ij (a tree path through its position) toward
   the target by at most v_g dt of tree distance; ``reached`` means it is within
   ``eps`` of the target after the move. A move that would pass a tree vertex stops
   there, and the selection is made again at the vertex (its candidates: every pair path
   through it) with the rest of the budget, at most ``_MAX_HOPS`` times per step. Without
   this the guard passed p(v(12, 12)) on sbgdb_ortho srpg_iso_aligned0000041 (refined
   plan, seed 1, random waypoints seed 1, step 875) onto an edge whose pairs require it to
   stay at p(v(12, 12)) (the intruder was on the wall y = 12, in their region): the
   step's candidates came from the edge it started on, which those pairs do not use.
7. *Cores.* For an end e of gamma_ij, the core is the piece of gamma_ij from p_e that
   stays in R(v(e)) (grown by eps), of length a_e: from any point of it v(e) casts no
   shadow (SPEC.md section 4, closed wedge), so the guard serves v(e) there as well as
   at p_e. Algorithm 4 measures the guard's distance to the core instead of to p_e (so
   d_tree(x_g, core_e) <= rho d_e is the constraint, and the target is rho d_e beyond
   the core). The paper's argument is unchanged (a path shortened at both ends by the
   cores needs at most v'_ij), and the guard no longer walks past a representative of
   another vertex that sits on the core: in officelike general_40_2 the whole leaf edge
   below (9, 19) is in R(v(9, 21)), so no target lies inside that edge: the guard stays
   at its top (p(v(9, 19)), or beyond on the edge across the corridor), which sees the
   corridor behind (9, 19) and the room behind (9, 21), instead of walking down to
   p(v(9, 21)) (random waypoints seed 1: LOS lost at step 969 before, at (9, 18.796)).
   Algorithm 3 keeps the balls around p_e (stricter, so its guarantee still holds).

Known limitations
-----------------
- The regions R' and the cores are exact only up to eps, and a guard on the boundary of
  R(v) (on the line of a wall through v) sees an intruder on that wall only along the
  boundary: LOS there holds within the eps of :meth:`TrackingContext.sees`. Growing R(v)
  by 10 eps instead of eps for the cores let greedy intruders on walls break LOS at
  v_g = v' on both polygons above (e.g. officelike general_40_2, greedy seed 1: LOS
  fraction 0.03), so the tolerance is load-bearing.
- Nothing here proves the paper's claim for the discrete steps of the simulator; the
  v_g = v' losses of bench/track.py analysed so far (the two above) were ours
  (decisions 1, 6, 7), not counterexamples to the bound.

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

import bisect
import hashlib
import itertools
import json
import math
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import shapely
from numpy.typing import NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import shortest_path
from shapely import lib

from proute.errors import InvalidOption, InvalidState, NoFeasibleStart, OutsidePolygon
from proute.geometry import Environment, Pocket
from proute.geometry.batch import segments_in_polygon
from proute.geometry.fan import _locate, _segment
from proute.geometry.fan import warm_up as fan_warm_up
from proute.jit import njit
from proute.route import Representative, Route

if TYPE_CHECKING:
    from proute.pipeline import Plan

__all__ = [
    "RULES",
    "START_RULES",
    "STATE_VERSION",
    "PairPath",
    "StepResult",
    "TrackingContext",
    "start_tracking",
    "track_step",
    "warm_up",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: The (pair, end) selection rule of Algorithm 4 used by default (module docstring).
DEFAULT_RULE = "margin"

#: The selection rules of Algorithm 4 that :func:`track_step` accepts (module docstring).
RULES = ("margin", "urgent", "paper")

#: Version of the state layout; a state with another version is refused.
STATE_VERSION = 1

#: Relative slack on the intruder's speed when checking a received state (float noise).
_JUMP_SLACK = 1e-6

#: Grid points per feasible interval tried by Algorithm 3 (besides its ends).
_START_GRID = 16

#: Algorithm 3's rules, in the order tried (module docstring).
START_RULES = ("strict", "margin")

#: Tree vertices a guard may cross (selecting again at each) within one step.
_MAX_HOPS = 8

#: Intruder positions whose region distances are kept (x(t) of a step is x(t+) of the last).
_DISTANCE_CACHE = 64

#: Pair sets whose pocket ids (:meth:`TrackingContext.pockets_of`) are remembered; the sets
#: a step asks for are those of the edges and vertices of the route and single pairs.
_POCKETS_MEMO = 4096

_STATE_KEYS = frozenset({"version", "fingerprint", "edge", "t", "intruder", "active", "step"})


#: :meth:`TrackingContext._distance_layout`: p, q, q - p, scale, fixed targets, each
#: pocket's p and q row, each reflex vertex's row (or -1), the rows of ``_reach``.
_Layout = tuple[
    FloatArray,
    FloatArray,
    FloatArray,
    FloatArray,
    FloatArray,
    IntArray,
    IntArray,
    IntArray,
    FloatArray,
]

#: :meth:`TrackingContext.urgent_table`: the flat rows of :func:`_urgent_kernel` (pair,
#: end, lo, hi, ids, core, far, base, step), arrays.
_UrgentTable = tuple[NDArray[Any], ...]


# ------------------------------------------------------------------------ context
@dataclass(frozen=True, eq=False)
class PairPath:
    """A pair path gamma_ij with its regions, in arc-length coordinates (SPEC.md 6-7).

    Attributes
    ----------
    i, j
        Indices into the route's representatives (i < j), as in the plan's pair table.
    vertices
        Tree vertices of gamma_ij from p_i to p_j.
    cum
        Tree distance from p_i of every vertex of ``vertices``; ``cum[-1]`` = L_ij.
    regions
        ``(pocket ids of R'_ij(p_i), pocket ids of R'_ij(p_j))`` into
        :attr:`TrackingContext.pockets`; one of them may be empty (a one-ended pair,
        decision 1 of the module docstring).
    cores
        ``(a_i, a_j)``: gamma_ij's points within tree distance a_i of p_i (a_j of p_j)
        lie in R(v(i)) (R(v(j))), so v(i) (v(j)) hides nothing from them (decision 7).
    """

    i: int
    j: int
    vertices: tuple[int, ...]
    cum: FloatArray
    regions: tuple[tuple[int, ...], tuple[int, ...]]
    cores: tuple[float, float] = (0.0, 0.0)

    @property
    def length(self) -> float:
        """L_ij."""
        return float(self.cum[-1])


@dataclass(eq=False)
class TrackingContext:
    """Per-plan precomputation for Algorithms 3 and 4 (SPEC.md section 10).

    Build it with :meth:`from_plan` or :meth:`from_document`; it is immutable apart from
    a small cache of region distances per intruder position.

    Attributes
    ----------
    env, route
        The environment and the final route.
    v_prime
        The plan's v' (``math.inf`` when unbounded).
    intruder_speed
        v_I.
    pairs
        The candidate pairs (both regions non-empty and L_ij > 0).
    pockets
        Unique pockets of all regions.
    fingerprint
        Hash of polygon, route, v' and v_I; a state carries it.
    """

    env: Environment
    route: Route
    v_prime: float
    intruder_speed: float
    pairs: tuple[PairPath, ...]
    pockets: tuple[Pocket, ...]
    fingerprint: str
    edge_pairs: tuple[tuple[int, ...], ...] = field(repr=False)
    vertex_pairs: tuple[tuple[int, ...], ...] = field(repr=False)
    path_index: tuple[dict[int, int], ...] = field(repr=False)
    tree_distance: FloatArray = field(repr=False)
    _reach: FloatArray = field(repr=False)
    _pocket_shapes: NDArray[np.object_] = field(repr=False)
    _edge_of: dict[tuple[int, int], int] = field(repr=False)
    _cache: OrderedDict[bytes, FloatArray] = field(default_factory=OrderedDict, repr=False)
    # Per-step lookups as plain Python values, derived from the fields above in
    # __post_init__ (performance only: numpy scalar indexing costs ~100 ns a value).
    _edge_ends: tuple[tuple[int, int], ...] = field(init=False, repr=False)
    _edge_lengths: tuple[float, ...] = field(init=False, repr=False)
    _cums: tuple[tuple[float, ...], ...] = field(init=False, repr=False)
    _pockets_memo: dict[tuple[int, ...], tuple[int, ...]] = field(init=False, repr=False)
    _urgent_memo: dict[tuple[int | None, tuple[int, ...]], _UrgentTable] = field(
        init=False, repr=False
    )
    # Per-plan constants of _compute_distances (performance only, see there): the chords
    # of all pockets stacked, a table of the distinct fixed sight targets (chord ends and
    # reflex vertices, exact coordinates), each chord end's and reflex vertex's row in it.
    _chords: FloatArray = field(init=False, repr=False)
    _chord_steps: FloatArray = field(init=False, repr=False)
    _chord_scale: FloatArray = field(init=False, repr=False)
    _fixed_points: FloatArray = field(init=False, repr=False)
    _chord_end_rows: IntArray = field(init=False, repr=False)
    _reflex_rows: IntArray = field(init=False, repr=False)
    _layouts: dict[bytes, _Layout] = field(init=False, repr=False)
    _vertex_list: list[list[float]] = field(init=False, repr=False)
    # The margin rule's lookups (decision 2): per pair and end the reflex vertex served,
    # as a compact id in [0, _n_vid); per route vertex its incident edges.
    _end_vid: IntArray = field(init=False, repr=False)
    _n_vid: int = field(init=False, repr=False)
    _incident: tuple[tuple[int, ...], ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._edge_ends = tuple((int(a), int(b)) for a, b in self.route.edges.tolist())
        self._edge_lengths = tuple(float(x) for x in self.route.edge_lengths.tolist())
        self._cums = tuple(tuple(float(c) for c in pair.cum.tolist()) for pair in self.pairs)
        self._pockets_memo = {}
        self._urgent_memo = {}
        self._layouts = {}
        self._vertex_list = self.route.vertices.tolist()
        reps = self.route.representatives
        vids: dict[int, int] = {}
        for rep in reps:
            vids.setdefault(rep.reflex_vertex, len(vids))
        self._n_vid = len(vids)
        self._end_vid = np.array(
            [
                [vids[reps[pair.i].reflex_vertex], vids[reps[pair.j].reflex_vertex]]
                for pair in self.pairs
            ],
            dtype=np.int64,
        ).reshape(-1, 2)
        incident: list[list[int]] = [[] for _ in range(self.route.n_vertices)]
        for e, (a, b) in enumerate(self._edge_ends):
            incident[a].append(e)
            incident[b].append(e)
        self._incident = tuple(tuple(x) for x in incident)
        self._chords = np.array([p.chord for p in self.pockets], dtype=float).reshape(-1, 2, 2)
        # _project_many's per-chord terms q - p and where(|q - p|^2 > 0, |q - p|^2, 1),
        # elementwise, so the same floats as computed there for a subset of the chords
        self._chord_steps = self._chords[:, 1] - self._chords[:, 0]
        len2 = np.einsum("ij,ij->i", self._chord_steps, self._chord_steps)
        self._chord_scale = np.where(len2 > 0, len2, 1.0)
        reflex_points = np.asarray(self.env.geodesic.points, dtype=float).reshape(-1, 2)
        # one row per distinct coordinate pair (a dict key: -0.0 and 0.0 share a row)
        rows: dict[tuple[float, float], int] = {}
        for point in [*self._chords.reshape(-1, 2).tolist(), *reflex_points.tolist()]:
            rows.setdefault((point[0], point[1]), len(rows))
        self._fixed_points = np.array(list(rows), dtype=float).reshape(-1, 2)
        self._chord_end_rows = np.array(
            [rows[(a, b)] for a, b in self._chords.reshape(-1, 2).tolist()], dtype=np.int64
        ).reshape(-1, 2)
        self._reflex_rows = np.array(
            [rows[(a, b)] for a, b in reflex_points.tolist()], dtype=np.int64
        )

    # ------------------------------------------------------------- constructors
    @classmethod
    def from_plan(cls, plan: Plan) -> TrackingContext:
        """The context of a :class:`~proute.pipeline.Plan` (its final route and v')."""
        return cls.build(plan.env, plan.route, plan.v_prime, plan.intruder_speed)

    @classmethod
    def from_document(cls, doc: Mapping[str, Any]) -> TrackingContext:
        """Rebuild the context from a stored plan document (API.md, POST /plan).

        Reads ``polygon``, ``route`` (vertices, edges, representatives),
        ``essential_cuts[k].vertex`` (coverage points), ``speeds.v_prime`` (null =
        unbounded) and ``intruder_speed`` (1.0, SPEC.md's default, when absent). The
        geometry (regions, distances) is recomputed deterministically.

        Raises
        ------
        InvalidState
            If the document lacks a field or has a malformed one.
        """
        try:
            env = Environment(doc["polygon"])
            route_doc = doc["route"]
            coverage = {
                int(c["id"]): int(c["vertex"])
                for c in doc.get("essential_cuts", [])
                if c.get("vertex") is not None
            }
            reps = tuple(
                Representative(
                    int(r["reflex_vertex"]),
                    int(r["vertex"]),
                    None if r.get("cut") is None else int(r["cut"]),
                )
                for r in route_doc["representatives"]
            )
            route = Route(
                np.asarray(route_doc["vertices"], dtype=float).reshape(-1, 2),
                np.asarray(route_doc["edges"], dtype=np.int64).reshape(-1, 2),
                coverage,
                reps,
            )
            v_doc = doc["speeds"]["v_prime"]
            v_prime = math.inf if v_doc is None else float(v_doc)
            intruder_speed = float(doc.get("intruder_speed", 1.0))
        except (KeyError, TypeError, ValueError) as exc:
            raise InvalidState(f"malformed plan document: {exc!r}") from exc
        return cls.build(env, route, v_prime, intruder_speed)

    @classmethod
    def build(
        cls, env: Environment, route: Route, v_prime: float, intruder_speed: float
    ) -> TrackingContext:
        """Precompute pair paths, regions and distance vectors (SPEC.md sections 4-7)."""
        if not (math.isfinite(intruder_speed) and intruder_speed > 0):
            raise InvalidOption(f"intruder_speed must be positive, got {intruder_speed}")
        if math.isnan(v_prime) or v_prime < 0:
            raise InvalidOption(f"v_prime must be >= 0 or inf, got {v_prime}")
        n_vertices, n_edges = route.n_vertices, len(route.edges)
        reps = route.representatives
        index = route.index
        pocket_ids: dict[bytes, int] = {}
        pockets: list[Pocket] = []
        pairs: list[PairPath] = []
        cache = _region_cache(env, route)
        stars: dict[int, Any] = {}
        cores: dict[tuple[int, int, int], float | None] = {}
        # R' of every representative's vertex along the tree path from it to every tree
        # vertex (a prefix union per root), so a pair costs two lookups, not one union
        # per edge of its path (the per-(vertex, edge) shadows are cached either way)
        prefix = [_prefix_unions(route, cache, rep) for rep in reps]
        for i in range(len(reps)):
            for j in range(i + 1, len(reps)):
                if reps[i].reflex_vertex == reps[j].reflex_vertex:
                    continue
                if index.path_length(reps[i].vertex, reps[j].vertex) <= env.eps:
                    continue  # v'_ij = 0 (SPEC.md section 7)
                region_i = _pockets_of_union(prefix[i][reps[j].vertex])
                region_j = _pockets_of_union(prefix[j][reps[i].vertex])
                if not region_i and not region_j:
                    continue  # neither vertex can break LOS on gamma_ij
                path = index.path(reps[i].vertex, reps[j].vertex)
                ids = tuple(
                    tuple(_pocket_id(p, pocket_ids, pockets) for p in region)
                    for region in (region_i, region_j)
                )
                steps = np.diff(route.vertices[np.asarray(path)], axis=0)
                cum = np.concatenate(([0.0], np.cumsum(np.hypot(steps[:, 0], steps[:, 1]))))
                cores_ij = (
                    _core_length(env, route, reps[i].reflex_vertex, path, cum, stars, cores),
                    _core_length(env, route, reps[j].reflex_vertex, path[::-1], cum, stars, cores),
                )
                pairs.append(PairPath(i, j, tuple(path), cum, (ids[0], ids[1]), cores_ij))
        edge_of = {(min(a, b), max(a, b)): e for e, (a, b) in enumerate(route.edges.tolist())}
        edge_lists: list[list[int]] = [[] for _ in range(n_edges)]
        vertex_lists: list[list[int]] = [[] for _ in range(n_vertices)]
        path_index: list[dict[int, int]] = []
        for q, pair in enumerate(pairs):
            path_index.append({v: k for k, v in enumerate(pair.vertices)})
            for v in pair.vertices:
                vertex_lists[v].append(q)
            for a, b in itertools.pairwise(pair.vertices):
                edge_lists[edge_of[(min(a, b), max(a, b))]].append(q)
        geodesic = env.geodesic
        r = len(geodesic.reflex)
        reach = np.full((len(pockets), r), np.inf)
        for m, pocket in enumerate(pockets):
            if r:
                reach[m] = geodesic.chord_distances(pocket.chord).reach
        shapes = np.array(
            [shapely.Polygon(p.ring).buffer(env.eps, join_style="mitre") for p in pockets]
            + [shapely.Point()],
            dtype=object,
        )[: len(pockets)]
        shapely.prepare(shapes)
        return cls(
            env=env,
            route=route,
            v_prime=float(v_prime),
            intruder_speed=float(intruder_speed),
            pairs=tuple(pairs),
            pockets=tuple(pockets),
            fingerprint=plan_fingerprint(env, route, v_prime, intruder_speed),
            edge_pairs=tuple(tuple(x) for x in edge_lists),
            vertex_pairs=tuple(tuple(x) for x in vertex_lists),
            path_index=tuple(path_index),
            tree_distance=_tree_distances(route),
            _reach=reach,
            _pocket_shapes=shapes,
            _edge_of=edge_of,
        )

    # ------------------------------------------------------------------ queries
    @property
    def rho(self) -> float:
        """v'/v_I (``math.inf`` when v' is unbounded)."""
        return self.v_prime / self.intruder_speed

    def sees(self, a: Any, b: Any) -> bool:
        """Line of sight (SPEC.md section 0) with the geodesic index's batched predicate.

        It tests [a, b] against P grown by eps (:mod:`proute.geometry.batch`): the same
        answer as :meth:`Environment.segment_in_polygon` except for segments that leave P
        by about eps, at a twentieth of the cost (a step's budget is under a millisecond).
        """
        return self.env.geodesic.sees(a, b)

    def contains(self, x: FloatArray) -> bool:
        """Closed point-in-P within eps (the grown polygon of :meth:`sees`)."""
        # shapely.intersects_xy's ufunc without the wrapper (grown is prepared)
        return bool(lib.intersects_xy(self.env.geodesic.grown, float(x[0]), float(x[1])))

    def point(self, edge: int | None, t: float) -> FloatArray:
        """The route point at parameter t of an edge (vertex 0 for an edgeless route)."""
        if edge is None:
            return self.route.vertices[0].copy()
        # the numpy expression (1 - t) v_a + t v_b on Python floats: the same IEEE
        # operations per coordinate, without four small-array ufunc calls (~2 us a call)
        a, b = self._edge_ends[edge]
        va, vb = self._vertex_list[a], self._vertex_list[b]
        s = 1.0 - t
        return np.array([s * va[0] + t * vb[0], s * va[1] + t * vb[1]])

    def pocket_distances(self, x: Any, wanted: Sequence[int] | None = None) -> FloatArray:
        """d(x, pocket) for the unique pockets (SPEC.md section 5), ``nan`` where not asked.

        Exact as :meth:`GeodesicIndex.point_to_pocket`, batched: 0 inside the closed
        pocket, else the shortest of the visible straight legs to the chord's ends and
        foot and of |x - u| + R_c(u) over the reflex first bends u of x.
        """
        x = np.asarray(x, dtype=float).reshape(2)
        key = x.tobytes()
        cached = self._cache.get(key)
        if cached is None:
            cached = np.full(len(self.pockets), np.nan)
            self._cache[key] = cached
            if len(self._cache) > _DISTANCE_CACHE:
                self._cache.popitem(last=False)
        ids = np.arange(len(self.pockets)) if wanted is None else np.asarray(wanted, dtype=int)
        ids = ids[np.isnan(cached[ids])]
        if ids.size:
            cached[ids] = self._compute_distances(x, ids)
        return cached

    def _compute_distances(self, x: FloatArray, ids: IntArray) -> FloatArray:
        """d(x, pocket) for the pockets ``ids`` (:meth:`pocket_distances`, uncached).

        Compiled (:func:`_pocket_distances_kernel`) where its exact sight filter decides
        every segment, else :meth:`_compute_distances_batched`; both give the floats of
        :meth:`_compute_distances_reference` (tests/test_tracking_distances.py). Why: the
        numpy form below spends ~80 us per new point in ~40 small-array calls; measured
        over 516 points of randsimple-40-1 (all pockets and a third of them) 110 us
        numpy against 24 us compiled, and 455 against 208 us on the 200-vertex
        srpg_iso_aligned0000199, whose boundary points left 181 of 956 queries to the
        fallback (collinear walls).
        """
        inside = self._inside_pockets(x, ids)
        if inside.all():
            return np.zeros(len(ids))
        layout = self._distance_layout(ids)
        geodesic = self.env.geodesic
        edges = geodesic.fan._edges
        if edges is not None:
            ok, legs = _pocket_distances_kernel(
                float(x[0]), float(x[1]), *layout, *geodesic._columns, geodesic.eps, *edges, inside
            )
            if ok:
                return legs  # type: ignore[no-any-return]
        return self._compute_distances_batched(x, inside, layout)

    def _compute_distances_batched(
        self, x: FloatArray, inside: NDArray[np.bool_], layout: _Layout
    ) -> FloatArray:
        """:meth:`_compute_distances` with numpy and one batch of sight tests.

        The form before :func:`_pocket_distances_kernel`, and its fallback when the
        kernel's exact filter leaves a sight test undecided: those rows are GEOS's here.

        Every line of sight a new point needs (to each chord's foot and ends, and the
        untested tangent legs of :meth:`GeodesicIndex.point_legs`) is tested in *one* batch,
        and each distinct segment once: a chord end shared by several chords, a
        chord end that is a reflex vertex (about half are), and a foot that is exactly a
        chord end (clipped) reuse one row. The booleans are those of
        :func:`~proute.geometry.batch.segments_in_polygon` on the same segments (a
        deduplicated row *is* the same segment [x, point]) and the arithmetic is
        unchanged (per pocket the same elementwise operations on the same values), so the
        distances are the same floats (tests/test_tracking_distances.py compares with
        :meth:`_compute_distances_reference`). The part that depends on ``ids`` only (the
        chords' terms, the rows of the fixed targets) is memoised per ``ids``
        (:meth:`_distance_layout`; the sets a step asks for repeat), and the chord ends of
        pockets that contain x are tested too (their distance stays 0): a few more
        segments, but no per-step bookkeeping.

        Why: GEOS costs ~1 us per segment plus ~0.4 us to build its linestring (more for
        hidden segments, ~70% of them), and a call ~3 us more through shapely's wrappers.
        On agplib randsimple-40-1 (seed 1, random waypoints) a new point tested ~54
        segments in two calls; now ~33 in one, and the whole step (p50 of
        :func:`proute.simulate.simulate`, median of 3 runs, load ~0.7) went from 288 to
        ~230 us (this and the wrapper-free shapely calls; 1479 to ~1050 us on sbgdb_ortho
        srpg_iso_aligned0000199). That test is now compiled
        (:class:`~proute.geometry.fan.FanSight`), and so is the whole form where it can be
        (:func:`_pocket_distances_kernel`).
        """
        p, q, d, scale, fixed, slot_p, slot_q, reflex_slot, reach = layout
        # _project_many with its per-chord terms precomputed (the same operations)
        t = np.clip(np.einsum("ij,ij->i", x - p, d) / scale, 0.0, 1.0)
        feet = p + t[:, None] * d
        # a foot clipped to an end is that end's coordinates (p + 0 d == p): it shares the
        # end's row when equal in both coordinates (== also merges -0.0 and 0.0, which no
        # orientation test tells apart)
        at_p = (feet == p).all(axis=1)
        at_q = (feet == q).all(axis=1) & ~at_p
        free = ~(at_p | at_q)
        foot_row = np.where(at_p, slot_p, np.where(at_q, slot_q, len(fixed) - 1 + np.cumsum(free)))
        positions, leg_lengths, seen = self.env.geodesic.point_legs_and_sight(
            x, np.concatenate([fixed, feet[free]]), reflex_slot
        )
        visible = np.concatenate([seen[foot_row], seen[slot_p], seen[slot_q]])
        lengths = np.hypot(*(np.concatenate([feet, p, q]) - x).T)
        legs = np.where(visible, lengths, np.inf).reshape(3, -1).min(axis=0)
        if positions.size:
            via = (leg_lengths[None, :] + reach[:, positions]).min(axis=1)
            legs = np.minimum(legs, via)
        legs[inside] = 0.0
        return legs

    def _distance_layout(self, ids: IntArray) -> _Layout:
        """The ``ids``-only terms of :meth:`_compute_distances`, memoised per ``ids``.

        (p, q, q - p, _project_many's denominator, the distinct chord ends (rows of the
        batch), each pocket's p and q row, each reflex vertex's row or -1, and the rows of
        ``_reach``), all arrays aligned with ``ids``.
        """
        key = ids.tobytes()
        found = self._layouts.get(key)
        if found is not None:
            return found
        ends = self._chord_end_rows[ids]  # (k, 2) rows into _fixed_points
        used = np.unique(ends)
        slot = np.full(len(self._fixed_points), -1, dtype=np.int64)
        slot[used] = np.arange(used.size)
        chords = self._chords[ids]
        found = (
            np.ascontiguousarray(chords[:, 0]),
            np.ascontiguousarray(chords[:, 1]),
            self._chord_steps[ids],
            self._chord_scale[ids],
            self._fixed_points[used],
            slot[ends[:, 0]],
            slot[ends[:, 1]],
            slot[self._reflex_rows],
            self._reach[ids],
        )
        if len(self._layouts) >= _POCKETS_MEMO:
            self._layouts.clear()
        self._layouts[key] = found
        return found

    def _compute_distances_reference(self, x: FloatArray, ids: IntArray) -> FloatArray:
        """:meth:`_compute_distances` before its batching, kept as its test oracle."""
        env = self.env
        geodesic = env.geodesic
        inside = self._inside_pockets(x, ids)
        out = np.zeros(len(ids))
        todo = np.nonzero(~inside)[0]
        if todo.size == 0:
            return out
        chords = np.stack([self.pockets[m].chord for m in ids[todo]])  # (q, 2, 2)
        feet = _project_many(x, chords)
        targets = np.concatenate([feet, chords[:, 0], chords[:, 1]])
        lengths = np.hypot(*(targets - x).T)
        visible = segments_in_polygon(geodesic.grown, x, targets)
        legs = np.where(visible, lengths, np.inf).reshape(3, -1).min(axis=0)
        positions, leg_lengths = geodesic.point_legs(x)
        if positions.size:
            via = (leg_lengths[None, :] + self._reach[np.ix_(ids[todo], positions)]).min(axis=1)
            legs = np.minimum(legs, via)
        out[todo] = legs
        return out

    def _inside_pockets(self, x: FloatArray, ids: IntArray) -> NDArray[np.bool_]:
        """Closed point-in-pocket (within eps) for some pockets, one vectorised call.

        ``shapely.lib.intersects_xy``, the ufunc :func:`shapely.intersects_xy` calls (the
        shapes are prepared in :meth:`build`): the same booleans without its wrapper.
        """
        return np.asarray(
            lib.intersects_xy(self._pocket_shapes[ids], float(x[0]), float(x[1])), dtype=bool
        )

    def region_distance(self, pair: int, end: int, distances: FloatArray) -> float:
        """d(x, R'_ij(p_e)) for ``end`` 0 (p_i) or 1 (p_j), from :meth:`pocket_distances`.

        ``inf`` for an empty region (a one-ended pair): that end never constrains.
        """
        ids = self.pairs[pair].regions[end]
        if len(ids) == 1:  # the common case, without a generator
            return float(distances[ids[0]])
        return float(min((distances[m] for m in ids), default=math.inf))

    def urgent_table(self, edge: int | None, candidates: tuple[int, ...]) -> _UrgentTable:
        """The rows of :func:`_urgent_kernel` for a guard on ``edge`` (None: edgeless).

        One row per (candidate, end), in the order of :func:`_choose_urgent_reference`'s
        loops. :func:`_path_coordinate` splits on which ends of the edge lie on the pair
        path; that depends on (edge, pair) only, so it is decided here and the kernel does
        only the arithmetic ``cum[ka] + (+-t) * length``, the same operations, hence the
        same floats. Memoised per (edge, candidate tuple): a route has a few per edge.
        """
        key = (edge, candidates)
        found = self._urgent_memo.get(key)
        if found is not None:
            return found
        ends_of = None if edge is None else self._edge_ends[edge]
        rows: list[tuple[int, int, tuple[int, ...], float, float, float, int]] = []
        for q in candidates:
            pair = self.pairs[q]
            # `pair.length - a_j` left to right, as the reference form evaluates it
            a_i, far = float(pair.cores[0]), float(pair.length - pair.cores[1])
            base, step = 0.0, 0
            if ends_of is not None:
                position = self.path_index[q]
                ka, kb = position.get(ends_of[0]), position.get(ends_of[1])
                cum = self._cums[q]
                if ka is not None and kb is not None:
                    base, step = cum[ka], (1 if kb > ka else -1)
                elif ka is not None:
                    base = cum[ka]
                elif kb is not None:
                    base = cum[kb]
                else:  # not reachable: candidates pass through the guard's position
                    raise InvalidState(f"pair path {q} does not pass through edge {edge}")
            for end, region in enumerate(pair.regions):
                rows.append((q, end, tuple(region), a_i, far, base, step))
        sizes = np.array([len(row[2]) for row in rows], dtype=np.int64)
        hi = np.cumsum(sizes)
        found = (
            np.array([row[0] for row in rows], dtype=np.int64),
            np.array([row[1] for row in rows], dtype=np.int64),
            hi - sizes,
            hi,
            np.array([m for row in rows for m in row[2]], dtype=np.int64),
            np.array([row[3] for row in rows], dtype=float),
            np.array([row[4] for row in rows], dtype=float),
            np.array([row[5] for row in rows], dtype=float),
            np.array([row[6] for row in rows], dtype=np.int64),
        )
        if len(self._urgent_memo) < _POCKETS_MEMO:
            self._urgent_memo[key] = found
        return found

    def pockets_of(self, pair_ids: Sequence[int]) -> list[int]:
        """The unique pocket ids of the regions of some pairs."""
        key = tuple(pair_ids)
        found = self._pockets_memo.get(key)
        if found is None:
            out: set[int] = set()
            for q in key:
                for region in self.pairs[q].regions:
                    out.update(region)
            found = tuple(sorted(out))
            if len(self._pockets_memo) < _POCKETS_MEMO:
                self._pockets_memo[key] = found
        return list(found)


def plan_fingerprint(env: Environment, route: Route, v_prime: float, intruder_speed: float) -> str:
    """Hash of polygon, route (with representatives), v' and v_I (16 hex digits)."""
    payload = {
        "polygon": env.vertices.tolist(),
        "vertices": route.vertices.tolist(),
        "edges": route.edges.tolist(),
        "representatives": [[r.reflex_vertex, r.vertex] for r in route.representatives],
        "v_prime": None if math.isinf(v_prime) else float(v_prime),
        "intruder_speed": float(intruder_speed),
    }
    text = json.dumps(payload, separators=(",", ":"), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _region_cache(env: Environment, route: Route) -> Any:
    """The speeds module's per-(reflex vertex, edge) shadow cache, shared by all pairs."""
    from proute.speeds import _EdgeShadows

    return _EdgeShadows(env, route)


def _prefix_unions(route: Route, cache: Any, rep: Representative) -> dict[int, Any]:
    """Per tree vertex u: R' of ``rep``'s reflex vertex along the tree path rep -> u.

    The union of the per-edge shadow extremes (``cache``, :class:`speeds.EdgeShadows`) in
    path order from the representative, as :func:`speeds.pair_regions` forms it for the
    pair's first end (SPEC.md section 4, union along a path); one walk of the tree.
    """
    from proute.geometry.shadows import ShadowUnion

    k = rep.reflex_vertex
    out: dict[int, Any] = {rep.vertex: ShadowUnion(k)}
    stack = [rep.vertex]
    adjacency = route.index.adjacency
    while stack:
        a = stack.pop()
        for b, _ in adjacency[a]:
            if b in out:
                continue
            out[b] = out[a].combine(cache.get(k, cache.edge_id[(min(a, b), max(a, b))]))
            stack.append(b)
    return out


def _pockets_of_union(union: Any) -> list[Pocket]:
    pockets = getattr(union, "pockets", None)
    if pockets is None:
        pockets = (union.u_side, union.w_side)
    return [p for p in pockets if p is not None]


def _core_length(
    env: Environment,
    route: Route,
    reflex: int,
    path: Sequence[int],
    cum: FloatArray,
    stars: dict[int, Any],
    memo: dict[tuple[int, int, int], float | None],
) -> float:
    """Tree distance from path[0] along ``path`` over which the path stays in R(v_reflex).

    Decision 7 of the module docstring: from every point of that piece the reflex vertex
    casts no shadow (SPEC.md section 4: the closed wedge of R(v)). R(v) is grown by
    eps, the tolerance of :meth:`Environment.in_wedge` (the planner places p(v) on its
    boundary, e.g. on a cut). 0 when path[0] itself is not in R(v) (numerical noise).
    ``memo`` keeps per (reflex vertex, directed edge) the fraction of the edge from its
    first end that lies in R(v) (None: not even its first end), shared by all pairs.
    """
    shape = stars.get(reflex)
    if shape is None:
        shape = stars[reflex] = env.star_region_shape(reflex).buffer(env.eps)
    verts = route.vertices
    covered = 0.0
    for k in range(len(path) - 1):
        key = (reflex, path[k], path[k + 1])
        if key in memo:
            hi = memo[key]
        else:
            pa, pb = verts[path[k]], verts[path[k + 1]]
            pieces = _visible_pieces(shape, pa, pb, 0.0, 1.0)
            start = [top for lo, top in pieces if lo <= 1e-9]
            hi = memo[key] = max(start) if start else None
        if hi is None:
            break
        covered += hi * float(np.hypot(*(verts[path[k + 1]] - verts[path[k]])))
        if hi < 1.0 - 1e-9:
            break
    return float(min(covered, cum[-1]))


def _pocket_id(pocket: Pocket, ids: dict[bytes, int], pockets: list[Pocket]) -> int:
    key = np.array([pocket.start, pocket.end]).tobytes() + np.asarray(pocket.chord).tobytes()
    found = ids.get(key)
    if found is None:
        found = len(pockets)
        ids[key] = found
        pockets.append(pocket)
    return found


def _tree_distances(route: Route) -> FloatArray:
    """(N, N) tree distances between route vertices (N is small after simplification)."""
    n = route.n_vertices
    if len(route.edges) == 0:
        return np.zeros((n, n))
    e = route.edges
    graph = coo_matrix((route.edge_lengths, (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    return shortest_path(graph, method="D", directed=False)


def _project_many(x: FloatArray, chords: FloatArray) -> FloatArray:
    """Nearest point of every chord to x."""
    p, q = chords[:, 0], chords[:, 1]
    d = q - p
    len2 = np.einsum("ij,ij->i", d, d)
    t = np.clip(np.einsum("ij,ij->i", x - p, d) / np.where(len2 > 0, len2, 1.0), 0.0, 1.0)
    return p + t[:, None] * d


# ------------------------------------------------------------------------- results
@njit
def _sight_row(px, py, fixed, row, cx, cy, dx, dy, side, memo):  # type: ignore[no-untyped-def]
    """:func:`proute.geometry.fan._segment` to ``fixed[row]``, memoised in ``memo``."""
    code = memo[row]
    if code == 2:
        code = _segment(px, py, fixed[row, 0], fixed[row, 1], cx, cy, dx, dy, side)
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
    """:meth:`TrackingContext._compute_distances_batched` compiled: (decided, distances).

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
    if _locate(x0, x1, cx, cy, dx, dy, side) != 1:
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
            sf = _segment(x0, x1, f0, f1, cx, cy, dx, dy, side)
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
            code = _segment(x0, x1, rx[u], ry[u], cx, cy, dx, dy, side)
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


@dataclass(frozen=True)
class StepResult:
    """One tracking step (SPEC.md section 10; API.md POST /track).

    Attributes
    ----------
    guard
        x_g after the step.
    visible
        Whether x_g sees the intruder (the LOS predicate of SPEC.md section 0).
    target
        The target x_g(t+) of Algorithm 4 (for a start: x_g(0)).
    reached
        Whether the guard is at the target after the move.
    active_pair
        (i, j) of the pair whose path the guard follows, or None.
    state
        The next state (JSON-serialisable).
    moved
        Tree distance travelled this step.
    start_rule
        For a start (Algorithm 3): which rule placed the guard, one of
        :data:`START_RULES` (module docstring); None for a step.
    recovering
        The guard's position did not see the intruder, so it moved toward the nearest
        route point that does (rule ``"margin"``, decision 2) instead of by the margin.
    """

    guard: tuple[float, float]
    visible: bool
    target: tuple[float, float]
    reached: bool
    active_pair: tuple[int, int] | None
    state: dict[str, Any]
    moved: float = 0.0
    start_rule: str | None = None
    recovering: bool = False

    def to_dict(self) -> dict[str, Any]:
        """The POST /track response body (API.md); a start adds ``start_rule``."""
        out = {
            "guard": list(self.guard),
            "visible": self.visible,
            "target": list(self.target),
            "reached": self.reached,
            "active_pair": None if self.active_pair is None else list(self.active_pair),
            "state": self.state,
            "recovering": self.recovering,
        }
        if self.start_rule is not None:
            out["start_rule"] = self.start_rule
        return out


# --------------------------------------------------------------------- Algorithm 3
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
    no route point meets that, rule ``"margin"`` of the module docstring (Phi >= 0). The
    rule used is the result's ``start_rule``.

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
    vis = shapely.Polygon(env.visibility_polygon(x0)).buffer(10 * env.eps)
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

    Phi is the margin of decision 2 (:func:`_margin_kernel`): a point where it is >= 0
    meets, for every reflex vertex, the reachability constraint of at least one pair path
    through it, which is what the step keeps (and implies LOS: module docstring). Sampled
    on a grid of :data:`_START_GRID` + 2 points of each visible piece of every edge plus
    the point nearest to x_I(0); returns ``(phi, distance to x_I(0), edge, t, binding)``
    of the best (largest Phi, then nearest), or None when no route point sees x_I(0).
    """
    eps = ctx.env.eps
    best: tuple[float, float, int, float, tuple[int, int] | None] | None = None
    for e, (a, b) in enumerate(ctx._edge_ends):
        pa, pb = ctx.route.vertices[a], ctx.route.vertices[b]
        length = ctx._edge_lengths[e]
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
    """Algorithm 3 without candidate pairs (decision 5 of the module docstring).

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


def _visible_pieces(
    vis: Any, pa: FloatArray, pb: FloatArray, lo: float, hi: float
) -> list[tuple[float, float]]:
    """Parameter ranges of [pa + lo (pb - pa), pa + hi (pb - pa)] inside ``vis``."""
    piece = shapely.LineString([pa + lo * (pb - pa), pa + hi * (pb - pa)])
    if hi - lo <= 1e-15:
        piece = shapely.Point(pa + lo * (pb - pa))
    out = []
    for part in shapely.get_parts(vis.intersection(piece)):
        coords = np.asarray(shapely.get_coordinates(part))
        if len(coords) == 0:
            continue
        t_ends = _edge_parameters(coords, pa, pb)
        out.append((float(t_ends.min()), float(t_ends.max())))
    return out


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


def _edge_parameters(coords: FloatArray, pa: FloatArray, pb: FloatArray) -> FloatArray:
    d = pb - pa
    len2 = float(d @ d)
    if len2 == 0.0:
        return np.zeros(len(coords))
    return np.clip((coords - pa) @ d / len2, 0.0, 1.0)


# --------------------------------------------------------------------- Algorithm 4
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
        ``"urgent"`` (least slack); see the module docstring.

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
        pair = ctx.pairs[q]
        s_guard = _path_coordinate(ctx, q, edge, t)
        distances = ctx.pocket_distances(x_new, ctx.pockets_of([q]))
        s_target = _target_coordinate(ctx, q, end, ctx.region_distance(q, end, distances))
        target = ctx.point(*_path_position(ctx, q, s_target))
        gap = s_target - s_guard
        left = budget - moved
        move = min(abs(gap), left) if math.isfinite(left) else abs(gap)
        s_new = s_guard + math.copysign(move, gap)
        crossing = _first_vertex_between(ctx._cums[q], s_guard, s_new, eps)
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

    A Python loop over ``cum`` (an array or :attr:`TrackingContext._cums`' floats): a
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


def _candidate_pairs(ctx: TrackingContext, edge: int | None, t: float) -> tuple[int, ...]:
    """Pair paths through the guard's position (decision 1 of the module docstring)."""
    if edge is None:
        return ctx.vertex_pairs[0] if ctx.vertex_pairs else ()
    a, b = ctx._edge_ends[edge]
    length = ctx._edge_lengths[edge]
    if t * length <= ctx.env.eps:
        return ctx.vertex_pairs[a]
    if (1.0 - t) * length <= ctx.env.eps:
        return ctx.vertex_pairs[b]
    return ctx.edge_pairs[edge]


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
    length = 0.0 if edge is None else ctx._edge_lengths[edge]
    found, q, end = _urgent_kernel(d_new, d_prev, float(t), length, ctx.env.eps, ctx.rho, *table)
    return (int(q), int(end)) if found else None


@njit
def _row_slack(after, t, length, eps, rho, base, step, core, far, end):  # type: ignore[no-untyped-def]
    """rho d_e - max(0, d_tree(x_g, core_e)) of one row of :meth:`TrackingContext.urgent_table`.

    ``after`` is d_e(x_I(t+)) (finite); the guard's path coordinate is ``base`` (``step``
    0) or ``base + (+-t) length``, as :func:`_path_coordinate` computes it.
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
    """The loop of :func:`_choose_urgent_reference` over flat (pair, end) rows.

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


# ------------------------------------------------------------- the margin rule
#: Sample points per reachable piece of the route in one :func:`_margin_move`.
_MARGIN_SAMPLES = 8

#: Pieces of route (edge parts) explored within one step's reach, at most.
_MAX_PIECES = 64


def _margin_rows(
    ctx: TrackingContext, edge: int | None, candidates: tuple[int, ...]
) -> tuple[_UrgentTable, IntArray]:
    """:meth:`TrackingContext.urgent_table` and each row's reflex-vertex id (compact)."""
    table = ctx.urgent_table(edge, candidates)
    if len(table[0]) == 0:
        return table, np.zeros(0, dtype=np.int64)
    return table, ctx._end_vid[table[0], table[1]]


@njit
def _margin_kernel(  # type: ignore[no-untyped-def]
    d_new, ts, length, eps, rho, n_vid, vid, pair, end, lo, hi, ids, core, far, base, step
):
    """Phi at each parameter of ``ts`` on one edge, and the row that attains it.

    Phi(x) = min over reflex vertices v of max over the rows (pair q, end e) of v of
    slack_qe(x) = rho d(x_I, R'_q(p_e)) - max(0, d_tree(x, core_e)), the rows of
    :meth:`TrackingContext.urgent_table` (same arithmetic as :func:`_urgent_kernel`).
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
    table, vid = _margin_rows(ctx, edge, candidates)
    length = ctx._edge_lengths[edge]
    phi, rows = _margin_kernel(d_new, ts, length, ctx.env.eps, rho, ctx._n_vid, vid, *table)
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
    a, b = ctx._edge_ends[edge]
    length = ctx._edge_lengths[edge]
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
        for nxt in ctx._incident[vertex]:
            if nxt == came or len(pieces) >= _MAX_PIECES:
                continue
            ea, eb = ctx._edge_ends[nxt]
            other, t0 = (eb, 0.0) if ea == vertex else (ea, 1.0)
            seg = ctx._edge_lengths[nxt]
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
        length = ctx._edge_lengths[e]
        a, b = ctx._edge_ends[e]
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


def _tree_gap(ctx: TrackingContext, edge: int, t: float, goal_edge: int, goal_t: float) -> float:
    """Tree distance from the route point (edge, t) to the route point (goal_edge, goal_t)."""
    length = ctx._edge_lengths[edge]
    if goal_edge == edge:
        return abs(goal_t - t) * length
    a, b = ctx._edge_ends[edge]
    c, d = ctx._edge_ends[goal_edge]
    seg = ctx._edge_lengths[goal_edge]
    tree = ctx.tree_distance
    to_c = min(t * length + tree[a, c], (1.0 - t) * length + tree[b, c])
    to_d = min(t * length + tree[a, d], (1.0 - t) * length + tree[b, d])
    return float(min(to_c + goal_t * seg, to_d + (1.0 - goal_t) * seg))


def _nearest_pair_point(ctx: TrackingContext, edge: int, t: float) -> tuple[int, float] | None:
    """The route vertex on some pair path nearest (along the tree) to the guard."""
    best: tuple[float, int, float] | None = None
    for e, (a, b) in enumerate(ctx._edge_ends):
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
    vis = shapely.Polygon(ctx.env.visibility_polygon(x)).buffer(10 * ctx.env.eps)
    best: tuple[float, int, float] | None = None
    for e, (a, b) in enumerate(ctx._edge_ends):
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
        c, d = ctx._edge_ends[goal_edge]
        seg = ctx._edge_lengths[goal_edge]
        via_c = _tree_gap(ctx, edge, t, goal_edge, 0.0) + goal_t * seg
        via_d = _tree_gap(ctx, edge, t, goal_edge, 1.0) + (1.0 - goal_t) * seg
        entry, t_entry = (c, 0.0) if via_c <= via_d else (d, 1.0)
        a, b = ctx._edge_ends[edge]
        length = ctx._edge_lengths[edge]
        tree = ctx.tree_distance
        via_a = t * length + tree[a, entry]
        exit_vertex, t_exit = (a, 0.0) if via_a <= (1.0 - t) * length + tree[b, entry] else (b, 1.0)
        legs.append((edge, t, t_exit))
        path = ctx.route.index.path(exit_vertex, entry)
        for u, w in itertools.pairwise(path):
            e = _edge_index(ctx, u, w)
            legs.append((e, 0.0, 1.0) if ctx._edge_ends[e][0] == u else (e, 1.0, 0.0))
        legs.append((goal_edge, t_entry, goal_t))
    left = budget
    moved = 0.0
    where = (edge, t)
    for e, t0, t1 in legs:
        span = abs(t1 - t0) * ctx._edge_lengths[e]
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


def _path_coordinate(ctx: TrackingContext, q: int, edge: int | None, t: float) -> float:
    """Tree distance from p_i of the guard, on pair path q (which passes through it)."""
    cum = ctx._cums[q]  # pair q's cum as Python floats (same values)
    position = ctx.path_index[q]
    if edge is None:
        return 0.0
    a, b = ctx._edge_ends[edge]
    length = ctx._edge_lengths[edge]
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
    cum = ctx._cums[q]  # pair.cum as Python floats: bisect_right = searchsorted(side="right")
    s = min(max(s, 0.0), cum[-1])
    k = bisect.bisect_right(cum, s) - 1
    k = min(max(k, 0), len(pair.vertices) - 2)
    a, b = pair.vertices[k], pair.vertices[k + 1]
    seg = cum[k + 1] - cum[k]
    frac = 0.0 if seg <= 0.0 else min(max((s - cum[k]) / seg, 0.0), 1.0)
    edge = _edge_index(ctx, a, b)
    ea = ctx._edge_ends[edge][0]
    return edge, (frac if ea == a else 1.0 - frac)


def _edge_index(ctx: TrackingContext, a: int, b: int) -> int:
    return ctx._edge_of[(min(a, b), max(a, b))]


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


# --------------------------------------------------------------------------- state
def _make_state(
    ctx: TrackingContext,
    edge: int | None,
    t: float,
    intruder: FloatArray,
    active: tuple[int, int] | None,
    step: int,
) -> dict[str, Any]:
    return {
        "version": STATE_VERSION,
        "fingerprint": ctx.fingerprint,
        "edge": edge,
        "t": float(t),
        "intruder": [float(intruder[0]), float(intruder[1])],
        "active": None if active is None else [int(active[0]), int(active[1])],
        "step": int(step),
    }


def _parse_state(
    ctx: TrackingContext, state: Any
) -> tuple[int | None, float, FloatArray, tuple[int, int] | None, int]:
    """Validate a received state (structure and consistency with the context)."""
    if not isinstance(state, Mapping):
        raise InvalidState(f"state must be an object, got {type(state).__name__}")
    keys = set(state)
    if keys != _STATE_KEYS:
        missing, extra = sorted(_STATE_KEYS - keys), sorted(keys - _STATE_KEYS)
        raise InvalidState(
            f"state has missing keys {missing} or unknown keys {extra}",
            missing=missing,
            unknown=extra,
        )
    if state["version"] != STATE_VERSION or isinstance(state["version"], bool):
        raise InvalidState(f"state version {state['version']!r} is not {STATE_VERSION}")
    if state["fingerprint"] != ctx.fingerprint:
        raise InvalidState(
            "state belongs to another plan (fingerprint mismatch)",
            code="stale_state",
        )
    n_edges = len(ctx.route.edges)
    edge = state["edge"]
    if n_edges == 0:
        if edge is not None:
            raise InvalidState(f"the route has no edges, state names edge {edge!r}")
    elif not _is_int(edge) or not 0 <= edge < n_edges:
        raise InvalidState(f"state edge {edge!r} is not in [0, {n_edges})")
    t = state["t"]
    if not _is_number(t) or not 0.0 <= float(t) <= 1.0:
        raise InvalidState(f"state parameter t = {t!r} is not a number in [0, 1]")
    point = state["intruder"]
    if (
        not isinstance(point, list | tuple)
        or len(point) != 2
        or not all(_is_number(c) and math.isfinite(float(c)) for c in point)
    ):
        raise InvalidState(f"state intruder {point!r} is not a pair of finite numbers")
    x_prev = np.array([float(point[0]), float(point[1])])
    if not ctx.contains(x_prev):
        raise InvalidState(f"state intruder {x_prev.tolist()} is not in the polygon")
    active = state["active"]
    if active is not None:
        if (
            not isinstance(active, list | tuple)
            or len(active) != 2
            or not all(_is_int(v) for v in active)
            or not 0 <= active[0] < len(ctx.pairs)
            or active[1] not in (0, 1)
        ):
            raise InvalidState(f"state active {active!r} is not [pair index, end 0 or 1]")
        active = (int(active[0]), int(active[1]))
    step = state["step"]
    if not _is_int(step) or step < 0:
        raise InvalidState(f"state step {step!r} is not a non-negative integer")
    return (None if edge is None else int(edge)), float(t), x_prev, active, int(step)


def _check_jump(ctx: TrackingContext, x_prev: FloatArray, x_new: FloatArray, dt: float) -> None:
    """The intruder cannot have moved farther than v_I dt (geodesically) since the state."""
    limit = ctx.intruder_speed * dt * (1.0 + _JUMP_SLACK) + 10.0 * ctx.env.eps
    straight = float(np.hypot(*(x_new - x_prev)))
    if straight <= limit and ctx.sees(x_prev, x_new):
        return
    travelled = straight if straight > limit else ctx.env.geodesic.point_distance(x_prev, x_new)
    if travelled > limit:
        raise InvalidState(
            f"the intruder moved {travelled:.6g} (geodesic) from {x_prev.tolist()} to "
            f"{x_new.tolist()} in dt = {dt:g}, more than v_I dt = {ctx.intruder_speed * dt:.6g}",
            code="impossible_motion",
            distance=travelled,
            limit=ctx.intruder_speed * dt,
        )


def _intruder_point(ctx: TrackingContext, intruder: Any) -> FloatArray:
    try:
        x = np.asarray(intruder, dtype=float).reshape(2)
    except (TypeError, ValueError) as exc:
        raise InvalidOption(f"intruder must be [x, y], got {intruder!r}") from exc
    if not np.all(np.isfinite(x)):
        raise InvalidOption(f"intruder must be finite, got {x.tolist()}")
    if not ctx.contains(x):
        raise OutsidePolygon(
            f"intruder ({x[0]:.9g}, {x[1]:.9g}) is not in the polygon", point=x.tolist()
        )
    return x


def _check_speed(guard_speed: float | None) -> None:
    if guard_speed is None:
        return
    if not _is_number(guard_speed) or math.isnan(guard_speed) or guard_speed < 0:
        raise InvalidOption(
            f"guard_speed must be a number >= 0 (or null for v'), got {guard_speed!r}",
            field="guard_speed",
        )


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _pair_of(point: FloatArray) -> tuple[float, float]:
    return (float(point[0]), float(point[1]))
