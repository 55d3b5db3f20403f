"""POST /track: one feedback step (Algorithm 4), or the start (Algorithm 3) when state is null.

Stateless: the response's ``state`` is signed (:mod:`service.state`) and the client sends
it back unchanged, so any replica sharing the store (and key) can answer the next step.

``strategy: "game"`` (issue 8) uses the pursuit game's guard policy
(:class:`proute.game.GamePolicy`) of a plan computed with ``game.enabled``: the policy is
built from the plan's ``speeds.game.resolution`` and cached per (plan, guard_speed, dt)
(:func:`service.contexts.game_policy`); ``guard_speed: null`` means the plan's
``speeds.game.v_conservative`` (its v' when that is null). The state is
``{"strategy": "game", "path", "travelled", "wait", "key"}``, signed like the paper's; a
state issued for other parameters (guard_speed, dt) or another strategy is refused with
422 ``invalid_state``, a start whose intruder cell has no safe guard sample with 409
``no_feasible_start``.

Hot path (issue 6: /track >= 2000 requests/s on one worker). The route is declared as a
normal FastAPI route (so ``/openapi.json`` documents ``TrackRequest`` and
``TrackResponse`` as before), but its handler (:class:`_LeanTrackRoute`) first tries a
lean path: a request with ``Content-Type: application/json`` whose raw body validates
with ``TrackRequest.model_validate_json`` is answered without FastAPI's dependency
resolution, JSON decoding, response-model validation and ``jsonable_encoder``: the
result dict is serialised once by ``pydantic_core.to_json`` (the serialiser FastAPI uses
for the response model, NaN and infinities as ``null``), in the response model's field
order. Anything else -- another content type, a body that does not validate, an empty
body -- goes to FastAPI's own handler of the same route with the already-read body, so
every validation error body is the one FastAPI produced before. Library errors raised
on the lean path propagate to the same exception handlers (:mod:`service.errors`).

In front of everything, :class:`LeanTrack` (called by :class:`service.app.ProuteApp`
before FastAPI's middleware stack) answers the same lean requests itself, doing the
request id, ``X-Request-ID`` header and access log of :mod:`service.logs` and checking
the body limit from ``Content-Length``; what it does not take, and any request whose
answer raises (replayed with the already-read body), goes through the whole app
unchanged, so routing, 405s, 413s and every error body stay the app's. The route's own
lean handler still serves requests that reach FastAPI (a mounted app's ``root_path``,
``application/json; charset=...``). Measured on the 40-vertex benchmark plan's recorded
steps (bench/http_load.py): in-process the app costs ~140 us per request in front of the
stack against ~205 us through it, and under wrk at 32 connections the server reaches
3600-3900 requests/s with p99 15.7-16.4 ms (2000 req/s and p99 20-31 ms before the
compiled kernels of :mod:`proute.geometry.fan` and :mod:`proute.tracking` and this path).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Coroutine
from types import ModuleType
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Request, Response
from fastapi.routing import APIRoute
from pydantic import ValidationError
from pydantic_core import to_json
from starlette.requests import ClientDisconnect
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from proute.document import finite
from proute.errors import InvalidOption, InvalidState, NoFeasibleStart, OutsidePolygon
from service.contexts import ContextCache, game_policy
from service.deps import get_cache, get_signer
from service.logs import REQUEST_ID_KEY, log_access, request_id, reset_request_id, set_request_id
from service.schemas import ErrorResponse, TrackRequest, TrackResponse
from service.state import StateSigner

__all__ = ["LeanTrack", "router"]

_ERRORS: dict[int | str, dict[str, Any]] = {
    code: {"model": ErrorResponse} for code in (404, 409, 413, 422)
}

_TRACKING: ModuleType | None = None


def _tracking_module() -> ModuleType:
    """``proute.tracking``, imported on the first call.

    Lazy on purpose: the import costs about a second (scipy's csgraph, the compiled
    kernels' module) that importing the app need not pay; once imported it is kept here,
    so the hot path does not consult the import machinery again.
    """
    global _TRACKING
    if _TRACKING is None:
        from proute import tracking

        _TRACKING = tracking
    return _TRACKING


async def _track(body: TrackRequest, cache: ContextCache, signer: StateSigner) -> dict[str, Any]:
    """The response body of one /track request (both paths of the route).

    Key order: TrackResponse's fields, then the extras (``start_rule``, game fields).
    """
    entry = await cache.get(body.plan_id, with_context=False)  # 404 first
    if body.strategy == "game":
        return await _track_game(body, entry.document, cache, signer)
    if entry.document.get("holes"):
        # issue 19: Algorithms 3 and 4 are the paper's, for simple polygons only
        raise InvalidOption(
            f"plan {body.plan_id} is of a polygon with holes: the paper's tracking "
            '(Algorithms 3 and 4) is defined for simple polygons only; use strategy "game" '
            "(the pursuit game's policy, whose speed the plan certifies)",
            code="holes_need_game_strategy",
            field="strategy",
        )
    library_state = None if body.state is None else signer.verify(body.plan_id, body.state)
    tracking = _tracking_module()
    if entry.context is None:
        entry = await cache.get(body.plan_id, with_context=True)
    if library_state is None:
        step = tracking.start_tracking(entry.context, body.intruder, guard_speed=body.guard_speed)
    else:
        step = tracking.track_step(
            entry.context, library_state, body.intruder, dt=body.dt, guard_speed=body.guard_speed
        )
    # No `finite` pass: guard and target are points of the route (convex combinations of
    # finite vertices), t is checked in [0, 1] and the intruder finite by the library;
    # the serialiser writes any non-finite float as null regardless.
    out = step.to_dict()
    out["state"] = signer.sign(body.plan_id, out["state"])
    return out


async def _answer(body: TrackRequest, state: Any) -> bytes:
    """The 200 body of a lean request: :func:`_track` serialised by ``to_json``.

    ``state`` is the app's (context cache and state signer). Both lean paths use it.
    """
    return to_json(await _track(body, state.cache, state.signer), inf_nan_mode="null")


class _LeanTrackRoute(APIRoute):
    """The /track route: the lean path of the module docstring, else FastAPI's handler."""

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        framework = super().get_route_handler()

        async def handler(request: Request) -> Response:
            content_type = None
            for name, value in request.scope["headers"]:
                if name == b"content-type":
                    content_type = value
                    break
            if content_type != b"application/json":
                return await framework(request)
            raw = await request.body()  # cached on the request for the fallback
            try:
                body = TrackRequest.model_validate_json(raw)
            except ValidationError:
                return await framework(request)  # FastAPI's own 422 body
            payload = await _answer(body, request.app.state)
            return Response(payload, media_type="application/json")

        return handler


class LeanTrack:
    """The lean path of POST /track, in front of the whole app (:class:`service.app.ProuteApp`).

    It takes ``POST`` on the exact path ``/track`` with no ``root_path``, ``Content-Type:
    application/json`` and a ``Content-Length`` within the body limit (no
    ``Transfer-Encoding``); everything else goes to ``downstream`` (the app's middleware
    stack) untouched, before any byte is read. For what it takes it does the outer
    middleware's work itself, with the same functions (:mod:`service.logs`: the request
    id in a context variable and the ``X-Request-ID`` header, the access log line) and
    answers 200 with the bytes and headers :class:`_LeanTrackRoute` gives (the same
    ``_track`` and ``to_json``; ``content-length``, ``content-type``, then
    ``x-request-id``, as Starlette's ``Response`` and the request-id middleware write
    them).

    Any exception while computing the answer (a body that does not validate, an unknown
    plan, a tampered state, a bug) sends the request, with the already-read body, through
    ``downstream`` instead: a step is a pure function of the request, so the app answers it
    again from scratch with FastAPI's validation and the service's exception handlers,
    and every error body, status and log line is the one the app gives. Errors cost two
    attempts; answers cost none of the middleware layers (each with its ``send`` wrapper)
    and FastAPI's router.

    Why: measured in-process (ASGI calls, no sockets, the 1600 recorded steps of the
    40-vertex benchmark plan, three alternating passes each in one process) the whole app
    cost 140-146 us per request (mean) through this path and 205-210 us through the stack
    (the route's own lean handler behind the middleware).

    Parameters
    ----------
    app
        The FastAPI app (its ``state`` holds the context cache and the state signer).
    downstream
        The app's own ASGI entry (what answers everything else).
    limit
        The request body limit in bytes (read per request).
    """

    def __init__(self, app: Any, downstream: ASGIApp, limit: Callable[[], int]) -> None:
        self.app = app
        self.downstream = downstream
        self.limit = limit

    def takes(self, scope: Scope) -> bool:
        """Whether the request is one the lean path answers (before reading the body)."""
        if (
            scope["type"] != "http"
            or scope["path"] != "/track"
            or scope["method"] != "POST"
            or scope.get("root_path")
        ):
            return False
        content_type = length = None
        for name, value in scope["headers"]:
            if name == b"content-type":
                if content_type is not None:
                    return False
                content_type = value
            elif name == b"content-length":
                if length is not None:
                    return False
                length = value
            elif name == b"transfer-encoding":
                return False
        if content_type != b"application/json" or length is None or not length.isdigit():
            return False
        return int(length) <= self.limit()

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if not self.takes(scope):
            await self.downstream(scope, receive, send)
            return
        start = time.perf_counter()
        try:
            raw = await _read_body(receive)
        except ClientDisconnect:
            return  # the client left before its body arrived: nobody to answer
        rid = request_id(scope)
        scope[REQUEST_ID_KEY] = rid  # a replayed request keeps it
        token = set_request_id(rid)
        try:
            payload = await _answer(TrackRequest.model_validate_json(raw), self.app.state)
        except Exception:
            reset_request_id(token)
            # the app answers it again, with its own validation, handlers and request id
            await self.downstream(scope, _replay(raw, receive), send)
            return
        try:
            await send(
                {
                    "type": "http.response.start",
                    "status": 200,
                    "headers": [
                        (b"content-length", str(len(payload)).encode("latin-1")),
                        (b"content-type", b"application/json"),
                        (b"x-request-id", rid.encode("latin-1")),
                    ],
                }
            )
            await send({"type": "http.response.body", "body": payload})
            log_access(scope, 200, start)
        finally:
            reset_request_id(token)


async def _read_body(receive: Receive) -> bytes:
    """The whole request body, as Starlette's ``Request.body`` reads it."""
    chunks: list[bytes] = []
    while True:
        message = await receive()
        if message["type"] == "http.request":
            chunk = message.get("body", b"")
            if chunk:
                chunks.append(chunk)
            if not message.get("more_body", False):
                return b"".join(chunks)
        elif message["type"] == "http.disconnect":
            raise ClientDisconnect()


def _replay(raw: bytes, receive: Receive) -> Receive:
    """A ``receive`` that gives the already-read body once, then the server's."""
    sent = False

    async def replay() -> Message:
        nonlocal sent
        if sent:
            return await receive()
        sent = True
        return {"type": "http.request", "body": raw, "more_body": False}

    return replay


router = APIRouter(tags=["track"], route_class=_LeanTrackRoute)


@router.post("/track", response_model=TrackResponse, responses=_ERRORS, summary="One tracking step")
async def track(
    body: TrackRequest,
    cache: Annotated[ContextCache, Depends(get_cache)],
    signer: Annotated[StateSigner, Depends(get_signer)],
) -> dict[str, Any]:
    """Start tracking (``state: null``) or advance the guard by one step of ``dt``."""
    return await _track(body, cache, signer)


def _game_speed(body: TrackRequest, document: dict[str, Any]) -> float:
    if body.guard_speed is not None:
        return float(body.guard_speed)
    speeds = document.get("speeds", {})
    for value in (speeds.get("game", {}).get("v_conservative"), speeds.get("v_prime")):
        if value is not None:
            return float(value)
    raise InvalidOption(
        'strategy "game" needs a guard_speed: this plan has no finite certified game speed '
        "and no finite v'",
        field="guard_speed",
    )


async def _track_game(
    body: TrackRequest, document: dict[str, Any], cache: ContextCache, signer: StateSigner
) -> dict[str, Any]:
    """One step (or the start) of the pursuit game's guard policy (module docstring)."""
    if document.get("speeds", {}).get("game") is None:
        raise InvalidOption(
            f'strategy "game" needs a plan computed with game.enabled; plan '
            f"{body.plan_id} has no game data",
            code="no_game_data",
            field="strategy",
        )
    speed = _game_speed(body, document)
    library_state = None if body.state is None else signer.verify(body.plan_id, body.state)
    policy = await game_policy(cache, body.plan_id, document, speed, body.dt)
    env = policy.grid.env
    x = [float(v) for v in body.intruder]
    if not env.contains_point(x):
        raise OutsidePolygon(f"intruder {x} is not in the polygon", field="intruder")
    move = None
    if library_state is None:
        try:
            state = policy.initial_state(x)
        except InvalidState as exc:
            hint = ""
            if policy.speed_factor > 1.0 + 1e-9:
                # dt does not divide the game's step: decisions come every k dt < T, so
                # the guard covers less per decision than the grid's speed assumed
                hint = (
                    f"; at dt {body.dt:g} the game's step is not a multiple of dt, so the "
                    f"guard needs {policy.speed_factor:.6g} x the plan's game speed (or a "
                    f"dt dividing tau = {policy.grid.tau:.6g})"
                )
            raise NoFeasibleStart(
                f"no safe guard sample of the game policy for this intruder start "
                f"(guard_speed {speed:g}, dt {body.dt:g}): {exc.message}{hint}",
                constraint="game_safe_set",
            ) from None
    else:
        state, move = policy.advance(library_state, x)
    guard = policy.position(state)
    path = state["path"]
    total = policy.walk_length(path)
    target = policy.grid.samples[path[-1]]
    out = {
        "guard": [float(guard[0]), float(guard[1])],
        "visible": bool(env.sees(guard, x)),
        "target": [float(target[0]), float(target[1])],
        "reached": bool(float(state["travelled"]) >= total - 1e-12),
        "active_pair": None,
        "state": signer.sign(body.plan_id, state),
        "strategy": "game",
        "guard_speed": speed,
        "guaranteed": policy.guaranteed,
        "decision": None if move is None else move.reason,
    }
    return finite(out)
