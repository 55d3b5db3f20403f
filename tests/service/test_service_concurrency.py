"""/track stays fast while plans are computed (planning runs in niced worker processes)."""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest
from svc_helpers import LiveServer, comb, percentile, shared_polygon

TRACK_REQUESTS = 200
PLANS_IN_FLIGHT = 4


def _track_latencies(
    client: httpx.Client, plan_id: str, intruder: list[float], state: dict
) -> list[float]:
    latencies = []
    for _ in range(TRACK_REQUESTS):
        t0 = time.perf_counter()
        response = client.post(
            "/track", json={"plan_id": plan_id, "intruder": intruder, "dt": 0.01, "state": state}
        )
        latencies.append(time.perf_counter() - t0)
        assert response.status_code == 200, response.text
        state = response.json()["state"]
    return latencies


def test_track_p99_under_planning_load(live_server: LiveServer) -> None:
    pytest.importorskip("proute.tracking")
    load_polygon = shared_polygon("agplib_simplerand/randsimple-40-1.json") or comb(8)
    with live_server.client() as client:
        tracked = client.post(
            "/plan", json={"polygon": comb(4), "seed": 3, "refine": {"enabled": False}}
        )
        assert tracked.status_code == 201, tracked.text
        plan_id = tracked.json()["plan_id"]
        intruder = [0.5, 0.5]
        start = client.post("/track", json={"plan_id": plan_id, "intruder": intruder})
        assert start.status_code == 200, start.text
        state = start.json()["state"]
        _track_latencies(client, plan_id, intruder, state)  # warm: context cached
        idle = _track_latencies(client, plan_id, intruder, state)

        def plan_one(seed: int) -> tuple[int, float]:
            with live_server.client(timeout=120) as other:
                r = other.post(
                    "/plan",
                    json={"polygon": load_polygon, "seed": seed, "refine": {"enabled": False}},
                )
                return r.status_code, time.perf_counter()

        with ThreadPoolExecutor(PLANS_IN_FLIGHT) as threads:
            futures = [threads.submit(plan_one, seed) for seed in range(PLANS_IN_FLIGHT)]
            loaded = _track_latencies(client, plan_id, intruder, state)
            track_done = time.perf_counter()
            outcomes = [f.result(timeout=120) for f in futures]

    assert [status for status, _ in outcomes] == [201] * PLANS_IN_FLIGHT
    assert any(done > track_done for _, done in outcomes), "plans finished before /track ran"
    idle_p99, loaded_p99 = percentile(idle, 99), percentile(loaded, 99)
    print(f"/track p99 idle {1000 * idle_p99:.2f} ms, under load {1000 * loaded_p99:.2f} ms")
    assert loaded_p99 <= 5 * idle_p99, (idle_p99, loaded_p99)
