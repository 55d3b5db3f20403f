"""The RRT's compiled inner steps equal their numpy forms (proute.rrt, issue 6's kernels).

``ValidityChecker.blocked_at`` against ``blocked_at_reference``, ``_first_cut_crossing``
against ``_first_cut_crossing_reference`` and ``_nearest_from`` against the numpy scan it
replaced, with exact equality (the kernels do the same float operations), on segments
from interior points, vertices and boundary points, short and long, along walls and
through reflex vertices, on the scenes and generated polygons.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from proute.geometry import Environment
from proute.rrt import (
    ValidityChecker,
    _first_cut_crossing,
    _first_cut_crossing_reference,
    _nearest_from,
    _Tree,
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
