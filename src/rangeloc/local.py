"""The paper's local view: two walls meeting at the origin, and the two ellipses.

Section 2 of the seed paper studies one pair of walls in isolation.  This
module reproduces that view exactly (and without matplotlib, so that the core
can use it); :func:`rangeloc.plot.plot_local` draws it.

Frames
------
*Local frame* (metres): the origin is the intersection point of the two wall
lines; the x axis runs along the first wall, ``L1: y = 0``; the second wall
is the line through the origin at angle ``beta`` (radians, counter-clockwise
from +x), ``L2: y = m2 x`` with slope ``m2 = tan(beta)`` (``L2: x = 0`` when
it is vertical).  Only the lines matter here: no trimming to edges, rays or
free space is done (that is the solver's job).

*Pose* ``(x, y, theta)``: the sensor position and the heading of the first
ray (radians, counter-clockwise from +x), as in :mod:`rangeloc.rig`.  The
first ray hits L1 at ``p + d1 e(theta)``; the second, after the sensor turned
by ``sense * alpha``, hits L2 at ``p + d2 e(theta + sense * alpha)``, with
``e(t) = (cos t, sin t)``.  ``sense = +1`` is the actual rotation (CCW by
alpha); ``sense = -1`` is the mirrored one, the second factor of the paper's
quartic, which the solver discards.

For each sense the positions form the ellipse
``p(theta) = center + cos(theta) u + sin(theta) v`` (center = origin, since
both lines pass through it), computed by :func:`rangeloc.traits.pair_ellipse`.

Conic coefficients
------------------
rangeloc orders conics as ``[A, B, C, D, E, F]`` for
``A x^2 + B xy + C y^2 + D x + E y + F = 0``, normalised to ``A + C = 1``
(:func:`rangeloc.loci.conic_of`).  The paper writes its factors as
``A x^2 + B y^2 + C xy + D`` (no linear terms); :func:`paper_factors`
returns them re-ordered into rangeloc's convention, ``[A, C, B, 0, 0, D]``,
and normalised the same way, so that they can be compared entry by entry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .loci import conic_of
from .traits import pair_ellipse

__all__ = ["LocalEllipse", "LocalView", "local_view", "paper_factors", "paper_quartic", "format_conic"]

#: |sin(beta)| below this: the two walls are parallel and there is no ellipse.
_PARALLEL = 1e-12
#: |cos(beta)| below this: L2 is the y axis, the paper's orthogonal case (Eq. 6).
_VERTICAL = 1e-12


@dataclass(frozen=True)
class LocalEllipse:
    """One factor of the local quartic, as a parametrised ellipse and a conic.

    Attributes
    ----------
    sense : int
        +1 for the actual rotation (CCW by alpha), -1 for the mirrored one.
    center : ndarray, shape (2,)
        The origin of the local frame (both walls pass through it), metres.
    basis : ndarray, shape (2, 2)
        Rows u, v: ``p(theta) = center + cos(theta) u + sin(theta) v``, metres.
    conic : ndarray, shape (6,)
        ``[A, B, C, D, E, F]`` of ``A x^2 + B xy + C y^2 + D x + E y + F = 0``,
        ``A + C = 1``.
    alpha, d1, d2, beta : float
        The query (radians, metres) and the angle of L2 (radians).
    """

    sense: int
    center: np.ndarray
    basis: np.ndarray
    conic: np.ndarray
    alpha: float
    d1: float
    d2: float
    beta: float

    def position(self, theta) -> np.ndarray:
        """Sensor positions (..., 2) at headings ``theta`` (radians)."""
        theta = np.asarray(theta, dtype=float)
        return self.center + np.cos(theta)[..., None] * self.basis[0] + np.sin(theta)[..., None] * self.basis[1]

    def witness(self, theta: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Sensor position and the two hit points (on L1, on L2) at heading ``theta``.

        Returns
        -------
        position, hit1, hit2 : ndarray, shape (2,), metres.
        """
        p = self.position(float(theta))
        t2 = theta + self.sense * self.alpha
        h1 = p + self.d1 * np.array([math.cos(theta), math.sin(theta)])
        h2 = p + self.d2 * np.array([math.cos(t2), math.sin(t2)])
        return p, h1, h2

    def semi_axes(self) -> tuple[float, float]:
        """Semi-major and semi-minor axis lengths, metres (the minor one is 0 for a flat ellipse)."""
        s = np.linalg.svd(self.basis.T, compute_uv=False)
        return float(s[0]), float(s[1])


@dataclass(frozen=True)
class LocalView:
    """Both ellipses of the local quartic and the paper's factors.

    Attributes
    ----------
    alpha, d1, d2 : float
        Rotation (radians) and readings (metres).
    beta : float
        Angle of L2, radians in (0, pi).
    actual, mirrored : LocalEllipse
        The ellipse for rotation +alpha (kept by the solver) and for -alpha.
    paper : tuple of two ndarrays, shape (6,)
        The paper's two factors (Eq. 6 when L2 is vertical, the factors of
        Section 3.3 otherwise) in rangeloc's order, normalised to A + C = 1.
    paper_actual : int
        Index (0 or 1) of the paper factor that is the +alpha ellipse.
    """

    alpha: float
    d1: float
    d2: float
    beta: float
    actual: LocalEllipse
    mirrored: LocalEllipse
    paper: tuple[np.ndarray, np.ndarray]
    paper_actual: int

    @property
    def slope(self) -> float:
        """Slope m2 of L2 (``inf`` when L2 is vertical)."""
        return _slope(self.beta)

    @property
    def k(self) -> float:
        """The paper's ``k = cos(alpha) d1 d2``, square metres."""
        return math.cos(self.alpha) * self.d1 * self.d2

    def quartic(self, x, y) -> np.ndarray:
        """The paper's quartic (product of both factors) at points (x, y); zero on both ellipses."""
        return paper_quartic(self.alpha, self.d1, self.d2, self.beta, x, y)


def _slope(beta: float) -> float:
    return math.inf if abs(math.cos(beta)) < _VERTICAL else math.tan(beta)


def _beta(slope: float | None, angle: float | None) -> float:
    if slope is not None and angle is not None:
        raise InputError("give the second wall as a slope or as an angle, not both")
    if slope is None and angle is None:
        return math.pi / 2  # the paper's first case: L2 is the y axis
    if slope is not None:
        slope = float(slope)
        if math.isinf(slope):
            return math.pi / 2
        if not math.isfinite(slope):
            raise InputError(f"slope must be a number, got {slope!r}")
        beta = math.atan(slope)
    else:
        angle = float(angle)
        if not math.isfinite(angle):
            raise InputError(f"angle must be a finite number, got {angle!r}")
        beta = math.fmod(angle, math.pi)
    if beta <= 0:
        beta += math.pi  # a line has no direction: keep beta in (0, pi)
    if abs(math.sin(beta)) < _PARALLEL:
        raise InputError("the second wall is parallel to the first (slope 0): the locus is a line, not an ellipse")
    return beta


def _check(alpha: float, d1: float, d2: float) -> tuple[float, float, float]:
    alpha, d1, d2 = float(alpha), float(d1), float(d2)
    for name, value in (("d1", d1), ("d2", d2)):
        if not math.isfinite(value) or value <= 0:
            raise InputError(f"{name} must be a finite positive distance, got {value!r}")
    if not math.isfinite(alpha):
        raise InputError(f"alpha must be a finite angle, got {alpha!r}")
    if abs(math.sin(alpha / 2)) < 1e-14:
        raise InputError("alpha must not be a multiple of a full turn: both readings would be the same ray")
    return alpha, d1, d2


def _ellipse(alpha: float, d1: float, d2: float, beta: float, sense: int) -> LocalEllipse:
    # Lines n . x = 0; the sign of a normal does not change its line, hence not the ellipse.
    n1 = np.array([0.0, 1.0])
    n2 = np.array([-math.sin(beta), math.cos(beta)])
    g1 = np.array([d1, 0.0])  # body-frame hit points, beam 1 along the body x axis
    g2 = d2 * np.array([math.cos(alpha), sense * math.sin(alpha)])
    c, u, v = pair_ellipse(n1, np.zeros(1), n2, np.zeros(1), g1, g2)
    basis = np.stack([u[0], v[0]])
    center = c[0]
    return LocalEllipse(sense, center, basis, conic_of(center, basis), alpha, d1, d2, beta)


def paper_factors(alpha: float, d1: float, d2: float, beta: float) -> tuple[tuple[np.ndarray, np.ndarray], int]:
    """The paper's two conic factors of the local quartic, for cross-checking.

    Parameters
    ----------
    alpha : float
        Rotation between the readings, radians.
    d1, d2 : float
        Readings, metres.
    beta : float
        Angle of L2, radians (L1 is the x axis).

    Returns
    -------
    factors : tuple of two ndarrays, shape (6,)
        Factor 1 and factor 2 exactly as printed in the paper (Eq. 6's
        factorisation when L2 is the y axis, Section 3.3's with
        ``e = sqrt(d1^2 d2^2 - k^2)`` otherwise), in rangeloc's order
        ``[A, B, C, D, E, F]`` (B: the xy coefficient) and normalised to
        A + C = 1.
    actual : int
        Which factor is the +alpha ellipse.  Because ``e >= 0`` hides the sign
        of ``sin(alpha)``, this flips for alpha in (pi, 2 pi); when L2 is
        vertical the paper's numbering is the other way round from the
        general case (their limit as m2 -> inf swaps the factors).
    """
    alpha, d1, d2 = _check(alpha, d1, d2)
    k = math.cos(alpha) * d1 * d2
    e = math.sqrt(max(d1 * d1 * d2 * d2 - k * k, 0.0))
    m = _slope(beta)
    out = []
    if math.isinf(m):
        for sg in (1.0, -1.0):  # C1 = +2 e, C2 = -2 e  (the paper's (.)^(1/2) is a square root)
            A, B, C, D = d1 * d1, d2 * d2, sg * 2.0 * e, -k * k
            out.append(np.array([A, C, B, 0.0, 0.0, D]))
        actual = 0 if math.sin(alpha) > 0 else 1
    else:
        for sg in (1.0, -1.0):
            A = d1 * d1 * m * m
            B = d1 * d1 + d2 * d2 - 2.0 * k + d2 * d2 * m * m + sg * 2.0 * m * e
            C = 2.0 * m * (k - d1 * d1 - sg * m * e)
            D = k * k - d1 * d1 * d2 * d2 - k * k * m * m - sg * 2.0 * k * m * e
            out.append(np.array([A, C, B, 0.0, 0.0, D]))
        actual = 1 if math.sin(alpha) > 0 else 0
    normed = tuple(f / (f[0] + f[2]) for f in out)
    return (normed[0], normed[1]), actual


def paper_quartic(alpha: float, d1: float, d2: float, beta: float, x, y) -> np.ndarray:
    """Product of the paper's two factors at (x, y) (each factor normalised to A + C = 1)."""
    (f1, f2), _ = paper_factors(alpha, d1, d2, beta)
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)

    def ev(f):
        return f[0] * x * x + f[1] * x * y + f[2] * y * y + f[3] * x + f[4] * y + f[5]

    return ev(f1) * ev(f2)


def local_view(
    alpha: float, d1: float, d2: float, *, slope: float | None = None, angle: float | None = None
) -> LocalView:
    """Both ellipses of the paper's local view.

    Parameters
    ----------
    alpha : float
        Rotation of the sensor between the readings, radians (not a multiple
        of 2 pi).
    d1, d2 : float
        The two readings, metres (> 0).
    slope : float, optional
        Slope m2 of L2 (``math.inf`` for the y axis).
    angle : float, optional
        Angle of L2 from the x axis, radians.  Give at most one of ``slope``
        and ``angle``; with neither, L2 is the y axis (the paper's Eq. 6).

    Returns
    -------
    LocalView

    Raises
    ------
    InputError
        Non-positive readings, alpha a multiple of 2 pi, or L2 parallel to L1.
    """
    alpha, d1, d2 = _check(alpha, d1, d2)
    beta = _beta(slope, angle)
    actual = _ellipse(alpha, d1, d2, beta, +1)
    mirrored = _ellipse(alpha, d1, d2, beta, -1)
    paper, which = paper_factors(alpha, d1, d2, beta)
    return LocalView(alpha, d1, d2, beta, actual, mirrored, paper, which)


def format_conic(conic, digits: int = 3) -> str:
    """``A x² + B xy + C y² + D x + E y + F = 0`` with rounded numbers (plain Unicode text).

    Coefficients keep ``digits`` significant digits; terms below ``1e-12``
    of the largest coefficient are left out, and unit coefficients are not
    written (``x²``, not ``1x²``).
    """
    coef = np.asarray(conic, dtype=float)
    scale = float(np.max(np.abs(coef))) or 1.0
    names = ["x²", "xy", "y²", "x", "y", ""]
    parts: list[str] = []
    for c, name in zip(coef.tolist(), names):
        # Significant digits, not decimals: the constant term can be tiny next to the rest.
        r = float(f"{c:.{digits}g}")
        if abs(c) < 1e-12 * scale or r == 0:
            continue
        mag = f"{abs(r):.{digits}g}"
        if name and mag == "1":
            mag = ""
        sign = "−" if r < 0 else "+"
        if not parts:
            parts.append(("−" if r < 0 else "") + mag + name)
        else:
            parts.append(f" {sign} {mag}{name}")
    return ("".join(parts) or "0") + " = 0"
