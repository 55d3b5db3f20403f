"""Shadows of reflex vertices and their unions along paths (SPEC.md section 4).

For a guard position x and a reflex vertex v = v_k with predecessor u and successor w,
the shadow A_v(x) is the part of P behind v as seen from x, cut off by the chord
[v, p(x)] along d = (v - x)/|v - x|. It holds exactly one of the two edges at v, so we
label it by *side*: ``"u"`` (holds edge (u, v); chain ``[s(p), s(v)]``) or ``"w"``
(holds edge (v, w); chain ``[s(v), s(p)]``), s being the arc position.

Shadows on one side are nested: all their chains start (side ``"w"``) or end (side
``"u"``) at s(v), so the larger one is the one with the longer chain. The union of the
shadows along a path (R' of SPEC.md section 4 and paper section VI) is therefore at most
two pockets, one per side, and unions combine by a max per side:
:meth:`ShadowUnion.combine`. A planner computes :func:`shadow_extremes_along_segment`
once per (tree edge, reflex vertex) and combines along each pair path.

Empty shadows (decision for the degenerate positions)
------------------------------------------------------
A_v(x) is empty when x does not see v, when |x - v| <= eps, and when x lies in the
*closed* wedge of R(v) within ``eps`` (:meth:`Environment.in_wedge`). On the wedge's
rays, i.e. on the lines of the cuts C+(v), C-(v), x sees the edge on that line
grazingly, so no edge of v is hidden and the shadow is empty; next to the rays the
shadow is a sliver that shrinks to nothing, so this choice is the continuous one.

Caches (issue 14)
-----------------
Shadows are memoised per (vertex, exact viewpoint) in a :class:`ShadowCache`, a
declared field of the environment (``env.shadow_cache``); Vis(v_k) and its shapely
forms are the visibility index's (:func:`~proute.geometry.visibility.vertex_visibility`,
:func:`~proute.geometry.visibility.vertex_visibility_shapes`). The functions take any
:class:`HasShadowCache` (an Environment) and import nothing above this layer.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

import numpy as np
import shapely
from numpy.typing import NDArray

from proute.geometry import predicates
from proute.geometry.core import Boundary, Pocket
from proute.geometry.visibility import (
    HasVisibilityIndex,
    vertex_visibility,
    vertex_visibility_shapes,
)

__all__ = [
    "HasShadowCache",
    "Shadow",
    "ShadowCache",
    "ShadowUnion",
    "ray_pocket",
    "shadow",
    "shadow_extremes_along_segment",
    "shadow_pocket",
    "shadow_union_along_path",
]

FloatArray = NDArray[np.float64]
Side = Literal["u", "w"]

#: Visibility-boundary candidates are moved this many ``eps`` into the visible part of
#: a segment, so that the exact predicates agree that the guard there sees v.
_NUDGE = 4.0


@dataclass(frozen=True, eq=False)
class Shadow:
    """A non-empty shadow A_{v}(x) (SPEC.md section 4).

    Attributes
    ----------
    vertex
        Index k of the reflex vertex v_k.
    side
        ``"u"``: the shadow holds edge (v_{k-1}, v_k); ``"w"``: it holds (v_k, v_{k+1}).
    pocket
        The region: chain (CCW arc interval) plus chord ``[v_k, p(x)]``.
    length
        Length of the pocket's boundary chain; on one side, larger means containing.
    viewpoint
        The guard position x that casts it.
    """

    vertex: int
    side: Side
    pocket: Pocket
    length: float
    viewpoint: FloatArray


@dataclass(frozen=True, eq=False)
class ShadowUnion:
    """R' of one reflex vertex along a path: the largest shadow on each side.

    Attributes
    ----------
    vertex
        Index k of the reflex vertex.
    u, w
        The largest shadow on side ``"u"`` / ``"w"``, or None if no point of the path
        casts one there.
    """

    vertex: int
    u: Shadow | None = None
    w: Shadow | None = None

    @property
    def pockets(self) -> tuple[Pocket, ...]:
        """The (at most two) pockets whose union is R'."""
        return tuple(s.pocket for s in (self.u, self.w) if s is not None)

    @property
    def is_empty(self) -> bool:
        """Whether no point of the path casts a shadow of this vertex."""
        return self.u is None and self.w is None

    def add(self, shadow: Shadow | None) -> ShadowUnion:
        """This union with one more shadow of the same vertex."""
        if shadow is None:
            return self
        if shadow.vertex != self.vertex:
            raise ValueError(f"shadow of vertex {shadow.vertex} added to R' of {self.vertex}")
        if shadow.side == "u":
            return ShadowUnion(self.vertex, _larger(self.u, shadow), self.w)
        return ShadowUnion(self.vertex, self.u, _larger(self.w, shadow))

    def combine(self, *others: ShadowUnion) -> ShadowUnion:
        """Union with other unions of the same vertex (a max per side; O(1) each)."""
        out = self
        for other in others:
            out = out.add(other.u).add(other.w)
        return out


def _larger(a: Shadow | None, b: Shadow | None) -> Shadow | None:
    if a is None:
        return b
    if b is None:
        return a
    return b if b.length > a.length else a


#: Shadows are cached per (vertex, exact viewpoint) on the Environment: the speed table
#: asks for the shadows at every tree vertex once per incident edge, and the refiner and
#: the pipeline's stages share most vertices. Bounded: the cache is dropped when full.
SHADOW_CACHE_SIZE = 200_000


@dataclass(frozen=True, eq=False)
class ShadowCache:
    """The per-polygon shadow memo (a declared field of the Environment, issue 14).

    Attributes
    ----------
    shadows
        ``(k, x, y) -> A_{v_k}((x, y))`` or None; cleared when it reaches
        :data:`SHADOW_CACHE_SIZE` entries.
    """

    shadows: dict[tuple[int, float, float], Shadow | None] = field(default_factory=dict)


class HasShadowCache(HasVisibilityIndex, Protocol):
    """What the shadow functions take: the visibility index and the shadow memo.

    :class:`~proute.geometry.Environment` is one (``env.visibility_index``,
    ``env.shadow_cache``); the boundary is the index's.
    """

    @property
    def shadow_cache(self) -> ShadowCache:
        """The polygon's shadow memo."""
        ...


def shadow(env: HasShadowCache, k: int, x: Any) -> Shadow | None:
    """A_{v_k}(x) with its side, or None when empty (SPEC.md section 4).

    Parameters
    ----------
    env
        The environment.
    k
        Index of a reflex vertex.
    x
        (2,) guard position in P.

    Returns
    -------
    The :class:`Shadow`, or None when v_k is not visible from x, x = v_k, or x lies in
    the closed wedge of R(v_k) (module docstring).
    """
    point = np.asarray(x, dtype=float).reshape(2)
    key = (k, float(point[0]), float(point[1]))
    cache = env.shadow_cache.shadows
    if key in cache:
        return cache[key]
    result = _shadow(env, k, point)
    if len(cache) >= SHADOW_CACHE_SIZE:
        cache.clear()
    cache[key] = result
    return result


def _shadow(env: HasShadowCache, k: int, point: FloatArray) -> Shadow | None:
    """:func:`shadow` without the cache."""
    boundary = env.visibility_index.boundary
    v = boundary.vertices[k]
    offset = v - point
    dist = float(np.hypot(*offset))
    if dist <= boundary.eps or bool(boundary.in_wedge(k, point)[0]):
        return None
    if not _sees_vertex(env, k, point):
        return None
    direction = offset / dist
    side = _hidden_side(boundary, k, direction)
    pocket = ray_pocket(boundary, k, direction, side)
    if pocket is None:
        return None
    return Shadow(
        vertex=k,
        side=side,
        pocket=pocket,
        length=boundary.chain_length(pocket.start, pocket.end),
        viewpoint=point,
    )


def ray_pocket(boundary: Boundary, k: int, direction: Any, side: str) -> Pocket | None:
    """The region the ray from v_k along ``direction`` cuts off on ``side`` (or None).

    The construction of A_{v_k}(x) (SPEC.md section 4) for the chord direction d =
    (v - x)/|v - x|, given directly: the shadow lies on the side of the ray that holds
    the hidden edge (``side`` ``"u"``: edge (v_{k-1}, v_k), ``"w"``: (v_k, v_{k+1})), so
    the ray stops at a contact from that side (:func:`predicates.ray_exit`). None when
    the ray leaves P at once. The speed table's pocket bounds use it for their extreme
    directions (:func:`proute.speeds`).

    Parameters
    ----------
    boundary
        The polygon.
    k
        Index of a reflex vertex.
    direction
        (2,) unit direction of the chord from v_k.
    side
        ``"u"`` or ``"w"``.
    """
    v = boundary.vertices[k]
    hidden = boundary.vertices[k - 1] if side == "u" else boundary.vertices[(k + 1) % boundary.n]
    turn = float(direction[0] * (hidden - v)[1] - direction[1] * (hidden - v)[0])
    hit = boundary.ray_exit(v, direction, 1 if turn > 0 else -1)
    if hit is None:
        return None
    far, where = hit
    s_v = float(boundary.cumulative[k])
    s_p = boundary.arc_position(where)
    start, end = (s_v, s_p) if side == "w" else (s_p, s_v)
    return boundary.make_pocket(start, end, [v, far])


def _hidden_side(env: Boundary, k: int, direction: FloatArray) -> Side:
    """The edge at v_k making the smaller angle with ``direction`` (it is hidden)."""
    v = env.vertices[k]
    to_u = env.vertices[k - 1] - v
    to_w = env.vertices[(k + 1) % env.n] - v
    cos_u = float(to_u @ direction) / float(np.hypot(*to_u))
    cos_w = float(to_w @ direction) / float(np.hypot(*to_w))
    return "u" if cos_u > cos_w else "w"


def shadow_pocket(env: HasShadowCache, k: int, x: Any) -> Pocket | None:
    """A_{v_k}(x) as a :class:`Pocket`, or None when empty (see :func:`shadow`)."""
    found = shadow(env, k, x)
    return None if found is None else found.pocket


def shadow_extremes_along_segment(env: HasShadowCache, k: int, a: Any, b: Any) -> ShadowUnion:
    """R' of v_k along the segment [a, b]: union of A_{v_k}(x) for x in [a, b].

    Parameters
    ----------
    env
        The environment.
    k
        Index of a reflex vertex.
    a, b
        (2,) endpoints of a segment that lies in P (a route edge).

    Returns
    -------
    The :class:`ShadowUnion` (at most one pocket per side).

    Notes
    -----
    SPEC.md section 4. The points of [a, b] that see v_k form one interval [t0, t1]
    (in a simple polygon, what a point sees of a chord is connected). As x runs through
    it, d = (v - x)/|v - x| rotates monotonically; the interval is [side A][in wedge]
    [side B] (passing from one side to the other needs the wedge, or x = v), and on each
    side the shadow grows away from the wedge. So the extremes are the shadows at t0 and
    t1, which lie on Vis(v_k)'s boundary when inside the segment: they are moved
    ``4 eps`` into the visible interval so that the predicates agree.
    """
    pa = np.asarray(a, dtype=float).reshape(2)
    pb = np.asarray(b, dtype=float).reshape(2)
    union = ShadowUnion(k)
    for t in _visible_interval(env, k, pa, pb):
        union = union.add(shadow(env, k, pa + t * (pb - pa)))
    return union


def _sees_vertex(env: HasShadowCache, k: int, point: FloatArray) -> bool:
    """Whether ``point`` sees v_k: inside Vis(v_k), with the exact LOS test near its edge.

    The closed-P meaning of :mod:`proute.geometry.sight`, decided by the Vis(v_k)
    shapes where they are conclusive.
    """
    exact, grown = vertex_visibility_shapes(env, k)
    p = shapely.Point(point)
    if exact.covers(p):
        return True
    if not grown.covers(p):
        return False
    boundary = env.visibility_index.boundary
    return boundary.segment_in_polygon(point, boundary.vertices[k])


def _visible_interval(env: HasShadowCache, k: int, a: FloatArray, b: FloatArray) -> list[float]:
    """Parameters (t0 and t1, nudged inward) of the part of [a, b] that sees v_k."""
    eps = env.visibility_index.boundary.eps
    length = float(np.hypot(*(b - a)))
    if length <= eps:
        return [0.0]
    # Fast paths (most tree edges): the part of a segment that sees v_k is one interval,
    # so a segment missing Vis(v_k) grown by 10 eps sees nothing of it, and one whose
    # endpoints both lie in Vis(v_k) sees it throughout. Everything else is exact below.
    exact, grown = vertex_visibility_shapes(env, k)
    if not grown.intersects(shapely.LineString([a, b])):
        return []
    if exact.covers(shapely.Point(a)) and exact.covers(shapely.Point(b)):
        return [0.0, 1.0]
    ring = vertex_visibility(env, k)
    ends = np.roll(ring, -1, axis=0)
    t_contacts, _ = predicates.segment_contacts(a, b, ring, ends, eps)
    knots = np.concatenate(([0.0], t_contacts, [1.0]))
    mids = 0.5 * (knots[:-1] + knots[1:])
    probes = a[None, :] + np.concatenate((knots, mids))[:, None] * (b - a)[None, :]
    inside = predicates.points_in_polygon(probes, ring, ends, eps)
    params = np.concatenate((knots, mids))[inside]
    if params.size == 0:
        return []
    nudge = _NUDGE * eps / length
    t0, t1 = float(params.min()), float(params.max())
    out = [t0, t1]
    if t0 > 0.0:
        out.append(min(t0 + nudge, t1))
    if t1 < 1.0:
        out.append(max(t1 - nudge, t0))
    return out


def shadow_union_along_path(env: HasShadowCache, k: int, polyline: Any) -> ShadowUnion:
    """R' of v_k along a polyline: the combined unions of its segments (SPEC.md 4).

    Parameters
    ----------
    env
        The environment.
    k
        Index of a reflex vertex.
    polyline
        (m, 2) path vertices (m >= 1); every segment lies in P.

    Returns
    -------
    The :class:`ShadowUnion`.
    """
    pts = np.asarray(polyline, dtype=float).reshape(-1, 2)
    if len(pts) == 1:
        return ShadowUnion(k).add(shadow(env, k, pts[0]))
    union = ShadowUnion(k)
    for a, b in itertools.pairwise(pts):
        union = union.combine(shadow_extremes_along_segment(env, k, a, b))
    return union
