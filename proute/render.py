"""SVG pictures of plan documents and simulated trajectories (no matplotlib).

:func:`plan_svg` draws the plan document of API.md (the JSON of ``POST /plan``, also served
as ``GET /plans/{id}/svg``); :func:`trajectories_svg` draws a guard/intruder simulation
(the only simulation picture: ``proute simulate --svg`` uses it too). Each picture is
built layer by layer, one small function per layer, bottom to top.
Both return plain SVG text and are pure functions of their arguments: everything drawn
comes from the document, except two derived layers recomputed from the polygon (star
regions R(v), SPEC.md section 2, and the worst pair's regions R'_ij, SPEC.md section 7).
A failure there (a hand-made document the geometry refuses) only omits that layer.

World coordinates are mapped to pixels here (y flipped: SVG's y grows downward), so
stroke widths, marker sizes and fonts are in pixels and stay readable whatever the
polygon's units. Main groups carry ids and classes (``#polygon``, ``.essential-cut``,
``.route-edge``, ``.route-vertex``, ``.coverage-point``, ``.representative``,
``.star-region``, ``.worst-region``) so a browser test can count them.

The palette is Okabe and Ito's colour-blind-safe set; shapes differ as well as colours
(squares for coverage points, circles for representatives, diamonds for reflex vertices).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any
from xml.sax.saxutils import escape, quoteattr

import numpy as np
from numpy.typing import NDArray

from proute.errors import InvalidOption

__all__ = ["PALETTE", "plan_svg", "trajectories_svg"]

FloatArray = NDArray[np.float64]
Ring = Sequence[Sequence[float]]
Point = Sequence[float] | FloatArray

#: Okabe-Ito colours, by role.
PALETTE: dict[str, str] = {
    "polygon_fill": "#f4f4f2",
    "polygon_edge": "#3a3a3a",
    "star_region": "#56b4e9",  # sky blue
    "cut": "#e69f00",  # orange
    "route": "#0072b2",  # blue
    "representative": "#009e73",  # bluish green
    "worst": "#d55e00",  # vermillion
    "worst_j": "#cc79a7",  # reddish purple
    "reflex": "#000000",
    "intruder": "#d55e00",
    "text": "#222222",
}


# ----------------------------------------------------------------------------- canvas
@dataclass(frozen=True)
class _Canvas:
    """World-to-pixel mapping and the pixel layout of one picture.

    ``unit`` is the base pixel size (1 at width 800) that every stroke, marker and font
    is a multiple of.
    """

    width: float
    height: float
    scale: float
    x0: float  # world x of the drawing's left edge
    y1: float  # world y of the drawing's top edge
    left: float  # pixel x of world x0
    top: float  # pixel y of world y1
    unit: float
    draw_bottom: float  # pixel y below the drawing

    @classmethod
    def fit(cls, points: FloatArray, width: int, *, footer_rows: int) -> _Canvas:
        """A canvas ``width`` pixels wide showing ``points`` with a title and footer."""
        unit = width / 800.0
        pad = 24.0 * unit
        title_h = 34.0 * unit
        lo, hi = points.min(axis=0), points.max(axis=0)
        extent = hi - lo
        span = float(max(extent.max(), 1e-12))
        extent = np.maximum(extent, 1e-3 * span)
        inner_w = width - 2 * pad
        scale = min(inner_w / extent[0], 1.1 * width / extent[1])
        draw_w, draw_h = extent[0] * scale, extent[1] * scale
        left = pad + (inner_w - draw_w) / 2
        top = title_h + pad / 2
        draw_bottom = top + draw_h
        footer_h = (18.0 * footer_rows + 34.0) * unit
        return cls(
            width=float(width),
            height=float(draw_bottom + pad / 2 + footer_h),
            scale=float(scale),
            x0=float(lo[0]),
            y1=float(lo[1] + extent[1]),
            left=float(left),
            top=float(top),
            unit=unit,
            draw_bottom=float(draw_bottom),
        )

    def px(self, point: Point) -> tuple[float, float]:
        """Pixel position of a world point (y flipped)."""
        return (
            self.left + (float(point[0]) - self.x0) * self.scale,
            self.top + (self.y1 - float(point[1])) * self.scale,
        )

    def points_attr(self, ring: Iterable[Sequence[float]]) -> str:
        """An SVG ``points`` attribute for a world ring or polyline."""
        return " ".join(f"{x:.2f},{y:.2f}" for x, y in (self.px(p) for p in ring))

    def u(self, multiple: float) -> str:
        """``multiple`` base units, formatted as pixels."""
        return f"{multiple * self.unit:.2f}"


def _attrs(**attributes: Any) -> str:
    """Attribute text; ``class_`` becomes ``class``, underscores become dashes."""
    parts = []
    for key, value in attributes.items():
        if value is None:
            continue
        name = "class" if key == "class_" else key.rstrip("_").replace("_", "-")
        parts.append(f"{name}={quoteattr(str(value))}")
    return " ".join(parts)


def _el(tag: str, text: str | None = None, **attributes: Any) -> str:
    """One SVG element; ``text`` is escaped."""
    attrs = _attrs(**attributes)
    if text is None:
        return f"<{tag} {attrs}/>"
    return f"<{tag} {attrs}>{escape(text)}</{tag}>"


def _fmt(value: float | None, digits: int = 3) -> str:
    """A short number for labels (None and infinities spelled out)."""
    if value is None:
        return "n/a"
    if math.isinf(value):
        return "∞"
    return f"{value:.{digits}g}"


def _nice_length(span: float) -> float:
    """A 1-2-5 length close to a fifth of ``span`` (for the scale bar)."""
    target = max(span / 5.0, 1e-12)
    power = 10.0 ** math.floor(math.log10(target))
    for step in (1.0, 2.0, 5.0, 10.0):
        if step * power >= target * 0.75:
            return step * power
    return 10.0 * power


def _diamond(canvas: _Canvas, point: Point, size: float, **attributes: Any) -> str:
    x, y = canvas.px(point)
    r = size * canvas.unit
    d = f"M{x:.2f},{y - r:.2f} L{x + r:.2f},{y:.2f} L{x:.2f},{y + r:.2f} L{x - r:.2f},{y:.2f} Z"
    return _el("path", d=d, **attributes)


def _square(canvas: _Canvas, point: Point, size: float, **attributes: Any) -> str:
    x, y = canvas.px(point)
    r = size * canvas.unit
    return _el(
        "rect",
        x=f"{x - r:.2f}",
        y=f"{y - r:.2f}",
        width=f"{2 * r:.2f}",
        height=f"{2 * r:.2f}",
        **attributes,
    )


def _circle(canvas: _Canvas, point: Point, radius: float, **attributes: Any) -> str:
    x, y = canvas.px(point)
    return _el("circle", cx=f"{x:.2f}", cy=f"{y:.2f}", r=canvas.u(radius), **attributes)


def _label(canvas: _Canvas, x: float, y: float, text: str, **attributes: Any) -> str:
    """Text with a white halo so it stays legible over lines."""
    style = {
        "font_size": canvas.u(12),
        "stroke": "#ffffff",
        "stroke_width": canvas.u(3),
        "paint_order": "stroke",
        "fill": PALETTE["text"],
    }
    return _el("text", text, x=f"{x:.2f}", y=f"{y:.2f}", **{**style, **attributes})


def _document(canvas: _Canvas, title: str, body: list[str], *, root_id: str) -> str:
    head = (
        f'<svg xmlns="http://www.w3.org/2000/svg" id={quoteattr(root_id)} '
        f'class="proute" width="{canvas.width:.0f}" height="{canvas.height:.0f}" '
        f'viewBox="0 0 {canvas.width:.2f} {canvas.height:.2f}" '
        f'font-family="Helvetica, Arial, sans-serif">'
    )
    parts = [
        head,
        _el("title", title),
        _el(
            "rect",
            x=0,
            y=0,
            width=f"{canvas.width:.2f}",
            height=f"{canvas.height:.2f}",
            fill="#ffffff",
            id="background",
        ),
        _el(
            "text",
            title,
            id="title",
            x=f"{canvas.width / 2:.2f}",
            y=canvas.u(23),
            font_size=canvas.u(16),
            font_weight="bold",
            text_anchor="middle",
            fill=PALETTE["text"],
        ),
        *body,
        "</svg>",
    ]
    return "\n".join(parts) + "\n"


@dataclass(frozen=True)
class _LegendEntry:
    label: str
    symbol: str  # "area", "dash", "line", "dot", "square", "circle", "diamond", "ring"
    colour: str
    fill: str | None = None
    opacity: float = 1.0


def _legend(canvas: _Canvas, entries: Sequence[_LegendEntry], columns: int) -> list[str]:
    out = ['<g id="legend">']
    col_w = (canvas.width - 48 * canvas.unit) / columns
    y0 = canvas.draw_bottom + 28 * canvas.unit
    unit = canvas.unit
    for k, entry in enumerate(entries):
        x = 24 * unit + (k % columns) * col_w
        y = y0 + (k // columns) * 18 * unit
        sx, sy = x + 10 * unit, y - 4 * unit
        out.append(f'<g class="legend-entry">{_legend_symbol(canvas, entry, sx, sy)}')
        out.append(
            _el(
                "text",
                entry.label,
                x=f"{x + 24 * unit:.2f}",
                y=f"{y:.2f}",
                font_size=canvas.u(12),
                fill=PALETTE["text"],
            )
        )
        out.append("</g>")
    out.append("</g>")
    return out


def _legend_symbol(canvas: _Canvas, entry: _LegendEntry, x: float, y: float) -> str:
    u = canvas.unit
    colour = entry.colour
    if entry.symbol == "area":
        return _el(
            "rect",
            x=f"{x - 9 * u:.2f}",
            y=f"{y - 6 * u:.2f}",
            width=f"{18 * u:.2f}",
            height=f"{12 * u:.2f}",
            fill=entry.fill or colour,
            fill_opacity=entry.opacity,
            stroke=colour,
            stroke_width=canvas.u(1),
        )
    if entry.symbol in ("dash", "line"):
        return _el(
            "line",
            x1=f"{x - 10 * u:.2f}",
            y1=f"{y:.2f}",
            x2=f"{x + 10 * u:.2f}",
            y2=f"{y:.2f}",
            stroke=colour,
            stroke_width=canvas.u(2.2),
            stroke_dasharray=f"{5 * u:.2f} {3 * u:.2f}" if entry.symbol == "dash" else None,
        )
    r = 4.5 * u
    if entry.symbol == "square":
        return _el(
            "rect",
            x=f"{x - r:.2f}",
            y=f"{y - r:.2f}",
            width=f"{2 * r:.2f}",
            height=f"{2 * r:.2f}",
            fill=colour,
            stroke="#000000",
            stroke_width=canvas.u(0.8),
        )
    if entry.symbol == "diamond":
        d = f"M{x:.2f},{y - r:.2f} L{x + r:.2f},{y:.2f} L{x:.2f},{y + r:.2f} L{x - r:.2f},{y:.2f} Z"
        return _el("path", d=d, fill="#ffffff", stroke=colour, stroke_width=canvas.u(1.3))
    if entry.symbol == "ring":
        return _el(
            "circle",
            cx=f"{x:.2f}",
            cy=f"{y:.2f}",
            r=f"{r * 1.5:.2f}",
            fill="none",
            stroke=colour,
            stroke_width=canvas.u(2.5),
        )
    radius = r if entry.symbol == "circle" else 2.5 * u
    return _el(
        "circle",
        cx=f"{x:.2f}",
        cy=f"{y:.2f}",
        r=f"{radius:.2f}",
        fill=colour,
        stroke="#000000" if entry.symbol == "circle" else None,
        stroke_width=canvas.u(0.8) if entry.symbol == "circle" else None,
    )


def _scale_bar(canvas: _Canvas, world_span: float, rows: int) -> list[str]:
    length = _nice_length(world_span)
    u = canvas.unit
    x = 24 * u
    y = canvas.draw_bottom + (28 + 18 * rows + 8) * u
    x2 = x + length * canvas.scale
    tick = 4 * u
    path = f"M{x:.2f},{y - tick:.2f} L{x:.2f},{y:.2f} L{x2:.2f},{y:.2f} L{x2:.2f},{y - tick:.2f}"
    return [
        '<g id="scale-bar">',
        _el("path", d=path, fill="none", stroke=PALETTE["text"], stroke_width=canvas.u(1.6)),
        _el(
            "text",
            f"{length:g} units",
            x=f"{x2 + 6 * u:.2f}",
            y=f"{y:.2f}",
            font_size=canvas.u(12),
            fill=PALETTE["text"],
        ),
        "</g>",
    ]


_HATCH = {"i": "hatch-i", "j": "hatch-j", "ij": "hatch-i"}
_HATCH_URL = {side: f"url(#{name})" for side, name in _HATCH.items()}


def _hatch_defs(canvas: _Canvas) -> str:
    """Hatch patterns for the R' regions: they must not read as another flat fill."""
    step = 7.0 * canvas.unit
    out = ["<defs>"]
    for name, colour, angle in (
        ("hatch-i", PALETTE["worst"], 45),
        ("hatch-j", PALETTE["worst_j"], -45),
    ):
        out.append(
            f'<pattern id="{name}" patternUnits="userSpaceOnUse" width="{step:.2f}" '
            f'height="{step:.2f}" patternTransform="rotate({angle})">'
        )
        out.append(
            _el(
                "rect",
                x=0,
                y=0,
                width=f"{step:.2f}",
                height=f"{step:.2f}",
                fill=colour,
                fill_opacity=0.08,
            )
        )
        out.append(
            _el(
                "line",
                x1=0,
                y1=0,
                x2=0,
                y2=f"{step:.2f}",
                stroke=colour,
                stroke_width=canvas.u(1.6),
                stroke_opacity=0.7,
            )
        )
        out.append("</pattern>")
    out.append("</defs>")
    return "".join(out)


def _label_offset(
    canvas: _Canvas,
    a: tuple[float, float],
    b: tuple[float, float],
    centre: tuple[float, float],
) -> tuple[float, float]:
    """A pixel offset perpendicular to segment ab, pointing away from ``centre``."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    norm = math.hypot(dx, dy) or 1.0
    nx, ny = -dy / norm, dx / norm
    mx, my = (a[0] + b[0]) / 2, (a[1] + b[1]) / 2
    if (mx - centre[0]) * nx + (my - centre[1]) * ny < 0:
        nx, ny = -nx, -ny
    distance = 9.0 * canvas.unit
    # Text grows right and up from its anchor: shift a left/down offset by its size.
    return nx * distance - (10.0 * canvas.unit if nx < 0 else 0.0), ny * distance + (
        8.0 * canvas.unit if ny > 0 else 0.0
    )


# ------------------------------------------------------------------------ derived data
def _ring_array(ring: Any) -> FloatArray:
    arr = np.asarray(ring, dtype=np.float64).reshape(-1, 2)
    if len(arr) >= 2 and np.array_equal(arr[0], arr[-1]):
        arr = arr[:-1]
    return arr


def _environment(polygon: FloatArray) -> tuple[Any, Any] | None:
    """The Environment of the document's polygon and a doc-index -> env-index map.

    The plan document already holds the normalised (CCW, unclosed) ring, so the map is
    usually the identity; a hand-made clockwise ring is reversed by the environment.
    """
    try:
        from proute.geometry import Environment

        env = Environment(polygon.tolist())
    except Exception:  # a hand-made polygon the geometry refuses: skip the derived layers
        return None
    n = len(polygon)
    if env.n != n:
        return None
    if np.allclose(env.vertices, polygon):
        return env, lambda k: int(k)
    if np.allclose(env.vertices, polygon[::-1]):
        return env, lambda k: n - 1 - int(k)
    return None


def _star_regions(env_map: tuple[Any, Any] | None, reflex: Sequence[int]) -> list[tuple[int, Any]]:
    if env_map is None:
        return []
    env, to_env = env_map
    out = []
    for k in reflex:
        try:
            ring = _ring_array(env.star_region(to_env(k)))
        except Exception:  # a degenerate vertex of a hand-made document: omit its R(v)
            continue
        if len(ring) >= 3:
            out.append((int(k), ring))
    return out


def _computed_worst_regions(
    env_map: tuple[Any, Any] | None,
    doc: Mapping[str, Any],
    route_doc: Mapping[str, Any],
    pair: Sequence[int],
) -> list[tuple[str, FloatArray]]:
    """R'_ij(p_i) and R'_ij(p_j) from :func:`proute.speeds.pair_regions`, or nothing."""
    if env_map is None:
        return []
    env, to_env = env_map
    try:
        from proute.route import Representative, Route
        from proute.speeds import pair_regions

        reps = tuple(
            Representative(to_env(r["reflex_vertex"]), int(r["vertex"]), r.get("cut"))
            for r in route_doc.get("representatives", [])
        )
        coverage = {
            int(c["id"]): int(c["vertex"])
            for c in doc.get("essential_cuts", [])
            if c.get("vertex") is not None
        }
        route = Route(
            np.asarray(route_doc["vertices"], dtype=float),
            np.asarray(route_doc.get("edges", []), dtype=np.int64),
            coverage,
            reps,
        )
        union_i, union_j, _path = pair_regions(env, route, int(pair[0]), int(pair[1]))
        out = []
        for side, union in (("i", union_i), ("j", union_j)):
            for ring in _union_rings(union):
                if len(ring) >= 3:
                    out.append((side, ring))
        return out
    except Exception:  # pair_regions failing on a hand-made document: omit the regions only
        return []


def _union_rings(union: Any) -> list[FloatArray]:
    """The pocket rings of a shadow union R' (:class:`proute.geometry.shadows.ShadowUnion`,
    SPEC.md section 4): at most one pocket per side."""
    return [_ring_array(pocket.ring) for pocket in union.pockets]


def _select_route(doc: Mapping[str, Any], stage: str | None) -> tuple[Mapping[str, Any], bool]:
    """The route object to draw and whether it is the document's final route.

    Only the final route is in the plan document; a stage entry may carry its own
    ``route`` object (an optional extra field), otherwise only the last stage can be
    drawn.
    """
    stages = list(doc.get("stages") or [])
    if stage is None:
        return doc["route"], True
    names = [s.get("name") for s in stages]
    if stage not in names:
        raise InvalidOption(
            f"unknown stage {stage!r}; the plan has stages {names}",
            code="unknown_stage",
            stage=stage,
            stages=names,
        )
    entry = stages[names.index(stage)]
    if entry.get("route") is not None:
        return entry["route"], stage == names[-1]
    if stage == names[-1]:
        return doc["route"], True
    raise InvalidOption(
        f"the plan document holds no tree for stage {stage!r}, only for the final stage "
        f"{names[-1]!r}",
        code="stage_not_stored",
        stage=stage,
    )


def _title(doc: Mapping[str, Any], route_doc: Mapping[str, Any], stage: str | None) -> str:
    speeds = doc.get("speeds") or {}
    stages = list(doc.get("stages") or [])
    name = stage or (stages[-1].get("name") if stages else None)
    entry = next((s for s in stages if s.get("name") == name), None)
    if stage is not None and entry is not None and stage != stages[-1].get("name"):
        v_prime = entry.get("v_prime")
        v_text = f"v′ = {_fmt(v_prime)}" if v_prime is not None else "v′ = ∞ (unbounded)"
        rho_text = ""
    elif (
        speeds.get("bounded", speeds.get("v_prime") is not None)
        and speeds.get("v_prime") is not None
    ):
        v_text = f"v′ = {_fmt(speeds['v_prime'])}"
        rho_text = f"ρ = {_fmt(speeds.get('rho'))}"
    else:
        v_text = "v′ = ∞ (unbounded)"
        rho_text = "ρ = ∞"
    count = len(route_doc.get("vertices", []))
    parts = [p for p in (f"stage {name}" if name else "", v_text, rho_text) if p]
    parts.append(f"{count} vertex" if count == 1 else f"{count} vertices")
    return "proute plan · " + " · ".join(parts)


# ---------------------------------------------------------------------------- plan_svg
def _polygon_element(canvas: _Canvas, ring: Any, holes: Sequence[Any] = ()) -> str:
    """The environment polygon, drawn the same way in every picture.

    With holes (issue 19) it is one ``path`` whose even-odd fill leaves the holes empty
    (same id, fill and stroke); a simple polygon stays a ``polygon`` element.
    """
    if len(holes):
        rings = [ring, *holes]
        d = " ".join("M " + canvas.points_attr(r).replace(" ", " L ") + " Z" for r in rings)
        return _el(
            "path",
            id="polygon",
            d=d,
            fill=PALETTE["polygon_fill"],
            fill_rule="evenodd",
            stroke=PALETTE["polygon_edge"],
            stroke_width=canvas.u(1.8),
            stroke_linejoin="round",
        )
    return _el(
        "polygon",
        id="polygon",
        points=canvas.points_attr(ring),
        fill=PALETTE["polygon_fill"],
        stroke=PALETTE["polygon_edge"],
        stroke_width=canvas.u(1.8),
        stroke_linejoin="round",
    )


@dataclass(frozen=True)
class _PlanScene:
    """What :func:`plan_svg` draws, read from the plan document once.

    The layer functions below each draw one part of it; :func:`plan_svg` stacks them
    bottom to top (regions under cuts under the route, labels on top).
    """

    polygon: FloatArray
    vertices: FloatArray
    edges: list[tuple[int, ...]]
    holes: tuple[FloatArray, ...]
    representatives: list[Mapping[str, Any]]
    cuts: list[Mapping[str, Any]]
    coverage: dict[Any, Any]
    reflex: list[int]
    speeds: Mapping[str, Any]
    worst_pair: tuple[int, int] | None
    stars: list[tuple[int, Any]]
    regions: list[tuple[str, FloatArray]]

    @property
    def dense(self) -> bool:
        """Whether the tree is big enough to draw thinner (over 200 vertices)."""
        return len(self.vertices) > 200

    @property
    def points(self) -> FloatArray:
        """The outer ring's vertices then the holes' (what ``reflex_vertices`` indexes)."""
        return np.vstack([self.polygon, *self.holes]) if self.holes else self.polygon


def _read_plan(
    doc: Mapping[str, Any],
    route_doc: Mapping[str, Any],
    is_final: bool,
    *,
    show_star_regions: bool,
    worst_regions: Sequence[Ring] | None,
) -> _PlanScene:
    """The :class:`_PlanScene` of ``doc`` drawing ``route_doc`` (see :func:`plan_svg`)."""
    polygon = _ring_array(doc["polygon"])
    holes = tuple(_ring_array(h) for h in doc.get("holes") or [])
    vertices = np.asarray(route_doc.get("vertices", []), dtype=float).reshape(-1, 2)
    edges = [tuple(int(a) for a in e) for e in route_doc.get("edges", [])]
    representatives = list(route_doc.get("representatives", []))
    cuts = list(doc.get("essential_cuts", []))
    # Coverage indices refer to the final route; a stage's own route may carry its own.
    if is_final:
        coverage = {c.get("id"): c.get("vertex") for c in cuts if c.get("vertex") is not None}
    else:
        coverage = {int(k): v for k, v in (route_doc.get("coverage") or {}).items()}
    reflex = [int(k) for k in doc.get("reflex_vertices", [])]
    speeds = doc.get("speeds") or {}
    worst = speeds.get("worst_pair") if is_final else None
    worst_pair = (int(worst[0]), int(worst[1])) if worst is not None else None
    if worst_pair is not None and max(worst_pair) >= len(representatives):
        worst_pair = None

    # star regions are the paper's (simple polygons); a plan with holes has none (issue 19)
    wanted = show_star_regions or worst_regions is None
    env_map = _environment(polygon) if wanted and not holes else None
    stars = _star_regions(env_map, reflex) if show_star_regions else []
    regions: list[tuple[str, FloatArray]] = []
    if worst_pair is not None:
        if worst_regions is not None:
            regions = [("ij", _ring_array(r)) for r in worst_regions if len(r) >= 3]
        else:
            regions = _computed_worst_regions(env_map, doc, route_doc, worst_pair)
    return _PlanScene(
        polygon=polygon,
        vertices=vertices,
        edges=edges,
        holes=holes,
        representatives=representatives,
        cuts=cuts,
        coverage=coverage,
        reflex=reflex,
        speeds=speeds,
        worst_pair=worst_pair,
        stars=stars,
        regions=regions,
    )


def _plan_legend(scene: _PlanScene) -> list[_LegendEntry]:
    """The legend's entries: one per layer the picture actually holds."""
    entries = [
        _LegendEntry("polygon P", "area", PALETTE["polygon_edge"], PALETTE["polygon_fill"]),
    ]
    if scene.reflex:
        entries.append(_LegendEntry("reflex vertex", "diamond", PALETTE["reflex"]))
    if scene.stars:
        entries.append(
            _LegendEntry("star region R(v)", "area", PALETTE["star_region"], opacity=0.15)
        )
    if scene.cuts:
        entries.append(_LegendEntry("essential cut", "dash", PALETTE["cut"]))
    entries.append(_LegendEntry("route edge", "line", PALETTE["route"]))
    if len(scene.vertices):
        entries.append(_LegendEntry("route vertex", "dot", PALETTE["route"]))
    if scene.coverage:
        entries.append(_LegendEntry("coverage point", "square", PALETTE["cut"]))
    if scene.representatives:
        entries.append(_LegendEntry("representative p(v)", "circle", PALETTE["representative"]))
    if scene.worst_pair is not None:
        entries.append(_LegendEntry("worst pair p_i, p_j", "ring", PALETTE["worst"]))
    sides = {side for side, _ in scene.regions}
    if "ij" in sides:
        entries.append(
            _LegendEntry("R′ regions of the worst pair", "area", PALETTE["worst"], _HATCH_URL["ij"])
        )
    if "i" in sides:
        entries.append(_LegendEntry("R′ij(p_i)", "area", PALETTE["worst"], _HATCH_URL["i"]))
    if "j" in sides:
        entries.append(_LegendEntry("R′ij(p_j)", "area", PALETTE["worst_j"], _HATCH_URL["j"]))
    return entries


def _group(group_id: str, elements: Iterable[str]) -> list[str]:
    """``<g id=...>`` around ``elements`` (an empty group is still drawn: tests count them)."""
    return [f'<g id="{group_id}">', *elements, "</g>"]


def _regions_layer(canvas: _Canvas, scene: _PlanScene) -> list[str]:
    """Star regions R(v) (SPEC.md section 2), then the worst pair's R'_ij (section 7)."""
    stars = (
        _el(
            "polygon",
            class_="star-region",
            data_reflex_vertex=k,
            points=canvas.points_attr(ring),
            fill=PALETTE["star_region"],
            fill_opacity=0.12,
            stroke=PALETTE["star_region"],
            stroke_opacity=0.5,
            stroke_width=canvas.u(0.8),
        )
        for k, ring in scene.stars
    )
    worst = (
        _el(
            "polygon",
            class_="worst-region",
            data_side=side,
            points=canvas.points_attr(ring),
            fill=f"url(#{_HATCH[side]})",
            stroke=PALETTE["worst_j"] if side == "j" else PALETTE["worst"],
            stroke_width=canvas.u(1.4),
        )
        for side, ring in scene.regions
    )
    return [
        *_group("star-regions", stars),
        _hatch_defs(canvas),
        *_group("worst-regions", worst),
    ]


def _cuts_layer(canvas: _Canvas, scene: _PlanScene) -> tuple[list[str], list[str]]:
    """The essential cuts (dashed) and their labels ``c<id>`` (drawn later, on top)."""
    u = canvas.unit
    lines: list[str] = []
    labels: list[str] = []
    centre = canvas.px(scene.polygon.mean(axis=0))
    for cut in scene.cuts:
        (ax, ay), (bx, by) = (canvas.px(p) for p in cut["segment"])
        lines.append(
            _el(
                "line",
                class_="essential-cut",
                data_id=cut.get("id"),
                data_reflex_vertex=cut.get("reflex_vertex"),
                data_kind=cut.get("kind"),
                x1=f"{ax:.2f}",
                y1=f"{ay:.2f}",
                x2=f"{bx:.2f}",
                y2=f"{by:.2f}",
                stroke=PALETTE["cut"],
                stroke_width=canvas.u(2.6),
                stroke_dasharray=f"{6 * u:.2f} {4 * u:.2f}",
                stroke_linecap="round",
            )
        )
        # Label a quarter along from the reflex vertex, beside the cut (the middle often
        # holds the coverage point), on the side away from the polygon's centre.
        lx, ly = ax + 0.25 * (bx - ax), ay + 0.25 * (by - ay)
        nx, ny = _label_offset(canvas, (ax, ay), (bx, by), centre)
        labels.append(
            _label(
                canvas,
                lx + nx,
                ly + ny,
                f"c{cut.get('id')}",
                class_="cut-label",
                fill=PALETTE["text"],
            )
        )
    return _group("essential-cuts", lines), labels


def _route_edges(canvas: _Canvas, scene: _PlanScene) -> list[str]:
    """The tree's edges (thinner for a dense tree)."""
    lines = []
    for a, b in scene.edges:
        (ax, ay), (bx, by) = canvas.px(scene.vertices[a]), canvas.px(scene.vertices[b])
        lines.append(
            _el(
                "line",
                class_="route-edge",
                data_edge=f"{a}-{b}",
                x1=f"{ax:.2f}",
                y1=f"{ay:.2f}",
                x2=f"{bx:.2f}",
                y2=f"{by:.2f}",
                stroke=PALETTE["route"],
                stroke_width=canvas.u(1.2 if scene.dense else 2.4),
                stroke_linecap="round",
            )
        )
    return _group("route-edges", lines)


def _reflex_vertices(canvas: _Canvas, scene: _PlanScene) -> list[str]:
    """The polygon's reflex vertices (hollow diamonds), above the route's edges."""
    diamonds = (
        _diamond(
            canvas,
            scene.points[k],
            4.5,
            class_="reflex-vertex",
            data_index=k,
            fill="#ffffff",
            stroke=PALETTE["reflex"],
            stroke_width=canvas.u(1.3),
        )
        for k in scene.reflex
        if 0 <= k < len(scene.points)
    )
    return _group("reflex-vertices", diamonds)


def _route_points(canvas: _Canvas, scene: _PlanScene) -> list[str]:
    """Route vertices, coverage points (squares) and representatives p(v) (circles, §6)."""
    vertices = scene.vertices
    dots = (
        _circle(
            canvas,
            point,
            1.6 if scene.dense else 2.6,
            class_="route-vertex",
            data_index=k,
            fill=PALETTE["route"],
        )
        for k, point in enumerate(vertices)
    )
    squares = (
        _square(
            canvas,
            vertices[int(v)],
            6.5,
            class_="coverage-point",
            data_cut=cut_id,
            data_vertex=int(v),
            fill=PALETTE["cut"],
            stroke="#000000",
            stroke_width=canvas.u(0.8),
        )
        for cut_id, v in scene.coverage.items()
        if 0 <= int(v) < len(vertices)
    )
    return [
        *_group("route-vertices", dots),
        *_group("coverage-points", squares),
        *_group("representatives", _representative_marks(canvas, scene)),
    ]


def _representative_marks(canvas: _Canvas, scene: _PlanScene) -> Iterator[str]:
    """Each representative's circle; the worst pair's also get a ring around it (§7)."""
    worst_pair = scene.worst_pair
    for k, rep in enumerate(scene.representatives):
        v = int(rep["vertex"])
        if not 0 <= v < len(scene.vertices):
            continue
        is_worst = worst_pair is not None and k in worst_pair
        if is_worst:
            yield _circle(
                canvas,
                scene.vertices[v],
                12.0,
                class_="worst-marker",
                fill="none",
                stroke=PALETTE["worst"],
                stroke_width=canvas.u(2.4),
            )
        yield _circle(
            canvas,
            scene.vertices[v],
            5.0,
            class_="representative worst" if is_worst else "representative",
            data_index=k,
            data_reflex_vertex=rep.get("reflex_vertex"),
            data_cut=rep.get("cut"),
            data_vertex=v,
            fill=PALETTE["representative"],
            stroke="#000000",
            stroke_width=canvas.u(1.0),
        )


def _legend_layer(
    canvas: _Canvas, ring: FloatArray, entries: Sequence[_LegendEntry], columns: int
) -> list[str]:
    """The footer: the legend in ``columns`` columns, then a scale bar under it."""
    rows = math.ceil(len(entries) / columns)
    span = float((ring.max(axis=0) - ring.min(axis=0)).max())
    return [*_legend(canvas, entries, columns), *_scale_bar(canvas, span, rows)]


#: Legend columns of both pictures.
_LEGEND_COLUMNS = 3


def plan_svg(
    doc: Mapping[str, Any],
    *,
    stage: str | None = None,
    width: int = 800,
    show_star_regions: bool = True,
    worst_regions: Sequence[Ring] | None = None,
) -> str:
    """An SVG picture of a plan document (API.md, ``GET /plans/{id}/svg``).

    Draws the polygon, its reflex vertices, the essential cuts (dashed, labelled with
    their id), the star regions R(v) faintly (SPEC.md section 2), the route tree with its
    coverage points (squares) and representative points (circles, SPEC.md section 6), the
    worst pair's representatives and regions R'_ij with D_ij (SPEC.md section 7), a title
    with v', rho and the vertex count, a legend and a scale bar.

    Parameters
    ----------
    doc
        The plan document (the JSON of ``POST /plan``).
    stage
        Name of the stage whose tree to draw; None draws the final route. The document
        stores only the final route, so another stage needs a ``route`` object in its
        ``stages`` entry.
    width
        Picture width in pixels; the height follows the polygon's aspect ratio.
    show_star_regions
        Whether to draw R(v) for each reflex vertex (computed from the polygon with
        :meth:`proute.geometry.Environment.star_region`; skipped if that fails).
    worst_regions
        Rings ``[[x, y], ...]`` of the worst pair's regions R'_ij given by the caller.
        When None they are computed with :func:`proute.speeds.pair_regions`, and omitted
        if that fails.

    Returns
    -------
    str
        SVG text (UTF-8, no XML declaration).

    Raises
    ------
    InvalidOption
        When ``width`` is not positive or ``stage`` names no drawable stage.
    """
    if width <= 0:
        raise InvalidOption(f"width must be positive, got {width}", code="invalid_width")
    route_doc, is_final = _select_route(doc, stage)
    scene = _read_plan(
        doc,
        route_doc,
        is_final,
        show_star_regions=show_star_regions,
        worst_regions=worst_regions,
    )
    # Legend first: its row count sets the footer height.
    entries = _plan_legend(scene)
    rows = math.ceil(len(entries) / _LEGEND_COLUMNS)
    canvas = _Canvas.fit(scene.polygon, width, footer_rows=rows)
    cuts, cut_labels = _cuts_layer(canvas, scene)
    labels = list(cut_labels)
    if scene.worst_pair is not None:
        labels += _worst_annotation(
            canvas,
            scene.speeds,
            scene.worst_pair,
            scene.representatives,
            scene.vertices,
            scene.regions,
        )
    body = [
        '<g id="drawing">',
        _polygon_element(canvas, scene.polygon, scene.holes),
        *_regions_layer(canvas, scene),
        *cuts,
        *_route_edges(canvas, scene),
        *_reflex_vertices(canvas, scene),
        *_route_points(canvas, scene),
        *_group("labels", labels),
        "</g>",
        *_legend_layer(canvas, scene.polygon, entries, _LEGEND_COLUMNS),
    ]
    return _document(canvas, _title(doc, route_doc, stage), body, root_id="plan")


def _worst_annotation(
    canvas: _Canvas,
    speeds: Mapping[str, Any],
    pair: tuple[int, int],
    representatives: Sequence[Mapping[str, Any]],
    vertices: FloatArray,
    regions: Sequence[tuple[str, FloatArray]],
) -> list[str]:
    """'D = ...' next to the worst pair: at the regions' centre, else between p_i, p_j."""
    i, j = pair
    row = next(
        (
            p
            for p in speeds.get("pairs", [])
            if {int(p.get("i", -1)), int(p.get("j", -2))} == {i, j}
        ),
        None,
    )
    if row is None:
        return []
    distance = row.get("distance")
    text = f"worst pair ({i}, {j}): D = {_fmt(distance)}, L = {_fmt(row.get('length'))}"
    if regions:
        centres = [ring.mean(axis=0) for _, ring in regions]
        anchor = np.mean(centres, axis=0)
    else:
        pts = [vertices[int(representatives[k]["vertex"])] for k in (i, j)]
        anchor = (pts[0] + pts[1]) / 2
    x, y = canvas.px(anchor)
    if not regions:  # between p_i and p_j: lift the text off the route and the cuts
        y -= 16.0 * canvas.unit
    # Keep the label inside the picture.
    x = min(max(x, 0.3 * canvas.width), 0.7 * canvas.width)
    return [
        _label(
            canvas,
            x,
            y,
            text,
            class_="worst-label",
            text_anchor="middle",
            fill=PALETTE["worst"],
            font_weight="bold",
        )
    ]


# ---------------------------------------------------------------------- trajectories
def _route_polylines(canvas: _Canvas, route: Any) -> list[str]:
    """The route under a simulation: one two-point ``<polyline>`` per tree edge.

    Polylines, not the ``<line>`` of :func:`plan_svg`: the simulation picture draws every
    path as a polyline (``proute simulate --svg`` has always counted one per edge).
    """
    vertices = np.asarray(route.vertices, dtype=float).reshape(-1, 2)
    edges = np.asarray(route.edges, dtype=np.int64).reshape(-1, 2)
    return _group(
        "route",
        (
            _el(
                "polyline",
                class_="route-edge",
                data_edge=f"{a}-{b}",
                points=canvas.points_attr(vertices[[a, b]]),
                fill="none",
                stroke=PALETTE["representative"],
                stroke_width=canvas.u(3),
                stroke_opacity=0.6,
                stroke_linecap="round",
            )
            for a, b in edges.tolist()
        ),
    )


def _path_layer(
    canvas: _Canvas, name: str, path: FloatArray, colour: str, *, dashed: bool
) -> list[str]:
    """One agent's trajectory: its polyline, start (filled) and end (hollow)."""
    out = []
    if len(path) >= 2:
        out.append(
            _el(
                "polyline",
                class_="path",
                points=canvas.points_attr(path),
                fill="none",
                stroke=colour,
                stroke_width=canvas.u(2.2),
                stroke_linejoin="round",
                stroke_dasharray=f"{6 * canvas.unit:.2f} {3 * canvas.unit:.2f}" if dashed else None,
            )
        )
    if len(path):
        out.append(
            _circle(
                canvas,
                path[0],
                4.5,
                class_="start",
                fill=colour,
                stroke="#000000",
                stroke_width=canvas.u(0.8),
            )
        )
        out.append(
            _circle(
                canvas,
                path[-1],
                4.5,
                class_="end",
                fill="#ffffff",
                stroke=colour,
                stroke_width=canvas.u(2),
            )
        )
    return _group(name, out)


def _first_loss_layer(
    canvas: _Canvas, guard: FloatArray, intruder: FloatArray, step: int
) -> list[str]:
    """The broken sight line at the first step without line of sight, and its label."""
    (gx, gy), (ix, iy) = canvas.px(guard), canvas.px(intruder)
    out = [
        _el(
            "line",
            class_="lost-sight",
            x1=f"{gx:.2f}",
            y1=f"{gy:.2f}",
            x2=f"{ix:.2f}",
            y2=f"{iy:.2f}",
            stroke="#000000",
            stroke_width=canvas.u(1.2),
            stroke_dasharray=f"{2 * canvas.unit:.2f} {3 * canvas.unit:.2f}",
        )
    ]
    out += (
        _circle(
            canvas,
            point,
            8.0,
            class_="loss-marker",
            fill="none",
            stroke="#000000",
            stroke_width=canvas.u(2),
        )
        for point in (guard, intruder)
    )
    out.append(
        _label(
            canvas,
            (gx + ix) / 2,
            (gy + iy) / 2 - 6 * canvas.unit,
            f"first loss at step {step}",
            text_anchor="middle",
        )
    )
    return _group("first-loss", out)


def trajectories_svg(
    polygon: Ring | FloatArray,
    guard_path: Ring | FloatArray,
    intruder_path: Ring | FloatArray,
    first_loss: int | None = None,
    *,
    route: Any = None,
    width: int = 800,
    title: str | None = None,
    holes: Sequence[Ring | FloatArray] = (),
) -> str:
    """An SVG picture of a simulated guard and intruder (SPEC.md section 10).

    The one simulation picture: ``proute simulate --svg`` draws a
    :class:`proute.simulate.SimulationResult` with it (``first_loss`` its
    ``first_loss["step"]``, ``route`` the tracking context's route).

    Parameters
    ----------
    polygon
        The environment's ring ``[[x, y], ...]``.
    guard_path, intruder_path
        Positions over time, ``(T, 2)`` each (the same time steps).
    first_loss
        The time step at which line of sight was first lost, or None: the two positions
        at that step are marked and joined by the broken sight line.
    route
        The route the guard moves on, drawn under the paths: anything with ``vertices``
        ``(V, 2)`` and ``edges`` ``(E, 2)`` (a :class:`proute.route.Route`); None omits it.
    width
        Picture width in pixels.
    title
        Title line; by default the step count and whether sight was lost.
    holes
        The holes' rings (issue 19), drawn as holes of P.

    Returns
    -------
    str
        SVG text; groups ``#polygon``, ``#route`` (when given), ``#guard-path``,
        ``#intruder-path`` and ``#first-loss`` (when given).

    Raises
    ------
    InvalidOption
        When ``width`` is not positive or ``first_loss`` is outside the paths.
    """
    if width <= 0:
        raise InvalidOption(f"width must be positive, got {width}", code="invalid_width")
    ring = _ring_array(polygon)
    guard = np.asarray(guard_path, dtype=float).reshape(-1, 2)
    intruder = np.asarray(intruder_path, dtype=float).reshape(-1, 2)
    steps = max(len(guard), len(intruder))
    if first_loss is not None and not (0 <= first_loss < min(len(guard), len(intruder))):
        raise InvalidOption(
            f"first_loss {first_loss} is outside the paths ({len(guard)} and "
            f"{len(intruder)} steps)",
            code="invalid_first_loss",
        )
    entries = [
        _LegendEntry("polygon P", "area", PALETTE["polygon_edge"], PALETTE["polygon_fill"]),
    ]
    if route is not None:
        entries.append(_LegendEntry("route", "line", PALETTE["representative"]))
    entries += [
        _LegendEntry("guard", "line", PALETTE["route"]),
        _LegendEntry("intruder", "dash", PALETTE["intruder"]),
        _LegendEntry("start (filled) / end (hollow)", "circle", "#888888"),
    ]
    if first_loss is not None:
        entries.append(_LegendEntry(f"sight lost at step {first_loss}", "ring", "#000000"))
    rows = math.ceil(len(entries) / _LEGEND_COLUMNS)
    canvas = _Canvas.fit(ring, width, footer_rows=rows)
    body = [
        '<g id="drawing">',
        _polygon_element(canvas, ring, [_ring_array(h) for h in holes]),
        *(_route_polylines(canvas, route) if route is not None else []),
        *_path_layer(canvas, "intruder-path", intruder, PALETTE["intruder"], dashed=True),
        *_path_layer(canvas, "guard-path", guard, PALETTE["route"], dashed=False),
    ]
    if first_loss is not None:
        body += _first_loss_layer(canvas, guard[first_loss], intruder[first_loss], first_loss)
    body.append("</g>")
    body += _legend_layer(canvas, ring, entries, _LEGEND_COLUMNS)
    if title is None:
        lost = "sight kept" if first_loss is None else f"sight lost at step {first_loss}"
        title = f"proute simulation · {steps} steps · {lost}"
    return _document(canvas, title, body, root_id="trajectories")
