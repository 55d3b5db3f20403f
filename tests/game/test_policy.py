"""The game's guard policy (proute.game.policy) alone and in the simulator.

Moved from tests/test_game.py unchanged (issue 14: tests mirror the packages)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from proute import Environment
from proute.game import GamePolicy, attach_game, build_grid, game_speed
from tests.game import UNIFORM, _route
from tests.scenes import environment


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


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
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
