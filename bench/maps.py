"""Occupancy-grid import benchmark (issue 18): time and fidelity of ``proute import``.

For maps of 200 x 200 to 4000 x 4000 cells at 5 cm, a generated office block (2 m
corridors every 10 m, 3.8 m x 3.7 m rooms behind 0.2 m walls with 0.9 m doors, a spine
corridor joining the corridors) is rasterised (:func:`proute.maps.rasterize_polygon`),
written as PGM + YAML, and imported again. Columns: cells, the floor's vertices, read
(YAML + PGM + classification) and trace (components, marching squares, simplification)
times in seconds, the imported vertices, the IoU with the original floor, and the IoU of
the raster itself (the union of its free cells: no import can beat it; up to 2000^2).

Run: ``.venv/bin/python bench/maps.py [--sizes 200 500 ...]``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import shapely
import shapely.affinity

from proute.maps import free_space_polygon, load_map, rasterize_polygon, write_map

RESOLUTION = 0.05
MARGIN = 0.5
#: Largest size whose raster IoU is computed (column ``raster_iou``; ``-`` above).
RASTER_IOU_MAX = 2000
#: Scale of the floor that puts its walls off the cell grid (the raster is aligned with
#: the floor's box).
OFF_GRID = 0.9871


def office_block(side: float) -> shapely.Polygon:
    """Corridors every 10 m with rooms both sides, in a ``side`` x ``side`` m square."""
    parts = [shapely.box(0.0, 0.0, 2.0, side)]  # the spine
    for y0 in np.arange(0.0, side - 6.0, 10.0):
        parts.append(shapely.box(0.0, y0 + 4.0, side, y0 + 6.0))
        top = min(y0 + 9.9, side)  # the last band's north rooms end at the block's edge
        for x in np.arange(2.2, side - 3.8, 4.0):
            parts.append(shapely.box(x, y0 + 0.1, x + 3.8, y0 + 3.8))  # south room
            parts.append(shapely.box(x + 1.0, y0 + 3.7, x + 1.9, y0 + 4.1))  # its door
            if top > y0 + 7.0:
                parts.append(shapely.box(x, y0 + 6.2, x + 3.8, top))  # north room
                parts.append(shapely.box(x + 1.0, y0 + 5.9, x + 1.9, y0 + 6.3))
    floor = shapely.union_all(parts)
    floor = floor if isinstance(floor, shapely.Polygon) else max(floor.geoms, key=lambda g: g.area)
    # off the grid: walls on cell edges would make the raster exact and the IoU trivially 1
    return shapely.affinity.scale(floor, OFF_GRID, OFF_GRID, origin=(0.0, 0.0))


def raster_iou(grid_free: np.ndarray, grid, floor: shapely.Polygon) -> float:
    boxes = []
    for row, line in enumerate(grid_free):
        edges = np.flatnonzero(np.diff(np.concatenate([[0], line.astype(np.int8), [0]])))
        for start, stop in zip(edges[::2], edges[1::2], strict=True):
            (x0, y0), (x1, y1) = grid.to_world(
                np.array([row + 0.5, row - 0.5]), np.array([start - 0.5, stop - 0.5])
            )
            boxes.append(shapely.box(min(x0, x1), min(y0, y1), max(x0, x1), max(y0, y1)))
    cells = shapely.union_all(boxes)
    return float(cells.intersection(floor).area / cells.union(floor).area)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[200, 500, 1000, 2000, 4000])
    args = parser.parse_args()
    load = Path("/proc/loadavg").read_text().split()[:3] if Path("/proc/loadavg").exists() else []
    print(f"load average at start: {' '.join(load)}")
    header = (
        f"{'cells':>11} {'floor_n':>8} {'read_s':>7} {'trace_s':>8} {'total_s':>8} "
        f"{'import_n':>9} {'iou':>7} {'raster_iou':>10}"
    )
    print(header)
    print("-" * len(header))
    with tempfile.TemporaryDirectory() as tmp:
        image, origin = rasterize_polygon(office_block(8.0), 0.5)
        warm = write_map(Path(tmp) / "warm", image, 0.5, origin)
        free_space_polygon(load_map(warm))  # imports scikit-image, Pillow, PyYAML: not timed
        for size in args.sizes:
            floor = office_block((size * RESOLUTION - 2 * MARGIN) / OFF_GRID)
            image, origin = rasterize_polygon(floor, RESOLUTION, margin=MARGIN)
            yaml_path = write_map(Path(tmp) / f"m{size}", image, RESOLUTION, origin)
            t0 = time.perf_counter()
            grid = load_map(yaml_path)
            t1 = time.perf_counter()
            imported = free_space_polygon(grid).polygon
            t2 = time.perf_counter()
            iou = imported.intersection(floor).area / imported.union(floor).area
            # the raster's own IoU unions a box per run of free cells: minutes above 2000^2
            raster = f"{raster_iou(grid.free, grid, floor):.4f}" if size <= RASTER_IOU_MAX else "-"
            n0 = sum(len(r.coords) - 1 for r in [floor.exterior, *floor.interiors])
            n1 = sum(len(r.coords) - 1 for r in [imported.exterior, *imported.interiors])
            print(
                f"{image.shape[0]:>5}x{image.shape[1]:<5} {n0:>8} {t1 - t0:>7.3f} {t2 - t1:>8.3f} "
                f"{t2 - t0:>8.3f} {n1:>9} {iou:>7.4f} {raster:>10}",
                flush=True,
            )
    load = Path("/proc/loadavg").read_text().split()[:3] if Path("/proc/loadavg").exists() else []
    print(f"load average at end: {' '.join(load)}")


if __name__ == "__main__":
    main()
