"""Geometry benchmark: construction, visibility and geodesic query times (issue 2).

Prints one plain-text table. Per polygon: n; Environment construction in ms (validation,
cuts, essential cuts and every star region); ``visibility_polygon`` microseconds per
query over 1000 seeded random interior points; ``geodesic_distance`` microseconds per
query over 1000 point pairs (after the index is built; its build time is a column).
Where the optional packages ``visilibity`` (needs swig) and ``extremitypathfinder``
import, they are timed on the first queries of the same sets and the ratio
``theirs / ours`` is printed (``n/a`` otherwise).

Polygons: the shared benchmark polygons (``../shared/polygons``, skipped when absent) at
about 40, 200 and 1000 vertices, plus a generated comb and spiral.

Run: ``.venv/bin/python bench/geometry.py``.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import shapely

from proute import Environment

SHARED = Path(__file__).resolve().parents[1] / ".." / "shared" / "polygons"
SHARED_FILES = [
    "agplib_simplerand/randsimple-40-1.json",
    "agplib_rvk/randvon-40-1.json",
    "officelike_scot/simple_40_1.json",
    "agplib_simplerand/randsimple-200-1.json",
    "agplib_orthorand/random-200-1.json",
    "agplib_simplerand/randsimple-500-1.json",
    "agplib_simplerand/randsimple-1000-1.json",
    "agplib_rvk/randvon-1000-1.json",
    "officelike_scot/simple_1000_1.json",
]
QUERIES = 1000
#: geodesic queries cost milliseconds at n = 1000: fewer keep the script under 2 minutes
GEODESIC_QUERIES = 200
#: third-party libraries are timed on this many of the same queries (they are slower)
THEIR_QUERIES = 200
SEED = 20240601


def comb(teeth: int) -> list[list[float]]:
    """A comb: base [0, w] x [0, 2], ``teeth`` teeth [3i, 3i + 1] x [2, 7] (CCW)."""
    width = 3.0 * teeth - 2.0
    out = [[0.0, 0.0], [width, 0.0]]
    for i in reversed(range(teeth)):
        x0 = 3.0 * i
        if i != teeth - 1:  # the last tooth's right wall is the base's right side
            out.append([x0 + 1.0, 2.0])
        out += [[x0 + 1.0, 7.0], [x0, 7.0]]
        if i != 0:  # the first tooth's left wall runs down to (0, 0)
            out.append([x0, 2.0])
    return out


def spiral(turns: int) -> list[list[float]]:
    """An orthogonal square spiral corridor of width 1 with ``turns`` quarter turns."""
    lengths = [2.0 + 2.0 * (k // 2) for k in range(turns)]
    directions = [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)]
    centre = [np.zeros(2)]
    for k, length in enumerate(lengths):
        centre.append(centre[-1] + length * np.asarray(directions[k % 4]))
    path = np.asarray(centre)
    poly = shapely.LineString(path).buffer(0.5, cap_style="flat", join_style="mitre")
    return np.asarray(poly.exterior.coords)[:-1].tolist()


def polygons() -> list[tuple[str, list[list[float]]]]:
    """(name, vertices) of every benchmark polygon available here."""
    out = []
    for rel in SHARED_FILES:
        path = SHARED / rel
        if path.is_file():
            data = json.loads(path.read_text())
            if not data.get("holes"):
                out.append((Path(rel).stem, data["vertices"]))
    out.append(("comb-20", comb(20)))
    out.append(("spiral-40", spiral(40)))
    return out


def interior_points(env: Environment, count: int, rng: np.random.Generator) -> np.ndarray:
    """``count`` uniform random points of P (rejection sampling in the bounding box)."""
    lo = np.array(env.bounds[:2])
    hi = np.array(env.bounds[2:])
    found: list[np.ndarray] = []
    total = 0
    while total < count:
        pts = rng.uniform(lo, hi, size=(4 * count, 2))
        pts = pts[env.contains_points(pts)]
        found.append(pts)
        total += len(pts)
    return np.vstack(found)[:count]


def per_query_us(fn: Callable[[Any], Any], items: list[Any]) -> float:
    start = time.perf_counter()
    for item in items:
        fn(item)
    return (time.perf_counter() - start) / len(items) * 1e6


def build_ms(vertices: list[list[float]]) -> tuple[Environment, float]:
    start = time.perf_counter()
    env = Environment(vertices)
    _ = env.cuts, env.essential_cuts
    for k in env.reflex_vertices:
        env.star_region(k)
    return env, (time.perf_counter() - start) * 1e3


def visilibity_timer(env: Environment) -> Callable[[np.ndarray], float] | None:
    """Per-query time of VisiLibity1 on given points, or None if it does not import."""
    try:
        import visilibity as vis
    except ImportError:
        return None
    epsilon = 1e-9 * env.diam
    ring = vis.Polygon([vis.Point(float(x), float(y)) for x, y in env.vertices])
    world = vis.Environment([ring])

    def run(points: np.ndarray) -> float:
        observers = [vis.Point(float(x), float(y)) for x, y in points]
        for p in observers:  # VisiLibity's documented preparation, not timed
            p.snap_to_boundary_of(world, epsilon)
            p.snap_to_vertices_of(world, epsilon)
        start = time.perf_counter()
        for p in observers:
            vis.Visibility_Polygon(p, world, epsilon)
        return (time.perf_counter() - start) / len(observers) * 1e6

    return run


def extremity_timer(env: Environment) -> Callable[[list[tuple[Any, Any]]], float] | None:
    """Per-query time of extremitypathfinder on given pairs, or None if unavailable."""
    try:
        from extremitypathfinder import PolygonEnvironment
    except ImportError:
        return None
    world = PolygonEnvironment()
    # store() also prepares the map (prepare() again only warns)
    world.store([tuple(p) for p in env.vertices.tolist()], [], validate=False)

    def run(pairs: list[tuple[Any, Any]]) -> float:
        start = time.perf_counter()
        for a, b in pairs:
            world.find_shortest_path(tuple(a), tuple(b))
        return (time.perf_counter() - start) / len(pairs) * 1e6

    return run


def geodesic_times(env: Environment, pairs: list[tuple[Any, Any]]) -> tuple[str, str]:
    """(index build ms, us per query) of env.geodesic_distance, or "n/a"."""
    try:
        start = time.perf_counter()
        env.geodesic_distance(*pairs[0])
        built = (time.perf_counter() - start) * 1e3
        us = per_query_us(lambda ab: env.geodesic_distance(*ab), pairs)
    except (NotImplementedError, ImportError):
        return "n/a", "n/a"
    return f"{built:.1f}", f"{us:.1f}"


def fmt(value: float | None, digits: int = 1) -> str:
    return "n/a" if value is None or math.isnan(value) else f"{value:.{digits}f}"


def main() -> None:
    header = (
        f"{'polygon':<22}{'n':>6}{'build ms':>10}{'vis us':>9}{'visil us':>10}{'ratio':>7}"
        f"{'geo idx ms':>11}{'geo us':>9}{'epf us':>10}{'ratio':>7}"
    )
    print(header)
    print("-" * len(header))
    for name, vertices in polygons():
        env, ms = build_ms(vertices)
        rng = np.random.default_rng(SEED)
        points = interior_points(env, QUERIES, rng)
        others = interior_points(env, QUERIES, rng)
        ours = per_query_us(env.visibility_polygon, list(points))
        ours_few = per_query_us(env.visibility_polygon, list(points[:THEIR_QUERIES]))
        visil = visilibity_timer(env)
        theirs = visil(points[:THEIR_QUERIES]) if visil is not None else None
        pairs = list(zip(points, others, strict=True))[:GEODESIC_QUERIES]
        geo_build, geo_us = geodesic_times(env, pairs)
        epf = extremity_timer(env)
        epf_us = epf(pairs[: THEIR_QUERIES // 4]) if epf is not None else None
        geo_ratio = epf_us / float(geo_us) if epf_us is not None and geo_us != "n/a" else None
        print(
            f"{name:<22}{env.n:>6}{ms:>10.1f}{ours:>9.1f}{fmt(theirs):>10}"
            f"{fmt(None if theirs is None else theirs / ours_few):>7}"
            f"{geo_build:>11}{geo_us:>9}{fmt(epf_us):>10}{fmt(geo_ratio):>7}"
        )
    print()
    print(
        f"vis us: ours per query ({QUERIES} seeded interior points); visil us: VisiLibity1 "
        f"on the first {THEIR_QUERIES}; ratio = theirs / ours on the same points."
    )
    print(
        f"geo us: env.geodesic_distance per query ({GEODESIC_QUERIES} pairs, after the index "
        "build); "
        f"epf us: extremitypathfinder on the first {THEIR_QUERIES // 4} pairs (after its "
        "prepare); ratio = theirs / ours. n/a: not installed or not implemented."
    )


if __name__ == "__main__":
    main()
