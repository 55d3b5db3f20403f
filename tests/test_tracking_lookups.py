"""The per-step lookups of TrackingContext (performance only) equal what they replace.

``TrackingContext.__post_init__`` keeps Python copies of the route's edges and edge
lengths and of every pair path's ``cum``, and :meth:`TrackingContext.pockets_of` memoises;
the step functions read those instead of indexing numpy arrays. These tests pin that the
copies are exact and that the path helpers agree with the numpy formulas they replaced.
"""

from __future__ import annotations

import numpy as np
import pytest

from proute.pipeline import plan
from proute.tracking import TrackingContext
from proute.tracking.paths import _path_coordinate, _path_position
from tests.scenes import SCENES


@pytest.fixture(scope="module")
def ctx() -> TrackingContext:
    return TrackingContext.from_plan(plan(SCENES["comb"], seed=1))


def test_lookups_are_exact_copies(ctx: TrackingContext) -> None:
    assert ctx.pairs
    assert ctx._edge_ends == tuple(tuple(int(v) for v in e) for e in ctx.route.edges)
    assert ctx._edge_lengths == tuple(float(x) for x in ctx.route.edge_lengths)
    for q, pair in enumerate(ctx.pairs):
        assert ctx._cums[q] == tuple(float(c) for c in pair.cum)
        assert all(type(c) is float for c in ctx._cums[q])


def test_pockets_of_is_memoised_without_sharing(ctx: TrackingContext) -> None:
    sets = [tuple(range(len(ctx.pairs))), *ctx.edge_pairs, *ctx.vertex_pairs]
    for pair_ids in sets * 2:
        expected = sorted({m for q in pair_ids for r in ctx.pairs[q].regions for m in r})
        got = ctx.pockets_of(pair_ids)
        assert got == expected
        got.append(-1)  # the caller's copy: the memo is not changed
        assert ctx.pockets_of(pair_ids) == expected


def _reference_position(ctx: TrackingContext, q: int, s: float) -> tuple[int, float]:
    """The numpy formula _path_position had (searchsorted on pair.cum)."""
    pair = ctx.pairs[q]
    cum = pair.cum
    s = min(max(s, 0.0), float(cum[-1]))
    k = int(np.searchsorted(cum, s, side="right") - 1)
    k = min(max(k, 0), len(pair.vertices) - 2)
    a, b = pair.vertices[k], pair.vertices[k + 1]
    seg = float(cum[k + 1] - cum[k])
    frac = 0.0 if seg <= 0.0 else min(max((s - float(cum[k])) / seg, 0.0), 1.0)
    edge = ctx._edge_of[(min(a, b), max(a, b))]
    return edge, (frac if int(ctx.route.edges[edge][0]) == a else 1.0 - frac)


def test_path_helpers_match_numpy_formulas(ctx: TrackingContext) -> None:
    rng = np.random.default_rng(3)
    for q, pair in enumerate(ctx.pairs):
        length = float(pair.cum[-1])
        samples = [*pair.cum.tolist(), -1.0, length + 1.0, *rng.uniform(0, length, 20)]
        for s in samples:
            edge, t = _path_position(ctx, q, float(s))
            assert (edge, t) == _reference_position(ctx, q, float(s))
            a, b = (int(v) for v in ctx.route.edges[edge])
            ka, kb = ctx.path_index[q][a], ctx.path_index[q][b]
            seg = float(ctx.route.edge_lengths[edge])
            expected = float(pair.cum[ka] + (t if kb > ka else -t) * seg)
            assert _path_coordinate(ctx, q, edge, t) == expected
