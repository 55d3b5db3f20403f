"""A plan's tracking context is built in the planning worker and stored with it (issue 15).

The first POST /track of a server process on a stored plan loads the context from the
bytes stored next to the document instead of computing the pair paths, regions, cores
and reach vectors again: counted by wrapping :func:`proute.tracking.stored.precompute`
(the build's costly part) in the test process, which is the server process of these
in-process apps (the planning worker is another process). Both store backends; a second
app on the same database stands for a restart or another replica. Plans stored without
the bytes (before the migration, or with ``track_context_s = 0``) and bytes that do not
fit still answer, by building the context as before.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Iterator
from typing import Any

import httpx
import pytest

from proute.tracking import stored
from service import store as store_module
from service.app import create_app
from service.settings import Settings
from service.stores import open_store
from tests.scenes import SCENES

#: A plan request that plans in about a second (no refinement).
REQUEST = {"polygon": SCENES["comb"], "seed": 1, "refine": {"enabled": False}}

#: Intruder positions of a short /track run in the comb, steps under v_I dt = 1: down the
#: first tooth, along the base, up the second tooth.
INTRUDER = [
    [0.5, 4.0], [0.5, 3.5], [0.5, 3.0], [0.5, 2.5], [0.5, 2.0], [0.5, 1.5], [1.0, 1.2],
    [1.5, 1.0], [2.0, 1.0], [2.5, 1.2], [3.0, 1.5], [3.5, 2.0], [3.5, 3.0], [3.5, 4.0],
]  # fmt: skip


@pytest.fixture
def builds(monkeypatch: pytest.MonkeyPatch) -> Iterator[list[int]]:
    """Every call of the context build's costly part in this process, counted."""
    calls: list[int] = []
    original = stored.precompute

    def counted(*args: Any, **kwargs: Any) -> Any:
        calls.append(1)
        return original(*args, **kwargs)

    monkeypatch.setattr(stored, "precompute", counted)
    yield calls


async def _track_run(client: httpx.AsyncClient, plan_id: str) -> list[dict[str, Any]]:
    """The answers to :data:`INTRUDER` from a fresh start, without their signed states."""
    answers, state = [], None
    for x in INTRUDER:
        body = {"plan_id": plan_id, "intruder": x, "dt": 1.0, "state": state}
        response = await client.post("/track", json=body)
        assert response.status_code == 200, response.text
        answer = response.json()
        state = answer.pop("state")
        answers.append(answer)
    return answers


def _app(store_url: str, **settings: Any) -> Any:
    return create_app(Settings(store_url=store_url, workers=1, **settings))


async def _in_app(app: Any, scenario: Any) -> Any:
    async with app.router.lifespan_context(app):
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://test") as client:
            return await scenario(app, client)


def test_first_track_of_a_stored_plan_builds_nothing(
    store_url: str, builds: list[int], frozen_state_clock: float
) -> None:
    async def plan_and_track(app: Any, client: httpx.AsyncClient) -> tuple[str, list[dict]]:
        response = await client.post("/plan", json=REQUEST)
        assert response.status_code == 201, response.text
        plan_id = response.json()["plan_id"]
        blob = app.state.store.get_context(plan_id)
        assert blob is not None  # built by the worker, stored with the plan
        # the served document is the stored one, without the context's bytes
        served = await client.get(f"/plans/{plan_id}")
        assert served.content == response.content
        assert "context" not in served.json()
        answers = await _track_run(client, plan_id)
        assert builds == []  # this server process computed nothing
        # the same document stored without the bytes (as before issue 15): built once,
        # and the same answers
        app.state.store.put("p_without", response.content.replace(plan_id.encode(), b"p_without"))
        assert await _track_run(client, "p_without") == answers
        assert len(builds) == 1
        return plan_id, answers

    plan_id, answers = asyncio.run(_in_app(_app(store_url), plan_and_track))

    async def restarted(app: Any, client: httpx.AsyncClient) -> None:
        # a new app (a restart, another replica) on the same database
        assert await _track_run(client, plan_id) == answers
        assert len(builds) == 1  # still only p_without's build

    asyncio.run(_in_app(_app(store_url), restarted))


def test_async_job_stores_the_context_too(store_url: str, builds: list[int]) -> None:
    async def scenario(app: Any, client: httpx.AsyncClient) -> None:
        response = await client.post("/plan", json=REQUEST, headers={"Prefer": "respond-async"})
        assert response.status_code == 202, response.text
        job_url = response.headers["location"]
        for _ in range(600):  # bounded: 60 s of 0.1 s polls
            job = (await client.get(job_url)).json()
            if job["status"] in ("done", "failed", "cancelled"):
                break
            await asyncio.sleep(0.1)
        assert job["status"] == "done", job
        plan_id = job["plan_id"]
        assert app.state.store.get_context(plan_id) is not None
        await _track_run(client, plan_id)
        assert builds == []

    asyncio.run(_in_app(_app(store_url), scenario))


def test_no_stored_context_when_turned_off(builds: list[int], tmp_path: Any) -> None:
    async def scenario(app: Any, client: httpx.AsyncClient) -> None:
        response = await client.post("/plan", json=REQUEST)
        assert response.status_code == 201, response.text
        plan_id = response.json()["plan_id"]
        assert app.state.store.get_context(plan_id) is None
        await _track_run(client, plan_id)
        assert len(builds) == 1  # built on the first /track, as before issue 15

    url = f"sqlite:///{tmp_path / 'proute.db'}"
    asyncio.run(_in_app(_app(url, track_context_s=0.0), scenario))


def test_stored_bytes_that_do_not_fit_are_rebuilt(
    builds: list[int], tmp_path: Any, caplog: pytest.LogCaptureFixture
) -> None:
    async def scenario(app: Any, client: httpx.AsyncClient) -> None:
        response = await client.post("/plan", json=REQUEST)
        plan_id = response.json()["plan_id"]
        good = await _track_run(client, plan_id)
        app.state.store.put("p_bad", response.content.replace(plan_id.encode(), b"p_bad"), b"junk")
        with caplog.at_level(logging.WARNING, logger="proute.track"):
            assert await _track_run(client, "p_bad") == good
        assert len(builds) == 1
        assert "stored tracking context not used" in caplog.text

    url = f"sqlite:///{tmp_path / 'proute.db'}"
    asyncio.run(_in_app(_app(url), scenario))


def test_store_keeps_the_context_next_to_the_document(store_url: str) -> None:
    store = open_store(store_url)
    try:
        store.put("p_a", b'{"plan_id":"p_a"}', b"\x00context\xff")
        store.put("p_b", b'{"plan_id":"p_b"}')
        assert store.get("p_a") == b'{"plan_id":"p_a"}'  # the document alone
        assert store.get_context("p_a") == b"\x00context\xff"
        assert store.get_context("p_b") is None
        assert store.get_context("p_missing") is None
        store.create_job("j_1", {"x": 1}, 10.0, 3)
        job = store.claim_job("me", 10.0)
        assert job is not None
        assert store.finish_job(job, "me", "done", plan=("p_c", b"{}"), context=b"ctx")
        assert store.get_context("p_c") == b"ctx"
        assert store.delete("p_a")
        assert store.get_context("p_a") is None
    finally:
        store.close()


def test_migration_keeps_the_plans_stored_before(
    store_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    # a database as the previous build left it: schema version 2, no context column
    monkeypatch.setattr(store_module, "MIGRATIONS", store_module.MIGRATIONS[:2])
    old = open_store(store_url)
    try:
        with old._transaction(True) as execute:  # the previous build's INSERT
            execute(
                "INSERT INTO plans (plan_id, created_at, document) VALUES (?, ?, ?)",
                ("p_old", 1.0, old._binary(b'{"plan_id":"p_old"}')),
            )
    finally:
        old.close()
    monkeypatch.undo()
    store = open_store(store_url)
    try:
        assert store.get("p_old") == b'{"plan_id":"p_old"}'
        assert store.get_context("p_old") is None
        store.put("p_new", b"{}", b"ctx")
        assert store.get_context("p_new") == b"ctx"
        assert [i for i, _ in store.list_plans()] == ["p_new", "p_old"]
        with store._transaction(False) as execute:
            versions = execute("SELECT version FROM schema_version ORDER BY version", ())
            assert [int(v) for (v,) in versions.fetchall()] == [1, 2, 3]
    finally:
        store.close()


def test_worker_builds_the_context_once_and_within_its_limit(
    builds: list[int], monkeypatch: pytest.MonkeyPatch
) -> None:
    import json as json_module
    import time

    from proute.tracking import TrackingContext
    from service.planning import run_plan_job
    from service.schemas import PlanRequest

    request = PlanRequest.model_validate({**REQUEST, "intruder_start": [0.5, 4.0]}).model_dump()
    result = run_plan_job(request, 60.0, None, 60.0)
    assert len(builds) == 1  # the guard start's context is the one stored
    doc = json_module.loads(result["encoded"])
    TrackingContext.from_stored(doc, result["context"])  # fits its document
    assert run_plan_job(request, 60.0)["context"] is None  # no time given: none built
    # a context that does not fit in its time is left out and the plan kept: a build
    # that would take 30 s (a stand-in, interrupted by the worker's alarm at 0.05 s)
    monkeypatch.setattr(stored, "precompute", lambda *args: time.sleep(30.0))
    plain = PlanRequest.model_validate(REQUEST).model_dump()
    late = run_plan_job(plain, 60.0, None, 0.05)
    assert late["context"] is None
    assert json_module.loads(late["encoded"])["route"] == doc["route"]
