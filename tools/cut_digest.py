#!/usr/bin/env python3
"""Digest of every polygon's cuts, to show that a change to the cut code changes no cut.

Issue 15 asks for faster cuts that are *identical* to the old ones. For every shared polygon
without holes (``../shared/polygons``, skipped when absent) and the generated families of
``bench/geometry.py`` (combs and spirals) this prints one line: the polygon, n, the number of
cuts and essential cuts, and a SHA-256 over the exact bytes of every cut (vertex, kind,
segment, hit location, pocket interval, chord and ring, chain closure) and of the essential
cuts' indices. Run it on the old tree and on the new one and diff the outputs::

    PYTHONPATH=/path/to/old/tree .venv/bin/python tools/cut_digest.py > before.txt
    .venv/bin/python tools/cut_digest.py > after.txt
    diff before.txt after.txt

(``PYTHONPATH`` comes before the venv's editable install, so the old tree's ``proute`` is
the one imported.)
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.util
import json
import struct
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "polygons"


def _bench_families() -> list[tuple[str, list[list[float]]]]:
    """The comb and spiral polygons of bench/geometry.py (loaded from its file)."""
    spec = importlib.util.spec_from_file_location("bench_geometry", ROOT / "bench" / "geometry.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return [
        ("comb-20", module.comb(20)),
        ("comb-250", module.comb(250)),
        ("spiral-40", module.spiral(40)),
        ("spiral-400", module.spiral(400)),
    ]


def _shared(max_n: int | None) -> list[tuple[str, list[list[float]]]]:
    """(name, vertices) of the shared polygons without holes, in manifest order."""
    manifest = SHARED / "manifest.json"
    if not manifest.is_file():
        return []
    out = []
    for entry in json.loads(manifest.read_text()):
        if entry.get("holes", 0) or (max_n is not None and entry["n"] > max_n):
            continue
        data = json.loads((SHARED / entry["file"]).read_text())
        if not data.get("holes"):
            out.append((entry["name"], data["vertices"]))
    return out


def digest(vertices: list[list[float]]) -> tuple[int, int, int, str]:
    """(n, cuts, essential cuts, SHA-256 of their exact bytes) of one polygon."""
    from proute import Environment

    env = Environment(vertices)
    h = hashlib.sha256()
    cuts = env.cuts
    closures = env._cut_set.closures
    for cut, closure in zip(cuts, closures, strict=True):
        h.update(struct.pack("<qq", cut.index, cut.vertex))
        h.update(cut.kind.encode())
        h.update(np.ascontiguousarray(cut.segment, dtype=np.float64).tobytes())
        h.update(struct.pack("<dddd", cut.hit, cut.pocket.start, cut.pocket.end, 0.0))
        h.update(np.ascontiguousarray(cut.pocket.chord, dtype=np.float64).tobytes())
        h.update(np.ascontiguousarray(cut.pocket.ring, dtype=np.float64).tobytes())
        h.update(struct.pack("<dd", *closure))
    essential = env.essential_cuts
    h.update(np.array([c.index for c in essential], dtype=np.int64).tobytes())
    return env.n, len(cuts), len(essential), h.hexdigest()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-n", type=int, default=None, help="skip larger shared polygons")
    args = parser.parse_args(argv)
    for name, vertices in _shared(args.max_n) + _bench_families():
        n, c, e, hexdigest = digest(vertices)
        print(f"{name:<40}{n:>6}{c:>6}{e:>6}  {hexdigest}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
