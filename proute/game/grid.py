"""The discretisation of the pursuit game (issue 8; SPEC.md sections 0, 6 and 7).

:func:`build_grid` turns a polygon P and a route (a tree, SPEC.md section 6) into the
finite data the game of :mod:`proute.game.solve` runs on:

Intruder states (cells)
    A square grid of side ``h`` (the *resolution*) over the bounding box of P, every square
    clipped to P; each connected part of a clipped square is one cell. The cells cover P.
    Parts thinner than dust (area <= 1e-9 h^2) are dropped (a tolerance, like ``eps``).
    A cell that no guard sample sees whole (see Visibility) is split into its four quarter
    squares, clipped to it, up to ``max_split`` times (default 3, so down to h / 8): the
    conservative game needs every cell seen whole by some sample, and cells straddling a
    shadow boundary are not. Cells unseen after that stay (the conservative speed is then
    unbounded: no finite guard speed is certified at this resolution).
Guard states (samples)
    Every route vertex, plus points every ``delta`` (at most) along every route edge; the
    samples form a tree (the *sample tree*) whose edges are straight pieces of route edges.
Time step
    ``tau = m h / v_I``: in one step the intruder moves at most ``R_I = v_I tau = m h``,
    ``m`` = ``intruder_reach`` cells (default 2). The guard moves at most ``v_g tau`` along
    the tree; moving only between samples, its speed is quantised to about
    ``delta / tau = v_I delta / (m h)`` (``v_I / 16`` with the defaults ``delta = h / 8``).
Step levels and grading (the conservative game; :mod:`proute.game.solve`)
    ``reach_levels`` (default ``(1.0, 0.5, 0.25)``, see Defaults): fractions f of the step
    the guard may choose;
    at level f the intruder in c runs ``f m s_c`` (s_c the side of c's square when
    grading, else h) and
    ``N_C`` and ``sees_reach`` are computed per level (``level_reach``, ``level_sees``).
Adaptive refinement (``refine`` rounds, default 2, see Defaults)
    The conservative game needs, after a step, one sample seeing whole the next
    neighbourhood of every cell the intruder may have reached. Where no sample sees
    the two-step neighbourhood ``N(N(c))`` (shortest level, first sub-step) whole, c and
    the cells of its neighbourhood are split into quarters (down to ``h / 2**max_split``)
    and the tables rebuilt, like grading but where the visibility needs it (narrow
    visibility cones through doors, not only reflex vertices). Measured on the shared
    polygons (closing note of issue 8): it turned 2 of 14 infinite graded bounds finite.
Sub-steps (the conservative game; :mod:`proute.game.solve`)
    ``substeps`` K (default 1): a step of duration T is cut into K sub-steps; during
    sub-step j (1-based) the intruder is within reach ``j / K`` of the step's, so the
    guard's samples there only have to see ``N_C`` at that fraction whole
    (``sub_reach``, ``sub_sees``); K = 1 is the plain rule (the whole move sees the whole
    step's neighbourhood).
    ``grade_reflex`` (default 2, see Defaults): squares within one side of a reflex vertex
    are split
    into quarters that many times, so cells and their steps shrink toward reflex
    vertices (where the guard has to stand on an essential cut to see both edges).
Defaults (issue 19)
    The uniform grid (one level, no grading, no refinement) certifies no finite speed on
    most polygons with a reflex vertex the route must hand over: near a reflex vertex
    the step's neighbourhood is seen whole from one sample only. The defaults are the
    graded grid of issue 8 (levels ``(1, 1/2, 1/4)``, ``grade_reflex = 2``,
    ``refine = 2``) at ``h = diam / 40``. Measured on 46 shared simple polygons up to 44
    vertices and the viewer's 3 examples, route of ``plan(seed=1)`` (bench/game.py,
    table 1; docs/maths.md): ``v_conservative`` finite on 47 of 49 (uniform: 16), for
    about 4 times the uniform grid's seconds (median 17 s) and 1.7 times its cells.
    On the polygons where it failed or hit the time limit, the candidates measured did
    not pay for themselves: ``refine = 3`` made randsimple-40-1 finite (1.5 times the
    seconds) but not randvon-40-1, and gave a looser time-limited bound on
    cgal_vis2_test_simple_polygon_18; ``h = diam / 60`` and ``substeps = 2`` made none
    of them finite, at up to 2.6 and 1.3 times the seconds.
    :meth:`GameGrid.describe` is what the plan document reports as
    ``speeds.game.grid``, and :func:`grid_options` turns it back into these arguments
    (so a stored plan's grid can be rebuilt as it was solved). Polygons with holes take
    the same defaults: a hole's vertices are reflex vertices of P, so grading refines
    around holes too, and the whole-cell visibility argument below is strengthened for
    holes (Visibility).
Intruder moves
    ``N_C(c)``: every cell meeting the component of ``(c + disc(R_I)) ∩ P`` that holds c.
    That set contains every point reachable from c along a path of length <= R_I inside P
    (geodesic reach), so it over-approximates the intruder's moves (the disc is a buffer
    polygon with its radius enlarged so that it circumscribes the true disc).
    ``N_E(c)``: the cells of ``N_C(c)`` whose squares' centres lie within ``R_I`` of the
    centre of c's square: the intruder jumps between square centres, about as far as it can
    run. ``N_E(c)`` is a subset of ``N_C(c)``.
Visibility
    ``sees_centre[g, c]``: sample g sees c's centre (the square's centre when it lies in the
    cell, else a point on the cell's surface). ``sees_cell[g, c]``: g sees every vertex of c.
    For a cell Q in P (a simple polygon; holes below), seeing every vertex of Q means
    seeing all of Q: every triangle abc of a triangulation of Q uses vertices of Q, the
    closed triangles gab, gbc, gca have their boundaries in P, hence lie in P as P is simply
    connected, so g sees every point of abc. The same argument shows that two samples of
    one straight route edge that both see all of Q make every point between them see Q.
    With holes (issue 19) a triangle whose sides lie in P may enclose a hole, so seeing
    Q whole also asks that no hole lie in the hull of the sample, its neighbours on the
    sample tree and Q's square (:func:`_hole_free`).
    ``sees_reach[g, c]``: g sees every cell of ``N_C(c)``.

Line of sight is the closed, ``eps``-tolerant predicate of SPEC.md section 0, evaluated
for one sample against all targets at once by :func:`sees_many` (the batched form of
:func:`proute.geometry.predicates.segment_in_polygon`; tested against it).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray
from scipy import sparse
from scipy.sparse.csgraph import connected_components, shortest_path

from proute.errors import InvalidOption, PlannerExhausted
from proute.geometry import Environment
from proute.geometry.holes import HoledEnvironment
from proute.geometry.predicates import cross2, point_segment_distance
from proute.route import Route, TreeIndex

__all__ = [
    "DEFAULT_GRADE_REFLEX",
    "DEFAULT_REACH_LEVELS",
    "DEFAULT_REFINE",
    "UNIFORM_GRID",
    "GameGrid",
    "PointSites",
    "build_grid",
    "classify_points",
    "grid_options",
    "sees_many",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
#: The game's environments: a simple polygon, or P with holes (issue 19).
GameEnvironment = Environment | HoledEnvironment
BoolArray = NDArray[np.bool_]

#: Segments per quarter circle of the reach buffer; the radius is divided by
#: cos(pi / (4 * _QUAD_SEGS)) so that the polygon circumscribes the true disc.
_QUAD_SEGS = 16
_DUST = 1e-9

#: The default grid of :func:`build_grid` (module docstring, Defaults; issue 19):
#: guard-chosen step lengths 1, 1/2, 1/4 of tau, squares graded twice toward reflex
#: vertices, two rounds of adaptive refinement.
DEFAULT_REACH_LEVELS: tuple[float, ...] = (1.0, 0.5, 0.25)
DEFAULT_GRADE_REFLEX = 2
DEFAULT_REFINE = 2
#: Issue 8's uniform grid (the default before issue 19): one step level, no grading, no
#: refinement. Documents without ``speeds.game.grid`` were solved on it.
UNIFORM_GRID: dict[str, Any] = {"reach_levels": (1.0,), "grade_reflex": 0, "refine": 0}
#: The :func:`build_grid` arguments :meth:`GameGrid.describe` reports (with ``cells``
#: and ``samples``); :func:`grid_options` keeps only these.
_OPTION_KEYS = (
    "resolution",
    "intruder_reach",
    "guard_step",
    "max_split",
    "reach_levels",
    "grade_reflex",
    "refine",
    "substeps",
)


# ----------------------------------------------------------------------- line of sight
@dataclass(frozen=True)
class PointSites:
    """Where points lie on the boundary of P: ``kind`` 0 interior, 1 vertex, 2 edge.

    Attributes
    ----------
    kind
        (m,) int8 codes.
    index
        (m,) vertex or edge index (0 for interior points).
    """

    kind: NDArray[np.int8]
    index: IntArray


def classify_points(env: GameEnvironment, points: FloatArray) -> PointSites:
    """Boundary sites of points (within ``eps`` of a vertex, else of an edge).

    Parameters
    ----------
    env
        The environment.
    points
        (m, 2) points of P.

    Returns
    -------
    PointSites
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    kind = np.zeros(len(pts), dtype=np.int8)
    index = np.zeros(len(pts), dtype=np.int64)
    if len(pts) == 0:
        return PointSites(kind, index)
    dv = np.hypot(
        pts[:, None, 0] - env.vertices[None, :, 0], pts[:, None, 1] - env.vertices[None, :, 1]
    )
    at_vertex = dv.min(axis=1) <= env.eps
    kind[at_vertex] = 1
    index[at_vertex] = dv[at_vertex].argmin(axis=1)
    rest = np.nonzero(~at_vertex)[0]
    if rest.size:
        de = point_segment_distance(pts[rest], env.starts, env.ends)
        on_edge = de.min(axis=1) <= env.eps
        kind[rest[on_edge]] = 2
        index[rest[on_edge]] = de[on_edge].argmin(axis=1)
    return PointSites(kind, index)


@dataclass(frozen=True, eq=False)
class _Cones:
    """Per-vertex data for the local tests: outgoing and incoming unit edge directions."""

    out_dir: FloatArray  # (n, 2) unit (v_{k+1} - v_k)
    in_dir: FloatArray  # (n, 2) unit (v_{k-1} - v_k)
    reflex: BoolArray  # (n,)

    @classmethod
    def of(cls, env: GameEnvironment) -> _Cones:
        out_dir = env.ends - env.starts
        out_dir = out_dir / np.hypot(out_dir[:, 0], out_dir[:, 1])[:, None]
        # the edge into vertex k is edge prev_vertex[k] (k - 1 on one ring; ring-aware
        # with holes, issue 19)
        in_dir = -out_dir[env.prev_vertex]
        return cls(out_dir, in_dir, cross2(out_dir, in_dir) < -1e-12)

    def contains(self, k: IntArray, d: FloatArray, tol: FloatArray) -> BoolArray:
        """Whether unit directions ``d`` point into the closed interior cone at vertex k.

        The interior cone at a vertex of a CCW polygon turns counter-clockwise from the
        outgoing edge to the incoming one; a reflex cone is the complement of a convex
        exterior cone.
        """
        ca = cross2(self.out_dir[k], d) >= -tol
        cb = cross2(d, self.in_dir[k]) >= -tol
        return np.where(self.reflex[k], ca | cb, ca & cb)

    def edge_side(self, k: IntArray, d: FloatArray, tol: FloatArray) -> BoolArray:
        """Whether directions ``d`` leave a point inside edge k into P (or along it)."""
        return cross2(self.out_dir[k], d) >= -tol


def _endpoint_ok(
    cones: _Cones, sites: PointSites, rows: IntArray, d: FloatArray, tol: FloatArray
) -> BoolArray:
    """Local test at a segment endpoint on the boundary: direction ``d`` goes into P."""
    ok = np.ones(len(rows), dtype=bool)
    kind = sites.kind[rows]
    idx = sites.index[rows]
    v = kind == 1
    if v.any():
        ok[v] = cones.contains(idx[v], d[v], tol[v])
    e = kind == 2
    if e.any():
        ok[e] = cones.edge_side(idx[e], d[e], tol[e])
    return ok


def sees_many(
    env: GameEnvironment,
    origin: FloatArray,
    origin_site: PointSites,
    targets: FloatArray,
    target_sites: PointSites,
    cones: _Cones | None = None,
) -> BoolArray:
    """Line of sight from one point of P to many (SPEC.md section 0), vectorised.

    A closed segment from a point of P leaves P exactly where it (i) properly crosses an
    edge, (ii) passes through a vertex with one of its two directions outside the vertex's
    interior cone, or (iii) starts or ends on the boundary heading outside. All three are
    tested for every target at once; only the polygon's n edges and vertices are scanned,
    so the cost is O(m n) numpy work with no per-target Python.

    Parameters
    ----------
    env
        The environment.
    origin
        (2,) viewpoint in P; ``origin_site`` its :func:`classify_points` site (length 1).
    targets
        (m, 2) points of P; ``target_sites`` their sites.
    cones
        Cached per-vertex data (built when None).

    Returns
    -------
    (m,) bool, True where the closed segment lies in P (tolerance ``eps``).
    """
    cones = cones or _Cones.of(env)
    eps = env.eps
    x = np.asarray(origin, dtype=float)
    y = np.asarray(targets, dtype=float).reshape(-1, 2)
    d = y - x
    length = np.hypot(d[:, 0], d[:, 1])
    far = length > eps
    out = np.ones(len(y), dtype=bool)
    if not far.any():
        return out
    rows = np.nonzero(far)[0]
    u = d[rows] / length[rows, None]
    ln = length[rows]
    tol = eps / ln + 1e-12
    a_rel = env.starts[None, :, :] - x  # (1, n, 2)
    b_rel = env.ends[None, :, :] - x
    side_a = u[:, None, 0] * a_rel[..., 1] - u[:, None, 1] * a_rel[..., 0]  # (m, n)
    side_b = u[:, None, 0] * b_rel[..., 1] - u[:, None, 1] * b_rel[..., 0]
    e = cones.out_dir  # unit edge directions
    side_x = cross2(e, x[None, :] - env.starts)  # (n,)
    y_rel = y[rows, None, :] - env.starts[None, :, :]
    side_y = e[None, :, 0] * y_rel[..., 1] - e[None, :, 1] * y_rel[..., 0]
    crosses = (((side_a > eps) & (side_b < -eps)) | ((side_a < -eps) & (side_b > eps))) & (
        ((side_x[None, :] > eps) & (side_y < -eps)) | ((side_x[None, :] < -eps) & (side_y > eps))
    )
    ok = ~crosses.any(axis=1)
    # (ii) vertices on the open segment
    along = u[:, None, 0] * a_rel[..., 0] + u[:, None, 1] * a_rel[..., 1]
    near = (np.abs(side_a) <= eps) & (along > eps) & (along < ln[:, None] - eps) & ok[:, None]
    if near.any():
        ti, vk = np.nonzero(near)
        tol_v = tol[ti]
        good = cones.contains(vk, u[ti], tol_v) & cones.contains(vk, -u[ti], tol_v)
        bad_rows = np.unique(ti[~good])
        ok[bad_rows] = False
    # (iii) endpoints on the boundary
    if origin_site.kind[0] != 0:
        ok &= _endpoint_ok(cones, origin_site, np.zeros(len(rows), dtype=np.int64), u, tol)
    on_boundary = target_sites.kind[rows] != 0
    if on_boundary.any():
        sub = np.nonzero(on_boundary)[0]
        ok[sub] &= _endpoint_ok(cones, target_sites, rows[sub], -u[sub], tol[sub])
    out[rows] = ok
    return out


# -------------------------------------------------------------------------- the grid
@dataclass(frozen=True, eq=False)
class GameGrid:
    """The game's finite data (module docstring; issue 8).

    Attributes
    ----------
    env, route
        The polygon and the route.
    resolution
        h, the side of the grid squares.
    intruder_speed
        v_I.
    intruder_reach
        m: the intruder moves at most ``m h`` per step.
    tau
        Time step ``m h / v_I``.
    guard_step
        delta: the largest spacing of guard samples along a route edge.
    cells
        (C,) shapely polygons, the intruder states.
    squares, sides
        (C, 2) centres and (C,) sides of the squares the cells were clipped from.
    centres
        (C, 2) the points the estimate looks at.
    samples
        (G, 2) guard positions; the first ``route.n_vertices`` are the route's vertices.
    sample_edges
        (G - 1, 2) sample-tree edges (a forest edge list when the route is a forest).
    sample_route_edge
        (G,) route edge holding each sample (-1 for route vertices).
    distances
        (G, G) tree distances between samples.
    sees_centre, sees_cell, sees_reach
        (G, C) visibility tables (module docstring).
    reach_conservative, reach_tau, reach_estimate
        (C, C) CSR boolean matrices (diagonal included): N_C at the first level (row c at
        c's own reach ``reach_levels[0] * m s_c`` when graded), N_C at the uniform reach
        ``m h`` of one tau (the reactive game's moves; the same matrix when uniform), and
        N_E (the estimate's moves).
    reach_levels
        (L,) the step levels f of the conservative game, descending: at level f the
        intruder in cell c runs for ``f m s_c / v_I`` (s_c its square's side).
    level_reach, level_sees
        Per level: N_C (C, C) at reach ``f m s_c``, and (L, G, C) "g sees every cell of
        that neighbourhood whole. ``sees_reach`` is their union over levels (a state is
        initially safe when some level's neighbourhood is seen whole).
    step_fractions, cell_step
        (D,) distinct step durations over ``tau``, descending; (L, C) the index of cell
        c's duration at each level.
    substeps
        K, the sub-steps per step.
    sub_reach, sub_sees
        Per level and sub-step j = 1..K: N_C (C, C) at reach ``(j / K) f m s_c``, and
        (L, K, G, C) "g sees every cell of it whole". The last sub-step is the level's
        whole step (``sub_reach[l][-1] is level_reach[l]``).
    max_split, grade_reflex, refine
        The :func:`build_grid` arguments the grid was built with (``refine`` as asked;
        ``refine_rounds`` the rounds that split cells, fewer when none was left to split).
    refine_rounds
        Rounds of adaptive refinement that split cells.
    seconds
        Time to build.
    """

    env: GameEnvironment
    route: Route
    resolution: float
    intruder_speed: float
    intruder_reach: float
    tau: float
    guard_step: float
    cells: NDArray[np.object_]
    squares: FloatArray
    sides: FloatArray
    centres: FloatArray
    samples: FloatArray
    sample_edges: IntArray
    sample_route_edge: IntArray
    distances: FloatArray
    sees_centre: BoolArray
    sees_cell: BoolArray
    sees_reach: BoolArray
    reach_conservative: sparse.csr_array
    reach_tau: sparse.csr_array
    reach_estimate: sparse.csr_array
    reach_levels: FloatArray
    level_reach: tuple[sparse.csr_array, ...]
    level_sees: BoolArray
    step_fractions: FloatArray
    cell_step: IntArray
    substeps: int
    sub_reach: tuple[tuple[sparse.csr_array, ...], ...]
    sub_sees: BoolArray
    max_split: int
    grade_reflex: int
    refine: int
    refine_rounds: int
    seconds: float
    tree_edges: tuple[IntArray, ...] = ()

    @property
    def step_durations(self) -> FloatArray:
        """(K,) the conservative game's distinct step durations (``<= tau``)."""
        return self.tau * self.step_fractions

    def describe(self) -> dict[str, Any]:
        """The grid as ``speeds.game.grid`` of the plan document reports it (API.md).

        The :func:`build_grid` arguments it was built with (``reach_levels`` as a list,
        descending), so that ``build_grid(env, route, intruder_speed=...,
        **grid_options(grid.describe()))`` builds it again, plus its size: ``cells`` C
        and ``samples`` G.

        Returns
        -------
        dict
            ``resolution``, ``intruder_reach``, ``guard_step``, ``max_split``,
            ``reach_levels``, ``grade_reflex``, ``refine``, ``substeps``, ``cells``,
            ``samples``.
        """
        return {
            "resolution": float(self.resolution),
            "intruder_reach": float(self.intruder_reach),
            "guard_step": float(self.guard_step),
            "max_split": int(self.max_split),
            "reach_levels": [float(f) for f in self.reach_levels],
            "grade_reflex": int(self.grade_reflex),
            "refine": int(self.refine),
            "substeps": int(self.substeps),
            "cells": self.n_cells,
            "samples": self.n_samples,
        }

    @property
    def n_cells(self) -> int:
        """C, the number of intruder states."""
        return len(self.cells)

    @property
    def n_samples(self) -> int:
        """G, the number of guard states."""
        return len(self.samples)

    @cached_property
    def sample_tree(self) -> TreeIndex:
        """Path queries on the sample tree (the first spanning tree of a route with cycles)."""
        return self.trees[0][0]

    @property
    def n_trees(self) -> int:
        """Spanning trees the conservative game moves along (1 for a tree route)."""
        return max(1, len(self.tree_edges))

    @cached_property
    def trees(self) -> tuple[tuple[TreeIndex, FloatArray], ...]:
        """Per spanning tree of the sample graph: its path index and (G, G) distances.

        A tree route has one, the sample tree itself, with :attr:`distances`. A route with
        cycles (issue 19, round a pillar) has two spanning trees cut at far-apart edges of
        every cycle (:func:`_spanning_trees`): the conservative game's moves are tree
        paths, each sound in its own tree, and a short move on a cycle avoids one of the
        two cuts.
        """
        if not self.tree_edges:
            edges = self.sample_edges
            d = self.samples[edges[:, 1]] - self.samples[edges[:, 0]]
            index = TreeIndex(self.n_samples, edges, np.hypot(d[:, 0], d[:, 1]))
            return ((index, self.distances),)
        out = []
        for keep in self.tree_edges:
            edges = self.sample_edges[keep]
            d = self.samples[edges[:, 1]] - self.samples[edges[:, 0]]
            index = TreeIndex(self.n_samples, edges, np.hypot(d[:, 0], d[:, 1]))
            out.append((index, _tree_distances(self.samples, edges)))
        return tuple(out)

    @cached_property
    def _cell_tree(self) -> shapely.STRtree:
        return shapely.STRtree(self.cells)

    def locate(self, point: Any) -> int:
        """The cell holding ``point`` (the nearest cell for a point just outside all).

        Parameters
        ----------
        point
            (2,) a point of P.

        Returns
        -------
        Cell index (the lowest one when the point lies on a shared side).
        """
        p = shapely.Point(np.asarray(point, dtype=float))
        hits = self._cell_tree.query(p, predicate="intersects")
        if len(hits):
            return int(np.min(hits))
        return int(self._cell_tree.nearest(p))

    def nearest_sample(self, point: Any) -> int:
        """The guard sample nearest (Euclidean) to ``point``."""
        d = self.samples - np.asarray(point, dtype=float)
        return int(np.argmin(np.hypot(d[:, 0], d[:, 1])))


def _grid_cells(
    env: GameEnvironment, h: float
) -> tuple[NDArray[np.object_], FloatArray, FloatArray]:
    """Cells (clipped squares, split into parts), their squares' centres and sides."""
    x0, y0, x1, y1 = env.bounds
    nx = max(1, math.ceil((x1 - x0) / h - 1e-9))
    ny = max(1, math.ceil((y1 - y0) / h - 1e-9))
    ox = x0 - 0.5 * (nx * h - (x1 - x0))
    oy = y0 - 0.5 * (ny * h - (y1 - y0))
    ii, jj = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    centres = np.stack([ox + (ii.ravel() + 0.5) * h, oy + (jj.ravel() + 0.5) * h], axis=1)
    return _clip_squares(env, centres, np.full(len(centres), h), None, h)


def _clip_squares(
    env: GameEnvironment,
    centres: FloatArray,
    sides: FloatArray,
    within: NDArray[np.object_] | None,
    h: float,
) -> tuple[NDArray[np.object_], FloatArray, FloatArray]:
    """Squares clipped to P (or to ``within``), split into parts; dust dropped."""
    half = 0.5 * sides
    boxes = shapely.box(
        centres[:, 0] - half, centres[:, 1] - half, centres[:, 0] + half, centres[:, 1] + half
    )
    clipped = shapely.intersection(boxes, env.shape if within is None else within)
    parts, owner = shapely.get_parts(clipped, return_index=True)
    keep = (shapely.get_type_id(parts) == 3) & (shapely.area(parts) > _DUST * h * h)
    return parts[keep], centres[owner[keep]], sides[owner[keep]]


def _cell_centres(cells: NDArray[np.object_], nominal: FloatArray) -> FloatArray:
    """The square's centre when it lies in the cell, else a point on the cell's surface."""
    centre = nominal.copy()
    inside = shapely.intersects_xy(cells, centre[:, 0], centre[:, 1])
    if not inside.all():
        centre[~inside] = shapely.get_coordinates(shapely.point_on_surface(cells[~inside]))
    return centre


def _split(
    env: GameEnvironment,
    cells: NDArray[np.object_],
    nominal: FloatArray,
    sides: FloatArray,
    h: float,
) -> tuple[NDArray[np.object_], FloatArray, FloatArray]:
    """Each cell's four quarter squares clipped to the cell."""
    quarter = np.array([[-1, -1], [1, -1], [-1, 1], [1, 1]], dtype=float) * 0.25
    centres = (nominal[:, None, :] + quarter[None, :, :] * sides[:, None, None]).reshape(-1, 2)
    within = np.repeat(cells, 4)
    return _clip_squares(env, centres, np.repeat(0.5 * sides, 4), within, h)


def _cell_vertices(cells: NDArray[np.object_], tol: float) -> tuple[FloatArray, sparse.csr_array]:
    """Distinct cell vertices and the (C, P) incidence matrix cell -> its vertices."""
    coords, owner = shapely.get_coordinates(shapely.get_exterior_ring(cells), return_index=True)
    # drop each ring's closing point
    last = np.r_[owner[1:] != owner[:-1], True]
    coords, owner = coords[~last], owner[~last]
    keys = np.round(coords / tol).astype(np.int64)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    points = coords[first]
    inc = sparse.csr_array(
        (np.ones(len(owner), dtype=np.float32), (owner, inverse.ravel())),
        shape=(len(cells), len(points)),
    )
    inc.sum_duplicates()
    inc.data[:] = 1.0
    return points, inc


def _reach_conservative(
    env: GameEnvironment, cells: NDArray[np.object_], radius: float | FloatArray
) -> sparse.csr_array:
    """N_C: cells meeting the component of (c + disc(radius)) ∩ P holding c (per cell)."""
    grown = (
        np.asarray(radius, dtype=float) / math.cos(math.pi / (4 * _QUAD_SEGS)) * (1 + 1e-9)
        + env.eps
    )
    buf = shapely.intersection(shapely.buffer(cells, grown, quad_segs=_QUAD_SEGS), env.shape)
    parts, owner = shapely.get_parts(buf, return_index=True)
    poly = shapely.get_type_id(parts) == 3
    parts, owner = parts[poly], owner[poly]
    own = shapely.intersects(parts, cells[owner])
    parts, owner = parts[own], owner[own]
    tree = shapely.STRtree(cells)
    src, dst = tree.query(parts, predicate="intersects")
    rows = np.r_[owner[src], np.arange(len(cells))]
    cols = np.r_[dst, np.arange(len(cells))]
    mat = sparse.csr_array(
        (np.ones(len(rows), dtype=np.float32), (rows, cols)), shape=(len(cells), len(cells))
    )
    mat.sum_duplicates()
    mat.data[:] = 1.0
    return mat


def _level_reach(
    env: GameEnvironment,
    cells: NDArray[np.object_],
    reach: FloatArray,
    levels: FloatArray,
    sees_cell: BoolArray,
    substeps: int = 1,
) -> tuple[list[list[sparse.csr_array]], BoolArray, FloatArray, IntArray]:
    """N_C at every step level and sub-step, and who sees each neighbourhood whole.

    ``reach`` (C,) is each cell's full reach (``m`` times its square's side). Returns
    (N_C per level and sub-step, sees (L, K, G, C), the distinct step fractions of
    ``tau`` in descending order, (L, C) each cell's step at each level as an index
    into them).
    """
    unseen = (~sees_cell).T.astype(np.float32)  # (C, G)
    mats: list[list[sparse.csr_array]] = []
    seen: list[list[BoolArray]] = []
    for f in levels:
        row_m, row_s = [], []
        for j in range(1, substeps + 1):
            mat = _reach_conservative(env, cells, float(f) * reach * (j / substeps))
            row_m.append(mat)
            row_s.append(((mat @ unseen) < 0.5).T)
        mats.append(row_m)
        seen.append(row_s)
    fraction = levels[:, None] * (reach / float(reach.max()))[None, :]
    distinct, index = np.unique(-np.round(fraction, 12), return_inverse=True)
    return mats, np.ascontiguousarray(np.array(seen)), -distinct, index.reshape(fraction.shape)


def _to_refine(
    sub_mats: list[list[sparse.csr_array]], sees_cell: BoolArray, sides: FloatArray, finest: float
) -> BoolArray:
    """Cells to split by ``build_grid(refine=...)`` (never below ``finest``).

    A state (g, c) can only survive if, after the step, one sample sees whole the next
    neighbourhood of every cell the intruder may have reached: the two-step
    neighbourhood ``N(N(c))`` at the shortest level and first sub-step. Cells where no
    sample does are split, with the cells of their neighbourhood (a big neighbour would
    stay in it whole).
    """
    smallest = sub_mats[-1][0]  # the last level is the shortest step
    two = (smallest @ smallest) > 0.5
    unseen = (~sees_cell).T.astype(np.float32)  # (C, G)
    bad = ~(((two.astype(np.float32) @ unseen) < 0.5).any(axis=1))  # (C,)
    if not bad.any():
        return bad
    near = (smallest.T @ bad.astype(np.float32)) > 0.5
    return (bad | near) & (sides > finest * (1 + 1e-9))


def _near_reflex(env: GameEnvironment, nominal: FloatArray, sides: FloatArray) -> BoolArray:
    """Squares within one side of a reflex vertex (to be graded toward it)."""
    idx = np.asarray(env.reflex_vertices, dtype=np.int64)
    if idx.size == 0:
        return np.zeros(len(nominal), dtype=bool)
    r = env.vertices[idx]
    gap = np.abs(nominal[:, None, :] - r[None, :, :]).max(axis=2) - 0.5 * sides[:, None]
    return (gap < sides[:, None]).any(axis=1)


def _reach_estimate(
    conservative: sparse.csr_array, nominal: FloatArray, reach: float
) -> sparse.csr_array:
    """N_E: the cells of N_C whose squares' centres lie within ``reach``."""
    coo = conservative.tocoo()
    diff = nominal[coo.row] - nominal[coo.col]
    keep = (diff[:, 0] ** 2 + diff[:, 1] ** 2) <= reach * reach * (1 + 1e-9)
    mat = sparse.csr_array(
        (coo.data[keep], (coo.row[keep], coo.col[keep])), shape=conservative.shape
    )
    return mat


def _samples(route: Route, delta: float) -> tuple[FloatArray, IntArray, IntArray]:
    """Route vertices plus points every <= delta along each edge; the sample tree."""
    pts = [route.vertices]
    edges: list[IntArray] = []
    owner = [np.full(route.n_vertices, -1, dtype=np.int64)]
    nxt = route.n_vertices
    for k, ((a, b), length) in enumerate(zip(route.edges, route.edge_lengths, strict=True)):
        m = max(1, math.ceil(length / delta - 1e-9))
        if m == 1:
            edges.append(np.array([[a, b]], dtype=np.int64))
            continue
        t = np.arange(1, m) / m
        pa, pb = route.vertices[a], route.vertices[b]
        pts.append(pa + t[:, None] * (pb - pa))
        ids = np.arange(nxt, nxt + m - 1, dtype=np.int64)
        owner.append(np.full(m - 1, k, dtype=np.int64))
        chain = np.r_[a, ids, b]
        edges.append(np.stack([chain[:-1], chain[1:]], axis=1))
        nxt += m - 1
    sample_edges = np.vstack(edges) if edges else np.zeros((0, 2), dtype=np.int64)
    return np.vstack(pts), sample_edges, np.concatenate(owner)


def _tree_distances(samples: FloatArray, sample_edges: IntArray) -> FloatArray:
    g = len(samples)
    if len(sample_edges) == 0:
        return np.zeros((g, g))
    d = samples[sample_edges[:, 1]] - samples[sample_edges[:, 0]]
    w = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-300)  # csgraph drops explicit zeros
    graph = sparse.csr_array((w, (sample_edges[:, 0], sample_edges[:, 1])), shape=(g, g))
    return shortest_path(graph, method="D", directed=False)


#: At most this many spanning trees of a sample graph with cycles (each costs one more
#: product per sub-step of the conservative game).
MAX_SPANNING_TREES = 4


def _spanning_trees(samples: FloatArray, sample_edges: IntArray) -> tuple[IntArray, ...]:
    """Spanning trees of a sample graph with cycles, as indices into ``sample_edges``.

    Empty when the graph is a forest (the route is a tree: the sample tree is the only
    one, and nothing changes). Else the first is the shortest-path tree from sample 0;
    each edge it leaves out closes one fundamental cycle, and the second tree puts that
    edge back and cuts the cycle's edge half the cycle's length away instead (a path
    shorter than half of a cycle cannot hold both cuts of that cycle, so every such move
    lies in one of the two trees), when that gives a spanning tree (not when cycles share
    edges). Then shortest-path trees from the extreme samples, up to
    :data:`MAX_SPANNING_TREES` distinct trees. Each tree's moves are real route paths, so
    more trees only allow more moves: still sound.
    """
    g = len(samples)
    if len(sample_edges) == 0:
        return ()
    w = np.hypot(*(samples[sample_edges[:, 1]] - samples[sample_edges[:, 0]]).T)
    n_comp, _ = connected_components(
        sparse.csr_array(
            (np.ones(len(sample_edges)), (sample_edges[:, 0], sample_edges[:, 1])), shape=(g, g)
        ),
        directed=False,
    )
    if len(sample_edges) == g - n_comp:
        return ()  # a forest
    graph = sparse.csr_array(
        (np.maximum(w, 1e-300), (sample_edges[:, 0], sample_edges[:, 1])), shape=(g, g)
    )
    key = {(min(a, b), max(a, b)): k for k, (a, b) in enumerate(sample_edges.tolist())}

    def spt(root: int) -> BoolArray:
        _, pred = shortest_path(
            graph, method="D", directed=False, indices=root, return_predecessors=True
        )
        row = np.asarray(pred).ravel()
        mask = np.zeros(len(sample_edges), dtype=bool)
        for v in range(g):
            u = int(row[v])
            if u >= 0:
                mask[key[(min(u, v), max(u, v))]] = True
        return mask

    in_first = spt(0)
    if in_first.sum() != g - 1:
        return ()  # several components: the game's other parts assume one sample tree
    first = np.nonzero(in_first)[0]
    trees = [first]
    # shortest-path trees from the samples farthest west, east, south and north cut the
    # cycles elsewhere (cycles that share edges, where the antipodal cuts below fail)
    for root in dict.fromkeys(
        int(k)
        for k in (
            np.argmin(samples[:, 0]),
            np.argmax(samples[:, 0]),
            np.argmin(samples[:, 1]),
            np.argmax(samples[:, 1]),
        )
    ):
        other = np.nonzero(spt(root))[0]
        if len(trees) < MAX_SPANNING_TREES - 1 and not any(np.array_equal(other, t) for t in trees):
            trees.append(other)
    index = TreeIndex(g, sample_edges[first], w[first])
    second = in_first.copy()
    for e in np.nonzero(~in_first)[0]:
        a, b = (int(x) for x in sample_edges[e])
        path = index.path(a, b)  # the cycle: a .. b along the tree, then back by e
        cum = np.r_[0.0, np.cumsum(np.hypot(*np.diff(samples[path], axis=0).T))]
        half = 0.5 * (cum[-1] + w[e])
        j = int(np.clip(np.searchsorted(cum, half - 0.5 * w[e]), 1, len(path) - 1))
        u, v = path[j - 1], path[j]
        second[e] = True
        second[key[(min(u, v), max(u, v))]] = False
    tree = sample_edges[second]
    n2, _ = connected_components(
        sparse.csr_array((np.ones(len(tree)), (tree[:, 0], tree[:, 1])), shape=(g, g)),
        directed=False,
    )
    if second.sum() == g - 1 and n2 == 1:
        trees.insert(1, np.nonzero(second)[0])
    return tuple(trees)


def _visibility(
    env: GameEnvironment,
    samples: FloatArray,
    targets: FloatArray,
    check: Callable[[], None] | None = None,
) -> BoolArray:
    """(G, T) line of sight from every sample to every target (``check()`` every 32
    samples: the build's deadline)."""
    cones = _Cones.of(env)
    s_sites = classify_points(env, samples)
    t_sites = classify_points(env, targets)
    out = np.empty((len(samples), len(targets)), dtype=bool)
    for g in range(len(samples)):
        if check is not None and g % 32 == 0:
            check()
        site = PointSites(s_sites.kind[g : g + 1], s_sites.index[g : g + 1])
        out[g] = sees_many(env, samples[g], site, targets, t_sites, cones)
    return out


def _cell_visibility(
    env: GameEnvironment,
    samples: FloatArray,
    cells: NDArray[np.object_],
    centres: FloatArray,
    h: float,
    squares: tuple[FloatArray, FloatArray, IntArray] | None = None,
    check: Callable[[], None] | None = None,
) -> tuple[BoolArray, BoolArray]:
    """(G, C) tables: sample sees the cell's centre; sample sees the cell whole.

    Seeing whole is seeing every vertex of the cell (module docstring, Visibility) and,
    when P has holes, no hole enclosed by the sample, its sample-tree neighbours and the
    cell's square (:func:`_hole_free`); ``squares`` is then (nominal centres, sides,
    sample edges).
    """
    corners, incidence = _cell_vertices(cells, max(env.eps, 1e-12 * h))
    vis = _visibility(env, samples, np.vstack([centres, corners]), check)
    counts = np.asarray(incidence.sum(axis=1)).ravel()
    seen = (incidence @ vis[:, len(centres) :].T.astype(np.float32)).T
    whole = seen >= counts[None, :] - 0.5
    holes = _hole_points(env)
    if len(holes) and squares is not None:
        whole &= _hole_free(samples, squares[2], squares[0], squares[1], whole, holes, env.eps)
    return vis[:, : len(centres)], whole


def _hole_points(env: GameEnvironment) -> FloatArray:
    """One point inside each hole of P ((0, 2) for a simple polygon)."""
    interiors = list(env.shape.interiors)
    if not interiors:
        return np.zeros((0, 2))
    return np.asarray(
        [shapely.get_coordinates(shapely.Polygon(r).point_on_surface())[0] for r in interiors],
        dtype=float,
    )


def _hole_free(
    samples: FloatArray,
    sample_edges: IntArray,
    nominal: FloatArray,
    sides: FloatArray,
    mask: BoolArray,
    holes: FloatArray,
    tol: float,
) -> BoolArray:
    """(G, C): no hole point in the closed hull of g, g's sample neighbours and c's square.

    Why (issue 19): the triangle argument of the module docstring needs the closed
    triangles gab (g a sample, ab in the cell) to lie in P once their sides do. With
    holes, a triangle whose sides lie in P can still enclose a hole; the hole's interior
    then misses the sides, so the whole hole, and the point of it we test, lies inside
    the triangle, hence inside the hull of g and the cell's square. The same holds for
    the triangle s1 s2 p of two adjacent samples of a route edge and a point p of the
    cell (the argument that every point between two samples sees what both see whole),
    which is why g's neighbours on the sample tree are in the hull. A hull that contains
    a hole point without enclosing the hole only makes the test conservative.

    The test is the angular one: q lies outside the hull of a finite set S iff the
    directions from q to S fit in an open half-plane, i.e. their largest angular gap
    exceeds pi (a gap of exactly pi, q on the hull's boundary, counts as inside).
    """
    g_count = mask.shape[0]
    out = mask.copy()
    nbrs: list[list[int]] = [[g] for g in range(g_count)]
    for a, b in sample_edges.tolist():
        nbrs[a].append(b)
        nbrs[b].append(a)
    offsets = 0.5 * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=float)
    squares = nominal[:, None, :] + sides[:, None, None] * offsets[None, :, :]  # (C, 4, 2)
    lo_sq, hi_sq = squares.min(axis=1), squares.max(axis=1)
    for g in range(g_count):
        cols = np.nonzero(mask[g])[0]
        if cols.size == 0:
            continue
        own = samples[nbrs[g]]  # (k, 2)
        lo = np.minimum(lo_sq[cols], own.min(axis=0)) - tol
        hi = np.maximum(hi_sq[cols], own.max(axis=0)) + tol
        for q in holes:
            near = np.nonzero((lo <= q).all(axis=1) & (hi >= q).all(axis=1))[0]
            if near.size == 0:
                continue
            pts = (
                np.concatenate(
                    [np.broadcast_to(own, (near.size, *own.shape)), squares[cols[near]]], axis=1
                )
                - q
            )  # (m, k + 4, 2)
            on = (np.abs(pts) <= tol).all(axis=2).any(axis=1)
            ang = np.sort(np.arctan2(pts[..., 1], pts[..., 0]), axis=1)
            gaps = np.diff(np.concatenate([ang, ang[:, :1] + 2 * math.pi], axis=1), axis=1)
            inside = on | (gaps.max(axis=1) <= math.pi + 1e-9)
            out[g, cols[near[inside]]] = False
    return out


def build_grid(
    env: GameEnvironment,
    route: Route,
    *,
    resolution: float | None = None,
    intruder_speed: float = 1.0,
    intruder_reach: float = 2.0,
    guard_step: float | None = None,
    max_split: int = 3,
    reach_levels: tuple[float, ...] | None = None,
    grade_reflex: int | None = None,
    substeps: int = 1,
    refine: int | None = None,
    deadline: float | None = None,
) -> GameGrid:
    """Discretise P and the route for the game (module docstring; issue 8).

    Parameters
    ----------
    env
        The environment.
    route
        The guard's route (a tree of straight edges in P).
    resolution
        h (default ``diam / 40``).
    intruder_speed
        v_I > 0.
    intruder_reach
        m > 0: the intruder moves up to ``m h`` per step (``tau = m h / v_I``).
    guard_step
        delta: the largest sample spacing along route edges (default ``h / 8``).
    max_split
        A cell that no sample sees whole is split into quarters, up to this depth.
    reach_levels
        Fractions f in (0, 1] of ``tau`` for the conservative game's adaptive step: each
        cell gets the largest f such that some sample sees every cell within ``f m h``
        of it whole (the smallest f when none does). ``(1.0,)`` is a uniform step.
        None: :data:`DEFAULT_REACH_LEVELS`.
    grade_reflex
        Squares within one side of a reflex vertex are split into quarters, this many
        times (a mesh graded toward reflex vertices; at most ``max_split``). With
        grading a cell's reach is ``m`` times its own square's side (else ``m h``).
        None: :data:`DEFAULT_GRADE_REFLEX`; 0 with ``refine = 0`` and
        ``reach_levels = (1.0,)`` is the uniform grid of issue 8.
    substeps
        K >= 1: sub-steps per step of the conservative game (module docstring).
    refine
        Rounds of adaptive refinement (module docstring): cells whose smallest
        neighbourhood no sample sees whole are split, with that neighbourhood's cells,
        down to ``h / 2**max_split``. Implies graded reach (``m`` times a cell's side).
        None: :data:`DEFAULT_REFINE`.
    deadline
        A :func:`time.perf_counter` value after which the build stops between its
        passes with ``PlannerExhausted`` (``game_budget_exhausted``); None: no bound (a
        plan of P with holes passes its budget, issue 19).

    Returns
    -------
    GameGrid

    Raises
    ------
    InvalidOption
        For non-positive or non-finite numbers, or an empty route.
    """
    import time

    start = time.perf_counter()
    h = env.diam / 40.0 if resolution is None else float(resolution)
    delta = h / 8.0 if guard_step is None else float(guard_step)
    for name, value in (
        ("resolution", h),
        ("intruder_speed", intruder_speed),
        ("intruder_reach", intruder_reach),
        ("guard_step", delta),
    ):
        if not (math.isfinite(value) and value > 0):
            raise InvalidOption(f"{name} must be a positive number, got {value}", field=name)
    reach_levels = DEFAULT_REACH_LEVELS if reach_levels is None else reach_levels
    grade_reflex = DEFAULT_GRADE_REFLEX if grade_reflex is None else grade_reflex
    refine = DEFAULT_REFINE if refine is None else refine
    levels = np.array(sorted({float(f) for f in reach_levels}, reverse=True))
    if len(levels) == 0 or not (
        np.isfinite(levels).all() and levels.min() > 0 and levels.max() <= 1
    ):
        raise InvalidOption(
            f"reach_levels must be fractions in (0, 1], got {reach_levels}", field="reach_levels"
        )
    if route.n_vertices == 0:
        raise InvalidOption("the route has no vertex", field="route")
    for name, count in (
        ("max_split", max_split),
        ("grade_reflex", grade_reflex),
        ("refine", refine),
    ):
        if isinstance(count, bool) or not isinstance(count, int) or not 0 <= count <= 8:
            raise InvalidOption(f"{name} must be an integer in [0, 8], got {count!r}", field=name)
    if isinstance(substeps, bool) or not isinstance(substeps, int) or not 1 <= substeps <= 64:
        raise InvalidOption(
            f"substeps must be an integer in [1, 64], got {substeps!r}", field="substeps"
        )
    samples, sample_edges, owner = _samples(route, delta)
    distances = _tree_distances(samples, sample_edges)  # graph distances with cycles
    tree_edges = _spanning_trees(samples, sample_edges)
    cells, nominal, sides = _grid_cells(env, h)
    done: list[tuple[NDArray[np.object_], FloatArray, FloatArray, BoolArray, BoolArray]] = []

    def check() -> None:
        if deadline is not None and time.perf_counter() > deadline:
            raise PlannerExhausted(
                f"the pursuit game's grid was not built within its budget "
                f"({time.perf_counter() - start:.1f} s so far)",
                code="game_budget_exhausted",
            )

    for depth in range(max_split + 1):
        check()
        centres = _cell_centres(cells, nominal)
        sees_centre, sees_cell = _cell_visibility(
            env, samples, cells, centres, h, (nominal, sides, sample_edges), check
        )
        seen = sees_cell.any(axis=0) | (depth == max_split)
        if depth < min(grade_reflex, max_split):
            seen &= ~_near_reflex(env, nominal, sides)
        done.append(
            (cells[seen], nominal[seen], sides[seen], sees_centre[:, seen], sees_cell[:, seen])
        )
        if seen.all():
            break
        cells, nominal, sides = _split(env, cells[~seen], nominal[~seen], sides[~seen], h)
    cells = np.concatenate([d[0] for d in done])
    nominal = np.vstack([d[1] for d in done])
    sides = np.concatenate([d[2] for d in done])
    centres = _cell_centres(cells, nominal)
    sees_centre = np.hstack([d[3] for d in done])
    sees_cell = np.hstack([d[4] for d in done])
    reach = intruder_reach * h
    graded = grade_reflex > 0 or refine > 0
    own = sides if graded else np.full(len(cells), h)  # graded: reach ~ cell side
    sub_mats, sub_sees, steps, cell_step = _level_reach(
        env, cells, intruder_reach * own, levels, sees_cell, substeps
    )
    rounds = 0
    for _ in range(refine):
        check()
        split = _to_refine(sub_mats, sees_cell, sides, h / 2**max_split)
        if not split.any():
            break
        rounds += 1
        new_cells, new_nominal, new_sides = _split(
            env, cells[split], nominal[split], sides[split], h
        )
        new_centres = _cell_centres(new_cells, new_nominal)
        new_sc, new_cell = _cell_visibility(
            env, samples, new_cells, new_centres, h, (new_nominal, new_sides, sample_edges), check
        )
        cells = np.concatenate([cells[~split], new_cells])
        nominal = np.vstack([nominal[~split], new_nominal])
        sides = np.concatenate([sides[~split], new_sides])
        sees_centre = np.hstack([sees_centre[:, ~split], new_sc])
        sees_cell = np.hstack([sees_cell[:, ~split], new_cell])
        centres = _cell_centres(cells, nominal)
        own = sides
        sub_mats, sub_sees, steps, cell_step = _level_reach(
            env, cells, intruder_reach * own, levels, sees_cell, substeps
        )
    mats = [row[-1] for row in sub_mats]
    sees_levels = np.ascontiguousarray(sub_sees[:, -1])
    uniform = levels[0] == 1.0 and bool((own == h).all())
    reach_tau = mats[0] if uniform else _reach_conservative(env, cells, reach)
    n_e = _reach_estimate(reach_tau, nominal, reach)
    return GameGrid(
        env=env,
        route=route,
        resolution=h,
        intruder_speed=float(intruder_speed),
        intruder_reach=float(intruder_reach),
        tau=reach / intruder_speed,
        guard_step=delta,
        cells=cells,
        squares=nominal,
        sides=sides,
        centres=centres,
        samples=samples,
        sample_edges=sample_edges,
        sample_route_edge=owner,
        distances=distances,
        sees_centre=np.ascontiguousarray(sees_centre),
        sees_cell=np.ascontiguousarray(sees_cell),
        sees_reach=np.ascontiguousarray(sees_levels.any(axis=0)),
        reach_conservative=mats[0],
        reach_tau=reach_tau,
        reach_estimate=n_e,
        reach_levels=levels,
        level_reach=tuple(mats),
        level_sees=sees_levels,
        step_fractions=steps,
        cell_step=cell_step,
        substeps=int(substeps),
        sub_reach=tuple(tuple(row) for row in sub_mats),
        sub_sees=sub_sees,
        max_split=int(max_split),
        grade_reflex=int(grade_reflex),
        refine=int(refine),
        refine_rounds=rounds,
        seconds=time.perf_counter() - start,
        tree_edges=tree_edges,
    )


def grid_options(description: Mapping[str, Any]) -> dict[str, Any]:
    """The :func:`build_grid` arguments of a grid description (:meth:`GameGrid.describe`).

    ``speeds.game.grid`` of a stored plan document gives back the grid its speeds were
    solved on: ``build_grid(env, route, intruder_speed=v_I, **grid_options(grid))``.
    Sizes (``cells``, ``samples``) and unknown keys are dropped; ``reach_levels`` becomes
    a tuple.

    Parameters
    ----------
    description
        A mapping with some of the keys of :meth:`GameGrid.describe`.

    Returns
    -------
    dict
    """
    out = {key: description[key] for key in _OPTION_KEYS if key in description}
    if "reach_levels" in out:
        out["reach_levels"] = tuple(float(f) for f in out["reach_levels"])
    return out
