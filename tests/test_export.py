"""GeoJSON export of results (rangeloc.io.export)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import shapely

from conftest import MAPS
from rangeloc import Rig, load_workspace, locate, simulate
from rangeloc.io.export import MAX_ERROR, arc_samples, locus_to_feature, result_to_geojson, write_geojson
from rangeloc.loci import EllipticArc, IsolatedPose, Query, Segment


@pytest.fixture(scope="module")
def square():
    return load_workspace(MAPS / "paper" / "square1.geojson")


@pytest.fixture(scope="module")
def notched():
    return load_workspace(MAPS / "paper" / "square11.geojson")


def _dense_distance(arc: EllipticArc, line: dict, n: int = 20001) -> float:
    """Largest distance from the exact arc (densely sampled) to the exported polyline."""
    c = np.asarray(line["coordinates"], float)
    tree = shapely.STRtree(shapely.linestrings(np.stack([c[:-1], c[1:]], axis=1)))
    pts = arc.position(np.linspace(arc.theta_lo, arc.theta_hi, n))
    _, d = tree.query_nearest(shapely.points(pts), return_distance=True, all_matches=False)
    return float(d.max())


def _query():
    return Query(Rig.rotating(1.0), (1.0, 1.0))


def test_feature_collection_of_two_readings(square):
    rig = Rig.rotating(math.pi / 2)
    d = simulate(square, rig, (0.3, -0.2, 0.4))
    result = locate(square, rig, d)
    fc = result_to_geojson(result)
    assert fc["type"] == "FeatureCollection"
    assert len(fc["features"]) == len(result.loci)
    assert fc["rangeloc"]["query"] == result.query.to_json()
    json.loads(json.dumps(fc))  # plain JSON
    kinds = {f["properties"]["kind"] for f in fc["features"]}
    assert kinds == {"arc", "segment"}
    for k, (f, locus) in enumerate(zip(fc["features"], result.loci)):
        props = f["properties"]
        assert props["index"] == k and props["edges"] == list(locus.edges)
        assert props["theta_deg"] == pytest.approx([math.degrees(t) for t in props["theta"]])
        assert props["length"] == pytest.approx(locus.length)
        assert f["geometry"]["type"] == "LineString"
        if locus.kind == "arc":
            assert props["theta"] == [locus.theta_lo, locus.theta_hi]
            assert _dense_distance(locus, f["geometry"]) <= MAX_ERROR
            # The vertices are exact positions, end points included.
            c = np.array(f["geometry"]["coordinates"])
            np.testing.assert_allclose(c[0], locus.position(locus.theta_lo), atol=1e-12)
            np.testing.assert_allclose(c[-1], locus.position(locus.theta_hi), atol=1e-12)
            assert shapely.LineString(c).length == pytest.approx(locus.length, rel=1e-3)
        else:
            assert props["theta"] == [locus.theta, locus.theta]
            assert f["geometry"]["coordinates"] == [list(locus.start), list(locus.end)]


def test_point_features_for_isolated_poses(notched):
    rig = Rig.from_beams([((0.0, 0.0), 0.0), ((0.0, 0.0), 1.3), ((0.0, 0.0), 3.0)])
    d = simulate(notched, rig, (0.3, -0.2, 0.4))
    result = locate(notched, rig, d)
    fc = result_to_geojson(result)
    points = [f for f in fc["features"] if f["properties"]["kind"] == "point"]
    assert points, "three readings should isolate poses"
    for f in points:
        locus = result.loci[f["properties"]["index"]]
        assert isinstance(locus, IsolatedPose)
        assert f["geometry"] == {"type": "Point", "coordinates": list(map(float, locus.position))}
        assert f["properties"]["theta"] == [locus.theta, locus.theta] and f["properties"]["length"] == 0.0
    assert any(np.hypot(*(np.array(f["geometry"]["coordinates"]) - (0.3, -0.2))) < 1e-7 for f in points)


@pytest.mark.parametrize(
    "center, basis, lo, hi",
    [
        ((0.0, 0.0), ((1.0, 0.0), (0.0, 1.0)), 0.0, 2 * math.pi),  # unit circle, full turn
        ((5.0, -2.0), ((40.0, 3.0), (-1.0, 12.0)), 0.3, 2.9),  # large eccentric ellipse
        ((0.0, 0.0), ((0.02, 0.0), (0.0, 0.01)), 1.0, 1.2),  # tiny
        ((1.0, 1.0), ((3.0, 1.0), (6.0, 2.0)), 0.1, 6.0),  # flat: a segment traced back and forth
        ((0.0, 0.0), ((1000.0, 0.0), (0.0, 0.001)), 0.0, math.pi),  # needle: huge curvature at the tips
    ],
)
def test_arc_polyline_within_a_millimetre(center, basis, lo, hi):
    arc = EllipticArc((0, 1), lo, hi, np.array(center), np.array(basis), _query())
    f = locus_to_feature(arc)
    assert _dense_distance(arc, f["geometry"], n=100001) <= MAX_ERROR
    # And the sample count follows from the bound, not from a fixed number.
    a = float(np.linalg.svd(np.array(basis), compute_uv=False).max())
    expected = math.ceil((hi - lo) / math.sqrt(8 * MAX_ERROR / a)) + 1
    assert len(f["geometry"]["coordinates"]) == expected


def test_sample_count_adapts_to_size_and_error():
    small = EllipticArc((0, 1), 0.0, math.pi, np.zeros(2), np.eye(2) * 0.1, _query())
    big = EllipticArc((0, 1), 0.0, math.pi, np.zeros(2), np.eye(2) * 100.0, _query())
    n_small, n_big = len(arc_samples(small)), len(arc_samples(big))
    assert n_small < 30 < 300 < n_big
    assert len(arc_samples(small, 1e-6)) > 10 * n_small
    with pytest.raises(ValueError):
        arc_samples(small, 0.0)


def test_segment_feature_and_write(tmp_path):
    seg = Segment((2, 3), 0.25, np.array([0.0, 1.0]), np.array([3.0, 5.0]), _query())
    f = locus_to_feature(seg, 4)
    assert f["geometry"] == {"type": "LineString", "coordinates": [[0.0, 1.0], [3.0, 5.0]]}
    assert f["properties"] == {
        "kind": "segment",
        "edges": [2, 3],
        "index": 4,
        "theta": [0.25, 0.25],
        "theta_deg": [math.degrees(0.25)] * 2,
        "length": 5.0,
    }


def test_write_geojson(tmp_path, square):
    rig = Rig.rotating(2.0)
    result = locate(square, rig, simulate(square, rig, (0.1, 0.5, 1.0)))
    out = tmp_path / "loci.geojson"
    write_geojson(result, out)
    assert json.loads(out.read_text()) == json.loads(json.dumps(result_to_geojson(result)))
