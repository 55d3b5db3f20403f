"""Tracking: Algorithms 3 and 4, the guard's motion and the state (SPEC.md section 10)."""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from proute.errors import InvalidOption, InvalidState, NoFeasibleStart, OutsidePolygon
from proute.geometry import Environment
from proute.pipeline import plan
from proute.route import Route
from proute.simulate import random_point
from proute.tracking import (
    DEFAULT_RULE,
    START_RULES,
    TrackingContext,
    start_tracking,
    track_step,
)
from tests.scenes import SCENES


@pytest.fixture(scope="module")
def comb() -> tuple:
    p = plan(SCENES["comb"], seed=1)
    return p, TrackingContext.from_plan(p)


def _walk(
    ctx: TrackingContext, points: list, *, dt: float = 0.05, rule: str = DEFAULT_RULE
) -> list:
    results = [start_tracking(ctx, points[0])]
    for x in points[1:]:
        results.append(track_step(ctx, results[-1].state, x, dt=dt, rule=rule))
    return results


def _line(a: list[float], b: list[float], step: float) -> list[np.ndarray]:
    a_, b_ = np.asarray(a, float), np.asarray(b, float)
    n = math.ceil(np.hypot(*(b_ - a_)) / step)
    return [a_ + (b_ - a_) * k / n for k in range(n + 1)]


# ----------------------------------------------------------------- analytic scenes
def test_convex_guard_stays_at_centroid() -> None:
    p = plan(SCENES["square"], seed=0)
    ctx = TrackingContext.from_plan(p)
    assert ctx.v_prime == 0.0 and not ctx.pairs
    path = _line([0.2, 0.2], [3.8, 3.5], 0.04) + _line([3.8, 3.5], [0.1, 3.9], 0.04)[1:]
    results = _walk(ctx, path)
    for r in results:
        assert r.guard == pytest.approx((2.0, 2.0))
        assert r.visible and r.reached and r.active_pair is None
    assert results[-1].state["step"] == len(path) - 1


def test_l_shape_start_is_nearest_route_point_and_guard_never_moves() -> None:
    p = plan(SCENES["l_shape"], seed=0)
    ctx = TrackingContext.from_plan(p)
    assert ctx.v_prime == 0.0 and not ctx.pairs  # one reflex vertex: no pair
    x0 = np.array([0.5, 3.5])  # in the upper arm
    start = start_tracking(ctx, x0)
    # Algorithm 3 without constraints: the route point nearest to x_I(0) (all see it)
    seg = p.route.segments()
    d = seg[:, 1] - seg[:, 0]
    t = np.clip(np.einsum("ij,ij->i", x0 - seg[:, 0], d) / np.einsum("ij,ij->i", d, d), 0, 1)
    nearest = seg[:, 0] + t[:, None] * d
    best = nearest[np.argmin(np.hypot(*(nearest - x0).T))]
    assert start.guard == pytest.approx(tuple(best), abs=1e-9)
    # through both arms and back: v' = 0, the guard never moves and always sees
    path = _line(x0, [1.0, 1.0], 0.05) + _line([1.0, 1.0], [3.8, 0.3], 0.05)[1:]
    for r in _walk(ctx, path):
        assert r.guard == pytest.approx(start.guard) and r.visible


@pytest.mark.parametrize("rule", ["paper", "urgent"])
def test_reached_target_is_at_rho_d_from_the_representative(comb: tuple, rule: str) -> None:
    """Algorithm 4's placement: d_tree(x_g, p_e) = a_e + rho d(x_I, R'_ij(p_e)), clamped.

    a_e is the core of end e (decision 7); the clamp is the far end's core (decision 4).
    """
    p, ctx = comb
    rng = np.random.default_rng(5)
    x = random_point(ctx.env, rng)
    while True:
        try:
            r = start_tracking(ctx, x)
            break
        except NoFeasibleStart:
            x = random_point(ctx.env, rng)
    goal = random_point(ctx.env, rng)
    checked = 0
    for _ in range(300):
        nxt = x + 0.05 * (goal - x) / max(np.hypot(*(goal - x)), 1e-12)
        if not ctx.env.segment_in_polygon(x, nxt) or np.hypot(*(goal - x)) < 0.05:
            goal = random_point(ctx.env, rng)
            continue
        r = track_step(ctx, r.state, nxt, dt=0.05, rule=rule)
        x = nxt
        if r.reached and r.state["active"] is not None:
            q, end = r.state["active"]
            pair = ctx.pairs[q]
            d = ctx.region_distance(q, end, ctx.pocket_distances(x))
            a_e, a_f = pair.cores if end == 0 else pair.cores[::-1]
            expected = min(a_e + ctx.rho * d, max(pair.length - a_f, a_e))
            p_e = p.route.vertices[pair.vertices[0 if end == 0 else -1]]
            along = _tree_distance_on_path(ctx, q, np.asarray(r.guard), end)
            assert along == pytest.approx(expected, abs=1e-7)
            checked += 1
            assert np.all(np.isfinite(p_e))
    assert checked > 20


def _tree_distance_on_path(ctx: TrackingContext, q: int, point: np.ndarray, end: int) -> float:
    pair = ctx.pairs[q]
    verts = ctx.route.vertices[list(pair.vertices)]
    best = None
    for k in range(len(verts) - 1):
        a, b = verts[k], verts[k + 1]
        d = b - a
        t = float(np.clip((point - a) @ d / (d @ d), 0, 1))
        gap = float(np.hypot(*(a + t * d - point)))
        s = pair.cum[k] + t * float(np.hypot(*d))
        if best is None or gap < best[0]:
            best = (gap, s)
    assert best is not None and best[0] < 1e-9
    return best[1] if end == 0 else pair.length - best[1]


def test_intruder_inside_region_pulls_guard_to_representative(comb: tuple) -> None:
    """Urgent rule: an intruder standing in R'_ij(p_i) brings the guard into p_i's core.

    The core (decision 7) is the piece of gamma_ij at p_i inside R(v(i)): p_i itself or
    a point of R(v(i)) next to it, from which v(i) hides nothing.
    """
    p, ctx = comb
    pair = ctx.pairs[0]
    p_i = p.route.vertices[pair.vertices[0]]
    # start at p_j's end of the path: the intruder sits near p_i's reflex vertex, in R'
    pocket = ctx.pockets[pair.regions[0][0]]
    inside = pocket.ring.mean(axis=0)
    assert ctx.pocket_distances(inside)[pair.regions[0][0]] == 0.0
    r = start_tracking(ctx, inside)
    for _ in range(400):
        r = track_step(ctx, r.state, inside, dt=0.05, rule="urgent")
    k = ctx.route.representatives[pair.i].reflex_vertex
    star = ctx.env.star_region_shape(k).buffer(ctx.env.eps)
    assert star.covers(shapely.Point(r.guard))
    assert _tree_distance_on_path(ctx, 0, np.asarray(r.guard), 0) <= pair.cores[0] + 1e-9
    assert r.reached and r.visible
    assert np.all(np.isfinite(p_i))


# ----------------------------------------------------------------------- geometry
def test_pocket_distances_match_geodesic_index(comb: tuple) -> None:
    _, ctx = comb
    rng = np.random.default_rng(2)
    geodesic = ctx.env.geodesic
    for _ in range(40):
        x = random_point(ctx.env, rng)
        d = ctx.pocket_distances(x)
        for m, pocket in enumerate(ctx.pockets):
            assert d[m] == pytest.approx(geodesic.point_to_pocket(x, pocket), abs=1e-9)


# --------------------------------------------------------------------- Algorithm 3
def test_start_sees_intruder_and_meets_constraints(comb: tuple) -> None:
    """The paper's rule (strict=True): every pair, both ends."""
    _, ctx = comb
    rng = np.random.default_rng(3)
    started = 0
    for _ in range(30):
        x = random_point(ctx.env, rng)
        try:
            r = start_tracking(ctx, x, strict=True)
        except NoFeasibleStart as exc:
            assert exc.code == "no_feasible_start" and exc.details["constraint"]
            continue
        started += 1
        assert r.visible and r.start_rule == "strict"
        assert start_tracking(ctx, x).to_dict() == r.to_dict()  # strict is tried first
        assert _min_slack(ctx, x, np.asarray(r.guard), range(len(ctx.pairs))) >= -1e-7
    assert started > 5


def _min_slack(
    ctx: TrackingContext, x: np.ndarray, g: np.ndarray, pair_ids: Iterable[int]
) -> float:
    """min over the pairs and both ends of rho d(x, R'_ij(p_e)) - d_tree(g, p_e)."""
    d = ctx.pocket_distances(x)
    best = math.inf
    for q in pair_ids:
        pair = ctx.pairs[q]
        for end in (0, 1):
            radius = ctx.rho * ctx.region_distance(q, end, d)
            rep = ctx.route.representatives[pair.i if end == 0 else pair.j]
            best = min(best, radius - _tree_distance_to_vertex(ctx, g, rep.vertex))
    return best


def _pairs_through(ctx: TrackingContext, g: np.ndarray) -> list[int]:
    """The pair paths gamma_ij that pass through g (geometrically, within eps)."""
    out = []
    for q, pair in enumerate(ctx.pairs):
        verts = ctx.route.vertices[list(pair.vertices)]
        for a, b in itertools.pairwise(verts):
            d = b - a
            t = float(np.clip((g - a) @ d / (d @ d), 0, 1))
            if np.hypot(*(a + t * d - g)) <= 10 * ctx.env.eps:
                out.append(q)
                break
    return out


#: agplib randsimple-20-1 (../shared/polygons/agplib_simplerand): with plan(seed=1) no
#: route point meets the paper's all-pairs condition for any intruder start.
RANDSIMPLE_20_1 = [
    [3.3453252939507365, 5.152417876757681],
    [4.56964466907084, 4.434112290851772],
    [2.990969273261726, 4.358941366896033],
    [-1.648869906552136, 5.944620854221284],
    [7.07633207179606, 1.166239351965487],
    [7.034027734771371, 1.6574246194213629],
    [8.507412764243782, 3.655031168833375],
    [13.109639695845544, 5.455331605859101],
    [12.64738021697849, 7.803006804548204],
    [6.054546925249171, 7.866376008838415],
    [3.5821968968957663, 9.926278525032103],
    [14.26908371038735, 9.825916112400591],
    [9.838039012625813, 10.504358172416687],
    [0.8827832043170929, 10.70221396535635],
    [4.185707269236445, 7.648181322962046],
    [10.700615999288857, 6.424419324845076],
    [6.757501590996981, 3.4017199594527483],
    [3.6048890640959144, 6.543008344247937],
    [2.9554162742570043, 6.858058384619653],
    [-2.130536885932088, 8.785307914018631],
]


def _margin_oracle(ctx: TrackingContext, x: np.ndarray, g: np.ndarray, rho: float) -> float:
    """Phi of decision 2 at g, from geometry: the pair paths through g (sampled as above),
    the tree distance from g to each end's representative less its core, per reflex vertex
    the best pair, the worst vertex."""
    d = ctx.pocket_distances(x)
    per_vertex: dict[int, float] = {}
    for q in _pairs_through(ctx, g):
        pair = ctx.pairs[q]
        for end, rep_index in ((0, pair.i), (1, pair.j)):
            dist = ctx.region_distance(q, end, d)
            rep = ctx.route.representatives[rep_index]
            if math.isinf(dist):
                slack = math.inf
            else:
                reach = 0.0 if dist <= ctx.env.eps else rho * dist
                gap = _tree_distance_to_vertex(ctx, g, rep.vertex) - pair.cores[end]
                slack = reach - max(gap, 0.0)
            per_vertex[rep.reflex_vertex] = max(per_vertex.get(rep.reflex_vertex, -math.inf), slack)
    return min(per_vertex.values(), default=-math.inf)


def test_infeasible_strict_start_falls_back_to_margin() -> None:
    """When the paper's all-pairs condition fails, the start meets the margin rule's
    per-vertex constraints (Phi >= 0, checked by an oracle), or it is refused (409)."""
    ctx = TrackingContext.from_plan(plan(RANDSIMPLE_20_1, seed=1))
    rng = np.random.default_rng(0)
    rules = []
    for _ in range(8):
        x = random_point(ctx.env, rng)
        with pytest.raises(NoFeasibleStart) as info:
            start_tracking(ctx, x, strict=True)
        assert info.value.details["constraint"] in ("reachability", "visibility")
        try:
            r = start_tracking(ctx, x)
        except NoFeasibleStart as exc:
            rules.append(None)
            assert exc.details["constraint"] in ("reachability", "visibility")
            continue
        rules.append(r.start_rule)
        g = np.asarray(r.guard)
        assert r.visible and ctx.env.segment_in_polygon(g, x)
        assert r.reached and r.target == r.guard and r.active_pair is None
        assert r.to_dict()["start_rule"] == r.start_rule == "margin"
        assert _margin_oracle(ctx, x, g, ctx.rho) >= -1e-7
        # the state it returns is a valid start for Algorithm 4
        step = track_step(ctx, r.state, x, dt=0.05)
        assert "start_rule" not in step.to_dict() and step.start_rule is None
    assert "margin" in rules


def _tree_distance_to_vertex(ctx: TrackingContext, point: np.ndarray, vertex: int) -> float:
    best = math.inf
    for e, (a, b) in enumerate(ctx.route.edges.tolist()):
        pa, pb = ctx.route.vertices[a], ctx.route.vertices[b]
        d = pb - pa
        t = float(np.clip((point - pa) @ d / (d @ d), 0, 1))
        if np.hypot(*(pa + t * d - point)) < 1e-9:
            length = float(ctx.route.edge_lengths[e])
            best = min(
                best,
                t * length + ctx.tree_distance[a, vertex],
                (1 - t) * length + ctx.tree_distance[b, vertex],
            )
    return best


def test_no_feasible_start_names_the_constraint(comb: tuple) -> None:
    p, _ = comb
    slow = TrackingContext.build(p.env, p.route, 1e-6, p.intruder_speed)  # rho ~ 0
    with pytest.raises(NoFeasibleStart, match="representatives") as info:
        start_tracking(slow, [5.0, 1.0], strict=True)
    assert info.value.details["constraint"] == "reachability"
    # without strict: no route point meets the margin rule either, so no false start
    # (issue 13: a start outside every guarantee lost LOS at step 1); the error names
    # the best point's shortfall
    with pytest.raises(NoFeasibleStart, match="misses by") as info:
        start_tracking(slow, [5.0, 1.0])
    assert info.value.details["constraint"] == "reachability"
    assert info.value.details["margin"] < 0
    # the same start with a guard fast enough for the constraints is accepted
    r = start_tracking(slow, [5.0, 1.0], guard_speed=10.0)
    assert r.start_rule in START_RULES and r.visible


def test_no_route_point_sees_the_intruder() -> None:
    """The only start failure left: visibility (a hand-made route in the lower arm)."""
    env = Environment(SCENES["l_shape"])
    route = Route(np.array([[3.6, 0.2], [3.9, 0.4]]), np.array([[0, 1]]))
    ctx = TrackingContext.build(env, route, 1.0, 1.0)
    with pytest.raises(NoFeasibleStart, match="sees the intruder") as info:
        start_tracking(ctx, [0.5, 3.8])  # top of the upper arm
    assert info.value.details["constraint"] == "visibility"
    r = start_tracking(ctx, [1.0, 1.0])
    assert r.visible and r.start_rule == START_RULES[0]


def test_outside_intruder_is_refused(comb: tuple) -> None:
    _, ctx = comb
    with pytest.raises(OutsidePolygon):
        start_tracking(ctx, [2.0, 4.0])  # between two teeth
    r = start_tracking(ctx, [5.0, 1.0])
    with pytest.raises(OutsidePolygon):
        track_step(ctx, r.state, [5.0, -0.01], dt=1.0)


# ------------------------------------------------------------------------- state
def test_state_round_trips_through_json_and_document(comb: tuple) -> None:
    p, ctx = comb
    doc = json.loads(json.dumps(p.to_dict()))
    ctx2 = TrackingContext.from_document(doc)
    assert ctx2.fingerprint == ctx.fingerprint
    path = _line([5.0, 1.0], [6.5, 1.5], 0.05) + _line([6.5, 1.5], [6.5, 4.5], 0.05)[1:]
    a = _walk(ctx, path)
    r = start_tracking(ctx2, path[0])
    b = [r]
    for x in path[1:]:
        r = track_step(ctx2, json.loads(json.dumps(r.state)), x, dt=0.05)
        b.append(r)
    for ra, rb in zip(a, b, strict=True):
        assert ra.to_dict() == rb.to_dict()
        assert json.loads(json.dumps(ra.to_dict())) == ra.to_dict()


def _tamper(state: dict, **changes: object) -> dict:
    out = dict(state)
    out.update(changes)
    return out


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"fingerprint": "0" * 16}, "another plan"),
        ({"edge": 99}, "edge"),
        ({"edge": -1}, "edge"),
        ({"edge": True}, "edge"),
        ({"t": 1.5}, "parameter"),
        ({"t": "0.5"}, "parameter"),
        ({"t": float("nan")}, "parameter"),
        ({"intruder": [1.0]}, "intruder"),
        ({"intruder": [2.0, 4.0]}, "not in the polygon"),
        ({"active": [999, 0]}, "active"),
        ({"active": [0, 2]}, "active"),
        ({"step": -1}, "step"),
        ({"version": 2}, "version"),
        ({"extra": 1}, "unknown keys"),
    ],
)
def test_tampered_state_is_refused(comb: tuple, changes: dict, match: str) -> None:
    _, ctx = comb
    state = start_tracking(ctx, [5.0, 1.0]).state
    with pytest.raises(InvalidState, match=match):
        track_step(ctx, _tamper(state, **changes), [5.0, 1.0], dt=0.05)


def test_missing_key_and_non_mapping_state_are_refused(comb: tuple) -> None:
    _, ctx = comb
    state = start_tracking(ctx, [5.0, 1.0]).state
    broken = {k: v for k, v in state.items() if k != "t"}
    with pytest.raises(InvalidState, match="missing"):
        track_step(ctx, broken, [5.0, 1.0], dt=0.05)
    with pytest.raises(InvalidState):
        track_step(ctx, [1, 2], [5.0, 1.0], dt=0.05)  # type: ignore[arg-type]


def test_state_from_another_plan_is_refused(comb: tuple) -> None:
    _, ctx = comb
    other = TrackingContext.build(ctx.env, ctx.route, ctx.v_prime * 1.5, ctx.intruder_speed)
    assert other.fingerprint != ctx.fingerprint
    state = start_tracking(other, [5.0, 1.0]).state
    with pytest.raises(InvalidState, match="another plan"):
        track_step(ctx, state, [5.0, 1.0], dt=0.05)


def test_impossible_intruder_jump_is_refused(comb: tuple) -> None:
    _, ctx = comb
    state = start_tracking(ctx, [5.0, 1.0]).state
    with pytest.raises(InvalidState, match="moved") as info:
        track_step(ctx, state, [5.5, 1.0], dt=0.1)  # 0.5 in 0.1 s at v_I = 1
    assert info.value.code == "impossible_motion"
    # round a tooth: Euclidean 0.9 but geodesically longer than 1
    state = {**state, "intruder": [3.05, 2.5]}  # in a tooth, 0.614 round its corner
    with pytest.raises(InvalidState, match="geodesic"):
        track_step(ctx, state, [2.9, 1.95], dt=0.6)  # Euclidean 0.570 < 0.6


@pytest.mark.parametrize("dt", [0.0, -1.0, float("inf"), float("nan")])
def test_bad_dt_is_refused(comb: tuple, dt: float) -> None:
    _, ctx = comb
    state = start_tracking(ctx, [5.0, 1.0]).state
    with pytest.raises(InvalidOption):
        track_step(ctx, state, [5.0, 1.0], dt=dt)


def test_bad_guard_speed_and_rule_are_refused(comb: tuple) -> None:
    _, ctx = comb
    state = start_tracking(ctx, [5.0, 1.0]).state
    with pytest.raises(InvalidOption):
        track_step(ctx, state, [5.0, 1.0], dt=0.05, guard_speed=-1.0)
    with pytest.raises(InvalidOption):
        track_step(ctx, state, [5.0, 1.0], dt=0.05, rule="nope")


def test_malformed_document_is_refused() -> None:
    with pytest.raises(InvalidState, match="malformed"):
        TrackingContext.from_document({"polygon": SCENES["square"]})


# --------------------------------------------------- motion on generated polygons
def _generated_polygons() -> st.SearchStrategy:
    try:
        from tests.strategies import radial_polygons
    except ImportError:  # pragma: no cover - the shared generator is present
        pytest.skip("tests/strategies.py not available")
    return radial_polygons(min_n=5, max_n=9)


@settings(
    max_examples=8,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
@given(
    vertices=_generated_polygons(),
    seed=st.integers(0, 2**16),
    factor=st.sampled_from([0.5, 1.0, 2.0]),
)
def test_guard_stays_on_route_within_speed_cap(vertices: list, seed: int, factor: float) -> None:
    from proute.errors import ProuteError
    from proute.simulate import simulate

    try:
        p = plan(vertices, seed=seed)
    except ProuteError:
        return
    if not math.isfinite(p.v_prime):
        return
    ctx = TrackingContext.from_plan(p)
    for rule in ("paper", "urgent"):
        try:
            r = simulate(
                ctx,
                "random_waypoints",
                guard_speed=factor * p.v_prime,
                dt=0.05,
                steps=60,
                seed=seed,
                rule=rule,
            )
        except NoFeasibleStart:
            return
        assert r.off_route == 0
        assert r.speed_cap_violations == 0
        assert r.intruder_violations == 0
        assert r.max_guard_speed <= factor * p.v_prime * (1 + 1e-9) + 1e-9


# cgshop2025 simple-polygon_10_297edd18: every pair has an empty region (v' = 0), the
# route meets the kernel of P, and the nearest visible route point does not see all of P
_KITE = [
    [41.0, 46.0], [12.0, 17.0], [15.0, 5.0], [36.0, 6.0], [40.0, 20.0],
    [55.0, 20.0], [50.0, 30.0], [51.0, 42.0], [55.0, 45.0], [40.0, 66.0],
]  # fmt: skip


def test_still_guard_starts_where_it_sees_all_of_the_polygon() -> None:
    import shapely

    from proute.simulate import simulate

    ctx = TrackingContext.from_plan(plan(_KITE, seed=1))
    # the guard never moves: v' = 0, every pair is one-ended (decision 1)
    assert ctx.v_prime == 0.0
    assert all(not (pair.regions[0] and pair.regions[1]) for pair in ctx.pairs)
    area = shapely.Polygon(_KITE).area
    rng = np.random.default_rng(0)
    for _ in range(12):
        start = start_tracking(ctx, random_point(ctx.env, rng))
        seen = shapely.Polygon(ctx.env.visibility_polygon(np.array(start.guard))).area
        assert seen == pytest.approx(area, rel=1e-6) and start.start_rule == "strict"
    # the intruder that escaped the nearest-point start (step 641 of this run)
    r = simulate(ctx, "greedy_escape", dt=0.05, steps=700, seed=1)
    assert r.los_fraction == 1.0 and r.first_loss is None


# ------------------------------------------------ regressions: LOS lost at v_g = v'
_LOSSES = Path(__file__).parent / "data" / "tracking_losses.json"


@pytest.fixture(scope="module")
def loss_plans() -> dict:
    plans = json.loads(_LOSSES.read_text())["plans"]
    return {name: TrackingContext.from_document(doc) for name, doc in plans.items()}


@pytest.mark.parametrize(
    "name",
    [
        # guard on the leaf edge below reflex vertex (9, 19), between p(v(9, 21)) and
        # p(v(9, 19)): it walked toward p(v(9, 21)) and lost the corridor behind (9, 19)
        "officelike_scot/general_40_2",
        # guard crossed the tree vertex p(v(12, 12)) in one step, onto an edge whose pairs
        # were not among the step's candidates, and lost an intruder on the wall y = 12
        "sbgdb_ortho/srpg_iso_aligned0000041",
    ],
)
def test_guard_keeps_los_at_v_prime_on_past_losses(loss_plans: dict, name: str) -> None:
    from proute.simulate import simulate

    ctx = loss_plans[name]
    r = simulate(ctx, "random_waypoints", guard_speed=ctx.v_prime, dt=0.05, steps=1000, seed=1)
    assert r.first_loss is None, r.first_loss
    assert r.off_route == 0 and r.speed_cap_violations == 0


def test_core_of_a_representative_on_a_wall_reaches_the_next_vertex(loss_plans: dict) -> None:
    """Decision 7: the leaf edge (9, 18.74)-(9, 19) lies in R(v) of v = (9, 21)."""
    ctx = loss_plans["officelike_scot/general_40_2"]
    reps = ctx.route.representatives
    leaf, corner = 0, 11  # route vertices: p(v(9, 21)) and p(v(9, 19))
    assert ctx.env.vertices[reps[10].reflex_vertex].tolist() == [9.0, 21.0]
    assert reps[10].vertex == leaf and reps[11].vertex == corner
    edge = float(ctx.tree_distance[leaf, corner])
    for q, pair in enumerate(ctx.pairs):
        if pair.vertices[0] == leaf and len(pair.vertices) > 2 and pair.vertices[1] == corner:
            assert pair.cores[0] == pytest.approx(edge, abs=1e-5), q
        if pair.vertices[-1] == leaf and pair.vertices[-2] == corner and len(pair.vertices) > 2:
            assert pair.cores[1] == pytest.approx(edge, abs=1e-5), q
    # the pair of the two (one empty region) is kept, for p(v(9, 19))'s end only
    (q,) = [q for q, p in enumerate(ctx.pairs) if {p.i, p.j} == {10, 11}]
    pair = ctx.pairs[q]
    ends = [bool(pair.regions[0]), bool(pair.regions[1])]
    assert ends == ([False, True] if pair.i == 10 else [True, False])
    d = ctx.pocket_distances([9.5, 20.0])  # in the corridor behind (9, 19)
    assert math.isinf(ctx.region_distance(q, ends.index(False), d))
    assert ctx.region_distance(q, ends.index(True), d) == 0.0


def test_move_stops_at_a_crossed_tree_vertex_and_selects_again(loss_plans: dict) -> None:
    """Decision 6: the intruder on the wall y = 12 keeps the guard at p(v(12, 12))."""
    ctx = loss_plans["sbgdb_ortho/srpg_iso_aligned0000041"]
    corner = 0  # route vertex (12.80, 12) = p(v(12, 12))
    assert ctx.route.vertices[corner][1] == 12.0
    # the guard just before it on edge (0, 13), the intruder walking along y = 12
    (e,) = [k for k, (a, b) in enumerate(ctx.route.edges.tolist()) if {a, b} == {0, 13}]
    a = int(ctx.route.edges[e][0])
    length = float(ctx.route.edge_lengths[e])
    t = 0.0004 * 3.8446 / length
    t = t if a == corner else 1.0 - t
    state = start_tracking(ctx, [11.5961, 12.0]).state
    state = {**state, "edge": e, "t": t}
    r = track_step(ctx, state, [11.6461, 12.0], dt=0.05, rule="urgent")
    # at the corner, up to its core (R(v) grown by eps: 1e-7 along this edge)
    assert r.guard == pytest.approx(tuple(ctx.route.vertices[corner]), abs=1e-6)
    assert r.visible


def test_first_vertex_between() -> None:
    from proute.tracking.paths import _first_vertex_between

    cum = np.array([0.0, 1.0, 2.0, 3.0])
    assert _first_vertex_between(cum, 0.5, 2.5, 1e-9) == 1.0
    assert _first_vertex_between(cum, 2.5, 0.5, 1e-9) == 2.0
    assert _first_vertex_between(cum, 1.0, 1.9, 1e-9) is None  # starts at a vertex
    assert _first_vertex_between(cum, 0.2, 1.0, 1e-9) is None  # ends at one
    assert _first_vertex_between(cum, 0.2, 0.2, 1e-9) is None


@pytest.mark.parametrize("scene", ["comb", "spiral"])
def test_context_regions_equal_the_speed_tables_regions(scene: str) -> None:
    """The context's prefix unions (one tree walk per representative) give every pair the
    regions that :func:`proute.speeds.pair_regions` forms edge by edge along gamma_ij."""
    from proute.speeds import pair_regions

    p = plan(SCENES[scene], seed=1)
    ctx = TrackingContext.from_plan(p)
    assert ctx.pairs
    for pair in ctx.pairs:
        union_i, union_j, path = pair_regions(p.env, p.route, pair.i, pair.j)
        assert tuple(path) == pair.vertices
        for union, ids in ((union_i, pair.regions[0]), (union_j, pair.regions[1])):
            expected = sorted(
                (pk.start, pk.end, tuple(map(tuple, np.asarray(pk.chord).tolist())))
                for pk in union.pockets
            )
            got = sorted(
                (
                    ctx.pockets[m].start,
                    ctx.pockets[m].end,
                    tuple(map(tuple, np.asarray(ctx.pockets[m].chord).tolist())),
                )
                for m in ids
            )
            assert got == expected
