"""Tests of :mod:`proute.game`, one file per module; ``_route`` is their shared helper."""

from __future__ import annotations

from typing import Any

import numpy as np

from proute.route import Route

#: The uniform grid of issue 8 (one step level, no grading, no refinement): the tests of
#: its hand-derived value and of the order of its three speeds pin it, as the default
#: grid is graded since issue 19 (proute/game/grid.py, Defaults).
UNIFORM: dict[str, Any] = {"reach_levels": (1.0,), "grade_reflex": 0, "refine": 0}


def _route(vertices: list[list[float]], edges: list[list[int]] | None = None) -> Route:
    return Route(np.array(vertices, dtype=float), np.array(edges or [], dtype=np.int64))
