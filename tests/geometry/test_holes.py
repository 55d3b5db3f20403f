"""Polygons with holes (issue 19): validation, predicates, visibility, geodesics.

Oracles are independent of the code under test: shapely (GEOS) for containment of points
and segments, brute-force sampling for visibility polygons (a sample point is in Vis(z)
iff the segment from z to it lies in P) and their areas (Monte Carlo), and Dijkstra over
the visibility graph of *every* vertex for geodesic distances. Polygons: every shared
polygon with holes (``../shared/polygons/with_holes`` and ``buildings/openplan-*``, found
as :mod:`tests.scenes` finds the shared polygons; skipped when absent), seeded random
ones (:func:`tests.strategies.random_holed_polygon`) and hypothesis-drawn ones.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from proute import Environment
from proute.errors import InvalidPolygon, OutsidePolygon
from proute.geometry.holes import HoledEnvironment, normalize_rings
from proute.geometry.polygon import signed_area
from proute.geometry.visibility import visibility_polygon
from tests.scenes import SCENE_NAMES, SHARED_POLYGONS, scene, shared_polygons
from tests.strategies import holed_polygons, random_holed_polygon, sample_points

HOLED_FILES = sorted(SHARED_POLYGONS.glob("with_holes/*/*.json")) + sorted(
    SHARED_POLYGONS.glob("buildings/openplan-*.json")
)
CGAL_FILES = sorted(SHARED_POLYGONS.glob("cgal_visibility2_tests/*.json"))
_NO_SHARED = pytest.param(None, marks=pytest.mark.skip(reason=f"no {SHARED_POLYGONS}"))

#: Seeds of the generated polygons (radial and orthogonal ones for each).
SEEDS = range(8)


def _load(path: Path) -> dict[str, Any]:
    data: dict[str, Any] = json.loads(path.read_text())
    return data


def _shared_params() -> list[Any]:
    return [pytest.param(p, id=p.stem) for p in HOLED_FILES] or [_NO_SHARED]


def _generated(seed: int, orthogonal: bool) -> HoledEnvironment:
    return HoledEnvironment(
        random_holed_polygon(np.random.default_rng(seed), orthogonal=orthogonal)
    )


def _generated_params() -> list[Any]:
    return [
        pytest.param(seed, ortho, id=f"{'ortho' if ortho else 'radial'}-{seed}")
        for seed in SEEDS
        for ortho in (False, True)
    ]


def sample_in(env: HoledEnvironment, count: int, rng: np.random.Generator) -> np.ndarray:
    """``count`` points uniform in P (GEOS's triangulation of P with its holes)."""
    return sample_points(env.shape, count, rng)


def query_points(env: HoledEnvironment, rng: np.random.Generator, k: int = 4) -> np.ndarray:
    """Interior samples, a few vertices of every ring, and points on hole edges."""
    inner = sample_in(env, k, rng)
    verts = env.vertices[rng.choice(env.n, size=min(k, env.n), replace=False)]
    edge = rng.integers(env.rings[-1][0], env.n, size=2)  # the last hole's edges
    t = rng.random((2, 1))
    on_hole = env.starts[edge] + t * (env.ends[edge] - env.starts[edge])
    return np.vstack([inner, verts, on_hole])


# ------------------------------------------------------------------- validation
@pytest.mark.parametrize("path", _shared_params())
def test_shared_polygons_with_holes_are_accepted(path: Path) -> None:
    data = _load(path)
    outer, holes = normalize_rings(data)
    assert len(holes) == len(data["holes"]) > 0
    assert signed_area(outer) > 0.0
    assert all(signed_area(h) < 0.0 for h in holes)
    geojson = {"type": "Polygon", "coordinates": [data["vertices"], *data["holes"]]}
    outer2, holes2 = normalize_rings(geojson)
    assert np.array_equal(outer, outer2)
    assert all(np.array_equal(a, b) for a, b in zip(holes, holes2, strict=True))
    env = HoledEnvironment(data)
    expected = shapely.Polygon(data["vertices"], data["holes"])
    assert env.area == pytest.approx(expected.area, rel=1e-12)
    assert env.n_holes == len(holes)


def _structure_ok(env: HoledEnvironment) -> None:
    """Ring layout, ring-aware neighbours and edges agree with one another."""
    assert env.rings[0][0] == 0 and env.rings[-1][1] == env.n
    assert all(a[1] == b[0] for a, b in zip(env.rings, env.rings[1:], strict=False))
    assert np.array_equal(env.prev_vertex[env.next_vertex], np.arange(env.n))
    assert np.array_equal(env.ends, env.vertices[env.next_vertex])
    for i, (start, stop) in enumerate(env.rings):
        ring = env.vertices[start:stop]
        assert (signed_area(ring) > 0.0) == (i == 0)
        assert set(env.next_vertex[start:stop].tolist()) == set(range(start, stop))


@pytest.mark.parametrize(("seed", "ortho"), _generated_params())
def test_generated_structure(seed: int, ortho: bool) -> None:
    env = _generated(seed, ortho)
    _structure_ok(env)
    assert env.n_holes >= 1
    # reflex in P iff P covers more than half of a small disc round the vertex
    for k in range(env.n):
        v = env.vertices[k]
        others = np.delete(np.arange(env.n), [k, env.prev_vertex[k]])
        room = shapely.distance(
            shapely.Point(v), shapely.linestrings(np.stack([env.starts, env.ends], axis=1))[others]
        ).min()
        disc = shapely.Point(v).buffer(0.25 * room, quad_segs=64)
        share = env.shape.intersection(disc).area / disc.area
        assert (share > 0.5 + 1e-3) == (k in env.reflex_vertices), (k, share)


SQUARE = [[0, 0], [10, 0], [10, 10], [0, 10]]
HOLE = [[2, 2], [4, 2], [4, 4], [2, 4]]


@pytest.mark.parametrize(
    ("polygon", "code", "ring"),
    [
        ({"vertices": SQUARE, "holes": [[[20, 20], [22, 20], [22, 22]]]}, "hole_outside", 1),
        ({"vertices": SQUARE, "holes": [[[8, 8], [12, 8], [12, 9], [8, 9]]]}, "hole_outside", 1),
        ({"vertices": SQUARE, "holes": [[[-1, -1], [11, -1], [11, 11], [-1, 11]]]},
         "hole_outside", 1),
        ({"vertices": SQUARE, "holes": [[[0, 5], [2, 4], [2, 6]]]}, "hole_touches_outer", 1),
        ({"vertices": SQUARE, "holes": [[[8, 2], [10, 4], [8, 6]]]}, "hole_touches_outer", 1),
        ({"vertices": SQUARE, "holes": [HOLE, [[3, 3], [6, 3], [6, 6], [3, 6]]]},
         "holes_overlap", None),
        ({"vertices": SQUARE, "holes": [HOLE, [[4, 2], [6, 2], [6, 4], [4, 4]]]},
         "holes_overlap", None),
        ({"vertices": SQUARE, "holes": [HOLE, [[4, 4], [6, 4], [6, 6], [5, 6]]]},
         "holes_overlap", None),
        ({"vertices": SQUARE, "holes": [[[1, 1], [9, 1], [9, 9], [1, 9]], HOLE]},
         "holes_overlap", None),
        ({"vertices": SQUARE, "holes": [HOLE, [[5, 5], [7, 7], [7, 5], [5, 7]]]},
         "self_intersection", 2),
        ({"vertices": SQUARE, "holes": [[[5, 5], [6, 5]]]}, "too_few_vertices", 1),
        ({"vertices": SQUARE, "holes": [[[5, 5], [6, 5], [6, 5], [6, 6]]]}, "duplicate_vertex", 1),
        ({"vertices": SQUARE, "holes": [[[5, 5], [6, 5], [float("nan"), 6]]]}, "non_finite", 1),
        ({"vertices": SQUARE, "holes": [[[5, 5], [6, 5], [7, 5]]]}, "zero_area", 1),
        ({"vertices": SQUARE, "holes": "no"}, "malformed", None),
        ({"vertices": SQUARE, "holes": [[5, 5, 6]]}, "malformed", 1),
        ({"vertices": [[0, 0], [1, 1], [1, 0], [0, 1]], "holes": []}, "self_intersection", 0),
        ({"type": "Polygon", "coordinates": []}, "malformed", None),
        ({"type": "Polygon", "coordinates": [SQUARE, [[5, 5], [7, 7], [7, 5], [5, 7]]]},
         "self_intersection", 1),
        ({"rings": SQUARE}, "malformed", None),
    ],
)  # fmt: skip
def test_bad_input_codes(polygon: Any, code: str, ring: int | None) -> None:
    with pytest.raises(InvalidPolygon) as info:
        normalize_rings(polygon)
    assert info.value.code == code, info.value.message
    if ring is not None:
        assert info.value.details["ring"] == ring
        label = "outer ring: " if ring == 0 else f"hole {ring}"
        assert label in info.value.message
    with pytest.raises(InvalidPolygon):
        HoledEnvironment(polygon)


def test_touching_within_eps_counts_and_beyond_does_not() -> None:
    eps = 1e-9 * np.hypot(10, 10)
    near = {"vertices": SQUARE, "holes": [[[0.5 * eps, 5], [2, 4], [2, 6]]]}
    with pytest.raises(InvalidPolygon) as info:
        normalize_rings(near)
    assert info.value.code == "hole_touches_outer"
    apart = {"vertices": SQUARE, "holes": [[[1e-6, 5], [2, 4], [2, 6]]]}
    assert len(normalize_rings(apart)[1]) == 1
    pair = [[[4 + 0.5 * eps, 2], [6, 2], [6, 4], [4 + 0.5 * eps, 4]]]
    with pytest.raises(InvalidPolygon) as info:
        normalize_rings({"vertices": SQUARE, "holes": [HOLE, *pair]})
    assert info.value.code == "holes_overlap"
    assert info.value.details["rings"] == [1, 2]


def test_orientation_and_input_forms() -> None:
    hole_ccw = HOLE
    outer_cw = SQUARE[::-1]
    for polygon in (
        {"vertices": outer_cw, "holes": [hole_ccw]},
        {"vertices": SQUARE, "holes": [hole_ccw[::-1]]},
        {"type": "Polygon", "coordinates": [[*SQUARE, SQUARE[0]], [*HOLE, HOLE[0]]]},
        shapely.Polygon(SQUARE, [HOLE]),
    ):
        outer, holes = normalize_rings(polygon)
        assert signed_area(outer) == 100.0
        assert signed_area(holes[0]) == -4.0
        assert not outer.flags.writeable and not holes[0].flags.writeable
    outer, holes = normalize_rings(SQUARE)
    assert holes == () and signed_area(outer) == 100.0


@settings(max_examples=40, deadline=None)
@given(polygon=holed_polygons(), which=st.integers(0, 10), flip=st.booleans())
def test_validation_hypothesis(polygon: dict[str, Any], which: int, flip: bool) -> None:
    """Generated polygons are accepted as drawn (any ring orientation); a hole repeated
    overlaps itself, and a hole blown up 50x round its centroid leaves the outer ring."""
    holes = polygon["holes"]
    given_form = {
        "vertices": polygon["vertices"][::-1] if flip else polygon["vertices"],
        "holes": [h[::-1] if flip else h for h in holes],
    }
    outer, normal = normalize_rings(given_form)
    assert shapely.Polygon(outer, normal).equals(shapely.Polygon(polygon["vertices"], holes))
    k = which % len(holes)
    with pytest.raises(InvalidPolygon) as info:
        normalize_rings({"vertices": polygon["vertices"], "holes": [*holes, holes[k]]})
    assert info.value.code == "holes_overlap"
    assert info.value.details["rings"] == [k + 1, len(holes) + 1]
    centre = np.asarray(shapely.Polygon(holes[k]).centroid.coords[0])
    big = (centre + 50.0 * (np.asarray(holes[k]) - centre)).tolist()
    with pytest.raises(InvalidPolygon) as info:
        normalize_rings(
            {"vertices": polygon["vertices"], "holes": [*holes[:k], big, *holes[k + 1 :]]}
        )
    assert info.value.code == "hole_outside"
    assert info.value.details["ring"] == k + 1


# ------------------------------------------------------------ simple polygons
@pytest.mark.parametrize("name", SCENE_NAMES)
def test_boundary_neighbours_are_the_modular_ones(name: str) -> None:
    env = Environment(scene(name))
    k = np.arange(env.n)
    assert np.array_equal(env.next_vertex, (k + 1) % env.n)
    assert np.array_equal(env.prev_vertex, (k - 1) % env.n)
    assert env.rings == ((0, env.n),)


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_without_holes_visibility_is_environment_s_to_the_bit(name: str) -> None:
    env = Environment(scene(name))
    holed = HoledEnvironment(scene(name))
    assert np.array_equal(holed.vertices, env.vertices)
    assert holed.reflex_vertices == env.reflex_vertices
    rng = np.random.default_rng(7)
    lo, hi = np.array(env.bounds[:2]), np.array(env.bounds[2:])
    box = lo + rng.random((60, 2)) * (hi - lo)
    for z in [*box[env.contains_points(box)][:20], *env.vertices]:
        assert np.array_equal(holed.visibility_polygon(z), visibility_polygon(env, z))


def _small_shared_simple() -> list[Any]:
    found = [pytest.param(v, id=name) for name, v in shared_polygons(max_n=120)]
    return found[::4] or [_NO_SHARED]


@pytest.mark.parametrize("vertices", _small_shared_simple())
def test_without_holes_shared_visibility_is_environment_s_to_the_bit(
    vertices: list[list[float]],
) -> None:
    env = Environment(vertices)
    holed = HoledEnvironment(vertices)
    rng = np.random.default_rng(8)
    lo, hi = np.array(env.bounds[:2]), np.array(env.bounds[2:])
    box = lo + rng.random((40, 2)) * (hi - lo)
    queries = [*box[env.contains_points(box)][:10], *env.vertices[:: max(1, env.n // 10)]]
    for z in queries:
        assert np.array_equal(holed.visibility_polygon(z), visibility_polygon(env, z))


def test_cgal_visibility2_cases_have_no_holes() -> None:
    """The CGAL Visibility_2 cases in ../shared are all simple polygons (issue 19 asks to
    test against the ones with holes: there are none), so this checks that and runs them
    through the polygon-with-holes path, which must answer as the simple one."""
    if not CGAL_FILES:
        pytest.skip(f"no CGAL Visibility_2 cases under {SHARED_POLYGONS}")
    for path in CGAL_FILES:
        case = _load(path)
        assert not case.get("holes"), path.name
        holed = HoledEnvironment(case)
        z = np.asarray(case["query_point"], dtype=float)
        assert np.array_equal(
            holed.visibility_polygon(z), visibility_polygon(Environment(case["vertices"]), z)
        )


# ------------------------------------------------------------------ predicates
def _check_predicates(env: HoledEnvironment, rng: np.random.Generator, count: int = 150) -> None:
    """contains and segment_in_polygon against GEOS on P grown and shrunk by 1e-7 diam.

    Where the grown and the shrunk P disagree the answer is within 1e-7 diam of the
    boundary (a degeneracy at proute's tolerance): skipped.
    """
    delta = 1e-7 * env.diam
    grown, shrunk = env.shape.buffer(delta), env.shape.buffer(-delta)
    lo, hi = np.array(env.bounds[:2]), np.array(env.bounds[2:])
    pts = lo + rng.random((count, 2)) * (hi - lo)
    pts = np.vstack([pts, sample_in(env, count, rng)])
    geoms = shapely.points(pts)
    sure_in, sure_out = shapely.covers(shrunk, geoms), ~shapely.covers(grown, geoms)
    inside = env.contains(pts)
    assert np.all(inside[sure_in]) and not np.any(inside[sure_out])
    assert [env.contains_point(p) for p in pts[:20]] == inside[:20].tolist()
    a, b = pts[:count], pts[count:]
    segs = shapely.linestrings(np.stack([a, b], axis=1))
    sure_in, sure_out = shapely.covers(shrunk, segs), ~shapely.covers(grown, segs)
    exact = np.array([env.segment_in_polygon(p, q) for p, q in zip(a, b, strict=True)])
    batched = env.segments_in_polygon(a, b)
    for answer in (exact, batched):
        assert np.all(answer[sure_in]) and not np.any(answer[sure_out])
    assert sure_in.any() and sure_out.any()  # the test has teeth
    # the fan from one point: GEOS's booleans on the grown P, to the bit; from interior
    # points and from vertices of every ring (on the boundary: GEOS decides those rows)
    origins = [b[0], *env.vertices[[start for start, _ in env.rings]], env.vertices[-1]]
    for origin in origins:
        for targets in (a, env.vertices):
            assert np.array_equal(
                env.sees(origin, targets), env.segments_in_polygon(origin, targets)
            )


@pytest.mark.parametrize("path", _shared_params())
def test_predicates_on_shared(path: Path) -> None:
    _check_predicates(HoledEnvironment(_load(path)), np.random.default_rng(3))


@pytest.mark.parametrize(("seed", "ortho"), _generated_params())
def test_predicates_on_generated(seed: int, ortho: bool) -> None:
    _check_predicates(_generated(seed, ortho), np.random.default_rng(seed))


def test_segments_through_a_hole_and_along_its_walls() -> None:
    env = HoledEnvironment({"vertices": SQUARE, "holes": [HOLE]})
    assert not env.segment_in_polygon([1, 3], [5, 3])  # through the hole
    assert env.segment_in_polygon([1, 2], [5, 2])  # along its bottom wall
    assert env.segment_in_polygon([1, 1], [5, 5]) is False  # crosses its interior
    assert env.segment_in_polygon([0, 8], [8, 0])  # grazes its corner (4, 4)
    assert not env.segment_in_polygon([0, 6], [6, 0])  # its diagonal (2, 4)-(4, 2)
    assert env.segment_in_polygon([1, 5], [5, 1]) is False
    assert env.segment_in_polygon([0, 4], [8, 4])  # along the top wall
    got = env.segments_in_polygon(
        np.array([[1, 3], [1, 2], [0, 4]]), np.array([[5, 3], [5, 2], [8, 4]])
    )
    assert got.tolist() == [False, True, True]
    assert not env.contains_point([3, 3]) and env.contains_point([2, 3])
    with pytest.raises(OutsidePolygon):
        env.visibility_polygon([3, 3])


# ------------------------------------------------------------------ visibility
def _check_visibility(
    env: HoledEnvironment, rng: np.random.Generator, samples: int = 150, area_samples: int = 3000
) -> None:
    """Vis(z) against sampling, for every query point z of :func:`query_points`.

    - the ring is a valid CCW polygon inside P (grown by 10 eps);
    - ``samples`` uniform points p of P: p is in the ring iff segment_in_polygon(z, p)
      (the exact closed-P predicate), for the points farther than 1e-7 diam from the
      ring's boundary (nearer ones are a degeneracy at proute's tolerance);
    - its area against the Monte Carlo estimate from ``area_samples`` points and the
      compiled fan (:meth:`HoledEnvironment.sees`), within 5 standard errors.
    """
    delta = 1e-7 * env.diam
    for z in query_points(env, rng):
        ring = env.visibility_polygon(z)
        assert signed_area(ring) > 0.0
        vis = env.visibility_shape(z)
        assert vis.is_valid
        assert env.shape.buffer(10 * env.eps).covers(vis)
        pts = sample_in(env, samples, rng)
        seen = np.array([env.segment_in_polygon(z, p) for p in pts])
        geoms = shapely.points(pts)
        clear = shapely.distance(vis.boundary, geoms) > delta
        inside = shapely.covers(vis, geoms)
        assert np.array_equal(inside[clear], seen[clear]), z
        many = sample_in(env, area_samples, rng)
        # the binomial's standard error under the hypothesis p = area(Vis) / area(P)
        share = vis.area / env.area
        stderr = np.sqrt(max(share * (1.0 - share), 1.0 / area_samples) / area_samples)
        assert abs(share - env.sees(z, many).mean()) <= 5.0 * stderr, z


@pytest.mark.parametrize("path", _shared_params())
def test_visibility_on_shared(path: Path) -> None:
    _check_visibility(HoledEnvironment(_load(path)), np.random.default_rng(11))


@pytest.mark.parametrize(("seed", "ortho"), _generated_params())
def test_visibility_on_generated(seed: int, ortho: bool) -> None:
    _check_visibility(_generated(seed, ortho), np.random.default_rng(100 + seed))


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(polygon=holed_polygons(), seed=st.integers(0, 2**16))
def test_visibility_hypothesis(polygon: dict[str, Any], seed: int) -> None:
    _check_visibility(HoledEnvironment(polygon), np.random.default_rng(seed), samples=60)


# ------------------------------------------------------------------ geodesics
def brute_force_geodesics(env: HoledEnvironment, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(m, k) shortest paths by Dijkstra over the visibility graph of *every* vertex
    and the query points, the edges tested by GEOS on P buffered by 10 eps (no tangent
    filter, no reflex-only graph: the oracle of HoledGeodesics)."""
    from scipy.sparse.csgraph import csgraph_from_dense, dijkstra

    pts = np.vstack([env.vertices, a, b])
    n = len(pts)
    i, j = np.triu_indices(n, 1)
    segs = shapely.linestrings(np.stack([pts[i], pts[j]], axis=1))
    ok = shapely.covers(env.shape.buffer(10 * env.eps), segs)
    weights = np.full((n, n), np.inf)
    weights[i[ok], j[ok]] = np.hypot(*(pts[i[ok]] - pts[j[ok]]).T)
    # inf marks the missing edges, so a query point on a vertex keeps its 0-length edge
    graph = csgraph_from_dense(weights, null_value=np.inf)
    start = env.n
    table = dijkstra(graph, directed=False, indices=np.arange(start, start + len(a)))
    out: np.ndarray = table[:, start + len(a) :]
    return out


def _check_geodesics(env: HoledEnvironment, rng: np.random.Generator, m: int = 5) -> None:
    a = np.vstack([sample_in(env, m, rng), env.vertices[rng.integers(0, env.n, 2)]])
    b = np.vstack([sample_in(env, m, rng), env.vertices[rng.integers(0, env.n, 2)]])
    got = env.geodesic_distances(a, b)
    assert got.shape == (len(a), len(b))
    expected = brute_force_geodesics(env, a, b)
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9 * env.diam)
    euclid = np.hypot(*(a[:, None, :] - b[None, :, :]).transpose(2, 0, 1))
    assert np.all(got >= euclid - 1e-12 * env.diam)
    reflex = env.vertices[list(env.reflex_vertices)]
    for s in range(len(a)):
        visible = env.segments_in_polygon(a[s], b)
        # equal up to rounding: the straight leg's length is computed once more there
        # (hypothesis found a visible pair differing in the last bit)
        np.testing.assert_allclose(
            got[s, visible], euclid[s, visible], rtol=1e-12, atol=1e-12 * env.diam
        )
        for t in range(len(b)):
            path = env.geodesic_path(a[s], b[t])
            assert np.array_equal(path[0], a[s]) and np.array_equal(path[-1], b[t])
            length = float(np.hypot(*np.diff(path, axis=0).T).sum())
            assert length == pytest.approx(got[s, t], rel=1e-12, abs=1e-12 * env.diam)
            assert env.segments_in_polygon(path[:-1], path[1:]).all()
            for bend in path[1:-1]:  # every bend is a reflex vertex of some ring
                assert np.any(np.all(reflex == bend, axis=1))


@pytest.mark.parametrize("path", _shared_params())
def test_geodesics_on_shared(path: Path) -> None:
    _check_geodesics(HoledEnvironment(_load(path)), np.random.default_rng(5))


@pytest.mark.parametrize(("seed", "ortho"), _generated_params())
def test_geodesics_on_generated(seed: int, ortho: bool) -> None:
    _check_geodesics(_generated(seed, ortho), np.random.default_rng(200 + seed))


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(polygon=holed_polygons(), seed=st.integers(0, 2**16))
def test_geodesics_hypothesis(polygon: dict[str, Any], seed: int) -> None:
    _check_geodesics(HoledEnvironment(polygon), np.random.default_rng(seed), m=3)


def test_geodesic_round_a_pillar() -> None:
    env = HoledEnvironment({"vertices": SQUARE, "holes": [[[4, 4], [6, 4], [6, 6], [4, 6]]]})
    d = env.geodesic_distances([[3, 5]], [[7, 5], [3, 1]])
    # round the pillar through (4, 6) and (6, 6) (or below): 2 * sqrt(2) + 2
    assert d[0, 0] == pytest.approx(2.0 * np.sqrt(2.0) + 2.0, rel=1e-12)
    assert d[0, 1] == 4.0
    path = env.geodesic_path([3, 5], [7, 5])
    assert len(path) == 4
    assert env.geodesic_distance([3, 5], [7, 5]) == d[0, 0]
    assert env.contains_points([[5, 5], [1, 1]]).tolist() == [False, True]
    with pytest.raises(OutsidePolygon):
        env.geodesic_distances([[5, 5]], [[1, 1]])
    with pytest.raises(OutsidePolygon):
        env.geodesic_path([1, 1], [11, 1])
