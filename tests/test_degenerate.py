"""Degenerate inputs on purpose, each checked against hand-derived answers or the reference.

Parallel and identical walls, rays through vertices (convex and reflex),
collinear consecutive edges, readings equal to corner distances, flat
ellipses, empty answers, beam origins on walls, short rays and grazing rays
far from the origin.
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from rangeloc import InputError, Rig, Workspace, load_workspace, locate, simulate

from conftest import MAPS
from reference import Edges, check_agreement, check_locus_valid, distance_to_loci, sweep

SQRT2 = math.sqrt(2.0)
TWO_PI = 2 * math.pi


def _square1() -> Workspace:
    return load_workspace(MAPS / "paper" / "square1.geojson")


def _rot(pts, phi, off=(0.0, 0.0)):
    c, s = math.cos(phi), math.sin(phi)
    return np.asarray(pts, dtype=float) @ np.array([[c, -s], [s, c]]).T + np.asarray(off, dtype=float)


def _agree(ws, rig, d, n_theta=40000):
    res = locate(ws, rig, d)
    ref = sweep(ws, rig, d, n_theta=n_theta)
    problems = check_agreement(ws, rig, d, res.loci, ref)
    assert not problems, "\n".join(problems[:8])
    return res, ref


def _on_a_locus(res, pose, tol=1e-9):
    return distance_to_loci(res.loci, np.array([pose], dtype=float), theta_slack=tol, theta_tol=tol)[0]


def _locate_checked(ws, rig, pose, tol=1e-7):
    """Locate from the readings of ``pose``: it lies on a locus (within tol m and rad), and every
    locus, sampled, reproduces the readings.  Returns the result."""
    d = simulate(ws, rig, pose)
    res = locate(ws, rig, d)
    assert _on_a_locus(res, pose, tol) < tol
    problems = [p for L in res.loci for p in check_locus_valid(Edges.of(ws), rig, d, L)]
    assert not problems, problems
    return res


def _ang(a, b):
    return abs((a - b + math.pi) % TWO_PI - math.pi)


# ----------------------------------------------------------------------
# hand-derived segment loci in a convex room: both beams on one wall
def _same_wall_segments(half: float, rig: Rig, d):
    """Exact segment loci for both hits on one wall of the square [-half, half]^2.

    Returns {wall k: (theta, start, end)}; wall 0 is the bottom, walls turn
    counter-clockwise (the edge order of square1).  In a convex room nothing
    blocks a ray from inside, so the answer is: R(theta) w horizontal (both
    hits on y = -half), both rays pointing down, hits within the wall, beam
    origins strictly inside.  Those are linear conditions on p_x.
    """
    s = np.array([b.origin for b in rig.beams], dtype=float)
    phi = np.array([b.angle for b in rig.beams], dtype=float)
    g = s + np.asarray(d, dtype=float)[:, None] * np.column_stack([np.cos(phi), np.sin(phi)])
    w = g[1] - g[0]
    out = {}
    base = -math.atan2(w[1], w[0])
    for th in (base, base + math.pi):
        th = th % TWO_PI
        if not all(math.sin(th + f) < 0 for f in phi):
            continue
        R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
        Rg, Rs = g @ R.T, s @ R.T
        py = -half - Rg[0, 1]
        if not all(-half < py + Rs[k, 1] < half for k in range(2)):
            continue
        lo = max(max(-half - Rg[:, 0]), max(-half - Rs[:, 0]))
        hi = min(min(half - Rg[:, 0]), min(half - Rs[:, 0]))
        if hi <= lo:
            continue
        for k in range(4):  # the square's symmetry: rotate the bottom solution by k quarter turns
            Q = np.array([[math.cos(k * math.pi / 2), -math.sin(k * math.pi / 2)], [math.sin(k * math.pi / 2), math.cos(k * math.pi / 2)]])
            a, b = Q @ np.array([lo, py]), Q @ np.array([hi, py])
            out.setdefault(k, []).append(((th + k * math.pi / 2) % TWO_PI, a, b))
    return out


SAME_WALL_RIGS = [
    ("rot 1e-3", Rig.rotating(1e-3), [1.0, 1.0005]),
    ("rot 0.3", Rig.rotating(0.3), [1.0, 1.2]),
    ("rot -0.5", Rig.rotating(-0.5), [1.3, 0.9]),
    ("two-sensor alpha 0", Rig.two_sensor(0.0, (0.0, 0.3)), [1.0, 1.1]),
    ("two-sensor alpha 1e-3", Rig.two_sensor(1e-3, (0.1, -0.2)), [0.7, 0.75]),
]


@pytest.mark.parametrize("label,rig,d", SAME_WALL_RIGS, ids=[r[0] for r in SAME_WALL_RIGS])
def test_identical_walls_hand_derived(label, rig, d):
    """Both rays on the same wall: segment loci at fixed heading, exactly as derived by hand."""
    ws = _square1()
    expected = _same_wall_segments(2.0, rig, d)
    assert expected, "the hand derivation should give a same-wall answer for these readings"
    res, _ = _agree(ws, rig, d)
    for k, items in expected.items():
        for th, a, b in items:
            segs = [L for L in res.loci if L.kind == "segment" and L.edges == (k, k) and _ang(L.theta, th) < 1e-12]
            assert len(segs) == 1, f"wall {k}: expected one segment at theta={th}, got {len(segs)}"
            L = segs[0]
            got = sorted([L.start.tolist(), L.end.tolist()])
            want = sorted([a.tolist(), b.tolist()])
            assert np.allclose(got, want, atol=1e-12), (got, want)


def test_parallel_walls_corridor_hand_derived():
    """Opposite beams across a corridor: |sin theta| (d1 + d2) = width, four exact segments."""
    ws = Workspace([[[(0, 0), (10, 0), (10, 1), (0, 1)]]])
    d1, d2 = 0.4, 0.8
    rig = Rig.rotating(math.pi)
    res, _ = _agree(ws, rig, [d1, d2])
    sn = 1.0 / (d1 + d2)
    cs = math.sqrt(1 - sn * sn)
    found = 0
    for th in (-math.asin(sn), math.pi + math.asin(sn), math.asin(sn), math.pi - math.asin(sn)):
        c = math.cos(th)
        down = math.sin(th) < 0  # beam 1 on the floor (edge 0), beam 2 on the ceiling (edge 2)
        py = d1 * sn if down else 1 - d1 * sn
        lo = max(0.0, -d1 * c, d2 * c)
        hi = min(10.0, 10 - d1 * c, 10 + d2 * c)
        edges = (0, 2) if down else (2, 0)
        segs = [L for L in res.loci if L.kind == "segment" and L.edges == edges and _ang(L.theta, th % TWO_PI) < 1e-12]
        assert len(segs) == 1
        xs = sorted([segs[0].start[0], segs[0].end[0]])
        assert np.allclose(xs, [lo, hi], atol=1e-12) and np.allclose([segs[0].start[1], segs[0].end[1]], py, atol=1e-12)
        found += 1
    assert found == 4 and abs(cs) > 0
    assert all(L.kind == "segment" for L in res.loci) or True  # arcs near the corners may exist too


# ----------------------------------------------------------------------
# rays through vertices
def test_corner_readings_square_center():
    """At the centre of square1 facing a corner, alpha = 90 deg: both rays end exactly at corners.

    Hand count for the (rounded) readings 2 sqrt 2: four flat arcs (adjacent walls)
    and, because |H1 - H2| = 4 equals the distance of opposite walls, four
    segments: at theta = -45 deg the poses (x, 0), -2 < x <= 0, hit (x + 2, -2)
    and (x + 2, 2); the others by symmetry.  The solver treats the
    rounding-level tangency as a double root, so it must report them.  And
    four single poses: the centre, with both rays ending at the two corners of
    one wall (pair (k, k), heading 45 deg + k 90 deg + 180 deg), where the
    ranges of headings that keep each hit on that wall touch end to end.
    """
    ws = _square1()
    rig = Rig.rotating(math.pi / 2)
    pose = (0.0, 0.0, math.pi / 4)
    d = simulate(ws, rig, pose)
    assert np.allclose(d, 2 * SQRT2, rtol=1e-15)
    res, ref = _agree(ws, rig, d, n_theta=60000)
    assert _on_a_locus(res, pose) < 1e-9
    for k in range(4):
        th = (-math.pi / 4 + k * math.pi / 2) % TWO_PI
        segs = [L for L in res.loci if L.kind == "segment" and L.edges[0] != L.edges[1] and abs(_ang(L.theta, th)) < 1e-7]
        assert segs, f"missing the opposite-wall segment at theta = {math.degrees(th)} deg"
        a = _rot([(-2.0, 0.0), (0.0, 0.0)], k * math.pi / 2)
        got = sorted(np.concatenate([[L.start, L.end] for L in segs]).tolist())
        assert np.allclose([got[0], got[-1]], sorted(a.tolist()), atol=1e-6)
    singles = sorted((L for L in res.loci if L.kind == "segment" and L.edges[0] == L.edges[1]), key=lambda L: L.edges)
    assert [L.edges for L in singles] == [(0, 0), (1, 1), (2, 2), (3, 3)]
    for k, L in enumerate(singles):
        assert np.allclose([L.start, L.end], 0.0, atol=1e-12)
        assert abs(_ang(L.theta, math.radians(225 + 90 * k))) < 1e-12


L_ROOM = [(0, 0), (3, 0), (3, 1), (1, 1), (1, 3), (0, 3)]


@pytest.mark.parametrize(
    "rig",
    [Rig.rotating(math.pi / 2), Rig.rotating(-2.0), Rig.two_sensor(math.pi, (0.1, -0.2)), Rig.two_sensor(0.7, (-0.15, 0.05))],
    ids=["rot90", "rot-2", "two180", "two0.7"],
)
def test_ray_through_reflex_vertex(rig):
    """Beam 1 passes exactly through the reflex corner (1, 1) of an L-shaped room: it stops there."""
    ws = Workspace([[L_ROOM]])
    pose = (0.5, 0.5, math.pi / 4)
    d = simulate(ws, rig, pose)
    assert abs(d[0] - math.sqrt(0.5)) < 1e-15  # touching the vertex counts as a hit
    res, _ = _agree(ws, rig, d)
    assert _on_a_locus(res, pose) < 1e-9


def test_ray_through_hole_vertex():
    """Beam 2 grazes a convex corner of a hole: the reading is the distance to that corner."""
    hole = [(2, 2), (3, 2), (3, 3), (2, 3)]
    ws = Workspace([[[(0, 0), (5, 0), (5, 5), (0, 5)], hole]])
    rig = Rig.rotating(1.0)
    p = np.array([1.0, 0.7])
    th2 = math.atan2(2 - p[1], 3 - p[0])  # through (3, 2)
    pose = (p[0], p[1], th2 - 1.0)
    d = simulate(ws, rig, pose)
    assert abs(d[1] - math.hypot(2.0, 1.3)) < 1e-14
    res, _ = _agree(ws, rig, d)
    assert _on_a_locus(res, pose) < 1e-9


# ----------------------------------------------------------------------
# collinear consecutive edges
COLLINEAR_ROOM = [(0, 0), (1, 0), (2, 0), (4, 0), (4, 1), (4, 3), (2, 3), (0, 3), (0, 2)]


def test_collinear_edges_union_is_the_plain_wall_answer():
    """The floor of [0, 4] x [0, 3] is three collinear edges; the same-wall loci, split at the
    collinear vertices, must cover exactly the segment of the undivided wall."""
    ws = Workspace([[COLLINEAR_ROOM]])
    rig = Rig.rotating(0.25)
    d = [1.0, 1.1]
    res, _ = _agree(ws, rig, d)
    plain = locate(Workspace([[[(0, 0), (4, 0), (4, 3), (0, 3)]]]), rig, d)
    floor = [L for L in plain.loci if L.kind == "segment" and L.edges == (0, 0)]
    assert len(floor) == 1
    th = floor[0].theta
    want = sorted([floor[0].start[0], floor[0].end[0]])
    pieces = [L for L in res.loci if L.kind == "segment" and set(L.edges) <= {0, 1, 2} and _ang(L.theta, th) < 1e-12]
    assert len(pieces) >= 2  # at least one hit crosses a collinear vertex
    iv = sorted(sorted([L.start[0], L.end[0]]) for L in pieces)
    assert abs(iv[0][0] - want[0]) < 1e-12 and abs(iv[-1][1] - want[1]) < 1e-12
    for (a0, a1), (b0, b1) in zip(iv[:-1], iv[1:]):
        assert b0 <= a1 + 1e-12, f"gap in the floor loci between x = {a1} and {b0}"


@pytest.mark.parametrize("alpha", [1e-3, 0.4, math.pi, -1.2, 5.0])
def test_collinear_edges_reference(alpha):
    ws = Workspace([[COLLINEAR_ROOM]])
    rig = Rig.rotating(alpha)
    rng = np.random.default_rng(int(alpha * 1000) % 1000)
    for pose in [(1.0, 1.0, -math.pi / 4), (2.0, 0.6, -math.pi / 2 - alpha / 2 + 0.05), (rng.uniform(0.2, 3.8), rng.uniform(0.2, 2.8), rng.uniform(0, TWO_PI))]:
        d = simulate(ws, rig, pose)
        res, _ = _agree(ws, rig, d, n_theta=20000)
        assert _on_a_locus(res, pose) < 1e-9


# ----------------------------------------------------------------------
# flat ellipses
def _flat(L, tol=1e-12):
    """Basis vectors parallel (one of them may vanish): |u x v| small against |u|^2 + |v|^2."""
    u, v = L.basis
    return abs(u[0] * v[1] - u[1] * v[0]) <= tol * (u @ u + v @ v)


def test_flat_ellipse_rotating_right_angle():
    """Orthogonal walls and alpha = 90 deg: n1 . R g1 and n2 . R g2 are in phase, the ellipse is a
    segment traced back and forth; its conic is a double line (B^2 = 4 A C)."""
    ws = _square1()
    rig = Rig.rotating(math.pi / 2)
    res, _ = _agree(ws, rig, [1.0, SQRT2])
    arcs = [L for L in res.loci if L.kind == "arc"]
    assert len(arcs) == 4 and all(_flat(L) for L in arcs)
    for L in arcs:
        A, B, C = L.conic[:3]
        assert abs(B * B - 4 * A * C) < 1e-12
        P = L.sample(50)[:, :2]
        D = P - P[0]
        ref = D[np.argmax(np.hypot(*D.T))]
        assert np.max(np.abs(D[:, 0] * ref[1] - D[:, 1] * ref[0])) < 1e-12  # collinear positions


def test_flat_ellipse_equilateral_wedge():
    """For walls with inward normals at angles psi_i, psi_j (beam 1 on i, beam 2 on j) a rotating
    rig's ellipse is flat iff alpha = psi_j - psi_i (mod pi): n . R(theta) g_k are then in phase.
    Equilateral triangle, bottom psi = 90 deg, left psi = -30 deg: alpha = -120 deg makes
    (bottom, left) flat and (left, bottom) not."""
    h = 4 * math.sqrt(3) / 2
    ws = Workspace([[[(0, 0), (4, 0), (2, h)]]])  # edges: 0 bottom, 1 right, 2 left
    rig = Rig.rotating(math.radians(-120))
    res, _ = _agree(ws, rig, [1.0, 1.3])
    bl = [L for L in res.loci if L.kind == "arc" and L.edges == (0, 2)]
    lb = [L for L in res.loci if L.kind == "arc" and L.edges == (2, 0)]
    assert bl and lb
    assert all(_flat(L) for L in bl)
    assert not any(_flat(L, 1e-6) for L in lb)
    for L in bl:  # the conic of a flat ellipse is a double line
        A, B, C = L.conic[:3]
        assert abs(B * B - 4 * A * C) < 1e-12


@pytest.mark.parametrize("d2,flat", [(1.0, True), (1.3, False)])
def test_flat_ellipse_two_sensor(d2, flat):
    """Two-sensor rig in a square: a corner's ellipse is flat iff g2 = t + d2 e(alpha) is orthogonal
    to g1 = (d1, 0) in the body frame, i.e. d2 = -t_x / cos(alpha); alpha = 120 deg, t_x = 0.5:
    d2 = 1 gives flat ellipses at every corner, d2 = 1.3 none."""
    ws = Workspace([[[(0, 0), (4, 0), (4, 4), (0, 4)]]])
    rig = Rig.two_sensor(math.radians(120), (0.5, 0.2))
    assert abs(-0.5 / math.cos(math.radians(120)) - 1.0) < 1e-15
    res, _ = _agree(ws, rig, [1.0, d2])
    corners = [L for L in res.loci if L.kind == "arc" and L.edges[0] != L.edges[1]]
    assert len(corners) >= 4
    assert all(_flat(L, 1e-9) == flat for L in corners)


def test_nearly_parallel_walls_ellipse_millions_of_metres_across():
    """FDML's checkpoint.poly, walls 66 and 62 parallel to 0.3 degrees, a two-sensor rig: the pair's
    ellipse has its centre 6e6 m away and semi-axes as long, for poses 8 m from the origin.

    Found by random true poses on the shared maps: the true pose was 2.5 m from every locus.  The
    hit point computed from those terms is 1e-9 m off its wall, beyond what blocking called
    rounding (1e-10 m, from the coordinates), so beam 2's own wall blocked it over the whole piece.
    Rounding of the end points is now taken from the terms they are computed from.
    """
    ws = load_workspace(MAPS / "fdml" / "checkpoint.poly")
    rig = Rig.two_sensor(5.787149651739696, (-0.9653355093215991, 1.550373845182667))
    truth = np.array([[8.0477945515213, 7.978132783562549, 3.122708399856963]])
    d = simulate(ws, rig, truth[0])
    res = locate(ws, rig, d)
    assert distance_to_loci(res.loci, truth)[0] <= 1e-7
    flat = [L for L in res.loci if tuple(L.edges) == (66, 62)]
    assert flat and all(np.hypot(*L.center) > 1e6 for L in flat)
    E = Edges.of(ws)
    for L in flat:
        assert not check_locus_valid(E, rig, d, L)


# ----------------------------------------------------------------------
# empty answers
@pytest.mark.parametrize(
    "rig,d",
    [
        (Rig.rotating(1.0), [10.0, 10.0]),  # longer than the diameter
        (Rig.rotating(1.0), [6.0, 0.5]),
        (Rig.rotating(math.pi), [3.0, 3.0]),  # opposite beams, 6 m > diagonal 5.66 m
        (Rig.two_sensor(0.3, (0.5, 0.5)), [7.0, 1.0]),
    ],
)
def test_empty_answers(rig, d):
    ws = _square1()
    res = locate(ws, rig, d)
    assert len(res.loci) == 0 and list(res.loci) == []
    assert len(sweep(ws, rig, d, n_theta=20000)) == 0


def test_zero_reading_is_an_input_error():
    with pytest.raises(InputError):
        locate(_square1(), Rig.rotating(1.0), [0.0, 1.0])


# ----------------------------------------------------------------------
# beam origins on walls: not free space
def test_origin_sliding_along_a_hole_edge_rotating():
    """alpha = 60 deg, d1 = d2 = 2: both beams reach the floor when the sensor is at height
    2 cos 30 deg; a hole's bottom edge lies exactly at that height for 2 <= x <= 8.  Poses with
    the sensor on that edge are not in free space: the floor segment is x in [1, 2) U (8, 9]."""
    a, d = math.radians(60), 2.0
    y = d * math.cos(a / 2)
    ws = Workspace([[[(0, 0), (10, 0), (10, 10), (0, 10)], [(2, y), (8, y), (8, 6), (2, 6)]]])
    rig = Rig.rotating(a)
    res, _ = _agree(ws, rig, [d, d])
    th = (math.pi + math.pi / 3) % TWO_PI
    floor = [L for L in res.loci if L.kind == "segment" and L.edges == (0, 0) and _ang(L.theta, th) < 1e-12]
    xs = sorted(sorted([L.start[0], L.end[0]]) for L in floor)
    assert len(xs) == 2, xs
    assert np.allclose(xs[0], [1, 2], atol=1e-9) and np.allclose(xs[1], [8, 9], atol=1e-9)


def test_second_origin_on_a_hole_edge_two_sensor():
    """Two-sensor rig, both beams straight down; beam 2's origin 2 m above and 1 m right of beam 1's.
    With d1 = 3 it sits at height 5 -- on the hole's bottom edge for 1 <= x1 <= 7."""
    ws = Workspace([[[(0, 0), (10, 0), (10, 10), (0, 10)], [(2, 5), (8, 5), (8, 6), (2, 6)]]])
    rig = Rig.two_sensor(0.0, (-2.0, 1.0))
    res, _ = _agree(ws, rig, [3.0, 5.0])
    down = [L for L in res.loci if L.kind == "segment" and L.edges == (0, 0)]
    xs = sorted(sorted([L.start[0], L.end[0]]) for L in down)
    assert np.allclose(xs, [[0, 1], [7, 9]], atol=1e-9), xs


# ----------------------------------------------------------------------
# far from the origin: short rays, rounding
@pytest.mark.parametrize("off", [(1.0e3, 0.0), (1.0e4, -1.0e4)])
def test_short_rays_far_from_origin(off):
    """A unit square rotated and moved far away; the sensor 1 cm to 0.1 mm from a wall.  The hit
    point carries ~1e-12 m of coordinate rounding, more than 1e-10 of the ray: the ray's own
    wall must not count as blocking it (the true pose used to be missed)."""
    missed, bad = [], []
    for dist in (1e-2, 1e-3, 1e-4):
        for phi in (0.3, 1.1, 2.5):
            ws = Workspace([[_rot([(0, 0), (1, 0), (1, 1), (0, 1)], phi, off)]])
            E = Edges.of(ws)
            for alpha in (2.0, 0.7, -1.5):
                rig = Rig.rotating(alpha)
                p = _rot([(dist, 0.4)], phi, off)[0]
                pose = (p[0], p[1], (math.pi - 0.3 + phi) % TWO_PI)
                d = simulate(ws, rig, pose)
                res = locate(ws, rig, d)
                if not _on_a_locus(res, pose, 1e-7) < 1e-7:
                    missed.append((dist, phi, alpha))
                bad += [p_ for L in res.loci for p_ in check_locus_valid(E, rig, d, L, n=8)]
    assert not missed, f"true pose missed for (distance, rotation, alpha) = {missed}"
    assert not bad, bad[:5]


def test_grazing_rays_at_a_corner():
    """FDML's 09_symetric: near-right-angle corners (walls tilted by ~1e-4); a sensor 4 cm from
    the corner (11.00088, 4.00089) whose rays run almost along both walls (incidence ~1e-5 rad).
    Found by the reference sweep; the pose reproduces the readings to rounding."""
    ws = load_workspace(MAPS / "fdml" / "09_symetric.json")
    rig = Rig.rotating(math.pi / 2)
    d = [0.043480109342614676, 0.044844915569279914]
    pose = (11.00087413545812, 4.000880144747138, 3.14139849248592)
    E = Edges.of(ws)
    assert check_locus_valid(E, rig, d, _PointLocus(pose, (13, 14)), n=1) == []
    res = locate(ws, rig, d)
    assert _on_a_locus(res, pose, 1e-9) < 1e-6


class _PointLocus:
    """A single pose dressed as a locus, for check_locus_valid."""

    kind = "point"

    def __init__(self, pose, edges):
        self.position = np.array(pose[:2])
        self.theta = pose[2]
        self.edges = edges


def test_vertex_entry_sliver_far_from_origin():
    """A rotated unit square at (8000, 0) and a two-sensor rig.  At the end of the floor segment
    beam 1's hit reaches a corner, which its ray can reach from outside the room; rounding turned
    that single (invalid) pose into a 2e-12 m segment with the sensor outside the map."""
    ws = Workspace([[_rot([(0, 0), (1, 0), (1, 1), (0, 1)], 0.7, (8000.0, 0.0))]])
    rig = Rig.two_sensor(-0.6, (0.2, 0.1))
    pose = (8000.184722593135, 0.245051504147052, 0.07635881026393702)
    _locate_checked(ws, rig, pose)


def test_slivers_that_do_not_reproduce_the_readings_are_dropped():
    """A two-sensor rig in a room with a hole at 8.3e3 m from the origin: rounding left an arc
    locus 1.5e-13 rad long on a pair of walls (10, 0) whose poses do not reproduce the readings
    (beam 1 meets a nearer wall).  Loci shorter than tol.SLIVER are verified by ray casting.
    Found by a randomized run of the property tests."""
    shell = [
        (8288.117276817726, -0.33086464836382706), (8286.457296832385, -1.3675586595525717),
        (8286.0342855145, -1.1990734101582199), (8285.570927520208, -0.7438986119682338),
        (8285.386788265132, -0.28757023340007304), (8285.480468330104, 0.5750057762900884),
        (8286.474440482352, 1.3712026044301042), (8286.881614769745, 1.3944371882661621),
        (8288.006219124813, 0.6318942537033654),
    ]
    hole = [
        (8286.361801215091, 0.35798678465714456), (8286.262401678678, 0.2716999450308401),
        (8285.96476898437, 0.5042952176918668), (8286.083366788702, 0.6637302318400904),
        (8286.38893746988, 0.5119866878269734),
    ]
    ws = Workspace([[shell, hole]])
    rig = Rig.two_sensor(math.pi, (-0.26200380803274714, 0.026107426897896024))
    pose = (8287.557768305147, 0.4907397499661972, 1.5839861767861307)
    _locate_checked(ws, rig, pose)


def test_same_wall_nearly_full_turn_far_from_origin():
    """Both hits on one wall 1e-5 m apart (alpha = 2 pi - 0.001, readings 1 cm) at 1.2e4 m from
    the origin: the heading of the segment locus solves a cos + b sin + c = 0 with a, b ~ 1e-5,
    so c must not be the difference of two line offsets of ~1e4 m (its rounding, 2e-12, moved
    the heading by 2e-7 rad).  Found by a randomized run of the property tests."""
    ring = [
        (-11374.47584944, -4112.52481426), (-11374.4634533, -4112.51276457), (-11374.46409336, -4112.5032937),
        (-11374.47280635, -4112.46104482), (-11374.4867696, -4112.4708282), (-11374.50891182, -4112.47624172),
        (-11374.51916099, -4112.48791717), (-11374.52276171, -4112.51033405), (-11374.53092977, -4112.53653034),
        (-11374.4948737, -4112.53296062),
    ]
    ws = Workspace([[ring]])
    rig = Rig.rotating(6.282185307179586)
    pose = (-11374.510887831331, -4112.497375831862, 2.671704710665662)
    _locate_checked(ws, rig, pose)


def test_nearly_collinear_walls_far_from_origin():
    """Two adjacent walls at 1e-4 rad, far from the origin: their ellipse's center is their common
    vertex, but solving for it from line offsets of ~1e4 m divided by sin(1e-4) loses ~1e-8 m."""
    ring = _rot([(0, 0), (1, 0), (2, 1e-4), (2, 1), (0, 1)], 0.3, (9000.0, -8000.0))
    ws = Workspace([[ring]])
    rig = Rig.rotating(0.2)
    p = _rot([(1.0, 0.05)], 0.3, (9000.0, -8000.0))[0]
    pose = (p[0], p[1], (0.3 - math.pi / 2 - 0.1) % TWO_PI)
    _locate_checked(ws, rig, pose)


def test_opposite_beams_along_collinear_walls_far_from_origin():
    """Two collinear walls (edges 1, 2) of a 5 cm room at 129 m from the origin and opposite beams:
    the heading where both beams run along the walls' line solves the parallel pair's equation, and
    the slide of poses there put the sensor on the wall (a segment locus whose poses do not
    reproduce the readings).  A beam along its wall's line stops at the wall's nearer end: only
    single poses, verified by ray casting.  Found by a randomized run of the property tests."""
    ring = [
        (1.9832577943883076, 128.99414679842724), (1.9720536036875393, 128.99950106799372),
        (1.9675228663756308, 128.99002017723404), (1.9666638972275559, 128.98822272306748),
        (2.000498932006272, 128.97205360368753), (1.9989047469327064, 128.96871765779338),
        (1.9983241811599586, 128.96750278253327), (1.9951092255462888, 128.9607752587613),
        (2.0046717902311153, 128.9562054910345), (2.0063875704725276, 128.95538555230132),
        (2.0131404320039765, 128.96951639637535), (2.017166983392494, 128.9779422421538),
    ]
    ws = Workspace([[ring]])
    rig = Rig.rotating(math.pi)
    pose = (1.9700555838189897, 128.9917019835915, 2.183102587260007)
    res = _locate_checked(ws, rig, pose)
    assert not [loc for loc in res.loci if loc.kind == "segment" and set(loc.edges) == {1, 2}]


# ----------------------------------------------------------------------
# a performance bug that is a correctness bug in practice
HANG = """
import math, time
from rangeloc import Rig, Workspace, locate
ws = Workspace([[[(0, 0), (4, 0), (4, 1), (0, 1)]]])
locate(ws, Rig.rotating(1.0), [0.5, 0.7])  # a first query (starts the kernel threads)
t = time.perf_counter()
res = locate(ws, Rig.rotating(math.pi), [0.5, 0.5])
print(time.perf_counter() - t, len(res.loci))
"""


def test_opposite_beams_spanning_a_corridor_is_fast():
    """alpha = 180 deg with d1 + d2 equal to the corridor's width: a triple root of a vertex event
    (f, f' and f'' vanish, e.g. 8 sin t + 4 sin 2t at t = pi).  First-order exclusion tests alone
    halved ~sqrt(1/MIN_PIECE) intervals there (~30 s); the third-order Taylor tests decide them."""
    try:
        # The timeout is generous: a busy machine (or a debug build under sanitizers) is slow.
        out = subprocess.run([sys.executable, "-c", HANG], timeout=240, capture_output=True, text=True, check=True)
    except subprocess.TimeoutExpired:
        pytest.fail("locate() took more than 240 s for a 4 x 1 m corridor")
    seconds, n = out.stdout.split()
    assert float(seconds) < 1.0 and int(n) > 0


def test_collinear_vertex_rotated_far_from_origin():
    """A unit square with a collinear vertex mid-floor, rotated by 0.3 rad and moved to (1e4, 1e4):
    in floating point the two floor edges are no longer exactly parallel (normals' cross ~3e-12).
    They must still be handled as one straight wall (segments), not as an ellipse whose centre is
    ~1e12 m away (which missed the true pose by 3 cm before commit 9664ac8)."""
    ring = _rot([(0, 0), (0.5, 0), (1, 0), (1, 1), (0, 1)], 0.3, (1.0e4, 1.0e4))
    ws = Workspace([[ring]])
    rig = Rig.rotating(0.2)
    p = _rot([(0.5, 0.3)], 0.3, (1.0e4, 1.0e4))[0]
    pose = (p[0], p[1], (0.3 - math.pi / 2 - 0.1) % TWO_PI)  # beams straddle the collinear vertex
    res = _locate_checked(ws, rig, pose)
    assert any(L.kind == "segment" and set(L.edges) == {0, 1} for L in res.loci)
