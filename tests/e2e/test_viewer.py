"""The browser viewer at GET / in a real browser, against a real uvicorn on 127.0.0.1.

Drives Debian's chromium (``/usr/bin/chromium``, installed by ``make test``; override with
``PROUTE_CHROMIUM``) headless through Playwright's Python package; Playwright's own
browser downloads are never used. Without chromium or Playwright the browser tests skip,
saying why; the plain HTTP checks of the viewer's routes run anyway. The main test leaves
a screenshot in ``artifacts/viewer.png``.
"""

from __future__ import annotations

import itertools
import json
import math
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.service.svc_helpers import REPO, LiveServer, running_server

try:
    from playwright import sync_api
except ImportError:  # a dev extra; without it the browser tests skip (the HTTP ones run)
    sync_api = None

CHROMIUM = Path(os.environ.get("PROUTE_CHROMIUM", "/usr/bin/chromium"))
ARTIFACTS = REPO / "artifacts"
CHROMIUM_FLAGS = [
    "--no-sandbox",  # the tests run as root in CI
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
#: Milliseconds for one browser-side wait (planning the examples takes well under a second).
WAIT_MS = 30_000
#: The scripted intruder path for tracking in the comb (world coordinates): along the bar,
#: then up into the middle tooth, where only part of the bar sees it.
COMB_PATH = [(3.0, 1.0), (5.0, 1.0), (5.0, 5.0)]
TRACK_STEPS = 50
TRACK_DT = 0.1


@pytest.fixture(scope="module")
def live_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    """A uvicorn on a fresh SQLite store, started once numba's kernel cache is warm.

    The server's start-up warms every planning worker (``PlanningPool.warm_up``, which
    runs :func:`service.planning.ping`) within a fixed 60 s; on a fresh clone each worker
    compiles the kernels cold, and under load that missed the bound (the module, first in
    the suite, had 14 setup errors in one run). The same warm-up here, in the test
    process, writes numba's on-disk cache first, so the server and its workers only load
    it (~0.2 s); ``running_server`` then waits on ``/readyz`` with its own generous bound.
    """
    from service.planning import ping

    ping()
    with running_server(tmp_path_factory.mktemp("e2e-store") / "proute.db") as server:
        yield server


@pytest.fixture(scope="module")
def browser_context(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    """A headless chromium with a fresh profile (user data dir)."""
    if sync_api is None:
        pytest.skip("Playwright is not installed (pip install -e '.[dev]')")
    if not CHROMIUM.is_file():
        pytest.skip(
            f"no chromium at {CHROMIUM}: `make test` installs Debian's chromium "
            "(apt-get install chromium); set PROUTE_CHROMIUM to use another binary"
        )
    profile = tmp_path_factory.mktemp("chromium-profile")
    with sync_api.sync_playwright() as playwright:
        context = playwright.chromium.launch_persistent_context(
            str(profile),
            executable_path=str(CHROMIUM),
            headless=True,
            args=CHROMIUM_FLAGS,
            viewport={"width": 1280, "height": 1024},
            accept_downloads=True,
        )
        try:
            yield context
        finally:
            context.close()


class ConsoleLog:
    """Console errors and uncaught exceptions of a page."""

    def __init__(self, page: Any) -> None:
        self.errors: list[str] = []
        page.on("console", self._on_console)
        page.on("pageerror", lambda exc: self.errors.append(f"uncaught: {exc}"))

    def _on_console(self, message: Any) -> None:
        if message.type == "error":
            self.errors.append(message.text)


@pytest.fixture
def page(browser_context: Any, live_server: LiveServer) -> Iterator[Any]:
    page = browser_context.new_page()
    page.set_default_timeout(WAIT_MS)
    page.console_log = ConsoleLog(page)
    page.goto(f"{live_server.base_url}/")
    page.wait_for_selector("body[data-ready=true]")
    page.wait_for_function("document.querySelectorAll('#example option').length >= 3")
    try:
        yield page
    finally:
        page.close()


def _data(page: Any, selector: str, name: str) -> str:
    return page.eval_on_selector(selector, f"el => el.dataset.{name}")


def _client_point(page: Any, point: tuple[float, float]) -> tuple[float, float]:
    x, y = page.evaluate("p => window.prouteViewer.toClient(p)", list(point))
    return float(x), float(y)


def _along(path: list[tuple[float, float]], s: float) -> tuple[float, float]:
    """The point at arc length ``s`` along a polyline (its end beyond its length)."""
    for (ax, ay), (bx, by) in itertools.pairwise(path):
        length = math.hypot(bx - ax, by - ay)
        if s <= length:
            t = s / length
            return ax + t * (bx - ax), ay + t * (by - ay)
        s -= length
    return path[-1]


def _load_and_plan(page: Any, base_url: str, example: str, *, refine: bool) -> dict[str, Any]:
    """Load a bundled example, plan it with seed 1; the plan document."""
    page.select_option("#example", example)
    page.click("#load-example")
    page.wait_for_function(
        f"document.getElementById('polygon-message').dataset.example === '{example}'"
    )
    assert _data(page, "#polygon-message", "kind") == "ok"
    page.fill("#seed", "1")
    page.set_checked("#refine", refine)
    # every stage and progress the page shows while it waits for the plan job
    page.evaluate(
        """() => {
          window.seenProgress = [];
          const bar = document.getElementById('progress-bar');
          const progress = document.getElementById('progress');
          new MutationObserver(() => window.seenProgress.push(
            [progress.dataset.stage, bar.value])).observe(
            progress, {attributes: true, attributeFilter: ['data-stage']});
        }"""
    )
    page.click("#plan-button")
    page.wait_for_selector("#progress[data-state=done]")
    seen = page.evaluate("window.seenProgress")
    values = [v for _, v in seen]
    assert values == sorted(values) and page.eval_on_selector("#progress-bar", "b => b.value") == 1
    # The page shows the stage of each job poll (every 250 ms), so which stages it catches
    # depends on the machine's speed: a fast one plans the comb between two polls. What must
    # hold on any machine: the stages shown come in the pipeline's order, and the plan's
    # stage table lists every stage, the refiner's included when it ran.
    order = ["queued", "rrt", "pruned", "simplified", "refined", "done"]
    shown = [s for s, _ in seen]
    assert set(shown) <= set(order) and shown == sorted(shown, key=order.index), seen
    assert shown[0] == "queued" and shown[-1] == "done", seen
    plan_id = page.inner_text("#plan-id").strip()
    doc = httpx.get(f"{base_url}/plans/{plan_id}", timeout=30).json()
    names = [stage["name"] for stage in doc["stages"]]
    assert ("refined" in names) == refine, names
    table = page.inner_text("#stage-table tbody")
    assert all(name in table for name in names), table
    return doc


def _follow(page: Any, path: list[tuple[float, float]], step_length: float, steps: int) -> None:
    """Move the mouse along ``path``, ``step_length`` further for each answered step."""
    for k in range(1, steps + 1):
        page.wait_for_function(
            f"Number(document.getElementById('los-counter').dataset.steps) >= {k - 1}"
        )
        page.mouse.move(*_client_point(page, _along(path, k * step_length)))


@pytest.mark.slow
def test_viewer_plans_draws_and_tracks(page: Any, live_server: LiveServer) -> None:
    """Load the comb, plan it, count what is drawn, track 50 steps, download, screenshot."""
    doc = _load_and_plan(page, live_server.base_url, "comb", refine=True)
    plan_id = doc["plan_id"]
    n_cuts, n_edges = len(doc["essential_cuts"]), len(doc["route"]["edges"])
    assert n_cuts > 0 and n_edges > 0
    assert page.locator("#layer-cuts line.essential-cut").count() == n_cuts
    assert page.locator("#layer-route line.route-edge").count() == n_edges
    assert int(_data(page, "#view", "cuts")) == n_cuts
    assert int(_data(page, "#view", "routeEdges")) == n_edges
    assert page.locator("#layer-reps circle.representative").count() == len(
        doc["route"]["representatives"]
    )
    assert page.locator("#layer-worst circle.worst-mark").count() == 2
    assert page.locator("#stage-table tbody tr").count() == len(doc["stages"])
    assert float(page.inner_text("#v-prime")) == pytest.approx(doc["speeds"]["v_prime"], rel=1e-3)

    # Star regions come from the server's SVG; show them.
    page.wait_for_function("document.getElementById('layer-note').textContent.includes('taken')")
    assert int(_data(page, "#view", "starRegions")) >= 1
    page.check("[data-testid=toggle-stars]")
    assert page.locator("#layer-stars .star-region").first.is_visible()

    # Downloads: the plan JSON and the SVG, through the browser.
    with page.expect_download() as download_json:
        page.click("#download-json")
    assert json.loads(Path(download_json.value.path()).read_text())["plan_id"] == plan_id
    with page.expect_download() as download_svg:
        page.click("#download-svg")
    assert Path(download_svg.value.path()).read_text().lstrip().startswith("<svg")

    # Track: the intruder follows a scripted mouse path, one mouse move per answered step.
    page.fill("#dt", str(TRACK_DT))
    page.fill("#max-steps", str(TRACK_STEPS))
    page.mouse.move(*_client_point(page, COMB_PATH[0]))
    page.click("#track-start")
    _follow(page, COMB_PATH, doc.get("intruder_speed", 1.0) * TRACK_DT, TRACK_STEPS)
    page.wait_for_selector("#los-counter[data-state=done]")
    steps = int(_data(page, "#los-counter", "steps"))
    visible = int(_data(page, "#los-counter", "visible"))
    lost = int(_data(page, "#los-counter", "lost"))
    assert steps == TRACK_STEPS
    assert visible + lost == TRACK_STEPS
    # The guard runs at v' of a refined plan: the paper's guarantee keeps line of sight.
    assert visible == TRACK_STEPS, page.inner_text("#los-counter")
    text = page.inner_text("#los-counter")
    assert f"step {TRACK_STEPS}/{TRACK_STEPS}" in text and f"LOS kept {visible}" in text
    assert page.locator("#los-line.kept").count() == 1
    # The intruder followed the mouse up the middle tooth (2 + 3 units at 0.999 v_I dt).
    intruder = [float(_data(page, "#intruder", axis)) for axis in ("x", "y")]
    assert intruder[0] == pytest.approx(5.0, abs=1e-6)
    assert 3.5 < intruder[1] < 4.0

    ARTIFACTS.mkdir(exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / "viewer.png"))
    assert page.console_log.errors == []
    assert page.is_hidden("#error")


def test_viewer_shows_lost_sight_and_wanders(page: Any, live_server: LiveServer) -> None:
    """A guard that cannot move loses the intruder (red line); the scripted walk runs."""
    _load_and_plan(page, live_server.base_url, "comb", refine=False)
    page.fill("#guard-speed", "0")
    page.fill("#dt", "0.5")
    # More steps than the walk needs, stopped once the intruder is out of sight: a
    # run of 30 steps at pace 0 could end before the page saw the second mouse move (seen
    # under load once /track answered in ~1 ms), leaving the intruder where it started.
    page.fill("#max-steps", "100000")
    page.select_option("#pace", "0")
    # Start at the bar's right end, then aim at the left tooth: the intruder slides along
    # the walls toward it (the mouse stays put, so the browser's pace does not matter).
    page.mouse.move(*_client_point(page, (9.0, 1.0)))
    page.click("#track-start")
    page.mouse.move(*_client_point(page, (1.0, 6.0)))
    page.wait_for_function(
        """() => {
            const line = document.getElementById("los-line");
            return line && line.dataset.visible === "false";
        }"""
    )
    page.click("#track-stop")
    assert _data(page, "#los-counter", "state") == "stopped"
    assert int(_data(page, "#los-counter", "lost")) > 0
    assert page.locator("#los-line.lost").count() == 1
    assert "lost" in page.get_attribute("#los-counter", "class")
    ARTIFACTS.mkdir(exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / "viewer-lost.png"))

    page.fill("#guard-speed", "")
    page.select_option("#track-mode", "wander")
    page.fill("#max-steps", "20")
    page.click("#track-start")
    page.wait_for_selector("#los-counter[data-state=done]")
    assert int(_data(page, "#los-counter", "steps")) == 20
    trail = page.get_attribute("#intruder-trail", "points").split()
    assert len(set(trail)) > 10  # the intruder walked
    assert page.console_log.errors == []
    assert page.is_hidden("#error")


def test_viewer_reports_bad_polygons(page: Any) -> None:
    """A self-crossing polygon: the page says so, and shows the server's 422 message."""
    bowtie = [[0, 0], [4, 4], [4, 0], [0, 4]]
    page.click("#paste-box summary")
    page.fill("#paste", json.dumps({"type": "Polygon", "coordinates": [bowtie]}))
    page.click("#use-paste")
    assert _data(page, "#polygon-message", "kind") == "bad"
    assert "edges 0 and 2 cross" in page.inner_text("#polygon-message")
    page.click("#plan-button")
    page.wait_for_selector("#error:not([hidden])")
    error = page.inner_text("#error-text")
    assert "422" in error and "self_intersection" in error and "cross" in error

    # Drawing by clicks: a crossing chain is flagged while drawing, a triangle is fine.
    page.click("#error-close")
    page.click("#draw-toggle")
    for point in [(0.5, 0.5), (3.5, 3.5), (3.5, 0.5), (0.5, 3.5)]:
        page.mouse.click(*_client_point(page, point))
    assert _data(page, "#polygon-message", "kind") == "bad"
    assert "cross" in page.inner_text("#polygon-message")
    page.click("#draw-toggle")  # cancel
    page.click("#draw-toggle")
    for point in [(0.5, 0.5), (3.5, 0.5), (2.0, 3.5)]:
        page.mouse.click(*_client_point(page, point))
    page.click("#draw-finish")
    assert _data(page, "#polygon-message", "kind") == "ok"
    assert "drawn polygon: 3 vertices" in page.inner_text("#polygon-message")

    # Only the refused POST /plan may log (Chromium logs every 4xx answer as a console error).
    unexpected = [e for e in page.console_log.errors if "status of 422" not in e]
    assert unexpected == []


# ---------------------------------------------------------------- HTTP, no browser needed
@pytest.fixture(scope="module")
def client(live_server: LiveServer) -> Iterator[httpx.Client]:
    with live_server.client() as c:
        yield c


@pytest.mark.parametrize(
    ("path", "media_type", "needle"),
    [
        ("/", "text/html", "/static/viewer.js"),
        ("/static/index.html", "text/html", "data-testid"),
        ("/static/viewer.js", "text/javascript", "POST"),
        ("/static/viewer.css", "text/css", "#view"),
        # the ES modules viewer.js imports (module scripts need a JavaScript media type)
        ("/static/viewer/state.js", "text/javascript", "export const app"),
        ("/static/viewer/dom.js", "text/javascript", "export async function api"),
        ("/static/viewer/geometry.js", "text/javascript", "export function checkRing"),
        ("/static/viewer/frame.js", "text/javascript", "export function makeFrame"),
        ("/static/viewer/polygon.js", "text/javascript", "export function usePasted"),
        ("/static/viewer/plan.js", "text/javascript", "export async function runPlan"),
        ("/static/viewer/tracking.js", "text/javascript", "export async function startTracking"),
        ("/static/examples/index.json", "application/json", "comb"),
    ],
)
def test_viewer_files_are_served(client: httpx.Client, path: str, media_type: str, needle: str):
    response = client.get(path)
    assert response.status_code == 200
    assert response.headers["content-type"].startswith(media_type)
    assert needle in response.text


@pytest.mark.parametrize(
    "path",
    [
        "/static/missing.js",
        "/static/examples",  # a folder
        "/static/%2e%2e/app.py",  # outside service/static
        "/static/%2e%2e/%2e%2e/pyproject.toml",
    ],
)
def test_viewer_refuses_other_paths(client: httpx.Client, path: str) -> None:
    response = client.get(path)
    assert response.status_code == 404
    detail = response.json()["detail"]
    assert detail["code"] == "not_found" and detail["message"].startswith("no viewer file")


def test_viewer_stays_out_of_the_api_schema(client: httpx.Client) -> None:
    paths = set(client.get("/openapi.json").json()["paths"])
    assert "/" not in paths and not any(p.startswith("/static") for p in paths)


def test_bundled_examples_plan(client: httpx.Client) -> None:
    """Every bundled example is a valid polygon the planner solves."""
    examples = client.get("/static/examples/index.json").json()
    assert {e["id"] for e in examples} >= {"l-shape", "comb", "two-rooms"}
    for example in examples:
        polygon = client.get(f"/static/examples/{example['file']}").json()["polygon"]
        body = {"polygon": polygon, "seed": 1, "refine": {"enabled": False}}
        response = client.post("/plan", json=body)
        assert response.status_code == 201, (example["id"], response.text)


def _offline_page(browser_context: Any) -> tuple[Any, list[str]]:
    """A page whose requests to any host but 127.0.0.1 fail (and are recorded)."""
    page = browser_context.new_page()
    page.set_default_timeout(WAIT_MS)
    blocked: list[str] = []

    def route(request_route: Any) -> None:
        url = request_route.request.url
        if url.startswith("http://127.0.0.1:"):
            request_route.continue_()
        else:
            blocked.append(url)
            request_route.abort()

    page.route("**/*", route)
    page.console_log = ConsoleLog(page)
    return page, blocked


@pytest.mark.slow
def test_swagger_ui_renders_offline(browser_context: Any, live_server: LiveServer) -> None:
    page, blocked = _offline_page(browser_context)
    try:
        page.goto(f"{live_server.base_url}/docs")
        page.wait_for_selector(".swagger-ui .opblock-summary-path[data-path='/plan']")
        page.wait_for_selector(".swagger-ui .opblock-summary-path[data-path='/track']")
        page.wait_for_selector(".swagger-ui section.models")
        page.screenshot(path=str(ARTIFACTS / "docs.png"))
    finally:
        page.close()
    assert blocked == [], blocked  # nothing came from a CDN
    assert page.console_log.errors == []


def test_redoc_renders_offline(browser_context: Any, live_server: LiveServer) -> None:
    page, blocked = _offline_page(browser_context)
    try:
        page.goto(f"{live_server.base_url}/redoc")
        page.wait_for_selector("h2:has-text('Plan a p-route for a polygon')")
        page.screenshot(path=str(ARTIFACTS / "redoc.png"))
        # a field description of the schema is rendered
        page.wait_for_selector("text=the intruder's top speed", state="attached")
    finally:
        page.close()
    # ReDoc's bundle hard-codes its "powered by" logo image on its CDN; it is blocked here
    # and the page renders without it (above). Nothing else may leave the machine.
    assert [u for u in blocked if not u.endswith("/redoc/logo-mini.svg")] == [], blocked


def test_viewer_at_phone_width(page: Any, live_server: LiveServer) -> None:
    """At 420 px the drawing is full width above the controls and the results read normally."""
    page.set_viewport_size({"width": 420, "height": 860})
    doc = _load_and_plan(page, live_server.base_url, "comb", refine=False)
    page.wait_for_selector("#result:not([hidden])")
    view = page.locator("#view").bounding_box()
    sidebar = page.locator("#sidebar").bounding_box()
    assert view is not None and sidebar is not None
    assert view["width"] >= 380 and view["height"] >= 250, view  # the drawing is there
    assert view["y"] < sidebar["y"], (view, sidebar)  # and above the controls
    # nothing wider than the screen: no sideways scrolling
    assert page.evaluate("document.documentElement.scrollWidth") <= 420
    # the result text wraps in words, not one character per line
    widths = page.eval_on_selector_all("#result dd", "els => els.map(e => e.clientWidth)")
    assert widths and min(widths) >= 120, widths
    assert float(page.inner_text("#v-prime")) == pytest.approx(doc["speeds"]["v_prime"], rel=1e-3)
    assert page.locator("#layer-route line.route-edge").count() == len(doc["route"]["edges"])
    page.screenshot(path=str(ARTIFACTS / "viewer-420px.png"), full_page=True)
    assert page.console_log.errors == []
