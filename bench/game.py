"""Benchmark of the discretised pursuit game (issue 8): v' against v_game, and convergence.

Usage: ``python bench/game.py [--max-n 100] [--per-set 3] [--time-limit 60]``

Table 1: shared polygons (no holes, n <= max_n, the first ``per_set`` of every set), the
route of ``proute.pipeline.plan(seed=1)``: v' (SPEC.md 7), v_game estimate, v_game
conservative (the certified bound), ratios, cells, samples, seconds.
Table 2: convergence at h, h/2, h/4 (m = 2, 2.83, 4) on a few polygons.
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
    """Print the two tables."""
    from proute.game import game_convergence, game_speed
    from proute.pipeline import plan

    parser = argparse.ArgumentParser()
    parser.add_argument("--max-n", type=int, default=100)
    parser.add_argument("--per-set", type=int, default=3)
    parser.add_argument("--time-limit", type=float, default=60.0)
    parser.add_argument("--convergence", type=int, default=3, help="polygons in table 2")
    args = parser.parse_args()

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
        rows.append((name, p, r))
        print(
            f"{name[:34]:34s} {p.env.n:4d} {r.n_cells:6d} {r.n_samples:5d} {_fmt(p.v_prime):>8s} "
            f"{_fmt(r.v_estimate):>7s} {_fmt(r.v_conservative):>7s} "
            f"{_ratio(p.v_prime, r.v_estimate):>7s} {_ratio(p.v_prime, r.v_conservative):>8s} "
            f"{_ratio(r.v_conservative, r.v_estimate):>8s} {plan_s:7.2f} {r.seconds:7.2f} "
            f"{r.status}"
        )
        sys.stdout.flush()

    print()
    print("convergence: h, h/2, h/4 with m = 2, 2.83, 4 (v_I tau = m h)")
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
    finite = [row for row in rows if math.isfinite(row[2].v_conservative) and row[2].v_estimate > 0]
    for name, p, _ in finite[: max(0, args.convergence - 1)]:
        cases.append((name, p.env, p.route))
    for name, env, route in cases:
        for r in game_convergence(env, route, levels=3, time_limit_s=args.time_limit):
            print(
                f"{name[:34]:34s} {r.resolution:8.4f} {r.intruder_reach:5.2f} {r.n_cells:6d} "
                f"{r.n_samples:5d} {_fmt(r.v_estimate):>7s} {_fmt(r.v_conservative):>7s} "
                f"{r.seconds:8.2f} {r.status}"
            )
            sys.stdout.flush()


if __name__ == "__main__":
    main()
