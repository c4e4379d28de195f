"""``rangeloc simulate``: the readings a rig would take at a pose."""

from __future__ import annotations

import argparse
import json
import math

from .. import tolerance as tol
from .common import add_noise_arguments, add_rig_arguments, load_map, noise_from_args, numbers, require, rig_from_args


def register(sub) -> None:
    p = sub.add_parser(
        "simulate",
        help="print the readings of a rig at a pose",
        description="Cast the rig's rays from POSE in MAP and print the distance each reads.",
    )
    p.add_argument("map", metavar="MAP", help="map file (any format rangeloc reads)")
    p.add_argument("--pose", type=numbers(3), required=True, metavar="X,Y,DEG", help="position (m) and heading (deg) of beam 1")
    add_rig_arguments(p, readings=False)
    add_noise_arguments(p, knob=False)
    p.add_argument("--seed", type=int, default=0, help="seed of the noise drawn with --noise/--noise-rel/--angle-noise (default 0)")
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
    noise = noise_from_args(args)
    pose = (x, y, math.radians(deg))
    if noise is None:
        readings = simulate(workspace, rig, pose)
        exact = readings
    else:
        readings, exact = perturbed_readings(workspace, rig, pose, noise, args.seed)
    if args.json:
        out = {"pose": list(pose), "readings": readings.tolist()}
        if noise is not None:
            out["true"] = exact.tolist()
            out["noise"] = noise.to_json()
        print(json.dumps(out))
    else:
        for k, d in enumerate(readings):
            print(f"d{k + 1} = {d:.12g}" + (f"   (true {exact[k]:.12g})" if noise is not None else ""))
        print("--readings " + ",".join(f"{d:.12g}" for d in readings))
    return 0


def perturbed_readings(workspace, rig, pose, noise, seed: int):
    """Readings of a rig at a pose with errors drawn within the noise bounds (seeded).

    Beams 2.. are turned by an error drawn in [-angle, angle] before casting;
    each reading r then lies within the bounds of the true distance t:
    |t - r| <= abs + rel * r.  Returns (readings, true distances).
    """
    import numpy as np

    from ..rig import Beam, Rig
    from ..solver import simulate

    rng = np.random.default_rng(seed)
    turn = rng.uniform(-noise.angle, noise.angle, len(rig)) if noise.angle else np.zeros(len(rig))
    turn[0] = 0.0
    true_rig = Rig(tuple(Beam(b.origin, b.angle + float(t)) for b, t in zip(rig.beams, turn)))
    true = simulate(workspace, true_rig, pose)
    u = rng.uniform(-1.0, 1.0, len(true))
    # r = t + e with |e| = u (abs + rel r): e = u (abs + rel t) / (1 - u rel).
    readings = true + u * (noise.abs + noise.rel * true) / (1.0 - u * noise.rel)
    return readings, true
