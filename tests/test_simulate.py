"""The tracking simulator, its intruders, the SVG and the CLI hook (SPEC.md section 10)."""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path

import numpy as np
import pytest

from proute.errors import InvalidOption
from proute.pipeline import plan
from proute.render import trajectories_svg
from proute.simulate import STRATEGIES, Navigator, simulate
from proute.tracking import TrackingContext
from tests.scenes import SCENES


@pytest.fixture(scope="module")
def comb() -> tuple:
    p = plan(SCENES["comb"], seed=1)
    return p, TrackingContext.from_plan(p)


@pytest.mark.parametrize("strategy", [s for s in STRATEGIES if s != "scripted"])
def test_strategies_respect_the_rules(comb: tuple, strategy: str) -> None:
    p, ctx = comb
    r = simulate(ctx, strategy, dt=0.05, steps=150, seed=4, rule="urgent")
    assert r.off_route == 0 and r.speed_cap_violations == 0 and r.intruder_violations == 0
    assert r.max_guard_speed <= p.v_prime * (1 + 1e-9)
    assert 0.0 <= r.los_fraction <= 1.0
    steps = np.hypot(*np.diff(r.intruder_path, axis=0).T)
    assert steps.max() <= p.intruder_speed * 0.05 + 1e-9
    assert ctx.env.contains_points(r.intruder_path).all()
    doc = r.to_dict()
    assert json.loads(json.dumps(doc)) == doc
    assert doc["steps"] == 150 and doc["strategy"] == strategy


def test_same_seed_same_run(comb: tuple) -> None:
    _, ctx = comb
    a = simulate(ctx, "greedy_escape", dt=0.05, steps=60, seed=9)
    b = simulate(ctx, "greedy_escape", dt=0.05, steps=60, seed=9)
    assert np.array_equal(a.intruder_path, b.intruder_path)
    assert np.array_equal(a.guard_path, b.guard_path)


def test_convex_and_l_shape_never_lose_sight() -> None:
    for name in ("square", "l_shape"):
        p = plan(SCENES[name], seed=0)
        for strategy in ("random_waypoints", "greedy_escape", "worst_pair_shuttle"):
            r = simulate(p, strategy, dt=0.1, steps=100, seed=1)
            assert r.los_fraction == 1.0 and r.first_loss is None
            assert r.max_guard_speed == 0.0  # v' = 0: the guard never moves


def test_scripted_intruder_follows_geodesics(comb: tuple) -> None:
    _, ctx = comb
    script = [[0.5, 4.5], [9.5, 4.5]]  # tooth 1 to tooth 4: round four corners
    r = simulate(ctx, "scripted", dt=0.05, steps=400, seed=0, script=script, rule="urgent")
    assert r.intruder_path[0] == pytest.approx(script[0])
    assert r.intruder_path[-1] == pytest.approx(script[1])
    walked = float(np.hypot(*np.diff(r.intruder_path, axis=0).T).sum())
    geodesic = ctx.env.geodesic_distance(*script)
    # sampled positions cut the corners at the bends a little: chords of the path
    assert geodesic - 0.01 <= walked <= geodesic + 1e-9
    arrived = int(np.nonzero(np.hypot(*(r.intruder_path - script[1]).T) < 1e-9)[0][0])
    assert arrived == int(np.ceil(geodesic / 0.05 - 1e-9))  # full speed all the way


def test_scripted_needs_points_inside(comb: tuple) -> None:
    _, ctx = comb
    with pytest.raises(InvalidOption):
        simulate(ctx, "scripted", dt=0.05, steps=5, seed=0)
    with pytest.raises(InvalidOption, match="not in P"):
        simulate(ctx, "scripted", dt=0.05, steps=5, seed=0, script=[[2.0, 4.0]])
    with pytest.raises(InvalidOption, match="unknown"):
        simulate(ctx, "teleport", dt=0.05, steps=5, seed=0)


def test_navigator_paths_stay_inside_and_are_shortest(comb: tuple) -> None:
    _, ctx = comb
    nav = Navigator(ctx.env)
    rng = np.random.default_rng(0)
    from proute.simulate import random_point

    for _ in range(20):
        a, b = random_point(ctx.env, rng), random_point(ctx.env, rng)
        path = nav.path(a, b)
        for u, w in itertools.pairwise(path):
            assert ctx.env.segment_in_polygon(u, w)
        length = float(np.hypot(*np.diff(path, axis=0).T).sum())
        assert length == pytest.approx(ctx.env.geodesic_distance(a, b), rel=1e-9, abs=1e-9)


def test_svg_draws_trajectories_and_first_loss(comb: tuple) -> None:
    _, ctx = comb
    r = simulate(ctx, "random_waypoints", guard_speed=0.0, dt=0.05, steps=300, seed=3)
    loss = None if r.first_loss is None else r.first_loss["step"]
    svg = trajectories_svg(ctx.env.vertices, r.guard_path, r.intruder_path, loss, route=ctx.route)
    assert svg.startswith("<svg") and svg.rstrip().endswith("</svg>")
    assert svg.count("<polyline") >= 2 + len(ctx.route.edges)
    if r.first_loss is not None:
        assert "first loss at step" in svg


def test_cli_simulate(comb: tuple, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from service.cli_simulate import add_simulate_command

    p, _ = comb
    plan_file = tmp_path / "plan.json"
    plan_file.write_text(json.dumps(p.to_dict()))
    parser = argparse.ArgumentParser()
    add_simulate_command(parser.add_subparsers(dest="command"))
    svg = tmp_path / "out.svg"
    args = parser.parse_args(
        [
            "simulate",
            str(plan_file),
            "--intruder",
            "worst_pair_shuttle",
            "--steps",
            "50",
            "--svg",
            str(svg),
        ]
    )
    assert args.func(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["steps"] == 50 and out["off_route"] == 0
    assert svg.read_text().startswith("<svg")
    bad = parser.parse_args(
        ["simulate", str(tmp_path / "missing.json"), "--intruder", "greedy_escape"]
    )
    assert bad.func(bad) == 2
