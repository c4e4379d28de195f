"""Root isolation: degree-1 trigonometric roots in closed form, degree-2 roots with proofs.

Interval end points in rangeloc are roots, never samples.

* Degree 1, ``a cos t + b sin t + c = 0``: the intersections of a line with
  the unit circle, ``atan2(b, a) +- acos(-c / hypot(a, b))``; a ratio
  ``|c| / hypot(a, b)`` up to ``1 + tolerance.TANGENT_RATIO`` is a
  rounding-level tangency (a double root).
* Degree 2, ``f = k0 + k1 cos t + k2 sin t + k3 cos 2t + k4 sin 2t`` on
  [lo, hi] (a ray passing a vertex): about the midpoint m of each stretch of
  at most ``QUARTIC_SPAN`` radians, the half-angle substitution
  ``t = m + 2 atan(u)`` turns f into ``P(u) / (1 + u^2)^2`` with P a quartic:
  same roots, same signs, no trigonometric function inside the search.  A
  u-interval is root-free when ``|P(c)|`` exceeds its exact Taylor bound, and
  P is monotone on it when ``|P'(c)|`` exceeds the like bound of P'; a
  monotone interval with a sign change holds one root, which safeguarded
  Newton steps find to rounding accuracy (``tolerance.ROUNDING``).
  Undecided intervals are halved, down to ``tolerance.MIN_PIECE`` or
  ``MAX_DEPTH`` halvings; what stays undecided (a tangency, which changes no
  sign) is returned as a candidate break point -- harmless, because the
  caller decides every stretch between break points at its midpoint.  Every
  sign-changing root is returned; candidates fill the remaining places up to
  ``QUAD_WIDTH``, smallest first.

The kernels (``roots.hpp``) are inlined into stage 1 and the blocking stage;
:func:`isolate_quadratic_rows` runs them row by row (tests, callers outside
the kernels).
"""

from __future__ import annotations

import numpy as np

from . import _core

#: Roots and candidates per degree-2 polynomial, at most.
QUAD_WIDTH: int = _core.QUAD_WIDTH
#: Width of the per-row output of :func:`isolate_quadratic_rows`.
EVENT_CAP: int = _core.EVENT_CAP
#: Depth limit of the interval halving.
MAX_DEPTH: int = _core.MAX_DEPTH
#: Longest stretch (radians) mapped to one half-angle quartic.
QUARTIC_SPAN: float = _core.QUARTIC_SPAN


def linear_roots(a: float, b: float, c: float) -> tuple[float, float]:
    """Roots of ``a cos t + b sin t + c = 0`` in [0, 2 pi] (radians; NaN where absent; a tangency twice)."""
    return _core.linear_roots(a, b, c)


def isolate_quadratic_rows(coef: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Sign-changing roots (and tangency candidates) of degree-2 trigonometric polynomials.

    Parameters
    ----------
    coef : (n, 5) float
        ``[k0, k1, k2, k3, k4]`` per row.
    lo, hi : (n,) float
        The ranges searched, radians.

    Returns
    -------
    (n, EVENT_CAP) float
        Roots in [lo, hi], sorted, NaN-padded.
    """
    return _core.isolate_quadratic_rows(
        np.ascontiguousarray(coef, dtype=float), np.ascontiguousarray(lo, dtype=float), np.ascontiguousarray(hi, dtype=float)
    )
