"""Figures: rendered for real and checked pixel by pixel.

Every figure is saved, decoded with Pillow and compared with the geometry:
the locus colour must be where the solver's loci are, and nowhere else in
the axes (free space far from every locus, witness and legend stays grey).
"""

from __future__ import annotations

import math
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import shapely
from PIL import Image

from rangeloc import IsolatedPose, Result, Rig, load_workspace, locate, simulate
from rangeloc.cli import main
from rangeloc.errors import InputError
from rangeloc.loci import EllipticArc, Query, Segment
from rangeloc.style import COLORS

plot = pytest.importorskip("rangeloc.plot")


def rgb(hex_color: str) -> np.ndarray:
    h = hex_color.lstrip("#")
    return np.array([int(h[i : i + 2], 16) for i in (0, 2, 4)])


ORANGE = rgb(COLORS["locus"])
GREY = rgb(COLORS["free"])
RED = rgb(COLORS["point"])
GREEN = rgb(COLORS["witness"])


def load_png(path) -> np.ndarray:
    with Image.open(path) as im:
        im.load()
        assert im.format == "PNG"
        return np.asarray(im.convert("RGB")).astype(int)


def color_near(img: np.ndarray, colrow, color: np.ndarray, radius: int = 2, tol: int = 40) -> bool:
    """Whether some pixel within ``radius`` of (col, row) has ``color`` (each channel within ``tol``)."""
    c, r = int(colrow[0]), int(colrow[1])
    win = img[max(r - radius, 0) : r + radius + 1, max(c - radius, 0) : c + radius + 1]
    return bool(np.any(np.all(np.abs(win - color) <= tol, axis=-1)))


def locus_points(result: Result, per_locus: int = 7) -> np.ndarray:
    pts = []
    for l in result.loci:
        if isinstance(l, EllipticArc):
            pts.append(l.position(np.linspace(l.theta_lo, l.theta_hi, per_locus)))
        elif isinstance(l, Segment):
            s = np.linspace(0, 1, per_locus)[:, None]
            pts.append(l.start + s * (l.end - l.start))
        else:
            pts.append(np.atleast_2d(l.position))
    return np.vstack(pts)


def pixel_geometry(ax, artist) -> shapely.Geometry:
    """What an exact-curve or line-collection artist drew, as shapely lines in pixel space."""
    lines = artist.polylines() if hasattr(artist, "polylines") else artist.get_segments()
    return shapely.MultiLineString([shapely.LineString(plot.data_to_pixel(ax, np.asarray(l))) for l in lines])


def check_loci_pixels(img, fig, ax, workspace, result, arts, *, samples: int = 400, seed: int = 0):
    """Locus colour at the loci, grey free space far from loci / witnesses / walls / legend."""
    H, W, _ = img.shape
    # 1. The locus colour where the loci are.
    pts = locus_points(result)
    px = plot.data_to_pixel(ax, pts)
    for p, q in zip(pts, px):
        assert color_near(img, q, ORANGE), f"no locus colour near {p} (pixel {q})"
    # 2. Free space far from everything drawn: grey, never orange.
    x0, y0, x1, y1 = workspace.bounds
    rng = np.random.default_rng(seed)
    cand = np.column_stack([rng.uniform(x0, x1, 20 * samples), rng.uniform(y0, y1, 20 * samples)])
    cand = cand[workspace.contains(cand)]
    cpx = plot.data_to_pixel(ax, cand)
    keep = np.ones(len(cand), bool)
    drawn = [pixel_geometry(ax, arts["walls"])]
    for key in ("loci", "witness"):
        if key in arts:
            drawn.append(pixel_geometry(ax, arts[key]))
    if "points" in arts:
        drawn.append(shapely.multipoints(plot.data_to_pixel(ax, np.column_stack(arts["points"].get_data()))))
    if "witness" in arts:
        w = [l for l in ax.lines if l.get_gid() == "witness-origins"][0]
        drawn.append(shapely.multipoints(plot.data_to_pixel(ax, np.column_stack(w.get_data()))))
    far = shapely.points(cpx)
    for g in drawn:
        keep &= shapely.distance(g, far) > 7.0
    for leg in fig.legends:
        bb = leg.get_window_extent()
        inside = (cpx[:, 0] >= bb.x0 - 3) & (cpx[:, 0] <= bb.x1 + 3) & (H - cpx[:, 1] >= bb.y0 - 3) & (H - cpx[:, 1] <= bb.y1 + 3)
        keep &= ~inside
    free = cpx[keep][:samples]
    assert len(free) >= min(40, samples), "too few free-space samples"
    for q in free:
        c, r = int(q[0]), int(q[1])
        assert np.all(np.abs(img[r, c] - GREY) <= 2), f"pixel {q} should be free space, is {img[r, c]}"
    # 3. Every orange pixel of the axes is on a drawn locus (within half a line width + antialiasing).
    mask = np.all(np.abs(img - ORANGE) <= 30, axis=-1)
    rows, cols = np.nonzero(mask)
    centers = np.column_stack([cols + 0.5, rows + 0.5])
    off = np.ones(len(centers), bool)
    for leg in fig.legends:
        bb = leg.get_window_extent()
        off &= ~((centers[:, 0] >= bb.x0) & (centers[:, 0] <= bb.x1) & (H - centers[:, 1] >= bb.y0) & (H - centers[:, 1] <= bb.y1))
    centers = centers[off]
    if "loci" in arts:
        lw_px = arts["loci"].get_linewidth()[0] * fig.dpi / 72
        dist = shapely.distance(pixel_geometry(ax, arts["loci"]), shapely.points(centers))
        assert np.all(dist <= lw_px / 2 + 2.0), f"stray locus-coloured pixels at {centers[dist > lw_px / 2 + 2][:5]}"
    else:
        assert len(centers) == 0


@pytest.fixture(scope="module")
def square1():
    return plot.paper_workspace("square1")


@pytest.fixture(scope="module")
def square5():
    return plot.paper_workspace("square5")


# ----------------------------------------------------------------------
# the chord bound
@pytest.mark.parametrize("seed", range(6))
def test_arc_parameters_keep_chords_within_bound(seed):
    rng = np.random.default_rng(seed)
    basis = rng.normal(size=(2, 2)) * rng.uniform(0.1, 50)
    if seed == 0:
        basis[1] = 0.3 * basis[0]  # flat ellipse: a segment traced back and forth
    J = np.diag([1.0, 1.0]) * rng.uniform(20, 400) + rng.normal(size=(2, 2)) * (5 if seed % 2 else 0)
    lo = rng.uniform(0, 2 * math.pi)
    hi = lo + rng.uniform(0.01, 2 * math.pi)
    th = plot.arc_parameters(basis, lo, hi, J, 0.2)
    assert th[0] == lo and th[-1] == hi and np.all(np.diff(th) > 0)
    center = rng.normal(size=2)

    def pos(t):
        t = np.asarray(t)
        return center + np.cos(t)[..., None] * basis[0] + np.sin(t)[..., None] * basis[1]

    dev = plot.chord_deviation(pos, th, J, dense=32)
    assert dev <= 0.2
    # ... and not absurdly oversampled: half the samples would break a 0.2 px bound loosely.
    if len(th) > 8:
        assert plot.chord_deviation(pos, th[::4], J, dense=32) > 0.2


def test_drawn_arcs_respect_bound_in_png_and_pdf(tmp_path, square1):
    res = locate(square1, Rig.rotating(math.radians(180)), [1.0, math.sqrt(2)])
    fig = plot.render_result(square1, res, dpi=120, size=(5, 5))
    plot.save_figure(fig, tmp_path / "a.png")
    ax = fig.axes[0]
    art = [c for c in ax.collections if c.get_gid() == "loci"][0]
    arcs = [l for l in res.loci if isinstance(l, EllipticArc)]
    J = art.pixel_jacobian()
    assert np.allclose(J, ax.transData.get_affine().get_matrix()[:2, :2])
    for l, th in zip(arcs, art.last_params):
        assert plot.chord_deviation(l.position, th, J, dense=24) <= 0.2
    n_png = sum(len(t) for t in art.last_params)
    # A vector file is drawn at 72 units per inch; its chords are bounded at 120 dpi still.
    plot.save_figure(fig, tmp_path / "a.pdf")
    for l, th in zip(arcs, art.last_params):  # (parameters of the PDF drawing)
        assert plot.chord_deviation(l.position, th, J, dense=24) <= 0.2
    assert sum(len(t) for t in art.last_params) >= n_png - len(arcs)


# ----------------------------------------------------------------------
# plot_result
def test_plot_result_png_pixels(tmp_path, square5):
    rig = Rig.rotating(math.radians(45))
    res = locate(square5, rig, [1.0, math.sqrt(2)])
    fig = plot.render_result(square5, res, dpi=100, size=(6, 6.5))
    out = plot.save_figure(fig, tmp_path / "r.png")
    img = load_png(out)
    assert img.shape[:2] == (650, 600)
    ax = fig.axes[0]
    arts = {c.get_gid(): c for c in ax.collections}
    arts["loci"] = [c for c in ax.collections if c.get_gid() == "loci"][0]
    assert len(arts["loci"].polylines()) == len(res.loci)
    check_loci_pixels(img, fig, ax, square5, res, arts)
    assert "α = 45°" in ax.get_title() and "d₁ = 1 m" in ax.get_title() and "1.414" in ax.get_title()


def test_plot_result_signature_and_file(tmp_path, square1):
    """The call ``rangeloc locate --plot`` makes, with every keyword."""
    rig = Rig.rotating(math.radians(90))
    pose = (0.3, -0.4, 1.0)
    d = simulate(square1, rig, pose)
    res = locate(square1, rig, d)
    path = tmp_path / "fig.png"
    assert plot.plot_result(square1, res, str(path), true_pose=pose, dpi=80, size=(5, 4), title="T",
                            witnesses=True, show_vertices=True) is None
    img = load_png(path)
    assert img.shape[:2] == (320, 400)
    plot.plot_result(square1, res, path, dpi=90, size=(4.0, 4.0))
    assert load_png(path).shape[:2] == (360, 360)


def test_true_pose_rays_and_two_sensor_witnesses(tmp_path, square5):
    rig = Rig.two_sensor(math.radians(45), (0.1, 0.05))
    pose = (0.5, 1.3, 0.3)
    d = simulate(square5, rig, pose)
    res = locate(square5, rig, d)
    fig = plot.render_result(square5, res, true_pose=pose, dpi=100, size=(6, 6.5))
    img = load_png(plot.save_figure(fig, tmp_path / "t.png"))
    ax = fig.axes[0]
    # The true pose lies on a locus: its marker is drawn, its rays end at the walls.
    truth = [l for l in ax.lines if l.get_gid() == "truth"][0]
    assert np.allclose(np.column_stack(truth.get_data())[0], pose[:2])
    rays = [c for c in ax.collections if c.get_gid() == "truth-rays"][0].get_segments()
    assert np.allclose([np.hypot(*(b - a)) for a, b in rays], d)
    assert color_near(img, plot.data_to_pixel(ax, pose[:2]), rgb(COLORS["truth"]), radius=3)
    # Witnesses: each sensor origin to its own hit point.
    segs = [c for c in ax.collections if c.get_gid() == "witness"][0].get_segments()
    assert len(segs) == 2 * len(res.loci)
    for l, (s1, s2) in zip(res.loci, zip(segs[0::2], segs[1::2])):
        w = l.witness()
        assert np.allclose(s1, [w.origins[0], w.hits[0]]) and np.allclose(s2, [w.origins[1], w.hits[1]])
        assert np.hypot(*(s1[1] - s1[0])) == pytest.approx(d[0]) and np.hypot(*(s2[1] - s2[0])) == pytest.approx(d[1])
    assert "t = (0.1, 0.05) m" in ax.get_title()


def test_isolated_poses_are_drawn(tmp_path, square1):
    rig = Rig.from_beams([((0, 0), 0.0), ((0, 0), math.pi / 2), ((0, 0), math.pi)])
    q = Query(rig, (1.0, 1.5, 2.0))
    pts = [IsolatedPose((0, 1, 2), 0.0, np.array([0.3, 0.2]), q), IsolatedPose((1, 2, 3), 1.0, np.array([-1.2, 1.1]), q)]
    res = Result(q, pts, {})
    fig = plot.render_result(square1, res, dpi=100, size=(5, 5.4), witnesses=False)
    img = load_png(plot.save_figure(fig, tmp_path / "p.png"))
    ax = fig.axes[0]
    for p in pts:
        assert color_near(img, plot.data_to_pixel(ax, p.position), RED, radius=1, tol=10)
    assert not np.any(np.all(np.abs(img - ORANGE) <= 30, axis=-1))  # no curves, no orange
    assert "isolated poses" in [t.get_text() for t in fig.legends[0].get_texts()]


def test_three_reading_answer(tmp_path, square5):
    rig = Rig.from_beams([((0, 0), 0.0), ((0, 0), math.radians(70)), ((0, 0), math.radians(200))])
    pose = (0.5, 1.3, 0.3)
    res = locate(square5, rig, simulate(square5, rig, pose))
    pts = [l for l in res.loci if isinstance(l, IsolatedPose)]
    assert pts and min(np.hypot(*(l.position - pose[:2])) for l in pts) < 1e-9
    fig = plot.render_result(square5, res, true_pose=pose, dpi=100, size=(6, 6.5), witnesses=5)
    img = load_png(plot.save_figure(fig, tmp_path / "three.png"))
    ax = fig.axes[0]
    for l in pts:  # the true pose's ring is open: the pose under it shows too
        assert color_near(img, plot.data_to_pixel(ax, l.position), RED, radius=1, tol=10), l.position
    segs = [c for c in ax.collections if c.get_gid() == "witness"][0].get_segments()
    assert len(segs) == 3 * 5  # three beams per witness
    assert "α₃ = −160°" in ax.get_title()


def test_svg_and_pdf(tmp_path, square1):
    res = locate(square1, Rig.rotating(math.radians(45)), [1.0, math.sqrt(2)])
    plot.plot_result(square1, res, tmp_path / "f.svg", dpi=100, size=(5, 5))
    plot.plot_result(square1, res, tmp_path / "f.pdf", dpi=100, size=(5, 5))
    svg = tmp_path / "f.svg"
    assert svg.stat().st_size > 1000
    root = ET.parse(svg).getroot()
    assert root.tag.endswith("svg")
    assert root.get("width", "").startswith("360")  # 5 in = 360 pt
    pdf = (tmp_path / "f.pdf").read_bytes()
    assert pdf.startswith(b"%PDF") and len(pdf) > 1000 and b"%%EOF" in pdf[-64:]
    # Same input, same bytes: no dates or random ids in the files.
    plot.plot_result(square1, res, tmp_path / "g.svg", dpi=100, size=(5, 5))
    assert (tmp_path / "g.svg").read_bytes() == svg.read_bytes()


def test_bad_output_is_an_input_error(tmp_path, square1):
    res = locate(square1, Rig.rotating(math.radians(45)), [1.0, math.sqrt(2)])
    with pytest.raises(InputError, match="format"):
        plot.plot_result(square1, res, tmp_path / "f.gif")
    with pytest.raises(InputError, match="dpi"):
        plot.plot_result(square1, res, tmp_path / "f.png", dpi=0)
    with pytest.raises(InputError, match="size"):
        plot.plot_result(square1, res, tmp_path / "f.png", size=(-1, 3))
    assert not list(tmp_path.iterdir())


def test_empty_answer(tmp_path, square1):
    res = locate(square1, Rig.rotating(math.radians(90)), [5.0, 5.0])
    assert len(res.loci) == 0
    fig = plot.render_result(square1, res, dpi=80, size=(4, 4.4))
    img = load_png(plot.save_figure(fig, tmp_path / "e.png"))
    assert not np.any(np.all(np.abs(img - ORANGE) <= 30, axis=-1))
    assert "no pose" in fig.axes[0].get_title()


def test_query_label():
    assert plot.query_label(Query(Rig.rotating(math.radians(90)), (1.0, math.sqrt(2)))) == "d₁ = 1 m, α = 90°, d₂ = 1.414 m"
    assert plot.query_label(Query(Rig.rotating(math.radians(-30)), (1.0, 2.0))) == "d₁ = 1 m, α = −30°, d₂ = 2 m"
    lab = plot.query_label(Query(Rig.two_sensor(math.radians(45), (0.1, -0.05)), (1.0, 2.0)))
    assert lab == "d₁ = 1 m, α = 45°, d₂ = 2 m, t = (0.1, −0.05) m"


# ----------------------------------------------------------------------
# Figure 1
def test_figure1_panels_agree_with_solver(maps_dir):
    panels = plot.figure1_panels()
    assert [p.number for p in panels] == [1, 2, 3, 4, 5]
    for p, (name, d1, d2, a) in zip(panels, plot.FIGURE1):
        ws = load_workspace(maps_dir / "paper" / f"{name}.geojson")  # the shared copy, not the bundled one
        ref = locate(ws, Rig.rotating(math.radians(a)), [d1, d2])
        assert len(p.result.loci) == len(ref.loci) > 0, p.number
        assert np.allclose(ws.a, p.workspace.a)
    assert [p.label for p in panels][:2] == ["d₁ = 1 m, α = 90°, d₂ = 1 m", "d₁ = 1 m, α = 90°, d₂ = 1.414 m"]


def test_figure1_cli_writes_five_panels_and_sheet(tmp_path, capsys):
    out = tmp_path / "fig1"
    rc = main(["figure1", "--out", str(out), "--dpi", "100", "--size", "6,6.5", "--sheet-size", "15,3.55"])
    assert rc == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == ["figure1.png"] + [f"figure1_panel{i}.png" for i in range(1, 6)]
    assert len(capsys.readouterr().out.splitlines()) == 6
    panels = plot.figure1_panels()
    for p in panels:
        img = load_png(out / f"figure1_panel{p.number}.png")
        assert img.shape[:2] == (650, 600)
        # The written panel is exactly this figure; check it against the solver.
        fig = plot.render_figure1_panel(p, dpi=100, size=(6, 6.5))
        again = load_png(plot.save_figure(fig, tmp_path / "again.png"))
        assert np.array_equal(img, again)
        ax = fig.axes[0]
        arts = {c.get_gid(): c for c in ax.collections}
        assert len(arts["loci"].polylines()) == len(p.result.loci)
        assert len(arts["witness"].get_segments()) == 2 * len(p.result.loci)  # one witness per locus
        check_loci_pixels(img, fig, ax, p.workspace, p.result, arts, samples=150, seed=p.number)
    sheet = load_png(out / "figure1.png")
    assert sheet.shape[:2] == (355, 1500)


def test_figure1_sheet_pixels(tmp_path):
    panels = plot.figure1_panels()
    fig = plot.render_figure1_sheet(panels, dpi=100, size=(15, 3.55))
    img = load_png(plot.save_figure(fig, tmp_path / "s.png"))
    assert img.shape[:2] == (355, 1500)
    assert len(fig.axes) == 5
    for ax, p in zip(fig.axes, panels):
        arts = {c.get_gid(): c for c in ax.collections}
        assert len(arts["loci"].polylines()) == len(p.result.loci)
        assert ax.get_title().startswith(f"({p.number})")
        pts = plot.data_to_pixel(ax, locus_points(p.result, 3))
        assert all(color_near(img, q, ORANGE) for q in pts)
        # The panels do not overlap.
    boxes = [ax.get_window_extent() for ax in fig.axes]
    assert all(a.x1 <= b.x0 for a, b in zip(boxes, boxes[1:]))


# ----------------------------------------------------------------------
# layering
def test_core_does_not_import_matplotlib():
    code = (
        "import sys\n"
        "import rangeloc, rangeloc.solver, rangeloc.local, rangeloc.plot, rangeloc.cli\n"
        "from rangeloc import Workspace, Rig, locate\n"
        "rangeloc.cli.build_parser()\n"
        "rangeloc.local.local_view(1.0, 1.0, 1.5, slope=2.0)\n"
        "bad = sorted(m for m in sys.modules if m == 'matplotlib' or m.startswith('matplotlib.'))\n"
        "print(bad)\n"
        "sys.exit(1 if bad else 0)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stdout + proc.stderr
