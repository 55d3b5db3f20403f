"""``proute plan``: input formats and exit statuses (0, 2, 3)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from svc_helpers import L_SHAPE, REPO, SQUARE


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "service.cli", *args],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.mark.parametrize(
    "content",
    [
        L_SHAPE,
        {"type": "Polygon", "coordinates": [[*L_SHAPE, L_SHAPE[0]]]},
        {
            "type": "Feature",
            "properties": {},
            "geometry": {"type": "Polygon", "coordinates": [L_SHAPE]},
        },
        {"name": "l", "vertices": L_SHAPE, "holes": []},
    ],
    ids=["points", "geojson", "feature", "shared_format"],
)
@pytest.mark.slow
def test_plan_formats(tmp_path: Path, content: object) -> None:
    path = tmp_path / "polygon.json"
    path.write_text(json.dumps(content))
    done = _run("plan", str(path), "--seed", "5", "--no-refine")
    assert done.returncode == 0, done.stderr
    doc = json.loads(done.stdout)
    assert doc["seed"] == 5
    assert len(doc["essential_cuts"]) == 2


@pytest.mark.slow
def test_plan_svg(tmp_path: Path) -> None:
    pytest.importorskip("proute.render")
    import xml.etree.ElementTree as ET

    path, svg = tmp_path / "square.json", tmp_path / "out.svg"
    path.write_text(json.dumps(SQUARE))
    done = _run("plan", str(path), "--svg", str(svg))
    assert done.returncode == 0, done.stderr
    assert ET.parse(svg).getroot().tag.endswith("svg")


@pytest.mark.parametrize(
    ("content", "status", "needle"),
    [
        ("{not json", 2, "invalid input"),
        (json.dumps([[0, 0], [1, 1]]), 2, "too_few_vertices"),
        (json.dumps([[0, 0], [10, 10], [10, 0], [0, 10]]), 2, "self_intersection"),
        # issue 19: holes are planned; a hole outside the outer ring is refused by name
        (json.dumps({"vertices": SQUARE, "holes": [[[14, 4], [16, 4], [16, 6]]]}), 2, "hole"),
        (json.dumps({"what": 1}), 2, "vertices"),
    ],
    ids=["not_json", "two_points", "bowtie", "holes", "unknown_object"],
)
@pytest.mark.slow
def test_plan_invalid_input(tmp_path: Path, content: str, status: int, needle: str) -> None:
    path = tmp_path / "bad.json"
    path.write_text(content)
    done = _run("plan", str(path))
    assert done.returncode == status
    assert needle in done.stderr
    assert done.stdout == ""


@pytest.mark.slow
def test_plan_budget_exhausted_exit_3(tmp_path: Path) -> None:
    from service.cli import EXIT_BUDGET

    path = tmp_path / "l.json"
    path.write_text(json.dumps(L_SHAPE))
    code = (
        "import sys; import service.cli as cli; from service.schemas import RRTRequestOptions;"
        "RRTRequestOptions.model_fields['max_iterations'].default = 1;"
        "RRTRequestOptions.model_fields['goal_bias'].default = 0.0;"
        "RRTRequestOptions.model_fields['step'].default = 0.001;"
        "RRTRequestOptions.model_rebuild(force=True);"
        # past the iteration cap the RRT joins open cuts by shortest paths while time is
        # left (proute.cut_paths, issue 15): switched off here, so the cap binds (a tiny
        # time budget instead made the outcome depend on the machine's speed)
        "import proute.rrt as rrt; rrt.connect_open_cuts = lambda *a, **k: 0;"
        f"sys.exit(cli.main(['plan', {str(path)!r}, '--seed', '1']))"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == EXIT_BUDGET, done.stderr
    assert "budget" in done.stderr


def _run_on_terminal(*args: str) -> tuple[int, str, str]:
    """Run ``proute`` with standard error on a pseudo-terminal: (status, stdout, stderr)."""
    import os
    import pty

    leader, follower = pty.openpty()
    try:
        done = subprocess.run(
            [sys.executable, "-m", "service.cli", *args],
            cwd=REPO,
            stdout=subprocess.PIPE,
            stderr=follower,
            text=True,
            timeout=120,
        )
        os.close(follower)
        follower = -1
        chunks = []
        while True:
            try:
                chunk = os.read(leader, 65536)
            except OSError:  # EIO: the terminal's other end is closed and drained
                break
            if not chunk:
                break
            chunks.append(chunk)
    finally:
        if follower >= 0:
            os.close(follower)
        os.close(leader)
    return done.returncode, done.stdout, b"".join(chunks).decode(errors="replace")


@pytest.mark.slow
def test_plan_progress_bar_on_a_terminal_only(tmp_path: Path) -> None:
    from service.cli import main  # noqa: F401 - the module the subprocess runs

    path = tmp_path / "l.json"
    path.write_text(json.dumps(L_SHAPE))
    status, out, err = _run_on_terminal("plan", str(path), "--seed", "1", "--no-refine")
    assert status == 0 and json.loads(out)["seed"] == 1
    assert "proute: planning 6 vertices" in err and "100%|" in err and "done" in err
    status, _, err = _run_on_terminal("plan", str(path), "--no-refine", "--no-progress")
    assert status == 0 and "%|" not in err
    piped = _run("plan", str(path), "--seed", "1", "--no-refine")
    assert piped.returncode == 0 and "%|" not in piped.stderr


@pytest.mark.slow
def test_plan_time_limit_option(tmp_path: Path) -> None:
    """--time-limit bounds the whole plan; a bad one is exit 2 naming the option."""
    path = tmp_path / "l.json"
    path.write_text(json.dumps(L_SHAPE))
    done = _run("plan", str(path), "--seed", "1", "--time-limit", "30")
    assert done.returncode == 0, done.stderr
    doc = json.loads(done.stdout)
    assert [s["status"] for s in doc["stages"]] == ["done"] * len(doc["stages"])
    bad = _run("plan", str(path), "--time-limit", "0")
    assert bad.returncode == 2
    assert "time_limit_s" in bad.stderr
