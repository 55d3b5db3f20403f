"""Fixtures of the service tests: a real uvicorn server in a subprocess.

The server (see :class:`svc_helpers.LiveServer`) runs ``proute serve`` (uvicorn with
uvloop and httptools, the app factory) on 127.0.0.1 on a free port with a temporary
SQLite store; it is ready once /readyz answers (a bounded poll) and is killed afterwards.
"""

from __future__ import annotations

from collections.abc import Iterator

import httpx
import pytest
from svc_helpers import LiveServer, pg_schema, pg_unavailable, running_server


@pytest.fixture(scope="module")
def live_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    """A real server on a fresh SQLite store, shared by a test module."""
    with running_server(tmp_path_factory.mktemp("store") / "proute.db") as server:
        yield server


@pytest.fixture(scope="module")
def client(live_server: LiveServer) -> Iterator[httpx.Client]:
    with live_server.client() as c:
        yield c


@pytest.fixture(params=["sqlite", "postgresql"])
def store_url(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[str]:
    """A fresh store URL of each backend: a new SQLite file, or a new PostgreSQL schema
    (skipped, saying why, where no PostgreSQL answers)."""
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path_factory.mktemp('store') / 'proute.db'}"
        return
    reason = pg_unavailable()
    if reason is not None:
        pytest.skip(reason)
    with pg_schema() as url:
        yield url


@pytest.fixture
def pg_url() -> Iterator[str]:
    """A fresh PostgreSQL schema's store URL (skipped, saying why, where none answers)."""
    reason = pg_unavailable()
    if reason is not None:
        pytest.skip(reason)
    with pg_schema() as url:
        yield url


@pytest.fixture
def frozen_state_clock(monkeypatch: pytest.MonkeyPatch) -> float:
    """Freeze the tracking states' issue time (service.state) of in-process apps.

    Two answers to the same /track step then carry the same signed state, so tests can
    compare them byte for byte across a second boundary.
    """
    import service.state

    frozen = 1_800_000_000.0
    monkeypatch.setattr(service.state, "_now", lambda: frozen)
    return frozen
