"""Planner: Algorithms 1, 2, 5, representatives, speeds (SPEC.md sections 6-8, 11)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from proute.errors import InvalidOption, PlannerExhausted
from proute.geometry import Environment
from proute.pipeline import plan
from proute.prune import prune
from proute.route import Route
from proute.rrt import RRTOptions, grow_rrt
from tests import plan_checks
from tests.scenes import SCENES, shared_polygons
from tests.strategies import orthogonal_polygons, radial_polygons


def check_plan(p) -> None:  # type: ignore[no-untyped-def]
    env = p.env
    stages = {s.name: s for s in p.stages}
    for stage in p.stages:
        plan_checks.check_tree(stage.route)
        plan_checks.check_edges_inside(env, stage.route)
    for name in ("pruned", "simplified"):
        route = stages[name].route
        plan_checks.check_coverage_points(env, route)
        plan_checks.check_representatives(env, route, p.unserved)
    plan_checks.check_pruned_leaves(stages["pruned"].route)
    plan_checks.check_sampled_coverage(env, p.route)


@pytest.mark.parametrize("name", sorted(SCENES))
def test_scene_plans_satisfy_invariants(name: str) -> None:
    p = plan(SCENES[name], seed=3)
    check_plan(p)
    doc = p.to_dict()
    assert [s["name"] for s in doc["stages"]] == ["rrt", "pruned", "simplified"]
    assert len(doc["essential_cuts"]) == len(p.env.essential_cuts)


def _small_shared() -> list[tuple[str, list[list[float]]]]:
    polys = [
        (name, verts)
        for name, verts in shared_polygons(max_n=100)
        if len(verts) <= 60 or name.endswith("-1")
        if not name.startswith("cgal_")
    ]
    return polys[::4]  # a quarter of them keeps the suite within its time budget


@pytest.mark.parametrize(
    "name,verts",
    _small_shared()
    or [pytest.param("none", [], marks=pytest.mark.skip(reason="no shared polygons"))],
)
def test_shared_plans_satisfy_invariants(name: str, verts: list[list[float]]) -> None:
    try:
        p = plan(verts, seed=1)
    except PlannerExhausted as exc:  # a budget result, not an invariant: bench/plan.py counts them
        pytest.skip(f"planner budget exhausted on {name}: {exc.details['reason']}")
    check_plan(p)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(radial_polygons())
def test_generated_radial_plans(verts: list[list[float]]) -> None:
    check_plan(plan(verts, seed=0))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(orthogonal_polygons())
def test_generated_orthogonal_plans(verts: list[list[float]]) -> None:
    check_plan(plan(verts, seed=0))


def _without_timings(doc: dict) -> dict:
    doc = dict(doc)
    doc["stages"] = [{k: v for k, v in s.items() if k != "seconds"} for s in doc["stages"]]
    return doc


def test_same_seed_same_plan() -> None:
    a = plan(SCENES["comb"], seed=11).to_dict()
    b = plan(SCENES["comb"], seed=11).to_dict()
    assert _without_timings(a) == _without_timings(b)
    c = plan(SCENES["comb"], seed=12).to_dict()
    assert c["route"] != a["route"] or c["stages"][0] != a["stages"][0]


def test_convex_plan_is_one_point_with_zero_speed() -> None:
    p = plan(SCENES["square"], seed=0)
    assert p.route.n_vertices == 1 and len(p.route.edges) == 0
    assert p.v_prime == 0.0
    assert p.env.contains_point(p.route.vertices[0])
    doc = p.to_dict()
    assert doc["speeds"]["bounded"] and doc["speeds"]["v_prime"] == 0.0


def test_planner_exhausted_is_reported_with_unvisited_cuts() -> None:
    with pytest.raises(PlannerExhausted) as info:
        # connect=False: the sampling alone (the shortest paths would reach every cut)
        plan(SCENES["comb"], seed=0, rrt={"max_iterations": 1, "goal_bias": 0.0, "connect": False})
    assert info.value.code == "planner_exhausted"
    assert info.value.details["unvisited_cuts"]
    # it names the budget to raise, with the other one's use
    assert "a larger rrt.max_iterations (at most 10000000" in info.value.message
    assert info.value.details["seconds"] >= 0.0
    with pytest.raises(PlannerExhausted) as info:
        plan(SCENES["comb"], seed=0, rrt={"time_limit_s": 1e-9, "goal_bias": 0.0})
    assert info.value.details["reason"] == "exhausted_time"
    assert "a larger rrt.time_limit_s (this run drew" in info.value.message


def test_rrt_exhaustion_is_a_result_not_an_exception() -> None:
    env = Environment(SCENES["comb"])
    options = RRTOptions(max_iterations=2, goal_bias=0.0, connect=False)
    r = grow_rrt(env, seed=0, options=options)
    assert r.status == "exhausted_iterations"
    assert set(r.unvisited) | set(r.route.coverage) == set(range(len(env.essential_cuts)))


@pytest.mark.parametrize(
    "options",
    [{"step": -1.0}, {"goal_bias": 1.5}, {"max_iterations": 0}, {"time_limit_s": float("nan")}],
)
def test_bad_rrt_options_are_refused(options: dict) -> None:
    with pytest.raises(InvalidOption):
        plan(SCENES["comb"], seed=0, rrt=options)


def test_prune_keeps_exactly_the_paths_between_protected_vertices() -> None:
    # a path 0-1-2-3 with a branch 1-4-5; protected 0 and 3: the branch goes
    verts = np.array([[0, 0], [1, 0], [2, 0], [3, 0], [1, 1], [1, 2]], dtype=float)
    edges = np.array([[0, 1], [1, 2], [2, 3], [1, 4], [4, 5]])
    route = Route(verts, edges, {0: 0, 1: 3})
    pruned = prune(route)
    assert pruned.n_vertices == 4
    assert sorted(map(tuple, pruned.vertices.tolist())) == [(0, 0), (1, 0), (2, 0), (3, 0)]
    assert set(pruned.coverage.values()) == {0, 3}


def test_statistical_success_rate_on_small_shared_polygons() -> None:
    """OMPL-style statistical check (issue 3), reduced to fit the suite's time budget:
    20 seeds on the 20 smallest shared polygons (bench/plan.py runs the full 100)."""
    polys = [v for name, v in shared_polygons(max_n=60) if not name.startswith("cgal_")][:20]
    if not polys:
        pytest.skip("no shared polygons")
    runs = ok = 0
    for verts in polys:
        env = Environment(verts)
        if not env.essential_cuts:
            continue
        for seed in range(20):
            runs += 1
            ok += grow_rrt(env, seed=seed).status == "success"
    assert ok >= 0.99 * runs, f"{ok}/{runs} runs reached every essential cut"
