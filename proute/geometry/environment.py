"""The environment P: the facade over the geometry layers, owning every cache (SPEC.md 0-5).

Layers (issue 14; each imports only the ones before it, checked by
tests/test_import_graph.py):

1. :mod:`~proute.geometry.predicates`, :mod:`~proute.geometry.batch`,
   :mod:`~proute.geometry.fan`, :mod:`~proute.geometry.sight`: numpy / GEOS / compiled
   kernels and the line-of-sight interface;
2. :mod:`~proute.geometry.core`: :class:`~proute.geometry.core.Boundary`, the frozen
   core (vertices, eps, arc positions, chains, pockets, predicates);
3. :mod:`~proute.geometry.cuts`, :mod:`~proute.geometry.visibility`,
   :mod:`~proute.geometry.shadows`, :mod:`~proute.geometry.geodesic`: functions and
   indexes of the core;
4. this module: :class:`Environment`, a :class:`~proute.geometry.core.Boundary` that
   also caches what the layers above the core compute once per polygon.

Caches: every one is a :func:`functools.cached_property` declared below (the cut set,
essential cuts, star regions, the visibility index, the shadow memo, the geodesic
index) or on the core (reflex vertices, the ray shooter, the shapely shape). No module
sets attributes on an environment; the indexes' own caches are declared fields of the
index objects.
"""

from __future__ import annotations

from functools import cached_property
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray

from proute.geometry import cuts as cuts_module
from proute.geometry.core import Boundary, Pocket
from proute.geometry.cuts import Cut, CutKind, CutSet
from proute.geometry.geodesic import GeodesicIndex
from proute.geometry.shadows import ShadowCache, shadow_pocket
from proute.geometry.visibility import VisibilityIndex, star_region_ring, visibility_polygon

__all__ = ["Cut", "CutKind", "Environment", "Pocket"]

FloatArray = NDArray[np.float64]


class Environment(Boundary):
    """A validated simple polygon with cached derived data.

    Parameters
    ----------
    vertices
        The outer ring as ``[x, y]`` pairs (CW or CCW, closing vertex optional) or a
        GeoJSON Polygon mapping. See :func:`proute.geometry.polygon.normalize_polygon`.

    Raises
    ------
    InvalidPolygon
        When the input is not a simple polygon; the message names the defect.

    Notes
    -----
    Tolerance: ``eps = 1e-9 * diam(P)`` (SPEC.md section 0). Instances are immutable
    (the frozen :class:`~proute.geometry.core.Boundary`); derived data is computed on
    first use and cached in the declared cached properties (module docstring).
    """

    def __repr__(self) -> str:
        return f"Environment(n={self.n}, reflex={len(self.reflex_vertices)})"

    # ------------------------------------------------------------- chains (§1)
    def chain_contains(self, outer: Pocket, inner: Pocket) -> bool:
        """Whether ``inner``'s chain lies within ``outer``'s chain (pocket inclusion)."""
        return cuts_module.chain_contains(self, outer, inner)

    def chain_core(self, start: float, end: float, chord: Any) -> tuple[float, float]:
        """The chain ``[start, end]`` without its end pieces on the chord's line.

        See :func:`proute.geometry.cuts.chain_core`.
        """
        return cuts_module.chain_core(self, start, end, chord)

    def chain_closure(self, start: float, end: float, chord: Any, side: int) -> tuple[float, float]:
        """The trimmed chain extended by the walls on the chord that face the region.

        See :func:`proute.geometry.cuts.chain_closure`.
        """
        return cuts_module.chain_closure(self, start, end, chord, side)

    # ------------------------------------------------------------------ cuts (§1)
    @cached_property
    def _cut_set(self) -> CutSet:
        """Every cut with its pocket's chain closure (:func:`proute.geometry.cuts.compute_cuts`)."""
        return cuts_module.compute_cuts(self)

    @property
    def cuts(self) -> tuple[Cut, ...]:
        """Every cut C+(v), C-(v) of every reflex vertex, in (vertex, kind) order."""
        return self._cut_set.cuts

    @property
    def _cut_chains(self) -> tuple[tuple[float, float], ...]:
        """The pockets' chain closures of :attr:`cuts` (for pocket inclusion)."""
        return self._cut_set.closures

    @cached_property
    def essential_cuts(self) -> tuple[Cut, ...]:
        """Cuts whose pocket contains no other cut's pocket (SPEC.md section 1).

        Identical pockets keep one cut, the lowest (vertex, kind) index. See
        :func:`proute.geometry.cuts.essential_cuts`.
        """
        return cuts_module.essential_cuts(self, self._cut_set)

    def cuts_of(self, k: int) -> tuple[Cut, ...]:
        """The cuts (forward, backward) of reflex vertex ``k``."""
        return tuple(c for c in self.cuts if c.vertex == k)

    # ------------------------------------------------------------- star region (§2)
    def star_region(self, k: int) -> FloatArray:
        """R(v_k): the part of Vis(v_k) in the closed wedge of C+ and C- (SPEC.md 2).

        Returns
        -------
        (m, 2) CCW ring (not closed).
        """
        return self._star_regions[k]

    @cached_property
    def _star_regions(self) -> dict[int, FloatArray]:
        return {k: star_region_ring(self, k) for k in self.reflex_vertices}

    def star_region_shape(self, k: int) -> shapely.Polygon:
        """R(v_k) as a prepared shapely polygon (for clipping and tests)."""
        return self._star_shapes[k]

    @cached_property
    def _star_shapes(self) -> dict[int, shapely.Polygon]:
        out = {}
        for k in self.reflex_vertices:
            poly = shapely.Polygon(self.star_region(k))
            shapely.prepare(poly)
            out[k] = poly
        return out

    # ------------------------------------------------------- visibility, shadows (§3-4)
    @cached_property
    def visibility_index(self) -> VisibilityIndex[Boundary]:
        """Triangulation and per-vertex Vis cache for visibility queries (SPEC.md 3)."""
        return VisibilityIndex.build(self)

    @cached_property
    def shadow_cache(self) -> ShadowCache:
        """The shadow memo of :func:`proute.geometry.shadows.shadow` (SPEC.md 4)."""
        return ShadowCache()

    def visibility_polygon(self, point: Any) -> FloatArray:
        """Vis(x) as an (m, 2) CCW ring (SPEC.md section 3); x may lie on the boundary."""
        return visibility_polygon(self, np.asarray(point, dtype=float))

    def shadow(self, k: int, x: Any) -> FloatArray | None:
        """A_{v_k}(x) as a ring, or None when empty (SPEC.md section 4)."""
        pocket = shadow_pocket(self, k, np.asarray(x, dtype=float))
        return None if pocket is None else pocket.ring

    # ---------------------------------------------------------------- geodesics (§5)
    @cached_property
    def geodesic(self) -> GeodesicIndex:
        """The reflex-vertex visibility graph and all-pairs shortest paths (SPEC.md 5)."""
        return GeodesicIndex(self)

    def geodesic_distance(self, a: Any, b: Any) -> float:
        """Length of the shortest path from a to b inside P (SPEC.md section 5)."""
        return self.geodesic.point_distance(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
