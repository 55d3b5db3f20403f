"""A table of bad inputs: each gets its documented 4xx with a JSON detail, never a 5xx."""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import httpx
import pytest
from svc_helpers import L_SHAPE, SQUARE


@dataclass(frozen=True)
class Bad:
    """One bad request and its documented answer."""

    name: str
    method: str
    path: str
    status: int
    code: str | None
    body: Callable[[dict[str, str]], bytes | Iterator[bytes] | None]
    headers: tuple[tuple[str, str], ...] = (("content-type", "application/json"),)


def _json(value: Any) -> Callable[[dict[str, str]], bytes]:
    return lambda ids: json.dumps(value).encode()


def _raw(text: str) -> Callable[[dict[str, str]], bytes]:
    return lambda ids: text.encode()


def _track(**fields: Any) -> Callable[[dict[str, str]], bytes]:
    def build(ids: dict[str, str]) -> bytes:
        body = {"plan_id": ids["square"], "intruder": [5.0, 5.0], **fields}
        return json.dumps(body).encode()

    return build


def _chunks(total: int) -> Callable[[dict[str, str]], Iterator[bytes]]:
    def build(ids: dict[str, str]) -> Iterator[bytes]:
        yield b'{"polygon": "'
        for _ in range(total // 65536):
            yield b"x" * 65536
        yield b'"}'

    return build


def _ring(n: int) -> list[list[float]]:
    import math

    return [
        [
            round(1000 * math.cos(2 * math.pi * k / n), 3),
            round(1000 * math.sin(2 * math.pi * k / n), 3),
        ]
        for k in range(n)
    ]


BOWTIE = [[0, 0], [10, 10], [10, 0], [0, 10]]
TOUCHING = [[0, 0], [10, 0], [10, 10], [5, 0], [0, 10]]  # vertex 3 lies on edge 0
# issue 19: holes are planned; a hole outside the outer ring is refused, naming the defect
HOLE_OUTSIDE = {
    "type": "Polygon",
    "coordinates": [[[0, 0], [10, 0], [10, 10], [0, 10]], [[14, 4], [16, 4], [16, 6], [14, 6]]],
}
HOLES_OVERLAP = {
    "type": "Polygon",
    "coordinates": [
        [[0, 0], [10, 0], [10, 10], [0, 10]],
        [[2, 2], [5, 2], [5, 5], [2, 5]],
        [[4, 4], [7, 4], [7, 7], [4, 7]],
    ],
}

CASES = [
    Bad("non_json", "POST", "/plan", 422, "invalid_json", _raw("{polygon: nope")),
    Bad("empty_body", "POST", "/plan", 422, None, _raw("")),
    Bad("top_level_list", "POST", "/plan", 422, "invalid_request", _json([[0, 0], [1, 0], [1, 1]])),
    Bad("missing_polygon", "POST", "/plan", 422, "invalid_request", _json({"seed": 1})),
    Bad("nan", "POST", "/plan", 422, "invalid_request", _raw('{"polygon": [[0,0],[1,0],[NaN,1]]}')),
    Bad(
        "infinity",
        "POST",
        "/plan",
        422,
        "invalid_request",
        _raw('{"polygon": [[0,0],[1,0],[1,Infinity]]}'),
    ),
    Bad(
        "strings",
        "POST",
        "/plan",
        422,
        "invalid_request",
        _json({"polygon": [["0", "0"], ["1", "0"], ["1", "1"]]}),
    ),
    Bad(
        "booleans",
        "POST",
        "/plan",
        422,
        "invalid_request",
        _json({"polygon": [[True, 0], [1, 0], [1, 1]]}),
    ),
    Bad(
        "wrong_nesting",
        "POST",
        "/plan",
        422,
        "invalid_request",
        _json({"polygon": [[[0, 0]], [[1, 0]], [[1, 1]]]}),
    ),
    Bad(
        "three_coordinates",
        "POST",
        "/plan",
        422,
        "invalid_request",
        _json({"polygon": [[0, 0, 0], [1, 0, 0], [1, 1, 0]]}),
    ),
    Bad(
        "two_points", "POST", "/plan", 422, "too_few_vertices", _json({"polygon": [[0, 0], [1, 0]]})
    ),
    Bad(
        "zero_area", "POST", "/plan", 422, "zero_area", _json({"polygon": [[0, 0], [1, 1], [2, 2]]})
    ),
    Bad("bowtie", "POST", "/plan", 422, "self_intersection", _json({"polygon": BOWTIE})),
    Bad("touching_vertex", "POST", "/plan", 422, "self_intersection", _json({"polygon": TOUCHING})),
    Bad(
        "duplicate_vertex",
        "POST",
        "/plan",
        422,
        "duplicate_vertex",
        _json({"polygon": [[0, 0], [10, 0], [10, 10], [10, 0], [0, 10]]}),
    ),
    Bad("hole_outside", "POST", "/plan", 422, "hole_outside", _json({"polygon": HOLE_OUTSIDE})),
    Bad("holes_overlap", "POST", "/plan", 422, "holes_overlap", _json({"polygon": HOLES_OVERLAP})),
    Bad(
        "geojson_wrong_type",
        "POST",
        "/plan",
        422,
        "invalid_request",
        _json({"polygon": {"type": "MultiPolygon", "coordinates": []}}),
    ),
    Bad(
        "huge_coordinates",
        "POST",
        "/plan",
        422,
        "huge_coordinates",
        _json({"polygon": [[0, 0], [1e10, 0], [0, 1e10]]}),
    ),
    Bad(
        "absurd_coordinates",
        "POST",
        "/plan",
        422,
        "invalid_request",
        _json({"polygon": [[0, 0], [1e300, 0], [0, 1e300]]}),
    ),
    Bad(
        "vertices_over_limit",
        "POST",
        "/plan",
        413,
        "too_many_vertices",
        _json({"polygon": _ring(6000)}),
    ),
    Bad(
        "200000_vertices",
        "POST",
        "/plan",
        413,
        "body_too_large",
        _json({"polygon": _ring(200_000)}),
    ),
    Bad(
        "oversized_body",
        "POST",
        "/plan",
        413,
        "body_too_large",
        _raw('{"polygon": "' + "x" * 2_000_000 + '"}'),
    ),
    Bad("oversized_chunked_body", "POST", "/plan", 413, "body_too_large", _chunks(2_000_000)),
    Bad(
        "negative_speed",
        "POST",
        "/plan",
        422,
        "invalid_request",
        _json({"polygon": SQUARE, "intruder_speed": -1}),
    ),
    Bad(
        "zero_speed",
        "POST",
        "/plan",
        422,
        "invalid_request",
        _json({"polygon": SQUARE, "intruder_speed": 0}),
    ),
    Bad(
        "negative_seed",
        "POST",
        "/plan",
        422,
        "invalid_request",
        _json({"polygon": SQUARE, "seed": -3}),
    ),
    Bad(
        "string_seed",
        "POST",
        "/plan",
        422,
        "invalid_request",
        _json({"polygon": SQUARE, "seed": "7"}),
    ),
    Bad(
        "goal_bias_one",
        "POST",
        "/plan",
        422,
        "invalid_request",
        _json({"polygon": SQUARE, "rrt": {"goal_bias": 1}}),
    ),
    Bad(
        "unknown_field",
        "POST",
        "/plan",
        422,
        "invalid_request",
        _json({"polygon": SQUARE, "colour": "red"}),
    ),
    Bad(
        "rrt_not_object",
        "POST",
        "/plan",
        422,
        "invalid_request",
        _json({"polygon": SQUARE, "rrt": [1]}),
    ),
    Bad(
        "time_over_ceiling",
        "POST",
        "/plan",
        422,
        "invalid_option",
        _json({"polygon": SQUARE, "rrt": {"time_limit_s": 3600}, "refine": {"time_limit_s": 3600}}),
    ),
    Bad(
        "intruder_outside",
        "POST",
        "/plan",
        422,
        "outside_polygon",
        _json({"polygon": SQUARE, "intruder_start": [20, 20]}),
    ),
    Bad(
        "exhausted_budget",
        "POST",
        "/plan",
        422,
        "planner_exhausted",
        _json(
            {
                "polygon": L_SHAPE,
                "seed": 1,
                # the time limit too: past the iteration cap the RRT joins the open
                # cuts by shortest paths (proute.cut_paths) while time is left
                "rrt": {"max_iterations": 1, "goal_bias": 0, "step": 0.001, "time_limit_s": 1e-6},
            }
        ),
    ),
    Bad("get_plan_method", "GET", "/plan", 405, "method_not_allowed", lambda ids: None),
    Bad(
        "unknown_plan",
        "GET",
        "/plans/p_00000000000000000000000000000000",
        404,
        "plan_not_found",
        lambda ids: None,
    ),
    Bad("unknown_plan_svg", "GET", "/plans/p_nope/svg", 404, "plan_not_found", lambda ids: None),
    Bad("unknown_route", "GET", "/nothing-here", 404, "not_found", lambda ids: None),
    Bad(
        "track_unknown_plan",
        "POST",
        "/track",
        404,
        "plan_not_found",
        _json({"plan_id": "p_nope", "intruder": [1, 1]}),
    ),
    Bad(
        "track_bad_plan_id",
        "POST",
        "/track",
        422,
        "invalid_request",
        _json({"plan_id": "../../etc/passwd", "intruder": [1, 1]}),
    ),
    Bad("track_negative_dt", "POST", "/track", 422, "invalid_request", _track(dt=-0.1)),
    Bad("track_zero_dt", "POST", "/track", 422, "invalid_request", _track(dt=0)),
    Bad(
        "track_negative_guard_speed",
        "POST",
        "/track",
        422,
        "invalid_request",
        _track(guard_speed=-1),
    ),
    Bad(
        "track_intruder_nan",
        "POST",
        "/track",
        422,
        "invalid_request",
        lambda ids: ('{{"plan_id": "{}", "intruder": [NaN, 1]}}'.format(ids["square"])).encode(),
    ),
    Bad(
        "track_tampered_state",
        "POST",
        "/track",
        422,
        "invalid_state",
        _track(state={"v": 1, "token": "eyJwbGFuX2lkIjoieCJ9.AAAA"}),
    ),
    Bad(
        "track_foreign_state",
        "POST",
        "/track",
        422,
        "invalid_state",
        _track(state={"guard": [1, 1]}),
    ),
    Bad("track_state_not_object", "POST", "/track", 422, "invalid_request", _track(state=[1, 2])),
    Bad(
        "track_unknown_strategy", "POST", "/track", 422, "invalid_request", _track(strategy="magic")
    ),
    Bad("track_game_without_data", "POST", "/track", 422, "no_game_data", _track(strategy="game")),
]


@pytest.fixture(scope="module")
def plan_ids(client: httpx.Client) -> dict[str, str]:
    square = client.post("/plan", json={"polygon": SQUARE, "seed": 1})
    assert square.status_code == 201, square.text
    return {"square": square.json()["plan_id"]}


def test_table_is_large_enough() -> None:
    assert len(CASES) >= 25
    assert len({c.name for c in CASES}) == len(CASES)


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_bad_input(client: httpx.Client, plan_ids: dict[str, str], case: Bad) -> None:
    content = case.body(plan_ids)
    try:
        response = client.request(
            case.method, case.path, content=content, headers=dict(case.headers)
        )
    except httpx.WriteError:  # the server may close while a huge body is still being sent
        assert case.status == 413
        return
    assert response.status_code == case.status, response.text[:500]
    body = response.json()
    assert isinstance(body["detail"], dict), body
    assert isinstance(body["detail"]["message"], str)
    if case.code is not None:
        assert body["detail"]["code"] == case.code, body
    assert "Traceback" not in response.text


def test_still_healthy_after_the_table(client: httpx.Client) -> None:
    assert client.get("/healthz").json() == {"status": "ok"}
    assert client.get("/readyz").status_code == 200
