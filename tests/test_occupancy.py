"""ROS map_server occupancy grids: reading, classification, conversion, cache and CLI (issue #5)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from PIL import Image
from shapely.geometry import MultiPolygon, Polygon

from conftest import MAPS
from rangeloc import Rig, Workspace, load_workspace, locate, simulate
from rangeloc.cli import main
from rangeloc.errors import MapError
from rangeloc.io import occupancy as occ
from rangeloc.loci import EllipticArc, Segment

ROS = MAPS / "ros"
ROS_MAPS = sorted(p.stem for p in ROS.glob("*.yaml"))


@pytest.fixture(autouse=True)
def _private_cache(tmp_path, monkeypatch):
    """Every test gets its own on-disk cache and an empty in-process cache."""
    monkeypatch.setenv(occ.CACHE_ENV, str(tmp_path / "cache"))
    occ.clear_memory_cache()
    yield
    occ.clear_memory_cache()


@pytest.fixture(scope="module")
def converted():
    """Default conversions of the shared maps, done once per module (without caches)."""
    out = {}

    def get(name: str):
        if name not in out:
            out[name] = occ.convert_occupancy(ROS / f"{name}.yaml", cache=False)
        return out[name]

    return get


def write_map(tmp_path: Path, pixels, name: str = "m", image_name: str | None = None, **fields) -> Path:
    """A map_server map in tmp_path: ``pixels`` (uint8 array) saved as PNG and a YAML beside it."""
    arr = np.asarray(pixels, dtype=np.uint8)
    image_name = image_name or f"{name}.png"
    Image.fromarray(arr).save(tmp_path / image_name)
    meta = {
        "image": image_name,
        "resolution": 0.1,
        "origin": [0.0, 0.0, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    meta.update(fields)
    lines = [f"{k}: {json.dumps(v) if not isinstance(v, str) else v}" for k, v in meta.items() if v is not None]
    path = tmp_path / f"{name}.yaml"
    path.write_text("\n".join(lines) + "\n")
    return path


def room(h: int = 20, w: int = 30, wall: int = 0, free: int = 254) -> np.ndarray:
    """A free rectangle inside a one-cell wall."""
    a = np.full((h, w), free, np.uint8)
    a[0, :] = a[-1, :] = a[:, 0] = a[:, -1] = wall
    return a


def polygons(geom) -> list[Polygon]:
    return list(geom.geoms) if isinstance(geom, MultiPolygon) else [geom]


# ----------------------------------------------------------------------
# the shared maps
@pytest.mark.parametrize("name", ROS_MAPS)
def test_shared_map_converts(name, converted):
    geom, stats = converted(name)
    res = stats.resolution
    assert geom.geom_type in ("Polygon", "MultiPolygon")
    assert geom.is_valid, shapely.is_valid_reason(geom)
    assert stats.tolerance == pytest.approx(0.5 * res)
    assert stats.min_area == pytest.approx(4 * res * res)
    # Fidelity: cells back on the grid, and the walls against the cell edges.
    assert stats.iou >= 0.98
    assert stats.max_vertex_deviation <= stats.tolerance + res
    assert stats.hausdorff <= stats.tolerance + res
    # No speckle left.
    for p in polygons(geom):
        assert p.area >= stats.min_area
        for h in p.interiors:
            assert Polygon(h).area >= stats.min_area
        assert p.exterior.is_ccw and not any(h.is_ccw for h in p.interiors)
    ws = Workspace.from_shapely(geom, source=name)
    assert ws.n_edges == stats.edges
    assert sum(len(p) - 1 for p in ws.rings) == stats.holes
    assert stats.area == pytest.approx(geom.area)
    assert stats.polygons == 1 and stats.keep == "largest"


def test_shared_map_figures_are_honest(converted):
    """The stats are measured, not asserted: recompute the IoU independently."""
    geom, stats = converted("turtlebot3_world")
    grid = occ.read_occupancy(ROS / "turtlebot3_world.yaml")
    from skimage import measure

    labels = measure.label(grid.free, connectivity=1)
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    kept = labels == sizes.argmax()
    rows, cols = np.mgrid[0 : kept.shape[0], 0 : kept.shape[1]]
    centres = grid.cell_centers(rows, cols)
    inside = shapely.contains_xy(geom, centres[..., 0], centres[..., 1])
    assert stats.iou == pytest.approx((inside & kept).sum() / (inside | kept).sum())
    assert stats.kept_cells == kept.sum()


def _expected_transform(meta_path: Path):
    """Grid cell coordinates -> map metres, computed here from the YAML text alone."""
    import yaml

    m = yaml.safe_load(meta_path.read_text())
    x0, y0, yaw = m["origin"]
    r = m["resolution"]
    c, s = math.cos(yaw), math.sin(yaw)

    def to_map(gx, gy):
        gx, gy = np.asarray(gx, float), np.asarray(gy, float)
        return np.stack([x0 + r * (c * gx - s * gy), y0 + r * (s * gx + c * gy)], axis=-1)

    def to_grid(x, y):
        dx, dy = (np.asarray(x, float) - x0) / r, (np.asarray(y, float) - y0) / r
        return np.stack([c * dx + s * dy, -s * dx + c * dy], axis=-1)

    return to_map, to_grid


def test_stata_basement_yaw_is_applied(converted):
    path = ROS / "stata_basement.yaml"
    geom, stats = converted("stata_basement")
    to_map, to_grid = _expected_transform(path)
    H, W = stats.height, stats.width
    # yaw 3.14 turns the map (almost) half a turn about the origin (25.9, 48.5): the
    # image's top-right corner lands near (25.9 - 87.2, 48.5 - 65.5), far left and below.
    top_right = to_map(W, H)
    assert top_right[0] == pytest.approx(25.9 - W * 0.0504 * 1.0, abs=0.2)
    assert top_right[1] == pytest.approx(48.5 - H * 0.0504, abs=0.2)
    footprint = Polygon(to_map([0, W, W, 0], [0, 0, H, H]))
    assert footprint.buffer(1e-6).covers(geom)
    x0, y0, x1, y1 = geom.bounds
    assert x1 <= 25.9 + 1e-6 and y1 <= 48.5 + 0.2 and x0 < -50  # would be x >= 25.9 without the yaw

    # Exactly: every vertex maps back to the middle of a cell edge, and the extreme
    # vertices to the edges of the kept cells' bounding box (pixel-exact placement).
    g_exact, _ = occ.convert_occupancy(path, tolerance=0.0, cache=False)
    back = to_grid(*shapely.get_coordinates(g_exact).T)
    frac = np.abs(back - np.round(2 * back) / 2)
    assert frac.max() < 1e-6
    half = np.abs(back - np.floor(back) - 0.5) < 1e-6
    assert np.all(half.sum(axis=1) == 1)  # one coordinate on a cell line, the other half-way
    grid = occ.read_occupancy(path)
    from skimage import measure

    labels = measure.label(grid.free, connectivity=1)
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    rows, cols = np.nonzero(labels == sizes.argmax())
    assert back[:, 0].min() == pytest.approx(cols.min(), abs=1e-6)
    assert back[:, 0].max() == pytest.approx(cols.max() + 1, abs=1e-6)
    assert back[:, 1].min() == pytest.approx(H - rows.max() - 1, abs=1e-6)
    assert back[:, 1].max() == pytest.approx(H - rows.min(), abs=1e-6)


def test_rotated_origin_corner_pixel(tmp_path):
    """The top-left pixel of an all-free image under yaw 3.14 lands where the formula says."""
    a = np.full((6, 8), 254, np.uint8)
    path = write_map(tmp_path, a, resolution=0.5, origin=[25.9, 48.5, 3.14])
    geom, _ = occ.convert_occupancy(path, tolerance=0.0, cache=False)
    c, s = math.cos(3.14), math.sin(3.14)
    H = 6

    def to_map(gx, gy):
        return np.array([25.9 + 0.5 * (c * gx - s * gy), 48.5 + 0.5 * (s * gx + c * gy)])

    verts = shapely.get_coordinates(geom)
    # Marching squares cuts each image corner between the mid-points of its two outer edges.
    for gx, gy in [(0.5, H), (0.0, H - 0.5), (8 - 0.5, 0.0), (8.0, 0.5)]:
        want = to_map(gx, gy)
        assert np.hypot(*(verts - want).T).min() < 1e-9
    assert geom.area == pytest.approx(0.25 * (6 * 8 - 4 * 0.125))


def test_metadata_of_a_shared_map():
    meta = occ.read_map_yaml(ROS / "stata_basement.yaml")
    assert meta.origin == (25.9, 48.5, 3.14) and meta.resolution == 0.0504
    assert meta.image == ROS / "stata_basement.png" and meta.image.exists()
    assert meta.mode == "trinary" and meta.negate is False
    assert (meta.occupied_thresh, meta.free_thresh) == (0.65, 0.196)
    T = meta.transform
    np.testing.assert_allclose(T @ [0, 0, 1], [25.9, 48.5, 1])
    with pytest.raises(MapError, match="free_thresh"):
        occ.MapMetadata(image=Path("x.pgm"), resolution=0.1, origin=(0, 0, 0), free_thresh=0.9, source="m.yaml")


def test_workspace_load_dispatches_yaml():
    ws = load_workspace(ROS / "turtlebot3_world.yaml")
    assert ws.n_edges > 50 and ws.source.endswith("turtlebot3_world.yaml")
    ws2 = load_workspace(ROS / "turtlebot3_world.yaml", tolerance=0.1)
    assert ws2.n_edges < ws.n_edges


# ----------------------------------------------------------------------
# classification rules
def test_trinary_threshold_sides(tmp_path):
    # free_thresh 0.2 <-> v = 204 exactly, occupied_thresh 0.6 <-> v = 102 exactly.
    row = np.array([[0, 101, 102, 103, 203, 204, 205, 255]], np.uint8)
    path = write_map(tmp_path, row, occupied_thresh=0.6, free_thresh=0.2)
    grid = occ.read_occupancy(path)
    assert grid.data.tolist() == [[100, 100, -1, -1, -1, -1, 0, 0]]
    assert grid.free.tolist() == [[False] * 6 + [True] * 2]


def test_negate_and_ros_defaults(tmp_path):
    row = np.array([[0, 205, 254, 255]], np.uint8)
    grid = occ.read_occupancy(write_map(tmp_path, row, name="a"))
    assert grid.data.tolist() == [[100, -1, 0, 0]]  # 205 is ROS's "unknown" grey
    grid = occ.read_occupancy(write_map(tmp_path, row, name="b", negate=1))
    assert grid.data.tolist() == [[0, 100, 100, 100]]
    grid = occ.read_occupancy(write_map(tmp_path, row, name="c", negate=True))
    assert grid.data.tolist() == [[0, 100, 100, 100]]


def test_rgb_channels_are_averaged(tmp_path):
    px = np.array([[[255, 255, 0], [254, 254, 254], [0, 0, 255], [210, 250, 250]]], np.uint8)
    grid = occ.read_occupancy(write_map(tmp_path, px))
    # means 170 (p = 0.33), 254, 85 (p = 0.67), 236.7
    assert grid.data.tolist() == [[-1, 0, 100, 0]]


def test_alpha_rules(tmp_path):
    px = np.array([[[254, 254, 254, 255], [254, 254, 254, 0], [0, 0, 0, 0], [180, 180, 180, 128]]], np.uint8)
    # trinary (ROS 1 / Nav2): alpha averaged with the colour.
    grid = occ.read_occupancy(write_map(tmp_path, px, name="t"))
    assert grid.data.tolist() == [[0, -1, 100, -1]]
    # scale: not fully opaque is unknown; otherwise 1..99 between the thresholds.
    grid = occ.read_occupancy(write_map(tmp_path, px, name="s", mode="scale"))
    assert grid.data.tolist() == [[0, -1, -1, -1]]
    grey = np.array([[0, 128, 254]], np.uint8)
    grid = occ.read_occupancy(write_map(tmp_path, grey, name="s2", mode="scale"))
    p = (255 - 128) / 255
    assert grid.data.tolist() == [[100, int(1 + 98 * (p - 0.196) / (0.65 - 0.196)), 0]]


def test_raw_mode(tmp_path):
    row = np.array([[0, 19, 20, 50, 100, 101, 255]], np.uint8)
    grid = occ.read_occupancy(write_map(tmp_path, row, mode="raw"))
    assert grid.data.tolist() == [[0, 19, 20, 50, 100, -1, -1]]
    assert grid.free.tolist() == [[True, True, False, False, False, False, False]]


def test_grey_alpha_and_palette_images(tmp_path):
    la = np.zeros((4, 4, 2), np.uint8)
    la[..., 0] = 254
    la[..., 1] = 255
    Image.fromarray(la, "LA").save(tmp_path / "la.png")
    path = write_map(tmp_path, room(), name="la", image_name="la.png")
    Image.fromarray(la, "LA").save(tmp_path / "la.png")  # overwrite with the LA image
    assert occ.read_occupancy(path).free.all()
    pal = Image.fromarray(room()).convert("P")
    path = write_map(tmp_path, room(), name="pal", image_name="pal.png")
    pal.save(tmp_path / "pal.png")
    assert occ.read_occupancy(path).free.sum() == 18 * 28


# ----------------------------------------------------------------------
# conversion options
def two_rooms() -> np.ndarray:
    a = np.zeros((20, 41), np.uint8)
    a[1:19, 1:25] = 254  # 18 x 24 cells, x in [0.1, 2.5]
    a[1:11, 27:40] = 254  # 10 x 13 cells, x in [2.7, 4.0], y in [0.9, 1.9]
    return a


def test_keep_choices(tmp_path):
    path = write_map(tmp_path, two_rooms())
    g, s = occ.convert_occupancy(path, cache=False)
    # Douglas-Peucker may move a wall by up to the tolerance (0.05 m here).
    assert g.geom_type == "Polygon" and abs(g.area - 0.01 * 18 * 24) <= 0.05 * 2 * (1.8 + 2.4)
    g, s = occ.convert_occupancy(path, tolerance=0.0, cache=False)
    assert g.geom_type == "Polygon" and g.area == pytest.approx(0.01 * (18 * 24 - 0.5), rel=1e-9)
    g, s = occ.convert_occupancy(path, keep="all", cache=False)
    assert g.geom_type == "MultiPolygon" and len(g.geoms) == 2 and s.polygons == 2
    g, s = occ.convert_occupancy(path, keep=(3.3, 1.5), tolerance=0.0, cache=False)
    assert g.geom_type == "Polygon" and g.area == pytest.approx(0.01 * (10 * 13 - 0.5), rel=1e-9)
    assert s.keep == "3.3,1.5"
    with pytest.raises(MapError, match="not in a free cell"):
        occ.convert_occupancy(path, keep=(2.6, 1.0), cache=False)
    with pytest.raises(MapError, match="outside the map"):
        occ.convert_occupancy(path, keep=(-1.0, 1.0), cache=False)
    with pytest.raises(MapError, match="keep must be"):
        occ.convert_occupancy(path, keep="biggest", cache=False)


def test_speckles_dropped_thin_walls_kept(tmp_path):
    a = room(40, 60)
    a[5, 5] = 0  # a one-cell speckle
    a[10:12, 10:12] = 0  # 2 x 2: traced area 3.5 cells < 4
    a[20:23, 20:23] = 0  # 3 x 3: traced area 8.5 cells
    a[30, 10:50] = 0  # a thin wall, one cell wide: Douglas-Peucker must not flatten it away
    path = write_map(tmp_path, a)
    g, s = occ.convert_occupancy(path, cache=False)
    assert len(g.interiors) == 2 and s.dropped_holes == 2
    areas = sorted(Polygon(h).area / 0.01 for h in g.interiors)
    assert 4 <= areas[0] <= 8.5 + 1e-9  # the 3 x 3 block (traced: 8.5 cells)
    assert areas[1] >= 0.5 * (40 - 0.25)  # the wall keeps at least half its traced area
    assert s.hausdorff <= s.tolerance + 0.1
    ws = Workspace.from_shapely(g)
    # A ray down from (3, 2) is stopped by the wall (image row 30: y in [0.9, 1.0] m),
    # not by the room's bottom wall at y = 0.1 m.
    d = simulate(ws, Rig.rotating(math.pi), (3.0, 2.0, 1.5 * math.pi))
    assert d[0] == pytest.approx(1.0, abs=0.06)
    g, s = occ.convert_occupancy(path, min_area=10 * 0.01, cache=False)
    assert len(g.interiors) == 1  # the wall only
    g, s = occ.convert_occupancy(path, min_area=0.0, tolerance=0.0, cache=False)
    assert len(g.interiors) == 4


def test_no_free_region_big_enough(tmp_path):
    a = np.zeros((10, 10), np.uint8)
    a[4, 4] = 254
    path = write_map(tmp_path, a)
    with pytest.raises(MapError, match="min_area"):
        occ.convert_occupancy(path, cache=False)
    g, _ = occ.convert_occupancy(path, min_area=0.0, tolerance=0.0, cache=False)
    assert g.area == pytest.approx(0.5 * 0.01)  # the traced diamond of one cell


def test_tolerance_reduces_edges(converted):
    _, s_default = converted("willow")
    _, s_coarse = occ.convert_occupancy(ROS / "willow.yaml", tolerance=0.15, cache=False)
    assert s_coarse.edges < 0.8 * s_default.edges
    assert s_coarse.hausdorff <= 0.15 + 0.1
    with pytest.raises(MapError, match="tolerance"):
        occ.convert_occupancy(ROS / "willow.yaml", tolerance=-1, cache=False)


# ----------------------------------------------------------------------
# cache
def test_cache_memory_then_disk(tmp_path, monkeypatch):
    path = write_map(tmp_path, room())
    g1, s1 = occ.convert_occupancy(path)
    assert not s1.cached
    g2, s2 = occ.convert_occupancy(path)
    assert s2.cached and g2.equals_exact(g1, 0)
    occ.clear_memory_cache()
    files = list((tmp_path / "cache").glob("occupancy-*.json"))
    assert len(files) == 1
    g3, s3 = occ.convert_occupancy(path)
    assert s3.cached and g3.equals_exact(g1, 0) and s3.iou == s1.iou
    # Other options, other entry.
    _, s4 = occ.convert_occupancy(path, tolerance=0.2)
    assert not s4.cached
    # Other image bytes, other entry.
    a = room()
    a[5, 5] = 0
    Image.fromarray(a).save(tmp_path / "m.png")
    _, s5 = occ.convert_occupancy(path)
    assert not s5.cached
    # A corrupt entry is ignored and rewritten.
    occ.clear_memory_cache()
    for f in (tmp_path / "cache").glob("occupancy-*.json"):
        f.write_text("{not json")
    _, s6 = occ.convert_occupancy(path)
    assert not s6.cached
    occ.clear_memory_cache()
    _, s7 = occ.convert_occupancy(path)
    assert s7.cached


def test_cache_is_pruned(tmp_path, monkeypatch):
    monkeypatch.setattr(occ, "CACHE_MAX_ENTRIES", 3)
    path = write_map(tmp_path, room())
    for k in range(5):
        occ.convert_occupancy(path, tolerance=0.01 * k)
    assert len(list((tmp_path / "cache").glob("occupancy-*.json"))) == 3


def test_cache_location(tmp_path, monkeypatch):
    monkeypatch.delenv(occ.CACHE_ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert occ.cache_dir() == tmp_path / "xdg" / "rangeloc"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert occ.cache_dir() == tmp_path / "home" / ".cache" / "rangeloc"
    monkeypatch.setenv(occ.CACHE_ENV, "")
    assert occ.cache_dir() is None
    path = write_map(tmp_path, room())
    occ.convert_occupancy(path)
    assert not (tmp_path / "home" / ".cache").exists()


def test_cache_hit_skips_image_libraries(tmp_path):
    """A cached `rangeloc locate map.yaml` does not pay for the image stack."""
    import subprocess
    import sys

    path = write_map(tmp_path, room())
    env = {**__import__("os").environ, occ.CACHE_ENV: str(tmp_path / "cache")}
    code = (
        "import sys; from rangeloc import load_workspace; load_workspace(sys.argv[1]); "
        "print('skimage' in sys.modules)"
    )
    first = subprocess.run([sys.executable, "-c", code, str(path)], env=env, capture_output=True, text=True, check=True)
    second = subprocess.run([sys.executable, "-c", code, str(path)], env=env, capture_output=True, text=True, check=True)
    assert first.stdout.split() == ["True"]
    assert second.stdout.split() == ["False"]  # scikit-image (and scipy.ndimage) cost ~0.5 s to import


# ----------------------------------------------------------------------
# CLI convert
def test_cli_convert_formats(tmp_path, capsys):
    src = ROS / "turtlebot3_world.yaml"
    out = tmp_path / "tb3.geojson"
    assert main(["convert", str(src), "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    for word in ("edges", "holes", "area", "IoU", "Hausdorff"):
        assert word in printed
    feature = json.loads(out.read_text())
    assert feature["type"] == "Feature" and feature["geometry"]["type"] == "Polygon"
    props = feature["properties"]
    assert props["source"] == str(src) and props["resolution"] == 0.05 and props["tolerance"] == 0.025
    assert props["iou"] >= 0.98
    ws = load_workspace(out)
    assert ws.n_edges == props["edges"]

    txt = tmp_path / "tb3.txt"
    assert main(["convert", str(src), "-o", str(txt)]) == 0
    assert load_workspace(txt).n_edges == ws.n_edges
    fdml = tmp_path / "tb3.fdml.json"
    assert main(["convert", str(src), "-o", str(fdml), "--tolerance", "0.05"]) == 0
    scene = json.loads(fdml.read_text())
    assert "scene_boundary" in scene and len(scene["holes"]) == 9
    other = tmp_path / "scene.out"
    assert main(["convert", str(src), "-o", str(other), "--format", "fdml"]) == 0
    assert "scene_boundary" in json.loads(other.read_text())
    # Any map format in: GeoJSON to the paper's text format (no grid, so no fidelity figures).
    capsys.readouterr()
    back = tmp_path / "again.txt"
    assert main(["convert", str(out), "-o", str(back)]) == 0
    assert load_workspace(back).n_edges == ws.n_edges
    printed = capsys.readouterr().out
    assert "edges" in printed and "IoU" not in printed


def test_cli_convert_keep_and_multipolygon(tmp_path, capsys):
    path = write_map(tmp_path, two_rooms())
    out = tmp_path / "all.geojson"
    assert main(["convert", str(path), "--keep", "all", "-o", str(out)]) == 0
    assert json.loads(out.read_text())["geometry"]["type"] == "MultiPolygon"
    capsys.readouterr()
    for target in ("all.txt", "all.fdml.json"):
        assert main(["convert", str(path), "--keep", "all", "-o", str(tmp_path / target)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "one polygon" in err and "2" in err
        assert not (tmp_path / target).exists()
    assert main(["convert", str(path), "--keep", "3.3,1.5", "--tolerance", "0", "-o", str(tmp_path / "small.txt")]) == 0
    assert load_workspace(tmp_path / "small.txt").geometry.area == pytest.approx(0.01 * (130 - 0.5))


@pytest.mark.parametrize(
    "argv_tail, needle",
    [
        (["--keep", "north"], "largest"),
        (["--tolerance", "abc"], "not a number"),
        (["-o", "x.svg"], "output format"),
    ],
)
def test_cli_convert_bad_arguments(tmp_path, capsys, argv_tail, needle):
    argv = ["convert", str(ROS / "turtlebot3_world.yaml")] + [
        str(tmp_path / a) if a.endswith(".svg") else a for a in argv_tail
    ]
    with pytest.raises(SystemExit) as exc:
        code = main(argv)
        raise SystemExit(code)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err


def test_cli_convert_grid_options_on_polygon_maps(tmp_path, capsys):
    assert main(["convert", str(MAPS / "paper" / "square1.geojson"), "--tolerance", "0.1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "occupancy-grid" in err


# ----------------------------------------------------------------------
# malformed inputs (created in tmp_path)
GOOD = {
    "image": "m.png",
    "resolution": "0.05",
    "origin": "[0.0, 0.0, 0.0]",
    "negate": "0",
    "occupied_thresh": "0.65",
    "free_thresh": "0.196",
}


def _yaml(**changes) -> str:
    d = {**GOOD, **changes}
    return "".join(f"{k}: {v}\n" for k, v in d.items() if v is not None)


MALFORMED = [
    ("missing image file", _yaml(image="nowhere.pgm"), "no such file"),
    ("free >= occupied", _yaml(free_thresh="0.7"), "free_thresh (0.7) must be less than occupied_thresh"),
    ("free == occupied", _yaml(free_thresh="0.65"), "must be less than"),
    ("threshold above 1", _yaml(occupied_thresh="1.5"), "occupied_thresh must be in [0, 1]"),
    ("threshold below 0", _yaml(free_thresh="-0.1"), "free_thresh must be in [0, 1]"),
    ("unknown mode", _yaml(mode="fancy"), "unknown mode 'fancy'"),
    ("missing resolution", _yaml(resolution=None), "missing key resolution"),
    ("missing several", _yaml(negate=None, origin=None), "missing keys origin, negate"),
    ("bad resolution", _yaml(resolution="-0.05"), "resolution must be a positive"),
    ("text resolution", _yaml(resolution="fine"), "resolution must be a number"),
    ("short origin", _yaml(origin="[0, 0]"), "origin must be a list [x, y, yaw]"),
    ("bad negate", _yaml(negate="2"), "negate must be 0 or 1"),
    ("empty image name", _yaml(image="''"), "image must be a file name"),
    ("yaml syntax", "image: m.png\nresolution: [0.05\n", "invalid YAML"),
    ("not a mapping", "- image\n- m.png\n", "expected a YAML mapping"),
    ("not an image", "GARBAGE", "not an image file"),
    ("corrupt image", "CORRUPT", "corrupt image"),
    ("truncated image", "TRUNCATED", "corrupt image"),
    ("no free cell", "BLACK", "no free cell"),
    ("image is a directory", "DIR", "is a directory"),
    ("binary yaml", "BINARY", "not UTF-8"),
]


@pytest.mark.parametrize("what, text, needle", MALFORMED, ids=[m[0] for m in MALFORMED])
def test_malformed_maps_fail_cleanly(tmp_path, capsys, what, text, needle):
    Image.fromarray(room()).save(tmp_path / "m.png")
    if text == "GARBAGE":
        (tmp_path / "m.png").write_bytes(bytes(range(256)) * 4)
        text = _yaml()
    elif text == "CORRUPT":
        (tmp_path / "m.png").write_bytes(b"P5\nthis is not a pgm at all" + bytes(range(40)))
        text = _yaml()
    elif text == "TRUNCATED":
        data = (tmp_path / "m.png").read_bytes()
        (tmp_path / "m.png").write_bytes(data[: len(data) // 2])
        text = _yaml()
    elif text == "BLACK":
        Image.fromarray(np.zeros((5, 5), np.uint8)).save(tmp_path / "m.png")
        text = _yaml()
    elif text == "DIR":
        (tmp_path / "d").mkdir()
        text = _yaml(image="d")
    path = tmp_path / "map.yaml"
    if text == "BINARY":
        path.write_bytes(b"image: m.png\n\xff\xfe\x00garbage")
    else:
        path.write_text(text)
    assert main(["convert", str(path), "-o", str(tmp_path / "out.geojson")]) == 2
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith("rangeloc: error: ") and str(path) in err and needle in err
    assert not (tmp_path / "out.geojson").exists()


def test_missing_yaml(tmp_path, capsys):
    assert main(["convert", str(tmp_path / "none.yaml")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "none.yaml" in err and "no such file" in err


# ----------------------------------------------------------------------
# locating on converted maps
def _on_locus(locus, x: float, y: float, th: float, tol: float = 1e-7) -> bool:
    if isinstance(locus, EllipticArc):
        lo, hi = locus.theta_lo, locus.theta_hi
        t = lo + math.fmod(th - lo + 8 * math.pi, 2 * math.pi)
        if t > hi:  # outside the range: the nearer end, if within tol of th
            t = hi if (t - hi) <= (lo + 2 * math.pi - t) else lo
        if abs(math.remainder(t - th, 2 * math.pi)) > tol:
            return False
        return float(np.hypot(*(locus.position(t) - (x, y)))) <= tol
    if isinstance(locus, Segment):
        if abs(math.remainder(locus.theta - th, 2 * math.pi)) > tol:
            return False
        return shapely.LineString([locus.start, locus.end]).distance(shapely.Point(x, y)) <= tol
    return False


def _random_poses(ws: Workspace, n: int, seed: int, clearance: float):
    rng = np.random.default_rng(seed)
    g = ws.geometry
    x0, y0, x1, y1 = g.bounds
    out = []
    while len(out) < n:
        x, y = rng.uniform(x0, x1), rng.uniform(y0, y1)
        pt = shapely.Point(x, y)
        if g.contains(pt) and g.boundary.distance(pt) > clearance:
            out.append((x, y, rng.uniform(0, 2 * math.pi), rng.uniform(math.radians(20), math.radians(340))))
    return out


@pytest.mark.parametrize(
    "name, n_poses, max_checked",
    [("turtlebot3_world", 6, None), ("willow", 2, 150)],
)
def test_locate_on_converted_maps(name, n_poses, max_checked, converted):
    geom, _ = converted(name)
    ws = Workspace.from_shapely(geom, source=name)
    rng = np.random.default_rng(7)
    for x, y, th, alpha in _random_poses(ws, n_poses, seed=11, clearance=0.05):
        rig = Rig.rotating(alpha)
        d = simulate(ws, rig, (x, y, th))
        result = locate(ws, rig, d)
        assert any(_on_locus(l, x, y, th) for l in result.loci), (name, x, y, th, alpha)
        loci = result.loci
        if max_checked is not None and len(loci) > max_checked:
            loci = [loci[k] for k in rng.choice(len(loci), max_checked, replace=False)]
        for locus in loci:
            again = simulate(ws, rig, locus.pose())
            np.testing.assert_allclose(again, d, rtol=1e-9, atol=0)
