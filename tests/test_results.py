"""Columnar results (rangeloc.loci blocks): arrays, objects and JSON built in bulk.

Every bulk path is checked against a plain per-locus construction written
here from the locus attributes (the formulas of the documented JSON format),
so that the fast paths cannot drift from the format.
"""

from __future__ import annotations

import json
import math
import pickle
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))

import results_reference as RR  # noqa: E402
from bench import office_map, random_free_pose  # noqa: E402
from conftest import MAPS  # noqa: E402
from rangeloc import Rig, load_workspace, locate, simulate  # noqa: E402
from rangeloc.hazmat import _core  # noqa: E402
from rangeloc.loci import EllipticArc, IsolatedPose, LociList, Query, Result, Segment, arc_lengths, conics  # noqa: E402


@pytest.fixture(scope="module")
def square5():
    return load_workspace(MAPS / "paper" / "square5.geojson")


@pytest.fixture(scope="module")
def notched():
    return load_workspace(MAPS / "paper" / "square11.geojson")


def _reference_conic(center, basis):
    """The implicit conic by the matrix formula: |adj(U)(x - c)|^2 = det(U)^2, A + C = 1."""
    U = np.column_stack([basis[0], basis[1]])
    adj = np.array([[U[1, 1], -U[0, 1]], [-U[1, 0], U[0, 0]]])
    Q = adj.T @ adj
    det = float(np.linalg.det(U))
    cx, cy = center
    out = np.array([Q[0, 0], 2 * Q[0, 1], Q[1, 1], -2 * (Q[0, 0] * cx + Q[0, 1] * cy), -2 * (Q[0, 1] * cx + Q[1, 1] * cy),
                    Q[0, 0] * cx * cx + 2 * Q[0, 1] * cx * cy + Q[1, 1] * cy * cy - det * det])
    return out / (out[0] + out[2])


def _reference_json(locus) -> dict:
    w = locus.query.witness(*locus.pose()).to_json()
    if locus.kind == "arc":
        return {"kind": "arc", "edges": list(locus.edges), "theta": [locus.theta_lo, locus.theta_hi], "center": list(locus.center),
                "basis": [list(r) for r in locus.basis], "conic": list(_reference_conic(locus.center, locus.basis)), "witness": w}
    if locus.kind == "segment":
        return {"kind": "segment", "edges": list(locus.edges), "theta": locus.theta, "start": list(locus.start), "end": list(locus.end), "witness": w}
    return {"kind": "point", "edges": list(locus.edges), "theta": locus.theta, "position": list(locus.position), "witness": w}


def _assert_same_json(a, b, path=""):
    if isinstance(b, dict):
        assert isinstance(a, dict) and set(a) == set(b), (path, a, b)
        for k in b:
            _assert_same_json(a[k], b[k], f"{path}.{k}")
    elif isinstance(b, list):
        assert isinstance(a, list) and len(a) == len(b), (path, a, b)
        for n, (x, y) in enumerate(zip(a, b)):
            _assert_same_json(x, y, f"{path}[{n}]")
    elif isinstance(b, float):
        assert isinstance(a, float) and a == pytest.approx(b, rel=1e-12, abs=1e-12), (path, a, b)
    else:
        assert a == b and type(a) is type(b), (path, a, b)


@pytest.mark.parametrize("rig", [Rig.rotating(math.radians(45)), Rig.two_sensor(math.radians(-60), (0.1, -0.05))], ids=["rotating", "two-sensor"])
def test_bulk_json_equals_the_per_locus_reference(square5, rig):
    d = simulate(square5, rig, (-1.5, -0.2, 0.7))
    res = locate(square5, rig, d)
    doc = res.to_json()
    assert len(doc["loci"]) == len(res.loci) > 4
    kinds = set()
    for got, locus in zip(doc["loci"], res.loci):
        kinds.add(locus.kind)
        _assert_same_json(got, _reference_json(locus))
        assert got == locus.to_json()
    assert kinds == {"arc", "segment"} or kinds == {"arc"}


def test_points_json_and_arrays(notched):
    rig = Rig.from_beams([((0.0, 0.0), 0.0), ((0.0, 0.0), 1.3), ((0.0, 0.0), 3.0)])
    res = locate(notched, rig, simulate(notched, rig, (0.3, -0.2, 0.4)))
    pts = [l for l in res.loci if l.kind == "point"]
    assert pts
    for got, locus in zip(res.to_json()["loci"], res.loci):
        _assert_same_json(got, _reference_json(locus))
    arr = res.arrays()["point"]
    assert arr["edges"].shape == (len(pts), 3) and arr["pose"].shape == (len(pts), 3)
    np.testing.assert_array_equal(arr["pose"], np.array([p.pose() for p in pts]))
    np.testing.assert_array_equal(arr["edges"], np.array([p.edges for p in pts]))


def test_arrays_match_the_locus_objects(square5):
    rig = Rig.rotating(math.radians(45))
    res = locate(square5, rig, [1.0, math.sqrt(2)])
    arr = res.arrays()
    arcs = [l for l in res.loci if l.kind == "arc"]
    segs = [l for l in res.loci if l.kind == "segment"]
    assert len(arr.get("arc", {"theta": []})["theta"]) == len(arcs)
    if arcs:
        a = arr["arc"]
        np.testing.assert_array_equal(a["theta"], [[l.theta_lo, l.theta_hi] for l in arcs])
        np.testing.assert_array_equal(a["center"], [l.center for l in arcs])
        np.testing.assert_array_equal(a["basis"], [l.basis for l in arcs])
        np.testing.assert_array_equal(a["edges"], [l.edges for l in arcs])
    if segs:
        s = arr["segment"]
        np.testing.assert_array_equal(s["theta"], [l.theta for l in segs])
        np.testing.assert_array_equal(s["start"], [l.start for l in segs])
        np.testing.assert_array_equal(s["end"], [l.end for l in segs])
    # Indexing, slicing and iteration give the same objects.
    items = list(res.loci)
    assert [res.loci[k] for k in range(len(items))] == items
    assert res.loci[-1] is items[-1] and res.loci[1:3] == items[1:3]


def test_a_plain_list_of_loci_is_a_result_too():
    q = Query(Rig.from_beams([((0, 0), 0.0), ((0, 0), 1.0), ((0, 0), 2.0)]), (1.0, 1.0, 1.0))
    q2 = Query(Rig.rotating(1.0), (1.0, 1.0))
    pts = [IsolatedPose((0, 1, 2), 0.0, np.array([0.3, 0.2]), q), IsolatedPose((1, 2, 3), 1.0, np.array([-1.2, 1.1]), q)]
    res = Result(q, pts, {})
    assert isinstance(res.loci, LociList) and list(res.loci) == pts
    assert res.arrays()["point"]["pose"].tolist() == [[0.3, 0.2, 0.0], [-1.2, 1.1, 1.0]]
    mixed = Result(q2, [EllipticArc((0, 1), 0.0, 1.0, np.zeros(2), np.eye(2), q2), Segment((2, 3), 0.5, np.zeros(2), np.ones(2), q2)], {})
    assert set(mixed.arrays()) == {"arc", "segment"}
    assert [l["kind"] for l in mixed.to_json()["loci"]] == ["arc", "segment"]


def test_vectorised_conics_and_lengths_against_plain_formulas():
    rng = np.random.default_rng(5)
    center = rng.normal(size=(50, 2)) * 10
    basis = rng.normal(size=(50, 2, 2))
    basis[:5, 1] = 0.7 * basis[:5, 0]  # flat ellipses: the double line
    got = conics(center, basis)
    for k in range(50):
        np.testing.assert_allclose(got[k], _reference_conic(center[k], basis[k]), rtol=1e-10, atol=1e-10)
    lo = rng.uniform(0, 2 * math.pi, 50)
    hi = lo + rng.uniform(0.01, 2 * math.pi, 50)
    lengths = arc_lengths(basis, lo, hi)
    for k in range(50):
        t = np.linspace(lo[k], hi[k], 200001)
        p = center[k] + np.cos(t)[:, None] * basis[k, 0] + np.sin(t)[:, None] * basis[k, 1]
        poly = float(np.hypot(*np.diff(p, axis=0).T).sum())
        assert lengths[k] == pytest.approx(poly, rel=1e-8)


@pytest.mark.parametrize("map_name,rig,pose", [
    ("square5", Rig.rotating(math.radians(45)), (-1.5, -0.2, 0.7)),
    ("square5", Rig.two_sensor(math.radians(-60), (0.1, -0.05)), (-1.5, -0.2, 0.7)),
    ("notched", Rig.from_beams([((0.0, 0.0), 0.0), ((0.0, 0.0), 1.3), ((0.0, 0.0), 3.0)]), (0.3, -0.2, 0.4)),
    ("office", Rig.rotating(1.0), (None, 0.9, 2.1)),
    ("office", Rig.two_sensor(math.radians(70), (0.2, 0.1)), (None, 0.4, 5.0)),
], ids=["square5-rotating", "square5-two-sensor", "notched-three", "office-rotating", "office-two-sensor"])
def test_bulk_paths_equal_the_former_python_path(request, map_name, rig, pose):
    """Objects, dicts and JSON text of the bulk paths, bit for bit those of the former Python code
    (tests/results_reference.py): the same fields and types, the same floats (compared through repr)."""
    if map_name == "office":
        ws = office_map(300, seed=4)
        pose = random_free_pose(ws, np.random.default_rng(int(10 * pose[1])))
    else:
        ws = request.getfixturevalue(map_name)
    res = locate(ws, rig, simulate(ws, rig, pose))
    assert len(res.loci) > 2
    ref = RR.document(res)
    # Every locus object against the fields the former loci() gave.
    items = list(res.loci)
    fields = [f for b in res.loci.blocks for f in RR.locus_fields(b)]
    assert len(items) == len(fields)
    for locus, want in zip(items, fields):
        for name, v in want.items():
            got = getattr(locus, name)
            assert type(got) is type(v), (name, got, v)
            if isinstance(v, np.ndarray):
                assert got.dtype == v.dtype and got.shape == v.shape and np.shares_memory(got, v)
                assert got.tobytes() == v.tobytes()
            elif name == "query":
                assert got is v
            else:
                assert repr(got) == repr(v) and all(type(a) is type(b) for a, b in zip(np.atleast_1d(got), np.atleast_1d(v)))
    # The document: the same dicts, the same floats (repr tells -0.0 from 0.0 and 1 from 1.0).
    doc = res.to_json()
    assert doc == ref and json.dumps(doc) == json.dumps(ref)
    assert res.dumps(indent=1) == json.dumps(ref, indent=1).encode()
    assert res.dumps() == json.dumps(ref, separators=(",", ":")).encode()
    for locus, want in zip(items, ref["loci"]):
        assert json.dumps(locus.to_json()) == json.dumps(want)


def test_block_loci_take_their_array_rows_lazily(square5):
    res = locate(square5, Rig.rotating(math.radians(45)), [1.0, math.sqrt(2)])
    block = res.loci.blocks[0]
    arc = list(res.loci)[1]
    assert np.shares_memory(arc.center, block.center) and arc.center.tolist() == block.center[1].tolist()
    arc.basis = np.eye(2)  # a field set before or after the first read stays set
    assert arc.basis.tolist() == [[1.0, 0.0], [0.0, 1.0]] and arc.center.tolist() == block.center[1].tolist()
    again = pickle.loads(pickle.dumps(arc))
    assert type(again) is type(arc) and again.edges == arc.edges and again.center.tolist() == arc.center.tolist()
    assert repr(arc).startswith("EllipticArc(edges=(") and "kind='arc'" in repr(arc)


def test_records_kernel():
    e = np.array([[1, 2], [3, 400]], dtype=np.int64)
    f = np.array([[[0.5, 1.5], [2.5, 3.5]], [[4.0, 5.0], [6.0, 7.0]]])
    w = _core.Records(2, {"t": np.array([-0.0, 1e-5])})
    out = _core.Records(2, {"kind": "arc", "edges": e, "basis": f, "theta": np.array([0.25, 0.75]), "w": [{"a": 1}, None], "x": w}).build()
    assert out == [
        {"kind": "arc", "edges": [1, 2], "basis": [[0.5, 1.5], [2.5, 3.5]], "theta": 0.25, "w": {"a": 1}, "x": {"t": -0.0}},
        {"kind": "arc", "edges": [3, 400], "basis": [[4.0, 5.0], [6.0, 7.0]], "theta": 0.75, "w": None, "x": {"t": 1e-5}},
    ]
    assert all(type(v) is int for v in out[1]["edges"]) and type(out[0]["theta"]) is float
    assert _core.Records(3, {}).build() == [{}, {}, {}]
    with pytest.raises(ValueError):
        _core.Records(2, {"a": np.zeros(3)})
    with pytest.raises(ValueError):
        _core.Records(2, {"a": [1, 2, 3]})
    with pytest.raises(ValueError):
        _core.Records(2, {"a": w, "b": _core.Records(3, {})})
    with pytest.raises(TypeError):
        _core.Records(2, {"a": np.zeros(2, dtype=np.float32)})


def test_dumps_of_noise_and_single_reading_answers_is_their_documents_text(square5):
    """Blocks without a columnar description (regions, areas) are written from their dicts: the same text."""
    from rangeloc import Noise

    rig = Rig.rotating(math.radians(45))
    d = simulate(square5, rig, (-1.5, -0.2, 0.7))
    for res in (locate(square5, rig, d, noise=Noise(abs=0.02)), locate(square5, Rig.single(), [1.3])):
        assert len(res.loci) > 0
        doc = res.to_json()
        assert res.dumps(indent=1) == json.dumps(doc, indent=1).encode()
        assert json.loads(res.dumps()) == json.loads(json.dumps(doc))
