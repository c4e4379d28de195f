"""How well a query's readings pin its answer down: the conditioning estimate.

The solver's tolerances (:mod:`rangeloc.tolerance`) bound its own rounding;
they cannot make an answer more accurate than its input allows.  Two effects
amplify the rounding of the input (the map's coordinates, the readings):

* **Hit points nearly coinciding in the body frame.**  The heading comes from
  the chord ``w = g_j - g_i`` between the two hit points of the base beams
  (those farthest apart in the body frame), of length D.  A rounding error u
  * M of the coordinates involved (u: unit roundoff, M: their largest
  magnitude, the map's distance from (0, 0) included) displaces each end of
  the chord, turning it by up to 2 u M / D: that is the heading's
  sensitivity, and a beam origin at distance L from the hit points moves by
  L times as much.  Far from the origin, with two rays nearly alike (a tiny
  turn alpha, readings nearly equal), D is small and M large.
* **Rays grazing their walls.**  A pose known to within e moves a ray's hit
  point by up to e / sin(beta) along a ray meeting its wall at incidence
  beta: the readings of a pose are reproduced only to that.
* **Nearly parallel walls.**  An arc's poses p(theta) = c + u cos(theta) +
  v sin(theta) slide along two nearly parallel walls by up to |p'| <=
  hypot(|u|, |v|) metres per radian: walls parallel to 3e-8 rad give axes and
  a centre of 1e8 m for poses a few metres from the origin.  A position at a
  given heading is then known only to u (|c| + (1 + 2 pi) hypot(|u|, |v|)):
  the rounding of those terms and of the heading itself (up to 2 pi).  Every
  such pose still reproduces the readings: the error is along the walls.
* **A chord nearly across two parallel walls.**  On parallel walls (a
  segment locus) the heading is where the chord spans the gap between their
  lines, ``D |sin(omega - tau)| = W`` (omega: the chord's direction in the
  world, tau: the walls'), a root that turns double as the chord turns
  perpendicular to the walls: a rounding error of D or W moves it by that
  error over ``D |cos(omega - tau)|``.  A chord 2e-4 rad off the walls'
  normal put the heading 1.2e-7 rad off, not the 5e-11 rad of the chord
  alone; every such pose still reproduces the readings to rounding.

* **Isolated poses barely pinned.**  Three or more readings fix a pose where
  the readings' Jacobian J with respect to (x, y, theta) is regular; a pose
  that reproduces its readings to e is then known to e times J+ (its
  pseudo-inverse).  Walls 1.16e-4 rad from parallel, with two of three beams
  on one of them, leave a direction that the readings barely see: a pose
  1.2e-7 m off reproduced its readings to 6e-12 m.

:func:`estimate` returns first-order estimates (condition number times
rounding; the property tests find the actual errors within a small multiple
of them), reported by :func:`rangeloc.locate` in ``stats["conditioning"]``:

``chord``
    D, metres.
``heading_condition``
    1 + 2 L / D: how much the chord turns for a unit move of its ends.
``grazing_sin``
    The smallest sine of a ray's incidence on the wall it hits, at the
    witness heading of every returned locus; 1 with no loci.
``rounding``
    u * M, metres.
``heading``
    2 u M / (D c), plus the heading row's norm of J+ times ``reading``:
    estimated heading error, radians; c is the smallest |cos(omega - tau)| of
    the segment loci (1 with none).
``sliding``
    The largest hypot(|u|, |v|) of the answer's arcs, metres per radian (0
    with none).
``pose_gain``
    The largest norm of the position rows of J+ over the answer's isolated
    poses (J: the readings' Jacobian with respect to (x, y, theta)), metres
    of pose per metre of reading (0 with none).
``position``
    u M (1 + 2 L / (D c)), plus u (|c| + (1 + 2 pi) hypot(|u|, |v|)) of the arc
    where that is largest, plus ``pose_gain`` times ``reading``: estimated
    position error, metres.
``reading``
    u M (1 + 2 L / D) / grazing_sin, plus u (|c| + hypot(|u|, |v|)) / s of the
    arc where that is largest (s: its incidence sine at mid-range): how
    closely a pose of the answer reproduces its readings (a position error
    moves a grazing ray's hit point along its wall by that much more), metres.
``relative``
    The largest of position / (map size), heading and reading / (shortest
    reading): compared with ``tolerance.CONDITIONING`` (the CLI warns above it).
"""

from __future__ import annotations

import math

import numpy as np

from . import tolerance as tol
from .traits import reading_jacobian

#: Unit roundoff of double precision.
UNIT_ROUNDOFF = float(np.finfo(float).eps) / 2.0


def estimate(workspace, query, base: tuple[int, int], blocks) -> dict:
    """The conditioning of one answered query (see the module doc).

    Parameters
    ----------
    workspace : Workspace
    query : Query
    base : (int, int)
        The base beams the solver used (hit points farthest apart).
    blocks : sequence of LocusBlock
        The answer's loci, columnar (``arrays()`` of each block).
    """
    g = query.hits_body
    i, j = base
    D = float(np.hypot(*(g[j] - g[i])))
    L = float(np.hypot(g[:, 0], g[:, 1]).max() + np.hypot(*query.rig.origins.T).max())
    x0, y0, x1, y1 = workspace.bounds
    M = max(abs(x0), abs(y0), abs(x1), abs(y1), L)
    rounding = UNIT_ROUNDOFF * M
    cond = 1.0 + 2.0 * L / D if D > 0 else math.inf
    tau = np.arctan2(workspace.directions[:, 1], workspace.directions[:, 0])  # the walls' directions
    incidences = _incidences(query, blocks, tau)
    grazing = min((float(inc.min()) for _, _, inc in incidences), default=1.0)
    sliding, arc_position, arc_reading = _arc_terms(incidences)
    across = _chord_across(query, base, incidences, tau)
    readings = np.asarray(query.readings)
    out = {
        "chord": D,
        "heading_condition": cond,
        "grazing_sin": grazing,
        "rounding": rounding,
        "sliding": sliding,
        "heading": 2.0 * rounding / (D * across) if D > 0 else math.inf,
        "position": rounding * (1.0 + 2.0 * L / (D * across)) + arc_position if D > 0 else math.inf,
        "reading": rounding * cond / max(grazing, 1e-300) + arc_reading,
    }
    # Isolated poses (three or more readings): the readings' own sensitivity to the pose.
    pos_gain, head_gain = _point_gains(workspace, query, incidences)
    out["pose_gain"] = pos_gain
    out["position"] += pos_gain * out["reading"]
    out["heading"] += head_gain * out["reading"]
    out["relative"] = max(out["position"] / max(workspace.scale, 1e-300), out["heading"],
                          out["reading"] / float(readings.min()))
    return out


def _point_gains(workspace, query, incidences) -> tuple[float, float]:
    """The largest position and heading gains of the isolated poses of the answer (three or
    more readings): the norms of the rows of J+ (J: the readings' Jacobian with respect to the
    pose (x, y, theta)) for the position and for the heading, metres and radians per metre of
    reading; zeros with no poses, infinite where J is singular.

    A pose reproduces its readings only to the ``reading`` estimate, and a pose error moves the
    readings by J times it.  Where J is nearly singular (the hit walls nearly parallel along a
    direction no reading sees) the pose is known only to that error times J+: on FDML's
    09_symetric turned 45 degrees and moved to (3000, -2000), with walls 1.16e-4 rad from
    parallel and two of three beams on one of them, a pose came out 1.2e-7 m off while its
    readings agreed to 6e-12 m.  J is :func:`rangeloc.traits.reading_jacobian` of the walls
    hit, at the readings."""

    phi = np.asarray(query.rig.angles, dtype=float)
    s = np.asarray(query.rig.origins, dtype=float).reshape(-1, 2)
    d = np.asarray(query.readings, dtype=float)
    pos_gain = head_gain = 0.0
    for kind, cols, _ in incidences:
        if kind != "point":
            continue
        pose = np.asarray(cols["pose"], dtype=float)
        edges = np.asarray(cols["edges"])
        ok = np.all(edges >= 0, axis=1)
        if not ok.any():
            continue
        pose, edges = pose[ok], edges[ok]
        n = workspace.normals[edges]  # (m, K, 2)
        beam = pose[:, 2:3] + phi[None, :]
        w = np.stack([np.cos(beam), np.sin(beam)], axis=-1)
        c, sn = np.cos(pose[:, 2:3]), np.sin(pose[:, 2:3])
        rs = np.stack([c * s[None, :, 0] - sn * s[None, :, 1], sn * s[None, :, 0] + c * s[None, :, 1]], axis=-1)  # R(theta) s_k
        if np.any(np.einsum("mkj,mkj->mk", n, w) == 0):
            return math.inf, math.inf
        J = reading_jacobian(n, w, rs, np.broadcast_to(d, edges.shape))  # (m, K, 3)
        # J+ J+^T = (J^T J)^-1: the gains from the inverse of the 3 x 3 normal matrix, in closed
        # form (its position block's largest eigenvalue, its heading entry)
        G = np.einsum("mki,mkj->mij", J, J)
        a, b, c3, dd, e, f = G[:, 0, 0], G[:, 0, 1], G[:, 0, 2], G[:, 1, 1], G[:, 1, 2], G[:, 2, 2]
        det = a * (dd * f - e * e) - b * (b * f - c3 * e) + c3 * (b * e - c3 * dd)
        if not np.all(det > 0):
            return math.inf, math.inf
        i00, i01, i11, i22 = (dd * f - e * e) / det, (c3 * e - b * f) / det, (a * f - c3 * c3) / det, (a * dd - b * b) / det
        lam = 0.5 * (i00 + i11) + np.sqrt((0.5 * (i00 - i11)) ** 2 + i01 * i01)
        pos_gain = max(pos_gain, float(np.sqrt(np.maximum(lam, 0.0)).max()))
        head_gain = max(head_gain, float(np.sqrt(np.maximum(i22, 0.0)).max()))
    return pos_gain, head_gain


def _incidences(query, blocks, tau: np.ndarray) -> list[tuple[str, dict, np.ndarray]]:
    """Per block with loci: (kind, its columns, each locus's smallest |sin| between a ray and
    the wall it hits at the locus's witness heading).

    The witness heading is an arc's mid-range heading, a segment's or a
    pose's own.  (Over an arc's whole range the minimum is often exactly 0:
    many arcs end where a ray turns parallel to its wall.)
    """
    phi = query.rig.angles
    out = []
    for block in blocks:
        cols = block.arrays()
        edges = cols.get("edges")
        if edges is None or len(edges) == 0:
            continue
        if "pose" in cols:
            theta = np.asarray(cols["pose"], dtype=float)[:, 2]
        else:
            theta = np.asarray(cols.get("theta"), dtype=float)
            if theta.ndim == 2:
                theta = 0.5 * (theta[:, 0] + theta[:, 1])
        inc = np.ones(len(edges))
        for k in range(edges.shape[1]):
            e = edges[:, k]
            ok = e >= 0
            inc[ok] = np.minimum(inc[ok], np.abs(np.sin(theta[ok] + phi[k] - tau[e[ok]])))
        out.append((getattr(block, "kind", None), cols, inc))
    return out


def _chord_across(query, base: tuple[int, int], incidences, tau: np.ndarray) -> float:
    """The smallest |cos(omega - tau)| over the segment loci (omega: the world direction of the
    base beams' hit chord at the locus's heading, tau: its first wall's), floored at 1e-300; 1
    with no segments.  (Where it is small the heading of a segment is a nearly double root.)"""
    g = query.hits_body
    i, j = base
    chord = math.atan2(float(g[j, 1] - g[i, 1]), float(g[j, 0] - g[i, 0]))
    across = 1.0
    for kind, cols, _ in incidences:
        if kind != "segment":
            continue
        theta = np.asarray(cols["theta"], dtype=float)
        e = np.asarray(cols["edges"])[:, i]
        ok = e >= 0
        if ok.any():
            across = min(across, float(np.abs(np.cos(theta[ok] + chord - tau[e[ok]])).min()))
    return max(across, 1e-300)


def _arc_terms(incidences) -> tuple[float, float, float]:
    """What the arcs' own terms add: (largest hypot(|u|, |v|), m/rad; largest position error
    u (|c| + (1 + 2 pi) hypot(|u|, |v|)), m; largest reading error u (|c| + hypot(|u|, |v|)) / s
    with s the arc's own incidence sine at mid-range, m), zeros with no arcs.

    (Sliding along the arc with the heading's rounding moves a pose along the walls: that part
    of the position error reproduces the readings and is left out of the reading error.)"""
    sliding = position = reading = 0.0
    for kind, cols, incidence in incidences:
        if kind != "arc":
            continue
        basis = np.asarray(cols["basis"], dtype=float)
        axes = np.hypot(np.hypot(*basis[:, 0].T), np.hypot(*basis[:, 1].T))
        c = np.hypot(*np.asarray(cols["center"], dtype=float).T)
        sliding = max(sliding, float(axes.max()))
        position = max(position, UNIT_ROUNDOFF * float((c + (1.0 + 2.0 * math.pi) * axes).max()))
        reading = max(reading, UNIT_ROUNDOFF * float(((c + axes) / np.maximum(incidence, 1e-300)).max()))
    return sliding, position, reading


def warning(conditioning: dict) -> str | None:
    """A one-line warning when the estimate exceeds ``tolerance.CONDITIONING``, else None."""
    if not conditioning["relative"] > tol.CONDITIONING:
        return None
    why = []
    if conditioning["heading"] > tol.CONDITIONING:
        if 2.0 * conditioning["rounding"] / conditioning["chord"] > tol.CONDITIONING:
            why.append(f"the readings' hit points are only {conditioning['chord']:.3g} m apart in the body frame")
        else:
            why.append("the readings' hit chord runs nearly straight across two parallel walls")
    if conditioning["grazing_sin"] < 1e-3:
        why.append(f"a ray grazes its wall (incidence sine {conditioning['grazing_sin']:.2g})")
    if conditioning.get("sliding", 0.0) * UNIT_ROUNDOFF > conditioning["rounding"] * conditioning["heading_condition"]:
        why.append(f"two walls are so nearly parallel that poses slide along them by {conditioning['sliding']:.3g} m per radian")
    gain = conditioning.get("pose_gain", 0.0)
    if gain * conditioning["reading"] > 0.5 * conditioning["position"]:
        why.append(f"an isolated pose barely moves its readings (as little as {1.0 / gain:.2g} m per metre: "
                   "walls nearly parallel along a direction no reading sees)")
    if not why:
        why.append(f"the map lies {conditioning['rounding'] / UNIT_ROUNDOFF:.3g} m from (0, 0)")
    return (
        "ill-conditioned query: " + " and ".join(why) + f"; poses are good to about {conditioning['position']:.2g} m "
        f"and {conditioning['heading']:.2g} rad, readings reproduced to {conditioning['reading']:.2g} m "
        f"(relative {conditioning['relative']:.2g}, over the {tol.CONDITIONING:g} tolerance)"
    )
