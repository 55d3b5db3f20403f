"""The pruned pair table against the full one (issue 15; SPEC.md section 7).

The pruned evaluation must give the same v', the same worst pair, the same unbounded
pairs and the same largest finite v'_ij as the full table, and its bounds must hold:
every shadow cast from a point of the route lies in the tree-wide superset U_v.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from proute import PlannerExhausted
from proute.geometry import Environment
from proute.geometry.geodesic import _arc_contains
from proute.geometry.shadows import shadow
from proute.pipeline import plan
from proute.speeds import compute_speeds, tree_shadow_bounds
from tests.scenes import SCENES, shared_polygons
from tests.strategies import orthogonal_polygons, radial_polygons


def _finite_max(report) -> float:  # type: ignore[no-untyped-def]
    return max((p.speed for p in report.pairs if math.isfinite(p.speed)), default=0.0)


def _unbounded(report) -> set[tuple[int, int]]:  # type: ignore[no-untyped-def]
    return {(p.i, p.j) for p in report.pairs if math.isinf(p.speed)}


def _compare(env: Environment, route, fraction: float = 1.0) -> None:  # type: ignore[no-untyped-def]
    full = compute_speeds(env, route, prune=False)
    pruned = compute_speeds(env, route, prune=True, evaluate_above=fraction)
    assert pruned.v_prime == full.v_prime
    assert pruned.worst_pair == full.worst_pair
    assert _unbounded(pruned) == _unbounded(full)
    assert _finite_max(pruned) == _finite_max(full)
    assert pruned.table_size == len(full.pairs)
    # every evaluated row is the full table's row; every row left out is below threshold
    rows = {(p.i, p.j): p for p in full.pairs}
    for p in pruned.pairs:
        assert p == rows[(p.i, p.j)]
    evaluated = {(p.i, p.j) for p in pruned.pairs}
    for key, p in rows.items():
        if key not in evaluated:
            assert p.speed < fraction * _finite_max(full)
    doc = pruned.to_dict()
    assert doc["pairs_evaluated"] == len(pruned.pairs)
    assert doc["pairs_in_table"] == len(full.pairs)


def _plan_or_skip(vertices, seed: int):  # type: ignore[no-untyped-def]
    try:
        return plan(vertices, seed=seed)
    except PlannerExhausted:
        pytest.skip("planner budget exhausted")


@pytest.mark.parametrize("name", sorted(SCENES))
def test_pruned_table_matches_full_table_on_scenes(name: str) -> None:
    p = _plan_or_skip(SCENES[name], seed=2)
    for stage in p.stages[1:]:
        _compare(p.env, stage.route)
    _compare(p.env, p.route, fraction=0.5)


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(radial_polygons(min_n=6, max_n=16), orthogonal_polygons()), st.integers(0, 50))
def test_pruned_table_matches_full_table_on_generated_polygons(vertices, seed: int) -> None:  # type: ignore[no-untyped-def]
    try:
        p = plan(vertices, seed=seed)
    except PlannerExhausted:
        return
    _compare(p.env, p.route)


def _shared(min_n: int, max_n: int) -> list[tuple[str, list[list[float]]]]:
    return [(n, v) for n, v in shared_polygons(max_n=max_n) if len(v) >= min_n][:4]


@pytest.mark.parametrize(
    ("name", "vertices"),
    _shared(40, 90)
    or [pytest.param("none", [], marks=pytest.mark.skip(reason="no shared polygons"))],
)
def test_pruned_table_matches_full_table_on_shared_polygons(name: str, vertices) -> None:  # type: ignore[no-untyped-def]
    p = _plan_or_skip(vertices, seed=1)
    _compare(p.env, p.route)


@pytest.mark.parametrize("name", ["comb", "spiral", "rooms_corridor", "two_rooms_corridor"])
def test_tree_bounds_hold_every_shadow_of_the_route(name: str) -> None:
    """Dense samples of the route: each non-empty A_v(x) lies in a pocket of U_v."""
    p = _plan_or_skip(SCENES[name], seed=5)
    env, route = p.env, p.route
    reflex = sorted({r.reflex_vertex for r in route.representatives})
    bounds = tree_shadow_bounds(env, route, reflex)
    perimeter = env.perimeter
    samples = [route.vertices]
    for a, b in route.segments():
        t = np.linspace(0.0, 1.0, 25)[:, None]
        samples.append(a + t * (b - a))
    points = np.vstack(samples)
    tol = 1e-9 * perimeter
    checked = 0
    for k in reflex:
        for x in points:
            s = shadow(env, k, x)
            if s is None:
                continue
            checked += 1
            inside = any(
                _arc_contains(u.start, u.end, s.pocket.start, perimeter, tol)
                and _arc_contains(u.start, u.end, s.pocket.end, perimeter, tol)
                and (s.pocket.end - s.pocket.start) % perimeter
                <= (u.end - u.start) % perimeter + tol
                for u in bounds[k]
            )
            assert inside, f"A_{k}({x.tolist()}) is not inside U_{k}"
    assert checked > 0


def test_unbounded_reason_names_the_pair_and_its_reflex_vertices() -> None:
    """A forced D_ij = 0: the document says which pair and which reflex vertices."""
    from proute.speeds import PairSpeed, SpeedReport

    rows = (PairSpeed(0, 1, 2.0, 0.0, math.inf), PairSpeed(0, 2, 1.0, 1.0, 1.0))
    doc = SpeedReport(math.inf, 1.0, (0, 1), rows, worst_reflex=(7, 12)).to_dict()
    assert doc["worst_reflex_vertices"] == [7, 12]
    assert "pair (0, 1) (reflex vertices 7 and 12)" in doc["unbounded_reason"]
    assert "1 unbounded pair(s)" in doc["unbounded_reason"]


def test_worst_reflex_vertices_are_those_of_the_worst_pair() -> None:
    p = plan(SCENES["comb"], seed=0)
    i, j = p.speeds.worst_pair
    reps = p.route.representatives
    assert p.speeds.worst_reflex == (reps[i].reflex_vertex, reps[j].reflex_vertex)
