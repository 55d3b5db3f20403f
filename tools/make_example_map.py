"""Make ``examples/maps/office.pgm`` and ``office.yaml``: a small map_server map of our own.

A 16 m x 9.5 m office floor (a 2 m corridor, three rooms to the north and two to the
south behind 0.2 m walls with 0.9 m doors), rasterised at
5 cm the way a mapping robot would see it: occupied walls, a free floor, an unknown
(grey, 205) margin around the building, and seeded speckle of sensor noise.

Run from the repository root: ``.venv/bin/python tools/make_example_map.py``. The output
is deterministic (seed 18), so re-running it reproduces the committed files.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import shapely

from proute.maps import rasterize_polygon, write_map

RESOLUTION = 0.05
SEED = 18
OUT = Path(__file__).resolve().parents[1] / "examples" / "maps" / "office"


def office_floor() -> shapely.Polygon:
    """The floor in metres: the union of the corridor, the rooms and their doorways."""
    corridor = shapely.box(0.0, 3.7, 16.0, 5.7)
    north = [(0.0, 5.0), (5.2, 10.6), (10.8, 16.0)]  # (x0, x1) of each room
    south = [(0.0, 7.9), (8.1, 16.0)]
    parts = [corridor]
    for x0, x1 in north:
        parts.append(shapely.box(x0, 5.9, x1, 9.5))  # behind a 0.2 m wall
        door = x0 + 1.0
        parts.append(shapely.box(door, 5.6, door + 0.9, 6.0))
    for x0, x1 in south:
        parts.append(shapely.box(x0, 0.0, x1, 3.5))
        door = x1 - 1.9
        parts.append(shapely.box(door, 3.4, door + 0.9, 3.8))
    return shapely.union_all(parts)


def main() -> None:
    floor = office_floor()
    image, origin = rasterize_polygon(floor, RESOLUTION, margin=0.5)
    rng = np.random.default_rng(SEED)
    free = np.argwhere(image == 254)
    speckle = free[rng.choice(len(free), 25, replace=False)]
    image[speckle[:, 0], speckle[:, 1]] = 0  # sensor noise: lone occupied cells
    # unknown (205) outside the walls: cells farther than 0.3 m from the free space
    from scipy import ndimage

    near = ndimage.binary_dilation(image == 254, iterations=round(0.3 / RESOLUTION))
    image[~near] = 205
    OUT.parent.mkdir(parents=True, exist_ok=True)
    print(write_map(OUT, image, RESOLUTION, origin))


if __name__ == "__main__":
    main()
