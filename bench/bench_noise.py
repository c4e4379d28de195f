"""Bounded noise beside set inversion: rangeloc's regions against SIVIA over (x, y, theta) boxes.

Usage::

    python bench/bench_noise.py                      # square5 and office-100, abs = 0.01 m and 0.05 m
    python bench/bench_noise.py --no-codac --office-queries 1
    python bench/bench_noise.py --box 0.1 0.05 0.025 --codac-box 0.4

For each query and bound it runs

* rangeloc: ``locate(ws, rig, readings, noise=Noise(abs=b))`` (median wall time
  of ``--repeats`` runs, taken before and after the SIVIA runs of the query);
* SIVIA in outward-rounded numpy intervals (bench/sivia.py) at each minimum
  box size of ``--box`` (square5) / ``--office-box`` (office-100);
* SIVIA on Codac (``regular_pave`` with the same first-hit function,
  ``EvalMode.NATURAL``) at ``--codac-box`` / ``--codac-office-box`` (Codac
  costs milliseconds per box: only coarse boxes finish in minutes).

and reports wall and CPU time, boxes evaluated (rangeloc: cells), the returned
xy-area (rangeloc: the union of all cells; SIVIA: the union of the xy
rectangles of the inside and undecided boxes), whether the true pose is inside,
and each area over the true feasible xy-area.  The true area is estimated by
sampling rangeloc's union uniformly and deciding each sample exactly with the
reference of the tests (``tests/noise_reference.py: feasible_positions``,
rotating sensor); every feasible sample must also lie in the SIVIA footprint
(the ``lost`` column, a soundness check of the baseline).

Queries: square5 is the Figure-1 panel-5 query (alpha 45 deg, d1 = 1,
d2 = sqrt 2; the true pose is a pose on one of its exact loci).  office-100
(bench.py's ``office_map(100, seed=1)``) has ``--office-queries`` simulated
queries: a rotating sensor with a random alpha, a random free pose, its
readings perturbed uniformly within the bound.

Codac's enclosures are checked first against plain ray casting at random
points of random boxes, in each evaluation mode.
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
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(HERE))

import noise_reference as NR  # noqa: E402
import sivia  # noqa: E402
from bench import office_map, simulated_pose  # noqa: E402

from rangeloc import Rig, Workspace, locate, simulate  # noqa: E402
from rangeloc.noise import Noise  # noqa: E402

SQUARE5 = ROOT.parent / "shared" / "maps" / "paper" / "square5.geojson"


def have_codac() -> bool:
    return importlib.util.find_spec("codac") is not None


def timed(fn, *args, **kwargs):
    w, c = time.perf_counter(), time.process_time()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - w, time.process_time() - c


def rangeloc_union(result):
    blk = result.loci.blocks[0]
    return shapely.union_all(list(blk.unions())), len(blk.cell_theta)


def true_area(ws, readings, noise, alpha, union, n, rng):
    """(estimate, standard error, feasible sample points) of the true feasible xy-area, m^2."""
    pts = NR.sample_in(union, n, rng)
    feasible = np.concatenate([NR.feasible_positions(ws, readings, noise, alpha, pts[s : s + 2000]) for s in range(0, n, 2000)])
    p = feasible.mean()
    return union.area * p, union.area * math.sqrt(max(p * (1 - p), 1e-12) / n), pts[feasible]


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
    """(map name, workspace, query label, rig, alpha, true pose, readings per bound)."""
    ws = Workspace.load(SQUARE5)
    rig = Rig.rotating(math.radians(45))
    d = np.array([1.0, math.sqrt(2)])
    exact = locate(ws, rig, d)
    w = exact.loci[0].witness()
    truth = np.array([w.position[0], w.position[1], w.theta])
    assert np.allclose(simulate(ws, rig, tuple(truth)), d, atol=1e-9)
    yield "square5", ws, "panel 5", rig, math.radians(45), truth, {b: d for b in args.bounds}
    office = office_map(100, seed=1)
    for q in range(args.office_queries):
        alpha = float(rng.uniform(0.2, 2 * math.pi - 0.2))
        rig = Rig.rotating(alpha)
        pose, true_d = simulated_pose(office, rig, rng)
        readings = {b: true_d + rng.uniform(-1, 1, len(true_d)) * b for b in args.bounds}
        yield "office-100", office, f"query {q + 1}", rig, alpha, np.array(pose), readings


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bounds", type=float, nargs="*", default=[0.01, 0.05], help="abs noise bounds, metres")
    ap.add_argument("--box", type=float, nargs="*", default=[0.1, 0.05], help="numpy SIVIA minimum box sizes on square5, metres")
    ap.add_argument("--office-box", type=float, nargs="*", default=[0.2], help="numpy SIVIA minimum box sizes on office-100, metres")
    ap.add_argument("--codac-box", type=float, default=0.4, help="Codac SIVIA minimum box size on square5, metres (0: skip)")
    ap.add_argument("--codac-office-box", type=float, default=0.8, help="Codac SIVIA minimum box size on office-100 (0: skip)")
    ap.add_argument("--codac-office-queries", type=int, default=1, help="office-100 queries that Codac runs (the first ones)")
    ap.add_argument("--office-queries", type=int, default=3)
    ap.add_argument("--samples", type=int, default=20000, help="samples of rangeloc's union for the true area")
    ap.add_argument("--repeats", type=int, default=5, help="rangeloc runs per query (median)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--no-codac", action="store_true")
    args = ap.parse_args(argv)
    use_codac = have_codac() and not args.no_codac
    if not use_codac and not args.no_codac:
        print("codac is not installed (pip install -e '.[bench]'): its rows are skipped")
    rng = np.random.default_rng(args.seed)
    print(f"load average at start: {' '.join(f'{v:.1f}' for v in os.getloadavg())} (2 cores)", flush=True)
    t0 = time.perf_counter()
    warm = Workspace.load(SQUARE5)
    locate(warm, Rig.rotating(1.0), [1.0, 1.2], noise=Noise(abs=0.02))
    print(f"first rangeloc query of the process (kernel load or compile): {time.perf_counter() - t0:.2f} s")
    if use_codac:
        for line in codac_checks(warm, np.random.default_rng(args.seed)):
            print(line, flush=True)
    assert sivia.rounding_mode() == sivia.FE_TONEAREST
    head = (f"{'map':<11}{'query':<9}{'eps m':>6}  {'method':<16}{'min box':>13}{'wall s':>9}{'CPU s':>8}{'boxes':>10}"
            f"{'xy m2':>8}{'/ true':>8}{'truth':>7}{'lost':>6}")
    print(head)
    rows = []
    for name, ws, label, rig, alpha, truth, readings_of in cases(args, rng):
        for b in args.bounds:
            d = readings_of[b]
            noise = Noise(abs=b)
            res = locate(ws, rig, d, noise=noise)
            union, n_cells = rangeloc_union(res)
            est, err, feasible_pts = true_area(ws, d, noise, alpha, union, args.samples, rng)
            walls, cpus = [], []

            def rangeloc_runs():
                for _ in range(args.repeats):
                    _, w, c = timed(locate, ws, rig, d, noise=noise)
                    walls.append(w)
                    cpus.append(c)

            rangeloc_runs()
            runs = []
            for box in (args.box if name == "square5" else args.office_box):
                p, w, c = timed(sivia.sivia_numpy, ws, rig, d, noise, box=box)
                runs.append(("SIVIA numpy", p, w, c))
                rangeloc_runs()  # interleaved with the long runs: the same machine load
            codac_box = args.codac_box if name == "square5" else args.codac_office_box
            codac_here = name == "square5" or int(label.split()[-1]) <= args.codac_office_queries
            if use_codac and codac_box > 0 and codac_here:
                p, w, c = timed(sivia.sivia_codac, ws, rig, d, noise, box=codac_box)
                runs.append(("SIVIA Codac", p, w, c))
                rangeloc_runs()
            assert sivia.rounding_mode() == sivia.FE_TONEAREST, "Codac left the process rounding upward"
            inside = bool(NR.inside_blocks(res, truth)[0])
            common = dict(map=name, query=label, eps=b, true=est, true_err=err)
            rows.append(dict(common, method="rangeloc", box="-", wall=statistics.median(walls), cpu=statistics.median(cpus),
                             boxes=n_cells, area=union.area, truth=inside, lost="-"))
            for method, p, w, c in runs:
                lost = int((~p.xy_contains(feasible_pts)).sum())
                rows.append(dict(common, method=method, box=f"{p.box:g} m, {math.degrees(p.box_theta):.1f}°", wall=w, cpu=c,
                                 boxes=p.evaluations, area=p.xy_area(), truth=bool(p.contains(truth)[0]), lost=lost))
            for r in rows[-(1 + len(runs)):]:
                print(f"{r['map']:<11}{r['query']:<9}{r['eps']:>6}  {r['method']:<16}{r['box']:>13}{r['wall']:>9.2f}{r['cpu']:>8.2f}"
                      f"{r['boxes']:>10}{r['area']:>8.2f}{r['area'] / r['true']:>8.2f}{'yes' if r['truth'] else 'NO':>7}{r['lost']:>6}",
                      flush=True)
            print(f"{'':<26}true feasible xy-area {est:.3f} ± {err:.3f} m2 ({args.samples} samples of rangeloc's union, "
                  f"{len(feasible_pts)} feasible)", flush=True)
    print(f"load average at end: {' '.join(f'{v:.1f}' for v in os.getloadavg())}; total {time.perf_counter() - t0:.0f} s")
    print()
    print("| map | query | ε (m) | method | min box | wall s | CPU s | boxes / cells | xy-area m² | / true | true pose inside |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        print(f"| {r['map']} | {r['query']} | {r['eps']} | {r['method']} | {r['box']} | {r['wall']:.2f} | {r['cpu']:.2f} | "
              f"{r['boxes']:,} | {r['area']:.2f} | {r['area'] / r['true']:.2f} | {'yes' if r['truth'] else 'NO'} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
