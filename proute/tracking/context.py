"""The per-plan tracking context and its caches (SPEC.md sections 4-7 and 10).

:class:`TrackingContext` holds everything a step needs, computed once per plan
(:meth:`~TrackingContext.build`, from a :class:`~proute.pipeline.Plan` or a stored plan
document): the pair paths (:mod:`proute.tracking.pairs`), the unique pockets of their
regions with the per-pocket geodesic vectors of section 5, which pair paths pass through
every tree edge and vertex, the tree distances, and plain-Python copies of the per-step
lookups. Its caches (region distances per intruder position, pocket ids per pair set, the
tables of the compiled rules) are the only state that changes after the build.

The other modules of the package read the context only through its public attributes,
properties and methods; the private fields below are its own. :func:`plan_fingerprint`
ties a tracking state to the plan it was made for.
"""

from __future__ import annotations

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
from shapely import lib

from proute.document import read_plan
from proute.errors import InvalidOption, InvalidState
from proute.geometry import Environment, Pocket
from proute.route import Route, edge_index
from proute.tracking import stored
from proute.tracking.distances import (
    _Layout,
    batched_distances,
    distance_layout,
    layout_distances,
    reference_distances,
)
from proute.tracking.pairs import PairPath, _tree_distances

if TYPE_CHECKING:
    from proute.pipeline import Plan

__all__ = ["TrackingContext", "plan_fingerprint"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


#: Intruder positions whose region distances are kept (x(t) of a step is x(t+) of the last).
_DISTANCE_CACHE = 64


#: Pair sets whose pocket ids (:meth:`TrackingContext.pockets_of`) are remembered; the sets
#: a step asks for are those of the edges and vertices of the route and single pairs.
_POCKETS_MEMO = 4096


#: :meth:`TrackingContext.urgent_table`: the flat rows of :func:`~.kernels._urgent_kernel` (pair,
#: end, lo, hi, ids, core, far, base, step), arrays.
_UrgentTable = tuple[NDArray[Any], ...]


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
        # one tolist of all the cums (tolist gives Python floats), sliced per pair
        bounds = np.cumsum([0] + [len(pair.cum) for pair in self.pairs]).tolist()
        flat = np.concatenate([np.zeros(0), *(pair.cum for pair in self.pairs)]).tolist()
        self._cums = tuple(tuple(flat[lo:hi]) for lo, hi in itertools.pairwise(bounds))
        self._pockets_memo = {}
        self._urgent_memo = {}
        self._layouts = {}
        self._vertex_list = self.route.vertices.tolist()
        reps = self.route.representatives
        vids: dict[int, int] = {}
        for rep in reps:
            vids.setdefault(rep.reflex_vertex, len(vids))
        self._n_vid = len(vids)
        rep_vid = np.array([vids[rep.reflex_vertex] for rep in reps], dtype=np.int64)
        ends = np.array([(pair.i, pair.j) for pair in self.pairs], dtype=np.int64)
        self._end_vid = rep_vid[ends.reshape(-1, 2)].reshape(-1, 2)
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
        plan = read_plan(doc)  # the project's one reader of plan documents
        return cls.build(plan.env, plan.route, plan.v_prime, plan.intruder_speed)

    @classmethod
    def from_stored(cls, doc: Mapping[str, Any], blob: bytes) -> TrackingContext:
        """The context of a plan document from the bytes :meth:`to_bytes` gave (issue 15).

        The same context as :meth:`from_document` (the same arrays, hence the same
        answers), without computing the pair paths, regions, cores and reach vectors
        again: only what is derived from them and the document.

        Raises
        ------
        InvalidState
            A malformed document, or bytes that are not this plan's stored context
            (another plan's fingerprint, another format, corrupted).
        """
        plan = read_plan(doc)
        env, route = plan.env, plan.route
        _check_speeds(plan.v_prime, plan.intruder_speed)
        fingerprint = plan_fingerprint(env, route, plan.v_prime, plan.intruder_speed)
        data = stored.decode(blob, route, fingerprint, len(env.geodesic.reflex))
        return cls._assemble(env, route, plan.v_prime, plan.intruder_speed, data)

    def to_bytes(self) -> bytes:
        """What :meth:`from_stored` needs besides the document, as compact bytes.

        :func:`proute.tracking.stored.encode` of the pair paths, pockets and reach
        vectors, tagged with :attr:`fingerprint`.
        """
        return stored.encode(
            stored.Precomputed(self.pairs, self.pockets, self._reach), self.fingerprint
        )

    @classmethod
    def build(
        cls, env: Environment, route: Route, v_prime: float, intruder_speed: float
    ) -> TrackingContext:
        """Precompute pair paths, regions and distance vectors (SPEC.md sections 4-7)."""
        _check_speeds(v_prime, intruder_speed)
        return cls._assemble(env, route, v_prime, intruder_speed, stored.precompute(env, route))

    @classmethod
    def _assemble(
        cls,
        env: Environment,
        route: Route,
        v_prime: float,
        intruder_speed: float,
        data: stored.Precomputed,
    ) -> TrackingContext:
        """The context from its precomputed part (:meth:`build`, :meth:`from_stored`).

        Which pair paths pass through every edge and vertex (in increasing pair order),
        each path's vertex positions, the tree distances and the prepared pocket shapes.
        """
        pairs, pockets = data.pairs, data.pockets
        edge_of = edge_index(route.edges)
        edge_pairs, vertex_pairs = _pairs_through(route, pairs, edge_of)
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
            pairs=pairs,
            pockets=pockets,
            fingerprint=plan_fingerprint(env, route, v_prime, intruder_speed),
            edge_pairs=edge_pairs,
            vertex_pairs=vertex_pairs,
            path_index=tuple({v: k for k, v in enumerate(p.vertices)} for p in pairs),
            tree_distance=_tree_distances(route),
            _reach=data.reach,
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

        :func:`~proute.tracking.distances.layout_distances` (compiled where it can be)
        with this plan's memoised layout of ``ids``.
        """
        inside = self._inside_pockets(x, ids)
        if inside.all():
            return np.zeros(len(ids))
        return layout_distances(x, inside, self._distance_layout(ids), self.env.geodesic)

    def _compute_distances_batched(
        self, x: FloatArray, inside: NDArray[np.bool_], layout: _Layout
    ) -> FloatArray:
        """:meth:`_compute_distances` with numpy and one batch of sight tests.

        :func:`~proute.tracking.distances.batched_distances`: the kernel's fallback.
        """
        return batched_distances(x, inside, layout, self.env.geodesic)

    def _distance_layout(self, ids: IntArray) -> _Layout:
        """:func:`~proute.tracking.distances.distance_layout` of ``ids``, memoised per ``ids``."""
        key = ids.tobytes()
        found = self._layouts.get(key)
        if found is not None:
            return found
        found = distance_layout(
            ids,
            self._chords,
            self._chord_steps,
            self._chord_scale,
            self._fixed_points,
            self._chord_end_rows,
            self._reflex_rows,
            self._reach,
        )
        if len(self._layouts) >= _POCKETS_MEMO:
            self._layouts.clear()
        self._layouts[key] = found
        return found

    def _compute_distances_reference(self, x: FloatArray, ids: IntArray) -> FloatArray:
        """:meth:`_compute_distances` before its batching, kept as its test oracle."""
        inside = self._inside_pockets(x, ids)
        return reference_distances(x, ids, inside, self.pockets, self._reach, self.env.geodesic)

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
        """The rows of :func:`~.kernels._urgent_kernel` for a guard on ``edge`` (None: edgeless).

        One row per (candidate, end), in the order of :func:`~.rules._choose_urgent_reference`'s
        loops. :func:`~.paths._path_coordinate` splits on which ends of the edge lie on the pair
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

    # -------------------------------------------------- per-plan lookups (read only)
    # The private fields above stay the context's own; the package's free functions
    # read them through these properties and methods (the same objects, no copies).
    @property
    def edge_ends(self) -> tuple[tuple[int, int], ...]:
        """Per route edge its two vertices (``route.edges`` as Python ints)."""
        return self._edge_ends

    @property
    def edge_lengths(self) -> tuple[float, ...]:
        """Per route edge its length (``route.edge_lengths`` as Python floats)."""
        return self._edge_lengths

    @property
    def pair_cums(self) -> tuple[tuple[float, ...], ...]:
        """Per pair path its ``cum`` as Python floats (the same values)."""
        return self._cums

    @property
    def incident_edges(self) -> tuple[tuple[int, ...], ...]:
        """Per route vertex the edges that end there."""
        return self._incident

    @property
    def n_served(self) -> int:
        """Distinct reflex vertices with a representative: the terms of Phi's minimum."""
        return self._n_vid

    def edge_index(self, a: int, b: int) -> int:
        """The route edge between tree vertices a and b (either order)."""
        return self._edge_of[(min(a, b), max(a, b))]

    def margin_table(
        self, edge: int | None, candidates: tuple[int, ...]
    ) -> tuple[_UrgentTable, IntArray]:
        """:meth:`urgent_table` and each row's reflex vertex, as an id below :attr:`n_served`.

        The rows of :func:`~proute.tracking.kernels._margin_kernel` (decision 2 of
        :mod:`proute.tracking`: Phi takes the minimum over the vertices served).
        """
        table = self.urgent_table(edge, candidates)
        if len(table[0]) == 0:
            return table, np.zeros(0, dtype=np.int64)
        return table, self._end_vid[table[0], table[1]]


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


def _check_speeds(v_prime: float, intruder_speed: float) -> None:
    """v_I > 0 finite and v' >= 0 or inf (:meth:`TrackingContext.build`)."""
    if not (math.isfinite(intruder_speed) and intruder_speed > 0):
        raise InvalidOption(f"intruder_speed must be positive, got {intruder_speed}")
    if math.isnan(v_prime) or v_prime < 0:
        raise InvalidOption(f"v_prime must be >= 0 or inf, got {v_prime}")


def _pairs_through(
    route: Route, pairs: Sequence[PairPath], edge_of: Mapping[tuple[int, int], int]
) -> tuple[tuple[tuple[int, ...], ...], tuple[tuple[int, ...], ...]]:
    """Per route edge and per route vertex, the pair paths through it, in pair order.

    Grouped with a stable sort of all the paths' (edge, pair) and (vertex, pair) entries
    at once (issue 15: a Python loop over every vertex of every path cost ~1 s of the
    build at 400 vertices).
    """
    n_vertices, n_edges = route.n_vertices, len(route.edges)
    sizes = np.array([len(p.vertices) for p in pairs], dtype=np.int64)
    flat = np.fromiter(
        itertools.chain.from_iterable(p.vertices for p in pairs),
        dtype=np.int64,
        count=int(sizes.sum()),
    )
    owner = np.repeat(np.arange(len(pairs), dtype=np.int64), sizes)
    # consecutive entries of one path are its edges
    same = owner[1:] == owner[:-1]
    a, b = flat[:-1][same], flat[1:][same]
    keys = np.minimum(a, b) * n_vertices + np.maximum(a, b)
    known = np.array(
        sorted((lo * n_vertices + hi, e) for (lo, hi), e in edge_of.items()), dtype=np.int64
    ).reshape(-1, 2)
    rows = np.minimum(np.searchsorted(known[:, 0], keys), len(known) - 1)
    if keys.size and not np.array_equal(known[rows, 0], keys):
        # only bytes stored for another route get here (from_stored refuses them)
        raise InvalidState("a pair path steps between route vertices that no edge joins")
    edges = known[rows, 1] if keys.size else keys
    return (
        _group(edges, owner[1:][same], n_edges),
        _group(flat, owner, n_vertices),
    )


def _group(keys: IntArray, values: IntArray, n: int) -> tuple[tuple[int, ...], ...]:
    """``values`` grouped by ``keys`` in [0, n), each group in the order given."""
    # 16-bit keys sort by radix (numpy's stable sort), several times faster than int64's
    small = keys.astype(np.uint16) if n <= 2**16 else keys
    order = np.argsort(small, kind="stable")
    bounds = np.concatenate(([0], np.cumsum(np.bincount(keys, minlength=n)))).tolist()
    # one int object per distinct value (tolist makes one per entry: ~28 bytes each, a
    # million entries at 400 vertices, issue 15)
    shared = list(range(int(values.max()) + 1)) if values.size else []
    ordered = list(map(shared.__getitem__, values[order].tolist()))
    return tuple(tuple(ordered[lo:hi]) for lo, hi in itertools.pairwise(bounds))
