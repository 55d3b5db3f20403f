"""The covering route of P with holes and the game on it (issue 19, proute.coverage).

Oracles are independent of the code under test: coverage is checked by brute-force
sampling with the exact segment predicate (not by the visibility polygons the cover was
built from), and "the sample sees the cell whole" of the game's grid by sampling points
of the cell.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from proute.coverage import CoverageOptions, coverage_route
from proute.errors import InvalidOption
from proute.geometry.holes import HoledEnvironment
from tests.scenes import SHARED_POLYGONS

SQUARE_PILLAR = {
    "type": "Polygon",
    "coordinates": [[[0, 0], [10, 0], [10, 10], [0, 10]], [[4, 4], [6, 4], [6, 6], [4, 6]]],
}
#: An L-shaped room with two pillars (one triangular) and a reflex outer corner.
ROOM_TWO_PILLARS = {
    "type": "Polygon",
    "coordinates": [
        [[0, 0], [12, 0], [12, 5], [6, 5], [6, 10], [0, 10]],
        [[2, 2], [3, 2], [3, 3], [2, 3]],
        [[8, 1.5], [10, 1.5], [9, 3.5]],
    ],
}


def _random_points(env: HoledEnvironment, count: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x0, y0, x1, y1 = env.bounds
    pts = rng.uniform((x0, y0), (x1, y1), size=(count * 4, 2))
    return pts[env.contains(pts)][:count]


def _assert_route_covers(env: HoledEnvironment, route, samples: int = 400, seed: int = 0) -> None:
    """Every sampled point of P is seen from some route vertex (exact segment test)."""
    for p in _random_points(env, samples, seed):
        assert any(env.segment_in_polygon(v, p) for v in route.vertices), p


def _assert_route_in_p(env: HoledEnvironment, route) -> None:
    assert env.contains(route.vertices).all()
    for a, b in route.edges:
        assert env.segment_in_polygon(route.vertices[a], route.vertices[b])


@pytest.mark.parametrize("polygon", [SQUARE_PILLAR, ROOM_TWO_PILLARS], ids=["pillar", "room"])
def test_coverage_route_is_a_connected_graph_in_p_that_sees_all_of_p(polygon) -> None:
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    env = HoledEnvironment(polygon)
    cover = coverage_route(env, seed=1)
    route = cover.route
    _assert_route_in_p(env, route)
    n = route.n_vertices
    graph = coo_matrix((np.ones(len(route.edges)), route.edges.T), shape=(n, n))
    assert connected_components(graph, directed=False)[0] == 1
    # a loop round every hole here (each fits), hence at least one cycle per hole
    assert cover.loops == env.n_holes
    assert len(route.edges) - n + 1 >= env.n_holes
    assert cover.uncovered_area <= 1e-6 * cover.area
    _assert_route_covers(env, route)


def test_loop_round_a_pillar_encloses_it() -> None:
    """The route has a cycle round the pillar (shapely's polygonize of its edges)."""
    import shapely

    env = HoledEnvironment(SQUARE_PILLAR)
    route = coverage_route(env, seed=1).route
    lines = [shapely.LineString(route.vertices[e]) for e in route.edges]
    faces = shapely.get_parts(shapely.polygonize(lines))
    pillar = shapely.Polygon(SQUARE_PILLAR["coordinates"][1])
    assert any(face.contains(pillar) for face in faces)


def test_coverage_route_is_deterministic_per_seed() -> None:
    env = HoledEnvironment(ROOM_TWO_PILLARS)
    a = coverage_route(env, seed=3).route
    b = coverage_route(env, seed=3).route
    assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.edges, b.edges)


def test_coverage_options_are_bounded() -> None:
    with pytest.raises(InvalidOption):
        CoverageOptions(max_guards=0)
    with pytest.raises(InvalidOption):
        CoverageOptions(time_limit_s=float("inf"))


def test_coverage_of_generated_polygons_with_holes() -> None:
    """Random rooms with random rectangular pillars: valid, covering routes."""
    rng = np.random.default_rng(7)
    for trial in range(4):
        w, h = rng.uniform(8, 20, size=2)
        holes = []
        for _ in range(int(rng.integers(1, 5))):
            for _attempt in range(50):
                cx, cy = rng.uniform((1.5, 1.5), (w - 1.5, h - 1.5))
                sx, sy = rng.uniform(0.3, 1.0, size=2)
                if all(
                    abs(cx - ox) > sx + osx + 0.2 or abs(cy - oy) > sy + osy + 0.2
                    for ox, oy, osx, osy in holes
                ):
                    holes.append((cx, cy, sx, sy))
                    break
        rings = [
            [[cx - sx, cy - sy], [cx + sx, cy - sy], [cx + sx, cy + sy], [cx - sx, cy + sy]]
            for cx, cy, sx, sy in holes
        ]
        env = HoledEnvironment(
            {"type": "Polygon", "coordinates": [[[0, 0], [w, 0], [w, h], [0, h]], *rings]}
        )
        cover = coverage_route(env, seed=trial)
        _assert_route_in_p(env, cover.route)
        assert cover.uncovered_area <= 1e-6 * cover.area
        _assert_route_covers(env, cover.route, samples=200, seed=trial)


def _shared(name: str) -> dict:
    path = next(SHARED_POLYGONS.glob(f"**/{name}.json"), None)
    if path is None:
        pytest.skip(f"shared polygon {name} not found under {SHARED_POLYGONS}")
    data = json.loads(path.read_text())
    return {"type": "Polygon", "coordinates": [data["vertices"], *data["holes"]]}


@pytest.mark.slow
@pytest.mark.parametrize("name", ["openplan-33-2", "visilibity1_example2"])
def test_coverage_of_shared_polygons_with_holes(name: str) -> None:
    env = HoledEnvironment(_shared(name))
    cover = coverage_route(env, seed=1)
    _assert_route_in_p(env, cover.route)
    assert cover.uncovered_area <= 1e-6 * cover.area
    _assert_route_covers(env, cover.route, samples=300)


# --------------------------------------------------------------------- the game's grid
def test_hole_free_rejects_a_hull_round_a_hole() -> None:
    from proute.game.grid import _hole_free

    samples = np.array([[0.0, 0.0], [0.1, 0.0]])
    edges = np.array([[0, 1]])
    nominal = np.array([[10.0, 0.0], [0.0, 10.0]])  # squares of side 2
    sides = np.array([2.0, 2.0])
    mask = np.ones((2, 2), dtype=bool)
    hole = np.array([[5.0, 0.5]])  # between the samples and the first square only
    out = _hole_free(samples, edges, nominal, sides, mask, hole, 1e-9)
    assert out.tolist() == [[False, True], [False, True]]


def test_game_grid_sees_cells_whole_with_holes() -> None:
    """Brute force: a sample that 'sees a cell whole' sees every sampled point of it."""
    import shapely

    from proute.game import build_grid

    env = HoledEnvironment(ROOM_TWO_PILLARS)
    route = coverage_route(env, seed=1).route
    grid = build_grid(env, route, grade_reflex=0, refine=0)
    rng = np.random.default_rng(0)
    checked = 0
    pairs = np.argwhere(grid.sees_cell)
    for g, c in pairs[rng.permutation(len(pairs))[:400]]:
        cell = grid.cells[c]
        x0, y0, x1, y1 = cell.bounds
        pts = rng.uniform((x0, y0), (x1, y1), size=(40, 2))
        pts = pts[shapely.contains_xy(cell, pts[:, 0], pts[:, 1])]
        for p in pts[:6]:
            assert env.segment_in_polygon(grid.samples[g], p), (g, c, p)
            checked += 1
    assert checked > 200
