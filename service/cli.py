"""The ``proute`` command line: ``plan``, ``import``, ``serve``, ``simulate`` and ``batch``.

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
import os
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from service.batch import add_batch_command
from service.cli_input import InputError, load_polygon, read_input
from service.cli_simulate import add_simulate_command

__all__ = ["COMMANDS", "EXIT_BUDGET", "EXIT_INVALID", "EXIT_OK", "main"]

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_INVALID = 2
EXIT_BUDGET = 3

#: Seconds before ``proute plan`` prints a progress line on standard error.
PROGRESS_AFTER_S = 1.0


def _terminal_size() -> tuple[int, int]:
    """Columns and lines of the terminal on standard error; 80 x 24 where it reports 0
    (a bare pty: tqdm would draw nothing, a bar on line 0 of 0 being "off screen")."""
    try:
        size = os.get_terminal_size(sys.stderr.fileno())
        columns, lines = size.columns, size.lines
    except OSError:
        columns = lines = 0
    return columns if columns > 0 else 80, lines if lines > 0 else 24


class _ProgressBar:
    """A tqdm bar of the plan's progress on standard error (only where it is a terminal).

    Fed by :class:`optim.pipeline.ProgressReport` (stage callbacks of the pipeline and
    the refiner's iterations); a thread refreshes it twice a second so the elapsed time
    runs on during a long stage.
    """

    def __init__(self, n: int) -> None:
        from tqdm import tqdm

        columns, lines = _terminal_size()
        self.bar = tqdm(
            total=100,
            desc=f"proute: planning {n} vertices",
            file=sys.stderr,
            bar_format="{desc}: {percentage:3.0f}%|{bar}| [{elapsed}{postfix}]",
            ncols=columns,
            nrows=lines,
        )
        self.bar.set_postfix_str("rrt")
        self._stop = threading.Event()
        self._ticker = threading.Thread(target=self._tick, daemon=True)
        self._ticker.start()

    def _tick(self) -> None:
        while not self._stop.wait(0.5):
            self.bar.refresh()

    def __call__(self, report: dict[str, Any]) -> None:
        self.bar.n = round(100 * float(report["progress"]))
        self.bar.set_postfix_str(str(report["stage"]))  # refreshes

    def close(self, done: bool) -> None:
        self._stop.set()
        self._ticker.join(timeout=1.0)
        if done:
            self.bar.n = 100
            self.bar.set_postfix_str("done")
        self.bar.close()


def _progress(stop: threading.Event, n: int) -> None:
    start = time.monotonic()
    if stop.wait(PROGRESS_AFTER_S):
        return
    print(f"proute: planning a {n}-vertex polygon...", file=sys.stderr, flush=True)
    stop.wait()
    print(f"proute: planned in {time.monotonic() - start:.1f} s", file=sys.stderr, flush=True)


def _cmd_plan(args: argparse.Namespace) -> int:
    from pydantic import ValidationError

    from optim.pipeline import plan_document
    from proute.document import encode_document
    from proute.errors import PlannerExhausted, ProuteError
    from service.planning import pipeline_options
    from service.schemas import PlanRequest

    try:
        data = json.loads(read_input(args.polygon))
        body: dict[str, Any] = {"polygon": load_polygon(data)}
        if args.seed is not None:
            body["seed"] = args.seed
        if args.no_refine:
            body["refine"] = {"enabled": False}
        body["time_limit_s"] = args.time_limit
        if args.robot_radius:
            body["robot_radius"] = args.robot_radius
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
    bar = None
    if sys.stderr.isatty() and not args.no_progress:
        bar = _ProgressBar(request.n_vertices())
    else:  # a log or a pipe: two plain lines instead of a bar's carriage returns
        reporter = threading.Thread(target=_progress, args=(stop, request.n_vertices()))
        reporter.daemon = True
        reporter.start()
    doc = None
    try:
        # the request schema validates the flags (its messages, its defaults); the plan
        # itself is optim's composition, the same one the service's workers run
        doc = plan_document(**pipeline_options(request), progress=bar)
    except PlannerExhausted as exc:
        print(f"proute plan: planner budget exhausted: {exc.message}", file=sys.stderr)
        return EXIT_BUDGET
    except ProuteError as exc:
        print(f"proute plan: invalid input ({exc.code}): {exc.message}", file=sys.stderr)
        return EXIT_INVALID
    finally:
        stop.set()
        if bar is not None:
            bar.close(done=doc is not None)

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
    from service.workers import drain_all

    class DrainingServer(uvicorn.Server):
        """uvicorn that drains planning on SIGTERM/SIGINT (service.workers.drain_all).

        Waiting plans are answered 503 ``shutting_down`` with ``Retry-After`` at once,
        while uvicorn stops accepting connections and finishes the other requests
        within ``PROUTE_SHUTDOWN_GRACE_S``.
        """

        def handle_exit(self, sig: int, frame: Any) -> None:
            super().handle_exit(sig, frame)
            drain_all()

    settings = get_settings()
    config = uvicorn.Config(
        "service.app:create_app",
        factory=True,
        host=args.host,
        port=args.port,
        loop=settings.event_loop,
        http="httptools",
        log_config=uvicorn_log_config(settings.log_level),
        access_log=False,  # service.logs writes one JSON line per request instead
        server_header=False,
        # slowloris: idle keep-alive connections close after keep_alive_s; bodies that
        # stall are cut by service.middleware after body_timeout_s; uvicorn has no
        # header-read timeout, so docs/deployment.md puts a reverse proxy in front
        timeout_keep_alive=settings.keep_alive_s,
        limit_concurrency=settings.max_connections,
        timeout_graceful_shutdown=settings.shutdown_grace_s,
    )
    DrainingServer(config).run()
    return EXIT_OK


def _add_plan(subparsers: Any) -> None:
    from service.schemas import DEFAULT_PLAN_TIME_LIMIT_S

    p = subparsers.add_parser("plan", help="plan a p-route and print the plan document")
    p.add_argument("polygon", metavar="POLYGON.json", help="the polygon file, - for standard input")
    p.add_argument("--seed", type=int, default=None, help="random seed (recorded in the plan)")
    p.add_argument("--no-refine", action="store_true", help="skip the CasADi refinement")
    p.add_argument(
        "--time-limit",
        type=float,
        default=DEFAULT_PLAN_TIME_LIMIT_S,
        metavar="SECONDS",
        help="budget of the whole plan, split between the stages (default "
        f"{DEFAULT_PLAN_TIME_LIMIT_S:g}); out of it, the best valid route so far is returned "
        "with a budget_exhausted stage status",
    )
    p.add_argument(
        "--robot-radius",
        type=float,
        default=0.0,
        metavar="R",
        help="the guard's radius: the route keeps clearance R from every wall (default 0)",
    )
    p.add_argument("--svg", metavar="OUT.svg", default=None, help="also write an SVG picture")
    p.add_argument(
        "--no-progress",
        action="store_true",
        help="no progress bar on standard error (there is none when it is not a terminal)",
    )
    p.set_defaults(func=_cmd_plan)


def _cmd_import(args: argparse.Namespace) -> int:
    try:
        from proute.maps import InvalidMap, import_map
    except ImportError as exc:  # pragma: no cover - the maps extra is in dev
        print(
            f"proute import: needs the maps extra (pip install 'proute[maps]'): {exc}",
            file=sys.stderr,
        )
        return EXIT_FAILURE
    try:
        floor = import_map(
            args.map,
            free_thresh=args.free_thresh,
            occupied_thresh=args.occupied_thresh,
            simplify=args.simplify,
            seed_point=args.seed_point,
            fill_holes_below=args.fill_holes_below,
        )
    except InvalidMap as exc:
        print(f"proute import: invalid map: {exc.message}", file=sys.stderr)
        return EXIT_INVALID
    poly = floor.polygon
    holes = [h for h in poly.interiors]
    print(
        f"proute import: {len(poly.exterior.coords) - 1} outer vertices, {len(holes)} hole(s)"
        f" ({floor.holes_dropped} smaller than {args.fill_holes_below:g} m^2 dropped), "
        f"area {poly.area:.3f} m^2, component of {floor.component_cells} free cells "
        f"(of {floor.components} free components), tolerance {floor.tolerance:g} m",
        file=sys.stderr,
    )
    for note in floor.notes:
        print(f"proute import: {note}", file=sys.stderr)
    if holes:
        from shapely import Polygon

        smallest = min(Polygon(h).area for h in holes)
        print(
            "proute import: a floor with holes is planned by visibility coverage and the "
            'pursuit game (issue 19: no v\', and tracking uses strategy "game"); the '
            f"smallest hole is {smallest:.4g} m^2: --fill-holes-below AREA drops those below "
            "AREA",
            file=sys.stderr,
        )
    sys.stdout.write(json.dumps(floor.to_geojson()) + "\n")
    return EXIT_OK


def _add_import(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "import",
        help="turn a ROS map_server occupancy grid (YAML + PGM/PNG) into a GeoJSON floor",
        description="Print the free space of a map_server map as a GeoJSON Polygon in metres "
        "(holes as holes), ready for `proute plan` and POST /plan.",
    )
    p.add_argument("map", metavar="MAP.yaml")
    p.add_argument(
        "--free-thresh", type=float, default=None, help="override the YAML's free_thresh"
    )
    p.add_argument(
        "--occupied-thresh", type=float, default=None, help="override the YAML's occupied_thresh"
    )
    p.add_argument(
        "--simplify",
        type=float,
        default=None,
        metavar="TOL",
        help="simplification tolerance in metres (default 1.5 cells; 0 keeps every cell corner)",
    )
    p.add_argument(
        "--seed-point",
        type=float,
        nargs=2,
        default=None,
        metavar=("X", "Y"),
        help="take the free component holding this map-frame point (default: the largest)",
    )
    p.add_argument(
        "--fill-holes-below",
        type=float,
        default=0.0,
        metavar="AREA",
        help="drop holes (obstacles inside the free space) smaller than AREA m^2 (default 0)",
    )
    p.set_defaults(func=_cmd_import)


def _add_serve(subparsers: Any) -> None:
    p = subparsers.add_parser("serve", help="start the HTTP service (uvicorn)")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8000)
    p.set_defaults(func=_cmd_serve)


#: Sub-command builders, in help order (the extension point: see the module docstring).
COMMANDS: list[Callable[[Any], None]] = [
    _add_plan,
    _add_import,
    _add_serve,
    add_simulate_command,
    add_batch_command,  # issue 20: service/batch.py
]


def build_parser() -> argparse.ArgumentParser:
    """The parser with every sub-command of :data:`COMMANDS`."""
    from proute import __version__

    parser = argparse.ArgumentParser(prog="proute", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"proute {__version__}")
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
