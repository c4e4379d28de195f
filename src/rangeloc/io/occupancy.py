"""ROS map_server occupancy grids: reading them and turning them into workspaces.

The map format
--------------
A map is a YAML file beside an image (PGM, PNG, ...)::

    image: willow.pgm          # relative to the YAML file (or absolute)
    resolution: 0.1            # metres per cell (pixel), > 0
    origin: [x, y, yaw]        # pose of the lower-left pixel's lower-left corner, metres and radians
    negate: 0                  # 0/1 (or false/true)
    occupied_thresh: 0.65      # in [0, 1]
    free_thresh: 0.196         # in [0, 1], < occupied_thresh
    mode: trinary              # optional: trinary (default), scale or raw

Image row 0 is the *top* of the map.  Cell (row r, column c) of an H-row
image covers, in the **grid frame** (x right along image columns, y up,
origin at the lower-left corner of the image, metres), the square
``[c, c + 1] x [H - r - 1, H - r]`` times ``resolution``.  The **map frame**
(the frame of every coordinate rangeloc returns) is the grid frame rotated
by ``yaw`` (counter-clockwise, about the grid frame's origin) and moved to
``(x, y)``::

    map = (x, y) + R(yaw) @ grid

Classification (the ROS 1 map_server rule)
------------------------------------------
For each pixel, v is the mean of its channels (0..255, see *alpha* below)
and the occupancy is ``p = (255 - v) / 255``, or ``p = v / 255`` when
``negate`` is set (so by default dark is occupied).  Then

* ``p > occupied_thresh``: occupied (a value exactly at the threshold is *not* occupied);
* ``p < free_thresh``: free (a value exactly at the threshold is *not* free);
* otherwise unknown.

``mode`` changes only what the non-free, non-occupied cells are called in the
:class:`OccupancyGrid` values (ROS's int8 convention: 0 free, 100 occupied,
-1 unknown; ``scale`` maps unknown cells to 1..99 by p), except for:

* ``raw``: the (negated, if ``negate``) channel mean *is* the occupancy in
  percent, as ROS 1 copies it into the grid; a value above 100 (e.g. 255,
  which is -1 as int8) is unknown, and the thresholds apply to ``value / 100``.
* alpha: in ``trinary`` mode the alpha channel is averaged in with the colour
  channels, as ROS 1 map_server and Nav2 do ("to preserve existing
  behaviour"); in ``scale`` mode a pixel that is not fully opaque is unknown
  and only the colour channels are averaged; ``raw`` ignores alpha.

For rangeloc, free cells are free space; occupied and unknown cells are
obstacles (a robot is never assumed to see through unexplored space).

Conversion
----------
:func:`grid_to_geometry`

1. keeps the chosen free regions: 4-connected sets of free cells (a robot
   cannot pass between two diagonal cells), the largest, all, or the one
   around a point;
2. drops speckles: holes (8-connected non-free islands) and, with
   ``keep="all"``, regions whose area is under ``min_area`` are filled or
   removed on the raster, so the raster stays the exact reference of what
   is traced;
3. traces the boundary with marching squares at level 1/2
   (``skimage.measure.find_contours`` on the padded mask): vertices at the
   midpoints of the cell edges between kept and other cells, corners cut by
   at most 0.35 cell, no free cell centre cut out, no two rings touching;
4. simplifies with GEOS's topology-preserving Douglas-Peucker at
   ``tolerance`` metres, re-validating the result; a ring that would
   collapse (a one-cell-wide wall is within half a cell of its centre line)
   or fall under ``min_area`` is simplified less instead of being lost;
5. maps the result to the map frame and measures its fidelity (IoU on the
   grid, vertex and wall deviations from the cell edges).

:func:`convert_occupancy` adds a cache keyed by the content of the YAML and
image files and the options (in-process LRU and an on-disk directory, see
:func:`cache_dir`).
"""

from __future__ import annotations

import base64
import hashlib
import json
import math
import os
import struct
import threading
import time
from collections import OrderedDict
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Union

import numpy as np
import shapely
from shapely import affinity
from shapely.errors import GEOSException
from shapely.geometry import MultiPolygon, Polygon

from .. import tolerance as tol
from ..errors import MapError
from ..workspace import Workspace
from .limits import DEFAULT_LIMITS, ReadLimits, decode_text, describe, parse_yaml, read_bytes

#: ROS OccupancyGrid cell values.
FREE, OCCUPIED, UNKNOWN = 0, 100, -1

MODES = ("trinary", "scale", "raw")

#: Default simplification tolerance, in cells.
DEFAULT_TOLERANCE_CELLS = 0.5
#: Default minimum area of a kept region or hole, in cells (squared resolution).
DEFAULT_MIN_AREA_CELLS = 4.0

#: Bump when the conversion changes, so that cached results of older code are not used.
CACHE_FORMAT = 1
#: Environment variable naming the on-disk cache directory (empty: no on-disk cache).
CACHE_ENV = "RANGELOC_CACHE_DIR"
#: Entries kept on disk; the least recently written beyond this are removed.
CACHE_MAX_ENTRIES = 64

Keep = Union[str, tuple[float, float]]


# ----------------------------------------------------------------------
# metadata
@dataclass(frozen=True)
class MapMetadata:
    """The fields of a map_server YAML file, validated.

    Attributes
    ----------
    image : Path
        The image file, resolved against the YAML file's directory.
    resolution : float
        Cell size, metres per cell (> 0).
    origin : tuple of float
        ``(x, y, yaw)``: map-frame pose of the lower-left corner of the image,
        metres and radians (yaw counter-clockwise).
    negate : bool
        Whether white means occupied.
    occupied_thresh, free_thresh : float
        Occupancy thresholds in [0, 1], ``free_thresh < occupied_thresh``.
    mode : str
        ``"trinary"``, ``"scale"`` or ``"raw"``.
    source : str
        The YAML file's name, for messages.

    Raises
    ------
    MapError
        On any invalid field (one line naming the file and the field).
    """

    image: Path
    resolution: float
    origin: tuple[float, float, float]
    negate: bool = False
    occupied_thresh: float = 0.65
    free_thresh: float = 0.196
    mode: str = "trinary"
    source: str = field(default="map", compare=False)

    def __post_init__(self) -> None:
        src = self.source
        res = _number(self.resolution, src, "resolution")
        if not res > 0:
            raise MapError(f"{src}: resolution must be a positive number of metres per cell, got {self.resolution!r}")
        object.__setattr__(self, "resolution", res)
        origin = self.origin
        if not isinstance(origin, (list, tuple)) or len(origin) != 3:
            raise MapError(f"{src}: origin must be a list [x, y, yaw] of three numbers, got {describe(origin)}")
        object.__setattr__(self, "origin", tuple(_number(v, src, f"origin[{k}]") for k, v in enumerate(origin)))
        negate = self.negate
        if isinstance(negate, bool):
            pass
        elif isinstance(negate, (int, float)) and negate in (0, 1):
            negate = bool(negate)
        else:
            raise MapError(f"{src}: negate must be 0 or 1 (or false/true), got {describe(negate)}")
        object.__setattr__(self, "negate", negate)
        occ = _number(self.occupied_thresh, src, "occupied_thresh")
        free = _number(self.free_thresh, src, "free_thresh")
        for name, v in (("occupied_thresh", occ), ("free_thresh", free)):
            if not 0.0 <= v <= 1.0:
                raise MapError(f"{src}: {name} must be in [0, 1], got {v!r}")
        if not free < occ:
            raise MapError(
                f"{src}: free_thresh ({free!r}) must be less than occupied_thresh ({occ!r})"
            )
        object.__setattr__(self, "occupied_thresh", occ)
        object.__setattr__(self, "free_thresh", free)
        mode = self.mode
        if not isinstance(mode, str) or mode.strip().lower() not in MODES:
            raise MapError(f"{src}: unknown mode {describe(mode)}; expected one of {', '.join(MODES)}")
        object.__setattr__(self, "mode", mode.strip().lower())
        object.__setattr__(self, "image", Path(self.image))

    @property
    def transform(self) -> np.ndarray:
        """The grid-cell to map affine map as a 3x3 matrix.

        Grid-cell coordinates are in cells (x along columns, y up from the
        image's bottom edge); ``map = T @ [gx, gy, 1]`` is in metres.
        """
        x0, y0, yaw = self.origin
        c, s = math.cos(yaw), math.sin(yaw)
        r = self.resolution
        return np.array([[r * c, -r * s, x0], [r * s, r * c, y0], [0.0, 0.0, 1.0]])


def _number(value: Any, src: str, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise MapError(f"{src}: {name} must be a number, got {describe(value)}")
    value = float(value)
    if not math.isfinite(value):
        raise MapError(f"{src}: {name} must be finite, got {value!r}")
    return value


_REQUIRED = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh")


def parse_map_yaml(text: str, path: str | Path, limits: ReadLimits = DEFAULT_LIMITS) -> MapMetadata:
    """Metadata from the text of a map_server YAML file at ``path``.

    ``image`` is resolved against ``path``'s directory.  All of ``image``,
    ``resolution``, ``origin``, ``negate``, ``occupied_thresh`` and
    ``free_thresh`` are required (as ROS 1 map_server requires them);
    ``mode`` is optional; other keys are ignored.
    """
    path = Path(path)
    src = str(path)
    data = parse_yaml(text, src, MapError, limits)
    if not isinstance(data, dict):
        raise MapError(f"{src}: expected a YAML mapping with the map_server keys ({', '.join(_REQUIRED)})")
    missing = [k for k in _REQUIRED if k not in data]
    if missing:
        raise MapError(f"{src}: missing key{'s' if len(missing) > 1 else ''} {', '.join(missing)}")
    image = data["image"]
    if not isinstance(image, str) or not image.strip():
        raise MapError(f"{src}: image must be a file name, got {describe(image)}")
    return MapMetadata(
        image=path.parent / image.strip(),
        resolution=data["resolution"],
        origin=data["origin"],
        negate=data["negate"],
        occupied_thresh=data["occupied_thresh"],
        free_thresh=data["free_thresh"],
        mode="trinary" if data.get("mode") is None else data["mode"],
        source=src,
    )


def read_map_yaml(path: str | Path, limits: ReadLimits = DEFAULT_LIMITS) -> MapMetadata:
    """Read and validate a map_server YAML file (see :func:`parse_map_yaml`)."""
    path = Path(path)
    src = str(path)
    return parse_map_yaml(decode_text(read_bytes(path, src, "", limits, MapError), src, "YAML file", MapError), path, limits)


# ----------------------------------------------------------------------
# the grid
@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """A classified occupancy grid.

    Attributes
    ----------
    meta : MapMetadata
    data : numpy.ndarray
        int8, shape (H, W), image row order (row 0 = top of the map):
        0 free, 100 occupied, -1 unknown, 1..99 in ``scale`` mode, 0..100 in
        ``raw`` mode.
    free : numpy.ndarray
        bool, shape (H, W): the free cells (see the module doc for the rule).
    """

    meta: MapMetadata
    data: np.ndarray
    free: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        """(rows H, columns W)."""
        return self.free.shape  # type: ignore[return-value]

    def cell_centers(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Map-frame centres (metres, shape (..., 2)) of cells given by image row and column."""
        H = self.shape[0]
        g = np.stack([np.asarray(cols, float) + 0.5, H - np.asarray(rows, float) - 0.5], axis=-1)
        return _apply(self.meta.transform, g)

    def cell_of(self, x: float, y: float) -> tuple[int, int] | None:
        """Image (row, column) of the cell containing map point (x, y) metres, or None outside."""
        gx, gy = _apply(np.linalg.inv(self.meta.transform), np.array([x, y], float))
        H, W = self.shape
        c, r = math.floor(gx), H - 1 - math.floor(gy)
        if 0 <= r < H and 0 <= c < W:
            return r, c
        return None


def _apply(T: np.ndarray, pts: np.ndarray) -> np.ndarray:
    pts = np.asarray(pts, float)
    return pts @ T[:2, :2].T + T[:2, 2]


def decode_image(data: bytes, name: str, limits: ReadLimits = DEFAULT_LIMITS) -> tuple[np.ndarray, np.ndarray | None]:
    """Colour channels (float, shape (H, W, C), 0..255) and alpha (or None) of an image file's bytes.

    The size the header declares is checked against ``limits.max_pixels``
    before any pixel is decoded.  Pillow's own warnings (its decompression
    bomb warning, malformed metadata) are not passed on: the checks here
    come first, and a corrupt image is an error of its own.
    """
    import io
    import warnings

    from PIL import Image, UnidentifiedImageError

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return _decode_image(io.BytesIO(data), name, limits, Image)
    except MapError:
        raise
    except UnidentifiedImageError:
        raise MapError(f"{name}: not an image file that can be read (corrupt or unknown format)") from None
    except Image.DecompressionBombError:  # Pillow's own bound, checked when it opens the file
        raise MapError(f"{name}: the image declares over {Image.MAX_IMAGE_PIXELS:,} pixels, over the limit of "
                       f"{limits.max_pixels:,} pixels an occupancy grid may have") from None
    except (OSError, ValueError, SyntaxError, EOFError, MemoryError, struct.error, IndexError, TypeError, ZeroDivisionError) as exc:
        # Pillow's decoders fail on truncated or corrupt data in many ways.
        raise MapError(f"{name}: corrupt image: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from None


def _decode_image(stream, name: str, limits: ReadLimits, Image) -> tuple[np.ndarray, np.ndarray | None]:
    with Image.open(stream) as im:
        w, h = im.size
        if w * h > limits.max_pixels:
            raise MapError(
                f"{name}: the image declares {w} x {h} = {w * h:,} pixels, over the limit of "
                f"{limits.max_pixels:,} pixels an occupancy grid may have"
            )
        if im.mode not in ("1", "L", "LA", "P", "PA", "RGB", "RGBA"):
            raise MapError(f"{name}: unsupported image mode {im.mode} (expected 8-bit grey or colour, optionally with alpha)")
        im.load()
        mode = im.mode
        if mode == "P":
            im = im.convert("RGBA" if "transparency" in im.info else "RGB")
        elif mode == "PA":
            im = im.convert("RGBA")
        elif mode == "1":
            im = im.convert("L")
        mode = im.mode
        if mode not in ("L", "LA", "RGB", "RGBA"):
            raise MapError(f"{name}: unsupported image mode {mode} (expected 8-bit grey or colour, optionally with alpha)")
        arr = np.asarray(im)
    if arr.ndim == 2:
        arr = arr[:, :, None]
    has_alpha = mode in ("LA", "RGBA")
    colour = arr[:, :, :-1] if has_alpha else arr
    alpha = arr[:, :, -1] if has_alpha else None
    if colour.shape[0] == 0 or colour.shape[1] == 0:
        raise MapError(f"{name}: the image is empty (0 pixels)")
    return colour.astype(np.float64), alpha


def classify(colour: np.ndarray, alpha: np.ndarray | None, meta: MapMetadata) -> tuple[np.ndarray, np.ndarray]:
    """ROS cell values (int8) and the free mask of decoded pixels (see the module doc)."""
    occ_t, free_t = meta.occupied_thresh, meta.free_thresh
    if meta.mode == "trinary" and alpha is not None:
        # ROS 1 map_server and Nav2 average alpha in with the colours in trinary mode.
        v = (colour.sum(axis=2) + alpha) / (colour.shape[2] + 1)
    else:
        v = colour.mean(axis=2)
    if meta.negate:
        v = 255.0 - v
    data = np.empty(v.shape, np.int8)
    if meta.mode == "raw":
        value = np.floor(v)  # ROS 1 truncates the channel mean into the int8 cell
        known = value <= 100
        p = value / 100.0
        free = known & (p < free_t)
        data[:] = UNKNOWN
        data[known] = value[known].astype(np.int8)
        return data, free
    p = (255.0 - v) / 255.0
    occupied = p > occ_t
    free = p < free_t
    data[:] = UNKNOWN
    if meta.mode == "scale":
        middle = ~occupied & ~free
        data[middle] = (1 + 98 * (p[middle] - free_t) / (occ_t - free_t)).astype(np.int8)
        if alpha is not None:
            opaque = alpha == 255
            free &= opaque
            occupied &= opaque
            data[~opaque] = UNKNOWN
    data[occupied] = OCCUPIED
    data[free] = FREE
    return data, free


def read_occupancy(path: str | Path, limits: ReadLimits = DEFAULT_LIMITS) -> OccupancyGrid:
    """Read a map_server YAML file and its image into a classified :class:`OccupancyGrid`."""
    meta, _, image_bytes = _read_files(Path(path), limits)
    return _grid_from_bytes(meta, image_bytes, limits)


def _read_files(path: Path, limits: ReadLimits) -> tuple[MapMetadata, bytes, bytes]:
    src = str(path)
    yaml_bytes = read_bytes(path, src, "", limits, MapError)
    meta = parse_map_yaml(decode_text(yaml_bytes, src, "YAML file", MapError), path, limits)
    image_bytes = read_bytes(meta.image, src, "image: ", limits, MapError)
    return meta, yaml_bytes, image_bytes


def _grid_from_bytes(meta: MapMetadata, image_bytes: bytes, limits: ReadLimits = DEFAULT_LIMITS) -> OccupancyGrid:
    colour, alpha = decode_image(image_bytes, f"{meta.source}: image {meta.image.name}", limits)
    _check_extent(meta, colour.shape[0], colour.shape[1])
    data, free = classify(colour, alpha, meta)
    return OccupancyGrid(meta, data, free)


def _check_extent(meta: MapMetadata, H: int, W: int) -> None:
    """Refuse a grid whose corners lie beyond the coordinates the solver's tolerances hold for."""
    x0, y0, _ = meta.origin
    size = meta.resolution * math.hypot(H, W)
    if not size >= tol.MIN_MAP_SIZE:
        raise MapError(
            f"{meta.source}: the grid ({W} x {H} cells of {meta.resolution:g} m) is {size:.3g} m across, below the "
            f"{tol.MIN_MAP_SIZE:g} m the solver's tolerances hold for"
        )
    reach = max(abs(x0), abs(y0)) + size
    if not reach <= tol.max_coordinate(size):
        raise MapError(
            f"{meta.source}: the grid ({W} x {H} cells of {meta.resolution:g} m from origin ({x0:g}, {y0:g})) "
            f"reaches {reach:.3g} m from (0, 0), beyond the {tol.max_coordinate(size):.3g} m the solver's tolerances "
            "hold for in a map this size; move the origin nearer (0, 0)"
        )


# ----------------------------------------------------------------------
# conversion
@dataclass(frozen=True)
class ConversionStats:
    """Size and fidelity figures of a converted map.

    Lengths in metres, areas in square metres, in the map frame.

    Attributes
    ----------
    source : str
        The YAML file.
    width, height : int
        Grid size in cells.
    resolution : float
        Metres per cell.
    tolerance, min_area : float
        The options used (metres, square metres).
    keep : str
        ``"largest"``, ``"all"`` or ``"x,y"``.
    free_cells, kept_cells : int
        Free cells in the grid, and in the kept regions.
    polygons, holes, edges : int
        Size of the result (edges = vertices, rings closed implicitly).
    area : float
        Area of the result.
    dropped_holes, dropped_regions : int
        Holes filled and free regions dropped for being under ``min_area``
        (with ``keep="all"``; other choices keep one region).
    iou : float
        Intersection over union of the cells whose centre the result
        contains and the free cells of the kept regions.
    max_vertex_deviation : float
        Largest distance from a vertex of the result to the cell-edge
        boundary of the kept regions (after filling speckle holes).
    hausdorff : float
        Symmetric Hausdorff distance between the result's boundary (sampled
        every quarter cell) and that cell-edge boundary (sampled every half
        cell): how far the simplified walls are from the pixel walls.
    seconds : float
        Time the conversion took (when it was done, if it came from the cache).
    cached : bool
        Whether the result came from a cache.
    """

    source: str
    width: int
    height: int
    resolution: float
    tolerance: float
    min_area: float
    keep: str
    free_cells: int
    kept_cells: int
    polygons: int
    holes: int
    edges: int
    area: float
    dropped_holes: int
    dropped_regions: int
    iou: float
    max_vertex_deviation: float
    hausdorff: float
    seconds: float
    cached: bool = False

    def to_dict(self) -> dict:
        return asdict(self)


def _options(meta: MapMetadata, tolerance: float | None, min_area: float | None, keep: Keep) -> tuple[float, float, Keep]:
    src = meta.source
    res = meta.resolution
    if tolerance is None:
        tolerance = DEFAULT_TOLERANCE_CELLS * res
    else:
        tolerance = _number(tolerance, src, "tolerance")
        if tolerance < 0:
            raise MapError(f"{src}: tolerance must be >= 0 metres, got {tolerance!r}")
    if min_area is None:
        min_area = DEFAULT_MIN_AREA_CELLS * res * res
    else:
        min_area = _number(min_area, src, "min_area")
        if min_area < 0:
            raise MapError(f"{src}: min_area must be >= 0 square metres, got {min_area!r}")
    if isinstance(keep, str):
        k = keep.strip().lower()
        if k not in ("largest", "all"):
            raise MapError(f"{src}: keep must be 'largest', 'all' or a point (x, y), got {describe(keep)}")
        keep = k
    else:
        try:
            x, y = keep  # type: ignore[misc]
        except (TypeError, ValueError):
            raise MapError(f"{src}: keep must be 'largest', 'all' or a point (x, y), got {describe(keep)}") from None
        keep = (_number(x, src, "keep x"), _number(y, src, "keep y"))
    return tolerance, min_area, keep


def _keep_label(keep: Keep) -> str:
    return keep if isinstance(keep, str) else f"{keep[0]!r},{keep[1]!r}"


def grid_to_geometry(
    grid: OccupancyGrid,
    tolerance: float | None = None,
    min_area: float | None = None,
    keep: Keep = "largest",
) -> tuple[Polygon | MultiPolygon, ConversionStats]:
    """Turn the free cells of an occupancy grid into a valid polygonal workspace geometry.

    Parameters
    ----------
    grid : OccupancyGrid
    tolerance : float, optional
        Simplification tolerance, metres (default half a cell).  0 keeps the
        marching-squares boundary as traced.
    min_area : float, optional
        Holes and (with ``keep="all"``) free regions smaller than this,
        square metres, are dropped (default 4 cells).
    keep : {"largest", "all"} or (x, y)
        Which free regions (4-connected sets of free cells) to keep: the
        largest one, all of them, or the one containing map point (x, y)
        metres.

    Returns
    -------
    geometry : Polygon or MultiPolygon
        Valid, map frame (metres), exteriors counter-clockwise, holes clockwise.
    stats : ConversionStats

    Raises
    ------
    MapError
        No free cell, no region of at least ``min_area``, or a ``keep``
        point outside the free cells.
    """
    t0 = time.perf_counter()
    meta = grid.meta
    src = meta.source
    tolerance, min_area, keep = _options(meta, tolerance, min_area, keep)
    from skimage import measure  # image libraries stay in this module

    free = grid.free
    H, W = free.shape
    res = meta.resolution
    n_free = int(free.sum())
    if n_free == 0:
        raise MapError(f"{src}: the map has no free cell (free_thresh {meta.free_thresh!r}, mode {meta.mode})")
    # A hair above min_area in cells, so that rounding in the transform to metres
    # cannot bring a kept ring's area under min_area.
    min_cells = min_area / (res * res) * (1 + 1e-9)

    # Regions: 4-connected free cells (a robot cannot slip between diagonal cells).
    labels, n = measure.label(free, connectivity=1, return_num=True)
    sizes = np.bincount(labels.ravel(), minlength=n + 1)
    sizes[0] = 0
    dropped_regions = 0
    if keep == "largest":
        kept = labels == int(np.argmax(sizes))
    elif keep == "all":
        # Raster pre-filter of obvious slivers (a region's traced area is below its cell count).
        big = sizes >= min_cells
        big[0] = False
        dropped_regions = int(n - big.sum())
        kept = big[labels]
        if not kept.any():
            raise MapError(f"{src}: no free region of at least min_area {min_area:.6g} m^2 (largest: {sizes.max() * res * res:.6g} m^2)")
    else:
        cell = grid.cell_of(*keep)
        if cell is None:
            raise MapError(f"{src}: keep point ({keep[0]:.6g}, {keep[1]:.6g}) is outside the map")
        if not free[cell]:
            raise MapError(
                f"{src}: keep point ({keep[0]:.6g}, {keep[1]:.6g}) is not in a free cell "
                f"(row {cell[0]}, column {cell[1]} is {_cell_kind(int(grid.data[cell]))})"
            )
        kept = labels == labels[cell]
    kept_cells = int(kept.sum())

    # Speckle holes: 8-connected non-kept cells enclosed by kept cells, filled on the
    # raster when their cell count is already below min_area (their traced area is
    # smaller).  Only for one kept region: it is 4-connected, so such a component
    # encloses no kept cell; with several regions a small obstacle ring may enclose a
    # whole region, and the traced-area test below handles that case.
    filled = kept.copy()
    n_filled = 0
    if min_cells > 0 and keep != "all":
        outside = np.pad(~kept, 1, constant_values=True)
        hl, hn = measure.label(outside, connectivity=2, return_num=True)
        hsizes = np.bincount(hl.ravel(), minlength=hn + 1)
        small = hsizes < min_cells
        small[0] = False
        small[hl[0, 0]] = False  # the component around the map is not a hole
        filled |= small[hl][1:-1, 1:-1]
        n_filled = int(small.sum())

    polys = _trace(filled, measure)
    # Holes and regions that the raster filter let through but whose traced area is still
    # under min_area: drop them on the raster too (so the raster stays the exact reference
    # of what is traced) and trace again.
    drop_holes, drop_shells = _small_rings(polys, min_cells)
    if drop_holes or drop_shells:
        filled = _apply_drops(filled, drop_holes, drop_shells)
        polys = _trace(filled, measure)
    n_filled += len(drop_holes)
    dropped_regions += len(drop_shells)
    if not polys:
        raise MapError(
            f"{src}: no free region of at least min_area {min_area:.6g} m^2"
            + ("" if keep == "all" else f" (the kept region has {kept_cells * res * res:.6g} m^2)")
        )
    geom_cells = _simplify(polys, tolerance / res, min_cells)
    geom_cells = shapely.orient_polygons(geom_cells)

    T = meta.transform
    geom = affinity.affine_transform(geom_cells, [T[0, 0], T[0, 1], T[1, 0], T[1, 1], T[0, 2], T[1, 2]])
    geom = _polygonal(geom, src, "the transform to the map frame")

    # Fidelity, measured on the result itself (mapped back to cells).
    Ti = np.linalg.inv(T)
    back = affinity.affine_transform(geom, [Ti[0, 0], Ti[0, 1], Ti[1, 0], Ti[1, 1], Ti[0, 2], Ti[1, 2]])
    vdev, hausdorff = _deviations(back, filled, tolerance / res + 1.0)
    iou = _iou(geom, grid, kept)
    polys = list(geom.geoms) if isinstance(geom, MultiPolygon) else [geom]
    stats = ConversionStats(
        source=src,
        width=W,
        height=H,
        resolution=res,
        tolerance=tolerance,
        min_area=min_area,
        keep=_keep_label(keep),
        free_cells=n_free,
        kept_cells=kept_cells,
        polygons=len(polys),
        holes=sum(len(p.interiors) for p in polys),
        edges=int(sum(len(p.exterior.coords) - 1 + sum(len(h.coords) - 1 for h in p.interiors) for p in polys)),
        area=float(geom.area),
        dropped_holes=n_filled,
        dropped_regions=dropped_regions,
        iou=iou,
        max_vertex_deviation=vdev * res,
        hausdorff=hausdorff * res,
        seconds=time.perf_counter() - t0,
    )
    return geom, stats


def _cell_kind(value: int) -> str:
    return "occupied" if value == OCCUPIED else "unknown" if value == UNKNOWN else f"not free (value {value})"


def _trace(mask: np.ndarray, measure) -> list[Polygon]:
    """Marching-squares boundary of a cell mask, in grid-cell coordinates, one Polygon per region.

    The mask is padded with non-free cells so every contour closes.  With
    ``fully_connected="low"`` non-free cells are 8-connected and free cells
    4-connected, matching the region labelling; contours never touch.
    """
    H = mask.shape[0]
    contours = measure.find_contours(np.pad(mask, 1).astype(np.uint8), 0.5, fully_connected="low")
    shells, holes = [], []
    for c in contours:
        # (row, col) of the padded array -> grid cells: x = col - 1 + 1/2, y = H - (row - 1) - 1/2.
        ring = np.column_stack([c[:, 1] - 0.5, (H + 0.5) - c[:, 0]])
        keep = np.ones(len(ring), bool)
        keep[1:] = np.any(ring[1:] != ring[:-1], axis=1)  # no repeated points
        ring = ring[keep]
        if len(ring) < 4:
            continue
        x, y = ring[:, 0], ring[:, 1]
        signed = 0.5 * float(np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]))
        # skimage keeps low values (non-free) on the left: free regions wind clockwise
        # in this y-up frame, holes (non-free islands) counter-clockwise.
        (shells if signed < 0 else holes).append(ring)
    if not shells:
        return []
    if len(shells) == 1:
        return [Polygon(shells[0], holes)]
    # Each hole belongs to the smallest shell around it (shells nest inside holes).
    shell_polys = np.array([Polygon(r) for r in shells], dtype=object)
    owner = np.full(len(holes), -1)
    if holes:
        probe = shapely.points(np.array([h[0] for h in holes]))
        tree = shapely.STRtree(shell_polys)
        hi, si = tree.query(probe, predicate="within")
        area = shapely.area(shell_polys)
        order = np.lexsort((area[si], hi))
        hi, si = hi[order], si[order]
        first = np.ones(len(hi), bool)
        first[1:] = hi[1:] != hi[:-1]
        owner[hi[first]] = si[first]
    by_shell: list[list[np.ndarray]] = [[] for _ in shells]
    for h, k in enumerate(owner.tolist()):
        by_shell[k].append(holes[h])
    return [Polygon(s, hs) for s, hs in zip(shells, by_shell)]


def _small_rings(polys: list[Polygon], min_cells: float) -> tuple[list[Polygon], list[Polygon]]:
    """Traced holes under ``min_cells``, and regions whose area net of their kept holes is."""
    drop_holes, drop_shells = [], []
    for p in polys:
        small = [Polygon(h) for h in p.interiors]
        small = [h for h in small if h.area < min_cells]
        drop_holes += small
        net = Polygon(p.exterior).area - sum(Polygon(h).area for h in p.interiors if Polygon(h).area >= min_cells)
        if net < min_cells:
            drop_shells.append(Polygon(p.exterior))
    return drop_holes, drop_shells


def _apply_drops(mask: np.ndarray, holes: list[Polygon], shells: list[Polygon]) -> np.ndarray:
    """Fill dropped holes and clear dropped regions on the raster.

    Dropping a ring decides everything inside it (a filled hole takes any island
    in it along), so rings nested in another dropped ring are not applied.
    """
    mask = mask.copy()
    H = mask.shape[0]
    rings = holes + shells
    values = [True] * len(holes) + [False] * len(shells)
    polys = np.array(rings, dtype=object)
    probes = shapely.points([shapely.get_coordinates(r.exterior)[0] for r in rings])
    inner, outer = shapely.STRtree(polys).query(probes, predicate="within")
    nested = np.zeros(len(rings), bool)
    nested[inner[inner != outer]] = True
    for k in np.flatnonzero(~nested):
        poly = rings[k]
        x0, y0, x1, y1 = poly.bounds
        c0, c1 = max(0, int(math.floor(x0))), min(mask.shape[1], int(math.ceil(x1)))
        r0, r1 = max(0, int(math.floor(H - y1))), min(H, int(math.ceil(H - y0)))
        rr, cc = np.mgrid[r0:r1, c0:c1]
        inside = shapely.contains_xy(poly, cc + 0.5, H - rr - 0.5)
        mask[rr[inside], cc[inside]] = values[k]
    return mask


def _simplify(polys: list[Polygon], tol: float, min_cells: float) -> Polygon | MultiPolygon:
    """Topology-preserving Douglas-Peucker of ``tol`` cells that does not collapse rings.

    A thin wall (one cell wide) lies within half a cell of its centre line,
    so Douglas-Peucker may flatten it to a sliver.  A ring that comes out
    under ``min_cells`` or under half its traced area gets a less simplified
    version of its own (tolerance halved, then quartered, then none); if the
    result is not valid, everything is simplified again at half the tolerance.
    """
    traced = polys[0] if len(polys) == 1 else MultiPolygon(polys)
    while tol > 1.0 / 64:
        out = _simplify_once(polys, traced, tol, min_cells)
        if out is not None:
            return out
        tol /= 2
    return traced  # the traced boundary is valid by construction


def _simplify_once(polys: list[Polygon], traced, tol: float, min_cells: float):
    s = shapely.simplify(traced, tol, preserve_topology=True)
    parts = list(shapely.get_parts(s))
    if len(parts) != len(polys) or any(len(a.interiors) != len(b.interiors) for a, b in zip(parts, polys)):
        return None
    out = []
    changed = False
    for p0, p1 in zip(polys, parts):
        rings0 = [p0.exterior, *p0.interiors]
        rings1 = [p1.exterior, *p1.interiors]
        new = []
        for r0, r1 in zip(rings0, rings1):
            a0, a1 = Polygon(r0).area, Polygon(r1).area
            floor = max(min_cells, 0.5 * a0) if a0 >= min_cells else 0.5 * a0
            if a1 >= floor:
                new.append(r1)
                continue
            changed = True
            for t in (tol / 2, tol / 4, 0.0):
                r = shapely.simplify(Polygon(r0), t, preserve_topology=True).exterior if t else r0
                if Polygon(r).area >= floor:
                    break
            new.append(r)
        out.append(Polygon(new[0], new[1:]) if changed else p1)
    geom = out[0] if len(out) == 1 else MultiPolygon(out)
    # GEOS's topology-preserving simplifier can still (rarely) yield an invalid result,
    # and a substituted ring may touch a simplified neighbour: check, never assume.
    return geom if geom.is_valid else None


def _polygonal(geom, src: str, step: str) -> Polygon | MultiPolygon:
    """A valid Polygon/MultiPolygon from ``geom``, repairing it only if it is invalid."""
    if geom.is_empty or (geom.geom_type in ("Polygon", "MultiPolygon") and geom.is_valid):
        return geom
    fixed = shapely.make_valid(geom, method="structure", keep_collapsed=False)
    polys = [p for p in shapely.get_parts(fixed, return_index=False) if p.geom_type == "Polygon"]
    polys += [q for p in shapely.get_parts(fixed) if p.geom_type == "MultiPolygon" for q in p.geoms]
    if not polys:
        raise MapError(f"{src}: the geometry collapsed after {step} (try a smaller tolerance)")
    out = polys[0] if len(polys) == 1 else MultiPolygon(polys)
    if not out.is_valid:
        raise MapError(f"{src}: could not make a valid polygon after {step}: {shapely.is_valid_reason(out)}")
    return out


def _cell_boundary(mask: np.ndarray) -> np.ndarray:
    """Cell-edge boundary between mask and non-mask cells, grid-cell coordinates.

    Collinear unit edges are merged into runs; shape (N, 2, 2).
    """
    H, W = mask.shape
    P = np.pad(mask, 1)

    def runs(D: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        # Maximal runs of True along axis 1: (line index, first, one past last).
        E = np.pad(D.astype(np.int8), ((0, 0), (1, 1)))
        d = np.diff(E, axis=1)
        li, start = np.nonzero(d == 1)
        _, stop = np.nonzero(d == -1)
        return li, start, stop

    # Horizontal edges between padded rows i and i + 1 lie at y = H - i; padded column j spans x in [j - 1, j].
    i, j0, j1 = runs(P[1:, :] != P[:-1, :])
    y = (H - i).astype(float)
    h = np.stack([np.column_stack([j0 - 1.0, y]), np.column_stack([j1 - 1.0, y])], axis=1)
    # Vertical edges between padded columns j and j + 1 lie at x = j; padded row i spans y in [H - i, H - i + 1].
    j, i0, i1 = runs((P[:, 1:] != P[:, :-1]).T)
    x = j.astype(float)
    v = np.stack([np.column_stack([x, H - i0 + 1.0]), np.column_stack([x, H - i1 + 1.0])], axis=1)
    return np.concatenate([h, v])


def _nearest(segs: np.ndarray, tree: shapely.STRtree, pts: np.ndarray, reach: float) -> float:
    """Largest distance from points ``pts`` (N, 2) to their nearest segment of ``segs`` (M, 2, 2).

    ``tree`` indexes ``segs``.  Candidates come from a box query of half-size
    ``reach`` around each point (much faster than a nearest-neighbour search
    per point); a point with no candidate within ``reach`` gets a full search.
    """
    if len(pts) == 0:
        return 0.0
    boxes = shapely.box(pts[:, 0] - reach, pts[:, 1] - reach, pts[:, 0] + reach, pts[:, 1] + reach)
    pi, si = tree.query(boxes)
    p = pts[pi]
    a, b = segs[si, 0], segs[si, 1]
    ab = b - a
    L2 = np.einsum("ij,ij->i", ab, ab)
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.where(L2 > 0, L2, 1.0), 0.0, 1.0)
    d = np.hypot(*(a + t[:, None] * ab - p).T)
    dmin = np.full(len(pts), np.inf)
    np.minimum.at(dmin, pi, d)
    # Beyond reach the box may miss a nearer segment outside it: search those in full.
    far = dmin > reach
    worst = float(dmin[~far].max()) if (~far).any() else 0.0
    if far.any():
        _, d2 = tree.query_nearest(shapely.points(pts[far]), return_distance=True, all_matches=False)
        worst = max(worst, float(d2.max()))
    return worst


def _deviations(geom_cells, mask: np.ndarray, reach: float) -> tuple[float, float]:
    """(largest vertex-to-cell-boundary distance, symmetric sampled Hausdorff distance), in cells.

    ``reach`` (cells) is the expected bound, to speed up the nearest-edge searches.
    """
    cell_edges = _cell_boundary(mask)
    rings = shapely.get_rings(shapely.get_parts(geom_cells))  # get_rings ignores MultiPolygons
    if len(cell_edges) == 0 or len(rings) == 0:
        return 0.0, 0.0
    cell_tree = shapely.STRtree(shapely.linestrings(cell_edges))
    verts = shapely.get_coordinates(rings)
    vdev = _nearest(cell_edges, cell_tree, verts, reach)
    # Forward: the result's walls, sampled every quarter cell, to the cell edges.
    dense = shapely.get_coordinates(shapely.segmentize(rings, 0.25))
    forward = _nearest(cell_edges, cell_tree, dense, reach)
    # Back: the cell edges, sampled every half cell, to the result's edges.
    segs = []
    for r in rings:
        xy = shapely.get_coordinates(r)
        segs.append(np.stack([xy[:-1], xy[1:]], axis=1))
    segs = np.concatenate(segs)
    seg_tree = shapely.STRtree(shapely.linestrings(segs))
    samples = shapely.get_coordinates(shapely.segmentize(shapely.linestrings(cell_edges), 0.5))
    back = _nearest(segs, seg_tree, samples, reach)
    return vdev, max(forward, back)


def _iou(geom, grid: OccupancyGrid, kept: np.ndarray) -> float:
    """IoU of cells whose centre lies inside ``geom`` (map frame) with the kept free cells."""
    H, W = kept.shape
    rows, cols = np.nonzero(kept)
    r0, r1, c0, c1 = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
    # Cells whose centre the geometry may contain: its bounding box, in cells.
    Ti = np.linalg.inv(grid.meta.transform)
    corners = _apply(Ti, np.array(shapely.get_coordinates(shapely.envelope(geom))))
    gx0, gy0 = np.floor(corners.min(axis=0)).astype(int)
    gx1, gy1 = np.ceil(corners.max(axis=0)).astype(int)
    c0, c1 = max(0, min(c0, gx0)), min(W, max(c1, gx1))
    r0, r1 = max(0, min(r0, H - gy1)), min(H, max(r1, H - gy0))
    rr, cc = np.mgrid[r0:r1, c0:c1]
    centres = grid.cell_centers(rr, cc)
    shapely.prepare(geom)
    inside = shapely.contains_xy(geom, centres[..., 0], centres[..., 1])
    ref = kept[r0:r1, c0:c1]
    union = int(np.count_nonzero(inside | ref))
    return float(np.count_nonzero(inside & ref)) / union if union else 1.0


# ----------------------------------------------------------------------
# cache and entry points
_LRU: "OrderedDict[str, tuple[Polygon | MultiPolygon, ConversionStats]]" = OrderedDict()
_LRU_SIZE = 16
_LRU_LOCK = threading.Lock()


def cache_dir() -> Path | None:
    """The on-disk conversion cache: ``$RANGELOC_CACHE_DIR``, else ``$XDG_CACHE_HOME/rangeloc``,
    else ``~/.cache/rangeloc``.  ``RANGELOC_CACHE_DIR=""`` turns the on-disk cache off (None)."""
    env = os.environ.get(CACHE_ENV)
    if env is not None:
        return Path(env).expanduser() if env.strip() else None
    xdg = os.environ.get("XDG_CACHE_HOME", "").strip()
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "rangeloc"


def clear_memory_cache() -> None:
    """Forget the in-process conversion cache."""
    with _LRU_LOCK:
        _LRU.clear()


def _cache_key(yaml_bytes: bytes, image_bytes: bytes, tolerance: float, min_area: float, keep: Keep) -> str:
    h = hashlib.sha256()
    h.update(f"rangeloc-occupancy/{CACHE_FORMAT}\0".encode())
    for part in (yaml_bytes, image_bytes):
        h.update(len(part).to_bytes(8, "little"))
        h.update(part)
    opts = {"tolerance": repr(float(tolerance)), "min_area": repr(float(min_area)), "keep": _keep_label(keep)}
    h.update(json.dumps(opts, sort_keys=True).encode())
    return h.hexdigest()


def _disk_get(key: str):
    d = cache_dir()
    if d is None:
        return None
    try:
        entry = json.loads((d / f"occupancy-{key}.json").read_text(encoding="utf-8"))
        if entry.get("format") != CACHE_FORMAT:
            return None
        geom = shapely.from_wkb(base64.b64decode(entry["wkb"]))
        stats = ConversionStats(**entry["stats"])
        if geom.geom_type not in ("Polygon", "MultiPolygon") or not geom.is_valid:
            return None
        return geom, stats
    except (OSError, ValueError, KeyError, TypeError, GEOSException):
        return None  # missing or unreadable entry: convert again


def _disk_put(key: str, geom, stats: ConversionStats) -> None:
    d = cache_dir()
    if d is None:
        return
    entry = {
        "format": CACHE_FORMAT,
        "wkb": base64.b64encode(shapely.to_wkb(geom)).decode("ascii"),
        "stats": stats.to_dict(),
    }
    try:
        d.mkdir(parents=True, exist_ok=True)
        tmp = d / f".occupancy-{key}.{os.getpid()}.{threading.get_ident()}.tmp"
        tmp.write_text(json.dumps(entry), encoding="utf-8")
        os.replace(tmp, d / f"occupancy-{key}.json")  # atomic: concurrent readers see old or new
        entries = sorted(d.glob("occupancy-*.json"), key=lambda f: f.stat().st_mtime)
        for old in entries[: max(0, len(entries) - CACHE_MAX_ENTRIES)]:
            old.unlink(missing_ok=True)
    except OSError:
        pass  # a read-only or full cache directory only costs the next call a conversion


def convert_occupancy(
    path: str | Path,
    tolerance: float | None = None,
    min_area: float | None = None,
    keep: Keep = "largest",
    *,
    cache: bool = True,
    limits: ReadLimits = DEFAULT_LIMITS,
) -> tuple[Polygon | MultiPolygon, ConversionStats]:
    """Convert a map_server map (YAML + image) into a workspace geometry, with stats.

    Parameters
    ----------
    path : str or Path
        The YAML file.
    tolerance, min_area, keep
        See :func:`grid_to_geometry` (metres, square metres).
    cache : bool
        Look the result up in (and store it into) the in-process LRU and the
        on-disk cache (:func:`cache_dir`), keyed by the SHA-256 of the YAML
        bytes, the image bytes and the options.

    Returns
    -------
    geometry : Polygon or MultiPolygon
        Valid, map frame, metres.
    stats : ConversionStats
        ``stats.cached`` tells whether it came from a cache.

    Raises
    ------
    MapError
        Unreadable or invalid YAML, a missing or corrupt image, bad
        thresholds or mode, no free cell, bad options.
    """
    t0 = time.perf_counter()
    path = Path(path)
    meta, yaml_bytes, image_bytes = _read_files(path, limits)
    tolerance, min_area, keep = _options(meta, tolerance, min_area, keep)
    key = _cache_key(yaml_bytes, image_bytes, tolerance, min_area, keep)
    if cache:
        with _LRU_LOCK:
            hit = _LRU.get(key)
            if hit is not None:
                _LRU.move_to_end(key)
        if hit is None:
            hit = _disk_get(key)
            if hit is not None:
                _remember(key, hit)
        if hit is not None:
            geom, stats = hit
            return geom, replace(stats, source=str(path), cached=True)
    grid = _grid_from_bytes(meta, image_bytes, limits)
    geom, stats = grid_to_geometry(grid, tolerance, min_area, keep)
    if stats.edges > limits.max_vertices:
        raise MapError(
            f"{path}: the traced map has {stats.edges:,} vertices, over the limit of {limits.max_vertices:,} "
            "(a larger --tolerance simplifies more)"
        )
    stats = replace(stats, seconds=time.perf_counter() - t0)  # reading and decoding included
    if cache:
        _remember(key, (geom, stats))
        _disk_put(key, geom, stats)
    return geom, stats


def _remember(key: str, value) -> None:
    with _LRU_LOCK:
        _LRU[key] = value
        _LRU.move_to_end(key)
        while len(_LRU) > _LRU_SIZE:
            _LRU.popitem(last=False)


def load_occupancy_workspace(
    path: str | Path,
    tolerance: float | None = None,
    min_area: float | None = None,
    keep: Keep = "largest",
    *,
    limits: ReadLimits = DEFAULT_LIMITS,
) -> Workspace:
    """Load a ROS map_server map (``.yaml``) as a :class:`~rangeloc.workspace.Workspace`.

    Free cells become free space, occupied and unknown cells obstacles; see
    :func:`grid_to_geometry` for the options (metres, square metres) and the
    module doc for the frames.  Conversions are cached (:func:`convert_occupancy`).
    """
    geom, _ = convert_occupancy(path, tolerance, min_area, keep, limits=limits)
    return Workspace.from_shapely(geom, source=str(path))
