"""Regenerate the README's figures: ``docs/figure1.png``, ``docs/local.png`` and ``docs/single.png``.

Run from anywhere with rangeloc installed::

    python docs/make_figures.py

``figure1.png`` is the combined sheet of the seed paper's Figure 1, recomputed
with the solver (``rangeloc figure1`` writes it and the five single panels);
``local.png`` is the paper's local view for alpha = 60 degrees, d1 = 1 m,
d2 = 1.5 m and L2: y = 2x (``rangeloc local --alpha 60 --d1 1 --d2 1.5
--slope 2``); ``single.png`` the region of positions of a single reading
(2.2 m) on the square with five obstacles, exact (with the headings that read
2.2 m at one position) and with bounds of +-0.1 m.  All are kept below 300 KB.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from rangeloc import Noise, Rig, headings, locate, simulate
from rangeloc.local import local_view
from rangeloc.plot import (
    _figure_legend,
    _legend_handles,
    _new_figure,
    draw_result,
    figure1_sheet,
    paper_workspace,
    plot_local,
    query_label,
    save_figure,
)
from rangeloc.style import COLORS

DOCS = Path(__file__).resolve().parent
LIMIT = 300 * 1024  # bytes: the PNGs live in the repository


def single_reading_figure(path: Path, reading: float = 2.2, bound: float = 0.1) -> Path:
    """One reading on square5: exact and with +-bound noise, with the heading fans at two positions."""
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D

    ws = paper_workspace("square5")
    # A: in the area either way; B: in a hole of the exact area, inside once the reading has bounds
    spots = {"A": ((-1.45, 0.3), (-1.2, 0.72)), "B": ((0.0, -1.25), (0.28, -0.78))}
    fig = _new_figure((11.0, 5.9), 110)
    arts = {}
    for k, noise in enumerate((None, Noise(abs=bound))):
        ax = fig.add_subplot(1, 2, k + 1)
        result = locate(ws, Rig.single(), [reading], noise=noise)
        arts.update(draw_result(ax, ws, result, witnesses=False))
        total = sum(a.area for a in result.loci)
        holes = sum(len(a.rings) - 1 for a in result.loci)
        ax.set_title(f"{query_label(result.query)}: {len(result.loci)} area{'s' * (len(result.loci) != 1)}, "
                     f"{total:.2f} m², {holes} holes", fontsize=9.5)
        for name, (at, text_at) in spots.items():
            iv = headings(ws, at, reading, noise)
            rays = []
            for lo, hi in iv:
                for th in np.linspace(lo, hi, 9 if hi > lo else 1):
                    d = simulate(ws, Rig.single(), (at[0], at[1], th))[0]  # to where the ray stops
                    rays.append([at, [at[0] + np.cos(th) * d, at[1] + np.sin(th) * d]])
            if rays:
                ax.add_collection(LineCollection(rays, colors=COLORS["witness"], linewidths=1.0, zorder=6))
            ax.plot(*at, "o", ms=5, mfc="white", mec=COLORS["witness"], mew=1.6, zorder=7)
            what = "heading" if noise is None else "heading interval"
            label = f"{name}: {len(iv)} {what}{'s' * (len(iv) != 1)}"
            ax.annotate(label, at, xytext=text_at, fontsize=8, color="#1b5e20", zorder=8,
                        bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="none", alpha=0.8),
                        arrowprops=dict(arrowstyle="-", color=COLORS["witness"], lw=0.8))
    handles, labels = _legend_handles(arts)
    handles.append(Line2D([], [], color=COLORS["witness"], lw=1.0, marker="o", ms=5, mfc="white", markevery=[0]))
    labels.append("rays of the headings that read it (rangeloc.headings)")
    _figure_legend(fig, handles, labels, 11.0)
    save_figure(fig, path)
    return path


def main() -> int:
    sheet = figure1_sheet(DOCS / "figure1.png", dpi=130, size=(15, 3.55))
    local = DOCS / "local.png"
    plot_local(local_view(math.radians(60.0), 1.0, 1.5, slope=2.0), local, dpi=110, size=(7, 7))
    single = single_reading_figure(DOCS / "single.png")
    for path in (sheet, local, single):
        size = path.stat().st_size
        print(f"{path}  {size / 1024:.0f} KB")
        if size > LIMIT:
            raise SystemExit(f"{path} is {size / 1024:.0f} KB, over the {LIMIT // 1024} KB budget")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
