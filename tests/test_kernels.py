"""The compiled kernels (rangeloc.hazmat: pairs, curves, roots, blocking, raycast) against plainer references.

* degree-2 root isolation against companion-matrix eigenvalues and against the
  former numpy isolation (tests/kernel_reference.py); the arcs of stage 1's
  degree-1 conditions against dense sampling;
* the midpoint blocking test, the blocked runs of (piece, edge) rows, arc
  stage 1 and the candidate pairs against the former numpy code, and the
  blocked runs and the whole blocking stage against brute force;
* end to end on generated office maps: the true pose lies on a returned locus,
  and sampled poses of every locus reproduce the readings.
"""

from __future__ import annotations

import math
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))

import kernel_reference as R  # noqa: E402
from bench import make_rig, office_map, simulated_pose  # noqa: E402

from rangeloc import Rig, Workspace, locate, simulate, solver  # noqa: E402
from rangeloc.io.maps import load_workspace  # noqa: E402
from rangeloc import tolerance as tol  # noqa: E402
from rangeloc.hazmat import blocking, curves, pairs, raycast, roots  # noqa: E402
from rangeloc.hazmat.grid import edge_grid  # noqa: E402
from rangeloc.hazmat.intervals import IntervalSet  # noqa: E402
from rangeloc.hazmat.trig import cross2  # noqa: E402
from rangeloc.loci import Query  # noqa: E402

MAPS = Path(__file__).resolve().parents[2] / "shared" / "maps"

TWO_PI = 2 * math.pi


@pytest.fixture(scope="module")
def office():
    ws = office_map(300, seed=4)
    ws.edge_tree
    return ws


def _queries(ws, n, seed, kinds=("rotating", "two-sensor")):
    rng = np.random.default_rng(seed)
    out = []
    for q in range(n):
        rig = make_rig(kinds[q % len(kinds)], rng)
        pose, readings = simulated_pose(ws, rig, rng)
        out.append((rig, readings, pose))
    return out


def _families(ws, rig, readings):
    query = Query(rig, tuple(readings))
    base = solver._base_pair(query, ws)
    arcs, segs = solver._candidates(ws, query, base, {})
    return query, base, arcs, segs


# ----------------------------------------------------------------------
# root isolation
def _random_quadratics(rng, n):
    coef = rng.normal(size=(n, 5)) * rng.uniform(0.01, 10.0, (n, 1))
    # Some near-degenerate rows: tiny degree-2 part, tiny constant, double roots.
    coef[: n // 10, 3:] *= 1e-9
    t0 = rng.uniform(0, TWO_PI, n // 10)
    # (1 - cos(t - t0))^... : a tangency at t0, plus noise
    coef[n // 10 : n // 5] = np.column_stack([np.ones(n // 10), -np.cos(t0), -np.sin(t0), np.zeros(n // 10), np.zeros(n // 10)])
    lo = rng.uniform(0, TWO_PI, n)
    hi = lo + rng.uniform(0.01, 1.0, n)
    return coef, lo, hi


def test_isolation_finds_every_simple_root_of_the_companion_matrix():
    rng = np.random.default_rng(0)
    coef, lo, hi = _random_quadratics(rng, 4000)
    ours = roots.isolate_quadratic_rows(coef, lo, hi)
    ref = R.quadratic_roots(coef)
    scale = np.abs(coef).sum(axis=1)
    checked = 0
    for r in range(len(coef)):
        k = coef[r]
        got = ours[r][np.isfinite(ours[r])]
        # Every returned value is a root (or a candidate near a tangency): |f| tiny there.
        assert np.all(np.abs(R.eval_quadratic(k[None], got[None])[0]) <= 1e-7 * scale[r]), (r, got)
        assert np.all((got >= lo[r]) & (got <= hi[r]))
        for t in ref[r][np.isfinite(ref[r])]:
            t = lo[r] + (t - lo[r]) % TWO_PI
            d = -k[1] * math.sin(t) + k[2] * math.cos(t) - 2 * k[3] * math.sin(2 * t) + 2 * k[4] * math.cos(2 * t)
            # Simple roots well inside the interval must be found (tangencies change no sign).
            if lo[r] + 1e-6 < t < hi[r] - 1e-6 and abs(d) > 1e-4 * scale[r]:
                checked += 1
                assert len(got) and np.min(np.abs(got - t)) < 1e-9, (r, t, got)
    assert checked > 500


def test_isolation_matches_the_numpy_isolation():
    rng = np.random.default_rng(1)
    coef, lo, hi = _random_quadratics(rng, 3000)
    ours = roots.isolate_quadratic_rows(coef, lo, hi)
    ref = R.isolate_quadratic_roots(coef, lo, hi)
    n = len(coef)
    for r in range(n):
        a = ref[r][np.isfinite(ref[r])]
        b = ours[r][np.isfinite(ours[r])]
        if n // 10 <= r < n // 5:
            # Double roots: candidates cluster within ~sqrt(eps) of the tangency;
            # which ones depends on rounding.  Both sides flag it, nearby.
            assert (len(a) == 0) == (len(b) == 0), (r, a, b)
            if len(a):
                assert abs(a.mean() - b.mean()) < 1e-6
            continue
        assert len(a) == len(b), (r, a, b)
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-13)


def test_pseudo_angle_is_increasing_with_the_angle():
    t = np.sort(np.random.default_rng(3).uniform(0, TWO_PI, 20000))
    t = np.concatenate([[0.0], t, [math.pi / 2, math.pi, 1.5 * math.pi]])
    t.sort()
    p = np.array([curves.pseudo_angle(math.cos(x), math.sin(x)) for x in t])
    assert p[0] == 0.0 and np.all(np.diff(p) >= 0) and p[-1] < 4.0
    # The derivative lies in [1/2, 1]: pseudo lengths bound angle lengths.
    dp, dt = np.diff(p), np.diff(t)
    ok = dt > 1e-9
    assert np.all(dp[ok] >= 0.5 * dt[ok] - 1e-12) and np.all(dp[ok] <= dt[ok] + 1e-12)


def _circle_runs(coef):
    return curves.circle_runs(np.array(coef, dtype=float), tol.MIN_PIECE)


def test_circle_runs_against_dense_sampling():
    rng = np.random.default_rng(11)
    t = np.linspace(0, TWO_PI, 100001)
    checked = 0
    for case in range(400):
        n = int(rng.integers(1, 7))
        coef = rng.normal(size=(n, 3))
        coef[:, 2] *= rng.uniform(0, 1.5)
        if case % 5 == 0:
            coef[0, 2] = 0.0  # a facing condition: half the circle
        k, lo, hi = _circle_runs(coef)
        val = coef[:, 0, None] * np.cos(t) + coef[:, 1, None] * np.sin(t) + coef[:, 2, None]
        holds = np.all(val >= 0, axis=0)
        inside = np.zeros_like(t, dtype=bool)
        for a, b in zip(lo, hi):
            assert 0 <= a < TWO_PI and a < b <= a + TWO_PI
            inside |= ((t >= a) & (t <= b)) | ((t + TWO_PI >= a) & (t + TWO_PI <= b))
        # Away from the run ends (and from the conditions' roots) the runs are exactly where all hold.
        ends = np.concatenate([lo, np.mod(hi, TWO_PI)]) if k > 0 else np.zeros(0)
        near = np.zeros_like(t, dtype=bool)
        for e in ends:
            near |= np.abs(np.angle(np.exp(1j * (t - e)))) < 1e-6
        if k < 0:
            assert not holds.any()
        assert np.array_equal(inside[~near], holds[~near]), case
        checked += int(holds.any())
        # Run ends are roots of one of the conditions.
        for e in ends:
            if abs(e) > 1e-12 and abs(e - TWO_PI) > 1e-12:
                v = np.abs(coef[:, 0] * math.cos(e) + coef[:, 1] * math.sin(e) + coef[:, 2])
                assert v.min() < 1e-12 * np.abs(coef).sum(), (case, e)
    assert checked > 100


def test_circle_runs_degenerate_conditions():
    # Tangent line: holds everywhere (c > 0 side) or nowhere (c < 0).
    assert _circle_runs([[1.0, 0.0, 1.0]])[0] == 1
    k, lo, hi = _circle_runs([[1.0, 0.0, 1.0]])
    assert lo[0] == 0.0 and hi[0] == TWO_PI
    assert _circle_runs([[1.0, 0.0, -1.0]])[0] == -1
    assert _circle_runs([[0.0, 0.0, -1.0]])[0] == -1
    assert _circle_runs([[0.0, 0.0, 0.0]])[0] == 1
    assert _circle_runs([[np.nan, 0.0, 1.0]])[0] == -1
    # A run across angle 0 comes back as one run whose hi exceeds 2 pi.
    k, lo, hi = _circle_runs([[1.0, 0.0, 0.0]])
    assert k == 1 and abs(lo[0] - 1.5 * math.pi) < 1e-15 and abs(hi[0] - 2.5 * math.pi) < 1e-15
    # Two conditions whose arcs do not meet.
    assert _circle_runs([[1.0, 0.0, -0.5], [-1.0, 0.0, -0.5]])[0] == 0


# ----------------------------------------------------------------------
# midpoint blocking test
def test_segment_blocks_matches_numpy_including_degenerate_rows():
    rng = np.random.default_rng(2)
    n = 20000
    o, h, q1, q2 = (rng.normal(size=(n, 2)) for _ in range(4))
    d = h - o
    m = n // 8
    # Collinear blockers (overlapping, touching, disjoint), blockers through an end point, vertex touches.
    s0, s1 = rng.uniform(-0.5, 1.5, (2, m))
    q1[:m] = o[:m] + s0[:, None] * d[:m]
    q2[:m] = o[:m] + s1[:, None] * d[:m]
    q1[m : 2 * m] = h[m : 2 * m]
    q1[2 * m : 3 * m] = o[2 * m : 3 * m] + rng.uniform(0, 1, m)[:, None] * d[2 * m : 3 * m]
    q2[3 * m : 4 * m] = q1[3 * m : 4 * m]  # zero-length blocker
    got = blocking.segments_block_rows(o, h, q1, q2)
    want = R.segments_block(o, h, q1, q2)
    assert np.array_equal(got, want)
    assert 0.05 < got.mean() < 0.95


# ----------------------------------------------------------------------
# blocked runs of (piece, edge) rows
def _rows_near(ws, fam, rng, n):
    """Random (sub-piece, edge) rows, the edges among those close to the piece."""
    sub, _ = R.split(fam, solver.MAX_SPAN)
    if len(sub) == 0:
        return sub, np.zeros(0, np.int64), np.zeros(0, np.int64)
    rows = rng.integers(0, len(sub), n)
    (o_lo, o_hi), (h_lo, h_hi) = sub.path_boxes(rows, 0)
    lo = np.minimum(o_lo, h_lo) - 1.0
    hi = np.maximum(o_hi, h_hi) + 1.0
    edges = []
    for r in range(n):
        near = np.flatnonzero(
            np.all(np.minimum(ws.a, ws.b) <= hi[r], axis=1) & np.all(np.maximum(ws.a, ws.b) >= lo[r], axis=1)
        )
        edges.append(rng.choice(near) if len(near) else rng.integers(0, ws.n_edges))
    return sub, rows, np.asarray(edges, dtype=np.int64)


def _geo(fam):
    if fam.periodic:
        return np.ascontiguousarray(np.column_stack([fam.center, fam.u, fam.v]))
    return np.ascontiguousarray(np.column_stack([fam.p0, fam.tau, fam.theta, np.zeros(len(fam))]))


def _kernel_runs(ws, sub, k, rows, edges):
    g = _geo(sub)[rows]
    return blocking.blocked_runs_rows(
        bool(sub.periodic), np.ascontiguousarray(g), np.ascontiguousarray(sub.lo[rows]), np.ascontiguousarray(sub.hi[rows]),
        sub.s_body[k], sub.g_body[k], ws.a[edges], ws.b[edges], ws.normals[edges], ws.offsets[edges],
    )


def test_blocked_runs_match_numpy_and_brute_force(office):
    rng = np.random.default_rng(3)
    n_runs = 0
    for rig, readings, _ in _queries(office, 4, 30):
        _, base, arcs, segs = _families(office, rig, readings)
        for fam in (arcs, segs):
            sub, rows, edges = _rows_near(office, fam, rng, 300)
            if len(rows) == 0:
                continue
            for k in base:
                row, lo, hi = _kernel_runs(office, sub, k, rows, edges)
                ref = R.blocked_runs(office, sub, k, rows, edges)
                # The numpy version groups by piece: compare row by row.
                for r in range(len(rows)):
                    mine = [(l, h) for rr, l, h in zip(row, lo, hi) if rr == r]
                    n_runs += len(mine)
                    # brute force: the exact test at sample parameters away from run end points
                    t = np.linspace(sub.lo[rows[r]], sub.hi[rows[r]], 41)[1:-1]
                    O, H = sub.points(np.array([rows[r]]), k, t[None])
                    e = edges[r]
                    bl = R.segments_block(O[0], H[0], np.repeat(office.a[e][None], len(t), 0), np.repeat(office.b[e][None], len(t), 0))
                    inside = np.zeros(len(t), bool)
                    near_end = np.zeros(len(t), bool)
                    for l, h in mine:
                        inside |= (t > l) & (t < h)
                        near_end |= (np.abs(t - l) < 1e-7) | (np.abs(t - h) < 1e-7)
                    assert np.array_equal(inside[~near_end], bl[~near_end]), (r, mine)
                # against the former numpy code: the same runs
                ours = sorted((rows[r_], l, h) for r_, l, h in zip(row, lo, hi))
                theirs = sorted(zip(ref.group, ref.lo, ref.hi))
                assert len(ours) == len(theirs)
                for (g1, l1, h1), (g2, l2, h2) in zip(ours, theirs):
                    assert g1 == g2 and abs(l1 - l2) < 1e-12 and abs(h1 - h2) < 1e-12
    assert n_runs > 20


# ----------------------------------------------------------------------
# stage 1 and candidate pairs
def _arc_pairs(ws, query):
    """The base beams, body-frame hits and angles of a query, and its candidate non-parallel edge pairs."""
    k1, k2 = solver._base_pair(query, ws)
    g, phi = query.hits_body, query.rig.angles
    i, j = R.candidate_pairs(ws, float(np.hypot(*(g[k2] - g[k1]))))
    par = np.abs(cross2(ws.normals[i], ws.normals[j])) < 1e-9
    return k1, k2, g, phi, i[~par], j[~par]


def test_arc_stage1_matches_numpy(office):
    for rig, readings, _ in _queries(office, 6, 31):
        query = Query(rig, tuple(readings))
        k1, k2, g, phi, i, j = _arc_pairs(office, query)
        ours, none = solver._stage1(office, i, j, g, phi, k1, k2)
        assert len(none["lo"]) == 0
        ref = R.arc_stage1(office, i, j, g, phi, k1, k2)
        assert len(ours["lo"]) == len(ref["lo"])
        assert np.array_equal(ours["i"], ref["i"]) and np.array_equal(ours["j"], ref["j"])
        np.testing.assert_allclose(ours["lo"], ref["lo"], rtol=0, atol=1e-12)
        np.testing.assert_allclose(ours["hi"], ref["hi"], rtol=0, atol=1e-12)
        np.testing.assert_allclose(ours["geo"][:, 0:2], ref["center"], rtol=1e-12, atol=1e-9)


def test_arc_stage1_single_headings_match_numpy():
    """Beams aimed exactly at vertices (lattice poses of square5, diagonal and axis headings): the
    kernel's single-heading pieces (lo == hi) against the reference's, and the runs unchanged."""
    ws = load_workspace(MAPS / "paper" / "square5.geojson")
    singles = 0
    for alpha in (90.0, 180.0, 270.0):
        rig = Rig.rotating(math.radians(alpha))
        for x in (-1.75, 1.8, 0.0):
            for y in (-1.75, 1.8, -1.5):
                for deg in range(0, 360, 45):
                    pose = (x, y, math.radians(deg))
                    if not ws.contains(np.array([pose[:2]]))[0]:
                        continue
                    query = Query(rig, tuple(solver.simulate(ws, rig, pose)))
                    k1, k2, g, phi, i, j = _arc_pairs(ws, query)
                    ours, _ = solver._stage1(ws, i, j, g, phi, k1, k2)
                    ref = R.arc_stage1(ws, i, j, g, phi, k1, k2, touch=tol.TOUCHING)
                    # Headings in [0, 2 pi) (a single heading at 2 pi is the one at 0); runs at these
                    # rounding-level tangencies agree to about sqrt(machine eps) only.
                    for d in (ours, ref):
                        d["width"] = d["hi"] - d["lo"]
                        d["lo"] = np.where(d["lo"] >= TWO_PI - 1e-12, d["lo"] - TWO_PI, d["lo"])
                    o = np.lexsort((ours["lo"], ours["j"], ours["i"]))
                    r = np.lexsort((ref["lo"], ref["j"], ref["i"]))
                    assert np.array_equal(ours["i"][o], ref["i"][r]) and np.array_equal(ours["j"][o], ref["j"][r]), pose
                    np.testing.assert_allclose(ours["lo"][o], ref["lo"][r], rtol=0, atol=1e-7)
                    np.testing.assert_allclose(ours["width"][o], ref["width"][r], rtol=0, atol=1e-7)
                    assert np.array_equal(ours["width"][o] == 0, ref["width"][r] == 0)
                    singles += int((ours["width"] == 0).sum())
    assert singles > 0


def test_segment_stage1_matches_numpy(office):
    checked = 0
    for rig, readings, _ in _queries(office, 8, 35):
        query = Query(rig, tuple(readings))
        k1, k2 = solver._base_pair(query, office)
        g, phi = query.hits_body, rig.angles
        i, j = R.candidate_pairs(office, float(np.hypot(*(g[k2] - g[k1]))))
        par = np.abs(cross2(office.normals[i], office.normals[j])) < tol.PARALLEL_SIN + office.direction_error[i] + office.direction_error[j]
        i, j = i[par], j[par]
        none, ours = solver._stage1(office, i, j, g, phi, k1, k2)
        assert len(none["lo"]) == 0
        ref = R.segment_stage1(office, i, j, g, phi, k1, k2)
        assert np.array_equal(ours["i"], ref["i"]) and np.array_equal(ours["j"], ref["j"])
        np.testing.assert_allclose(ours["lo"], ref["lo"], rtol=0, atol=1e-12)
        np.testing.assert_allclose(ours["hi"], ref["hi"], rtol=0, atol=1e-12)
        np.testing.assert_allclose(ours["geo"][:, 0:2], ref["p0"], rtol=0, atol=1e-12)
        np.testing.assert_allclose(ours["geo"][:, 2:4], ref["tau"], rtol=0, atol=1e-15)
        # (The kernel forms the heading equation's constant from small differences, the
        # former numpy code from two line offsets: they agree to rounding of the offsets.)
        np.testing.assert_allclose(ours["geo"][:, 4], ref["theta"], rtol=0, atol=1e-12)
        checked += len(ours["lo"])
    assert checked > 10


def test_segment_stage1_grazing_beams_match_numpy():
    """Opposite beams along collinear walls (and beams along one wall of a square): the kernel's
    single poses at the walls' ends, and its touching slide ranges, against the numpy reference."""
    walls = Workspace([[[(0, 0), (1, 0), (2, 0), (2, 1), (1, 1), (0, 1)]]])  # collinear floor and ceiling edges
    checked = 0
    for rig, readings in ((Rig.rotating(math.pi), (0.3, 0.7)), (Rig.rotating(math.pi), (1.0, 1.0)), (Rig.rotating(math.pi / 2), (0.5, 0.5)),
                          (Rig.rotating(math.pi), (0.25, 1.0))):
        query = Query(rig, tuple(readings))
        k1, k2 = solver._base_pair(query, walls)
        g, phi = query.hits_body, rig.angles
        i, j = np.meshgrid(np.arange(len(walls.a)), np.arange(len(walls.a)), indexing="ij")
        i, j = i.ravel(), j.ravel()
        par = np.abs(cross2(walls.normals[i], walls.normals[j])) < tol.PARALLEL_SIN + walls.direction_error[i] + walls.direction_error[j]
        i, j = i[par], j[par]
        _, ours = solver._stage1(walls, i, j, g, phi, k1, k2)
        ref = R.segment_stage1(walls, i, j, g, phi, k1, k2)
        assert np.array_equal(ours["i"], ref["i"]) and np.array_equal(ours["j"], ref["j"])
        np.testing.assert_allclose(ours["lo"], ref["lo"], rtol=0, atol=1e-12)
        np.testing.assert_allclose(ours["hi"], ref["hi"], rtol=0, atol=1e-12)
        checked += int(np.sum(ours["lo"] == ours["hi"]))
    assert checked > 0


def _answer(res):
    """A locate result as plain values, bit for bit: every locus and the stage counters."""
    loci = []
    for L in res.loci:
        if L.kind == "arc":
            loci.append(("arc", L.edges, L.theta_lo, L.theta_hi, tuple(L.center), tuple(L.basis.ravel())))
        elif L.kind == "segment":
            loci.append(("segment", L.edges, L.theta, tuple(L.start), tuple(L.end)))
        else:
            loci.append(("point", L.edges, L.theta, tuple(L.position)))
    return loci, {k: v for k, v in res.stats.items() if k != "seconds"}


@pytest.mark.parametrize("threads", [1, 2, 3])
def test_answers_do_not_depend_on_chunking_or_threads(office, monkeypatch, threads):
    """The kernels grow their outputs as they go (no fixed capacity, nothing to resume), and the
    solver cuts rows into chunks run on its threads: the answer -- every locus and every stage
    counter -- is the same bit for bit with chunks of a few rows on 1, 2 or 3 threads as with the
    default chunking, and a kernel call whose output far exceeds its first reservation is no
    different from several calls."""
    queries = _queries(office, 6, 36, kinds=("rotating", "two-sensor", "K=3"))
    want = [_answer(locate(office, rig, readings)) for rig, readings, _ in queries]
    pool = ThreadPoolExecutor(threads, thread_name_prefix="test-kernel")
    monkeypatch.setattr(solver, "THREADS", threads)
    monkeypatch.setattr(solver, "_pool", pool)
    # Many more chunks than threads, of uneven sizes.
    monkeypatch.setattr(solver, "MIN_CHUNK", 5)
    monkeypatch.setattr(solver, "MIN_CHUNK_PAIRS", 3)
    monkeypatch.setattr(solver, "CHUNKS_PER_THREAD", 37)
    monkeypatch.setattr(solver, "ISOLATE_CHUNK", 97)
    try:
        got = [_answer(locate(office, rig, readings)) for rig, readings, _ in queries]
    finally:
        pool.shutdown()
    assert sum(len(loci) for loci, _ in want) > 100
    for q, (g, w) in enumerate(zip(got, want)):
        assert g == w, q


def test_candidate_pairs_row_by_row_equal_one_call(office):
    """One edge row per call (each call's output up to hundreds of pairs, far beyond the 16 per row
    reserved first) gives the same pairs, in the same order, as one call over every row."""
    D = 6.0  # long readings, and no facing condition (zero facing directions): many pairs per edge
    m1 = m2 = np.zeros_like(office.normals)
    grid = edge_grid(office)
    args = (office.a, office.b, D, 1e-9 * D, m1, m2, 1e-9 * office.scale, grid)
    i, j = pairs.candidate_pairs(*args, 0, office.n_edges)
    rows = [pairs.candidate_pairs(*args, r, r + 1) for r in range(office.n_edges)]
    assert max(len(r[0]) for r in rows) > 16
    assert np.array_equal(np.concatenate([r[0] for r in rows]), i) and np.array_equal(np.concatenate([r[1] for r in rows]), j)
    assert len(i) > 10 * office.n_edges


def test_ray_first_hits_matches_casting_against_every_edge(office):
    from rangeloc.hazmat.raycast import first_hits

    rng = np.random.default_rng(12)
    n = 4000
    x0, y0, x1, y1 = office.bounds
    o = np.column_stack([rng.uniform(x0, x1, n), rng.uniform(y0, y1, n)])
    ang = rng.uniform(0, TWO_PI, n)
    d = np.column_stack([np.cos(ang), np.sin(ang)])
    # Some rays aimed exactly at vertices.
    v = office.a[rng.integers(0, office.n_edges, n // 10)]
    w = v - o[: n // 10]
    d[: n // 10] = w / np.hypot(*w.T)[:, None]
    want_d, want_e = first_hits(o, d, office.a, office.b)
    reach = np.full(n, 2.0 * office.scale)
    grid = edge_grid(office)
    got_d, got_e = raycast.ray_first_hits(o, d, reach, 1e-9 * office.scale, tol.RAY_PARAM, office.a, office.b, grid)
    assert np.array_equal(np.isfinite(got_d), np.isfinite(want_d))
    fin = np.isfinite(want_d)
    np.testing.assert_allclose(got_d[fin], want_d[fin], rtol=1e-12, atol=1e-12)
    # The same wall, or one hit at the same distance (a shared vertex).
    same = got_e == want_e
    assert np.all(same[~fin]) and np.all(same[fin] | (np.abs(got_d[fin] - want_d[fin]) < 1e-12))
    # A short reach finds only the walls within it.
    short = np.full(n, 0.5)
    got_d, _ = raycast.ray_first_hits(o, d, short, 1e-9 * office.scale, tol.RAY_PARAM, office.a, office.b, grid)
    assert np.array_equal(got_d <= 0.5, want_d <= 0.5)
    np.testing.assert_allclose(got_d[want_d <= 0.5], want_d[want_d <= 0.5], rtol=1e-12)



def test_first_hits_near_is_first_hits_within_its_reach(office):
    """Casting only at the edges within the reach gives casting at every edge's hits there (distance and edge)."""
    from rangeloc.hazmat.raycast import first_hits, first_hits_near

    rng = np.random.default_rng(13)
    n = 3000
    x0, y0, x1, y1 = office.bounds
    o = np.column_stack([rng.uniform(x0, x1, n), rng.uniform(y0, y1, n)])
    # rays from vertices and from edge midpoints, some along their walls (the collinear rule)
    k = office.n_edges
    o = np.vstack([o, office.a, 0.5 * (office.a + office.b)])
    ang = rng.uniform(0, TWO_PI, len(o))
    d = np.column_stack([np.cos(ang), np.sin(ang)])
    along = (office.b - office.a) / np.hypot(*(office.b - office.a).T)[:, None]
    d[n:n + k] = along
    d[n + k:] = -along
    # and some aimed exactly at vertices (a hit shared by two edges: the lower index)
    v = office.a[rng.integers(0, k, n // 10)]
    w = v - o[: n // 10]
    d[: n // 10] = w / np.hypot(*w.T)[:, None]
    want_d, want_e = first_hits(o, d, office.a, office.b)
    for reach in (0.3, 2.0, 0.6 * office.scale):
        got_d, got_e = raycast.first_hits_near(o, d, office.a, office.b, reach, office.edge_tree)
        inside = want_d <= reach
        assert 0 < inside.sum() and (reach < office.scale * 0.5 or inside.mean() > 0.9)
        assert np.array_equal(got_d[inside], want_d[inside]) and np.array_equal(got_e[inside], want_e[inside])
        assert np.all(got_d[~inside] > reach)
    # pairs computed a few at a time: the same answer
    sliced = raycast.first_hits_near(o, d, office.a, office.b, 2.0, office.edge_tree, chunk=1)
    whole = raycast.first_hits_near(o, d, office.a, office.b, 2.0, office.edge_tree)
    assert np.array_equal(sliced[0], whole[0]) and np.array_equal(sliced[1], whole[1])
    got_d, got_e = raycast.first_hits_near(o[:0], d[:0], office.a, office.b, 1.0, office.edge_tree)
    assert len(got_d) == 0 and len(got_e) == 0

def test_ray_first_hits_along_wall_lines_against_the_reference():
    """Rays running exactly along a wall's line (lattice maps: every diagonal from a grid point)
    stop at the wall's nearer end, as the tests' independent ray cast says; the compiled caster
    had divided rounding by rounding there (a study found simulate reading 1.3617 m for 1.3789 m)."""
    import reference as REF

    ws = load_workspace(MAPS / "ros" / "turtlebot3_world.yaml")
    rng = np.random.default_rng(5)
    e = rng.integers(0, ws.n_edges, 3000)
    tau = (ws.b[e] - ws.a[e]) / ws.lengths[e][:, None]
    # Origins on the wall's line, beyond one end or the other, looking back along it.
    back = rng.uniform(0.01, 1.0, len(e))
    flip = rng.random(len(e)) < 0.5
    o = np.where(flip[:, None], ws.a[e] - back[:, None] * tau, ws.b[e] + back[:, None] * tau)
    d = np.where(flip[:, None], tau, -tau)
    free = ws.contains(o)
    o, d, back = np.ascontiguousarray(o[free]), np.ascontiguousarray(d[free]), back[free]
    assert len(o) > 100
    want_d, want_e = REF.cast(REF.Edges.of(ws), o, d)
    grid = edge_grid(ws)
    got_d, got_e = raycast.ray_first_hits(o, d, np.full(len(o), 2.0 * ws.scale), 1e-9 * ws.scale, tol.RAY_PARAM, ws.a, ws.b, grid)
    np.testing.assert_allclose(got_d, want_d, rtol=1e-12, atol=1e-12)
    np_d, _ = raycast.first_hits(o, d, ws.a, ws.b)
    np.testing.assert_allclose(np_d, want_d, rtol=1e-12, atol=1e-12)
    # Where nothing is in the way, the ray stops at the wall's end, and the wall reported ends there.
    clear = np.abs(got_d - back) < 1e-9
    assert clear.sum() > 50
    stop = o + got_d[:, None] * d
    at_end = np.minimum(np.hypot(*(stop - ws.a[got_e]).T), np.hypot(*(stop - ws.b[got_e]).T))
    assert np.all(at_end[clear] < 1e-9)


def test_candidate_pairs_drop_only_pairs_without_a_locus(office):
    for rig, readings, _ in _queries(office, 6, 32):
        query = Query(rig, tuple(readings))
        k1, k2 = solver._base_pair(query, office)
        g, phi = query.hits_body, rig.angles
        D = float(np.hypot(*(g[k2] - g[k1])))
        i, j = solver._candidate_pairs(office, g, phi, k1, k2)
        ri, rj = R.candidate_pairs(office, D)
        ours = set(zip(i.tolist(), j.tolist()))
        theirs = set(zip(ri.tolist(), rj.tolist()))
        assert ours <= theirs
        assert list(zip(i.tolist(), j.tolist())) == sorted(ours)
        dropped = np.array(sorted(theirs - ours), dtype=np.int64).reshape(-1, 2)
        if len(dropped):
            di, dj = dropped[:, 0], dropped[:, 1]
            par = np.abs(cross2(office.normals[di], office.normals[dj])) < 1e-9
            arcs = R.arc_stage1(office, di[~par], dj[~par], g, phi, k1, k2)
            assert len(arcs["lo"]) == 0
            segs = R.segment_stage1(office, di[par], dj[par], g, phi, k1, k2)
            assert len(segs["lo"]) == 0


# ----------------------------------------------------------------------
# the whole blocking stage against brute force
def _brute_force_trim(ws, fam, beams):
    """Every edge against every piece: the exact blocked runs, united and subtracted (no shortcuts)."""
    sub, parent = R.split(fam, solver.MAX_SPAN)
    m = len(sub)
    rows = np.repeat(np.arange(m), ws.n_edges)
    edges = np.tile(np.arange(ws.n_edges), m)
    parts = [R.blocked_runs(ws, sub, k, rows, edges) for k in beams]
    blocked = IntervalSet(
        np.concatenate([p.group for p in parts]), np.concatenate([p.lo for p in parts]), np.concatenate([p.hi for p in parts])
    )
    kept = R.subtract_union(np.arange(m), sub.lo, sub.hi, blocked)
    return R.merge_adjacent(IntervalSet(parent[kept.group], kept.lo, kept.hi))


def _measure_by_group(s: IntervalSet, n: int, min_len: float = 1e-9):
    out = [[] for _ in range(n)]
    for g, l, h in zip(s.group, s.lo, s.hi):
        if h - l > min_len:
            out[g].append((l, h))
    return out


def test_trim_blocked_matches_brute_force():
    ws = office_map(100, seed=7)
    for rig, readings, _ in _queries(ws, 6, 33):
        _, base, arcs, segs = _families(ws, rig, readings)
        for fam, label in ((arcs, "arc"), (segs, "segment")):
            if len(fam) == 0:
                continue
            ours = _measure_by_group(solver._trim_blocked(ws, None, fam, list(base), {}, label), len(fam))
            ref = _measure_by_group(_brute_force_trim(ws, fam, list(base)), len(fam))
            for g in range(len(fam)):
                assert len(ours[g]) == len(ref[g]), (label, g, ours[g], ref[g])
                for (l1, h1), (l2, h2) in zip(ours[g], ref[g]):
                    assert abs(l1 - l2) < 1e-9 and abs(h1 - h2) < 1e-9, (label, g, ours[g], ref[g])


# ----------------------------------------------------------------------
# convex erosion (the blocked regions of beams with an offset origin)
def _clip_left_of(P, a, b):
    """Sutherland-Hodgman: the part of the polygon P left of the directed line a -> b (numpy reference)."""
    out = []
    for i in range(len(P)):
        p, q = P[i], P[(i + 1) % len(P)]
        fp = (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
        fq = (b[0] - a[0]) * (q[1] - a[1]) - (b[1] - a[1]) * (q[0] - a[0])
        if fp >= 0:
            out.append(p)
        if (fp > 0 > fq) or (fp < 0 < fq):
            out.append(p + fp / (fp - fq) * (q - p))
    return np.array(out).reshape(-1, 2)


def _shoelace(P):
    return 0.5 * float(np.sum(P[:, 0] * np.roll(P[:, 1], -1) - P[:, 1] * np.roll(P[:, 0], -1))) if len(P) >= 3 else 0.0


def test_convex_erosion_equals_the_intersection_of_translates():
    import shapely

    from rangeloc.hazmat.cells import erode

    rng = np.random.default_rng(21)
    for trial in range(400):
        K = np.asarray(shapely.convex_hull(shapely.multipoints(rng.normal(size=(3 + trial % 9, 2)))).exterior.coords)[:-1]
        K = K[::-1] if _shoelace(K) < 0 else K
        scale = 0.02 if trial % 3 else 0.4
        H = np.asarray(shapely.convex_hull(shapely.multipoints(scale * rng.normal(size=(1 + trial % 5, 2)))).exterior.coords)[:-1] \
            if trial % 5 > 1 else scale * rng.normal(size=(1 + trial % 5, 2))
        # reference: K - h for every vertex h of H, intersected by clipping
        ref = K - H[0]
        for h in H[1:]:
            M = K - h
            for i in range(len(M)):
                ref = _clip_left_of(ref, M[i], M[(i + 1) % len(M)])
                if len(ref) == 0:
                    break
        got = erode(K, H)
        # One vertex: K moved, vertex for vertex (no clip at rounding level along its own edges).
        assert np.array_equal(erode(K, H[:1]), K - H[0]), trial
        # The erosion's edges are some of K's: no more vertices than K (no rounding slivers).
        assert len(got) <= len(K), (trial, got)
        a_ref, a_got = _shoelace(ref), _shoelace(got)
        assert abs(a_got - a_ref) <= 1e-12 * (1.0 + _shoelace(K)), (trial, a_got, a_ref)
        if len(got):
            # inside every translate, and no edge without a direction (no rounding slivers)
            for h in H:
                M = K - h
                for i in range(len(M)):
                    e = M[(i + 1) % len(M)] - M[i]
                    cr = e[0] * (got[:, 1] - M[i][1]) - e[1] * (got[:, 0] - M[i][0])
                    assert np.all(cr >= -1e-12 * (1.0 + np.hypot(*e))), (trial, h)
            edges = np.hypot(*(np.roll(got, -1, axis=0) - got).T)
            assert edges.min() > 1e-10 * np.ptp(got, axis=0).max(), (trial, got)
    # a single point: K moved, vertex for vertex
    K = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]])
    assert np.array_equal(erode(K, np.array([[0.25, -0.5]])), K - [0.25, -0.5])
    assert erode(K, np.array([[0.0, 0.0], [3.0, 0.0]])).shape == (0, 2)


def test_grown_holds_the_disk_sum_within_a_quarter_turn_corner():
    """convex.hpp grown against the exact condition: a convex polygon R holds P + disk(r) if and
    only if each edge line of R (unit outward normal n, offset c) has P's support h_P(n) + r <= c."""
    import shapely

    from rangeloc.hazmat.cells import grown

    rng = np.random.default_rng(23)
    cases = []
    for trial in range(400):
        pts = rng.normal(size=(3 + trial % 10, 2)) * (rng.uniform(0.01, 1.0, 2) if trial % 4 == 0 else 1.0)
        P = np.asarray(shapely.convex_hull(shapely.multipoints(pts)).exterior.coords)[:-1]
        cases.append((P[::-1] if _shoelace(P) < 0 else P, float(10.0 ** rng.uniform(-9, 0.5))))
    # Needles (a turn a hair under pi at the tip), a square (quarter turns exactly), far from the origin.
    for tip in (1e-3, 1e-6, 1e-9):
        cases.append((np.array([[0.0, 0.0], [1.0, -tip], [1.0, tip]]), 1e-3))
    cases.append((np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]), 0.25))
    cases.append((np.array([[3000.0, -2000.0], [3001.0, -2000.0], [3000.5, -1999.0]]), 1e-7))
    for k, (P, r) in enumerate(cases):
        R = grown(P, r)
        assert 3 <= len(R) <= len(P) + 3, (k, len(P), len(R))
        assert _shoelace(R) > 0, k
        e = np.roll(R, -1, axis=0) - R
        nrm = np.stack([e[:, 1], -e[:, 0]], axis=1) / np.hypot(*e.T)[:, None]
        c = np.einsum("ij,ij->i", nrm, R)
        support = (nrm @ P.T).max(axis=1)
        slack = 1e-12 * (1.0 + np.abs(P).max())
        assert np.all(support + r <= c + slack), (k, (support + r - c).max())
        # Convex (every turn to the left) and each vertex within r / cos(pi / 4) of P.
        assert np.all(e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0] >= -slack), k
        poly = shapely.Polygon(P)
        far = max(poly.distance(shapely.Point(v)) for v in R)
        assert far <= r * math.sqrt(2.0) * (1 + 1e-9) + slack, (k, far / r)
    # A square's quarter turns take one corner each: the square grown by r, as its own mitre.
    sq = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    assert np.allclose(grown(sq, 0.25), [[-0.25, -0.25], [1.25, -0.25], [1.25, 1.25], [-0.25, 1.25]], rtol=0, atol=1e-15)


def test_two_sweeps_of_a_convex_polygon_meet_as_their_intersection():
    import shapely

    from rangeloc.hazmat.cells import sweeps_meet

    rng = np.random.default_rng(5)
    for trial in range(400):
        Q = np.asarray(shapely.convex_hull(shapely.multipoints(rng.normal(size=(3 + trial % 9, 2)))).exterior.coords)[:-1]
        Q = Q[::-1] if _shoelace(Q) < 0 else Q
        lo = rng.uniform(0.05, 4.0)
        a = rng.uniform(0, 2 * np.pi)
        b = a + (rng.uniform(0, 0.3) if trial % 4 else rng.uniform(0, 3.0))
        da, db = -lo * np.array([np.cos(a), np.sin(a)]), -lo * np.array([np.cos(b), np.sin(b)])
        sweep = lambda d: shapely.convex_hull(shapely.multipoints(np.vstack([Q, Q + d])))  # noqa: E731
        ref = sweep(da).intersection(sweep(db))
        got = sweeps_meet(Q, da, db)
        scale = 1.0 + ref.area + shapely.Polygon(Q).area
        if len(got) < 3:
            assert ref.area <= 1e-12 * scale, trial
            continue
        assert abs(_shoelace(got) - ref.area) <= 1e-11 * scale, (trial, _shoelace(got), ref.area)
        assert shapely.Polygon(got).symmetric_difference(ref).area <= 1e-11 * scale, trial
    # Q itself when both sweeps are empty, and a swept square cut by the other side
    Q = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    assert abs(_shoelace(sweeps_meet(Q, (0.0, 0.0), (0.0, 0.0))) - 1.0) < 1e-15
    assert abs(_shoelace(sweeps_meet(Q, (2.0, 0.0), (0.0, 2.0))) - 1.0) < 1e-12


def _random_convex(rng, n, scale=1.0, centre=(0.0, 0.0)):
    import shapely

    P = np.asarray(shapely.convex_hull(shapely.multipoints(centre + scale * rng.normal(size=(n, 2)))).exterior.coords)[:-1]
    return P[::-1] if _shoelace(P) < 0 else P


def _sat_meets(P, Q, margin):
    """numpy reference: separating axes of two convex polygons (CCW), each edge's gap beyond the margin."""
    for X, Y in ((P, Q), (Q, P)):
        for i in range(len(X)):
            p, q = X[i], X[(i + 1) % len(X)]
            en = np.array([q[1] - p[1], p[0] - q[0]])
            if np.all(Y @ en > en @ p + margin * np.hypot(*en)):
                return False
    return True


def test_the_separating_axes_of_a_minkowski_sum_decide_as_the_sum_itself():
    import shapely

    from rangeloc.hazmat.cells import sum_meets

    rng = np.random.default_rng(9)
    met = 0
    for trial in range(600):
        A = _random_convex(rng, 3 + trial % 7)
        B = _random_convex(rng, 3 + trial % 4, scale=0.5) if trial % 5 else rng.normal(size=(2, 2)) * 0.5
        C = _random_convex(rng, 3, scale=0.2) if trial % 3 == 0 else None  # a third term (the offset's path)
        Q = _random_convex(rng, 3 + trial % 5, scale=0.7, centre=rng.uniform(-3, 3, 2))
        pts = (A[:, None, :] + B[None, :, :]).reshape(-1, 2)
        if C is not None:
            pts = (pts[:, None, :] + C[None, :, :]).reshape(-1, 2)
        S = np.asarray(shapely.convex_hull(shapely.multipoints(pts)).exterior.coords)[:-1]
        S = S[::-1] if _shoelace(S) < 0 else S
        for margin in (0.0, 0.05):
            assert sum_meets(A, B, Q, margin, C) == _sat_meets(S, Q, margin), (trial, margin)
        # without a margin: as the polygons themselves (away from touching)
        gap = shapely.Polygon(S).distance(shapely.Polygon(Q))
        if gap > 1e-9 or shapely.Polygon(S).intersection(shapely.Polygon(Q)).area > 1e-9:
            assert sum_meets(A, B, Q, 0.0, C) == (gap == 0.0), trial
            met += gap == 0.0
    assert 50 < met < 550  # both outcomes drawn


def test_the_whole_cell_kill_test_reaches_the_shrunk_piece_from_every_origin():
    import shapely

    from rangeloc.hazmat.cells import reaches_all

    rng = np.random.default_rng(13)
    outcomes = set()
    for trial in range(500):
        Q = _random_convex(rng, 3 + trial % 6, scale=1.0, centre=(2.0, 0.0))
        C = _random_convex(rng, 3 + trial % 5, scale=0.05 + 0.3 * (trial % 3))
        H = _random_convex(rng, 3, scale=0.05) if trial % 2 else np.zeros((0, 2))
        lo, a = rng.uniform(1.0, 4.0), rng.uniform(-0.4, 0.4)
        ra = lo * np.array([np.cos(a), np.sin(a)])
        rb = lo * np.array([np.cos(a + 0.2), np.sin(a + 0.2)])
        margin = 0.0 if trial % 4 else 0.02
        shrunk = shapely.Polygon(Q).buffer(-margin, join_style="mitre") if margin else shapely.Polygon(Q)
        origins = C if len(H) == 0 else (C[:, None, :] + H[None, :, :]).reshape(-1, 2)
        segs = [shapely.LineString([o, o + r]) for o in origins for r in (ra, rb)]
        dist = min(s.distance(shrunk) for s in segs) if not shrunk.is_empty else 1.0
        ref = not shrunk.is_empty and all(s.intersects(shrunk) for s in segs)
        # (Away from grazing: a segment that just touches the shrunk piece may go either way.)
        near = min(abs(s.distance(shrunk.exterior)) for s in segs if not s.intersects(shrunk)) if not ref and not shrunk.is_empty and dist == 0 else 1.0
        if near < 1e-9:
            continue
        assert reaches_all(Q, C, H, ra, rb, margin) == ref, trial
        outcomes.add(ref)
    assert outcomes == {True, False}


# ----------------------------------------------------------------------
# end to end
def _distance_to_loci(res, pose):
    x, y, th = pose
    best = np.inf
    for loc in res.loci:
        if loc.kind == "arc":
            t = loc.theta_lo + math.fmod(th - loc.theta_lo + 8 * math.pi, TWO_PI)
            for tt in (t, t - TWO_PI):
                if loc.theta_lo - 1e-9 <= tt <= loc.theta_hi + 1e-9:
                    p = loc.position(tt)
                    best = min(best, math.hypot(p[0] - x, p[1] - y))
        elif loc.kind == "segment":
            if abs(math.remainder(loc.theta - th, TWO_PI)) < 1e-7:
                a, b = loc.start, loc.end
                e = b - a
                t = np.clip(np.dot([x, y] - a, e) / max(np.dot(e, e), 1e-300), 0, 1)
                best = min(best, float(np.hypot(*(a + t * e - [x, y]))))
        elif abs(math.remainder(loc.theta - th, TWO_PI)) < 1e-7:
            best = min(best, math.hypot(loc.position[0] - x, loc.position[1] - y))
    return best


@pytest.mark.parametrize("kinds", [("rotating", "two-sensor"), ("K=3",)])
def test_true_pose_on_a_locus_and_loci_reproduce_readings(kinds):
    ws = office_map(400, seed=11)
    for rig, readings, pose in _queries(ws, 8, 34, kinds):
        res = locate(ws, rig, readings)
        assert _distance_to_loci(res, pose) < 1e-7, (rig, readings, pose)
        for loc in list(res.loci)[:: max(1, len(res.loci) // 60)]:
            for p in loc.sample(5)[1:-1] if loc.kind != "point" else [loc.pose()]:
                r = simulate(ws, rig, p)
                assert np.max(np.abs(r - readings) / readings) < 1e-9, (loc, p, r, readings)


# ----------------------------------------------------------------------
# answers in bulk (records.cpp): JSON text against json.dumps, objects against __init__
def test_dumps_matches_json_dumps_on_floats_strings_and_layouts():
    import json

    from rangeloc.hazmat import _core

    rng = np.random.default_rng(11)
    bits = rng.integers(0, 2**63, size=50000, dtype=np.int64).view(np.float64)
    scaled = rng.standard_normal(20000) * 10.0 ** rng.integers(-30, 30, 20000)
    special = [0.0, -0.0, 1e16, 1e15, 9999999999999998.0, 1e-4, 1e-5, 1.2345e-4, 5e-324, 1.7976931348623157e308,
               123.0, -1.5, 1e22, 0.1, 2.0**53, 2.0**60, -1e-7]
    floats = np.concatenate([bits[np.isfinite(bits)], scaled, special]).tolist()
    assert _core.dumps(floats, 0) == json.dumps(floats, indent=0).encode()
    doc = {"a": [1, -2, 10**30, {"b": "x\u00e9\U0001F600\n\t\"\\\x01\x7f", "c": [], "d": {}, "e": ()}], "f": None, "g": True,
           "h": False, "i": (1.5, [2, [3.25]]), "nan": float("nan"), "inf": [float("inf"), -float("inf")]}
    for indent in (0, 1, 3):
        assert _core.dumps(doc, indent) == json.dumps(doc, indent=indent).encode()
    assert _core.dumps(doc) == json.dumps(doc, separators=(",", ":")).encode()
    assert _core.dumps({"x": np.arange(3.0), "y": np.int64(4)}) == b'{"x":[0.0,1.0,2.0],"y":4}'
    with pytest.raises(TypeError):
        _core.dumps({1: 2})
    with pytest.raises(TypeError):
        _core.dumps(object())


def test_records_build_and_dumps_agree_with_python():
    import json

    from rangeloc.hazmat import _core

    rng = np.random.default_rng(12)
    n = 50
    cols = {"kind": "arc", "edges": rng.integers(0, 100000, (n, 2)), "theta": rng.normal(size=(n, 2)), "x": rng.normal(size=n),
            "basis": rng.normal(size=(n, 2, 2)), "obj": [{"k": k} for k in range(n)], "empty": np.zeros((n, 0))}
    nested = {"theta": rng.normal(size=n), "hits": rng.normal(size=(n, 2, 2))}
    want = [{**{k: (v[r].tolist() if isinstance(v, np.ndarray) else v[r] if isinstance(v, list) else v) for k, v in cols.items()},
             "w": {k: v[r].tolist() for k, v in nested.items()}} for r in range(n)]
    rec = _core.Records(n, {**cols, "w": _core.Records(n, nested)})
    got = rec.build()
    assert json.dumps(got) == json.dumps(want) and len(rec) == n
    assert _core.dumps(rec, 1) == json.dumps(want, indent=1).encode()
    # Thousands of records of numbers go to the threads (without the GIL): the same text.
    big = 4200  # four runs of 1,024 records and more
    cols_big = {"kind": "seg", "e": rng.integers(0, 9, (big, 2)), "t": rng.normal(size=big) * 1e-5, "z": np.zeros((big, 0, 2))}
    wit_big = {"p": rng.normal(size=(big, 2)) * 1e17, "q": {"const": [1, 2.5]}}
    rec_big = _core.Records(big, {**cols_big, "w": _core.Records(big, {"p": wit_big["p"], "q": wit_big["q"]})})
    want_big = [{"kind": "seg", "e": cols_big["e"][r].tolist(), "t": float(cols_big["t"][r]), "z": [],
                 "w": {"p": wit_big["p"][r].tolist(), "q": wit_big["q"]}} for r in range(big)]
    for indent in (-1, 2):
        one = _core.dumps({"loci": rec_big}, indent, 1)
        for threads in (2, 3, 4):
            assert _core.dumps({"loci": rec_big}, indent, threads) == one
        assert one == (json.dumps({"loci": want_big}, indent=indent) if indent >= 0 else
                       json.dumps({"loci": want_big}, separators=(",", ":"))).encode()
    chain = _core.JsonChain([rec, [], want[:3], _core.Records(0, {})])
    assert _core.dumps({"loci": chain}, 2) == json.dumps({"loci": want + want[:3]}, indent=2).encode()
    # Runs of several threads, twice in one document, between text of the calling thread.
    chain = _core.JsonChain([rec_big, want[:2], rec_big])
    assert _core.dumps({"loci": chain, "n": 1}, -1, 3) == json.dumps(
        {"loci": want_big + want[:2] + want_big, "n": 1}, separators=(",", ":")).encode()
    assert _core.dumps(_core.JsonChain([])) == b"[]"


def test_instances_equal_their_init():
    from rangeloc.hazmat import _core

    class Slotted:
        __slots__ = ("edges", "theta", "rows", "shared", "tag")

        def __init__(self, edges, theta, rows, shared, tag):
            self.edges, self.theta, self.rows, self.shared, self.tag = edges, theta, rows, shared, tag

    rng = np.random.default_rng(13)
    n = 20
    edges, theta, rows = rng.integers(0, 1000, (n, 3)), rng.normal(size=n), rng.normal(size=(n, 2, 2))
    tags = [f"t{k}" for k in range(n)]
    shared = np.arange(4.0)
    got = _core.instances(Slotted, n, {"edges": edges, "theta": theta, "rows": rows, "tag": tags}, {"shared": shared})
    want = [Slotted(tuple(e), t, tuple(map(tuple, r)), shared, g) for e, t, r, g in zip(edges.tolist(), theta.tolist(), rows.tolist(), tags)]
    for a, b in zip(got, want):
        assert type(a) is Slotted and a.edges == b.edges and all(type(v) is int for v in a.edges)
        assert repr(a.theta) == repr(b.theta) and a.rows == b.rows and a.shared is shared and a.tag == b.tag
    with pytest.raises(TypeError):
        _core.instances(Slotted, n, {"nope": theta}, {})


# ----------------------------------------------------------------------
# bounded noise: witnesses of the regions
def _captured_witness_inputs(ws, rig, readings, noise, monkeypatch):
    """The arguments of the witness search of one noisy query, and the kernel's answer."""
    from rangeloc import regions

    seen = []
    search = regions._find_witnesses

    def capture(ws_, query, cells, bounds, lo, hi):
        out = search(ws_, query, cells, bounds, lo, hi)
        seen.append((query, {k: v.copy() for k, v in cells.items()}, bounds.copy(), lo.copy(), hi.copy(), out))
        return out

    monkeypatch.setattr(regions, "_find_witnesses", capture)
    locate(ws, rig, readings, noise=noise)
    monkeypatch.undo()
    return seen


@pytest.mark.parametrize("kinds", [("rotating", "two-sensor"), ("K=3",)])
def test_region_witnesses_match_numpy(office, monkeypatch, kinds):
    """The compiled witness search picks the same candidate as the numpy one (ray casting at
    every edge, free space by shapely), on answers whose centroids miss some thin regions."""
    from rangeloc import Noise
    from rangeloc.hazmat.witnesses import region_witnesses

    searched = found = on_walls = 0
    for rig, readings, _ in _queries(office, 6, 21, kinds):
        for noise in (Noise(abs=0.02), Noise(abs=0.05, rel=0.01, angle=0.01)):
            for query, cells, bounds, lo, hi, (w, rd) in _captured_witness_inputs(office, rig, readings, noise, monkeypatch):
                want_w, want_rd = R.find_witnesses(office, query.rig, cells, bounds, lo, hi)
                same = np.isnan(w[:, 0]) == np.isnan(want_w[:, 0])
                # A candidate whose ray passes within rounding of a wall's end may go either way.
                assert (~same).sum() <= 1, (int((~same).sum()), len(same))
                both = same & ~np.isnan(w[:, 0])
                np.testing.assert_allclose(w[both], want_w[both], rtol=0, atol=1e-9)
                np.testing.assert_allclose(rd[both], want_rd[both], rtol=0, atol=1e-9)
                searched += len(w)
                found += int(both.sum())
                if not np.any(cells["edges"] < 0):
                    w1, _ = region_witnesses(bounds, cells, query.rig.origins, query.rig.angles, lo, hi, office, edge_grid(office),
                                             tol.BOX_MARGIN * max(office.scale, 1.0), tol.RAY_PARAM, 8, on_lines=False)
                    on_walls += int((np.isnan(w1[:, 0]) & ~np.isnan(w[:, 0])).sum())
    assert searched > 500 and 0 < found < searched
    assert kinds == ("K=3",) or on_walls > 0  # the on-walls poses were searched and found some


def test_in_free_space_matches_shapely():
    """The crossing count on the grid agrees with shapely's containment off the walls: maps with
    holes, several polygons, far from the origin, and points on vertices' rows and columns."""
    import shapely

    from rangeloc.hazmat.witnesses import in_free_space

    rng = np.random.default_rng(5)
    maps = [office_map(300, seed=4), load_workspace(MAPS / "fdml" / "checkpoint.json"),
            Workspace.from_shapely(shapely.affinity.translate(office_map(100, seed=2).geometry, 4e4, -3e4))]
    for ws in maps:
        lo, hi = ws.a.min(axis=0), ws.a.max(axis=0)
        span = hi - lo
        pts = rng.uniform(lo - 0.1 * span, hi + 0.1 * span, (4000, 2))
        # Rows and columns of the vertices: the half-line runs through other vertices.
        v = ws.a[rng.integers(0, len(ws.a), 2000)]
        pts = np.vstack([pts, np.column_stack([rng.uniform(lo[0], hi[0], 2000), v[:, 1]]),
                         np.column_stack([v[:, 0], rng.uniform(lo[1], hi[1], 2000)])])
        near = shapely.distance(ws.geometry.boundary, shapely.points(pts)) < 1e-9 * max(span.max(), 1.0)
        got = in_free_space(pts, ws.a, ws.b, edge_grid(ws))
        want = ws.contains(pts)
        assert np.array_equal(got[~near], want[~near])
        assert want.any() and (~want).any()
