"""Reflex vertices, cuts, pockets and essential cuts (SPEC.md section 1).

Hand-checked scenes, then properties over generated polygons against brute force with
shapely, independent of the code under test: shapely's ``covers`` is the line-of-sight
oracle, pocket inclusion is decided by polygon areas (not by the arc intervals).
"""

from __future__ import annotations

import itertools

import networkx as nx
import numpy as np
import pytest
import shapely
from hypothesis import given, settings

from proute import Environment
from proute.geometry.environment import Cut
from tests.scenes import SCENE_NAMES, SCENES, environment, shared_polygons
from tests.strategies import (
    near_degenerate_polygons,
    orthogonal_polygons,
    radial_polygons,
    sample_points,
    simple_polygons,
    with_collinear_vertices,
)

# ------------------------------------------------------------------------ helpers


def _cross(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def _key(cut: Cut) -> tuple[int, str]:
    return (cut.vertex, cut.kind)


def _essential_keys(env: Environment) -> set[tuple[int, str]]:
    return {_key(c) for c in env.essential_cuts}


def _cut(env: Environment, vertex: int, kind: str) -> Cut:
    (cut,) = [c for c in env.cuts if _key(c) == (vertex, kind)]
    return cut


def _extended_edge(env: Environment, cut: Cut) -> np.ndarray:
    """The edge at v on the pocket's side: (v_{k-1}, v_k) forward, (v_k, v_{k+1}) backward."""
    k = cut.vertex
    if cut.kind == "forward":
        return np.vstack([env.vertices[k - 1], env.vertices[k]])
    return np.vstack([env.vertices[k], env.vertices[(k + 1) % env.n]])


def _pocket_shape(cut: Cut) -> shapely.Geometry:
    """The pocket as a valid shapely geometry (pinched rings made valid)."""
    poly = shapely.Polygon(cut.pocket.ring)
    return poly if poly.is_valid else shapely.make_valid(poly)


def _contained(a: shapely.Geometry, b: shapely.Geometry, area_p: float) -> bool:
    """Area-based inclusion a ⊆ b, tolerant to rounding slivers."""
    return shapely.difference(a, b).area <= 1e-10 * a.area + 1e-14 * area_p


def _area_minimal_keys(env: Environment) -> set[tuple[int, str]]:
    """Essential cuts by brute force: inclusion-minimal pockets by shapely areas.

    Identical pockets keep the lowest (vertex, kind) index, i.e. the first in
    ``env.cuts`` (which lists vertices in order, forward before backward).
    """
    shapes = [_pocket_shape(c) for c in env.cuts]
    area_p = env.shape.area
    inside = [[_contained(a, b, area_p) for b in shapes] for a in shapes]  # a ⊆ b
    out = set()
    for i, cut in enumerate(env.cuts):
        dominated = False
        for j in range(len(shapes)):
            if j == i or not inside[j][i]:
                continue
            if not inside[i][j] or j < i:  # strictly smaller, or an equal lower twin
                dominated = True
                break
        if not dominated:
            out.add(_key(cut))
    return out


def _sees_any(shape: shapely.Polygon, points: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """``out[i]``: point i sees at least one target (oracle: ``P.covers(segment)``)."""
    lines = shapely.linestrings(
        np.stack(
            [
                np.repeat(points, len(targets), axis=0),
                np.tile(targets, (len(points), 1)),
            ],
            axis=1,
        )
    )
    seen = shapely.covers(shape, lines).reshape(len(points), len(targets))
    return seen.any(axis=1)


def check_cut_properties(vertices: list[list[float]], *, samples: int = 120, seed: int = 0) -> None:
    """Properties (a)-(d) of the brief for every cut of ``vertices`` (see module doc)."""
    env = Environment(vertices)
    shape = shapely.Polygon(env.vertices)
    shapely.prepare(shape)
    diam = env.diam
    tol = 1e-8 * diam
    grown = shape.buffer(tol)
    shapely.prepare(grown)
    boundary = shape.exterior
    rng = np.random.default_rng(seed)
    pts = sample_points(env.vertices.tolist(), samples, rng)

    # reflex vertices, by brute force: the interior angle exceeds pi
    prev = np.roll(env.vertices, 1, axis=0)
    nxt = np.roll(env.vertices, -1, axis=0)
    a, b = env.vertices - prev, nxt - env.vertices
    turn = (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]) / (np.hypot(*a.T) * np.hypot(*b.T))
    reflex = set(env.reflex_vertices)
    assert set(np.nonzero(turn < -1e-7)[0].tolist()) <= reflex  # clearly reflex
    assert not reflex & set(np.nonzero(turn > -1e-11)[0].tolist())  # convex or angle pi
    assert [(c.vertex, c.kind) for c in env.cuts] == [
        (k, kind) for k in env.reflex_vertices for kind in ("forward", "backward")
    ]

    for cut in env.cuts:
        v, h = cut.segment
        assert np.array_equal(v, env.vertices[cut.vertex])
        edge = _extended_edge(env, cut)
        # (a) the cut extends the edge, lies in P, ends on the boundary where it leaves P
        direction = (v - edge[0]) if cut.kind == "forward" else (v - edge[1])
        unit = direction / np.hypot(*direction)
        along = h - v
        assert float(along @ unit) > 0.0
        assert abs(float(along[0] * unit[1] - along[1] * unit[0])) <= tol
        assert grown.covers(shapely.LineString([v, h])), (cut, vertices)
        assert boundary.distance(shapely.Point(h)) <= tol
        beyond = h + 1e-6 * diam * unit
        if shape.covers(shapely.Point(beyond)):
            # not an exit: then the boundary meets the ray at h from the pocket's side
            # (predicates.ray_exit), i.e. h is a vertex with a neighbour on that side
            side = 1 if cut.kind == "forward" else -1
            at = np.nonzero(np.hypot(*(env.vertices - h).T) <= tol)[0]
            assert at.size == 1, ("cut stops inside P away from a vertex", cut)
            k = int(at[0])
            nbs = env.vertices[[k - 1, (k + 1) % env.n]] - v
            sides = unit[0] * nbs[:, 1] - unit[1] * nbs[:, 0]
            assert (sides * side > tol).any(), ("cut stops before leaving P", cut)

        # (b) the pocket is a polygon of positive area in P, holding the extended edge
        ring = shapely.Polygon(cut.pocket.ring)
        if not ring.is_valid:
            # the cut grazed a vertex or ran along a wall of the pocket's own chain (it
            # runs on to where it leaves P, predicates.ray_exit): the ring is weakly
            # simple, pinched or folded onto itself on the chord only. Such a pocket
            # has several parts joined along the chord (left open, see the report).
            reason = shapely.is_valid_reason(ring)
            assert reason.split("[")[0] in ("Ring Self-intersection", "Self-intersection"), (
                reason,
                cut,
            )
            pinch = [float(x) for x in reason.split("[")[1].rstrip("]").split()]
            assert shapely.LineString(cut.segment).distance(shapely.Point(pinch)) <= tol
            assert shapely.make_valid(ring).area == pytest.approx(ring.area, rel=1e-9)
        assert ring.area > 0.0
        assert shapely.LinearRing(cut.pocket.ring).is_ccw
        assert shapely.difference(ring, shape).area <= 1e-9 * shape.area
        assert np.all(shapely.distance(shapely.points(cut.pocket.ring), boundary) <= tol)
        mid = edge.mean(axis=0)
        assert ring.exterior.distance(shapely.Point(mid)) <= tol
        # the ring closes along the chord's line, from its last point to its first
        closing = shapely.LineString([cut.pocket.ring[-1], cut.pocket.ring[0]])
        assert shapely.LineString(cut.segment).buffer(tol).intersects(closing)
        assert abs(_cross(cut.pocket.ring[0] - v, unit)) <= tol
        assert abs(_cross(cut.pocket.ring[-1] - v, unit)) <= tol

        # (c) every sampled point that sees the extended edge's interior is in the pocket
        e = edge[1] - edge[0]
        inward = np.array([-e[1], e[0]]) / np.hypot(*e)  # CCW: P is on the left
        t = np.array([0.1, 0.3, 0.5, 0.7, 0.9])
        # targets just inside P, by a fraction of the edge's length so that a point
        # beyond the chord's line cannot see them at a grazing angle
        e_len = float(np.hypot(*e))
        targets = edge[0] + t[:, None] * e + 1e-9 * e_len * inward
        seeing = pts[_sees_any(shape, pts, targets)]
        if len(seeing):
            # the cut's direction is only known up to the rounding of a short edge
            # (ulp of the coordinates over the edge's length): widen by that conditioning
            coords = float(np.abs(env.vertices).max())
            slack = 1e-7 * diam + 10.0 * diam * np.finfo(float).eps * coords / e_len
            dist = shapely.distance(ring, shapely.points(seeing))
            assert np.all(dist <= slack), (cut, seeing[dist > slack][:3], dist.max() / diam)

    # (d) essential cuts are exactly the inclusion-minimal pockets (shapely areas)
    assert _essential_keys(env) == _area_minimal_keys(env), vertices
    assert [c.index for c in env.essential_cuts] == sorted(c.index for c in env.essential_cuts)


# ---------------------------------------------------------------- hand-checked scenes


@pytest.mark.parametrize("name", ["square", "triangle"])
def test_convex_has_no_cuts(name: str) -> None:
    env = environment(name)
    assert env.reflex_vertices == ()
    assert env.cuts == ()
    assert env.essential_cuts == ()


@pytest.mark.parametrize("name", ["l_shape", "l_shape_cw_closed"])
def test_l_shape(name: str) -> None:
    env = environment(name)
    (k,) = env.reflex_vertices
    assert env.vertices[k].tolist() == [2.0, 2.0]
    assert len(env.cuts) == 2
    # the two edges at (2, 2) come from (4, 2) and go to (2, 4) in CCW order
    forward, backward = _cut(env, k, "forward"), _cut(env, k, "backward")
    np.testing.assert_allclose(forward.segment, [[2.0, 2.0], [0.0, 2.0]], atol=1e-12)
    np.testing.assert_allclose(backward.segment, [[2.0, 2.0], [2.0, 0.0]], atol=1e-12)
    assert forward.length == pytest.approx(2.0)
    # pockets: the bottom strip [0,4]x[0,2] (holds (4,2)) and the left strip [0,2]x[0,4]
    assert _pocket_shape(forward).equals(shapely.box(0, 0, 4, 2))
    assert _pocket_shape(backward).equals(shapely.box(0, 0, 2, 4))
    assert _essential_keys(env) == {(k, "forward"), (k, "backward")}


def test_comb_only_outer_teeth_are_essential() -> None:
    env = environment("comb")
    assert env.reflex_vertices == (4, 5, 8, 9, 12, 13)
    assert len(env.cuts) == 12
    # the pockets of the outer teeth: the strips x >= 9 and x <= 1
    assert _essential_keys(env) == {(4, "forward"), (13, "backward")}
    np.testing.assert_allclose(_cut(env, 4, "forward").segment, [[9, 2], [9, 0]], atol=1e-12)
    np.testing.assert_allclose(_cut(env, 13, "backward").segment, [[1, 2], [1, 0]], atol=1e-12)
    assert _pocket_shape(_cut(env, 4, "forward")).equals(shapely.box(9, 0, 10, 5))
    assert _pocket_shape(_cut(env, 13, "backward")).equals(shapely.box(0, 0, 1, 5))
    # middle teeth: their pockets contain an outer tooth's
    assert _pocket_shape(_cut(env, 8, "forward")).area == pytest.approx(4 * 2 + 2 * 3)


def test_comb_cut_runs_through_grazed_vertices_and_along_walls() -> None:
    # C+(7, 2) extends edge (9,2)-(7,2) leftwards along y = 2: it grazes (6,2), runs
    # along the walls (6,2)-(4,2) and (3,2)-(1,2), and stops at (0, 2) where it leaves P
    env = environment("comb")
    cut = _cut(env, 5, "forward")
    np.testing.assert_allclose(cut.segment, [[7, 2], [0, 2]], atol=1e-12)
    expected = shapely.union(shapely.box(0, 0, 10, 2), shapely.box(9, 2, 10, 5))
    assert shapely.symmetric_difference(_pocket_shape(cut), expected).area < 1e-12


def test_spiral() -> None:
    env = environment("spiral")
    assert env.reflex_vertices == (9, 10, 11, 12, 13, 14)
    # the mouth's corridor and the innermost dead end
    assert _essential_keys(env) == {(9, "forward"), (14, "backward")}
    np.testing.assert_allclose(_cut(env, 9, "forward").segment, [[4, 4], [5, 4]], atol=1e-12)
    np.testing.assert_allclose(_cut(env, 14, "backward").segment, [[6, 1], [7, 1]], atol=1e-12)
    assert _pocket_shape(_cut(env, 14, "backward")).equals(shapely.box(0, 0, 7, 1))
    dead_end = shapely.Polygon([[2.5, 4], [5, 4], [5, 5], [2.5, 5]])
    assert _pocket_shape(_cut(env, 9, "forward")).equals(dead_end)


def test_rooms_cut_along_collinear_wall_runs_to_where_it_leaves() -> None:
    # C+(4, 1.5) goes up x = 4 through the corridor mouth, passes (4, 2.5) and runs along
    # the room's wall (4,2.5)-(4,4): it stops at (4, 4), where it leaves P (ray_exit)
    env = environment("rooms_corridor")
    assert env.reflex_vertices == (3, 5, 11, 13)
    np.testing.assert_allclose(_cut(env, 3, "forward").segment, [[4, 1.5], [4, 4]], atol=1e-12)
    np.testing.assert_allclose(_cut(env, 13, "backward").segment, [[4, 2.5], [4, 0]], atol=1e-12)
    np.testing.assert_allclose(_cut(env, 5, "backward").segment, [[8, 1.5], [8, 4]], atol=1e-12)
    np.testing.assert_allclose(_cut(env, 11, "forward").segment, [[8, 2.5], [8, 0]], atol=1e-12)
    np.testing.assert_allclose(_cut(env, 3, "backward").segment, [[4, 1.5], [0, 1.5]], atol=1e-12)


def test_identical_pockets_keep_lowest_vertex_kind() -> None:
    # both C+(v3) and C-(v13) cut off the left room (and C-(v5), C+(v11) the right one):
    # identical regions, whose chains differ only by walls on the cut's line
    env = environment("rooms_corridor")
    left_room, right_room = shapely.box(0, 0, 4, 4), shapely.box(8, 0, 12, 4)
    for k, kind in ((3, "forward"), (13, "backward")):
        assert shapely.symmetric_difference(_pocket_shape(_cut(env, k, kind)), left_room).area == 0
    for k, kind in ((5, "backward"), (11, "forward")):
        assert shapely.symmetric_difference(_pocket_shape(_cut(env, k, kind)), right_room).area == 0
    assert _essential_keys(env) == {(3, "forward"), (5, "backward")}


def test_two_rooms_and_corridor_floor_plan() -> None:
    env = environment("two_rooms_corridor")
    # corridor (twins C+(v3), C-(v18)), room B (C-(v4), C+(v9)), room A (C-(v12), C+(v17))
    assert _essential_keys(env) == {(3, "forward"), (4, "backward"), (12, "backward")}
    shapes = {k: _pocket_shape(_cut(env, *k)) for k in _essential_keys(env)}
    assert shapes[(3, "forward")].equals(shapely.box(0, 0, 12, 2))
    assert shapes[(4, "backward")].equals(shapely.box(7, 3, 12, 8))
    assert shapes[(12, "backward")].equals(shapely.box(0, 3, 5, 8))


def test_step_nested_pockets_through_grazed_vertex() -> None:
    # C-(4,2) runs left to the reflex vertex (2,2), where the boundary meets the ray from
    # the pocket's side (the wall up to (2,4)), so the cut stops there (predicates.ray_exit);
    # its pocket is the top rectangle, contained in C+(2,2)'s pocket x >= 2
    env = environment("step")
    np.testing.assert_allclose(_cut(env, 2, "backward").segment, [[4, 2], [2, 2]], atol=1e-12)
    np.testing.assert_allclose(_cut(env, 6, "backward").segment, [[2, 2], [4, 2]], atol=1e-12)
    assert _pocket_shape(_cut(env, 2, "backward")).equals(shapely.box(2, 2, 6, 4))
    assert _pocket_shape(_cut(env, 6, "backward")).equals(shapely.box(0, 0, 4, 2))
    assert _essential_keys(env) == {(2, "backward"), (6, "backward")}


def test_u_shape() -> None:
    env = environment("u_shape")
    assert _essential_keys(env) == {(4, "forward"), (5, "backward")}
    assert _pocket_shape(_cut(env, 4, "forward")).equals(shapely.box(4, 0, 6, 6))
    assert _pocket_shape(_cut(env, 5, "backward")).equals(shapely.box(0, 0, 2, 6))


def test_cuts_are_cached() -> None:
    env = Environment(SCENES["comb"])
    assert env.cuts is env.cuts
    assert env.essential_cuts is env.essential_cuts


# ------------------------------------------------------- properties (brute force)


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_scene_cut_properties(name: str) -> None:
    check_cut_properties(SCENES[name], samples=200)


SHARED = list(shared_polygons(max_n=40))


@pytest.mark.parametrize("name,vertices", SHARED or [("absent", [])], ids=lambda x: str(x)[:40])
def test_shared_polygon_cut_properties(name: str, vertices: list[list[float]]) -> None:
    if not SHARED:
        pytest.skip("../shared/polygons is absent")
    check_cut_properties(vertices, samples=60)


@settings(max_examples=40, deadline=None)
@given(radial_polygons())
def test_radial_cut_properties(vertices: list[list[float]]) -> None:
    check_cut_properties(vertices)


@settings(max_examples=40, deadline=None)
@given(orthogonal_polygons())
def test_orthogonal_cut_properties(vertices: list[list[float]]) -> None:
    check_cut_properties(vertices)


@settings(max_examples=30, deadline=None)
@given(with_collinear_vertices(orthogonal_polygons()))
def test_collinear_orthogonal_cut_properties(vertices: list[list[float]]) -> None:
    check_cut_properties(vertices)


@settings(max_examples=30, deadline=None)
@given(near_degenerate_polygons())
def test_near_degenerate_cut_properties(vertices: list[list[float]]) -> None:
    check_cut_properties(vertices)


@settings(max_examples=25, deadline=None)
@given(simple_polygons())
def test_collinear_vertices_do_not_change_cuts(vertices: list[list[float]]) -> None:
    """Vertices inserted on edges change no pocket region and no essential pocket."""
    env = Environment(vertices)
    refined = Environment(_insert_midpoints(env.vertices.tolist()))
    assert len(refined.reflex_vertices) == len(env.reflex_vertices)
    area_p = env.shape.area

    def regions(e: Environment) -> list[shapely.Geometry]:
        return [_pocket_shape(c) for c in e.essential_cuts]

    ours, theirs = regions(env), regions(refined)
    assert len(ours) == len(theirs)
    for a in ours:
        assert any(_contained(a, b, area_p) and _contained(b, a, area_p) for b in theirs)


def _insert_midpoints(vertices: list[list[float]]) -> list[list[float]]:
    out: list[list[float]] = []
    for p, q in zip(vertices, vertices[1:] + vertices[:1], strict=True):
        out.extend([p, [(p[0] + q[0]) / 2, (p[1] + q[1]) / 2]])
    return out


# ------------------------------------------------- Chin-Ntafos coverage (small scenes)


def _route_touching(env: Environment, targets: list[np.ndarray]) -> list[np.ndarray]:
    """Shortest paths in P from the first target to every other (visibility graph)."""
    shape = env.shape
    nodes = [*map(np.asarray, env.vertices.tolist()), *targets]
    graph = nx.Graph()
    for i, j in itertools.combinations(range(len(nodes)), 2):
        if shape.covers(shapely.LineString([nodes[i], nodes[j]])):
            graph.add_edge(i, j, weight=float(np.hypot(*(nodes[i] - nodes[j]))))
    first = env.n
    polylines = []
    for t in range(env.n + 1, len(nodes)):
        path = nx.shortest_path(graph, first, t, weight="weight")
        polylines.append(np.array([nodes[i] for i in path]))
    return polylines or [np.array([targets[0], targets[0]])]


@pytest.mark.parametrize(
    "name", ["l_shape", "comb", "spiral", "rooms_corridor", "step", "u_shape", "two_rooms_corridor"]
)
def test_route_touching_every_essential_cut_sees_all(name: str) -> None:
    """Chin-Ntafos: a connected route meeting every essential cut sees all of P (sampled)."""
    env = environment(name)
    targets = [c.segment.mean(axis=0) for c in env.essential_cuts]
    route = []
    for line in _route_touching(env, targets):
        for a, b in itertools.pairwise(line):
            steps = max(2, int(np.hypot(*(b - a)) / (env.diam / 300)))
            route.append(a + np.linspace(0, 1, steps)[:, None] * (b - a))
    route_pts = np.vstack(route)
    pts = sample_points(env.vertices.tolist(), 150, np.random.default_rng(1))
    assert _sees_any(env.shape, pts, route_pts).all()
