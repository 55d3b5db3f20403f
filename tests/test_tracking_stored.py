"""A tracking context stored as bytes is the context a rebuild gives (issue 15).

:meth:`TrackingContext.to_bytes` / :meth:`TrackingContext.from_stored` against
:meth:`TrackingContext.from_document` on the same plan document: every array and tuple
equal, the same answers to the same steps, and bytes that are not this plan's refused
with :class:`InvalidState`. Also the one-walk-per-representative cores of
:func:`~proute.tracking.pairs._pair_paths` against the per-pair walk they replaced.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from proute.document import encode_document, finite
from proute.errors import InvalidState
from proute.pipeline import plan
from proute.simulate import simulate
from proute.tracking import TrackingContext
from proute.tracking import stored as stored_module
from proute.tracking.pairs import _core_length
from tests.scenes import SCENES

#: Scenes with pairs of several shapes (a comb's long paths, a spiral, rooms) and one
#: without any pair (convex).
STORED_SCENES = ("comb", "spiral", "rooms_corridor", "two_rooms_corridor", "l_shape", "square")


def _document(name: str) -> dict:
    """The plan document of a scene as the service stores it (JSON round trip)."""
    return json.loads(encode_document(finite(plan(SCENES[name], seed=1).to_dict())))


@pytest.fixture(scope="module", params=STORED_SCENES)
def built(request: pytest.FixtureRequest) -> tuple[dict, TrackingContext]:
    doc = _document(request.param)
    return doc, TrackingContext.from_document(doc)


def _assert_same_context(a: TrackingContext, b: TrackingContext) -> None:
    assert a.fingerprint == b.fingerprint
    assert len(a.pairs) == len(b.pairs)
    for p, q in zip(a.pairs, b.pairs, strict=True):
        assert (p.i, p.j, p.vertices, p.regions, p.cores) == (
            q.i,
            q.j,
            q.vertices,
            q.regions,
            q.cores,
        )
        assert p.cum.tobytes() == q.cum.tobytes()
    assert len(a.pockets) == len(b.pockets)
    for p, q in zip(a.pockets, b.pockets, strict=True):
        assert (p.start, p.end) == (q.start, q.end)
        assert np.asarray(p.chord).tobytes() == np.asarray(q.chord).tobytes()
        assert np.asarray(p.ring, dtype=float).tobytes() == np.asarray(q.ring).tobytes()
    assert a._reach.shape == b._reach.shape
    assert a._reach.tobytes() == b._reach.tobytes()
    assert a.edge_pairs == b.edge_pairs
    assert a.vertex_pairs == b.vertex_pairs
    assert a.path_index == b.path_index
    assert a.pair_cums == b.pair_cums
    assert a.tree_distance.tobytes() == b.tree_distance.tobytes()
    assert [s.wkb for s in a._pocket_shapes] == [s.wkb for s in b._pocket_shapes]
    for name in ("_fixed_points", "_chord_end_rows", "_reflex_rows", "_end_vid", "_chords"):
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), name


def test_stored_context_equals_the_rebuilt_one(built: tuple[dict, TrackingContext]) -> None:
    doc, ctx = built
    again = TrackingContext.from_stored(doc, ctx.to_bytes())
    _assert_same_context(ctx, again)
    # and bytes of the stored context are reproducible (the same plan, the same bytes)
    assert again.to_bytes() == ctx.to_bytes()


def test_stored_context_answers_the_same_steps(built: tuple[dict, TrackingContext]) -> None:
    doc, ctx = built
    if math.isinf(ctx.v_prime):
        pytest.skip("unbounded v': no finite guard speed to simulate at")
    again = TrackingContext.from_stored(doc, ctx.to_bytes())
    for strategy in ("random_waypoints", "greedy_escape"):
        runs = [simulate(c, strategy, steps=150, seed=3) for c in (ctx, again)]
        assert runs[0].guard_path.tobytes() == runs[1].guard_path.tobytes()
        assert runs[0].intruder_path.tobytes() == runs[1].intruder_path.tobytes()
        assert runs[0].start_rule == runs[1].start_rule


def test_stored_bytes_of_another_plan_are_refused() -> None:
    comb, spiral = _document("comb"), _document("spiral")
    blob = TrackingContext.from_document(comb).to_bytes()
    with pytest.raises(InvalidState, match="fingerprint"):
        TrackingContext.from_stored(spiral, blob)
    slower = {**comb, "intruder_speed": 2.0}  # v_I is part of the fingerprint
    with pytest.raises(InvalidState, match="fingerprint"):
        TrackingContext.from_stored(slower, blob)


@pytest.mark.parametrize("blob", [b"", b"not a zip", b"PK\x03\x04" + b"\x00" * 40])
def test_unreadable_stored_bytes_are_refused(blob: bytes) -> None:
    with pytest.raises(InvalidState, match="stored tracking context"):
        TrackingContext.from_stored(_document("l_shape"), blob)


def test_stored_bytes_of_another_format_are_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    doc = _document("comb")
    ctx = TrackingContext.from_document(doc)
    monkeypatch.setattr(stored_module, "FORMAT", stored_module.FORMAT + 1)
    newer = ctx.to_bytes()
    monkeypatch.undo()
    with pytest.raises(InvalidState, match="format"):
        TrackingContext.from_stored(doc, newer)


def test_stored_arrays_that_do_not_fit_the_route_are_refused() -> None:
    doc = _document("comb")
    ctx = TrackingContext.from_document(doc)
    data = stored_module.Precomputed(ctx.pairs, ctx.pockets, ctx._reach[:, :-1])
    with pytest.raises(InvalidState, match="reach"):
        TrackingContext.from_stored(doc, stored_module.encode(data, ctx.fingerprint))


@pytest.mark.parametrize("name", ["comb", "spiral", "rooms_corridor"])
def test_core_walk_equals_the_per_pair_walk(name: str) -> None:
    ctx = TrackingContext.from_plan(plan(SCENES[name], seed=1))
    reps, stars, memo = ctx.route.representatives, {}, {}
    assert ctx.pairs
    for pair in ctx.pairs:
        path = list(pair.vertices)
        a_i = _core_length(
            ctx.env, ctx.route, reps[pair.i].reflex_vertex, path, pair.cum, stars, memo
        )
        a_j = _core_length(
            ctx.env, ctx.route, reps[pair.j].reflex_vertex, path[::-1], pair.cum, stars, memo
        )
        assert pair.cores == (a_i, a_j)


def test_stored_paths_off_the_route_are_refused() -> None:
    doc = _document("comb")
    ctx = TrackingContext.from_document(doc)
    pair = ctx.pairs[0]
    a, b = pair.vertices[0], pair.vertices[-1]
    joined = {tuple(sorted(e)) for e in ctx.route.edges.tolist()}
    far = next(
        v for v in range(ctx.route.n_vertices) if tuple(sorted((a, v))) not in joined and v != a
    )
    broken = type(pair)(pair.i, pair.j, (a, far, b), pair.cum[:3], pair.regions, pair.cores)
    data = stored_module.Precomputed((broken, *ctx.pairs[1:]), ctx.pockets, ctx._reach)
    with pytest.raises(InvalidState, match="no edge joins"):
        TrackingContext.from_stored(doc, stored_module.encode(data, ctx.fingerprint))
