"""``rangeloc demo``: a query on the bundled paper workspace, with a figure."""

from __future__ import annotations

import argparse
import math
from importlib import resources


def register(sub) -> None:
    p = sub.add_parser(
        "demo",
        help="run the paper's Figure-1 panel-5 query on the bundled map and draw it",
        description="Locate a rotating sensor with d1 = 1 m, alpha = 45 deg, d2 = sqrt(2) m in the paper's "
        "square with five obstacles (bundled), print the loci and write a figure.",
    )
    p.add_argument("--out", default="rangeloc-demo.png", help="figure file (default rangeloc-demo.png)")
    p.set_defaults(func=run)


def bundled_map(name: str):
    """A :class:`Workspace` from the maps shipped inside the package."""
    from ..io import load_workspace

    with resources.as_file(resources.files("rangeloc") / "data" / name) as path:
        return load_workspace(path)


def run(args: argparse.Namespace) -> int:
    from ..rig import Rig
    from ..solver import locate
    from .common import loci_table

    workspace = bundled_map("square5.geojson")
    rig = Rig.rotating(math.radians(45.0))
    readings = (1.0, math.sqrt(2.0))
    result = locate(workspace, rig, readings)
    print(
        f"paper Figure 1, panel 5: square with five obstacles ({workspace.n_edges} edges), "
        f"d1 = 1 m, alpha = 45 deg, d2 = sqrt(2) m"
    )
    print(f"{len(result.loci)} loci in {1000 * result.stats['seconds']:.1f} ms")
    print(loci_table(result))
    from ..plot import plot_result

    plot_result(workspace, result, args.out)
    print(f"figure written to {args.out}")
    return 0
