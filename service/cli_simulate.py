"""``proute simulate PLAN.json --intruder STRATEGY``: the tracking simulator (SPEC.md 10).

Prints the metrics of :func:`proute.simulate.simulate` as JSON on standard output; with
``--svg OUT.svg`` also writes the two trajectories and the first loss. Exit status: 0 on
success, 2 for invalid input (message on standard error).

A plan whose v' is unbounded certifies no guard speed; simulating it at "v'" let the
guard move without a speed limit and report 100 % line of sight, which is not a tracking
result. Such a plan is refused unless ``--guard-speed`` is given (issue 17).

Hook it into :data:`service.cli.COMMANDS` with ``add_simulate_command``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

__all__ = ["add_simulate_command"]

EXIT_OK = 0
EXIT_INVALID = 2


def _cmd_simulate(args: argparse.Namespace) -> int:
    from proute.errors import ProuteError
    from proute.render import trajectories_svg
    from proute.simulate import simulate
    from proute.tracking import TrackingContext
    from service.cli_input import read_input

    try:
        doc = json.loads(read_input(args.plan))
        speeds = doc.get("speeds") or {}
        if args.guard_speed is None and args.guard == "paper" and not speeds.get("bounded", True):
            sys.stderr.write(
                "proute simulate: the plan's v' is unbounded (no guard speed is certified: "
                f"{speeds.get('unbounded_reason', 'see speeds.pairs')}); give --guard-speed V "
                "to simulate a guard of speed V anyway\n"
            )
            return EXIT_INVALID
        ctx = TrackingContext.from_document(doc)
        script = json.loads(Path(args.script).read_text()) if args.script else None
        guard_speed = args.guard_speed
        if args.guard == "game" and guard_speed is None:  # the plan's certified game speed
            guard_speed = ((doc.get("speeds") or {}).get("game") or {}).get("v_conservative")
        result = simulate(
            ctx,
            args.intruder,
            guard_speed=guard_speed,
            dt=args.dt,
            steps=args.steps,
            seed=args.seed,
            script=script,
            rule=args.rule,
            guard=args.guard,
        )
    except (OSError, ValueError) as exc:
        sys.stderr.write(f"proute simulate: {exc}\n")
        return EXIT_INVALID
    except ProuteError as exc:
        sys.stderr.write(f"proute simulate: {exc.code}: {exc.message}\n")
        return EXIT_INVALID
    sys.stdout.write(json.dumps(result.to_dict(), indent=2) + "\n")
    if args.svg:
        loss = result.first_loss
        svg = trajectories_svg(
            ctx.env.vertices,
            result.guard_path,
            result.intruder_path,
            None if loss is None else loss["step"],  # guard_path[step] is loss["guard"]
            route=ctx.route,
        )
        Path(args.svg).write_text(svg)
    return EXIT_OK


def add_simulate_command(subparsers: Any) -> None:
    """Add the ``simulate`` sub-command to an argparse sub-parsers object."""
    from proute.simulate import STRATEGIES
    from proute.tracking import RULES

    p = subparsers.add_parser("simulate", help="simulate an intruder against a plan's guard")
    p.add_argument(
        "plan", metavar="PLAN.json", help="a plan document (proute plan's output), - for stdin"
    )
    p.add_argument("--intruder", required=True, choices=STRATEGIES, help="intruder strategy")
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--dt", type=float, default=0.05)
    p.add_argument(
        "--guard-speed",
        type=float,
        default=None,
        help="v_g (default: v'; required when v' is unbounded)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--rule", choices=RULES, default=None, help="Algorithm 4's selection rule (default: margin)"
    )
    p.add_argument(
        "--guard",
        choices=("paper", "game"),
        default="paper",
        help="guard strategy: Algorithms 3-4 (paper) or the pursuit game's policy (game; "
        "--guard-speed defaults to the plan's speeds.game.v_conservative, else v')",
    )
    p.add_argument("--script", metavar="POINTS.json", default=None, help="for 'scripted'")
    p.add_argument("--svg", metavar="OUT.svg", default=None)
    p.set_defaults(func=_cmd_simulate)
