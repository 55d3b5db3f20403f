"""The whole-plan time budget (issue 15): a plan out of budget is a valid plan.

The clock of :mod:`proute.pipeline` is driven by the test (no timing asserts): a fake
clock jumps past the budget inside a stage, so the run is deterministic.
"""

from __future__ import annotations

import numpy as np
import pytest

import proute.pipeline as pipeline
from optim import refine
from proute.pipeline import BUDGET_EXHAUSTED, plan
from proute.speeds import compute_speeds
from service.schemas import DEFAULT_PLAN_TIME_LIMIT_S, PlanRequest
from tests import plan_checks
from tests.scenes import SCENES
from tests.test_planner import check_plan


class _FakeClock:
    """A clock that advances only when told (``jump``) and by 1 ms per reading."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        self.now += 1e-3
        return self.now

    def jump(self, seconds: float) -> None:
        self.now += seconds


def _exhausted_after_prune(monkeypatch: pytest.MonkeyPatch, name: str, seed: int) -> pipeline.Plan:
    clock = _FakeClock()
    monkeypatch.setattr(pipeline, "_clock", clock)
    real_prune = pipeline.prune

    def slow_prune(route):  # type: ignore[no-untyped-def]
        clock.jump(100.0)  # the budget runs out while the pruned stage runs
        return real_prune(route)

    monkeypatch.setattr(pipeline, "prune", slow_prune)
    return plan(SCENES[name], seed=seed, time_limit_s=10.0)


@pytest.mark.parametrize("name", ["comb", "spiral", "rooms_corridor"])
def test_budget_exhausted_plan_is_a_valid_plan(monkeypatch: pytest.MonkeyPatch, name: str) -> None:
    p = _exhausted_after_prune(monkeypatch, name, seed=3)
    status = {s.name: s.status for s in p.stages}
    assert status == {"rrt": "done", "pruned": "done", "simplified": BUDGET_EXHAUSTED}
    assert p.budget_exhausted
    check_plan(p)  # tree, inside P, coverage points, representatives, sampled coverage
    # the route is the pruned one, with its exact speeds
    stages = {s.name: s for s in p.stages}
    assert p.route is stages["pruned"].route
    again = compute_speeds(p.env, p.route, intruder_speed=p.intruder_speed, unserved=p.unserved)
    assert again.v_prime == p.v_prime
    doc = p.to_dict()
    assert [s["status"] for s in doc["stages"]] == ["done", "done", BUDGET_EXHAUSTED]


def test_refine_without_time_left_keeps_the_route_and_says_so() -> None:
    before = plan(SCENES["comb"], seed=1)
    after = refine(before, time_limit_s=0.0)
    stage = after.stages[-1]
    assert stage.name == "refined"
    assert stage.status == BUDGET_EXHAUSTED
    assert after.extras["refinement"]["stop_reason"] == "time limit"
    assert not after.extras["refinement"]["converged"]
    assert np.array_equal(after.route.vertices, before.route.vertices)
    assert after.v_prime == before.v_prime
    plan_checks.check_edges_inside(after.env, after.route)
    plan_checks.check_coverage_points(after.env, after.route)


def test_a_plan_within_budget_reports_every_stage_done() -> None:
    p = plan(SCENES["comb"], seed=1, time_limit_s=3600.0)
    assert [s.status for s in p.stages] == ["done"] * 3
    assert not p.budget_exhausted


def test_whole_plan_budget_and_stage_overrides() -> None:
    square = [[0, 0], [1, 0], [1, 1], [0, 1]]
    assert PlanRequest(polygon=square).time_budget_s() == DEFAULT_PLAN_TIME_LIMIT_S
    assert PlanRequest(polygon=square, time_limit_s=5.0).time_budget_s() == 5.0
    # a stage limit with the total: the total binds (the stage limit is an override)
    both = PlanRequest.model_validate(
        {"polygon": square, "time_limit_s": 5.0, "refine": {"time_limit_s": 100.0}}
    )
    assert both.time_budget_s() == 5.0
    # a request written before time_limit_s: its stage limits keep their meaning
    legacy = PlanRequest.model_validate({"polygon": square, "refine": {"time_limit_s": 100.0}})
    assert legacy.legacy_budget()
    assert legacy.time_budget_s() == 20.0 + 100.0
    with pytest.raises(ValueError, match="time_limit_s"):
        PlanRequest.model_validate({"polygon": square, "time_limit_s": 0})
