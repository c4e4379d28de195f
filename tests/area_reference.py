"""An independent reference for single-reading queries: the distances a point can read.

Nothing here comes from rangeloc's solver, areas or hazmat layers: the
workspace is read only for its edge end points (``ws.a``, ``ws.b``) and for
free-space containment (``ws.contains``).

For a point p, the first wall along the ray at heading theta changes only at
the directions of the vertices.  Between two consecutive vertex directions
one wall is hit (found by casting the middle ray against every wall), and its
distance is ``h / cos(theta - psi)`` (h: distance from p to the wall's line,
psi: the direction of the foot of the perpendicular), which is monotone on
either side of psi.  So the set of distances p can read is a union of
intervals, one per angular stretch; at a vertex direction itself the ray
stops at the vertex (or before).  A reading D is possible from p exactly when
some interval contains D (with noise: meets [D - b, D + b]).
"""

from __future__ import annotations

import math

import numpy as np

TWO_PI = 2.0 * math.pi


def _cross(p, q):
    return p[..., 0] * q[..., 1] - p[..., 1] * q[..., 0]


def first_walls(a: np.ndarray, b: np.ndarray, p: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance and index of the first wall along rays from p at headings theta (brute force over every wall)."""
    d = np.column_stack([np.cos(theta), np.sin(theta)])[:, None, :]
    e = (b - a)[None]
    w = (a - p)[None]
    den = _cross(d, e)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = _cross(w, e) / den
        u = _cross(w, d) / den
    ok = (den != 0) & (t > 1e-12) & (u >= -1e-12) & (u <= 1 + 1e-12)
    t = np.where(ok, t, np.inf)
    k = np.argmin(t, axis=1)
    return t[np.arange(len(theta)), k], np.where(np.isfinite(t.min(axis=1)), k, -1)


def distance_intervals(a: np.ndarray, b: np.ndarray, p) -> np.ndarray:
    """The distances readable from p (in free space): (m, 2) intervals [lo, hi], metres.

    One interval per stretch between consecutive vertex directions, plus the
    single distances read exactly at the vertex directions.
    """
    p = np.asarray(p, dtype=float)
    verts = np.unique(np.concatenate([a, b]), axis=0)
    ang = np.unique(np.mod(np.arctan2(verts[:, 1] - p[1], verts[:, 0] - p[0]), TWO_PI))
    lo_ang = ang
    hi_ang = np.append(ang[1:], ang[0] + TWO_PI)
    mid = 0.5 * (lo_ang + hi_ang)
    _, wall = first_walls(a, b, p, mid)
    out = []
    for k in np.flatnonzero(wall >= 0):
        e = wall[k]
        tau = (b[e] - a[e]) / np.hypot(*(b[e] - a[e]))
        foot = a[e] + np.dot(p - a[e], tau) * tau
        h = float(np.hypot(*(foot - p)))
        psi = math.atan2(foot[1] - p[1], foot[0] - p[0])

        def r(theta):
            return h / math.cos(theta - psi)

        ends = [r(lo_ang[k]), r(hi_ang[k])]
        lo, hi = min(ends), max(ends)
        # the foot inside the stretch: the nearest point of the wall is seen
        off = math.remainder(psi - lo_ang[k], TWO_PI)
        if 0 < (off if off >= 0 else off + TWO_PI) < hi_ang[k] - lo_ang[k]:
            lo = h
        out.append((lo, hi))
    # the rays at the vertex directions themselves
    dist, hit = first_walls(a, b, p, ang)
    out.extend((d, d) for d in dist[hit >= 0])
    return np.asarray(out, dtype=float).reshape(-1, 2)


def can_read(ws, points, d_lo: float, d_hi: float | None = None) -> np.ndarray:
    """Whether some heading at each point reads a distance in [d_lo, d_hi] (d_hi = d_lo: exactly d_lo).

    Points outside free space read nothing.
    """
    d_hi = d_lo if d_hi is None else d_hi
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    inside = ws.contains(points)
    out = np.zeros(len(points), dtype=bool)
    a, b = np.asarray(ws.a, dtype=float), np.asarray(ws.b, dtype=float)
    for k in np.flatnonzero(inside):
        iv = distance_intervals(a, b, points[k])
        out[k] = bool(np.any((iv[:, 0] <= d_hi) & (iv[:, 1] >= d_lo)))
    return out


def headings_reading(ws, p, d_lo: float, d_hi: float | None = None, n: int = 1 << 16) -> np.ndarray:
    """Headings (radians, on a fine grid of n directions) whose first hit from p is within [d_lo, d_hi]."""
    d_hi = d_lo if d_hi is None else d_hi
    theta = np.arange(n) * (TWO_PI / n)
    dist, _ = first_walls(np.asarray(ws.a, float), np.asarray(ws.b, float), np.asarray(p, float), theta)
    return theta[(dist >= d_lo) & (dist <= d_hi)]
