"""One reading: the region of possible positions (rangeloc.areas).

Every answer is checked against the independent reference of
``tests/area_reference.py`` (the distances each point can read, from a sweep
of vertex directions): every grid point farther than the tolerance from the
returned boundary must be classified the same way.  Plus closed forms, the
validity of the polygons and their distance to the exact curves, noise,
headings, the kernels against numpy references, and the outer layers.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))

import area_reference as AR  # noqa: E402
from bench import office_map  # noqa: E402
from strategies import maps  # noqa: E402

from rangeloc import InputError, Noise, Rig, Workspace, headings, load_workspace, locate, simulate  # noqa: E402
from rangeloc.areas import AreaBlock, curve_points  # noqa: E402
from rangeloc.hazmat import areas as kernels  # noqa: E402
from rangeloc import tolerance as tol  # noqa: E402
from rangeloc.plot import paper_workspace  # noqa: E402

TOL = 1e-3  # the default tolerance (metres)


# ----------------------------------------------------------------------
# helpers
def region(result):
    """The union of the answer's face polygons, and the union of their boundaries."""
    polys = [a.polygon() for a in result.loci]
    if not polys:
        return shapely.Polygon(), None
    return shapely.union_all(polys), shapely.union_all([p.boundary for p in polys])


def grid(ws, n: int, shift: float = 0.37):
    """An n x n grid over the map's bounding box (offset so that it avoids the map's own coordinates)."""
    x0, y0, x1, y1 = ws.bounds
    u = (np.arange(n) + shift) / n
    X, Y = np.meshgrid(x0 + u * (x1 - x0), y0 + u * (y1 - y0))
    return np.column_stack([X.ravel(), Y.ravel()])


def assert_matches_reference(ws, reading: float, noise: Noise | None = None, n: int = 30, tolerance: float = TOL):
    """Every grid point farther than the tolerance from the boundary is classified like the reference."""
    result = locate(ws, Rig.single(), [reading], noise=noise, tolerance=tolerance)
    lo, hi = (reading, reading) if noise is None else noise.interval(reading)
    pts = grid(ws, n)
    expected = AR.can_read(ws, pts, lo, hi)
    area, boundary = region(result)
    got = shapely.contains_xy(area, pts[:, 0], pts[:, 1]) if boundary is not None else np.zeros(len(pts), dtype=bool)
    far = shapely.distance(boundary, shapely.points(pts)) > tolerance if boundary is not None else np.ones(len(pts), dtype=bool)
    wrong = np.flatnonzero((expected != got) & far)
    assert len(wrong) == 0, (ws.source, reading, noise, pts[wrong][:5].tolist(), expected[wrong][:5].tolist())
    # the comparison saw both kinds of points, unless the answer is (nearly) all or nothing
    return result, expected


def assert_matches_membership(ws, result, lo: float, hi: float, n: int, seed: int, both_kinds: bool = True):
    """Random positions of the map more than 2 mm from the answer's boundary are classified as
    the membership predicate classifies them (itself checked against the independent reference)."""
    rng = np.random.default_rng(seed)
    x0, y0, x1, y1 = ws.bounds
    truth = assert_classified_like_membership(ws, result, np.column_stack([rng.uniform(x0, x1, n), rng.uniform(y0, y1, n)]), lo, hi)
    if both_kinds:
        assert truth.sum() > 100 and (~truth).sum() > 100


def assert_classified_like_membership_polygons(ws, polys, n: int, seed: int, reading: float) -> None:
    """As assert_matches_membership, for an exact reading and the polygons of an area block."""
    rng = np.random.default_rng(seed)
    x0, y0, x1, y1 = ws.bounds
    pts = np.column_stack([rng.uniform(x0, x1, n), rng.uniform(y0, y1, n)])
    pts = pts[ws.contains(pts)]
    truth = kernels.member(ws, pts, reading, reading)[0]
    area = shapely.union_all(polys)
    got = shapely.contains_xy(area, pts[:, 0], pts[:, 1])
    far = shapely.distance(area.boundary, shapely.points(pts)) > 0.002
    wrong = pts[(truth != got) & far]
    assert len(wrong) == 0, f"{len(wrong)} of {len(pts)} positions misclassified, e.g. {wrong[:3].tolist()}"


def assert_classified_like_membership(ws, result, pts: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """The positions of pts in free space and more than 2 mm from the answer's boundary are
    classified as the membership predicate classifies them; returns its classes of the
    positions in free space."""
    area, boundary = region(result)
    pts = pts[ws.contains(pts)]
    truth = kernels.member(ws, pts, lo, hi)[0]
    got = shapely.contains_xy(area, pts[:, 0], pts[:, 1])
    far = shapely.distance(boundary, shapely.points(pts)) > 0.002
    wrong = pts[(truth != got) & far]
    assert len(wrong) == 0, f"{len(wrong)} of {len(pts)} positions misclassified, e.g. {wrong[:3].tolist()}"
    return truth


def test_collinear_walls_seen_edge_on_from_a_reflex_vertex():
    """A hypothesis example (random-collinear): a rotated polygon whose walls 6, 7, 8 are collinear
    to rounding.  From reflex vertex 6 wall 8 is seen edge-on; its occlusion curve (distance 0
    from the pole to the wall's line) divided 0 by 0, and its infinite chords crossed every curve:
    the answer was empty where the region is 0.54 m2."""
    ring = [
        (1.0193538822689263, 1.2068418686248858),
        (1.1449917679740966, 1.3257829901436453),
        (1.2009028199923795, 1.3787138652138757),
        (1.078679668757816, 1.5078185693671144),
        (0.6852868302254098, 1.923360678384235),
        (0.3221889547785036, 1.5796166852062552),
        (0.4940609513674935, 1.398067747482802),
        (0.4141094628112295, 1.3223778418257464),
        (0.35441669000192244, 1.2658668196555338),
        (0.13096307592058742, 1.0543237543048223),
        (0.6465790656875571, 0.5096769411344632),
        (0.9492179356677846, 0.7961845213009207),
        (1.1912258788579162, 1.0252929309014327),
    ]
    ws = Workspace([[ring]], source="random-collinear")
    result, expected = assert_matches_reference(ws, 0.8864638691042198, n=18, tolerance=2e-4 * ws.scale)
    assert expected.sum() > 50 and len(result.loci) > 0


def transformed(ws, angle: float, offset, source: str) -> Workspace:
    c, s = math.cos(angle), math.sin(angle)
    R = np.array([[c, -s], [s, c]])
    return Workspace([[np.asarray(r) @ R.T + offset for r in poly] for poly in ws.rings], source=source)


@pytest.fixture(scope="module")
def square1():
    return paper_workspace("square1")


@pytest.fixture(scope="module")
def square5():
    return paper_workspace("square5")


# ----------------------------------------------------------------------
# closed forms
def test_square_with_reading_1_is_the_square_minus_the_inner_square(square1):
    result = locate(square1, Rig.single(), [1.0])
    assert len(result.loci) == 1
    a = result.loci[0]
    assert a.kind == "area" and a.area == pytest.approx(12.0, abs=1e-9)
    outer, inner = a.polygon().exterior, a.polygon().interiors
    assert len(inner) == 1
    assert shapely.Polygon(outer).equals_exact(shapely.box(-2, -2, 2, 2), 1e-9) or shapely.Polygon(outer).symmetric_difference(
        shapely.box(-2, -2, 2, 2)).area < 1e-12
    assert shapely.Polygon(inner[0]).symmetric_difference(shapely.box(-1, -1, 1, 1)).area < 1e-12
    kinds = sorted((c["kind"], c["role"]) for c in a.curves)
    assert kinds == [("line", "parallel")] * 4 + [("line", "wall")] * 4
    # the hole is bounded by the lines at distance 1 from the walls, exactly
    for c in a.curves:
        if c["role"] == "parallel":
            p = np.asarray(c["origin"]) + np.outer(c["range"], c["direction"])
            assert np.max(np.abs(p)) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("bound", [0.25, 0.1, 0.3])
def test_square_with_noise_is_the_square_minus_the_inner_square(square1, bound):
    """D = 1 +- b in [-2, 2]^2: every position nearer than 1 + b to a wall reads within the bounds
    (area 16 - (2 - 2 (1 + b))^2).  With b = 0.25 the four parallel lines meet at (+-0.75, +-0.75)
    on the sides of the chord grid's cells; rounding put one crossing just outside a chord's box,
    no cell counted it, and the inner square's face merged with the region (area 16)."""
    result, _ = assert_matches_reference(square1, 1.0, Noise(abs=bound), n=41)
    inner = 2.0 - (1.0 + bound)
    assert len(result.loci) == 1 and len(result.loci[0].polygon().interiors) == 1
    assert result.loci[0].area == pytest.approx(16.0 - (2.0 * inner) ** 2, abs=1e-9)


def test_reading_beyond_every_visible_distance_gives_nothing(square1, square5):
    for ws in (square1, square5):
        diagonal = math.hypot(4.0, 4.0)
        result = locate(ws, Rig.single(), [diagonal + 0.01])
        assert len(result.loci) == 0 and result.to_json()["loci"] == []


def test_reading_just_below_the_diagonal_leaves_the_four_corners(square1):
    result, expected = assert_matches_reference(square1, 5.6, n=40)
    assert len(result.loci) == 4
    assert all(a.area < 0.05 for a in result.loci)


# ----------------------------------------------------------------------
# the reference
@pytest.mark.parametrize("reading", [0.5, 1.0, 1.9, 3.5])
def test_square1_matches_reference(square1, reading):
    assert_matches_reference(square1, reading)


@pytest.mark.parametrize("reading", [0.1, 0.3, 1.0, 1.5, 2.2, 3.0])
def test_square5_matches_reference(square5, reading):
    """Figure 1's map with five obstacles (0.1 m: exactly its corridors' width, coincident curves)."""
    assert_matches_reference(square5, reading)


@pytest.mark.parametrize("name,reading", [("scene08.json", 1.3), ("09_symetric.json", 0.5), ("09_symetric.json", 1.0),
                                          ("checkpoint.json", 1.0), ("lab.poly", 1.899)])
def test_fdml_scenes_match_reference(maps_dir, name, reading):
    """Holes, near-coincident walls 2D apart (09_symetric is perturbed by 1e-4 m), vertices a few mm apart (checkpoint)."""
    assert_matches_reference(load_workspace(maps_dir / "fdml" / name), reading, n=26)


def test_office_map_with_holes_matches_reference():
    ws = office_map(100, seed=1)
    for reading in (0.7, 3.7):
        assert_matches_reference(ws, reading, n=26)


def test_rotated_and_far_from_origin_maps_match_reference(square5):
    far = transformed(square5, 0.5236, [1e4, -5e3], "square5 far")
    for reading in (0.3, 1.9):
        assert_matches_reference(far, reading)
    rotated = transformed(square5, 1.1, [-3.0, 2.0], "square5 rotated")
    assert_matches_reference(rotated, 3.0)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(data=maps(), fraction=st.floats(0.03, 0.9), noisy=st.booleans())
def test_random_maps_match_reference(data, fraction, noisy):
    ws, size, _ = data
    reading = fraction * ws.scale
    noise = Noise(abs=0.05 * reading) if noisy else None
    assert_matches_reference(ws, reading, noise, n=18, tolerance=2e-4 * ws.scale)


def test_random_holes_map_hole_interior_is_not_in_the_region():
    """Found by a randomized run of test_random_maps_match_reference (hypothesis): a rotated square
    with three holes, one reading of 38.3 m.  An occlusion conchoid about a hole's corner ends on
    the hole's wall at both ends, 0.3 mm from it in between: its one chord lay on the wall's, the
    two chords' "crossing" came out anywhere along them with parameters of two different points,
    and the split there folded the wall's stretch back on itself -- the hole's inside and the free
    space around it became one face, and the answer covered the hole."""
    shell = [(30.104443959536702, -18.539753339435613), (-18.539753339435613, -30.104443959536702),
             (-30.104443959536702, 18.539753339435613), (18.539753339435613, 30.104443959536702)]
    holes = [
        [(-11.063315809201441, 13.437655641946918), (-8.67876824602631, 12.448671659682255), (-8.862101968201802, 10.238932747602156),
         (-9.118953329754929, 7.7000260114540335), (-14.642663846314258, 8.675447794804773), (-20.016525034294613, 9.757261568094716),
         (-17.992276142663837, 15.657703644235019)],
        [(-11.806164838133396, -16.159995012250928), (-13.049458671719336, -16.120266663304395), (-14.019680864722325, -14.312410955449792),
         (-14.527375160925388, -11.527380451882198), (-10.37984753545808, -12.026173417127014)],
        [(21.353075944430213, -5.69190047270356), (15.457989890291898, -13.82947497115971), (10.575445191218208, -10.29242333867672),
         (16.470531245356522, -2.15484884022057)],
    ]
    ws = Workspace([[shell, *holes]], source="random-holes")
    assert_matches_reference(ws, 38.316701641749844, None, n=18, tolerance=0.01702964517411104)


def test_slit_between_collinear_walls_seen_edge_on_with_noise():
    """Found by a randomized run of test_random_maps_match_reference (hypothesis): a rotated
    rectilinear room whose walls 4 and 8 lie on one line with a gap between them; from beyond
    wall 4's start, a wall is read through the gap, edge-on, within the bounds.  That reading
    vanishes as the position crosses the line, so the extension of wall 4 bounds the region there
    although wall 4 itself is read only nearer than the bounds: the grazing line was cut where wall
    4's own distances leave the bounds, and a face of the region went missing (a containment failure)."""
    ring = [
        (0.013507557646703494, 0.021036774620197415), (-0.013507557646703494, -0.021036774620197415),
        (-0.045062719576999616, -0.0007754381501421715), (-0.03830894075364787, 0.009742949159956535),
        (-0.017272166133450454, -0.0037646084867469596), (-0.0037646084867469596, 0.017272166133450454),
        (-0.03531977041704308, 0.0375335026035057), (-0.021812212770339585, 0.05857027722370311),
        (0.009742949159956535, 0.038308940753647866), (0.002989170336604788, 0.027790553443549162),
    ]
    ws = Workspace([[ring]], source="random-rectilinear")
    reading = 0.049415989510832675
    noise = Noise(abs=0.05 * reading)
    assert_matches_reference(ws, reading, noise, n=18, tolerance=2e-4 * ws.scale)
    assert_matches_reference(ws, reading, noise, n=60, tolerance=2e-4 * ws.scale)


def test_wedge_below_a_hole_far_from_origin_is_not_in_the_region():
    """Found by a randomized run of test_random_maps_match_reference (hypothesis): a convex room with
    two holes at 8.2 km from the origin, one exact reading of 41 mm.  The wedge between the hole's
    bottom wall, an occlusion conchoid and the parallel line of the floor reads nothing at 41 mm
    (the membership kernel agrees with the reference), but the answer covered it: where the
    conchoid touches its wall's parallel line (the known junction at normal incidence), the two
    curves agree to second order, and a chord crossing 2.5e-8 m from that vertex (Newton
    "converged" there) split both into micro-stretches whose directions were rounding; the angular
    order about the two vertices let the wedge's face cycle run on into the face below."""
    shell = [(0.06519480438712223, 8220.974512013008), (-0.06004324842367185, 8220.964016554935),
             (-0.06998359992769712, 8221.001515170341), (-0.05091819684125331, 8221.048034750238),
             (0.046902915508486284, 8221.051962645399), (0.06893827254097239, 8221.012145557997)]
    holes = [
        [(0.032815577745825185, 8221.015373444909), (0.008481099017212388, 8221.015731428248),
         (0.008695889019742447, 8221.030332115484), (0.03303036774835524, 8221.029974132147)],
        [(0.031578914592549384, 8220.976281928191), (0.02865061567268437, 8220.97812240627),
         (0.027817823023854295, 8220.978642125832), (0.025339737418995856, 8220.978676259789),
         (0.026706646512995626, 8220.981159003262), (0.03130365251036401, 8220.980756239931),
         (0.03176366269963448, 8220.980312195286), (0.03147796572710074, 8220.979696173721)],
    ]
    ws = Workspace([[shell, *holes]], source="random-holes_convex")
    assert_matches_reference(ws, 0.04110489742567642, None, n=18, tolerance=2e-4 * ws.scale)


def test_conchoid_leaving_along_a_wall_does_not_tear_the_wall_from_its_vertex():
    """Found by a randomized run of the single-reading property hunt (hypothesis): a convex room
    with two holes, one exact reading of 206 m.  An occlusion conchoid about the triangle's corner
    starts on the line of the triangle's wall beyond that corner, its first chord running back to
    the corner along that line, end to end with the wall's last chord.  The chords' "crossing"
    parameters described two points 1.5 m apart, Newton converged onto the wall's line 1.5 m past
    its end, and the wall's last stretch ended there instead of at its vertex: the hole's
    boundary opened, and the answer covered the whole triangular hole (1,860 m2)."""
    shell = [(161.13864751415633, 134.66378977775904), (117.60493802546844, 173.98010964482611), (57.99046147578327, 201.8343538098153),
             (-19.07933788613676, 209.1314870262884), (-123.27580538999959, 170.0090462459188), (46.157594528739615, -204.8645319896064),
             (149.7679559593794, -147.20584012786102), (206.1528631636357, -40.01246067708528)]
    holes = [
        [(70.25808086770229, -19.596403956307817), (45.84206196715362, -29.73310793427992), (33.226291895922785, -50.49411840845477),
         (33.383751416389224, -70.86538429685916), (44.32070577344044, -89.6021133012109), (112.68283039925382, -69.59417647925082)],
        [(121.3711059690944, 88.60331777985897), (71.42823042186002, 119.57732680023683), (76.9073990190653, 41.68828909099026)],
    ]
    ws = Workspace([[shell, *holes]], source="random-holes_convex")
    result, _ = assert_matches_reference(ws, 206.07296703577845, None, n=18, tolerance=2e-4 * ws.scale)
    area, _ = region(result)
    assert area.difference(ws.geometry).area < 1e-6 * ws.geometry.area


def test_a_crossing_beside_a_shared_vertex_of_a_small_map_is_kept():
    """Found by a randomized run of the single-reading property hunt (hypothesis): a 1 m convex
    room with three holes, one exact reading of 0.542 m.  A vertex circle, a wall's parallel line
    and a conchoid meet tangentially within the chords' error (1.1e-4 m at this tolerance); the
    conchoid's next chord crossed the circle's 5e-5 m from the vertex the two share, and that
    crossing was skipped as "the shared vertex again" (meant for crossings whose stretch from the
    vertex would be shorter than the rounding of its direction: 2.5e-8 m at 8 km).  The polylines
    crossed without a vertex, a face leaked across them, and positions that read nothing at 0.542 m
    were answered as in."""
    shell = [(1.407938628870328, -0.09993035112215347), (1.1247238443095047, -0.4010535658246394), (0.6610652929908986, -0.24803883644432487),
             (0.6894116995385892, 0.28272762089419623), (0.8312463913735472, 0.38460657765507594), (1.321564356522776, 0.2701783940549151)]
    holes = [
        [(0.8223939483708479, -0.043857027555897855), (0.8966823648752721, -0.18492131608654033), (0.7491244414508875, -0.14724390361433431),
         (0.7522589545212977, -0.09934957210024122)],
        [(1.148192443249443, -0.12627603213271618), (1.1508478837563465, -0.12982711025691715), (1.1567601596199413, -0.1347025614320772),
         (1.1380611216664807, -0.16285650494045867), (1.1291910128577631, -0.13243655177960395)],
        [(1.2173490022494609, 0.1630076778202426), (1.2125194210796282, 0.11352339556600369), (1.162752822568117, 0.10879675182205689),
         (1.1420268084776775, 0.09782058046510053), (1.1571882495454793, 0.16806628312980001)],
    ]
    ws = Workspace([[shell, *holes]], source="random-holes_convex")
    assert_matches_reference(ws, 0.5420059134594921, None, n=18, tolerance=2e-4 * ws.scale)
    assert_matches_reference(ws, 0.5420059134594921, None, n=50, tolerance=2e-4 * ws.scale)


@pytest.mark.parametrize("reading", [4.5, math.sqrt(17.0)])
def test_rows_of_collinear_walls_turned_and_far_from_origin(reading):
    """Three unit holes in a row in a 9 x 3 room (their walls on the lines y = 1 and y = 2), turned
    by 45 degrees and moved to (-2000, 5000); readings equal to corner distances, +- 0.5 m.  Two
    ways the rounding of the turned coordinates tangled the arrangement (found by a sweep of such
    maps): at (0, 1) a vertex circle touching the left wall had a first chord 1.5 um beyond the
    wall's last, their "crossing" parameters describing two points, and the split moved the circle's
    end onto the wall's vertex (0.74 m2 beside the room's corner answered as out); and on the line
    y = 1 two bitangents and a grazing line "crossed" one another, Newton converging anywhere along
    their overlap, 1.5e-8 m apart on each pair: overlapping stretches without common vertices, and
    a hole's face leaked into a sliver below it (0.02 m2 out)."""
    rings = [[(0, 0), (9, 0), (9, 3), (0, 3)], [(1, 1), (1, 2), (2, 2), (2, 1)], [(4, 1), (4, 2), (5, 2), (5, 1)],
             [(7, 1), (7, 2), (8, 2), (8, 1)]]
    c = s = math.cos(math.radians(45))
    moved = [[(c * x - s * y - 2000.0, s * x + c * y + 5000.0) for x, y in r] for r in rings]
    plain = Workspace([rings], source="three holes")
    ws = Workspace([moved], source="three holes, turned and moved")
    noise = Noise(abs=0.5)
    assert_matches_reference(ws, reading, noise, n=37)
    assert_matches_reference(ws, reading, noise, n=60)
    same = locate(plain, Rig.single(), [reading], noise=noise)
    got = locate(ws, Rig.single(), [reading], noise=noise)
    assert sum(a.area for a in got.loci) == pytest.approx(sum(a.area for a in same.loci), abs=1e-6)


def test_a_face_thin_along_its_long_stretches_is_probed_where_it_is_wide(maps_dir):
    """Found by a run of tools/map_hunt.py single over the shared maps (seed 67): FDML's
    09_symetric, D = 3.616 m +- 1 cm.  A face between the two conchoids of one pole onto one wall
    (radii r_lo and r_hi, meeting at a point 2.6 m away) is a sliver along them and 1 cm wide beside
    a short conchoid and a vertex circle.  Its probe, moved off the sliver where the face is thinner
    than the chords' error, tried 64 sites along the longest conchoid alone, all on the sliver, and
    the face was answered as out: positions 2-5 mm inside it that read within the bounds."""
    ws = load_workspace(maps_dir / "fdml" / "09_symetric.json")
    reading, noise = 3.616398461529149, Noise(abs=0.01)
    result = locate(ws, Rig.single(), [reading], noise=noise)
    pts = np.array([[0.40437298190302606, 0.6989246822744998], [0.3868499819522553, 0.812628260534565], [0.3810988408449126, 0.9200193810152383]])
    lo, hi = noise.interval(reading)
    assert AR.can_read(ws, pts, lo, hi).all()
    area, _ = region(result)
    assert shapely.contains_xy(area, pts[:, 0], pts[:, 1]).all()
    assert_matches_membership(ws, result, lo, hi, n=6000, seed=67)


@pytest.mark.parametrize("reading,noisy", [(5.81, False), (9.84, False), (7.33, True)])
def test_office_1000_long_readings_match_the_membership_predicate(reading, noisy):
    """An office map of 1,000 edges (doorways: collinear walls with gaps) and readings of 6-10 m:
    positions more than 2 mm from the answer's boundary are classified as the membership
    predicate classifies them (itself checked against the independent reference elsewhere).
    Before the grazing lines ran on through doorways and collinear chords stopped making splits,
    1.2-2.6 m2 of feasible positions were missing and 0.3-1.1 m2 of infeasible ones included."""
    ws = office_map(1000, seed=1)
    noise = Noise(abs=0.02) if noisy else None
    lo, hi = (reading, reading) if noise is None else noise.interval(reading)
    res = locate(ws, Rig.single(), [reading], noise=noise)
    assert_matches_membership(ws, res, lo, hi, n=12000, seed=0)


@pytest.mark.parametrize("reading,noisy", [(7.907221187671455, False), (7.907221187671455, True), (5.1, False),
                                           (2.626152868272511, True), (11.796509555253033, True)])
def test_occupancy_grid_corners_on_a_wall_line_do_not_stop_its_grazing_line(maps_dir, reading, noisy):
    """ROS's depot map (an occupancy grid: every wall on a 5 cm grid line). Wall 950 at x = 22.35
    is seen edge-on from below, past an obstacle whose leftmost corner lies exactly on that line
    with both its walls to the right: rays just left of the line go by the corner. The grazing
    line stopped at the corner, so the positions below it that read the wall were missing, a
    face of the arrangement was classified by a probe on the wrong side of the missing line and
    an obstacle's ring was left without an exterior (13 of 2,025 grid points misclassified
    against the independent reference, some 0.6 m from the boundary). Found by a run of the
    reference over the shared maps.

    With noise the same holds for the bitangents: the top wall is a row of teeth whose tips
    lie on one grid line, and a wall is seen past the whole row from beside that line; a
    bitangent was only drawn between neighbouring tips and only as far as the next one, so
    positions (not merely a tolerance) that read within the bounds were missing (D = 2.63 m,
    +-(5 cm + 1 %): 77 of 38,000 random positions, 164 before the grazing fix). And a grazing
    line's chain walk now follows the rays across the line once, through a slit between a wall's
    end and an obstacle's corner whose walls lie on the free side (the last of those 77); and so
    does the walk on the positions' side (D = 11.80 m: a wedge behind a slit between a corner on
    a wall's line and that wall's end, 9 of 38,000 missing)."""
    ws = load_workspace(maps_dir / "ros" / "depot.yaml")
    wide = reading in (2.626152868272511, 11.796509555253033)
    noise = (Noise(abs=0.05, rel=0.01) if wide else Noise(abs=0.02)) if noisy else None
    lo, hi = (reading, reading) if noise is None else noise.interval(reading)
    res = locate(ws, Rig.single(), [reading], noise=noise)
    assert res.stats["orphan_holes"] == 0
    area, _ = region(res)
    if reading == 7.907221187671455:
        # the points the reference run found, against the independent reference itself
        pts = np.array([[22.34011447267244, 3.5131130024610018], [23.010670028228, 4.534779669127668],
                        [0.8823366948946628, 11.005335224683225]])
        assert AR.can_read(ws, pts, lo, hi).tolist() == [True, True, False]
        assert shapely.contains_xy(area, pts[:, 0], pts[:, 1]).tolist() == [True, True, False]
    if reading == 11.796509555253033:
        pts = np.array([[17.337109266081065, 4.650816008680319], [17.26001265436175, 4.778340288393729]])
        assert AR.can_read(ws, pts, lo, hi).tolist() == [True, True]
        assert shapely.contains_xy(area, pts[:, 0], pts[:, 1]).tolist() == [True, True]
    if reading == 2.626152868272511:
        # below the row of teeth, and in a wedge reading a wall through a slit between a wall's
        # end and an obstacle's corner on the same line (the rays cross the line in the slit)
        pts = np.array([[27.084757602523673, 15.048356214241462], [15.01607651977336, 10.156856898372938]])
        assert AR.can_read(ws, pts, lo, hi).tolist() == [True, True]
        assert shapely.contains_xy(area, pts[:, 0], pts[:, 1]).tolist() == [True, True]
    assert_matches_membership(ws, res, lo, hi, n=20000, seed=1)


def test_a_wall_on_a_grazing_line_to_rounding_does_not_cut_it_short(maps_dir):
    """ROS's willow map, D = 3.146 m: the grazing line of wall 4016 runs on along its line to an
    obstacle's peak, whose far wall 4027 lies on that line to rounding (1e-13 off it in
    direction).  The kernels' ray cast took that wall's crossing parameter, a quotient of
    rounding, for a hit 0.85 mm before the peak, so the line stopped short of the obstacle, the
    face on one side of it leaked round its end into the other, and a 0.3 x 0.4 m patch that
    reads the distance was answered as out (its face classified by a probe beyond the line).
    Found by a run of tools/map_hunt.py single (seed 22)."""
    ws = load_workspace(maps_dir / "ros" / "willow.yaml")
    reading = 3.1458089948360755
    cf, ci, _, _ = kernels.curves(ws, reading, reading, 4016, 4017, 1e-10 * (1 + ws.scale))
    grazing = cf[ci[:, 1] == kernels.GRAZING]
    assert len(grazing) == 1
    # the peak lies 1.7 * sqrt(2) m along it (a candidate line may run on: it only adds faces)
    assert grazing[0, 9] >= 1.7 * math.sqrt(2) - 1e-9
    res = locate(ws, Rig.single(), [reading])
    area, _ = region(res)
    patch = np.array([[38.58124195338005, 46.79606606881366], [38.4, 46.95], [38.7, 46.75]])
    assert AR.can_read(ws, patch, reading).tolist() == [True, True, True]
    assert shapely.contains_xy(area, patch[:, 0], patch[:, 1]).tolist() == [True, True, True]
    xs, ys = np.meshgrid(np.linspace(38.25, 38.95, 71), np.linspace(46.45, 47.15, 71))
    assert_classified_like_membership(ws, res, np.column_stack([xs.ravel(), ys.ravel()]), reading, reading)


def test_a_face_is_probed_where_it_is_wider_than_the_chords_error(maps_dir):
    """ROS's warehouse, D = 6.966 m: positions reading a 6 cm wall 7 m away through a gap form a
    sliver between a vertex circle and a conchoid, 1.3 m long, that narrows in the middle of its
    longest stretch to less than the chords' error.  The face was probed there, 1.7e-7 m beside
    the circle but beyond the conchoid's exact curve, and read out: the sliver (0.035 m2, 99 % of
    it reading the distance) was answered as out.  The probe now stands farther than the chords'
    error from the face's other polylines.  Found by a run of tools/map_hunt.py single (seed 51)."""
    ws = load_workspace(maps_dir / "ros" / "warehouse.yaml")
    reading = 6.966292542205041
    res = locate(ws, Rig.single(), [reading])
    area, _ = region(res)
    sliver = np.array([[10.625576842763753, -4.720389368285108], [11.439455733919466, -5.26670873509784], [10.505, -4.6304]])
    assert AR.can_read(ws, sliver, reading).tolist() == [True, True, True]
    assert shapely.contains_xy(area, sliver[:, 0], sliver[:, 1]).tolist() == [True, True, True]
    xs, ys = np.meshgrid(np.linspace(10.3, 11.7, 71), np.linspace(-5.5, -4.45, 53))
    assert_classified_like_membership(ws, res, np.column_stack([xs.ravel(), ys.ravel()]), reading, reading)


def test_stretches_along_one_polyline_keep_a_mirrored_order(maps_dir):
    """ROS's stata_basement, D = 11.237 m: a grazing line runs along a row of walls on one grid
    line, its stretches drawn by the walls' own chords.  Ordering single chords between the same
    two vertices by their exact curves (a first fix of the depot band above) was not mirrored
    where a third polyline left one of the vertices along the line, the faces on either side of
    the walls were joined, and a strip 0.36 m wide and over a metre long was answered as out with
    the outside of the map.  Found by a run of tools/map_hunt.py single (seed 27)."""
    ws = load_workspace(maps_dir / "ros" / "stata_basement.yaml")
    reading = 11.23727770175046
    res = locate(ws, Rig.single(), [reading])
    area, _ = region(res)
    strip = np.array([[-0.37157352352857487, 0.29718590120848454], [-0.36745393435965923, 0.8529038357422127]])
    assert AR.can_read(ws, strip, reading).tolist() == [True, True]
    assert shapely.contains_xy(area, strip[:, 0], strip[:, 1]).tolist() == [True, True]
    xs, ys = np.meshgrid(np.linspace(-1.5, 0.5, 81), np.linspace(-0.5, 0.9, 57))
    assert_classified_like_membership(ws, res, np.column_stack([xs.ravel(), ys.ravel()]), reading, reading)


def test_a_face_is_probed_beside_a_polyline_no_other_curve_shares(maps_dir):
    """ROS's depot map, D = 10.357 m: past the corner of an obstacle the walls of a zigzag 10.3 m
    away are read through the corner; the conchoids of that pole onto two adjacent walls of the
    zigzag run 2e-5 m apart over 13 mm, each one chord of the polylines, between the same two
    vertices.  The arrangement orders such stretches about their vertices by index (mirrored at
    both ends), not by where the exact curves lie, and the face beyond them was probed 1.7e-7 m
    beside one of the two exact curves: between them, in the region.  A 6 mm band beside the
    obstacle that reads nothing at that distance was answered as region (257 of 6,561 points of
    a 4 cm square about it, up to 4 mm from the boundary).  Found by a run of
    tools/map_hunt.py single (seed 17).  Ordering those stretches by their exact curves instead
    broke the mirrored order where a third polyline left a vertex along the same line (a grazing
    line on a wall, stata_basement, below): faces are now probed beside a stretch whose polyline
    no other shares."""
    ws = load_workspace(maps_dir / "ros" / "depot.yaml")
    reading = 10.357472593897707
    res = locate(ws, Rig.single(), [reading])
    area, _ = region(res)
    band = np.array([[17.7525, 10.484], [17.755, 10.486], [17.751932371197697, 10.482879102422814]])
    assert AR.can_read(ws, band, reading).tolist() == [False, False, False]
    assert shapely.contains_xy(area, band[:, 0], band[:, 1]).tolist() == [False, False, False]
    # the square about the band, point by point
    xs, ys = np.meshgrid(np.linspace(17.73, 17.77, 81), np.linspace(10.465, 10.505, 81))
    assert_classified_like_membership(ws, res, np.column_stack([xs.ravel(), ys.ravel()]), reading, reading)


@pytest.mark.parametrize("reading,noisy", [(9.610724508903754, False), (8.84213697560095, True)])
def test_checkpoint_band_read_at_grazing_incidence_past_a_row_of_nearly_collinear_walls(maps_dir, reading, noisy):
    """FDML's checkpoint, D = 9.61 m: positions 0-30 cm above the line of wall 231 read it at
    grazing incidence past a row of obstacles whose top walls lie within millimetres of that
    line (one corner 6.8 micrometres above it). The band's lower boundary, an occlusion conchoid
    about that corner spanning 2.6e-7 rad, ends at its right-hand corner among nearly
    coincident curves: the vertex circle of wall 231's end, another conchoid hitting the wall at
    that end (equal to the circle to second order) and a 30-micrometre stub of the end wall's
    parallel line, tangent to the circle, all within 60 micrometres; the band's face comes out
    joined to the one below the line (classified out). Found by a run of the membership
    predicate over the shared maps (22 of 26,000 positions missing; with noise, D = 8.84 m
    +-5 cm, 10 of 15,500). The circle's and the conchoid's stretches between the two closest
    vertices were one chord each, but their directions came from their own end points, which
    differ by rounding: the two chords left the vertices in an order that was not mirrored at
    the other end. A single chord's direction is now taken from its two vertex points."""
    ws = load_workspace(maps_dir / "fdml" / "checkpoint.json")
    noise = Noise(abs=0.05) if noisy else None
    lo, hi = (reading, reading) if noise is None else noise.interval(reading)
    res = locate(ws, Rig.single(), [reading], noise=noise)
    area, _ = region(res)
    pts = np.array([[15.879372085175724, -5.268316067343701], [16.10218405760436, -5.264928395386737]]) if not noisy else \
        np.array([[15.465159559384848, -5.281187043435484], [15.072345732241715, -5.2030747506460875]])
    assert AR.can_read(ws, pts, lo, hi).tolist() == [True, True]
    assert kernels.member(ws, pts, lo, hi)[0].tolist() == [True, True]
    assert shapely.contains_xy(area, pts[:, 0], pts[:, 1]).tolist() == [True, True]
    assert_matches_membership(ws, res, lo, hi, n=20000, seed=2, both_kinds=False)


@pytest.mark.parametrize("reading,bound", [(9.357470639574302, 0.05), (8.73, 0.0), (9.74, 0.01)])
def test_checkpoint_far_from_origin_conchoid_ends_on_its_vertex_circle(maps_dir, reading, bound):
    """FDML's checkpoint turned 45 degrees and moved to (3000, -2000): the pole of the band's
    conchoids above (corner 252) lies 6.8 micrometres from the line of wall 231.  That distance
    came from the wall's offset minus the pole's, two numbers of 3.6 km, and lost 8e-8 of itself:
    the conchoid onto wall 231 ended 4e-7 m off the vertex circle of the wall's end, where the
    conchoid onto the next wall starts, far beyond the vertex snap (4.9e-8 m).  Its end dangled,
    and the sliver between the conchoids of the lower and upper bound was joined to a face read
    as out (11 of 13,576 random positions; 13 with the exact reading 8.73 m).  Found by
    tools/map_hunt.py single 1 --turned.  A point's distance to a wall's line is now taken from
    its differences to the wall's start."""
    ws = transformed(load_workspace(maps_dir / "fdml" / "checkpoint.json"), math.radians(45.0), (3000.0, -2000.0), "checkpoint far")
    noise = Noise(abs=bound) if bound else None
    lo, hi = (reading, reading) if noise is None else noise.interval(reading)
    res = locate(ws, Rig.single(), [reading], noise=noise)
    if reading < 9:
        pts = np.array([[3014.216338800162, -1993.1228692148125], [3014.682126332405, -1992.5107720079318]])
        assert AR.can_read(ws, pts, lo, hi).tolist() == [True, True]
    assert_matches_membership(ws, res, lo, hi, n=30000, seed=0)


@pytest.mark.parametrize("reading,noisy", [(2.9830062927369854, False), (2.842427432309447, True)])
def test_no_zero_width_faces_along_walls(maps_dir, reading, noisy):
    """stata_basement: rings of 1e-15 m2 along a wall (points of nearly coincident curves, a
    picometre apart) were kept as faces: an answer area of 6.7e-16 m2, holes owned by no face
    (``orphan_holes``) and faces repaired by make_valid. Found by a run over the shared maps.
    Rings narrower than the arrangement's vertex snap now bound nothing."""
    ws = load_workspace(maps_dir / "ros" / "stata_basement.yaml")
    noise = Noise(abs=0.05) if noisy else None
    lo, hi = (reading, reading) if noise is None else noise.interval(reading)
    res = locate(ws, Rig.single(), [reading], noise=noise)
    assert res.stats["orphan_holes"] == 0 and res.stats["repaired_faces"] == 0
    snap = tol.AREA_SNAP * (1.0 + ws.scale)
    for a in res.loci:
        poly = a.polygon()
        assert 2.0 * poly.area / poly.length > snap
    assert_matches_membership(ws, res, lo, hi, n=8000, seed=3, both_kinds=False)


def test_bitangent_walks_pass_collinear_corners_when_the_line_separates_its_two(maps_dir):
    """willow, D = 3.87 m +-(5 cm + 1 %): corners 5077, 5075 and 2502 lie on one line; rays beside
    it graze 5077 and 5075 (walls on one side), cross it, graze 2502 (walls on the other) and read
    wall 2542. The bitangent of 5075 and 2502 separates its two corners, and its walks behind v
    and beyond u were plain ray casts: the one behind 5075 stopped at 5077, so the piece of that
    line bounding the region was missing and a face of 7.2 m2 was classified by a probe 2.9 m
    away: a 10 x 4 cm patch that reads within the bounds was out. Found by a run over the shared
    maps. Those walks now pass the corners on the line whose walls lie behind the rays."""
    ws = load_workspace(maps_dir / "ros" / "willow.yaml")
    reading, noise = 3.8735603585897374, Noise(abs=0.05, rel=0.01)
    lo, hi = noise.interval(reading)
    res = locate(ws, Rig.single(), [reading], noise=noise)
    area, _ = region(res)
    pts = np.array([[16.331157780178792, 23.275372035010257], [16.37, 23.2]])
    assert AR.can_read(ws, pts, lo, hi).tolist() == [True, True]
    assert shapely.contains_xy(area, pts[:, 0], pts[:, 1]).tolist() == [True, True]
    assert_matches_membership(ws, res, lo, hi, n=8000, seed=5, both_kinds=False)


def test_repeated_bitangents_along_a_row_of_corners_are_kept_once(maps_dir):
    """stata_basement, D = 26.87 m +-1 cm: a row of corners on one grid line gives the same 2 cm
    bitangent piece from every pair of its corners (the wall seen past the row vanishes at one
    place). Found by a run over the shared maps: 500 copies equal to rounding crossed one
    another into 80,000 stretches of 1e-16 m, 36 s of a 37 s query; kept once, the same answer
    (total area 336.936 m2 both ways) takes 1.5 s."""
    ws = load_workspace(maps_dir / "ros" / "stata_basement.yaml")
    reading, noise = 26.87037352379556, Noise(abs=0.01)
    lo, hi = noise.interval(reading)
    res = locate(ws, Rig.single(), [reading], noise=noise)
    assert res.stats["repeated_bitangents"] > 1000
    assert res.stats["stretches"] < 60000  # 158,301 with the copies
    area, _ = region(res)
    # (to 1e-4 m2: slivers thinner than the tolerance, 1e-5 m2 here, may come and go with the faces' probes)
    assert area.area == pytest.approx(336.93602, abs=1e-4)
    assert_matches_membership(ws, res, lo, hi, n=8000, seed=4, both_kinds=False)


# ----------------------------------------------------------------------
# noise
@pytest.mark.parametrize("reading,bound", [(1.0, 0.05), (2.738, 0.137), (2.2, 0.66), (4.348, 1.304)])
def test_noise_region_holds_every_position_reading_within_bounds(square5, reading, bound):
    noise = Noise(abs=bound)
    result, expected = assert_matches_reference(square5, reading, noise)
    area, _ = region(result)
    # in particular every position that can read a distance within the bounds is inside (but for the tolerance)
    pts = grid(square5, 30)[expected]
    assert np.all(shapely.dwithin(area, shapely.points(pts), TOL))
    # and the exact region lies inside: no noise, no bigger
    exact, _ = region(locate(square5, Rig.single(), [reading]))
    assert exact.difference(area.buffer(TOL)).area < 1e-6


def test_noise_bitangent_slit(maps_dir):
    """A sliver of wall seen through a notch vanishes on the line through both of its corners (lab.poly)."""
    ws = load_workspace(maps_dir / "fdml" / "lab.poly")
    assert_matches_reference(ws, 1.899, Noise(abs=0.05 * 1.899), n=30)


def test_relative_noise(square5):
    assert_matches_reference(square5, 2.0, Noise(rel=0.1))


# ----------------------------------------------------------------------
# the polygons
@pytest.mark.parametrize("reading,noise", [(0.3, None), (1.5, None), (3.0, None), (2.2, Noise(abs=0.2))])
def test_polygons_valid_and_within_tolerance_of_the_exact_curves(square5, reading, noise):
    result = locate(square5, Rig.single(), [reading], noise=noise)
    assert len(result.loci) > 0
    exact_pts, ring_pts = [], []
    for a in result.loci:
        poly = a.polygon()
        assert poly.is_valid, shapely.is_valid_reason(poly)
        assert a.area == pytest.approx(poly.area)
        # rings as documented: closed, exterior counter-clockwise, holes clockwise
        assert all(np.array_equal(r[0], r[-1]) for r in a.rings)
        assert [shapely.LinearRing(r).is_ccw for r in a.rings] == [True] + [False] * (len(a.rings) - 1)
        for c in a.curves:
            assert c["kind"] in ("line", "circle", "conchoid") and c["ring"] < len(a.rings)
            exact_pts.append(curve_points(c, 200))
        ring_pts.extend(a.rings)
    exact = np.vstack(exact_pts)
    rings = shapely.union_all([shapely.LineString(r) for r in ring_pts])
    # every exact boundary point is within the tolerance of a polygon ring ...
    assert shapely.distance(rings, shapely.points(exact)).max() <= TOL
    # ... and every ring point within the tolerance of the exact boundary (dense samples of it)
    dense = shapely.union_all([shapely.LineString(p) for p in exact_pts])
    assert shapely.distance(dense, shapely.points(np.vstack(ring_pts))).max() <= TOL + 1e-6


def test_tolerance_is_honoured(square5):
    fine = locate(square5, Rig.single(), [1.5], tolerance=1e-5)
    coarse = locate(square5, Rig.single(), [1.5], tolerance=1e-2)
    n_fine = sum(len(r) for a in fine.loci for r in a.rings)
    n_coarse = sum(len(r) for a in coarse.loci for r in a.rings)
    assert n_fine > 3 * n_coarse
    a, _ = region(fine)
    b, _ = region(coarse)
    assert shapely.hausdorff_distance(a.boundary, b.boundary) <= 1e-2 + 1e-5
    with pytest.raises(InputError, match="tolerance"):
        locate(square5, Rig.single(), [1.5], tolerance=0.0)


def test_witnesses_reproduce_the_reading(square5):
    for reading, noise in ((1.5, None), (3.0, None), (2.2, Noise(abs=0.2))):
        result = locate(square5, Rig.single(), [reading], noise=noise)
        lo, hi = (reading, reading) if noise is None else noise.interval(reading)
        assert result.stats["unverified_witnesses"] == 0
        for a in result.loci:
            x, y, th = a.pose()
            assert a.contains([x, y]) and square5.contains([x, y])
            d = simulate(square5, Rig.single(), (x, y, th))[0]
            assert lo - 1e-9 <= d <= hi + 1e-9
            w = a.witness()
            assert math.hypot(w.hits[0][0] - x - d * math.cos(th), w.hits[0][1] - y - d * math.sin(th)) < 1e-9


# ----------------------------------------------------------------------
# headings at a position
def _crossings(ws, p, reading, n=1 << 16):
    """Reference: headings where the first-hit distance crosses the reading within a continuous stretch (fine grid)."""
    theta = np.arange(n) * (2 * math.pi / n)
    r, e = AR.first_walls(np.asarray(ws.a, float), np.asarray(ws.b, float), np.asarray(p, float), theta)
    r1, e1 = np.roll(r, -1), np.roll(e, -1)
    cross = ((r - reading) * (r1 - reading) < 0) & (e == e1)
    return theta[cross] + 0.5 * (2 * math.pi / n), 2 * math.pi / n


def test_headings_match_the_reference_sweep(square5):
    rng = np.random.default_rng(3)
    pts = rng.uniform(-2, 2, (60, 2))
    pts = pts[square5.contains(pts)][:20]
    for p in pts:
        for reading in (0.6, 1.7):
            iv = headings(square5, p, reading)
            ref, step = _crossings(square5, p, reading)
            assert iv.shape[1] == 2 and np.all(iv[:, 0] == iv[:, 1])
            assert len(iv) == len(ref), (p, reading, iv[:, 0], ref)
            for th in iv[:, 0]:
                assert simulate(square5, Rig.single(), (p[0], p[1], th))[0] == pytest.approx(reading, abs=1e-9)
                assert np.min(np.abs(np.angle(np.exp(1j * (ref - th))))) <= step
            # consistent with the region: p reads the reading iff it has a heading for it
            assert (len(iv) > 0) == bool(AR.can_read(square5, p[None], reading)[0])


def test_headings_with_noise_are_intervals_of_readings_within_bounds(square5):
    rng = np.random.default_rng(4)
    pts = rng.uniform(-2, 2, (40, 2))
    pts = pts[square5.contains(pts)][:12]
    noise = Noise(abs=0.1)
    for p in pts:
        reading = 1.5
        lo, hi = noise.interval(reading)
        iv = headings(square5, p, reading, noise)
        grid_th = AR.headings_reading(square5, p, lo, hi, n=1 << 14)
        step = 2 * math.pi / (1 << 14)
        inside = np.zeros(len(grid_th), dtype=bool)
        for a, b in iv:
            t = np.mod(grid_th - a, 2 * math.pi)
            inside |= t <= (b - a) + step
            mid = 0.5 * (a + b)
            assert lo - 1e-9 <= simulate(square5, Rig.single(), (p[0], p[1], mid))[0] <= hi + 1e-9
        assert inside.all(), p


def test_headings_bad_input(square5):
    with pytest.raises(InputError, match="not in free space"):
        headings(square5, (0.0, 0.0), 1.0)
    with pytest.raises(InputError, match="reading"):
        headings(square5, (0.0, -1.5), -1.0)


# ----------------------------------------------------------------------
# the kernels against numpy references
@pytest.mark.parametrize("bound", [0.0, 0.1, 0.6])
def test_member_kernel_matches_reference(square5, bound):
    rng = np.random.default_rng(5)
    pts = rng.uniform(-2.1, 2.1, (1500, 2))
    for reading in (0.4, 1.3, 2.7):
        lo, hi = reading - bound, reading + bound
        got, hit, edge = kernels.member(square5, pts, lo, hi)
        assert np.array_equal(got, AR.can_read(square5, pts, lo, hi))
        # the hit is a wall point at a distance within the bounds, on the wall named
        d = np.hypot(*(hit[got] - pts[got]).T)
        assert np.all((d >= lo - 1e-9) & (d <= hi + 1e-9))
        a, b = square5.a[edge[got]], square5.b[edge[got]]
        cr = (b - a)[:, 0] * (hit[got] - a)[:, 1] - (b - a)[:, 1] * (hit[got] - a)[:, 0]
    assert np.all(np.abs(cr) <= 1e-9 * np.hypot(*(b - a).T))


def test_visibility_kernel_matches_casting_every_ray(square5):
    rng = np.random.default_rng(6)
    for p in rng.uniform(-2, 2, (40, 2)):
        if not square5.contains(p):
            continue
        radius = float(rng.uniform(0.3, 4.0))
        pieces, walls = kernels.visibility(square5, p[0], p[1], radius)
        assert pieces[0, 0] == pytest.approx(0.0) and pieces[-1, 1] == pytest.approx(2 * math.pi)
        assert np.allclose(pieces[1:, 0], pieces[:-1, 1])
        mid = 0.5 * (pieces[:, 0] + pieces[:, 1])
        dist, wall = AR.first_walls(square5.a, square5.b, p, mid)
        within = dist <= radius
        assert np.array_equal(walls >= 0, within)
        assert np.array_equal(walls[within], wall[within])


def assert_same_region(ws, full, other):
    """As many faces, as much area (within the tolerance along the boundary), and every grid point farther than the
    tolerance from both boundaries classified alike (point tests only: GEOS's overlays throw internally, which the
    sanitizer run cannot take)."""
    assert len(other) == len(full)
    pa, pb = full.polygons(), other.polygons()
    length = float(sum(p.boundary.length for p in pa))
    assert abs(sum(p.area for p in pa) - sum(p.area for p in pb)) <= 0.5 * TOL * length
    pts = grid(ws, 120)
    xy = shapely.points(pts)

    def inside(polys):
        return np.any([shapely.contains_xy(p, pts[:, 0], pts[:, 1]) for p in polys], axis=0) if len(polys) else np.zeros(len(pts), bool)

    def far(polys):
        return np.all([shapely.distance(p.boundary, xy) > TOL for p in polys], axis=0) if len(polys) else np.ones(len(pts), bool)

    sure = far(pa) & far(pb)
    assert np.array_equal(inside(pa)[sure], inside(pb)[sure])


def test_prune_kernel_cuts_only_arcs_with_region_points_on_both_sides():
    """Points just off each arc cut from a vertex circle, on both sides, can read the distance (by the reference
    sweep); the pieces kept are the rest of the circles, other curves are whole."""
    ws = office_map(150, seed=3)
    reading = 0.9
    cf, ci, kc, kt = kernels.curves(ws, reading, reading, 0, ws.n_edges, 1e-10)
    margin = 0.01
    cf2, ci2, kc2, kt2 = kernels.prune(ws, cf, ci, kc, kt, margin)
    assert np.all((kt2 > cf2[kc2, 8]) & (kt2 < cf2[kc2, 9]))
    circle = (ci[:, 0] == kernels.CIRCLE) & (ci[:, 1] == kernels.VERTEX)
    assert np.abs(cf[circle, 0:2] - ws.a[ci[circle, 3]]).max() == 0  # a circle's vertex is the start of edge `vertex`
    src, j = [], 0
    for k in range(len(cf)):
        while j < len(cf2) and np.array_equal(cf2[j, :8], cf[k, :8]) and np.array_equal(ci2[j], ci[k]) and cf[k, 8] <= cf2[j, 8] <= cf2[j, 9] <= cf[k, 9]:
            src.append(k)
            j += 1
    assert len(src) == len(cf2)
    src = np.array(src)
    first = np.searchsorted(src, np.arange(len(cf) + 1))
    whole = np.flatnonzero(~circle)
    assert np.all(first[whole + 1] - first[whole] == 1) and np.array_equal(cf2[first[whole]], cf[whole])
    pts, n_cut = [], 0
    for k in np.flatnonzero(circle):
        ends = [cf[k, 8]] + [v for r in range(first[k], first[k + 1]) for v in (cf2[r, 8], cf2[r, 9])] + [cf[k, 9]]
        for a, b in zip(ends[0::2], ends[1::2]):
            if b <= a:
                continue
            n_cut += 1
            t = np.linspace(a, b, 5)[1:-1]
            for r in (reading - 1e-6, reading + 1e-6):
                pts.append(cf[k, 0:2] + r * np.column_stack([np.cos(t), np.sin(t)]))
    assert n_cut > 20
    pts = np.concatenate(pts)
    assert AR.can_read(ws, pts, reading, reading).all()


@pytest.mark.parametrize("name,reading,bound", [("office", 0.6, 0.0), ("office", 1.3, 0.0), ("office", 0.9, 0.1), ("square5", 1.5, 0.0)])
def test_pruning_keeps_the_answer(square5, name, reading, bound):
    """The faces with the vertex circles pruned are those of the full arrangement: as many, the same region within
    the tolerance (pruning is off by default since a case where it is not: below)."""
    from rangeloc.areas import single_reading_area
    from rangeloc.loci import Query

    ws = office_map(150, seed=3) if name == "office" else square5
    query = Query(Rig.single(), (reading,), Noise(abs=bound) if bound else None)
    full, s_full = single_reading_area(ws, query, prune=False)
    pruned, s_pruned = single_reading_area(ws, query, prune=True)
    assert s_pruned["stretches"] < s_full["stretches"] if name == "office" else s_pruned["stretches"] <= s_full["stretches"]
    assert_same_region(ws, full, pruned)



TURTLEBOT3_READING = 0.491643395314182


@pytest.mark.parametrize("prune", [True, False])
def test_turtlebot3_world_hole_probed_outside_a_lens_the_polylines_miss(maps_dir, prune):
    """Found by tools/map_hunt.py's single-reading check on the shared maps turned and moved
    (and then on the map as given): ROS's turtlebot3_world at D = 0.4916 m, exact.  Positions
    close to the small pillars, whose circle of that radius encloses a pillar whole, read nothing.
    The vertex circles of two corners 0.98299 m apart (2D = 0.98329 m) cross as a lens 24 mm long
    and 0.3 mm deep, shallower than the chords' error: with the circles pruned, their polylines,
    sampled afresh, did not cross, the lens was in no face of its own, and the hole's probe, on
    the exact circle, lay in it and read in (449 of the random positions misclassified, the whole
    hole lost).  A probe now stands clear of every polyline, not only its face's."""
    from rangeloc.areas import single_reading_area
    from rangeloc.loci import Query

    ws = load_workspace(maps_dir / "ros" / "turtlebot3_world.yaml")
    block, _ = single_reading_area(ws, Query(Rig.single(), (TURTLEBOT3_READING,), None), prune=prune)
    assert_classified_like_membership_polygons(ws, list(block.polygons()), 12000, 0, TURTLEBOT3_READING)


def test_pruning_keeps_the_turtlebot3_world_hole(maps_dir):
    from rangeloc.areas import single_reading_area
    from rangeloc.loci import Query

    ws = load_workspace(maps_dir / "ros" / "turtlebot3_world.yaml")
    query = Query(Rig.single(), (TURTLEBOT3_READING,), None)
    full, _ = single_reading_area(ws, query, prune=False)
    pruned, _ = single_reading_area(ws, query, prune=True)
    assert_same_region(ws, full, pruned)


def test_pruning_keeps_willow_turned_and_far_from_origin(maps_dir):
    """Found by tools/map_hunt.py single 84 --turned: willow turned 45 degrees at (3000, -2000),
    D = 12.829 m +- 1 cm; with the vertex circles pruned 24 of 13,000 random positions were
    answered wrong (positions 0.2-0.7 m inside the region answered as out), without none.  A
    0.7 mm piece of the circle about vertex 3644 between an in-face and an out-face was pruned:
    pole 4712 hides part of wall 3643 (its conchoid onto that wall crosses the circle there),
    and the pruning argument assumes the vertex's walls seen.  Circles of vertices whose walls
    carry a conchoid are now kept whole."""
    from rangeloc.areas import single_reading_area
    from rangeloc.loci import Query

    ws = transformed(load_workspace(maps_dir / "ros" / "willow.yaml"), math.radians(45.0), (3000.0, -2000.0), "willow far")
    reading, noise = 12.829067326248028, Noise(abs=0.01)
    pts = np.array([[2987.0976612972277, -1965.9163235581866], [2986.1734486040095, -1966.7906388893239]])
    assert AR.can_read(ws, pts, *noise.interval(reading)).tolist() == [True, True]
    block, _ = single_reading_area(ws, Query(Rig.single(), (reading,), noise), prune=True)
    area = shapely.union_all(list(block.polygons()))
    assert shapely.contains_xy(area, pts[:, 0], pts[:, 1]).tolist() == [True, True]


def test_pruning_keeps_stata_basement_turned_and_far_from_origin(maps_dir):
    """tools/map_hunt.py single 85 --turned: stata_basement turned 45 degrees at (3000, -2000),
    D = 10.807 m +- 1 cm, a position inside the region answered as out with the circles pruned."""
    from rangeloc.areas import single_reading_area
    from rangeloc.loci import Query

    ws = transformed(load_workspace(maps_dir / "ros" / "stata_basement.yaml"), math.radians(45.0), (3000.0, -2000.0), "stata far")
    reading, noise = 10.807409895455935, Noise(abs=0.01)
    pt = np.array([[3001.410517376833, -2003.082073131674]])
    assert AR.can_read(ws, pt, *noise.interval(reading)).tolist() == [True]
    block, _ = single_reading_area(ws, Query(Rig.single(), (reading,), noise), prune=True)
    area = shapely.union_all(list(block.polygons()))
    assert shapely.contains_xy(area, pt[:, 0], pt[:, 1]).tolist() == [True]


def test_willow_turned_probe_clear_of_a_polyline_of_another_face(maps_dir):
    """ROS's willow turned 30 degrees about the origin, D = 1.3003 m exact: a position 16 mm inside
    the region was answered as out (tools/map_hunt.py single 83 --turned); fixed with the probes'
    clearance from every polyline (above)."""
    ws = transformed(load_workspace(maps_dir / "ros" / "willow.yaml"), math.radians(30.0), (0.0, 0.0), "willow turned")
    reading = 1.3003310932056946
    res = locate(ws, Rig.single(), [reading])
    pt = np.array([[9.462068862918326, 23.268527887875102]])
    assert AR.can_read(ws, pt, reading).tolist() == [True]
    area, _ = region(res)
    assert shapely.contains_xy(area, pt[:, 0], pt[:, 1]).tolist() == [True]


@pytest.mark.parametrize("reading,bound", [(0.8, 0.0), (4.0, 0.0), (7.5, 0.0), (4.0, 0.3)])
def test_member_kernel_is_the_reference_at_long_readings(reading, bound):
    """The membership predicate (which looks only at the grid cells that meet the annulus [R_lo, R_hi], skipping
    those inside its inner disc) classifies random points as the reference sweep does."""
    ws = office_map(300, seed=4)
    rng = np.random.default_rng(23)
    x0, y0, x1, y1 = ws.bounds
    pts = np.column_stack([rng.uniform(x0, x1, 400), rng.uniform(y0, y1, 400)])
    pts = pts[ws.contains(pts)]
    lo, hi = reading - bound, reading + bound
    inside, hit, _ = kernels.member(ws, pts, lo, hi)
    assert 0.05 < inside.mean() < 0.995
    assert np.array_equal(inside, AR.can_read(ws, pts, lo, hi))
    d = np.hypot(*(hit[inside] - pts[inside]).T)
    assert np.all((d >= lo * (1 - 1e-9)) & (d <= hi * (1 + 1e-9)))

def test_split_kernel_polylines_are_within_the_chord_tolerance(square5):
    """Each stretch's polyline stays within the chord error of its exact curve between its ends, and its exact
    piece ends within twice that of its polyline's ends (a vertex is where the chords cross; the exact root
    is kept when it lies that close): within the tolerance, both ways (dense evaluation)."""
    chord = 5e-4
    for reading, lo, hi in ((1.5, 1.5, 1.5), (2.2, 2.0, 2.4)):
        cf, ci, kc, kt = kernels.curves(square5, lo, hi, 0, square5.n_edges, 1e-12)
        curve, t0, t1, p0, p1, lines, line_t, starts, counters = kernels.splits(cf, ci, kc, kt, chord, 1e-8, 1e-11)
        assert counters[0] > 0
        for k in range(0, len(curve), 7):
            pts = lines[starts[k]:starts[k + 1]]
            ts = line_t[starts[k]:starts[k + 1]]
            c = {"kind": kernels.KINDS[ci[curve[k], 0]], "range": [t0[k], t1[k]]}
            geo = cf[curve[k]]
            c.update(origin=geo[0:2], direction=geo[2:4], center=geo[0:2], radius=geo[4], pole=geo[0:2], normal=geo[5:7],
                     offset=geo[7] + geo[5:7] @ geo[0:2], distance=geo[4])
            if t1[k] > t0[k]:
                dense = curve_points(c, 400)
                line = shapely.LineString(pts) if len(pts) > 1 else shapely.Point(pts[0])
                d = shapely.distance(line, shapely.points(dense))
                assert d.max() <= 2 * chord + 1e-9
                back = shapely.distance(shapely.LineString(dense), shapely.points(pts))
                assert back.max() <= 2 * chord + 1e-9
            # interior polyline points lie on the curve at their parameters
            for q, t in zip(pts[1:-1], ts[1:-1]):
                c["range"] = [t, t]
                assert np.hypot(*(curve_points(c, 1)[0] - q)) < 1e-9


# ----------------------------------------------------------------------
# the answer's forms
def test_json_columns_and_objects_agree(square5):
    result = locate(square5, Rig.single(), [3.0], noise=Noise(abs=0.01))
    doc = result.to_json()
    assert doc["query"]["noise"] == {"abs": 0.01, "rel": 0.0, "angle": 0.0}
    json.dumps(doc)
    loci = doc["loci"]
    assert len(loci) == len(result.loci) > 1
    for d, a in zip(loci, result.loci):
        assert set(d) == {"kind", "edges", "coordinates", "tolerance", "area", "curves", "witness"}
        assert d["kind"] == "area" and d["tolerance"] == TOL and d["area"] == pytest.approx(a.area)
        assert len(d["coordinates"]) == len(a.rings)
        poly = shapely.Polygon(d["coordinates"][0], d["coordinates"][1:])
        assert poly.is_valid and poly.area == pytest.approx(d["area"])
        assert d["witness"]["position"] == list(a.pose()[:2])
    cols = result.arrays()["area"]
    assert len(cols["area"]) == len(loci) and cols["face_ring_start"][-1] == len(cols["ring_start"]) - 1
    again = AreaBlock.of(list(result.loci)).to_json()
    assert again == loci


def test_block_take_keeps_faces(square5):
    block = locate(square5, Rig.single(), [3.0]).loci.blocks[0]
    part = block.take(np.array([2, 0]))
    assert len(part) == 2
    assert part.to_json()[0] == block.to_json()[2] and part.to_json()[1] == block.to_json()[0]


def test_rig_single_and_rejections(square5):
    rig = Rig.single()
    assert len(rig) == 1 and rig.angles.tolist() == [0.0]
    with pytest.raises(InputError, match="readings"):
        locate(square5, rig, [1.0, 2.0])
    with pytest.raises(InputError, match="tightness applies to two or more readings"):
        locate(square5, rig, [1.0], noise=Noise(abs=0.1), tightness=0.01)
    with pytest.raises(InputError, match="single reading"):
        locate(square5, Rig.rotating(1.0), [1.0, 1.0], tolerance=1e-3)
    with pytest.raises(InputError, match="two-dimensional"):
        locate(square5, Rig.from_beams([((0, 0), 0.0), ((0.5, 0), 0.0)]), [1.0, 0.5])


def test_geojson_polygons(square5):
    from rangeloc.io.export import result_to_geojson

    result = locate(square5, Rig.single(), [3.0])
    doc = result_to_geojson(result)
    assert len(doc["features"]) == len(result.loci)
    for f, a in zip(doc["features"], result.loci):
        assert f["geometry"]["type"] == "Polygon"
        assert shapely.geometry.shape(f["geometry"]).area == pytest.approx(a.area)
        assert f["properties"]["kind"] == "area" and f["properties"]["area"] == pytest.approx(a.area)


def test_plot_fills_the_areas(square5, tmp_path):
    from PIL import Image

    from rangeloc.plot import data_to_pixel, render_result, save_figure

    result = locate(square5, Rig.single(), [3.0])
    fig = render_result(square5, result, dpi=100, size=(6, 6))
    out = save_figure(fig, tmp_path / "area.png")
    img = np.asarray(Image.open(out).convert("RGB")).astype(int)
    ax = fig.axes[0]
    a = max(result.loci, key=lambda l: l.area)
    # points well inside the largest face (away from its boundary, where outlines and the witness are drawn)
    core = a.polygon().buffer(-0.05)
    pts = grid(square5, 25)
    pts = pts[shapely.contains_xy(core, pts[:, 0], pts[:, 1])]
    assert len(pts) > 5
    px = np.array([img[int(r), int(c)] for c, r in data_to_pixel(ax, pts)])
    # the area's colour (orange, translucent over grey): red channel well above blue, for nearly all
    assert np.mean(px[:, 0] - px[:, 2] > 60) > 0.75, px
    outside = np.array([0.0, 0.0])  # inside the central obstacle: white
    c, r = data_to_pixel(ax, outside)
    assert np.all(img[int(r), int(c)] > 240)


# ----------------------------------------------------------------------
# the command line
def test_cli_single_reading(capsys, square5, tmp_path):
    from rangeloc.cli import main

    src = tmp_path / "square5.geojson"
    src.write_text(json.dumps(square5.to_geojson()))
    code = main(["locate", str(src), "--d1", "3", "--noise", "0.01", "--json", str(tmp_path / "a.json"),
                 "--geojson", str(tmp_path / "a.geojson")])
    out = capsys.readouterr().out
    assert code == 0 and "area" in out and "± 0.01 m" in out
    doc = json.loads((tmp_path / "a.json").read_text())
    assert doc["loci"] and all(l["kind"] == "area" for l in doc["loci"])
    assert doc["query"]["noise"]["abs"] == 0.01
    # simulate's hint (--readings D) is a single reading for locate too: the same answer
    assert main(["simulate", str(src), "--pose", "0,-1.5,30"]) == 0
    hint = capsys.readouterr().out.strip().splitlines()[-1]
    assert hint.startswith("--readings ")
    assert main(["locate", str(src), *hint.split(), "--json", str(tmp_path / "b.json")]) == 0
    capsys.readouterr()
    got = json.loads((tmp_path / "b.json").read_text())
    expected = locate(square5, Rig.single(), simulate(square5, Rig.single(), (0.0, -1.5, math.radians(30.0))))
    assert [l["area"] for l in got["loci"]] == pytest.approx([a.area for a in expected.loci], rel=1e-6) and got["loci"]  # (12 digits)


def test_noise_one_reading_areas_two_readings_regions(capsys, square5, tmp_path):
    """One set of noise flags: a single reading's answer is areas, two readings' answer is regions (rangeloc.regions)."""
    from rangeloc.cli import main

    pose = (0.0, -1.5, math.radians(30.0))
    one = simulate(square5, Rig.single(), pose)
    two = simulate(square5, Rig.rotating(math.radians(90.0)), pose)
    noise = Noise(abs=0.02)
    areas = locate(square5, Rig.single(), one, noise=noise)
    assert areas.loci and {l.kind for l in areas.loci} == {"area"}
    assert any(a.contains(pose[:2]) for a in areas.loci)
    regions = locate(square5, Rig.rotating(math.radians(90.0)), two, noise=noise)
    assert regions.loci and {l.kind for l in regions.loci} == {"region"}
    src = tmp_path / "square5.geojson"
    src.write_text(json.dumps(square5.to_geojson()))
    for argv, kind in ((["--d1", repr(float(one[0]))], "area"), (["--alpha", "90", "--d1", repr(float(two[0])), "--d2", repr(float(two[1]))], "region")):
        out = tmp_path / f"{kind}.json"
        assert main(["locate", str(src), *argv, "--noise", "0.02", "--json", str(out)]) == 0
        doc = json.loads(out.read_text())
        assert doc["loci"] and {l["kind"] for l in doc["loci"]} == {kind} and doc["query"]["noise"]["abs"] == 0.02
    capsys.readouterr()


@pytest.mark.parametrize(
    "argv,message",
    [
        (("--d1", "1", "--d2", "1"), "give the turn of beam 2 with --alpha"),
        (("--d1", "1", "--t", "0.1,0"), "give the turn of beam 2 with --alpha"),
        (("--readings", "1,2"), "give the turn of beam 2 with --alpha"),
        (("--alpha", "30", "--d1", "1"), "missing reading --d2 for a rig of 2 beams"),
        ((), "missing reading --d1 for a rig of 1 beam"),
        (("--d1", "1", "--noise", "-0.1"), "noise abs must be a finite non-negative"),
        (("--d1", "1", "--noise-rel", "1.5"), "relative noise must be below 1"),
        (("--d1", "1", "--tolerance", "0"), "--tolerance must be a positive distance"),
        (("--d1", "1", "--noise", "0.1", "--tightness", "0.01"), "--tightness applies to two or more readings"),
        (("--d1", "1", "--noise", "0.1", "--angle-noise", "1"), "a single reading (--d1 alone) has none"),
        (("--d1", "1", "--alpha", "30", "--d2", "1", "--tolerance", "0.01"), "single reading"),
        (("--d1", "-1"), "reading d1 must be a positive distance"),
    ],
)
def test_cli_errors_one_line_exit_2(capsys, square5, tmp_path, argv, message):
    from rangeloc.cli import main

    src = tmp_path / "square5.geojson"
    src.write_text(json.dumps(square5.to_geojson()))
    code = main(["locate", str(src), *argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("rangeloc: error: "), err
    assert message in err[0], err[0]
