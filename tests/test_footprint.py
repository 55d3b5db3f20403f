"""The guard's footprint, robot_radius (proute/footprint.py, issue 18)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import shapely

from proute.document import encode_document
from proute.errors import InvalidOption
from proute.geometry import Environment
from proute.pipeline import plan
from service.planning import plan_document

L_ROOM = [[0, 0], [10, 0], [10, 4], [4, 4], [4, 10], [0, 10]]
COMB = [
    [0, 0], [10, 0], [10, 5], [9, 5], [9, 2], [7, 2], [7, 5], [6, 5],
    [6, 2], [4, 2], [4, 5], [3, 5], [3, 2], [1, 2], [1, 5], [0, 5],
]  # fmt: skip
#: A 10 x 6 room with a 0.5 m wide alcove that goes up from x in [2, 2.5] and turns right
#: at the top: the essential cut at the turn lies inside the alcove.
ALCOVE = [
    [0, 0], [10, 0], [10, 6], [2.5, 6], [2.5, 8.5], [6, 8.5], [6, 9], [2, 9], [2, 6], [0, 6],
]  # fmt: skip
#: Two 5 x 5 rooms joined by a 0.8 m door in a 0.2 m wall.
TWO_ROOMS = [
    [0, 0], [5, 0], [5, 2.1], [5.2, 2.1], [5.2, 0], [10.2, 0], [10.2, 5], [5.2, 5],
    [5.2, 2.9], [5, 2.9], [5, 5], [0, 5],
]  # fmt: skip


def _route_samples(doc: dict, per_unit: float = 50.0) -> np.ndarray:
    """Every route vertex and dense samples of every edge."""
    verts = np.asarray(doc["route"]["vertices"], dtype=float)
    pts = [verts]
    for a, b in doc["route"]["edges"]:
        p, q = verts[a], verts[b]
        m = max(2, int(np.ceil(np.hypot(*(q - p)) * per_unit)))
        t = np.linspace(0.0, 1.0, m)[:, None]
        pts.append(p + t * (q - p))
    return np.vstack(pts)


def _clearance(polygon: list, points: np.ndarray) -> np.ndarray:
    return shapely.distance(shapely.points(points), shapely.Polygon(polygon).exterior)


def _unseen(polygon: list, doc: dict, rng: np.random.Generator, k: int = 400) -> np.ndarray:
    """Sampled points of P that no sampled route point sees (SPEC.md section 11)."""
    env = Environment(polygon)
    route = _route_samples(doc, per_unit=4.0)
    seen = shapely.union_all(
        [shapely.Polygon(env.visibility_polygon(x)).buffer(1e-7) for x in route]
    )
    x0, y0, x1, y1 = env.bounds
    pts = np.column_stack([rng.uniform(x0, x1, 4 * k), rng.uniform(y0, y1, 4 * k)])
    pts = pts[env.contains_points(pts)][:k]
    return pts[~shapely.covers(seen, shapely.points(pts))]


def _doc(polygon: list, r: float, seed: int = 3) -> dict:
    return plan_document(
        {"polygon": polygon, "seed": seed, "robot_radius": r, "refine": {"enabled": False}}
    )


@pytest.mark.parametrize(("polygon", "r"), [(L_ROOM, 0.5), (COMB, 0.3), (COMB, 0.45)])
def test_route_keeps_clearance_and_sees_everything(polygon: list, r: float) -> None:
    doc = _doc(polygon, r)
    eps = 1e-9 * Environment(polygon).diam
    assert _clearance(polygon, _route_samples(doc)).min() >= r - eps
    assert doc["robot_radius"] == r and doc["summary"]["unguarded"] == []
    assert len(_unseen(polygon, doc, np.random.default_rng(18))) == 0
    for cut in doc["essential_cuts"]:  # every essential cut touched inside P (-) r
        assert cut["vertex"] is not None


def test_footprint_changes_the_route() -> None:
    """The clearance is not vacuous: the point guard's route comes closer to the walls."""
    point = _doc(COMB, 0.0)
    assert _clearance(COMB, _route_samples(point)).min() < 0.45
    assert _clearance(COMB, _route_samples(_doc(COMB, 0.45))).min() >= 0.45 - 1e-8


def test_narrow_pocket_is_reported_and_the_rest_is_covered() -> None:
    r = 0.3  # the alcove is 0.5 wide: a 0.6 m robot cannot enter it
    doc = _doc(ALCOVE, r)
    unguarded = doc["summary"]["unguarded"]
    assert unguarded, "the alcove's cut must be reported"
    env = Environment(ALCOVE)
    alcove = shapely.box(2.0, 6.0, 6.0, 9.0).intersection(env.shape)
    for entry in unguarded:
        if entry["cut"] is not None:
            cut = env.essential_cuts[entry["cut"]]
            assert entry["reflex_vertex"] == cut.vertex
            assert 0.2 <= entry["widest_robot_radius"] < r  # half the alcove's width, ~0.25
            pocket = shapely.Polygon(cut.pocket.ring)  # the region behind the cut
            assert alcove.buffer(1e-9).covers(pocket) and pocket.area > 0
    assert _clearance(ALCOVE, _route_samples(doc)).min() >= r - 1e-8
    unseen = _unseen(ALCOVE, doc, np.random.default_rng(5))
    # only points inside the unguarded alcove may be hidden from the route
    assert shapely.covers(alcove.buffer(1e-9), shapely.points(unseen)).all()
    # the plan still has a speed for the rest (bounded, finite)
    assert doc["speeds"]["bounded"] is True


def test_door_narrower_than_the_robot_splits_the_floor() -> None:
    with pytest.raises(InvalidOption) as err:
        _doc(TWO_ROOMS, 0.45)  # the door is 0.8 wide < 0.9
    assert err.value.code == "floor_splits"
    details = err.value.details
    assert details["pieces"] == 2
    assert details["passage"] == pytest.approx([5.1, 2.5], abs=0.2)
    assert 0.38 <= details["widest_radius"] <= 0.4  # half the door's width
    assert "narrower than 0.9" in err.value.message
    doc = _doc(TWO_ROOMS, 0.35)  # fits through the door
    assert _clearance(TWO_ROOMS, _route_samples(doc)).min() >= 0.35 - 1e-8


def test_robot_that_does_not_fit() -> None:
    with pytest.raises(InvalidOption) as err:
        _doc(L_ROOM, 2.5)
    assert err.value.code == "robot_does_not_fit"
    # the largest disc sits in the L's corner square, touching two walls and the reflex
    # vertex (4, 4): centre (c, c) with sqrt(2) (4 - c) = c
    widest = 4 * np.sqrt(2) / (1 + np.sqrt(2))
    assert err.value.details["widest_radius"] == pytest.approx(widest, abs=1e-3)


def _untimed(doc: dict) -> bytes:
    """The document's bytes with the stages' wall-clock seconds zeroed (they vary per run)."""
    doc = json.loads(encode_document(doc))
    for stage in doc["stages"]:
        stage["seconds"] = 0.0
    return encode_document(doc)


def test_zero_radius_gives_todays_plan_byte_for_byte() -> None:
    base = {"polygon": COMB, "seed": 11, "refine": {"enabled": False}}
    today = _untimed(plan_document(base))
    assert _untimed(plan_document({**base, "robot_radius": 0.0})) == today
    # a point guard's document has no footprint parts (the service's summary has no
    # `unguarded`, the document no `robot_radius`)
    assert b'"unguarded"' not in today and b'"robot_radius"' not in today
    a, b = plan(COMB, seed=4), plan(COMB, seed=4, robot_radius=0.0)
    assert _untimed(a.to_dict()) == _untimed(b.to_dict())


def test_bad_radius_is_refused() -> None:
    from pydantic import ValidationError

    from service.schemas import PlanRequest

    for bad in (-0.1, float("nan"), "0.2"):
        with pytest.raises(ValidationError):
            PlanRequest.model_validate({"polygon": L_ROOM, "robot_radius": bad})
    with pytest.raises(InvalidOption, match="robot_radius"):
        plan(L_ROOM, seed=1, robot_radius=-1.0)


@pytest.mark.parametrize(("polygon", "r"), [(L_ROOM, 0.5), (COMB, 0.3)])
def test_refined_route_keeps_clearance(polygon: list, r: float) -> None:
    """The refiner's corridors use P (-) r for the route's edges (optim/refine.py)."""
    doc = plan_document({"polygon": polygon, "seed": 2, "robot_radius": r})
    assert doc["stages"][-1]["name"] == "refined"
    assert _clearance(polygon, _route_samples(doc)).min() >= r - 1e-8
    assert doc["speeds"]["v_prime"] <= doc["stages"][-2]["v_prime"]
    assert len(_unseen(polygon, doc, np.random.default_rng(7))) == 0


def test_cli_robot_radius(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    from service.cli import main

    path = tmp_path / "comb.json"
    path.write_text(json.dumps(COMB))
    assert main(["plan", str(path), "--seed", "3", "--no-refine", "--robot-radius", "0.3"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["robot_radius"] == 0.3
    assert _clearance(COMB, _route_samples(doc)).min() >= 0.3 - 1e-8
    path.write_text(json.dumps(TWO_ROOMS))
    assert main(["plan", str(path), "--robot-radius", "0.45"]) == 2
    assert "floor_splits" in capsys.readouterr().err
