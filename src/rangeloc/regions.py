"""Regions: sets of poses guaranteed to hold every pose consistent with noisy readings.

With bounded noise (:class:`rangeloc.noise.Noise`) the answer to a query is a
list of regions.  A region is a union of *cells*; a cell is a heading slice
[a, b] (radians) and a closed, simple, convex polygon of positions (metres).
The guarantee, which is the contract of :func:`rangeloc.solver.locate` with
``noise``: **every pose whose true readings lie within the bounds lies in some
cell** -- theta in [a, b] (mod 2 pi) and p in the polygon.

Regions of two readings follow one pair of walls over a run of consecutive
slices; regions of three or more readings are the clusters of overlapping
cells (connected in heading and position), each with a least-squares pose and
its bounding box in (x, y, theta).

A region's ``witness`` is a pose inside it whose readings (by ray casting, at
the nominal beam directions) lie within the bounds, with its hits; ``None``
when the search (cells' centroids, then poses whose first two beams end on the
cell's walls at the middle of their bounds) found none: cells are removed only
where infeasibility is proven, so a region may be an over-approximation without
a feasible pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from itertools import repeat
from typing import Sequence

import numpy as np

from . import tolerance as tol
from .hazmat.grid import edge_grid
from .hazmat.witnesses import region_witnesses
from .loci import Locus, LocusBlock, Query, Witness, _no_gc, csr_rows, register_block
from .traits import reading_jacobian

TWO_PI = 2.0 * math.pi


@dataclass(eq=False)
class Region(Locus):
    """A union of cells (heading slice, convex polygon) holding feasible poses.

    Attributes
    ----------
    edges : tuple of int
        Edge hit by each beam (-1 where the region's cells disagree).
    theta : (float, float)
        Heading range [lo, hi] of the region (rad, 0 <= lo < 2 pi, lo <= hi <= lo + 2 pi).
    cells : list of (float, float, ndarray)
        ``(a, b, polygon)``: heading slice (rad) and polygon vertices (n, 2),
        counter-clockwise, metres.
    area : float
        xy-area of the union of the cells' polygons (m^2).
    witness_pose : ndarray or None
        (x, y, theta) of a pose inside whose readings are within the bounds.
    witness_readings : ndarray or None
        That pose's readings by ray casting (K,), metres.
    pose_fit : ndarray or None
        Least-squares pose (three or more readings).
    bbox : ndarray or None
        [[xmin, ymin, theta_min], [xmax, ymax, theta_max]] (three or more readings).
    """

    edges: tuple[int, ...]
    theta: tuple[float, float]
    cells: list
    query: Query = field(repr=False)
    area: float = 0.0
    witness_pose: np.ndarray | None = None
    witness_readings: np.ndarray | None = None
    pose_fit: np.ndarray | None = None
    bbox: np.ndarray | None = None
    kind: str = "region"

    def pose(self, param: float | None = None) -> tuple[float, float, float]:
        """The witness pose (or, without one, the first cell's centroid at mid-slice)."""
        if self.witness_pose is not None:
            x, y, th = self.witness_pose
            return float(x), float(y), float(th)
        a, b, poly = self.cells[0]
        c = np.asarray(poly).mean(axis=0)
        return float(c[0]), float(c[1]), float(math.fmod(0.5 * (a + b), TWO_PI))

    def witness(self, param: float | None = None) -> Witness | None:
        """The witness pose with its hits at the distances ray casting reads there (None if none was found)."""
        if self.witness_pose is None:
            return None
        x, y, th = self.pose()
        origins, hits = witness_points(self.query, np.array([[x, y, th]]), np.asarray(self.witness_readings)[None])
        return Witness(th, (x, y), tuple(map(tuple, origins[0].tolist())), tuple(map(tuple, hits[0].tolist())))

    def contains(self, pose: Sequence[float], slack: float = 0.0) -> bool:
        """Whether pose (x, y, theta) lies in a cell (within ``slack`` metres and radians)."""
        import shapely

        x, y, th = (float(v) for v in pose)
        pt = shapely.points(x, y)
        for a, b, poly in self.cells:
            t = a + math.fmod(th - a + 8 * TWO_PI, TWO_PI)
            if t <= b + slack or th - slack <= a <= th + slack or abs(math.remainder(th - a, TWO_PI)) <= slack:
                if shapely.Polygon(poly).distance(pt) <= slack:
                    return True
        return False

    @property
    def length(self) -> float:
        return 0.0

    def union(self):
        """The xy union of the cells' polygons (shapely Polygon or MultiPolygon, metres)."""
        import shapely

        return cells_union(np.array([shapely.Polygon(poly) for _, _, poly in self.cells], dtype=object))

    def sample(self, n: int = 1) -> np.ndarray:
        return np.array([self.pose()])

    def to_json(self) -> dict:
        return RegionBlock.of([self]).to_json()[0]


def cells_union(polys: np.ndarray):
    """The xy union of cell polygons (shapely geometries), metres.

    GEOS may fail to union valid convex cells whose sides cross a rounding
    apart (a TopologyException, "side location conflict"); the cells are
    then grown by :data:`rangeloc.tolerance.UNION_MARGIN` (relative to their
    coordinates) before the union, which still holds every cell.
    """
    import shapely

    try:
        return shapely.union_all(polys)
    except shapely.errors.GEOSException:
        xy = shapely.get_coordinates(polys)
        grow = tol.UNION_MARGIN * (1.0 + (float(np.abs(xy).max()) if len(xy) else 0.0))
        return shapely.union_all(shapely.buffer(polys, grow, quad_segs=1, join_style="mitre"))


def witness_points(query: Query, poses: np.ndarray, readings: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World origins and hits (n, K, 2) of poses (n, 3) reading ``readings`` (n, K) at the nominal directions."""
    rig = query.rig
    u = np.column_stack([np.cos(rig.angles), np.sin(rig.angles)])
    c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
    o_body = rig.origins[None, :, :]
    h_body = o_body + readings[:, :, None] * u[None, :, :]

    def world(w):
        return poses[:, None, :2] + np.stack([c * w[..., 0] - s * w[..., 1], s * w[..., 0] + c * w[..., 1]], axis=-1)

    return world(np.broadcast_to(o_body, h_body.shape)), world(h_body)


def _witness_json(query: Query, pose: np.ndarray, readings: np.ndarray) -> dict:
    origins, hits = witness_points(query, pose[None], readings[None])
    out = {"theta": float(pose[2]), "position": pose[:2].tolist(), "hits": hits[0].tolist(), "readings": readings.tolist()}
    if np.any(query.rig.origins != 0.0):
        out["origins"] = origins[0].tolist()
    return out


class RegionBlock(LocusBlock):
    """Regions in columnar form.

    Cells: ``cell_region`` (c,) region index, ``cell_theta`` (c, 2), ``cell_start``
    (c + 1,) offsets into ``xy`` (v, 2).  Regions: ``edges`` (r, K),
    ``theta`` (r, 2), ``witness`` (r, 3) (NaN rows: none found), and for
    three or more readings ``pose`` (r, 3) and ``bbox`` (r, 2, 3) (NaN when
    absent), ``witness_readings`` (r, K).  ``area`` (r,) is computed on first
    use (union of the cells).
    """

    kind = "region"

    def __init__(self, query: Query, edges, theta, cell_region, cell_theta, cell_start, xy, witness, witness_readings,
                 pose=None, bbox=None, area=None):
        self.query = query
        self.theta = np.asarray(theta, dtype=float).reshape(-1, 2)
        r = len(self.theta)
        self.edges = np.asarray(edges, dtype=np.int64).reshape(r, len(query.rig))
        self.cell_region = np.asarray(cell_region, dtype=np.int64)
        self.cell_theta = np.asarray(cell_theta, dtype=float).reshape(-1, 2)
        self.cell_start = np.asarray(cell_start, dtype=np.int64)
        self.xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        self.witness = np.asarray(witness, dtype=float).reshape(r, 3)
        self.witness_readings = np.asarray(witness_readings, dtype=float).reshape(r, len(query.rig))
        self.pose = None if pose is None else np.asarray(pose, dtype=float).reshape(r, 3)
        self.bbox = None if bbox is None else np.asarray(bbox, dtype=float).reshape(r, 2, 3)
        if area is not None:
            self.__dict__["area"] = np.asarray(area, dtype=float)

    @classmethod
    def of(cls, regions: Sequence[Region]) -> "RegionBlock":
        q = regions[0].query
        cell_region, cell_theta, starts, xy = [], [], [0], []
        for n, reg in enumerate(regions):
            for a, b, poly in reg.cells:
                cell_region.append(n)
                cell_theta.append((a, b))
                xy.append(np.asarray(poly, dtype=float))
                starts.append(starts[-1] + len(poly))
        nan3 = np.full(3, np.nan)
        has_fit = any(r.pose_fit is not None for r in regions)
        return cls(
            q,
            [r.edges for r in regions],
            [r.theta for r in regions],
            cell_region,
            cell_theta,
            starts,
            np.concatenate(xy) if xy else np.zeros((0, 2)),
            [r.witness_pose if r.witness_pose is not None else nan3 for r in regions],
            [r.witness_readings if r.witness_readings is not None else np.full(len(q.rig), np.nan) for r in regions],
            [r.pose_fit if r.pose_fit is not None else nan3 for r in regions] if has_fit else None,
            [r.bbox if r.bbox is not None else np.full((2, 3), np.nan) for r in regions] if has_fit else None,
            [r.area for r in regions],
        )

    def __len__(self) -> int:
        return len(self.theta)

    # ------------------------------------------------------------------
    def _cells_of(self) -> list[list[tuple[float, float, np.ndarray]]]:
        out: list[list] = [[] for _ in range(len(self))]
        for c in range(len(self.cell_region)):
            out[int(self.cell_region[c])].append(
                (float(self.cell_theta[c, 0]), float(self.cell_theta[c, 1]), self.xy[self.cell_start[c] : self.cell_start[c + 1]])
            )
        return out

    def polygons(self):
        """The cells' polygons as shapely geometries, (c,)."""
        import shapely

        counts = np.diff(self.cell_start)
        ring_ids = np.repeat(np.arange(len(counts)), counts)
        closed = shapely.linearrings(self.xy, indices=ring_ids) if len(self.xy) else np.zeros(0, dtype=object)
        return shapely.polygons(closed)

    def unions(self):
        """Each region's xy union of cells (shapely Polygon or MultiPolygon), (r,)."""
        import shapely

        polys = self.polygons()
        out = np.empty(len(self), dtype=object)
        order = np.argsort(self.cell_region, kind="stable")
        bounds = np.searchsorted(self.cell_region[order], np.arange(len(self) + 1))
        for r in range(len(self)):
            out[r] = cells_union(polys[order[bounds[r] : bounds[r + 1]]])
        return out

    @cached_property
    def area(self) -> np.ndarray:
        """xy-area of each region's union of cells, m^2."""
        import shapely

        return shapely.area(self.unions()) if len(self) else np.zeros(0)

    def contains(self, pose: Sequence[float], slack: float = 0.0) -> np.ndarray:
        """Which regions hold pose (x, y, theta) in a cell, within ``slack`` (metres and radians): bool (r,)."""
        import shapely

        x, y, th = (float(v) for v in pose)
        a, b = self.cell_theta[:, 0], self.cell_theta[:, 1]
        # Heading in [a - slack, b + slack] on the circle (b - a may reach 2 pi).
        on = np.mod(th - a + slack, TWO_PI) <= (b - a) + 2.0 * slack
        on |= (b - a) >= TWO_PI - 2.0 * slack
        out = np.zeros(len(self), dtype=bool)
        cells = np.flatnonzero(on)
        if len(cells):
            near = shapely.dwithin(self.polygons()[cells], shapely.points(x, y), slack) if slack > 0 else \
                shapely.intersects_xy(self.polygons()[cells], x, y)
            out[np.unique(self.cell_region[cells[near]])] = True
        return out

    def arrays(self) -> dict[str, np.ndarray]:
        out = {
            "edges": self.edges, "theta": self.theta, "area": self.area, "witness": self.witness,
            "witness_readings": self.witness_readings,
            "cell_region": self.cell_region, "cell_theta": self.cell_theta, "cell_start": self.cell_start, "xy": self.xy,
        }
        if self.pose is not None:
            out["pose"] = self.pose
            out["bbox"] = self.bbox
        return out

    def take(self, rows: np.ndarray) -> "RegionBlock":
        rows = np.asarray(rows, dtype=np.int64)
        remap = np.full(len(self), -1, dtype=np.int64)
        remap[rows] = np.arange(len(rows))
        keep = np.flatnonzero(remap[self.cell_region] >= 0)
        keep = keep[np.argsort(remap[self.cell_region[keep]], kind="stable")]
        counts = np.diff(self.cell_start)[keep]
        xy = self.xy[csr_rows(self.cell_start[keep], counts)]
        return RegionBlock(
            self.query, self.edges[rows], self.theta[rows], remap[self.cell_region[keep]], self.cell_theta[keep],
            np.concatenate([[0], np.cumsum(counts)]), xy, self.witness[rows], self.witness_readings[rows],
            None if self.pose is None else self.pose[rows], None if self.bbox is None else self.bbox[rows], self.area[rows],
        )

    def loci(self) -> list[Locus]:
        cells = self._cells_of()
        n = len(self)
        wit = [None if np.isnan(w[0]) else w for w in self.witness]
        wr = [None if np.isnan(w[0]) else r for w, r in zip(self.witness, self.witness_readings)]
        fit = [None] * n if self.pose is None else [None if np.isnan(p[0]) else p for p in self.pose]
        box = [None] * n if self.bbox is None else [None if np.isnan(b[0, 0]) else b for b in self.bbox]
        with _no_gc():
            return list(
                map(Region, map(tuple, self.edges.tolist()), map(tuple, self.theta.tolist()), cells, repeat(self.query, n),
                    self.area.tolist(), wit, wr, fit, box)
            )

    def to_json(self) -> list[dict]:
        cells = self._cells_of()
        area = self.area.tolist()
        out = []
        with _no_gc():
            wit_poses = [None if np.isnan(w[0]) else w for w in self.witness]
            for r in range(len(self)):
                d = {
                    "kind": "region",
                    "edges": self.edges[r].tolist(),
                    "theta": self.theta[r].tolist(),
                    "cells": [{"theta": [a, b], "polygon": poly.tolist()} for a, b, poly in cells[r]],
                    "area": area[r],
                    "witness": None if wit_poses[r] is None else _witness_json(self.query, self.witness[r], self.witness_readings[r]),
                }
                if self.pose is not None:
                    d["pose"] = None if np.isnan(self.pose[r, 0]) else self.pose[r].tolist()
                    d["bbox"] = None if np.isnan(self.bbox[r, 0, 0]) else self.bbox[r].tolist()
                out.append(d)
        return out


register_block("region", RegionBlock)


# ----------------------------------------------------------------------
# from cells to regions
def _covering_arc(lo: np.ndarray, hi: np.ndarray) -> tuple[float, float]:
    """The shortest arc [a, b] (0 <= a < 2 pi, b - a <= 2 pi) covering the slices [lo, hi] (rad)."""
    a = np.mod(lo, TWO_PI)
    b = a + (hi - lo)
    if np.any(b - a >= TWO_PI):
        return float(a.min()), float(a.min()) + TWO_PI
    order = np.argsort(a)
    a, b = a[order], b[order]
    # Union of the slices on the circle (as intervals on [0, 4 pi)), then the largest gap.
    reach = np.maximum.accumulate(b)
    starts = np.concatenate([[True], a[1:] > reach[:-1]])
    run_lo = a[starts]
    run_hi = np.maximum.reduceat(b, np.flatnonzero(starts))
    if len(run_lo) == 1:
        return float(run_lo[0]), float(run_hi[0])
    # Gaps between consecutive runs, and the wrap-around gap.
    gaps = np.concatenate([run_lo[1:] - run_hi[:-1], [run_lo[0] + TWO_PI - run_hi[-1]]])
    g = int(np.argmax(gaps))
    if g == len(run_lo) - 1:
        return float(run_lo[0]), float(run_hi[-1])
    start = float(run_lo[g + 1])
    end = float(run_hi[g]) + TWO_PI
    return start, end


def _components(n: int, left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Connected components of the graph on n nodes with edges (left, right): labels 0..c-1,
    numbered in order of each component's first node."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    graph = coo_matrix((np.ones(len(left), dtype=np.int8), (left, right)), shape=(n, n))
    _, raw = connected_components(graph, directed=False)
    _, first = np.unique(raw, return_index=True)
    order = np.empty(len(first), dtype=np.int64)
    order[np.argsort(first)] = np.arange(len(first))
    return order[raw]


def _theta_overlap(lo1, hi1, lo2, hi2, slack: float = 1e-12) -> np.ndarray:
    """Whether slices [lo1, hi1] and [lo2, hi2] (rad) meet on the circle."""
    d = np.mod(lo2 - lo1, TWO_PI)
    return (d <= (hi1 - lo1) + slack) | (TWO_PI - d <= (hi2 - lo2) + slack)


#: Three or more readings: cells are clustered by their overlaps (exactly) as long as the
#: overlapping bounding boxes number at most this; beyond, as for two readings (runs of
#: consecutive slices of one edge pair), which bounds time and memory when wide bounds make
#: hundreds of thousands of cells that all overlap.  Either grouping keeps every cell: the
#: guarantee does not depend on it, only how the cells are presented.
CLUSTER_MAX_PAIRS = 4_000_000


def _slice_runs(cells: dict) -> np.ndarray:
    row, lo, hi = cells["row"], cells["lo"], cells["hi"]
    new = np.ones(len(lo), dtype=bool)
    new[1:] = (row[1:] != row[:-1]) | (lo[1:] > hi[:-1] + 1e-12)
    return np.cumsum(new) - 1


def group_cells(cells: dict, K: int, max_pairs: int = CLUSTER_MAX_PAIRS) -> np.ndarray:
    """Region label of each cell.

    Two readings: a region is a run of consecutive slices of one edge pair.
    Three or more: the clusters of cells that overlap in heading and position
    -- or, when more than ``max_pairs`` pairs of cells have overlapping
    bounding boxes, the runs of two readings (see :data:`CLUSTER_MAX_PAIRS`).
    Returns labels 0..r-1 in the cells' order (sorted first by pair and heading).
    """
    n = len(cells["lo"])
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    if K == 2:
        return _slice_runs(cells)
    import shapely

    polys = _cell_polygons(cells)
    tree = shapely.STRtree(polys)
    # In chunks of cells, so that the candidates are counted before they fill memory.
    step = max(64, max_pairs // n)
    lefts, rights, total = [], [], 0
    for a in range(0, n, step):
        part, other = tree.query(polys[a : a + step])
        part = part + a
        total += len(part)
        if total > max_pairs:
            return _slice_runs(cells)
        keep = part < other
        lefts.append(part[keep])
        rights.append(other[keep])
    left, right = np.concatenate(lefts), np.concatenate(rights)
    keep = _theta_overlap(cells["lo"][left], cells["hi"][left], cells["lo"][right], cells["hi"][right])
    left, right = left[keep], right[keep]
    keep = shapely.intersects(polys[left], polys[right])
    return _components(n, left[keep], right[keep])


def _cell_polygons(cells: dict):
    import shapely

    counts = np.diff(cells["start"])
    ring_ids = np.repeat(np.arange(len(counts)), counts)
    return shapely.polygons(shapely.linearrings(cells["xy"], indices=ring_ids))


def _reorder(cells: dict, order: np.ndarray) -> dict:
    """The cells in a new order, their vertices moved along (vectorised)."""
    counts = np.diff(cells["start"])[order]
    starts = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    out = {k: cells[k][order] for k in ("row", "edges", "lo", "hi")}
    out["start"] = starts
    out["xy"] = cells["xy"][csr_rows(cells["start"][order], counts)]
    return out


def build_regions(ws, query: Query, cells: dict, lo: np.ndarray, hi: np.ndarray, cast) -> RegionBlock:
    """The regions of a bounded-noise answer from its cells.

    ``cells``: the arrays of :func:`rangeloc.hazmat.cells.noise_cells`
    (row, edges, lo, hi, start, xy); ``lo``/``hi`` (K,): the true-distance
    bounds of each beam (m); ``cast(ws, origins, dirs, reach)``: ray casting (the least-squares fit
    of three or more readings).
    """
    K = len(query.rig)
    n = len(cells["lo"])
    row, lo_c = cells["row"], cells["lo"]
    # (The kernel emits each pair's cells by heading, pairs in order: sorted already, as a
    # linear check finds, where a sort of 1e5 cells was a tenth of the regions' time.)
    if not np.all((row[1:] > row[:-1]) | ((row[1:] == row[:-1]) & (lo_c[1:] >= lo_c[:-1]))):
        cells = _reorder(cells, np.lexsort((lo_c, row)))
    labels = group_cells(cells, K)
    r = int(labels.max()) + 1 if n else 0
    # Cells by region (stable: by pair and heading within; runs of slices already are).
    if np.any(labels[1:] < labels[:-1]):
        by = np.argsort(labels, kind="stable")
        cells = _reorder(cells, by)
        labels = labels[by]
    bounds = np.searchsorted(labels, np.arange(r + 1))
    first, last = bounds[:-1], bounds[1:] - 1
    edges = np.full((r, K), -1, dtype=np.int64)
    if r:
        # Per beam, the edge where every cell of the region agrees, else -1.
        e = cells["edges"]
        lo_e = np.minimum.reduceat(e, first, axis=0)
        hi_e = np.maximum.reduceat(e, first, axis=0)
        edges = np.where(lo_e == hi_e, lo_e, -1)
    if K == 2:
        # A region is a run of consecutive slices: from its first slice's start to its last's end.
        a = np.mod(cells["lo"][first], TWO_PI) if r else np.zeros(0)
        theta = np.column_stack([a, a + (cells["hi"][last] - cells["lo"][first])]) if r else np.zeros((0, 2))
    else:
        # (Regions of one cell, most of them, vectorised: the arc is the slice itself.)
        theta = np.empty((r, 2))
        one = first == last
        a = np.mod(cells["lo"][first[one]], TWO_PI)
        theta[one, 0] = a
        theta[one, 1] = a + np.minimum(cells["hi"][first[one]] - cells["lo"][first[one]], TWO_PI)
        for g in np.flatnonzero(~one):
            f, l = first[g], last[g]
            theta[g] = _covering_arc(cells["lo"][f : l + 1], cells["hi"][f : l + 1])
    witness, readings = _find_witnesses(ws, query, cells, bounds, lo, hi)
    pose = bbox = None
    if K >= 3 and r:
        vstart = cells["start"][first]
        bbox = np.zeros((r, 2, 3))
        bbox[:, 0, :2] = np.minimum.reduceat(cells["xy"], vstart, axis=0)
        bbox[:, 1, :2] = np.maximum.reduceat(cells["xy"], vstart, axis=0)
        bbox[:, 0, 2], bbox[:, 1, 2] = theta[:, 0], theta[:, 1]
        none = np.isnan(witness[:, 0])
        start = witness.copy()
        if none.any():
            centroids = _centroids(cells)
            counts = np.diff(bounds)
            mean_c = np.column_stack([np.add.reduceat(centroids[:, 0], first), np.add.reduceat(centroids[:, 1], first)]) / counts[:, None]
            start[none, :2] = mean_c[none]
        start[none, 2] = 0.5 * (theta[none, 0] + theta[none, 1])
        pose = fit_poses(ws, query, start, bbox, cast)
    cell_theta = np.column_stack([cells["lo"], cells["hi"]])
    return RegionBlock(query, edges, theta, labels, cell_theta, cells["start"], cells["xy"], witness, readings, pose, bbox)


def _centroids(cells: dict) -> np.ndarray:
    """Vertex centroid of each cell polygon, (n, 2) (inside: the polygons are convex)."""
    counts = np.diff(cells["start"])
    if len(counts) == 0:
        return np.zeros((0, 2))
    ids = np.repeat(np.arange(len(counts)), counts)
    sums = np.column_stack([np.bincount(ids, cells["xy"][:, 0], len(counts)), np.bincount(ids, cells["xy"][:, 1], len(counts))])
    return sums / counts[:, None]


#: Candidate cells per region tried in the witness search.
WITNESS_TRIES = 8


def _find_witnesses(ws, query: Query, cells: dict, bounds: np.ndarray, lo: np.ndarray, hi: np.ndarray):
    """Per region (cells ``bounds[g] .. bounds[g + 1] - 1``), a pose inside whose readings lie within the
    bounds, and its readings (NaN rows: none found): :func:`rangeloc.hazmat.witnesses.region_witnesses`,
    the on-walls poses only where every cell has a wall per beam."""
    rig = query.rig
    on_lines = not np.any(cells["edges"] < 0)
    return region_witnesses(bounds, cells, rig.origins, rig.angles, lo, hi, ws, edge_grid(ws), tol.BOX_MARGIN * max(ws.scale, 1.0),
                            tol.RAY_PARAM, WITNESS_TRIES, on_lines)


def fit_poses(ws, query: Query, start: np.ndarray, bbox: np.ndarray, cast, iterations: int = 8) -> np.ndarray:
    """Least-squares poses: minimise sum_k (reading_k(pose) - d_k)^2 from ``start`` (n, 3), kept within ``bbox``.

    Gauss-Newton; a step is taken only where it lowers the cost.  The Jacobian
    is that of the walls the rays hit (:func:`rangeloc.traits.reading_jacobian`;
    one ray cast per iteration, where central differences took seven; they agree
    except within a step of a wall's end, where the cost test still decides).
    """
    d = np.asarray(query.readings)
    rig = query.rig
    K = len(d)
    reach = np.full(K, 4.0 * max(float(d.max()), 1e-9) + ws.scale)
    P = start.copy()

    def cast_all(Q):
        """Residuals (n, K), costs (n,) and the Jacobians (n, K, 3) of the readings at poses Q."""
        n = len(Q)
        c, s = np.cos(Q[:, 2]), np.sin(Q[:, 2])
        ox = Q[:, 0, None] + c[:, None] * rig.origins[None, :, 0] - s[:, None] * rig.origins[None, :, 1]
        oy = Q[:, 1, None] + s[:, None] * rig.origins[None, :, 0] + c[:, None] * rig.origins[None, :, 1]
        t = Q[:, 2, None] + rig.angles[None, :]
        ux, uy = np.cos(t), np.sin(t)
        dist, edge = cast(ws, np.column_stack([ox.ravel(), oy.ravel()]), np.column_stack([ux.ravel(), uy.ravel()]),
                          np.tile(reach, n))
        dist, edge = dist.reshape(n, K), edge.reshape(n, K)
        hit = np.isfinite(dist) & (edge >= 0)
        res = np.where(hit, dist - d, 1e3 * ws.scale)
        nrm = ws.normals[np.where(hit, edge, 0)]
        u = np.stack([ux, uy], axis=-1)
        nu = nrm[..., 0] * ux + nrm[..., 1] * uy
        ok = hit & (np.abs(nu) > 1e-12)
        with np.errstate(divide="ignore", invalid="ignore"):
            J = reading_jacobian(nrm, u, np.stack([ox - Q[:, 0, None], oy - Q[:, 1, None]], axis=-1), np.where(ok, dist, 0.0))
        J[~ok] = 0.0  # (no wall, or one the ray runs along: no step from that beam)
        return res, np.sum(res * res, axis=1), J

    res, f, J_all = cast_all(P)
    # Poses whose last step was refused stop: from the same pose the same step follows.
    live = np.arange(len(P))
    for _ in range(iterations):
        Pl = P[live]
        J = J_all[live]
        JtJ = np.einsum("nki,nkj->nij", J, J) + 1e-12 * np.eye(3)
        Jtr = np.einsum("nki,nk->ni", J, res[live])
        try:
            step = -np.linalg.solve(JtJ, Jtr[..., None])[..., 0]
        except np.linalg.LinAlgError:
            break
        Q = Pl + step
        b = bbox[live]
        Q[:, 0] = np.clip(Q[:, 0], b[:, 0, 0], b[:, 1, 0])
        Q[:, 1] = np.clip(Q[:, 1], b[:, 0, 1], b[:, 1, 1])
        Q[:, 2] = np.clip(Q[:, 2], b[:, 0, 2], b[:, 1, 2])
        res_q, f_q, J_q = cast_all(Q)
        better = f_q < f[live]
        live = live[better]
        P[live], res[live], f[live], J_all[live] = Q[better], res_q[better], f_q[better], J_q[better]
        if len(live) == 0:
            break
    P[:, 2] = np.mod(P[:, 2], TWO_PI)
    return P
