"""Tests of :mod:`proute.game`, one file per module; ``_route`` is their shared helper."""

from __future__ import annotations

import numpy as np

from proute.route import Route


def _route(vertices: list[list[float]], edges: list[list[int]] | None = None) -> Route:
    return Route(np.array(vertices, dtype=float), np.array(edges or [], dtype=np.int64))
