"""SIGTERM drains planning with 503 + Retry-After; stalled bodies and idle connections close.

Real ``proute serve`` processes (issue 17). Every wait is bounded by a socket timeout or
a deadline; none is a timing assertion.
"""

from __future__ import annotations

import signal
import socket
import threading
import time
from pathlib import Path

import httpx
from svc_helpers import LiveServer, comb


def _raw(server: LiveServer, data: bytes, *, wait_s: float) -> bytes:
    """Send ``data`` on a fresh connection; everything the server sends until it closes."""
    with socket.create_connection(("127.0.0.1", server.port), timeout=wait_s) as sock:
        sock.sendall(data)
        chunks = []
        try:
            while chunk := sock.recv(65536):
                chunks.append(chunk)
        except TimeoutError:
            chunks.append(b"<still open>")
    return b"".join(chunks)


def test_stalled_body_gets_408_and_idle_connection_closes(tmp_path: Path) -> None:
    server = LiveServer(
        tmp_path / "proute.db",
        env_overrides={"PROUTE_BODY_TIMEOUT_S": "1", "PROUTE_KEEP_ALIVE_S": "1"},
    )
    server.start()
    try:
        # a body that promises 100 bytes and sends 10
        head = (
            b"POST /plan HTTP/1.1\r\nHost: x\r\ncontent-type: application/json\r\n"
            b"content-length: 100\r\n\r\n"
        )
        answer = _raw(server, head + b'{"polygon"', wait_s=20)
        assert answer.startswith(b"HTTP/1.1 408"), answer[:300]
        assert b'"code": "body_timeout"' in answer
        assert not answer.endswith(b"<still open>")

        # a finished request on a keep-alive connection, then silence: closed by the server
        get = b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n"
        answer = _raw(server, get, wait_s=20)
        assert answer.startswith(b"HTTP/1.1 200"), answer[:300]
        assert not answer.endswith(b"<still open>")

        # a chunked body that stalls is cut the same way
        chunked = (
            b"POST /plan HTTP/1.1\r\nHost: x\r\ncontent-type: application/json\r\n"
            b'transfer-encoding: chunked\r\n\r\n5\r\n{"pol\r\n'
        )
        answer = _raw(server, chunked, wait_s=20)
        assert answer.startswith(b"HTTP/1.1 408"), answer[:300]
        # and a normal request still works
        with server.client() as client:
            assert client.get("/readyz").status_code == 200
    finally:
        server.kill()


def test_sigterm_during_a_plan_answers_503_with_retry_after(tmp_path: Path) -> None:
    server = LiveServer(tmp_path / "proute.db", env_overrides={"PROUTE_SHUTDOWN_GRACE_S": "30"})
    server.start()
    assert server.process is not None
    body = {
        "polygon": comb(60),
        "seed": 1,
        "rrt": {"time_limit_s": 60, "goal_bias": 0},
        "refine": {"enabled": True, "time_limit_s": 60},
    }
    responses: list[httpx.Response] = []
    sent = threading.Event()

    def post() -> None:
        with server.client(timeout=120) as client:
            sent.set()
            responses.append(client.post("/plan", json=body))

    thread = threading.Thread(target=post, daemon=True)
    try:
        thread.start()
        sent.wait(10)
        # bounded poll until a worker computes the plan (the request is in the pool)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not _worker_busy(server):
            time.sleep(0.1)
        server.process.send_signal(signal.SIGTERM)
        thread.join(timeout=60)
        assert responses, "no answer to the in-flight plan"
        (response,) = responses
        assert response.status_code == 503, response.text[:300]
        assert response.json()["detail"]["code"] == "shutting_down"
        assert int(response.headers["retry-after"]) >= 1
        assert server.process.wait(timeout=60) is not None  # the server then stops
    finally:
        server.kill()


def _worker_busy(server: LiveServer) -> bool:
    """True once a planning worker is busy (a child of the server's session runs)."""
    from test_service_orphans import _busy_worker

    assert server.process is not None
    return _busy_worker(server.process.pid, server.process.pid)
