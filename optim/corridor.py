"""Convex safe corridors around route edges (SPEC.md section 9, step 2; issue 4).

For a segment [a, b] inside P and a trust radius Delta, the corridor K is the box
``[min(a, b) - Delta, max(a, b) + Delta]`` intersected with one separating half-plane per
polygon edge that meets the box (safe-flight-corridor / IRIS style). The nearby edges come
from one shapely ``STRtree`` query for all segments at once, never from a scan of all n
edges per segment.

Why K lies in P: K is convex, contains the segment (which lies in P), and its interior
meets no polygon edge (edges outside the box miss the box; every edge meeting the box
lies in the closed complement of one of K's half-planes). A connected set that contains
points of P and does not cross the boundary stays in P. Hence "both endpoints of the
moved edge lie in K" is linear in the endpoints and implies that the moved edge lies in P.

Choice of the separating half-plane for a polygon edge [p, q] (first valid one wins):

1. the edge's own supporting line, interior side (removes nothing of P near the edge);
2. the max-margin line through the closest point of [p, q], normal to the closest pair;
3. for a segment that touches [p, q] (ends on it, or grazes one of its vertices): the
   bisector of the two directions leaving the touching point;
4. the segment's own line, either side.

A half-plane is *valid* when the segment lies on its side within ``10 eps``; its offset is
then moved out to contain the segment exactly. If no candidate is valid (only possible
when the segment leaves P by more than the tolerance) the corridor is marked ``frozen``
and the refiner holds both endpoints fixed.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import shapely
from numpy.typing import NDArray

from proute.geometry import Environment

__all__ = ["Corridor", "CorridorBuilder", "clip_box"]

FloatArray = NDArray[np.float64]

#: Validity tolerance of a separating half-plane, in multiples of ``env.eps``.
SEPARATION_TOL = 10.0


@dataclass(frozen=True, eq=False)
class Corridor:
    """A convex polygon K = {x in box : normals @ x <= offsets} around one segment.

    Attributes
    ----------
    segment
        (2, 2) the segment the corridor was built around.
    normals
        (m, 2) unit normals of the separating half-planes (box rows not included).
    offsets
        (m,) offsets: K lies in ``normals @ x <= offsets``.
    box
        ``(xmin, ymin, xmax, ymax)`` of the trust box.
    frozen
        True when some nearby edge could not be separated: the refiner must not move the
        segment's endpoints.
    """

    segment: FloatArray
    normals: FloatArray
    offsets: FloatArray
    box: tuple[float, float, float, float]
    frozen: bool = False

    def contains(self, points: FloatArray, tol: float = 0.0) -> NDArray[np.bool_]:
        """Whether points (m, 2) lie in K (within ``tol``)."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        x0, y0, x1, y1 = self.box
        in_box = (
            (pts[:, 0] >= x0 - tol)
            & (pts[:, 0] <= x1 + tol)
            & (pts[:, 1] >= y0 - tol)
            & (pts[:, 1] <= y1 + tol)
        )
        if len(self.offsets) == 0:
            return in_box
        return in_box & np.all(pts @ self.normals.T <= self.offsets[None, :] + tol, axis=1)

    @cached_property
    def ring(self) -> FloatArray:
        """K as a CCW ring (m, 2), from clipping the box by the half-planes."""
        return clip_box(self.box, self.normals, self.offsets)


def clip_box(
    box: tuple[float, float, float, float], normals: FloatArray, offsets: FloatArray
) -> FloatArray:
    """The convex polygon ``box ∩ {normals @ x <= offsets}`` (Sutherland-Hodgman).

    Returns
    -------
    (m, 2) CCW ring; empty (0, 2) when the intersection is empty.
    """
    x0, y0, x1, y1 = box
    ring = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)
    # A corridor pinched between walls on both sides has zero width: exact clipping then
    # loses it to rounding, so a vertex within ``tol`` of a half-plane counts as on it.
    tol = 1e-12 * max(x1 - x0, y1 - y0, 1e-300)
    for n, c in zip(np.asarray(normals).reshape(-1, 2), np.asarray(offsets).ravel(), strict=True):
        if len(ring) == 0:
            break
        s = ring @ n - c
        nxt = np.roll(ring, -1, axis=0)
        s_next = np.roll(s, -1)
        out: list[FloatArray] = []
        for p, q, sp, sq in zip(ring, nxt, s, s_next, strict=True):
            if sp <= tol:
                out.append(p)
            if (sp < -tol and sq > tol) or (sq < -tol and sp > tol):
                out.append(p + (sp / (sp - sq)) * (q - p))
        ring = _drop_repeats(np.array(out, dtype=float).reshape(-1, 2), tol)
    return ring


def _drop_repeats(ring: FloatArray, tol: float) -> FloatArray:
    """The ring without consecutive points closer than ``tol`` (cyclically)."""
    if len(ring) < 2:
        return ring
    keep = np.hypot(*(ring - np.roll(ring, 1, axis=0)).T) > tol
    if not keep.any():
        return ring[:1]
    return ring[keep]


class CorridorBuilder:
    """Builds safe corridors in one environment (STRtree over the polygon's edges).

    Parameters
    ----------
    env
        The environment P.

    Notes
    -----
    SPEC.md section 9, step 2. Build one per refinement and reuse it across outer
    iterations: the tree is built once.
    """

    def __init__(self, env: Environment) -> None:
        self.env = env
        self.tree = shapely.STRtree(shapely.linestrings(np.stack([env.starts, env.ends], axis=1)))
        self.tol = SEPARATION_TOL * env.eps

    def corridors(self, segments: FloatArray, delta: float) -> list[Corridor]:
        """One corridor per segment.

        Parameters
        ----------
        segments
            (E, 2, 2) segments inside P.
        delta
            Trust-box half-width (user units, > 0).

        Returns
        -------
        list of :class:`Corridor`, in segment order.
        """
        segs = np.asarray(segments, dtype=float).reshape(-1, 2, 2)
        if len(segs) == 0:
            return []
        lo = segs.min(axis=1) - delta
        hi = segs.max(axis=1) + delta
        boxes = shapely.box(lo[:, 0], lo[:, 1], hi[:, 0], hi[:, 1])
        seg_idx, edge_idx = self.tree.query(boxes)
        normals, offsets, valid = _separating_planes(
            segs[seg_idx, 0],
            segs[seg_idx, 1],
            self.env.starts[edge_idx],
            self.env.ends[edge_idx],
            self.tol,
        )
        corners = _box_corners(lo[seg_idx], hi[seg_idx])  # (m, 4, 2)
        # a half-plane that the whole box satisfies adds nothing
        useful = np.einsum("mkj,mj->mk", corners, normals).max(axis=1) > offsets
        out: list[Corridor] = []
        order = np.argsort(seg_idx, kind="stable")
        seg_sorted = seg_idx[order]
        bounds = np.searchsorted(seg_sorted, np.arange(len(segs) + 1))
        for s in range(len(segs)):
            rows = order[bounds[s] : bounds[s + 1]]
            keep = rows[valid[rows] & useful[rows]]
            out.append(
                Corridor(
                    segment=segs[s].copy(),
                    normals=normals[keep],
                    offsets=offsets[keep],
                    box=(float(lo[s, 0]), float(lo[s, 1]), float(hi[s, 0]), float(hi[s, 1])),
                    frozen=bool(not np.all(valid[rows])),
                )
            )
        return out


def _box_corners(lo: FloatArray, hi: FloatArray) -> FloatArray:
    return np.stack(
        [lo, np.stack([hi[:, 0], lo[:, 1]], axis=1), hi, np.stack([lo[:, 0], hi[:, 1]], axis=1)],
        axis=1,
    )


def _unit(v: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
    norm = np.hypot(v[..., 0], v[..., 1])
    ok = norm > 0.0
    return v / np.where(ok, norm, 1.0)[..., None], ok


def _closest_points(
    a: FloatArray, b: FloatArray, p: FloatArray, q: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Closest points (on [a, b], on [p, q]) and their distance, for touching-free pairs.

    For segments that do not cross, a closest pair has an endpoint of one segment.
    """

    def project(x: FloatArray, s0: FloatArray, s1: FloatArray) -> FloatArray:
        d = s1 - s0
        len2 = np.einsum("ij,ij->i", d, d)
        t = np.einsum("ij,ij->i", x - s0, d) / np.where(len2 > 0.0, len2, 1.0)
        return s0 + np.clip(t, 0.0, 1.0)[:, None] * d

    options = [
        (a, project(a, p, q)),
        (b, project(b, p, q)),
        (project(p, a, b), p),
        (project(q, a, b), q),
    ]
    on_s = np.stack([o[0] for o in options], axis=1)  # (m, 4, 2)
    on_e = np.stack([o[1] for o in options], axis=1)
    dist = np.hypot(*(on_e - on_s).transpose(2, 0, 1))  # (m, 4)
    best = np.argmin(dist, axis=1)
    rows = np.arange(len(a))
    return on_s[rows, best], on_e[rows, best], dist[rows, best]


def _separating_planes(
    a: FloatArray, b: FloatArray, p: FloatArray, q: FloatArray, tol: float
) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """One half-plane ``n @ x <= c`` per pair (segment [a, b], polygon edge [p, q]).

    The polygon edge lies in ``n @ x >= c``; the segment in ``n @ x <= c`` exactly. See the
    module docstring for the candidates and their order.

    Returns
    -------
    normals (m, 2), offsets (m,), valid (m,)
    """
    m = len(a)
    c_s, c_e, dist = _closest_points(a, b, p, q)
    edge_dir = q - p
    outward, ok1 = _unit(np.stack([edge_dir[:, 1], -edge_dir[:, 0]], axis=1))
    margin, ok2 = _unit(c_e - c_s)
    ok2 &= dist > tol
    far_e = np.where((np.hypot(*(p - c_e).T) > np.hypot(*(q - c_e).T))[:, None], p, q)
    far_s = np.where((np.hypot(*(a - c_s).T) > np.hypot(*(b - c_s).T))[:, None], a, b)
    u_e, ok_e = _unit(far_e - c_e)
    u_s, ok_s = _unit(far_s - c_s)
    bisector, ok3 = _unit(u_e - u_s)
    ok3 &= ok_e & ok_s
    seg_dir, ok4 = _unit(b - a)
    perp = np.stack([-seg_dir[:, 1], seg_dir[:, 0]], axis=1)
    candidates = [(outward, ok1), (margin, ok2), (bisector, ok3), (perp, ok4), (-perp, ok4)]

    normals = np.zeros((m, 2))
    offsets = np.zeros(m)
    valid = np.zeros(m, dtype=bool)
    for n, ok in candidates:
        c = np.minimum(np.einsum("ij,ij->i", n, p), np.einsum("ij,ij->i", n, q))
        s_max = np.maximum(np.einsum("ij,ij->i", n, a), np.einsum("ij,ij->i", n, b))
        take = ok & ~valid & (s_max <= c + tol)
        normals[take] = n[take]
        offsets[take] = np.maximum(c[take], s_max[take])
        valid |= take
    return normals, offsets, valid
