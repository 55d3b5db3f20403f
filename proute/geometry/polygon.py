"""Validation and normalisation of the environment polygon (SPEC.md section 0).

:func:`normalize_polygon` turns user input into a (n, 2) float64 CCW ring without the
closing vertex, or raises :class:`~proute.errors.InvalidPolygon` naming the defect
(indices refer to the user's input order, before any reversal).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.ops import nearest_points

from proute.errors import InvalidPolygon

__all__ = [
    "MAX_ABS_COORDINATE",
    "as_ring_array",
    "normalize_polygon",
    "normalize_ring_array",
    "signed_area",
]

#: Coordinates beyond this magnitude are refused: with eps = 1e-9 diam, float64 keeps
#: about 6 significant digits of slack only up to here.
MAX_ABS_COORDINATE = 1e9


def signed_area(vertices: NDArray[np.float64]) -> float:
    """Shoelace signed area; positive for a CCW ring."""
    x, y = vertices[:, 0], vertices[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _as_array(vertices: Any) -> NDArray[np.float64]:
    if isinstance(vertices, dict) and vertices.get("type") == "Polygon":
        rings = vertices.get("coordinates") or []
        if len(rings) > 1:
            raise InvalidPolygon(
                f"holes are not supported yet: the polygon has {len(rings) - 1} hole(s)",
                code="holes_not_supported",
                holes=len(rings) - 1,
            )
        vertices = rings[0] if rings else []
    return as_ring_array(vertices)


def as_ring_array(vertices: Any) -> NDArray[np.float64]:
    """One ring's ``[x, y]`` pairs as an (m, 2) float array, or ``malformed``.

    Raises
    ------
    InvalidPolygon
        ``malformed`` when the input is not a list of number pairs.
    """
    try:
        arr = np.asarray(vertices, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidPolygon(
            f"vertices must be a list of [x, y] number pairs ({exc})", code="malformed"
        ) from None
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise InvalidPolygon(
            f"vertices must be a list of [x, y] pairs, got an array of shape {arr.shape}",
            code="malformed",
        )
    return arr


def _check_values(arr: NDArray[np.float64]) -> None:
    bad = np.nonzero(~np.isfinite(arr).all(axis=1))[0]
    if bad.size:
        k = int(bad[0])
        raise InvalidPolygon(
            f"vertex {k} has a non-finite coordinate {arr[k].tolist()}",
            code="non_finite",
            vertex=k,
        )
    huge = np.nonzero((np.abs(arr) > MAX_ABS_COORDINATE).any(axis=1))[0]
    if huge.size:
        k = int(huge[0])
        raise InvalidPolygon(
            f"vertex {k} has a coordinate beyond ±{MAX_ABS_COORDINATE:g}: {arr[k].tolist()}",
            code="huge_coordinates",
            vertex=k,
        )


def _check_duplicates(arr: NDArray[np.float64], eps: float) -> None:
    n = len(arr)
    step = np.hypot(*(np.roll(arr, -1, axis=0) - arr).T)
    short = np.nonzero(step <= eps)[0]
    if short.size:
        k = int(short[0])
        raise InvalidPolygon(
            f"vertices {k} and {(k + 1) % n} coincide at {arr[k].tolist()}",
            code="duplicate_vertex",
            vertices=[k, (k + 1) % n],
        )
    # non-consecutive repeats: sort lexicographically and compare neighbours
    order = np.lexsort((arr[:, 1], arr[:, 0]))
    srt = arr[order]
    same = np.nonzero(np.hypot(*(srt[1:] - srt[:-1]).T) <= eps)[0]
    if same.size:
        i, j = sorted((int(order[same[0]]), int(order[same[0] + 1])))
        raise InvalidPolygon(
            f"vertices {i} and {j} coincide at {arr[i].tolist()}",
            code="duplicate_vertex",
            vertices=[i, j],
        )


def _all_collinear(arr: NDArray[np.float64], eps: float) -> bool:
    """Whether every vertex lies within ``eps`` of one line."""
    rel = arr - arr[0]
    far = rel[int(np.argmax(np.hypot(*rel.T)))]
    norm = float(np.hypot(*far))
    if norm <= eps:
        return True
    return bool(np.all(np.abs(rel[:, 0] * far[1] - rel[:, 1] * far[0]) <= eps * norm))


def _check_simple(arr: NDArray[np.float64], eps: float) -> None:
    """Refuse crossing or touching edges, and spikes (adjacent edges folding back)."""
    n = len(arr)
    nxt = np.roll(arr, -1, axis=0)
    lines = shapely.linestrings(np.stack([arr, nxt], axis=1))
    tree = shapely.STRtree(lines)
    left, right = tree.query(lines, predicate="dwithin", distance=eps)
    keep = left < right
    left, right = left[keep], right[keep]
    # report the lowest pair first: deterministic, and a fold at a vertex (adjacent
    # edges) is named before the touch it also causes further along
    order = np.lexsort((right, left))
    left, right = left[order], right[order]
    for i, j in zip(left.tolist(), right.tolist(), strict=True):
        adjacent = j == i + 1 or (i == 0 and j == n - 1)
        if adjacent:
            first, second = (i, j) if j == i + 1 else (j, i)
            u = arr[first] - nxt[first]  # from the shared vertex back along the first edge
            w = nxt[second] - arr[second]  # from the shared vertex along the second edge
            lu, lw = np.hypot(*u), np.hypot(*w)
            folds = abs(u[0] * w[1] - u[1] * w[0]) <= eps * max(lu, lw) and float(u @ w) > 0
            if folds:
                shared = (first + 1) % n
                raise InvalidPolygon(
                    f"edges {first} and {second} overlap: the boundary folds back at "
                    f"vertex {shared} {arr[shared].tolist()}",
                    code="self_intersection",
                    edges=[first, second],
                )
            continue
        hit = shapely.intersection(lines[i], lines[j])
        if hit.is_empty:  # within eps but not touching: report the nearest points
            pa, _ = nearest_points(lines[i], lines[j])
            where = [pa.x, pa.y]
            verb = "touch"
        else:
            c = hit.centroid if hit.geom_type != "Point" else hit
            where = [c.x, c.y]
            verb = "cross" if hit.geom_type == "Point" else "overlap"
        raise InvalidPolygon(
            f"edges {i} and {j} {verb} at ({where[0]:.6g}, {where[1]:.6g})",
            code="self_intersection",
            edges=[i, j],
            point=where,
        )


def normalize_polygon(vertices: Sequence[Sequence[float]] | Any) -> NDArray[np.float64]:
    """Validate a simple polygon and return it CCW without the closing vertex.

    Implements the input rules of SPEC.md section 0: a repeated closing vertex is
    dropped, a clockwise ring is reversed, collinear consecutive vertices are kept.

    Parameters
    ----------
    vertices
        Sequence of ``[x, y]`` pairs, or a GeoJSON Polygon mapping (outer ring only).

    Returns
    -------
    (n, 2) float64 array, counter-clockwise, read-only.

    Raises
    ------
    InvalidPolygon
        With ``code`` one of ``malformed``, ``too_few_vertices``, ``non_finite``,
        ``huge_coordinates``, ``duplicate_vertex``, ``zero_area``,
        ``self_intersection``, ``holes_not_supported``.
    """
    return normalize_ring_array(_as_array(vertices))


def normalize_ring_array(arr: NDArray[np.float64], eps: float | None = None) -> NDArray[np.float64]:
    """The checks of :func:`normalize_polygon` on one ring given as an (m, 2) array.

    Parameters
    ----------
    arr
        (m, 2) float array (a closing vertex equal to the first is dropped).
    eps
        Length tolerance of the checks; ``None`` for the ring's own ``1e-9 * diam``
        (:func:`normalize_polygon`). A hole is checked with its polygon's eps (issue 19).

    Returns
    -------
    (k, 2) float64 array, counter-clockwise, read-only.

    Raises
    ------
    InvalidPolygon
        As :func:`normalize_polygon` (every code but ``malformed`` and
        ``holes_not_supported``).
    """
    _check_values(arr)
    if len(arr) >= 2 and np.array_equal(arr[0], arr[-1]):
        arr = arr[:-1]
    if len(arr) < 3:
        raise InvalidPolygon(
            f"a polygon needs at least 3 distinct vertices, got {len(arr)}",
            code="too_few_vertices",
            count=len(arr),
        )
    diam = float(np.hypot(*(arr.max(axis=0) - arr.min(axis=0))))
    if eps is None:
        eps = 1e-9 * diam
    _check_duplicates(arr, eps)
    area = signed_area(arr)
    degenerate = abs(area) <= 1e-12 * diam * diam
    # a crossing ring can have zero *signed* area (a symmetric bowtie): only call it
    # zero area when it is, and otherwise let _check_simple name the crossing edges
    if degenerate and _all_collinear(arr, eps):
        raise InvalidPolygon(f"the polygon has zero area ({area:.3g})", code="zero_area", area=area)
    _check_simple(arr, eps)
    if degenerate:
        raise InvalidPolygon(f"the polygon has zero area ({area:.3g})", code="zero_area", area=area)
    if area < 0:
        arr = arr[::-1]
    out = np.ascontiguousarray(arr, dtype=np.float64)
    out.setflags(write=False)
    return out
