"""Set inversion (SIVIA) over (x, y, theta) boxes: the baseline that bench_noise.py runs beside rangeloc.

A user who wants every pose consistent with bounded-noise range readings and
does not know the algebra of the problem would reach for set inversion via
interval analysis: pave the pose space (x, y, theta) with boxes, and for each
box decide, from an *interval inclusion* of the first-hit distance of every
beam over the box, whether

* the whole box is feasible (**inside**: every beam's distance enclosure lies
  within the readings' bounds, and the box's positions are all in free space),
* no pose of it is (**outside**: some beam's enclosure misses its bounds, or
  the box's positions are all outside free space), or
* neither: it is bisected (along its widest scaled side) until its sides are
  below the minimum box size; the **undecided** boxes left then count as
  possibly feasible.

The answer (inside + undecided boxes) holds every feasible pose as long as the
inclusion is sound, and its xy footprint is what the benchmark compares with
rangeloc's regions.

The interval inclusion of the first-hit distance
------------------------------------------------
Beam k of a rotating sensor (every beam from the position p, direction
theta + phi_k) over a box P x Theta: the directions are u = (cos t, sin t),
t in Theta + phi_k.  For an edge from a to b (w = b - a), with A = a - p and
B = b - p, and cross(v, w) = v_x w_y - v_y w_x,

* ca = cross(u, A), cb = cross(u, B): the ray's line meets the closed segment
  iff ca * cb <= 0;
* dA = u . A, dB = u . B; den = cross(u, w) = cb - ca;
* cross(A, B) = cross(a, b) + w_x p_y - w_y p_x (linear in p: no dependency
  loss), and where the ray meets the segment its distance is
  t = cross(A, B) / den, a convex combination of dA and dB (so
  min(dA, dB) <= t <= max(dA, dB)), and at least |cross(A, B)| / |w|
  (|den| <= |w|).

Each quantity is enclosed by interval arithmetic over the box (``cos`` and
``sin`` of the heading interval with their extrema where the interval holds a
multiple of pi / 2).  Per edge:

* it *can* be hit by some ray of the box unless ca > 0 and cb > 0 throughout,
  or ca < 0 and cb < 0 throughout, or dA < 0 and dB < 0 throughout (both ends
  behind), or den excludes 0 and cross(A, B) / den < 0 throughout (the ray's
  line meets the edge's line behind the origin); where it can, its distance is at least
  ``t_lo = max(0, min(dA.lo, dB.lo), mig(cross(A, B)) / |w|, (cross(A, B) / den).lo)``
  (the last term only where den excludes 0);
* it *is* hit by every ray of the box when ca <= 0 <= cb throughout (or
  cb <= 0 <= ca), den excludes 0 and t = cross(A, B) / den >= 0 throughout;
  then every ray's first hit is at most
  ``t_hi = min(max(dA.hi, dB.hi), (cross(A, B) / den).hi)``.

The first-hit distance of every ray of the box lies in
[min over the edges that can be hit of t_lo, min over the edges hit by every
ray of t_hi] (+inf where no edge qualifies): the first hit of any one ray is
the distance to an edge that ray hits, which is an edge that can be hit (so at
least the lower end), and at most its distance to an edge hit by every ray.
A ray touching a vertex stops there (ca * cb = 0 counts as a hit), as in
rangeloc.  This enclosure is intersected with the reading's bounds
[d - b, d + b] (:meth:`rangeloc.noise.Noise.interval`).

Free space (beam origins in the open interior) is decided by shapely's exact
predicates on the box's xy rectangle: disjoint from the free space = outside;
properly inside it = no objection.

Rounding: every interval operation of :class:`numpy` floats is rounded outward
by one ``np.nextafter`` step on each end (the exact result of +, -, *, / and
sqrt is within half an ulp of the rounded one); ``np.cos`` / ``np.sin`` of an
end point are widened by 2^-48 (over 50 ulps of 1, far beyond the few-ulp
error of any libm or SIMD implementation) and clipped to [-1, 1]; the tests
for a multiple of pi / 2 inside the interval are made with a margin (counting
a candidate extremum too many only widens).

Two implementations of the same bound
-------------------------------------
* :func:`sivia_numpy` -- the inclusion above in outward-rounded numpy
  intervals, vectorised over every box of a bisection generation and every
  edge at once.
* :func:`sivia_codac` -- Codac's ``regular_pave`` (its SIVIA loop) with the
  same pointwise function written as a Codac ``AnalyticFunction``: per edge
  ``chi(max(ca * cb, -t, -max(dA, dB)), min(max(t, 0, |cross(A, B)| / |w|), max(dA, dB)), BIG)``
  and the minimum over the edges, evaluated with ``EvalMode.NATURAL``
  (pointwise this is exactly the first-hit distance; its natural interval
  evaluation is sound because every Codac operator is).  The heading is scaled
  (theta = s / L) so that Codac's single ``eps`` (largest side) gives the same
  minimum box sizes as the numpy version.  Codac's default evaluation mode
  (natural intersected with the centred form) is *not* used: the centred form
  of ``chi`` takes the derivative of one branch and misses the jump, and
  returns enclosures that exclude true values (:func:`codac_enclosure_misses`
  measures it).

Codac and the rounding mode
---------------------------
``import codac`` switches the process's floating-point rounding mode to
upward (``fegetround() == FE_UPWARD``) and leaves it there: Codac's interval
arithmetic relies on it (with round-to-nearest restored,
``Interval(1) / Interval(3)`` is the single float 0.333...3, which excludes
1/3), and everything else in the process then rounds upward too -- numpy,
rangeloc and GEOS (whose robust predicates assume round-to-nearest: shapely
raises ``TopologyException`` on rangeloc's cells).  :func:`import_codac`
imports it and puts round-to-nearest back; Codac's ``AnalyticFunction.eval``
sets upward rounding itself, so the SIVIA loop runs under Codac's mode and the
test callback switches to round-to-nearest around its shapely calls
(:func:`round_to_nearest`); :func:`sivia_codac` restores round-to-nearest
when it returns.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import math
import time
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np
import shapely

TWO_PI = 2.0 * math.pi
#: Distance standing for "no hit" in the Codac expression (beyond any reading).
NO_HIT = 1e9
#: Widening of libm cos / sin values (absolute; |cos| <= 1).
_TRIG_SLACK = 2.0**-48
#: C99 FE_TONEAREST (0 on x86-64 and AArch64 alike).
FE_TONEAREST = 0
_libm = ctypes.CDLL(ctypes.util.find_library("m") or "libm.so.6")


def rounding_mode() -> int:
    """The process's floating-point rounding mode (C ``fegetround()``; FE_TONEAREST = 0)."""
    return int(_libm.fegetround())


@contextmanager
def round_to_nearest():
    """Round-to-nearest inside the block, the previous mode restored after it."""
    saved = _libm.fegetround()
    _libm.fesetround(FE_TONEAREST)
    try:
        yield
    finally:
        _libm.fesetround(saved)


def import_codac():
    """``import codac`` with round-to-nearest put back (the import leaves the process rounding upward)."""
    saved = _libm.fegetround()
    import codac

    _libm.fesetround(saved)
    return codac


# ----------------------------------------------------------------------
# outward-rounded interval arithmetic on (lo, hi) pairs of numpy arrays
def _dn(v):
    return np.nextafter(v, -np.inf)


def _up(v):
    return np.nextafter(v, np.inf)


def iadd(a, b):
    return _dn(a[0] + b[0]), _up(a[1] + b[1])


def isub(a, b):
    return _dn(a[0] - b[1]), _up(a[1] - b[0])


def imul(a, b):
    p = (a[0] * b[0], a[0] * b[1], a[1] * b[0], a[1] * b[1])
    return _dn(np.minimum(np.minimum(p[0], p[1]), np.minimum(p[2], p[3]))), _up(
        np.maximum(np.maximum(p[0], p[1]), np.maximum(p[2], p[3]))
    )


def idiv(a, b):
    """a / b where b excludes 0 (elsewhere the result is meaningless: mask it)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        q = (a[0] / b[0], a[0] / b[1], a[1] / b[0], a[1] / b[1])
    return _dn(np.minimum(np.minimum(q[0], q[1]), np.minimum(q[2], q[3]))), _up(
        np.maximum(np.maximum(q[0], q[1]), np.maximum(q[2], q[3]))
    )


def point(v):
    """The degenerate interval [v, v] of exact floats."""
    return v, v


def _holds_multiple(lo, hi, period: float, offset: float):
    """Whether [lo, hi] may hold offset + k * period for an integer k, and its parity (k even / odd possible).

    Decided with a margin (1e-9 of a period): a candidate too many only widens.
    """
    k_lo = np.ceil((lo - offset) / period - 1e-9)
    k_hi = np.floor((hi - offset) / period + 1e-9)
    any_k = k_lo <= k_hi
    even = any_k & ((k_hi > k_lo) | (np.mod(k_lo, 2) == 0))
    odd = any_k & ((k_hi > k_lo) | (np.mod(k_lo, 2) == 1))
    return even, odd


def icos(t):
    lo, hi = t
    c0, c1 = np.cos(lo), np.cos(hi)
    out_lo = np.minimum(c0, c1) - _TRIG_SLACK
    out_hi = np.maximum(c0, c1) + _TRIG_SLACK
    top, bottom = _holds_multiple(lo, hi, math.pi, 0.0)  # cos = 1 at 2k pi, -1 at (2k + 1) pi
    out_hi = np.where(top, 1.0, out_hi)
    out_lo = np.where(bottom, -1.0, out_lo)
    wide = (hi - lo) >= TWO_PI
    return np.where(wide, -1.0, np.maximum(out_lo, -1.0)), np.where(wide, 1.0, np.minimum(out_hi, 1.0))


def isin(t):
    lo, hi = t
    s0, s1 = np.sin(lo), np.sin(hi)
    out_lo = np.minimum(s0, s1) - _TRIG_SLACK
    out_hi = np.maximum(s0, s1) + _TRIG_SLACK
    top, bottom = _holds_multiple(lo, hi, math.pi, 0.5 * math.pi)  # sin = 1 at pi/2 + 2k pi, -1 at pi/2 + (2k+1) pi
    out_hi = np.where(top, 1.0, out_hi)
    out_lo = np.where(bottom, -1.0, out_lo)
    wide = (hi - lo) >= TWO_PI
    return np.where(wide, -1.0, np.maximum(out_lo, -1.0)), np.where(wide, 1.0, np.minimum(out_hi, 1.0))


# ----------------------------------------------------------------------
# the first-hit inclusion
@dataclass(frozen=True)
class EdgeConstants:
    """Per-edge intervals that do not depend on the box: w = b - a, cross(a, b), an upper bound of |w|."""

    ax: np.ndarray
    ay: np.ndarray
    bx: np.ndarray
    by: np.ndarray
    wx: tuple
    wy: tuple
    cab: tuple
    norm_hi: np.ndarray

    @classmethod
    def of(cls, a: np.ndarray, b: np.ndarray) -> "EdgeConstants":
        a = np.asarray(a, dtype=float)
        b = np.asarray(b, dtype=float)
        ax, ay, bx, by = a[:, 0], a[:, 1], b[:, 0], b[:, 1]
        wx = isub(point(bx), point(ax))
        wy = isub(point(by), point(ay))
        cab = isub(imul(point(ax), point(by)), imul(point(ay), point(bx)))
        mx = np.maximum(np.abs(wx[0]), np.abs(wx[1]))
        my = np.maximum(np.abs(wy[0]), np.abs(wy[1]))
        norm_hi = _up(np.sqrt(_up(_up(mx * mx) + _up(my * my))))
        return cls(ax, ay, bx, by, wx, wy, cab, norm_hi)


def first_hit_enclosure(edges: EdgeConstants, X, Y, T, pairs=None) -> tuple[np.ndarray, np.ndarray]:
    """Enclosure [lo, hi] of the first-hit distance (m) of every ray from (x, y) in X x Y along heading t in T.

    X, Y, T: (lo, hi) pairs of arrays (n,) -- metres, metres, radians.
    ``pairs``: optional (box index, edge index) arrays limiting the edges
    looked at per box (default: every edge for every box).  Returns (lo, hi),
    each (n,); ``inf`` where no edge can be hit (lo) or no edge is hit by
    every ray (hi).  See the module docstring for the argument.
    """
    n = len(X[0])
    if pairs is None:
        i, k = np.divmod(np.arange(n * len(edges.ax)), len(edges.ax))
    else:
        i, k = pairs
    e = edges
    c_box = icos(T)
    s_box = isin(T)
    # Stage 1, every pair: does the ray's line meet the segment for some ray of the box?
    Xi, Yi = (X[0][i], X[1][i]), (Y[0][i], Y[1][i])
    c, s = (c_box[0][i], c_box[1][i]), (s_box[0][i], s_box[1][i])
    Ax, Ay = isub(point(e.ax[k]), Xi), isub(point(e.ay[k]), Yi)
    Bx, By = isub(point(e.bx[k]), Xi), isub(point(e.by[k]), Yi)
    ca = isub(imul(c, Ay), imul(s, Ax))
    cb = isub(imul(c, By), imul(s, Bx))
    line = ~(((ca[0] > 0) & (cb[0] > 0)) | ((ca[1] < 0) & (cb[1] < 0)))
    # Stage 2, the pairs left.
    j = np.flatnonzero(line)
    i, k = i[j], k[j]
    Xi, Yi, c, s, Ax, Ay, Bx, By, ca, cb = ((v[0][j], v[1][j]) for v in (Xi, Yi, c, s, Ax, Ay, Bx, By, ca, cb))
    dA = iadd(imul(c, Ax), imul(s, Ay))
    dB = iadd(imul(c, Bx), imul(s, By))
    wx = (e.wx[0][k], e.wx[1][k])
    wy = (e.wy[0][k], e.wy[1][k])
    den = isub(imul(c, wy), imul(s, wx))
    cAB = iadd((e.cab[0][k], e.cab[1][k]), isub(imul(wx, Yi), imul(wy, Xi)))

    den_ok = (den[0] > 0) | (den[1] < 0)
    q = idiv(cAB, den)
    can = ~(((dA[1] < 0) & (dB[1] < 0)) | (den_ok & (q[1] < 0)))
    mig = np.where((cAB[0] <= 0) & (cAB[1] >= 0), 0.0, np.minimum(np.abs(cAB[0]), np.abs(cAB[1])))
    t_lo = np.maximum(np.maximum(0.0, np.minimum(dA[0], dB[0])), _dn(mig / e.norm_hi[k]))
    t_lo = np.where(den_ok, np.maximum(t_lo, q[0]), t_lo)
    t_hi = np.minimum(np.maximum(dA[1], dB[1]), np.where(den_ok, q[1], np.inf))
    every = (((ca[1] <= 0) & (cb[0] >= 0)) | ((ca[0] >= 0) & (cb[1] <= 0))) & den_ok & (q[0] >= 0)
    lo = np.full(n, np.inf)
    hi = np.full(n, np.inf)
    np.minimum.at(lo, i[can], t_lo[can])
    np.minimum.at(hi, i[every], t_hi[every])
    return lo, hi


def _check_rig(rig, noise) -> None:
    if np.any(np.asarray(rig.origins) != 0.0):
        raise ValueError("the SIVIA baseline handles rotating-sensor rigs (every beam origin at the position) only")
    if noise.angle != 0.0:
        raise ValueError("the SIVIA baseline handles distance noise only (no angle noise)")


# ----------------------------------------------------------------------
# SIVIA in numpy
@dataclass
class Paving:
    """Result of a SIVIA run: boxes (m, 3, 2) as [[x_lo, x_hi], [y_lo, y_hi], [theta_lo, theta_hi]]."""

    inside: np.ndarray
    undecided: np.ndarray
    evaluations: int
    seconds: float
    box: float
    box_theta: float
    notes: dict = field(default_factory=dict)

    @property
    def kept(self) -> np.ndarray:
        """Inside and undecided boxes: the possibly feasible poses."""
        return np.concatenate([self.inside, self.undecided])

    def xy_area(self) -> float:
        """xy-area of the union of the kept boxes' xy rectangles, m^2."""
        return union_area(self.kept[:, :2, :])

    def contains(self, poses: np.ndarray) -> np.ndarray:
        """Whether each pose (x, y, theta) lies in a kept box (closed; theta taken mod 2 pi into [0, 2 pi))."""
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        kept = self.kept
        out = np.zeros(len(poses), dtype=bool)
        if not len(kept) or not len(poses):
            return out
        tree = shapely.STRtree(shapely.box(kept[:, 0, 0], kept[:, 1, 0], kept[:, 0, 1], kept[:, 1, 1]))
        pi, bi = tree.query(shapely.points(poses[:, :2]), predicate="intersects")
        th = np.mod(poses[pi, 2], TWO_PI)
        hit = (kept[bi, 2, 0] <= th) & (th <= kept[bi, 2, 1])
        out[pi[hit]] = True
        return out

    def min_side(self) -> float:
        """The largest xy side of the undecided boxes (the resolution the paving stopped at), metres."""
        boxes = self.undecided if len(self.undecided) else self.kept
        if not len(boxes):
            return float("nan")
        return float(np.max(boxes[:, :2, 1] - boxes[:, :2, 0]))

    def xy_contains(self, pts: np.ndarray) -> np.ndarray:
        """Whether each position (x, y) lies in the xy footprint of a kept box (closed)."""
        pts = np.asarray(pts, dtype=float).reshape(-1, 2)
        kept = self.kept[:, :2, :]
        rects = np.unique(kept.reshape(len(kept), 4), axis=0)
        tree = shapely.STRtree(shapely.box(rects[:, 0], rects[:, 2], rects[:, 1], rects[:, 3]))
        hit = tree.query(shapely.points(pts), predicate="intersects")
        out = np.zeros(len(pts), dtype=bool)
        out[hit[0]] = True
        return out


def union_area(rects: np.ndarray) -> float:
    """Area of the union of axis-aligned rectangles (m, 2, 2) ([[x_lo, x_hi], [y_lo, y_hi]]), m^2.

    Exact by coordinate compression when the rectangles' sides take few
    distinct values (as the numpy paving's, on a dyadic grid); shapely's union
    otherwise.
    """
    if len(rects) == 0:
        return 0.0
    flat = np.unique(rects.reshape(len(rects), 4), axis=0)
    xs = np.unique(flat[:, :2])
    ys = np.unique(flat[:, 2:])
    if len(xs) * len(ys) > 4e7:
        return float(shapely.union_all(shapely.box(flat[:, 0], flat[:, 2], flat[:, 1], flat[:, 3])).area)
    i0, i1 = np.searchsorted(xs, flat[:, 0]), np.searchsorted(xs, flat[:, 1])
    j0, j1 = np.searchsorted(ys, flat[:, 2]), np.searchsorted(ys, flat[:, 3])
    diff = np.zeros((len(xs) + 1, len(ys) + 1), dtype=np.int32)
    np.add.at(diff, (i0, j0), 1)
    np.add.at(diff, (i1, j0), -1)
    np.add.at(diff, (i0, j1), -1)
    np.add.at(diff, (i1, j1), 1)
    cover = np.cumsum(np.cumsum(diff, axis=0), axis=1)[: len(xs) - 1, : len(ys) - 1] > 0
    cell = np.outer(np.diff(xs), np.diff(ys))
    return float(cell[cover].sum())


def _bisect(boxes: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """Halve each box along its side of largest width / scale."""
    widths = (boxes[:, :, 1] - boxes[:, :, 0]) / scale[None]
    dim = np.argmax(widths, axis=1)
    rows = np.arange(len(boxes))
    mid = 0.5 * (boxes[rows, dim, 0] + boxes[rows, dim, 1])
    left = boxes.copy()
    right = boxes.copy()
    left[rows, dim, 1] = mid
    right[rows, dim, 0] = mid
    return np.concatenate([left, right])


def sivia_numpy(ws, rig, readings, noise, box: float = 0.05, box_theta: float | None = None,
                chunk: int = 20000, max_boxes: int = 20_000_000) -> Paving:
    """SIVIA over (x, y, theta) with the outward-rounded numpy inclusion of the first-hit distance.

    Parameters
    ----------
    ws : rangeloc.Workspace
    rig : rangeloc.Rig
        A rotating-sensor rig (every beam origin at the position).
    readings : sequence of float
        One reading per beam, metres.
    noise : rangeloc.noise.Noise
        Distance bounds (no angle noise).
    box : float
        Minimum box size in x and y, metres: boxes are bisected while a side
        is wider than ``box`` (or, in theta, than ``box_theta``).
    box_theta : float, optional
        Minimum box size in theta, radians (default ``box`` divided by the
        longest reading: a heading error that moves the farthest hit by
        ``box`` metres).
    chunk : int
        Boxes evaluated per vectorised step.
    max_boxes : int
        Refuse to go on past this many box evaluations (a bounded run).

    Returns
    -------
    Paving
    """
    _check_rig(rig, noise)
    d = np.asarray(readings, dtype=float)
    if box_theta is None:
        box_theta = box / float(d.max())
    bounds = [noise.interval(v) for v in d]
    edges = EdgeConstants.of(ws.a, ws.b)
    geometry = ws.geometry
    shapely.prepare(geometry)
    edge_tree = shapely.STRtree(shapely.linestrings(np.stack([ws.a, ws.b], axis=1)))
    # GEOS distances are rounded: a relative and absolute margin keeps every edge within hi_k.
    reach = [hi_k * (1 + 1e-9) + 1e-9 for _, hi_k in bounds]
    x0, y0, x1, y1 = ws.bounds
    scale = np.array([box, box, box_theta])
    todo = np.array([[[x0, x1], [y0, y1], [0.0, TWO_PI]]])
    inside, undecided = [], []
    evaluations = 0
    t0 = time.perf_counter()
    while len(todo):
        nxt = []
        for s in range(0, len(todo), chunk):
            b = todo[s : s + chunk]
            evaluations += len(b)
            if evaluations > max_boxes:
                raise RuntimeError(f"SIVIA stopped after {max_boxes} box evaluations (raise max_boxes or the box size)")
            rects = shapely.box(b[:, 0, 0], b[:, 1, 0], b[:, 0, 1], b[:, 1, 1])
            disjoint, interior = ~shapely.intersects(geometry, rects), shapely.contains_properly(geometry, rects)
            out = disjoint.copy()
            inn = interior.copy()
            X, Y = (b[:, 0, 0], b[:, 0, 1]), (b[:, 1, 0], b[:, 1, 1])
            for k, (lo_k, hi_k) in enumerate(bounds):
                live = np.flatnonzero(~out)
                if not len(live):
                    break
                T = (b[live, 2, 0], b[live, 2, 1])
                if rig.angles[k]:
                    T = (_dn(T[0] + rig.angles[k]), _up(T[1] + rig.angles[k]))
                # Only edges within reach: an edge farther than hi_k from the box changes no decision.
                pairs = edge_tree.query(rects[live], predicate="dwithin", distance=reach[k])
                lo, hi = first_hit_enclosure(edges, (X[0][live], X[1][live]), (Y[0][live], Y[1][live]), T, pairs)
                out[live] |= (hi < lo_k) | (lo > hi_k)
                inn[live] &= (lo >= lo_k) & (hi <= hi_k)
            inn &= ~out
            inside.append(b[inn])
            rest = b[~out & ~inn]
            small = np.all((rest[:, :, 1] - rest[:, :, 0]) <= scale[None], axis=1)
            undecided.append(rest[small])
            if (~small).any():
                nxt.append(_bisect(rest[~small], scale))
        todo = np.concatenate(nxt) if nxt else np.zeros((0, 3, 2))
    return Paving(np.concatenate(inside), np.concatenate(undecided), evaluations, time.perf_counter() - t0, box, box_theta)


# ----------------------------------------------------------------------
# SIVIA on Codac
def codac_first_hit_function(ws, angle: float, theta_scale: float):
    """A Codac AnalyticFunction (x, y, s) -> first-hit distance along heading theta + angle, theta = s / theta_scale.

    Pointwise the value is the first-hit distance of the ray (``NO_HIT``
    where no edge is hit); see the module docstring for the expression.
    """
    codac = import_codac()
    v = codac.VectorVar(3)
    px, py = v[0], v[1]
    theta = v[2] / theta_scale + float(angle) if angle else v[2] / theta_scale
    c, s = codac.cos(theta), codac.sin(theta)
    edges = EdgeConstants.of(ws.a, ws.b)
    best = None
    for k in range(len(edges.ax)):
        ax, ay, bx, by = (float(edges.ax[k]), float(edges.ay[k]), float(edges.bx[k]), float(edges.by[k]))
        # The edge constants enter as the numpy intervals (b - a and cross(a, b) rounded outward).
        wx = codac.Interval(float(edges.wx[0][k]), float(edges.wx[1][k]))
        wy = codac.Interval(float(edges.wy[0][k]), float(edges.wy[1][k]))
        cab = codac.Interval(float(edges.cab[0][k]), float(edges.cab[1][k]))
        Ax, Ay, Bx, By = ax - px, ay - py, bx - px, by - py
        ca = c * Ay - s * Ax
        cb = c * By - s * Bx
        dA = c * Ax + s * Ay
        dB = c * Bx + s * By
        den = c * wy - s * wx
        cAB = cab + wx * py - wy * px
        t = cAB / den
        ahead = codac.max(dA, dB)
        hit = codac.max(codac.max(ca * cb, -t), -ahead)
        dist = codac.min(codac.max(codac.max(t, 0.0), codac.abs(cAB) / float(edges.norm_hi[k])), ahead)
        term = codac.chi(hit, dist, NO_HIT)
        best = term if best is None else codac.min(best, term)
    return codac.AnalyticFunction([v], best)


def sivia_codac(ws, rig, readings, noise, box: float = 0.05, box_theta: float | None = None,
                mode: str = "NATURAL") -> Paving:
    """SIVIA by Codac's ``regular_pave`` with the first-hit function evaluated in ``mode`` (NATURAL: sound).

    The same boxes, tests and minimum sizes as :func:`sivia_numpy` (theta
    scaled so that one ``eps`` bounds every side); only the inclusion's
    evaluation differs (Codac's natural interval evaluation of the pointwise
    expression).  ``mode="DEFAULT"`` is Codac's default (natural intersected
    with the centred form) and is *unsound* here (see the module docstring).
    Returns with the rounding mode it was called with (Codac's evaluations
    switch the process to upward rounding).
    """
    codac = import_codac()
    _check_rig(rig, noise)
    d = np.asarray(readings, dtype=float)
    if box_theta is None:
        box_theta = box / float(d.max())
    L = box / box_theta  # metres per radian of the scaled heading
    beams = [codac_first_hit_function(ws, phi, L) for phi in rig.angles]
    eval_mode = getattr(codac.EvalMode, mode)
    bounds = [noise.interval(v) for v in d]
    geometry = ws.geometry
    shapely.prepare(geometry)
    counter = [0]

    def test(x):
        counter[0] += 1
        xl, xh, yl, yh = x[0].lb(), x[0].ub(), x[1].lb(), x[1].ub()
        with round_to_nearest():  # GEOS under Codac's upward rounding is not robust
            rect = shapely.box(xl, yl, xh, yh)
            disjoint = not geometry.intersects(rect)
        if disjoint:
            return codac.BoolInterval.FALSE
        ok = True
        for f, (lo_k, hi_k) in zip(beams, bounds):  # beam by beam: most boxes fail at the first
            y = f.eval(eval_mode, x)
            lo, hi = y.lb(), y.ub()
            if hi < lo_k or lo > hi_k:
                return codac.BoolInterval.FALSE
            ok &= lo >= lo_k and hi <= hi_k
        if ok:
            with round_to_nearest():
                interior = geometry.contains_properly(rect)
            if interior:
                return codac.BoolInterval.TRUE
        return codac.BoolInterval.UNKNOWN

    x0, y0, x1, y1 = ws.bounds
    start = codac.IntervalVector([[x0, x1], [y0, y1], [0.0, TWO_PI * L]])
    saved = rounding_mode()
    t0 = time.perf_counter()
    try:
        paving = codac.regular_pave(start, test, box)
    finally:
        seconds = time.perf_counter() - t0
        _libm.fesetround(saved)

    def as_array(boxes):
        arr = np.array([[[b[i].lb(), b[i].ub()] for i in range(3)] for b in boxes]).reshape(-1, 3, 2)
        arr[:, 2, :] /= L
        return arr

    inside = as_array(paving.boxes(codac.PavingInOut.inner))
    undecided = as_array(paving.boxes(codac.PavingInOut.bound))
    return Paving(inside, undecided, counter[0], seconds, box, box_theta, {"mode": mode})


def codac_enclosure_misses(ws, angles, boxes: np.ndarray, per_box: int, rng, mode: str = "NATURAL") -> tuple[int, int]:
    """Soundness check of Codac's evaluation: (misses, checks) of random points of the boxes.

    For each box (m, 3, 2) ([x, y, theta] bounds), Codac's enclosure of each
    beam's first-hit distance in ``mode`` is compared with the plain
    ray-cast distance (rangeloc's ``first_hits``) at ``per_box`` uniform
    points of the box; a miss is a point whose distance lies outside its
    box's enclosure.
    """
    from rangeloc.hazmat.raycast import first_hits

    codac = import_codac()
    beams = [codac_first_hit_function(ws, phi, 1.0) for phi in angles]
    eval_mode = getattr(codac.EvalMode, mode)
    misses = checks = 0
    for b in boxes:
        x = codac.IntervalVector([[float(b[i, 0]), float(b[i, 1])] for i in range(3)])
        pts = rng.uniform(b[:, 0], b[:, 1], size=(per_box, 3))
        for f, phi in zip(beams, angles):
            y = f.eval(eval_mode, x)
            _libm.fesetround(FE_TONEAREST)  # the evaluation leaves the process rounding upward
            t = pts[:, 2] + phi
            dist, _ = first_hits(pts[:, :2], np.column_stack([np.cos(t), np.sin(t)]), ws.a, ws.b)
            dist = np.where(np.isfinite(dist), dist, NO_HIT)
            misses += int(np.sum((dist < y.lb()) | (dist > y.ub())))
            checks += len(dist)
    return misses, checks
