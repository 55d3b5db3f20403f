"""Benchmark of the refiner (issue 4): v' after simplify vs after refine, and vs best-of-10.

For a subset of the shared polygons up to 300 vertices (the first polygon of every
(set, vertex count) class, so the run stays within a few minutes on two cores) it prints:
v' after simplify, after refine, their ratio, outer iterations, refine seconds; the median
ratio per size class; and a second baseline in the same run, the best v' among 10 RRT
seeds of the unrefined pipeline against the one refined plan (seed 0).

Run: ``.venv/bin/python bench/refine.py [--max-n 300] [--min-n 101] [--all]
[--json rows.json] [--baseline earlier.json]``. The default stops at
100 vertices: up to 100 the run takes about 9 minutes on two cores (most of it the
10-seed baseline and refinements that hit their 30 s limit); 300 takes much longer.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from optim import refine
from proute import PlannerExhausted
from proute.pipeline import plan

POLYGONS = Path(__file__).resolve().parents[1] / ".." / "shared" / "polygons"
SIZE_CLASSES = ((0, 20), (21, 60), (61, 100), (101, 300))
BASELINE_SEEDS = range(10)


def _load(entry: dict[str, Any]) -> list[list[float]]:
    data = json.loads((POLYGONS / entry["file"]).read_text())
    return [[float(x), float(y)] for x, y in data["vertices"]]


def _select(max_n: int, everything: bool) -> list[dict[str, Any]]:
    manifest = json.loads((POLYGONS / "manifest.json").read_text())
    seen: set[tuple[str, int]] = set()
    out = []
    for entry in manifest:
        if entry.get("holes", 0) or entry["n"] > max_n or entry["n"] < 4:
            continue
        key = (entry["set"], entry["n"])
        if key in seen and not everything:
            continue
        seen.add(key)
        out.append(entry)
    return out


def _run(entry: dict[str, Any], baseline: dict[str, float] | None = None) -> dict[str, Any]:
    vertices = _load(entry)
    row: dict[str, Any] = {"name": entry["name"], "set": entry["set"], "n": entry["n"]}
    try:
        base = plan(vertices, seed=0)
    except PlannerExhausted:
        row["error"] = "planner exhausted (seed 0)"
        return row
    t0 = time.perf_counter()
    refined = refine(base, time_limit_s=30.0)
    row["refine_s"] = time.perf_counter() - t0
    report = refined.extras["refinement"]
    row.update(
        simplified=base.v_prime,
        refined=refined.v_prime,
        outer=report["outer_iterations"],
        accepted=report["accepted_steps"],
    )
    if baseline is not None and entry["name"] in baseline:
        row["best_of_10"] = baseline[entry["name"]]
        return row
    best = math.inf
    for seed in BASELINE_SEEDS:
        try:
            best = min(best, plan(vertices, seed=seed).v_prime)
        except PlannerExhausted:
            continue
    row["best_of_10"] = best
    return row


def _fmt(x: float) -> str:
    return "inf" if math.isinf(x) else f"{x:.3f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--max-n", type=int, default=100)
    parser.add_argument("--all", action="store_true", help="every polygon, not one per class")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--min-n", type=int, default=0)
    parser.add_argument("--json", type=Path, help="also write the rows to this file")
    parser.add_argument(
        "--baseline",
        type=Path,
        help="reuse best_of_10 from a --json file of an earlier run (the unrefined "
        "pipeline does not depend on optim), computing it only for polygons not in it",
    )
    args = parser.parse_args()
    if not (POLYGONS / "manifest.json").is_file():
        print(f"no shared polygons at {POLYGONS}")
        return
    entries = [e for e in _select(args.max_n, args.all) if e["n"] >= args.min_n]
    baseline = None
    if args.baseline:
        baseline = {
            r["name"]: r["best_of_10"]
            for r in json.loads(args.baseline.read_text())
            if "best_of_10" in r
        }
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        rows = list(pool.map(_run, entries, [baseline] * len(entries)))
    rows.sort(key=lambda r: (r["n"], r["set"]))
    header = (
        f"{'polygon':34s} {'n':>4s} {'simplified':>10s} {'refined':>8s} {'ratio':>6s} "
        f"{'outer':>5s} {'acc':>4s} {'secs':>6s} {'best10':>8s} {'beats':>5s}"
    )
    print(header)
    print("-" * len(header))
    for r in rows:
        if "error" in r:
            print(f"{r['name'][:34]:34s} {r['n']:4d}  {r['error']}")
            continue
        r["ratio"] = _ratio(r["refined"], r["simplified"])
        r["beats"] = r["refined"] < r["best_of_10"] or (
            r["refined"] == r["best_of_10"] and math.isfinite(r["refined"])
        )
        print(
            f"{r['name'][:34]:34s} {r['n']:4d} {_fmt(r['simplified']):>10s} "
            f"{_fmt(r['refined']):>8s} {_fmt(r['ratio']):>6s} {r['outer']:5d} "
            f"{r['accepted']:4d} {r['refine_s']:6.2f} {_fmt(r['best_of_10']):>8s} "
            f"{'yes' if r['beats'] else 'no':>5s}"
        )
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    ok = [r for r in rows if "error" not in r]
    print()
    print(f"{'size class':12s} {'polygons':>8s} {'median ratio':>12s} {'median secs':>11s}")
    for lo, hi in SIZE_CLASSES:
        cls = [r for r in ok if lo <= r["n"] <= hi]
        ratios = [r["ratio"] for r in cls if math.isfinite(r["ratio"])]
        if not cls:
            continue
        med = statistics.median(ratios) if ratios else math.nan
        secs = statistics.median(r["refine_s"] for r in cls)
        print(f"{f'{lo}-{hi}':12s} {len(cls):8d} {med:12.3f} {secs:11.2f}")
    ratios = [r["ratio"] for r in ok if math.isfinite(r["ratio"])]
    small = [r["refine_s"] for r in ok if r["n"] <= 60]
    beats = sum(r["beats"] for r in ok)
    print()
    print(f"median ratio (all, finite): {statistics.median(ratios):.3f}   target <= 0.7")
    print(f"refined beats best of 10 unrefined seeds: {beats}/{len(ok)}   target >= 80%")
    if small:
        print(f"median refine seconds, n <= 60: {statistics.median(small):.2f}   target < 5")
    print(f"polygons failed to plan: {len(rows) - len(ok)}; wall {time.perf_counter() - t0:.0f} s")


def _ratio(refined: float, simplified: float) -> float:
    if math.isinf(simplified):
        return math.nan if math.isinf(refined) else 0.0
    if simplified == 0.0:
        return 1.0
    return refined / simplified


if __name__ == "__main__":
    main()
