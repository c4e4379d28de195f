"""Agreement of ``locate`` with the independent brute-force reference (tests/reference.py).

For every query:
(a) every reference pose lies within 1e-6 m of a returned locus at the same
    heading (1e-9 rad of slack at interval ends);
(b) every returned locus, sampled at 20 interior poses, reproduces both
    readings (1e-9 relative, by our own ray casting), with beam origins in
    free space and hits on the edges the locus claims;
(c) the reference itself is not vacuous: every arc longer than 40 grid steps
    carries reference poses.
"""

from __future__ import annotations

import math
import zlib

import numpy as np
import pytest

from rangeloc import Rig, Workspace, load_workspace, locate, simulate

from conftest import MAPS
from reference import Edges, check_agreement, sweep
from strategies import random_free_pose

SQRT2 = math.sqrt(2.0)
DEG = math.pi / 180.0

# ----------------------------------------------------------------------
# the paper's Figure 1
FIGURE1 = [
    ("square1", 1.0, 1.0, 90.0),
    ("square1", 1.0, SQRT2, 90.0),
    ("square1", 1.0, SQRT2, 45.0),
    ("square1", 1.0, SQRT2, 180.0),
    ("square5", 1.0, SQRT2, 45.0),
]


def _load(name: str) -> Workspace:
    if name in CONSTRUCTED:
        return CONSTRUCTED[name]()
    for sub in ("paper", "fdml"):
        for ext in (".geojson", ".json"):
            p = MAPS / sub / (name + ext)
            if p.exists():
                return load_workspace(p)
    raise FileNotFoundError(name)


def _assert_ok(ws, rig, readings, n_theta):
    res = locate(ws, rig, readings)
    ref = sweep(ws, rig, readings, n_theta=n_theta)
    problems = check_agreement(ws, rig, readings, res.loci, ref)
    assert not problems, "\n".join(problems[:10])
    return res, ref


@pytest.mark.parametrize("name,d1,d2,alpha_deg", FIGURE1, ids=[f"panel{k + 1}" for k in range(5)])
def test_figure1(name, d1, d2, alpha_deg):
    ws = _load(name)
    rig = Rig.rotating(alpha_deg * DEG)
    res, ref = _assert_ok(ws, rig, [d1, d2], n_theta=50000 if name == "square1" else 20000)
    assert len(res.loci) > 0 and len(ref) > 1000
    kinds = {L.kind for L in res.loci}
    if alpha_deg == 90.0:
        # Adjacent (orthogonal) walls and a right angle between the beams: the
        # ellipses are flat (the basis vectors are parallel).
        arcs = [L for L in res.loci if L.kind == "arc"]
        assert arcs and all(abs(L.basis[0][0] * L.basis[1][1] - L.basis[0][1] * L.basis[1][0]) < 1e-9 for L in arcs)
    if alpha_deg == 180.0:
        # Opposite beams in a square: opposite walls only when the beams are
        # perpendicular to them; d1 + d2 < 4 so that never fits -- arcs only.
        assert kinds == {"arc"}


# ----------------------------------------------------------------------
# maps built here: holes, non-convex, several polygons
def _l_with_hole() -> Workspace:
    return Workspace(
        [[[(0, 0), (4, 0), (4, 1.5), (1.5, 1.5), (1.5, 4), (0, 4)], [(0.4, 0.4), (0.9, 0.4), (0.9, 0.9), (0.4, 0.9)]]],
        source="L-with-hole",
    )


def _comb() -> Workspace:
    outer = [(0, 0), (5, 0), (5, 3), (4, 3), (4, 1), (3, 1), (3, 3), (2, 3), (2, 1), (1, 1), (1, 3), (0, 3)]
    return Workspace([[outer, [(0.3, 0.3), (0.7, 0.5), (0.35, 0.7)]]], source="comb")


def _two_rooms() -> Workspace:
    a = [(0, 0), (2, 0), (2, 2), (0, 2)]
    b = [(2.5, 0), (4.5, 0.5), (4, 2.5), (2.5, 2)]
    return Workspace([[a], [b, [(3.2, 0.8), (3.6, 0.8), (3.6, 1.2), (3.2, 1.2)]]], source="two-rooms")


def _far_rotated() -> Workspace:
    """square5's obstacles, rotated by 0.7 rad and moved 1e4 m away."""
    ws = load_workspace(MAPS / "paper" / "square5.geojson")
    c, s = math.cos(0.7), math.sin(0.7)
    R = np.array([[c, -s], [s, c]])
    rings = [[np.asarray(r) @ R.T + [1.0e4, -3.0e3] for r in poly] for poly in ws.rings]
    return Workspace(rings, source="square5-far")


CONSTRUCTED = {"L_hole": _l_with_hole, "comb": _comb, "two_rooms": _two_rooms, "square5_far": _far_rotated}

OTHER_MAPS = [f"scene0{k}" for k in range(1, 9)] + ["09_symetric", "square11", "L_hole", "comb", "two_rooms", "square5_far"]


def _rigs(size: float):
    t = (0.04 * size, -0.025 * size)
    return {
        "rot90": Rig.rotating(90 * DEG),
        "rot-60": Rig.rotating(-60 * DEG),
        "rot400": Rig.rotating(400 * DEG),
        "two180": Rig.two_sensor(180 * DEG, t),
        "two-30": Rig.two_sensor(-30 * DEG, (-t[1], 2 * t[0])),
        "two450": Rig.two_sensor(450 * DEG, t),
        "two0": Rig.two_sensor(0.0, (0.0, 0.05 * size)),  # parallel beams side by side
    }


RIG_NAMES = list(_rigs(1.0))
# Three rigs per map, rotating through the list so that every rig meets several maps.
CASES = [(name, RIG_NAMES[(3 * m + k) % len(RIG_NAMES)]) for m, name in enumerate(OTHER_MAPS) for k in range(3)]


@pytest.mark.parametrize("name,rig_name", CASES, ids=[f"{n}-{r}" for n, r in CASES])
def test_other_maps(name, rig_name):
    ws = _load(name)
    rig = _rigs(ws.scale)[rig_name]
    rng = np.random.default_rng(zlib.crc32(f"{name}/{rig_name}".encode()))
    pose = random_free_pose(ws, rig, rng)
    assert pose is not None
    d = simulate(ws, rig, pose)
    n_theta = 20000 if ws.n_edges > 12 else 30000
    res, ref = _assert_ok(ws, rig, d, n_theta)
    assert len(res.loci) > 0


@pytest.mark.parametrize("name", ["square11", "scene08", "L_hole", "two_rooms"])
@pytest.mark.parametrize("alpha_deg", [45.0, 90.0, 180.0, -135.0])
def test_paper_readings_elsewhere(name, alpha_deg):
    """The paper's readings (d1 = 1, d2 = sqrt 2) on other maps, rotating sensor."""
    ws = _load(name)
    scale = ws.scale / (4 * SQRT2)  # readings in proportion to the map
    _assert_ok(ws, Rig.rotating(alpha_deg * DEG), [scale, SQRT2 * scale], n_theta=20000)


def test_reference_is_not_vacuous():
    """The reference finds what a hand count says: in square1 with d1 = d2 = 1, alpha = 90 deg,
    the beams straddle each corner (4 flat arcs) or hit one wall (4 segments)."""
    ws = _load("square1")
    rig = Rig.rotating(90 * DEG)
    ref = sweep(ws, rig, [1.0, 1.0], n_theta=20000)
    E = Edges.of(ws)
    pairs = {tuple(p) for p in ref.pairs.tolist()}
    same_wall = {(i, i) for i in range(4)}
    assert same_wall <= pairs
    # headings of the same-wall poses: the beams point at -135/-45 deg to the bottom wall etc.
    par = ref.poses[ref.parallel]
    assert np.allclose(np.sort(np.unique(np.round(par[:, 2], 9))), np.sort(np.mod(np.array([-135, -45, 45, 135]) * DEG, 2 * math.pi)))
    assert len(E) == 4
