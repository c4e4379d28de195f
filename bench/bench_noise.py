"""Bounded noise beside set inversion: rangeloc's regions against SIVIA over (x, y, theta) boxes.

Usage::

    python bench/bench_noise.py                      # Figure-1 panels and office-100, abs = 0.01 m and 0.05 m
    python bench/bench_noise.py --no-codac --office-queries 0
    python bench/bench_noise.py --box 0.05 0.025 --codac-box 0.25

For each query and bound, in the same process and interleaved:

* rangeloc: ``locate(ws, rig, readings, noise=Noise(abs=b))`` (median wall and
  CPU time of ``--repeats`` runs before and of as many after each SIVIA run
  of the query: the same machine load);
* SIVIA on Codac (PyPI ``codac``, ``regular_pave`` with the first-hit
  function of bench/sivia.py evaluated with ``EvalMode.NATURAL``) at
  ``--codac-box`` (squares) / ``--codac-office-box`` (office): Codac costs
  milliseconds per box, so only coarse boxes finish in minutes;
* SIVIA with the same inclusion in outward-rounded numpy intervals
  (bench/sivia.py, vectorised) at each size of ``--box`` / ``--office-box``.

Columns: wall and CPU seconds, boxes evaluated (rangeloc: cells), the side the
paving stopped at, the returned xy-area (rangeloc: union of every cell; SIVIA:
union of the xy rectangles of the inside and undecided boxes) and its ratio to
the feasible xy-area (tightness), and two containment checks:

* ``poses in``: sampled feasible poses (x, y, theta) inside the answer --
  poses on exact loci of readings drawn inside the bounds, corners of the box
  included (``tests/noise_reference.py: loci_poses``), kept where ray casting
  confirms them (origins in the open free space: a locus's closed end can
  touch a wall; readings within the bounds to 1e-9 m); up to ``--poses`` of
  them, and the true pose;
* ``positions in``: positions drawn uniformly over the map and decided
  feasible exactly (``noise_reference.feasible_positions``: some heading puts
  both readings within the bounds) inside the answer's xy footprint.

Both must be 100 % for rangeloc (its guarantee) and for a sound SIVIA.  The
feasible xy-area is estimated without bias from ``--samples`` uniform samples
of rangeloc's union decided by ``feasible_positions`` (every feasible position
is in rangeloc's union: the guarantee, checked by ``positions in``).

Queries: the paper's five Figure-1 panels (bench/tightness.py: square1 and
square5, rotating sensor, nominal readings), the true pose a witness of the
exact answer; office-100 (bench.py's ``office_map(100, seed=1)``) with
``--office-queries`` simulated queries: a random alpha, a random free pose,
its readings perturbed uniformly within the bound.

With Codac, its enclosures are first checked against plain ray casting at
random points of random boxes in each evaluation mode (why NATURAL).
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import shapely

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(HERE))

import noise_reference as NR  # noqa: E402
import sivia  # noqa: E402
from bench import office_map, simulated_pose  # noqa: E402
from tightness import MAPS, PANELS  # noqa: E402

from rangeloc import Rig, load_workspace, locate, simulate  # noqa: E402
from rangeloc.noise import Noise  # noqa: E402


def have_codac() -> bool:
    return importlib.util.find_spec("codac") is not None


def timed(fn, *args, **kwargs):
    w, c = time.perf_counter(), time.process_time()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - w, time.process_time() - c


def rangeloc_cells(result):
    """(xy union of every cell, [(a, b, polygon), ...] of every cell) of a noisy answer."""
    blocks = [b for b in result.loci.blocks if getattr(b, "kind", None) == "region"]
    cells = [c for b in blocks for region in b._cells_of() for c in region]
    union = shapely.union_all(np.concatenate([b.polygons() for b in blocks])) if blocks else shapely.Polygon()
    return union, cells


def feasible(ws, readings, noise, alpha, pts):
    return np.concatenate([NR.feasible_positions(ws, readings, noise, alpha, pts[s : s + 2000]) for s in range(0, len(pts), 2000)])


def true_area(ws, readings, noise, alpha, union, n, rng):
    """(estimate, standard error) of the feasible xy-area, m^2, from n uniform samples of rangeloc's union."""
    ok = feasible(ws, readings, noise, alpha, NR.sample_in(union, n, rng))
    p = ok.mean()
    return union.area * p, union.area * math.sqrt(max(p * (1 - p), 1e-12) / n)


def feasible_samples(ws, rig, readings, noise, alpha, truth, n_poses, n_positions, rng):
    """(feasible poses (m, 3), feasible positions (k, 2)) drawn independently of either answer."""
    poses = NR.loci_poses(ws, rig, readings, noise, spacing=2e-3)
    if len(poses) > 4 * n_poses:
        poses = poses[rng.choice(len(poses), 4 * n_poses, replace=False)]
    # Loci are closed: their ends can put the sensor on a wall, which is not a feasible pose
    # (origins in the open free space).  Keep the poses whose ray-cast readings are within the bounds.
    r, free = NR.readings_at(ws, rig, poses)
    lo = np.array([noise.interval(v)[0] for v in readings]) - 1e-9
    hi = np.array([noise.interval(v)[1] for v in readings]) + 1e-9
    poses = poses[free & np.all((r >= lo) & (r <= hi), axis=1)]
    if len(poses) > n_poses:
        poses = poses[rng.choice(len(poses), n_poses, replace=False)]
    poses = np.concatenate([poses, np.asarray(truth, dtype=float).reshape(1, 3)])
    pts = NR.sample_in(ws.geometry, n_positions, rng)
    return poses, pts[feasible(ws, readings, noise, alpha, pts)]


def codac_checks(ws, rng, boxes_per_size: int = 60, per_box: int = 30) -> list[str]:
    """Codac's enclosures against ray casting, per evaluation mode; and the two-line chi example."""
    codac = sivia.import_codac()
    lines = ["Codac enclosure check (square5, random boxes, first-hit distance of two beams vs ray casting at random points):"]
    angles = [0.0, math.radians(45)]
    for size in (0.2, 0.05, 0.01):
        c = rng.uniform([-2, -2, 0], [2, 2, 2 * math.pi], (boxes_per_size, 3))
        w = np.array([size, size, size])
        boxes = np.stack([c - w / 2, c + w / 2], axis=-1)
        row = []
        for mode in ("NATURAL", "DEFAULT", "CENTERED"):
            (m, n), wall, _ = timed(sivia.codac_enclosure_misses, ws, angles, boxes, per_box, rng, mode)
            row.append(f"{mode} {m}/{n} missed ({1000 * wall / (len(boxes) * len(angles)):.1f} ms/eval)")
        lines.append(f"  {size:>5} m boxes: " + ", ".join(row))
    x = codac.VectorVar(3)
    f = codac.AnalyticFunction([x], codac.chi(x[0], x[1], 1e9))
    b = codac.IntervalVector([[-0.001, 1], [2, 3], [0, 0]])
    natural, default, centred = (str(f.eval(m, b)) for m in (codac.EvalMode.NATURAL, codac.EvalMode.DEFAULT, codac.EvalMode.CENTERED))
    third = codac.Interval(1) / codac.Interval(3)
    with sivia.round_to_nearest():
        third_nearest = codac.Interval(1) / codac.Interval(3)
    mode = sivia.rounding_mode()
    sivia._libm.fesetround(sivia.FE_TONEAREST)
    lines.append(f"  chi(x0, x1, 1e9) over x0 in [-0.001, 1], x1 in [2, 3] (true range [2, 3] and 1e9): "
                 f"NATURAL {natural}, DEFAULT {default}, CENTERED {centred}")
    lines.append(f"  rounding mode after a Codac evaluation: {mode} (FE_TONEAREST = 0); Interval(1) / Interval(3) = "
                 f"[{third.lb()!r}, {third.ub()!r}] in it, [{third_nearest.lb()!r}, {third_nearest.ub()!r}] under round-to-nearest")
    return lines


def cases(args, rng):
    """(map, query label, workspace, rig, alpha, true pose, readings per bound)."""
    maps = {}
    for n, (name, alpha_deg, d) in enumerate(PANELS):
        if args.panels and n + 1 not in args.panels:
            continue
        ws = maps.setdefault(name, load_workspace(MAPS / f"{name}.geojson"))
        rig = Rig.rotating(math.radians(alpha_deg))
        d = np.asarray(d, dtype=float)
        w = locate(ws, rig, d).loci[0].witness()
        truth = np.array([w.position[0], w.position[1], w.theta])
        assert np.allclose(simulate(ws, rig, tuple(truth)), d, atol=1e-9)
        yield name, f"panel {n + 1}", ws, rig, math.radians(alpha_deg), truth, {b: d for b in args.bounds}
    office = office_map(100, seed=1)
    for q in range(args.office_queries):
        alpha = float(rng.uniform(0.2, 2 * math.pi - 0.2))
        rig = Rig.rotating(alpha)
        pose, true_d = simulated_pose(office, rig, rng)
        readings = {b: true_d + rng.uniform(-1, 1, len(true_d)) * b for b in args.bounds}
        yield "office-100", f"query {q + 1}", office, rig, alpha, np.array(pose), readings


def _pct(ok: np.ndarray) -> str:
    return f"{100.0 * ok.mean():.1f} %" if len(ok) else "-"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bounds", type=float, nargs="*", default=[0.01, 0.05], help="abs noise bounds, metres")
    ap.add_argument("--panels", type=int, nargs="*", default=[], help="Figure-1 panels to run (default: all five)")
    ap.add_argument("--box", type=float, nargs="*", default=[0.05], help="numpy SIVIA minimum box sizes on the squares, metres")
    ap.add_argument("--office-box", type=float, nargs="*", default=[0.1], help="numpy SIVIA minimum box sizes on office-100, metres")
    ap.add_argument("--codac-box", type=float, default=0.25, help="Codac SIVIA minimum box size on the squares, metres (0: skip)")
    ap.add_argument("--codac-office-box", type=float, default=1.2, help="Codac SIVIA minimum box size on office-100 (0: skip)")
    ap.add_argument("--office-queries", type=int, default=1)
    ap.add_argument("--samples", type=int, default=20000, help="samples of rangeloc's union for the feasible area")
    ap.add_argument("--poses", type=int, default=5000, help="feasible poses (exact loci) checked for containment")
    ap.add_argument("--positions", type=int, default=20000, help="uniform map samples, the feasible ones checked for containment")
    ap.add_argument("--repeats", type=int, default=5, help="rangeloc runs per query between SIVIA runs (median)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--no-codac", action="store_true")
    args = ap.parse_args(argv)
    use_codac = have_codac() and not args.no_codac
    if use_codac:
        codac = sivia.import_codac()
        print(f"Codac {getattr(codac, '__version__', '?')} (PyPI codac), SIVIA by regular_pave, EvalMode.NATURAL")
    elif not args.no_codac:
        print("codac is not installed (pip install -e '.[bench]'): only the numpy interval SIVIA runs")
    rng = np.random.default_rng(args.seed)
    print(f"load average at start: {' '.join(f'{v:.1f}' for v in os.getloadavg())} ({os.cpu_count()} cores)", flush=True)
    t0 = time.perf_counter()
    warm = load_workspace(MAPS / "square5.geojson")
    locate(warm, Rig.rotating(1.0), [1.0, 1.2], noise=Noise(abs=0.02))
    print(f"first rangeloc query of the process: {time.perf_counter() - t0:.2f} s")
    if use_codac:
        for line in codac_checks(warm, np.random.default_rng(args.seed)):
            print(line, flush=True)
    assert sivia.rounding_mode() == sivia.FE_TONEAREST
    head = (f"{'map':<11}{'query':<9}{'eps m':>6}  {'method':<12}{'box m':>7}{'wall s':>9}{'CPU s':>8}{'boxes':>9}"
            f"{'xy m2':>8}{'/ true':>8}{'poses in':>10}{'positions in':>13}")
    print(head)
    rows = []
    for name, label, ws, rig, alpha, truth, readings_of in cases(args, rng):
        for b in args.bounds:
            d = readings_of[b]
            noise = Noise(abs=b)
            res = locate(ws, rig, d, noise=noise)
            union, cells = rangeloc_cells(res)
            est, err = true_area(ws, d, noise, alpha, union, args.samples, rng)
            poses, positions = feasible_samples(ws, rig, d, noise, alpha, truth, args.poses, args.positions, rng)
            walls, cpus = [], []

            def rangeloc_runs():
                for _ in range(args.repeats):
                    _, w, c = timed(locate, ws, rig, d, noise=noise)
                    walls.append(w)
                    cpus.append(c)

            rangeloc_runs()
            runs = []
            codac_box = args.codac_box if name != "office-100" else args.codac_office_box
            if use_codac and codac_box > 0:
                p, w, c = timed(sivia.sivia_codac, ws, rig, d, noise, box=codac_box)
                assert sivia.rounding_mode() == sivia.FE_TONEAREST, "Codac left the process rounding upward"
                runs.append(("SIVIA Codac", p, w, c))
                rangeloc_runs()
            for box in (args.box if name != "office-100" else args.office_box):
                p, w, c = timed(sivia.sivia_numpy, ws, rig, d, noise, box=box)
                runs.append(("SIVIA numpy", p, w, c))
                rangeloc_runs()
            common = dict(map=name, query=label, eps=b, true=est, true_err=err)
            in_poses = NR.inside(cells, poses)
            in_xy = np.zeros(len(positions), dtype=bool)
            if len(positions):
                in_xy = shapely.intersects_xy(union, positions[:, 0], positions[:, 1])
            rows.append(dict(common, method="rangeloc", box="-", wall=statistics.median(walls), cpu=statistics.median(cpus),
                             boxes=len(cells), area=union.area, poses=_pct(in_poses), positions=_pct(in_xy),
                             sound=bool(in_poses.all() and in_xy.all())))
            for method, p, w, c in runs:
                pin, xin = p.contains(poses), p.xy_contains(positions)
                rows.append(dict(common, method=method, box=f"{p.min_side():.3g}", wall=w, cpu=c, boxes=p.evaluations,
                                 area=p.xy_area(), poses=_pct(pin), positions=_pct(xin), sound=bool(pin.all() and xin.all())))
            for r in rows[-(1 + len(runs)):]:
                print(f"{r['map']:<11}{r['query']:<9}{r['eps']:>6}  {r['method']:<12}{r['box']:>7}{r['wall']:>9.3f}{r['cpu']:>8.3f}"
                      f"{r['boxes']:>9}{r['area']:>8.3f}{r['area'] / r['true']:>8.2f}{r['poses']:>10}{r['positions']:>13}",
                      flush=True)
            print(f"{'':<26}feasible xy-area {est:.4f} ± {err:.4f} m2; {len(poses)} feasible poses, "
                  f"{len(positions)} feasible positions checked", flush=True)
    print(f"load average at end: {' '.join(f'{v:.1f}' for v in os.getloadavg())}; total {time.perf_counter() - t0:.0f} s")
    print()
    print("| map | query | ε (m) | method | box (m) | wall s | CPU s | boxes / cells | xy-area m² | / feasible | poses in | positions in |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        print(f"| {r['map']} | {r['query']} | {r['eps']} | {r['method']} | {r['box']} | {r['wall']:.3f} | {r['cpu']:.3f} | "
              f"{r['boxes']:,} | {r['area']:.3f} | {r['area'] / r['true']:.2f} | {r['poses']} | {r['positions']} |")
    bad = [r for r in rows if r["method"] == "rangeloc" and not r["sound"]]
    if bad:
        print(f"rangeloc missed feasible samples in {len(bad)} rows")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
