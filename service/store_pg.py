"""PostgreSQL store for several replicas (``PROUTE_STORE_URL=postgresql://...``; issue 16).

The SQL is :class:`service.store.SQLStore`'s (shared with SQLite); this module adds the
connection pool, PostgreSQL's types, row locks and the mapping of "database unreachable"
to :class:`~service.store.StoreUnavailable` (503 with ``Retry-After``).

- psycopg 3 with psycopg-pool: a small pool of autocommit connections, each transaction
  explicit (``conn.transaction()``). ``check=ConnectionPool.check_connection`` tests a
  connection before it is lent, so after a PostgreSQL restart the dead connections are
  replaced instead of failing one request each; while the server is down a request
  waits at most ``timeout_s`` for a connection and then answers 503.
- Claims lock the candidate row with ``FOR UPDATE SKIP LOCKED``: replicas claiming at the
  same moment take different jobs and never wait on each other.
- Migrations hold ``pg_advisory_xact_lock`` so replicas starting together migrate once.
- A schema other than ``public`` is chosen in the URL, as libpq does:
  ``postgresql://host/db?options=-csearch_path%3Dmy_schema`` (the tests use one schema
  per run).

Why not a queue library (procrastinate): it is PostgreSQL-only, and the same job API must
run on the embedded SQLite store; its workers run tasks in their own process, while ours
must run in the service's niced planning pool next to the synchronous POST /plan, report
progress per stage and stop within a second on DELETE. Those needs are what the ~150
lines of leases, heartbeats and fenced completion in ``SQLStore`` do; a library would
still need all of them around it.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, ClassVar

import psycopg
from psycopg_pool import ConnectionPool, PoolTimeout

from service.store import SQLStore, StoreUnavailable

__all__ = ["PostgresStore"]

logger = logging.getLogger("proute.store")

#: Advisory lock key of schema migrations ("proute" in ASCII).
_MIGRATION_LOCK = 0x70726F757465


class PostgresStore(SQLStore):
    """Plans and jobs in PostgreSQL, shared by every replica with the same URL.

    Parameters
    ----------
    url
        libpq connection URI (``postgresql://user@host:port/db?options=...``).
    pool_size
        Most connections this process opens.
    timeout_s
        Longest wait for a connection (and for a new connection to be made); past it the
        request answers 503 ``store_unavailable``.
    start_timeout_s
        How long the store keeps trying to reach the database at start (migrations).
    """

    _types: ClassVar[dict[str, str]] = {"real": "DOUBLE PRECISION", "blob": "BYTEA"}
    _lock_rows = " FOR UPDATE SKIP LOCKED"

    def __init__(
        self,
        url: str,
        *,
        pool_size: int = 8,
        timeout_s: float = 3.0,
        start_timeout_s: float = 30.0,
    ) -> None:
        self.url = url
        self.timeout_s = timeout_s
        self._pool = ConnectionPool(
            url,
            min_size=1,
            max_size=pool_size,
            timeout=timeout_s,
            kwargs={"autocommit": True, "connect_timeout": max(int(timeout_s), 1)},
            check=ConnectionPool.check_connection,
            open=False,
            name="proute-store",
        )
        self._pool.open(wait=False)
        deadline = time.monotonic() + start_timeout_s
        while True:
            try:
                self._migrate()
                break
            except StoreUnavailable:
                if time.monotonic() > deadline:
                    self._pool.close()
                    raise
                logger.warning("PostgreSQL not reachable yet; retrying", extra={"url": url})
                time.sleep(1.0)

    @contextmanager
    def _transaction(self, write: bool) -> Iterator[Callable[..., Any]]:
        try:
            with self._pool.connection() as conn, conn.transaction():
                cursor = conn.cursor()

                def execute(sql: str, params: tuple[Any, ...]) -> Any:
                    return cursor.execute(sql.replace("?", "%s"), params)

                yield execute
        except (psycopg.OperationalError, PoolTimeout) as exc:
            raise StoreUnavailable(
                f"the PostgreSQL store is unreachable ({type(exc).__name__}); retry later"
            ) from exc

    def _binary(self, document: bytes) -> Any:
        return document

    def _lock_migrations(self, execute: Callable[..., Any]) -> None:
        execute("SELECT pg_advisory_xact_lock(?)", (_MIGRATION_LOCK,))

    def close(self) -> None:
        self._pool.close()
