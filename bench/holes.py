"""Benchmark of polygons with holes (issue 19): plans, certified speeds, LOS in simulation.

Usage: ``python bench/holes.py [--max-outer 60] [--steps 2000] [--factors 1.1,0.5]
[--time-limit 60] [--only NAME] [--intruders random_waypoints,greedy_escape,margin_race]``

Polygons: two generated rooms (one and two square pillars: ``GENERATED``), then
``../shared/polygons/buildings/openplan-*`` and ``../shared/polygons/with_holes/*`` with at
most ``--max-outer`` outer vertices. Each is planned through
:func:`optim.pipeline.plan_document` as POST /plan does (seed 1, ``--time-limit`` for the
whole plan, refinement asked for: routes with holes are not refined and the document
says so).

Table 1, per polygon: outer and hole vertices, holes, plan seconds (coverage, game),
route vertices, guards, whether the plan is valid (every route edge in P by the exact
segment test, and the coverage certificate: the uncovered share of P seen from no route
vertex), the game's speeds (v_estimate, v_conservative: the certified one), its grid.
Summary: valid plans, finite certified speeds (target >= 90 %), median plan seconds
(target <= 30 s).

Table 2: the simulator's intruders (``--intruders``, ``--steps`` steps, seed 1) against the
certified game policy at factor x v_conservative for every factor of ``--factors``: the
LOS fraction, the first loss, and the checks that must stay 0 (guard off route, over its
speed cap, intruder violations). At 1.1 the claim is LOS in 100 % of runs; at 0.5 it
shows where LOS is lost, or that the policy has no safe start (NoFeasibleStart, which
/track answers with 409): then the estimate's policy (not a bound) runs at that speed to
show where LOS is lost.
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


def _square(cx: float, cy: float, r: float) -> list[list[float]]:
    return [[cx - r, cy - r], [cx + r, cy - r], [cx + r, cy + r], [cx - r, cy + r]]


#: Generated rooms (not shared): where a loop per pillar is enough for the game.
GENERATED = {
    "gen-pillar-room": {
        "type": "Polygon",
        "coordinates": [[[0, 0], [10, 0], [10, 10], [0, 10]], _square(5, 5, 1)],
    },
    "gen-two-pillars": {
        "type": "Polygon",
        "coordinates": [[[0, 0], [20, 0], [20, 10], [0, 10]], _square(5, 5, 1), _square(15, 5, 1)],
    },
}


def _polygons(max_outer: int, only: str | None) -> list[tuple[str, dict[str, Any]]]:
    out = [(k, v) for k, v in GENERATED.items() if not only or only in k]
    files = sorted((POLYGONS / "buildings").glob("openplan-*.json")) + sorted(
        (POLYGONS / "with_holes").glob("*/*.json")
    )
    for f in files:
        data = json.loads(f.read_text())
        if not data.get("holes") or len(data["vertices"]) > max_outer:
            continue
        if only and only not in f.stem:
            continue
        out.append((f.stem, {"type": "Polygon", "coordinates": [data["vertices"], *data["holes"]]}))
    return out


def _fmt(v: float | None) -> str:
    return "null" if v is None else f"{v:.3f}"


def table_plans(args: argparse.Namespace) -> list[tuple[str, dict[str, Any]]]:
    """Table 1: every plan, its validity and its speeds."""
    from optim.pipeline import plan_document
    from proute.geometry.holes import HoledEnvironment

    print(
        f"{'polygon':40s} {'outer':>5s} {'holes':>5s} {'hv':>4s} {'plan_s':>7s} {'cov_s':>6s} "
        f"{'game_s':>7s} {'route':>5s} {'guards':>6s} {'valid':>5s} {'unseen':>8s} "
        f"{'v_est':>7s} {'v_cons':>7s} {'cells':>6s} status"
    )
    plans: list[tuple[str, dict[str, Any]]] = []
    seconds: list[float] = []
    valid = finite = 0
    for name, polygon in _polygons(args.max_outer, args.only):
        rings = polygon["coordinates"]
        t0 = time.perf_counter()
        try:
            doc = plan_document(polygon, seed=1, time_limit_s=args.time_limit, refine=True)
        except Exception as exc:  # a bench reports failures instead of stopping
            print(f"{name[:40]:40s} failed: {type(exc).__name__}: {exc}"[:200])
            seconds.append(time.perf_counter() - t0)
            continue
        took = time.perf_counter() - t0
        seconds.append(took)
        env = HoledEnvironment(polygon)
        route = np.asarray(doc["route"]["vertices"], dtype=float).reshape(-1, 2)
        edges = np.asarray(doc["route"]["edges"], dtype=np.int64).reshape(-1, 2)
        inside = bool(env.contains(route).all()) and (
            len(edges) == 0
            or bool(env.segments_in_polygon(route[edges[:, 0]], route[edges[:, 1]]).all())
        )
        cov = doc["coverage"]
        ok = inside and cov["uncovered_share"] <= 1e-6
        valid += ok
        game = doc["speeds"]["game"] or {
            "v_estimate": None,
            "v_conservative": None,
            "seconds": 0.0,
            "grid": {},
        }  # not built in time
        finite += game["v_conservative"] is not None
        print(
            f"{name[:40]:40s} {len(rings[0]):5d} {len(rings) - 1:5d} "
            f"{sum(len(r) for r in rings[1:]):4d} {took:7.2f} {doc['stages'][0]['seconds']:6.2f} "
            f"{game['seconds']:7.2f} {len(route):5d} {len(cov['guards']):6d} {ok!s:>5s} "
            f"{cov['uncovered_share']:8.1e} {_fmt(game['v_estimate']):>7s} "
            f"{_fmt(game['v_conservative']):>7s} {game['grid'].get('cells', 0):6d} "
            f"{'; '.join(w['code'] for w in doc.get('warnings', []))}"
        )
        sys.stdout.flush()
        plans.append((name, doc))
    total = len(seconds)
    print(
        f"plans: {valid}/{total} valid, finite certified speed on {finite}/{total} "
        f"({100 * finite / max(total, 1):.0f} %), plan seconds median "
        f"{float(np.median(seconds)) if seconds else math.nan:.2f}, max "
        f"{max(seconds) if seconds else math.nan:.2f}"
    )
    return plans


def table_simulation(args: argparse.Namespace, plans: list[tuple[str, dict[str, Any]]]) -> None:
    """Table 2: the certified game policy against the simulator's intruders."""
    from proute.errors import NoFeasibleStart
    from proute.game import GamePolicy
    from proute.simulate import GameContext, simulate
    from service.contexts import build_game_grid

    factors = [float(f) for f in args.factors.split(",")]
    intruders = [s.strip() for s in args.intruders.split(",") if s.strip()]
    print()
    print(f"certified game policy, {args.steps} steps, seed 1, guard at factor x v_conservative")
    print(
        f"{'polygon':40s} {'factor':>6s} {'dt':>6s} {'v_g':>7s} {'intruder':>17s} "
        f"{'LOS':>6s} {'first':>6s} {'max_v':>7s} off cap intr safe"
    )
    kept: dict[float, list[float]] = {}
    estimated: dict[float, list[float]] = {}
    for name, doc in plans:
        v = (doc["speeds"]["game"] or {}).get("v_conservative")
        if v is None:
            continue
        grid = build_game_grid(doc)
        ctx = GameContext.from_document(doc)
        shortest = float(grid.step_durations.min())
        dt = shortest / math.ceil(shortest / 0.05 - 1e-9)  # <= 0.05, divides every step
        for factor in factors:
            speed = factor * v if v > 0 else 0.01 * ctx.intruder_speed
            policy = GamePolicy(grid, speed, dt=dt)
            safe = f"{policy.fixed_point.safe.any(axis=0).mean():.3f}"
            for strategy in intruders:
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
                except NoFeasibleStart:
                    kept.setdefault(factor, []).append(math.nan)
                    # the certified policy refuses to start (as /track answers 409): run
                    # the estimate's policy at the same speed to show where LOS is lost
                    try:
                        e = simulate(
                            ctx,
                            strategy,
                            guard="game_estimate",
                            guard_speed=speed,
                            dt=dt,
                            steps=args.steps,
                            seed=1,
                            game_grid=grid,
                        )
                    except NoFeasibleStart as exc:
                        print(f"{name[:40]:40s} {factor:6.2f} {strategy}: no start ({exc})"[:160])
                        continue
                    estimated.setdefault(factor, []).append(e.los_fraction)
                    first = "-" if e.first_loss is None else str(e.first_loss["step"])
                    print(
                        f"{name[:40]:40s} {factor:6.2f} {dt:6.4f} {speed:7.3f} {strategy:>17s} "
                        f"no safe start; estimate's policy: LOS {e.los_fraction:.3f}, first "
                        f"loss {first}"
                    )
                    continue
                kept.setdefault(factor, []).append(s.los_fraction)
                first = "-" if s.first_loss is None else str(s.first_loss["step"])
                print(
                    f"{name[:40]:40s} {factor:6.2f} {dt:6.4f} {speed:7.3f} {strategy:>17s} "
                    f"{s.los_fraction:6.3f} {first:>6s} {s.max_guard_speed:7.3f} "
                    f"{s.off_route:3d} {s.speed_cap_violations:3d} {s.intruder_violations:4d} "
                    f"{safe}"
                )
                sys.stdout.flush()
    for factor, los in sorted(kept.items(), reverse=True):
        ran = [f for f in los if not math.isnan(f)]
        lowest = f"{min(ran):.3f}" if ran else "-"
        print(
            f"at {factor:g} x v_conservative: LOS kept in {sum(f == 1.0 for f in ran)}/"
            f"{len(ran)} runs that started, lowest LOS {lowest}, no safe start in "
            f"{len(los) - len(ran)}"
        )
    for factor, los in sorted(estimated.items(), reverse=True):
        print(
            f"at {factor:g} x v_conservative, no safe start: the estimate's policy kept LOS in "
            f"{sum(f == 1.0 for f in los)}/{len(los)} runs, lowest LOS {min(los):.3f}"
        )


def main() -> None:
    """Run both tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-outer", type=int, default=60)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--factors", default="1.1,0.5")
    parser.add_argument("--time-limit", type=float, default=60.0)
    parser.add_argument("--only", default=None, help="only polygons whose name contains this")
    parser.add_argument("--intruders", default="random_waypoints,greedy_escape,margin_race")
    parser.add_argument("--no-simulation", action="store_true")
    args = parser.parse_args()
    plans = table_plans(args)
    if not args.no_simulation:
        table_simulation(args, plans)


if __name__ == "__main__":
    main()
