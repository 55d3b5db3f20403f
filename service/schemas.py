"""Request and response models of the HTTP API (docs/api.md), with limits on every field.

Numbers are strict (a JSON string such as ``"1.0"`` or a boolean is refused) and finite
(``NaN`` and ``Infinity``, which Python's JSON parser accepts, are refused). Every numeric
option has a bound that the OpenAPI schema states (``minimum``/``maximum``); one bound
depends on two fields and is checked by :meth:`PlanRequest._game_grid_bound`: the pursuit
game's grid of at most :data:`MAX_GAME_CELLS` squares. Limits that an operator sets
(``PROUTE_MAX_VERTICES``, time ceilings) are checked in the routes; the static limits here
are hard ceilings that keep validation itself cheap.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    ValidationError,
    field_validator,
    model_validator,
)
from pydantic_core import InitErrorDetails, PydanticCustomError

__all__ = [
    "MAX_GAME_CELLS",
    "ErrorDetail",
    "ErrorResponse",
    "GameOptions",
    "GeoJSONFeature",
    "GeoJSONFeatureCollection",
    "GeoJSONPolygon",
    "PlanPublic",
    "PlanRequest",
    "PlanSummary",
    "RRTRequestOptions",
    "RefineOptions",
    "TrackRequest",
    "TrackResponse",
]

#: Hard ceiling on the vertices one request may carry (the configured limit is lower).
HARD_MAX_VERTICES = 1_000_000
#: Coordinates beyond this are refused by validation (the library refuses beyond 1e9 too).
MAX_COORDINATE = 1e12
#: Largest pursuit-game grid: squares of side ``game.resolution`` covering P's bounding
#: box. Measured on the L-shape (bench load ~5 on 2 cores): 1 600 squares 1.1 s, 6 400
#: 5.4 s, 25 600 33 s, growing ~6x per halving of the side; 40 000 (200 x 200) keeps a
#: game inside the default 300 s plan ceiling. ``resolution = 1e-4`` on a 10 m room asks
#: for 1e10 squares: refused with a 422 naming ``game.resolution`` instead of a 500.
MAX_GAME_CELLS = 40_000

Coordinate = Annotated[
    float,
    Field(
        strict=True,
        allow_inf_nan=False,
        ge=-MAX_COORDINATE,
        le=MAX_COORDINATE,
        description="a coordinate in the input's length unit (metres, feet, pixels...)",
    ),
]
Point = Annotated[list[Coordinate], Field(min_length=2, max_length=2, description="a point [x, y]")]
Ring = Annotated[
    list[Point],
    Field(
        max_length=HARD_MAX_VERTICES,
        description="a polygon's boundary as [x, y] points, CW or CCW, closing vertex optional",
    ),
]
PlanId = Annotated[
    str,
    Field(
        min_length=1,
        max_length=64,
        pattern=r"^[A-Za-z0-9_-]+$",
        description="the id POST /plan returned (`plan_id`)",
    ),
]
Speed = Annotated[
    float | None,
    Field(description="a speed in input length units per second; null when unbounded"),
]


#: Default of PlanRequest.time_limit_s and ``proute plan --time-limit`` (issue 15).
DEFAULT_PLAN_TIME_LIMIT_S = 60.0


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class GeoJSONPolygon(_Strict):
    """A GeoJSON Polygon (RFC 7946 3.1.6): the outer ring, then holes (refused, 422)."""

    type: Literal["Polygon"] = Field(description='always "Polygon"')
    coordinates: Annotated[list[Ring], Field(min_length=1, max_length=10_000)] = Field(
        description="the outer ring first, then holes (holes are refused: not supported yet)"
    )
    bbox: Annotated[list[Coordinate], Field(max_length=6)] | None = Field(
        default=None, description="GeoJSON bounding box (ignored)"
    )


class GeoJSONFeature(_Strict):
    """A GeoJSON Feature whose geometry is a Polygon (what GIS tools and the viewer save)."""

    type: Literal["Feature"] = Field(description='always "Feature"')
    geometry: GeoJSONPolygon = Field(description="the floor plan (a Polygon)")
    properties: dict[str, Any] | None = Field(
        default=None, description="free-form properties (ignored)"
    )
    id: str | int | None = Field(default=None, description="GeoJSON feature id (ignored)")
    bbox: Annotated[list[Coordinate], Field(max_length=6)] | None = Field(
        default=None, description="GeoJSON bounding box (ignored)"
    )


class GeoJSONFeatureCollection(_Strict):
    """A GeoJSON FeatureCollection holding exactly one Polygon Feature."""

    type: Literal["FeatureCollection"] = Field(description='always "FeatureCollection"')
    features: Annotated[list[GeoJSONFeature], Field(min_length=1, max_length=1)] = Field(
        description="exactly one Feature: one request plans one polygon"
    )
    bbox: Annotated[list[Coordinate], Field(max_length=6)] | None = Field(
        default=None, description="GeoJSON bounding box (ignored)"
    )


def _polygon_kind(value: Any) -> str | None:
    """The union branch of ``PlanRequest.polygon``: a bare ring or a GeoJSON type."""
    if isinstance(value, list):
        return "Ring"
    if isinstance(value, dict):
        kind = value.get("type")
        return kind if kind in ("Polygon", "Feature", "FeatureCollection") else None
    if isinstance(value, BaseModel):
        return str(getattr(value, "type", "Ring"))
    return None


PolygonInput = Annotated[
    Annotated[Ring, Tag("Ring")]
    | Annotated[GeoJSONPolygon, Tag("Polygon")]
    | Annotated[GeoJSONFeature, Tag("Feature")]
    | Annotated[GeoJSONFeatureCollection, Tag("FeatureCollection")],
    Discriminator(
        _polygon_kind,
        custom_error_type="polygon_kind",
        custom_error_message="polygon must be a list of [x, y] points or a GeoJSON Polygon, "
        "Feature (with a Polygon geometry) or FeatureCollection of one such Feature",
    ),
]


class RRTRequestOptions(_Strict):
    """Algorithm 1's options (SPEC.md section 8); ``null`` means "chosen by the planner"."""

    step: Annotated[float | None, Field(strict=True, allow_inf_nan=False, gt=0, le=1e12)] = Field(
        default=None,
        description="Steer's step c_r in input length units; null: adaptive, from P's size",
    )
    goal_bias: Annotated[float | None, Field(strict=True, allow_inf_nan=False, ge=0, lt=1)] = Field(
        default=None,
        description="probability of sampling a point of an unvisited essential cut "
        "instead of the bounding box (0 is the paper's baseline); null: the default",
    )
    max_iterations: Annotated[int, Field(strict=True, ge=1, le=10_000_000)] = Field(
        default=200_000, description="samples Algorithm 1 may draw before giving up (422)"
    )
    time_limit_s: Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0, le=3600)] = Field(
        default=20.0, description="seconds Algorithm 1 may run before giving up (422)"
    )


class RefineOptions(_Strict):
    """The CasADi refiner's options (package ``optim``, SPEC.md section 9)."""

    enabled: Annotated[bool, Field(strict=True)] = Field(
        default=True, description="run the refinement (stage `refined`) when CasADi is present"
    )
    slide_representatives: Annotated[bool, Field(strict=True)] = Field(
        default=True,
        description="also move coverage points along their cuts and representatives in R(v)",
    )
    max_iterations: Annotated[int, Field(strict=True, ge=1, le=10_000)] = Field(
        default=30, description="outer trust-region iterations"
    )
    time_limit_s: Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0, le=3600)] = Field(
        default=60.0, description="seconds the refiner may run (it then keeps its best)"
    )


class GameOptions(_Strict):
    """The discretised pursuit game (``speeds.game`` of the plan document).

    Every field but ``enabled`` is a keyword of :func:`proute.game.attach_game` under the
    same name (``attach_game(result, **game.model_dump(exclude={"enabled"}))``); null
    means the library's default, the graded grid of issue 19 (``proute/game/grid.py``,
    Defaults), and ``speeds.game.grid`` reports the grid used.
    """

    enabled: Annotated[bool, Field(strict=True)] = Field(
        default=False, description="also solve the pursuit game on the final route"
    )
    resolution: Annotated[float | None, Field(strict=True, allow_inf_nan=False, gt=0, le=1e12)] = (
        Field(
            default=None,
            description="side h of the game's grid squares in input length units; null: "
            f"diam(P)/40. The grid over P's bounding box may have at most {MAX_GAME_CELLS} "
            "squares, and h is at most its larger side (422 naming game.resolution beyond)",
        )
    )
    # Bounded by 3: with the grid's max_split of 3 (cells down to h / 8) neither a fourth
    # grading level nor a fourth refinement round can split a cell any further.
    grade_reflex: Annotated[int | None, Field(strict=True, ge=0, le=3)] = Field(
        default=None,
        description="times the squares within one side of a reflex vertex are split into "
        "quarters; null: 2. 0 with refine 0 keeps every square at side h (then most "
        "polygons get no finite certified speed)",
    )
    refine: Annotated[int | None, Field(strict=True, ge=0, le=3)] = Field(
        default=None,
        description="rounds of adaptive refinement where no guard sample sees a cell's "
        "two-step neighbourhood whole; null: 2",
    )


def _refuse_resolution(kind: str, template: str, value: float, **context: Any) -> None:
    """Raise the 422 of a game grid bound, located at ``game.resolution``.

    A ValidationError (not a ValueError) so that the error's location, hence the 422's
    ``field``, is ``game.resolution`` rather than the whole body.
    """
    error = PydanticCustomError(kind, template, {"resolution": f"{value:g}", **context})
    raise ValidationError.from_exception_data(
        "PlanRequest", [InitErrorDetails(type=error, loc=("game", "resolution"), input=value)]
    )


#: What ``include`` may ask for beyond the default document.
IncludeItem = Literal["trees"]


class PlanRequest(_Strict):
    """Body of POST /plan. Only ``polygon`` is required."""

    polygon: PolygonInput = Field(
        description="the environment P: outer ring as [x, y] pairs (CW or CCW, closing vertex "
        "optional), or a GeoJSON Polygon, Feature or FeatureCollection of one Feature",
        examples=[[[0, 0], [10, 0], [10, 10], [0, 10]]],
    )
    intruder_speed: Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0, le=1e9)] = Field(
        default=1.0,
        description="v_I, the intruder's top speed in input length units per second; "
        "every speed of the document scales with it",
    )
    intruder_start: Point | None = Field(
        default=None,
        description="x_I(0): when given, the document's `guard_start` is Algorithm 3's start",
    )
    # 2**53 - 1: the largest integer every JSON parser holds exactly (JavaScript's
    # Number.MAX_SAFE_INTEGER); integer bounds reach the schema as JSON numbers, and
    # 2**63 - 1 came out as 9.223372036854776e18, a bound the validator itself refused
    seed: Annotated[int | None, Field(strict=True, ge=0, le=2**53 - 1)] = Field(
        default=None,
        description="random seed; null: drawn and recorded in the document (same seed, same plan)",
    )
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
    rrt: RRTRequestOptions = Field(
        default_factory=RRTRequestOptions, description="Algorithm 1 (the RRT)"
    )
    refine: RefineOptions = Field(
        default_factory=RefineOptions, description="the CasADi refinement of v'"
    )
    game: GameOptions = Field(default_factory=GameOptions, description="the pursuit game")
    time_limit_s: Annotated[
        float,
        Field(
            strict=True,
            allow_inf_nan=False,
            gt=0,
            le=3600,
            description="one budget for the whole plan, split between the stages by the "
            "planner (rrt.time_limit_s and refine.time_limit_s, when given, override "
            "their stage's share, capped by what is left)",
        ),
    ] = DEFAULT_PLAN_TIME_LIMIT_S
    include: Annotated[list[IncludeItem], Field(max_length=1)] = Field(
        default_factory=list,
        description='extra parts of the document: "trees" adds every stage\'s full tree '
        "(`stages[].route`; the RRT's can be thousands of vertices). Default: only the "
        "final route",
    )

    @field_validator("include")
    @classmethod
    def _unique(cls, value: list[str]) -> list[str]:
        return sorted(set(value))

    @model_validator(mode="after")
    def _game_grid_bound(self) -> PlanRequest:
        """Refuse a game grid over :data:`MAX_GAME_CELLS` squares (it cannot finish)."""
        h = self.game.resolution
        if not self.game.enabled or h is None:
            return self
        ring = self.ring()
        if len(ring) < 3:
            return self  # the library refuses the polygon itself, with its own message
        xs = [p[0] for p in ring]
        ys = [p[1] for p in ring]
        width, height = max(xs) - min(xs), max(ys) - min(ys)
        # floats: a tiny resolution overflows to inf, which math.ceil would raise on
        cols = max(math.ceil(min(width / h, 1e300)), 1)
        rows = max(math.ceil(min(height / h, 1e300)), 1)
        if cols * rows > MAX_GAME_CELLS:
            smallest = math.sqrt(width * height / MAX_GAME_CELLS)
            _refuse_resolution(
                "game_grid_too_large",
                "{resolution} gives a grid of {cols} x {rows} squares over the polygon's "
                "bounding box; at most {limit} are allowed (game.resolution >= {smallest} "
                "for this polygon)",
                h,
                cols=f"{cols:.4g}",
                rows=f"{rows:.4g}",
                limit=MAX_GAME_CELLS,
                smallest=f"{smallest:.3g}",
            )
        if h > max(width, height):
            # one square already covers P; coarser grids are the same game, and far
            # coarser ones (1e12 on a 10 m room) broke proute.game's grid (IndexError)
            _refuse_resolution(
                "game_grid_too_coarse",
                "{resolution} is larger than the polygon's bounding box ({side}); "
                "game.resolution <= {side} for this polygon",
                h,
                side=f"{max(width, height):.6g}",
            )
        return self

    def geometry(self) -> list[list[float]] | dict[str, Any]:
        """The polygon as the library takes it: a ring, or a GeoJSON Polygon dict."""
        polygon = self.polygon
        if isinstance(polygon, GeoJSONFeatureCollection):
            polygon = polygon.features[0]
        if isinstance(polygon, GeoJSONFeature):
            polygon = polygon.geometry
        if isinstance(polygon, GeoJSONPolygon):
            return polygon.model_dump(exclude_none=True)
        return polygon

    def ring(self) -> list[list[float]]:
        """The outer ring as given (holes are refused later, by the library)."""
        geometry = self.geometry()
        return geometry["coordinates"][0] if isinstance(geometry, dict) else geometry

    def n_vertices(self) -> int:
        """Vertices of the outer ring plus every hole (what the limit counts)."""
        geometry = self.geometry()
        if isinstance(geometry, dict):
            return sum(len(r) for r in geometry["coordinates"])
        return len(geometry)

    def time_budget_s(self) -> float:
        """The whole plan's budget (issue 15).

        ``time_limit_s`` when given. A request written before it existed that sets a
        stage's limit but not ``time_limit_s`` keeps its former meaning: the stage
        limits added up (so its stages are not cut short by the new default).
        """
        if not self.legacy_budget():
            return self.time_limit_s
        return self.rrt.time_limit_s + (self.refine.time_limit_s if self.refine.enabled else 0.0)

    def legacy_budget(self) -> bool:
        """Whether the budget is the stage limits added up (see :meth:`time_budget_s`)."""
        if "time_limit_s" in self.model_fields_set:
            return False
        rrt_set = "time_limit_s" in self.rrt.model_fields_set
        refine_set = self.refine.enabled and "time_limit_s" in self.refine.model_fields_set
        return rrt_set or refine_set


class _Open(BaseModel):
    model_config = ConfigDict(extra="allow")


class EssentialCut(_Open):
    """An essential cut C+(v) or C-(v) (SPEC.md section 1)."""

    id: int = Field(description="index of this cut in `essential_cuts`")
    reflex_vertex: int = Field(description="index in `polygon` of the reflex vertex v")
    kind: str = Field(description='"forward" (C+, extends the edge into v) or "backward" (C-)')
    segment: list[list[float]] = Field(description="the chord [v, h] as two [x, y] points")
    vertex: int | None = Field(
        description="index in `route.vertices` of the coverage point on this cut"
    )


class Representative(_Open):
    """A representative point p(v) of one reflex vertex (SPEC.md section 6)."""

    reflex_vertex: int = Field(description="index in `polygon` of the reflex vertex v served")
    cut: int | None = Field(
        description="the essential cut (`essential_cuts[].id`) it lies on; null when none"
    )
    vertex: int = Field(description="its index in `route.vertices`")


class RoutePublic(_Open):
    """The route: a tree of straight edges inside P (SPEC.md section 6)."""

    vertices: list[list[float]] = Field(description="tree vertices [x, y], input units")
    edges: list[list[int]] = Field(
        description="tree edges as pairs of indices into `vertices`; a tree (connected, no "
        "cycles): the guard moves along edges, through vertices, never off the tree"
    )
    representatives: list[Representative] = Field(
        description="the representative points; `speeds.pairs[].i/j` index this list"
    )


class PairSpeed(_Open):
    """One row of the pair table (SPEC.md section 7)."""

    i: int = Field(description="index into `route.representatives` (i < j)")
    j: int = Field(description="index into `route.representatives`")
    length: float | None = Field(description="L_ij: tree path length from p_i to p_j")
    distance: float | None = Field(
        description="D_ij: geodesic distance between the regions R'_ij(p_i) and R'_ij(p_j); "
        "null when one is empty"
    )
    speed: Speed = Field(
        description="v'_ij = v_I L_ij / D_ij; 0 when the pair cannot "
        "break line of sight; null when unbounded (D_ij = 0 < L_ij)"
    )


class SpeedsPublic(_Open):
    """The paper's speed bound v' of the route (SPEC.md section 7)."""

    bounded: bool = Field(description="false when no finite guard speed is certified")
    v_prime: Speed = Field(
        description="v' = max over pairs of v'_ij: a guard this fast keeps the intruder in "
        "sight (paper, Section VI); 0: the route sees all of P from one point or no pair can "
        "break sight; null: unbounded"
    )
    rho: float | None = Field(description="v'/v_I (scale-free); null when unbounded")
    worst_pair: list[int] | None = Field(
        description="[i, j] of the pair attaining v', indices into `route.representatives`"
    )
    pairs: list[PairSpeed] = Field(
        description="every pair of representatives of different reflex vertices"
    )
    game: dict[str, Any] | None = Field(
        default=None,
        description="with game.enabled: {v_estimate, v_reactive, v_conservative, resolution, "
        "seconds}; only v_conservative is a bound",
    )


class StagePublic(_Open):
    """One construction stage (rrt, pruned, simplified, refined)."""

    name: str = Field(description="rrt, pruned, simplified or refined")
    vertices: int = Field(description="tree vertices after this stage")
    length: float = Field(description="total edge length, input units")
    v_prime: Speed = Field(description="v' after this stage")
    seconds: float = Field(description="wall-clock seconds of this stage")


class PlanSummary(_Open):
    """Whether the route is usable, in one object (docs/api.md, "summary")."""

    feasible: bool = Field(description="a finite guard speed is certified for this route")
    guard_speed: Speed = Field(
        description="v': the guard speed needed, in input length units per second, for the "
        "request's intruder_speed; null when not feasible"
    )
    speed_ratio: float | None = Field(
        description="v'/v_I: guard speed per unit of intruder speed (input units per second "
        "per input unit per second of the intruder); null when not feasible"
    )
    message: str = Field(description="one sentence for a person")


class PlanPublic(_Open):
    """The plan document (docs/api.md); GET /plans/{plan_id} returns the same bytes."""

    plan_id: str = Field(description="the id to GET it and to /track it")
    polygon: list[list[float]] = Field(
        description="P as validated: CCW, closing vertex dropped; indices of reflex vertices, "
        "cuts and pockets refer to this list"
    )
    reflex_vertices: list[int] = Field(description="indices in `polygon` of reflex vertices")
    essential_cuts: list[EssentialCut] = Field(description="the essential cuts")
    route: RoutePublic = Field(description="the final route (the last stage's tree)")
    speeds: SpeedsPublic = Field(description="the speed bound of the route")
    summary: PlanSummary | None = Field(default=None, description="the verdict in brief")
    guard_start: list[float] | None = Field(
        default=None, description="with intruder_start: Algorithm 3's start; null: none exists"
    )
    guard_start_reason: str | None = Field(default=None, description="why there is no guard start")
    stages: list[StagePublic] = Field(description="every construction stage in order")
    warnings: list[dict[str, Any]] | None = Field(
        default=None,
        description="things worth a look that did not stop planning: {code, message}",
    )
    seed: int | None = Field(description="the seed used")
    version: str = Field(description="proute's version")


class TrackRequest(_Strict):
    """Body of POST /track: one step of Algorithm 4 (``state: null`` starts, Algorithm 3)."""

    plan_id: PlanId
    intruder: Point = Field(description="x_I(t): the intruder's position now, in P")
    dt: Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0, le=3600)] = Field(
        default=0.05, description="seconds since the previous step"
    )
    state: dict[str, Any] | None = Field(
        default=None, description="the `state` of the previous response, unchanged"
    )
    guard_speed: Annotated[float | None, Field(strict=True, allow_inf_nan=False, ge=0, le=1e9)] = (
        Field(
            default=None,
            description="v_g in input units per second; null: the plan's v' (required when "
            "v' is unbounded)",
        )
    )
    strategy: Literal["paper", "game"] = Field(
        default="paper",
        description='"paper": Algorithm 4; "game": the pursuit game\'s policy (plans with '
        "game.enabled)",
    )


class TrackResponse(_Open):
    """One tracking step's answer."""

    guard: list[float] = Field(description="the guard's new position, on the route")
    visible: bool = Field(description="the guard sees the intruder from there")
    target: list[float] | None = Field(
        description="where the margin rule moved the guard this step (Algorithm 4)"
    )
    reached: bool = Field(
        description="the move ended inside the step's reach (the guard is where the rule wants it)"
    )
    active_pair: list[int] | None = Field(
        description="[i, j] of the pair steering the guard, indices into route.representatives"
    )
    state: dict[str, Any] = Field(description="send it back unchanged with the next step")
    recovering: bool = Field(
        default=False,
        description=(
            "true when the guard did not see the intruder and moved toward the nearest route "
            "point that does (outside the guarantee: a start or speed below v', noisy "
            "positions); false while it follows the margin rule"
        ),
    )


class ErrorDetail(_Open):
    """A machine-readable error."""

    code: str = Field(description="stable code, e.g. self_intersection, planner_exhausted")
    message: str = Field(description="what is wrong, with the offending values")


class ErrorResponse(BaseModel):
    """Every 4xx/5xx body."""

    detail: ErrorDetail = Field(description="the error")
