"""The plan document's one reader and writer (proute/document.py; issue 14)."""

from __future__ import annotations

import copy
import json
import math
from typing import Any

import numpy as np
import pytest

from proute.document import (
    MAX_STAGE_ROUTE_VERTICES,
    VERSION,
    encode_document,
    plan_to_dict,
    read_plan,
    stage_to_dict,
)
from proute.errors import InvalidState
from proute.pipeline import Plan, Stage, plan
from proute.route import Route, edge_index
from tests.scenes import SCENES


@pytest.fixture(scope="module")
def comb() -> Plan:
    return plan(SCENES["comb"], seed=1)


@pytest.fixture(scope="module")
def stored(comb: Plan) -> dict[str, Any]:
    """The document as a client gets it back (strict JSON, infinities as null)."""
    return json.loads(encode_document(comb.to_dict()))


def test_plan_to_dict_is_the_plan_document(comb: Plan) -> None:
    doc = comb.to_dict()
    assert doc == plan_to_dict(comb)
    assert list(doc)[:3] == ["polygon", "reflex_vertices", "essential_cuts"]
    assert doc["version"] == VERSION
    assert [s["name"] for s in doc["stages"]] == ["rrt", "pruned", "simplified"]


def test_read_plan_gives_back_the_final_route(comb: Plan, stored: dict[str, Any]) -> None:
    read = read_plan(stored)
    assert np.array_equal(read.env.vertices, comb.env.vertices)
    assert np.array_equal(read.route.vertices, comb.route.vertices)
    assert np.array_equal(read.route.edges, comb.route.edges)
    assert read.route.coverage == comb.route.coverage
    assert read.route.representatives == comb.route.representatives
    assert read.v_prime == comb.v_prime
    assert read.intruder_speed == comb.intruder_speed
    assert read.game_resolution is None


def test_read_plan_defaults(stored: dict[str, Any]) -> None:
    doc = copy.deepcopy(stored)
    doc["speeds"]["v_prime"] = None  # unbounded
    del doc["intruder_speed"]
    doc["speeds"]["game"] = {"resolution": 0.5}
    read = read_plan(doc)
    assert math.isinf(read.v_prime)
    assert read.intruder_speed == 1.0
    assert read.game_resolution == 0.5


@pytest.mark.parametrize(
    "spoil",
    [
        lambda d: d.pop("route"),
        lambda d: d.pop("speeds"),
        lambda d: d["route"].pop("representatives"),
        lambda d: d["route"]["representatives"].append({"vertex": 0}),
        lambda d: d["essential_cuts"].append([1, 2]),  # not an object
        lambda d: d["speeds"].update(v_prime="fast"),
        lambda d: d["speeds"].update(game={"h": 1.0}),
    ],
)
def test_read_plan_refuses_malformed_documents(stored: dict[str, Any], spoil: Any) -> None:
    doc = copy.deepcopy(stored)
    spoil(doc)
    with pytest.raises(InvalidState, match="malformed plan document"):
        read_plan(doc)


def test_stage_trees_over_the_limit_are_left_out() -> None:
    n = MAX_STAGE_ROUTE_VERTICES + 1
    edges = np.array([[k, k + 1] for k in range(n - 1)], dtype=np.int64)
    chain = Route(np.c_[np.arange(n, dtype=float), np.zeros(n)], edges)
    out = stage_to_dict(Stage("rrt", chain, math.inf, 0.0))
    assert out["route"] is None and str(n) in out["route_omitted"]
    assert out["v_prime"] is None


def test_edge_index_is_the_one_edge_id_map(comb: Plan) -> None:
    edges = comb.route.edges
    index = edge_index(edges)
    assert len(index) == len(edges)
    for e, (a, b) in enumerate(edges.tolist()):
        assert index[(min(a, b), max(a, b))] == e
    assert edge_index([[3, 1], [1, 2]]) == {(1, 3): 0, (1, 2): 1}
