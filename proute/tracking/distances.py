"""Region distances d(x, R'_ij(p_e)) from a point to the pockets of the regions (SPEC.md 5).

Free functions of explicit arrays, the arithmetic behind
:meth:`~proute.tracking.TrackingContext.pocket_distances` (which keeps the per-plan
arrays, the per-point cache and the per-``ids`` layouts): :func:`distance_layout` (the
terms that depend on the asked pockets only), :func:`layout_distances` (the compiled
kernel where its exact sight filter decides, else :func:`batched_distances`: numpy and one
batch of GEOS sight tests) and :func:`reference_distances` (the form before the
batching, kept as the test oracle). All three give the same floats
(tests/test_tracking_distances.py).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from proute.geometry import Pocket
from proute.geometry.geodesic import GeodesicIndex
from proute.geometry.sight import segments_in_grown
from proute.tracking.kernels import _pocket_distances_kernel

__all__ = ["batched_distances", "distance_layout", "layout_distances", "reference_distances"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


#: :func:`distance_layout`: p, q, q - p, scale, fixed targets, each
#: pocket's p and q row, each reflex vertex's row (or -1), the rows of ``reach``.
_Layout = tuple[
    FloatArray,
    FloatArray,
    FloatArray,
    FloatArray,
    FloatArray,
    IntArray,
    IntArray,
    IntArray,
    FloatArray,
]


def _project_many(x: FloatArray, chords: FloatArray) -> FloatArray:
    """Nearest point of every chord to x."""
    p, q = chords[:, 0], chords[:, 1]
    d = q - p
    len2 = np.einsum("ij,ij->i", d, d)
    t = np.clip(np.einsum("ij,ij->i", x - p, d) / np.where(len2 > 0, len2, 1.0), 0.0, 1.0)
    return p + t[:, None] * d


def distance_layout(
    ids: IntArray,
    chords: FloatArray,
    chord_steps: FloatArray,
    chord_scale: FloatArray,
    fixed_points: FloatArray,
    chord_end_rows: IntArray,
    reflex_rows: IntArray,
    reach: FloatArray,
) -> _Layout:
    """The terms of :func:`layout_distances` that depend on the pockets ``ids`` only.

    (p, q, q - p, _project_many's denominator, the distinct chord ends (rows of the
    batch), each pocket's p and q row, each reflex vertex's row or -1, and the rows of
    ``reach``), all arrays aligned with ``ids``. The other arguments are the context's
    per-plan arrays (:class:`~proute.tracking.TrackingContext`): every pocket's chord,
    its q - p and denominator, the distinct fixed sight targets (chord ends and reflex
    vertices), each chord end's and reflex vertex's row among them, and the reach
    vectors R_c of SPEC.md section 5. The context memoises the result per ``ids``.
    """
    ends = chord_end_rows[ids]  # (k, 2) rows into fixed_points
    used = np.unique(ends)
    slot = np.full(len(fixed_points), -1, dtype=np.int64)
    slot[used] = np.arange(used.size)
    picked = chords[ids]
    return (
        np.ascontiguousarray(picked[:, 0]),
        np.ascontiguousarray(picked[:, 1]),
        chord_steps[ids],
        chord_scale[ids],
        fixed_points[used],
        slot[ends[:, 0]],
        slot[ends[:, 1]],
        slot[reflex_rows],
        reach[ids],
    )


def layout_distances(
    x: FloatArray, inside: NDArray[np.bool_], layout: _Layout, geodesic: GeodesicIndex
) -> FloatArray:
    """d(x, pocket) for the pockets of ``layout`` (0 where ``inside``).

    Compiled (:func:`~proute.tracking.kernels._pocket_distances_kernel`) where its exact
    sight filter decides every segment, else :func:`batched_distances`; both give the
    floats of :func:`reference_distances` (tests/test_tracking_distances.py). Why: the
    numpy form spends ~80 us per new point in ~40 small-array calls; measured over 516
    points of randsimple-40-1 (all pockets and a third of them) 110 us numpy against
    24 us compiled, and 455 against 208 us on the 200-vertex srpg_iso_aligned0000199,
    whose boundary points left 181 of 956 queries to the fallback (collinear walls).
    """
    edges = geodesic.fan._edges
    if edges is not None:
        ok, legs = _pocket_distances_kernel(
            float(x[0]), float(x[1]), *layout, *geodesic._columns, geodesic.eps, *edges, inside
        )
        if ok:
            return legs  # type: ignore[no-any-return]
    return batched_distances(x, inside, layout, geodesic)


def batched_distances(
    x: FloatArray, inside: NDArray[np.bool_], layout: _Layout, geodesic: GeodesicIndex
) -> FloatArray:
    """:func:`layout_distances` with numpy and one batch of sight tests.

    The form before :func:`~proute.tracking.kernels._pocket_distances_kernel`, and its
    fallback when the kernel's exact filter leaves a sight test undecided: those rows are
    GEOS's here.

    Every line of sight a new point needs (to each chord's foot and ends, and the
    untested tangent legs of :meth:`GeodesicIndex.point_legs`) is tested in *one* batch,
    and each distinct segment once: a chord end shared by several chords, a
    chord end that is a reflex vertex (about half are), and a foot that is exactly a
    chord end (clipped) reuse one row. The booleans are those of
    :func:`~proute.geometry.sight.segments_in_grown` on the same segments (a
    deduplicated row *is* the same segment [x, point]) and the arithmetic is
    unchanged (per pocket the same elementwise operations on the same values), so the
    distances are the same floats (tests/test_tracking_distances.py compares with
    :func:`reference_distances`). The part that depends on ``ids`` only (the
    chords' terms, the rows of the fixed targets) is memoised per ``ids``
    (:func:`distance_layout`; the sets a step asks for repeat), and the chord ends of
    pockets that contain x are tested too (their distance stays 0): a few more
    segments, but no per-step bookkeeping.

    Why: GEOS costs ~1 us per segment plus ~0.4 us to build its linestring (more for
    hidden segments, ~70% of them), and a call ~3 us more through shapely's wrappers.
    On agplib randsimple-40-1 (seed 1, random waypoints) a new point tested ~54
    segments in two calls; now ~33 in one, and the whole step (p50 of
    :func:`proute.simulate.simulate`, median of 3 runs, load ~0.7) went from 288 to
    ~230 us (this and the wrapper-free shapely calls; 1479 to ~1050 us on sbgdb_ortho
    srpg_iso_aligned0000199). That test is now compiled
    (:class:`~proute.geometry.fan.FanSight`), and so is the whole form where it can be
    (:func:`~proute.tracking.kernels._pocket_distances_kernel`).
    """
    p, q, d, scale, fixed, slot_p, slot_q, reflex_slot, reach = layout
    # _project_many with its per-chord terms precomputed (the same operations)
    t = np.clip(np.einsum("ij,ij->i", x - p, d) / scale, 0.0, 1.0)
    feet = p + t[:, None] * d
    # a foot clipped to an end is that end's coordinates (p + 0 d == p): it shares the
    # end's row when equal in both coordinates (== also merges -0.0 and 0.0, which no
    # orientation test tells apart)
    at_p = (feet == p).all(axis=1)
    at_q = (feet == q).all(axis=1) & ~at_p
    free = ~(at_p | at_q)
    foot_row = np.where(at_p, slot_p, np.where(at_q, slot_q, len(fixed) - 1 + np.cumsum(free)))
    positions, leg_lengths, seen = geodesic.point_legs_and_sight(
        x, np.concatenate([fixed, feet[free]]), reflex_slot
    )
    visible = np.concatenate([seen[foot_row], seen[slot_p], seen[slot_q]])
    lengths = np.hypot(*(np.concatenate([feet, p, q]) - x).T)
    legs = np.where(visible, lengths, np.inf).reshape(3, -1).min(axis=0)
    if positions.size:
        via = (leg_lengths[None, :] + reach[:, positions]).min(axis=1)
        legs = np.minimum(legs, via)
    legs[inside] = 0.0
    return legs


def reference_distances(
    x: FloatArray,
    ids: IntArray,
    inside: NDArray[np.bool_],
    pockets: Sequence[Pocket],
    reach: FloatArray,
    geodesic: GeodesicIndex,
) -> FloatArray:
    """:func:`layout_distances` before its batching, kept as its test oracle.

    ``pockets`` and ``reach`` are all the context's (``ids`` index them), ``inside`` the
    pockets ``ids`` that contain x.
    """
    out = np.zeros(len(ids))
    todo = np.nonzero(~inside)[0]
    if todo.size == 0:
        return out
    chords = np.stack([pockets[m].chord for m in ids[todo]])  # (q, 2, 2)
    feet = _project_many(x, chords)
    targets = np.concatenate([feet, chords[:, 0], chords[:, 1]])
    lengths = np.hypot(*(targets - x).T)
    visible = segments_in_grown(geodesic.grown, x, targets)
    legs = np.where(visible, lengths, np.inf).reshape(3, -1).min(axis=0)
    positions, leg_lengths = geodesic.point_legs(x)
    if positions.size:
        via = (leg_lengths[None, :] + reach[np.ix_(ids[todo], positions)]).min(axis=1)
        legs = np.minimum(legs, via)
    out[todo] = legs
    return out
