"""The costly part of a tracking context, computed once and stored with its plan (issue 15).

:func:`precompute` is what :meth:`~proute.tracking.TrackingContext.build` spends its time
on: the pair paths with their regions and cores (:mod:`proute.tracking.pairs`: shadows
of every representative's vertex along the tree, decision 7's cores) and the reach
vectors R_c of every pocket (SPEC.md section 5: one sight test per reflex vertex and
chord end). Everything else of a context is derived from these and the plan document
in a fraction of that time.

:func:`encode` turns a :class:`Precomputed` into bytes (a compressed ``.npz``, no
pickle: every field is a number array) tagged with the plan's fingerprint
(:func:`~proute.tracking.context.plan_fingerprint`), and :func:`decode` turns them back
into the same arrays and tuples, refusing bytes made for another plan or in another
format. The planning worker of the service stores them next to the plan, so that a
server process answers the plan's first /track without computing them again.

Issue 15 measured the first /track on a 400-vertex plan at 221-244 s per server
process; bench/track_first.py prints the build, the load from stored bytes and the
first /track of both ways, with the size of the bytes against the plan document's.
"""

from __future__ import annotations

import io
import json
import zipfile
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from proute.errors import InvalidState
from proute.geometry import Environment, Pocket
from proute.route import Route
from proute.tracking.pairs import PairPath, _pair_paths

__all__ = ["FORMAT", "Precomputed", "decode", "encode", "precompute"]

FloatArray = NDArray[np.float64]

#: Version of the stored layout; bytes of another version are refused (then rebuilt).
FORMAT = 1


@dataclass(frozen=True, eq=False)
class Precomputed:
    """The geometric results a :class:`~proute.tracking.TrackingContext` is built from.

    Attributes
    ----------
    pairs
        The candidate pair paths (:func:`~proute.tracking.pairs._pair_paths`).
    pockets
        The unique pockets their regions index.
    reach
        (len(pockets), r) R_c per pocket over the r reflex vertices of the geodesic
        index (``inf`` where unreachable; SPEC.md section 5).
    """

    pairs: tuple[PairPath, ...]
    pockets: tuple[Pocket, ...]
    reach: FloatArray


def precompute(env: Environment, route: Route) -> Precomputed:
    """Pair paths, regions, cores and reach vectors of a route (SPEC.md sections 4-7)."""
    pairs, pockets = _pair_paths(env, route)
    geodesic = env.geodesic
    r = len(geodesic.reflex)
    reach = np.full((len(pockets), r), np.inf)
    for m, pocket in enumerate(pockets):
        if r:
            reach[m] = geodesic.chord_distances(pocket.chord).reach
    return Precomputed(tuple(pairs), tuple(pockets), reach)


def _offsets(sizes: list[int]) -> NDArray[np.int64]:
    return np.concatenate(([0], np.cumsum(np.asarray(sizes, dtype=np.int64)))).astype(np.int64)


def encode(data: Precomputed, fingerprint: str) -> bytes:
    """``data`` as compressed ``.npz`` bytes, tagged with the plan's ``fingerprint``.

    Pair paths are stored as their vertex sequences (``cum`` is recomputed from the route
    by the same arithmetic), regions and rings as flat arrays with offsets.
    """
    pairs, pockets = data.pairs, data.pockets
    paths = [np.asarray(p.vertices, dtype=np.int64) for p in pairs]
    regions = [m for p in pairs for region in p.regions for m in region]
    rings = [np.asarray(p.ring, dtype=float).reshape(-1, 2) for p in pockets]
    meta = {"format": FORMAT, "fingerprint": fingerprint}
    arrays: dict[str, NDArray[Any]] = {
        "meta": np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8),
        "pair_ends": np.array([(p.i, p.j) for p in pairs], dtype=np.int64).reshape(-1, 2),
        "pair_cores": np.array([p.cores for p in pairs], dtype=float).reshape(-1, 2),
        "path_offsets": _offsets([len(x) for x in paths]),
        "path_vertices": np.concatenate([np.zeros(0, dtype=np.int64), *paths]),
        "region_sizes": np.array(
            [[len(r) for r in p.regions] for p in pairs], dtype=np.int64
        ).reshape(-1, 2),
        "region_ids": np.asarray(regions, dtype=np.int64),
        "pocket_span": np.array([(p.start, p.end) for p in pockets], dtype=float).reshape(-1, 2),
        "pocket_chords": np.array([p.chord for p in pockets], dtype=float).reshape(-1, 2, 2),
        "ring_offsets": _offsets([len(x) for x in rings]),
        "ring_points": np.concatenate([np.zeros((0, 2)), *rings]),
        "reach": np.asarray(data.reach, dtype=float),
    }
    # the smallest integer type that holds the vertex and pocket ids: the paths are the
    # bulk of the bytes (pairs x path length)
    for name in ("path_vertices", "region_ids"):
        values = arrays[name]
        top = int(values.max()) if values.size else 0
        arrays[name] = values.astype(np.uint16 if top < 2**16 else np.int64)
    buffer = io.BytesIO()
    np.savez_compressed(buffer, allow_pickle=False, **arrays)
    return buffer.getvalue()


def _open(blob: bytes) -> dict[str, NDArray[np.generic]]:
    try:
        with np.load(io.BytesIO(blob), allow_pickle=False) as archive:
            return {name: archive[name] for name in archive.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise InvalidState(f"stored tracking context unreadable: {exc!r}") from exc


def _meta(arrays: dict[str, NDArray[np.generic]]) -> dict[str, object]:
    try:
        meta = json.loads(arrays["meta"].tobytes())
    except (KeyError, ValueError) as exc:
        raise InvalidState(f"stored tracking context without its header: {exc!r}") from exc
    found = meta.get("format") if isinstance(meta, dict) else None
    if found != FORMAT:
        raise InvalidState(
            f"stored tracking context of format {found!r}, this build reads format {FORMAT}"
        )
    return dict(meta)


def decode(blob: bytes, route: Route, fingerprint: str, n_reflex: int) -> Precomputed:
    """The :class:`Precomputed` that :func:`encode` stored in ``blob``.

    Parameters
    ----------
    blob
        The bytes of :func:`encode`.
    route
        The plan's route (the pair paths' ``cum`` are recomputed on it).
    fingerprint
        The plan's fingerprint; bytes tagged with another are refused.
    n_reflex
        Reflex vertices of the plan's geodesic index (the width of ``reach``).

    Raises
    ------
    InvalidState
        Unreadable bytes, another format, another plan's fingerprint, or arrays whose
        shapes or ids do not fit the route.
    """
    arrays = _open(blob)
    meta = _meta(arrays)
    if meta.get("fingerprint") != fingerprint:
        raise InvalidState(
            f"stored tracking context is for plan fingerprint {meta.get('fingerprint')!r}, "
            f"not {fingerprint!r}"
        )
    try:
        return _unpack(arrays, route, n_reflex)
    except (KeyError, IndexError, ValueError) as exc:
        raise InvalidState(f"stored tracking context malformed: {exc!r}") from exc


def _unpack(arrays: dict[str, NDArray[np.generic]], route: Route, n_reflex: int) -> Precomputed:
    """The :class:`Precomputed` of :func:`decode`, its arrays checked against the route."""
    ends = arrays["pair_ends"].astype(np.int64)
    cores = arrays["pair_cores"].astype(float)
    path_offsets = arrays["path_offsets"].astype(np.int64)
    flat = arrays["path_vertices"].astype(np.int64)
    region_sizes = arrays["region_sizes"].astype(np.int64)
    region_ids = arrays["region_ids"].astype(np.int64)
    span = arrays["pocket_span"].astype(float)
    chords = arrays["pocket_chords"].astype(float)
    ring_offsets = arrays["ring_offsets"].astype(np.int64)
    ring_points = arrays["ring_points"].astype(float)
    reach = np.ascontiguousarray(arrays["reach"], dtype=float)
    n_pairs, n_pockets = len(ends), len(span)
    _check(ends.shape == (n_pairs, 2) and cores.shape == (n_pairs, 2), "pair arrays")
    _check(region_sizes.shape == (n_pairs, 2), "region sizes")
    _check(int(region_sizes.sum()) == len(region_ids), "region ids")
    _check(_is_offsets(path_offsets, n_pairs, len(flat)), "path offsets")
    _check(_is_offsets(ring_offsets, n_pockets, len(ring_points)), "ring offsets")
    _check(chords.shape == (n_pockets, 2, 2), "pocket chords")
    _check(reach.shape == (n_pockets, n_reflex), "reach")
    _check(flat.size == 0 or 0 <= flat.min() <= flat.max() < route.n_vertices, "path vertices")
    _check(region_ids.size == 0 or 0 <= region_ids.min() <= region_ids.max() < n_pockets, "ids")
    n_reps = len(route.representatives)
    _check(ends.size == 0 or 0 <= ends.min() <= ends.max() < n_reps, "pair ends")
    ring_bounds = ring_offsets.tolist()
    pockets = tuple(
        Pocket(float(s), float(e), chord, ring_points[lo:hi])
        for (s, e), chord, lo, hi in zip(
            span.tolist(), chords, ring_bounds[:-1], ring_bounds[1:], strict=True
        )
    )
    region_bounds = _offsets(region_sizes.reshape(-1).tolist()).tolist()
    ids = region_ids.tolist()
    # one int object per route vertex, shared by all paths (as for a built context's
    # pair lists, TrackingContext._assemble)
    shared = list(range(route.n_vertices))
    vertex_lists = list(map(shared.__getitem__, flat.tolist()))
    cums = _path_cums(route, flat, path_offsets)
    pairs = []
    for q, ((i, j), (core_i, core_j), lo, hi) in enumerate(
        zip(
            ends.tolist(),
            cores.tolist(),
            path_offsets[:-1].tolist(),
            path_offsets[1:].tolist(),
            strict=True,
        )
    ):
        path = vertex_lists[lo:hi]
        _check(len(path) >= 2, "a pair path of fewer than two vertices")
        a, b, c = region_bounds[2 * q : 2 * q + 3]
        regions = (tuple(ids[a:b]), tuple(ids[b:c]))
        pairs.append(PairPath(i, j, tuple(path), cums[lo:hi], regions, (core_i, core_j)))
    return Precomputed(tuple(pairs), pockets, reach)


def _path_cums(route: Route, flat: NDArray[np.int64], offsets: NDArray[np.int64]) -> FloatArray:
    """Every path's ``cum`` (:func:`~proute.tracking.pairs._path_cum`) in one flat array.

    The same floats: the steps' differences and ``hypot`` are elementwise either way, and
    each path's running sum is its own ``cumsum`` from 0 (written in place), not a
    difference of one running sum over all paths.
    """
    points = route.vertices[flat]
    steps = points[1:] - points[:-1]
    lengths = np.hypot(steps[:, 0], steps[:, 1])
    out = np.zeros(len(flat))
    for lo, hi in zip(offsets[:-1].tolist(), offsets[1:].tolist(), strict=True):
        if hi - lo > 1:
            np.cumsum(lengths[lo : hi - 1], out=out[lo + 1 : hi])
    return out


def _is_offsets(offsets: NDArray[np.int64], n: int, total: int) -> bool:
    return (
        offsets.shape == (n + 1,)
        and int(offsets[0]) == 0
        and int(offsets[-1]) == total
        and bool(np.all(np.diff(offsets) >= 0))
    )


def _check(ok: bool, what: str) -> None:
    if not ok:
        raise ValueError(f"{what} do not fit the plan")
