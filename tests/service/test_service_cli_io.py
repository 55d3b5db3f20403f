"""``proute --version``, ``-`` for standard input, and simulate on an unbounded plan."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from svc_helpers import L_SHAPE, REPO

from proute import __version__


def _run(*args: str, stdin: str | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "service.cli", *args],
        cwd=REPO,
        capture_output=True,
        text=True,
        input=stdin,
        timeout=180,
    )


def test_version() -> None:
    done = _run("--version")
    assert done.returncode == 0
    assert done.stdout.strip() == f"proute {__version__}"


@pytest.mark.slow
def test_plan_and_simulate_read_standard_input(tmp_path: Path) -> None:
    collection = {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "geometry": {"type": "Polygon", "coordinates": [L_SHAPE]}}
        ],
    }
    planned = _run("plan", "-", "--seed", "3", "--no-refine", stdin=json.dumps(collection))
    assert planned.returncode == 0, planned.stderr
    doc = json.loads(planned.stdout)
    assert doc["seed"] == 3 and doc["summary"]["feasible"] is True
    simulated = _run(
        "simulate", "-", "--intruder", "greedy_escape", "--steps", "20", stdin=planned.stdout
    )
    assert simulated.returncode == 0, simulated.stderr
    metrics = json.loads(simulated.stdout)
    assert metrics["steps"] == 20 and metrics["strategy"] == "greedy_escape"


@pytest.mark.slow
def test_simulate_refuses_an_unbounded_plan_without_a_guard_speed(tmp_path: Path) -> None:
    planned = _run("plan", "-", "--seed", "3", "--no-refine", stdin=json.dumps(L_SHAPE))
    assert planned.returncode == 0, planned.stderr
    doc = json.loads(planned.stdout)
    doc["speeds"].update(
        bounded=False, v_prime=None, rho=None, unbounded_reason="D_ij = 0 for pair (0, 1)"
    )
    path = tmp_path / "unbounded.json"
    path.write_text(json.dumps(doc))
    refused = _run("simulate", str(path), "--intruder", "greedy_escape", "--steps", "20")
    assert refused.returncode == 2
    assert "v' is unbounded" in refused.stderr and "D_ij = 0 for pair (0, 1)" in refused.stderr
    assert "--guard-speed" in refused.stderr and refused.stdout == ""
    allowed = _run(
        "simulate", str(path), "--intruder", "greedy_escape", "--steps", "20", "--guard-speed", "2"
    )
    assert allowed.returncode == 0, allowed.stderr
    assert json.loads(allowed.stdout)["guard_speed"] == 2.0
