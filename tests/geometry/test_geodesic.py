"""Geodesic distances (SPEC.md section 5) against independent oracles.

Oracle: networkx shortest paths on the visibility graph of *all* polygon vertices plus the
query points, with edges tested by shapely ``covers`` on P grown by eps with round joins
(proute uses mitred joins, only reflex vertices, bitangent filtering and scipy). Chord and
pocket distances are checked against the same oracle on points sampled along the chords,
within the sampling error.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from itertools import combinations

import networkx as nx
import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from proute import Environment, OutsidePolygon
from proute.geometry.geodesic import GeodesicIndex
from tests.scenes import SCENE_NAMES, environment, scene, shared_polygons
from tests.strategies import (
    orthogonal_polygons,
    points_in,
    radial_polygons,
    sample_points,
    simple_polygons,
    with_collinear_vertices,
)

SETTINGS = settings(
    max_examples=30,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)

#: spike scene: one reflex vertex, the tip (5, 6) of a thin spike rising from the floor
SPIKE = [[0.0, 0.0], [4.9, 0.0], [5.0, 6.0], [5.1, 0.0], [12.0, 0.0], [12.0, 10.0], [0.0, 10.0]]


# --------------------------------------------------------------------------- oracle
def _oracle_graph(env: Environment, extra: np.ndarray) -> nx.Graph:
    """Visibility graph of all vertices of P plus ``extra`` points (nodes 0..n-1, n..)."""
    grown = shapely.Polygon(env.vertices).buffer(env.eps)  # round joins: not proute's code
    shapely.prepare(grown)
    nodes = np.vstack([env.vertices, np.asarray(extra, dtype=float).reshape(-1, 2)])
    i, j = np.triu_indices(len(nodes), 1)
    lines = shapely.linestrings(np.stack([nodes[i], nodes[j]], axis=1))
    visible = shapely.covers(grown, lines)
    graph = nx.Graph()
    graph.add_nodes_from(range(len(nodes)))
    for a, b in zip(i[visible], j[visible], strict=True):
        graph.add_edge(int(a), int(b), weight=float(np.hypot(*(nodes[a] - nodes[b]))))
    return graph


def oracle_distance(env: Environment, a: Sequence[float], b: Sequence[float]) -> float:
    """Shortest path from a to b in the all-vertex visibility graph."""
    graph = _oracle_graph(env, np.array([a, b]))
    return float(nx.dijkstra_path_length(graph, env.n, env.n + 1))


def chord_samples(chord: np.ndarray, count: int = 41) -> np.ndarray:
    """``count`` evenly spaced points of the chord, endpoints included."""
    t = np.linspace(0.0, 1.0, count)[:, None]
    return chord[0] + t * (chord[1] - chord[0])


def oracle_set_distance(env: Environment, first: np.ndarray, second: np.ndarray) -> float:
    """min over sampled pairs of the oracle distance between two point sets."""
    graph = _oracle_graph(env, np.vstack([first, second]))
    sources = range(env.n, env.n + len(first))
    lengths = nx.multi_source_dijkstra_path_length(graph, set(sources))
    targets = range(env.n + len(first), env.n + len(first) + len(second))
    return float(min(lengths.get(t, math.inf) for t in targets))


def spacing(chord: np.ndarray, count: int = 41) -> float:
    """Distance between consecutive samples of :func:`chord_samples`."""
    return float(np.hypot(*(chord[1] - chord[0]))) / (count - 1)


def random_points(vertices: Sequence[Sequence[float]], count: int, seed: int) -> np.ndarray:
    return sample_points(vertices, count, np.random.default_rng(seed))


# ---------------------------------------------------------------- hand-checked values
def test_l_shape_around_the_corner() -> None:
    env = environment("l_shape")  # reflex (2, 2)
    a, b = (3.5, 1.0), (1.0, 3.5)
    expected = 2.0 * math.hypot(1.5, 1.0)  # |a - v| + |v - b|
    assert env.geodesic_distance(a, b) == pytest.approx(expected, rel=1e-12)


def test_l_shape_grazing_the_corner_is_straight() -> None:
    env = environment("l_shape")
    a, b = (3.0, 1.0), (1.0, 3.0)  # the segment passes exactly through the reflex vertex
    assert env.geodesic_distance(a, b) == pytest.approx(math.sqrt(8.0), rel=1e-12)


def test_comb_neighbouring_teeth() -> None:
    env = environment("comb")
    a, b = (0.5, 4.5), (3.5, 4.5)
    # a -> (1, 2) -> (3, 2) -> b
    expected = 2.0 * math.sqrt(6.5) + 2.0
    assert env.geodesic_distance(a, b) == pytest.approx(expected, rel=1e-12)


def test_comb_outer_teeth_run_along_the_collinear_wall() -> None:
    env = environment("comb")
    a, b = (0.5, 4.5), (9.5, 4.5)
    # a -> (1, 2) -> (9, 2) -> b, the middle leg along y = 2 past four reflex vertices
    expected = 2.0 * math.sqrt(6.5) + 8.0
    assert env.geodesic_distance(a, b) == pytest.approx(expected, rel=1e-12)


def test_convex_distances_are_euclidean() -> None:
    env = environment("square")
    assert env.geodesic.table.shape == (0, 0)
    for a, b in combinations(random_points(scene("square"), 6, seed=1), 2):
        assert env.geodesic_distance(a, b) == pytest.approx(float(np.hypot(*(a - b))))


def test_nearest_visible_chord_point_is_not_the_answer() -> None:
    # x sees the chord x = 10 only above y = 7 (its view is cut by the spike tip u); the
    # path x -> u -> (10, 6) is shorter than the straight leg to (10, 7).
    env = Environment(SPIKE)
    chord = np.array([[10.0, 0.0], [10.0, 10.0]])
    x = (0.0, 5.0)
    expected = math.sqrt(26.0) + 5.0
    assert expected < math.hypot(10.0, 2.0)
    assert env.geodesic.point_to_chord(x, chord) == pytest.approx(expected, rel=1e-12)
    sampled = oracle_set_distance(env, np.array([x]), chord_samples(chord, 101))
    assert expected <= sampled + 1e-9 <= expected + spacing(chord, 101) / 2 + 1e-9


def test_chord_through_the_chord_distance_is_zero() -> None:
    env = environment("l_shape")
    chord = np.array([[2.0, 2.0], [2.0, 0.0]])
    assert env.geodesic.point_to_chord((2.0, 1.0), chord) == 0.0
    assert env.geodesic.chord_to_chord(chord, [[0.0, 1.0], [4.0, 1.0]]) == 0.0


def test_parallel_chords_in_a_corridor() -> None:
    # two vertical chords of the corridor between the rooms: the closest pairs form a
    # whole family of horizontal segments, all visible
    env = environment("rooms_corridor")
    c1 = np.array([[5.0, 1.5], [5.0, 2.5]])
    c2 = np.array([[7.0, 1.5], [7.0, 2.5]])
    assert env.geodesic.chord_to_chord(c1, c2) == pytest.approx(2.0)


def test_outside_point_raises() -> None:
    env = environment("l_shape")
    with pytest.raises(OutsidePolygon):
        env.geodesic_distance((3.0, 3.0), (0.5, 0.5))


def test_index_is_cached_on_the_environment() -> None:
    env = Environment(scene("comb"))
    assert env.geodesic is env.geodesic
    assert isinstance(env.geodesic, GeodesicIndex)
    assert len(env.geodesic.reflex) == len(env.reflex_vertices)


# --------------------------------------------------------- scenes against the oracle
@pytest.mark.parametrize("name", SCENE_NAMES)
def test_point_distance_matches_oracle_on_scenes(name: str) -> None:
    env = environment(name)
    pts = random_points(scene(name), 12, seed=7)
    for a, b in zip(pts[:6], pts[6:], strict=True):
        expected = oracle_distance(env, a, b)
        assert env.geodesic_distance(a, b) == pytest.approx(expected, rel=1e-9, abs=env.eps)


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_distances_from_vertices_match_oracle(name: str) -> None:
    env = environment(name)
    for i, j in combinations(range(env.n), 2):
        a, b = env.vertices[i], env.vertices[j]
        expected = oracle_distance(env, a, b)
        assert env.geodesic_distance(a, b) == pytest.approx(expected, rel=1e-9, abs=env.eps)


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_chord_distances_match_sampling_on_scenes(name: str) -> None:
    env = environment(name)
    geo = env.geodesic
    chords = [c.segment for c in env.cuts]
    pts = random_points(scene(name), 2, seed=11)
    for chord in chords:
        samples = chord_samples(chord)
        for x in pts:
            got = geo.point_to_chord(x, chord)
            sampled = oracle_set_distance(env, np.array([x]), samples)
            assert got <= sampled + 1e-9
            assert sampled <= got + spacing(chord) / 2 + 1e-9
    pairs = list(combinations(chords, 2))
    for c1, c2 in pairs[:: max(1, len(pairs) // 12)]:  # about 12 pairs keep the test quick
        got = geo.chord_to_chord(c1, c2)
        sampled = oracle_set_distance(env, chord_samples(c1), chord_samples(c2))
        assert got <= sampled + 1e-9
        assert sampled <= got + (spacing(c1) + spacing(c2)) / 2 + 1e-9


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_pocket_distances_on_scenes(name: str) -> None:
    env = environment(name)
    geo = env.geodesic
    pockets = [c.pocket for c in env.cuts]
    for p1, p2 in combinations(pockets, 2):
        region1 = shapely.Polygon(p1.ring).buffer(0)
        region2 = shapely.Polygon(p2.ring).buffer(0)
        meet = shapely.distance(region1, region2) <= 1e-9 * env.diam
        assert geo.pockets_intersect(p1, p2) == meet
        got = geo.pocket_distance(p1, p2)
        if meet:
            assert got == 0.0
        else:
            assert got == pytest.approx(geo.chord_to_chord(p1.chord, p2.chord))
            assert got > 0.0


def test_reflex_to_chord_is_the_distance_from_the_vertex() -> None:
    env = environment("spiral")
    geo = env.geodesic
    for cut in env.cuts:
        for k in env.reflex_vertices:
            expected = geo.point_to_chord(env.vertices[k], cut.segment)
            assert geo.reflex_to_chord(k, cut.segment) == expected
            sampled = oracle_set_distance(env, env.vertices[k][None, :], chord_samples(cut.segment))
            assert expected <= sampled + 1e-9 <= expected + spacing(cut.segment) / 2 + 1e-9


def test_point_to_pocket_and_regions() -> None:
    env = environment("comb")
    geo = env.geodesic
    pockets = [c.pocket for c in env.essential_cuts]
    assert len(pockets) >= 2
    inside = pockets[0].ring.mean(axis=0)
    assert geo.point_in_pocket(inside, pockets[0])
    assert geo.point_to_pocket(inside, pockets[0]) == 0.0
    x = np.array([5.0, 0.5])
    for pocket in pockets:
        if not geo.point_in_pocket(x, pocket):
            assert geo.point_to_pocket(x, pocket) == geo.point_to_chord(x, pocket.chord)
    assert geo.region_distance([], pockets) == math.inf
    assert geo.region_distance(pockets[:1], []) == math.inf
    assert geo.point_to_region(x, []) == math.inf
    pair = geo.region_distance(pockets[:1], pockets[1:])
    assert pair == min(geo.pocket_distance(pockets[0], p) for p in pockets[1:])
    assert geo.point_to_region(x, pockets) == min(geo.point_to_pocket(x, p) for p in pockets)


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_graph_edges_agree_with_the_environment_predicate(name: str) -> None:
    env = environment(name)
    geo = env.geodesic
    rows, cols = geo.graph.nonzero()
    for i, j in zip(rows, cols, strict=True):
        assert env.segment_in_polygon(geo.points[i], geo.points[j])
    for i, j in combinations(range(len(geo.reflex)), 2):
        assert geo.sees(geo.points[i], geo.points[j]) == env.segment_in_polygon(
            geo.points[i], geo.points[j]
        )


# ---------------------------------------------------- generated polygons (hypothesis)
@st.composite
def polygon_and_points(
    draw: st.DrawFn, polygons: st.SearchStrategy[list[list[float]]], count: int = 3
) -> tuple[list[list[float]], list[list[float]]]:
    vertices = draw(polygons)
    points = [draw(points_in(vertices)) for _ in range(count)]
    return vertices, points


@SETTINGS
@given(polygon_and_points(simple_polygons()))
def test_point_distance_matches_oracle(case: tuple[list[list[float]], list[list[float]]]) -> None:
    vertices, points = case
    env = Environment(vertices)
    a, b, _ = points
    expected = oracle_distance(env, a, b)
    assert env.geodesic_distance(a, b) == pytest.approx(expected, rel=1e-9, abs=env.eps)


@SETTINGS
@given(polygon_and_points(simple_polygons()))
def test_metric_properties(case: tuple[list[list[float]], list[list[float]]]) -> None:
    vertices, points = case
    env = Environment(vertices)
    a, b, c = (np.asarray(p) for p in points)
    tol = 1e-9 * env.diam
    d_ab = env.geodesic_distance(a, b)
    assert d_ab == pytest.approx(env.geodesic_distance(b, a), rel=1e-12, abs=tol)
    assert env.geodesic_distance(a, c) <= d_ab + env.geodesic_distance(b, c) + tol
    euclid = float(np.hypot(*(a - b)))
    assert d_ab >= euclid - tol
    if env.segment_in_polygon(a, b):
        assert d_ab == pytest.approx(euclid, rel=1e-12, abs=tol)
    else:
        assert d_ab > euclid


@SETTINGS
@given(
    polygon_and_points(
        st.one_of(
            radial_polygons(),
            orthogonal_polygons(),
            with_collinear_vertices(orthogonal_polygons()),
        ),
        count=1,
    ),
    st.data(),
)
@pytest.mark.slow
def test_chord_distances_match_sampling(
    case: tuple[list[list[float]], list[list[float]]], data: st.DataObject
) -> None:
    vertices, points = case
    env = Environment(vertices)
    if not env.cuts:
        return
    geo = env.geodesic
    k1 = data.draw(st.integers(0, len(env.cuts) - 1))
    k2 = data.draw(st.integers(0, len(env.cuts) - 1))
    c1, c2 = env.cuts[k1].segment, env.cuts[k2].segment
    x = np.asarray(points[0])
    tol = 1e-9 * env.diam
    got = geo.point_to_chord(x, c1)
    sampled = oracle_set_distance(env, x[None, :], chord_samples(c1))
    assert got <= sampled + tol
    assert sampled <= got + spacing(c1) / 2 + tol
    got = geo.chord_to_chord(c1, c2)
    sampled = oracle_set_distance(env, chord_samples(c1), chord_samples(c2))
    assert got <= sampled + tol
    assert sampled <= got + (spacing(c1) + spacing(c2)) / 2 + tol
    p1, p2 = env.cuts[k1].pocket, env.cuts[k2].pocket
    region1 = shapely.Polygon(p1.ring).buffer(0)
    region2 = shapely.Polygon(p2.ring).buffer(0)
    assert geo.pockets_intersect(p1, p2) == (shapely.distance(region1, region2) <= tol)


def big_comb(teeth: int) -> list[list[float]]:
    """A comb with ``teeth`` teeth of width 1 and gaps of width 1 on a base of height 2."""
    top = []
    for k in reversed(range(teeth)):
        x = 2.0 * k
        top += [[x + 1.0, 2.0], [x + 1.0, 6.0], [x, 6.0], [x, 2.0]]
    right = 2.0 * teeth - 1.0
    # drop the first and last base corners so the outer teeth walls run down to y = 0
    return [[0.0, 0.0], [right, 0.0], *top[1:-1]]


@pytest.mark.slow
def test_many_reflex_vertices_take_the_lazy_path() -> None:
    env = Environment(big_comb(30))
    geo = env.geodesic
    assert len(geo.reflex) > 48  # more than _EAGER_LEGS: legs are tested lazily
    pts = random_points(env.vertices.tolist(), 16, seed=5)
    for a, b in zip(pts[:8], pts[8:], strict=True):
        expected = oracle_distance(env, a, b)
        assert geo.point_distance(a, b) == pytest.approx(expected, rel=1e-9, abs=env.eps)
        # once the legs are cached, the eager path must agree
        geo.point_legs(a)
        geo.point_legs(b)
        assert geo.point_distance(b, a) == pytest.approx(expected, rel=1e-9, abs=env.eps)


def test_cached_legs_do_not_change_small_results() -> None:
    env = Environment(scene("spiral"))
    geo = env.geodesic
    pts = random_points(scene("spiral"), 8, seed=9)
    fresh = [geo.point_distance(a, b) for a, b in zip(pts[:4], pts[4:], strict=True)]
    for x in pts:
        geo.point_legs(x)
    cached = [geo.point_distance(a, b) for a, b in zip(pts[:4], pts[4:], strict=True)]
    assert cached == fresh


# ------------------------------------------------------------------ shared polygons
def _shared_cases() -> list[tuple[str, list[list[float]]]]:
    wanted = ("agplib_simplerand", "agplib_orthorand", "officelike_scot", "cgshop2025")
    cases = [(name, v) for name, v in shared_polygons(max_n=60, sets=wanted) if len(v) >= 30]
    return cases[:6]


@pytest.mark.parametrize("case", _shared_cases() or [None], ids=lambda c: c[0] if c else "none")
def test_shared_polygons_match_oracle(case: tuple[str, list[list[float]]] | None) -> None:
    if case is None:
        pytest.skip("../shared/polygons is absent")
    _, vertices = case
    env = Environment(vertices)
    pts = random_points(env.vertices.tolist(), 16, seed=3)
    for a, b in zip(pts[:8], pts[8:], strict=True):
        expected = oracle_distance(env, a, b)
        assert env.geodesic_distance(a, b) == pytest.approx(expected, rel=1e-9, abs=env.eps)
