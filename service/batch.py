"""``proute batch``: plan many floors and parameter sweeps, locally or on Ray (issue 20).

One plan document per request ``(input, seed, --set options)`` in the output folder, named
by a content hash of the request, and ``summary.csv`` with one row per request::

    inputs (files, folders) x seeds x options -> PlanRequest dicts -> engine -> documents
                                                                             -> summary.csv

Each request runs :func:`service.planning.run_plan_job` (in :func:`run_batch_job`, after
:func:`warm_worker`), the composition that POST /plan
and ``proute plan`` run (:func:`service.planning.plan_document`), so a document of the
batch is the document ``proute plan`` prints for the same seed and options, byte for byte
once the run-specific timings (every key named ``seconds``, :data:`RUN_SPECIFIC_KEYS`)
are dropped.

Decisions (the issue is silent on them):

- **Engines.** ``local`` (the default) runs its own worker processes (``spawn``), one
  request at a time each, watched through their pipes and process sentinels: a worker that
  dies (``kill -9``, segfault, OOM) costs only the request it held, which is retried in a
  fresh worker. ``concurrent.futures`` is not used: one dead worker breaks a whole
  ``ProcessPoolExecutor`` and every request in it. ``ray`` (``pip install 'proute[ray]'``)
  submits the same function as Ray tasks; without ``--address`` it starts a local Ray
  instance, ``auto`` or ``ray://host:port`` joins a cluster (whose nodes must have the
  same proute installed). Ray's own task retries are off (``max_retries=0``): the batch
  retries a crashed task itself, so both engines share one retry policy and report the
  same ``attempts``.
- **What crosses process boundaries.** The request as a JSON-ready dict (polygon
  coordinates as lists, ``PlanRequest.model_dump(mode="json")``) and back the encoded
  document bytes or an error dict (:func:`~service.planning.run_plan_job`). No shapely
  object is ever pickled.
- **Retries.** Only a worker death is retried (up to ``retries`` more attempts, then
  ``worker_died``). Client errors (a bad polygon), ``planner_exhausted`` and timeouts are
  deterministic for a seeded request and are recorded at once.
- **Time limit.** Per request: the worker interrupts itself at the limit (SIGALRM, as in
  the service; ``planner_exhausted``/``hard_time_limit``), and the parent kills a worker
  that is still busy :data:`HANG_GRACE_S` later (``time_limit``). A local worker so
  interrupted is replaced by a fresh process; a Ray worker is not (Ray has no per-task
  way to retire it), only the parent's deadline (``ray.cancel(force=True)``) binds there.
  The default limit is the request's own budget (``rrt.time_limit_s + refine.time_limit_s``) plus
  :data:`DEFAULT_SLACK_S`, since environment building and the game have no budget of
  their own. A local worker's clock starts once it has loaded the planner; a Ray task's
  at submission (the batch keeps at most ``--workers`` tasks in flight, so a task waits
  for a CPU only on a cluster busy with other work). The RRT's own ``time_limit_s`` makes
  a plan depend on the machine's speed when it is reached (``planner_exhausted``), as
  with ``proute plan``.
- **Resume.** A document is written to a temporary file in the output folder and renamed
  (atomic on POSIX), so a document that exists is complete. A rerun skips a request whose
  document parses as a JSON object with the request's seed, stages and the running
  proute version (a document from another version is planned again). Failed requests leave
  no document and are tried again on a rerun.
- **Bounds.** At most :data:`MAX_REQUESTS` requests, :data:`MAX_WORKERS` workers and
  :data:`MAX_RETRIES` retries; worker start-up has :data:`STARTUP_TIMEOUT_S` and the batch
  gives up after :data:`MAX_STARTUP_FAILURES` workers in a row failed to start.
"""

from __future__ import annotations

import argparse
import csv
import ctypes
import hashlib
import io
import json
import math
import multiprocessing
import multiprocessing.connection
import os
import signal
import sys
import time
from collections import deque
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any, Literal, Protocol

__all__ = [
    "RUN_SPECIFIC_KEYS",
    "BatchError",
    "BatchRequest",
    "Outcome",
    "add_batch_command",
    "build_requests",
    "comparable_document",
    "parse_seeds",
    "parse_sets",
    "request_key",
    "run_batch",
    "run_batch_job",
    "warm_worker",
]

#: Keys whose values are wall-clock timings of one run (stages, refinement, game): dropped
#: by :func:`comparable_document` before two runs' documents are compared.
RUN_SPECIFIC_KEYS = frozenset({"seconds"})
#: Hard ceilings (every loop and option has a bound).
MAX_REQUESTS = 1_000_000
MAX_WORKERS = 256
MAX_RETRIES = 10
MAX_INPUT_BYTES = 256 * 1024 * 1024
DEFAULT_RETRIES = 2
#: Added to a request's own time budget for the default per-request limit (seconds).
DEFAULT_SLACK_S = 30.0
#: The parent kills a worker still busy this long after its request's time limit.
HANG_GRACE_S = 10.0
#: A local worker must import the planner and load its compiled kernels within this.
STARTUP_TIMEOUT_S = 300.0
MAX_STARTUP_FAILURES = 3
#: The parent wakes at least this often (deadlines, progress).
POLL_S = 0.5

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_INVALID = 2
#: Some requests failed (each has its row and reason in summary.csv).
EXIT_PARTIAL = 4
EXIT_INTERRUPTED = 130

#: Options that the batch sets itself: the polygon comes from INPUTS, the seed from --seeds.
_NOT_SETTABLE = frozenset({"polygon", "seed"})
_PR_SET_PDEATHSIG = 1
_KEY_CHARS = 24

Status = Literal["ok", "failed", "not_run"]


class BatchError(Exception):
    """Unusable command-line arguments (exit status 2); the message names the problem."""


class WorkersFailed(RuntimeError):
    """Local workers keep failing to start (exit status 1): the batch cannot go on."""


# --------------------------------------------------------------------------- requests


@dataclass(frozen=True)
class BatchRequest:
    """One (input, seed, options) request.

    ``body`` is the validated ``PlanRequest.model_dump(mode="json")`` (what a worker
    receives), or None when the input could not be read; then ``error`` says why.
    """

    input: str
    seed: int | None
    options: str
    n: int | None
    key: str | None
    body: dict[str, Any] | None
    error: dict[str, Any] | None = None

    @property
    def document(self) -> str | None:
        """The document's file name in the output folder."""
        return None if self.key is None else f"{self.key}.json"


@dataclass
class Outcome:
    """What became of one request (a row of summary.csv)."""

    request: BatchRequest
    status: Status = "not_run"
    attempts: int = 0
    resumed: bool = False
    document: dict[str, Any] | None = None
    error: dict[str, Any] | None = None


def parse_seeds(text: str) -> list[int | None]:
    """Seeds from ``"0-9"``, ``"1,4,7"``, ``"0-4,10"`` or ``"none"`` (the planner's default).

    With ``none`` the planner draws the seed (recorded in the document): such a request
    is not reproducible, and a rerun keeps the document it finds.

    Raises
    ------
    BatchError
        On anything else, a reversed range, a seed outside [0, 2**63 - 1] or more than
        :data:`MAX_REQUESTS` seeds.
    """
    if text.strip().lower() == "none":
        return [None]
    seeds: list[int | None] = []
    seen: set[int] = set()
    for part in text.split(","):
        part = part.strip()
        lo_text, dash, hi_text = part.partition("-")
        try:
            lo = int(lo_text)
            hi = int(hi_text) if dash else lo
        except ValueError:
            raise BatchError(f"--seeds {text!r}: {part!r} is not a seed or a range A-B") from None
        if hi < lo or lo < 0 or hi > 2**63 - 1:
            raise BatchError(f"--seeds {text!r}: {part!r} must be A-B with 0 <= A <= B < 2**63")
        if hi - lo + 1 + len(seeds) > MAX_REQUESTS:
            raise BatchError(f"--seeds {text!r}: more than {MAX_REQUESTS} seeds")
        for seed in range(lo, hi + 1):
            if seed not in seen:
                seen.add(seed)
                seeds.append(seed)
    return seeds


def _settable_keys() -> dict[str, Any]:
    """Dotted option names of :class:`~service.schemas.PlanRequest` and their fields."""
    from pydantic import BaseModel

    from service.schemas import PlanRequest

    keys: dict[str, Any] = {}

    def walk(model: type[BaseModel], prefix: str) -> None:
        for name, info in model.model_fields.items():
            dotted = prefix + name
            sub = info.annotation
            if isinstance(sub, type) and issubclass(sub, BaseModel):
                walk(sub, dotted + ".")
            elif dotted not in _NOT_SETTABLE:
                keys[dotted] = info

    walk(PlanRequest, "")
    return keys


def parse_sets(items: Sequence[str]) -> dict[str, Any]:
    """The nested options of ``--set key.path=value`` items, checked against PlanRequest.

    A value is read as JSON (``false``, ``12``, ``0.5``, ``null``, ``[1, 2]``) and
    otherwise taken as a string; the option names are those of
    :class:`~service.schemas.PlanRequest` (API.md), with dots for nesting.

    Raises
    ------
    BatchError
        For an unknown key (the message lists the valid ones), ``polygon`` or ``seed``
        (they come from INPUTS and --seeds), a key given twice or a value the schema
        refuses (the message gives pydantic's reason).
    """
    from pydantic import ValidationError

    from service.schemas import PlanRequest

    valid = _settable_keys()
    options: dict[str, Any] = {}
    given: set[str] = set()
    for item in items:
        key, eq, raw = item.partition("=")
        key = key.strip()
        if not eq or not key:
            raise BatchError(f"--set {item!r}: expected KEY=VALUE, e.g. refine.enabled=false")
        if key in _NOT_SETTABLE:
            raise BatchError(f"--set {key}: the {key} comes from INPUTS/--seeds, not --set")
        if key not in valid:
            raise BatchError(f"--set {key}: unknown option; valid: {', '.join(sorted(valid))}")
        if key in given:
            raise BatchError(f"--set {key}: given twice")
        given.add(key)
        try:
            value = json.loads(raw)
        except ValueError:
            value = raw
        node = options
        *parents, leaf = key.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
        try:
            PlanRequest.model_validate({"polygon": [[0, 0], [1, 0], [0, 1]], **options})
        except ValidationError as exc:
            first = exc.errors()[0]
            raise BatchError(f"--set {key}={raw}: {first['msg']}") from None
    return options


def request_key(body: Mapping[str, Any]) -> str:
    """Content hash of a validated request body (the document's file name without .json).

    SHA-256 of the canonical JSON (sorted keys, compact), so the same request gives the
    same name whatever file, folder or engine it came from.
    """
    canonical = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(canonical.encode()).hexdigest()[:_KEY_CHARS]


def expand_inputs(paths: Sequence[str | Path], out_dir: Path) -> list[Path]:
    """Polygon files of INPUTS: files as given, folders searched for ``*.json`` (sorted).

    Hidden entries and anything inside ``out_dir`` are skipped, so a rerun with the output
    folder inside an input folder does not read its own documents.

    Raises
    ------
    BatchError
        For a path that does not exist, or no input file at all.
    """
    out = out_dir.resolve()
    files: list[Path] = []
    for given in paths:
        path = Path(given)
        if path.is_file():
            files.append(path)
        elif path.is_dir():
            for found in sorted(path.rglob("*.json")):
                rel = found.relative_to(path).parts
                if any(p.startswith(".") for p in rel) or found.resolve().is_relative_to(out):
                    continue
                files.append(found)
        else:
            raise BatchError(f"input {str(path)!r} does not exist")
    if not files:
        raise BatchError("no *.json polygon files found in INPUTS")
    return files


def _invalid(message: str, code: str = "invalid_input") -> dict[str, Any]:
    return {"code": code, "message": message}


def _read_input(path: Path) -> tuple[Any, dict[str, Any] | None]:
    """The polygon of one input file (the formats of ``proute plan``), or an error dict."""
    from service.cli_input import InputError, load_polygon

    try:
        if path.stat().st_size > MAX_INPUT_BYTES:
            return None, _invalid(f"file larger than {MAX_INPUT_BYTES} bytes")
        return load_polygon(json.loads(path.read_text())), None
    except json.JSONDecodeError as exc:
        return None, _invalid(f"not JSON: {exc}")
    except (OSError, ValueError, InputError) as exc:
        return None, _invalid(str(exc))


def _vertex_count(model: Any) -> int:
    """Vertices of the polygon without a repeated closing vertex (as the document has)."""
    polygon = model.polygon
    rings = polygon.coordinates if hasattr(polygon, "coordinates") else [polygon]
    return sum(len(r) - (len(r) > 1 and r[0] == r[-1]) for r in rings)


def build_requests(
    inputs: Sequence[Path], seeds: Sequence[int | None], options: Mapping[str, Any], label: str
) -> list[BatchRequest]:
    """Every (input, seed) request with ``options``, input-major, validated by PlanRequest.

    An input that cannot be read or that the schema refuses gives one failed request per
    seed (``body`` None, ``error`` set): recorded in the summary, never fatal.

    Raises
    ------
    BatchError
        For more than :data:`MAX_REQUESTS` requests.
    """
    from pydantic import ValidationError

    from service.schemas import PlanRequest

    if len(inputs) * len(seeds) > MAX_REQUESTS:
        raise BatchError(
            f"{len(inputs)} inputs x {len(seeds)} seeds exceeds {MAX_REQUESTS} requests"
        )
    requests: list[BatchRequest] = []
    for path in inputs:
        polygon, error = _read_input(path)
        for seed in seeds:
            if error is not None:
                requests.append(BatchRequest(str(path), seed, label, None, None, None, error))
                continue
            body = {**options, "polygon": polygon, "seed": seed}
            try:
                model = PlanRequest.model_validate(body)
            except ValidationError as exc:
                first = exc.errors()[0]
                where = ".".join(str(p) for p in first["loc"])
                bad = _invalid(f"{where}: {first['msg']}")
                requests.append(BatchRequest(str(path), seed, label, None, None, None, bad))
                continue
            dumped = model.model_dump(mode="json")
            requests.append(
                BatchRequest(
                    str(path), seed, label, _vertex_count(model), request_key(dumped), dumped
                )
            )
    return requests


def comparable_document(doc: Any) -> Any:
    """``doc`` without the run-specific keys of :data:`RUN_SPECIFIC_KEYS` (any depth).

    Two runs of the same seeded request, by ``proute plan`` or by any batch engine or
    worker, give equal comparable documents (tests/service/test_batch.py checks it).
    """
    if isinstance(doc, dict):
        return {k: comparable_document(v) for k, v in doc.items() if k not in RUN_SPECIFIC_KEYS}
    if isinstance(doc, list):
        return [comparable_document(v) for v in doc]
    return doc


# --------------------------------------------------------------------------- documents


def _time_limit(request: BatchRequest, time_limit_s: float | None) -> float:
    if time_limit_s is not None:
        return time_limit_s
    from service.schemas import PlanRequest

    budget = PlanRequest.model_validate(request.body).time_budget_s()
    return budget + DEFAULT_SLACK_S


def _existing_document(out_dir: Path, request: BatchRequest) -> dict[str, Any] | None:
    """The valid document of ``request`` already in ``out_dir``, or None (see Resume)."""
    from proute.document import VERSION

    assert request.document is not None and request.body is not None
    path = out_dir / request.document
    try:
        doc = json.loads(path.read_bytes())
    except (OSError, ValueError):
        return None
    if (
        isinstance(doc, dict)
        and isinstance(doc.get("stages"), list)
        and (request.body["seed"] is None or doc.get("seed") == request.body["seed"])
        and doc.get("version") == VERSION
    ):
        return doc
    return None


def _write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename (never partial)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as handle:
        handle.write(data)
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(tmp, path)


def _remove_stale_temporaries(out_dir: Path) -> None:
    """Temporary files a killed batch left behind (only our own ``.*.json.PID.tmp``)."""
    for tmp in out_dir.glob(".*.json.*.tmp"):
        tmp.unlink(missing_ok=True)


# --------------------------------------------------------------------------- engines

#: An engine's report about one request: ("result", result of run_plan_job),
#: ("died", reason) or ("timeout", reason).
Event = tuple[str, str, Any]


class Engine(Protocol):
    """Where requests run. ``submit`` only when ``free() > 0``; ``poll`` reports events."""

    def free(self) -> int: ...

    def submit(self, key: str, body: dict[str, Any], limit_s: float) -> None: ...

    def poll(self, timeout_s: float) -> list[Event]: ...

    def close(self) -> None: ...


def _die_with_parent(parent_pid: int) -> None:
    """Linux: SIGKILL this worker when the batch process dies (kill -9 included)."""
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os._exit(1)


#: Modules a plan may import, loaded by :func:`warm_worker`.
_PLAN_MODULES = ("proute.pipeline", "proute.game", "optim", "optim.refine", "service.planning")
_warm = False


def warm_worker() -> None:
    """Import everything a plan imports and load the compiled kernels, once per process.

    Before any request arms its alarm: an alarm that fired while ``from proute.pipeline
    import plan`` was compiling a module's source was swallowed (seen here, CPython
    3.11), and that plan then ran to its end, seconds past its limit. Planning after
    this imports nothing new.
    """
    global _warm
    if _warm:
        return
    import importlib

    from service.planning import ping

    for name in _PLAN_MODULES:
        try:
            importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name != name:  # the module is there but one of ITS imports is missing
                raise
    ping()  # the RRT and tracking kernels (numba's disk cache)
    _warm = True


def run_batch_job(body: dict[str, Any], limit_s: float) -> dict[str, Any]:
    """The task of both engines: :func:`service.planning.run_plan_job` in a warm worker."""
    from service.planning import run_plan_job

    warm_worker()
    return run_plan_job(body, limit_s)


def _local_worker_main(conn: multiprocessing.connection.Connection, parent_pid: int) -> None:
    """A local worker: warm up, say ready, then run requests until the pipe closes."""
    _die_with_parent(parent_pid)
    warm_worker()  # before the first request's clock starts
    conn.send(("ready", os.getpid()))
    while True:
        try:
            key, body, limit_s = conn.recv()
        except (EOFError, OSError):
            return
        conn.send(("result", key, run_batch_job(body, limit_s)))


@dataclass
class _Worker:
    process: Any
    conn: multiprocessing.connection.Connection
    started: float
    ready: bool = False
    key: str | None = None
    limit_s: float = math.inf
    deadline: float = math.inf


@dataclass
class LocalEngine:
    """Worker processes of this machine, one request at a time each (see module notes)."""

    workers: int
    _ctx: Any = field(default=None, init=False)
    _pool: list[_Worker] = field(default_factory=list, init=False)
    _queue: deque[tuple[str, dict[str, Any], float]] = field(default_factory=deque, init=False)
    _startup_failures: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        self._ctx = multiprocessing.get_context("spawn")

    def _start(self) -> None:
        parent, child = self._ctx.Pipe()
        process = self._ctx.Process(
            target=_local_worker_main, args=(child, os.getpid()), daemon=True
        )
        process.start()
        child.close()
        self._pool.append(_Worker(process, parent, time.monotonic()))

    def free(self) -> int:
        return self.workers - len(self._queue) - sum(w.key is not None for w in self._pool)

    def submit(self, key: str, body: dict[str, Any], limit_s: float) -> None:
        self._queue.append((key, body, limit_s))
        self._top_up()

    def _top_up(self) -> None:
        """Start workers for queued requests (up to ``workers``) and hand each idle one a
        request. A starting worker gets its request at once (the pipe buffers it), so every
        worker that dies held a request; its clock starts when it is ready.
        """
        idle = sum(w.key is None for w in self._pool)
        for _ in range(min(len(self._queue) - idle, self.workers - len(self._pool))):
            self._start()
        for worker in self._pool:
            if not self._queue:
                return
            if worker.key is None:
                key, body, limit_s = self._queue.popleft()
                try:
                    worker.conn.send((key, body, limit_s))
                except OSError:  # it just died: poll sees its sentinel and reports "died"
                    pass
                worker.key, worker.limit_s = key, limit_s
                if worker.ready:
                    worker.deadline = time.monotonic() + limit_s + HANG_GRACE_S

    def _retire(self, worker: _Worker, kill: bool) -> int | None:
        if kill and worker.process.is_alive():
            worker.process.kill()
        worker.process.join(timeout=5.0)
        worker.conn.close()
        self._pool.remove(worker)
        return worker.process.exitcode

    def poll(self, timeout_s: float) -> list[Event]:
        events: list[Event] = []
        now = time.monotonic()
        waits = [w.deadline for w in self._pool if w.key is not None]
        waits += [w.started + STARTUP_TIMEOUT_S for w in self._pool if not w.ready]
        timeout_s = max(0.0, min([timeout_s, *(t - now for t in waits)]))
        handles: list[Any] = [w.conn for w in self._pool] + [w.process.sentinel for w in self._pool]
        ready = set(multiprocessing.connection.wait(handles, timeout=timeout_s)) if handles else ()
        if not handles:
            time.sleep(timeout_s)
        for worker in list(self._pool):
            if worker.conn in ready or worker.process.sentinel in ready:
                try:
                    message = worker.conn.recv() if worker.conn.poll() else None
                except (EOFError, OSError):
                    message = None
                if message is None:  # the pipe closed: the process died
                    code = self._retire(worker, kill=True)
                    if not worker.ready:
                        self._startup_failed(f"a worker exited during start-up: {code}")
                    if worker.key is not None:
                        events.append(("died", worker.key, _exit_reason(code)))
                elif message[0] == "ready":
                    worker.ready = True
                    worker.deadline = time.monotonic() + worker.limit_s + HANG_GRACE_S
                    self._startup_failures = 0
                else:
                    _, key, result = message
                    worker.key, worker.deadline = None, math.inf
                    events.append(("result", key, result))
                    if (result.get("error") or {}).get("reason") == "hard_time_limit":
                        # SIGALRM stopped Python code anywhere (an import, a compile): the
                        # next plan gets a fresh process (an interrupted worker was seen to
                        # run its next plan past the alarm)
                        self._retire(worker, kill=True)
        now = time.monotonic()
        for worker in list(self._pool):
            if worker.key is not None and now > worker.deadline:
                self._retire(worker, kill=True)
                events.append(("timeout", worker.key, "the worker did not stop at its limit"))
            elif not worker.ready and now > worker.started + STARTUP_TIMEOUT_S:
                self._retire(worker, kill=True)
                self._startup_failed(f"a worker did not start within {STARTUP_TIMEOUT_S:g} s")
                if worker.key is not None:
                    events.append(("died", worker.key, "the worker did not start"))
        self._top_up()
        return events

    def _startup_failed(self, reason: str) -> None:
        self._startup_failures += 1
        if self._startup_failures >= MAX_STARTUP_FAILURES:
            raise WorkersFailed(f"{MAX_STARTUP_FAILURES} workers in a row failed: {reason}")

    def close(self) -> None:
        for worker in list(self._pool):
            self._retire(worker, kill=True)


def _exit_reason(code: int | None) -> str:
    if code is not None and code < 0:
        try:
            return f"the worker was killed by {signal.Signals(-code).name}"
        except ValueError:
            pass
    return f"the worker exited with status {code}"


@dataclass
class RayEngine:
    """Ray tasks on a local instance (no address) or a cluster (``auto``, ``ray://...``)."""

    workers: int | None
    address: str | None = None
    _ray: Any = field(default=None, init=False)
    _task: Any = field(default=None, init=False)
    _inflight: dict[Any, tuple[str, float]] = field(default_factory=dict, init=False)
    _started_here: bool = field(default=False, init=False)

    def __post_init__(self) -> None:
        try:
            import ray
        except ImportError:
            raise BatchError(
                "--engine ray needs Ray: pip install 'proute[ray]' (or use --engine local)"
            ) from None
        self._ray = ray
        if not ray.is_initialized():
            kwargs: dict[str, Any] = {}
            if self.address is None:  # these are options of a new instance, not of joining
                cpus = self.workers or os.cpu_count() or 1
                kwargs = {"num_cpus": cpus, "include_dashboard": False, "log_to_driver": False}
            try:
                ray.init(address=self.address or "local", **kwargs)
            except (ConnectionError, TimeoutError, ValueError, RuntimeError) as exc:
                where = self.address or "a local instance"
                raise BatchError(f"Ray: cannot start or join {where}: {_first_line(exc)}") from None
            self._started_here = True
        if self.workers is None:
            self.workers = max(1, int(ray.cluster_resources().get("CPU", 1)))
        # retries are the batch's own (module notes); one CPU per plan
        self._task = ray.remote(num_cpus=1, max_retries=0, retry_exceptions=False)(run_batch_job)

    def free(self) -> int:
        assert self.workers is not None
        return self.workers - len(self._inflight)

    def submit(self, key: str, body: dict[str, Any], limit_s: float) -> None:
        ref = self._task.remote(body, limit_s)
        self._inflight[ref] = (key, time.monotonic() + limit_s + HANG_GRACE_S)

    def poll(self, timeout_s: float) -> list[Event]:
        ray = self._ray
        events: list[Event] = []
        if not self._inflight:
            time.sleep(timeout_s)
            return events
        now = time.monotonic()
        first_deadline = min(d for _, d in self._inflight.values())
        wait_s = max(0.0, min(timeout_s, first_deadline - now))
        done, _ = ray.wait(list(self._inflight), num_returns=len(self._inflight), timeout=wait_s)
        for ref in done:
            key, _ = self._inflight.pop(ref)
            try:
                events.append(("result", key, ray.get(ref)))
            except ray.exceptions.RayError as exc:
                events.append(("died", key, f"{type(exc).__name__}: {_first_line(exc)}"))
        now = time.monotonic()
        for ref, (key, deadline) in list(self._inflight.items()):
            if now > deadline:
                ray.cancel(ref, force=True)
                del self._inflight[ref]
                events.append(("timeout", key, "the Ray task did not stop at its limit"))
        return events

    def close(self) -> None:
        for ref in list(self._inflight):
            self._ray.cancel(ref, force=True)
        self._inflight.clear()
        if self._started_here:
            self._ray.shutdown()


def _first_line(exc: BaseException) -> str:
    lines = [line for line in str(exc).splitlines() if line.strip()]
    return lines[0][:300] if lines else ""


# --------------------------------------------------------------------------- the batch


class _Progress:
    """A rich progress bar on standard error (only on a terminal), and with ``verbose``
    one line per finished request (for logs; the bar is hidden in a pipe or file).
    """

    def __init__(self, total: int, enabled: bool, verbose: bool = False) -> None:
        self._bar: Any = None
        self.total, self.done, self.verbose = total, 0, verbose
        if enabled:
            from rich.console import Console
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )

            self._bar = Progress(
                TextColumn("{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("{task.fields[failed]} failed"),
                TimeElapsedColumn(),
                TimeRemainingColumn(),
                console=Console(stderr=True),
            )
            self._task = self._bar.add_task("planning", total=total, failed=0)
            self._bar.start()
        self.failed = 0

    def advance(self, outcome: Outcome) -> None:
        failed = outcome.status != "ok"
        self.failed += failed
        self.done += 1
        if self._bar is not None:
            self._bar.update(self._task, advance=1, failed=self.failed)
        if self.verbose:
            req = outcome.request
            how = "resumed" if outcome.resumed else f"attempts {outcome.attempts}"
            why = f": {(outcome.error or {}).get('code')}" if failed else ""
            line = f"proute batch: {self.done}/{self.total} {outcome.status}{why} {req.input}"
            print(f"{line} seed={req.seed} ({how})", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.stop()


def _record(outcome: Outcome, result: Mapping[str, Any], out_dir: Path) -> None:
    """Store one result of run_plan_job: the document (atomically) or the error."""
    if "encoded" in result:
        assert outcome.request.document is not None
        _write_atomic(out_dir / outcome.request.document, result["encoded"])
        outcome.status, outcome.document = "ok", json.loads(result["encoded"])
    else:
        outcome.status, outcome.error = "failed", dict(result["error"])


def run_batch(
    requests: Sequence[BatchRequest],
    out_dir: Path,
    *,
    engine: Literal["local", "ray"] = "local",
    workers: int | None = None,
    address: str | None = None,
    retries: int = DEFAULT_RETRIES,
    time_limit_s: float | None = None,
    progress: bool = False,
    verbose: bool = False,
    make_engine: Callable[[], Engine] | None = None,
) -> list[Outcome]:
    """Plan every request not planned yet in ``out_dir``; write documents and summary.csv.

    Parameters
    ----------
    requests
        From :func:`build_requests`.
    out_dir
        The output folder (created).
    engine, workers, address
        ``local`` processes or ``ray`` tasks (module notes); ``workers`` defaults to the
        CPU count (the cluster's CPUs for a Ray address).
    retries
        More attempts for a request whose worker died (0 to :data:`MAX_RETRIES`).
    time_limit_s
        Per-request limit; None for the request's own budget + :data:`DEFAULT_SLACK_S`.
    progress
        Show the progress bar (the CLI passes ``sys.stderr.isatty()``).
    verbose
        One line per finished request on standard error.
    make_engine
        Override of the engine factory (benchmarks).

    Returns
    -------
    list of Outcome
        One per request, in order (also the rows of ``out_dir/summary.csv``).
    """
    if not 0 <= retries <= MAX_RETRIES:
        raise BatchError(f"--retries {retries}: must be 0 to {MAX_RETRIES}")
    if workers is not None and not 1 <= workers <= MAX_WORKERS:
        raise BatchError(f"--workers {workers}: must be 1 to {MAX_WORKERS}")
    if time_limit_s is not None and not 0 < time_limit_s <= 86_400:
        raise BatchError(f"--time-limit {time_limit_s:g}: must be in (0, 86400] seconds")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        _remove_stale_temporaries(out_dir)
    except OSError as exc:
        raise BatchError(f"--out {str(out_dir)!r}: {exc}") from None
    outcomes = [Outcome(r) for r in requests]
    bar = _Progress(len(outcomes), progress, verbose)
    # requests sharing a content hash (the same polygon in two files) are planned once
    by_key: dict[str, list[Outcome]] = {}
    for outcome in outcomes:
        req = outcome.request
        if req.key is None:
            outcome.status, outcome.error = "failed", req.error
            bar.advance(outcome)
            continue
        existing = _existing_document(out_dir, req)
        if existing is not None:
            outcome.status, outcome.resumed, outcome.document = "ok", True, existing
            bar.advance(outcome)
            continue
        by_key.setdefault(req.key, []).append(outcome)
    try:
        if by_key:
            if make_engine is None:
                make_engine = partial(_make_engine, engine, workers, address, len(by_key))
            _drive(by_key, out_dir, make_engine(), retries, time_limit_s, bar)
    finally:
        bar.close()
        write_summary(out_dir / "summary.csv", outcomes)
    return outcomes


def _make_engine(name: str, workers: int | None, address: str | None, jobs: int) -> Engine:
    if name == "ray":
        return RayEngine(workers, address)
    if name == "local":
        return LocalEngine(min(workers or os.cpu_count() or 1, jobs))
    raise BatchError(f"--engine {name!r}: must be local or ray")


def _drive(
    by_key: dict[str, list[Outcome]],
    out_dir: Path,
    engine: Engine,
    retries: int,
    time_limit_s: float | None,
    bar: _Progress,
) -> None:
    """Feed the engine, retry crashed requests, record every result (closes the engine)."""
    pending = deque(by_key)
    running = 0
    try:
        while pending or running:
            while pending and engine.free() > 0:
                key = pending.popleft()
                first = by_key[key][0]
                first.attempts += 1
                assert first.request.body is not None
                engine.submit(key, first.request.body, _time_limit(first.request, time_limit_s))
                running += 1
            for kind, key, payload in engine.poll(POLL_S):
                running -= 1
                group = by_key[key]
                if kind == "died" and group[0].attempts <= retries:
                    pending.appendleft(key)  # retried next, in a fresh worker
                    continue
                for outcome in group:
                    outcome.attempts = group[0].attempts
                    if kind == "result":
                        if outcome is group[0]:
                            _record(outcome, payload, out_dir)
                        else:
                            outcome.status = group[0].status
                            outcome.document, outcome.error = group[0].document, group[0].error
                    else:
                        code = "worker_died" if kind == "died" else "time_limit"
                        outcome.status, outcome.error = "failed", _invalid(payload, code)
                    bar.advance(outcome)
    finally:
        engine.close()


# --------------------------------------------------------------------------- summary


def _stage_names(outcomes: Sequence[Outcome]) -> list[str]:
    names: list[str] = []
    for outcome in outcomes:
        for stage in (outcome.document or {}).get("stages", []):
            if stage.get("name") not in names:
                names.append(stage.get("name"))
    return names


def _cell(value: Any) -> Any:
    return "" if value is None else value


def summary_rows(outcomes: Sequence[Outcome]) -> Iterator[dict[str, Any]]:
    """The rows of summary.csv, one per request (columns in :func:`write_summary`)."""
    stages = _stage_names(outcomes)
    for outcome in outcomes:
        req, doc = outcome.request, outcome.document or {}
        error = outcome.error or {}
        speeds = doc.get("speeds") or {}
        game = speeds.get("game") or {}
        row: dict[str, Any] = {
            "input": req.input,
            "n": _cell(req.n),
            "seed": _cell(req.seed),
            "options": req.options,
            "status": outcome.status,
            "attempts": outcome.attempts,
            "resumed": outcome.resumed,
            "error_code": error.get("code", ""),
            "reason": error.get("message", ""),
            "document": req.document if outcome.status == "ok" else "",
            "v_prime": _cell(speeds.get("v_prime")),
            "game_v_estimate": _cell(game.get("v_estimate")),
            "game_v_reactive": _cell(game.get("v_reactive")),
            "game_v_conservative": _cell(game.get("v_conservative")),
        }
        by_name = {s.get("name"): s for s in doc.get("stages", [])}
        for name in stages:
            row[f"seconds_{name}"] = _cell(by_name.get(name, {}).get("seconds"))
        for name in stages:
            row[f"v_prime_{name}"] = _cell(by_name.get(name, {}).get("v_prime"))
        yield row


def write_summary(path: Path, outcomes: Sequence[Outcome]) -> None:
    """Write summary.csv atomically.

    Columns: input, n, seed, options, status (ok, failed, not_run), attempts, resumed,
    error_code, reason, document, v_prime (final), game_v_estimate, game_v_reactive,
    game_v_conservative (empty unless ``game.enabled``), then ``seconds_<stage>`` and
    ``v_prime_<stage>`` for every stage found (rrt, pruned, simplified, refined).
    """
    rows = list(summary_rows(outcomes))
    buffer = io.StringIO()
    fields = list(rows[0]) if rows else ["input", "n", "seed", "options", "status"]
    writer = csv.DictWriter(buffer, fieldnames=fields, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    _write_atomic(path, buffer.getvalue().encode())


# --------------------------------------------------------------------------- command line


def _positive_float(text: str) -> float:
    value = float(text)
    if not 0 < value <= 86_400 or not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text}: must be in (0, 86400] seconds")
    return value


def _cmd_batch(args: argparse.Namespace) -> int:
    out_dir = Path(args.out)
    try:
        seeds = parse_seeds(args.seeds)
        options = parse_sets(args.set)
        inputs = expand_inputs(args.inputs, out_dir)
        requests = build_requests(inputs, seeds, options, " ".join(args.set))
        if args.address is not None and args.engine != "ray":
            raise BatchError("--address needs --engine ray")
        outcomes = run_batch(
            requests,
            out_dir,
            engine=args.engine,
            workers=args.workers,
            address=args.address,
            retries=args.retries,
            time_limit_s=args.time_limit,
            progress=sys.stderr.isatty(),
            verbose=args.verbose,
        )
    except BatchError as exc:
        print(f"proute batch: {exc}", file=sys.stderr)
        return EXIT_INVALID
    except WorkersFailed as exc:
        print(f"proute batch: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    except KeyboardInterrupt:
        print("proute batch: interrupted; rerun the same command to resume", file=sys.stderr)
        return EXIT_INTERRUPTED
    failed = sum(o.status != "ok" for o in outcomes)
    resumed = sum(o.resumed for o in outcomes)
    print(
        f"proute batch: {len(outcomes)} requests, {len(outcomes) - failed} ok "
        f"({resumed} already done), {failed} failed; {out_dir / 'summary.csv'}",
        file=sys.stderr,
    )
    return EXIT_PARTIAL if failed else EXIT_OK


def add_batch_command(subparsers: Any) -> None:
    """Add ``proute batch`` to the CLI (service/cli.py's COMMANDS)."""
    p = subparsers.add_parser(
        "batch",
        help="plan many polygons x seeds x options into a folder (local processes or Ray)",
        description="Plan many floors and parameter sweeps, locally or on Ray (README)."
        + f" Exit status: 0 all ok, {EXIT_INVALID} bad arguments, "
        f"{EXIT_PARTIAL} some requests failed (see summary.csv).",
    )
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="polygon .json files or folders")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--seeds", default="0", help="seeds: 0-9, 1,4,7 or none (default 0)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a PlanRequest option for every request, e.g. refine.enabled=false (repeatable)",
    )
    p.add_argument("--engine", choices=("local", "ray"), default="local")
    p.add_argument("--address", default=None, help="Ray cluster: auto or ray://host:port")
    p.add_argument("--workers", type=int, default=None, help="parallel plans (default: CPUs)")
    p.add_argument(
        "--retries",
        type=int,
        default=DEFAULT_RETRIES,
        help=f"retries of a request whose worker died (default {DEFAULT_RETRIES})",
    )
    p.add_argument(
        "--time-limit",
        type=_positive_float,
        default=None,
        metavar="S",
        help=f"per-request limit in seconds (default: its budget + {DEFAULT_SLACK_S:g})",
    )
    p.add_argument(
        "-v", "--verbose", action="store_true", help="one line per finished request (logs)"
    )
    p.set_defaults(func=_cmd_batch)
