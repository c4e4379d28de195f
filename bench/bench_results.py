"""What building the answer costs beside the solve: ``locate`` alone, then iterating the loci, ``to_json()``, ``dumps()``.

Usage::

    python bench/bench_results.py                      # office maps of 2,000 and 10,000 edges, 20 queries
    python bench/bench_results.py --edges 2000 --queries 50

For each query (a random free pose of the rotating rig, its exact
readings) the three variants run back to back, in rotating order, so that
the machine's load touches them alike: ``locate`` (the columnar answer),
``locate`` + ``list(result.loci)`` (one Python object per locus),
``locate`` + ``result.to_json()`` (the ``rangeloc-loci/1`` document as
dicts) and ``locate`` + ``result.dumps()`` (the same document as compact
JSON bytes, what the viewer sends; the CLI's ``--json`` writes it indented).
The table gives the medians and the overhead of each over ``locate``
alone, median over queries of the per-query ratio (target: at most 20 %).
A version of rangeloc without ``Result.dumps`` shows "-" in its columns.

The last column is a yardstick for ``to_json()``: the same loci (the list
of dicts of the document) loaded back, and dropped, by ``marshal.loads``
from bytes made beforehand -- CPython's own fastest loader of dicts, lists
and numbers -- with the garbage collector off, as a share of ``locate``.  ``to_json()`` makes its objects
straight from the columns through the C API; what it costs is CPython's
allocation and freeing of those objects (36 per arc), which no builder of
a document of one dict per locus avoids.
"""

from __future__ import annotations

import argparse
import gc
import marshal
import sys
import time

import numpy as np

try:
    from bench import office_map, random_free_pose
except ImportError:  # pragma: no cover - run from elsewhere
    sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parent))
    from bench import office_map, random_free_pose

from rangeloc import Rig, locate, simulate
from rangeloc.loci import Result


def _time(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--edges", type=int, nargs="*", default=[2000, 10000])
    ap.add_argument("--queries", type=int, default=20)
    ap.add_argument("--seed", type=int, default=3)
    args = ap.parse_args(argv)
    rig = Rig.rotating(1.0)
    has_dumps = hasattr(Result, "dumps")
    print(f"{'map':<14}{'edges':>7}{'loci (med)':>12}{'locate ms':>11}{'+ list ms':>11}{'+ to_json ms':>14}{'+ dumps ms':>12}"
          f"{'list +%':>9}{'to_json +%':>12}{'dumps +%':>10}{'marshal +%':>12}")
    for target in args.edges:
        ws = office_map(target, seed=0)
        rng = np.random.default_rng(args.seed)
        queries = [simulate(ws, rig, random_free_pose(ws, rng)) for _ in range(args.queries)]
        locate(ws, rig, queries[0]).to_json()  # (threads started, grid built: not timed)
        variants = {
            "locate": lambda d: locate(ws, rig, d),
            "list": lambda d: list(locate(ws, rig, d).loci),
            "json": lambda d: locate(ws, rig, d).to_json(),
        }
        if has_dumps:
            variants["dumps"] = lambda d: locate(ws, rig, d).dumps()
        t = {k: [] for k in variants}
        n_loci, floor = [], []
        for q, d in enumerate(queries):
            order = list(variants)[q % len(variants):] + list(variants)[: q % len(variants)]
            for k in order:
                t[k].append(_time(lambda: variants[k](d)))
            result = locate(ws, rig, d)
            n_loci.append(len(result.loci))
            blob = marshal.dumps(result.to_json()["loci"])
            gc.disable()  # (the collector off, as to_json() keeps it off its containers)
            try:
                floor.append(_time(lambda: marshal.loads(blob)))
            finally:
                gc.enable()
        med = {k: 1e3 * float(np.median(v)) for k, v in t.items()}
        base = np.asarray(t["locate"])
        over = {k: 100 * float(np.median(np.asarray(t[k]) / base - 1.0)) for k in t if k != "locate"}
        floor_over = 100 * float(np.median(np.asarray(floor) / base))
        dumps_ms = f"{med['dumps']:>12.1f}" if has_dumps else f"{'-':>12}"
        dumps_over = f"{over['dumps']:>10.1f}" if has_dumps else f"{'-':>10}"
        print(f"{'office-' + str(target):<14}{ws.n_edges:>7}{int(np.median(n_loci)):>12}{med['locate']:>11.1f}"
              f"{med['list']:>11.1f}{med['json']:>14.1f}{dumps_ms}{over['list']:>9.1f}{over['json']:>12.1f}{dumps_over}"
              f"{floor_over:>12.1f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
