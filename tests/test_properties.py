"""Property tests: a simulated true pose is always on a returned locus, and every returned
locus reproduces the readings.

Random maps (tests/strategies.py): convex and star-shaped polygons, axis-aligned
floor plans with and without collinear vertices, polygons with holes; rotated,
scaled (5 cm to 150 m) and moved up to 1.2e4 m from the origin; random rigs
(rotating or two-sensor, alpha anywhere in (-4 pi, 4 pi) plus special values).
Each example draws one map and several poses; derandomized, no database, so CI
is reproducible.

Tolerances are the solver's own (1e-7) plus a multiple of each query's
conditioning estimate (``stats["conditioning"]``, rangeloc.conditioning): near-
degenerate queries (a tiny turn between the beams, so that the hit points
nearly coincide in the body frame; maps far from the origin, up to
``tolerance.MAX_COORDINATE``) are checked, not skipped, against the accuracy
the answer says it has.  Only exactly coinciding hit points are refused by
design (the answer would be two-dimensional).

Floor plans with collinear vertices are only rotated by quarter turns: rotated
by an arbitrary angle, their collinear edges stop being collinear in floating
point, which is a different (and legitimate) map; that case has its own test
in test_degenerate.py.
"""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from rangeloc import InputError, Rig, locate, simulate

import strategies as S
from reference import Edges, check_loci_valid, distance_to_loci, readings_at, reading_tolerance

# No shrinking: examples are derandomized (the same every run), and a failure reports its
# readings and pose, which reproduce it directly.
SETTINGS = dict(
    deadline=None, derandomize=True, database=None, suppress_health_check=list(HealthCheck), print_blob=True,
    phases=(Phase.explicit, Phase.generate),
)
POSES_PER_MAP = 4


#: How far the actual errors may exceed the first-order conditioning estimate
#: (measured: up to about twice; see rangeloc.conditioning).
CONDITIONING_FACTOR = 16.0


def tolerances(res) -> tuple[float, float]:
    """(position metres, heading radians) a result is held to: 1e-7 plus its conditioning."""
    c = res.stats["conditioning"]
    return 1e-7 + CONDITIONING_FACTOR * c["position"], 1e-7 + CONDITIONING_FACTOR * c["heading"]


def _hits_coincide(rig, d, scale) -> bool:
    """Whether the hit points are within a hair of each other (the solver refuses at 1e-12 of the map)."""
    s = np.array([b.origin for b in rig.beams], dtype=float)
    phi = np.array([b.angle for b in rig.beams], dtype=float)
    g = s + np.asarray(d)[:, None] * np.column_stack([np.cos(phi), np.sin(phi)])
    return float(np.hypot(*(g[1] - g[0]))) <= 1e-9 * max(scale, 1.0)


def _check_map(ws, rig, rng, n_poses=POSES_PER_MAP):
    E = Edges.of(ws)
    checked = 0
    for _ in range(n_poses):
        pose = S.random_free_pose(ws, rig, rng)
        if pose is None:
            continue
        d = simulate(ws, rig, pose)
        # simulate() against our own ray casting
        mine, free, _ = readings_at(E, rig, np.array([pose]))
        assert free[0]
        assert np.all(np.abs(mine[0] - d) <= reading_tolerance(E, d) * 1e3), (mine, d)
        try:
            res = locate(ws, rig, d)
        except InputError as exc:
            # Refused by design only when the hit points (nearly) coincide: a 2-D answer.
            if _hits_coincide(rig, d, ws.scale) and "same point of the body frame" in str(exc):
                continue
            raise
        pos_tol, theta_tol = tolerances(res)
        dist = distance_to_loci(res.loci, np.array([pose]), theta_slack=theta_tol, theta_tol=theta_tol)[0]
        assert dist <= pos_tol, (
            f"true pose {pose} (readings {d.tolist()}) is {dist:.3g} m from every locus at its heading "
            f"(tolerance {pos_tol:.3g} m); {len(res.loci)} loci; conditioning {res.stats['conditioning']}"
        )
        problems = check_loci_valid(E, rig, d, res.loci, n=8, position_slack=pos_tol - 1e-7)
        assert not problems, f"readings {d.tolist()} true pose {pose}:\n" + "\n".join(problems[:6])
        checked += 1
    return checked


def _run(data, kinds, far, two_sensor=None):
    ws, size, rng = data.draw(S.maps(kinds=kinds, far=far))
    rig = data.draw(S.rigs(size, two_sensor=two_sensor))
    _check_map(ws, rig, rng)


GENERAL = ("convex", "star", "holes", "holes_convex")
AXIS = ("rectilinear", "collinear")


@settings(max_examples=150, **SETTINGS)
@given(st.data())
def test_true_pose_general_maps_near_origin(data):
    _run(data, GENERAL, far=False)


@settings(max_examples=150, **SETTINGS)
@given(st.data())
def test_true_pose_general_maps_far_from_origin(data):
    _run(data, GENERAL, far=True)


@st.composite
def axis_maps(draw):
    """Axis-aligned floor plans (collinear vertices too), turned by quarter turns only."""
    kind = draw(st.sampled_from(AXIS))
    seed = draw(st.integers(0, 2**32 - 1))
    quarter = draw(st.integers(0, 3))
    scale = draw(st.sampled_from([0.05, 1.0, 8.0, 150.0]))
    far = draw(st.booleans())
    off = (draw(st.floats(-1.2e4, 1.2e4)), draw(st.floats(-1.2e4, 1.2e4))) if far else (draw(st.floats(-3, 3)), draw(st.floats(-3, 3)))
    rng = np.random.default_rng(seed)
    ring = S.rectilinear_ring(rng, int(rng.integers(1, 5)), collinear=(kind == "collinear"))
    for _ in range(quarter):  # exact quarter turns: (x, y) -> (-y, x)
        ring = np.column_stack([-ring[:, 1], ring[:, 0]])
    ring = ring * scale + np.asarray(off)
    if rng.random() < 0.5:
        ring = ring[::-1]
    from rangeloc import Workspace

    return Workspace([[ring]], source=f"random-{kind}"), scale, rng


@settings(max_examples=150, **SETTINGS)
@given(st.data())
def test_true_pose_axis_aligned_floor_plans(data):
    ws, size, rng = data.draw(axis_maps())
    rig = data.draw(S.rigs(size))
    _check_map(ws, rig, rng)


@settings(max_examples=60, **SETTINGS)
@given(st.data())
def test_true_pose_two_sensor_rigs_with_holes(data):
    _run(data, ("holes", "holes_convex"), far=None, two_sensor=True)


@settings(max_examples=40, **SETTINGS)
@given(st.data(), st.sampled_from(S.ALPHAS_SPECIAL))
def test_special_alphas(data, alpha):
    """alpha = +-180 deg, +-90 deg, tiny, beyond a full turn: rotating and two-sensor rigs."""
    ws, size, rng = data.draw(S.maps(kinds=("convex", "star", "holes"), far=False))
    t = (0.0, 0.0) if data.draw(st.booleans()) else (0.1 * size, -0.07 * size)
    rig = Rig.rotating(alpha) if t == (0.0, 0.0) else Rig.two_sensor(alpha, t)
    _check_map(ws, rig, rng, n_poses=3)


@st.composite
def ill_conditioned(draw):
    """A rotating rig turned by a tiny angle (hit points nearly coincide), maps up to 0.9 x their coordinate bound away."""
    from rangeloc import tolerance as tol

    kind = draw(st.sampled_from(GENERAL + ("rectilinear",)))
    seed = draw(st.integers(0, 2**32 - 1))
    scale = draw(st.sampled_from([0.05, 1.0, 25.0, 150.0]))
    reach = draw(st.sampled_from([0.0, 1e3, 1e4, 1e5, 0.5 * tol.MAX_COORDINATE, 0.9 * tol.MAX_COORDINATE]))
    reach = min(reach, 0.9 * tol.max_coordinate(scale) - 2 * scale)  # the map's own bound
    direction = draw(st.floats(0, 2 * np.pi))
    rng = np.random.default_rng(seed)
    ws = S.build_map(kind, rng, draw(st.floats(0, 2 * np.pi)), scale, (reach * np.cos(direction), reach * np.sin(direction)))
    alpha = draw(st.sampled_from([1e-9, 1e-7, 1e-5, 1e-3])) * draw(st.sampled_from([1, -1]))
    return ws, Rig.rotating(alpha), rng


@settings(max_examples=60, **SETTINGS)
@given(ill_conditioned())
def test_ill_conditioned_queries_within_their_conditioning(case):
    ws, rig, rng = case
    _check_map(ws, rig, rng, n_poses=3)
