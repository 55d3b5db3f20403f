"""The FastAPI app factory (``create_app``) and the module-level ``app`` for uvicorn.

``create_app(settings)`` builds the app without touching the environment; the store,
the planning pool, the context cache and the state signer are opened at startup
(lifespan) from the given settings, or from :func:`service.settings.get_settings`.
"""

from __future__ import annotations

import logging
import secrets
import shutil
import tempfile
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse
from starlette.concurrency import run_in_threadpool

from proute import __version__
from service.apidocs import install_api_docs
from service.contexts import ContextCache
from service.deps import resolve_settings
from service.errors import install_error_handlers
from service.jobs import JobRunner
from service.logs import RequestIdMiddleware
from service.middleware import BodyLimitMiddleware
from service.routers import jobs, plans, track, viewer
from service.settings import Settings, get_settings
from service.state import StateSigner
from service.stores import open_store
from service.workers import PlanningPool

__all__ = ["ProuteApp", "app", "create_app"]

logger = logging.getLogger("proute.service")


def _signing_key(settings: Settings, store: Any) -> bytes:
    if settings.state_secret is not None:
        return settings.state_secret.get_secret_value().encode()
    return bytes.fromhex(store.meta_setdefault("state_secret", lambda: secrets.token_hex(32)))


class ProuteApp(FastAPI):
    """FastAPI with the lean POST /track path in front of its middleware stack.

    ``lean`` (a :class:`service.routers.track.LeanTrack`, set by :func:`create_app`)
    sees every HTTP request first and answers the lean /track ones itself; everything
    else, and every /track request while FastAPI's native OpenTelemetry is enabled (so
    that spans and metrics stay complete), goes through ``FastAPI.__call__`` unchanged.
    """

    lean: track.LeanTrack | None = None

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        lean = self.lean
        own_limit = getattr(self, "max_body_size", None)  # FastAPI's (unset here)
        if lean is None or scope["type"] != "http" or own_limit is not None:
            await super().__call__(scope, receive, send)
            return
        telemetry = getattr(self, "_native_telemetry", None)
        if telemetry is not None and telemetry.enabled():
            await super().__call__(scope, receive, send)
            return
        scope["app"] = self
        await lean(scope, receive, send)

    async def _stack(self, scope: Any, receive: Any, send: Any) -> None:
        await super().__call__(scope, receive, send)


def create_app(settings: Settings | None = None) -> ProuteApp:
    """Build the service.

    Parameters
    ----------
    settings
        The settings to use; None reads them from the environment at startup (through
        the cached :func:`get_settings`).

    Returns
    -------
    ProuteApp
    """

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        resolved = resolve_settings(app)
        app.state.settings = resolved
        store = open_store(resolved.store_url)
        pool = PlanningPool(
            resolved.workers,
            resolved.queue_size,
            retry_after_s=resolved.retry_after_s,
            nice=resolved.worker_nice,
        )
        app.state.store = store
        app.state.pool = pool
        app.state.cache = ContextCache(
            store, resolved.track_cache_size, max_bytes=resolved.track_cache_bytes
        )
        app.state.signer = StateSigner(
            _signing_key(resolved, store), max_age_s=resolved.state_max_age_s
        )
        # progress and cancel files of the plans running in this process (jobs.LocalRun)
        app.state.workdir = tempfile.mkdtemp(prefix="proute-jobs-")
        runner = JobRunner(
            store,
            pool,
            app.state.workdir,
            slots=resolved.workers,
            lease_s=resolved.job_lease_s,
            heartbeat_s=resolved.job_heartbeat_s,
            poll_s=resolved.job_poll_s,
            max_age_s=resolved.plan_max_age_s,
            context_limit_s=resolved.track_context_s,
        )
        app.state.runner = runner
        try:
            await pool.warm_up()
            # the step's compiled kernels, before the first /track (numba's cache
            # makes this a load after the first start on a machine)
            await run_in_threadpool(track._tracking_module().warm_up)
            runner.start()
            logger.info(
                "proute service ready",
                extra={"workers": resolved.workers, "store": resolved.store_url.split("://")[0]},
            )
            yield
        finally:
            await runner.close()
            pool.close()
            store.close()
            shutil.rmtree(app.state.workdir, ignore_errors=True)

    app = ProuteApp(
        title="proute",
        version=__version__,
        summary="p-routes: a guard's route keeping line-of-sight with an intruder in a polygon",
        lifespan=lifespan,
        docs_url=None,  # /docs and /redoc without a CDN: service.apidocs
        redoc_url=None,
    )
    install_api_docs(app)
    if settings is not None:
        app.dependency_overrides[get_settings] = lambda: settings

    def body_limit() -> int:
        value = getattr(app.state, "settings", None)
        return (value or resolve_settings(app)).max_body_bytes

    def body_timeout() -> float:
        value = getattr(app.state, "settings", None)
        return (value or resolve_settings(app)).body_timeout_s

    install_error_handlers(app)
    app.include_router(plans.router)
    app.include_router(jobs.router)
    app.include_router(track.router)
    app.include_router(viewer.router)
    # Outermost last: the request id wraps everything, including 413s. The lean /track
    # path sits in front of all of it and does their work itself (ProuteApp, LeanTrack).
    app.add_middleware(BodyLimitMiddleware, limit=body_limit, timeout=body_timeout)
    app.add_middleware(RequestIdMiddleware)
    app.lean = track.LeanTrack(app, app._stack, body_limit)

    @app.get("/healthz", tags=["operations"], summary="Liveness")
    async def healthz() -> dict[str, str]:
        """The process answers."""
        return {"status": "ok"}

    @app.get("/readyz", tags=["operations"], summary="Readiness")
    async def readyz(request: Request) -> JSONResponse:
        """Store reachable and planning workers up (503 otherwise); the job queue's counts.

        ``queue``: jobs ``queued`` and ``running`` in the whole store (every replica),
        and ``running_here`` on this one.
        """
        state = request.app.state
        checks: dict[str, Any] = {}
        try:
            checks["queue"] = await run_in_threadpool(state.store.queue_counts)
            checks["store"] = "ok"
        except Exception as exc:  # any store failure means "not ready"
            checks["store"] = f"error: {type(exc).__name__}"
            checks["queue"] = None
        checks["queue_running_here"] = state.runner.running
        checks["workers"] = "ok" if state.pool.healthy() else "down"
        ready = checks["store"] == "ok" and checks["workers"] == "ok"
        return JSONResponse(
            {"status": "ready" if ready else "not_ready", **checks},
            status_code=200 if ready else 503,
            headers=None if ready else {"Retry-After": str(state.settings.retry_after_s)},
        )

    return app


#: For ``uvicorn service.app:app``; settings are read from the environment at startup.
app = create_app()
