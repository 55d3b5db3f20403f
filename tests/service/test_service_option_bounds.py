"""Every numeric option has a bound that the schema states, and its extremes never give a 5xx.

The options are read from the served ``/openapi.json`` (so a new option without a bound
fails here), then each is sent at its bounds and just beyond them (issue 17).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
from svc_helpers import L_SHAPE, SQUARE

#: Request paths that hold coordinates, not options (their bounds are tested elsewhere).
_GEOMETRY = ("polygon", "intruder_start", "intruder", "state")
#: Bounds that depend on more than one field (stated in the field's description).
DERIVED_BOUNDS = {"game_grid_too_large", "game_grid_too_coarse"}


def _resolve(schema: dict[str, Any], components: dict[str, Any]) -> dict[str, Any]:
    while "$ref" in schema:
        schema = components[schema["$ref"].rsplit("/", 1)[1]]
    return schema


def numeric_options(
    schema: dict[str, Any], components: dict[str, Any], prefix: tuple[str, ...] = ()
) -> Iterator[tuple[tuple[str, ...], dict[str, Any]]]:
    """``(path, numeric schema)`` of every number or integer leaf of an object schema."""
    schema = _resolve(schema, components)
    for name, prop in (schema.get("properties") or {}).items():
        if not prefix and name in _GEOMETRY:
            continue
        path = (*prefix, name)
        prop = _resolve(prop, components)
        branches = [_resolve(b, components) for b in prop.get("anyOf", [prop])]
        for branch in branches:
            if branch.get("type") in ("number", "integer"):
                yield path, branch
            elif branch.get("type") == "object" or "properties" in branch:
                yield from numeric_options(branch, components, path)


def _cases(number: dict[str, Any]) -> list[tuple[float, bool]]:
    """``(value, valid)``: each bound, and the nearest value beyond it."""
    out: list[tuple[float, bool]] = []
    integer = number["type"] == "integer"
    for key, inclusive, direction in (
        ("minimum", True, -1),
        ("exclusiveMinimum", False, -1),
        ("maximum", True, 1),
        ("exclusiveMaximum", False, 1),
    ):
        if key not in number:
            continue
        bound = int(number[key]) if integer else float(number[key])
        if inclusive:
            out.append((bound, True))
            beyond = bound + direction if integer else math.nextafter(bound, direction * math.inf)
            out.append((beyond, False))
        else:
            out.append((bound, False))
            inside = bound - direction if integer else math.nextafter(bound, -direction * math.inf)
            out.append((inside, True))
    return out


def _set(body: dict[str, Any], path: tuple[str, ...], value: float) -> dict[str, Any]:
    target = body
    for part in path[:-1]:
        target = target.setdefault(part, {})
    target[path[-1]] = value
    return body


@pytest.fixture(scope="module")
def schema(client: httpx.Client) -> dict[str, Any]:
    return client.get("/openapi.json").json()


def _plan_options(schema: dict[str, Any]) -> list[tuple[tuple[str, ...], dict[str, Any]]]:
    components = schema["components"]["schemas"]
    return list(numeric_options(components["PlanRequest"], components))


def _track_options(schema: dict[str, Any]) -> list[tuple[tuple[str, ...], dict[str, Any]]]:
    components = schema["components"]["schemas"]
    return list(numeric_options(components["TrackRequest"], components))


def test_every_numeric_option_states_both_bounds(schema: dict[str, Any]) -> None:
    options = _plan_options(schema) + _track_options(schema)
    names = {".".join(path) for path, _ in options}
    # the options API.md documents are all found (the walk itself can fail)
    assert {"intruder_speed", "seed", "rrt.step", "game.resolution", "dt", "guard_speed"} <= names
    for path, number in options:
        assert {"minimum", "exclusiveMinimum"} & set(number), path
        assert {"maximum", "exclusiveMaximum"} & set(number), path
        prop_descriptions = number.get("description")
        assert prop_descriptions is None or prop_descriptions  # never an empty description


def _plan_body(path: tuple[str, ...], value: float) -> dict[str, Any]:
    # the L-shape exercises the RRT; budgets stay small so that every extreme is quick
    body: dict[str, Any] = {
        "polygon": L_SHAPE,
        "seed": 1,
        "rrt": {"time_limit_s": 5.0},
        "refine": {"enabled": path[0] == "refine", "time_limit_s": 2.0, "max_iterations": 3},
    }
    if path[0] == "game":
        body["game"] = {"enabled": True}
    return _set(body, path, value)


def test_plan_option_extremes(client: httpx.Client, schema: dict[str, Any]) -> None:
    seen = 0
    for path, number in _plan_options(schema):
        for value, valid in _cases(number):
            body = _plan_body(path, value)
            response = client.post("/plan", json=body, timeout=120)
            seen += 1
            where = f"{'.'.join(path)}={value!r}: {response.status_code} {response.text[:300]}"
            assert response.status_code < 500, where
            detail = response.json().get("detail") if response.status_code >= 400 else None
            if valid:
                # a bound itself is accepted by validation; the planner or a service
                # ceiling may still refuse it with its own documented 4xx
                assert (
                    detail is None
                    or detail.get("field") != ".".join(path)
                    or detail["code"] != "invalid_request"
                    or detail["errors"][0]["type"] in DERIVED_BOUNDS
                ), where
            else:
                assert response.status_code == 422, where
                assert detail["code"] == "invalid_request", where
                assert detail["field"] == ".".join(path), where
    assert seen >= 20


@pytest.mark.parametrize("resolution", [1e-4, 1e-6, 1e-9])
def test_fine_game_grid_is_a_422_naming_the_resolution(
    client: httpx.Client, resolution: float
) -> None:
    response = client.post(
        "/plan", json={"polygon": SQUARE, "game": {"enabled": True, "resolution": resolution}}
    )
    assert response.status_code == 422, response.text
    detail = response.json()["detail"]
    assert detail["field"] == "game.resolution"
    assert "at most 40000" in detail["message"], detail
    assert "game.resolution >= 0.05 for this polygon" in detail["message"], detail


def test_track_option_extremes(client: httpx.Client, schema: dict[str, Any]) -> None:
    created = client.post(
        "/plan", json={"polygon": L_SHAPE, "seed": 1, "refine": {"enabled": False}}
    )
    assert created.status_code == 201, created.text
    plan_id = created.json()["plan_id"]
    for path, number in _track_options(schema):
        for value, valid in _cases(number):
            body = _set({"plan_id": plan_id, "intruder": [1.0, 1.0]}, path, value)
            response = client.post("/track", json=body)
            where = f"{'.'.join(path)}={value!r}: {response.status_code} {response.text[:300]}"
            assert response.status_code < 500, where
            if valid:
                assert response.status_code == 200, where
                if path == ("guard_speed",) or path == ("dt",):
                    state = response.json()["state"]
                    again = client.post(
                        "/track", json={**body, "intruder": [2.0, 1.0], "state": state}
                    )
                    second = where + " (second step) " + again.text[:300]
                    # a 1-unit move in the smallest dt is refused as impossible, not a 500
                    assert again.status_code == 200 or (
                        again.status_code == 422
                        and again.json()["detail"]["code"] == "impossible_motion"
                    ), second
            else:
                assert response.status_code == 422, where
                assert response.json()["detail"]["field"] == ".".join(path), where
