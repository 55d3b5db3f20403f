"""POST /track: one feedback step (Algorithm 4), or the start (Algorithm 3) when state is null.

Stateless: the response's ``state`` is signed (:mod:`service.state`) and the client sends
it back unchanged, so any replica sharing the store (and key) can answer the next step.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends

from proute.errors import InvalidOption
from service.contexts import ContextCache
from service.deps import get_cache, get_signer
from service.errors import NotImplementedYet
from service.planning import finite
from service.schemas import ErrorResponse, TrackRequest, TrackResponse
from service.state import StateSigner

__all__ = ["router"]

router = APIRouter(tags=["track"])

_ERRORS: dict[int | str, dict[str, Any]] = {
    code: {"model": ErrorResponse} for code in (404, 409, 413, 422, 501)
}


def _tracking_available() -> bool:
    from service.planning import _optional_module

    return _optional_module("proute.tracking") is not None


@router.post("/track", response_model=TrackResponse, responses=_ERRORS, summary="One tracking step")
async def track(
    body: TrackRequest,
    cache: Annotated[ContextCache, Depends(get_cache)],
    signer: Annotated[StateSigner, Depends(get_signer)],
) -> dict[str, Any]:
    """Start tracking (``state: null``) or advance the guard by one step of ``dt``."""
    entry = await cache.get(body.plan_id, with_context=False)  # 404 first
    if body.strategy == "game":
        if entry.document.get("speeds", {}).get("game") is None:
            raise InvalidOption(
                f'strategy "game" needs a plan computed with game.enabled; plan '
                f"{body.plan_id} has no game data",
                code="no_game_data",
                field="strategy",
            )
        # Extension point for the pursuit-game engineer: the game policy's step goes here.
        raise InvalidOption(
            'strategy "game" has not landed in this build yet',
            code="game_unavailable",
            field="strategy",
        )
    library_state = None if body.state is None else signer.verify(body.plan_id, body.state)
    if not _tracking_available():
        raise NotImplementedYet("tracking (proute.tracking) has not landed in this build yet")
    entry = await cache.get(body.plan_id, with_context=True)

    from proute import tracking

    if library_state is None:
        step = tracking.start_tracking(entry.context, body.intruder, guard_speed=body.guard_speed)
    else:
        step = tracking.track_step(
            entry.context, library_state, body.intruder, dt=body.dt, guard_speed=body.guard_speed
        )
    out = finite(step.to_dict())
    out["state"] = signer.sign(body.plan_id, out["state"])
    return out
