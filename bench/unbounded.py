"""Unbounded plans census (issue 15, "0 unbounded plans" item).

Run: ``.venv/bin/python bench/unbounded.py [--min-n 60] [--max-n 300] [--out rows.json]``.

Plans every shared polygon without holes of ``--min-n`` to ``--max-n`` vertices as the
service and ``proute plan`` do by default (``service.planning.plan_document`` with seed 1
and ``time_limit_s`` 60, refinement on), one polygon at a time in this process. Prints
per polygon v' after each stage, the seconds, and for a plan whose final v' is unbounded
its unbounded pairs (D_ij = 0): their reflex vertices u, w, the distance |u - w|, whether
the star regions R(u) and R(w) intersect and whether the final route meets R(u) ∩ R(w)
(if it did, one representative could serve both). Then per size class: plans, unbounded,
median v' (unbounded counted as infinite) and median seconds. ``--out`` keeps the rows
as JSON; ``--compare BEFORE AFTER`` prints both runs' class tables side by side.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
POLYGONS = ROOT / ".." / "shared" / "polygons"
STAGES = ("rrt", "pruned", "simplified", "refined")
#: Unbounded pairs printed per plan (the count is always printed).
MAX_PAIRS_SHOWN = 4


def shared(min_n: int, max_n: int) -> list[tuple[str, int, list[list[float]]]]:
    """(folder/name, n, vertices) of the shared polygons without holes, by size."""
    out = []
    for path in sorted(POLYGONS.glob("*/*.json")):
        data = json.loads(path.read_text())
        if not isinstance(data, dict) or data.get("holes") or "vertices" not in data:
            continue
        n = len(data["vertices"])
        if min_n <= n <= max_n:
            out.append((f"{path.parent.name}/{path.stem}", n, data["vertices"]))
    return sorted(out, key=lambda t: (t[1], t[0]))


def size_class(n: int) -> str:
    """Size class label of a vertex count."""
    return "60-99" if n < 100 else "100-199" if n < 200 else "200-300"


def unbounded_pairs(doc: dict[str, Any]) -> list[dict[str, Any]]:
    """The final route's pairs with D_ij = 0, with what the star regions say about them."""
    import shapely

    from proute.geometry import Environment

    route = doc["route"]
    reps = route["representatives"]
    pairs = [p for p in doc["speeds"]["pairs"] if p["speed"] is None]
    if not pairs:
        return []
    env = Environment(doc["polygon"])
    verts = route["vertices"]
    tree = shapely.MultiLineString([[verts[a], verts[b]] for a, b in route["edges"]])
    if not route["edges"]:
        tree = shapely.Point(verts[0])
    out = []
    for p in pairs:
        u, w = reps[p["i"]]["reflex_vertex"], reps[p["j"]]["reflex_vertex"]
        both = env.star_region_shape(u).intersection(env.star_region_shape(w))
        out.append(
            {
                "u": u,
                "w": w,
                "distance": math.dist(env.vertices[u], env.vertices[w]),
                "intersect": not both.is_empty,
                "route_meets": (not both.is_empty) and tree.intersects(both),
            }
        )
    return out


def run_one(name: str, n: int, verts: list[list[float]], args: argparse.Namespace) -> dict:
    """Plan one polygon; its row."""
    from service.planning import plan_document

    body = {"polygon": verts, "seed": args.seed, "time_limit_s": args.time_limit}
    started = time.perf_counter()
    try:
        doc = plan_document({**body, "include": ["trees"]})
    except Exception as exc:  # a row, not a crash of the census
        return {"name": name, "n": n, "error": f"{type(exc).__name__}: {exc}"[:200]}
    seconds = time.perf_counter() - started
    stages = {s["name"]: s for s in doc["stages"]}
    row = {
        "name": name,
        "n": n,
        "seconds": seconds,
        "v": {k: (stages[k]["v_prime"] if k in stages else "-") for k in STAGES},
        "v_prime": doc["speeds"]["v_prime"],
        "status": sorted({s["status"] for s in doc["stages"]}),
        "pairs": unbounded_pairs(doc),
        "repair": _repair_summary(doc.get("unbounded_repair")),
    }
    return row


def _repair_summary(section: dict[str, Any] | None) -> str | None:
    """``unbounded_repair`` in brief: attempts, the kept one, merges kept (None: absent)."""
    if not section:
        return None
    attempts = section["attempts"]
    from proute.repair import MERGE_KEPT

    merged = sum(1 for a in attempts for m in a.get("merges") or [] if m["outcome"] == MERGE_KEPT)
    return f"repair: {len(attempts)} attempt(s), kept #{section['kept']}, {merged} merge(s) kept"


def _fmt(v: Any) -> str:
    return "inf" if v is None else v if isinstance(v, str) else f"{v:.3g}"


def print_row(row: dict[str, Any]) -> None:
    """One line per polygon, then its unbounded pairs."""
    if "error" in row:
        print(f"{row['name'][:40]:40} {row['n']:>4}  {row['error']}")
        return
    v = " ".join(f"{_fmt(row['v'][k]):>7}" for k in STAGES)
    status = ",".join(row["status"])
    tried = "" if row.get("repair") is None else f" {row['repair']}"
    print(
        f"{row['name'][:40]:40} {row['n']:>4} {v} {row['seconds']:>6.1f} "
        f"{len(row['pairs']):>4} {status}{tried}"
    )
    for p in row["pairs"][:MAX_PAIRS_SHOWN]:
        print(
            f"    pair u={p['u']} w={p['w']} |u-w|={p['distance']:.3g} "
            f"R(u)&R(w) {'meet' if p['intersect'] else 'disjoint'}, route "
            f"{'meets' if p['route_meets'] else 'misses'} it"
        )


def class_table(rows: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per size class: plans, errors, unbounded, median v' and median seconds."""
    out = {}
    for cls in ("60-99", "100-199", "200-300"):
        group = [r for r in rows if size_class(r["n"]) == cls]
        ok = [r for r in group if "error" not in r]
        if not group:
            continue
        vs = [math.inf if r["v_prime"] is None else r["v_prime"] for r in ok]
        out[cls] = {
            "plans": len(group),
            "errors": len(group) - len(ok),
            "unbounded": sum(1 for v in vs if math.isinf(v)),
            "median_v": statistics.median(vs) if vs else math.nan,
            "median_s": statistics.median(r["seconds"] for r in ok) if ok else math.nan,
        }
    return out


def print_classes(tables: dict[str, dict[str, dict[str, Any]]]) -> None:
    """The class tables of one or more runs side by side."""
    print(
        f"\n{'run':10} {'class':8} {'plans':>5} {'errors':>6} {'unbnd':>5} "
        f"{'med v':>8} {'med s':>6}"
    )
    for run, table in tables.items():
        for cls, t in table.items():
            print(
                f"{run:10} {cls:8} {t['plans']:>5} {t['errors']:>6} {t['unbounded']:>5} "
                f"{t['median_v']:>8.3g} {t['median_s']:>6.1f}"
            )


def main() -> int:
    """Run the census (or compare two saved runs) and print the tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--min-n", type=int, default=60)
    parser.add_argument("--max-n", type=int, default=300)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--time-limit", type=float, default=60.0)
    parser.add_argument("--only", nargs="*", default=None, help="folder/name substrings")
    parser.add_argument(
        "--unbounded-first",
        type=Path,
        metavar="BEFORE",
        help="plan first the polygons whose final v' was unbounded in this earlier --out file",
    )
    parser.add_argument("--out", type=Path)
    parser.add_argument("--compare", nargs=2, type=Path, metavar=("BEFORE", "AFTER"))
    args = parser.parse_args()
    if args.compare:
        runs = {p.stem: json.loads(p.read_text()) for p in args.compare}
        print_classes({k: class_table(v) for k, v in runs.items()})
        return 0
    polys = shared(args.min_n, args.max_n)
    if args.only:
        polys = [p for p in polys if any(s in p[0] for s in args.only)]
    if args.unbounded_first:
        before = json.loads(args.unbounded_first.read_text())
        stuck = {r["name"] for r in before if "error" not in r and r["v_prime"] is None}
        polys.sort(key=lambda p: p[0] not in stuck)  # stable: by size within each group
    if not polys:
        print("no shared polygons found at", POLYGONS)
        return 0
    print(
        f"{'polygon':40} {'n':>4} "
        + " ".join(f"{k[:7]:>7}" for k in STAGES)
        + "  total unbp status"
    )
    rows = []
    for name, n, verts in polys:
        row = run_one(name, n, verts, args)
        rows.append(row)
        print_row(row)
        sys.stdout.flush()
        if args.out:
            args.out.write_text(json.dumps(rows, indent=1) + "\n")
    print_classes({"this run": class_table(rows)})
    return 0


if __name__ == "__main__":
    sys.exit(main())
