"""Hypothesis strategies of simple polygons shared by every test module.

Every strategy yields a list of ``[x, y]`` float pairs forming a valid simple polygon
(checked with shapely inside the strategy, independently of proute), with no feature
closer than about ``1e-6 * diam`` so that proute's tolerance ``eps = 1e-9 * diam``
(SPEC.md section 0) never has to decide.

- :func:`radial_polygons`: star-shaped, random angles and radii.
- :func:`orthogonal_polygons`: grid polyominoes (no holes, no pinch points) and
  histogram polygons, traced to their boundary; many collinear walls, rays through
  vertices, cuts along walls.
- :func:`with_collinear_vertices`: inserts vertices on edges (angle exactly pi).
- :func:`near_degenerate_polygons`: tiny edges, thin spikes, nearly collinear vertices.
- :func:`simple_polygons`: any of the above.
- :func:`points_in` / :func:`sample_points`: points of the closed polygon.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
import shapely
from hypothesis import reject
from hypothesis import strategies as st

__all__ = [
    "HoledVertices",
    "Vertices",
    "holed_polygons",
    "is_simple",
    "near_degenerate_polygons",
    "orthogonal_polygons",
    "points_in",
    "radial_polygons",
    "random_holed_polygon",
    "sample_points",
    "simple_polygons",
    "with_collinear_vertices",
]

Vertices = list[list[float]]


def is_simple(vertices: Sequence[Sequence[float]], *, min_gap: float = 1e-7) -> bool:
    """Whether ``vertices`` is a valid simple polygon with some room to spare (shapely).

    Besides shapely's validity this refuses repeated vertices and vertices closer than
    ``min_gap * diam`` to a non-incident edge, so the polygon is unambiguous at proute's
    tolerance.
    """
    arr = np.asarray(vertices, dtype=float)
    if arr.ndim != 2 or len(arr) < 3 or not np.isfinite(arr).all():
        return False
    poly = shapely.Polygon(arr)
    if not poly.is_valid or poly.area <= 0.0 or len(poly.interiors):
        return False
    diam = float(np.hypot(*(arr.max(axis=0) - arr.min(axis=0))))
    n = len(arr)
    edges = shapely.linestrings(np.stack([arr, np.roll(arr, -1, axis=0)], axis=1))
    points = shapely.points(arr)
    dist = shapely.distance(points[:, None], edges[None, :])  # (vertex, edge)
    k = np.arange(n)
    dist[k, k] = np.inf  # edge k starts at vertex k
    dist[k, (k - 1) % n] = np.inf  # edge k-1 ends at vertex k
    return bool(dist.min() > min_gap * diam)


def _rotate_start(vertices: Vertices, shift: int, reverse: bool) -> Vertices:
    out = vertices[shift % len(vertices) :] + vertices[: shift % len(vertices)]
    return out[::-1] if reverse else out


def _simplify_ring(poly: shapely.Polygon) -> Vertices:
    """CCW exterior ring without closing vertex or collinear vertices."""
    ring = shapely.geometry.polygon.orient(poly.simplify(0.0), 1.0).exterior.coords[:-1]
    return [[float(x), float(y)] for x, y in ring]


@st.composite
def radial_polygons(draw: st.DrawFn, min_n: int = 4, max_n: int = 14) -> Vertices:
    """Star-shaped random radial polygons (CCW, around a random centre and scale).

    Angle gaps are drawn with ratio at most 2.5 between them, so every gap is below pi
    and the star around the centre is simple; radii vary by up to 5x.
    """
    n = draw(st.integers(min_n, max_n))
    gaps = np.array(draw(st.lists(st.floats(1.0, 2.5), min_size=n, max_size=n)))
    radii = np.array(draw(st.lists(st.floats(0.2, 1.0), min_size=n, max_size=n)))
    phase = draw(st.floats(0.0, 2.0 * math.pi))
    scale = draw(st.sampled_from([1.0, 0.01, 37.0, 1000.0]))
    centre = np.array(draw(st.tuples(st.floats(-100, 100), st.floats(-100, 100))))
    angles = phase + np.cumsum(gaps) / gaps.sum() * 2.0 * math.pi
    pts = centre + scale * radii[:, None] * np.column_stack([np.cos(angles), np.sin(angles)])
    vertices = pts.tolist()
    if not is_simple(vertices):  # only a rounding accident could cause this
        reject()
    return vertices


def _no_pinch(cells: set[tuple[int, int]]) -> bool:
    """No 2x2 block where two cells touch only at a corner (a pinch point)."""
    for x, y in cells:
        for dx in (-1, 1):
            diag = (x + dx, y + 1)
            if diag in cells and (x + dx, y) not in cells and (x, y + 1) not in cells:
                return False
    return True


def _no_hole(cells: set[tuple[int, int]]) -> bool:
    """Every empty cell of the bounding box reaches the outside (flood fill)."""
    xs = [c[0] for c in cells]
    ys = [c[1] for c in cells]
    x0, x1, y0, y1 = min(xs) - 1, max(xs) + 1, min(ys) - 1, max(ys) + 1
    seen = {(x0, y0)}
    stack = [(x0, y0)]
    while stack:
        x, y = stack.pop()
        for nb in ((x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)):
            if x0 <= nb[0] <= x1 and y0 <= nb[1] <= y1 and nb not in cells and nb not in seen:
                seen.add(nb)
                stack.append(nb)
    empty = (x1 - x0 + 1) * (y1 - y0 + 1) - len(cells)
    return len(seen) == empty


@st.composite
def _polyomino(draw: st.DrawFn, max_cells: int = 14) -> Vertices:
    """A random polyomino grown cell by cell, simply connected and pinch-free."""
    target = draw(st.integers(2, max_cells))
    choices = draw(st.lists(st.integers(0, 10_000), min_size=target, max_size=target))
    cells = {(0, 0)}
    for choice in choices:
        frontier = sorted(
            {(x + dx, y + dy) for x, y in cells for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1))}
            - cells
        )
        # try candidates from the drawn index on; skip those that would pinch or enclose
        for i in range(len(frontier)):
            cand = frontier[(choice + i) % len(frontier)]
            grown = cells | {cand}
            if _no_pinch(grown) and _no_hole(grown):
                cells = grown
                break
    widths = draw(st.lists(st.sampled_from([1.0, 2.0, 0.5, 3.0]), min_size=8, max_size=8))
    poly = shapely.unary_union([shapely.box(x, y, x + 1, y + 1) for x, y in cells])
    ring = _simplify_ring(poly)
    # stretch the grid columns/rows unevenly (monotone maps keep it simple and orthogonal)
    xs = np.cumsum([0.0, *widths[:4]])
    ys = np.cumsum([0.0, *widths[4:]])
    min_x = min(c[0] for c in cells)
    min_y = min(c[1] for c in cells)
    return [[_warp(x - min_x, xs), _warp(y - min_y, ys)] for x, y in ring]


def _warp(t: float, knots: np.ndarray) -> float:
    """Monotone piecewise-linear map of grid coordinate ``t`` (beyond knots: unit steps)."""
    i = int(t)
    if i < len(knots) - 1:
        return float(knots[i] + (t - i) * (knots[i + 1] - knots[i]))
    return float(knots[-1] + (t - (len(knots) - 1)))


@st.composite
def _histogram(draw: st.DrawFn, max_columns: int = 8) -> Vertices:
    """A histogram polygon: columns of random widths and integer heights on a base."""
    m = draw(st.integers(2, max_columns))
    heights = draw(st.lists(st.integers(1, 6), min_size=m, max_size=m))
    widths = draw(st.lists(st.sampled_from([0.5, 1.0, 2.0, 3.0]), min_size=m, max_size=m))
    xs = np.cumsum([0.0, *widths])
    boxes = [shapely.box(xs[i], 0.0, xs[i + 1], heights[i]) for i in range(m)]
    return _simplify_ring(shapely.unary_union(boxes))


@st.composite
def orthogonal_polygons(draw: st.DrawFn) -> Vertices:
    """Random orthogonal polygons: polyominoes or histograms, random start and orientation.

    Input orientation and start vertex vary on purpose (the environment normalises them);
    use ``Environment(vertices).vertices`` for geometry.
    """
    vertices = draw(st.one_of(_polyomino(), _histogram()))
    shift = draw(st.integers(0, len(vertices) - 1))
    reverse = draw(st.booleans())
    out = _rotate_start(vertices, shift, reverse)
    assert is_simple(out), out
    return out


def with_collinear_vertices(
    strategy: st.SearchStrategy[Vertices], max_inserted: int = 6
) -> st.SearchStrategy[Vertices]:
    """Polygons of ``strategy`` with extra vertices inserted on some edges (angle pi).

    Inserted points sit at dyadic fractions of the edge, so on grid polygons they are
    exactly collinear and elsewhere collinear up to rounding.
    """

    @st.composite
    def build(draw: st.DrawFn) -> Vertices:
        vertices = draw(strategy)
        n = len(vertices)
        count = draw(st.integers(1, max_inserted))
        edges = draw(st.lists(st.integers(0, n - 1), min_size=count, max_size=count))
        fractions = draw(
            st.lists(st.sampled_from([k / 8 for k in range(1, 8)]), min_size=count, max_size=count)
        )
        extra: dict[int, set[float]] = {}
        for k, t in zip(edges, fractions, strict=True):
            extra.setdefault(k, set()).add(t)
        out: Vertices = []
        for k in range(n):
            a = np.asarray(vertices[k], dtype=float)
            b = np.asarray(vertices[(k + 1) % n], dtype=float)
            out.append([float(a[0]), float(a[1])])
            for t in sorted(extra.get(k, ())):
                p = a + t * (b - a)
                out.append([float(p[0]), float(p[1])])
        assert is_simple(out), out
        return out

    return build()


def _convex_base(draw: st.DrawFn) -> Vertices:
    """A random convex polygon (radial with all radii equal)."""
    n = draw(st.integers(4, 9))
    gaps = np.array(draw(st.lists(st.floats(1.0, 2.5), min_size=n, max_size=n)))
    angles = np.cumsum(gaps) / gaps.sum() * 2.0 * math.pi
    return np.column_stack([np.cos(angles), np.sin(angles)]).tolist()


@st.composite
def near_degenerate_polygons(draw: st.DrawFn) -> Vertices:
    """Valid polygons with near-degenerate features, about 1e-6..1e-3 of the diameter.

    One of: a vertex chamfered into a tiny edge; a very thin spike out of, or a very
    thin notch into, a convex polygon; a vertex pushed off an edge's midpoint by a tiny
    amount, inwards (barely reflex) or outwards (barely convex). Applied to a random
    radial polygon for the chamfer and the near-collinear vertex.
    """
    kind = draw(st.sampled_from(["chamfer", "spike", "notch", "bump"]))
    size = draw(st.sampled_from([1e-6, 1e-5, 1e-3]))
    if kind in ("spike", "notch"):
        base = _convex_base(draw)
    else:
        base = draw(radial_polygons(min_n=4, max_n=10))
    arr = np.asarray(base, dtype=float)
    n = len(arr)
    diam = float(np.hypot(*(arr.max(axis=0) - arr.min(axis=0))))
    k = draw(st.integers(0, n - 1))
    a, b = arr[k], arr[(k + 1) % n]
    e = b - a
    length = float(np.hypot(*e))
    t_hat = e / length
    inward = np.array([-t_hat[1], t_hat[0]])  # CCW: interior on the left
    mid = a + 0.5 * e
    if kind == "chamfer":
        prev = arr[k - 1]
        p1 = a + size * diam * (prev - a) / np.hypot(*(prev - a))
        p2 = a + size * diam * t_hat
        pts = [*arr[:k].tolist(), p1.tolist(), p2.tolist(), *arr[k + 1 :].tolist()]
    elif kind in ("spike", "notch"):
        half = 0.5 * size * diam
        depth = draw(st.floats(0.05, 0.3)) * diam * (1.0 if kind == "notch" else -1.0)
        tip = mid + depth * inward
        new = [(mid - half * t_hat).tolist(), tip.tolist(), (mid + half * t_hat).tolist()]
        pts = [*arr[: k + 1].tolist(), *new, *arr[k + 1 :].tolist()]
    else:  # bump: a nearly collinear vertex
        sign = draw(st.sampled_from([1.0, -1.0]))
        p = mid + sign * size * length * inward
        pts = [*arr[: k + 1].tolist(), p.tolist(), *arr[k + 1 :].tolist()]
    vertices = [[float(x), float(y)] for x, y in pts]
    if not is_simple(vertices, min_gap=1e-7):
        reject()
    return vertices


def simple_polygons() -> st.SearchStrategy[Vertices]:
    """Any simple polygon from the strategies above."""
    return st.one_of(
        radial_polygons(),
        orthogonal_polygons(),
        with_collinear_vertices(orthogonal_polygons()),
        with_collinear_vertices(radial_polygons()),
        near_degenerate_polygons(),
    )


def _triangles(
    vertices: Sequence[Sequence[float]] | shapely.Polygon,
) -> tuple[np.ndarray, np.ndarray]:
    """Triangles of a constrained Delaunay triangulation of P, (t, 3, 2), and areas.

    ``vertices`` may be a shapely Polygon, holes included (issue 19).
    """
    poly = vertices if isinstance(vertices, shapely.Polygon) else shapely.Polygon(vertices)
    tris = shapely.get_parts(shapely.constrained_delaunay_triangles(poly))
    coords = np.array([np.asarray(t.exterior.coords)[:3] for t in tris])
    areas = np.array([t.area for t in tris])
    return coords, areas


def sample_points(
    vertices: Sequence[Sequence[float]] | shapely.Polygon, count: int, rng: np.random.Generator
) -> np.ndarray:
    """``count`` points uniform in the closed polygon, shape (count, 2).

    ``vertices`` may be a shapely Polygon, holes included (issue 19).
    """
    coords, areas = _triangles(vertices)
    idx = rng.choice(len(areas), size=count, p=areas / areas.sum())
    r1, r2 = rng.random(count), rng.random(count)
    flip = r1 + r2 > 1.0
    r1, r2 = np.where(flip, 1.0 - r1, r1), np.where(flip, 1.0 - r2, r2)
    tri = coords[idx]
    return tri[:, 0] + r1[:, None] * (tri[:, 1] - tri[:, 0]) + r2[:, None] * (tri[:, 2] - tri[:, 0])


def points_in(vertices: Sequence[Sequence[float]]) -> st.SearchStrategy[list[float]]:
    """Strategy of points of the closed polygon (triangles picked by area)."""
    coords, areas = _triangles(vertices)
    weights = areas / areas.sum()
    cumulative = np.cumsum(weights)

    def build(u: float, r1: float, r2: float) -> list[float]:
        i = min(int(np.searchsorted(cumulative, u)), len(weights) - 1)
        if r1 + r2 > 1.0:
            r1, r2 = 1.0 - r1, 1.0 - r2
        a, b, c = coords[i]
        p = a + r1 * (b - a) + r2 * (c - a)
        return [float(p[0]), float(p[1])]

    unit = st.floats(0.0, 1.0)
    return st.builds(build, unit, unit, unit)


#: Type of a polygon-to-strategy function (for parametrising tests over strategies).
PolygonStrategy = Callable[[], st.SearchStrategy[Vertices]]


# ------------------------------------------------------------ polygons with holes
#: A polygon with holes in the shared files' form: ``{"vertices": outer, "holes": [...]}``.
HoledVertices = dict[str, list[list[list[float]]] | list[list[float]]]


def _hole_shape(
    kind: str, centre: np.ndarray, radius: float, angles: Sequence[float]
) -> shapely.Polygon:
    """A small hole: a convex polygon on a circle, an axis-aligned box or an L (not convex)."""
    cx, cy = float(centre[0]), float(centre[1])
    if kind == "convex":
        pts = [(cx + radius * math.cos(a), cy + radius * math.sin(a)) for a in angles]
        return shapely.Polygon(pts)
    if kind == "box":
        return shapely.box(cx - radius, cy - 0.6 * radius, cx + radius, cy + 0.6 * radius)
    r, h = radius, 0.5 * radius
    return shapely.Polygon(
        [(cx - r, cy - r), (cx + r, cy - r), (cx + r, cy - h), (cx - h, cy - h), (cx - h, cy + r),
         (cx - r, cy + r)]
    )  # fmt: skip


def _place_holes(
    outer: shapely.Polygon, candidates: Sequence[shapely.Polygon], gap: float
) -> list[shapely.Polygon]:
    """The candidates that fit: inside the outer ring and apart from the earlier ones by gap."""
    inner = outer.buffer(-gap)
    placed: list[shapely.Polygon] = []
    for hole in candidates:
        if not hole.is_valid or not inner.contains(hole):
            continue
        if any(hole.distance(other) <= gap for other in placed):
            continue
        placed.append(hole)
    return placed


def _as_holed(outer: Sequence[Sequence[float]], holes: Sequence[shapely.Polygon]) -> HoledVertices:
    return {
        "vertices": [[float(x), float(y)] for x, y in outer],
        "holes": [[[float(x), float(y)] for x, y in h.exterior.coords[:-1]] for h in holes],
    }


def random_holed_polygon(
    rng: np.random.Generator, *, n_outer: int = 16, n_holes: int = 4, orthogonal: bool = False
) -> HoledVertices:
    """A random polygon with holes (issue 19), seeded: a simple outer ring and small holes.

    ``orthogonal=False``: a radial outer ring (radii 0.55-1) and holes that are convex
    polygons, axis-aligned boxes or L shapes (the L's reflex corner is a convex vertex of
    P). ``orthogonal=True``: a staircase outer ring on the integer grid and integer boxes
    as holes, so rays through vertices run along walls and hole sides (degenerate on
    purpose). Holes keep ``1e-2 * diam`` from the outer ring and from each other; up to
    ``n_holes`` are placed (fewer if they do not fit after ``8 * n_holes`` tries).
    """
    if orthogonal:
        width, height = int(rng.integers(8, 13)), int(rng.integers(6, 10))
        steps = int(rng.integers(1, 4))
        outer_pts = [(0.0, 0.0), (float(width), 0.0)]
        x, y = float(width), 0.0
        for _ in range(steps):  # a staircase down the right side, from the top
            y = min(float(height), y + float(rng.integers(1, 3)))
            outer_pts.append((x, y))
            x -= float(rng.integers(1, 3))
            outer_pts.append((x, y))
        outer_pts += [(x, float(height)), (0.0, float(height))]
        outer = shapely.Polygon(outer_pts).simplify(0.0)
        candidates = []
        for _ in range(8 * n_holes):
            x0, y0 = int(rng.integers(1, width - 1)), int(rng.integers(1, height - 1))
            w, h = int(rng.integers(1, 3)), int(rng.integers(1, 3))
            candidates.append(shapely.box(x0, y0, x0 + w, y0 + h))
        holes = _place_holes(outer, candidates, 0.5)[:n_holes]
        ring = shapely.geometry.polygon.orient(outer, 1.0).exterior.coords[:-1]
        return _as_holed(ring, holes)
    gaps = rng.uniform(1.0, 2.5, n_outer)
    angles = np.cumsum(gaps) / gaps.sum() * 2.0 * math.pi
    radii = rng.uniform(0.55, 1.0, n_outer)
    ring = np.column_stack([radii * np.cos(angles), radii * np.sin(angles)])
    outer = shapely.Polygon(ring)
    candidates = []
    for _ in range(8 * n_holes):
        kind = str(rng.choice(["convex", "box", "ell"]))
        hole_angles = np.sort(rng.uniform(0.0, 2.0 * math.pi, int(rng.integers(3, 7))))
        candidates.append(
            _hole_shape(
                kind, rng.uniform(-0.7, 0.7, 2), float(rng.uniform(0.05, 0.15)), hole_angles
            )
        )
    holes = _place_holes(outer, candidates, 2e-2)[:n_holes]
    return _as_holed(ring.tolist(), holes)


@st.composite
def holed_polygons(draw: st.DrawFn) -> HoledVertices:
    """Hypothesis strategy of :func:`random_holed_polygon` (seed, sizes, kind drawn)."""
    seed = draw(st.integers(0, 2**32 - 1))
    orthogonal = draw(st.booleans())
    n_outer = draw(st.integers(6, 20))
    n_holes = draw(st.integers(1, 5))
    out = random_holed_polygon(
        np.random.default_rng(seed), n_outer=n_outer, n_holes=n_holes, orthogonal=orthogonal
    )
    if not out["holes"]:
        reject()
    return out
