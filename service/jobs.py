"""Plan jobs: progress, cancellation, and the queue consumer every replica runs (issue 16).

Two ways a plan runs in this process's :class:`~service.workers.PlanningPool`:

- :class:`LocalRun`, one plan with a progress channel and a cancel switch. The
  synchronous POST /plan uses it directly and cancels it when its client disconnects.
- :class:`JobRunner`, the consumer of the store's job queue (``Prefer: respond-async``).
  It claims queued jobs with a lease (:meth:`service.store.PlanStore.claim_job`), runs
  each as a :class:`LocalRun`, and every ``heartbeat_s`` renews the lease, records the
  worker's latest progress and reads the job's cancel flag; the job's end (plan, error or
  cancellation) is committed fenced by the lease, so a replica that lost it (it stalled
  past the lease, another replica took the job over) cannot complete the job too.

Cancellation reaches a running worker as :data:`service.planning.CANCEL_SIGNAL` after its
cancel file is created; the worker raises at the next Python bytecode. Should it not stop
within ``grace_s`` (it sits in a long C call: an ipopt solve, a compiled kernel), it is
killed; the pool then replaces it and re-runs the other jobs it held (``workers.py``), so a
cancel stops its worker within about a second in every case.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import json
import logging
import os
import secrets
import signal
import socket
import time
from collections.abc import Callable
from datetime import UTC, datetime
from typing import Any

from starlette.concurrency import run_in_threadpool

import proute.errors as proute_errors
from proute.errors import ProuteError
from service.errors import QueueFull, error_body, status_for
from service.planning import CANCEL_SIGNAL, run_plan_job, with_plan_id
from service.store import ClaimedJob, PlanStore, StoreUnavailable
from service.workers import PlanningPool

__all__ = ["JobRunner", "LocalRun", "error_of", "job_document", "new_plan_id", "remote_error"]

logger = logging.getLogger("proute.jobs")


def new_plan_id() -> str:
    """A fresh plan id (128 random bits)."""
    return "p_" + secrets.token_hex(16)


def remote_error(result: dict[str, Any]) -> Exception:
    """The exception of an error a worker returned as data (a bug: RuntimeError)."""
    error = dict(result["error"])
    if result.get("traceback"):
        logger.error("planning bug in worker", extra={"traceback": result["traceback"]})
        return RuntimeError(error.get("message", "planning failed"))
    cls = getattr(proute_errors, str(result.get("error_class")), ProuteError)
    if not (isinstance(cls, type) and issubclass(cls, ProuteError)):
        cls = ProuteError
    code, message = error.pop("code"), error.pop("message")
    return cls(message, code=code, **error)


def error_of(exc: BaseException) -> dict[str, Any]:
    """``{"status", "body"}``: what a synchronous POST /plan would have answered."""
    if isinstance(exc, ProuteError):
        details = exc.to_dict()
        return {
            "status": status_for(exc),
            "body": error_body(details.pop("code"), details.pop("message"), **details),
        }
    return {"status": 500, "body": error_body("internal_error", "planning failed (logged)")}


def _iso(t: float | None) -> str | None:
    if t is None:
        return None
    return datetime.fromtimestamp(t, UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def job_document(row: dict[str, Any]) -> dict[str, Any]:
    """The public GET /jobs/{job_id} body of a store row (API.md, issue 16)."""
    error = row["error"]
    return {
        "job_id": row["job_id"],
        "status": row["status"],
        "stage": row["stage"],
        "progress": float(row["progress"]),
        "stages_done": row["stages_done"],
        "plan_id": row["plan_id"],
        "error": None if error is None else error["body"],
        "error_status": None if error is None else error["status"],
        "created": _iso(row["created"]),
        "started": _iso(row["started"]),
        "finished": _iso(row["finished"]),
        "attempts": row["attempts"],
        "max_attempts": row["max_attempts"],
        "replica": row["owner"],
        "cancel_requested": row["cancel_requested"],
    }


class LocalRun:
    """One plan in this process's pool, with a progress file and a cancel file.

    Parameters
    ----------
    pool
        Where it runs.
    request
        ``PlanRequest.model_dump()``.
    hard_limit_s
        The worker's hard time limit (:func:`service.planning.run_plan_job`).
    workdir
        Directory of the progress and cancel files (removed by :meth:`cleanup`).
    context_limit_s
        The worker's time for the plan's tracking context after the plan (issue 15), on
        top of ``hard_limit_s`` (:func:`service.planning.run_plan_job`).
    """

    def __init__(
        self,
        pool: PlanningPool,
        request: dict[str, Any],
        hard_limit_s: float,
        workdir: str,
        context_limit_s: float = 0.0,
    ) -> None:
        token = secrets.token_hex(8)
        self.pool, self.request, self.hard_limit_s = pool, request, hard_limit_s
        self.context_limit_s = context_limit_s
        self.progress_path = os.path.join(workdir, f"{token}.json")
        self.cancel_path = os.path.join(workdir, f"{token}.cancel")
        self.task: asyncio.Future[dict[str, Any]] | None = None

    def start(self) -> asyncio.Future[dict[str, Any]]:
        """Submit the plan; the future resolves to :func:`run_plan_job`'s result."""
        files = (self.progress_path, self.cancel_path)
        self.task = asyncio.ensure_future(
            self.pool.run(
                run_plan_job,
                self.request,
                self.hard_limit_s,
                files,
                self.context_limit_s,
                hard_limit_s=self.hard_limit_s + self.context_limit_s,
            )
        )
        return self.task

    def report(self) -> dict[str, Any] | None:
        """The worker's latest report (``pid``, ``stage``, ``progress``, ``stages_done``)."""
        try:
            with open(self.progress_path) as fh:
                report = json.load(fh)
        except (OSError, ValueError):
            return None
        return report if isinstance(report, dict) else None

    def _signal(self, signum: int) -> bool:
        pid = (self.report() or {}).get("pid")
        if not isinstance(pid, int) or pid == os.getpid():
            return False
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.kill(pid, signum)
            return True
        return False

    async def cancel(self, grace_s: float = 1.0) -> None:
        """Stop the plan: cancel file, signal, and after ``grace_s`` kill its worker."""
        with open(self.cancel_path, "w"):
            pass
        task = self.task
        if task is None or task.done():
            return
        self._signal(CANCEL_SIGNAL)
        await asyncio.wait({task}, timeout=grace_s)
        if not task.done() and self._signal(signal.SIGKILL):
            logger.warning(
                "planning worker ignored the cancel signal for %.1f s and was killed", grace_s
            )

    def cleanup(self, _: object = None) -> None:
        """Remove the job's files."""
        for path in (self.progress_path, self.cancel_path):
            with contextlib.suppress(FileNotFoundError):
                os.remove(path)

    def cleanup_when_done(self) -> None:
        """Remove the files now, or once the plan ends (a cancelled plan still queued in
        the pool must find its cancel file when it starts)."""
        if self.task is None or self.task.done():
            self.cleanup()
        else:
            self.task.add_done_callback(self.cleanup)


def _drain(task: asyncio.Future[Any]) -> None:
    """Retrieve a finished background future's exception (no 'never retrieved' warning)."""
    if not task.cancelled():
        task.exception()


class JobRunner:
    """This replica's consumer of the store's job queue.

    Parameters
    ----------
    store, pool
        The shared store and this process's planning pool.
    workdir
        Directory for the runs' progress files.
    slots
        Jobs this replica runs at once (the pool's workers: a claimed job starts at once,
        and the rest of the queue stays claimable by other replicas).
    lease_s
        A claim's lease; renewed every ``heartbeat_s``. A replica silent for longer loses
        its jobs to the others.
    heartbeat_s
        Period of lease renewal, progress writes and cancel checks (a cancel reaches the
        worker within about this much).
    poll_s
        Period of queue polls while idle (a job queued on another replica starts within
        it; one queued here starts at once).
    max_age_s
        Delete plans created and jobs finished longer ago than this (None: keep them).
    context_limit_s
        A job's time for its plan's tracking context (:class:`LocalRun`).
    """

    def __init__(
        self,
        store: PlanStore,
        pool: PlanningPool,
        workdir: str,
        *,
        slots: int,
        lease_s: float = 10.0,
        heartbeat_s: float = 0.25,
        poll_s: float = 0.25,
        max_age_s: float | None = None,
        context_limit_s: float = 0.0,
    ) -> None:
        self.store, self.pool, self.workdir = store, pool, workdir
        self.context_limit_s = context_limit_s
        self.slots, self.lease_s, self.heartbeat_s, self.poll_s = (
            slots,
            lease_s,
            heartbeat_s,
            poll_s,
        )
        self.max_age_s = max_age_s
        self.owner = f"{socket.gethostname()}:{os.getpid()}:{secrets.token_hex(3)}"
        self._wake = asyncio.Event()
        self._running: dict[str, asyncio.Task[None]] = {}
        self._tasks: list[asyncio.Task[None]] = []
        self._closing = False

    @property
    def running(self) -> int:
        """Jobs this replica runs now."""
        return len(self._running)

    def start(self) -> None:
        """Start polling the queue (and the retention sweep when ``max_age_s`` is set)."""
        self._tasks.append(asyncio.create_task(self._loop(), name="proute-jobs"))
        if self.max_age_s is not None:
            self._tasks.append(asyncio.create_task(self._retention(), name="proute-retention"))

    def wake(self) -> None:
        """A job was queued here: claim now instead of at the next poll."""
        self._wake.set()

    async def close(self, timeout_s: float = 5.0) -> None:
        """Stop claiming; put the running jobs back in the queue for another replica."""
        self._closing = True
        for task in self._tasks:
            task.cancel()
        self._wake.set()
        running = list(self._running.values())
        if running:
            await asyncio.wait(running, timeout=timeout_s)

    async def _loop(self) -> None:
        delay = self.poll_s
        while not self._closing:
            claimed = None
            if len(self._running) < self.slots and self.pool.in_flight < self.pool.capacity:
                try:
                    claimed = await run_in_threadpool(
                        self.store.claim_job, self.owner, self.lease_s
                    )
                    delay = self.poll_s
                except Exception as exc:  # the store is down: keep serving, retry later
                    delay = min(delay * 2, 5.0)
                    logger.warning("job queue unavailable: %s", exc)
            if claimed is not None:
                task = asyncio.create_task(self._execute(claimed))
                self._running[claimed.job_id] = task
                task.add_done_callback(functools.partial(self._done, claimed.job_id))
                continue
            self._wake.clear()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._wake.wait(), delay)

    def _done(self, job_id: str, _: object = None) -> None:
        task = self._running.pop(job_id, None)
        if task is not None and not task.cancelled() and task.exception() is not None:
            logger.error("job %s: runner failed", job_id, exc_info=task.exception())
        self._wake.set()

    async def _retention(self) -> None:
        assert self.max_age_s is not None
        interval = min(max(self.max_age_s / 10, 1.0), 600.0)
        while not self._closing:
            try:
                plans, jobs = await run_in_threadpool(
                    self.store.purge, time.time() - self.max_age_s
                )
                if plans or jobs:
                    logger.info("retention: deleted %d plans and %d jobs", plans, jobs)
            except Exception as exc:
                logger.warning("retention sweep failed: %s", exc)
            await asyncio.sleep(interval)

    async def _store(self, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
        return await run_in_threadpool(fn, *args, **kwargs)

    async def _execute(self, job: ClaimedJob) -> None:
        run = LocalRun(self.pool, job.request, job.hard_limit_s, self.workdir, self.context_limit_s)
        task = run.start()
        task.add_done_callback(_drain)
        report: dict[str, Any] = {}
        try:
            while not task.done():
                await asyncio.wait({task}, timeout=self.heartbeat_s)
                if task.done():
                    break
                report = run.report() or report
                if self._closing:
                    await run.cancel()
                    with contextlib.suppress(Exception):
                        await self._store(self.store.release_job, job, self.owner)
                    return
                try:
                    flag = await self._store(
                        self.store.heartbeat,
                        job,
                        self.owner,
                        self.lease_s,
                        stage=report.get("stage", "rrt"),
                        progress=float(report.get("progress", 0.0)),
                        stages_done=report.get("stages_done", []),
                    )
                except StoreUnavailable:
                    continue  # keep planning; the commit at the end is fenced anyway
                if flag is None:
                    logger.warning("job %s: lease lost to another replica; stopping", job.job_id)
                    await run.cancel()
                    return
                if flag:
                    await run.cancel()
                    await self._finish(job, "cancelled", report)
                    return
            report = run.report() or report
            await self._conclude(job, task, report)
        finally:
            run.cleanup_when_done()

    async def _conclude(
        self, job: ClaimedJob, task: asyncio.Future[dict[str, Any]], report: dict[str, Any]
    ) -> None:
        try:
            result = task.result()
        except QueueFull:
            # sync requests filled the pool between the claim and the submit: not this
            # job's fault, so it goes back to the queue without using an attempt
            await self._store(self.store.release_job, job, self.owner)
            await asyncio.sleep(self.poll_s)
            return
        except Exception as exc:  # WorkerFailed (crash, hang) or a bug
            await self._finish(job, "failed", report, error=error_of(exc))
            return
        if result.get("cancelled"):
            await self._finish(job, "cancelled", report)
        elif "error" in result:
            await self._finish(job, "failed", report, error=error_of(remote_error(result)))
        else:
            plan_id = new_plan_id()
            await self._finish(
                job,
                "done",
                report,
                plan=(plan_id, with_plan_id(plan_id, result["encoded"])),
                context=result.get("context"),
            )

    async def _finish(
        self,
        job: ClaimedJob,
        status: str,
        report: dict[str, Any],
        *,
        plan: tuple[str, bytes] | None = None,
        error: dict[str, Any] | None = None,
        context: bytes | None = None,
    ) -> None:
        """Commit the job's end, retrying while the store is down (bounded by time)."""
        deadline = time.monotonic() + 300.0
        delay = 0.25
        while True:
            try:
                ok = await self._store(
                    self.store.finish_job,
                    job,
                    self.owner,
                    status,
                    stages_done=report.get("stages_done", []),
                    plan=plan,
                    error=error,
                    context=context,
                )
                break
            except StoreUnavailable:
                if time.monotonic() > deadline or self._closing:
                    logger.error("job %s: result lost (store down); it will be retried", job.job_id)
                    return
                await asyncio.sleep(delay)
                delay = min(delay * 2, 5.0)
        if not ok:
            logger.warning("job %s: finished, but another replica owns it now", job.job_id)
        else:
            logger.info("job %s %s", job.job_id, status, extra={"plan_id": plan and plan[0]})
