"""Figures: the workspace, the loci, their witnesses (and the paper's views).

This is the plotting layer.  matplotlib is imported inside the functions
only, so ``import rangeloc.plot`` stays cheap and nothing in the core ever
pulls matplotlib in.  Figures are built on :class:`matplotlib.figure.Figure`
with an Agg canvas (no pyplot, no global state, never a GUI); PNG, SVG and
PDF are chosen by the file extension.

Colours come from :data:`rangeloc.style.COLORS`: free space light grey, walls
blue, loci orange, isolated poses red, witnesses green, the true pose purple.

Exact curves
------------
Elliptic arcs are drawn from their parametrisation
``p(theta) = c + cos(theta) u + sin(theta) v`` at *draw time*, from the
axes' actual data-to-pixel transform, so that no chord of the drawn polyline
strays more than :data:`CHORD_TOL_PX` (0.2 px) from the true curve, whatever
the figure size, dpi or layout.  See :func:`arc_parameters` for the bound.

Coordinates of the saved image
------------------------------
:func:`data_to_pixel` maps data coordinates (metres) to pixel coordinates
``(column, row)`` of the saved raster (row 0 at the top), valid once the
figure has been drawn or saved at its own dpi (as :func:`save_figure` and
:func:`plot_result` do).  Tests use it to look for the locus colour where the
loci are.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Sequence

import numpy as np

from .errors import InputError
from .loci import EllipticArc, IsolatedPose, Locus, Query, Result, Segment, Witness
from .style import COLORS

if TYPE_CHECKING:  # pragma: no cover - typing only, never imported at run time
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from .local import LocalView
    from .workspace import Workspace

__all__ = [
    "CHORD_TOL_PX",
    "FIGURE1",
    "arc_parameters",
    "data_to_pixel",
    "draw_local",
    "draw_result",
    "draw_workspace",
    "figure1",
    "figure1_panels",
    "figure1_sheet",
    "plot_local",
    "plot_result",
    "query_label",
    "render_figure1_panel",
    "render_figure1_sheet",
    "render_local",
    "render_result",
    "save_figure",
]

#: Largest distance (pixels of the output raster) between a drawn chord and the exact curve.
CHORD_TOL_PX = 0.2

#: File extension -> matplotlib format.
FORMATS = {".png": "png", ".svg": "svg", ".pdf": "pdf"}

#: Line widths (points) and z-order, shared by every figure.
_LW = {"wall": 1.6, "locus": 2.2, "witness": 1.1, "truth": 1.2}
_Z = {"free": 0.5, "wall": 2.0, "vertex": 2.5, "witness": 3.0, "locus": 4.0, "point": 5.0, "truth": 6.0}

#: The paper's Figure 1: (map, d1 [m], d2 [m], alpha [degrees]); see shared/seed/README.md.
FIGURE1: tuple[tuple[str, float, float, float], ...] = (
    ("square1", 1.0, 1.0, 90.0),
    ("square1", 1.0, math.sqrt(2.0), 90.0),
    ("square1", 1.0, math.sqrt(2.0), 45.0),
    ("square1", 1.0, math.sqrt(2.0), 180.0),
    ("square5", 1.0, math.sqrt(2.0), 45.0),
)


# ----------------------------------------------------------------------
# sampling of exact curves (no matplotlib)
def arc_parameters(
    basis: np.ndarray,
    theta_lo: float,
    theta_hi: float,
    jacobian: np.ndarray | None = None,
    tol_px: float = CHORD_TOL_PX,
) -> np.ndarray:
    """Parameters at which to sample an elliptic arc so chords stay within ``tol_px``.

    Parameters
    ----------
    basis : ndarray, shape (2, 2)
        Rows u, v of ``p(theta) = c + cos(theta) u + sin(theta) v`` (metres).
    theta_lo, theta_hi : float
        The arc's parameter interval, radians, ``theta_lo <= theta_hi``.
    jacobian : ndarray, shape (2, 2), optional
        Linear part of the data-to-pixel map (pixels per metre); identity if
        omitted (then ``tol_px`` is in data units).
    tol_px : float
        Largest allowed distance between a chord and the curve, pixels.

    Returns
    -------
    ndarray
        Increasing parameters, first ``theta_lo`` and last ``theta_hi``.

    Notes
    -----
    In pixels the arc is ``q(t) = J c + cos(t) M e1 + sin(t) M e2`` with
    ``M = J [u v]``, and ``q''(t) = -(q(t) - J c)``.  The linear interpolant
    between samples ``h`` apart deviates from a curve by at most
    ``h^2 / 8 * max |q''|`` on that step (the error is the integral of
    ``q''`` against a non-negative Green's function of mass
    ``(t - t0)(t1 - t) / 2 <= h^2 / 8``); for a circle of radius r this is the
    sagitta bound ``r (1 - cos(h / 2)) <= r h^2 / 8``.  ``|q''(t)|^2`` is the
    quadratic form of ``M^T M`` on ``(cos t, sin t)``, so its maximum over a
    sub-interval is at an end point or at the major-axis angle if inside.
    The arc is cut into pieces of at most pi/8, and each piece gets a uniform
    step with ``h^2 / 8 * sqrt(max |q''|^2) <= tol_px`` -- the bound uses
    the largest radius the piece actually reaches (at most the semi-major
    axis), which keeps the count low on the flat parts of long ellipses.
    """
    lo, hi = float(theta_lo), float(theta_hi)
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi < lo:
        raise InputError(f"bad arc interval [{lo!r}, {hi!r}]")
    if tol_px <= 0:
        raise InputError(f"chord tolerance must be positive, got {tol_px!r}")
    if hi == lo:
        return np.array([lo, hi])
    J = np.eye(2) if jacobian is None else np.asarray(jacobian, dtype=float)
    M = J @ np.column_stack([basis[0], basis[1]])
    S = M.T @ M
    # Major-axis direction of the pixel ellipse, as a parameter angle.
    w, vec = np.linalg.eigh(S)
    t_major = math.atan2(vec[1, 1], vec[0, 1])
    lam_max = float(w[1])

    def q2(t: float) -> float:
        c, s = math.cos(t), math.sin(t)
        return S[0, 0] * c * c + 2.0 * S[0, 1] * c * s + S[1, 1] * s * s

    n_pieces = max(1, math.ceil((hi - lo) / (math.pi / 8)))
    cuts = np.linspace(lo, hi, n_pieces + 1)
    out = [np.array([lo])]
    for a, b in zip(cuts[:-1], cuts[1:]):
        m2 = max(q2(a), q2(b))
        # Is a major-axis angle t_major + k pi inside [a, b]?
        k = math.ceil((a - t_major) / math.pi)
        if t_major + k * math.pi <= b:
            m2 = lam_max
        radius = math.sqrt(max(m2, 0.0))
        # h^2 / 8 * radius <= tol  <=>  h <= sqrt(8 tol / radius)
        n = 1 if radius == 0 else max(1, math.ceil((b - a) * math.sqrt(radius / (8.0 * tol_px))))
        out.append(np.linspace(a, b, n + 1)[1:])
    theta = np.concatenate(out)
    theta[-1] = hi
    return theta


def chord_deviation(position: Callable[[np.ndarray], np.ndarray], theta: np.ndarray, jacobian=None, dense: int = 16) -> float:
    """Largest distance (pixels) between the polyline through ``position(theta)`` and the curve.

    Measured by sampling ``dense`` points of the exact curve inside every
    step and taking their distance to that step's chord.  For checks.
    """
    J = np.eye(2) if jacobian is None else np.asarray(jacobian, dtype=float)
    theta = np.asarray(theta, dtype=float)
    a, b = theta[:-1], theta[1:]
    s = np.linspace(0.0, 1.0, dense + 2)[1:-1]
    t = a[:, None] + (b - a)[:, None] * s[None, :]
    P = position(t) @ J.T
    A = position(a) @ J.T
    B = position(b) @ J.T
    d = B - A
    L = np.hypot(d[:, 0], d[:, 1])
    rel = P - A[:, None, :]
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.clip(np.einsum("nki,ni->nk", rel, d) / (L * L)[:, None], 0.0, 1.0)
    u = np.where(L[:, None] > 0, u, 0.0)
    foot = A[:, None, :] + u[..., None] * d[:, None, :]
    dist = np.hypot(*(P - foot).transpose(2, 0, 1))
    return float(dist.max()) if dist.size else 0.0


# ----------------------------------------------------------------------
# labels (no matplotlib)
def _num(v: float, digits: int = 4) -> str:
    text = f"{v:.{digits}g}"
    return "0" if text == "-0" else text.replace("-", "−")


def query_label(query: Query) -> str:
    """The query in words for a title: readings in metres, angles in degrees.

    Two beams: ``d₁ = 1 m, α = 90°, d₂ = 1.414 m`` (plus ``t = (tx, ty) m``
    for a two-sensor rig).  More beams: one ``αₖ, dₖ`` (and ``tₖ``) per beam.
    """
    sub = "₀₁₂₃₄₅₆₇₈₉"

    def idx(k: int) -> str:
        return "".join(sub[int(c)] for c in str(k))

    rig, d = query.rig, query.readings
    angles = rig.angles
    parts = [f"d{idx(1)} = {_num(d[0])} m"]
    K = len(d)
    for k in range(1, K):
        deg = math.degrees(angles[k])
        if deg > 180.0 + 1e-9:
            deg -= 360.0  # show clockwise turns as negative angles
        a_name = "α" if K == 2 else f"α{idx(k + 1)}"
        parts.append(f"{a_name} = {_num(deg)}°")
        parts.append(f"d{idx(k + 1)} = {_num(d[k])} m")
        ox, oy = rig.beams[k].origin
        if ox != 0.0 or oy != 0.0:
            t_name = "t" if K == 2 else f"t{idx(k + 1)}"
            parts.append(f"{t_name} = ({_num(ox)}, {_num(oy)}) m")
    n = query.noise
    if n is not None:
        bound = " + ".join(b for b in (f"{_num(n.abs)} m" if n.abs else "", f"{_num(100 * n.rel)} %" if n.rel else "") if b) or "0 m"
        parts.append(f"noise ±{bound}" + (f", ±{_num(math.degrees(n.angle))}°" if n.angle else ""))
    return ", ".join(parts)


def _loci_summary(result: Result) -> str:
    n_arc = sum(1 for l in result.loci if isinstance(l, EllipticArc))
    n_seg = sum(1 for l in result.loci if isinstance(l, Segment))
    n_pt = sum(1 for l in result.loci if isinstance(l, IsolatedPose))
    if not result.loci:
        return "no pose explains the readings"
    n_reg = sum(1 for l in result.loci if l.kind == "region")
    if n_reg:
        return f"{n_reg} region{'s' if n_reg != 1 else ''}"
    bits = []
    for n, one, many in ((n_arc, "arc", "arcs"), (n_seg, "segment", "segments"), (n_pt, "pose", "poses")):
        if n:
            bits.append(f"{n} {one if n == 1 else many}")
    return ", ".join(bits)


# ----------------------------------------------------------------------
# matplotlib plumbing
def _check_output(dpi: float, size: Sequence[float]) -> tuple[float, tuple[float, float]]:
    try:
        dpi = float(dpi)
        w, h = (float(v) for v in size)
    except (TypeError, ValueError):
        raise InputError(f"figure size must be two numbers (inches) and dpi a number, got {size!r}, {dpi!r}") from None
    if not math.isfinite(dpi) or dpi <= 0:
        raise InputError(f"dpi must be a positive number, got {dpi!r}")
    if not (math.isfinite(w) and math.isfinite(h)) or w <= 0 or h <= 0:
        raise InputError(f"figure size must be two positive numbers (inches), got {size!r}")
    px = (w * dpi, h * dpi)
    if min(px) < 64:
        raise InputError(f"figure too small: {px[0]:.0f} x {px[1]:.0f} px (at least 64 px per side)")
    if max(px) > 16384:
        raise InputError(f"figure too large: {px[0]:.0f} x {px[1]:.0f} px (at most 16384 px per side)")
    return dpi, (w, h)


def _format_of(path: str | Path) -> str:
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise InputError(f"unsupported figure format {suffix or '(none)'!r} for {str(path)!r}: use .png, .svg or .pdf")
    return FORMATS[suffix]


def _new_figure(size: tuple[float, float], dpi: float) -> "Figure":
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)  # the Agg canvas: rendering never needs a display
    # Tight margins: about 3 points around the axes and between panels.
    fig.get_layout_engine().set(w_pad=3 / 72, h_pad=3 / 72, wspace=0.01, hspace=0.01)
    return fig


def save_figure(fig: "Figure", path: str | Path, dpi: float | None = None) -> Path:
    """Save ``fig`` as PNG, SVG or PDF (by extension) at ``dpi`` (default: the figure's).

    Metadata that changes on every run (dates, random ids) is left out, so
    the same figure gives the same file.
    """
    import matplotlib as mpl

    fmt = _format_of(path)
    dpi = fig.dpi if dpi is None else float(dpi)
    meta = {"png": {"Software": None}, "svg": {"Date": None}, "pdf": {"CreationDate": None}}[fmt]
    with mpl.rc_context({"svg.hashsalt": "rangeloc", "svg.fonttype": "path", "pdf.fonttype": 42}):
        fig.savefig(path, dpi=dpi, format=fmt, metadata=meta, facecolor="white")
    return Path(path)


def data_to_pixel(ax: "Axes", xy) -> np.ndarray:
    """Data coordinates (..., 2) -> pixel coordinates (column, row) of the saved raster.

    Row 0 is the top of the image; pixel ``(c, r)`` of a decoded image is
    ``image[int(r), int(c)]``.  Valid after the figure was drawn or saved at
    its own dpi (the layout is fixed at draw time).
    """
    xy = np.asarray(xy, dtype=float)
    disp = ax.transData.transform(xy.reshape(-1, 2))
    height = ax.get_figure(root=True).bbox.height
    out = np.column_stack([disp[:, 0], height - disp[:, 1]])
    return out.reshape(xy.shape)


@lru_cache(maxsize=None)
def _curve_class():
    """The artist class for exact curves, built on first use (matplotlib imported lazily)."""
    import matplotlib as mpl
    from matplotlib.collections import LineCollection

    class ExactCurves(LineCollection):
        """Elliptic arcs and straight segments, sampled from the exact curves at draw time.

        ``curves`` holds ``("arc", position, basis, lo, hi)`` and
        ``("segment", start, end)`` items; ``position(theta) -> (..., 2)``.
        """

        def __init__(self, curves: list[tuple], *, tol_px: float = CHORD_TOL_PX, nominal_dpi: float = 100.0, **kwargs):
            super().__init__([], **kwargs)
            self._curves = list(curves)
            self._tol_px = float(tol_px)
            self._nominal_dpi = float(nominal_dpi)
            #: Parameters of the last drawn polylines (None for segments), for checks.
            self.last_params: list[np.ndarray | None] = []

        def pixel_jacobian(self) -> np.ndarray:
            """Pixels per metre (2x2) of the raster this artist is drawn for."""
            J = self.axes.transData.get_affine().get_matrix()[:2, :2]
            # Vector back ends draw at 72 units per inch; bound the chords at the
            # figure's own raster resolution in that case too.
            ratio = max(1.0, self._nominal_dpi / self.axes.get_figure(root=True).dpi)
            return J * ratio

        def polylines(self) -> list[np.ndarray]:
            """Data-space polylines for the current transform."""
            J = self.pixel_jacobian()
            lines, params = [], []
            for c in self._curves:
                if c[0] == "arc":
                    _, position, basis, lo, hi = c
                    th = arc_parameters(basis, lo, hi, J, self._tol_px)
                    lines.append(np.asarray(position(th), dtype=float))
                    params.append(th)
                else:
                    lines.append(np.array([c[1], c[2]], dtype=float))
                    params.append(None)
            self.last_params = params
            return lines

        def draw(self, renderer) -> None:
            # Paths are built here, inside the rc context, so matplotlib's path
            # simplification (which may move a drawn line by ~0.1 px) stays off.
            with mpl.rc_context({"path.simplify": False}):
                self.set_segments(self.polylines())
                super().draw(renderer)

        def get_datalim(self, transData):
            from matplotlib.transforms import Bbox

            pts = [np.asarray(c[1](np.linspace(c[3], c[4], 65))) if c[0] == "arc" else np.array([c[1], c[2]]) for c in self._curves]
            if not pts:
                return Bbox.null()
            return Bbox.from_extents(*np.vstack(pts).min(axis=0), *np.vstack(pts).max(axis=0))

    return ExactCurves


def _curves_artist(ax: "Axes", curves: list[tuple], *, tol_px: float, **kwargs):
    cls = _curve_class()
    art = cls(curves, tol_px=tol_px, nominal_dpi=ax.get_figure(root=True).dpi, **kwargs)
    ax.add_collection(art, autolim=False)
    return art


def _ring_path_codes(ring: np.ndarray):
    from matplotlib.path import Path as MplPath

    verts = np.vstack([ring, ring[:1]])
    codes = np.full(len(verts), MplPath.LINETO, dtype=np.uint8)
    codes[0] = MplPath.MOVETO
    codes[-1] = MplPath.CLOSEPOLY
    return verts, codes


def _signed_area(ring: np.ndarray) -> float:
    x, y = ring[:, 0], ring[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


# ----------------------------------------------------------------------
# axes-level drawing
def draw_workspace(ax: "Axes", workspace: "Workspace", *, show_vertices: bool = False) -> dict[str, Any]:
    """Draw free space (light grey) and walls (blue) on ``ax``; optionally the vertices.

    Returns
    -------
    dict
        Artists by role: ``"free"``, ``"walls"`` and, with ``show_vertices``,
        ``"vertices"`` (usable as legend handles).
    """
    from matplotlib.collections import LineCollection
    from matplotlib.patches import PathPatch
    from matplotlib.path import Path as MplPath

    verts, codes = [], []
    for poly in workspace.rings:
        for ri, ring in enumerate(poly):
            ring = np.asarray(ring, dtype=float)
            # Exterior counter-clockwise, holes clockwise: holes stay empty under
            # either fill rule.
            if (_signed_area(ring) > 0) != (ri == 0):
                ring = ring[::-1]
            v, c = _ring_path_codes(ring)
            verts.append(v)
            codes.append(c)
    path = MplPath(np.vstack(verts), np.concatenate(codes))
    free = PathPatch(path, facecolor=COLORS["free"], edgecolor="none", zorder=_Z["free"], label="free space")
    ax.add_patch(free)
    walls = LineCollection(
        np.stack([workspace.a, workspace.b], axis=1),
        colors=COLORS["wall"],
        linewidths=_LW["wall"],
        capstyle="round",
        joinstyle="round",
        zorder=_Z["wall"],
        label="walls",
        gid="walls",
    )
    ax.add_collection(walls, autolim=False)
    out: dict[str, Any] = {"free": free, "walls": walls}
    if show_vertices:
        (vx,) = ax.plot(
            workspace.a[:, 0], workspace.a[:, 1], "o", ms=3.2, color=COLORS["vertex"], zorder=_Z["vertex"], label="vertices"
        )
        out["vertices"] = vx
    x0, y0, x1, y1 = workspace.bounds
    pad = 0.03 * max(x1 - x0, y1 - y0)
    ax.set_xlim(x0 - pad, x1 + pad)
    ax.set_ylim(y0 - pad, y1 + pad)
    ax.set_aspect("equal", adjustable="box")
    _style_axes(ax)
    return out


def _style_axes(ax: "Axes") -> None:
    ax.tick_params(labelsize=7, length=2.5, width=0.6, colors="#555555", pad=1.5)
    for s in ax.spines.values():
        s.set_linewidth(0.6)
        s.set_color("#999999")


def _pick_witnesses(loci: Sequence[Locus], witnesses: bool | int) -> list[Locus]:
    if witnesses is True:
        return list(loci)
    if witnesses is False or int(witnesses) <= 0:
        return []
    n = min(int(witnesses), len(loci))
    if n == 0:
        return []
    idx = np.unique(np.round(np.linspace(0, len(loci) - 1, n)).astype(int))
    return [loci[i] for i in idx]


def _witness_segments(w: Witness) -> tuple[list, list]:
    """Beam segments origin -> hit, and (for rigs with offset sensors) the body links."""
    segs = [(o, h) for o, h in zip(w.origins, w.hits)]
    links = []
    o0 = w.origins[0]
    for o in w.origins[1:]:
        if o != o0:
            links.append((o0, o))
    return segs, links


def draw_result(
    ax: "Axes",
    workspace: "Workspace",
    result: Result,
    *,
    true_pose: Sequence[float] | None = None,
    witnesses: bool | int = True,
    show_vertices: bool = False,
    tol_px: float = CHORD_TOL_PX,
) -> dict[str, Any]:
    """Draw the workspace, the loci, their witnesses and optionally the true pose on ``ax``.

    Parameters
    ----------
    ax : matplotlib Axes
    workspace : Workspace
    result : Result
        From :func:`rangeloc.locate`.
    true_pose : (x, y, theta), optional
        Metres, metres, radians: drawn as a purple marker with its rays (ray
        lengths from :func:`rangeloc.simulate`, or the readings if the pose is
        not in free space).
    witnesses : bool or int
        ``True``: one witness per locus (at its middle parameter); an int
        ``n``: at most n witnesses, spread over the loci; ``False``: none.
    show_vertices : bool
        Mark the map's vertices.
    tol_px : float
        Chord tolerance for the arcs, pixels.

    Returns
    -------
    dict
        Artists by role (``"free"``, ``"walls"``, ``"loci"``, ``"points"``,
        ``"witness"``, ``"truth"``, ...), for legends and tests.  The
        ``"loci"`` artist has ``polylines()`` and ``last_params``.
    """
    from matplotlib.collections import LineCollection

    out = draw_workspace(ax, workspace, show_vertices=show_vertices)
    curves: list[tuple] = []
    points = []
    for l in result.loci:
        if isinstance(l, EllipticArc):
            curves.append(("arc", l.position, np.asarray(l.basis, dtype=float), l.theta_lo, l.theta_hi))
        elif isinstance(l, Segment):
            curves.append(("segment", np.asarray(l.start, dtype=float), np.asarray(l.end, dtype=float)))
        elif isinstance(l, IsolatedPose):
            points.append(np.asarray(l.position, dtype=float))
    regions = [b for b in getattr(result.loci, "blocks", []) if getattr(b, "kind", None) == "region"]
    if regions:
        out["regions"] = _draw_regions(ax, regions)
        for b in regions:
            if b.pose is not None:
                ok = ~np.isnan(b.pose[:, 0])
                points.extend(b.pose[ok, :2])
    if witnesses:
        segs, links, spots = [], [], []
        for l in _pick_witnesses(result.loci, witnesses):
            w = l.witness()
            if w is None:  # (a region without a found witness)
                continue
            s, k = _witness_segments(w)
            segs += s
            links += k
            spots.append(w.origins)
        if segs:
            # Many witnesses would hide the map: thinner lines for busy answers.
            busy = len(spots) > 12
            wc = LineCollection(
                np.asarray(segs, dtype=float),
                colors=COLORS["witness"],
                linewidths=_LW["witness"] * (0.6 if busy else 1.0),
                alpha=0.85 if busy else 1.0,
                capstyle="round",
                zorder=_Z["witness"],
                label="witness",
                gid="witness",
            )
            ax.add_collection(wc, autolim=False)
            out["witness"] = wc
            if links:
                lc = LineCollection(
                    np.asarray(links, dtype=float),
                    colors=COLORS["witness"],
                    linewidths=0.8 * _LW["witness"],
                    linestyles=":",
                    zorder=_Z["witness"],
                    gid="witness-links",
                )
                ax.add_collection(lc, autolim=False)
            origins = np.asarray([o for os_ in spots for o in os_], dtype=float)
            ax.plot(
                origins[:, 0], origins[:, 1], "o", ms=2.0 if busy else 2.6, color=COLORS["witness"],
                zorder=_Z["witness"], gid="witness-origins",
            )
    if curves:
        out["loci"] = _curves_artist(
            ax,
            curves,
            tol_px=tol_px,
            colors=COLORS["locus"],
            linewidths=_LW["locus"],
            capstyle="round",
            joinstyle="round",
            zorder=_Z["locus"],
            label="loci",
            gid="loci",
            snap=False,
        )
    if points:
        P = np.asarray(points)
        (pt,) = ax.plot(
            P[:, 0], P[:, 1], "o", ms=6.5, mfc=COLORS["point"], mec="white", mew=0.8, ls="none",
            zorder=_Z["point"], label="isolated poses", gid="points",
        )
        out["points"] = pt
    if true_pose is not None:
        out["truth"] = _draw_truth(ax, workspace, result.query, true_pose)
    return out


def _draw_regions(ax: "Axes", blocks) -> Any:
    """Bounded-noise regions (each the union of its cells), filled translucent in the locus colour."""
    import shapely
    from matplotlib.collections import PathCollection
    from matplotlib.path import Path as MPath

    paths = []
    for b in blocks:
        for geom in b.unions():
            for poly in shapely.get_parts(geom):
                rings = [np.asarray(poly.exterior.coords)[:-1]] + [np.asarray(r.coords)[:-1] for r in poly.interiors]
                vc = [_ring_path_codes(r) for r in rings]
                paths.append(MPath(np.concatenate([v for v, _ in vc]), np.concatenate([c for _, c in vc])))
    pc = PathCollection(
        paths, facecolors=COLORS["locus"], edgecolors=COLORS["locus"], linewidths=0.4, alpha=0.45, zorder=_Z["locus"],
        label="regions", gid="regions",
    )
    ax.add_collection(pc, autolim=False)
    return pc


def _draw_truth(ax: "Axes", workspace: "Workspace", query: Query, pose: Sequence[float]):
    from matplotlib.collections import LineCollection

    from .errors import InputError as _InputError
    from .solver import beam_rays, simulate

    x, y, th = (float(v) for v in pose)
    origins, dirs = beam_rays(query.rig, (x, y, th))
    try:
        dist = simulate(workspace, query.rig, (x, y, th))
    except _InputError:
        dist = np.asarray(query.readings, dtype=float)  # not in free space: show the readings
    hits = origins + dist[:, None] * dirs
    rays = LineCollection(
        np.stack([origins, hits], axis=1), colors=COLORS["truth"], linewidths=_LW["truth"], linestyles="--",
        zorder=_Z["truth"], gid="truth-rays",
    )
    ax.add_collection(rays, autolim=False)
    # An open ring, so the locus or isolated pose it sits on stays visible inside it.
    (mk,) = ax.plot(
        [x], [y], marker="o", ms=12, mfc="none", mec=COLORS["truth"], mew=1.8, ls="none",
        zorder=_Z["truth"] + 0.1, label="true pose", gid="truth",
    )
    return mk


_LEGEND_ORDER = [("free", "free space"), ("walls", "walls"), ("vertices", "vertices"), ("loci", "loci"),
                 ("regions", "regions (noise)"), ("points", "isolated poses"), ("witness", "witness"), ("truth", "true pose")]


def _legend_handles(arts: dict[str, Any]) -> tuple[list, list]:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    proxies = {
        "free": lambda: Patch(facecolor=COLORS["free"], edgecolor=COLORS["wall"], linewidth=_LW["wall"]),
        "walls": lambda: Line2D([], [], color=COLORS["wall"], lw=_LW["wall"]),
        "vertices": lambda: Line2D([], [], color=COLORS["vertex"], marker="o", ms=3.2, ls="none"),
        "loci": lambda: Line2D([], [], color=COLORS["locus"], lw=_LW["locus"]),
        "regions": lambda: Patch(facecolor=COLORS["locus"], alpha=0.35, edgecolor="none"),
        "points": lambda: Line2D([], [], marker="o", ms=6.5, mfc=COLORS["point"], mec="white", ls="none"),
        "witness": lambda: Line2D([], [], color=COLORS["witness"], lw=_LW["witness"], marker="o", ms=2.6, markevery=[0]),
        "truth": lambda: Line2D([], [], color=COLORS["truth"], lw=_LW["truth"], ls="--", marker="o", ms=9, mfc="none",
                                mew=1.6, markevery=[0]),
    }
    handles, labels = [], []
    for key, label in _LEGEND_ORDER:
        if key in arts:
            handles.append(proxies[key]())
            labels.append(label)
    return handles, labels


def _figure_legend(fig: "Figure", handles: list, labels: list, width_in: float, fontsize: float = 8.5):
    n = len(handles)
    fit = max(1, int(width_in / 1.45))  # legend entries that fit side by side
    ncols = n if n <= fit else max(1, min(fit, math.ceil(n / 2)))
    return fig.legend(
        handles, labels, loc="outside lower center", ncols=ncols, frameon=False, fontsize=fontsize,
        handlelength=2.2, columnspacing=1.4, borderaxespad=0.2,
    )


# ----------------------------------------------------------------------
# figure-level functions
def render_result(
    workspace: "Workspace",
    result: Result,
    *,
    true_pose: Sequence[float] | None = None,
    dpi: float = 150,
    size: Sequence[float] = (7, 7),
    title: str | None = None,
    witnesses: bool | int = True,
    show_vertices: bool = False,
) -> "Figure":
    """Build (not save) the figure of :func:`plot_result`; ``fig.axes[0]`` is the map.

    The figure has an Agg canvas; call :func:`save_figure` (or ``fig.savefig``)
    to write it, then :func:`data_to_pixel` maps metres to image pixels.
    """
    dpi, size = _check_output(dpi, size)
    fig = _new_figure(size, dpi)
    ax = fig.add_subplot()
    arts = draw_result(ax, workspace, result, true_pose=true_pose, witnesses=witnesses, show_vertices=show_vertices)
    if title is None:
        name = Path(str(workspace.source)).stem
        title = f"{query_label(result.query)}\n{name}: {_loci_summary(result)}"
    ax.set_title(title, fontsize=10)
    _figure_legend(fig, *_legend_handles(arts), size[0])
    return fig


def plot_result(
    workspace: "Workspace",
    result: Result,
    path: str | Path,
    *,
    true_pose: Sequence[float] | None = None,
    dpi: float = 150,
    size: Sequence[float] = (7, 7),
    title: str | None = None,
    witnesses: bool | int = True,
    show_vertices: bool = False,
) -> None:
    """Draw a query's answer and save it as PNG, SVG or PDF (chosen by extension).

    Parameters
    ----------
    workspace : Workspace
    result : Result
        From :func:`rangeloc.locate`.
    path : str or Path
        Output file, ``.png``, ``.svg`` or ``.pdf``.
    true_pose : (x, y, theta), optional
        The pose the readings were simulated from (metres, radians).
    dpi : float
        Raster resolution; a PNG is ``size * dpi`` pixels.
    size : (float, float)
        Figure width and height, inches.
    title : str, optional
        Default: the query (d1, alpha in degrees, d2, t) and a loci count.
    witnesses : bool or int
        One witness per locus (``True``), at most n (an int) or none.
    show_vertices : bool
        Mark the map's vertices.

    Raises
    ------
    InputError
        Unsupported extension, non-positive dpi or size.
    """
    _format_of(path)  # fail before drawing
    fig = render_result(
        workspace, result, true_pose=true_pose, dpi=dpi, size=size, title=title,
        witnesses=witnesses, show_vertices=show_vertices,
    )
    save_figure(fig, path)


# ----------------------------------------------------------------------
# the paper's Figure 1
@dataclass(frozen=True)
class Figure1Panel:
    """One panel of the paper's Figure 1: the query and the solver's answer."""

    number: int
    map_name: str
    d1: float
    d2: float
    alpha: float  # radians
    workspace: "Workspace"
    result: Result

    @property
    def label(self) -> str:
        return query_label(self.result.query)


def paper_workspace(name: str) -> "Workspace":
    """A map bundled with the package (``square1`` or ``square5``), via importlib.resources."""
    from importlib.resources import as_file, files

    from .io import load_workspace

    res = files("rangeloc").joinpath("data", f"{name}.geojson")
    if not res.is_file():
        raise InputError(f"no bundled map named {name!r}")
    with as_file(res) as p:
        return load_workspace(p)


def figure1_panels() -> list[Figure1Panel]:
    """Recompute the five panels of the paper's Figure 1 with :func:`rangeloc.locate`."""
    from .rig import Rig
    from .solver import locate

    maps: dict[str, Any] = {}
    panels = []
    for i, (name, d1, d2, alpha_deg) in enumerate(FIGURE1, start=1):
        ws = maps.setdefault(name, paper_workspace(name))
        alpha = math.radians(alpha_deg)
        res = locate(ws, Rig.rotating(alpha), [d1, d2])
        panels.append(Figure1Panel(i, name, d1, d2, alpha, ws, res))
    return panels


def render_figure1_panel(panel: Figure1Panel, *, dpi: float = 150, size: Sequence[float] = (6, 6.5)) -> "Figure":
    """One panel of Figure 1 as its own figure (what :func:`figure1` saves as ``figure1_panelN``)."""
    title = f"Figure 1 ({panel.number}): {panel.label}\n{panel.map_name}: {_loci_summary(panel.result)}"
    return render_result(panel.workspace, panel.result, dpi=dpi, size=size, title=title)


def render_figure1_sheet(
    panels: Sequence[Figure1Panel] | None = None, *, dpi: float = 150, size: Sequence[float] = (15, 3.55)
) -> "Figure":
    """The five panels side by side, as in the paper, with one legend underneath."""
    dpi, size = _check_output(dpi, size)
    panels = figure1_panels() if panels is None else list(panels)
    fig = _new_figure(size, dpi)
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    arts_all: dict[str, Any] = {}
    for ax, p in zip(axes, panels):
        arts = draw_result(ax, p.workspace, p.result, witnesses=True)
        arts_all.update(arts)
        ax.set_title(f"({p.number})  {p.label}\n{p.map_name}: {_loci_summary(p.result)}", fontsize=7.5)
        ax.tick_params(labelsize=6)
    _figure_legend(fig, *_legend_handles(arts_all), size[0], fontsize=8)
    return fig


def figure1_sheet(path: str | Path, panels: Sequence[Figure1Panel] | None = None, *, dpi: float = 150,
                  size: Sequence[float] = (15, 3.55)) -> Path:
    """Save the combined sheet of Figure 1 (PNG, SVG or PDF by extension)."""
    _format_of(path)
    return save_figure(render_figure1_sheet(panels, dpi=dpi, size=size), path)


def figure1(
    out_dir: str | Path,
    *,
    dpi: float = 150,
    size: Sequence[float] = (6, 6.5),
    sheet_size: Sequence[float] = (15, 3.55),
    fmt: str = "png",
) -> list[Path]:
    """Recompute the paper's Figure 1 and write ``figure1_panel1..5`` and the ``figure1`` sheet.

    Parameters
    ----------
    out_dir : str or Path
        Created if missing.
    dpi : float
    size : (float, float)
        Size of each single-panel file, inches.
    sheet_size : (float, float)
        Size of the combined sheet, inches.
    fmt : {"png", "svg", "pdf"}

    Returns
    -------
    list of Path
        The five panel files, then the sheet.
    """
    ext = "." + str(fmt).lower().lstrip(".")
    if ext not in FORMATS:
        raise InputError(f"unsupported figure format {fmt!r}: use png, svg or pdf")
    _check_output(dpi, size)
    _check_output(dpi, sheet_size)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    panels = figure1_panels()
    paths = []
    for p in panels:
        path = out / f"figure1_panel{p.number}{ext}"
        save_figure(render_figure1_panel(p, dpi=dpi, size=size), path)
        paths.append(path)
    paths.append(figure1_sheet(out / f"figure1{ext}", panels, dpi=dpi, size=sheet_size))
    return paths


# ----------------------------------------------------------------------
# the paper's local view (Section 2)
def _line_label(beta: float) -> str:
    if abs(math.cos(beta)) < 1e-12:
        return "L₂: x = 0"
    m = math.tan(beta)
    return f"L₂: y = {_num(m, 3)}x"


def _local_witness_theta(ell) -> float:
    # A readable witness: both hit points on the positive rays of their walls,
    # as far from the corner as possible (the corner picture of the paper's Fig. 2).
    th = np.linspace(0.0, 2 * math.pi, 721)[:-1]
    p = ell.position(th)
    h1 = p + ell.d1 * np.column_stack([np.cos(th), np.sin(th)])
    t2 = th + ell.sense * ell.alpha
    h2 = p + ell.d2 * np.column_stack([np.cos(t2), np.sin(t2)])
    along2 = h2 @ np.array([math.cos(ell.beta), math.sin(ell.beta)])
    return float(th[int(np.argmax(np.minimum(h1[:, 0], along2)))])


def draw_local(ax: "Axes", view: "LocalView", *, tol_px: float = CHORD_TOL_PX, witness: bool = True) -> dict[str, Any]:
    """Draw the local view on ``ax``: both walls, the +alpha ellipse solid, the -alpha one dashed.

    Returns
    -------
    dict
        ``"L1"``, ``"L2"``, ``"actual"``, ``"mirrored"`` (exact-curve
        artists with ``polylines()``), ``"witness"`` and ``"origin"``.
    """
    from matplotlib.collections import LineCollection

    from .local import format_conic

    ells = (view.actual, view.mirrored)
    ext = np.zeros(2)
    for e in ells:
        # Half-widths of c + cos t u + sin t v: |(u_x, v_x)| and |(u_y, v_y)|.
        ext = np.maximum(ext, np.sqrt((e.basis**2).sum(axis=0)))
    R = 1.18 * max(float(ext.max()), max(view.d1, view.d2), 1e-9)
    ax.set_xlim(-R, R)
    ax.set_ylim(-R, R)
    ax.set_aspect("equal", adjustable="box")
    _style_axes(ax)
    ax.axhline(0, color="#cccccc", lw=0.5, zorder=0.2)
    ax.axvline(0, color="#cccccc", lw=0.5, zorder=0.2)
    L = 4 * R  # the walls' lines, long enough to cross the whole view
    d2 = np.array([math.cos(view.beta), math.sin(view.beta)])
    out: dict[str, Any] = {}
    for key, d, label in (("L1", np.array([1.0, 0.0]), "L₁: y = 0"), ("L2", d2, _line_label(view.beta))):
        lc = LineCollection([np.array([-L * d, L * d])], colors=COLORS["wall"], linewidths=_LW["wall"],
                            zorder=_Z["wall"], label=label, gid=key)
        ax.add_collection(lc, autolim=False)
        out[key] = lc
    (out["origin"],) = ax.plot([0], [0], "o", ms=4, color=COLORS["wall"], zorder=_Z["vertex"], gid="origin")
    styles = (("actual", "-", "+α (actual)"), ("mirrored", (0, (5.0, 3.5)), "−α (mirrored)"))
    for (key, ls, name), e in zip(styles, ells):
        color = COLORS["locus"] if key == "actual" else COLORS["mirror"]
        art = _curves_artist(
            ax, [("arc", e.position, e.basis, 0.0, 2 * math.pi)], tol_px=tol_px, colors=color,
            linewidths=_LW["locus"], linestyles=ls, capstyle="butt", zorder=_Z["locus"] + (0.1 if key == "actual" else 0),
            label=f"{name}: {format_conic(e.conic)}", gid=key, snap=False,
        )
        out[key] = art
    if witness:
        th = _local_witness_theta(view.actual)
        p, h1, h2 = view.actual.witness(th)
        wc = LineCollection([np.array([p, h1]), np.array([p, h2])], colors=COLORS["witness"],
                            linewidths=_LW["witness"], zorder=_Z["witness"], label="witness (+α)", gid="witness")
        ax.add_collection(wc, autolim=False)
        ax.plot([p[0]], [p[1]], "o", ms=3, color=COLORS["witness"], zorder=_Z["witness"])
        out["witness"] = wc
    return out


def render_local(view: "LocalView", *, dpi: float = 150, size: Sequence[float] = (7, 7), title: str | None = None) -> "Figure":
    """Build (not save) the local-view figure; ``fig.axes[0]`` is the plot."""
    from matplotlib.lines import Line2D

    from .local import format_conic

    dpi, size = _check_output(dpi, size)
    fig = _new_figure(size, dpi)
    ax = fig.add_subplot()
    arts = draw_local(ax, view)
    if title is None:
        title = (
            f"Local view: α = {_num(math.degrees(view.alpha))}°, d₁ = {_num(view.d1)} m, d₂ = {_num(view.d2)} m, "
            f"{_line_label(view.beta)}"
        )
    ax.set_title(title, fontsize=10)
    handles = [
        Line2D([], [], color=COLORS["locus"], lw=_LW["locus"]),
        Line2D([], [], color=COLORS["mirror"], lw=_LW["locus"], ls=(0, (5.0, 3.5))),
        Line2D([], [], color=COLORS["wall"], lw=_LW["wall"]),
    ]
    labels = [
        f"+α (actual):  {format_conic(view.actual.conic)}",
        f"−α (mirrored):  {format_conic(view.mirrored.conic)}",
        f"walls  L₁: y = 0,  {_line_label(view.beta)}",
    ]
    if "witness" in arts:
        handles.append(Line2D([], [], color=COLORS["witness"], lw=_LW["witness"], marker="o", ms=3, markevery=[0]))
        labels.append("witness on the +α ellipse")
    fig.legend(handles, labels, loc="outside lower center", ncols=1, frameon=False, fontsize=8.5, handlelength=2.6)
    return fig


def plot_local(view: "LocalView", path: str | Path, *, dpi: float = 150, size: Sequence[float] = (7, 7),
               title: str | None = None) -> None:
    """Save the local view (PNG, SVG or PDF by extension); see :func:`rangeloc.local.local_view`."""
    _format_of(path)
    save_figure(render_local(view, dpi=dpi, size=size, title=title), path)
