"""Does the guard keep line of sight at v_g = v'? (issue 5, SPEC.md section 10)

Polygons: the shared polygons without holes, at most ``--max-n`` vertices, outside the
``cgal_*`` set (83 polygons for 100). Planning, refinement and 12 x 2000-step runs plus a
bisection per polygon take minutes each on two busy cores, so by default the bench runs an
evenly spread subset: in every set, sorted by (n, name), ``--per-set`` polygons at evenly
spaced ranks (first, last and between), 4 per set = 24 polygons over 6 sets; ``--all``
runs every eligible polygon.

Per polygon: ``plan(vertices, seed=1)`` then ``optim.refine(plan,
time_limit_s=--refine-limit)``, then every intruder strategy for ``--steps`` steps at
v_g = v' and v_g = 0.5 v' with the selection rules of Algorithm 4 (``paper``: fastest
approach; ``urgent``: least slack; ``margin``: the default), intruder seed ``--seed``. Prints:

1. per polygon, rule and speed: LOS fraction and first loss step per strategy (a plan with
   v' = 0 is run once: its guard never moves, whatever v_g / v'; v' = inf is skipped);
2. every loss at v_g = v' in full (polygon, rule, strategy, seed, step, positions);
3. per polygon and rule: the smallest v_g / v' (bisection to 1/32 on [0, 1], doubling
   above 1 up to 4, ``--bisect-steps`` steps per run) at which no strategy lost LOS;
4. which rule of Algorithm 3 placed the guard (strict / margin), over
   all the runs of table 1;
5. step cost of :func:`proute.tracking.track_step` along the random-waypoints path, p50 /
   p99 in microseconds, wall time (perf_counter_ns) and process CPU time
   (process_time_ns; the machine is shared, so wall p99 includes preemption), for the
   bench polygons and for ``--big`` polygons of about 200 vertices.

With ``--adversary`` (issue 13) it runs instead the margin racer (``margin_race`` of
:mod:`proute.simulate`: per step toward the hidden point z with the largest margin
T_guard(z) - T_intruder(z), with hysteresis) on *every* eligible polygon up to ``--max-n``
(120 in this mode) with a finite v', ``--adv-steps`` steps, against the default rule
(``margin``) at v_g = v' (``--adv-seeds`` intruder seeds), 0.9 v' and 0.7 v' (first seed),
and against the previous default ``urgent`` at v' (first seed) as the baseline of the
same run. Prints one row per polygon and the share of runs that kept LOS throughout.

Usage: ``.venv/bin/python bench/track.py [--max-n 100] [--per-set 4 | --all] [--jobs 2]``,
``.venv/bin/python bench/track.py --adversary [--max-n 120] [--jobs 2]``.
Refined plans are cached in ``--cache`` (JSON plan documents) and per-polygon results in
``--results``, so a re-run skips what is done; ``--report-only`` prints the tables of the
polygons done so far.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np

SHARED = Path(__file__).resolve().parents[2] / "shared" / "polygons"
STRATEGIES = ("random_waypoints", "greedy_escape", "worst_pair_shuttle")
RULES = ("paper", "urgent", "margin")
ADVERSARY = "margin_race"
ADVERSARY_FACTORS = (1.0, 0.9, 0.7)
FACTORS = (1.0, 0.5)
#: ~200-vertex polygons for the step-cost target (p99 < 1 ms up to 200 vertices).
BIG = ("agplib_simplerand/randsimple-200-1.json", "sbgdb_ortho/srpg_iso_aligned0000199.json")


def eligible(max_n: int) -> dict[str, list[dict]]:
    manifest = json.loads((SHARED / "manifest.json").read_text())
    by_set: dict[str, list[dict]] = {}
    for entry in manifest:
        if entry.get("holes", 0) or entry["n"] > max_n or entry["set"].startswith("cgal"):
            continue
        by_set.setdefault(entry["set"], []).append(entry)
    for entries in by_set.values():
        entries.sort(key=lambda e: (e["n"], e["name"]))
    return by_set


def pick_polygons(max_n: int, per_set: int | None) -> list[dict]:
    """Evenly spread ranks per set (module docstring); None = every eligible polygon."""
    out = []
    for name in sorted(by_set := eligible(max_n)):
        entries = by_set[name]
        if per_set is None or per_set >= len(entries):
            out.extend(entries)
            continue
        ranks = sorted({round(float(k)) for k in np.linspace(0, len(entries) - 1, per_set)})
        out.extend(entries[k] for k in ranks)
    return out


# ------------------------------------------------------------------------- worker side
def load_plan(
    entry_file: str, cache: Path | None, refine_limit: float, rrt_limit: float = 20.0
) -> tuple[Any, dict]:
    """The refined plan's tracking context (cached as a plan document) and plan info."""
    from optim import refine
    from proute.pipeline import plan
    from proute.tracking import TrackingContext

    cached = None if cache is None else cache / (entry_file.replace("/", "__"))
    if cached is not None and cached.exists():
        doc = json.loads(cached.read_text())
        info = doc.pop("_bench")
        return TrackingContext.from_document(doc), info
    vertices = json.loads((SHARED / entry_file).read_text())["vertices"]
    t0 = time.perf_counter()
    # the RRT's time limit (default 20 s) only matters on a loaded machine: its draws are
    # seeded, so a larger limit gives the plan an idle machine would give
    p = plan(vertices, seed=1, rrt={"time_limit_s": rrt_limit})
    t1 = time.perf_counter()
    r = refine(p, time_limit_s=refine_limit)
    t2 = time.perf_counter()
    info = {
        "n": len(vertices),
        "v_plan": None if math.isinf(p.v_prime) else p.v_prime,
        "v_refined": None if math.isinf(r.v_prime) else r.v_prime,
        "plan_s": t1 - t0,
        "refine_s": t2 - t1,
    }
    doc = r.to_dict()
    if cached is not None:
        cached.write_text(json.dumps({**doc, "_bench": info}))
    return TrackingContext.from_document(doc), info


def run(ctx: Any, strategy: str, factor: float, steps: int, rule: str, seed: int) -> Any:
    from proute.simulate import simulate

    return simulate(
        ctx,
        strategy,
        guard_speed=factor * ctx.v_prime,
        dt=0.05,
        steps=steps,
        seed=seed,
        rule=rule,
    )


def safe_factor(ctx: Any, steps: int, rule: str, seed: int) -> float:
    """Smallest v_g / v' (to 1/32) at which no strategy lost LOS (module docstring)."""

    def holds(f: float) -> bool:  # stops at the first strategy that loses LOS
        return all(run(ctx, s, f, steps, rule, seed).los_fraction == 1.0 for s in STRATEGIES)

    lo, hi = 0.0, 1.0
    while not holds(hi):
        lo, hi = hi, 2 * hi
        if hi > 4:
            return math.inf
    if lo == 0.0 and holds(0.0):
        return 0.0
    while hi - lo > 1 / 32:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if holds(mid) else (mid, hi)
    return hi


def step_cost(ctx: Any, path: np.ndarray, rule: str) -> list[float]:
    """p50/p99 wall and process-CPU microseconds of track_step along a recorded path."""
    from proute.tracking import start_tracking, track_step

    state = start_tracking(ctx, path[0]).state
    wall, cpu = [], []
    for x in path[1:]:
        t0, c0 = time.perf_counter_ns(), time.process_time_ns()
        state = track_step(ctx, state, x, dt=0.05, rule=rule).state
        cpu.append((time.process_time_ns() - c0) / 1e3)
        wall.append((time.perf_counter_ns() - t0) / 1e3)
    return [*np.percentile(wall, [50, 99]).tolist(), *np.percentile(cpu, [50, 99]).tolist()]


def bench_polygon(entry: dict, args: dict) -> dict:
    """Everything for one polygon (runs in a worker process)."""
    from proute.errors import ProuteError

    cache = None if args["cache"] is None else Path(args["cache"])
    out: dict[str, Any] = {"name": entry["name"], "set": entry["set"], "n": entry["n"]}
    try:
        ctx, info = load_plan(entry["file"], cache, args["refine_limit"])
    except ProuteError as exc:
        out["error"] = f"plan failed: {exc}"
        return out
    out.update(info, pairs=len(ctx.pairs), reps=len(ctx.route.representatives))
    if not math.isfinite(ctx.v_prime):
        out["skipped"] = f"v' = {ctx.v_prime} (unbounded): no speed to test"
        return out
    # v' = 0 (no pair needs motion): the guard never moves at any v_g / v', so both
    # speeds give the same runs and the bisection has nothing to bisect
    still = ctx.v_prime == 0.0
    rows, costs, starts = [], [], Counter()
    try:
        for rule in RULES:
            for factor in FACTORS[:1] if still else FACTORS:
                for strategy in STRATEGIES:
                    r = run(ctx, strategy, factor, args["steps"], rule, args["seed"])
                    starts[r.start_rule] += 1
                    rows.append(
                        {
                            "rule": rule,
                            "factor": factor,
                            "strategy": strategy,
                            "los": r.los_fraction,
                            "first_loss": r.first_loss,
                            "checks": r.off_route + r.speed_cap_violations + r.intruder_violations,
                            "start_rule": r.start_rule,
                        }
                    )
                    if factor == 1.0 and strategy == "random_waypoints":
                        costs.append([rule, *step_cost(ctx, r.intruder_path, rule)])
        if not still:
            out["safe"] = {
                rule: safe_factor(ctx, args["bisect_steps"], rule, args["seed"]) for rule in RULES
            }
    except ProuteError as exc:  # e.g. Algorithm 3 finds no start at all
        out["error"] = f"{type(exc).__name__}: {exc}"
    out.update(rows=rows, costs=costs, starts=dict(starts))
    return out


def bench_big(entry_file: str, args: dict) -> dict:
    """Step cost only, on a ~200-vertex polygon (random waypoints at v_g = v')."""
    cache = None if args["cache"] is None else Path(args["cache"])
    ctx, info = load_plan(entry_file, cache, args["refine_limit"])
    out = {"name": Path(entry_file).stem, "n": info["n"], "pairs": len(ctx.pairs), "costs": []}
    if not math.isfinite(ctx.v_prime):
        return out
    for rule in RULES:
        r = run(ctx, "random_waypoints", 1.0, args["steps"], rule, args["seed"])
        out["costs"].append([rule, *step_cost(ctx, r.intruder_path, rule)])
    return out


def bench_adversary(entry: dict, args: dict) -> dict:
    """The margin racer against rule ``margin`` (and ``urgent`` at v'), one polygon."""
    from proute.errors import ProuteError

    cache = None if args["cache"] is None else Path(args["cache"])
    out: dict[str, Any] = {"name": entry["name"], "set": entry["set"], "n": entry["n"]}
    try:
        ctx, info = load_plan(entry["file"], cache, args["refine_limit"], args["rrt_limit"])
    except ProuteError as exc:
        out["error"] = f"plan failed: {exc}"
        return out
    out.update(info, pairs=len(ctx.pairs))
    if not math.isfinite(ctx.v_prime):
        out["skipped"] = "v' unbounded"
        return out
    seeds = args["adv_seeds"]
    runs = [("margin", 1.0, seed) for seed in seeds]
    runs += [("margin", f, seeds[0]) for f in ADVERSARY_FACTORS[1:]]
    runs.append(("urgent", 1.0, seeds[0]))
    rows = []
    for rule, factor, seed in runs:
        t0 = time.perf_counter()
        try:
            r = run(ctx, ADVERSARY, factor, args["adv_steps"], rule, seed)
        except ProuteError as exc:  # e.g. Algorithm 3 finds no start for 200 intruder starts
            rows.append({"rule": rule, "factor": factor, "seed": seed, "error": str(exc)})
            continue
        rows.append(
            {
                "rule": rule,
                "factor": factor,
                "seed": seed,
                "los": r.los_fraction,
                "first_loss": None if r.first_loss is None else r.first_loss["step"],
                "start_rule": r.start_rule,
                "seconds": time.perf_counter() - t0,
            }
        )
    out["rows"] = rows
    return out


def report_adversary(results: list[dict]) -> None:
    """The table of ``--adversary`` (module docstring)."""
    print("\n## Margin racer: LOS fraction (first loss step)\n")
    print(
        "| polygon | set | n | v' | margin 1.0 v' | margin 0.9 v' | margin 0.7 v' | urgent 1.0 v' |"
    )
    print("|---|---|---|---|---|---|---|---|")
    tally: dict[tuple[str, float], list[bool]] = {}
    for r in results:
        if "rows" not in r:
            note = r.get("error", "") or r.get("skipped", "")
            print(f"| {r['name']} | {r['set']} | {r['n']} | - | {note} | | | |")
            continue
        cells: dict[tuple[str, float], list[str]] = {}
        for row in r["rows"]:
            key = (row["rule"], row["factor"])
            if "error" in row:
                cells.setdefault(key, []).append("no start")
                continue
            tally.setdefault(key, []).append(row["los"] == 1.0)
            loss = row["first_loss"]
            cells.setdefault(key, []).append(
                f"{row['los']:.3f}" + ("" if loss is None else f" ({loss})")
            )
        text = [
            ", ".join(cells.get(key, ["-"]))
            for key in [("margin", f) for f in ADVERSARY_FACTORS] + [("urgent", 1.0)]
        ]
        print(
            f"| {r['name']} | {r['set']} | {r['n']} | {_f(r.get('v_refined'))} | "
            + " | ".join(text)
            + " |"
        )
    print("\n| rule | v_g/v' | runs | LOS kept throughout |")
    print("|---|---|---|---|")
    for (rule, factor), kept in sorted(tally.items(), key=lambda kv: (kv[0][0], -kv[0][1])):
        share = 100 * sum(kept) / len(kept)
        print(f"| {rule} | {factor:.1f} | {len(kept)} | {sum(kept)} ({share:.0f} %) |")


# ------------------------------------------------------------------------------ main
def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-n", type=int, default=100)
    parser.add_argument("--per-set", type=int, default=4)
    parser.add_argument("--all", action="store_true", help="every eligible polygon")
    parser.add_argument("--only", nargs="*", help="polygon names (overrides the subset)")
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--bisect-steps", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--refine-limit", type=float, default=20.0)
    parser.add_argument("--rrt-limit", type=float, default=20.0, help="rrt.time_limit_s")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--cache", default="/tmp/proute-track-plans")
    parser.add_argument("--no-big", action="store_true")
    parser.add_argument(
        "--results",
        default="/tmp/proute-track-results",
        help="per-polygon results (JSON); polygons found there are not run again",
    )
    parser.add_argument(
        "--report-only", action="store_true", help="print the tables from --results"
    )
    parser.add_argument("--adversary", action="store_true", help="the margin racer (issue 13)")
    parser.add_argument("--adv-steps", type=int, default=1000)
    parser.add_argument("--adv-seeds", type=int, nargs="+", default=[1, 2])
    parser.add_argument(
        "--reverse", action="store_true", help="largest polygons first (a second process)"
    )
    parser.add_argument(
        "--retry-failed", action="store_true", help="run again the polygons whose plan failed"
    )
    args = parser.parse_args()
    if args.adversary:
        return main_adversary(args)
    if not SHARED.is_dir():
        print("shared polygons not found; nothing to do")
        return 0
    os.makedirs(args.cache, exist_ok=True)
    entries = pick_polygons(args.max_n, None if args.all else args.per_set)
    if args.only:
        entries = [e for v in eligible(10**6).values() for e in v if e["name"] in args.only]
    print(
        f"{len(entries)} polygons: "
        + ", ".join(f"{s} {n}" for s, n in sorted(Counter(e["set"] for e in entries).items())),
        flush=True,
    )
    shared = vars(args)
    store = Path(args.results)
    store.mkdir(parents=True, exist_ok=True)
    results, big = [], []
    todo = []
    for e in sorted(entries, key=lambda e: (e["n"], e["name"])):
        done = store / f"{e['set']}__{e['name']}.json"
        if done.exists():
            results.append(json.loads(done.read_text()))
        elif not args.report_only:
            todo.append(e)
    big_done = store / "_big.json"
    if big_done.exists():
        big = json.loads(big_done.read_text())
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.jobs) as pool:
        futures = {pool.submit(bench_polygon, e, shared): e for e in todo}
        run_big = not (args.no_big or args.report_only or big)
        if run_big:
            big_futures = [pool.submit(bench_big, f, shared) for f in BIG]
        for fut in as_completed(futures):
            res = fut.result()
            results.append(res)
            (store / f"{res['set']}__{res['name']}.json").write_text(json.dumps(res))
            losses = sum(1 for r in res.get("rows", []) if r["factor"] == 1.0 and r["first_loss"])
            print(
                f"# {res['name']} n={res['n']} v'={res.get('v_refined')} "
                f"pairs={res.get('pairs')} losses@v'={losses} safe={res.get('safe')} "
                f"{res.get('error', '')}{res.get('skipped', '')} "
                f"[{time.perf_counter() - t0:.0f}s]",
                flush=True,
            )
        if run_big:
            big = [f.result() for f in big_futures]
            big_done.write_text(json.dumps(big))
    order = {e["name"]: k for k, e in enumerate(entries)}
    results = [r for r in results if r["name"] in order]
    report(sorted(results, key=lambda r: order[r["name"]]), big, args.seed)
    return 0


def main_adversary(args: argparse.Namespace) -> int:
    """``--adversary``: every eligible polygon up to ``--max-n`` (default 120 here)."""
    if not SHARED.is_dir():
        print("shared polygons not found; nothing to do")
        return 0
    max_n = 120 if args.max_n == 100 else args.max_n
    entries = [e for v in eligible(max_n).values() for e in v]
    if args.only:
        entries = [e for e in entries if e["name"] in args.only]
    entries.sort(key=lambda e: (e["n"], e["name"]))
    os.makedirs(args.cache, exist_ok=True)
    store = Path(args.results + "-adversary")
    store.mkdir(parents=True, exist_ok=True)
    print(f"{len(entries)} polygons up to {max_n} vertices", flush=True)
    results, todo = [], []
    for e in entries:
        done = store / f"{e['set']}__{e['name']}.json"
        if done.exists():
            results.append(json.loads(done.read_text()))
        elif not args.report_only:
            todo.append(e)
        if args.retry_failed and done.exists() and "plan failed" in results[-1].get("error", ""):
            results.pop()
            todo.append(e)
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.jobs) as pool:
        order_todo = todo[::-1] if args.reverse else todo
        futures = [pool.submit(bench_adversary, e, vars(args)) for e in order_todo]
        for fut in as_completed(futures):
            res = fut.result()
            results.append(res)
            (store / f"{res['set']}__{res['name']}.json").write_text(json.dumps(res))
            kept = [row.get("los") for row in res.get("rows", [])]
            print(
                f"# {res['name']} n={res['n']} {kept} [{time.perf_counter() - t0:.0f}s]", flush=True
            )
    order = {e["name"]: k for k, e in enumerate(entries)}
    report_adversary(
        sorted((r for r in results if r["name"] in order), key=lambda r: order[r["name"]])
    )
    return 0


def report(results: list[dict], big: list[dict], seed: int) -> None:
    """Print the tables of the module docstring."""
    print("\n## Plans\n")
    print("| polygon | set | n | v' plan | v' refined | pairs | plan s | refine s | note |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in results:
        note = r.get("error", "") or r.get("skipped", "")
        print(
            f"| {r['name']} | {r['set']} | {r['n']} | {_f(r.get('v_plan'))} | "
            f"{_f(r.get('v_refined'))} | {r.get('pairs', '')} | {_f(r.get('plan_s'), 1)} | "
            f"{_f(r.get('refine_s'), 1)} | {note} |"
        )
    print("\n## LOS fraction (first loss step), 2000 steps, dt = 0.05\n")
    print("| polygon | rule | v_g/v' | " + " | ".join(STRATEGIES) + " |")
    print("|---|---|---|" + "---|" * len(STRATEGIES))
    for r in results:
        keyed: dict[tuple, dict] = {}
        for row in r.get("rows", []):
            keyed.setdefault((row["rule"], row["factor"]), {})[row["strategy"]] = row
        for (rule, factor), cells in keyed.items():
            text = []
            for s in STRATEGIES:
                c = cells[s]
                loss = c["first_loss"]
                text.append(f"{c['los']:.3f}" + ("" if loss is None else f" ({loss['step']})"))
            print(f"| {r['name']} | {rule} | {factor:.1f} | " + " | ".join(text) + " |")
    print("\n## Every loss at v_g = v'\n")
    print("| polygon | rule | strategy | seed | step | guard | intruder | start |")
    print("|---|---|---|---|---|---|---|---|")
    for r in results:
        for row in r.get("rows", []):
            loss = row["first_loss"]
            if row["factor"] == 1.0 and loss is not None:
                g = ", ".join(f"{v:.6g}" for v in loss["guard"])
                i = ", ".join(f"{v:.6g}" for v in loss["intruder"])
                print(
                    f"| {r['name']} | {row['rule']} | {row['strategy']} | {seed} | "
                    f"{loss['step']} | ({g}) | ({i}) | {row['start_rule']} |"
                )
    print("\n## Smallest v_g / v' without a loss (bisection to 1/32, bisect steps)\n")
    print("| polygon | " + " | ".join(RULES) + " |")
    print("|---|" + "---|" * len(RULES))
    for r in results:
        if "safe" in r:
            print(f"| {r['name']} | " + " | ".join(f"{r['safe'][k]:.3f}" for k in RULES) + " |")
    print("\n## Algorithm 3 start rule over the runs of the LOS table\n")
    total: Counter = Counter()
    for r in results:
        total.update(r.get("starts", {}))
    per_polygon = Counter("+".join(sorted(r["starts"])) for r in results if r.get("starts"))
    print(", ".join(f"{k}: {v}" for k, v in sorted(total.items())) or "none")
    print("polygons by rules used: " + ", ".join(f"{k}: {v}" for k, v in per_polygon.items()))
    print("\n## Step cost of track_step (microseconds; random waypoints at v_g = v')\n")
    print("| polygon | n | rule | wall p50 | wall p99 | cpu p50 | cpu p99 |")
    print("|---|---|---|---|---|---|---|")
    for r in [*results, *big]:
        for rule, w50, w99, c50, c99 in r.get("costs", []):
            print(
                f"| {r['name']} | {r['n']} | {rule} | {w50:.0f} | {w99:.0f} | {c50:.0f} | "
                f"{c99:.0f} |"
            )
    checks = sum(row["checks"] for r in results for row in r.get("rows", []))
    print(f"\noff-route + speed-cap + intruder violations over all runs: {checks}")


def _f(x: Any, digits: int = 4) -> str:
    if x is None:
        return "-"
    return f"{x:.{digits}g}" if digits != 1 else f"{x:.1f}"


if __name__ == "__main__":
    raise SystemExit(main())
