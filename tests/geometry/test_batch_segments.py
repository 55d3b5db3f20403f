"""Oracle tests of the wrapper-free segment predicate and the batched point legs.

:func:`proute.geometry.batch.covers_segments` calls shapely's ufuncs directly, and
:meth:`GeodesicIndex.point_legs_and_sight` shares rows between a point's legs and other
targets (tracking's per-step batch). Both must give exactly the booleans of the shapely
predicate they replace, also in the degenerate cases of SPEC.md section 0 (segments
between vertices, along walls, through reflex vertices, of zero length, leaving P).
"""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from proute.geometry import Environment
from proute.geometry.batch import covers_segments, segments_in_polygon
from tests.scenes import SCENE_NAMES, SCENES, probe_points


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_covers_segments_matches_shapely(name: str) -> None:
    env = Environment(SCENES[name])
    grown = env.geodesic.grown
    rng = np.random.default_rng(11)
    pts = probe_points(env, rng)
    i = rng.integers(0, len(pts), 4000)
    j = rng.integers(0, len(pts), 4000)
    j[:50] = i[:50]  # zero-length segments (tested as points)
    coords = np.stack([pts[i], pts[j]], axis=1)
    want = np.asarray(shapely.covers(grown, shapely.linestrings(coords)), dtype=bool)
    np.testing.assert_array_equal(covers_segments(grown, coords), want)
    assert want.any()


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_point_legs_and_sight_matches_separate_calls(name: str) -> None:
    env = Environment(SCENES[name])
    rng = np.random.default_rng(5)
    pts = probe_points(env, rng, 60)
    pts = pts[env.contains_points(pts)]
    reference = Environment(SCENES[name]).geodesic  # a fresh index: no shared sight cache
    index = env.geodesic
    r = len(index.points)
    for x in pts[::3]:
        # targets: random points, some reflex vertices (shared rows) and x itself
        share = rng.random(r) < 0.5
        targets = np.vstack([pts[rng.integers(0, len(pts), 7)], index.points[share], x[None]])
        slot = np.full(r, -1, dtype=np.int64)
        slot[share] = 7 + np.arange(int(share.sum()))
        positions, lengths, seen = index.point_legs_and_sight(x, targets, slot)
        want_positions, want_lengths = reference.point_legs(x)
        np.testing.assert_array_equal(positions, want_positions)
        np.testing.assert_array_equal(lengths, want_lengths)
        np.testing.assert_array_equal(seen, segments_in_polygon(reference.grown, x, targets))
        # a second query of the same point hits the cache and agrees
        again = index.point_legs(x)
        np.testing.assert_array_equal(again[0], want_positions)
