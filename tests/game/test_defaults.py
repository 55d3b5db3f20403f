"""The default game grid (issue 19): a finite certified speed, and the grid it reports.

The uniform grid of issue 8 (one step level, no grading, no refinement) certified no
finite speed on most small polygons with a reflex vertex to hand over; the graded default
(:mod:`proute.game.grid`, Defaults) does. These tests pin both facts on a few small shared
polygons (skipped when ``../shared`` is absent) and check ``speeds.game.grid``.
"""

from __future__ import annotations

import inspect
import json
import math
from typing import Any

import numpy as np
import pytest

from proute.game import attach_game, build_grid, game_speed
from proute.game.grid import (
    DEFAULT_GRADE_REFLEX,
    DEFAULT_REACH_LEVELS,
    DEFAULT_REFINE,
    grid_options,
)
from proute.pipeline import plan
from tests.game import UNIFORM
from tests.scenes import environment, shared_polygons

#: Small shared polygons where the uniform grid's bound is infinite and the default's is
#: finite (bench/game.py, table 1; route of plan(seed=1)); a few seconds each.
SMALL = ("cgal_vis2_test_simple_polygon_6", "cgal_vis2_test_simple_polygon_14")


def _small_shared() -> list[tuple[str, list[list[float]]]]:
    found = [(name, vertices) for name, vertices in shared_polygons(max_n=12) if name in SMALL]
    if not found:
        pytest.skip("../shared/polygons is absent")
    return found


@pytest.mark.parametrize("name", SMALL)
def test_default_game_certifies_a_finite_speed(name: str) -> None:
    vertices = dict(_small_shared()).get(name)
    if vertices is None:
        pytest.skip(f"{name} is not in ../shared/polygons")
    p = plan(vertices, seed=1)
    uniform = game_speed(p.env, p.route, intruder_speed=p.intruder_speed, **UNIFORM)
    assert math.isinf(uniform.v_conservative)  # what issue 19 reported
    doc = attach_game(p).to_dict()["speeds"]["game"]
    assert doc["v_conservative"] is not None and doc["v_conservative"] > 0
    assert doc["v_estimate"] <= doc["v_conservative"]
    assert doc["grid"]["grade_reflex"] == DEFAULT_GRADE_REFLEX
    assert doc["grid"]["refine"] == DEFAULT_REFINE


def test_default_game_certifies_a_finite_speed_on_the_corridor() -> None:
    # no ../shared needed: the rooms-and-corridor scene, route the corridor's axis
    from proute.route import Route

    env = environment("rooms_corridor")
    route = Route(np.array([[4.0, 2.0], [8.0, 2.0]]), np.array([[0, 1]]))
    result = game_speed(env, route)
    assert math.isfinite(result.v_conservative) and result.v_conservative >= 1.0 - 1e-9


def test_grid_description_rebuilds_the_grid() -> None:
    p = plan(environment("comb").vertices.tolist(), seed=1)
    grid = build_grid(p.env, p.route, resolution=p.env.diam / 12)
    described = grid.describe()
    assert described == {
        "resolution": p.env.diam / 12,
        "intruder_reach": 2.0,
        "guard_step": p.env.diam / 12 / 8,
        "max_split": 3,
        "reach_levels": list(DEFAULT_REACH_LEVELS),
        "grade_reflex": DEFAULT_GRADE_REFLEX,
        "refine": DEFAULT_REFINE,
        "substeps": 1,
        "cells": grid.n_cells,
        "samples": grid.n_samples,
    }
    # through JSON (a stored plan document) and back: the same grid
    options = grid_options(json.loads(json.dumps(described)))
    assert "cells" not in options and options["reach_levels"] == DEFAULT_REACH_LEVELS
    again = build_grid(p.env, p.route, intruder_speed=p.intruder_speed, **options)
    assert again.n_cells == grid.n_cells and again.n_samples == grid.n_samples
    np.testing.assert_array_equal(again.sides, grid.sides)
    np.testing.assert_array_equal(again.sub_sees, grid.sub_sees)
    assert again.describe() == described
    # the uniform grid says so
    uniform = build_grid(p.env, p.route, resolution=p.env.diam / 12, **UNIFORM)
    assert uniform.describe()["reach_levels"] == [1.0]
    assert (uniform.describe()["grade_reflex"], uniform.describe()["refine"]) == (0, 0)


def test_plan_document_reports_the_grid() -> None:
    p = attach_game(plan(environment("square").vertices.tolist(), seed=1), resolution=0.5)
    game = p.to_dict()["speeds"]["game"]
    assert list(game) == [
        "v_estimate",
        "v_reactive",
        "v_conservative",
        "resolution",
        "grid",
        "seconds",
    ]
    assert game["grid"]["resolution"] == game["resolution"] == 0.5
    assert game["grid"]["cells"] > 0 and game["grid"]["samples"] > 0
    json.dumps(game)  # plain JSON


def test_game_options_are_attach_game_keywords() -> None:
    # the lead's wiring: attach_game(result, **req.game.model_dump(exclude={"enabled"}))
    from service.schemas import GameOptions

    names = set(GameOptions.model_fields) - {"enabled"}
    params = inspect.signature(attach_game).parameters
    assert names <= set(params), names - set(params)
    assert {"grade_reflex", "refine"} <= names
    # the defaults (null) are the library's
    options = GameOptions(enabled=True).model_dump(exclude={"enabled"})
    p = attach_game(plan(environment("square").vertices.tolist(), seed=1), **options)
    grid = p.to_dict()["speeds"]["game"]["grid"]
    assert (grid["grade_reflex"], grid["refine"]) == (DEFAULT_GRADE_REFLEX, DEFAULT_REFINE)
    uniform = GameOptions(enabled=True, resolution=0.5, grade_reflex=0, refine=0)
    p = attach_game(
        plan(environment("square").vertices.tolist(), seed=1),
        **uniform.model_dump(exclude={"enabled"}),
    )
    grid = p.to_dict()["speeds"]["game"]["grid"]
    assert (grid["grade_reflex"], grid["refine"], grid["resolution"]) == (0, 0, 0.5)


@pytest.mark.parametrize("field", ["grade_reflex", "refine"])
@pytest.mark.parametrize("bad", [-1, 4, 1.5, "2"])
def test_game_options_bounds(field: str, bad: object) -> None:
    from pydantic import ValidationError

    from service.schemas import GameOptions

    with pytest.raises(ValidationError):
        GameOptions.model_validate({"enabled": True, field: bad})


@pytest.mark.parametrize("field", ["grade_reflex", "refine", "max_split"])
@pytest.mark.parametrize("bad", [-1, 9, 1.5, True])
def test_build_grid_refuses_bad_counts(field: str, bad: object) -> None:
    from proute.errors import InvalidOption
    from proute.route import Route

    env = environment("square")
    route = Route(np.array([[2.0, 2.0]]), np.zeros((0, 2), np.int64))
    option: dict[str, Any] = {field: bad}
    with pytest.raises(InvalidOption) as caught:
        build_grid(env, route, **option)
    assert caught.value.details["field"] == field


def test_time_limit_keeps_the_feasible_speed_found(monkeypatch: pytest.MonkeyPatch) -> None:
    # a certified search cut by the time limit still reports the smallest feasible speed
    # it found (a valid bound), not null; on the graded default it runs first
    import proute.game.solve as solve
    from proute.route import Route

    env = environment("rooms_corridor")
    route = Route(np.array([[4.0, 2.0], [8.0, 2.0]]), np.array([[0, 1]]))
    grid = build_grid(env, route, resolution=0.5)
    full = game_speed(env, route, grid=grid)
    assert math.isfinite(full.v_conservative) and full.status == "ok"
    real = solve._fixed_point
    calls: list[str] = []

    def time_runs_out_after_two(grid, game, *args, **kwargs):  # type: ignore[no-untyped-def]
        # the certified search tests speed 0 (infeasible), the top speed (feasible), then
        # bisects: the time runs out at its third fixed point
        calls.append(game)
        if len(calls) > 2:
            raise solve._Timeout
        return real(grid, game, *args, **kwargs)

    monkeypatch.setattr(solve, "_fixed_point", time_runs_out_after_two)
    cut = game_speed(env, route, grid=grid)
    assert calls[:2] == ["conservative", "conservative"]
    assert cut.status == "time_limit"
    assert math.isfinite(cut.v_conservative)
    assert cut.v_conservative >= full.v_conservative
    assert math.isinf(cut.v_reactive)  # never reached (the estimate is capped at the bound)


def test_certified_policy_decides_on_the_position_at_the_period_start() -> None:
    # the state at a decision is (guard sample, cell at the period's start): the start
    # sample is safe for the start cell, not necessarily for the cell one dt later
    # (deciding on that one made the comb example fall back and lose LOS at 1.1 x)
    from proute.game import GamePolicy
    from proute.route import Route

    env = environment("rooms_corridor")
    route = Route(np.array([[4.0, 2.0], [8.0, 2.0]]), np.array([[0, 1]]))
    grid = build_grid(env, route, resolution=0.5)
    result = game_speed(env, route, grid=grid)
    policy = GamePolicy(grid, 1.1 * result.v_conservative, dt=0.05)
    x0, x1 = [1.0, 1.0], [1.05, 1.0]
    state = policy.initial_state(x0)
    state, move = policy.advance(state, x1)
    assert move is not None and move.cell == grid.locate(x0) and move.reason == "safe"
    state, _ = policy.advance(state, [1.1, 1.0])
    assert state["intruder"] == [1.1, 1.0]
