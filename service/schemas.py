"""Request and response models of the HTTP API (../shared/API.md), with limits on every field.

Numbers are strict (a JSON string such as ``"1.0"`` or a boolean is refused) and finite
(``NaN`` and ``Infinity``, which Python's JSON parser accepts, are refused). Limits that
an operator sets (``PROUTE_MAX_VERTICES``, time ceilings) are checked in the routes; the
static limits here are hard ceilings that keep validation itself cheap.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field

__all__ = [
    "ErrorDetail",
    "ErrorResponse",
    "GameOptions",
    "GeoJSONPolygon",
    "PlanPublic",
    "PlanRequest",
    "RRTRequestOptions",
    "RefineOptions",
    "TrackRequest",
    "TrackResponse",
]

#: Hard ceiling on the vertices one request may carry (the configured limit is lower).
HARD_MAX_VERTICES = 1_000_000
#: Coordinates beyond this are refused by validation (the library refuses beyond 1e9 too).
MAX_COORDINATE = 1e12

Coordinate = Annotated[
    float, Field(strict=True, allow_inf_nan=False, ge=-MAX_COORDINATE, le=MAX_COORDINATE)
]
Point = Annotated[list[Coordinate], Field(min_length=2, max_length=2)]
Ring = Annotated[list[Point], Field(max_length=HARD_MAX_VERTICES)]
PlanId = Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_-]+$")]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class GeoJSONPolygon(_Strict):
    """A GeoJSON Polygon: the outer ring, then holes (holes are refused with a 422)."""

    type: Literal["Polygon"]
    coordinates: Annotated[list[Ring], Field(min_length=1, max_length=10_000)]
    bbox: Annotated[list[Coordinate], Field(max_length=6)] | None = None


class RRTRequestOptions(_Strict):
    """Algorithm 1's options (``null`` means "chosen by the planner")."""

    step: Annotated[float | None, Field(strict=True, allow_inf_nan=False, gt=0, le=1e12)] = None
    goal_bias: Annotated[float | None, Field(strict=True, allow_inf_nan=False, ge=0, lt=1)] = None
    max_iterations: Annotated[int, Field(strict=True, ge=1, le=10_000_000)] = 200_000
    time_limit_s: Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0, le=3600)] = 20.0


class RefineOptions(_Strict):
    """The CasADi refiner's options (package ``optim``)."""

    enabled: Annotated[bool, Field(strict=True)] = True
    slide_representatives: Annotated[bool, Field(strict=True)] = True
    max_iterations: Annotated[int, Field(strict=True, ge=1, le=10_000)] = 30
    time_limit_s: Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0, le=3600)] = 60.0


class GameOptions(_Strict):
    """The discretised pursuit game (``speeds.game`` of the plan document)."""

    enabled: Annotated[bool, Field(strict=True)] = False
    resolution: Annotated[float | None, Field(strict=True, allow_inf_nan=False, gt=0, le=1e12)] = (
        None
    )


class PlanRequest(_Strict):
    """Body of POST /plan. Only ``polygon`` is required."""

    polygon: Ring | GeoJSONPolygon = Field(
        description="outer ring as [x, y] pairs (CW or CCW, closing vertex optional), "
        "or a GeoJSON Polygon",
        examples=[[[0, 0], [10, 0], [10, 10], [0, 10]]],
    )
    intruder_speed: Annotated[
        float, Field(strict=True, allow_inf_nan=False, gt=0, le=1e9, description="v_I")
    ] = 1.0
    intruder_start: Point | None = None
    seed: Annotated[int | None, Field(strict=True, ge=0, le=2**63 - 1)] = None
    robot_radius: Annotated[
        float,
        Field(
            strict=True,
            allow_inf_nan=False,
            ge=0,
            le=1e12,
            description="the guard's radius (input units): the route keeps this clearance "
            "from every wall; 0 is a point guard (issue 18)",
        ),
    ] = 0.0
    rrt: RRTRequestOptions = Field(default_factory=RRTRequestOptions)
    refine: RefineOptions = Field(default_factory=RefineOptions)
    game: GameOptions = Field(default_factory=GameOptions)

    def ring(self) -> list[list[float]]:
        """The outer ring as given (holes are refused later, by the library)."""
        if isinstance(self.polygon, GeoJSONPolygon):
            return self.polygon.coordinates[0]
        return self.polygon

    def n_vertices(self) -> int:
        """Vertices of the outer ring plus every hole (what the limit counts)."""
        if isinstance(self.polygon, GeoJSONPolygon):
            return sum(len(r) for r in self.polygon.coordinates)
        return len(self.polygon)

    def time_budget_s(self) -> float:
        """The plan's own time limits added up."""
        return self.rrt.time_limit_s + (self.refine.time_limit_s if self.refine.enabled else 0.0)


class _Open(BaseModel):
    model_config = ConfigDict(extra="allow")


class EssentialCut(_Open):
    id: int
    reflex_vertex: int
    kind: str
    segment: list[list[float]]
    vertex: int | None


class Representative(_Open):
    reflex_vertex: int
    cut: int | None
    vertex: int


class RoutePublic(_Open):
    vertices: list[list[float]]
    edges: list[list[int]]
    representatives: list[Representative]


class PairSpeed(_Open):
    i: int
    j: int
    length: float | None
    distance: float | None
    speed: float | None


class SpeedsPublic(_Open):
    bounded: bool
    v_prime: float | None
    rho: float | None
    worst_pair: list[int] | None
    pairs: list[PairSpeed]
    game: dict[str, Any] | None = None


class StagePublic(_Open):
    name: str
    vertices: int
    length: float
    v_prime: float | None
    seconds: float


class PlanPublic(_Open):
    """The plan document (API.md); GET /plans/{plan_id} returns the same bytes."""

    plan_id: str
    polygon: list[list[float]]
    reflex_vertices: list[int]
    essential_cuts: list[EssentialCut]
    route: RoutePublic
    speeds: SpeedsPublic
    guard_start: list[float] | None = None
    guard_start_reason: str | None = None
    stages: list[StagePublic]
    seed: int | None
    version: str


class TrackRequest(_Strict):
    """Body of POST /track: one step of Algorithm 4 (``state: null`` starts, Algorithm 3)."""

    plan_id: PlanId
    intruder: Point
    dt: Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0, le=3600)] = 0.05
    state: dict[str, Any] | None = Field(
        default=None, description="the `state` of the previous response, unchanged"
    )
    guard_speed: Annotated[float | None, Field(strict=True, allow_inf_nan=False, ge=0, le=1e9)] = (
        None
    )
    strategy: Literal["paper", "game"] = "paper"


class TrackResponse(_Open):
    """One tracking step's answer."""

    guard: list[float]
    visible: bool
    target: list[float] | None
    reached: bool
    active_pair: list[int] | None
    state: dict[str, Any]


class ErrorDetail(_Open):
    code: str
    message: str


class ErrorResponse(BaseModel):
    """Every 4xx/5xx body."""

    detail: ErrorDetail
