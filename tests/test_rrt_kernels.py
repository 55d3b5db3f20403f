"""The RRT's compiled inner steps equal their numpy forms (proute.rrt, issue 6's kernels).

``ValidityChecker.blocked_at`` against ``blocked_at_reference``, ``_first_cut_crossing``
against ``_first_cut_crossing_reference`` and ``_nearest_from`` against the numpy scan it
replaced; the compiled clearance against the KD-tree query, ``_py_hypot`` against
``math.hypot``, and grow_rrt's compiled block loop against its Python loop (issue 15),
with exact equality (the kernels do the same float operations), on segments
from interior points, vertices and boundary points, short and long, along walls and
through reflex vertices, on the scenes and generated polygons.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from proute import rrt
from proute.geometry import Environment
from proute.rrt import (
    RRTOptions,
    ValidityChecker,
    _first_cut_crossing,
    _first_cut_crossing_reference,
    _nearest_from,
    _py_hypot,
    _Tree,
    grow_rrt,
)
from tests.scenes import SCENE_NAMES, SCENES, probe_points
from tests.strategies import simple_polygons


def _segments(env: Environment, rng: np.random.Generator, k: int) -> list[tuple]:
    pts = probe_points(env, rng, 40)
    inside = pts[env.contains_points(pts)]
    out = []
    for _ in range(k):
        a = inside[rng.integers(len(inside))]
        b = pts[rng.integers(len(pts))] if rng.random() < 0.5 else inside[rng.integers(len(inside))]
        if rng.random() < 0.3:  # a short step, as the RRT takes
            b = a + (b - a) * rng.uniform(0.01, 0.2)
        if np.hypot(*(b - a)) > env.eps:  # the RRT never steps shorter than eps
            out.append((a, b))
    return out


def _check(env: Environment, rng: np.random.Generator, k: int) -> None:
    checker = ValidityChecker(env)
    cuts = env.cuts
    cut_a = np.array([c.segment[0] for c in cuts]).reshape(-1, 2)
    cut_b = np.array([c.segment[1] for c in cuts]).reshape(-1, 2)
    tol = 1e3 * env.eps
    for a, b in _segments(env, rng, k):
        clearance = checker.clearance(a) if rng.random() < 0.5 else 0.0
        assert checker.blocked_at(a, b, clearance) == checker.blocked_at_reference(a, b, clearance)
        if len(cuts):
            got = _first_cut_crossing(a, b, cut_a, cut_b, tol)
            want = _first_cut_crossing_reference(a, b, cut_a, cut_b, tol)
            assert (got is None) == (want is None)
            if got is not None:
                assert got[1] == want[1]
                np.testing.assert_array_equal(got[0], want[0])


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_rrt_kernels_match_numpy_on_the_scenes(name: str) -> None:
    _check(Environment(SCENES[name]), np.random.default_rng(3), 400)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(vertices=simple_polygons(), seed=st.integers(0, 2**32 - 1))
def test_rrt_kernels_match_numpy_on_generated_polygons(
    vertices: list[list[float]], seed: int
) -> None:
    _check(Environment(vertices), np.random.default_rng(seed), 60)


def test_tail_scan_is_the_numpy_scan() -> None:
    rng = np.random.default_rng(0)
    tree = _Tree.with_capacity(8)
    tree.add(np.zeros(2), -1, 0.0)
    for _ in range(299):
        tree.add(rng.random(2), 0, 0.0)
    for kd_size in (1, 50, 299, 301):
        for _ in range(50):
            x = rng.random(2)
            best, best_d = int(rng.integers(kd_size)), float(rng.uniform(0.0, 0.5))
            want = best
            if tree.size > kd_size:
                tail = tree.points[kd_size : tree.size] - x
                d2 = np.einsum("ij,ij->i", tail, tail)
                j = int(np.argmin(d2))
                if d2[j] < best_d * best_d:
                    want = kd_size + j
            assert _nearest_from(best, best_d, kd_size, tree, x) == want


def test_compiled_hypot_is_pythons() -> None:
    """_py_hypot (the compiled steps' distance) equals math.hypot bit for bit."""
    rng = np.random.default_rng(5)
    for scale in (1e-300, 1e-9, 1.0, 7.3, 1e6, 1e300):
        xs = rng.normal(size=4000) * scale
        ys = rng.normal(size=4000) * scale * rng.uniform(0.0, 2.0, size=4000)
        ys[:50] = 0.0
        for x, y in zip(xs.tolist(), ys.tolist(), strict=True):
            assert _py_hypot(x, y) == math.hypot(x, y)
    for x, y in ((0.0, 0.0), (math.inf, math.nan), (math.nan, 1.0), (5e-324, 5e-324)):
        got, want = _py_hypot(x, y), math.hypot(x, y)
        assert got == want or (math.isnan(got) and math.isnan(want))


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_compiled_clearance_is_the_kd_tree_query(name: str) -> None:
    env = Environment(SCENES[name])
    checker = ValidityChecker(env)
    rng = np.random.default_rng(7)
    lo, hi = np.array(env.bounds[:2]), np.array(env.bounds[2:])
    points = np.vstack(
        [lo - 0.1 * (hi - lo) + rng.random((300, 2)) * 1.2 * (hi - lo), env.vertices]
    )
    for p in points:
        assert checker.clearance(p) == checker.clearance_reference(p)


def _tree_bytes(env: Environment, seed: int, options: RRTOptions) -> tuple:
    r = grow_rrt(env, seed=seed, options=options)
    route = r.route
    return (
        r.status,
        r.iterations,
        route.vertices.tobytes(),
        np.asarray(route.edges).tobytes(),
        list(route.coverage.items()),
    )


@pytest.mark.parametrize("name", [n for n in SCENE_NAMES if Environment(SCENES[n]).essential_cuts])
@pytest.mark.parametrize(
    "options",
    [
        RRTOptions(max_iterations=3000),
        RRTOptions(goal_bias=0.0, max_iterations=3000),
        RRTOptions(truncate=True, max_iterations=3000),
    ],
    ids=["default", "paper", "truncate"],
)
def test_compiled_block_loop_grows_the_python_loops_tree(
    name: str, options: RRTOptions, monkeypatch: pytest.MonkeyPatch
) -> None:
    """grow_rrt with _grow_block equals its all-Python loop (same vertices, same order)."""
    env = Environment(SCENES[name])
    for seed in range(2):
        compiled = _tree_bytes(env, seed, options)
        monkeypatch.setattr(rrt, "COMPILED_STEPS", False)
        python = _tree_bytes(env, seed, options)
        monkeypatch.setattr(rrt, "COMPILED_STEPS", True)
        assert compiled == python


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(vertices=simple_polygons(), seed=st.integers(0, 2**32 - 1))
def test_compiled_block_loop_on_generated_polygons(vertices: list[list[float]], seed: int) -> None:
    env = Environment(vertices)
    if not env.essential_cuts:
        return
    options = RRTOptions(max_iterations=2000, truncate=bool(seed % 2))
    compiled = _tree_bytes(env, seed, options)
    rrt.COMPILED_STEPS = False
    try:
        python = _tree_bytes(env, seed, options)
    finally:
        rrt.COMPILED_STEPS = True
    assert compiled == python
