"""Shadows A_v(x) and their unions R' along paths (SPEC.md section 4).

Oracles: shapely sampling (y is seen from x iff ``P.covers(LineString([x, y]))``) and
dense sampling of paths.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from proute import Environment
from proute.geometry.shadows import (
    ShadowUnion,
    shadow,
    shadow_extremes_along_segment,
    shadow_pocket,
    shadow_union_along_path,
)
from proute.geometry.visibility import visibility_polygon
from tests import scenes
from tests.strategies import sample_points, simple_polygons


def _region(ring: np.ndarray) -> shapely.Geometry:
    """The pocket ring as a valid shapely area (rings may fold back along a wall)."""
    return shapely.make_valid(shapely.Polygon(ring))


# -------------------------------------------------------------------- hand-checked scenes

L_REFLEX = 3  # (2, 2) in scene "l_shape"


@pytest.mark.parametrize(
    ("x", "side", "expected"),
    [
        # lower arm: the chord from (2, 2) towards the upper left hits (0, 4)
        ((3.0, 1.0), "w", [[2, 2], [2, 4], [0, 4]]),
        # upper arm, mirror image
        ((1.0, 3.0), "u", [[4, 0], [4, 2], [2, 2]]),
        # on the edge (u, v) itself: the shadow is the side of C+ that holds w
        ((4.0, 2.0), "w", [[2, 2], [2, 4], [0, 4], [0, 2]]),
        # from the floor (3, 0) the chord rises with slope -2 and hits y = 4 at x = 1
        ((3.0, 0.0), "w", [[2, 2], [2, 4], [1, 4]]),
    ],
)
def test_l_shape_shadows(x: tuple[float, float], side: str, expected: list[list[float]]) -> None:
    env = scenes.environment("l_shape")
    found = shadow(env, L_REFLEX, x)
    assert found is not None
    assert found.side == side
    assert found.vertex == L_REFLEX
    ring = found.pocket.ring
    assert _region(ring).symmetric_difference(shapely.Polygon(expected)).area < 1e-9
    assert np.allclose(found.pocket.chord[0], [2.0, 2.0])
    assert found.length == pytest.approx(env.chain_length(found.pocket.start, found.pocket.end))
    assert shadow_pocket(env, L_REFLEX, x) is not None


@pytest.mark.parametrize(
    "x",
    [
        (1.0, 1.0),  # inside the wedge of R(v): sees both edges
        (2.0, 2.0),  # x = v
        (0.0, 2.0),  # on the cut C+ (wedge boundary): sees edge (u, v) grazingly
        (2.0, 0.5),  # on the cut C-
        (0.5, 2.0),
    ],
)
def test_l_shape_empty_shadows(x: tuple[float, float]) -> None:
    env = scenes.environment("l_shape")
    assert shadow(env, L_REFLEX, x) is None
    assert env.shadow(L_REFLEX, x) is None


def test_comb_shadows_of_the_middle_teeth() -> None:
    env = scenes.environment("comb")
    x = (5.0, 1.0)
    left = shadow(env, 9, x)  # (4, 2): hides the wall x = 4 of tooth [3, 4]
    assert left is not None and left.side == "w"
    assert (
        _region(left.pocket.ring)
        .symmetric_difference(shapely.Polygon([[4, 2], [4, 5], [3, 5], [3, 3]]))
        .area
        < 1e-9
    )
    right = shadow(env, 8, x)  # (6, 2): hides the wall x = 6 of tooth [6, 7]
    assert right is not None and right.side == "u"
    assert _region(right.pocket.ring).area == pytest.approx(2.5)
    # (9, 2) is seen from (5, 1); the segment to (1, 2) runs along nothing: both seen
    assert shadow(env, 13, x) is not None and shadow(env, 4, x) is not None
    # a point in the tooth [0, 1] does not see (6, 2)
    assert shadow(env, 8, (0.5, 4.0)) is None


# ------------------------------------------------------- P minus Vis(x) = union of shadows


def assert_shadows_cover_hidden_points(env: Environment, x: np.ndarray, seed: int) -> None:
    """Sampled form of SPEC.md section 4's property, up to boundaries."""
    pockets = [shadow_pocket(env, k, x) for k in env.reflex_vertices]
    regions = [_region(p.ring) for p in pockets if p is not None]
    union = shapely.union_all(regions) if regions else shapely.Polygon()
    vis = shapely.Polygon(visibility_polygon(env, x))
    margin = 1e-5 * env.diam
    grown_p = env.shape.buffer(1e-9 * env.diam, join_style="mitre")
    rng = np.random.default_rng(seed)
    for y in sample_points(env.vertices.tolist(), 120, rng):
        point = shapely.Point(y)
        if shapely.distance(vis.exterior, point) <= margin:
            continue
        segment = shapely.LineString([x, y])
        # two oracles: exact GEOS on P, and P grown by eps (SPEC.md 0's tolerance);
        # they differ on segments that cross a sliver of the exterior thinner than eps
        for region in regions:
            if region.contains(point) and shapely.distance(region.boundary, point) > margin:
                assert not env.shape.covers(segment), repr((x.tolist(), y.tolist()))
        if not grown_p.covers(segment):
            assert union.buffer(margin).contains(point), (x, y)  # hidden: in some shadow
    # and as areas: the shadows fill P minus Vis(x) exactly
    hidden = env.shape.difference(vis)
    assert union.symmetric_difference(hidden).area <= 1e-7 * env.shape.area


@pytest.mark.parametrize("name", scenes.SCENE_NAMES)
def test_scene_shadows_fill_the_hidden_part(name: str) -> None:
    env = scenes.environment(name)
    rng = np.random.default_rng(3)
    for i, x in enumerate(sample_points(env.vertices.tolist(), 4, rng)):
        assert_shadows_cover_hidden_points(env, x, seed=i)


@settings(max_examples=30, deadline=None)
@given(vertices=simple_polygons(), seed=st.integers(0, 2**16))
def test_generated_shadows_fill_the_hidden_part(vertices: list[list[float]], seed: int) -> None:
    env = Environment(vertices)
    x = sample_points(env.vertices.tolist(), 1, np.random.default_rng(seed))[0]
    assert_shadows_cover_hidden_points(env, x, seed)


# ------------------------------------------------------------------ R' along a path


def sampled_union(env: Environment, k: int, path: np.ndarray, per_segment: int) -> ShadowUnion:
    """R' from shadows at sample points of every segment (the oracle).

    Samples: evenly spaced points, plus the points where the segment crosses a line
    through v_k and another vertex. Off those lines the shadow changes continuously
    with x; on them it can jump (a chord that runs along a collinear wall continues to
    where it leaves P, e.g. along the comb's line y = 2), and even sampling never hits
    them.
    """
    v = env.vertices[k]
    union = ShadowUnion(k)
    for a, b in itertools.pairwise(path):
        ts = list(np.linspace(0.0, 1.0, per_segment))
        e = b - a
        for r in env.vertices:
            f = r - v
            denom = e[0] * f[1] - e[1] * f[0]
            if abs(denom) > 1e-12:
                t = ((v[0] - a[0]) * f[1] - (v[1] - a[1]) * f[0]) / denom
                if 0.0 <= t <= 1.0:
                    ts.append(float(t))
        for t in ts:
            union = union.add(shadow(env, k, a + t * e))
    return union


def assert_r_prime_matches_sampling(env: Environment, k: int, path: np.ndarray) -> None:
    assert all(env.segment_in_polygon(a, b) for a, b in itertools.pairwise(path))
    exact = shadow_union_along_path(env, k, path)
    coarse = sampled_union(env, k, path, 9)
    fine = sampled_union(env, k, path, 129)
    for side in ("u", "w"):
        got, few, many = (getattr(u, side) for u in (exact, coarse, fine))
        if many is None:
            assert few is None
            continue
        assert got is not None, (k, side)
        # every sampled shadow lies inside the computed union (pocket inclusion) ...
        assert env.chain_contains(got.pocket, many.pocket), (k, side)
        if few is not None:
            assert few.length <= many.length + env.eps
            # ... and denser sampling approaches it
            assert got.length - many.length <= got.length - few.length + env.eps
        assert got.length - many.length <= 0.05 * env.perimeter, (k, side)


def test_l_shape_r_prime_along_a_path() -> None:
    env = scenes.environment("l_shape")
    path = np.array([[3.5, 0.5], [1.0, 1.0], [0.5, 3.5]])
    union = shadow_union_along_path(env, L_REFLEX, path)
    assert union.u is not None and union.w is not None
    # the extremes are at the path's ends: the whole corridor beyond each chord
    assert _region(union.w.pocket.ring).area == pytest.approx(
        shapely.Polygon(shadow(env, L_REFLEX, (3.5, 0.5)).pocket.ring).area
    )
    assert_r_prime_matches_sampling(env, L_REFLEX, path)
    # per-segment results combine into the path's result
    seg1 = shadow_extremes_along_segment(env, L_REFLEX, path[0], path[1])
    seg2 = shadow_extremes_along_segment(env, L_REFLEX, path[1], path[2])
    both = seg1.combine(seg2)
    assert both.u is not None and both.u.length == pytest.approx(union.u.length)
    assert both.w is not None and both.w.length == pytest.approx(union.w.length)
    assert len(both.pockets) == 2 and not both.is_empty


def test_r_prime_candidates_at_visibility_boundary() -> None:
    """A path that leaves Vis(v) in its middle: the extreme is where it leaves."""
    # the comb: a path from the base into the tooth [9, 10] leaves Vis((4, 2)) on the
    # line y = 2, where the chord runs west along y = 2 and stops at (3, 2): there the
    # wall up to (3, 6) meets it from the shadow's side (predicates.ray_exit), so the
    # shadow is the tooth [3, 4] (the tooth [0, 1] is the shadow of (1, 2))
    comb = scenes.environment("comb")
    path = np.array([[5.0, 1.0], [9.5, 1.5], [9.5, 4.5]])
    union = shadow_union_along_path(comb, 9, path)
    assert union.w is not None
    assert np.allclose(union.w.pocket.chord, [[4.0, 2.0], [3.0, 2.0]])
    assert_r_prime_matches_sampling(comb, 9, path)
    # from the base alone the extreme is at the path's end (5, 1) -> (9.5, 1.5)
    base = shadow_extremes_along_segment(comb, 9, path[0], path[1])
    assert base.w is not None
    assert np.allclose(base.w.viewpoint, path[1])


@pytest.mark.parametrize("name", scenes.SCENE_NAMES)
def test_scene_r_prime(name: str) -> None:
    env = scenes.environment(name)
    rng = np.random.default_rng(7)
    path = _random_path(env, rng)
    for k in env.reflex_vertices:
        assert_r_prime_matches_sampling(env, k, path)


def _random_path(env: Environment, rng: np.random.Generator, length: int = 4) -> np.ndarray:
    """A random polyline in P: each next vertex is a sample seen from the previous one."""
    pts = [sample_points(env.vertices.tolist(), 1, rng)[0]]
    candidates = sample_points(env.vertices.tolist(), 40, rng)
    for y in candidates:
        if len(pts) == length:
            break
        if env.segment_in_polygon(pts[-1], y):
            pts.append(y)
    return np.array(pts)


@pytest.mark.slow
@settings(max_examples=20, deadline=None)
@given(vertices=simple_polygons(), seed=st.integers(0, 2**16))
def test_generated_r_prime(vertices: list[list[float]], seed: int) -> None:
    env = Environment(vertices)
    rng = np.random.default_rng(seed)
    path = _random_path(env, rng)
    for k in env.reflex_vertices[:3]:
        assert_r_prime_matches_sampling(env, k, path)
