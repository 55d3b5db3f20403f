"""POST /plan (synchronous or ``Prefer: respond-async``), GET and DELETE /plans/{plan_id},
GET /plans (paged), GET /plans/{plan_id}/svg."""

from __future__ import annotations

import asyncio
import json
import logging
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Path, Query, Request
from fastapi.responses import JSONResponse, Response
from pydantic import BaseModel, Field
from starlette.concurrency import run_in_threadpool

from proute.errors import InvalidOption
from service.contexts import ContextCache
from service.deps import get_cache, get_pool, get_runner, get_settings, get_store
from service.errors import PlanNotFound, TooManyVertices
from service.jobs import JobRunner, LocalRun, new_plan_id, remote_error
from service.planning import with_plan_id
from service.schemas import ErrorResponse, PlanPublic, PlanRequest
from service.settings import Settings
from service.store import PlanStore
from service.workers import PlanningPool

__all__ = ["router", "wants_async"]

logger = logging.getLogger("proute.service")
router = APIRouter(tags=["plans"])

_ERRORS: dict[int | str, dict[str, Any]] = {
    code: {"model": ErrorResponse} for code in (404, 413, 422, 500, 503)
}
PlanIdPath = Annotated[str, Path(min_length=1, max_length=64, description="id from POST /plan")]
#: How often a synchronous POST /plan checks whether its client is still there.
DISCONNECT_POLL_S = 0.5


class JobAccepted(BaseModel):
    """The 202 body of ``POST /plan`` with ``Prefer: respond-async``."""

    job_id: str = Field(description="Poll GET /jobs/{job_id} (the Location header).")
    status: str = Field(description='"queued"')


class PlanEntry(BaseModel):
    """One stored plan in GET /plans."""

    plan_id: str = Field(description="GET /plans/{plan_id} returns the document.")
    created: float = Field(description="Unix time (seconds) the plan was stored.")


class PlanPage(BaseModel):
    """A page of GET /plans, in ascending plan_id order."""

    plans: list[PlanEntry] = Field(description="At most ``limit`` plans after ``after``.")
    next: str | None = Field(description="Pass as ``after`` for the next page; null at the end.")


def wants_async(prefer: str) -> bool:
    """Whether a ``Prefer`` header (RFC 7240) asks for ``respond-async``."""
    tokens = (part.split(";")[0].split("=")[0].strip().lower() for part in prefer.split(","))
    return "respond-async" in tokens


def _admit(body: PlanRequest, settings: Settings) -> float:
    """Refuse what the service will not plan; the plan's hard time limit otherwise."""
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
    return budget + settings.plan_grace_s


@router.post(
    "/plan",
    status_code=201,
    response_model=PlanPublic,
    responses={**_ERRORS, 202: {"model": JobAccepted, "description": "Queued (respond-async)"}},
    summary="Plan a p-route for a polygon",
)
async def create_plan(
    body: PlanRequest,
    request: Request,
    settings: Annotated[Settings, Depends(get_settings)],
    store: Annotated[PlanStore, Depends(get_store)],
    pool: Annotated[PlanningPool, Depends(get_pool)],
    runner: Annotated[JobRunner, Depends(get_runner)],
) -> Response:
    """Plan, store (committed before answering) and return the plan document.

    With ``Prefer: respond-async`` (RFC 7240): queue a job in the store and answer 202
    at once with ``Location: /jobs/{job_id}``; any replica sharing the store may run it.
    Without it the plan runs in this replica's pool, and is cancelled when the client
    disconnects before the answer (its worker stops, nothing is stored).
    """
    hard_limit = _admit(body, settings)
    if wants_async(request.headers.get("prefer", "")):
        job_id = "j_" + new_plan_id()[2:]
        await run_in_threadpool(
            store.create_job, job_id, body.model_dump(), hard_limit, settings.job_max_attempts
        )
        runner.wake()
        return JSONResponse(
            {"job_id": job_id, "status": "queued"},
            status_code=202,
            headers={"Location": f"/jobs/{job_id}", "Preference-Applied": "respond-async"},
        )
    run = LocalRun(
        pool, body.model_dump(), hard_limit, request.app.state.workdir, settings.track_context_s
    )
    task = run.start()
    try:
        while not task.done():
            await asyncio.wait({task}, timeout=DISCONNECT_POLL_S)
            if not task.done() and await request.is_disconnected():
                await run.cancel()
                logger.info("client disconnected: plan cancelled")
                return Response(status_code=499)  # nobody reads it (nginx's "closed")
        result = task.result()
    finally:
        run.cleanup_when_done()
    if "error" in result:
        raise remote_error(result)
    if result.get("cancelled"):  # only its own cancel file stops a plan
        return Response(status_code=499)
    plan_id = new_plan_id()
    raw = with_plan_id(plan_id, result["encoded"])
    await run_in_threadpool(store.put, plan_id, raw, result.get("context"))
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


@router.get("/plans", response_model=PlanPage, responses=_ERRORS, summary="Stored plans, paged")
async def list_plans(
    store: Annotated[PlanStore, Depends(get_store)],
    limit: Annotated[int, Query(ge=1, le=1000, description="Plans per page.")] = 100,
    after: Annotated[
        str | None, Query(max_length=64, description="The previous page's ``next``.")
    ] = None,
) -> PlanPage:
    """Plan ids and creation times in ascending id order (a stable keyset cursor)."""
    rows = await run_in_threadpool(store.list_plans, limit=limit, after=after)
    entries = [PlanEntry(plan_id=i, created=c) for i, c in rows]
    return PlanPage(plans=entries, next=rows[-1][0] if len(rows) == limit else None)


@router.get(
    "/plans/{plan_id}", response_model=PlanPublic, responses=_ERRORS, summary="A stored plan"
)
async def get_plan(
    plan_id: PlanIdPath, store: Annotated[PlanStore, Depends(get_store)]
) -> Response:
    """The plan document, byte-identical to the body of its 201."""
    return Response(await _stored(store, plan_id), media_type="application/json")


@router.delete(
    "/plans/{plan_id}", status_code=204, responses=_ERRORS, summary="Delete a stored plan"
)
async def delete_plan(
    plan_id: PlanIdPath,
    store: Annotated[PlanStore, Depends(get_store)],
    cache: Annotated[ContextCache, Depends(get_cache)],
) -> Response:
    """Delete the plan (404 when there is none).

    /track on it answers 404 from then on, at once on this replica; another replica that
    holds the plan's tracking context in memory keeps answering for it until its LRU
    evicts it (checking the store on every step would cost /track a database read).
    """
    if not await run_in_threadpool(store.delete, plan_id):
        raise PlanNotFound(f"no plan with id {plan_id!r}", plan_id=plan_id)
    cache.forget(plan_id)
    return Response(status_code=204)


@router.get(
    "/plans/{plan_id}/svg",
    responses={
        200: {"content": {"image/svg+xml": {}}, "description": "SVG picture of the plan"},
        **_ERRORS,
    },
    response_class=Response,
    summary="SVG picture of a stored plan",
)
async def get_plan_svg(
    plan_id: PlanIdPath, store: Annotated[PlanStore, Depends(get_store)]
) -> Response:
    """Polygon, essential cuts, route, representatives, worst pair (``proute.render``)."""
    from proute.render import plan_svg  # lazy: only this route draws

    raw = await _stored(store, plan_id)
    svg = await run_in_threadpool(plan_svg, json.loads(raw))
    return Response(svg, media_type="image/svg+xml")
