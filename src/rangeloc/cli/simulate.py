"""``rangeloc simulate``: the readings a rig would take at a pose."""

from __future__ import annotations

import argparse
import json
import math

from .. import tolerance as tol
from .common import add_rig_arguments, load_map, numbers, require, rig_from_args


def register(sub) -> None:
    p = sub.add_parser(
        "simulate",
        help="print the readings of a rig at a pose",
        description="Cast the rig's rays from POSE in MAP and print the distance each reads.",
    )
    p.add_argument("map", metavar="MAP", help="map file (any format rangeloc reads)")
    p.add_argument("--pose", type=numbers(3), required=True, metavar="X,Y,DEG", help="position (m) and heading (deg) of beam 1")
    add_rig_arguments(p, readings=False)
    p.add_argument("--json", action="store_true", help="print the readings as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..solver import simulate

    rig = rig_from_args(args)
    workspace = load_map(args.map)
    x, y, deg = args.pose
    for name, v in (("x", x), ("y", y)):
        require(abs(v) <= tol.MAX_COORDINATE,
                f"--pose {name} = {v:g} m is beyond the {tol.MAX_COORDINATE:g} m the solver's tolerances hold for")
    readings = simulate(workspace, rig, (x, y, math.radians(deg)))
    if args.json:
        print(json.dumps({"pose": [x, y, math.radians(deg)], "readings": readings.tolist()}))
    else:
        for k, d in enumerate(readings):
            print(f"d{k + 1} = {d:.12g}")
        print("--readings " + ",".join(f"{d:.12g}" for d in readings))
    return 0
