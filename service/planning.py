"""The service's side of planning: one POST /plan in a worker process (issue 16).

request dict -> :class:`~service.schemas.PlanRequest` -> :func:`pipeline_options` ->
:func:`optim.pipeline.plan_document` (the composition, shared with ``proute plan``) ->
encoded document bytes. Here are only the service's concerns: the request schema's
budget rules, the worker entry point with its hard time limit (SIGALRM), cancellation
(a signal and a cancel file) and the progress file the server reads.

Dependency direction: service -> optim -> proute.
"""

from __future__ import annotations

import json
import os
import signal
import threading
import time
import traceback
from collections.abc import Callable, Mapping
from types import FrameType
from typing import Any

from proute.document import encode_document, finite
from proute.errors import PlannerExhausted, ProuteError
from service.schemas import PlanRequest

__all__ = [
    "CANCEL_SIGNAL",
    "pipeline_options",
    "plan_document",
    "run_plan_job",
    "with_plan_id",
]

#: Sent by the server to a planning worker whose job was cancelled (issue 16).
CANCEL_SIGNAL = signal.SIGUSR1


def with_plan_id(plan_id: str, encoded: bytes) -> bytes:
    """``encode_document({"plan_id": plan_id, **doc})`` from ``encode_document(doc)``.

    The same bytes (``plan_id`` first, compact separators), without decoding the
    document again.
    """
    head = b'{"plan_id":' + json.dumps(plan_id).encode()
    if encoded == b"{}":
        return head + b"}"
    if not encoded.startswith(b"{"):
        raise ValueError("not an encoded JSON object")
    return head + b"," + encoded[1:]


def pipeline_options(req: PlanRequest) -> dict[str, Any]:
    """The keyword options of :func:`optim.pipeline.plan_document` for a request.

    The request's budget rules (issue 15) become options: ``time_limit_s`` is
    :meth:`PlanRequest.time_budget_s`; ``rrt.time_limit_s`` is passed only when the
    request sets it or has a legacy budget (else the pipeline gives the RRT its share);
    ``refine_time_limit_s`` only when the request sets it (else the refiner gets what is
    left).
    """
    rrt = req.rrt.model_dump()
    if "time_limit_s" not in req.rrt.model_fields_set and not req.legacy_budget():
        del rrt["time_limit_s"]
    refine_set = "time_limit_s" in req.refine.model_fields_set
    return {
        "polygon": req.geometry(),
        "seed": req.seed,
        "intruder_speed": req.intruder_speed,
        "intruder_start": req.intruder_start,
        "robot_radius": req.robot_radius,
        "rrt": rrt,
        "time_limit_s": req.time_budget_s(),
        "refine": req.refine.enabled,
        "slide_representatives": req.refine.slide_representatives,
        "refine_iterations": req.refine.max_iterations,
        "refine_time_limit_s": req.refine.time_limit_s if refine_set else None,
        "game": req.game.enabled,
        "game_resolution": req.game.resolution,
        "game_grid": req.game.model_dump(exclude={"enabled", "resolution"}),
        "include": req.include,
    }


def plan_document(
    request: Mapping[str, Any] | PlanRequest,
    *,
    progress: Callable[[dict[str, Any]], None] | None = None,
    on_context: Callable[[Any], None] | None = None,
) -> dict[str, Any]:
    """Run one plan request end to end (:func:`optim.pipeline.plan_document`).

    Parameters
    ----------
    request
        A :class:`~service.schemas.PlanRequest` or its dict form.
    progress
        Receives the reports of a :class:`optim.pipeline.ProgressReport` as the plan
        advances; an exception it raises stops the plan (a cancelled job).
    on_context
        Receives the tracking context the guard start was computed with, when the
        request has an ``intruder_start`` (:func:`optim.pipeline.plan_document`).

    Returns
    -------
    dict
        The plan document of docs/api.md without ``plan_id`` (finite JSON values).

    Raises
    ------
    ProuteError
        InvalidPolygon, InvalidOption, OutsidePolygon, PlannerExhausted (client input).
    pydantic.ValidationError
        A dict that is not a valid PlanRequest.
    """
    # imported here: the server process imports this module but never plans (its workers
    # do), and optim brings CasADi
    from optim.pipeline import plan_document as run_pipeline

    req = request if isinstance(request, PlanRequest) else PlanRequest.model_validate(request)
    return run_pipeline(**pipeline_options(req), progress=progress, on_context=on_context)


class _HardTimeout(BaseException):
    """Raised by SIGALRM in a worker whose plan overran its hard limit."""


class _Cancelled(BaseException):
    """Raised in a worker whose job was cancelled (its cancel file exists)."""


def _on_alarm(signum: int, frame: FrameType | None) -> None:
    raise _HardTimeout


#: The cancel file of the job this worker runs now (None between jobs).
_current_cancel: str | None = None


def _on_cancel(signum: int, frame: FrameType | None) -> None:
    """:data:`CANCEL_SIGNAL`: stop the current job if (and only if) it was cancelled.

    The file check makes a late signal harmless: one aimed at a job that already ended
    finds another job's (absent) cancel file and is ignored.
    """
    path = _current_cancel
    if path is not None and os.path.exists(path):
        raise _Cancelled


class _ProgressFile:
    """The worker's end of a job's progress channel: one small JSON file, replaced whole.

    A file (not a pipe or a manager queue) because the worker is a pooled process that
    outlives the job: nothing has to be set up per job in the pool, the server reads the
    latest report whenever it heartbeats, and a stale report of a dead job harms nobody.
    The first report carries the worker's pid, which the server signals on cancel.
    """

    def __init__(self, path: str, cancel_path: str) -> None:
        self.path, self.cancel_path = path, cancel_path
        self.last: dict[str, Any] = {}

    def __call__(self, report: dict[str, Any]) -> None:
        if os.path.exists(self.cancel_path):
            raise _Cancelled
        self.last = report
        tmp = f"{self.path}.{os.getpid()}.tmp"
        with open(tmp, "w") as fh:
            json.dump({"pid": os.getpid(), "time": time.time(), **finite(report)}, fh)
        os.replace(tmp, self.path)


def _context_bytes(
    doc: dict[str, Any], built: list[Any], limit_s: float, use_alarm: bool
) -> bytes | None:
    """The plan's tracking context as stored bytes (issue 15), or None past ``limit_s``.

    Reuses the context of the guard start when there is one (``built``), else builds
    it from the document, as a server process would on the plan's first /track. The
    hard limit is re-armed to ``limit_s`` for this step: a plan that used its whole
    budget still gets its context, and one whose context takes longer is stored
    without it (its first /track then builds it).
    """
    from proute.tracking import TrackingContext

    if doc.get("holes"):
        # issue 19: P with holes is tracked by the game's policy, which has no stored
        # context (its grid is rebuilt from speeds.game.grid); Algorithms 3 and 4 are
        # the paper's, for simple polygons only
        return None
    try:
        if use_alarm:
            signal.setitimer(signal.ITIMER_REAL, limit_s)
        ctx = built[0] if built else TrackingContext.from_document(doc)
        return ctx.to_bytes()
    except _HardTimeout:
        return None
    finally:
        if use_alarm:
            signal.setitimer(signal.ITIMER_REAL, 0)


def run_plan_job(
    request: dict[str, Any],
    hard_limit_s: float,
    files: tuple[str, str] | None = None,
    context_limit_s: float = 0.0,
) -> dict[str, Any]:
    """Worker entry point: never raises for client input, returns a picklable result.

    Parameters
    ----------
    request
        ``PlanRequest.model_dump()``.
    hard_limit_s
        Wall-clock ceiling; past it the plan is interrupted (SIGALRM) and reported as
        ``planner_exhausted`` with ``reason = "hard_time_limit"``.
    files
        ``(progress_path, cancel_path)`` of a job with progress and cancellation: reports
        are written to the first; the job stops (``{"cancelled": True}``) when the second
        exists, checked at every report and on :data:`CANCEL_SIGNAL`.
    context_limit_s
        Seconds the worker may spend after the plan on its tracking context (issue 15),
        on top of ``hard_limit_s``; 0: none (``"context"`` is None).

    Returns
    -------
    dict
        ``{"encoded": bytes, "context": bytes | None}`` (:func:`encode_document` of the
        plan document, without ``plan_id``; :func:`with_plan_id` adds it; the tracking
        context's :meth:`~proute.tracking.TrackingContext.to_bytes`, None when not
        built in time) or ``{"error": {...}, "error_class": name}``; an unexpected
        exception (a bug) adds ``"traceback"`` for the server log (never sent to clients).
    """
    global _current_cancel
    sink = None if files is None else _ProgressFile(*files)
    use_alarm = threading.current_thread() is threading.main_thread() and hasattr(
        signal, "setitimer"
    )
    previous = signal.getsignal(signal.SIGALRM) if use_alarm else None
    try:
        if use_alarm:  # armed inside the try: a short limit may fire before the next line
            signal.signal(signal.SIGALRM, _on_alarm)
            signal.setitimer(signal.ITIMER_REAL, hard_limit_s)
        if sink is not None:
            _current_cancel = sink.cancel_path
            sink({"stage": "rrt", "progress": 0.0, "stages_done": []})  # pid, cancel check
        # encoded here, in the worker: unpickling a large dict and encoding it as JSON in
        # the server process would hold the GIL and stall the event loop (/track) for
        # milliseconds per plan; a bytes object crosses the pipe as one copy
        built: list[Any] = []
        doc = plan_document(request, progress=sink, on_context=built.append)
        encoded = encode_document(doc)
        context = None
        if context_limit_s > 0:
            if sink is not None:  # the last report's progress, in the new step
                sink({**sink.last, "stage": "tracking_context"})
            context = _context_bytes(doc, built, context_limit_s, use_alarm)
        return {"encoded": encoded, "context": context}
    except _Cancelled:
        return {"cancelled": True}
    except _HardTimeout:
        err = PlannerExhausted(
            f"planning overran its time budget of {hard_limit_s:g} s and was stopped",
            reason="hard_time_limit",
            limit_s=hard_limit_s,
            unvisited_cuts=None,
        )
        return {"error": err.to_dict(), "error_class": "PlannerExhausted"}
    except ProuteError as exc:
        return {"error": finite(exc.to_dict()), "error_class": type(exc).__name__}
    except Exception as exc:  # a bug: report it, keep the worker alive
        return {
            "error": {
                "code": "internal_error",
                "message": f"planning failed ({type(exc).__name__})",
            },
            "error_class": None,
            "traceback": traceback.format_exc(),
        }
    finally:
        _current_cancel = None
        if use_alarm:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)


def worker_init(nice: int) -> None:
    """Initializer of a planning process: lower its CPU priority by ``nice``.

    Planning is batch work; /track is interactive. On a machine with few cores the
    event loop must win the CPU when both want it, so workers run niced. Also installs
    the cancel handler for the worker's whole life: a cancel signal that arrives between
    jobs is then ignored instead of killing the process (SIGUSR1's default action).
    """
    signal.signal(CANCEL_SIGNAL, _on_cancel)
    if nice > 0 and hasattr(os, "nice"):
        os.nice(nice)


def ping() -> int:
    """A job used to warm up and probe the pool: loads the compiled kernels, returns the pid.

    The planner runs numba kernels (the RRT's inner steps, :mod:`proute.geometry.fan`);
    loading them here (from numba's disk cache, ~0.2 s; a first compile ~2 s) keeps that
    out of a worker's first plan. Later pings find them loaded (microseconds).
    """
    from proute import rrt, tracking

    rrt.warm_up()
    tracking.warm_up()
    return os.getpid()
