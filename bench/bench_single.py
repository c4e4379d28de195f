"""Query-time benchmark of single readings (the region of possible positions).

Usage::

    python bench/bench_single.py                      # office maps of 100, 1,000 and 10,000 edges, and FDML's scenes
    python bench/bench_single.py --edges 1000 --queries 10 --fdml none
    python bench/bench_single.py --noise 0.02         # readings with +-2 cm bounds

For each map it simulates random true poses (uniform in free space, random
heading), reads one beam, and locates from that reading alone; it prints the
median and 95th-percentile query time (the whole of ``locate``: curves,
splits, arrangement, membership of the faces, polygons), the median number of
areas (connected faces) and of stretches of candidate curves, and the
process's CPU time per query (the machine may be shared: wall times then
stretch while the CPU time does not).

Targets (2-core machine): median <= 50 ms at 1,000 edges and <= 500 ms at
10,000 edges.  For comparison, FDML (C++/CGAL, same lab) took 2.2 s on its
274-vertex ``checkpoint`` scene and 21-41 s at about 2,000 vertices (after
250 s of preprocessing) on this machine.
"""

from __future__ import annotations

import argparse
import math
import os
import resource
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench import office_map, simulated_pose  # noqa: E402

from rangeloc import Noise, Rig, Workspace, load_workspace, locate  # noqa: E402

FDML = Path(__file__).resolve().parents[2] / "shared" / "maps" / "fdml"


def run_queries(ws: Workspace, n: int, seed: int, noise_abs: float):
    rng = np.random.default_rng(seed)
    rig = Rig.single()
    wall, cpu, areas, stretches = [], [], [], []
    for _ in range(n):
        _, readings = simulated_pose(ws, rig, rng)
        noise = Noise(abs=noise_abs) if noise_abs > 0 else None
        c0, t0 = time.process_time(), time.perf_counter()
        res = locate(ws, rig, readings, noise=noise)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        areas.append(len(res.loci))
        stretches.append(res.stats["stretches"])
    return np.array(wall), np.array(cpu), np.array(areas), np.array(stretches)


def row(name: str, ws: Workspace, n: int, seed: int, noise_abs: float) -> str:
    wall, cpu, areas, stretches = run_queries(ws, n, seed, noise_abs)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return (
        f"{name:<16}{ws.n_edges:>7}{len(wall):>8}{1000 * np.median(wall):>11.1f}{1000 * np.percentile(wall, 95):>9.1f}"
        f"{1000 * np.median(cpu):>10.1f}{np.median(areas):>8.0f}{np.median(stretches):>11.0f}{peak:>9.0f}"
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--edges", type=int, nargs="*", default=[100, 1000, 10000])
    ap.add_argument("--queries", type=int, default=20, help="queries per office map")
    ap.add_argument("--fdml", nargs="*", default=["checkpoint.json", "lab.poly", "09_symetric.json", "scene08.json"],
                    help="FDML scenes (files in shared/maps/fdml), or 'none'")
    ap.add_argument("--fdml-queries", type=int, default=10)
    ap.add_argument("--noise", type=float, default=0.0, help="absolute noise bound of the readings, metres")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    warm = office_map(20, seed=0)
    locate(warm, Rig.single(), [1.0])
    print(f"first query of the process (kernel load): {time.perf_counter() - t0:.2f} s; load average {os.getloadavg()[0]:.1f}")
    print(f"{'map':<16}{'edges':>7}{'queries':>8}{'median ms':>11}{'p95 ms':>9}{'cpu ms':>10}{'areas':>8}{'stretches':>11}{'peak MB':>9}")
    for target in args.edges:
        ws = office_map(target, seed=args.seed)
        print(row(ws.source, ws, args.queries, args.seed, args.noise), flush=True)
    if args.fdml != ["none"]:
        for name in args.fdml:
            path = FDML / name
            if not path.exists():
                print(f"{name}: not found under {FDML}", flush=True)
                continue
            ws = load_workspace(path)
            print(row(Path(name).stem, ws, args.fdml_queries, args.seed, args.noise), flush=True)
    print(f"load average at the end {os.getloadavg()[0]:.1f} (2 cores)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
