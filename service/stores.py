"""Which store a ``PROUTE_STORE_URL`` names (issue 16).

Its own module, above both implementations: :mod:`service.store` (the interface, SQLite,
memory) and :mod:`service.store_pg` (PostgreSQL), which imports the first; putting the
factory in either made a cycle (tests/test_import_graph.py).
"""

from __future__ import annotations

import os

from service.store import MemoryStore, PlanStore, SQLiteStore

__all__ = ["open_store"]


def open_store(url: str) -> PlanStore:
    """The store named by ``PROUTE_STORE_URL``.

    ``sqlite:///rel.db`` is relative to the working directory, ``sqlite:////abs.db``
    absolute; ``sqlite://`` is an in-memory SQLite database and ``memory://`` a
    :class:`MemoryStore`; ``postgresql://user@host:port/db`` (or ``postgres://``) a
    :class:`service.store_pg.PostgresStore`.
    """
    # psycopg is imported only for a PostgreSQL URL: a SQLite deployment never loads it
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
    if url.startswith(("postgresql://", "postgres://")):
        from service.store_pg import PostgresStore

        return PostgresStore(url)
    raise ValueError(f"unsupported PROUTE_STORE_URL {url!r}")
