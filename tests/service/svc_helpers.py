"""Helpers of the service tests (a uniquely named module, imported by the tests)."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import AsyncIterator, Callable, Coroutine, Iterator
from contextlib import asynccontextmanager, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import httpx

T = TypeVar("T")

REPO = Path(__file__).resolve().parents[2]
SHARED_POLYGONS = REPO.parent / "shared" / "polygons"

SQUARE = [[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]]
L_SHAPE = [[0.0, 0.0], [10.0, 0.0], [10.0, 4.0], [4.0, 4.0], [4.0, 10.0], [0.0, 10.0]]

#: Seconds a fresh server may take to answer /readyz: a fresh clone compiles the numba
#: kernels in the server and each worker on first start; at load 17-20 on 2 cores that
#: took over 60 s (the e2e module, first in the suite, timed out; the image took 54 s).
READY_TIMEOUT_S = 180.0


def free_port() -> int:
    """A TCP port free on 127.0.0.1 right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def shared_polygon(relative: str) -> list[list[float]] | None:
    """Vertices of a shared polygon, None when ../shared/polygons is absent."""
    path = SHARED_POLYGONS / relative
    if not path.is_file():
        return None
    return json.loads(path.read_text())["vertices"]


@dataclass
class LiveServer:
    """A uvicorn subprocess serving the app on ``base_url``."""

    db_path: Path
    env_overrides: dict[str, str] = field(default_factory=dict)
    port: int = 0
    process: subprocess.Popen[bytes] | None = None
    log_path: Path | None = None

    @property
    def base_url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self) -> None:
        self.port = free_port()
        env = {
            **os.environ,
            "PROUTE_STORE_URL": f"sqlite:///{self.db_path}",
            "PROUTE_WORKERS": "2",
            "PROUTE_LOG_LEVEL": "WARNING",
            **self.env_overrides,
        }
        code = (
            "import sys; from service.cli import main; "
            f"sys.exit(main(['serve', '--host', '127.0.0.1', '--port', '{self.port}']))"
        )
        self.log_path = self.db_path.with_suffix(f".{self.port}.log")
        log = self.log_path.open("wb")
        self.process = subprocess.Popen(
            [sys.executable, "-c", code],
            cwd=REPO,
            env=env,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,  # its own process group: kill the workers with it
        )
        log.close()
        deadline = time.monotonic() + READY_TIMEOUT_S
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise RuntimeError(f"server exited early:\n{self.log_path.read_text()[-4000:]}")
            try:
                if httpx.get(f"{self.base_url}/readyz", timeout=1.0).status_code == 200:
                    return
            except httpx.TransportError:
                pass
            time.sleep(0.05)  # bounded readiness poll, not a wait for a result
        self.kill()
        raise RuntimeError("server did not become ready within the deadline")

    def kill(self, sig: int = signal.SIGKILL) -> None:
        if self.process is None:
            return
        try:
            os.killpg(self.process.pid, sig)
        except ProcessLookupError:
            pass
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(self.process.pid, signal.SIGKILL)
            self.process.wait(timeout=10)
        self.process = None

    def client(self, timeout: float = 60.0) -> httpx.Client:
        return httpx.Client(base_url=self.base_url, timeout=timeout)


@contextmanager
def running_server(store: Path) -> Iterator[LiveServer]:
    """A started :class:`LiveServer` on the SQLite file ``store``, killed on exit."""
    server = LiveServer(store)
    server.start()
    try:
        yield server
    finally:
        server.kill()


def comb(
    teeth: int, *, width: float = 1.0, gap: float = 1.0, depth: float = 4.0
) -> list[list[float]]:
    """A comb: a base bar with ``teeth`` rectangular teeth (many reflex vertices)."""
    pitch = width + gap
    top = [[0.0, 0.0], [teeth * pitch - gap, 0.0]]
    ring = [*top]
    x = teeth * pitch - gap
    for k in range(teeth):
        right = x - k * pitch
        left = right - width
        ring += [[right, 1.0 + depth], [left, 1.0 + depth]]
        if k < teeth - 1:
            ring += [[left, 1.0], [left - gap, 1.0]]
    return ring


def percentile(values: list[float], q: float) -> float:
    """The q-th percentile (nearest rank) of ``values``."""
    ordered = sorted(values)
    rank = max(0, min(len(ordered) - 1, round(q / 100 * len(ordered) + 0.5) - 1))
    return ordered[rank]


@asynccontextmanager
async def asgi_client(root_path: str = "") -> AsyncIterator[httpx.AsyncClient]:
    """An in-process client of a fresh app (memory store, one worker), lifespan run."""
    from service.app import create_app
    from service.settings import Settings

    app = create_app(Settings(store_url="memory://", workers=1))
    async with app.router.lifespan_context(app):
        transport = httpx.ASGITransport(app=app, root_path=root_path)
        async with httpx.AsyncClient(transport=transport, base_url="http://test") as client:
            yield client


#: The machine's PostgreSQL for the store tests (PROUTE_TEST_PG_URL overrides it).
PG_URL = os.environ.get("PROUTE_TEST_PG_URL", "postgresql://postgres@127.0.0.1:5432/test")


def pg_unavailable() -> str | None:
    """Why the PostgreSQL tests cannot run here, or None when they can."""
    try:
        import psycopg
    except ImportError as exc:  # pragma: no cover - psycopg is a dependency
        return f"psycopg is not installed ({exc})"
    try:
        with psycopg.connect(PG_URL, connect_timeout=3) as conn:
            conn.execute("SELECT 1")
    except psycopg.Error as exc:
        return f"no PostgreSQL answers at {PG_URL}: {str(exc).strip()[:200]}"
    return None


@contextmanager
def pg_schema(prefix: str = "proute_test") -> Iterator[str]:
    """A fresh schema in the test database (dropped afterwards); yields a store URL on it.

    Each run (and each call) gets its own schema, so concurrent test runs never collide.
    """
    import secrets

    import psycopg

    schema = f"{prefix}_{secrets.token_hex(6)}"
    with psycopg.connect(PG_URL, autocommit=True) as conn:
        conn.execute(f'CREATE SCHEMA "{schema}"')
    sep = "&" if "?" in PG_URL else "?"
    try:
        yield f"{PG_URL}{sep}options=-csearch_path%3D{schema}"
    finally:
        with psycopg.connect(PG_URL, autocommit=True) as conn:
            conn.execute(f'DROP SCHEMA "{schema}" CASCADE')


class TcpProxy:
    """A TCP forwarder to ``127.0.0.1:target`` that can be cut (a database outage).

    :meth:`down` stops listening and aborts every open connection, as a crashed or
    restarting server does; :meth:`up` listens again on the same port.
    """

    def __init__(self, target_port: int) -> None:
        self.target_port = target_port
        self.port = free_port()
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, daemon=True)
        self._thread.start()
        self._server: asyncio.Server | None = None
        self._transports: set[asyncio.BaseTransport] = set()

    def _call(self, coro: Coroutine[Any, Any, T]) -> T:
        return asyncio.run_coroutine_threadsafe(coro, self._loop).result(10.0)

    @staticmethod
    async def _pipe(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            while data := await reader.read(65536):
                writer.write(data)
                await writer.drain()
        except OSError:
            pass
        finally:
            writer.transport.abort()

    async def _handle(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            up_reader, up_writer = await asyncio.open_connection("127.0.0.1", self.target_port)
        except OSError:
            writer.transport.abort()
            return
        self._transports |= {writer.transport, up_writer.transport}
        await asyncio.gather(self._pipe(reader, up_writer), self._pipe(up_reader, writer))

    def up(self) -> None:
        async def start() -> asyncio.Server:
            return await asyncio.start_server(self._handle, "127.0.0.1", self.port)

        self._server = self._call(start())

    def down(self) -> None:
        async def stop() -> None:
            if self._server is not None:
                self._server.close()
            for transport in list(self._transports):
                transport.abort()
            self._transports.clear()

        self._call(stop())
        self._server = None

    def close(self) -> None:
        self.down()
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(timeout=5)
        self._loop.close()


def wait_until(predicate: Callable[[], T], timeout_s: float, what: str, poll_s: float = 0.1) -> T:
    """Poll ``predicate()`` until it returns a truthy value (returned); fail after the bound."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(poll_s)
    raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")
