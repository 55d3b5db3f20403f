"""Occupancy-grid import (proute/maps.py, issue 18): known floors rasterised and read back."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import shapely

pytest.importorskip("skimage", reason="the maps extra (scikit-image) is not installed")
pytest.importorskip("PIL", reason="the maps extra (Pillow) is not installed")
pytest.importorskip("yaml", reason="the maps extra (PyYAML) is not installed")

from proute.maps import (
    CellClass,
    InvalidMap,
    OccupancyGrid,
    classify_cells,
    free_space_polygon,
    import_map,
    load_map,
    rasterize_polygon,
    write_map,
)

OFFICE = Path(__file__).resolve().parents[2] / "shared" / "polygons" / "buildings"


def l_room(width: float = 7.3, depth: float = 5.1, arm: float = 2.4) -> shapely.Polygon:
    """An L-shaped room (metres, walls off the grid), made here."""
    return shapely.Polygon([[0, 0], [width, 0], [width, arm], [arm, arm], [arm, depth], [0, depth]])


def comb(teeth: int = 5, tooth: float = 1.23, gap: float = 1.07, height: float = 3.1):
    """A comb: a 1.2 m base corridor with ``teeth`` rooms of width ``tooth`` above it."""
    base = 1.2
    pts = [[0.0, 0.0]]
    width = teeth * tooth + (teeth - 1) * gap
    pts.append([width, 0.0])
    x = width
    for k in range(teeth):
        pts += [[x, base + height], [x - tooth, base + height]]
        x -= tooth
        if k < teeth - 1:
            pts += [[x, base], [x - gap, base]]
            x -= gap
    return shapely.Polygon(pts)


def rotated_l() -> shapely.Polygon:
    """The L-room turned by 17 degrees: every wall is a staircase in the raster."""
    from shapely import affinity

    return affinity.rotate(l_room(), 17.0, origin=(0, 0))


def office() -> shapely.Polygon:
    path = OFFICE / "office-17-0.json"
    if not path.is_file():
        pytest.skip(f"{path} is absent (../shared/polygons)")
    return shapely.Polygon(json.loads(path.read_text())["vertices"])


FLOORS = {"l_room": l_room, "comb": comb, "rotated_l": rotated_l, "office": office}


def iou(a: shapely.Geometry, b: shapely.Geometry) -> float:
    return float(a.intersection(b).area / a.union(b).area)


def n_vertices(poly: shapely.Polygon) -> int:
    return sum(len(r.coords) - 1 for r in [poly.exterior, *poly.interiors])


def raster_cells(poly: shapely.Polygon, resolution: float) -> shapely.Geometry:
    """The union of the free cells of the raster, as squares: what any import can know."""
    image, origin = rasterize_polygon(poly, resolution)
    grid = OccupancyGrid(classify_cells(image), resolution, origin)
    boxes = []
    for row, line in enumerate(grid.free):  # one box per run of free cells in a row
        edges = np.flatnonzero(np.diff(np.concatenate([[0], line.astype(np.int8), [0]])))
        for start, stop in zip(edges[::2], edges[1::2], strict=True):
            (x0, y0), (x1, y1) = grid.to_world(
                np.array([row + 0.5, row - 0.5]), np.array([start - 0.5, stop - 0.5])
            )
            boxes.append(shapely.box(x0, y0, x1, y1))
    return shapely.union_all(boxes)


def make_map(tmp_path: Path, poly: shapely.Polygon, resolution: float, **kw) -> Path:
    image, origin = rasterize_polygon(poly, resolution)
    return write_map(tmp_path / "floor", image, resolution, origin, **kw)


@pytest.mark.parametrize("resolution", [0.05, 0.10])
@pytest.mark.parametrize("name", list(FLOORS))
def test_reimport_matches_the_original(tmp_path: Path, name: str, resolution: float) -> None:
    original = FLOORS[name]()
    floor = import_map(make_map(tmp_path, original, resolution))
    poly = floor.polygon
    assert poly.is_valid and isinstance(poly, shapely.Polygon)
    assert iou(poly, original) >= 0.98
    # the raster's own error is the bound; simplification at 1.5 cells costs almost nothing
    assert iou(poly, original) >= iou(raster_cells(original, resolution), original) - 0.003
    n0, n1 = n_vertices(original), n_vertices(poly)
    assert n0 / 2 <= n1 <= 2 * n0, (n0, n1)
    # every vertex within about a cell of the original's boundary: metres, not cells
    assert shapely.hausdorff_distance(poly.exterior, original.exterior) <= 2 * resolution
    assert floor.tolerance == pytest.approx(1.5 * resolution)


def test_axis_aligned_room_comes_back_exactly(tmp_path: Path) -> None:
    """Walls on the grid: the outline is the cell edges, corners and all (no chamfers)."""
    room = shapely.Polygon([[0, 0], [10, 0], [10, 4], [4, 4], [4, 10], [0, 10]])
    poly = import_map(make_map(tmp_path, room, 0.1)).polygon
    assert n_vertices(poly) == 6
    assert iou(poly, room) == pytest.approx(1.0, abs=1e-9)


def test_origin_and_resolution_are_honoured(tmp_path: Path) -> None:
    room = l_room()
    image, _ = rasterize_polygon(room, 0.05)
    a = import_map(write_map(tmp_path / "a", image, 0.05, (0.0, 0.0, 0.0))).polygon
    b = import_map(write_map(tmp_path / "b", image, 0.05, (-12.5, 3.25, 0.0))).polygon
    c = import_map(write_map(tmp_path / "c", image, 0.10, (0.0, 0.0, 0.0))).polygon
    ax0, ay0, ax1, ay1 = a.bounds
    # the lower-left corner of the lower-left cell is the origin: 3 border cells here
    assert (ax0, ay0) == pytest.approx((3 * 0.05, 3 * 0.05))
    assert b.bounds == pytest.approx((ax0 - 12.5, ay0 + 3.25, ax1 - 12.5, ay1 + 3.25))
    assert c.bounds == pytest.approx(tuple(2 * v for v in a.bounds))
    assert c.area == pytest.approx(4 * a.area)


def test_image_rows_run_down_the_map(tmp_path: Path) -> None:
    """Row 0 of the image is the top of the map: the L's arm stays where it was."""
    image = np.zeros((6, 4), dtype=np.uint8)
    image[1, 1] = 254  # one free cell, second row from the top, second column
    grid = load_map(write_map(tmp_path / "m", image, 1.0, (10.0, 20.0, 0.0)))
    poly = free_space_polygon(grid, simplify=0).polygon
    assert poly.bounds == pytest.approx((11.0, 24.0, 12.0, 25.0))


def test_yaw_rotates_the_map_about_its_origin(tmp_path: Path) -> None:
    from shapely import affinity

    room = l_room()
    image, origin = rasterize_polygon(room, 0.05)
    flat = import_map(write_map(tmp_path / "a", image, 0.05, origin)).polygon
    turned = import_map(write_map(tmp_path / "b", image, 0.05, (*origin[:2], math.pi / 6)))
    expected = affinity.rotate(flat, 30.0, origin=origin[:2])
    assert iou(turned.polygon, expected) >= 0.999


def test_png_with_negate_reads_like_the_pgm(tmp_path: Path) -> None:
    room = comb()
    image, origin = rasterize_polygon(room, 0.05)
    pgm = import_map(write_map(tmp_path / "a", image, 0.05, origin)).polygon
    inverted = (255 - image).astype(np.uint8)
    png = import_map(
        write_map(tmp_path / "b", inverted, 0.05, origin, negate=True, image_format="png")
    ).polygon
    assert png.equals(pgm)


def test_holes_are_kept_and_small_ones_dropped(tmp_path: Path) -> None:
    hall = shapely.Polygon(
        [[0, 0], [12, 0], [12, 8], [0, 8]],
        holes=[
            [[3, 3], [5, 3], [5, 5], [3, 5]],  # a 4 m^2 pillar
            [[8, 2], [8.3, 2], [8.3, 2.3], [8, 2.3]],  # a 0.09 m^2 table leg
        ],
    )
    path = make_map(tmp_path, hall, 0.05)
    kept = import_map(path)
    assert len(kept.polygon.interiors) == 2
    assert iou(kept.polygon, hall) >= 0.98
    for ring in kept.polygon.interiors:  # RFC 7946: holes clockwise
        assert not ring.is_ccw
    assert kept.polygon.exterior.is_ccw
    filled = import_map(path, fill_holes_below=0.5)
    assert len(filled.polygon.interiors) == 1 and filled.holes_dropped == 1
    assert shapely.Polygon(filled.polygon.interiors[0]).area == pytest.approx(4.0, rel=0.05)


def test_noise_pixels(tmp_path: Path) -> None:
    """Speckle inside the free space and outside it: filled holes, ignored islands."""
    room = l_room()
    image, origin = rasterize_polygon(room, 0.05)
    rng = np.random.default_rng(18)
    free_rc = np.argwhere(image == 254)
    occ_rc = np.argwhere(image == 0)
    speckle = free_rc[rng.choice(len(free_rc), 40, replace=False)]
    islands = occ_rc[rng.choice(len(occ_rc), 40, replace=False)]
    image[speckle[:, 0], speckle[:, 1]] = 0
    image[islands[:, 0], islands[:, 1]] = 254
    path = write_map(tmp_path / "noisy", image, 0.05, origin)
    noisy = import_map(path)
    assert len(noisy.polygon.interiors) >= 30  # speckle away from the walls became holes
    assert noisy.components > 1  # free islands in the walls are components of their own
    clean = import_map(path, fill_holes_below=4 * 0.05**2)
    assert len(clean.polygon.interiors) == 0
    assert clean.polygon.is_valid
    assert iou(clean.polygon, room) >= 0.98
    assert n_vertices(clean.polygon) <= 2 * n_vertices(room)


def test_split_free_space_and_the_seed_point(tmp_path: Path) -> None:
    big = shapely.box(0, 0, 6, 4)
    small = shapely.box(7, 0, 9, 2)  # a separate room, 1 m of wall between them
    image, origin = rasterize_polygon(shapely.union_all([big, small]).envelope, 0.1)
    image[:] = 0
    for part in (big, small):
        sub, sub_origin = rasterize_polygon(part, 0.1, margin=0.0)
        r0 = image.shape[0] - round((sub_origin[1] - origin[1]) / 0.1) - sub.shape[0]
        c0 = round((sub_origin[0] - origin[0]) / 0.1)
        image[r0 : r0 + sub.shape[0], c0 : c0 + sub.shape[1]] |= sub
    path = write_map(tmp_path / "split", image, 0.1, origin)
    largest = import_map(path)
    assert largest.components == 2
    assert iou(largest.polygon, big) >= 0.98
    chosen = import_map(path, seed_point=(8.0, 1.0))
    assert iou(chosen.polygon, small) >= 0.98
    with pytest.raises(InvalidMap, match="occupied"):
        import_map(path, seed_point=(6.5, 1.0))
    with pytest.raises(InvalidMap, match="outside the map"):
        import_map(path, seed_point=(100.0, 1.0))


def test_diagonal_touch_does_not_connect(tmp_path: Path) -> None:
    """Two free cells touching at a corner are two components (a robot cannot pass)."""
    image = np.zeros((5, 5), dtype=np.uint8)
    image[1:3, 1:3] = 254
    image[3, 3] = 254
    grid = load_map(write_map(tmp_path / "d", image, 1.0, (0.0, 0.0, 0.0)))
    floor = free_space_polygon(grid, simplify=0)
    assert floor.components == 2 and floor.component_cells == 4
    assert floor.polygon.area == pytest.approx(4.0)


def test_saddle_inside_one_component_stays_valid(tmp_path: Path) -> None:
    """A component that touches itself at a cell corner: chamfered there, still valid."""
    image = np.zeros((6, 6), dtype=np.uint8)
    image[1, 1:5] = image[1:5, 1] = image[1:5, 4] = 254
    image[4, 1:3] = 254
    image[3, 3] = 254  # touches (4, 4)... and (4, 2) only at corners
    image[4, 3] = 0
    grid = load_map(write_map(tmp_path / "s", image, 1.0, (0.0, 0.0, 0.0)))
    poly = free_space_polygon(grid, simplify=0).polygon
    assert poly.is_valid


def test_classify_cells_follows_map_server() -> None:
    grey = np.array([[0, 254, 205, 80]], dtype=float)  # 80: p = 0.69 > 0.65
    cells = classify_cells(grey)
    assert cells.tolist() == [[CellClass.OCCUPIED, CellClass.FREE, CellClass.UNKNOWN, 100]]
    assert classify_cells(grey, negate=True)[0, 0] == CellClass.FREE
    raw = classify_cells(np.array([[0, 10, 50, 100, 255]], dtype=float), mode="raw")
    assert raw.tolist() == [[0, 0, -1, 100, -1]]
    with pytest.raises(InvalidMap, match="free_thresh"):
        classify_cells(grey, free_thresh=0.7, occupied_thresh=0.6)


@pytest.mark.parametrize(
    ("yaml_text", "match"),
    [
        ("resolution: 0.05\n", "image"),
        ("image: m.pgm\n", "resolution"),
        ("image: m.pgm\nresolution: -1\n", "resolution"),
        ("image: m.pgm\nresolution: 0.1\norigin: [0, nan]\n", "origin"),
        ("image: missing.pgm\nresolution: 0.1\n", "does not exist"),
        ("image: m.pgm\nresolution: 0.1\nmode: fancy\n", "mode"),
        ("- just\n- a list\n", "mapping"),
        ("image: m.pgm\nresolution: 0.1\nfree_thresh: 0.9\n", "free_thresh"),
    ],
)
def test_bad_yaml_names_the_problem(tmp_path: Path, yaml_text: str, match: str) -> None:
    (tmp_path / "m.pgm").write_bytes(b"P5\n2 2\n255\n" + bytes([254, 254, 254, 254]))
    (tmp_path / "m.yaml").write_text(yaml_text)
    with pytest.raises(InvalidMap, match=match):
        load_map(tmp_path / "m.yaml")


def test_garbage_image_and_empty_map(tmp_path: Path) -> None:
    (tmp_path / "bad.pgm").write_bytes(b"not an image")
    (tmp_path / "bad.yaml").write_text("image: bad.pgm\nresolution: 0.1\n")
    with pytest.raises(InvalidMap, match="cannot read"):
        load_map(tmp_path / "bad.yaml")
    grid = OccupancyGrid(np.full((4, 4), CellClass.OCCUPIED, dtype=np.int8), 0.1)
    with pytest.raises(InvalidMap, match="no free cell"):
        free_space_polygon(grid)
    free = OccupancyGrid(np.zeros((4, 4), dtype=np.int8), 0.1)
    with pytest.raises(InvalidMap, match="tolerance"):
        free_space_polygon(free, simplify=-1.0)


def test_cli_import_then_plan(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`proute import` prints a GeoJSON Polygon that the planner takes as it is."""
    from service.cli import main
    from service.planning import plan_document
    from service.schemas import PlanRequest

    yaml_path = make_map(tmp_path, l_room(), 0.1)
    assert main(["import", str(yaml_path)]) == 0
    captured = capsys.readouterr()
    floor = json.loads(captured.out)
    assert floor["type"] == "Polygon" and len(floor["coordinates"]) == 1
    assert "6 outer vertices" in captured.err
    doc = plan_document(
        PlanRequest.model_validate({"polygon": floor, "seed": 3, "refine": {"enabled": False}})
    )
    assert len(doc["polygon"]) == 6 and doc["essential_cuts"]

    (tmp_path / "floor.json").write_text(captured.out)
    assert main(["plan", str(tmp_path / "floor.json"), "--seed", "3", "--no-refine"]) == 0
    assert json.loads(capsys.readouterr().out)["polygon"] == doc["polygon"]


def test_cli_import_with_holes_is_planned_as_a_polygon_with_holes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from service.cli import main
    from service.planning import plan_document

    hall = shapely.Polygon([[0, 0], [6, 0], [6, 4], [0, 4]], holes=[[[2, 1], [3, 1], [3, 2]]])
    assert main(["import", str(make_map(tmp_path, hall, 0.1))]) == 0
    captured = capsys.readouterr()
    floor = json.loads(captured.out)
    assert len(floor["coordinates"]) == 2
    assert "--fill-holes-below" in captured.err
    # issue 19: the floor is planned (coverage route, the game's speed), not refused
    doc = plan_document(
        {"polygon": floor, "refine": {"enabled": False}, "game": {"grade_reflex": 0, "refine": 0}}
    )
    assert len(doc["holes"]) == 1
    assert doc["coverage"]["complete"]
    assert doc["speeds"]["v_prime"] is None and doc["speeds"]["v_prime_reason"]


def test_cli_import_bad_input_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from service.cli import main

    assert main(["import", str(tmp_path / "nope.yaml")]) == 2
    assert "invalid map" in capsys.readouterr().err
    yaml_path = make_map(tmp_path, l_room(), 0.1)
    assert main(["import", str(yaml_path), "--seed-point", "-50", "0"]) == 2
    assert "outside the map" in capsys.readouterr().err
