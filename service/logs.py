"""Structured JSON logs with a request id.

Every line is one JSON object (``ts``, ``level``, ``logger``, ``msg``, ``request_id`` and
any ``extra`` fields). The request id comes from the client's ``X-Request-ID`` header when
it is a short token, else a fresh one; it is echoed in the response header and kept in a
context variable for everything logged while the request is served.
"""

from __future__ import annotations

import contextvars
import json
import logging
import re
import time
import uuid
from typing import Any

from starlette.types import ASGIApp, Message, Receive, Scope, Send

__all__ = [
    "REQUEST_ID_KEY",
    "JsonFormatter",
    "RequestIdMiddleware",
    "configure_logging",
    "current_request_id",
    "log_access",
    "request_id",
    "reset_request_id",
    "set_request_id",
    "uvicorn_log_config",
]

_request_id: contextvars.ContextVar[str | None] = contextvars.ContextVar(
    "proute_request_id", default=None
)
_VALID_ID = re.compile(r"^[A-Za-z0-9._-]{1,64}$")
_STANDARD_ATTRS = set(vars(logging.makeLogRecord({}))) | {"message", "asctime", "color_message"}

access_logger = logging.getLogger("proute.access")
#: Where :class:`RequestIdMiddleware` also leaves the id: in the ASGI scope, for the 500
#: handler, which Starlette runs outside every user middleware.
REQUEST_ID_KEY = "proute.request_id"


def current_request_id() -> str | None:
    """The id of the request being served (None outside a request)."""
    return _request_id.get()


class JsonFormatter(logging.Formatter):
    """One JSON object per record; exceptions as a ``exc`` text field (server side only)."""

    def format(self, record: logging.LogRecord) -> str:
        out: dict[str, Any] = {
            "ts": round(record.created, 6),
            "level": record.levelname,
            "logger": record.name,
            "msg": record.getMessage(),
        }
        rid = _request_id.get()
        if rid is not None:
            out["request_id"] = rid
        for key, value in vars(record).items():
            if key not in _STANDARD_ATTRS and not key.startswith("_") and key not in out:
                out[key] = value
        if record.exc_info:
            out["exc"] = self.formatException(record.exc_info)
        return json.dumps(out, default=str)


def uvicorn_log_config(level: str) -> dict[str, Any]:
    """A ``logging.config.dictConfig`` dict: JSON lines on stderr for proute and uvicorn."""
    handler = {"class": "logging.StreamHandler", "formatter": "json", "stream": "ext://sys.stderr"}
    return {
        "version": 1,
        "disable_existing_loggers": False,
        "formatters": {"json": {"()": "service.logs.JsonFormatter"}},
        "handlers": {"stderr": handler},
        "loggers": {
            "proute": {"handlers": ["stderr"], "level": level, "propagate": False},
            "uvicorn": {"handlers": ["stderr"], "level": level, "propagate": False},
            "uvicorn.error": {"level": level},
            "uvicorn.access": {"handlers": [], "level": "WARNING", "propagate": False},
        },
    }


def configure_logging(level: str) -> None:
    """Apply :func:`uvicorn_log_config` (idempotent)."""
    import logging.config

    logging.config.dictConfig(uvicorn_log_config(level))


def request_id(scope: Scope) -> str:
    """The request's id: the client's ``X-Request-ID`` when it is a short token, else new.

    An id already in the scope (:data:`REQUEST_ID_KEY`: a request the lean /track path
    handed on) is kept, so one request has one id.
    """
    known = scope.get(REQUEST_ID_KEY)
    if known is not None:
        return str(known)
    for name, value in scope.get("headers", ()):
        if name == b"x-request-id":
            given = value.decode("latin-1")
            if _VALID_ID.match(given):
                return given
            break
    return uuid.uuid4().hex


def log_access(
    scope: Scope,
    status: int,
    start: float,
    *,
    code: str | None = None,
    plan_id: str | None = None,
) -> None:
    """The access log line of a request that started at ``perf_counter() == start``.

    ``code`` is the error body's ``detail.code`` and ``plan_id`` the plan concerned (from
    the path, the 201's ``Location`` or the error detail), each logged when known.
    """
    if access_logger.isEnabledFor(logging.INFO):
        extra: dict[str, Any] = {
            "method": scope.get("method"),
            "path": scope.get("path"),
            "status": status,
            "duration_ms": round(1000 * (time.perf_counter() - start), 3),
        }
        if code is not None:
            extra["code"] = code
        if plan_id is not None:
            extra["plan_id"] = plan_id
        access_logger.info("request", extra=extra)


_PLAN_PATH = re.compile(r"^/plans/([A-Za-z0-9_-]{1,64})")


def _error_fields(body: bytes) -> tuple[str | None, str | None]:
    """``(detail.code, detail.plan_id)`` of a JSON error body, Nones when absent."""
    try:
        detail = json.loads(body).get("detail")
    except (ValueError, AttributeError):
        return None, None
    if not isinstance(detail, dict):
        return None, None
    code, plan_id = detail.get("code"), detail.get("plan_id")
    return (
        code if isinstance(code, str) else None,
        plan_id if isinstance(plan_id, str) else None,
    )


def set_request_id(rid: str) -> contextvars.Token[str | None]:
    """Make ``rid`` the id of everything logged until :func:`reset_request_id`."""
    return _request_id.set(rid)


def reset_request_id(token: contextvars.Token[str | None]) -> None:
    """Undo :func:`set_request_id`."""
    _request_id.reset(token)


class RequestIdMiddleware:
    """Pure ASGI middleware: request id, ``X-Request-ID`` response header, access log line.

    The lean /track path (:class:`service.routers.track.LeanTrack`) does the same three
    things with the same functions for the requests it answers in front of the app.
    """

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        rid = request_id(scope)
        scope[REQUEST_ID_KEY] = rid
        token = _request_id.set(rid)
        start = time.perf_counter()
        status = 0
        code: str | None = None
        match = _PLAN_PATH.match(scope.get("path", ""))
        plan_id: str | None = match[1] if match else None
        first_body = True

        async def send_with_id(message: Message) -> None:
            nonlocal status, code, plan_id, first_body
            if message["type"] == "http.response.start":
                status = message["status"]
                headers = list(message.get("headers", ()))
                for name, value in headers:
                    if name == b"location" and value.startswith(b"/plans/"):
                        plan_id = value[len(b"/plans/") :].decode("latin-1")
                headers.append((b"x-request-id", rid.encode("latin-1")))
                message = {**message, "headers": headers}
            elif message["type"] == "http.response.body" and first_body:
                first_body = False
                if status >= 400 and len(message.get("body", b"")) <= 65536:
                    code, error_plan = _error_fields(message.get("body", b""))
                    plan_id = plan_id or error_plan
            await send(message)

        try:
            await self.app(scope, receive, send_with_id)
        finally:
            log_access(scope, status, start, code=code, plan_id=plan_id)
            _request_id.reset(token)
