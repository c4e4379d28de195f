"""Query-time benchmark of rangeloc on generated office-like maps.

Usage::

    python bench/bench.py                 # 100, 1,000 and 10,000 edges, 50 queries each
    python bench/bench.py --edges 1000 --queries 20 --seed 3

For each map it simulates random true poses (uniform in free space, random
heading), reads them with the rig, locates from the readings and prints the
median and 95th-percentile query time, the median number of loci and the
process's peak resident memory.  Rigs: the rotating sensor (random alpha),
the two-sensor rig, and (three readings) K = 3 and K = 6 rigs.  Each query is
also answered with bounded noise (``--noise``, default 0.02 m) on the same
readings: the "+-0.02" rows, with their ratio to the exact median.

Targets (2-core machine): median <= 20 ms at 1,000 edges, <= 200 ms at 10,000
edges, peak memory <= 1 GB; K = 3 and K = 6 median <= 1.5x the two-reading
median on the same map.
"""

from __future__ import annotations

import argparse
import math
import resource
import sys
import time

import numpy as np
import shapely
from shapely.geometry import Polygon, box

# The installed package (pip install -e .): its kernels are a compiled
# extension, which a bare src/ directory on sys.path does not have.
try:
    import rangeloc
    from rangeloc import Beam, Rig, Workspace, locate, simulate
    from rangeloc.noise import Noise
except ImportError as exc:  # pragma: no cover
    sys.exit(f"bench: cannot import rangeloc ({exc}); install it first: pip install -e .")


def office_map(target_edges: int, seed: int = 0) -> Workspace:
    """An office-like floor: outer walls with notches, pillars and furniture blocks.

    The floor area grows with the edge count (1.2 m^2 per edge, so that the
    density of walls stays that of a real office: an obstacle every ~3 m).
    Obstacles sit on a jittered grid, made finer until the layout holds at
    least ``target_edges`` edges; then randomly chosen obstacles are left out
    so that the map has ``target_edges`` edges (within one obstacle's).
    """
    # Obstacles average about 7 edges (pillars 6-16, desks 4, L blocks 6);
    # a fifth of the grid cells stay empty (obstacles too close or too large).
    n_obstacles = max(2, int(target_edges / 7.0 / 0.8))
    for _ in range(8):
        outer, holes = _office_layout(target_edges, n_obstacles, seed)
        total = len(outer.exterior.coords) - 1 + sum(len(h.exterior.coords) - 1 for h in holes)
        if total >= target_edges:
            break
        n_obstacles = int(math.ceil(n_obstacles * target_edges / total * 1.02)) + 1
    rng = np.random.default_rng(seed + 1)
    keep = np.ones(len(holes), dtype=bool)
    for k in rng.permutation(len(holes)):
        if total <= target_edges:
            break
        n = len(holes[k].exterior.coords) - 1
        if total - n >= target_edges - 16:
            keep[k] = False
            total -= n
    geom = Polygon(outer.exterior.coords, [h.exterior.coords for h, ok in zip(holes, keep) if ok])
    return Workspace.from_shapely(geom, source=f"office-{target_edges}")


def _office_layout(target_edges: int, n_obstacles: int, seed: int):
    """Outer wall and obstacles (one per cell of a jittered grid of ``n_obstacles`` cells)."""
    rng = np.random.default_rng(seed)
    area = 1.2 * max(target_edges, 20)
    W = math.sqrt(area * 1.6)
    H = area / W
    # Outer wall with rectangular notches (4 extra edges each).
    n_notch = max(2, target_edges // 50)
    per_side = max(1, n_notch // 4)
    pts = []
    for side in range(4):
        (x0, y0), (x1, y1) = [((0, 0), (W, 0)), ((W, 0), (W, H)), ((W, H), (0, H)), ((0, H), (0, 0))][side]
        length = math.hypot(x1 - x0, y1 - y0)
        dx, dy = (x1 - x0) / length, (y1 - y0) / length
        nx, ny = -dy, dx  # inward normal (ring is CCW)
        pts.append((x0, y0))
        slots = np.linspace(0, length, per_side + 2)[1:-1]
        # Notches narrower than their spacing, so that neighbours never overlap (big maps).
        widest = min(1.2, 0.8 * length / (per_side + 1))
        for s in slots:
            w = rng.uniform(min(0.4, widest), widest)
            depth = rng.uniform(0.2, 0.6) * (1 if rng.random() < 0.5 else -1)
            a = s - w / 2
            b = s + w / 2
            pts += [
                (x0 + dx * a, y0 + dy * a),
                (x0 + dx * a + nx * depth, y0 + dy * a + ny * depth),
                (x0 + dx * b + nx * depth, y0 + dy * b + ny * depth),
                (x0 + dx * b, y0 + dy * b),
            ]
    outer = Polygon(pts)
    inner = outer.buffer(-0.3)
    holes = []
    cell = math.sqrt(W * H / n_obstacles)
    nx_c, ny_c = max(1, int(round(W / cell))), max(1, int(round(H / cell)))
    cw, ch = W / nx_c, H / ny_c
    for gx in range(nx_c):
        for gy in range(ny_c):
            cx = (gx + 0.5) * cw + rng.uniform(-0.15, 0.15) * cw
            cy = (gy + 0.5) * ch + rng.uniform(-0.15, 0.15) * ch
            kind = rng.random()
            if kind < 0.35:  # round-ish pillar
                k = int(rng.integers(6, 17))
                r = rng.uniform(0.15, 0.35) * cell * 0.5
                ang = np.linspace(0, 2 * np.pi, k, endpoint=False) + rng.uniform(0, np.pi)
                poly = Polygon(np.column_stack([cx + r * np.cos(ang), cy + r * np.sin(ang)]))
            elif kind < 0.7:  # desk block, rotated
                w, h = rng.uniform(0.3, 0.6) * cell, rng.uniform(0.15, 0.35) * cell
                poly = shapely.affinity.rotate(box(cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2), rng.uniform(0, 180))
            else:  # L-shaped furniture
                w, h = rng.uniform(0.35, 0.6) * cell, rng.uniform(0.35, 0.6) * cell
                t = 0.35
                poly = Polygon(
                    [
                        (cx - w / 2, cy - h / 2),
                        (cx + w / 2, cy - h / 2),
                        (cx + w / 2, cy - h / 2 + t * h),
                        (cx - w / 2 + t * w, cy - h / 2 + t * h),
                        (cx - w / 2 + t * w, cy + h / 2),
                        (cx - w / 2, cy + h / 2),
                    ]
                )
                poly = shapely.affinity.rotate(poly, float(rng.integers(0, 4)) * 90.0)
            if not inner.contains(poly):
                continue
            if any(poly.distance(h_) < 0.2 for h_ in holes[-(ny_c + 2):]):
                continue
            holes.append(poly)
    return outer, holes


def random_free_pose(ws: Workspace, rng) -> tuple[float, float, float]:
    x0, y0, x1, y1 = ws.bounds
    while True:
        p = rng.uniform([x0, y0], [x1, y1])
        if ws.contains(p[None])[0]:
            return float(p[0]), float(p[1]), float(rng.uniform(0, 2 * np.pi))


def simulated_pose(ws: Workspace, rig: Rig, rng) -> tuple[tuple[float, float, float], np.ndarray]:
    """A random pose (uniform in free space, random heading) with every beam origin free, and its readings."""
    while True:
        pose = random_free_pose(ws, rng)
        try:
            return pose, simulate(ws, rig, pose)
        except ValueError:
            continue  # a second sensor origin outside free space


def make_rig(kind: str, rng) -> Rig:
    if kind == "rotating":
        return Rig.rotating(rng.uniform(0.2, 2 * np.pi - 0.2))
    if kind == "two-sensor":
        return Rig.two_sensor(rng.uniform(0.2, 2 * np.pi - 0.2), rng.uniform(-0.3, 0.3, 2))
    K = int(kind.split("=")[1])
    angles = np.sort(rng.uniform(0.2, 2 * np.pi - 0.2, K - 1))
    return Rig((Beam(),) + tuple(Beam((0.0, 0.0), float(a)) for a in angles))


def run_queries(ws: Workspace, kind: str, n: int, seed: int, noise: Noise | None = None):
    """Times (s) and answer sizes of n queries; with ``noise`` also the same queries with
    those bounds (the same poses and readings): (times, counts, noisy times, noisy counts)."""
    rng = np.random.default_rng(seed)
    times, counts, ntimes, ncounts = [], [], [], []
    for _ in range(n):
        rig = make_rig(kind, rng)
        _, readings = simulated_pose(ws, rig, rng)
        t0 = time.perf_counter()
        res = locate(ws, rig, readings)
        times.append(time.perf_counter() - t0)
        counts.append(len(res.loci))
        if noise is not None:
            t0 = time.perf_counter()
            res = locate(ws, rig, readings, noise=noise)
            ntimes.append(time.perf_counter() - t0)
            ncounts.append(len(res.loci))
    return np.array(times), np.array(counts), np.array(ntimes), np.array(ncounts)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--edges", type=int, nargs="*", default=[100, 1000, 10000])
    ap.add_argument("--queries", type=int, default=50)
    ap.add_argument("--rigs", nargs="*", default=["rotating", "two-sensor", "K=3", "K=6"])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--noise", type=float, default=0.02, help="also time the same queries with this bound (m); 0: exact only")
    args = ap.parse_args(argv)
    # The first query of a process starts the kernel threads: once, reported apart.
    print(f"rangeloc {rangeloc.__version__} from {rangeloc.__file__}")
    t0 = time.perf_counter()
    warm = office_map(20, seed=0)
    locate(warm, Rig.rotating(1.0), simulate(warm, Rig.rotating(1.0), random_free_pose(warm, np.random.default_rng(0))))
    print(f"first query of the process: {time.perf_counter() - t0:.2f} s")
    print(f"{'map':<14}{'edges':>7}  {'rig':<11}{'queries':>8}{'median ms':>11}{'p95 ms':>9}{'loci (med)':>11}{'peak MB':>9}")
    for target in args.edges:
        ws = office_map(target, seed=args.seed)
        ws.edge_tree  # built once per map, like any index a caller keeps
        for kind in args.rigs:
            noise = Noise(abs=args.noise) if args.noise > 0 else None
            times, counts, ntimes, ncounts = run_queries(ws, kind, args.queries, args.seed, noise)
            peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
            print(
                f"{ws.source:<14}{ws.n_edges:>7}  {kind:<11}{len(times):>8}{1000 * np.median(times):>11.1f}"
                f"{1000 * np.percentile(times, 95):>9.1f}{np.median(counts):>11.0f}{peak:>9.0f}",
                flush=True,
            )
            if noise is not None:
                label = f"{kind} +-{args.noise:g}"
                print(
                    f"{ws.source:<14}{ws.n_edges:>7}  {label:<11}{len(ntimes):>8}{1000 * np.median(ntimes):>11.1f}"
                    f"{1000 * np.percentile(ntimes, 95):>9.1f}{np.median(ncounts):>11.0f}{peak:>9.0f}"
                    f"   ({np.median(ntimes) / np.median(times):.1f}x the exact median)",
                    flush=True,
                )
    return 0


if __name__ == "__main__":
    sys.exit(main())
