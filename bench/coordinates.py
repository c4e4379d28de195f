"""How far from the origin do the solver's tolerances hold?  (``tolerance.MAX_COORDINATE``)

Usage::

    python bench/coordinates.py                          # offsets 1e4 .. 4e6, 64 maps each
    python bench/coordinates.py --offsets 5e5,1e6 --maps 192 --first 64

For each offset it builds random maps of the property tests (convex, star,
rectilinear, with holes; 5 cm to 150 m; tests/strategies.py), moves them that
far from (0, 0) in a random direction, and checks three random true poses
each with a rotating or a two-sensor rig: the true pose must lie on a
returned locus within 1e-7 of the map's size (the property tests' tolerance)
and every locus must reproduce the readings (tests/reference.py, an
independent ray caster).  Warnings are errors.  It prints, per offset, the
count of passing checks, misses (true pose not found), invalid loci, and
the worst relative miss among them; a miss is printed with its seed.

Coordinates beyond ``tolerance.max_coordinate(size)`` are refused by
``Workspace``, so this script lifts that check while it measures.
"""

from __future__ import annotations

import argparse
import math
import sys
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import strategies as S  # noqa: E402
from reference import Edges, check_loci_valid, distance_to_loci  # noqa: E402

from rangeloc import InputError, Rig, locate, simulate  # noqa: E402
from rangeloc import tolerance as tol  # noqa: E402

KINDS = ("convex", "star", "holes", "rectilinear")
SCALES = (0.05, 1.0, 25.0, 150.0)


def run(offset: float, first: int, last: int, poses: int = 3, scales=SCALES) -> dict:
    tally = {"ok": 0, "miss": 0, "invalid": 0, "refused": 0}
    worst = 0.0
    for seed in range(first, last):
        rng = np.random.default_rng(seed)
        kind = KINDS[seed % len(KINDS)]
        scale = scales[seed // len(KINDS) % len(scales)]
        ang = rng.uniform(0, 2 * math.pi)
        ws = S.build_map(kind, rng, rng.uniform(0, 2 * math.pi), scale, offset * np.array([math.cos(ang), math.sin(ang)]))
        E = Edges.of(ws)
        alpha = rng.uniform(0.2, 3.0) * rng.choice([-1, 1])
        rig = Rig.rotating(alpha) if seed % 2 else Rig.two_sensor(alpha, (0.1 * scale, -0.05 * scale))
        for _ in range(poses):
            pose = S.random_free_pose(ws, rig, rng)
            if pose is None:
                continue
            try:
                d = simulate(ws, rig, pose)
                res = locate(ws, rig, d)
            except InputError:
                tally["refused"] += 1
                continue
            dist = distance_to_loci(res.loci, np.array([pose]), theta_slack=1e-7, theta_tol=1e-7)[0]
            worst = max(worst, dist / scale)
            if not dist <= 1e-7 * max(1.0, scale):
                tally["miss"] += 1
                print(f"  miss: offset {offset:g} seed {seed} {kind} {scale:g} m, true pose {pose} "
                      f"{dist:.3g} m from every locus, readings {d.tolist()}", flush=True)
            elif check_loci_valid(E, rig, d, res.loci, n=8):
                tally["invalid"] += 1
                print(f"  invalid locus: offset {offset:g} seed {seed} {kind} {scale:g} m", flush=True)
            else:
                tally["ok"] += 1
    tally["worst_relative_miss"] = worst
    return tally


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--offsets", default="1e4,1e5,5e5,1e6,2e6,4e6", help="comma-separated distances from (0, 0), metres")
    ap.add_argument("--maps", type=int, default=64, help="maps per offset (seeds first .. maps - 1)")
    ap.add_argument("--first", type=int, default=0, help="first seed")
    ap.add_argument("--scales", default=",".join(map(str, SCALES)), help="map sizes, metres (default 0.05,1,25,150)")
    args = ap.parse_args(argv)
    warnings.simplefilter("error")
    tol.MAX_COORDINATE = tol.MAX_COORDINATE_RATIO = math.inf  # measure beyond the limits too
    print(f"{'offset (m)':>10}  {'ok':>5}  {'miss':>5}  {'invalid':>7}  worst relative miss")
    for off in (float(v) for v in args.offsets.split(",")):
        t = run(off, args.first, args.maps, scales=[float(v) for v in args.scales.split(",")])
        print(f"{off:>10.0e}  {t['ok']:>5}  {t['miss']:>5}  {t['invalid']:>7}  {t['worst_relative_miss']:.2e}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
