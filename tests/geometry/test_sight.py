"""The line-of-sight module and the layered environment (issue 14, sections 2 and 3).

- :mod:`proute.geometry.sight`'s entry points give the booleans of the implementations
  they front (the closed-P exact predicate, GEOS on the grown polygon, the compiled fan),
  and the two meanings agree away from ``eps`` of the boundary;
- the Environment is frozen and every cache it fills is a declared field: after the
  whole geometry ran, its ``__dict__`` holds only dataclass fields and cached properties
  (nothing patched on from another module, as shadows did with ``_shadow_memo``);
- :func:`proute.geometry.shadows.ray_pocket` is the pocket of :func:`shadow` (the speed
  table's bounds build theirs with it).
"""

from __future__ import annotations

import dataclasses
from functools import cached_property

import numpy as np
import pytest

from proute.geometry import Environment, predicates, sight
from proute.geometry.batch import covers_segments
from proute.geometry.shadows import ray_pocket, shadow
from proute.geometry.visibility import vertex_seen_by, visibility_polygon
from tests.scenes import SCENE_NAMES, SCENES, probe_points


def _segments(env: Environment, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    pts = np.vstack([probe_points(env, rng, 40), env.vertices])
    a = pts[rng.integers(len(pts), size=150)]
    b = pts[rng.integers(len(pts), size=150)]
    return a, b


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_entry_points_give_their_implementations_booleans(name: str) -> None:
    env = Environment(SCENES[name])
    a, b = _segments(env, 0)
    closed = np.array(
        [
            predicates.segment_in_polygon(p, q, env.starts, env.ends, env.eps)
            for p, q in zip(a, b, strict=True)
        ]
    )
    got = np.array([sight.segment_in_polygon(env, p, q) for p, q in zip(a, b, strict=True)])
    np.testing.assert_array_equal(got, closed)
    np.testing.assert_array_equal(
        [env.segment_in_polygon(p, q) for p, q in zip(a, b, strict=True)], closed
    )
    np.testing.assert_array_equal(
        sight.segments_from(env, a[0], b),
        [predicates.segment_in_polygon(a[0], q, env.starts, env.ends, env.eps) for q in b],
    )
    grown = env.geodesic.grown
    geos = covers_segments(grown, np.stack([a, b], axis=1))
    np.testing.assert_array_equal(sight.segments_in_grown(grown, a, b), geos)
    fan = env.geodesic.fan
    np.testing.assert_array_equal(
        [sight.sees_grown(fan, p, q) for p, q in zip(a, b, strict=True)], geos
    )
    np.testing.assert_array_equal(
        [env.geodesic.sees(p, q) for p, q in zip(a, b, strict=True)], geos
    )
    from_a0 = covers_segments(grown, np.stack([np.broadcast_to(a[0], b.shape), b], axis=1))
    np.testing.assert_array_equal(sight.sees_grown_from(fan, a[0], b), from_a0)


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_the_two_meanings_agree_off_the_boundary(name: str) -> None:
    """Closed P and grown P differ only for segments within about eps of leaving P."""
    env = Environment(SCENES[name])
    a, b = _segments(env, 1)
    closed = np.array([sight.segment_in_polygon(env, p, q) for p, q in zip(a, b, strict=True)])
    grown = sight.segments_in_grown(env.geodesic.grown, a, b)
    differ = np.nonzero(closed != grown)[0]
    for i in differ:  # only grazing segments may differ: both ends on or near the boundary
        ends = np.stack([a[i], b[i]])
        gap = predicates.point_segment_distance(ends, env.starts, env.ends).min(axis=1)
        assert gap.min() <= 1e3 * env.eps, (name, a[i], b[i])


def _declared(cls: type) -> set[str]:
    names = {f.name for f in dataclasses.fields(cls)}
    for klass in cls.__mro__:
        names |= {k for k, v in vars(klass).items() if isinstance(v, cached_property)}
    return names


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_environment_caches_are_declared_fields(name: str) -> None:
    env = Environment(SCENES[name])
    assert isinstance(env.essential_cuts, tuple)
    env.cuts_of(env.reflex_vertices[0] if env.reflex_vertices else 0)
    x = env.vertices.mean(axis=0)
    for k in env.reflex_vertices:
        env.star_region_shape(k)
        env.shadow(k, env.vertices[k - 1] * 0.5 + env.vertices[(k + 1) % env.n] * 0.5)
        shadow(env, k, x)
    if env.contains_point(x):
        env.visibility_polygon(x)
        env.geodesic_distance(x, env.vertices[0])
    env.ray_exit(x, [1.0, 0.0])
    assert set(vars(env)) <= _declared(Environment), set(vars(env)) - _declared(Environment)
    with pytest.raises(dataclasses.FrozenInstanceError):
        env.eps = 1.0  # type: ignore[misc]


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_ray_pocket_is_the_shadows_pocket(name: str) -> None:
    env = Environment(SCENES[name])
    rng = np.random.default_rng(2)
    pts = probe_points(env, rng, 30)
    pts = pts[env.contains_points(pts)]
    for k in env.reflex_vertices:
        for x in pts:
            found = shadow(env, k, x)
            if found is None:
                continue
            d = env.vertices[k] - x
            pocket = ray_pocket(env, k, d / np.hypot(*d), found.side)
            assert pocket is not None
            assert (pocket.start, pocket.end) == (found.pocket.start, found.pocket.end)
            np.testing.assert_array_equal(pocket.ring, found.pocket.ring)


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_vertex_seen_by_is_vis_of_the_vertex_met(name: str) -> None:
    import shapely

    env = Environment(SCENES[name])
    rng = np.random.default_rng(3)
    pts = probe_points(env, rng, 20)
    pts = pts[env.contains_points(pts)]
    for k in env.reflex_vertices:
        vis = shapely.Polygon(visibility_polygon(env, env.vertices[k])).buffer(10 * env.eps)
        for x in pts:
            point = shapely.Point(x)
            assert vertex_seen_by(env, k, point) == bool(vis.intersects(point))
