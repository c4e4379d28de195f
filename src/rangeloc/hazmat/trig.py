"""Trigonometric forms and degree-1 roots, vectorised (degree 2: see :mod:`rangeloc.hazmat.roots`).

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


def eval_linear(coef: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Evaluate degree-1 polynomials (n, 3) at theta (n,) or (n, m)."""
    if theta.ndim == 2:
        coef = coef[:, None, :]
    return coef[..., 0] * np.cos(theta) + coef[..., 1] * np.sin(theta) + coef[..., 2]


def linear_roots(coef: np.ndarray) -> np.ndarray:
    """Roots of ``a cos t + b sin t + c = 0``, shape (n, 2), NaN where absent.

    A tangent (double) root is returned twice.  Rows with a = b = 0 have no
    roots (identically zero rows are the caller's business).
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


def form_extent(form: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned bounding boxes of trig-form curves over [lo, hi] (exact).

    Returns (mins, maxs), each (n, 2).  Extremes of each coordinate are at the
    interval ends or where its derivative vanishes (two angles per axis).
    """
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
