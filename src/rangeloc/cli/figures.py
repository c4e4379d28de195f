"""``rangeloc figure1`` and ``rangeloc local``: the seed paper's pictures, recomputed.

matplotlib is imported only when a command runs (via :mod:`rangeloc.plot`),
so building the parser for any other command stays light.  Degrees on the
command line, radians below it.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from .common import integer, metres, number, numbers, require


def _add_output(p: argparse.ArgumentParser, size: tuple[float, float], what: str) -> None:
    p.add_argument("--dpi", type=integer(1), default=150, help="raster resolution in dots per inch (default 150)")
    p.add_argument(
        "--size", type=numbers(2), default=size, metavar="W,H",
        help=f"{what} in inches (default {size[0]:g},{size[1]:g}); a PNG is W*dpi x H*dpi pixels",
    )


def register(sub) -> None:
    f1 = sub.add_parser(
        "figure1",
        help="recompute and draw the five panels of the paper's Figure 1",
        description="Recompute the five queries of the seed paper's Figure 1 (square map, and the square "
        "with five obstacles) with the solver and draw them: free space grey, walls blue, loci orange and "
        "one witness (green) per locus.  Writes figure1_panel1..5 and the combined sheet figure1.",
    )
    f1.add_argument("--out", metavar="DIR", default=".", help="output folder, created if missing (default: .)")
    f1.add_argument("--format", choices=["png", "svg", "pdf"], default="png", help="file format (default png)")
    _add_output(f1, (6.0, 6.5), "size of each panel file")
    f1.add_argument(
        "--sheet-size", type=numbers(2), default=(15.0, 3.55), metavar="W,H",
        help="size of the combined sheet in inches (default 15,3.55)",
    )
    f1.set_defaults(func=run_figure1)

    lo = sub.add_parser(
        "local",
        help="the paper's local view: two walls at the origin and both ellipses",
        description="Two walls through the origin, L1 on the x axis and L2 with slope M2 (or at an angle): "
        "the positions where the sensor reads D1 on L1, turns by ALPHA and reads D2 on L2 form an ellipse; "
        "the paper's quartic is its product with the ellipse of the opposite rotation.  Draws the actual "
        "(+alpha) ellipse solid, the mirrored (-alpha) one dashed, each with its equation.",
    )
    lo.add_argument("--alpha", type=number, required=True, metavar="DEG", help="rotation between the readings, degrees (CCW)")
    lo.add_argument("--d1", type=metres, required=True, metavar="D1", help="first reading (on L1), metres")
    lo.add_argument("--d2", type=metres, required=True, metavar="D2", help="second reading (on L2), metres")
    wall = lo.add_mutually_exclusive_group()
    wall.add_argument("--slope", type=number, metavar="M2", help="slope of L2 (default: L2 is the y axis)")
    wall.add_argument("--angle", type=number, metavar="DEG", help="angle of L2 from the x axis, degrees")
    lo.add_argument("--out", metavar="FILE", default="local.png", help="output figure, .png, .svg or .pdf (default local.png)")
    _add_output(lo, (7.0, 7.0), "figure size")
    lo.set_defaults(func=run_local)


def _check_size(size) -> tuple[float, float]:
    require(all(math.isfinite(v) and v > 0 for v in size), f"--size needs two positive numbers, got {size!r}")
    return (float(size[0]), float(size[1]))


def run_figure1(args: argparse.Namespace) -> int:
    from ..plot import figure1

    paths = figure1(
        args.out, dpi=args.dpi, size=_check_size(args.size), sheet_size=_check_size(args.sheet_size), fmt=args.format
    )
    for p in paths:
        print(p)
    return 0


def run_local(args: argparse.Namespace) -> int:
    from ..local import format_conic, local_view
    from ..plot import plot_local

    angle = None if args.angle is None else math.radians(args.angle)
    view = local_view(math.radians(args.alpha), args.d1, args.d2, slope=args.slope, angle=angle)
    plot_local(view, Path(args.out), dpi=args.dpi, size=_check_size(args.size))
    print(f"+alpha (actual):   {format_conic(view.actual.conic, 6)}")
    print(f"-alpha (mirrored): {format_conic(view.mirrored.conic, 6)}")
    print(f"figure written to {args.out}")
    return 0
