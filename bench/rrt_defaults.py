"""How Algorithm 1's options were chosen (issue 3): goal bias, truncation, step.

Run: ``.venv/bin/python bench/rrt_defaults.py [--seeds 5] [--polygons 16]``.
For an evenly spread set of shared polygons and several seeds, every configuration runs
Algorithm 1 to completion (same budget) and the table reports the success rate, the
median iterations and the median CPU seconds per configuration, plus the geometric mean
of iterations relative to the paper's configuration (beta = 0, no truncation, default
step) measured in the same run.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
POLYGONS = ROOT / ".." / "shared" / "polygons"


def polygons(count: int, max_n: int) -> list[tuple[str, list[list[float]]]]:
    """An evenly spread selection of shared polygons without holes, by size."""
    manifest = POLYGONS / "manifest.json"
    if not manifest.is_file():
        return []
    entries = [
        e
        for e in json.loads(manifest.read_text())
        if not e.get("holes") and e["n"] <= max_n and e["set"] != "cgal_visibility2_tests"
    ]
    entries.sort(key=lambda e: (e["n"], e["name"]))
    step = max(1, len(entries) // count)
    chosen = entries[::step][:count]
    return [(e["name"], json.loads((POLYGONS / e["file"]).read_text())["vertices"]) for e in chosen]


def main() -> int:
    """Run the comparison and print the table."""
    from proute.geometry import Environment
    from proute.rrt import RRTOptions, default_step, grow_rrt

    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--polygons", type=int, default=16)
    parser.add_argument("--max-n", type=int, default=150)
    args = parser.parse_args()
    chosen = polygons(args.polygons, args.max_n)
    if not chosen:
        print("no shared polygons found at", POLYGONS)
        return 0
    configs = {
        "paper (b=0, no trunc)": {"goal_bias": 0.0, "truncate": False},
        "b=0.1, no trunc": {"goal_bias": 0.1, "truncate": False},
        "b=0, trunc": {"goal_bias": 0.0, "truncate": True},
        "b=0.1, trunc": {"goal_bias": 0.1, "truncate": True},
        "b=0.3, trunc": {"goal_bias": 0.3, "truncate": True},
        "paper, step x2": {"goal_bias": 0.0, "truncate": False, "step_scale": 2.0},
    }
    results: dict[str, list[tuple[str, int, bool, float]]] = {name: [] for name in configs}
    for name, verts in chosen:
        env = Environment(verts)
        if not env.essential_cuts:
            continue
        base_step = default_step(env)
        for label, cfg in configs.items():
            cfg = dict(cfg)
            scale = cfg.pop("step_scale", None)
            opts = RRTOptions(
                step=base_step * scale if scale else None,
                max_iterations=200_000,
                time_limit_s=60.0,
                **cfg,
            )
            for seed in range(args.seeds):
                t = time.process_time()
                r = grow_rrt(env, seed=seed, options=opts)
                results[label].append(
                    (name, r.iterations, r.status == "success", time.process_time() - t)
                )
        print(f"done {name} (n={env.n})", file=sys.stderr)
    paper = {(n, i): it for i, (n, it, _, _) in enumerate(results["paper (b=0, no trunc)"])}
    print(
        f"{'configuration':24} {'runs':>5} {'success':>8} {'med iter':>9} {'med cpu s':>10} "
        f"{'iter vs paper (geo mean)':>25}"
    )
    for label, rows in results.items():
        ratios = [
            math.log(max(it, 1) / max(paper[(n, i)], 1)) for i, (n, it, _, _) in enumerate(rows)
        ]
        geo = math.exp(sum(ratios) / len(ratios)) if ratios else float("nan")
        print(
            f"{label:24} {len(rows):>5} {sum(ok for *_, ok, _ in rows) / len(rows):>8.1%} "
            f"{statistics.median(it for _, it, _, _ in rows):>9.0f} "
            f"{statistics.median(c for *_, c in rows):>10.3f} {geo:>25.2f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
