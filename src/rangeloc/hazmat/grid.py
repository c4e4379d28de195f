"""The uniform grid over a workspace's edges: the index every kernel looks edges up in.

A grid of about one square cell per edge over the edges' bounding box; cell
``c = iy * nx + ix`` lists every edge whose bounding box meets it.  Look-ups
walk the cells a query region meets (a ray, a piece's oriented box, a hit
path's box) and deduplicate, so that a query finds the same candidates as an
STR-tree query of the same region would: every edge that can matter, plus a
few that the exact tests after it drop.  Per cell and per block of
``BLOCK x BLOCK`` cells the grid also keeps the bounding box of the edges
listed there, which lets the pair search (step 1) skip whole blocks.

Built in C++ (:class:`EdgeGrid`, ``grid.cpp``) in milliseconds, once per
workspace, and immutable: kernels on several threads share it.
"""

from __future__ import annotations

import weakref
from typing import TYPE_CHECKING

from ._core import EdgeGrid

if TYPE_CHECKING:
    from ..workspace import Workspace

__all__ = ["EdgeGrid", "edge_grid"]

_GRIDS: "weakref.WeakKeyDictionary[Workspace, EdgeGrid]" = weakref.WeakKeyDictionary()


def edge_grid(ws: "Workspace") -> EdgeGrid:
    """The workspace's edge grid, built on first use and kept as long as the workspace.

    Parameters
    ----------
    ws : Workspace
        Its edges ``ws.a``, ``ws.b`` ((m, 2), metres) are indexed.

    Returns
    -------
    EdgeGrid
        Cell size about ``sqrt(area / m)`` metres; ``x0``, ``y0``, ``inv``,
        ``nx``, ``ny`` and the arrays ``start``, ``items``, ``cell_boxes``,
        ``block_boxes`` (read-only views) describe it.
    """
    grid = _GRIDS.get(ws)
    if grid is None:
        grid = EdgeGrid(ws.a, ws.b)
        _GRIDS[ws] = grid
    return grid
