"""The compiled urgent selection equals its reference loop (proute.tracking._choose_urgent)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from proute.tracking import TrackingContext
from proute.tracking.paths import _candidate_pairs
from proute.tracking.rules import _choose_urgent, _choose_urgent_reference
from tests.strategies import sample_points

_PLANS = Path(__file__).parent / "data" / "tracking_losses.json"


@pytest.mark.parametrize("name", sorted(json.loads(_PLANS.read_text())["plans"]))
def test_fast_urgent_choice_matches_the_reference(name: str) -> None:
    choose = _choose_urgent
    doc = json.loads(_PLANS.read_text())["plans"][name]
    ctx = TrackingContext.from_document(doc)
    rng = np.random.default_rng(0)
    points = sample_points(ctx.env.vertices.tolist(), 120, rng)
    n_edges = len(ctx.route.edges)
    checked = 0
    for k in range(len(points) - 1):
        edge = int(rng.integers(n_edges))
        # interior positions, the two ends (vertex candidates) and exact vertices
        t = float(rng.choice([rng.random(), 0.0, 1.0]))
        candidates = _candidate_pairs(ctx, edge, t)
        got = choose(ctx, candidates, points[k], points[k + 1], edge, t)
        want = _choose_urgent_reference(ctx, candidates, points[k], points[k + 1], edge, t)
        assert got == want, (edge, t, points[k].tolist(), points[k + 1].tolist())
        if k % 10 == 0:  # the edgeless-guard branch (edge None) too
            none = _candidate_pairs(ctx, None, 0.0)
            assert choose(ctx, none, points[k], points[k + 1], None, 0.0) == (
                _choose_urgent_reference(ctx, none, points[k], points[k + 1], None, 0.0)
            )
        checked += got is not None
    assert checked > 50  # the comparison saw real choices, not only empty candidate sets
