"""Geometry benchmark: construction, cuts, visibility and geodesic query times (issues 2, 15).

Prints one plain-text table. Per polygon: n; Environment construction in ms (validation,
cuts, essential cuts and every star region); the cuts alone (``env.cuts`` and
``env.essential_cuts`` on a fresh Environment, best of 2) against the *ray-shot floor*:
one vectorised numpy pass that shoots every edge-extension ray (two per reflex vertex)
against every edge and keeps the first hit (:func:`ray_shot_floor`; no degeneracy
rules, no pockets: what any cut computation must at least do), and their ratio (issue 15:
the cuts should stay within 3x of it); ``visibility_polygon`` microseconds per
query over 1000 seeded random interior points; ``geodesic_distance`` microseconds per
query over 1000 point pairs (after the index is built; its build time is a column).
Where the optional packages ``visilibity`` (needs swig) and ``extremitypathfinder``
import, they are timed on the first queries of the same sets and the ratio
``theirs / ours`` is printed (``n/a`` otherwise).

Polygons: the shared benchmark polygons (``../shared/polygons``, skipped when absent) at
about 40, 200 and 1000 vertices, plus generated combs (80 and 1000 vertices: long
collinear wall runs) and spirals (82 and 802 vertices).

extremitypathfinder pins numpy < 2; install it without its dependencies so that pip keeps
the project's numpy: ``.venv/bin/pip install --no-deps extremitypathfinder`` (it runs on
numpy 2; checked with 2.7.2).

Run: ``.venv/bin/python bench/geometry.py``.
"""

from __future__ import annotations

import json
import math
import os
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
    out.append(("comb-250", comb(250)))
    out.append(("spiral-40", spiral(40)))
    out.append(("spiral-400", spiral(400)))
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


def ray_shot_floor(env: Environment) -> np.ndarray:
    """First hit of every edge-extension ray, in one vectorised numpy pass (the floor).

    For every reflex vertex v with neighbours u, w: the rays from v along v - u and v - w
    against every edge (ray parameter t > 0, edge parameter in [0, 1]); returns the
    (2r, 2) first hit points. Chunks of 64 rays keep the (64, n) temporaries in cache.
    """
    k = np.asarray(env.reflex_vertices, dtype=np.intp)
    v = env.vertices[k]
    u = np.concatenate([v - env.vertices[k - 1], v - env.vertices[(k + 1) % env.n]])
    o = np.concatenate([v, v])
    ex = env.ends[:, 0] - env.starts[:, 0]
    ey = env.ends[:, 1] - env.starts[:, 1]
    sx, sy = env.starts[:, 0], env.starts[:, 1]
    first = np.empty(len(o))
    for lo in range(0, len(o), 64):
        ox, oy = o[lo : lo + 64, 0:1], o[lo : lo + 64, 1:2]
        ux, uy = u[lo : lo + 64, 0:1], u[lo : lo + 64, 1:2]
        rx, ry = sx - ox, sy - oy
        den = ux * ey - uy * ex
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (rx * ey - ry * ex) / den
            s = (rx * uy - ry * ux) / den
        t[(s < 0.0) | (s > 1.0) | ~(t > 1e-12)] = np.inf
        first[lo : lo + 64] = t.min(axis=1)
    return o + first[:, None] * u


def cuts_ms(vertices: list[list[float]]) -> tuple[float, float]:
    """(cuts ms, ray-shot floor ms), each the best of 2 on a fresh Environment."""
    cuts = floor = math.inf
    for _ in range(2):
        env = Environment(vertices)
        _ = env.reflex_vertices
        start = time.perf_counter()
        _ = env.cuts, env.essential_cuts
        cuts = min(cuts, time.perf_counter() - start)
        start = time.perf_counter()
        ray_shot_floor(env)
        floor = min(floor, time.perf_counter() - start)
    return cuts * 1e3, floor * 1e3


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
        f"{'polygon':<22}{'n':>6}{'build ms':>10}{'cuts ms':>9}{'floor ms':>9}{'x floor':>8}"
        f"{'vis us':>9}{'visil us':>10}{'ratio':>7}"
        f"{'geo idx ms':>11}{'geo us':>9}{'epf us':>10}{'ratio':>7}"
    )
    _ = Environment(comb(3)).cuts  # compile (or load) the cut kernels outside the timings
    print(f"load average {os.getloadavg()[0]:.2f} (1 min) at start")
    print(header)
    print("-" * len(header))
    for name, vertices in polygons():
        env, ms = build_ms(vertices)
        c_ms, f_ms = cuts_ms(vertices)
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
            f"{name:<22}{env.n:>6}{ms:>10.1f}{c_ms:>9.1f}{f_ms:>9.1f}{c_ms / f_ms:>8.1f}"
            f"{ours:>9.1f}{fmt(theirs):>10}"
            f"{fmt(None if theirs is None else theirs / ours_few):>7}"
            f"{geo_build:>11}{geo_us:>9}{fmt(epf_us):>10}{fmt(geo_ratio):>7}"
        )
    print(f"load average {os.getloadavg()[0]:.2f} (1 min) at end")
    print()
    print(
        "cuts ms: env.cuts + env.essential_cuts; floor ms: ray_shot_floor (every "
        "edge-extension ray against every edge, one numpy pass); x floor = cuts / floor."
    )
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
