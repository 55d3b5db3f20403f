"""Benchmark of the discretised pursuit game (issues 8, 19): v' against v_game, and convergence.

Usage: ``python bench/game.py [--max-n 100] [--per-set 3] [--examples] [--time-limit 60]``
(issue 19's measurement: ``--max-n 44 --per-set 100 --examples --skip 3``).

Table 1: shared polygons (no holes, n <= max_n, the first ``per_set`` of every set; with
``--examples`` also the viewer's bundled examples), the route of
``proute.pipeline.plan(seed=1)``: v' (SPEC.md 7) and the three games of
:mod:`proute.game.solve` on the default grid (h = diam / 40, m = 2, graded since issue
19: guard-chosen step lengths 1, 1/2, 1/4 of tau, a mesh graded twice toward reflex
vertices, two rounds of adaptive refinement; :mod:`proute.game.grid`, Defaults): the
estimate, the reactive game (issue 8's "conservative" discretisation; not a bound) and
the certified bound, their ratios, cells, samples, seconds; then, for comparison, issue
8's uniform grid ``UNIFORM`` on the first ``--uniform`` (30) of them. A summary says on how
many polygons each grid certifies a finite speed, and the median and maximum seconds.
Table 2: the simulator's intruders against the certified policy at factor x
v_conservative (at 1.1 its claim: LOS 1.0, guaranteed; at 0.5 where LOS is lost: the
``safe`` column is the share of intruder cells with a safe guard start, and at 0 the
policy refuses to start, NoFeasibleStart, as /track answers 409), the
reactive policy at factor x v_reactive (not guaranteed), the estimate's policy at
factor x v_estimate (how far the estimate can be trusted) and, for reference, Algorithm 4
at factor x v', ``--steps`` steps, for every factor of ``--factors`` (default 1.1,0.5);
``--guards game`` keeps only the certified policy.
Table 3: convergence on rooms_corridor (hand-derived value 1.0) over a schedule of
(h, m, K) on the uniform grid and on a few shared polygons (default grid) at h, h/2, h/4
(m = 2, 2.83, 4), h = diam / 20.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
POLYGONS = ROOT / ".." / "shared" / "polygons"
EXAMPLES = ROOT / "service" / "static" / "examples"
#: Issue 8's uniform grid, the default before issue 19 (build_grid options).
UNIFORM: dict[str, Any] = {"reach_levels": (1.0,), "grade_reflex": 0, "refine": 0}
#: rooms_corridor schedule of table 3: (h, m, substeps).
CORRIDOR_SCHEDULE = [(0.4, 2, 1), (0.2, 2, 1), (0.2, 2, 4), (0.1, 4, 1), (0.1, 4, 4), (0.05, 4, 1)]


def _fmt(v: float) -> str:
    return "inf" if math.isinf(v) else ("nan" if math.isnan(v) else f"{v:.3f}")


def _ratio(a: float, b: float) -> str:
    if math.isinf(a) or math.isinf(b) or b == 0 or math.isnan(a) or math.isnan(b):
        return "-"
    return f"{a / b:.2f}"


def _polygons(
    max_n: int, per_set: int, examples: bool = False
) -> list[tuple[str, list[list[float]]]]:
    manifest = json.loads((POLYGONS / "manifest.json").read_text())
    out: list[tuple[str, list[list[float]]]] = []
    seen: dict[str, int] = {}
    for entry in manifest:
        if entry.get("holes", 0) or entry["n"] > max_n:
            continue
        if seen.get(entry["set"], 0) >= per_set:
            continue
        seen[entry["set"]] = seen.get(entry["set"], 0) + 1
        data = json.loads((POLYGONS / entry["file"]).read_text())
        out.append((entry["name"], data["vertices"]))
    if examples:
        for entry in json.loads((EXAMPLES / "index.json").read_text()):
            data = json.loads((EXAMPLES / entry["file"]).read_text())
            out.append(("example " + entry["id"], data["polygon"]))
    return out


def _row(name: str, n: int, p, r, plan_s: float | None) -> str:
    plan_col = f"{plan_s:7.2f}" if plan_s is not None else " " * 7
    return (
        f"{name[:34]:34s} {n:4d} {r.n_cells:6d} {r.n_samples:5d} {_fmt(p.v_prime):>8s} "
        f"{_fmt(r.v_estimate):>7s} {_fmt(r.v_reactive):>7s} {_fmt(r.v_conservative):>7s} "
        f"{_ratio(p.v_prime, r.v_estimate):>7s} {_ratio(r.v_reactive, r.v_estimate):>7s} "
        f"{_ratio(r.v_conservative, r.v_estimate):>8s} {plan_col} {r.seconds:7.2f} {r.status}"
    )


def table_speeds(args: argparse.Namespace) -> list[tuple]:
    """Table 1; returns the rows table 2 simulates."""
    from proute.game import build_grid, game_speed
    from proute.pipeline import plan

    print(
        f"{'polygon':34s} {'n':>4s} {'cells':>6s} {'G':>5s} {'v_prime':>8s} {'v_est':>7s} "
        f"{'v_rea':>7s} {'v_cons':>7s} {'vp/est':>7s} {'rea/est':>7s} {'cons/est':>8s} "
        f"{'plan_s':>7s} {'game_s':>7s} status"
    )
    rows, uniform_left = [], args.uniform
    tally: dict[str, list[tuple[bool, float]]] = {"default": [], "uniform": []}
    for name, vertices in _polygons(args.max_n, args.per_set, args.examples):
        t0 = time.perf_counter()
        try:
            p = plan(vertices, seed=1)
        except Exception as exc:  # a bench reports failures instead of stopping
            print(f"{name[:34]:34s} plan failed: {type(exc).__name__}: {exc}"[:160])
            continue
        plan_s = time.perf_counter() - t0
        grid = build_grid(p.env, p.route, intruder_speed=p.intruder_speed)
        r = game_speed(p.env, p.route, grid=grid, time_limit_s=args.time_limit)
        print(_row(name, p.env.n, p, r, plan_s))
        rows.append((name, p, r, grid))
        tally["default"].append((math.isfinite(r.v_conservative), r.seconds))
        if uniform_left > 0:
            uniform_left -= 1
            u = game_speed(p.env, p.route, time_limit_s=args.time_limit, **UNIFORM)
            print(_row(name + " uniform", p.env.n, p, u, None))
            tally["uniform"].append((math.isfinite(u.v_conservative), u.seconds))
        sys.stdout.flush()
    for label, runs in tally.items():
        if runs:
            seconds = np.array([s for _, s in runs])
            print(
                f"{label} grid: v_cons finite on {sum(f for f, _ in runs)}/{len(runs)}, "
                f"game seconds median {np.median(seconds):.2f}, max {seconds.max():.2f}"
            )
    return rows


def table_policies(args: argparse.Namespace, rows: list[tuple]) -> None:
    """Table 2: LOS of the game policies (and Algorithm 4) against the simulator's intruders.

    Each guard runs at ``factor`` x its own speed for every factor of ``--factors``:
    the certified policy at v_cons, the reactive one at v_rea, the estimate's at v_est,
    and (reference) Algorithm 4's margin rule at v' (``"paper"``).
    """
    from proute.game import GamePolicy
    from proute.simulate import simulate
    from proute.tracking import TrackingContext

    factors = [float(f) for f in args.factors.split(",")]
    wanted = {g.strip() for g in args.guards.split(",") if g.strip()}
    kept: dict[tuple[str, float], list[float]] = {}  # (guard, factor) -> LOS fractions
    print()
    print(
        f"policies, {args.steps} steps, dt <= 0.05, at factor x their speed: certified "
        "('game') x v_cons, reactive x v_rea, estimate x v_est, Algorithm 4 ('paper') x v'"
    )
    print(
        f"{'polygon':34s} {'guard':>13s} {'factor':>6s} {'dt':>5s} {'v_g':>7s} "
        f"{'intruder':>18s} {'LOS':>6s} {'first':>6s} {'max_v':>7s} off cap intr guaranteed "
        "safe (cells with a safe guard start; below 1 the game itself says where LOS is lost)"
    )
    for name, p, r, grid in rows:
        ctx = TrackingContext.from_plan(p)
        guards = [
            ("game", r.v_conservative),
            ("game_reactive", r.v_reactive),
            ("game_estimate", r.v_estimate),
        ]
        guards.append(("paper", p.v_prime))
        for guard, value in guards:
            if not math.isfinite(value) or guard not in wanted:
                continue
            durations = grid.step_durations if guard == "game" else np.array([grid.tau])
            # every step duration is a power-of-two multiple of the shortest one
            shortest = float(durations.min())
            dt = shortest / math.ceil(shortest / 0.05 - 1e-9)  # <= 0.05, divides every step
            for factor in factors:
                speed = factor * value if value > 0 else 0.01 * p.intruder_speed
                guaranteed: bool | str = "-"
                safe = "-"
                if guard != "paper":
                    game = "conservative" if guard == "game" else guard.removeprefix("game_")
                    policy = GamePolicy(grid, speed, dt=dt, game=game)
                    guaranteed = policy.guaranteed
                    safe = f"{policy.fixed_point.safe.any(axis=0).mean():.3f}"
                for strategy in ("random_waypoints", "greedy_escape", "worst_pair_shuttle"):
                    extra = {} if guard == "paper" else {"game_grid": grid}
                    try:
                        s = simulate(
                            ctx,
                            strategy,
                            guard=guard,
                            guard_speed=speed,
                            dt=dt,
                            steps=args.steps,
                            seed=1,
                            **extra,
                        )
                    except Exception as exc:  # a bench reports failures instead of stopping
                        # NoFeasibleStart: no intruder start has a safe guard sample
                        kept.setdefault((guard, factor), []).append(math.nan)
                        print(
                            f"{name[:34]:34s} {guard:>13s} {factor:6.2f} {strategy} safe {safe}: "
                            f"{type(exc).__name__}: {exc}"[:200]
                        )
                        continue
                    kept.setdefault((guard, factor), []).append(s.los_fraction)
                    first = "-" if s.first_loss is None else str(s.first_loss["step"])
                    print(
                        f"{name[:34]:34s} {guard:>13s} {factor:6.2f} {dt:5.3f} {speed:7.3f} "
                        f"{strategy:>18s} {s.los_fraction:6.3f} {first:>6s} "
                        f"{s.max_guard_speed:7.3f} {s.off_route:3d} {s.speed_cap_violations:3d} "
                        f"{s.intruder_violations:4d} {guaranteed!s:>10s} {safe}"
                    )
                    sys.stdout.flush()
    for (guard, factor), los in sorted(kept.items()):
        ran = [f for f in los if not math.isnan(f)]
        lowest = f"{min(ran):.3f}" if ran else "-"
        print(
            f"{guard} at {factor:g} x its speed: LOS kept in {sum(f == 1.0 for f in ran)}/"
            f"{len(los)} runs, lowest LOS {lowest}, no safe start in {len(los) - len(ran)}"
        )


def _conv_row(name: str, r, substeps: int) -> str:
    return (
        f"{name[:34]:34s} {r.resolution:8.4f} {r.intruder_reach:5.2f} {substeps:3d} "
        f"{r.n_cells:6d} {r.n_samples:5d} {_fmt(r.v_estimate):>7s} {_fmt(r.v_reactive):>7s} "
        f"{_fmt(r.v_conservative):>7s} {_ratio(r.v_reactive, r.v_estimate):>7s} "
        f"{_ratio(r.v_conservative, r.v_estimate):>8s} {r.seconds:8.2f} {r.status}"
    )


def table_convergence(args: argparse.Namespace, rows: list[tuple]) -> None:
    """Table 3: the three speeds as the grid is refined."""
    from proute import Environment
    from proute.game import game_convergence, game_speed
    from proute.route import Route
    from tests.scenes import SCENES

    print()
    print("convergence (rooms_corridor: hand-derived v_game = 1.0; others: h = diam / 20,")
    print("h, h/2, h/4 with m = 2, 2.83, 4; m h = v_I tau; K = sub-steps)")
    print(
        f"{'polygon':34s} {'h':>8s} {'m':>5s} {'K':>3s} {'cells':>6s} {'G':>5s} {'v_est':>7s} "
        f"{'v_rea':>7s} {'v_cons':>7s} {'rea/est':>7s} {'cons/est':>8s} {'seconds':>8s} status"
    )
    env = Environment(SCENES["rooms_corridor"])
    route = Route(np.array([[4.0, 2.0], [8.0, 2.0]]), np.array([[0, 1]]))
    for h, m, k in CORRIDOR_SCHEDULE:
        r = game_speed(
            env,
            route,
            resolution=h,
            intruder_reach=m,
            substeps=k,
            time_limit_s=args.convergence_time_limit,
            **UNIFORM,
        )
        print(_conv_row("rooms_corridor (route y=2)", r, k))
        sys.stdout.flush()
    # shared polygons: the default (graded) grid; the uniform bound is infinite on most
    finite = [row for row in rows if math.isfinite(row[2].v_conservative)]
    for name, p, _, _ in finite[: args.convergence]:
        levels = game_convergence(
            p.env,
            p.route,
            resolution=p.env.diam / 20,
            levels=3,
            time_limit_s=args.convergence_time_limit,
        )
        for r in levels:
            print(_conv_row(name, r, 1))
            sys.stdout.flush()


def main() -> None:
    """Print the three tables."""
    parser = argparse.ArgumentParser()
    parser.add_argument("--max-n", type=int, default=100)
    parser.add_argument("--per-set", type=int, default=3)
    parser.add_argument("--time-limit", type=float, default=60.0)
    parser.add_argument("--convergence", type=int, default=3, help="shared polygons, table 3")
    parser.add_argument("--uniform", type=int, default=30, help="uniform-grid rows, table 1")
    parser.add_argument("--examples", action="store_true", help="add the viewer's examples")
    parser.add_argument(
        "--convergence-time-limit", type=float, default=300.0, help="per game, table 3"
    )
    parser.add_argument("--steps", type=int, default=2000, help="simulation steps, table 2")
    parser.add_argument("--factors", default="1.1,0.5", help="speed multiples in table 2")
    parser.add_argument(
        "--guards", default="game,game_reactive,game_estimate,paper", help="guards in table 2"
    )
    parser.add_argument("--skip", default="", help="tables to skip, e.g. '2,3'")
    args = parser.parse_args()
    skip = {t.strip() for t in args.skip.split(",") if t.strip()}
    rows = table_speeds(args)
    if "2" not in skip:
        table_policies(args, rows)
    if "3" not in skip:
        table_convergence(args, rows)


if __name__ == "__main__":
    main()
