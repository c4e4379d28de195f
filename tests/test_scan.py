"""One laser scan, global pose (rangeloc.scan, rangeloc.io.scans, ``rangeloc scan``).

References written here: a brute-force numpy ray cast (every ray against
every edge) for the scans simulated and the inlier counts reported, a
finite-difference gradient for the least-squares poses, and the union-bound
triple count worked by hand.  Scans are simulated on random maps (exact, with
bounded noise, with outliers and missing returns) and on bundled maps; the
true pose must be the first hypothesis or among the equally supported ones,
and inside that hypothesis' region when the noise is within the bounds.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

import strategies as S
from conftest import MAPS
from rangeloc import InputError, load_workspace
from rangeloc.cli import main
from rangeloc.io.scans import load_bag_scan, load_scan, scan_from_dict
from rangeloc.noise import Noise
from rangeloc.scan import LaserScan, _triple_count, localize_scan, simulate_scan

TWO_PI = 2.0 * math.pi
SETTINGS = dict(
    deadline=None, derandomize=True, database=None, suppress_health_check=list(HealthCheck), print_blob=True,
    phases=(Phase.explicit, Phase.generate),
)


# ----------------------------------------------------------------------
# references
def cast_reference(ws, origin, angles):
    """First hit along each ray from ``origin`` (every ray against every edge, plain numpy)."""
    a, b = ws.a, ws.b
    d = np.column_stack([np.cos(angles), np.sin(angles)])
    e = b - a
    w = a[None, :, :] - np.asarray(origin)[None, None, :]
    den = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[..., 0] * e[None, :, 1] - w[..., 1] * e[None, :, 0]) / den
        u = (w[..., 0] * d[:, None, 1] - w[..., 1] * d[:, None, 0]) / den
    ok = (den != 0) & (t > 0) & (u >= -1e-12) & (u <= 1 + 1e-12)
    return np.where(ok, t, np.inf).min(axis=1)


def matches(h, pose, pos_tol, ang_tol):
    return math.hypot(h.pose[0] - pose[0], h.pose[1] - pose[1]) <= pos_tol and abs(math.remainder(h.pose[2] - pose[2], TWO_PI)) <= ang_tol


def supported_match(result, pose, pos_tol, ang_tol):
    """The hypothesis at the true pose among those as supported as the first (ties: symmetric maps), or None."""
    for h in result.hypotheses[: max(1, result.ambiguous)]:
        if matches(h, pose, pos_tol, ang_tol):
            return h
    return None


def scan_pose(ws, rng, clearance):
    """A free pose at least ``clearance`` from every wall."""
    x0, y0, x1, y1 = ws.bounds
    for _ in range(2000):
        p = rng.uniform([x0, y0], [x1, y1])
        if not ws.contains(p[None])[0]:
            continue
        d = cast_reference(ws, p, np.linspace(0, TWO_PI, 72, endpoint=False)).min()
        if d >= clearance:
            return float(p[0]), float(p[1]), float(rng.uniform(0, TWO_PI))
    return None


# ----------------------------------------------------------------------
# the scan model
def test_simulated_scan_matches_brute_force_ray_cast():
    ws = load_workspace(MAPS / "fdml" / "scene03.json")
    rng = np.random.default_rng(3)
    pose = scan_pose(ws, rng, 0.1)
    scan = simulate_scan(ws, pose, 180, range_min=0.01, range_max=100.0)
    ref = cast_reference(ws, pose[:2], pose[2] + scan.angles)
    assert scan.angle_min == pytest.approx(-math.pi) and len(scan) == 180
    np.testing.assert_allclose(scan.ranges, ref, rtol=1e-12)


@pytest.mark.parametrize(
    "fields, match",
    [
        (dict(ranges=[math.inf] * 10), "no finite ranges"),
        (dict(ranges=[math.nan, 1.0, 2.0] + [math.inf] * 7), "2 returns"),
        (dict(ranges=[0.01] * 10), "no finite ranges"),  # all below range_min
        (dict(angle_increment=0.2), "inconsistent angle fields"),
        (dict(angle_increment=0.0), "inconsistent angle fields"),
        (dict(angle_max=math.nan), "angle_max must be finite"),
        (dict(range_max=0.05), "range_max"),
        (dict(range_min=-1.0), "range_min must be >= 0"),
        (dict(intensities=[1.0, 2.0]), "2 intensities for 10 ranges"),
        (dict(ranges=[]), "no ranges"),
    ],
)
def test_scan_validation_one_line(fields, match):
    base = dict(angle_min=0.0, angle_max=0.9, angle_increment=0.1, range_min=0.1, range_max=10.0, ranges=[1.0] * 10)
    base.update(fields)
    with pytest.raises(InputError, match=match) as info:
        LaserScan(**base)
    assert "\n" not in str(info.value)


def test_triple_count_follows_the_union_bound():
    # p >= 1 - 3 eps; n = ceil(ln(1 - confidence) / ln(1 - p q)).
    assert _triple_count(0.1, 1.0, 0.999) == math.ceil(math.log(1e-3) / math.log(0.3))  # 6
    assert _triple_count(0.1, 0.5, 0.999) == math.ceil(math.log(1e-3) / math.log(1 - 0.35))  # 17
    assert _triple_count(0.0, 1.0, 0.999) == 2  # at least SCAN_MIN_TRIPLES
    assert _triple_count(0.5, 0.5, 0.999) == 64  # (1 - eps)^3 p q small: capped


# ----------------------------------------------------------------------
# localization on random maps
def _random_case(data, kinds=S.MAP_KINDS):
    kind = data.draw(st.sampled_from(kinds))
    seed = data.draw(st.integers(0, 2**32 - 1))
    scale = data.draw(st.sampled_from([0.3, 1.0, 25.0]))
    rng = np.random.default_rng(seed)
    ws = S.build_map(kind, rng, data.draw(st.floats(0, TWO_PI)), scale, (data.draw(st.floats(-3, 3)), 1.0))
    pose = scan_pose(ws, rng, 0.02 * scale)
    return ws, scale, rng, pose


@settings(max_examples=25, **SETTINGS)
@given(st.data())
def test_exact_scan_finds_the_true_pose(data):
    ws, scale, rng, pose = _random_case(data)
    if pose is None:
        return
    scan = simulate_scan(ws, pose, 120, rng=rng, range_min=1e-4 * scale, range_max=100 * scale)
    result = localize_scan(ws, scan, outliers=0.0)
    h = supported_match(result, pose, 1e-6 * scale, 1e-6)
    assert h is not None, (result.hypotheses[:2], pose)
    assert h.inliers == h.beams == int(scan.valid.sum())
    assert h.region is None  # no noise bounds, no region
    # The inliers by the brute-force cast at the reported pose.
    ref = cast_reference(ws, h.pose[:2], h.pose[2] + scan.angles[scan.valid])
    assert np.all(np.abs(ref - scan.ranges[scan.valid]) <= 1e-6 * np.maximum(scan.ranges[scan.valid], 1.0) + 1e-9 * ws.scale)


@settings(max_examples=20, **SETTINGS)
@given(st.data())
def test_noisy_scan_with_outliers_and_missing_returns(data):
    ws, scale, rng, pose = _random_case(data)
    if pose is None:
        return
    sigma = 0.002 * scale
    scan = simulate_scan(ws, pose, 180, sigma=sigma, outliers=0.1, missing=0.1, rng=rng, range_min=1e-4 * scale,
                         range_max=100 * scale)
    noise = Noise(abs=3 * sigma)  # the simulated errors are truncated at 3 sigma: within the bounds
    result = localize_scan(ws, scan, noise=noise, outliers=0.1)
    h = supported_match(result, pose, 0.05 * scale, 0.05)
    assert h is not None, (result.hypotheses[:2], pose, result.stats)
    assert h.inliers >= 0.85 * 0.9 * h.beams  # the outliers and a few grazing beams off
    # The guaranteed region holds the truth (noise within bounds, truth in the window).
    assert h.region is not None and h.region_contains(pose, 1e-9)
    # Least squares: no step of the pose lowers the inliers' sum of squares (by the brute-force
    # cast; steps that move the hits by 1e-5 of the map's size: kinks where a hit changes
    # edge rule out a gradient test).
    ok = np.flatnonzero(scan.valid)[h.inlier_mask]

    def cost(p):
        return np.sum((cast_reference(ws, p[:2], p[2] + scan.angles[ok]) - scan.ranges[ok]) ** 2)

    med = float(np.median(scan.ranges[ok]))
    base = cost(h.pose)
    for dv in np.diag([1e-5 * scale, 1e-5 * scale, 1e-5 * scale / med]):
        assert base <= min(cost(h.pose + dv), cost(h.pose - dv)) * (1 + 1e-9) + 1e-18 * scale**2
    assert h.rms == pytest.approx(math.sqrt(base / len(ok)), rel=1e-6)


def test_symmetric_map_is_ambiguous():
    # A square: the scan at (x, y, theta) and its quarter-turn images read the same.
    ws = load_workspace(MAPS / "paper" / "square1.geojson")
    x0, y0, x1, y1 = ws.bounds
    pose = (x0 + 0.3 * (x1 - x0), y0 + 0.4 * (y1 - y0), 0.3)
    scan = simulate_scan(ws, pose, 90, range_min=1e-3, range_max=100.0)
    result = localize_scan(ws, scan, outliers=0.0)
    assert result.ambiguous == 4
    assert supported_match(result, pose, 1e-7, 1e-7) is not None
    twin = (x0 + x1 - pose[0], y0 + y1 - pose[1], pose[2] + math.pi)
    assert supported_match(result, twin, 1e-7, 1e-7) is not None


@pytest.mark.parametrize("name", ["fdml/scene05.json", "ros/turtlebot3_world.yaml"])
def test_bundled_maps_noisy_with_outliers(name):
    ws = load_workspace(MAPS / name)
    rng = np.random.default_rng(11)
    for _ in range(3):
        pose = scan_pose(ws, rng, 0.15)
        scan = simulate_scan(ws, pose, 360, sigma=0.01, outliers=0.1, missing=0.05, rng=rng)
        result = localize_scan(ws, scan, noise=Noise(abs=0.03), outliers=0.1)
        h = supported_match(result, pose, 0.05, math.radians(2))
        assert h is not None, (name, pose, result.hypotheses[:2])
        assert h.region_contains(pose, 1e-9)


def test_bad_arguments():
    ws = load_workspace(MAPS / "paper" / "square1.geojson")
    scan = simulate_scan(ws, (1.0, 1.0, 0.0), 36, range_min=1e-3)
    for kwargs, match in [(dict(outliers=0.95), "outliers"), (dict(top=0), "top"), (dict(confidence=1.0), "confidence")]:
        with pytest.raises(InputError, match=match):
            localize_scan(ws, scan, **kwargs)


# ----------------------------------------------------------------------
# reading scans
ECHO = """header:
  stamp:
    sec: 1700000000
    nanosec: 5
  frame_id: base_scan
angle_min: 0.0
angle_max: 1.5
angle_increment: 0.5
time_increment: 0.0
scan_time: 0.2
range_min: 0.12
range_max: 3.5
ranges:
- 1.25
- .inf
- .nan
- -.inf
intensities:
- 0.0
- 1.0
- 2.0
- 3.0
---
"""


def test_yaml_as_ros2_topic_echo_prints_it(tmp_path):
    p = tmp_path / "scan.yaml"
    six = ECHO.replace("angle_max: 1.5", "angle_max: 2.5").replace("- 1.25\n", "- 1.25\n- 2.5\n- 3\n")
    p.write_text(six.replace("- 3.0\n---", "- 3.0\n- 4.0\n- 5.0\n---") + six)  # two messages: the first is read
    scan = load_scan(p)
    assert scan.ranges[:3].tolist() == [1.25, 2.5, 3.0]
    assert math.isinf(scan.ranges[3]) and math.isnan(scan.ranges[4]) and scan.ranges[5] == -math.inf
    assert scan.valid.tolist() == [True, True, True, False, False, False]
    assert scan.intensities.tolist() == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0] and scan.angles[-1] == pytest.approx(2.5)


def test_yaml_as_rostopic_echo_prints_it(tmp_path):
    # ROS 1's rostopic echo: flow sequences with bare inf and nan (strings to YAML 1.1).
    p = tmp_path / "scan1.yaml"
    p.write_text("header:\n  seq: 3\n  stamp:\n    secs: 1\n    nsecs: 2\n  frame_id: \"laser\"\nangle_min: -1.0\n"
                 "angle_max: 1.0\nangle_increment: 0.5\ntime_increment: 0.0\nscan_time: 0.0\nrange_min: 0.1\n"
                 "range_max: 10.0\nranges: [1.0, inf, nan, 2.0, 3.0]\nintensities: []\n---\n")
    scan = load_scan(p)
    assert scan.valid.tolist() == [True, False, False, True, True] and scan.ranges[3] == 2.0


def test_yaml_inf_nan_only_is_refused(tmp_path, capsys):
    p = tmp_path / "scan.yaml"
    p.write_text(ECHO.replace("- 1.25", "- .nan"))
    with pytest.raises(InputError, match="no finite ranges"):
        load_scan(p)


def test_json_scan_round_trip(tmp_path):
    ws = load_workspace(MAPS / "fdml" / "scene01.json")
    scan = simulate_scan(ws, (3.0, 2.0, 0.4), 64, missing=0.2, rng=1)
    p = tmp_path / "scan.json"
    p.write_text(json.dumps(scan.to_dict()))  # inf as Infinity (Python's json)
    back = load_scan(p)
    np.testing.assert_array_equal(back.ranges, scan.ranges)
    doc = dict(scan.to_dict(), ranges=[None if not math.isfinite(v) else v for v in scan.ranges])
    assert scan_from_dict(doc).valid.tolist() == scan.valid.tolist()


def _write_bag(path, ros, scans, topic="/scan"):
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC if ros == 1 else Stores.ROS2_HUMBLE)
    LaserScanMsg = ts.types["sensor_msgs/msg/LaserScan"]
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    if ros == 1:
        from rosbags.rosbag1 import Writer

        writer = Writer(path)
        ser = ts.serialize_ros1
    else:
        from rosbags.rosbag2 import Writer

        writer = Writer(path, version=8)
        ser = ts.serialize_cdr
    with writer:
        conn = writer.add_connection(topic, LaserScanMsg.__msgtype__, typestore=ts)
        for k, s in enumerate(scans):
            header = Header(stamp=Time(sec=k, nanosec=0), frame_id="laser") if ros == 2 else \
                Header(seq=k, stamp=Time(sec=k, nanosec=0), frame_id="laser")
            msg = LaserScanMsg(header=header, angle_min=s.angle_min, angle_max=s.angle_max, angle_increment=s.angle_increment,
                               time_increment=0.0, scan_time=0.1, range_min=s.range_min, range_max=s.range_max,
                               ranges=s.ranges.astype(np.float32), intensities=np.zeros(len(s), np.float32))
            writer.write(conn, (k + 1) * 10**9, ser(msg, LaserScanMsg.__msgtype__))


@pytest.mark.parametrize("ros", [1, 2])
def test_bag_round_trip(tmp_path, ros, capsys):
    ws = load_workspace(MAPS / "fdml" / "scene01.json")
    scans = [simulate_scan(ws, (3.0 + 0.1 * k, 2.0, 0.4 * k), 90, missing=0.1, rng=k) for k in range(3)]
    path = tmp_path / ("s.bag" if ros == 1 else "s2")
    _write_bag(path, ros, scans)
    for k in range(3):
        back = load_bag_scan(path, "/scan", k)
        np.testing.assert_array_equal(back.ranges, scans[k].ranges.astype(np.float32).astype(float))
        assert back.angle_min == pytest.approx(scans[k].angle_min, rel=1e-7)
        assert back.angle_increment == pytest.approx(scans[k].angle_increment, rel=1e-6)
    # The CLI from the bag: the pose of message 2.
    code, out, err = run(capsys, "scan", MAPS / "fdml" / "scene01.json", "--bag", path, "--topic", "/scan", "--index", 2,
                         "--noise", 1e-5, "--outliers", 0, "--json", "-")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["hypotheses"][0]["pose"][:2] == pytest.approx([3.2, 2.0], abs=1e-3)
    # A missing topic and an index past the end: one line, exit 2.
    for extra, match in [(["--topic", "/nope"], "no topic '/nope'"), (["--index", 3], "index 3 is past the end")]:
        code, out, err = run(capsys, "scan", MAPS / "fdml" / "scene01.json", "--bag", path, *extra)
        assert code == 2 and err.count("\n") == 1 and err.startswith("rangeloc: error:") and match in err, err


# ----------------------------------------------------------------------
# the command line
def run(capsys, *argv):
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_table_json_and_plot(tmp_path, capsys):
    ws_path = MAPS / "fdml" / "scene05.json"
    ws = load_workspace(ws_path)
    pose = scan_pose(ws, np.random.default_rng(2), 0.2)
    scan = simulate_scan(ws, pose, 360, sigma=0.005, outliers=0.1, rng=4)
    p = tmp_path / "scan.json"
    p.write_text(json.dumps(scan.to_dict()))
    code, out, err = run(capsys, "scan", ws_path, "--scan", p, "--noise", 0.015, "--top", 3, "--json", tmp_path / "o.json",
                         "--plot", tmp_path / "o.png")
    assert code == 0, err
    assert "theta (deg)" in out and "inliers" in out and (tmp_path / "o.png").stat().st_size > 1000
    doc = json.loads((tmp_path / "o.json").read_text())
    assert doc["format"] == "rangeloc-poses/1" and 1 <= len(doc["hypotheses"]) <= 3
    best = doc["hypotheses"][0]
    assert set(best) == {"pose", "inliers", "beams", "rms", "region"}
    assert math.hypot(best["pose"][0] - pose[0], best["pose"][1] - pose[1]) < 0.05
    assert best["region"]["kind"] == "region" and best["region"]["cells"]
    lo, hi = best["region"]["theta"]
    assert math.fmod(pose[2] - lo + 4 * TWO_PI, TWO_PI) <= hi - lo  # the true heading within the region's
    ranks = [(-h["inliers"], h["rms"]) for h in doc["hypotheses"]]
    assert ranks == sorted(ranks)


def test_cli_says_ambiguous(tmp_path, capsys):
    ws_path = MAPS / "paper" / "square1.geojson"
    ws = load_workspace(ws_path)
    x0, y0, x1, y1 = ws.bounds
    scan = simulate_scan(ws, (x0 + 0.3 * (x1 - x0), y0 + 0.4 * (y1 - y0), 0.3), 90, range_min=1e-3)
    p = tmp_path / "scan.json"
    p.write_text(json.dumps(scan.to_dict()))
    code, out, err = run(capsys, "scan", ws_path, "--scan", p, "--outliers", 0)
    assert code == 0, err
    assert "ambiguous: 4 hypotheses are equally supported" in out  # a square: four turns read the same


@pytest.mark.parametrize(
    "content, extra, match",
    [
        (ECHO.replace("- 1.25", "- .inf"), [], "no finite ranges"),
        (ECHO.replace("angle_increment: 0.5", "angle_increment: 0.25"), [], "inconsistent angle fields"),
        ("angle_min: [1\n", [], "invalid YAML"),
        (ECHO.replace("range_min: 0.12\n", ""), [], "missing field(s) range_min"),
        (ECHO, ["--outliers", "0.95"], "outlier fraction"),
        (ECHO, ["--top", "0"], "at least 1"),
        (None, [], "no such scan file"),
    ],
)
def test_cli_bad_input_exit_2_one_line(tmp_path, capsys, content, extra, match):
    p = tmp_path / "scan.yaml"
    if content is not None:
        p.write_text(content)
    code, out, err = run(capsys, "scan", MAPS / "paper" / "square1.geojson", "--scan", p, *extra)
    assert code == 2, (out, err)
    assert err.startswith("rangeloc: error:") and err.count("\n") == 1 and match in err, err


def test_cli_needs_one_scan_source(capsys, tmp_path):
    code, out, err = run(capsys, "scan", MAPS / "paper" / "square1.geojson")
    assert code == 2 and "--scan FILE or --bag BAG" in err and err.count("\n") == 1
