"""Tests of :mod:`proute.render`: the SVG parses, counts match the document, and every
drawn coordinate lies inside the viewBox (y flipped)."""

from __future__ import annotations

import copy
import re
import sys
import types
import xml.etree.ElementTree as ET
from typing import Any

import pytest

from proute.errors import InvalidOption
from proute.render import plan_svg, trajectories_svg

SVG = "{http://www.w3.org/2000/svg}"

# A U-shape: reflex vertices 4 (7, 3) and 5 (3, 3); the arms are the shadows.
U_SHAPE = [[0, 0], [10, 0], [10, 10], [7, 10], [7, 3], [3, 3], [3, 10], [0, 10]]
RIGHT_ARM = [[7, 3], [10, 3], [10, 10], [7, 10]]
LEFT_ARM = [[0, 3], [3, 3], [3, 10], [0, 10]]


def u_shape_doc() -> dict[str, Any]:
    """A hand-made plan document on the U-shape (values plausible, not computed)."""
    return {
        "polygon": U_SHAPE,
        "reflex_vertices": [4, 5],
        "essential_cuts": [
            {
                "id": 0,
                "reflex_vertex": 4,
                "kind": "backward",
                "segment": [[7, 3], [10, 3]],
                "vertex": 0,
            },
            {
                "id": 1,
                "reflex_vertex": 5,
                "kind": "forward",
                "segment": [[3, 3], [0, 3]],
                "vertex": 2,
            },
        ],
        "route": {
            "vertices": [[8.5, 3.0], [5.0, 1.5], [1.5, 3.0], [5.0, 0.5]],
            "edges": [[0, 1], [1, 2], [1, 3]],
            "representatives": [
                {"reflex_vertex": 4, "cut": 0, "vertex": 0},
                {"reflex_vertex": 5, "cut": 1, "vertex": 2},
            ],
        },
        "speeds": {
            "bounded": True,
            "v_prime": 1.904,
            "rho": 1.904,
            "worst_pair": [0, 1],
            "pairs": [{"i": 0, "j": 1, "length": 7.616, "distance": 4.0, "speed": 1.904}],
        },
        "stages": [
            {"name": "rrt", "vertices": 40, "length": 50.0, "v_prime": 9.0, "seconds": 0.1},
            {"name": "pruned", "vertices": 4, "length": 8.6, "v_prime": 1.904, "seconds": 0.0},
        ],
        "seed": 1,
        "version": "0.1.0",
    }


def convex_doc() -> dict[str, Any]:
    """A convex plan: one route vertex, no reflex vertex, no cut, no pair."""
    return {
        "polygon": [[0, 0], [4, 0], [4, 4], [0, 4]],
        "reflex_vertices": [],
        "essential_cuts": [],
        "route": {"vertices": [[2.0, 2.0]], "edges": [], "representatives": []},
        "speeds": {"bounded": True, "v_prime": 0.0, "rho": 0.0, "worst_pair": None, "pairs": []},
        "stages": [{"name": "rrt", "vertices": 1, "length": 0.0, "v_prime": 0.0, "seconds": 0.0}],
    }


def unbounded_doc() -> dict[str, Any]:
    doc = u_shape_doc()
    doc["speeds"] = {
        "bounded": False,
        "v_prime": None,
        "rho": None,
        "worst_pair": [0, 1],
        "pairs": [{"i": 0, "j": 1, "length": 7.616, "distance": 0.0, "speed": None}],
        "unbounded_reason": "D_ij = 0 for pair (0, 1)",
    }
    doc["stages"][-1]["v_prime"] = None
    return doc


def parse(svg: str) -> ET.Element:
    root = ET.fromstring(svg)
    assert root.tag == f"{SVG}svg"
    return root


def with_class(root: ET.Element, name: str) -> list[ET.Element]:
    return [el for el in root.iter() if name in el.get("class", "").split()]


def by_id(root: ET.Element, name: str) -> ET.Element:
    found = [el for el in root.iter() if el.get("id") == name]
    assert len(found) == 1, name
    return found[0]


def drawn_points(root: ET.Element) -> list[tuple[float, float]]:
    """Every coordinate the picture draws (lines, circles, rects, polygons, paths)."""
    points: list[tuple[float, float]] = []
    for el in root.iter():
        tag = el.tag.removeprefix(SVG)
        if tag == "line":
            points += [(float(el.get("x1")), float(el.get("y1")))]
            points += [(float(el.get("x2")), float(el.get("y2")))]
        elif tag == "circle":
            points.append((float(el.get("cx")), float(el.get("cy"))))
        elif tag in ("polygon", "polyline"):
            for pair in el.get("points").split():
                x, y = pair.split(",")
                points.append((float(x), float(y)))
        elif tag == "path":
            nums = [float(v) for v in re.findall(r"-?\d+(?:\.\d+)?", el.get("d"))]
            points += list(zip(nums[::2], nums[1::2], strict=True))
        elif tag in ("rect", "text"):
            points.append((float(el.get("x")), float(el.get("y"))))
    return points


def assert_inside_viewbox(root: ET.Element) -> None:
    x0, y0, w, h = (float(v) for v in root.get("viewBox").split())
    points = drawn_points(root)
    assert points
    for x, y in points:
        assert x0 <= x <= x0 + w and y0 <= y <= y0 + h, (x, y)


def test_counts_match_document() -> None:
    doc = u_shape_doc()
    root = parse(plan_svg(doc, worst_regions=[RIGHT_ARM, LEFT_ARM]))
    assert by_id(root, "polygon").tag == f"{SVG}polygon"
    assert len(with_class(root, "essential-cut")) == len(doc["essential_cuts"])
    assert len(with_class(root, "route-edge")) == len(doc["route"]["edges"])
    assert len(with_class(root, "route-vertex")) == len(doc["route"]["vertices"])
    assert len(with_class(root, "representative")) == len(doc["route"]["representatives"])
    assert len(with_class(root, "coverage-point")) == 2
    assert len(with_class(root, "reflex-vertex")) == 2
    assert len(with_class(root, "worst")) == 2  # both representatives of pair (0, 1)
    assert len(with_class(root, "worst-region")) == 2
    labels = [el.text for el in with_class(root, "cut-label")]
    assert labels == ["c0", "c1"]
    assert_inside_viewbox(root)


def test_title_legend_scale_bar_and_distance() -> None:
    root = parse(plan_svg(u_shape_doc(), worst_regions=[RIGHT_ARM, LEFT_ARM]))
    title = by_id(root, "title").text
    assert "v′ = 1.9" in title and "ρ = 1.9" in title and "4 vertices" in title
    legend = by_id(root, "legend")
    texts = [el.text for el in legend.iter() if el.tag == f"{SVG}text"]
    assert "essential cut" in texts and "representative p(v)" in texts
    (worst_label,) = with_class(root, "worst-label")
    assert "D = 4" in worst_label.text
    scale = by_id(root, "scale-bar")
    assert any(el.text == "2 units" for el in scale.iter())


def test_y_axis_is_flipped_and_scale_is_uniform() -> None:
    root = parse(plan_svg(u_shape_doc(), show_star_regions=False, worst_regions=[]))
    circles = {
        int(el.get("data-index")): (float(el.get("cx")), float(el.get("cy")))
        for el in with_class(root, "route-vertex")
    }
    # vertex 0 at y = 3 is above vertex 1 at y = 1.5: a smaller pixel y.
    assert circles[0][1] < circles[1][1]
    # vertices 1 (5, 1.5) and 3 (5, 0.5): same pixel x, 1 unit apart vertically;
    # vertices 0 (8.5, 3) and 2 (1.5, 3): 7 units apart horizontally.
    assert circles[1][0] == pytest.approx(circles[3][0])
    per_unit_y = circles[3][1] - circles[1][1]
    per_unit_x = (circles[0][0] - circles[2][0]) / 7
    assert per_unit_y > 0
    assert per_unit_x == pytest.approx(per_unit_y, rel=1e-3)


def test_convex_plan() -> None:
    root = parse(plan_svg(convex_doc()))
    assert not with_class(root, "essential-cut")
    assert not with_class(root, "route-edge")
    assert not with_class(root, "representative")
    assert len(with_class(root, "route-vertex")) == 1
    assert "1 vertex" in by_id(root, "title").text
    assert_inside_viewbox(root)


def test_unbounded_plan() -> None:
    root = parse(plan_svg(unbounded_doc(), worst_regions=[RIGHT_ARM, LEFT_ARM]))
    title = by_id(root, "title").text
    assert "∞" in title and "unbounded" in title
    assert len(with_class(root, "representative")) == 2
    assert "D = 0" in with_class(root, "worst-label")[0].text
    assert_inside_viewbox(root)


def test_width_scales_the_picture() -> None:
    small = parse(plan_svg(u_shape_doc(), width=400, worst_regions=[]))
    large = parse(plan_svg(u_shape_doc(), width=1600, worst_regions=[]))
    assert float(small.get("width")) == 400 and float(large.get("width")) == 1600
    assert float(large.get("height")) == pytest.approx(4 * float(small.get("height")))
    edge_small = with_class(small, "route-edge")[0]
    edge_large = with_class(large, "route-edge")[0]
    assert float(edge_large.get("stroke-width")) == pytest.approx(
        4 * float(edge_small.get("stroke-width"))
    )


def test_text_is_escaped() -> None:
    doc = u_shape_doc()
    doc["stages"][-1]["name"] = "<pruned & co>"
    svg = plan_svg(doc, worst_regions=[])
    assert "<pruned" not in svg
    assert "pruned & co" in by_id(parse(svg), "title").text


def test_clockwise_closed_polygon_is_drawn() -> None:
    doc = convex_doc()
    doc["polygon"] = [[0, 0], [0, 4], [4, 4], [4, 0], [0, 0]]
    root = parse(plan_svg(doc))
    assert len(by_id(root, "polygon").get("points").split()) == 4
    assert_inside_viewbox(root)


def test_stage_selection() -> None:
    doc = u_shape_doc()
    assert "stage pruned" in by_id(parse(plan_svg(doc, stage="pruned")), "title").text
    with pytest.raises(InvalidOption, match="unknown stage"):
        plan_svg(doc, stage="nope")
    with pytest.raises(InvalidOption, match="no tree for stage 'rrt'"):
        plan_svg(doc, stage="rrt")
    # A stage entry carrying its own route is drawn, without the final route's worst pair.
    staged = copy.deepcopy(doc)
    staged["stages"][0]["route"] = {
        "vertices": [[5.0, 1.0], [8.0, 2.0], [2.0, 2.0]],
        "edges": [[0, 1], [0, 2]],
        "representatives": [],
    }
    root = parse(plan_svg(staged, stage="rrt"))
    assert len(with_class(root, "route-edge")) == 2
    assert not with_class(root, "worst")
    assert "v′ = 9" in by_id(root, "title").text


def test_invalid_width() -> None:
    with pytest.raises(InvalidOption):
        plan_svg(convex_doc(), width=0)


def test_trajectories_svg() -> None:
    guard = [[5.0, 1.0], [5.5, 1.5], [6.0, 2.0]]
    intruder = [[8.0, 5.0], [8.0, 6.0], [8.5, 8.0]]
    root = parse(trajectories_svg(U_SHAPE, guard, intruder, first_loss=2))
    assert by_id(root, "guard-path") is not None and by_id(root, "intruder-path") is not None
    assert len(with_class(root, "loss-marker")) == 2
    assert "lost at step 2" in by_id(root, "title").text
    assert_inside_viewbox(root)
    plain = parse(trajectories_svg(U_SHAPE, guard, intruder))
    assert not [el for el in plain.iter() if el.get("id") == "first-loss"]
    with pytest.raises(InvalidOption):
        trajectories_svg(U_SHAPE, guard, intruder, first_loss=3)


def test_real_plan() -> None:
    from proute.pipeline import plan

    doc = plan([[0, 0], [10, 0], [10, 4], [4, 4], [4, 10], [0, 10]], seed=1).to_dict()
    root = parse(plan_svg(doc))
    assert len(with_class(root, "essential-cut")) == len(doc["essential_cuts"])
    assert len(with_class(root, "route-edge")) == len(doc["route"]["edges"])
    assert len(with_class(root, "representative")) == len(doc["route"]["representatives"])
    assert_inside_viewbox(root)


def test_star_regions_are_optional(monkeypatch: pytest.MonkeyPatch) -> None:
    from proute.geometry import Environment

    doc = u_shape_doc()
    assert not with_class(parse(plan_svg(doc, show_star_regions=False)), "star-region")

    def broken(self: Environment, k: int) -> Any:
        raise NotImplementedError("star regions are not there yet")

    monkeypatch.setattr(Environment, "star_region", broken)
    root = parse(plan_svg(doc, worst_regions=[]))
    assert not with_class(root, "star-region")
    assert len(with_class(root, "route-edge")) == 3

    def square_ring(self: Environment, k: int) -> Any:
        x, y = self.vertices[k]
        return [[x, y], [x + 1, y], [x + 1, y - 1], [x, y - 1]]

    monkeypatch.setattr(Environment, "star_region", square_ring)
    stars = with_class(parse(plan_svg(doc, worst_regions=[])), "star-region")
    assert sorted(int(el.get("data-reflex-vertex")) for el in stars) == [4, 5]


def test_computed_worst_regions(monkeypatch: pytest.MonkeyPatch) -> None:
    """With ``worst_regions=None`` the regions come from ``proute.speeds.pair_regions``."""
    import numpy as np

    class Pocket:
        def __init__(self, ring: list[list[float]]) -> None:
            self.ring = np.asarray(ring, dtype=float)

    class Union:
        def __init__(self, ring: list[list[float]] | None) -> None:
            self.pockets = (Pocket(ring),) if ring else ()

    calls: list[tuple[int, int, int]] = []

    def fake_pair_regions(env: Any, route: Any, i: int, j: int) -> Any:
        calls.append((i, j, route.n_vertices))
        return Union(RIGHT_ARM), Union(LEFT_ARM), [0, 1, 2]

    fake = types.ModuleType("proute.speeds")
    fake.pair_regions = fake_pair_regions  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "proute.speeds", fake)
    root = parse(plan_svg(u_shape_doc()))
    assert calls == [(0, 1, 4)]
    sides = sorted(el.get("data-side") for el in with_class(root, "worst-region"))
    assert sides == ["i", "j"]
    assert_inside_viewbox(root)

    def failing(env: Any, route: Any, i: int, j: int) -> Any:
        raise RuntimeError("shadows not implemented")

    fake.pair_regions = failing  # type: ignore[attr-defined]
    root = parse(plan_svg(u_shape_doc()))
    assert not with_class(root, "worst-region")
    assert len(with_class(root, "representative")) == 2
    assert "D = 4" in with_class(root, "worst-label")[0].text


def test_large_tree_renders_quickly() -> None:
    import time

    import numpy as np

    rng = np.random.default_rng(3)
    points = rng.uniform([0.5, 0.5], [9.5, 2.5], size=(2000, 2))
    doc = u_shape_doc()
    doc["route"] = {
        "vertices": points.tolist(),
        "edges": [[int(rng.integers(0, k)), k] for k in range(1, len(points))],
        "representatives": [],
    }
    for cut in doc["essential_cuts"]:
        cut["vertex"] = None
    doc["speeds"]["worst_pair"] = None
    start = time.perf_counter()
    root = parse(plan_svg(doc, show_star_regions=False))
    assert time.perf_counter() - start < 2.0
    assert len(with_class(root, "route-edge")) == 1999


def test_union_rings_reads_the_pockets() -> None:
    import numpy as np

    from proute.render import _union_rings

    ring = np.asarray(RIGHT_ARM, dtype=float)
    pocket = types.SimpleNamespace(ring=ring)
    # ShadowUnion's shape; the u_side/w_side and u/w-only shapes of the parallel build are gone
    shapes = [types.SimpleNamespace(pockets=(pocket,))]
    for union in shapes:
        (got,) = _union_rings(union)
        assert np.array_equal(got, ring)
