"""Durable plan store behind a small interface (get, put, list ids).

Documents are stored as the exact JSON bytes sent with the 201, so GET /plans/{id}
returns them byte-identical. :class:`SQLiteStore` (the default) commits in WAL mode with
``synchronous=FULL`` before POST /plan answers, so a plan survives ``kill -9`` and a
power loss. A PostgreSQL store for several replicas would implement the same
:class:`PlanStore` interface (including :meth:`PlanStore.meta_setdefault`, used for the
shared state-signing key).
"""

from __future__ import annotations

import abc
import os
import sqlite3
import threading
import time
from collections.abc import Callable

__all__ = ["MemoryStore", "PlanStore", "SQLiteStore", "open_store"]


class PlanStore(abc.ABC):
    """Where plan documents live."""

    @abc.abstractmethod
    def get(self, plan_id: str) -> bytes | None:
        """The stored document, or None when there is no such plan."""

    @abc.abstractmethod
    def put(self, plan_id: str, document: bytes) -> None:
        """Store a new document durably; returns only once it is committed."""

    @abc.abstractmethod
    def list_ids(self, *, limit: int = 100, after: str | None = None) -> list[str]:
        """Plan ids in ascending order, at most ``limit``, strictly after ``after``."""

    @abc.abstractmethod
    def meta_setdefault(self, key: str, make: Callable[[], str]) -> str:
        """The value stored under ``key``, storing ``make()`` first when absent (atomic)."""

    @abc.abstractmethod
    def ping(self) -> None:
        """Raise when the store is unreachable (readiness probe)."""

    def close(self) -> None:  # noqa: B027 - optional hook, nothing to do by default
        """Release resources."""


class MemoryStore(PlanStore):
    """A throw-away store in this process's memory (tests, ``memory://``)."""

    def __init__(self) -> None:
        self._plans: dict[str, bytes] = {}
        self._meta: dict[str, str] = {}
        self._lock = threading.Lock()

    def get(self, plan_id: str) -> bytes | None:
        return self._plans.get(plan_id)

    def put(self, plan_id: str, document: bytes) -> None:
        with self._lock:
            if plan_id in self._plans:
                raise KeyError(f"plan {plan_id} exists")
            self._plans[plan_id] = bytes(document)

    def list_ids(self, *, limit: int = 100, after: str | None = None) -> list[str]:
        ids = sorted(k for k in self._plans if after is None or k > after)
        return ids[:limit]

    def meta_setdefault(self, key: str, make: Callable[[], str]) -> str:
        with self._lock:
            if key not in self._meta:
                self._meta[key] = make()
            return self._meta[key]

    def ping(self) -> None:
        return None


class SQLiteStore(PlanStore):
    """SQLite in WAL mode; one connection guarded by a lock (calls are short).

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
            self._conn.execute(
                "CREATE TABLE IF NOT EXISTS plans (plan_id TEXT PRIMARY KEY, "
                "created_at REAL NOT NULL, document BLOB NOT NULL)"
            )
            self._conn.execute(
                "CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)"
            )

    def get(self, plan_id: str) -> bytes | None:
        with self._lock:
            row = self._conn.execute(
                "SELECT document FROM plans WHERE plan_id = ?", (plan_id,)
            ).fetchone()
        return None if row is None else bytes(row[0])

    def put(self, plan_id: str, document: bytes) -> None:
        with self._lock:
            # autocommit mode: the INSERT is its own transaction, committed on return
            self._conn.execute(
                "INSERT INTO plans (plan_id, created_at, document) VALUES (?, ?, ?)",
                (plan_id, time.time(), sqlite3.Binary(document)),
            )

    def list_ids(self, *, limit: int = 100, after: str | None = None) -> list[str]:
        with self._lock:
            rows = self._conn.execute(
                "SELECT plan_id FROM plans WHERE plan_id > ? ORDER BY plan_id LIMIT ?",
                (after or "", int(limit)),
            ).fetchall()
        return [r[0] for r in rows]

    def meta_setdefault(self, key: str, make: Callable[[], str]) -> str:
        with self._lock:
            # INSERT OR IGNORE then SELECT: two processes racing agree on the first writer
            self._conn.execute(
                "INSERT OR IGNORE INTO meta (key, value) VALUES (?, ?)", (key, make())
            )
            row = self._conn.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return str(row[0])

    def ping(self) -> None:
        with self._lock:
            self._conn.execute("SELECT 1").fetchone()

    def close(self) -> None:
        with self._lock:
            self._conn.close()


def open_store(url: str) -> PlanStore:
    """The store named by ``PROUTE_STORE_URL``.

    ``sqlite:///rel.db`` is relative to the working directory, ``sqlite:////abs.db``
    absolute; ``sqlite://`` is an in-memory SQLite database and ``memory://`` a
    :class:`MemoryStore`.
    """
    if url == "memory://":
        return MemoryStore()
    if url in ("sqlite://", "sqlite:///:memory:"):
        return SQLiteStore(":memory:")
    if url.startswith("sqlite:///"):
        path = url[len("sqlite:///") :]
        directory = os.path.dirname(path)
        if directory and not os.path.isdir(directory):
            raise ValueError(f"PROUTE_STORE_URL: directory {directory!r} does not exist")
        return SQLiteStore(path)
    raise ValueError(f"unsupported PROUTE_STORE_URL {url!r}")
