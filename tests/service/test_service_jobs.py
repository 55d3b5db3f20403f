"""Plan jobs and the shared store (issue 16), on SQLite and on the machine's PostgreSQL.

The store tests run against both backends (``store_url``: a fresh SQLite file, or a fresh
schema in the ``test`` database, skipped where no PostgreSQL answers). The service tests
start real ``proute serve`` processes; the replica tests start two on one PostgreSQL
schema, kill one with SIGKILL, or cut the database off with a TCP proxy.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import shutil
import subprocess
import tempfile
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import httpx
import pytest
from svc_helpers import L_SHAPE, LiveServer, TcpProxy, comb, free_port, wait_until

from service.store import ClaimedJob
from service.stores import open_store

ASYNC = {"Prefer": "respond-async"}
QUICK: dict[str, Any] = {"polygon": L_SHAPE, "seed": 1, "refine": {"enabled": False}}
#: A job of a few seconds with progress per refiner iteration (comb, 32 vertices).
MEDIUM: dict[str, Any] = {
    "polygon": comb(8),
    "seed": 1,
    "refine": {"enabled": True, "time_limit_s": 20, "max_iterations": 1000},
}
#: A job of 10-20 s on this machine, long enough to cancel or to kill: the 64-vertex comb
#: with the pursuit game on a grid of ~2000 squares (side 0.278; the game took 9.9 of 13.3 s
#: on an idle machine). Without the game the plan took 3.3 s once the refiner and the
#: geometry got faster (issue 15), and the disconnect test's 4 s client timeout never fired.
#: Its whole-plan budget is generous (300 s) so that a loaded machine (the game took 57 s
#: of 70 s at load 6-12) does not turn the job into a budget failure before a test kills,
#: cancels or disconnects it: these tests are about leases and cancellation, not time.
LONG: dict[str, Any] = {
    **MEDIUM,
    "polygon": comb(16),
    # grade_reflex and refine 0: issue 19's graded default grid made this job 65 s
    # (measured idle), the ungraded one 19 s
    "game": {"enabled": True, "resolution": 0.278, "grade_reflex": 0, "refine": 0},
    "time_limit_s": 300,
}
SECRET = "s3cret-shared-by-every-replica"
_REPLICA = itertools.count()


@contextmanager
def serve(tmp_path: Path, store_url: str, **env: str) -> Iterator[LiveServer]:
    """One ``proute serve`` on ``store_url`` with one planning worker, killed afterwards."""
    server = LiveServer(
        tmp_path / f"replica{next(_REPLICA)}.db",
        env_overrides={
            "PROUTE_STORE_URL": store_url,
            "PROUTE_WORKERS": "1",
            "PROUTE_STATE_SECRET": SECRET,
            **env,
        },
    )
    server.start()
    try:
        yield server
    finally:
        server.kill()


def _job(client: httpx.Client, job_id: str) -> dict[str, Any]:
    r = client.get(f"/jobs/{job_id}")
    assert r.status_code == 200, r.text
    return r.json()


def _submit(client: httpx.Client, body: dict[str, Any]) -> str:
    r = client.post("/plan", json=body, headers=ASYNC)
    assert r.status_code == 202, r.text
    job_id = r.json()["job_id"]
    assert r.headers["location"] == f"/jobs/{job_id}"
    assert r.json() == {"job_id": job_id, "status": "queued"}
    return job_id


def _final(client: httpx.Client, job_id: str, timeout_s: float = 180.0) -> dict[str, Any]:
    def ended() -> dict[str, Any] | None:
        job = _job(client, job_id)
        return job if job["status"] in ("done", "failed", "cancelled") else None

    return wait_until(ended, timeout_s, f"job {job_id} to end", poll_s=0.2)


# -- progress from the pipeline, in process ----------------------------------------------


@pytest.mark.slow
def test_progress_callbacks_of_pipeline_and_refiner() -> None:
    from proute.pipeline import plan
    from service.planning import plan_document

    stages: list[str] = []
    plan(L_SHAPE, seed=1, progress=lambda stage: stages.append(stage.name))
    assert stages == ["rrt", "pruned", "simplified"]
    convex: list[str] = []
    plan([[0, 0], [1, 0], [1, 1]], progress=lambda stage: convex.append(stage.name))
    assert convex == ["rrt", "pruned", "simplified"]

    reports: list[dict[str, Any]] = []
    doc = plan_document({**MEDIUM, "intruder_start": [1.0, 0.5]}, progress=reports.append)
    values = [r["progress"] for r in reports]
    assert values == sorted(values) and 0 < values[0] and values[-1] < 1  # 1 is "done"
    refiner = [r for r in reports if r["stage"] == "refined"]
    assert len(refiner) >= 2  # one report per outer iteration
    assert reports[-1]["stage"] == "guard_start"
    names = [s["name"] for s in reports[-1]["stages_done"]]
    assert names == [s["name"] for s in doc["stages"]] == ["rrt", "pruned", "simplified", "refined"]

    class Stop(BaseException):
        pass

    def cancel(report: dict[str, Any]) -> None:
        if report["stage"] == "refined" and report["progress"] > 0.4:  # inside the refiner
            raise Stop  # what a cancel does: the callback's exception stops the plan

    with pytest.raises(Stop):
        plan_document(MEDIUM, progress=cancel)


# -- the store, both backends -------------------------------------------------------------


def test_store_round_trip(store_url: str) -> None:
    store = open_store(store_url)
    try:
        doc = json.dumps({"plan_id": "p_a", "name": "Σ ünïcode", "x": [1.5, None]}).encode()
        store.put("p_a", doc)
        store.put("p_b", b"{}")
        assert store.get("p_a") == doc  # byte-identical
        assert store.get("p_missing") is None
        assert [i for i, _ in store.list_plans(limit=1)] == ["p_a"]
        assert store.list_ids(after="p_a") == ["p_b"]
        assert store.meta_setdefault("k", lambda: "one") == "one"
        assert store.meta_setdefault("k", lambda: "two") == "one"
        assert store.delete("p_b") and not store.delete("p_b")
        assert store.purge(time.time() + 1) == (1, 0)  # p_a (and no finished job yet)
        assert store.list_ids() == []
    finally:
        store.close()
    again = open_store(store_url)  # reopening applies no migration twice and keeps data
    try:
        assert again.meta_setdefault("k", lambda: "three") == "one"
    finally:
        again.close()


def test_store_job_leases_and_fencing(store_url: str) -> None:
    store = open_store(store_url)
    try:
        store.create_job("j_1", {"seed": 1}, 30.0, 2)
        assert store.queue_counts() == {"queued": 1, "running": 0}
        first = store.claim_job("a", 0.2)
        assert isinstance(first, ClaimedJob) and first.attempt == 1
        assert first.request == {"seed": 1} and store.claim_job("b", 0.2) is None
        report = {"stage": "rrt", "stages_done": [{"name": "rrt"}]}
        assert store.heartbeat(first, "a", 0.2, progress=0.5, **report) is False
        assert store.heartbeat(first, "a", 0.2, progress=0.3, **report) is False
        assert store.get_job("j_1")["progress"] == 0.5  # monotone in the store too
        time.sleep(0.3)  # a's lease expires: b takes the job over
        second = store.claim_job("b", 5.0)
        assert second is not None and second.attempt == 2
        assert store.heartbeat(first, "a", 5.0, progress=0.9, **report) is None  # fenced
        assert not store.finish_job(first, "a", "done", plan=("p_a", b"{}"))
        assert store.get("p_a") is None
        assert store.finish_job(second, "b", "done", plan=("p_b", b'{"ok":1}'))
        assert not store.finish_job(second, "b", "done", plan=("p_c", b"{}"))  # once only
        job = store.get_job("j_1")
        assert (job["status"], job["plan_id"], job["progress"]) == ("done", "p_b", 1.0)
        assert store.get("p_b") == b'{"ok":1}' and store.get("p_c") is None

        store.create_job("j_2", {}, 30.0, 1)  # one attempt: a lost lease fails it
        assert store.claim_job("a", 0.05) is not None
        time.sleep(0.1)
        assert store.claim_job("b", 5.0) is None
        job = store.get_job("j_2")
        assert job["status"] == "failed" and job["error"]["status"] == 500
        assert job["error"]["body"]["detail"]["reason"] == "lease_expired"

        store.create_job("j_3", {}, 30.0, 3)  # cancelled while queued: never claimed
        assert store.request_cancel("j_3")["status"] == "cancelled"
        assert store.claim_job("a", 5.0) is None
        store.create_job("j_4", {}, 30.0, 3)  # cancelled while its replica is dead
        assert store.claim_job("a", 0.05) is not None
        assert store.request_cancel("j_4")["status"] == "running"
        time.sleep(0.1)
        assert store.claim_job("b", 5.0) is None
        assert store.get_job("j_4")["status"] == "cancelled"
        assert store.request_cancel("j_missing") is None
        assert store.queue_counts() == {"queued": 0, "running": 0}
    finally:
        store.close()


# -- the service, both backends -----------------------------------------------------------


@pytest.mark.slow
def test_async_job_progress_cancel_and_errors(store_url: str, tmp_path: Path) -> None:
    with serve(tmp_path, store_url) as server, server.client() as client:
        job_id = _submit(client, MEDIUM)
        seen: list[float] = []

        def done() -> dict[str, Any] | None:
            job = _job(client, job_id)
            seen.append(job["progress"])
            return job if job["status"] in ("done", "failed") else None

        job = wait_until(done, 180, "the job to finish", poll_s=0.05)
        assert job["status"] == "done", job
        assert seen == sorted(seen) and seen[-1] == 1.0
        assert any(0.0 < p < 1.0 for p in seen), seen  # reported while it ran
        names = [s["name"] for s in job["stages_done"]]
        assert names == ["rrt", "pruned", "simplified", "refined"]
        plan = client.get(f"/plans/{job['plan_id']}")
        assert plan.status_code == 200 and plan.json()["plan_id"] == job["plan_id"]
        assert [s["name"] for s in plan.json()["stages"]] == names
        assert job["started"] >= job["created"] and job["finished"] >= job["started"]
        assert client.delete(f"/jobs/{job_id}").status_code == 409  # already done

        # cancel while the refiner runs: the job ends cancelled and stores no plan
        plans_before = client.get("/plans").json()["plans"]
        job_id = _submit(client, LONG)
        wait_until(lambda: _job(client, job_id)["stage"] == "refined", 120, "the refiner")
        r = client.delete(f"/jobs/{job_id}")
        assert r.status_code == 202 and r.json()["cancel_requested"] is True
        t0 = time.monotonic()
        job = _final(client, job_id, timeout_s=10)
        print(f"cancelled {time.monotonic() - t0:.2f} s after DELETE")
        assert job["status"] == "cancelled" and job["plan_id"] is None
        assert client.get("/plans").json()["plans"] == plans_before
        assert client.delete(f"/jobs/{job_id}").status_code == 200  # idempotent
        # the one worker is free again: a quick synchronous plan goes through
        assert client.post("/plan", json=QUICK).status_code == 201

        # a failing job carries the body a synchronous call gets
        bad = {**QUICK, "intruder_start": [50.0, 50.0]}
        sync = client.post("/plan", json=bad)
        job = _final(client, _submit(client, bad))
        assert job["status"] == "failed"
        assert (job["error_status"], job["error"]) == (sync.status_code, sync.json())
        assert sync.status_code == 422

        assert client.get("/jobs/j_missing").status_code == 404
        assert client.delete("/jobs/j_missing").status_code == 404
        ready = client.get("/readyz").json()
        assert ready["store"] == "ok" and ready["queue"] == {"queued": 0, "running": 0}


@pytest.mark.slow
def test_plans_paged_and_deleted(tmp_path: Path) -> None:
    with serve(tmp_path, f"sqlite:///{tmp_path / 's.db'}") as server, server.client() as client:
        ids = sorted(client.post("/plan", json=QUICK).json()["plan_id"] for _ in range(3))
        page = client.get("/plans", params={"limit": 2}).json()
        assert [p["plan_id"] for p in page["plans"]] == ids[:2] and page["next"] == ids[1]
        rest = client.get("/plans", params={"limit": 2, "after": page["next"]}).json()
        assert [p["plan_id"] for p in rest["plans"]] == ids[2:] and rest["next"] is None
        assert client.get("/plans", params={"limit": 0}).status_code == 422
        assert client.delete(f"/plans/{ids[0]}").status_code == 204
        assert client.get(f"/plans/{ids[0]}").status_code == 404
        assert client.delete(f"/plans/{ids[0]}").status_code == 404
        r = client.post("/track", json={"plan_id": ids[0], "intruder": [1.0, 1.0]})
        assert r.status_code == 404


@pytest.mark.slow
def test_max_age_purges_old_plans(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 's.db'}"
    with serve(tmp_path, url, PROUTE_PLAN_MAX_AGE_S="2") as server, server.client() as client:
        plan_id = client.post("/plan", json=QUICK).json()["plan_id"]
        assert client.get(f"/plans/{plan_id}").status_code == 200
        wait_until(
            lambda: client.get(f"/plans/{plan_id}").status_code == 404, 20, "the retention sweep"
        )


@pytest.mark.slow
def test_disconnected_sync_client_cancels_its_plan(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 's.db'}"
    with serve(tmp_path, url, PROUTE_LOG_LEVEL="INFO") as server, server.client() as client:
        with pytest.raises(httpx.TimeoutException):
            httpx.post(f"{server.base_url}/plan", json=LONG, timeout=4.0)
        assert server.log_path is not None
        wait_until(
            lambda: "client disconnected: plan cancelled" in server.log_path.read_text(),
            10,
            "the server to notice the disconnect",
        )
        # nothing stored, and the single worker is free for the next request
        assert client.get("/plans").json()["plans"] == []
        assert client.post("/plan", json=QUICK).status_code == 201


# -- several replicas on PostgreSQL -------------------------------------------------------


def _owner_pid(job: dict[str, Any]) -> int:
    return int(str(job["replica"]).split(":")[1])


@pytest.mark.slow
def test_two_replicas_share_plans_jobs_and_track_states(pg_url: str, tmp_path: Path) -> None:
    with (
        serve(tmp_path, pg_url) as a,
        serve(tmp_path, pg_url) as b,
        a.client() as ca,
        b.client() as cb,
    ):
        created = ca.post("/plan", json=QUICK)
        assert created.status_code == 201
        plan_id = created.json()["plan_id"]
        assert cb.get(f"/plans/{plan_id}").content == created.content  # byte-identical

        pytest.importorskip("proute.tracking")
        step = ca.post("/track", json={"plan_id": plan_id, "intruder": [1.0, 1.0]})
        assert step.status_code == 200
        state = step.json()["state"]
        body = {"plan_id": plan_id, "intruder": [1.0, 1.1], "dt": 0.2, "state": state}
        followed = cb.post("/track", json=body)
        assert followed.status_code == 200, followed.text  # A's state, accepted by B
        forged = {**body, "state": {**state, "token": state["token"][:-4] + "AAAA"}}
        assert cb.post("/track", json=forged).json()["detail"]["code"] == "invalid_state"

        # three jobs queued on A, one worker each: B takes its share from the queue
        jobs = [_submit(ca, MEDIUM) for _ in range(3)]
        finals = [_final(cb, j) for j in jobs]
        assert [j["status"] for j in finals] == ["done"] * 3
        assert {_owner_pid(j) for j in finals} == {a.process.pid, b.process.pid}  # type: ignore[union-attr]
        for job in finals:
            assert (
                ca.get(f"/plans/{job['plan_id']}").content
                == cb.get(f"/plans/{job['plan_id']}").content
            )


@pytest.mark.slow
def test_kill_9_of_the_running_replica_moves_the_job(pg_url: str, tmp_path: Path) -> None:
    env = {"PROUTE_JOB_LEASE_S": "2", "PROUTE_JOB_MAX_ATTEMPTS": "3"}
    with serve(tmp_path, pg_url, **env) as a, serve(tmp_path, pg_url, **env) as b:
        with a.client() as ca:
            job_id = _submit(ca, LONG)
            running = wait_until(
                lambda: (j := _job(ca, job_id))["status"] == "running" and j, 60, "a runner"
            )
        victim, survivor = (a, b) if _owner_pid(running) == a.process.pid else (b, a)  # type: ignore[union-attr]
        victim.kill()  # SIGKILL to its process group: server and planning workers
        with survivor.client() as client:
            job = _final(client, job_id)
            assert job["status"] == "done", job
            assert job["attempts"] == 2
            assert _owner_pid(job) == survivor.process.pid  # type: ignore[union-attr]
            assert client.get(f"/plans/{job['plan_id']}").status_code == 200
            # completed once: one plan was stored for it
            assert len(client.get("/plans").json()["plans"]) == 1


def test_database_outage_answers_503_and_recovers(pg_url: str, tmp_path: Path) -> None:
    proxy = TcpProxy(5432)
    proxy.up()
    url = pg_url.replace("127.0.0.1:5432", f"127.0.0.1:{proxy.port}")
    assert url != pg_url, "the test database must be 127.0.0.1:5432 for the proxy"
    try:
        lease = {"PROUTE_JOB_LEASE_S": "60"}
        with serve(tmp_path, url, **lease) as server, server.client(timeout=30) as client:
            plan_id = client.post("/plan", json=QUICK).json()["plan_id"]
            # a job that runs through the outage: its heartbeats fail, it keeps planning
            # and commits its plan once the database is back
            through = _submit(client, LONG)
            wait_until(lambda: _job(client, through)["stage"] == "refined", 120, "the job")
            proxy.down()
            r = client.get(f"/plans/{plan_id}")
            assert r.status_code == 503 and r.json()["detail"]["code"] == "store_unavailable"
            assert int(r.headers["retry-after"]) > 0
            ready = client.get("/readyz")
            assert ready.status_code == 503 and ready.json()["store"].startswith("error")
            assert client.post("/plan", json=QUICK, headers=ASYNC).status_code == 503
            assert client.get("/healthz").status_code == 200  # the process itself is fine
            proxy.up()
            wait_until(lambda: client.get("/readyz").status_code == 200, 30, "recovery")
            assert client.get(f"/plans/{plan_id}").status_code == 200  # nothing lost
            assert _final(client, _submit(client, QUICK))["status"] == "done"
            job = _final(client, through)
            assert (job["status"], job["attempts"]) == ("done", 1), job
            assert client.get(f"/plans/{job['plan_id']}").status_code == 200
    finally:
        proxy.close()


# -- a real PostgreSQL restart under load --------------------------------------------------


class PrivatePostgres:
    """A throw-away PostgreSQL cluster of this test (initdb as user ``postgres``), which
    the test may stop and start without disturbing the machine's shared server."""

    BIN = Path("/usr/lib/postgresql/15/bin")

    def __init__(self, root: Path) -> None:
        self.root, self.data = root, root / "data"
        self.port = free_port()
        self._sudo = [] if os.geteuid() != 0 else ["runuser", "-u", "postgres", "--"]
        if os.geteuid() == 0:
            shutil.chown(root, "postgres")
        initdb = [str(self.BIN / "initdb"), "-D", str(self.data), "-A", "trust", "-U", "postgres"]
        subprocess.run(
            [*self._sudo, *initdb],
            check=True,
            capture_output=True,
            timeout=120,
        )
        self.url = f"postgresql://postgres@127.0.0.1:{self.port}/postgres"

    def _ctl(self, *args: str) -> None:
        options = f"-p {self.port} -k {self.root} -c listen_addresses=127.0.0.1"
        ctl = [str(self.BIN / "pg_ctl"), "-D", str(self.data), "-w", "-o", options]
        subprocess.run(
            [*self._sudo, *ctl, "-l", str(self.root / "pg.log"), *args],
            check=True,
            capture_output=True,
            timeout=120,
        )

    def start(self) -> None:
        self._ctl("start")

    def stop(self) -> None:
        self._ctl("stop", "-m", "fast")


@pytest.fixture
def private_pg(tmp_path_factory: pytest.TempPathFactory) -> Iterator[PrivatePostgres]:
    if not (PrivatePostgres.BIN / "initdb").is_file():
        pytest.skip(f"no PostgreSQL server binaries in {PrivatePostgres.BIN}")
    if os.geteuid() == 0 and (shutil.which("runuser") is None or not _has_user("postgres")):
        pytest.skip("running as root without a postgres user to run initdb as")
    root = Path(tempfile.mkdtemp(prefix="proute-pg-", dir="/tmp"))  # short: socket path
    server = PrivatePostgres(root)
    server.start()
    try:
        yield server
    finally:
        with contextlib.suppress(Exception):
            server.stop()
        shutil.rmtree(root, ignore_errors=True)


def _has_user(name: str) -> bool:
    import pwd

    try:
        pwd.getpwnam(name)
    except KeyError:
        return False
    return True


def test_postgresql_restart_under_load(private_pg: PrivatePostgres, tmp_path: Path) -> None:
    """Load while the database restarts: 503 + Retry-After meanwhile, nothing acknowledged
    lost, recovery without a restart of the service."""
    with serve(tmp_path, private_pg.url) as server:
        seen: list[tuple[int, str | None]] = []
        acked_jobs: list[str] = []
        acked_plans: list[str] = []
        stop = threading.Event()

        def load() -> None:
            with server.client(timeout=30) as client:
                k = 0
                while not stop.is_set():
                    k += 1
                    try:
                        if k % 2:
                            r = client.post("/plan", json={**QUICK, "seed": k}, headers=ASYNC)
                            if r.status_code == 202:
                                acked_jobs.append(r.json()["job_id"])
                        else:
                            r = client.post("/plan", json={**QUICK, "seed": k})
                            if r.status_code == 201:
                                acked_plans.append(r.json()["plan_id"])
                    except httpx.TransportError as exc:
                        seen.append((-1, repr(exc)))
                        continue
                    seen.append((r.status_code, r.headers.get("retry-after")))
                    time.sleep(0.05)

        worker = threading.Thread(target=load, daemon=True)
        worker.start()
        try:
            wait_until(lambda: len(acked_jobs) >= 3, 60, "load before the restart")
            private_pg.stop()
            wait_until(lambda: any(s == 503 for s, _ in seen), 30, "a 503 while it is down")
            time.sleep(2.0)
            private_pg.start()
            with server.client() as client:
                wait_until(lambda: client.get("/readyz").status_code == 200, 60, "recovery")
            n = len(seen)
            wait_until(lambda: len(seen) > n + 4, 60, "load after the restart")
        finally:
            stop.set()
            worker.join(timeout=60)
        statuses = {s for s, _ in seen}
        assert statuses <= {201, 202, 503}, seen
        assert all(int(retry) > 0 for s, retry in seen if s == 503 and retry is not None)
        assert all(retry is not None for s, retry in seen if s == 503)
        assert seen[-1][0] in (201, 202)  # recovered by itself
        with server.client() as client:
            for plan_id in acked_plans:
                assert client.get(f"/plans/{plan_id}").status_code == 200
            for job_id in acked_jobs:
                assert _final(client, job_id)["status"] == "done"
        print(f"{len(seen)} requests, {sum(s == 503 for s, _ in seen)} answered 503")
