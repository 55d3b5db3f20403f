"""The margin rule of Algorithm 4 (issue 13): no chattering, no frozen guard, recovery.

The reproducer ``data/tracking_chatter.json`` is the independent adversary's recording of
issue 13 (polygon, the plan document POST /plan returned, dt, v' and the 401 intruder
points); the HTTP form of the same replay is in tests/service/test_service_track_margin.py.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from proute.errors import NoFeasibleStart, PlannerExhausted
from proute.geometry import Environment
from proute.pipeline import plan
from proute.route import Route
from proute.simulate import Navigator, random_point
from proute.tracking import (
    DEFAULT_RULE,
    STATE_VERSION,
    TrackingContext,
    start_tracking,
    track_step,
)
from tests.scenes import SCENES
from tests.strategies import orthogonal_polygons, radial_polygons

REPRO = Path(__file__).parent / "data" / "tracking_chatter.json"


@pytest.fixture(scope="module")
def chatter() -> tuple[dict, TrackingContext]:
    data = json.loads(REPRO.read_text())
    return data, TrackingContext.from_document(data["plan"])


def _replay(data: dict, ctx: TrackingContext, speed: float, rule: str = DEFAULT_RULE) -> list:
    r = start_tracking(ctx, data["intruder"][0], guard_speed=speed)
    out = [r]
    for x in data["intruder"][1:]:
        out.append(track_step(ctx, out[-1].state, x, dt=data["dt"], guard_speed=speed, rule=rule))
    return out


@pytest.mark.parametrize("factor", [1.0, 2.0, 10.0])
def test_reproducer_keeps_line_of_sight(chatter: tuple, factor: float) -> None:
    data, ctx = chatter
    assert DEFAULT_RULE == "margin"
    steps = _replay(data, ctx, data["guard_speed"] * factor)
    assert len(steps) == 401
    assert all(r.visible for r in steps)
    assert not any(r.recovering for r in steps)
    cap = data["guard_speed"] * factor * data["dt"] * (1 + 1e-9)
    assert all(r.moved <= cap for r in steps)


def test_reproducer_breaks_the_previous_rule(chatter: tuple) -> None:
    """The recording does defeat the urgent rule (so the test above can fail)."""
    data, ctx = chatter
    steps = _replay(data, ctx, data["guard_speed"], rule="urgent")
    lost = [k for k, r in enumerate(steps) if not r.visible]
    assert lost and lost[0] == 158
    # and the urgent guard chattered: period two, between two points of one edge
    guards = [r.guard for r in steps[170:180]]
    assert guards[0] == guards[2] == guards[4] != guards[1] == guards[3]


def _two_cycle(guards: list[tuple[float, float]]) -> bool:
    return any(
        guards[k] == guards[k + 2] and guards[k] != guards[k + 1] for k in range(len(guards) - 2)
    )


def _plan_context(vertices: list, seed: int) -> TrackingContext:
    """The plan's context; a plan whose RRT ran out of budget is no example (assume)."""
    try:
        return TrackingContext.from_plan(plan(vertices, seed=seed))
    except PlannerExhausted:
        assume(False)
        raise


def _walk_path(ctx: TrackingContext, rng: np.random.Generator, steps: int) -> list[np.ndarray]:
    """An intruder path of random waypoints at v_I (0.05 s steps), geodesic legs."""
    nav = Navigator(ctx.env)
    x = random_point(ctx.env, rng)
    out = [x]
    path = nav.path(x, random_point(ctx.env, rng))
    budget_step = 0.05 * ctx.intruder_speed * (1 - 1e-9)
    while len(out) < steps:
        budget = budget_step
        while budget > 0:
            if len(path) < 2:
                path = nav.path(x, random_point(ctx.env, rng))
                if len(path) < 2:
                    break
            seg = path[1] - x
            norm = float(np.hypot(*seg))
            if norm <= budget:
                x, path, budget = path[1], path[1:], budget - norm
            else:
                x, budget = x + seg / norm * budget, 0.0
        out.append(np.array(x))
    return out


@settings(
    max_examples=15,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
@given(
    vertices=st.one_of(radial_polygons(min_n=6, max_n=14), orthogonal_polygons()),
    seed=st.integers(0, 3),
    factor=st.sampled_from([0.3, 1.0, 3.0]),
    data=st.data(),
)
def test_still_intruder_never_makes_the_guard_oscillate(
    vertices: list, seed: int, factor: float, data: st.DataObject
) -> None:
    """Phi only rises while the intruder stands still, so no position repeats (issue 13)."""
    ctx = _plan_context(vertices, seed)
    assume(ctx.pairs and math.isfinite(ctx.v_prime) and ctx.v_prime > 0)
    rng = np.random.default_rng(data.draw(st.integers(0, 2**16)))
    path = _walk_path(ctx, rng, 40)
    speed = factor * ctx.v_prime
    try:
        r = start_tracking(ctx, path[0], guard_speed=speed)
    except NoFeasibleStart:
        r = None
    assume(r is not None)
    assert r is not None
    for x in path[1:]:  # walk at v_I, then stand still for 10 steps
        r = track_step(ctx, r.state, x, dt=0.05, guard_speed=speed)
    x = path[-1]
    guards = []
    for _ in range(10):
        r = track_step(ctx, r.state, x, dt=0.05, guard_speed=speed)
        guards.append(r.guard)
    assert not _two_cycle(guards)


@settings(
    max_examples=12,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
@given(
    vertices=st.one_of(radial_polygons(min_n=8, max_n=16), orthogonal_polygons()),
    seed=st.integers(0, 3),
)
def test_a_guard_without_sight_always_moves(vertices: list, seed: int) -> None:
    """While LOS is lost, the guard travels (recovering) in every window of 100 steps."""
    ctx = _plan_context(vertices, seed)
    assume(ctx.pairs and math.isfinite(ctx.v_prime) and ctx.v_prime > 0)
    rng = np.random.default_rng(seed)
    path = _walk_path(ctx, rng, 400)
    speed = 0.2 * ctx.v_prime  # well below v': LOS may be lost
    try:
        r = start_tracking(ctx, path[0], guard_speed=10 * ctx.v_prime)
    except NoFeasibleStart:
        r = None
    assume(r is not None)
    assert r is not None
    lost_run, travel = 0, 0.0
    for x in path[1:]:
        r = track_step(ctx, r.state, x, dt=0.05, guard_speed=speed)
        if r.visible:
            lost_run, travel = 0, 0.0
            continue
        lost_run += 1
        travel += r.moved
        if lost_run >= 100:
            assert travel > 0.0
            lost_run, travel = 0, 0.0


def _comb_with_dangling_leaf() -> tuple[TrackingContext, int]:
    """The comb's plan plus one extra leaf edge that no pair path uses."""
    p = plan(SCENES["comb"], seed=1)
    route = p.route
    env = p.env
    base = int(np.argmax(route.degrees))
    # a short stub from a branching vertex, straight down, inside P
    stub = route.vertices[base] + np.array([0.0, -0.3])
    assert env.segment_in_polygon(route.vertices[base], stub)
    vertices = np.vstack([route.vertices, stub])
    edges = np.vstack([route.edges, [[base, len(vertices) - 1]]])
    grown = Route(vertices, edges, route.coverage, route.representatives)
    ctx = TrackingContext.build(env, grown, p.v_prime, p.intruder_speed)
    leaf = len(edges) - 1
    assert not ctx.edge_pairs[leaf]
    return ctx, leaf


def test_a_guard_off_every_pair_path_moves_toward_them() -> None:
    """Issue 13's frozen guard: a start on a pair-free leaf edge used to never move."""
    ctx, leaf = _comb_with_dangling_leaf()
    b = int(ctx.route.edges[leaf][1])
    t_far = 1.0 if b == ctx.route.n_vertices - 1 else 0.0  # the stub's free end
    x = np.asarray(ctx.point(leaf, t_far)) + np.array([0.0, 0.05])
    assert ctx.contains(x)
    state = {
        "version": STATE_VERSION,
        "fingerprint": ctx.fingerprint,
        "edge": leaf,
        "t": t_far,
        "intruder": x.tolist(),
        "active": None,
        "step": 0,
    }
    speed = max(ctx.v_prime, 1.0)
    moved = 0.0
    for _ in range(30):
        r = track_step(ctx, state, x, dt=0.05, guard_speed=speed)
        moved += r.moved
        state = r.state
    assert moved > 0.0
    edge, t = state["edge"], state["t"]
    on_pairs = bool(ctx.edge_pairs[edge]) or (edge == leaf and t == 1.0 - t_far)
    assert on_pairs


def test_starts_avoid_pair_free_edges() -> None:
    ctx, leaf = _comb_with_dangling_leaf()
    rng = np.random.default_rng(3)
    for _ in range(10):
        x = random_point(ctx.env, rng)
        try:
            r = start_tracking(ctx, x)
        except NoFeasibleStart:
            continue
        if r.state["edge"] == leaf:
            length = float(ctx.route.edge_lengths[leaf])
            t = r.state["t"]
            assert min(t, 1 - t) * length <= ctx.env.eps  # only its end on the pair paths


def test_recovery_brings_line_of_sight_back() -> None:
    """A guard placed where it does not see a still intruder walks to a route point that
    does, saying ``recovering`` until then."""
    p = plan(SCENES["comb"], seed=1)
    ctx = TrackingContext.from_plan(p)
    env = Environment(SCENES["comb"])
    rng = np.random.default_rng(0)
    for _ in range(200):  # an intruder and a route point that do not see each other
        x = random_point(env, rng)
        edge = int(rng.integers(len(ctx.route.edges)))
        t = float(rng.uniform())
        if not ctx.sees(ctx.point(edge, t), x):
            break
    else:
        pytest.fail("no hidden (route point, intruder) pair found")
    state = {
        "version": STATE_VERSION,
        "fingerprint": ctx.fingerprint,
        "edge": edge,
        "t": t,
        "intruder": x.tolist(),
        "active": None,
        "step": 0,
    }
    speed = max(ctx.v_prime, 1.0)
    results = []
    for _ in range(400):
        r = track_step(ctx, state, x, dt=0.05, guard_speed=speed)
        results.append(r)
        state = r.state
        if r.visible:
            break
    assert results[-1].visible
    assert all(r.recovering for r in results if not r.visible)
    assert all(r.moved > 0 for r in results)
    assert "recovering" in results[-1].to_dict()
