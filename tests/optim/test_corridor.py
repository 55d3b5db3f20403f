"""Safe corridors (SPEC.md section 9, step 2; issue 4): inside P and around their edge.

Segments come from generated polygons (tests/strategies.py): random chords between
sampled points that see each other, segments from reflex vertices to points they see
(they touch the boundary at one end), and the cuts (they end on the boundary at both
ends and may run along walls). Every corridor must lie in P (shapely, tolerance
``1e-7 diam``), contain its segment, and none may be frozen for a segment inside P.
"""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from optim.corridor import CorridorBuilder, clip_box
from proute import Environment
from tests.scenes import SCENE_NAMES, environment
from tests.strategies import sample_points, simple_polygons


def _segments_inside(env: Environment, vertices: list[list[float]], seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    pts = sample_points(vertices, 24, rng)
    segs = [
        [pts[i], pts[i + 1]]
        for i in range(0, len(pts) - 1, 2)
        if env.segment_in_polygon(pts[i], pts[i + 1])
    ]
    for k in env.reflex_vertices[:4]:
        for p in pts[:6]:
            if env.segment_in_polygon(env.vertices[k], p):
                segs.append([env.vertices[k], p])
    segs.extend(cut.segment for cut in env.cuts)
    return np.array(segs, dtype=float).reshape(-1, 2, 2)


def _check(env: Environment, segments: np.ndarray, delta: float) -> None:
    tol = 1e-7 * env.diam
    region = env.shape.buffer(tol)
    for corridor in CorridorBuilder(env).corridors(segments, delta):
        assert not corridor.frozen, corridor.segment
        ring = corridor.ring
        # a segment pinned between walls on both sides (a chord along collinear walls,
        # as in the "step" scene) has a degenerate corridor: the segment itself
        shape = shapely.Polygon(ring) if len(ring) >= 3 else shapely.LineString(ring)
        assert len(ring) >= 2
        assert region.covers(shape), corridor.segment
        assert corridor.contains(corridor.segment, tol=1e-12 * env.diam).all()
        assert shape.buffer(tol).covers(shapely.LineString(corridor.segment))


@pytest.mark.slow
@settings(max_examples=40, deadline=None)
@given(simple_polygons(), st.integers(0, 2**16), st.sampled_from([0.01, 0.1, 0.5]))
def test_corridors_inside_polygon_and_contain_edge(vertices, seed, delta_fraction):
    env = Environment(vertices)
    segments = _segments_inside(env, vertices, seed)
    _check(env, segments, delta_fraction * env.diam)


def test_corridors_on_scenes():
    for name in SCENE_NAMES:
        env = environment(name)
        segments = _segments_inside(env, [list(p) for p in env.vertices], 7)
        for fraction in (0.02, 0.3, 2.0):
            _check(env, segments, fraction * env.diam)


def test_corridor_box_only_far_from_walls():
    env = environment("square")
    (corridor,) = CorridorBuilder(env).corridors(np.array([[[1.5, 2.0], [2.5, 2.0]]]), 0.5)
    assert len(corridor.offsets) == 0
    assert np.allclose(shapely.Polygon(corridor.ring).area, 2.0 * 1.0)


def test_clip_box_empty_and_half():
    box = (0.0, 0.0, 2.0, 2.0)
    half = clip_box(box, np.array([[1.0, 0.0]]), np.array([1.0]))
    assert np.isclose(shapely.Polygon(half).area, 2.0)
    assert len(clip_box(box, np.array([[1.0, 0.0]]), np.array([-1.0]))) == 0


@pytest.mark.parametrize(
    "vertices",
    [
        # found by hypothesis: cuts along collinear walls pinch their corridors to zero
        # width, and exact clipping lost the degenerate ring to rounding
        [
            [0, 1],
            [0, 0.875],
            [0, 0],
            [2, 0],
            [2, 1],
            [3, 1],
            [3, 1.5],
            [4, 1.5],
            [4, 2],
            [2, 2],
            [2, 1.5],
            [1, 1.5],
            [1, 1],
        ],
        [[0, 1], [0, 0.875], [0, 0], [2, 0], [2, 1], [3, 1], [3, 2], [1, 2], [1, 1]],
    ],
)
def test_pinched_corridors_keep_their_segment(vertices):
    env = Environment(vertices)
    _check(env, _segments_inside(env, vertices, 0), 0.5 * env.diam)
