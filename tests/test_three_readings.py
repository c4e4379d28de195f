"""Three or more readings: isolated poses (and continua) from general rigs.

Checked against the independent ray caster of ``tests/reference.py``.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rangeloc import Beam, Rig, Workspace, load_workspace, locate, simulate
from rangeloc.cli import main
from reference import Edges, check_locus_valid, distance_to_loci, readings_at
from strategies import MAP_KINDS, build_map, random_free_pose

TWO_PI = 2 * math.pi


def random_rig(rng: np.random.Generator, K: int, size: float, offsets: bool) -> Rig:
    beams = [Beam()]
    angles = rng.uniform(0.15, TWO_PI - 0.15, K - 1)
    for a in angles:
        origin = tuple(rng.uniform(-0.2, 0.2, 2) * size) if offsets else (0.0, 0.0)
        beams.append(Beam(origin, float(a)))
    return Rig(tuple(beams))


def assert_reproduces(E: Edges, rig: Rig, readings, locus) -> None:
    """Sampled poses of the locus reproduce every reading (1e-9 relative, plus the
    rounding floor of far-away coordinates and grazing rays, see reference.reading_tolerance)."""
    problems = check_locus_valid(E, rig, readings, locus, n=7)
    assert not problems, problems


CASES = [(K, kind, offsets) for K in (3, 4, 6) for kind in MAP_KINDS for offsets in (False, True)]


@pytest.mark.parametrize("K,kind,offsets", CASES)
def test_true_pose_found_and_every_pose_explains(K, kind, offsets):
    rng = np.random.default_rng(1000 * K + 10 * MAP_KINDS.index(kind) + offsets)
    checked = 0
    for trial in range(12):
        rotation = float(rng.uniform(0, TWO_PI))
        scale = float(rng.choice([0.3, 1.0, 25.0]))
        offset = tuple(rng.uniform(-1e4, 1e4, 2)) if trial % 3 == 0 else (0.0, 0.0)
        ws = build_map(kind, rng, rotation, scale, offset)
        rig = random_rig(rng, K, scale, offsets)
        pose = random_free_pose(ws, rig, rng)
        if pose is None:
            continue
        readings = simulate(ws, rig, pose)
        result = locate(ws, rig, readings)
        d = distance_to_loci(result.loci, np.array([pose]), theta_slack=1e-7, theta_tol=1e-7)[0]
        assert d <= 1e-7, (
            f"true pose {pose} not returned (nearest {d:.3g}); {len(result.loci)} loci"
        )
        E = Edges.of(ws)
        for locus in result.loci:
            assert_reproduces(E, rig, readings, locus)
        checked += 1
    assert checked >= 8


def test_rotating_sensor_cli_form_matches_general_rig():
    from conftest import MAPS

    ws = load_workspace(MAPS / "paper" / "square5.geojson")
    rig = Rig((Beam(), Beam((0, 0), math.radians(50)), Beam((0, 0), math.radians(50 + 75))))
    pose = (0.4, -1.35, math.radians(17))
    r = simulate(ws, rig, pose)
    res = locate(ws, rig, r)
    assert all(l.kind == "point" for l in res.loci)
    assert distance_to_loci(res.loci, np.array([pose]), 1e-9, 1e-9)[0] < 1e-9


def rotate_pose(pose, angle, centre=(0.0, 0.0)):
    c, s = math.cos(angle), math.sin(angle)
    x, y = pose[0] - centre[0], pose[1] - centre[1]
    return (centre[0] + c * x - s * y, centre[1] + s * x + c * y, (pose[2] + angle) % TWO_PI)


@pytest.mark.parametrize("n_sides", [4, 6, 7])
def test_symmetric_workspace_returns_every_copy(n_sides):
    centre = (3.0, -1.0)
    ang = np.arange(n_sides) * TWO_PI / n_sides + 0.1
    ring = np.column_stack([centre[0] + 2 * np.cos(ang), centre[1] + 2 * np.sin(ang)])
    ws = Workspace([[ring]])
    rig = Rig((Beam(), Beam((0, 0), 1.9), Beam((0, 0), 4.0)))
    pose = (centre[0] + 0.31, centre[1] - 0.22, 0.4)
    readings = simulate(ws, rig, pose)
    res = locate(ws, rig, readings)
    copies = np.array([rotate_pose(pose, k * TWO_PI / n_sides, centre) for k in range(n_sides)])
    d = distance_to_loci(res.loci, copies, 1e-9, 1e-9)
    assert np.all(d < 1e-9), d
    assert len(res.loci) >= n_sides
    E = Edges.of(ws)
    for locus in res.loci:
        assert_reproduces(E, rig, readings, locus)


def test_square_gives_four_copies_exactly():
    from conftest import MAPS

    ws = load_workspace(MAPS / "paper" / "square1.geojson")
    rig = Rig.from_beams([((0, 0), 0.0), ((0, 0), math.radians(90)), ((0, 0), math.radians(180))])
    res = locate(ws, rig, [1.0, 1.0, 1.0])
    pts = sorted((round(l.pose()[0], 9), round(l.pose()[1], 9)) for l in res.loci)
    s = round(-2 + math.sqrt(0.5), 9)
    assert [l.kind for l in res.loci] == ["point"] * 4
    assert pts == sorted([(s, s), (s, -s), (-s, s), (-s, -s)])


def test_continuum_when_third_beam_adds_nothing():
    """Three rays all on the bottom wall: sliding along it keeps every reading."""
    from conftest import MAPS

    ws = load_workspace(MAPS / "paper" / "square1.geojson")
    rig = Rig.from_beams([((0, 0), 0.0), ((0, 0), math.radians(20)), ((0, 0), math.radians(40))])
    pose = (0.0, 0.0, math.radians(250))
    readings = simulate(ws, rig, pose)
    res = locate(ws, rig, readings)
    segs = [l for l in res.loci if l.kind == "segment"]
    assert len(segs) == 4  # one per wall (the square's rotations)
    # The exact continuum on the bottom wall: the outer rays must stay on it.
    reach = 2.0 / math.tan(math.radians(70))
    xs = np.linspace(-2 + reach, 2 - reach, 41)[1:-1]
    truth = np.column_stack([xs, np.zeros_like(xs), np.full_like(xs, math.radians(250))])
    assert np.all(distance_to_loci(res.loci, truth, 1e-9, 1e-9) < 1e-9)
    bottom = [l for l in segs if abs(l.theta - math.radians(250)) < 1e-9]
    assert len(bottom) == 1
    assert bottom[0].length == pytest.approx(2 * (2 - reach), abs=1e-9)
    E = Edges.of(ws)
    for locus in res.loci:
        assert_reproduces(E, rig, readings, locus)


def test_continuum_agrees_with_brute_force():
    """A continuum answer against a dense brute-force sweep of headings and positions."""
    from conftest import MAPS

    ws = load_workspace(MAPS / "paper" / "square1.geojson")
    rig = Rig.from_beams([((0, 0), 0.0), ((0, 0), math.radians(20)), ((0, 0), math.radians(40))])
    readings = simulate(ws, rig, (0.3, 0.0, math.radians(250)))
    res = locate(ws, rig, readings)
    E = Edges.of(ws)
    # Brute force: every heading the segment loci could have, positions on a fine grid along x and y.
    cand = []
    for th in np.radians([250.0, 340.0, 70.0, 160.0]):
        g = np.linspace(-1.999, 1.999, 801)
        X, Y = np.meshgrid(g, g)
        P = np.column_stack([X.ravel(), Y.ravel(), np.full(X.size, th)])
        dist, free, _ = readings_at(E, rig, P)
        ok = free & np.all(np.abs(dist - readings[None]) <= 1e-9 * readings[None], axis=1)
        cand.append(P[ok])
    cand = np.concatenate(cand)
    assert len(cand) > 100
    assert np.all(distance_to_loci(res.loci, cand, 1e-9, 1e-9) < 1e-6)


def write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


@pytest.fixture()
def square(maps_dir):
    return str(maps_dir / "paper" / "square1.geojson")


def run_cli(capsys, *argv):
    try:
        code = main(list(argv))
    except SystemExit as exc:  # argparse's own errors exit 2 with one line
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_three_readings_table_and_json(capsys, square, tmp_path):
    out_json = tmp_path / "r.json"
    code, out, err = run_cli(
        capsys, "locate", square, "--d1", "1", "--alpha", "90", "--d2", "1", "--alpha2", "90", "--d3", "1", "--json", str(out_json)
    )
    assert code == 0, err
    assert "point" in out and "position (m)" in out
    data = json.loads(out_json.read_text())
    assert data["format"] == "rangeloc-loci/1"
    assert len(data["query"]["beams"]) == 3
    assert {l["kind"] for l in data["loci"]} == {"point"}
    for l in data["loci"]:
        assert len(l["edges"]) == 3 and len(l["witness"]["hits"]) == 3


def test_cli_rig_file_yaml_and_json(capsys, square, tmp_path):
    yaml_rig = write(tmp_path, "rig.yaml", "beams:\n  - {origin: [0, 0], angle_deg: 0}\n  - {origin: [0.1, 0], angle_deg: 100}\n  - {origin: [0, 0.1], angle_deg: 230}\n")
    code, out, err = run_cli(capsys, "simulate", square, "--pose", "0.2,-0.3,10", "--rig", yaml_rig)
    assert code == 0, err
    readings = out.strip().splitlines()[-1].split()[-1]
    code, out, err = run_cli(capsys, "locate", square, "--rig", yaml_rig, "--readings", readings, "--json", "-")
    assert code == 0, err
    data = json.loads(out)
    poses = np.array([[*l["position"], l["theta"]] for l in data["loci"] if l["kind"] == "point"])
    truth = np.array([0.2, -0.3, math.radians(10)])
    assert np.min(np.hypot(*(poses[:, :2] - truth[:2]).T) + np.abs(np.angle(np.exp(1j * (poses[:, 2] - truth[2]))))) < 1e-6
    json_rig = write(tmp_path, "rig.json", json.dumps({"beams": [{"origin": [0, 0], "angle_deg": 0}, {"origin": [0.1, 0], "angle_deg": 100}, {"origin": [0, 0.1], "angle_deg": 230}]}))
    code, out2, err = run_cli(capsys, "locate", square, "--rig", json_rig, "--readings", readings, "--json", "-")
    assert code == 0 and json.loads(out2)["loci"] == data["loci"]


@pytest.mark.parametrize(
    "args,message",
    [
        (("--rig", "RIG3", "--readings", "1,2"), "got 2 readings for a rig of 3 beams"),
        (("--rig", "RIG3", "--readings", "1,2,3,4"), "got 4 readings for a rig of 3 beams"),
        (("--rig", "DUP", "--readings", "1,2,3"), "are the same ray"),
        (("--rig", "INF", "--readings", "1,2,3"), "finite"),
        (("--rig", "RIG3", "--readings", "1,nan,3"), "not a finite number"),
        (("--d1", "1", "--alpha", "90", "--d2", "1", "--alpha2", "90", "--d3", "inf"), "not a finite number"),
        (("--d1", "1", "--alpha", "90", "--d2", "1", "--alpha2", "90"), "missing reading --d3"),
        (("--d1", "1", "--alpha", "90", "--d2", "1", "--d3", "1"), "--d3 needs a third beam"),
        (("--rig", "RIG3", "--alpha", "30", "--readings", "1,2,3"), "--rig replaces"),
        (("--rig", "MISSING", "--readings", "1,2,3"), "no such rig file"),
        (("--rig", "BADYAML", "--readings", "1,2,3"), "invalid YAML at line 2"),
    ],
)
def test_cli_bad_rig_input(capsys, square, tmp_path, args, message):
    files = {
        "RIG3": write(tmp_path, "r3.json", json.dumps({"beams": [{"angle_deg": 0}, {"angle_deg": 90}, {"angle_deg": 200}]})),
        "DUP": write(tmp_path, "dup.json", json.dumps({"beams": [{"angle_deg": 0}, {"angle_deg": 90}, {"angle_deg": 90}]})),
        "INF": write(tmp_path, "inf.yaml", "beams:\n  - {angle_deg: 0}\n  - {angle_deg: .inf}\n  - {angle_deg: 20}\n"),
        "MISSING": str(tmp_path / "nope.yaml"),
        "BADYAML": write(tmp_path, "bad.yaml", "beams: [\n"),
    }
    argv = [files.get(a, a) for a in args]
    code, out, err = run_cli(capsys, "locate", square, *argv)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rangeloc: error: "), err
    assert message in lines[0]
    assert "Traceback" not in err



@pytest.mark.parametrize("angles,readings,truth,spurious", [
    # beam 3's wall has a neighbour collinear to a few 1e-8 m: its line gave a second pose
    # 1.3e-7 rad from the true one, reading 7.8e-8 m off
    ((-1.2503072807413158, -0.844496559989371), (0.8267355321363276, 1.441482863455596, 1.3279052083638054),
     (16.239936942686796, -6.901680585349201, 6.239660752581407), 0),
    # beams 1 and 3 on one wall, beam 2 on a wall parallel to it within 7e-7 rad: a pose 6.5e-8 m
    # off the readings whose walls' exact solution lies 0.5 m away, where beam 2 hits another wall
    ((-1.497835135494595, -0.9956200627973817), (0.9380950348228093, 1.2118104106772638, 0.827279131270204),
     (1.8567118766708965, 7.072735180196412, 3.81671577295801), 1),
])
def test_nearly_collinear_and_parallel_walls_give_exact_poses(maps_dir, angles, readings, truth, spurious):
    """FDML's checkpoint: rows of obstacles whose walls are collinear or parallel to 1e-8 m.

    Found by random true poses on the shared maps: poses that only came within 1e-7 of the
    readings, which the ray cast (1e-7 relative) accepted. Poses are now polished on the walls
    their rays hit: each returned pose reproduces the readings to rounding, is returned once,
    and a candidate whose walls' exact solution lies elsewhere is dropped.
    """
    ws = load_workspace(maps_dir / "fdml" / "checkpoint.json")
    rig = Rig.from_beams([((0, 0), 0.0), ((0, 0), angles[0]), ((0, 0), angles[1])])
    d = np.array(readings)
    res = locate(ws, rig, d)
    assert res.stats["poses_without_exact_solution"] == spurious
    assert distance_to_loci(res.loci, np.array([truth]), theta_slack=1e-9, theta_tol=1e-9)[0] <= 1e-9
    poses = np.array([l.pose() for l in res.loci if l.kind == "point"])
    cast, free, _ = readings_at(Edges.of(ws), rig, poses)
    assert free.all()
    assert np.abs(cast - d).max() <= 1e-12, np.abs(cast - d).max(axis=1)
    # Distinct poses are far apart here (the obstacles are decimetres wide).
    for i in range(len(poses)):
        near = np.hypot(*(poses[i + 1 :, :2] - poses[i, :2]).T) <= 1e-6
        assert not near.any(), (poses[i], poses[i + 1 :][near])


def test_a_ray_grazing_a_spike_tip_names_the_wall_it_reaches_from_the_free_side(maps_dir):
    # A run of tools/map_hunt.py poses (seed 50) over the shared maps: on stata_basement a
    # pose's third ray passes the tip of a one-cell spike of the occupancy contour, to
    # rounding, and lands on it at the reading.  The caster stops there and named the spike's
    # far wall (2433), which that ray meets from behind; the wall it reaches from the free
    # side is the near one (2434).
    ws = load_workspace(maps_dir / "ros" / "stata_basement.yaml")
    rig = Rig((Beam(), Beam((0.0, 0.0), -3.0991660013416347), Beam((0.0, 0.0), -0.9071808240656463)))
    readings = [2.518170892079581, 1.76792466849866, 4.058163502962088]
    result = locate(ws, rig, readings)
    points = [loc for loc in result.loci if loc.kind == "point"]
    assert any(loc.edges[:2] == (2449, 102) and loc.edges[2] in (2433, 2434) for loc in points)
    for loc in points:
        x, y, theta = loc.pose()
        for k, beam in enumerate(rig.beams):
            u = np.array([math.cos(theta + beam.angle), math.sin(theta + beam.angle)])
            e = loc.edges[k]
            assert ws.normals[e] @ u < 0, (loc.edges, k)  # reached from the free side
            hit = np.array([x, y]) + readings[k] * u
            t = (hit - ws.a[e]) @ (ws.b[e] - ws.a[e]) / ws.lengths[e] ** 2
            assert -1e-9 <= t <= 1 + 1e-9, (loc.edges, k, t)  # on that wall
