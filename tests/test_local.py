"""The paper's local view: both ellipses, the paper's factors, the solver, the figure."""

from __future__ import annotations

import math

import numpy as np
import pytest
from PIL import Image

from rangeloc import Rig, Workspace, locate
from rangeloc.cli import main
from rangeloc.errors import InputError
from rangeloc.local import format_conic, local_view, paper_factors
from rangeloc.loci import conic_of
from rangeloc.style import COLORS

CASES = [
    (60.0, 1.0, 1.5, {"slope": 2.0}),
    (45.0, 1.0, math.sqrt(2), {"slope": 0.5}),
    (120.0, 2.0, 1.0, {"slope": -3.0}),
    (200.0, 1.0, 1.5, {"slope": 2.0}),  # alpha > pi: the paper's factor numbering flips
    (300.0, 1.0, 1.5, {}),  # L2 = y axis: Eq. 6
    (90.0, 1.0, 1.0, {}),  # both factors are double lines (k = 0)
    (180.0, 1.0, 1.5, {"angle": math.radians(100)}),  # both ellipses coincide
]


def conic_value(conic, pts):
    x, y = pts[..., 0], pts[..., 1]
    A, B, C, D, E, F = conic
    return A * x * x + B * x * y + C * y * y + D * x + E * y + F


@pytest.mark.parametrize("alpha,d1,d2,kw", CASES)
def test_paper_factors_are_the_two_ellipses(alpha, d1, d2, kw):
    v = local_view(math.radians(alpha), d1, d2, **kw)
    assert np.allclose(v.paper[v.paper_actual], v.actual.conic, atol=1e-12)
    assert np.allclose(v.paper[1 - v.paper_actual], v.mirrored.conic, atol=1e-12)
    th = np.linspace(0, 2 * math.pi, 50)
    for e in (v.actual, v.mirrored):
        p = e.position(th)
        assert np.abs(conic_value(e.conic, p)).max() < 1e-12
        assert np.abs(v.quartic(p[..., 0], p[..., 1])).max() < 1e-12
        assert np.allclose(e.center, 0.0)
        # The definition: hits on L1 (y = 0) and L2 at the readings, turned by sense * alpha.
        for t in th[:7]:
            q, h1, h2 = e.witness(t)
            assert abs(h1[1]) < 1e-12
            assert abs(-math.sin(v.beta) * h2[0] + math.cos(v.beta) * h2[1]) < 1e-12
            assert np.hypot(*(h1 - q)) == pytest.approx(d1) and np.hypot(*(h2 - q)) == pytest.approx(d2)
            a1, a2 = h1 - q, h2 - q
            turn = math.atan2(a1[0] * a2[1] - a1[1] * a2[0], a1 @ a2)
            assert math.remainder(turn - e.sense * math.radians(alpha), 2 * math.pi) == pytest.approx(0, abs=1e-9)


def test_paper_numbering():
    # General case: the +alpha ellipse is the paper's factor 2 for alpha in (0, pi) ...
    assert local_view(math.radians(60), 1, 1.5, slope=2).paper_actual == 1
    assert local_view(math.radians(240), 1, 1.5, slope=2).paper_actual == 0
    # ... and factor 1 of Eq. 6 (L2 the y axis), whose C1 = +2 sqrt(d1^2 d2^2 - k^2).
    v = local_view(math.radians(60), 1, 1.5)
    assert v.paper_actual == 0 and v.actual.conic[1] > 0
    assert v.slope == math.inf and v.k == pytest.approx(0.75)


def test_frames_and_inputs():
    a = local_view(1.0, 1.0, 1.5, slope=2.0)
    b = local_view(1.0, 1.0, 1.5, angle=math.atan(2.0))
    c = local_view(1.0, 1.0, 1.5, angle=math.atan(2.0) - math.pi)  # the same line
    assert np.allclose(a.actual.conic, b.actual.conic) and np.allclose(a.actual.conic, c.actual.conic)
    assert a.beta == pytest.approx(math.atan(2.0)) and a.slope == pytest.approx(2.0)
    assert local_view(1.0, 1.0, 1.5, slope=math.inf).beta == pytest.approx(math.pi / 2)
    # The mirrored ellipse is the actual one of -alpha.
    m = local_view(-1.0, 1.0, 1.5, slope=2.0)
    assert np.allclose(m.actual.conic, a.mirrored.conic)
    assert np.allclose(a.actual.conic, conic_of(a.actual.center, a.actual.basis))
    for bad in (dict(slope=0.0), dict(angle=math.pi), dict(slope=1.0, angle=1.0)):
        with pytest.raises(InputError):
            local_view(1.0, 1.0, 1.5, **bad)
    with pytest.raises(InputError):
        local_view(0.0, 1.0, 1.5)
    with pytest.raises(InputError):
        local_view(1.0, -1.0, 1.5)
    (f1, f2), which = paper_factors(1.0, 1.0, 1.5, math.pi / 2)
    assert which == 0 and f1[3] == f1[4] == 0


def test_format_conic():
    assert format_conic([0.418679, 0.983091, 0.581321, 0, 0, -0.00422716]) == "0.419x² + 0.983xy + 0.581y² − 0.00423 = 0"
    assert format_conic([1, 0, 0, -2, 0, 1]) == "x² − 2x + 1 = 0"
    assert format_conic([0.5, -1, 0.5, 0, 0, 0]) == "0.5x² − xy + 0.5y² = 0"


def wedge(beta: float, R: float = 5.0) -> Workspace:
    """A triangle with its corner at the origin: edge 0 on L1 (the x axis), edge 2 on L2."""
    return Workspace([[[(0, 0), (R, 0), (R * math.cos(beta), R * math.sin(beta))]]])


@pytest.mark.parametrize("alpha", [120.0, 60.0])
def test_solver_conics_match_local_view(alpha):
    v = local_view(math.radians(alpha), 1.0, 1.5, slope=2.0)
    ws = wedge(v.beta)
    found = 0
    for sense, ell in ((+1, v.actual), (-1, v.mirrored)):
        res = locate(ws, Rig.rotating(sense * math.radians(alpha)), [1.0, 1.5])
        for arc in (l for l in res.loci if l.kind == "arc" and l.edges == (0, 2)):
            assert np.allclose(arc.conic, ell.conic, atol=1e-12)
            found += 1
    assert found >= 1


def _png(path):
    with Image.open(path) as im:
        return np.asarray(im.convert("RGB")).astype(int)


def _orange_near(img, q, radius=2, tol=40):
    c, r = int(q[0]), int(q[1])
    win = img[max(r - radius, 0) : r + radius + 1, max(c - radius, 0) : c + radius + 1]
    return bool(np.any(np.all(np.abs(win - np.array([255, 127, 14])) <= tol, axis=-1)))


def test_local_figure_solid_is_plus_alpha_dashed_is_minus_alpha(tmp_path):
    plot = pytest.importorskip("rangeloc.plot")
    alpha = math.radians(120)
    v = local_view(alpha, 1.0, 1.5, slope=2.0)
    fig = plot.render_local(v, dpi=100, size=(6, 6.5))
    img = _png(plot.save_figure(fig, tmp_path / "local.png"))
    assert img.shape[:2] == (650, 600)
    ax = fig.axes[0]
    arts = {c.get_gid(): c for c in ax.collections}
    solid, dashed = arts["actual"], arts["mirrored"]
    assert solid.get_linestyle()[0][1] is None  # solid
    assert dashed.get_linestyle()[0][1] is not None  # dashed
    # What was drawn is the solver's conic: +alpha solid, -alpha dashed.
    ws = wedge(v.beta)
    arcs = {}
    for sense in (+1, -1):
        res = locate(ws, Rig.rotating(sense * alpha), [1.0, 1.5])
        arcs[sense] = [l for l in res.loci if l.kind == "arc" and l.edges == (0, 2)][0]
    for art, sense in ((solid, +1), (dashed, -1)):
        (line,) = art.polylines()
        assert np.abs(conic_value(arcs[sense].conic, line)).max() < 1e-9
        assert np.abs(conic_value(arcs[-sense].conic, line)).max() > 1e-2
    # Pixels: the solver's +alpha arc is covered by the solid line everywhere ...
    pts = arcs[+1].position(np.linspace(arcs[+1].theta_lo, arcs[+1].theta_hi, 40))
    assert all(_orange_near(img, q) for q in plot.data_to_pixel(ax, pts))
    # ... the whole dashed ellipse is dashed: orange on part of it only, away from the solid one.
    th = np.linspace(0, 2 * math.pi, 800, endpoint=False)
    pts = v.mirrored.position(th)
    px = plot.data_to_pixel(ax, pts)
    solid_px = plot.data_to_pixel(ax, v.actual.position(np.linspace(0, 2 * math.pi, 2000)))
    far = np.min(np.hypot(*(px[:, None, :] - solid_px[None, :, :]).transpose(2, 0, 1)), axis=1) > 6
    hit = np.array([_orange_near(img, q, radius=1) for q in px[far]])
    assert 0.3 < hit.mean() < 0.9, hit.mean()
    th2 = np.linspace(0, 2 * math.pi, 400, endpoint=False)
    assert all(_orange_near(img, q, radius=1) for q in plot.data_to_pixel(ax, v.actual.position(th2)))
    # Equations in the legend.
    texts = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any(t.startswith("+α") and format_conic(v.actual.conic) in t for t in texts)
    assert any(t.startswith("−α") and format_conic(v.mirrored.conic) in t for t in texts)
    # The chord bound holds for the full ellipses too.
    for art, e in ((solid, v.actual), (dashed, v.mirrored)):
        assert plot.chord_deviation(e.position, art.last_params[0], art.pixel_jacobian(), dense=24) <= 0.2


def test_local_cli(tmp_path, capsys):
    out = tmp_path / "l.png"
    rc = main(["local", "--alpha", "60", "--d1", "1", "--d2", "1.5", "--slope", "2", "--out", str(out), "--dpi", "80", "--size", "5,6"])
    assert rc == 0
    assert _png(out).shape[:2] == (480, 400)
    text = capsys.readouterr().out
    assert "+alpha" in text and "-alpha" in text
    rc = main(["local", "--alpha", "-45", "--d1", "1", "--d2", "2", "--angle", "110", "--out", str(tmp_path / "l.svg")])
    assert rc == 0 and (tmp_path / "l.svg").read_bytes().lstrip().startswith(b"<?xml")
    assert main(["local", "--alpha", "60", "--d1", "1", "--d2", "1.5", "--slope", "0", "--out", str(out)]) == 2
    assert "parallel" in capsys.readouterr().err
