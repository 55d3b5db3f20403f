"""The locks match pyproject.toml, and ``proute`` works without its extras (issue 17).

CI runs this: a dependency changed in pyproject.toml without ``tools/lock.sh`` fails here.
"""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from packaging.markers import default_environment
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tools"))
from lockstamp import STAMP, dependency_digest  # noqa: E402

LOCKS = {"all": REPO / "requirements.lock", "dev": REPO / "requirements-dev.lock"}


def _pins(lock: Path) -> dict[str, tuple[str, int]]:
    """``{name: (version, number of hashes)}`` of a pip-compile lock."""
    pins: dict[str, tuple[str, int]] = {}
    current = None
    for line in lock.read_text().splitlines():
        match = re.match(r"^([A-Za-z0-9_.\-]+)==([^ \\]+)", line)
        if match:
            current = canonicalize_name(match[1])
            pins[current] = (match[2], 0)
        elif current and "--hash=sha256:" in line:
            version, hashes = pins[current]
            pins[current] = (version, hashes + 1)
    return pins


def _requirements(extra: str) -> list[Requirement]:
    """The direct requirements of ``proute[extra]``, self-references expanded."""
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    optional = project["optional-dependencies"]
    out = [Requirement(r) for r in project["dependencies"]]
    todo, done = [extra], set()
    while todo:
        name = todo.pop()
        if name in done:
            continue
        done.add(name)
        for text in optional[name]:
            req = Requirement(text)
            if canonicalize_name(req.name) == "proute":
                todo.extend(req.extras)
            else:
                out.append(req)
    return out


@pytest.mark.parametrize("extra", LOCKS)
def test_lock_was_made_from_this_pyproject(extra: str) -> None:
    first = LOCKS[extra].read_text().splitlines()[0]
    assert first == STAMP + dependency_digest(), (
        f"{LOCKS[extra].name} was generated from other dependencies than pyproject.toml's: "
        "run tools/lock.sh"
    )


@pytest.mark.parametrize("extra", LOCKS)
def test_lock_pins_every_requirement_with_hashes(extra: str) -> None:
    pins = _pins(LOCKS[extra])
    env = default_environment()
    for req in _requirements(extra):
        if req.marker is not None and not req.marker.evaluate(env):
            continue
        name = canonicalize_name(req.name)
        assert name in pins, f"{req} is not in {LOCKS[extra].name}"
        assert req.specifier.contains(pins[name][0], prereleases=True), (req, pins[name])
    assert "proute" not in pins  # installed from the working tree
    assert all(hashes >= 1 for _, hashes in pins.values()), pins


def test_dev_lock_pins_the_runtime_versions() -> None:
    runtime, dev = _pins(LOCKS["all"]), _pins(LOCKS["dev"])
    assert {k: v[0] for k, v in runtime.items()} == {k: dev[k][0] for k in runtime}


def test_proute_plans_without_casadi_or_a_web_framework() -> None:
    blocked = ["casadi", "fastapi", "starlette", "pydantic", "uvicorn", "optim", "service"]
    code = (
        "import sys\n"
        f"for name in {blocked!r}: sys.modules[name] = None  # import raises ImportError\n"
        "import proute, proute.pipeline, proute.tracking, proute.render\n"
        "p = proute.pipeline.plan([[0,0],[10,0],[10,4],[4,4],[4,10],[0,10]], seed=1)\n"
        "assert p.to_dict()['speeds']['bounded']\n"
        "print(proute.__version__)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=REPO
    )
    assert done.returncode == 0, done.stderr[-2000:]


def test_license_is_an_spdx_expression() -> None:
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    assert project["license"] == "MIT"  # the table form is deprecated by setuptools
