"""Regenerate the README's localizability example: which alpha is best for turtlebot3_world?

Run from anywhere with rangeloc installed (a few minutes on two cores)::

    python docs/make_study_figures.py [--workers N | --serial] [--out DIR]

It runs the study of ``docs/turtlebot3-alphas.yaml`` (rotating sensors,
alpha from 15 to 180 degrees) over the ROS map
``shared/maps/ros/turtlebot3_world.yaml`` (converted on load), grid 0.15 m,
16 headings, positions at least 0.1 m from the walls (about the robot's
radius) -- the same as::

    rangeloc study turtlebot3_world.yaml --rigs docs/turtlebot3-alphas.yaml \\
        --grid 0.15 --headings 16 --clearance 0.1 --out study-turtlebot3

and writes ``docs/study-turtlebot3.png`` (the heat maps of the best and the
worst design side by side, one colour scale) and ``docs/study-turtlebot3.md``
(the ranking).  The study's files stay in ``--out`` (default
``build/study-turtlebot3``): a second run reuses them.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from rangeloc.io.maps import load_workspace
from rangeloc.io.rigsets import load_rig_set
from rangeloc.plot_study import plot_localizability
from rangeloc.study import local_cluster, rank, ranking_markdown, study

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
MAP = ROOT.parent / "shared" / "maps" / "ros" / "turtlebot3_world.yaml"
RIGS = DOCS / "turtlebot3-alphas.yaml"
STEP, HEADINGS, CLEARANCE = 0.15, 16, 0.1
LIMIT = 300 * 1024  # bytes: the PNGs live in the repository


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    how = ap.add_mutually_exclusive_group()
    how.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    how.add_argument("--serial", action="store_true")
    ap.add_argument("--out", default=str(ROOT / "build" / "study-turtlebot3"))
    args = ap.parse_args()

    ws = load_workspace(MAP)
    rigs = load_rig_set(RIGS)
    if args.serial:
        result = study(ws, rigs, STEP, HEADINGS, clearance=CLEARANCE, out=args.out, progress=True)
    else:
        from dask.distributed import Client

        with local_cluster(args.workers) as cluster, Client(cluster) as client:
            result = study(ws, rigs, STEP, HEADINGS, client=client, clearance=CLEARANCE, out=args.out, progress=True)
    print(f"{result.computed} chunks computed, {result.reused} reused, {result.wall_seconds:.0f} s; "
          f"{result.table.num_rows:,} rows, {result.not_found} not found")
    ranking = rank(result.summary)
    table = ranking_markdown(ranking)
    print(table)
    best, worst = ranking[0]["rig"], ranking[-1]["rig"]
    png = plot_localizability(ws, result, DOCS / "study-turtlebot3.png", [best, worst], columns=2, panel_width=4.0, dpi=100)
    md = DOCS / "study-turtlebot3.md"
    md.write_text(
        f"Ranking of `{RIGS.name}` on turtlebot3_world (grid {STEP} m, {HEADINGS} headings, clearance {CLEARANCE} m; "
        f"{result.grid.n_poses:,} poses per rig), written by `python docs/make_study_figures.py`:\n\n" + table
    )
    size = png.stat().st_size
    print(f"{png}  {size / 1024:.0f} KB\n{md}")
    if size > LIMIT:
        raise SystemExit(f"{png} is {size / 1024:.0f} KB, over the {LIMIT // 1024} KB budget")
    return 1 if result.not_found else 0


if __name__ == "__main__":
    raise SystemExit(main())
