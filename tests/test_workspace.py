"""Map readers, the edge order contract and geometry validation."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rangeloc import MapError, Workspace, load_workspace
from rangeloc.io.maps import to_fdml_scene, to_paper_text


def square(x0=0.0, y0=0.0, s=1.0, ccw=True):
    r = [(x0, y0), (x0 + s, y0), (x0 + s, y0 + s), (x0, y0 + s)]
    return r if ccw else r[::-1]


def test_all_shared_maps_load(maps_dir):
    for path in sorted((maps_dir / "paper").glob("*")) + sorted((maps_dir / "fdml").glob("*")):
        if path.name == "p5_as_published.txt":
            continue
        ws = load_workspace(path)
        assert ws.n_edges >= 3


def test_paper_text_equals_geojson(maps_dir):
    for name in ("square1", "square11"):
        a = load_workspace(maps_dir / "paper" / f"{name}.txt")
        b = load_workspace(maps_dir / "paper" / f"{name}.geojson")
        assert np.allclose(a.a, b.a) and np.allclose(a.b, b.b)


def test_fdml_json_equals_poly(maps_dir):
    a = load_workspace(maps_dir / "fdml" / "checkpoint.json")
    b = load_workspace(maps_dir / "fdml" / "checkpoint.poly")
    assert np.allclose(a.a, b.a)


def test_p5_as_published_is_rejected_naming_ring_and_place(maps_dir):
    with pytest.raises(MapError) as exc:
        load_workspace(maps_dir / "paper" / "p5_as_published.txt")
    msg = str(exc.value)
    assert "p5_as_published.txt" in msg and "hole 1" in msg and "crosses the exterior ring near" in msg
    assert "\n" not in msg


def test_edge_order_contract_and_free_side():
    # Exterior clockwise, hole counter-clockwise (both "wrong"): numbering follows the file.
    shell = square(0, 0, 4, ccw=False)
    hole = square(1, 1, 1, ccw=True)
    ws = Workspace([[shell, hole], [square(10, 0, 1)]])
    assert ws.n_edges == 12
    for k in range(4):
        assert np.allclose(ws.a[k], shell[k]) and np.allclose(ws.b[k], shell[(k + 1) % 4])
        assert np.allclose(ws.a[4 + k], hole[k])
        assert np.allclose(ws.a[8 + k], square(10, 0, 1)[k])
    # Normals point into free space: a step along the normal from an edge midpoint is free.
    mid = 0.5 * (ws.a + ws.b)
    assert ws.contains(mid + 1e-6 * ws.normals).all()
    assert not ws.contains(mid - 1e-6 * ws.normals).any()
    assert ws.edge_name(5) == "polygon 0 hole 0 edge 1"


def test_geojson_closing_vertex_dropped_and_feature_collection(tmp_path):
    ring = square(0, 0, 2) + [square(0, 0, 2)[0]]
    fc = {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "properties": {}, "geometry": {"type": "Polygon", "coordinates": [ring]}},
            {"type": "Feature", "properties": {}, "geometry": {"type": "Point", "coordinates": [9, 9]}},
            {"type": "Feature", "properties": {}, "geometry": {"type": "MultiPolygon", "coordinates": [[square(5, 5, 1)], [square(8, 0, 1)]]}},
        ],
    }
    p = tmp_path / "m.geojson"
    p.write_text(json.dumps(fc))
    ws = load_workspace(p)
    assert len(ws.rings) == 3 and ws.n_edges == 12


def test_collinear_vertices_and_integer_coordinates_are_valid(tmp_path):
    ring = [[0, 0], [1, 0], [2, 0], [3, 0], [3, 1], [3, 2], [0, 2], [0, 1]]
    p = tmp_path / "m.json"
    p.write_text(json.dumps({"type": "Polygon", "coordinates": [ring]}))
    ws = load_workspace(p)
    assert ws.n_edges == 8


@pytest.mark.parametrize(
    "rings,message",
    [
        ([[(0, 0), (1, 0)]], "polygon 0 exterior ring: a ring needs at least 3 distinct vertices"),
        ([[(0, 0), (1, 0), (1, 0), (0, 1)]], "zero-length edge 1 (vertex 1 repeats vertex 2"),
        ([[(0, 0), (1, 0), (float("nan"), 1)]], "vertex 2 has a non-finite coordinate"),
        ([[(0, 0), (2, 2), (2, 0), (0, 2)]], "polygon 0 exterior ring intersects itself near (1, 1)"),
        ([square(0, 0, 4), square(5, 5, 1)], "polygon 0 hole 0 lies outside the exterior ring"),
        ([square(0, 0, 4), square(3, 1, 2)], "polygon 0 hole 0 crosses the exterior ring near"),
        ([square(0, 0, 4), square(1, 1, 1), square(1.5, 1.5, 1)], "polygon 0: holes 0 and 1 overlap near"),
        ([square(0, 0, 4), square(1, 1, 2), square(1.5, 1.5, 0.5)], "polygon 0: holes 0 and 1 overlap near"),
        ([[(0, 0), (2, 0), (1, 0), (1, 1)]], "polygon 0 exterior ring intersects itself"),
        ([[(0, 0), (1, 0), (2, 0)]], "polygon 0 exterior ring intersects itself"),
    ],
)
def test_invalid_geometry_one_line_messages(rings, message):
    with pytest.raises(MapError) as exc:
        Workspace([rings], source="bad.geojson")
    msg = str(exc.value)
    assert msg.startswith("bad.geojson: ") and message in msg and "\n" not in msg, msg


def test_overlapping_polygons_rejected():
    with pytest.raises(MapError, match="polygons 0 and 1 overlap"):
        Workspace([[square(0, 0, 2)], [square(1, 1, 2)]], source="m")


@pytest.mark.parametrize(
    "name,text,message",
    [
        ("m.txt", "4\n0 0\n1 0\n1 1\n", "unexpected end of file in the exterior ring"),
        ("m.txt", "3\n0 0\n1 x\n1 1\n", "line 3: expected 'x y' for vertex 1"),
        ("m.txt", "three\n", "line 1: expected the vertex count of the exterior ring (an integer)"),
        ("m.json", '{"type": "Polygon", "coordinates": [[[0, 0], [1, "a"], [1, 1]]]}', "vertex 1 is not an [x, y] pair"),
        ("m.json", '{"type": "LineString", "coordinates": [[0, 0], [1, 1]]}', "unsupported JSON map"),
        ("m.json", '{"type": "Polygon", ', "invalid JSON at line 1"),
        ("m.poly", "0 0\n1 0\nfoo bar\n", "line 3: expected 'x y'"),
    ],
)
def test_malformed_files(tmp_path, name, text, message):
    p = tmp_path / name
    p.write_text(text)
    with pytest.raises(MapError) as exc:
        load_workspace(p)
    assert message in str(exc.value) and str(p) in str(exc.value)


def test_missing_file(tmp_path):
    with pytest.raises(MapError, match="no such file"):
        load_workspace(tmp_path / "nope.geojson")


def test_writers_round_trip(tmp_path, maps_dir):
    ws = load_workspace(maps_dir / "paper" / "square5.geojson")
    p = tmp_path / "m.txt"
    p.write_text(to_paper_text(ws))
    again = load_workspace(p)
    assert np.allclose(again.a, ws.a)
    q = tmp_path / "m.json"
    q.write_text(json.dumps(to_fdml_scene(ws)))
    assert np.allclose(load_workspace(q).a, ws.a)
    assert np.allclose(Workspace.from_shapely(ws.geometry).geometry.area, ws.geometry.area)
