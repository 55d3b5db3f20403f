"""Benchmark of the discretised pursuit game (issue 8): v' against v_game, and convergence.

Usage: ``python bench/game.py [--max-n 100] [--per-set 3] [--time-limit 60]``

Table 1: shared polygons (no holes, n <= max_n, the first ``per_set`` of every set), the
route of ``proute.pipeline.plan(seed=1)``: v' (SPEC.md 7), v_game estimate, v_game
conservative (the certified bound, uniform step), ratios, cells, samples, seconds; where
the uniform bound is infinite, the graded bound (guard-chosen step lengths 1, 1/2, 1/4 of
tau and a mesh graded twice toward reflex vertices) on the first ``--graded`` (30) of them.
Table 2: the simulator's intruders against the game policy at 1.1 x the certified speed
(0.01 v_I when that is 0) for ``--steps`` steps: LOS fraction (claim: 1.0), violations.
Table 3: convergence at h, h/2, h/4 (m = 2, 2.83, 4) on a few polygons, h = diam / 20.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
POLYGONS = ROOT / ".." / "shared" / "polygons"


def _fmt(v: float) -> str:
    return "inf" if math.isinf(v) else ("nan" if math.isnan(v) else f"{v:.3f}")


def _ratio(a: float, b: float) -> str:
    if math.isinf(a) or math.isinf(b) or b == 0:
        return "-"
    return f"{a / b:.2f}"


def _polygons(max_n: int, per_set: int) -> list[tuple[str, list[list[float]]]]:
    manifest = json.loads((POLYGONS / "manifest.json").read_text())
    out, seen = [], {}
    for entry in manifest:
        if entry.get("holes", 0) or entry["n"] > max_n:
            continue
        if seen.get(entry["set"], 0) >= per_set:
            continue
        seen[entry["set"]] = seen.get(entry["set"], 0) + 1
        data = json.loads((POLYGONS / entry["file"]).read_text())
        out.append((entry["name"], data["vertices"]))
    return out


def main() -> None:
    """Print the three tables."""
    from proute.game import game_convergence, game_speed
    from proute.pipeline import plan

    parser = argparse.ArgumentParser()
    parser.add_argument("--max-n", type=int, default=100)
    parser.add_argument("--per-set", type=int, default=3)
    parser.add_argument("--time-limit", type=float, default=60.0)
    parser.add_argument("--convergence", type=int, default=3, help="polygons in table 3")
    parser.add_argument("--graded", type=int, default=30, help="graded bounds in table 1")
    parser.add_argument("--steps", type=int, default=2000, help="simulation steps, table 2")
    args = parser.parse_args()
    from proute.game import build_grid

    header = (
        f"{'polygon':34s} {'n':>4s} {'cells':>6s} {'G':>5s} {'v_prime':>8s} {'v_est':>7s} "
        f"{'v_cons':>7s} {'vp/est':>7s} {'vp/cons':>8s} {'cons/est':>8s} {'plan_s':>7s} "
        f"{'game_s':>7s} status"
    )
    print(header)
    rows = []
    for name, vertices in _polygons(args.max_n, args.per_set):
        t0 = time.perf_counter()
        try:
            p = plan(vertices, seed=1)
        except Exception as exc:  # a bench reports failures instead of stopping
            print(f"{name[:34]:34s} plan failed: {type(exc).__name__}: {exc}"[:160])
            continue
        plan_s = time.perf_counter() - t0
        r = game_speed(p.env, p.route, time_limit_s=args.time_limit)
        grid = None
        if math.isinf(r.v_conservative) and args.graded > 0:
            args.graded -= 1
            grid = build_grid(p.env, p.route, reach_levels=(1.0, 0.5, 0.25), grade_reflex=2)
            g = game_speed(p.env, p.route, grid=grid, time_limit_s=args.time_limit)
            print(
                f"{(name + ' graded')[:34]:34s} {p.env.n:4d} {g.n_cells:6d} {g.n_samples:5d} "
                f"{_fmt(p.v_prime):>8s} {_fmt(g.v_estimate):>7s} {_fmt(g.v_conservative):>7s} "
                f"{_ratio(p.v_prime, g.v_estimate):>7s} {_ratio(p.v_prime, g.v_conservative):>8s} "
                f"{_ratio(g.v_conservative, g.v_estimate):>8s} {'':7s} {g.seconds:7.2f} {g.status}"
            )
            if math.isfinite(g.v_conservative):
                rows.append((name + " graded", p, g, grid))
        if math.isfinite(r.v_conservative):
            rows.append((name, p, r, None))
        print(
            f"{name[:34]:34s} {p.env.n:4d} {r.n_cells:6d} {r.n_samples:5d} {_fmt(p.v_prime):>8s} "
            f"{_fmt(r.v_estimate):>7s} {_fmt(r.v_conservative):>7s} "
            f"{_ratio(p.v_prime, r.v_estimate):>7s} {_ratio(p.v_prime, r.v_conservative):>8s} "
            f"{_ratio(r.v_conservative, r.v_estimate):>8s} {plan_s:7.2f} {r.seconds:7.2f} "
            f"{r.status}"
        )
        sys.stdout.flush()

    print()
    print(f"game policy at 1.1 x v_conservative, {args.steps} steps, dt <= 0.05")
    print(
        f"{'polygon':34s} {'dt':>5s} {'v_g':>7s} {'intruder':>18s} {'LOS':>6s} {'first':>6s} "
        f"{'max_v':>7s} off cap intr guaranteed"
    )
    from proute.game import GamePolicy
    from proute.simulate import simulate
    from proute.tracking import TrackingContext

    for name, p, r, grid in rows:
        if grid is None:
            grid = build_grid(p.env, p.route, intruder_speed=p.intruder_speed)
        speed = 1.1 * r.v_conservative if r.v_conservative > 0 else 0.01 * p.intruder_speed
        ctx = TrackingContext.from_plan(p)
        # every step duration is a power-of-two multiple of the shortest one
        shortest = float(grid.step_durations.min())
        dt = shortest / math.ceil(shortest / 0.05 - 1e-9)  # <= 0.05, divides every step
        guaranteed = GamePolicy(grid, speed, dt=dt).guaranteed
        for strategy in ("random_waypoints", "greedy_escape", "worst_pair_shuttle"):
            try:
                s = simulate(
                    ctx,
                    strategy,
                    guard="game",
                    guard_speed=speed,
                    dt=dt,
                    steps=args.steps,
                    seed=1,
                    game_grid=grid,
                )
            except Exception as exc:  # a bench reports failures instead of stopping
                print(f"{name[:40]:40s} {strategy}: {type(exc).__name__}: {exc}"[:160])
                continue
            first = "-" if s.first_loss is None else str(s.first_loss["step"])
            print(
                f"{name[:34]:34s} {dt:5.3f} {speed:7.3f} {strategy:>18s} {s.los_fraction:6.3f} "
                f"{first:>6s} {s.max_guard_speed:7.3f} {s.off_route:3d} "
                f"{s.speed_cap_violations:3d} {s.intruder_violations:4d} {guaranteed}"
            )
            sys.stdout.flush()

    print()
    print("convergence: h, h/2, h/4 with m = 2, 2.83, 4 (v_I tau = m h), h = diam / 20")
    print(
        f"{'polygon':34s} {'h':>8s} {'m':>5s} {'cells':>6s} {'G':>5s} {'v_est':>7s} "
        f"{'v_cons':>7s} {'seconds':>8s} status"
    )
    from proute import Environment
    from proute.route import Route
    from tests.scenes import SCENES

    cases = [
        (
            "rooms_corridor (route y=2)",
            Environment(SCENES["rooms_corridor"]),
            Route(np.array([[4.0, 2.0], [8.0, 2.0]]), np.array([[0, 1]])),
        )
    ]
    finite = [row for row in rows if row[3] is None and row[2].v_estimate > 0]
    for name, p, _, _ in finite[: max(0, args.convergence - 1)]:
        cases.append((name, p.env, p.route))
    for name, env, route in cases:
        levels = game_convergence(
            env, route, resolution=env.diam / 20, levels=3, time_limit_s=args.time_limit
        )
        for r in levels:
            print(
                f"{name[:34]:34s} {r.resolution:8.4f} {r.intruder_reach:5.2f} {r.n_cells:6d} "
                f"{r.n_samples:5d} {_fmt(r.v_estimate):>7s} {_fmt(r.v_conservative):>7s} "
                f"{r.seconds:8.2f} {r.status}"
            )
            sys.stdout.flush()


if __name__ == "__main__":
    main()
