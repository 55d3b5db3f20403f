"""Process pool for CPU-bound planning, with a bounded queue and crash recovery.

- ``concurrent.futures.ProcessPoolExecutor`` with the ``forkserver`` context (``spawn``
  where forkserver is unavailable); the fork server preloads the planner, so a new
  worker starts in milliseconds and never inherits the event loop's threads.
- At most ``workers + queue_size`` jobs are admitted; beyond that :class:`QueueFull`
  (503 with ``Retry-After``).
- Each job is bounded by its own time limits: the worker interrupts itself at the hard
  limit (see :func:`service.planning.run_plan_job`); should a worker hang anyway, the
  parent gives up ``hang_grace_s`` later, restarts the pool and answers ``worker_failed``.
- A worker that dies (segfault, OOM kill) breaks a ProcessPoolExecutor for every job in
  it. The pool is rebuilt at once, and each job that was in the broken pool is re-run
  alone in a fresh single-process executor: the job that crashes alone is the culprit and
  gets ``worker_failed``; the others succeed. So a crash fails only its own request.
- Workers die with the server (issue 17): each asks the kernel for SIGKILL when its parent
  dies (Linux ``prctl(PR_SET_PDEATHSIG)``, :func:`die_with_parent`). A worker's parent is
  the fork server, which exits by itself when the server's end of its "alive" pipe closes
  (``multiprocessing.forkserver``), so kill -9 of the server takes the fork server, then
  every worker and its in-flight plan, with it; the resource tracker exits when the last
  holder of its pipe is gone.
- Drain on SIGTERM (issue 17): ``proute serve`` calls :func:`drain_all` when the signal
  arrives; every plan waiting in a pool is answered at once with 503 ``shutting_down`` and
  ``Retry-After`` (the client retries on another replica or after the restart), instead of
  an empty reply when uvicorn's graceful-shutdown timeout cancels the request. New plans
  during the drain get the same 503; the workers are stopped at the end of the lifespan.
"""

from __future__ import annotations

import asyncio
import ctypes
import ctypes.util
import logging
import multiprocessing
import os
import signal
import sys
import weakref
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from service.errors import QueueFull, ShuttingDown, WorkerFailed

__all__ = ["PlanningPool", "drain_all"]

logger = logging.getLogger("proute.workers")

_PRELOAD = ["numpy", "shapely", "scipy.spatial", "proute.pipeline", "service.planning"]


#: ``prctl`` option: the signal a process gets when its parent exits (linux/prctl.h).
PR_SET_PDEATHSIG = 1


def die_with_parent(sig: int = signal.SIGKILL) -> bool:
    """Ask the kernel to send ``sig`` to this process when its parent exits (Linux).

    Returns
    -------
    bool
        False where ``prctl`` is unavailable (not Linux): workers then outlive a killed
        server, as before, until their plan ends.
    """
    if not sys.platform.startswith("linux"):
        return False
    parent = os.getppid()
    libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
    if libc.prctl(PR_SET_PDEATHSIG, sig, 0, 0, 0) != 0:
        return False
    if os.getppid() != parent:  # the parent died before prctl took effect
        os.kill(os.getpid(), sig)
    return True


def _release_forkserver() -> None:
    """Close this worker's copy of the fork server's "alive" pipe.

    The fork server exits when every holder of that pipe's write end is gone; it hands a
    copy to each process it forks, so a worker would keep it alive after the server died,
    and the fork server would keep the worker (its child) from getting its parent-death
    signal: both lived on. A planning worker forks nothing, so it needs no copy. Found by
    tests/service/test_service_orphans.py (kill -9 left the fork server and workers).
    """
    from multiprocessing import forkserver

    server = getattr(forkserver, "_forkserver", None)
    fd = getattr(server, "_forkserver_alive_fd", None)
    if server is not None and isinstance(fd, int):
        try:
            os.close(fd)
        except OSError:
            pass
        server._forkserver_alive_fd = None


def _worker_start(nice: int) -> None:
    """Initializer of every planning process: die with the parent, then lower priority."""
    from service.planning import worker_init

    _release_forkserver()  # a no-op in a spawned worker (no fork server copy)
    die_with_parent()
    worker_init(nice)


#: Every open pool of this process (drain_all reaches them from a signal handler).
_POOLS: weakref.WeakSet[PlanningPool] = weakref.WeakSet()


def drain_all() -> None:
    """Answer every waiting plan of every pool with 503 ``shutting_down`` (SIGTERM).

    Safe to call from a signal handler or another thread: the events are set on each
    pool's own event loop.
    """
    for pool in list(_POOLS):
        pool.drain()


def _context() -> multiprocessing.context.BaseContext:
    if "forkserver" in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(_PRELOAD)  # an ImportError here is skipped, not fatal
        return ctx
    return multiprocessing.get_context("spawn")


class PlanningPool:
    """Bounded, self-healing process pool.

    Parameters
    ----------
    workers
        Processes.
    queue_size
        Jobs that may wait beyond the ``workers`` running ones.
    retry_after_s
        ``Retry-After`` of the 503 when full.
    hang_grace_s
        Extra wait beyond a job's hard limit before the worker is declared hung.
    nice
        CPU niceness added to each worker (planning yields the CPU to /track).
    """

    def __init__(
        self,
        workers: int,
        queue_size: int,
        *,
        retry_after_s: int = 5,
        hang_grace_s: float = 30.0,
        nice: int = 19,
    ) -> None:
        self.workers = workers
        self.capacity = workers + queue_size
        self.retry_after_s = retry_after_s
        self.hang_grace_s = hang_grace_s
        self.nice = nice
        self._ctx = _context()
        self._executor = self._new_executor(workers)
        self._generation = 0
        self._admitted = 0
        self._isolated = asyncio.Semaphore(workers)
        self._closed = False
        self._draining = asyncio.Event()
        self._loop: asyncio.AbstractEventLoop | None = None
        _POOLS.add(self)

    def drain(self) -> None:
        """Stop admitting plans and answer the waiting ones with 503 (thread-safe)."""
        loop = self._loop
        if loop is None or loop.is_closed():
            self._draining.set()
            return
        loop.call_soon_threadsafe(self._draining.set)

    def _shutting_down(self) -> ShuttingDown:
        return ShuttingDown(
            "the server is shutting down; retry on another replica or after the restart",
            retry_after_s=self.retry_after_s,
        )

    def _new_executor(self, workers: int) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(
            max_workers=workers,
            mp_context=self._ctx,
            initializer=_worker_start,
            initargs=(self.nice,),
        )

    @property
    def in_flight(self) -> int:
        """Jobs admitted and not finished (running or queued)."""
        return self._admitted

    async def warm_up(self, timeout_s: float = 60.0) -> None:
        """Start every worker (so the first plan does not pay for it)."""
        from service.planning import ping

        loop = asyncio.get_running_loop()
        futures = [
            asyncio.wrap_future(self._executor.submit(ping), loop=loop) for _ in range(self.workers)
        ]
        await asyncio.wait_for(asyncio.gather(*futures), timeout_s)

    def healthy(self) -> bool:
        """True when the pool accepts jobs and its worker processes are alive."""
        if self._closed:
            return False
        processes = getattr(self._executor, "_processes", None) or {}
        broken = bool(getattr(self._executor, "_broken", False))
        return not broken and all(p.is_alive() for p in processes.values())

    def _restart(self, generation: int) -> None:
        """Replace the executor once per broken generation (later callers see it done)."""
        if generation != self._generation or self._closed:
            return
        old = self._executor
        self._generation += 1
        self._executor = self._new_executor(self.workers)
        self._kill(old)
        logger.warning("planning pool restarted", extra={"generation": self._generation})

    @staticmethod
    def _kill(executor: ProcessPoolExecutor) -> None:
        processes = list((getattr(executor, "_processes", None) or {}).values())
        for proc in processes:
            if proc.is_alive():
                proc.kill()
        executor.shutdown(wait=False, cancel_futures=True)

    async def run(self, fn: Callable[..., Any], *args: Any, hard_limit_s: float) -> Any:
        """Run ``fn(*args)`` in a worker and return its result.

        Raises
        ------
        QueueFull
            When ``workers + queue_size`` jobs are already admitted.
        WorkerFailed
            When the job's worker died or hung.
        """
        if self._draining.is_set():
            raise self._shutting_down()
        self._loop = asyncio.get_running_loop()
        if self._admitted >= self.capacity:
            raise QueueFull(
                f"all {self.workers} planning workers are busy and the queue "
                f"({self.capacity - self.workers}) is full; retry later",
                retry_after_s=self.retry_after_s,
                in_flight=self._admitted,
            )
        self._admitted += 1
        try:
            result = await self._run_admitted(fn, args, hard_limit_s)
        finally:
            self._admitted -= 1
        error = result.get("error") if isinstance(result, dict) else None
        if isinstance(error, dict) and error.get("reason") == "hard_time_limit":
            # the worker stopped its own plan at the hard limit (SIGALRM, service.planning)
            logger.warning(
                "planning job stopped at its hard time limit",
                extra={"limit_s": hard_limit_s, "reason": "hard_time_limit"},
            )
        return result

    async def _run_admitted(
        self, fn: Callable[..., Any], args: tuple[Any, ...], limit: float
    ) -> Any:
        loop = asyncio.get_running_loop()
        generation = self._generation
        try:
            future: Future[Any] = self._executor.submit(fn, *args)
        except (BrokenProcessPool, RuntimeError):
            self._restart(generation)
            generation = self._generation
            future = self._executor.submit(fn, *args)
        # The wait covers queueing too: a job may wait for every job ahead of it.
        queue_factor = 1 + self._admitted / self.workers
        try:
            return await self._unless_draining(
                asyncio.shield(asyncio.wrap_future(future, loop=loop)),
                limit * queue_factor + self.hang_grace_s,
                future,
            )
        except BrokenProcessPool:
            self._restart(generation)
            return await self._run_isolated(fn, args, limit)
        except TimeoutError:
            future.cancel()
            logger.error(
                "planning worker overran its hard limit and was killed",
                extra={"limit_s": limit, "grace_s": self.hang_grace_s, "reason": "hung"},
            )
            self._restart(generation)
            raise WorkerFailed(
                f"the planning worker did not answer within {limit:g} s (+ grace) and was "
                "restarted",
                reason="hung",
            ) from None

    async def _unless_draining(
        self, job: asyncio.Future[Any], timeout: float, future: Future[Any]
    ) -> Any:
        """``await asyncio.wait_for(job, timeout)``, or ShuttingDown as soon as draining."""
        drained = asyncio.ensure_future(self._draining.wait())
        try:
            done, _ = await asyncio.wait(
                {job, drained}, timeout=timeout, return_when=asyncio.FIRST_COMPLETED
            )
        finally:
            drained.cancel()
        if job in done:
            return job.result()
        if drained in done:
            future.cancel()
            raise self._shutting_down()
        job.cancel()
        raise TimeoutError

    async def _run_isolated(
        self, fn: Callable[..., Any], args: tuple[Any, ...], limit: float
    ) -> Any:
        """Re-run one job alone in a fresh process, to tell its crash from a neighbour's."""
        loop = asyncio.get_running_loop()
        async with self._isolated:
            executor = self._new_executor(1)
            try:
                future = executor.submit(fn, *args)
                return await asyncio.wait_for(
                    asyncio.wrap_future(future, loop=loop), limit + self.hang_grace_s
                )
            except BrokenProcessPool:
                logger.error("planning worker crashed on this request", extra={"pid": os.getpid()})
                raise WorkerFailed(
                    "the planning worker crashed while computing this plan", reason="crashed"
                ) from None
            except TimeoutError:
                raise WorkerFailed(
                    f"the planning worker did not answer within {limit:g} s (+ grace)",
                    reason="hung",
                ) from None
            finally:
                self._kill(executor)

    def close(self) -> None:
        """Stop every worker (pending jobs are cancelled)."""
        self._closed = True
        self._kill(self._executor)
