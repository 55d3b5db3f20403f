"""POST /plan, GET /plans/{plan_id}, GET /plans/{plan_id}/svg."""

from __future__ import annotations

import json
import logging
import secrets
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Path
from fastapi.responses import Response
from starlette.concurrency import run_in_threadpool

import proute.errors as proute_errors
from proute.errors import InvalidOption, ProuteError
from service.deps import get_pool, get_settings, get_store
from service.errors import NotImplementedYet, PlanNotFound, TooManyVertices
from service.planning import run_plan_job, with_plan_id
from service.schemas import ErrorResponse, PlanPublic, PlanRequest
from service.settings import Settings
from service.store import PlanStore
from service.workers import PlanningPool

__all__ = ["router"]

logger = logging.getLogger("proute.service")
router = APIRouter(tags=["plans"])

_ERRORS: dict[int | str, dict[str, Any]] = {
    code: {"model": ErrorResponse} for code in (404, 413, 422, 500, 503)
}
PlanIdPath = Annotated[str, Path(min_length=1, max_length=64, description="id from POST /plan")]


def _raise_remote(result: dict[str, Any]) -> None:
    """Re-raise in the server an error a worker returned as data."""
    error = dict(result["error"])
    if result.get("traceback"):
        logger.error("planning bug in worker", extra={"traceback": result["traceback"]})
        raise RuntimeError(error.get("message", "planning failed"))
    cls = getattr(proute_errors, str(result.get("error_class")), ProuteError)
    if not (isinstance(cls, type) and issubclass(cls, ProuteError)):
        cls = ProuteError
    code, message = error.pop("code"), error.pop("message")
    raise cls(message, code=code, **error)


@router.post(
    "/plan",
    status_code=201,
    response_model=PlanPublic,
    responses=_ERRORS,
    summary="Plan a p-route for a polygon",
)
async def create_plan(
    body: PlanRequest,
    settings: Annotated[Settings, Depends(get_settings)],
    store: Annotated[PlanStore, Depends(get_store)],
    pool: Annotated[PlanningPool, Depends(get_pool)],
) -> Response:
    """Plan, store (committed before answering) and return the plan document."""
    n = body.n_vertices()
    if n > settings.max_vertices:
        raise TooManyVertices(
            f"the polygon has {n} vertices; the limit is {settings.max_vertices}",
            count=n,
            limit=settings.max_vertices,
        )
    budget = body.time_budget_s()
    if budget > settings.max_plan_seconds:
        raise InvalidOption(
            f"rrt.time_limit_s + refine.time_limit_s = {budget:g} s exceeds the "
            f"service's ceiling of {settings.max_plan_seconds:g} s",
            field="rrt.time_limit_s",
            value=budget,
            limit=settings.max_plan_seconds,
        )
    hard_limit = budget + settings.plan_grace_s
    result = await pool.run(run_plan_job, body.model_dump(), hard_limit, hard_limit_s=hard_limit)
    if "error" in result:
        _raise_remote(result)
    plan_id = "p_" + secrets.token_hex(16)
    raw = with_plan_id(plan_id, result["encoded"])
    await run_in_threadpool(store.put, plan_id, raw)
    return Response(
        raw,
        status_code=201,
        media_type="application/json",
        headers={"Location": f"/plans/{plan_id}"},
    )


async def _stored(store: PlanStore, plan_id: str) -> bytes:
    raw = await run_in_threadpool(store.get, plan_id)
    if raw is None:
        raise PlanNotFound(f"no plan with id {plan_id!r}", plan_id=plan_id)
    return raw


@router.get(
    "/plans/{plan_id}", response_model=PlanPublic, responses=_ERRORS, summary="A stored plan"
)
async def get_plan(
    plan_id: PlanIdPath, store: Annotated[PlanStore, Depends(get_store)]
) -> Response:
    """The plan document, byte-identical to the body of its 201."""
    return Response(await _stored(store, plan_id), media_type="application/json")


@router.get(
    "/plans/{plan_id}/svg",
    responses={
        200: {"content": {"image/svg+xml": {}}, "description": "SVG picture of the plan"},
        **_ERRORS,
        501: {"model": ErrorResponse},
    },
    response_class=Response,
    summary="SVG picture of a stored plan",
)
async def get_plan_svg(
    plan_id: PlanIdPath, store: Annotated[PlanStore, Depends(get_store)]
) -> Response:
    """Polygon, essential cuts, route, representatives, worst pair (``proute.render``)."""
    raw = await _stored(store, plan_id)
    try:
        from proute.render import plan_svg
    except ImportError:
        raise NotImplementedYet(
            "SVG rendering (proute.render.plan_svg) has not landed in this build yet"
        ) from None
    svg = await run_in_threadpool(plan_svg, json.loads(raw))
    return Response(svg, media_type="image/svg+xml")
