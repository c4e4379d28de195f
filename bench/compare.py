"""Two installations of rangeloc timed query by query, alternately, on the same machine.

Usage::

    python bench/compare.py PYTHON_A PYTHON_B                 # e.g. two venvs' interpreters
    python bench/compare.py /work/venvs/before/bin/python .venv/bin/python --edges 1000 --queries 20

Each interpreter runs a worker process (this script with ``--worker``) that
builds the office maps of ``bench.py`` (seed 1) and the same queries as
``bench.py`` (30 per rig by default: rotating, two-sensor, K = 3, K = 6), warms
up, and then times the queries it is asked for.  Every query is timed by both
workers in turn -- A, B, B, A, and the next query B, A, A, B -- so that a
change in the machine's load hits both alike; the workers must return the same
number of loci.  Printed per map and rig: each side's median and 95th
percentile (mean of its two timings of a query) and the median over queries
of the ratio B / A, the figure that a shared, noisy machine disturbs least.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

RIGS = ("rotating", "two-sensor", "K=3", "K=6")


def worker(edges: list[int], queries: int) -> None:
    """Serve 'n kind q' requests on stdin with 'seconds loci' on stdout."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import bench  # noqa: E402  (this directory's bench.py, with the installed rangeloc)
    from rangeloc import locate

    maps = {n: bench.office_map(n, seed=1) for n in edges}
    for ws in maps.values():
        ws.edge_tree
    qs = {}
    for n, ws in maps.items():
        for kind in RIGS:
            rng = np.random.default_rng(1)
            qs[(n, kind)] = []
            for _ in range(queries):
                rig = bench.make_rig(kind, rng)
                _, readings = bench.simulated_pose(ws, rig, rng)
                qs[(n, kind)].append((rig, readings))
    n0 = edges[0]
    locate(maps[n0], *qs[(n0, RIGS[0])][0])
    print("ready", flush=True)
    for line in sys.stdin:
        n, kind, q = line.split()
        rig, readings = qs[(int(n), kind)][int(q)]
        t = time.perf_counter()
        res = locate(maps[int(n)], rig, readings)
        print(f"{time.perf_counter() - t} {len(res.loci)}", flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("python_a", nargs="?")
    ap.add_argument("python_b", nargs="?")
    ap.add_argument("--edges", type=int, nargs="*", default=[1000, 10000])
    ap.add_argument("--queries", type=int, default=30)
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        worker(args.edges, args.queries)
        return 0
    if not (args.python_a and args.python_b):
        ap.error("two interpreters are needed")
    cmd = [__file__, "--worker", "--queries", str(args.queries), "--edges", *map(str, args.edges)]
    procs = []
    for py in (args.python_a, args.python_b):
        p = subprocess.Popen([py, *cmd], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        if p.stdout.readline().strip() != "ready":
            sys.exit(f"compare: the worker of {py} did not start")
        procs.append(p)

    def ask(p, n, kind, q):
        p.stdin.write(f"{n} {kind} {q}\n")
        p.stdin.flush()
        t, c = p.stdout.readline().split()
        return float(t), int(c)

    print(f"A = {args.python_a}\nB = {args.python_b}")
    print(f"{'edges':>6}  {'rig':<11}{'A median ms':>12}{'A p95':>8}{'B median ms':>12}{'B p95':>8}{'B/A (median)':>14}")
    for n in args.edges:
        for kind in RIGS:
            times = ([], [])
            for q in range(args.queries):
                order = (0, 1, 1, 0) if q % 2 == 0 else (1, 0, 0, 1)
                got, loci = ([], []), [None, None]
                for side in order:
                    t, loci[side] = ask(procs[side], n, kind, q)
                    got[side].append(t)
                if loci[0] != loci[1]:
                    sys.exit(f"compare: {n} edges, {kind}, query {q}: {loci[0]} loci against {loci[1]}")
                for side in (0, 1):
                    times[side].append(float(np.mean(got[side])))
            a, b = (np.array(t) for t in times)
            print(
                f"{n:>6}  {kind:<11}{1000 * np.median(a):>12.1f}{1000 * np.percentile(a, 95):>8.1f}"
                f"{1000 * np.median(b):>12.1f}{1000 * np.percentile(b, 95):>8.1f}{np.median(b / a):>14.3f}",
                flush=True,
            )
    for p in procs:
        p.stdin.close()
        p.wait()
    return 0


if __name__ == "__main__":
    sys.exit(main())
