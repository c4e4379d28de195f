"""The solver: every pose consistent with the readings of a rig.

Algorithm (two readings, beams k1 and k2)
-----------------------------------------
1. *Pairs.*  Beam k hits at ``H_k = p + R(theta) g_k`` (g_k: hit point in the
   body frame), so ``|H_2 - H_1| = D = |g_2 - g_1|`` is fixed.  Only edge pairs
   (i, j) whose distance range contains D, and whose walls can face the two
   rays, can carry a locus; they come from a uniform grid over the edges and
   an exact segment-distance filter.
2. *Curves.*  For a non-parallel pair, both "hit point on its wall line"
   conditions are linear in p for fixed theta: p(theta) is an ellipse.  For a
   parallel (or identical) pair they fix theta to at most two roots of
   ``a cos + b sin + c = 0`` and p slides along a line: segments.
3. *Trim, first part.*  Both hit points within their edges and both rays
   reaching their walls from the free side: six degree-1 inequalities in
   theta (linear in s for segments).  Each holds on one arc of the circle of
   headings; the arcs are intersected.
4. *Trim, second part.*  Nothing blocks either ray before its hit point.  For
   each piece and each edge near its swept region, the blocking status of that
   edge can only change at the four orientation events (degree 2 and 1 in
   theta); midpoints decide, and the union of blocked parts is removed.  Edges
   behind the line of the wall a ray hits cannot block it.  With unblocked
   rays that reach their walls from the free side, the beam origins are in
   free space.

End points are roots throughout; nothing is sampled.  Readings of three or
more beams: see :func:`locate` and ``_isolate``.  A single reading (one
beam) has a two-dimensional answer, computed by :mod:`rangeloc.areas`.
"""

from __future__ import annotations

import math
import numbers
import os
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
import shapely

from . import conditioning
from . import tolerance as tol
from .errors import InputError
from .noise import Noise
from . import hazmat
from .hazmat import trig
from .hazmat.blocking import trim_blocked
from .hazmat.curves import stage1
from .hazmat.grid import edge_grid
from .hazmat.intervals import IntervalSet
from .hazmat.pairs import candidate_pairs
from .hazmat.raycast import first_hits, hit_path_edges, ray_first_hits
from .areas import single_reading_area
from .loci import ArcBlock, LociList, LocusBlock, PointBlock, Query, Result, SegmentBlock
from .rig import Rig
from .traits import ArcFamily, SegmentFamily
from .workspace import Workspace

TWO_PI = 2.0 * math.pi

#: Bounded noise: default chord error of a cell relative to its width across the band of poses.
NOISE_TIGHTNESS = 0.05
#: Bounded noise: the widest heading slice (rad) and the narrowest.
NOISE_MAX_SPAN = 0.25
NOISE_MIN_SPAN = 1e-6
#: Bounded noise: halvings of slices that an edge blocks in part, beyond the chord target.
NOISE_BLOCK_DEPTH = 2
#: Bounded noise: heading slices examined per query before refinement stops (the answer
#: stays sound, only coarser: ``stats["coarse"]``).
NOISE_BUDGET = 4_000_000
#: Bounded noise: candidate edge pairs per query, at most (bounds so wide that more pairs
#: qualify make the answer cover most of the map: refused with a message naming this limit).
NOISE_MAX_PAIRS = 4_000_000

#: Candidate pieces per batch in the three-or-more-readings search (bounds peak memory).
ISOLATE_CHUNK = 16384

#: Threads that run the compiled kernels on chunks of rows (see :data:`rangeloc.hazmat.THREADS`).
THREADS = hazmat.THREADS

#: Rows per kernel chunk, at least; work is split into several chunks per
#: thread so that uneven rows still balance.  (Rows of the pair search are
#: edges, each paired with the edges around it: far more work per row.)
MIN_CHUNK = 1024
MIN_CHUNK_PAIRS = 128
CHUNKS_PER_THREAD = 4

_pool: ThreadPoolExecutor | None = None
_pool_lock = threading.Lock()


def _in_chunks(n: int, fn: Callable[[int, int], object], min_chunk: int = MIN_CHUNK) -> list[tuple[int, object]]:
    """``fn(lo, hi)`` over consecutive chunks of range(n), on the kernel threads: [(lo, result), ...] in order."""
    global _pool
    k = max(1, min(THREADS * CHUNKS_PER_THREAD, n // min_chunk))
    if THREADS == 1 or k == 1:
        return [(0, fn(0, n))]
    bounds = np.linspace(0, n, k + 1).astype(np.int64)
    with _pool_lock:
        if _pool is None:
            _pool = ThreadPoolExecutor(THREADS, thread_name_prefix="rangeloc-kernel")
    futures = [(int(lo), _pool.submit(fn, int(lo), int(hi))) for lo, hi in zip(bounds[:-1], bounds[1:])]
    return [(lo, f.result()) for lo, f in futures]


@dataclass(frozen=True)
class PoseWindow:
    """Poses whose position lies within ``radius`` metres of (x, y) and whose
    heading lies within ``half_angle`` radians of ``theta`` (beam 1's).

    A bounded-noise query restricted to a window (``locate(..., window=...)``)
    skips the edge pairs that no pose of the window can hit: its regions hold
    every pose *of the window* whose true readings lie within the bounds
    (cells may reach outside the window; nothing inside it is left out).
    """

    x: float
    y: float
    theta: float
    radius: float
    half_angle: float

    def __post_init__(self) -> None:
        for name in ("x", "y", "theta", "radius", "half_angle"):
            v = float(getattr(self, name))
            if not math.isfinite(v):
                raise InputError(f"window {name} must be finite, got {v!r}")
            object.__setattr__(self, name, v)
        if self.radius < 0 or self.half_angle < 0:
            raise InputError("a window's radius and half angle must be >= 0")


def locate(
    workspace: Workspace,
    rig: Rig,
    readings: Sequence[float],
    noise: Noise | None = None,
    *,
    tightness: float = NOISE_TIGHTNESS,
    tolerance: float | None = None,
    window: PoseWindow | None = None,
) -> Result:
    """Every pose of ``rig`` in ``workspace`` that explains ``readings``.

    Parameters
    ----------
    workspace : Workspace
    rig : Rig
        One or more beams (body frame, metres and radians).
    readings : sequence of float
        One distance per beam, metres, finite and positive.
    noise : Noise, optional
        Error bounds of the readings (metres, fraction, radians).  Without
        noise (or with every bound zero) the answer is exact curves and
        points; with noise it is regions that hold every pose whose true
        readings lie within the bounds (see :mod:`rangeloc.regions`).  A
        single reading's answer is an area either way (its heading is free:
        the angle bound does not apply to it).
    tightness : float, optional
        Two or more readings with noise: the chord error each cell may add,
        relative to the cell's width across the band of poses (default
        0.05).  Smaller is tighter and slower: below the default, slices
        where a region ends or is blocked in part are also halved once more
        per halving of the value (up to five times more).  Exact readings
        (no bounds, or zero bounds) take it and ignore it; a value that is
        not a positive finite number is refused either way, and a single
        reading refuses any other than the default.
    tolerance : float, optional
        A single reading's answer is a region of positions: the largest
        Hausdorff distance (metres) between its polygons and the exact
        boundary (default :data:`rangeloc.tolerance.AREA_TOLERANCE`).

    Returns
    -------
    Result
        ``.loci`` holds :class:`~rangeloc.loci.EllipticArc` and
        :class:`~rangeloc.loci.Segment` pieces (two readings, or more readings
        that do not isolate the pose) and :class:`~rangeloc.loci.IsolatedPose`
        (three or more readings); with noise, :class:`~rangeloc.regions.Region`
        objects; for one reading (with or without noise)
        :class:`~rangeloc.areas.Area` faces.  An empty list is a valid answer.

    Raises
    ------
    InputError
        Wrong number of readings, a non-positive or non-finite reading, a
        query whose answer is two-dimensional (every pair of beams ends at the
        same body-frame point), invalid noise bounds, bounds so wide that the
        candidate edge pairs exceed ``NOISE_MAX_PAIRS``, a tolerance with two
        or more beams, a tightness with one, or a ``window`` without noise
        bounds.
    window : PoseWindow, optional
        With noise: answer only for the poses of this window (see
        :class:`PoseWindow`): much faster on large maps when the pose is
        roughly known.
    """
    t0 = time.perf_counter()
    query = readings if isinstance(readings, Query) else Query(rig, tuple(readings), noise)
    stats: dict = {}
    K = len(rig)
    if window is not None and query.noise is None:
        raise InputError("a pose window restricts bounded-noise queries only: give noise bounds")
    if K == 1:
        if tightness != NOISE_TIGHTNESS:
            raise InputError("tightness applies to two or more readings with noise (a single reading has a tolerance)")
        if window is not None:
            raise InputError("a pose window applies to two or more readings with noise")
        block, area_stats = single_reading_area(workspace, query, tolerance, run=_in_chunks, threads=THREADS)
        stats.update(area_stats)
        blocks: list[LocusBlock] = [block]
    else:
        if tolerance is not None:
            raise InputError("a tolerance applies to a single reading's area only (give one beam)")
        # (Checked with exact readings too, where it has no effect: a sweep of bounds from zero
        # takes the same tightness throughout, and a bad value is refused whatever the bounds.)
        if not (isinstance(tightness, numbers.Real) and tightness > 0 and math.isfinite(tightness)):
            raise InputError(f"tightness must be a positive number, got {tightness!r}")
        base = _base_pair(query, workspace)
        if query.noise is not None:
            blocks = _noisy_regions(workspace, query, base, stats, float(tightness), window)
        elif K == 2:
            blocks = _two_beam_loci(workspace, query, base, stats)
        else:
            blocks = _isolate(workspace, query, base, stats)
    loci = LociList(blocks)
    stats["seconds"] = time.perf_counter() - t0
    stats["edges"] = workspace.n_edges
    stats["loci"] = len(loci)
    # A single reading's area is as accurate as its tolerance says; with noise
    # the bounds, not rounding, set the answer's accuracy.
    if K >= 2 and query.noise is None:
        stats["conditioning"] = conditioning.estimate(workspace, query, base, blocks)
    return Result(query, loci, stats)


def simulate(workspace: Workspace, rig: Rig, pose: Sequence[float]) -> np.ndarray:
    """Readings of ``rig`` at ``pose`` = (x, y, theta): metres, metres, radians.

    Raises
    ------
    InputError
        If a beam origin is not in free space, or a ray escapes (cannot happen
        from free space of a bounded workspace).
    """
    x, y, th = (float(v) for v in pose)
    if not all(math.isfinite(v) for v in (x, y, th)):
        raise InputError(f"pose must be finite numbers, got {tuple(pose)!r}")
    origins, dirs = beam_rays(rig, (x, y, th))
    inside = workspace.contains(origins)
    for k in np.flatnonzero(~inside):
        where = "" if k == 0 else f" (beam {k + 1}'s origin)"
        raise InputError(
            f"sensor origin ({origins[k, 0]:.6g}, {origins[k, 1]:.6g}){where} is not in free space of {workspace.source}"
        )
    dist, _ = first_hits(origins, dirs, workspace.a, workspace.b)
    if not np.all(np.isfinite(dist)):
        raise InputError("a ray leaves the workspace without hitting a wall")
    return dist


def beam_rays(rig: Rig, pose: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """World origins (K, 2) and unit directions (K, 2) of the beams at a pose."""
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    R = np.array([[c, -s], [s, c]])
    origins = np.array([x, y]) + rig.origins @ R.T
    ang = th + rig.angles
    return origins, np.column_stack([np.cos(ang), np.sin(ang)])


# ----------------------------------------------------------------------
# two readings
def _base_pair(query: Query, ws: Workspace) -> tuple[int, int]:
    """The pair of beams whose hit points are farthest apart in the body frame.

    If every pair's hit points coincide the answer would be a region, which
    rangeloc does not represent.
    """
    g = query.hits_body
    K = len(g)
    best, pair = -1.0, (0, 1)
    for k in range(K):
        for m in range(k + 1, K):
            dist = float(np.hypot(*(g[m] - g[k])))
            if dist > best + 1e-12 * ws.scale:
                best, pair = dist, (k, m)
    if best <= 1e-12 * max(ws.scale, 1.0):
        raise InputError(
            "every beam ends at the same point of the body frame (origin + reading * direction), "
            "so the readings allow a two-dimensional set of poses; rangeloc answers only curves and points"
        )
    return pair


def _two_beam_loci(ws: Workspace, query: Query, base: tuple[int, int], stats: dict) -> list[LocusBlock]:
    arcs, segs = _candidates(ws, query, base, stats)
    beams = list(base)
    blocks = []
    if len(arcs):
        blocks.append(_arc_loci(arcs, _verify_slivers(ws, query, arcs, _trim_blocked(ws, query, arcs, beams, stats, "arc")), query))
    if len(segs):
        blocks.append(_segment_loci(segs, _verify_slivers(ws, query, segs, _trim_blocked(ws, query, segs, beams, stats, "segment")), query))
    return blocks


def _verify_slivers(ws: Workspace, query: Query, fam, kept: IntervalSet) -> IntervalSet:
    """Drop kept slivers whose pose at mid-piece does not reproduce the readings.

    A locus shorter than ``tol.SLIVER`` (radians, or metres relative to the
    workspace scale for segments) is where rounding can leave a pose that is
    not one: a ray entering exactly through the vertex it hits (a single
    invalid pose, which rounding widens into a sliver up to ~1e-10 long, its
    origin outside the map), or nearly parallel walls whose ellipse is
    ill-conditioned over 1e-13 rad; and the single poses where stage 1's
    conditions touch end to end (a beam aimed exactly at a vertex, lo == hi).
    Such pieces are checked as isolated poses
    are: beam origins in free space and every reading reproduced by ray
    casting (:func:`_verify_poses`).  Longer pieces need no check.
    """
    if len(kept) == 0:
        return kept
    limit = tol.SLIVER * (1.0 if fam.periodic else max(ws.scale, 1.0))
    short = np.flatnonzero(kept.hi - kept.lo < limit)
    if len(short) == 0:
        return kept
    poses = fam.pose(kept.group[short], 0.5 * (kept.lo[short] + kept.hi[short]))
    ok = np.ones(len(kept), dtype=bool)
    ok[short] = _verify_poses(ws, query, poses)[0]
    return kept.take(ok)


def _candidates(ws: Workspace, query: Query, base: tuple[int, int], stats: dict):
    """Edge pairs and their curves trimmed by on-edge and facing conditions."""
    k1, k2 = base
    g = query.hits_body
    s = query.rig.origins
    phi = query.rig.angles
    i, j = _candidate_pairs(ws, g, phi, k1, k2)
    stats["pairs"] = int(len(i))
    arc, seg = _stage1(ws, i, j, g, phi, k1, k2)
    geo = arc["geo"]
    arcs = ArcFamily(geo[:, 0:2], geo[:, 2:4], geo[:, 4:6], arc["lo"], arc["hi"], s, g, phi, geo=geo)
    arcs.edges = _edge_table(arc, len(s), base)
    geo = seg["geo"]
    segs = SegmentFamily(geo[:, 0:2], geo[:, 2:4], geo[:, 4], seg["lo"], seg["hi"], s, g, phi)
    segs.edges = _edge_table(seg, len(s), base)
    stats["arc_pieces"] = len(arcs)
    stats["segment_pieces"] = len(segs)
    return arcs, segs


def _candidate_pairs(
    ws: Workspace, g: np.ndarray, phi: np.ndarray, k1: int, k2: int, spread: float = 0.0, face_angle: float = 0.0,
    limit: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Ordered edge pairs (i, j) that can carry a locus, sorted by (i, j).

    Hit k1 on edge i and hit k2 on edge j are ``D = |g_k2 - g_k1|`` apart
    (min distance <= D <= max distance, within ``spread`` metres more: the
    bounded-noise solver's hit points move), and each ray must reach its wall
    against the free-side normal: -n . R(theta) e_k >= 0.  With
    d = H_k2 - H_k1 = R(theta) w that is d . R(omega - phi_k) (-n) >= 0
    (omega: the direction of w), a condition on the pair alone.  When
    omega - phi_k is known only within ``face_angle`` radians (bounded noise:
    the hit points move, beams turn), the condition relaxes soundly to
    d . R(omega - phi_k) (-n) >= -|d| sin(face_angle): a direction within
    face_angle of one that faces the wall makes an angle of at most
    pi / 2 + face_angle with it; at face_angle >= pi / 2 it is skipped.
    With a ``limit``, more pairs than that raise :class:`InputError`.
    """
    w = g[k2] - g[k1]
    D = float(np.hypot(*w))
    omega = math.atan2(w[1], w[0])

    def turned(angle):
        c, s = math.cos(angle), math.sin(angle)
        n = -ws.normals
        return np.ascontiguousarray(np.column_stack([c * n[:, 0] - s * n[:, 1], s * n[:, 0] + c * n[:, 1]]))

    m1, m2 = turned(omega - phi[k1]), turned(omega - phi[k2])
    grid = edge_grid(ws)
    slack = 1e-9 * max(D, 1.0) + spread
    face_slack = tol.BOX_MARGIN * max(ws.scale, 1.0)
    if face_angle >= 0.5 * math.pi:
        face_slack = math.inf
    elif face_angle > 0.0:
        face_slack += (D + slack) * math.sin(face_angle)

    def run(lo, hi):
        return candidate_pairs(ws.a, ws.b, D, slack, m1, m2, face_slack, grid, lo, hi)

    if limit is None:
        parts = [ij for _, ij in _in_chunks(len(ws.a), run, MIN_CHUNK_PAIRS)]
    else:
        # In rounds of rows, so that the count can stop a query before its memory grows.
        parts, count, step = [], 0, THREADS * CHUNKS_PER_THREAD * MIN_CHUNK_PAIRS
        for lo in range(0, len(ws.a), step):
            hi = min(lo + step, len(ws.a))
            got = [ij for _, ij in _in_chunks(hi - lo, lambda a, b: run(lo + a, lo + b), MIN_CHUNK_PAIRS)]
            count += sum(len(p[0]) for p in got)
            if count > limit:
                raise InputError(
                    f"the noise bounds are too wide for this map: more than {limit:,} candidate edge pairs "
                    f"(solver.NOISE_MAX_PAIRS) could explain the readings; narrow the bounds"
                )
            parts.extend(got)
    if not parts:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    if len(parts) == 1:
        return parts[0]
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


def _stage1(ws, i, j, g, phi, k1, k2) -> tuple[dict, dict]:
    """Curves of the pairs (i, j): ellipses of non-parallel pairs, segments of
    parallel ones, trimmed by the six on-edge and facing conditions (kernel
    :func:`rangeloc.hazmat.curves.stage1`).

    Returns two dicts of arrays: ``i``, ``j``, ``lo``, ``hi`` and ``geo``
    (arcs: center, u, v; segments: p0, tau, theta).
    """
    g1 = np.ascontiguousarray(g[k1], dtype=float)
    g2 = np.ascontiguousarray(g[k2], dtype=float)
    seg_min = tol.MIN_PIECE * max(ws.scale, 1.0)

    def run(lo, hi):
        return stage1(
            i[lo:hi], j[lo:hi], ws.normals, ws.offsets, ws.directions, ws.a, ws.midpoints, ws.lengths, ws.direction_error,
            g1, g2, float(phi[k1]), float(phi[k2]), seg_min, tol.TOUCHING,
        )

    parts = _in_chunks(len(i), run)

    def gather(at):
        if len(parts) == 1:
            row, lo, hi, geo = parts[0][1][at : at + 4]
        else:
            row = np.concatenate([p[at] + start for start, p in parts])
            lo, hi, geo = (np.concatenate([p[at + k] for _, p in parts]) for k in (1, 2, 3))
        return dict(i=i[row], j=j[row], lo=lo, hi=hi, geo=geo)

    return gather(0), gather(4)


def _edge_table(d, K: int, base) -> np.ndarray:
    """(m, K) edge index per beam, -1 where not known yet."""
    edges = np.full((len(d["i"]), K), -1, dtype=np.int64)
    edges[:, base[0]] = d["i"]
    edges[:, base[1]] = d["j"]
    return edges


#: Longest sub-piece (radians) in the blocking stage: short pieces sweep thin
#: regions, so few edges are near them and most root searches end at once.
MAX_SPAN = 0.25


def _trim_blocked(ws: Workspace, query: Query, fam, beams: Sequence[int], stats: dict, label: str) -> IntervalSet:
    """The parts of each piece where no edge blocks any of ``beams``.

    Each (sub-)piece's rays sweep a region inside an oriented box aligned with
    the ray at mid-piece; only edges meeting the box can block.  An edge can
    change its blocking status only where one of its vertices crosses the ray
    (the vertex must be in the box) or where the ray's origin or hit point
    crosses the edge (the edge must meet that end point's path).  So:

    1. every candidate edge is tested once, at mid-piece;
    2. a piece blocked there by an edge that cannot change status, or by one
       whose exactly computed blocked interval covers the piece, is dead;
    3. the other pieces get the exact blocked intervals of all their
       status-changing edges, and keep what no edge blocks.

    One piece at a time, start to finish, in :func:`rangeloc.hazmat.blocking.trim_blocked`.
    """
    single = fam.lo == fam.hi
    if single.any():
        # Single poses (stage 1's touching conditions: a beam aimed exactly at a vertex) give the
        # blocking kernel's interval reasoning nothing to hold on: they are passed through whole,
        # for the callers' ray casting (_verify_slivers) to decide.
        rest = np.flatnonzero(~single)
        kept = _trim_blocked(ws, query, fam.take(rest, fam.lo[rest], fam.hi[rest]), beams, stats, label)
        rows = np.flatnonzero(single)
        stats[f"{label}_single_candidates"] = stats.get(f"{label}_single_candidates", 0) + int(len(rows))
        group = np.concatenate([rest[kept.group], rows])
        order = np.argsort(group, kind="stable")
        return IntervalSet(group[order], np.concatenate([kept.lo, fam.lo[rows]])[order], np.concatenate([kept.hi, fam.hi[rows]])[order])
    m = len(fam)
    geo, lo_all, hi_all = _kernel_rows(fam)
    hit_edges = np.ascontiguousarray(fam.edges, dtype=np.int64)
    s_body = np.ascontiguousarray(fam.s_body, dtype=float)
    g_body = np.ascontiguousarray(fam.g_body, dtype=float)
    angles = np.ascontiguousarray(fam.angles, dtype=float)
    # Longest ray first: it is the likeliest to be blocked, which settles a
    # piece before the other beams are looked at (the result is the same in
    # any order).
    length = np.hypot(*(fam.g_body - fam.s_body)[list(beams)].T)
    beam_arr = np.asarray(beams, dtype=np.int64)[np.argsort(-length, kind="stable")]
    grid = edge_grid(ws)
    margin = tol.BOX_MARGIN * max(ws.scale, 1.0)

    def run(lo, hi):
        return trim_blocked(
            bool(fam.periodic), geo[lo:hi], lo_all[lo:hi], hi_all[lo:hi], hit_edges[lo:hi], MAX_SPAN, s_body, g_body, angles, beam_arr,
            ws.a, ws.b, ws.normals, ws.offsets, grid, margin,
        )

    if m == 0:
        return IntervalSet.empty()
    parts = _in_chunks(m, run)
    row = np.concatenate([p[0] + start for start, p in parts])
    lo = np.concatenate([p[1] for _, p in parts])
    hi = np.concatenate([p[2] for _, p in parts])
    for key, at in (("subpieces", 5), ("candidate_rows", 3), ("event_rows", 4)):
        stats[f"{label}_{key}"] = stats.get(f"{label}_{key}", 0) + sum(int(p[at]) for _, p in parts)
    return IntervalSet(row, lo, hi)


def _arc_loci(fam: ArcFamily, kept: IntervalSet, query: Query) -> ArcBlock:
    """The kept parts of arc pieces as a block of loci (columnar)."""
    g = kept.group
    lo = np.mod(kept.lo, TWO_PI)
    # Rounding can put lo a hair below 2 pi; the convention is 0 <= lo < 2 pi.
    lo = np.where(lo >= TWO_PI, lo - TWO_PI, lo)
    hi = lo + (kept.hi - kept.lo)
    return ArcBlock(query, fam.edges[g], np.column_stack([lo, hi]), fam.center[g], np.stack([fam.u[g], fam.v[g]], axis=1))


def _segment_loci(fam: SegmentFamily, kept: IntervalSet, query: Query) -> SegmentBlock:
    """The kept parts of segment pieces as a block of loci (columnar)."""
    g = kept.group
    start = fam.p0[g] + kept.lo[:, None] * fam.tau[g]
    end = fam.p0[g] + kept.hi[:, None] * fam.tau[g]
    return SegmentBlock(query, fam.edges[g], fam.theta[g], start, end)


# ----------------------------------------------------------------------
# bounded noise
def _window_pairs(ws: Workspace, query: Query, base: tuple[int, int], lo: np.ndarray, hi: np.ndarray, ang: np.ndarray,
                  window: PoseWindow) -> tuple[np.ndarray, np.ndarray]:
    """Edge pairs (i, j), sorted, that the base beams of some pose of ``window`` can hit within their bounds.

    For a pose (p, theta) of the window, beam k's true hit
    p + R(theta)(s_k + t u(phi_k + delta)), t in [lo_k, hi_k], |delta| <= ang_k,
    lies within |p - p_w| + |s_k| dtheta + |t - d_k| + hi_k (dtheta + ang_k)
    of the window's nominal hit p_w + R(theta_w)(s_k + d_k u(phi_k)) (chords
    are shorter than arcs): only edges that near it can be hit.
    """
    d = np.asarray(query.readings)
    c, s_ = math.cos(window.theta), math.sin(window.theta)
    g = query.hits_body
    ab = ws.b - ws.a
    sel = []
    for k in base:
        h = np.array([window.x + c * g[k, 0] - s_ * g[k, 1], window.y + s_ * g[k, 0] + c * g[k, 1]])
        spin = min(window.half_angle + ang[k], math.pi)
        rho = window.radius + (float(np.hypot(*query.rig.origins[k])) + hi[k]) * spin + max(hi[k] - d[k], d[k] - lo[k])
        rho += tol.BOX_MARGIN * max(ws.scale, 1.0)
        # Distance from h to each edge (segment).
        t = np.clip(np.einsum("ij,ij->i", h - ws.a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300), 0.0, 1.0)
        near = np.hypot(*(ws.a + t[:, None] * ab - h).T) <= rho
        sel.append(np.flatnonzero(near))
    i = np.repeat(sel[0], len(sel[1]))
    j = np.tile(sel[1], len(sel[0]))
    return i.astype(np.int64), j.astype(np.int64)


def _noisy_regions(ws: Workspace, query: Query, base: tuple[int, int], stats: dict, tightness: float,
                   window: PoseWindow | None = None) -> list[LocusBlock]:
    """Regions holding every pose whose true readings lie within the noise bounds.

    1. *Bounds.*  Beam k's true distance lies in [lo_k, hi_k] (the noise
       interval of its reading); beams 2..K point within ``noise.angle`` of
       their nominal directions.
    2. *Pairs.*  The base beams' hit points are |g2 - g1| apart, within the
       largest change of either over its hit set: the exact pair search with
       that spread, and its facing pre-test relaxed by how far the direction
       of g2 - g1 and the beams' turns can move.
    3. *Cells.*  Per pair, heading slices and convex polygons that hold every
       feasible pose with hits on that pair (:mod:`rangeloc.hazmat.cells`):
       the sweep of the parallelogram of positions, clipped to the on-edge
       strips, dropped where an edge provably blocks a beam's first lo_k
       metres for every pose, halved down to the chord-error target; further
       beams (K >= 3) each clipped to an edge they can hit at a distance in
       their bounds.
    4. *Regions.*  Two readings: one region per pair and run of consecutive
       slices; three or more: the clusters of overlapping cells
       (:func:`rangeloc.regions.group_cells`), with a least-squares pose and a
       bounding box.  Each region gets a witness: a pose inside reading within
       the bounds (searched, verified by ray casting).

    Soundness: every step above only enlarges the set; see the module
    docstring of :mod:`rangeloc.hazmat.cells` for the argument of each.
    """
    from .hazmat.cells import BeamBounds, noise_cells
    from .obstacles import convex_pieces
    from .regions import build_regions

    noise = query.noise
    rig = query.rig
    K = len(rig)
    if K > 16:
        raise InputError(f"bounded-noise queries take at most 16 beams, the rig has {K}")
    d = np.asarray(query.readings)
    lo = np.array([noise.interval(v)[0] for v in d])
    hi = np.array([noise.interval(v)[1] for v in d])
    ang = np.full(K, noise.angle)
    ang[0] = 0.0  # beam 1's direction is the heading itself
    beams = BeamBounds(rig.origins, rig.angles, lo, hi, ang, query.hits_body)
    k1, k2 = base
    # How far each base beam's hit point can move from its nominal place (body frame).
    def radius(k):
        reach = max(hi[k] - d[k], d[k] - lo[k])
        return reach + hi[k] * 2.0 * math.sin(0.5 * ang[k])

    spread = radius(k1) + radius(k2)
    g = query.hits_body
    if window is None:
        D = float(np.hypot(*(g[k2] - g[k1])))
        # The direction of g2 - g1 turns by at most asin(spread / D); the beams by their angle noise.
        face_angle = math.asin(spread / D) + float(max(ang[k1], ang[k2])) if spread < D else math.inf
        i, j = _candidate_pairs(ws, g, rig.angles, k1, k2, spread=spread, face_angle=face_angle, limit=NOISE_MAX_PAIRS)
    else:
        i, j = _window_pairs(ws, query, base, lo, hi, ang, window)
        stats["window"] = {"x": window.x, "y": window.y, "theta": window.theta, "radius": window.radius,
                           "half_angle": window.half_angle}
    stats["pairs"] = int(len(i))
    grid = edge_grid(ws)
    pieces = convex_pieces(ws)
    margin = tol.NOISE_MARGIN * max(ws.scale, 1.0, float(np.abs(ws.a).max()))
    budget = max(1, NOISE_BUDGET // max(1, THREADS * CHUNKS_PER_THREAD))

    # A tighter setting also halves the slices where regions end or are blocked more often.
    depth = NOISE_BLOCK_DEPTH + min(5, max(0, int(round(math.log2(NOISE_TIGHTNESS / tightness)))))

    def run(a, b):
        return noise_cells(
            i[a:b], j[a:b], ws, grid, pieces, beams, k1, k2, kappa=tightness, max_span=NOISE_MAX_SPAN, min_span=NOISE_MIN_SPAN,
            block_depth=depth, margin=margin, budget=budget,
        )

    parts = _in_chunks(len(i), run, MIN_CHUNK_PAIRS)
    cells = {
        "row": np.concatenate([p["row"] + a for a, p in parts]) if parts else np.zeros(0, np.int64),
        "edges": np.concatenate([p["edges"] for _, p in parts]) if parts else np.zeros((0, K), np.int64),
        "lo": np.concatenate([p["lo"] for _, p in parts]) if parts else np.zeros(0),
        "hi": np.concatenate([p["hi"] for _, p in parts]) if parts else np.zeros(0),
    }
    xy, starts, offset = [], [np.zeros(1, np.int64)], 0
    for _, p in parts:
        xy.append(p["xy"])
        starts.append(p["start"][1:] + offset)
        offset += len(p["xy"])
    cells["xy"] = np.concatenate(xy) if xy else np.zeros((0, 2))
    cells["start"] = np.concatenate(starts)
    for key in ("slices", "killed", "empty"):
        stats[f"noise_{key}"] = int(sum(p[key] for _, p in parts))
    stats["cells"] = int(len(cells["lo"]))
    stats["coarse"] = bool(any(p["coarse"] for _, p in parts))
    block = build_regions(ws, query, cells, lo, hi, cast=_cast_rays)
    return [block] if len(block) else []


def _cast_rays(ws: Workspace, origins: np.ndarray, dirs: np.ndarray, reach: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First wall along each ray up to its reach: (distance, edge), (inf, -1) if none (on the kernel threads)."""
    grid = edge_grid(ws)
    pad = tol.BOX_MARGIN * max(ws.scale, 1.0)
    o = np.ascontiguousarray(origins, dtype=float)
    u = np.ascontiguousarray(dirs, dtype=float)
    r = np.ascontiguousarray(reach, dtype=float)

    def run(lo, hi):
        return ray_first_hits(o[lo:hi], u[lo:hi], r[lo:hi], pad, tol.RAY_PARAM, ws.a, ws.b, grid)

    parts = _in_chunks(len(o), run)
    if not parts:
        return np.zeros(0), np.zeros(0, dtype=np.int64)
    return np.concatenate([p[0] for _, p in parts]), np.concatenate([p[1] for _, p in parts])


# ----------------------------------------------------------------------
# three or more readings
def _isolate(ws: Workspace, query: Query, base: tuple[int, int], stats: dict) -> list[LocusBlock]:
    """Poses explaining K >= 3 readings.

    From each two-beam candidate piece (on-edge and facing conditions of the
    base beams, before any blocking test), the next beam's "hit on the line of
    edge e" condition is one degree-1 equation in theta (linear in s on
    segments): its roots are candidate poses, each verified by ray casting
    every beam.  Where the condition holds along a whole piece (symmetric or
    degenerate rigs and maps), the piece is kept as a continuum: restricted to
    where that beam's hit lies on e, then treated the same way for the
    remaining beams, and finally trimmed for blocking like a two-beam locus.
    """
    arcs, segs = _candidates(ws, query, base, stats)
    rest = [k for k in range(len(query.rig)) if k not in base]
    poses: list[np.ndarray] = []
    pose_edges: list[np.ndarray] = []
    blocks = []
    for fam, label in ((arcs, "arc"), (segs, "segment")):
        cont = fam
        for step, k in enumerate(rest):
            if len(cont) == 0:
                break
            ident_rows, ident_edges = [], []
            geo, lo_all, hi_all = _kernel_rows(cont)
            g_body = np.ascontiguousarray(cont.g_body, dtype=float)
            grid = edge_grid(ws)
            # Pieces in chunks: (piece, edge) rows near the hit paths are many (bounds peak memory).
            for lo in range(0, len(cont), ISOLATE_CHUNK):
                hi_c = min(lo + ISOLATE_CHUNK, len(cont))
                # A margin keeps boxes of straight hit paths (zero width) from degenerating.
                margin = 1e-9 * max(ws.scale, 1.0)

                def run(a, b, lo=lo):
                    return hit_path_edges(
                        bool(cont.periodic), geo[lo + a : lo + b], lo_all[lo + a : lo + b], hi_all[lo + a : lo + b],
                        float(g_body[k, 0]), float(g_body[k, 1]), margin, ws.a, ws.b, grid,
                    )

                parts = _in_chunks(hi_c - lo, run)
                pc = np.concatenate([q[0] + a + lo for a, q in parts])
                e = np.concatenate([q[1] for _, q in parts])
                # Walls known only to their rounding: beam k's wall against the base walls' directions.
                slack = ws.direction_error[e] + ws.direction_error[cont.edges[pc, base[0]]] + ws.direction_error[cont.edges[pc, base[1]]]
                roots, ident = cont.line_crossings(pc, k, ws.normals[e], ws.offsets[e], slack)
                r_rows, r_col = np.nonzero(np.isfinite(roots) & ~ident[:, None])
                if len(r_rows):
                    prow = pc[r_rows]
                    par = roots[r_rows, r_col]
                    poses.append(cont.pose(prow, par))
                    ed = cont.edges[prow].copy()
                    ed[:, k] = e[r_rows]
                    pose_edges.append(ed)
                ident_rows.append(pc[ident])
                ident_edges.append(e[ident])
            ident_rows = np.concatenate(ident_rows) if ident_rows else np.zeros(0, dtype=np.int64)
            # Continuum: beam k's line condition holds along the whole piece.
            if len(ident_rows):
                rows, ee = ident_rows, np.concatenate(ident_edges)
                parts = cont.restrict(rows, k, ws, ee)
                nxt = cont.take(rows[parts.group], parts.lo, parts.hi)
                nxt.edges[:, k] = ee[parts.group]
                cont = nxt
            else:
                cont = cont.take(np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0))
        if len(cont):
            beams = list(base) + rest
            kept = _verify_slivers(ws, query, cont, _trim_blocked(ws, query, cont, beams, stats, f"continuum_{label}"))
            blocks.append(_arc_loci(cont, kept, query) if label == "arc" else _segment_loci(cont, kept, query))
    stats["candidate_poses"] = int(sum(len(p) for p in poses))
    if poses:
        P = np.concatenate(poses)
        E = np.concatenate(pose_edges)
        # Beams not used to find the candidates first: they reject most of them.
        ok, hit_edges = _verify_poses(ws, query, P, order=rest[1:] + list(base) + rest[:1])
        # A candidate comes from the *line* of an edge; the wall actually hit (by ray casting)
        # may be a collinear neighbour, which is the one to report.
        P, E = P[ok], hit_edges[ok]
        # Candidates come from the lines of the walls near each hit path, and a wall nearly
        # collinear with the one hit (a row of obstacles drawn to a few 1e-8 m) gives a root
        # 1e-7 away that the ray cast still accepts; on the walls actually hit both converge
        # to the same pose, which the dedupe then keeps once.
        # A candidate whose walls' exact solution lies farther away than the accuracy poses are
        # held to (tolerance.TRUE_POSE), where the rays hit other walls, only came close to the
        # readings (walls parallel to 1e-6 rad: a flat ellipse crossing a line at a glancing
        # angle): it is no pose of the map, and is dropped.
        Q, exact = _polish_poses(ws, query, P, E)
        moved = np.flatnonzero(np.any(Q != P, axis=1))
        drop = np.zeros(len(P), dtype=bool)
        if len(moved):
            ok_q, edges_q = _verify_poses(ws, query, Q[moved])
            same = ok_q & np.all(edges_q == E[moved], axis=1)
            turn = np.abs(np.remainder(Q[moved, 2] - P[moved, 2] + math.pi, TWO_PI) - math.pi)
            shift = np.hypot(*(Q[moved, :2] - P[moved, :2]).T) + ws.scale * turn
            drop[moved] = ~same & exact[moved] & (shift > tol.TRUE_POSE * max(ws.scale, 1.0))
            P[moved[same]] = Q[moved[same]]
        P, E = P[~drop], E[~drop]
        stats["poses_without_exact_solution"] = int(drop.sum())
        keep = _dedupe_poses(P, E, ws.scale)
        blocks.append(PointBlock(query, E[keep], P[keep]))
    return blocks


def _kernel_rows(fam) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A family's pieces as the kernels take them: (geo (n, 6), lo, hi), contiguous.

    ``geo`` holds center, u, v for arcs; p0, tau, theta (and a 0) for segments.
    """
    m = len(fam)
    if m == 0:
        geo = np.zeros((0, 6))
    elif fam.periodic:
        geo = fam.geo if fam.geo is not None else np.column_stack([fam.center, fam.u, fam.v])
    else:
        geo = np.column_stack([fam.p0, fam.tau, fam.theta, np.zeros(m)])
    return (
        np.ascontiguousarray(geo, dtype=float),
        np.ascontiguousarray(fam.lo, dtype=float),
        np.ascontiguousarray(fam.hi, dtype=float),
    )


def _verify_poses(ws: Workspace, query: Query, poses_all: np.ndarray, order: Sequence[int] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Which poses (n, 3) reproduce every reading by ray casting; and each beam's first edge.

    A pose passes when every beam origin is in free space and every ray's
    first boundary point is at its reading within ``tolerance.READING_REL``.
    Beams are checked in ``order`` (default: 0, 1, ...), each on the poses
    that passed the ones before; the first edges are reported for the poses
    that pass (-1 where a pose failed an earlier beam).
    """
    n_all, K = len(poses_all), len(query.rig)
    origins = query.rig.origins
    ang = query.rig.angles
    d = np.asarray(query.readings)
    edges_all = np.full((n_all, K), -1, dtype=np.int64)
    alive = np.arange(n_all)
    grid = edge_grid(ws)
    pad = tol.BOX_MARGIN * max(ws.scale, 1.0)

    def origin(poses, k):
        c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
        return np.ascontiguousarray(poses[:, :2] + np.column_stack([c * origins[k, 0] - s * origins[k, 1], s * origins[k, 0] + c * origins[k, 1]]))

    for k in order if order is not None else range(K):
        if len(alive) == 0:
            break
        poses = poses_all[alive]
        o = origin(poses, k)
        dirs = np.ascontiguousarray(np.column_stack([np.cos(poses[:, 2] + ang[k]), np.sin(poses[:, 2] + ang[k])]))
        # Only walls along the expected ray, to a bit past d_k, can be hit first.
        reach = np.full(len(o), d[k] * (1 + 1e-6) + 1e-9 * ws.scale)

        def run(lo, hi):
            return ray_first_hits(o[lo:hi], dirs[lo:hi], reach[lo:hi], pad, tol.RAY_PARAM, ws.a, ws.b, grid)

        parts = _in_chunks(len(o), run)
        dist = np.concatenate([p[0] for _, p in parts])
        first = _facing_walls(ws, np.concatenate([p[1] for _, p in parts]), o, dirs, dist)
        # Rounding of far-away coordinates moves the hit by ulps / sin(incidence) along the ray.
        safe = np.maximum(first, 0)
        sin_inc = np.abs(trig.cross2(dirs, ws.directions[safe]))
        floor = tol.DIRECTION_ULPS * np.finfo(float).eps * np.abs(o).max(axis=1) / np.maximum(sin_inc, 1e-6)
        ok = np.abs(dist - d[k]) <= tol.READING_REL * d[k] + floor
        # The origin must be in free space (checked on the few that read right).
        ok[ok] &= ws.contains(o[ok])
        edges_all[alive, k] = first
        alive = alive[ok]
    # And farther from every wall than rounding, as the blocking kernel requires (an edge within
    # RAY_PARAM of the ray's length, or end_ulps of the coordinates, of the origin blocks the
    # ray): checked on the poses that passed every beam.
    for k in range(K):
        if len(alive) == 0:
            break
        o = origin(poses_all[alive], k)
        near = np.maximum(tol.RAY_PARAM * d[k], tol.DIRECTION_ULPS * np.finfo(float).eps * np.abs(o).max(axis=1))
        touching = ws.edge_tree.query(shapely.points(o), predicate="dwithin", distance=near)[0]
        alive = np.delete(alive, touching)
    ok_all = np.zeros(n_all, dtype=bool)
    ok_all[alive] = True
    return ok_all, edges_all


def _facing_walls(ws: Workspace, first: np.ndarray, origins: np.ndarray, dirs: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """The wall each ray reaches from its free side, from the caster's first walls (-1: none).

    The caster stops at a vertex and may name either of its two walls.  A ray from free space
    meets a wall from behind only at an end point; there the wall on the other side of that
    vertex, when it faces the ray, is the one hit (the tip of a spike grazed by the ray: its
    far wall is seen edge-on from behind, its near wall from the front).
    """
    safe = np.maximum(first, 0)
    back = (first >= 0) & (np.einsum("ij,ij->i", ws.normals[safe], dirs) > 0)
    if not back.any():
        return first
    rows = np.flatnonzero(back)
    e = first[rows]
    hit = origins[rows] + dist[rows, None] * dirs[rows]
    prev, nxt = ws.ring_neighbours
    at_end = np.hypot(*(hit - ws.b[e]).T) < np.hypot(*(hit - ws.a[e]).T)
    other = np.where(at_end, nxt[e], prev[e])
    faces = np.einsum("ij,ij->i", ws.normals[other], dirs[rows]) < 0
    out = first.copy()
    out[rows[faces]] = other[faces]
    return out


def _polish_poses(ws: Workspace, query: Query, P: np.ndarray, E: np.ndarray, steps: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Newton steps on "beam k's hit lies on the line of wall E[:, k]" for every beam.

    ``P`` (n, 3) poses (x, y, theta: metres, radians) and ``E`` (n, K) the walls their rays
    hit first.  The residual of beam k is n_e . (p + R(theta) g_k) - c_e (metres), g_k the
    body-frame hit point at reading d_k; with K >= 3 the Jacobian has full rank at an
    isolated pose (a rank-deficient one, at a tangency, takes the least-squares step).  Only
    poses with a residual above ``tolerance.POSE_EXACT_ULPS`` ulps of the map's coordinates
    are stepped; a step is kept only where it lowers the largest residual, and steps stop
    below ``tolerance.POSE_POLISH`` (relative to the workspace scale).  Returns the poses
    (those not stepped unchanged) and whether each now solves its walls' equations to
    rounding (the residual at most ``POSE_EXACT_ULPS`` ulps).
    """
    if len(P) == 0:
        return P.copy(), np.ones(0, dtype=bool)
    rig = query.rig
    d = np.asarray(query.readings, dtype=float)
    g = rig.origins + d[:, None] * np.column_stack([np.cos(rig.angles), np.sin(rig.angles)])  # (K, 2)
    n, c = ws.normals[E], ws.offsets[E]  # (m, K, 2), (m, K)

    def residual(Q, n, c):
        cs, sn = np.cos(Q[:, 2])[:, None], np.sin(Q[:, 2])[:, None]
        hx = Q[:, 0:1] + cs * g[:, 0] - sn * g[:, 1]
        hy = Q[:, 1:2] + sn * g[:, 0] + cs * g[:, 1]
        dhx, dhy = -sn * g[:, 0] - cs * g[:, 1], cs * g[:, 0] - sn * g[:, 1]
        r = n[..., 0] * hx + n[..., 1] * hy - c
        J = np.stack([n[..., 0], n[..., 1], n[..., 0] * dhx + n[..., 1] * dhy], axis=-1)  # (m, K, 3)
        return r, J

    Q = P.copy()
    r, J = residual(Q, n, c)
    err = np.abs(r).max(axis=1)
    exact = tol.POSE_EXACT_ULPS * np.finfo(float).eps * max(np.abs(ws.bounds).max(), ws.scale)
    live = err > exact
    stop = tol.POSE_POLISH * max(ws.scale, 1.0)
    for _ in range(steps):
        idx = np.flatnonzero(live)
        if len(idx) == 0:
            break
        step = -np.einsum("mjk,mk->mj", np.linalg.pinv(J[idx], rcond=1e-12), r[idx])  # least squares, rank-safe
        trial = Q[idx] + step
        r_t, J_t = residual(trial, n[idx], c[idx])
        err_t = np.abs(r_t).max(axis=1)
        better = np.isfinite(err_t) & (err_t < err[idx])
        acc = idx[better]
        Q[acc], r[acc], J[acc], err[acc] = trial[better], r_t[better], J_t[better], err_t[better]
        live[idx[~better]] = False
        live[idx[np.abs(step).max(axis=1) <= stop]] = False
    moved = np.any(Q != P, axis=1)
    Q[moved, 2] = np.mod(Q[moved, 2], TWO_PI)
    return Q, err <= exact


def _dedupe_poses(P: np.ndarray, E: np.ndarray, scale: float) -> np.ndarray:
    """Rows of the poses to keep, in (x, y, theta) order: poses found more than
    once (e.g. a hit at a vertex shared by two edges) are kept once."""
    order = np.lexsort((P[:, 2], P[:, 1], P[:, 0]))
    kept: list[int] = []
    tol_xy = 1e-9 * max(scale, 1.0)
    for r in order.tolist():
        p = P[r]
        dup = False
        for q in kept[-8:]:
            q = P[q]
            if abs(q[0] - p[0]) <= tol_xy and abs(q[1] - p[1]) <= tol_xy and abs(math.remainder(q[2] - p[2], TWO_PI)) <= 1e-9:
                dup = True
                break
        if not dup:
            kept.append(r)
    return np.asarray(kept, dtype=np.int64)
