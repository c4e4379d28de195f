"""The workspace: free space bounded by polygons with holes.

Edge order contract
-------------------
Edges are numbered from 0: polygons in file order; in each polygon the
exterior ring, then its holes in order; edge k of a ring joins vertex k to
vertex k + 1 (the last edge joins the last vertex to vertex 0; GeoJSON's
repeated closing vertex is dropped).  Ring orientation is *not* changed, so
the numbering follows the file; the side of each edge that faces free space
is stored instead (``Workspace.normals``).

Free space is the open interior: points on a wall are not free.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Sequence

import numpy as np
import shapely
from shapely.geometry import LinearRing, MultiPolygon, Polygon

from . import tolerance as tol
from .errors import MapError


@dataclass(frozen=True)
class RingInfo:
    """Where a ring sits in the workspace and which edges it owns."""

    polygon: int
    ring: int  # 0 = exterior, h >= 1 = hole h - 1
    first_edge: int
    n_edges: int

    @property
    def name(self) -> str:
        return f"polygon {self.polygon} " + ("exterior ring" if self.ring == 0 else f"hole {self.ring - 1}")


def _fmt(x: float) -> str:
    return f"{x:.6g}"


def _pt(p) -> str:
    return f"({_fmt(p[0])}, {_fmt(p[1])})"


class Workspace:
    """Free space: the interior of one or more polygons with holes.

    Parameters
    ----------
    polygons : sequence of sequence of array_like
        ``polygons[i][0]`` is the exterior ring of polygon i and
        ``polygons[i][h + 1]`` its hole h; each ring is a sequence of (x, y)
        vertices in metres, closed implicitly (a repeated closing vertex is
        dropped).
    source : str, optional
        Where the map came from (a file name), used in error messages.

    Raises
    ------
    MapError
        If the geometry is invalid: fewer than 3 vertices, non-finite
        coordinates or coordinates beyond ``tolerance.MAX_COORDINATE``, a
        map smaller than ``tolerance.MIN_MAP_SIZE``, zero-length edges or
        edges shorter than ``tolerance.SHORT_EDGE`` of the map's size, self-intersecting rings, holes outside
        or crossing their exterior, overlapping holes or polygons.
    """

    def __init__(self, polygons: Sequence[Sequence[Sequence[Sequence[float]]]], source: str | None = None):
        self.source = source or "map"
        rings: list[list[np.ndarray]] = []
        for pi, poly in enumerate(polygons):
            poly_rings = []
            if len(poly) == 0:
                raise self._error(f"polygon {pi} has no rings")
            for ri, ring in enumerate(poly):
                info_name = f"polygon {pi} " + ("exterior ring" if ri == 0 else f"hole {ri - 1}")
                poly_rings.append(self._clean_ring(ring, info_name))
            rings.append(poly_rings)
        if not rings:
            raise self._error("no polygon")
        self.rings: list[list[np.ndarray]] = rings
        self._check_size(rings)
        self._build_edges()
        self._validate()

    # ------------------------------------------------------------------
    # construction helpers
    def _error(self, message: str) -> MapError:
        return MapError(f"{self.source}: {message}")

    def _clean_ring(self, ring, name: str) -> np.ndarray:
        try:
            arr = np.asarray(ring, dtype=float)
        except (TypeError, ValueError):
            raise self._error(f"{name}: vertices must be pairs of numbers") from None
        if arr.ndim != 2 or arr.shape[1] != 2:
            raise self._error(f"{name}: vertices must be pairs of numbers (x, y)")
        bad = ~np.isfinite(arr).all(axis=1)
        if bad.any():
            k = int(np.argmax(bad))
            raise self._error(f"{name}: vertex {k} has a non-finite coordinate {tuple(arr[k].tolist())}")
        far = np.abs(arr).max(axis=1) > tol.MAX_COORDINATE
        if far.any():  # checked here already: nothing below may overflow
            k = int(np.argmax(far))
            raise self._error(
                f"{name}: vertex {k} at {_pt(arr[k])} is beyond the {tol.MAX_COORDINATE:g} m from (0, 0) "
                "that the solver's tolerances hold for; shift the map nearer the origin"
            )
        if len(arr) >= 2 and np.array_equal(arr[0], arr[-1]):
            arr = arr[:-1]
        if len(arr) < 3:
            raise self._error(f"{name}: a ring needs at least 3 distinct vertices, got {len(arr)}")
        nxt = np.roll(arr, -1, axis=0)
        zero = np.all(arr == nxt, axis=1)
        if zero.any():
            k = int(np.argmax(zero))
            raise self._error(
                f"{name}: zero-length edge {k} (vertex {k} repeats vertex {(k + 1) % len(arr)} at {_pt(arr[k])})"
            )
        return arr

    def _check_size(self, rings: list[list[np.ndarray]]) -> None:
        """Refuse maps and edges too small for the tolerances (before anything divides by a length)."""
        pts = np.vstack([r for poly in rings for r in poly])
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        size = float(np.hypot(*(hi - lo)))
        if not size >= tol.MIN_MAP_SIZE:
            raise self._error(
                f"the map is only {size:.3g} m across, below the {tol.MIN_MAP_SIZE:g} m the solver's tolerances hold for"
            )
        reach = tol.max_coordinate(size)
        for pi, poly in enumerate(rings):
            for ri, ring in enumerate(poly):
                name = f"polygon {pi} " + ("exterior ring" if ri == 0 else f"hole {ri - 1}")
                far = np.abs(ring).max(axis=1) > reach
                if far.any():
                    k = int(np.argmax(far))
                    raise self._error(
                        f"{name}: vertex {k} at {_pt(ring[k])} is beyond the {reach:.3g} m from (0, 0) that the "
                        f"solver's tolerances hold for in a map {size:.3g} m across (at most {tol.MAX_COORDINATE_RATIO:g} "
                        "times its size); shift the map nearer the origin"
                    )
                length = np.hypot(*(np.roll(ring, -1, axis=0) - ring).T)
                short = length < tol.SHORT_EDGE * size
                if short.any():
                    k = int(np.argmax(short))
                    raise self._error(
                        f"{name}: edge {k} (from vertex {k} at {_pt(ring[k])}) is {length[k]:.3g} m long, "
                        f"too short to have a direction in a map {size:.3g} m across"
                    )

    def _build_edges(self) -> None:
        a_list, b_list, n_list, ring_of_edge, infos = [], [], [], [], []
        first = 0
        for pi, poly in enumerate(self.rings):
            for ri, ring in enumerate(poly):
                a = ring
                b = np.roll(ring, -1, axis=0)
                d = b - a
                x, y = ring[:, 0], ring[:, 1]
                signed_area = 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
                # Free space is inside the exterior ring and outside holes; it is on the
                # left of an edge when the ring turns the "right" way for its role.
                free_on_left = (signed_area > 0) == (ri == 0)
                length = np.hypot(d[:, 0], d[:, 1])
                left = np.column_stack([-d[:, 1], d[:, 0]]) / length[:, None]
                n_list.append(left if free_on_left else -left)
                a_list.append(a)
                b_list.append(b)
                infos.append(RingInfo(pi, ri, first, len(ring)))
                ring_of_edge.append(np.full(len(ring), len(infos) - 1))
                first += len(ring)
        self.a: np.ndarray = np.vstack(a_list)
        self.b: np.ndarray = np.vstack(b_list)
        self.normals: np.ndarray = np.vstack(n_list)
        self.ring_infos: list[RingInfo] = infos
        self.ring_of_edge: np.ndarray = np.concatenate(ring_of_edge)
        self.lengths: np.ndarray = np.hypot(*(self.b - self.a).T)
        #: Unit direction of each edge, from vertex k to vertex k + 1.
        self.directions: np.ndarray = (self.b - self.a) / self.lengths[:, None]
        #: Line offset: a point x is on edge k's line when normals[k] . x == offsets[k].
        self.offsets: np.ndarray = np.einsum("ij,ij->i", self.normals, self.a)
        #: Midpoint of each edge.
        self.midpoints: np.ndarray = 0.5 * (self.a + self.b)
        #: Uncertainty (radians) of each edge's direction from rounding of its coordinates.
        mag = np.maximum(np.abs(self.a).max(axis=1), np.abs(self.b).max(axis=1))
        self.direction_error: np.ndarray = tol.DIRECTION_ULPS * np.finfo(float).eps * mag / self.lengths

    def _validate(self) -> None:
        polys = []
        for pi, poly in enumerate(self.rings):
            shell_info = f"polygon {pi} exterior ring"
            shell = Polygon(poly[0])
            self._check_simple(poly[0], shell_info)
            holes = []
            for hi, ring in enumerate(poly[1:]):
                name = f"polygon {pi} hole {hi}"
                self._check_simple(ring, name)
                hole = Polygon(ring)
                holes.append(hole)
                if not shell.covers(hole):
                    crossing = shapely.intersection(shell.exterior, hole.exterior)
                    if not crossing.is_empty:
                        where = shapely.get_coordinates(crossing)[0]
                        raise self._error(f"{name} crosses the exterior ring near {_pt(where)}")
                    raise self._error(f"{name} lies outside the exterior ring")
            if len(holes) > 1:
                tree = shapely.STRtree(holes)
                left, right = tree.query(holes, predicate="intersects")
                for i, j in zip(left.tolist(), right.tolist()):
                    if i >= j:
                        continue
                    inter = shapely.intersection(holes[i], holes[j])
                    if inter.area > 0 or holes[i].contains(holes[j]) or holes[j].contains(holes[i]):
                        where = shapely.get_coordinates(inter.representative_point())[0]
                        raise self._error(f"polygon {pi}: holes {i} and {j} overlap near {_pt(where)}")
            full = _polygon(poly)
            reason = shapely.is_valid_reason(full)
            if reason != "Valid Geometry":
                raise self._error(f"polygon {pi} is invalid: {self._reason(reason)}")
            polys.append(full)
        if len(polys) > 1:
            tree = shapely.STRtree(polys)
            left, right = tree.query(polys, predicate="intersects")
            for i, j in zip(left.tolist(), right.tolist()):
                if i < j and shapely.intersection(polys[i], polys[j]).area > 0:
                    where = shapely.get_coordinates(shapely.intersection(polys[i], polys[j]).representative_point())[0]
                    raise self._error(f"polygons {i} and {j} overlap near {_pt(where)}")
        self.geometry: Polygon | MultiPolygon = _free_space(polys)
        reason = shapely.is_valid_reason(self.geometry)
        if reason != "Valid Geometry":
            raise self._error(f"invalid geometry: {self._reason(reason)}")

    @staticmethod
    def _reason(reason: str) -> str:
        # GEOS says e.g. "Self-intersection[1.9 0.1]"; turn it into "self-intersection near (1.9, 0.1)".
        if "[" in reason and reason.endswith("]"):
            what, where = reason[:-1].split("[", 1)
            nums = where.split()
            if len(nums) >= 2:
                return f"{what.strip().lower()} near ({_fmt(float(nums[0]))}, {_fmt(float(nums[1]))})"
        return reason

    def _check_simple(self, ring: np.ndarray, name: str) -> None:
        lr = LinearRing(ring)
        if lr.is_simple:
            area = abs(Polygon(ring).area)
            if area <= 0:
                raise self._error(f"{name} encloses no area")
            return
        # Locate the first pair of non-adjacent edges that touch, to name the vertex.
        n = len(ring)
        segs = shapely.linestrings(np.stack([ring, np.roll(ring, -1, axis=0)], axis=1))
        tree = shapely.STRtree(segs)
        left, right = tree.query(segs, predicate="intersects")
        for i, j in sorted(zip(left.tolist(), right.tolist())):
            if i >= j:
                continue
            adjacent = j == i + 1 or (i == 0 and j == n - 1)
            inter = shapely.intersection(segs[i], segs[j])
            if adjacent and inter.geom_type == "Point":
                continue
            pts = shapely.get_coordinates(inter)
            if len(pts) == 0:
                # GEOS's predicate saw the edges touch, its overlay rounded the meeting away:
                # they are within rounding of each other, which is where to point.
                pts = shapely.get_coordinates(shapely.shortest_line(segs[i], segs[j]))
            raise self._error(f"{name} intersects itself near {_pt(pts[0])} (edges {i} and {j})")
        raise self._error(f"{name} is not a simple ring")

    # ------------------------------------------------------------------
    # constructors
    @classmethod
    def from_shapely(cls, geometry, source: str | None = None) -> "Workspace":
        """Build from a shapely Polygon or MultiPolygon (coordinates in metres)."""
        if isinstance(geometry, Polygon):
            geoms = [geometry]
        elif isinstance(geometry, MultiPolygon):
            geoms = list(geometry.geoms)
        else:
            raise MapError(f"{source or 'map'}: expected a Polygon or MultiPolygon, got {geometry.geom_type}")
        polygons = [
            [np.asarray(g.exterior.coords)] + [np.asarray(h.coords) for h in g.interiors] for g in geoms
        ]
        return cls(polygons, source=source)

    # ------------------------------------------------------------------
    # queries
    @property
    def n_edges(self) -> int:
        return len(self.a)

    @cached_property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of all vertices, metres."""
        lo = self.a.min(axis=0)
        hi = self.a.max(axis=0)
        return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))

    @cached_property
    def scale(self) -> float:
        """Diagonal of the bounding box, metres: the natural length scale of the map."""
        x0, y0, x1, y1 = self.bounds
        return math.hypot(x1 - x0, y1 - y0)

    @cached_property
    def ring_neighbours(self) -> tuple[np.ndarray, np.ndarray]:
        """For each edge, the edge before it and the edge after it in its ring (int64 arrays):
        edge k ends at ``b[k]``, where the edge after it starts."""
        prev = np.empty(self.n_edges, dtype=np.int64)
        nxt = np.empty(self.n_edges, dtype=np.int64)
        for info in self.ring_infos:
            k = np.arange(info.first_edge, info.first_edge + info.n_edges)
            prev[k] = np.roll(k, 1)
            nxt[k] = np.roll(k, -1)
        return prev, nxt

    @cached_property
    def edge_tree(self) -> shapely.STRtree:
        """Spatial index (STR tree) over the edges; tree index = edge index."""
        return shapely.STRtree(self.edge_geometries)

    @cached_property
    def edge_geometries(self) -> np.ndarray:
        return shapely.linestrings(np.stack([self.a, self.b], axis=1))

    def contains(self, points) -> np.ndarray:
        """Whether points (shape (..., 2), metres) lie in free space (the open interior)."""
        pts = np.asarray(points, dtype=float)
        return shapely.contains_xy(self.geometry, pts[..., 0], pts[..., 1])

    def edge_name(self, k: int) -> str:
        """Human-readable location of edge k (its ring and index in the ring)."""
        info = self.ring_infos[int(self.ring_of_edge[k])]
        return f"{info.name} edge {k - info.first_edge}"

    def to_geojson(self) -> dict:
        """The workspace as a GeoJSON geometry (rings closed, file orientation kept)."""
        polys = [[np.vstack([r, r[:1]]).tolist() for r in poly] for poly in self.rings]
        if len(polys) == 1:
            return {"type": "Polygon", "coordinates": polys[0]}
        return {"type": "MultiPolygon", "coordinates": polys}

    def __reduce__(self):
        """Pickle the rings and the source only.

        Everything else is derived from the rings and rebuilt where the
        pickle is loaded: the edge arrays and the free-space geometry at once,
        the indexes (the STR tree, the kernels' edge grid and any other cached
        or compiled object) lazily on first use.  So a pickle is about the
        size of the coordinates, and a study sends a map to each worker
        cheaply.  The rings were validated when this workspace was built and
        are not validated again.
        """
        return (_rebuild, (self.rings, self.source))

    def __repr__(self) -> str:
        holes = sum(len(p) - 1 for p in self.rings)
        return f"Workspace({self.source!r}, polygons={len(self.rings)}, holes={holes}, edges={self.n_edges})"


def _polygon(rings: list[np.ndarray]) -> Polygon:
    """The shapely polygon of one polygon's rings (exterior first, then its holes)."""
    return Polygon(rings[0], rings[1:])


def _free_space(polys: list[Polygon]) -> Polygon | MultiPolygon:
    """Free space as one prepared shapely geometry (prepared: fast point containment)."""
    geometry = polys[0] if len(polys) == 1 else MultiPolygon(polys)
    shapely.prepare(geometry)
    return geometry


def _rebuild(rings: list[list[np.ndarray]], source: str) -> Workspace:
    """A workspace from rings that were validated before (the inverse of :meth:`Workspace.__reduce__`)."""
    ws = Workspace.__new__(Workspace)
    ws.source = source
    ws.rings = [[np.asarray(r, dtype=float) for r in poly] for poly in rings]
    ws._build_edges()
    ws.geometry = _free_space([_polygon(poly) for poly in ws.rings])
    return ws
