"""Roots of trigonometric polynomials of degree 1 and 2, vectorised.

A *trig form* of a plane point is ``F(theta) = c + cos(theta) u + sin(theta) v``
stored as an array of shape (n, 3, 2): ``F[:, 0] = c``, ``F[:, 1] = u``,
``F[:, 2] = v``.  Dot products of trig forms with fixed vectors are degree-1
trigonometric polynomials; cross products of two trig forms are degree 2.

Degree-1 polynomials ``a cos + b sin + c`` are stored as (n, 3) arrays
``[a, b, c]``; degree-2 ones ``k0 + kc1 cos + ks1 sin + kc2 cos 2t + ks2 sin 2t``
as (n, 5) arrays ``[k0, kc1, ks1, kc2, ks2]``.

Every root function returns angles in [0, 2*pi) in a fixed-width array padded
with NaN.  See :mod:`rangeloc.tolerance` for why extra roots are harmless and
missing ones are not.
"""

from __future__ import annotations

import numpy as np

from .. import tolerance as tol

TWO_PI = 2.0 * np.pi


def cross2(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """z component of the cross product of (..., 2) arrays."""
    return p[..., 0] * q[..., 1] - p[..., 1] * q[..., 0]


def dot2(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    return p[..., 0] * q[..., 0] + p[..., 1] * q[..., 1]


def evaluate_form(form: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Points of trig forms (n, 3, 2) at angles theta (n,) or (n, m) -> (n, 2) or (n, m, 2)."""
    theta = np.asarray(theta, dtype=float)
    if theta.ndim == 1:
        c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
        return form[:, 0] + c * form[:, 1] + s * form[:, 2]
    c, s = np.cos(theta)[..., None], np.sin(theta)[..., None]
    return form[:, None, 0] + c * form[:, None, 1] + s * form[:, None, 2]


def dot_form(form: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Degree-1 coefficients [a, b, c] of ``w . F(theta)`` for fixed vectors w (n, 2)."""
    return np.stack([dot2(form[:, 1], w), dot2(form[:, 2], w), dot2(form[:, 0], w)], axis=-1)


def cross_form_vector(form: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Degree-1 coefficients [a, b, c] of ``cross(F(theta), w)`` for fixed w (n, 2)."""
    return np.stack([cross2(form[:, 1], w), cross2(form[:, 2], w), cross2(form[:, 0], w)], axis=-1)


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


def eval_linear(coef: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Evaluate degree-1 polynomials (n, 3) at theta (n,) or (n, m)."""
    if theta.ndim == 2:
        coef = coef[:, None, :]
    return coef[..., 0] * np.cos(theta) + coef[..., 1] * np.sin(theta) + coef[..., 2]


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


def linear_roots(coef: np.ndarray) -> np.ndarray:
    """Roots of ``a cos t + b sin t + c = 0``, shape (n, 2), NaN where absent.

    A tangent (double) root is returned twice.  Rows with a = b = 0 have no
    roots (identically zero rows are the caller's business, see
    :func:`is_identically_zero`).
    """
    a, b, c = coef[:, 0], coef[:, 1], coef[:, 2]
    r = np.hypot(a, b)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = -c / r
    phi = np.arctan2(b, a)
    # A ratio a hair beyond 1 is a rounding-level tangency: keep it as a double root.
    ok = (r > 0) & (np.abs(ratio) <= 1.0 + 1e-12)
    delta = np.arccos(np.clip(ratio, -1.0, 1.0))
    out = np.full((len(a), 2), np.nan)
    out[ok, 0] = np.mod(phi[ok] + delta[ok], TWO_PI)
    out[ok, 1] = np.mod(phi[ok] - delta[ok], TWO_PI)
    return out


def is_identically_zero(coef: np.ndarray, scale: np.ndarray | float) -> np.ndarray:
    """Rows whose coefficients all vanish relative to ``scale``."""
    return np.max(np.abs(coef), axis=-1) <= tol.IDENTICALLY_ZERO * np.asarray(scale)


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


def linear_extent(coef: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact (min, max) of ``a cos + b sin + c`` over [lo, hi], row by row."""
    phi = np.arctan2(coef[:, 1], coef[:, 0])
    cand = [lo, hi]
    for shift in (0.0, np.pi):
        t = lo + np.mod(phi + shift - lo, TWO_PI)
        cand.append(np.where(t <= hi, t, lo))
    vals = eval_linear(coef, np.stack(cand, axis=1))
    return vals.min(axis=1), vals.max(axis=1)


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


def form_extent(form: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned bounding boxes of trig-form curves over [lo, hi] (exact).

    Returns (mins, maxs), each (n, 2).  Extremes of each coordinate are at the
    interval ends or where its derivative vanishes (two angles per axis).
    """
    n = len(form)
    cand = [lo, hi]
    for axis in range(2):
        phi = np.arctan2(form[:, 2, axis], form[:, 1, axis])
        for shift in (0.0, np.pi):
            t = phi + shift
            t = lo + np.mod(t - lo, TWO_PI)
            cand.append(np.where(t <= hi, t, lo))
    th = np.stack(cand, axis=1)
    pts = evaluate_form(form, th)
    return pts.min(axis=1), pts.max(axis=1)
