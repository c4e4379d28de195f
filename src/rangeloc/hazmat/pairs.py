"""Step 1 of the solver: the edge pairs that can carry a locus.

Beam 1 hits edge i at p, beam 2 hits edge j at q, and ``|q - p| = D`` is fixed
by the rig and the readings (``D = |g2 - g1|``, g the body-frame hit points).
A pair (i, j) is kept when

* D lies in the pair's distance range: the smallest distance between the two
  segments is at most D and the largest (between end points) at least D,
  within ``slack`` metres;
* both walls can face their rays: with ``d = q - p = R(theta) w`` the facing
  conditions read ``d . m1[i] >= 0`` and ``d . m2[j] >= 0`` (m1, m2: the
  free-side normals turned into the frame of w, see the solver), so some
  p on i and q on j must satisfy each, within ``face_slack`` metres.

Only edges j whose bounding box meets edge i's box grown by D are looked at
(from :class:`~rangeloc.hazmat.grid.EdgeGrid`); blocks of grid cells and
cells whose edges all fail the distance or the first facing condition are
skipped whole.  The filter only drops pairs that provably carry no locus
(``tests/test_kernels.py`` checks the dropped pairs against stage 1).
"""

from __future__ import annotations

import numpy as np

from . import _core
from .grid import EdgeGrid


def candidate_pairs(
    a: np.ndarray,
    b: np.ndarray,
    D: float,
    slack: float,
    m1: np.ndarray,
    m2: np.ndarray,
    face_slack: float,
    grid: EdgeGrid,
    lo_row: int,
    hi_row: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Ordered edge pairs (i, j), i in [lo_row, hi_row), that can carry a locus.

    Parameters
    ----------
    a, b : (m, 2) float
        Edge end points, metres.
    D : float
        Distance between the two hit points, metres.
    slack : float
        Tolerance of the distance range, metres.
    m1, m2 : (m, 2) float
        Beam 1's and beam 2's facing directions per edge (unit vectors).
    face_slack : float
        Tolerance of the facing conditions, metres.
    grid : EdgeGrid
        The grid of the same edges.
    lo_row, hi_row : int
        The rows i to search (chunks of rows run on several threads).

    Returns
    -------
    i, j : (n,) int64
        Sorted by (i, j).
    """
    return _core.candidate_pairs(a, b, D, slack, m1, m2, face_slack, grid, lo_row, hi_row)
