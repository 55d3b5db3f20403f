"""The refiner (SPEC.md section 9; issue 4): invariants, a known optimum, failures.

Invariants on every refined plan: v' never increases, every edge stays in P (shapely,
tolerance 10 eps), coverage points stay on their cuts, representatives stay in R(v), the
topology is unchanged, and the result is deterministic.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from optim import RefineOptions, refine
from proute import Environment, PlannerExhausted
from proute.pipeline import Plan, Stage, plan
from proute.route import Representative, Route
from proute.speeds import compute_speeds
from tests.scenes import environment, shared_polygons
from tests.strategies import orthogonal_polygons, radial_polygons

SCENES_TO_REFINE = ("comb", "spiral", "u_shape", "rooms_corridor", "two_rooms_corridor", "step")


def _check_invariants(before: Plan, after: Plan) -> None:
    env = before.env
    tol = 10 * env.eps
    assert after.v_prime <= before.v_prime or (
        math.isinf(before.v_prime) and math.isinf(after.v_prime)
    )
    r0, r1 = before.route, after.route
    assert np.array_equal(r0.edges, r1.edges)
    assert r0.coverage == r1.coverage
    assert r0.representatives == r1.representatives
    region = env.shape.buffer(tol)
    for seg in r1.segments():
        assert region.covers(shapely.LineString(seg)), seg
    for cid, vertex in r1.coverage.items():
        cut = shapely.LineString(env.essential_cuts[cid].segment)
        assert cut.distance(shapely.Point(r1.vertices[vertex])) <= tol
    for rep in r1.representatives:
        star = env.star_region_shape(rep.reflex_vertex).buffer(tol)
        assert star.covers(shapely.Point(r1.vertices[rep.vertex])), rep
    assert after.stages[-1].name == "refined"
    assert after.stages[-1].v_prime == after.v_prime
    report = after.extras["refinement"]
    json.dumps(after.to_dict(), allow_nan=False)  # the plan document stays valid JSON
    assert report["outer_iterations"] == len(report["inner_solves"])


def _plan_or_skip(vertices, seed: int) -> Plan:
    try:
        return plan(vertices, seed=seed)
    except PlannerExhausted:
        pytest.skip("planner exhausted")


@pytest.mark.slow
@pytest.mark.parametrize("name", SCENES_TO_REFINE)
def test_refine_scenes(name):
    before = plan(environment(name), seed=5)
    after = refine(before)
    _check_invariants(before, after)


def test_refine_lowers_v_prime_on_comb_and_spiral():
    for name in ("comb", "spiral"):
        before = plan(environment(name), seed=5)
        after = refine(before, max_iterations=10)
        assert after.v_prime < before.v_prime


@settings(
    max_examples=8,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
@given(st.one_of(radial_polygons(max_n=10), orthogonal_polygons()), st.integers(0, 100))
def test_refine_generated_polygons(vertices, seed):
    env = Environment(vertices)
    assume(env.reflex_vertices)
    try:
        before = plan(env, seed=seed)
    except PlannerExhausted:
        assume(False)
    after = refine(before, max_iterations=6)
    _check_invariants(before, after)


SHARED_NAMES = ("randsimple-20-1", "random-20-1", "simple_40_1", "randvon-40-1")


@pytest.mark.slow
def test_refine_shared_polygons():
    polygons = dict(shared_polygons(max_n=60))
    if not polygons:
        pytest.skip("shared polygons absent")
    found = [n for n in SHARED_NAMES if n in polygons]
    assert found
    for name in found:
        before = _plan_or_skip(polygons[name], seed=3)
        after = refine(before, max_iterations=8)
        _check_invariants(before, after)
        assert after.v_prime < before.v_prime, name


def test_refine_deterministic():
    before = plan(environment("spiral"), seed=2)
    a = refine(before, max_iterations=5)
    b = refine(before, max_iterations=5)
    assert np.array_equal(a.route.vertices, b.route.vertices)
    assert a.v_prime == b.v_prime
    strip = ("seconds",)
    ra = {k: v for k, v in a.extras["refinement"].items() if k not in strip}
    rb = {k: v for k, v in b.extras["refinement"].items() if k not in strip}
    assert ra == rb


def _u_shape_plan() -> Plan:
    """A route whose optimum is known: the straight segment between two fixed points.

    U-shape (tests/scenes.py): base [0,6]x[0,2], arms over x in [0,2] and [4,6]; reflex
    v5 = (2,2) and v4 = (4,2); the essential cuts are x = 2 and x = 4 below y = 2. The
    route runs from p5 = (2,1) on the cut of v5 to p4 = (4,1) on the cut of v4 through
    three free vertices below the segment. Each end point lies on its own vertex's cut
    (the boundary of R(v), empty shadow), and from every route point below the line
    through v4 and p5 the shadow of v4 is contained in the one cast from p5 (and
    symmetrically for v5), so R' of both vertices are fixed by p5, p4: D = 2 (the closest
    points are the reflex vertices themselves, |v4 - v5| = 2). Then v' = L / D is
    smallest when L is, i.e. for the straight segment: v' = |p4 - p5| / 2 = 1.
    """
    env = environment("u_shape")
    vertices = np.array([[2.0, 1.0], [2.5, 0.4], [3.0, 0.5], [3.5, 0.7], [4.0, 1.0]])
    edges = np.array([[0, 1], [1, 2], [2, 3], [3, 4]])
    cuts = env.essential_cuts
    coverage = {cid: (0 if cut.segment[0][0] == 2.0 else 4) for cid, cut in enumerate(cuts)}
    reps = tuple(
        Representative(env.essential_cuts[cid].vertex, vertex, cid)
        for cid, vertex in sorted(coverage.items())
    )
    route = Route(vertices, edges, coverage, reps)
    speeds = compute_speeds(env, route)
    return Plan(env, route, speeds, (Stage("simplified", route, speeds.v_prime, 0.0),), 0, 1.0)


def test_known_optimum_straight_segment():
    before = _u_shape_plan()
    assert before.v_prime > 1.2
    after = refine(before, slide_representatives=False)
    assert abs(after.v_prime - 1.0) <= 1e-6
    assert abs(after.route.length - 2.0) <= 1e-6
    assert np.array_equal(after.route.vertices[[0, 4]], before.route.vertices[[0, 4]])
    _check_invariants(before, after)
    # sliding the coverage points along their cuts cannot do better than v' = 1 here
    slid = refine(before, slide_representatives=True)
    assert abs(slid.v_prime - 1.0) <= 1e-6
    _check_invariants(before, slid)


def test_ipopt_failure_is_rejected_and_reported():
    before = _u_shape_plan()
    options = RefineOptions(ipopt={"max_iter": 1}, accept_inexact=False)
    after = refine(before, max_iterations=4, options=options)
    report = after.extras["refinement"]
    assert report["accepted_steps"] == 0
    assert report["outer_iterations"] == 4
    assert all(s["status"] == "Maximum_Iterations_Exceeded" for s in report["inner_solves"])
    assert all(s["reason"] == "ipopt failed" for s in report["inner_solves"])
    assert np.array_equal(after.route.vertices, before.route.vertices)
    assert after.v_prime == before.v_prime
    # the trust radius is halved after every failure
    radii = report["trust_radius_history"]
    assert np.allclose(np.array(radii[1:]) / np.array(radii[:-1]), 0.5)


def test_fixed_representatives_do_not_move():
    before = plan(environment("spiral"), seed=4)
    after = refine(before, slide_representatives=False, max_iterations=5)
    protected = sorted(before.route.protected)
    assert np.array_equal(after.route.vertices[protected], before.route.vertices[protected])
    _check_invariants(before, after)


def test_report_fields():
    after = refine(plan(environment("comb"), seed=1), max_iterations=3)
    report = after.extras["refinement"]
    for key in (
        "v_prime_before",
        "v_prime_after",
        "outer_iterations",
        "accepted_steps",
        "trust_radius_history",
        "inner_solves",
        "seconds",
        "unbounded",
        "stop_reason",
    ):
        assert key in report
    assert set(report["seconds"]) == {"geometry", "solver", "total"}
    assert after.to_dict()["refinement"] is report


def test_convex_polygon_nothing_to_refine():
    before = plan(environment("square"), seed=0)
    after = refine(before)
    assert after.v_prime == 0.0
    assert after.extras["refinement"]["outer_iterations"] == 0


def test_cut_crossing():
    from optim.refine import _cut_crossing

    env = environment("u_shape")  # its two cuts are parallel (x = 2 and x = 4)
    assert _cut_crossing(env, 0, 1) is None


@pytest.mark.slow
def test_collapse_reaches_zero_on_crossing_cuts():
    """Two coverage points on crossing cuts: the polish collapses the edge, v' = 0 exactly.

    Without it the trust region stops at v' ~ 2e-7 (smoothed norms flatten near 0).
    """
    polygons = dict(shared_polygons(max_n=10))
    name = "cgal_vis2_test_simple_polygon_17"
    if name not in polygons:
        pytest.skip("shared polygons absent")
    before = plan(polygons[name], seed=0)
    # with exact-checked inexact ipopt iterates the trust region itself reaches 0 here,
    # and stops there; without them it is the polish that gets there
    default = refine(before)
    _check_invariants(before, default)
    assert default.v_prime == 0.0
    assert default.extras["refinement"]["stop_reason"] == "v' is 0"
    former = {"accept_inexact": False, "ipopt": {"max_iter": 300}}  # the issue-4 settings
    after = refine(before, options=RefineOptions(**former))
    _check_invariants(before, after)
    assert after.v_prime == 0.0
    assert after.extras["refinement"]["collapse"]["accepted"]
    off = refine(before, options=RefineOptions(collapse_length=0.0, **former))
    assert 0.0 < off.v_prime < 1e-5
