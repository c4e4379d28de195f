"""Containment stress run of bounded-noise answers: random maps, rigs, poses and bounds.

Usage::

    python bench/noise_stress.py [SEED] [CASES]      # default seed 0, 200 cases

Each case builds a random map (tests/strategies.py: the map kinds of the
property tests, scales 0.3-25 m, 30 % of them 10 km from the origin), a
rotating or two-sensor rig, a bound (abs, rel and angle noise), a random
free pose and a true turn of beam 2 within the angle bound (at the bound in
30 % of the cases), then readings anywhere within the bounds of the true
distances (at a bound in two thirds of them).  The true pose must lie in a
cell of ``locate(..., noise=...)``; a failure prints the whole case.  The
last line: ``ok N fail F time S``.  Longer than the test suite's property
tests (which run the same check on fewer cases).
"""

from pathlib import Path
import sys, math, numpy as np, time, traceback
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import strategies as S
from rangeloc import Rig, locate, simulate, InputError
from rangeloc.noise import Noise
import noise_reference as NR
rng = np.random.default_rng(int(sys.argv[1]) if len(sys.argv) > 1 else 0)
n_fail = n_ok = 0
t0 = time.time()
for case in range(int(sys.argv[2]) if len(sys.argv) > 2 else 200):
    kind = S.MAP_KINDS[case % len(S.MAP_KINDS)]
    scale = float(rng.choice([0.3, 1.0, 4.0, 25.0]))
    far = rng.random() < 0.3
    off = rng.uniform(-1e4, 1e4, 2) if far else rng.uniform(-3, 3, 2)
    ws = S.build_map(kind, np.random.default_rng(case), rng.uniform(0, 2*math.pi), scale, off)
    alpha = rng.uniform(-math.pi, math.pi)
    two = rng.random() < 0.4
    t = tuple(rng.uniform(-0.3, 0.3, 2) * scale) if two else (0.0, 0.0)
    rig = Rig.two_sensor(alpha, t) if two else Rig.rotating(alpha)
    noise = Noise(abs=float(rng.uniform(1e-4, 0.05) * scale), rel=float(rng.choice([0.0, rng.uniform(0, 0.05)])), angle=float(rng.choice([0.0, math.radians(rng.uniform(0, 2))])))
    pose = S.random_free_pose(ws, rig, rng)
    if pose is None: continue
    delta = rng.uniform(-noise.angle, noise.angle) if noise.angle else 0.0
    if rng.random() < 0.3 and noise.angle: delta = noise.angle * rng.choice([-1, 1])
    true_rig = Rig.from_beams([(rig.beams[0].origin, 0.0), (rig.beams[1].origin, rig.beams[1].angle + delta)])
    try:
        true = simulate(ws, true_rig, pose)
    except InputError:
        continue
    # readings within the bounds of the true distances: r with |true - r| <= abs + rel r
    reads = []
    for tv in true:
        for _ in range(100):
            u = rng.choice([-1.0, 1.0, rng.uniform(-1, 1)])
            # r = tv + e, |e| <= abs + rel*r  ->  e = u*(abs + rel*tv)/(1 - u*rel)  (exact at the bounds)
            e = u * (noise.abs + noise.rel * tv) / (1 - u * noise.rel)
            r = tv + e
            if r > 0 and abs(tv - r) <= noise.abs + noise.rel * r: break
        reads.append(r)
    try:
        res = locate(ws, rig, reads, noise=noise)
    except InputError as exc:
        print("InputError", exc); continue
    cells = NR.cells_of(res.to_json())
    ok = NR.inside(cells, np.array([pose]), slack=0.0)[0]
    if ok: n_ok += 1
    else:
        n_fail += 1
        ok2 = NR.inside(cells, np.array([pose]), slack=1e-6 * max(scale, 1))[0]
        print(f"FAIL case {case} kind {kind} scale {scale} far {far} rig {'two' if two else 'rot'} alpha {alpha:.4f} t {t} noise {noise} pose {pose} true {true} reads {reads} delta {delta}; within 1e-6: {ok2}; regions {len(res.loci)}")
print("ok", n_ok, "fail", n_fail, "time %.1f" % (time.time() - t0))
