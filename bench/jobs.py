"""Plan jobs on PostgreSQL with 1 and 2 replicas (issue 16); prints a table.

For each configuration (replicas x planning workers each) on a fresh schema of the
machine's PostgreSQL (database ``test``; ``PROUTE_BENCH_PG_URL`` overrides it):

- a burst of ``--jobs`` 40-vertex plan jobs (``Prefer: respond-async``), spread round-robin
  over the replicas as a load balancer would: throughput = jobs / (last ``finished`` -
  first ``created``), and queue latency POST -> ``running`` (the job's ``started`` minus
  its ``created``, both stamped by the servers) p50 / p99;
- /track p50 / p99 on replica 0 while that burst runs (one client, consecutive valid steps,
  sent back to back), and the same measured before the burst on the idle service;
- cancel latency: ``--cancels`` jobs deleted while the refiner runs, DELETE -> ``cancelled``
  (the status is written once the worker stopped, or was killed after 1 s);
- idle queue latency: ``--idle`` small jobs one at a time (each waits for the previous),
  p50 / p99 POST -> running, i.e. the claim path alone (a job queued on a replica that has
  a free worker starts at once; one taken by another replica waits for its next poll).

What 2 cores mean: planning is CPU-bound, so once the planning processes of all replicas
outnumber the cores, more replicas add no throughput, only queueing in the kernel; a
second replica on the same machine buys availability (a job survives its replica), not
speed. Real scaling needs the replicas on different machines; this benchmark shows the
store and queue are not the bottleneck (the idle claim latency, the throughput of the
same total workers split over 1 or 2 replicas).

Usage: ``python bench/jobs.py [--jobs 20] [--idle 10] [--no-refine]``. Needs PostgreSQL;
says so and exits 0 without it.
"""

from __future__ import annotations

import argparse
import json
import os
import secrets
import signal
import socket
import subprocess
import sys
import tempfile
import time
from datetime import datetime
from pathlib import Path
from typing import Any

import httpx

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "polygons"
PG_URL = os.environ.get("PROUTE_BENCH_PG_URL", "postgresql://postgres@127.0.0.1:5432/test")
POLYGON_40 = "agplib_simplerand/randsimple-40-2.json"
ASYNC = {"Prefer": "respond-async"}
SMALL = [[0.0, 0.0], [10.0, 0.0], [10.0, 4.0], [4.0, 4.0], [4.0, 10.0], [0.0, 10.0]]
#: Configurations: (replicas, planning workers per replica).
CONFIGS = ((1, 2), (2, 1), (2, 2))


def comb(teeth: int) -> list[list[float]]:
    """A comb polygon with 4 * teeth vertices (when ../shared/polygons is absent)."""
    ring = [[0.0, 0.0], [2.0 * teeth - 1.0, 0.0]]
    for k in range(teeth):
        right = 2.0 * teeth - 1.0 - 2.0 * k
        ring += [[right, 5.0], [right - 1.0, 5.0]]
        if k < teeth - 1:
            ring += [[right - 1.0, 1.0], [right - 2.0, 1.0]]
    return ring


def polygon_40() -> tuple[str, list[list[float]]]:
    path = SHARED / POLYGON_40
    if path.is_file():
        return POLYGON_40, json.loads(path.read_text())["vertices"]
    return "comb(10)", comb(10)


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    rank = max(0, min(len(ordered) - 1, round(q / 100 * len(ordered) + 0.5) - 1))
    return ordered[rank]


def when(stamp: str) -> float:
    return datetime.fromisoformat(stamp.replace("Z", "+00:00")).timestamp()


class Schema:
    """A fresh schema in the test database, dropped on exit."""

    def __init__(self) -> None:
        import psycopg

        self.name = f"proute_bench_{secrets.token_hex(5)}"
        with psycopg.connect(PG_URL, autocommit=True) as conn:
            conn.execute(f'CREATE SCHEMA "{self.name}"')
        self.url = f"{PG_URL}?options=-csearch_path%3D{self.name}"

    def drop(self) -> None:
        import psycopg

        with psycopg.connect(PG_URL, autocommit=True) as conn:
            conn.execute(f'DROP SCHEMA "{self.name}" CASCADE')


class Replica:
    """``proute serve`` on the shared store."""

    def __init__(self, store_url: str, workers: int) -> None:
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        env = {
            **os.environ,
            "PROUTE_STORE_URL": store_url,
            "PROUTE_WORKERS": str(workers),
            "PROUTE_LOG_LEVEL": "WARNING",
            "PROUTE_STATE_SECRET": "bench-secret-shared-by-replicas",
        }
        self.log = tempfile.NamedTemporaryFile(prefix="proute-bench-jobs-", suffix=".log")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "service.cli", "serve", "--port", str(self.port)],
            cwd=REPO,
            env=env,
            stdout=self.log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )

    def wait_ready(self, timeout_s: float = 120.0) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"replica exited: {Path(self.log.name).read_text()[-2000:]}")
            try:
                if httpx.get(f"{self.url}/readyz", timeout=1).status_code == 200:
                    return
            except httpx.TransportError:
                pass
            time.sleep(0.1)
        raise RuntimeError("replica did not become ready")

    def stop(self) -> None:
        try:
            os.killpg(self.proc.pid, signal.SIGTERM)
            self.proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(timeout=10)
        except ProcessLookupError:
            pass
        self.log.close()


class Tracker:
    """One /track client: consecutive valid steps on a plan, back to back."""

    def __init__(self, client: httpx.Client, plan_id: str, point: list[float]) -> None:
        self.client, self.plan_id = client, plan_id
        self.points = [point, [point[0] + 0.01, point[1]]]
        start = client.post("/track", json={"plan_id": plan_id, "intruder": point})
        if start.status_code != 200:
            raise RuntimeError(f"/track start refused: {start.text[:200]}")
        self.state = start.json()["state"]
        self.k = 0

    def step(self) -> float:
        self.k += 1
        body = {
            "plan_id": self.plan_id,
            "intruder": self.points[self.k % 2],
            "dt": 0.05,
            "state": self.state,
        }
        t0 = time.perf_counter()
        r = self.client.post("/track", json=body)
        seconds = time.perf_counter() - t0
        if r.status_code != 200:
            raise RuntimeError(f"/track step refused: {r.text[:200]}")
        self.state = r.json()["state"]
        return seconds


def track_for(tracker: Tracker, seconds: float) -> list[float]:
    samples = []
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        samples.append(tracker.step())
    return samples


def run_config(
    replicas: int, workers: int, body: dict[str, Any], jobs: int, idle: int, cancels: int = 0
) -> dict[str, Any]:
    schema = Schema()
    servers = [Replica(schema.url, workers) for _ in range(replicas)]
    try:
        for server in servers:
            server.wait_ready()
        clients = [httpx.Client(base_url=s.url, timeout=60) for s in servers]
        small = clients[0].post("/plan", json={"polygon": SMALL, "seed": 1})
        assert small.status_code == 201, small.text
        tracker = Tracker(clients[0], small.json()["plan_id"], [1.0, 1.0])
        track_for(tracker, 1.0)  # warm
        idle_track = track_for(tracker, 3.0)

        ids = []
        for k in range(jobs):
            r = clients[k % replicas].post("/plan", json={**body, "seed": k + 1}, headers=ASYNC)
            assert r.status_code == 202, r.text
            ids.append(r.json()["job_id"])
        busy_track: list[float] = []
        finals: dict[str, dict[str, Any]] = {}
        deadline = time.monotonic() + 1800
        while len(finals) < jobs and time.monotonic() < deadline:
            busy_track += track_for(tracker, 0.5)
            for job_id in ids:
                if job_id not in finals:
                    job = clients[0].get(f"/jobs/{job_id}").json()
                    if job["status"] in ("done", "failed", "cancelled"):
                        finals[job_id] = job
        statuses = [j["status"] for j in finals.values()]
        created = [when(j["created"]) for j in finals.values()]
        finished = [when(j["finished"]) for j in finals.values()]
        burst_latency = [when(j["started"]) - when(j["created"]) for j in finals.values()]
        ran_on = {j["replica"] for j in finals.values()}

        idle_latency = []
        for k in range(idle):
            r = clients[k % replicas].post(
                "/plan",
                json={"polygon": SMALL, "seed": k, "refine": {"enabled": False}},
                headers=ASYNC,
            )
            job_id = r.json()["job_id"]
            for _ in range(600):
                job = clients[0].get(f"/jobs/{job_id}").json()
                if job["status"] in ("done", "failed", "cancelled"):
                    break
                time.sleep(0.05)
            idle_latency.append(when(job["started"]) - when(job["created"]))
        cancel_latency = []
        for k in range(cancels):
            r = clients[0].post(
                "/plan", json={"polygon": body["polygon"], "seed": 100 + k}, headers=ASYNC
            )
            job_id = r.json()["job_id"]
            for _ in range(1200):  # until the refiner runs (bounded: 60 s)
                if clients[0].get(f"/jobs/{job_id}").json()["stage"] == "refined":
                    break
                time.sleep(0.05)
            t0 = time.perf_counter()
            clients[0].delete(f"/jobs/{job_id}")
            for _ in range(1200):
                if clients[0].get(f"/jobs/{job_id}").json()["status"] == "cancelled":
                    break
                time.sleep(0.02)
            cancel_latency.append(time.perf_counter() - t0)
        for c in clients:
            c.close()
        errors = sorted(
            {
                f"{j['error_status']} {j['error']['detail']['code']}"
                for j in finals.values()
                if j["status"] == "failed"
            }
        )
        return {
            "errors": errors,
            "cancel": cancel_latency,
            "done": statuses.count("done"),
            "jobs": jobs,
            "replicas_used": len(ran_on),
            "throughput": jobs / (max(finished) - min(created)),
            "burst_p50": percentile(burst_latency, 50),
            "burst_p99": percentile(burst_latency, 99),
            "idle_p50": percentile(idle_latency, 50),
            "idle_p99": percentile(idle_latency, 99),
            "track_idle_p50": percentile(idle_track, 50),
            "track_idle_p99": percentile(idle_track, 99),
            "track_busy_p50": percentile(busy_track, 50),
            "track_busy_p99": percentile(busy_track, 99),
            "track_busy_n": len(busy_track),
        }
    finally:
        for server in servers:
            server.stop()
        schema.drop()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=20, help="plan jobs in the burst")
    parser.add_argument("--idle", type=int, default=10, help="one-at-a-time small jobs")
    parser.add_argument("--no-refine", action="store_true", help="plans without refinement")
    parser.add_argument(
        "--cancels", type=int, default=2, help="jobs cancelled while refining, per config"
    )
    parser.add_argument(
        "--nice", type=int, default=None, help="PROUTE_WORKER_NICE of the replicas (default 19)"
    )
    parser.add_argument(
        "--configs",
        default=",".join(f"{r}x{w}" for r, w in CONFIGS),
        help="replicas x workers to run, e.g. 1x2,2x2",
    )
    args = parser.parse_args()
    try:
        configs = [tuple(int(v) for v in c.split("x")) for c in args.configs.split(",")]
    except ValueError:
        parser.error(f"--configs: expected e.g. 1x2,2x2, got {args.configs!r}")
    if not all(len(c) == 2 and 1 <= c[0] <= 4 and 1 <= c[1] <= 8 for c in configs):
        parser.error("--configs: 1..4 replicas x 1..8 workers each")
    if args.nice is not None:
        os.environ["PROUTE_WORKER_NICE"] = str(args.nice)
    if not (1 <= args.jobs <= 1000 and 1 <= args.idle <= 1000 and 0 <= args.cancels <= 100):
        parser.error("--jobs and --idle must be in 1..1000, --cancels in 0..100")
    try:
        import psycopg

        with psycopg.connect(PG_URL, connect_timeout=3) as conn:
            conn.execute("SELECT 1")
    except Exception as exc:
        print(f"bench/jobs.py: skipped, no PostgreSQL at {PG_URL}: {exc}")
        return 0
    name, poly = polygon_40()
    body: dict[str, Any] = {"polygon": poly}
    if args.no_refine:
        body["refine"] = {"enabled": False}
    print(
        f"# {args.jobs} jobs of {name} ({len(poly)} vertices, refine "
        f"{'off' if args.no_refine else 'on'}), {os.cpu_count()} CPUs; /track on replica 0; "
        f"worker nice {os.environ.get('PROUTE_WORKER_NICE', '19')}"
    )
    header = (
        "| replicas x workers | done | ran on | plans/s | queue p50 / p99 s (burst) | "
        "queue p50 / p99 ms (idle) | /track p50 / p99 ms idle | /track p50 / p99 ms busy "
        "(n) | load |"
    )
    print(header)
    print("|---" * (header.count("|") - 1) + "|")
    cancels: list[float] = []
    for replicas, workers in configs:
        r = run_config(replicas, workers, body, args.jobs, args.idle, args.cancels)
        cancels += r["cancel"]
        failed = f" ({', '.join(r['errors'])})" if r["errors"] else ""
        load = Path("/proc/loadavg").read_text().split()[0]
        print(
            f"| {replicas} x {workers} | {r['done']}/{r['jobs']}{failed} | {r['replicas_used']} | "
            f"{r['throughput']:.2f} | {r['burst_p50']:.2f} / {r['burst_p99']:.2f} | "
            f"{1000 * r['idle_p50']:.0f} / {1000 * r['idle_p99']:.0f} | "
            f"{1000 * r['track_idle_p50']:.1f} / {1000 * r['track_idle_p99']:.1f} | "
            f"{1000 * r['track_busy_p50']:.1f} / {1000 * r['track_busy_p99']:.1f} "
            f"({r['track_busy_n']}) | {load} |",
            flush=True,
        )
    if cancels:
        print(
            f"DELETE /jobs -> cancelled while the refiner runs ({len(cancels)} jobs): "
            f"median {1000 * percentile(cancels, 50):.0f} ms, max {1000 * max(cancels):.0f} ms"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
