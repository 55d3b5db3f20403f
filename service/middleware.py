"""Pure ASGI middleware that refuses request bodies over the configured limit (413).

uvicorn sets no body limit. A declared ``Content-Length`` over the limit is refused before
anything is read, and one within it is passed through untouched (the HTTP server frames
the body by it, so no more bytes can arrive); a body without one (chunked) is counted
while it streams and refused as soon as it passes the limit. The app's own response to a
cut-off body is discarded.
"""

from __future__ import annotations

import json
from collections.abc import Callable

from starlette.types import ASGIApp, Message, Receive, Scope, Send

__all__ = ["BodyLimitMiddleware"]


class _Exceeded(Exception):
    """Raised from ``receive`` once the body passes the limit."""


class BodyLimitMiddleware:
    """Answer 413 ``body_too_large`` for bodies over ``limit()`` bytes.

    Parameters
    ----------
    app
        The wrapped ASGI app.
    limit
        Returns the current limit in bytes (read per request, so settings can be
        resolved after the app is built).
    """

    def __init__(self, app: ASGIApp, limit: Callable[[], int]) -> None:
        self.app = app
        self.limit = limit

    @staticmethod
    async def _reject(send: Send, limit: int, received: int | None) -> None:
        detail = {
            "code": "body_too_large",
            "message": f"the request body exceeds the limit of {limit} bytes",
            "limit": limit,
        }
        if received is not None:
            detail["received"] = received
        body = json.dumps({"detail": detail}).encode()
        await send(
            {
                "type": "http.response.start",
                "status": 413,
                "headers": [
                    (b"content-type", b"application/json"),
                    (b"content-length", str(len(body)).encode()),
                    (b"connection", b"close"),
                ],
            }
        )
        await send({"type": "http.response.body", "body": body})

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        limit = self.limit()
        declared: int | None = None
        chunked = False
        for name, value in scope.get("headers", ()):
            if name == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    declared = -1
                if declared > limit:
                    await self._reject(send, limit, declared)
                    return
            elif name == b"transfer-encoding":
                chunked = True
        if declared is not None and declared >= 0 and not chunked:
            # The server frames the body by its Content-Length: no more than the declared
            # (and accepted) bytes can arrive, so nothing needs counting (the hot path).
            await self.app(scope, receive, send)
            return

        received = 0
        exceeded = False
        started = False

        async def limited_receive() -> Message:
            nonlocal received, exceeded
            if exceeded:
                raise _Exceeded
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > limit:
                    exceeded = True
                    raise _Exceeded
            return message

        async def guarded_send(message: Message) -> None:
            nonlocal started
            if exceeded:
                return  # the app answered a truncated body (e.g. FastAPI's 400): drop it
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, limited_receive, guarded_send)
        except _Exceeded:
            pass
        if exceeded and not started:
            await self._reject(send, limit, received)
