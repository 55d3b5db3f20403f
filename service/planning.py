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
import math
import signal
import threading
import traceback
from collections.abc import Callable, Mapping
from types import FrameType, ModuleType
from typing import Any

from proute.errors import OutsidePolygon, PlannerExhausted, ProuteError
from service.schemas import PlanRequest

__all__ = ["encode_document", "finite", "plan_document", "run_plan_job"]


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


def finite(value: Any) -> Any:
    """A JSON-ready copy of ``value`` with NaN and infinities replaced by None."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite(v) for v in value]
    if hasattr(value, "tolist"):
        return finite(value.tolist())
    return value


def encode_document(doc: Mapping[str, Any]) -> bytes:
    """The stored and served bytes of a document (compact, strictly finite JSON)."""
    return json.dumps(finite(dict(doc)), separators=(",", ":"), allow_nan=False).encode()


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


def plan_document(request: Mapping[str, Any] | PlanRequest) -> dict[str, Any]:
    """Run one plan request end to end.

    Parameters
    ----------
    request
        A :class:`~service.schemas.PlanRequest` or its dict form.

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

    req = request if isinstance(request, PlanRequest) else PlanRequest.model_validate(request)
    polygon = req.polygon.model_dump() if hasattr(req.polygon, "model_dump") else req.polygon
    env = Environment(polygon)
    if req.intruder_start is not None and not env.contains_point(req.intruder_start):
        raise OutsidePolygon(
            f"intruder_start {req.intruder_start} is not in the polygon",
            field="intruder_start",
            point=req.intruder_start,
        )
    from proute.pipeline import plan as run_pipeline

    result = run_pipeline(
        env, seed=req.seed, intruder_speed=req.intruder_speed, rrt=req.rrt.model_dump()
    )
    if req.refine.enabled:
        # optim.refine comes from the refiner engineer; until it lands the plan stops at
        # the simplified stage (API.md: no "refined" stage then). Not faked here.
        refine = _refiner()
        if refine is not None:
            result = refine(
                result,
                slide_representatives=req.refine.slide_representatives,
                max_iterations=req.refine.max_iterations,
                time_limit_s=req.refine.time_limit_s,
                seed=req.seed if req.seed is not None else result.seed,
            )
    if req.game.enabled:
        # issue 8: the pursuit game's minimum speed of the final route, as speeds.game
        from proute.game import attach_game

        result = attach_game(result, resolution=req.game.resolution)
    doc = finite(result.to_dict())
    if req.intruder_start is not None:
        _guard_start(doc, list(req.intruder_start))
    return doc


class _HardTimeout(BaseException):
    """Raised by SIGALRM in a worker whose plan overran its hard limit."""


def _on_alarm(signum: int, frame: FrameType | None) -> None:
    raise _HardTimeout


def run_plan_job(request: dict[str, Any], hard_limit_s: float) -> dict[str, Any]:
    """Worker entry point: never raises for client input, returns a picklable result.

    Parameters
    ----------
    request
        ``PlanRequest.model_dump()``.
    hard_limit_s
        Wall-clock ceiling; past it the plan is interrupted (SIGALRM) and reported as
        ``planner_exhausted`` with ``reason = "hard_time_limit"``.

    Returns
    -------
    dict
        ``{"encoded": bytes}`` (:func:`encode_document` of the plan document, without
        ``plan_id``; :func:`with_plan_id` adds it) or ``{"error": {...}, "error_class":
        name}``; an unexpected
        exception (a bug) adds ``"traceback"`` for the server log (never sent to clients).
    """
    use_alarm = threading.current_thread() is threading.main_thread() and hasattr(
        signal, "setitimer"
    )
    previous = signal.getsignal(signal.SIGALRM) if use_alarm else None
    try:
        if use_alarm:  # armed inside the try: a short limit may fire before the next line
            signal.signal(signal.SIGALRM, _on_alarm)
            signal.setitimer(signal.ITIMER_REAL, hard_limit_s)
        # encoded here, in the worker: unpickling a large dict and encoding it as JSON in
        # the server process would hold the GIL and stall the event loop (/track) for
        # milliseconds per plan; a bytes object crosses the pipe as one copy
        return {"encoded": encode_document(plan_document(request))}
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
        if use_alarm:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)


def worker_init(nice: int) -> None:
    """Initializer of a planning process: lower its CPU priority by ``nice``.

    Planning is batch work; /track is interactive. On a machine with few cores the
    event loop must win the CPU when both want it, so workers run niced.
    """
    import os

    if nice > 0 and hasattr(os, "nice"):
        os.nice(nice)


def ping() -> int:
    """A job used to warm up and probe the pool: loads the compiled kernels, returns the pid.

    The planner runs numba kernels (the RRT's inner steps, :mod:`proute.geometry.fan`);
    loading them here (from numba's disk cache, ~0.2 s; a first compile ~2 s) keeps that
    out of a worker's first plan. Later pings find them loaded (microseconds).
    """
    import os

    from proute import rrt, tracking

    rrt.warm_up()
    tracking.warm_up()
    return os.getpid()
