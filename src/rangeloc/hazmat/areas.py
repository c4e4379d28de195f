"""Kernels of the single-reading area (C++, ``areas.cpp``): thin wrappers.

The geometry, the stages and their guarantees are described in
:mod:`rangeloc.areas`; this module hands the workspace to the compiled
kernels and their tables back as numpy arrays.

Curve tables (one row per candidate boundary curve):

* ``cf`` (n, 10) float: ``ox, oy, dx, dy, r, nx, ny, c, t0, t1`` -- a line is
  ``o + t d`` (d unit); a circle ``o + r (cos t, sin t)``; a conchoid
  ``o + (T(t) - r) w(t)`` with ``w(t) = (cos t, sin t)`` and
  ``T(t) = c / (n . w(t))`` (pole o, base line ``n . (x - o) = c``, n the
  free-side normal of the base wall); ``[t0, t1]`` the parameter range.
  A conchoid's ``c`` is measured from its pole, not from the origin as the
  JSON's ``offset`` is (``c = offset - n . o``): a pole micrometres from its
  base wall's line far from the origin would otherwise lose that distance
  to the cancellation of two offsets of kilometres.
* ``ci`` (n, 4) int: ``kind`` (:data:`LINE`, :data:`CIRCLE`,
  :data:`CONCHOID`), ``role`` (index in :data:`ROLES`), ``edge`` (the wall of
  a wall, parallel line, grazing line or conchoid; -1 for circles) and
  ``vertex`` (the vertex of a circle, conchoid pole or grazing line, as the
  index of the edge starting there; -1 for walls and parallel lines).
"""

from __future__ import annotations

import weakref

import numpy as np

from .. import tolerance as tol
from . import _core
from .grid import edge_grid

LINE, CIRCLE, CONCHOID = 0, 1, 2
#: Curve kinds by code, as the JSON names them.
KINDS = ("line", "circle", "conchoid")
#: Roles by code: what a curve is the locus of (see :mod:`rangeloc.areas`).
ROLES = ("wall", "parallel", "grazing", "vertex", "occlusion", "bitangent")
WALL, PARALLEL, GRAZING, VERTEX, OCCLUSION, BITANGENT = range(6)

_core.area_configure(ray_param=tol.RAY_PARAM, tangent_angle=tol.AREA_TANGENT_ANGLE, probe_floor=tol.AREA_PROBE_FLOOR,
                     direction_ulps=float(tol.DIRECTION_ULPS))

_MAPS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _f(x) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=float)


def _i(x) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=np.int64)


def area_map(ws):
    """The workspace as the area kernels read it (built once per workspace)."""
    held = _MAPS.get(ws)
    if held is None:
        prev, nxt = ws.ring_neighbours
        arrays = [_f(x) for x in (ws.a, ws.b, ws.normals)]
        m = _core.AreaMap(*arrays, prev, nxt, edge_grid(ws), float(ws.scale))
        # The kernel object reads these arrays in place: they live as long as it does.
        held = _MAPS[ws] = (m, arrays, prev, nxt)
    return held[0]


def curves(ws, r_lo: float, r_hi: float, lo: int, hi: int, min_len: float):
    """Candidate curves of edges lo..hi (and the vertices at their starts): (cf, ci, split curve, split t)."""
    return _core.area_curves(area_map(ws), float(r_lo), float(r_hi), int(lo), int(hi), float(min_len))


def prune(ws, cf: np.ndarray, ci: np.ndarray, known_c: np.ndarray, known_t: np.ndarray, margin: float):
    """The curves without the arcs of vertex circles where a crossing only passes from one edge to the next.

    There (the position strictly in front of both edges at the vertex, the
    distance running monotonically along them through it) the position is
    inside the region on both sides: never boundary (see ``prune_circle``
    in ``areas.cpp``).  The arcs are shrunk by ``margin`` metres (of arc)
    at each end.  Returns (cf, ci) of the kept pieces (rows of the source curves
    with their parameter ranges cut; by curve, then along it) and the known
    junctions renumbered to them (known_c, known_t).
    """
    src, t0, t1, kc, kt = _core.area_prune(area_map(ws), cf, ci, _i(known_c), _f(known_t), float(margin))
    out_f = cf[src]
    out_f[:, 8] = t0
    out_f[:, 9] = t1
    return out_f, ci[src], kc, kt


def splits(cf: np.ndarray, ci: np.ndarray, known_c: np.ndarray, known_t: np.ndarray, tol_chord: float, snap: float, newton: float,
           threads: int = 1):
    """The curves cut at their crossings, T-junctions and known junctions.

    Returns the stretches (curve, t0, t1, p0 (n, 2), p1 (n, 2)), t0 <= t1,
    ordered by curve then along it; their polylines (points (m, 2), the curve
    parameter of each point (m,) -- interior points lie exactly on the curve
    -- and starts (n + 1,): stretch k is ``points[starts[k]:starts[k + 1]]``,
    chords within ``tol_chord`` of the curve, meeting other stretches'
    polylines only at end points); and counters [crossings, approximate
    crossings, T-junctions].  The kernel runs on ``threads`` threads of its own.
    """
    return _core.area_splits(cf, ci, _i(known_c), _f(known_t), float(tol_chord), float(snap), float(newton), int(threads))


def arrangement(cf, ci, curve, t0, t1, p0, p1, lines, line_t, line_starts, snap: float, min_len: float, r_min: float,
                offset_max: float, scale: float, tol_chord: float):
    """The stretches' arrangement: (origin vertex per half-edge, its coordinates, next, cycle, probes, vertex count)."""
    return _core.area_arrangement(cf, ci, _i(curve), _f(t0), _f(t1), _f(p0), _f(p1), _f(lines), _f(line_t), _i(line_starts),
                                  float(snap), float(min_len), float(r_min), float(offset_max), float(scale), float(tol_chord))


def boundary(cf, ci, curve, lines, line_starts, origin, origin_xy, nxt, cycle, cycle_in):
    """The region's boundary as simple rings: (coordinates, ring starts, stretches, directions, stretch starts, cycles)."""
    return _core.area_boundary(cf, ci, _i(curve), _f(lines), _i(line_starts), _i(origin), _f(origin_xy), _i(nxt), _i(cycle),
                               np.ascontiguousarray(cycle_in, dtype=bool))


def member(ws, points: np.ndarray, r_lo: float, r_hi: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Whether a wall point at a distance in [r_lo, r_hi] is visible from each point (n, 2).

    Returns (in (n,) bool, hit (n, 2) -- such a wall point, NaN where none --,
    edge (n,) -- its edge, -1 where none).
    """
    pts = _f(np.asarray(points, dtype=float).reshape(-1, 2))
    inside, hit, edge = _core.area_member(area_map(ws), pts, float(r_lo), float(r_hi))
    return inside.astype(bool), hit, edge


def visibility(ws, x: float, y: float, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Visibility of (x, y) within ``radius``: angular pieces (n, 2) from 0 to 2 pi and their first walls (-1: none)."""
    return _core.area_visibility(area_map(ws), float(x), float(y), float(radius))
