"""Batch benchmark (issue 20): local processes (1 and 2 workers) against Ray (2 workers).

Run: ``.venv/bin/python bench/batch.py [--quick] [--max-n 300] [--seeds 3] [--limit N]
[--refine] [--no-ray]``. The shared polygons without holes up to ``--max-n`` vertices
(../shared/polygons; the CGAL degenerate test cases left out, as in bench/plan.py) x
``--seeds`` seeds, each configuration into a fresh folder in one run, then:

- wall time per configuration (Ray's includes starting its local instance, shown apart);
- whether every configuration planned the same requests to the same documents (timings
  dropped, :data:`service.batch.RUN_SPECIFIC_KEYS`): on 2 cores the point is that
  nothing is lost and the overhead is small, not the speed-up;
- Ray's overhead per task: empty round trips carrying this run's largest request and
  document (bytes), and the Ray batch's wall time beyond the local one's per task.

``--quick``: 8 polygons of at most 60 vertices x 3 seeds. Refinement is off unless
``--refine`` (the overhead is the subject; refinement only lengthens every task).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
POLYGONS = ROOT / ".." / "shared" / "polygons"


def shared_files(max_n: int) -> list[tuple[int, Path]]:
    """(n, path) of the shared polygons without holes up to ``max_n`` vertices, by size."""
    manifest = POLYGONS / "manifest.json"
    if not manifest.is_file():
        return []
    out = []
    for entry in json.loads(manifest.read_text()):
        if entry.get("holes", 0) or entry["n"] > max_n or entry["set"] == "cgal_visibility2_tests":
            continue
        out.append((entry["n"], POLYGONS / entry["file"]))
    return sorted(out, key=lambda t: (t[0], str(t[1])))


def _echo(body: dict[str, Any], size: int) -> bytes:
    """A Ray task doing nothing but the transfer: the request in, ``size`` bytes out."""
    return b"x" * size


def _ray_round_trips(body: dict[str, Any], size: int, count: int) -> float:
    """Median seconds of one empty Ray task carrying ``body`` in and ``size`` bytes out."""
    import ray

    echo = ray.remote(num_cpus=1, max_retries=0)(_echo)
    ray.get(echo.remote(body, size))  # a worker up and the function exported
    times = []
    for _ in range(count):
        start = time.perf_counter()
        ray.get(echo.remote(body, size))
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> int:
    """Run the benchmark and print its tables."""
    from proute.document import encode_document
    from service.batch import (
        RayEngine,
        build_requests,
        comparable_document,
        expand_inputs,
        parse_seeds,
        run_batch,
    )

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="8 polygons <= 60 vertices")
    parser.add_argument("--max-n", type=int, default=300)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--limit", type=int, default=0, help="at most this many polygons")
    parser.add_argument("--refine", action="store_true", help="keep the CasADi refinement")
    parser.add_argument("--no-ray", action="store_true", help="local configurations only")
    parser.add_argument("--time-limit", type=float, default=None, help="per request, seconds")
    args = parser.parse_args()
    if not 1 <= args.seeds <= 100:
        parser.error("--seeds must be 1 to 100")
    files = shared_files(60 if args.quick else args.max_n)
    limit = 8 if args.quick and not args.limit else args.limit
    if limit:
        step = max(1, len(files) // limit)
        files = files[::step][:limit]
    if not files:
        print("no shared polygons found at", POLYGONS)
        return 0
    options = {} if args.refine else {"refine": {"enabled": False}}
    label = "" if args.refine else "refine.enabled=false"
    with tempfile.TemporaryDirectory() as tmp:
        inputs = expand_inputs([p for _, p in files], Path(tmp))
        requests = build_requests(inputs, parse_seeds(f"0-{args.seeds - 1}"), options, label)
        sizes = [n for n, _ in files]
        print(f"{len(files)} polygons ({min(sizes)}-{max(sizes)} vertices) x {args.seeds} seeds")
        print(f"= {len(requests)} requests, {label or 'refinement on'}")
        print(f"load average before: {Path('/proc/loadavg').read_text().strip()}")
        configs: list[tuple[str, str, int]] = [("local", "local", 1), ("local", "local", 2)]
        has_ray = importlib.util.find_spec("ray") is not None
        if has_ray and not args.no_ray:
            configs.append(("ray (local instance)", "ray", 2))
        elif not args.no_ray:
            print("ray is not installed (pip install 'proute[ray]'): Ray rows left out")
        results: dict[str, dict[str, Any]] = {}
        ray_start = ray_trip = math.nan
        for name, engine, workers in configs:
            out = Path(tmp) / f"{engine}{workers}"
            make_engine = None
            if engine == "ray":
                import ray

                start = time.perf_counter()
                ray.init("local", num_cpus=workers, include_dashboard=False, log_to_driver=False)
                ray_start = time.perf_counter() - start

                def make_engine(workers: int = workers) -> RayEngine:
                    return RayEngine(workers)

            start = time.perf_counter()
            outcomes = run_batch(
                requests,
                out,
                engine=engine,  # type: ignore[arg-type]
                workers=workers,
                time_limit_s=args.time_limit,
                make_engine=make_engine,
            )
            wall = time.perf_counter() - start
            docs = {
                o.request.key: encode_document(comparable_document(o.document))
                for o in outcomes
                if o.document is not None
            }
            if engine == "ray":
                biggest = max(requests, key=lambda r: len(json.dumps(r.body)))
                size = max(len((out / f"{k}.json").read_bytes()) for k in docs)
                assert biggest.body is not None
                ray_trip = _ray_round_trips(biggest.body, size, 50)
                ray.shutdown()
            results[f"{name} x{workers}"] = {
                "wall": wall + (ray_start if engine == "ray" else 0.0),
                "start": ray_start if engine == "ray" else math.nan,
                "ok": sum(o.status == "ok" for o in outcomes),
                "failed": sum(o.status == "failed" for o in outcomes),
                "retried": sum(o.attempts > 1 for o in outcomes),
                "docs": docs,
                "status": {o.request.key: o.status for o in outcomes},
                "errors": sorted(
                    f"{Path(o.request.input).name} seed {o.request.seed}: {o.error['code']}"
                    for o in outcomes
                    if o.error is not None
                ),
            }
        print(f"load average after:  {Path('/proc/loadavg').read_text().strip()}")
    base = results["local x1"]
    print()
    header = f"{'configuration':<26}{'wall s':>9}{'of which start s':>18}{'vs x1':>8}"
    print(header + f"{'ok':>6}{'failed':>8}{'retried':>9}  documents equal to x1's")
    for name, r in results.items():
        both = set(r["docs"]) & set(base["docs"])  # ok in both runs
        equal = sum(r["docs"][k] == base["docs"][k] for k in both)
        started = "" if math.isnan(r["start"]) else f"{r['start']:.1f}"
        cells = f"{name:<26}{r['wall']:>9.1f}{started:>18}{r['wall'] / base['wall']:>8.2f}"
        cells += f"{r['ok']:>6}{r['failed']:>8}{r['retried']:>9}"
        print(f"{cells}  {equal}/{len(both)} ok in both")
    for name, r in results.items():
        if r["errors"]:
            print(f"failed in {name}: " + "; ".join(r["errors"]))
    ray_rows = [k for k in results if k.startswith("ray")]
    if ray_rows:
        ray_r, local2 = results[ray_rows[0]], results["local x2"]
        per_task = (ray_r["wall"] - ray_r["start"] - local2["wall"]) / len(requests)
        print()
        trip = f"{ray_trip * 1e3:.1f} ms median of 50"
        print(f"Ray empty round trip (largest request in, largest document out): {trip}")
        beyond = f"{per_task * 1e3:+.0f} ms per task ({len(requests)} tasks)"
        print(f"Ray batch beyond local x2, instance start excluded: {beyond}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
