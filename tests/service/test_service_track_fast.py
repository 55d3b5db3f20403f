"""The issue-6 fast paths of POST /track give the same answers as the paths they shortcut.

``LeanTrack`` (service.routers.track, in front of the app: service.app.ProuteApp) answers
lean requests before FastAPI's middleware and routing: its bodies and headers equal the
framework's, what it does not take reaches the app untouched, and a request it cannot
answer (invalid body, unknown plan) is answered by the app from the already-read body.
(The compiled urgent rule is checked against its oracle in tests/test_tracking_vectorised.py,
the compiled fan of sight tests against GEOS in tests/geometry/test_fan.py.)
"""

from __future__ import annotations

import asyncio
import json
from pathlib import Path
from typing import Any

from svc_helpers import L_SHAPE, asgi_client

from service.routers.track import LeanTrack

_PLANS = Path(__file__).parents[1] / "data" / "tracking_losses.json"


def test_lean_middleware_headers_equal_the_framework_handler(frozen_state_clock: float) -> None:
    async def scenario() -> None:
        async with asgi_client() as c:
            created = await c.post("/plan", json={"polygon": L_SHAPE, "seed": 1})
            plan_id = created.json()["plan_id"]
            body = json.dumps({"plan_id": plan_id, "intruder": [1.0, 1.0]})
            for extra in ({}, {"plan_id": "p_unknown"}, {"intruder": [1.0]}, {"dt": -1}):
                content = json.dumps({**json.loads(body), **extra})
                answers = [
                    await c.post(
                        "/track",
                        content=content,
                        headers={"content-type": ct, "x-request-id": "same-id"},
                    )
                    for ct in ("application/json", "application/json; charset=utf-8")
                ]
                lean, framework = answers
                assert lean.status_code == framework.status_code
                assert lean.content == framework.content
                assert lean.headers.multi_items() == framework.headers.multi_items()

    asyncio.run(scenario())


def test_lean_middleware_passes_on_what_it_does_not_take() -> None:
    seen: list[str] = []

    async def downstream(scope: dict[str, Any], receive: Any, send: Any) -> None:
        seen.append(scope["path"])

    middleware = LeanTrack(None, downstream, lambda: 1000)

    async def receive() -> dict[str, Any]:
        raise AssertionError("the body must not be read for a request passed on")

    async def send(message: dict[str, Any]) -> None:
        raise AssertionError("nothing may be sent for a request passed on")

    ct = (b"content-type", b"application/json")
    json_type = [ct, (b"content-length", b"10")]
    scopes = [
        {"type": "http", "path": "/track/", "method": "POST", "headers": json_type},
        {"type": "http", "path": "/track", "method": "GET", "headers": json_type},
        {"type": "http", "path": "/track", "method": "POST", "headers": []},
        {"type": "http", "path": "/track", "method": "POST", "headers": [ct]},
        {"type": "http", "path": "/track", "method": "POST", "headers": [*json_type, ct]},
        {
            "type": "http",
            "path": "/track",
            "method": "POST",
            "headers": [ct, (b"content-length", b"1001")],  # over the limit: the app's 413
        },
        {
            "type": "http",
            "path": "/track",
            "method": "POST",
            "headers": [*json_type, (b"transfer-encoding", b"chunked")],
        },
        {"type": "http", "path": "/api/track", "method": "POST", "headers": json_type},
        {
            "type": "http",
            "path": "/api/track",
            "root_path": "/api",
            "method": "POST",
            "headers": json_type,
        },
        {"type": "lifespan"},
    ]
    for scope in scopes:
        scope.setdefault("path", "")
        asyncio.run(middleware(scope, receive, send))
    assert len(seen) == len(scopes)


def test_lean_middleware_does_not_take_a_mounted_track() -> None:
    """Under a root_path FastAPI routes /track itself (the route's own lean path)."""

    async def scenario() -> None:
        async with asgi_client("/api") as c:
            r = await c.post("/api/track", json={"plan_id": "p_unknown", "intruder": [1, 1]})
            assert r.status_code == 404
            assert r.json()["detail"]["code"] == "plan_not_found"

    asyncio.run(scenario())


def test_lean_path_answers_valid_steps_itself_and_replays_the_rest() -> None:
    """A valid step never reaches the app's stack; a failing one reaches it once, whole."""

    async def scenario() -> None:
        async with asgi_client() as c:
            app = c._transport.app  # type: ignore[attr-defined]
            created = await c.post("/plan", json={"polygon": L_SHAPE, "seed": 1})
            plan_id = created.json()["plan_id"]
            replayed: list[bytes] = []
            stack = app.lean.downstream

            async def spy(scope: dict[str, Any], receive: Any, send: Any) -> None:
                if scope["type"] == "http":
                    replayed.append((await receive())["body"])

                    async def again() -> dict[str, Any]:
                        return {"type": "http.request", "body": replayed[-1]}

                    await stack(scope, again, send)
                    return
                await stack(scope, receive, send)

            app.lean.downstream = spy
            start = await c.post("/track", json={"plan_id": plan_id, "intruder": [1.0, 1.0]})
            assert start.status_code == 200 and replayed == []
            assert start.headers["x-request-id"]
            body = {"plan_id": plan_id, "intruder": [1.0, 1.01], "state": start.json()["state"]}
            step = await c.post("/track", json=body)
            assert step.status_code == 200 and replayed == []
            tampered = {**body, "state": {**body["state"], "token": "x.y"}}
            refused = await c.post("/track", json=tampered)
            assert refused.status_code == 422
            assert refused.json()["detail"]["code"] == "invalid_state"
            assert [json.loads(b) for b in replayed] == [tampered]

    asyncio.run(scenario())


def test_unexpected_error_is_a_500_naming_the_request_id(monkeypatch) -> None:
    """A bug in a step: 500 ``internal_error`` whose body and header carry one request id.

    (Starlette answers it outside every user middleware; the id comes from the scope.)
    """
    import httpx

    import service.routers.track as track_module
    from service.app import create_app
    from service.settings import Settings

    async def broken(*args: Any, **kwargs: Any) -> Any:
        raise RuntimeError("a bug")

    async def scenario() -> None:
        app = create_app(Settings(store_url="memory://", workers=1))
        async with app.router.lifespan_context(app):
            transport = httpx.ASGITransport(app=app, raise_app_exceptions=False)
            async with httpx.AsyncClient(transport=transport, base_url="http://t") as c:
                created = await c.post("/plan", json={"polygon": L_SHAPE, "seed": 1})
                monkeypatch.setattr(track_module, "_track", broken)
                body = {"plan_id": created.json()["plan_id"], "intruder": [1.0, 1.0]}
                for ct, given in (("application/json", None), ("application/json; x=1", "abc")):
                    headers = {"content-type": ct} | ({"x-request-id": given} if given else {})
                    r = await c.post("/track", content=json.dumps(body), headers=headers)
                    assert r.status_code == 500
                    detail = r.json()["detail"]
                    assert detail["code"] == "internal_error"
                    assert (
                        detail["request_id"] and detail["request_id"] == r.headers["x-request-id"]
                    )
                    if given:
                        assert detail["request_id"] == given

    asyncio.run(scenario())


def test_a_client_gone_before_its_body_is_not_answered() -> None:
    """http.disconnect while the lean path reads the body: nothing sent, nothing raised."""
    downstream_calls: list[Any] = []

    async def downstream(scope: dict[str, Any], receive: Any, send: Any) -> None:
        downstream_calls.append(scope)

    lean = LeanTrack(None, downstream, lambda: 1000)
    scope = {
        "type": "http",
        "path": "/track",
        "method": "POST",
        "headers": [(b"content-type", b"application/json"), (b"content-length", b"10")],
    }

    async def receive() -> dict[str, Any]:
        return {"type": "http.disconnect"}

    async def send(message: dict[str, Any]) -> None:
        raise AssertionError("nothing may be sent to a client that left")

    asyncio.run(lean(scope, receive, send))
    assert downstream_calls == []
