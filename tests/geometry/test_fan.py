"""The compiled fan of sight tests gives GEOS's booleans (proute.geometry.fan).

Oracle: :func:`proute.geometry.batch.covers_segments` (``shapely.covers`` of the grown
polygon) on the same segments. Fans from random points of the bounding box (some outside
P), from vertices, from edge points and from lattice points (on the walls of orthogonal
polygons), to the same kinds of targets, on the scenes, on shared benchmark polygons and
on generated simple polygons (radial, orthogonal, with collinear vertices,
near-degenerate). The undecided rows the kernel hands to GEOS must be rare on generic
fans and must appear where they should (a target on the grown boundary).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from proute.geometry import Environment
from proute.geometry.batch import covers_segments
from proute.geometry.fan import FanSight, _fan
from tests.scenes import SCENE_NAMES, SCENES, SHARED_POLYGONS, load_polygon_file, probe_points
from tests.strategies import simple_polygons


def _check_fans(
    env: Environment, rng: np.random.Generator, fans: int, grown_boundary: bool = True
) -> tuple[int, int]:
    """Compare every fan with GEOS; returns (rows, undecided rows).

    Points: :func:`probe_points`, and with ``grown_boundary`` the vertices and edge
    midpoints of the grown polygon itself (its boundary, where the kernel must hand over
    to GEOS: most rows touching it are undecided by design).
    """
    fan = FanSight(env.geodesic.grown)
    ring = np.asarray(fan.grown.exterior.coords)
    pts = probe_points(env, rng, 60)
    if grown_boundary:
        pts = np.vstack([pts, ring[:-1], 0.5 * (ring[:-1] + ring[1:])])
    rows = 0
    for i in rng.choice(len(pts), size=min(fans, len(pts)), replace=False):
        x = pts[i]
        coords = np.empty((len(pts), 2, 2))
        coords[:, 0] = x
        coords[:, 1] = pts
        want = covers_segments(fan.grown, coords)
        got = fan.sees(x, pts)
        assert got.dtype == bool
        bad = np.nonzero(got != want)[0]
        assert bad.size == 0, (x.tolist(), pts[bad[:3]].tolist())
        k = int(rng.integers(len(pts)))
        assert fan.sees_one(x, pts[k]) == bool(want[k])
        rows += len(pts)
    return rows, fan.undecided


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_fan_matches_geos_on_the_scenes(name: str) -> None:
    _check_fans(Environment(SCENES[name]), np.random.default_rng(5), fans=60)


@pytest.mark.parametrize(
    "path",
    [
        "agplib_simplerand/randsimple-40-1.json",
        "sbgdb_ortho/srpg_iso_aligned0000199.json",
        "agplib_rvk/randvon-200-1.json",
    ],
)
def test_fan_matches_geos_on_shared_polygons(path: str) -> None:
    if not (SHARED_POLYGONS / path).is_file():
        pytest.skip(f"../shared/polygons/{path} is not beside the repository")
    vertices = load_polygon_file(SHARED_POLYGONS / path)
    env = Environment(vertices)
    rows, undecided = _check_fans(env, np.random.default_rng(7), fans=40, grown_boundary=False)
    assert undecided <= 0.01 * rows  # the filter decides nearly every row itself
    _check_fans(env, np.random.default_rng(8), fans=20)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(vertices=simple_polygons(), seed=st.integers(0, 2**32 - 1))
def test_fan_matches_geos_on_generated_polygons(vertices: list[list[float]], seed: int) -> None:
    _check_fans(Environment(vertices), np.random.default_rng(seed), fans=12)


def test_targets_on_the_grown_boundary_are_left_to_geos() -> None:
    """A target exactly at a vertex of the grown polygon: undecided, then GEOS's answer."""
    env = Environment(SCENES[SCENE_NAMES[0]])
    fan = FanSight(env.geodesic.grown)
    ring = np.asarray(fan.grown.exterior.coords)[:-1]
    x = np.asarray(shapely.point_on_surface(fan.grown).coords)[0]
    codes = _fan(float(x[0]), float(x[1]), ring[:, 0].copy(), ring[:, 1].copy(), *fan._edges)
    assert (codes < 0).any()
    coords = np.empty((len(ring), 2, 2))
    coords[:, 0] = x
    coords[:, 1] = ring
    assert np.array_equal(fan.sees(x, ring), covers_segments(fan.grown, coords))


def test_points_outside_and_non_finite_points() -> None:
    env = Environment([[0, 0], [4, 0], [4, 4], [0, 4]])
    fan = FanSight(env.geodesic.grown)
    targets = np.array([[1.0, 1.0], [3.0, 2.0], [9.0, 9.0], [np.nan, 1.0]])
    for x in ([9.0, 9.0], [2.0, 2.0], [np.inf, 0.0]):
        x = np.asarray(x)
        coords = np.empty((len(targets), 2, 2))
        coords[:, 0] = x
        coords[:, 1] = targets
        with np.errstate(invalid="ignore"):  # GEOS's linestrings warn on NaN
            assert np.array_equal(fan.sees(x, targets), covers_segments(fan.grown, coords))


def test_points_on_horizontal_and_vertical_grown_edges_are_left_to_geos() -> None:
    """x exactly on the grown boundary (an axis-parallel edge): GEOS decides every row."""
    env = Environment([[0, 0], [4, 0], [4, 2], [2, 2], [2, 4], [0, 4]])
    fan = FanSight(env.geodesic.grown)
    ring = np.asarray(fan.grown.exterior.coords)
    targets = np.array([[1.0, 1.0], [3.0, 1.0], [1.0, 3.0], [0.5, 0.5], [3.9, 1.9]])
    checked = 0
    for c, d in itertools.pairwise(ring):
        if c[0] != d[0] and c[1] != d[1]:
            continue
        x = 0.5 * (c + d)
        coords = np.empty((len(targets), 2, 2))
        coords[:, 0] = x
        coords[:, 1] = targets
        codes = _fan(
            float(x[0]), float(x[1]), targets[:, 0].copy(), targets[:, 1].copy(), *fan._edges
        )
        assert (codes < 0).all()
        assert np.array_equal(fan.sees(x, targets), covers_segments(fan.grown, coords))
        checked += 1
    assert checked >= 4
