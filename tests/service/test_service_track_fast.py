"""The issue-6 fast paths of POST /track give the same answers as the paths they shortcut.

``LeanTrackMiddleware`` (service.routers.track) answers lean requests before FastAPI's
routing: its headers equal the framework handler's, and what it does not take reaches
FastAPI untouched. (The inlined loop form of the urgent rule is checked against its
oracle in tests/test_tracking_vectorised.py.)
"""

from __future__ import annotations

import asyncio
import json
from pathlib import Path
from typing import Any

from svc_helpers import L_SHAPE, asgi_client

from service.routers.track import LeanTrackMiddleware

_PLANS = Path(__file__).parents[1] / "data" / "tracking_losses.json"


def test_lean_middleware_headers_equal_the_framework_handler() -> None:
    async def scenario() -> None:
        async with asgi_client() as c:
            created = await c.post("/plan", json={"polygon": L_SHAPE, "seed": 1})
            plan_id = created.json()["plan_id"]
            body = json.dumps({"plan_id": plan_id, "intruder": [1.0, 1.0]})
            for extra in ({}, {"plan_id": "p_unknown"}):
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

    middleware = LeanTrackMiddleware(downstream)

    async def receive() -> dict[str, Any]:
        raise AssertionError("the body must not be read for a request passed on")

    async def send(message: dict[str, Any]) -> None:
        raise AssertionError("nothing may be sent for a request passed on")

    json_type = [(b"content-type", b"application/json")]
    scopes = [
        {"type": "http", "path": "/track/", "method": "POST", "headers": json_type},
        {"type": "http", "path": "/track", "method": "GET", "headers": json_type},
        {"type": "http", "path": "/track", "method": "POST", "headers": []},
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
