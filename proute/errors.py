"""Errors raised by proute.

Every error a caller can provoke is a :class:`ProuteError`; anything else is a bug.
Each error carries a machine-readable ``code`` (the HTTP service puts it in the
response body) and a ``details`` dict with the offending values.

::

    ProuteError
    ├── InvalidPolygon      bad environment (too few vertices, crossing edges, ...)
    ├── InvalidOption       an option or argument out of range
    ├── OutsidePolygon      a query point (intruder, guard) is not in P
    ├── InvalidState        a tracking state that is malformed, forged or stale
    ├── NoFeasibleStart     Algorithm 3 finds no guard start for the intruder's start
    └── PlannerExhausted    the RRT ran out of iterations or time (SPEC.md section 8)
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "InvalidOption",
    "InvalidPolygon",
    "InvalidState",
    "NoFeasibleStart",
    "OutsidePolygon",
    "PlannerExhausted",
    "ProuteError",
]


class ProuteError(Exception):
    """Base class of every error a caller can provoke.

    Parameters
    ----------
    message
        Human-readable text naming the defect (indices, coordinates, values).
    code
        Machine-readable code, e.g. ``"self_intersection"``.
    **details
        JSON-serialisable values that locate the defect.
    """

    default_code = "proute_error"

    def __init__(self, message: str, *, code: str | None = None, **details: Any) -> None:
        super().__init__(message)
        self.message = message
        self.code = code or self.default_code
        self.details = details

    def to_dict(self) -> dict[str, Any]:
        """The error as ``{"code", "message", **details}`` (the service's ``detail``)."""
        return {"code": self.code, "message": self.message, **self.details}


class InvalidPolygon(ProuteError):
    """The polygon is not a valid simple polygon (SPEC.md section 0)."""

    default_code = "invalid_polygon"


class InvalidOption(ProuteError):
    """An option or argument is out of its documented range."""

    default_code = "invalid_option"


class OutsidePolygon(ProuteError):
    """A point that must lie in P does not."""

    default_code = "outside_polygon"


class InvalidState(ProuteError):
    """A tracking state is malformed, forged, or belongs to another plan."""

    default_code = "invalid_state"


class NoFeasibleStart(ProuteError):
    """Algorithm 3 finds no route point that sees x_I(0) and meets every reachability
    constraint (SPEC.md section 10); the message names the failing constraint."""

    default_code = "no_feasible_start"


class PlannerExhausted(ProuteError):
    """Algorithm 1 ran out of iterations or time before touching every essential cut."""

    default_code = "planner_exhausted"
