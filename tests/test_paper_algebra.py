"""The seed paper's algebra (Fogel, "Localization with Two Distance Measurements").

Local view: L1 is the x-axis, L2 passes through the origin; a rotating sensor
(beam 2 turned by alpha from beam 1) reads d1 on L1 and d2 on L2.  With
k = cos(alpha) d1 d2 and e = sqrt(d1^2 d2^2 - k^2) (= d1 d2 |sin alpha|) the
paper factors the locus polynomial into two conics, one per rotation sense,
each written as ``A x^2 + B y^2 + C x y + D`` -- note the paper's letters:
B multiplies y^2 and C the mixed term, while rangeloc's ``conic`` is
``[A, B, C, D, E, F]`` for ``A x^2 + B x y + C y^2 + D x + E y + F`` scaled to
A + C = 1.  The paper factor (A, B, C, D) is therefore rangeloc's
``[A, C, B, 0, 0, D] / (A + B)``.

Section 2 (orthogonal walls, L2 the y-axis):
    factor 1 = d1^2 x^2 + d2^2 y^2 + 2 e x y - k^2, factor 2 the same with -2 e.
Section 3.3 (L2: y = m2 x):
    A = d1^2 m2^2,
    B = d1^2 + d2^2 - 2k + d2^2 m2^2 +- 2 m2 e,
    C = 2 m2 (k - d1^2 -+ m2 e),
    D = k^2 - d1^2 d2^2 - k^2 m2^2 -+ 2 k m2 e      (upper signs: factor 1).

Which factor belongs to which rotation sense is fixed here by computation: a
counter-clockwise alpha in (0, pi) gives Section 2's factor 1 but Section 3.3's
factor 2, and -alpha the other one.  The two sections are consistent: as
m2 -> infinity (L2 turning into the y-axis), Section 3.3's factor 1 divided by
m2^2 tends to (d1^2, d2^2, -2e, -k^2), Section 2's factor 2 -- the paper's
labels simply differ between the sections.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rangeloc import Rig, Workspace, locate
from rangeloc.loci import conic_of
from rangeloc.traits import pair_ellipse


def _ke(d1, d2, alpha):
    k = math.cos(alpha) * d1 * d2
    return k, math.sqrt(max(d1 * d1 * d2 * d2 - k * k, 0.0))


def paper_orthogonal(d1, d2, alpha, which):
    """Section 2's factor ``which`` as (A, B, C, D) in the paper's lettering."""
    k, e = _ke(d1, d2, alpha)
    return d1**2, d2**2, (2 * e if which == 1 else -2 * e), -(k**2)


def paper_slope(d1, d2, alpha, m2, which):
    """Section 3.3's factor ``which`` (A1..D1 or A2..D2), paper lettering."""
    k, e = _ke(d1, d2, alpha)
    s = 1.0 if which == 1 else -1.0
    A = d1**2 * m2**2
    B = d1**2 + d2**2 - 2 * k + d2**2 * m2**2 + s * 2 * m2 * e
    C = 2 * m2 * (k - d1**2 - s * m2 * e)
    D = k**2 - d1**2 * d2**2 - k**2 * m2**2 - s * 2 * k * m2 * e
    return A, B, C, D


def to_rangeloc(f):
    """Paper (A x^2 + B y^2 + C xy + D) -> rangeloc [A, B, C, D, E, F] with A + C = 1."""
    A, B, C, D = f
    return np.array([A, C, B, 0.0, 0.0, D]) / (A + B)


def eq6(d1, d2, alpha, x, y):
    """The paper's Equation 6 / 16 (orthogonal walls)."""
    k, _ = _ke(d1, d2, alpha)
    return (
        d1**4 * x**4
        + (4 * k**2 - 2 * d1**2 * d2**2) * x**2 * y**2
        - 2 * d1**2 * k**2 * x**2
        + d2**4 * y**4
        - 2 * d2**2 * k**2 * y**2
        + k**4
    )


def _factor_value(f, x, y):
    A, B, C, D = f
    return A * x * x + B * y * y + C * x * y + D


READINGS = [(1.0, 1.5), (1.0, math.sqrt(2.0)), (2.0, 0.7)]
ALPHAS_DEG = [30.0, 70.0, 90.0, 120.0, 160.0]


# ----------------------------------------------------------------------
# the paper's own consistency (guards our transcription of the factors)
@pytest.mark.parametrize("d1,d2", READINGS)
@pytest.mark.parametrize("alpha_deg", ALPHAS_DEG)
def test_section2_factors_multiply_to_eq6(d1, d2, alpha_deg):
    a = math.radians(alpha_deg)
    rng = np.random.default_rng(7)
    x, y = rng.normal(size=(2, 50)) * 2
    f1 = _factor_value(paper_orthogonal(d1, d2, a, 1), x, y)
    f2 = _factor_value(paper_orthogonal(d1, d2, a, 2), x, y)
    P = eq6(d1, d2, a, x, y)
    assert np.allclose(f1 * f2, P, rtol=1e-12, atol=1e-10 * np.abs(P).max())


@pytest.mark.parametrize("d1,d2", READINGS)
@pytest.mark.parametrize("alpha_deg", [30.0, 70.0, 120.0])
def test_section33_tends_to_section2(d1, d2, alpha_deg):
    """m2 -> infinity: Section 3.3's factor 1 / m2^2 -> Section 2's factor 2 (and 2 -> 1)."""
    a = math.radians(alpha_deg)
    m2 = 1e7
    for which, other in ((1, 2), (2, 1)):
        f = np.array(paper_slope(d1, d2, a, m2, which)) / m2**2
        assert np.allclose(f, paper_orthogonal(d1, d2, a, other), rtol=1e-5, atol=1e-5)


# ----------------------------------------------------------------------
# rangeloc against the paper, directly on the traits layer
@pytest.mark.parametrize("d1,d2", READINGS)
@pytest.mark.parametrize("alpha_deg", ALPHAS_DEG)
def test_pair_ellipse_orthogonal(d1, d2, alpha_deg):
    for sign, which in ((1, 1), (-1, 2)):
        a = sign * math.radians(alpha_deg)
        g1 = np.array([d1, 0.0])
        g2 = d2 * np.array([math.cos(a), math.sin(a)])
        c, u, v = pair_ellipse(np.array([[0.0, 1.0]]), np.zeros(1), np.array([[1.0, 0.0]]), np.zeros(1), g1, g2)
        con = conic_of(c[0], np.stack([u[0], v[0]]))
        assert np.allclose(con, to_rangeloc(paper_orthogonal(d1, d2, a, which)), atol=1e-12)
        assert not np.allclose(con, to_rangeloc(paper_orthogonal(d1, d2, a, 3 - which)), atol=1e-6)


@pytest.mark.parametrize("m2", [0.5, 2.0, -1.3, 0.1])
@pytest.mark.parametrize("d1,d2", READINGS)
@pytest.mark.parametrize("alpha_deg", [30.0, 70.0, 120.0, 160.0])
def test_pair_ellipse_slope(m2, d1, d2, alpha_deg):
    beta = math.atan(m2)
    n2 = np.array([[-math.sin(beta), math.cos(beta)]])  # normal of y = m2 x
    for sign, which in ((1, 2), (-1, 1)):
        a = sign * math.radians(alpha_deg)
        g1 = np.array([d1, 0.0])
        g2 = d2 * np.array([math.cos(a), math.sin(a)])
        c, u, v = pair_ellipse(np.array([[0.0, 1.0]]), np.zeros(1), n2, np.zeros(1), g1, g2)
        con = conic_of(c[0], np.stack([u[0], v[0]]))
        assert np.allclose(con, to_rangeloc(paper_slope(d1, d2, a, m2, which)), atol=1e-12)
        assert not np.allclose(con, to_rangeloc(paper_slope(d1, d2, a, m2, 3 - which)), atol=1e-6)


# ----------------------------------------------------------------------
# rangeloc against the paper, through locate() on wedge workspaces
def _wedges(direction: float, R: float = 40.0):
    """The two upper wedges between the x-axis and the line through the origin at angle
    ``direction`` (in (0, pi)), as triangles: [(workspace, edge on L1, edge on L2), ...].

    Which rotation sense can put beam 1 on L1 and beam 2 on L2 depends on the side of L2 the
    sensor is on, so both sides are built; the conic is an algebraic identity, the same on both.
    """
    e = (R * math.cos(direction), R * math.sin(direction))
    right = Workspace([[[(0, 0), (R, 0), e]]], source="wedge right of L2")  # edge 0 on L1, edge 2 on L2
    left = Workspace([[[(0, 0), e, (-R, 0)]]], source="wedge left of L2")  # edge 2 on L1, edge 0 on L2
    return [(right, 0, 2), (left, 2, 0)]


def _wedge_arcs(direction, d1, d2, a):
    out = []
    for ws, e1, e2 in _wedges(direction):
        res = locate(ws, Rig.rotating(a), [d1, d2])
        out += [L for L in res.loci if L.kind == "arc" and L.edges == (e1, e2)]
    return out


@pytest.mark.parametrize("d1,d2", READINGS)
@pytest.mark.parametrize("alpha_deg", ALPHAS_DEG)
def test_locate_orthogonal_wedge(d1, d2, alpha_deg):
    for sign, which in ((1, 1), (-1, 2)):
        a = sign * math.radians(alpha_deg)
        arcs = _wedge_arcs(math.pi / 2, d1, d2, a)
        assert arcs, "a wedge at the origin must carry loci for each rotation sense"
        f = paper_orthogonal(d1, d2, a, which)
        want, other = to_rangeloc(f), to_rangeloc(paper_orthogonal(d1, d2, a, 3 - which))
        for L in arcs:
            assert np.allclose(L.conic, want, atol=1e-10)
            assert not np.allclose(L.conic, other, atol=1e-6)
            # the sampled poses satisfy the factor and the paper's quartic (Equation 6)
            P = L.sample(25)[:, :2]
            assert np.max(np.abs(_factor_value(f, P[:, 0], P[:, 1]))) < 1e-10 * (d1 * d2) ** 2
            assert np.max(np.abs(eq6(d1, d2, a, P[:, 0], P[:, 1]))) < 1e-9 * (d1 * d2) ** 4


@pytest.mark.parametrize("m2", [0.5, 2.0, -1.3, math.sqrt(3.0)])
@pytest.mark.parametrize("d1,d2", READINGS)
@pytest.mark.parametrize("alpha_deg", [30.0, 70.0, 120.0, 160.0])
def test_locate_slope_wedge(m2, d1, d2, alpha_deg):
    direction = math.atan(m2) if m2 > 0 else math.pi + math.atan(m2)
    for sign, which in ((1, 2), (-1, 1)):
        a = sign * math.radians(alpha_deg)
        arcs = _wedge_arcs(direction, d1, d2, a)
        assert arcs, "a wedge at the origin must carry loci for each rotation sense"
        f = paper_slope(d1, d2, a, m2, which)
        want, other = to_rangeloc(f), to_rangeloc(paper_slope(d1, d2, a, m2, 3 - which))
        scale = max(abs(c) for c in f)
        for L in arcs:
            assert np.allclose(L.conic, want, atol=1e-10)
            assert not np.allclose(L.conic, other, atol=1e-6)
            P = L.sample(25)[:, :2]
            assert np.max(np.abs(_factor_value(f, P[:, 0], P[:, 1]))) < 1e-10 * scale


def test_eq5_sign_note():
    """The README's note: Equation 5 prints + 2 cos(alpha) d1 d2, the derivation uses the law of
    cosines |p1 - p2|^2 = d1^2 + d2^2 - 2 k.  rangeloc's hit points obey the latter."""
    ws = Workspace([[[(0, 0), (10, 0), (10, 10), (0, 10)]]])
    d1, d2, a = 1.0, 1.5, math.radians(70.0)
    res = locate(ws, Rig.rotating(a), [d1, d2])
    k = math.cos(a) * d1 * d2
    for L in res.loci:
        w = L.witness()
        h1, h2 = np.array(w.hits)
        assert abs(np.sum((h1 - h2) ** 2) - (d1**2 + d2**2 - 2 * k)) < 1e-12
        assert abs(np.sum((h1 - h2) ** 2) - (d1**2 + d2**2 + 2 * k)) > 0.1
