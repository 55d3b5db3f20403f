"""Issue 15's moves on an unbounded v': merges, retries of Algorithm 1, the reason.

The polygons are shared benchmark ones where seed 0 gives an unbounded simplified v'
(found by planning the shared polygons of at most 40 vertices with seeds 0-2); the tests
skip when ../shared/polygons is absent. Plans run without a time limit, so every retry
runs and the results do not depend on the machine.
"""

from __future__ import annotations

import math
from typing import Any

import pytest
import shapely

import optim.pipeline as optim_pipeline
from proute.document import finish_document
from proute.pipeline import UNBOUNDED_REPAIR, plan, repair
from proute.repair import derived_seed
from tests.plan_checks import untimed
from tests.scenes import SCENES, shared_polygons
from tests.test_planner import check_plan

#: The merge makes this one finite (seed 0).
MERGE_FIXES = "randsimple-40-1"
#: The merge does not, a retry does (seed 0).
RETRY_FIXES = "randvon-40-3"


def _shared(name: str) -> list[list[float]]:
    found = dict(shared_polygons(max_n=40))
    if name not in found:
        pytest.skip(f"shared polygon {name} not available")
    return found[name]


def test_derived_seeds_are_deterministic_and_distinct() -> None:
    seeds = [derived_seed(7, k) for k in range(1, 6)]
    assert seeds == [derived_seed(7, k) for k in range(1, 6)]
    assert len(set(seeds)) == 5 and all(0 <= s < 2**63 for s in seeds)
    assert derived_seed(8, 1) != derived_seed(7, 1)


def test_merge_makes_an_unbounded_plan_finite() -> None:
    verts = _shared(MERGE_FIXES)
    first = plan(verts, seed=0, unbounded_repair=False)
    assert math.isinf(first.v_prime)
    merged = repair(first, rrt_retries=0)
    assert math.isfinite(merged.v_prime)
    check_plan(merged)  # tree, edges in P, coverage, representatives in R(v)
    moves = merged.extras[UNBOUNDED_REPAIR]["attempts"][0]["merges"]
    kept = [m for m in moves if m["outcome"].startswith("merged")]
    assert kept
    # the merged reflex vertices share one representative point, inside both R(v)
    at = {r.reflex_vertex: r.vertex for r in merged.route.representatives}
    u, w = kept[-1]["reflex_vertices"]
    assert at[u] == at[w]
    point = shapely.Point(merged.route.vertices[at[u]])
    for k in (u, w):
        assert merged.env.star_region_shape(k).buffer(10 * merged.env.eps).covers(point)
    # every essential cut keeps its coverage point
    assert set(merged.route.coverage) == set(first.route.coverage)


def test_retry_keeps_the_best_attempt_and_is_deterministic() -> None:
    verts = _shared(RETRY_FIXES)
    p = plan(verts, seed=0)
    again = plan(verts, seed=0)
    assert untimed(p.to_dict()) == untimed(again.to_dict())
    assert math.isfinite(p.v_prime)
    check_plan(p)
    section = p.to_dict()[UNBOUNDED_REPAIR]
    attempts = section["attempts"]
    assert len(attempts) >= 2 and attempts[0]["seed"] == 0
    assert attempts[0]["v_prime"] is None  # unbounded
    kept = attempts[section["kept"]]
    finite = [a["v_prime"] for a in attempts if a.get("v_prime") is not None]
    assert kept["v_prime"] == p.v_prime == min(finite)
    # the kept retry's seed reproduces its run (merges only where it was unbounded)
    rerun = plan(verts, seed=kept["seed"], unbounded_repair=False)
    if not kept["merges"]:
        assert rerun.v_prime == p.v_prime
        assert rerun.route.vertices.tolist() == p.route.vertices.tolist()


def test_an_unbounded_plan_says_why() -> None:
    verts = _shared(RETRY_FIXES)
    first = plan(verts, seed=0, unbounded_repair=False)
    stuck = repair(first, rrt_retries=0)  # the merge alone does not make it finite
    assert math.isinf(stuck.v_prime)
    doc = stuck.to_dict()
    why = doc["unbounded"]
    reps = doc["route"]["representatives"]
    infinite = [p for p in doc["speeds"]["pairs"] if p["speed"] is None]
    assert why["pairs_unbounded"] == len(infinite) > 0
    for row in why["pairs"]:
        i, j = row["pair"]
        assert row["reflex_vertices"] == [reps[i]["reflex_vertex"], reps[j]["reflex_vertex"]]
        u, w = row["reflex_vertices"]
        meet = stuck.env.star_region_shape(u).intersects(stuck.env.star_region_shape(w))
        assert row["star_regions_intersect"] == meet
    assert "D_ij = 0" in why["reason"] and "considered for a merge" in why["tried"]
    finished = finish_document(doc, ring=verts)
    codes = [w["code"] for w in finished["warnings"]]
    assert "unbounded_v_prime" in codes
    # a finite plan has neither
    assert "unbounded" not in plan(SCENES["comb"], seed=1).to_dict()


@pytest.mark.parametrize("name", ["comb", "spiral", "rooms_corridor", "two_rooms_corridor"])
@pytest.mark.parametrize("seed", [0, 1])
def test_finite_plans_are_those_without_the_moves(name: str, seed: int) -> None:
    with_moves = plan(SCENES[name], seed=seed)
    without = plan(SCENES[name], seed=seed, unbounded_repair=False)
    assert math.isfinite(without.v_prime)
    assert untimed(with_moves.to_dict()) == untimed(without.to_dict())


def test_refined_finite_plans_never_reach_the_moves(monkeypatch: pytest.MonkeyPatch) -> None:
    def fail(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("the moves ran on a finite plan")

    monkeypatch.setattr(optim_pipeline, "_repair_unbounded", fail)
    monkeypatch.setattr(optim_pipeline, "repair", fail)
    doc = optim_pipeline.plan_document(SCENES["rooms_corridor"], seed=1, refine_iterations=2)
    assert doc["speeds"]["bounded"] and "unbounded_repair" not in doc


def test_the_document_pipeline_repairs_an_unbounded_refined_plan() -> None:
    verts = _shared(RETRY_FIXES)
    # one refiner iteration leaves seed 0's route unbounded; a retry's route is finite
    doc = optim_pipeline.plan_document(verts, seed=0, refine_iterations=1)
    assert doc["speeds"]["bounded"] and "unbounded" not in doc
    section = doc[UNBOUNDED_REPAIR]
    assert section["kept"] >= 1 and section["attempts"][0]["v_prime"] is None
    assert [s["name"] for s in doc["stages"]][-1] == "refined"
    assert doc["seed"] == 0  # the request's seed; the kept attempt's is in the section
