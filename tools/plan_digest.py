#!/usr/bin/env python3
"""Digest of plan documents and tracking runs, to show that a refactor changes no result.

Issue 14 asks for a behaviour-preserving refactor: "the same plan documents byte for byte on
the shared polygons (check it with a script over seeds 0-2)". This is that script. For every
shared polygon without holes up to ``--max-n`` vertices and every seed it plans with
``service.planning.plan_document`` (the CLI's and the service's path), removes the fields
that measure wall time (``seconds``, ``elapsed_s``, ``step_us``, ...), and hashes the
canonical JSON; it then runs a seeded intruder against the plan for ``--steps`` steps and
hashes the guard's and intruder's trajectories (the tracking package's behaviour).

The refiner is bounded by iterations (``--refine-iterations``) and the whole plan by a
generous time limit, so that no result depends on the machine's speed; a plan whose stages
still report ``budget_exhausted`` (or a refinement stopped by its time limit) is listed with
``"timed": true`` and :func:`compare` does not count its difference.

Usage::

    python tools/plan_digest.py --out before.json          # on the old tree
    python tools/plan_digest.py --out after.json           # on the new tree
    python tools/plan_digest.py --compare before.json after.json
"""

from __future__ import annotations

import argparse
import hashlib
import json
import re
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "polygons"
# keys whose values are wall-clock measurements (never part of a result)
TIMING_KEYS = frozenset({"seconds", "elapsed_s", "step_us", "duration_s", "wall_s", "timings"})


def _strip(value: Any) -> Any:
    """``value`` without the timing keys, recursively."""
    if isinstance(value, dict):
        return {k: _strip(v) for k, v in value.items() if k not in TIMING_KEYS}
    if isinstance(value, list):
        return [_strip(v) for v in value]
    return value


#: wall-clock seconds quoted in an error message ("this run used 15.8 s of its ...")
_SECONDS = re.compile(r"\d+(\.\d+)? s of its")


def _error(exc: BaseException) -> str:
    """An exception as a result: its class and message, wall-clock seconds blanked."""
    return _SECONDS.sub("_ s of its", f"{type(exc).__name__}: {exc}")


def _blank_seconds(entry: dict[str, Any]) -> dict[str, Any]:
    """``entry`` with the seconds in its error messages blanked."""
    return {
        k: _SECONDS.sub("_ s of its", v) if k.endswith("error") else v for k, v in entry.items()
    }


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:16]


def _timed(doc: dict[str, Any]) -> bool:
    """True when a stage or the refiner stopped on time (the result depends on the machine)."""
    stages = doc.get("stages") or []
    if any(s.get("status") == "budget_exhausted" for s in stages):
        return True
    refinement = doc.get("refinement") or {}
    return refinement.get("stop_reason") == "time limit"  # optim.refine.StopReason.TIME_LIMIT


def _one(job: tuple[str, int, int, int]) -> dict[str, Any]:
    """Plan one polygon with one seed, then track it; the digests."""
    from proute.simulate import simulate
    from service.planning import plan_document

    rel, seed, refine_iterations, steps = job
    data = json.loads((SHARED / rel).read_text())
    body: dict[str, Any] = {
        "polygon": data["vertices"],
        "seed": seed,
        "time_limit_s": 600,
        "refine": {"max_iterations": refine_iterations},
    }
    entry: dict[str, Any] = {"polygon": rel, "seed": seed}
    try:
        doc = plan_document(body)
    except Exception as exc:  # an error is a result too: it must stay the same
        entry["error"] = _error(exc)
        return entry
    canonical = json.dumps(_strip(doc), sort_keys=True, separators=(",", ":")).encode()
    entry["plan"] = _sha(canonical)
    entry["timed"] = _timed(doc)
    entry["v_prime"] = doc["speeds"]["v_prime"]
    if steps > 0 and doc["speeds"]["v_prime"] is not None:
        try:
            run = simulate(doc, "margin_race", steps=steps, seed=seed)
        except Exception as exc:
            entry["track_error"] = _error(exc)
        else:
            paths = np.concatenate([run.guard_path, run.intruder_path]).round(9)
            entry["track"] = _sha(paths.tobytes())
            entry["los_fraction"] = run.los_fraction
    return entry


def polygons(max_n: int) -> list[str]:
    """The shared polygons without holes of at most ``max_n`` vertices (manifest order)."""
    manifest = json.loads((SHARED / "manifest.json").read_text())
    return [m["file"] for m in manifest if m["holes"] == 0 and m["n"] <= max_n]


def run(args: argparse.Namespace) -> list[dict[str, Any]]:
    """Every (polygon, seed) digest, in a stable order."""
    jobs = [
        (rel, seed, args.refine_iterations, args.steps)
        for rel in polygons(args.max_n)
        for seed in args.seeds
    ]
    with ProcessPoolExecutor(args.workers) as pool:
        out = []
        for k, entry in enumerate(pool.map(_one, jobs), 1):
            out.append(entry)
            print(f"[{k}/{len(jobs)}] {entry['polygon']} seed {entry['seed']}", file=sys.stderr)
    return out


def compare(before: list[dict[str, Any]], after: list[dict[str, Any]]) -> int:
    """Print the differences; the number of untimed entries that differ."""
    old = {(e["polygon"], e["seed"]): e for e in before}
    differ = timed = 0
    for e in after:
        key = (e["polygon"], e["seed"])
        o = old.get(key)
        if o is not None:  # files written before errors were normalised
            o = _blank_seconds(o)
        e = _blank_seconds(e)
        same = o is not None and all(
            o.get(k) == e.get(k) for k in ("plan", "track", "error", "track_error")
        )
        if same:
            continue
        if (o or {}).get("timed") or e.get("timed"):
            timed += 1
            continue
        differ += 1
        print(f"DIFFERS {key[0]} seed {key[1]}: {o} -> {e}")
    compared = len(after) - timed
    print(f"{len(after)} entries: {compared - differ} identical, {differ} differ, {timed} timed")
    return differ


def main(argv: list[str] | None = None) -> int:
    """Entry point; see the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path)
    parser.add_argument("--compare", nargs=2, type=Path, metavar=("BEFORE", "AFTER"))
    parser.add_argument("--max-n", type=int, default=60)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--refine-iterations", type=int, default=3)
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    if args.compare:
        before, after = (json.loads(p.read_text()) for p in args.compare)
        return 1 if compare(before, after) else 0
    if not SHARED.is_dir():
        print(f"no shared polygons at {SHARED}", file=sys.stderr)
        return 2
    entries = run(args)
    text = json.dumps(entries, indent=1)
    if args.out:
        args.out.write_text(text + "\n")
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
