"""HTTP errors: one mapping from :class:`~proute.errors.ProuteError` codes to statuses.

Every error body has FastAPI's shape with a machine-readable code (API.md)::

    {"detail": {"code": "self_intersection", "message": "...", ...details}}

Service-level errors are :class:`ServiceError` subclasses of ``ProuteError`` carrying
their HTTP status, so routes only raise and the single handler here answers. Client
input never produces a 500: request-validation errors are 422 ``invalid_request`` (or
``invalid_json``) naming the field, and only genuine server faults (a crashed worker, a
bug) answer 5xx, without a stack trace (it goes to the log with the request id).
"""

from __future__ import annotations

import logging
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from proute.errors import (
    InvalidOption,
    InvalidPolygon,
    InvalidState,
    OutsidePolygon,
    PlannerExhausted,
    ProuteError,
)
from service.logs import REQUEST_ID_KEY, current_request_id

__all__ = [
    "BodyTooLarge",
    "PlanNotFound",
    "QueueFull",
    "RetryLater",
    "ServiceError",
    "ShuttingDown",
    "TooManyVertices",
    "WorkerFailed",
    "error_body",
    "install_error_handlers",
    "status_for",
]

logger = logging.getLogger("proute.service")


class ServiceError(ProuteError):
    """A ProuteError raised by the service layer, with its HTTP status."""

    status_code = 500
    headers: dict[str, str] | None = None


class PlanNotFound(ServiceError):
    """No plan with this id in the store."""

    default_code = "plan_not_found"
    status_code = 404


class TooManyVertices(ServiceError):
    """The polygon has more vertices than ``PROUTE_MAX_VERTICES``."""

    default_code = "too_many_vertices"
    status_code = 413


class BodyTooLarge(ServiceError):
    """The request body exceeds ``PROUTE_MAX_BODY_BYTES``."""

    default_code = "body_too_large"
    status_code = 413


class RetryLater(ServiceError):
    """A 503 with ``Retry-After``: the request was fine, the server cannot take it now."""

    status_code = 503

    def __init__(self, message: str, *, retry_after_s: int, **details: Any) -> None:
        super().__init__(message, retry_after_s=retry_after_s, **details)
        self.headers = {"Retry-After": str(retry_after_s)}


class QueueFull(RetryLater):
    """Every worker is busy and the planning queue is full."""

    default_code = "queue_full"


class ShuttingDown(RetryLater):
    """The server is stopping (SIGTERM): retry on another replica or after the restart."""

    default_code = "shutting_down"


class WorkerFailed(ServiceError):
    """The planning process died (crash, out of memory) or hung while serving this request."""

    default_code = "worker_failed"
    status_code = 500


#: Library codes whose status is not the 422 of their class.
_STATUS_BY_CODE: dict[str, int] = {
    "no_feasible_start": 409,
    "holes_need_game_strategy": 409,
}

#: Library error classes: all client input, hence 4xx.
_STATUS_BY_CLASS: tuple[tuple[type[ProuteError], int], ...] = (
    (InvalidPolygon, 422),
    (InvalidOption, 422),
    (OutsidePolygon, 422),
    (InvalidState, 422),
    (PlannerExhausted, 422),
)


def status_for(error: ProuteError) -> int:
    """The HTTP status of a ProuteError (422 for any library error not listed)."""
    if isinstance(error, ServiceError):
        return error.status_code
    if error.code in _STATUS_BY_CODE:
        return _STATUS_BY_CODE[error.code]
    for cls, status in _STATUS_BY_CLASS:
        if isinstance(error, cls):
            return status
    return 422


def _jsonable(value: Any) -> Any:
    """Details made strictly JSON-safe (no NaN or infinity, no arbitrary objects)."""
    if isinstance(value, bool) or value is None or isinstance(value, (int, str)):
        return value
    if isinstance(value, float):
        return value if value == value and abs(value) != float("inf") else None
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if hasattr(value, "tolist"):  # numpy scalars and arrays
        return _jsonable(value.tolist())
    return str(value)


def error_body(code: str, message: str, **details: Any) -> dict[str, Any]:
    """``{"detail": {"code", "message", **details}}`` made JSON-safe."""
    return {"detail": _jsonable({"code": code, "message": message, **details})}


def _proute_error_response(error: ProuteError) -> JSONResponse:
    status = status_for(error)
    body = {"detail": _jsonable(error.to_dict())}
    if status >= 500:
        body["detail"]["request_id"] = current_request_id()
    headers = getattr(error, "headers", None)
    return JSONResponse(body, status_code=status, headers=headers)


def _field_name(loc: tuple[Any, ...]) -> str:
    parts = [str(p) for p in loc if p != "body"]
    # drop pydantic's union-branch tags ("list[...]", "GeoJSONPolygon") from the path
    parts = [p for p in parts if not (p.startswith(("list[", "tuple[")) or p[:1].isupper())]
    return ".".join(parts) or "body"


def _validation_response(exc: RequestValidationError) -> JSONResponse:
    errors = list(exc.errors())
    if any(e.get("type") == "json_invalid" for e in errors):
        first = next(e for e in errors if e.get("type") == "json_invalid")
        ctx = first.get("ctx") or {}
        return JSONResponse(
            error_body(
                "invalid_json",
                f"the body is not valid JSON: {ctx.get('error', 'decode error')}",
                field="body",
            ),
            status_code=422,
        )
    slim = [
        {
            "field": _field_name(tuple(e.get("loc", ()))),
            "message": e.get("msg"),
            "type": e.get("type"),
        }
        for e in errors[:20]
    ]
    first = slim[0] if slim else {"field": "body", "message": "invalid request"}
    return JSONResponse(
        error_body(
            "invalid_request",
            f"{first['field']}: {first['message']}",
            field=first["field"],
            errors=slim,
        ),
        status_code=422,
    )


def install_error_handlers(app: FastAPI) -> None:
    """Register the handlers (ProuteError, validation, HTTP, anything else)."""

    @app.exception_handler(ProuteError)
    async def _proute(_: Request, exc: ProuteError) -> JSONResponse:
        return _proute_error_response(exc)

    @app.exception_handler(RequestValidationError)
    async def _invalid(_: Request, exc: RequestValidationError) -> JSONResponse:
        return _validation_response(exc)

    @app.exception_handler(StarletteHTTPException)
    async def _http(_: Request, exc: StarletteHTTPException) -> JSONResponse:
        codes = {404: "not_found", 405: "method_not_allowed", 400: "bad_request"}
        code = codes.get(exc.status_code, f"http_{exc.status_code}")
        message = exc.detail if isinstance(exc.detail, str) else code
        return JSONResponse(
            error_body(code, message), status_code=exc.status_code, headers=exc.headers
        )

    @app.exception_handler(Exception)
    async def _bug(request: Request, exc: Exception) -> JSONResponse:
        # Starlette runs this handler outermost, after the request-id middleware has
        # left: the id comes from the scope it wrote it into
        rid = current_request_id() or request.scope.get(REQUEST_ID_KEY)
        logger.error(
            "unhandled error on %s %s",
            request.method,
            request.url.path,
            exc_info=(type(exc), exc, exc.__traceback__),
            extra={"request_id": rid},
        )
        return JSONResponse(
            error_body(
                "internal_error",
                "internal server error (logged with this request id)",
                request_id=rid,
            ),
            status_code=500,
            headers={"x-request-id": rid} if rid else None,
        )
