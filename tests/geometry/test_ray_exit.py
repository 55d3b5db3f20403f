"""The compiled cut machinery equals its numpy forms (issue 15).

``RayShooter.shoot`` (what ``Environment.ray_exit`` and the cuts use) against
``predicates.ray_exit_reference`` (the numpy form it replaced), with exact equality of
the end point and its boundary location, on every edge-extension ray with both stop
sides and none, and on rays in random directions from interior points and vertices; the
chain kernels of ``environment.py`` against their numpy forms. Polygons: the scenes, a
comb (long collinear wall runs: the case that was O(n^3)), generated polygons (simple,
orthogonal with collinear vertices, near-degenerate) and the shared polygons up to 300
vertices (the numpy reference is slow beyond).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from proute import Environment
from proute.geometry import cuts as environment_module
from proute.geometry import predicates
from proute.geometry.predicates import ray_exit_reference
from tests.scenes import SCENE_NAMES, SCENES, shared_polygons
from tests.strategies import (
    near_degenerate_polygons,
    orthogonal_polygons,
    simple_polygons,
    with_collinear_vertices,
)


def _comb(teeth: int) -> list[list[float]]:
    """Teeth [3i, 3i + 1] x [2, 7] on a base [0, 3 teeth - 2] x [0, 2] (CCW)."""
    out = [[0.0, 0.0], [3.0 * teeth - 2.0, 0.0]]
    for i in reversed(range(teeth)):
        x0 = 3.0 * i
        if i != teeth - 1:
            out.append([x0 + 1.0, 2.0])
        out += [[x0 + 1.0, 7.0], [x0, 7.0]]
        if i != 0:
            out.append([x0, 2.0])
    return out


def _same(got: tuple[np.ndarray, float] | None, want: tuple[np.ndarray, float] | None) -> None:
    assert (got is None) == (want is None)
    if got is not None and want is not None:
        np.testing.assert_array_equal(got[0], want[0])
        assert got[1] == want[1]


def _check_rays(vertices: list[list[float]], seed: int, random_rays: int = 20) -> None:
    env = Environment(vertices)
    args = (env.starts, env.ends, env.eps, env.diam)
    rays = []
    for k in env.reflex_vertices:
        v = env.vertices[k]
        rays += [(v, v - env.vertices[k - 1]), (v, v - env.vertices[(k + 1) % env.n])]
    rng = np.random.default_rng(seed)
    lo, hi = np.array(env.bounds[:2]), np.array(env.bounds[2:])
    pts = lo + rng.random((4 * random_rays, 2)) * (hi - lo)
    pts = np.vstack([pts[env.contains_points(pts)], env.vertices])
    for _ in range(random_rays):
        angle = rng.uniform(0.0, 2.0 * np.pi)
        rays.append((pts[rng.integers(len(pts))], np.array([np.cos(angle), np.sin(angle)])))
    for origin, direction in rays:
        for side in (1, -1, 0):
            _same(
                env.ray_exit(origin, direction, side),
                ray_exit_reference(origin, direction, *args, side),
            )
    # the batched pass (the cuts' path) answers as the single rays do
    origins = np.array([o for o, _ in rays for _ in range(3)])
    directions = np.array([d for _, d in rays for _ in range(3)])
    sides = np.tile([1, -1, 0], len(rays))
    points, wheres, ends = env.ray_exits(origins, directions, sides)
    for i, (o, d, side) in enumerate(zip(origins, directions, sides, strict=True)):
        _same((points[i], float(wheres[i])) if ends[i] else None, env.ray_exit(o, d, int(side)))


def _check_chains(vertices: list[list[float]]) -> None:
    env = Environment(vertices)
    cuts = env.cuts
    for cut in cuts:
        for start, end in ((cut.pocket.start, cut.pocket.end), (cut.pocket.end, cut.pocket.start)):
            length = env.chain_length(start, end)
            offsets = (env.cumulative[:-1] - start) % env.perimeter
            inner = np.nonzero((offsets > env.eps) & (offsets < length - env.eps))[0]
            np.testing.assert_array_equal(
                env._chain_inner(start, length), inner[np.argsort(offsets[inner])]
            )
    if cuts:
        starts = np.array([c.pocket.start for c in cuts])
        ends = np.array([c.pocket.end for c in cuts])
        outer_s = np.array([chain[0] for chain in env._cut_chains])
        outer_e = np.array([chain[1] for chain in env._cut_chains])
        inc = environment_module._chain_inclusion(
            outer_s, outer_e, starts, ends, env.perimeter, env.eps
        )
        equal = inc & inc.T
        strict = inc & ~equal
        np.fill_diagonal(strict, False)
        idx = np.arange(len(cuts))
        want = strict.any(axis=1) | (equal & (idx[None, :] < idx[:, None])).any(axis=1)
        got = environment_module._dominated_kernel(
            outer_s, outer_e, starts, ends, env.perimeter, env.eps
        )
        np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_rays_and_chains_on_the_scenes(name: str) -> None:
    _check_rays(SCENES[name], 0)
    _check_chains(SCENES[name])


def test_the_batched_dot_products_are_numpys_here() -> None:
    # where they are not, shoot_many shoots one ray at a time (same answers, slower)
    assert predicates.blas_dots_reproduced()


def test_vertex_within_agrees_with_the_nearest_vertex_scan() -> None:
    env = Environment(_comb(25))
    rng = np.random.default_rng(3)
    at_vertices = env.cumulative[:-1]
    probes = (
        np.concatenate(
            [
                at_vertices,
                at_vertices + env.eps * rng.uniform(-2, 2, env.n),
                rng.uniform(0, env.perimeter, 200),
            ]
        )
        % env.perimeter
    )
    for s in probes.tolist():
        want = environment_module._nearest_vertex_kernel(env.cumulative, s, env.perimeter)
        got = environment_module._vertex_within_kernel(env.cumulative, s, env.perimeter, env.eps)
        assert (got[1] <= env.eps) == (want[1] <= env.eps)
        if want[1] <= env.eps:
            assert got == want


def test_comb_rays_along_the_collinear_base() -> None:
    _check_rays(_comb(25), 1)
    _check_chains(_comb(25))


SHARED = list(shared_polygons(max_n=300))


@pytest.mark.parametrize("case", SHARED or [None], ids=[n for n, _ in SHARED] or ["absent"])
def test_rays_on_the_shared_polygons(case: tuple[str, list[list[float]]] | None) -> None:
    if case is None:
        pytest.skip("../shared/polygons is absent")
    _check_rays(case[1], 2, random_rays=5)
    _check_chains(case[1])


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    vertices=st.one_of(
        simple_polygons(),
        orthogonal_polygons(),
        with_collinear_vertices(orthogonal_polygons()),
        with_collinear_vertices(simple_polygons()),
        near_degenerate_polygons(),
    ),
    seed=st.integers(0, 2**32 - 1),
)
@pytest.mark.slow
def test_rays_and_chains_on_generated_polygons(vertices: list[list[float]], seed: int) -> None:
    _check_rays(vertices, seed)
    _check_chains(vertices)
