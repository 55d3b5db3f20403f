"""Occupancy-grid floor plans: ROS map_server maps in, proute polygons out (issue 18).

A map_server map is a YAML file (``image``, ``resolution``, ``origin``, ``negate``,
``occupied_thresh``, ``free_thresh``, ``mode``) beside a PGM or PNG image. This module
turns it into the environment P of SPEC.md section 0 (with holes kept as GeoJSON holes):

1. classify every cell as map_server does (:func:`classify_cells`): free, occupied or
   unknown; only free cells are floor (unknown space is not somewhere a guard may go);
2. take the 4-connected free component that holds the seed point (default: the largest):
   a robot cannot pass between two cells that touch only at a corner;
3. trace its outline with scikit-image's marching squares (:func:`skimage.measure.find_contours`
   at level 0.5 of the component's mask). Why scikit-image rather than OpenCV's
   ``findContours``: marching squares at 0.5 puts the outline on the cell edges (corners
   cut by half a cell), so the polygon keeps the area of the free cells, where OpenCV's
   border following runs through the centres of the boundary cells and loses half a cell
   all round (a 0.9 m door at 10 cm loses 0.1 m); its ``fully_connected="low"`` option
   matches the 4-connected labelling of step 2 exactly (the outline never touches
   itself); and it is pure wheels already pulled in by scipy/numpy, where OpenCV brings a
   60 MB binary with its own copies of image codecs;
4. turn cell coordinates into metres with ``resolution`` and ``origin`` (the image's row 0
   is the top of the map; ``origin`` is the pose of the lower-left corner of the
   lower-left cell, yaw counter-clockwise);
5. drop holes smaller than ``fill_holes_below`` (m^2), simplify with shapely's
   ``simplify(preserve_topology=True)`` (default tolerance 1.5 cells), and check the result
   is a valid polygon (no self-intersection, holes inside and apart), halving the
   tolerance if it is not.

Everything here is a pure function of its inputs (files are read, never written, except
by :func:`write_map`, which the tests, the example script and ``bench/maps.py`` use to make
maps from known polygons). scikit-image, Pillow and PyYAML are imported inside the
functions that need them, so ``import proute`` stays light.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import shapely
from numpy.typing import NDArray

from proute.errors import ProuteError

__all__ = [
    "DEFAULT_FREE_THRESH",
    "DEFAULT_OCCUPIED_THRESH",
    "DEFAULT_SIMPLIFY_CELLS",
    "MAX_CELLS",
    "CellClass",
    "ImportedFloor",
    "InvalidMap",
    "MapMetadata",
    "OccupancyGrid",
    "classify_cells",
    "free_space_polygon",
    "import_map",
    "load_map",
    "rasterize_polygon",
    "read_map_yaml",
    "write_map",
]

#: map_server's defaults (ROS wiki, map_server): used when the YAML leaves them out.
DEFAULT_OCCUPIED_THRESH = 0.65
DEFAULT_FREE_THRESH = 0.196
#: Default simplification tolerance, in cells (issue 18): removes the staircase of
#: diagonal walls and single-cell noise on the outline, keeps 0.9 m doors at 10 cm.
DEFAULT_SIMPLIFY_CELLS = 1.5
#: Largest image accepted (10000 x 10000 cells, 100 M cells ~ 0.5 GB of working arrays).
MAX_CELLS = 100_000_000
#: Times the tolerance is halved when a simplification comes out invalid (bounded loop).
MAX_SIMPLIFY_RETRIES = 8

Mode = Literal["trinary", "scale", "raw"]


class InvalidMap(ProuteError):
    """The map's YAML or image is unusable; the message names the field or the file."""

    default_code = "invalid_map"


class CellClass:
    """Cell values of :func:`classify_cells` (those of nav_msgs/OccupancyGrid)."""

    FREE = 0
    OCCUPIED = 100
    UNKNOWN = -1


@dataclass(frozen=True)
class MapMetadata:
    """The fields of a map_server YAML file.

    Attributes
    ----------
    image
        Path of the image (resolved against the YAML's folder).
    resolution
        Metres per cell (> 0).
    origin
        ``(x, y, yaw)``: pose of the lower-left corner of the lower-left cell.
    negate
        Whether white means occupied (map_server's ``negate: 1``).
    occupied_thresh, free_thresh
        Occupancy probability thresholds, 0 <= free < occupied <= 1.
    mode
        ``"trinary"`` (default), ``"scale"`` or ``"raw"``.
    """

    image: Path
    resolution: float
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    negate: bool = False
    occupied_thresh: float = DEFAULT_OCCUPIED_THRESH
    free_thresh: float = DEFAULT_FREE_THRESH
    mode: Mode = "trinary"


@dataclass(frozen=True)
class OccupancyGrid:
    """A classified map: ``cells[row, col]`` in :class:`CellClass` values.

    Row 0 is the top row of the image (the largest y of the map frame when yaw = 0).
    """

    cells: NDArray[np.int8]
    resolution: float
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def free(self) -> NDArray[np.bool_]:
        """Mask of free cells."""
        return self.cells == CellClass.FREE

    def to_world(self, rows: NDArray[np.float64], cols: NDArray[np.float64]) -> NDArray[np.float64]:
        """Map-frame coordinates (metres) of fractional cell coordinates.

        ``(row, col)`` is the centre of that cell; a cell spans +-0.5 around it.
        """
        height = self.cells.shape[0]
        local_x = (np.asarray(cols, dtype=float) + 0.5) * self.resolution
        local_y = (height - 0.5 - np.asarray(rows, dtype=float)) * self.resolution
        x0, y0, yaw = self.origin
        c, s = math.cos(yaw), math.sin(yaw)
        return np.column_stack([x0 + c * local_x - s * local_y, y0 + s * local_x + c * local_y])

    def to_cell(self, point: Sequence[float]) -> tuple[int, int]:
        """``(row, col)`` of the cell holding a map-frame point (may lie outside the image)."""
        x0, y0, yaw = self.origin
        dx, dy = float(point[0]) - x0, float(point[1]) - y0
        c, s = math.cos(yaw), math.sin(yaw)
        local_x, local_y = c * dx + s * dy, -s * dx + c * dy
        col = math.floor(local_x / self.resolution)
        row = self.cells.shape[0] - 1 - math.floor(local_y / self.resolution)
        return row, col


@dataclass(frozen=True)
class ImportedFloor:
    """The result of :func:`free_space_polygon`.

    Attributes
    ----------
    polygon
        The floor, in metres: a valid shapely Polygon, exterior CCW, holes CW.
    tolerance
        The simplification tolerance actually used (metres).
    component_cells
        Free cells in the chosen component.
    components
        Free components in the map (4-connected).
    holes_dropped
        Holes removed because their area was below ``fill_holes_below``.
    """

    polygon: shapely.Polygon
    tolerance: float
    component_cells: int
    components: int
    holes_dropped: int = 0
    notes: tuple[str, ...] = field(default_factory=tuple)

    def to_geojson(self, *, digits: int = 9) -> dict[str, Any]:
        """The floor as a GeoJSON Polygon (RFC 7946: closed rings, exterior CCW).

        POST /plan and ``proute plan`` accept this object as it is (a polygon with holes
        is planned by visibility coverage and the pursuit game, issue 19).
        """
        rings = [self.polygon.exterior, *self.polygon.interiors]
        return {
            "type": "Polygon",
            "coordinates": [np.round(np.asarray(r.coords), digits).tolist() for r in rings],
        }


def _number(data: Mapping[str, Any], key: str, default: float | None) -> float:
    value = data.get(key, default)
    if value is None:
        raise InvalidMap(f"the map YAML has no {key!r}", field=key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InvalidMap(f"{key!r} must be a finite number, got {value!r}", field=key)
    return float(value)


def read_map_yaml(path: str | Path) -> MapMetadata:
    """Read a map_server YAML file (ROS map_server's format).

    Parameters
    ----------
    path
        The YAML file; ``image`` is resolved against its folder when relative.

    Returns
    -------
    MapMetadata

    Raises
    ------
    InvalidMap
        Unreadable file, missing ``image`` or ``resolution``, a value out of range.
    """
    import yaml

    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise InvalidMap(f"cannot read the map YAML {str(path)!r}: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise InvalidMap(f"the map YAML {str(path)!r} is not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise InvalidMap(f"the map YAML {str(path)!r} must hold a mapping of fields")
    image = data.get("image")
    if not isinstance(image, str) or not image:
        raise InvalidMap("the map YAML has no 'image' file name", field="image")
    resolution = _number(data, "resolution", None)
    if resolution <= 0:
        raise InvalidMap(f"'resolution' must be > 0 metres per cell, got {resolution}")
    origin = data.get("origin", [0.0, 0.0, 0.0])
    if (
        not isinstance(origin, list)
        or len(origin) not in (2, 3)
        or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            for v in origin
        )
    ):
        raise InvalidMap(f"'origin' must be [x, y, yaw] of finite numbers, got {origin!r}")
    negate = data.get("negate", 0)
    if negate not in (0, 1, True, False):
        raise InvalidMap(f"'negate' must be 0 or 1, got {negate!r}", field="negate")
    mode = data.get("mode", "trinary")
    if mode not in ("trinary", "scale", "raw"):
        raise InvalidMap(f"'mode' must be trinary, scale or raw, got {mode!r}", field="mode")
    meta = MapMetadata(
        image=(path.parent / image) if not Path(image).is_absolute() else Path(image),
        resolution=resolution,
        origin=(float(origin[0]), float(origin[1]), float(origin[2]) if len(origin) == 3 else 0.0),
        negate=bool(negate),
        occupied_thresh=_number(data, "occupied_thresh", DEFAULT_OCCUPIED_THRESH),
        free_thresh=_number(data, "free_thresh", DEFAULT_FREE_THRESH),
        mode=mode,
    )
    _check_thresholds(meta.free_thresh, meta.occupied_thresh)
    return meta


def _check_thresholds(free_thresh: float, occupied_thresh: float) -> None:
    if not (0.0 <= free_thresh < occupied_thresh <= 1.0):
        raise InvalidMap(
            "thresholds must satisfy 0 <= free_thresh < occupied_thresh <= 1, got "
            f"free_thresh={free_thresh}, occupied_thresh={occupied_thresh}",
            free_thresh=free_thresh,
            occupied_thresh=occupied_thresh,
        )


def _read_image(path: Path) -> NDArray[np.float64]:
    """The image's grey value per pixel in [0, 255] (map_server: mean of the colour channels).

    Alpha is ignored (map_server's trinary mode ignores it too); 16-bit images are
    scaled to 0..255.
    """
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as opened:
            # the header gives the size: refuse a huge image before decoding it
            if opened.width * opened.height > MAX_CELLS:
                raise InvalidMap(
                    f"the image {path.name!r} has {opened.width}x{opened.height} cells, more "
                    f"than {MAX_CELLS}",
                    cells=opened.width * opened.height,
                )
            img: Image.Image = opened
            img.load()
            mode = img.mode
            if mode in ("1", "P", "CMYK", "YCbCr", "LAB", "HSV"):
                img = img.convert("RGBA" if "transparency" in img.info else "RGB")
                mode = img.mode
            pixels = np.asarray(img)
    except FileNotFoundError:
        raise InvalidMap(f"the map image {str(path)!r} does not exist", field="image") from None
    except (UnidentifiedImageError, OSError, ValueError) as exc:
        raise InvalidMap(f"cannot read the map image {str(path)!r}: {exc}", field="image") from None
    if mode.startswith("I;16") or pixels.dtype == np.uint16:
        return pixels.astype(float) * (255.0 / 65535.0)
    if mode in ("I", "F"):
        top = float(pixels.max()) if pixels.size else 0.0
        scale = 255.0 / 65535.0 if top > 255 else 1.0
        return pixels.astype(float) * scale
    if pixels.ndim == 3:
        channels = {"LA": 1, "RGB": 3, "RGBA": 3}.get(mode, pixels.shape[2])
        return pixels[:, :, :channels].astype(float).mean(axis=2)
    return pixels.astype(float)


def classify_cells(
    grey: NDArray[np.float64],
    *,
    negate: bool = False,
    free_thresh: float = DEFAULT_FREE_THRESH,
    occupied_thresh: float = DEFAULT_OCCUPIED_THRESH,
    mode: Mode = "trinary",
) -> NDArray[np.int8]:
    """Classify grey values as map_server does (free 0, occupied 100, unknown -1).

    trinary and scale: ``p = (255 - g) / 255`` (``p = g / 255`` with ``negate``); free if
    ``p < free_thresh``, occupied if ``p > occupied_thresh``, unknown otherwise (scale's
    intermediate values are neither free nor occupied, so both modes give the same floor).
    raw: the value is the occupancy in percent (0..100; anything above is unknown), free
    if ``value / 100 < free_thresh``.
    """
    _check_thresholds(free_thresh, occupied_thresh)
    grey = np.asarray(grey, dtype=float)
    if negate:
        grey = 255.0 - grey
    out = np.full(grey.shape, CellClass.UNKNOWN, dtype=np.int8)
    if mode == "raw":
        known = grey <= 100.0
        p = grey / 100.0
        out[known & (p < free_thresh)] = CellClass.FREE
        out[known & (p > occupied_thresh)] = CellClass.OCCUPIED
        return out
    p = (255.0 - grey) / 255.0
    out[p < free_thresh] = CellClass.FREE
    out[p > occupied_thresh] = CellClass.OCCUPIED
    return out


def load_map(
    yaml_path: str | Path,
    *,
    free_thresh: float | None = None,
    occupied_thresh: float | None = None,
) -> OccupancyGrid:
    """Read a map_server map (YAML and image) and classify its cells.

    Parameters
    ----------
    yaml_path
        The map's YAML file.
    free_thresh, occupied_thresh
        Override the YAML's thresholds.

    Raises
    ------
    InvalidMap
    """
    meta = read_map_yaml(yaml_path)
    grey = _read_image(meta.image)
    if grey.ndim != 2 or min(grey.shape) < 1:
        raise InvalidMap(f"the map image {meta.image.name!r} has no pixels", field="image")
    cells = classify_cells(
        grey,
        negate=meta.negate,
        free_thresh=meta.free_thresh if free_thresh is None else free_thresh,
        occupied_thresh=meta.occupied_thresh if occupied_thresh is None else occupied_thresh,
        mode=meta.mode,
    )
    return OccupancyGrid(cells, meta.resolution, meta.origin)


def _component(
    grid: OccupancyGrid, seed_point: Sequence[float] | None
) -> tuple[NDArray[np.bool_], int]:
    """Mask of the chosen free component, and the number of free components."""
    from skimage import measure

    labels, count = measure.label(grid.free, connectivity=1, return_num=True)
    if count == 0:
        raise InvalidMap("the map has no free cell (check negate and the thresholds)", components=0)
    if seed_point is not None:
        row, col = grid.to_cell(seed_point)
        h, w = labels.shape
        if not (0 <= row < h and 0 <= col < w):
            raise InvalidMap(
                f"the seed point {list(seed_point)} lies outside the map (cell row {row}, "
                f"col {col} of a {h}x{w} image)",
                seed_point=list(seed_point),
            )
        label = int(labels[row, col])
        if label == 0:
            what = {CellClass.OCCUPIED: "occupied", CellClass.UNKNOWN: "unknown"}[
                int(grid.cells[row, col])
            ]
            raise InvalidMap(
                f"the seed point {list(seed_point)} is in an {what} cell (row {row}, col {col}),"
                " not in free space",
                seed_point=list(seed_point),
            )
    else:
        sizes = np.bincount(labels.ravel())
        sizes[0] = 0
        label = int(np.argmax(sizes))
    return labels == label, int(count)


def _outline(grid: OccupancyGrid, mask: NDArray[np.bool_]) -> shapely.Polygon:
    """The component's outline (marching squares at 0.5), in metres, holes as holes."""
    from scipy import ndimage
    from skimage import measure

    (rows, cols) = ndimage.find_objects(mask.astype(np.int8))[0]
    r0, c0 = rows.start - 1, cols.start - 1
    # padded by one empty cell all round: every contour is closed
    window = np.pad(mask[rows, cols], 1).astype(np.float64)
    contours = measure.find_contours(window, 0.5, fully_connected="low")
    binary = window > 0.5
    saddles = (binary[:-1, :-1] == binary[1:, 1:]) & (binary[:-1, 1:] == binary[1:, :-1])
    saddles &= binary[:-1, :-1] != binary[:-1, 1:]
    rings = []
    for contour in contours:
        if len(contour) < 4:
            continue
        stairs = _staircase(contour, saddles)
        xy = grid.to_world(stairs[:, 0] + r0, stairs[:, 1] + c0)
        rings.append(shapely.LinearRing(xy))
    if not rings:
        raise InvalidMap("the chosen free component has no outline")
    areas = [shapely.Polygon(r).area for r in rings]
    outer = int(np.argmax(areas))
    holes = [r for k, r in enumerate(rings) if k != outer]
    return shapely.Polygon(rings[outer], holes)


def _staircase(contour: NDArray[np.float64], saddles: NDArray[np.bool_]) -> NDArray[np.float64]:
    """The cell-edge outline from a marching-squares contour at 0.5 of a binary mask.

    Marching squares at 0.5 on 0/1 data puts each point at the middle of a unit cell edge
    and cuts every corner of the free cells by half a cell. Putting the cell corner back
    between two consecutive points on perpendicular edges gives the exact boundary of the
    union of the free cells, so that simplification keeps the true corners of walls on the
    grid (an L-room comes back with its 6 corners, not 6 chamfers). At a saddle (two free
    cells touching only at a corner, in different 4-connected parts of the outline) the
    chamfer stays: the exact boundary would touch itself there.

    ``contour`` is closed (first point repeated), in (row, col) cell-centre coordinates.
    """
    p, q = contour[:-1], contour[1:]
    p_on_row_edge = np.isclose(p[:, 0] % 1.0, 0.5)  # p on a horizontal cell edge
    q_on_row_edge = np.isclose(q[:, 0] % 1.0, 0.5)
    turn = p_on_row_edge != q_on_row_edge
    corner = np.where(
        p_on_row_edge[:, None],
        np.column_stack([p[:, 0], q[:, 1]]),
        np.column_stack([q[:, 0], p[:, 1]]),
    )
    at = np.floor(corner).astype(np.int64)
    h, w = saddles.shape
    inside = (at[:, 0] >= 0) & (at[:, 0] < h) & (at[:, 1] >= 0) & (at[:, 1] < w)
    saddle = np.zeros(len(p), dtype=bool)
    saddle[inside] = saddles[at[inside, 0], at[inside, 1]]
    turn &= ~saddle
    out = np.empty((len(p) + int(turn.sum()), 2))
    # each point p[k] is followed by its corner when segment k turns
    slots = np.arange(len(p)) + np.concatenate([[0], np.cumsum(turn)[:-1]])
    out[slots] = p
    out[slots[turn] + 1] = corner[turn]
    if turn.any():  # start at a corner: simplification always keeps a ring's first point
        out = np.roll(out, -(int(slots[turn][0]) + 1), axis=0)
    return np.vstack([out, out[:1]])


def free_space_polygon(
    grid: OccupancyGrid,
    *,
    seed_point: Sequence[float] | None = None,
    simplify: float | None = None,
    fill_holes_below: float = 0.0,
) -> ImportedFloor:
    """The free-space component of an occupancy grid as a polygon in metres (issue 18).

    Parameters
    ----------
    grid
        The classified map (:func:`load_map`).
    seed_point
        A map-frame point ``(x, y)`` whose free component is taken; default the largest.
    simplify
        Simplification tolerance in metres; default ``1.5 * resolution``; 0 keeps every
        marching-squares vertex.
    fill_holes_below
        Holes (obstacles inside the free space) with a smaller area (m^2) are dropped.

    Returns
    -------
    ImportedFloor

    Raises
    ------
    InvalidMap
        No free cell, a seed point outside the map or not in free space, bad options.
    """
    tolerance = DEFAULT_SIMPLIFY_CELLS * grid.resolution if simplify is None else float(simplify)
    if not (math.isfinite(tolerance) and tolerance >= 0):
        raise InvalidMap(f"the simplification tolerance must be >= 0, got {simplify}")
    if not (math.isfinite(fill_holes_below) and fill_holes_below >= 0):
        raise InvalidMap(f"fill_holes_below must be >= 0 m^2, got {fill_holes_below}")
    if seed_point is not None and (
        len(seed_point) != 2 or not all(math.isfinite(float(v)) for v in seed_point)
    ):
        raise InvalidMap(f"the seed point must be two finite numbers, got {seed_point}")
    mask, count = _component(grid, seed_point)
    raw = _outline(grid, mask)
    kept = [h for h in raw.interiors if shapely.Polygon(h).area >= fill_holes_below]
    dropped = len(raw.interiors) - len(kept)
    raw = shapely.Polygon(raw.exterior, kept)
    notes: list[str] = []
    if not raw.is_valid:  # marching squares on a 4-connected mask should never do this
        raise InvalidMap(f"the traced outline is invalid: {shapely.is_valid_reason(raw)}")
    polygon, used = raw, tolerance
    for _ in range(MAX_SIMPLIFY_RETRIES + 1):
        if used == 0:
            polygon = raw
            break
        candidate = raw.simplify(used, preserve_topology=True)
        if isinstance(candidate, shapely.Polygon) and candidate.is_valid and not candidate.is_empty:
            polygon = candidate
            break
        notes.append(f"simplification at {used:g} m gave an invalid polygon; halved")
        used /= 2.0
    else:
        polygon, used = raw, 0.0
    polygon = shapely.geometry.polygon.orient(polygon, sign=1.0)
    return ImportedFloor(polygon, used, int(mask.sum()), count, dropped, tuple(notes))


def import_map(
    yaml_path: str | Path,
    *,
    free_thresh: float | None = None,
    occupied_thresh: float | None = None,
    simplify: float | None = None,
    seed_point: Sequence[float] | None = None,
    fill_holes_below: float = 0.0,
) -> ImportedFloor:
    """:func:`load_map` then :func:`free_space_polygon` (``proute import``)."""
    grid = load_map(yaml_path, free_thresh=free_thresh, occupied_thresh=occupied_thresh)
    return free_space_polygon(
        grid, seed_point=seed_point, simplify=simplify, fill_holes_below=fill_holes_below
    )


def rasterize_polygon(
    polygon: shapely.Polygon | Sequence[Sequence[float]],
    resolution: float,
    *,
    margin: float | None = None,
) -> tuple[NDArray[np.uint8], tuple[float, float, float]]:
    """A map_server image of a polygon: a cell is free (254) iff its centre is in it.

    Everything else is occupied (0). Used to make maps from known floors (tests, the
    example map, ``bench/maps.py``).

    Parameters
    ----------
    polygon
        A shapely Polygon (holes are drawn occupied) or an outer ring.
    resolution
        Metres per cell.
    margin
        Occupied border around the polygon's box (metres); default 3 cells.

    Returns
    -------
    image, origin
        ``uint8`` array (row 0 at the top) and the map's ``(x, y, yaw)`` origin.
    """
    poly = polygon if isinstance(polygon, shapely.Polygon) else shapely.Polygon(polygon)
    margin = 3 * resolution if margin is None else margin
    x0, y0, x1, y1 = poly.bounds
    ox, oy = x0 - margin, y0 - margin
    width = math.ceil((x1 + margin - ox) / resolution)
    height = math.ceil((y1 + margin - oy) / resolution)
    if width * height > MAX_CELLS:
        raise InvalidMap(f"a {width}x{height} raster is over {MAX_CELLS} cells")

    def to_rc(ring: shapely.LinearRing) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        xy = np.asarray(ring.coords)
        cols = (xy[:, 0] - ox) / resolution - 0.5
        rows = height - 0.5 - (xy[:, 1] - oy) / resolution
        return rows, cols

    image = np.zeros((height, width), dtype=np.uint8)
    edges = []
    for ring in (poly.exterior, *poly.interiors):
        rows, cols = to_rc(ring)
        edges.append(np.column_stack([rows[:-1], cols[:-1], rows[1:], cols[1:]]))
    _scanline_fill(image, np.vstack(edges), 254)
    return image, (ox, oy, 0.0)


def _scanline_fill(image: NDArray[np.uint8], edges: NDArray[np.float64], value: int) -> None:
    """Set the cells whose centre is inside the rings (even-odd rule, so holes stay out).

    ``edges`` rows are ``(row0, col0, row1, col1)`` in cell-centre coordinates. A scanline
    per row (O(rows x edges) in numpy): skimage.draw.polygon tests every cell of the box
    against every vertex, minutes for a 4000^2 map of a 16000-vertex floor.
    """
    r0, c0, r1, c1 = edges.T
    lo, hi = np.minimum(r0, r1), np.maximum(r0, r1)
    height, width = image.shape
    for row in range(height):
        active = (lo <= row) & (row < hi)  # half-open: a vertex on the line counts once
        if not active.any():
            continue
        a0, a1, b0, b1 = r0[active], c0[active], r1[active], c1[active]
        xs = np.sort(a1 + (row - a0) * (b1 - a1) / (b0 - a0))
        start = np.ceil(xs[0::2]).astype(np.int64).clip(0, width)
        stop = (np.floor(xs[1::2]).astype(np.int64) + 1).clip(0, width)
        for c_start, c_stop in zip(start.tolist(), stop.tolist(), strict=True):
            image[row, c_start:c_stop] = value


def write_map(
    path_stem: str | Path,
    image: NDArray[np.uint8],
    resolution: float,
    origin: Sequence[float],
    *,
    negate: bool = False,
    free_thresh: float = DEFAULT_FREE_THRESH,
    occupied_thresh: float = DEFAULT_OCCUPIED_THRESH,
    image_format: Literal["pgm", "png"] = "pgm",
) -> Path:
    """Write ``STEM.pgm`` (binary P5) or ``STEM.png`` and ``STEM.yaml``; returns the YAML path."""
    stem = Path(path_stem)
    image_path = stem.parent / f"{stem.name}.{image_format}"  # (a stem may hold dots)
    data = np.ascontiguousarray(image, dtype=np.uint8)
    if image_format == "pgm":
        header = f"P5\n{data.shape[1]} {data.shape[0]}\n255\n".encode()
        image_path.write_bytes(header + data.tobytes())
    else:
        from PIL import Image

        Image.fromarray(data).save(image_path)
    x, y = float(origin[0]), float(origin[1])
    yaw = float(origin[2]) if len(origin) > 2 else 0.0
    yaml_path = stem.parent / f"{stem.name}.yaml"
    yaml_path.write_text(
        f"image: {image_path.name}\n"
        f"resolution: {resolution!r}\n"
        f"origin: [{x!r}, {y!r}, {yaw!r}]\n"
        f"negate: {int(negate)}\n"
        f"occupied_thresh: {occupied_thresh!r}\n"
        f"free_thresh: {free_thresh!r}\n"
    )
    return yaml_path
