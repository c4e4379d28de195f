"""The conditioning estimate of a query (rangeloc.conditioning, stats["conditioning"]).

Independent references: the incidence of each locus's witness rays computed
from the locus objects and the walls' end points; the chord from the
readings.  Whether the estimate is honest (actual errors within a small
multiple of it) is what the property tests check: their tolerances are
scaled by it (tests/test_properties.py).
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rangeloc import Rig, Workspace, load_workspace, locate, simulate
from rangeloc import tolerance as tol
from rangeloc.cli import main
from rangeloc.conditioning import UNIT_ROUNDOFF, warning

from conftest import MAPS


@pytest.fixture(scope="module")
def square5():
    return load_workspace(MAPS / "paper" / "square5.geojson")


def _far_room(offset: float) -> Workspace:
    ring = np.array([[0, 0], [4, 0], [4, 3], [0, 3]], dtype=float) + offset
    return Workspace([[ring]], source="far room")


def test_reported_for_every_query(square5):
    res = locate(square5, Rig.rotating(math.radians(45)), [1.0, 1.2])
    c = res.stats["conditioning"]
    assert set(c) == {"chord", "heading_condition", "grazing_sin", "rounding", "sliding", "pose_gain", "heading", "position", "reading",
                      "relative"}
    g = res.query.hits_body
    assert c["chord"] == pytest.approx(float(np.hypot(*(g[1] - g[0]))))
    assert c["rounding"] == pytest.approx(UNIT_ROUNDOFF * max(np.abs(square5.a).max(), np.hypot(*g.T).max()))
    assert c["relative"] < tol.CONDITIONING and warning(c) is None
    assert res.to_json()["stats"]["conditioning"] == c


def test_grazing_is_the_smallest_incidence_at_the_witnesses(square5):
    rig = Rig.two_sensor(math.radians(70), (0.1, -0.05))
    res = locate(square5, rig, [0.9, 1.3])
    assert len(res.loci) > 10
    a, b = square5.a, square5.b
    best = 1.0
    for locus in res.loci:
        w = locus.witness()
        for k, e in enumerate(locus.edges):
            ray = np.subtract(w.hits[k], w.origins[k] if w.origins else w.position)
            wall = b[e] - a[e]
            best = min(best, abs(float(ray[0] * wall[1] - ray[1] * wall[0])) / (np.hypot(*ray) * np.hypot(*wall)))
    assert res.stats["conditioning"]["grazing_sin"] == pytest.approx(best, rel=1e-9, abs=1e-12)


def test_heading_sensitivity_grows_as_the_hit_points_close_in():
    ws = _far_room(1e4)
    pose = (1e4 + 1.3, 1e4 + 1.1, 0.4)
    est = []
    for alpha in (1e-3, 1e-5, 1e-7):
        rig = Rig.rotating(alpha)
        res = locate(ws, rig, simulate(ws, rig, pose))
        est.append(res.stats["conditioning"])
    for a, b in zip(est, est[1:]):
        assert b["chord"] < a["chord"] and b["heading"] > 10 * a["heading"]
    assert est[0]["relative"] < tol.CONDITIONING < est[-1]["relative"]
    assert "hit points are only" in warning(est[-1])


def _cli(argv):
    import contextlib
    import io

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(argv)
    return rc, err.getvalue().splitlines()


def test_cli_warns_once_on_an_ill_conditioned_query(tmp_path):
    path = tmp_path / "far.txt"
    path.write_text("4\n10000 10000\n10004 10000\n10004 10003\n10000 10003\n")
    ws = load_workspace(path)
    rig = Rig.rotating(math.radians(1e-5))
    d = simulate(ws, rig, (10001.0, 10001.0, 0.5))
    rc, lines = _cli(["locate", str(path), "--alpha", "1e-5", "--d1", repr(float(d[0])), "--d2", repr(float(d[1]))])
    assert rc == 0 and len(lines) == 1 and lines[0].startswith("rangeloc: warning: ill-conditioned query: "), lines
    # A well-conditioned query on the same map: no warning.
    d = simulate(ws, Rig.rotating(math.radians(60)), (10001.0, 10001.0, 0.5))
    rc, lines = _cli(["locate", str(path), "--alpha", "60", "--d1", repr(float(d[0])), "--d2", repr(float(d[1]))])
    assert rc == 0 and lines == []


def test_cli_warning_in_a_real_process_is_one_line(tmp_path):
    path = tmp_path / "far.txt"
    path.write_text("4\n10000 10000\n10004 10000\n10004 10003\n10000 10003\n")
    proc = subprocess.run(
        [sys.executable, "-W", "error", "-m", "rangeloc", "locate", str(path), "--alpha", "1e-6", "--d1", "1.5", "--d2", "1.5"],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("rangeloc: warning: "), proc.stderr


def test_nearly_parallel_walls_slide_poses_along_them():
    """FDML's checkpoint.poly: walls 162 and 164 are parallel to 3e-8 rad, so the pair's arc has a
    centre and axes of 1e8 m for poses 2 m from the origin, and its position at a given heading
    moves 1.7e8 m per radian of it.  Found by random true poses on the shared maps: the true pose
    lay 1.3e-7 m from the arc at its own heading, while the estimate said 6.5e-15 m.  Both poses
    reproduce the readings; the estimate now includes the arcs' own terms."""
    from reference import Edges, distance_to_loci, readings_at

    ws = load_workspace(MAPS / "fdml" / "checkpoint.poly")
    rig = Rig.two_sensor(4.246667406912074, (0.4941817045959937, -0.3502633807457757))
    truth = np.array([[-1.9745516052888128, 1.327094510566873, 4.61333891764004]])
    d = simulate(ws, rig, truth[0])
    res = locate(ws, rig, d)
    c = res.stats["conditioning"]
    assert c["sliding"] > 1e8
    err = distance_to_loci(res.loci, truth)[0]
    assert 1e-8 < err <= 1e-7 + 16 * c["position"]
    flat = next(L for L in res.loci if tuple(L.edges) == (162, 164))
    t = truth[0, 2]
    p = np.asarray(flat.center) + math.cos(t) * np.asarray(flat.basis[0]) + math.sin(t) * np.asarray(flat.basis[1])
    cast, free, _ = readings_at(Edges.of(ws), rig, np.array([[p[0], p[1], t]]))
    assert free[0] and np.abs(cast[0] - d).max() <= 16 * c["reading"]
    assert c["relative"] < tol.CONDITIONING and warning(c) is None


def test_chord_nearly_across_parallel_walls_loosens_the_heading():
    """Found by a randomized run of the property tests (hypothesis): a 5 cm room 8.2 km from the
    origin, opposite beams (alpha = pi) hitting walls 4 and 1, parallel to 3e-11 rad, with the hit
    chord 2.2e-4 rad off their normal.  The heading is then a nearly double root of
    D |sin(omega - tau)| = W: the segment's heading came out 1.15e-7 rad from the true pose's
    (whose readings it reproduces to 2e-12 m), while the estimate said 5e-11 rad."""
    from reference import distance_to_loci

    ring = [(8192.032179800522, 0.01464446784151028), (8192.02984967163, 0.008422368577293943), (8192.023412134182, -0.008767666340270187),
            (8191.9997787749735, 8.284709122331345e-05), (8191.988293932909, 0.004383833170135094), (8191.99706159925, 0.027795967351915557),
            (8191.978145908465, 0.034879749808798884), (8191.973649465068, 0.03656363369218575), (8191.982417131408, 0.05997576787396622),
            (8191.991174125623, 0.056696340085762846), (8192.0050229162, 0.05151007325227516), (8192.017535332681, 0.046824268363560934),
            (8192.00876766634, 0.023412134181780467), (8192.028182384534, 0.016141469752477232)]
    ws = Workspace([[ring]], source="random-collinear")
    rig = Rig.rotating(math.pi)
    truth = np.array([[8191.9952353948265, 0.01563399253338915, 2.7834932775218877]])
    d = simulate(ws, rig, truth[0])
    res = locate(ws, rig, d)
    c = res.stats["conditioning"]
    seg = [L for L in res.loci if tuple(L.edges) == (4, 1)]
    err = min(abs(L.theta - truth[0, 2]) for L in seg)
    assert 1e-8 < err <= 16 * c["heading"] and c["heading"] > 1e3 * 2 * c["rounding"] / c["chord"]
    assert distance_to_loci(res.loci, truth, theta_slack=16 * c["heading"], theta_tol=16 * c["heading"])[0] <= 1e-7 + 16 * c["position"]
    assert "straight across two parallel walls" in warning(c)


def test_isolated_pose_barely_pinned_by_its_readings_loosens_the_position():
    """Found by tools/map_hunt.py poses 59 --turned: FDML's 09_symetric turned 45 degrees and
    moved to (3000, -2000), three beams, two of them on wall 1, the third on wall 27, 1.16e-4 rad
    from parallel to it.  Sliding along the walls barely moves the readings (1.16e-4 m per
    metre, on one beam only): the isolated pose came out 1.19e-7 m from the true one, its
    readings agreeing to 6e-12 m, while the estimate said 7.5e-13 m.  The estimate now adds the
    readings' error times the position rows of the Jacobian's pseudo-inverse."""
    from reference import distance_to_loci

    ws0 = load_workspace(MAPS / "fdml" / "09_symetric.json")
    c, s = math.cos(math.radians(45.0)), math.sin(math.radians(45.0))
    ws = Workspace([[np.column_stack([c * r[:, 0] - s * r[:, 1] + 3000.0, s * r[:, 0] + c * r[:, 1] - 2000.0]) for r in poly]
                    for poly in ws0.rings], source="09_symetric far")
    rig = Rig.from_beams([((0, 0), 0.0), ((0, 0), 3.0278660160079953), ((0, 0), 3.6463966849574305)])
    truth = np.array([[3000.3369712427907, -1998.725418520534, 4.5646869412099775]])
    d = simulate(ws, rig, truth[0])
    res = locate(ws, rig, d)
    cond = res.stats["conditioning"]
    near = min(math.hypot(L.position[0] - truth[0, 0], L.position[1] - truth[0, 1]) for L in res.loci)
    assert 1e-8 < near <= 16 * cond["position"]
    assert cond["pose_gain"] > 1e4 and cond["position"] > 1e4 * cond["rounding"]
    assert distance_to_loci(res.loci, truth, theta_slack=1e-7 + 16 * cond["heading"], theta_tol=1e-7 + 16 * cond["heading"])[0] \
        <= 1e-7 + 16 * cond["position"]


def test_pose_gains_match_a_numeric_jacobian():
    """The isolated poses' gains (position rows and heading row of J+) against a central-difference
    Jacobian of simulate(), on a rig with offset beam origins."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
    from bench import office_map

    from rangeloc.conditioning import _point_gains

    ws = office_map(100)
    rig = Rig.from_beams([((0, 0), 0.0), ((0.3, -0.2), 1.9), ((-0.1, 0.25), 4.0)])
    rng = np.random.default_rng(5)
    checked = 0
    while checked < 3:
        pose = np.array([*rng.uniform(ws.bounds[:2], ws.bounds[2:]), rng.uniform(0, 2 * math.pi)])
        if not ws.contains(pose[None, :2])[0]:
            continue
        d = simulate(ws, rig, pose)
        res = locate(ws, rig, d)
        points = [b for b in res.loci.blocks if getattr(b, "kind", None) == "point"]
        if not points:
            continue
        cols = points[0].arrays()
        k = int(np.argmin(np.hypot(*(cols["pose"][:, :2] - pose[:2]).T)))
        if np.hypot(*(cols["pose"][k, :2] - pose[:2])) > 1e-6:
            continue
        J = np.column_stack([(np.array(simulate(ws, rig, pose + h)) - np.array(simulate(ws, rig, pose - h))) / 2e-6
                             for h in 1e-6 * np.eye(3)])
        Jp = np.linalg.pinv(J)
        got = _point_gains(ws, res.query, [("point", {"pose": cols["pose"][k:k + 1], "edges": cols["edges"][k:k + 1]}, None)])
        assert got == pytest.approx((np.linalg.norm(Jp[:2], 2), np.linalg.norm(Jp[2])), rel=1e-4)
        checked += 1
