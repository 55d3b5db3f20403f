"""Durable store of plans and plan jobs, shared by every replica that opens the same URL.

Documents are stored as the exact JSON bytes sent with the 201, so GET /plans/{id}
returns them byte-identical; next to each, in the same row but never served, the plan's
tracking context (:meth:`proute.tracking.TrackingContext.to_bytes`, issue 15; NULL for
plans stored before schema version 3). Two backends run the same SQL (:class:`SQLStore`):

- :class:`SQLiteStore` (the embedded default, ``sqlite:///proute.db``): WAL mode with
  ``synchronous=FULL``, so a committed plan or job survives ``kill -9`` and a power loss;
  its jobs are run by this process's worker pool.
- :class:`service.store_pg.PostgresStore` (``postgresql://...``): psycopg 3 with a
  connection pool; several replicas share plans, jobs and the state-signing key, and a job
  queued on one replica may run on another.

The schema is versioned (:data:`MIGRATIONS`, table ``schema_version``): a store applies the
migrations it has not seen, in order, in one transaction, at start.

Job life cycle (API.md, issue 16)::

    queued -> running -> done | failed | cancelled      (queued -> cancelled)

A replica *claims* a queued job with a lease (``owner``, ``attempts``, ``lease_until``) and
renews it with every heartbeat. A job whose lease expired (its replica died) goes back to
``queued`` and is claimed again, at most ``max_attempts`` times in all, then ``failed``
with the reason. Every write of a running job is *fenced* by ``(owner, attempts)``: a
replica that lost its lease can no longer change the job, and the plan of a finished job
is inserted in the same transaction as its ``done``, so no job completes twice.

Leases compare wall-clock times of the replicas (``time.time()``): replicas on different
hosts need clocks that agree to well under the lease (NTP gives milliseconds).
"""

from __future__ import annotations

import abc
import json
import sqlite3
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any, ClassVar

from service.errors import ServiceError

__all__ = [
    "FINAL_STATUSES",
    "MIGRATIONS",
    "ClaimedJob",
    "MemoryStore",
    "PlanStore",
    "SQLStore",
    "SQLiteStore",
    "StoreUnavailable",
]

#: Statuses after which a job never changes again.
FINAL_STATUSES = ("done", "failed", "cancelled")

#: Versioned schema: (version, statements). ``{real}`` and ``{blob}`` are the backend's
#: double-precision and byte-string types. Version 1 is the schema before jobs existed
#: (``IF NOT EXISTS``: files written by earlier builds migrate in place).
MIGRATIONS: tuple[tuple[int, tuple[str, ...]], ...] = (
    (
        1,
        (
            "CREATE TABLE IF NOT EXISTS plans (plan_id TEXT PRIMARY KEY, "
            "created_at {real} NOT NULL, document {blob} NOT NULL)",
            "CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)",
        ),
    ),
    (
        2,
        (
            "CREATE TABLE jobs (job_id TEXT PRIMARY KEY, status TEXT NOT NULL, "
            "request TEXT NOT NULL, hard_limit_s {real} NOT NULL, created {real} NOT NULL, "
            "started {real}, finished {real}, stage TEXT, "
            "progress {real} NOT NULL DEFAULT 0, stages_done TEXT NOT NULL DEFAULT '[]', "
            "plan_id TEXT, error TEXT, attempts INTEGER NOT NULL DEFAULT 0, "
            "max_attempts INTEGER NOT NULL, owner TEXT, lease_until {real}, "
            "cancel_requested INTEGER NOT NULL DEFAULT 0)",
            "CREATE INDEX jobs_status_created ON jobs (status, created)",
            "CREATE INDEX plans_created ON plans (created_at)",
        ),
    ),
    # issue 15: the plan's tracking context (TrackingContext.to_bytes), NULL for plans
    # stored before (their first /track builds it, as every /track did before)
    (3, ("ALTER TABLE plans ADD COLUMN context {blob}",)),
)

_JOB_COLUMNS = (
    "job_id, status, stage, progress, stages_done, plan_id, error, created, started, "
    "finished, attempts, max_attempts, owner, cancel_requested"
)


class StoreUnavailable(ServiceError):
    """The database cannot be reached (503 with ``Retry-After``; the client retries)."""

    default_code = "store_unavailable"
    status_code = 503

    def __init__(self, message: str, *, retry_after_s: int = 2, **details: Any) -> None:
        super().__init__(message, retry_after_s=retry_after_s, **details)
        self.headers = {"Retry-After": str(retry_after_s)}


class ClaimedJob(tuple[str, dict[str, Any], float, int]):
    """``(job_id, request, hard_limit_s, attempt)`` of a job this replica now runs."""

    __slots__ = ()

    @property
    def job_id(self) -> str:
        return self[0]

    @property
    def request(self) -> dict[str, Any]:
        return self[1]

    @property
    def hard_limit_s(self) -> float:
        return self[2]

    @property
    def attempt(self) -> int:
        return self[3]


class PlanStore(abc.ABC):
    """Where plan documents and plan jobs live."""

    # -- plans -----------------------------------------------------------------------
    @abc.abstractmethod
    def get(self, plan_id: str) -> bytes | None:
        """The stored document, or None when there is no such plan."""

    @abc.abstractmethod
    def put(self, plan_id: str, document: bytes, context: bytes | None = None) -> None:
        """Store a new document durably; returns only once it is committed.

        ``context`` is the plan's tracking context
        (:meth:`proute.tracking.TrackingContext.to_bytes`), kept next to the document and
        never served with it (issue 15).
        """

    @abc.abstractmethod
    def get_context(self, plan_id: str) -> bytes | None:
        """The tracking context stored with a plan; None without one (or without the plan)."""

    @abc.abstractmethod
    def list_plans(self, *, limit: int = 100, after: str | None = None) -> list[tuple[str, float]]:
        """``(plan_id, created)`` in ascending id order, at most ``limit``, after ``after``."""

    def list_ids(self, *, limit: int = 100, after: str | None = None) -> list[str]:
        """Plan ids in ascending order, at most ``limit``, strictly after ``after``."""
        return [plan_id for plan_id, _ in self.list_plans(limit=limit, after=after)]

    @abc.abstractmethod
    def delete(self, plan_id: str) -> bool:
        """Delete a plan; False when there was none."""

    @abc.abstractmethod
    def purge(self, before: float) -> tuple[int, int]:
        """Delete plans created and jobs finished before ``before``; (plans, jobs) deleted."""

    @abc.abstractmethod
    def meta_setdefault(self, key: str, make: Callable[[], str]) -> str:
        """The value stored under ``key``, storing ``make()`` first when absent (atomic)."""

    @abc.abstractmethod
    def ping(self) -> None:
        """Raise when the store is unreachable (readiness probe)."""

    # -- jobs ------------------------------------------------------------------------
    @abc.abstractmethod
    def create_job(
        self, job_id: str, request: dict[str, Any], hard_limit_s: float, max_attempts: int
    ) -> None:
        """Queue a job durably (committed on return)."""

    @abc.abstractmethod
    def get_job(self, job_id: str) -> dict[str, Any] | None:
        """The job's row (``stages_done`` and ``error`` decoded), None when unknown."""

    @abc.abstractmethod
    def request_cancel(self, job_id: str) -> dict[str, Any] | None:
        """Cancel a queued job at once, flag a running one; the job after it, or None."""

    @abc.abstractmethod
    def claim_job(self, owner: str, lease_s: float) -> ClaimedJob | None:
        """Requeue or fail expired leases, then claim the oldest queued job (or None)."""

    @abc.abstractmethod
    def heartbeat(
        self,
        job: ClaimedJob,
        owner: str,
        lease_s: float,
        *,
        stage: str | None,
        progress: float,
        stages_done: Sequence[dict[str, Any]],
    ) -> bool | None:
        """Renew the lease and record progress: the cancel flag, or None if the lease is lost."""

    @abc.abstractmethod
    def finish_job(
        self,
        job: ClaimedJob,
        owner: str,
        status: str,
        *,
        stages_done: Sequence[dict[str, Any]] = (),
        plan: tuple[str, bytes] | None = None,
        error: dict[str, Any] | None = None,
        context: bytes | None = None,
    ) -> bool:
        """Make a running job final, with its plan (atomically) or its error.

        ``error`` is ``{"status", "body"}`` of the HTTP error a synchronous POST /plan
        would have answered; ``context`` the plan's tracking context (:meth:`put`). False
        when the lease is lost (another replica owns the job).
        """

    @abc.abstractmethod
    def release_job(self, job: ClaimedJob, owner: str) -> bool:
        """Put a running job back in the queue unrun (shutdown); False if the lease is lost."""

    @abc.abstractmethod
    def queue_counts(self) -> dict[str, int]:
        """``{"queued": n, "running": m}``."""

    def close(self) -> None:  # noqa: B027 - optional hook, nothing to do by default
        """Release resources."""


class SQLStore(PlanStore):
    """:class:`PlanStore` in portable SQL; backends provide transactions and types.

    Statements use ``?`` placeholders (``_execute`` of a backend rewrites them) and only
    syntax SQLite 3.35+ and PostgreSQL 12+ share (``ON CONFLICT DO NOTHING``,
    ``RETURNING``); ``_lock_rows`` is PostgreSQL's ``FOR UPDATE SKIP LOCKED`` (SQLite's
    ``BEGIN IMMEDIATE`` already serialises writers).
    """

    _types: ClassVar[dict[str, str]] = {"real": "REAL", "blob": "BLOB"}
    _lock_rows = ""

    @abc.abstractmethod
    def _transaction(self, write: bool) -> Any:
        """A context manager yielding ``execute(sql, params) -> cursor`` in one transaction."""

    @abc.abstractmethod
    def _binary(self, document: bytes) -> Any:
        """``document`` as the driver's byte-string parameter."""

    def _migrate(self) -> None:
        with self._transaction(True) as execute:
            self._lock_migrations(execute)
            execute(
                "CREATE TABLE IF NOT EXISTS schema_version "
                f"(version INTEGER PRIMARY KEY, applied {self._types['real']} NOT NULL)",
                (),
            )
            row = execute("SELECT MAX(version) FROM schema_version", ()).fetchone()
            current = int(row[0] or 0)
            for version, statements in MIGRATIONS:
                if version <= current:
                    continue
                for statement in statements:
                    execute(statement.format(**self._types), ())
                execute(
                    "INSERT INTO schema_version (version, applied) VALUES (?, ?)",
                    (version, time.time()),
                )

    def _lock_migrations(self, execute: Callable[..., Any]) -> None:
        """Serialise concurrent migrations (replicas starting together)."""

    # -- plans -----------------------------------------------------------------------
    def get(self, plan_id: str) -> bytes | None:
        with self._transaction(False) as execute:
            row = execute("SELECT document FROM plans WHERE plan_id = ?", (plan_id,)).fetchone()
        return None if row is None else bytes(row[0])

    def put(self, plan_id: str, document: bytes, context: bytes | None = None) -> None:
        with self._transaction(True) as execute:
            self._insert_plan(execute, plan_id, document, context)

    def get_context(self, plan_id: str) -> bytes | None:
        with self._transaction(False) as execute:
            row = execute("SELECT context FROM plans WHERE plan_id = ?", (plan_id,)).fetchone()
        return None if row is None or row[0] is None else bytes(row[0])

    def _insert_plan(
        self,
        execute: Callable[..., Any],
        plan_id: str,
        document: bytes,
        context: bytes | None = None,
    ) -> None:
        execute(
            "INSERT INTO plans (plan_id, created_at, document, context) VALUES (?, ?, ?, ?)",
            (
                plan_id,
                time.time(),
                self._binary(document),
                None if context is None else self._binary(context),
            ),
        )

    def list_plans(self, *, limit: int = 100, after: str | None = None) -> list[tuple[str, float]]:
        with self._transaction(False) as execute:
            rows = execute(
                "SELECT plan_id, created_at FROM plans WHERE plan_id > ? ORDER BY plan_id LIMIT ?",
                (after or "", int(limit)),
            ).fetchall()
        return [(str(r[0]), float(r[1])) for r in rows]

    def delete(self, plan_id: str) -> bool:
        with self._transaction(True) as execute:
            return execute("DELETE FROM plans WHERE plan_id = ?", (plan_id,)).rowcount > 0

    def purge(self, before: float) -> tuple[int, int]:
        with self._transaction(True) as execute:
            plans = execute("DELETE FROM plans WHERE created_at < ?", (before,)).rowcount
            jobs = execute(
                "DELETE FROM jobs WHERE finished IS NOT NULL AND finished < ?", (before,)
            ).rowcount
        return int(plans), int(jobs)

    def meta_setdefault(self, key: str, make: Callable[[], str]) -> str:
        with self._transaction(True) as execute:
            # insert-if-absent then read: two processes racing agree on the first writer
            execute(
                "INSERT INTO meta (key, value) VALUES (?, ?) ON CONFLICT DO NOTHING",
                (key, make()),
            )
            row = execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return str(row[0])

    def ping(self) -> None:
        with self._transaction(False) as execute:
            execute("SELECT 1", ()).fetchone()

    # -- jobs ------------------------------------------------------------------------
    def create_job(
        self, job_id: str, request: dict[str, Any], hard_limit_s: float, max_attempts: int
    ) -> None:
        with self._transaction(True) as execute:
            execute(
                "INSERT INTO jobs (job_id, status, request, hard_limit_s, created, max_attempts)"
                " VALUES (?, 'queued', ?, ?, ?, ?)",
                (job_id, json.dumps(request), hard_limit_s, time.time(), max_attempts),
            )

    @staticmethod
    def _job_dict(row: Sequence[Any]) -> dict[str, Any]:
        keys = [k.strip() for k in _JOB_COLUMNS.split(",")]
        job = dict(zip(keys, row, strict=True))
        job["stages_done"] = json.loads(job["stages_done"] or "[]")
        job["error"] = None if job["error"] is None else json.loads(job["error"])
        job["cancel_requested"] = bool(job["cancel_requested"])
        return job

    def get_job(self, job_id: str) -> dict[str, Any] | None:
        with self._transaction(False) as execute:
            row = execute(f"SELECT {_JOB_COLUMNS} FROM jobs WHERE job_id = ?", (job_id,)).fetchone()
        return None if row is None else self._job_dict(row)

    def request_cancel(self, job_id: str) -> dict[str, Any] | None:
        with self._transaction(True) as execute:
            execute(
                "UPDATE jobs SET status = 'cancelled', cancel_requested = 1, finished = ?, "
                "stage = NULL WHERE job_id = ? AND status = 'queued'",
                (time.time(), job_id),
            )
            execute(
                "UPDATE jobs SET cancel_requested = 1 WHERE job_id = ? AND status = 'running'",
                (job_id,),
            )
            row = execute(f"SELECT {_JOB_COLUMNS} FROM jobs WHERE job_id = ?", (job_id,)).fetchone()
        return None if row is None else self._job_dict(row)

    def claim_job(self, owner: str, lease_s: float) -> ClaimedJob | None:
        expired = "status = 'running' AND lease_until < ?"
        with self._transaction(True) as execute:
            now = time.time()  # once in the transaction (waiting for it may take a while)
            # a replica died holding these: cancel, fail (attempts used up) or requeue
            execute(
                "UPDATE jobs SET status = 'cancelled', finished = ?, "
                f"stage = NULL WHERE {expired} AND cancel_requested = 1",
                (now, now),
            )
            error = {
                "status": 500,
                "body": {
                    "detail": {
                        "code": "worker_failed",
                        "message": "the replica running this job stopped answering (its "
                        "lease expired) on every attempt",
                        "reason": "lease_expired",
                    }
                },
            }
            execute(
                "UPDATE jobs SET status = 'failed', finished = ?, stage = NULL, "
                f"error = ? WHERE {expired} AND attempts >= max_attempts",
                (now, json.dumps(error), now),
            )
            execute(f"UPDATE jobs SET status = 'queued', owner = NULL WHERE {expired}", (now,))
            row = execute(
                "SELECT job_id, request, hard_limit_s, attempts FROM jobs "
                f"WHERE status = 'queued' ORDER BY created, job_id LIMIT 1{self._lock_rows}",
                (),
            ).fetchone()
            if row is None:
                return None
            attempt = int(row[3]) + 1
            now = time.time()  # after the row lock: never before the job's ``created``
            execute(
                "UPDATE jobs SET status = 'running', owner = ?, attempts = ?, lease_until = ?, "
                "started = COALESCE(started, ?), stage = 'rrt' WHERE job_id = ?",
                (owner, attempt, now + lease_s, now, row[0]),
            )
        return ClaimedJob((str(row[0]), json.loads(row[1]), float(row[2]), attempt))

    _FENCE = "job_id = ? AND owner = ? AND attempts = ? AND status = 'running'"

    def heartbeat(
        self,
        job: ClaimedJob,
        owner: str,
        lease_s: float,
        *,
        stage: str | None,
        progress: float,
        stages_done: Sequence[dict[str, Any]],
    ) -> bool | None:
        with self._transaction(True) as execute:
            row = execute(
                "UPDATE jobs SET lease_until = ?, stage = ?, stages_done = ?, "
                "progress = CASE WHEN progress > ? THEN progress ELSE ? END "
                f"WHERE {self._FENCE} RETURNING cancel_requested",
                (
                    time.time() + lease_s,
                    stage,
                    json.dumps(list(stages_done)),
                    progress,
                    progress,
                    job.job_id,
                    owner,
                    job.attempt,
                ),
            ).fetchone()
        return None if row is None else bool(row[0])

    def finish_job(
        self,
        job: ClaimedJob,
        owner: str,
        status: str,
        *,
        stages_done: Sequence[dict[str, Any]] = (),
        plan: tuple[str, bytes] | None = None,
        error: dict[str, Any] | None = None,
        context: bytes | None = None,
    ) -> bool:
        if status not in FINAL_STATUSES:
            raise ValueError(f"not a final status: {status!r}")
        with self._transaction(True) as execute:
            changed = execute(
                "UPDATE jobs SET status = ?, finished = ?, stage = NULL, "
                "lease_until = NULL, plan_id = ?, error = ?, stages_done = ?, "
                "progress = CASE WHEN ? = 'done' THEN 1.0 ELSE progress END "
                f"WHERE {self._FENCE}",
                (
                    status,
                    time.time(),
                    None if plan is None else plan[0],
                    None if error is None else json.dumps(error),
                    json.dumps(list(stages_done)),
                    status,
                    job.job_id,
                    owner,
                    job.attempt,
                ),
            ).rowcount
            if changed != 1:
                return False
            if plan is not None:
                # same transaction: the plan exists if and only if its job is done
                self._insert_plan(execute, *plan, context)
        return True

    def release_job(self, job: ClaimedJob, owner: str) -> bool:
        with self._transaction(True) as execute:
            return (
                execute(
                    "UPDATE jobs SET status = 'queued', owner = NULL, lease_until = NULL, "
                    f"attempts = attempts - 1 WHERE {self._FENCE}",
                    (job.job_id, owner, job.attempt),
                ).rowcount
                == 1
            )

    def queue_counts(self) -> dict[str, int]:
        with self._transaction(False) as execute:
            rows = execute(
                "SELECT status, COUNT(*) FROM jobs WHERE status IN ('queued', 'running') "
                "GROUP BY status",
                (),
            ).fetchall()
        counts = {"queued": 0, "running": 0}
        counts.update({str(s): int(n) for s, n in rows})
        return counts


class SQLiteStore(SQLStore):
    """SQLite in WAL mode; one connection guarded by a lock (statements are short).

    Parameters
    ----------
    path
        Database file, or ``":memory:"`` for a throw-away database.
    """

    def __init__(self, path: str) -> None:
        self.path = path
        self._lock = threading.Lock()
        self._conn = sqlite3.connect(path, check_same_thread=False, isolation_level=None)
        with self._lock:
            self._conn.execute("PRAGMA busy_timeout=5000")
            if path != ":memory:":
                self._conn.execute("PRAGMA journal_mode=WAL")
            # FULL: every commit is fsynced, so an acknowledged plan survives kill -9 and
            # power loss alike (NORMAL in WAL mode only survives a process crash).
            self._conn.execute("PRAGMA synchronous=FULL")
        self._migrate()

    @contextmanager
    def _transaction(self, write: bool) -> Iterator[Callable[..., Any]]:
        with self._lock:
            # IMMEDIATE takes the write lock up front: two processes on one file then
            # serialise instead of failing a read-to-write upgrade with SQLITE_BUSY
            self._conn.execute("BEGIN IMMEDIATE" if write else "BEGIN")
            try:
                yield self._conn.execute
                self._conn.execute("COMMIT")
            except BaseException:
                if self._conn.in_transaction:
                    self._conn.execute("ROLLBACK")
                raise

    def _binary(self, document: bytes) -> Any:
        return sqlite3.Binary(document)

    def close(self) -> None:
        with self._lock:
            self._conn.close()


class MemoryStore(SQLiteStore):
    """A throw-away store in this process's memory (tests, ``memory://``)."""

    def __init__(self) -> None:
        super().__init__(":memory:")
