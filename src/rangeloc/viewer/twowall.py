"""The paper's local two-wall view, as JSON for the page.

L1 is the x axis, L2 the line through the origin at angle ``beta`` from it
(slope ``m2 = tan beta``).  For a rig whose two hit points are ``g1`` and
``g2`` in the body frame, the positions with both hits on the walls form an
ellipse; eliminating the heading squares away the sign of ``sin alpha``, so the
implicit equation is a quartic: the product of that ellipse's conic and the
one of the mirrored rig (turning by ``-alpha``; a sensor offset ``t`` is
mirrored in beam 1's axis too, which for ``t = 0`` is exactly ``alpha ->
-alpha``).

:func:`local_json` uses :func:`rangeloc.local.local_view` when that module is
installed and the rig has no sensor offset (it models the paper's rotating
sensor only), and otherwise computes the ellipses here from
:func:`rangeloc.traits.pair_ellipse` and :func:`rangeloc.loci.conic_of`.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError
from ..loci import conic_of
from ..traits import pair_ellipse

FORMAT = "rangeloc-local/1"


def _conic_poly(c: np.ndarray) -> np.ndarray:
    """Conic [A, B, C, D, E, F] as a coefficient grid P[i, j] of x^i y^j."""
    A, B, C, D, E, F = (float(v) for v in c)
    P = np.zeros((3, 3))
    P[2, 0], P[1, 1], P[0, 2], P[1, 0], P[0, 1], P[0, 0] = A, B, C, D, E, F
    return P


def _poly_mul(P: np.ndarray, Q: np.ndarray) -> np.ndarray:
    out = np.zeros((P.shape[0] + Q.shape[0] - 1, P.shape[1] + Q.shape[1] - 1))
    for i in range(P.shape[0]):
        for j in range(P.shape[1]):
            if P[i, j]:
                out[i : i + Q.shape[0], j : j + Q.shape[1]] += P[i, j] * Q
    return out


def two_wall_view(d1: float, alpha: float, d2: float, t=(0.0, 0.0), beta: float = math.pi / 3) -> dict:
    """Both ellipses of the two-wall quartic, radians and metres.

    Parameters
    ----------
    d1, d2 : float
        Readings, metres.
    alpha : float
        Turn between the readings, radians (counter-clockwise).
    t : (float, float)
        Second sensor's body-frame offset, metres.
    beta : float
        Direction of L2 from L1 (the x axis), radians; not a multiple of pi.

    Returns
    -------
    dict
        ``walls`` (two lines through the origin), ``ellipses`` (``sense``
        ``"actual"`` and ``"mirror"``, each with ``center``, ``basis``,
        ``conic`` and the ``beams`` that produce it) and ``quartic`` (terms
        ``[i, j, coefficient]`` of x^i y^j, the product of the two conics).

    Raises
    ------
    InputError
        If the walls are parallel.
    """
    if abs(math.sin(beta)) < 1e-9:
        raise InputError("the two walls are parallel: choose a wall angle that is not a multiple of 180 degrees")
    tx, ty = float(t[0]), float(t[1])
    if tx == 0.0 and ty == 0.0 and abs(math.sin(alpha / 2)) < 1e-14:
        raise InputError("alpha must not be a multiple of a full turn: both readings would be the same ray")
    dirs = [np.array([1.0, 0.0]), np.array([math.cos(beta), math.sin(beta)])]
    normals = [np.array([-d[1], d[0]]) for d in dirs]
    g1 = np.array([d1, 0.0])
    senses = {
        "actual": ((tx, ty), alpha),
        "mirror": ((tx, -ty), -alpha),
    }
    ellipses, polys = [], []
    for sense, (origin, ang) in senses.items():
        g2 = np.array(origin) + d2 * np.array([math.cos(ang), math.sin(ang)])
        c, u, v = pair_ellipse(normals[0][None], [0.0], normals[1][None], [0.0], g1, g2)
        basis = np.stack([u[0], v[0]])
        conic = conic_of(c[0], basis)
        polys.append(_conic_poly(conic))
        ellipses.append(
            {
                "sense": sense,
                "center": c[0].tolist(),
                "basis": basis.tolist(),
                "conic": conic.tolist(),
                "beams": [
                    {"origin": [0.0, 0.0], "angle": 0.0, "reading": float(d1)},
                    {"origin": list(origin), "angle": float(ang), "reading": float(d2)},
                ],
            }
        )
    return _assemble(ellipses, polys, beta, "rangeloc.viewer.twowall")


def _assemble(ellipses: list[dict], polys: list[np.ndarray], beta: float, source: str) -> dict:
    quartic = _poly_mul(polys[0], polys[1])
    terms = [[i, j, float(quartic[i, j])] for i in range(5) for j in range(5) if i + j <= 4 and quartic[i, j] != 0.0]
    dirs = [np.array([1.0, 0.0]), np.array([math.cos(beta), math.sin(beta)])]
    normals = [np.array([-d[1], d[0]]) for d in dirs]
    return {
        "format": FORMAT,
        "walls": [
            {"name": name, "direction": d.tolist(), "normal": n.tolist(), "offset": 0.0}
            for name, d, n in zip(("L1", "L2"), dirs, normals)
        ],
        "wall_angle_deg": math.degrees(beta),
        "m2": math.tan(beta) if abs(math.cos(beta)) > 1e-12 else None,
        "ellipses": ellipses,
        "quartic": terms,
        "source": source,
    }


def local_json(d1: float, alpha: float, d2: float, t=(0.0, 0.0), beta: float = math.pi / 3) -> dict:
    """Like :func:`two_wall_view`, through :mod:`rangeloc.local` when it applies.

    The answer then also holds ``paper`` (the paper's two factors, rangeloc's
    coefficient order) and an ``equation`` text for each ellipse.
    """
    tx, ty = float(t[0]), float(t[1])
    try:
        from ..local import format_conic, local_view
    except ImportError:
        local_view = None
    if local_view is None or tx != 0.0 or ty != 0.0:
        return two_wall_view(d1, alpha, d2, (tx, ty), beta)
    view = local_view(alpha, d1, d2, angle=beta)
    ellipses, polys = [], []
    for sense, e in (("actual", view.actual), ("mirror", view.mirrored)):
        polys.append(_conic_poly(e.conic))
        ellipses.append(
            {
                "sense": sense,
                "center": np.asarray(e.center).tolist(),
                "basis": np.asarray(e.basis).tolist(),
                "conic": np.asarray(e.conic).tolist(),
                "equation": format_conic(e.conic),
                "beams": [
                    {"origin": [0.0, 0.0], "angle": 0.0, "reading": float(d1)},
                    {"origin": [0.0, 0.0], "angle": float(e.sense * alpha), "reading": float(d2)},
                ],
            }
        )
    out = _assemble(ellipses, polys, view.beta, "rangeloc.local")
    out["paper"] = {"factors": [np.asarray(f).tolist() for f in view.paper], "actual": int(view.paper_actual)}
    return out
