"""RRT vertex rate of Algorithm 1 against OMPL's RRT on the same polygons (issue 3).

Run: ``.venv/bin/python bench/rrt_ompl.py`` (needs ``pip install ompl``, the optional
``bench`` extra; prints a note and exits 0 without it).

Both planners get the same polygon, the same step (our default c_r as OMPL's range) and a
Python validity check (OMPL: point-in-P per state, discrete motion checking at 1% of the
extent; ours: the grid/clearance segment checker). OMPL grows for a fixed time toward an
unreachable goal; ours runs Algorithm 1 (paper's beta = 0, no truncation, and the
default) to completion over several seeds. Rates are vertices per second of wall time,
measured in the same run; the ratio is ours / OMPL's.

One run on a quiet machine after the RRT's inner steps were compiled (proute/rrt.py:
``_blocked_kernel``, ``_first_crossing_kernel``, ``_tail_nearest``): default/OMPL
0.79-2.27, paper/OMPL 0.40-3.05 over the five polygons (before: 0.25-0.55).
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
POLYGONS = ROOT / ".." / "shared" / "polygons"
FILES = [
    "agplib_orthorand/random-40-1.json",
    "agplib_simplerand/randsimple-40-1.json",
    "agplib_rvk/randvon-40-1.json",
    "officelike_scot/simple_40_1.json",
    "agplib_orthorand/random-100-1.json",
]


def ompl_rate(env, step: float, seconds: float) -> float:  # type: ignore[no-untyped-def]
    """Vertices per second of OMPL's RRT with a Python point-validity check."""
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
    si.setStateValidityCheckingResolution(0.01)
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
    planner.setProblemDefinition(pdef)
    planner.setup()
    started = time.perf_counter()
    planner.solve(seconds)
    elapsed = time.perf_counter() - started
    data = ob.PlannerData(si)
    planner.getPlannerData(data)
    return data.numVertices() / elapsed


def ours_rate(env, options, seeds: int) -> float:  # type: ignore[no-untyped-def]
    """Vertices per second of Algorithm 1 over ``seeds`` runs."""
    from proute.rrt import grow_rrt

    vertices = 0
    seconds = 0.0
    for seed in range(seeds):
        r = grow_rrt(env, seed=seed, options=options)
        vertices += r.route.n_vertices
        seconds += r.seconds
    return vertices / seconds


def main() -> int:
    """Print the table."""
    try:
        import ompl
    except ImportError:
        print("ompl is not installed (pip install ompl): nothing to compare")
        return 0
    from proute.geometry import Environment
    from proute.rrt import RRTOptions, default_step

    print(
        f"{'polygon':40} {'n':>5} {'OMPL v/s':>9} {'paper v/s':>10} {'dflt v/s':>9} "
        f"{'paper/OMPL':>10} {'dflt/OMPL':>9}"
    )
    for name in FILES:
        path = POLYGONS / name
        if not path.is_file():
            continue
        env = Environment(json.loads(path.read_text())["vertices"])
        step = default_step(env)
        ompl = ompl_rate(env, step, 2.0)
        paper = ours_rate(env, RRTOptions(goal_bias=0.0, truncate=False), 5)
        default = ours_rate(env, RRTOptions(), 5)
        print(
            f"{name:40} {env.n:>5} {ompl:>9.0f} {paper:>10.0f} {default:>9.0f} "
            f"{paper / ompl:>10.2f} {default / ompl:>9.2f}"
        )
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
