"""Standard named scenes shared by every test module (STYLE.md, "Tests").

Each scene is a plain list of ``[x, y]`` vertices exactly as a user could send it; most
are counter-clockwise without a closing vertex, and ``l_shape_cw_closed`` is given
clockwise with a repeated closing vertex on purpose (SPEC.md section 0). Build an
:class:`proute.Environment` from them with :func:`environment` (cached) or directly.

:func:`shared_polygons` yields the shared benchmark polygons from ``../shared/polygons``
(relative to the repository root) and yields nothing when that folder is absent, so
callers can ``pytest.skip``.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Iterator
from functools import cache
from pathlib import Path

import numpy as np

from proute import Environment

__all__ = [
    "SCENES",
    "SCENE_NAMES",
    "SHARED_POLYGONS",
    "environment",
    "load_polygon_file",
    "scene",
    "shared_polygons",
]

#: Named scenes. Comments give the reflex vertices by index (CCW input order).
SCENES: dict[str, list[list[float]]] = {
    # convex: no reflex vertex, no cut
    "square": [[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]],
    "triangle": [[0.0, 0.0], [4.0, 0.0], [1.0, 3.0]],
    # one reflex vertex 3 at (2, 2); cuts (2, 2)-(0, 2) and (2, 2)-(2, 0)
    "l_shape": [[0.0, 0.0], [4.0, 0.0], [4.0, 2.0], [2.0, 2.0], [2.0, 4.0], [0.0, 4.0]],
    # the L-shape clockwise, closing vertex repeated (normalises to "l_shape" rotated)
    "l_shape_cw_closed": [
        [0.0, 0.0],
        [0.0, 4.0],
        [2.0, 4.0],
        [2.0, 2.0],
        [4.0, 2.0],
        [4.0, 0.0],
        [0.0, 0.0],
    ],
    # base [0, 10] x [0, 2] with four teeth up to y = 5 at x in [0,1], [3,4], [6,7], [9,10];
    # reflex 4 (9,2), 5 (7,2), 8 (6,2), 9 (4,2), 12 (3,2), 13 (1,2); collinear walls on y = 2
    "comb": [
        [0.0, 0.0],
        [10.0, 0.0],
        [10.0, 5.0],
        [9.0, 5.0],
        [9.0, 2.0],
        [7.0, 2.0],
        [7.0, 5.0],
        [6.0, 5.0],
        [6.0, 2.0],
        [4.0, 2.0],
        [4.0, 5.0],
        [3.0, 5.0],
        [3.0, 2.0],
        [1.0, 2.0],
        [1.0, 5.0],
        [0.0, 5.0],
    ],
    # orthogonal corridor of width 1 winding inwards from the mouth at x = 0, y in [0, 1];
    # six reflex (inner) corners: 9 (4,4), 10 (4,3), 11 (1,3), 12 (1,6), 13 (6,6), 14 (6,1)
    "spiral": [
        [0.0, 0.0],
        [7.0, 0.0],
        [7.0, 7.0],
        [0.0, 7.0],
        [0.0, 2.0],
        [5.0, 2.0],
        [5.0, 5.0],
        [2.5, 5.0],
        [2.5, 4.0],
        [4.0, 4.0],
        [4.0, 3.0],
        [1.0, 3.0],
        [1.0, 6.0],
        [6.0, 6.0],
        [6.0, 1.0],
        [0.0, 1.0],
    ],
    # rooms [0,4]x[0,4] and [8,12]x[0,4] joined by the corridor [4,8]x[1.5,2.5]; collinear
    # vertices 1, 4, 7, 12 (angle pi); reflex 3 (4,1.5), 5 (8,1.5), 11 (8,2.5), 13 (4,2.5).
    # The cuts along x = 4 and x = 8 run along the collinear room walls.
    "rooms_corridor": [
        [0.0, 0.0],
        [2.0, 0.0],
        [4.0, 0.0],
        [4.0, 1.5],
        [6.0, 1.5],
        [8.0, 1.5],
        [8.0, 0.0],
        [10.0, 0.0],
        [12.0, 0.0],
        [12.0, 4.0],
        [8.0, 4.0],
        [8.0, 2.5],
        [6.0, 2.5],
        [4.0, 2.5],
        [4.0, 4.0],
        [0.0, 4.0],
    ],
    # two offset rectangles [0,4]x[0,2] and [2,6]x[2,4] meeting along y = 2, x in [2, 4];
    # reflex 2 (4,2) and 6 (2,2). Each horizontal cut grazes the other reflex vertex and
    # runs along a collinear wall to where it leaves P.
    "step": [
        [0.0, 0.0],
        [4.0, 0.0],
        [4.0, 2.0],
        [6.0, 2.0],
        [6.0, 4.0],
        [2.0, 4.0],
        [2.0, 2.0],
        [0.0, 2.0],
    ],
    # U: base [0,6]x[0,2], arms x in [0,2] and [4,6] up to y = 6; reflex 4 (4,2), 5 (2,2)
    "u_shape": [
        [0.0, 0.0],
        [6.0, 0.0],
        [6.0, 6.0],
        [4.0, 6.0],
        [4.0, 2.0],
        [2.0, 2.0],
        [2.0, 6.0],
        [0.0, 6.0],
    ],
    # floor plan: corridor [0,12]x[0,2]; rooms [0,5]x[3,8] and [7,12]x[3,8] open onto it
    # through doors x in [2,3] and [9,10] (walls of thickness 1 at y in [2, 3])
    "two_rooms_corridor": [
        [0.0, 0.0],
        [12.0, 0.0],
        [12.0, 2.0],
        [10.0, 2.0],
        [10.0, 3.0],
        [12.0, 3.0],
        [12.0, 8.0],
        [7.0, 8.0],
        [7.0, 3.0],
        [9.0, 3.0],
        [9.0, 2.0],
        [3.0, 2.0],
        [3.0, 3.0],
        [5.0, 3.0],
        [5.0, 8.0],
        [0.0, 8.0],
        [0.0, 3.0],
        [2.0, 3.0],
        [2.0, 2.0],
        [0.0, 2.0],
    ],
}

#: Scene names in a stable order (for ``pytest.mark.parametrize``).
SCENE_NAMES: tuple[str, ...] = tuple(SCENES)

#: The shared benchmark polygons (may be absent; see :func:`shared_polygons`).
SHARED_POLYGONS: Path = Path(__file__).resolve().parents[1] / ".." / "shared" / "polygons"


def scene(name: str) -> list[list[float]]:
    """A fresh copy of the vertices of scene ``name`` (safe to mutate)."""
    return [list(p) for p in SCENES[name]]


@cache
def environment(name: str) -> Environment:
    """The :class:`~proute.Environment` of scene ``name``, built once per session."""
    return Environment(SCENES[name])


def load_polygon_file(path: Path) -> list[list[float]]:
    """The outer ring of a shared-polygons JSON file (``{"vertices": ...}``)."""
    data = json.loads(Path(path).read_text())
    return [[float(x), float(y)] for x, y in data["vertices"]]


def shared_polygons(
    max_n: int | None = None, sets: Iterable[str] | None = None
) -> Iterator[tuple[str, list[list[float]]]]:
    """Yield ``(name, vertices)`` for the shared benchmark polygons without holes.

    Parameters
    ----------
    max_n
        Skip polygons with more vertices than this.
    sets
        Only these sets (manifest ``set`` field, e.g. ``"agplib_simplerand"``).

    Yields
    ------
    ``(name, vertices)`` in manifest order; nothing at all when the folder (or its
    ``manifest.json``) is absent, so callers can ``pytest.skip``.
    """
    manifest = SHARED_POLYGONS / "manifest.json"
    if not manifest.is_file():
        return
    wanted = None if sets is None else set(sets)
    for entry in json.loads(manifest.read_text()):
        if entry.get("holes", 0):
            continue
        if max_n is not None and entry["n"] > max_n:
            continue
        if wanted is not None and entry["set"] not in wanted:
            continue
        path = SHARED_POLYGONS / entry["file"]
        if path.is_file():
            yield entry["name"], load_polygon_file(path)


def probe_points(env: Environment, rng: np.random.Generator, k: int = 120) -> np.ndarray:
    """Points to test predicates at: random points of the bounding box (some outside P),
    vertices, edge midpoints, edge points at random parameters and lattice points (on the
    walls of the orthogonal scenes)."""
    lo, hi = np.array(env.bounds[:2]), np.array(env.bounds[2:])
    box = lo + rng.random((k, 2)) * (hi - lo)
    t = rng.random((len(env.starts), 1))
    on_edges = env.starts + t * (env.ends - env.starts)
    mids = 0.5 * (env.starts + env.ends)
    return np.vstack([box, env.vertices, mids, on_edges, np.round(box)])
