"""Validation and normalisation of the environment polygon (SPEC.md section 0, API Errors).

Every ``InvalidPolygon`` code of :func:`proute.geometry.polygon.normalize_polygon` has a
test that checks the code *and* that the message names the defect.
"""

from __future__ import annotations

import math
import re
from typing import Any

import numpy as np
import pytest
import shapely
from hypothesis import given, settings

from proute import Environment, InvalidPolygon, ProuteError
from proute.geometry.polygon import MAX_ABS_COORDINATE, normalize_polygon, signed_area
from tests.scenes import SCENE_NAMES, SCENES
from tests.strategies import simple_polygons

SQUARE = [[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]]


def _refuse(vertices: Any) -> InvalidPolygon:
    with pytest.raises(InvalidPolygon) as info:
        normalize_polygon(vertices)
    err = info.value
    assert isinstance(err, ProuteError)
    assert err.to_dict()["code"] == err.code
    assert err.to_dict()["message"] == err.message == str(err)
    return err


# ----------------------------------------------------------------------------- codes
@pytest.mark.parametrize(
    "vertices",
    [[], [[0.0, 0.0]], [[0.0, 0.0], [1.0, 0.0]], [[0.0, 0.0], [1.0, 0.0], [0.0, 0.0]]],
    ids=["empty-list-of-pairs", "one", "two", "two-closed"],
)
def test_too_few_vertices(vertices: list[list[float]]) -> None:
    if not vertices:  # an empty list has no pair shape at all
        assert _refuse(vertices).code == "malformed"
        return
    err = _refuse(vertices)
    assert err.code == "too_few_vertices"
    count = len(vertices) - (1 if len(vertices) == 3 else 0)
    assert f"got {count}" in err.message
    assert err.details["count"] == count


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_names_vertex_and_value(bad: float) -> None:
    err = _refuse([[0.0, 0.0], [1.0, 0.0], [1.0, bad], [0.0, 1.0]])
    assert err.code == "non_finite"
    assert err.details["vertex"] == 2
    assert "vertex 2" in err.message
    assert repr(bad) in err.message  # "nan", "inf" or "-inf"


def test_huge_coordinates_names_vertex_and_value() -> None:
    err = _refuse([[0.0, 0.0], [2e9, 0.0], [0.0, 1.0]])
    assert err.code == "huge_coordinates"
    assert err.details["vertex"] == 1
    assert "vertex 1" in err.message and "2000000000.0" in err.message
    # the limit itself is accepted
    ok = normalize_polygon([[0.0, 0.0], [MAX_ABS_COORDINATE, 0.0], [0.0, MAX_ABS_COORDINATE]])
    assert ok.shape == (3, 2)


@pytest.mark.parametrize(
    "vertices",
    [
        [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]],
        [[0.0, 0.0], [3.0, 3.0], [1.0, 1.0]],
        [[0.0, 0.0], [1.0, 0.0], [2.0, 1e-13]],  # a sliver far below 1e-12 diam^2
    ],
    ids=["collinear", "collinear-back", "sliver"],
)
def test_zero_area(vertices: list[list[float]]) -> None:
    err = _refuse(vertices)
    assert err.code == "zero_area"
    assert "zero area" in err.message
    assert abs(err.details["area"]) <= 1e-12 * 10


@pytest.mark.parametrize(
    ("vertices", "edges", "point"),
    [
        ([[0.0, 0.0], [2.0, 2.0], [2.0, 0.0], [0.0, 2.0]], [0, 2], (1.0, 1.0)),
        # symmetric bowtie: zero *signed* area, but the defect is the crossing
        ([[0.0, 0.0], [2.0, 0.0], [0.0, 2.0], [2.0, 2.0]], [1, 3], (1.0, 1.0)),
        # asymmetric bowtie, crossing at (1, 1.5)
        ([[0.0, 0.0], [2.0, 3.0], [2.0, 0.0], [0.0, 3.0]], [0, 2], (1.0, 1.5)),
    ],
    ids=["bowtie", "bowtie-zero-signed-area", "bowtie-asymmetric"],
)
def test_crossing_edges_named_with_point(
    vertices: list[list[float]], edges: list[int], point: tuple[float, float]
) -> None:
    err = _refuse(vertices)
    assert err.code == "self_intersection"
    assert err.details["edges"] == edges
    assert np.allclose(err.details["point"], point)
    assert f"edges {edges[0]} and {edges[1]} cross" in err.message
    assert f"({point[0]:.6g}, {point[1]:.6g})" in err.message


def test_touching_vertex_on_non_adjacent_edge() -> None:
    # vertex 3 (2, 0) lies on edge 0 ((0, 0)-(4, 0)): the ring touches itself
    err = _refuse([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [2.0, 0.0], [0.0, 4.0]])
    assert err.code == "self_intersection"
    assert 0 in err.details["edges"]
    other = err.details["edges"][1]
    assert other in (2, 3)  # both edges at vertex 3 touch edge 0
    assert np.allclose(err.details["point"], (2.0, 0.0))
    assert re.search(rf"edges 0 and {other} \w+ at \(2, 0\)", err.message)


def test_nearly_touching_vertex_within_eps_is_refused() -> None:
    # vertex 3 is 1e-12 above edge 0: closer than eps = 1e-9 * diam
    err = _refuse([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [2.0, 1e-12], [0.0, 4.0]])
    assert err.code == "self_intersection"
    assert err.details["edges"][0] == 0
    assert "edges 0 and" in err.message


def test_duplicate_consecutive_vertices_named() -> None:
    err = _refuse([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    assert err.code == "duplicate_vertex"
    assert err.details["vertices"] == [1, 2]
    assert "vertices 1 and 2 coincide at [1.0, 0.0]" in err.message


def test_duplicate_non_consecutive_vertices_named() -> None:
    # (2, 2) appears as vertex 2 and vertex 5: the boundary pinches there
    err = _refuse([[0.0, 0.0], [4.0, 0.0], [2.0, 2.0], [4.0, 4.0], [0.0, 4.0], [2.0, 2.0]])
    assert err.code == "duplicate_vertex"
    assert err.details["vertices"] == [2, 5]
    assert "vertices 2 and 5 coincide at [2.0, 2.0]" in err.message


@pytest.mark.parametrize(
    ("vertices", "edges", "vertex"),
    [
        # a spike up from the top edge that folds back on itself at its tip, vertex 4
        ([[0, 0], [4, 0], [4, 4], [2, 4], [2, 6], [2, 5], [0, 4]], [3, 4], 4),
        # the right wall goes up to (4, 4) and folds back down to (4, 2)
        ([[0, 0], [4, 0], [4, 4], [4, 2], [0, 4]], [1, 2], 2),
    ],
    ids=["spike-tip", "wall-fold"],
)
def test_spike_folding_back(vertices: list[list[float]], edges: list[int], vertex: int) -> None:
    err = _refuse(vertices)
    assert err.code == "self_intersection"
    assert err.details["edges"] == edges
    assert f"edges {edges[0]} and {edges[1]} overlap" in err.message
    assert f"folds back at vertex {vertex}" in err.message


def test_geojson_with_holes_refused() -> None:
    geo = {
        "type": "Polygon",
        "coordinates": [
            [[0, 0], [4, 0], [4, 4], [0, 4], [0, 0]],
            [[1, 1], [2, 1], [2, 2], [1, 1]],
            [[3, 3], [3.5, 3], [3.5, 3.5], [3, 3]],
        ],
    }
    err = _refuse(geo)
    assert err.code == "holes_not_supported"
    assert err.details["holes"] == 2
    assert "2 hole(s)" in err.message


def test_geojson_without_holes_accepted() -> None:
    geo = {"type": "Polygon", "coordinates": [[[0, 0], [0, 4], [4, 4], [4, 0], [0, 0]]]}
    out = normalize_polygon(geo)
    assert out.shape == (4, 2)
    assert signed_area(out) == pytest.approx(16.0)


@pytest.mark.parametrize(
    "vertices",
    [
        [[0.0, 0.0], [1.0], [1.0, 1.0]],
        "abc",
        [[0, 0, 0], [1, 0, 0], [1, 1, 0]],
        None,
        [[0.0, "x"], [1.0, 0.0], [1.0, 1.0]],
        {"type": "Polygon", "coordinates": []},
        [0.0, 1.0, 2.0],
    ],
    ids=["ragged", "string", "3d", "none", "non-number", "empty-geojson", "flat"],
)
def test_malformed(vertices: Any) -> None:
    err = _refuse(vertices)
    assert err.code == "malformed"
    assert "[x, y]" in err.message


def test_every_documented_code_is_tested() -> None:
    documented = set(re.findall(r"``(\w+)``", normalize_polygon.__doc__ or ""))
    tested = {
        "malformed",
        "too_few_vertices",
        "non_finite",
        "huge_coordinates",
        "duplicate_vertex",
        "zero_area",
        "self_intersection",
        "holes_not_supported",
    }
    assert tested <= documented
    assert documented - tested <= {"code"}


def test_environment_raises_the_same_error() -> None:
    with pytest.raises(InvalidPolygon) as info:
        Environment([[0.0, 0.0], [2.0, 2.0], [2.0, 0.0], [0.0, 2.0]])
    assert info.value.code == "self_intersection"


# --------------------------------------------------------------------- normalisation
def test_clockwise_input_reversed_to_ccw() -> None:
    cw = SQUARE[::-1]
    out = normalize_polygon(cw)
    assert signed_area(out) > 0
    assert out.tolist() == SQUARE  # plain reversal of the reversed square


def test_repeated_closing_vertex_dropped_and_cw_reversed() -> None:
    out = normalize_polygon(SCENES["l_shape_cw_closed"])
    assert out.shape == (6, 2)
    assert signed_area(out) == pytest.approx(12.0)
    assert len({tuple(p) for p in out.tolist()}) == 6
    env = Environment(SCENES["l_shape_cw_closed"])
    assert [env.vertices[k].tolist() for k in env.reflex_vertices] == [[2.0, 2.0]]


def test_collinear_vertices_kept_and_not_reflex() -> None:
    env = Environment(SCENES["rooms_corridor"])
    assert env.n == 16
    collinear = [[2.0, 0.0], [6.0, 1.5], [10.0, 0.0], [6.0, 2.5]]
    for p in collinear:
        k = env.vertices.tolist().index(p)
        assert k not in env.reflex_vertices
    assert len(env.reflex_vertices) == 4


def test_output_read_only_float64_contiguous() -> None:
    out = normalize_polygon([[0, 0], [4, 0], [4, 4], [0, 4]])
    assert out.dtype == np.float64
    assert out.flags.c_contiguous
    assert not out.flags.writeable
    with pytest.raises(ValueError, match="read-only"):
        out[0, 0] = 1.0


def test_input_not_modified() -> None:
    given_ring = [[0, 4], [4, 4], [4, 0], [0, 0], [0, 4]]
    copy = [list(p) for p in given_ring]
    normalize_polygon(given_ring)
    assert given_ring == copy


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_scenes_are_valid(name: str) -> None:
    out = normalize_polygon(SCENES[name])
    assert signed_area(out) > 0
    assert shapely.Polygon(out).is_valid


@settings(max_examples=40, deadline=None)
@given(simple_polygons())
def test_generated_polygons_accepted_as_same_region(vertices: list[list[float]]) -> None:
    out = normalize_polygon(vertices)
    assert signed_area(out) > 0
    given_poly = shapely.Polygon(vertices)
    assert out.shape == (len(vertices), 2)
    assert shapely.Polygon(out).symmetric_difference(given_poly).area <= 1e-9 * given_poly.area
