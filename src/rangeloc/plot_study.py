"""Heat maps of a localizability study (matplotlib, imported inside the functions).

One panel per rig: the map (free space grey, walls blue, as
:func:`rangeloc.plot.draw_workspace` draws it) and, on each grid cell, the
median ambiguity over the headings at its centre (total locus length in
metres for two beams, number of poses for three or more), clipped to free
space.  Panels of the same measure share one colour scale (logarithmic when
the values span more than a decade), so that designs compare by colour.
Cells without a pose (a centre outside free space, or skipped for an offset
sensor) stay grey.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

import numpy as np

from .errors import InputError
from .plot import _check_output, _new_figure, draw_workspace, save_figure
from .study import Study, ambiguity_measure

if TYPE_CHECKING:  # pragma: no cover - typing only
    from matplotlib.figure import Figure

    from .workspace import Workspace

#: Colour map of the ambiguity: dark = little, bright = much.
CMAP = "viridis"

_LABEL = {"length": "total locus length (m)", "n_loci": "poses explaining the readings"}


def _norm(values: np.ndarray):
    from matplotlib.colors import LogNorm, Normalize

    v = values[np.isfinite(values)]
    if v.size == 0:
        return Normalize(0.0, 1.0)
    pos = v[v > 0]
    lo, hi = (float(pos.min()), float(pos.max())) if pos.size else (0.0, float(v.max()))
    if pos.size and hi > 10 * lo:
        return LogNorm(lo, hi, clip=True)
    lo = min(lo, float(v.min()))
    return Normalize(lo, hi if hi > lo else lo + 1.0, clip=True)


def render_localizability(
    workspace: "Workspace",
    result: Study,
    rigs: Sequence[str] | None = None,
    *,
    columns: int = 3,
    panel_width: float = 4.2,
    dpi: float = 110,
) -> "Figure":
    """The heat maps of ``rigs`` (default: every rig of the study), one panel each, side by side."""
    names = [n for n, _ in result.rigs] if rigs is None else list(rigs)
    if not names:
        raise InputError("no rig to draw")
    rig_of = dict(result.rigs)
    for n in names:
        if n not in rig_of:
            raise InputError(f"no rig named {n!r} in the study (rigs: {', '.join(rig_of)})")
    columns = max(1, min(columns, len(names)))
    rows = math.ceil(len(names) / columns)
    x0, y0, x1, y1 = workspace.bounds
    aspect = (y1 - y0) / max(x1 - x0, 1e-12)
    size = (panel_width * columns + 1.0, (panel_width * aspect + 0.45) * rows + 0.1)
    dpi, size = _check_output(dpi, size)
    fig = _new_figure(size, dpi)
    axes = np.atleast_1d(fig.subplots(rows, columns, squeeze=False)).ravel()
    grid = result.grid
    medians = {n: result.medians(n) for n in names}
    measures = {n: ambiguity_measure(rig_of[n])[0] for n in names}
    norms = {m: _norm(np.concatenate([medians[n].ravel() for n in names if measures[n] == m])) for m in set(measures.values())}
    summaries = {r["name"]: r for r in result.summary["rigs"]}
    step = grid.step
    nx, ny = grid.shape
    extent = (grid.origin[0] - step / 2, grid.origin[0] + (nx - 0.5) * step, grid.origin[1] - step / 2, grid.origin[1] + (ny - 0.5) * step)
    images = {}
    for ax, name in zip(axes, names):
        arts = draw_workspace(ax, workspace)
        m = measures[name]
        img = ax.imshow(
            np.ma.masked_invalid(medians[name]), origin="lower", extent=extent, cmap=CMAP, norm=norms[m],
            interpolation="nearest", zorder=arts["free"].get_zorder() + 0.5,
        )
        img.set_clip_path(arts["free"])
        images.setdefault(m, (img, []))[1].append(ax)
        s = summaries[name]
        a = s["ambiguity"]
        unique = s["uniquely_localized"]
        bits = [f"median {a['median']:.3g} {a['unit']}, p95 {a['p95']:.3g}" if a["median"] is not None else "no pose"]
        if unique is not None and (s["unique"] or len(rig_of[name]) > 2):
            bits.append(f"{100 * unique:.2g} % unique")
        if s["not_found"]:
            bits.append(f"{s['not_found']} NOT FOUND")
        ax.set_title(f"{name}: " + ", ".join(bits), fontsize=8.5, pad=3)
        ax.tick_params(labelsize=6.5)
    for ax in axes[len(names):]:
        ax.set_visible(False)
    for m, (img, axs) in images.items():
        bar = fig.colorbar(img, ax=list(axs), shrink=0.85, pad=0.015, aspect=30)
        bar.set_label(f"median over {grid.headings} headings: {_LABEL[m]}", fontsize=7.5)
        bar.ax.tick_params(labelsize=6.5)
    return fig


def plot_localizability(
    workspace: "Workspace",
    result: Study,
    path: str | Path,
    rigs: Sequence[str] | None = None,
    *,
    columns: int = 3,
    panel_width: float = 4.2,
    dpi: float = 110,
) -> Path:
    """Write the heat maps (see :func:`render_localizability`) to ``path`` (.png, .svg or .pdf)."""
    fig = render_localizability(workspace, result, rigs, columns=columns, panel_width=panel_width, dpi=dpi)
    return save_figure(fig, path)
