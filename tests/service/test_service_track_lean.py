"""The lean /track path (service.routers.track) answers exactly as FastAPI's own handler.

A body sent with ``Content-Type: application/json`` takes the lean path (raw-bytes
validation, pre-serialised response); the same body with ``application/json;
charset=utf-8`` goes through FastAPI's handler of the same route. Both must give the same
status and the same bytes, for valid steps and for every kind of bad input.
"""

from __future__ import annotations

import asyncio
import json
from typing import Any

import pytest
from pydantic_core import to_json
from svc_helpers import L_SHAPE, asgi_client

import service.routers.track as track_module
from service.app import create_app
from service.settings import Settings

LEAN = {"content-type": "application/json"}
FRAMEWORK = {"content-type": "application/json; charset=utf-8"}


def _bodies(plan_id: str, state: dict[str, Any], other_plan: str) -> list[tuple[str, bytes]]:
    good = {"plan_id": plan_id, "intruder": [1.0, 1.0], "dt": 0.05, "state": state}

    def dump(value: Any) -> bytes:
        return json.dumps(value).encode()

    payload, mac = state["token"].split(".")
    return [
        ("start", dump({"plan_id": plan_id, "intruder": [1.0, 1.0]})),
        ("step", dump(good)),
        ("step_int_coordinates", dump({**good, "intruder": [1, 1]})),
        ("step_guard_speed", dump({**good, "guard_speed": 0.5})),
        ("step_strategy_paper", dump({**good, "strategy": "paper"})),
        ("duplicate_key_last_wins", b'{"plan_id": "x", ' + dump(good)[1:]),
        ("empty", b""),
        ("not_json", b"{nope"),
        ("array", b"[1, 2]"),
        ("nan", dump({**good, "intruder": [float("nan"), 1.0]})),
        ("infinity_dt", dump({**good, "dt": float("inf")})),
        ("string_number", dump({**good, "dt": "0.05"})),
        ("bool_number", dump({**good, "dt": True})),
        ("extra_field", dump({**good, "extra": 1})),
        ("missing_plan", dump({"intruder": [1.0, 1.0]})),
        ("three_coordinates", dump({**good, "intruder": [1.0, 1.0, 1.0]})),
        ("negative_dt", dump({**good, "dt": -1.0})),
        ("bad_strategy", dump({**good, "strategy": "nope"})),
        ("unknown_plan", dump({**good, "plan_id": "p_unknown"})),
        ("outside", dump({**good, "state": None, "intruder": [50.0, 50.0]})),
        ("tampered_state", dump({**good, "state": {"v": 1, "token": payload + "." + mac[::-1]}})),
        ("non_ascii_token", dump({**good, "state": {"v": 1, "token": "é." + mac}})),
        ("wrong_version", dump({**good, "state": {"v": 2, "token": state["token"]}})),
        ("foreign_plan_state", dump({**good, "plan_id": other_plan})),
        ("too_far", dump({**good, "intruder": [9.0, 1.0]})),
        ("game_without_game_data", dump({**good, "strategy": "game"})),
    ]


def test_lean_path_answers_like_fastapi_handler(
    monkeypatch: pytest.MonkeyPatch, frozen_state_clock: float
) -> None:
    lean_answers = []

    def counting_to_json(value: Any, **kwargs: Any) -> bytes:
        lean_answers.append(1)
        return to_json(value, **kwargs)

    monkeypatch.setattr(track_module, "to_json", counting_to_json)

    async def scenario() -> None:
        async with asgi_client() as c:
            plans = []
            for seed in (1, 2):
                created = await c.post("/plan", json={"polygon": L_SHAPE, "seed": seed})
                assert created.status_code == 201, created.text
                plans.append(created.json()["plan_id"])
            start = await c.post("/track", json={"plan_id": plans[0], "intruder": [1.0, 1.0]})
            assert start.status_code == 200, start.text
            state = start.json()["state"]
            statuses = {}
            for name, body in _bodies(plans[0], state, plans[1]):
                before = len(lean_answers)
                lean = await c.post("/track", content=body, headers=LEAN)
                took_lean_path = len(lean_answers) > before
                framework = await c.post("/track", content=body, headers=FRAMEWORK)
                assert len(lean_answers) == before + took_lean_path  # not the framework's
                assert took_lean_path == (lean.status_code == 200), name
                assert lean.status_code == framework.status_code, (name, lean.text)
                assert lean.content == framework.content, name
                assert lean.headers["content-type"] == framework.headers["content-type"]
                assert lean.status_code < 500, (name, lean.text)
                statuses[name] = lean.status_code
            assert statuses["step"] == statuses["start"] == 200
            assert statuses["duplicate_key_last_wins"] == 200
            assert statuses["not_json"] == statuses["nan"] == statuses["extra_field"] == 422
            assert statuses["unknown_plan"] == 404
            # a step carries its state: the next step through the lean path works too
            step = json.loads(_bodies(plans[0], state, plans[1])[1][1])
            for _ in range(5):
                r = await c.post("/track", content=json.dumps(step), headers=LEAN)
                assert r.status_code == 200, r.text
                step["state"] = r.json()["state"]

    asyncio.run(scenario())


def test_non_ascii_state_token_is_a_422_not_a_500() -> None:
    async def scenario() -> None:
        async with asgi_client() as c:
            created = await c.post("/plan", json={"polygon": L_SHAPE, "seed": 1})
            plan_id = created.json()["plan_id"]
            for token in ("é.abc", "abc.é"):
                r = await c.post(
                    "/track",
                    json={
                        "plan_id": plan_id,
                        "intruder": [1.0, 1.0],
                        "state": {"v": 1, "token": token},
                    },
                )
                assert r.status_code == 422, r.text
                assert r.json()["detail"]["code"] == "invalid_state"

    asyncio.run(scenario())


def test_openapi_still_documents_track() -> None:
    spec = create_app(Settings(store_url="memory://", workers=1)).openapi()
    operation = spec["paths"]["/track"]["post"]
    body = operation["requestBody"]["content"]["application/json"]["schema"]
    assert body == {"$ref": "#/components/schemas/TrackRequest"}
    ok = operation["responses"]["200"]["content"]["application/json"]["schema"]
    assert ok == {"$ref": "#/components/schemas/TrackResponse"}
    assert {"404", "409", "413", "422"} <= set(operation["responses"])
    assert set(spec["components"]["schemas"]["TrackRequest"]["properties"]) == {
        "plan_id",
        "intruder",
        "dt",
        "state",
        "guard_speed",
        "strategy",
    }
