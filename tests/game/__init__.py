"""Tests of :mod:`proute.game`, one file per module; ``_route`` is their shared helper."""

from __future__ import annotations

from typing import Any

import numpy as np

from proute.game.grid import UNIFORM_GRID
from proute.route import Route

#: The uniform grid of issue 8: the tests of its hand-derived value and of the order of
#: its three speeds pin it, as the default grid is graded since issue 19.
UNIFORM: dict[str, Any] = UNIFORM_GRID


def _route(vertices: list[list[float]], edges: list[list[int]] | None = None) -> Route:
    return Route(np.array(vertices, dtype=float), np.array(edges or [], dtype=np.int64))
