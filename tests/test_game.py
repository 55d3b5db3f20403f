"""Tests of the discretised pursuit game (issue 8): speeds, bounds, monotonicity, policy."""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from proute import Environment
from proute.game import GamePolicy, attach_game, build_grid, game_speed, safe_set
from proute.game.grid import PointSites, classify_points, sees_many
from proute.route import Route
from tests import strategies
from tests.scenes import SCENE_NAMES, environment

#: The uniform grid of issue 8 (one step level, no grading, no refinement): the tests of
#: its hand-derived value and of the order of its three speeds pin it, as the default
#: grid is graded since issue 19 (proute/game/grid.py, Defaults).
UNIFORM: dict[str, Any] = {"reach_levels": (1.0,), "grade_reflex": 0, "refine": 0}


def _route(vertices: list[list[float]], edges: list[list[int]] | None = None) -> Route:
    return Route(np.array(vertices, dtype=float), np.array(edges or [], dtype=np.int64))


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_sees_many_matches_segment_in_polygon(name: str) -> None:
    env = environment(name)
    rng = np.random.default_rng(3)
    lo, hi = np.array(env.bounds[:2]), np.array(env.bounds[2:])
    pts = lo + rng.random((150, 2)) * (hi - lo)
    # vertices, edge midpoints and points on a coarse lattice hit the degenerate cases
    pts = np.vstack([pts, env.vertices, 0.5 * (env.starts + env.ends), np.round(pts)])
    pts = pts[env.contains_points(pts)]
    sites = classify_points(env, pts)
    for i in range(0, len(pts), 23):
        site = PointSites(sites.kind[i : i + 1], sites.index[i : i + 1])
        got = sees_many(env, pts[i], site, pts, sites)
        want = np.array([env.segment_in_polygon(pts[i], p) for p in pts])
        np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize(
    "vertices, edges",
    [([[2.0, 2.0]], None), ([[1.0, 1.0], [3.0, 2.5]], [[0, 1]])],
    ids=["point", "segment"],
)
def test_convex_route_in_kernel_needs_no_speed(vertices, edges) -> None:
    result = game_speed(environment("square"), _route(vertices, edges), resolution=0.4)
    assert result.v_estimate == 0.0
    assert result.v_conservative == 0.0
    assert result.status == "ok"


def test_l_shape_route_at_reflex_vertex_needs_no_speed() -> None:
    result = game_speed(environment("l_shape"), _route([[2.0, 2.0]]), resolution=0.25)
    assert (result.v_estimate, result.v_conservative) == (0.0, 0.0)


def test_corridor_between_rooms_close_to_hand_value() -> None:
    # rooms_corridor: rooms [0,4]x[0,4], [8,12]x[0,4], corridor [4,8]x[1.5,2.5], route the
    # corridor's axis y = 2 from x = 4 to x = 8. A point p = (4 - a, 2.5 + b) of the left
    # room seen through the door from (x, 2) needs (x - 4) / (x - 4 + a) * (0.5 + b) <= 0.5,
    # i.e. x <= 4 + a / (2 b): for a << b only the mouth x = 4 sees p; symmetrically
    # q = (8 + a, 2.5 + b) is seen only from x = 8. The intruder runs from p to q in
    # 2 b + 4 (around both door corners, along the wall y = 2.5, seen by every route point
    # on the way) while the guard must run 4: v_game = sup 4 / (4 + 2 b) = v_I = 1.
    env = environment("rooms_corridor")
    result = game_speed(env, _route([[4.0, 2.0], [8.0, 2.0]], [[0, 1]]), **UNIFORM)
    assert 0.8 <= result.v_estimate <= 1.15
    assert result.v_conservative >= result.v_estimate
    assert math.isfinite(result.v_conservative)
    doc = result.to_dict()
    keys = {"v_estimate", "v_reactive", "v_conservative", "resolution", "grid", "seconds"}
    assert set(doc) == keys
    assert result.v_estimate <= result.v_reactive <= result.v_conservative


@pytest.mark.parametrize("game", ["estimate", "reactive", "conservative"])
def test_faster_guard_keeps_every_safe_state(game: str) -> None:
    env = environment("rooms_corridor")
    grid = build_grid(env, _route([[4.0, 2.0], [8.0, 2.0]], [[0, 1]]), resolution=0.5)
    sets = [safe_set(grid, game, v).safe for v in (0.0, 0.5, 1.0, 2.0, 8.0)]
    for slow, fast in itertools.pairwise(sets):
        assert not (slow & ~fast).any()
    assert sets[-1].sum() >= sets[0].sum()
    if game == "estimate":
        assert sets[-1].sum() > sets[0].sum()


def test_conservative_safe_set_inside_estimate_safe_set() -> None:
    env = environment("rooms_corridor")
    route = _route([[4.0, 2.0], [8.0, 2.0]], [[0, 1]])
    grid = build_grid(env, route, resolution=0.5, **UNIFORM)
    for v in (0.5, 2.0, 8.0):
        cons = safe_set(grid, "conservative", v).safe
        rea = safe_set(grid, "reactive", v).safe
        est = safe_set(grid, "estimate", v).safe
        assert not (cons & ~rea).any()
        assert not (rea & ~est).any()


@st.composite
def _polygon_and_route(draw: st.DrawFn) -> tuple[list[list[float]], list[list[float]]]:
    vertices = draw(
        st.one_of(strategies.radial_polygons(max_n=9), strategies.orthogonal_polygons())
    )
    seed = draw(st.integers(0, 2**16))
    ends = strategies.sample_points(vertices, 2, np.random.default_rng(seed))
    return vertices, ends.tolist()


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_polygon_and_route())
def test_conservative_at_least_estimate(case) -> None:
    vertices, ends = case
    env = Environment(vertices)
    assume(env.segment_in_polygon(ends[0], ends[1]))
    route = _route(ends, [[0, 1]])
    result = game_speed(env, route, resolution=env.diam / 12, time_limit_s=20, **UNIFORM)
    assert result.v_conservative >= result.v_reactive >= result.v_estimate


def _wall_hugging_tour(policy: GamePolicy, env: Environment, steps: int = 600) -> set[str]:
    """Run ``policy`` against the hand-derived worst intruder of rooms_corridor."""
    tour = [[3.95, 2.6], [3.95, 2.45], [8.05, 2.45], [8.05, 2.6], [11.5, 3.8], [8.05, 2.6]]
    tour += [[8.05, 2.45], [3.95, 2.45], [3.95, 2.6], [0.5, 0.2]]
    x = np.array([3.9, 3.5])
    state = policy.initial_state(x)
    reasons, goal = set(), 0
    for _ in range(steps):
        if float(np.hypot(*(np.array(tour[goal]) - x))) == 0.0:
            goal = (goal + 1) % len(tour)
        step = np.array(tour[goal]) - x
        x = x + step / float(np.hypot(*step)) * min(float(np.hypot(*step)), 0.05)
        assert env.contains_point(x)
        state, move = policy.advance(state, x)
        if move is not None:
            reasons.add(move.reason)
        assert env.sees(policy.position(state), x)
    return reasons


def test_policy_keeps_sight_at_conservative_speed() -> None:
    env = environment("rooms_corridor")
    grid = build_grid(env, _route([[4.0, 2.0], [8.0, 2.0]], [[0, 1]]))
    result = game_speed(env, grid.route, grid=grid)
    policy = GamePolicy(grid, 1.1 * result.v_conservative, dt=0.05)
    assert policy.guaranteed
    # the intruder hugs the walls from room to room (the hand-derived worst case)
    assert _wall_hugging_tour(policy, env) == {"safe"}


def test_policy_falls_back_and_says_so() -> None:
    env = environment("rooms_corridor")
    grid = build_grid(env, _route([[4.0, 2.0], [8.0, 2.0]], [[0, 1]]), resolution=0.5)
    policy = GamePolicy(grid, 0.01)
    assert not policy.guaranteed
    move = policy.step(0, [11.5, 3.8])  # guard at x = 4, intruder deep in the right room
    assert not move.safe
    assert move.reason in {"fallback_safe", "fallback_visibility"}


def test_attach_game_reports_speeds_game() -> None:
    from proute.pipeline import plan

    p = attach_game(plan(environment("square").vertices.tolist(), seed=1), resolution=0.5)
    game = p.to_dict()["speeds"]["game"]
    assert game["v_estimate"] == 0.0 and game["v_conservative"] == 0.0
    assert game["resolution"] == 0.5


@pytest.fixture(scope="module")
def corridor_game() -> tuple:
    from proute.tracking import TrackingContext

    env = environment("rooms_corridor")
    route = _route([[4.0, 2.0], [8.0, 2.0]], [[0, 1]])
    grid = build_grid(env, route)
    result = game_speed(env, route, grid=grid)
    assert math.isfinite(result.v_conservative)
    return TrackingContext.build(env, route, 2.0, 1.0), grid, result


@pytest.mark.parametrize("strategy", ["random_waypoints", "greedy_escape", "worst_pair_shuttle"])
def test_simulator_game_guard_keeps_sight(corridor_game: tuple, strategy: str) -> None:
    from proute.simulate import simulate

    ctx, grid, result = corridor_game
    speed = 1.1 * result.v_conservative
    r = simulate(
        ctx, strategy, guard="game", guard_speed=speed, dt=0.05, steps=200, seed=3, game_grid=grid
    )
    assert r.los_fraction == 1.0 and r.first_loss is None
    assert r.off_route == 0 and r.speed_cap_violations == 0 and r.intruder_violations == 0
    assert r.max_guard_speed <= speed * (1 + 1e-9)
    assert r.to_dict()["start_rule"] == "game"


def test_simulator_rejects_unknown_guard(corridor_game: tuple) -> None:
    from proute.errors import InvalidOption
    from proute.simulate import simulate

    with pytest.raises(InvalidOption):
        simulate(corridor_game[0], "random_waypoints", guard="oracle", steps=1)


def test_game_state_is_validated(corridor_game: tuple) -> None:
    from proute.errors import InvalidState

    _, grid, result = corridor_game
    policy = GamePolicy(grid, 1.1 * result.v_conservative, dt=0.05)
    state = policy.initial_state([4.5, 2.0])
    other = GamePolicy(grid, 2.2 * result.v_conservative, dt=0.05)
    for bad in (
        {**state, "path": [10**6]},
        {**state, "travelled": -1.0},
        {**state, "key": {**state["key"], "dt": 0.1}},
        {**state, "strategy": "paper"},
    ):
        with pytest.raises(InvalidState):
            policy.advance(bad, [4.5, 2.0])
    with pytest.raises(InvalidState):
        other.advance(state, [4.5, 2.0])


def test_graded_multi_step_game_policy_keeps_sight() -> None:
    # guard-chosen step lengths and a mesh graded toward reflex vertices (issue 8 (a)):
    # still a sound bound, checked by running its policy against a wall-hugging intruder
    env = environment("rooms_corridor")
    route = _route([[4.0, 2.0], [8.0, 2.0]], [[0, 1]])
    grid = build_grid(env, route, resolution=0.5, reach_levels=(1.0, 0.5), grade_reflex=1, refine=0)
    assert len(grid.step_fractions) > 1
    result = game_speed(env, route, grid=grid)
    assert math.isfinite(result.v_conservative)
    policy = GamePolicy(grid, 1.1 * result.v_conservative, dt=0.05)
    assert policy.guaranteed
    assert _wall_hugging_tour(policy, env) <= {"safe"}  # every decision the game's witness


def test_cli_simulate_game_guard(tmp_path, capsys) -> None:
    import argparse
    import json

    from proute.pipeline import plan
    from service.cli_simulate import add_simulate_command

    doc = attach_game(plan(environment("l_shape").vertices.tolist(), seed=1), resolution=0.5)
    plan_file = tmp_path / "plan.json"
    plan_file.write_text(json.dumps(doc.to_dict()))
    parser = argparse.ArgumentParser()
    add_simulate_command(parser.add_subparsers(dest="command"))
    argv = ["simulate", str(plan_file), "--intruder", "greedy_escape", "--guard", "game"]
    args = parser.parse_args([*argv, "--steps", "40"])
    assert args.func(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["start_rule"] == "game" and out["los_fraction"] == 1.0
    assert out["guard_speed"] == 0.0  # the plan's speeds.game.v_conservative


def test_substeps_policy_keeps_sight_and_walks_in_substeps() -> None:
    # sub-steps (grid docstring): the path's early samples only see a smaller
    # neighbourhood; still a bound, checked by running the policy. Each sub-step of a
    # decision moves at most r / K along the sample tree.
    env = environment("rooms_corridor")
    route = _route([[4.0, 2.0], [8.0, 2.0]], [[0, 1]])
    grid = build_grid(env, route, resolution=0.25, substeps=4, **UNIFORM)
    assert grid.sub_sees.shape[:2] == (1, 4)
    assert grid.sub_reach[0][-1] is grid.level_reach[0]
    # the first sub-step's neighbourhoods are inside the last one's
    first, last = grid.sub_reach[0][0], grid.sub_reach[0][-1]
    assert ((first > 0).astype(np.int8) - (last > 0).astype(np.int8)).max() <= 0
    result = game_speed(env, route, grid=grid)
    assert math.isfinite(result.v_conservative)
    plain = game_speed(env, route, resolution=0.25, **UNIFORM)
    assert result.v_conservative < plain.v_conservative  # measured: 2.75 vs 4.00
    policy = GamePolicy(grid, 1.1 * result.v_conservative, dt=0.05)
    assert policy.guaranteed
    move = policy.step(policy.start([4.5, 2.0]), [4.5, 2.0])
    assert move.safe and len(move.waypoints) == 4
    here = policy.start([4.5, 2.0])
    for w in move.waypoints:
        assert grid.distances[here, w] <= policy.radii[0] / 4 * (1 + 1e-9) + env.eps
        here = w
    assert _wall_hugging_tour(policy, env) == {"safe"}


def test_refined_grid_covers_p_and_respects_finest_side() -> None:
    from proute.pipeline import plan

    p = plan(environment("comb").vertices.tolist(), seed=1)
    options: dict[str, Any] = {
        "resolution": p.env.diam / 10,
        "reach_levels": (1.0, 0.5),
        "grade_reflex": 0,
    }
    base = build_grid(p.env, p.route, refine=0, **options)
    grid = build_grid(p.env, p.route, refine=2, **options)
    h = grid.resolution
    assert grid.sides.min() >= h / 2**3 * (1 - 1e-9)
    assert grid.n_cells >= base.n_cells
    # the cells still tile P: areas add up and no two overlap
    import shapely

    total = float(shapely.area(grid.cells).sum())
    assert total == pytest.approx(p.env.shape.area, rel=1e-9)
    assert shapely.union_all(grid.cells).area == pytest.approx(total, rel=1e-9)


@pytest.mark.parametrize("game", ["reactive", "estimate"])
def test_uncertified_policies_run_and_promise_nothing(game: str) -> None:
    env = environment("rooms_corridor")
    route = _route([[4.0, 2.0], [8.0, 2.0]], [[0, 1]])
    grid = build_grid(env, route)
    result = game_speed(env, route, grid=grid)
    speed = result.v_reactive if game == "reactive" else result.v_estimate
    policy = GamePolicy(grid, 1.1 * speed, dt=0.05, game=game)
    assert not policy.guaranteed  # not a bound (solve module docstring)
    state = policy.initial_state([4.5, 2.0])
    assert state["key"]["game"] == game
    for x in ([4.54, 2.0], [4.58, 2.02], [4.62, 2.04]):
        state, move = policy.advance(state, x)
        assert move is None or move.reason == "safe"
        assert env.sees(policy.position(state), x)
    certified = GamePolicy(grid, 1.1 * speed, dt=0.05)
    from proute.errors import InvalidOption, InvalidState

    with pytest.raises(InvalidState):  # a reactive state is refused by the other game
        certified.advance(state, [4.5, 2.0])
    with pytest.raises(InvalidOption):
        GamePolicy(grid, 1.0, game="oracle")


@pytest.mark.parametrize("bad", [0, 65, 1.5, True])
def test_bad_substeps_and_refine_are_refused(bad) -> None:
    from proute.errors import InvalidOption

    env = environment("square")
    with pytest.raises(InvalidOption):
        build_grid(env, _route([[2.0, 2.0]]), resolution=1.0, substeps=bad)
    if bad != 0:
        with pytest.raises(InvalidOption):
            build_grid(env, _route([[2.0, 2.0]]), resolution=1.0, refine=bad if bad != 65 else 9)


def test_policy_refuses_an_intruder_jump(corridor_game: tuple) -> None:
    from proute.errors import InvalidState

    _, grid, result = corridor_game
    policy = GamePolicy(grid, 1.1 * result.v_conservative, dt=0.05)
    state = policy.initial_state([4.5, 2.0])
    state, _ = policy.advance(state, [4.54, 2.0])  # 0.04 <= v_I dt = 0.05: fine
    with pytest.raises(InvalidState) as caught:
        policy.advance(state, [4.7, 2.0])  # 0.16 in one step
    assert caught.value.code == "impossible_motion"
    assert state["intruder"] == [4.54, 2.0]  # the refused step changed nothing


@pytest.mark.parametrize("guard", ["game_reactive", "game_estimate"])
def test_redeciding_policies_keep_the_speed_cap(corridor_game: tuple, guard: str) -> None:
    # they decide at every step, also mid-walk: the guard must still move continuously
    # along the route at <= v_g (a regression: deciding from the walk's end teleported it)
    from proute.simulate import simulate

    ctx, grid, result = corridor_game
    value = result.v_reactive if guard == "game_reactive" else result.v_estimate
    speed = 1.1 * value
    r = simulate(
        ctx,
        "random_waypoints",
        guard=guard,
        guard_speed=speed,
        dt=0.05,
        steps=300,
        seed=3,
        game_grid=grid,
    )
    assert r.speed_cap_violations == 0 and r.off_route == 0
    assert r.max_guard_speed <= speed * (1 + 1e-9)
