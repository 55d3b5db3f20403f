"""The access log line carries the error ``code`` and the ``plan_id`` (issue 17)."""

from __future__ import annotations

import asyncio
import json
import logging
from typing import Any

import httpx
import pytest

from service.logs import RequestIdMiddleware


async def _app(scope: Any, receive: Any, send: Any) -> None:
    """201 with a Location for POST /plan, a JSON error otherwise."""
    if scope["path"] == "/plan":
        headers = [(b"content-type", b"application/json"), (b"location", b"/plans/p_new")]
        await send({"type": "http.response.start", "status": 201, "headers": headers})
        await send({"type": "http.response.body", "body": b"{}"})
        return
    body = json.dumps({"detail": {"code": "plan_not_found", "message": "no", "plan_id": "p_x"}})
    headers = [(b"content-type", b"application/json")]
    status = 404 if scope["path"].startswith("/plans/") else 422
    await send({"type": "http.response.start", "status": status, "headers": headers})
    await send({"type": "http.response.body", "body": body.encode()})


def _lines(caplog: pytest.LogCaptureFixture, path: str, method: str = "GET") -> dict[str, Any]:
    async def go() -> None:
        transport = httpx.ASGITransport(app=RequestIdMiddleware(_app))
        async with httpx.AsyncClient(transport=transport, base_url="http://t") as client:
            await client.request(method, path)

    caplog.clear()
    with caplog.at_level(logging.INFO, logger="proute.access"):
        asyncio.run(go())
    (record,) = [r for r in caplog.records if r.name == "proute.access"]
    return vars(record)


def test_created_plan_is_logged_with_its_id(caplog: pytest.LogCaptureFixture) -> None:
    line = _lines(caplog, "/plan", "POST")
    assert line["status"] == 201 and line["plan_id"] == "p_new" and "code" not in line


def test_error_code_and_plan_from_the_path(caplog: pytest.LogCaptureFixture) -> None:
    line = _lines(caplog, "/plans/p_abc/svg")
    assert line["status"] == 404 and line["code"] == "plan_not_found"
    assert line["plan_id"] == "p_abc"


def test_error_plan_from_the_detail(caplog: pytest.LogCaptureFixture) -> None:
    line = _lines(caplog, "/track", "POST")
    assert line["code"] == "plan_not_found" and line["plan_id"] == "p_x"
