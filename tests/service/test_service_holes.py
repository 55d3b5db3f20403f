"""Polygons with holes over real HTTP (issue 19): POST /plan, GET, /track with the game."""

from __future__ import annotations

import math

import httpx
import pytest
import shapely

#: A room with a square pillar: the intruder can circle it.
PILLAR = {
    "type": "Polygon",
    "coordinates": [[[0, 0], [10, 0], [10, 10], [0, 10]], [[4, 4], [6, 4], [6, 6], [4, 6]]],
}
#: The ungraded grid keeps the test's game to a few seconds (the default is graded).
GAME = {"enabled": True, "grade_reflex": 0, "refine": 0}


@pytest.fixture(scope="module")
def pillar_plan(client: httpx.Client) -> dict:
    response = client.post("/plan", json={"polygon": PILLAR, "seed": 3, "game": GAME})
    assert response.status_code == 201, response.text
    return response.json()


def test_plan_with_holes_has_a_covering_route_and_the_games_speed(pillar_plan: dict) -> None:
    doc = pillar_plan
    assert len(doc["holes"]) == 1 and len(doc["holes"][0]) == 4
    assert doc["essential_cuts"] == []
    assert doc["speeds"]["v_prime"] is None
    assert "holes" in doc["speeds"]["v_prime_reason"]
    assert doc["coverage"]["complete"] and doc["coverage"]["uncovered_share"] <= 1e-6
    game = doc["speeds"]["game"]
    summary = doc["summary"]
    if game["v_conservative"] is None:
        assert summary["feasible"] is False
    else:
        assert summary["feasible"] is True and summary["guard_speed"] == game["v_conservative"]
    # the route lies in P (shapely's covers on P grown by a hair: an independent check)
    grown = shapely.Polygon(PILLAR["coordinates"][0], PILLAR["coordinates"][1:]).buffer(1e-9)
    route = doc["route"]
    for a, b in route["edges"]:
        assert grown.covers(shapely.LineString([route["vertices"][a], route["vertices"][b]]))
    # refinement was asked for (the default) and is refused with a reason
    assert any(w["code"] == "holes_not_refined" for w in doc.get("warnings", []))


def test_stored_plan_with_holes_reads_back(client: httpx.Client, pillar_plan: dict) -> None:
    got = client.get(f"/plans/{pillar_plan['plan_id']}")
    assert got.status_code == 200
    assert got.json()["holes"] == pillar_plan["holes"]


def test_paper_tracking_is_refused_on_holes(client: httpx.Client, pillar_plan: dict) -> None:
    r = client.post("/track", json={"plan_id": pillar_plan["plan_id"], "intruder": [1.0, 1.0]})
    assert r.status_code == 409, r.text
    assert r.json()["detail"]["code"] == "holes_need_game_strategy"


def test_game_tracking_with_holes_keeps_sight(client: httpx.Client, pillar_plan: dict) -> None:
    game = pillar_plan["speeds"]["game"]
    v = game["v_conservative"]
    if v is None:
        pytest.fail("the pillar room should have a finite certified game speed")
    grid = game["grid"]
    # dt divides the game's shortest step (tau = m h / v_I times the smallest level)
    shortest = grid["intruder_reach"] * grid["resolution"] * min(grid["reach_levels"])
    dt = shortest / math.ceil(shortest / 0.05)
    pid = pillar_plan["plan_id"]
    grown = shapely.Polygon(PILLAR["coordinates"][0], PILLAR["coordinates"][1:]).buffer(1e-9)
    # the intruder walks round the pillar at 0.8 v_I (v_I = 1)
    ring = shapely.LinearRing([[3, 3], [7, 3], [7, 7], [3, 7]])
    path = [list(ring.interpolate(0.8 * dt * k).coords[0]) for k in range(300)]
    body = {"strategy": "game", "plan_id": pid, "guard_speed": 1.1 * v, "dt": dt}
    r = client.post("/track", json={**body, "intruder": path[0]})
    assert r.status_code == 200, r.text
    step = r.json()
    assert step["guaranteed"] is True
    for point in path[1:]:
        r = client.post("/track", json={**body, "intruder": point, "state": step["state"]})
        assert r.status_code == 200, r.text
        step = r.json()
        assert step["visible"] is True
        assert grown.covers(shapely.LineString([step["guard"], point]))
