"""Geometric traits of candidate loci: what a curve is and where its events are.

The solver's combinatorial part (:mod:`rangeloc.solver`) is written against
two families of candidate curves, each holding many pieces at once:

* :class:`ArcFamily` -- for a pair of non-parallel walls the position is
  ``p(theta) = c + cos(theta) u + sin(theta) v``; the parameter is theta.
* :class:`SegmentFamily` -- for parallel (or identical) walls the heading is
  fixed and ``p(s) = p0 + s tau``; the parameter is s (metres).

For every beam k the world origin ``O_k`` and hit point ``H_k`` are curves of
the same kind (``O_k = p + R(theta) s_k``, ``H_k = p + R(theta) g_k`` with g_k
the hit point in the body frame).  A family answers, vectorised over rows:
the points at given parameters and the bounding box swept over a piece.  The
blocking stage's *events* (parameters where a fixed point crosses a beam's
line, or a beam's end points cross a fixed line: degree <= 2 trigonometric
polynomials for arcs, linear for segments) are computed one row at a time in
:mod:`rangeloc.hazmat.blocking`, from the same forms.
"""

from __future__ import annotations

import numpy as np

from . import tolerance as tol
from .hazmat import trig
from .hazmat.intervals import IntervalSet, breakpoints, midpoints, runs

TWO_PI = 2.0 * np.pi


def perp(v: np.ndarray) -> np.ndarray:
    """Rotate (..., 2) vectors by +90 degrees."""
    return np.stack([-v[..., 1], v[..., 0]], axis=-1)


def reading_jacobian(n: np.ndarray, u: np.ndarray, rs: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Derivatives of a reading with respect to the pose (x, y, theta): (..., 3).

    A beam from o = p + R(theta) s along the unit vector u = u(theta + phi)
    reads r = (c - n . o) / (n . u) on the line n . x = c (n its unit normal),
    so dr/dp = -n / (n . u) and dr/dtheta = -(n . (R(theta) s)^perp + r n . u^perp) / (n . u),
    v^perp = (-v_y, v_x).  ``n``, ``u`` and ``rs`` (= R(theta) s, metres) are
    (..., 2), ``r`` (...,) metres; rows with n . u = 0 come out infinite or NaN.
    """
    inv = -1.0 / (n[..., 0] * u[..., 0] + n[..., 1] * u[..., 1])
    J = np.empty(inv.shape + (3,))
    J[..., 0] = inv * n[..., 0]
    J[..., 1] = inv * n[..., 1]
    J[..., 2] = inv * ((n[..., 1] * rs[..., 0] - n[..., 0] * rs[..., 1]) + r * (n[..., 1] * u[..., 0] - n[..., 0] * u[..., 1]))
    return J


class ArcFamily:
    """Pieces of ellipses p(theta) = c + cos u + sin v, theta in [lo, hi]."""

    periodic = True

    def __init__(self, center, u, v, lo, hi, s_body: np.ndarray, g_body: np.ndarray, angles: np.ndarray, geo: np.ndarray | None = None):
        self.center, self.u, self.v = center, u, v
        #: (n, 6) center, u, v side by side when the family was built from one such array (the kernels' layout).
        self.geo = geo
        self.lo, self.hi = lo, hi
        self.s_body = s_body  # (K, 2) beam origins in the body frame
        self.g_body = g_body  # (K, 2) hit points in the body frame
        self.angles = angles  # (K,) beam directions in the body frame

    def __len__(self) -> int:
        return len(self.lo)

    def _form(self, rows, offset: np.ndarray) -> np.ndarray:
        # R(theta) w = cos * w + sin * perp(w): add w and perp(w) to the basis.
        return np.stack(
            [self.center[rows], self.u[rows] + offset, self.v[rows] + perp(offset)], axis=1
        )

    def origin_form(self, rows, k: int) -> np.ndarray:
        return self._form(rows, np.broadcast_to(self.s_body[k], (len(rows), 2)))

    def hit_form(self, rows, k: int) -> np.ndarray:
        return self._form(rows, np.broadcast_to(self.g_body[k], (len(rows), 2)))

    def points(self, rows, k: int, param: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Origin and hit of beam k at param (rows, m) -> two (rows, m, 2) arrays."""
        return (
            trig.evaluate_form(self.origin_form(rows, k), param),
            trig.evaluate_form(self.hit_form(rows, k), param),
        )

    def path_boxes(self, rows, k: int):
        """Axis-aligned boxes of the origin path and of the hit path: ((min, max), (min, max))."""
        lo, hi = self.lo[rows], self.hi[rows]
        return (
            trig.form_extent(self.origin_form(rows, k), lo, hi),
            trig.form_extent(self.hit_form(rows, k), lo, hi),
        )

    def take(self, rows, lo: np.ndarray, hi: np.ndarray) -> "ArcFamily":
        """Pieces on the same curves as ``rows`` with new parameter ranges."""
        fam = ArcFamily(self.center[rows], self.u[rows], self.v[rows], lo, hi, self.s_body, self.g_body, self.angles)
        fam.edges = self.edges[rows].copy()
        return fam

    def restrict(self, rows, k: int, ws, e: np.ndarray) -> IntervalSet:
        """Parts of pieces ``rows`` where beam k's hit lies within edge e and faces it from free space.

        Returns intervals grouped by position in ``rows``.
        """
        H = self.hit_form(rows, k)
        t = trig.dot_form(H, ws.directions[e])
        t[:, 2] -= np.einsum("ij,ij->i", ws.directions[e], ws.a[e])
        upper = -t
        upper[:, 2] += ws.lengths[e]
        ray = np.array([np.cos(self.angles[k]), np.sin(self.angles[k])])
        n = ws.normals[e]
        facing = np.column_stack([-(n @ ray), -(n @ perp(ray)), np.zeros(len(e))])
        coef = np.stack([t, upper, facing], axis=1)
        lo, hi = self.lo[rows], self.hi[rows]
        r = trig.linear_roots(coef.reshape(-1, 3)).reshape(len(e), -1)
        r = lo[:, None] + np.mod(r - lo[:, None], TWO_PI)
        bp = breakpoints(lo, hi, r)
        mid = midpoints(bp)
        val = trig.eval_linear(coef.reshape(-1, 3), np.repeat(mid, 3, axis=0)).reshape(len(e), 3, -1)
        return runs(bp, np.all(val >= 0, axis=1))

    def line_crossings(
        self, rows, k: int, n: np.ndarray, c: np.ndarray, slack: np.ndarray | float = 0.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """Parameters in the piece where H_k lies on the line n.x = c; and rows where that holds throughout.

        ``slack`` (radians) is the uncertainty of the walls' directions (see
        ``Workspace.direction_error``): within it, a condition counts as
        holding identically.  Returns (roots (rows, 2) NaN-padded, identically (rows,) bool).
        """
        H = self.hit_form(rows, k)
        coef = _line_value(H, n, c)
        # Identically zero: the varying part vanishes relative to the ellipse's size, the constant
        # part relative to that plus the rounding of the coordinates it was computed from.
        size = np.abs(H[:, 1:]).reshape(len(rows), 4).max(axis=1, initial=0.0)
        ulps = tol.DIRECTION_ULPS * np.finfo(float).eps * (np.abs(H[:, 0]).max(axis=1) + np.abs(c))
        ident = (np.abs(coef[:, :2]).max(axis=1) <= (tol.IDENTICALLY_ZERO + slack) * size) & (
            np.abs(coef[:, 2]) <= (tol.IDENTICALLY_ZERO + slack) * size + ulps
        )
        r = trig.linear_roots(coef)
        # Inclusive of the piece's ends, within rounding (tol.PIECE_END_SLACK).
        lo = self.lo[rows][:, None] - tol.PIECE_END_SLACK
        r = lo + np.mod(r - lo, TWO_PI)
        r = np.where(r <= self.hi[rows][:, None] + tol.PIECE_END_SLACK, r, np.nan)
        return r, ident

    def pose(self, rows, param: np.ndarray) -> np.ndarray:
        """Poses (x, y, theta) at param (rows,) -> (rows, 3)."""
        P = np.stack([self.center[rows], self.u[rows], self.v[rows]], axis=1)
        xy = trig.evaluate_form(P, param)
        return np.column_stack([xy, np.mod(param, TWO_PI)])


class SegmentFamily:
    """Straight pieces p(s) = p0 + s tau at fixed heading theta, s in [lo, hi]."""

    periodic = False

    def __init__(self, p0, tau, theta, lo, hi, s_body: np.ndarray, g_body: np.ndarray, angles: np.ndarray):
        self.p0, self.tau, self.theta = p0, tau, theta
        self.lo, self.hi = lo, hi
        self.s_body = s_body
        self.g_body = g_body
        self.angles = angles

    def __len__(self) -> int:
        return len(self.lo)

    def _rot(self, rows, w: np.ndarray) -> np.ndarray:
        th = self.theta[rows]
        c, s = np.cos(th), np.sin(th)
        return np.column_stack([c * w[0] - s * w[1], s * w[0] + c * w[1]])

    def origin0(self, rows, k: int) -> np.ndarray:
        return self.p0[rows] + self._rot(rows, self.s_body[k])

    def hit0(self, rows, k: int) -> np.ndarray:
        return self.p0[rows] + self._rot(rows, self.g_body[k])

    def points(self, rows, k: int, param: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = self.tau[rows][:, None, :] * param[..., None]
        return self.origin0(rows, k)[:, None, :] + t, self.hit0(rows, k)[:, None, :] + t

    def mid_direction(self, rows, k: int) -> np.ndarray:
        """Unit direction of beam k (fixed along a segment piece), (rows, 2)."""
        t = self.theta[rows] + self.angles[k]
        return np.column_stack([np.cos(t), np.sin(t)])

    def path_boxes(self, rows, k: int):
        ends = np.stack([self.lo[rows], self.hi[rows]], axis=1)
        O, H = self.points(rows, k, ends)
        return (O.min(axis=1), O.max(axis=1)), (H.min(axis=1), H.max(axis=1))

    def take(self, rows, lo: np.ndarray, hi: np.ndarray) -> "SegmentFamily":
        fam = SegmentFamily(self.p0[rows], self.tau[rows], self.theta[rows], lo, hi, self.s_body, self.g_body, self.angles)
        fam.edges = self.edges[rows].copy()
        return fam

    def restrict(self, rows, k: int, ws, e: np.ndarray) -> IntervalSet:
        H0 = self.hit0(rows, k)
        d = ws.directions[e]
        slope = np.einsum("ij,ij->i", d, self.tau[rows])
        q = np.einsum("ij,ij->i", d, H0 - ws.a[e])
        with np.errstate(divide="ignore", invalid="ignore"):
            ra, rb = -q / slope, (ws.lengths[e] - q) / slope
        ray = self.mid_direction(rows, k)
        facing = np.einsum("ij,ij->i", ws.normals[e], ray) < 0
        lo = np.maximum(self.lo[rows], np.minimum(ra, rb))
        hi = np.minimum(self.hi[rows], np.maximum(ra, rb))
        # Hit moving along the edge's own line (slope 0 happens only off parallel edges): inside or not at all.
        flat = ~np.isfinite(ra) | ~np.isfinite(rb)
        inside_flat = (q >= 0) & (q <= ws.lengths[e])
        lo = np.where(flat, np.where(inside_flat, self.lo[rows], np.inf), lo)
        hi = np.where(flat, np.where(inside_flat, self.hi[rows], -np.inf), hi)
        ok = facing & (hi - lo > tol.MIN_PIECE)
        idx = np.flatnonzero(ok)
        return IntervalSet(idx, lo[ok], hi[ok])

    def line_crossings(
        self, rows, k: int, n: np.ndarray, c: np.ndarray, slack: np.ndarray | float = 0.0
    ) -> tuple[np.ndarray, np.ndarray]:
        H0 = self.hit0(rows, k)
        tau = self.tau[rows]
        nt = trig.dot2(n, tau)
        val = trig.dot2(n, H0) - c
        # Identically zero: the hit slides along the line itself (relative to the piece's size,
        # plus the rounding of the coordinates the value was computed from).
        size = np.abs(self.g_body[k]).max() + (self.hi[rows] - self.lo[rows])
        ulps = tol.DIRECTION_ULPS * np.finfo(float).eps * (np.abs(H0).max(axis=1) + np.abs(c))
        ident = (np.abs(nt) <= tol.IDENTICALLY_ZERO + slack) & (
            np.abs(val) <= (tol.IDENTICALLY_ZERO + slack) * size + ulps
        )
        with np.errstate(divide="ignore", invalid="ignore"):
            r = -val / nt
        slack = tol.PIECE_END_SLACK * max(float(np.abs(self.g_body[k]).max()), 1.0)
        inside = np.isfinite(r) & (r >= self.lo[rows] - slack) & (r <= self.hi[rows] + slack)
        out = np.full((len(rows), 2), np.nan)
        out[:, 0] = np.where(inside, r, np.nan)
        return out, ident

    def pose(self, rows, param: np.ndarray) -> np.ndarray:
        xy = self.p0[rows] + self.tau[rows] * param[:, None]
        return np.column_stack([xy, self.theta[rows]])


def pair_ellipse(n1, c1, n2, c2, g1, g2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The ellipse of positions for two non-parallel wall lines, vectorised.

    Beam hits ``H_k = p + R(theta) g_k`` (g_k: body-frame hit points, (2,))
    lie on the lines ``n1 . x = c1`` and ``n2 . x = c2`` (n: (n, 2), c: (n,))
    exactly when ``p(theta) = center + cos(theta) u + sin(theta) v``.

    Returns
    -------
    center, u, v : (n, 2) arrays, metres.
    """
    n1 = np.atleast_2d(n1)
    n2 = np.atleast_2d(n2)
    det = trig.cross2(n1, n2)

    def solve(r1, r2):  # M^-1 [r1, r2] with M = [n1; n2]
        return np.column_stack([(n2[:, 1] * r1 - n1[:, 1] * r2) / det, (-n2[:, 0] * r1 + n1[:, 0] * r2) / det])

    center = solve(np.asarray(c1, dtype=float), np.asarray(c2, dtype=float))
    u = solve(-(n1 @ g1), -(n2 @ g2))
    v = solve(-(n1 @ perp(g1)), -(n2 @ perp(g2)))
    return center, u, v


def _line_value(form: np.ndarray, n: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Degree-1 coefficients of n . F(theta) - c."""
    coef = trig.dot_form(form, n)
    coef[:, 2] -= c
    return coef
