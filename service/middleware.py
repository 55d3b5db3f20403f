"""Pure ASGI middleware that refuses request bodies over the configured limit (413).

uvicorn sets no body limit. A declared ``Content-Length`` over the limit is refused before
anything is read, and one within it is passed through untouched (the HTTP server frames
the body by it, so no more bytes can arrive); a body without one (chunked) is counted
while it streams and refused as soon as it passes the limit. The app's own response to a
cut-off body is discarded.

A body that stalls (slowloris, a dead uplink) is cut after ``timeout()`` seconds from
the first read with 408 ``body_timeout`` and the connection closed (issue 17): uvicorn
only times out idle keep-alive connections, not a request whose body never completes.
"""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import Callable

from starlette.types import ASGIApp, Message, Receive, Scope, Send

__all__ = ["BodyLimitMiddleware"]


class _Exceeded(Exception):
    """Raised from ``receive`` once the body passes the limit."""


class _Stalled(Exception):
    """Raised from ``receive`` when the body did not arrive in time."""


class BodyLimitMiddleware:
    """Answer 413 ``body_too_large`` for bodies over ``limit()`` bytes.

    Parameters
    ----------
    app
        The wrapped ASGI app.
    limit
        Returns the current limit in bytes (read per request, so settings can be
        resolved after the app is built).
    timeout
        Returns the seconds a body may take to arrive (None: no limit).
    """

    def __init__(
        self,
        app: ASGIApp,
        limit: Callable[[], int],
        timeout: Callable[[], float | None] = lambda: None,
    ) -> None:
        self.app = app
        self.limit = limit
        self.timeout = timeout

    @staticmethod
    async def _reject(
        send: Send, limit: int, received: int | None, *, timeout_s: float | None = None
    ) -> None:
        detail: dict[str, object]
        if timeout_s is not None:
            detail = {
                "code": "body_timeout",
                "message": f"the request body did not arrive within {timeout_s:g} s",
                "timeout_s": timeout_s,
            }
        else:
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
                "status": 413 if timeout_s is None else 408,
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
        timeout = self.timeout()
        if declared is not None and declared >= 0 and not chunked and timeout is None:
            # The server frames the body by its Content-Length: no more than the declared
            # (and accepted) bytes can arrive, so nothing needs counting (the hot path).
            await self.app(scope, receive, send)
            return

        received = 0
        exceeded = False
        stalled = False
        started = False
        deadline: float | None = None
        complete = False

        async def limited_receive() -> Message:
            nonlocal received, exceeded, stalled, deadline, complete
            if exceeded or stalled:
                raise _Exceeded
            if timeout is None or complete:
                message = await receive()  # (after the body: waiting for a disconnect)
            else:
                if deadline is None:
                    deadline = time.monotonic() + timeout
                try:
                    message = await asyncio.wait_for(receive(), deadline - time.monotonic())
                except TimeoutError:
                    stalled = True
                    raise _Stalled from None
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > limit:
                    exceeded = True
                    raise _Exceeded
                complete = not message.get("more_body", False)
            return message

        async def guarded_send(message: Message) -> None:
            nonlocal started
            if exceeded or stalled:
                return  # the app answered a truncated body (e.g. FastAPI's 400): drop it
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, limited_receive, guarded_send)
        except (_Exceeded, _Stalled):
            pass
        if exceeded and not started:
            await self._reject(send, limit, received)
        elif stalled and not started:
            await self._reject(send, limit, received, timeout_s=timeout)
