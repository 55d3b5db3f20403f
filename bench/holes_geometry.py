"""Geometry with holes benchmark (issue 19): HoledEnvironment's build, Vis(z) and geodesics.

Prints one plain-text table, one row per shared polygon with holes
(``../shared/polygons/with_holes/*/*.json`` and ``buildings/openplan-*.json``; nothing when
absent): n (every ring's vertices), holes, reflex vertices (all rings); the build of
:class:`~proute.geometry.holes.HoledEnvironment` in ms (validation and arrays), of its
triangulation (the visibility index) and of the geodesic graph (reflex visibility graph
and all-pairs Dijkstra); ``visibility_polygon`` ms per query (mean over ``--queries``
seeded interior points, after one warm-up query) and its vertex count; and
``geodesic_distances`` microseconds per pair (one call for a ``--pairs`` x ``--pairs``
matrix of seeded interior points).

Run: ``.venv/bin/python bench/holes_geometry.py [--queries 200] [--pairs 20]``.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from proute.geometry.holes import HoledEnvironment

SHARED = Path(__file__).resolve().parents[1] / ".." / "shared" / "polygons"


def holed_files() -> list[Path]:
    """The shared polygons with holes, in a stable order."""
    return sorted(SHARED.glob("with_holes/*/*.json")) + sorted(
        SHARED.glob("buildings/openplan-*.json")
    )


def interior_points(env: HoledEnvironment, count: int, rng: np.random.Generator) -> np.ndarray:
    """``count`` seeded points of P by rejection from the bounding box (bounded tries)."""
    lo, hi = np.array(env.bounds[:2]), np.array(env.bounds[2:])
    found: list[np.ndarray] = []
    for _ in range(100):
        box = lo + rng.random((4 * count, 2)) * (hi - lo)
        found.append(box[env.contains(box)])
        if sum(len(f) for f in found) >= count:
            break
    return np.vstack(found)[:count]


def _ms(start: float) -> float:
    return (time.perf_counter() - start) * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--queries", type=int, default=200)
    parser.add_argument("--pairs", type=int, default=20)
    args = parser.parse_args()
    files = holed_files()
    if not files:
        print(f"no polygons with holes under {SHARED}")
        return
    print(f"load average {os.getloadavg()[0]:.2f} (1 min) at start")
    header = (
        f"{'polygon':34} {'n':>4} {'holes':>5} {'reflex':>6} {'env ms':>7} {'tri ms':>7} "
        f"{'geo ms':>7} {'vis ms/q':>9} {'vis verts':>9} {'geo us/pair':>11}"
    )
    print(header)
    print("-" * len(header))
    rng = np.random.default_rng(0)
    for path in files:
        data = json.loads(path.read_text())
        t0 = time.perf_counter()
        env = HoledEnvironment(data)
        build = _ms(t0)
        t0 = time.perf_counter()
        _ = env.visibility_index
        tri = _ms(t0)
        t0 = time.perf_counter()
        _ = env.geodesics
        geo = _ms(t0)
        pts = interior_points(env, args.queries, rng)
        env.visibility_polygon(pts[0])  # warm-up (the fan and kernels compiled once)
        sizes = []
        t0 = time.perf_counter()
        for z in pts:
            sizes.append(len(env.visibility_polygon(z)))
        vis = _ms(t0) / len(pts)
        a = interior_points(env, args.pairs, rng)
        b = interior_points(env, args.pairs, rng)
        env.geodesic_distances(a[:1], b[:1])
        t0 = time.perf_counter()
        env.geodesic_distances(a, b)
        pair_us = _ms(t0) * 1e3 / (len(a) * len(b))
        print(
            f"{path.stem[:34]:34} {env.n:>4} {env.n_holes:>5} {len(env.reflex_vertices):>6} "
            f"{build:>7.1f} {tri:>7.1f} {geo:>7.1f} {vis:>9.3f} {np.mean(sizes):>9.1f} "
            f"{pair_us:>11.1f}"
        )
    print(f"load average {os.getloadavg()[0]:.2f} (1 min) at end")


if __name__ == "__main__":
    main()
