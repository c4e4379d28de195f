"""Witnesses of bounded-noise regions: a pose inside each region that reads within the bounds.

Step of the bounded-noise solver after the cells (:mod:`.cells`) are grouped
into regions (:func:`rangeloc.regions.build_regions`).  The compiled kernel
``_core.region_witnesses`` (``witnesses.cpp``) searches, per region:

1. up to ``tries`` of its cells, evenly spread over the region, the middle
   ones first (far from its trimmed ends): the pose at the cell polygon's
   vertex centroid (inside: the polygons are convex) and the slice's middle
   heading;
2. where none of those is accepted and ``on_lines`` is set (every cell has a
   wall per beam), the same cells' poses at the mid-slice heading whose first
   two beams end on the cell's walls at the middle of their bounds, where
   they fall in the cell: on the feasible poses themselves where the walls
   are not blocked, which a thin region's centroids miss.

A pose is accepted when every beam's first wall, ray-cast at its nominal
direction (:func:`.raycast.ray_first_hits`'s rule, up to ``hi * (1 + 1e-9) +
1e-9``), lies within [lo, hi] of the beam, and every beam origin is in free
space (:func:`in_free_space`).  The first accepted candidate in that order is
the region's witness; a region without one gets NaN rows (the regions are
supersets: a region may hold no feasible pose at all).  The numpy version of
the same search is the reference of the tests
(``tests/kernel_reference.py``).
"""

from __future__ import annotations

import numpy as np

from . import THREADS, _core
from .grid import EdgeGrid


def region_witnesses(
    bounds: np.ndarray,
    cells: dict,
    origins: np.ndarray,
    angles: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    ws,
    grid: EdgeGrid,
    pad: float,
    ray_param: float,
    tries: int,
    on_lines: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """A witness pose per region, and its readings.

    Parameters
    ----------
    bounds : (r + 1,) int
        Region g owns cells ``bounds[g] .. bounds[g + 1] - 1``.
    cells : dict
        The cell arrays (:func:`.cells.noise_cells`): ``lo``, ``hi`` (n,)
        heading slices (rad), ``start`` (n + 1,) and ``xy`` (v, 2) the
        polygons (m), ``edges`` (n, K) each beam's wall.
    origins : (K, 2) float
        Body-frame beam origins, metres.
    angles : (K,) float
        Beam directions relative to the heading, radians.
    lo, hi : (K,) float
        Bounds of each beam's true distance, metres.
    ws : Workspace
        Its edges ``a``, ``b``, ``normals`` and ``offsets``.
    grid : EdgeGrid
        The grid of those edges.
    pad, ray_param : float
        Ray casting's corridor growth (m) and end slack (see
        :func:`.raycast.ray_first_hits`).
    tries : int
        Cells per region tried.
    on_lines : bool
        Whether to try the on-walls poses too (step 2).

    Returns
    -------
    witness : (r, 3) float
        x, y (m), theta in [0, 2 pi) (rad); NaN rows where none was found.
    readings : (r, K) float
        The witness's ray-cast distances, metres (NaN likewise).
    """
    f64 = lambda x: np.ascontiguousarray(x, dtype=float)  # noqa: E731
    return _core.region_witnesses(
        np.ascontiguousarray(bounds, dtype=np.int64), f64(cells["lo"]), f64(cells["hi"]),
        np.ascontiguousarray(cells["start"], dtype=np.int64), f64(cells["xy"]).reshape(-1, 2),
        np.ascontiguousarray(cells["edges"], dtype=np.int64), f64(origins), f64(angles), f64(lo), f64(hi),
        ws.a, ws.b, f64(ws.normals), f64(ws.offsets), grid, float(pad), float(ray_param), int(tries), bool(on_lines), THREADS,
    )


def in_free_space(points: np.ndarray, a: np.ndarray, b: np.ndarray, grid: EdgeGrid) -> np.ndarray:
    """Whether each point (n, 2) lies inside the rings whose edges are ``a``, ``b`` (m, 2).

    An odd number of edges cross the horizontal half-line from the point
    towards the nearer side of ``grid`` (one end strictly above the line,
    the other not: a vertex on it counts once).  Free space is the inside of
    the workspace's rings, so this is :meth:`Workspace.contains` off the
    boundary; a point on an edge gets either answer.
    """
    return _core.in_free_space(np.ascontiguousarray(points, dtype=float).reshape(-1, 2), a, b, grid).astype(bool)
