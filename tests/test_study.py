"""Localizability studies: the grid, the per-pose rows against separate queries, resume,
identical tables serially / on local processes / on a Dask cluster, bad input (exit 2)."""

from __future__ import annotations

import json
import logging
import math
import pickle
import time

import numpy as np
import pyarrow.parquet as pq
import pytest
import shapely
from shapely.geometry import Point, shape

from rangeloc import Beam, InputError, Rig, Workspace, locate, simulate
from rangeloc.cli import main
from rangeloc.io.maps import load_workspace
from rangeloc.io.rigsets import load_rig_set, rig_from_shorthand
from rangeloc.loci import LociList, Result, arc_lengths
from rangeloc.noise import Noise
from rangeloc.study import (
    COLUMNS,
    named_rigs,
    pose_grid,
    pose_metrics,
    position_medians,
    rank,
    study,
    summarize,
    uniquely_localized,
)

from conftest import MAPS
from reference import distance_to_loci

SQUARE5 = MAPS / "paper" / "square5.geojson"
STEP, HEADINGS, CHUNK = 0.5, 4, 40

RIGS_YAML = """\
rigs:
  - name: a90
    alpha_deg: 90
  - name: offset
    alpha_deg: 60
    t: [0.3, 0.1]
  - name: k3
    alpha_deg: 90
    alpha2_deg: 90
"""


def run(capsys, *argv):
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:  # argparse's own usage errors
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def ws() -> Workspace:
    return load_workspace(SQUARE5)


@pytest.fixture(scope="module")
def rigs_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("rigs") / "rigs.yaml"
    path.write_text(RIGS_YAML)
    return path


@pytest.fixture(scope="module")
def rigs(rigs_file):
    return load_rig_set(rigs_file)


@pytest.fixture(scope="module")
def serial(ws, rigs, tmp_path_factory):
    """The small study, run in this process, written to a directory."""
    out = tmp_path_factory.mktemp("serial")
    return study(ws, rigs, STEP, HEADINGS, out=out, chunk=CHUNK)


# ----------------------------------------------------------------------
# the grid
def test_grid_is_every_free_cell_centre_and_the_headings(ws):
    geom = shape(json.loads(SQUARE5.read_text())["geometry"])  # the file, read without rangeloc
    grid = pose_grid(ws, STEP, HEADINGS)
    # Independently: cell centres of the 8 x 8 grid over [-2, 2]^2, kept where strictly inside.
    expected = [(x, y) for y in np.arange(-1.75, 2.0, 0.5) for x in np.arange(-1.75, 2.0, 0.5) if geom.contains(Point(x, y))]
    assert grid.shape == (8, 8) and grid.positions.tolist() == [list(p) for p in expected]
    assert np.allclose(grid.thetas, np.radians([45.0, 135.0, 225.0, 315.0]))
    poses = grid.poses()
    assert len(poses) == grid.n_poses == len(expected) * HEADINGS
    assert poses[:HEADINGS, :2].tolist() == [list(expected[0])] * HEADINGS and np.array_equal(poses[:HEADINGS, 2], grid.thetas)


def test_grid_is_centred_on_the_bounding_box(ws):
    grid = pose_grid(ws, 0.3, 1)  # 4 m is not a multiple of 0.3 m: 14 columns, 3.9 m wide
    x0, y0, x1, y1 = ws.bounds
    nx, ny = grid.shape
    assert (nx, ny) == (14, 14)
    assert grid.origin[0] - x0 == pytest.approx(x1 - (grid.origin[0] + (nx - 1) * 0.3))
    assert np.all(ws.contains(grid.positions))


def test_clearance_leaves_out_positions_near_walls(ws):
    geom = shape(json.loads(SQUARE5.read_text())["geometry"])
    full = pose_grid(ws, 0.2, 1)
    near = pose_grid(ws, 0.2, 1, clearance=0.3)
    dist = np.array([geom.exterior.distance(Point(p)) for p in full.positions])
    dist = np.minimum(dist, [min(Point(p).distance(h) for h in geom.interiors) for p in full.positions])
    assert near.positions.tolist() == full.positions[dist >= 0.3].tolist()
    assert 0 < len(near.positions) < len(full.positions)
    # Rounding-level distances are always left out: a point "free" by rounding that reads 1e-15 m.
    assert full.clearance == pytest.approx(1e-6 * ws.scale)
    with pytest.raises(InputError, match="clearance"):
        pose_grid(ws, 0.2, 1, clearance=-1)


# ----------------------------------------------------------------------
# per-pose metrics
def test_found_fails_when_the_true_locus_is_missing(ws):
    rig = Rig.rotating(math.radians(90))
    pose = (-1.3, 0.55, 0.4)
    res = locate(ws, rig, simulate(ws, rig, pose))
    n, length, area, found = pose_metrics(res, pose, ws.scale)
    assert area == 0.0
    # Locus.length integrates numerically (1e-7 relative on nearly flat ellipses); this is closed form.
    assert found and n == len(res.loci) and length == pytest.approx(sum(L.length for L in res.loci), rel=1e-9)
    # Without the loci through the true pose, the check must say so.
    dist = [distance_to_loci([L], np.array([pose]), 1e-7, 1e-7)[0] for L in res.loci]
    rest = [L for L, d in zip(res.loci, dist) if d > 1e-7]
    assert 0 < len(rest) < len(res.loci)
    n2, _, _, found2 = pose_metrics(Result(res.query, LociList.of(rest), {}), pose, ws.scale)
    assert n2 == len(rest) and not found2
    # A pose 1 mm off the true one is on no locus either (position checked, not only heading).
    assert not pose_metrics(Result(res.query, LociList.of(rest), {}), (pose[0] + 1e-3, pose[1], pose[2]), ws.scale).found


def test_found_for_isolated_poses(ws):
    rig = rig_from_shorthand(math.radians(90), alpha2=math.radians(90))
    pose = (-1.3, 0.55, 0.4)
    res = locate(ws, rig, simulate(ws, rig, pose))
    assert {L.kind for L in res.loci} == {"point"}
    assert pose_metrics(res, pose, ws.scale).found
    assert not pose_metrics(res, (pose[0], pose[1], pose[2] + 1e-4), ws.scale).found


def test_found_for_regions(ws):
    """With bounded noise the answer is regions: found when a cell holds the pose, area their union's."""
    rig = Rig.rotating(math.radians(90))
    pose = (-1.3, 0.55, 0.4)
    noise = Noise(abs=0.01)
    res = locate(ws, rig, simulate(ws, rig, pose), noise=noise)
    m = pose_metrics(res, pose, ws.scale)
    polys = [shapely.Polygon(c["polygon"]) for r in res.to_json()["loci"] for c in r["cells"]]
    assert m.found and m.n_loci == len(res.loci) and m.length == 0.0
    assert m.area == pytest.approx(shapely.area(shapely.union_all(polys)), rel=1e-9)
    # 5 cm off the true position (five times the bound): outside every cell at that heading.
    assert not pose_metrics(res, (pose[0] + 0.05, pose[1], pose[2]), ws.scale).found
    assert not pose_metrics(res, (pose[0], pose[1], pose[2] + 0.3), ws.scale).found


def test_noisy_study_holds_every_true_pose(ws, tmp_path):
    """A study with bounded noise: every true pose inside its answer, ambiguity measured in area."""
    rigs = [("a90", Rig.rotating(math.radians(90))), ("a90x2", rig_from_shorthand(math.radians(90), alpha2=math.radians(90)))]
    res = study(ws, rigs, 1.0, 2, Noise(abs=0.01), out=tmp_path / "n", chunk=CHUNK)
    t = res.table
    assert res.not_found == 0 and res.noisy and t.num_rows > 0
    assert np.all(t.column("found").to_numpy()) and np.all(t.column("area").to_numpy() > 0)
    assert np.all(t.column("length").to_numpy() == 0.0)
    for r in res.summary["rigs"]:
        assert r["ambiguity"]["measure"] == "area" and r["ambiguity"]["unit"] == "m2"
        # 1 cm bounds on a 5 m map: regions of a few square centimetres to decimetres, never the map.
        assert 0 < r["ambiguity"]["median"] < 0.25 * ws.geometry.area
    assert res.summary["noise"] == Noise(abs=0.01).to_json()
    assert np.isfinite(res.medians("a90")).any()


@pytest.mark.filterwarnings("ignore::scipy.integrate.IntegrationWarning")  # quad at its rounding floor on flat ellipses
def test_arc_lengths_against_adaptive_quadrature():
    """Closed-form arc lengths (rangeloc.loci.arc_lengths) against scipy's adaptive quadrature of the speed, split where it is smallest; also lo far from 0 and ranges of several turns."""
    from scipy.integrate import quad

    rng = np.random.default_rng(7)
    n = 40
    u, v = rng.normal(size=(n, 2)), rng.normal(size=(n, 2))
    v[:10] = u[:10] * rng.normal(size=(10, 1)) * (1 + rng.normal(size=(10, 1)) * 1e-6)  # (nearly) flat
    v[10:12] = 0.0
    lo = rng.uniform(-7, 7, n)
    hi = lo + rng.uniform(0, 2 * math.pi, n)
    hi[12:15] = lo[12:15] + 2 * math.pi
    hi[15:18] = lo[15:18] + rng.uniform(2 * math.pi, 5 * math.pi, 3)  # several turns
    hi[18:20] = lo[18:20] + 1e-6  # short arcs
    basis = np.stack([u, v], axis=1)
    got = arc_lengths(basis, lo, hi)
    for k in range(n):
        speed = lambda t: math.hypot(-math.sin(t) * u[k, 0] + math.cos(t) * v[k, 0], -math.sin(t) * u[k, 1] + math.cos(t) * v[k, 1])
        b, c = 0.5 * (v[k] @ v[k] - u[k] @ u[k]), -(u[k] @ v[k])
        t_min = 0.5 * (math.atan2(c, b) + math.pi)
        cuts = sorted({lo[k], hi[k], *(t_min + j * math.pi for j in range(-4, 6) if lo[k] < t_min + j * math.pi < hi[k])})
        ref = sum(quad(speed, a0, a1, epsabs=1e-15, epsrel=1e-14, limit=200)[0] for a0, a1 in zip(cuts[:-1], cuts[1:]))
        assert got[k] == pytest.approx(ref, rel=1e-11, abs=1e-14), k
    # A point (u = v = 0) has no length.
    assert arc_lengths(np.zeros((1, 2, 2)), [0.0], [1.0])[0] == 0.0


def test_unique_localization_definitions():
    two = Rig.rotating(1.0)
    three = rig_from_shorthand(1.0, alpha2=1.0)
    n, length = np.array([1, 1, 2, 1]), np.array([3.0, 0.0, 1.0, 0.5])
    assert uniquely_localized(two, n, length).tolist() == [True, True, False, True]
    # Three or more readings: one isolated pose, not one continuum.
    assert uniquely_localized(three, n, length).tolist() == [False, True, False, False]


# ----------------------------------------------------------------------
# the table
def test_rows_equal_separate_locate_calls(ws, serial, rigs):
    t = serial.table
    assert tuple(t.column_names) == COLUMNS
    rig_of = dict(rigs)
    names = t.column("rig").to_pylist()
    picks = []
    for name in rig_of:
        idx = [i for i, n in enumerate(names) if n == name]
        picks += [idx[0], idx[len(idx) // 3], idx[-1]]
    for i in picks:
        row = t.slice(i, 1).to_pylist()[0]
        rig = rig_of[row["rig"]]
        pose = (row["x"], row["y"], row["theta"])
        d = simulate(ws, rig, pose)
        assert row["readings"] == d.tolist()
        res = locate(ws, rig, d)
        assert row["n_loci"] == len(res.loci)
        assert row["length"] == pytest.approx(sum(L.length for L in res.loci), rel=1e-9, abs=1e-12)
        assert row["found"] == (distance_to_loci(res.loci, np.array([pose]), 1e-7, 1e-7)[0] < 1e-7)


def test_found_agrees_with_the_reference_on_every_row(ws, serial, rigs):
    """``found`` of every row against the tests' own distance to the loci objects."""
    rig_of = dict(rigs)
    misses = 0
    for row in serial.table.to_pylist():
        pose = (row["x"], row["y"], row["theta"])
        res = locate(ws, rig_of[row["rig"]], row["readings"])
        ref = distance_to_loci(res.loci, np.array([pose]), 1e-7, 1e-7)[0] < 1e-7
        assert row["found"] == ref, (row["rig"], pose)
        misses += not ref
    assert serial.not_found == misses
    # Two readings (curves) find every pose of this grid; see test_solver_misses_found_by_a_study.
    assert all(r["not_found"] == 0 for r in serial.summary["rigs"] if len(r["beams"]) == 2)


@pytest.mark.parametrize(
    "rig, pose",
    [
        # Beam 2 aimed exactly at the central hole's corner (-0.95, -0.95) along its diagonal: the
        # third beam's root lies at the end of two pieces, and rounding put it just past both.
        (rig_from_shorthand(math.radians(90), alpha2=math.radians(90)), (-1.75, -1.75, math.radians(315))),
        # Both rays run along an obstacle's edge line into its end vertex, (1.24, 1.8) and
        # (1.8, 1.05): a single pose of the pair (19, 13), where the heading ranges keeping each
        # hit on its edge touch.
        (Rig.rotating(math.radians(90)), (1.8, 1.8, math.pi)),
    ],
)
def test_solver_misses_found_by_a_study(ws, rig, pose):
    """Poses a study found missing (degenerate rays; now found)."""
    res = locate(ws, rig, simulate(ws, rig, pose))
    assert pose_metrics(res, pose, ws.scale).found


def test_offset_sensor_skips_poses_whose_second_origin_is_not_free(ws, serial, rigs):
    rig = dict(rigs)["offset"]
    poses = pose_grid(ws, STEP, HEADINGS).poses()
    tx, ty = rig.beams[1].origin
    second = poses[:, :2] + np.column_stack(
        [np.cos(poses[:, 2]) * tx - np.sin(poses[:, 2]) * ty, np.sin(poses[:, 2]) * tx + np.cos(poses[:, 2]) * ty]
    )
    free = shapely.contains_xy(ws.geometry, second[:, 0], second[:, 1])
    assert 0 < (~free).sum() < len(poses)
    t = serial.table.filter(np.array(serial.table.column("rig").to_pylist()) == "offset")
    got = np.column_stack([t.column("x").to_numpy(), t.column("y").to_numpy(), t.column("theta").to_numpy()])
    assert np.array_equal(got, poses[free])
    summary = {r["name"]: r for r in serial.summary["rigs"]}["offset"]
    assert summary["skipped"] == int((~free).sum()) and summary["poses"] == int(free.sum())


def test_summary_and_ranking_from_the_table(serial, rigs):
    t = serial.table
    names = np.array(t.column("rig").to_pylist())
    for r in serial.summary["rigs"]:
        sel = names == r["name"]
        amb = t.column("length" if len(r["beams"]) == 2 else "n_loci").to_numpy()[sel]
        assert r["ambiguity"]["median"] == pytest.approx(float(np.median(amb)))
        assert r["ambiguity"]["p95"] == pytest.approx(float(np.percentile(amb, 95)))
        assert r["poses"] == int(sel.sum())
        assert r["not_found"] == int((~t.column("found").to_numpy(zero_copy_only=False)[sel]).sum())
    ranking = rank(serial.summary)
    two = [row for row in ranking if row["beams"] == 2]
    assert [row["rank"] for row in two] == [1, 2] and two[0]["median"] <= two[1]["median"]
    assert [row["rig"] for row in ranking if row["beams"] == 3] == ["k3"]
    on_disk = json.loads((serial.out / "summary.json").read_text())
    assert on_disk == json.loads(json.dumps(serial.summary))


def test_position_medians_against_a_plain_groupby(serial, rigs):
    t = serial.table.to_pylist()
    groups: dict[tuple[float, float], list[float]] = {}
    for row in t:
        if row["rig"] == "a90":
            groups.setdefault((row["x"], row["y"]), []).append(row["length"])
    img = position_medians(serial.table, serial.grid, "a90", dict(rigs)["a90"])
    g = serial.grid
    assert np.isfinite(img).sum() == len(groups)
    for (x, y), values in groups.items():
        ix, iy = round((x - g.origin[0]) / g.step), round((y - g.origin[1]) / g.step)
        assert img[iy, ix] == pytest.approx(float(np.median(values)))


def test_heat_map_is_drawn(ws, serial, tmp_path):
    from PIL import Image

    from rangeloc.plot_study import plot_localizability

    path = plot_localizability(ws, serial, tmp_path / "heat.png", ["a90", "offset"], dpi=60)
    with Image.open(path) as im:
        w, h = im.size
        assert w > 1.8 * h  # two panels side by side
        colours = len(np.unique(np.asarray(im.convert("RGB")).reshape(-1, 3), axis=0))
    assert colours > 20  # a colour scale, not just the map


# ----------------------------------------------------------------------
# resume and the output directory
def test_interrupted_study_resumes_only_the_missing_chunks(ws, rigs, tmp_path, serial):
    out = tmp_path / "study"
    k = 3

    def stop_after(done, total):
        if done >= k:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        study(ws, rigs, STEP, HEADINGS, out=out, chunk=CHUNK, progress=stop_after)
    assert len(list((out / "chunks").glob("*.parquet"))) == k
    assert not (out / "poses.parquet").exists()
    again = study(ws, rigs, STEP, HEADINGS, out=out, chunk=None)  # the chunk size comes from the manifest
    assert (again.chunk, again.computed, again.reused) == (CHUNK, again.chunks - k, k)
    assert again.table.equals(serial.table)
    assert pq.read_table(out / "poses.parquet").equals(serial.table)
    done = study(ws, rigs, STEP, HEADINGS, out=out)
    assert (done.computed, done.reused) == (0, done.chunks)


def test_another_study_in_the_same_directory_is_refused(ws, rigs, serial):
    with pytest.raises(InputError, match="different study"):
        study(ws, rigs, STEP, HEADINGS + 1, out=serial.out, chunk=CHUNK)
    with pytest.raises(InputError, match="chunks of 40"):
        study(ws, rigs, STEP, HEADINGS, out=serial.out, chunk=CHUNK + 1)
    other = Workspace([[[(-2, -2), (2, -2), (2, 2), (-2, 2)]]])
    with pytest.raises(InputError, match="map"):
        study(other, rigs, STEP, HEADINGS, out=serial.out, chunk=CHUNK)


# ----------------------------------------------------------------------
# the same table whatever runs it
def test_identical_tables_serial_local_processes_and_cluster(capsys, serial, rigs_file, tmp_path):
    from dask.distributed import LocalCluster

    # The solver misses a few degenerate poses of this grid (test_solver_misses_found_by_a_study):
    # the CLI says so and exits 1.
    expected = 1 if serial.not_found else 0
    local = tmp_path / "local"
    code, out, err = run(capsys, "study", SQUARE5, "--rigs", rigs_file, "--grid", STEP, "--headings", HEADINGS,
                         "--workers", 2, "--out", local, "--no-progress", "--no-plot")
    assert code == expected, err
    assert ("self-check FAILED" in err) == bool(serial.not_found)
    assert "2 local worker processes" in out and "ranking" in out
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None,
                      scheduler_kwargs={"dashboard_address": "127.0.0.1:0"}, silence_logs=logging.ERROR) as cluster:
        remote = tmp_path / "cluster"
        code, out, err = run(capsys, "study", SQUARE5, "--rigs", rigs_file, "--grid", STEP, "--headings", HEADINGS,
                             "--dask", cluster.scheduler_address, "--chunk", 25, "--out", remote, "--no-progress")
        assert code == expected, err
        assert f"at {cluster.scheduler_address}" in out
    for d in (local, remote):
        assert pq.read_table(d / "poses.parquet").equals(serial.table)
        assert json.loads((d / "summary.json").read_text()) == json.loads((serial.out / "summary.json").read_text())
    assert (remote / "localizability.png").stat().st_size > 0
    assert (local / "ranking.csv").read_text().splitlines()[0].startswith("rank,rig,beams")


# ----------------------------------------------------------------------
# the map travels to workers compactly
def test_workspace_pickles_compactly_and_rebuilds(ws):
    rig = Rig.rotating(math.radians(60))
    pose = (-1.3, 0.55, 0.4)
    before = locate(ws, rig, simulate(ws, rig, pose)).to_json()["loci"]
    _ = ws.edge_tree  # a cached index, never pickled
    blob = pickle.dumps(ws)
    coords = sum(r.nbytes for poly in ws.rings for r in poly)
    assert len(blob) < coords + 1024
    back = pickle.loads(blob)
    assert "edge_tree" not in back.__dict__
    for name in ("a", "b", "normals", "offsets", "lengths", "direction_error", "ring_of_edge"):
        assert np.array_equal(getattr(back, name), getattr(ws, name)), name
    assert back.source == ws.source and back.geometry.equals(ws.geometry)
    assert locate(back, rig, simulate(back, rig, pose)).to_json()["loci"] == before
    assert len(back.edge_tree.query(shapely.box(-2, -2, 2, 2))) == ws.n_edges


# ----------------------------------------------------------------------
# rig sets
def test_rig_set_forms(tmp_path):
    (tmp_path / "side.yaml").write_text("beams:\n  - {origin: [0, 0], angle_deg: 0}\n  - {origin: [0.1, 0], angle_deg: 120}\n")
    (tmp_path / "set.yaml").write_text(
        "rigs:\n"
        "  - alpha_deg: 45\n"
        "  - {alpha_deg: 90, t: [0.1, -0.05], alpha2_deg: 30}\n"
        "  - rig: side.yaml\n"
        "  - name: inline\n    beams: [{origin: [0, 0], angle_deg: 0}, {angle: 1.0}]\n"
    )
    got = load_rig_set(tmp_path / "set.yaml")
    assert [n for n, _ in got] == ["alpha 45", "alpha 90 t 0.1,-0.05 alpha2 30", "side", "inline"]
    assert got[0][1] == Rig.rotating(math.radians(45))
    assert got[1][1] == Rig((Beam(), Beam((0.1, -0.05), math.radians(90)), Beam((0.1, -0.05), math.radians(90) + math.radians(30))))
    assert got[2][1] == Rig((Beam(), Beam((0.1, 0.0), math.radians(120))))
    assert got[3][1] == Rig((Beam(), Beam((0.0, 0.0), 1.0)))


@pytest.mark.parametrize(
    "text, message",
    [
        ("rigs: []\n", "non-empty list"),
        ("rigs:\n  - {alpha_deg: 45}\n  - {alpha_deg: 45}\n", "rig 2: the name 'alpha 45' is taken"),
        ("rigs:\n  - {alpha_deg: 45, beams: []}\n", "rig 1: give exactly one of"),
        ("rigs:\n  - {alpha_deg: 45, colour: red}\n", "rig 1: unknown field"),
        ("rigs:\n  - {alpha_deg: 360}\n", "whole turn"),
        ("rigs:\n  - {alpha_deg: 45, t: [1]}\n", "'t' must be"),
        ("rigs:\n  - rig: missing.yaml\n", "no such rig file"),
        ("rigs: [\n", "not valid YAML"),
    ],
)
def test_rig_set_errors_name_the_rig(tmp_path, text, message):
    path = tmp_path / "set.yaml"
    path.write_text(text)
    with pytest.raises(InputError, match=message):
        load_rig_set(path)


def test_named_rigs_defaults_and_errors():
    a, b = Rig.rotating(1.0), Rig.rotating(2.0)
    assert named_rigs(a) == [("rig", a)]
    assert named_rigs([a, b]) == [("rig 1", a), ("rig 2", b)]
    assert named_rigs({"x": a}) == [("x", a)]
    with pytest.raises(InputError, match="distinct"):
        named_rigs([("x", a), ("x", b)])
    with pytest.raises(InputError, match="not a rangeloc.Rig"):
        named_rigs({"x": 3})
    with pytest.raises(InputError, match="rig 'one' has 1 beam"):  # one reading: an area, nothing to study
        named_rigs({"one": Rig.single()})


# ----------------------------------------------------------------------
# bad input: one line, exit 2, quickly
@pytest.mark.parametrize(
    "extra, message",
    [
        (["--alpha", 90, "--grid", 0], "--grid must be a positive step"),
        (["--alpha", 90, "--grid", -0.5], "--grid must be a positive step"),
        (["--alpha", 90, "--grid", 50], "no grid position"),
        (["--alpha", 90, "--grid", 0.5, "--noise", "-0.01,0,0"], "finite non-negative"),
        (["--alpha", 90, "--grid", 0.5, "--headings", 0], "must be at least 1"),
        (["--alpha", 90, "--rig", "x.yaml", "--grid", 0.5], "--rig replaces"),
        (["--grid", 0.5], "give the turn of beam 2"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(capsys, tmp_path, extra, message):
    code, out, err = run(capsys, "study", SQUARE5, *extra, "--out", tmp_path / "s", "--serial")
    assert code == 2
    assert err.startswith("rangeloc: error: ") and len(err.strip().splitlines()) == 1 and message in err
    assert not (tmp_path / "s" / "chunks").exists()


def test_rigs_file_with_alpha_is_refused(capsys, tmp_path, rigs_file):
    code, _, err = run(capsys, "study", SQUARE5, "--rigs", rigs_file, "--alpha", 90, "--grid", 0.5, "--out", tmp_path / "s")
    assert code == 2 and "--rigs replaces" in err and len(err.strip().splitlines()) == 1


def test_output_holding_another_study_is_refused_before_work(capsys, serial):
    code, _, err = run(capsys, "study", SQUARE5, "--alpha", 45, "--grid", STEP, "--headings", HEADINGS, "--out", serial.out)
    assert code == 2 and "holds a different study" in err and len(err.strip().splitlines()) == 1


def test_unreachable_scheduler_fails_within_bounded_time(capsys, tmp_path, monkeypatch):
    import socket

    import rangeloc.cli.study

    monkeypatch.setattr(rangeloc.cli.study, "CONNECT_TIMEOUT", 1.5)

    with socket.socket() as s:  # a port on loopback that nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    t0 = time.perf_counter()
    code, _, err = run(capsys, "study", SQUARE5, "--alpha", 90, "--grid", 0.5, "--out", tmp_path / "s", "--dask", f"tcp://127.0.0.1:{port}")
    assert time.perf_counter() - t0 < 15
    assert code == 2 and f"cannot reach the Dask scheduler at tcp://127.0.0.1:{port}" in err
    assert len(err.strip().splitlines()) == 1


def test_summary_counts_misses(ws, serial, rigs):
    """A table with a false ``found`` (as a broken solver would give) is reported, not hidden."""
    import pyarrow as pa

    t = serial.table
    found = np.ones(t.num_rows, dtype=bool)
    found[[2, 5]] = False
    broken = t.set_column(t.column_names.index("found"), "found", pa.array(found))
    s = summarize(broken, rigs, serial.grid, ws)
    assert s["not_found"] == 2
    first = s["rigs"][0]
    assert first["not_found"] == 2
    assert first["not_found_poses"] == [[t.column(c)[i].as_py() for c in ("x", "y", "theta")] for i in (2, 5)]


def test_the_study_layers_import_no_dask_pyarrow_or_matplotlib():
    import subprocess
    import sys

    code = (
        "import sys, rangeloc.study, rangeloc.plot_study, rangeloc.io.rigsets, rangeloc.cli.study; "
        "print(sorted(m for m in ('dask', 'distributed', 'pyarrow', 'matplotlib', 'tqdm') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"

