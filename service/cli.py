"""The ``proute`` command line: ``plan``, ``serve``, ``simulate`` and ``batch``.

Extension point: every sub-command is a function in :data:`COMMANDS` that receives the
argparse sub-parsers object, adds its parser and sets ``func`` (a callable taking the
parsed ``argparse.Namespace`` and returning the exit status). To add ``proute simulate``,
write ``def _add_simulate(subparsers) -> None`` (here or in another module of package
``service``) and append it to :data:`COMMANDS`.

Exit status of ``plan`` (API.md): 0 success, 2 invalid input (message on stderr), 3 the
planner ran out of budget; 1 for anything else (e.g. the SVG renderer is unavailable).
``batch`` has its own (service/batch.py): 0, 2 bad arguments, 4 some requests failed.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from service.batch import add_batch_command
from service.cli_simulate import add_simulate_command

__all__ = ["COMMANDS", "EXIT_BUDGET", "EXIT_INVALID", "EXIT_OK", "load_polygon", "main"]

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_INVALID = 2
EXIT_BUDGET = 3

#: Seconds before ``proute plan`` prints a progress line on standard error.
PROGRESS_AFTER_S = 1.0


class InputError(Exception):
    """The command line's input file is unusable (exit status 2)."""


def load_polygon(data: Any) -> Any:
    """The polygon of a POLYGON.json document, in a form POST /plan accepts.

    Accepts a list of ``[x, y]`` points, a GeoJSON Polygon, a GeoJSON Feature whose
    geometry is a Polygon, or the shared polygons format ``{"vertices": [...], "holes":
    [...]}`` (holes become GeoJSON holes, which the planner refuses clearly).

    Raises
    ------
    InputError
        For anything else.
    """
    if isinstance(data, list):
        return data
    if not isinstance(data, dict):
        raise InputError("POLYGON.json must hold a list of points or a JSON object")
    if data.get("type") == "Feature":
        geometry = data.get("geometry")
        if not isinstance(geometry, dict) or geometry.get("type") != "Polygon":
            raise InputError("the GeoJSON Feature's geometry must be a Polygon")
        return geometry
    if data.get("type") == "Polygon":
        return {"type": "Polygon", "coordinates": data.get("coordinates")}
    if "vertices" in data:
        holes = data.get("holes") or []
        if holes:
            return {"type": "Polygon", "coordinates": [data["vertices"], *holes]}
        return data["vertices"]
    raise InputError(
        "POLYGON.json must be a list of points, a GeoJSON Polygon or Feature, "
        'or an object with "vertices"'
    )


def _progress(stop: threading.Event, n: int) -> None:
    start = time.monotonic()
    if stop.wait(PROGRESS_AFTER_S):
        return
    print(f"proute: planning a {n}-vertex polygon...", file=sys.stderr, flush=True)
    stop.wait()
    print(f"proute: planned in {time.monotonic() - start:.1f} s", file=sys.stderr, flush=True)


def _cmd_plan(args: argparse.Namespace) -> int:
    from pydantic import ValidationError

    from proute.errors import PlannerExhausted, ProuteError
    from service.planning import encode_document, plan_document
    from service.schemas import PlanRequest

    try:
        data = json.loads(Path(args.polygon).read_text())
        body: dict[str, Any] = {"polygon": load_polygon(data)}
        if args.seed is not None:
            body["seed"] = args.seed
        if args.no_refine:
            body["refine"] = {"enabled": False}
        request = PlanRequest.model_validate(body)
    except (OSError, ValueError, InputError) as exc:
        if isinstance(exc, ValidationError):
            first = exc.errors()[0]
            where = ".".join(str(p) for p in first["loc"])
            print(f"proute plan: invalid input: {where}: {first['msg']}", file=sys.stderr)
        else:
            print(f"proute plan: invalid input: {exc}", file=sys.stderr)
        return EXIT_INVALID

    stop = threading.Event()
    reporter = threading.Thread(target=_progress, args=(stop, request.n_vertices()), daemon=True)
    reporter.start()
    try:
        doc = plan_document(request)
    except PlannerExhausted as exc:
        print(f"proute plan: planner budget exhausted: {exc.message}", file=sys.stderr)
        return EXIT_BUDGET
    except ProuteError as exc:
        print(f"proute plan: invalid input ({exc.code}): {exc.message}", file=sys.stderr)
        return EXIT_INVALID
    finally:
        stop.set()
        reporter.join(timeout=1.0)

    if args.svg is not None:
        try:
            from proute.render import plan_svg
        except ImportError:
            print("proute plan: SVG rendering is not available in this build", file=sys.stderr)
            return EXIT_FAILURE
        Path(args.svg).write_text(plan_svg(doc))
    sys.stdout.write(encode_document(doc).decode() + "\n")
    return EXIT_OK


def _cmd_serve(args: argparse.Namespace) -> int:
    import uvicorn

    from service.logs import uvicorn_log_config
    from service.settings import get_settings

    settings = get_settings()
    uvicorn.run(
        "service.app:create_app",
        factory=True,
        host=args.host,
        port=args.port,
        loop=settings.event_loop,
        http="httptools",
        log_config=uvicorn_log_config(settings.log_level),
        access_log=False,  # service.logs writes one JSON line per request instead
        server_header=False,
        timeout_graceful_shutdown=10,
    )
    return EXIT_OK


def _add_plan(subparsers: Any) -> None:
    p = subparsers.add_parser("plan", help="plan a p-route and print the plan document")
    p.add_argument("polygon", metavar="POLYGON.json")
    p.add_argument("--seed", type=int, default=None, help="random seed (recorded in the plan)")
    p.add_argument("--no-refine", action="store_true", help="skip the CasADi refinement")
    p.add_argument("--svg", metavar="OUT.svg", default=None, help="also write an SVG picture")
    p.set_defaults(func=_cmd_plan)


def _add_serve(subparsers: Any) -> None:
    p = subparsers.add_parser("serve", help="start the HTTP service (uvicorn)")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8000)
    p.set_defaults(func=_cmd_serve)


#: Sub-command builders, in help order (the extension point: see the module docstring).
COMMANDS: list[Callable[[Any], None]] = [
    _add_plan,
    _add_serve,
    add_simulate_command,
    add_batch_command,  # issue 20: service/batch.py
]


def build_parser() -> argparse.ArgumentParser:
    """The parser with every sub-command of :data:`COMMANDS`."""
    parser = argparse.ArgumentParser(prog="proute", description=__doc__.splitlines()[0])
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in COMMANDS:
        add(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``proute`` console script; returns the exit status."""
    args = build_parser().parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
