"""The game's grid (proute.game.grid): visibility between sites, refinement, option checks.

Moved from tests/test_game.py unchanged (issue 14: tests mirror the packages)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from proute.game import build_grid
from proute.game.grid import PointSites, classify_points, sees_many
from tests.game import _route
from tests.scenes import SCENE_NAMES, environment


@pytest.mark.slow
@pytest.mark.parametrize("name", SCENE_NAMES)
def test_sees_many_matches_segment_in_polygon(name: str) -> None:
    env = environment(name)
    rng = np.random.default_rng(3)
    lo, hi = np.array(env.bounds[:2]), np.array(env.bounds[2:])
    pts = lo + rng.random((150, 2)) * (hi - lo)
    # vertices, edge midpoints and points on a coarse lattice hit the degenerate cases
    pts = np.vstack([pts, env.vertices, 0.5 * (env.starts + env.ends), np.round(pts)])
    pts = pts[env.contains_points(pts)]
    sites = classify_points(env, pts)
    for i in range(0, len(pts), 23):
        site = PointSites(sites.kind[i : i + 1], sites.index[i : i + 1])
        got = sees_many(env, pts[i], site, pts, sites)
        want = np.array([env.segment_in_polygon(pts[i], p) for p in pts])
        np.testing.assert_array_equal(got, want)


def test_refined_grid_covers_p_and_respects_finest_side() -> None:
    from proute.pipeline import plan

    p = plan(environment("comb").vertices.tolist(), seed=1)
    options: dict[str, Any] = {
        "resolution": p.env.diam / 10,
        "reach_levels": (1.0, 0.5),
        "grade_reflex": 0,
    }
    base = build_grid(p.env, p.route, refine=0, **options)
    grid = build_grid(p.env, p.route, refine=2, **options)
    h = grid.resolution
    assert grid.sides.min() >= h / 2**3 * (1 - 1e-9)
    assert grid.n_cells >= base.n_cells
    # the cells still tile P: areas add up and no two overlap
    import shapely

    total = float(shapely.area(grid.cells).sum())
    assert total == pytest.approx(p.env.shape.area, rel=1e-9)
    assert shapely.union_all(grid.cells).area == pytest.approx(total, rel=1e-9)


@pytest.mark.parametrize("bad", [0, 65, 1.5, True])
def test_bad_substeps_and_refine_are_refused(bad) -> None:
    from proute.errors import InvalidOption

    env = environment("square")
    with pytest.raises(InvalidOption):
        build_grid(env, _route([[2.0, 2.0]]), resolution=1.0, substeps=bad)
    if bad != 0:
        with pytest.raises(InvalidOption):
            build_grid(env, _route([[2.0, 2.0]]), resolution=1.0, refine=bad if bad != 65 else 9)
