"""In-process tests: worker pool recovery, store, state signing, app via ASGI transport."""

from __future__ import annotations

import asyncio
import os
import time
from pathlib import Path

import httpx
import pytest
from svc_helpers import SQUARE

from proute.errors import InvalidState
from service.app import create_app
from service.errors import QueueFull, WorkerFailed
from service.settings import Settings
from service.state import StateSigner
from service.store import MemoryStore, SQLiteStore
from service.stores import open_store
from service.workers import PlanningPool


def test_crash_fails_only_its_own_request() -> None:
    async def scenario() -> None:
        pool = PlanningPool(2, 4, hang_grace_s=20)
        try:
            await pool.warm_up()
            crash = pool.run(os._exit, 3, hard_limit_s=10)
            fine = [pool.run(pow, 2, k, hard_limit_s=10) for k in range(4)]
            results = await asyncio.gather(crash, *fine, return_exceptions=True)
            assert isinstance(results[0], WorkerFailed)
            assert results[0].code == "worker_failed"
            assert results[1:] == [1, 2, 4, 8]
            assert await pool.run(pow, 3, 2, hard_limit_s=10) == 9  # recovered
            assert pool.healthy()
        finally:
            pool.close()

    asyncio.run(scenario())


def test_queue_full_then_hung_worker_is_replaced() -> None:
    async def scenario() -> None:
        pool = PlanningPool(1, 0, retry_after_s=7, hang_grace_s=0.5)
        try:
            await pool.warm_up()
            slow = asyncio.ensure_future(pool.run(time.sleep, 30, hard_limit_s=0.2))
            await asyncio.sleep(0)
            with pytest.raises(QueueFull) as info:
                await pool.run(pow, 2, 2, hard_limit_s=1)
            assert info.value.headers == {"Retry-After": "7"}
            with pytest.raises(WorkerFailed):
                await slow
            assert await pool.run(pow, 2, 5, hard_limit_s=10) == 32
        finally:
            pool.close()

    asyncio.run(scenario())


@pytest.mark.parametrize("kind", ["memory", "sqlite"])
def test_store_roundtrip(kind: str, tmp_path: Path) -> None:
    store = MemoryStore() if kind == "memory" else SQLiteStore(str(tmp_path / "s.db"))
    store.put("p_b", b'{"x":1}')
    store.put("p_a", b'{"x":2}')
    assert store.get("p_b") == b'{"x":1}'
    assert store.get("p_zz") is None
    assert store.list_ids() == ["p_a", "p_b"]
    assert store.list_ids(after="p_a", limit=5) == ["p_b"]
    first = store.meta_setdefault("k", lambda: "one")
    assert store.meta_setdefault("k", lambda: "two") == first == "one"
    store.ping()
    store.close()


def test_sqlite_store_is_shared_between_connections(tmp_path: Path) -> None:
    path = str(tmp_path / "shared.db")
    a, b = SQLiteStore(path), SQLiteStore(path)
    a.put("p_1", b"{}")
    assert b.get("p_1") == b"{}"
    assert a.meta_setdefault("key", lambda: "a") == b.meta_setdefault("key", lambda: "b")
    a.close()
    b.close()


def test_open_store_urls(tmp_path: Path) -> None:
    assert isinstance(open_store("memory://"), MemoryStore)
    assert isinstance(open_store("sqlite://"), SQLiteStore)
    assert isinstance(open_store(f"sqlite:///{tmp_path}/x.db"), SQLiteStore)
    with pytest.raises(ValueError):
        open_store("sqlite:///no/such/dir/x.db")


def test_state_signing() -> None:
    signer = StateSigner(b"k" * 32)
    state = {"edge": 3, "t": 0.1 + 0.2, "intruder": [1e-300, 2.5]}
    envelope = signer.sign("p_1", state)
    assert signer.verify("p_1", envelope) == state
    with pytest.raises(InvalidState):
        signer.verify("p_2", envelope)
    with pytest.raises(InvalidState):
        StateSigner(b"z" * 32).verify("p_1", envelope)
    payload, mac = envelope["token"].split(".")
    forged = {"v": 1, "token": payload[:-2] + "AA." + mac}
    with pytest.raises(InvalidState):
        signer.verify("p_1", forged)
    with pytest.raises(InvalidState):
        signer.verify("p_1", {"v": 2, "token": envelope["token"]})


def test_settings_from_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PROUTE_WORKERS", "3")
    monkeypatch.setenv("PROUTE_LOG_LEVEL", "debug")
    monkeypatch.setenv("PROUTE_STATE_SECRET", "s" * 20)
    settings = Settings()
    assert settings.workers == 3
    assert settings.log_level == "DEBUG"
    assert settings.max_vertices == 5000
    assert settings.store_url == "sqlite:///proute.db"
    monkeypatch.setenv("PROUTE_STORE_URL", "mysql://x")
    with pytest.raises(ValueError):
        Settings()


def test_in_process_app() -> None:
    async def scenario() -> None:
        settings = Settings(store_url="memory://", workers=1, max_body_bytes=4096, max_vertices=50)
        app = create_app(settings)
        async with app.router.lifespan_context(app):
            transport = httpx.ASGITransport(app=app)
            async with httpx.AsyncClient(transport=transport, base_url="http://test") as c:
                created = await c.post("/plan", json={"polygon": SQUARE, "seed": 2})
                assert created.status_code == 201, created.text
                again = await c.get(created.headers["location"])
                assert again.content == created.content
                big = await c.post("/plan", content=b"[" * 5000)
                assert big.status_code == 413
                assert big.json()["detail"]["code"] == "body_too_large"
                many = [[float(k), float(k % 2)] for k in range(60)]
                over = await c.post("/plan", json={"polygon": many})
                assert over.status_code == 413
                assert over.json()["detail"] == {
                    "code": "too_many_vertices",
                    "message": "the polygon has 60 vertices; the limit is 50",
                    "count": 60,
                    "limit": 50,
                }

    asyncio.run(scenario())


def test_with_plan_id_gives_the_bytes_of_encoding_with_the_id() -> None:
    from proute.document import encode_document
    from service.planning import with_plan_id

    for doc in ({}, {"a": 1}, {"route": {"vertices": [[0.5, 1e-300]]}, "b": None, "c": "é"}):
        assert with_plan_id("p_0f", encode_document(doc)) == encode_document(
            {"plan_id": "p_0f", **doc}
        )


def test_event_loop_setting_is_validated(monkeypatch: pytest.MonkeyPatch) -> None:
    from pydantic import ValidationError

    from service.settings import Settings

    assert Settings().event_loop == "uvloop"  # the service issue's choice
    monkeypatch.setenv("PROUTE_EVENT_LOOP", "asyncio")
    assert Settings().event_loop == "asyncio"
    monkeypatch.setenv("PROUTE_EVENT_LOOP", "trio")
    with pytest.raises(ValidationError):
        Settings()
