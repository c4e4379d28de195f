"""Run the test suite's checks on the shared reference maps, with random poses and readings.

The property tests draw random maps; real maps have what random ones rarely do: rows of
obstacles drawn to a few 1e-8 m (FDML's checkpoint), every wall and corner on a 5 cm grid
line (ROS occupancy grids). This script takes the maps in ``../shared/maps`` and

* ``poses``: for random true poses of rotating, two-sensor and three-beam rigs, checks that the
  exact answer holds the true pose and that every returned locus reproduces the readings
  (``tests/test_properties.py``), and that the noisy answer holds the true pose for readings
  anywhere within the bounds (``tests/test_noise.py``);
* ``single``: for random readings, exact and noisy, classifies random positions by the answer
  and by the membership predicate (``hazmat.areas.member``) and, where they disagree by more
  than 2 mm from the boundary, asks the independent reference (``tests/area_reference.py``).

Usage (from the repository root, the test extras installed)::

    python tools/map_hunt.py poses 0                       # every map, seed 0
    python tools/map_hunt.py single 1 depot.yaml lab.poly  # some maps, seed 1
    python tools/map_hunt.py single 1 --turned             # every map turned 30 deg, and 45 deg far out

Each bug it found became a regression test citing "a run ... over the shared maps". Exit
status 0 when every check passed, 1 otherwise. The ROS maps take minutes each in ``poses``
(the reference checks of thousands of loci).
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import numpy as np  # noqa: E402
import shapely  # noqa: E402

from rangeloc import Noise, Rig, load_workspace, locate  # noqa: E402

MAPS = ROOT.parent / "shared" / "maps"


def map_files(names: list[str]) -> list[Path]:
    if names:
        return [next(MAPS.rglob(n)) for n in names]
    return (sorted(MAPS.glob("paper/*.geojson")) + sorted(MAPS.glob("fdml/*.json")) + sorted(MAPS.glob("fdml/*.poly"))
            + sorted(MAPS.glob("ros/*.yaml")))


def hunt_poses(ws, rng) -> tuple[int, int]:
    import test_noise as TN
    import test_properties as TP

    size = max(ws.bounds[2] - ws.bounds[0], ws.bounds[3] - ws.bounds[1])
    checks = fails = 0
    for _ in range(6):
        alpha = float(rng.uniform(-math.pi, math.pi))
        offset = (0.05 * size * rng.uniform(-1, 1), 0.05 * size * rng.uniform(-1, 1))
        rigs = [Rig.rotating(alpha), Rig.two_sensor(alpha, offset),
                Rig.from_beams([((0, 0), 0.0), ((0, 0), alpha), ((0, 0), alpha + float(rng.uniform(0.3, 2.5)))])]
        for rig in rigs:
            try:
                checks += TP._check_map(ws, rig, rng, n_poses=2)
            except AssertionError as exc:
                fails += 1
                print(f"  EXACT FAIL {rig}: {str(exc)[:600]}", flush=True)
            for noise in (Noise(abs=0.002 * size), Noise(abs=0.01, rel=0.01, angle=math.radians(0.5))):
                try:
                    checks += TN._check_truth_inside(ws, rig, noise, rng, n_poses=1)
                except AssertionError as exc:
                    fails += 1
                    print(f"  NOISE FAIL {rig} {noise}: {str(exc)[:600]}", flush=True)
    return checks, fails


def hunt_single(ws, rng) -> tuple[int, int]:
    import area_reference as AR
    from rangeloc.hazmat import areas as kernels

    size = max(ws.bounds[2] - ws.bounds[0], ws.bounds[3] - ws.bounds[1])
    fails = 0
    for trial in range(4):
        reading = float(rng.uniform(0.02, 0.4) * size)
        noise = None if trial % 2 == 0 else Noise(abs=float(rng.choice([0.01, 0.05])), rel=float(rng.choice([0.0, 0.01])))
        lo, hi = (reading, reading) if noise is None else noise.interval(reading)
        t0 = time.perf_counter()
        res = locate(ws, Rig.single(), [reading], noise=noise)
        seconds = time.perf_counter() - t0
        polys = [a.polygon() for a in res.loci]
        x0, y0, x1, y1 = ws.bounds
        pts = np.column_stack([rng.uniform(x0, x1, 20000), rng.uniform(y0, y1, 20000)])
        pts = pts[ws.contains(pts)]
        truth = kernels.member(ws, pts, lo, hi)[0]
        if polys:
            area = shapely.union_all(polys)
            boundary = shapely.union_all([p.boundary for p in polys])
            got = shapely.contains_xy(area, pts[:, 0], pts[:, 1])
            far = shapely.distance(boundary, shapely.points(pts)) > 0.002
        else:
            got, far = np.zeros(len(pts), dtype=bool), np.ones(len(pts), dtype=bool)
        wrong = np.flatnonzero((truth != got) & far)
        odd = {k: res.stats[k] for k in ("orphan_holes", "repaired_faces") if res.stats.get(k)}
        print(f"  D={reading!r} noise={noise} {1e3 * seconds:.0f} ms, {len(res.loci)} areas, "
              f"{int(truth.sum())}/{len(pts)} positions in, {len(wrong)} misclassified" + (f", {odd}" if odd else ""), flush=True)
        if len(wrong):
            fails += 1
            ref = AR.can_read(ws, pts[wrong[:3]], lo, hi)
            print(f"    e.g. {pts[wrong[:3]].tolist()}: member {truth[wrong[:3]].tolist()}, reference {ref.tolist()}, "
                  f"answer {got[wrong[:3]].tolist()}", flush=True)
    return 4, fails


def _variants(ws, name: str, turned: bool):
    """The map as given, or (``--turned``) turned by 30 degrees about the origin and by 45 degrees
    and moved to (3000, -2000): every collinear wall and corner then sits at rounded coordinates."""
    if not turned:
        yield ws, name, []
        return
    from rangeloc import Workspace

    for deg, off in ((30.0, (0.0, 0.0)), (45.0, (3000.0, -2000.0))):
        c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
        rings = [[np.column_stack([c * r[:, 0] - s * r[:, 1] + off[0], s * r[:, 0] + c * r[:, 1] + off[1]]) for r in poly]
                 for poly in ws.rings]
        label = f"{name} turned {deg:g} deg at {off}"
        yield Workspace(rings, source=label), label, [int(deg)]


def main(argv: list[str]) -> int:
    if len(argv) < 2 or argv[0] not in ("poses", "single") or not argv[1].isdigit():
        print(__doc__.split("Usage")[1].split("Each bug")[0].strip(), file=sys.stderr)
        return 2
    mode, seed, names = argv[0], int(argv[1]), argv[2:]
    turned = "--turned" in names
    names = [n for n in names if n != "--turned"]
    total_fails = 0
    for f in map_files(names):
        for ws, label, key in _variants(load_workspace(f), f.name, turned):
            rng = np.random.default_rng([seed, sum(map(ord, f.name))] + key)
            t0 = time.time()
            checks, fails = (hunt_poses if mode == "poses" else hunt_single)(ws, rng)
            total_fails += fails
            print(f"{label}: {ws.n_edges} edges, {checks} checks, {fails} failed, {time.time() - t0:.1f} s", flush=True)
    print(f"{mode}: {total_fails} failed")
    return 1 if total_fails else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
