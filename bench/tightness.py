"""Tightness of bounded-noise answers on the Figure-1 queries: returned xy-area / feasible xy-area.

Usage::

    python bench/tightness.py                     # default tightness, and 0.0125
    python bench/tightness.py --tightness 0.05 0.01 --samples 20000

For each of the paper's five Figure-1 queries and each bound (0.01 m and
0.05 m), the answer's xy-area (union of all cells) against the feasible
xy-area, estimated without bias from uniform samples of the answer whose
feasibility is decided exactly (tests/noise_reference.py: heading sets as
unions of intervals from each sample's exact radial function).  Also the
query time and the number of cells.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
import shapely

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import noise_reference as NR  # noqa: E402

from rangeloc import Rig, load_workspace, locate  # noqa: E402
from rangeloc.noise import Noise  # noqa: E402
from rangeloc.solver import NOISE_TIGHTNESS  # noqa: E402

MAPS = ROOT.parent / "shared" / "maps" / "paper"
PANELS = [("square1", 90, (1.0, 1.0)), ("square1", 90, (1.0, math.sqrt(2))), ("square1", 45, (1.0, math.sqrt(2))),
          ("square1", 180, (1.0, math.sqrt(2))), ("square5", 45, (1.0, math.sqrt(2)))]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tightness", type=float, nargs="*", default=[NOISE_TIGHTNESS, 0.0125])
    ap.add_argument("--samples", type=int, default=20000)
    args = ap.parse_args(argv)
    maps = {name: load_workspace(MAPS / f"{name}.geojson") for name in ("square1", "square5")}
    rng = np.random.default_rng(0)
    print(f"{'panel':<7}{'bound':>7}{'tightness':>11}{'ratio':>8}{'cells':>8}{'ms':>8}")
    for t in args.tightness:
        for b in (0.01, 0.05):
            for n, (name, alpha, d) in enumerate(PANELS):
                ws, noise = maps[name], Noise(abs=b)
                rig = Rig.rotating(math.radians(alpha))
                t0 = time.perf_counter()
                res = locate(ws, rig, d, noise=noise, tightness=t)
                ms = 1e3 * (time.perf_counter() - t0)
                union = shapely.union_all(res.loci.blocks[0].polygons())
                pts = NR.sample_in(union, args.samples, rng)
                f = NR.feasible_positions(ws, d, noise, math.radians(alpha), pts).mean()
                print(f"{n + 1:<7}{b:>7g}{t:>11g}{1 / f:>8.3f}{res.stats['cells']:>8}{ms:>8.0f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
