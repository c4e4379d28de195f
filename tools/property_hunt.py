"""Run the test suite's property checks with fresh random examples, many more of them.

The property tests in ``tests/`` are derandomized (the same examples every run, so CI is
repeatable).  This script draws new examples each run, as many as asked, and stops at the
first failure with hypothesis' reproduction blob; every bug it finds becomes a regression test
with the failing map written out (see the tests citing "a randomized run of the property
tests").

Usage (from the repository root, the test extras installed)::

    python tools/property_hunt.py exact 10000     # two readings, every map kind, near and far
    python tools/property_hunt.py two 5000        # two-sensor rigs, maps with holes
    python tools/property_hunt.py noise 5000      # bounded noise: the true pose inside the answer
    python tools/property_hunt.py noise3 2000     # the same with three readings
    python tools/property_hunt.py single 3000     # one reading against the independent reference
    python tools/property_hunt.py scan 400        # one exact laser scan finds the true pose
    python tools/property_hunt.py k3 3000         # 3, 4 or 6 readings, seeded maps and rigs

``k3`` checks every returned pose by the reference ray caster without the conditioning slack
of the test suite: it also reports poses limited by their conditioning (far from the origin on
tiny maps) and beams aimed exactly at a vertex, where the reference and rangeloc's caster
(which stops a ray at a vertex it touches) may disagree; judge those before filing them.
Exit status 0 when every example passed, 1 at a failure.
"""

from __future__ import annotations

import sys
import time
import traceback
from pathlib import Path

TESTS = Path(__file__).resolve().parents[1] / "tests"
sys.path.insert(0, str(TESTS))

from hypothesis import HealthCheck, Phase, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


def main(argv: list[str]) -> int:
    if len(argv) != 2 or not argv[1].isdigit():
        print(__doc__.split("Usage")[1].split("``k3``")[0].strip(), file=sys.stderr)
        return 2
    which, n = argv[0], int(argv[1])
    cfg = dict(max_examples=n, deadline=None, database=None, derandomize=False, print_blob=True,
               suppress_health_check=list(HealthCheck), phases=(Phase.generate, Phase.shrink))
    count = [0]

    if which in ("exact", "two"):
        import test_properties as TP

        @settings(**cfg)
        @given(st.data())
        def hunt(data):
            count[0] += 1
            if which == "exact":
                kinds = data.draw(st.sampled_from([TP.GENERAL, TP.AXIS]))
                TP._run(data, kinds, far=data.draw(st.booleans()))
            else:
                TP._run(data, ("holes", "holes_convex"), far=False, two_sensor=True)
    elif which in ("noise", "noise3"):
        import test_noise as TN

        cases = TN.noisy_cases() if which == "noise" else TN.noisy_cases(kinds=("convex", "star", "holes"), K=3)

        @settings(**cfg)
        @given(cases)
        def hunt(case):
            count[0] += 1
            TN._check_truth_inside(*case, n_poses=2 if which == "noise" else 1)
    elif which == "single":
        import test_single as TS
        from rangeloc import Noise

        @settings(**cfg)
        @given(data=TS.maps(), fraction=st.floats(0.03, 0.9), noisy=st.booleans())
        def hunt(data, fraction, noisy):
            count[0] += 1
            ws, _, _ = data
            reading = fraction * ws.scale
            TS.assert_matches_reference(ws, reading, Noise(abs=0.05 * reading) if noisy else None, n=18,
                                        tolerance=2e-4 * ws.scale)
    elif which == "scan":
        import test_scan as TSC

        @settings(**cfg)
        @given(st.data())
        def hunt(data):
            ws, scale, rng, pose = TSC._random_case(data)
            if pose is None:
                return
            count[0] += 1
            scan = TSC.simulate_scan(ws, pose, 120, rng=rng, range_min=1e-4 * scale, range_max=100 * scale)
            result = TSC.localize_scan(ws, scan, outliers=0.0)
            assert TSC.supported_match(result, pose, 1e-6 * scale, 1e-6) is not None, (result.hypotheses[:2], pose)
    elif which == "k3":
        import numpy as np

        import test_three_readings as T3
        from rangeloc import locate, simulate
        from reference import Edges, distance_to_loci

        def hunt():
            bad = 0
            for seed in range(n):
                rng = np.random.default_rng(7_000_000 + seed)
                K = int(rng.choice([3, 4, 6]))
                kind = str(rng.choice(T3.MAP_KINDS))
                offsets = bool(rng.integers(2))
                scale = float(rng.choice([0.05, 0.3, 1.0, 25.0, 300.0]))
                offset = tuple(rng.uniform(-1e4, 1e4, 2)) if seed % 3 == 0 else (0.0, 0.0)
                ws = T3.build_map(kind, rng, float(rng.uniform(0, 2 * np.pi)), scale, offset)
                rig = T3.random_rig(rng, K, scale, offsets)
                pose = T3.random_free_pose(ws, rig, rng)
                if pose is None:
                    continue
                count[0] += 1
                readings = simulate(ws, rig, pose)
                result = locate(ws, rig, readings)
                d = distance_to_loci(result.loci, np.array([pose]), theta_slack=1e-7, theta_tol=1e-7)[0]
                E = Edges.of(ws)
                problems = [p for loc in result.loci for p in T3.check_locus_valid(E, rig, readings, loc, n=7)]
                if d > 1e-7 or problems:
                    bad += 1
                    print(f"seed {seed}: K={K} {kind} offsets={offsets} scale={scale} offset={offset}",
                          "true pose missing" if d > 1e-7 else "", problems[:2], flush=True)
            assert bad == 0, f"{bad} failing seeds"
    else:
        print(f"unknown check {which!r}", file=sys.stderr)
        return 2

    t0 = time.time()
    try:
        hunt()
    except Exception:
        traceback.print_exc()
        print(f"{which}: FAILED after {count[0]} examples, {time.time() - t0:.0f} s")
        return 1
    print(f"{which}: {count[0]} examples passed, {time.time() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
