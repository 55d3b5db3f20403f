"""Building floors at real sizes (issue 15): stages, pairs, refiner work, before/after.

For the shared office floors (``../shared/polygons/buildings/office-*``) and shared polygons
of 100-300 vertices (one per set and size, ``--per-class``), every plan is run twice in the
same run, each in its own process: with this tree's code ("after") and with a baseline
tree ("before", e.g. ``git archive 28a187e | tar -x -C /tmp/base15a``), both through
``service.planning.plan_document`` with ``seed`` 1 and the refiner on, i.e. what
``proute plan --seed 1`` does. Printed per plan: n, pairs in the table and evaluated,
seconds per stage, refiner outer iterations / ipopt iterations / model builds, v' after
each stage, the refiner's stop reason and the wall time; then medians per size class,
the fitted exponent of total time against n, and after/before ratios.

Budgets: "after" uses the whole-plan ``time_limit_s`` (``--time-limit``, default 60 s as
``proute plan``); "before" has no whole-plan budget, only its stage limits (rrt 20 s,
refine 60 s unless ``--before-refine-limit``). Read ratios, not seconds: the machine is
shared (the load average is printed).

Run: ``.venv/bin/python bench/buildings.py --baseline /tmp/base15a [--per-class 1]
[--max-n 300] [--jobs 1] [--json rows.json]``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
POLYGONS = ROOT / ".." / "shared" / "polygons"
#: Per plan, the worker process is killed after this long (a bound on every run).
WORKER_TIMEOUT_S = 900.0


def _select(max_n: int, per_class: int) -> list[dict[str, Any]]:
    """Office floors, then shared polygons of 100..max_n vertices (``per_class`` per set/n)."""
    manifest = json.loads((POLYGONS / "manifest.json").read_text())
    offices = [e for e in manifest if e["set"] == "buildings" and e["name"].startswith("office")]
    seen: dict[tuple[str, int], int] = {}
    others = []
    for e in manifest:
        if e["set"] == "buildings" or e.get("holes", 0) or not (100 <= e["n"] <= max_n):
            continue
        key = (e["set"], e["n"] // 100)
        if seen.get(key, 0) >= per_class:
            continue
        seen[key] = seen.get(key, 0) + 1
        others.append(e)
    return sorted(offices, key=lambda e: e["n"]) + sorted(others, key=lambda e: e["n"])


def _worker(path: str, body_json: str) -> None:
    """Plan one polygon with the code on sys.path; print one JSON row."""
    from service.planning import plan_document

    data = json.loads(Path(path).read_text())
    body = {"polygon": data["vertices"], "seed": 1, **json.loads(body_json)}
    started = time.perf_counter()
    try:
        doc = plan_document(body)
    except Exception as exc:  # a bench row, not a crash: the error's class and message
        print(json.dumps({"error": f"{type(exc).__name__}: {exc}"[:300]}))
        return
    wall = time.perf_counter() - started
    stages = {s["name"]: s for s in doc["stages"]}
    ref = doc.get("refinement") or {}
    speeds = doc["speeds"]
    row = {
        "wall": wall,
        "pairs_table": speeds.get("pairs_in_table", len(speeds["pairs"])),
        "pairs_eval": speeds.get("pairs_evaluated", len(speeds["pairs"])),
        "seconds": {k: s["seconds"] for k, s in stages.items()},
        "v": {k: s["v_prime"] for k, s in stages.items()},
        "status": {k: s.get("status", "done") for k, s in stages.items()},
        "outer": ref.get("outer_iterations"),
        "ipopt": sum(s.get("ipopt_iterations", 0) for s in ref.get("inner_solves", [])),
        "builds": ref.get("model_builds"),
        "stop": ref.get("stop_reason"),
        "bounded": speeds["bounded"],
    }
    print(json.dumps(row))


def _run(tree: Path, path: Path, body: dict[str, Any]) -> dict[str, Any]:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", str(path), json.dumps(body)]
    try:
        done = subprocess.run(
            cmd, env=env, cwd="/tmp", capture_output=True, text=True, timeout=WORKER_TIMEOUT_S
        )
    except subprocess.TimeoutExpired:
        return {"error": f"worker timeout {WORKER_TIMEOUT_S:g} s"}
    lines = [x for x in done.stdout.splitlines() if x.startswith("{")]
    if not lines:
        return {"error": (done.stderr.strip().splitlines() or ["no output"])[-1][:300]}
    return json.loads(lines[-1])


def _fmt(x: Any, width: int = 6, digits: int = 2) -> str:
    if x is None:
        return f"{'inf':>{width}}"
    if isinstance(x, float):
        return f"{x:>{width}.{digits}f}"
    return f"{x!s:>{width}}"


def _exponent(points: list[tuple[int, float]]) -> float | None:
    """Least-squares slope of log(time) against log(n)."""
    pts = [(math.log(n), math.log(t)) for n, t in points if t > 0]
    if len(pts) < 2 or len({x for x, _ in pts}) < 2:
        return None
    mx = statistics.fmean(x for x, _ in pts)
    my = statistics.fmean(y for _, y in pts)
    num = sum((x - mx) * (y - my) for x, y in pts)
    den = sum((x - mx) ** 2 for x, _ in pts)
    return num / den


def _size_class(entry: dict[str, Any]) -> str:
    if entry["set"] == "buildings":
        return "office"
    return "100-199" if entry["n"] < 200 else "200-300"


def main() -> int:
    """Run the benchmark and print its tables."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--worker", nargs=2, metavar=("POLYGON", "BODY"), help=argparse.SUPPRESS)
    parser.add_argument("--baseline", type=Path, default=None, help="tree of the 'before' code")
    parser.add_argument(
        "--after", type=Path, default=None, help="tree of the 'after' code (default: this one)"
    )
    parser.add_argument("--max-n", type=int, default=300)
    parser.add_argument("--per-class", type=int, default=1)
    parser.add_argument("--offices-only", action="store_true")
    parser.add_argument("--names", nargs="*", default=None, help="only these polygons")
    parser.add_argument("--time-limit", type=float, default=60.0)
    parser.add_argument("--before-refine-limit", type=float, default=60.0)
    parser.add_argument("--jobs", type=int, default=1, help="plans run at once (2 cores!)")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    if args.worker:
        _worker(*args.worker)
        return 0
    if not (POLYGONS / "manifest.json").is_file():
        print("no shared polygons at", POLYGONS)
        return 0
    entries = _select(args.max_n, args.per_class)
    if args.offices_only:
        entries = [e for e in entries if e["set"] == "buildings"]
    if args.names:
        entries = [e for e in entries if e["name"] in set(args.names)]
    trees = [("after", args.after or ROOT, {"time_limit_s": args.time_limit})]
    if args.baseline is not None:
        trees.append(
            ("before", args.baseline, {"refine": {"time_limit_s": args.before_refine_limit}})
        )
    tiny = POLYGONS / "buildings" / "office-17-3.json"
    for _, tree, _ in trees:  # compile / load the numba kernels outside the measurement
        _run(tree, tiny, {"refine": {"enabled": False}})
    print(f"load average before: {os.getloadavg()}")

    def job(item: tuple[dict[str, Any], str, Path, dict[str, Any]]) -> dict[str, Any]:
        entry, label, tree, body = item
        out = {"entry": entry, "label": label, **_run(tree, POLYGONS / entry["file"], body)}
        wall = out.get("wall")
        done = f"{wall:.1f} s" if wall is not None else out.get("error")
        print(f"  done {entry['name']} {label}: {done} (load {os.getloadavg()[0]:.1f})", flush=True)
        return out

    work = [(e, label, tree, body) for e in entries for label, tree, body in trees]
    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        results = list(pool.map(job, work))
    print(f"load average after: {os.getloadavg()}")

    head = (
        f"{'polygon':22} {'code':6} {'n':>4} {'pairs':>6} {'eval':>6} {'t_rrt':>6} {'t_pru':>6} "
        f"{'t_sim':>6} {'t_ref':>6} {'outer':>5} {'ipopt':>5} {'bld':>4} {'v_pru':>7} "
        f"{'v_sim':>7} {'v_ref':>7} {'wall':>6}  stop / status"
    )
    print(head)
    print("-" * len(head))
    for r in results:
        e = r["entry"]
        name = e["name"][:22]
        if "error" in r:
            print(f"{name:22} {r['label']:6} {e['n']:>4}  {r['error']}")
            continue
        sec, v = r["seconds"], r["v"]
        exhausted = [k for k, s in r["status"].items() if s != "done"]
        print(
            f"{name:22} {r['label']:6} {e['n']:>4} {r['pairs_table']:>6} {r['pairs_eval']:>6} "
            f"{_fmt(sec.get('rrt'))} {_fmt(sec.get('pruned'))} {_fmt(sec.get('simplified'))} "
            f"{_fmt(sec.get('refined'))} {_fmt(r['outer'], 5)} {_fmt(r['ipopt'], 5)} "
            f"{_fmt(r['builds'], 4)} {_fmt(v.get('pruned'), 7)} {_fmt(v.get('simplified'), 7)} "
            f"{_fmt(v.get('refined'), 7)} {_fmt(r['wall'])}  {r['stop']}"
            + (f" / budget_exhausted: {exhausted}" if exhausted else "")
        )

    print("\nmedians per size class (wall s, refined v'; unbounded counted apart)")
    classes = sorted({_size_class(r["entry"]) for r in results})
    for label, _, _ in trees:
        for c in classes:
            ok = [
                r
                for r in results
                if r["label"] == label and _size_class(r["entry"]) == c and "error" not in r
            ]
            if not ok:
                continue
            walls = [r["wall"] for r in ok]
            finite = [r["v"].get("refined") for r in ok if r["v"].get("refined") is not None]
            unb = sum(1 for r in ok if not r["bounded"])
            med_v = statistics.median(finite) if finite else None
            print(
                f"  {label:6} {c:8} plans {len(ok):>3}  wall {statistics.median(walls):7.2f}  "
                f"v' {_fmt(med_v, 7)}  unbounded {unb}"
            )
    for label, _, _ in trees:
        pts = [
            (r["entry"]["n"], r["wall"])
            for r in results
            if r["label"] == label and "error" not in r
        ]
        k = _exponent(pts)
        print(f"fitted exponent of wall time vs n ({label}): {'-' if k is None else f'{k:.2f}'}")
    if args.baseline is not None:
        print("\nafter/before ratios (wall time; refined v')")
        by = {(r["entry"]["name"], r["label"]): r for r in results}
        t_ratios, v_ratios = [], []
        for e in entries:
            a, b = by.get((e["name"], "after")), by.get((e["name"], "before"))
            if not a or not b or "error" in a or "error" in b:
                continue
            t_ratios.append(a["wall"] / b["wall"])
            va, vb = a["v"].get("refined"), b["v"].get("refined")
            if va is not None and vb:
                v_ratios.append(va / vb)
            print(
                f"  {e['name'][:22]:22} wall {a['wall'] / b['wall']:5.2f}  v' "
                f"{_fmt(va, 7)} / {_fmt(vb, 7)}"
            )
        if t_ratios:
            print(f"  median wall ratio {statistics.median(t_ratios):.2f}", end="")
        if v_ratios:
            print(f", median v' ratio {statistics.median(v_ratios):.2f}", end="")
        print()
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=1, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
