"""The service's parts of the plan document: summary, warnings, trees on request, GeoJSON.

In process (``service.planning.plan_document``, what a worker runs) plus one HTTP round
trip for the GeoJSON Feature that POST /plan used to refuse.
"""

from __future__ import annotations

import copy
import json
from typing import Any

import httpx
import pytest
from svc_helpers import L_SHAPE, SQUARE

from proute.document import TREES_OMITTED, lonlat_warning, plan_summary
from service.planning import plan_document

FAST = {"seed": 1, "refine": {"enabled": False}}
#: Three teeth, four reflex vertices: pairs of representatives, so v' > 0.
COMB = [
    [0, 0],
    [10, 0],
    [10, 8],
    [8, 8],
    [8, 2],
    [6, 2],
    [6, 8],
    [4, 8],
    [4, 2],
    [2, 2],
    [2, 8],
    [0, 8],
]


@pytest.fixture(scope="module")
def l_doc() -> dict[str, Any]:
    return plan_document({"polygon": COMB, **FAST})


def test_summary_of_a_bounded_plan(l_doc: dict[str, Any]) -> None:
    summary = l_doc["summary"]
    assert summary["feasible"] is True
    assert summary["guard_speed"] == l_doc["speeds"]["v_prime"]
    assert summary["speed_ratio"] == l_doc["speeds"]["rho"]
    assert l_doc["speeds"]["v_prime"] > 0
    assert f"{l_doc['speeds']['v_prime']:.4g} units/s" in summary["message"]


def test_summary_scales_with_the_intruder_speed() -> None:
    doc = plan_document({"polygon": COMB, "intruder_speed": 2.5, **FAST})
    summary = doc["summary"]
    assert summary["guard_speed"] == pytest.approx(2.5 * summary["speed_ratio"])
    assert "speed 2.5 units/s" in summary["message"]


def test_summary_of_a_convex_plan_says_v_prime_zero() -> None:
    summary = plan_document({"polygon": SQUARE, **FAST})["summary"]
    assert summary == {
        "feasible": True,
        "guard_speed": 0.0,
        "speed_ratio": 0.0,
        "message": summary["message"],
    }
    assert summary["message"].startswith("v' = 0")


def test_summary_of_an_unbounded_pair_names_it(l_doc: dict[str, Any]) -> None:
    doc = copy.deepcopy(l_doc)
    doc["route"]["representatives"] = [
        {"reflex_vertex": 3, "cut": 0, "vertex": 0},
        {"reflex_vertex": 7, "cut": None, "vertex": 1},
    ]
    doc["speeds"].update(bounded=False, v_prime=None, rho=None, worst_pair=[0, 1])
    summary = plan_summary(doc)
    assert summary["feasible"] is False and summary["guard_speed"] is None
    assert summary["message"].startswith("no finite guard speed is certified on this route")
    assert "pair 0, 1 (representatives of reflex vertices 3 and 7)" in summary["message"]


def test_summary_of_unserved_vertices_names_them(l_doc: dict[str, Any]) -> None:
    doc = copy.deepcopy(l_doc)
    doc["speeds"].update(bounded=False, v_prime=None, rho=None)
    doc["unserved_reflex_vertices"] = [4]
    assert "reflex vertices [4]" in plan_summary(doc)["message"]


def test_stage_trees_only_on_request(l_doc: dict[str, Any]) -> None:
    assert all("route" not in s for s in l_doc["stages"])
    assert all(s["route_omitted"] == TREES_OMITTED for s in l_doc["stages"])
    full = plan_document({"polygon": COMB, **FAST, "include": ["trees"]})
    assert all(isinstance(s["route"]["edges"], list) for s in full["stages"])
    # the rest of the document is the same plan (same seed)
    assert full["route"] == l_doc["route"] and full["speeds"] == l_doc["speeds"]
    assert len(json.dumps(full)) > len(json.dumps(l_doc))


def test_unknown_include_is_refused() -> None:
    from pydantic import ValidationError

    from service.schemas import PlanRequest

    with pytest.raises(ValidationError, match="include"):
        PlanRequest.model_validate({"polygon": SQUARE, "include": ["everything"]})


def _feature(ring: list[list[float]]) -> dict[str, Any]:
    geometry = {"type": "Polygon", "coordinates": [ring]}
    return {"type": "Feature", "geometry": geometry, "properties": {"name": "L"}}


@pytest.mark.parametrize(
    "polygon",
    [
        _feature(COMB),
        {"type": "FeatureCollection", "features": [_feature(COMB)]},
    ],
    ids=["Feature", "FeatureCollection"],
)
def test_geojson_features_plan_like_the_ring(
    polygon: dict[str, Any], l_doc: dict[str, Any]
) -> None:
    doc = plan_document({"polygon": polygon, **FAST})
    assert doc["polygon"] == l_doc["polygon"] and doc["route"] == l_doc["route"]


def test_feature_collection_of_two_is_refused(client: httpx.Client) -> None:
    two = {"type": "FeatureCollection", "features": [_feature(L_SHAPE), _feature(SQUARE)]}
    response = client.post("/plan", json={"polygon": two})
    assert response.status_code == 422
    assert response.json()["detail"]["field"] == "polygon.features"


def test_feature_over_http(client: httpx.Client) -> None:
    response = client.post("/plan", json={"polygon": _feature(SQUARE), "seed": 1})
    assert response.status_code == 201, response.text
    assert response.json()["summary"]["feasible"] is True


def test_point_feature_is_refused_naming_the_geometry(client: httpx.Client) -> None:
    point = {"type": "Feature", "geometry": {"type": "Point", "coordinates": [1, 2]}}
    response = client.post("/plan", json={"polygon": point})
    assert response.status_code == 422
    assert response.json()["detail"]["field"].startswith("polygon.geometry")


def test_lonlat_coordinates_get_a_warning() -> None:
    # an L-shaped yard in Berlin, about 34 m x 56 m, in degrees
    lon, lat, d = 13.4050, 52.5200, 0.0005
    ring = [[lon + d * x / 10, lat + d * y / 10] for x, y in L_SHAPE]
    doc = plan_document({"polygon": ring, **FAST})
    (warning,) = doc["warnings"]
    assert warning["code"] == "lonlat_coordinates"
    assert "0.608 of a degree of y" in warning["message"]  # cos(52.52 deg)


@pytest.mark.parametrize(
    "ring",
    [
        L_SHAPE,  # metres near the origin
        [[x / 100, y / 100] for x, y in L_SHAPE],  # a 10 cm part near the origin
        [[500 + x, 300 + y] for x, y in L_SHAPE],  # pixels
        [[13.4 + x, 52.5 + y] for x, y in L_SHAPE],  # 10 units wide: not a building in degrees
    ],
)
def test_metric_coordinates_get_no_warning(ring: list[list[float]]) -> None:
    assert lonlat_warning(ring) is None
