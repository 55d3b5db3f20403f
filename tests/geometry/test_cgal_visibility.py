"""CGAL Visibility_2 test cases against :func:`visibility_polygon` (SPEC.md section 3).

The cases (hand-made degenerate polygons by Huang, Bungiu and Hemmer, with query points
inside, on edges and on vertices, and CGAL's expected region as a list of segments) are
read from ``../shared/polygons/cgal_visibility2_tests`` and skipped when absent.

CGAL's expected segments may contain needles (zero-area spikes, e.g. case 22's
(3, 2)-(4, 2)), which our ring omits by design (see :mod:`proute.geometry.visibility`).
So we compare the polygonal part: the faces that the expected segments bound
(``shapely.ops.polygonize``), by area and by the area of the symmetric difference.
Every segment of the expected region, needles included, must still be seen from the
query point, which checks the needles themselves.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import shapely
from shapely.ops import polygonize

from proute import Environment
from proute.geometry.polygon import signed_area
from proute.geometry.visibility import visibility_polygon

CASES_DIR = Path(__file__).resolve().parents[2] / ".." / "shared" / "polygons"
CASES_DIR = CASES_DIR / "cgal_visibility2_tests"
CASE_FILES = sorted(CASES_DIR.glob("*.json")) if CASES_DIR.is_dir() else []


def _load(path: Path) -> dict[str, Any]:
    return json.loads(path.read_text())


def _expected_region(segments: list[list[list[float]]]) -> shapely.Geometry:
    lines = [shapely.LineString(s) for s in segments if s[0] != s[1]]
    return shapely.union_all(list(polygonize(shapely.union_all(lines))))


def test_cases_present_or_skipped() -> None:
    if not CASE_FILES:
        pytest.skip(f"CGAL Visibility_2 cases not found in {CASES_DIR}")
    assert len(CASE_FILES) == 22


@pytest.mark.parametrize("path", CASE_FILES, ids=[p.stem for p in CASE_FILES])
def test_cgal_case(path: Path) -> None:
    case = _load(path)
    env = Environment(case["vertices"])
    query = np.asarray(case["query_point"], dtype=float)
    ring = visibility_polygon(env, query)
    assert signed_area(ring) > 0.0
    region = shapely.Polygon(ring)
    assert region.is_valid
    expected = _expected_region(case["expected_visibility_segments"])
    tol = 1e-6 * env.shape.area
    assert region.area == pytest.approx(expected.area, abs=tol)
    assert region.symmetric_difference(expected).area <= tol
    for a, b in case["expected_visibility_segments"]:
        mid = 0.5 * (np.asarray(a) + np.asarray(b))
        assert env.segment_in_polygon(query, mid), (a, b)
