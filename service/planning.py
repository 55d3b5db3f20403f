"""The composition run for one POST /plan (in a worker process) and by ``proute plan``.

request dict -> plan document dict (API.md, without ``plan_id``)::

    validate -> proute.pipeline.plan -> optim.refine (when enabled and present)
             -> guard start (Algorithm 3, when intruder_start is given) -> document

Dependency direction: service -> optim -> proute. The refiner, tracking and the pursuit
game are looked up at call time, so this module works before they land and picks them up
once they do.
"""

from __future__ import annotations

import importlib
import json
import os
import signal
import threading
import time
import traceback
from collections.abc import Callable, Mapping
from types import FrameType, ModuleType
from typing import Any, ClassVar

from proute.document import encode_document, finish_document, finite
from proute.errors import OutsidePolygon, PlannerExhausted, ProuteError
from service.schemas import PlanRequest

__all__ = [
    "CANCEL_SIGNAL",
    "ProgressReport",
    "encode_document",
    "finite",
    "plan_document",
    "run_plan_job",
]

#: Sent by the server to a planning worker whose job was cancelled (issue 16).
CANCEL_SIGNAL = signal.SIGUSR1

#: Share of the plan's ``time_limit_s`` that Algorithm 1 may use unless ``rrt.time_limit_s``
#: overrides it (issue 15). Without a tree there is no route at all, so it gets the
#: largest share; the pair tables always complete and the refiner takes what is left.
RRT_SHARE = 0.5


def _optional_module(name: str) -> ModuleType | None:
    """Import an optional module; None when it has not landed yet (only that case)."""
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        if exc.name is not None and (name == exc.name or name.startswith(exc.name + ".")):
            return None
        raise  # the module exists but one of ITS imports is missing: a real bug


def _refiner() -> Callable[..., Any] | None:
    """``optim.refine`` (the function), or None while the refiner has not landed."""
    optim = _optional_module("optim")
    refine = getattr(optim, "refine", None) if optim is not None else None
    if refine is None:
        refine = getattr(_optional_module("optim.refine"), "refine", None)
    if isinstance(refine, ModuleType):  # ``optim.refine`` is the module, not re-exported
        refine = getattr(refine, "refine", None)
    return refine if callable(refine) else None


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


def _guard_start(doc: dict[str, Any], start: list[float]) -> None:
    """Fill ``guard_start`` (and ``guard_start_reason``) of ``doc`` by Algorithm 3."""
    tracking = _optional_module("proute.tracking")
    if tracking is None:
        doc["guard_start"] = None
        doc["guard_start_reason"] = "tracking_unavailable: proute.tracking has not landed yet"
        return
    ctx = tracking.TrackingContext.from_document(doc)
    try:
        step = tracking.start_tracking(ctx, start)
    except ProuteError as exc:
        if exc.code != "no_feasible_start":
            raise
        doc["guard_start"] = None
        doc["guard_start_reason"] = exc.message
        return
    doc["guard_start"] = step.to_dict()["guard"]


class ProgressReport:
    """Turns the pipeline's and the refiner's callbacks into a job's progress (issue 16).

    Each report is ``{"stage", "progress", "stages_done"}``: the stage now running (the
    names of the plan document's ``stages``, then ``"game"`` and ``"guard_start"``), the
    share of the work done in [0, 1] (monotone; 1 only when the job is done, which the
    job's owner records) and ``[{"name", "seconds", "v_prime"}]`` of the finished stages.

    The share is a fixed weight per stage, because the stages' costs are not known in
    advance: without refinement the RRT usually dominates (rrt 0.6, pruned 0.75,
    simplified 0.9); with it the refiner's budget does (rrt 0.25, pruned 0.3, simplified
    0.4, then 0.4 to 0.9 by the refiner's own share of its budget per outer iteration).

    Parameters
    ----------
    sink
        Receives every report (a file write in a worker, a progress bar in the CLI).
    refine, game
        Whether those stages will run.
    """

    _WEIGHTS: ClassVar[dict[bool, dict[str, float]]] = {
        False: {"rrt": 0.6, "pruned": 0.75, "simplified": 0.9, "refined": 0.9},
        True: {"rrt": 0.25, "pruned": 0.3, "simplified": 0.4, "refined": 0.9},
    }
    _NEXT: ClassVar[dict[str, str]] = {
        "rrt": "simplified",
        "pruned": "simplified",
        "simplified": "refined",
    }

    def __init__(self, sink: Callable[[dict[str, Any]], None], *, refine: bool, game: bool) -> None:
        self._sink = sink
        self._weights = self._WEIGHTS[refine]
        self._refine, self._game = refine, game
        self.stage = "rrt"
        self.progress = 0.0
        self.stages_done: list[dict[str, Any]] = []

    def _emit(self, stage: str, progress: float) -> None:
        self.stage = stage
        self.progress = max(self.progress, min(progress, 0.99))
        self._sink(
            {"stage": stage, "progress": self.progress, "stages_done": list(self.stages_done)}
        )

    def on_stage(self, stage: Any) -> None:
        """Callback of :func:`proute.pipeline.plan` (a finished ``Stage``)."""
        v = float(stage.v_prime)
        self.stages_done.append(
            {"name": stage.name, "seconds": float(stage.seconds), "v_prime": finite(v)}
        )
        following = self._NEXT.get(stage.name, "finish")
        if following == "refined" and not self._refine:
            following = "game" if self._game else "finish"
        self._emit(following, self._weights.get(stage.name, self.progress))

    def on_refine(self, share: float) -> None:
        """Callback of ``optim.refine``: its share of the budget used after an iteration."""
        lo, hi = self._weights["simplified"], self._weights["refined"]
        self._emit("refined", lo + (hi - lo) * min(max(share, 0.0), 1.0))

    def on_step(self, stage: str, progress: float) -> None:
        """A later step of the service's composition (``game``, ``guard_start``)."""
        self._emit(stage, progress)


def plan_document(
    request: Mapping[str, Any] | PlanRequest,
    *,
    progress: Callable[[dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """Run one plan request end to end.

    Parameters
    ----------
    request
        A :class:`~service.schemas.PlanRequest` or its dict form.
    progress
        Receives the reports of a :class:`ProgressReport` as the plan advances; an
        exception it raises stops the plan (a cancelled job).

    Returns
    -------
    dict
        The plan document of API.md without ``plan_id`` (finite JSON values).

    Raises
    ------
    ProuteError
        InvalidPolygon, InvalidOption, OutsidePolygon, PlannerExhausted (client input).
    """
    from proute.geometry import Environment

    started = time.perf_counter()
    req = request if isinstance(request, PlanRequest) else PlanRequest.model_validate(request)
    budget = req.time_budget_s()

    def left() -> float:
        return budget - (time.perf_counter() - started)

    env = Environment(req.geometry())
    if req.intruder_start is not None and not env.contains_point(req.intruder_start):
        raise OutsidePolygon(
            f"intruder_start {req.intruder_start} is not in the polygon",
            field="intruder_start",
            point=req.intruder_start,
        )
    from proute.pipeline import plan as run_pipeline

    # optim.refine comes from the refiner engineer; until it lands the plan stops at
    # the simplified stage (API.md: no "refined" stage then). Not faked here.
    refine = _refiner() if req.refine.enabled else None
    report = ProgressReport(
        progress or (lambda _: None), refine=refine is not None, game=req.game.enabled
    )
    footprint = {"robot_radius": req.robot_radius} if req.robot_radius > 0 else {}
    rrt = req.rrt.model_dump()
    if "time_limit_s" not in req.rrt.model_fields_set and not req.legacy_budget():
        rrt["time_limit_s"] = RRT_SHARE * budget
    result = run_pipeline(
        env,
        seed=req.seed,
        intruder_speed=req.intruder_speed,
        rrt=rrt,
        time_limit_s=max(left(), 1e-3),
        progress=report.on_stage,
        **footprint,
    )
    if refine is not None:
        # the refiner gets what is left of the plan's budget (its own limit, when the
        # request gives one, is an override capped by that); with nothing left it
        # reports a budget_exhausted stage holding the simplified route
        limit = max(left(), 0.0)
        if "time_limit_s" in req.refine.model_fields_set:
            limit = min(limit, req.refine.time_limit_s)
        result = refine(
            result,
            slide_representatives=req.refine.slide_representatives,
            max_iterations=req.refine.max_iterations,
            time_limit_s=limit,
            seed=req.seed if req.seed is not None else result.seed,
            progress=report.on_refine,
        )
        report.on_stage(result.stages[-1])
    if req.game.enabled:
        # issue 8: the pursuit game's minimum speed of the final route, as speeds.game
        from proute.game import attach_game

        report.on_step("game", report.progress)
        result = attach_game(result, resolution=req.game.resolution)
    doc = finite(result.to_dict())
    if req.intruder_start is not None:
        report.on_step("guard_start", max(report.progress, 0.95))
        _guard_start(doc, list(req.intruder_start))
    # issue 17: summary and warnings added, stage trees only on request (proute.document)
    return finish_document(doc, ring=req.ring(), include=req.include)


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

    def __call__(self, report: dict[str, Any]) -> None:
        if os.path.exists(self.cancel_path):
            raise _Cancelled
        tmp = f"{self.path}.{os.getpid()}.tmp"
        with open(tmp, "w") as fh:
            json.dump({"pid": os.getpid(), "time": time.time(), **finite(report)}, fh)
        os.replace(tmp, self.path)


def run_plan_job(
    request: dict[str, Any], hard_limit_s: float, files: tuple[str, str] | None = None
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

    Returns
    -------
    dict
        ``{"encoded": bytes}`` (:func:`encode_document` of the plan document, without
        ``plan_id``; :func:`with_plan_id` adds it) or ``{"error": {...}, "error_class":
        name}``; an unexpected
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
        return {"encoded": encode_document(plan_document(request, progress=sink))}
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
