"""Imported office floors with a robot footprint (issue 18): plan time and v'.

For shared office floors (``../shared/polygons/buildings/office-*``, skipped when absent):
the floor given as a polygon (r = 0) against the same floor rasterised at 5 cm, imported
with ``proute import``'s defaults and planned with robot radius r = 0, 0.2 and 0.35 m.
Columns: floor, input, r, vertices of the input, essential cuts reached / all, unguarded
entries, plan seconds, v' (simplified stage, or refined with ``--refine``).

Run: ``.venv/bin/python bench/footprint.py [--floors office-17-0 ...] [--refine]``.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import shapely

from proute.errors import ProuteError
from proute.maps import import_map, rasterize_polygon, write_map
from service.planning import plan_document

SHARED = Path(__file__).resolve().parents[1] / ".." / "shared" / "polygons" / "buildings"
RADII = (0.0, 0.2, 0.35)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--floors", nargs="+", default=["office-17-0", "office-17-3"])
    parser.add_argument("--refine", action="store_true", help="also run the CasADi refiner")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    print(f"load average at start: {' '.join(Path('/proc/loadavg').read_text().split()[:3])}")
    header = (
        f"{'floor':<12} {'input':<9} {'r':>5} {'n':>5} {'cuts':>7} {'ungd':>5} {'s':>7} "
        f"{'v_prime':>9}"
    )
    print(header)
    print("-" * len(header))
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.floors:
            path = SHARED / f"{name}.json"
            if not path.is_file():
                print(f"{name:<12} skipped: {path} is absent")
                continue
            vertices = json.loads(path.read_text())["vertices"]
            image, origin = rasterize_polygon(shapely.Polygon(vertices), 0.05)
            imported = import_map(write_map(Path(tmp) / name, image, 0.05, origin))
            ring = imported.to_geojson()["coordinates"][0]
            runs = [("polygon", vertices, 0.0)] + [("imported", ring, r) for r in RADII]
            for label, polygon, r in runs:
                body = {
                    "polygon": polygon,
                    "seed": args.seed,
                    "robot_radius": r,
                    "refine": {"enabled": args.refine},
                }
                t0 = time.perf_counter()
                try:
                    doc = plan_document(body)
                except ProuteError as exc:
                    print(f"{name:<12} {label:<9} {r:>5.2f} {len(polygon):>5} {exc.code}")
                    continue
                seconds = time.perf_counter() - t0
                cuts = doc["essential_cuts"]
                reached = sum(c["vertex"] is not None for c in cuts)
                unguarded = len(doc.get("summary", {}).get("unguarded", []))
                v = doc["speeds"]["v_prime"]
                v_text = "unbounded" if v is None else f"{v:.3f}"
                print(
                    f"{name:<12} {label:<9} {r:>5.2f} {len(doc['polygon']):>5} "
                    f"{reached:>3}/{len(cuts):<3} {unguarded:>5} {seconds:>7.1f} {v_text:>9}",
                    flush=True,
                )
    print(f"load average at end: {' '.join(Path('/proc/loadavg').read_text().split()[:3])}")


if __name__ == "__main__":
    main()
