"""The numpy implementations that the compiled kernels replaced, kept as an independent cross-check.

These are the solver's row-by-row stages as they were written before
the compiled kernels of ``rangeloc.hazmat`` (vectorised over rows, one numpy pass per step),
copied here unchanged except for imports.  ``tests/test_kernels.py`` compares
the kernels against them, and against plainer references still (companion
matrix eigenvalues, brute force over every edge).
"""

from __future__ import annotations

import numpy as np

from rangeloc import tolerance as tol
from rangeloc.hazmat.intervals import IntervalSet, breakpoints, midpoints, runs
from rangeloc.hazmat.trig import cross2, dot2, eval_linear, linear_roots
from rangeloc.traits import perp

TWO_PI = 2.0 * np.pi


def eval_quadratic(coef: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Evaluate degree-2 polynomials (n, 5) at theta (n,) or (n, m)."""
    if theta.ndim == 2:
        coef = coef[:, None, :]
    return (
        coef[..., 0]
        + coef[..., 1] * np.cos(theta)
        + coef[..., 2] * np.sin(theta)
        + coef[..., 3] * np.cos(2 * theta)
        + coef[..., 4] * np.sin(2 * theta)
    )


def quadratic_roots(coef: np.ndarray) -> np.ndarray:
    """Real roots of degree-2 trigonometric polynomials, shape (n, 4), NaN-padded.

    With z = exp(i t), ``z**2 f(t)`` is a quartic in z whose roots on the unit
    circle are the real roots t = arg z.  The quartic's roots are the
    eigenvalues of its companion matrix (batched LAPACK); rows whose degree-2
    part vanishes are solved as degree 1.  Accepted roots are polished by
    Newton steps on f itself.
    """
    coef = np.asarray(coef, dtype=float)
    n = len(coef)
    out = np.full((n, 4), np.nan)
    if n == 0:
        return out
    scale = np.max(np.abs(coef), axis=1)
    lead = np.hypot(coef[:, 3], coef[:, 4])
    quartic = lead > 1e-13 * scale
    lin = ~quartic & (scale > 0)
    if lin.any():
        out[lin, :2] = linear_roots(coef[lin][:, [1, 2, 0]])
    if quartic.any():
        k = coef[quartic]
        k0, kc1, ks1, kc2, ks2 = k.T
        # z^4, z^3, z^2, z^1, z^0 coefficients of z^2 f.
        c4 = 0.5 * (kc2 - 1j * ks2)
        c3 = 0.5 * (kc1 - 1j * ks1)
        c2 = k0.astype(complex)
        c1 = 0.5 * (kc1 + 1j * ks1)
        c0 = 0.5 * (kc2 + 1j * ks2)
        m = len(k)
        comp = np.zeros((m, 4, 4), dtype=complex)
        comp[:, 1, 0] = 1.0
        comp[:, 2, 1] = 1.0
        comp[:, 3, 2] = 1.0
        comp[:, 0, 3] = -c0 / c4
        comp[:, 1, 3] = -c1 / c4
        comp[:, 2, 3] = -c2 / c4
        comp[:, 3, 3] = -c3 / c4
        z = np.linalg.eigvals(comp)
        on_circle = np.abs(np.abs(z) - 1.0) < tol.ROOT_ACCEPT
        theta = np.where(on_circle, np.mod(np.angle(z), TWO_PI), np.nan)
        out[quartic] = polish_quadratic(k, theta)
    return out


def polish_quadratic(coef: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Newton steps on degree-2 trig polynomials at candidate roots (n, m)."""
    kc1, ks1, kc2, ks2 = (coef[:, None, i] for i in range(1, 5))
    scale = np.max(np.abs(coef), axis=1)[:, None]
    for _ in range(tol.ROOT_POLISH_STEPS):
        f = eval_quadratic(coef, np.nan_to_num(theta))
        df = -kc1 * np.sin(theta) + ks1 * np.cos(theta) - 2 * kc2 * np.sin(2 * theta) + 2 * ks2 * np.cos(2 * theta)
        # At a near-double root the derivative vanishes: stay put rather than jump away.
        with np.errstate(invalid="ignore", divide="ignore"):
            step = np.where(np.abs(df) > 1e-8 * scale, f / df, 0.0)
        step = np.clip(step, -1e-3, 1e-3)
        theta = theta - step
    return np.mod(theta, TWO_PI)


def isolate_quadratic_roots(coef: np.ndarray, lo: np.ndarray, hi: np.ndarray, width: int = 4) -> np.ndarray:
    """Sign-changing roots of degree-2 trig polynomials inside (lo, hi), (n, width).

    Root isolation with proofs instead of samples: an interval [m - h, m + h] is
    root-free when |f(m)| > L1 h (L1 bounds |f'|), and f is monotone on it when
    |f'(m)| > L2 h (L2 bounds |f''|); a monotone interval holds one root exactly
    when f changes sign across it, which safeguarded Newton steps then find to
    rounding accuracy.  Undecided intervals are halved.  Roots of even
    multiplicity (tangencies) change no sign; they are returned only when an
    interval stays undecided down to ``tolerance.MIN_PIECE``, as a candidate
    break point (harmless, see :mod:`rangeloc.tolerance`).
    """
    coef = np.asarray(coef, dtype=float)
    n = len(coef)
    out = np.full((n, width), np.nan)
    if n == 0:
        return out
    a1 = np.abs(coef[:, 1]) + np.abs(coef[:, 2])
    a2 = np.abs(coef[:, 3]) + np.abs(coef[:, 4])
    L1 = a1 + 2 * a2
    L2 = a1 + 4 * a2
    row = np.arange(n)
    a, b = lo.astype(float).copy(), hi.astype(float).copy()
    found_row, found_a, found_b, cand_row, cand_t = [], [], [], [], []
    for _ in range(60):
        if len(row) == 0:
            break
        m = 0.5 * (a + b)
        h = 0.5 * (b - a)
        k = coef[row]
        fm = eval_quadratic(k, m)
        free = np.abs(fm) > L1[row] * h
        dfm = _d_quadratic(k, m)
        mono = ~free & (np.abs(dfm) > L2[row] * h)
        if mono.any():
            fa = eval_quadratic(k[mono], a[mono])
            fb = eval_quadratic(k[mono], b[mono])
            noise = 8e-16 * np.abs(k[mono]).sum(axis=1)
            # A root within rounding of an end point is that end point: no search needed.
            at_a = np.abs(fa) <= noise
            at_b = ~at_a & (np.abs(fb) <= noise)
            sc = ~at_a & ~at_b & ((fa < 0) != (fb < 0))
            found_row.append(row[mono][sc])
            found_a.append(a[mono][sc])
            found_b.append(b[mono][sc])
            cand_row += [row[mono][at_a], row[mono][at_b]]
            cand_t += [a[mono][at_a], b[mono][at_b]]
        rest = ~free & ~mono
        tiny = rest & (h < tol.MIN_PIECE)
        if tiny.any():
            cand_row.append(row[tiny])
            cand_t.append(m[tiny])
        split = rest & ~tiny
        row = np.concatenate([row[split], row[split]])
        a, b = np.concatenate([a[split], m[split]]), np.concatenate([m[split], b[split]])
    if row.size:  # depth exhausted: keep the midpoints as candidates
        cand_row.append(row)
        cand_t.append(0.5 * (a + b))
    rows = np.concatenate(found_row + cand_row) if (found_row or cand_row) else np.zeros(0, dtype=np.int64)
    if len(rows) == 0:
        return out
    fr = np.concatenate(found_row) if found_row else np.zeros(0, dtype=np.int64)
    roots = _bracketed_newton(coef[fr], np.concatenate(found_a) if found_a else np.zeros(0), np.concatenate(found_b) if found_b else np.zeros(0))
    vals = np.concatenate([roots] + cand_t)
    order = np.lexsort((vals, rows))
    rows, vals = rows[order], vals[order]
    first = np.concatenate([[True], rows[1:] != rows[:-1]])
    start = np.maximum.accumulate(np.where(first, np.arange(len(rows)), 0))
    rank = np.arange(len(rows)) - start
    ok = rank < width
    out[rows[ok], rank[ok]] = vals[ok]
    return out


def _d_quadratic(k: np.ndarray, t: np.ndarray) -> np.ndarray:
    return -k[:, 1] * np.sin(t) + k[:, 2] * np.cos(t) - 2 * k[:, 3] * np.sin(2 * t) + 2 * k[:, 4] * np.cos(2 * t)


def _bracketed_newton(k: np.ndarray, a: np.ndarray, b: np.ndarray, steps: int = 60) -> np.ndarray:
    """The root of monotone f in [a, b] with f(a), f(b) of opposite signs.

    Newton steps, replaced by bisection whenever a step leaves the bracket;
    rows leave the iteration as soon as they have converged.
    """
    a, b = a.copy(), b.copy()
    fa = eval_quadratic(k, a)
    # |f| below its rounding noise: nothing more to gain.
    noise = 8e-16 * np.abs(k).sum(axis=1)
    x = 0.5 * (a + b)
    out = x.copy()
    act = np.arange(len(a))
    for _ in range(steps):
        if len(act) == 0:
            break
        kk = k[act]
        xa = x[act]
        fx = eval_quadratic(kk, xa)
        right = (fx <= 0) == (fa[act] <= 0)  # the root lies right of x
        aa = np.where(right, xa, a[act])
        bb = np.where(right, b[act], xa)
        a[act], b[act] = aa, bb
        fa[act] = np.where(right, fx, fa[act])
        dfx = _d_quadratic(kk, xa)
        with np.errstate(divide="ignore", invalid="ignore"):
            nx = xa - fx / dfx
        bad = ~np.isfinite(nx) | (nx < aa) | (nx > bb)
        nx = np.where(bad, 0.5 * (aa + bb), nx)
        eps = 4e-16 * (1.0 + np.abs(xa))
        at_root = np.abs(fx) <= noise[act]
        done = (np.abs(nx - xa) <= eps) | at_root | (bb - aa <= eps)
        nx = np.where(at_root, xa, nx)
        x[act] = nx
        out[act] = nx
        act = act[~done]
    return out


def cross_forms(f: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Degree-2 coefficients of ``cross(F(theta), G(theta))`` for trig forms (n, 3, 2)."""
    c1, u1, v1 = f[:, 0], f[:, 1], f[:, 2]
    c2, u2, v2 = g[:, 0], g[:, 1], g[:, 2]
    uu = cross2(u1, u2)
    vv = cross2(v1, v2)
    k0 = cross2(c1, c2) + 0.5 * (uu + vv)
    kc1 = cross2(c1, u2) + cross2(u1, c2)
    ks1 = cross2(c1, v2) + cross2(v1, c2)
    kc2 = 0.5 * (uu - vv)
    ks2 = 0.5 * (cross2(u1, v2) + cross2(v1, u2))
    return np.stack([k0, kc1, ks1, kc2, ks2], axis=-1)


def linear_extent(coef: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact (min, max) of ``a cos + b sin + c`` over [lo, hi], row by row."""
    phi = np.arctan2(coef[:, 1], coef[:, 0])
    cand = [lo, hi]
    for shift in (0.0, np.pi):
        t = lo + np.mod(phi + shift - lo, TWO_PI)
        cand.append(np.where(t <= hi, t, lo))
    vals = eval_linear(coef, np.stack(cand, axis=1))
    return vals.min(axis=1), vals.max(axis=1)


def subtract_union(base_group: np.ndarray, base_lo: np.ndarray, base_hi: np.ndarray, blocked: IntervalSet) -> IntervalSet:
    """Per group: the single base interval minus the union of its blocked intervals.

    ``base_*`` are indexed by group id (one interval per group, arrays of
    length n_groups; ``base_group`` is ``arange``).  Blocked intervals may
    overlap and lie anywhere; they are clipped to their base interval.
    """
    n = len(base_lo)
    if n == 0:
        return IntervalSet.empty()
    span = float(np.max(base_hi - base_lo)) + 4 * np.pi + 1.0
    origin = base_lo  # shift each group to its own window
    off = np.arange(n) * span
    if len(blocked):
        g = blocked.group
        blo = np.maximum(blocked.lo, base_lo[g]) - origin[g] + off[g]
        bhi = np.minimum(blocked.hi, base_hi[g]) - origin[g] + off[g]
        ok = bhi > blo
        blo, bhi, g = blo[ok], bhi[ok], g[ok]
        order = np.argsort(blo, kind="stable")
        blo, bhi, g = blo[order], bhi[order], g[order]
        # Union of overlapping intervals: a new run starts where lo exceeds every earlier hi.
        cummax = np.maximum.accumulate(bhi) if len(bhi) else bhi
        new = np.concatenate([[True], blo[1:] > cummax[:-1]]) if len(blo) else np.zeros(0, bool)
        run_id = np.cumsum(new) - 1
        ulo = blo[new]
        uhi = np.zeros(len(ulo))
        np.maximum.at(uhi, run_id, bhi) if len(ulo) else None
        uhi = np.maximum(uhi, ulo)
    else:
        ulo = uhi = np.zeros(0)
    blo_all = off  # base lo shifted
    bhi_all = base_hi - origin + off
    starts = np.sort(np.concatenate([blo_all, uhi]))
    ends = np.sort(np.concatenate([ulo, bhi_all]))
    keep = (ends - starts) > tol.MIN_PIECE
    starts, ends = starts[keep], ends[keep]
    grp = np.floor((starts + 0.5 * (ends - starts)) / span).astype(np.int64)
    grp = np.clip(grp, 0, n - 1)
    lo = starts - off[grp] + origin[grp]
    hi = ends - off[grp] + origin[grp]
    return IntervalSet(base_group[grp], lo, hi)


def wrap_circle(s: IntervalSet, period: float = 2 * np.pi) -> IntervalSet:
    """Join, in each group, a run ending at ``period`` with one starting at 0.

    Input intervals lie in [0, period]; the joined interval becomes
    [lo_last, period + hi_first], so that lo < hi <= lo + period holds.
    """
    if len(s) == 0:
        return s
    g, lo, hi = s.group, s.lo, s.hi
    first = np.concatenate([[True], g[1:] != g[:-1]])
    last = np.concatenate([g[1:] != g[:-1], [True]])
    eps = tol.MIN_PIECE * 10
    starts0 = first & (lo <= eps)
    ends_p = last & (hi >= period - eps)
    # Group has both a run starting at 0 and a (different) run ending at period.
    first_idx = np.flatnonzero(first)
    last_idx = np.flatnonzero(last)
    join = starts0[first_idx] & ends_p[last_idx] & (first_idx != last_idx)
    lo = lo.copy()
    hi = hi.copy()
    keep = np.ones(len(g), dtype=bool)
    fi = first_idx[join]
    li = last_idx[join]
    hi[li] = period + hi[fi]
    keep[fi] = False
    # A single run covering the whole circle is [0, period].
    out = IntervalSet(g[keep], lo[keep], hi[keep])
    order = np.lexsort((out.lo, out.group))
    return out.take(order)


def segments_block(o: np.ndarray, h: np.ndarray, q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Whether the open segment (o, h) meets the closed segment [q1, q2], row by row.

    The open ends absorb rounding: an intersection within ``RAY_PARAM`` (relative)
    of o or h does not count, so a ray's own wall, and walls meeting it at the hit
    point, never block it.
    """
    d = h - o
    e = q2 - q1
    denom = cross2(d, e)
    w = q1 - o
    with np.errstate(divide="ignore", invalid="ignore"):
        u = cross2(w, e) / denom  # along (o, h)
        s = cross2(w, d) / denom  # along [q1, q2]
    slack = tol.RAY_PARAM
    crossing = (denom != 0) & (u > slack) & (u < 1 - slack) & (s >= -slack) & (s <= 1 + slack)
    # Collinear overlap: the blocker lies on the ray's line and overlaps its interior.
    dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
    coll = np.abs(cross2(w, d)) <= 1e-12 * np.sqrt(dd) * (np.hypot(*w.T) + np.sqrt(dd))
    coll &= np.abs(denom) <= 1e-12 * np.sqrt(dd) * np.hypot(*e.T)
    if coll.any():
        t1 = np.einsum("ij,ij->i", w, d) / dd
        t2 = np.einsum("ij,ij->i", q2 - o, d) / dd
        lo = np.minimum(t1, t2)
        hi = np.maximum(t1, t2)
        crossing |= coll & (hi > slack) & (lo < 1 - slack)
    return crossing


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points p to segments [a, b], all (n, 2)."""
    e = b - a
    ee = np.maximum(dot2(e, e), 1e-300)
    t = np.clip(dot2(p - a, e) / ee, 0.0, 1.0)
    q = a + t[:, None] * e
    return np.hypot(*(p - q).T)


def segments_intersect(a1, b1, a2, b2) -> np.ndarray:
    """Whether closed segments [a1, b1] and [a2, b2] meet (non-collinear test, touching counts)."""
    d1 = cross2(b2 - a2, a1 - a2)
    d2 = cross2(b2 - a2, b1 - a2)
    d3 = cross2(b1 - a1, a2 - a1)
    d4 = cross2(b1 - a1, b2 - a1)
    return (d1 * d2 <= 0) & (d3 * d4 <= 0) & ~((d1 == 0) & (d2 == 0))


def segment_distance(a1, b1, a2, b2) -> np.ndarray:
    """Smallest distance between segments [a1, b1] and [a2, b2], row by row."""
    d = np.minimum.reduce(
        [
            point_segment_distance(a1, a2, b2),
            point_segment_distance(b1, a2, b2),
            point_segment_distance(a2, a1, b1),
            point_segment_distance(b2, a1, b1),
        ]
    )
    return np.where(segments_intersect(a1, b1, a2, b2), 0.0, d)


def segment_max_distance(a1, b1, a2, b2) -> np.ndarray:
    """Largest distance between points of two segments (attained at end points)."""
    return np.maximum.reduce(
        [np.hypot(*(p - q).T) for p in (a1, b1) for q in (a2, b2)]
    )


# ----------------------------------------------------------------------
# traits: event parameters (formerly ArcFamily.events / SegmentFamily.events)
def _point_minus(q: np.ndarray, form: np.ndarray) -> np.ndarray:
    """Trig form of q - F(theta) for fixed points q (n, 2)."""
    out = -form
    out[:, 0] = q - form[:, 0]
    return out


def _line_value(form: np.ndarray, n: np.ndarray, c: np.ndarray) -> np.ndarray:
    from rangeloc.hazmat.trig import dot_form

    coef = dot_form(form, n)
    coef[:, 2] -= c
    return coef


def arc_events(fam, rows, k: int, a: np.ndarray, b: np.ndarray, n: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Parameters where the blocking status of segment [a, b] (line n.x = c) may change (arcs)."""
    O = fam.origin_form(rows, k)
    H = fam.hit_form(rows, k)
    ray = H - O
    lo, hi = fam.lo[rows], fam.hi[rows]
    lin = np.concatenate([linear_roots(_line_value(O, n, c)), linear_roots(_line_value(H, n, c))], axis=1)
    lin = lo[:, None] + np.mod(lin - lo[:, None], TWO_PI)
    roots = [
        isolate_quadratic_roots(cross_forms(ray, _point_minus(a, O)), lo, hi),
        isolate_quadratic_roots(cross_forms(ray, _point_minus(b, O)), lo, hi),
        lin,
    ]
    return np.concatenate(roots, axis=1)


def segment_events(fam, rows, k: int, a: np.ndarray, b: np.ndarray, n: np.ndarray, c: np.ndarray) -> np.ndarray:
    """The same for segment pieces (linear in s)."""
    O0 = fam.origin0(rows, k)
    H0 = fam.hit0(rows, k)
    tau = fam.tau[rows]
    ray = H0 - O0
    with np.errstate(divide="ignore", invalid="ignore"):
        den = cross2(ray, tau)
        ra = cross2(ray, a - O0) / den
        rb = cross2(ray, b - O0) / den
        nt = dot2(n, tau)
        ro = (c - dot2(n, O0)) / nt
        rh = (c - dot2(n, H0)) / nt
    r = np.stack([ra, rb, ro, rh], axis=1)
    return np.where(np.isfinite(r), r, np.nan)


def blocked_runs(ws, fam, k: int, pc: np.ndarray, ed: np.ndarray) -> IntervalSet:
    """Exact intervals of pieces ``pc`` where edge ``ed`` blocks beam k (the solver's former ``_blocked_runs``)."""
    events = arc_events if fam.periodic else segment_events
    ev = events(fam, pc, k, ws.a[ed], ws.b[ed], ws.normals[ed], ws.offsets[ed])
    bp = breakpoints(fam.lo[pc], fam.hi[pc], ev)
    real = (bp[:, 1:] - bp[:, :-1]) > tol.MIN_PIECE
    r_idx, c_idx = np.nonzero(real)
    mid = 0.5 * (bp[r_idx, c_idx] + bp[r_idx, c_idx + 1])
    O, H = fam.points(pc[r_idx], k, mid[:, None])
    blocked = np.zeros(real.shape, dtype=bool)
    blocked[r_idx, c_idx] = segments_block(O[:, 0], H[:, 0], ws.a[ed[r_idx]], ws.b[ed[r_idx]])
    return runs(bp, blocked, rows=pc)


def arc_stage1(ws, i, j, g, phi, k1, k2, touch=None):
    """The solver's former numpy ``_arc_stage1``: six degree-1 conditions, midpoints, runs, circle wrap;
    with ``touch``, also the single headings where conditions touch end to end (as the kernel since)."""
    import math

    from rangeloc.hazmat.trig import dot_form
    from rangeloc.traits import pair_ellipse

    g1, g2 = g[k1], g[k2]
    center, u, v = pair_ellipse(ws.normals[i], ws.offsets[i], ws.normals[j], ws.offsets[j], g1, g2)
    P = np.stack([center, u, v], axis=1)
    conds = []
    for edge, gk, phik in ((i, g1, phi[k1]), (j, g2, phi[k2])):
        H = P.copy()
        H[:, 1] += gk
        H[:, 2] += perp(gk)
        t = dot_form(H, ws.directions[edge])
        t[:, 2] -= np.einsum("ij,ij->i", ws.directions[edge], ws.a[edge])
        conds.append(t)
        upper = -t
        upper[:, 2] += ws.lengths[edge]
        conds.append(upper)
        n = ws.normals[edge]
        e = np.array([math.cos(phik), math.sin(phik)])
        conds.append(np.column_stack([-(n @ e), -(n @ perp(e)), np.zeros(len(edge))]))
    coef = np.stack(conds, axis=1)
    n_rows = len(i)
    roots = linear_roots(coef.reshape(-1, 3)).reshape(n_rows, -1)
    lo = np.zeros(n_rows)
    hi = np.full(n_rows, TWO_PI)
    bp = breakpoints(lo, hi, roots)
    mid = midpoints(bp)
    val = coef[:, None, :, 0] * np.cos(mid)[:, :, None] + coef[:, None, :, 1] * np.sin(mid)[:, :, None] + coef[:, None, :, 2]
    keep = np.all(val >= 0, axis=2)
    sets = wrap_circle(runs(bp, keep))
    if touch is not None:
        sets = _with_touching_points(coef, roots, sets, touch)
    r = sets.group
    return dict(i=i[r], j=j[r], center=center[r], u=u[r], v=v[r], lo=sets.lo, hi=sets.hi)


def _with_touching_points(coef: np.ndarray, roots: np.ndarray, sets: IntervalSet, touch: float) -> IntervalSet:
    """Single headings where all six conditions hold (the facing ones strictly) within ``touch``
    of their scale, at an end of an on-edge condition's range, outside every run: written
    independently of the kernel's touch_points (every root tried, plain loops)."""
    eps = 10 * tol.MIN_PIECE
    strict = np.array([False, False, True, False, False, True])
    group, lo, hi = list(sets.group), list(sets.lo), list(sets.hi)
    runs_of: dict[int, list[tuple[float, float]]] = {}
    for g, a, b in zip(sets.group.tolist(), sets.lo.tolist(), sets.hi.tolist()):
        runs_of.setdefault(g, []).append((a, b))
    for r in range(len(coef)):
        runs_r = runs_of.get(r, [])
        found: list[float] = []
        for q in (0, 1, 3, 4):
            for th in roots[r, 2 * q : 2 * q + 2]:
                if not np.isfinite(th):
                    continue
                val = coef[r, :, 0] * np.cos(th) + coef[r, :, 1] * np.sin(th) + coef[r, :, 2]
                scale = touch * np.abs(coef[r]).sum(axis=1)
                if not np.all(np.where(strict, val > scale, val >= -scale)):
                    continue
                if any(a - eps <= th + turn <= b + eps for a, b in runs_r for turn in (-TWO_PI, 0.0, TWO_PI)):
                    continue
                if any(abs((th - f + np.pi) % TWO_PI - np.pi) <= eps for f in found):
                    continue
                found.append(float(th))
        group += [r] * len(found)
        lo += found
        hi += found
    order = np.lexsort((np.asarray(lo), np.asarray(group)))
    return IntervalSet(np.asarray(group, dtype=np.int64)[order], np.asarray(lo)[order], np.asarray(hi)[order])


def candidate_pairs(ws, D: float):
    """The solver's former ``_candidate_pairs``: STR-tree boxes grown by D, exact distance range."""
    import shapely

    a, b = ws.a, ws.b
    lo = np.minimum(a, b) - D
    hi = np.maximum(a, b) + D
    boxes = shapely.box(lo[:, 0], lo[:, 1], hi[:, 0], hi[:, 1])
    i, j = ws.edge_tree.query(boxes)
    slack = 1e-9 * max(D, 1.0)
    ok = segment_max_distance(a[i], b[i], a[j], b[j]) >= D - slack
    i, j = i[ok], j[ok]
    ok = segment_distance(a[i], b[i], a[j], b[j]) <= D + slack
    return i[ok].astype(np.int64), j[ok].astype(np.int64)


def segment_stage1(ws, i, j, g, phi, k1, k2):
    """The solver's former numpy ``_segment_stage1``: headings of parallel pairs, slide ranges, facing."""
    TWO_PI = 2 * np.pi
    ni, nj = ws.normals[i], ws.normals[j]
    g1, g2 = g[k1], g[k2]
    w = g2 - g1
    # Line j measured with edge i's normal (they agree within rounding): n_i . x = n_i . m_j.
    coef = np.column_stack([ni @ w, ni @ perp(w), ws.offsets[i] - np.einsum("ij,ij->i", ni, ws.midpoints[j])])
    roots = linear_roots(coef)
    # A tangent root comes back twice: keep one copy.
    dup = np.abs(np.angle(np.exp(1j * (roots[:, 0] - roots[:, 1])))) < 1e-12
    roots[dup, 1] = np.nan
    rows, col = np.nonzero(np.isfinite(roots))
    th = roots[rows, col]
    i, j, ni, nj = i[rows], j[rows], ni[rows], nj[rows]
    c, s_ = np.cos(th), np.sin(th)

    def rot(w):
        return np.column_stack([c * w[0] - s_ * w[1], s_ * w[0] + c * w[1]])

    Rg1, Rg2 = rot(g1), rot(g2)
    rho = ws.offsets[i] - np.einsum("ij,ij->i", ni, Rg1)
    tau = ws.directions[i]
    # Origin of the slide parameter next to edge i (not at the foot of the world origin, which
    # for a map far from (0, 0) would make s large and its rounding coarse).
    p0 = rho[:, None] * ni + np.einsum("ij,ij->i", tau, ws.a[i])[:, None] * tau
    q1 = np.einsum("ij,ij->i", tau, p0 + Rg1 - ws.a[i])
    lo1, hi1 = -q1, ws.lengths[i] - q1
    kappa = np.einsum("ij,ij->i", ws.directions[j], tau)
    q2 = np.einsum("ij,ij->i", ws.directions[j], p0 + Rg2 - ws.a[j])
    e1 = np.column_stack([np.cos(th + phi[k1]), np.sin(th + phi[k1])])
    e2 = np.column_stack([np.cos(th + phi[k2]), np.sin(th + phi[k2])])
    r_a, r_b = (0.0 - q2) / kappa, (ws.lengths[j] - q2) / kappa
    lo = np.maximum(lo1, np.minimum(r_a, r_b))
    hi = np.minimum(hi1, np.maximum(r_a, r_b))
    f1, f2 = np.einsum("ij,ij->i", ni, e1), np.einsum("ij,ij->i", nj, e2)
    facing = (f1 < 0) & (f2 < 0)
    seg_min = tol.MIN_PIECE * max(ws.scale, 1.0)
    slack = tol.TOUCHING * (1.0 + ws.lengths[i] + ws.lengths[j])
    # Slide ranges touching end to end: one pose at their middle.
    touching = facing & ~(hi - lo > seg_min) & (hi - lo >= -slack)
    mid = 0.5 * (lo + hi)
    lo, hi = np.where(touching, mid, lo), np.where(touching, mid, hi)
    # A beam parallel to its wall (within the touching slack and the walls' direction
    # uncertainty) runs along the wall's line: single poses where that beam's hit is at an
    # end of its edge, if the other beam faces its wall.
    graze = tol.TOUCHING + ws.direction_error[i] + ws.direction_error[j]
    g1, g2 = np.abs(f1) <= graze, np.abs(f2) <= graze
    grazing = g1 | g2
    ok = ~grazing & ((facing & (hi - lo > seg_min)) | touching)
    rows_out = [(int(r), 0, float(lo[r]), float(hi[r])) for r in np.flatnonzero(ok)]
    rlo, rhi = np.minimum(r_a, r_b), np.maximum(r_a, r_b)
    for r in np.flatnonzero(grazing & (g1 | (f1 < 0)) & (g2 | (f2 < 0))):
        ends = ([lo1[r], hi1[r]] if g1[r] else []) + ([rlo[r], rhi[r]] if g2[r] else [])
        for k, sv in enumerate(ends):
            inside = lo1[r] - slack[r] <= sv <= hi1[r] + slack[r] and rlo[r] - slack[r] <= sv <= rhi[r] + slack[r]
            if inside and not any(abs(e - sv) <= slack[r] for e in ends[:k]):
                rows_out.append((int(r), 1 + k, float(sv), float(sv)))
    rows_out.sort(key=lambda t: (t[0], t[1]))
    sel = np.array([t[0] for t in rows_out], dtype=np.int64)
    lo_out = np.array([t[2] for t in rows_out])
    hi_out = np.array([t[3] for t in rows_out])
    return dict(i=i[sel], j=j[sel], p0=p0[sel].reshape(-1, 2), tau=tau[sel].reshape(-1, 2), theta=np.mod(th[sel], TWO_PI),
                lo=lo_out, hi=hi_out)


def split(fam, max_span: float):
    """Sub-pieces no longer than ``max_span`` radians (arcs; segments stay whole), and each one's parent piece.

    The blocking kernel cuts pieces the same way (same expressions) as it goes.
    """
    if not fam.periodic:
        return fam, np.arange(len(fam.lo))
    span = fam.hi - fam.lo
    count = np.maximum(1, np.ceil(span / max_span - 1e-12)).astype(np.int64)
    parent = np.repeat(np.arange(len(span)), count)
    first = np.cumsum(count) - count
    idx = np.arange(len(parent)) - first[parent]
    step = span[parent] / count[parent]
    lo = fam.lo[parent] + idx * step
    # The same expression for a piece's end and its successor's start, so they touch exactly.
    hi = np.where(idx == count[parent] - 1, fam.hi[parent], fam.lo[parent] + (idx + 1) * step)
    return fam.take(parent, lo, hi), parent


def merge_adjacent(s: IntervalSet) -> IntervalSet:
    """Join intervals of the same group that touch (gap <= 10 ``tolerance.MIN_PIECE``)."""
    if len(s) < 2:
        return s
    order = np.lexsort((s.lo, s.group))
    g, lo, hi = s.group[order], s.lo[order], s.hi[order]
    join = (g[1:] == g[:-1]) & (lo[1:] - hi[:-1] <= 10 * tol.MIN_PIECE)
    start = np.concatenate([[True], ~join])
    run = np.cumsum(start) - 1
    out_hi = np.full(int(run[-1]) + 1, -np.inf)
    np.maximum.at(out_hi, run, hi)
    return IntervalSet(g[start], lo[start], out_hi)


# ----------------------------------------------------------------------
# bounded noise: the witness search of the regions (the numpy version that
# rangeloc.hazmat.witnesses replaced; ray casting at every edge, free space by shapely)
def _read_poses(ws, rig, poses: np.ndarray) -> np.ndarray:
    """Readings (n, K) of poses (n, 3) at the nominal beam directions (inf: nothing hit)."""
    from rangeloc.hazmat.raycast import first_hits

    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    out = np.empty((len(poses), len(rig)))
    for k in range(len(rig)):
        ox = poses[:, 0] + c * rig.origins[k, 0] - s * rig.origins[k, 1]
        oy = poses[:, 1] + s * rig.origins[k, 0] + c * rig.origins[k, 1]
        t = poses[:, 2] + rig.angles[k]
        out[:, k], _ = first_hits(np.column_stack([ox, oy]), np.column_stack([np.cos(t), np.sin(t)]), ws.a, ws.b)
    return out


def origins_in_free_space(ws, rig, poses: np.ndarray) -> np.ndarray:
    """Whether every beam origin of each pose (n, 3) is in free space (shapely)."""
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    free = np.ones(len(poses), dtype=bool)
    for origin in dict.fromkeys(map(tuple, rig.origins.tolist())):
        free &= ws.contains(np.column_stack([poses[:, 0] + c * origin[0] - s * origin[1], poses[:, 1] + s * origin[0] + c * origin[1]]))
    return free


def _spread(bounds: np.ndarray, regions: np.ndarray, tries: int):
    size = bounds[regions + 1] - bounds[regions]
    m = np.minimum(size, tries)
    owner = np.repeat(regions, m)
    rank = np.arange(len(owner)) - np.repeat(np.cumsum(m) - m, m)
    size_o, m_o = np.repeat(size, m), np.repeat(m, m)
    offset = np.where(rank % 2 == 1, (rank + 1) // 2, -(rank // 2)) * (size_o / np.maximum(m_o, 1))
    pick = np.clip(np.round(0.5 * (size_o - 1) + offset), 0, size_o - 1).astype(np.int64)
    return owner, bounds[owner] + pick, rank


def _accept(ws, rig, owner, poses, lo, hi, witness, readings) -> None:
    if len(poses) == 0:
        return
    dist = _read_poses(ws, rig, poses)
    ok = np.flatnonzero(np.all((dist >= lo) & (dist <= hi), axis=1))
    ok = ok[origins_in_free_space(ws, rig, poses[ok])]
    g, first = np.unique(owner[ok], return_index=True)
    keep = np.isnan(witness[g, 0])
    witness[g[keep]] = poses[ok[first[keep]]]
    readings[g[keep]] = dist[ok[first[keep]]]


def _on_lines(ws, rig, cells, cand, levels):
    th = 0.5 * (cells["lo"][cand] + cells["hi"][cand])
    e = cells["edges"][cand][:, :2]
    normal = ws.normals[e]
    rhs = ws.offsets[e].copy()
    c, s = np.cos(th), np.sin(th)
    for k in range(2):
        ox, oy = rig.origins[k]
        off = np.column_stack([c * ox - s * oy, s * ox + c * oy])
        u = np.column_stack([np.cos(th + rig.angles[k]), np.sin(th + rig.angles[k])])
        rhs[:, k] -= np.einsum("nj,nj->n", normal[:, k], off + levels[:, k, None] * u)
    det = normal[:, 0, 0] * normal[:, 1, 1] - normal[:, 0, 1] * normal[:, 1, 0]
    ok = np.abs(det) > 1e-9
    d = np.where(ok, det, 1.0)
    x = (rhs[:, 0] * normal[:, 1, 1] - rhs[:, 1] * normal[:, 0, 1]) / d
    y = (normal[:, 0, 0] * rhs[:, 1] - normal[:, 1, 0] * rhs[:, 0]) / d
    return np.column_stack([x, y, np.mod(th, TWO_PI)]), ok


def _in_cells(cells, cand, xy) -> np.ndarray:
    start = cells["start"]
    counts = start[cand + 1] - start[cand]
    if len(cand) == 0 or counts.sum() == 0:
        return np.zeros(len(cand), dtype=bool)
    first = np.cumsum(counts) - counts
    ids = np.repeat(np.arange(len(cand)), counts)
    v = np.repeat(start[cand], counts) + (np.arange(counts.sum()) - np.repeat(first, counts))
    nxt = np.where(v + 1 < np.repeat(start[cand] + counts, counts), v + 1, np.repeat(start[cand], counts))
    p, q = cells["xy"][v], cells["xy"][nxt]
    cross = (q[:, 0] - p[:, 0]) * (xy[ids, 1] - p[:, 1]) - (q[:, 1] - p[:, 1]) * (xy[ids, 0] - p[:, 0])
    scale = np.abs(q - p).sum(axis=1) * (np.abs(xy[ids] - p).sum(axis=1) + 1.0)
    rel = cross / np.maximum(scale, 1e-300)
    return (np.minimum.reduceat(rel, first) >= -1e-12) | (np.maximum.reduceat(rel, first) <= 1e-12)


def find_witnesses(ws, rig, cells: dict, bounds: np.ndarray, lo: np.ndarray, hi: np.ndarray, tries: int = 8):
    """Per region, the first of its candidate poses that reads within [lo, hi] from free space (NaN: none)."""
    r = len(bounds) - 1
    K = len(rig)
    witness = np.full((r, 3), np.nan)
    readings = np.full((r, K), np.nan)
    if r == 0:
        return witness, readings
    counts = np.diff(cells["start"])
    ids = np.repeat(np.arange(len(counts)), counts)
    centroids = np.column_stack([np.bincount(ids, cells["xy"][:, 0], len(counts)),
                                 np.bincount(ids, cells["xy"][:, 1], len(counts))]) / counts[:, None]
    mids = 0.5 * (cells["lo"] + cells["hi"])
    owner, cand, rank = _spread(bounds, np.arange(r), tries)
    poses = np.column_stack([centroids[cand], np.mod(mids[cand], TWO_PI)])
    for t in range(int(rank.max()) + 1 if len(rank) else 0):
        batch = np.flatnonzero((rank == t) & np.isnan(witness[owner, 0]))
        if len(batch) == 0:
            break
        _accept(ws, rig, owner[batch], poses[batch], lo, hi, witness, readings)
    missing = np.flatnonzero(np.isnan(witness[:, 0]))
    if len(missing) == 0 or np.any(cells["edges"] < 0):
        return witness, readings
    owner, cand, _ = _spread(bounds, missing, tries)
    levels = np.broadcast_to(0.5 * (lo[:2] + hi[:2]), (len(cand), 2))
    poses, ok = _on_lines(ws, rig, cells, cand, levels)
    ok &= _in_cells(cells, cand, poses[:, :2])
    _accept(ws, rig, owner[ok], poses[ok], lo, hi, witness, readings)
    return witness, readings
