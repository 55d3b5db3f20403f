"""Strip the project's own line from a pip-compile lock and stamp it with pyproject's deps.

``python tools/lockstamp.py --strip-self LOCK`` rewrites LOCK; ``dependency_digest()`` is
what ``tests/test_packaging.py`` compares with the stamp (a lock made from other
dependencies than pyproject.toml's fails CI).
"""

from __future__ import annotations

import hashlib
import json
import re
import sys
import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
STAMP = "# pyproject-dependencies-sha256: "


def dependency_digest(pyproject: Path = REPO / "pyproject.toml") -> str:
    """sha256 of pyproject's dependencies and optional dependencies (canonical JSON)."""
    project = tomllib.loads(pyproject.read_text())["project"]
    table = {
        "dependencies": project.get("dependencies", []),
        "optional-dependencies": project.get("optional-dependencies", {}),
        "requires-python": project.get("requires-python"),
    }
    return hashlib.sha256(json.dumps(table, sort_keys=True).encode()).hexdigest()


def strip_self(lock: Path) -> None:
    """Drop ``proute @ file://...`` (and pip-compile's warning about it); add the stamp."""
    lines = lock.read_text().splitlines()
    out: list[str] = []
    in_self = False
    for line in lines:
        if line.startswith(STAMP) or line.startswith(
            ("# WARNING: pip install will require", "# Consider using a hashable URL")
        ):
            continue
        if re.match(r"^proute @ ", line):
            in_self = True  # drop it and its indented "# via" lines
            continue
        if in_self and line.startswith("    "):
            continue
        in_self = False
        out.append(line)
    out.insert(0, STAMP + dependency_digest())
    lock.write_text("\n".join(out) + "\n")


if __name__ == "__main__":
    if len(sys.argv) != 3 or sys.argv[1] != "--strip-self":
        sys.exit("usage: lockstamp.py --strip-self LOCK")
    strip_self(Path(sys.argv[2]))
