"""kill -9 of the server leaves no process behind (issue 17), even with a plan in flight.

The server runs in its own session (``LiveServer`` starts it with ``start_new_session``),
so every process it ever forked (fork server, planning workers, resource tracker) carries
its session id: after SIGKILL of the server's pid alone (not its group), no process of
that session may remain.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from pathlib import Path

import httpx
import pytest
from svc_helpers import LiveServer, comb

from service.workers import die_with_parent

pytestmark = pytest.mark.skipif(
    not sys.platform.startswith("linux"), reason="parent-death signals are Linux's (prctl)"
)

#: Seconds for the kernel to deliver the parent-death signals down the chain.
GONE_WITHIN_S = 20.0


def _session_members(sid: int) -> list[tuple[int, str]]:
    """``(pid, command)`` of every live process in session ``sid`` (from /proc)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        # fields after the parenthesised command: state ppid pgrp session ...
        fields = stat.rsplit(")", 1)[1].split()
        if fields[0] != "Z" and int(fields[3]) == sid:
            found.append((int(entry.name), cmdline[:120]))
    return found


def test_die_with_parent_is_available_here() -> None:
    assert die_with_parent(signal.SIGKILL) is True  # this test process: harmless
    assert die_with_parent(0) is True  # and cleared again (signal 0: none)


def test_kill_9_of_the_server_leaves_no_process(tmp_path: Path) -> None:
    server = LiveServer(tmp_path / "proute.db")
    server.start()
    assert server.process is not None
    sid = server.process.pid
    try:
        members = _session_members(sid)
        # the server, the fork server, two workers and the resource tracker
        assert len(members) >= 4, members

        # a plan that keeps a worker busy for many seconds
        body = {
            "polygon": comb(60),
            "seed": 1,
            "rrt": {"time_limit_s": 60, "goal_bias": 0},
            "refine": {"enabled": True, "time_limit_s": 60},
        }
        errors: list[BaseException] = []

        def post() -> None:
            try:
                httpx.post(f"{server.base_url}/plan", json=body, timeout=120)
            except httpx.TransportError:
                pass  # the server is killed under it
            except BaseException as exc:  # pragma: no cover - reported below
                errors.append(exc)

        thread = threading.Thread(target=post, daemon=True)
        thread.start()
        busy_deadline = time.monotonic() + 30
        while time.monotonic() < busy_deadline and not _busy_worker(sid, server.process.pid):
            time.sleep(0.1)  # bounded poll for the plan to reach a worker
        os.kill(server.process.pid, signal.SIGKILL)  # the server alone, not its group
        server.process.wait(timeout=10)

        deadline = time.monotonic() + GONE_WITHIN_S
        left = _session_members(sid)
        while left and time.monotonic() < deadline:
            time.sleep(0.1)  # bounded poll for the kernel's parent-death signals
            left = _session_members(sid)
        assert left == [], f"left behind after kill -9 of the server: {left}"
        thread.join(timeout=10)
        assert errors == []
    finally:
        for pid, _ in _session_members(sid):  # never leak processes from a failed run
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        server.process = None


def _busy_worker(sid: int, server_pid: int) -> bool:
    """True when some process of the session other than the server uses the CPU."""
    for pid, _ in _session_members(sid):
        if pid == server_pid:
            continue
        try:
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if fields[0] == "R":
            return True
    return False
