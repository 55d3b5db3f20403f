"""Service settings from ``PROUTE_*`` environment variables (pydantic-settings).

Settings are never built at import time: routes and the app factory get them through
:func:`get_settings` (cached), which tests replace with ``app.dependency_overrides`` or by
passing a :class:`Settings` to :func:`service.app.create_app`.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Literal

from pydantic import Field, SecretStr, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

__all__ = ["Settings", "get_settings"]


class Settings(BaseSettings):
    """Everything an operator can set (environment variables ``PROUTE_<FIELD>``).

    Attributes
    ----------
    store_url
        ``sqlite:///relative.db``, ``sqlite:////absolute.db``, ``sqlite://`` (throw-away,
        in memory), ``memory://``, or ``postgresql://user@host:port/db`` (several replicas
        share plans, jobs and the state key; ``?options=-csearch_path%3DSCHEMA`` picks a
        schema).
    workers
        Planning processes.
    queue_size
        Plans that may wait for a free worker; beyond ``workers + queue_size`` plans in
        the system, POST /plan answers 503 with ``Retry-After``.
    max_vertices
        Largest polygon accepted (413 beyond).
    max_body_bytes
        Largest request body accepted (413 beyond, rejected before it is read).
    max_plan_seconds
        Ceiling on a plan's total time budget (``rrt.time_limit_s`` plus
        ``refine.time_limit_s`` when refining); a request asking for more is refused.
    plan_grace_s
        Slack added to a plan's own time limits before the worker interrupts it.
    track_context_s
        Seconds a planning worker may spend, after the plan, building the plan's tracking
        context, which is stored with it so that no server process builds it on its
        first /track (issue 15: 221-244 s per process at 400 vertices before). A context
        that takes longer is not stored (the first /track of each process builds it).
        0 turns the stored contexts off.
    retry_after_s
        The ``Retry-After`` value of a 503.
    worker_nice
        Niceness of the planning processes (they yield the CPU to /track). Default 19,
        the lowest priority: planning is batch work and still takes every idle cycle,
        while /track is latency-bound (with 4 plans in flight on 2 cores, /track's p99
        rose 3.5-3.7x over idle at 19 against 4.2-4.4x at 10, tests/service).
    track_cache_size
        Plans whose tracking precomputation is kept in memory (LRU).
    track_cache_bytes
        Memory those plans may hold together (LRU by bytes, measured per entry by
        ``service.contexts.approx_bytes``); default 512 MiB.
    state_secret
        HMAC key for tracking states. Unset: a random key created once and kept in the
        plan store, so restarts and replicas sharing the store accept each other's states.
    job_lease_s
        Lease of a claimed plan job; a replica silent this long (killed, frozen, cut off
        from the database) loses the job to another replica. Renewed every
        ``job_heartbeat_s``, so it only has to outlast a stall, not a plan.
    job_heartbeat_s
        Period of lease renewal, progress writes and cancel checks of a running job.
    job_poll_s
        Period of queue polls while idle: a job queued on another replica starts within it.
    job_max_attempts
        Runs of one job at most (a new one after each expired lease), then ``failed``.
    plan_max_age_s
        Plans created and jobs finished longer ago are deleted (unset: kept forever).
    keep_alive_s
        Seconds an idle keep-alive connection stays open (uvicorn's
        ``timeout_keep_alive``).
    body_timeout_s
        Seconds a request body may take to arrive, from the first read (408 beyond):
        a stalled upload does not hold a connection and a worker slot for minutes.
    max_connections
        Concurrent connections and requests uvicorn serves before answering 503
        (``limit_concurrency``), so idle or slow clients cannot exhaust memory.
    shutdown_grace_s
        Seconds uvicorn lets in-flight requests finish after SIGTERM; waiting plans are
        answered 503 ``shutting_down`` at once (``service.workers.drain_all``).
    state_max_age_s
        Tracking states issued longer ago are refused (422 ``state_expired``); every
        /track answer carries a fresh one (service/state.py).
    log_level
        ``DEBUG``, ``INFO``, ``WARNING`` or ``ERROR``.
    event_loop
        ``uvloop`` (default, as the service issue asks) or ``asyncio`` for ``proute
        serve``. Under uvloop a connection's next request sometimes waits two rounds of
        the loop (measured with a raw asyncio client at 32 connections: p99 of the
        requests run between two of one connection 61 with uvloop, 31 with asyncio; why
        is not known: uvloop writes a response at once when libuv's queue is empty, so
        it is not write batching). bench/http_load.py, wrk, 32 connections, real steps, one run
        each on a quiet machine (after the compiled tracking kernels): 40-vertex plan
        uvloop 3921 req/s p50 7.9 ms p99 15.8 ms, asyncio 3640 req/s, 8.6 ms, 12.3 ms;
        200-vertex plan uvloop 2646 req/s, 11.9 ms, 22.5 ms, asyncio 2598 req/s, 12.1 ms,
        17.7 ms. uvloop has the throughput, asyncio the tail.
    """

    model_config = SettingsConfigDict(env_prefix="PROUTE_", extra="ignore")

    store_url: str = "sqlite:///proute.db"
    workers: int = Field(default=2, ge=1, le=64)
    queue_size: int = Field(default=16, ge=0, le=10_000)
    max_vertices: int = Field(default=5000, ge=3, le=1_000_000)
    max_body_bytes: int = Field(default=1_048_576, ge=1024, le=1_073_741_824)
    max_plan_seconds: float = Field(default=300.0, gt=0, le=86_400)
    plan_grace_s: float = Field(default=5.0, ge=0, le=3600)
    track_context_s: float = Field(default=120.0, ge=0, le=3600)
    retry_after_s: int = Field(default=5, ge=1, le=3600)
    worker_nice: int = Field(default=19, ge=0, le=19)
    track_cache_size: int = Field(default=128, ge=1, le=100_000)
    track_cache_bytes: int = Field(default=512 * 1024 * 1024, ge=1024 * 1024, le=2**40)
    keep_alive_s: int = Field(default=5, ge=1, le=3600)
    body_timeout_s: float = Field(default=30.0, gt=0, le=3600)
    max_connections: int = Field(default=1000, ge=1, le=1_000_000)
    shutdown_grace_s: int = Field(default=10, ge=0, le=3600)
    state_secret: SecretStr | None = None
    job_lease_s: float = Field(default=10.0, ge=1.0, le=3600)
    job_heartbeat_s: float = Field(default=0.25, ge=0.05, le=60)
    job_poll_s: float = Field(default=0.25, ge=0.05, le=60)
    job_max_attempts: int = Field(default=3, ge=1, le=100)
    plan_max_age_s: float | None = Field(default=None, gt=0, le=10 * 365 * 86_400)
    state_max_age_s: float = Field(default=3600.0, gt=0, le=30 * 86_400)
    log_level: Literal["DEBUG", "INFO", "WARNING", "ERROR"] = "INFO"
    event_loop: Literal["uvloop", "asyncio"] = "uvloop"

    @field_validator("log_level", mode="before")
    @classmethod
    def _upper(cls, value: object) -> object:
        return value.upper() if isinstance(value, str) else value

    @field_validator("store_url")
    @classmethod
    def _known_scheme(cls, value: str) -> str:
        schemes = ("sqlite://", "postgresql://", "postgres://")
        if not (value.startswith(schemes) or value == "memory://"):
            raise ValueError(
                "PROUTE_STORE_URL must be sqlite:///FILE, sqlite://, memory:// or "
                f"postgresql://USER@HOST:PORT/DB, got {value!r}"
            )
        return value

    @model_validator(mode="after")
    def _lease_outlasts_heartbeat(self) -> Settings:
        if self.job_lease_s < 4 * self.job_heartbeat_s:
            raise ValueError(
                f"PROUTE_JOB_LEASE_S ({self.job_lease_s:g}) must be at least 4 heartbeats "
                f"(PROUTE_JOB_HEARTBEAT_S = {self.job_heartbeat_s:g})"
            )
        return self


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    """The process's settings, read from the environment once (a FastAPI dependency)."""
    return Settings()
