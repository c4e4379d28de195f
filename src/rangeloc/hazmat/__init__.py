"""Low-level numeric kernels: the solver's steps, compiled, and their numpy helpers.

The hot loops are C++ (the extension module ``_core``, built by
``pip install .`` with nanobind and scikit-build-core).  Each step of the
algorithm in :mod:`rangeloc.solver` has its own source file and, beside it, a
thin Python module that states the step, documents the numerical contract and
calls the compiled kernel:

* :mod:`.grid` (``grid.cpp``) -- the uniform grid over the edges that every
  look-up goes through;
* :mod:`.pairs` (``pairs.cpp``) -- step 1, candidate edge pairs;
* :mod:`.curves` (``curves.cpp``) -- steps 2 and 3, the ellipses and segments
  of the pairs and the arcs where the six on-edge and facing conditions hold;
* :mod:`.roots` (``roots.hpp``) -- degree-1 roots in closed form and the proven
  isolation of degree-2 roots;
* :mod:`.blocking` (``blocking.cpp``) -- step 4, what no edge blocks;
* :mod:`.raycast` (``raycast.cpp``, ``raycast.hpp``) -- ray casting, and the
  edges near the hit paths of the three-or-more-readings search;
* :mod:`.cells` (``cells.cpp``) -- bounded noise: heading slices and convex
  polygons that hold every feasible pose;
* :mod:`.witnesses` (``witnesses.cpp``) -- bounded noise: a pose inside each
  region that reads within the bounds;
* :mod:`.areas` (``areas.cpp``) -- one reading: the region of positions.

Kernels release the GIL while they compute (the solver runs chunks of rows on
its threads) and return numpy arrays.  They read their tolerances from
:mod:`rangeloc.tolerance`, copied into the extension once, here.
:mod:`.trig` and :mod:`.intervals` are the vectorised numpy helpers of the
model layer.
"""

from __future__ import annotations

import os

from .. import tolerance as _tol
from . import _core

#: Threads that run the compiled kernels on chunks of rows (the kernels release the GIL).
THREADS = max(1, min(2, os.cpu_count() or 1))

_core.configure(
    min_piece=_tol.MIN_PIECE,
    ray_param=_tol.RAY_PARAM,
    tangent=_tol.TANGENT_RATIO,
    collinear=_tol.COLLINEAR,
    rounding=_tol.ROUNDING,
    cover=_tol.COVER_REL,
    parallel=_tol.PARALLEL_SIN,
    direction_ulps=float(_tol.DIRECTION_ULPS),
)
