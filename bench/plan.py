"""Planner benchmark (issue 3): stages, speeds and timings on the shared polygons.

Run: ``.venv/bin/python bench/plan.py [--max-n 300] [--seeds 1] [--limit N]``.
Prints one row per polygon, medians per size class, the unbounded-v' census, whether
simplification raised v', and the paper's RRT (beta = 0, no truncation) against the
default on iterations and time. Reads ../shared/polygons when present.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
POLYGONS = ROOT / ".." / "shared" / "polygons"


def shared(max_n: int) -> list[tuple[str, int, list[list[float]]]]:
    """(name, n, vertices) of the shared polygons without holes, by size."""
    manifest = POLYGONS / "manifest.json"
    if not manifest.is_file():
        return []
    out = []
    for entry in json.loads(manifest.read_text()):
        if entry.get("holes", 0) or entry["n"] > max_n:
            continue
        if entry["set"] == "cgal_visibility2_tests":
            continue
        data = json.loads((POLYGONS / entry["file"]).read_text())
        out.append((entry["name"], entry["n"], data["vertices"]))
    return sorted(out, key=lambda t: (t[1], t[0]))


def size_class(n: int) -> str:
    """Size class label of a vertex count."""
    return "<=60" if n <= 60 else "61-99" if n < 100 else "100-300" if n <= 300 else ">300"


def main() -> int:
    """Run the benchmark and print its tables."""
    from proute.errors import PlannerExhausted
    from proute.geometry import Environment
    from proute.pipeline import plan
    from proute.rrt import RRTOptions, grow_rrt

    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--max-n", type=int, default=300)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--limit", type=int, default=0, help="at most this many polygons")
    args = parser.parse_args()
    polys = shared(args.max_n)
    if args.limit:
        step = max(1, len(polys) // args.limit)
        polys = polys[::step][: args.limit]
    if not polys:
        print("no shared polygons found at", POLYGONS)
        return 0

    head = (
        f"{'polygon':32} {'n':>5} {'rfx':>4} {'ess':>4} {'reps':>4} {'iter':>6} {'rrtV':>6} "
        f"{'pruV':>5} {'simV':>5} {'v_rrt':>8} {'v_pru':>8} {'v_sim':>8} {'unb%':>5} "
        f"{'t_rrt':>6} {'t_pru':>6} {'t_sim':>6} {'total':>6}"
    )
    print(head)
    print("-" * len(head))
    rows = []
    for name, n, verts in polys:
        started = time.perf_counter()
        try:
            p = plan(verts, seed=args.seed)
        except PlannerExhausted as exc:
            print(f"{name[:32]:32} {n:>5}  planner exhausted: {exc.details.get('reason')}")
            rows.append({"name": name, "n": n, "exhausted": True})
            continue
        total = time.perf_counter() - started
        doc = p.to_dict()
        st = {s["name"]: s for s in doc["stages"]}
        pairs = doc["speeds"]["pairs"]
        unb = sum(1 for q in pairs if q["speed"] is None)

        def fmt(v: float | None) -> str:
            return "inf" if v is None else f"{v:.3f}"

        print(
            f"{name[:32]:32} {n:>5} {len(doc['reflex_vertices']):>4} "
            f"{len(doc['essential_cuts']):>4} {len(doc['route']['representatives']):>4} "
            f"{p.rrt_iterations:>6} {st['rrt']['vertices']:>6} {st['pruned']['vertices']:>5} "
            f"{st['simplified']['vertices']:>5} {fmt(st['rrt']['v_prime']):>8} "
            f"{fmt(st['pruned']['v_prime']):>8} {fmt(st['simplified']['v_prime']):>8} "
            f"{100.0 * unb / max(1, len(pairs)):>5.1f} {st['rrt']['seconds']:>6.2f} "
            f"{st['pruned']['seconds']:>6.2f} {st['simplified']['seconds']:>6.2f} {total:>6.2f}"
        )
        sys.stdout.flush()
        rows.append(
            {
                "name": name,
                "n": n,
                "exhausted": False,
                "total": total,
                "bounded": doc["speeds"]["bounded"],
                "unbounded_share": unb / max(1, len(pairs)),
                "raised": _raised(st["pruned"]["v_prime"], st["simplified"]["v_prime"]),
            }
        )

    print("\nmedians per size class")
    print(f"{'class':8} {'plans':>5} {'exhausted':>9} {'median s':>9} {'unbounded':>9}")
    for cls in ("<=60", "61-99", "100-300", ">300"):
        group = [r for r in rows if size_class(r["n"]) == cls]
        if not group:
            continue
        ok = [r for r in group if not r["exhausted"]]
        med = statistics.median(r["total"] for r in ok) if ok else float("nan")
        unbounded = sum(1 for r in ok if not r["bounded"])
        print(f"{cls:8} {len(group):>5} {len(group) - len(ok):>9} {med:>9.2f} {unbounded:>9}")
    raised = [r["name"] for r in rows if not r["exhausted"] and r["raised"]]
    print(f"\nsimplification raised v' on {len(raised)} of {len(rows)} plans: {raised}")

    print("\nAlgorithm 1: paper (beta=0, no truncation) vs default, same seeds")
    print(
        f"{'polygon':32} {'n':>5} {'paper it':>9} {'paper s':>8} {'dflt it':>8} {'dflt s':>7} "
        f"{'paper v/s':>9} {'dflt v/s':>8}"
    )
    for name, n, verts in polys[:: max(1, len(polys) // 12)]:
        env = Environment(verts)
        if not env.essential_cuts:
            continue
        res = []
        for opts in (RRTOptions(goal_bias=0.0, truncate=False), RRTOptions()):
            r = grow_rrt(env, seed=args.seed, options=opts)
            res.append(r)
        a, b = res
        print(
            f"{name[:32]:32} {n:>5} {a.iterations:>9} {a.seconds:>8.2f} {b.iterations:>8} "
            f"{b.seconds:>7.2f} {a.route.n_vertices / a.seconds:>9.0f} "
            f"{b.route.n_vertices / b.seconds:>8.0f}"
            + ("" if a.status == "success" else f"  paper: {a.status}")
            + ("" if b.status == "success" else f"  default: {b.status}")
        )
    return 0


def _raised(before: float | None, after: float | None) -> bool:
    """Whether v' went up from ``before`` to ``after`` (None = unbounded)."""
    if after is None:
        return before is not None
    return before is not None and after > before * (1 + 1e-9)


if __name__ == "__main__":
    sys.exit(main())
