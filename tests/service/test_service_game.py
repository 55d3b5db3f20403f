"""POST /track with ``strategy: "game"`` (issue 8) over real HTTP: start, steps, errors."""

from __future__ import annotations

import base64
import json

import httpx
import pytest
import shapely
from svc_helpers import L_SHAPE, SQUARE

from tests.scenes import SCENES

GAME = {"enabled": True, "resolution": 0.5}


def _plan(client: httpx.Client, polygon: object, **extra: object) -> dict:
    response = client.post("/plan", json={"polygon": polygon, "seed": 7, **extra})
    assert response.status_code == 201, response.text
    return response.json()


def _track(client: httpx.Client, **body: object) -> httpx.Response:
    return client.post("/track", json={"strategy": "game", **body})


@pytest.fixture(scope="module")
def l_plan(client: httpx.Client) -> dict:
    doc = _plan(client, L_SHAPE, game=GAME)
    assert doc["speeds"]["game"]["v_conservative"] is not None
    return doc


def test_game_tracking_keeps_sight_carrying_state(client: httpx.Client, l_plan: dict) -> None:
    polygon = shapely.Polygon(L_SHAPE).buffer(1e-9)
    pid = l_plan["plan_id"]
    path = [[2.0, 9.0 - 0.1 * k] for k in range(60)] + [[2.0 + 0.1 * k, 3.0] for k in range(60)]
    body = _track(client, plan_id=pid, intruder=path[0], guard_speed=1.0, dt=0.1)
    assert body.status_code == 200, body.text
    step = body.json()
    assert step["strategy"] == "game" and step["guaranteed"] is True
    for point in path[1:]:
        r = _track(
            client, plan_id=pid, intruder=point, guard_speed=1.0, dt=0.1, state=step["state"]
        )
        assert r.status_code == 200, r.text
        step = r.json()
        assert step["visible"] is True
        assert polygon.covers(shapely.LineString([step["guard"], point]))


def test_forged_and_stale_game_states_are_refused(client: httpx.Client, l_plan: dict) -> None:
    pid = l_plan["plan_id"]
    start = _track(client, plan_id=pid, intruder=[2.0, 9.0], guard_speed=1.0, dt=0.1).json()
    payload, signature = start["state"]["token"].split(".")
    decoded = json.loads(base64.urlsafe_b64decode(payload + "=" * (-len(payload) % 4)))
    decoded["state"]["path"] = [0]
    forged_payload = base64.urlsafe_b64encode(json.dumps(decoded).encode()).rstrip(b"=").decode()
    forged = {"v": 1, "token": f"{forged_payload}.{signature}"}
    stale_speed = {"guard_speed": 2.0, "dt": 0.1, "state": start["state"]}
    stale_dt = {"guard_speed": 1.0, "dt": 0.05, "state": start["state"]}
    as_paper = {"strategy": "paper", "dt": 0.1, "state": start["state"]}
    for extra in ({"state": forged, "guard_speed": 1.0, "dt": 0.1}, stale_speed, stale_dt):
        r = _track(client, plan_id=pid, intruder=[2.0, 8.9], **extra)
        assert r.status_code == 422, r.text
        assert r.json()["detail"]["code"] == "invalid_state"
    r = client.post("/track", json={"plan_id": pid, "intruder": [2.0, 8.9], **as_paper})
    assert r.status_code == 422, r.text


def test_intruder_outside_is_refused(client: httpx.Client, l_plan: dict) -> None:
    r = _track(client, plan_id=l_plan["plan_id"], intruder=[8.0, 8.0], guard_speed=1.0)
    assert r.status_code == 422
    assert r.json()["detail"]["code"] == "outside_polygon"


def test_plan_without_game_data_is_refused(client: httpx.Client) -> None:
    doc = _plan(client, SQUARE)
    r = _track(client, plan_id=doc["plan_id"], intruder=[1.0, 1.0])
    assert r.status_code == 422
    assert r.json()["detail"]["code"] == "no_game_data"


def test_start_without_safe_sample_is_409(client: httpx.Client) -> None:
    doc = _plan(client, SCENES["rooms_corridor"], game=GAME)
    # a guard this slow cannot follow an intruder from room to room
    r = _track(client, plan_id=doc["plan_id"], intruder=[0.5, 0.5], guard_speed=1e-3)
    assert r.status_code == 409, r.text
    assert r.json()["detail"]["code"] == "no_feasible_start"


def test_intruder_jump_is_refused(client: httpx.Client, l_plan: dict) -> None:
    pid = l_plan["plan_id"]
    start = _track(client, plan_id=pid, intruder=[2.0, 9.0], guard_speed=1.0, dt=0.1).json()
    # 1.0 in one step of dt = 0.1 at v_I = 1: ten times what the intruder can run
    r = _track(
        client, plan_id=pid, intruder=[2.0, 8.0], guard_speed=1.0, dt=0.1, state=start["state"]
    )
    assert r.status_code == 422, r.text
    assert r.json()["detail"]["code"] == "impossible_motion"
