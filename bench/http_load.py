"""HTTP benchmark of the service on 127.0.0.1 (issue 6); prints a table.

/track requests per second and p50/p99 latency at 1, 8 and 32 connections on one uvicorn
worker, for a 40- and a 200-vertex plan (from ../shared/polygons when present, else
generated combs); /plan throughput with 2 planning workers. Load comes from ``wrk``
(Debian package) when installed, else from an asyncio httpx generator. The /track load
is recorded: ``CLIENTS`` simulated clients, each ``STEPS`` consecutive valid steps of an
intruder moving at speed 1 (:func:`record_steps`), interleaved and cycled, so every
request computes a real step (a repeated single body keeps the intruder still and hits
the per-step caches: measured, before the compiled tracking kernels, 270 us of server
CPU per request against ~500 us), the
requests in flight at once come from different clients (one trajectory replayed by all
connections made neighbouring steps, of similar cost, arrive together: on the 200-vertex
plan at 32 connections p99 200-330 ms against 90-112 ms interleaved; the 40-vertex plan's
p99 stayed 35-39 ms), and each client's previous point was computed ``CLIENTS`` requests
earlier, as with real clients.

A quiet run of this script (load 0.6-0.9, 10 s per row, after the compiled kernels of
proute/geometry/fan.py and proute/tracking/): 40-vertex plan at 32 connections
3806 req/s, p50 7.9 ms, p99 16.3 ms (pinned 3748, 16.0 ms), 263 us of server CPU per
request; 200-vertex plan 2399 req/s, p99 24.2 ms; /plan 7.55 plans/s.

Pinning (``--pin``, default ``both``: every /track row is run unpinned and pinned). On a
small machine the load generator and the one uvicorn worker compete for the same cores,
so an unpinned run measures the kernel's scheduling of the two as much as the service:
the worker is preempted by wrk (and wrk by the worker) at random, which lands in the
p99. A pinned row moves every thread of the uvicorn process to the first CPU this script
may use and runs wrk (one thread) under ``taskset`` on the second, so each has a core of
its own; the planning worker processes are not pinned (they were started before and are
idle during /track runs) and the /plan run is always unpinned. Neither setting isolates
the run from other processes on a shared machine, and under foreign load pinning can
hurt: a pinned server cannot move off a CPU another job is using (seen with two
CPU-bound jobs of someone else running: 40-vertex plan, 32 connections, 3960 req/s
unpinned against 2850 pinned). The 1-minute load average is printed with every row, and
the server's CPU time per request (user + system, from /proc) is the number that depends
least on the neighbours.

Usage: ``python bench/http_load.py [--duration 5] [--plans 8] [--pin {both,on,off}]``
"""

from __future__ import annotations

import argparse
import asyncio
import importlib.util
import json
import math
import os
import random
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
#: Recorded /track trajectories (independent simulated clients) and steps of each, cycled
#: by the load generator interleaved (record_steps).
CLIENTS = 32
STEPS = 50
#: Shared polygons per size, tried in order: the first that plans (refine disabled) is used.
POLYGONS = {
    40: ["agplib_simplerand/randsimple-40-1.json"],
    200: [
        "sbgdb_ortho/srpg_iso_aligned0000199.json",
        "agplib_rvk/randvon-200-1.json",
        "agplib_rvk/randvon-200-2.json",
    ],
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


def polygons(n: int) -> list[tuple[str, list[list[float]]]]:
    """Candidate ``(name, vertices)`` of about ``n`` vertices; a comb when none is shared."""
    found = [
        (name, json.loads((SHARED / name).read_text())["vertices"])
        for name in POLYGONS[n]
        if (SHARED / name).is_file()
    ]
    return found or [(f"comb({n // 4})", comb(n // 4))]


def start_tracking(
    client: httpx.Client, n: int
) -> tuple[str, list[list[float]], str] | tuple[str, None, str]:
    """Plan a polygon of about ``n`` vertices and build a valid /track step body.

    Returns ``(name, vertices, body)``, or ``(name, None, reason)`` when nothing plans.
    The body carries a real plan id and the signed state of a first POST /track, and
    is checked by one request by hand (200 with a state) before any load is applied.
    """
    reasons = []
    for name, poly in polygons(n):
        t0 = time.perf_counter()
        created = client.post(
            "/plan", json={"polygon": poly, "seed": 1, "refine": {"enabled": False}}
        )
        seconds = time.perf_counter() - t0
        if created.status_code != 201:
            detail = created.json().get("detail")
            code = detail.get("code") if isinstance(detail, dict) else created.status_code
            print(f"plan {name}: {created.status_code} {code} in {seconds:.1f} s", file=sys.stderr)
            reasons.append(f"{name}: {code}")
            continue
        doc = created.json()
        plan_id = doc["plan_id"]
        # intruder starts with a feasible guard start (Algorithm 3): try points
        starts = []
        for intruder in [*doc["route"]["vertices"], *poly][:200]:
            start = client.post("/track", json={"plan_id": plan_id, "intruder": intruder})
            if start.status_code == 200:
                starts.append((intruder, start.json()["state"]))
                if len(starts) == CLIENTS:
                    break
        if not starts:
            reasons.append(f"{name}: no feasible start found")
            continue
        trajectories = []
        for k in range(CLIENTS):
            intruder, state = starts[k % len(starts)]
            steps = record_steps(client, plan_id, poly, intruder, state, seed=k)
            if isinstance(steps, str):
                break
            trajectories.append(steps)
        if len(trajectories) < CLIENTS:
            reasons.append(f"{name}: {steps}")
            continue
        # interleaved: the requests in flight at once belong to different clients, and a
        # client's previous point was computed CLIENTS requests earlier (as with real ones)
        bodies = [t[i] for i in range(STEPS) for t in trajectories]
        print(
            f"plan {name} ({len(poly)} v): {seconds:.1f} s, {len(doc['route']['vertices'])} "
            f"route vertices; {CLIENTS} clients x {STEPS} recorded /track steps "
            f"({len(starts)} distinct starts), each answered 200",
            file=sys.stderr,
        )
        return name, poly, bodies
    return polygons(n)[0][0], None, "; ".join(reasons)


def record_steps(
    client: httpx.Client,
    plan_id: str,
    polygon: list[list[float]],
    intruder: list[float],
    state: Any,
    *,
    steps: int = STEPS,
    dt: float = 0.05,
    seed: int = 1,
) -> list[str] | str:
    """Bodies of consecutive /track steps of a moving intruder (or why none).

    Why: a load of one repeated body measures a step whose intruder never moves, so the
    per-step geodesic lookups hit the context's caches; real traffic moves. The intruder
    walks in straight lines at speed 1 (a new random heading when it would leave P);
    body k carries the state the server returned for step k - 1, so every body is a
    valid step, and wrk cycles through them (each is answered 200 when recorded).
    """
    import shapely

    shape = shapely.Polygon(polygon)
    rng = random.Random(seed)
    x = [float(intruder[0]), float(intruder[1])]
    heading = rng.uniform(0.0, 2.0 * math.pi)
    bodies = []
    for _ in range(steps):
        for _try in range(64):
            nxt = [x[0] + dt * math.cos(heading), x[1] + dt * math.sin(heading)]
            if shape.covers(shapely.LineString([x, nxt])):
                break
            heading = rng.uniform(0.0, 2.0 * math.pi)
        else:
            nxt = x  # boxed in: stand still this step
        body = json.dumps({"plan_id": plan_id, "intruder": nxt, "dt": dt, "state": state})
        r = client.post("/track", content=body, headers={"content-type": "application/json"})
        if r.status_code != 200 or "state" not in r.json():
            return f"step {len(bodies)} refused: {r.status_code} {r.text[:200]}"
        bodies.append(body)
        state, x = r.json()["state"], nxt
    return bodies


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

    def cpu_seconds(self) -> float | None:
        """User + system CPU time of the uvicorn process (Linux /proc), None elsewhere.

        CPU per request is the load-independent number: on a shared machine, req/s and
        latency measure the neighbours too, CPU time per request measures the service.
        """
        try:
            text = Path(f"/proc/{self.proc.pid}/stat").read_text()
        except OSError:
            return None
        fields = text[text.rindex(")") + 2 :].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    def pin(self, cpus: set[int]) -> None:
        """Set the CPU affinity of every thread of the uvicorn process (Linux).

        Per thread id (``/proc/PID/task``), as ``taskset -a -p`` does: the affinity of a
        process is that of its threads, and threads created later (the thread pool)
        inherit the main thread's.
        """
        for tid in os.listdir(f"/proc/{self.proc.pid}/task"):
            os.sched_setaffinity(int(tid), cpus)

    def stop(self) -> None:
        os.killpg(self.proc.pid, signal.SIGTERM)
        try:
            self.proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(timeout=10)
        shutil.rmtree(self.dir, ignore_errors=True)


#: wrk threads: half the CPUs (1 on a 2-core machine), the rest is left to the server.
WRK_THREADS = max(1, (os.cpu_count() or 2) // 2)
#: wrk's time units (``wrk/src/units.c``: us, ms, s, m, h) in milliseconds.
_UNITS_MS = {"us": 1e-3, "ms": 1.0, "s": 1e3, "m": 60e3, "h": 3600e3}
_TIME = re.compile(r"^(-?nan|-?inf|[\d.]+(?:e[+-]?\d+)?)(us|ms|s|m|h)?$", re.IGNORECASE)


def _ms(text: str) -> float | None:
    """A wrk latency (``812.00us``, ``3.25ms``, ``1.02s``, ``1.00m``) in ms; None for nan.

    wrk prints ``-nan`` (or ``0.00us``) when no request completed; a unit-less number is
    taken as microseconds, wrk's base unit. Anything else is a parse error (ValueError),
    never a silent None.
    """
    match = _TIME.match(text.strip())
    if match is None:
        raise ValueError(f"cannot parse wrk latency {text!r}")
    value, unit = match.groups()
    number = float(value)
    if number != number or number in (float("inf"), float("-inf")):
        return None
    return number * _UNITS_MS[(unit or "us").lower()]


def parse_wrk(out: str) -> dict[str, Any]:
    """requests, req/s, p50/p99 (ms, None when absent or nan) and error counts of wrk."""

    def number(pattern: str) -> float | None:
        found = re.search(pattern, out)
        return float(found.group(1)) if found else None

    requests = number(r"(\d+) requests in ")
    rps = number(r"Requests/sec:\s+([\d.]+)")
    if requests is None or rps is None:
        raise ValueError(f"unexpected wrk output:\n{out}")
    latency: dict[str, float | None] = {"p50": None, "p99": None}
    if "Latency Distribution" in out:  # only with --latency and completed requests
        for key, pct in (("p50", "50"), ("p99", "99")):
            found = re.search(rf"^\s*{pct}(?:\.0+)?%\s+(\S+)", out, re.MULTILINE)
            latency[key] = _ms(found.group(1)) if found else None
    non2xx = int(number(r"Non-2xx or 3xx responses:\s+(\d+)") or 0)
    socket = re.search(r"Socket errors: connect (\d+), read (\d+), write (\d+), timeout (\d+)", out)
    socket_errors = sum(int(g) for g in socket.groups()) if socket else 0
    return {
        "requests": int(requests),
        "rps": rps,
        **latency,
        "non2xx": non2xx,
        "socket_errors": socket_errors,
        "errors": non2xx + socket_errors,
    }


def pin_cpus() -> tuple[int, int] | None:
    """(server CPU, load-generator CPU): the first two this process may run on, or None
    when there are fewer than two or ``taskset`` is missing (no pinned rows then)."""
    allowed = sorted(os.sched_getaffinity(0))
    if len(allowed) < 2 or shutil.which("taskset") is None:
        return None
    return allowed[0], allowed[1]


def wrk_run(
    url: str, bodies: list[str], connections: int, duration: float, cpu: int | None = None
) -> dict[str, Any]:
    """req/s, p50, p99 (ms) and error counts from ``wrk --latency``, POSTing ``bodies``
    in turn (a Lua ``request`` function cycles through them, per wrk thread).

    ``cpu``: run wrk (with one thread) under ``taskset -c cpu``.
    """
    with tempfile.NamedTemporaryFile("w", suffix=".lua", delete=False) as script:
        script.write("bodies = {\n")
        for body in bodies:
            script.write(f"  {json.dumps(body)},\n")  # JSON string escapes are Lua's too
        script.write(
            "}\n"
            "counter = 0\n"
            "offset = 0\n"
            "threads = 0\n"
            "function setup(thread)\n"  # each wrk thread starts elsewhere in the cycle
            "  thread:set('offset', threads * 997)\n"
            "  threads = threads + 1\n"
            "end\n"
            'headers = {["Content-Type"] = "application/json"}\n'
            "request = function()\n"
            "  counter = counter + 1\n"
            "  local body = bodies[((counter + offset) % #bodies) + 1]\n"
            '  return wrk.format("POST", nil, headers, body)\n'
            "end\n"
        )
    try:
        threads = 1 if cpu is not None else min(connections, WRK_THREADS)
        prefix = [] if cpu is None else ["taskset", "-c", str(cpu)]
        done = subprocess.run(
            [
                *prefix,
                "wrk",
                f"-t{threads}",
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
        )
    finally:
        os.unlink(script.name)
    if done.returncode != 0:
        raise RuntimeError(f"wrk failed ({done.returncode}): {done.stderr or done.stdout}")
    return parse_wrk(done.stdout)


async def _httpx_run(
    url: str, bodies: list[str], connections: int, duration: float
) -> dict[str, Any]:
    latencies: list[float] = []
    non2xx = 0
    socket_errors = 0
    limits = httpx.Limits(max_connections=connections, max_keepalive_connections=connections)
    async with httpx.AsyncClient(limits=limits, timeout=30) as client:
        stop = time.perf_counter() + duration

        async def loop(offset: int) -> None:
            nonlocal non2xx, socket_errors
            k = offset
            while time.perf_counter() < stop:
                body = bodies[k % len(bodies)]
                k += 1
                t0 = time.perf_counter()
                try:
                    r = await client.post(
                        url, content=body, headers={"content-type": "application/json"}
                    )
                except httpx.TransportError:
                    socket_errors += 1
                    continue
                latencies.append(time.perf_counter() - t0)
                non2xx += not 200 <= r.status_code < 400

        t0 = time.perf_counter()
        await asyncio.gather(*(loop(i) for i in range(connections)))
        elapsed = time.perf_counter() - t0
    latencies.sort()

    def pick(q: float) -> float | None:
        if not latencies:
            return None
        return 1000 * latencies[min(len(latencies) - 1, int(q * len(latencies)))]

    return {
        "requests": len(latencies),
        "rps": len(latencies) / elapsed,
        "p50": pick(0.50),
        "p99": pick(0.99),
        "non2xx": non2xx,
        "socket_errors": socket_errors,
        "errors": non2xx + socket_errors,
    }


def load(
    url: str, bodies: list[str], connections: int, duration: float, cpu: int | None = None
) -> dict[str, Any]:
    """One /track run; ``cpu`` pins wrk (the httpx generator is never pinned)."""
    if shutil.which("wrk"):
        return wrk_run(url, bodies, connections, duration, cpu)
    return asyncio.run(_httpx_run(url, bodies, connections, duration))


def _fmt_ms(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.2f}"


def track_row(label: str, pinned: str, connections: int, r: dict[str, Any]) -> str:
    """A table row; a run with any failed request is marked as such, not shown as fast."""
    if r["errors"] or not r["requests"]:
        throughput = (
            f"INVALID: {r['non2xx']} non-2xx of {r['requests']} responses, "
            f"{r['socket_errors']} socket errors"
        )
    else:
        throughput = f"{r['rps']:.0f} req/s"
    cpu = r.get("cpu_us")
    cpu_text = "n/a" if cpu is None else f"{cpu:.0f} us ({1e6 / cpu:.0f} req/s per core)"
    return (
        f"| /track | {label} | {pinned} | {connections} | {throughput} | {_fmt_ms(r['p50'])} "
        f"| {_fmt_ms(r['p99'])} | {cpu_text} | {r['errors']} | {r['load']:.2f} |"
    )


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
    parser.add_argument(
        "--pin",
        choices=("both", "on", "off"),
        default="both",
        help="/track rows with the server and wrk on CPUs of their own (module docstring)",
    )
    args = parser.parse_args()
    cpus = pin_cpus()
    modes = {"both": [False, True], "on": [True], "off": [False]}[args.pin]
    if cpus is None or not shutil.which("wrk"):
        modes = [False]  # nothing to pin to (one CPU, no taskset or no wrk)
    tool = "wrk" if shutil.which("wrk") else "httpx-asyncio"
    tracking = importlib.util.find_spec("proute.tracking") is not None
    load_before = os.getloadavg()[0]
    server = Server(workers=2)
    rows: list[str] = []
    try:
        with httpx.Client(base_url=server.url, timeout=600) as client:
            if tracking:
                for n in (40, 200):
                    name, poly, bodies = start_tracking(client, n)
                    if poly is None:
                        rows.append(f"| /track | {name} | - | - | failed: {bodies} | | | | | |")
                        continue
                    for connections in (1, 8, 32):
                        for pinned in modes:
                            wrk_cpu = None
                            if pinned and cpus is not None:
                                server.pin({cpus[0]})
                                wrk_cpu = cpus[1]
                            cpu0 = server.cpu_seconds()
                            r = load(
                                f"{server.url}/track", bodies, connections, args.duration, wrk_cpu
                            )
                            cpu1 = server.cpu_seconds()
                            r["load"] = os.getloadavg()[0]
                            if pinned:
                                server.pin(set(os.sched_getaffinity(0)))
                            if cpu0 is not None and cpu1 is not None and r["requests"]:
                                r["cpu_us"] = 1e6 * (cpu1 - cpu0) / r["requests"]
                            where = (
                                f"server cpu {cpus[0]}, wrk cpu {wrk_cpu}"
                                if pinned and cpus is not None
                                else "no"
                            )
                            label = f"{name} ({len(poly)} v)"
                            rows.append(track_row(label, where, connections, r))
            else:
                rows.append("| /track | - | - | - | skipped: proute.tracking missing | | | | | |")
            name, poly = polygons(40)[0]
            result = plan_throughput(server.url, poly, args.plans, concurrency=4)
            ok = sum(s == 201 for s in result["statuses"])
            failed = args.plans - ok
            throughput = (
                f"INVALID: {failed} of {args.plans} failed {sorted(set(result['statuses']))}"
                if failed
                else f"{ok / result['seconds']:.2f} plans/s ({ok} in {result['seconds']:.1f} s)"
            )
            rows.append(
                f"| /plan (2 workers) | {name} ({len(poly)} v) | no | 4 "
                f"| {throughput} | | | | {failed} | {os.getloadavg()[0]:.2f} |"
            )
    finally:
        server.stop()
    print(
        f"load generator: {tool}; cpus: {os.cpu_count()}; /track runs of {args.duration:g} s; "
        f"1-min load average {load_before:.2f} before, {os.getloadavg()[0]:.2f} after"
    )
    print(
        "| endpoint | polygon | pinned | connections | throughput | p50 ms | p99 ms "
        "| server CPU per request | errors | load avg |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
