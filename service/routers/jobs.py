"""GET /jobs/{job_id} and DELETE /jobs/{job_id}: plan jobs of ``Prefer: respond-async``.

Jobs live in the store, so any replica sharing it answers for any job (issue 16).
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import APIRouter, Depends, Path
from fastapi.responses import JSONResponse
from pydantic import BaseModel, Field
from starlette.concurrency import run_in_threadpool

from service.deps import get_store
from service.errors import ServiceError
from service.jobs import job_document
from service.schemas import ErrorResponse
from service.store import PlanStore

__all__ = ["JobNotFound", "JobPublic", "router"]

router = APIRouter(tags=["jobs"])
JobIdPath = Annotated[
    str, Path(min_length=1, max_length=64, description="id from POST /plan (respond-async)")
]
_ERRORS: dict[int | str, dict[str, Any]] = {
    code: {"model": ErrorResponse} for code in (404, 409, 503)
}


class JobNotFound(ServiceError):
    """No job with this id in the store (or it was purged by retention)."""

    default_code = "job_not_found"
    status_code = 404


class JobFinished(ServiceError):
    """DELETE of a job that already ended (done or failed): nothing to cancel."""

    default_code = "job_finished"
    status_code = 409


class StageDone(BaseModel):
    """A finished stage of the plan."""

    name: str = Field(description='"rrt", "pruned", "simplified" or "refined".')
    seconds: float = Field(description="Wall-clock time of the stage.")
    v_prime: float | None = Field(description="v' of the stage's route; null when unbounded.")


class JobPublic(BaseModel):
    """A plan job (GET /jobs/{job_id})."""

    job_id: str = Field(description="The id POST /plan answered (202, Location header).")
    status: Literal["queued", "running", "done", "failed", "cancelled"] = Field(
        description="Where the job is: queued, running, or one of the final three."
    )
    stage: str | None = Field(
        description='The stage now running ("rrt", "simplified", "refined", "game", '
        '"guard_start", "finish"); null unless running.'
    )
    progress: float = Field(
        ge=0, le=1, description="Share of the work done, monotone; 1 when done."
    )
    stages_done: list[StageDone] = Field(description="The stages finished so far, in order.")
    plan_id: str | None = Field(description="GET /plans/{plan_id} once done.")
    error: dict[str, Any] | None = Field(
        description="When failed: the body a synchronous POST /plan would have answered."
    )
    error_status: int | None = Field(description="When failed: that answer's HTTP status.")
    created: str = Field(description="RFC 3339 UTC time the job was queued.")
    started: str | None = Field(description="When a replica first started it.")
    finished: str | None = Field(description="When it reached its final status.")
    attempts: int = Field(description="Runs so far (one more after each lost replica).")
    max_attempts: int = Field(description="Runs allowed before the job is failed.")
    replica: str | None = Field(description="The replica that runs (or last ran) it.")
    cancel_requested: bool = Field(description="DELETE was asked; the worker is stopping.")


async def _job(store: PlanStore, job_id: str) -> dict[str, Any]:
    row = await run_in_threadpool(store.get_job, job_id)
    if row is None:
        raise JobNotFound(f"no job with id {job_id!r}", job_id=job_id)
    return row


@router.get("/jobs/{job_id}", response_model=JobPublic, responses=_ERRORS, summary="A plan job")
async def get_job(job_id: JobIdPath, store: Annotated[PlanStore, Depends(get_store)]) -> Any:
    """Status, stage and progress of a job; ``plan_id`` once done, ``error`` once failed."""
    return job_document(await _job(store, job_id))


@router.delete(
    "/jobs/{job_id}",
    response_model=JobPublic,
    responses={**_ERRORS, 202: {"model": JobPublic, "description": "Cancel requested"}},
    summary="Cancel a plan job",
)
async def cancel_job(
    job_id: JobIdPath, store: Annotated[PlanStore, Depends(get_store)]
) -> JSONResponse:
    """Cancel a job: 200 ``cancelled`` when it was queued (or already cancelled); 202 when
    it runs (its worker stops within about a second: poll until ``cancelled``); 409 when
    it already ended done or failed."""
    row = await run_in_threadpool(store.request_cancel, job_id)
    if row is None:
        raise JobNotFound(f"no job with id {job_id!r}", job_id=job_id)
    if row["status"] in ("done", "failed"):
        raise JobFinished(
            f"job {job_id!r} already ended ({row['status']}); nothing to cancel",
            job_id=job_id,
            status=row["status"],
        )
    return JSONResponse(job_document(row), status_code=202 if row["status"] == "running" else 200)
