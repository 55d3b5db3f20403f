"""proute: p-routes for visibility-based tracking in a simple polygon.

The pure library: geometry (:mod:`proute.geometry`), planning (Algorithms 1, 2, 5 and
the speed bound v'), tracking (Algorithms 3, 4). No web framework and no CasADi here:
the refiner lives in package ``optim`` and the HTTP service in ``service``.
"""

from proute.errors import (
    InvalidOption,
    InvalidPolygon,
    InvalidState,
    NoFeasibleStart,
    OutsidePolygon,
    PlannerExhausted,
    ProuteError,
)
from proute.geometry import Cut, Environment, Pocket

__version__ = "0.1.0"

__all__ = [
    "Cut",
    "Environment",
    "InvalidOption",
    "InvalidPolygon",
    "InvalidState",
    "NoFeasibleStart",
    "OutsidePolygon",
    "Plan",
    "PlannerExhausted",
    "Pocket",
    "ProuteError",
    "__version__",
    "plan",
    "simulate",
]


def __getattr__(name: str) -> object:
    """Lazy access to the planner and simulator (they import the whole geometry stack)."""
    if name in ("plan", "Plan"):
        from proute import pipeline

        return getattr(pipeline, name)
    if name == "simulate":
        from proute.simulate import simulate

        return simulate
    raise AttributeError(f"module 'proute' has no attribute {name!r}")
