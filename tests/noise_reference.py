"""Independent references for bounded-noise answers.

* :func:`loci_poses` -- feasible poses from *exact* loci: the exact solver run
  on readings (and beam directions) drawn inside the bounds, the box's corners
  included, each locus sampled densely.  Every such pose is feasible (its true
  readings are those readings), so every one must lie in the answer; and the
  pixels they cover estimate the feasible xy-area from below (so a tightness
  ratio measured against them errs on the pessimistic side).
* :func:`grid_poses` -- a fine (x, y, theta) grid over the map, read by plain
  ray casting against every edge: the poses whose readings fall within the
  bounds are feasible and must lie in the answer.
* :func:`inside` -- pose-in-answer test written from the JSON contract alone
  (theta in [a, b] mod 2 pi, p in the closed polygon, within a slack).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import shapely

from rangeloc import Rig, locate
from rangeloc.hazmat.raycast import first_hits

TWO_PI = 2 * math.pi


def _levels(lo: float, hi: float, n: int) -> np.ndarray:
    return np.linspace(lo, hi, max(2, n))


def loci_poses(ws, rig: Rig, readings, noise, n_levels: int = 5, n_angle: int = 3, spacing: float = 5e-4) -> np.ndarray:
    """Feasible poses (m, 3) on exact loci of readings (and beam-2.. directions) inside the bounds.

    Readings: ``n_levels`` values per beam across [d - b, d + b] (the corners
    included), every combination; directions of beams 2..K: ``n_angle``
    values across [phi - angle, phi + angle].  Loci are sampled every
    ``spacing`` metres (arcs by their heading, segments by length).
    """
    d = np.asarray(readings, dtype=float)
    K = len(d)
    levels = [_levels(*noise.interval(v), n_levels) for v in d]
    if noise.angle > 0:
        turns = _levels(-noise.angle, noise.angle, n_angle)
    else:
        turns = np.zeros(1)
    out = []
    for dd in itertools.product(*levels):
        for turn in itertools.product(turns, repeat=K - 1):
            beams = [(tuple(rig.origins[0]), float(rig.angles[0]))] + [
                (tuple(rig.origins[k]), float(rig.angles[k] + turn[k - 1])) for k in range(1, K)
            ]
            try:
                res = locate(ws, Rig.from_beams(beams), dd)
            except Exception:  # a rig made degenerate by the turn (same ray): no poses from it
                continue
            for loc in res.loci:
                if loc.kind == "arc":
                    size = float(np.abs(loc.basis).sum())
                    n = max(3, int(math.ceil((loc.theta_hi - loc.theta_lo) * size / spacing)))
                    out.append(loc.sample(min(n, 20000)))
                elif loc.kind == "segment":
                    n = max(3, int(math.ceil(loc.length / spacing)))
                    out.append(loc.sample(min(n, 20000)))
                else:
                    out.append(np.array([loc.pose()]))
    return np.concatenate(out) if out else np.zeros((0, 3))


def cast_all(ws, origins: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """First-hit distances by casting every ray against every edge (rangeloc.hazmat.raycast.first_hits)."""
    dist, _ = first_hits(origins, dirs, ws.a, ws.b)
    return dist


def readings_at(ws, rig: Rig, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Readings (n, K) of poses (n, 3) by plain ray casting, and whether every origin is in free space."""
    K = len(rig)
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    out = np.empty((len(poses), K))
    free = np.ones(len(poses), dtype=bool)
    for k in range(K):
        o = np.column_stack([poses[:, 0] + c * rig.origins[k, 0] - s * rig.origins[k, 1], poses[:, 1] + s * rig.origins[k, 0] + c * rig.origins[k, 1]])
        t = poses[:, 2] + rig.angles[k]
        free &= ws.contains(o)
        out[:, k] = cast_all(ws, o, np.column_stack([np.cos(t), np.sin(t)]))
    return out, free


def grid_poses(ws, rig: Rig, readings, noise, step: float, n_theta: int) -> np.ndarray:
    """Feasible poses of an (x, y, theta) grid (``step`` metres, ``n_theta`` headings) read at the nominal directions."""
    x0, y0, x1, y1 = ws.bounds
    xs = np.arange(x0 + 0.5 * step, x1, step)
    ys = np.arange(y0 + 0.5 * step, y1, step)
    X, Y = np.meshgrid(xs, ys)
    pts = np.column_stack([X.ravel(), Y.ravel()])
    pts = pts[ws.contains(pts)]
    ths = np.arange(n_theta) * (TWO_PI / n_theta)
    poses = np.column_stack([np.repeat(pts, len(ths), axis=0), np.tile(ths, len(pts))])
    d = np.asarray(readings, dtype=float)
    lo = np.array([noise.interval(v)[0] for v in d])
    hi = np.array([noise.interval(v)[1] for v in d])
    out = []
    for s in range(0, len(poses), 20000):
        chunk = poses[s : s + 20000]
        r, free = readings_at(ws, rig, chunk)
        ok = free & np.all((r >= lo) & (r <= hi), axis=1)
        out.append(chunk[ok])
    return np.concatenate(out) if out else np.zeros((0, 3))


def cells_of(doc: dict) -> list[tuple[float, float, np.ndarray]]:
    """(a, b, polygon) of every cell of a rangeloc-loci/1 document's regions."""
    return [(c["theta"][0], c["theta"][1], np.asarray(c["polygon"])) for l in doc["loci"] if l["kind"] == "region" for c in l["cells"]]


def inside(cells, poses: np.ndarray, slack: float = 1e-9) -> np.ndarray:
    """Whether each pose (x, y, theta) lies in some cell: theta in [a, b] mod 2 pi and p in the closed polygon."""
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    ok = np.zeros(len(poses), dtype=bool)
    if not cells or not len(poses):
        return ok
    polys = np.array([shapely.Polygon(c[2]) for c in cells], dtype=object)
    lo = np.array([c[0] for c in cells])
    hi = np.array([c[1] for c in cells])
    tree = shapely.STRtree(polys)
    pts = shapely.points(poses[:, :2])
    pi, ci = tree.query(pts, predicate="dwithin", distance=slack)
    th = poses[pi, 2]
    t = lo[ci] + np.mod(th - lo[ci], TWO_PI)
    hit = (t <= hi[ci] + slack) | (np.abs(np.remainder(th - lo[ci] + math.pi, TWO_PI) - math.pi) <= slack)
    ok[pi[hit]] = True
    return ok


def covered_area(poses: np.ndarray, pixel: float) -> float:
    """xy-area of the pixels (``pixel`` metres) that the poses fall in: a lower estimate of the area they sweep."""
    if len(poses) == 0:
        return 0.0
    ij = np.floor(poses[:, :2] / pixel).astype(np.int64)
    return len(np.unique(ij, axis=0)) * pixel * pixel


# ----------------------------------------------------------------------
# exact feasibility of positions (rotating sensor: every beam from the position itself)
def _reach_intervals(ws, pts: np.ndarray, X: float):
    """Per point and edge, the headings whose ray meets the edge within distance X: (start, end, valid), (N, E).

    Seen from p, edge e spans headings [psi + ua, psi + ub] (psi: direction of
    the foot of the perpendicular, |u| < pi / 2), along which its distance is
    h / cos(theta - psi); it is within X where |theta - psi| <= acos(h / X).
    """
    a, b = ws.a[None], ws.b[None]
    p = pts[:, None, :]
    e = b - a
    n = np.stack([-e[..., 1], e[..., 0]], axis=-1) / np.hypot(e[..., 0], e[..., 1])[..., None]
    side = np.einsum("nek,nek->ne", np.broadcast_to(n, (len(pts),) + n.shape[1:]), p - a)
    h = np.abs(side)
    foot_dir = -np.sign(side)[..., None] * n
    psi = np.arctan2(foot_dir[..., 1], foot_dir[..., 0])
    va, vb = a - p, b - p
    ua = np.remainder(np.arctan2(va[..., 1], va[..., 0]) - psi + math.pi, TWO_PI) - math.pi
    ub = np.remainder(np.arctan2(vb[..., 1], vb[..., 0]) - psi + math.pi, TWO_PI) - math.pi
    lo_u, hi_u = np.minimum(ua, ub), np.maximum(ua, ub)
    with np.errstate(invalid="ignore", divide="ignore"):
        c = np.arccos(np.clip(h / X, -1.0, 1.0))
    valid = (h < X) & (h > 0)
    s = np.maximum(lo_u, -c)
    t = np.minimum(hi_u, c)
    valid &= t > s
    return psi + s, psi + t, valid


def feasible_positions(ws, readings, noise, alpha: float, pts: np.ndarray) -> np.ndarray:
    """Exactly which positions (N, 2) admit a heading whose two readings lie within the bounds.

    Rotating sensor (both beams from the position, beam 2 turned by alpha),
    no angle noise.  theta is feasible when beam 1's first hit is within
    [lo1, hi1] and beam 2's (at theta + alpha) within [lo2, hi2]: some edge
    within hi and no edge within lo (every edge counts, hit from either side).
    The heading sets are unions and differences of intervals; their
    intersection is decided by a sweep over the sorted interval ends.
    """
    assert noise.angle == 0
    pts = np.asarray(pts, dtype=float).reshape(-1, 2)
    N = len(pts)
    starts, ends, counters = [], [], []
    for k, shift in ((0, 0.0), (1, alpha)):
        lo, hi = noise.interval(readings[k])
        for which, X in ((0, hi), (1, lo)):
            s, t, ok = _reach_intervals(ws, pts, X)
            # Beam 2's headings are theta + alpha: as a set of theta, shift by -alpha.
            s, t = s - shift, t - shift
            s0 = np.mod(s, TWO_PI)
            t0 = s0 + (t - s)
            wrap = t0 > TWO_PI
            ok_a = ok
            starts.append(np.where(ok_a, s0, np.inf))
            ends.append(np.where(ok_a, np.minimum(t0, TWO_PI), np.inf))
            counters.append(np.full(s.shape, 2 * k + which))
            starts.append(np.where(ok & wrap, 0.0, np.inf))
            ends.append(np.where(ok & wrap, t0 - TWO_PI, np.inf))
            counters.append(np.full(s.shape, 2 * k + which))
    S = np.concatenate(starts, axis=1)
    E = np.concatenate(ends, axis=1)
    C = np.concatenate(counters, axis=1)
    pos = np.concatenate([S, E], axis=1)
    cnt = np.concatenate([C, C], axis=1)
    delta = np.concatenate([np.ones_like(S), -np.ones_like(E)], axis=1)
    delta = np.where(np.isfinite(pos), delta, 0.0)
    order = np.argsort(pos, axis=1, kind="stable")
    pos = np.take_along_axis(pos, order, axis=1)
    cnt = np.take_along_axis(cnt, order, axis=1)
    delta = np.take_along_axis(delta, order, axis=1)
    counts = np.stack([np.cumsum(np.where(cnt == q, delta, 0.0), axis=1) for q in range(4)], axis=0)
    with np.errstate(invalid="ignore"):  # (inf - inf between unused slots)
        gap = np.diff(pos, axis=1)
    state = (counts[0, :, :-1] > 0) & (counts[1, :, :-1] == 0) & (counts[2, :, :-1] > 0) & (counts[3, :, :-1] == 0)
    ok = state & (gap > 1e-12) & np.isfinite(gap)
    return ok.any(axis=1) & ws.contains(pts)


def sample_in(geom, n: int, rng) -> np.ndarray:
    """n points uniform in a shapely geometry (rejection from its bounding box)."""
    x0, y0, x1, y1 = geom.bounds
    out = []
    got = 0
    shapely.prepare(geom)
    while got < n:
        m = max(1000, 4 * (n - got))
        pts = np.column_stack([rng.uniform(x0, x1, m), rng.uniform(y0, y1, m)])
        pts = pts[shapely.contains_xy(geom, pts[:, 0], pts[:, 1])]
        out.append(pts)
        got += len(pts)
    return np.concatenate(out)[:n]


def inside_blocks(result, poses: np.ndarray, slack: float = 0.0) -> np.ndarray:
    """:func:`inside` straight from a result's region arrays (no JSON, no shapely): each
    pose against every cell whose slice holds its heading, by the cell's edge half-planes
    (the cells are convex, counter-clockwise)."""
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    ok = np.zeros(len(poses), dtype=bool)
    for blk in getattr(result.loci, "blocks", []):
        if getattr(blk, "kind", None) != "region" or len(blk) == 0:
            continue
        lo, hi = blk.cell_theta[:, 0], blk.cell_theta[:, 1]
        for n, (x, y, th) in enumerate(poses):
            if ok[n]:
                continue
            t = lo + np.mod(th - lo, TWO_PI)
            cand = np.flatnonzero((t <= hi + slack) | (np.abs(np.remainder(th - lo + math.pi, TWO_PI) - math.pi) <= slack))
            for c in cand:
                v = blk.xy[blk.cell_start[c] : blk.cell_start[c + 1]]
                w = np.roll(v, -1, axis=0) - v
                cross = w[:, 0] * (y - v[:, 1]) - w[:, 1] * (x - v[:, 0])
                if np.all(cross >= -slack * np.hypot(w[:, 0], w[:, 1])):
                    ok[n] = True
                    break
    return ok
