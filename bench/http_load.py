"""HTTP benchmark of the service on 127.0.0.1 (issue 6); prints a table.

/track requests per second and p50/p99 latency at 1, 8 and 32 connections on one uvicorn
worker, for a 40- and a 200-vertex plan (from ../shared/polygons when present, else
generated combs); /plan throughput with 2 planning workers. Load comes from ``wrk``
(Debian package) when installed, else from an asyncio httpx generator.

Usage: ``python bench/http_load.py [--duration 5] [--plans 8]``
"""

from __future__ import annotations

import argparse
import asyncio
import importlib.util
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "polygons"
POLYGONS = {
    40: "agplib_simplerand/randsimple-40-1.json",
    200: "sbgdb_ortho/srpg_iso_aligned0000199.json",
}


def comb(teeth: int) -> list[list[float]]:
    """A comb polygon with 4 * teeth vertices (the fallback scene)."""
    ring = [[0.0, 0.0], [2.0 * teeth - 1.0, 0.0]]
    for k in range(teeth):
        right = 2.0 * teeth - 1.0 - 2.0 * k
        ring += [[right, 5.0], [right - 1.0, 5.0]]
        if k < teeth - 1:
            ring += [[right - 1.0, 1.0], [right - 2.0, 1.0]]
    return ring


def polygon(n: int) -> tuple[str, list[list[float]]]:
    path = SHARED / POLYGONS[n]
    if path.is_file():
        return POLYGONS[n], json.loads(path.read_text())["vertices"]
    return f"comb({n // 4})", comb(n // 4)


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


class Server:
    """``proute serve`` in a subprocess with a throw-away store."""

    def __init__(self, workers: int) -> None:
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.dir = tempfile.mkdtemp(prefix="proute-bench-")
        env = {
            **os.environ,
            "PROUTE_STORE_URL": f"sqlite:///{self.dir}/bench.db",
            "PROUTE_WORKERS": str(workers),
            "PROUTE_LOG_LEVEL": "WARNING",
        }
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "service.cli", "serve", "--port", str(self.port)],
            cwd=REPO,
            env=env,
            start_new_session=True,
        )
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            try:
                if httpx.get(f"{self.url}/readyz", timeout=1).status_code == 200:
                    return
            except httpx.TransportError:
                pass
            time.sleep(0.05)
        self.stop()
        raise RuntimeError("server did not start")

    def stop(self) -> None:
        os.killpg(self.proc.pid, signal.SIGTERM)
        try:
            self.proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(timeout=10)
        shutil.rmtree(self.dir, ignore_errors=True)


def _ms(text: str) -> float:
    value, unit = re.match(r"([\d.]+)(us|ms|s)", text).groups()  # type: ignore[union-attr]
    return float(value) * {"us": 1e-3, "ms": 1.0, "s": 1e3}[unit]


def wrk_run(url: str, body: str, connections: int, duration: float) -> dict[str, float]:
    """req/s, p50, p99 (ms) from ``wrk --latency`` with a POST body."""
    with tempfile.NamedTemporaryFile("w", suffix=".lua", delete=False) as script:
        script.write(
            'wrk.method = "POST"\n'
            'wrk.headers["Content-Type"] = "application/json"\n'
            f"wrk.body = {json.dumps(body)}\n"
        )
    try:
        out = subprocess.run(
            [
                "wrk",
                f"-t{min(connections, 4)}",
                f"-c{connections}",
                f"-d{duration:g}s",
                "--latency",
                "-s",
                script.name,
                url,
            ],
            capture_output=True,
            text=True,
            timeout=duration + 60,
            check=True,
        ).stdout
    finally:
        os.unlink(script.name)
    rps = float(re.search(r"Requests/sec:\s+([\d.]+)", out).group(1))  # type: ignore[union-attr]
    p50 = _ms(re.search(r"50%\s+(\S+)", out).group(1))  # type: ignore[union-attr]
    p99 = _ms(re.search(r"99%\s+(\S+)", out).group(1))  # type: ignore[union-attr]
    non2xx = re.search(r"Non-2xx or 3xx responses:\s+(\d+)", out)
    return {"rps": rps, "p50": p50, "p99": p99, "errors": float(non2xx.group(1)) if non2xx else 0}


async def _httpx_run(url: str, body: str, connections: int, duration: float) -> dict[str, float]:
    latencies: list[float] = []
    errors = 0
    limits = httpx.Limits(max_connections=connections, max_keepalive_connections=connections)
    async with httpx.AsyncClient(limits=limits, timeout=30) as client:
        stop = time.perf_counter() + duration

        async def loop() -> None:
            nonlocal errors
            while time.perf_counter() < stop:
                t0 = time.perf_counter()
                r = await client.post(
                    url, content=body, headers={"content-type": "application/json"}
                )
                latencies.append(time.perf_counter() - t0)
                errors += r.status_code != 200

        t0 = time.perf_counter()
        await asyncio.gather(*(loop() for _ in range(connections)))
        elapsed = time.perf_counter() - t0
    latencies.sort()
    pick = lambda q: 1000 * latencies[min(len(latencies) - 1, int(q * len(latencies)))]  # noqa: E731
    return {"rps": len(latencies) / elapsed, "p50": pick(0.50), "p99": pick(0.99), "errors": errors}


def load(url: str, body: str, connections: int, duration: float) -> dict[str, float]:
    if shutil.which("wrk"):
        return wrk_run(url, body, connections, duration)
    return asyncio.run(_httpx_run(url, body, connections, duration))


def plan_throughput(
    url: str, poly: list[list[float]], plans: int, concurrency: int
) -> dict[str, Any]:
    async def run() -> dict[str, Any]:
        async with httpx.AsyncClient(timeout=600) as client:
            sem = asyncio.Semaphore(concurrency)
            statuses: list[int] = []

            async def one(seed: int) -> None:
                async with sem:
                    r = await client.post(
                        f"{url}/plan",
                        json={"polygon": poly, "seed": seed, "refine": {"enabled": False}},
                    )
                    statuses.append(r.status_code)

            t0 = time.perf_counter()
            await asyncio.gather(*(one(s) for s in range(plans)))
            return {"seconds": time.perf_counter() - t0, "statuses": statuses}

    return asyncio.run(run())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=5.0, help="seconds per /track run")
    parser.add_argument("--plans", type=int, default=8, help="plans for the /plan run")
    args = parser.parse_args()
    tool = "wrk" if shutil.which("wrk") else "httpx-asyncio"
    tracking = importlib.util.find_spec("proute.tracking") is not None
    server = Server(workers=2)
    rows: list[str] = []
    try:
        with httpx.Client(base_url=server.url, timeout=600) as client:
            if tracking:
                for n in (40, 200):
                    name, poly = polygon(n)
                    created = client.post(
                        "/plan", json={"polygon": poly, "seed": 1, "refine": {"enabled": False}}
                    )
                    if created.status_code != 201:
                        code = created.json()["detail"]["code"]
                        rows.append(f"| /track | {name} | - | plan failed: {code} | | | |")
                        continue
                    plan_id = created.json()["plan_id"]
                    # an intruder start with a feasible guard start (Algorithm 3): try points
                    candidates = [*created.json()["route"]["vertices"], *poly][:200]
                    for intruder in candidates:
                        start = client.post(
                            "/track", json={"plan_id": plan_id, "intruder": intruder}
                        )
                        if start.status_code == 200:
                            break
                    if start.status_code != 200:
                        rows.append(f"| /track | {name} | - | no feasible start found | | | |")
                        continue
                    body = json.dumps(
                        {
                            "plan_id": plan_id,
                            "intruder": intruder,
                            "dt": 0.01,
                            "state": start.json()["state"],
                        }
                    )
                    for connections in (1, 8, 32):
                        r = load(f"{server.url}/track", body, connections, args.duration)
                        rows.append(
                            f"| /track | {name} ({len(poly)} v) | {connections} "
                            f"| {r['rps']:.0f} req/s | {r['p50']:.2f} | {r['p99']:.2f} "
                            f"| {int(r['errors'])} |"
                        )
            else:
                rows.append("| /track | - | - | skipped: proute.tracking missing | | | |")
            name, poly = polygon(40)
            result = plan_throughput(server.url, poly, args.plans, concurrency=4)
            ok = sum(s == 201 for s in result["statuses"])
            rows.append(
                f"| /plan (2 workers) | {name} ({len(poly)} v) | 4 | "
                f"{args.plans / result['seconds']:.2f} plans/s | | | {args.plans - ok} |"
            )
    finally:
        server.stop()
    print(f"load generator: {tool}; cpus: {os.cpu_count()}; /track runs of {args.duration:g} s")
    print("| endpoint | polygon | connections | throughput | p50 ms | p99 ms | errors |")
    print("|---|---|---|---|---|---|---|")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
