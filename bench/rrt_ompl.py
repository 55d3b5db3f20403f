"""RRT vertex rate of Algorithm 1 against OMPL's RRT with the same exact checker (issue 15).

Run: ``.venv/bin/python bench/rrt_ompl.py`` (needs ``pip install -e '.[bench]'`` for OMPL;
prints a note and exits 0 without it).

Like for like: both planners grow a tree in the same polygon with

- the same validity check: OMPL's motion validator is a Python ``ob.MotionValidator``
  whose ``checkMotion`` calls our compiled :meth:`proute.rrt.ValidityChecker.blocked_at`
  (the segment test Algorithm 1 uses; OMPL keeps no per-vertex data, so it passes
  clearance 0 and the grid decides, where ours passes the nearest vertex's clearance);
- the same step: our default c_r as OMPL's range;
- goal bias 0 on both sides (ours: the paper's beta = 0, no truncation); OMPL grows
  toward an unreachable goal, so it never stops early;
- the same time budget: per polygon, OMPL runs as long as our mean run (Algorithm 1 stops
  when every essential cut is touched; both trees then have similar sizes, so their
  nearest-neighbour costs are comparable).

Rates are tree vertices per second of wall time, measured in the same run; the ratio is
ours / OMPL's. Also printed: our median iterations and how many seeds reached every cut.
"""

from __future__ import annotations

import json
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
POLYGONS = ROOT / ".." / "shared" / "polygons"
FILES = [
    "agplib_orthorand/random-40-1.json",
    "agplib_simplerand/randsimple-40-1.json",
    "agplib_rvk/randvon-40-1.json",
    "officelike_scot/simple_40_1.json",
    "agplib_orthorand/random-100-1.json",
    "buildings/office-17-3.json",
    "agplib_simplerand/randsimple-200-1.json",
    "agplib_rvk/randvon-200-1.json",
]
SEEDS = 3


def ompl_rate(env: Any, checker: Any, step: float, seconds: float) -> tuple[float, int]:
    """(vertices per second, vertices) of OMPL's RRT with our segment checker."""
    import numpy as np
    from ompl import base as ob
    from ompl import geometric as og

    space = ob.RealVectorStateSpace(2)
    bounds = ob.RealVectorBounds(2)
    bounds.setLow(0, env.bounds[0])
    bounds.setLow(1, env.bounds[1])
    bounds.setHigh(0, env.bounds[2])
    bounds.setHigh(1, env.bounds[3])
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)
    si.setStateValidityChecker(lambda s: env.contains_point((s[0], s[1])))

    class Segments(ob.MotionValidator):  # type: ignore[misc]
        """checkMotion(s1, s2): our compiled blocked_at on [s1, s2], clearance 0."""

        def checkMotion(self, s1: Any, s2: Any, *rest: Any) -> bool:
            a = np.array((s1[0], s1[1]))
            b = np.array((s2[0], s2[1]))
            return checker.blocked_at(a, b, 0.0) is None

    validator = Segments(si)
    si.setMotionValidator(validator)
    si.setup()
    cut = env.essential_cuts[0].segment
    start = si.allocState()
    start[0], start[1] = float(cut[:, 0].mean()), float(cut[:, 1].mean())
    goal = si.allocState()
    goal[0], goal[1] = env.bounds[0] - 1.0, env.bounds[1] - 1.0  # outside: never reached
    pdef = ob.ProblemDefinition(si)
    pdef.setStartAndGoalStates(start, goal, 1e-9)
    planner = og.RRT(si)
    planner.setRange(step)
    planner.setGoalBias(0.0)
    planner.setProblemDefinition(pdef)
    planner.setup()
    started = time.perf_counter()
    planner.solve(seconds)
    elapsed = time.perf_counter() - started
    data = ob.PlannerData(si)
    planner.getPlannerData(data)
    return data.numVertices() / elapsed, data.numVertices()


def main() -> int:
    """Print the table."""
    try:
        import ompl
    except ImportError:
        print("ompl is not installed (pip install -e '.[bench]'): nothing to compare")
        return 0
    from ompl import util as ou

    from proute.geometry import Environment
    from proute.rrt import RRTOptions, ValidityChecker, default_step, grow_rrt, warm_up

    ou.setLogLevel(ou.LOG_WARN)
    warm_up()
    print(f"load average {os.getloadavg()[0]:.2f} (1 min) at start")
    print(
        f"{'polygon':40} {'n':>5} {'budget s':>8} {'ours v/s':>9} {'OMPL v/s':>9} "
        f"{'ours/OMPL':>9} {'ours V':>7} {'OMPL V':>7} {'iters':>7} {'ok':>4}"
    )
    for name in FILES:
        path = POLYGONS / name
        if not path.is_file():
            continue
        env = Environment(json.loads(path.read_text())["vertices"])
        checker = ValidityChecker(env)
        step = default_step(env)
        # the step given (the default c_r, computed once): the same tree as step=None
        options = RRTOptions(goal_bias=0.0, truncate=False, step=step)
        vertices = 0
        seconds = 0.0
        iterations = []
        ok = 0
        for seed in range(SEEDS):
            r = grow_rrt(env, seed=seed, options=options, checker=checker)
            vertices += r.route.n_vertices
            seconds += r.seconds
            iterations.append(r.iterations)
            ok += r.status == "success"
        budget = max(seconds / SEEDS, 0.2)
        ompl, ompl_v = ompl_rate(env, checker, step, budget)
        ours = vertices / seconds
        print(
            f"{name:40} {env.n:>5} {budget:>8.2f} {ours:>9.0f} {ompl:>9.0f} "
            f"{ours / ompl:>9.2f} {vertices // SEEDS:>7} {ompl_v:>7} "
            f"{int(statistics.median(iterations)):>7} {ok:>2}/{SEEDS}"
        )
        sys.stdout.flush()
    print(f"load average {os.getloadavg()[0]:.2f} (1 min) at end")
    return 0


if __name__ == "__main__":
    sys.exit(main())
