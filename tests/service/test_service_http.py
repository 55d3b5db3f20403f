"""The service over real HTTP (uvicorn subprocess): plans, GET back, SVG, tracking, restart."""

from __future__ import annotations

import importlib.util
import xml.etree.ElementTree as ET

import httpx
import pytest
import shapely
from svc_helpers import L_SHAPE, SQUARE, LiveServer, shared_polygon


def _plan(client: httpx.Client, polygon: object, **extra: object) -> httpx.Response:
    response = client.post("/plan", json={"polygon": polygon, "seed": 7, **extra})
    assert response.status_code == 201, response.text
    return response


@pytest.mark.parametrize("polygon", [SQUARE, L_SHAPE], ids=["square", "l_shape"])
def test_plan_and_get_back_identical(client: httpx.Client, polygon: list[list[float]]) -> None:
    created = _plan(client, polygon)
    doc = created.json()
    assert created.headers["location"] == f"/plans/{doc['plan_id']}"
    assert created.headers["content-type"] == "application/json"
    assert doc["plan_id"].startswith("p_")
    for key in ("polygon", "reflex_vertices", "essential_cuts", "route", "speeds", "stages"):
        assert key in doc
    assert doc["seed"] == 7
    fetched = client.get(created.headers["location"])
    assert fetched.status_code == 200
    assert fetched.content == created.content


def test_square_is_convex_plan(client: httpx.Client) -> None:
    doc = _plan(client, SQUARE).json()
    assert doc["essential_cuts"] == []
    assert doc["speeds"]["v_prime"] == 0.0


def test_l_shape_covers_both_cuts(client: httpx.Client) -> None:
    doc = _plan(client, L_SHAPE).json()
    assert doc["reflex_vertices"] == [3]
    assert len(doc["essential_cuts"]) == 2
    assert all(cut["vertex"] is not None for cut in doc["essential_cuts"])


def test_geojson_polygon_input(client: httpx.Client) -> None:
    ring = [*L_SHAPE, L_SHAPE[0]]
    doc = _plan(client, {"type": "Polygon", "coordinates": [ring]}).json()
    assert len(doc["polygon"]) == len(L_SHAPE)


def test_shared_polygon(client: httpx.Client) -> None:
    vertices = shared_polygon("agplib_simplerand/randsimple-40-1.json")
    if vertices is None:
        pytest.skip("../shared/polygons is absent")
    created = _plan(client, vertices, refine={"enabled": False})
    assert client.get(created.headers["location"]).content == created.content


def test_svg_is_valid_xml(client: httpx.Client) -> None:
    pytest.importorskip("proute.render")
    doc = _plan(client, L_SHAPE).json()
    response = client.get(f"/plans/{doc['plan_id']}/svg")
    assert response.status_code == 200, response.text
    assert response.headers["content-type"].startswith("image/svg+xml")
    root = ET.fromstring(response.content)
    assert root.tag.endswith("svg")


def _intruder_path(n: int) -> list[list[float]]:
    """A walk inside the L-shape: down the left arm, then along the bottom arm."""
    down = [[2.0, 9.0 - 7.0 * k / (n // 2)] for k in range(n // 2)]
    right = [[2.0 + 7.0 * k / (n - n // 2), 2.0] for k in range(n - n // 2)]
    return down + right


def test_track_100_steps_carrying_state(client: httpx.Client) -> None:
    pytest.importorskip("proute.tracking")
    polygon = shapely.Polygon(L_SHAPE)
    doc = _plan(client, L_SHAPE, intruder_start=[2.0, 9.0]).json()
    path = _intruder_path(101)
    step = client.post("/track", json={"plan_id": doc["plan_id"], "intruder": path[0]})
    assert step.status_code == 200, step.text
    body = step.json()
    assert body["guard"] == doc["guard_start"]
    for point in path[1:]:
        step = client.post(
            "/track",
            json={"plan_id": doc["plan_id"], "intruder": point, "dt": 0.2, "state": body["state"]},
        )
        assert step.status_code == 200, step.text
        body = step.json()
        los = polygon.buffer(1e-9).covers(shapely.LineString([body["guard"], point]))
        assert body["visible"] == los, (body, point)


def test_state_of_another_plan_is_refused(client: httpx.Client) -> None:
    pytest.importorskip("proute.tracking")
    first = _plan(client, L_SHAPE).json()["plan_id"]
    second = _plan(client, SQUARE).json()["plan_id"]
    start = client.post("/track", json={"plan_id": first, "intruder": [1.0, 1.0]}).json()
    step = client.post(
        "/track", json={"plan_id": second, "intruder": [1.0, 1.0], "state": start["state"]}
    )
    assert step.status_code == 422
    assert step.json()["detail"]["code"] == "invalid_state"


def test_openapi_and_docs(client: httpx.Client) -> None:
    spec = client.get("/openapi.json").json()
    assert {"/plan", "/plans/{plan_id}", "/plans/{plan_id}/svg", "/track"} <= set(spec["paths"])
    assert client.get("/docs").status_code == 200
    assert client.get("/readyz").json()["status"] == "ready"


def test_request_id_is_echoed(client: httpx.Client) -> None:
    response = client.get("/healthz", headers={"X-Request-ID": "abc-123"})
    assert response.headers["x-request-id"] == "abc-123"


@pytest.mark.slow
def test_restart_after_kill_9_keeps_plans(tmp_path: object) -> None:
    server = LiveServer(tmp_path / "durable.db")  # type: ignore[operator]
    server.start()
    tracking = importlib.util.find_spec("proute.tracking") is not None
    try:
        with server.client() as c:
            created = _plan(c, L_SHAPE)
            plan_id = created.json()["plan_id"]
            state = None
            if tracking:
                state = c.post("/track", json={"plan_id": plan_id, "intruder": [1.0, 1.0]})
                state = state.json()["state"]
        server.kill()  # SIGKILL to the whole process group: no clean shutdown
        server.start()
        with server.client() as c:
            fetched = c.get(f"/plans/{plan_id}")
            assert fetched.status_code == 200
            assert fetched.content == created.content
            if state is not None:  # the signing key is in the store: old states still verify
                step = c.post(
                    "/track",
                    json={"plan_id": plan_id, "intruder": [1.0, 1.0], "state": state, "dt": 0.1},
                )
                assert step.status_code == 200, step.text
    finally:
        server.kill()
