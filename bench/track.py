"""Does the guard keep line of sight at v_g = v'? (issue 5, SPEC.md section 10)

For the shared polygons (no holes, at most ``--max-n`` vertices; a deterministic subset of
``--polygons`` of them spread over the sets), plan with a fixed seed, then run every
intruder strategy for ``--steps`` steps at v_g = v' and v_g = 0.5 v' with both selection
rules of Algorithm 4 (``paper``: fastest approach; ``urgent``: least slack). Prints:

1. per polygon, strategy, rule and speed: LOS fraction and the first loss;
2. per polygon and rule: the smallest v_g / v' (bisection) at which no strategy lost LOS;
3. step cost of :func:`proute.tracking.track_step`, p50 / p99 in microseconds, both wall
   time and thread CPU time (the machine is shared; wall p99 includes preemption).

Usage: ``python bench/track.py [--max-n 100] [--polygons 12] [--steps 2000]``.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from proute.errors import NoFeasibleStart, ProuteError
from proute.pipeline import plan
from proute.simulate import simulate
from proute.tracking import TrackingContext, start_tracking, track_step

SHARED = Path(__file__).resolve().parents[2] / "shared" / "polygons"
STRATEGIES = ("random_waypoints", "greedy_escape", "worst_pair_shuttle")
RULES = ("paper", "urgent")


def pick_polygons(max_n: int, count: int) -> list[tuple[str, list[list[float]]]]:
    """A deterministic subset: round-robin over the sets, smallest first within a set."""
    manifest = json.loads((SHARED / "manifest.json").read_text())
    by_set: dict[str, list[dict]] = {}
    for entry in manifest:
        if entry.get("holes", 0) or entry["n"] > max_n or entry["set"].startswith("cgal"):
            continue
        by_set.setdefault(entry["set"], []).append(entry)
    for entries in by_set.values():
        entries.sort(key=lambda e: (e["n"], e["name"]))
    out = []
    depth = 0
    while len(out) < count and any(depth < len(v) for v in by_set.values()):
        for name in sorted(by_set):
            entries = by_set[name]
            if depth < len(entries) and len(out) < count:
                entry = entries[len(entries) - 1 - depth if depth % 2 else depth // 2]
                data = json.loads((SHARED / entry["file"]).read_text())
                out.append((entry["name"], data["vertices"]))
        depth += 1
    return out


def run_all(ctx: TrackingContext, factor: float, steps: int, rule: str, seed: int) -> dict:
    speed = factor * ctx.v_prime
    out = {}
    for strategy in STRATEGIES:
        out[strategy] = simulate(
            ctx, strategy, guard_speed=speed, dt=0.05, steps=steps, seed=seed, rule=rule
        )
    return out


def safe_factor(ctx: TrackingContext, steps: int, rule: str, seed: int) -> float:
    """Smallest v_g / v' (to 1/32) at which no strategy lost LOS, by bisection on [0, 4]."""

    def holds(f: float) -> bool:
        return all(r.los_fraction == 1.0 for r in run_all(ctx, f, steps, rule, seed).values())

    if holds(0.0):
        return 0.0
    lo, hi = 0.0, 1.0
    while not holds(hi):
        lo, hi = hi, 2 * hi
        if hi > 4:
            return math.inf
    while hi - lo > 1 / 32:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if holds(mid) else (mid, hi)
    return hi


def step_cost(ctx: TrackingContext, path: np.ndarray, rule: str) -> tuple[float, ...]:
    """p50/p99 wall and thread-CPU microseconds of track_step along a recorded path."""
    state = start_tracking(ctx, path[0]).state
    wall, cpu = [], []
    for x in path[1:]:
        t0, c0 = time.perf_counter_ns(), time.thread_time_ns()
        state = track_step(ctx, state, x, dt=0.05, rule=rule).state
        wall.append((time.perf_counter_ns() - t0) / 1e3)
        cpu.append((time.thread_time_ns() - c0) / 1e3)
    return (*np.percentile(wall, [50, 99]), *np.percentile(cpu, [50, 99]))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-n", type=int, default=100)
    parser.add_argument("--polygons", type=int, default=12)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--bisect-steps", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if not SHARED.is_dir():
        print("shared polygons not found; nothing to do")
        return 0
    rows, safe_rows, cost_rows = [], [], []
    for name, vertices in pick_polygons(args.max_n, args.polygons):
        try:
            bench_polygon(name, vertices, args, rows, safe_rows, cost_rows)
        except NoFeasibleStart as exc:
            print(f"  {name}: Algorithm 3 found no start: {exc}", flush=True)
    report(rows, safe_rows, cost_rows)
    return 0


def bench_polygon(
    name: str,
    vertices: list,
    args: argparse.Namespace,
    rows: list,
    safe_rows: list,
    cost_rows: list,
) -> None:
    """Plan one polygon and append its rows (see the module docstring)."""
    t0 = time.perf_counter()
    try:
        p = plan(vertices, seed=args.seed)
    except ProuteError as exc:
        print(f"{name}: plan failed: {exc}", flush=True)
        return
    ctx = TrackingContext.from_plan(p)
    t_plan = time.perf_counter() - t0
    n_reps = len(p.route.representatives)
    print(
        f"# {name}: n={len(vertices)} v'={p.v_prime:.4g} reps={n_reps} "
        f"pairs={len(ctx.pairs)} plan={t_plan:.1f}s",
        flush=True,
    )
    if not math.isfinite(p.v_prime) or not ctx.pairs:
        print(f"  skipped tracking (v' = {p.v_prime}, {len(ctx.pairs)} pairs)", flush=True)
        return
    for rule in RULES:
        for factor in (1.0, 0.5):
            results = run_all(ctx, factor, args.steps, rule, args.seed)
            for strategy, r in results.items():
                loss = r.first_loss
                rows.append(
                    (
                        name,
                        rule,
                        factor,
                        strategy,
                        r.los_fraction,
                        None if loss is None else loss["step"],
                        r.off_route,
                        r.speed_cap_violations,
                        loss,
                    )
                )
                print(
                    f"  {rule:6s} v_g={factor:.1f}v' {strategy:18s} "
                    f"LOS={r.los_fraction:.4f} first_loss={loss}",
                    flush=True,
                )
            if factor == 1.0:
                path = results["random_waypoints"].intruder_path
                cost_rows.append((name, len(vertices), rule, *step_cost(ctx, path, rule)))
        safe = safe_factor(ctx, args.bisect_steps, rule, args.seed)
        safe_rows.append((name, rule, safe))
        print(f"  {rule}: smallest safe v_g/v' = {safe:.4g}", flush=True)


def report(rows: list, safe_rows: list, cost_rows: list) -> None:
    """Print the three tables."""
    print("\n## LOS fraction (first loss step)\n")
    print("| polygon | rule | v_g/v' | " + " | ".join(STRATEGIES) + " |")
    print("|---|---|---|" + "---|" * len(STRATEGIES))
    keyed: dict[tuple, dict] = {}
    for name, rule, factor, strategy, frac, step, *_ in rows:
        keyed.setdefault((name, rule, factor), {})[strategy] = (frac, step)
    for (name, rule, factor), cells in keyed.items():
        text = [
            f"{cells[s][0]:.3f}" + ("" if cells[s][1] is None else f" ({cells[s][1]})")
            for s in STRATEGIES
        ]
        print(f"| {name} | {rule} | {factor:.1f} | " + " | ".join(text) + " |")
    print("\n## Smallest v_g / v' without a loss (bisection, 1/32)\n")
    print("| polygon | paper | urgent |")
    print("|---|---|---|")
    by_name: dict[str, dict[str, float]] = {}
    for name, rule, safe in safe_rows:
        by_name.setdefault(name, {})[rule] = safe
    for name, d in by_name.items():
        print(f"| {name} | {d.get('paper', math.nan):.3f} | {d.get('urgent', math.nan):.3f} |")
    print("\n## Step cost (microseconds)\n")
    print("| polygon | n | rule | wall p50 | wall p99 | cpu p50 | cpu p99 |")
    print("|---|---|---|---|---|---|---|")
    for name, n, rule, w50, w99, c50, c99 in cost_rows:
        print(f"| {name} | {n} | {rule} | {w50:.0f} | {w99:.0f} | {c50:.0f} | {c99:.0f} |")
    checks = sum(r[6] + r[7] for r in rows)
    print(f"\noff-route + speed-cap violations over all runs: {checks}")


if __name__ == "__main__":
    raise SystemExit(main())
