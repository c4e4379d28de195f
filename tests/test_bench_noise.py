"""The set-inversion baseline of bench/bench_noise.py (bench/sivia.py) is sound.

* The numpy interval inclusion of the first-hit distance holds the ray-cast
  distance of random rays from random points of random (x, y, theta) boxes.
* A small SIVIA run keeps the true pose, and every position that the exact
  reference (noise_reference.feasible_positions) finds feasible.
* On Codac (skipped when it is not installed): its NATURAL evaluation of the
  same function holds the ray-cast distances, a tiny regular_pave run keeps
  the true pose, and the process is left rounding to nearest (``import codac``
  switches it to upward rounding).

Codac is never imported at collection time: that alone would leave this test
process rounding upward for every test that follows.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest
import shapely

import noise_reference as NR
from rangeloc import Rig, Workspace, load_workspace, locate, simulate
from rangeloc.hazmat.raycast import first_hits
from rangeloc.noise import Noise

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
import sivia  # noqa: E402

HAVE_CODAC = importlib.util.find_spec("codac") is not None
needs_codac = pytest.mark.skipif(not HAVE_CODAC, reason="codac is not installed (pip install -e '.[bench]')")


@pytest.fixture(scope="module")
def square1(maps_dir) -> Workspace:
    return load_workspace(maps_dir / "paper" / "square1.geojson")


@pytest.fixture(scope="module")
def square5(maps_dir) -> Workspace:
    return load_workspace(maps_dir / "paper" / "square5.geojson")


def _random_boxes(rng, ws, n: int) -> np.ndarray:
    """n boxes (n, 3, 2) of sizes from 0.1 mm to 1 m (and headings up to a whole turn), anywhere over the map."""
    x0, y0, x1, y1 = ws.bounds
    c = rng.uniform([x0 - 0.2, y0 - 0.2, -7.0], [x1 + 0.2, y1 + 0.2, 13.0], (n, 3))
    size = 10.0 ** rng.uniform(-4, 0, (n, 1)) * rng.uniform(0.3, 1.0, (n, 3)) * np.array([1.0, 1.0, 2.0 * math.pi])
    return np.stack([c - size / 2, c + size / 2], axis=-1)


def _cast(ws, pts: np.ndarray) -> np.ndarray:
    dist, _ = first_hits(pts[:, :2], np.column_stack([np.cos(pts[:, 2]), np.sin(pts[:, 2])]), ws.a, ws.b)
    return dist


def test_interval_cos_sin_hold_the_point_values():
    rng = np.random.default_rng(0)
    lo = rng.uniform(-20, 20, 20000)
    # Intervals starting on (the floats nearest) multiples of pi / 2, the extrema, too.
    lo[:2000] = np.round(lo[:2000] / (0.5 * math.pi)) * 0.5 * math.pi
    hi = lo + 10.0 ** rng.uniform(-12, 1.2, 20000)
    c_lo, c_hi = sivia.icos((lo, hi))
    s_lo, s_hi = sivia.isin((lo, hi))
    for u in (0.0, 1.0, *rng.uniform(0, 1, 6)):
        t = lo + u * (hi - lo)
        assert np.all((c_lo <= np.cos(t)) & (np.cos(t) <= c_hi))
        assert np.all((s_lo <= np.sin(t)) & (np.sin(t) <= s_hi))
    # Not vacuous: no wider than the Lipschitz bound allows.
    room = np.minimum(hi - lo, 2.0) + 1e-12
    assert np.all(c_hi - c_lo <= room) and np.all(s_hi - s_lo <= room)


def test_first_hit_enclosure_holds_ray_casts(square5):
    """Random rays from random points of random boxes: the ray-cast first hit is never outside the box's enclosure."""
    ws = square5
    rng = np.random.default_rng(1)
    boxes = _random_boxes(rng, ws, 3000)
    edges = sivia.EdgeConstants.of(ws.a, ws.b)
    lo, hi = sivia.first_hit_enclosure(edges, (boxes[:, 0, 0], boxes[:, 0, 1]), (boxes[:, 1, 0], boxes[:, 1, 1]), (boxes[:, 2, 0], boxes[:, 2, 1]))
    for corners in (False, True):
        for _ in range(4):
            u = rng.integers(0, 2, (len(boxes), 3)).astype(float) if corners else rng.uniform(0, 1, (len(boxes), 3))
            pts = boxes[:, :, 0] + u * (boxes[:, :, 1] - boxes[:, :, 0])
            d = _cast(ws, pts)
            bad = (d < lo) | (d > hi)
            assert not bad.any(), f"{bad.sum()} rays outside their enclosure, e.g. box {boxes[bad][0].tolist()} point {pts[bad][0].tolist()} distance {d[bad][0]} enclosure {lo[bad][0]}, {hi[bad][0]}"
    # Not vacuous: small boxes in free space get narrow enclosures.
    small = np.max((boxes[:, :2, 1] - boxes[:, :2, 0]), axis=1) < 1e-3
    small &= (boxes[:, 2, 1] - boxes[:, 2, 0]) < 1e-3
    small &= ws.contains(boxes[:, :2, :].mean(axis=2))
    assert small.sum() > 50
    assert np.median(hi[small] - lo[small]) < 0.01


def _query(ws, rng, b: float):
    rig = Rig.rotating(float(rng.uniform(0.3, 2 * math.pi - 0.3)))
    while True:
        p = rng.uniform([-1.9, -1.9], [1.9, 1.9])
        pose = (float(p[0]), float(p[1]), float(rng.uniform(0, 2 * math.pi)))
        true_d = np.asarray(simulate(ws, rig, pose))
        if true_d.min() > 3 * b:
            break
    readings = true_d + rng.choice([-1.0, 1.0, 0.3], size=len(true_d)) * b
    return rig, np.array(pose), readings


def test_small_sivia_keeps_the_truth_and_every_feasible_position(square1):
    """Feasible positions decided exactly (noise_reference.feasible_positions), drawn over the map,
    near the feasible set (rangeloc's answer grown by 0.2 m) and densely along its rim (where a
    SIVIA test off by a centimetre would lose some), all in the SIVIA footprint."""
    ws = square1
    rng = np.random.default_rng(2)
    # (The queries draw from their own generator: the samples' draws depend on rangeloc's answer.)
    queries = np.random.default_rng(2)
    for b in (0.05, 0.02):
        rig, truth, readings = _query(ws, queries, b)
        noise = Noise(abs=b)
        paving = sivia.sivia_numpy(ws, rig, readings, noise, box=0.125)
        assert paving.contains(truth)[0], (truth, readings)
        answer = shapely.union_all(locate(ws, rig, readings, noise=noise).loci.blocks[0].polygons())
        near = answer.buffer(0.2).intersection(ws.geometry)
        rim = answer.boundary.buffer(0.03).intersection(ws.geometry)
        pts = np.concatenate([NR.sample_in(g, n, rng) for g, n in ((ws.geometry, 2000), (near, 3000), (rim, 5000))])
        feasible = NR.feasible_positions(ws, readings, noise, float(rig.angles[1]), pts)
        assert feasible.sum() > 500
        assert paving.xy_contains(pts[feasible]).all()
        # Not vacuous: boxes were thrown out (a quarter of the map at least; how much depends on
        # the query), and some of the samples near the feasible set with them.
        assert paving.xy_area() < 0.75 * ws.geometry.area
        assert not paving.xy_contains(pts).all()


def test_paving_contains_matches_a_loop_over_boxes():
    rng = np.random.default_rng(5)
    lo = rng.uniform([-1, -1, 0], [1, 1, 6], (200, 3))
    boxes = np.stack([lo, lo + rng.uniform(0.01, 0.5, (200, 3))], axis=-1)
    paving = sivia.Paving(boxes[:120], boxes[120:], 200, 0.0, 0.5, 0.5)
    poses = rng.uniform([-1.2, -1.2, -1], [1.7, 1.7, 13], (500, 3))
    # Box corners, to test closedness.
    poses[:50] = boxes[:50, :, 1]
    th = np.mod(poses[:, 2], 2 * math.pi)
    want = [bool(np.any(np.all((boxes[:, :2, 0] <= p[:2]) & (p[:2] <= boxes[:, :2, 1]), axis=1)
                        & (boxes[:, 2, 0] <= t) & (t <= boxes[:, 2, 1]))) for p, t in zip(poses, th)]
    got = paving.contains(poses)
    assert got.tolist() == want and 0 < got.sum() < len(got)


def test_union_area_of_rectangles():
    rects = np.array([[[0, 2], [0, 1]], [[1, 3], [0, 1]], [[0, 1], [2, 3]], [[0, 2], [0, 1]]], dtype=float)
    assert sivia.union_area(rects) == pytest.approx(4.0)


@pytest.fixture
def codac_process():
    """Codac imported; round-to-nearest restored afterwards whatever happens."""
    codac = sivia.import_codac()
    try:
        yield codac
    finally:
        sivia._libm.fesetround(sivia.FE_TONEAREST)


@needs_codac
def test_codac_natural_enclosure_holds_ray_casts(square1, codac_process):
    assert sivia.rounding_mode() == sivia.FE_TONEAREST
    rng = np.random.default_rng(3)
    boxes = _random_boxes(rng, square1, 150)
    misses, checks = sivia.codac_enclosure_misses(square1, [0.0, 1.0], boxes, 20, rng, "NATURAL")
    assert checks == 150 * 2 * 20 and misses == 0


@needs_codac
def test_codac_sivia_keeps_the_truth_and_rounds_to_nearest_after(square1, codac_process):
    rng = np.random.default_rng(4)
    rig, truth, readings = _query(square1, rng, 0.05)
    paving = sivia.sivia_codac(square1, rig, readings, Noise(abs=0.05), box=0.8)
    assert sivia.rounding_mode() == sivia.FE_TONEAREST
    assert paving.evaluations > 10 and paving.contains(truth)[0]
