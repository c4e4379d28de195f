"""The viewer's JSON API (rangeloc.viewer.app) and the ``rangeloc view`` command.

Happy paths answer exactly what the library answers; every kind of bad
request gets a 4xx JSON error (never a 500, never a traceback); limits on
body size, beams, reading length, time and concurrency hold; no request
reaches a file outside the package's static directory.
"""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
import warnings

import numpy as np
import pytest

with warnings.catch_warnings():
    # Newer Starlette warns that its TestClient prefers httpx2; httpx is what we ship.
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient

from rangeloc import InputError, Rig, load_workspace, locate, simulate
from rangeloc.style import COLORS
from rangeloc.traits import pair_ellipse
from rangeloc.viewer import Limits, create_app
from rangeloc.viewer.app import LOOPBACK_HOSTS, STATIC_DIR
from rangeloc.viewer.server import ViewerServer, is_loopback

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

SQRT2 = math.sqrt(2.0)


@pytest.fixture(scope="module")
def square1_path(maps_dir):
    return maps_dir / "paper" / "square1.geojson"


@pytest.fixture(scope="module")
def square1(square1_path):
    return load_workspace(square1_path)


@pytest.fixture(scope="module")
def square5(maps_dir):
    return load_workspace(maps_dir / "paper" / "square5.geojson")


@pytest.fixture(scope="module")
def client(square1, square1_path):
    with TestClient(create_app(square1, square1_path)) as c:
        yield c


@pytest.fixture(scope="module")
def client5(square5):
    with TestClient(create_app(square5)) as c:
        yield c


def post(client, path, body):
    return client.post(path, json=body)


def post_raw(client, path, text, content_type="application/json"):
    return client.post(path, content=text.encode(), headers={"content-type": content_type})


def assert_json_error(r, status):
    assert r.status_code == status, (r.status_code, r.text)
    assert r.headers["content-type"].startswith("application/json")
    body = r.json()
    assert set(body) == {"error"}, body
    assert isinstance(body["error"], str) and body["error"]
    assert "Traceback" not in r.text and 'File "' not in r.text
    return body["error"]


def same_loci(api_json: dict, result) -> None:
    expected = result.to_json()
    assert api_json["format"] == "rangeloc-loci/1"
    assert api_json["query"] == expected["query"]
    assert api_json["loci"] == expected["loci"]
    for key in ("pairs", "loci", "edges"):
        assert api_json["stats"][key] == expected["stats"][key]
    assert api_json["stats"]["server_seconds"] >= 0


def pose_on_locus(locus: dict, pose, tol=1e-7) -> bool:
    x, y, th = pose
    th = th % (2 * math.pi)
    if locus["kind"] == "arc":
        lo, hi = locus["theta"]
        t = lo + (th - lo) % (2 * math.pi)
        if t > hi + 1e-9:
            return False
        c, (u, v) = np.array(locus["center"]), np.array(locus["basis"])
        p = c + math.cos(t) * u + math.sin(t) * v
        return math.hypot(p[0] - x, p[1] - y) < tol
    if abs(math.sin((th - locus["theta"]) / 2)) > 1e-7:
        return False
    if locus["kind"] == "point":
        return math.hypot(locus["position"][0] - x, locus["position"][1] - y) < tol
    a, b = np.array(locus["start"]), np.array(locus["end"])
    d = b - a
    s = min(1.0, max(0.0, float(np.dot([x, y] - a, d) / max(np.dot(d, d), 1e-300))))
    p = a + s * d
    return math.hypot(p[0] - x, p[1] - y) < tol


# ---------------------------------------------------------------------- happy paths
def test_locate_square1_matches_library(client, square1):
    r = post(client, "/api/locate", {"d1": 1, "alpha": 90, "d2": SQRT2})
    assert r.status_code == 200, r.text
    assert r.headers["cache-control"] == "no-store"
    same_loci(r.json(), locate(square1, Rig.rotating(math.pi / 2), [1.0, SQRT2]))
    assert len(r.json()["loci"]) > 0


def test_single_reading_gives_the_library_areas(client5, square5):
    """d1 alone (or one beam) is a single reading: its areas, as the library gives them."""
    expected = locate(square5, Rig.single(), [1.5])
    for body in ({"d1": 1.5}, {"beams": [{"angle_deg": 0}], "readings": [1.5]}):
        r = post(client5, "/api/locate", body)
        assert r.status_code == 200, r.text
        same = r.json()
        assert [l["kind"] for l in same["loci"]] == ["area"] * len(expected.loci) and len(expected.loci) > 0
        assert same["loci"] == expected.to_json()["loci"]


def test_simulate_without_a_second_beam_reads_one_beam(client5, square5):
    r = post(client5, "/api/simulate", {"pose": [0.0, -1.5, 30.0]})
    assert r.status_code == 200, r.text
    assert r.json()["readings"] == pytest.approx(list(simulate(square5, Rig.single(), (0.0, -1.5, math.radians(30.0)))))


def test_headings_endpoint_rays_read_d1(client5, square5):
    r = post(client5, "/api/headings", {"position": [0.0, -1.5], "d1": 1.0})
    assert r.status_code == 200, r.text
    out = r.json()
    assert out["format"] == "rangeloc-headings/1" and len(out["headings"]) == 4
    for (lo, hi), hit in zip(out["headings"], out["hits"]):
        assert lo == hi
        assert simulate(square5, Rig.single(), (0.0, -1.5, lo))[0] == pytest.approx(1.0, abs=1e-9)
        assert math.hypot(hit[0], hit[1] + 1.5) == pytest.approx(1.0, abs=1e-9)
    assert "not in free space" in assert_json_error(post(client5, "/api/headings", {"position": [0.0, 0.0], "d1": 1.0}), 422)
    assert_json_error(post(client5, "/api/headings", {"position": [0.0, -1.5], "d1": -1.0}), 422)
    assert_json_error(post(client5, "/api/headings", {"position": [0.0], "d1": 1.0}), 422)


def test_headings_endpoint_with_noise_is_the_library_answer(client5, square5):
    from rangeloc import Noise, headings

    body = {"position": [0.0, -1.5], "d1": 1.0, "noise": {"abs": 0.05, "rel": 0.01}}
    out = post(client5, "/api/headings", body).json()
    expected = headings(square5, (0.0, -1.5), 1.0, Noise(abs=0.05, rel=0.01))
    assert np.allclose(out["headings"], expected, rtol=0, atol=0) and len(expected) > 0
    assert out["noise"] == {"abs": 0.05, "rel": 0.01, "angle": 0.0}
    for (lo, hi), hit in zip(out["headings"], out["hits"]):
        mid = 0.5 * (lo + hi)
        d = simulate(square5, Rig.single(), (0.0, -1.5, mid))[0]
        assert abs(d - 1.0) <= 0.05 + 0.01 + 1e-12 and math.hypot(hit[0], hit[1] + 1.5) == pytest.approx(d, abs=1e-12)
    assert "single reading has none" in assert_json_error(post(client5, "/api/headings", {**body, "noise": {"angle_deg": 1.0}}), 422)


def test_locate_two_sensor_rig(client5, square5):
    body = {"d1": 0.8, "alpha": 75, "d2": 1.1, "t": [0.05, -0.1]}
    r = post(client5, "/api/locate", body)
    assert r.status_code == 200, r.text
    same_loci(r.json(), locate(square5, Rig.two_sensor(math.radians(75), (0.05, -0.1)), [0.8, 1.1]))


def test_locate_beams_form_equals_flat_form(client):
    flat = post(client, "/api/locate", {"d1": 1.2, "alpha": 60, "d2": 1.5, "t": [0.1, 0.0]}).json()
    beams = post(
        client,
        "/api/locate",
        {
            "beams": [{"origin": [0, 0], "angle_deg": 0}, {"origin": [0.1, 0.0], "angle_deg": 60}],
            "readings": [1.2, 1.5],
        },
    ).json()
    radians = post(
        client,
        "/api/locate",
        {"beams": [{"angle": 0.0}, {"origin": [0.1, 0.0], "angle": math.radians(60)}], "readings": [1.2, 1.5]},
    ).json()
    assert flat["loci"] == beams["loci"] == radians["loci"]
    assert len(flat["loci"]) > 0


def test_locate_with_noise_matches_library_and_holds_the_truth(client5, square5):
    """Bounded noise through the API: the library's regions, and the true pose in a cell."""
    from rangeloc.noise import Noise

    rig = Rig.rotating(math.radians(90))
    pose = (0.4, -1.35, math.radians(30))
    d = simulate(square5, rig, pose)
    body = {"d1": float(d[0]), "alpha": 90, "d2": float(d[1]), "noise": {"abs": 0.01, "rel": 0.005, "angle_deg": 0.5}}
    r = post(client5, "/api/locate", body)
    assert r.status_code == 200, r.text
    got = r.json()
    assert got["query"]["noise"] == {"abs": 0.01, "rel": 0.005, "angle": pytest.approx(math.radians(0.5))}
    want = locate(square5, rig, d, noise=Noise(abs=0.01, rel=0.005, angle=math.radians(0.5))).to_json()
    assert [L["cells"] for L in got["loci"]] == [L["cells"] for L in want["loci"]]
    assert {L["kind"] for L in got["loci"]} == {"region"}

    def holds(cell, x, y, th):
        a, b = cell["theta"]
        if a + (th - a) % (2 * math.pi) > b + 1e-12:
            return False
        from shapely.geometry import Point, Polygon

        return Polygon(cell["polygon"]).covers(Point(x, y))

    assert any(holds(c, *pose) for L in got["loci"] for c in L["cells"])
    # All-zero bounds are exact readings: curves, as without the field.
    exact = post(client5, "/api/locate", {**body, "noise": {"abs": 0.0}}).json()
    assert {L["kind"] for L in exact["loci"]} <= {"arc", "segment"} and exact["query"].get("noise") is None


def test_locate_empty_answer_is_fine(client):
    # Opposite rays 6 m end to end: longer than the 5.66 m diagonal of the room.
    r = post(client, "/api/locate", {"d1": 3, "alpha": 180, "d2": 3})
    assert r.status_code == 200
    assert r.json()["loci"] == []


def test_simulate_matches_library_and_lies_on_a_locus(client5, square5):
    rig = Rig.rotating(math.radians(90))
    pose = (1.29, -1.34, math.radians(30))
    r = post(client5, "/api/simulate", {"alpha": 90, "pose": [1.29, -1.34, 30]})
    assert r.status_code == 200, r.text
    out = r.json()
    assert out["format"] == "rangeloc-simulate/1"
    expected = simulate(square5, rig, pose)
    np.testing.assert_allclose(out["readings"], expected, rtol=0, atol=1e-12)
    assert len(out["rays"]) == 2
    for ray, d in zip(out["rays"], out["readings"]):
        assert math.dist(ray["origin"], ray["hit"]) == pytest.approx(d, abs=1e-12)
    # The hit points are on walls.
    dist_to_walls = [min(_point_segment(h["hit"], a, b) for a, b in zip(square5.a, square5.b)) for h in out["rays"]]
    assert max(dist_to_walls) < 1e-9
    # Its readings locate it.
    loc = post(client5, "/api/locate", {"alpha": 90, "d1": out["readings"][0], "d2": out["readings"][1]}).json()
    assert any(pose_on_locus(l, pose) for l in loc["loci"])


def _point_segment(p, a, b):
    p, a, b = (np.asarray(v, dtype=float) for v in (p, a, b))
    d = b - a
    s = min(1.0, max(0.0, float(np.dot(p - a, d) / np.dot(d, d))))
    return float(np.hypot(*(a + s * d - p)))


def test_simulate_two_sensor_and_three_beams(client5, square5):
    body = {"alpha": 70, "t": [0.05, 0.02], "alpha2": 80, "pose": [0.3, 1.3, -40]}
    r = post(client5, "/api/simulate", body)
    assert r.status_code == 200, r.text
    rig = Rig.from_beams([((0, 0), 0), ((0.05, 0.02), math.radians(70)), ((0.05, 0.02), math.radians(150))])
    np.testing.assert_allclose(r.json()["readings"], simulate(square5, rig, (0.3, 1.3, math.radians(-40))), atol=1e-12)
    assert r.json()["rays"][1]["origin"] == r.json()["rays"][2]["origin"]


def test_three_readings_follow_the_core(client5, square5):
    """Passes before three-reading support lands (422 with the core's message) and after (same loci)."""
    alpha, alpha2 = math.radians(70), math.radians(100)
    rig = Rig.from_beams([((0.0, 0.0), 0.0), ((0.0, 0.0), alpha), ((0.0, 0.0), alpha + alpha2)])
    pose = (0.31, 1.27, math.radians(-35))
    d = simulate(square5, rig, pose)
    body = {"alpha": 70, "alpha2": 100, "d1": d[0], "d2": d[1], "d3": d[2]}
    r = post(client5, "/api/locate", body)
    try:
        expected = locate(square5, rig, list(d))
    except InputError as exc:
        assert assert_json_error(r, 422) == str(exc)
        return
    assert r.status_code == 200, r.text
    same_loci(r.json(), expected)
    kinds = {l["kind"] for l in r.json()["loci"]}
    assert "point" in kinds
    assert any(pose_on_locus(l, pose, tol=1e-6) for l in r.json()["loci"])
    # The general beams form gives the same answer.
    beams = {
        "beams": [{"angle_deg": 0}, {"angle_deg": 70}, {"angle_deg": 170}],
        "readings": list(map(float, d)),
    }
    assert post(client5, "/api/locate", beams).json()["loci"] == r.json()["loci"]


def test_map_endpoint(client, square1):
    r = client.get("/api/map")
    assert r.status_code == 200
    m = r.json()
    assert m["name"] == "square1.geojson"
    assert m["geojson"] == square1.to_geojson()
    assert m["edges"] == square1.n_edges == len(m["segments"])
    assert m["bounds"] == [-2.0, -2.0, 2.0, 2.0]
    assert m["scale"] == pytest.approx(4 * SQRT2)
    assert m["limits"]["max_beams"] == 16
    assert square1.contains(m["start"][:2])
    # The map file's location is not given away.
    assert "/work" not in r.text and "shared" not in r.text


def test_style_is_the_shared_scheme(client):
    assert client.get("/api/style").json() == {"colors": COLORS}


def _on_line(point, direction) -> float:
    return abs(direction[0] * point[1] - direction[1] * point[0])


@pytest.mark.parametrize("wall", [{"m2": 1.0}, {"wall_angle_deg": 90}, {"wall_angle_deg": 130}, {"m2": -0.4}])
@pytest.mark.parametrize("t", [None, [0.1, -0.05]])
def test_local_view_ellipses(client, wall, t):
    body = {"d1": 1.0, "alpha": 70, "d2": 1.4, **wall}
    if t is not None:
        body["t"] = t
    r = post(client, "/api/local", body)
    assert r.status_code == 200, r.text
    out = r.json()
    assert out["format"] == "rangeloc-local/1"
    beta = math.atan(wall["m2"]) if "m2" in wall else math.radians(wall["wall_angle_deg"])
    dirs = [(1.0, 0.0), (math.cos(beta), math.sin(beta))]
    assert [e["sense"] for e in out["ellipses"]] == ["actual", "mirror"]
    alpha = math.radians(70)
    for e in out["ellipses"]:
        sense = 1 if e["sense"] == "actual" else -1
        assert e["beams"][1]["angle"] == pytest.approx(sense * alpha)
        c, (u, v) = np.array(e["center"]), np.array(e["basis"])
        A, B, C, D, E, F = e["conic"]
        for th in np.linspace(0, 2 * math.pi, 13):
            p = c + math.cos(th) * u + math.sin(th) * v
            # Both hits of this sense's rig are on their walls ...
            for beam, direction in zip(e["beams"], dirs):
                ct, st = math.cos(th), math.sin(th)
                o = p + [ct * beam["origin"][0] - st * beam["origin"][1], st * beam["origin"][0] + ct * beam["origin"][1]]
                hit = o + beam["reading"] * np.array([math.cos(th + beam["angle"]), math.sin(th + beam["angle"])])
                assert _on_line(hit, direction) < 1e-9
            # ... the point is on its conic and on the quartic.
            x, y = p
            assert abs(A * x * x + B * x * y + C * y * y + D * x + E * y + F) < 1e-9
            assert abs(sum(k * x**i * y**j for i, j, k in out["quartic"])) < 1e-9
    # Cross-check the actual sense with the core's pair_ellipse.
    tx, ty = t or (0.0, 0.0)
    g2 = np.array([tx, ty]) + 1.4 * np.array([math.cos(alpha), math.sin(alpha)])
    n2 = np.array([[-math.sin(beta), math.cos(beta)]])
    c, u, v = pair_ellipse(np.array([[0.0, 1.0]]), [0.0], n2, [0.0], np.array([1.0, 0.0]), g2)
    np.testing.assert_allclose(out["ellipses"][0]["basis"], np.stack([u[0], v[0]]), atol=1e-12)


def test_local_view_uses_rangeloc_local_when_present(client):
    local = pytest.importorskip("rangeloc.local")
    out = post(client, "/api/local", {"d1": 1.0, "alpha": 90, "d2": 1.0, "wall_angle_deg": 90}).json()
    view = local.local_view(math.pi / 2, 1.0, 1.0, angle=math.pi / 2)
    assert out["source"] == "rangeloc.local"
    np.testing.assert_allclose(out["ellipses"][0]["conic"], view.actual.conic, atol=1e-12)
    np.testing.assert_allclose(out["ellipses"][1]["conic"], view.mirrored.conic, atol=1e-12)


def test_geojson_endpoint_or_client_side(client, square1):
    r = post(client, "/api/geojson", {"d1": 1, "alpha": 90, "d2": SQRT2})
    if not client.get("/api/map").json()["features"]["geojson_export"]:
        assert_json_error(r, 404)
        return
    assert r.status_code == 200
    from rangeloc.io.export import result_to_geojson

    expected = result_to_geojson(locate(square1, Rig.rotating(math.pi / 2), [1.0, SQRT2]))
    assert r.json() == json.loads(json.dumps(expected))
    assert_json_error(post(client, "/api/geojson", {"d1": -1, "alpha": 90, "d2": 1}), 422)


def test_page_and_static_files(client):
    r = client.get("/")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    assert "default-src 'self'" in r.headers["content-security-policy"]
    for name, ctype in (("app.js", "javascript"), ("style.css", "text/css"), ("index.html", "text/html")):
        r = client.get(f"/static/{name}")
        assert r.status_code == 200 and ctype in r.headers["content-type"], name
        assert r.headers["x-content-type-options"] == "nosniff"


def test_page_has_no_external_references():
    import re

    for f in STATIC_DIR.iterdir():
        text = f.read_text(encoding="utf-8")
        urls = set(re.findall(r"(?:https?:)?//[\w.-]+\.[a-z]{2,}[^\s'\"<>)]*", text))
        assert urls <= {"http://www.w3.org/2000/svg"}, (f.name, urls)


# ---------------------------------------------------------------------- validation
LOCATE_BAD = {
    "missing d1": {"alpha": 90, "d2": 1},
    "missing d2": {"alpha": 90, "d1": 1},
    "missing alpha": {"d1": 1, "d2": 1},
    "empty object": {},
    "string reading": {"d1": "1", "alpha": 90, "d2": 1},
    "bool reading": {"d1": True, "alpha": 90, "d2": 1},
    "null reading": {"d1": None, "alpha": 90, "d2": 1},
    "list reading": {"d1": [1], "alpha": 90, "d2": 1},
    "string angle": {"d1": 1, "alpha": "90", "d2": 1},
    "object angle": {"d1": 1, "alpha": {"deg": 90}, "d2": 1},
    "zero reading": {"d1": 0, "alpha": 90, "d2": 1},
    "negative reading": {"d1": 1, "alpha": 90, "d2": -1},
    "negative d3": {"d1": 1, "alpha": 90, "d2": 1, "alpha2": 90, "d3": -0.5},
    "reading too long": {"d1": 1, "alpha": 90, "d2": 1e6},
    "huge angle": {"d1": 1, "alpha": 1e7, "d2": 1},
    "t one number": {"d1": 1, "alpha": 90, "d2": 1, "t": [0.1]},
    "t three numbers": {"d1": 1, "alpha": 90, "d2": 1, "t": [0.1, 0.2, 0.3]},
    "t string": {"d1": 1, "alpha": 90, "d2": 1, "t": "0.1,0.2"},
    "t string entry": {"d1": 1, "alpha": 90, "d2": 1, "t": [0.1, "x"]},
    "t too long": {"d1": 1, "alpha": 90, "d2": 1, "t": [1e5, 0]},
    "alpha2 without d3": {"d1": 1, "alpha": 90, "d2": 1, "alpha2": 90},
    "d3 without alpha2": {"d1": 1, "alpha": 90, "d2": 1, "d3": 1},
    "unknown field": {"d1": 1, "alpha": 90, "d2": 1, "alpa": 3},
    "same ray": {"d1": 1, "alpha": 0, "d2": 1},
    "same ray full turn": {"d1": 1, "alpha": 360, "d2": 1},
    "beams and alpha": {"alpha": 90, "beams": [{"angle_deg": 0}, {"angle_deg": 90}], "readings": [1, 1]},
    "beams and d1": {"beams": [{"angle_deg": 0}, {"angle_deg": 90}], "readings": [1, 1], "d1": 1},
    "beams without readings": {"beams": [{"angle_deg": 0}, {"angle_deg": 90}]},
    "readings without beams": {"alpha": 90, "readings": [1, 1]},
    "readings count": {"beams": [{"angle_deg": 0}, {"angle_deg": 90}], "readings": [1, 1, 1]},
    "negative in readings": {"beams": [{"angle_deg": 0}, {"angle_deg": 90}], "readings": [1, -1]},
    "beam without angle": {"beams": [{"angle_deg": 0}, {"origin": [0, 0]}], "readings": [1, 1]},
    "beam two angles": {"beams": [{"angle_deg": 0}, {"angle_deg": 9, "angle": 0.1}], "readings": [1, 1]},
    "beam origin short": {"beams": [{"angle_deg": 0}, {"origin": [0], "angle_deg": 9}], "readings": [1, 1]},
    "beams not a list": {"beams": {"angle_deg": 0}, "readings": [1]},
    "one beam two readings": {"beams": [{"angle_deg": 0}], "readings": [1, 2]},
    "t without alpha": {"d1": 1, "t": [0.1, 0.0]},
    "d3 without alpha": {"d1": 1, "d3": 1},
    "beam 1 off the origin": {"beams": [{"origin": [0.1, 0], "angle_deg": 0}, {"angle_deg": 90}], "readings": [1, 1]},
    "beam 1 turned": {"beams": [{"angle_deg": 10}, {"angle_deg": 90}], "readings": [1, 1]},
    "too many beams": {"beams": [{"angle_deg": 0}] + [{"angle_deg": k} for k in range(1, 17)], "readings": [1.0] * 17},
    "absurdly many beams": {"beams": [{"angle_deg": k * 0.001} for k in range(300)], "readings": [1.0] * 300},
    "negative noise": {"d1": 1, "alpha": 90, "d2": 1, "noise": {"abs": -0.01}},
    "relative noise 1": {"d1": 1, "alpha": 90, "d2": 1, "noise": {"rel": 1.0}},
    "angle noise 90": {"d1": 1, "alpha": 90, "d2": 1, "noise": {"angle_deg": 90}},
    "noise string": {"d1": 1, "alpha": 90, "d2": 1, "noise": {"abs": "0.01"}},
    "noise unknown field": {"d1": 1, "alpha": 90, "d2": 1, "noise": {"abs": 0.01, "sigma": 0.01}},
    "noise not an object": {"d1": 1, "alpha": 90, "d2": 1, "noise": 0.01},
}


@pytest.mark.parametrize("case", sorted(LOCATE_BAD))
def test_locate_rejects(client, case):
    msg = assert_json_error(post(client, "/api/locate", LOCATE_BAD[case]), 422)
    assert len(msg) < 600


def test_locate_error_messages_name_the_problem(client):
    assert "d1" in assert_json_error(post(client, "/api/locate", LOCATE_BAD["missing d1"]), 422)
    assert "greater than 0" in assert_json_error(post(client, "/api/locate", LOCATE_BAD["negative reading"]), 422)
    assert "at most 16 beams" in assert_json_error(post(client, "/api/locate", LOCATE_BAD["too many beams"]), 422)
    assert "map's size" in assert_json_error(post(client, "/api/locate", LOCATE_BAD["reading too long"]), 422)
    assert "alpa" in assert_json_error(post(client, "/api/locate", LOCATE_BAD["unknown field"]), 422)


@pytest.mark.parametrize("value", ["NaN", "Infinity", "-Infinity", "1e400", "-1e400"])
@pytest.mark.parametrize("field", ["d1", "d2", "alpha"])
def test_non_finite_numbers(client, field, value):
    fields = {"d1": "1", "alpha": "90", "d2": "1.4"}
    fields[field] = value
    text = "{" + ", ".join(f'"{k}": {v}' for k, v in fields.items()) + "}"
    assert "finite" in assert_json_error(post_raw(client, "/api/locate", text), 422)


@pytest.mark.parametrize("value", ["NaN", "Infinity"])
def test_non_finite_in_lists(client, value):
    assert_json_error(post_raw(client, "/api/locate", f'{{"d1": 1, "alpha": 90, "d2": 1, "t": [0, {value}]}}'), 422)
    assert_json_error(post_raw(client, "/api/simulate", f'{{"alpha": 90, "pose": [0, {value}, 0]}}'), 422)
    text = f'{{"beams": [{{"angle_deg": 0}}, {{"angle_deg": {value}}}], "readings": [1, 1]}}'
    assert_json_error(post_raw(client, "/api/locate", text), 422)


@pytest.mark.parametrize(
    "text",
    ['{"d1": 1, "alpha": 90,', "not json", "[1, 2, 3]", '"a string"', "null", "", "{'d1': 1}", '{"d1": 1}{"d2": 2}'],
)
def test_malformed_bodies(client, text):
    assert_json_error(post_raw(client, "/api/locate", text), 422)


@pytest.mark.parametrize("ctype", ["text/plain", "application/x-www-form-urlencoded", "multipart/form-data", ""])
def test_bodies_must_be_json(client, ctype):
    r = client.post("/api/locate", content=b'{"d1": 1, "alpha": 90, "d2": 1}', headers={"content-type": ctype})
    assert_json_error(r, 415)


SIMULATE_BAD = {
    "no pose": {"alpha": 90},
    "short pose": {"alpha": 90, "pose": [0, 0]},
    "long pose": {"alpha": 90, "pose": [0, 0, 0, 0]},
    "string pose": {"alpha": 90, "pose": ["0", 0, 0]},
    "pose outside": {"alpha": 90, "pose": [5, 5, 0]},
    "pose on a wall": {"alpha": 90, "pose": [2, 0, 0]},
    "t without alpha": {"t": [0.1, 0.0], "pose": [0, 0, 0]},
    "readings given": {"alpha": 90, "pose": [0, 0, 0], "d1": 1},
    "huge heading": {"alpha": 90, "pose": [0, 0, 1e9]},
    "too many beams": {"beams": [{"angle_deg": k} for k in range(17)], "pose": [0, 0, 0]},
}


@pytest.mark.parametrize("case", sorted(SIMULATE_BAD))
def test_simulate_rejects(client, case):
    assert_json_error(post(client, "/api/simulate", SIMULATE_BAD[case]), 422)


def test_simulate_outside_says_so(client):
    assert "free space" in assert_json_error(post(client, "/api/simulate", SIMULATE_BAD["pose outside"]), 422)


LOCAL_BAD = {
    "no wall": {"d1": 1, "alpha": 90, "d2": 1},
    "both walls": {"d1": 1, "alpha": 90, "d2": 1, "m2": 1, "wall_angle_deg": 45},
    "parallel m2": {"d1": 1, "alpha": 90, "d2": 1, "m2": 0},
    "parallel angle": {"d1": 1, "alpha": 90, "d2": 1, "wall_angle_deg": 180},
    "negative d2": {"d1": 1, "alpha": 90, "d2": -1, "m2": 1},
    "string m2": {"d1": 1, "alpha": 90, "d2": 1, "m2": "1"},
    "missing d1": {"alpha": 90, "d2": 1, "m2": 1},
    "same ray": {"d1": 1, "alpha": 0, "d2": 1, "m2": 1},
    "reading too long": {"d1": 1e6, "alpha": 90, "d2": 1, "m2": 1},
    "t too long": {"d1": 1, "alpha": 90, "d2": 1, "m2": 1, "t": [1e6, 0]},
}


@pytest.mark.parametrize("case", sorted(LOCAL_BAD))
def test_local_rejects(client, case):
    assert_json_error(post(client, "/api/local", LOCAL_BAD[case]), 422)


def test_non_finite_local(client):
    assert_json_error(post_raw(client, "/api/local", '{"d1": 1, "alpha": 90, "d2": 1, "m2": Infinity}'), 422)


def test_unknown_routes_and_methods(client):
    assert_json_error(client.get("/api/locate"), 405)
    assert_json_error(client.get("/api/nothing"), 404)
    assert_json_error(post(client, "/api/nothing", {}), 404)
    assert_json_error(client.get("/nothing"), 404)
    assert_json_error(client.delete("/api/map"), 405)


# ---------------------------------------------------------------------- limits
def test_oversized_body_is_refused(client):
    body = {"d1": 1, "alpha": 90, "d2": 1, "pad": "x" * 17000}
    assert "limit" in assert_json_error(post(client, "/api/locate", body), 413)


def test_oversized_body_without_content_length(client):
    def chunks():  # a generator body goes out chunked, with no Content-Length
        yield b'{"d1": 1, "alpha": 90, "d2": 1, "pad": "'
        for _ in range(40):
            yield b"x" * 1000
        yield b'"}'

    r = client.post("/api/locate", content=chunks(), headers={"content-type": "application/json"})
    assert_json_error(r, 413)


def test_body_just_under_the_limit_is_read(client):
    body = {"d1": 1, "alpha": 90, "d2": 1, "pad": "x" * 15000}
    # Within the size limit, so it reaches validation (and fails there on the unknown field).
    assert "pad" in assert_json_error(post(client, "/api/locate", body), 422)


def test_beam_limit_is_configurable(square1):
    with TestClient(create_app(square1, limits=Limits(max_beams=3))) as c:
        body = {"beams": [{"angle_deg": k * 40} for k in range(4)], "readings": [1, 1, 1, 1]}
        assert "at most 3 beams" in assert_json_error(post(c, "/api/locate", body), 422)


@pytest.fixture(scope="module")
def checkpoint(maps_dir):
    return load_workspace(maps_dir / "fdml" / "checkpoint.json")


def test_slow_queries_time_out_and_bound_the_queue(checkpoint, monkeypatch):
    import threading

    import rangeloc.viewer.app as viewer_app

    # A query that runs until the test lets it go (whatever the solver's speed and the
    # machine's load): far over a 5 ms limit, and still running when the next one comes.
    real_locate = viewer_app.locate
    release = threading.Event()

    def slow_locate(*args, **kwargs):
        release.wait(30)
        return real_locate(*args, **kwargs)

    monkeypatch.setattr(viewer_app, "locate", slow_locate)
    limits = Limits(timeout_s=0.005, workers=1, max_pending=1)
    with TestClient(create_app(checkpoint, limits=limits)) as c:
        try:
            body = {"d1": 3.0, "alpha": 90, "d2": 4.5}
            assert "longer than" in assert_json_error(post(c, "/api/locate", body), 504)
            # The timed-out query still runs (threads cannot be killed): no room for another.
            assert "busy" in assert_json_error(post(c, "/api/locate", body), 503)
        finally:
            release.set()
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            status = post(c, "/api/simulate", {"alpha": 90, "pose": [0, 0, 0]}).status_code
            if status != 503:
                break
            time.sleep(0.05)
        assert status in (200, 422)  # the queue drained


def test_internal_errors_are_500_json_without_details(square1, monkeypatch):
    import rangeloc.viewer.app as viewer_app

    def boom(*args, **kwargs):
        raise RuntimeError("secret detail /etc/shadow")

    monkeypatch.setattr(viewer_app, "locate", boom)
    with TestClient(create_app(square1), raise_server_exceptions=False) as c:
        r = post(c, "/api/locate", {"d1": 1, "alpha": 90, "d2": 1})
        assert assert_json_error(r, 500) == "internal server error"
        assert "secret" not in r.text


def test_host_header_is_checked_when_asked(square1):
    with TestClient(create_app(square1, allowed_hosts=LOOPBACK_HOSTS), base_url="http://127.0.0.1:8765") as c:
        assert c.get("/api/map").status_code == 200
        assert c.get("/api/map", headers={"host": "localhost:8765"}).status_code == 200
        assert c.get("/api/map", headers={"host": "[::1]:8765"}).status_code == 200
        assert_json_error(c.get("/api/map", headers={"host": "evil.example:8765"}), 400)
        assert_json_error(c.get("/", headers={"host": "127.0.0.1.evil.example"}), 400)


# ---------------------------------------------------------------------- path traversal
TRAVERSALS = [
    "/static/../../etc/passwd",
    "/static/%2e%2e/%2e%2e/%2e%2e/%2e%2e/etc/passwd",
    "/static/..%2f..%2f..%2f..%2fetc%2fpasswd",
    "/static/%2e%2e%2f%2e%2e%2fapp.py",
    "/static/%252e%252e/app.py",
    "/static/..%5c..%5capp.py",
    "/static//etc/passwd",
    "/static/%2Fetc%2Fpasswd",
    "/static/../app.py",
    "/static/%2e%2e/app.py",
    "/static/%2e%2e/__init__.py",
    "/%2e%2e/%2e%2e/etc/passwd",
    "/api/map/../../etc/passwd",
    "/static/.",
    "/static/",
]


@pytest.mark.parametrize("path", TRAVERSALS)
def test_no_path_reaches_the_file_system(client, path):
    r = client.get(path)
    assert r.status_code in (400, 404), (path, r.status_code)
    assert "root:" not in r.text and "import" not in r.text


@pytest.fixture(scope="module")
def live_server(square1):
    server = ViewerServer(create_app(square1, allowed_hosts=LOOPBACK_HOSTS), "127.0.0.1", 0).start()
    yield server
    server.stop()


def _raw_get(port: int, target: str) -> tuple[int, bytes]:
    """Send a request line byte for byte (HTTP clients normalise dot segments away)."""
    with socket.create_connection(("127.0.0.1", port), timeout=5) as s:
        s.sendall(f"GET {target} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n\r\n".encode())
        data = b""
        while chunk := s.recv(65536):
            data += chunk
    status = int(data.split(b" ", 2)[1])
    return status, data


@pytest.mark.parametrize("path", TRAVERSALS)
def test_raw_traversal_on_a_real_server(live_server, path):
    status, data = _raw_get(live_server.port, path)
    assert status in (400, 404), (path, status)
    assert b"root:" not in data and b"import" not in data


def test_real_server_serves_the_page(live_server):
    status, data = _raw_get(live_server.port, "/static/app.js")
    assert status == 200 and b"rangeloc" in data


# ---------------------------------------------------------------------- CLI
def test_is_loopback():
    assert is_loopback("127.0.0.1") and is_loopback("localhost") and is_loopback("::1") and is_loopback("[::1]")
    assert is_loopback("127.3.2.1")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.10") and not is_loopback("example.org")


def _cli(*args, **kw):
    code = "import sys; from rangeloc.cli import main; sys.exit(main(sys.argv[1:]))"
    return subprocess.Popen(
        [sys.executable, "-c", code, *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
        **kw,
    )


def test_cli_view_serves_on_a_free_port_and_stops_on_ctrl_c(square1_path):
    proc = _cli("view", str(square1_path), "--port", "0")
    try:
        url = None
        # Generous: on a busy machine (the other test worker compiling kernels) start-up is slow.
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and url is None:
            line = proc.stdout.readline()
            if not line:
                break
            if "serving at" in line:
                url = line.split("serving at", 1)[1].split()[0]
        assert url and url.startswith("http://127.0.0.1:"), url
        port = int(url.rsplit(":", 1)[1].strip("/"))
        assert port != 0
        import httpx

        r = httpx.get(url + "api/map", timeout=10)
        assert r.status_code == 200 and r.json()["name"] == "square1.geojson"
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=15)
        assert proc.returncode == 0, err
        assert "stopped" in out
        assert "Traceback" not in err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def test_cli_view_refuses_a_remote_host_without_the_flag(square1_path):
    proc = _cli("view", str(square1_path), "--host", "0.0.0.0", "--port", "0")
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 2
    assert "--allow-remote" in err and "Traceback" not in err


def test_cli_view_bad_map(tmp_path):
    bad = tmp_path / "bad.geojson"
    bad.write_text("{not json")
    proc = _cli("view", str(bad), "--port", "0")
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 2 and "rangeloc: error:" in err and "Traceback" not in err


def test_core_does_not_import_the_viewer():
    code = (
        "import sys, rangeloc, rangeloc.solver, rangeloc.loci, rangeloc.workspace; "
        "bad = [m for m in sys.modules if m.startswith(('fastapi', 'uvicorn', 'starlette', 'rangeloc.viewer'))]; "
        "print(bad); sys.exit(1 if bad else 0)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr
