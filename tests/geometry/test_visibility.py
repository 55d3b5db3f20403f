"""Visibility polygons, visible_mask and star regions (SPEC.md sections 2 and 3).

Oracles, both independent of proute's code:

- sampling: y is seen from x iff ``P.covers(LineString([x, y]))`` (shapely), tested on
  points at least a margin away from the computed region's boundary;
- a brute-force construction: Vis(x) = P minus the union over all edges of the region
  each edge hides (the area behind it as seen from x), clipped with shapely.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from proute import Environment, OutsidePolygon
from proute.geometry import predicates, visibility
from proute.geometry.polygon import signed_area
from proute.geometry.visibility import (
    star_region_contains,
    star_region_ring,
    vertex_visibility,
    visibility_polygon,
    visible_mask,
)
from tests import scenes
from tests.strategies import sample_points, simple_polygons

# ----------------------------------------------------------------------------- oracles


def brute_force_visibility(vertices: np.ndarray, x: np.ndarray) -> shapely.Geometry:
    """P minus the region each edge hides from x (slow, obviously correct)."""
    poly = shapely.Polygon(vertices)
    diam = float(np.hypot(*(vertices.max(axis=0) - vertices.min(axis=0))))
    hidden = []
    for a, b in zip(vertices, np.roll(vertices, -1, axis=0), strict=True):
        da, db = a - x, b - x
        if abs(da[0] * db[1] - da[1] * db[0]) <= 1e-12 * diam * diam:
            continue  # seen edge-on (or x on it): hides nothing of positive area
        ta = math.atan2(da[1], da[0])
        sweep = (math.atan2(db[1], db[0]) - ta + math.pi) % (2 * math.pi) - math.pi
        angles = ta + np.linspace(0.0, sweep, 9)
        radius = 4.0 * diam / math.cos(abs(sweep) / 16)
        far = x + radius * np.column_stack([np.cos(angles), np.sin(angles)])
        hidden.append(shapely.Polygon(np.vstack([a, far, b])).buffer(0))
    return poly.difference(shapely.union_all(hidden)) if hidden else poly


def query_points(env: Environment, count: int, seed: int) -> np.ndarray:
    """Interior samples, every vertex and every edge midpoint of P."""
    rng = np.random.default_rng(seed)
    inner = sample_points(env.vertices.tolist(), count, rng)
    mids = 0.5 * (env.starts + env.ends)
    return np.vstack([inner, env.vertices, mids])


def assert_valid_ccw(ring: np.ndarray) -> None:
    assert ring.ndim == 2 and ring.shape[1] == 2 and len(ring) >= 3
    assert signed_area(ring) > 0.0
    assert shapely.Polygon(ring).is_valid


def assert_matches_brute_force(env: Environment, x: np.ndarray) -> None:
    region = shapely.Polygon(visibility_polygon(env, x))
    expected = brute_force_visibility(env.vertices, x)
    tol = 1e-9 * env.shape.area
    assert abs(region.area - expected.area) <= tol, (x, region.area, expected.area)
    assert region.symmetric_difference(expected).area <= tol, x


def assert_sampled_agreement(env: Environment, x: np.ndarray, seed: int) -> None:
    """Points well inside Vis(x) are seen, points well outside are not (shapely)."""
    ring = visibility_polygon(env, x)
    region = shapely.Polygon(ring)
    margin = 1e-5 * env.diam
    grown_p = env.shape.buffer(1e-9 * env.diam, join_style="mitre")
    rng = np.random.default_rng(seed)
    ys = sample_points(env.vertices.tolist(), 150, rng)
    boundary = region.exterior
    for y in ys:
        if shapely.distance(boundary, shapely.Point(y)) <= margin:
            continue
        segment = shapely.LineString([x, y])
        if region.contains(shapely.Point(y)):
            assert grown_p.covers(segment), (x, y)
        else:
            assert not env.shape.covers(segment), (x, y)


# -------------------------------------------------------------------- hand-checked scenes


def _area(ring: np.ndarray) -> float:
    return float(shapely.Polygon(ring).area)


@pytest.mark.parametrize(
    "point", [(1.0, 1.5), (0.0, 0.0), (4.0, 4.0), (2.0, 0.0), (4.0, 3.0), (0.0, 1e-7)]
)
def test_square_sees_everything(point: tuple[float, float]) -> None:
    env = scenes.environment("square")
    ring = visibility_polygon(env, point)
    assert_valid_ccw(ring)
    assert _area(ring) == pytest.approx(16.0, abs=1e-9)


@pytest.mark.parametrize(
    ("point", "area", "vertices"),
    [
        # from the kernel [0, 2]^2 (and its reflex corner) the whole L is seen
        ((1.0, 1.0), 12.0, None),
        ((2.0, 2.0), 12.0, None),
        # lower arm: the ray past (2, 2) from (3, 1) hits the top wall y = 4 at x = 0
        ((3.0, 1.0), 12.0 - 2.0, [[4, 2], [2, 2], [0, 4], [0, 0], [4, 0]]),
        # on the right wall: the ray past (2, 2) from (4, 1) hits x = 0 at y = 3
        ((4.0, 1.0), 12.0 - 3.0, [[4, 1], [4, 2], [2, 2], [0, 3], [0, 0], [4, 0]]),
        # on the corner (4, 2): sees the lower arm only, the cut line y = 2 is its top
        ((4.0, 2.0), 8.0, [[4, 2], [0, 2], [0, 0], [4, 0]]),
    ],
)
def test_l_shape(
    point: tuple[float, float], area: float, vertices: list[list[float]] | None
) -> None:
    env = scenes.environment("l_shape")
    ring = visibility_polygon(env, point)
    assert_valid_ccw(ring)
    assert _area(ring) == pytest.approx(area, abs=1e-9)
    if vertices is not None:
        expected = shapely.Polygon(vertices)
        assert shapely.Polygon(ring).symmetric_difference(expected).area < 1e-9
        # the ring's vertices are exactly polygon vertices and ray-shot points
        assert {tuple(p) for p in ring.tolist()} <= {tuple(map(float, p)) for p in vertices}


def test_comb_from_base_sees_into_every_tooth() -> None:
    env = scenes.environment("comb")
    x = np.array([5.0, 1.0])
    region = shapely.Polygon(visibility_polygon(env, x))
    # the base [0, 10] x [0, 2] is convex and fully seen
    assert region.buffer(1e-9).covers(shapely.box(0.0, 0.0, 10.0, 2.0))
    # the middle teeth are seen in part, their far corners are hidden
    for tooth_x in (3.2, 6.8):
        assert region.contains(shapely.Point(tooth_x, 2.5))
    for tooth_x in (3.8, 6.2):  # behind the tooth walls x = 4 and x = 6
        assert not region.contains(shapely.Point(tooth_x, 2.5))
    assert not region.contains(shapely.Point(0.05, 4.95))
    assert not region.contains(shapely.Point(9.95, 4.95))
    assert_matches_brute_force(env, x)


def test_point_outside_raises() -> None:
    env = scenes.environment("l_shape")
    with pytest.raises(OutsidePolygon):
        visibility_polygon(env, (3.0, 3.0))


@pytest.mark.parametrize("name", scenes.SCENE_NAMES)
def test_scenes_match_brute_force_and_sampling(name: str) -> None:
    env = scenes.environment(name)
    for i, x in enumerate(query_points(env, 6, seed=1)):
        assert_valid_ccw(visibility_polygon(env, x))
        assert_matches_brute_force(env, x)
        if i % 3 == 0:
            assert_sampled_agreement(env, x, seed=i)


def test_ring_vertices_are_polygon_vertices_or_ray_shots() -> None:
    """Every ring vertex is x, a polygon vertex, or on a ray from x through a vertex."""
    env = scenes.environment("spiral")
    for x in query_points(env, 5, seed=2):
        ring = visibility_polygon(env, x)
        for p in ring:
            if np.hypot(*(p - x)) <= env.eps:
                continue
            if np.min(np.hypot(*(env.vertices - p).T)) <= env.eps:
                continue
            on_boundary = env.contains_point(p) and not env.shape.buffer(-1e-9).contains(
                shapely.Point(p)
            )
            rel = env.vertices - x
            direction = (p - x) / np.hypot(*(p - x))
            through = np.abs(rel[:, 0] * direction[1] - rel[:, 1] * direction[0]) <= 1e-9
            assert on_boundary and through.any(), (x, p)


# ------------------------------------------------------------------- generated polygons


@settings(max_examples=40, deadline=None)
@given(vertices=simple_polygons(), seed=st.integers(0, 2**16))
def test_generated_polygons_match_oracles(vertices: list[list[float]], seed: int) -> None:
    env = Environment(vertices)
    rng = np.random.default_rng(seed)
    picks = [
        sample_points(env.vertices.tolist(), 1, rng)[0],
        env.vertices[int(rng.integers(env.n))],
        *(
            env.starts[k] + rng.uniform(0.1, 0.9) * (env.ends[k] - env.starts[k])
            for k in [int(rng.integers(env.n))]
        ),
    ]
    for x in picks:
        assert_valid_ccw(visibility_polygon(env, x))
        assert_matches_brute_force(env, x)
    assert_sampled_agreement(env, picks[0], seed)


@settings(max_examples=25, deadline=None)
@given(vertices=simple_polygons(), seed=st.integers(0, 2**16))
def test_visible_mask_agrees_with_segment_in_polygon(
    vertices: list[list[float]], seed: int
) -> None:
    env = Environment(vertices)
    rng = np.random.default_rng(seed)
    x = sample_points(env.vertices.tolist(), 1, rng)[0]
    targets = np.vstack([sample_points(env.vertices.tolist(), 60, rng), env.vertices])
    mask = visible_mask(env, x, targets)
    boundary = shapely.Polygon(visibility_polygon(env, x)).exterior
    for y, seen in zip(targets, mask, strict=True):
        if shapely.distance(boundary, shapely.Point(y)) <= 1e-6 * env.diam and not any(
            np.hypot(*(env.vertices - y).T) <= env.eps
        ):
            continue  # within tolerance of a window: either answer is right
        assert seen == env.segment_in_polygon(x, y), (x, y, seen)


# --------------------------------------------------------------------------- star regions


def test_l_shape_star_region_is_the_kernel_square() -> None:
    env = scenes.environment("l_shape")
    (k,) = env.reflex_vertices
    ring = star_region_ring(env, k)
    assert_valid_ccw(ring)
    assert shapely.Polygon(ring).symmetric_difference(shapely.box(0, 0, 2, 2)).area < 1e-9
    assert np.array_equal(env.star_region(k), ring)


def _assert_star_region(env: Environment, k: int) -> None:
    ring = env.star_region(k)
    assert_valid_ccw(ring)
    region = shapely.Polygon(ring)
    tol = 1e-8 * env.diam
    vis = shapely.Polygon(vertex_visibility(env, k))
    assert vis.buffer(tol).covers(region)
    assert env.in_wedge(k, ring).all()
    assert region.buffer(tol).covers(shapely.Point(env.vertices[k]))
    for cut in env.cuts_of(k):
        along = cut.segment[0] + np.linspace(0.0, 1.0, 33)[:, None] * np.diff(cut.segment, axis=0)
        assert star_region_contains(env, k, along).all(), (k, cut.kind)
        # the ring holds the cut unless the cut touches the boundary on its way (it then
        # may run on as a needle of R(v), which the ring omits)
        t, _ = predicates.segment_contacts(
            cut.segment[0], cut.segment[1], env.starts, env.ends, env.eps
        )
        if t.size == 0:
            assert region.buffer(tol).covers(shapely.LineString(cut.segment)), (k, cut.kind)
    # sampled: points of P in the wedge that v sees are in R(v)
    rng = np.random.default_rng(k)
    ys = sample_points(env.vertices.tolist(), 60, rng)
    ys = ys[env.in_wedge(k, ys)]
    for y in ys:
        if shapely.distance(region.exterior, shapely.Point(y)) <= 1e-6 * env.diam:
            continue
        seen = env.shape.buffer(1e-9 * env.diam).covers(shapely.LineString([env.vertices[k], y]))
        assert region.contains(shapely.Point(y)) == seen, (k, y)
        assert star_region_contains(env, k, y)[0] == seen, (k, y)


@pytest.mark.parametrize("name", scenes.SCENE_NAMES)
def test_scene_star_regions(name: str) -> None:
    env = scenes.environment(name)
    for k in env.reflex_vertices:
        _assert_star_region(env, k)


@pytest.mark.slow
@settings(max_examples=25, deadline=None)
@given(vertices=simple_polygons())
def test_generated_star_regions(vertices: list[list[float]]) -> None:
    env = Environment(vertices)
    for k in env.reflex_vertices[:4]:
        _assert_star_region(env, k)


# ------------------------------------------------------------------------ triangulation


@pytest.mark.parametrize("name", ["comb", "spiral", "rooms_corridor"])
def test_ear_clipping_fallback_triangulates(name: str) -> None:
    env = scenes.environment(name)
    tris = visibility._ear_clip(env.vertices)
    assert tris.shape == (env.n - 2, 3)
    corners = env.vertices[tris]
    areas = 0.5 * (
        (corners[:, 1, 0] - corners[:, 0, 0]) * (corners[:, 2, 1] - corners[:, 0, 1])
        - (corners[:, 1, 1] - corners[:, 0, 1]) * (corners[:, 2, 0] - corners[:, 0, 0])
    )
    assert (areas >= 0.0).all()
    assert areas.sum() == pytest.approx(env.shape.area)
