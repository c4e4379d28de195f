"""One scan, global pose: rangeloc (localize_scan) against a global Monte Carlo localization.

For each map, scans are simulated at random free poses (at least 0.2 m from every
wall, 360 beams over a full turn, range noise Gaussian sigma truncated at 3 sigma,
a fraction of outliers -- clutter in front of the wall -- and of missing returns).
Both methods get the same scans:

* **rangeloc**: ``localize_scan(ws, scan, noise=Noise(abs=3 sigma), outliers=...)``;
  the first hypothesis is its answer (region computation included in the time).
* **MCL** (the AMCL recipe, global, no motion): particles uniform over free space
  with uniform headings; likelihood-field beam model (z_hit Gaussian of the distance
  from each beam's end point to the nearest wall, from a Euclidean distance transform
  of the walls rasterized at 5 cm, plus z_rand / range_max), ``--mcl-beams`` beams
  per update (AMCL's max_beams: 60); low-variance resampling and a shrinking jitter
  (no motion: the same scan is applied ``--mcl-iterations`` times); the answer is
  the weighted mean of the particles near the best one.  The distance field is built
  once per map and not timed.

A scan is *localized* when the answer is within 5 cm and 2 degrees of the truth.
Prints a table: per map and method, the fraction localized, the median and the
90th percentile of the time per scan.  Timings on a shared machine are noisy: the
methods are run interleaved (scan by scan).

    python bench/bench_scan.py                       # the default maps, 20 scans each (long: MCL ~3 s a scan)
    python bench/bench_scan.py --scans 50 --maps office-10000 willow
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

try:
    import rangeloc
    from rangeloc import load_workspace
    from rangeloc.noise import Noise
    from rangeloc.scan import localize_scan, simulate_scan
except ImportError as exc:  # pragma: no cover
    sys.exit(f"bench: cannot import rangeloc ({exc}); install it first: pip install -e .")

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench import office_map  # noqa: E402

MAPS_DIR = Path(__file__).resolve().parents[2] / "shared" / "maps"
DEFAULT_MAPS = ["office-1000", "office-10000", "turtlebot3_world", "depot", "warehouse", "willow"]
TWO_PI = 2.0 * math.pi


def load(name: str):
    if name.startswith("office-"):
        return office_map(int(name.split("-")[1]), seed=0)
    return load_workspace(MAPS_DIR / "ros" / f"{name}.yaml")


def free_pose(ws, rng, clearance: float = 0.2):
    from rangeloc.solver import _cast_rays

    x0, y0, x1, y1 = ws.bounds
    u = np.linspace(0, TWO_PI, 36, endpoint=False)
    dirs = np.column_stack([np.cos(u), np.sin(u)])
    while True:
        p = rng.uniform([x0, y0], [x1, y1])
        if not ws.contains(p[None])[0]:
            continue
        d, _ = _cast_rays(ws, np.tile(p, (36, 1)), dirs, np.full(36, 1e9))
        if d.min() >= clearance:
            return float(p[0]), float(p[1]), float(rng.uniform(0, TWO_PI))


# ----------------------------------------------------------------------
# the baseline
class LikelihoodField:
    """Distance to the nearest wall on a grid (metres), from the walls rasterized at ``res``."""

    def __init__(self, ws, res: float = 0.05):
        from scipy.ndimage import distance_transform_edt

        x0, y0, x1, y1 = ws.bounds
        self.x0, self.y0, self.res = x0 - 1.0, y0 - 1.0, res
        self.nx = int(math.ceil((x1 - x0 + 2.0) / res)) + 1
        self.ny = int(math.ceil((y1 - y0 + 2.0) / res)) + 1
        wall = np.zeros((self.ny, self.nx), dtype=bool)
        for a, b in zip(ws.a, ws.b):
            n = int(math.ceil(np.hypot(*(b - a)) / (0.5 * res))) + 1
            t = np.linspace(0.0, 1.0, n)[:, None]
            p = a + t * (b - a)
            ix = ((p[:, 0] - self.x0) / res).astype(int)
            iy = ((p[:, 1] - self.y0) / res).astype(int)
            wall[iy, ix] = True
        self.dist = distance_transform_edt(~wall) * res
        # Free cells (for the uniform initial particles): inside the map.
        gx = self.x0 + (np.arange(self.nx) + 0.5) * res
        gy = self.y0 + (np.arange(self.ny) + 0.5) * res
        X, Y = np.meshgrid(gx, gy)
        inside = ws.contains(np.column_stack([X.ravel(), Y.ravel()])).reshape(X.shape)
        self.free = np.column_stack([X[inside], Y[inside]])

    def lookup(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        ix = np.clip(((x - self.x0) / self.res).astype(np.int64), 0, self.nx - 1)
        iy = np.clip(((y - self.y0) / self.res).astype(np.int64), 0, self.ny - 1)
        return self.dist[iy, ix]


def mcl(field: LikelihoodField, scan, rng, particles: int, iterations: int, beams: int, sigma_hit: float = 0.1,
        z_hit: float = 0.9, z_rand: float = 0.1):
    ok = np.flatnonzero(scan.valid)
    sel = ok[np.linspace(0, len(ok) - 1, min(beams, len(ok))).astype(int)]
    a, r = scan.angles[sel], scan.ranges[sel]
    pick = rng.integers(0, len(field.free), particles)
    P = np.column_stack([field.free[pick] + rng.uniform(-0.5, 0.5, (particles, 2)) * field.res, rng.uniform(0, TWO_PI, particles)])
    pos_sd, ang_sd = 0.2, 0.1
    for it in range(iterations):
        phi = P[:, 2:3] + a[None]
        ex = P[:, 0:1] + r[None] * np.cos(phi)
        ey = P[:, 1:2] + r[None] * np.sin(phi)
        d = field.lookup(ex, ey)
        # The likelihood field: p = z_hit N(d; sigma_hit) + z_rand / range_max per beam, beams
        # combined as a product (the textbook model; AMCL's 1 + sum p^3 is a heuristic), in logs.
        p = z_hit * np.exp(-0.5 * (d / sigma_hit) ** 2) + z_rand / scan.range_max
        logw = np.log(p).sum(axis=1)
        w = np.exp(logw - logw.max())
        w /= w.sum()
        if it == iterations - 1:
            break
        # Low-variance resampling, then a jitter that shrinks (no motion to spread the particles).
        u = (rng.random() + np.arange(particles)) / particles
        idx = np.minimum(np.searchsorted(np.cumsum(w), u), particles - 1)
        P = P[idx]
        shrink = 0.6 ** it
        P[:, :2] += rng.normal(0.0, pos_sd * shrink + 0.005, (particles, 2))
        P[:, 2] += rng.normal(0.0, ang_sd * shrink + 0.002, particles)
    best = P[np.argmax(w)]
    near = (np.hypot(P[:, 0] - best[0], P[:, 1] - best[1]) < 0.25) & (np.abs(np.remainder(P[:, 2] - best[2] + math.pi, TWO_PI) - math.pi) < 0.1)
    ww = w[near]
    x = np.average(P[near, 0], weights=ww)
    y = np.average(P[near, 1], weights=ww)
    th = math.atan2(np.average(np.sin(P[near, 2]), weights=ww), np.average(np.cos(P[near, 2]), weights=ww))
    return np.array([x, y, th])


def localized(est, pose) -> bool:
    if est is None:
        return False
    return math.hypot(est[0] - pose[0], est[1] - pose[1]) <= 0.05 and abs(math.remainder(est[2] - pose[2], TWO_PI)) <= math.radians(2)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maps", nargs="*", default=DEFAULT_MAPS)
    ap.add_argument("--scans", type=int, default=20)
    ap.add_argument("--beams", type=int, default=360)
    ap.add_argument("--sigma", type=float, default=0.01, help="range noise sigma, m (truncated at 3 sigma; rangeloc's bound)")
    ap.add_argument("--outliers", type=float, default=0.1)
    ap.add_argument("--missing", type=float, default=0.05)
    ap.add_argument("--particles", type=int, default=50_000)
    ap.add_argument("--mcl-iterations", type=int, default=10)
    ap.add_argument("--mcl-beams", type=int, default=60)
    ap.add_argument("--no-mcl", action="store_true")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    print(f"rangeloc {rangeloc.__version__} from {rangeloc.__file__}")
    print(f"{args.scans} scans per map, {args.beams} beams, sigma {args.sigma} m (bound {3 * args.sigma} m), "
          f"outliers {args.outliers}, missing {args.missing}; MCL {args.particles} particles, "
          f"{args.mcl_iterations} updates, {args.mcl_beams} beams")
    rows = []
    for name in args.maps:
        ws = load(name)
        rng = np.random.default_rng(args.seed)
        field = None if args.no_mcl else LikelihoodField(ws)
        # Untimed warm-up (thread pool, grids).
        localize_scan(ws, simulate_scan(ws, free_pose(ws, rng), 90, rng=rng), outliers=0.0)
        res = {"rangeloc": ([], []), "mcl": ([], [])}
        ties = 0
        for _ in range(args.scans):
            pose = free_pose(ws, rng)
            scan = simulate_scan(ws, pose, args.beams, sigma=args.sigma, outliers=args.outliers, missing=args.missing, rng=rng)
            t = time.perf_counter()
            out = localize_scan(ws, scan, noise=Noise(abs=3 * args.sigma), outliers=args.outliers, rng=rng)
            dt = time.perf_counter() - t
            est = out.hypotheses[0].pose if out.hypotheses else None
            res["rangeloc"][0].append(localized(est, pose))
            res["rangeloc"][1].append(dt)
            ties += any(localized(h.pose, pose) for h in out.hypotheses[: max(1, out.ambiguous)])
            if field is not None:
                t = time.perf_counter()
                est = mcl(field, scan, rng, args.particles, args.mcl_iterations, args.mcl_beams)
                dt = time.perf_counter() - t
                res["mcl"][0].append(localized(est, pose))
                res["mcl"][1].append(dt)
        for method, (ok, times) in res.items():
            if not ok:
                continue
            extra = f" (among ties: {100 * ties / len(ok):.0f} %)" if method == "rangeloc" else ""
            rows.append((name, ws.n_edges, method, f"{100 * np.mean(ok):.0f} %{extra}", np.median(times), np.percentile(times, 90)))
            print(f"  {name}: {method} {rows[-1][3]}, median {rows[-1][4]:.3f} s", flush=True)
    print()
    print("| map | edges | method | localized (5 cm, 2 deg) | median s/scan | p90 s/scan |")
    print("| --- | --- | --- | --- | --- | --- |")
    for name, edges, method, frac, med, p90 in rows:
        print(f"| {name} | {edges} | {method} | {frac} | {med:.3f} | {p90:.3f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
