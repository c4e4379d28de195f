"""One reading: the region of positions from which some heading reads it.

The query
---------
One beam (:meth:`rangeloc.Rig.single`) reads the distance ``D`` to the
first wall along its ray, at an unknown heading.  The answer is the set of
positions p in free space from which *some* heading's first hit is at
distance D -- with bounded noise (:class:`rangeloc.Noise`), at a distance in
``[D - b, D + b]``, ``b = abs + rel * D``.  It is two-dimensional: a union of
faces with holes, each returned as an :class:`Area`.

Membership (the predicate everything is decided by)
---------------------------------------------------
p is in the region exactly when some wall point q with ``|p - q|`` in
``[R_lo, R_hi]`` is *visible* from p: the open segment pq lies in free space
and reaches q's wall from its free side (then p is in free space too).  With
``R_lo = R_hi = R`` that is a visible point where the circle of radius R
about p crosses a wall.  With noise it is a visible crossing of either
circle, or, when the whole visible stretch lies inside the annulus, a visible
vertex or a visible shadow point (where the ray grazing an occluding vertex
lands) inside it.  (:func:`rangeloc.hazmat.areas.member`.)

The boundary
------------
The number of visible crossings of the circle of radius R about p changes
only where p crosses one of these curves (so the region's boundary lies on
them):

* ``line``, role ``parallel``: points at distance R from a wall, on its free
  side, whose perpendicular foot is visible (a crossing pair appears where
  the circle touches the wall);
* ``circle``, role ``vertex``: radius R about a vertex that p sees (a
  crossing passes through the vertex);
* ``conchoid``, role ``occlusion``: the ray from p grazes an occluding vertex
  v and hits wall e at distance R from p (a crossing on e goes behind v).
  With pole v, unit direction ``w(phi)`` of the ray and
  ``T(phi) = (c_e - n_e . v) / (n_e . w(phi))`` the distance from v to e's
  line along it: ``p(phi) = v + (T(phi) - R) w(phi)``, for T < R;
* ``line``, role ``grazing``: the extension of a wall beyond an end where the
  next wall turns away (the wall is seen edge-on: it appears or disappears
  whole, and with it whatever the line meets past the far end of the wall's
  collinear chain when that end is an occluding vertex it goes on by: walls
  on the same line across a gap, and, with noise, the wall it lands on);
* ``line``, role ``wall``: the walls themselves (free space ends there).

With noise the candidates are those of ``R_lo`` and ``R_hi`` (parallel lines
at ``R_hi`` only).

The algorithm
-------------
1. *Curves* (C++, :func:`~rangeloc.hazmat.areas.curves`).  Every candidate
   curve is trimmed to where its feature exists: parallel lines to the feet
   whose perpendicular is free (blockers clipped to the rectangle of the
   wall and R); circles and conchoids from the visibility of each vertex
   within R (an angular sweep): circles where no wall is within R, conchoids
   where the ray grazes the vertex (both it and its reverse in the free cone),
   hits wall e within R and the reverse ray is free for ``R - T`` (a convex
   condition, solved for its roots); grazing lines up to the first wall.
   Unless ``prune=False`` (see :data:`PRUNE`), vertex
   circles lose the arcs where the crossing through the vertex only
   passes from one of its edges to the other (C++ ``area_prune``: the
   position is strictly in front of both edges and the distance runs
   monotonically along them through the vertex; then a visible wall point
   at distance R is there on both sides of the circle, which is never
   boundary there).
2. *Splits* (C++).  The curves are sampled into polylines with chords within
   half the tolerance (exact bounds of the second derivative: ``r`` for
   circles, ``h sec a (2 sec^2 a - 1) + 2 h sec a |tan a| + max(R, h sec a)``
   for conchoids).  Crossings of chords of different curves are found on a
   uniform grid and refined by Newton steps on the exact curves; end points
   of curves (and known junctions: where parallel lines end tangent to
   circles and conchoids) that lie on another curve split it there.  End
   points are thus roots of the curve-curve equations, never samples.
3. *Faces* (C++).  The stretches between consecutive splits form a planar
   arrangement (half-edges sorted about each vertex by angle, tangent ones by
   curvature).  Each face is decided by the membership predicate at one probe
   point just inside it (beside the exact curve, away from the vertices,
   which are only within the chords' error of the exact crossings), so the
   answer is consistent by construction: the boundary is the set of
   half-edges between in- and out-faces, chained into rings (exteriors
   counter-clockwise, holes clockwise), cut into simple loops where a face
   pinches at a point.
4. *Polygons* (shapely).  Rings are sampled within half the tolerance; holes
   go to the smallest exterior containing them; a polygon whose chords cross
   (two exact curves closer than the chords' error) is repaired by GEOS
   (``make_valid``, structure method).  One :class:`Area` per face.

Guarantee: every polygon is valid and within ``tolerance`` (Hausdorff) of the
exact boundary, up to faces thinner than the tolerance; every point farther
than the tolerance from the boundary is classified exactly by the predicate.
The witness of each face is a pose in it with a visible hit at the reading's
distance, checked by ray casting.

Output in ``rangeloc-loci/1``: ``{"kind": "area", "edges": [e],
"coordinates": [exterior, hole, ...], "tolerance": t, "area": m2, "curves":
[...], "witness": {...}}``, see :meth:`AreaBlock.to_json`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
import shapely

from . import tolerance as tol
from .errors import InputError
from .hazmat import areas as kernels
from .hazmat.raycast import first_hits, first_hits_near
from .loci import Locus, LocusBlock, Query, Witness, _no_gc, csr_rows, records, register_block
from .noise import Noise, as_noise
from .workspace import Workspace

TWO_PI = 2.0 * math.pi

#: Runs ``fn(lo, hi)`` over chunks of range(n), in order: [(lo, result), ...]
#: (the solver passes its kernel-thread runner).
ChunkRunner = Callable[[int, Callable[[int, int], object]], list]


def _serial(n: int, fn: Callable[[int, int], object]) -> list:
    return [(0, fn(0, n))]


def reading_bounds(reading: float, noise: Noise | None) -> tuple[float, float]:
    """The true distances a reading allows, metres: (R_lo, R_hi); equal without noise."""
    noise = as_noise(noise)
    if noise is None:
        return float(reading), float(reading)
    return noise.interval(reading)


# ----------------------------------------------------------------------
# the query
def single_reading_area(
    ws: Workspace, query: Query, tolerance: float | None = None, run: ChunkRunner | None = None, threads: int = 1,
    prune: bool | None = None
) -> tuple["AreaBlock", dict]:
    """Every position from which some heading reads ``query.readings[0]`` (within its noise).

    Parameters
    ----------
    ws : Workspace
    query : Query
        A one-beam query (:meth:`rangeloc.Rig.single`), reading in metres,
        optional noise bounds.
    tolerance : float, optional
        Largest Hausdorff distance (metres) between the returned polygons and
        the exact boundary; default :data:`rangeloc.tolerance.AREA_TOLERANCE`.
    run : callable, optional
        Chunk runner for the kernel threads (default: serial).
    threads : int
        Threads of the splitting kernel (which runs its own).
    prune : bool, optional
        Drop the arcs of vertex circles where a crossing only passes from
        one edge to the next (they are never boundary); default
        :data:`PRUNE`.

    Returns
    -------
    (AreaBlock, dict)
        One area per connected face, and counters of the stages.
    """
    t_all = time.perf_counter()
    tol_out = tol.AREA_TOLERANCE if tolerance is None else float(tolerance)
    if not (math.isfinite(tol_out) and tol_out > 0):
        raise InputError(f"tolerance must be a positive distance in metres, got {tolerance!r}")
    run = run or _serial
    r_lo, r_hi = reading_bounds(query.readings[0], query.noise)
    scale = 1.0 + ws.scale
    snap = tol.AREA_SNAP * scale
    chord = 0.5 * tol_out
    stats: dict = {}
    clock = {"t": time.perf_counter()}

    def lap(name: str) -> None:
        now = time.perf_counter()
        stats[f"{name}_seconds"] = now - clock["t"]
        clock["t"] = now

    # 1. candidate curves, in chunks of edges
    parts = run(ws.n_edges, lambda lo, hi: kernels.curves(ws, r_lo, r_hi, lo, hi, tol.AREA_MIN_STRETCH * scale))
    cf = np.concatenate([p[0] for _, p in parts]) if parts else np.zeros((0, 10))
    ci = np.concatenate([p[1] for _, p in parts]) if parts else np.zeros((0, 4), dtype=np.int64)
    offsets = np.cumsum([0] + [len(p[0]) for _, p in parts])
    known_c = np.concatenate([p[2] + off for (_, p), off in zip(parts, offsets)]) if parts else np.zeros(0, dtype=np.int64)
    known_t = np.concatenate([p[3] for _, p in parts]) if parts else np.zeros(0)
    cf, ci, known_c, known_t, dropped = _without_repeated_bitangents(cf, ci, known_c, known_t, snap)
    stats["curves"] = int(len(cf))
    stats["repeated_bitangents"] = dropped
    lap("curves")
    # 1a. arcs of vertex circles where a crossing passes from one edge to the next are never boundary: dropped
    if (PRUNE if prune is None else prune) and len(cf):
        cf, ci, known_c, known_t = kernels.prune(ws, cf, ci, known_c, known_t, PRUNE_MARGIN * chord)
        stats["pruned_curves"] = int(len(cf))
    lap("prune")
    # 2. crossings and T-junctions: the curves cut into stretches
    curve, t0, t1, p0, p1, lines, line_t, line_starts, counters = kernels.splits(cf, ci, known_c, known_t, chord, snap, tol.AREA_NEWTON * scale, threads)
    stats["crossings"], stats["approximate_crossings"], stats["t_junctions"] = (int(c) for c in counters)
    stats["stretches"] = int(len(curve))
    lap("splits")
    # 3. the arrangement of the stretches, its faces decided by the membership predicate
    origin, origin_xy, nxt, cycle, probes, n_vertices = kernels.arrangement(
        cf, ci, curve, t0, t1, p0, p1, lines, line_t, line_starts, snap, tol.AREA_MIN_STRETCH * scale, r_lo if r_lo > 0 else r_hi,
        tol.AREA_PROBE * tol_out, ws.scale, chord
    )
    stats["vertices"] = int(n_vertices)
    stats["faces"] = int(len(probes))
    lap("arrangement")
    chunks = run(len(probes), lambda lo, hi: kernels.member(ws, probes[lo:hi], r_lo, r_hi))
    cycle_in = np.concatenate([c[0] for _, c in chunks]) if chunks else np.zeros(0, dtype=bool)
    cycle_hit = np.concatenate([c[1] for _, c in chunks]) if chunks else np.zeros((0, 2))
    cycle_edge = np.concatenate([c[2] for _, c in chunks]) if chunks else np.zeros(0, dtype=np.int64)
    stats["faces_in"] = int(cycle_in.sum())
    lap("classify")
    coords, ring_start, ring_curve, ring_dir, curve_start, ring_cycle = kernels.boundary(
        cf, ci, curve, lines, line_starts, origin, origin_xy, nxt, cycle, cycle_in
    )
    lap("boundary")
    block = _assemble(ws, query, tol_out, snap, (r_lo, r_hi), cf, ci, curve, t0, t1, coords, ring_start, ring_curve, ring_dir, curve_start,
                      probes[ring_cycle] if len(ring_cycle) else np.zeros((0, 2)), cycle_hit[ring_cycle] if len(ring_cycle) else np.zeros((0, 2)),
                      cycle_edge[ring_cycle] if len(ring_cycle) else np.zeros(0, dtype=np.int64), stats)
    lap("polygons")
    stats["areas"] = len(block)
    stats["unverified_witnesses"] = int(getattr(block, "unverified_witnesses", 0))
    stats["area_seconds"] = time.perf_counter() - t_all
    return block, stats


#: Whether single_reading_area prunes vertex circles by default.  (It was off
#: for most of 25 Dec.  On ROS's turtlebot3_world at D = 0.491643395314182 m
#: the pruned arrangement lost a hole: a probe in a lens of two nearly
#: tangent circles the polylines did not see, fixed by probes clear of every
#: polyline.  On willow turned 45 degrees at (3000, -2000), D = 12.829 m
#: +- 1 cm, a pruned circle piece was boundary: a pole hid part of the
#: vertex's wall, which the pruning argument assumes seen; circles of
#: vertices whose walls carry a conchoid are now kept whole.)  Pruning saves
#: 5 % of the stretches and 8-16 % of a query's time on office-1000.
PRUNE = True
#: The pruned arcs of vertex circles are shrunk at each end by this many
#: chords' errors (half the tolerance): their ends lie on other curves.
PRUNE_MARGIN = 20.0


def _without_repeated_bitangents(cf: np.ndarray, ci: np.ndarray, known_c: np.ndarray, known_t: np.ndarray, snap: float):
    """The curves with one bitangent piece per segment of the plane: (cf, ci, known_c, known_t, count dropped).

    With noise, a row of corners on one line (an occupancy grid's walls lie on grid lines)
    gives the same piece of that line from every pair of its corners: the stretch of wall
    seen past the row vanishes at one place, whichever corner the ray grazes first.  On
    stata_basement 500 copies of a 2 cm piece, equal to rounding, crossed one another
    into 80,000 stretches of 1e-16 m (36 s of a 37 s query).  A copy adds no boundary, so
    pieces whose two end points fall in the same cells of the vertex snap grid are kept once
    (copies split by a cell's side stay: harmless).
    """
    bit = np.flatnonzero((ci[:, 0] == kernels.LINE) & (ci[:, 1] == kernels.BITANGENT))
    if len(bit) < 2:
        return cf, ci, known_c, known_t, 0
    a, b = _curve_points(cf, ci, bit, cf[bit, 8]), _curve_points(cf, ci, bit, cf[bit, 9])
    first = (a[:, 0] < b[:, 0]) | ((a[:, 0] == b[:, 0]) & (a[:, 1] <= b[:, 1]))
    lo, hi = np.where(first[:, None], a, b), np.where(first[:, None], b, a)
    key = np.floor(np.column_stack([lo, hi]) / snap).astype(np.int64)
    _, keep_at = np.unique(key, axis=0, return_index=True)
    if len(keep_at) == len(bit):
        return cf, ci, known_c, known_t, 0
    keep = np.ones(len(cf), dtype=bool)
    keep[bit] = False
    keep[bit[keep_at]] = True
    new_index = np.cumsum(keep) - 1
    on_kept = keep[known_c] if len(known_c) else np.zeros(0, dtype=bool)
    return cf[keep], ci[keep], new_index[known_c[on_kept]], known_t[on_kept], int(len(bit) - len(keep_at))


def _curve_points(cf: np.ndarray, ci: np.ndarray, c: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Points (n, 2) of curves c at parameters t (vectorised; the kernels' formulas)."""
    f = cf[c]
    kind = ci[c, 0]
    out = f[:, 0:2] + t[:, None] * f[:, 2:4]
    cir = kind == kernels.CIRCLE
    out[cir] = f[cir, 0:2] + f[cir, 4:5] * np.column_stack([np.cos(t[cir]), np.sin(t[cir])])
    con = kind == kernels.CONCHOID
    if con.any():
        w = np.column_stack([np.cos(t[con]), np.sin(t[con])])
        n = f[con, 5:7]
        T = f[con, 7] / np.einsum("ij,ij->i", n, w)
        out[con] = f[con, 0:2] + (T - f[con, 4])[:, None] * w
    return out


def _assemble(ws, query, tol_out, snap, bounds, cf, ci, curve, t0, t1, coords, ring_start, ring_curve, ring_dir, curve_start,
              ring_probe, ring_hit, ring_edge, stats) -> "AreaBlock":
    """Rings -> faces (exterior and holes) -> one area each, with curves and witnesses (snap: the
    arrangement's vertex snap distance, metres)."""
    n_rings = len(ring_start) - 1
    if n_rings == 0:
        return AreaBlock.empty(query, tol_out)
    x, y = coords[:, 0], coords[:, 1]
    # signed areas by the shoelace formula, ring by ring (rings are closed)
    cross = x[:-1] * y[1:] - x[1:] * y[:-1]
    starts = ring_start[:-1]
    ends = ring_start[1:] - 1  # index of each ring's closing point
    csum = np.concatenate([[0.0], np.cumsum(cross)])
    signed = 0.5 * (csum[ends] - csum[starts])
    count = ring_start[1:] - ring_start[:-1]
    lsum = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])
    perimeter = lsum[ends] - lsum[starts]
    # Rings enclosing no area bound nothing: zero-width faces between coincident curves,
    # narrower (twice the area over the perimeter) than the distance at which the
    # arrangement's vertices are one (stata_basement: rings of 1e-15 m2 along a wall were
    # answer faces and holes of none).
    alive = (count >= 4) & (np.abs(signed) > np.maximum(1e-9 * tol_out * tol_out, 0.5 * snap * perimeter))
    ext = np.flatnonzero(alive & (signed > 0))
    holes = np.flatnonzero(alive & (signed < 0))
    owner = np.full(n_rings, -1, dtype=np.int64)
    owner[ext] = ext
    ring_geoms = np.empty(n_rings, dtype=object)
    live = np.flatnonzero(alive)
    if len(live):
        ids = np.repeat(np.arange(len(live)), count[live])
        ring_geoms[live] = shapely.linearrings(coords[csr_rows(ring_start[live], count[live])], indices=ids)
    if len(ext) and len(holes):
        ext_polys = shapely.polygons(ring_geoms[ext])
        inner = shapely.point_on_surface(shapely.polygons(ring_geoms[holes]))
        # the points in a tree, each exterior asking which it contains: shapely prepares
        # the querying geometry (one point-in-polygon index per exterior, not a full
        # test of a large exterior per point)
        ex_idx, hi_idx = shapely.STRtree(inner).query(ext_polys, predicate="contains")
        # each hole's owner: the smallest exterior around it that is larger than it (ties: the first)
        area_ext = signed[ext]
        fits = area_ext[ex_idx] > -signed[holes[hi_idx]]
        ex_idx, hi_idx = ex_idx[fits], hi_idx[fits]
        pick = np.lexsort((ex_idx, area_ext[ex_idx], hi_idx))
        ex_idx, hi_idx = ex_idx[pick], hi_idx[pick]
        head = np.concatenate([[True], hi_idx[1:] != hi_idx[:-1]]) if len(hi_idx) else np.zeros(0, dtype=bool)
        best = np.full(len(holes), -1, dtype=np.int64)
        best[hi_idx[head]] = ex_idx[head]
        ok = best >= 0
        owner[holes[ok]] = ext[best[ok]]
        stats["orphan_holes"] = int((~ok).sum())
    # each face's rings, exterior first, then its holes in increasing order; faces in the order of their exteriors
    owned = holes[owner[holes] >= 0]
    member = np.concatenate([ext, owned])
    member_face = np.concatenate([np.arange(len(ext)), np.searchsorted(ext, owner[owned])])
    is_hole = np.arange(len(member)) >= len(ext)
    order = np.lexsort((member, is_hole, member_face))
    member, member_face = member[order], member_face[order]
    bounds_of = np.concatenate([[0], np.cumsum(np.bincount(member_face, minlength=len(ext)))]).astype(np.int64)
    faces = [(int(member[bounds_of[f]]), member[bounds_of[f] + 1:bounds_of[f + 1]].tolist()) for f in range(len(ext))]
    polys = shapely.polygons(ring_geoms[member], indices=member_face) if len(ext) else []
    valid = shapely.is_valid(polys) if len(polys) else np.zeros(0, dtype=bool)
    stats["repaired_faces"] = int((~valid).sum())
    out_polys, out_rings = [], []
    for poly, ok, (e, hs) in zip(polys, valid, faces):
        ring_ids = [e] + hs
        if ok:
            out_polys.append(poly)
            out_rings.append(ring_ids)
            continue
        fixed = shapely.make_valid(poly, method="structure", keep_collapsed=False)
        for part in shapely.get_parts(fixed):
            if part.geom_type == "Polygon" and part.area > 0:
                out_polys.append(part)
                out_rings.append(ring_ids)
            elif part.geom_type == "MultiPolygon":
                for q in part.geoms:
                    out_polys.append(q)
                    out_rings.append(ring_ids)
    return AreaBlock.build(ws, query, tol_out, bounds, out_polys, out_rings, cf, ci, curve, t0, t1, ring_curve, ring_dir, curve_start,
                           ring_probe, ring_hit, ring_edge)


# ----------------------------------------------------------------------
# headings at a position
def headings(workspace: Workspace, position: Sequence[float], reading: float, noise: Noise | None = None) -> np.ndarray:
    """Headings at ``position`` whose first hit reads ``reading`` (within the noise bounds).

    Parameters
    ----------
    workspace : Workspace
    position : (x, y)
        Metres, in free space.
    reading : float
        Metres, finite and positive.
    noise : Noise, optional
        Reading bounds (``abs`` m, ``rel``); the heading noise does not apply
        to a single beam.

    Returns
    -------
    numpy.ndarray, shape (n, 2)
        Heading intervals ``[lo, hi]`` in radians, ``0 <= lo < 2 pi``,
        ``lo <= hi < lo + 2 pi``, sorted by ``lo``.  Without noise the
        headings are isolated: each interval has ``lo == hi`` (an exact root:
        the direction in which the ray, within one stretch of constant first
        wall, meets it at distance ``reading``).

    Raises
    ------
    InputError
        A position outside free space, or a reading that is not a finite
        positive distance.
    """
    x, y = (float(v) for v in position)
    if not (math.isfinite(x) and math.isfinite(y)):
        raise InputError(f"position must be finite numbers, got {tuple(position)!r}")
    reading = float(reading)
    if not (math.isfinite(reading) and reading > 0):
        raise InputError(f"reading must be a finite positive distance, got {reading!r}")
    if not workspace.contains([x, y]):
        raise InputError(f"position ({x:.6g}, {y:.6g}) is not in free space of {workspace.source}")
    r_lo, r_hi = reading_bounds(reading, noise)
    # a bit beyond R_hi: a wall exactly at R_hi still bounds its stretch
    pieces, walls = kernels.visibility(workspace, x, y, r_hi * (1 + 1e-9) + 1e-12 * (1 + workspace.scale))
    out: list[tuple[float, float]] = []
    for (a0, a1), e in zip(pieces.tolist(), walls.tolist()):
        if e < 0:
            continue
        n = workspace.normals[e]
        h = float(np.dot(n, [x, y]) - workspace.offsets[e])  # distance to the wall's line (p on its free side)
        if not (0 < h <= r_hi):
            continue
        psi = math.atan2(-n[1], -n[0])  # direction of the perpendicular's foot
        # h / cos(theta - psi) in [R_lo, R_hi]  <=>  |theta - psi| in [inner, outer]
        outer = math.acos(min(1.0, h / r_hi))
        inner = math.acos(min(1.0, h / r_lo)) if r_lo > h else 0.0
        if r_lo == r_hi:
            bands = [(psi - outer, psi - outer), (psi + outer, psi + outer)]
        elif inner == 0.0:
            bands = [(psi - outer, psi + outer)]
        else:
            bands = [(psi - outer, psi - inner), (psi + inner, psi + outer)]
        for b0, b1 in bands:
            b0, b1 = b0 + (a0 + np.mod(b0 - a0, TWO_PI) - b0) - TWO_PI, b1 + (a0 + np.mod(b0 - a0, TWO_PI) - b0) - TWO_PI
            for _ in range(3):  # the band and its turns that can meet [a0, a1]
                lo, hi = max(b0, a0), min(b1, a1)
                if lo <= hi and (r_lo != r_hi or a0 < lo < a1):
                    out.append((lo, hi))
                b0, b1 = b0 + TWO_PI, b1 + TWO_PI
    if not out:
        return np.zeros((0, 2))
    iv = np.asarray(out, dtype=float)
    lo = np.mod(iv[:, 0], TWO_PI)
    iv = np.column_stack([lo, lo + (iv[:, 1] - iv[:, 0])])
    iv = iv[np.argsort(iv[:, 0], kind="stable")]
    merged = [iv[0].tolist()]
    for a, b in iv[1:].tolist():
        if a <= merged[-1][1]:  # touching stretches of one band (or a repeated root)
            merged[-1][1] = max(merged[-1][1], b)
        else:
            merged.append([a, b])
    if len(merged) > 1 and merged[-1][1] >= merged[0][0] + TWO_PI:  # a band across 0
        merged[0] = [merged[-1][0], max(merged[-1][1], merged[0][1] + TWO_PI)]
        merged.pop()
        merged.sort()
    return np.asarray(merged, dtype=float)


# ----------------------------------------------------------------------
# the answer: areas
@dataclass(eq=False, slots=True)
class Area(Locus):
    """One connected face of a single reading's region of positions.

    Attributes
    ----------
    edges : tuple of int
        The wall hit by the witness.
    rings : list of ndarray
        The face's polygon: exterior ring (counter-clockwise) then holes
        (clockwise), each closed, (k, 2) metres; within ``tolerance`` of the
        exact boundary.
    curves : list of dict
        The exact boundary pieces (JSON form, see :meth:`AreaBlock.to_json`).
    witness_pose : (x, y, theta)
        A pose in the face whose first hit reads the reading (metres, radians).
    witness_hit : (x, y)
        Its hit point.
    tolerance : float
        Hausdorff bound of the polygon, metres.
    """

    edges: tuple[int, ...]
    rings: list
    curves: list
    witness_pose: tuple[float, float, float]
    witness_hit: tuple[float, float]
    tolerance: float
    query: Query = field(repr=False)
    kind: str = "area"

    def pose(self, param: float | None = None) -> tuple[float, float, float]:
        return self.witness_pose

    def witness(self, param: float | None = None) -> Witness:
        x, y, th = self.witness_pose
        return Witness(float(th), (float(x), float(y)), ((float(x), float(y)),), (tuple(map(float, self.witness_hit)),))

    def polygon(self) -> "shapely.Polygon":
        """The face as a shapely Polygon (built on demand)."""
        return shapely.Polygon(self.rings[0], self.rings[1:])

    @property
    def area(self) -> float:
        """Area of the face's polygon, square metres."""
        return float(self.polygon().area)

    @property
    def length(self) -> float:
        """Length of the face's boundary (all rings), metres."""
        return float(self.polygon().length)

    def contains(self, points) -> np.ndarray:
        """Whether points (..., 2) lie in the face's polygon."""
        pts = np.asarray(points, dtype=float)
        return shapely.contains_xy(self.polygon(), pts[..., 0], pts[..., 1])

    def sample(self, n: int = 64) -> np.ndarray:
        """Points of the exterior ring with the witness heading, (m, 3) (m <= n)."""
        ring = self.rings[0]
        idx = np.unique(np.linspace(0, len(ring) - 1, min(n, len(ring))).astype(int))
        return np.column_stack([ring[idx], np.full(len(idx), self.witness_pose[2])])

    def to_json(self) -> dict:
        return AreaBlock.of([self]).to_json()[0]


def _round_trip_ok(ws: Workspace, poses: np.ndarray, hits: np.ndarray, bounds: tuple[float, float]) -> np.ndarray:
    """Whether casting the witness rays reproduces a reading within bounds and lands on the hit point."""
    if len(poses) == 0:
        return np.zeros(0, dtype=bool)
    d = np.column_stack([np.cos(poses[:, 2]), np.sin(poses[:, 2])])
    slack = tol.READING_REL * bounds[1] + 1e-9 * (1 + ws.scale)
    # a ray that passes stops within bounds[1] + slack: only the edges that near can decide it
    dist, _ = first_hits_near(poses[:, :2], d, ws.a, ws.b, bounds[1] + slack, ws.edge_tree)
    ok = (dist >= bounds[0] - slack) & (dist <= bounds[1] + slack)
    ok &= np.hypot(*(poses[:, :2] + dist[:, None] * d - hits).T) <= slack
    return ok & ws.contains(poses[:, :2])


def _witness_by_headings(ws: Workspace, p: np.ndarray, bounds: tuple[float, float]):
    """A witness at p from its heading intervals: (pose, hit, edge), or None if p reads nothing."""
    try:
        iv = headings(ws, (float(p[0]), float(p[1])), 0.5 * (bounds[0] + bounds[1]),
                      None if bounds[0] == bounds[1] else Noise(abs=0.5 * (bounds[1] - bounds[0])))
    except InputError:
        return None
    if len(iv) == 0:
        return None
    k = int(np.argmax(iv[:, 1] - iv[:, 0]))
    th = float(np.mod(0.5 * (iv[k, 0] + iv[k, 1]), TWO_PI))
    d = np.array([[math.cos(th), math.sin(th)]])
    dist, e = first_hits(np.asarray(p, dtype=float)[None], d, ws.a, ws.b)
    if not np.isfinite(dist[0]):
        return None
    return np.array([p[0], p[1], th]), np.asarray(p, dtype=float) + dist[0] * d[0], int(e[0])


class AreaBlock(LocusBlock):
    """Areas of a single reading, columnar.

    Fields (:meth:`arrays`): ``coordinates`` (N, 2) every ring point;
    ``ring_start`` (R + 1,) rings' slices of it; ``face_ring_start`` (n + 1,)
    each face's rings (the first its exterior); ``area`` (n,) m^2;
    ``witness_pose`` (n, 3); ``witness_hit`` (n, 2); ``edges`` (n, 1) the wall
    hit by the witness; and the exact boundary pieces ``curve_face``,
    ``curve_ring`` (index within the face), ``curve_kind``, ``curve_role``,
    ``curve_edge``, ``curve_vertex`` (the vertex's index, -1 if none),
    ``curve_geo`` (m, 8: ox oy dx dy r nx ny c, see
    :mod:`rangeloc.hazmat.areas`), ``curve_range`` (m, 2: parameters in the
    order the ring runs).
    """

    kind = "area"

    def __init__(self, query: Query, tolerance: float, coordinates, ring_start, face_ring_start, area, witness_pose, witness_hit, edges,
                 curve_face, curve_ring, curve_kind, curve_role, curve_edge, curve_vertex, curve_geo, curve_range):
        self.query = query
        self.tolerance = float(tolerance)
        self.coordinates = np.asarray(coordinates, dtype=float).reshape(-1, 2)
        self.ring_start = np.asarray(ring_start, dtype=np.int64)
        self.face_ring_start = np.asarray(face_ring_start, dtype=np.int64)
        self.area = np.asarray(area, dtype=float)
        self.witness_pose = np.asarray(witness_pose, dtype=float).reshape(-1, 3)
        self.witness_hit = np.asarray(witness_hit, dtype=float).reshape(-1, 2)
        self.edges = np.asarray(edges, dtype=np.int64).reshape(-1, 1)
        self.curve_face = np.asarray(curve_face, dtype=np.int64)
        self.curve_ring = np.asarray(curve_ring, dtype=np.int64)
        self.curve_kind = np.asarray(curve_kind, dtype=np.int64)
        self.curve_role = np.asarray(curve_role, dtype=np.int64)
        self.curve_edge = np.asarray(curve_edge, dtype=np.int64)
        self.curve_vertex = np.asarray(curve_vertex, dtype=np.int64)
        self.curve_geo = np.asarray(curve_geo, dtype=float).reshape(-1, 8)
        self.curve_range = np.asarray(curve_range, dtype=float).reshape(-1, 2)

    # -- construction ---------------------------------------------------
    @classmethod
    def empty(cls, query: Query, tolerance: float) -> "AreaBlock":
        z, zi = np.zeros(0), np.zeros(0, dtype=np.int64)
        return cls(query, tolerance, np.zeros((0, 2)), [0], [0], z, np.zeros((0, 3)), np.zeros((0, 2)), np.zeros((0, 1)), zi, zi, zi, zi,
                   zi, zi, np.zeros((0, 8)), np.zeros((0, 2)))

    @classmethod
    def build(cls, ws, query, tol_out, bounds, polys, ring_ids, cf, ci, curve, t0, t1, ring_curve, ring_dir, curve_start, ring_probe,
              ring_hit, ring_edge) -> "AreaBlock":
        """The block of faces ``polys`` (shapely Polygons), each from the kernel rings ``ring_ids``."""
        if not polys:
            return cls.empty(query, tol_out)
        # every ring of every face (exterior first, then its holes), in face order
        rings, ring_face = shapely.get_rings(polys, return_index=True)
        coords = shapely.get_coordinates(rings)
        ring_start = np.concatenate([[0], np.cumsum(shapely.get_num_coordinates(rings))]).astype(np.int64)
        face_ring_start = np.concatenate([[0], np.cumsum(np.bincount(ring_face, minlength=len(polys)))]).astype(np.int64)
        area = shapely.area(polys)
        # witnesses: a point well inside each face, checked by the predicate and by ray casting;
        # else the face's probe point (just inside it, decided by the same predicate)
        inner = shapely.get_coordinates(shapely.point_on_surface(polys))
        inside, hit, edge = kernels.member(ws, inner, *bounds)
        first_ring = np.array([r[0] for r in ring_ids])
        pos = np.where(inside[:, None], inner, ring_probe[first_ring])
        hit = np.where(inside[:, None], hit, ring_hit[first_ring])
        edge = np.where(inside, edge, ring_edge[first_ring])
        theta = np.mod(np.arctan2(hit[:, 1] - pos[:, 1], hit[:, 0] - pos[:, 0]), TWO_PI)
        poses = np.column_stack([pos, theta])
        ok = _round_trip_ok(ws, poses, hit, bounds)
        # A hit at the end of a visible stretch (a vertex, a shadow point: noise) may
        # not survive the round trip by rounding: aim at the middle of the widest
        # heading interval there instead.
        for f in np.flatnonzero(~ok):
            retry = _witness_by_headings(ws, pos[f], bounds)
            if retry is not None:
                poses[f], hit[f], edge[f] = retry
        stats_unverified = int((~_round_trip_ok(ws, poses, hit, bounds)).sum()) if (~ok).any() else 0
        keep = np.arange(len(polys))
        # exact boundary pieces per face
        # (the kernel rings of face f are ring_ids[f]; ring r's pieces are rows curve_start[r]:curve_start[r + 1])
        per_face = np.array([len(ids) for ids in ring_ids], dtype=np.int64)
        rid = np.fromiter((r for ids in ring_ids for r in ids), dtype=np.int64, count=int(per_face.sum()))
        r_face = np.repeat(np.arange(len(ring_ids)), per_face)
        r_index = np.arange(len(rid)) - (np.cumsum(per_face) - per_face)[r_face]
        curve_start = np.asarray(curve_start, dtype=np.int64)
        n_piece = curve_start[rid + 1] - curve_start[rid]
        cface, cring = np.repeat(r_face, n_piece), np.repeat(r_index, n_piece)
        rows = csr_rows(curve_start[rid], n_piece)
        crow, cdir = ring_curve[rows], ring_dir[rows]
        cid = curve[crow]
        rng = np.where((cdir > 0)[:, None], np.column_stack([t0[crow], t1[crow]]), np.column_stack([t1[crow], t0[crow]]))
        # consecutive stretches of one curve are one exact piece (their common end is no corner)
        if len(cid) > 1:
            cont = (cid[1:] == cid[:-1]) & (cdir[1:] == cdir[:-1]) & (cface[1:] == cface[:-1]) & (cring[1:] == cring[:-1])
            cont &= np.isclose(rng[1:, 0], rng[:-1, 1], rtol=1e-9, atol=1e-12)  # (a stretch below snap between them was dropped)
            head = np.concatenate([[True], ~cont])
            first = np.flatnonzero(head)
            last = np.concatenate([first[1:], [len(cid)]]) - 1
            rng = np.column_stack([rng[first, 0], rng[last, 1]])
            cid, cface, cring, cdir = cid[first], cface[first], cring[first], cdir[first]
            # and across the start of a ring: its last piece may continue into its first
            key = cface * (int(cring.max()) + 1) + cring
            starts = np.flatnonzero(np.concatenate([[True], key[1:] != key[:-1]]))
            ends = np.concatenate([starts[1:], [len(key)]]) - 1
            wrap = (ends > starts) & (cid[ends] == cid[starts]) & (cdir[ends] == cdir[starts])
            wrap &= np.isclose(rng[ends, 1], rng[starts, 0], rtol=1e-9, atol=1e-12)
            if wrap.any():
                rng[starts[wrap], 0] = rng[ends[wrap], 0]
                keep_rows = np.ones(len(cid), dtype=bool)
                keep_rows[ends[wrap]] = False
                rng, cid, cface, cring, cdir = rng[keep_rows], cid[keep_rows], cface[keep_rows], cring[keep_rows], cdir[keep_rows]
        block = cls(query, tol_out, coords, ring_start, face_ring_start, area, poses, hit, edge, cface, cring, ci[cid, 0],
                    ci[cid, 1], ci[cid, 2], ci[cid, 3], cf[cid, :8], rng)
        block.unverified_witnesses = stats_unverified
        return block if len(keep) == len(polys) else block.take(keep)

    @classmethod
    def of(cls, areas: Sequence[Area]) -> "AreaBlock":
        """A block of Area objects (their curves are re-read from the JSON form)."""
        q = areas[0].query
        coords, ring_start, face_ring_start = [], [0], [0]
        cols: dict[str, list] = {k: [] for k in ("face", "ring", "kind", "role", "edge", "vertex", "geo", "range")}
        for f, a in enumerate(areas):
            for ring in a.rings:
                coords.append(np.asarray(ring, dtype=float))
                ring_start.append(ring_start[-1] + len(ring))
            face_ring_start.append(len(ring_start) - 1)
            for c in a.curves:
                cols["face"].append(f)
                cols["ring"].append(c["ring"])
                cols["kind"].append(kernels.KINDS.index(c["kind"]))
                cols["role"].append(kernels.ROLES.index(c["role"]))
                cols["edge"].append(c.get("edge", -1))
                cols["vertex"].append(c.get("vertex", -1))
                cols["geo"].append(_geo_of_json(c))
                cols["range"].append(c["range"])
        return cls(q, areas[0].tolerance, np.concatenate(coords) if coords else np.zeros((0, 2)), ring_start, face_ring_start,
                   [a.area for a in areas], [a.witness_pose for a in areas], [a.witness_hit for a in areas], [a.edges[:1] for a in areas],
                   cols["face"], cols["ring"], cols["kind"], cols["role"], cols["edge"], cols["vertex"],
                   np.asarray(cols["geo"], dtype=float).reshape(-1, 8), np.asarray(cols["range"], dtype=float).reshape(-1, 2))

    # -- the block protocol -----------------------------------------------
    def __len__(self) -> int:
        return len(self.area)

    def arrays(self) -> dict[str, np.ndarray]:
        return {
            "coordinates": self.coordinates, "ring_start": self.ring_start, "face_ring_start": self.face_ring_start, "area": self.area,
            "witness_pose": self.witness_pose, "witness_hit": self.witness_hit, "edges": self.edges, "curve_face": self.curve_face,
            "curve_ring": self.curve_ring, "curve_kind": self.curve_kind, "curve_role": self.curve_role, "curve_edge": self.curve_edge,
            "curve_vertex": self.curve_vertex, "curve_geo": self.curve_geo, "curve_range": self.curve_range,
        }

    def take(self, rows: np.ndarray) -> "AreaBlock":
        rows = np.asarray(rows, dtype=np.int64).reshape(-1)
        # the faces' rings, then the rings' points, in the order of rows
        n_rings = np.diff(self.face_ring_start)[rows]
        rings = csr_rows(self.face_ring_start[rows], n_rings)
        n_points = np.diff(self.ring_start)[rings]
        coords = self.coordinates[csr_rows(self.ring_start[rings], n_points)]
        ring_start = np.concatenate([[0], np.cumsum(n_points)]).astype(np.int64)
        face_ring_start = np.concatenate([[0], np.cumsum(n_rings)]).astype(np.int64)
        remap = np.full(len(self), -1, dtype=np.int64)
        remap[rows] = np.arange(len(rows))
        sel = np.flatnonzero(np.isin(self.curve_face, rows))
        order = sel[np.argsort(remap[self.curve_face[sel]], kind="stable")]
        return AreaBlock(self.query, self.tolerance, coords, ring_start, face_ring_start,
                         self.area[rows], self.witness_pose[rows], self.witness_hit[rows], self.edges[rows], remap[self.curve_face[order]],
                         self.curve_ring[order], self.curve_kind[order], self.curve_role[order], self.curve_edge[order],
                         self.curve_vertex[order], self.curve_geo[order], self.curve_range[order])

    def rings(self, f: int) -> list[np.ndarray]:
        """The rings of face f: exterior, then holes (each (k, 2), closed)."""
        return [self.coordinates[self.ring_start[r]:self.ring_start[r + 1]] for r in range(self.face_ring_start[f], self.face_ring_start[f + 1])]

    def polygons(self) -> np.ndarray:
        """The faces as shapely Polygons (built on demand)."""
        out = []
        for f in range(len(self)):
            rings = self.rings(f)
            out.append(shapely.Polygon(rings[0], rings[1:]))
        return np.asarray(out, dtype=object)

    def _curve_json(self) -> list[dict]:
        """Every exact boundary piece as JSON, in face order."""
        m = len(self.curve_face)
        out: list = [None] * m
        g = self.curve_geo
        roles = np.asarray(kernels.ROLES, dtype=object)[self.curve_role] if m else []
        for kind in (kernels.LINE, kernels.CIRCLE, kernels.CONCHOID):
            rows = np.flatnonzero(self.curve_kind == kind)
            if len(rows) == 0:
                continue
            common = dict(kind=kernels.KINDS[kind], role=list(roles[rows]), ring=self.curve_ring[rows], range=self.curve_range[rows])
            if kind == kernels.LINE:
                recs = records(len(rows), **common, edge=self.curve_edge[rows], origin=g[rows, 0:2], direction=g[rows, 2:4])
            elif kind == kernels.CIRCLE:
                recs = records(len(rows), **common, vertex=self.curve_vertex[rows], center=g[rows, 0:2], radius=g[rows, 4])
            else:
                # (the table's offset is the pole's, the JSON's the origin's: see rangeloc.hazmat.areas)
                offset = g[rows, 7] + np.einsum("ij,ij->i", g[rows, 5:7], g[rows, 0:2])
                recs = records(len(rows), **common, edge=self.curve_edge[rows], vertex=self.curve_vertex[rows], pole=g[rows, 0:2],
                               normal=g[rows, 5:7], offset=offset, distance=g[rows, 4])
            for r, rec in zip(rows.tolist(), recs):
                out[r] = rec
        return out

    def _face_curves(self) -> list[list[dict]]:
        flat = self._curve_json()
        starts = np.searchsorted(self.curve_face, np.arange(len(self) + 1))
        return [flat[starts[f]:starts[f + 1]] for f in range(len(self))]

    def _witnesses(self) -> list[Witness]:
        out = []
        for (x, y, th), (hx, hy) in zip(self.witness_pose.tolist(), self.witness_hit.tolist()):
            out.append(Witness(th, (x, y), ((x, y),), ((hx, hy),)))
        return out

    def loci(self) -> list[Locus]:
        curves = self._face_curves()
        with _no_gc():
            return [
                Area((int(self.edges[f, 0]),), self.rings(f), curves[f], tuple(self.witness_pose[f].tolist()),
                     tuple(self.witness_hit[f].tolist()), self.tolerance, self.query)
                for f in range(len(self))
            ]

    def lengths(self) -> np.ndarray:
        return np.asarray(shapely.length(self.polygons()), dtype=float) if len(self) else np.zeros(0)

    def to_json(self) -> list[dict]:
        n = len(self)
        if n == 0:
            return []
        coords = [[ring.tolist() for ring in self.rings(f)] for f in range(n)]
        wit = records(n, theta=self.witness_pose[:, 2], position=self.witness_pose[:, :2], hits=self.witness_hit[:, None, :])
        return records(n, kind="area", edges=self.edges, coordinates=coords, tolerance=self.tolerance, area=self.area,
                       curves=self._face_curves(), witness=wit)


def _geo_of_json(c: dict) -> list[float]:
    """The 8 curve parameters (ox oy dx dy r nx ny c) of a curve's JSON form."""
    if c["kind"] == "line":
        return [*c["origin"], *c["direction"], 0.0, 0.0, 0.0, 0.0]
    if c["kind"] == "circle":
        return [*c["center"], 0.0, 0.0, c["radius"], 0.0, 0.0, 0.0]
    n, o = c["normal"], c["pole"]
    return [*o, 0.0, 0.0, c["distance"], *n, c["offset"] - (n[0] * o[0] + n[1] * o[1])]


def curve_points(curve: dict, n: int = 64) -> np.ndarray:
    """Points (n, 2) along one exact boundary piece in its JSON form, from range[0] to range[1]."""
    t = np.linspace(curve["range"][0], curve["range"][1], n)
    kind = kernels.KINDS.index(curve["kind"])
    geo = np.asarray(_geo_of_json(curve) + [0.0, 0.0])[None].repeat(n, axis=0)
    return _curve_points(geo, np.full((n, 4), kind, dtype=np.int64), np.arange(n), t)


register_block("area", AreaBlock)
