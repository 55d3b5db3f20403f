"""TrackingContext._compute_distances (compiled, else one numpy batch) against its reference.

Both forms -- the kernel (``_pocket_distances_kernel``) and the batched numpy form it
falls back to when its exact sight filter leaves a segment undecided -- must return the
same floats as the two-call form they replaced (``_compute_distances_reference``), for
intruder points anywhere in P: random interior points, polygon vertices, boundary points,
chord ends and points on chords, where line of sight is decided by the eps-tolerant closed
predicate of SPEC.md section 0.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from proute.pipeline import plan
from proute.tracking import TrackingContext
from proute.tracking.kernels import _pocket_distances_kernel
from tests.scenes import SCENES, SHARED_POLYGONS

_SHARED = {
    "randsimple-40-1": SHARED_POLYGONS / "agplib_simplerand" / "randsimple-40-1.json",
    # orthogonal: collinear walls put boundary points on undecided sight lines
    "srpg_iso_aligned0000059": SHARED_POLYGONS / "sbgdb_ortho" / "srpg_iso_aligned0000059.json",
}


def _contexts() -> list[tuple[str, list[list[float]]]]:
    out = [(name, SCENES[name]) for name in ("comb", "spiral", "two_rooms_corridor")]
    for name, path in _SHARED.items():
        if path.exists():
            out.append((name, json.loads(path.read_text())["vertices"]))
    return out


@pytest.mark.parametrize(
    "name, vertices", _contexts(), ids=lambda v: v if isinstance(v, str) else ""
)
def test_compute_distances_equals_reference(name: str, vertices: list[list[float]]) -> None:
    ctx = TrackingContext.from_plan(plan(vertices, seed=1))
    if not ctx.pockets:
        pytest.skip("no pockets")
    env = ctx.env
    rng = np.random.default_rng(7)
    lo, hi = np.array(env.bounds[:2]), np.array(env.bounds[2:])
    chords = np.array([p.chord for p in ctx.pockets]).reshape(-1, 2, 2)
    t = rng.random((len(chords), 1))
    pts = np.vstack(
        [
            lo + rng.random((150, 2)) * (hi - lo),
            env.vertices,
            0.5 * (env.starts + env.ends),
            chords.reshape(-1, 2),
            chords[:, 0] + t * (chords[:, 1] - chords[:, 0]),
        ]
    )
    pts = [x for x in pts if ctx.contains(x)]
    all_ids = np.arange(len(ctx.pockets))
    geodesic = env.geodesic
    decided = 0
    for k, x in enumerate(pts):
        ids = all_ids if k % 2 else np.sort(rng.choice(all_ids, max(1, len(all_ids) // 3), False))
        want = ctx._compute_distances_reference(x, ids)
        geodesic._sights.clear()  # the batched form must resolve the legs itself
        np.testing.assert_array_equal(ctx._compute_distances(x, ids), want)
        inside = ctx._inside_pockets(x, ids)
        layout = ctx._distance_layout(ids)
        geodesic._sights.clear()
        np.testing.assert_array_equal(ctx._compute_distances_batched(x, inside, layout), want)
        # and with the point's legs already resolved (the cached path)
        np.testing.assert_array_equal(ctx._compute_distances_batched(x, inside, layout), want)
        geodesic._sights.clear()
        ok, legs = _pocket_distances_kernel(
            float(x[0]),
            float(x[1]),
            *layout,
            *geodesic._columns,
            geodesic.eps,
            *geodesic.fan._edges,
            inside,
        )
        if ok:
            decided += 1
            np.testing.assert_array_equal(legs, want)
    assert decided >= 0.8 * len(pts)  # the kernel itself answered most points


def test_point_is_the_numpy_expression() -> None:
    """TrackingContext.point on Python floats equals (1 - t) v_a + t v_b in numpy."""
    ctx = TrackingContext.from_plan(plan(SCENES["comb"], seed=1))
    rng = np.random.default_rng(0)
    for e, (a, b) in enumerate(ctx.route.edges.tolist()):
        for t in [0.0, 1.0, 0.5, *rng.random(50).tolist()]:
            want = (1.0 - t) * ctx.route.vertices[a] + t * ctx.route.vertices[b]
            got = ctx.point(e, t)
            assert got.dtype == want.dtype
            np.testing.assert_array_equal(got, want)
