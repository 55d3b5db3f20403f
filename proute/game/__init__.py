"""The discretised pursuit game: tight guard speeds of a route and its policy (issue 8).

- :mod:`proute.game.grid`: the discretisation (cells, guard samples, visibility, moves).
- :mod:`proute.game.solve`: safe sets, :func:`game_speed` (estimate and certified bound),
  :func:`game_convergence`, :func:`attach_game`.
- :mod:`proute.game.policy`: :class:`GamePolicy`, the fixed point's guard strategy.
"""

from proute.game.grid import GameGrid, build_grid
from proute.game.policy import GameMove, GamePolicy
from proute.game.solve import (
    GameResult,
    SafeSet,
    attach_game,
    game_convergence,
    game_speed,
    safe_set,
)

__all__ = [
    "GameGrid",
    "GameMove",
    "GamePolicy",
    "GameResult",
    "SafeSet",
    "attach_game",
    "build_grid",
    "game_convergence",
    "game_speed",
    "safe_set",
]
