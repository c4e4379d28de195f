"""Compiled kernels (numba) for the solver's row-by-row stages.

The solver's hot stages work on many small independent rows (an edge pair, a
candidate piece and a possible blocker): a handful of roots, at most a dozen
break points, one predicate per piece.  Vectorised numpy pays a full pass over
all rows for every one of those little steps; the kernels below do each row
start to finish in compiled code instead:

* :func:`build_grid` / the grid queries -- a uniform grid over the edges'
  bounding boxes, replacing STR-tree queries (candidate sets are the same:
  every edge whose bounding box meets a query box, or every edge that passes
  the exact oriented-box test).
* :func:`candidate_pairs` -- ordered edge pairs whose distance range contains
  D (step 1 of the algorithm in :mod:`rangeloc.solver`).
* :func:`arc_stage1` -- the six degree-1 on-edge and facing conditions of
  every non-parallel pair: each holds on one arc of the circle of headings,
  and :func:`circle_runs` intersects the arcs without trigonometric functions
  until the run ends (step 3).
* :func:`trim_blocked` -- the blocking stage (step 4) for one candidate piece
  at a time: oriented-box candidates, the mid-piece test, the constant-status
  and covering shortcuts, the exact blocked intervals of every
  status-changing edge and their union subtracted from the piece.

Numerical contract (the same as the numpy code these kernels replaced, which
lives on in ``tests/kernel_reference.py`` as an independent cross-check):
interval end points are roots -- degree-1 roots in closed form (the
intersections of a line with the unit circle), degree-2 roots by the proven
isolation of :func:`isolate_quadratic` (exclusion and monotonicity by exact
Taylor bounds on the half-angle quartic, safeguarded Newton) -- and the status
of every piece between consecutive break points is decided by the exact
predicate at its midpoint (in stage 1, by which arcs contain it).  All tolerances come from :mod:`rangeloc.tolerance`; they reach the
kernels as an argument (:data:`TOL`), because numba freezes module globals
into its on-disk cache.

Kernels release the GIL (``nogil``), so the solver runs chunks of rows on
several threads.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .. import tolerance as tol

TWO_PI = 2.0 * math.pi
PI = math.pi

_JIT = dict(cache=True, nogil=True, error_model="numpy")
#: Helpers called once per item of a hot loop are inlined by numba itself:
#: then it does not reference-count their array arguments (atomic operations)
#: on every call, and LLVM does not leave big scalar helpers as calls that
#: spill a dozen arguments to the stack.
_JIT_INLINE = dict(_JIT, inline="always")

# Positions in the tolerance vector.
_MIN_PIECE, _RAY_PARAM, _TANGENT, _COLLINEAR, _ROUNDING, _COVER, _PARALLEL = 0, 1, 2, 3, 4, 5, 6

#: The tolerances the kernels use, in the order of the ``_*`` positions above.
TOL = np.array(
    [tol.MIN_PIECE, tol.RAY_PARAM, tol.TANGENT_RATIO, tol.COLLINEAR, tol.ROUNDING, tol.COVER_REL, tol.PARALLEL_SIN],
    dtype=np.float64,
)

#: Depth limit of the root isolation's interval halving.
MAX_DEPTH = 60
#: Roots and candidates returned per degree-2 polynomial, at most (a degree-2
#: trigonometric polynomial has at most four roots).
QUAD_WIDTH = 4
#: Capacity of the per-row event buffer (degree-2 roots: at most 4 sign
#: changes each, plus candidates near tangencies; degree-1: 2 each).
EVENT_CAP = 64
#: Scratch of the root searches, one (SCRATCH_ROWS, SCRATCH_WIDTH) float
#: array: break points / roots, root candidates, the halving stack's interval
#: ends and depths.  One array instead of five: numba reference-counts every
#: array argument of a call it does not inline, with atomic operations.
SCR_OUT, SCR_CAND, SCR_A, SCR_B, SCR_DEPTH = 0, 1, 2, 3, 4
SCRATCH_ROWS = 5
SCRATCH_WIDTH = max(EVENT_CAP + 2, 2 * MAX_DEPTH + 4)
#: Blocked runs one call of :func:`_blocked_runs` adds, at most (runs
#: alternate with free stretches between at most EVENT_CAP + 2 break points).
RUNS_PER_CALL = EVENT_CAP // 2 + 2
#: Rounding of a ray's end points in :func:`segment_blocks`, relative to their
#: coordinates: ``DIRECTION_ULPS`` ulps.
END_ULPS = tol.DIRECTION_ULPS * float(np.finfo(np.float64).eps)


# ----------------------------------------------------------------------
# scalar helpers
@njit(**_JIT)
def _pmod(x, p):
    """numpy's ``np.mod`` for floats (result in [0, p) for p > 0, may round to p)."""
    m = np.fmod(x, p)
    if m != 0.0:
        if (m < 0.0) != (p < 0.0):
            m += p
    else:
        m = 0.0
    return m


@njit(**_JIT)
def linear_roots(a, b, c, tangent):
    """Roots of ``a cos t + b sin t + c = 0`` in [0, 2 pi] (NaN where absent).

    A ratio |c| / hypot(a, b) up to ``1 + tangent`` is a rounding-level
    tangency: a double root.
    """
    r = math.sqrt(a * a + b * b)
    if not (r > 0.0):
        return np.nan, np.nan
    ratio = -c / r
    if not (abs(ratio) <= 1.0 + tangent):
        return np.nan, np.nan
    phi = math.atan2(b, a)
    delta = math.acos(min(max(ratio, -1.0), 1.0))
    return _pmod(phi + delta, TWO_PI), _pmod(phi - delta, TWO_PI)


@njit(**_JIT)
def _q(k0, k1, k2, k3, k4, c, s):
    """Degree-2 polynomial at the angle whose cosine and sine are c and s."""
    return k0 + k1 * c + k2 * s + k3 * (c * c - s * s) + k4 * (2.0 * s * c)


@njit(**_JIT)
def _dq(k0, k1, k2, k3, k4, c, s):
    """Its derivative there."""
    return -k1 * s + k2 * c - 2 * k3 * (2.0 * s * c) + 2 * k4 * (c * c - s * s)


@njit(**_JIT)
def _quartic_newton(p0, p1, p2, p3, p4, a, b, fa, noise, eps):
    """The root of the monotone quartic P in [a, b], P(a) and P(b) of opposite signs.

    Newton steps, replaced by bisection whenever a step leaves the bracket;
    stops at steps below ``eps`` or where |P| is within ``noise`` of zero.
    """
    x = 0.5 * (a + b)
    out = x
    for _ in range(60):
        fx = (((p4 * x + p3) * x + p2) * x + p1) * x + p0
        if (fx <= 0) == (fa <= 0):  # the root lies right of x
            a = x
            fa = fx
        else:
            b = x
        dfx = ((4.0 * p4 * x + 3.0 * p3) * x + 2.0 * p2) * x + p1
        nx = x - fx / dfx
        if not math.isfinite(nx) or nx < a or nx > b:
            nx = 0.5 * (a + b)
        at_root = abs(fx) <= noise
        done = (abs(nx - x) <= eps) or at_root or (b - a <= eps)
        if at_root:
            nx = x
        x = nx
        out = nx
        if done:
            break
    return out


@njit(**_JIT)
def quadratic_free(k0, k1, k2, k3, k4, h, cm, sm, min_piece, rounding):
    """Whether :func:`isolate_quadratic` provably finds nothing on [m - h, m + h].

    By Taylor, |f| >= |f(m)| - |f'(m)| h - L2 h^2 / 2 there (cm, sm: cos and
    sin of m).  Where that stays above what could leave an interval undecided
    at min_piece (L1 min_piece) or put an end point within rounding of a root,
    the halving would find neither roots nor candidates.
    """
    a1 = abs(k1) + abs(k2)
    a2 = abs(k3) + abs(k4)
    noise = 2.0 * rounding * (abs(k0) + a1 + a2)
    f0 = _q(k0, k1, k2, k3, k4, cm, sm)
    d0 = _dq(k0, k1, k2, k3, k4, cm, sm)
    return abs(f0) - abs(d0) * h - 0.5 * (a1 + 4 * a2) * h * h > (a1 + 2 * a2) * min_piece + 4.0 * noise


#: Longest stretch (radians) that :func:`isolate_quadratic` maps to one
#: half-angle polynomial; longer ranges are cut into equal stretches.
QUARTIC_SPAN = 0.5


@njit(**_JIT)
def isolate_quadratic(k0, k1, k2, k3, k4, lo, hi, trig_mid, min_piece, rounding, scr, n, cap):
    """Sign-changing roots of ``f = k0 + k1 cos + k2 sin + k3 cos 2t + k4 sin 2t`` in [lo, hi].

    ``trig_mid``: (cos, sin) of the midpoint ``0.5 * (lo + hi)``.  Appends them to row ``SCR_OUT`` of the
    scratch array ``scr`` from position ``n`` (up to ``cap``) and returns the new count.

    Trig-free root isolation with proofs instead of samples.  About the
    midpoint m of a stretch of half-width h <= ``QUARTIC_SPAN`` / 2, the
    half-angle substitution t = m + 2 atan(u) turns f into
    P(u) / (1 + u^2)^2 with P a quartic, |u| <= tan(h / 2): same roots, same
    signs, no trigonometric function inside the search.  A u-interval
    [c - r, c + r] is root-free when |P(c)| exceeds its exact Taylor bound
    |P1(c)| r + |P2(c)| r^2 / 2 + |P3(c)| r^3 / 6 + |p4| r^4 (Pk: the k-th
    derivative; plus rounding noise), and P is monotone on it when |P1(c)|
    exceeds the like bound of P1; a monotone interval holds one root exactly
    when P changes sign across it, which safeguarded Newton steps then find to
    rounding accuracy.  Undecided intervals are halved.  Roots of even
    multiplicity (tangencies) change no sign; they are returned only when an
    interval stays undecided down to ``min_piece`` (in t), as a candidate
    break point (harmless, see :mod:`rangeloc.tolerance`).  A root within
    rounding of an end point of a monotone interval is that end point.  An
    identically zero (or non-finite) polynomial has no sign change and returns
    nothing.

    Every sign-changing root is returned; candidates (which cluster around a
    tangency) fill the remaining places up to ``QUAD_WIDTH`` in all, smallest
    first.
    """
    cand_cap = scr.shape[1]
    n_cand = n - n  # (a run-time zero: numba would specialise callees on a literal 0)
    n_first = n
    if not (math.isfinite(k0) and math.isfinite(k1) and math.isfinite(k2) and math.isfinite(k3) and math.isfinite(k4)):
        return n
    if k0 == 0.0 and k1 == 0.0 and k2 == 0.0 and k3 == 0.0 and k4 == 0.0:
        return n
    if quadratic_free(k0, k1, k2, k3, k4, 0.5 * (hi - lo), trig_mid[0], trig_mid[1], min_piece, rounding):
        return n
    scale = abs(k0) + abs(k1) + abs(k2) + abs(k3) + abs(k4)
    n_stretch = max(1, int(math.ceil((hi - lo) / QUARTIC_SPAN)))
    width = (hi - lo) / n_stretch
    for q in range(n_stretch):
        a0 = lo + q * width
        b0 = hi if q == n_stretch - 1 else lo + (q + 1) * width
        mc = 0.5 * (a0 + b0)
        if n_stretch == 1:
            cm, sm = trig_mid
        else:
            cm, sm = math.cos(mc), math.sin(mc)
        # f about mc: k1 cos + k2 sin = K1 cos(t - mc) + K2 sin(t - mc), likewise for 2t.
        c2, s2 = cm * cm - sm * sm, 2.0 * sm * cm
        K1, K2 = k1 * cm + k2 * sm, k2 * cm - k1 * sm
        K3, K4 = k3 * c2 + k4 * s2, k4 * c2 - k3 * s2
        # (1 + u^2)^2 f with cos(t - mc) = (1 - u^2) / (1 + u^2), sin(t - mc) = 2u / (1 + u^2).
        p0 = k0 + K1 + K3
        p1 = 2.0 * K2 + 4.0 * K4
        p2 = 2.0 * k0 - 6.0 * K3
        p3 = 2.0 * K2 - 4.0 * K4
        p4 = k0 - K1 + K3
        T = math.tan(0.25 * (b0 - a0))
        w2 = (1.0 + T * T) ** 2
        # Rounding of f (and of the rotation above) carried through the factor (1 + u^2)^2.
        noise = 4.0 * rounding * scale * w2
        dnoise = 4.0 * rounding * (abs(p1) + 2.0 * abs(p2) * T + 3.0 * abs(p3) * T * T + 4.0 * abs(p4) * T * T * T)
        # Newton's step tolerance in u: t = mc + 2 atan(u) moves at most twice as far.
        eps = 0.5 * rounding * (1.0 + abs(mc))
        scr[SCR_A, 0] = -T
        scr[SCR_B, 0] = T
        scr[SCR_DEPTH, 0] = 0.0
        top = 1
        while top > 0:
            top -= 1
            a = scr[SCR_A, top]
            b = scr[SCR_B, top]
            d = int(scr[SCR_DEPTH, top])
            m = 0.5 * (a + b)
            if d >= MAX_DEPTH:  # depth exhausted: the midpoint is a candidate
                if n_cand < cand_cap:
                    scr[SCR_CAND, n_cand] = mc + 2.0 * math.atan(m)
                    n_cand += 1
                continue
            h = 0.5 * (b - a)
            f0 = (((p4 * m + p3) * m + p2) * m + p1) * m + p0
            f1 = ((4.0 * p4 * m + 3.0 * p3) * m + 2.0 * p2) * m + p1
            f2 = (12.0 * p4 * m + 6.0 * p3) * m + 2.0 * p2
            f3 = 24.0 * p4 * m + 6.0 * p3
            h2 = h * h
            if abs(f0) - noise > abs(f1) * h + abs(f2) * h2 * 0.5 + abs(f3) * h2 * h / 6.0 + abs(p4) * h2 * h2:
                continue
            if abs(f1) - dnoise > abs(f2) * h + abs(f3) * h2 * 0.5 + 4.0 * abs(p4) * h2 * h:
                fa = (((p4 * a + p3) * a + p2) * a + p1) * a + p0
                fb = (((p4 * b + p3) * b + p2) * b + p1) * b + p0
                if abs(fa) <= noise or abs(fb) <= noise:
                    # A root within rounding of an end point is that end point: a candidate.
                    if n_cand < cand_cap:
                        if abs(fa) <= noise:
                            scr[SCR_CAND, n_cand] = a0 if a == -T else mc + 2.0 * math.atan(a)
                        else:
                            scr[SCR_CAND, n_cand] = b0 if b == T else mc + 2.0 * math.atan(b)
                        n_cand += 1
                elif (fa < 0) != (fb < 0):
                    if n < cap:
                        u = _quartic_newton(p0, p1, p2, p3, p4, a, b, fa, noise, eps)
                        scr[SCR_OUT, n] = min(max(mc + 2.0 * math.atan(u), a0), b0)
                        n += 1
                continue
            if 2.0 * h < min_piece:
                if n_cand < cand_cap:
                    scr[SCR_CAND, n_cand] = mc + 2.0 * math.atan(m)
                    n_cand += 1
                continue
            scr[SCR_A, top] = a
            scr[SCR_B, top] = m
            scr[SCR_DEPTH, top] = d + 1
            scr[SCR_A, top + 1] = m
            scr[SCR_B, top + 1] = b
            scr[SCR_DEPTH, top + 1] = d + 1
            top += 2
    if n_cand:
        _sort_row(scr, SCR_CAND, n_cand)
        for s in range(n_cand):
            if n - n_first >= QUAD_WIDTH or n >= cap:
                break
            scr[SCR_OUT, n] = scr[SCR_CAND, s]
            n += 1
    return n


@njit(**_JIT)
def isolate_quadratic_rows(coef, lo, hi, tl):
    """:func:`isolate_quadratic` over rows of coefficients (n, 5): roots (n, EVENT_CAP) NaN-padded, sorted."""
    n_rows = len(coef)
    out = np.full((n_rows, EVENT_CAP), np.nan)
    scr = np.empty((SCRATCH_ROWS, SCRATCH_WIDTH))
    for r in range(n_rows):
        k = coef[r]
        m = 0.5 * (lo[r] + hi[r])
        cnt = isolate_quadratic(
            k[0], k[1], k[2], k[3], k[4], lo[r], hi[r], (math.cos(m), math.sin(m)), tl[_MIN_PIECE], tl[_ROUNDING], scr, np.int64(0), EVENT_CAP,
        )
        _sort_row(scr, SCR_OUT, cnt)
        for s in range(cnt):
            out[r, s] = scr[SCR_OUT, s]
    return out


@njit(**_JIT)
def _sort_row(x, row, n):
    """Insertion sort of x[row, :n] in place."""
    for s in range(1, n):
        v = x[row, s]
        t = s - 1
        while t >= 0 and x[row, t] > v:
            x[row, t + 1] = x[row, t]
            t -= 1
        x[row, t + 1] = v


@njit(**_JIT)
def segment_blocks(ox, oy, hx, hy, q1x, q1y, q2x, q2y, ray_param, collinear):
    """Whether the open segment (o, h) meets the closed segment [q1, q2].

    The hit end absorbs rounding: an intersection within ``ray_param``
    (relative) of h, or a blocker passing within rounding of h, does not count,
    so a ray's own wall, and walls meeting it at the hit point, never block it.
    The origin end does not: a blocker within the same distance of o means o is
    on a wall, not in free space, and blocks.  "Rounding" is ``ray_param`` of
    the ray's length or ``END_ULPS`` ulps of the end points' coordinates,
    whichever is larger (short rays far from the origin, grazing incidence).
    A blocker collinear with the ray (within ``collinear``, relative) blocks
    when it overlaps the ray's interior.
    """
    dx = hx - ox
    dy = hy - oy
    ex = q2x - q1x
    ey = q2y - q1y
    denom = dx * ey - dy * ex
    wx = q1x - ox
    wy = q1y - oy
    dd = max(dx * dx + dy * dy, 1e-300)
    sd = math.sqrt(dd)
    near = max(ray_param * sd, END_ULPS * max(abs(ox), abs(oy), abs(hx), abs(hy)))
    # Most edges tested lie wholly on one side of the ray's line, far from it:
    # none of the three tests below can then pass (each needs an end point, or
    # the lines' crossing within ray_param of the edge's ends, within about
    # ``reach`` of the line).  Twice the reach absorbs the rounding of both
    # computations.
    c1 = wx * dy - wy * dx
    c2 = (q2x - ox) * dy - (q2y - oy) * dx
    reach = max(near, ray_param * (abs(ex) + abs(ey)), collinear * (abs(wx) + abs(wy) + abs(ex) + abs(ey) + sd))
    if c1 * c2 > 0.0 and min(abs(c1), abs(c2)) > 2.0 * reach * sd:
        return False
    near2 = near * near
    if _point_segment_dist2(ox, oy, q1x, q1y, q2x, q2y) <= near2:
        return True
    if denom != 0:
        u = (wx * ey - wy * ex) / denom  # along (o, h)
        s = (wx * dy - wy * dx) / denom  # along [q1, q2]
        if u > ray_param and u < 1 - ray_param and s >= -ray_param and s <= 1 + ray_param:
            if _point_segment_dist2(hx, hy, q1x, q1y, q2x, q2y) > near2:
                return True
    if abs(c1) <= collinear * sd * (math.sqrt(wx * wx + wy * wy) + sd) and abs(denom) <= collinear * sd * math.sqrt(ex * ex + ey * ey):
        t1 = (wx * dx + wy * dy) / dd
        t2 = ((q2x - ox) * dx + (q2y - oy) * dy) / dd
        if max(t1, t2) > ray_param and min(t1, t2) < 1 - ray_param:
            return True
    return False


@njit(**_JIT)
def segments_block_rows(o, h, q1, q2, tl):
    """:func:`segment_blocks` row by row over (n, 2) arrays."""
    n = len(o)
    out = np.zeros(n, dtype=np.bool_)
    for r in range(n):
        out[r] = segment_blocks(o[r, 0], o[r, 1], h[r, 0], h[r, 1], q1[r, 0], q1[r, 1], q2[r, 0], q2[r, 1], tl[_RAY_PARAM], tl[_COLLINEAR])
    return out


@njit(**_JIT)
def _grow(x, n):
    """A larger copy of x (room for more than n entries).  Explicit loops: numba
    compiles slice assignment slowly."""
    y = np.empty(max(2 * len(x), n + 16), dtype=x.dtype)
    for s in range(len(x)):
        y[s] = x[s]
    return y


@njit(**_JIT)
def _cell(x, x0, inv, n):
    f = (x - x0) * inv
    if not (f > 0.0):  # also NaN
        return 0
    if f >= n:
        return n - 1
    return int(f)


@njit(**_JIT)
def build_grid(a, b, x0, y0, inv, nx, ny):
    """Cells of a uniform grid listing every edge whose bounding box meets them.

    Returns (start (nx * ny + 1,), items): cell c = iy * nx + ix holds
    ``items[start[c]:start[c + 1]]``.
    """
    m = len(a)
    count = np.zeros(nx * ny + 1, dtype=np.int64)
    for e in range(m):
        ix0 = _cell(min(a[e, 0], b[e, 0]), x0, inv, nx)
        ix1 = _cell(max(a[e, 0], b[e, 0]), x0, inv, nx)
        iy0 = _cell(min(a[e, 1], b[e, 1]), y0, inv, ny)
        iy1 = _cell(max(a[e, 1], b[e, 1]), y0, inv, ny)
        for iy in range(iy0, iy1 + 1):
            for ix in range(ix0, ix1 + 1):
                count[iy * nx + ix + 1] += 1
    start = np.empty(nx * ny + 1, dtype=np.int64)
    acc = 0
    for c in range(nx * ny + 1):
        acc += count[c]
        start[c] = acc
    fill = np.empty(nx * ny, dtype=np.int64)
    for c in range(nx * ny):
        fill[c] = start[c]
    items = np.empty(start[-1], dtype=np.int64)
    # Per cell, the bounding box of all its edges (they may reach out of the cell).
    cbox = np.empty((nx * ny, 4))
    for c in range(nx * ny):
        cbox[c, 0] = np.inf
        cbox[c, 1] = -np.inf
        cbox[c, 2] = np.inf
        cbox[c, 3] = -np.inf
    for e in range(m):
        ex0, ex1 = min(a[e, 0], b[e, 0]), max(a[e, 0], b[e, 0])
        ey0, ey1 = min(a[e, 1], b[e, 1]), max(a[e, 1], b[e, 1])
        ix0 = _cell(ex0, x0, inv, nx)
        ix1 = _cell(ex1, x0, inv, nx)
        iy0 = _cell(ey0, y0, inv, ny)
        iy1 = _cell(ey1, y0, inv, ny)
        for iy in range(iy0, iy1 + 1):
            for ix in range(ix0, ix1 + 1):
                c = iy * nx + ix
                items[fill[c]] = e
                fill[c] += 1
                cbox[c, 0] = min(cbox[c, 0], ex0)
                cbox[c, 1] = max(cbox[c, 1], ex1)
                cbox[c, 2] = min(cbox[c, 2], ey0)
                cbox[c, 3] = max(cbox[c, 3], ey1)
    return start, items, cbox


@njit(**_JIT_INLINE)
def _query_polygon(px, py, gx0, gy0, inv, nx, ny, start, items, seen, stamp, out):
    """Edges listed in the grid cells that the convex quadrilateral (px, py) meets (each once).

    Row by row of cells, the quadrilateral's x extent within the row's band
    (the bands overlap a little, so that rounding loses nothing) gives the
    cells to visit.  ``seen`` (one slot per edge) and ``stamp`` (unique per
    query) deduplicate.  Writes the edges to ``out`` (capacity: one slot per
    edge, which the deduplication never exceeds) and returns their count.
    Arrays are never reallocated in the hot kernels: numba reference-counts a
    loop-carried array that may be replaced on every iteration.
    """
    cell = 1.0 / inv
    ymin = min(py[0], py[1], py[2], py[3])
    ymax = max(py[0], py[1], py[2], py[3])
    iy0 = _cell(ymin, gy0, inv, ny)
    iy1 = _cell(ymax, gy0, inv, ny)
    tiny = 1e-9 * cell
    cnt = 0
    for iy in range(iy0, iy1 + 1):
        yb0 = -np.inf if iy == 0 else gy0 + iy * cell - tiny
        yb1 = np.inf if iy == ny - 1 else gy0 + (iy + 1) * cell + tiny
        xmin = np.inf
        xmax = -np.inf
        for s in range(4):
            x1, y1 = px[s], py[s]
            x2, y2 = px[(s + 1) % 4], py[(s + 1) % 4]
            ylo, yhi = min(y1, y2), max(y1, y2)
            if yhi < yb0 or ylo > yb1:
                continue
            if ylo == yhi:
                xa, xb = x1, x2
            else:
                slope = (x2 - x1) / (y2 - y1)
                xa = x1 + (max(ylo, yb0) - y1) * slope
                xb = x1 + (min(yhi, yb1) - y1) * slope
            xmin = min(xmin, xa, xb)
            xmax = max(xmax, xa, xb)
        if xmin > xmax:
            continue
        ix0 = _cell(xmin - tiny, gx0, inv, nx)
        ix1 = _cell(xmax + tiny, gx0, inv, nx)
        for ix in range(ix0, ix1 + 1):
            c = iy * nx + ix
            for s in range(start[c], start[c + 1]):
                e = items[s]
                if seen[e] != stamp:
                    seen[e] = stamp
                    out[cnt] = e
                    cnt += 1
    return cnt


# ----------------------------------------------------------------------
# step 1: candidate pairs
@njit(**_JIT)
def _point_segment_dist2(px, py, ax, ay, bx, by):
    """Squared distance from p to the segment [a, b] (squares: no libm ``hypot`` in hot loops)."""
    ex = bx - ax
    ey = by - ay
    ee = max(ex * ex + ey * ey, 1e-300)
    t = min(max(((px - ax) * ex + (py - ay) * ey) / ee, 0.0), 1.0)
    qx = px - (ax + t * ex)
    qy = py - (ay + t * ey)
    return qx * qx + qy * qy


@njit(**_JIT)
def _cross(px, py, qx, qy):
    return px * qy - py * qx


@njit(**_JIT)
def segment_dist2(a1x, a1y, b1x, b1y, a2x, a2y, b2x, b2y):
    """Smallest squared distance between segments [a1, b1] and [a2, b2] (0 when they meet)."""
    d1 = _cross(b2x - a2x, b2y - a2y, a1x - a2x, a1y - a2y)
    d2 = _cross(b2x - a2x, b2y - a2y, b1x - a2x, b1y - a2y)
    d3 = _cross(b1x - a1x, b1y - a1y, a2x - a1x, a2y - a1y)
    d4 = _cross(b1x - a1x, b1y - a1y, b2x - a1x, b2y - a1y)
    if d1 * d2 <= 0 and d3 * d4 <= 0 and not (d1 == 0 and d2 == 0):
        return 0.0
    return min(
        _point_segment_dist2(a1x, a1y, a2x, a2y, b2x, b2y),
        _point_segment_dist2(b1x, b1y, a2x, a2y, b2x, b2y),
        _point_segment_dist2(a2x, a2y, a1x, a1y, b1x, b1y),
        _point_segment_dist2(b2x, b2y, a1x, a1y, b1x, b1y),
    )


@njit(**_JIT)
def _box_max_dot(x0, x1, y0, y1, mx, my):
    """Largest value of (x, y) . (mx, my) over a box."""
    return max(x0 * mx, x1 * mx) + max(y0 * my, y1 * my)


@njit(**_JIT_INLINE)
def _box_culled(x0, x1, y0, y1, f1x, f1y, pmin1, a1x, a1y, b1x, b1y, thr2, near):
    """Whether no edge inside the box [x0, x1] x [y0, y1] can pair with edge i = [a1, b1].

    All on the wrong side for beam 1's facing condition, all closer than the
    distance threshold (thr2: its square, <= 0 for none; the box corner
    farthest from a point is farthest along each axis), or all farther than
    ``near`` (from the box centre, less its half diagonal).  Empty boxes (inf
    bounds) are culled.
    """
    if not (x0 <= x1):
        return True
    if _box_max_dot(x0, x1, y0, y1, f1x, f1y) < pmin1:
        return True
    if thr2 > 0:
        fa = max(abs(x0 - a1x), abs(x1 - a1x)) ** 2 + max(abs(y0 - a1y), abs(y1 - a1y)) ** 2
        fb = max(abs(x0 - b1x), abs(x1 - b1x)) ** 2 + max(abs(y0 - b1y), abs(y1 - b1y)) ** 2
        if max(fa, fb) < thr2:
            return True
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    reach = near + 0.5 * math.sqrt((x1 - x0) ** 2 + (y1 - y0) ** 2)
    return reach * reach < _point_segment_dist2(cx, cy, a1x, a1y, b1x, b1y)


@njit(**_JIT)
def candidate_pairs(a, b, D, slack, m1, m2, face_slack, gx0, gy0, inv, nx, ny, start, items, cbox, bbox, nbx, blk, lo_row, hi_row, cap):
    """Ordered edge pairs (i, j), i in [lo_row, hi_row), that can carry a locus.

    Hit 1 is a point p of edge i, hit 2 a point q of edge j, with |q - p| = D
    (min distance <= D <= max distance, within ``slack``) and both rays
    reaching their walls from the free side.  With d = q - p = R(theta) w the
    facing conditions read d . m1[i] >= 0 and d . m2[j] >= 0 (m1, m2: the
    free-side normals turned into the frame of w, see the solver), so a pair
    needs max over p, q of (q - p) . m1[i] >= 0, and the same with m2[j]
    (within ``face_slack``).

    j runs over the edges whose bounding box meets edge i's box grown by D
    (inclusive); blocks of ``blk`` x ``blk`` grid cells (``bbox``: the
    bounding box of each block's edges, ``nbx`` blocks per row), then cells,
    whose edges all fail the distance or the first facing condition are
    skipped whole.  Pairs come sorted by (i, j).  Returns (i, j, next row):
    the rows done end before ``hi_row`` when more than ``cap`` pairs would be
    needed (the caller goes on from there; nothing is reallocated in the loop).
    """
    m = len(a)
    seen = np.full(m, -1, dtype=np.int64)
    oi = np.empty(cap, dtype=np.int64)
    oj = np.empty(cap, dtype=np.int64)
    cnt = 0
    thr = D - slack
    thr2 = thr * thr if thr > 0 else -1.0
    for i in range(lo_row, hi_row):
        a1x, a1y, b1x, b1y = a[i, 0], a[i, 1], b[i, 0], b[i, 1]
        # Grown by D plus the slack: walls exactly D apart (a rounding-level tangency) must meet.
        xlo = min(a1x, b1x) - D - slack
        xhi = max(a1x, b1x) + D + slack
        ylo = min(a1y, b1y) - D - slack
        yhi = max(a1y, b1y) + D + slack
        f1x, f1y = m1[i, 0], m1[i, 1]
        pmin1 = min(a1x * f1x + a1y * f1y, b1x * f1x + b1y * f1y) - face_slack
        first = cnt
        ix0, ix1 = _cell(xlo, gx0, inv, nx), _cell(xhi, gx0, inv, nx)
        iy0, iy1 = _cell(ylo, gy0, inv, ny), _cell(yhi, gy0, inv, ny)
        near = D + slack
        for by in range(iy0 // blk, iy1 // blk + 1):
            for bx in range(ix0 // blk, ix1 // blk + 1):
                q = by * nbx + bx
                # A block of cells whose edges all fail is skipped whole; then cell by cell.
                if _box_culled(bbox[q, 0], bbox[q, 1], bbox[q, 2], bbox[q, 3], f1x, f1y, pmin1, a1x, a1y, b1x, b1y, thr2, near):
                    continue
                for iy in range(max(iy0, by * blk), min(iy1, by * blk + blk - 1) + 1):
                    for ix in range(max(ix0, bx * blk), min(ix1, bx * blk + blk - 1) + 1):
                        c = iy * nx + ix
                        if start[c] == start[c + 1]:
                            continue
                        if _box_culled(cbox[c, 0], cbox[c, 1], cbox[c, 2], cbox[c, 3], f1x, f1y, pmin1, a1x, a1y, b1x, b1y, thr2, near):
                            continue
                        for s in range(start[c], start[c + 1]):
                            j = items[s]
                            if seen[j] == i:
                                continue
                            seen[j] = i
                            a2x, a2y, b2x, b2y = a[j, 0], a[j, 1], b[j, 0], b[j, 1]
                            if max(a2x, b2x) < xlo or min(a2x, b2x) > xhi or max(a2y, b2y) < ylo or min(a2y, b2y) > yhi:
                                continue
                            # Facing, beam 1 then beam 2.
                            if max(a2x * f1x + a2y * f1y, b2x * f1x + b2y * f1y) < pmin1:
                                continue
                            f2x, f2y = m2[j, 0], m2[j, 1]
                            if max(a2x * f2x + a2y * f2y, b2x * f2x + b2y * f2y) - min(a1x * f2x + a1y * f2y, b1x * f2x + b1y * f2y) < -face_slack:
                                continue
                            # Distance range (squares: the slack dwarfs their rounding).
                            if thr2 > 0:
                                far = max(
                                    (a1x - a2x) ** 2 + (a1y - a2y) ** 2,
                                    (a1x - b2x) ** 2 + (a1y - b2y) ** 2,
                                    (b1x - a2x) ** 2 + (b1y - a2y) ** 2,
                                    (b1x - b2x) ** 2 + (b1y - b2y) ** 2,
                                )
                                if far < thr2:
                                    continue
                            if segment_dist2(a1x, a1y, b1x, b1y, a2x, a2y, b2x, b2y) > near * near:
                                continue
                            if cnt >= cap:
                                return oi[:first], oj[:first], i
                            oi[cnt] = i
                            oj[cnt] = j
                            cnt += 1
        _sort_small_int(oj, first, cnt)
    return oi[:cnt], oj[:cnt], hi_row


@njit(**_JIT)
def _sort_small_int(x, lo, hi):
    for s in range(lo + 1, hi):
        v = x[s]
        t = s - 1
        while t >= lo and x[t] > v:
            x[t + 1] = x[t]
            t -= 1
        x[t + 1] = v


# ----------------------------------------------------------------------
# step 3: on-edge and facing conditions of arc pairs
@njit(**_JIT)
def _pseudo_angle(c, s):
    """A trig-free stand-in for atan2(s, c) on the unit circle: 0 at angle 0,
    increasing with the angle, 4 at 2 pi; its derivative is between 1/2 and 1."""
    if s >= 0.0:
        if c >= 0.0:
            return s / (c + s)
        return 1.0 + (-c) / (s - c)
    if c < 0.0:
        return 2.0 + (-s) / (-c - s)
    return 3.0 + c / (c - s)


@njit(**_JIT)
def _break_angle(p, c, s):
    """The angle in [0, 2 pi] of a break point (pseudo-angle p, point (c, s)); 0 and 4 are exact."""
    if p <= 0.0:
        return 0.0
    if p >= 4.0:
        return TWO_PI
    t = math.atan2(s, c)
    if t < 0.0:
        t += TWO_PI
    return t


@njit(**_JIT_INLINE)
def circle_runs(coef, n_coef, min_piece, bp, bc, bs, cps, cpe, r_lo, r_hi):
    """Runs of angles where ``a cos + b sin + c >= 0`` for every row (a, b, c) of ``coef[:n_coef]``.

    Each condition holds on one arc of the unit circle between the two points
    where its line meets the circle (or everywhere, or nowhere, when the line
    misses it or touches it: by the sign of c).  The points come from a square
    root, are ordered by :func:`_pseudo_angle`, and the elementary arcs between
    consecutive ones are in or out by plain comparisons; only the ends of the
    runs become angles (atan2).  Elementary arcs shorter than ``min_piece``
    carry no status, runs not longer than it are dropped.  Runs lie in
    [0, 2 pi]; one that ends at 2 pi is joined to one starting at 0 (``hi``
    then exceeds 2 pi).

    Returns the number of runs (in ``r_lo``, ``r_hi``: room for n_coef + 1),
    or -1 if a condition holds nowhere.  ``bp``, ``bc``, ``bs`` (2 n_coef + 2
    break points: pseudo-angle, cos, sin) and ``cps``, ``cpe`` (n_coef: each
    condition's arc in pseudo-angles, cps < 0 when it holds everywhere) are
    scratch.
    """
    nb = 1
    bp[0], bc[0], bs[0] = 0.0, 1.0, 0.0
    for q in range(n_coef):
        a, b, c = coef[q, 0], coef[q, 1], coef[q, 2]
        r2 = a * a + b * b
        if not (c * c < r2):
            if not (c >= 0.0) or r2 != r2:  # (NaN holds nowhere)
                return -1
            cps[q] = -1.0
            continue
        # The line a x + b y + c = 0 meets the circle at f -+ t (-b, a) / r with
        # f = -c (a, b) / r^2; going counter-clockwise, the condition starts
        # to hold at the first point and stops at the second.
        r = math.sqrt(r2)
        t = math.sqrt(max(1.0 - c * c / r2, 0.0)) / r
        fx, fy = -c * a / r2, -c * b / r2
        for side in range(2):
            sg = -1.0 if side == 0 else 1.0
            px, py = fx - sg * t * b, fy + sg * t * a
            p = _pseudo_angle(px, py)
            if side == 0:
                cps[q] = p
            else:
                cpe[q] = p
            bp[nb], bc[nb], bs[nb] = p, px, py
            nb += 1
    bp[nb], bc[nb], bs[nb] = 4.0, 1.0, 0.0
    nb += 1
    # Insertion sort by pseudo-angle (a dozen entries), carrying the points.
    for u in range(1, nb):
        v, vc, vs = bp[u], bc[u], bs[u]
        w = u - 1
        while w >= 0 and bp[w] > v:
            bp[w + 1], bc[w + 1], bs[w + 1] = bp[w], bc[w], bs[w]
            w -= 1
        bp[w + 1], bc[w + 1], bs[w + 1] = v, vc, vs
    # A pseudo-angle length below min_piece / 2 is an angle length below min_piece.
    short = 0.5 * min_piece
    n_run = 0
    in_run = False
    lo_k = hi_k = 0
    for u in range(nb - 1):
        l, h = bp[u], bp[u + 1]
        if not (h - l > short):
            continue
        x = 0.5 * (l + h)
        keep = True
        for q in range(n_coef):
            ps, pe = cps[q], cpe[q]
            if ps < 0.0:
                continue
            if not ((ps <= x and x <= pe) if ps <= pe else (x >= ps or x <= pe)):
                keep = False
                break
        if keep:
            if not in_run:
                lo_k = u
                in_run = True
            hi_k = u + 1
        elif in_run:
            in_run = False
            r_lo[n_run] = _break_angle(bp[lo_k], bc[lo_k], bs[lo_k])
            r_hi[n_run] = _break_angle(bp[hi_k], bc[hi_k], bs[hi_k])
            n_run += 1
    if in_run:
        r_lo[n_run] = _break_angle(bp[lo_k], bc[lo_k], bs[lo_k])
        r_hi[n_run] = _break_angle(bp[hi_k], bc[hi_k], bs[hi_k])
        n_run += 1
    w = 0
    for u in range(n_run):
        if r_hi[u] - r_lo[u] > min_piece:
            r_lo[w], r_hi[w] = r_lo[u], r_hi[u]
            w += 1
    n_run = w
    eps = 10 * min_piece
    if n_run >= 2 and r_lo[0] <= eps and r_hi[n_run - 1] >= TWO_PI - eps:
        r_hi[n_run - 1] = TWO_PI + r_hi[0]
        for u in range(n_run - 1):
            r_lo[u], r_hi[u] = r_lo[u + 1], r_hi[u + 1]
        n_run -= 1
    return n_run


@njit(**_JIT_INLINE)
def _segment_pieces(r, ei, ej, normals, offsets, directions, a, mid, lengths, g1x, g1y, g2x, g2y, phi1, phi2, tangent, seg_min, s_row, s_lo, s_hi, s_geo, cnt):
    """Segment pieces of the parallel pair (ei, ej), appended at ``cnt`` (room for two); returns the new count.

    Hit 2 on the line of edge j, measured with edge i's normal (they agree
    within rounding): n_i . (p + R(theta) g2) = n_i . m_j with p on line i
    shifted by R(theta) g1 -- one degree-1 equation in theta, at most two
    headings.  For each, the slide parameter s (metres along edge i, from next
    to it: a map far from (0, 0) would make s large and its rounding coarse)
    runs where both hits lie within their edges; both rays must face their
    walls.
    """
    n1x, n1y, n2x, n2y = normals[ei, 0], normals[ei, 1], normals[ej, 0], normals[ej, 1]
    wx, wy = g2x - g1x, g2y - g1y
    mjx, mjy = mid[ej, 0], mid[ej, 1]
    # c = n_i . (a_i - m_j), not offsets[i] - n_i . m_j: for identical or collinear walls far
    # from (0, 0) the difference of two large offsets is all rounding, and with hit points
    # close together (small w) that rounding would move the heading by 1e-7 rad and more.
    c = n1x * (a[ei, 0] - mjx) + n1y * (a[ei, 1] - mjy)
    x1, x2 = linear_roots(n1x * wx + n1y * wy, -n1x * wy + n1y * wx, c, tangent)
    if math.isnan(x1):
        return cnt
    # A tangent root comes back twice: keep one copy.
    d = _pmod(x1 - x2 + PI, TWO_PI) - PI
    n_roots = 1 if abs(d) < 1e-12 else 2
    tx, ty = directions[ei, 0], directions[ei, 1]
    ax, ay = a[ei, 0], a[ei, 1]
    for q in range(n_roots):
        th = x1 if q == 0 else x2
        c, sn = math.cos(th), math.sin(th)
        r1x, r1y = c * g1x - sn * g1y, sn * g1x + c * g1y
        r2x, r2y = c * g2x - sn * g2y, sn * g2x + c * g2y
        rho = offsets[ei] - (n1x * r1x + n1y * r1y)
        ta = tx * ax + ty * ay
        p0x, p0y = rho * n1x + ta * tx, rho * n1y + ta * ty
        q1 = tx * (p0x + r1x - ax) + ty * (p0y + r1y - ay)
        lo1, hi1 = -q1, lengths[ei] - q1
        djx, djy = directions[ej, 0], directions[ej, 1]
        kappa = djx * tx + djy * ty
        q2 = djx * (p0x + r2x - a[ej, 0]) + djy * (p0y + r2y - a[ej, 1])
        r_a, r_b = (0.0 - q2) / kappa, (lengths[ej] - q2) / kappa
        lo = max(lo1, min(r_a, r_b))
        hi = min(hi1, max(r_a, r_b))
        facing = (n1x * math.cos(th + phi1) + n1y * math.sin(th + phi1) < 0) and (n2x * math.cos(th + phi2) + n2y * math.sin(th + phi2) < 0)
        if facing and hi - lo > seg_min:
            s_row[cnt] = r
            s_lo[cnt] = lo
            s_hi[cnt] = hi
            s_geo[cnt, 0], s_geo[cnt, 1], s_geo[cnt, 2], s_geo[cnt, 3] = p0x, p0y, tx, ty
            s_geo[cnt, 4] = _pmod(th, TWO_PI)
            cnt += 1
    return cnt


@njit(**_JIT)
def stage1(i, j, normals, offsets, directions, a, mid, lengths, dir_err, g1, g2, phi1, phi2, seg_min, tl):
    """The candidate curves of every pair, trimmed by the six on-edge and facing conditions.

    Non-parallel pairs: the ellipse, and the runs of headings where the six
    conditions (degree 1 in theta) hold -- hit position along each edge >= 0
    and <= its length, each ray travelling against its edge's free-side
    normal; :func:`circle_runs` intersects the arcs where they hold (a run
    ending at 2 pi is joined to one starting at 0, ``hi`` then exceeds 2 pi).
    Parallel pairs (the sine of the angle between the walls below
    ``PARALLEL_SIN`` plus both edges' direction uncertainty ``dir_err``):
    segments, see :func:`_segment_pieces` (pieces not longer than
    ``seg_min`` metres dropped).

    Returns (row, lo, hi, geo) for arcs (geo: center, u, v) and for segments
    (geo: p0, tau, theta); ``row`` indexes the input pairs.
    """
    n = len(i)
    min_piece = tl[_MIN_PIECE]
    # At most 7 runs per pair (alternating runs between 14 break points): no
    # reallocation in the loop (only the pages used are touched).
    cap = 7 * n + 16
    o_row = np.empty(cap, dtype=np.int64)
    o_lo = np.empty(cap)
    o_hi = np.empty(cap)
    o_geo = np.empty((cap, 6))
    s_row = np.empty(2 * n + 2, dtype=np.int64)
    s_lo = np.empty(2 * n + 2)
    s_hi = np.empty(2 * n + 2)
    s_geo = np.empty((2 * n + 2, 5))
    s_cnt = 0
    coef = np.empty((6, 3))
    bp = np.empty(14)
    bc = np.empty(14)
    bs = np.empty(14)
    cps = np.empty(6)
    cpe = np.empty(6)
    r_lo = np.empty(8)
    r_hi = np.empty(8)
    cnt = 0
    e1x, e1y = math.cos(phi1), math.sin(phi1)
    e2x, e2y = math.cos(phi2), math.sin(phi2)
    g1x, g1y, g2x, g2y = g1[0], g1[1], g2[0], g2[1]
    for r in range(n):
        ei, ej = i[r], j[r]
        n1x, n1y, n2x, n2y = normals[ei, 0], normals[ei, 1], normals[ej, 0], normals[ej, 1]
        det = n1x * n2y - n1y * n2x
        if abs(det) < tl[_PARALLEL] + dir_err[ei] + dir_err[ej]:
            # Parallel (or identical) walls: the heading is fixed, the position slides (segments).
            s_cnt = _segment_pieces(
                r, ei, ej, normals, offsets, directions, a, mid, lengths, g1x, g1y, g2x, g2y, phi1, phi2, tl[_TANGENT], seg_min,
                s_row, s_lo, s_hi, s_geo, s_cnt,
            )
            continue
        # M^-1 [r1, r2] with M = [n1; n2], as in traits.pair_ellipse.
        # The center relative to vertex a[ei] (so c1 = 0): far from the origin the offsets are
        # large, and nearly parallel walls would multiply their rounding by 1 / det.
        rx, ry = a[ei, 0], a[ei, 1]
        c1, c2 = 0.0, n2x * (a[ej, 0] - rx) + n2y * (a[ej, 1] - ry)
        dcx, dcy = (n2y * c1 - n1y * c2) / det, (-n2x * c1 + n1x * c2) / det
        cx, cy = rx + dcx, ry + dcy
        r1, r2 = -(n1x * g1x + n1y * g1y), -(n2x * g2x + n2y * g2y)
        ux, uy = (n2y * r1 - n1y * r2) / det, (-n2x * r1 + n1x * r2) / det
        r1, r2 = -(n1x * -g1y + n1y * g1x), -(n2x * -g2y + n2y * g2x)
        vx, vy = (n2y * r1 - n1y * r2) / det, (-n2x * r1 + n1x * r2) / det
        for side in range(2):
            if side == 0:
                edge, gx, gy, ex, ey = ei, g1x, g1y, e1x, e1y
            else:
                edge, gx, gy, ex, ey = ej, g2x, g2y, e2x, e2y
            # Hit point form: center + cos (u + g) + sin (v + perp g).
            h1x, h1y = ux + gx, uy + gy
            h2x, h2y = vx - gy, vy + gx
            dx, dy = directions[edge, 0], directions[edge, 1]
            ta = h1x * dx + h1y * dy
            tb = h2x * dx + h2y * dy
            # Along the edge from its first vertex: (c - a_edge) . d, with c - a_edge from
            # small differences (not two dot products of ~1e4 m far from the origin).
            tc = dx * ((rx - a[edge, 0]) + dcx) + dy * ((ry - a[edge, 1]) + dcy)
            q = 3 * side
            coef[q, 0], coef[q, 1], coef[q, 2] = ta, tb, tc
            coef[q + 1, 0], coef[q + 1, 1], coef[q + 1, 2] = -ta, -tb, -tc + lengths[edge]
            nx_, ny_ = normals[edge, 0], normals[edge, 1]
            coef[q + 2, 0] = -(nx_ * ex + ny_ * ey)
            coef[q + 2, 1] = -(nx_ * -ey + ny_ * ex)
            coef[q + 2, 2] = 0.0
        nrun = circle_runs(coef, 6, min_piece, bp, bc, bs, cps, cpe, r_lo, r_hi)
        for s in range(nrun):
            o_row[cnt] = r
            o_lo[cnt] = r_lo[s]
            o_hi[cnt] = r_hi[s]
            o_geo[cnt, 0], o_geo[cnt, 1], o_geo[cnt, 2] = cx, cy, ux
            o_geo[cnt, 3], o_geo[cnt, 4], o_geo[cnt, 5] = uy, vx, vy
            cnt += 1
    return o_row[:cnt], o_lo[:cnt], o_hi[:cnt], o_geo[:cnt], s_row[:s_cnt], s_lo[:s_cnt], s_hi[:s_cnt], s_geo[:s_cnt]


# ----------------------------------------------------------------------
# step 4: blocking
#
# A piece's beam is described by two "forms", origin O and hit H, each a
# 6-tuple (F0x, F0y, F1x, F1y, F2x, F2y): for arcs F(t) = F0 + cos t F1 +
# sin t F2 (t the heading); for segments F(s) = F0 + s F1 (F2 unused).
@njit(**_JIT)
def _beam_forms(periodic, geo, p, sx, sy, gx, gy):
    if periodic:
        cx, cy, ux, uy, vx, vy = geo[p, 0], geo[p, 1], geo[p, 2], geo[p, 3], geo[p, 4], geo[p, 5]
        # R(theta) w = cos w + sin perp(w): w and perp(w) join the basis.
        O = (cx, cy, ux + sx, uy + sy, vx - sy, vy + sx)
        H = (cx, cy, ux + gx, uy + gy, vx - gy, vy + gx)
    else:
        p0x, p0y, tx, ty, th = geo[p, 0], geo[p, 1], geo[p, 2], geo[p, 3], geo[p, 4]
        c, s = math.cos(th), math.sin(th)
        O = (p0x + (c * sx - s * sy), p0y + (s * sx + c * sy), tx, ty, 0.0, 0.0)
        H = (p0x + (c * gx - s * gy), p0y + (s * gx + c * gy), tx, ty, 0.0, 0.0)
    return O, H


@njit(**_JIT)
def _at(periodic, F, t, ct, st):
    """Point of form F at parameter t (ct, st: cos t, sin t for arcs)."""
    if periodic:
        return F[0] + ct * F[2] + st * F[4], F[1] + ct * F[3] + st * F[5]
    return F[0] + F[2] * t, F[1] + F[3] * t


@njit(**_JIT)
def _sin_range(A, B, ch, sh):
    """Exact (min, max) of ``A cos d + B sin d`` over |d| <= h (ch, sh: cos h, sin h; h < pi / 2).

    Extremes are at the ends, or at the one critical point atan(B / A) if it
    lies inside: |B| cos h < |A| sin h; there the value is +-hypot(A, B).
    """
    v1 = A * ch - B * sh
    v2 = A * ch + B * sh
    mn = min(v1, v2)
    mx = max(v1, v2)
    if abs(B) * ch < abs(A) * sh:
        r = math.sqrt(A * A + B * B)
        if A > 0:
            mx = r
        else:
            mn = -r
    return mn, mx


@njit(**_JIT)
def _dot_extent(periodic, F, wx, wy, lo, hi, cm, sm, ch, sh):
    """Exact (min, max) over the piece [lo, hi] of w . F.

    Arcs: about the midpoint m (cm, sm: its cos and sin; ch, sh: those of the
    half-width h < pi / 2), a cos t + b sin t = A cos d + B sin d, d = t - m.
    """
    if periodic:
        a, b = F[2] * wx + F[3] * wy, F[4] * wx + F[5] * wy
        c = F[0] * wx + F[1] * wy
        mn, mx = _sin_range(a * cm + b * sm, b * cm - a * sm, ch, sh)
        return mn + c, mx + c
    va = (F[0] + F[2] * lo) * wx + (F[1] + F[3] * lo) * wy
    vb = (F[0] + F[2] * hi) * wx + (F[1] + F[3] * hi) * wy
    return min(va, vb), max(va, vb)


@njit(**_JIT)
def _line_free(F, enx, eny, ec, h, cm, sm):
    """Whether n . F(theta) - c (degree 1) provably has no root on [m - h, m + h].

    Taylor with |f''| <= |a| + |b| (cm, sm: cos and sin of m).
    """
    la, lb, lc = F[2] * enx + F[3] * eny, F[4] * enx + F[5] * eny, (F[0] * enx + F[1] * eny) - ec
    fm = la * cm + lb * sm + lc
    dm = -la * sm + lb * cm
    return abs(fm) - abs(dm) * h - 0.5 * (abs(la) + abs(lb)) * h * h > 0


@njit(**_JIT)
def _vertex_form(O, H, qx, qy):
    """Degree-2 coefficients of cross(H - O, q - O): vertex q on the beam's line."""
    r1x, r1y = H[2] - O[2], H[3] - O[3]
    r2x, r2y = H[4] - O[4], H[5] - O[5]
    c2x, c2y = qx - O[0], qy - O[1]
    u2x, u2y = -O[2], -O[3]
    v2x, v2y = -O[4], -O[5]
    uu = _cross(r1x, r1y, u2x, u2y)
    vv = _cross(r2x, r2y, v2x, v2y)
    k0 = 0.5 * (uu + vv)
    kc1 = _cross(r1x, r1y, c2x, c2y)
    ks1 = _cross(r2x, r2y, c2x, c2y)
    kc2 = 0.5 * (uu - vv)
    ks2 = 0.5 * (_cross(r1x, r1y, v2x, v2y) + _cross(r2x, r2y, u2x, u2y))
    return k0, kc1, ks1, kc2, ks2


@njit(**_JIT)
def arc_events_free(O, H, lo, hi, cm, sm, ax, ay, bx, by, enx, eny, ec, min_piece, rounding):
    """Whether none of the four events can fall in the arc piece [lo, hi] (cm, sm: cos, sin of its midpoint).

    Then the blocking status is that at mid-piece throughout, and
    :func:`_blocked_runs` would find no break point: a shortcut.
    """
    h = 0.5 * (hi - lo)
    if not _line_free(O, enx, eny, ec, h, cm, sm) or not _line_free(H, enx, eny, ec, h, cm, sm):
        return False
    k0, k1, k2, k3, k4 = _vertex_form(O, H, ax, ay)
    if not quadratic_free(k0, k1, k2, k3, k4, h, cm, sm, min_piece, rounding):
        return False
    k0, k1, k2, k3, k4 = _vertex_form(O, H, bx, by)
    return quadratic_free(k0, k1, k2, k3, k4, h, cm, sm, min_piece, rounding)


@njit(**_JIT)
def _blocked_runs(periodic, O, H, lo, hi, trig_mid, ax, ay, bx, by, enx, eny, ec, tl, scr, out, n_out):
    """Exact intervals of [lo, hi] where the segment (O, H) is blocked by edge [a, b] (line n.x = c).

    The blocking status can change only at the four orientation events: a or
    b on the beam's line (degree 2 in theta for arcs), O or H on the edge's
    line (degree 1); linear in s for segments.  The events split the piece,
    the exact test at each piece's midpoint decides, and blocked pieces merge
    into runs (pieces shorter than ``MIN_PIECE`` carry no status and never
    split a run).  ``trig_mid``: (cos, sin) of the midpoint (arcs).
    Appends the runs to ``out`` (rows: lo, hi) from column n_out (the caller
    leaves room for ``RUNS_PER_CALL``) and returns the new count.  ``scr``:
    the root searches' scratch (its row ``SCR_OUT`` holds the break points).
    """
    min_piece = tl[_MIN_PIECE]
    cap = EVENT_CAP + 1  # one place left for hi
    nb = n_out - n_out + 1  # (run-time value: no literal specialisation of callees)
    scr[SCR_OUT, 0] = lo
    if periodic:
        # O and H on the edge's line: n . F(theta) - c, degree 1.
        h_span = 0.5 * (hi - lo)
        for F in (O, H):
            # Proven exclusion first: no root in [lo, hi].
            if _line_free(F, enx, eny, ec, h_span, trig_mid[0], trig_mid[1]):
                continue
            la, lb, lc = F[2] * enx + F[3] * eny, F[4] * enx + F[5] * eny, (F[0] * enx + F[1] * eny) - ec
            x1, x2 = linear_roots(la, lb, lc, tl[_TANGENT])
            for x in (x1, x2):
                x = lo + _pmod(x - lo, TWO_PI)
                if x > lo and x < hi and nb < cap:
                    scr[SCR_OUT, nb] = x
                    nb += 1
        # a or b on the beam's line: cross(H - O, q - O), degree 2.
        for qx, qy in ((ax, ay), (bx, by)):
            k0, kc1, ks1, kc2, ks2 = _vertex_form(O, H, qx, qy)
            if quadratic_free(k0, kc1, ks1, kc2, ks2, h_span, trig_mid[0], trig_mid[1], min_piece, tl[_ROUNDING]):
                continue
            n0 = nb
            nb = isolate_quadratic(
                k0, kc1, ks1, kc2, ks2, lo, hi, trig_mid, min_piece, tl[_ROUNDING], scr, nb, cap
            )
            # Keep only roots strictly inside (lo, hi), like every other event.
            w = n0
            for s in range(n0, min(nb, cap)):
                if scr[SCR_OUT, s] > lo and scr[SCR_OUT, s] < hi:
                    scr[SCR_OUT, w] = scr[SCR_OUT, s]
                    w += 1
            nb = w
    else:
        o0x, o0y, h0x, h0y, tx, ty = O[0], O[1], H[0], H[1], O[2], O[3]
        rx, ry = h0x - o0x, h0y - o0y
        den = _cross(rx, ry, tx, ty)
        nt = enx * tx + eny * ty
        ev = (
            _cross(rx, ry, ax - o0x, ay - o0y) / den,
            _cross(rx, ry, bx - o0x, by - o0y) / den,
            (ec - (enx * o0x + eny * o0y)) / nt,
            (ec - (enx * h0x + eny * h0y)) / nt,
        )
        for x in ev:
            if math.isfinite(x) and x > lo and x < hi and nb < cap:
                scr[SCR_OUT, nb] = x
                nb += 1
    scr[SCR_OUT, nb] = hi
    nb += 1
    _sort_row(scr, SCR_OUT, nb)
    in_run = False
    run_lo = run_hi = 0.0
    for s in range(nb - 1):
        l, h = scr[SCR_OUT, s], scr[SCR_OUT, s + 1]
        if not (h - l > min_piece):
            continue
        mid = 0.5 * (l + h)
        cm = sm = 0.0
        if periodic:
            if l == lo and h == hi:
                cm, sm = trig_mid
            else:
                cm, sm = math.cos(mid), math.sin(mid)
        ox, oy = _at(periodic, O, mid, cm, sm)
        hx, hy = _at(periodic, H, mid, cm, sm)
        if segment_blocks(ox, oy, hx, hy, ax, ay, bx, by, tl[_RAY_PARAM], tl[_COLLINEAR]):
            if not in_run:
                run_lo = l
                in_run = True
            run_hi = h
        elif in_run:
            in_run = False
            out[0, n_out] = run_lo
            out[1, n_out] = run_hi
            n_out += 1
    if in_run:
        out[0, n_out] = run_lo
        out[1, n_out] = run_hi
        n_out += 1
    return n_out


@njit(**_JIT)
def blocked_runs_rows(periodic, geo, lo, hi, sk, gk, ea, eb, en, ec, tl):
    """:func:`_blocked_runs` for rows (piece p, edge e) given as per-row arrays.

    ``geo``/``lo``/``hi`` hold one piece per row; ``sk``/``gk`` are beam k's
    body-frame origin and hit point.  Returns (row, lo, hi) of the runs.
    """
    n = len(lo)
    scr = np.empty((SCRATCH_ROWS, SCRATCH_WIDTH))
    o = np.empty((2, n * RUNS_PER_CALL + 16))
    o_row = np.empty(n * RUNS_PER_CALL + 16, dtype=np.int64)
    cnt = 0
    for r in range(n):
        O, H = _beam_forms(periodic, geo, r, sk[0], sk[1], gk[0], gk[1])
        before = cnt
        m = 0.5 * (lo[r] + hi[r])
        tmid = (math.cos(m), math.sin(m)) if periodic else (0.0, 0.0)
        cnt = _blocked_runs(periodic, O, H, lo[r], hi[r], tmid, ea[r, 0], ea[r, 1], eb[r, 0], eb[r, 1], en[r, 0], en[r, 1], ec[r], tl, scr, o, cnt)
        for s in range(before, cnt):
            o_row[s] = r
    return o_row[:cnt], o[0, :cnt].copy(), o[1, :cnt].copy()


@njit(**_JIT)
def _classify(Ax, Ay, Bx, By, ex, ey, nx_, ny_, U0, U1, V0, V1, ox0, ox1, oy0, oy1, hx0, hx1, hy0, hy1, margin):
    """Edge [A, B] against a piece's oriented box: 0 misses it, 1 meets it but
    cannot change its blocking status, 2 may change status.

    Separating axes of a segment and a box: the box axes, then the segment's
    normal (within the margin).  The status can change only if a vertex is in
    the box or the edge (grown by the margin) meets the origin's or the hit
    point's path box.
    """
    ua = Ax * ex + Ay * ey
    va = Ax * nx_ + Ay * ny_
    ub = Bx * ex + By * ey
    vb = Bx * nx_ + By * ny_
    if not (max(ua, ub) >= U0 and min(ua, ub) <= U1 and max(va, vb) >= V0 and min(va, vb) <= V1):
        return 0
    nsx, nsy = -(By - Ay), Bx - Ax
    pa = nsx * ex + nsy * ey
    pb = nsx * nx_ + nsy * ny_
    lo_c = min(U0 * pa, U1 * pa) + min(V0 * pb, V1 * pb)
    hi_c = max(U0 * pa, U1 * pa) + max(V0 * pb, V1 * pb)
    line = nsx * Ax + nsy * Ay
    slack = margin * math.sqrt(nsx * nsx + nsy * nsy)
    if not (line >= lo_c - slack and line <= hi_c + slack):
        return 0
    if ua >= U0 and ua <= U1 and va >= V0 and va <= V1:
        return 2
    if ub >= U0 and ub <= U1 and vb >= V0 and vb <= V1:
        return 2
    sx0, sx1 = min(Ax, Bx) - margin, max(Ax, Bx) + margin
    sy0, sy1 = min(Ay, By) - margin, max(Ay, By) + margin
    if sx1 >= ox0 and sx0 <= ox1 and sy1 >= oy0 and sy0 <= oy1:
        return 2
    if sx1 >= hx0 and sx0 <= hx1 and sy1 >= hy0 and sy0 <= hy1:
        return 2
    return 1


@njit(**_JIT)
def _row_cells(ox, oy, fx, fy, pad, iy, gx0, gy0, inv, nx, ny):
    """Columns (ix0, ix1) of the cells of grid row iy that the segment (o, f), grown by pad, meets; ix0 > ix1 if none."""
    cell = 1.0 / inv
    ylo, yhi = min(oy, fy), max(oy, fy)
    yb0 = max(ylo, (-np.inf if iy == 0 else gy0 + iy * cell) - pad)
    yb1 = min(yhi, (np.inf if iy == ny - 1 else gy0 + (iy + 1) * cell) + pad)
    if yb0 > yb1:
        return 1, 0
    if oy == fy:
        xa, xb = ox, fx
    else:
        slope = (fx - ox) / (fy - oy)
        xa = ox + (yb0 - oy) * slope
        xb = ox + (yb1 - oy) * slope
    return _cell(min(xa, xb) - pad, gx0, inv, nx), _cell(max(xa, xb) + pad, gx0, inv, nx)


@njit(**_JIT_INLINE)
def _scan_mid_ray(omx, omy, hmx, hmy, pad, gx0, gy0, inv, nx, ny, start, items, seen, stamp, ea, eb, bgeo, bi, margin, ray_param, collinear):
    """The edges blocking the ray (O, H) at mid-piece, from the grid cells along it.

    Cells meeting the ray grown by ``pad`` (in x and y) are visited from the
    origin's end on, so that the usual blocker, near the origin, ends the scan
    early.  ``bgeo[bi]``: the piece's box and path boxes for :func:`_classify`.
    Returns -2 if an edge that cannot change status blocks (the piece is
    dead), else the first status-changing edge that blocks, or -1.
    """
    ex, ey, U0, U1, V0, V1 = bgeo[bi, 0], bgeo[bi, 1], bgeo[bi, 2], bgeo[bi, 3], bgeo[bi, 4], bgeo[bi, 5]
    ox0, ox1, oy0, oy1 = bgeo[bi, 6], bgeo[bi, 7], bgeo[bi, 8], bgeo[bi, 9]
    hx0, hx1, hy0, hy1 = bgeo[bi, 10], bgeo[bi, 11], bgeo[bi, 12], bgeo[bi, 13]
    nx_, ny_ = -ey, ex
    iy0 = _cell(min(omy, hmy) - pad, gy0, inv, ny)
    iy1 = _cell(max(omy, hmy) + pad, gy0, inv, ny)
    up = hmy >= omy
    right = hmx >= omx
    first = -1
    for r in range(iy1 - iy0 + 1):
        iy = iy0 + r if up else iy1 - r
        ix0, ix1 = _row_cells(omx, omy, hmx, hmy, pad, iy, gx0, gy0, inv, nx, ny)
        for q in range(ix1 - ix0 + 1):
            c = iy * nx + (ix0 + q if right else ix1 - q)
            for s in range(start[c], start[c + 1]):
                e = items[s]
                if seen[e] == stamp:
                    continue
                seen[e] = stamp
                Ax, Ay, Bx, By = ea[e, 0], ea[e, 1], eb[e, 0], eb[e, 1]
                if not segment_blocks(omx, omy, hmx, hmy, Ax, Ay, Bx, By, ray_param, collinear):
                    continue
                state = _classify(Ax, Ay, Bx, By, ex, ey, nx_, ny_, U0, U1, V0, V1, ox0, ox1, oy0, oy1, hx0, hx1, hy0, hy1, margin)
                if state == 1:
                    return -2
                if state == 2 and first < 0:
                    first = e
    return first


@njit(**_JIT)
def _behind_hit_line(wnx, wny, wc, clearance, ax, ay, bx, by, rounding):
    """Whether edge [a, b] lies behind the line n . x = c of the wall a ray hits, so that it cannot block the ray.

    The open ray reaches its wall from the free side (n . x > c), so an edge
    in the closed half-plane behind the line can meet it only at the hit
    point, which never blocks.  Rounding: the end points' heights n . x - c
    are known within ``rho``; the shortcut needs them below ``rho`` and the
    ray's ``clearance`` (its height at parameter 1 - RAY_PARAM, less than
    zero if unknown) above twice ``rho``, so that any crossing of a wrongly
    classified edge would lie within RAY_PARAM of the hit point, where
    :func:`segment_blocks` does not count it.
    """
    if clearance <= 0.0:
        return False
    rho = 8.0 * rounding * (abs(ax) + abs(ay) + abs(bx) + abs(by) + abs(wc))
    if clearance < 2.0 * rho:
        return False
    return wnx * ax + wny * ay - wc <= rho and wnx * bx + wny * by - wc <= rho


@njit(**_JIT)
def trim_blocked(periodic, geo, lo, hi, hit_edges, max_span, s_body, g_body, angles, beams, ea, eb, en, ec, gx0, gy0, inv, nx, ny, start, items, margin, tl, out_cap):
    """The parts of each piece where no edge blocks any of ``beams``.

    Arc pieces are cut into sub-pieces no longer than ``max_span`` radians.
    Per sub-piece and beam: the rays sweep a region inside an oriented box aligned
    with the ray at mid-piece (exact extents of the swept origin and hit
    paths, grown by ``margin``); only edges meeting the box (exact separating
    axis test) can block.  An edge can change its blocking status only where
    one of its vertices crosses the ray (the vertex must be in the box) or
    where the ray's origin or hit point crosses the edge (the edge must meet
    that end point's path box).  So:

    1. every candidate edge is tested once, at mid-piece;
    2. a piece blocked there by an edge that cannot change status, or by the
       first status-changing edge that blocks there if its exactly computed
       blocked intervals cover the piece (within ``COVER_REL`` of its span),
       is dead;
    3. the other pieces get the exact blocked intervals of all their
       status-changing edges, and keep what no edge blocks (parts longer
       than ``MIN_PIECE``).

    Edges behind the line of the wall a beam hits (``hit_edges[p, k]``, -1
    if not known) never block it, and need no blocked intervals: the open ray
    reaches that wall from its free side, so it lies strictly in front of the
    line.  The shortcut is taken when the ray's incidence over the piece keeps
    every point of the ray but its last ``RAY_PARAM`` further from the line
    than the rounding of the edge's end points' heights (see
    :func:`_behind_hit_line`).

    Returns (row, lo, hi) of the kept intervals, sorted by row then lo (parts
    of one piece that touch, within 10 ``MIN_PIECE``, are joined), the counts
    of candidate rows, event rows and sub-pieces, and the number of pieces
    done: fewer than all when the kept intervals would exceed ``out_cap``
    (the caller goes on from there with more room).  No array is ever
    reallocated inside the loop: numba reference-counts, with atomic
    operations, every loop-carried array that may be replaced.
    """
    m = len(lo)
    n_edges = len(ea)
    min_piece = tl[_MIN_PIECE]
    seen = np.full(n_edges, -1, dtype=np.int64)
    stamp = 0
    # Scratch of fixed size (see _query_polygon on reallocation): each edge is
    # a candidate at most once per beam.
    cand = np.empty(n_edges + 1, dtype=np.int64)
    dyn_b = np.empty(n_edges * len(beams) + 1, dtype=np.int64)
    dyn_e = np.empty(n_edges * len(beams) + 1, dtype=np.int64)
    forms = np.empty((len(beams), 12))
    bgeo = np.empty((len(beams), 14))
    # Per beam: the hit wall's line (n, c) and the clearance of the ray from it.
    wall = np.empty((len(beams), 4))
    # Per beam, fixed: the ray's length and the cos and sin of its body-frame angle.
    ray = np.empty((len(beams), 3))
    for bi in range(len(beams)):
        k = beams[bi]
        ray[bi, 0] = math.sqrt((g_body[k, 0] - s_body[k, 0]) ** 2 + (g_body[k, 1] - s_body[k, 1]) ** 2)
        ray[bi, 1], ray[bi, 2] = math.cos(angles[k]), math.sin(angles[k])
    # Blocked runs of one sub-piece: at most RUNS_PER_CALL per status-changing
    # (edge, beam) row.  (Only the pages used are ever touched.)
    bl = np.empty((2, n_edges * len(beams) * RUNS_PER_CALL + 1))
    cv = np.empty((2, RUNS_PER_CALL))
    scr = np.empty((SCRATCH_ROWS, SCRATCH_WIDTH))
    px = np.empty(4)
    py = np.empty(4)
    o_row = np.empty(out_cap, dtype=np.int64)
    o_lo = np.empty(out_cap)
    o_hi = np.empty(out_cap)
    n_out = 0
    n_cand = 0
    n_event = 0
    # A run count of zero that numba types as int64, not as the literal 0 (a
    # literal would compile a second specialisation of _blocked_runs).
    no_runs = len(beams) - len(beams)
    n_sub_all = 0
    for p in range(m):
        # Where piece p starts, to undo it if its kept parts do not fit.
        n_out0, n_cand0, n_event0, n_sub0 = n_out, n_cand, n_event, n_sub_all
        full = False
        # Sub-pieces no longer than max_span (arcs): short pieces sweep thin
        # regions, so few edges are near them and most root searches end at
        # once.  The same expression gives a sub-piece's end and its
        # successor's start, so they touch exactly.
        span = hi[p] - lo[p]
        n_sub = 1
        if periodic:
            n_sub = max(1, int(math.ceil(span / max_span - 1e-12)))
        step = span / n_sub
        n_sub_all += n_sub
        for sub in range(n_sub):
            plo = lo[p] + sub * step
            phi_ = hi[p] if sub == n_sub - 1 else lo[p] + (sub + 1) * step
            mid = 0.5 * (plo + phi_)
            cm = sm = ch = sh = 0.0
            if periodic:
                cm, sm = math.cos(mid), math.sin(mid)
                ch, sh = math.cos(0.5 * (phi_ - plo)), math.sin(0.5 * (phi_ - plo))
                heading = mid
            else:
                heading = geo[p, 4]
            alive = True
            n_dyn = 0
            # Phase A, per beam: the edges blocking the ray at mid-piece lie along
            # that ray, so a look-up of the cells along it finds them all.
            for bi in range(len(beams)):
                k = beams[bi]
                O, H = _beam_forms(periodic, geo, p, s_body[k, 0], s_body[k, 1], g_body[k, 0], g_body[k, 1])
                for s in range(6):
                    forms[bi, s] = O[s]
                    forms[bi, 6 + s] = H[s]
                t = heading + angles[k]
                ex, ey = math.cos(t), math.sin(t)
                nx_, ny_ = -ey, ex
                a0, a1 = _dot_extent(periodic, O, ex, ey, plo, phi_, cm, sm, ch, sh)
                b0, b1 = _dot_extent(periodic, H, ex, ey, plo, phi_, cm, sm, ch, sh)
                U0, U1 = min(a0, b0) - margin, max(a1, b1) + margin
                a0, a1 = _dot_extent(periodic, O, nx_, ny_, plo, phi_, cm, sm, ch, sh)
                b0, b1 = _dot_extent(periodic, H, nx_, ny_, plo, phi_, cm, sm, ch, sh)
                V0, V1 = min(a0, b0) - margin, max(a1, b1) + margin
                # Axis-aligned boxes of the origin and hit paths.
                ox0, ox1 = _dot_extent(periodic, O, 1.0, 0.0, plo, phi_, cm, sm, ch, sh)
                oy0, oy1 = _dot_extent(periodic, O, 0.0, 1.0, plo, phi_, cm, sm, ch, sh)
                hx0, hx1 = _dot_extent(periodic, H, 1.0, 0.0, plo, phi_, cm, sm, ch, sh)
                hy0, hy1 = _dot_extent(periodic, H, 0.0, 1.0, plo, phi_, cm, sm, ch, sh)
                bgeo[bi, 0], bgeo[bi, 1], bgeo[bi, 2], bgeo[bi, 3], bgeo[bi, 4], bgeo[bi, 5] = ex, ey, U0, U1, V0, V1
                bgeo[bi, 6], bgeo[bi, 7], bgeo[bi, 8], bgeo[bi, 9] = ox0, ox1, oy0, oy1
                bgeo[bi, 10], bgeo[bi, 11], bgeo[bi, 12], bgeo[bi, 13] = hx0, hx1, hy0, hy1
                wall[bi, 3] = -1.0
                own = hit_edges[p, k]
                if own >= 0:
                    wnx, wny = en[own, 0], en[own, 1]
                    if periodic:
                        # n . e(theta), e the beam's direction at heading theta.
                        ca, sa_ = ray[bi, 1], ray[bi, 2]
                        a_, b_ = wnx * ca + wny * sa_, wny * ca - wnx * sa_
                        _, inc = _sin_range(a_ * cm + b_ * sm, b_ * cm - a_ * sm, ch, sh)
                    else:
                        inc = wnx * ex + wny * ey
                    wall[bi, 0], wall[bi, 1], wall[bi, 2] = wnx, wny, ec[own]
                    length = ray[bi, 0]
                    # The origin's height above the line must dwarf what segment_blocks
                    # calls "on a wall" (ray_param of the length or END_ULPS ulps of the
                    # coordinates); then the ray's point at parameter 1 - RAY_PARAM is at
                    # least this high.
                    big = max(abs(ox0), abs(ox1), abs(oy0), abs(oy1), abs(hx0), abs(hx1), abs(hy0), abs(hy1))
                    if -inc * length >= 4.0 * (tl[_RAY_PARAM] * length + END_ULPS * big):
                        wall[bi, 3] = -inc * tl[_RAY_PARAM] * length
                omx, omy = _at(periodic, O, mid, cm, sm)
                hmx, hmy = _at(periodic, H, mid, cm, sm)
                stamp += 1
                first_cover = _scan_mid_ray(
                    omx, omy, hmx, hmy, 2.0 * margin, gx0, gy0, inv, nx, ny, start, items, seen, stamp, ea, eb, bgeo, bi, margin, tl[_RAY_PARAM], tl[_COLLINEAR]
                )
                if first_cover == -2:  # blocked at mid-piece by an edge that cannot change status: dead
                    alive = False
                if not alive:
                    break
                if first_cover >= 0:
                    # Does the one blocker at mid-piece block the whole piece?
                    e = first_cover
                    n_event += 1
                    if periodic and phi_ - plo > min_piece and arc_events_free(
                        O, H, plo, phi_, cm, sm, ea[e, 0], ea[e, 1], eb[e, 0], eb[e, 1], en[e, 0], en[e, 1], ec[e], min_piece, tl[_ROUNDING]
                    ):
                        alive = False  # no event: blocked throughout, as at mid-piece
                        break
                    nr = _blocked_runs(
                        periodic, O, H, plo, phi_, (cm, sm), ea[e, 0], ea[e, 1], eb[e, 0], eb[e, 1], en[e, 0], en[e, 1], ec[e], tl, scr, cv, no_runs
                    )
                    span = phi_ - plo
                    for s in range(nr):
                        if cv[0, s] <= plo + tl[_COVER] * span and cv[1, s] >= phi_ - tl[_COVER] * span:
                            alive = False
                    if not alive:
                        break
            if not alive:
                continue
            # Phase B, per beam: every status-changing edge meeting the oriented box.
            for bi in range(len(beams)):
                ex, ey, U0, U1, V0, V1 = bgeo[bi, 0], bgeo[bi, 1], bgeo[bi, 2], bgeo[bi, 3], bgeo[bi, 4], bgeo[bi, 5]
                ox0, ox1, oy0, oy1 = bgeo[bi, 6], bgeo[bi, 7], bgeo[bi, 8], bgeo[bi, 9]
                hx0, hx1, hy0, hy1 = bgeo[bi, 10], bgeo[bi, 11], bgeo[bi, 12], bgeo[bi, 13]
                nx_, ny_ = -ey, ex
                # The box (grown once more, for the grid look-up only), corners in order.
                pad = margin
                px[0], py[0] = (U0 - pad) * ex + (V0 - pad) * nx_, (U0 - pad) * ey + (V0 - pad) * ny_
                px[1], py[1] = (U1 + pad) * ex + (V0 - pad) * nx_, (U1 + pad) * ey + (V0 - pad) * ny_
                px[2], py[2] = (U1 + pad) * ex + (V1 + pad) * nx_, (U1 + pad) * ey + (V1 + pad) * ny_
                px[3], py[3] = (U0 - pad) * ex + (V1 + pad) * nx_, (U0 - pad) * ey + (V1 + pad) * ny_
                stamp += 1
                nc = _query_polygon(px, py, gx0, gy0, inv, nx, ny, start, items, seen, stamp, cand)
                for ci in range(nc):
                    e = cand[ci]
                    if _behind_hit_line(wall[bi, 0], wall[bi, 1], wall[bi, 2], wall[bi, 3], ea[e, 0], ea[e, 1], eb[e, 0], eb[e, 1], tl[_ROUNDING]):
                        continue
                    state = _classify(ea[e, 0], ea[e, 1], eb[e, 0], eb[e, 1], ex, ey, nx_, ny_, U0, U1, V0, V1, ox0, ox1, oy0, oy1, hx0, hx1, hy0, hy1, margin)
                    if state == 0:
                        continue
                    n_cand += 1
                    if state == 2:
                        dyn_b[n_dyn] = bi
                        dyn_e[n_dyn] = e
                        n_dyn += 1
            # Exact blocked intervals of every status-changing edge.
            n_bl = no_runs
            for d in range(n_dyn):
                bi = dyn_b[d]
                e = dyn_e[d]
                O = (forms[bi, 0], forms[bi, 1], forms[bi, 2], forms[bi, 3], forms[bi, 4], forms[bi, 5])
                H = (forms[bi, 6], forms[bi, 7], forms[bi, 8], forms[bi, 9], forms[bi, 10], forms[bi, 11])
                n_event += 1
                if periodic and phi_ - plo > min_piece and arc_events_free(
                    O, H, plo, phi_, cm, sm, ea[e, 0], ea[e, 1], eb[e, 0], eb[e, 1], en[e, 0], en[e, 1], ec[e], min_piece, tl[_ROUNDING]
                ):
                    # No event: the status at mid-piece holds throughout.
                    ox, oy = _at(periodic, O, mid, cm, sm)
                    hx, hy = _at(periodic, H, mid, cm, sm)
                    if segment_blocks(ox, oy, hx, hy, ea[e, 0], ea[e, 1], eb[e, 0], eb[e, 1], tl[_RAY_PARAM], tl[_COLLINEAR]):
                        bl[0, n_bl] = plo
                        bl[1, n_bl] = phi_
                        n_bl += 1
                    continue
                n_bl = _blocked_runs(
                    periodic, O, H, plo, phi_, (cm, sm), ea[e, 0], ea[e, 1], eb[e, 0], eb[e, 1], en[e, 0], en[e, 1], ec[e], tl, scr, bl, n_bl
                )
            # The piece minus the union of the blocked intervals.
            w = 0
            for s in range(n_bl):
                l, h = max(bl[0, s], plo), min(bl[1, s], phi_)
                if h > l:
                    bl[0, w] = l
                    bl[1, w] = h
                    w += 1
            n_bl = w
            _sort_pairs(bl, n_bl)
            cur = plo
            s = 0
            while True:
                if s < n_bl:
                    end = bl[0, s]
                else:
                    end = phi_
                if end - cur > min_piece:
                    if n_out > 0 and o_row[n_out - 1] == p and cur - o_hi[n_out - 1] <= 10 * min_piece:
                        # Touches the part kept before it (the previous sub-piece's end): one interval.
                        o_hi[n_out - 1] = max(o_hi[n_out - 1], end)
                    elif n_out >= out_cap:
                        full = True
                        break
                    else:
                        o_row[n_out] = p
                        o_lo[n_out] = cur
                        o_hi[n_out] = end
                        n_out += 1
                if s >= n_bl:
                    break
                # One union run: intervals whose lo does not exceed the running max of hi.
                run_hi = bl[1, s]
                s += 1
                while s < n_bl and not (bl[0, s] > run_hi):
                    run_hi = max(run_hi, bl[1, s])
                    s += 1
                cur = max(run_hi, end)
            if full:
                break
        if full:
            n_out, n_cand, n_event, n_sub_all = n_out0, n_cand0, n_event0, n_sub0
            return o_row[:n_out], o_lo[:n_out], o_hi[:n_out], n_cand, n_event, n_sub_all, p
    return o_row[:n_out], o_lo[:n_out], o_hi[:n_out], n_cand, n_event, n_sub_all, m


@njit(**_JIT)
def _sort_pairs(x, n):
    """Sort the first n columns of x (rows: lo, hi) by lo in place (Shell sort:
    pieces hold few intervals, and numba compiles its generic sorts slowly)."""
    gap = 1
    while gap < n // 3:
        gap = 3 * gap + 1
    while gap >= 1:
        for s in range(gap, n):
            v = x[0, s]
            vh = x[1, s]
            t = s
            while t >= gap and x[0, t - gap] > v:
                x[0, t] = x[0, t - gap]
                x[1, t] = x[1, t - gap]
                t -= gap
            x[0, t] = v
            x[1, t] = vh
        gap //= 3


# ----------------------------------------------------------------------
# three or more readings: ray casting of candidate poses
@njit(**_JIT)
def ray_first_hits(o, d, reach, pad, ray_param, a, b, gx0, gy0, inv, nx, ny, start, items):
    """Nearest wall along each ray (o[r], unit d[r]) up to ``reach[r]``: (distance, edge), (inf, -1) if none.

    A wall is hit at distance t > 0 where the ray's line crosses its segment
    (within ``ray_param`` of its length at the ends).  Only the grid cells
    along the ray to ``reach`` (grown by ``pad``) are looked at: a wall that
    the ray meets there is listed in the cell of the meeting point.
    """
    n = len(o)
    dist = np.full(n, np.inf)
    first = np.full(n, -1, dtype=np.int64)
    seen = np.full(len(a), -1, dtype=np.int64)
    for r in range(n):
        ox, oy = o[r, 0], o[r, 1]
        dx, dy = d[r, 0], d[r, 1]
        fx, fy = ox + dx * reach[r], oy + dy * reach[r]
        best = np.inf
        best_e = -1
        for iy in range(_cell(min(oy, fy) - pad, gy0, inv, ny), _cell(max(oy, fy) + pad, gy0, inv, ny) + 1):
            ix0, ix1 = _row_cells(ox, oy, fx, fy, pad, iy, gx0, gy0, inv, nx, ny)
            for ix in range(ix0, ix1 + 1):
                c = iy * nx + ix
                for s in range(start[c], start[c + 1]):
                    e = items[s]
                    if seen[e] == r:
                        continue
                    seen[e] = r
                    ex, ey = b[e, 0] - a[e, 0], b[e, 1] - a[e, 1]
                    den = dx * ey - dy * ex
                    if den == 0:
                        continue
                    wx, wy = a[e, 0] - ox, a[e, 1] - oy
                    t = (wx * ey - wy * ex) / den
                    u = (wx * dy - wy * dx) / den
                    if t > 0 and u >= -ray_param and u <= 1 + ray_param and t < best:
                        best = t
                        best_e = e
        dist[r] = best
        first[r] = best_e
    return dist, first


# ----------------------------------------------------------------------
# three or more readings: edges near the hit paths
@njit(**_JIT)
def hit_path_edges(periodic, geo, lo, hi, gx, gy, margin, a, b, gx0, gy0, inv, nx, ny, start, items):
    """(piece, edge) pairs whose bounding boxes meet: the hit path's (grown by margin) and the edge's.

    The hit path of beam k (body-frame hit point (gx, gy)) over each piece;
    its axis-aligned box is exact (ends and the angles where a coordinate is
    extreme, as in :func:`rangeloc.hazmat.trig.form_extent`).  Boxes meet
    inclusively, as in an STR-tree query.  Sorted by piece, then edge.
    """
    m = len(lo)
    seen = np.full(len(a), -1, dtype=np.int64)
    o_p = np.empty(4 * m + 16, dtype=np.int64)
    o_e = np.empty(4 * m + 16, dtype=np.int64)
    cnt = 0
    ts = np.empty(6)
    for p in range(m):
        O, H = _beam_forms(periodic, geo, p, 0.0, 0.0, gx, gy)
        plo, phi_ = lo[p], hi[p]
        if periodic:
            ts[0], ts[1] = plo, phi_
            q = 2
            for axis in range(2):
                ang = math.atan2(H[4 + axis], H[2 + axis])
                for shift in (0.0, PI):
                    t = plo + _pmod(ang + shift - plo, TWO_PI)
                    ts[q] = t if t <= phi_ else plo
                    q += 1
            x0 = y0 = np.inf
            x1 = y1 = -np.inf
            for q in range(6):
                c, sn = math.cos(ts[q]), math.sin(ts[q])
                x = H[0] + c * H[2] + sn * H[4]
                y = H[1] + c * H[3] + sn * H[5]
                x0, x1, y0, y1 = min(x0, x), max(x1, x), min(y0, y), max(y1, y)
        else:
            xa, ya = H[0] + H[2] * plo, H[1] + H[3] * plo
            xb, yb = H[0] + H[2] * phi_, H[1] + H[3] * phi_
            x0, x1, y0, y1 = min(xa, xb), max(xa, xb), min(ya, yb), max(ya, yb)
        x0, x1, y0, y1 = x0 - margin, x1 + margin, y0 - margin, y1 + margin
        first = cnt
        for iy in range(_cell(y0, gy0, inv, ny), _cell(y1, gy0, inv, ny) + 1):
            for ix in range(_cell(x0, gx0, inv, nx), _cell(x1, gx0, inv, nx) + 1):
                c_ = iy * nx + ix
                for s in range(start[c_], start[c_ + 1]):
                    e = items[s]
                    if seen[e] == p:
                        continue
                    seen[e] = p
                    if max(a[e, 0], b[e, 0]) < x0 or min(a[e, 0], b[e, 0]) > x1 or max(a[e, 1], b[e, 1]) < y0 or min(a[e, 1], b[e, 1]) > y1:
                        continue
                    if cnt >= len(o_p):
                        o_p = _grow(o_p, cnt)
                        o_e = _grow(o_e, cnt)
                    o_p[cnt] = p
                    o_e[cnt] = e
                    cnt += 1
        _sort_small_int(o_e, first, cnt)
    return o_p[:cnt], o_e[:cnt]


# ----------------------------------------------------------------------
# Python side
class EdgeGrid:
    """A uniform grid over a workspace's edges (see :func:`build_grid`).

    ``args`` is the tuple (x0, y0, inv_cell, nx, ny, start, items) that the
    kernels take.
    """

    #: Cells per edge, about: the grid has ``CELLS_PER_EDGE * n_edges`` cells.
    CELLS_PER_EDGE = 1.0
    #: Cells per side of the blocks that the pair search culls first.
    BLOCK = 8

    def __init__(self, a: np.ndarray, b: np.ndarray):
        lo = np.minimum(a, b).min(axis=0)
        hi = np.maximum(a, b).max(axis=0)
        w, h = max(float(hi[0] - lo[0]), 1e-12), max(float(hi[1] - lo[1]), 1e-12)
        cell = math.sqrt(w * h / max(1.0, self.CELLS_PER_EDGE * len(a)))
        cell = max(cell, 1e-9 * max(w, h))
        nx = max(1, min(4096, int(math.ceil(w / cell))))
        ny = max(1, min(4096, int(math.ceil(h / cell))))
        cell = max(w / nx, h / ny)
        inv = 1.0 / cell
        start, items, cbox = build_grid(a, b, float(lo[0]), float(lo[1]), inv, nx, ny)
        self.args = (float(lo[0]), float(lo[1]), inv, nx, ny, start, items)
        #: Per cell, the bounding box of its edges, (nx * ny, 4): x min, x max, y min, y max.
        self.cell_boxes = cbox
        # The same per block of BLOCK x BLOCK cells.
        B = self.BLOCK
        nbx, nby = -(-nx // B), -(-ny // B)
        full = np.empty((nby * B, nbx * B, 4))
        full[..., 0::2] = np.inf
        full[..., 1::2] = -np.inf
        full[:ny, :nx] = cbox.reshape(ny, nx, 4)
        blocks = full.reshape(nby, B, nbx, B, 4)
        bbox = np.empty((nby, nbx, 4))
        bbox[..., 0] = blocks[..., 0].min(axis=(1, 3))
        bbox[..., 1] = blocks[..., 1].max(axis=(1, 3))
        bbox[..., 2] = blocks[..., 2].min(axis=(1, 3))
        bbox[..., 3] = blocks[..., 3].max(axis=(1, 3))
        #: Per block, the bounding box of its edges, (nbx * nby, 4); ``blocks_x`` blocks per row.
        self.block_boxes = np.ascontiguousarray(bbox.reshape(-1, 4))
        self.blocks_x = nbx


_GRIDS: "weakref.WeakKeyDictionary" = None  # type: ignore[assignment]


def edge_grid(ws) -> EdgeGrid:
    """The workspace's edge grid, built on first use and kept as long as the workspace."""
    global _GRIDS
    import weakref

    if _GRIDS is None:
        _GRIDS = weakref.WeakKeyDictionary()
    grid = _GRIDS.get(ws)
    if grid is None:
        grid = EdgeGrid(ws.a, ws.b)
        _GRIDS[ws] = grid
    return grid
