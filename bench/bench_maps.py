"""Benchmark of real maps: occupancy-grid conversion and locate on a converted SLAM map.

Usage::

    python bench/bench_maps.py                        # every shared ROS map, 50 queries on willow
    python bench/bench_maps.py --queries 20 --seed 3
    python bench/bench_maps.py --locate-map willow --tolerances 0.05 0.1 0.2
    python bench/bench_maps.py --profile              # where locate's time goes (cProfile)

Conversion: for each map in ``shared/maps/ros`` at the default options
(tolerance half a cell, min area 4 cells, largest region), the best of
``--repeat`` uncached conversions in a warm process (the one-off import of
scikit-image, ~0.5 s, is reported apart), the time of a cache hit from disk
(what a repeated ``rangeloc locate map.yaml`` pays), the size of the result
and its fidelity figures.

Locate: ``--queries`` random true poses on the converted ``--locate-map``
(uniform in free space, at least 5 cm from a wall, random heading, rotating
sensor with a random turn in [20, 340] degrees), simulated readings, then
``locate``; median and 95th-percentile time, median loci, and the medians of
the solver's ``stats`` counters.

Targets (2-core machine): conversion of willow <= 2 s, of warehouse <= 5 s;
locate on the converted willow map: median <= 200 ms.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import shapely

ROOT = Path(__file__).resolve().parents[1]

# The installed package (pip install -e .): its kernels are a compiled
# extension, which a bare src/ directory on sys.path does not have.
try:
    from rangeloc import Rig, Workspace, locate, simulate
    from rangeloc.io import occupancy as occ
except ImportError as exc:  # pragma: no cover
    sys.exit(f"bench_maps: cannot import rangeloc ({exc}); install it first: pip install -e .")

ROS = ROOT.parent / "shared" / "maps" / "ros"  # --ros-dir overrides
TARGETS = {"willow": 2.0, "warehouse": 5.0}
LOCATE_TARGET_MS = 200.0


def table(rows: list[list[str]], header: list[str]) -> str:
    widths = [max(len(h), *(len(r[c]) for r in rows)) for c, h in enumerate(header)]
    out = ["  ".join(h.rjust(w) if c else h.ljust(w) for c, (h, w) in enumerate(zip(header, widths)))]
    out.append("  ".join("-" * w for w in widths))
    for r in rows:
        out.append("  ".join(v.rjust(w) if c else v.ljust(w) for c, (v, w) in enumerate(zip(r, widths))))
    return "\n".join(out)


def bench_conversion(names: list[str], repeat: int) -> None:
    t = time.perf_counter()
    import skimage.measure  # noqa: F401  (lazy module: the first call pays for scipy.ndimage)

    occ.grid_to_geometry(occ.read_occupancy(ROS / "turtlebot3_world.yaml"))
    print(f"one-off import of the image stack (scikit-image, scipy.ndimage): {time.perf_counter() - t:.2f} s\n")
    rows = []
    for name in names:
        path = ROS / f"{name}.yaml"
        times = []
        for _ in range(repeat):
            _, stats = occ.convert_occupancy(path, cache=False)
            times.append(stats.seconds)
        # A cache hit from disk, in this process (memory cache emptied), plus the Workspace build.
        with tempfile.TemporaryDirectory() as d:
            os.environ[occ.CACHE_ENV] = d
            occ.clear_memory_cache()
            occ.convert_occupancy(path)
            occ.clear_memory_cache()
            t0 = time.perf_counter()
            geom, hit = occ.convert_occupancy(path)
            t_hit = time.perf_counter() - t0
            assert hit.cached
            t0 = time.perf_counter()
            Workspace.from_shapely(geom, source=str(path))
            t_ws = time.perf_counter() - t0
            occ.clear_memory_cache()
        best = min(times)
        target = TARGETS.get(name)
        rows.append(
            [
                name,
                f"{stats.width}x{stats.height}",
                f"{stats.resolution:g}",
                f"{best:.3f}",
                f"{target:g}" if target else "-",
                ("ok" if best <= target else "MISSED") if target else "",
                f"{1000 * t_hit:.1f}",
                f"{1000 * t_ws:.1f}",
                str(stats.edges),
                str(stats.holes),
                f"{stats.area:.1f}",
                f"{stats.iou:.4f}",
                f"{stats.hausdorff:.3f}",
                f"{stats.max_vertex_deviation:.1e}",
                f"{stats.dropped_holes}",
            ]
        )
    print(f"Conversion at the default options (best of {repeat}, warm process)")
    print(
        table(
            rows,
            ["map", "cells", "res m", "convert s", "target s", "", "cache hit ms", "Workspace ms",
             "edges", "holes", "area m2", "IoU", "Hausdorff m", "vertex dev m", "speckles"],
        )
    )


def random_poses(ws: Workspace, n: int, rng: np.random.Generator, clearance: float = 0.05):
    g = ws.geometry
    x0, y0, x1, y1 = g.bounds
    boundary = g.boundary
    out = []
    while len(out) < n:
        x, y = rng.uniform(x0, x1), rng.uniform(y0, y1)
        p = shapely.Point(x, y)
        if g.contains(p) and boundary.distance(p) > clearance:
            out.append((x, y, rng.uniform(0, 2 * math.pi), rng.uniform(math.radians(20), math.radians(340))))
    return out


def bench_locate(name: str, tolerances: list[float | None], queries: int, seed: int, profile: bool) -> None:
    rows = []
    counters_rows = []
    for tol in tolerances:
        geom, stats = occ.convert_occupancy(ROS / f"{name}.yaml", tolerance=tol, cache=False)
        ws = Workspace.from_shapely(geom, source=name)
        rng = np.random.default_rng(seed)
        poses = random_poses(ws, queries, rng)
        times, nloci, counters = [], [], {}
        prof = None
        if profile:
            import cProfile

            prof = cProfile.Profile()
        for x, y, th, alpha in poses:
            rig = Rig.rotating(alpha)
            d = simulate(ws, rig, (x, y, th))
            if prof:
                prof.enable()
            t0 = time.perf_counter()
            res = locate(ws, rig, d)
            times.append(time.perf_counter() - t0)
            if prof:
                prof.disable()
            nloci.append(len(res.loci))
            for k, v in res.stats.items():
                if isinstance(v, (int, float)) and k not in ("edges", "loci"):
                    counters.setdefault(k, []).append(v)
        ms = 1000 * np.array(times)
        label = f"{stats.tolerance:g}"
        rows.append(
            [
                f"{name} tol {label} m",
                str(ws.n_edges),
                str(queries),
                f"{np.median(ms):.1f}",
                f"{np.percentile(ms, 95):.1f}",
                f"{ms.max():.1f}",
                f"{np.median(nloci):.0f}",
                "ok" if np.median(ms) <= LOCATE_TARGET_MS else "MISSED",
            ]
        )
        counters_rows.append([f"tol {label} m"] + [f"{np.median(v):.4g}" for v in counters.values()])
        counter_names = list(counters)
        if prof:
            import io
            import pstats

            s = io.StringIO()
            pstats.Stats(prof, stream=s).sort_stats("cumulative").print_stats(25)
            print(f"cProfile of locate on {name} (tolerance {label} m), cumulative time, top 25:")
            print("\n".join(s.getvalue().splitlines()[:60]))
    print(f"\nLocate on the converted {name} map (rotating sensor, {queries} random poses, seed {seed}; target median <= {LOCATE_TARGET_MS:g} ms)")
    print(table(rows, ["map", "edges", "queries", "median ms", "p95 ms", "max ms", "median loci", ""]))
    print("\nMedians of locate's stats counters")
    print(table(counters_rows, ["map"] + counter_names))


def main() -> None:
    global ROS
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--maps", nargs="*", default=None, help="map names (default: every .yaml in the ROS directory)")
    ap.add_argument("--repeat", type=int, default=3, help="conversions per map (best is reported)")
    ap.add_argument("--locate-map", default="willow")
    ap.add_argument("--tolerances", nargs="*", type=float, default=None, help="tolerances (m) for the locate runs; default: the map's default")
    ap.add_argument("--queries", type=int, default=50)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--profile", action="store_true", help="cProfile summary of the locate calls")
    ap.add_argument("--no-locate", action="store_true")
    ap.add_argument("--ros-dir", type=Path, default=None, help=f"directory of the ROS maps (default {ROS})")
    args = ap.parse_args()
    if args.ros_dir is not None:
        ROS = args.ros_dir
    print(f"rangeloc map benchmark; {os.cpu_count()} cores; load average {os.getloadavg()[0]:.2f}\n")
    maps = sorted(p.stem for p in ROS.glob("*.yaml")) if args.maps is None else args.maps
    if maps:
        bench_conversion(maps, args.repeat)
    if not args.no_locate:
        bench_locate(args.locate_map, args.tolerances or [None], args.queries, args.seed, args.profile)


if __name__ == "__main__":
    main()
