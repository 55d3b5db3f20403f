"""What the command line reads: POLYGON.json files and standard input.

Shared by ``proute plan``, ``proute simulate`` and ``proute batch`` (service/cli.py,
service/cli_simulate.py, service/batch.py); a module of its own so that the sub-command
modules do not import the CLI that imports them (tests/test_import_graph.py: no cycle).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

__all__ = ["InputError", "load_polygon", "read_input"]


class InputError(Exception):
    """The command line's input file is unusable (exit status 2)."""


def load_polygon(data: Any) -> Any:
    """The polygon of a POLYGON.json document, in a form POST /plan accepts.

    Accepts a list of ``[x, y]`` points, a GeoJSON Polygon, a GeoJSON Feature whose
    geometry is a Polygon, a FeatureCollection of one such Feature, or the shared polygons
    format ``{"vertices": [...], "holes": [...]}`` (holes become GeoJSON holes, planned as
    polygons with holes, issue 19).

    Raises
    ------
    InputError
        For anything else.
    """
    if isinstance(data, list):
        return data
    if not isinstance(data, dict):
        raise InputError("POLYGON.json must hold a list of points or a JSON object")
    if data.get("type") == "Feature":
        geometry = data.get("geometry")
        if not isinstance(geometry, dict) or geometry.get("type") != "Polygon":
            raise InputError("the GeoJSON Feature's geometry must be a Polygon")
        return geometry
    if data.get("type") == "FeatureCollection":
        return data  # POST /plan's schema takes a collection of exactly one Feature
    if data.get("type") == "Polygon":
        return {"type": "Polygon", "coordinates": data.get("coordinates")}
    if "vertices" in data:
        holes = data.get("holes") or []
        if holes:
            return {"type": "Polygon", "coordinates": [data["vertices"], *holes]}
        return data["vertices"]
    raise InputError(
        "POLYGON.json must be a list of points, a GeoJSON Polygon or Feature, "
        'or an object with "vertices"'
    )


def read_input(path: str) -> str:
    """The text of ``path``, or of standard input for ``-`` (both sub-commands take it)."""
    if path == "-":
        return sys.stdin.read()
    return Path(path).read_text()
