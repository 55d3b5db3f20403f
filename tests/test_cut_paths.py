"""Shortest paths to the cuts the RRT's sampling leaves open (proute.cut_paths, issue 15).

Oracles: the geodesic distance (SPEC.md section 5, tested on its own in
tests/geometry/test_geodesic.py) for the paths' lengths, shapely's ``covers`` for the
tree's edges, the cut segments for the coverage points.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import shapely

from proute import Environment
from proute.cut_paths import shortest_path_points
from proute.rrt import RRTOptions, grow_rrt
from tests.scenes import SCENE_NAMES, SCENES, SHARED_POLYGONS
from tests.strategies import sample_points

WITH_CUTS = [n for n in SCENE_NAMES if Environment(SCENES[n]).essential_cuts]


def _check_tree(env: Environment, result: object) -> None:
    """Every edge in P (shapely, P grown by 10 eps), every coverage point on its cut."""
    route = result.route  # type: ignore[attr-defined]
    grown = env.shape.buffer(10.0 * env.eps)
    for a, b in route.edges:
        assert grown.covers(shapely.LineString([route.vertices[a], route.vertices[b]]))
    for c, i in route.coverage.items():
        segment = shapely.LineString(env.essential_cuts[c].segment)
        assert segment.distance(shapely.Point(route.vertices[i])) <= 1e3 * env.eps * 1.001


@pytest.mark.parametrize("name", WITH_CUTS)
def test_path_length_is_the_geodesic_distance(name: str) -> None:
    env = Environment(SCENES[name])
    rng = np.random.default_rng(7)
    points = sample_points(SCENES[name], 12, rng)
    for x, target in zip(points[:6], points[6:], strict=True):
        found = shortest_path_points(env, x[None, :], target)
        assert found is not None
        i, path = found
        assert i == 0
        np.testing.assert_array_equal(path[-1], target)
        legs = np.diff(np.vstack([x, *path]), axis=0)
        length = float(np.hypot(*legs.T).sum())
        assert length == pytest.approx(env.geodesic_distance(x, target), rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("name", WITH_CUTS)
def test_a_spent_sampling_budget_still_reaches_every_cut(name: str) -> None:
    env = Environment(SCENES[name])
    # one iteration: the shortest paths build (almost) the whole tree
    r = grow_rrt(env, seed=0, options=RRTOptions(max_iterations=1))
    assert r.status == "success"
    assert not r.unvisited
    assert set(r.route.coverage) == set(range(len(env.essential_cuts)))
    _check_tree(env, r)
    # without the connection the same budget stops with the cuts open
    off = grow_rrt(env, seed=0, options=RRTOptions(max_iterations=1, connect=False))
    assert off.connected == 0
    assert set(off.unvisited) | set(off.route.coverage) == set(range(len(env.essential_cuts)))
    assert r.connected == len(off.unvisited)


@pytest.mark.slow
def test_the_sliver_cut_of_randsimple_60_1() -> None:
    # its last cut lies behind a sliver 0.008 wide (step 2.65): the sampling alone
    # stopped at the iteration cap with it open (seed 1)
    path = SHARED_POLYGONS / "agplib_simplerand" / "randsimple-60-1.json"
    if not path.is_file():
        pytest.skip("../shared/polygons is absent")
    env = Environment(json.loads(path.read_text())["vertices"])
    r = grow_rrt(env, seed=1)
    assert r.status == "success"
    assert r.connected >= 1
    _check_tree(env, r)
