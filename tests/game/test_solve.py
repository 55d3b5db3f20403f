"""The pursuit game's speeds (proute.game.solve; issue 8, SPEC.md sections 7 and 10): hand values,
monotonicity, conservative against estimate, attach_game.

Moved from tests/test_game.py unchanged (issue 14: tests mirror the packages)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from proute import Environment
from proute.game import attach_game, build_grid, game_speed, safe_set
from tests import strategies
from tests.game import UNIFORM, _route
from tests.scenes import environment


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


def test_attach_game_reports_speeds_game() -> None:
    from proute.pipeline import plan

    p = attach_game(plan(environment("square").vertices.tolist(), seed=1), resolution=0.5)
    game = p.to_dict()["speeds"]["game"]
    assert game["v_estimate"] == 0.0 and game["v_conservative"] == 0.0
    assert game["resolution"] == 0.5
