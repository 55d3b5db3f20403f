"""Shared FastAPI dependencies: settings, store, planning pool, context cache, signer.

The getters are ``async def`` on purpose: FastAPI runs a plain ``def`` dependency in the
thread pool, i.e. two thread hand-offs per /track request; measured in-process (with the
cached tracking check of the router) the request went from about 920 to 560 us. They only
read ``app.state`` (no I/O), so running them on the event loop is safe.
"""

from __future__ import annotations

from fastapi import Request

from service.contexts import ContextCache
from service.jobs import JobRunner
from service.settings import Settings, get_settings
from service.state import StateSigner
from service.store import PlanStore
from service.workers import PlanningPool

__all__ = [
    "get_cache",
    "get_pool",
    "get_runner",
    "get_settings",
    "get_signer",
    "get_store",
    "resolve_settings",
]


def resolve_settings(app: object) -> Settings:
    """The app's settings: a test override of :func:`get_settings`, else the environment."""
    overrides = getattr(app, "dependency_overrides", {})
    factory = overrides.get(get_settings, get_settings)
    return factory()


async def get_store(request: Request) -> PlanStore:
    """The plan store opened at startup."""
    return request.app.state.store


async def get_pool(request: Request) -> PlanningPool:
    """The planning process pool started at startup."""
    return request.app.state.pool


async def get_cache(request: Request) -> ContextCache:
    """The tracking-context LRU."""
    return request.app.state.cache


async def get_signer(request: Request) -> StateSigner:
    """The tracking-state signer."""
    return request.app.state.signer


async def get_runner(request: Request) -> JobRunner:
    """This replica's job-queue consumer."""
    return request.app.state.runner
