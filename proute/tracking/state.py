"""The tracking state and the checks of a step's inputs (SPEC.md section 10, API.md /track).

The state is a small JSON value (guard edge and parameter, the previous intruder position,
the active pair, the plan's fingerprint, the step count), so the HTTP service can stay
stateless: :func:`_make_state` writes it, :func:`_parse_state` validates any state it
receives (structure, version, fingerprint, ranges). :class:`StepResult` is what a start
(Algorithm 3) or a step (Algorithm 4) returns; the other functions check a step's inputs
(the intruder's point and motion, the guard's speed).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from proute.errors import InvalidOption, InvalidState, OutsidePolygon
from proute.tracking.context import TrackingContext

__all__ = ["STATE_VERSION", "StepResult"]

FloatArray = NDArray[np.float64]


#: Version of the state layout; a state with another version is refused.
STATE_VERSION = 1


#: Relative slack on the intruder's speed when checking a received state (float noise).
_JUMP_SLACK = 1e-6


_STATE_KEYS = frozenset({"version", "fingerprint", "edge", "t", "intruder", "active", "step"})


@dataclass(frozen=True)
class StepResult:
    """One tracking step (SPEC.md section 10; API.md POST /track).

    Attributes
    ----------
    guard
        x_g after the step.
    visible
        Whether x_g sees the intruder (the LOS predicate of SPEC.md section 0).
    target
        The target x_g(t+) of Algorithm 4 (for a start: x_g(0)).
    reached
        Whether the guard is at the target after the move.
    active_pair
        (i, j) of the pair whose path the guard follows, or None.
    state
        The next state (JSON-serialisable).
    moved
        Tree distance travelled this step.
    start_rule
        For a start (Algorithm 3): which rule placed the guard, one of
        :data:`~proute.tracking.START_RULES` (:mod:`proute.tracking.start`); None for a step.
    recovering
        The guard's position did not see the intruder, so it moved toward the nearest
        route point that does (rule ``"margin"``, decision 2) instead of by the margin.
    """

    guard: tuple[float, float]
    visible: bool
    target: tuple[float, float]
    reached: bool
    active_pair: tuple[int, int] | None
    state: dict[str, Any]
    moved: float = 0.0
    start_rule: str | None = None
    recovering: bool = False

    def to_dict(self) -> dict[str, Any]:
        """The POST /track response body (API.md); a start adds ``start_rule``."""
        out = {
            "guard": list(self.guard),
            "visible": self.visible,
            "target": list(self.target),
            "reached": self.reached,
            "active_pair": None if self.active_pair is None else list(self.active_pair),
            "state": self.state,
            "recovering": self.recovering,
        }
        if self.start_rule is not None:
            out["start_rule"] = self.start_rule
        return out


def _make_state(
    ctx: TrackingContext,
    edge: int | None,
    t: float,
    intruder: FloatArray,
    active: tuple[int, int] | None,
    step: int,
) -> dict[str, Any]:
    return {
        "version": STATE_VERSION,
        "fingerprint": ctx.fingerprint,
        "edge": edge,
        "t": float(t),
        "intruder": [float(intruder[0]), float(intruder[1])],
        "active": None if active is None else [int(active[0]), int(active[1])],
        "step": int(step),
    }


def _parse_state(
    ctx: TrackingContext, state: Any
) -> tuple[int | None, float, FloatArray, tuple[int, int] | None, int]:
    """Validate a received state (structure and consistency with the context)."""
    if not isinstance(state, Mapping):
        raise InvalidState(f"state must be an object, got {type(state).__name__}")
    keys = set(state)
    if keys != _STATE_KEYS:
        missing, extra = sorted(_STATE_KEYS - keys), sorted(keys - _STATE_KEYS)
        raise InvalidState(
            f"state has missing keys {missing} or unknown keys {extra}",
            missing=missing,
            unknown=extra,
        )
    if state["version"] != STATE_VERSION or isinstance(state["version"], bool):
        raise InvalidState(f"state version {state['version']!r} is not {STATE_VERSION}")
    if state["fingerprint"] != ctx.fingerprint:
        raise InvalidState(
            "state belongs to another plan (fingerprint mismatch)",
            code="stale_state",
        )
    n_edges = len(ctx.route.edges)
    edge = state["edge"]
    if n_edges == 0:
        if edge is not None:
            raise InvalidState(f"the route has no edges, state names edge {edge!r}")
    elif not _is_int(edge) or not 0 <= edge < n_edges:
        raise InvalidState(f"state edge {edge!r} is not in [0, {n_edges})")
    t = state["t"]
    if not _is_number(t) or not 0.0 <= float(t) <= 1.0:
        raise InvalidState(f"state parameter t = {t!r} is not a number in [0, 1]")
    point = state["intruder"]
    if (
        not isinstance(point, list | tuple)
        or len(point) != 2
        or not all(_is_number(c) and math.isfinite(float(c)) for c in point)
    ):
        raise InvalidState(f"state intruder {point!r} is not a pair of finite numbers")
    x_prev = np.array([float(point[0]), float(point[1])])
    if not ctx.contains(x_prev):
        raise InvalidState(f"state intruder {x_prev.tolist()} is not in the polygon")
    active = state["active"]
    if active is not None:
        if (
            not isinstance(active, list | tuple)
            or len(active) != 2
            or not all(_is_int(v) for v in active)
            or not 0 <= active[0] < len(ctx.pairs)
            or active[1] not in (0, 1)
        ):
            raise InvalidState(f"state active {active!r} is not [pair index, end 0 or 1]")
        active = (int(active[0]), int(active[1]))
    step = state["step"]
    if not _is_int(step) or step < 0:
        raise InvalidState(f"state step {step!r} is not a non-negative integer")
    return (None if edge is None else int(edge)), float(t), x_prev, active, int(step)


def _check_jump(ctx: TrackingContext, x_prev: FloatArray, x_new: FloatArray, dt: float) -> None:
    """The intruder cannot have moved farther than v_I dt (geodesically) since the state."""
    limit = ctx.intruder_speed * dt * (1.0 + _JUMP_SLACK) + 10.0 * ctx.env.eps
    straight = float(np.hypot(*(x_new - x_prev)))
    if straight <= limit and ctx.sees(x_prev, x_new):
        return
    travelled = straight if straight > limit else ctx.env.geodesic.point_distance(x_prev, x_new)
    if travelled > limit:
        raise InvalidState(
            f"the intruder moved {travelled:.6g} (geodesic) from {x_prev.tolist()} to "
            f"{x_new.tolist()} in dt = {dt:g}, more than v_I dt = {ctx.intruder_speed * dt:.6g}",
            code="impossible_motion",
            distance=travelled,
            limit=ctx.intruder_speed * dt,
        )


def _intruder_point(ctx: TrackingContext, intruder: Any) -> FloatArray:
    try:
        x = np.asarray(intruder, dtype=float).reshape(2)
    except (TypeError, ValueError) as exc:
        raise InvalidOption(f"intruder must be [x, y], got {intruder!r}") from exc
    if not np.all(np.isfinite(x)):
        raise InvalidOption(f"intruder must be finite, got {x.tolist()}")
    if not ctx.contains(x):
        raise OutsidePolygon(
            f"intruder ({x[0]:.9g}, {x[1]:.9g}) is not in the polygon", point=x.tolist()
        )
    return x


def _check_speed(guard_speed: float | None) -> None:
    if guard_speed is None:
        return
    if not _is_number(guard_speed) or math.isnan(guard_speed) or guard_speed < 0:
        raise InvalidOption(
            f"guard_speed must be a number >= 0 (or null for v'), got {guard_speed!r}",
            field="guard_speed",
        )


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _pair_of(point: FloatArray) -> tuple[float, float]:
    return (float(point[0]), float(point[1]))
