"""An independent brute-force reference for two-reading queries.

Nothing here comes from rangeloc's solver, traits or hazmat layers: the
workspace is read only for its edge end points (``ws.a``, ``ws.b``) and for
free-space containment (``ws.contains``); the rig only for its beams' body
frame origins and angles.  Everything else -- line geometry, ray casting,
the pose sweep -- is written from scratch below, on purpose in a different
formulation from the solver's (the sweep is parametrised by the position of
hit 1 along its edge, not by solving for the sensor position).

The reference answers "which poses explain these readings?" by sampling:

* for every ordered edge pair (i, j) that are not parallel and a dense grid of
  headings theta, hit 1 is put on edge i's line and hit 2 = hit 1 + R(theta) w
  (w = g2 - g1, the body-frame vector between the hit points) on edge j's line;
  this fixes hit 1's position along edge i linearly;
* for parallel or identical lines the heading is fixed by
  ``n . R(theta) w = n . (a_j - a_i)`` (solved in closed form) and hit 1 slides
  along edge i (dense samples);
* a candidate pose is accepted when both hits lie in their edges, both beam
  origins are in free space, and plain ray casting from each origin gives the
  reading (the hit is the FIRST boundary point, touching a vertex counts).

The output is a set of poses (x, y, theta), each with the pair that produced
it, all of which are (numerically) valid; a correct solver returns loci
containing all of them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely

TWO_PI = 2.0 * math.pi
EPS = float(np.finfo(float).eps)


# ----------------------------------------------------------------------
# tiny vector helpers (independent of rangeloc.hazmat)
def _cross(p, q):
    return p[..., 0] * q[..., 1] - p[..., 1] * q[..., 0]


def _dot(p, q):
    return p[..., 0] * q[..., 0] + p[..., 1] * q[..., 1]


def _rot(theta, w):
    """R(theta) w for angles theta (n,) and a fixed vector w (2,) -> (n, 2)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([c * w[0] - s * w[1], s * w[0] + c * w[1]], axis=-1)


@dataclass
class Edges:
    """Wall segments of a workspace, with our own line data."""

    a: np.ndarray
    b: np.ndarray
    contains: object  # callable (n, 2) -> (n,) bool

    def __post_init__(self):
        self.a = np.asarray(self.a, dtype=float)
        self.b = np.asarray(self.b, dtype=float)
        d = self.b - self.a
        self.length = np.hypot(d[:, 0], d[:, 1])
        self.tau = d / self.length[:, None]
        self.n = np.stack([-self.tau[:, 1], self.tau[:, 0]], axis=1)  # some unit normal (no orientation)
        lo = np.minimum(self.a.min(axis=0), self.b.min(axis=0))
        hi = np.maximum(self.a.max(axis=0), self.b.max(axis=0))
        self.scale = float(np.hypot(*(hi - lo)))
        self.origin_scale = float(np.abs(np.concatenate([self.a, self.b])).max())
        self.lines = shapely.linestrings(np.stack([self.a, self.b], axis=1))

    @classmethod
    def of(cls, ws) -> "Edges":
        return cls(np.array(ws.a), np.array(ws.b), ws.contains)

    def __len__(self):
        return len(self.a)


# ----------------------------------------------------------------------
# ray casting
def cast(E: Edges, origins, dirs, chunk: int = 1 << 15):
    """First boundary point along each ray: (distance (n,), edge (n,)).

    ``dirs`` must be unit vectors.  Touching an edge's end point counts as a
    hit (a tiny relative slack on the edge parameter); a ray running along an
    edge's line stops at the edge's nearer end point.  Hits at or behind the
    origin (t <= 0) are ignored; callers only cast from free space.
    """
    origins = np.atleast_2d(np.asarray(origins, dtype=float))
    dirs = np.atleast_2d(np.asarray(dirs, dtype=float))
    n = len(origins)
    out_t = np.full(n, np.inf)
    out_e = np.full(n, -1, dtype=np.int64)
    a, b = E.a[None], E.b[None]
    e = (E.b - E.a)[None]
    L = E.length[None]
    step = max(1, chunk * 16 // max(len(E), 1))
    for s0 in range(0, n, step):
        o = origins[s0 : s0 + step, None, :]
        d = dirs[s0 : s0 + step, None, :]
        den = _cross(d, e)  # |den| = |sin(angle)| * L
        w = a - o
        with np.errstate(divide="ignore", invalid="ignore"):
            t = _cross(w, e) / den
            u = _cross(w, d) / den
        transversal = np.abs(den) > 1e-13 * L
        slack_u = 1e-12
        t = np.where(transversal & (u >= -slack_u) & (u <= 1 + slack_u) & (t > 0), t, np.inf)
        # Parallel rays: only collinear ones can hit, at the nearer end point ahead.
        par = ~transversal
        if par.any():
            off_line = np.abs(_cross(w, d))  # distance of a from the ray's line
            coll = par & (off_line <= 1e-12 * (1.0 + E.origin_scale))
            ta = _dot(w, d)
            tb = _dot(b - o, d)
            near = np.where((ta > 0) & (tb > 0), np.minimum(ta, tb), np.where(ta > 0, ta, np.where(tb > 0, tb, np.inf)))
            near = np.where((ta <= 0) & (tb >= 0) | (tb <= 0) & (ta >= 0), 0.0, near)
            t = np.where(coll, np.minimum(t, near), t)
        k = np.argmin(t, axis=1)
        tk = t[np.arange(len(k)), k]
        out_t[s0 : s0 + step] = tk
        out_e[s0 : s0 + step] = np.where(np.isfinite(tk), k, -1)
    return out_t, out_e


def rig_data(rig):
    """Body-frame origins s (K, 2) and angles phi (K,) of a rig's beams."""
    s = np.array([b.origin for b in rig.beams], dtype=float)
    phi = np.array([b.angle for b in rig.beams], dtype=float)
    return s, phi


def readings_at(E: Edges, rig, poses):
    """Ray-cast readings (n, K), origins-in-free-space (n,) and hit edges (n, K) at poses (n, 3)."""
    poses = np.atleast_2d(np.asarray(poses, dtype=float))
    s, phi = rig_data(rig)
    p, th = poses[:, :2], poses[:, 2]
    K = len(phi)
    dist = np.empty((len(poses), K))
    edge = np.empty((len(poses), K), dtype=np.int64)
    for k in range(K):
        o = p + _rot(th, s[k])
        ang = th + phi[k]
        dist[:, k], edge[:, k] = cast(E, o, np.stack([np.cos(ang), np.sin(ang)], axis=1))
    free = np.ones(len(poses), dtype=bool)
    for O in origins_of(rig, poses):
        free &= np.asarray(E.contains(O), dtype=bool)
    return dist, free, edge


def explains(E: Edges, rig, readings, poses, rel: float = 1e-9):
    """Boolean (n,): the pose's origins are free and ray casting reproduces every reading."""
    d = np.asarray(readings, dtype=float)
    dist, free, _ = readings_at(E, rig, poses)
    ok = np.all(np.abs(dist - d[None]) <= rel * np.maximum(d[None], 1.0), axis=1)
    return ok & free


def on_a_wall(E: Edges, points, tol: float, chunk: int = 1 << 16) -> np.ndarray:
    """Whether each point (n, 2) lies within ``tol`` of a wall."""
    points = np.atleast_2d(np.asarray(points, dtype=float))
    out = np.zeros(len(points), dtype=bool)
    step = max(1, chunk // max(len(E), 1))
    for s0 in range(0, len(points), step):
        p = points[s0 : s0 + step, None, :] - E.a[None]  # (m, edges, 2)
        near_line = np.abs(_dot(p, E.n[None])) <= tol
        if not near_line.any():
            continue
        along = _dot(p, E.tau[None])
        out[s0 : s0 + step] = np.any(near_line & (along >= -tol) & (along <= E.length[None] + tol), axis=1)
    return out


def wall_tolerance(E: Edges) -> float:
    """Points this close to a wall are on it, as far as double precision can tell (metres)."""
    return 1e-12 * max(E.scale, 1.0) + 64 * EPS * E.origin_scale


def origins_of(rig, poses) -> list[np.ndarray]:
    """World origins of the distinct beam origins of a rig at poses (n, 3)."""
    s, _ = rig_data(rig)
    poses = np.atleast_2d(poses)
    distinct = np.unique(s, axis=0)
    return [poses[:, :2] + _rot(poses[:, 2], sk) for sk in distinct]


# ----------------------------------------------------------------------
# the sweep
@dataclass
class RefPoses:
    poses: np.ndarray  # (n, 3) x, y, theta in [0, 2 pi)
    pairs: np.ndarray  # (n, 2) edge hit by beam 1, beam 2
    parallel: np.ndarray  # (n,) bool: came from a parallel / identical pair (fixed heading)
    n_theta: int
    slide_step: float = math.inf  # largest spacing of hit-1 samples along an edge (parallel pairs)

    def __len__(self):
        return len(self.poses)


def _candidate_pairs(E: Edges, D: float):
    m = len(E)
    i, j = np.meshgrid(np.arange(m), np.arange(m), indexing="ij")
    i, j = i.ravel(), j.ravel()
    dmin = shapely.distance(E.lines[i], E.lines[j])
    ends_i = [E.a[i], E.b[i]]
    ends_j = [E.a[j], E.b[j]]
    dmax = np.max([np.hypot(*(p - q).T) for p in ends_i for q in ends_j], axis=0)
    slack = 1e-9 * max(D, 1.0)
    ok = (dmin <= D + slack) & (dmax >= D - slack)
    return i[ok], j[ok]


def sweep(ws, rig, readings, n_theta: int = 40000, n_slide: int = 3001, phase: float = 0.3819660112501051,
          rel: float = 1e-9, edges: Edges | None = None) -> RefPoses:
    """Reference poses explaining two readings of a two-beam rig.

    ``n_theta`` headings ``2 pi (k + phase) / n_theta`` (the irrational-ish
    phase keeps the grid off special angles); ``n_slide`` positions of hit 1
    along edge i for each fixed heading of a parallel pair.
    """
    E = edges or Edges.of(ws)
    s, phi = rig_data(rig)
    assert len(phi) == 2, "the reference handles two-beam rigs"
    d = np.asarray(readings, dtype=float)
    g = s + d[:, None] * np.stack([np.cos(phi), np.sin(phi)], axis=1)  # body-frame hit points
    w = g[1] - g[0]
    D = float(np.hypot(*w))
    assert D > 0
    theta = TWO_PI * (np.arange(n_theta) + phase) / n_theta
    Rw = _rot(theta, w)  # (N, 2)
    Rg1 = _rot(theta, g[0])
    I, J = _candidate_pairs(E, D)
    slide = float(E.length.max()) / (n_slide - 1)
    out_p, out_pair, out_par = [], [], []
    tol_edge = 1e-12
    for i, j in zip(I.tolist(), J.tolist()):
        ti, nj = E.tau[i], E.n[j]
        den = float(_dot(nj, ti))  # = +-sin(angle between the lines)
        # Directions are known to ~64 ulps of the coordinates over the length: edges parallel
        # within that are parallel (the ray casting below has the last word either way).
        par_tol = 1e-12 + 64 * EPS * E.origin_scale * (1 / E.length[i] + 1 / E.length[j])
        if abs(den) > par_tol:
            # hit1 = a_i + t1 tau_i on line i; hit2 = hit1 + R w on line j: n_j . hit2 = n_j . a_j
            t1 = (float(_dot(nj, E.a[j] - E.a[i])) - Rw @ nj) / den
            ok = (t1 >= -tol_edge * E.length[i]) & (t1 <= E.length[i] * (1 + tol_edge))
            if not ok.any():
                continue
            th = theta[ok]
            H1 = E.a[i] + t1[ok, None] * ti
            H2 = H1 + Rw[ok]
            t2 = (H2 - E.a[j]) @ E.tau[j]
            ok2 = (t2 >= -tol_edge * E.length[j]) & (t2 <= E.length[j] * (1 + tol_edge))
            if not ok2.any():
                continue
            P = H1[ok2] - Rg1[ok][ok2]
            out_p.append(np.column_stack([P, th[ok2]]))
            out_pair.append(np.tile([i, j], (int(ok2.sum()), 1)))
            out_par.append(np.zeros(int(ok2.sum()), dtype=bool))
        else:
            # Parallel lines: n_i . R(theta) w = n_i . (a_j - a_i), i.e. A cos + B sin = C.
            ni = E.n[i]
            A = float(ni @ w)
            B = float(ni @ np.array([-w[1], w[0]]))
            C = float(ni @ (E.a[j] - E.a[i]))
            r = math.hypot(A, B)
            if r == 0:
                continue
            ratio = C / r
            if abs(ratio) > 1 + 1e-12:
                continue
            base = math.atan2(B, A)
            delta = math.acos(max(-1.0, min(1.0, ratio)))
            roots = {round(math.fmod(base + sgn * delta + 4 * TWO_PI, TWO_PI), 15) for sgn in (1, -1)}
            for th0 in roots:
                th0 = math.fmod(th0, TWO_PI)
                t1 = np.linspace(0.0, E.length[i], n_slide)
                # plus a second, shifted set of samples that avoids the end points
                t1 = np.concatenate([t1, (np.arange(n_slide - 1) + phase) * E.length[i] / (n_slide - 1)])
                Rw0 = _rot(np.array([th0]), w)[0]
                H1 = E.a[i] + t1[:, None] * E.tau[i]
                H2 = H1 + Rw0
                t2 = (H2 - E.a[j]) @ E.tau[j]
                off = np.abs((H2 - E.a[j]) @ E.n[j])
                ok = (t2 >= -tol_edge * E.length[j]) & (t2 <= E.length[j] * (1 + tol_edge))
                ok &= off <= 1e-9 * max(E.scale, 1.0)
                if not ok.any():
                    continue
                P = H1[ok] - _rot(np.array([th0]), g[0])[0]
                out_p.append(np.column_stack([P, np.full(len(P), th0)]))
                out_pair.append(np.tile([i, j], (len(P), 1)))
                out_par.append(np.ones(len(P), dtype=bool))
    if not out_p:
        return RefPoses(np.zeros((0, 3)), np.zeros((0, 2), dtype=np.int64), np.zeros(0, dtype=bool), n_theta, slide)
    poses = np.concatenate(out_p)
    pairs = np.concatenate(out_pair)
    par = np.concatenate(out_par)
    # Cheap filter first (origins in free space), then ray casting on the rest.
    free = np.ones(len(poses), dtype=bool)
    for O in origins_of(rig, poses):
        free &= np.asarray(E.contains(O), dtype=bool)
    poses, pairs, par = poses[free], pairs[free], par[free]
    dist = np.empty((len(poses), len(phi)))
    for k in range(len(phi)):
        ang = poses[:, 2] + phi[k]
        dist[:, k], _ = cast(E, poses[:, :2] + _rot(poses[:, 2], s[k]), np.stack([np.cos(ang), np.sin(ang)], axis=1))
    good = np.all(np.abs(dist - d[None]) <= rel * np.maximum(d[None], 1.0), axis=1)
    poses, pairs, par = poses[good], pairs[good], par[good]
    # A beam origin within rounding of a wall is neither clearly free nor clearly not: such
    # poses are ambiguous and left out (a solver may include or drop them).
    clear = np.ones(len(poses), dtype=bool)
    for O in origins_of(rig, poses):
        clear &= ~on_a_wall(E, O, wall_tolerance(E))
    poses, pairs, par = poses[clear], pairs[clear], par[clear]
    poses[:, 2] = np.mod(poses[:, 2], TWO_PI)
    return RefPoses(poses, pairs, par, n_theta, slide)


# ----------------------------------------------------------------------
# comparing with returned loci (duck-typed: only the public locus attributes)
def _ang_diff(a, b):
    return np.abs(np.mod(a - b + math.pi, TWO_PI) - math.pi)


def distance_per_locus(loci, poses, theta_slack: float = 1e-9, theta_tol: float = 1e-9) -> np.ndarray:
    """(n_loci, n) position distances from each pose to each locus at the same heading (inf elsewhere).

    Arcs: theta inside [theta_lo - slack, theta_hi + slack] (mod 2 pi), distance
    to the arc's position at that theta.  Segments: |theta - segment theta| <=
    theta_tol, distance to the segment.  Isolated poses: same heading, distance.
    """
    poses = np.atleast_2d(poses)
    th = poses[:, 2]
    out = np.full((len(loci), len(poses)), np.inf)
    for r, L in enumerate(loci):
        if L.kind == "arc":
            lo, hi = L.theta_lo, L.theta_hi
            t = lo + np.mod(th - lo, TWO_PI)  # in [lo, lo + 2 pi)
            wrap = t >= lo + TWO_PI - theta_slack
            idx = np.flatnonzero((t <= hi + theta_slack) | wrap)
            tt = np.where(wrap[idx], t[idx] - TWO_PI, t[idx])
            c, u, v = np.asarray(L.center), np.asarray(L.basis[0]), np.asarray(L.basis[1])
            pos = c + np.cos(tt)[:, None] * u + np.sin(tt)[:, None] * v
            out[r, idx] = np.hypot(*(pos - poses[idx, :2]).T)
        elif L.kind == "segment":
            idx = np.flatnonzero(_ang_diff(th, L.theta) <= theta_tol)
            out[r, idx] = point_segment_dist(poses[idx, :2], L.start, L.end) if len(idx) else []
        else:
            idx = np.flatnonzero(_ang_diff(th, L.theta) <= theta_tol)
            out[r, idx] = np.hypot(*(np.asarray(L.position) - poses[idx, :2]).T)
    return out


def distance_to_loci(loci, poses, theta_slack: float = 1e-9, theta_tol: float = 1e-9):
    """For each pose (n, 3): the smallest position distance to a locus at the same heading (inf if none)."""
    poses = np.atleast_2d(poses)
    if not len(loci):
        return np.full(len(poses), np.inf)
    return distance_per_locus(loci, poses, theta_slack, theta_tol).min(axis=0)


def interior_samples(locus, n: int = 20) -> np.ndarray:
    """n poses strictly inside a locus (end points excluded), (n, 3)."""
    f = (np.arange(n) + 0.5) / n
    if locus.kind == "arc":
        th = locus.theta_lo + f * (locus.theta_hi - locus.theta_lo)
        c = np.asarray(locus.center)
        pos = c + np.cos(th)[:, None] * locus.basis[0] + np.sin(th)[:, None] * locus.basis[1]
        return np.column_stack([pos, np.mod(th, TWO_PI)])
    if locus.kind == "segment":
        a, b = np.asarray(locus.start), np.asarray(locus.end)
        pos = a + f[:, None] * (b - a)
        return np.column_stack([pos, np.full(n, locus.theta)])
    return np.array([[locus.position[0], locus.position[1], locus.theta]])


def point_segment_dist(p, a, b):
    p, a, b = (np.asarray(x, dtype=float) for x in (p, a, b))
    e = b - a
    ee = float(e @ e)
    s = np.clip(((p - a) @ e) / ee, 0.0, 1.0) if ee > 0 else np.zeros(p.shape[:-1])
    return np.hypot(*(a + s[..., None] * e - p).T)


# ----------------------------------------------------------------------
# assertions shared by the test modules


def position_floor(E: Edges, locus=None) -> float:
    """Rounding floor of a pose's position (metres): 64 ulps of the largest magnitude involved.

    That is the map's coordinates, and for an arc the size of its parameters:
    ``center + cos t u + sin t v`` cannot be evaluated more precisely than
    eps * (|center| + |u| + |v|), and the center of the ellipse of two nearly
    parallel walls is far away.
    """
    mag = E.origin_scale
    if locus is not None and locus.kind == "arc":
        mag = max(mag, float(np.abs(locus.center).max() + np.abs(locus.basis).max(axis=1).sum()))
    return 64 * EPS * mag


def reading_tolerance(E: Edges, readings, incidence_sin=1.0, floor: float | None = None) -> np.ndarray:
    """Allowed |cast - reading|: 1e-9 relative, plus the position floor divided by the sine
    of the angle between ray and wall.

    The floor only matters far from the origin (at 1e4 m a coordinate carries
    ~2e-12 m of rounding, more than 1e-9 of a 1 mm reading), on arcs with a
    far-away center, and for rays grazing their wall, where a position error
    delta moves the hit by delta / sin(incidence) along the ray.
    """
    d = np.asarray(readings, dtype=float)
    floor = position_floor(E) if floor is None else floor
    return 1e-9 * d + floor / np.maximum(np.asarray(incidence_sin), 1e-6)


def check_locus_valid(E: Edges, rig, readings, locus, n: int = 20) -> list[str]:
    """Problems with one returned locus, judged by our own ray casting (empty list = fine)."""
    return check_loci_valid(E, rig, readings, [locus], n)


def check_loci_valid(E: Edges, rig, readings, loci, n: int = 20, position_slack: float = 0.0) -> list[str]:
    """Problems with returned loci, judged by our own ray casting (empty list = fine).

    Samples n interior poses of each locus (all loci in one batch); each must
    have its beam origins in free space and off the walls, reproduce every
    reading, and hit the edges the locus claims.  ``position_slack`` (metres)
    widens the position floor, e.g. by a multiple of the query's own
    conditioning estimate (``stats["conditioning"]["position"]``).
    """
    loci = list(loci)
    if not loci:
        return []
    S = np.concatenate([interior_samples(L, n) for L in loci])
    owner = np.concatenate([np.full(len(interior_samples(L, n)), r) for r, L in enumerate(loci)])
    edges = np.array([L.edges for L in loci], dtype=np.int64)[owner]  # (m, K)
    floor = np.array([position_floor(E, L) for L in loci])[owner] + position_slack
    dist, free, _ = readings_at(E, rig, S)
    d = np.asarray(readings, dtype=float)
    s, phi = rig_data(rig)
    err = np.abs(dist - d[None])
    inc = np.ones_like(err)
    tau_ang = np.arctan2(E.tau[:, 1], E.tau[:, 0])
    for k in range(len(phi)):
        e = edges[:, k]
        ok = e >= 0
        inc[ok, k] = np.abs(np.sin(S[ok, 2] + phi[k] - tau_ang[e[ok]]))
    tol = reading_tolerance(E, d[None], inc, floor[:, None])
    on_wall = np.zeros(len(S), dtype=bool)
    for O in origins_of(rig, S):
        on_wall |= on_a_wall(E, O, wall_tolerance(E))
    bad = np.any(err > tol, axis=1)
    offs = np.zeros((len(S), len(phi)))
    for k in range(len(phi)):
        g = s[k] + d[k] * np.array([math.cos(phi[k]), math.sin(phi[k])])
        H = S[:, :2] + _rot(S[:, 2], g)
        e = np.maximum(edges[:, k], 0)
        A, B = E.a[e], E.b[e]
        ab = B - A
        t = np.clip(_dot(H - A, ab) / np.maximum(_dot(ab, ab), 1e-300), 0.0, 1.0)
        offs[:, k] = np.where(edges[:, k] >= 0, np.hypot(*(A + t[:, None] * ab - H).T), 0.0)
    off_bad = offs > (1e-9 * max(E.scale, 1.0) + floor)[:, None]
    out = []
    for r, L in enumerate(loci):
        m = owner == r
        if not (~free[m]).any() and not (on_wall[m] & free[m]).any() and not bad[m].any() and not off_bad[m].any():
            continue
        desc = f"{L.kind} edges={L.edges}"
        Sm, fr, ow, bd = S[m], free[m], on_wall[m] & free[m], bad[m]
        if (~fr).any():
            out.append(f"{desc}: {int((~fr).sum())}/{n} samples have a beam origin outside free space, e.g. pose {Sm[~fr][0].tolist()}")
        if ow.any():
            out.append(f"{desc}: {int(ow.sum())}/{n} samples have a beam origin on a wall (within rounding), e.g. pose {Sm[ow][0].tolist()}")
        if bd.any():
            q = int(np.argmax(bd))
            out.append(f"{desc}: {int(bd.sum())}/{n} samples do not reproduce the readings {d.tolist()}: cast {dist[m][q].tolist()} at pose {Sm[q].tolist()}")
        for k in range(len(phi)):
            if off_bad[m, k].any():
                out.append(f"{desc}: beam {k + 1}'s hit is {offs[m, k].max():.3g} m off its claimed edge {L.edges[k]}")
    return out


def check_agreement(ws, rig, readings, loci, ref: RefPoses, pos_tol: float = 1e-6,
                    theta_slack: float = 1e-9, edges: Edges | None = None) -> list[str]:
    """(a) every reference pose is on a returned locus; (b) every locus is valid; (c) the reference sees every long locus."""
    E = edges or Edges.of(ws)
    problems: list[str] = []
    per = distance_per_locus(loci, ref.poses, theta_slack=theta_slack, theta_tol=theta_slack) if len(loci) else np.full((0, len(ref)), np.inf)
    if len(ref):
        dist = per.min(axis=0) if len(loci) else np.full(len(ref), np.inf)
        miss = ~(dist <= pos_tol)
        if miss.any():
            P = ref.poses[miss]
            pairs = np.unique(ref.pairs[miss], axis=0).tolist()
            problems.append(
                f"(a) {int(miss.sum())}/{len(ref)} reference poses lie on no returned locus (pairs {pairs[:8]}), "
                f"e.g. pose {P[0].tolist()} (nearest locus at same heading: {dist[miss][0]:.3g} m)"
            )
    problems += ["(b) " + p for p in check_loci_valid(E, rig, readings, loci)]
    # (c): a locus long enough for the grid (or the slide samples) must carry reference poses.
    step = TWO_PI / ref.n_theta
    for r, L in enumerate(loci):
        long_arc = L.kind == "arc" and (L.theta_hi - L.theta_lo) > 40 * step
        long_seg = L.kind == "segment" and L.length > 40 * ref.slide_step
        if (long_arc or long_seg) and not (per[r] <= pos_tol).any():
            what = f"theta=[{L.theta_lo:.6f}, {L.theta_hi:.6f}]" if long_arc else f"theta={L.theta:.9f} length {L.length:.3g}"
            problems.append(f"(c) {L.kind} edges={L.edges} {what} carries no reference pose")
    return problems
